"""Two stacks on one machine: each ``dacsac ros-train`` reserves a ROS domain of its own by default, so
two runs started at once never disturb each other; two runs put on one domain on purpose are told so,
and their trainers stop with a message that names the other participants instead of stalling."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
from pathlib import Path

import pytest
from dacsac_ros.domains import RESERVED_BY_PARENT_ENV
from domains import self_choosing_env

CONFIG = Path(__file__).resolve().parents[1] / "ros_ws/src/dacsac_trainer/config/ros_test.yaml"


def _start(out: Path, env: dict[str, str], *extra: str) -> subprocess.Popen:
    cmd = ["dacsac", "ros-train", "--config", str(CONFIG), "--out", str(out), "--no-progress", "--no-report",
           *extra]
    return subprocess.Popen(cmd, env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _finish(proc: subprocess.Popen, timeout: float = 240) -> str:
    try:
        return proc.communicate(timeout=timeout)[0]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _check_clean_run(out: Path, episodes: int, output: str) -> int:
    """The run finished its budget alone on its domain; returns the domain id."""
    report = json.loads((out / "report.json").read_text())
    assert report["reason"] == "trainer finished", output[-3000:]
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == episodes, output[-3000:]
    logs = "\n".join(p.read_text() for p in (out / "logs").glob("*.log"))
    assert "other participant(s)" not in logs, f"{out.name}: another stack's traffic in its logs"
    # Episode 0 is the simulator's own, flown before the trainer's first reset: dropped in every run.
    foreign = re.findall(r"dropped episode (\d+) \(\d+ steps\): not started by this trainer", logs)
    assert set(foreign) <= {"0"}, f"{out.name}: dropped episodes {foreign} of another trainer"
    domain = json.loads((out / "logs" / "domain.json").read_text())
    assert domain["source"] == "domain_coordinator" and domain["reserved"] and not domain["shared"]
    assert f"ROS_DOMAIN_ID={domain['domain_id']} (domain_coordinator" in report["ros_domain"]
    assert f"ROS_DOMAIN_ID={domain['domain_id']}" in (out / "logs" / "trainer.log").read_text()
    return int(domain["domain_id"])


@pytest.mark.ros
@pytest.mark.slow
def test_two_runs_started_at_once_both_finish_on_domains_of_their_own(tmp_path: Path) -> None:
    """No ROS_DOMAIN_ID and no --domain-id, as a user types it twice: each run reserves its own domain
    and finishes its episode budget as a run alone would, seeing nothing of the other: no participant
    of the other stack in its logs, no episode it did not start, and in its trainer's counters no
    foreign episode but the simulator's own episode 0, no reset without an answer and no episode lost
    mid-way. These are what crosstalk produces, and unlike wall times they do not depend on how
    busy the machine is."""
    env = self_choosing_env()
    pair = [_start(tmp_path / name, env, "--episodes", "4") for name in ("first", "second")]
    outputs = {name: _finish(proc) for name, proc in zip(("first", "second"), pair, strict=True)}
    for name, proc in zip(("first", "second"), pair, strict=True):
        assert proc.returncode == 0, outputs[name][-3000:]
    ids = {name: _check_clean_run(tmp_path / name, 4, outputs[name]) for name in outputs}
    assert ids["first"] != ids["second"], ids
    for name in outputs:
        counters = json.loads((tmp_path / name / "trainer_summary.json").read_text())["counters"]
        assert counters["foreign_episodes"] <= 1, (name, counters)
        assert counters["reset_failures"] == 0 and counters["lost_episodes"] == 0, (name, counters)


@pytest.mark.ros
def test_a_shared_domain_is_warned_about_and_stops_both_trainers_by_name(
        tmp_path: Path, ros_env: dict[str, str]) -> None:
    """The test holds a domain and hands it to run A as A's own; run B names the same id with
    --domain-id. B warns at start that another run holds it; each simulator and policy node warns
    about the other stack's writers; both trainers log an error naming them and stop, and ros-train
    says why."""
    domain = ros_env["ROS_DOMAIN_ID"]
    assert ros_env[RESERVED_BY_PARENT_ENV] == domain
    budget = ["--episodes", "500", "--max-wall-s", "150"]
    a = _start(tmp_path / "a", ros_env, *budget)
    b_env = {k: v for k, v in ros_env.items() if k not in ("ROS_DOMAIN_ID", RESERVED_BY_PARENT_ENV)}
    b = _start(tmp_path / "b", b_env, "--domain-id", domain, *budget)
    out_a, out_b = _finish(a), _finish(b)
    assert "WARNING" not in out_a.split("\n", 1)[0] and f"ROS_DOMAIN_ID={domain} (ROS_DOMAIN_ID" in out_a
    assert f"WARNING: ROS_DOMAIN_ID={domain} is held by another run on this host" in out_b
    for name, proc, output in (("a", a, out_a), ("b", b, out_b)):
        assert proc.returncode == 1, output[-3000:]
        report = json.loads((tmp_path / name / "report.json").read_text())
        assert report["reason"].startswith("trainer stopped (another stack on this ROS domain)"), report
        assert f"on ROS_DOMAIN_ID={domain}: /" in report["reason"], report["reason"]
        logs = tmp_path / name / "logs"
        trainer = (logs / "trainer.log").read_text()
        assert "[ERROR] [trainer_node]:" in trainer and "other participant(s)" in trainer
        assert "stopped: another stack shares this run's topics: saving the final checkpoint" in trainer
        assert (tmp_path / name / "checkpoint.pt").is_file()
        for node in ("sim0", "policy0"):
            text = (logs / f"{node}.log").read_text()
            warnings = [line for line in text.splitlines()
                        if "[WARN]" in line and "other participant(s)" in line]
            assert warnings, f"{name}/{node}: no warning about the other stack"
            assert len(warnings) == len(set(warnings)), "each finding is said once"
