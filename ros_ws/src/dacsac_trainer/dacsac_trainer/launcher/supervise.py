"""Process supervision for ``dacsac ros-train``: each node in its own process group with its output in a
log file; signals turned into an orderly stop (the trainer first, then the rest: SIGINT, then SIGTERM,
then SIGKILL per group, a second Ctrl-C cuts the grace periods short), so that no process is left behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from dacsac_ros.domains import StackDomain, child_domain_environment, stack_domain
from dacsac_ros.graph import FOREIGN_TRAFFIC_EXIT_CODE

from dacsac_trainer.launcher.config import ProcessSpec, StackOptions, build_specs, discovery_range
from dacsac_trainer.launcher.progress import PROGRESS_PREFIX, ProgressView, parse_progress


def child_environment(discovery: str | None = None, domain_id: int | None = None,
                      base: dict[str, str] | None = None,
                      domain: StackDomain | None = None) -> dict[str, str]:
    """Environment for every child process: discovery range forced, unbuffered Python output, the
    stack's domain (``domain``, marked as reserved for the children when this process holds it; or a
    plain ``domain_id``)."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range(discovery)
    if domain is not None:
        env = child_domain_environment(domain, env)
    elif domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env.setdefault("RCUTILS_CONSOLE_OUTPUT_FORMAT", "[{severity}] [{name}]: {message}")
    # One torch thread per process: on a small machine N processes x N threads only thrash.
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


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


@dataclass
class StackResult:
    returncode: int
    reason: str
    wall_s: float
    exit_codes: dict[str, int | None]
    last_progress: dict[str, Any]
    out_dir: Path
    interrupted: bool = False
    domain: StackDomain | None = None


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


def run_stack(opts: StackOptions, specs: list[ProcessSpec] | None = None,
              announce: Callable[[StackDomain], None] | None = None) -> StackResult:
    """Start the processes on the stack's own ROS domain (dacsac_ros.domains: ``opts.domain_id``,
    else ROS_DOMAIN_ID, else one that no other live run on this host holds, reserved until every
    child has stopped), wait for the trainer to finish (or a signal, or a crash), stop the rest.
    ``announce`` is called with the domain before the first process starts."""
    specs = build_specs(opts) if specs is None else specs
    out = opts.out_dir.resolve()
    out.mkdir(parents=True, exist_ok=True)
    with stack_domain(opts.domain_id, os.environ, opts.discovery) as domain:
        (out / "logs").mkdir(parents=True, exist_ok=True)
        (out / "logs" / "domain.json").write_text(json.dumps(
            {"domain_id": domain.domain_id, "source": domain.source, "reserved": domain.reserved,
             "shared": domain.shared}) + "\n")
        if announce is not None:
            announce(domain)
        env = child_environment(opts.discovery, base={**os.environ, **opts.child_env}, domain=domain)
        result = _run_children(opts, specs, out, env)
    result.domain = domain
    return result


def _foreign_reason(trainer: Child) -> str:
    """The run's end when the trainer stopped on another stack's traffic: its own error line."""
    lines = [line for line in trainer.tail if "other participant(s)" in line and "[ERROR]" in line]
    detail = lines[0].split("]: ", 1)[-1] if lines else f"see the trainer log ({trainer.log_path})"
    return f"trainer stopped (another stack on this ROS domain): {detail}"


def _run_children(opts: StackOptions, specs: list[ProcessSpec], out: Path,
                  env: dict[str, str]) -> StackResult:
    """run_stack's body, on the environment that names the chosen domain."""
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
                    if code == FOREIGN_TRAFFIC_EXIT_CODE:
                        reason = _foreign_reason(trainer)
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
