"""The bridge's safety chain, ROS-free: hold/enable state, emergency stop, link and odometry
freshness, stale commands, speed limits, geofence and altitude limits.

All velocities here are body FLU (base_link, REP 103) in m/s and rad/s; positions are odom ENU in
metres; times are seconds on one monotonic clock supplied by the caller (the node passes
time.monotonic()), so every rule is testable without sleeping.

States (Mode):
  HOLD            the start state; only zero-velocity setpoints leave the bridge.
  ENABLED         commands are forwarded after limits, geofence and staleness checks.
  EMERGENCY_STOP  zero velocity while the emergency stop is engaged; releasing it returns to HOLD,
                  never to ENABLED: motion needs a fresh enable.
Enabling is refused during an emergency stop, without a live autopilot link or without fresh
odometry (the geofence could not be checked). Losing the link while ENABLED drops to HOLD.
A command older than cmd_timeout_s gives zero velocity (hover) but keeps ENABLED, so a publisher
that resumes resumes motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from dacsac_drone.frames import ZERO_COMMAND, Vector3, VelocityCommand


class Mode(StrEnum):
    HOLD = "hold"
    ENABLED = "enabled"
    EMERGENCY_STOP = "emergency_stop"


@dataclass(frozen=True)
class Geofence:
    """An axis-aligned box in odom ENU (m): the corridor x in [x_min, x_max], y in [y_min, y_max],
    altitude z in [z_min, z_max]. A velocity component that would carry the vehicle across a face
    within horizon_s seconds (position + v * horizon_s outside) is zeroed; motion back inside is
    always allowed."""

    x_min: float = -2.0
    x_max: float = 30.0
    y_min: float = -5.0
    y_max: float = 5.0
    z_min: float = 0.3
    z_max: float = 3.0
    horizon_s: float = 1.0

    def validate(self) -> str | None:
        for axis in ("x", "y", "z"):
            lo, hi = getattr(self, f"{axis}_min"), getattr(self, f"{axis}_max")
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                return f"geofence {axis}: min ({lo}) must be below max ({hi})"
        if not (math.isfinite(self.horizon_s) and self.horizon_s >= 0.0):
            return f"geofence horizon must be >= 0 s, got {self.horizon_s}"
        return None

    def contains(self, p: Vector3) -> bool:
        return (self.x_min <= p[0] <= self.x_max and self.y_min <= p[1] <= self.y_max
                and self.z_min <= p[2] <= self.z_max)


@dataclass(frozen=True)
class SafetyConfig:
    """Limits and timeouts of the safety chain (seconds, m/s, rad/s)."""

    geofence: Geofence = field(default_factory=Geofence)
    cmd_timeout_s: float = 0.5
    link_timeout_s: float = 3.0
    odom_timeout_s: float = 0.5
    max_horizontal_speed: float = 2.0
    max_vertical_speed: float = 1.0
    max_yaw_rate: float = 1.0471975511965976

    def validate(self) -> str | None:
        for name in ("cmd_timeout_s", "link_timeout_s", "odom_timeout_s"):
            if not getattr(self, name) > 0.0:
                return f"{name} must be > 0"
        for name in ("max_horizontal_speed", "max_vertical_speed", "max_yaw_rate"):
            if not getattr(self, name) >= 0.0:
                return f"{name} must be >= 0"
        return self.geofence.validate()


@dataclass(frozen=True)
class Decision:
    """What to send now: a body FLU command, why, and which fence faces cut it (e.g. "x+", "z-")."""

    command: VelocityCommand
    reason: str
    fenced: tuple[str, ...] = ()

    @property
    def forwarding(self) -> bool:
        return self.reason == "forwarding"


def clamp_command(cmd: VelocityCommand, config: SafetyConfig) -> VelocityCommand:
    """Scale the horizontal speed down to max_horizontal_speed, clip vz and the yaw rate."""
    vx, vy = cmd.vx, cmd.vy
    speed = math.hypot(vx, vy)
    if speed > config.max_horizontal_speed:
        scale = config.max_horizontal_speed / speed
        vx, vy = vx * scale, vy * scale
    vz = max(-config.max_vertical_speed, min(config.max_vertical_speed, cmd.vz))
    wz = max(-config.max_yaw_rate, min(config.max_yaw_rate, cmd.yaw_rate))
    return VelocityCommand(vx, vy, vz, wz)


def apply_geofence(cmd: VelocityCommand, position: Vector3, yaw: float,
                   fence: Geofence) -> tuple[VelocityCommand, tuple[str, ...]]:
    """Zero each odom axis of a body FLU command that would leave the fence within the horizon.

    The body command is turned into odom ENU with the heading `yaw` (rad, CCW from +x; the body
    frame is heading-aligned, as MAVLink's BODY_*_NED velocity frames are), checked axis by axis,
    and turned back. Returns the command (unchanged when nothing was cut) and the faces that cut it.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    world = [cmd.vx * c - cmd.vy * s, cmd.vx * s + cmd.vy * c, cmd.vz]
    bounds = ((fence.x_min, fence.x_max), (fence.y_min, fence.y_max), (fence.z_min, fence.z_max))
    cut: list[str] = []
    for i, (axis, (lo, hi)) in enumerate(zip("xyz", bounds, strict=True)):
        ahead = position[i] + world[i] * fence.horizon_s
        if world[i] > 0.0 and ahead > hi:
            world[i] = 0.0
            cut.append(axis + "+")
        elif world[i] < 0.0 and ahead < lo:
            world[i] = 0.0
            cut.append(axis + "-")
    if not cut:
        return cmd, ()
    ve, vn = world[0], world[1]
    return VelocityCommand(ve * c + vn * s, -ve * s + vn * c, world[2], cmd.yaw_rate), tuple(cut)


class SafetyGate:
    """The state machine between cmd_vel and the autopilot; feed it events, ask update() each tick."""

    def __init__(self, config: SafetyConfig) -> None:
        error = config.validate()
        if error:
            raise ValueError(error)
        self.config = config
        self.mode = Mode.HOLD
        self.estop = False
        self.last_event = "started in hold"
        self._heartbeat_t: float | None = None
        self._odom_t: float | None = None
        self._position: Vector3 = (0.0, 0.0, 0.0)
        self._yaw = 0.0
        self._cmd: VelocityCommand = ZERO_COMMAND
        self._cmd_t: float | None = None

    # events -------------------------------------------------------------------------------------
    def on_heartbeat(self, now: float) -> None:
        self._heartbeat_t = now

    def on_odometry(self, now: float, position: Vector3, yaw: float) -> None:
        """Vehicle position in odom ENU (m) and heading (rad, CCW from +x)."""
        self._odom_t, self._position, self._yaw = now, position, yaw

    def on_command(self, now: float, cmd: VelocityCommand) -> bool:
        """A body FLU command arrived; a non-finite one is replaced by zero. Returns acceptance."""
        ok = cmd.is_finite()
        self._cmd, self._cmd_t = (cmd if ok else ZERO_COMMAND), now
        return ok

    def set_emergency_stop(self, engaged: bool) -> None:
        if engaged and not self.estop:
            self.mode, self.last_event = Mode.EMERGENCY_STOP, "emergency stop engaged"
        elif not engaged and self.estop:
            self.mode, self.last_event = Mode.HOLD, "emergency stop released: hold until enabled"
        self.estop = engaged

    def request_enable(self, now: float, enable: bool) -> tuple[bool, str]:
        """The enable service: (accepted, message)."""
        if not enable:
            if self.mode is Mode.ENABLED:
                self.mode = Mode.HOLD
            self.last_event = "disabled by request: hold"
            return True, self.last_event
        if self.estop:
            return False, "refused: emergency stop engaged"
        if not self.link_alive(now):
            return False, "refused: no autopilot heartbeat"
        if not self.odometry_fresh(now):
            return False, "refused: no fresh odometry (geofence cannot be checked)"
        self.mode, self.last_event = Mode.ENABLED, "enabled"
        return True, "enabled"

    # queries ------------------------------------------------------------------------------------
    def link_alive(self, now: float) -> bool:
        return self._heartbeat_t is not None and now - self._heartbeat_t <= self.config.link_timeout_s

    def odometry_fresh(self, now: float) -> bool:
        return self._odom_t is not None and now - self._odom_t <= self.config.odom_timeout_s

    def ages(self, now: float) -> dict[str, float | None]:
        """Seconds since the last heartbeat, odometry and command (None: never)."""
        return {name: (None if t is None else now - t) for name, t in
                (("link", self._heartbeat_t), ("odom", self._odom_t), ("cmd", self._cmd_t))}

    def inside_fence(self) -> bool:
        return self._odom_t is not None and self.config.geofence.contains(self._position)

    def update(self, now: float) -> Decision:
        """The command to send at `now`, after every rule; drops to HOLD when the link is lost."""
        if self.mode is Mode.ENABLED and not self.link_alive(now):
            self.mode, self.last_event = Mode.HOLD, "autopilot heartbeat lost: hold until enabled"
        if self.mode is Mode.EMERGENCY_STOP:
            return Decision(ZERO_COMMAND, "emergency_stop")
        if self.mode is Mode.HOLD:
            return Decision(ZERO_COMMAND, "hold")
        if not self.odometry_fresh(now):
            return Decision(ZERO_COMMAND, "stale_odometry")
        if self._cmd_t is None or now - self._cmd_t > self.config.cmd_timeout_s:
            return Decision(ZERO_COMMAND, "stale_command")
        cmd, cut = apply_geofence(clamp_command(self._cmd, self.config), self._position, self._yaw,
                                  self.config.geofence)
        return Decision(cmd, "forwarding", cut)
