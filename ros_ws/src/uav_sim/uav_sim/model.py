"""The world model: corridor, obstacles, start, safety zone and altitude limits as frozen dataclasses.

Frame: world frame ``odom`` (docs/architecture.md). x runs along the corridor from the start end
(x = 0) to the far end (x = length), y across it (y = 0 on the centre line, +y to the left when
looking down +x), z up from the floor (z = 0). All lengths in metres, yaw in radians
(counter-clockwise from +x).

The bottom of the world modules, importing no sibling: geometry (clearance) builds on it, worldfile
(parsing, validation) on both, paths (free-path search) on geometry, generator on worldfile and paths,
and world (load_world, the public entry point) on all of them.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field


class WorldError(ValueError):
    """A world could not be loaded: the message names the file and the offending field."""


@dataclass(frozen=True)
class Corridor:
    """The closed corridor box, x in [0, length], y in [-width/2, width/2], z in [0, height] (m)."""

    length: float = 55.0
    width: float = 10.0
    height: float = 5.0


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the floor: axis at (x, y), z in [0, height] (m)."""

    x: float
    y: float
    radius: float = 0.5
    height: float = 5.0
    id: int = 0


@dataclass(frozen=True)
class Opening:
    """A rectangular hole in a wall, in the wall plane: y in [y_min, y_max], z in [z_min, z_max] (m)."""

    y_min: float
    y_max: float
    z_min: float = 0.0
    z_max: float = math.inf


@dataclass(frozen=True)
class Wall:
    """A wall across the whole corridor at x (its mid-plane), `thickness` along x, with openings.

    `height` is the wall height from the floor (default: the corridor height).
    """

    x: float
    openings: tuple[Opening, ...]
    thickness: float = 0.2
    height: float = math.inf
    id: int = 0


@dataclass(frozen=True)
class Box:
    """An axis-aligned solid box (m): the pieces a wall decomposes into once openings are cut out."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_min: float
    z_max: float


@dataclass(frozen=True)
class Pose:
    """Start pose: position (m) and yaw (rad, CCW from +x)."""

    x: float
    y: float
    z: float
    yaw: float = 0.0


@dataclass(frozen=True)
class SafetyZone:
    """Safety-zone footprint (m): arrival = drone centre with x, y inside this rectangle."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * (self.x_min + self.x_max), 0.5 * (self.y_min + self.y_max))

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


@dataclass(frozen=True)
class AltitudeLimits:
    """Allowed flight heights (m above the floor); leaving [min, max] is a height overrun."""

    min: float = 0.5
    max: float = 4.5


@dataclass(frozen=True)
class World:
    """A fully resolved world: every wall has its x, every default filled in."""

    name: str
    corridor: Corridor
    cylinders: tuple[Cylinder, ...]
    walls: tuple[Wall, ...]
    start: Pose
    safety_zone: SafetyZone
    altitude: AltitudeLimits
    source: str = ""
    description: str = ""
    obstacle_order: str | None = None
    drone_radius: float = 0.3
    boxes: tuple[Box, ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        if not self.boxes:
            object.__setattr__(
                self, "boxes", tuple(b for w in self.walls for b in wall_boxes(w, self.corridor))
            )

    @property
    def goal(self) -> tuple[float, float, float]:
        """Goal point (m): the safety-zone centre at the start altitude."""
        cx, cy = self.safety_zone.centre
        return (cx, cy, self.start.z)


def wall_boxes(wall: Wall, corridor: Corridor) -> list[Box]:
    """Decompose a wall minus its openings into solid axis-aligned boxes.

    The wall spans y in [-W/2, W/2] and z in [0, min(height, H)]; cells of the grid formed by all
    opening edges are solid unless inside an opening, and vertical runs of solid cells are merged.
    """
    half = corridor.width / 2.0
    top = min(wall.height, corridor.height)
    ys = {-half, half}
    zs = {0.0, top}
    for o in wall.openings:
        ys.update((min(max(o.y_min, -half), half), min(max(o.y_max, -half), half)))
        zs.update((min(max(o.z_min, 0.0), top), min(max(o.z_max, 0.0), top)))
    ys_s, zs_s = sorted(ys), sorted(zs)
    x0, x1 = wall.x - wall.thickness / 2.0, wall.x + wall.thickness / 2.0
    columns: list[tuple[float, float, list[tuple[float, float]]]] = []
    for ya, yb in itertools.pairwise(ys_s):
        if yb - ya <= 1e-9:
            continue
        yc = 0.5 * (ya + yb)
        runs: list[tuple[float, float]] = []
        for za, zb in itertools.pairwise(zs_s):
            if zb - za <= 1e-9:
                continue
            zc = 0.5 * (za + zb)
            holed = any(o.y_min < yc < o.y_max and o.z_min < zc < o.z_max for o in wall.openings)
            if holed:
                continue
            if runs and abs(runs[-1][1] - za) < 1e-9:
                runs[-1] = (runs[-1][0], zb)
            else:
                runs.append((za, zb))
        if columns and columns[-1][2] == runs and abs(columns[-1][1] - ya) < 1e-9:
            columns[-1] = (columns[-1][0], yb, runs)
        else:
            columns.append((ya, yb, runs))
    return [Box(x0, x1, ya, yb, za, zb) for ya, yb, runs in columns for za, zb in runs]
