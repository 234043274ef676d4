"""Helpers the node tests share: the command `ros2 run` would execute, QoS shorthands, and a node
subprocess whose output is kept for failure messages and which is always stopped."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from dacsac_ros.stamps import NS_PER_S, stamp_to_ns
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

REPO_ROOT = Path(__file__).resolve().parents[1]
NS = NS_PER_S


def node_command(package: str, executable: str) -> list[str]:
    """What `ros2 run <package> <executable>` runs (the colcon-installed script), else the module."""
    exe = REPO_ROOT / "ros_ws" / "install" / package / "lib" / package / executable
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", f"{package}.{executable}"]


def reliable(depth: int, latched: bool = False) -> QoSProfile:
    durability = QoSDurabilityPolicy.TRANSIENT_LOCAL if latched else QoSDurabilityPolicy.VOLATILE
    return QoSProfile(depth=depth, reliability=QoSReliabilityPolicy.RELIABLE, durability=durability)


stamp_ns = stamp_to_ns  # builtin_interfaces/Time as integer nanoseconds (dacsac_ros.stamps)


def parameter_args(params: dict[str, Any]) -> list[str]:
    """``-p k:=v ...``: a node's parameters as ROS command-line arguments (booleans as true/false)."""
    return [a for k, v in params.items()
            for a in ("-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}")]


def ros_args(params: dict[str, Any]) -> list[str]:
    """``--ros-args -p k:=v ...``: a node's parameters on its command line."""
    return ["--ros-args", *parameter_args(params)]


def assert_process_refuses(command: list[str], params: dict[str, Any], needle: str, env: dict[str, str],
                           timeout: float = 60) -> None:
    """``command`` started with ``params`` on its command line exits with code 2 and a fatal log line
    "invalid parameter: ..." that contains ``needle`` (dacsac_ros.spin.run_node's refusal)."""
    out = subprocess.run([*command, *ros_args(params)], env=env, capture_output=True, text=True,
                         timeout=timeout)
    text = out.stdout + out.stderr
    assert out.returncode == 2, text
    assert needle in text and "invalid parameter" in text, text


def constructor_refusal(node_class: type, domain_id: int, params: dict[str, Any]) -> str:
    """The text of the exception ``node_class``'s constructor raises when it is built in this process
    (a context of its own on ``domain_id``) with ``params`` on its command line: one of those that
    dacsac_ros.spin.run_node reports as "invalid parameter: <text>" with exit code 2. A node process
    per bad parameter cost a process start (~2.5 s of CPU with torch) for the same check."""
    from rclpy.exceptions import ParameterException

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node_class(context=context, cli_args=ros_args(params))
    except (ValueError, TypeError, ParameterException) as exc:  # run_node's exit code 2
        return str(exc)
    finally:
        rclpy.shutdown(context=context)
    raise AssertionError(f"{node_class.__name__} accepted {params}")


class NodeProcess:
    """A node process started as `<command> --ros-args --params-file <yaml> -r __ns:=<ns> -p k:=v ...`."""

    def __init__(self, command: list[str], params_file: Path, params: dict[str, Any], env: dict[str, str],
                 log: Path, namespace: str) -> None:
        args = [*command, "--ros-args", "--params-file", str(params_file)]  # shipped YAML, then -p
        args += ["-r", f"__ns:={namespace}"]  # relative names only: foreign traffic on the domain stays out
        args += parameter_args(params)
        self.log = log
        self._out = open(log, "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(args, env=env, stdout=self._out, stderr=subprocess.STDOUT, text=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        self._out.flush()
        return self.log.read_text()[-4000:]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._out.close()


class Participant:
    """The test's own ROS participant: a node on its own context and domain, with spin helpers."""

    def __init__(self, domain_id: int, name: str, namespace: str) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str = "") -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
