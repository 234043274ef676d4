"""The rules of the simulated vehicle's two personalities, PX4 and ArduPilot Copter, without I/O.

dacsac_drone.vehicle feeds decoded MAVLink in (setpoints, mode and arming requests) and calls
tick() every physics step; these classes decide what the autopilot would do and keep the mode,
the armed flag and the motion target (dacsac_drone.vehicle_dynamics). Where each rule comes from is
in docs/real_drone.md ("The simulated vehicle"). Frames and units: local NED, metres, m/s, rad/s,
seconds of one monotonic clock given by the caller.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from dacsac_drone.modes import (
    ARDUPILOT_EXTERNAL_MODE,
    ARDUPILOT_MODES,
    PX4_EXTERNAL_MODE,
    PX4_MODES,
    px4_custom_mode,
)
from dacsac_drone.vehicle_dynamics import (
    LandTarget,
    PositionTarget,
    Target,
    Vector3,
    VehicleState,
    VelocityTarget,
    body_to_ned,
)

MAV = mavutil.mavlink
FORCE_DISARM_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: disarm even in flight
_POS_BITS = (
    MAV.POSITION_TARGET_TYPEMASK_X_IGNORE
    | MAV.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | MAV.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_VEL_BITS = (
    MAV.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | MAV.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | MAV.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
STATUSTEXT_MAX = 50  # characters of one STATUSTEXT


@dataclass(frozen=True)
class Setpoint:
    """The fields of SET_POSITION_TARGET_LOCAL_NED the vehicle uses (m, m/s, rad/s in `frame`)."""

    frame: int
    type_mask: int
    position: Vector3
    velocity: Vector3
    yaw_rate: float

    @classmethod
    def from_msg(cls, msg: Any) -> Setpoint:
        return cls(
            int(msg.coordinate_frame),
            int(msg.type_mask),
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            msg.yaw_rate,
        )

    @property
    def uses_position(self) -> bool:
        return not self.type_mask & _POS_BITS

    @property
    def uses_velocity(self) -> bool:
        return not self.type_mask & _VEL_BITS

    @property
    def used_yaw_rate(self) -> float:
        return 0.0 if self.type_mask & MAV.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else self.yaw_rate

    def finite(self) -> bool:
        return all(math.isfinite(v) for v in (*self.position, *self.velocity, self.yaw_rate))


@dataclass(frozen=True)
class Px4Config:
    """offboard_loss_timeout_s: COM_OF_LOSS_T (s); offboard_loss_action: "hold" (AUTO.LOITER) or
    "land" (AUTO.LAND), COM_OBL_RC_ACT's choice; offboard_min_rate_hz: the setpoint rate PX4 needs
    before it lets OFFBOARD be entered."""

    offboard_loss_timeout_s: float = 1.0
    offboard_loss_action: str = "hold"
    offboard_min_rate_hz: float = 2.0


@dataclass(frozen=True)
class ArduPilotConfig:
    """guided_timeout_s: GUID_TIMEOUT, how long a GUIDED velocity setpoint is flown (s)."""

    guided_timeout_s: float = 3.0


class SimAutopilot:
    """What both personalities share: mode, arming, the motion target, events and STATUSTEXTs."""

    mav_autopilot: int = MAV.MAV_AUTOPILOT_GENERIC
    modes: tuple[str, ...] = ()
    external_mode = ""
    hold_modes: tuple[str, ...] = ()
    land_mode = ""

    def __init__(self, state: VehicleState, armed: bool, mode: str) -> None:
        if mode not in self.modes:
            raise ValueError(f"unknown mode {mode!r}; known: {', '.join(self.modes)}")
        self.state = state
        self.armed = armed
        self.mode = mode
        self.target: Target | None = None
        self.events: list[tuple[float, str]] = []
        self.texts: deque[tuple[int, str]] = deque(maxlen=32)  # (MAV_SEVERITY, text) to send
        self.setpoints_accepted = 0
        self.setpoints_dropped = 0
        self._enter_mode(0.0, mode, "start")

    # events ---------------------------------------------------------------------------------------
    def _event(self, now: float, what: str) -> None:
        self.events.append((now, what))

    def _say(self, severity: int, text: str) -> None:
        self.texts.append((severity, text[:STATUSTEXT_MAX]))

    def _hold_here(self) -> PositionTarget:
        return PositionTarget(self.state.position_tuple())

    def _enter_mode(self, now: float, mode: str, why: str) -> None:
        self.mode = mode
        if not self.armed:
            self.target = None
        elif mode == self.land_mode:
            self.target = LandTarget(self.state.position[0], self.state.position[1])
        else:
            self.target = self._hold_here()
        self._event(now, f"mode {mode} ({why})")

    # requests -------------------------------------------------------------------------------------
    def request_mode(self, now: float, mode: str | None) -> int:
        """A mode change (SET_MODE or MAV_CMD_DO_SET_MODE, or the pilot's switch) -> MAV_RESULT."""
        if mode is None or mode not in self.modes:
            self._event(now, f"mode request {mode} unsupported")
            return MAV.MAV_RESULT_UNSUPPORTED
        refusal = self._refuse_mode(now, mode)
        if refusal:
            self._say(MAV.MAV_SEVERITY_CRITICAL, refusal)
            self._event(now, f"mode {mode} refused: {refusal}")
            return MAV.MAV_RESULT_TEMPORARILY_REJECTED
        if mode != self.mode:
            self._enter_mode(now, mode, "request")
        return MAV.MAV_RESULT_ACCEPTED

    def _refuse_mode(self, now: float, mode: str) -> str | None:
        return None

    def reset(self, now: float, armed: bool, mode: str) -> None:
        """Start over (the simulator moved the vehicle): armed or not, in `mode`, holding here."""
        if mode not in self.modes:
            raise ValueError(f"unknown mode {mode!r}; known: {', '.join(self.modes)}")
        self.armed = armed
        self._enter_mode(now, mode, "reset")

    def request_arm(self, now: float, arm: bool, force: bool = False) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM -> MAV_RESULT. Disarming in the air needs `force`."""
        if arm == self.armed:
            return MAV.MAV_RESULT_ACCEPTED
        if not arm and not self.state.on_ground and not force:
            self._say(MAV.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return MAV.MAV_RESULT_DENIED
        self.armed = arm
        self.target = self._hold_here() if arm else None
        self._event(now, "armed" if arm else "disarmed")
        return MAV.MAV_RESULT_ACCEPTED

    def on_setpoint(self, now: float, sp: Setpoint) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED addressed to this vehicle; True when the autopilot took it."""
        raise NotImplementedError

    def tick(self, now: float) -> None:
        """Timeouts and failsafes, once per physics step."""
        if self.mode == self.land_mode and self.armed and self.state.on_ground:
            self.armed = False
            self.target = None
            self._say(MAV.MAV_SEVERITY_INFO, "Landing detected: disarmed")
            self._event(now, "landed and disarmed")

    # telemetry ------------------------------------------------------------------------------------
    def heartbeat(self) -> tuple[int, int, int]:
        """(base_mode, custom_mode, system_status) of this vehicle's HEARTBEAT."""
        raise NotImplementedError

    def mode_from_request(self, base_mode: int, custom_mode: int, custom_sub_mode: int) -> str | None:
        """The mode a SET_MODE (custom_sub_mode 0) or DO_SET_MODE (param1..3) asks for, or None."""
        raise NotImplementedError

    def _status(self) -> int:
        if not self.armed:
            return MAV.MAV_STATE_STANDBY
        return MAV.MAV_STATE_ACTIVE


class Px4Autopilot(SimAutopilot):
    """PX4: setpoints in frames 1 and 8 only; OFFBOARD needs a setpoint stream; offboard loss after
    COM_OF_LOSS_T switches to AUTO.LOITER (hold) or AUTO.LAND."""

    mav_autopilot = MAV.MAV_AUTOPILOT_PX4
    modes = tuple(PX4_MODES)
    external_mode = PX4_EXTERNAL_MODE
    land_mode = "AUTO.LAND"
    frames = (MAV.MAV_FRAME_LOCAL_NED, MAV.MAV_FRAME_BODY_NED)

    def __init__(
        self, state: VehicleState, armed: bool, mode: str = "POSCTL", config: Px4Config | None = None
    ) -> None:
        self.config = config or Px4Config()
        if self.config.offboard_loss_action not in ("hold", "land"):
            raise ValueError(
                f"offboard_loss_action must be hold or land, got {self.config.offboard_loss_action!r}"
            )
        self._signal_times: deque[float] = deque(maxlen=256)
        self._offboard_target: Target | None = None
        super().__init__(state, armed, mode)

    def offboard_signal_ok(self, now: float) -> bool:
        """A setpoint stream faster than offboard_min_rate_hz over the last second, and not lost."""
        recent = [t for t in self._signal_times if now - t <= 1.0]
        return (
            len(recent) > self.config.offboard_min_rate_hz
            and now - recent[-1] <= self.config.offboard_loss_timeout_s
        )

    def _refuse_mode(self, now: float, mode: str) -> str | None:
        if mode == self.external_mode and not self.offboard_signal_ok(now):
            return "Switching to Offboard denied: no setpoints"
        return None

    def _enter_mode(self, now: float, mode: str, why: str) -> None:
        super()._enter_mode(now, mode, why)
        if mode == self.external_mode and self.armed and self._offboard_target is not None:
            self.target = self._offboard_target

    def on_setpoint(self, now: float, sp: Setpoint) -> bool:
        if sp.frame not in self.frames:
            self.setpoints_dropped += 1
            self._say(
                MAV.MAV_SEVERITY_CRITICAL, f"SET_POSITION_TARGET_LOCAL_NED frame {sp.frame} unsupported"
            )
            return False
        target = self._target_of(sp)
        if target is None:
            self.setpoints_dropped += 1
            self._say(MAV.MAV_SEVERITY_CRITICAL, "SET_POSITION_TARGET_LOCAL_NED invalid")
            return False
        self.setpoints_accepted += 1
        self._signal_times.append(now)
        self._offboard_target = target
        if self.mode == self.external_mode and self.armed:
            self.target = target
        return True

    def _target_of(self, sp: Setpoint) -> Target | None:
        if not sp.finite():
            return None
        if sp.frame == MAV.MAV_FRAME_LOCAL_NED and sp.uses_position:
            return PositionTarget(sp.position)
        if not sp.uses_velocity:
            return None
        velocity = (
            sp.velocity if sp.frame == MAV.MAV_FRAME_LOCAL_NED else body_to_ned(sp.velocity, self.state.yaw)
        )
        return VelocityTarget(velocity, sp.used_yaw_rate, drifts=True)

    def tick(self, now: float) -> None:
        if (
            self.mode == self.external_mode
            and self._signal_times
            and now - self._signal_times[-1] > self.config.offboard_loss_timeout_s
        ):
            failsafe = "AUTO.LOITER" if self.config.offboard_loss_action == "hold" else self.land_mode
            self._say(MAV.MAV_SEVERITY_CRITICAL, f"Offboard signal lost: failsafe {failsafe}")
            self._enter_mode(now, failsafe, "offboard lost")
        super().tick(now)

    def heartbeat(self) -> tuple[int, int, int]:
        main, sub = PX4_MODES[self.mode]
        base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if main in (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD):
            base |= (
                MAV.MAV_MODE_FLAG_AUTO_ENABLED
                | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
                | MAV.MAV_MODE_FLAG_GUIDED_ENABLED
            )
        else:
            base |= MAV.MAV_MODE_FLAG_STABILIZE_ENABLED | MAV.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            base |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
        return base, px4_custom_mode(main, sub), self._status()

    def mode_from_request(self, base_mode: int, custom_mode: int, custom_sub_mode: int) -> str | None:
        if not base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        if custom_mode > 0xFF:  # SET_MODE carries the whole HEARTBEAT-style custom_mode
            custom_mode, custom_sub_mode = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        if custom_mode != mavutil.PX4_CUSTOM_MAIN_MODE_AUTO:
            custom_sub_mode = 0
        return next((n for n, pair in PX4_MODES.items() if pair == (custom_mode, custom_sub_mode)), None)


class ArduPilotAutopilot(SimAutopilot):
    """ArduPilot Copter: setpoints act only in GUIDED, frames 1, 7, 8, 9; a velocity setpoint is flown
    for GUID_TIMEOUT (3 s) and then the vehicle stops and holds position."""

    mav_autopilot = MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    modes = tuple(ARDUPILOT_MODES)
    external_mode = ARDUPILOT_EXTERNAL_MODE
    land_mode = "LAND"
    frames = (
        MAV.MAV_FRAME_LOCAL_NED,
        MAV.MAV_FRAME_LOCAL_OFFSET_NED,
        MAV.MAV_FRAME_BODY_NED,
        MAV.MAV_FRAME_BODY_OFFSET_NED,
    )
    _guided_flag_modes = ("GUIDED", "LOITER", "RTL", "POSHOLD", "BRAKE")

    def __init__(
        self, state: VehicleState, armed: bool, mode: str = "LOITER", config: ArduPilotConfig | None = None
    ) -> None:
        self.config = config or ArduPilotConfig()
        self._velocity_t: float | None = None
        super().__init__(state, armed, mode)

    def on_setpoint(self, now: float, sp: Setpoint) -> bool:
        if self.mode != self.external_mode or not self.armed:
            self.setpoints_dropped += 1
            return False
        target = self._target_of(sp) if sp.frame in self.frames and sp.finite() else None
        if target is None:  # ArduPilot stops the vehicle on a setpoint it cannot use
            self.setpoints_dropped += 1
            self.target = self._hold_here()
            self._velocity_t = None
            return False
        self.setpoints_accepted += 1
        self.target = target
        self._velocity_t = now if isinstance(target, VelocityTarget) else None
        return True

    def _target_of(self, sp: Setpoint) -> Target | None:
        body = sp.frame in (MAV.MAV_FRAME_BODY_NED, MAV.MAV_FRAME_BODY_OFFSET_NED)
        if sp.uses_position:
            offset = body_to_ned(sp.position, self.state.yaw) if body else sp.position
            if sp.frame == MAV.MAV_FRAME_LOCAL_NED:
                return PositionTarget(offset)
            here = self.state.position_tuple()
            return PositionTarget((here[0] + offset[0], here[1] + offset[1], here[2] + offset[2]))
        if sp.uses_velocity:
            velocity = body_to_ned(sp.velocity, self.state.yaw) if body else sp.velocity
            return VelocityTarget(velocity, sp.used_yaw_rate, drifts=False)
        return None

    def tick(self, now: float) -> None:
        if (
            self._velocity_t is not None
            and self.mode == self.external_mode
            and now - self._velocity_t > self.config.guided_timeout_s
        ):
            self._velocity_t = None
            self.target = self._hold_here()
            self._event(now, "guided velocity timeout: stop")
        super().tick(now)

    def _enter_mode(self, now: float, mode: str, why: str) -> None:
        self._velocity_t = None
        super()._enter_mode(now, mode, why)

    def heartbeat(self) -> tuple[int, int, int]:
        base = (
            MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
            | MAV.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if self.mode in self._guided_flag_modes:
            base |= MAV.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
        return base, ARDUPILOT_MODES[self.mode], self._status()

    def mode_from_request(self, base_mode: int, custom_mode: int, custom_sub_mode: int) -> str | None:
        if not base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return next((n for n, number in ARDUPILOT_MODES.items() if number == custom_mode), None)
