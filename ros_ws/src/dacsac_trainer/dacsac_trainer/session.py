"""One simulator's episode session: pieces in, whole episodes out, reset bookkeeping (ROS-free).

A :class:`SimSession` is what the trainer knows about one simulator (one namespace). Its adapter
(``trainer_node`` on live topics, a bag reader on recorded ones) hands it the pieces of the lockstep
exchange as plain values, keyed by stamp (integer nanoseconds):

=====================  ===========================================================================
``add_image``          depth image fields (encoding, height, width, step, data): decoded to metres
``add_depth``          an already decoded depth array (H, W), metres
``add_odom``           x, y (m), yaw (rad) of the drone at that stamp
``set_goal``           x, y (m) of the goal; the heading state of every observation is taken from it
``add_command``        forward speed and yaw rate that answer the observation of that stamp (with
                       ``discrete_actions``: mapped to the index of the table entry it is)
``add_actor_output``   a classified actor's score u for that stamp (``classified``: the action learned,
                       once its command shows the simulator flew the table entry classify(u) names)
``add_step_info``      an :class:`~dacsac_trainer.assembler.StepRecord` (reward and done of the step)
=====================  ===========================================================================

Each returns False when it rejected the piece; the reason is counted in :attr:`SimSession.counters`
and passed to the ``warn(key, text)`` callback (the adapter throttles and logs it). Pairing is the
:class:`~dacsac_trainer.assembler.TransitionAssembler`'s: by stamp and step id, never by arrival.

Episodes: only episodes the session was told about with :meth:`SimSession.episode_started` are handed
out (the simulator's own episodes before the trainer came up are dropped), one at a time by
:meth:`SimSession.poll`; an episode whose end was seen but whose pieces never all arrived is handed out
without them after ``flush_s``. The trainer calls :meth:`SimSession.episode_learned` when it is done with
it. A live trainer obtains the episode id from the simulator's ``reset`` answer; a bag reader, which sees
no reset, calls :meth:`SimSession.episode_started` with the id of each recorded episode.

States (:attr:`SimSession.state`)::

    starting --begin_reset--> resetting --reset_accepted--> running --poll--> learning
       ^                         |  ^                                            |
       |   reset_failed (retry)  |  | reset_failed (retry: timed out)           | episode_learned
       +-------------------------+  +-----------+                                v
                                                                              starting ...
    resetting --reset_failed, no retry left--> failed        any --stop--> idle

A reset that gets no answer within ``reset_timeout`` (:meth:`SimSession.reset_overdue`) or is refused
counts as a failed attempt; after ``1 + reset_retries`` failed attempts in a row the session gives up
(state ``failed``) and never hands out another episode.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from dacsac_policy.classified import classify
from dacsac_policy.preprocess import ImageError, decode_depth_image, heading_state

from dacsac_trainer.assembler import FinishedEpisode, StepRecord, TransitionAssembler

STARTING, RESETTING, RUNNING, LEARNING, IDLE, FAILED = (
    "starting", "resetting", "running", "learning", "idle", "failed")
IN_FLIGHT = (RESETTING, RUNNING, LEARNING)  # states that hold an episode of the budget
COUNTERS = ("bad_images", "bad_commands", "bad_odom", "bad_goals", "rejected_step_info", "foreign_episodes",
            "flushed_episodes", "reset_failures", "lost_episodes")


@dataclass
class SessionSettings:
    """Settings all sessions of one trainer share (a parameter change reaches every session at once)."""

    world: str = ""  # sent with every reset; "" = the simulator's own
    obstacle_order: str = ""
    first_seed: int = -1  # seed of a session's first reset; < 0 = the simulator's stream
    flush_s: float = 5.0  # hand out an episode without its missing pieces this long after its end
    reset_timeout: float = 10.0  # a reset without an answer after this long is a failed attempt (s)
    reset_retries: int = 3  # failed attempts in a row tolerated after the first; then the session fails
    # a running episode with no step_info for this long (and no end seen) is lost: reset again (0 = off).
    # A lockstep simulator republishes an unanswered observation every republish_timeout (2 s).
    silence_s: float = 30.0
    max_range_m: float = 20.0  # no-return depth (m) for decoded images


@dataclass(frozen=True)
class ResetRequest:
    """What one ``reset`` call asks of the simulator (the fields of ``dacsac_interfaces/srv/Reset``)."""

    world: str
    obstacle_order: str
    seed: int
    attempt: int  # 1 for the first try of this reset


PAIR_LIMIT = 64  # classified: commands and actor outputs kept while waiting for the other of their stamp
DISCRETE_TOLERANCE = 1e-3  # m/s and rad/s: a command further from every table entry is no discrete action


def discrete_index(v: float, w: float, table: Any, tolerance: float = DISCRETE_TOLERANCE) -> int | None:
    """Index of the (v, yaw rate) entry of ``table`` nearest to the command, or None when no entry is
    within ``tolerance`` in both fields."""
    best, best_d = None, math.inf
    for k, (tv, tw) in enumerate(table):
        dv, dw = abs(v - tv), abs(w - tw)
        if dv <= tolerance and dw <= tolerance and dv + dw < best_d:
            best, best_d = k, dv + dw
    return best


def _ignore(*_args: Any) -> None:
    return None


@dataclass
class SimSession:
    """The episode session of one simulator; see the module docstring for the protocol."""

    ns: str
    action_low: np.ndarray
    action_high: np.ndarray
    settings: SessionSettings = field(default_factory=SessionSettings)
    expected_size: tuple[int, int] | None = None  # (height, width) the learner config renders
    warn: Callable[[str, str], None] = _ignore  # (throttle key, text): rejected pieces, odd input
    note: Callable[[str], None] = _ignore  # plain information (dropped foreign episodes)
    max_pending: int = 4096
    # discrete learners: (v, yaw rate) of each action index; a command is learned as the index of the
    # entry it matches within discrete_tolerance (both fields), any other command is rejected
    discrete_actions: tuple[tuple[float, float], ...] | None = None
    discrete_tolerance: float = DISCRETE_TOLERANCE
    # classified learners (dacsac_policy.classified; discrete_actions is their table): the dead band. The
    # action learned is the actor's score u (add_actor_output), what the critic must see, taken only
    # when the command of its stamp is the table entry classify(u) names; any other pair is rejected
    classified: float | None = None
    # learners whose state_layout is heading_command (uav_sim EnvConfig.state_command): each observation's
    # state also gets the command flown in the step before it, (v m/s, yaw rate rad/s), (0, 0) at step 0
    command_state: bool = False

    def __post_init__(self) -> None:
        self.action_low = np.asarray(self.action_low, dtype=np.float32)
        self.action_high = np.asarray(self.action_high, dtype=np.float32)
        self.assembler = TransitionAssembler(("depth", "odom"), make_obs=self._make_obs,
                                             max_pending=self.max_pending)
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self.state = STARTING
        self.goal: tuple[float, float] | None = None
        self.owned: set[int] = set()  # episodes this session started and has not handed out
        self.held: list[FinishedEpisode] = []  # finished while a reset answer was pending
        self.end_seen: float | None = None  # when the terminal step_info of the running episode came
        self.first_reset = True
        self.attempts = 0  # failed reset attempts in a row
        self.reset_sent = 0.0
        self.episode_started_at = 0.0
        self.last_step_info_at = 0.0  # when any step_info of this simulator last came
        self.failure = ""  # why the session gave up
        self._ready: list[FinishedEpisode] = []  # owned, finished, not yet handed out
        self._size_checked = False
        self._flown: OrderedDict[int, int] = OrderedDict()  # classified: stamp -> table index flown
        self._scores: OrderedDict[int, float] = OrderedDict()  # classified: stamp -> the actor's u

    @property
    def label(self) -> str:
        return self.ns or "(own namespace)"

    @property
    def in_flight(self) -> bool:
        """True while an episode of the budget is being reset, flown or learned."""
        return self.state in IN_FLIGHT

    @property
    def has_finished(self) -> bool:
        """A finished episode waits in the assembler (poll soon)."""
        return self.assembler.has_finished

    def _reject(self, counter: str, key: str, text: str) -> bool:
        self.counters[counter] += 1
        self.warn(key, f"[{self.label}] {text}")
        return False

    def _make_obs(self, parts: dict[str, Any]) -> dict[str, np.ndarray]:
        if self.goal is None:
            raise ValueError("no goal received yet")
        x, y, yaw = parts["odom"]
        return {"depth": parts["depth"][None],
                "state": np.asarray(heading_state(x, y, yaw, *self.goal), dtype=np.float32)}

    # ------------------------------------------------------------------------------- pieces in
    def add_image(self, stamp: int, encoding: str, height: int, width: int, step: int, data: bytes,
                  is_bigendian: bool = False) -> bool:
        """A depth image as ``sensor_msgs/Image`` carries it (32FC1 metres or 16UC1 millimetres)."""
        try:
            depth = decode_depth_image(encoding, height, width, step, data, is_bigendian,
                                       self.settings.max_range_m)
        except ImageError as exc:
            return self._reject("bad_images", "image", f"dropped a depth image: {exc}")
        return self.add_depth(stamp, depth)

    def add_depth(self, stamp: int, depth: np.ndarray) -> bool:
        if self.expected_size is not None and depth.shape != self.expected_size and not self._size_checked:
            self._size_checked = True
            h, w = self.expected_size
            self.warn(f"size_{self.ns}",
                      f"[{self.label}] depth images are {depth.shape[1]}x{depth.shape[0]} but the learner "
                      f"config's env renders {w}x{h} (evaluation uses the config): set the simulator's "
                      "image_width/height and the config's env alike")
        self.assembler.add_part(stamp, "depth", depth)
        return True

    def add_odom(self, stamp: int, x: float, y: float, yaw: float) -> bool:
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            return self._reject("bad_odom", "odom", "dropped odometry with a non-finite pose")
        self.assembler.add_part(stamp, "odom", (float(x), float(y), float(yaw)))
        return True

    def set_goal(self, x: float, y: float) -> bool:
        if not (math.isfinite(x) and math.isfinite(y)):
            return self._reject("bad_goals", "goal", "ignored a goal with a non-finite position")
        self.goal = (float(x), float(y))
        return True

    def add_command(self, stamp: int, v: float, w: float) -> bool:
        """The policy's command for the observation ``stamp``, clipped to the action bounds as the
        simulator clips it. A command of exactly zero is the policy's "no action" (no weights, emergency
        stop, bad image): the simulator hovers, which is no action of the policy, so it is left out."""
        if not (math.isfinite(v) and math.isfinite(w)):
            return self._reject("bad_commands", "cmd", f"dropped a non-finite cmd_vel ({v}, {w})")
        if v == 0.0 and w == 0.0:
            return self._reject("bad_commands", "zero",
                                "zero cmd_vel (policy had no action); transition left out")
        if self.discrete_actions is not None:
            index = discrete_index(v, w, self.discrete_actions, self.discrete_tolerance)
            if index is None:
                return self._reject("bad_commands", "off_table",
                                    f"cmd_vel ({v:.4f} m/s, {w:.4f} rad/s) is none of the discrete actions "
                                    f"{self.discrete_actions}; transition left out")
            if self.classified is not None:
                return self._pair(stamp, flown=index)
            self.assembler.add_action(stamp, index)
            return True
        action = np.clip(np.array([v, w], dtype=np.float32), self.action_low, self.action_high)
        self.assembler.add_action(stamp, action)
        return True

    def add_actor_output(self, stamp: int, u: float) -> bool:
        """A classified actor's score u in [-1, 1] for the observation ``stamp`` (policy/action)."""
        if self.classified is None:
            return False
        if not (math.isfinite(u) and -1.0 <= u <= 1.0):
            return self._reject("bad_commands", "score", f"dropped an actor output {u} outside [-1, 1]")
        return self._pair(stamp, score=float(u))

    def _pair(self, stamp: int, flown: int | None = None, score: float | None = None) -> bool:
        """Learn u for ``stamp`` once both its table index flown and its score u came, if they agree."""
        if flown is not None:
            self._flown[stamp] = flown
        if score is not None:
            self._scores[stamp] = score
        if stamp not in self._flown or stamp not in self._scores:
            for table in (self._flown, self._scores):
                while len(table) > PAIR_LIMIT:
                    table.popitem(last=False)
            return True
        index, u = self._flown.pop(stamp), self._scores.pop(stamp)
        named = classify(u, self.classified)
        if named != index:
            return self._reject("bad_commands", "classified",
                                f"cmd_vel flew table entry {index} but the actor's output {u:.4f} classifies "
                                f"as {named} (dead band {self.classified:.4f}): the policy's mapping is not "
                                "the learner's; transition left out")
        self.assembler.add_action(stamp, np.array([u], dtype=np.float32))
        return True

    def add_step_info(self, stamp: int, record: StepRecord, now: float) -> bool:
        self.last_step_info_at = now
        if not self.assembler.add_step_info(stamp, record):
            reason = self.assembler.stats.last_reject
            if "old episode" in reason or "reported twice" in reason or "second step_info" in reason:
                return False  # the simulator republishes a waiting observation: expected, not an error
            if (record.done and self.state == RUNNING and record.episode_id in self.owned
                    and self.assembler.current_episode_id != record.episode_id):
                # The simulator ended an episode this session started but could not assemble (its
                # first step never arrived): it now waits for a reset that would never come. Give the
                # episode up and ask for a new one instead of waiting forever.
                self.owned.discard(record.episode_id)
                self.counters["lost_episodes"] += 1
                self.state = STARTING
                self.warn("lost", f"[{self.label}] episode {record.episode_id} ended but its first step "
                          f"never arrived ({reason}); dropped, resetting again")
                return False
            return self._reject("rejected_step_info", "step_info", f"ignored step_info: {reason}")
        if record.done:
            self.end_seen = now
        return True

    # ------------------------------------------------------------------------- reset bookkeeping
    def begin_reset(self, now: float) -> ResetRequest:
        """The adapter is about to call ``reset``; returns what to ask for."""
        s = self.settings
        self.state = RESETTING
        self.reset_sent = now
        return ResetRequest(world=str(s.world), obstacle_order=str(s.obstacle_order),
                            seed=int(s.first_seed) if self.first_reset else -1, attempt=self.attempts + 1)

    def reset_overdue(self, now: float) -> bool:
        """The pending reset has had no answer for ``reset_timeout`` seconds."""
        return self.state == RESETTING and now - self.reset_sent > float(self.settings.reset_timeout)

    def reset_failed(self, reason: str) -> bool:
        """A reset attempt timed out, was refused or failed; returns True when it may be retried.

        With retries left the session goes back to ``starting`` (the adapter resets again); otherwise
        it gives up: state ``failed``, :attr:`failure` says why, nothing it holds is handed out."""
        self.counters["reset_failures"] += 1
        self.attempts += 1
        if self.attempts <= int(self.settings.reset_retries):
            self.state = STARTING
            return True
        self.failure = (f"reset failed {self.attempts} time(s) in a row (reset_retries "
                        f"{self.settings.reset_retries}); last: {reason}")
        self.state = FAILED
        self.owned.clear()
        self.held.clear()
        return False

    def reset_accepted(self, episode_id: int, now: float) -> None:
        """The simulator started ``episode_id`` for this session's reset."""
        self.attempts = 0
        self.first_reset = False
        self.episode_started(episode_id, now)

    def episode_started(self, episode_id: int, now: float) -> None:
        """Learn episode ``episode_id`` of this simulator when it ends (a reset answer, or a bag reader's
        recorded episode); the session is ``running`` until it hands it out."""
        self.owned.add(int(episode_id))
        self.assembler.expect(int(episode_id))
        self.state = RUNNING
        self.end_seen = None
        self.episode_started_at = now
        held, self.held = self.held, []
        for ep in held:
            self._route(ep)

    def silent(self, now: float) -> bool:
        """The running episode has sent no step_info for ``silence_s`` and its end was not seen."""
        limit = float(self.settings.silence_s)
        quiet_since = max(self.episode_started_at, self.last_step_info_at)
        return (limit > 0 and self.state == RUNNING and self.end_seen is None and not self._ready
                and now - quiet_since > limit)

    def give_up_silent(self, now: float) -> None:
        """Drop the silent running episode (its messages are lost) and ask for a new reset."""
        quiet = now - max(self.episode_started_at, self.last_step_info_at)
        self.owned.clear()
        self.counters["lost_episodes"] += 1
        self.state = STARTING
        self.warn("silent", f"[{self.label}] no step_info for {quiet:.0f} s while its episode ran: its "
                  "messages are lost (a DDS link down, a simulator that stopped publishing); dropped, "
                  "resetting again")

    # ---------------------------------------------------------------------------- episodes out
    def poll(self, now: float) -> FinishedEpisode | None:
        """The finished episode to learn now, if any (the session is then ``learning``)."""
        if self.state not in (RUNNING, RESETTING):
            return None
        finished = self.assembler.poll()
        if (not finished and self.assembler.waiting_for_end and self.end_seen is not None
                and now - self.end_seen > float(self.settings.flush_s)):
            ep = self.assembler.flush()
            if ep is not None:
                self.counters["flushed_episodes"] += 1
                self.warn("flush", f"[{self.label}] episode {ep.episode_id} finished without "
                          f"{ep.missing} transition(s) whose pieces never arrived")
            finished = self.assembler.poll()
        for ep in finished:
            self._route(ep)
        if self.state == RUNNING and self._ready:
            self.state = LEARNING
            return self._ready.pop(0)
        return None

    def _twist(self, action: Any) -> tuple[float, float]:
        """The (v, yaw rate) the simulator flew for a learned action (a table entry for discrete and
        classified learners, the clipped command itself for continuous ones)."""
        if self.discrete_actions is None:
            a = np.asarray(action, dtype=np.float32).reshape(2)
            return float(a[0]), float(a[1])
        index = int(action) if self.classified is None else classify(float(np.asarray(action).reshape(-1)[0]),
                                                                     self.classified)
        v, w = self.discrete_actions[index]
        return float(v), float(w)

    def _with_commands(self, ep: FinishedEpisode) -> FinishedEpisode:
        """``ep`` with the previous command appended to every state (command_state). A transition whose
        step before it is missing (a flushed episode) is left out: its previous command is unknown."""
        def extend(obs: dict[str, np.ndarray], command: tuple[float, float]) -> dict[str, np.ndarray]:
            state = np.concatenate([np.asarray(obs["state"], np.float32), np.asarray(command, np.float32)])
            return {**obs, "state": state}

        flown = {t.step: self._twist(t.action) for t in ep.transitions}
        kept = []
        for t in ep.transitions:
            before = (0.0, 0.0) if t.step == 0 else flown.get(t.step - 1)
            if before is None:
                ep.missing += 1
                continue
            kept.append(replace(t, obs=extend(t.obs, before), next_obs=extend(t.next_obs, flown[t.step])))
        ep.transitions = kept
        return ep

    def _route(self, ep: FinishedEpisode) -> None:
        if self.command_state:
            ep = self._with_commands(ep)
        if self.state == RESETTING:
            self.held.append(ep)  # its owner is known once the reset is answered
            return
        if ep.episode_id not in self.owned or ep.interrupted:
            self.counters["foreign_episodes"] += 1
            why = "interrupted" if ep.interrupted else "not started by this trainer"
            self.note(f"[{self.label}] dropped episode {ep.episode_id} ({ep.length} steps): {why}")
            return
        self.owned.discard(ep.episode_id)
        if self.state == RUNNING and not self._ready:
            self._ready.append(ep)

    def episode_learned(self) -> None:
        """The trainer is done with the episode :meth:`poll` handed out: the session wants a reset."""
        if self.state == LEARNING:
            self.state = STARTING

    def stop(self) -> None:
        """No more episodes from this session (budget spent); a failed session stays failed."""
        if self.state != FAILED:
            self.state = IDLE
