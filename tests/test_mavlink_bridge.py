"""mavlink_bridge as a real process against the simulated vehicle (dacsac_drone.vehicle) on 127.0.0.1.

The vehicle speaks MAVLink as PX4 or ArduPilot Copter (their frame, mode, arming and failsafe rules)
to the bridge's udpin port; the test process is the ROS side (cmd_vel from a 20 Hz timer, like a
running policy, emergency_stop, the enable service, odom, /diagnostics) and the pilot (the
vehicle's pilot_mode / pilot_arm). Every wait is for an event: a diagnostic value, a number of
setpoints the vehicle received, a mode.
"""

from __future__ import annotations

import itertools
import math
import os
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from dacsac_drone.autopilots import ArduPilotConfig, Px4Config
from dacsac_drone.vehicle import ReceivedSetpoint, SimulatedVehicle, VehicleConfig
from dacsac_drone.vehicle_dynamics import DynamicsConfig
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from node_procs import (
    NodeProcess,
    Participant,
    assert_process_refuses,
    constructor_refusal,
    node_command,
    reliable,
)
from pymavlink import mavutil
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = REPO_ROOT / "ros_ws" / "src" / "dacsac_drone" / "config" / "mavlink_bridge.yaml"
MAV = mavutil.mavlink
RATE_HZ = 20.0
ZERO = (0.0, 0.0, 0.0, 0.0)
# fence in odom ENU: x (East) in [-5, 5], y (North) in [-5, 5], z in [0.5, 3]
FENCE = {"fence_x_min": -5.0, "fence_x_max": 5.0, "fence_y_min": -5.0, "fence_y_max": 5.0,
         "altitude_min": 0.5, "altitude_max": 3.0, "fence_horizon": 1.0}
WIDE_FENCE = {"fence_x_min": -50.0, "fence_x_max": 50.0, "fence_y_min": -50.0, "fence_y_max": 50.0,
              "altitude_max": 20.0}
BRIDGE = {"setpoint_rate": RATE_HZ, "autopilot_timeout": 1.0, "diagnostics_period": 0.2,
          "enable_ramp": 0.5, "stop_stream_after": 1.0, **FENCE}


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def body_velocity(vehicle: SimulatedVehicle) -> tuple[float, float, float]:
    """The vehicle's NED velocity in its heading-aligned FRD body frame (m/s)."""
    with vehicle.lock:
        (vn, ve, vd), yaw = vehicle.state.velocity, vehicle.state.yaw
    return (math.cos(yaw) * vn + math.sin(yaw) * ve, -math.sin(yaw) * vn + math.cos(yaw) * ve, vd)


def velocity(sp: ReceivedSetpoint) -> tuple[float, float, float, float]:
    m = sp.msg
    return (m.vx, m.vy, m.vz, m.yaw_rate)


def euler(q: Any) -> tuple[float, float, float]:
    """Z-Y-X Euler angles of a geometry_msgs quaternion (the test's own formula)."""
    roll = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x**2 + q.y**2))
    pitch = math.asin(2 * (q.w * q.y - q.z * q.x))
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
    return roll, pitch, yaw


class Operator(Participant):
    """The ROS side: a cmd_vel timer (the policy), emergency_stop, the enable client, odom, diagnostics."""

    def __init__(self, domain_id: int, namespace: str) -> None:
        super().__init__(domain_id, "operator", namespace)
        self.odoms: list[Odometry] = []
        self.diags: list[DiagnosticArray] = []
        self.node.create_subscription(Odometry, "odom", self.odoms.append, reliable(10))
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diags.append, 10)
        self.cmd_pub = self.node.create_publisher(TwistStamped, "cmd_vel", reliable(10))
        self.estop_pub = self.node.create_publisher(Bool, "emergency_stop", reliable(1, latched=True))
        self.enable_client = self.node.create_client(SetBool, "enable")
        self.policy: tuple[float, float, float, float] | None = None  # what the timer publishes
        self.node.create_timer(1.0 / RATE_HZ, self._publish_policy)

    def _publish_policy(self) -> None:
        if self.policy is not None:
            self.command(*self.policy)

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

    def diag(self) -> dict[str, str]:
        name = self.node.get_namespace() + "/mavlink_bridge"
        ours = [s for m in self.diags for s in m.status if s.hardware_id == name]
        return {kv.key: kv.value for kv in ours[-1].values} if ours else {}

    def wait_diag(self, key: str, value: str, timeout: float = 10) -> None:
        self.spin_until(lambda: self.diag().get(key) == value, timeout, f"diagnostics {key} = {value}")

    def wait_setpoints(self, vehicle: SimulatedVehicle, since: float, count: int,
                       timeout: float = 10) -> list[ReceivedSetpoint]:
        """Spin until the vehicle has `count` setpoints received after `since`; returns them."""
        self.spin_until(lambda: len(vehicle.setpoints_since(since)) >= count, timeout,
                        f"{count} setpoints at the vehicle")
        return vehicle.setpoints_since(since)


class Flight:
    """One bridge process, one simulated vehicle on its port, one operator; all stopped at the end."""

    def __init__(self, ros_env: dict[str, str], tmp_path: Path, autopilot: str, vehicle: dict[str, Any],
                 params: dict[str, Any]) -> None:
        self.port = free_udp_port()
        self.namespace = f"/mavlink_test_{os.getpid()}_{autopilot}"
        params = {"mavlink_url": f"udpin:127.0.0.1:{self.port}", **BRIDGE, **params}
        self.proc = NodeProcess(node_command("dacsac_drone", "mavlink_bridge"), PARAMS_FILE, params, ros_env,
                                tmp_path / "bridge.log", self.namespace)
        self.autopilot, self.vehicle_kwargs = autopilot, vehicle
        self.vehicle = self.new_vehicle()
        self.op = Operator(int(ros_env["ROS_DOMAIN_ID"]), self.namespace)

    def new_vehicle(self) -> SimulatedVehicle:
        config = VehicleConfig(f"udpout:127.0.0.1:{self.port}", self.autopilot, heartbeat_rate_hz=4.0,
                               **self.vehicle_kwargs)
        return SimulatedVehicle(config)

    def engage(self, mode: str) -> float:
        """Policy on, pilot switches to `mode` (OFFBOARD / GUIDED), enable; returns the enable time."""
        op, vehicle = self.op, self.vehicle
        op.wait_diag("link_alive", "true", 20)
        op.wait_setpoints(vehicle, time.monotonic(), 5)  # the stream the switch needs (PX4)
        assert vehicle.pilot_mode(mode) == MAV.MAV_RESULT_ACCEPTED, vehicle.autopilot.events[-3:]
        op.wait_diag("vehicle_mode", mode)
        t = time.monotonic()
        response = op.enable(True)
        assert response.success, response.message
        op.wait_diag("state", "enabled")
        return t

    def close(self) -> None:
        self.op.close()
        self.vehicle.close()
        self.proc.stop()
        print(f"--- bridge.log ---\n{self.proc.log.read_text()[-3000:]}")


@pytest.fixture
def flight(ros_env: dict[str, str], tmp_path: Path,
           monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[..., Flight]]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    made: list[Flight] = []

    def start(autopilot: str = "px4", vehicle: dict[str, Any] | None = None, **params: Any) -> Flight:
        made.append(Flight(ros_env, tmp_path, autopilot, vehicle or {}, params))
        return made[-1]

    yield start
    for f in made:
        f.close()


def test_odometry_hold_stream_and_enable_rules_on_px4(flight: Any) -> None:
    f = flight("px4", {"start_position_ned": (3.0, 1.0, -1.5), "start_yaw": 0.3}, **WIDE_FENCE)
    op, vehicle = f.op, f.vehicle
    # odometry: NED (3 N, 1 E, 1.5 up), heading 0.3 rad -> ENU (1, 3, 1.5), yaw pi/2 - 0.3
    op.spin_until(lambda: op.odoms and op.diag().get("vehicle_mode") == "POSCTL", 20, "odom and diagnostics")
    odom = op.odoms[-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    p = odom.pose.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((1.0, 3.0, 1.5), abs=1e-4)
    assert euler(odom.pose.pose.orientation) == pytest.approx((0.0, 0.0, math.pi / 2 - 0.3), abs=1e-4)
    assert op.diag()["vehicle_armed"] == "true" and op.diag()["state"] == "hold"

    # hold: setpoints stream at 20 Hz whatever the policy says, zero, frame 8, mask, target
    op.policy = (1.0, 0.5, 0.2, 0.3)
    held = op.wait_setpoints(vehicle, time.monotonic(), 25)
    assert all(velocity(sp) == ZERO for sp in held), "motion before enable"
    assert all(sp.accepted for sp in held)
    assert {(sp.msg.coordinate_frame, sp.msg.type_mask, sp.msg.target_system, sp.msg.target_component)
            for sp in held} == {(MAV.MAV_FRAME_BODY_NED, 0x05C7, 1, 1)}
    gaps = sorted(b - a for a, b in itertools.pairwise(sorted(sp.msg.time_boot_ms for sp in held)))
    assert gaps[len(gaps) // 2] == pytest.approx(1000 / RATE_HZ, abs=5), "median setpoint period (ms)"
    assert {(m.type, m.autopilot) for m in vehicle.peer_heartbeats} == {(MAV.MAV_TYPE_ONBOARD_CONTROLLER,
                                                                         MAV.MAV_AUTOPILOT_INVALID)}

    # enable in POSCTL is refused, with the reason
    response = op.enable(True)
    assert not response.success and "POSCTL, not OFFBOARD" in response.message, response.message

    # OFFBOARD (the bridge's stream lets PX4 in), enable: the speed ramps up, then goes out in FRD
    t_on = f.engage("OFFBOARD")
    full = (1.0, -0.5, -0.2, -0.3)
    op.spin_until(lambda: any(velocity(sp) == pytest.approx(full, abs=1e-6)
                              for sp in vehicle.setpoints_since(t_on)), 10, "the full command at the vehicle")
    ramp = [velocity(sp)[0] for sp in vehicle.setpoints_since(t_on)]
    first = next(i for i, vx in enumerate(ramp) if vx > 0.0)
    rising = ramp[first:ramp.index(1.0, first) + 1] if 1.0 in ramp else ramp[first:]
    assert rising[0] < 0.3 and len(rising) >= 5 and rising == sorted(rising), rising
    # the vehicle flies it: 1 m/s forward, 0.5 m/s left, 0.2 m/s up, turning left at 0.3 rad/s
    op.spin_until(lambda: math.dist(body_velocity(vehicle), (1.0, -0.5, -0.2)) < 0.12
                  and abs(vehicle.state.yaw_rate + 0.3) < 0.02, 10, "the commanded body velocity")

    # the pilot takes over: hold at once; back in OFFBOARD, still hold until a new enable
    assert vehicle.pilot_mode("POSCTL") == MAV.MAV_RESULT_ACCEPTED
    op.wait_diag("state", "hold")
    assert "vehicle mode POSCTL" in op.diag()["last_event"]
    assert vehicle.pilot_mode("OFFBOARD") == MAV.MAV_RESULT_ACCEPTED
    op.wait_diag("vehicle_mode", "OFFBOARD")
    t_back = time.monotonic()
    after = op.wait_setpoints(vehicle, t_back, 20)
    assert all(velocity(sp) == ZERO for sp in after), "resumed without enable"
    assert op.diag()["state"] == "hold"
    assert op.enable(True).success
    t_re = time.monotonic()
    op.spin_until(lambda: any(velocity(sp)[0] == pytest.approx(1.0) for sp in vehicle.setpoints_since(t_re)),
                  10, "motion after the new enable")

    # emergency stop: zero at once, enable refused; released: hold until enabled
    op.estop_pub.publish(Bool(data=True))
    op.wait_diag("state", "emergency_stop")
    assert all(velocity(sp) == ZERO for sp in op.wait_setpoints(vehicle, time.monotonic(), 10))
    assert not op.enable(True).success
    op.estop_pub.publish(Bool(data=False))
    op.wait_diag("state", "hold")

    # disarmed (forced, as a kill switch would): enable refused
    assert vehicle.pilot_arm(False, force=True) == MAV.MAV_RESULT_ACCEPTED
    op.wait_diag("vehicle_armed", "false")
    response = op.enable(True)
    assert not response.success and "disarmed" in response.message
    assert f.proc.alive(), f.proc.output()
    assert op.diag()["errors"] == "0", op.diag()["last_error"]


@pytest.mark.parametrize("policy_failure", ["silent", "zeros"])
def test_dead_policy_escalates_to_the_px4_offboard_failsafe(flight: Any, policy_failure: str) -> None:
    """The policy stops (silent) or its camera dies (policy_node then publishes exact zeros): hold,
    then no setpoints, so PX4's offboard loss (COM_OF_LOSS_T) switches to AUTO.LOITER, which holds
    position where zero velocity in OFFBOARD drifted."""
    f = flight("px4", {"px4": Px4Config(offboard_loss_timeout_s=0.5, offboard_loss_action="hold"),
                       "dynamics": DynamicsConfig(drift=(0.2, 0.0, 0.0))})
    op, vehicle = f.op, f.vehicle
    op.policy = (0.5, 0.0, 0.0, 0.0)
    f.engage("OFFBOARD")
    op.policy = None if policy_failure == "silent" else ZERO
    op.wait_diag("state", "hold")
    assert "no live cmd_vel" in op.diag()["last_event"]
    op.wait_diag("streaming", "false")
    op.spin_until(lambda: vehicle.mode == "AUTO.LOITER", 10, "PX4's offboard-loss failsafe")
    with vehicle.lock:
        t_failsafe = next(t for t, e in reversed(vehicle.autopilot.events) if "offboard lost" in e)
        t_last = vehicle.setpoints[-1].t
    assert t_failsafe - t_last >= 0.5
    hold = vehicle.autopilot.target.position
    op.spin_until(lambda: math.dist(vehicle.state.position, hold) < 0.01, 10, "the vehicle at its hold point")
    op.spin_until(lambda: "Offboard signal lost" in op.diag().get("last_statustext", ""), 5,
                  "PX4's STATUSTEXT in the bridge's diagnostics")
    # the policy comes back: the stream resumes, but PX4 is in AUTO.LOITER: enable is refused
    op.policy = (0.5, 0.0, 0.0, 0.0)
    op.wait_diag("streaming", "true")
    response = op.enable(True)
    assert not response.success and "AUTO.LOITER, not OFFBOARD" in response.message


def test_ardupilot_guided_enable_and_forwarding(flight: Any) -> None:
    f = flight("ardupilot", {"ardupilot": ArduPilotConfig()})
    op, vehicle = f.op, f.vehicle
    op.policy = (0.8, 0.0, 0.0, 0.0)
    op.wait_diag("vehicle_mode", "LOITER", 20)
    response = op.enable(True)
    assert not response.success and "LOITER, not GUIDED" in response.message
    t_on = f.engage("GUIDED")
    op.spin_until(lambda: any(sp.accepted and velocity(sp)[0] == pytest.approx(0.8)
                              for sp in vehicle.setpoints_since(t_on)), 10, "GUIDED taking the full command")
    op.spin_until(lambda: vehicle.state.velocity[0] > 0.75, 10, "the vehicle flying north")
    # bad input: a NaN command and a foreign frame give zero; UDP garbage is ignored; still alive
    op.policy = None
    for frame, vx in (("base_link", math.nan), ("map", 1.0)):
        t_bad = time.monotonic()
        op.command(vx, 0.0, 0.0, 0.0, frame_id=frame)
        assert velocity(op.wait_setpoints(vehicle, t_bad, 3)[-1]) == ZERO, f"bad command ({frame}, {vx})"
    with vehicle.lock:
        vehicle.conn.port.sendto(b"\xfd\x09garbage" * 20, vehicle.conn.destination_addr)
    op.spin_until(lambda: int(op.diag().get("cmd_rejected", 0)) == 2, 3, "two rejected commands")
    assert f.proc.alive() and op.diag()["errors"] == "0", op.diag()["last_error"]


def test_below_the_altitude_floor_enable_is_refused(flight: Any) -> None:
    f = flight("ardupilot", {"start_position_ned": (0.0, 0.0, -0.4), "start_mode": "GUIDED"})
    op = f.op
    op.policy = (0.8, 0.0, 0.0, 0.0)
    op.wait_diag("vehicle_mode", "GUIDED", 20)
    op.spin_until(lambda: op.odoms, 10, "odom")
    response = op.enable(True)
    assert not response.success and "below the altitude floor" in response.message, response.message


def test_sinking_below_the_altitude_floor_stops_everything(flight: Any) -> None:
    """Enabled at 0.8 m, the vehicle sinks (a downward drift of PX4's velocity control) through the
    0.5 m floor: from then on every setpoint is zero, horizontal ones too."""
    f = flight("px4", {"start_position_ned": (0.0, 0.0, -0.8),
                       "dynamics": DynamicsConfig(drift=(0.0, 0.0, 0.1))})
    op, vehicle = f.op, f.vehicle
    op.policy = (0.6, 0.0, 0.0, 0.0)
    t_on = f.engage("OFFBOARD")
    op.spin_until(lambda: any(velocity(sp)[0] == pytest.approx(0.6) for sp in vehicle.setpoints_since(t_on)),
                  10, "the full command above the floor")
    op.wait_diag("output", "below_altitude_floor", 20)
    assert -vehicle.state.position[2] < 0.5 and op.diag()["state"] == "enabled"
    t_below = time.monotonic()
    below = op.wait_setpoints(vehicle, t_below, 10)
    assert all(velocity(sp) == ZERO for sp in below), "moved below the floor"


def test_link_loss_holds_and_stays_held_when_the_link_returns(flight: Any) -> None:
    f = flight("px4")
    op = f.op
    op.policy = (0.5, 0.0, 0.0, 0.0)
    f.engage("OFFBOARD")
    op.wait_diag("output", "forwarding")
    f.vehicle.close()  # the autopilot goes silent
    op.wait_diag("link_alive", "false")
    assert op.diag()["state"] == "hold"
    f.vehicle = f.new_vehicle()  # back, in POSCTL
    op.wait_diag("link_alive", "true")
    assert f.vehicle.pilot_mode("OFFBOARD") == MAV.MAV_RESULT_ACCEPTED
    op.wait_diag("vehicle_mode", "OFFBOARD")
    t = time.monotonic()
    assert all(velocity(sp) == ZERO for sp in op.wait_setpoints(f.vehicle, t, 10))
    assert op.diag()["state"] == "hold"


BAD_PARAMETERS = [
    ({"setpoint_rate": 5.0}, "setpoint_rate"),
    ({"fence_x_min": 40.0}, "geofence x"),
    ({"mavlink_url": "udp://127.0.0.1:14540"}, "mavlink_url"),
]


def test_bad_parameters_exit_2(ros_env: dict[str, str]) -> None:
    """The process: an invalid parameter is a fatal log line naming it and exit code 2 (dacsac_ros.spin
    run_node). Every case is checked in this process below."""
    params, needle = BAD_PARAMETERS[0]
    params = {"mavlink_url": f"udpin:127.0.0.1:{free_udp_port()}", **params}
    assert_process_refuses(node_command("dacsac_drone", "mavlink_bridge"), params, needle, ros_env)


@pytest.mark.parametrize(("params", "needle"), BAD_PARAMETERS)
def test_bad_parameters_are_refused_by_the_constructor(ros_env: dict[str, str], params: dict[str, Any],
                                                       needle: str) -> None:
    """Each case on the same command line, given to a MavlinkBridge built in this process: its
    constructor raises what run_node reports as "invalid parameter: <the text>" with exit code 2 (the
    process test above), naming the parameter, before it opens a link."""
    from dacsac_drone.mavlink_bridge import MavlinkBridge

    params = {"mavlink_url": f"udpin:127.0.0.1:{free_udp_port()}", **params}
    text = constructor_refusal(MavlinkBridge, int(ros_env["ROS_DOMAIN_ID"]), params)
    assert needle in text, text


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
    # no policy runs here: keep the hold stream going for the whole test (stop_stream_after)
    params = {"mavlink_url": f"udpin:127.0.0.1:{port}", "setpoint_rate": RATE_HZ, "setpoint_frame": frame,
              "stop_stream_after": 30.0}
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
