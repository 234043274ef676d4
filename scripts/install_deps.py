#!/usr/bin/env python3
"""Install pinned requirements into the running interpreter's environment with uv, falling back to pip.

`make setup` runs it with the project's virtual environment's Python:

    .venv/bin/python scripts/install_deps.py -r requirements/base.txt -c requirements/constraints.txt
    .venv/bin/python scripts/install_deps.py --no-deps --no-build-isolation -e ros_ws/src/uav_sim ...

uv (a pinned wheel in constraints.txt, installed into the venv with pip first) downloads, unpacks and
compiles the wheels to bytecode in parallel; pip does it one package at a time, which made the pinned
set (torch and about 290 other wheels) the slowest part of a clean setup. Bytecode is compiled
at install time, as pip does, because Python cannot be relied on to cache it later: with
PYTHONDONTWRITEBYTECODE set (as on this project's machines) every process would compile torch's
modules again at each import, which doubled the test suite's time.

uv does not read pip's configuration, so the sources that pip is configured with on this machine are
handed to it: every `find-links` location (pip.conf files and PIP_FIND_LINKS: a local wheel of
torch's CPU build, for instance, which PyPI does not carry) and every constraints file pip would apply.
Package indexes stay PyPI's (uv's default). If uv is missing or fails, the same install runs with pip,
which reads its configuration itself; `--pip` or DACSAC_INSTALLER=pip in the environment (e.g.
`DACSAC_INSTALLER=pip make setup`) uses pip from the start. Options this script does not know
(--quiet, --dry-run, ...) go to the installer.
"""

from __future__ import annotations

import argparse
import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path


def pip_config_values(key: str) -> list[str]:
    """Values of a pip setting ('find-links', 'constraint') from every scope of pip's configuration.

    `pip config list` prints lines such as ``global.find-links='/opt/wheels'`` and
    ``:env:.find-links='/opt/wheels'``; one value may hold several whitespace-separated entries.
    Duplicates are dropped, the order is kept.
    """
    try:
        listing = subprocess.run([sys.executable, "-m", "pip", "config", "list"], check=True,
                                 capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return []
    values: list[str] = []
    for line in listing.splitlines():
        name, sep, value = line.partition("=")
        if not sep or name.rsplit(".", 1)[-1] != key:
            continue
        try:  # pip prints each value as a Python literal (repr), newlines of multi-line values escaped
            text = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError):
            text = value.strip().strip("'\"")
        for entry in str(text).split():
            if entry not in values:
                values.append(entry)
    return values


def existing_sources(entries: list[str]) -> list[str]:
    """Drop local paths that do not exist (uv stops on them; pip only warns). URLs are kept."""
    kept = []
    for entry in entries:
        local = entry[len("file://"):] if entry.startswith("file://") else entry
        if "://" in local or Path(local).exists():
            kept.append(entry)
    return kept


def file_args(requirements: list[str], constraints: list[str]) -> list[str]:
    """``-c`` for each constraints file, then ``-r`` for each requirements file (pip and uv alike)."""
    return [arg for path in constraints for arg in ("-c", path)] + \
        [arg for path in requirements for arg in ("-r", path)]


def uv_command(uv: str, requirements: list[str], constraints: list[str], extra: list[str]) -> list[str]:
    """The `uv pip install` command line for this interpreter, with pip's find-links and constraints."""
    cmd = [uv, "pip", "install", "--compile-bytecode", "--python", sys.executable]
    for location in existing_sources(pip_config_values("find-links")):
        cmd += ["--find-links", location]
    pip_constraints = existing_sources(pip_config_values("constraint"))
    return cmd + file_args(requirements, constraints + pip_constraints) + extra


def pip_command(requirements: list[str], constraints: list[str], extra: list[str]) -> list[str]:
    """The same install with pip (which applies its own configuration)."""
    return [sys.executable, "-m", "pip", "install", *file_args(requirements, constraints), *extra]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-r", "--requirement", action="append", default=[], metavar="FILE")
    parser.add_argument("-c", "--constraint", action="append", default=[], metavar="FILE")
    parser.add_argument("--pip", action="store_true", help="install with pip only (no uv)")
    args, extra = parser.parse_known_args(argv)
    for path in args.requirement + args.constraint:
        if not Path(path).is_file():
            parser.error(f"no such file: {path}")

    uv = shutil.which("uv", path=str(Path(sys.executable).parent))
    if not args.pip and os.environ.get("DACSAC_INSTALLER", "uv") == "uv":
        if uv is None:
            print("install_deps: uv is not in this environment; installing with pip", file=sys.stderr)
        else:
            rc = subprocess.call(uv_command(uv, args.requirement, args.constraint, extra))
            if rc == 0:
                return 0
            print(f"install_deps: uv exited with {rc}; installing with pip instead", file=sys.stderr)
    return subprocess.call(pip_command(args.requirement, args.constraint, extra))


if __name__ == "__main__":
    sys.exit(main())
