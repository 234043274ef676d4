"""The whole real-drone chain as processes, and the operator's side of it, for fly-mavlink and tests.

Chain starts, each in its own process group (dacsac_trainer's Supervisor), on the caller's ROS domain:
  vehicle   dacsac_drone vehicle_node: the simulated PX4 / ArduPilot vehicle in a uav_sim world with its
            RealSense-style depth driver (MAVLink to the bridge and to the pilot on 127.0.0.1 only)
  policy    dacsac_policy policy_node with dacsac_bringup/config/drone.yaml and the checkpoint, its
            depth/image and depth/camera_info remapped to the driver's realsense-ros >= 4.54 names
  bridge    dacsac_drone mavlink_bridge with drone.yaml (udpin on the vehicle's port)
  mission   dacsac_drone mission_node
Operator (in this process) is a ROS node on a spinning thread with what the tests and fly-mavlink need:
the bridge's enable, sim/reset, sim/cut_link, sim/camera_pause, mission/reset and its parameters, and
the newest sim/status, mission/state, bridge diagnostics and when the policy last sent a live
(non-zero) cmd_vel. Every wait is for an event, with a timeout.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from dacsac_trainer.launcher.config import ProcessSpec
from dacsac_trainer.launcher.supervise import Child, Supervisor, child_environment
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from dacsac_drone.guard import wait_until

REPO_ROOT = Path(__file__).resolve().parents[4]
DRONE_YAML = REPO_ROOT / "ros_ws" / "src" / "dacsac_bringup" / "config" / "drone.yaml"
DEFAULT_CHECKPOINT = REPO_ROOT / "models" / "dacsac_env12_actor.safetensors"
DEPTH_TOPIC = "camera/camera/depth/image_rect_raw"
INFO_TOPIC = "camera/camera/depth/camera_info"
# Where fly-mavlink departs from drone.yaml, and why: a 0.1 s diagnostics period lets the mission set
# its corridor frame within 0.1 s of the enable; a 0.4 s cmd_timeout makes the bridge send zero
# velocity within 0.5 s of the policy's last command (0.4 s + one 20 Hz setpoint period).
BRIDGE_OVERRIDES: dict[str, Any] = {"diagnostics_period": 0.1, "cmd_timeout": 0.4}


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing holds now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class ChainConfig:
    """What one chain flies: autopilot, world, checkpoint; node parameter overrides per process.
    heading_deg: compass heading of the world's +x (90 = East, where drone.yaml's geofence lies)."""

    autopilot: str = "px4"
    world: str = "env1"
    checkpoint: Path = DEFAULT_CHECKPOINT
    seed: int = 0
    heading_deg: float = 90.0
    camera_rate: float = 30.0
    namespace: str = ""
    log_dir: Path = Path("runs/fly-mavlink/logs")
    vehicle: dict[str, Any] = field(default_factory=dict)
    policy: dict[str, Any] = field(default_factory=dict)
    bridge: dict[str, Any] = field(default_factory=dict)
    mission: dict[str, Any] = field(default_factory=dict)


def chain_specs(cfg: ChainConfig, bridge_port: int, pilot_port: int) -> dict[str, ProcessSpec]:
    """The four processes of the chain (not started)."""
    ns = cfg.namespace
    vehicle = {"autopilot": cfg.autopilot, "mavlink_url": f"udpout:127.0.0.1:{bridge_port}",
               "gcs_url": f"udpout:127.0.0.1:{pilot_port}", "world": cfg.world, "seed": cfg.seed,
               "heading_deg": cfg.heading_deg, "camera_rate": cfg.camera_rate, **cfg.vehicle}
    policy = {"checkpoint": str(Path(cfg.checkpoint).resolve()), **cfg.policy}
    bridge = {"mavlink_url": f"udpin:127.0.0.1:{bridge_port}", **BRIDGE_OVERRIDES, **cfg.bridge}
    return {
        "vehicle": ProcessSpec("vehicle", "dacsac_drone", "vehicle_node", ns, parameters=vehicle),
        "policy": ProcessSpec("policy", "dacsac_policy", "policy_node", ns, params_files=[DRONE_YAML],
                              parameters=policy,
                              remaps={"depth/image": DEPTH_TOPIC, "depth/camera_info": INFO_TOPIC}),
        "bridge": ProcessSpec("bridge", "dacsac_drone", "mavlink_bridge", ns, params_files=[DRONE_YAML],
                              parameters=bridge),
        "mission": ProcessSpec("mission", "dacsac_drone", "mission_node", ns,
                               parameters={"auto_start": False, **cfg.mission}),
    }


def _latched() -> QoSProfile:
    return QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)


class Operator:
    """The operator's ROS node (own context on `domain_id`), spun on a thread."""

    def __init__(self, domain_id: int, namespace: str = "") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("fly_operator", namespace=namespace or "/", context=self.context)
        self.cond = threading.Condition()
        self.status: dict[str, Any] = {}
        self.history: deque[dict[str, Any]] = deque(maxlen=1200)  # recent sim/status messages
        self.mission_state = ""
        self.mission_history: list[str] = []
        self.bridge: dict[str, str] = {}
        self._bridge_id = f"{namespace.rstrip('/')}/mavlink_bridge" if namespace else "/mavlink_bridge"
        n = self.node
        n.create_subscription(String, "sim/status", self._on_status, 10)
        n.create_subscription(String, "mission/state", self._on_mission, _latched())
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        self.last_live_cmd = -1.0  # monotonic time of the newest non-zero cmd_vel of the policy
        n.create_subscription(TwistStamped, "cmd_vel", self._on_cmd, 10)
        self.clients = {name: n.create_client(kind, name) for name, kind in (
            ("enable", SetBool), ("sim/reset", Trigger), ("sim/cut_link", SetBool),
            ("sim/camera_pause", SetBool), ("mission/reset", Trigger))}
        self.mission_params = AsyncParameterClient(n, "mission_node")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self._thread = threading.Thread(target=self._spin, name="operator", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutting down
                if not self.context.ok():
                    return

    def _on_status(self, msg: String) -> None:
        with self.cond:
            self.status = json.loads(msg.data)
            self.history.append(self.status)
            self.cond.notify_all()

    def _on_cmd(self, msg: TwistStamped) -> None:
        t = msg.twist
        if any(v != 0.0 for v in (t.linear.x, t.linear.y, t.linear.z, t.angular.z)):
            with self.cond:
                self.last_live_cmd = time.monotonic()
                self.cond.notify_all()

    def _on_mission(self, msg: String) -> None:
        with self.cond:
            if msg.data != self.mission_state:
                self.mission_history.append(msg.data)
            self.mission_state = msg.data
            self.cond.notify_all()

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.hardware_id == self._bridge_id:
                with self.cond:
                    self.bridge = {kv.key: kv.value for kv in s.values}
                    self.cond.notify_all()

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        """Block until predicate() (under the lock, after each message) holds; TimeoutError after."""
        wait_until(self.cond, predicate, timeout, lambda: TimeoutError(
            f"timed out after {timeout} s waiting for {what}; status {self.status}, mission "
            f"{self.mission_state!r}, bridge state {self.bridge.get('state')} "
            f"({self.bridge.get('last_event')})"))

    def _result(self, future: Any, timeout: float, what: str) -> Any:
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout):
            raise TimeoutError(f"no answer from {what} within {timeout} s")
        return future.result()

    def call(self, name: str, data: bool | None = None, timeout: float = 10.0) -> tuple[bool, str]:
        """Call one of the services; (success, message)."""
        client = self.clients[name]
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"service {name} not available within {timeout} s")
        request = client.srv_type.Request() if data is None else client.srv_type.Request(data=data)
        response = self._result(client.call_async(request), timeout, name)
        return bool(response.success), str(response.message)

    def enable(self, on: bool, attempts: int = 4) -> tuple[bool, str]:
        """The bridge's enable. A request sent before a restarted bridge's service has matched this
        client is lost (DDS), so an unanswered request is sent again (enable is idempotent)."""
        for attempt in range(attempts):
            try:
                return self.call("enable", on, timeout=2.5)
            except TimeoutError:
                if attempt == attempts - 1:
                    raise
        raise AssertionError("unreachable")

    def set_mission(self, values: dict[str, float]) -> None:
        if not self.mission_params.wait_for_services(timeout_sec=10.0):
            raise TimeoutError("mission_node parameter services not available")
        params = [Parameter(k, value=float(v)) for k, v in values.items()]
        response = self._result(self.mission_params.set_parameters(params), 10.0, "mission parameters")
        bad = [r.reason for r in response.results if not r.successful]
        if bad:
            raise ValueError(f"mission parameters refused: {bad}")

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2)


class Chain:
    """Start the four processes and the operator; stop() stops everything started (also on errors)."""

    def __init__(self, cfg: ChainConfig, env: dict[str, str], domain_id: int,
                 echo: Any = None) -> None:
        self.cfg = cfg
        self.bridge_port, self.pilot_port = free_udp_port(), free_udp_port()
        self.specs = chain_specs(cfg, self.bridge_port, self.pilot_port)
        self.sup = Supervisor(cfg.log_dir, child_environment(base=env, domain_id=domain_id), echo=echo)
        self.children: dict[str, Child] = {}
        self.operator: Operator | None = None
        try:
            self.operator = Operator(domain_id, cfg.namespace)
            for name in self.specs:
                self.start(name)
        except BaseException:
            self.stop()
            raise

    @property
    def pilot_url(self) -> str:
        """Where a scripted pilot listens for the vehicle's ground-station link."""
        return f"udpin:127.0.0.1:{self.pilot_port}"

    def start(self, name: str) -> Child:
        self.children[name] = self.sup.start(self.specs[name])
        return self.children[name]

    def kill(self, name: str, sig: int) -> None:
        """Signal one process's group (SIGKILL: a crash) and reap it."""
        child = self.children[name]
        child.signal_group(sig)
        child.proc.wait(timeout=10)

    def dead(self) -> list[str]:
        return [n for n, c in self.children.items() if c.poll() is not None]

    def tail(self, name: str, lines: int = 15) -> str:
        return "\n".join(self.children[name].tail[-lines:]) if name in self.children else ""

    def stop(self) -> dict[str, int | None]:
        codes: dict[str, int | None] = {}
        try:
            codes = self.sup.stop(term_after_s=5.0)
        finally:
            if self.operator is not None:
                self.operator.close()
        return codes
