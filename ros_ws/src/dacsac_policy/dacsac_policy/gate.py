"""The flight gate of policy_node, ROS-free: what decides whether a depth frame is flown, and with
which command. policy_node adapts topics to it; each rule here is tested without rclpy.

- :class:`StampPairs`: lockstep pairing of depth images and odometry by stamp (integer nanoseconds),
  whichever arrives first, a bounded number of each kept while unpaired.
- :class:`AnswerCache`: the command sent for each stamp, so that a republished observation is answered
  with the same action (a stochastic policy samples once per stamp); void when time goes back.
- :class:`Staleness`: realtime freshness of depth (stamp age on the node clock, arrival on the steady
  clock) and odometry (arrival on the steady clock), in seconds.
- :class:`CameraFit`: the crop of a camera's image to the field of view the actor was trained for
  (from camera_info: width, height, fx, fy, cx, cy in pixels), refusing a narrower camera, and the
  blind-frame rule (too many REP 118 invalid pixels, or none within range).
- :func:`clip_command`: forward speed (m/s) and yaw rate (rad/s) limited, non-finite refused.
- :func:`decide`: one frame to a command: the heading state from odometry and the goal (or a wait
  for the goal, or a refusal), the actor's action as its twist, the clip.

Every refusal is a reason string: policy_node publishes zero velocity and logs it.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np

from dacsac_policy.preprocess import (
    FovCrop,
    FovError,
    depth_quality,
    describe_camera,
    fov_crop,
    heading_state,
)

PENDING_LIMIT = 32  # unpaired depth images / odometry messages, and cached answers, kept
NS_PER_S = 1_000_000_000

D = TypeVar("D")
O = TypeVar("O")  # noqa: E741


class StampPairs(Generic[D, O]):
    """Depth frames and odometry paired by stamp (lockstep), in either order of arrival."""

    def __init__(self, limit: int = PENDING_LIMIT) -> None:
        self.limit = int(limit)
        self.depth: OrderedDict[int, D] = OrderedDict()
        self.odom: OrderedDict[int, O] = OrderedDict()

    def add_depth(self, key: int, frame: D) -> O | None:
        """The odometry of stamp ``key`` if it is there (the pair is complete), else None (kept)."""
        odom = self.odom.pop(key, None)
        if odom is None:
            self._keep(self.depth, key, frame)
        return odom

    def add_odom(self, key: int, odom: O) -> D | None:
        """The depth frame of stamp ``key`` if it is there, else None (the odometry is kept)."""
        frame = self.depth.pop(key, None)
        if frame is None:
            self._keep(self.odom, key, odom)
        return frame

    def _keep(self, table: OrderedDict, key: int, value: Any) -> None:
        table[key] = value
        while len(table) > self.limit:
            table.popitem(last=False)


class AnswerCache:
    """The (v, w) command sent for each observation stamp (ns), newest ``limit`` kept.

    ``void_on_rewind`` (lockstep): a stamp older than the newest answered one voids the cache first,
    as simulated time went back (a restarted simulator). Realtime frames may arrive out of order, so
    there an older stamp is only looked up."""

    def __init__(self, limit: int = PENDING_LIMIT, void_on_rewind: bool = True) -> None:
        self.limit = int(limit)
        self.void_on_rewind = bool(void_on_rewind)
        self._answers: OrderedDict[int, tuple[float, float]] = OrderedDict()

    def get(self, key: int) -> tuple[float, float] | None:
        """The command already sent for ``key``, or None."""
        if self.void_on_rewind and self._answers and key < next(reversed(self._answers)):
            self._answers.clear()
        return self._answers.get(key)

    def put(self, key: int, command: tuple[float, float]) -> None:
        self._answers[key] = command
        while len(self._answers) > self.limit:
            self._answers.popitem(last=False)


@dataclass
class Staleness:
    """Realtime freshness checks; times in seconds (steady clock), stamps in ns (node clock)."""

    depth_timeout_s: float = 0.5
    odom_timeout_s: float = 0.5
    last_depth_steady: float | None = None
    last_depth_stamp_ns: int | None = None
    last_odom_steady: float | None = None

    def note_depth(self, steady: float, stamp_ns: int) -> None:
        self.last_depth_steady, self.last_depth_stamp_ns = steady, int(stamp_ns)

    def note_odom(self, steady: float) -> None:
        self.last_odom_steady = steady

    def odom_stale(self, steady: float) -> bool:
        last = self.last_odom_steady
        return last is None or steady - last > self.odom_timeout_s

    def frame_refusal(self, now_ns: int, stamp_ns: int, steady: float) -> str | None:
        """Why a realtime frame stamped ``stamp_ns`` must not be flown now, or None."""
        age = (int(now_ns) - int(stamp_ns)) / NS_PER_S
        if age > self.depth_timeout_s:
            return f"depth image is {age:.3f} s old (> depth_timeout {self.depth_timeout_s} s)"
        if self.odom_stale(steady):
            return f"no odometry for more than odom_timeout {self.odom_timeout_s} s"
        return None

    def watchdog(self, now_ns: int, steady: float) -> tuple[str, str] | None:
        """(key, reason) while no fresh depth or odometry arrives, else None."""
        timeout = self.depth_timeout_s
        if self.last_depth_steady is None or steady - self.last_depth_steady > timeout or (
                (int(now_ns) - (self.last_depth_stamp_ns or 0)) / NS_PER_S > timeout):
            return "watchdog", f"no depth image for more than depth_timeout {timeout} s"
        if self.odom_stale(steady):
            return "watchdog_odom", f"no odometry for more than odom_timeout {self.odom_timeout_s} s"
        return None


def clip_command(v: float, w: float, max_speed: float, max_yaw_rate: float) -> tuple[float, float] | None:
    """(v, w) limited to |v| <= max_speed (m/s) and |w| <= max_yaw_rate (rad/s); None if not finite."""
    if not (math.isfinite(v) and math.isfinite(w)):
        return None
    return min(max(v, -max_speed), max_speed), min(max(w, -max_yaw_rate), max_yaw_rate)


@dataclass
class CameraFit:
    """The crop of a camera's image to the trained field of view, and the blind-frame rule."""

    tolerance_deg: float = 2.0
    info: tuple[int, int, float, float, float, float] | None = None  # w, h, fx, fy, cx, cy (px)
    crop: FovCrop | None = None
    error: str = ""  # why the camera was refused (narrower than training)
    last_quality: tuple[float, float] = field(default=(math.nan, math.nan))  # invalid, in-range shares

    def set_info(self, info: tuple[int, int, float, float, float, float]) -> bool:
        """A camera_info; True when it differs from the one before (the crop must be recomputed)."""
        changed = info != self.info
        self.info = info
        return changed

    def refresh(self, trained_fov_deg: tuple[float, float] | None,
                trained_camera: dict | None = None) -> None:
        """Recompute the crop for an actor trained on ``trained_fov_deg`` (h, v); None: no actor yet.
        ``trained_camera``: the payload's camera record (Policy.camera), named in a refusal. The same
        field of view (within tolerance) is used whole, a wider camera is cropped to it, a narrower one
        refused (``error`` names both cameras); the network input is resized from any resolution."""
        self.crop, self.error = None, ""
        if self.info is None or trained_fov_deg is None:
            return
        w, h, fx, fy, cx, cy = self.info
        try:
            self.crop = fov_crop(w, h, fx, fy, cx, cy, *trained_fov_deg, self.tolerance_deg)
        except FovError as exc:
            self.error = (f"{exc}. This camera: {w}x{h}, fx {fx:.1f} fy {fy:.1f} cx {cx:.1f} cy {cy:.1f} px; "
                          f"{describe_camera(trained_camera, trained_fov_deg)}")

    def fit(self, depth: np.ndarray, require_info: bool, max_range_m: float,
            max_invalid_fraction: float) -> tuple[np.ndarray | None, str, str]:
        """(the frame to fly, or None; the refusal's key; its reason)."""
        if self.error:
            return None, "fov", f"camera refused ({self.error})"
        info = self.info
        same_size = info is not None and (info[0], info[1]) == (depth.shape[1], depth.shape[0])
        if same_size and self.crop is not None:
            depth = self.crop.apply(depth)
        elif require_info:
            why = "no depth/camera_info yet" if info is None else (
                f"camera_info is {info[0]}x{info[1]} but the image {depth.shape[1]}x{depth.shape[0]}")
            return None, "camera_info", f"{why} (require_camera_info)"
        quality = depth_quality(depth, max_range_m)
        self.last_quality = (quality.invalid, quality.in_range)
        reason = quality.blind_reason(max_invalid_fraction)
        if reason is not None:
            return None, "blind", f"depth frame is blind: {reason}"
        return depth, "", ""

    def summary(self, trained_fov_deg: tuple[float, float]) -> str:
        """The camera and its crop against the trained field of view (h, v deg), for the log."""
        info, crop = self.info, self.crop
        if info is None or crop is None:
            return "no camera_info yet"
        return (f"camera {info[0]}x{info[1]}, {crop.camera_hfov_deg:.1f} x {crop.camera_vfov_deg:.1f} deg: "
                f"{self.describe()} span the trained {trained_fov_deg[0]:.1f} x {trained_fov_deg[1]:.1f} deg")

    def describe(self) -> str:
        """The crop, for diagnostics."""
        if self.crop is None:
            return "none"
        return (f"rows {self.crop.rows.start}:{self.crop.rows.stop} "
                f"cols {self.crop.cols.start}:{self.crop.cols.stop}")


@dataclass(frozen=True)
class Decision:
    """What to do with one frame: fly ``command`` (v m/s, w rad/s), refuse it (zero velocity; ``key``
    and ``reason`` for the log, ``error`` for its severity) or ``wait`` for the goal."""

    command: tuple[float, float] | None = None
    key: str = ""
    reason: str = ""
    error: bool = False
    wait: bool = False
    inference_s: float | None = None  # time spent in the network, when it ran
    score: float | None = None  # a classified actor's own output u (command is the table twist it names)


def decide(policy: Any, depth: np.ndarray, pose: tuple[float, float, float] | None,
           goal: tuple[float, float] | None, deterministic: bool, max_speed: float, max_yaw_rate: float,
           wait_for_goal: bool = False, last_command: tuple[float, float] = (0.0, 0.0)) -> Decision:
    """The command for a depth frame (metres) with the drone's ``pose`` (x, y m, yaw rad, odom frame)
    and the ``goal`` (x, y m). ``policy`` is a dacsac_policy.Policy or None (no weights yet).
    ``wait_for_goal`` (lockstep): with odometry but no goal yet, wait for the goal instead of refusing.
    ``last_command``: the (v m/s, yaw rate rad/s) last sent to the drone, part of the state of an actor
    whose encoder state_layout is heading_command (EncoderConfig), ignored by the others."""
    if policy is None:
        return Decision(key="no_weights",
                        reason="no policy weights yet (checkpoint parameter or policy/weights)")
    state = None
    if policy.config.encoder.state_dim:
        if wait_for_goal and pose is not None and goal is None:
            return Decision(wait=True, key="goal",
                            reason="no goal yet for the heading state; the answer waits for it")
        if pose is None or goal is None:
            missing = "odom" if pose is None else "goal"
            return Decision(key="state", reason=f"no {missing} yet for the heading state")
        state = heading_state(pose[0], pose[1], pose[2], *goal)
        if policy.config.encoder.state_has_command:
            state = (*state, float(last_command[0]), float(last_command[1]))
    t0 = time.perf_counter()
    try:
        action = policy.act(depth, state, deterministic=deterministic)
        v, w = policy.twist(action)  # a discrete index or classified score: the payload's table entry
    except Exception as exc:  # a failing network (or a bad table index) must not take the node down
        return Decision(key="inference", reason=f"inference failed ({exc})", error=True)
    took = time.perf_counter() - t0
    command = clip_command(v, w, max_speed, max_yaw_rate)
    if command is None:
        return Decision(key="nan", reason=f"network output is not finite ({v}, {w})", error=True,
                        inference_s=took)
    classified = getattr(policy, "classified", None) is not None
    score = float(np.asarray(action).reshape(-1)[0]) if classified else None
    return Decision(command=command, inference_s=took, score=score)
