"""Weight payloads, the Policy wrapper and TorchScript export."""

import numpy as np
import pytest
import torch
from dacsac_policy.export import export_program, export_torchscript, load_program, load_torchscript
from dacsac_policy.networks import Actor, ActorConfig, EncoderConfig
from dacsac_policy.policy import Policy
from dacsac_policy.weights import WeightsError, decode_weights, encode_weights


def _payload(cfg: ActorConfig, version: int = 1, seed: int = 0) -> bytes:
    torch.manual_seed(seed)
    actor = Actor(cfg)
    return encode_weights(
        actor.state_dict(), {"version": version, "config": cfg.to_dict(), "max_range_m": 10.0}
    )


def test_round_trip_preserves_tensors_and_meta():
    cfg = ActorConfig()
    torch.manual_seed(0)
    actor = Actor(cfg)
    payload = encode_weights(actor.state_dict(), {"version": 7, "config": cfg.to_dict()})
    state, meta = decode_weights(payload)
    assert meta["version"] == 7 and meta["config"] == cfg.to_dict()
    for k, v in actor.state_dict().items():
        assert torch.equal(state[k], v)


@pytest.mark.parametrize("garbage", [b"", b"\x00" * 4, b"not safetensors at all", b"\xff" * 64, 123])
def test_garbage_payload_rejected(garbage):
    with pytest.raises(WeightsError):
        decode_weights(garbage)


def test_truncated_payload_rejected():
    payload = _payload(ActorConfig())
    with pytest.raises(WeightsError):
        decode_weights(payload[: len(payload) // 2])


def test_swap_rejects_shape_mismatch_old_version_and_keeps_weights():
    cfg = ActorConfig()
    policy = Policy.from_weights(_payload(cfg, version=1, seed=0))
    depth = np.full((64, 64), 4.0, dtype=np.float32)
    before = policy.act(depth, (1.0, 0.0))
    other = ActorConfig(encoder=EncoderConfig(feature_dim=32))
    with pytest.raises(WeightsError, match="different actor config"):
        policy.load_weights(_payload(other, version=2))
    # Same config but a tensor of the wrong shape: forge the payload directly.
    state, meta = decode_weights(_payload(cfg, version=3))
    state["fc.0.weight"] = torch.zeros(3, 3)
    with pytest.raises(WeightsError, match="shape"):
        policy.load_weights(encode_weights(state, meta))
    with pytest.raises(WeightsError, match="not newer"):
        policy.load_weights(_payload(cfg, version=1, seed=5))
    # Same network, trained for another camera: refused (the node fitted its crop to this policy's fov).
    state, meta = decode_weights(_payload(cfg, version=5))
    with pytest.raises(WeightsError, match="field of view of 70 x 50 deg"):
        policy.load_weights(encode_weights(state, {**meta, "fov_deg": [70.0, 50.0]}))
    np.testing.assert_array_equal(policy.act(depth, (1.0, 0.0)), before)
    assert policy.load_weights(_payload(cfg, version=4, seed=5)) == 4
    assert not np.array_equal(policy.act(depth, (1.0, 0.0)), before)


def test_policy_act_physical_bounds_and_checkpoint_errors(tmp_path):
    cfg = ActorConfig(action_low=(0.5, -1.0), action_high=(2.0, 1.0))
    policy = Policy.from_weights(_payload(cfg), seed=3)
    depth = np.random.default_rng(0).uniform(0.5, 10, (1, 60, 80)).astype(np.float32)
    for det in (True, False):
        a = policy.act(depth, (0.5, 0.5), deterministic=det)
        assert a.shape == (2,) and a.dtype == np.float32
        assert 0.5 <= a[0] <= 2.0 and -1.0 <= a[1] <= 1.0
    with pytest.raises(WeightsError, match="does not exist"):
        Policy.from_checkpoint(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"corrupt")
    with pytest.raises(WeightsError, match="cannot be read"):
        Policy.from_checkpoint(bad)
    st = tmp_path / "actor.safetensors"
    st.write_bytes(policy.to_weights())
    np.testing.assert_array_equal(
        Policy.from_checkpoint(st).act(depth, (0.5, 0.5)), policy.act(depth, (0.5, 0.5))
    )


def test_discrete_policy_returns_index():
    cfg = ActorConfig(kind="categorical", n_actions=3)
    policy = Policy.from_weights(_payload(cfg))
    a = policy.act(np.full((32, 32), 3.0, dtype=np.float32), (1.0, 0.0), deterministic=False)
    assert isinstance(a, int) and 0 <= a < 3


@pytest.mark.parametrize("kind", ["torchscript", "program"])
def test_export_gives_same_actions(tmp_path, kind):
    cfg = ActorConfig()
    torch.manual_seed(0)
    actor = Actor(cfg)
    with torch.no_grad():  # non-zero gammas so attention is exercised
        actor.encoder.attn1.gamma.fill_(0.3)
        actor.encoder.attn2.gamma.fill_(-0.2)
    policy = Policy(cfg, actor.state_dict(), version=1)
    if kind == "torchscript":
        module = load_torchscript(export_torchscript(policy, tmp_path / "actor.pt"))
    else:
        module = load_program(export_program(policy, tmp_path / "actor.pt2"))
    rng = np.random.default_rng(1)
    for _ in range(5):
        depth = rng.uniform(0.2, 10.0, (64, 64)).astype(np.float32)
        state = rng.normal(size=2).astype(np.float32)
        x, s = policy.prepare(depth, state)
        with torch.no_grad():
            exported = module(x, s)[0].numpy()
        np.testing.assert_allclose(exported, policy.act(depth, state), rtol=1e-5, atol=1e-6)


def test_committed_actor_accepts_pushes_with_float64_bounds():
    """A node started from the committed payload (float32-rounded bounds in its JSON) takes the
    trainer's pushes, whose config the learner builds from float64 bounds (math.radians(60))."""
    import json
    import math
    from pathlib import Path

    committed = Path(__file__).resolve().parents[4] / "models" / "dacsac_env12_actor.safetensors"
    policy = Policy.from_checkpoint(committed)
    assert policy.config.action_high[1] != math.radians(60)  # float32-rounded on the way in
    state = policy.actor.state_dict()
    cfg64 = {**policy.config.to_dict(), "action_low": [0.5, -math.radians(60)],
             "action_high": [2.0, math.radians(60)]}
    assert json.dumps(cfg64) != json.dumps(policy.config.to_dict())  # the texts differ ...
    pushed = encode_weights(state, {"version": policy.version + 1, "config": cfg64, "max_range_m": 20.0})
    assert policy.load_weights(pushed) == policy.version  # ... and the push is still accepted
    other = {**cfg64, "hidden_dim": cfg64["hidden_dim"] * 2}
    with pytest.raises(WeightsError, match="different actor config"):
        policy.load_weights(encode_weights(state, {"version": policy.version + 1, "config": other}))


@pytest.mark.parametrize("kind", ["gaussian", "categorical"])
def test_uniform_exploration_payload_samples_uniform_actions(kind):
    """A payload of a learner in its data-acquisition stage (meta exploration "uniform"): sampled actions
    are uniform over the bounds (or the table), a seeded stream; deterministic ones are the network's;
    a later "policy" payload switches sampling back to the actor."""
    cfg = ActorConfig(kind=kind)
    torch.manual_seed(0)
    actor = Actor(cfg)
    meta = {"version": 0, "config": cfg.to_dict()}
    uniform = encode_weights(actor.state_dict(), {**meta, "exploration": "uniform"})
    policy = Policy.from_weights(uniform, seed=3)
    assert policy.random_actions
    depth = np.full((1, 64, 64), 5.0, np.float32)
    state = np.array([1.0, 0.0], np.float32)
    sampled = [policy.act(depth, state, deterministic=False) for _ in range(400)]
    stream = Policy.from_weights(uniform, seed=3)
    assert all(np.array_equal(a, stream.random_action()) for a in sampled)  # exactly the seeded stream
    net = Policy.from_weights(encode_weights(actor.state_dict(), meta))
    assert not net.random_actions
    assert np.array_equal(policy.act(depth, state), net.act(depth, state))  # deterministic: the network
    if kind == "categorical":
        assert sorted(set(sampled)) == [0, 1, 2]
    else:
        a = np.stack(sampled)
        low, high = np.array(cfg.action_low), np.array(cfg.action_high)
        assert (a >= low).all() and (a <= high).all()
        # uniform: each quarter of each bound's range gets about a quarter of the samples
        quarters = np.floor((a - low) / (high - low) * 4).clip(0, 3)
        for d in range(a.shape[1]):
            counts = np.bincount(quarters[:, d].astype(int), minlength=4)
            assert counts.min() > 60, counts
    policy.load_weights(encode_weights(actor.state_dict(), {**meta, "version": 1, "exploration": "policy"}))
    assert not policy.random_actions
    with pytest.raises(WeightsError, match="exploration"):
        Policy.from_weights(encode_weights(actor.state_dict(), {**meta, "exploration": "greedy"}))
