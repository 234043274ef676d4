"""EnvConfig.state_command: the observation's state carries the command flown in the previous step."""

import math

import numpy as np
import pytest
from uav_sim.env import CorridorEnv, EnvConfig
from uav_sim.vector_env import CorridorVectorEnv


def test_the_state_carries_the_previous_clipped_command_and_restarts_at_zero():
    cfg = EnvConfig(state_command=True)
    assert cfg.state_dim == 4 and EnvConfig().state_dim == 2
    env = CorridorEnv("env1", seed=3, config=cfg)
    obs, _ = env.reset(seed=3)
    assert obs["state"].shape == (4,) and obs["state"][2:].tolist() == [0.0, 0.0]
    assert env.observation_space.contains(obs)
    heading = obs["state"][:2].copy()
    obs, *_ = env.step(np.array([1.5, 0.3]))
    assert obs["state"][2:] == pytest.approx([1.5, 0.3])
    assert env.observation_space.contains(obs)
    assert np.isclose(np.hypot(*obs["state"][:2]), 1.0)  # still the heading error's cos and sin
    obs, *_ = env.step(np.array([9.0, -5.0]))  # clipped to the bounds, as flown
    assert obs["state"][2:] == pytest.approx([cfg.v_max, -cfg.yaw_rate_max])
    obs, _ = env.reset(seed=3)
    assert obs["state"][2:].tolist() == [0.0, 0.0] and obs["state"][:2] == pytest.approx(heading)


def test_the_heading_part_is_the_default_state_and_the_vector_env_agrees():
    plain = CorridorEnv("env1", seed=5, config=EnvConfig())
    withcmd = CorridorEnv("env1", seed=5, config=EnvConfig(state_command=True))
    vec = CorridorVectorEnv(2, "env1", seed=5, config=EnvConfig(state_command=True))
    a, _ = plain.reset(seed=5)
    b, _ = withcmd.reset(seed=5)
    vec.reset(seed=5)
    action = np.array([1.0, -0.2])
    for _ in range(4):
        a, *_ = plain.step(action)
        b, *_ = withcmd.step(action)
        vo, *_ = vec.step(np.stack([action, action]))
    assert b["state"][:2] == pytest.approx(a["state"])
    assert vo["state"].shape == (2, 4) and vo["state"][0, 2:] == pytest.approx(action)


def test_discrete_actions_put_their_table_twist_in_the_state():
    cfg = EnvConfig(state_command=True, action_mode="discrete")
    env = CorridorEnv("env1", seed=1, config=cfg)
    env.reset(seed=1)
    obs, *_ = env.step(1)  # turn left
    v, w = cfg.discrete_table()[1]
    assert obs["state"][2:] == pytest.approx([v, w])
    assert math.isclose(w, cfg.yaw_rate_max)


def test_state_command_needs_the_state():
    with pytest.raises(ValueError, match="state_command needs include_state"):
        EnvConfig(state_command=True, include_state=False)
