"""Train DAC-SAC over the ROS 2 nodes: start simulator(s), policy node(s) and the trainer as separate
processes (what ``ros2 launch dacsac_bringup train.launch.py`` does on an apt/Docker ROS install),
show the trainer's progress, stop everything cleanly on Ctrl-C, then write a report.

Every child gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless ``--discovery`` (or the
environment variable ``DACSAC_DISCOVERY_RANGE``) opts in to ``SUBNET`` for simulators on other
machines. With ``--num-sims N`` the simulators and their policy nodes live in the namespaces
``/sim0`` .. ``/simN-1`` (one policy node per simulator) and one trainer serves them all.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml

PROGRESS_PREFIX = "DACSAC_PROGRESS "
STACK_KEY = "/dacsac_stack"  # the launcher's own section in a stack YAML file (ignored by the nodes)
DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
REPO_ROOT = Path(__file__).resolve().parents[4] if len(Path(__file__).resolve().parents) > 4 else Path.cwd()


# --------------------------------------------------------------------------- environment


def discovery_range(requested: str | None = None) -> str:
    """The discovery range children get: LOCALHOST unless explicitly opted in."""
    value = (requested or os.environ.get("DACSAC_DISCOVERY_RANGE") or "LOCALHOST").upper()
    if value not in DISCOVERY_RANGES:
        raise ValueError(f"discovery range {value!r} is not one of {DISCOVERY_RANGES}")
    return value


def child_environment(discovery: str | None = None, domain_id: int | None = None,
                      base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for every child process: discovery range forced, unbuffered Python output."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range(discovery)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env.setdefault("RCUTILS_CONSOLE_OUTPUT_FORMAT", "[{severity}] [{name}]: {message}")
    # One torch thread per process: on a small machine N processes x N threads only thrash.
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def find_executable(package: str, executable: str) -> Path:
    """Locate ``lib/<package>/<executable>`` the way ``ros2 run`` does (AMENT_PREFIX_PATH), then the repo."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(str(REPO_ROOT / "ros_ws" / "install" / package))
    for prefix in prefixes:
        path = Path(prefix) / "lib" / package / executable
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(
        f"executable {package}/{executable} not found under AMENT_PREFIX_PATH or ros_ws/install; "
        "run 'make setup' and 'source env.sh'"
    )


def format_param(value: Any) -> str:
    """A parameter value as ``-p name:=value`` expects it (YAML syntax)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_param(v) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value)  # a quoted YAML string: "5" stays a string
    return str(value)


@dataclass
class ProcessSpec:
    """One node process: ``<exe> --ros-args -r __ns:=<ns> -r __node:=<name> --params-file ... -p ...``."""

    name: str  # label in logs and the progress display
    package: str
    executable: str
    namespace: str = ""
    node_name: str | None = None
    params_files: list[Path] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    remaps: dict[str, str] = field(default_factory=dict)
    role: str = "node"  # "trainer" is the one whose exit ends the run
    stop_grace_s: float = 5.0

    def argv(self, executable_path: Path | None = None) -> list[str]:
        exe = executable_path or find_executable(self.package, self.executable)
        cmd = [str(exe), "--ros-args"]
        if self.namespace:
            cmd += ["-r", f"__ns:=/{self.namespace.strip('/')}"]
        if self.node_name:
            cmd += ["-r", f"__node:={self.node_name}"]
        for src, dst in self.remaps.items():
            cmd += ["-r", f"{src}:={dst}"]
        for path in self.params_files:
            cmd += ["--params-file", str(path)]
        for key, value in self.parameters.items():
            cmd += ["-p", f"{key}:={format_param(value)}"]
        return cmd


# --------------------------------------------------------------------------- supervision


class Child:
    """A started node process in its own process group, its output copied to a log file."""

    def __init__(self, spec: ProcessSpec, argv: list[str], env: dict[str, str], log_path: Path,
                 on_line: Callable[[Child, str], None] | None = None, echo: IO[str] | None = None) -> None:
        self.spec = spec
        self.argv = argv
        self.log_path = log_path
        self._on_line = on_line
        self._echo = echo
        self._log = log_path.open("a", buffering=1)
        self._log.write(f"$ {' '.join(argv)}\n")
        self.proc = subprocess.Popen(
            argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1, start_new_session=True,  # own group: Ctrl-C reaches us, we forward it
        )
        self.tail: list[str] = []
        self._reader = threading.Thread(target=self._read, name=f"read-{spec.name}", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self._log.write(line + "\n")
            self.tail = [*self.tail[-39:], line]
            if self._on_line is not None:
                try:
                    self._on_line(self, line)
                except Exception as exc:  # a display problem never kills the run
                    self._log.write(f"(stack: progress handler failed: {exc!r})\n")
            if self._echo is not None and not line.startswith(PROGRESS_PREFIX):
                self._echo.write(f"[{self.spec.name}] {line}\n")

    def poll(self) -> int | None:
        return self.proc.poll()

    def signal_group(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, sig)

    def group_alive(self) -> bool:
        """True while any process of this child's group (the node or anything it spawned) lives."""
        try:
            os.killpg(self.proc.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    def close(self) -> None:
        self._reader.join(timeout=5)
        with contextlib.suppress(Exception):
            self._log.close()


class Supervisor:
    """Start children, watch them, and stop them all: SIGINT, then SIGTERM, then SIGKILL, per group."""

    def __init__(self, log_dir: Path, env: dict[str, str], echo: IO[str] | None = None,
                 on_line: Callable[[Child, str], None] | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = env
        self.echo = echo
        self.on_line = on_line
        self.children: list[Child] = []
        self.hurry = threading.Event()  # set: cut every grace period short (SIGTERM, then SIGKILL)

    def start(self, spec: ProcessSpec) -> Child:
        argv = spec.argv()
        child = Child(spec, argv, self.env, self.log_dir / f"{spec.name}.log", self.on_line, self.echo)
        self.children.append(child)
        return child

    def exited(self) -> list[Child]:
        return [c for c in self.children if c.poll() is not None]

    def stop(self, children: Sequence[Child] | None = None, term_after_s: float | None = None,
             kill_after_s: float = 5.0) -> dict[str, int | None]:
        """Stop ``children`` (all by default) and reap them; returns each one's exit code."""
        targets = list(self.children if children is None else children)
        for child in targets:
            if child.poll() is None:
                child.signal_group(signal.SIGINT)
        self._wait(targets, lambda c: c.spec.stop_grace_s if term_after_s is None else term_after_s)
        for child in targets:
            if child.poll() is None or child.group_alive():
                child.signal_group(signal.SIGTERM)
        self._wait(targets, lambda c: kill_after_s)
        for child in targets:
            if child.poll() is None or child.group_alive():
                child.signal_group(signal.SIGKILL)
        codes = {}
        for child in targets:
            try:
                codes[child.spec.name] = child.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL does not fail
                codes[child.spec.name] = None
            child.close()
        return codes

    def _wait(self, children: Sequence[Child], grace: Callable[[Child], float]) -> None:
        deadlines = {id(c): time.monotonic() + grace(c) for c in children}
        while True:
            alive = [c for c in children if c.poll() is None or c.group_alive()]
            if not alive or all(time.monotonic() >= deadlines[id(c)] for c in alive) or self.hurry.is_set():
                return
            time.sleep(0.05)


# --------------------------------------------------------------------------- configuration


@dataclass
class StackOptions:
    """What ``dacsac ros-train`` runs; read from a stack YAML and the command line."""

    config_path: Path | None = None  # the stack YAML (also the ROS params file for every node)
    world: str = "env1"
    episodes: int = 100
    num_sims: int = 1
    out_dir: Path = Path("runs/ros-train")
    seed: int = 0
    train_config: str = ""  # learner config YAML (dacsac_trainer config format); "" = built-in defaults
    eval_rounds: int = 50
    eval_world: str = "env1"
    resume: bool = False
    discovery: str | None = None
    domain_id: int | None = None
    trainer_stop_grace_s: float = 60.0
    startup_timeout_s: float = 120.0
    max_wall_s: float = 0.0  # 0 = no limit
    echo: bool = False
    progress: bool = True
    report: bool = True
    sim_parameters: dict[str, Any] = field(default_factory=dict)
    policy_parameters: dict[str, Any] = field(default_factory=dict)
    trainer_parameters: dict[str, Any] = field(default_factory=dict)

    @property
    def namespaces(self) -> list[str]:
        return [f"sim{k}" for k in range(self.num_sims)]


def load_stack_yaml(path: Path) -> dict[str, Any]:
    """The launcher's section (``/dacsac_stack: ros__parameters:``) of a stack YAML file."""
    with Path(path).open() as fh:
        data = yaml.safe_load(fh) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: top level must be a mapping")
    section = data.get(STACK_KEY, {}) or {}
    params = section.get("ros__parameters", {}) if isinstance(section, dict) else {}
    if not isinstance(params, dict):
        raise ValueError(f"{path}: {STACK_KEY}.ros__parameters must be a mapping")
    return params


def resolve_config_path(value: str, relative_to: Path | None) -> str:
    """A path written in a stack YAML: absolute, or relative to that file, or as given."""
    if not value:
        return value
    path = Path(value)
    if not path.is_absolute() and relative_to is not None and (relative_to.parent / path).exists():
        path = relative_to.parent / path
    return str(path.resolve()) if path.exists() else value


def options_from_args(args: argparse.Namespace) -> StackOptions:
    opts = StackOptions()
    config_path = Path(args.config).resolve() if getattr(args, "config", None) else None
    if config_path is not None:
        opts.config_path = config_path
        for key, value in load_stack_yaml(config_path).items():
            if key == "out_dir":
                opts.out_dir = Path(value)
            elif hasattr(opts, key) and key not in ("config_path",):
                setattr(opts, key, value)
            else:
                raise ValueError(f"{config_path}: unknown {STACK_KEY} parameter {key!r}")
        opts.train_config = resolve_config_path(opts.train_config, config_path)
    for key in ("world", "episodes", "num_sims", "seed", "eval_rounds", "discovery", "domain_id",
                "max_wall_s"):
        value = getattr(args, key, None)
        if value is not None:
            setattr(opts, key, value)
    if getattr(args, "out", None):
        opts.out_dir = Path(args.out)
    if getattr(args, "train_config", None):
        opts.train_config = str(Path(args.train_config).resolve())
    opts.resume = bool(getattr(args, "resume", False) or opts.resume)
    opts.echo = bool(getattr(args, "verbose", False) or opts.echo)
    if getattr(args, "no_report", False):
        opts.report = False
    if getattr(args, "no_progress", False):
        opts.progress = False
    if opts.num_sims < 1:
        raise ValueError("--num-sims must be at least 1")
    if opts.episodes < 1:
        raise ValueError("--episodes must be at least 1")
    opts.discovery = discovery_range(opts.discovery)
    return opts


# Simulator parameters that mirror uav_sim EnvConfig fields of the learner config's ``env`` section.
SIM_ENV_KEYS = ("image_width", "image_height", "hfov_deg", "max_range", "renderer", "control_period",
                "max_steps")


def sim_parameters_from_train_config(path: str) -> dict[str, Any]:
    """The simulator parameters a learner config fixes (its ``env`` section), so that the simulator
    renders what the learner was configured for, as ``dacsac train`` would."""
    from dacsac_trainer.config import load_config  # deferred: pulls in torch

    env = load_config(path or None).env or {}
    return {k: env[k] for k in SIM_ENV_KEYS if k in env}


def build_specs(opts: StackOptions) -> list[ProcessSpec]:
    """The processes of one training run: N simulators, N policy nodes, one trainer."""
    params_files = [opts.config_path] if opts.config_path is not None else []
    out = opts.out_dir.resolve()
    specs: list[ProcessSpec] = []
    from_learner = sim_parameters_from_train_config(opts.train_config)
    for k, ns in enumerate(opts.namespaces):
        sim_params = {"world": opts.world, "seed": int(opts.seed) + 1000 * k, **from_learner,
                      **opts.sim_parameters}
        specs.append(ProcessSpec(f"sim{k}", "uav_sim", "sim_node", namespace=ns, params_files=params_files,
                                 parameters=sim_params))
        specs.append(ProcessSpec(f"policy{k}", "dacsac_policy", "policy_node", namespace=ns,
                                 params_files=params_files,
                                 parameters={"seed": int(opts.seed) + 1000 * k + 1,
                                             **opts.policy_parameters}))
    trainer_params: dict[str, Any] = {
        "namespaces": opts.namespaces,
        "episodes": int(opts.episodes),
        "checkpoint_dir": str(out),
        "resume": bool(opts.resume),
        "seed": int(opts.seed),
        "world": opts.world,
        **opts.trainer_parameters,
    }
    if opts.train_config:
        trainer_params["config"] = str(opts.train_config)
    specs.append(ProcessSpec("trainer", "dacsac_trainer", "trainer_node", params_files=params_files,
                             parameters=trainer_params, role="trainer",
                             stop_grace_s=opts.trainer_stop_grace_s))
    return specs


# --------------------------------------------------------------------------- progress


def parse_progress(line: str) -> dict[str, Any] | None:
    """The JSON object of a trainer progress line (anywhere in the line, after the log prefix)."""
    idx = line.find(PROGRESS_PREFIX)
    if idx < 0:
        return None
    try:
        obj = json.loads(line[idx + len(PROGRESS_PREFIX):])
    except json.JSONDecodeError:
        return None
    return obj if isinstance(obj, dict) else None


class ProgressView:
    """A tqdm bar over episodes, fed from the trainer's progress lines."""

    def __init__(self, total: int, enabled: bool = True, initial: int = 0) -> None:
        self.total = total
        self.last: dict[str, Any] = {}
        self.lock = threading.Lock()
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="ep", desc="ros-train", dynamic_ncols=True,
                            file=sys.stderr)

    def update(self, progress: dict[str, Any]) -> None:
        with self.lock:
            self.last = progress
            if self.bar is None:
                return
            episode = int(progress.get("episode", self.bar.n))
            if episode > self.bar.n:
                self.bar.update(episode - self.bar.n)
            post = {}
            for key, fmt in (("success_rate", "{:.0%}"), ("reward", "{:.1f}"), ("transitions", "{}"),
                             ("version", "{}")):
                if key in progress and progress[key] is not None:
                    with contextlib.suppress(TypeError, ValueError):
                        post[{"success_rate": "succ", "reward": "R", "transitions": "steps",
                              "version": "v"}[key]] = fmt.format(progress[key])
            self.bar.set_postfix(post, refresh=True)

    def write(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------- the run


@dataclass
class StackResult:
    returncode: int
    reason: str
    wall_s: float
    exit_codes: dict[str, int | None]
    last_progress: dict[str, Any]
    out_dir: Path
    interrupted: bool = False


class _Interrupt:
    """Turn SIGINT/SIGTERM into a flag (the main loop then stops the children in order)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.repeated = threading.Event()  # a second signal: stop waiting for graceful exits
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Interrupt:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, _frame: Any) -> None:
        # Never raise here: the children must still be stopped and reaped (no orphans).
        if self.signum is not None:
            self.repeated.set()
        self.signum = signum

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def run_stack(opts: StackOptions, specs: list[ProcessSpec] | None = None) -> StackResult:
    """Start the processes, wait for the trainer to finish (or a signal, or a crash), stop the rest."""
    specs = build_specs(opts) if specs is None else specs
    out = opts.out_dir.resolve()
    out.mkdir(parents=True, exist_ok=True)
    env = child_environment(opts.discovery, opts.domain_id)
    view = ProgressView(int(opts.episodes), enabled=opts.progress)
    progress_log = (out / "progress.jsonl").open("a", buffering=1)

    def on_line(child: Child, line: str) -> None:
        progress = parse_progress(line)
        if progress is not None and child.spec.role == "trainer":
            progress_log.write(json.dumps(progress) + "\n")
            view.update(progress)

    supervisor = Supervisor(out / "logs", env, echo=sys.stderr if opts.echo else None, on_line=on_line)
    hurry_thread: threading.Thread | None = None
    started = time.monotonic()
    reason, returncode, interrupted = "trainer finished", 0, False
    codes: dict[str, int | None] = {}
    with _Interrupt() as interrupt:

        def _watch_repeat() -> None:
            interrupt.repeated.wait()
            supervisor.hurry.set()

        hurry_thread = threading.Thread(target=_watch_repeat, daemon=True)
        hurry_thread.start()
        try:
            for spec in specs:
                supervisor.start(spec)
            pids = {c.spec.name: c.pid for c in supervisor.children}
            (out / "logs" / "pids.json").write_text(json.dumps(pids) + "\n")
            trainer = next(c for c in supervisor.children if c.spec.role == "trainer")
            while True:
                if interrupt.signum is not None:
                    reason = f"stopped by {signal.Signals(interrupt.signum).name}"
                    returncode, interrupted = 130 if interrupt.signum == signal.SIGINT else 143, True
                    break
                if trainer.poll() is not None:
                    code = trainer.poll()
                    reason = "trainer finished" if code == 0 else f"trainer exited with code {code}"
                    returncode = 0 if code == 0 else 1
                    break
                dead = [c for c in supervisor.exited() if c is not trainer]
                if dead:
                    names = ", ".join(f"{c.spec.name} (code {c.poll()})" for c in dead)
                    reason, returncode = f"{names} exited before the trainer finished", 1
                    for c in dead:
                        view.write(f"--- last lines of {c.spec.name} ({c.log_path}):\n"
                                   + "\n".join(c.tail[-15:]))
                    break
                if opts.max_wall_s and time.monotonic() - started > opts.max_wall_s:
                    reason, interrupted = f"wall-clock limit {opts.max_wall_s:.0f} s reached", True
                    break
                time.sleep(0.2)
        finally:
            # The trainer first (it saves its checkpoint on SIGINT) while the others still run, then the rest.
            trainers = [c for c in supervisor.children if c.spec.role == "trainer"]
            others = [c for c in supervisor.children if c.spec.role != "trainer"]
            codes.update(supervisor.stop(trainers))
            codes.update(supervisor.stop(others))
            view.close()
            progress_log.close()
    if returncode == 1:
        trainer_child = next((c for c in supervisor.children if c.spec.role == "trainer"), None)
        if trainer_child is not None and codes.get("trainer") not in (0, None):
            print(f"--- last lines of the trainer ({trainer_child.log_path}):\n"
                  + "\n".join(trainer_child.tail[-20:]), file=sys.stderr)
    wall = time.monotonic() - started
    return StackResult(returncode, reason, wall, codes, dict(view.last), out, interrupted)


# --------------------------------------------------------------------------- report


def write_report(opts: StackOptions, result: StackResult) -> dict[str, Any]:
    """Evaluate the final checkpoint in-process and write ``report.json`` / ``report.md``."""
    out = result.out_dir
    report: dict[str, Any] = {
        "reason": result.reason,
        "wall_s": round(result.wall_s, 1),
        "world": opts.world,
        "num_sims": opts.num_sims,
        "episodes_budget": opts.episodes,
        "last_progress": result.last_progress,
        "exit_codes": result.exit_codes,
    }
    checkpoint = find_checkpoint(out)
    report["checkpoint"] = str(checkpoint) if checkpoint else None
    curve = out / "reward_curve.png"
    report["reward_curve"] = str(curve) if curve.exists() else None
    best = out / "best.pt"
    report["best_checkpoint"] = str(best) if best.is_file() else None
    if checkpoint is not None and opts.report and opts.eval_rounds > 0:
        for key, path in (("evaluation", checkpoint), ("evaluation_best", best if best.is_file() else None)):
            if path is None:
                continue
            if key == "evaluation_best" and isinstance(report.get("evaluation"), dict) \
                    and _weights_version(path) == report["evaluation"]["weights_version"]:
                report[key] = {**report["evaluation"], "checkpoint": str(path), "same_as_final": True}
                continue  # best.pt holds the final weights: the same flights again would tell nothing
            print(f"ros-train: evaluating {path.name} on {opts.eval_world}, {opts.eval_rounds} rounds",
                  file=sys.stderr)
            try:
                report[key] = evaluate_checkpoint(path, opts.eval_world, opts.eval_rounds, opts.seed, out)
            except Exception as exc:  # the training result stands even if the evaluation cannot run
                report[f"{key}_error"] = f"{type(exc).__name__}: {exc}"
    (out / "report.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    (out / "report.md").write_text(report_markdown(report))
    return report


def find_checkpoint(out: Path) -> Path | None:
    for name in ("checkpoint.pt", "final.pt", "last.pt"):
        if (out / name).is_file():
            return out / name
    found = sorted(out.glob("*.pt"), key=lambda p: p.stat().st_mtime)
    return found[-1] if found else None


def _weights_version(path: Path) -> int | None:
    try:
        from dacsac_trainer.checkpoint import read_checkpoint

        return int(read_checkpoint(path)["learner"]["counters"]["version"])
    except Exception:
        return None


def evaluate_checkpoint(checkpoint: Path, world: str, rounds: int, seed: int, out: Path) -> dict[str, Any]:
    """``dacsac eval`` in this process: deterministic flights of the checkpoint's actor, seeded rounds."""
    import torch  # deferred: torch and the simulator load only when needed
    from dacsac_policy.policy import Policy

    from dacsac_trainer import evaluate
    from dacsac_trainer.checkpoint import read_checkpoint
    from dacsac_trainer.config import TrainConfig

    torch.set_num_threads(1)
    policy = Policy.from_checkpoint(checkpoint)
    cfg = TrainConfig.from_dict(read_checkpoint(checkpoint)["learner"]["config"])
    eval_dir = out / f"eval_{checkpoint.stem}"
    eval_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    entry = evaluate.evaluate_world(policy, cfg, world, None, [int(rounds)], 20_000 + int(seed), eval_dir)
    entry["table"] = "III" if world in ("env1", "env2") else ""
    report = {"checkpoint": str(checkpoint), "weights_version": policy.version, "results": [entry]}
    (eval_dir / "results.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    table = evaluate.to_markdown(report).replace("](topview", f"]({eval_dir.name}/topview")
    (eval_dir / "results.md").write_text(evaluate.to_markdown(report))
    block = entry["blocks"][0]
    return {"checkpoint": str(checkpoint), "world": world, "rounds": block["rounds"],
            "success_rate": block["success_rate"], "outcomes": block["outcomes"],
            "mean_reward": round(float(block["mean_reward"]), 2), "weights_version": policy.version,
            "topview": entry.get("topview"), "seconds": round(time.monotonic() - t0, 1),
            "table_markdown": table}


def report_markdown(report: dict[str, Any]) -> str:
    lines = ["# dacsac ros-train report", ""]
    for key in ("reason", "wall_s", "world", "num_sims", "episodes_budget", "checkpoint", "best_checkpoint",
                "reward_curve"):
        lines.append(f"- {key}: {report.get(key)}")
    prog = report.get("last_progress") or {}
    if prog:
        lines.append(f"- last progress: {json.dumps(prog)}")
    titles = (("evaluation", "final checkpoint"), ("evaluation_best", "best.pt (best periodic evaluation)"))
    for key, title in titles:
        ev = report.get(key)
        if isinstance(ev, dict):
            if ev.get("same_as_final"):
                lines += ["", f"## Evaluation: {title}", "",
                          f"best.pt holds the final weights (v{ev['weights_version']}): see above."]
                continue
            lines += ["", f"## Evaluation: {title}", "",
                      f"{ev['world']}, {ev['rounds']} deterministic rounds: success rate "
                      f"{ev['success_rate']:.3f}, outcomes {ev['outcomes']}, "
                      f"mean reward {ev['mean_reward']}, weights v{ev['weights_version']}",
                      "", str(ev.get("table_markdown", "")).replace("# Evaluation of", "### Evaluation of")]
        if report.get(f"{key}_error"):
            lines += ["", f"Evaluation of the {title} failed: {report[f'{key}_error']}"]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="stack YAML (launcher section + ROS parameters of every node)")
    parser.add_argument("--world", help="world to train in (env1, env2, env3, or a YAML path)")
    parser.add_argument("--episodes", type=int, help="episode budget of the trainer")
    parser.add_argument("--num-sims", dest="num_sims", type=int,
                        help="simulators in namespaces /sim0../simN-1, each with its own policy node")
    parser.add_argument("--out", help="output folder (checkpoints, logs, report)")
    parser.add_argument("--train-config", dest="train_config", help="learner config YAML for the trainer")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--eval-rounds", dest="eval_rounds", type=int, help="evaluation episodes at the end")
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    parser.add_argument("--discovery", choices=[r.lower() for r in DISCOVERY_RANGES] + list(DISCOVERY_RANGES),
                        help="ROS discovery range for the children (default LOCALHOST; SUBNET to reach "
                             "nodes on other machines, also via DACSAC_DISCOVERY_RANGE)")
    parser.add_argument("--domain-id", dest="domain_id", type=int, help="ROS_DOMAIN_ID for the children")
    parser.add_argument("--max-wall-s", dest="max_wall_s", type=float,
                        help="stop (checkpoint saved) after this many seconds")
    parser.add_argument("--no-report", action="store_true", help="skip the final evaluation")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("-v", "--verbose", action="store_true", help="echo every node's output")


def main(args: argparse.Namespace) -> int:
    try:
        opts = options_from_args(args)
    except (OSError, ValueError) as exc:
        print(f"ros-train: {exc}", file=sys.stderr)
        return 2
    try:
        specs = build_specs(opts)
        for spec in specs:
            find_executable(spec.package, spec.executable)
    except FileNotFoundError as exc:
        print(f"ros-train: {exc}", file=sys.stderr)
        return 2
    if opts.config_path is not None:
        shutil.copy(opts.config_path, _mkdir(opts.out_dir) / "stack_config.yaml")
    domain = os.environ.get("ROS_DOMAIN_ID", "0") if opts.domain_id is None else opts.domain_id
    print(f"ros-train: {len(specs)} processes, discovery {opts.discovery}, ROS_DOMAIN_ID={domain}, "
          f"logs in {opts.out_dir / 'logs'}", file=sys.stderr)
    result = run_stack(opts, specs)
    print(f"ros-train: {result.reason} after {result.wall_s:.0f} s", file=sys.stderr)
    report = write_report(opts, result)
    print((result.out_dir / "report.md").read_text())
    for key in ("evaluation_error", "evaluation_best_error"):
        if report.get(key):
            print(f"ros-train: {key.replace('_', ' ')}: {report[key]}", file=sys.stderr)
    return result.returncode


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path
