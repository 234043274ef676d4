"""Analytic geometry of a World: signed clearance of points to every solid (the fast collision path).

All in the world frame ``odom``, metres. The solids are the corridor shell (floor, ceiling, side
walls, end walls), the vertical cylinders and the boxes that walls decompose into.
The PyBullet scene (scene.py) holds the same solids; tests check the two agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uav_sim.model import World


@dataclass(frozen=True)
class WorldArrays:
    """A World's primitives packed as arrays for vectorized queries.

    cyl: (K, 4) columns x, y, radius, height. box: (B, 6) columns x_min, x_max, y_min, y_max, z_min, z_max.
    dims: (length, width, height) of the corridor.
    """

    cyl: NDArray[np.float64]
    box: NDArray[np.float64]
    dims: tuple[float, float, float]


def world_arrays(world: World) -> WorldArrays:
    """Packed arrays of a world (cached on the world object)."""
    cached = world.__dict__.get("_arrays")
    if cached is not None:
        return cached
    cyl = np.array([[c.x, c.y, c.radius, c.height] for c in world.cylinders], dtype=np.float64).reshape(-1, 4)
    box = np.array(
        [[b.x_min, b.x_max, b.y_min, b.y_max, b.z_min, b.z_max] for b in world.boxes], dtype=np.float64
    ).reshape(-1, 6)
    c = world.corridor
    arrays = WorldArrays(cyl=cyl, box=box, dims=(c.length, c.width, c.height))
    object.__setattr__(world, "_arrays", arrays)
    return arrays


def solid_distances(world: World, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                                 NDArray[np.float64]]:
    """Signed distances (m) of points (M, 3) to each kind of solid: (shell (M,), cylinders (M, K),
    boxes (M, B)) in the order of world.cylinders / world.boxes; negative inside a solid."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    a = world_arrays(world)
    length, width, height = a.dims
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    half = width / 2.0
    shell = np.minimum.reduce([x, length - x, y + half, half - y, z, height - z])
    cyl = np.empty((len(p), 0))
    box = np.empty((len(p), 0))
    if len(a.cyl):
        dx = x[:, None] - a.cyl[None, :, 0]
        dy = y[:, None] - a.cyl[None, :, 1]
        dr = np.hypot(dx, dy) - a.cyl[None, :, 2]
        dz = z[:, None] - a.cyl[None, :, 3]
        outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        inside = np.minimum(np.maximum(dr, dz), 0.0)
        cyl = outside + inside
    if len(a.box):
        centre = np.stack(
            [a.box[:, 0] + a.box[:, 1], a.box[:, 2] + a.box[:, 3], a.box[:, 4] + a.box[:, 5]], 1
        )
        half_ext = np.stack(
            [a.box[:, 1] - a.box[:, 0], a.box[:, 3] - a.box[:, 2], a.box[:, 5] - a.box[:, 4]], 1
        )
        q = np.abs(p[:, None, :] - centre[None] / 2.0) - half_ext[None] / 2.0
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=2)
        inside = np.minimum(q.max(axis=2), 0.0)
        box = outside + inside
    return shell, cyl, box


def clearance(world: World, points: ArrayLike) -> NDArray[np.float64]:
    """Distance (m) from each point (M, 3) to the nearest solid surface; negative inside a solid.

    A sphere of radius r centred at the point touches something iff clearance < r.
    """
    shell, cyl, box = solid_distances(world, points)
    d = shell
    if cyl.shape[1]:
        d = np.minimum(d, cyl.min(axis=1))
    if box.shape[1]:
        d = np.minimum(d, box.min(axis=1))
    return d


def collides(world: World, points: ArrayLike, radius: float | None = None) -> NDArray[np.bool_]:
    """True where a sphere of `radius` (default: the world's drone radius) at each point touches a solid."""
    r = world.drone_radius if radius is None else radius
    return clearance(world, points) < r
