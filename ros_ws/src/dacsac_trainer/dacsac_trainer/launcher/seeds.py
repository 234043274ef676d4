"""``dacsac ros-train-seeds``: the same ``dacsac ros-train`` run once per seed, one after the other, and
the table a reliability claim needs (issue: "a figure over seeds, not one good run").

Each seed runs as its own ``dacsac ros-train --seed S --out OUT/seedS`` process (every other option is
passed through, so the default is exactly ``make train``'s config), timed from process start to exit
(wall clock, including start-up and the final evaluation). Afterwards it reads each run's
``report.json`` and ``eval.csv`` and writes ``OUT/seeds.json``, ``OUT/seeds.md`` (one row per seed,
then mean, standard deviation and worst seed) and ``OUT/eval_curves.png`` (periodic evaluation success
against episode, one line per seed). ``--summarize`` only rebuilds the table from runs already there.

For runs that train on after their pass (an ``eval.stop_after_passes: 0`` learner config), each row
also says whether the result held: the first periodic evaluation at ``--target`` or better, and the
lowest evaluation after it, against ``--held-floor`` (0.90).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from dacsac_trainer.runlog import EVAL_CSV

DEFAULT_CONFIG = "ros_ws/src/dacsac_trainer/config/make_train.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", default="0,1,2,3,4", help="comma list of seeds (default 0,1,2,3,4)")
    parser.add_argument("--out", type=Path, default=Path("runs/seeds"), help="folder of the runs and table")
    parser.add_argument("--config", default=DEFAULT_CONFIG, help=f"stack YAML (default {DEFAULT_CONFIG})")
    parser.add_argument("--target", type=float, default=0.95, help="success rate a seed must reach (0.95)")
    parser.add_argument("--max-minutes", type=float, default=10.0,
                        help="wall-clock limit a seed must meet, minutes (10; reported, not enforced)")
    parser.add_argument("--held-floor", type=float, default=0.90,
                        help="every evaluation after the first one at --target must stay at or above this "
                             "for a run to count as held (0.90)")
    parser.add_argument("--summarize", action="store_true", help="only rebuild the table from OUT")
    parser.add_argument("ros_train_args", nargs=argparse.REMAINDER,
                        help="after --: more dacsac ros-train options, e.g. -- --num-sims 2")


def run_seed(seed: int, out: Path, config: str, extra: list[str]) -> dict[str, Any]:
    """One ``dacsac ros-train`` process; returns its exit code and wall time."""
    run_dir = out / f"seed{seed}"
    cmd = [sys.executable, "-m", "dacsac_trainer.cli", "ros-train", "--config", config, "--seed", str(seed),
           "--out", str(run_dir), "--no-progress", *extra]
    run_dir.mkdir(parents=True, exist_ok=True)
    print(f"ros-train-seeds: seed {seed}: {' '.join(cmd[2:])}", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    with (run_dir / "ros-train.log").open("w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        try:
            code = proc.wait()
        except KeyboardInterrupt:  # Ctrl-C / SIGTERM: this seed's run checkpoints and stops, then we stop
            proc.send_signal(signal.SIGINT)
            proc.wait()
            raise
    wall = time.monotonic() - t0
    meta = {"seed": seed, "returncode": code, "process_wall_s": round(wall, 1)}
    (run_dir / "seed_run.json").write_text(json.dumps(meta, indent=2) + "\n")
    print(f"ros-train-seeds: seed {seed}: exit {code} after {wall:.0f} s", file=sys.stderr, flush=True)
    return meta


def _json(path: Path) -> dict[str, Any]:
    """A run file's JSON, {} when the run did not get to write it."""
    return json.loads(path.read_text()) if path.is_file() else {}


def read_evaluations(run_dir: Path) -> list[dict[str, Any]]:
    path = run_dir / EVAL_CSV
    if not path.is_file():
        return []
    rows = []
    with path.open() as fh:
        for row in csv.DictReader(fh):
            rows.append({"episode": int(row["episode"]), "success_rate": float(row["success_rate"]),
                         "rounds": int(row["rounds"]) if row.get("rounds") else None,
                         "rejected": row.get("rejected") == "True", "passed": row.get("passed") == "True"})
    return rows


def held_after_reaching(evals: list[dict[str, Any]], target: float, floor: float) -> dict[str, Any]:
    """Whether a run stayed good once it was good: the first periodic evaluation at ``target`` or
    better, and every later one against ``floor``. An evaluation cut short (``rejected``) counts with
    the rate of the rounds it flew, which reads low, so it can only count against holding."""
    good = (i for i, e in enumerate(evals) if not e["rejected"] and e["success_rate"] >= target)
    reached = next(good, None)
    if reached is None:
        return {"reached_episode": None, "later_evaluations": 0, "later_min": None, "held": None}
    later = [e["success_rate"] for e in evals[reached + 1:]]
    lowest = min(later, default=None)
    return {"reached_episode": evals[reached]["episode"], "later_evaluations": len(later),
            "later_min": lowest, "held": None if lowest is None else lowest >= floor}


def seed_row(run_dir: Path, seed: int, target: float, max_s: float, floor: float = 0.90) -> dict[str, Any]:
    """One seed's figures from its run folder."""
    meta = _json(run_dir / "seed_run.json")
    report = _json(run_dir / "report.json")
    summary = _json(run_dir / "trainer_summary.json")
    ev = report.get("evaluation_best") or report.get("evaluation") or {}
    evals = read_evaluations(run_dir)
    first_pass = next((e["episode"] for e in evals if e["passed"]), None)
    wall = meta.get("process_wall_s")
    success = ev.get("success_rate")
    return {
        "seed": seed,
        "success_rate": success,
        "rounds": ev.get("rounds"),
        "outcomes": ev.get("outcomes"),
        "evaluated": Path(ev["checkpoint"]).name if ev.get("checkpoint") else None,
        "episodes": summary.get("episodes"),
        "stop_reason": summary.get("stop_reason"),
        "first_pass_episode": first_pass,
        "training_wall_s": report.get("wall_s"),
        "process_wall_s": wall,
        "returncode": meta.get("returncode"),
        "ok": bool(success is not None and success >= target and wall is not None and wall <= max_s),
        **held_after_reaching(evals, target, floor),
        "evaluations": evals,
    }


def summarize(out: Path, seeds: list[int], target: float, max_minutes: float,
              held_floor: float = 0.90) -> dict[str, Any]:
    rows = [seed_row(out / f"seed{s}", s, target, max_minutes * 60.0, held_floor) for s in seeds]
    judged = [r["held"] for r in rows if r["held"] is not None]
    rates = [r["success_rate"] for r in rows if r["success_rate"] is not None]
    walls = [r["process_wall_s"] for r in rows if r["process_wall_s"] is not None]
    agg = {
        "seeds": seeds, "target_success": target, "max_minutes": max_minutes,
        "success_mean": statistics.fmean(rates) if rates else None,
        "success_std": statistics.pstdev(rates) if len(rates) > 1 else 0.0 if rates else None,
        "success_worst": min(rates) if rates else None,
        "wall_mean_s": statistics.fmean(walls) if walls else None,
        "wall_worst_s": max(walls) if walls else None,
        "all_ok": bool(rows) and all(r["ok"] for r in rows),
        "held_floor": held_floor,
        "held_seeds": sum(judged), "held_judged": len(judged),
        "later_min_worst": min((r["later_min"] for r in rows if r["later_min"] is not None), default=None),
        "machine": {"cpu_count": os.cpu_count(), "load_average_at_summary": os.getloadavg()},
        "runs": rows,
    }
    (out / "seeds.json").write_text(json.dumps(agg, indent=2) + "\n")
    (out / "seeds.md").write_text(to_markdown(agg))
    try:
        plot_curves(rows, out / "eval_curves.png", target, held_floor if judged else None)
    except Exception as exc:  # the table stands without the plot
        print(f"ros-train-seeds: no eval_curves.png: {exc}", file=sys.stderr)
    return agg


def to_markdown(agg: dict[str, Any]) -> str:
    def pct(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    lines = [f"| seed | success ({agg['runs'][0]['rounds'] if agg['runs'] else '?'} rounds) | evaluated | "
             "episodes | first passing evaluation | stop | wall (min) | ok | "
             f"first >= {agg['target_success']:.2f} | evaluations after it (min) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in agg["runs"]:
        wall = "-" if r["process_wall_s"] is None else f"{r['process_wall_s'] / 60:.1f}"
        after = "-" if not r.get("later_evaluations") else f"{r['later_evaluations']} ({pct(r['later_min'])})"
        lines.append(f"| {r['seed']} | {pct(r['success_rate'])} | {r['evaluated']} | {r['episodes']} | "
                     f"{r['first_pass_episode'] or '-'} | {r['stop_reason'] or '-'} | {wall} | "
                     f"{'yes' if r['ok'] else 'no'} | {r.get('reached_episode') or '-'} | {after} |")
    wall_mean = agg["wall_mean_s"] / 60 if agg["wall_mean_s"] else None
    wall_worst = agg["wall_worst_s"] / 60 if agg["wall_worst_s"] else None
    lines += ["", f"Success: mean {pct(agg['success_mean'])}, std {pct(agg['success_std'])}, worst seed "
              f"{pct(agg['success_worst'])}. Wall: mean {pct(wall_mean)} min, worst {pct(wall_worst)} min. "
              f"Every seed >= {agg['target_success']:.2f} within {agg['max_minutes']:.0f} min: "
              f"{'yes' if agg['all_ok'] else 'no'}."]
    if agg.get("held_judged"):
        lines.append(f"Held (every evaluation after the first >= {agg['target_success']:.2f} stays >= "
                     f"{agg['held_floor']:.2f}): {agg['held_seeds']} of {agg['held_judged']} seeds that "
                     f"trained on after it; lowest later evaluation {pct(agg['later_min_worst'])}.")
    return "\n".join(lines) + "\n"


def plot_curves(rows: list[dict[str, Any]], path: Path, target: float, floor: float | None = None) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for r in rows:
        evals = r["evaluations"]
        if not evals:
            continue
        xs = [e["episode"] for e in evals]
        ys = [e["success_rate"] for e in evals]
        (line,) = ax.plot(xs, ys, "-", lw=1.2, label=f"seed {r['seed']}")
        cut = [(e["episode"], e["success_rate"]) for e in evals if e["rejected"]]
        if cut:
            ax.plot(*zip(*cut, strict=True), "x", color=line.get_color(), ms=5)
        passed = [(e["episode"], e["success_rate"]) for e in evals if e["passed"]]
        if passed:
            ax.plot(*zip(*passed, strict=True), "o", color=line.get_color(), ms=6)
    ax.axhline(target, color="k", ls="--", lw=0.8, label=f"target {target:.2f}")
    if floor is not None:
        ax.axhline(floor, color="grey", ls=":", lw=0.8, label=f"held floor {floor:.2f}")
    ax.set_xlabel("training episode")
    ax.set_ylabel("periodic evaluation success (Env1)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("make train: periodic evaluations (x: stopped early, cannot pass; o: passed)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)


def main(args: argparse.Namespace) -> int:
    try:
        seeds = [int(s) for s in str(args.seeds).split(",") if s.strip()]
    except ValueError:
        print(f"ros-train-seeds: --seeds must be a comma list of integers, got {args.seeds!r}",
              file=sys.stderr)
        return 2
    if not seeds:
        print("ros-train-seeds: --seeds is empty", file=sys.stderr)
        return 2
    extra = [a for a in (args.ros_train_args or []) if a != "--"]
    args.out.mkdir(parents=True, exist_ok=True)
    interrupted = False
    if not args.summarize:
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
        try:
            for seed in seeds:
                run_seed(seed, args.out, args.config, extra)
        except KeyboardInterrupt:
            interrupted = True
            print("ros-train-seeds: interrupted; no further seed is started", file=sys.stderr)
        finally:
            signal.signal(signal.SIGTERM, previous)
    agg = summarize(args.out, seeds, args.target, args.max_minutes, args.held_floor)
    print(to_markdown(agg))
    if interrupted:
        return 130
    return 0 if agg["all_ok"] else 1


def _raise_interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt
