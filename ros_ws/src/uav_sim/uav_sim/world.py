"""Corridor worlds: the public entry point (``load_world``) and the names callers import.

The world modules import one way (model <- geometry <- worldfile, paths <- generator <- world), so
none of them needs a function-level import of another:

  model      the frozen dataclasses (World, Wall, Cylinder, ...) and WorldError
  geometry   clearance of points to the solids
  worldfile  YAML mapping <-> World with field-by-field validation (world_from_dict, world_to_dict)
  paths      free path at the drone's size (occupancy grid + BFS), naming what blocks it
  generator  seeded random solvable worlds
  world      load_world: shipped name, random[:seed] or YAML file; reads at most MAX_WORLD_BYTES

The YAML format is documented in docs/worlds.md.
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml

from uav_sim.generator import GeneratorConfig, generate_world
from uav_sim.model import (
    AltitudeLimits,
    Box,
    Corridor,
    Cylinder,
    Opening,
    Pose,
    SafetyZone,
    Wall,
    World,
    WorldError,
    wall_boxes,
)
from uav_sim.paths import check_free_path
from uav_sim.worldfile import world_from_dict, world_to_dict

__all__ = [
    "MAX_WORLD_BYTES", "SHIPPED_WORLDS", "WORLDS_DIR", "AltitudeLimits", "Box", "Corridor", "Cylinder",
    "Opening", "Pose", "SafetyZone", "Wall", "World", "WorldError", "load_world", "wall_boxes",
    "world_from_dict", "world_to_dict",
]

WORLDS_DIR = Path(__file__).resolve().parent / "worlds"
SHIPPED_WORLDS = ("env1", "env2", "env3")
MAX_WORLD_BYTES = 1 << 20  # a world file is a few kB; anything above 1 MiB is refused unread
# Loaded worlds by (file, its text, order, path check), the free path already proven where asked for:
# a simulator reloads its world file at every reset, and parsing the YAML was ~8 % of sim_node's time
# per step in `dacsac bench ros`. The file is still read each time, so an edited file is loaded anew.
_LOADED: dict[tuple[str, str, str | None, bool], World] = {}
_LOADED_LIMIT = 64


def _resolve_source(name_or_path: str) -> Path:
    if name_or_path in SHIPPED_WORLDS:
        return WORLDS_DIR / f"{name_or_path}.yaml"
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise WorldError(f"{name_or_path}: field '<file>': no such world file")
        return p
    raise WorldError(
        f"{name_or_path}: field '<name>': unknown world (shipped: {', '.join(SHIPPED_WORLDS)}, "
        "random, random:<seed>, or a path to a .yaml file)"
    )


def read_world_text(path: Path, max_bytes: int = MAX_WORLD_BYTES) -> str:
    """The text of a world file, refusing (WorldError) anything that is not a regular file, is larger
    than max_bytes or is not UTF-8 text. The size is checked on the open file and the read is bounded,
    so a file that grows meanwhile (or a FIFO, a device) cannot make it read more."""
    try:
        with open(path, "rb") as f:
            st = os.fstat(f.fileno())
            if not (st.st_mode & 0o170000) == 0o100000:
                raise WorldError(f"{path}: field '<file>': not a regular file")
            if st.st_size > max_bytes:
                raise WorldError(f"{path}: field '<file>': {st.st_size} bytes, more than the {max_bytes} "
                                 "a world file may have")
            raw = f.read(max_bytes + 1)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise WorldError(f"{path}: field '<file>': cannot be read ({why})") from None
    if len(raw) > max_bytes:
        raise WorldError(f"{path}: field '<file>': more than the {max_bytes} bytes a world file may have")
    if b"\0" in raw:
        raise WorldError(f"{path}: field '<file>': binary data, not a YAML world file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise WorldError(f"{path}: field '<file>': not UTF-8 text, not a YAML world file") from None


def load_world(name_or_path: str, obstacle_order: str | None = None, *, check_path: bool = True,
               max_bytes: int = MAX_WORLD_BYTES) -> World:
    """Load a world by shipped name (`env1`, `env2`, `env3`), `random[:<seed>]`, or YAML path.

    `obstacle_order` (e.g. "45231") applies to worlds with `slots`: wall k goes to slot i, where k is
    the i-th digit. Worlds without slots ignore it. Unless `check_path` is False or the file says
    `check_path: false`, the world must have a free path from the start to the safety zone at the
    drone's size (uav_sim.paths); the error names the walls / cylinders that close it. Raises
    WorldError naming file and field.
    """
    name_or_path = str(name_or_path)
    if name_or_path == "random" or name_or_path.startswith("random:"):
        seed_txt = name_or_path.partition(":")[2] or "0"
        try:
            seed = int(seed_txt)
        except ValueError:
            raise WorldError(f"{name_or_path}: field '<seed>': expected an integer seed") from None
        return generate_world(seed, GeneratorConfig())  # solvable by construction
    path = _resolve_source(name_or_path)
    text = read_world_text(path, max_bytes)
    key = (str(path), text, obstacle_order, check_path)
    if key in _LOADED:
        return _LOADED[key]
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where is not None else ""
        raise WorldError(f"{path}: field '<yaml>': not valid YAML{at}") from None
    world = world_from_dict(data, source=str(path), obstacle_order=obstacle_order)
    if check_path and data.get("check_path", True):
        check_free_path(world)
    if len(_LOADED) >= _LOADED_LIMIT:
        _LOADED.pop(next(iter(_LOADED)))
    _LOADED[key] = world
    return world
