"""sim_node as a real process: lockstep and realtime stepping, reset service, bad input, bad parameters.

The test process is the other ROS participant (a plain rclpy node in its own context on the test's
ROS_DOMAIN_ID, localhost discovery only).
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy  # noqa: F401  (a missing rclpy fails these tests instead of skipping them)
from dacsac_interfaces.msg import StepInfo
from dacsac_interfaces.srv import Reset
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from node_procs import (
    NS,
    NodeProcess,
    Participant,
    assert_process_refuses,
    constructor_refusal,
    node_command,
    reliable,
    stamp_ns,
)
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[1]
_counter = itertools.count()
PARAMS_FILE = REPO_ROOT / "ros_ws" / "src" / "uav_sim" / "config" / "sim_node.yaml"


def _command() -> list[str]:
    return node_command("uav_sim", "sim_node")


class Client(Participant):
    """The test's own ROS participant: subscribers that record, spin helpers."""

    def __init__(self, domain_id: int, name: str, namespace: str) -> None:
        super().__init__(domain_id, name, namespace)
        self.got: dict[str, list[Any]] = {}

    def record(self, msg_type: Any, topic: str, qos: QoSProfile | int = 10) -> list[Any]:
        box = self.got.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, box.append, qos)
        return box

    def call(self, client: Any, request: Any, timeout: float = 20.0, tries: int = 1) -> Any:
        """One service call; ``tries`` > 1 resends an unanswered request (only for requests that may be
        served twice): the server's response writer can match this client's reader after the request
        reader did, and rmw_fastrtps then drops the response ("failed to send response (timeout)")."""
        self.spin_until(client.service_is_ready, timeout, f"service {client.srv_name}")
        for attempt in range(tries):
            future = client.call_async(request)
            try:
                self.spin_until(future.done, timeout / tries, f"response of {client.srv_name}")
                return future.result()
            except AssertionError:
                client.remove_pending_request(future)
                if attempt == tries - 1:
                    raise
        raise AssertionError("unreachable")



@pytest.fixture
def ros(ros_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    """(start(params) -> Proc, Client) on the test's own domain; everything is stopped afterwards."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # for the in-process participant
    procs: list[NodeProcess] = []

    def start(params: dict[str, Any]) -> NodeProcess:
        log = tmp_path / f"sim{len(procs)}.log"
        proc = NodeProcess(_command(), PARAMS_FILE, params, ros_env, log, namespace)
        procs.append(proc)
        return proc

    namespace = f"/sim_test_{os.getpid()}_{next(_counter)}"
    client = Client(int(ros_env["ROS_DOMAIN_ID"]), "client", namespace)
    try:
        yield start, client
    finally:
        client.close()
        for proc in procs:
            proc.stop()
            print(f"--- {proc.log.name} ---\n{proc.log.read_text()[-3000:]}")  # shown when the test fails


def _latest_obs(client: Client) -> tuple[int, Image, Odometry, StepInfo]:
    """Newest depth image and the odometry and step_info with its stamp."""
    img = client.got["depth/image"][-1]
    key = stamp_ns(img.header.stamp)
    odom = next(m for m in reversed(client.got["odom"]) if stamp_ns(m.header.stamp) == key)
    info = next(m for m in reversed(client.got["step_info"]) if stamp_ns(m.header.stamp) == key)
    return key, img, odom, info


def _has_obs(client: Client, key: int | None = None) -> Callable[[], bool]:
    def ready() -> bool:
        imgs = client.got["depth/image"]
        if not imgs:
            return False
        k = stamp_ns(imgs[-1].header.stamp) if key is None else key
        if key is not None and not any(stamp_ns(m.header.stamp) == key for m in imgs):
            return False
        return any(stamp_ns(m.header.stamp) == k for m in client.got["odom"]) and any(
            stamp_ns(m.header.stamp) == k for m in client.got["step_info"])
    return ready


def _twist(key: int, v: float, w: float) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(key, NS)
    msg.twist.linear.x, msg.twist.angular.z = v, w
    return msg


def test_lockstep_steps_once_per_answer_resets_and_survives_bad_commands(ros) -> None:
    start, client = ros
    period = 0.2
    sim = start({"mode": "lockstep", "world": "env1", "seed": 7, "image_width": 40, "image_height": 24,
                 "control_period": period, "republish_timeout": 0.6, "max_steps": 50})
    for topic, msg_type in (("depth/image", Image), ("odom", Odometry), ("step_info", StepInfo),
                            ("depth/camera_info", CameraInfo), ("/clock", Clock)):
        client.record(msg_type, topic, reliable(50) if topic != "/clock" else 10)
    goals = client.record(PoseStamped, "goal", reliable(1, latched=True))
    cmd = client.node.create_publisher(TwistStamped, "cmd_vel", reliable(10))
    reset = client.node.create_client(Reset, "reset")

    client.spin_until(_has_obs(client), 40, "the first observation (depth, odom, step_info)")
    client.spin_until(lambda: goals and client.got["depth/camera_info"], 10, "goal and camera_info")
    key0, img, odom, info = _latest_obs(client)
    # depth image: 32FC1 metres, camera_optical, bytes of a float32 array
    assert (img.encoding, img.width, img.height, img.step, img.header.frame_id) == ("32FC1", 40, 24, 160,
                                                                                    "camera_optical")
    depth = np.frombuffer(bytes(img.data), dtype=np.float32).reshape(24, 40)
    assert np.isfinite(depth).all() and depth.min() > 0.0 and depth.max() <= 20.0 + 1e-5
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert abs(odom.pose.pose.position.z - 1.5) < 2.0 and abs(odom.pose.pose.position.x) < 5.0
    assert (info.step, info.episode_id, info.outcome) == (0, 0, StepInfo.OUTCOME_RUNNING)
    assert not (info.terminated or info.truncated) and info.reward == 0.0
    assert info.distance_to_goal > 10.0
    k = client.got["depth/camera_info"][-1].k
    assert k[0] == pytest.approx(20.0 / math.tan(math.radians(45.0))) and k[2] == pytest.approx(20.0)
    assert goals[-1].header.frame_id == "odom" and goals[-1].pose.position.x > 10.0

    # an answer with another stamp and a NaN answer are not steps; the observation is republished
    n_before = len(client.got["depth/image"])
    cmd.publish(_twist(key0 + 1, 1.0, 0.0))
    cmd.publish(_twist(key0, math.nan, 0.0))
    cmd.publish(_twist(key0, 1.0, math.inf))
    client.spin_for(1.0)
    client.spin_until(lambda: len(client.got["depth/image"]) > n_before, 5, "the republished observation")
    assert sim.alive(), sim.output()
    assert all(m.step == 0 for m in client.got["step_info"]), "a mismatched or NaN command made a step"
    assert {stamp_ns(m.header.stamp) for m in client.got["depth/image"]} == {key0}

    # each answer advances exactly one control period; the duplicate answer is ignored
    key, x_prev = key0, odom.pose.pose.position.x
    for step in range(1, 5):
        v = 50.0 if step == 4 else 1.5  # out of range: clipped to v_max (2 m/s), still a step
        cmd.publish(_twist(key, v, 0.0))
        cmd.publish(_twist(key, v, 0.0))
        client.spin_until(_has_obs(client, key + round(period * NS)), 10, f"observation of step {step}")
        key, img, odom, info = _latest_obs(client)
        assert info.step == step and info.episode_id == 0
        assert key == key0 + step * round(period * NS)
        assert info.reward != 0.0
        assert odom.pose.pose.position.x > x_prev and odom.twist.twist.linear.x > 0.0
        x_prev = odom.pose.pose.position.x
    assert odom.twist.twist.linear.x <= 2.0 + 0.2, "an out-of-range command was not clipped"
    client.spin_for(0.3)
    assert max(m.step for m in client.got["step_info"]) == 4, "a duplicate answer made an extra step"
    clocks = [stamp_ns(m.clock) for m in client.got["/clock"]]  # absolute topic: filter to our stamps
    ours = [c for c in clocks if key0 <= c <= key]
    assert ours[-1] == key and ours == sorted(ours) and key0 in ours

    # reset: an unknown world is rejected and the node keeps going; a valid one starts episode 1
    bad = client.call(reset, Reset.Request(world="no_such_world", obstacle_order="", seed=-1))
    assert not bad.accepted and "no_such_world" in bad.message and bad.episode_id == 0
    assert sim.alive(), sim.output()
    good = client.call(reset, Reset.Request(world="env2", obstacle_order="45231", seed=3))
    assert good.accepted and good.episode_id == 1 and "45231" in good.message, good.message
    bad = client.call(reset, Reset.Request(world="", obstacle_order="99999", seed=-1))
    assert not bad.accepted and "permutation" in bad.message and bad.episode_id == 1, bad.message
    client.spin_until(lambda: client.got["step_info"][-1].episode_id == 1, 10, "step 0 of episode 1")
    client.spin_until(_has_obs(client), 10, "observation of episode 1")
    key1, _, _, info = _latest_obs(client)
    assert info.step == 0 and info.reward == 0.0 and key1 > key
    client.spin_until(lambda: len(goals) >= 2, 10, "the new goal")
    cmd.publish(_twist(key1, 1.0, 0.2))
    client.spin_until(lambda: client.got["step_info"][-1].step == 1, 10, "step 1 of episode 1")
    assert sim.alive(), sim.output()

    # runtime parameter changes are validated: read-only and out-of-range values are refused
    setter = client.node.create_client(SetParameters, "sim_node/set_parameters")

    def set_param(name: str, value: ParameterValue) -> bool:
        result = client.call(setter, SetParameters.Request(parameters=[Parameter(name=name, value=value)]))
        return result.results[0].successful

    double = ParameterType.PARAMETER_DOUBLE
    assert set_param("republish_timeout", ParameterValue(type=double, double_value=2.0))
    assert not set_param("republish_timeout", ParameterValue(type=double, double_value=-1.0))
    assert not set_param("mode", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="realtime"))
    assert sim.alive(), sim.output()


def test_realtime_holds_commands_hovers_after_timeout_and_auto_resets(ros) -> None:
    start, client = ros
    steps = 80
    start({"mode": "realtime", "cmd_vel_stamped": False, "control_period": 0.05, "command_timeout": 0.5,
           "max_steps": steps, "auto_reset": True, "seed": 1, "image_width": 16, "image_height": 16})
    infos = client.record(StepInfo, "step_info", reliable(50))
    odoms = client.record(Odometry, "odom", reliable(50))
    images = client.record(Image, "depth/image", reliable(10))
    cmd = client.node.create_publisher(Twist, "cmd_vel", reliable(10))
    reset = client.node.create_client(Reset, "reset")
    client.spin_until(lambda: len(infos) >= 3 and images, 40, "realtime steps")
    # a fresh episode gives a known timeline (the steps run from start-up on, discovery takes a while)
    resp = client.call(reset, Reset.Request(world="", obstacle_order="", seed=2))  # no gust in 80 steps
    assert resp.accepted, resp.message
    episode = resp.episode_id
    client.spin_until(lambda: any(m.episode_id == episode for m in infos), 5, "the new episode")
    t_start = min(stamp_ns(m.header.stamp) for m in infos if m.episode_id == episode)
    assert abs(t_start / NS - time.time()) < 10.0, "realtime stamps are not near the wall clock"

    def x() -> float:
        return [m for m in odoms if stamp_ns(m.header.stamp) >= t_start][-1].pose.pose.position.x

    # no command: the steps go on and the drone hovers in place
    client.spin_for(0.2)
    x0 = x()
    n_steps = len({m.step for m in infos if m.episode_id == episode})
    client.spin_until(lambda: len({m.step for m in infos if m.episode_id == episode}) > n_steps + 5, 5,
                      "steps without a command")
    assert abs(x() - x0) < 0.05, "drone moved without a command"
    # one command is held for command_timeout. With max_accel 4 m/s^2 one 0.05 s step reaches at most
    # 0.2 m/s, so 1.0 m/s needs the command held for at least five steps. The test waits for it instead of
    # reading the speed after a fixed wall-clock spin: on a loaded machine the command arrives late.
    fly = Twist()
    fly.linear.x = 2.0
    x1 = x()
    cmd.publish(fly)
    n_before = len(odoms)

    def peak() -> float:
        return max((m.twist.twist.linear.x for m in odoms[n_before:]), default=0.0)

    client.spin_until(lambda: peak() > 1.0, 5, "the held command")
    # then it times out: zero velocity
    client.spin_until(lambda: abs(odoms[-1].twist.twist.linear.x) < 0.05, 5, "hover after command_timeout")
    assert peak() < 2.0 + 0.3, "the drone flew faster than commanded"
    assert x() > x1 + 0.3, "the held command did not keep the drone flying"
    assert all(m.episode_id == episode for m in infos if stamp_ns(m.header.stamp) >= t_start)
    # the episode ends on max_steps and the next one starts by itself
    client.spin_until(lambda: any(m.episode_id > episode for m in infos), 15, "the automatic reset")
    ended = [m for m in infos if m.episode_id == episode and m.truncated]
    assert ended, [(m.episode_id, m.step, m.outcome) for m in infos][-5:]
    assert ended and ended[0].step == steps and ended[0].outcome == StepInfo.OUTCOME_MAX_STEPS


def test_hostile_resets_all_get_a_reply_and_the_node_lives_on(ros, tmp_path: Path) -> None:
    """reset loads only shipped names, random[:seed], the node's own world file and .yaml files under
    world_dirs; binary, oversized, directory, non-world, traversal and symlink-escape requests are each
    answered with accepted=false and a reason that quotes nothing of the file."""
    secret, unread = "SECRET_TOKEN_c41d", "NEVER_READ_9e2b"  # in files under world_dirs / outside them
    worlds = tmp_path / "worlds"
    worlds.mkdir()
    good = worlds / "good.yaml"
    good.write_text((REPO_ROOT / "ros_ws/src/uav_sim/uav_sim/worlds/env3.yaml").read_text())
    outside = tmp_path / "outside.yaml"
    outside.write_text(f"{unread}: 1\n")
    (worlds / "escape.yaml").symlink_to(outside)
    (worlds / "binary.yaml").write_bytes(b"\x7fELF\x02\x01" + secret.encode() + b"\x00" * 256)
    (worlds / "huge.yaml").write_text("# " + "x" * (3 << 20) + "\n")
    (worlds / "other.yaml").write_text(f"{secret}: [1, 2, 3]\n")
    (worlds / "dir.yaml").mkdir()
    closed = (REPO_ROOT / "ros_ws/src/uav_sim/uav_sim/worlds/env1.yaml").read_text()
    (worlds / "closed.yaml").write_text(closed + "walls:\n  - {id: 8, x: 30.0, openings: []}\n")
    start, client = ros
    sim = start({"mode": "lockstep", "world": "env1", "image_width": 16, "image_height": 16,
                 "world_dirs": f"['{worlds}']"})
    reset = client.node.create_client(Reset, "reset")
    hostile = {
        "binary.yaml": "binary data", "huge.yaml": "more than the", "other.yaml": "unknown key",
        "dir.yaml": "not a regular file", "../outside.yaml": "outside the world_dirs",
        "escape.yaml": "outside the world_dirs", str(outside): "outside the world_dirs",
        "/etc/passwd": "unknown world", "closed.yaml": "wall 8", "x" * 4000: "longer than",
    }
    for name, needle in hostile.items():
        # a refused reset changes nothing, so it may be sent again if the first answer was lost
        resp = client.call(reset, Reset.Request(world=name, obstacle_order="", seed=-1), tries=3)
        assert not resp.accepted and resp.episode_id == 0, (name, resp.message)
        assert needle in resp.message and len(resp.message) < 500, resp.message
        assert secret not in resp.message and unread not in resp.message, resp.message
        assert sim.alive(), sim.output()
    bad_order = client.call(reset, Reset.Request(world="env2", obstacle_order="1; rm -rf /", seed=-1))
    assert not bad_order.accepted and "obstacle_order" in bad_order.message, bad_order.message
    ok = client.call(reset, Reset.Request(world="good.yaml", obstacle_order="", seed=4))
    assert ok.accepted and ok.episode_id == 1 and "good.yaml" in ok.message, ok.message
    again = client.call(reset, Reset.Request(world="random:7", obstacle_order="", seed=-1))
    assert again.accepted and again.episode_id == 2, again.message
    assert sim.alive(), sim.output()
    assert unread not in sim.output(), "a file outside world_dirs was read"


BAD_PARAMETERS = [
    ({"mode": "fast"}, "mode must be one of"),
    ({"world": "atlantis"}, "atlantis"),
    ({"image_width": 2}, "image_width"),
]


def test_bad_parameters_fail_clearly(ros_env: dict[str, str]) -> None:
    """The process: an invalid parameter is a fatal log line naming it and exit code 2 (dacsac_ros.spin
    run_node). Every case is checked in this process below."""
    params, needle = BAD_PARAMETERS[0]
    assert_process_refuses(_command(), params, needle, ros_env)


@pytest.mark.parametrize(("params", "needle"), BAD_PARAMETERS)
def test_bad_parameters_are_refused_by_the_constructor(ros_env: dict[str, str], params: dict[str, Any],
                                                       needle: str) -> None:
    """Each case on the same command line, given to a SimNode built in this process: its constructor
    raises what run_node reports as "invalid parameter: <the text>" with exit code 2 (the process test
    above), naming the parameter."""
    from uav_sim.sim_node import SimNode

    text = constructor_refusal(SimNode, int(ros_env["ROS_DOMAIN_ID"]), params)
    assert needle in text, text


def test_ros_io_odometry_twist_is_in_the_body_frame_and_camera_info_matches_the_caster() -> None:
    from uav_sim import ros_io
    from uav_sim.depth import CameraConfig
    from uav_sim.env import DroneState

    yaw, speed = 2.0, 1.5
    quat = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    state = DroneState(position=(3.0, -1.0, 1.5), orientation=quat,
                       linear_velocity=(speed * math.cos(yaw), speed * math.sin(yaw), 0.2), yaw_rate=0.3)
    odom = ros_io.odometry_msg(state, ros_io.time_from_ns(5 * NS + 7))
    twist = odom.twist.twist
    assert (twist.linear.x, twist.linear.y, twist.linear.z) == pytest.approx((speed, 0.0, 0.2), abs=1e-9)
    assert twist.angular.z == pytest.approx(0.3) and odom.pose.pose.orientation.z == pytest.approx(quat[2])
    assert stamp_ns(odom.header.stamp) == 5 * NS + 7
    # K projects each pixel's ray (uav_sim's corner sampling) onto that pixel's integer coordinates
    cam = CameraConfig(width=40, height=24, hfov_deg=70.0)
    k = ros_io.camera_info_msg(40, 24, 70.0, ros_io.time_from_ns(0)).k
    u = k[0] * cam.column_slopes() + k[2]
    v = k[4] * -cam.row_slopes() + k[5]  # optical y points down, the caster's row slope up
    assert u == pytest.approx(np.arange(40)) and v == pytest.approx(np.arange(24))
    assert list(ros_io.camera_config_info_msg(cam, ros_io.time_from_ns(0)).k) == pytest.approx(list(k))
    # a preset's pinhole K (d435 at 64 x 36: fx != fy) projects its rays the same way
    from uav_sim.cameras import PRESETS

    pin = PRESETS["d435"].render_config()
    kp = ros_io.camera_config_info_msg(pin, ros_io.time_from_ns(0)).k
    assert kp[0] != kp[4] and (kp[2], kp[5]) == pytest.approx((31.5, 17.5))
    assert kp[0] * pin.column_slopes() + kp[2] == pytest.approx(np.arange(64))
    assert kp[4] * -pin.row_slopes() + kp[5] == pytest.approx(np.arange(36))
    img = ros_io.depth_image_msg(np.arange(24 * 40, dtype=np.float32).reshape(1, 24, 40), odom.header.stamp)
    assert np.frombuffer(bytes(img.data), dtype=np.float32).reshape(24, 40)[3, 5] == 3 * 40 + 5
    names = ("running", "collision", "arrived", "height_overrun", "max_steps")
    codes = [ros_io.outcome_code(o) for o in names]
    assert codes == [StepInfo.OUTCOME_RUNNING, StepInfo.OUTCOME_COLLISION, StepInfo.OUTCOME_ARRIVED,
                     StepInfo.OUTCOME_HEIGHT_OVERRUN, StepInfo.OUTCOME_MAX_STEPS]
