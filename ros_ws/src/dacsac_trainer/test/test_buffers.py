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


def _reference_n_step(rewards, terminal_at, n, gamma, t):
    """(return, steps m, done) of an n-step transition from step t of one stored episode, by hand."""
    total, m = 0.0, 0
    for k in range(n):
        if t + k >= len(rewards):  # past the last transition: bootstrap from the last frame
            break
        total += gamma**k * rewards[t + k]
        m += 1
        if t + k == terminal_at:
            return total, m, True
    return total, m, False


@pytest.mark.parametrize("n_step", [1, 3, 5])
def test_n_step_transitions_sum_rewards_and_stop_at_the_episode_end(n_step):
    """Each sampled n-step transition equals a hand computation over its own episode: the sum of up
    to n discounted rewards, the frame after them, done where a terminal step is among them, and
    discount gamma^m; windows never run into the next episode, also across the ring's wrap."""
    gamma = 0.9
    pool = ReplayPool(40, (1, 4, 4), 2, 2)
    rng = np.random.default_rng(1)
    episodes = {}
    for k, (frames, terminal) in enumerate([(11, True), (8, False), (13, True), (9, False), (12, True)]):
        ep = _episode(frames, float(k))
        ep.reward = rng.normal(size=frames).astype(np.float32)
        ep.terminated = np.zeros(frames, bool)
        if terminal:
            ep.terminated[frames - 2] = True  # the last transition ends the episode; else truncated
        pool.add(ep)
        episodes[float(k)] = (ep.reward[:frames - 1], frames - 2 if terminal else -1)
    b = pool.gather(pool.sample_indices(600, rng), n_step, gamma)
    assert set(np.unique(b["state"][:, 1])) >= {3.0, 4.0}
    for i in range(600):
        t, tag = int(b["state"][i, 0]), float(b["state"][i, 1])
        rewards, terminal_at = episodes[tag]
        ret, m, done = _reference_n_step(rewards, terminal_at, n_step, gamma, t)
        assert b["reward"][i] == pytest.approx(ret, rel=1e-5, abs=1e-5)
        assert b["next_state"][i, 0] == t + m and b["next_state"][i, 1] == tag
        assert b["done"][i] == float(done)
        assert b["discount"][i] == pytest.approx(gamma**m)


def test_one_step_gather_is_the_plain_transition():
    pool = ReplayPool(30, (1, 4, 4), 2, 2)
    pool.add(_episode(11, 0.0))
    idx = np.arange(10)
    b = pool.gather(idx)
    np.testing.assert_array_equal(b["reward"], pool.reward[idx])
    np.testing.assert_array_equal(b["discount"], np.full(10, 0.99, np.float32))
    np.testing.assert_array_equal(b["next_state"][:, 0], idx + 1)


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
