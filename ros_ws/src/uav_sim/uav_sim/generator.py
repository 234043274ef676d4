"""Seeded random corridor worlds that are only returned when they are solvable at the drone's size.

Solvability: a 2D occupancy grid of the flight plane (z = start altitude) is marked blocked where the
drone sphere (radius + margin) would touch a solid (geometry.clearance), and a breadth-first search
must connect the start cell with a cell inside the safety-zone footprint. `free_path()` is also used by
the tests to prove the shipped worlds solvable.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uav_sim.geometry import clearance
from uav_sim.world import World, WorldError, world_from_dict


@dataclass(frozen=True)
class GeneratorConfig:
    """Random world parameters (m). Counts are inclusive ranges; openings span floor to ceiling unless
    a window is drawn (probability window_probability, z range around the start altitude)."""

    length: float = 55.0
    width: float = 10.0
    height: float = 5.0
    n_cylinders: tuple[int, int] = (8, 20)
    n_walls: tuple[int, int] = (0, 4)
    cylinder_radius: tuple[float, float] = (0.3, 0.6)
    opening_width: tuple[float, float] = (1.4, 3.0)
    max_openings: int = 2
    window_probability: float = 0.2
    wall_spacing: float = 5.0
    start_x: float = 2.0
    start_z: float = 1.5
    keep_out: float = 3.0
    require_blocked_lines: bool = True
    grid_resolution: float = 0.1
    grid_margin: float = 0.05
    max_attempts: int = 200


def occupancy_grid(world: World, resolution: float = 0.1, margin: float = 0.05, z: float | None = None):
    """Blocked cells of the flight plane: (grid (nx, ny) bool, xs (nx,), ys (ny,)) of cell centres."""
    c = world.corridor
    xs = np.arange(resolution / 2, c.length, resolution)
    ys = np.arange(-c.width / 2 + resolution / 2, c.width / 2, resolution)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    zz = np.full(gx.size, world.start.z if z is None else z)
    cl = clearance(world, np.column_stack([gx.ravel(), gy.ravel(), zz]))
    return (cl < world.drone_radius + margin).reshape(gx.shape), xs, ys


def free_path(world: World, resolution: float = 0.1, margin: float = 0.05) -> NDArray[np.float64] | None:
    """A collision-free 8-connected grid path (N, 2) of xy points (m) from start to safety zone, or None."""
    blocked, xs, ys = occupancy_grid(world, resolution, margin)
    nx, ny = blocked.shape
    si = int(np.clip(np.searchsorted(xs, world.start.x), 0, nx - 1))
    sj = int(np.clip(np.searchsorted(ys, world.start.y), 0, ny - 1))
    if blocked[si, sj]:
        return None
    z = world.safety_zone
    goal = np.zeros_like(blocked)
    goal[np.ix_((xs >= z.x_min) & (xs <= z.x_max), (ys >= z.y_min) & (ys <= z.y_max))] = True
    goal &= ~blocked
    parent = np.full(blocked.shape, -1, dtype=np.int64)
    parent[si, sj] = si * ny + sj
    queue = deque([(si, sj)])
    moves = [(1, 0), (0, 1), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)]
    while queue:
        i, j = queue.popleft()
        if goal[i, j]:
            path = []
            k = i * ny + j
            while True:
                a, b = divmod(k, ny)
                path.append((xs[a], ys[b]))
                if k == parent[a, b]:
                    break
                k = parent[a, b]
            return np.array(path[::-1])
        for di, dj in moves:
            a, b = i + di, j + dj
            if 0 <= a < nx and 0 <= b < ny and parent[a, b] < 0 and not blocked[a, b]:
                if di and dj and (blocked[i + di, j] or blocked[i, j + dj]):
                    continue  # no corner cutting
                parent[a, b] = i * ny + j
                queue.append((a, b))
    return None


def straight_line_free(world: World, y: float) -> bool:
    """True if a flight along the line y = const from the start x to the safety zone touches nothing."""
    xs = np.arange(world.start.x, world.safety_zone.x_min, 0.05)
    pts = np.column_stack([xs, np.full_like(xs, y), np.full_like(xs, world.start.z)])
    return bool((clearance(world, pts) >= world.drone_radius).all())


def _draw(rng: np.random.Generator, cfg: GeneratorConfig) -> dict:
    half = cfg.width / 2
    lo, hi = cfg.start_x + cfg.keep_out, cfg.length - cfg.keep_out
    walls = []
    xs_w: list[float] = []
    for _ in range(int(rng.integers(cfg.n_walls[0], cfg.n_walls[1] + 1))):
        for _try in range(20):
            x = float(rng.uniform(lo, hi))
            if all(abs(x - o) >= cfg.wall_spacing for o in xs_w):
                xs_w.append(x)
                break
    for x in sorted(xs_w):
        openings = []
        for _ in range(int(rng.integers(1, cfg.max_openings + 1))):
            w = float(rng.uniform(*cfg.opening_width))
            y0 = float(rng.uniform(-half, half - w))
            o = {"y_min": round(y0, 3), "y_max": round(y0 + w, 3)}
            if rng.random() < cfg.window_probability:
                o["z_min"] = round(float(rng.uniform(0.2, cfg.start_z - 0.6)), 3)
                o["z_max"] = round(float(rng.uniform(cfg.start_z + 0.8, cfg.height - 0.5)), 3)
            openings.append(o)
        walls.append({"id": len(walls) + 1, "x": round(x, 3), "openings": openings})
    cylinders = []
    for _ in range(int(rng.integers(cfg.n_cylinders[0], cfg.n_cylinders[1] + 1))):
        r = float(rng.uniform(*cfg.cylinder_radius))
        x = float(rng.uniform(lo, hi))
        if any(abs(x - w) < r + 0.8 for w in xs_w):
            continue  # keep cylinders out of the wall planes
        cylinders.append(
            {
                "id": len(cylinders) + 1,
                "x": round(x, 3),
                "y": round(float(rng.uniform(-half, half)), 3),
                "radius": round(r, 3),
            }
        )
    return {
        "corridor": {"length": cfg.length, "width": cfg.width, "height": cfg.height},
        "start": {"x": cfg.start_x, "y": 0.0, "z": cfg.start_z, "yaw_deg": 0.0},
        "cylinders": cylinders,
        "walls": walls,
    }


def generate_world(seed: int, config: GeneratorConfig | None = None) -> World:
    """A random solvable world, the same for the same seed and config (named ``random:<seed>``).

    Raises WorldError if no solvable world turned up in max_attempts draws.
    """
    cfg = config if config is not None else GeneratorConfig()
    rng = np.random.default_rng(seed)
    name = f"random:{seed}"
    for _ in range(cfg.max_attempts):
        data = _draw(rng, cfg)
        data["name"] = name
        data["description"] = f"generated by uav_sim.generator with seed {seed}"
        try:
            world = world_from_dict(data, source=name)
        except WorldError:
            continue
        if cfg.require_blocked_lines:
            edge = cfg.width / 2 - world.drone_radius - 0.05
            if any(straight_line_free(world, y) for y in (0.0, edge, -edge)):
                continue
        if free_path(world, cfg.grid_resolution, cfg.grid_margin) is not None:
            return world
    raise WorldError(f"{name}: field 'seed': no solvable world in {cfg.max_attempts} attempts")
