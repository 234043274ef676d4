"""Top views render worlds and trajectories coloured by outcome."""

import numpy as np
import pytest
from PIL import Image
from uav_sim.topview import OUTCOME_COLOURS, main, save_topview
from uav_sim.world import load_world


def _has_colour(img, hex_colour, tol=90):
    rgb = np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)])
    return (np.abs(img[:, :, :3].astype(int) - rgb).sum(axis=2) < tol).sum()


def test_topview_with_trajectories(tmp_path):
    world = load_world("env2", "53412")
    xs = np.linspace(2.0, 30.0, 50)
    trajs = [np.column_stack([xs, np.full(50, 3.0)]), np.column_stack([xs, np.full(50, -2.5)])]
    path = save_topview(world, tmp_path / "t.png", trajs, ["arrived", "collision"])
    img = np.asarray(Image.open(path))
    bare = np.asarray(Image.open(save_topview(world, tmp_path / "bare.png")))
    assert img.shape[0] > 200 and img.shape[1] > 800
    for outcome in ("arrived", "collision"):
        colour = OUTCOME_COLOURS[outcome]
        assert _has_colour(img, colour) > _has_colour(bare, colour) + 50
    with pytest.raises(ValueError):
        save_topview(world, tmp_path / "bad.png", trajs, ["arrived"])


def test_topview_cli(tmp_path):
    out = tmp_path / "env3.png"
    assert main(["env3", "-o", str(out)]) == 0
    assert out.stat().st_size > 10_000
