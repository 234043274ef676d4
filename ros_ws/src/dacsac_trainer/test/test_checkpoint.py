"""Checkpoints: bit-exact round trip, resume reproduces the next update, clear errors."""

import numpy as np
import pytest
import torch
from dacsac_policy.policy import Policy
from dacsac_trainer.checkpoint import CheckpointError, load_learner, save_checkpoint
from dacsac_trainer.learner import Learner
from dacsac_trainer.rollout import run_episode
from toy_env import ToyCorridor


def _flat(d, prefix=""):
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}/{k}"))
    elif isinstance(d, list | tuple):
        for i, v in enumerate(d):
            out.update(_flat(v, f"{prefix}/{i}"))
    else:
        out[prefix] = d
    return out


def _equal(a, b) -> bool:
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    return a == b


def _trained(cfg) -> tuple[Learner, ToyCorridor]:
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg)
    i = 0
    while learner.total_updates == 0 or i < 8:
        res = run_episode(env, lambda o: learner.act(o), seed=i)
        learner.observe_episode(res.transitions, res.success)
        i += 1
    return learner, env


def test_round_trip_is_bit_exact_and_resume_reproduces_next_update(small_config, tmp_path):
    learner, env = _trained(small_config)
    path = save_checkpoint(learner, tmp_path / "ck.pt", extra={"episode": 8})
    restored, extra = load_learner(path)
    assert extra == {"episode": 8}
    a, b = _flat(learner.state_dict()), _flat(restored.state_dict())
    assert a.keys() == b.keys()
    for k in a:
        assert _equal(a[k], b[k]), k
    # the same next episode (flown by an outside random policy) and updates on both: identical parameters
    rng = np.random.default_rng(5)
    res = run_episode(env, lambda o: rng.uniform(env.box.low, env.box.high).astype(np.float32), seed=123)
    for lrn in (learner, restored):
        lrn.observe_episode(res.transitions, res.success)
    for p, q in zip(learner.agent.critic.parameters(), restored.agent.critic.parameters(), strict=True):
        assert torch.equal(p, q)
    for p, q in zip(learner.agent.actor.parameters(), restored.agent.actor.parameters(), strict=True):
        assert torch.equal(p, q)
    assert learner.version == restored.version
    # and the same stochastic actions afterwards (RNG states restored)
    obs, _ = env.reset(seed=7)
    np.testing.assert_array_equal(learner.act(obs), restored.act(obs))


def test_checkpoint_without_buffers_and_policy_reads_it(small_config, tmp_path):
    learner, env = _trained(small_config)
    path = save_checkpoint(learner, tmp_path / "nobuf.pt", include_buffers=False)
    restored, _ = load_learner(path)
    assert len(restored.pool) == 0 and restored.version == learner.version
    policy = Policy.from_checkpoint(path)
    obs, _ = env.reset(seed=1)
    np.testing.assert_allclose(
        policy.act(obs["depth"], obs["state"]), learner.act(obs, deterministic=True), rtol=1e-5, atol=1e-6
    )


def test_missing_and_corrupt_checkpoints_raise_clear_errors(small_config, tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_learner(tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x80\x04garbage")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_learner(bad)
    learner, _ = _trained(small_config)
    good = save_checkpoint(learner, tmp_path / "good.pt", include_buffers=False)
    truncated = tmp_path / "trunc.pt"
    truncated.write_bytes(good.read_bytes()[:1000])
    with pytest.raises(CheckpointError):
        load_learner(truncated)
    torch.save({"format": "other"}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="format"):
        load_learner(tmp_path / "other.pt")
