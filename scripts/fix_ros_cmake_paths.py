"""Point the PyPI ROS 2 wheels' CMake export files at this virtual environment.

The ``ros-jazzy-*`` wheels are built on a manylinux image, so their
``share/*/cmake/*.cmake`` files name that machine's Python include directory and NumPy
include directory. Building an interface package (rosidl + CMake) against them fails until
those two paths name the venv's own. This script rewrites them and is idempotent: a second run
finds nothing to change.

Each changed file is written as a new file that replaces the old one, never modified in place: uv
(scripts/install_deps.py) hard-links installed files to its cache, so an in-place edit would also
rewrite the cached copy, and the next venv installed from that cache would get this venv's paths
(a deleted venv's, once this one is gone), which no pattern below matches any more.

Usage: python scripts/fix_ros_cmake_paths.py [PREFIX]   (PREFIX defaults to sys.prefix)
"""

from __future__ import annotations

import os
import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PYTHON_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
BUILD_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


def rewrite(prefix: Path) -> int:
    """Rewrite the build-machine paths under ``prefix/share``; return how many files changed."""
    replacements = {
        BUILD_NUMPY_INCLUDE: numpy.get_include(),
        BUILD_PYTHON_INCLUDE: sysconfig.get_paths()["include"],
    }
    changed = 0
    for path in sorted(prefix.glob("share/*/cmake/*.cmake")):
        text = path.read_text()
        new = text
        for old, repl in replacements.items():  # numpy first: it contains the python prefix
            new = new.replace(old, repl)
        if new != text:
            replace_file(path, new)
            changed += 1
    return changed


def replace_file(path: Path, text: str) -> None:
    """Write ``text`` to a new file beside ``path`` and rename it over ``path`` (same mode), so other
    hard links to the old file keep the old contents."""
    tmp = path.with_name(path.name + ".dacsac-tmp")
    tmp.write_text(text)
    os.chmod(tmp, path.stat().st_mode & 0o7777)
    os.replace(tmp, path)


def main() -> int:
    prefix = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(sys.prefix)
    if not (prefix / "share").is_dir():
        print(f"fix_ros_cmake_paths: no {prefix}/share; is this the venv prefix?", file=sys.stderr)
        return 1
    changed = rewrite(prefix)
    print(f"fix_ros_cmake_paths: rewrote {changed} CMake files under {prefix}/share")
    return 0


if __name__ == "__main__":
    sys.exit(main())
