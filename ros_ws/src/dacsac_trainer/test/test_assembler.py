"""The ROS-free transition assembler the trainer pairs lockstep messages with: by stamp and step id in
any arrival order, one episode held until its end, unknown / old / duplicate steps refused, bounded."""

from __future__ import annotations

import random

import pytest
from dacsac_trainer.assembler import StepRecord, TransitionAssembler


def _episode_messages(episode_id: int, steps: int, t0: int, outcome: str = "collision"):
    """The messages of one lockstep episode: (kind, stamp, payload) with obs k = ("o", k), action ("a", k)."""
    msgs = []
    for k in range(steps + 1):
        stamp = t0 + k * 250_000_000
        last = k == steps
        info = StepRecord(episode_id, k, reward=0.0 if k == 0 else float(k),
                          terminated=last and outcome != "max_steps",
                          truncated=last and outcome == "max_steps", outcome=outcome if last else "running")
        msgs.append(("info", stamp, info))
        msgs.append(("depth", stamp, ("d", episode_id, k)))
        msgs.append(("odom", stamp, ("p", episode_id, k)))
        msgs.append(("action", stamp, ("a", episode_id, k)))  # the policy answers the terminal step too
    return msgs


def _feed(asm: TransitionAssembler, msgs) -> None:
    for kind, stamp, payload in msgs:
        if kind == "info":
            asm.add_step_info(stamp, payload)
        elif kind == "action":
            asm.add_action(stamp, payload)
        else:
            asm.add_part(stamp, kind, payload)


def _make_obs(parts):
    (_, ep, k), (_, ep2, k2) = parts["depth"], parts["odom"]
    assert (ep, k) == (ep2, k2), "parts of different stamps were joined"
    return ("o", ep, k)


def _check(ep, episode_id: int, steps: int) -> None:
    assert ep.episode_id == episode_id
    assert ep.complete and ep.missing == 0
    assert [t.step for t in ep.transitions] == list(range(steps))
    for t in ep.transitions:
        k = t.step
        assert t.obs == ("o", episode_id, k)
        assert t.action == ("a", episode_id, k)
        assert t.next_obs == ("o", episode_id, k + 1)
        assert t.reward == float(k + 1)
        assert t.terminated == (k + 1 == steps)
    assert ep.total_reward == sum(range(1, steps + 1))


@pytest.mark.parametrize("seed", range(12))
def test_assembler_pairs_by_stamp_and_step_in_any_order(seed: int) -> None:
    rng = random.Random(seed)
    asm = TransitionAssembler(obs_parts=("depth", "odom"), make_obs=_make_obs)
    msgs = _episode_messages(3, 7, 10**9)
    # Shuffle within a window, as separate topics deliver: every piece of step k can come late. One
    # reliable topic keeps its own order, so step_info stays in step order.
    msgs = sorted(msgs, key=lambda m: m[1] + rng.uniform(0, 3) * 250_000_000)
    infos = iter(sorted((m for m in msgs if m[0] == "info"), key=lambda m: m[1]))
    msgs = [next(infos) if m[0] == "info" else m for m in msgs]
    _feed(asm, msgs[:-1])
    _feed(asm, msgs[-1:])
    out = asm.poll()
    assert len(out) == 1
    _check(out[0], 3, 7)
    assert asm.stats.transitions == 7
    assert asm.poll() == []


def test_assembler_holds_the_episode_until_its_end_and_then_starts_the_next() -> None:
    asm = TransitionAssembler(obs_parts=("depth", "odom"), make_obs=_make_obs)
    first = _episode_messages(0, 5, 0, outcome="arrived")
    _feed(asm, [m for m in first if not (m[0] == "info" and m[2].step == 5)])
    assert asm.poll() == [] and asm.pending_steps == 4
    _feed(asm, [m for m in first if m[0] == "info" and m[2].step == 5])
    (ep,) = asm.poll()
    _check(ep, 0, 5)
    assert ep.success and ep.outcome == "arrived"
    _feed(asm, _episode_messages(1, 3, 10**10, outcome="max_steps"))
    (ep2,) = asm.poll()
    assert ep2.episode_id == 1 and ep2.length == 3 and ep2.transitions[-1].truncated
    assert not ep2.transitions[-1].terminated
    assert asm.stats.transitions == 8 and asm.stats.episodes == 2


def test_assembler_rejects_unknown_old_and_duplicate_steps() -> None:
    asm = TransitionAssembler(obs_parts=("depth", "odom"), make_obs=_make_obs)
    assert not asm.add_step_info(5, StepRecord(9, 4))  # never saw step 0 of episode 9
    assert "unknown episode" in asm.stats.last_reject
    msgs = _episode_messages(2, 3, 10**9)
    _feed(asm, msgs[:8])  # steps 0 and 1
    assert not asm.add_step_info(10**9, StepRecord(2, 0))  # duplicate stamp
    assert not asm.add_step_info(7, StepRecord(1, 0))  # older episode
    assert not asm.add_step_info(8, StepRecord(2, 1, reward=float("nan")))
    asm.add_action(10**9, ("a", 99, 99))  # a second command for a stamp: first one wins
    _feed(asm, msgs[8:])
    (ep,) = asm.poll()
    _check(ep, 2, 3)
    assert asm.stats.rejected_infos == 3 and asm.stats.duplicates >= 1
    assert not asm.add_step_info(10**12, StepRecord(2, 4))  # after the end of a finished episode


def test_assembler_bad_observation_and_flush() -> None:
    def picky(parts):
        if parts["depth"] == "bad":
            raise ValueError("malformed")
        return _make_obs(parts)

    asm = TransitionAssembler(obs_parts=("depth", "odom"), make_obs=picky)
    msgs = _episode_messages(0, 4, 0)
    bad_stamp = msgs[8][1]  # step 2
    msgs = [("depth", s, "bad") if (k == "depth" and s == bad_stamp) else (k, s, p) for k, s, p in msgs]
    _feed(asm, msgs)
    assert asm.poll() == [] and asm.waiting_for_end and asm.stats.obs_errors == 1
    ep = asm.flush()
    assert ep is not None and not ep.complete and ep.missing == 2
    assert [t.step for t in ep.transitions] == [0, 3]
    assert asm.poll() == [ep]


def test_assembler_new_episode_interrupts_the_running_one_and_expect_allows_restarts() -> None:
    asm = TransitionAssembler(obs_parts=("depth", "odom"), make_obs=_make_obs)
    _feed(asm, _episode_messages(4, 6, 0)[:12])  # steps 0..2 of episode 4, no end
    _feed(asm, _episode_messages(5, 2, 10**10))
    first, second = asm.poll()
    assert first.interrupted and first.episode_id == 4 and first.length == 2
    _check(second, 5, 2)
    assert not asm.add_step_info(10**11, StepRecord(0, 0))  # a lower id is an old episode ...
    asm.expect(0)  # ... unless a reset announced it (the simulator restarted)
    _feed(asm, _episode_messages(0, 2, 10**11))
    (third,) = asm.poll()
    _check(third, 0, 2)


def test_assembler_bounds_what_it_holds() -> None:
    asm = TransitionAssembler(obs_parts=("depth", "odom"), make_obs=_make_obs, max_pending=16)
    for k in range(1000):
        asm.add_action(k, ("a", 0, k))  # commands for stamps no step_info ever names
    assert len(asm._frames) <= 16
    _feed(asm, _episode_messages(0, 3, 10**12))
    (ep,) = asm.poll()
    _check(ep, 0, 3)
