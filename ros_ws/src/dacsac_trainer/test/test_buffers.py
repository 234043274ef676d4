"""Replay pools: frame sharing, wrap-around, DEBP batch fractions and fallbacks, EBP."""

import numpy as np
import pytest
from dacsac_trainer.buffers import DualPool, EpisodeArrays, ReplayPool


def _episode(n_frames: int, tag: float, state_dim: int = 2) -> EpisodeArrays:
    depth = np.full((n_frames, 1, 4, 4), 0.0, np.float32)
    depth[:, 0, 0, 0] = (np.arange(n_frames) % 200) / 255.0  # frame counter, exact in uint8
    state = np.stack([np.arange(n_frames, dtype=np.float32), np.full(n_frames, tag, np.float32)], 1)
    valid = np.ones(n_frames, bool)
    valid[-1] = False
    return EpisodeArrays(
        depth=depth,
        state=state[:, :state_dim],
        action=np.full((n_frames, 2), tag, np.float32),
        reward=np.arange(n_frames, dtype=np.float32),
        terminated=np.arange(n_frames) == n_frames - 2,
        valid=valid,
    )


def test_transitions_pair_consecutive_frames_and_wrap():
    pool = ReplayPool(25, (1, 4, 4), 2, 2)
    rng = np.random.default_rng(0)
    for k in range(4):  # 4 x 11 frames into 25 slots: wraps and overwrites
        pool.add(_episode(11, float(k)))
    assert len(pool) == int(pool.valid.sum())
    b = pool.gather(pool.sample_indices(500, rng))
    # next state is always the following frame of the same episode
    np.testing.assert_array_equal(b["next_state"][:, 0], b["state"][:, 0] + 1)
    np.testing.assert_array_equal(b["next_state"][:, 1], b["state"][:, 1])
    np.testing.assert_allclose(b["next_depth"][:, 0, 0, 0] * 255, b["depth"][:, 0, 0, 0] * 255 + 1, atol=1e-4)
    assert set(np.unique(b["state"][:, 1])) == {1.0, 2.0, 3.0}  # episode 0 overwritten, 1 in part
    np.testing.assert_array_equal(b["done"], (b["state"][:, 0] == 9).astype(np.float32))


def test_uint8_storage_is_compact_and_close():
    pool = ReplayPool(1_000_000, (1, 32, 32), 2, 2, "uint8")
    assert pool.depth.dtype == np.uint8 and pool.depth.nbytes == 1_000_000 * 1024
    ep = _episode(5, 0.0)
    ep.depth = np.random.default_rng(0).uniform(0, 1, (5, 1, 32, 32)).astype(np.float32)
    pool.add(ep)
    got = pool.gather(np.arange(4))["depth"]
    assert np.abs(got - ep.depth[:4]).max() <= 0.5 / 255 + 1e-6


@pytest.mark.parametrize("fraction", [0.25, 0.5])
def test_debp_batch_fractions_hold(fraction):
    pool = DualPool("dual", fraction, 1000, 1000, (1, 4, 4), 2, 2)
    pool.add(_episode(50, 1.0), success=True)
    pool.add(_episode(200, 0.0), success=False)
    rng = np.random.default_rng(1)
    for n in (64, 128, 100):
        b = pool.sample(n, rng)
        from_success = int((b["action"][:, 0] == 1.0).sum())
        assert from_success == round(fraction * n)
        assert len(b["reward"]) == n


def test_debp_falls_back_while_a_pool_is_empty():
    pool = DualPool("dual", 0.3, 1000, 1000, (1, 4, 4), 2, 2)
    pool.add(_episode(30, 0.0), success=False)
    rng = np.random.default_rng(2)
    assert pool.split(64) == {"success": 0, "failure": 64}
    assert (pool.sample(64, rng)["action"][:, 0] == 0.0).all()
    only_success = DualPool("dual", 0.3, 1000, 1000, (1, 4, 4), 2, 2)
    only_success.add(_episode(30, 1.0), success=True)
    assert (only_success.sample(64, rng)["action"][:, 0] == 1.0).all()


def test_single_pool_ebp_ignores_outcome():
    pool = DualPool("single", 0.3, 100, 100, (1, 4, 4), 2, 2)
    assert pool.add(_episode(20, 1.0), success=True) == "all"
    assert pool.add(_episode(20, 0.0), success=False) == "all"
    assert pool.sizes() == {"all": 38}
    assert pool.pools["all"].capacity == 200


def test_empty_pool_and_oversized_episode_raise():
    pool = ReplayPool(10, (1, 4, 4), 2, 2)
    with pytest.raises(ValueError):
        pool.sample_indices(4, np.random.default_rng(0))
    with pytest.raises(ValueError):
        pool.add(_episode(11, 0.0))
