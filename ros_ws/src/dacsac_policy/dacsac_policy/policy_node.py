"""ROS 2 policy node: depth image (+ odometry and goal) -> body-frame velocity command.

Topics (relative names, docs/architecture.md; "sensor" QoS = the `sensor_qos` parameter: best effort
by default, which matches reliable and best-effort publishers alike, KEEP_LAST 5, volatile):
  sub  depth/image      sensor_msgs/Image 32FC1 (m) or 16UC1 (mm), any size    sensor
  sub  depth/camera_info sensor_msgs/CameraInfo: crop to the trained field of view  sensor
  sub  odom             nav_msgs/Odometry (pose in odom)                        sensor
  sub  goal             geometry_msgs/PoseStamped in odom                       reliable, transient local
  sub  policy/weights   dacsac_interfaces/PolicyWeights (safetensors/v1)        reliable, transient local
  sub  emergency_stop   std_msgs/Bool (true = stop)                             reliable, transient local
  pub  cmd_vel          geometry_msgs/TwistStamped (or Twist), stamp = stamp of the answered depth image
  pub  policy/action    geometry_msgs/Vector3Stamped, a classified actor's own output u (x), cmd_vel's stamp
  pub  /diagnostics     diagnostic_msgs/DiagnosticArray, 1 Hz: inference latency, weight version, counters

Modes: lockstep (images paired with the odometry of their stamp; a republished observation gets the
action already sent) or realtime (the newest odometry; stale depth or odometry, and a watchdog, give
zero velocity). Invalid pixels (REP 118), blind frames, the crop to the trained field of view and a
narrower camera's refusal, the command clip: the ROS-free flight gate, dacsac_policy.gate. Zero velocity
(never a network output) answers every refusal, logged and throttled. A discrete actor's index is
published as its payload's table twist, a classified actor's output as the table twist it names
(dacsac_policy.classified), with its u on policy/action. Weights (`checkpoint`, `policy/weights`) are
validated before they replace the actor, between two inferences (one single-threaded executor); what
/diagnostics reports is dacsac_policy.node_status's. docs/real_drone.md has the whole chain.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
import torch
from dacsac_interfaces.msg import PolicyWeights
from dacsac_ros.diagnostics import ERROR, OK, WARN, status_array
from dacsac_ros.graph import ForeignTrafficWatch
from dacsac_ros.params import declare_parameters, set_parameters
from dacsac_ros.qos import latched_qos, reliable_qos, sensor_qos
from dacsac_ros.spin import run_node
from dacsac_ros.stamps import odometry_pose, stamp_to_ns
from dacsac_ros.throttle import ThrottledLog
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Bool

from dacsac_policy.gate import AnswerCache, CameraFit, Staleness, StampPairs, decide
from dacsac_policy.node_params import PARAMETERS, validate_parameters
from dacsac_policy.node_status import status_level, status_values
from dacsac_policy.policy import Policy, decode_range
from dacsac_policy.preprocess import ImageError, decode_depth_image
from dacsac_policy.shipped import resolve_checkpoint
from dacsac_policy.weights import WeightsError

LEVELS = {"ok": OK, "warn": WARN, "error": ERROR}  # node_status's levels as diagnostic_msgs has them


class PolicyNode(Node):
    """Answers depth images with velocity commands from a DAC-SAC actor."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("policy_node", **kwargs)
        self.p: dict[str, Any] = declare_parameters(self, PARAMETERS, validate_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.log = ThrottledLog(self.get_logger(), lambda: float(self.p["warn_period"]))
        torch.set_num_threads(int(self.p["torch_threads"]))
        self.policy: Policy | None = None
        seed = int(self.p["seed"])
        self._seed = seed if seed >= 0 else None
        if self.p["checkpoint"]:
            try:
                self.policy = Policy.from_checkpoint(resolve_checkpoint(self.p["checkpoint"]), self._seed)
            except WeightsError as exc:
                raise ValueError(f"parameter checkpoint: {exc}") from exc
            self.policy.invalid_depth = str(self.p["invalid_depth"])
            self.get_logger().info(f"loaded {self.p['checkpoint']} (weight version {self.policy.version})")

        self._lockstep = self.p["mode"] == "lockstep"
        self._pairs: StampPairs[tuple[Any, np.ndarray], Odometry] = StampPairs()  # lockstep
        self._answers = AnswerCache(void_on_rewind=self._lockstep)  # stamp -> the command sent
        self._last_command = (0.0, 0.0)  # (v, yaw rate) last published on cmd_vel
        self._fresh = Staleness(float(self.p["depth_timeout"]), float(self.p["odom_timeout"]))
        self._camera = CameraFit(float(self.p["fov_tolerance_deg"]))
        self._odom: Odometry | None = None
        self._goal: tuple[float, float] | None = None
        self._awaiting_goal: tuple[Any, np.ndarray, Odometry] | None = None
        self._estop = False
        self._latencies: list[float] = []
        self.stats = {"answered": 0, "zero": 0, "bad_images": 0, "blind_frames": 0, "stale_odom": 0,
                      "fov_refused": 0, "weights_accepted": 0, "weights_rejected": 0}

        msg_type = TwistStamped if self.p["cmd_vel_stamped"] else Twist
        self.cmd_pub = self.create_publisher(msg_type, "cmd_vel", reliable_qos(10))
        self.score_pub = self.create_publisher(Vector3Stamped, "policy/action", reliable_qos(10))
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        sensor = sensor_qos(5, str(self.p["sensor_qos"]))
        self.create_subscription(Image, "depth/image", self._on_depth, sensor)
        self.create_subscription(CameraInfo, "depth/camera_info", self._on_camera_info, sensor)
        self.create_subscription(Odometry, "odom", self._on_odom, sensor)
        self.create_subscription(PoseStamped, "goal", self._on_goal, latched_qos())
        self.create_subscription(PolicyWeights, "policy/weights", self._on_weights, latched_qos())
        self.create_subscription(Bool, "emergency_stop", self._on_estop, latched_qos())
        self.create_timer(float(self.p["diagnostics_period"]), self._publish_diagnostics)
        if not self._lockstep:
            self.create_timer(float(self.p["watchdog_period"]), self._watchdog)
        # Another writer of this node's commands (a second stack, a teleop left running), or a second
        # trainer pushing weights here: warn once each.
        self.foreign = ForeignTrafficWatch(self)
        self.foreign.publisher(self.cmd_pub)
        self.foreign.expect_publishers("policy/weights", 1)
        state = f"weight version {self.policy.version}" if self.policy else "no weights yet (zero velocity)"
        self.get_logger().info(f"policy_node ready: mode {self.p['mode']}, "
                               f"{'deterministic' if self.p['deterministic'] else 'stochastic'}, {state}, "
                               f"ROS_DOMAIN_ID={self.context.get_domain_id()}")

    # parameters -------------------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        result, self.p = set_parameters(PARAMETERS, self.p, params, validate_parameters)
        if result.successful:
            if self.policy is not None:
                self.policy.invalid_depth = str(self.p["invalid_depth"])
            self._fresh.depth_timeout_s = float(self.p["depth_timeout"])
            self._fresh.odom_timeout_s = float(self.p["odom_timeout"])
            self._camera.tolerance_deg = float(self.p["fov_tolerance_deg"])
            self._refresh_crop()
        return result

    # helpers ----------------------------------------------------------------------------------
    def _refuse(self, stamp: Any, key: str, reason: str, counter: str = "", error: bool = False) -> None:
        """Zero velocity for ``stamp``, with the reason logged (throttled per key) and counted."""
        if counter:
            self.stats[counter] += 1
        (self.log.error if error else self.log.warn)(key, f"{reason}; zero velocity")
        self._publish_zero(stamp)

    def _max_range(self) -> float:
        return decode_range(float(self.p["max_range_m"]), self.policy)

    def _publish(self, stamp: Any, v: float, w: float, score: float | None = None) -> None:
        twist = Twist()
        twist.linear.x, twist.angular.z = float(v), float(w)
        self._last_command = (float(v), float(w))  # what the drone was told: a heading_command actor's state
        stamped = TwistStamped(twist=twist)
        stamped.header.stamp, stamped.header.frame_id = stamp, "base_link"
        self.cmd_pub.publish(stamped if self.p["cmd_vel_stamped"] else twist)
        if score is not None:  # a classified actor's own output u: what the trainer learns
            msg = Vector3Stamped()
            msg.header.stamp, msg.vector.x = stamp, float(score)
            self.score_pub.publish(msg)

    def _publish_zero(self, stamp: Any) -> None:
        self.stats["zero"] += 1
        self._publish(stamp, 0.0, 0.0)

    # callbacks --------------------------------------------------------------------------------
    def _on_estop(self, msg: Bool) -> None:
        engaged = bool(msg.data)
        if engaged and not self._estop:
            self.get_logger().warning("emergency stop ENGAGED: zero velocity")
        elif self._estop and not engaged:
            self.get_logger().info("emergency stop released")
        self._estop = engaged
        if engaged:
            self._publish_zero(self.get_clock().now().to_msg())

    def _on_goal(self, msg: PoseStamped) -> None:
        x, y = msg.pose.position.x, msg.pose.position.y
        if not np.isfinite([x, y]).all():
            self.log.warn("goal", f"ignoring a goal with non-finite position ({x}, {y})")
            return
        self._goal = (float(x), float(y))
        if self._awaiting_goal is not None:
            waiting, self._awaiting_goal = self._awaiting_goal, None
            self._answer(*waiting)

    def _on_weights(self, msg: PolicyWeights) -> None:
        try:
            first = self.policy is None
            self.policy, version = Policy.swap_in(self.policy, bytes(msg.payload), self._seed,
                                                  str(self.p["invalid_depth"]), msg.format)
            if first:
                self._refresh_crop()
        except Exception as exc:  # WeightsError, or anything a corrupt payload provokes
            self.stats["weights_rejected"] += 1
            text = f"dropped policy/weights (message version {msg.version}): {exc}"
            self.log.error(f"weights:{str(exc)[:30]}", text)
            return
        self.stats["weights_accepted"] += 1
        if msg.version != version:
            self.log.warn("weights_version", f"policy/weights message says version {msg.version}, "
                          f"its payload {version}; using the payload's")
        stage = (" (data acquisition: uniform random actions while sampling)"
                 if self.policy.random_actions else "")
        self.get_logger().info(f"weights swapped in: version {version}{stage}")

    def _on_camera_info(self, msg: CameraInfo) -> None:
        k = msg.k
        if self._camera.set_info((int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]),
                                  float(k[5]))):
            self._refresh_crop()

    def _refresh_crop(self) -> None:
        """Recompute the crop to the trained field of view from the newest camera_info."""
        use = self.p["use_camera_info"] and self.policy is not None
        self._camera.refresh(self.policy.fov_deg if use else None, self.policy.camera if use else None)
        cam = self._camera
        if cam.error:
            self.get_logger().error(f"depth/camera_info refused: {cam.error}; zero velocity")
        elif cam.crop is not None and cam.info is not None:
            self.get_logger().info(cam.summary(self.policy.fov_deg))

    def _on_odom(self, msg: Odometry) -> None:
        self._odom = msg
        self._fresh.note_odom(time.monotonic())
        if self._lockstep:
            frame = self._pairs.add_odom(stamp_to_ns(msg.header.stamp), msg)
            if frame is not None:
                self._answer(frame[0], frame[1], msg)

    def _on_depth(self, msg: Image) -> None:
        stamp = msg.header.stamp
        key = stamp_to_ns(stamp)
        self._fresh.note_depth(time.monotonic(), key)
        try:
            depth = decode_depth_image(msg.encoding, msg.height, msg.width, msg.step, bytes(msg.data),
                                       bool(msg.is_bigendian), self._max_range())
        except ImageError as exc:
            self._refuse(stamp, "image", f"bad depth image ({exc})", "bad_images")
            return
        depth, why_key, why = self._camera.fit(depth, bool(self.p["require_camera_info"]), self._max_range(),
                                               float(self.p["max_invalid_fraction"]))
        if depth is None:
            counter = {"fov": "fov_refused", "blind": "blind_frames"}.get(why_key, "")
            self._refuse(stamp, why_key, why, counter, error=why_key == "fov")
            return
        if self._lockstep:
            odom = self._pairs.add_depth(key, (stamp, depth))
            if odom is not None:
                self._answer(stamp, depth, odom)
            return
        refusal = self._fresh.frame_refusal(self.get_clock().now().nanoseconds, key, time.monotonic())
        if refusal is not None:
            stale_odom = refusal.startswith("no odometry")
            self._refuse(stamp, "stale_odom" if stale_odom else "stale", refusal,
                         "stale_odom" if stale_odom else "")
            return
        self._answer(stamp, depth, self._odom)

    def _watchdog(self) -> None:
        now = self.get_clock().now()
        stale = self._fresh.watchdog(now.nanoseconds, time.monotonic())
        if stale is not None:
            self._refuse(now.to_msg(), *stale)

    # acting -----------------------------------------------------------------------------------
    def _answer(self, stamp: Any, depth: np.ndarray, odom: Odometry | None) -> None:
        if self._estop:
            self._publish_zero(stamp)
            return
        key = stamp_to_ns(stamp)
        sent = self._answers.get(key)
        if sent is not None:  # a republished observation gets the same action (sampled only once),
            self.stats["answered"] += 1  # so simulator and trainer agree on a_t even if one answer was lost
            self._publish(stamp, *sent)
            return
        d = decide(self.policy, depth, odometry_pose(odom), self._goal, bool(self.p["deterministic"]),
                   float(self.p["max_speed"]), float(self.p["max_yaw_rate"]), wait_for_goal=self._lockstep,
                   last_command=self._last_command)
        if d.inference_s is not None:
            self._latencies.append(d.inference_s)
        if d.wait:  # the latched goal can come after the first observation: answer it then,
            self.log.warn(d.key, d.reason)  # rather than make the simulator step with a zero command
            self._awaiting_goal = (stamp, depth, odom)
        elif d.command is None:
            self._refuse(stamp, d.key, d.reason, error=d.error)
        else:
            sent = d.command if d.score is None else (*d.command, d.score)
            self._answers.put(key, sent)
            self.stats["answered"] += 1
            self._publish(stamp, *sent)

    # diagnostics ------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        lat, self._latencies = self._latencies, []
        level, message = status_level(self._camera.error, self._estop, self.policy is not None)
        values = status_values(self.policy, self.p, lat, self._estop, self._camera, self.log.last_text,
                               self.stats)
        self.diag_pub.publish(status_array(self, "policy", LEVELS[level], message, values))


def main(args: list[str] | None = None) -> int:
    return run_node(PolicyNode, "policy_node", args)

if __name__ == "__main__":
    sys.exit(main())
