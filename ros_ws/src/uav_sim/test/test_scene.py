"""The PyBullet scene is real and agrees with the analytic geometry used as the fast collision path."""

import numpy as np
import pytest
from uav_sim.env import CorridorEnv, EnvConfig
from uav_sim.geometry import clearance
from uav_sim.scene import Scene
from uav_sim.world import load_world, world_from_dict


@pytest.mark.parametrize("name", ["env1", "env2", "env3"])
def test_contacts_agree_with_analytic_clearance(name):
    world = load_world(name)
    scene = Scene(world)
    rng = np.random.default_rng(1)
    half = world.corridor.width / 2
    pts = np.column_stack(
        [rng.uniform(0, world.corridor.length, 1500), rng.uniform(-half, half, 1500), rng.uniform(0, 5, 1500)]
    )
    # put many points right next to the obstacles so both answers are exercised
    cl = clearance(world, pts)
    pts = pts[np.abs(cl - world.drone_radius) > 0.01][:600]
    analytic = clearance(world, pts) < world.drone_radius
    bullet = scene.touching(pts)
    assert analytic.any() and (~analytic).any()
    np.testing.assert_array_equal(bullet, analytic)
    scene.close()


def test_partial_height_obstacles_agree():
    world = world_from_dict(
        {
            "name": "partial",
            "start": {"x": 2.0},
            "cylinders": [{"x": 8.0, "y": 1.0, "height": 1.2}],
            "walls": [{"x": 14.0, "openings": [{"y_min": -1.0, "y_max": 1.5, "z_min": 1.0, "z_max": 2.5}]}],
        }
    )
    scene = Scene(world)
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(6, 16, 3000), rng.uniform(-2, 3, 3000), rng.uniform(0.3, 3.5, 3000)])
    cl = clearance(world, pts)
    pts = pts[np.abs(cl - world.drone_radius) > 0.01][:500]
    np.testing.assert_array_equal(scene.touching(pts), clearance(world, pts) < world.drone_radius)
    scene.close()


def test_pybullet_collision_backend_gives_the_same_flight():
    actions = np.random.default_rng(0).uniform([0.5, -0.8], [2.0, 0.8], size=(80, 2))

    def fly(collision):
        env = CorridorEnv("env1", seed=4, config=EnvConfig(collision=collision))
        env.reset()
        for a in actions:
            _, r, term, trunc, info = env.step(a)
            if term or trunc:
                break
        env.close()
        return info["outcome"], info["step"], info["position"], r

    assert fly("pybullet") == fly("analytic")


def test_several_scenes_coexist():
    a, b = Scene(load_world("env1")), Scene(load_world("env2"))
    assert a.client._client != b.client._client
    assert a.touching([[12.0, 1.0, 1.5]])[0] and not b.touching([[12.0, 1.0, 1.5]])[0]
    a.close()
    assert not b.touching([[2.0, 0.0, 1.5]])[0]
    b.close()
