"""Free paths at the drone's size: can the drone get from its start to the safety zone at all?

A 2D occupancy grid of the flight plane (z = start altitude) is marked blocked where the drone sphere
(radius + margin) would touch a solid (geometry.clearance), and a breadth-first search (8-connected,
no corner cutting) must connect the start cell with a free cell inside the safety-zone footprint.
When it cannot, ``path_blockers`` names the obstacles on the border of the region the drone can
reach: the walls and cylinders that close the corridor.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from uav_sim.geometry import solid_distances
from uav_sim.model import World, WorldError, wall_boxes

_MOVES = ((1, 0), (0, 1), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))
MAX_NAMED = 6  # blockers named in one message


def occupancy_grid(world: World, resolution: float = 0.1, margin: float = 0.05, z: float | None = None):
    """Blocked cells of the flight plane: (grid (nx, ny) bool, xs (nx,), ys (ny,)) of cell centres."""
    xs, ys, pts = _plane(world, resolution, z)
    shell, cyl, box = solid_distances(world, pts)
    d = shell
    for part in (cyl, box):
        if part.shape[1]:
            d = np.minimum(d, part.min(axis=1))
    return (d < world.drone_radius + margin).reshape(len(xs), len(ys)), xs, ys


def _plane(world: World, resolution: float, z: float | None):
    c = world.corridor
    xs = np.arange(resolution / 2, c.length, resolution)
    ys = np.arange(-c.width / 2 + resolution / 2, c.width / 2, resolution)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    zz = np.full(gx.size, world.start.z if z is None else z)
    return xs, ys, np.column_stack([gx.ravel(), gy.ravel(), zz])


def _search(world: World, blocked: NDArray[np.bool_], xs: NDArray[np.float64], ys: NDArray[np.float64]):
    """BFS from the start cell: (parent (nx, ny) int64, -1 = not reached; goal cell or None)."""
    nx, ny = blocked.shape
    si = int(np.clip(np.searchsorted(xs, world.start.x), 0, nx - 1))
    sj = int(np.clip(np.searchsorted(ys, world.start.y), 0, ny - 1))
    parent = np.full(blocked.shape, -1, dtype=np.int64)
    if blocked[si, sj]:
        return parent, None, (si, sj)
    z = world.safety_zone
    goal = np.zeros_like(blocked)
    goal[np.ix_((xs >= z.x_min) & (xs <= z.x_max), (ys >= z.y_min) & (ys <= z.y_max))] = True
    goal &= ~blocked
    parent[si, sj] = si * ny + sj
    queue = deque([(si, sj)])
    while queue:
        i, j = queue.popleft()
        if goal[i, j]:
            return parent, (i, j), (si, sj)
        for di, dj in _MOVES:
            a, b = i + di, j + dj
            if 0 <= a < nx and 0 <= b < ny and parent[a, b] < 0 and not blocked[a, b]:
                if di and dj and (blocked[i + di, j] or blocked[i, j + dj]):
                    continue  # no corner cutting
                parent[a, b] = i * ny + j
                queue.append((a, b))
    return parent, None, (si, sj)


def free_path(world: World, resolution: float = 0.1, margin: float = 0.05) -> NDArray[np.float64] | None:
    """A collision-free 8-connected grid path (N, 2) of xy points (m) from start to safety zone, or None."""
    blocked, xs, ys = occupancy_grid(world, resolution, margin)
    parent, hit, _start = _search(world, blocked, xs, ys)
    if hit is None:
        return None
    ny = blocked.shape[1]
    path = []
    k = hit[0] * ny + hit[1]
    while True:
        a, b = divmod(k, ny)
        path.append((xs[a], ys[b]))
        if k == parent[a, b]:
            break
        k = parent[a, b]
    return np.array(path[::-1])


def _names(world: World) -> list[str]:
    """A name per cylinder, then per box (named by the wall it belongs to), in solid_distances order."""
    names = [f"cylinder {c.id} (x = {c.x:.2f} m, y = {c.y:.2f} m, r = {c.radius:.2f} m)"
             for c in world.cylinders]
    for w in world.walls:
        names += [f"wall {w.id} (x = {w.x:.2f} m)"] * len(wall_boxes(w, world.corridor))
    return names


def _dilate(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """mask grown by one cell in all 8 directions."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    rows = out.copy()
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]
    return out


def _flood(free: NDArray[np.bool_], seeds: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Free cells 4-connected to the seed cells."""
    reached = seeds & free
    queue = deque(zip(*np.nonzero(reached), strict=True))
    nx, ny = free.shape
    while queue:
        i, j = queue.popleft()
        for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < nx and 0 <= b < ny and free[a, b] and not reached[a, b]:
                reached[a, b] = True
                queue.append((a, b))
    return reached


def path_blockers(world: World, resolution: float = 0.1, margin: float = 0.05) -> list[str]:
    """The obstacles that close the way (empty when a free path exists), ordered along x.

    An obstacle is named when the cells it blocks border both the region the drone reaches from its
    start and the free region around the safety zone (a wall without a wide enough opening, the
    cylinders that fill a gap); when no single barrier separates the two (several closed walls in a
    row), the obstacles between the reached region and any free cell it cannot reach are named.
    """
    xs, ys, pts = _plane(world, resolution, None)
    shell, cyl, box = solid_distances(world, pts)
    per_solid = np.concatenate([cyl, box], axis=1)  # (M, K + B)
    limit = world.drone_radius + margin
    d = np.minimum(shell, per_solid.min(axis=1)) if per_solid.shape[1] else shell
    shape = (len(xs), len(ys))
    blocked = (d < limit).reshape(shape)
    parent, hit, start = _search(world, blocked, xs, ys)
    if hit is not None:
        return []
    reached = parent >= 0
    if not reached.any():
        reached[start] = True  # the start cell itself is blocked: name what blocks it
    z = world.safety_zone
    zone = np.zeros(shape, dtype=bool)
    zone[np.ix_((xs >= z.x_min) & (xs <= z.x_max), (ys >= z.y_min) & (ys <= z.y_max))] = True
    goal_side = _flood(~blocked, zone)
    cut_off = ~blocked & ~reached
    names = _names(world)
    touching: dict[str, tuple[bool, float]] = {}
    for k in range(per_solid.shape[1]):
        cells = (per_solid[:, k] < limit).reshape(shape)
        if not cells.any():
            continue
        grown = _dilate(cells)
        if not (grown & reached).any():
            continue
        both = bool((grown & goal_side).any())
        if both or (grown & cut_off).any():
            x0 = float(xs[np.nonzero(cells)[0].min()])
            old = touching.get(names[k], (False, np.inf))
            touching[names[k]] = (old[0] or both, min(old[1], x0))
    barrier = [n for n, (both, _x) in touching.items() if both] or list(touching)
    return sorted(barrier, key=lambda n: touching[n][1])


def check_free_path(world: World, resolution: float = 0.1, margin: float = 0.05) -> None:
    """Raise WorldError, naming the blocking obstacles, when no free path reaches the safety zone."""
    if free_path(world, resolution, margin) is not None:
        return
    blockers = path_blockers(world, resolution, margin)
    size = f"radius {world.drone_radius:g} m + {margin:g} m margin"
    if blockers:
        shown = ", ".join(blockers[:MAX_NAMED])
        more = f" and {len(blockers) - MAX_NAMED} more" if len(blockers) > MAX_NAMED else ""
        why = f"closed by {shown}{more}"
    else:
        why = "the safety zone has no free cell (too close to the corridor walls)"
    raise WorldError(
        f"{world.source or world.name}: field 'walls/cylinders': no free path from the start to the "
        f"safety zone at the drone's size ({size}, flight plane z = {world.start.z:g} m): {why}; set "
        "check_path: false in the file (or load_world(..., check_path=False)) for a deliberately "
        "closed world"
    )
