"""modes: HEARTBEAT mode encoding checked against pymavlink's own decoders."""

from __future__ import annotations

import pytest
from dacsac_drone.modes import (
    ARDUPILOT_MODES,
    PX4_MODES,
    px4_custom_mode,
    px4_mode_name,
    status_from_heartbeat,
)
from pymavlink import mavutil

MAV = mavutil.mavlink
ARMED_CUSTOM = MAV.MAV_MODE_FLAG_SAFETY_ARMED | MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PYMAVLINK_PX4_NAME = {"AUTO.LOITER": "LOITER", "AUTO.LAND": "LAND"}


@pytest.mark.parametrize("name", sorted(PX4_MODES))
def test_px4_custom_mode_round_trips_through_pymavlink(name: str) -> None:
    custom = px4_custom_mode(*PX4_MODES[name])
    assert mavutil.interpret_px4_mode(0, custom) == PYMAVLINK_PX4_NAME.get(name, name)
    assert px4_mode_name(custom) == name


def test_px4_offboard_is_main_mode_6_in_bits_16_to_23() -> None:
    assert px4_custom_mode(*PX4_MODES["OFFBOARD"]) == 6 << 16
    assert px4_custom_mode(*PX4_MODES["AUTO.LOITER"]) == 4 << 16 | 3 << 24


def test_status_from_heartbeat() -> None:
    px4 = status_from_heartbeat(MAV.MAV_AUTOPILOT_PX4, ARMED_CUSTOM, 6 << 16)
    assert (px4.autopilot, px4.armed, px4.mode, px4.external_control) == ("px4", True, "OFFBOARD", True)
    posctl = status_from_heartbeat(MAV.MAV_AUTOPILOT_PX4, ARMED_CUSTOM, 3 << 16)
    assert (posctl.mode, posctl.external_control) == ("POSCTL", False)
    assert not posctl.same_state(px4) and px4.same_state(
        status_from_heartbeat(MAV.MAV_AUTOPILOT_PX4, ARMED_CUSTOM, 6 << 16)
    )
    disarmed = status_from_heartbeat(MAV.MAV_AUTOPILOT_PX4, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6 << 16)
    assert not disarmed.armed and disarmed.external_control and not disarmed.same_state(px4)
    guided = status_from_heartbeat(MAV.MAV_AUTOPILOT_ARDUPILOTMEGA, ARMED_CUSTOM, 4)
    assert (guided.autopilot, guided.mode, guided.external_control) == ("ardupilot", "GUIDED", True)
    assert ARDUPILOT_MODES["GUIDED"] == 4 and ARDUPILOT_MODES["LOITER"] == 5
    loiter = status_from_heartbeat(MAV.MAV_AUTOPILOT_ARDUPILOTMEGA, ARMED_CUSTOM, 5)
    assert (loiter.mode, loiter.external_control) == ("LOITER", False)
    # without CUSTOM_MODE_ENABLED custom_mode means nothing; an unknown autopilot never commands
    assert not status_from_heartbeat(
        MAV.MAV_AUTOPILOT_PX4, MAV.MAV_MODE_FLAG_SAFETY_ARMED, 6 << 16
    ).external_control
    assert not status_from_heartbeat(MAV.MAV_AUTOPILOT_GENERIC, ARMED_CUSTOM, 4).external_control
