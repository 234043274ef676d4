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
  pub  /diagnostics     diagnostic_msgs/DiagnosticArray, 1 Hz: inference latency, weight version, counters

Modes:
  lockstep  each depth image is answered once the odometry with the same stamp is there (stamp-keyed
            pairing, both orders of arrival); a republished observation is answered again, with the
            action already sent for that stamp (a stochastic policy samples once per stamp). Time is
            simulated and stands still between steps, so there is no staleness check.
  realtime  each depth image is answered at once with the newest odometry; an image whose stamp is
            older than `depth_timeout` (node clock, so set use_sim_time with a simulator) is answered
            with zero velocity, and a watchdog publishes zero velocity while no depth has arrived for
            `depth_timeout` or no odometry for `odom_timeout` (steady clock). An answer needs
            odometry received within `odom_timeout`.

Depth images (dacsac_policy.preprocess, docs/real_drone.md): REP 118 invalid pixels (NaN, 0, -Inf)
are read by the `invalid_depth` rule (default fill from valid neighbours, never free space); a frame
with more than `max_invalid_fraction` invalid pixels, or none within range, is "blind" and gets zero
velocity with a diagnostic. With `depth/camera_info` the image is cropped to the field of view the
actor was trained for; a narrower camera is refused (zero velocity, ERROR diagnostic).
QoS deadline / liveliness are not requested: a subscriber that asks for them no longer matches the
many drivers that offer neither (the default), so staleness is checked with clocks instead.

Zero velocity (never a network output) is published when: no weights are loaded, the emergency stop
is engaged, the image cannot be decoded (wrong step or size, unknown encoding, empty data), the frame
is blind, the camera is narrower than training (or camera_info is required and missing), odometry is
stale (realtime), the heading state is unavailable, or the network output is not finite. Every such
event is logged, throttled.

Discrete (categorical) actors: the action index is published as the twist of that entry of the
actor's own table (payload meta "discrete_actions", uav_sim EnvConfig.discrete_table() of the training
env: forward, turn left, turn right), so simulator, trainer and drone see the trained commands.

Weights come from `checkpoint` at start-up and/or `policy/weights`; a payload is decoded and validated
(format, config, shapes, dtypes, finite values, newer version) by dacsac_policy.policy / weights before
it replaces the current actor. Callbacks run in one single-threaded executor, so a swap happens between
two inferences, never during one.
"""

from __future__ import annotations

import math
import sys
import time
from collections import OrderedDict
from typing import Any

import numpy as np
import torch
from dacsac_interfaces.msg import PolicyWeights
from dacsac_ros.graph import ForeignTrafficWatch
from dacsac_ros.params import ParameterTable, declare_parameters, float_range, int_range, set_parameters
from dacsac_ros.qos import latched_qos, reliable_qos, sensor_qos
from dacsac_ros.spin import run_node
from dacsac_ros.stamps import stamp_to_ns, yaw_from_quaternion
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Bool

from dacsac_policy.policy import DEFAULT_MAX_RANGE_M, Policy
from dacsac_policy.preprocess import (
    INVALID_RULES,
    FovCrop,
    FovError,
    ImageError,
    decode_depth_image,
    depth_quality,
    fov_crop,
    heading_state,
)
from dacsac_policy.weights import WEIGHTS_FORMAT, WeightsError

MODES = ("lockstep", "realtime")
SENSOR_QOS = ("best_effort", "reliable")
PENDING_LIMIT = 32  # unpaired depth images / odometry messages kept in lockstep mode
NS = 1_000_000_000


# name: (default, description, extra descriptor fields, read_only)
PARAMETERS: ParameterTable = {
    "checkpoint": ("", "trainer checkpoint (.pt) or actor payload (.safetensors) loaded at start-up; "
                   "empty = wait for policy/weights", {}, True),
    "deterministic": (True, "true: mean action (flight, evaluation); false: sample (training)", {}, False),
    "seed": (-1, "seed of the action sampler; < 0 = 0", int_range(-1, 2**31 - 1), True),
    "mode": ("lockstep", "lockstep (pair depth and odom by stamp) or realtime (newest odom, staleness "
             "checks)", {}, True),
    "cmd_vel_stamped": (True, "publish TwistStamped (true) or plain Twist (false) on cmd_vel", {}, True),
    "max_speed": (2.0, "limit on |linear.x| (m/s)", float_range(0.0, 20.0), False),
    "max_yaw_rate": (1.0471975511965976, "limit on |angular.z| (rad/s)",
                     float_range(0.0, 10.0), False),
    "depth_timeout": (0.5, "realtime: zero velocity when the newest depth is older than this (s)",
                      float_range(0.01, 60.0), False),
    "odom_timeout": (0.5, "realtime: zero velocity when no odometry arrived for this long (s, steady clock)",
                     float_range(0.01, 60.0), False),
    "sensor_qos": ("best_effort", "reliability of the depth, camera_info and odom subscriptions: "
                   "best_effort (matches every publisher) or reliable (only reliable publishers)", {}, True),
    "invalid_depth": ("fill", "REP 118 invalid pixels (NaN, 0, -Inf): fill (from valid neighbours), "
                      "near (obstacle at the lens) or far (free space: unsafe)", {}, False),
    "max_invalid_fraction": (0.4, "a frame with a larger share of invalid pixels is blind: zero velocity",
                             float_range(0.0, 1.0), False),
    "use_camera_info": (True, "crop images to the trained field of view using depth/camera_info", {}, True),
    "require_camera_info": (False, "zero velocity until a depth/camera_info matching the image arrived",
                            {}, False),
    "fov_tolerance_deg": (2.0, "how much narrower (deg, per side) than training a camera may be",
                          float_range(0.0, 45.0), False),
    "watchdog_period": (0.1, "realtime: how often the stale-depth watchdog runs (s)",
                        float_range(0.01, 10.0), True),
    "max_range_m": (0.0, "depth no-return value and clip (m) used to decode images; 0 = the policy's own",
                    float_range(0.0, 1000.0), False),
    "diagnostics_period": (1.0, "seconds between /diagnostics messages",
                           float_range(0.05, 60.0), True),
    "torch_threads": (1, "torch intra-op threads for inference (one small image gains nothing from more; "
                      "more threads on a busy CPU cost 10x latency)", int_range(1, 256), True),
    "warn_period": (5.0, "seconds between repeats of one warning",
                    float_range(0.0, 3600.0), False),
}


def validate_parameters(values: dict[str, Any]) -> str | None:
    """Cross-field checks the descriptors cannot express; returns an error text or None."""
    if "mode" in values and values["mode"] not in MODES:
        return f"mode must be one of {MODES}, got {values['mode']!r}"
    if "sensor_qos" in values and values["sensor_qos"] not in SENSOR_QOS:
        return f"sensor_qos must be one of {SENSOR_QOS}, got {values['sensor_qos']!r}"
    if "invalid_depth" in values and values["invalid_depth"] not in INVALID_RULES:
        return f"invalid_depth must be one of {INVALID_RULES}, got {values['invalid_depth']!r}"
    return None


class PolicyNode(Node):
    """Answers depth images with velocity commands from a DAC-SAC actor."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("policy_node", **kwargs)
        self.p: dict[str, Any] = declare_parameters(self, PARAMETERS)
        error = validate_parameters(self.p)
        if error:
            raise ValueError(error)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._last_warn: dict[str, float] = {}
        torch.set_num_threads(int(self.p["torch_threads"]))
        self.policy: Policy | None = None
        seed = int(self.p["seed"])
        self._seed = seed if seed >= 0 else None
        if self.p["checkpoint"]:
            try:
                self.policy = Policy.from_checkpoint(self.p["checkpoint"], seed=self._seed)
            except WeightsError as exc:
                raise ValueError(f"parameter checkpoint: {exc}") from exc
            self.policy.invalid_depth = str(self.p["invalid_depth"])
            self.get_logger().info(f"loaded {self.p['checkpoint']} (weight version {self.policy.version})")

        self._lockstep = self.p["mode"] == "lockstep"
        self._pending_depth: OrderedDict[int, tuple[Any, np.ndarray]] = OrderedDict()
        self._pending_odom: OrderedDict[int, Odometry] = OrderedDict()
        self._odom: Odometry | None = None
        self._goal: tuple[float, float] | None = None
        self._awaiting_goal: tuple[Any, np.ndarray, Odometry] | None = None
        self._estop = False
        self._last_depth_steady: float | None = None
        self._last_odom_steady: float | None = None
        self._camera_info: tuple[int, int, float, float, float, float] | None = None  # w, h, fx, fy, cx, cy
        self._crop: FovCrop | None = None
        self._fov_error = ""
        self._last_quality = (math.nan, math.nan)  # invalid share, in-range share of the newest frame
        self._last_depth_stamp_ns: int | None = None
        self._latencies: list[float] = []
        self._answers: OrderedDict[int, tuple[float, float]] = OrderedDict()  # stamp -> network answer
        self.stats = {"answered": 0, "zero": 0, "bad_images": 0, "blind_frames": 0, "stale_odom": 0,
                      "fov_refused": 0, "weights_accepted": 0, "weights_rejected": 0}
        self._last_error = ""

        msg_type = TwistStamped if self.p["cmd_vel_stamped"] else Twist
        self.cmd_pub = self.create_publisher(msg_type, "cmd_vel", reliable_qos(10))
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        sensor = sensor_qos(5, str(self.p["sensor_qos"]))
        self.create_subscription(Image, "depth/image", self._on_depth, sensor)
        self.create_subscription(CameraInfo, "depth/camera_info", self._on_camera_info, sensor)
        self.create_subscription(Odometry, "odom", self._on_odom, sensor)
        self.create_subscription(PoseStamped, "goal", self._on_goal, latched_qos())
        latched = latched_qos()
        self.create_subscription(PolicyWeights, "policy/weights", self._on_weights, latched)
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
            self._refresh_crop()
        return result

    # helpers ----------------------------------------------------------------------------------
    def _warn(self, key: str, text: str, error: bool = False) -> None:
        """Log `text` at most once per warn_period for each key."""
        self._last_error = text
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= float(self.p["warn_period"]):
            self._last_warn[key] = now
            if error:  # one call site per severity: rclpy refuses to change it between calls
                self.get_logger().error(text)
            else:
                self.get_logger().warning(text)

    def _max_range(self) -> float:
        if self.p["max_range_m"] > 0.0:
            return float(self.p["max_range_m"])
        return self.policy.max_range_m if self.policy is not None else DEFAULT_MAX_RANGE_M

    def _publish(self, stamp: Any, v: float, w: float) -> None:
        if self.p["cmd_vel_stamped"]:
            msg = TwistStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = "base_link"
            twist = msg.twist
        else:
            msg = twist = Twist()
        twist.linear.x = float(v)
        twist.angular.z = float(w)
        self.cmd_pub.publish(msg)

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
        if not (math.isfinite(x) and math.isfinite(y)):
            self._warn("goal", f"ignoring a goal with non-finite position ({x}, {y})")
            return
        self._goal = (float(x), float(y))
        if self._awaiting_goal is not None:
            waiting, self._awaiting_goal = self._awaiting_goal, None
            self._answer(*waiting)

    def _on_weights(self, msg: PolicyWeights) -> None:
        try:
            if msg.format != WEIGHTS_FORMAT:
                raise WeightsError(f"format {msg.format!r} is not {WEIGHTS_FORMAT!r}")
            payload = bytes(msg.payload)
            if self.policy is None:
                policy = Policy.from_weights(payload, seed=self._seed)
                policy.invalid_depth = str(self.p["invalid_depth"])
                self.policy = policy
                version = policy.version
                self._refresh_crop()
            else:
                version = self.policy.load_weights(payload)
        except Exception as exc:  # WeightsError, or anything a corrupt payload provokes
            self.stats["weights_rejected"] += 1
            text = f"dropped policy/weights (message version {msg.version}): {exc}"
            self._warn(f"weights:{str(exc)[:30]}", text, error=True)
            return
        self.stats["weights_accepted"] += 1
        if msg.version != version:
            self._warn("weights_version", f"policy/weights message says version {msg.version}, "
                       f"its payload {version}; using the payload's")
        stage = (" (data acquisition: uniform random actions while sampling)"
                 if self.policy.random_actions else "")
        self.get_logger().info(f"weights swapped in: version {version}{stage}")

    def _on_camera_info(self, msg: CameraInfo) -> None:
        k = msg.k
        info = (int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]))
        if info != self._camera_info:
            self._camera_info = info
            self._refresh_crop()

    def _refresh_crop(self) -> None:
        """Recompute the crop to the trained field of view from the newest camera_info."""
        self._crop, self._fov_error = None, ""
        if self._camera_info is None or not self.p["use_camera_info"] or self.policy is None:
            return
        w, h, fx, fy, cx, cy = self._camera_info
        hfov, vfov = self.policy.fov_deg
        try:
            self._crop = fov_crop(w, h, fx, fy, cx, cy, hfov, vfov, float(self.p["fov_tolerance_deg"]))
        except FovError as exc:
            self._fov_error = str(exc)
            self.get_logger().error(f"depth/camera_info refused: {exc}; zero velocity")
            return
        self.get_logger().info(
            f"camera {w}x{h}, {self._crop.camera_hfov_deg:.1f} x {self._crop.camera_vfov_deg:.1f} deg: "
            f"rows {self._crop.rows.start}:{self._crop.rows.stop}, cols {self._crop.cols.start}:"
            f"{self._crop.cols.stop} span the trained {hfov:.1f} x {vfov:.1f} deg")

    def _fit_to_camera(self, depth: np.ndarray, stamp: Any) -> np.ndarray | None:
        """Crop to the trained field of view; None (zero velocity sent) when the camera is refused,
        camera_info is required but missing, or the frame is blind."""
        if self._fov_error:
            self.stats["fov_refused"] += 1
            self._warn("fov", f"camera refused ({self._fov_error}); zero velocity", error=True)
            self._publish_zero(stamp)
            return None
        info = self._camera_info
        same_size = info is not None and (info[0], info[1]) == (depth.shape[1], depth.shape[0])
        if same_size and self._crop is not None:
            depth = self._crop.apply(depth)
        elif self.p["require_camera_info"]:
            why = "no depth/camera_info yet" if info is None else (
                f"camera_info is {info[0]}x{info[1]} but the image {depth.shape[1]}x{depth.shape[0]}")
            self._warn("camera_info", f"{why} (require_camera_info); zero velocity")
            self._publish_zero(stamp)
            return None
        quality = depth_quality(depth, self._max_range())
        self._last_quality = (quality.invalid, quality.in_range)
        reason = quality.blind_reason(float(self.p["max_invalid_fraction"]))
        if reason is not None:
            self.stats["blind_frames"] += 1
            self._warn("blind", f"depth frame is blind: {reason}; zero velocity")
            self._publish_zero(stamp)
            return None
        return depth

    def _on_odom(self, msg: Odometry) -> None:
        self._odom = msg
        self._last_odom_steady = time.monotonic()
        if not self._lockstep:
            return
        key = stamp_to_ns(msg.header.stamp)
        pending = self._pending_depth.pop(key, None)
        if pending is not None:
            self._answer(pending[0], pending[1], msg)
            return
        self._pending_odom[key] = msg
        while len(self._pending_odom) > PENDING_LIMIT:
            self._pending_odom.popitem(last=False)

    def _on_depth(self, msg: Image) -> None:
        stamp = msg.header.stamp
        self._last_depth_steady = time.monotonic()
        self._last_depth_stamp_ns = stamp_to_ns(stamp)
        try:
            depth = decode_depth_image(msg.encoding, msg.height, msg.width, msg.step, bytes(msg.data),
                                       bool(msg.is_bigendian), self._max_range())
        except ImageError as exc:
            self.stats["bad_images"] += 1
            self._warn("image", f"bad depth image ({exc}); zero velocity")
            self._publish_zero(stamp)
            return
        depth = self._fit_to_camera(depth, stamp)
        if depth is None:
            return
        if self._lockstep:
            key = stamp_to_ns(stamp)
            odom = self._pending_odom.pop(key, None)
            if odom is not None:
                self._answer(stamp, depth, odom)
                return
            self._pending_depth[key] = (stamp, depth)
            while len(self._pending_depth) > PENDING_LIMIT:
                self._pending_depth.popitem(last=False)
            return
        age = (self.get_clock().now().nanoseconds - stamp_to_ns(stamp)) / NS
        if age > float(self.p["depth_timeout"]):
            self._warn("stale", f"depth image is {age:.3f} s old (> depth_timeout "
                       f"{self.p['depth_timeout']} s); zero velocity")
            self._publish_zero(stamp)
            return
        if self._odom_stale():
            self.stats["stale_odom"] += 1
            self._warn("stale_odom", f"no odometry for more than odom_timeout {self.p['odom_timeout']} s; "
                       "zero velocity")
            self._publish_zero(stamp)
            return
        self._answer(stamp, depth, self._odom)

    def _odom_stale(self) -> bool:
        last = self._last_odom_steady
        return last is None or time.monotonic() - last > float(self.p["odom_timeout"])

    def _watchdog(self) -> None:
        timeout = float(self.p["depth_timeout"])
        now = self.get_clock().now()
        if self._last_depth_steady is None:
            stale = True
        else:
            stale = time.monotonic() - self._last_depth_steady > timeout or (
                (now.nanoseconds - (self._last_depth_stamp_ns or 0)) / NS > timeout)
        if stale:
            self._warn("watchdog", f"no depth image for more than depth_timeout {timeout} s; zero velocity")
            self._publish_zero(now.to_msg())
        elif self._odom_stale():
            self._warn("watchdog_odom", f"no odometry for more than odom_timeout {self.p['odom_timeout']} s; "
                       "zero velocity")
            self._publish_zero(now.to_msg())

    # acting -----------------------------------------------------------------------------------
    def _answer(self, stamp: Any, depth: np.ndarray, odom: Odometry | None) -> None:
        if self._estop:
            self._publish_zero(stamp)
            return
        key = stamp_to_ns(stamp)
        if self._lockstep and self._answers and key < next(reversed(self._answers)):
            self._answers.clear()  # simulated time went back (a restarted simulator): old answers are void
        if key in self._answers:  # a republished observation gets the same action (sampled only once),
            self.stats["answered"] += 1  # so simulator and trainer agree on a_t even if one answer was lost
            self._publish(stamp, *self._answers[key])
            return
        policy = self.policy
        if policy is None:
            self._warn("no_weights", "no policy weights yet (checkpoint parameter or policy/weights); "
                       "zero velocity")
            self._publish_zero(stamp)
            return
        state = None
        if policy.config.encoder.state_dim:
            if self._lockstep and odom is not None and self._goal is None:
                # the latched goal can arrive after the first observation: answer once it is there,
                # rather than make the simulator step with a zero command
                self._warn("goal", "no goal yet for the heading state; the answer waits for it")
                self._awaiting_goal = (stamp, depth, odom)
                return
            if odom is None or self._goal is None:
                self._warn("state", f"no {'odom' if odom is None else 'goal'} yet for the heading state; "
                           "zero velocity")
                self._publish_zero(stamp)
                return
            pose = odom.pose.pose
            yaw = yaw_from_quaternion(pose.orientation)
            state = heading_state(pose.position.x, pose.position.y, yaw, *self._goal)
        t0 = time.perf_counter()
        try:
            action = policy.act(depth, state, deterministic=bool(self.p["deterministic"]))
        except Exception as exc:  # a failing network must not kill the node
            self._warn("inference", f"inference failed ({exc}); zero velocity", error=True)
            self._publish_zero(stamp)
            return
        self._latencies.append(time.perf_counter() - t0)
        try:
            v, w = policy.twist(action)  # a discrete index: the payload's table (what it was trained with)
        except ValueError as exc:
            self._warn("discrete", f"{exc}; zero velocity", error=True)
            self._publish_zero(stamp)
            return
        if not (math.isfinite(v) and math.isfinite(w)):
            self._warn("nan", f"network output is not finite ({v}, {w}); zero velocity", error=True)
            self._publish_zero(stamp)
            return
        vmax, wmax = float(self.p["max_speed"]), float(self.p["max_yaw_rate"])
        v, w = min(max(v, -vmax), vmax), min(max(w, -wmax), wmax)
        self._answers[key] = (v, w)
        while len(self._answers) > PENDING_LIMIT:
            self._answers.popitem(last=False)
        self.stats["answered"] += 1
        self._publish(stamp, v, w)

    # diagnostics ------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        lat, self._latencies = self._latencies, []
        status = DiagnosticStatus()
        status.name = f"{self.get_name()}: policy"
        status.hardware_id = self.get_fully_qualified_name()
        if self._fov_error:
            status.level = DiagnosticStatus.ERROR
            status.message = "camera narrower than training: zero velocity"
        elif self._estop:
            status.level, status.message = DiagnosticStatus.WARN, "emergency stop engaged"
        elif self.policy is None:
            status.level, status.message = DiagnosticStatus.WARN, "no weights: publishing zero velocity"
        else:
            status.level, status.message = DiagnosticStatus.OK, "running"
        values = {
            "weight_version": str(self.policy.version) if self.policy else "none",
            "inference_latency_ms_mean": f"{1e3 * float(np.mean(lat)):.3f}" if lat else "nan",
            "inference_latency_ms_max": f"{1e3 * float(np.max(lat)):.3f}" if lat else "nan",
            "inferences_in_period": str(len(lat)),
            "mode": str(self.p["mode"]),
            "deterministic": str(bool(self.p["deterministic"])).lower(),
            # uniform: the trainer's data-acquisition stage (sampled actions are uniform random)
            "exploration": "none" if self.policy is None else (
                "uniform" if self.policy.random_actions else "policy"),
            "emergency_stop": str(self._estop).lower(),
            "sensor_qos": str(self.p["sensor_qos"]),
            "invalid_depth": str(self.p["invalid_depth"]),
            "invalid_fraction": f"{self._last_quality[0]:.3f}",
            "in_range_fraction": f"{self._last_quality[1]:.3f}",
            "camera_crop": "none" if self._crop is None else (
                f"rows {self._crop.rows.start}:{self._crop.rows.stop} "
                f"cols {self._crop.cols.start}:{self._crop.cols.stop}"),
            "camera_error": self._fov_error,
            "last_error": self._last_error,
            **{k: str(v) for k, v in self.stats.items()},
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self.diag_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    return run_node(PolicyNode, "policy_node", args)

if __name__ == "__main__":
    sys.exit(main())
