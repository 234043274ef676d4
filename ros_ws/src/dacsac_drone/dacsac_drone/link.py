"""MAVLink specifics the bridge needs, without ROS: connection URLs, the setpoint frame and type mask,
and a small wrapper around a pymavlink connection (send setpoints and heartbeats, drain messages).

Setpoints go out as SET_POSITION_TARGET_LOCAL_NED with velocity and yaw rate only, by default in
MAV_FRAME_BODY_NED (8): the one body frame both autopilots take. PX4 accepts only MAV_FRAME_LOCAL_NED
(1) and MAV_FRAME_BODY_NED (8) and drops any other frame; ArduPilot Copter accepts 1, 7, 8 and 9.
MAV_FRAME_BODY_OFFSET_NED (9) stays selectable for ArduPilot only (docs/real_drone.md, Frames).
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from typing import Any

from pymavlink import mavutil

from dacsac_drone.frames import VelocityCommand

MAV = mavutil.mavlink
SETPOINT_FRAMES: dict[str, int] = {
    "body_ned": MAV.MAV_FRAME_BODY_NED,                # PX4 and ArduPilot
    "body_offset_ned": MAV.MAV_FRAME_BODY_OFFSET_NED,  # ArduPilot only: PX4 drops it
}
DEFAULT_SETPOINT_FRAME = "body_ned"
# Ignore position, acceleration and yaw: only vx, vy, vz and yaw_rate are used (= 0x05C7 = 1479).
TYPE_MASK_VELOCITY_YAW_RATE = (
    MAV.POSITION_TARGET_TYPEMASK_X_IGNORE | MAV.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | MAV.POSITION_TARGET_TYPEMASK_Z_IGNORE | MAV.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | MAV.POSITION_TARGET_TYPEMASK_AY_IGNORE | MAV.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | MAV.POSITION_TARGET_TYPEMASK_YAW_IGNORE
)
_NET_URL = re.compile(r"^(udpin|udpout|udp|tcp|tcpin):([A-Za-z0-9.\-]+):(\d{1,5})$")  # host: name or IPv4
_SERIAL_URL = re.compile(r"^(/dev/\S+|COM\d+)$")
MAX_MESSAGES_PER_POLL = 200


def validate_url(url: str) -> str | None:
    """Error text for a connection URL the bridge cannot use, else None. Accepted:
    udpin:HOST:PORT (listen; PX4 SITL offboard 14540), udpout:HOST:PORT, tcp:HOST:PORT,
    tcpin:HOST:PORT, or a serial device (/dev/ttyACM0, /dev/serial/by-id/..., COM3) with `baud`."""
    m = _NET_URL.match(url)
    if m:
        port = int(m.group(3))
        return None if 0 < port < 65536 else f"mavlink_url port must be 1..65535, got {port}"
    if _SERIAL_URL.match(url):
        return None
    return (f"mavlink_url {url!r} is not udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
            "tcpin:HOST:PORT or a serial device path")


class MavlinkLink:
    """One pymavlink connection: the bridge's own identity, the target autopilot's, send and drain."""

    def __init__(self, url: str, source_system: int, source_component: int, target_system: int,
                 target_component: int, baud: int = 57600) -> None:
        self.conn: Any = mavutil.mavlink_connection(url, baud=baud, source_system=source_system,
                                                    source_component=source_component)
        self.target_system, self.target_component = target_system, target_component
        self._t0 = time.monotonic()

    def time_boot_ms(self) -> int:
        """Milliseconds since the bridge started (uint32, wraps after 49 days)."""
        return int(1000 * (time.monotonic() - self._t0)) & 0xFFFFFFFF

    def send_velocity(self, frd: VelocityCommand, frame: int) -> None:
        """A body FRD velocity (m/s) + yaw rate (rad/s, clockwise from above) setpoint."""
        self.conn.mav.set_position_target_local_ned_send(
            self.time_boot_ms(), self.target_system, self.target_component, frame,
            TYPE_MASK_VELOCITY_YAW_RATE, 0.0, 0.0, 0.0, frd.vx, frd.vy, frd.vz, 0.0, 0.0, 0.0, 0.0,
            frd.yaw_rate)

    def send_heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(MAV.MAV_TYPE_ONBOARD_CONTROLLER, MAV.MAV_AUTOPILOT_INVALID, 0, 0,
                                     MAV.MAV_STATE_ACTIVE)

    def is_from_target(self, msg: Any) -> bool:
        return msg.get_srcSystem() == self.target_system and (
            self.target_component == 0 or msg.get_srcComponent() == self.target_component)

    def drain(self) -> Iterator[Any]:
        """Messages already received (non-blocking), at most MAX_MESSAGES_PER_POLL per call."""
        for _ in range(MAX_MESSAGES_PER_POLL):
            msg = self.conn.recv_msg()
            if msg is None:
                return
            yield msg

    def close(self) -> None:
        self.conn.close()
