"""Flight modes as HEARTBEAT carries them, for PX4 and ArduPilot Copter, without ROS.

HEARTBEAT.base_mode holds MAV_MODE_FLAG bits (SAFETY_ARMED = armed, CUSTOM_MODE_ENABLED = the
autopilot's own mode is in custom_mode); custom_mode is autopilot-specific:

  PX4        custom_mode = main_mode << 16 | sub_mode << 24 (PX4's px4_custom_mode.h, the union of
             a reserved uint16, main_mode and sub_mode; the constants are pymavlink's
             mavutil.PX4_CUSTOM_MAIN_MODE_* / PX4_CUSTOM_SUB_MODE_*). OFFBOARD is main mode 6.
  ArduPilot  custom_mode = the Copter mode number (pymavlink's mavutil.mode_mapping_acm):
             GUIDED is 4.

The bridge forwards the policy's speed only in the mode where an external computer commands the
vehicle: OFFBOARD on PX4, GUIDED on ArduPilot Copter (`external_control`).
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink import mavutil

MAV = mavutil.mavlink
PX4 = "px4"
ARDUPILOT = "ardupilot"

# PX4 modes the simulated vehicle models: name -> (main_mode, sub_mode)
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL, 0),
    "ALTCTL": (mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, 0),
    "POSCTL": (mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, 0),
    "OFFBOARD": (mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD, 0),
    "AUTO.LOITER": (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER),
    "AUTO.LAND": (mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND),
}
PX4_EXTERNAL_MODE = "OFFBOARD"

# ArduPilot Copter modes the simulated vehicle models: name -> mode number
ARDUPILOT_MODES: dict[str, int] = {
    name: number
    for number, name in mavutil.mode_mapping_acm.items()
    if name in ("STABILIZE", "ALT_HOLD", "GUIDED", "LOITER", "LAND", "POSHOLD", "BRAKE", "RTL")
}
ARDUPILOT_EXTERNAL_MODE = "GUIDED"


def px4_custom_mode(main_mode: int, sub_mode: int) -> int:
    """PX4 (main, sub) -> HEARTBEAT.custom_mode."""
    return (main_mode & 0xFF) << 16 | (sub_mode & 0xFF) << 24


def px4_mode_name(custom_mode: int) -> str:
    """HEARTBEAT.custom_mode of PX4 -> a name of PX4_MODES, else "PX4(main,sub)"."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main != mavutil.PX4_CUSTOM_MAIN_MODE_AUTO:
        sub = 0  # only AUTO has sub modes (PX4 leaves 0 there; tolerate anything)
    for name, pair in PX4_MODES.items():
        if pair == (main, sub):
            return name
    return f"PX4({main},{sub})"


def ardupilot_mode_name(custom_mode: int) -> str:
    """HEARTBEAT.custom_mode of ArduPilot Copter -> its mode name, else "MODE(n)"."""
    return mavutil.mode_mapping_acm.get(custom_mode, f"MODE({custom_mode})")


@dataclass(frozen=True)
class VehicleStatus:
    """What one autopilot HEARTBEAT says: which autopilot, armed, the mode's name, and whether that
    mode takes setpoints from an external computer (PX4 OFFBOARD, ArduPilot GUIDED)."""

    autopilot: str
    armed: bool
    mode: str
    external_control: bool
    custom_mode: int

    def same_state(self, other: VehicleStatus | None) -> bool:
        return other is not None and (self.autopilot, self.armed, self.custom_mode) == (
            other.autopilot,
            other.armed,
            other.custom_mode,
        )


def status_from_heartbeat(autopilot: int, base_mode: int, custom_mode: int) -> VehicleStatus:
    """HEARTBEAT fields -> VehicleStatus. An autopilot other than PX4 / ArduPilot, or a heartbeat
    without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, never counts as external control."""
    armed = bool(base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
    custom = bool(base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    if autopilot == MAV.MAV_AUTOPILOT_PX4:
        name = px4_mode_name(custom_mode) if custom else "PX4(no custom mode)"
        return VehicleStatus(PX4, armed, name, custom and name == PX4_EXTERNAL_MODE, custom_mode)
    if autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA:
        name = ardupilot_mode_name(custom_mode) if custom else "ArduPilot(no custom mode)"
        return VehicleStatus(ARDUPILOT, armed, name, custom and name == ARDUPILOT_EXTERNAL_MODE, custom_mode)
    return VehicleStatus(f"autopilot {autopilot}", armed, f"custom {custom_mode}", False, custom_mode)
