"""The rclpy side of ``dacsac collect``: per simulator, a reset client (a timeout per call, a bounded
number of retries), the relay of the policy node's commands (plus noise, or uniform random actions for
a share of the episodes) to the simulator, and the step_info bookkeeping that says which episode a
message belongs to. Only episodes its resets started are answered: a simulator's own episode 0,
republished while it waits for its first reset, never gets a command.

Commands: forward speed (m/s) and yaw rate (rad/s), body frame, stamped with the observation they
answer (the lockstep contract of sim_node).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from dacsac_ros.stamps import stamp_to_ns

from dacsac_trainer.action_bounds import DEFAULT_ACTION_HIGH, DEFAULT_ACTION_LOW
from dacsac_trainer.bags.types import unmatched


@dataclass
class SimDriver:
    """What the driver knows about one simulator."""

    ns: str
    episode_id: int | None = None  # the episode it started and waits to end
    mode: str = "policy"
    steps: int = 0
    reward: float = 0.0
    reset_pending: bool = False
    answered: dict[int, tuple[float, float]] = field(default_factory=dict)  # stamp -> command sent
    seen: set[int] = field(default_factory=set)  # stamps of step_info already counted
    # policy answers to observations whose step_info has not shown them to be of the driven episode yet
    early: dict[int, tuple[Any, float, float]] = field(default_factory=dict)  # stamp -> (stamp msg, v, w)
    held: list[Any] = field(default_factory=list)  # step_info that came while a reset was unanswered
    finished: bool = False
    seed: int | None = None  # the seed of its first reset (then the simulator's own stream)
    reset_future: Any = None  # the pending reset call
    reset_sent: float = 0.0  # when it was sent (time.monotonic)
    attempts: int = 0  # failed reset attempts in a row


class Collector:
    """The rclpy side: reset clients, command relay, step_info bookkeeping for every namespace."""

    def __init__(
        self,
        node: Any,
        namespaces: list[str],
        episodes: int,
        relay: bool,
        noise: float,
        random_share: float,
        seed: int,
        world: str,
        order: str,
        reset_timeout_s: float = 10.0,
        reset_retries: int = 3,
    ) -> None:
        from dacsac_interfaces.msg import StepInfo
        from dacsac_interfaces.srv import Reset
        from dacsac_ros.qos import reliable_qos
        from geometry_msgs.msg import TwistStamped

        self.node, self.episodes, self.relay, self.noise = node, int(episodes), relay, float(noise)
        self.random_share = float(random_share)
        self.rng = np.random.default_rng(seed)
        self.world, self.order = world, order
        self.low = np.asarray(DEFAULT_ACTION_LOW, np.float64)
        self.high = np.asarray(DEFAULT_ACTION_HIGH, np.float64)
        self.twist_t = TwistStamped
        self.reset_t = Reset
        self.started = 0
        self.done: list[dict[str, Any]] = []
        self.first_seed = seed
        self.reset_timeout_s, self.reset_retries = float(reset_timeout_s), int(reset_retries)
        qos = reliable_qos(100)
        self.sims: dict[str, SimDriver] = {}
        self.pubs: dict[str, Any] = {}
        self.clients: dict[str, Any] = {}
        self.subs: list[Any] = []  # step_info (and policy/cmd_vel) subscriptions
        self.failure: str | None = None  # set (from a callback) when a simulator's resets gave up
        for k, ns in enumerate(namespaces):
            d = self.sims[ns] = SimDriver(ns)
            self.pubs[ns] = node.create_publisher(TwistStamped, f"/{ns}/cmd_vel", 10)
            self.clients[ns] = node.create_client(Reset, f"/{ns}/reset")
            self.subs.append(
                node.create_subscription(
                    StepInfo, f"/{ns}/step_info", lambda m, d=d: self._on_step(d, m), qos
                )
            )
            if relay:
                self.subs.append(
                    node.create_subscription(
                        TwistStamped, f"/{ns}/policy/cmd_vel", lambda m, d=d: self._on_policy(d, m), qos
                    )
                )
            d.seed = seed + 1000 * k

    # ---------------------------------------------------------------------------------- resets
    def ready(self) -> bool:
        """Every reset service is up and every step_info / policy command publisher is matched."""
        return all(c.service_is_ready() for c in self.clients.values()) and all(
            s.get_publisher_count() > 0 for s in self.subs
        )

    def unrecorded(self, matched: dict[str, int]) -> list[str]:
        """Topics the recorder has not matched a publisher on yet (``matched``: its last event)."""
        return unmatched(matched, list(self.sims))

    def start_next(self, d: SimDriver) -> None:
        if self.started >= self.episodes:
            d.finished = True
            return
        self.started += 1
        d.mode = "random" if (not self.relay or self.rng.random() < self.random_share) else "policy"
        self._send_reset(d)

    def _send_reset(self, d: SimDriver) -> None:
        d.reset_pending, d.reset_sent = True, time.monotonic()
        req = self.reset_t.Request(world=self.world, obstacle_order=self.order, seed=-1)
        if d.seed is not None:
            req.seed = int(d.seed)
        d.reset_future = self.clients[d.ns].call_async(req)
        d.reset_future.add_done_callback(lambda f, d=d: self._reset_done(d, f))

    def check_resets(self, now: float) -> None:
        """A reset without an answer after reset_timeout_s is a failed attempt (retried)."""
        for d in self.sims.values():
            if d.reset_pending and d.reset_future is not None and now - d.reset_sent > self.reset_timeout_s:
                self.clients[d.ns].remove_pending_request(d.reset_future)
                d.reset_future = None
                self._reset_failed(d, f"no answer within {self.reset_timeout_s:g} s")

    def _reset_failed(self, d: SimDriver, why: str) -> None:
        """Retry a failed reset up to reset_retries times in a row, then give up on the whole run: a
        bag with one simulator missing would not be the data set asked for."""
        d.attempts += 1
        if d.attempts > self.reset_retries:
            raise RuntimeError(f"[{d.ns}] reset failed {d.attempts} time(s) in a row; last: {why}")
        self.node.get_logger().warning(f"[{d.ns}] {why}; retrying (attempt {d.attempts + 1} of "
                                       f"{self.reset_retries + 1})")
        self._send_reset(d)

    def _reset_done(self, d: SimDriver, fut: Any) -> None:
        if fut is not d.reset_future:
            return  # an attempt already given up on (timed out) answered after all
        d.reset_pending, d.reset_future = False, None
        held, d.held = d.held, []
        try:
            res = fut.result()
        except Exception as exc:  # the service went away mid-call
            res, why = None, f"reset call failed: {exc}"
        else:
            why = f"reset refused: {getattr(res, 'message', '') or 'no response'}"
        if res is None or not res.accepted:
            try:
                self._reset_failed(d, why)
            except RuntimeError as exc:
                self.failure = str(exc)
            return
        d.attempts, d.seed = 0, None
        # Only the answer says which episode the reset started: a step 0 that came before it may be the
        # simulator's own episode 0 republished while it waited, which must never be answered.
        d.episode_id, d.steps, d.reward, d.answered, d.seen = int(res.episode_id), 0, 0.0, {}, set()
        for msg in held:
            self._on_step(d, msg)

    # -------------------------------------------------------------------------------- commands
    def _send(self, d: SimDriver, stamp: Any, v: float, w: float) -> None:
        msg = self.twist_t()
        msg.header.stamp = stamp
        msg.header.frame_id = "base_link"
        msg.twist.linear.x, msg.twist.angular.z = float(v), float(w)
        self.pubs[d.ns].publish(msg)

    def _on_step(self, d: SimDriver, msg: Any) -> None:
        if d.episode_id is None:
            if d.reset_pending:
                d.held.append(msg)  # handled once the reset's answer names the new episode
            return
        if int(msg.episode_id) != d.episode_id:
            return
        key = stamp_to_ns(msg.header.stamp)
        new = key not in d.seen
        if new:  # the simulator republishes an unanswered observation with its stamp
            d.seen.add(key)
            d.reward += float(msg.reward)
            d.steps = int(msg.step)
            for old in [s for s in d.early if s < key]:  # stamps only grow: never needed again
                del d.early[old]
        if msg.terminated or msg.truncated:
            if new:
                self.done.append(
                    {
                        "ns": d.ns,
                        "episode_id": d.episode_id,
                        "mode": d.mode,
                        "steps": d.steps,
                        "outcome": int(msg.outcome),
                        "reward": round(d.reward, 4),
                    }
                )
                d.episode_id = None
                self.start_next(d)
            return
        if d.mode == "random":
            if key not in d.answered:
                d.answered[key] = tuple(float(x) for x in self.rng.uniform(self.low, self.high))
            self._send(d, msg.header.stamp, *d.answered[key])
        elif key in d.early:  # the policy answered before this step_info came
            self._answer(d, *d.early.pop(key))

    def _on_policy(self, d: SimDriver, msg: Any) -> None:
        if d.mode != "policy" or (d.episode_id is None and not d.reset_pending):
            return
        key = stamp_to_ns(msg.header.stamp)
        v, w = float(msg.twist.linear.x), float(msg.twist.angular.z)
        if v == 0.0 and w == 0.0:
            return  # the policy has no action (no weights yet, bad image): the simulator republishes
        if d.episode_id is None or key not in d.seen:
            # not known to be an observation of the driven episode (yet): its step_info answers it
            d.early[key] = (msg.header.stamp, v, w)
            while len(d.early) > 64:
                del d.early[min(d.early)]
            return
        self._answer(d, msg.header.stamp, v, w)

    def _answer(self, d: SimDriver, stamp: Any, v: float, w: float) -> None:
        """Send the policy's command (plus noise) for the observation ``stamp`` of the driven episode."""
        key = stamp_to_ns(stamp)
        prev = d.answered.get(key)
        if prev is not None:
            v, w = prev  # a republished observation gets the same command
        elif self.noise > 0:
            a = np.array([v, w])
            half = (self.high - self.low) / 2
            a = np.clip(a + self.rng.normal(0.0, self.noise, 2) * half, self.low, self.high)
            v, w = float(a[0]), float(a[1])
        d.answered[key] = (v, w)
        self._send(d, stamp, v, w)

    @property
    def all_done(self) -> bool:
        return len(self.done) >= self.episodes
