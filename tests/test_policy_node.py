"""policy_node as a real process: answers by stamp, weight pushes, bad input, safety zeros, diagnostics.

The test process is the other ROS participant (its own rclpy context on the test's ROS_DOMAIN_ID,
localhost discovery). Weights are tiny actors made here with dacsac_policy.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy  # noqa: F401  (a missing rclpy or torch fails these tests instead of skipping them)
import torch
from dacsac_interfaces.msg import PolicyWeights, StepInfo
from dacsac_policy.networks import ActorConfig, EncoderConfig
from dacsac_policy.policy import Policy
from diagnostic_msgs.msg import DiagnosticArray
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
from sensor_msgs.msg import Image
from std_msgs.msg import Bool

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[1]
_counter = itertools.count()
PARAMS_FILE = REPO_ROOT / "ros_ws" / "src" / "dacsac_policy" / "config" / "policy_node.yaml"
CONFIG = ActorConfig(encoder=EncoderConfig(input_size=16, channels=(4, 4, 4, 4), feature_dim=8),
                     hidden_dim=16)


def _command() -> list[str]:
    return node_command("dacsac_policy", "policy_node")


def payload(seed: int, version: int) -> bytes:
    """A tiny actor with seeded random weights (biased so its speed output differs between seeds)."""
    torch.manual_seed(seed)
    policy = Policy(CONFIG, version=version)
    with torch.no_grad():
        for p in policy.actor.parameters():
            p.mul_(3.0)
    return policy.to_weights()


class Client(Participant):
    """The test's participant: sim side (depth, odom, goal), trainer side (weights); records cmd_vel."""

    def __init__(self, domain_id: int, name: str, namespace: str) -> None:
        super().__init__(domain_id, name, namespace)
        self.cmds: list[Any] = []
        self.diags: list[DiagnosticArray] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diags.append, 10)
        self.depth_pub = self.node.create_publisher(Image, "depth/image", reliable(10))
        self.odom_pub = self.node.create_publisher(Odometry, "odom", reliable(10))
        self.goal_pub = self.node.create_publisher(PoseStamped, "goal", reliable(1, latched=True))
        latched = reliable(1, latched=True)
        self.weights_pub = self.node.create_publisher(PolicyWeights, "policy/weights", latched)
        self.estop_pub = self.node.create_publisher(Bool, "emergency_stop", reliable(1, latched=True))
        self.key = 10 * NS
        self._listening = False

    def listen(self, stamped: bool) -> None:
        """Subscribe cmd_vel once, as TwistStamped or Twist (one participant cannot hold both types)."""
        if not self._listening:
            self.node.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", self.cmds.append,
                                          reliable(50))
            self._listening = True

    def answers(self, key: int) -> list[TwistStamped]:
        return [m for m in self.cmds if stamp_ns(m.header.stamp) == key]

    def next_key(self) -> int:
        self.key += NS // 4
        return self.key

    def publish_goal(self, x: float, y: float) -> None:
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation.w = 1.0
        self.goal_pub.publish(msg)

    def publish_weights(self, data: bytes, version: int, fmt: str = "safetensors/v1") -> None:
        self.weights_pub.publish(PolicyWeights(version=version, format=fmt, payload=data))

    def publish_odom(self, key: int, x: float = 2.0, y: float = 0.0, yaw: float = 0.0) -> None:
        msg = Odometry()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(key, NS)
        msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x, y, 1.5
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        self.odom_pub.publish(msg)

    def publish_depth(self, key: int, image: np.ndarray | None = None, **fields: Any) -> None:
        """32FC1 from `image` (default: a 48x64 corridor-like picture); `fields` override the message."""
        if image is None:
            image = np.linspace(1.0, 8.0, 64, dtype=np.float32)[None].repeat(48, axis=0)
        msg = Image()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(key, NS)
        msg.header.frame_id = "camera_optical"
        msg.height, msg.width = image.shape
        msg.encoding = "32FC1" if image.dtype == np.float32 else "16UC1"
        msg.step = image.shape[1] * image.dtype.itemsize
        msg.data = image.tobytes()
        for k, v in fields.items():
            setattr(msg, k, v)
        self.depth_pub.publish(msg)

    def first_answer(self, attempts: int = 6) -> TwistStamped:
        """ask() until one frame is answered: a loaded host may match the node's depth reader only after
        the first frames."""
        for attempt in range(attempts):
            try:
                return self.ask(timeout=5.0, what="a first answer")
            except AssertionError:
                if attempt == attempts - 1:
                    raise
        raise AssertionError("attempts must be >= 1")

    def ask(self, key: int | None = None, timeout: float = 10.0, what: str = "", **depth: Any
            ) -> TwistStamped:
        """Publish depth then odometry of one stamp; wait for the cmd_vel with that stamp."""
        key = self.next_key() if key is None else key
        self.publish_depth(key, **depth)
        self.publish_odom(key)
        self.spin_until(lambda: self.answers(key), timeout, what or f"cmd_vel stamped {key}")
        return self.answers(key)[0]



@pytest.fixture
def ros(ros_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # for the in-process participant
    procs: list[NodeProcess] = []
    namespace = f"/policy_test_{os.getpid()}_{next(_counter)}"
    client = Client(int(ros_env["ROS_DOMAIN_ID"]), "client", namespace)

    def start(params: dict[str, Any], **kwargs: Any) -> NodeProcess:
        client.listen(bool(params.get("cmd_vel_stamped", True)))
        command, params_file = kwargs.get("command") or _command(), kwargs.get("params_file", PARAMS_FILE)
        log = tmp_path / f"node{len(procs)}.log"
        proc = NodeProcess(command, params_file, params, ros_env, log, namespace)
        procs.append(proc)
        return proc

    try:
        yield start, client
    finally:
        client.close()
        for proc in procs:
            proc.stop()
            print(f"--- {proc.log.name} ---\n{proc.log.read_text()[-3000:]}")  # shown when the test fails


def is_zero(msg: TwistStamped) -> bool:
    t = msg.twist
    return t.linear.x == 0.0 and t.angular.z == 0.0


def diag_values(client: Client) -> dict[str, str]:
    """Values of the newest diagnostics of our policy_node (/diagnostics is absolute: filter by name)."""
    name = client.node.get_namespace() + "/policy_node"
    ours = [s for m in client.diags for s in m.status if s.hardware_id == name]
    return {kv.key: kv.value for kv in ours[-1].values} if ours else {}


def test_lockstep_answers_by_stamp_swaps_weights_and_survives_bad_input(ros) -> None:
    start, client = ros
    node = start({"mode": "lockstep", "deterministic": True, "max_speed": 1.8, "diagnostics_period": 0.2})
    client.publish_goal(50.0, 0.0)
    # discovery: the node answers as soon as it hears us; no weights yet -> zero velocity
    first = None
    deadline = time.monotonic() + 40
    while first is None and time.monotonic() < deadline:
        key = client.next_key()
        client.publish_depth(key)
        client.publish_odom(key)
        client.spin_for(0.3)
        first = next(iter(client.answers(key)), None)
    assert first is not None, "policy_node never answered: " + node.output()
    assert is_zero(first), "no weights loaded, yet a non-zero command"

    # weights arrive: actions come from the network, with the observation's stamp
    client.publish_weights(payload(seed=1, version=1), version=1)
    client.spin_until(lambda: diag_values(client).get("weight_version") == "1", 15, "weight version 1")
    a1 = client.ask()
    assert not is_zero(a1) and 0.0 < a1.twist.linear.x <= 1.8
    assert abs(a1.twist.angular.z) <= math.pi / 3 + 1e-6
    assert client.ask().twist == a1.twist, "deterministic policy gave two answers to one observation"

    # lockstep pairing: no answer before the odometry of the same stamp is there
    key = client.next_key()
    client.publish_depth(key)
    client.publish_odom(key + 1)
    client.spin_for(0.4)
    assert not client.answers(key), "answered a depth image without its odometry"
    client.publish_odom(key)
    client.spin_until(lambda: client.answers(key), 5, "the answer once odometry arrives")
    assert len(client.answers(key)) == 1

    # a push changes the actions; garbage or stale payloads are dropped and the old actor stays
    client.publish_weights(payload(seed=2, version=2), version=2)
    client.spin_until(lambda: diag_values(client).get("weight_version") == "2", 15, "weight version 2")
    a2 = client.ask()
    assert a2.twist != a1.twist, "a weight push did not change the actions"
    for data, fmt in ((b"\x00garbage" * 40, "safetensors/v1"), (payload(seed=3, version=1), "safetensors/v1"),
                      (payload(seed=3, version=9), "pickle")):
        client.publish_weights(data, version=3, fmt=fmt)
        client.spin_for(0.3)
        assert node.alive(), node.output()
        assert client.ask().twist == a2.twist, f"a bad payload ({fmt}) replaced the weights"
    client.spin_until(lambda: int(diag_values(client).get("weights_rejected", 0)) >= 3, 5, "3 rejections")

    # bad images: zero velocity with the image's stamp, node alive
    bad_images = {
        "wrong step": {"step": 10},
        "size mismatch": {"height": 50},
        "unknown encoding": {"encoding": "rgb8"},
        "empty data": {"data": b""},
        "no pixels": {"data": b"", "height": 0, "width": 0, "step": 0},
    }
    for what, fields in bad_images.items():
        key = client.next_key()
        client.publish_depth(key, **fields)  # answered at once: there is nothing to pair
        client.spin_until(lambda key=key: client.answers(key), 5, f"the answer to an image with {what}")
        assert is_zero(client.answers(key)[0]), f"image with {what} gave a non-zero command"
        assert node.alive(), node.output()
    # 16UC1 millimetres at another resolution, with NaN-free zeros meaning no return, works
    mm = (np.linspace(1000, 8000, 20)[None].repeat(15, axis=0)).astype(np.uint16)
    mm[0, :5] = 0
    assert not is_zero(client.ask(image=mm, what="the answer to a 20x15 16UC1 image"))
    # REP 118 invalid pixels are never free space: a blind camera gets zero velocity
    nan_img = np.full((48, 64), np.nan, dtype=np.float32)
    assert is_zero(client.ask(image=nan_img, what="the answer to an all-NaN image"))
    holes = np.linspace(1.0, 8.0, 64, dtype=np.float32)[None].repeat(48, axis=0)
    holes[:, ::2] = 0.0  # half the pixels "no return": more than max_invalid_fraction 0.4
    assert is_zero(client.ask(image=holes, what="the answer to a half-invalid image"))
    holes[:, ::2] = holes[:, 1::2]
    holes[::4, :] = 0.0  # a quarter invalid: flown, holes filled from their neighbours
    assert not is_zero(client.ask(image=holes, what="the answer to a quarter-invalid image"))
    far = np.full((48, 64), np.inf, dtype=np.float32)  # nothing within range at all: blind too
    assert is_zero(client.ask(image=far, what="the answer to an all-+Inf image"))
    client.spin_until(lambda: int(diag_values(client).get("blind_frames", 0)) >= 3, 5, "3 blind frames")

    # emergency stop: zero until released
    client.estop_pub.publish(Bool(data=True))
    client.spin_until(lambda: diag_values(client).get("emergency_stop") == "true", 5, "estop engaged")
    assert is_zero(client.ask())
    client.estop_pub.publish(Bool(data=False))
    client.spin_until(lambda: diag_values(client).get("emergency_stop") == "false", 5, "estop released")
    assert client.ask().twist == a2.twist
    # a fresh observation is an inference; the diagnostics period that holds it reports its latency
    n_diags = len(client.diags)
    client.ask()
    client.spin_until(lambda: len(client.diags) > n_diags and int(diag_values(client).get(
        "inferences_in_period", 0)) >= 1, 5, "diagnostics of a period with an inference")
    values = diag_values(client)
    assert 0.0 < float(values["inference_latency_ms_mean"]) <= float(values["inference_latency_ms_max"]) < 5e3
    assert node.alive(), node.output()


def test_realtime_checkpoint_stale_depth_gives_zero(ros, tmp_path: Path) -> None:
    start, client = ros
    ckpt = tmp_path / "actor.safetensors"
    ckpt.write_bytes(payload(seed=4, version=7))
    node = start({"mode": "realtime", "checkpoint": str(ckpt), "depth_timeout": 0.4, "watchdog_period": 0.1,
                  "diagnostics_period": 0.2, "deterministic": False, "seed": 3})
    client.publish_goal(50.0, 0.0)

    def now_key() -> int:
        return time.time_ns()

    # realtime: fresh depth (stamped now) with the newest odometry is answered at once
    client.publish_odom(now_key())
    answered = None
    deadline = time.monotonic() + 40
    while answered is None and time.monotonic() < deadline:
        key = now_key()
        client.publish_odom(key)
        client.publish_depth(key)
        client.spin_for(0.1)
        answered = next((m for m in client.answers(key) if not is_zero(m)), None)
    assert answered is not None, "no non-zero answer to fresh depth: " + node.output()
    assert diag_values(client).get("weight_version") in (None, "7")
    # stochastic: two answers to the same picture differ
    k1, k2 = now_key(), now_key() + 1
    client.publish_depth(k1)
    client.publish_depth(k2)
    client.spin_until(lambda: client.answers(k1) and client.answers(k2), 5, "two stochastic answers")
    assert client.answers(k1)[0].twist != client.answers(k2)[0].twist
    client.publish_depth(k1)  # a republished observation: the same action, not a new sample
    client.spin_until(lambda: len(client.answers(k1)) == 2, 5, "the answer to the republished image")
    assert client.answers(k1)[1].twist == client.answers(k1)[0].twist
    # an old image is answered with zero
    old = now_key() - 5 * NS
    client.publish_depth(old)
    client.spin_until(lambda: client.answers(old), 5, "the answer to an old image")
    assert is_zero(client.answers(old)[0])
    # no depth at all for longer than depth_timeout: the watchdog publishes zero velocity
    n = len(client.cmds)
    client.spin_until(lambda: len(client.cmds) >= n + 2, 5, "the watchdog's zero velocity")
    assert all(is_zero(m) for m in client.cmds[n:]), "a non-zero command while depth is stale"
    client.spin_until(lambda: diag_values(client).get("weight_version") == "7", 5, "diagnostics")
    assert node.alive(), node.output()


def test_plain_twist_limits_and_lockstep_answer_waits_for_the_goal(ros, tmp_path: Path) -> None:
    start, client = ros
    ckpt = tmp_path / "actor.safetensors"
    ckpt.write_bytes(payload(seed=5, version=1))
    limits = {"max_speed": 0.55, "max_yaw_rate": 0.05}
    raw = Policy.from_weights(ckpt.read_bytes()).act(
        np.linspace(1.0, 8.0, 64, dtype=np.float32)[None].repeat(48, axis=0), (1.0, 0.0))
    assert raw[0] > limits["max_speed"] and abs(raw[1]) > limits["max_yaw_rate"], "actor too tame for limits"
    node = start({"checkpoint": str(ckpt), "cmd_vel_stamped": False, "diagnostics_period": 0.2, **limits})
    twists = client.cmds
    client.spin_until(lambda: diag_values(client), 40, "the node's diagnostics")
    for _ in range(3):  # observations before the latched goal: no zero-command step, the answer waits
        key = client.next_key()
        client.publish_depth(key)
        client.publish_odom(key)
        client.spin_for(0.2)
    assert not twists, "answered before the goal was known"
    client.publish_goal(50.0, 0.0)
    client.spin_until(lambda: twists, 10, "the answer once the goal arrives")
    client.spin_for(0.3)
    assert len(twists) == 1 and twists[0].linear.x > 0.0, twists
    assert twists[0].linear.x == pytest.approx(0.55) and abs(twists[0].angular.z) == pytest.approx(0.05)
    assert node.alive()


def test_discrete_actor_publishes_the_twist_of_its_own_table(ros, tmp_path: Path) -> None:
    """A categorical actor's index goes out as the (v, yaw rate) of the table in its payload (the one it
    was trained with), not as any node parameter; a later payload with another table is refused."""
    start, client = ros
    table = ((1.5, 0.0), (1.0, 0.5), (1.0, -0.5))
    cfg = ActorConfig(encoder=CONFIG.encoder, hidden_dim=16, kind="categorical", n_actions=3)
    torch.manual_seed(3)
    policy = Policy(cfg, version=1, discrete_actions=table)
    ckpt = tmp_path / "discrete.safetensors"
    ckpt.write_bytes(policy.to_weights())
    image = np.linspace(1.0, 8.0, 64, dtype=np.float32)[None].repeat(48, axis=0)
    index = Policy.from_weights(ckpt.read_bytes()).act(image, (1.0, 0.0))
    node = start({"checkpoint": str(ckpt), "deterministic": True, "diagnostics_period": 0.2})
    client.publish_goal(50.0, 0.0)
    client.spin_until(lambda: diag_values(client), 40, "the node's diagnostics")
    answer = client.ask()
    assert (answer.twist.linear.x, answer.twist.angular.z) == table[index]
    other = Policy(cfg, version=2, state_dict=policy.actor.state_dict(), discrete_actions=table[::-1])
    client.publish_weights(other.to_weights(), version=2)
    client.spin_until(lambda: diag_values(client).get("weights_rejected") == "1", 10, "the refusal")
    assert "another discrete action table" in node.output()
    again = client.ask()
    assert (again.twist.linear.x, again.twist.angular.z) == table[index]
    assert node.alive(), node.output()


def test_classified_actor_publishes_table_twists_and_its_own_output(ros, tmp_path: Path) -> None:
    """A classified actor (dacsac_policy.classified): cmd_vel is only ever the payload table's entry that
    its score u names (dead band of the payload), and u itself goes out on policy/action with the same
    stamp, what the ROS trainer learns. Sampling (deterministic false) so that u covers the classes."""
    from dacsac_policy.classified import classify
    from geometry_msgs.msg import Vector3Stamped

    start, client = ros
    table = ((1.5, 0.0), (1.0, 0.5), (1.0, -0.5))
    cfg = ActorConfig(encoder=CONFIG.encoder, hidden_dim=16, action_low=(-1.0,), action_high=(1.0,))
    torch.manual_seed(3)
    policy = Policy(cfg, version=1, discrete_actions=table, classified=0.25)
    with torch.no_grad():
        policy.actor.log_std.bias.fill_(0.5)  # wide samples: every class is drawn
    ckpt = tmp_path / "classified.safetensors"
    ckpt.write_bytes(policy.to_weights())
    scores: list[Any] = []
    client.node.create_subscription(Vector3Stamped, "policy/action", scores.append, reliable(50))
    start({"checkpoint": str(ckpt), "deterministic": False, "diagnostics_period": 0.2})
    client.publish_goal(50.0, 0.0)
    client.spin_until(lambda: diag_values(client), 40, "the node's diagnostics")
    client.first_answer()
    keys = [stamp_ns(client.ask().header.stamp) for _ in range(30)]
    client.spin_until(lambda: set(keys) <= {stamp_ns(m.header.stamp) for m in scores}, 10,
                      "an actor output for every answer")
    by_stamp = {stamp_ns(m.header.stamp): m.vector.x for m in scores}
    named = []
    for key in keys:
        twist = client.answers(key)[0].twist
        u = by_stamp[key]
        assert -1.0 <= u <= 1.0
        named.append(classify(u, 0.25))
        assert (twist.linear.x, twist.angular.z) == table[named[-1]], (u, twist)
    assert set(named) == {0, 1, 2}, named


def test_command_state_actor_reads_the_twist_it_last_published(ros, tmp_path: Path) -> None:
    """An actor whose state_layout is heading_command gets (cos, sin, v, w) with (v, w) the twist the node
    last published on cmd_vel, as the training env gives it the command flown in the step before."""
    start, client = ros
    enc = EncoderConfig(input_size=16, channels=(4, 4, 4, 4), feature_dim=8, state_layout="heading_command",
                        state_dim=4)
    torch.manual_seed(5)
    policy = Policy(ActorConfig(encoder=enc, hidden_dim=16), version=1)
    with torch.no_grad():
        for p in policy.actor.parameters():
            p.mul_(3.0)
    ckpt = tmp_path / "command_state.safetensors"
    ckpt.write_bytes(policy.to_weights())
    local = Policy.from_weights(ckpt.read_bytes())
    image = np.linspace(1.0, 8.0, 64, dtype=np.float32)[None].repeat(48, axis=0)
    start({"checkpoint": str(ckpt), "deterministic": True, "diagnostics_period": 0.2})
    client.publish_goal(50.0, 0.0)  # odometry at (2, 0) facing +x: heading state (1, 0)
    client.spin_until(lambda: diag_values(client), 40, "the node's diagnostics")
    client.first_answer()
    time.sleep(0.5)  # every answer to the retries is in
    last = client.cmds[-1].twist
    prev, used_command = (last.linear.x, last.angular.z), False
    for _ in range(6):
        twist = client.ask().twist
        expected = local.act(image, (1.0, 0.0, *prev))
        assert (twist.linear.x, twist.angular.z) == pytest.approx(tuple(float(x) for x in expected), abs=1e-5)
        used_command |= not np.allclose(local.act(image, (1.0, 0.0, 0.0, 0.0)), expected, atol=1e-4)
        prev = (twist.linear.x, twist.angular.z)
    assert used_command  # the previous command changed an answer: the state is not the heading alone


def test_closed_loop_with_sim_node(ros, tmp_path: Path) -> None:
    """sim_node and policy_node in lockstep: every step answers the previous observation's stamp."""
    start, client = ros
    ckpt = tmp_path / "actor.safetensors"
    ckpt.write_bytes(payload(seed=6, version=1))
    sim_cmd = node_command("uav_sim", "sim_node")
    period_ns = NS // 4
    sim = start({"image_width": 32, "image_height": 32, "seed": 0, "auto_reset": True, "max_steps": 30},
                command=sim_cmd, params_file=REPO_ROOT / "ros_ws/src/uav_sim/config/sim_node.yaml")
    policy = start({"checkpoint": str(ckpt), "deterministic": False, "seed": 1})
    infos: list[StepInfo] = []
    client.node.create_subscription(StepInfo, "step_info", infos.append, reliable(50))
    client.spin_until(lambda: len(infos) >= 5 and len(client.cmds) >= 5, 60, "the loop to run")
    n0, t0 = len(infos), time.monotonic()
    client.spin_for(2.0)
    rate = (len(infos) - n0) / (time.monotonic() - t0)
    print(f"lockstep sim_node + policy_node (32x32, tiny actor): {rate:.0f} steps/s")
    assert rate > 5.0
    first = min(stamp_ns(m.header.stamp) for m in client.cmds)  # cmd_vel may have matched after step_info
    # step k is the effect of the cmd_vel stamped with observation k - 1. The two topics come from two
    # writers with no order between them, so the last steps' commands may still be on their way to us.
    needed = {stamp_ns(i.header.stamp) - period_ns: i.step for i in infos[n0:]
              if i.step > 0 and stamp_ns(i.header.stamp) - period_ns > first}

    def missing() -> list[int]:
        answered = {stamp_ns(m.header.stamp) for m in client.cmds}
        return sorted(step for key, step in needed.items() if key not in answered)

    # At 100+ steps/s a test participant on a loaded host can lose a sample to the policy's reliable
    # KEEP_LAST(10) writer history even though the simulator got it (it steps on nothing else): wait
    # for the stragglers, then allow a few lost ones. A policy that answered with other stamps, or a
    # simulator that stepped without commands, leaves most steps without their command.
    deadline = time.monotonic() + 5
    while missing() and time.monotonic() < deadline:
        client.spin_for(0.1)
    assert len(needed) > 20 and len(missing()) <= 0.1 * len(needed), (
        f"{len(missing())} of {len(needed)} steps without the cmd_vel of their observation: {missing()[:10]}")
    assert any(m.episode_id > 0 for m in infos), "no automatic reset after max_steps"
    assert not any(is_zero(m) for m in client.cmds), "zero commands in a healthy loop"
    assert sim.alive() and policy.alive()


def test_mode_validation() -> None:
    from dacsac_policy.node_params import validate_parameters

    assert "mode must be one of" in (validate_parameters({"mode": "fast"}) or "")
    assert validate_parameters({"mode": "realtime"}) is None


BAD_PARAMETERS = [
    ({"checkpoint": "/nonexistent/actor.pt"}, "does not exist"),
    ({"max_speed": -1.0}, "max_speed"),  # outside its descriptor's range
]


def test_bad_parameters_fail_clearly(ros_env: dict[str, str]) -> None:
    """The process: an invalid parameter is a fatal log line naming it and exit code 2 (dacsac_ros.spin
    run_node). Every case is checked in this process below."""
    params, needle = BAD_PARAMETERS[0]
    assert_process_refuses(_command(), params, needle, ros_env)


@pytest.mark.parametrize(("params", "needle"), BAD_PARAMETERS)
def test_bad_parameters_are_refused_by_the_constructor(ros_env: dict[str, str], params: dict[str, Any],
                                                       needle: str) -> None:
    """Each case on the same command line, given to a PolicyNode built in this process: its constructor
    raises what run_node reports as "invalid parameter: <the text>" with exit code 2 (the process test
    above), naming the parameter."""
    from dacsac_policy.policy_node import PolicyNode

    threads = torch.get_num_threads()  # the constructor sets torch_threads for the node's process
    try:
        text = constructor_refusal(PolicyNode, int(ros_env["ROS_DOMAIN_ID"]), params)
    finally:
        torch.set_num_threads(threads)
    assert needle in text, text


def _camera_info(width: int, height: int, hfov_deg: float, key: int) -> Any:
    from sensor_msgs.msg import CameraInfo

    msg = CameraInfo()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(key, NS)
    msg.header.frame_id = "camera_optical"
    msg.width, msg.height = width, height
    f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2)
    msg.k = [f, 0.0, width / 2, 0.0, f, height / 2, 0.0, 0.0, 1.0]
    return msg


def test_best_effort_driver_camera_info_and_stale_odometry(ros, tmp_path: Path) -> None:
    """A RealSense-style driver: 16UC1 640x480, best effort (REP 2003 sensor data QoS), camera_info of
    a 110 deg camera; the node crops to the actor's 90 x 90 deg, answers, and stops on stale odometry
    or a camera narrower than training."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo

    start, client = ros
    ckpt = tmp_path / "actor.safetensors"
    ckpt.write_bytes(payload(seed=4, version=7))
    node = start({"mode": "realtime", "checkpoint": str(ckpt), "odom_timeout": 0.3, "depth_timeout": 0.5,
                  "require_camera_info": True, "fov_tolerance_deg": 0.0, "diagnostics_period": 0.2})
    depth_pub = client.node.create_publisher(Image, "depth/image", qos_profile_sensor_data)
    info_pub = client.node.create_publisher(CameraInfo, "depth/camera_info", qos_profile_sensor_data)
    odom_pub = client.node.create_publisher(Odometry, "odom", qos_profile_sensor_data)
    client.odom_pub = odom_pub  # publish_odom() now goes out best effort
    client.publish_goal(50.0, 0.0)
    mm = np.linspace(800, 9000, 640, dtype=np.float32)[None].repeat(480, axis=0).astype(np.uint16)
    mm[200:260, 300:360] = 0  # a hole, as stereo cameras leave

    def frame(key: int, hfov: float = 110.0, odom: bool = True) -> None:
        info_pub.publish(_camera_info(640, 480, hfov, key))
        if odom:
            client.publish_odom(key)
        msg = Image()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(key, NS)
        msg.height, msg.width, msg.encoding, msg.step = 480, 640, "16UC1", 1280
        msg.data = mm.tobytes()
        depth_pub.publish(msg)

    answered = None
    deadline = time.monotonic() + 40
    while answered is None and time.monotonic() < deadline:
        key = time.time_ns()
        frame(key)
        client.spin_for(0.1)
        answered = next((m for m in client.answers(key) if not is_zero(m)), None)
    assert answered is not None, "a best-effort driver got no command: " + node.output()
    client.spin_until(lambda: diag_values(client).get("camera_crop", "none") != "none", 5, "the crop")
    f = 320 / math.tan(math.radians(55))  # 90 deg of 110: columns 320 -+ f, rows 240 -+ f (94 deg tall)
    assert diag_values(client)["camera_crop"] == (
        f"rows {round(240 - f)}:{round(240 + f)} cols {round(320 - f)}:{round(320 + f)}")
    assert diag_values(client)["sensor_qos"] == "best_effort"

    # odometry stops, depth keeps coming: zero velocity once odom_timeout has passed
    # (commands stamped after the last odometry: answers to the frames without it, and the watchdog's
    # zeros; a loaded host may deliver the answer to the last frame with odometry late, so it is left out)
    last_odom = time.time_ns()
    frame(last_odom)
    client.spin_for(0.45)
    deadline = time.monotonic() + 10
    while len(late := [m for m in client.cmds if stamp_ns(m.header.stamp) > last_odom]) < 3:
        assert time.monotonic() < deadline, "no command after odometry stopped: " + node.output()
        frame(time.time_ns(), odom=False)
        client.spin_for(0.05)
    assert all(is_zero(m) for m in late), "commands kept coming without odometry"
    # stale_odom counts frames answered zero for it; best effort may drop big frames on a busy host
    # (then the watchdog sends the zeros, uncounted), so frames keep coming until one is counted
    deadline = time.monotonic() + 10
    while int(diag_values(client).get("stale_odom", 0)) == 0:
        assert time.monotonic() < deadline, "no frame was counted as stale_odom: " + node.output()
        frame(time.time_ns(), odom=False)
        client.spin_for(0.1)

    # a camera narrower than training (70 deg) is refused: zero velocity and an ERROR diagnostic
    info_pub.publish(_camera_info(640, 480, 70.0, time.time_ns()))
    client.spin_until(lambda: "narrower" in diag_values(client).get("camera_error", ""), 5, "camera error")
    # best effort may drop large frames on a busy host, and an answer may come after the next frame
    # went out: frames keep coming until three have been answered, then every answer must be zero
    keys: list[int] = []
    deadline = time.monotonic() + 15
    while sum(1 for k in keys if client.answers(k)) < 3:
        assert time.monotonic() < deadline, f"{len(keys)} narrow frames, < 3 answered: " + node.output()
        keys.append(time.time_ns())
        frame(keys[-1], hfov=70.0)
        client.spin_for(0.1)
    got = [m for k in keys for m in client.answers(k)]
    assert all(is_zero(m) for m in got), "the narrow camera was flown"
    # the count arrives with the next diagnostics message (every 0.2 s), not with the commands
    client.spin_until(lambda: int(diag_values(client).get("fov_refused", 0)) >= 1, 5, "fov_refused count")
    assert node.alive(), node.output()


def test_large_image_profile_answers_every_best_effort_frame(ros_env: dict[str, str], tmp_path: Path) -> None:
    """drone.yaml + the shipped Fast DDS profile against a best-effort 640x480 16UC1 driver
    (dacsac bench drone, its own process: Fast DDS reads the profile once per process): every frame
    is answered, non-zero. (That Fast DDS defaults lose such frames in fragments depends on the host's
    socket buffers: docs/real_drone.md measures it with `dacsac bench drone --dds-profile ''`, a test
    does not assert it.)"""
    import json

    def bench(*extra: str) -> dict[str, Any]:
        out = tmp_path / f"bench{len(extra)}.json"
        cmd = [sys.executable, "-m", "dacsac_trainer.cli", "bench", "drone", "--seconds", "2", "--rate", "10",
               "--json", str(out), *extra]
        res = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=180)
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
        return json.loads(out.read_text())

    shipped = bench()
    assert shipped["dds_profile"].endswith("fastdds_large_images.xml")
    assert shipped["frames_answered"] == shipped["frames_published"] == shipped["nonzero_answers"], shipped
    assert shipped["zero_after_depth_stop_s"] is not None and shipped["zero_after_odom_stop_s"] is not None
    # the bound of the flight profile is 0.35 s (timeout + watchdog period); allow a loaded CI machine more
    assert shipped["zero_after_depth_stop_s"] < 1.0 and shipped["zero_after_odom_stop_s"] < 1.0, shipped
