"""The previous-command state (EncoderConfig.state_layout heading_command, EnvConfig.state_command) is
the same in training and in flight: the env dacsac train builds, the env dacsac eval builds from the
payload, the state policy_node's gate (dacsac_policy.gate.decide) hands the actor, and what the ROS
trainer's SimSession learns from the topics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dacsac_policy.gate import decide
from dacsac_policy.policy import Policy
from dacsac_trainer.assembler import StepRecord
from dacsac_trainer.config import ConfigError, TrainConfig
from dacsac_trainer.learner import Learner
from dacsac_trainer.rollout import flight_overrides, make_env
from dacsac_trainer.session import SessionSettings, SimSession
from toy_env import small_overrides

T0, DT = 10**9, 250_000_000
COMMAND = {"state_layout": "heading_command", "state_dim": 4}


def _config(mode: str = "continuous") -> TrainConfig:
    small = small_overrides()
    small["network"]["encoder"].update(COMMAND)
    small.update({"action_mode": mode, "env": {"state_command": True, "image_width": 32, "image_height": 32}})
    return TrainConfig().with_overrides(small)


class Recording:
    """A Policy whose act() records the state it was handed."""

    def __init__(self, policy: Policy) -> None:
        self.policy, self.states = policy, []
        self.config, self.classified = policy.config, policy.classified

    def act(self, depth, state, deterministic=True):
        self.states.append(np.asarray(state, dtype=np.float32))
        return self.policy.act(depth, state, deterministic=deterministic)

    def twist(self, action):
        return self.policy.twist(action)


def _yaw(q) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
def test_gate_env_and_session_see_the_same_command_state(mode: str) -> None:
    cfg = _config(mode)
    env = make_env(cfg, "env1", None, 0)
    learner = Learner.from_env(env, cfg, seed=0)
    payload_policy = Policy.from_weights(learner.actor_weights()[1])
    assert payload_policy.config.encoder.state_layout == "heading_command"
    eval_env = make_env(cfg.with_overrides(flight_overrides(payload_policy, TrainConfig())), "env1", None, 0)
    assert eval_env.config.state_command and eval_env.config.state_dim == 4
    policy = Recording(payload_policy)
    obs, _ = env.reset(seed=4)
    goal = env.unwrapped._core.goal
    session = SimSession("sim0", learner.actor_config.action_low, learner.actor_config.action_high,
                         SessionSettings(), discrete_actions=learner.discrete_actions, command_state=True)
    session.set_goal(float(goal[0]), float(goal[1]))
    session.begin_reset(now=0.0)
    session.reset_accepted(0, now=0.0)
    last, env_states, n = (0.0, 0.0), [], 6
    for k in range(n + 1):
        st = env.unwrapped.drone_state()
        pose = (st.position[0], st.position[1], _yaw(st.orientation))
        stamp, done = T0 + k * DT, k == n
        record = StepRecord(0, k, terminated=done, outcome="arrived" if done else "running")
        session.add_step_info(stamp, record, 0.0)
        session.add_depth(stamp, obs["depth"][0])
        session.add_odom(stamp, *pose)
        env_states.append(obs["state"].copy())
        if done:
            break
        d = decide(policy, obs["depth"][0], pose, (float(goal[0]), float(goal[1])), True, 5.0, 5.0,
                   last_command=last)  # what policy_node does, with the command it last published
        assert policy.states[-1] == pytest.approx(obs["state"], abs=1e-5), k  # flight state == training state
        action = policy.policy.act(obs["depth"][0], obs["state"])
        last = d.command
        assert session.add_command(stamp, *d.command)
        obs, *_ = env.step(action)
        assert obs["state"][2:] == pytest.approx(last, abs=1e-6)  # the env's record of what it flew
    ep = session.poll(1.0)
    assert ep is not None and ep.length == n
    for k, t in enumerate(ep.transitions):  # what the ROS trainer learns is what the env observed
        assert t.obs["state"] == pytest.approx(env_states[k], abs=1e-5)
        assert t.next_obs["state"] == pytest.approx(env_states[k + 1], abs=1e-5)
    learner.observe_episode(ep.transitions, True)  # a 4-long state is what the learner takes


def test_a_session_leaves_out_a_transition_whose_previous_command_is_missing() -> None:
    s = SimSession("sim0", [0.5, -1.0], [2.0, 1.0], SessionSettings(flush_s=0.0), command_state=True)
    s.set_goal(50.0, 0.0)
    s.begin_reset(now=0.0)
    s.reset_accepted(0, now=0.0)
    for k in range(4):
        stamp, done = T0 + k * DT, k == 3
        record = StepRecord(0, k, terminated=done, outcome="arrived" if done else "running")
        s.add_step_info(stamp, record, 0.0)
        s.add_depth(stamp, np.full((4, 4), 3.0, dtype=np.float32))
        s.add_odom(stamp, 0.0, 0.0, 0.0)
        if k != 1 and not done:  # step 1's command never arrives
            s.add_command(stamp, 1.0 + k, 0.1 * k)
    ep = s.poll(10.0)
    assert ep is not None
    assert [t.step for t in ep.transitions] == [0]  # step 1 has no command, step 2 no previous one
    assert ep.transitions[0].obs["state"][2:].tolist() == [0.0, 0.0]


def test_layout_and_state_must_agree() -> None:
    with pytest.raises(ConfigError, match="go together"):
        TrainConfig().with_overrides({"env": {"state_command": True}})
    with pytest.raises(ConfigError, match="go together"):
        TrainConfig().with_overrides({"network": {"encoder": COMMAND}})
    from dacsac_policy.network_config import EncoderConfig

    with pytest.raises(ValueError, match="does not fit state_layout"):
        EncoderConfig(state_layout="heading_command", state_dim=2)
    with pytest.raises(ValueError, match="state_layout must be one of"):
        EncoderConfig(state_layout="heading_and_more")
