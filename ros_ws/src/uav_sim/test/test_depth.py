"""Depth backends: the analytic caster agrees with PyBullet's TinyRenderer, batching, noise."""

import zlib

import numpy as np
import pytest
from uav_sim.depth import AnalyticDepthCamera, CameraConfig, DepthNoise
from uav_sim.geometry import clearance
from uav_sim.scene import PyBulletDepthCamera, Scene
from uav_sim.world import load_world, world_from_dict

WORLDS = [("env1", None), ("env2", "12345"), ("env2", "45231"), ("env3", None), ("random:3", None)]


def random_poses(world, rng, n):
    """Collision-free level poses inside the corridor."""
    out = []
    half = world.corridor.width / 2
    while len(out) < n:
        p = np.array(
            [
                rng.uniform(0.5, world.corridor.length - 0.5),
                rng.uniform(-half + 0.4, half - 0.4),
                rng.uniform(0.6, 4.4),
            ]
        )
        if clearance(world, p[None])[0] > world.drone_radius:
            out.append((p, rng.uniform(-np.pi, np.pi)))
    return out


def assert_agree(da, dp, max_range):
    """Hit masks agree on >= 99 % of pixels; depth agrees within 2 cm + 1 % on >= 97 % of pixels
    (the rest are silhouette pixels where rasterization and exact rays pick different surfaces) and the
    median error is under 5 mm (cylinder tessellation)."""
    ha, hp = da < max_range - 1e-3, dp < max_range - 1e-3
    assert (ha == hp).mean() >= 0.99
    err = np.abs(da.astype(np.float64) - dp)
    assert (err <= 0.02 + 0.01 * da).mean() >= 0.97
    assert np.median(err) < 0.005


@pytest.mark.parametrize(("name", "order"), WORLDS)
def test_backends_agree_on_random_poses(name, order):
    world = load_world(name, order)
    cfg = CameraConfig()
    analytic = AnalyticDepthCamera(world, cfg)
    scene = Scene(world)
    pyb = PyBulletDepthCamera(scene, cfg)
    rng = np.random.default_rng(zlib.crc32(f"{name}/{order}".encode()))  # same poses every run
    poses = random_poses(world, rng, 6)
    for p, yaw in poses:
        assert_agree(analytic.render(p, yaw), pyb.render(p, yaw), cfg.max_range)
    scene.close()


def test_backends_agree_non_square_and_partial_height_obstacles():
    world = world_from_dict(
        {
            "name": "partial",
            "start": {"x": 2.0},
            "cylinders": [{"x": 8.0, "y": 1.0, "height": 1.2}, {"x": 9.0, "y": -2.0, "radius": 0.8}],
            "walls": [{"x": 14.0, "openings": [{"y_min": -1.0, "y_max": 1.5, "z_min": 1.0, "z_max": 2.5}]}],
        }
    )
    cfg = CameraConfig(width=48, height=32, hfov_deg=100.0, max_range=15.0)
    analytic = AnalyticDepthCamera(world, cfg)
    scene = Scene(world)
    pyb = PyBulletDepthCamera(scene, cfg)
    for p, yaw in [
        ([2.0, 0.0, 1.5], 0.0),
        ([5.0, 0.5, 2.2], 0.2),
        ([6.0, -0.5, 1.0], -0.3),
        ([11.0, 0.0, 3.8], 0.1),
    ]:
        da, dp = analytic.render(p, yaw), pyb.render(p, yaw)
        assert da.shape == (32, 48)
        assert_agree(da, dp, cfg.max_range)
    scene.close()


def test_metric_z_depth_of_a_wall_straight_ahead():
    world = load_world("env2")
    cam = AnalyticDepthCamera(world)
    d = cam.render([2.0, 0.0, 1.5], 0.0)
    # wall 1 at x = 9 has its near face at 8.9 m; its opening is at y in [1.5, 3.5]
    # z-depth is constant over a plane facing the camera, whatever the column
    col_right = d[26:36, 36:52]
    assert np.allclose(col_right, 6.9, atol=1e-5)
    assert d.max() <= cam.config.max_range and d.dtype == np.float32


def test_no_return_reads_max_range():
    world = world_from_dict({"name": "long", "corridor": {"length": 200.0}, "start": {"x": 2.0}})
    cam = AnalyticDepthCamera(world, CameraConfig(max_range=20.0))
    d = cam.render([2.0, 0.0, 2.5], 0.0)
    assert d[31:33, 31:33].min() == pytest.approx(20.0)  # straight ahead: the far wall is 198 m away


def test_batched_equals_single():
    world = load_world("env3")
    cam = AnalyticDepthCamera(world)
    rng = np.random.default_rng(0)
    poses = random_poses(world, rng, 16)
    pos = np.stack([p for p, _ in poses])
    yaw = np.array([y for _, y in poses])
    batch = cam.render_batch(pos, yaw)
    assert batch.shape == (16, 64, 64)
    for k in range(16):
        np.testing.assert_array_equal(batch[k], cam.render(pos[k], yaw[k]))


def test_noise_is_seeded_and_bounded():
    world = load_world("env1")
    d = AnalyticDepthCamera(world).render([2.0, 0.0, 1.5], 0.0)
    noise = DepthNoise(std_m=0.05, std_rel=0.01, dropout=0.1)
    a = noise.apply(d, np.random.default_rng(3), 20.0)
    b = noise.apply(d, np.random.default_rng(3), 20.0)
    c = noise.apply(d, np.random.default_rng(4), 20.0)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.min() >= 0.0 and a.max() <= 20.0
    assert 0.05 < (a == 0.0).mean() < 0.15
    assert DepthNoise().apply(d, np.random.default_rng(0), 20.0) is d


def test_clustered_holes_cover_the_requested_share():
    noise = DepthNoise(holes=0.1, hole_size=0.3)
    depth = np.full((1, 64, 64), 5.0, dtype=np.float32)
    shares = []
    for seed in range(200):
        out = noise.apply(depth, np.random.default_rng(seed), 20.0)
        holes = out[0] == 0.0
        shares.append(holes.mean())
        if holes.any():  # holes are rectangles: every hole pixel has a hole neighbour (no salt)
            rows, cols = np.nonzero(holes)
            assert rows.max() - rows.min() >= 4 or cols.max() - cols.min() >= 4
    assert 0.06 < float(np.mean(shares)) <= 0.1  # overlaps make it a little less than requested
    again = noise.apply(depth, np.random.default_rng(7), 20.0)
    np.testing.assert_array_equal(again, noise.apply(depth, np.random.default_rng(7), 20.0))
    with pytest.raises(ValueError, match="shares"):
        DepthNoise(holes=1.5)
