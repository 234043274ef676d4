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

A ROS adapter over ROS-free parts: each simulator is a ``session.SimSession`` (pairing by stamp and
step id through ``assembler``, never by arrival; only episodes this node started with ``reset`` are
learned; bad input counted, logged, dropped); the run (delayed-learning updates on a worker thread while
DDS keeps spinning, periodic evaluation and best.pt, held stop, budgets, checkpoints, the run files of
``dacsac train``) is a ``run.TrainingRun``. After an episode its namespace's policy gets the new
weights and the simulator is reset; ``learn_while_flying`` resets it at once, one episode ahead of the
learner. Discrete actions: every cmd_vel is learned as the index of the action table entry it is.
Resets time out (``reset_timeout``) and are retried (``reset_retries``); a simulator that stays silent
mid-episode (``episode_silence_s``) is reset again; with no simulator left the node exits 1, on
another stack's traffic 3 (``foreign_traffic``), on a bad parameter 2. Progress goes to stdout as
``DACSAC_PROGRESS {json}`` lines, which ``dacsac ros-train`` shows; docs/ros.md has the parameters.
"""

from __future__ import annotations

import concurrent.futures
import sys
import time
from pathlib import Path
from typing import Any

import torch
from dacsac_interfaces.msg import PolicyWeights
from dacsac_policy.weights import WEIGHTS_FORMAT
from dacsac_ros.graph import FOREIGN_TRAFFIC_EXIT_CODE, ForeignTraffic, ForeignTrafficWatch
from dacsac_ros.params import declare_parameters, set_parameters
from dacsac_ros.spin import run_node
from dacsac_ros.throttle import ThrottledLog
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_srvs.srv import Trigger

from dacsac_trainer.assembler import FinishedEpisode
from dacsac_trainer.learn_queue import LearnQueue
from dacsac_trainer.rollout import make_env
from dacsac_trainer.run import RunSettings, TrainingRun, image_size, open_learner
from dacsac_trainer.session import FAILED, IDLE, STARTING, SessionSettings, SimSession
from dacsac_trainer.sim_link import SimLink
from dacsac_trainer.trainer_params import PARAMETERS, validate_parameters
from dacsac_trainer.trainer_report import (
    EPISODE_FIELDS,
    EPISODES_CSV,
    episode_row,
    episode_text,
    evaluation_line,
    evaluation_text,
    progress_line,
)

CHECKPOINT_NAME = "checkpoint.pt"


class TrainerNode(Node):
    """Feeds finished lockstep episodes from N simulators to one Learner and pushes its weights."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("trainer_node", **kwargs)
        self.p: dict[str, Any] = declare_parameters(self, PARAMETERS, validate_parameters)
        self.log = ThrottledLog(self.get_logger(), lambda: float(self.p["warn_period_s"]))
        self.out_dir = Path(str(self.p["checkpoint_dir"])).expanduser().resolve()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.checkpoint_path = self.out_dir / CHECKPOINT_NAME  # the run's (TrainingRun) as well
        self.stopping = False
        self.finished = False
        self.exit_code = 0

        # The learner is created and used only on the worker thread (torch state is not shared).
        self._worker = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="learner")
        self.jobs = LearnQueue(self._worker, self._learn, self._request_tick)
        self.learner: Any = None
        self.version, self._payload, extra = self._worker.submit(self._init_learner).result()
        self._detached = 0  # learn_while_flying: finished episodes whose simulator flies on, not yet learned
        world, order = str(self.p["world"]) or "env1", str(self.p["obstacle_order"]) or None
        settings = RunSettings(
            self.out_dir, int(self.p["episodes"]), time_budget_s=float(self.p["time_budget_s"]),
            checkpoint_name=CHECKPOINT_NAME, checkpoint_every=int(self.p["checkpoint_every"]),
            save_buffers=bool(self.p["save_buffers"]), evaluate=bool(self.p["evaluate"]),
            tensorboard=bool(self.p["tensorboard"]), csv_logs=[EPISODES_CSV],
            plot_title=f"{self.learner.config.algo} over ROS 2" if self.p["plot"] else "")
        self.run = TrainingRun(self.learner, settings, extra if self.p["resume"] else None,
                               eval_env=lambda: make_env(self.learner.config, world, order,
                                                         int(self.p["seed"])))
        if self.run.log.tb_error:
            self.get_logger().warning(f"no TensorBoard logs: {self.run.log.tb_error}")
        self.episode_log: list[dict[str, Any]] = []  # this process's episodes, for trainer_summary.json
        # time_budget_s counts from here, or from the ~/start call when wait_for_start holds the run
        if not self.p["wait_for_start"]:
            self.run.go()

        self.settings = SessionSettings(max_range_m=float(self.learner.max_range_m))
        self._apply_settings()
        expected = image_size(self.learner)
        low = self.learner.actor_config.action_low
        high = self.learner.actor_config.action_high
        self.links: list[SimLink] = []
        # Another stack on this domain with the same namespaces takes this run's resets, commands and
        # weights, and feeds it episodes it did not start: an error that ends the run (_on_foreign).
        self.abort_reason = ""
        self.foreign = ForeignTrafficWatch(self, self._on_foreign, period_s=1.0)
        for ns in [str(n).strip("/") for n in self.p["namespaces"]] or [""]:
            session = SimSession(ns, low, high, self.settings, expected_size=expected, warn=self.log.warn,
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
            f"budget {self.run.settings.budget} episodes ({self.run.episodes_done} done), weight version "
            f"{self.version}, checkpoints in {self.out_dir}, ROS_DOMAIN_ID={self.context.get_domain_id()}")
        self._emit_progress(None, None)
        self.foreign.check()  # at start-up too: a participant discovered already is named at once

    # ----------------------------------------------------------------------------------- setup
    def _init_learner(self) -> tuple[int, bytes, dict[str, Any]]:
        """(worker thread) Build or resume the learner; its version, weights and checkpoint extra."""
        if int(self.p["torch_threads"]) > 0:
            torch.set_num_threads(int(self.p["torch_threads"]))
        resume = self.checkpoint_path if self.p["resume"] else None
        self.learner, extra = open_learner(str(self.p["config"]), str(self.p["action_mode"]),
                                           float(self.p["max_range_m"]), int(self.p["seed"]), resume)
        if extra:
            self.get_logger().info(f"resumed from {self.checkpoint_path}: {self.learner.episodes} episodes, "
                                   f"version {self.learner.version}")
        return (*self.learner.actor_weights(), extra)

    def _make_link(self, session: SimSession) -> SimLink:
        link = SimLink(session)
        link.connect(self, int(self.p["queue_depth"]), self._after_piece)
        self.foreign.publisher(link.weights_pub)
        self.foreign.client(link.reset_client)
        self.foreign.expect_publishers(link.prefix + "step_info", 1)
        self.foreign.expect_publishers(link.prefix + "cmd_vel", 1)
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
    def _push_weights(self, link: SimLink) -> None:
        msg = PolicyWeights()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.version = int(self.version)
        msg.format = WEIGHTS_FORMAT
        msg.payload = self._payload
        link.weights_pub.publish(msg)
        link.pushed_version = int(self.version)

    @property
    def in_flight(self) -> int:
        """Episodes being reset, flown or learned now: with the learned ones, what the budget has spent."""
        return self._detached + sum(lk.session.in_flight for lk in self.links)

    # ----------------------------------------------------------------------------- callbacks
    def _after_piece(self, link: SimLink) -> None:
        if link.session.has_finished:
            self._tick()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for link in self.links:
            link.note_diagnostics(msg, self.get_namespace())

    def _on_start(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """~/start: lets the first resets go (wait_for_start); a later call changes nothing."""
        if self.run.go_time is None:
            self.run.go()
            self.get_logger().info(f"start called after {self.run.wall_s():.1f} s: first resets go")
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
        self.jobs.start_next(self.run.episodes_done + 1)
        if self.finished or self.jobs.busy:
            return
        states = [lk.session.state for lk in self.links]
        if self.run.out_of_budget() and all(st in (IDLE, STARTING, FAILED) for st in states):
            self.finished = True
            self.get_logger().info(f"{self.run.stop_reason}: training ends after {self.run.episodes_done} "
                                   "episodes")
        elif all(st in (IDLE, FAILED) for st in states) and FAILED in states:
            self.finished, self.exit_code = True, 1
            self.get_logger().error(f"no simulator left to train with after {self.run.episodes_done} of "
                                    f"{self.run.settings.budget} episodes: stopping")

    def _drive(self, link: SimLink, now: float) -> None:
        s = link.session
        failure = link.check_reset(now)
        if failure:
            self._reset_failed(link, failure)
        if s.silent(now):
            s.give_up_silent(now)
        if s.state == STARTING:
            self._maybe_reset(link, now)
        episode = s.poll(now)
        if episode is not None:
            # learn_while_flying lets a simulator fly one episode ahead of the learner, never more: with
            # an earlier episode of its own still waiting to be learned, it waits as without the option
            detach = bool(self.p["learn_while_flying"]) and not self.jobs.pending(link)
            self.jobs.put(link, episode, detach)
            if detach:
                self._detached += 1  # counted in episodes_started until it is learned
                if link.pushed_version != self.version:
                    self._push_weights(link)  # between this simulator's episodes: the newest made so far
                s.episode_learned()  # the simulator is free: the next tick resets it
                if self.run.out_of_budget(self.in_flight):
                    s.stop()

    def _maybe_reset(self, link: SimLink, now: float) -> None:
        s = link.session
        if self.run.out_of_budget(self.in_flight):
            s.stop()
            return
        if not link.reset_client.service_is_ready():
            self.log.warn(f"wait_{link.ns}", f"[{link.label}] waiting for the reset service")
            return
        if self.run.go_time is None:
            self.log.warn("wait_start", f"waiting for a call of {self.get_fully_qualified_name()}/start "
                       "(parameter wait_for_start) before the first reset")
            return
        wait = float(self.p["wait_for_policy_s"])
        if wait > 0 and link.policy_version is None and now - self.run.started < wait:
            return  # give the policy node time to load the weights pushed at start-up
        if (s.first_reset and wait > 0 and now - self.run.started < wait
                and not all(self._ready_to_start(lk) for lk in self.links)):
            return  # the first episodes of all simulators start together, so each one contributes
        if link.policy_version is None and wait > 0:
            self.log.warn(f"policy_{link.ns}", f"[{link.label}] no policy node reported weights within "
                       f"{wait:.0f} s; resetting anyway")
        link.send_reset(now, self._request_tick)

    @staticmethod
    def _ready_to_start(link: SimLink) -> bool:
        """The simulator serves reset and its policy node has reported loaded weights (or gave up)."""
        if link.session.state == FAILED:
            return True
        return link.reset_client.service_is_ready() and link.policy_version is not None

    def _reset_failed(self, link: SimLink, reason: str) -> None:
        s = link.session
        if s.reset_failed(reason):
            self.log.warn(f"reset_{link.ns}", f"[{link.label}] {reason}; retrying (attempt {s.attempts + 1} "
                          f"of {s.settings.reset_retries + 1})")
            return
        self.get_logger().error(f"[{link.label}] giving up on this simulator: {s.failure}; its session stops")
        for other in self.links:  # the budget it held is free again for simulators that had stopped
            if other.session.state == IDLE:
                other.session.state = STARTING

    # ------------------------------------------------------------------------------ learning
    def _learn(self, ep: FinishedEpisode, number: int) -> tuple[Any, int, bytes | None, dict | None]:
        """(worker thread) One episode into the learner; delayed learning runs here, then the periodic
        evaluation of ``dacsac train`` (config ``eval``) when it is due."""
        stats = self.run.learn(ep.transitions, ep.success)
        payload = None
        if stats.version != self.version:
            _, payload = self.learner.actor_weights()
        return stats, stats.version, payload, self.run.evaluate(number)

    def _collect_job(self, final: bool = False) -> None:
        done = self.jobs.take_done(wait=final)  # final: waits for a running update
        if done is None:
            return
        job, result, error = done
        link, ep = job.owner, job.episode
        if error is not None:
            self.get_logger().error(f"learning on episode {ep.episode_id} failed: {error!r}")
            result = (None, self.version, None, None)
        stats, version, payload, evaluation = result
        if payload is not None:
            self.version, self._payload = version, payload
        episode_s = time.monotonic() - link.session.episode_started_at
        self.run.episode_done(stats, steps=ep.length, reward=ep.total_reward, outcome=ep.outcome,
                              success=ep.success, world=str(self.p["world"]) or "sim", wall_s=episode_s)
        detached = job.detached
        if detached:
            self._detached -= 1
        else:
            link.session.episode_learned()
        self._record(link, ep, stats, episode_s)
        if evaluation is not None:
            self._report_evaluation(evaluation)
        if not detached and link.pushed_version != self.version:
            self._push_weights(link)  # only a newer version: policies refuse a repeated one
        if final:
            link.session.stop()
            return
        if self.run.checkpoint_due():
            self.save_checkpoint(wait=False)
        if detached:
            return  # its simulator was reset (or stopped) when the episode ended
        if not self.run.out_of_budget(self.in_flight):
            link.send_reset(time.monotonic(), self._request_tick)
        else:
            link.session.stop()

    # --------------------------------------------------------------------------- bookkeeping
    def _report_evaluation(self, ev: dict[str, Any]) -> None:
        for line in self.run.record_evaluation(ev):
            self.get_logger().info(line)
        print(evaluation_line(self.run, ev), flush=True)
        self.get_logger().info(evaluation_text(self.run, ev))

    def _record(self, link: SimLink, ep: FinishedEpisode, stats: Any, episode_s: float) -> None:
        row = episode_row(self.run, link.ns, ep, stats, self.version, episode_s)
        self.run.log.append_csv(EPISODES_CSV, EPISODE_FIELDS, row)
        self.episode_log.append({k: row[k] for k in ("ns", "episode_id", "steps", "outcome")})
        self._emit_progress(row, link)

    def _emit_progress(self, row: dict[str, Any] | None, link: SimLink | None) -> None:
        window = int(self.p["success_window"])
        print(progress_line(self.run, self.version, window, row), flush=True)
        if row is not None and link is not None:
            self.get_logger().info(episode_text(self.run, row, link.label, window))

    def counters(self) -> dict[str, int]:
        """Rejected input and failures of all sessions, plus the learner updates made here."""
        total: dict[str, int] = {}
        for link in self.links:
            for key, value in link.session.counters.items():
                total[key] = total.get(key, 0) + value
        total["updates"] = self.run.updates
        return total

    def summary(self) -> dict[str, Any]:
        stats = {lk.label: vars(lk.session.assembler.stats) for lk in self.links}
        failed = {lk.label: lk.session.failure for lk in self.links if lk.session.state == FAILED}
        run = self.run
        return {"episodes": run.episodes_done, "budget": run.settings.budget,
                "transitions": int(run.transitions), "version": int(self.version),
                "counters": self.counters(),
                "assembler": stats, "failed_simulators": failed, "stop_reason": run.stop_reason,
                "evaluations": list(run.evaluations), "checkpoint": str(self.checkpoint_path),
                "wall_s": round(run.wall_s(), 2), "episode_log": list(self.episode_log)}

    # ---------------------------------------------------------------------------- checkpoint
    def save_checkpoint(self, wait: bool = True) -> None:
        """Save on the worker thread (after any running update); ``wait`` blocks until written."""
        fut = self._worker.submit(self._save, self.run.checkpoint_state(), self.summary())
        if wait:
            fut.result()

    def _save(self, state: dict[str, Any], summary: dict[str, Any]) -> None:
        t0 = time.perf_counter()
        self.run.write_checkpoint(state)
        if self.run.plot_error:
            self.get_logger().warning(self.run.plot_error)
        self.run.log.write_json("trainer_summary.json", summary)
        self.get_logger().info(f"checkpoint saved: {self.checkpoint_path} ({state['episode']} episodes, "
                               f"version {state['version']}, {time.perf_counter() - t0:.1f} s)")

    def close(self) -> None:
        self._worker.shutdown(wait=True)
        self.run.close()


def _finish(node: TrainerNode) -> int:
    """The way out (Ctrl-C, SIGTERM, the budget, no simulator left, another stack): the update in
    progress finishes and is counted, the final checkpoint is saved; returns the exit code."""
    node.stopping = True
    try:
        node._collect_job(final=True)
    except Exception as exc:
        node.get_logger().error(f"last update failed: {exc!r}")
    why = node.abort_reason or ((node.run.stop_reason or "budget reached")
                                if node.finished and node.exit_code == 0 else
                                "no simulator left" if node.finished else "shutdown requested")
    node.get_logger().info(f"{why}: saving the final checkpoint")
    code = node.exit_code
    try:
        node.save_checkpoint(wait=True)
        node._emit_progress(None, None)
    except Exception as exc:
        node.get_logger().error(f"final checkpoint failed: {exc!r}")
        code = 1
    node.close()
    return code


def main(args: list[str] | None = None) -> int:
    # The executor of every dacsac node (dacsac_ros.spin: EventsExecutor unless DACSAC_EXECUTOR=single);
    # with two simulators it carried `dacsac bench ros --num-sims 2` from ~590 to ~745 steps/s against
    # SingleThreadedExecutor (docs/benchmarks.md). Signals end the spinning only: the final checkpoint
    # is saved with the context still up.
    return run_node(TrainerNode, "trainer_node", args, close=_finish, done=lambda node: node.finished,
                    own_signals=True, timeout_s=0.05)


if __name__ == "__main__":
    sys.exit(main())
