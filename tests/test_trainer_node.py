"""The trainer node as a process: training over the three processes, bad input, discrete actions, the
warm-up stage, learn_while_flying, parameters, resets (its ROS-free assembler: dacsac_trainer/test/
test_assembler.py)."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import rclpy
import rclpy.task
import yaml
from node_procs import (
    REPO_ROOT,
    NodeProcess,
    Participant,
    assert_process_refuses,
    constructor_refusal,
    node_command,
)

# --------------------------------------------------------------------------- the node, as processes

PROBE = textwrap.dedent(
    """
    # Records what the policy and the trainer say in /sim0, and feeds the trainer bad input meanwhile.
    # The trainer waits for its ~/start call (wait_for_start); the probe makes it once every topic of the
    # stack is matched both ways, so nothing from the first step on is published before it listens.
    import base64, json, math, signal, sys, time
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    from dacsac_interfaces.msg import PolicyWeights, StepInfo
    from std_srvs.srv import Trigger
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Image

    out_path, inject_s = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = Node("probe")
    rel = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    rec = {"depth": {}, "odom": {}, "cmd": {}, "info": {}, "weights": {}, "goal": None}
    key = lambda st: str(st.sec * 1_000_000_000 + st.nanosec)
    subs = {}
    def listen(cls, topic, callback, qos):
        subs[topic] = node.create_subscription(cls, topic, callback, qos)
    listen(Image, "/sim0/depth/image", lambda m: rec["depth"].__setitem__(
        key(m.header.stamp), [m.height, m.width, base64.b64encode(bytes(m.data)).decode()]), rel)
    def on_odom(m):
        p, q = m.pose.pose.position, m.pose.pose.orientation
        rec["odom"][key(m.header.stamp)] = [p.x, p.y, math.atan2(2 * (q.w * q.z + q.x * q.y),
                                                               1 - 2 * (q.y * q.y + q.z * q.z))]
    listen(Odometry, "/sim0/odom", on_odom, rel)
    listen(TwistStamped, "/sim0/cmd_vel", lambda m: rec["cmd"].setdefault(
        key(m.header.stamp), [m.twist.linear.x, m.twist.angular.z]), rel)
    listen(StepInfo, "/sim0/step_info", lambda m: rec["info"].setdefault(
        key(m.header.stamp), [m.episode_id, m.step]), rel)
    listen(PoseStamped, "/sim0/goal", lambda m: rec.__setitem__(
        "goal", [m.pose.position.x, m.pose.position.y]), latched)
    def on_weights(m):
        rec["weights"][str(m.version)] = base64.b64encode(bytes(m.payload)).decode()
    listen(PolicyWeights, "/sim0/policy/weights", on_weights, latched)
    img_pub = node.create_publisher(Image, "/sim0/depth/image", 10)
    cmd_pub = node.create_publisher(TwistStamped, "/sim0/cmd_vel", 10)
    info_pub = node.create_publisher(StepInfo, "/sim0/step_info", 50)
    sent = {"images": 0, "commands": 0, "infos": 0}
    t0 = None  # when the trainer was started
    def inject():
        if t0 is None or time.monotonic() - t0 > inject_s:
            return
        n = sum(sent.values())
        bad = Image(height=32, width=32, encoding="32FC1", step=7, data=b"abc")  # step and size wrong
        bad.header.stamp.sec = 900_000 + n
        img_pub.publish(bad)
        cmd = TwistStamped()
        cmd.header.stamp.sec = 900_000 + n
        cmd.twist.linear.x, cmd.twist.angular.z = float("nan"), 0.1
        cmd_pub.publish(cmd)
        info = StepInfo(episode_id=999_999, step=5, reward=1.0)
        info.header.stamp.sec = 900_000 + n
        info_pub.publish(info)
        for k in sent:
            sent[k] += 1
    node.create_timer(0.1, inject)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))

    # Who must be matched (node names): publishers heard by each subscription, subscribers reached by
    # each of the probe's publishers. A count is only trusted once the graph names every expected node
    # (the probe's own endpoints match each other too, so it is compared with the graph's count).
    heard = {"/sim0/depth/image": {"sim_node"}, "/sim0/odom": {"sim_node"}, "/sim0/cmd_vel": {"policy_node"},
             "/sim0/step_info": {"sim_node"}, "/sim0/goal": {"sim_node"},
             "/sim0/policy/weights": {"trainer_node"}}
    reached = {img_pub: ("/sim0/depth/image", {"policy_node", "trainer_node"}),
               cmd_pub: ("/sim0/cmd_vel", {"sim_node", "trainer_node"}),
               info_pub: ("/sim0/step_info", {"trainer_node"})}
    def unmatched():
        left = []
        for topic, names in heard.items():
            graph = node.get_publishers_info_by_topic(topic)
            if not names <= {i.node_name for i in graph} or subs[topic].get_publisher_count() < len(graph):
                left.append("<- " + topic)
        for pub, (topic, names) in reached.items():
            graph = node.get_subscriptions_info_by_topic(topic)
            if not names <= {i.node_name for i in graph} or pub.get_subscription_count() < len(graph):
                left.append("-> " + topic)
        return left
    deadline = time.monotonic() + 120.0
    while (left := unmatched()) and not stop:
        if time.monotonic() > deadline:
            sys.exit(f"probe: not matched within 120 s: {left}")
        rclpy.spin_once(node, timeout_sec=0.05)
    settle = time.monotonic() + 0.5  # a writer matches its reader a moment after the reader reports it
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)
    start = node.create_client(Trigger, "/trainer_node/start")
    while not start.wait_for_service(timeout_sec=0.5):
        if time.monotonic() > deadline or stop:
            sys.exit("probe: no /trainer_node/start service")
    future = start.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
    if not (future.done() and future.result().success):
        sys.exit(f"probe: /trainer_node/start failed: {future.result()}")
    t0 = time.monotonic()
    print("probe started the trainer", flush=True)
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.05)
    rec["sent"] = sent
    with open(out_path, "w") as fh:
        json.dump(rec, fh)
    node.destroy_node()
    rclpy.shutdown()
    """
)


def _test_stack_yaml(repo_root: Path, out: Path, **overrides) -> Path:
    data = yaml.safe_load((repo_root / "ros_ws/src/dacsac_trainer/config/ros_test.yaml").read_text())
    for section, values in overrides.items():
        data.setdefault(section, {}).setdefault("ros__parameters", {}).update(values)
    path = out / "stack.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


LEARNER_YAML = "ros_ws/src/dacsac_trainer/config/ros_test_learner.yaml"


def _probed_run(repo_root: Path, tmp_path: Path, ros_env: dict[str, str], inject_s: float,
                trainer_parameters: dict, stack_overrides: dict, learner_yaml: Path | None = None,
                **options):
    """ros_test.yaml's stack in tmp_path/run (one simulator, Env1) while PROBE records /sim0 and injects
    junk for inject_s seconds; returns (StackResult, the probe's record file, the probe's output).
    ``learner_yaml``: the learner config (default ros_test_learner.yaml)."""
    from dacsac_trainer.launcher import config, supervise

    out = tmp_path / "run"
    out.mkdir()
    cfg = _test_stack_yaml(repo_root, out, **stack_overrides)
    probe_out = tmp_path / "probe.json"
    probe = subprocess.Popen([sys.executable, "-c", PROBE, str(probe_out), str(inject_s)], env=ros_env,
                             text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             start_new_session=True)  # it starts the trainer once it hears the stack
    try:
        options.setdefault("max_wall_s", 240.0)  # the trainer waits for the probe's start call
        opts = config.StackOptions(config_path=cfg, world="env1", num_sims=1, out_dir=out,
                                   train_config=str(learner_yaml or repo_root / LEARNER_YAML),
                                   report=False, progress=False,
                                   domain_id=int(ros_env["ROS_DOMAIN_ID"]), discovery="LOCALHOST", **options)
        # The probe is a deliberate extra writer on /sim0: the trainer names it and trains on.
        opts.trainer_parameters = {"foreign_traffic": "warn", **trainer_parameters, "wait_for_start": True}
        result = supervise.run_stack(opts)
    finally:
        os.killpg(probe.pid, signal.SIGINT)
        probe_log = probe.communicate(timeout=30)[0]
    return result, probe_out, probe_log


@pytest.mark.ros
def test_trainer_node_trains_over_three_processes_and_survives_bad_input(
    repo_root: Path, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    """sim_node + policy_node + trainer_node as processes: 4 short episodes while a probe injects junk."""
    out = tmp_path / "run"
    # warn_period_s 0: every warning is logged (a throttled key could hide the junk's own line behind an
    # earlier one, e.g. the tail of the simulator's own episode 0 flown while the trainer waited to start)
    result, probe_out, probe_log = _probed_run(repo_root, tmp_path, ros_env, 1e9,
                                               {"wait_for_policy_s": 30.0, "warn_period_s": 0.0},
                                               {"/**/policy_node": {"deterministic": True}}, episodes=4)
    trainer_log = (out / "logs" / "trainer.log").read_text()
    sim_log = (out / "logs" / "sim0.log").read_text()
    policy_log = (out / "logs" / "policy0.log").read_text()
    assert result.returncode == 0, f"{result.reason}\n{trainer_log[-3000:]}"
    assert result.exit_codes["trainer"] == 0
    assert "start called after" in trainer_log  # wait_for_start held the first reset for the probe
    # The probe writes on /sim0/step_info and cmd_vel beside the stack's own writers: named, by name.
    named = r"(/probe, /sim0/sim_node|/sim0/sim_node, /probe)\. "
    found = re.search(r"\[WARN\] \[trainer_node\]: 2 other participant\(s\) publishes on /sim0/step_info "
                      r"where this stack has 1, on ROS_DOMAIN_ID=\d+: " + named, trainer_log)
    assert found, trainer_log[-3000:]
    assert "other participant(s) publishes on /sim0/depth/image besides this node" in sim_log
    assert "/probe" in policy_log and "other participant(s) publishes on /sim0/cmd_vel" in policy_log
    summary = json.loads((out / "trainer_summary.json").read_text())

    # The weight version rises with every episode (each one ends with updates in this config).
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert [int(r["version"]) for r in rows] == [1, 2, 3, 4]
    swapped = [int(v) for v in re.findall(r"weights swapped in: version (\d+)", policy_log)]
    assert swapped[:1] == [0] and swapped == sorted(swapped) and swapped[-1] >= 3, policy_log

    # Every transition the trainer learned is a step the simulator made, episode by episode.
    ended = re.findall(r"episode (\d+) ended: \w+ after (\d+) steps", sim_log)
    sim_steps = {int(e): int(n) for e, n in ended}
    learned = summary["episode_log"]
    assert len(learned) == 4
    for ep in learned:
        assert ep["steps"] == sim_steps[ep["episode_id"]], (ep, sim_steps)
    assert summary["transitions"] == sum(sim_steps[ep["episode_id"]] for ep in learned)
    assert all(r["complete"] == "True" for r in rows)

    # Bad input was seen, logged and survived.
    counters = summary["counters"]
    assert counters["bad_images"] >= 1 and counters["bad_commands"] >= 1
    assert counters["rejected_step_info"] >= 1
    assert "dropped a depth image" in trainer_log and "non-finite cmd_vel" in trainer_log
    assert "unknown episode 999999" in trainer_log

    # The policy's actions change after a push: mid-episode commands match the pushed version's actor
    # on the recorded observation, and differ from what the previous version would have done.
    rec = json.loads(probe_out.read_text())
    assert rec["sent"]["images"] >= 1, probe_log
    _check_actions_follow_pushes(rec, learned)

    # Periodic evaluation (every 2 episodes in this config) kept a best.pt; the final checkpoint loads
    # in the evaluation.
    assert (out / "best.pt").is_file() and "evaluation after episode 2" in trainer_log
    _check_checkpoint_evaluates(out / "checkpoint.pt", tmp_path)


@pytest.mark.ros
def test_discrete_actions_over_three_processes(repo_root: Path, tmp_path: Path,
                                               ros_env: dict[str, str]) -> None:
    """action_mode discrete (what ``dacsac ros-train --action-mode discrete`` sets): the policy node
    publishes only the twists of the table the actor was trained with (uav_sim EnvConfig.discrete_table(),
    carried in the payload), the trainer learns them back as indices, and the checkpoint is categorical."""
    import base64

    import numpy as np
    from dacsac_policy.policy import Policy
    from dacsac_trainer.checkpoint import load_learner
    from dacsac_trainer.config import load_config
    from uav_sim.env import EnvConfig

    out = tmp_path / "run"
    learner_yaml = repo_root / LEARNER_YAML
    result, probe_out, probe_log = _probed_run(
        repo_root, tmp_path, ros_env, 0.0, {"wait_for_policy_s": 30.0, "evaluate": False, "plot": False},
        {}, episodes=3, action_mode="discrete")
    trainer_log = (out / "logs" / "trainer.log").read_text()
    sim_log = (out / "logs" / "sim0.log").read_text()
    assert result.returncode == 0, f"{result.reason}\n{trainer_log[-3000:]}"
    table = EnvConfig(**load_config(str(learner_yaml)).env).discrete_table()
    assert table == EnvConfig().discrete_table()  # the test config keeps the default speeds and rates

    # Every command the simulator got is one of the three table twists (or the zero "no action" of a
    # policy without weights yet), and every step the trainer learned was answered with one of them.
    rec = json.loads(probe_out.read_text())
    cmds = [tuple(c) for c in rec["cmd"].values()]
    off = [c for c in cmds if c != (0.0, 0.0) and not any(np.allclose(c, t, atol=1e-9) for t in table)]
    assert not off, (off[:5], table, probe_log)
    summary = json.loads((out / "trainer_summary.json").read_text())
    assert summary["episodes"] == 3
    assert sum(c != (0.0, 0.0) for c in cmds) >= summary["transitions"] > 0, (len(cmds), probe_log)
    assert "none of the discrete actions" not in trainer_log and "clipped" not in sim_log
    for payload in rec["weights"].values():  # every pushed payload carries the table
        assert Policy.from_weights(base64.b64decode(payload)).discrete_actions == table

    # SAC-Discrete: a categorical actor with the table, integer actions in the pools.
    policy = Policy.from_checkpoint(out / "checkpoint.pt")
    assert policy.config.kind == "categorical" and policy.discrete_actions == table
    learner, _ = load_learner(out / "checkpoint.pt")
    assert learner.discrete and learner.config.action_mode == "discrete"
    actions = np.concatenate([p.action[p.valid] for p in learner.pool.pools.values()])
    assert actions.shape[1] == 1 and len(actions) > 0
    assert set(np.unique(actions).tolist()) <= {0.0, 1.0, 2.0}


@pytest.mark.ros
def test_classified_actions_over_three_processes(repo_root: Path, tmp_path: Path,
                                                 ros_env: dict[str, str]) -> None:
    """action_mode classified (``dacsac ros-train --action-mode classified``): the simulator gets only the
    table's twists, the trainer learns the actor's own scores u (policy/action), each paired with the
    twist of its stamp under the payload's dead band, and the checkpoint is a one-output Gaussian."""
    import base64

    import numpy as np
    from dacsac_policy.classified import DEFAULT_DEAD_BAND
    from dacsac_policy.policy import Policy
    from dacsac_trainer.checkpoint import load_learner
    from uav_sim.env import EnvConfig

    out = tmp_path / "run"
    result, probe_out, probe_log = _probed_run(
        repo_root, tmp_path, ros_env, 0.0, {"wait_for_policy_s": 30.0, "evaluate": False, "plot": False},
        {}, episodes=3, action_mode="classified")
    trainer_log = (out / "logs" / "trainer.log").read_text()
    assert result.returncode == 0, f"{result.reason}\n{trainer_log[-3000:]}"
    table = EnvConfig().discrete_table()
    rec = json.loads(probe_out.read_text())
    cmds = [tuple(c) for c in rec["cmd"].values()]
    off = [c for c in cmds if c != (0.0, 0.0) and not any(np.allclose(c, t, atol=1e-9) for t in table)]
    assert not off, (off[:5], table, probe_log)
    summary = json.loads((out / "trainer_summary.json").read_text())
    assert summary["episodes"] == 3 and summary["transitions"] > 0
    assert "is not the learner's" not in trainer_log and "none of the discrete actions" not in trainer_log
    for payload in rec["weights"].values():
        pushed = Policy.from_weights(base64.b64decode(payload))
        assert pushed.classified == DEFAULT_DEAD_BAND and pushed.discrete_actions == table
    learner, _ = load_learner(out / "checkpoint.pt")
    assert learner.classified == DEFAULT_DEAD_BAND and learner.actor_config.action_low == (-1.0,)
    actions = np.concatenate([p.action[p.valid] for p in learner.pool.pools.values()])
    assert actions.shape[1] == 1 and len(actions) == summary["transitions"]
    assert np.all(np.abs(actions) <= 1.0) and not set(np.unique(actions).tolist()) <= {0.0, 1.0, -1.0}


@pytest.mark.ros
def test_warmup_stage_over_ros_flies_uniform_random_actions(repo_root: Path, tmp_path: Path,
                                                             ros_env: dict[str, str]) -> None:
    """The paper's data-acquisition stage over ROS: until the learned episodes hold warmup_steps
    transitions, the trainer's payloads say exploration "uniform" and the (sampling) policy node flies
    uniform random actions, the seeded stream of Policy.random_action; after it, the actor's samples."""
    import base64

    import numpy as np
    from dacsac_policy.policy import Policy

    data = yaml.safe_load((repo_root / LEARNER_YAML).read_text())
    data["learning"]["warmup_steps"] = 15
    learner_yaml = tmp_path / "learner.yaml"
    learner_yaml.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    result, probe_out, _ = _probed_run(
        repo_root, tmp_path, ros_env, 0.0, {"wait_for_policy_s": 30.0, "evaluate": False, "plot": False},
        {}, learner_yaml=learner_yaml, episodes=5)
    trainer_log = (out / "logs" / "trainer.log").read_text()
    policy_log = (out / "logs" / "policy0.log").read_text()
    assert result.returncode == 0, f"{result.reason}\n{trainer_log[-3000:]}"
    rec = json.loads(probe_out.read_text())
    payloads = {int(v): Policy.from_weights(base64.b64decode(p)) for v, p in rec["weights"].items()}
    assert payloads[0].random_actions and "data acquisition" in policy_log

    # Walk the learned episodes in order: every command of one flown while the policy held a "uniform"
    # payload is a draw of the uniform stream of a Policy seeded as the node's (the launcher gives
    # policy k the seed run seed + 1000 k + 1: 1 here), which continues
    # across episodes (steps that were not learned, such as the simulator's first episode before the
    # trainer's reset, take draws too); the actor's samples afterwards are none of them.
    summary = json.loads((out / "trainer_summary.json").read_text())
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    stream = Policy.from_weights(base64.b64decode(rec["weights"]["0"]), seed=1)
    draws = np.stack([stream.random_action() for _ in range(len(rec["cmd"]) + 20)])

    def drawn(c: list[float], atol: float) -> bool:
        return bool(np.isclose(draws, np.asarray(c, np.float32), atol=atol).all(axis=1).any())

    by_episode: dict[int, list[tuple[int, list[float]]]] = {}
    for stamp, (episode_id, step) in rec["info"].items():
        if stamp in rec["cmd"]:
            by_episode.setdefault(episode_id, []).append((step, rec["cmd"][stamp]))
    version, learned, warm, after = 0, 0, 0, 0
    for ep, row in zip(summary["episode_log"], rows, strict=True):
        cmds = [c for _, c in sorted(by_episode[ep["episode_id"]])]
        if version not in payloads:  # the test's own recorder lost that payload (a loaded host)
            learned += ep["steps"]
            version = int(row["version"])
            continue
        if payloads[version].random_actions:
            assert cmds and all(drawn(c, 1e-6) for c in cmds), (ep, cmds)
            warm += 1
        else:
            assert cmds and not any(drawn(c, 1e-3) for c in cmds), (ep, cmds)
            after += 1
        learned += ep["steps"]
        version = int(row["version"])
        if version in payloads:
            assert payloads[version].random_actions == (learned < 15), (learned, version)
    assert warm >= 1 and after >= 1, (warm, after, [e["steps"] for e in summary["episode_log"]])


@pytest.mark.ros
def test_learn_while_flying_keeps_one_weight_version_per_episode(repo_root: Path, tmp_path: Path,
                                                                  ros_env: dict[str, str]) -> None:
    """learn_while_flying: the simulator is reset as soon as its episode ends and the episode is learned
    meanwhile; every episode is still flown by one weight version (no swap mid-episode), the versions
    only rise, and the budget holds (no episode is learned twice or lost)."""
    import base64

    import numpy as np
    from dacsac_policy.policy import Policy
    from dacsac_policy.preprocess import heading_state

    out = tmp_path / "run"
    result, probe_out, _ = _probed_run(
        repo_root, tmp_path, ros_env, 0.0,
        {"wait_for_policy_s": 30.0, "evaluate": False, "plot": False, "learn_while_flying": True},
        {"/**/policy_node": {"deterministic": True}}, episodes=5)
    trainer_log = (out / "logs" / "trainer.log").read_text()
    assert result.returncode == 0, f"{result.reason}\n{trainer_log[-3000:]}"
    summary = json.loads((out / "trainer_summary.json").read_text())
    assert summary["episodes"] == 5 and len({e["episode_id"] for e in summary["episode_log"]}) == 5
    rec = json.loads(probe_out.read_text())
    policies = {int(v): Policy.from_weights(base64.b64decode(p)) for v, p in rec["weights"].items()}
    steps: dict[int, list[str]] = {}
    for stamp, (episode_id, _step) in sorted(rec["info"].items(), key=lambda kv: kv[1]):
        if stamp in rec["cmd"] and stamp in rec["depth"] and stamp in rec["odom"]:
            steps.setdefault(episode_id, []).append(stamp)
    flown = []
    for ep in summary["episode_log"]:
        versions = None
        for stamp in steps.get(ep["episode_id"], []):
            h, w, data = rec["depth"][stamp]
            depth = np.frombuffer(base64.b64decode(data), dtype=np.float32).reshape(h, w)
            state = heading_state(*rec["odom"][stamp], *rec["goal"])
            sent = np.array(rec["cmd"][stamp])
            match = {v for v, pol in policies.items()
                     if np.allclose(sent, pol.act(depth, state, deterministic=True), atol=1e-4)}
            versions = match if versions is None else versions & match
        assert versions, f"episode {ep['episode_id']}: no single weight version flew all its steps"
        flown.append(max(versions))
    assert flown == sorted(flown) and flown[-1] > 0, flown


def _check_actions_follow_pushes(rec: dict, learned: list[dict]) -> None:
    import base64

    import numpy as np
    from dacsac_policy.policy import Policy
    from dacsac_policy.preprocess import heading_state

    policies = {int(v): Policy.from_weights(base64.b64decode(p)) for v, p in rec["weights"].items()}
    by_step = {(e, s): stamp for stamp, (e, s) in rec["info"].items()}
    checked = 0
    for k, ep in enumerate(learned):
        version = k  # episode k+1 of the run is flown with the weights pushed after episode k
        stamp = by_step.get((ep["episode_id"], 3))
        if stamp is None or stamp not in rec["cmd"] or version not in policies or version - 1 not in policies:
            continue
        h, w, data = rec["depth"][stamp]
        depth = np.frombuffer(base64.b64decode(data), dtype=np.float32).reshape(h, w)
        x, y, yaw = rec["odom"][stamp]
        state = heading_state(x, y, yaw, *rec["goal"])
        sent = np.array(rec["cmd"][stamp])
        now = policies[version].act(depth, state, deterministic=True)
        before = policies[version - 1].act(depth, state, deterministic=True)
        assert np.allclose(sent, now, atol=1e-4), (k, sent, now)
        assert not np.allclose(now, before, atol=1e-6), f"version {version} acts like {version - 1}"
        checked += 1
    assert checked >= 2, f"only {checked} episodes could be checked: {sorted(rec['weights'])}"


def _check_checkpoint_evaluates(checkpoint: Path, tmp_path: Path) -> None:
    """``dacsac eval`` (the trainer package's evaluation, through its own argument parser) flies it."""
    import argparse

    from dacsac_trainer import evaluate
    from dacsac_trainer.checkpoint import load_learner

    learner, extra = load_learner(checkpoint)
    assert learner.version >= 4 and extra["episode"] == 4
    parser = argparse.ArgumentParser()
    evaluate.add_arguments(parser)
    rest = ["--rounds", "2", "--out", str(tmp_path / "eval")]
    try:
        args = parser.parse_args([str(checkpoint), *rest])
    except SystemExit:  # the checkpoint given as an option instead of a positional argument
        args = parser.parse_args(["--checkpoint", str(checkpoint), *rest])
    assert evaluate.main(args) == 0
    report = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert report["weights_version"] == learner.version
    assert report["results"][0]["blocks"][0]["rounds"] == 2


# --------------------------------------------------------------------------- parameters and resets


def _trainer_args(tmp_path: Path, **params) -> dict:
    learner_yaml = REPO_ROOT / LEARNER_YAML
    return {"config": str(learner_yaml), "checkpoint_dir": str(tmp_path / "out"), "evaluate": False,
            "plot": False, "tensorboard": False, **params}


BAD_PARAMETERS = [
    ({"reset_retries": -1}, "reset_retries"),  # outside its descriptor's range
    ({"episodes": 0}, "episodes"),
    ({"namespaces": "[sim0, /sim0]"}, "namespaces has duplicates"),  # a cross-check
    ({"world": "atlantis"}, "atlantis"),
]


def test_bad_parameters_fail_clearly(ros_env: dict[str, str], tmp_path: Path) -> None:
    """The process: an invalid parameter is a fatal log line naming it and exit code 2 (dacsac_ros.spin
    run_node), before anything is written. Every case is checked in this process below."""
    params, needle = BAD_PARAMETERS[0]
    assert_process_refuses(node_command("dacsac_trainer", "trainer_node"), _trainer_args(tmp_path, **params),
                           needle, ros_env, timeout=120)
    assert not (tmp_path / "out").exists()  # refused before it wrote anything


@pytest.mark.parametrize(("params", "needle"), BAD_PARAMETERS)
def test_bad_parameters_are_refused_by_the_constructor(ros_env: dict[str, str], tmp_path: Path,
                                                       params: dict, needle: str) -> None:
    """Each case on the same command line, given to a TrainerNode built in this process: its constructor
    raises what run_node reports as "invalid parameter: <the text>" with exit code 2 (the process test
    above), naming the parameter, before it writes anything."""
    from dacsac_trainer.trainer_node import TrainerNode

    text = constructor_refusal(TrainerNode, int(ros_env["ROS_DOMAIN_ID"]), _trainer_args(tmp_path, **params))
    assert needle in text, text
    assert not (tmp_path / "out").exists()  # refused before it wrote anything


def _trainer_beside(fake: Participant, ros_env: dict[str, str], tmp_path: Path, what: str,
                    **params) -> tuple[int | None, str]:
    """A trainer_node process with ``params`` beside the test's fake simulator, spun until it exits;
    returns its exit code and output (both stopped afterwards)."""
    trainer = NodeProcess(node_command("dacsac_trainer", "trainer_node"),
                          REPO_ROOT / "ros_ws/src/dacsac_trainer/config/ros_test.yaml",
                          _trainer_args(tmp_path, **params), ros_env, tmp_path / "trainer.log", "/")
    try:
        fake.spin_until(lambda: not trainer.alive(), 120, what)
        return trainer.proc.returncode, trainer.output()
    finally:
        trainer.stop()
        fake.close()


@pytest.mark.ros
def test_a_simulator_that_never_answers_reset_is_given_up(ros_env: dict[str, str], tmp_path: Path) -> None:
    """reset_timeout 0.5 s, reset_retries 2: three calls, then the session stops and, no simulator being
    left, the trainer saves its checkpoint and exits 1 instead of waiting forever. (The fake service takes
    the first request and never answers; rclpy takes no further request of a service while a callback
    of it is pending, so the retries show in the trainer's log and counters.)"""
    from dacsac_interfaces.srv import Reset

    fake = Participant(int(ros_env["ROS_DOMAIN_ID"]), "fake_sim", "/stuck")
    calls: list[float] = []
    never = rclpy.task.Future()

    async def swallow(request, response):  # takes the request and never answers it
        calls.append(time.monotonic())
        await never
        return response

    fake.node.create_service(Reset, "reset", swallow)
    code, log = _trainer_beside(fake, ros_env, tmp_path, "the trainer to give up", namespaces="[stuck]",
                                wait_for_policy_s=0.0, reset_timeout=0.5, reset_retries=2, episodes=3,
                                warn_period_s=0.0)
    assert code == 1, log
    assert len(calls) == 1, (calls, log)
    retries = re.findall(r"\[stuck\] no answer within 0.5 s; retrying \(attempt (\d) of 3\)", log)
    assert retries == ["2", "3"], log
    assert "[stuck] giving up on this simulator: reset failed 3 time(s)" in log
    assert "no simulator left" in log
    summary = json.loads((tmp_path / "out" / "trainer_summary.json").read_text())
    assert summary["episodes"] == 0 and summary["counters"]["reset_failures"] == 3
    assert "no answer within 0.5 s" in summary["failed_simulators"]["stuck"]


@pytest.mark.ros
def test_a_simulator_that_goes_silent_mid_episode_is_reset_again(ros_env: dict[str, str],
                                                                  tmp_path: Path) -> None:
    """A simulator that accepts every reset and then publishes nothing (its messages lost): after
    episode_silence_s the trainer drops the episode with a warning and resets again, so a lost link
    shows in the log and ends with the time budget instead of a run that waits forever."""
    from dacsac_interfaces.srv import Reset

    fake = Participant(int(ros_env["ROS_DOMAIN_ID"]), "fake_sim", "/mute")
    calls: list[float] = []

    def accept(request, response):
        calls.append(time.monotonic())
        response.accepted, response.episode_id = True, len(calls)
        return response

    fake.node.create_service(Reset, "reset", accept)
    code, log = _trainer_beside(fake, ros_env, tmp_path, "the trainer to end at its time budget",
                                namespaces="[mute]", wait_for_policy_s=0.0, episode_silence_s=1.0,
                                time_budget_s=4.0, episodes=3, warn_period_s=0.0)
    assert code == 0, log
    silent = re.findall(r"\[mute\] no step_info for \d+ s while its episode ran", log)
    assert len(silent) >= 2 and len(calls) == len(silent), (calls, log)  # each silence: one more reset
    assert "time budget 4 s reached" in log
    summary = json.loads((tmp_path / "out" / "trainer_summary.json").read_text())
    assert summary["episodes"] == 0 and summary["counters"]["lost_episodes"] == len(silent)
