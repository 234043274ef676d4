"""World files: a parsed YAML mapping <-> World, validated field by field (docs/worlds.md).

``world_from_dict`` checks every field and that the drone fits at the start pose; whether the safety
zone can be reached at all is the separate free-path check of ``uav_sim.paths`` that
``uav_sim.world.load_world`` runs.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from uav_sim.geometry import clearance
from uav_sim.model import (
    AltitudeLimits,
    Corridor,
    Cylinder,
    Opening,
    Pose,
    SafetyZone,
    Wall,
    World,
    WorldError,
)

# bounds on what one file can make the loader (and the free-path check, the renderers) do
MAX_ITEMS = 1000  # cylinders, slots
MAX_WALLS = 100
MAX_OPENINGS = 50  # per wall
_TOP_KEYS = {
    "name",
    "description",
    "corridor",
    "start",
    "safety_zone",
    "altitude",
    "cylinders",
    "walls",
    "slots",
    "default_order",
    "drone_radius",
    "check_path",
}


class _Reader:
    """Typed access to a YAML mapping that raises WorldError naming file and field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, fld: str, msg: str) -> WorldError:
        return WorldError(f"{self.source}: field '{fld}': {msg}")

    def mapping(self, value: Any, fld: str, allowed: set[str]) -> dict[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise self.fail(fld or "<root>", f"expected a mapping, got {type(value).__name__}")
        for k in value:
            if k not in allowed:
                raise self.fail(f"{fld}.{k}" if fld else str(k), f"unknown key (allowed: {sorted(allowed)})")
        return value

    def number(self, m: dict[str, Any], key: str, fld: str, default: float | None = None) -> float:
        if key not in m or m[key] is None:
            if default is None:
                raise self.fail(f"{fld}.{key}", "missing")
            return default
        v = m[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
            raise self.fail(f"{fld}.{key}", f"expected a finite number, got {v!r}")
        return float(v)

    def seq(self, value: Any, fld: str, limit: int = MAX_ITEMS) -> list[Any]:
        if value is None:
            return []
        if not isinstance(value, list):
            raise self.fail(fld, f"expected a list, got {type(value).__name__}")
        if len(value) > limit:
            raise self.fail(fld, f"{len(value)} entries, more than the {limit} a world may have")
        return value


def world_from_dict(data: Any, source: str = "<dict>", obstacle_order: str | None = None) -> World:
    """Build and validate a World from a parsed YAML mapping (see docs/worlds.md)."""
    r = _Reader(source)
    top = r.mapping(data, "", _TOP_KEYS)
    if not top:
        raise r.fail("<root>", "empty world file")
    name = top.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise r.fail("name", "expected a string")
    description = str(top.get("description", ""))
    if not isinstance(top.get("check_path", True), bool):
        raise r.fail("check_path", "expected true or false")

    cm = r.mapping(top.get("corridor"), "corridor", {"length", "width", "height"})
    corridor = Corridor(
        length=r.number(cm, "length", "corridor", 55.0),
        width=r.number(cm, "width", "corridor", 10.0),
        height=r.number(cm, "height", "corridor", 5.0),
    )
    for k in ("length", "width", "height"):
        if getattr(corridor, k) <= 0:
            raise r.fail(f"corridor.{k}", "must be > 0")
    half = corridor.width / 2.0
    drone_radius = r.number(top, "drone_radius", "", 0.3)
    if not 0 < drone_radius < half:
        raise r.fail("drone_radius", "must be in (0, width/2)")

    cylinders = []
    for i, c in enumerate(r.seq(top.get("cylinders"), "cylinders")):
        fld = f"cylinders[{i}]"
        cmap = r.mapping(c, fld, {"id", "x", "y", "radius", "height"})
        cyl = Cylinder(
            x=r.number(cmap, "x", fld),
            y=r.number(cmap, "y", fld),
            radius=r.number(cmap, "radius", fld, 0.5),
            height=r.number(cmap, "height", fld, corridor.height),
            id=int(r.number(cmap, "id", fld, float(i + 1))),
        )
        if cyl.radius <= 0:
            raise r.fail(f"{fld}.radius", "must be > 0")
        if cyl.height <= 0:
            raise r.fail(f"{fld}.height", "must be > 0")
        if not 0 <= cyl.x <= corridor.length:
            raise r.fail(f"{fld}.x", f"{cyl.x} is outside the corridor [0, {corridor.length}]")
        if not -half <= cyl.y <= half:
            raise r.fail(f"{fld}.y", f"{cyl.y} is outside the corridor [{-half}, {half}]")
        cylinders.append(cyl)

    slots_raw = top.get("slots")
    slots = [r.number({"v": s}, "v", f"slots[{i}]") for i, s in enumerate(r.seq(slots_raw, "slots"))]
    walls_raw = r.seq(top.get("walls"), "walls", MAX_WALLS)
    walls: list[Wall] = []
    for i, w in enumerate(walls_raw):
        fld = f"walls[{i}]"
        wmap = r.mapping(w, fld, {"id", "x", "thickness", "height", "openings"})
        wid = int(r.number(wmap, "id", fld, float(i + 1)))
        if slots:
            if "x" in wmap:
                raise r.fail(f"{fld}.x", "walls of a world with 'slots' take x from the slot, omit x")
            x = math.nan
        else:
            x = r.number(wmap, "x", fld)
            if not 0 < x < corridor.length:
                raise r.fail(f"{fld}.x", f"{x} is outside the corridor (0, {corridor.length})")
        thickness = r.number(wmap, "thickness", fld, 0.2)
        if thickness <= 0:
            raise r.fail(f"{fld}.thickness", "must be > 0")
        height = r.number(wmap, "height", fld, corridor.height)
        openings = []
        for j, o in enumerate(r.seq(wmap.get("openings"), f"{fld}.openings", MAX_OPENINGS)):
            ofld = f"{fld}.openings[{j}]"
            omap = r.mapping(o, ofld, {"y_min", "y_max", "z_min", "z_max"})
            op = Opening(
                y_min=r.number(omap, "y_min", ofld),
                y_max=r.number(omap, "y_max", ofld),
                z_min=r.number(omap, "z_min", ofld, 0.0),
                z_max=r.number(omap, "z_max", ofld, corridor.height),
            )
            if not op.y_min < op.y_max:
                raise r.fail(f"{ofld}.y_max", "must be greater than y_min")
            if not op.z_min < op.z_max:
                raise r.fail(f"{ofld}.z_max", "must be greater than z_min")
            if op.y_max <= -half or op.y_min >= half:
                raise r.fail(f"{ofld}.y_min", "opening lies outside the corridor width")
            openings.append(op)
        walls.append(Wall(x=x, openings=tuple(openings), thickness=thickness, height=height, id=wid))

    order_used: str | None = None
    if slots:
        ids = [w.id for w in walls]
        if len(slots) != len(walls):
            raise r.fail("slots", f"{len(slots)} slots for {len(walls)} walls: need one slot per wall")
        if sorted(ids) != list(range(1, len(walls) + 1)):
            raise r.fail("walls", f"wall ids must be 1..{len(walls)} when 'slots' is used, got {ids}")
        default_order = str(top.get("default_order", "".join(str(k) for k in range(1, len(walls) + 1))))
        order_used = default_order if obstacle_order is None else str(obstacle_order)
        ofield = "default_order" if obstacle_order is None else "obstacle_order"
        if sorted(order_used) != sorted(str(k) for k in ids) or len(order_used) != len(walls):
            raise r.fail(ofield, f"{order_used!r} is not a permutation of {''.join(map(str, sorted(ids)))}")
        by_id = {w.id: w for w in walls}
        walls = [replace(by_id[int(k)], x=slots[i]) for i, k in enumerate(order_used)]
        for i, s in enumerate(slots):
            if not 0 < s < corridor.length:
                raise r.fail(f"slots[{i}]", f"{s} is outside the corridor (0, {corridor.length})")
    elif obstacle_order is not None:
        order_used = None  # documented: worlds without slots ignore the order

    sm = r.mapping(top.get("start"), "start", {"x", "y", "z", "yaw_deg"})
    if "start" not in top:
        raise r.fail("start", "missing")
    start = Pose(
        x=r.number(sm, "x", "start"),
        y=r.number(sm, "y", "start", 0.0),
        z=r.number(sm, "z", "start", 1.5),
        yaw=math.radians(r.number(sm, "yaw_deg", "start", 0.0)),
    )
    zm = r.mapping(top.get("safety_zone"), "safety_zone", {"x_min", "x_max", "y_min", "y_max"})
    zone = SafetyZone(
        x_min=r.number(zm, "x_min", "safety_zone", corridor.length - 1.0),
        x_max=r.number(zm, "x_max", "safety_zone", corridor.length),
        y_min=r.number(zm, "y_min", "safety_zone", -half),
        y_max=r.number(zm, "y_max", "safety_zone", half),
    )
    if not (0 <= zone.x_min < zone.x_max <= corridor.length):
        raise r.fail("safety_zone.x_max", "need 0 <= x_min < x_max <= corridor.length")
    if not (-half <= zone.y_min < zone.y_max <= half):
        raise r.fail("safety_zone.y_max", "need -width/2 <= y_min < y_max <= width/2")
    am = r.mapping(top.get("altitude"), "altitude", {"min", "max"})
    alt = AltitudeLimits(min=r.number(am, "min", "altitude", 0.5), max=r.number(am, "max", "altitude", 4.5))
    if not 0 <= alt.min < alt.max <= corridor.height:
        raise r.fail("altitude.max", "need 0 <= min < max <= corridor.height")
    if not (drone_radius <= start.x <= corridor.length - drone_radius):
        raise r.fail("start.x", f"{start.x} is not inside the corridor with the drone's radius")
    if not abs(start.y) <= half - drone_radius:
        raise r.fail("start.y", f"{start.y} is not inside the corridor with the drone's radius")
    if not alt.min < start.z < alt.max:
        raise r.fail("start.z", f"{start.z} is outside the altitude limits [{alt.min}, {alt.max}]")

    world = World(
        name=name,
        corridor=corridor,
        cylinders=tuple(cylinders),
        walls=tuple(walls),
        start=start,
        safety_zone=zone,
        altitude=alt,
        source=source,
        description=description,
        obstacle_order=order_used,
        drone_radius=drone_radius,
    )
    if float(clearance(world, [[start.x, start.y, start.z]])[0]) <= drone_radius:
        raise r.fail("start", "the drone at the start pose touches an obstacle")
    return world


def world_to_dict(world: World) -> dict[str, Any]:
    """Inverse of world_from_dict for a resolved world (walls keep their x; no slots)."""
    c = world.corridor
    return {
        "name": world.name,
        "description": world.description,
        "corridor": {"length": c.length, "width": c.width, "height": c.height},
        "drone_radius": world.drone_radius,
        "start": {
            "x": world.start.x,
            "y": world.start.y,
            "z": world.start.z,
            "yaw_deg": math.degrees(world.start.yaw),
        },
        "safety_zone": {
            "x_min": world.safety_zone.x_min,
            "x_max": world.safety_zone.x_max,
            "y_min": world.safety_zone.y_min,
            "y_max": world.safety_zone.y_max,
        },
        "altitude": {"min": world.altitude.min, "max": world.altitude.max},
        "cylinders": [
            {"id": k.id, "x": k.x, "y": k.y, "radius": k.radius, "height": k.height} for k in world.cylinders
        ],
        "walls": [
            {
                "id": w.id,
                "x": w.x,
                "thickness": w.thickness,
                "height": min(w.height, c.height),
                "openings": [
                    {"y_min": o.y_min, "y_max": o.y_max, "z_min": o.z_min, "z_max": min(o.z_max, c.height)}
                    for o in w.openings
                ],
            }
            for w in world.walls
        ],
    }
