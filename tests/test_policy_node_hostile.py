"""policy_node against hostile policy/weights payloads: each is dropped (counted, logged), the node
stays alive, keeps answering with zero velocity, and a valid payload afterwards is still taken."""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import pytest
import rclpy  # noqa: F401  (a missing rclpy fails this test instead of skipping it)
from dacsac_interfaces.msg import PolicyWeights
from dacsac_policy.networks import Actor, ActorConfig, EncoderConfig
from dacsac_policy.policy import Policy
from dacsac_policy.weights import encode_weights
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from node_procs import NS, NodeProcess, Participant, node_command, reliable, stamp_ns
from sensor_msgs.msg import Image

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = REPO_ROOT / "ros_ws" / "src" / "dacsac_policy" / "config" / "policy_node.yaml"
SMALL = ActorConfig(encoder=EncoderConfig(input_size=16, channels=(4, 4, 4, 4), feature_dim=8), hidden_dim=16)


def _with_config(config: dict) -> bytes:
    return encode_weights(Actor(SMALL).state_dict(), {"version": 1, "config": config})


def _hostile() -> dict[str, bytes]:
    cfg = SMALL.to_dict()
    big = ActorConfig(encoder=EncoderConfig(input_size=512, channels=(1024,) * 4, feature_dim=8192),
                      hidden_dim=8192).to_dict()
    header = json.dumps({"__metadata__": {"format": "safetensors/v1", "version": "1"},
                         "t": {"dtype": "F32", "shape": [10**9], "data_offsets": [0, 4 * 10**9]}}).encode()
    return {
        "absurd channels": _with_config({**cfg, "encoder": {**cfg["encoder"], "channels": [10**6, 4, 4, 4]}}),
        "absurd image size": _with_config({**cfg, "encoder": {**cfg["encoder"], "input_size": 10**5}}),
        "absurd layer count": _with_config({**cfg, "encoder": {**cfg["encoder"], "channels": [4] * 500}}),
        "config larger than its tensors": _with_config(big),
        "tensor larger than the payload": struct.pack("<Q", len(header)) + header + bytes(64),
        "header length past the end": struct.pack("<Q", 2**62) + b"{}",
        "garbage": os.urandom(4096),
    }


def test_hostile_weight_payloads_are_dropped_and_the_node_lives_on(ros_env, tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    namespace = f"/policy_hostile_{os.getpid()}"
    client = Participant(int(ros_env["ROS_DOMAIN_ID"]), "client", namespace)
    cmds: list[TwistStamped] = []
    diags: list[DiagnosticArray] = []
    client.node.create_subscription(TwistStamped, "cmd_vel", cmds.append, reliable(50))
    client.node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    depth_pub = client.node.create_publisher(Image, "depth/image", reliable(10))
    odom_pub = client.node.create_publisher(Odometry, "odom", reliable(10))
    weights_pub = client.node.create_publisher(PolicyWeights, "policy/weights", reliable(1, latched=True))
    proc = NodeProcess(node_command("dacsac_policy", "policy_node"), PARAMS_FILE,
                       {"mode": "lockstep", "sensor_qos": "reliable", "diagnostics_period": 0.2}, ros_env,
                       tmp_path / "policy.log", namespace)
    key = [10 * NS]

    def values() -> dict[str, str]:
        name = namespace + "/policy_node"
        ours = [s for m in diags for s in m.status if s.hardware_id == name]
        return {kv.key: kv.value for kv in ours[-1].values} if ours else {}

    def ask() -> TwistStamped:
        key[0] += NS // 4
        k = key[0]
        img = Image(height=16, width=16, encoding="32FC1", step=64, data=bytes(struct.pack("<f", 4.0)) * 256)
        img.header.stamp.sec, img.header.stamp.nanosec = divmod(k, NS)
        odom = Odometry()
        odom.header.stamp = img.header.stamp
        odom.pose.pose.position.z, odom.pose.pose.orientation.w = 1.5, 1.0
        depth_pub.publish(img)
        odom_pub.publish(odom)
        client.spin_until(lambda: any(stamp_ns(m.header.stamp) == k for m in cmds), 20, f"cmd_vel {k}")
        return next(m for m in cmds if stamp_ns(m.header.stamp) == k)

    try:
        client.spin_until(lambda: bool(values()), 40, "the node's diagnostics")
        for i, (what, data) in enumerate(_hostile().items(), start=1):
            weights_pub.publish(PolicyWeights(version=i, format="safetensors/v1", payload=data))
            client.spin_until(lambda i=i: int(values().get("weights_rejected", 0)) >= i, 20,
                              f"the drop of a payload with {what}")
            assert proc.alive(), proc.output()
            answer = ask()
            assert answer.twist.linear.x == 0.0 and answer.twist.angular.z == 0.0, what
        assert values().get("weights_accepted") == "0" and values().get("weight_version") == "none"
        weights_pub.publish(PolicyWeights(version=99, format="safetensors/v1",
                                          payload=Policy(SMALL, version=99).to_weights()))
        client.spin_until(lambda: values().get("weight_version") == "99", 20, "the valid payload")
        assert proc.alive(), proc.output()
    finally:
        client.close()
        proc.stop()
        print(f"--- policy.log ---\n{(tmp_path / 'policy.log').read_text()[-3000:]}")
