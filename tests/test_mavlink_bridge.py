"""mavlink_bridge as a real process against a fake autopilot made here with pymavlink on 127.0.0.1.

The fake autopilot (a thread) sends HEARTBEAT, LOCAL_POSITION_NED and ATTITUDE at 50 Hz to the
bridge's udpin port and records every SET_POSITION_TARGET_LOCAL_NED and HEARTBEAT it hears back.
The test process is the ROS side: cmd_vel, emergency_stop, the enable service, odom, /diagnostics.
"""

from __future__ import annotations

import itertools
import math
import os
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from node_procs import NodeProcess, Participant, node_command, reliable
from pymavlink import mavutil
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = REPO_ROOT / "ros_ws" / "src" / "dacsac_drone" / "config" / "mavlink_bridge.yaml"
MAV = mavutil.mavlink
RATE_HZ = 20.0
# fence in odom ENU: x (East) in [-5, 5], y (North) in [-5, 5], z in [0.5, 3]
FENCE = {"fence_x_min": -5.0, "fence_x_max": 5.0, "fence_y_min": -5.0, "fence_y_max": 5.0,
         "altitude_min": 0.5, "altitude_max": 3.0, "fence_horizon": 1.0}


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class FakeAutopilot:
    """A PX4-like peer: system 1 component 1, telemetry from mutable NED state, records setpoints."""

    def __init__(self, port: int) -> None:
        url = f"udpout:127.0.0.1:{port}"
        self.conn = mavutil.mavlink_connection(url, source_system=1, source_component=1)
        self.position_ned = [3.0, 1.0, -1.5]   # 3 m north, 1 m east, 1.5 m up
        self.velocity_ned = [0.5, 0.0, -0.2]
        self.attitude = [0.1, 0.05, 0.3]       # roll, pitch, yaw (FRD in NED), rad
        self.rates = [0.01, 0.02, 0.03]        # p, q, r about FRD, rad/s
        self.heartbeats_on = True
        self.setpoints: list[tuple[float, Any]] = []
        self.heartbeats: list[tuple[float, Any]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t0 = time.monotonic()
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            ms = int(1000 * (now - t0))
            if self.heartbeats_on and now >= next_hb:
                self.conn.mav.heartbeat_send(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_PX4,
                                             MAV.MAV_MODE_FLAG_SAFETY_ARMED, 0, MAV.MAV_STATE_ACTIVE)
                next_hb = now + 0.5
            self.conn.mav.attitude_send(ms, *self.attitude, *self.rates)
            self.conn.mav.local_position_ned_send(ms, *self.position_ned, *self.velocity_ned)
            while (msg := self.conn.recv_msg()) is not None:
                if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                    self.setpoints.append((time.monotonic(), msg))
                elif msg.get_type() == "HEARTBEAT":
                    self.heartbeats.append((time.monotonic(), msg))
            self._stop.wait(0.02)

    def since(self, t: float) -> list[Any]:
        return [m for ts, m in list(self.setpoints) if ts >= t]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.conn.close()


def velocity(sp: Any) -> tuple[float, float, float, float]:
    return (sp.vx, sp.vy, sp.vz, sp.yaw_rate)


def euler(q: Any) -> tuple[float, float, float]:
    """Z-Y-X Euler angles of a geometry_msgs quaternion (the test's own formula)."""
    roll = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x**2 + q.y**2))
    pitch = math.asin(2 * (q.w * q.y - q.z * q.x))
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
    return roll, pitch, yaw


class Operator(Participant):
    """The ROS side: cmd_vel and emergency_stop publishers, enable client, odom and diagnostics."""

    def __init__(self, domain_id: int, namespace: str) -> None:
        super().__init__(domain_id, "operator", namespace)
        self.odoms: list[Odometry] = []
        self.diags: list[DiagnosticArray] = []
        self.node.create_subscription(Odometry, "odom", self.odoms.append, reliable(10))
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diags.append, 10)
        self.cmd_pub = self.node.create_publisher(TwistStamped, "cmd_vel", reliable(10))
        self.estop_pub = self.node.create_publisher(Bool, "emergency_stop", reliable(1, latched=True))
        self.enable_client = self.node.create_client(SetBool, "enable")

    def enable(self, on: bool) -> SetBool.Response:
        future = self.enable_client.call_async(SetBool.Request(data=on))
        self.spin_until(future.done, 5, f"enable({on}) response")
        return future.result()

    def command(self, vx: float, vy: float, vz: float, wz: float, frame_id: str = "base_link") -> None:
        msg = TwistStamped()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = frame_id
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z, msg.twist.angular.z = vx, vy, vz, wz
        self.cmd_pub.publish(msg)

    def stream(self, seconds: float, *cmd: float) -> float:
        """Publish cmd_vel at 20 Hz for `seconds`; returns the monotonic time of the last publish."""
        end = time.monotonic() + seconds
        last = time.monotonic()
        while time.monotonic() < end:
            self.command(*cmd)
            last = time.monotonic()
            self.spin_for(0.05)
        return last

    def diag(self) -> dict[str, str]:
        name = self.node.get_namespace() + "/mavlink_bridge"
        ours = [s for m in self.diags for s in m.status if s.hardware_id == name]
        return {kv.key: kv.value for kv in ours[-1].values} if ours else {}


@pytest.fixture
def bridge(ros_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    port = free_udp_port()
    namespace = f"/mavlink_test_{os.getpid()}"
    params = {"mavlink_url": f"udpin:127.0.0.1:{port}", "setpoint_rate": RATE_HZ, "autopilot_timeout": 1.0,
              "diagnostics_period": 0.2, **FENCE}
    proc = NodeProcess(node_command("dacsac_drone", "mavlink_bridge"), PARAMS_FILE, params, ros_env,
                       tmp_path / "bridge.log", namespace)
    autopilot = FakeAutopilot(port)
    operator = Operator(int(ros_env["ROS_DOMAIN_ID"]), namespace)
    try:
        yield proc, autopilot, operator
    finally:
        operator.close()
        autopilot.close()
        proc.stop()
        print(f"--- bridge.log ---\n{proc.log.read_text()[-3000:]}")


def test_bridge_against_fake_autopilot(bridge: Any) -> None:
    proc, ap, op = bridge
    # odometry: NED (3 N, 1 E, 1.5 up), attitude (0.1, 0.05, 0.3) -> ENU (1, 3, 1.5), (0.1, -0.05, pi/2 - 0.3)
    op.spin_until(lambda: op.odoms and op.diag(), 20, "odom and diagnostics from the bridge")
    odom = op.odoms[-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    p = odom.pose.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((1.0, 3.0, 1.5), abs=1e-6)
    assert euler(odom.pose.pose.orientation) == pytest.approx((0.1, -0.05, math.pi / 2 - 0.3), abs=1e-6)
    w = odom.twist.twist.angular
    assert (w.x, w.y, w.z) == pytest.approx((0.01, -0.02, -0.03), abs=1e-6)
    v = odom.twist.twist.linear  # (0.5, 0, -0.2) NED m/s in base_link: its length is kept
    assert math.sqrt(v.x**2 + v.y**2 + v.z**2) == pytest.approx(math.hypot(0.5, 0.2), abs=1e-6)

    # hold: commands arrive, setpoints stream at 20 Hz, every one zero, frame and mask right
    t_hold = time.monotonic()
    op.stream(1.0, 1.0, 0.5, 0.2, 0.3)
    held = ap.since(t_hold)
    assert len(held) >= 15, f"{len(held)} setpoints in 1 s"
    assert all(velocity(sp) == (0.0, 0.0, 0.0, 0.0) for sp in held), "motion before enable"
    assert {(sp.coordinate_frame, sp.type_mask, sp.target_system, sp.target_component) for sp in held} == {
        (MAV.MAV_FRAME_BODY_NED, 0x05C7, 1, 1)}
    stamps = sorted(sp.time_boot_ms for sp in held)
    gaps = sorted(b - a for a, b in itertools.pairwise(stamps))
    assert gaps[len(gaps) // 2] == pytest.approx(1000 / RATE_HZ, abs=5), "median setpoint period (ms)"
    assert op.diag()["state"] == "hold" and op.diag()["link_alive"] == "true"
    hbs = [m for _, m in ap.heartbeats]
    assert hbs and {(m.type, m.autopilot) for m in hbs} == {(MAV.MAV_TYPE_ONBOARD_CONTROLLER,
                                                               MAV.MAV_AUTOPILOT_INVALID)}

    # enable -> the command goes out in FRD: vx = x, vy = -y, vz = -z, yaw_rate = -wz
    assert op.enable(True).success
    t_on = time.monotonic()
    last = op.stream(0.8, 1.0, 0.5, 0.2, 0.3)
    moving = [velocity(sp) for sp in ap.since(t_on + 0.3)]
    assert moving and all(m == pytest.approx((1.0, -0.5, -0.2, -0.3), abs=1e-6) for m in moving), moving[:3]

    # stale: no cmd_vel -> zero velocity 0.5 s after the last one (one setpoint period of slack)
    op.spin_for(0.9)
    after = [(ts - last, velocity(m)) for ts, m in list(ap.setpoints) if ts > last]
    first_zero = next(dt for dt, vel in after if vel == (0.0, 0.0, 0.0, 0.0))
    print(f"setpoints in hold: {len(held)} in 1 s; zero velocity {first_zero:.3f} s after the last cmd_vel")
    assert 0.4 <= first_zero <= 0.5 + 2 / RATE_HZ + 0.05, f"stopped {first_zero:.3f} s after the last cmd_vel"
    assert all(vel == (0.0, 0.0, 0.0, 0.0) for dt, vel in after if dt > first_zero)
    assert op.diag()["state"] == "enabled" and op.diag()["output"] == "stale_command"

    # geofence: 4.6 m north (y_max 5), facing north; forward (north) is cut, left (west) stays
    ap.attitude = [0.0, 0.0, 0.0]
    ap.position_ned = [4.6, 1.0, -1.5]
    op.spin_for(0.2)
    t_fence = time.monotonic()
    op.stream(0.6, 1.0, 0.5, 0.0, 0.0)
    fenced = [velocity(sp) for sp in ap.since(t_fence + 0.3)]
    assert fenced and all(m == pytest.approx((0.0, -0.5, 0.0, 0.0), abs=1e-6) for m in fenced), fenced[:3]
    assert int(op.diag()["fence_limited"]) > 0

    # emergency stop: zero at once, enable refused, release keeps hold, re-enable moves again
    ap.position_ned = [3.0, 1.0, -1.5]
    op.stream(0.3, 1.0, 0.0, 0.0, 0.0)
    op.estop_pub.publish(Bool(data=True))
    t_stop = time.monotonic()
    op.stream(0.5, 1.0, 0.0, 0.0, 0.0)
    late = [velocity(sp) for sp in ap.since(t_stop + 0.15)]
    assert late and all(m == (0.0, 0.0, 0.0, 0.0) for m in late), "moving during an emergency stop"
    assert not op.enable(True).success
    op.estop_pub.publish(Bool(data=False))
    op.stream(0.3, 1.0, 0.0, 0.0, 0.0)
    t_released = time.monotonic()
    op.stream(0.4, 1.0, 0.0, 0.0, 0.0)
    assert all(velocity(sp) == (0.0, 0.0, 0.0, 0.0) for sp in ap.since(t_released)), "released estop moved"
    assert op.enable(True).success
    t_re = time.monotonic()
    op.stream(0.5, 1.0, 0.0, 0.0, 0.0)
    assert velocity(ap.since(t_re + 0.2)[-1]) == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-6)

    # bad input: a NaN command and a foreign frame give zero; UDP garbage is ignored; still alive
    for frame, vx in (("base_link", math.nan), ("map", 1.0)):
        t_bad = time.monotonic()
        op.command(vx, 0.0, 0.0, 0.0, frame_id=frame)
        op.spin_for(0.25)
        assert velocity(ap.since(t_bad + 0.15)[-1]) == (0.0, 0.0, 0.0, 0.0), f"bad command ({frame}, {vx})"
    ap.conn.port.sendto(b"\xfd\x09garbage" * 20, ap.conn.destination_addr)
    op.spin_until(lambda: int(op.diag().get("cmd_rejected", 0)) == 2, 3, "two rejected commands")

    # autopilot heartbeats stop: link lost -> hold, stays hold when they return
    ap.heartbeats_on = False
    t_lost = time.monotonic()
    op.stream(1.4, 1.0, 0.0, 0.0, 0.0)
    assert velocity(ap.since(t_lost + 1.25)[-1]) == (0.0, 0.0, 0.0, 0.0)
    op.spin_until(lambda: op.diag().get("link_alive") == "false" and op.diag().get("state") == "hold", 2,
                  "link loss in the diagnostics")
    ap.heartbeats_on = True
    op.stream(0.6, 1.0, 0.0, 0.0, 0.0)
    assert op.diag()["state"] == "hold" and op.diag()["link_alive"] == "true"
    assert velocity(ap.since(time.monotonic() - 0.2)[-1]) == (0.0, 0.0, 0.0, 0.0)
    assert proc.alive(), proc.output()
    assert op.diag()["errors"] == "0", op.diag()["last_error"]


@pytest.mark.parametrize(("params", "needle"), [
    ({"setpoint_rate": 5.0}, "setpoint_rate"),
    ({"fence_x_min": 40.0}, "geofence x"),
    ({"mavlink_url": "udp://127.0.0.1:14540"}, "mavlink_url"),
])
def test_bad_parameters_exit_2(ros_env: dict[str, str], params: dict[str, Any], needle: str) -> None:
    params = {"mavlink_url": f"udpin:127.0.0.1:{free_udp_port()}", **params}
    args = [*node_command("dacsac_drone", "mavlink_bridge"), "--ros-args"]
    args += [a for k, v in params.items() for a in ("-p", f"{k}:={v}")]
    out = subprocess.run(args, env=ros_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert needle in out.stdout + out.stderr


def test_shipped_yaml_lists_every_parameter_with_its_default() -> None:
    from dacsac_drone.mavlink_bridge import PARAMETERS

    shipped = yaml.safe_load(PARAMS_FILE.read_text())["/**"]["ros__parameters"]
    assert shipped == {name: default for name, (default, _, _, _) in PARAMETERS.items()}


@pytest.mark.parametrize(("frame", "takes_it"), [("body_ned", True), ("body_offset_ned", False)])
def test_px4_takes_only_the_default_frame(ros_env: dict[str, str], tmp_path: Path, frame: str,
                                          takes_it: bool) -> None:
    """The bridge's hold stream against the simulated PX4: BODY_NED (8) is taken and lets the pilot
    switch to OFFBOARD; BODY_OFFSET_NED (9) is dropped with a STATUSTEXT and OFFBOARD stays refused."""
    from dacsac_drone.vehicle import SimulatedVehicle, VehicleConfig

    port = free_udp_port()
    params = {"mavlink_url": f"udpin:127.0.0.1:{port}", "setpoint_rate": RATE_HZ, "setpoint_frame": frame}
    proc = NodeProcess(node_command("dacsac_drone", "mavlink_bridge"), PARAMS_FILE, params, ros_env,
                       tmp_path / "bridge.log", f"/frame_test_{os.getpid()}")
    vehicle = SimulatedVehicle(VehicleConfig(f"udpout:127.0.0.1:{port}", autopilot="px4"))
    try:
        vehicle.wait_for(lambda: len(vehicle.setpoints) >= 20, 30, "20 setpoints from the bridge")
        with vehicle.lock:
            frames = {s.msg.coordinate_frame for s in vehicle.setpoints}
            accepted = [s.accepted for s in vehicle.setpoints]
        assert frames == {MAV.MAV_FRAME_BODY_NED if takes_it else MAV.MAV_FRAME_BODY_OFFSET_NED}
        assert all(accepted) if takes_it else not any(accepted)
        result = vehicle.pilot_mode("OFFBOARD")
        if takes_it:
            assert result == MAV.MAV_RESULT_ACCEPTED and vehicle.mode == "OFFBOARD"
        else:
            assert result == MAV.MAV_RESULT_TEMPORARILY_REJECTED and vehicle.mode == "POSCTL"
            vehicle.wait_for(lambda: any("frame 9 unsupported" in t for _, t in vehicle.statustexts), 5,
                             "PX4's STATUSTEXT")
        assert proc.alive(), proc.output()
    finally:
        vehicle.close()
        proc.stop()
