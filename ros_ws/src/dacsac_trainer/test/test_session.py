"""SimSession without ROS: pieces in (any order), whole episodes out, the reset bookkeeping and its limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dacsac_policy.preprocess import heading_state
from dacsac_trainer.assembler import StepRecord
from dacsac_trainer.session import (
    FAILED,
    IDLE,
    LEARNING,
    RESETTING,
    RUNNING,
    STARTING,
    SessionSettings,
    SimSession,
)

LOW, HIGH = [0.5, -1.0], [2.0, 1.0]
T0, DT = 10**9, 250_000_000


def _session(**settings) -> tuple[SimSession, list[tuple[str, str]], list[str]]:
    warnings: list[tuple[str, str]] = []
    notes: list[str] = []
    s = SimSession("sim0", LOW, HIGH, SessionSettings(**settings), expected_size=(4, 6),
                   warn=lambda k, t: warnings.append((k, t)), note=notes.append)
    return s, warnings, notes


def _image(value: float, h: int = 4, w: int = 6) -> tuple[str, int, int, int, bytes]:
    return "32FC1", h, w, 4 * w, np.full((h, w), value, dtype=np.float32).tobytes()


def _fly(s: SimSession, episode_id: int, steps: int, t0: int = T0, outcome: str = "arrived",
         now: float = 0.0, skip_depth: int | None = None) -> None:
    """The pieces of one lockstep episode, step_info first and the observation parts last."""
    for k in range(steps + 1):
        stamp = t0 + k * DT
        last = k == steps
        s.add_step_info(stamp, StepRecord(episode_id, k, reward=float(k), terminated=last,
                                          outcome=outcome if last else "running", distance_to_goal=3.0 - k),
                        now)
        s.add_command(stamp, 1.0 + 0.1 * k, 5.0)  # yaw rate above the bound: clipped to 1.0
        s.add_odom(stamp, float(k), 0.5, 0.0)
        if k != skip_depth:
            s.add_image(stamp, *_image(1.0 + k))


def test_a_reset_episode_comes_out_whole_with_decoded_observations_and_clipped_actions() -> None:
    s, warnings, _ = _session(world="env2", obstacle_order="45231", first_seed=7)
    s.set_goal(10.0, 0.0)
    assert s.state == STARTING and not s.in_flight
    req = s.begin_reset(now=1.0)
    assert (req.world, req.obstacle_order, req.seed, req.attempt) == ("env2", "45231", 7, 1)
    assert s.state == RESETTING and s.in_flight
    s.reset_accepted(4, now=1.1)
    assert s.state == RUNNING and s.poll(now=1.2) is None
    _fly(s, 4, 3)
    assert s.has_finished
    ep = s.poll(now=1.3)
    assert ep is not None and s.state == LEARNING and s.in_flight
    assert (ep.episode_id, ep.length, ep.outcome, ep.complete) == (4, 3, "arrived", True)
    assert ep.total_reward == 1.0 + 2.0 + 3.0 and ep.final_distance == 0.0
    for k, t in enumerate(ep.transitions):
        assert t.obs["depth"].shape == (1, 4, 6) and t.obs["depth"][0, 0, 0] == pytest.approx(1.0 + k)
        assert t.next_obs["depth"][0, 0, 0] == pytest.approx(2.0 + k)
        assert np.allclose(t.obs["state"], heading_state(float(k), 0.5, 0.0, 10.0, 0.0))
        assert np.allclose(t.action, [1.0 + 0.1 * k, 1.0])
        assert t.terminated == (k == 2)
    assert warnings == []
    s.episode_learned()
    assert s.state == STARTING
    assert s.begin_reset(now=2.0).seed == -1  # only the first reset carries first_seed


def test_bad_pieces_are_rejected_counted_and_reported() -> None:
    s, warnings, _ = _session()
    assert not s.add_image(T0, "32FC1", 4, 6, 7, b"abc")
    assert not s.add_command(T0, math.nan, 0.1)
    assert not s.add_command(T0, 0.0, 0.0)  # the policy's "no action"
    assert not s.add_odom(T0, math.inf, 0.0, 0.0)
    assert not s.set_goal(math.nan, 1.0)
    assert not s.add_step_info(T0, StepRecord(99, 5), now=0.0)  # never saw step 0 of episode 99
    assert s.add_image(T0, *_image(2.0, h=8, w=8))  # accepted, but not the size the learner expects
    c = s.counters
    assert (c["bad_images"], c["bad_commands"], c["bad_odom"], c["bad_goals"], c["rejected_step_info"]) == \
        (1, 2, 1, 1, 1)
    texts = " | ".join(t for _, t in warnings)
    assert "[sim0] dropped a depth image" in texts and "non-finite cmd_vel" in texts
    assert "zero cmd_vel" in texts and "unknown episode 99" in texts and "8x8 but" in texts


def test_only_episodes_the_session_started_are_handed_out() -> None:
    s, _, notes = _session()
    s.set_goal(10.0, 0.0)
    _fly(s, 0, 2)  # the simulator's own episode before the trainer's first reset
    assert s.poll(now=0.0) is None  # starting: nothing is handed out
    s.begin_reset(now=0.0)
    assert s.poll(now=0.1) is None  # held while the answer is pending
    s.reset_accepted(1, now=0.2)
    assert s.poll(now=0.3) is None and s.counters["foreign_episodes"] == 1
    assert "dropped episode 0" in notes[0]
    _fly(s, 1, 2, t0=10 * T0)
    assert s.poll(now=0.4).episode_id == 1


def test_an_episode_whose_first_step_was_lost_is_given_up_and_reset_again() -> None:
    """A reset episode whose step 0 never arrived cannot be assembled; when the simulator reports its
    end (and then waits for a reset), the session drops it and wants a new reset: no deadlock."""
    s, warnings, _ = _session()
    s.set_goal(10.0, 0.0)
    s.begin_reset(now=0.0)
    s.reset_accepted(4, now=0.1)
    for k in range(1, 4):  # steps 1..3 of episode 4; step 0 was lost
        last = k == 3
        s.add_step_info(T0 + k * DT, StepRecord(4, k, reward=1.0, terminated=last,
                                                outcome="collision" if last else "running"), now=0.2)
    assert s.state == STARTING and s.counters["lost_episodes"] == 1 and 4 not in s.owned
    assert any("first step never arrived" in text for _, text in warnings)
    assert s.poll(now=0.3) is None
    s.begin_reset(now=0.4)
    s.reset_accepted(5, now=0.5)
    _fly(s, 5, 2, t0=20 * T0)
    assert s.poll(now=0.6).episode_id == 5


def test_a_running_episode_gone_silent_is_given_up_and_reset_again() -> None:
    """No step_info for silence_s while the episode runs (its end never seen): the session drops it
    with a warning and wants a reset, instead of waiting forever; pieces that arrive meanwhile keep it,
    and an episode whose end was seen is the flush's, not this rule's."""
    s, warnings, _ = _session(silence_s=30.0)
    s.set_goal(10.0, 0.0)
    s.begin_reset(now=0.0)
    s.reset_accepted(1, now=0.0)
    assert not s.silent(29.0)
    s.add_step_info(T0, StepRecord(1, 0, reward=0.0), now=20.0)  # a piece: the clock starts again
    assert not s.silent(49.0) and s.silent(50.5)
    s.give_up_silent(50.5)
    assert s.state == STARTING and s.counters["lost_episodes"] == 1 and not s.owned
    assert warnings[-1][0] == "silent" and "no step_info for 30 s" in warnings[-1][1]
    _fly(s, 1, 2, now=51.0)  # the lost episode's pieces after all: not this session's any more
    assert s.poll(52.0) is None
    s.begin_reset(now=60.0)
    s.reset_accepted(2, now=60.0)
    _fly(s, 2, 2, t0=T0 + 10 * DT, now=61.0, skip_depth=1)  # ended, one piece missing: flush's case
    assert not s.silent(200.0)
    off, _, _ = _session(silence_s=0.0)
    off.begin_reset(now=0.0)
    off.reset_accepted(1, now=0.0)
    assert not off.silent(10.0**6)


def test_an_episode_that_ends_before_the_reset_answer_is_held_then_learned() -> None:
    s, _, _ = _session()
    s.set_goal(10.0, 0.0)
    s.begin_reset(now=0.0)
    _fly(s, 3, 1)  # a one-step episode, faster than the reset answer
    assert s.poll(now=0.1) is None and s.held
    s.reset_accepted(3, now=0.2)
    ep = s.poll(now=0.2)
    assert ep is not None and ep.episode_id == 3 and ep.length == 1


def test_missing_pieces_are_flushed_after_flush_s() -> None:
    s, warnings, _ = _session(flush_s=2.0)
    s.set_goal(10.0, 0.0)
    s.set_goal(5.0, 0.0)
    s.begin_reset(now=0.0)
    s.reset_accepted(0, now=0.0)
    _fly(s, 0, 4, now=5.0, skip_depth=2)
    assert s.poll(now=6.0) is None
    ep = s.poll(now=7.5)
    assert ep is not None and not ep.complete and ep.missing == 2 and s.counters["flushed_episodes"] == 1
    assert any("without 2 transition(s)" in t for _, t in warnings)


def test_reset_retries_are_limited_and_the_session_gives_up() -> None:
    s, _, _ = _session(reset_timeout=0.5, reset_retries=2)
    s.begin_reset(now=0.0)
    assert not s.reset_overdue(now=0.4) and s.reset_overdue(now=0.6)
    assert s.reset_failed("no answer") and s.state == STARTING
    assert s.begin_reset(now=1.0).attempt == 2
    assert s.reset_failed("refused") and s.begin_reset(now=2.0).attempt == 3
    assert not s.reset_failed("no answer within 0.5 s")
    assert s.state == FAILED and not s.in_flight and s.counters["reset_failures"] == 3
    assert "3 time(s)" in s.failure and "no answer within 0.5 s" in s.failure
    s.stop()
    assert s.state == FAILED  # a failed session stays failed
    assert s.poll(now=3.0) is None


def test_an_accepted_reset_clears_the_failed_attempts() -> None:
    s, _, _ = _session(reset_retries=1)
    s.begin_reset(now=0.0)
    assert s.reset_failed("refused")
    s.begin_reset(now=0.1)
    s.reset_accepted(0, now=0.2)
    assert s.attempts == 0
    s.stop()
    assert s.state == IDLE


def test_a_reader_without_resets_announces_recorded_episodes() -> None:
    """The bag reader's path: episode_started instead of a reset call, the same pieces in."""
    s, _, _ = _session()
    s.set_goal(10.0, 0.0)
    for episode_id in (5, 6):
        s.episode_started(episode_id, now=0.0)
        _fly(s, episode_id, 2, t0=(episode_id + 1) * 10 * T0)
        ep = s.poll(now=0.0)
        assert ep is not None and ep.episode_id == episode_id and ep.complete
        s.episode_learned()


def test_discrete_commands_are_learned_as_table_indices() -> None:
    """With a discrete table every command becomes the index of the entry it is; others are rejected."""
    from dacsac_trainer.session import discrete_index

    table = ((2.0, 0.0), (1.25, math.pi / 3), (1.25, -math.pi / 3))
    assert [discrete_index(v, w, table) for v, w in table] == [0, 1, 2]
    assert discrete_index(1.2504, -math.pi / 3 + 1e-4, table) == 2  # float noise of a message
    assert discrete_index(1.25, 0.0, table) is None and discrete_index(2.0, 0.01, table) is None
    warnings: list[tuple[str, str]] = []
    s = SimSession("sim0", LOW, HIGH, SessionSettings(), expected_size=(4, 6), discrete_actions=table,
                   warn=lambda k, t: warnings.append((k, t)))
    s.set_goal(5.0, 0.0)
    s.begin_reset(now=0.0)
    s.reset_accepted(0, now=0.0)
    for k in range(4):
        stamp = T0 + k * DT
        last = k == 3
        outcome = "arrived" if last else "running"
        s.add_step_info(stamp, StepRecord(0, k, reward=1.0, terminated=last, outcome=outcome,
                                          distance_to_goal=1.0), 0.0)
        assert s.add_image(stamp, *_image(1.0 + k))
        assert s.add_odom(stamp, 0.0, 0.0, 0.0)
        if not last:
            assert s.add_command(stamp, *table[k])
    assert not s.add_command(T0 + 9 * DT, 0.7, 0.3)  # no table entry: rejected, counted, warned
    assert s.counters["bad_commands"] == 1 and "none of the discrete actions" in warnings[-1][1]
    ep = s.poll(1.0)
    assert ep is not None and [t.action for t in ep.transitions] == [0, 1, 2]
    assert all(isinstance(t.action, int) for t in ep.transitions)
