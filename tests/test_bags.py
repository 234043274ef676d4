"""Bags over the real nodes: `dacsac collect` records sim_node + policy_node episodes into MCAP, an
independent reader (mcap + mcap-ros2-support) agrees on every count and stamp, a SIGKILLed recorder's bag
is readable and reindexable, drone-mode rewards equal the simulator's, offline training gives a
checkpoint `dacsac eval` flies."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from domains import self_choosing_env

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "ros_ws" / "src" / "dacsac_trainer" / "config"
ACTOR = REPO / "models" / "dacsac_env12_actor.safetensors"
EPISODES = 3
OFFLINE_UPDATES = 60  # what the checks need is a run with two evaluations; 300 updates cost ~2.5 s more CPU


def _env() -> dict[str, str]:
    """For a ``dacsac`` command: it reserves its own ROS domain (tests/domains.self_choosing_env), with
    one OpenMP thread per child process."""
    return {**self_choosing_env(), "OMP_NUM_THREADS": "1"}


def _dacsac(
    *args: str, env: dict[str, str] | None = None, timeout: float = 120
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "dacsac_trainer.cli", *args],
        env=env or _env(),
        text=True,
        capture_output=True,
        timeout=timeout,
        cwd=REPO,
    )


def independent_read(bag: Path) -> tuple[Counter, dict[str, list[int]], dict[str, list]]:
    """Counts per topic, header stamps per topic and decoded step_info of every .mcap via the mcap library."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts: Counter = Counter()
    stamps: dict[str, list[int]] = {}
    infos: dict[str, list] = {}
    for path in sorted(bag.glob("*.mcap")):
        with path.open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, msg in reader.iter_decoded_messages():
                counts[channel.topic] += 1
                if hasattr(msg, "header"):
                    stamps.setdefault(channel.topic, []).append(
                        msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                    )
                if channel.topic.endswith("step_info"):
                    infos.setdefault(channel.topic, []).append(
                        (msg.episode_id, msg.step, msg.reward, msg.terminated, msg.truncated)
                    )
    return counts, stamps, infos


@pytest.fixture(scope="module")
def collected(tmp_path_factory) -> Path:
    bag = tmp_path_factory.mktemp("collect") / "bag"
    res = _dacsac(
        "collect",
        "--policy",
        str(ACTOR),
        "--bag",
        str(bag),
        "--episodes",
        str(EPISODES),
        "--config",
        str(CONFIG / "ros_test.yaml"),
        "--random-share",
        "0.5",
        "--noise",
        "0.1",
        "--seed",
        "3",
        env=_env(),
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return bag


def test_collect_bag_matches_an_independent_reader(collected: Path) -> None:
    from dacsac_trainer.bags.raw import iter_raw
    from dacsac_trainer.bags.reader import EpisodeReader

    meta = yaml.safe_load((collected / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    meta_counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    counts, stamps, infos = independent_read(collected)
    assert {k: v for k, v in meta_counts.items() if v} == dict(counts)
    assert sum(counts.values()) == meta["message_count"]
    ours: Counter = Counter(m.topic for m in iter_raw(collected))
    assert ours == counts
    # every step of the driven episodes is in the bag: step_info of each, and the stamps agree exactly
    log = json.loads((collected.with_name("bag.logs") / "collect.json").read_text())
    assert log["episodes"] == EPISODES and log["reason"] == "done"
    info = infos["/sim0/step_info"]
    for ep in log["episode_list"]:
        steps = {s for (e, s, *_rest) in info if e == ep["episode_id"]}
        assert steps == set(range(ep["steps"] + 1)), ep
    assert sorted(set(stamps["/sim0/depth/image"])) == sorted(set(stamps["/sim0/odom"]))
    from dacsac_trainer.bags.types import typestore

    mine = [
        typestore().deserialize_cdr(m.data, m.msgtype).header.stamp
        for m in iter_raw(collected)
        if m.topic == "/sim0/depth/image"
    ]
    assert [s.sec * 10**9 + s.nanosec for s in mine] == stamps["/sim0/depth/image"]
    # the rebuilt episodes are exactly the driven ones: same ids, lengths and summed rewards
    reader = EpisodeReader([collected])
    eps = {ep.episode_id: ep for _ns, ep in reader.episodes()}
    assert sorted(eps) == sorted(e["episode_id"] for e in log["episode_list"])
    for e in log["episode_list"]:
        got = eps[e["episode_id"]]
        assert got.complete and got.length == e["steps"]
        assert got.total_reward == pytest.approx(e["reward"], abs=1e-3)
        rewards = [r for (i, s, r, *_x) in info if i == e["episode_id"] and s > 0]
        assert [t.reward for t in got.transitions] == pytest.approx(rewards[: got.length], abs=1e-6)


def test_drone_mode_recomputes_the_simulators_rewards(collected: Path) -> None:
    from dacsac_trainer.bags.drone import DroneRules
    from dacsac_trainer.bags.reader import EpisodeReader

    stack = {
        ep.transitions[0].obs["depth"].tobytes(): ep for _ns, ep in EpisodeReader([collected]).episodes()
    }
    rules = DroneRules(world="env1", collision="world", max_steps=12)
    drone = [ep for _ns, ep in EpisodeReader([collected], drone=rules, force_drone=True).episodes()]
    matched = 0
    for ep in drone:
        ref = stack.get(ep.transitions[0].obs["depth"].tobytes())
        if ref is None:
            continue  # the simulator's own episode 0 (before the first reset) is not in the stack reading
        matched += 1
        assert ep.length == ref.length and ep.outcome == ref.outcome
        assert [t.reward for t in ep.transitions] == pytest.approx(
            [t.reward for t in ref.transitions], abs=1e-5
        )
        assert [t.terminated or t.truncated for t in ep.transitions] == [
            t.terminated or t.truncated for t in ref.transitions
        ]
        assert all(
            np.array_equal(a.action, b.action) for a, b in zip(ep.transitions, ref.transitions, strict=True)
        )
    assert matched == EPISODES


def test_command_state_reading_adds_the_command_flown_the_step_before(collected: Path) -> None:
    """For heading_command learners (offline.load_bags), each state is the heading plus the previous
    step's command from the bag: (0, 0) at step 0, then the action learned one step earlier."""
    from dacsac_trainer.bags.reader import EpisodeReader

    plain = {ep.episode_id: ep for _ns, ep in EpisodeReader([collected]).episodes()}
    seen = 0
    for _ns, ep in EpisodeReader([collected], command_state=True).episodes():
        ref = plain[ep.episode_id]
        assert ep.length == ref.length
        for k, (t, r) in enumerate(zip(ep.transitions, ref.transitions, strict=True)):
            assert t.obs["state"].shape == (4,) and np.array_equal(t.obs["state"][:2], r.obs["state"])
            before = [0.0, 0.0] if k == 0 else ref.transitions[k - 1].action.tolist()
            assert t.obs["state"][2:].tolist() == pytest.approx(before)
            assert t.next_obs["state"][2:].tolist() == pytest.approx(r.action.tolist())
            seen += 1
    assert seen > 0


def test_offline_training_gives_a_checkpoint_eval_flies(collected: Path, tmp_path: Path) -> None:
    out = tmp_path / "offline"
    res = _dacsac(
        "train-offline",
        "--bag",
        str(collected),
        "--out",
        str(out),
        "--updates",
        str(OFFLINE_UPDATES),
        "--eval-every",
        str(OFFLINE_UPDATES // 2),  # two evaluations: best.pt and the final checkpoint
        "--eval-rounds",
        "1",
        "--config",
        str(CONFIG / "ros_test_learner.yaml"),
        "--no-tensorboard",
    )
    assert res.returncode == 0, res.stderr[-3000:]
    data = json.loads((out / "data.json").read_text())
    assert data["episodes"] == EPISODES and data["transitions"] == sum(data["pool_sizes"].values())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["total_updates"] == OFFLINE_UPDATES
    from dacsac_trainer.checkpoint import read_checkpoint

    for name in ("best.pt", "checkpoint.pt"):  # both resumable with the offline data (docs/offline.md)
        ck = read_checkpoint(out / name)
        assert ck["learner"]["buffers"] is not None and "offline_updates" in ck["extra"], name
    ev = _dacsac(
        "eval", str(out / "checkpoint.pt"), "--world", "env1", "--rounds", "2", "--out", str(tmp_path / "ev")
    )
    assert ev.returncode == 0, ev.stdout + ev.stderr
    report = json.loads((tmp_path / "ev" / "results.json").read_text())
    assert report["results"][0]["blocks"][0]["rounds"] == 2


def test_killed_recorder_bag_is_readable_and_reindexable(tmp_path: Path, ros_env: dict[str, str]) -> None:
    from dacsac_trainer.bags.raw import BagReport, iter_raw
    from dacsac_trainer.bags.tools import reindex

    sys.path.insert(0, str(Path(__file__).parent))
    from node_procs import node_command

    env = {**ros_env, "OMP_NUM_THREADS": "1"}  # nodes started here: the test's reserved domain
    bag = tmp_path / "killed"
    logs = [open(tmp_path / f"{n}.log", "w") for n in ("rec", "sim", "pol")]  # noqa: SIM115
    ns = ["-r", "__ns:=/k"]
    rec = subprocess.Popen(
        [
            *node_command("dacsac_trainer", "bag_recorder"),
            "--ros-args",
            *ns,
            "-p",
            f"out:={bag}",
            "-p",
            "namespaces:=[k]",
            "-p",
            "chunk_interval:=0.2",
        ],
        env=env,
        stdout=logs[0],
        stderr=subprocess.STDOUT,
    )
    params = ["--ros-args", *ns, "--params-file", str(CONFIG / "ros_test.yaml")]
    sim = subprocess.Popen(
        [*node_command("uav_sim", "sim_node"), *params, "-p", "auto_reset:=true"],
        env=env,
        stdout=logs[1],
        stderr=subprocess.STDOUT,
    )
    pol = subprocess.Popen(
        [*node_command("dacsac_policy", "policy_node"), *params, "-p", f"checkpoint:={ACTOR}"],
        env=env,
        stdout=logs[2],
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 40
        mcap = bag / "killed_0.mcap"
        while time.monotonic() < deadline and not (mcap.exists() and mcap.stat().st_size > 60_000):
            time.sleep(0.2)
        time.sleep(0.5)
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=10)
    finally:
        for p in (sim, pol):
            p.send_signal(signal.SIGINT)
        for p in (sim, pol, rec):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        for f in logs:
            f.close()
    assert not (bag / "metadata.yaml").exists()
    report = BagReport()
    counts = Counter(m.topic for m in iter_raw(bag, report))
    assert counts["/k/depth/image"] > 5, (tmp_path / "rec.log").read_text()
    assert any("no metadata.yaml" in line for line in report.problem_lines())
    assert "complete" not in report.files[str(bag / "killed_0.mcap")]
    res = reindex(bag)
    assert res["messages"] == sum(counts.values())
    assert (bag / "metadata.yaml").exists() and (tmp_path / "killed.orig").is_dir()
    indep, _stamps, _infos = independent_read(bag)  # the repaired file has its summary: the seeking reader
    assert indep == counts


def test_ros_train_record_bag_holds_every_learned_episode_from_step_zero(tmp_path: Path) -> None:
    """``ros-train --record``: the trainer (wait_for_start) resets nothing before the recorder hears every
    simulator topic, so each episode the trainer learned is in the bag from its step 0, with its every
    step, and the bag has a weights marker for every version pushed."""
    bag, out = tmp_path / "bag", tmp_path / "run"
    res = _dacsac("ros-train", "--record", str(bag), "--episodes", "3", "--out", str(out),
                  "--config", str(CONFIG / "ros_test.yaml"),
                  "--train-config", str(CONFIG / "ros_test_learner.yaml"),
                  "--no-report", "--no-progress", "--max-wall-s", "150",
                  env=_env(), timeout=200)
    assert res.returncode == 0, res.stderr[-3000:]
    recorder_log = (out / "logs" / "recorder.log").read_text()
    assert "called /trainer_node/start: success=True" in recorder_log, recorder_log[-2000:]
    learned = json.loads((out / "trainer_summary.json").read_text())["episode_log"]
    assert len(learned) == 3
    counts, _stamps, infos = independent_read(bag)
    steps: dict[int, list[int]] = {}
    (info_topic,) = infos  # one simulator: /sim0/step_info
    ns = info_topic[: -len("step_info")]
    for episode_id, step, *_ in infos[info_topic]:
        steps.setdefault(int(episode_id), []).append(int(step))
    for ep in learned:  # step 0 (the reset's observation) and every step after it (a lockstep simulator
        # publishes an observation again when no answer came within republish_timeout: a busy host)
        assert sorted(set(steps.get(ep["episode_id"], []))) == list(range(ep["steps"] + 1)), (ep, steps)
    assert counts[ns + "cmd_vel"] >= sum(ep["steps"] for ep in learned)

    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:  # the weights markers: version 0 (latched) and one per learned episode
        conns = [c for c in reader.connections if c.topic == ns + "policy/weights"]
        versions = sorted(reader.deserialize(raw, c.msgtype).version for c, _t, raw in reader.messages(conns))
    assert versions == list(range(len(learned) + 1)), versions
