"""Pair lockstep simulator messages into transitions, one episode at a time (ROS-free).

The simulator publishes, for one step with stamp t, an observation (depth image and odometry) and a
``step_info`` record that names the step: ``(episode_id, step)``. The policy answers with a command
stamped t. ``step_info`` of step k+1 carries the reward and the outcome of the command of step k.

:class:`TransitionAssembler` receives those pieces in any order (they travel on separate topics) and
builds ``(s_k, a_k, r_k+1, s_k+1, terminated_k+1, truncated_k+1)`` only from pieces whose stamps and
step ids agree; nothing is paired by arrival order. It keeps the running episode to itself and hands
it out whole once its last step arrived (:meth:`TransitionAssembler.poll`), so a learner never sees a
half episode. One assembler serves one simulator (one namespace).

Step records of one simulator arrive in step order (one reliable topic, one publisher); the other
pieces may come in any order. Pieces that cannot belong to the current episode (a step of an episode
that was never seen to start, a step of an older episode, a duplicate) are rejected and counted in
:attr:`TransitionAssembler.stats`; the caller logs them and goes on.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from dacsac_trainer.transition import Transition


@dataclass(frozen=True)
class StepRecord:
    """The fields of one ``dacsac_interfaces/StepInfo`` message that pairing needs."""

    episode_id: int
    step: int
    reward: float = 0.0
    terminated: bool = False
    truncated: bool = False
    outcome: str = "running"
    distance_to_goal: float = math.nan

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated


@dataclass
class FinishedEpisode:
    """A whole episode, ready for the learner."""

    episode_id: int
    transitions: list[Transition]
    outcome: str
    total_reward: float
    complete: bool = True  # False when pieces were missing and the episode was flushed without them
    missing: int = 0  # transitions that could not be built
    interrupted: bool = False  # a new episode started before this one reported its end
    final_distance: float = math.nan

    @property
    def length(self) -> int:
        return len(self.transitions)

    @property
    def success(self) -> bool:
        return self.outcome == "arrived"


@dataclass
class AssemblerStats:
    transitions: int = 0
    episodes: int = 0
    rejected_infos: int = 0
    duplicates: int = 0
    dropped_pieces: int = 0
    obs_errors: int = 0
    flushed_episodes: int = 0
    interrupted_episodes: int = 0
    last_reject: str = ""


@dataclass
class _Frame:
    """Everything known about one stamp."""

    parts: dict[str, Any] = field(default_factory=dict)
    action: Any = None
    info: StepRecord | None = None
    obs: Any = None
    obs_failed: bool = False


@dataclass
class _Episode:
    episode_id: int
    stamps: dict[int, int] = field(default_factory=dict)  # step -> stamp
    transitions: dict[int, Transition] = field(default_factory=dict)  # step of obs -> transition
    last_step: int | None = None  # step of the terminal observation, once seen
    last_info: StepRecord | None = None


class TransitionAssembler:
    """Join observation parts, actions and step records by stamp into whole episodes.

    ``obs_parts`` names the pieces that make an observation (for example ``("depth", "odom")``);
    ``make_obs(parts)`` turns the complete dict of one stamp into the observation stored in
    transitions (it may raise ``ValueError`` to reject the stamp). ``max_pending`` bounds the stamps
    held while waiting for their other pieces; the oldest are dropped first.
    """

    def __init__(
        self,
        obs_parts: Iterable[str] = ("obs",),
        make_obs: Callable[[dict[str, Any]], Any] | None = None,
        max_pending: int = 512,
    ) -> None:
        self.obs_parts = tuple(obs_parts)
        if not self.obs_parts:
            raise ValueError("obs_parts must name at least one piece")
        self._make_obs = make_obs or (lambda parts: parts[self.obs_parts[0]] if len(parts) == 1 else parts)
        self.max_pending = int(max_pending)
        self._frames: OrderedDict[int, _Frame] = OrderedDict()
        self._episode: _Episode | None = None
        self._highest_id: int = -1
        self._expected_id: int | None = None
        self._ready: list[FinishedEpisode] = []
        self.stats = AssemblerStats()

    # ------------------------------------------------------------------ input

    def add_part(self, stamp: int, name: str, value: Any) -> None:
        """Add one observation piece (``name`` must be one of ``obs_parts``) stamped ``stamp``."""
        if name not in self.obs_parts:
            raise KeyError(f"unknown observation part {name!r}; expected one of {self.obs_parts}")
        frame = self._frame(stamp)
        if name in frame.parts:
            self.stats.duplicates += 1
            return
        frame.parts[name] = value
        self._try_obs(stamp, frame)

    def add_action(self, stamp: int, action: Any) -> None:
        """Add the command that answers the observation stamped ``stamp``."""
        frame = self._frame(stamp)
        if frame.action is not None:
            self.stats.duplicates += 1
            return
        frame.action = action
        self._link(stamp, frame)

    def add_step_info(self, stamp: int, info: StepRecord) -> bool:
        """Add the step record of stamp ``stamp``; returns False (and counts why) when rejected."""
        reason = self._check_info(info)
        if reason:
            self.stats.rejected_infos += 1
            self.stats.last_reject = reason
            return False
        frame = self._frame(stamp)
        if frame.info is not None:
            self.stats.duplicates += 1
            self.stats.last_reject = f"second step_info for stamp {stamp}"
            return False
        ep = self._episode
        if ep is None or info.episode_id != ep.episode_id:
            # _check_info let it through, so this is step 0 of a new, newer episode.
            if ep is not None:
                self._interrupt(ep)
            ep = self._episode = _Episode(info.episode_id)
            self._highest_id = info.episode_id
        if info.step in ep.stamps:
            self.stats.duplicates += 1
            self.stats.last_reject = f"episode {info.episode_id} step {info.step} reported twice"
            return False
        frame.info = info
        ep.stamps[info.step] = stamp
        if info.done:
            ep.last_step = info.step
            ep.last_info = info
        self._link(stamp, frame)
        return True

    # ----------------------------------------------------------------- output

    def poll(self) -> list[FinishedEpisode]:
        """Return the episodes finished since the last call (oldest first)."""
        out, self._ready = self._ready, []
        return out

    @property
    def has_finished(self) -> bool:
        """True when :meth:`poll` would return at least one episode."""
        return bool(self._ready)

    @property
    def current_episode_id(self) -> int | None:
        return None if self._episode is None else self._episode.episode_id

    @property
    def waiting_for_end(self) -> bool:
        """True when the terminal step was seen but some transitions still miss a piece."""
        return self._episode is not None and self._episode.last_step is not None

    @property
    def pending_steps(self) -> int:
        """Transitions built for the running episode (not yet handed out)."""
        return 0 if self._episode is None else len(self._episode.transitions)

    def expect(self, episode_id: int) -> None:
        """Accept step 0 of ``episode_id`` next, even if it is not higher than the ids seen so far."""
        self._expected_id = int(episode_id)

    def flush(self) -> FinishedEpisode | None:
        """Finish the running episode with what it has, if its end was seen (pieces were lost)."""
        ep = self._episode
        if ep is None or ep.last_step is None:
            return None
        self.stats.flushed_episodes += 1
        return self._finish(ep)

    # --------------------------------------------------------------- internal

    def _check_info(self, info: StepRecord) -> str:
        if info.step < 0 or info.episode_id < 0:
            return f"negative episode id or step in {info}"
        if not math.isfinite(info.reward):
            return f"non-finite reward in episode {info.episode_id} step {info.step}"
        ep = self._episode
        if ep is not None and info.episode_id == ep.episode_id:
            if ep.last_step is not None and info.step > ep.last_step:
                return f"episode {info.episode_id} step {info.step} after its last step {ep.last_step}"
            return ""
        if info.step == 0 and info.episode_id == self._expected_id:
            return ""  # the id a reset just announced (a restarted simulator may count from 0 again)
        if info.episode_id <= self._highest_id:
            return f"step_info for old episode {info.episode_id} (current {self.current_episode_id})"
        if info.step != 0:
            return f"step_info for unknown episode {info.episode_id} at step {info.step} (never saw step 0)"
        return ""

    def _frame(self, stamp: int) -> _Frame:
        frame = self._frames.get(stamp)
        if frame is None:
            frame = self._frames[stamp] = _Frame()
            while len(self._frames) > self.max_pending:
                self._frames.popitem(last=False)
                self.stats.dropped_pieces += 1
        return frame

    def _try_obs(self, stamp: int, frame: _Frame) -> None:
        if frame.obs is not None or frame.obs_failed:
            return
        if all(p in frame.parts for p in self.obs_parts):
            try:
                frame.obs = self._make_obs(frame.parts)
            except (ValueError, KeyError, TypeError) as exc:
                frame.obs_failed = True
                self.stats.obs_errors += 1
                self.stats.last_reject = f"observation at stamp {stamp} rejected: {exc}"
                return
            self._link(stamp, frame)

    def _link(self, stamp: int, frame: _Frame) -> None:
        """Build every transition that this stamp's new piece completes."""
        info = frame.info
        ep = self._episode
        if info is None or ep is None or info.episode_id != ep.episode_id:
            return
        # (k-1 -> k): this frame as the successor.
        if info.step > 0:
            self._build(ep, info.step - 1)
        # (k -> k+1): this frame as the predecessor.
        self._build(ep, info.step)
        self._maybe_finish(ep)

    def _build(self, ep: _Episode, step: int) -> None:
        if step in ep.transitions:
            return
        s0, s1 = ep.stamps.get(step), ep.stamps.get(step + 1)
        if s0 is None or s1 is None:
            return
        f0, f1 = self._frames.get(s0), self._frames.get(s1)
        if f0 is None or f1 is None or f0.obs is None or f1.obs is None or f0.action is None:
            return
        nxt = f1.info
        assert nxt is not None and f0.info is not None
        ep.transitions[step] = Transition(
            obs=f0.obs, action=f0.action, reward=float(nxt.reward), next_obs=f1.obs,
            terminated=bool(nxt.terminated), truncated=bool(nxt.truncated), step=step,
        )
        self.stats.transitions += 1
        # A frame is no longer needed once both transitions that use it exist.
        if step == 0 or (step - 1) in ep.transitions:
            self._frames.pop(s0, None)
        if (step + 1) in ep.transitions:
            self._frames.pop(s1, None)

    def _maybe_finish(self, ep: _Episode) -> None:
        if ep.last_step is not None and len(ep.transitions) == ep.last_step:
            self._finish(ep)

    def _finish(self, ep: _Episode, interrupted: bool = False) -> FinishedEpisode:
        transitions = [ep.transitions[k] for k in sorted(ep.transitions)]
        last = ep.last_info
        expected = ep.last_step if ep.last_step is not None else (max(ep.stamps) if ep.stamps else 0)
        done = FinishedEpisode(
            episode_id=ep.episode_id,
            transitions=transitions,
            outcome=last.outcome if last is not None else "interrupted",
            total_reward=float(sum(t.reward for t in transitions)),
            complete=len(transitions) == expected and not interrupted,
            missing=max(0, expected - len(transitions)),
            interrupted=interrupted,
            final_distance=last.distance_to_goal if last is not None else math.nan,
        )
        for stamp in ep.stamps.values():
            self._frames.pop(stamp, None)
        if self._episode is ep:
            self._episode = None
        self.stats.episodes += 1
        self._ready.append(done)
        return done

    def _interrupt(self, ep: _Episode) -> None:
        self.stats.interrupted_episodes += 1
        self._finish(ep, interrupted=True)
