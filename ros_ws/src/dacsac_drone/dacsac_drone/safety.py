"""The bridge's safety chain, ROS-free: hold/enable state, the vehicle's own mode and arming state,
emergency stop, link and odometry freshness, stale commands, the enable ramp, speed limits, geofence
and altitude floor, and when to stop streaming so the autopilot's failsafe takes over.

All velocities here are body FLU (base_link, REP 103) in m/s and rad/s; positions are odom ENU in
metres; times are seconds on one monotonic clock supplied by the caller (the node passes
time.monotonic()), so every rule is testable without sleeping.

States (Mode):
  HOLD            the start state; only zero-velocity setpoints leave the bridge.
  ENABLED         commands are forwarded after the ramp, limits, geofence and staleness checks.
  EMERGENCY_STOP  zero velocity while the emergency stop is engaged; releasing it returns to HOLD,
                  never to ENABLED: motion needs a fresh enable.
Enabling is refused during an emergency stop, without a live autopilot link, unless the vehicle
(its HEARTBEAT) is armed and in the mode that takes external setpoints (PX4 OFFBOARD, ArduPilot
GUIDED), without fresh odometry (the geofence could not be checked) and below the altitude floor.
ENABLED drops to HOLD, for good until the next enable, when the link is lost, when the vehicle's
mode or armed state changes in any way (a pilot taking over and switching back needs a new enable),
and when no live command came for cmd_timeout_s. A live command is a finite one that is not exactly
zero on every axis: exact zeros are what policy_node publishes when its camera or odometry is stale.
After an enable the command is scaled from 0 to full over enable_ramp_s. Below the altitude floor
(geofence z_min) nothing moves. Without a live command for cmd_timeout_s + stop_stream_after_s the
bridge stops streaming setpoints (streaming() is False) so that the autopilot's own offboard-loss
failsafe takes over (docs/real_drone.md, Safety chain, says why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from dacsac_drone.frames import ZERO_COMMAND, Vector3, VelocityCommand
from dacsac_drone.modes import VehicleStatus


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
    enable_ramp_s: float = 2.0
    stop_stream_after_s: float = 2.0

    def validate(self) -> str | None:
        for name in ("cmd_timeout_s", "link_timeout_s", "odom_timeout_s"):
            if not getattr(self, name) > 0.0:
                return f"{name} must be > 0"
        for name in ("max_horizontal_speed", "max_vertical_speed", "max_yaw_rate", "enable_ramp_s",
                     "stop_stream_after_s"):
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


def _is_live(cmd: VelocityCommand) -> bool:
    return cmd.is_finite() and not cmd.is_zero()


class SafetyGate:
    """The state machine between cmd_vel and the autopilot; feed it events, ask update() each tick."""

    def __init__(self, config: SafetyConfig, now: float = 0.0) -> None:
        """`now`: the start, which counts as a live command for the stream-stop rule."""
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
        self._live_cmd_t: float | None = None
        self._start_t = now
        self._enable_t = 0.0
        self.vehicle: VehicleStatus | None = None
        self._enabled_vehicle: VehicleStatus | None = None

    # events -------------------------------------------------------------------------------------
    def on_heartbeat(self, now: float, status: VehicleStatus | None = None) -> None:
        """An autopilot HEARTBEAT; `status` is what it says (armed, mode). Any change of the mode or
        the armed flag while ENABLED drops to HOLD."""
        self._heartbeat_t = now
        if status is None:
            return
        self.vehicle = status
        if self.mode is Mode.ENABLED and not status.same_state(self._enabled_vehicle):
            before = self._enabled_vehicle
            if not status.armed:
                why = "vehicle disarmed"
            else:
                why = f"vehicle mode {status.mode}" + (f" (was {before.mode})" if before else "")
            self._hold(f"{why}: hold until enabled")

    def on_odometry(self, now: float, position: Vector3, yaw: float) -> None:
        """Vehicle position in odom ENU (m) and heading (rad, CCW from +x)."""
        self._odom_t, self._position, self._yaw = now, position, yaw

    def on_command(self, now: float, cmd: VelocityCommand) -> bool:
        """A body FLU command arrived; a non-finite one is replaced by zero. Returns acceptance."""
        ok = cmd.is_finite()
        self._cmd, self._cmd_t = (cmd if ok else ZERO_COMMAND), now
        if _is_live(cmd):
            self._live_cmd_t = now
        return ok

    def set_emergency_stop(self, engaged: bool) -> None:
        if engaged and not self.estop:
            self.mode, self.last_event = Mode.EMERGENCY_STOP, "emergency stop engaged"
        elif not engaged and self.estop:
            self.mode, self.last_event = Mode.HOLD, "emergency stop released: hold until enabled"
        self.estop = engaged

    def _hold(self, event: str) -> None:
        self.mode, self.last_event = Mode.HOLD, event

    def request_enable(self, now: float, enable: bool) -> tuple[bool, str]:
        """The enable service: (accepted, message)."""
        if not enable:
            if self.mode is Mode.ENABLED:
                self.mode = Mode.HOLD
            self.last_event = "disabled by request: hold"
            return True, self.last_event
        refusal = self._enable_refusal(now)
        if refusal:
            return False, f"refused: {refusal}"
        self.mode, self.last_event = Mode.ENABLED, "enabled"
        self._enable_t, self._enabled_vehicle = now, self.vehicle
        return True, "enabled"

    def _enable_refusal(self, now: float) -> str | None:
        vehicle = self.vehicle
        if self.estop:
            return "emergency stop engaged"
        if not self.link_alive(now):
            return "no autopilot heartbeat"
        if vehicle is None:
            return "the autopilot's heartbeat carries no mode"
        if not vehicle.armed:
            return f"vehicle disarmed ({vehicle.autopilot} {vehicle.mode}); arm and take off first"
        if not vehicle.external_control:
            wanted = {"px4": "OFFBOARD", "ardupilot": "GUIDED"}.get(vehicle.autopilot, "OFFBOARD / GUIDED")
            return f"vehicle in {vehicle.mode}, not {wanted}: switch the mode first, then enable"
        if not self.odometry_fresh(now):
            return "no fresh odometry (geofence cannot be checked)"
        if self.below_floor():
            return (f"below the altitude floor ({self._position[2]:.2f} m < "
                    f"{self.config.geofence.z_min:.2f} m)")
        return None

    # queries ------------------------------------------------------------------------------------
    def link_alive(self, now: float) -> bool:
        return self._heartbeat_t is not None and now - self._heartbeat_t <= self.config.link_timeout_s

    def odometry_fresh(self, now: float) -> bool:
        return self._odom_t is not None and now - self._odom_t <= self.config.odom_timeout_s

    def below_floor(self) -> bool:
        return self._position[2] < self.config.geofence.z_min

    def ages(self, now: float) -> dict[str, float | None]:
        """Seconds since the last heartbeat, odometry, command and live command (None: never)."""
        return {name: (None if t is None else now - t) for name, t in
                (("link", self._heartbeat_t), ("odom", self._odom_t), ("cmd", self._cmd_t),
                 ("live_cmd", self._live_cmd_t))}

    def inside_fence(self) -> bool:
        return self._odom_t is not None and self.config.geofence.contains(self._position)

    def _last_live(self) -> float:
        """When the command was last live; the start and the last enable count as live,
        so a starting bridge streams and an enable gets cmd_timeout_s to see a command."""
        candidates = [self._start_t, self._enable_t if self.mode is Mode.ENABLED else self._start_t]
        if self._live_cmd_t is not None:
            candidates.append(self._live_cmd_t)
        return max(candidates)

    def streaming(self, now: float) -> bool:
        """False once no live command came for cmd_timeout_s + stop_stream_after_s: then the bridge
        sends no setpoints and the autopilot's offboard-loss failsafe takes over."""
        quiet = now - self._last_live()
        return quiet <= self.config.cmd_timeout_s + self.config.stop_stream_after_s

    def ramp(self, now: float) -> float:
        """0..1: the share of the command passed on, rising linearly over enable_ramp_s after enable."""
        if self.config.enable_ramp_s <= 0.0:
            return 1.0
        return max(0.0, min(1.0, (now - self._enable_t) / self.config.enable_ramp_s))

    def refresh(self, now: float) -> None:
        """The transitions time alone makes: ENABLED -> HOLD on link loss or a stale command."""
        if self.mode is not Mode.ENABLED:
            return
        if not self.link_alive(now):
            self._hold("autopilot heartbeat lost: hold until enabled")
        elif now - self._last_live() > self.config.cmd_timeout_s:
            self._hold(f"no live cmd_vel for {self.config.cmd_timeout_s:g} s: hold until enabled")

    def update(self, now: float) -> Decision:
        """The command to send at `now`, after every rule (refresh() first)."""
        self.refresh(now)
        if self.mode is Mode.EMERGENCY_STOP:
            return Decision(ZERO_COMMAND, "emergency_stop")
        if self.mode is Mode.HOLD:
            return Decision(ZERO_COMMAND, "hold")
        if not self.odometry_fresh(now):
            return Decision(ZERO_COMMAND, "stale_odometry")
        if self.below_floor():
            return Decision(ZERO_COMMAND, "below_altitude_floor")
        if self._cmd_t is None or now - self._cmd_t > self.config.cmd_timeout_s:
            return Decision(ZERO_COMMAND, "stale_command")
        cmd, cut = apply_geofence(clamp_command(self._cmd, self.config), self._position, self._yaw,
                                  self.config.geofence)
        k = self.ramp(now)
        if k < 1.0:
            cmd = VelocityCommand(cmd.vx * k, cmd.vy * k, cmd.vz * k, cmd.yaw_rate * k)
        return Decision(cmd, "forwarding", cut)
