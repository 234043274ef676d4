"""Top views of worlds with optional flown trajectories (the paper's Figs. 5, 7, 9-13).

Drawn in the world frame ``odom`` (x along the corridor to the right, y across it, up on the page),
metres. Walls are dark bars with their openings as gaps (openings that do not span floor to ceiling,
windows, are drawn hatched), cylinders as numbered circles, the start as a triangle pointing along the
start yaw, the safety zone as a green box marked "End". Trajectories are (N, 2) xy arrays coloured by
outcome. Uses matplotlib's Agg canvas directly (no pyplot, no display needed).

Command line: ``python -m uav_sim.topview env2 --order 45231 -o env2_45231.png``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from uav_sim.world import World, load_world

OUTCOME_COLOURS = {
    "arrived": "#2a9d3a",
    "collision": "#d62828",
    "height_overrun": "#f77f00",
    "max_steps": "#7b2cbf",
    "running": "#6c757d",
}


def draw_world(ax, world: World, show_ids: bool = True) -> None:
    """Draw a world's top view into a matplotlib Axes."""
    from matplotlib.patches import Circle, Polygon, Rectangle

    c = world.corridor
    half = c.width / 2
    ax.add_patch(Rectangle((0, -half), c.length, c.width, fill=False, lw=2.0, ec="black"))
    z = world.safety_zone
    ax.add_patch(
        Rectangle(
            (z.x_min, z.y_min),
            z.x_max - z.x_min,
            z.y_max - z.y_min,
            fc="#8fd694",
            ec="#2a9d3a",
            alpha=0.7,
            lw=1.0,
        )
    )
    ax.text(0.5 * (z.x_min + z.x_max), z.y_max - 0.4, "End", ha="center", va="top", fontsize=7, rotation=90)
    for b in world.boxes:
        full = b.z_min <= 1e-9 and b.z_max >= c.height - 1e-9
        ax.add_patch(
            Rectangle(
                (b.x_min, b.y_min),
                b.x_max - b.x_min,
                b.y_max - b.y_min,
                fc="#343a40" if full else "#adb5bd",
                ec="#343a40",
                lw=0.5,
                hatch=None if full else "////",
            )
        )
    for w in world.walls:
        if show_ids:
            ax.text(w.x, half + 0.25, f"W{w.id}", ha="center", va="bottom", fontsize=7)
    for cyl in world.cylinders:
        ax.add_patch(
            Circle(
                (cyl.x, cyl.y),
                cyl.radius,
                fc="#495057" if cyl.height >= c.height - 1e-9 else "#adb5bd",
                ec="black",
                lw=0.5,
            )
        )
        if show_ids:
            ax.text(cyl.x, cyl.y, str(cyl.id), ha="center", va="center", fontsize=5, color="white")
    s = world.start
    tri = np.array([[0.9, 0.0], [-0.5, 0.45], [-0.5, -0.45]])
    rot = np.array([[np.cos(s.yaw), -np.sin(s.yaw)], [np.sin(s.yaw), np.cos(s.yaw)]])
    ax.add_patch(Polygon(tri @ rot.T + [s.x, s.y], closed=True, fc="#1d3557", ec="none"))
    ax.text(s.x, s.y - 0.7, "Start", ha="center", va="top", fontsize=7)
    ax.set_xlim(-1.0, c.length + 1.0)
    ax.set_ylim(-half - 1.0, half + 1.0)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def topview_figure(
    world: World,
    trajectories: Sequence[ArrayLike] = (),
    outcomes: Sequence[str] | None = None,
    title: str | None = None,
    width_in: float = 11.0,
):
    """A matplotlib Figure of the world with trajectories ((N, 2) xy arrays) coloured by outcome."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    c = world.corridor
    fig = Figure(figsize=(width_in, width_in * (c.width + 3.0) / (c.length + 2.0) + 0.6), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    draw_world(ax, world)
    outs = list(outcomes) if outcomes is not None else ["running"] * len(trajectories)
    if len(outs) != len(trajectories):
        raise ValueError("topview: need one outcome per trajectory")
    alpha, lw = (0.9, 1.6) if len(trajectories) <= 10 else (0.35, 0.9)
    for tr, o in zip(trajectories, outs, strict=True):
        xy = np.asarray(tr, dtype=float).reshape(-1, 2)
        ax.plot(xy[:, 0], xy[:, 1], color=OUTCOME_COLOURS.get(str(o), "black"), lw=lw, alpha=alpha)
    if trajectories:
        used = [o for o in OUTCOME_COLOURS if o in {str(x) for x in outs}]
        handles = [
            Line2D([], [], color=OUTCOME_COLOURS[o], label=f"{o} ({sum(str(x) == o for x in outs)})")
            for o in used
        ]
        ax.legend(handles=handles, loc="upper left", fontsize=7, bbox_to_anchor=(0.0, -0.18), ncol=len(used))
    order = f" (order {world.obstacle_order})" if world.obstacle_order else ""
    ax.set_title(title if title is not None else f"{world.name}{order}", fontsize=10)
    fig.tight_layout()
    return fig


def save_topview(
    world: World,
    path: str | Path,
    trajectories: Sequence[ArrayLike] = (),
    outcomes: Sequence[str] | None = None,
    title: str | None = None,
) -> Path:
    """Write the top view as a PNG; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = topview_figure(world, trajectories, outcomes, title)
    FigureCanvasAgg(fig)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Write a top-view PNG of a uav_sim world.")
    p.add_argument("world", help="env1 | env2 | env3 | random:<seed> | path.yaml")
    p.add_argument("--order", default=None, help="obstacle order for worlds with slots, e.g. 45231")
    p.add_argument("-o", "--output", required=True, help="PNG path")
    args = p.parse_args(argv)
    print(save_topview(load_world(args.world, args.order), args.output))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
