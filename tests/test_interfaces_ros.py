"""dacsac_interfaces types cross a real DDS link between two separate processes."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

SERVER = textwrap.dedent(
    """
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    from dacsac_interfaces.msg import PolicyWeights, StepInfo
    from dacsac_interfaces.srv import Reset

    rclpy.init()
    node = Node("iface_server")
    latched = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    info_pub = node.create_publisher(StepInfo, "step_info", 10)
    weights_pub = node.create_publisher(PolicyWeights, "policy/weights", latched)
    weights_pub.publish(PolicyWeights(version=7, format="safetensors/v1", payload=bytes(range(256)) * 4))

    def on_reset(request, response):
        response.accepted = request.world == "env2" and request.obstacle_order == "45231"
        response.episode_id = 100 + request.seed
        response.message = "reset " + request.world
        return response

    node.create_service(Reset, "reset", on_reset)
    count = [0]

    def tick():
        count[0] += 1
        info_pub.publish(StepInfo(episode_id=3, step=count[0], reward=-0.25, terminated=False,
                                  truncated=True, outcome=StepInfo.OUTCOME_MAX_STEPS, distance_to_goal=12.5))

    node.create_timer(0.05, tick)
    rclpy.spin(node)
    """
)

CLIENT = textwrap.dedent(
    """
    import json, time
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    from dacsac_interfaces.msg import PolicyWeights, StepInfo
    from dacsac_interfaces.srv import Reset

    rclpy.init()
    node = Node("iface_client")
    got = {}
    latched = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(StepInfo, "step_info", lambda m: got.setdefault("info", m), 10)
    node.create_subscription(PolicyWeights, "policy/weights", lambda m: got.setdefault("weights", m), latched)
    client = node.create_client(Reset, "reset")
    deadline = time.monotonic() + 40
    def ready():
        return "info" in got and "weights" in got and client.service_is_ready()
    while time.monotonic() < deadline and not ready():
        rclpy.spin_once(node, timeout_sec=0.1)
    future = client.call_async(Reset.Request(world="env2", obstacle_order="45231", seed=5))
    while time.monotonic() < deadline and not future.done():
        rclpy.spin_once(node, timeout_sec=0.1)
    info, weights, resp = got.get("info"), got.get("weights"), future.result() if future.done() else None
    print(json.dumps({
        "info": None if info is None else [info.episode_id, info.reward, info.truncated, info.outcome,
                                           info.distance_to_goal],
        "weights": None if weights is None
        else [weights.version, weights.format, bytes(weights.payload).hex()],
        "reset": None if resp is None else [resp.accepted, resp.episode_id, resp.message],
    }))
    """
)


def test_custom_types_round_trip_between_processes(ros_env: dict[str, str]) -> None:
    server = subprocess.Popen(
        [sys.executable, "-c", SERVER], env=ros_env, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )
    try:
        client = subprocess.run([sys.executable, "-c", CLIENT], env=ros_env, capture_output=True, text=True,
                                timeout=90)
    finally:
        server.terminate()
        server_out = server.communicate(timeout=30)[0]
    assert client.returncode == 0, client.stderr + server_out
    result = json.loads(client.stdout.strip().splitlines()[-1])
    assert result["info"] == [3, -0.25, True, 4, 12.5]
    assert result["weights"] == [7, "safetensors/v1", (bytes(range(256)) * 4).hex()]
    assert result["reset"] == [True, 105, "reset env2"]
