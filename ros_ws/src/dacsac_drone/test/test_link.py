"""link: URL checks, the velocity + yaw-rate type mask and the encoded setpoint message."""

from __future__ import annotations

import pytest
from dacsac_drone.frames import VelocityCommand
from dacsac_drone.link import (
    DEFAULT_SETPOINT_FRAME,
    SETPOINT_FRAMES,
    TYPE_MASK_VELOCITY_YAW_RATE,
    MavlinkLink,
    validate_url,
)
from pymavlink import mavutil


def test_type_mask_uses_velocity_and_yaw_rate_only() -> None:
    assert TYPE_MASK_VELOCITY_YAW_RATE == 0x05C7 == 1479
    assert SETPOINT_FRAMES == {"body_offset_ned": 9, "body_ned": 8}
    assert SETPOINT_FRAMES[DEFAULT_SETPOINT_FRAME] == mavutil.mavlink.MAV_FRAME_BODY_NED


@pytest.mark.parametrize("url", ["udpin:0.0.0.0:14540", "udpout:127.0.0.1:14550", "tcp:127.0.0.1:5760",
                                 "/dev/ttyACM0", "/dev/serial/by-id/usb-Holybro_Pixhawk6C-if00"])
def test_good_urls(url: str) -> None:
    assert validate_url(url) is None


@pytest.mark.parametrize("url", ["", "udp://127.0.0.1:14540", "udpin:127.0.0.1", "udpin:127.0.0.1:70000",
                                 "serial0"])
def test_bad_urls(url: str) -> None:
    assert validate_url(url)


def test_setpoint_and_heartbeat_over_udp_loopback() -> None:
    """The bridge side listens (udpin); a peer on 127.0.0.1 speaks first and then hears the bridge."""
    link = MavlinkLink("udpin:127.0.0.1:0", 1, 191, 1, 1)
    port = link.conn.port.getsockname()[1]
    peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    try:
        mav = mavutil.mavlink
        peer.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, 0)
        heard = link.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        assert heard is not None and link.is_from_target(heard)
        link.send_velocity(VelocityCommand(1.0, -0.5, -0.25, -0.3), SETPOINT_FRAMES[DEFAULT_SETPOINT_FRAME])
        link.send_heartbeat()
        sp = peer.recv_match(type="SET_POSITION_TARGET_LOCAL_NED", blocking=True, timeout=2)
        hb = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
    finally:
        peer.close()
        link.close()
    assert sp is not None and hb is not None
    assert (sp.target_system, sp.target_component, sp.coordinate_frame, sp.type_mask) == (1, 1, 8, 1479)
    assert (sp.vx, sp.vy, sp.vz, sp.yaw_rate) == pytest.approx((1.0, -0.5, -0.25, -0.3), abs=1e-7)
    assert (sp.get_srcSystem(), sp.get_srcComponent()) == (1, 191)
    assert hb.type == mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID
