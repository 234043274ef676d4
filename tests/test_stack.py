"""The multi-process launcher (``dacsac ros-train``): process groups, clean shutdown, parameters."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml
from dacsac_trainer import launcher
from dacsac_trainer.launcher import config, progress, supervise

# A child that ignores SIGINT and SIGTERM according to its arguments and spawns a grandchild.
STUBBORN = textwrap.dedent(
    """
    import os, signal, subprocess, sys, time
    mode = sys.argv[1]
    if mode in ("ignore_int", "ignore_all"):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if mode == "ignore_all":
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if mode == "graceful":
        def bye(*_):
            print("saved checkpoint", flush=True)
            sys.exit(0)
        signal.signal(signal.SIGINT, bye)
    grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    print("pids", os.getpid(), grandchild.pid, flush=True)
    while True:
        time.sleep(0.05)
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); treat it as gone.
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _survivors(pids: list[int], timeout: float = 10.0) -> list[int]:
    """The pids still alive once the others are gone, or after ``timeout`` (a killed process is gone
    when it has been reaped, a moment after the signal)."""
    deadline = time.monotonic() + timeout
    while (alive := [pid for pid in pids if _alive(pid)]) and time.monotonic() < deadline:
        time.sleep(0.05)
    return alive


def test_supervisor_escalates_and_leaves_no_orphans(tmp_path: Path, monkeypatch) -> None:
    sup = supervise.Supervisor(tmp_path, dict(os.environ))
    script = tmp_path / "stubborn.py"
    script.write_text(STUBBORN)
    children = []
    for mode in ("graceful", "ignore_int", "ignore_all"):
        spec = config.ProcessSpec(mode, "none", "none", stop_grace_s=1.0)
        monkeypatch.setattr(spec, "argv", lambda _exe=None, m=mode: [sys.executable, str(script), m])
        children.append(sup.start(spec))
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(any(x.startswith("pids") for x in c.tail)
                                                  for c in children):
        time.sleep(0.05)
    pids = {c.spec.name: [int(x) for x in next(t for t in c.tail if t.startswith("pids")).split()[1:]]
            for c in children}
    t0 = time.monotonic()
    codes = sup.stop(kill_after_s=1.0)
    took = time.monotonic() - t0
    assert codes["graceful"] == 0
    assert codes["ignore_int"] == -signal.SIGTERM
    assert codes["ignore_all"] == -signal.SIGKILL
    assert took < 10
    assert "saved checkpoint" in (tmp_path / "graceful.log").read_text()
    leftovers = _survivors([pid for group in pids.values() for pid in group])
    assert leftovers == [], f"orphans left: {leftovers}"


def test_second_interrupt_cuts_the_grace_periods(tmp_path: Path, monkeypatch) -> None:
    sup = supervise.Supervisor(tmp_path, dict(os.environ))
    script = tmp_path / "stubborn.py"
    script.write_text(STUBBORN)
    spec = config.ProcessSpec("stubborn", "none", "none", stop_grace_s=60.0)
    monkeypatch.setattr(spec, "argv", lambda _exe=None: [sys.executable, str(script), "ignore_all"])
    child = sup.start(spec)
    _wait_for(lambda: any(x.startswith("pids") for x in child.tail), 30, "the child to start")
    sup.hurry.set()
    t0 = time.monotonic()
    codes = sup.stop(kill_after_s=60.0)
    assert codes["stubborn"] == -signal.SIGKILL and time.monotonic() - t0 < 10


def test_child_environment_forces_localhost_unless_opted_in(monkeypatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.delenv("DACSAC_DISCOVERY_RANGE", raising=False)
    assert supervise.child_environment()["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert supervise.child_environment("subnet")["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    monkeypatch.setenv("DACSAC_DISCOVERY_RANGE", "SUBNET")
    assert supervise.child_environment()["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    with pytest.raises(ValueError):
        config.discovery_range("everywhere")
    assert supervise.child_environment(domain_id=17)["ROS_DOMAIN_ID"] == "17"


def test_specs_namespaces_and_parameters(tmp_path: Path) -> None:
    cfg = tmp_path / "stack.yaml"
    cfg.write_text(yaml.safe_dump({
        "/dacsac_stack": {"ros__parameters": {"world": "env2", "episodes": 7, "num_sims": 1}},
        "/**/trainer_node": {"ros__parameters": {"updates_per_step": 0.5}},
    }))
    parser = __import__("argparse").ArgumentParser()
    launcher.add_arguments(parser)
    opts = config.options_from_args(parser.parse_args(["--config", str(cfg), "--num-sims", "2",
                                                      "--out", str(tmp_path / "o")]))
    assert (opts.world, opts.episodes, opts.num_sims, opts.discovery) == ("env2", 7, 2, "LOCALHOST")
    specs = config.build_specs(opts)
    assert [s.name for s in specs] == ["sim0", "policy0", "sim1", "policy1", "trainer"]
    argv = specs[2].argv(Path("/bin/sim_node"))
    assert argv[:4] == ["/bin/sim_node", "--ros-args", "-r", "__ns:=/sim1"]
    assert ["--params-file", str(cfg)] == argv[4:6]
    assert "world:=\"env2\"" in argv
    trainer = specs[-1].argv(Path("/bin/trainer_node"))
    assert "namespaces:=[\"sim0\", \"sim1\"]" in trainer and "episodes:=7" in trainer
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"/dacsac_stack": {"ros__parameters": {"wrold": "env1"}}}))
    with pytest.raises(ValueError, match="wrold"):
        config.options_from_args(parser.parse_args(["--config", str(bad)]))


def test_progress_lines_parse() -> None:
    line = '[INFO] [trainer_node]: DACSAC_PROGRESS {"episode": 3, "success_rate": 0.5}'
    assert progress.parse_progress(line) == {"episode": 3, "success_rate": 0.5}
    assert progress.parse_progress("DACSAC_PROGRESS {broken") is None
    assert progress.parse_progress("nothing here") is None


def test_ros_train_help_runs() -> None:
    code = "import sys; from dacsac_trainer.cli import main; sys.exit(main(['ros-train', '--help']))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "invalid choice" not in out.stderr, "ros-train is not registered in cli.py"
    assert out.returncode == 0, out.stderr
    assert "--num-sims" in out.stdout


def _wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def _progress(out: Path) -> list[dict]:
    import json

    path = out / "progress.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.mark.ros
def test_ros_train_ctrl_c_checkpoints_reaps_and_resumes(repo_root: Path, tmp_path: Path,
                                                        ros_env: dict[str, str]) -> None:
    """Ctrl-C mid-run: the trainer saves its checkpoint, every child is reaped; --resume continues."""
    import json

    from dacsac_trainer.checkpoint import load_learner

    cfg = repo_root / "ros_ws/src/dacsac_trainer/config/ros_test.yaml"
    out = tmp_path / "run"
    base = ["dacsac", "ros-train", "--config", str(cfg), "--out", str(out), "--no-progress"]
    proc = subprocess.Popen([*base, "--episodes", "200", "--eval-rounds", "0"], env=ros_env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        _wait_for(lambda: any(p.get("episode", 0) >= 2 for p in _progress(out)) or proc.poll() is not None,
                  120, "two trained episodes")
        assert proc.poll() is None, proc.communicate()[0][-3000:]
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)  # what Ctrl-C delivers to the foreground process
        output = proc.communicate(timeout=90)[0]
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, output[-3000:]
    assert took < 60, f"shutdown took {took:.0f} s"
    assert "stopped by SIGINT" in output
    pids = json.loads((out / "logs" / "pids.json").read_text())
    assert set(pids) == {"sim0", "policy0", "trainer"}
    assert _survivors(list(pids.values())) == [], "children left running"
    learner, extra = load_learner(out / "checkpoint.pt")
    done = int(extra["episode"])
    assert done >= 2 and learner.version >= 1
    assert "shutdown requested: saving the final checkpoint" in (out / "logs" / "trainer.log").read_text()

    # Resume: the budget counts the episodes already learned.
    result = subprocess.run([*base, "--episodes", str(done + 2), "--resume", "--eval-rounds", "1",
                             "--eval-final"],
                            env=ros_env, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads((out / "trainer_summary.json").read_text())
    assert summary["episodes"] == done + 2
    rows = (out / "progress.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, done + 3))
    _, extra2 = load_learner(out / "checkpoint.pt")
    assert extra2["episode"] == done + 2 and len(extra2["rewards"]) == done + 2
    report = json.loads((out / "report.json").read_text())
    assert report["checkpoint"] == str(out / "checkpoint.pt")
    assert report["evaluation"]["rounds"] == 1, report.get("evaluation_error")
    assert "## Evaluation: final checkpoint" in (out / "report.md").read_text()


@pytest.mark.ros
def test_ros_train_two_simulators_feed_one_trainer(repo_root: Path, tmp_path: Path,
                                                   ros_env: dict[str, str]) -> None:
    """--num-sims 2: /sim0 and /sim1 (each with its own policy node) both deliver whole episodes."""
    import csv
    import json
    import re

    cfg = repo_root / "ros_ws/src/dacsac_trainer/config/ros_test.yaml"
    out = tmp_path / "two"
    cmd = ["dacsac", "ros-train", "--config", str(cfg), "--out", str(out), "--num-sims", "2",
           "--episodes", "4",
           "--no-progress", "--no-report"]
    result = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 4 and {r["ns"] for r in rows} == {"sim0", "sim1"}
    for ns in ("sim0", "sim1"):
        log = (out / "logs" / f"{ns}.log").read_text()
        steps = {int(e): int(n) for e, n in re.findall(r"episode (\d+) ended: \w+ after (\d+) steps", log)}
        for r in rows:
            if r["ns"] == ns:
                assert int(r["steps"]) == steps[int(r["episode_id"])]
    pids = json.loads((out / "logs" / "pids.json").read_text())
    assert set(pids) == {"sim0", "policy0", "sim1", "policy1", "trainer"}
    assert [n for n, pid in pids.items() if _alive(pid)] == []


def test_shipped_stack_yamls_and_launch_files(repo_root: Path, tmp_path: Path) -> None:
    """make_train.yaml builds a run; the bringup launch files compile (launch_ros is not on PyPI)."""
    import argparse
    import py_compile

    parser = argparse.ArgumentParser()
    launcher.add_arguments(parser)
    cfg = repo_root / "ros_ws/src/dacsac_trainer/config/make_train.yaml"
    opts = config.options_from_args(parser.parse_args(["--config", str(cfg)]))
    assert opts.world == "env1" and opts.num_sims == 1 and opts.eval_rounds >= 50
    assert opts.action_mode == "discrete"  # the design card's commands, chosen by docs/ros.md's tables
    argv = ["--config", str(cfg), "--action-mode", "continuous"]
    override = config.options_from_args(parser.parse_args(argv))
    assert override.action_mode == "continuous"
    assert str(opts.out_dir) == "runs/make-train"  # where `make eval` looks for checkpoint.pt
    assert [s.name for s in config.build_specs(opts)] == ["sim0", "policy0", "trainer"]
    for name in ("train.launch.py", "fly.launch.py"):
        py_compile.compile(str(repo_root / "ros_ws/src/dacsac_bringup/launch" / name),
                           cfile=str(tmp_path / (name + "c")), doraise=True)
    for path in (repo_root / "ros_ws/src/dacsac_bringup/config").glob("*.yaml"):
        data = yaml.safe_load(path.read_text())
        assert all(isinstance(v, dict) and "ros__parameters" in v for v in data.values()), path
