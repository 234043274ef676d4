"""What a remote peer may make the simulator load: the reset service's world names, checked.

A reset request comes from whoever reaches the DDS domain, so its ``world`` field is untrusted:

- a shipped name (env1, env2, env3) or ``random`` / ``random:<seed>`` (an integer of at most 19 digits);
- the file the simulator was started with (its ``world`` parameter, chosen by the operator);
- a ``.yaml`` / ``.yml`` file under one of the operator's ``world_dirs``, after resolving symlinks and
  ``..`` (a relative name is looked up in each directory in turn), so nothing outside them is read.

Everything else is refused with a short reason. ``reply_reason`` turns a loader error into the text
the reply carries: it names the field and what is wrong but never echoes what the file contains
(values, unknown keys, YAML snippets), which stays in the node's log.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

from uav_sim.world import SHIPPED_WORLDS, WorldError

MAX_NAME_CHARS = 256
MAX_REASON_CHARS = 400
_RANDOM = re.compile(r"random(:-?\d{1,19})?")
_FIELD = re.compile(r"^(?P<src>.*?): field '(?P<field>[^']*)': (?P<why>.*)$", re.S)
_SCHEMA_FIELD = re.compile(r"^(<[a-z]+>|[a-z_]+(\[\d+\])?(\.[a-z_]+(\[\d+\])?)*|walls/cylinders)$")


def _resolved(path: Path) -> Path | None:
    try:
        return path.resolve(strict=True)
    except (OSError, RuntimeError):  # missing, a symlink loop, a path component that is no directory
        return None


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def resolve_reset_world(name: str, world_dirs: Iterable[str], own_world: str = "") -> str:
    """The name or absolute path load_world may open for a reset asking for ``name``; WorldError
    (a short reason naming no file content) when the request is not allowed."""
    if len(name) > MAX_NAME_CHARS or "\0" in name:
        raise WorldError(f"world name longer than {MAX_NAME_CHARS} characters or not text")
    if name in SHIPPED_WORLDS or _RANDOM.fullmatch(name):
        return name
    candidate = Path(name)
    own = _resolved(Path(own_world)) if own_world and own_world not in SHIPPED_WORLDS else None
    if own is not None and _resolved(candidate) == own:
        return str(own)
    roots = [r for r in (_resolved(Path(d)) for d in world_dirs if d) if r is not None and r.is_dir()]
    shipped = f"shipped: {', '.join(SHIPPED_WORLDS)}, random[:seed]"
    if not roots:
        raise WorldError(f"{name!s}: unknown world ({shipped}; world files only from the sim_node "
                         "parameter world_dirs, which is empty)")
    if candidate.suffix not in (".yaml", ".yml"):
        raise WorldError(f"{name!s}: unknown world ({shipped}, or a .yaml file under world_dirs)")
    tries = [candidate] if candidate.is_absolute() else [root / candidate for root in roots]
    found_outside = False
    for path in tries:
        real = _resolved(path)
        if real is None:
            continue
        if not any(_inside(real, root) for root in roots):
            found_outside = True
            continue
        if real.suffix not in (".yaml", ".yml"):
            raise WorldError(f"{name!s}: resolves to a file that is not .yaml / .yml")
        if not real.is_file():
            raise WorldError(f"{name!s}: not a regular file")
        return str(real)
    if found_outside:
        raise WorldError(f"{name!s}: outside the world_dirs (after resolving symlinks and '..')")
    raise WorldError(f"{name!s}: no such world file under world_dirs")


def reply_reason(exc: BaseException) -> str:
    """A loader error as reply text: the field and the complaint, without values read from the file."""
    text = str(exc)
    m = _FIELD.match(text)
    if m:
        field, why = m.group("field"), m.group("why")
        if why.startswith("unknown key"):
            field, why = (field.rsplit(".", 1)[0] if "." in field else "<root>"), "has an unknown key"
        if not _SCHEMA_FIELD.match(field):
            field = "<field>"
        why = re.sub(r",? got .*$", "", why, flags=re.S)  # "expected a number, got 'value from the file'"
        why = re.sub(r" \(allowed: .*?\)", "", why)
        why = re.sub(r"(?<![A-Za-z])'[^']*'(?![A-Za-z])", "'<value>'", why)  # quoted values, not "drone's"
        text = f"field '{field}': {why}"
    text = " ".join(text.split())
    return text if len(text) <= MAX_REASON_CHARS else text[: MAX_REASON_CHARS - 3] + "..."
