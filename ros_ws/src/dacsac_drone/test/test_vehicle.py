"""The simulated vehicle over real MAVLink on 127.0.0.1: a pymavlink peer plays the companion
computer; modes and flags are decoded with pymavlink's own tables (interpret_px4_mode,
mode_mapping_acm), not the vehicle's."""

from __future__ import annotations

import itertools
import math
import select
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from dacsac_drone.autopilots import ArduPilotConfig, Px4Config
from dacsac_drone.frames import VelocityCommand
from dacsac_drone.link import TYPE_MASK_VELOCITY_YAW_RATE
from dacsac_drone.vehicle import SimulatedVehicle, VehicleConfig
from dacsac_drone.vehicle_dynamics import DynamicsConfig
from pymavlink import mavutil

MAV = mavutil.mavlink
# position only (x, y, z), everything else ignored
TYPE_MASK_POSITION = 0x0FF8


class Peer:
    """The companion-computer side: listens (udpin) as mavlink_bridge does and records what comes."""

    def __init__(self) -> None:
        self.conn: Any = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=1, source_component=191
        )
        self.conn.target_system, self.conn.target_component = 1, 1
        self.port = self.conn.port.getsockname()[1]
        self.messages: list[Any] = []

    def pump(self) -> None:
        while (msg := self.conn.recv_msg()) is not None:
            if msg.get_type() != "BAD_DATA":
                self.messages.append(msg)

    def of(self, kind: str) -> list[Any]:
        return [m for m in self.messages if m.get_type() == kind]

    def wait(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            self.conn.select(0.02)
            self.pump()

    def heartbeat(self) -> Any:
        self.wait(lambda: self.of("HEARTBEAT"), 5, "a heartbeat")
        return self.of("HEARTBEAT")[-1]

    def velocity(self, frame: int, v: VelocityCommand) -> None:
        self.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, frame, TYPE_MASK_VELOCITY_YAW_RATE, 0, 0, 0, v.vx, v.vy, v.vz, 0, 0, 0, 0, v.yaw_rate
        )

    def position(self, frame: int, x: float, y: float, z: float) -> None:
        self.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, frame, TYPE_MASK_POSITION, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0
        )

    def ack(self, command: int, timeout: float = 5) -> int:
        self.wait(
            lambda: any(a.command == command for a in self.of("COMMAND_ACK")), timeout, f"ack of {command}"
        )
        return next(a.result for a in reversed(self.of("COMMAND_ACK")) if a.command == command)

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def fly() -> Iterator[Callable[..., tuple[SimulatedVehicle, Peer]]]:
    made: list[tuple[SimulatedVehicle, Peer]] = []

    def start(**kwargs: Any) -> tuple[SimulatedVehicle, Peer]:
        peer = Peer()
        vehicle = SimulatedVehicle(
            VehicleConfig(f"udpout:127.0.0.1:{peer.port}", heartbeat_rate_hz=5.0, **kwargs)
        )
        made.append((vehicle, peer))
        peer.heartbeat()  # the vehicle spoke first: the peer now knows where to answer
        return vehicle, peer

    yield start
    for vehicle, peer in made:
        vehicle.close()
        peer.close()


def stream(peer: Peer, vehicle: SimulatedVehicle, count: int, send: Callable[[], None]) -> None:
    """Send `count` setpoints at about 20 Hz; returns once the vehicle has them all."""
    before = len(vehicle.setpoints)
    for _ in range(count):
        send()
        peer.conn.select(0.05)
        peer.pump()
    vehicle.wait_for(lambda: len(vehicle.setpoints) >= before + count, 5, f"{count} setpoints")


def px4_mode(hb: Any) -> str:
    return mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode)


def armed(hb: Any) -> bool:
    return bool(hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)


def test_px4_drops_body_offset_ned_says_so_and_refuses_offboard(fly: Any) -> None:
    vehicle, peer = fly(autopilot="px4")
    hb = peer.heartbeat()
    assert (hb.autopilot, hb.type, px4_mode(hb), armed(hb)) == (
        MAV.MAV_AUTOPILOT_PX4,
        MAV.MAV_TYPE_QUADROTOR,
        "POSCTL",
        True,
    )
    stream(
        peer, vehicle, 20, lambda: peer.velocity(MAV.MAV_FRAME_BODY_OFFSET_NED, VelocityCommand(1, 0, 0, 0))
    )
    assert not any(s.accepted for s in vehicle.setpoints) and vehicle.autopilot.setpoints_accepted == 0
    peer.wait(
        lambda: any("frame 9 unsupported" in t.text for t in peer.of("STATUSTEXT")), 5, "the STATUSTEXT"
    )
    text = next(t for t in peer.of("STATUSTEXT") if "frame 9" in t.text)
    assert text.severity == MAV.MAV_SEVERITY_CRITICAL
    peer.conn.set_mode_px4(*mavutil.px4_map["OFFBOARD"])
    assert peer.ack(MAV.MAV_CMD_DO_SET_MODE) == MAV.MAV_RESULT_TEMPORARILY_REJECTED
    peer.messages.clear()
    assert px4_mode(peer.heartbeat()) == "POSCTL" and vehicle.mode == "POSCTL"


def test_px4_body_ned_stream_enters_offboard_and_flies_forward(fly: Any) -> None:
    vehicle, peer = fly(autopilot="px4", start_yaw=math.pi / 2)  # facing East
    peer.conn.set_mode_px4(*mavutil.px4_map["OFFBOARD"])
    assert peer.ack(MAV.MAV_CMD_DO_SET_MODE) == MAV.MAV_RESULT_TEMPORARILY_REJECTED  # no stream yet
    forward = VelocityCommand(1.0, 0.0, 0.0, 0.0)
    stream(peer, vehicle, 10, lambda: peer.velocity(MAV.MAV_FRAME_BODY_NED, forward))
    assert all(s.accepted for s in vehicle.setpoints)
    peer.messages.clear()
    peer.conn.set_mode_px4(*mavutil.px4_map["OFFBOARD"])
    assert peer.ack(MAV.MAV_CMD_DO_SET_MODE) == MAV.MAV_RESULT_ACCEPTED
    peer.wait(lambda: any(px4_mode(h) == "OFFBOARD" for h in peer.of("HEARTBEAT")), 5, "OFFBOARD heartbeat")
    assert armed(peer.of("HEARTBEAT")[-1])
    # forward in the body frame while facing East is +East in NED
    for _ in range(200):
        peer.velocity(MAV.MAV_FRAME_BODY_NED, forward)
        peer.conn.select(0.05)
        peer.pump()
        lp = peer.of("LOCAL_POSITION_NED")
        if lp and abs(lp[-1].vy - 1.0) < 0.02:
            break
    lp = peer.of("LOCAL_POSITION_NED")[-1]
    assert (lp.vx, lp.vy, lp.vz) == pytest.approx((0.0, 1.0, 0.0), abs=0.02)


@pytest.mark.parametrize(("action", "failsafe_mode"), [("hold", "LOITER"), ("land", "LAND")])
def test_px4_offboard_loss_failsafe(fly: Any, action: str, failsafe_mode: str) -> None:
    """Zero velocity in OFFBOARD is velocity hold, so a drifting estimate carries the vehicle off; once
    the stream stops for COM_OF_LOSS_T, the failsafe holds position or lands."""
    vehicle, peer = fly(
        autopilot="px4",
        px4=Px4Config(offboard_loss_timeout_s=0.3, offboard_loss_action=action),
        dynamics=DynamicsConfig(drift=(0.3, 0.0, 0.0)),
    )
    zero = VelocityCommand(0.0, 0.0, 0.0, 0.0)
    stream(peer, vehicle, 6, lambda: peer.velocity(MAV.MAV_FRAME_BODY_NED, zero))
    assert vehicle.pilot_mode("OFFBOARD") == MAV.MAV_RESULT_ACCEPTED
    start_north = vehicle.state.position[0]
    for _ in range(400):
        peer.velocity(MAV.MAV_FRAME_BODY_NED, zero)
        last_sent = time.monotonic()  # the vehicle hears it no earlier: its loss clock starts later
        peer.conn.select(0.05)
        peer.pump()
        if vehicle.state.position[0] - start_north > 0.2:
            break
    assert vehicle.state.position[0] - start_north > 0.2, "zero velocity held position on PX4"
    vehicle.wait_for(lambda: vehicle.mode != "OFFBOARD", 5, "the offboard-loss failsafe")
    t_failsafe = next(t for t, e in reversed(vehicle.autopilot.events) if "offboard lost" in e)
    assert t_failsafe - last_sent >= 0.3
    peer.wait(
        lambda: any("Offboard signal lost" in t.text for t in peer.of("STATUSTEXT")), 5, "the STATUSTEXT"
    )
    peer.wait(
        lambda: any(px4_mode(h) == failsafe_mode for h in peer.of("HEARTBEAT")), 5, "failsafe heartbeat"
    )
    if action == "land":
        vehicle.wait_for(lambda: not vehicle.armed, 10, "landing and auto-disarm")
        assert vehicle.state.position[2] == pytest.approx(0.0, abs=1e-3)  # on the ground (on_ground)
        return
    held = vehicle.autopilot.target.position  # where LOITER began
    vehicle.wait_for(
        lambda: math.dist(vehicle.state.position, held) < 0.01 and math.hypot(*vehicle.state.velocity) < 0.01,
        10,
        "a standstill at the hold point",
    )
    n = len(peer.of("LOCAL_POSITION_NED"))
    peer.wait(lambda: len(peer.of("LOCAL_POSITION_NED")) >= n + 50, 5, "50 more positions")
    last = peer.of("LOCAL_POSITION_NED")[-1]
    assert (last.x, last.y, last.z) == pytest.approx(held, abs=0.02), "hold drifted"


def test_ardupilot_guided_frames_and_velocity_timeout(fly: Any) -> None:
    assert ArduPilotConfig().guided_timeout_s == 3.0
    vehicle, peer = fly(
        autopilot="ardupilot",
        ardupilot=ArduPilotConfig(guided_timeout_s=0.5),
        dynamics=DynamicsConfig(drift=(0.3, 0.0, 0.0)),
    )
    hb = peer.heartbeat()
    assert hb.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert mavutil.mode_mapping_acm[hb.custom_mode] == "LOITER" and armed(hb)
    stream(peer, vehicle, 3, lambda: peer.velocity(MAV.MAV_FRAME_BODY_NED, VelocityCommand(1, 0, 0, 0)))
    assert not any(s.accepted for s in vehicle.setpoints), "a setpoint acted outside GUIDED"
    peer.conn.set_mode_apm(mavutil.mode_mapping_byname(MAV.MAV_TYPE_QUADROTOR)["GUIDED"])
    assert peer.ack(MAV.MAV_CMD_DO_SET_MODE) == MAV.MAV_RESULT_ACCEPTED
    peer.wait(lambda: mavutil.mode_mapping_acm[peer.of("HEARTBEAT")[-1].custom_mode] == "GUIDED", 5, "GUIDED")
    for frame in (
        MAV.MAV_FRAME_LOCAL_NED,
        MAV.MAV_FRAME_LOCAL_OFFSET_NED,
        MAV.MAV_FRAME_BODY_NED,
        MAV.MAV_FRAME_BODY_OFFSET_NED,
    ):
        stream(peer, vehicle, 1, lambda frame=frame: peer.velocity(frame, VelocityCommand(0.5, 0, 0, 0)))
        assert vehicle.setpoints[-1].accepted, f"frame {frame}"
    stream(peer, vehicle, 1, lambda: peer.velocity(MAV.MAV_FRAME_GLOBAL, VelocityCommand(0.5, 0, 0, 0)))
    assert not vehicle.setpoints[-1].accepted
    # a position setpoint in LOCAL_NED flies there
    stream(peer, vehicle, 1, lambda: peer.position(MAV.MAV_FRAME_LOCAL_NED, 1.0, 0.5, -2.0))
    vehicle.wait_for(lambda: math.dist(vehicle.state.position, (1.0, 0.5, -2.0)) < 0.02, 15, "the position")
    # velocity: flown, no drift (GUIDED closes on position), then stopped GUID_TIMEOUT after the last one
    stream(peer, vehicle, 1, lambda: peer.velocity(MAV.MAV_FRAME_BODY_NED, VelocityCommand(0.0, 0.5, 0, 0)))
    t_last = vehicle.setpoints[-1].t
    vehicle.wait_for(
        lambda: any("guided velocity timeout" in e for _, e in vehicle.autopilot.events),
        5,
        "the GUIDED velocity timeout",
    )
    t_stop = next(t for t, e in vehicle.autopilot.events if "guided velocity timeout" in e)
    assert 0.5 <= t_stop - t_last <= 0.5 + 0.25  # one 20 ms step, plus a loaded machine's delay
    vehicle.wait_for(lambda: math.hypot(*vehicle.state.velocity) < 0.01, 10, "a standstill after the timeout")
    assert vehicle.mode == "GUIDED"


def test_arming_and_disarming_with_command_ack(fly: Any) -> None:
    _vehicle, peer = fly(autopilot="ardupilot", start_position_ned=(0.0, 0.0, 0.0), start_armed=False)
    assert not armed(peer.heartbeat())
    peer.conn.arducopter_arm()
    assert peer.ack(MAV.MAV_CMD_COMPONENT_ARM_DISARM) == MAV.MAV_RESULT_ACCEPTED
    peer.wait(lambda: armed(peer.of("HEARTBEAT")[-1]), 5, "an armed heartbeat")

    vehicle2, peer2 = fly(autopilot="px4", start_position_ned=(0.0, 0.0, -2.0), start_armed=True)
    peer2.conn.arducopter_disarm()
    assert peer2.ack(MAV.MAV_CMD_COMPONENT_ARM_DISARM) == MAV.MAV_RESULT_DENIED  # in the air
    assert vehicle2.armed
    peer2.messages.clear()
    peer2.conn.mav.command_long_send(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
    assert peer2.ack(MAV.MAV_CMD_COMPONENT_ARM_DISARM) == MAV.MAV_RESULT_ACCEPTED
    assert not vehicle2.armed
    # SET_MODE (no ack: the heartbeat confirms it)
    peer2.conn.mav.set_mode_send(
        1, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL << 16
    )
    peer2.wait(lambda: any(px4_mode(h) == "ALTCTL" for h in peer2.of("HEARTBEAT")), 5, "ALTCTL heartbeat")


def test_telemetry_rate_at_least_30_hz(fly: Any) -> None:
    _vehicle, peer = fly(autopilot="px4")
    peer.wait(
        lambda: len(peer.of("LOCAL_POSITION_NED")) >= 40 and len(peer.of("ATTITUDE")) >= 40, 5, "telemetry"
    )
    for kind in ("LOCAL_POSITION_NED", "ATTITUDE"):
        stamps = [m.time_boot_ms for m in peer.of(kind)]
        gaps = [b - a for a, b in itertools.pairwise(stamps)]
        assert statistics.median(gaps) <= 1000 / 30, (kind, gaps[:10])
    lp = peer.of("LOCAL_POSITION_NED")[-1]
    assert (lp.x, lp.y, lp.z) == pytest.approx((0.0, 0.0, -1.5), abs=1e-3)


def test_sim_vehicle_command_speaks_and_stops_on_ctrl_c() -> None:
    """The installed `sim_vehicle` (else `python -m dacsac_drone.vehicle`) as a process."""
    repo = Path(__file__).resolve().parents[4]
    exe = repo / "ros_ws" / "install" / "dacsac_drone" / "lib" / "dacsac_drone" / "sim_vehicle"
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "dacsac_drone.vehicle"]
    peer = Peer()
    proc = subprocess.Popen(
        [*cmd, "--autopilot", "ardupilot", "--url", f"udpout:127.0.0.1:{peer.port}", "--altitude", "2.0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    banner = ""
    try:
        hb = peer.heartbeat()
        assert (
            hb.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
            and mavutil.mode_mapping_acm[hb.custom_mode] == "LOITER"
        )
        peer.wait(lambda: peer.of("LOCAL_POSITION_NED"), 5, "a position")
        assert peer.of("LOCAL_POSITION_NED")[-1].z == pytest.approx(-2.0)
        # the vehicle speaks MAVLink from its thread before main() prints its line: Ctrl-C after the line
        if select.select([proc.stdout], [], [], 10)[0]:
            banner = proc.stdout.readline()
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=10)
        peer.close()
    assert proc.returncode == 0, banner + out
    assert "simulated ardupilot vehicle" in banner, banner + out


def test_a_non_finite_setpoint_is_dropped_and_the_vehicle_goes_on(fly: Any) -> None:
    vehicle, peer = fly(autopilot="px4")
    stream(
        peer, vehicle, 1, lambda: peer.velocity(MAV.MAV_FRAME_BODY_NED, VelocityCommand(math.nan, 0, 0, 0))
    )
    assert not vehicle.setpoints[-1].accepted
    peer.wait(lambda: any("invalid" in t.text for t in peer.of("STATUSTEXT")), 5, "the STATUSTEXT")
    peer.conn.write(b"\xfe\x09not mavlink" * 10)
    stream(peer, vehicle, 1, lambda: peer.velocity(MAV.MAV_FRAME_BODY_NED, VelocityCommand(0.5, 0, 0, 0)))
    assert vehicle.setpoints[-1].accepted and vehicle.errors == 0, vehicle.last_error
