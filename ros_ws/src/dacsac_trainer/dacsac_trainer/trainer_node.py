"""ROS 2 trainer node: lockstep simulator topics -> whole episodes -> the Learner -> policy/weights.

For each simulator namespace in ``namespaces`` (``""`` = this node's own namespace) it subscribes
(docs/architecture.md, relative names):

  sub  <ns>/depth/image     sensor_msgs/Image 32FC1 m / 16UC1 mm            reliable, depth queue_depth
  sub  <ns>/odom            nav_msgs/Odometry                               reliable, depth queue_depth
  sub  <ns>/goal            geometry_msgs/PoseStamped                       reliable, transient local
  sub  <ns>/cmd_vel         geometry_msgs/TwistStamped (stamp = observation) reliable, depth queue_depth
  sub  <ns>/step_info       dacsac_interfaces/StepInfo                      reliable, depth queue_depth
  pub  <ns>/policy/weights  dacsac_interfaces/PolicyWeights (safetensors)   reliable, transient local
  cli  <ns>/reset           dacsac_interfaces/Reset
  sub  /diagnostics         (reads the policy nodes' weight_version before the first reset)

Pairing (``dacsac_trainer.assembler``): observation s_t = preprocessed depth + heading state (odom and
goal) at stamp t, action a_t = cmd_vel stamped t, reward and done from step_info(t+1), joined by stamp
and step id, never by arrival order. The running episode is held apart; when it ends it goes to the
``Learner`` (success or failure pool), which runs delayed learning in a worker thread (the DDS loop keeps
spinning; the simulator waits for ``reset``). Then this namespace's policy gets the new weights (its
version rises) and the trainer calls ``reset``. Each simulator has its own policy node, so a policy's
weights change only between its own episodes.

Only episodes this node started with ``reset`` are learned; anything else (an episode the simulator ran
before the trainer came up, malformed images, non-finite commands, step_info of unknown episodes) is
logged (throttled), counted and dropped. Checkpoints: every ``checkpoint_every`` episodes and on
SIGINT/SIGTERM or at the end of the budget (``checkpoint_dir``/checkpoint.pt, the format of
``dacsac train``); ``resume`` continues from it. Every ``eval.every_episodes`` (learner config) a
deterministic in-process evaluation keeps the best actor in best.pt. Logs as ``dacsac train`` writes
them (progress.csv, tb/, reward_curve.png, config.json) plus episodes.csv and trainer_summary.json.
Progress goes to stdout as ``DACSAC_PROGRESS {json}`` lines, which ``dacsac ros-train`` shows.
"""

from __future__ import annotations

import concurrent.futures
import csv
import json
import math
import signal
import sys
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from dacsac_interfaces.msg import PolicyWeights, StepInfo
from dacsac_interfaces.srv import Reset
from dacsac_policy.preprocess import ImageError, decode_depth_image, heading_state
from dacsac_policy.weights import WEIGHTS_FORMAT
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Image

from dacsac_trainer.assembler import FinishedEpisode, StepRecord, TransitionAssembler

PROGRESS_PREFIX = "DACSAC_PROGRESS "
NS = 1_000_000_000
OUTCOME_NAMES = {
    StepInfo.OUTCOME_RUNNING: "running",
    StepInfo.OUTCOME_COLLISION: "collision",
    StepInfo.OUTCOME_ARRIVED: "arrived",
    StepInfo.OUTCOME_HEIGHT_OVERRUN: "height_overrun",
    StepInfo.OUTCOME_MAX_STEPS: "max_steps",
}
CHECKPOINT_NAME = "checkpoint.pt"

PARAMETERS: dict[str, tuple[Any, str]] = {
    "config": ("", "learner config YAML (dacsac_trainer TrainConfig); empty = config/default.yaml"),
    "episodes": (100, "episode budget: stop after this many learned episodes in total (resumed ones count)"),
    "checkpoint_dir": ("runs/ros-train", "folder for checkpoint.pt, episodes.csv, reward_curve.png"),
    "checkpoint_every": (25, "save a checkpoint every K learned episodes (0 = only at the end)"),
    "resume": (False, "continue from checkpoint_dir/checkpoint.pt if it exists"),
    "save_buffers": (True, "include the replay pools in checkpoints (needed for an exact resume)"),
    "namespaces": ([""], "simulator namespaces, e.g. [sim0, sim1]; \"\" = this node's namespace"),
    "seed": (0, "learner seed (network init, sampling)"),
    "world": ("", "world requested in every reset (empty = the simulator's own)"),
    "obstacle_order": ("", "obstacle order requested in every reset (empty = the simulator's own)"),
    "reset_seed": (-1, "seed sent with the first reset of each simulator (< 0 = the simulator's stream)"),
    "max_range_m": (0.0, "depth no-return value (m); 0 = the learner config's env.max_range or 20"),
    "torch_threads": (0, "torch threads for learning (0 = torch's default)"),
    "queue_depth": (1000, "reader queue of every subscription (the trainer is not in the lockstep loop, so "
                    "it may lag behind it; a short keep-last queue would drop pieces)"),
    "wait_for_policy_s": (20.0, "before the first reset, wait this long for each policy node to report "
                          "loaded weights on /diagnostics (0 = do not wait)"),
    "episode_flush_s": (5.0, "finish an episode without its missing pieces this long after its last step"),
    "reset_timeout_s": (10.0, "retry a reset call that got no answer within this time"),
    "success_window": (20, "episodes in the moving success rate and mean reward"),
    "warn_period_s": (5.0, "seconds between repeats of one warning"),
    "plot": (True, "draw reward_curve.png at checkpoints and at the end"),
    "evaluate": (True, "periodic deterministic evaluation in this process (learner config eval: every "
                 "N episodes, best.pt); the simulators wait meanwhile"),
    "tensorboard": (True, "write TensorBoard scalars to checkpoint_dir/tb (as dacsac train does)"),
}


def _qos(depth: int, latched: bool = False) -> QoSProfile:
    return QoSProfile(
        depth=depth,
        reliability=QoSReliabilityPolicy.RELIABLE,
        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL if latched else QoSDurabilityPolicy.VOLATILE,
    )


def stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * NS + int(stamp.nanosec)


def yaw_of(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def step_record(msg: StepInfo) -> StepRecord:
    return StepRecord(
        episode_id=int(msg.episode_id), step=int(msg.step), reward=float(msg.reward),
        terminated=bool(msg.terminated), truncated=bool(msg.truncated),
        outcome=OUTCOME_NAMES.get(int(msg.outcome), f"outcome_{int(msg.outcome)}"),
        distance_to_goal=float(msg.distance_to_goal),
    )


@dataclass
class SimLink:
    """Everything the trainer keeps about one simulator (one namespace)."""

    ns: str
    assembler: TransitionAssembler
    weights_pub: Any = None
    reset_client: Any = None
    goal: tuple[float, float] | None = None
    state: str = "starting"  # starting -> resetting -> running -> learning -> resetting ... -> idle
    reset_future: Any = None
    reset_sent: float = 0.0
    owned: set[int] = field(default_factory=set)
    held: list[FinishedEpisode] = field(default_factory=list)  # finished while a reset answer is pending
    end_seen: float | None = None
    policy_version: int | None = None
    pushed_version: int | None = None
    first_reset: bool = True
    counted: bool = False
    size_checked: bool = False  # the episode this reset starts is already counted in episodes_started
    episode_started: float = 0.0

    @property
    def label(self) -> str:
        return self.ns or "(own namespace)"


class TrainerNode(Node):
    """Feeds finished lockstep episodes from N simulators to one Learner and pushes its weights."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("trainer_node", **kwargs)
        for name, (default, _text) in PARAMETERS.items():
            self.declare_parameter(name, default)
        self.p: dict[str, Any] = {name: self.get_parameter(name).value for name in PARAMETERS}
        self._last_warn: dict[str, float] = {}
        self.out_dir = Path(str(self.p["checkpoint_dir"])).expanduser().resolve()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.checkpoint_path = self.out_dir / CHECKPOINT_NAME
        self.stopping = False
        self.finished = False

        # The learner is created and used only on the worker thread (torch state is not shared).
        self._worker = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="learner")
        self._jobs: deque[tuple[SimLink, FinishedEpisode]] = deque()
        self._job: concurrent.futures.Future | None = None
        self._job_link: SimLink | None = None
        self.learner: Any = None
        init = self._worker.submit(self._init_learner).result()
        self.version, payload, self.episodes_done, self.transitions, self.max_range_m = init
        self._payload = payload
        self._action_low = np.asarray(self.learner.actor_config.action_low, dtype=np.float32)
        self._action_high = np.asarray(self.learner.actor_config.action_high, dtype=np.float32)
        if self.learner.discrete:
            raise ValueError("trainer_node learns continuous actions only (config action_mode: continuous)")
        self._job_episode: FinishedEpisode | None = None
        self._eval_env: Any = None
        extra = getattr(self, "_resumed_extra", {}) or {}
        self.best_success = float(extra.get("best_success", -1.0))
        self.evaluations: list[dict[str, Any]] = list(extra.get("evaluations", []))
        self._expected_size = self._env_image_size()
        self.episodes_started = self.episodes_done
        self.budget = int(self.p["episodes"])
        self.history: list[dict[str, Any]] = self._load_history()
        self._tb = None
        if self.p["tensorboard"]:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self._tb = SummaryWriter(str(self.out_dir / "tb"))
            except Exception as exc:  # tensorboard missing: the CSV logs remain
                self.get_logger().warning(f"no TensorBoard logs: {exc}")
        (self.out_dir / "config.json").write_text(json.dumps(self.learner.config.to_dict(), indent=2) + "\n")
        self.recent = deque((h["success"] for h in self.history[-int(self.p["success_window"]):]),
                            maxlen=int(self.p["success_window"]))
        self.recent_reward = deque((h["reward"] for h in self.history[-int(self.p["success_window"]):]),
                                   maxlen=int(self.p["success_window"]))
        self.counters = {"bad_images": 0, "bad_commands": 0, "bad_odom": 0, "bad_goals": 0,
                         "rejected_step_info": 0, "foreign_episodes": 0, "flushed_episodes": 0,
                         "reset_failures": 0, "updates": 0}
        self.started = time.monotonic()

        namespaces = [str(n).strip("/") for n in self.p["namespaces"]] or [""]
        if len(set(namespaces)) != len(namespaces):
            raise ValueError(f"parameter namespaces has duplicates: {namespaces}")
        self.links: list[SimLink] = []
        for ns in namespaces:
            self.links.append(self._make_link(ns))
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        # Episode ends, finished updates and reset answers wake the loop at once (the timer is a fallback
        # for time-outs): every wait at an episode boundary is simulator time lost.
        self._wake = self.create_guard_condition(self._tick)
        self.create_timer(0.05, self._tick)
        self.get_logger().info(
            f"trainer_node ready: {len(self.links)} simulator(s) {[lk.label for lk in self.links]}, "
            f"budget {self.budget} episodes ({self.episodes_done} done), weight version {self.version}, "
            f"checkpoints in {self.out_dir}")
        self._emit_progress(None, None)

    # ----------------------------------------------------------------------------------- setup
    def _init_learner(self) -> tuple[int, bytes, int, int, float]:
        """(worker thread) Build or resume the learner; returns its version, weights and counters."""
        import torch

        from dacsac_trainer.checkpoint import load_learner
        from dacsac_trainer.config import load_config
        from dacsac_trainer.learner import Learner

        if int(self.p["torch_threads"]) > 0:
            torch.set_num_threads(int(self.p["torch_threads"]))
        cfg = load_config(str(self.p["config"]) or None)
        max_range = float(self.p["max_range_m"]) or float(cfg.env.get("max_range", 20.0))
        extra: dict[str, Any] = {}
        if self.p["resume"] and self.checkpoint_path.is_file():
            self.learner, extra = load_learner(self.checkpoint_path)
            self.get_logger().info(f"resumed from {self.checkpoint_path}: {self.learner.episodes} episodes, "
                                   f"version {self.learner.version}")
        else:
            low, high = _action_bounds(cfg)
            self.learner = Learner(cfg, low, high, max_range_m=max_range, seed=int(self.p["seed"]))
        version, payload = self.learner.actor_weights()
        self._resumed_extra = extra
        episodes = int(extra.get("episode", extra.get("episodes", self.learner.episodes)))
        return (version, payload, episodes, int(extra.get("transitions", self.learner.total_steps)),
                float(self.learner.max_range_m))

    def _make_link(self, ns: str) -> SimLink:
        link = SimLink(ns, TransitionAssembler(("depth", "odom"), make_obs=None, max_pending=4096))
        link.assembler._make_obs = lambda parts, lk=link: self._make_obs(lk, parts)
        prefix = f"{ns}/" if ns else ""
        depth = int(self.p["queue_depth"])
        self.create_subscription(Image, prefix + "depth/image", lambda m, lk=link: self._on_depth(lk, m),
                                 _qos(depth))
        self.create_subscription(Odometry, prefix + "odom", lambda m, lk=link: self._on_odom(lk, m),
                                 _qos(depth))
        self.create_subscription(PoseStamped, prefix + "goal", lambda m, lk=link: self._on_goal(lk, m),
                                 _qos(1, latched=True))
        self.create_subscription(TwistStamped, prefix + "cmd_vel", lambda m, lk=link: self._on_cmd(lk, m),
                                 _qos(depth))
        self.create_subscription(StepInfo, prefix + "step_info", lambda m, lk=link: self._on_step_info(lk, m),
                                 _qos(depth))
        link.weights_pub = self.create_publisher(PolicyWeights, prefix + "policy/weights",
                                                 _qos(1, latched=True))
        link.reset_client = self.create_client(Reset, prefix + "reset")
        self._push_weights(link)
        return link

    # ------------------------------------------------------------------------------- helpers
    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= float(self.p["warn_period_s"]):
            self._last_warn[key] = now
            self.get_logger().warning(text)

    def _push_weights(self, link: SimLink) -> None:
        msg = PolicyWeights()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.version = int(self.version)
        msg.format = WEIGHTS_FORMAT
        msg.payload = self._payload
        link.weights_pub.publish(msg)
        link.pushed_version = int(self.version)

    def _make_obs(self, link: SimLink, parts: dict[str, Any]) -> dict[str, np.ndarray]:
        if link.goal is None:
            raise ValueError("no goal received yet")
        x, y, yaw = parts["odom"]
        return {"depth": parts["depth"][None],
                "state": np.asarray(heading_state(x, y, yaw, *link.goal), dtype=np.float32)}

    # ----------------------------------------------------------------------------- callbacks
    def _on_depth(self, link: SimLink, msg: Image) -> None:
        try:
            depth = decode_depth_image(msg.encoding, msg.height, msg.width, msg.step, bytes(msg.data),
                                       bool(msg.is_bigendian), self.max_range_m)
        except ImageError as exc:
            self.counters["bad_images"] += 1
            self._warn("image", f"[{link.label}] dropped a depth image: {exc}")
            return
        if depth.shape != self._expected_size and not link.size_checked:
            link.size_checked = True
            h, w = self._expected_size
            self.get_logger().warning(
                f"[{link.label}] depth images are {depth.shape[1]}x{depth.shape[0]} but the learner config's "
                f"env renders {w}x{h} (evaluation uses the config): set the simulator's image_width/height "
                "and the config's env alike")
        link.assembler.add_part(stamp_ns(msg.header.stamp), "depth", depth)
        self._after_piece(link)

    def _on_odom(self, link: SimLink, msg: Odometry) -> None:
        pose = msg.pose.pose
        x, y, yaw = float(pose.position.x), float(pose.position.y), yaw_of(pose.orientation)
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            self.counters["bad_odom"] += 1
            self._warn("odom", f"[{link.label}] dropped odometry with a non-finite pose")
            return
        link.assembler.add_part(stamp_ns(msg.header.stamp), "odom", (x, y, yaw))
        self._after_piece(link)

    def _on_goal(self, link: SimLink, msg: PoseStamped) -> None:
        x, y = float(msg.pose.position.x), float(msg.pose.position.y)
        if not (math.isfinite(x) and math.isfinite(y)):
            self.counters["bad_goals"] += 1
            self._warn("goal", f"[{link.label}] ignored a goal with a non-finite position")
            return
        link.goal = (x, y)

    def _on_cmd(self, link: SimLink, msg: TwistStamped) -> None:
        v, w = float(msg.twist.linear.x), float(msg.twist.angular.z)
        if not (math.isfinite(v) and math.isfinite(w)):
            self.counters["bad_commands"] += 1
            self._warn("cmd", f"[{link.label}] dropped a non-finite cmd_vel ({v}, {w})")
            return
        if v == 0.0 and w == 0.0:
            # The policy's "no action" (no weights, emergency stop, bad image): the simulator hovers,
            # which is no action of the policy; the transition is left out.
            self.counters["bad_commands"] += 1
            self._warn("zero", f"[{link.label}] zero cmd_vel (policy had no action); transition left out")
            return
        lo, hi = self._bounds
        link.assembler.add_action(stamp_ns(msg.header.stamp),
                                  np.clip(np.array([v, w], dtype=np.float32), lo, hi))
        self._after_piece(link)

    def _on_step_info(self, link: SimLink, msg: StepInfo) -> None:
        rec = step_record(msg)
        stamp = stamp_ns(msg.header.stamp)
        if not link.assembler.add_step_info(stamp, rec):
            reason = link.assembler.stats.last_reject
            if "old episode" in reason or "reported twice" in reason or "second step_info" in reason:
                return  # the simulator republishes a waiting observation: expected, not an error
            self.counters["rejected_step_info"] += 1
            self._warn("step_info", f"[{link.label}] ignored step_info: {reason}")
            return
        if rec.done:
            link.end_seen = time.monotonic()
        self._after_piece(link)

    def _after_piece(self, link: SimLink) -> None:
        if link.assembler.has_finished:
            self._tick()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            name = str(status.hardware_id)
            for link in self.links:
                own = self.get_namespace().rstrip("/")
                want = f"/{link.ns}/policy_node" if link.ns else f"{own}/policy_node"
                if name != want:
                    continue
                for kv in status.values:
                    if kv.key == "weight_version":
                        try:
                            link.policy_version = int(kv.value)
                        except ValueError:
                            link.policy_version = None

    @property
    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self._action_low, self._action_high

    # ----------------------------------------------------------------------------- main loop
    def _tick(self) -> None:
        if self.stopping:
            return
        now = time.monotonic()
        for link in self.links:
            self._drive(link, now)
        self._collect_job()
        if self._job is None and self._jobs:
            self._start_job()
        if (not self.finished and self.episodes_done >= self.budget and self._job is None and not self._jobs
                and all(lk.state in ("idle", "starting") for lk in self.links)):
            self.finished = True
            self.get_logger().info(f"episode budget {self.budget} reached")

    def _drive(self, link: SimLink, now: float) -> None:
        if link.state == "starting":
            if self.episodes_started >= self.budget:
                link.state = "idle"
                return
            if not link.reset_client.service_is_ready():
                self._warn(f"wait_{link.ns}", f"[{link.label}] waiting for the reset service")
                return
            wait = float(self.p["wait_for_policy_s"])
            if wait > 0 and link.policy_version is None and now - self.started < wait:
                return  # give the policy node time to load the weights pushed at start-up
            if (link.first_reset and wait > 0 and now - self.started < wait
                    and not all(self._ready_to_start(lk) for lk in self.links)):
                return  # the first episodes of all simulators start together, so each one contributes
            if link.policy_version is None and wait > 0:
                self._warn(f"policy_{link.ns}", f"[{link.label}] no policy node reported weights within "
                           f"{wait:.0f} s; resetting anyway")
            self._send_reset(link)
        elif link.state == "resetting":
            fut = link.reset_future
            if fut is not None and fut.done():
                self._reset_answered(link, fut)
            elif now - link.reset_sent > float(self.p["reset_timeout_s"]):
                self.counters["reset_failures"] += 1
                self._warn(f"reset_{link.ns}", f"[{link.label}] reset got no answer; retrying")
                self._send_reset(link)
        if link.state == "running":
            self._collect_episodes(link, now)

    @staticmethod
    def _ready_to_start(link: SimLink) -> bool:
        """The simulator serves reset and its policy node has reported loaded weights."""
        return link.reset_client.service_is_ready() and link.policy_version is not None

    def _send_reset(self, link: SimLink) -> None:
        if not link.counted:
            self.episodes_started += 1
            link.counted = True
        req = Reset.Request()
        req.world = str(self.p["world"])
        req.obstacle_order = str(self.p["obstacle_order"])
        req.seed = int(self.p["reset_seed"]) if link.first_reset else -1
        link.reset_future = link.reset_client.call_async(req)
        link.reset_future.add_done_callback(lambda _f: self._wake.trigger())
        link.reset_sent = time.monotonic()
        link.state = "resetting"

    def _reset_answered(self, link: SimLink, fut: Any) -> None:
        try:
            resp = fut.result()
        except Exception as exc:  # the service died mid-call
            resp = None
            self._warn(f"reset_{link.ns}", f"[{link.label}] reset failed: {exc}")
        if resp is None or not resp.accepted:
            self.counters["reset_failures"] += 1
            if resp is not None:
                self._warn(f"reset_{link.ns}", f"[{link.label}] reset refused: {resp.message}")
            link.state = "starting"  # retried on a later tick
            link.reset_future = None
            link.counted = False
            self.episodes_started -= 1
            return
        link.first_reset = False
        link.owned.add(int(resp.episode_id))
        link.assembler.expect(int(resp.episode_id))
        link.reset_future = None
        link.state = "running"
        link.end_seen = None
        link.episode_started = time.monotonic()
        link.counted = False
        for ep in link.held:
            self._route(link, ep)
        link.held.clear()

    def _collect_episodes(self, link: SimLink, now: float) -> None:
        finished = link.assembler.poll()
        if not finished and link.assembler.waiting_for_end and link.end_seen is not None \
                and now - link.end_seen > float(self.p["episode_flush_s"]):
            ep = link.assembler.flush()
            if ep is not None:
                self.counters["flushed_episodes"] += 1
                self._warn("flush", f"[{link.label}] episode {ep.episode_id} finished without "
                           f"{ep.missing} transition(s) whose pieces never arrived")
            finished = link.assembler.poll()
        for ep in finished:
            self._route(link, ep)

    def _route(self, link: SimLink, ep: FinishedEpisode) -> None:
        if link.state == "resetting":
            link.held.append(ep)
            return
        if ep.episode_id not in link.owned or ep.interrupted:
            self.counters["foreign_episodes"] += 1
            self.get_logger().info(f"[{link.label}] dropped episode {ep.episode_id} ({ep.length} steps): "
                                   f"{'interrupted' if ep.interrupted else 'not started by this trainer'}")
            return
        link.owned.discard(ep.episode_id)
        if link.state != "running":
            return
        link.state = "learning"
        self._jobs.append((link, ep))

    # ------------------------------------------------------------------------------ learning
    def _start_job(self) -> None:
        link, ep = self._jobs.popleft()
        self._job_link = link
        self._job = self._worker.submit(self._learn, ep, self.episodes_done + 1)
        self._job.add_done_callback(lambda _f: self._wake.trigger())  # runs on the worker thread
        self._job_episode = ep

    def _learn(self, ep: FinishedEpisode, number: int) -> tuple[Any, int, bytes | None, dict | None]:
        """(worker thread) One episode into the learner; delayed learning runs here, then the periodic
        evaluation of ``dacsac train`` (config ``eval``) when it is due."""
        stats = self.learner.observe_episode(ep.transitions, ep.success)
        payload = None
        if stats.version != self.version:
            _, payload = self.learner.actor_weights()
        return stats, stats.version, payload, self._maybe_evaluate(number)

    def _maybe_evaluate(self, number: int) -> dict[str, Any] | None:
        """(worker thread) Deterministic in-process evaluation every ``eval.every_episodes``; the best
        one so far is kept as best.pt (``eval.keep_best``), as ``dacsac train`` does."""
        e = self.learner.config.eval
        if not (self.p["evaluate"] and e.every_episodes and e.episodes and number % e.every_episodes == 0):
            return None
        from dacsac_trainer.checkpoint import save_checkpoint
        from dacsac_trainer.train import evaluate_learner, make_env

        t0 = time.perf_counter()
        if self._eval_env is None:
            world = str(self.p["world"]) or "env1"
            self._eval_env = make_env(self.learner.config, world, str(self.p["obstacle_order"]) or None,
                                      int(self.p["seed"]))
        ev: dict[str, Any] = evaluate_learner(self.learner, self._eval_env, e.episodes,
                                              seed=10_000_000 + number * 1000)
        ev["episode"] = number
        if e.keep_best and ev["success_rate"] > self.best_success:
            self.best_success = float(ev["success_rate"])
            save_checkpoint(self.learner, self.out_dir / "best.pt", include_buffers=False,
                            extra={"episode": number, **ev})
            ev["best"] = True
        ev["seconds"] = round(time.perf_counter() - t0, 2)
        return ev

    def _collect_job(self, final: bool = False) -> None:
        if self._job is None or not (self._job.done() or final):
            return
        link, ep, job = self._job_link, self._job_episode, self._job
        self._job = self._job_link = None
        assert link is not None
        try:
            stats, version, payload, evaluation = job.result()  # final: waits for a running update
        except Exception as exc:
            self.get_logger().error(f"learning on episode {ep.episode_id} failed: {exc!r}")
            stats, version, payload, evaluation = None, self.version, None, None
        if payload is not None:
            self.version, self._payload = version, payload
        self.episodes_done += 1
        self.transitions += ep.length
        if stats is not None:
            self.counters["updates"] += int(stats.n_updates)
        self._record(link, ep, stats)
        if evaluation is not None:
            self._report_evaluation(evaluation)
        if link.pushed_version != self.version:
            self._push_weights(link)  # only a newer version: policies refuse a repeated one
        if final:
            link.state = "idle"
            return
        k = int(self.p["checkpoint_every"])
        if k > 0 and self.episodes_done % k == 0 and self.episodes_done < self.budget:
            self.save_checkpoint(wait=False)
        if self.episodes_started < self.budget:
            self._send_reset(link)
        else:
            link.state = "idle"

    # --------------------------------------------------------------------------- bookkeeping
    def _report_evaluation(self, ev: dict[str, Any]) -> None:
        self.evaluations.append(ev)
        print(PROGRESS_PREFIX + json.dumps({"episode": self.episodes_done, "episodes": self.budget,
                                            "eval_success_rate": ev["success_rate"],
                                            "eval_mean_reward": ev["mean_reward"]}), flush=True)
        self.get_logger().info(
            f"evaluation after episode {ev['episode']}: success {ev['success_rate']:.0%}, mean reward "
            f"{ev['mean_reward']:.1f} ({ev['seconds']:.1f} s){'; new best.pt' if ev.get('best') else ''}")
        if self._tb is not None:
            self._tb.add_scalar("eval/success_rate", ev["success_rate"], ev["episode"])
            self._tb.add_scalar("eval/mean_reward", ev["mean_reward"], ev["episode"])

    def _record(self, link: SimLink, ep: FinishedEpisode, stats: Any) -> None:
        row = {
            "episode": self.episodes_done, "ns": link.ns, "episode_id": ep.episode_id, "steps": ep.length,
            "outcome": ep.outcome, "success": bool(ep.success), "reward": round(ep.total_reward, 4),
            "distance_to_goal": round(ep.final_distance, 3) if math.isfinite(ep.final_distance) else None,
            "complete": ep.complete, "updates": int(stats.n_updates) if stats else 0,
            "update_s": round(float(stats.seconds), 3) if stats else 0.0,
            "version": int(self.version), "transitions": int(self.transitions),
            "wall_s": round(time.monotonic() - self.started, 2),
            "episode_s": round(time.monotonic() - link.episode_started, 3),
        }
        if stats is not None:
            row.update({k: round(float(v), 5) for k, v in stats.losses.items()})
        self.history.append(row)
        self.recent.append(row["success"])
        self.recent_reward.append(row["reward"])
        self._append_csv(row)
        self._append_train_csv(row, stats)
        self._emit_progress(row, link)

    def _emit_progress(self, row: dict[str, Any] | None, link: SimLink | None) -> None:
        progress = {
            "episode": self.episodes_done, "episodes": self.budget, "version": int(self.version),
            "transitions": int(self.transitions),
            "success_rate": (sum(self.recent) / len(self.recent)) if self.recent else None,
            "mean_reward": (sum(self.recent_reward) / len(self.recent_reward))
            if self.recent_reward else None,
            "wall_s": round(time.monotonic() - self.started, 2),
        }
        if row is not None:
            progress.update({"reward": row["reward"], "outcome": row["outcome"], "steps": row["steps"],
                             "ns": row["ns"], "episode_id": row["episode_id"], "updates": row["updates"]})
        print(PROGRESS_PREFIX + json.dumps(progress), flush=True)
        if row is not None:
            self.get_logger().info(
                f"episode {self.episodes_done}/{self.budget} [{link.label if link else ''}] {row['outcome']} "
                f"steps {row['steps']} reward {row['reward']:.1f} success({len(self.recent)}) "
                f"{progress['success_rate']:.0%} updates {row['updates']} ({row['update_s']:.1f} s) "
                f"v{self.version}")

    def _append_csv(self, row: dict[str, Any]) -> None:
        path = self.out_dir / "episodes.csv"
        new = not path.exists()
        keys = ["episode", "ns", "episode_id", "steps", "outcome", "success", "reward", "distance_to_goal",
                "complete", "updates", "update_s", "version", "transitions", "wall_s", "episode_s"]
        with path.open("a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow(row)

    def _append_train_csv(self, row: dict[str, Any], stats: Any) -> None:
        """progress.csv and TensorBoard scalars exactly as ``dacsac train`` writes them."""
        from dacsac_trainer.train import CSV_FIELDS

        loss = stats.losses if stats is not None else {}
        train_row = {
            "episode": row["episode"], "world": self.p["world"] or "sim", "steps": row["steps"],
            "reward": row["reward"], "outcome": row["outcome"], "success": int(row["success"]),
            "n_updates": row["updates"], "version": row["version"],
            "alpha": round(loss.get("alpha", math.nan), 6),
            "critic_loss": round(loss.get("critic_loss", math.nan), 6),
            "q_mean": round(loss.get("q_mean", math.nan), 4), "update_s": row["update_s"],
            "wall_s": row["episode_s"],
        }
        path = self.out_dir / "progress.csv"
        new = not path.exists()
        with path.open("a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow(train_row)
        if self._tb is not None:
            n = row["episode"]
            self._tb.add_scalar("episode/reward", row["reward"], n)
            rate = float(np.mean([h["success"] for h in self.history[-50:]]))
            self._tb.add_scalar("episode/success_rate_50", rate, n)
            self._tb.add_scalar("episode/steps", row["steps"], n)
            for k, v in loss.items():
                self._tb.add_scalar(f"update/{k}", v, n)

    def _load_history(self) -> list[dict[str, Any]]:
        """Per-episode reward and success so far: from the resumed checkpoint, else empty (fresh logs)."""
        logs = [self.out_dir / "episodes.csv", self.out_dir / "progress.csv"]
        if not self.p["resume"]:
            for path in logs:
                path.unlink(missing_ok=True)  # a fresh run: do not mix its logs with an old one's
            return []
        extra = getattr(self, "_resumed_extra", {}) or {}
        for path in logs:  # rows written after the checkpoint was saved belong to a lost future
            if path.exists():
                with path.open() as fh:
                    rows = list(csv.reader(fh))
                keep = [r for r in rows[1:] if r and r[0].isdigit() and int(r[0]) <= self.episodes_done]
                with path.open("w", newline="") as fh:
                    csv.writer(fh).writerows(rows[:1] + keep)
        return [{"episode": i + 1, "reward": float(r), "success": bool(ok)}
                for i, (r, ok) in enumerate(zip(extra.get("rewards", []), extra.get("successes", []),
                                                strict=False))]

    def summary(self) -> dict[str, Any]:
        stats = {lk.label: vars(lk.assembler.stats) for lk in self.links}
        return {"episodes": self.episodes_done, "budget": self.budget, "transitions": int(self.transitions),
                "version": int(self.version), "counters": dict(self.counters), "assembler": stats,
                "checkpoint": str(self.checkpoint_path), "wall_s": round(time.monotonic() - self.started, 2),
                "episode_log": [{"ns": h.get("ns"), "episode_id": h.get("episode_id"),
                                 "steps": h.get("steps"), "outcome": h.get("outcome")}
                                for h in self.history if "ns" in h]}

    # ---------------------------------------------------------------------------- checkpoint
    def save_checkpoint(self, wait: bool = True) -> None:
        """Save on the worker thread (after any running update); ``wait`` blocks until written."""
        # The keys of ``dacsac train`` checkpoints (episode, rewards, successes, best_success) plus ours.
        extra = {"episode": int(self.episodes_done), "transitions": int(self.transitions),
                 "version": int(self.version), "rewards": [float(h["reward"]) for h in self.history],
                 "successes": [bool(h["success"]) for h in self.history],
                 "best_success": float(self.best_success), "evaluations": list(self.evaluations)}
        fut = self._worker.submit(self._save, extra, self.summary(), list(self.history))
        if wait:
            fut.result()

    def _save(self, extra: dict[str, Any], summary: dict[str, Any], history: list[dict[str, Any]]) -> None:
        from dacsac_trainer.checkpoint import save_checkpoint

        t0 = time.perf_counter()
        save_checkpoint(self.learner, self.checkpoint_path, include_buffers=bool(self.p["save_buffers"]),
                        extra=extra)
        (self.out_dir / "trainer_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        last = history[-50:]
        train_summary = {  # the keys of dacsac train's summary.json
            "episodes": len(history),
            "success_rate_last_50": float(np.mean([h["success"] for h in last])) if last else 0.0,
            "mean_reward_last_50": float(np.mean([h["reward"] for h in last])) if last else 0.0,
            "best_eval_success": float(extra["best_success"]),
            "total_updates": int(self.learner.total_updates),
            "total_steps": int(self.learner.total_steps), "version": int(self.learner.version),
            "wall_s": float(summary["wall_s"]),
        }
        (self.out_dir / "summary.json").write_text(json.dumps(train_summary, indent=2) + "\n")
        if self.p["plot"]:
            try:
                from dacsac_trainer.train import plot_rewards

                plot_rewards([float(h["reward"]) for h in history], self.out_dir / "reward_curve.png",
                             title=f"{self.learner.config.algo} over ROS 2 ({len(self.links)} sim)")
            except Exception as exc:  # a missing plotting backend never costs the checkpoint
                self.get_logger().warning(f"reward plot failed: {exc}")
        self.get_logger().info(f"checkpoint saved: {self.checkpoint_path} ({extra['episode']} episodes, "
                               f"version {extra['version']}, {time.perf_counter() - t0:.1f} s)")

    def _env_image_size(self) -> tuple[int, int]:
        from uav_sim.env import EnvConfig

        env = {**{f: getattr(EnvConfig(), f) for f in ("image_height", "image_width")},
               **(self.learner.config.env or {})}
        return int(env["image_height"]), int(env["image_width"])

    def close(self) -> None:
        self._worker.shutdown(wait=True)
        if self._tb is not None:
            self._tb.close()


def _action_bounds(cfg: Any) -> tuple[list[float], list[float]]:
    from dacsac_trainer.learner import DEFAULT_ACTION_HIGH, DEFAULT_ACTION_LOW

    env = cfg.env or {}
    low, high = list(DEFAULT_ACTION_LOW), list(DEFAULT_ACTION_HIGH)
    if "v_min" in env:
        low[0] = float(env["v_min"])
    if "v_max" in env:
        high[0] = float(env["v_max"])
    if "yaw_rate_max" in env:
        low[1], high[1] = -float(env["yaw_rate_max"]), float(env["yaw_rate_max"])
    return low, high


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def _on_signal(signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    node = None
    code = 0
    executor = SingleThreadedExecutor()
    try:
        node = TrainerNode()
        executor.add_node(node)
        while not stop.is_set() and not node.finished and rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.05)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception:  # a callback failed: log it and keep training, never die on a message
                node.get_logger().error("callback raised; continuing:\n" + traceback.format_exc())
    except (ValueError, TypeError) as exc:
        rclpy.logging.get_logger("trainer_node").fatal(f"cannot start: {exc}")
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.stopping = True
            try:
                node._collect_job(final=True)  # an update in progress finishes and is counted
            except Exception as exc:
                node.get_logger().error(f"last update failed: {exc!r}")
            why = "budget reached" if node.finished else "shutdown requested"
            node.get_logger().info(f"{why}: saving the final checkpoint")
            try:
                node.save_checkpoint(wait=True)
                node._emit_progress(None, None)
            except Exception as exc:
                node.get_logger().error(f"final checkpoint failed: {exc!r}")
                code = 1
            node.close()
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
