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
``dacsac train``) is a ``run.TrainingRun``; which reset to call when, silent episodes, learn jobs and
the stop are decided by a ``schedule.EpisodeScheduler``. After an episode its namespace's policy gets the new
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

from dacsac_trainer.rollout import make_env
from dacsac_trainer.run import RunSettings, TrainingRun, image_size, open_learner
from dacsac_trainer.schedule import EpisodeScheduler, ScheduleSettings
from dacsac_trainer.session import SessionSettings, SimSession
from dacsac_trainer.sim_link import SimLink
from dacsac_trainer.trainer_params import PARAMETERS, validate_parameters
from dacsac_trainer.trainer_report import EPISODES_CSV

CHECKPOINT_NAME = "checkpoint.pt"


class TrainerNode(Node):
    """Feeds finished lockstep episodes from N simulators to one Learner and pushes its weights; the
    decisions (resets, silences, learn jobs, budget, stop) are its ``schedule.EpisodeScheduler``'s."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("trainer_node", **kwargs)
        self.p: dict[str, Any] = declare_parameters(self, PARAMETERS, validate_parameters)
        self.log = ThrottledLog(self.get_logger(), lambda: float(self.p["warn_period_s"]))
        self.out_dir = Path(str(self.p["checkpoint_dir"])).expanduser().resolve()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.checkpoint_path = self.out_dir / CHECKPOINT_NAME  # the run's (TrainingRun) as well

        # The learner is created and used only on the worker thread (torch state is not shared).
        worker = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="learner")
        self.learner: Any = None
        version, payload, extra = worker.submit(self._init_learner).result()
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
        self.core = EpisodeScheduler(self.run, worker, (version, payload), ScheduleSettings(),
                                     self.get_logger(), self.log.warn, self._push_weights,
                                     self._request_tick, f"{self.get_fully_qualified_name()}/start")
        # time_budget_s counts from here, or from the ~/start call when wait_for_start holds the run
        if not self.p["wait_for_start"]:
            self.run.go()

        self.settings = SessionSettings(max_range_m=float(self.learner.max_range_m))
        self._apply_settings()
        expected = image_size(self.learner)
        low = self.learner.actor_config.action_low
        high = self.learner.actor_config.action_high
        # Another stack on this domain with the same namespaces takes this run's resets, commands and
        # weights, and feeds it episodes it did not start: an error that ends the run (_on_foreign).
        self.foreign = ForeignTrafficWatch(self, self._on_foreign, period_s=1.0)
        self.closing = False
        command_state = self.learner.actor_config.encoder.state_has_command
        for ns in [str(n).strip("/") for n in self.p["namespaces"]] or [""]:
            session = SimSession(ns, low, high, self.settings, expected_size=expected, warn=self.log.warn,
                                 note=self.get_logger().info, discrete_actions=self.learner.discrete_actions,
                                 classified=self.learner.classified,
                                 command_state=command_state)
            self.core.sims.append(self._make_link(session))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.create_service(Trigger, "~/start", self._on_start)
        # Episode ends, finished updates and reset answers wake the loop at once through the executor's
        # create_task (thread-safe, and unlike a guard condition served by EventsExecutor too); the timer
        # is a fallback for time-outs: every wait at an episode boundary is simulator time lost.
        self.create_timer(0.05, self.core.tick)
        links, run = self.core.sims, self.run
        self.get_logger().info(
            f"trainer_node ready: {len(links)} simulator(s) {[lk.label for lk in links]}, "
            f"budget {run.settings.budget} episodes ({run.episodes_done} done), weight version "
            f"{self.core.version}, checkpoints in {self.out_dir}, "
            f"ROS_DOMAIN_ID={self.context.get_domain_id()}")
        self.core.emit_progress(None, None)
        self.foreign.check()  # at start-up too: a participant discovered already is named at once

    def close(self) -> int:
        """The way out: name any other participant found since the last check (a short run can end
        before its names are discovered), then the scheduler's finish (final checkpoint, exit code)."""
        self.closing = True
        try:
            self.foreign.check(final=True)
        except Exception as exc:  # a graph that is gone must not cost the final checkpoint
            self.get_logger().warning(f"last check for other participants failed: {exc}")
        return self.core.finish()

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
        if self.p["foreign_traffic"] == "warn" or self.closing:  # closing: the run ends anyway
            self.get_logger().warning(found.message())
            return
        self.get_logger().error(found.message())
        self.core.abort("stopped: another stack shares this run's topics", FOREIGN_TRAFFIC_EXIT_CODE)

    # ---------------------------------------------------------------------------- parameters
    def _apply_settings(self) -> None:
        s, p = self.settings, self.p
        s.world, s.obstacle_order = str(p["world"]), str(p["obstacle_order"])
        s.first_seed = int(p["reset_seed"])
        s.flush_s, s.reset_timeout = float(p["episode_flush_s"]), float(p["reset_timeout"])
        s.reset_retries = int(p["reset_retries"])
        s.silence_s = float(p["episode_silence_s"])
        c = self.core.settings
        c.learn_while_flying = bool(p["learn_while_flying"])
        c.wait_for_policy_s = float(p["wait_for_policy_s"])
        c.world, c.success_window = str(p["world"]), int(p["success_window"])

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Runtime changes (the descriptors already refused read-only ones and values out of range)."""
        result, self.p = set_parameters(PARAMETERS, self.p, params, validate_parameters)
        self._apply_settings()
        return result

    # ----------------------------------------------------------------------------- callbacks
    def _push_weights(self, link: SimLink) -> None:
        msg = PolicyWeights()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.version = int(self.core.version)
        msg.format = WEIGHTS_FORMAT
        msg.payload = self.core.payload
        link.weights_pub.publish(msg)
        link.pushed_version = int(self.core.version)

    def _after_piece(self, link: SimLink) -> None:
        if link.session.has_finished:
            self.core.tick()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for link in self.core.sims:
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

    def _request_tick(self) -> None:
        """Run the scheduler's tick on the executor's thread as soon as it is free (from any thread)."""
        executor = self.executor
        if executor is not None and not self.core.stopping:
            executor.create_task(self.core.tick)


def main(args: list[str] | None = None) -> int:
    # The executor of every dacsac node (dacsac_ros.spin: EventsExecutor unless DACSAC_EXECUTOR=single);
    # with two simulators it carried `dacsac bench ros --num-sims 2` from ~590 to ~745 steps/s against
    # SingleThreadedExecutor (docs/benchmarks.md). Signals end the spinning only: the final checkpoint
    # is saved with the context still up.
    # The way out (Ctrl-C, SIGTERM, the budget, no simulator left, another stack) is the scheduler's
    # finish: the update in progress is counted and the final checkpoint saved; it returns the exit code.
    return run_node(TrainerNode, "trainer_node", args, close=lambda node: node.close(),
                    done=lambda node: node.core.finished, own_signals=True, timeout_s=0.05)


if __name__ == "__main__":
    sys.exit(main())
