"""The mission layer, ROS-free: where the corridor is, when the flight has arrived, when to stop.

Frames (metres, radians):
  odom      the bridge's odometry frame (ENU, the autopilot's local origin), yaw counter-clockwise
            from East (x).
  corridor  set from the vehicle's pose when the bridge is first enabled: origin = the vehicle's
            position then, +x = its heading then, +y to its left, z up (same as odom). The goal, the
            safety zone and the mission's geofence are given in this frame, so one mission file fits
            any place and heading the drone is armed at.

States (MissionState; `reason` says why for aborted and paused):
  idle      not started (start() / reset()).
  waiting   started; the corridor frame follows the vehicle (a provisional goal for the policy) until
            the bridge reports enabled; after a pause (the bridge dropped to hold: a pilot took over,
            the link was lost) the frame stays where it was set.
  flying    the bridge forwards the policy's commands.
  arrived   the vehicle entered the safety zone: hold (and land with land_on_arrival).
  aborted   the goal is unreachable (the safety zone or goal outside the mission geofence), behind
            the start, the vehicle left the mission geofence, or the time limit passed: hold.
In arrived and aborted the mission keeps asking for hold whenever the bridge reports enabled. The
bridge's state comes from its reports (on_bridge); one older than bridge_timeout_s means not enabled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from uav_sim.model import SafetyZone


class MissionState(StrEnum):
    IDLE = "idle"
    WAITING = "waiting"
    FLYING = "flying"
    ARRIVED = "arrived"
    ABORTED = "aborted"


class Action(StrEnum):
    HOLD = "hold"  # ask the bridge for hold (enable false): zero velocity
    LAND = "land"  # ask the autopilot to land


# An x / y rectangle in the corridor frame (m): uav_sim's own safety-zone type, used for the fence too.
Box = SafetyZone


def overlaps(a: Box, b: Box) -> bool:
    return a.x_min <= b.x_max and b.x_min <= a.x_max and a.y_min <= b.y_max and b.y_min <= a.y_max


@dataclass(frozen=True)
class MissionConfig:
    """Goal point (the policy's heading target) and safety zone and geofence, corridor frame (m).
    Defaults fit uav_sim's Env1-3 seen from their start pose (goal 52.5 m ahead); time_limit_s 0 = none;
    a bridge report older than bridge_timeout_s counts as "not enabled" (a dead bridge enables nothing)."""

    goal_x: float = 52.5
    goal_y: float = 0.0
    zone: Box = field(default_factory=lambda: Box(52.0, 53.0, -5.0, 5.0))
    fence: Box = field(default_factory=lambda: Box(-2.0, 54.0, -5.5, 5.5))
    time_limit_s: float = 0.0
    land_on_arrival: bool = False
    bridge_timeout_s: float = 3.0

    def problem(self) -> str | None:
        """Why this mission cannot be flown, or None."""
        values = (self.goal_x, self.goal_y, *vars(self.zone).values(), *vars(self.fence).values())
        if not all(math.isfinite(v) for v in values):
            return "goal, zone and fence must be finite"
        if self.zone.x_min > self.zone.x_max or self.zone.y_min > self.zone.y_max:
            return "the safety zone is empty (min above max)"
        if self.goal_x <= 0.0 or self.zone.x_max <= 0.0:
            return f"goal behind the start (goal x {self.goal_x:g} m, zone up to {self.zone.x_max:g} m)"
        if not self.fence.contains(self.goal_x, self.goal_y) or not overlaps(self.fence, self.zone):
            return (f"goal unreachable: the goal ({self.goal_x:g}, {self.goal_y:g}) m or safety zone lies "
                    "outside the mission geofence")
        if not self.fence.contains(0.0, 0.0):
            return "the start lies outside the mission geofence"
        return None


@dataclass(frozen=True)
class CorridorFrame:
    """origin (m) and heading (rad, CCW from East) of the corridor frame in odom."""

    x: float
    y: float
    yaw: float

    def to_odom(self, cx: float, cy: float) -> tuple[float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * cx - s * cy, self.y + s * cx + c * cy

    def from_odom(self, x: float, y: float) -> tuple[float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.x, y - self.y
        return c * dx + s * dy, -s * dx + c * dy


class Mission:
    """Feed odometry (on_pose) and the bridge's state (on_bridge); update() says what to do now.
    Times are seconds on one monotonic clock of the caller."""

    def __init__(self, config: MissionConfig) -> None:
        self.config = config
        self.state = MissionState.IDLE
        self.reason = ""
        self.frame: CorridorFrame | None = None
        self.frame_fixed = False
        self.pose: tuple[float, float, float, float] | None = None  # odom x, y, z, yaw
        self._bridge: tuple[float, bool] | None = None  # (time, enabled) of the newest bridge report
        self.flight_started: float | None = None
        self.arrival_position: tuple[float, float] | None = None  # corridor frame

    @property
    def text(self) -> str:
        """mission/state: the state, with the reason after a colon where there is one."""
        return f"{self.state.value}: {self.reason}" if self.reason else self.state.value

    def start(self, now: float) -> None:
        """idle -> waiting, or aborted at once when the mission cannot be flown."""
        self.reset()
        problem = self.config.problem()
        if problem:
            self.state, self.reason = MissionState.ABORTED, problem
        else:
            self.state = MissionState.WAITING
            self._track()

    def reset(self) -> None:
        """Back to idle; the corridor frame is forgotten (a new round starts from a new pose)."""
        self.state, self.reason = MissionState.IDLE, ""
        self.frame, self.frame_fixed = None, False
        self.flight_started, self.arrival_position = None, None

    def on_pose(self, x: float, y: float, z: float, yaw: float) -> None:
        self.pose = (x, y, z, yaw)
        if self.state is MissionState.WAITING and not self.frame_fixed:
            self._track()

    def on_bridge(self, now: float, enabled: bool) -> None:
        self._bridge = (now, enabled)

    def bridge_enabled(self, now: float) -> bool:
        b = self._bridge
        return b is not None and b[1] and now - b[0] <= self.config.bridge_timeout_s

    def goal_odom(self) -> tuple[float, float] | None:
        """The goal point in odom (m), once the corridor frame is known."""
        return None if self.frame is None else self.frame.to_odom(self.config.goal_x, self.config.goal_y)

    def corridor_position(self) -> tuple[float, float] | None:
        if self.frame is None or self.pose is None:
            return None
        return self.frame.from_odom(self.pose[0], self.pose[1])

    def _track(self) -> None:
        if self.pose is not None:
            self.frame = CorridorFrame(self.pose[0], self.pose[1], self.pose[3])

    def update(self, now: float) -> list[Action]:
        """Advance the state machine; the actions to take now."""
        s, enabled = self.state, self.bridge_enabled(now)
        if s in (MissionState.ARRIVED, MissionState.ABORTED):
            return [Action.HOLD] if enabled else []
        if s is MissionState.WAITING and enabled and self.pose is not None:
            if not self.frame_fixed:
                self._track()
                self.frame_fixed = True
            if self.flight_started is None:
                self.flight_started = now
            self.state, self.reason = MissionState.FLYING, ""
        elif s is MissionState.FLYING and not enabled:
            fresh = self._bridge is not None and now - self._bridge[0] <= self.config.bridge_timeout_s
            why = "the bridge is in hold" if fresh else (
                f"no report from the bridge for {self.config.bridge_timeout_s:g} s")
            self.state, self.reason = MissionState.WAITING, f"paused: {why}"
            return []
        if self.state is not MissionState.FLYING:
            return []
        return self._judge(now)

    def _judge(self, now: float) -> list[Action]:
        cx, cy = self.corridor_position() or (0.0, 0.0)
        cfg = self.config
        if cfg.zone.contains(cx, cy):
            self.state, self.reason = MissionState.ARRIVED, ""
            self.arrival_position = (cx, cy)
            return [Action.HOLD, Action.LAND] if cfg.land_on_arrival else [Action.HOLD]
        if not cfg.fence.contains(cx, cy):
            self.state = MissionState.ABORTED
            self.reason = f"left the mission geofence at ({cx:.2f}, {cy:.2f}) m"
            return [Action.HOLD]
        started = self.flight_started
        if cfg.time_limit_s > 0 and started is not None and now - started > cfg.time_limit_s:
            self.state, self.reason = MissionState.ABORTED, f"time limit {cfg.time_limit_s:g} s"
            return [Action.HOLD]
        return []
