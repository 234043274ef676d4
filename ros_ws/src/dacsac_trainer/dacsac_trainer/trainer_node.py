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

This node is the ROS adapter of three ROS-free modules: every simulator is a
``dacsac_trainer.session.SimSession`` (pairing through ``dacsac_trainer.assembler``: observation s_t =
preprocessed depth + heading state at stamp t, action a_t = cmd_vel stamped t, reward and done from
step_info(t+1), joined by stamp and step id, never by arrival order; only episodes this node started with
``reset`` are learned; malformed input is counted, logged (throttled) and dropped); finished episodes go
to the ``Learner``, which runs delayed learning in a worker thread (the DDS loop keeps spinning; the
simulator waits for ``reset``); the run files are ``dacsac_trainer.runlog.RunLog``'s, the same as
``dacsac train`` writes (progress.csv, tb/, summary.json, reward_curve.png, config.json), plus
episodes.csv and trainer_summary.json. After an episode this namespace's policy gets the new weights
(its version rises) and the trainer calls ``reset``; each simulator has its own policy node, so a
policy's weights change only between its own episodes.

Discrete actions (``action_mode`` discrete, or the learner config's): SAC-Discrete; every cmd_vel is
mapped back to the index of the entry of the discrete action table (uav_sim EnvConfig.discrete_table() of
the config's env section, also sent in the weights payload, so the policy node publishes exactly those
twists) it matches; a command that matches none is counted in bad_commands and left out.

Data acquisition [paper IV.D]: until the learned episodes hold ``learning.warmup_steps`` transitions,
the pushed payloads say exploration "uniform" and a sampling policy node flies uniform random actions
(as ``Learner.act`` does in-process). Training ends at the ``episodes`` budget, at ``time_budget_s``, or
once ``eval.stop_after_passes`` periodic evaluations in a row reach ``eval.target_success`` (learner
config; eval.csv lists every evaluation). ``learn_while_flying``: a simulator is reset as soon as its
episode ends and flies the next one with the newest weights already made while the learner works on
the finished one (one episode ahead at most; weights still change only between its episodes).

A reset without an answer within ``reset_timeout`` s, or a refused one, is retried up to
``reset_retries`` times; then that simulator's session stops (an error is logged), and when no simulator
is left the node saves its checkpoint and exits with code 1. Checkpoints: every ``checkpoint_every``
episodes and on SIGINT/SIGTERM or at the end of the budget (``checkpoint_dir``/checkpoint.pt, the format
of ``dacsac train``); ``resume`` continues from it. Every ``eval.every_episodes`` (learner config) a
deterministic in-process evaluation keeps the best actor in best.pt. Progress goes to stdout as
``DACSAC_PROGRESS {json}`` lines, which ``dacsac ros-train`` shows. A bad parameter (out of its
descriptor's range, or failing the cross-checks of ``validate_parameters``) is a fatal error: exit code 2.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import re
import signal
import sys
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from dacsac_interfaces.msg import PolicyWeights, StepInfo
from dacsac_interfaces.srv import Reset
from dacsac_policy.weights import WEIGHTS_FORMAT
from dacsac_ros.graph import FOREIGN_TRAFFIC_EXIT_CODE, ForeignTraffic, ForeignTrafficWatch
from dacsac_ros.params import ParameterTable, declare_parameters, float_range, int_range, set_parameters
from dacsac_ros.qos import latched_qos, reliable_qos
from dacsac_ros.spin import make_executor
from dacsac_ros.stamps import stamp_to_ns, yaw_from_quaternion
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from dacsac_trainer.action_bounds import action_bounds
from dacsac_trainer.assembler import FinishedEpisode, StepRecord
from dacsac_trainer.runlog import EVAL_CSV, RunLog
from dacsac_trainer.session import FAILED, IDLE, RESETTING, STARTING, SessionSettings, SimSession

PROGRESS_PREFIX = "DACSAC_PROGRESS "
OUTCOME_NAMES = {
    StepInfo.OUTCOME_RUNNING: "running",
    StepInfo.OUTCOME_COLLISION: "collision",
    StepInfo.OUTCOME_ARRIVED: "arrived",
    StepInfo.OUTCOME_HEIGHT_OVERRUN: "height_overrun",
    StepInfo.OUTCOME_MAX_STEPS: "max_steps",
}
CHECKPOINT_NAME = "checkpoint.pt"
EPISODES_CSV = "episodes.csv"
EPISODE_FIELDS = ["episode", "ns", "episode_id", "steps", "outcome", "success", "reward", "distance_to_goal",
                  "complete", "updates", "update_s", "version", "transitions", "wall_s", "episode_s"]
ACTION_MODES = ("", "continuous", "discrete")
NAMESPACE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*)?$")


# name: (default, description, descriptor extras, read_only). Read-only: fixed when the run starts (the
# learner, the output folder, the subscriptions and the evaluation env are built from them).
PARAMETERS: ParameterTable = {
    "config": ("", "learner config YAML (dacsac_trainer TrainConfig); empty = config/default.yaml", {}, True),
    "episodes": (100, "episode budget: stop after this many learned episodes in total (resumed ones count)",
                 int_range(1, 10**9), True),
    "learn_while_flying": (False, "reset the simulator as soon as its episode ends, with the newest weights "
                           "already made, and learn that episode meanwhile (each episode still flies one "
                           "fixed weight version; it lags one episode behind, as with two simulators). "
                           "false: the simulator waits for the episode's updates (the paper's order)", {},
                           True),
    "time_budget_s": (0.0, "wall-clock budget of this process (s): no episode starts after it (0 = none); "
                      "training also ends when the learner config's eval.stop_after_passes evaluations "
                      "in a row pass", float_range(0.0, 10.0**9), True),
    "checkpoint_dir": ("runs/ros-train", "folder for checkpoint.pt, best.pt, the logs and plots", {}, True),
    "checkpoint_every": (25, "save a checkpoint every K learned episodes (0 = only at the end)",
                         int_range(0, 10**9), False),
    "resume": (False, "continue from checkpoint_dir/checkpoint.pt if it exists", {}, True),
    "save_buffers": (True, "include the replay pools in checkpoints (needed for an exact resume)", {}, False),
    "namespaces": ([""], "simulator namespaces, e.g. [sim0, sim1]; \"\" = this node's namespace", {}, True),
    "seed": (0, "learner seed (network init, sampling)", int_range(0, 2**62), True),
    "action_mode": ("", "continuous or discrete (SAC-Discrete: each cmd_vel is learned as the index of the "
                    "discrete action table entry it is); empty = the learner config's action_mode", {}, True),
    "world": ("", "world requested in every reset and evaluated (empty = the simulator's own; env1 for "
              "the evaluation)", {}, True),
    "obstacle_order": ("", "obstacle order requested in every reset (empty = the simulator's own)", {}, True),
    "reset_seed": (-1, "seed sent with the first reset of each simulator (< 0 = the simulator's stream)",
                   int_range(-1, 2**62), True),
    "max_range_m": (0.0, "depth no-return value (m); 0 = the learner config's env.max_range or 20",
                    float_range(0.0, 1000.0), True),
    "torch_threads": (0, "torch threads for learning (0 = torch's default)", int_range(0, 256), True),
    "queue_depth": (1000, "reader queue of every subscription (the trainer is not in the lockstep loop, so "
                    "it may lag behind it; a short keep-last queue would drop pieces)",
                    int_range(1, 100_000), True),
    "wait_for_policy_s": (20.0, "before the first reset, wait this long for each policy node to report "
                          "loaded weights on /diagnostics (0 = do not wait)", float_range(0.0, 3600.0),
                          True),
    "wait_for_start": (False, "before the first reset, wait for a call of the std_srvs/Trigger service "
                       "~/start: an operator's go, or an observer (a recorder, a test probe) that must see "
                       "the run from its first step calls it once it hears every topic; time_budget_s "
                       "counts from that call", {}, True),
    "episode_flush_s": (5.0, "finish an episode without its missing pieces this long after its last step (s)",
                        float_range(0.01, 3600.0), False),
    "reset_timeout": (10.0, "a reset call without an answer after this long is a failed attempt (s)",
                      float_range(0.01, 3600.0), False),
    "episode_silence_s": (30.0, "a running episode whose simulator sent no step_info for this long, and "
                          "whose end was not seen, is lost (its messages no longer arrive): dropped with a "
                          "warning and the simulator reset again, instead of waiting for it forever "
                          "(s; 0 = wait forever)", float_range(0.0, 10.0**6), False),
    "reset_retries": (3, "failed reset attempts in a row (timed out or refused) retried after the first; "
                      "then that simulator's session stops", int_range(0, 1000), False),
    "success_window": (20, "episodes in the moving success rate and mean reward", int_range(1, 100_000),
                       False),
    "warn_period_s": (5.0, "seconds between repeats of one warning", float_range(0.0, 3600.0), False),
    "plot": (True, "draw reward_curve.png at checkpoints and at the end", {}, False),
    "evaluate": (True, "periodic deterministic evaluation in this process (learner config eval: every "
                 "N episodes, best.pt); the simulators wait meanwhile", {}, False),
    "tensorboard": (True, "write TensorBoard scalars to checkpoint_dir/tb (as dacsac train does)", {}, True),
    "foreign_traffic": ("error", "another participant writing on this stack's topics or calling its "
                        "simulators' reset (a second stack on this domain): error = log it and stop the "
                        "run (exit code 3); warn = log it and train on (a deliberate extra writer such as "
                        "a test probe)", {}, True),
}
FOREIGN_TRAFFIC_MODES = ("error", "warn")


def validate_parameters(values: dict[str, Any]) -> str | None:
    """Checks the descriptors cannot express; returns an error text naming the parameter, or None."""
    namespaces = [str(n).strip("/") for n in values["namespaces"]] or [""]
    if len(set(namespaces)) != len(namespaces):
        return f"parameter namespaces has duplicates: {namespaces}"
    bad = [n for n in namespaces if not NAMESPACE_RE.match(n)]
    if bad:
        return f"parameter namespaces: {bad} are not valid ROS namespaces"
    if values["action_mode"] not in ACTION_MODES:
        return f"parameter action_mode must be one of {ACTION_MODES}, got {values['action_mode']!r}"
    if values["foreign_traffic"] not in FOREIGN_TRAFFIC_MODES:
        return (f"parameter foreign_traffic must be one of {FOREIGN_TRAFFIC_MODES}, "
                f"got {values['foreign_traffic']!r}")
    config = str(values["config"])
    if config and not Path(config).expanduser().is_file():
        return f"parameter config: {config} is not a file"
    if values["world"] or values["obstacle_order"]:
        from uav_sim.world import WorldError, load_world

        try:
            load_world(str(values["world"]) or "env1", str(values["obstacle_order"]) or None)
        except (WorldError, OSError) as exc:
            return f"parameter world / obstacle_order: {exc}"
    return None


def step_record(msg: StepInfo) -> StepRecord:
    return StepRecord(
        episode_id=int(msg.episode_id), step=int(msg.step), reward=float(msg.reward),
        terminated=bool(msg.terminated), truncated=bool(msg.truncated),
        outcome=OUTCOME_NAMES.get(int(msg.outcome), f"outcome_{int(msg.outcome)}"),
        distance_to_goal=float(msg.distance_to_goal),
    )


@dataclass
class SimLink:
    """The ROS side of one simulator: its session, weights publisher, reset client and pending call."""

    session: SimSession
    weights_pub: Any = None
    reset_client: Any = None
    reset_future: Any = None
    policy_version: int | None = None
    pushed_version: int | None = None

    @property
    def ns(self) -> str:
        return self.session.ns

    @property
    def label(self) -> str:
        return self.session.label


class TrainerNode(Node):
    """Feeds finished lockstep episodes from N simulators to one Learner and pushes its weights."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("trainer_node", **kwargs)
        self.p: dict[str, Any] = declare_parameters(self, PARAMETERS)
        error = validate_parameters(self.p)
        if error:
            raise ValueError(error)
        self._last_warn: dict[str, float] = {}
        self.out_dir = Path(str(self.p["checkpoint_dir"])).expanduser().resolve()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.checkpoint_path = self.out_dir / CHECKPOINT_NAME
        self.stopping = False
        self.finished = False
        self.exit_code = 0

        # The learner is created and used only on the worker thread (torch state is not shared).
        self._worker = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="learner")
        # (simulator, episode, detached): detached = learn_while_flying let its simulator fly on
        self._jobs: deque[tuple[SimLink, FinishedEpisode, bool]] = deque()
        self._job: concurrent.futures.Future | None = None
        self._job_link: SimLink | None = None
        self._job_episode: FinishedEpisode | None = None
        self._job_detached = False
        self.learner: Any = None
        self.version, self._payload, self.episodes_done, self.transitions, extra = \
            self._worker.submit(self._init_learner).result()
        self._eval_env: Any = None
        self.best_success = float(extra.get("best_success", -1.0))
        self.evaluations: list[dict[str, Any]] = list(extra.get("evaluations", []))
        from dacsac_trainer.train import HeldEvaluation

        self.held = HeldEvaluation(self.learner.config.eval.stop_after_passes,
                                   int(extra.get("held_passes", 0)))
        self.stop_reason = ""  # why no further episode may start, once that is so (_out_of_budget)
        self._held_reason = ""
        self._detached = 0  # learn_while_flying: finished episodes whose simulator flies on, not yet learned
        self.budget = int(self.p["episodes"])
        self.runlog = RunLog(self.out_dir, tensorboard=bool(self.p["tensorboard"]),
                             csv_logs=[EPISODES_CSV, EVAL_CSV])
        if self.runlog.tb_error:
            self.get_logger().warning(f"no TensorBoard logs: {self.runlog.tb_error}")
        self.runlog.start({**extra, "episode": self.episodes_done} if self.p["resume"] else None)
        self.runlog.write_json("config.json", self.learner.config.to_dict())
        self.episode_log: list[dict[str, Any]] = []  # this process's episodes, for trainer_summary.json
        self.updates = 0
        self.started = time.monotonic()
        # time_budget_s counts from here, or from the ~/start call when wait_for_start holds the run
        self.go_time: float | None = None if self.p["wait_for_start"] else self.started

        self.settings = SessionSettings(max_range_m=float(self.learner.max_range_m))
        self._apply_settings()
        expected = self._env_image_size()
        low = self.learner.actor_config.action_low
        high = self.learner.actor_config.action_high
        self.links: list[SimLink] = []
        # Another stack on this domain with the same namespaces takes this run's resets, commands and
        # weights, and feeds it episodes it did not start: an error that ends the run (_on_foreign).
        self.abort_reason = ""
        self.foreign = ForeignTrafficWatch(self, self._on_foreign, period_s=1.0)
        for ns in [str(n).strip("/") for n in self.p["namespaces"]] or [""]:
            session = SimSession(ns, low, high, self.settings, expected_size=expected, warn=self._warn,
                                 note=self.get_logger().info, discrete_actions=self.learner.discrete_actions)
            self.links.append(self._make_link(session))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.create_service(Trigger, "~/start", self._on_start)
        # Episode ends, finished updates and reset answers wake the loop at once through the executor's
        # create_task (thread-safe, and unlike a guard condition served by EventsExecutor too); the timer
        # is a fallback for time-outs: every wait at an episode boundary is simulator time lost.
        self.create_timer(0.05, self._tick)
        self.get_logger().info(
            f"trainer_node ready: {len(self.links)} simulator(s) {[lk.label for lk in self.links]}, "
            f"budget {self.budget} episodes ({self.episodes_done} done), weight version {self.version}, "
            f"checkpoints in {self.out_dir}, ROS_DOMAIN_ID={self.context.get_domain_id()}")
        self._emit_progress(None, None)
        self.foreign.check()  # at start-up too: a participant discovered already is named at once

    # ----------------------------------------------------------------------------------- setup
    def _init_learner(self) -> tuple[int, bytes, int, int, dict[str, Any]]:
        """(worker thread) Build or resume the learner; returns its version, weights, counters, extra."""
        import torch

        from dacsac_trainer.checkpoint import load_learner
        from dacsac_trainer.config import load_config
        from dacsac_trainer.learner import Learner

        if int(self.p["torch_threads"]) > 0:
            torch.set_num_threads(int(self.p["torch_threads"]))
        cfg = load_config(str(self.p["config"]) or None)
        mode = str(self.p["action_mode"])
        if mode and mode != cfg.action_mode:
            cfg = cfg.with_overrides({"action_mode": mode})
        max_range = float(self.p["max_range_m"]) or float(cfg.env.get("max_range", 20.0))
        extra: dict[str, Any] = {}
        if self.p["resume"] and self.checkpoint_path.is_file():
            self.learner, extra = load_learner(self.checkpoint_path)
            if mode and self.learner.config.action_mode != mode:
                raise ValueError(f"parameter action_mode {mode}: the checkpoint in {self.out_dir} learns "
                                 f"{self.learner.config.action_mode} actions")
            self.get_logger().info(f"resumed from {self.checkpoint_path}: {self.learner.episodes} episodes, "
                                   f"version {self.learner.version}")
        else:
            low, high = action_bounds(cfg.env)
            self.learner = Learner(cfg, low, high, max_range_m=max_range, seed=int(self.p["seed"]))
        version, payload = self.learner.actor_weights()
        episodes = int(extra.get("episode", extra.get("episodes", self.learner.episodes)))
        return version, payload, episodes, int(extra.get("transitions", self.learner.total_steps)), extra

    def _make_link(self, session: SimSession) -> SimLink:
        link = SimLink(session)
        prefix = f"{session.ns}/" if session.ns else ""
        depth = int(self.p["queue_depth"])
        self.create_subscription(Image, prefix + "depth/image", lambda m, lk=link: self._on_depth(lk, m),
                                 reliable_qos(depth))
        self.create_subscription(Odometry, prefix + "odom", lambda m, lk=link: self._on_odom(lk, m),
                                 reliable_qos(depth))
        self.create_subscription(PoseStamped, prefix + "goal", lambda m, lk=link: self._on_goal(lk, m),
                                 latched_qos())
        self.create_subscription(TwistStamped, prefix + "cmd_vel", lambda m, lk=link: self._on_cmd(lk, m),
                                 reliable_qos(depth))
        self.create_subscription(StepInfo, prefix + "step_info", lambda m, lk=link: self._on_step_info(lk, m),
                                 reliable_qos(depth))
        link.weights_pub = self.create_publisher(PolicyWeights, prefix + "policy/weights",
                                                 latched_qos())
        link.reset_client = self.create_client(Reset, prefix + "reset")
        self.foreign.publisher(link.weights_pub)
        self.foreign.client(link.reset_client)
        self.foreign.expect_publishers(prefix + "step_info", 1)
        self.foreign.expect_publishers(prefix + "cmd_vel", 1)
        self._push_weights(link)
        return link

    def _on_foreign(self, found: ForeignTraffic) -> None:
        """Another participant on this stack's topics: log it as an error and end the run (code 3), or
        only warn with foreign_traffic:=warn."""
        if self.p["foreign_traffic"] == "warn":
            self.get_logger().warning(found.message())
            return
        self.get_logger().error(found.message())
        if not self.abort_reason:
            self.abort_reason = "stopped: another stack shares this run's topics"
            self.finished, self.exit_code = True, FOREIGN_TRAFFIC_EXIT_CODE

    # ---------------------------------------------------------------------------- parameters
    def _apply_settings(self) -> None:
        s, p = self.settings, self.p
        s.world, s.obstacle_order = str(p["world"]), str(p["obstacle_order"])
        s.first_seed = int(p["reset_seed"])
        s.flush_s, s.reset_timeout = float(p["episode_flush_s"]), float(p["reset_timeout"])
        s.reset_retries = int(p["reset_retries"])
        s.silence_s = float(p["episode_silence_s"])

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Runtime changes (the descriptors already refused read-only ones and values out of range)."""
        result, self.p = set_parameters(PARAMETERS, self.p, params, validate_parameters)
        self._apply_settings()
        return result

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

    @property
    def episodes_started(self) -> int:
        """Learned episodes plus those being reset, flown or learned now: what the budget has spent."""
        return self.episodes_done + self._detached + sum(lk.session.in_flight for lk in self.links)

    # ----------------------------------------------------------------------------- callbacks
    def _on_depth(self, link: SimLink, msg: Image) -> None:
        if link.session.add_image(stamp_to_ns(msg.header.stamp), msg.encoding, msg.height, msg.width,
                                  msg.step, bytes(msg.data), bool(msg.is_bigendian)):
            self._after_piece(link)

    def _on_odom(self, link: SimLink, msg: Odometry) -> None:
        pose = msg.pose.pose
        if link.session.add_odom(stamp_to_ns(msg.header.stamp), float(pose.position.x),
                                 float(pose.position.y), yaw_from_quaternion(pose.orientation)):
            self._after_piece(link)

    def _on_goal(self, link: SimLink, msg: PoseStamped) -> None:
        link.session.set_goal(float(msg.pose.position.x), float(msg.pose.position.y))

    def _on_cmd(self, link: SimLink, msg: TwistStamped) -> None:
        if link.session.add_command(stamp_to_ns(msg.header.stamp), float(msg.twist.linear.x),
                                    float(msg.twist.angular.z)):
            self._after_piece(link)

    def _on_step_info(self, link: SimLink, msg: StepInfo) -> None:
        if link.session.add_step_info(stamp_to_ns(msg.header.stamp), step_record(msg), time.monotonic()):
            self._after_piece(link)

    def _after_piece(self, link: SimLink) -> None:
        if link.session.has_finished:
            self._tick()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        own = self.get_namespace().rstrip("/")
        for status in msg.status:
            name = str(status.hardware_id)
            for link in self.links:
                want = f"/{link.ns}/policy_node" if link.ns else f"{own}/policy_node"
                if name != want:
                    continue
                for kv in status.values:
                    if kv.key == "weight_version":
                        try:
                            link.policy_version = int(kv.value)
                        except ValueError:
                            link.policy_version = None

    def _on_start(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """~/start: lets the first resets go (wait_for_start); a later call changes nothing."""
        if self.go_time is None:
            self.go_time = time.monotonic()
            self.get_logger().info(f"start called after {self.go_time - self.started:.1f} s: first resets go")
            response.success, response.message = True, "started"
            self._request_tick()
        else:
            response.success, response.message = True, "already running"
        return response

    # ----------------------------------------------------------------------------- main loop
    def _request_tick(self) -> None:
        """Run ``_tick`` on the executor's thread as soon as it is free (callable from any thread)."""
        executor = self.executor
        if executor is not None and not self.stopping:
            executor.create_task(self._tick)

    def _tick(self) -> None:
        if self.stopping:
            return
        now = time.monotonic()
        for link in self.links:
            self._drive(link, now)
        self._collect_job()
        if self._job is None and self._jobs:
            self._start_job()
        if self.finished or self._job is not None or self._jobs:
            return
        states = [lk.session.state for lk in self.links]
        if self._out_of_budget() and all(st in (IDLE, STARTING, FAILED) for st in states):
            self.finished = True
            self.get_logger().info(f"{self.stop_reason}: training ends after {self.episodes_done} episodes")
        elif all(st in (IDLE, FAILED) for st in states) and FAILED in states:
            self.finished, self.exit_code = True, 1
            self.get_logger().error(f"no simulator left to train with after {self.episodes_done} of "
                                    f"{self.budget} episodes: stopping")

    def _drive(self, link: SimLink, now: float) -> None:
        s = link.session
        if s.state == RESETTING:
            fut = link.reset_future
            if fut is not None and fut.done():
                self._reset_answered(link, fut, now)
            elif s.reset_overdue(now):
                link.reset_client.remove_pending_request(fut)
                link.reset_future = None
                self._reset_failed(link, f"no answer within {s.settings.reset_timeout:g} s")
        if s.silent(now):
            s.give_up_silent(now)
        if s.state == STARTING:
            self._maybe_reset(link, now)
        episode = s.poll(now)
        if episode is not None:
            # learn_while_flying lets a simulator fly one episode ahead of the learner, never more: with
            # an earlier episode of its own still waiting to be learned, it waits as without the option
            detach = bool(self.p["learn_while_flying"]) and not self._has_pending(link)
            self._jobs.append((link, episode, detach))
            if detach:
                self._detached += 1  # counted in episodes_started until it is learned
                if link.pushed_version != self.version:
                    self._push_weights(link)  # between this simulator's episodes: the newest made so far
                s.episode_learned()  # the simulator is free: the next tick resets it
                if self._out_of_budget(starting=True):
                    s.stop()

    def _maybe_reset(self, link: SimLink, now: float) -> None:
        s = link.session
        if self._out_of_budget(starting=True):
            s.stop()
            return
        if not link.reset_client.service_is_ready():
            self._warn(f"wait_{link.ns}", f"[{link.label}] waiting for the reset service")
            return
        if self.go_time is None:
            self._warn("wait_start", f"waiting for a call of {self.get_fully_qualified_name()}/start "
                       "(parameter wait_for_start) before the first reset")
            return
        wait = float(self.p["wait_for_policy_s"])
        if wait > 0 and link.policy_version is None and now - self.started < wait:
            return  # give the policy node time to load the weights pushed at start-up
        if (s.first_reset and wait > 0 and now - self.started < wait
                and not all(self._ready_to_start(lk) for lk in self.links)):
            return  # the first episodes of all simulators start together, so each one contributes
        if link.policy_version is None and wait > 0:
            self._warn(f"policy_{link.ns}", f"[{link.label}] no policy node reported weights within "
                       f"{wait:.0f} s; resetting anyway")
        self._send_reset(link, now)

    @staticmethod
    def _ready_to_start(link: SimLink) -> bool:
        """The simulator serves reset and its policy node has reported loaded weights (or gave up)."""
        if link.session.state == FAILED:
            return True
        return link.reset_client.service_is_ready() and link.policy_version is not None

    def _send_reset(self, link: SimLink, now: float) -> None:
        request = link.session.begin_reset(now)
        req = Reset.Request()
        req.world, req.obstacle_order, req.seed = request.world, request.obstacle_order, request.seed
        link.reset_future = link.reset_client.call_async(req)
        link.reset_future.add_done_callback(lambda _f: self._request_tick())

    def _reset_answered(self, link: SimLink, fut: Any, now: float) -> None:
        link.reset_future = None
        try:
            resp = fut.result()
        except Exception as exc:  # the service died mid-call
            self._reset_failed(link, f"reset call failed: {exc}")
            return
        if resp is None or not resp.accepted:
            self._reset_failed(link, f"reset refused: {resp.message if resp is not None else 'no response'}")
            return
        link.session.reset_accepted(int(resp.episode_id), now)

    def _reset_failed(self, link: SimLink, reason: str) -> None:
        s = link.session
        if s.reset_failed(reason):
            self._warn(f"reset_{link.ns}", f"[{link.label}] {reason}; retrying (attempt {s.attempts + 1} of "
                       f"{s.settings.reset_retries + 1})")
            return
        self.get_logger().error(f"[{link.label}] giving up on this simulator: {s.failure}; its session stops")
        for other in self.links:  # the budget it held is free again for simulators that had stopped
            if other.session.state == IDLE:
                other.session.state = STARTING

    # ------------------------------------------------------------------------------ learning
    def _has_pending(self, link: SimLink) -> bool:
        """An episode of ``link`` is queued for or in learning."""
        return self._job_link is link or any(lk is link for lk, _, _ in self._jobs)

    def _start_job(self) -> None:
        link, ep, self._job_detached = self._jobs.popleft()
        self._job_link = link
        self._job = self._worker.submit(self._learn, ep, self.episodes_done + 1)
        self._job.add_done_callback(lambda _f: self._request_tick())  # runs on the worker thread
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
        """(worker thread) ``train.periodic_evaluation``: deterministic rounds every ``eval.every_episodes``,
        the best so far kept as best.pt (``eval.keep_best``), as ``dacsac train`` does."""
        if not self.p["evaluate"]:
            return None
        from dacsac_trainer.train import make_env, periodic_evaluation

        e = self.learner.config.eval
        if not (e.every_episodes and e.episodes and number % e.every_episodes == 0):
            return None
        if self._eval_env is None:
            world = str(self.p["world"]) or "env1"
            self._eval_env = make_env(self.learner.config, world, str(self.p["obstacle_order"]) or None,
                                      int(self.p["seed"]))
        ev = periodic_evaluation(self.learner, self._eval_env, number, self.best_success, self.out_dir,
                                 seed=10_000_000 + number * 1000)
        if ev is not None and ev.get("best"):
            self.best_success = float(ev["score"])
        return ev

    def _collect_job(self, final: bool = False) -> None:
        if self._job is None or not (self._job.done() or final):
            return
        link, ep, job = self._job_link, self._job_episode, self._job
        self._job = self._job_link = None
        assert link is not None and ep is not None
        try:
            stats, version, payload, evaluation = job.result()  # final: waits for a running update
        except Exception as exc:
            self.get_logger().error(f"learning on episode {ep.episode_id} failed: {exc!r}")
            stats, version, payload, evaluation = None, self.version, None, None
        if payload is not None:
            self.version, self._payload = version, payload
        self.episodes_done += 1
        self.transitions += ep.length
        detached = self._job_detached
        if detached:
            self._detached -= 1
        else:
            link.session.episode_learned()
        if stats is not None:
            self.updates += int(stats.n_updates)
        self._record(link, ep, stats)
        if evaluation is not None:
            self._report_evaluation(evaluation)
        if not detached and link.pushed_version != self.version:
            self._push_weights(link)  # only a newer version: policies refuse a repeated one
        if final:
            link.session.stop()
            return
        k = int(self.p["checkpoint_every"])
        if k > 0 and self.episodes_done % k == 0 and self.episodes_done < self.budget:
            self.save_checkpoint(wait=False)
        if detached:
            return  # its simulator was reset (or stopped) when the episode ended
        if not self._out_of_budget(starting=True):
            self._send_reset(link, time.monotonic())
        else:
            link.session.stop()

    def _out_of_budget(self, starting: bool = False) -> bool:
        """True (and ``stop_reason`` set) when no further episode may start: the periodic evaluation
        held (latched in ``_report_evaluation``), ``time_budget_s`` is over, or the episode budget is
        spent (``starting``: counting the episodes in flight; it frees up again when a simulator
        gives up, so it is not latched)."""
        if self._held_reason:
            self.stop_reason = self._held_reason
            return True
        limit = float(self.p["time_budget_s"])
        if limit > 0 and self.go_time is not None and time.monotonic() - self.go_time >= limit:
            self.stop_reason = f"time budget {limit:.0f} s reached"
            return True
        if (self.episodes_started if starting else self.episodes_done) >= self.budget:
            self.stop_reason = f"episode budget {self.budget} reached"
            return True
        return False

    # --------------------------------------------------------------------------- bookkeeping
    def _report_evaluation(self, ev: dict[str, Any]) -> None:
        self.evaluations.append(ev)
        self.held.record(ev)
        if self.learner.note_evaluation(bool(ev.get("passed"))):  # applied before the next updates
            self.get_logger().info(f"evaluation passed: from now on {self.learner.after_pass_summary()}")
        if self.held.stop and not self._held_reason:  # latched: a later evaluation does not undo it
            self._held_reason = (f"{self.held.passes} evaluations in a row passed (>= "
                                 f"{self.learner.config.eval.target_success:.0%})")
        print(PROGRESS_PREFIX + json.dumps({"episode": self.episodes_done, "episodes": self.budget,
                                            "eval_success_rate": ev["success_rate"],
                                            "eval_mean_reward": ev["mean_reward"],
                                            "eval_rounds": ev.get("rounds"), "eval_passed": ev.get("passed"),
                                            "held_passes": self.held.passes}), flush=True)
        cut = f", stopped after {ev['rounds']} rounds: cannot pass" if ev.get("rejected") else ""
        self.get_logger().info(
            f"evaluation after episode {ev['episode']}: success {ev['success_rate']:.0%}{cut}, mean reward "
            f"{ev['mean_reward']:.1f} ({ev['seconds']:.1f} s){'; new best.pt' if ev.get('best') else ''}"
            f"{'; passed (' + str(self.held.passes) + ' in a row)' if ev.get('passed') else ''}")
        self.runlog.record_evaluation(ev)

    def _record(self, link: SimLink, ep: FinishedEpisode, stats: Any) -> None:
        now = time.monotonic()
        losses = {k: float(v) for k, v in stats.losses.items()} if stats is not None else {}
        row = {
            "episode": self.episodes_done, "ns": link.ns, "episode_id": ep.episode_id, "steps": ep.length,
            "outcome": ep.outcome, "success": bool(ep.success), "reward": round(ep.total_reward, 4),
            "distance_to_goal": round(ep.final_distance, 3) if math.isfinite(ep.final_distance) else None,
            "complete": ep.complete, "updates": int(stats.n_updates) if stats else 0,
            "update_s": round(float(stats.seconds), 3) if stats else 0.0,
            "version": int(self.version), "transitions": int(self.transitions),
            "wall_s": round(now - self.started, 2),
            "episode_s": round(now - link.session.episode_started_at, 3),
        }
        self.runlog.append_csv(EPISODES_CSV, EPISODE_FIELDS, row)
        self.runlog.log_episode(episode=row["episode"], world=str(self.p["world"]) or "sim", steps=ep.length,
                                reward=ep.total_reward, outcome=ep.outcome, success=ep.success,
                                n_updates=row["updates"], version=row["version"], losses=losses,
                                update_s=row["update_s"], wall_s=row["episode_s"])
        self.episode_log.append({k: row[k] for k in ("ns", "episode_id", "steps", "outcome")})
        self._emit_progress(row, link)

    def _emit_progress(self, row: dict[str, Any] | None, link: SimLink | None) -> None:
        window = int(self.p["success_window"])
        seen = bool(self.runlog.rewards)
        progress = {
            "episode": self.episodes_done, "episodes": self.budget, "version": int(self.version),
            "transitions": int(self.transitions),
            "success_rate": self.runlog.success_rate(window) if seen else None,
            "mean_reward": self.runlog.mean_reward(window) if seen else None,
            "wall_s": round(time.monotonic() - self.started, 2),
        }
        if row is not None:
            progress.update({"reward": row["reward"], "outcome": row["outcome"], "steps": row["steps"],
                             "ns": row["ns"], "episode_id": row["episode_id"], "updates": row["updates"]})
        print(PROGRESS_PREFIX + json.dumps(progress), flush=True)
        if row is not None:
            shown = min(window, len(self.runlog.rewards))
            self.get_logger().info(
                f"episode {self.episodes_done}/{self.budget} [{link.label if link else ''}] {row['outcome']} "
                f"steps {row['steps']} reward {row['reward']:.1f} success({shown}) "
                f"{progress['success_rate']:.0%} updates {row['updates']} ({row['update_s']:.1f} s) "
                f"v{self.version}")

    def counters(self) -> dict[str, int]:
        """Rejected input and failures of all sessions, plus the learner updates made here."""
        total: dict[str, int] = {}
        for link in self.links:
            for key, value in link.session.counters.items():
                total[key] = total.get(key, 0) + value
        total["updates"] = self.updates
        return total

    def summary(self) -> dict[str, Any]:
        stats = {lk.label: vars(lk.session.assembler.stats) for lk in self.links}
        failed = {lk.label: lk.session.failure for lk in self.links if lk.session.state == FAILED}
        return {"episodes": self.episodes_done, "budget": self.budget, "transitions": int(self.transitions),
                "version": int(self.version), "counters": self.counters(), "assembler": stats,
                "failed_simulators": failed, "stop_reason": self.stop_reason,
                "evaluations": list(self.evaluations),
                "checkpoint": str(self.checkpoint_path), "wall_s": round(time.monotonic() - self.started, 2),
                "episode_log": list(self.episode_log)}

    # ---------------------------------------------------------------------------- checkpoint
    def save_checkpoint(self, wait: bool = True) -> None:
        """Save on the worker thread (after any running update); ``wait`` blocks until written."""
        # The keys of ``dacsac train`` checkpoints (episode, rewards, successes, best_success) plus ours.
        history = self.runlog.history()
        extra = {"episode": int(self.episodes_done), "transitions": int(self.transitions),
                 "version": int(self.version), **history,
                 "best_success": float(self.best_success), "evaluations": list(self.evaluations),
                 "held_passes": int(self.held.passes)}
        fut = self._worker.submit(self._save, extra, self.summary(), history)
        if wait:
            fut.result()

    def _save(self, extra: dict[str, Any], summary: dict[str, Any], history: dict[str, list]) -> None:
        from dacsac_trainer.checkpoint import save_checkpoint

        t0 = time.perf_counter()
        save_checkpoint(self.learner, self.checkpoint_path, include_buffers=bool(self.p["save_buffers"]),
                        extra=extra)
        self.runlog.write_json("trainer_summary.json", summary)
        from dacsac_trainer.train import best_rate

        self.runlog.write_summary(best_eval_success=best_rate(extra["best_success"]),
                                  total_updates=self.learner.total_updates,
                                  total_steps=self.learner.total_steps, version=self.learner.version,
                                  wall_s=summary["wall_s"], history=history)
        if self.p["plot"]:
            try:
                self.runlog.plot(f"{self.learner.config.algo} over ROS 2 ({len(self.links)} sim)", history)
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
        self.runlog.close()


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def _on_signal(signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    node = None
    code = 0
    # The executor of every dacsac node (dacsac_ros.spin.make_executor: EventsExecutor unless
    # DACSAC_EXECUTOR=single). With two simulators it carried `dacsac bench ros --num-sims 2` from
    # ~590 to ~745 steps/s against this node alone on SingleThreadedExecutor (docs/benchmarks.md, loop
    # speed 2026-12-14); an episode whose first step is lost is recovered by the session either way
    # (SimSession.lost_episodes).
    executor = make_executor()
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
        code = node.exit_code
    except (ValueError, TypeError, ParameterException) as exc:
        rclpy.logging.get_logger("trainer_node").fatal(f"invalid parameter: {exc}")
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
            why = node.abort_reason or ((node.stop_reason or "budget reached")
                                        if node.finished and node.exit_code == 0 else
                                        "no simulator left" if node.finished else "shutdown requested")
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
