"""CorridorEnv: gymnasium contract, terminal cases end to end, seeded replay, action handling."""

import math

import gymnasium as gym
import numpy as np
import pytest
import uav_sim
from gymnasium.utils.env_checker import check_env
from uav_sim.env import CorridorEnv, EnvConfig
from uav_sim.task import RewardConfig, heading_error


@pytest.mark.filterwarnings("ignore:.*recommend using a symmetric and normalized space.*")
def test_registered_and_check_env():
    env = gym.make(uav_sim.ENV_ID, world="env1", obstacle_order="12345", seed=0)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset()
    assert obs["depth"].shape == (1, 64, 64) and obs["depth"].dtype == np.float32
    assert obs["state"].shape == (2,) and obs["state"].dtype == np.float32
    assert set(info) >= {"outcome", "distance_to_goal", "step", "position", "yaw"}
    env.close()


def test_check_env_plain_box_and_discrete():
    env = CorridorEnv("env2", seed=1, config=EnvConfig(include_state=False, action_mode="discrete"))
    check_env(env, skip_render_check=True)
    assert isinstance(env.action_space, gym.spaces.Discrete) and env.action_space.n == 3
    obs, _ = env.reset()
    assert obs.shape == (1, 64, 64)


def test_action_space_bounds():
    env = CorridorEnv("env1")
    np.testing.assert_allclose(env.action_space.low, [0.5, -math.radians(60)], rtol=1e-6)
    np.testing.assert_allclose(env.action_space.high, [2.0, math.radians(60)], rtol=1e-6)


def _fly(env, action, limit=1000):
    total, info = 0.0, {}
    for _ in range(limit):
        _, r, term, trunc, info = env.step(action)
        total += r
        if term or trunc:
            return total, info, term, trunc
    raise AssertionError("episode did not end")


def test_collision_ends_episode_straight_into_env1():
    env = CorridorEnv("env1", seed=0)
    env.reset()
    _, info, term, trunc = _fly(env, np.array([2.0, 0.0]))
    assert info["outcome"] == "collision" and term and not trunc


def test_arrival_in_an_empty_corridor(tmp_path):
    p = tmp_path / "empty.yaml"
    p.write_text("name: empty\nstart: {x: 50.0}\n")
    env = CorridorEnv(str(p), seed=3, config=EnvConfig(start_jitter_yaw_deg=0.0))
    env.reset()
    _, info, term, _ = _fly(env, np.array([2.0, 0.0]))
    assert info["outcome"] == "arrived" and term
    assert 54.0 <= info["position"][0] <= 55.0


def test_max_steps_truncates_with_penalty(tmp_path):
    p = tmp_path / "empty.yaml"
    p.write_text("name: empty\nstart: {x: 2.0}\n")
    env = CorridorEnv(str(p), seed=0, config=EnvConfig(max_steps=3))
    env.reset()
    rewards = [env.step(np.array([0.5, 0.0]))[1] for _ in range(2)]
    _, r, term, trunc, info = env.step(np.array([0.5, 0.0]))
    assert info["outcome"] == "max_steps" and trunc and not term and info["step"] == 3
    x, y, _ = info["position"]
    d = info["distance_to_goal"]
    expected = -20.0 - 0.01 * d + math.cos(heading_error(x, y, info["yaw"], (54.5, 0.0)))
    assert r == pytest.approx(expected, abs=1e-9)
    assert all(abs(rr) < 2 for rr in rewards)


def test_height_overrun_from_a_gust(tmp_path):
    from uav_sim.dynamics import DynamicsConfig

    p = tmp_path / "empty.yaml"
    p.write_text("name: empty\nstart: {x: 2.0}\n")
    cfg = EnvConfig(dynamics=DynamicsConfig(gust_probability=1.0, gust_speed_std=3.0, gust_rejection_tau=0.0))
    env = CorridorEnv(str(p), seed=0, config=cfg)
    env.reset()
    _, info, term, _ = _fly(env, np.array([1.0, 0.0]))
    assert info["outcome"] == "height_overrun" and term


def test_running_step_reward_matches_formula():
    env = CorridorEnv("env1", seed=5, config=EnvConfig(reward=RewardConfig(progress_weight=0.5)))
    env.reset()
    d0 = env.reset()[1]["distance_to_goal"]
    _, r, _, _, info = env.step(np.array([1.5, 0.2]))
    x, y, _ = info["position"]
    err = heading_error(x, y, info["yaw"], env.world.goal[:2])
    d = info["distance_to_goal"]
    assert r == pytest.approx(-0.01 * d + math.cos(err) + 0.5 * (d0 - d), abs=1e-9)


def test_seeded_replay_is_exact_and_seeds_differ():
    def run(seed):
        env = CorridorEnv("env3", config=EnvConfig())
        obs, _ = env.reset(seed=seed)
        out = [obs["depth"].copy()]
        rng = np.random.default_rng(7)
        for _ in range(30):
            obs, _, term, trunc, info = env.step(rng.uniform([0.5, -1.0], [2.0, 1.0]))
            out.append(obs["depth"].copy())
            if term or trunc:
                break
        return np.stack(out), info["position"]

    a, pa = run(11)
    b, pb = run(11)
    _, pc = run(12)
    assert np.array_equal(a, b) and pa == pb
    assert pa != pc


def test_successive_resets_differ():
    env = CorridorEnv("env1", seed=0)
    starts = {env.reset()[1]["position"] for _ in range(5)}
    assert len(starts) == 5


def test_nan_action_hovers_and_counts():
    env = CorridorEnv("env1", seed=0)
    env.reset()
    env.step(np.array([2.0, 0.0]))
    p0 = np.array(env.drone_state().position)
    for _ in range(4):
        _, _, _, _, info = env.step(np.array([np.nan, np.inf]))
    assert info["invalid_actions"] == 4
    assert np.linalg.norm(np.array(info["position"][:2]) - p0[:2]) < 0.6  # decelerates to a stop
    assert env.drone_state().linear_velocity[0] == pytest.approx(0.0, abs=0.1)


def test_out_of_range_action_is_clipped():
    env = CorridorEnv("env1", seed=0, config=EnvConfig(dynamics=_quiet()))
    env.reset()
    for _ in range(8):
        env.step(np.array([50.0, 10.0]))
    st = env.drone_state()
    assert st.yaw_rate == pytest.approx(math.radians(60), abs=1e-3)
    assert np.linalg.norm(st.linear_velocity[:2]) == pytest.approx(2.0, abs=1e-3)


def _quiet():
    from uav_sim.dynamics import DynamicsConfig

    return DynamicsConfig(speed_noise_std=0.0, yaw_rate_noise_std=0.0, gust_probability=0.0)


def test_drone_state_quaternion_and_velocity():
    env = CorridorEnv("env1", seed=0, config=EnvConfig(dynamics=_quiet()))
    env.reset()
    for _ in range(4):
        env.step(np.array([1.0, 0.0]))
    st = env.drone_state()
    qx, qy, qz, qw = st.orientation
    yaw = env.unwrapped._core.drones.yaw[0]
    assert (qx, qy) == (0.0, 0.0) and math.atan2(2 * qw * qz, 1 - 2 * qz * qz) == pytest.approx(yaw)
    vx, vy, _ = st.linear_velocity
    assert math.atan2(vy, vx) == pytest.approx(yaw) and math.hypot(vx, vy) == pytest.approx(1.0, abs=0.02)


def test_reset_can_switch_worlds():
    env = CorridorEnv("env1", seed=0)
    env.reset()
    assert env.world.name == "env1"
    env.reset(options={"world": "env2", "obstacle_order": "53412"})
    assert env.world.name == "env2" and env.world.obstacle_order == "53412"
    env.reset(options={"obstacle_order": "12345"})
    assert [w.id for w in env.world.walls] == [1, 2, 3, 4, 5]


def test_import_is_light():
    import subprocess
    import sys
    from pathlib import Path

    code = "import sys, uav_sim; print('pybullet' in sys.modules, 'torch' in sys.modules)"
    pkg = str(Path(uav_sim.__file__).resolve().parents[1])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=pkg, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_pybullet_renderer_env_matches_analytic():
    cfg_p = EnvConfig(renderer="pybullet", collision="pybullet")
    env_p, env_a = CorridorEnv("env3", seed=2, config=cfg_p), CorridorEnv("env3", seed=2)
    op, _ = env_p.reset()
    oa, _ = env_a.reset()
    for _ in range(6):
        op, *_ = env_p.step(np.array([1.5, 0.3]))
        oa, *_ = env_a.step(np.array([1.5, 0.3]))
    err = np.abs(op["depth"] - oa["depth"])
    assert np.median(err) < 0.005 and (err < 0.05).mean() > 0.97
    np.testing.assert_array_equal(op["state"], oa["state"])
    env_p.close()


def test_episode_trajectory_for_topview():
    env = CorridorEnv("env1", seed=0)
    env.reset()
    for _ in range(5):
        env.step(np.array([1.0, 0.0]))
    tr = env.trajectory
    assert tr.shape == (6, 2) and tr[-1, 0] > tr[0, 0]


def test_env_config_from_mappings():
    cfg = EnvConfig.from_dict(
        {
            "max_steps": 300,
            "reward": {"progress_weight": 0.5},
            "depth_noise": {"std_m": 0.01},
            "discrete_actions": [[1.0, 0.0], [0.5, 1.0], [0.5, -1.0]],
        }
    )
    assert cfg.max_steps == 300 and cfg.reward.progress_weight == 0.5 and cfg.reward.collision == -30.0
    assert cfg.depth_noise.std_m == 0.01 and cfg.discrete_table()[1] == (0.5, 1.0)
    with pytest.raises(ValueError, match="max_step"):
        EnvConfig.from_dict({"max_step": 3})
    with pytest.raises(ValueError, match=r"EnvConfig\.reward"):
        EnvConfig(reward={"arrival_bonus": 1.0})
    with pytest.raises(ValueError, match="renderer"):
        EnvConfig(renderer="opengl")
