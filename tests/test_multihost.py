"""The multi-host recipe of docs/ros.md between two network namespaces this test makes (two hosts with
their own network stacks, joined by a veth pair, 10.77.x.1 and 10.77.x.2): the simulator and its policy
node on host A, the trainer on host B, each started by hand with one explicit ROS_DOMAIN_ID and SUBNET
discovery. DDS runs over UDPv4 only (FASTDDS_BUILTIN_TRANSPORTS), so nothing can pass through shared
memory: the episodes the trainer learns crossed the veth. A third host on another domain stays out.

Needs root and iproute2 (CI runs as root); skipped elsewhere. Traffic stays between the namespaces.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from node_procs import REPO_ROOT, NodeProcess, Participant, node_command

CONFIG = REPO_ROOT / "ros_ws/src/dacsac_trainer/config/ros_test.yaml"
LEARNER = REPO_ROOT / "ros_ws/src/dacsac_trainer/config/ros_test_learner.yaml"

pytestmark = [
    pytest.mark.ros,
    pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None, reason="needs root and iproute2"),
]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=30)


@pytest.fixture
def hosts() -> Iterator[tuple[str, str, str]]:
    """Two network namespaces joined by a veth pair (a subnet of 10.77.0.0/16 of their own), each with
    its loopback up and a multicast route (SUBNET discovery); removed afterwards."""
    tag = os.getpid() % 250 + 1
    a, b = f"dacsac_a{tag}", f"dacsac_b{tag}"
    subnet = f"10.77.{tag}"
    for ns in (a, b):
        subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)  # a leftover
    try:
        _ip("netns", "add", a)
        _ip("netns", "add", b)
        _ip("link", "add", f"va{tag}", "type", "veth", "peer", "name", f"vb{tag}")
        for ns, dev, addr in ((a, f"va{tag}", f"{subnet}.1/24"), (b, f"vb{tag}", f"{subnet}.2/24")):
            _ip("link", "set", dev, "netns", ns)
            _ip("-n", ns, "addr", "add", addr, "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        yield a, b, subnet
    finally:
        for ns in (a, b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


def _host_env(ros_env: dict[str, str]) -> dict[str, str]:
    env = dict(ros_env)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"  # no shared memory between the "hosts"
    env["OMP_NUM_THREADS"] = "1"
    return env


def test_simulator_host_and_trainer_host_train_over_the_veth(hosts: tuple[str, str, str], tmp_path: Path,
                                                            ros_env: dict[str, str]) -> None:
    a, b, _subnet = hosts
    env = _host_env(ros_env)
    on = {a: ["ip", "netns", "exec", a], b: ["ip", "netns", "exec", b]}
    sim = NodeProcess([*on[a], *node_command("uav_sim", "sim_node")], CONFIG, {}, env, tmp_path / "sim.log",
                      "/sim0")
    policy = NodeProcess([*on[a], *node_command("dacsac_policy", "policy_node")], CONFIG, {}, env,
                         tmp_path / "policy.log", "/sim0")
    out = tmp_path / "run"
    trainer = NodeProcess([*on[b], *node_command("dacsac_trainer", "trainer_node")], CONFIG,
                          {"namespaces": "[sim0]", "episodes": 2, "config": str(LEARNER),
                           "checkpoint_dir": str(out), "evaluate": False, "plot": False, "tensorboard": False,
                           "wait_for_policy_s": 60.0},
                          env, tmp_path / "trainer.log", "/")
    try:
        trainer.proc.wait(timeout=150)
        log = trainer.output()
        assert trainer.proc.returncode == 0, log + sim.output()[-1500:] + policy.output()[-1500:]
    finally:
        for p in (trainer, policy, sim):
            p.stop()
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 2 and all(int(r["steps"]) > 0 for r in rows), rows
    assert "episode budget 2 reached" in log
    domain = ros_env["ROS_DOMAIN_ID"]
    assert f"ROS_DOMAIN_ID={domain}" in log
    assert f"ROS_DOMAIN_ID={domain}" in (tmp_path / "sim.log").read_text()


def test_the_host_network_does_not_see_the_namespaced_stack(hosts: tuple[str, str, str], tmp_path: Path,
                                                           ros_env: dict[str, str]) -> None:
    """A participant in this machine's own network namespace, on the same domain and discovery range,
    finds nothing of a simulator running inside host A: the namespaces are hosts of their own."""
    a, _b, _subnet = hosts
    env = _host_env(ros_env)
    sim = NodeProcess(["ip", "netns", "exec", a, *node_command("uav_sim", "sim_node")], CONFIG, {}, env,
                      tmp_path / "sim.log", "/sim0")
    outside = Participant(int(ros_env["ROS_DOMAIN_ID"]), "outside", "/")
    try:
        # the simulator is up once it logs ready (then it announces itself on its own network)
        outside.spin_until(lambda: "sim_node ready" in sim.output() or not sim.alive(), 60, "sim ready")
        assert sim.alive(), sim.output()
        outside.spin_for(3.0)
        seen_inside = [n for n, _ns in outside.node.get_node_names_and_namespaces() if n == "sim_node"]
        assert seen_inside == [], "the host saw a node of the namespaced stack"
    finally:
        outside.close()
        sim.stop()
