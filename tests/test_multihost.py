"""The multi-host recipe of docs/ros.md between hosts this test makes (network namespaces with their own
network stacks, wired to one private switch: dacsac_trainer.launcher.hosts): the simulator and its
policy node on one host, the trainer on another, each started by hand with one explicit ROS_DOMAIN_ID,
SUBNET discovery and the shipped multi-host Fast DDS profile (config/fastdds_multihost.xml: UDPv4 only).
The episodes the trainer learns and the weights the remote policy node flies crossed the wires, which
the trainer host's wire counters confirm (the namespaces share /dev/shm, a channel that would bypass
them). The machine's own network stays out.

Needs root and iproute2 (CI runs as root); skipped elsewhere. Traffic stays between the namespaces.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from dacsac_trainer.checkpoint import read_checkpoint
from dacsac_trainer.launcher.hosts import VirtualHosts, can_make_hosts
from node_procs import REPO_ROOT, NodeProcess, Participant, node_command

CONFIG = REPO_ROOT / "ros_ws/src/dacsac_trainer/config/ros_test.yaml"
LEARNER = REPO_ROOT / "ros_ws/src/dacsac_trainer/config/ros_test_learner.yaml"
PROFILE = REPO_ROOT / "ros_ws/src/dacsac_bringup/config/fastdds_multihost.xml"

pytestmark = [
    pytest.mark.ros,
    pytest.mark.skipif(not can_make_hosts(), reason="needs root and iproute2"),
]


@pytest.fixture
def hosts() -> Iterator[VirtualHosts]:
    """Two hosts, "sim" and "trainer", on their own switch; removed afterwards."""
    with VirtualHosts(["sim", "trainer"]) as made:
        yield made


def _host_env(ros_env: dict[str, str]) -> dict[str, str]:
    env = dict(ros_env)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)  # the farm's profile: UDPv4 only
    env.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
    env["OMP_NUM_THREADS"] = "1"
    return env


def test_simulator_host_and_trainer_host_train_over_the_wire(hosts: VirtualHosts, tmp_path: Path,
                                                             ros_env: dict[str, str]) -> None:
    """Two episodes flown on the sim host, learned on the trainer host; the policy node on the sim host
    swaps in the weights the trainer learned from the first episode (version 1 or later)."""
    env = _host_env(ros_env)
    sim = NodeProcess(hosts.wrap("sim", node_command("uav_sim", "sim_node")), CONFIG, {}, env,
                      tmp_path / "sim.log", "/sim0")
    policy = NodeProcess(hosts.wrap("sim", node_command("dacsac_policy", "policy_node")), CONFIG, {}, env,
                         tmp_path / "policy.log", "/sim0")
    out = tmp_path / "run"
    trainer = NodeProcess(hosts.wrap("trainer", node_command("dacsac_trainer", "trainer_node")), CONFIG,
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
    # learned weights crossed to the remote policy node: the trainer pushes a new version after every
    # episode with updates (ros_test_learner.yaml: no warm-up, 8 transitions suffice)
    policy_log = (tmp_path / "policy.log").read_text()
    swapped = [int(v) for v in re.findall(r"weights swapped in: version (\d+)", policy_log)]
    assert swapped and max(swapped) >= 1, policy_log[-2000:]
    # and all of it crossed the trainer host's wire: at least every depth image of the learned steps
    # (32 x 32 px, >= 2 bytes each) in, at least every weights payload the policy node swapped in out
    received, sent = hosts.traffic("trainer")
    payload = read_checkpoint(out / "checkpoint.pt")["actor_weights"].numel()
    assert received >= sum(int(r["steps"]) for r in rows) * 32 * 32 * 2, (received, rows)
    assert sent >= len(swapped) * payload, (sent, swapped, payload)


def test_the_host_network_does_not_see_the_namespaced_stack(hosts: VirtualHosts, tmp_path: Path,
                                                           ros_env: dict[str, str]) -> None:
    """A participant in this machine's own network namespace, on the same domain and discovery range,
    finds nothing of a simulator running inside the sim host: the namespaces are hosts of their own."""
    env = _host_env(ros_env)
    sim = NodeProcess(hosts.wrap("sim", node_command("uav_sim", "sim_node")), CONFIG, {}, env,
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


def test_bench_multihost_measures_a_farm_across_hosts(tmp_path: Path, ros_env: dict[str, str],
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """`dacsac bench multihost`'s rows come from a real run across hosts: the episodes were learned on
    the trainer host, and at least their depth images crossed its wire."""
    from dacsac_trainer import bench_multihost

    for key, value in ros_env.items():
        monkeypatch.setenv(key, value)
    result = bench_multihost.run([1], episodes=2, max_steps=12, image=32, out=tmp_path, local=False,
                                 domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    row = result["rows"]["remote_1_sims"]
    (run,) = row["runs"]
    assert run["episodes"] == 2 and run["steps"] > 0 and run["hosts"] == 2
    assert row["median_steps_per_s"] == run["steps_per_s"] > 0
    assert run["trainer_wire_bytes"]["received"] >= run["steps"] * 32 * 32 * 2, run
