"""One table of discrete-action training arms (issue 21): for each `dacsac train` run folder, the
arm's action table and entropy target (its config.json), how far it trained, its periodic
evaluations (eval.csv: 100 deterministic Env1 rounds cut short after more than 3 failures), the
fresh evaluation of its best.pt (a `dacsac eval --json` report beside it, eval_best.json) and the
learning figures of run_stats.py (first arrival, success-pool share, last-50 entropy and alpha).

    python scripts/discrete_arms.py RUN_DIR [RUN_DIR ...] --json OUT
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run_stats import run_stats  # a sibling script, not a package


def _table(config: dict) -> list[list[float]]:
    """The (v m/s, yaw rate rad/s) table the run flew: its env section's, else EnvConfig's rule."""
    from uav_sim.config import EnvConfig

    env = {**config.get("env", {}), "action_mode": "discrete"}
    return [list(a) for a in EnvConfig(**env).discrete_table()]


def arm(run: Path) -> dict:
    config = json.loads((run / "config.json").read_text())
    sac = config.get("sac", {})
    ratio = float(sac.get("discrete_target_entropy_ratio", 0.5))
    evals = [
        {"episode": int(r["episode"]), "success_rate": round(float(r["success_rate"]), 4),
         "rounds": int(r["rounds"]), "passed": r["passed"] == "True"}
        for r in csv.DictReader((run / "eval.csv").open())
    ]
    full = [e for e in evals if e["rounds"] >= 20]  # early-rejected ones stop after 4-19 rounds
    best = max(evals, key=lambda e: (e["success_rate"], e["rounds"]), default=None)
    fresh = None
    if (run / "eval_best.json").exists():
        block = json.loads((run / "eval_best.json").read_text())["results"][0]["blocks"][-1]
        fresh = {"rounds": block["rounds"], "success_rate": block["success_rate"],
                 "outcomes": block["outcomes"]}
    stats = run_stats(run)
    return {
        "run": run.name,
        "table": _table(config),
        "target_entropy_ratio": ratio,
        "target_entropy_nats": round(ratio * math.log(3), 4),
        "n_step": int(sac.get("n_step", 1)),
        "max_alpha": sac.get("max_alpha"),  # the temperature ceiling (None: off)
        "flight_ema": sac.get("flight_ema"),  # the averaged flight actor's rate (None: off)
        "episodes": stats["episodes"],
        "first_arrival_episode": stats["first_arrival_episode"],
        "passed": any(e["passed"] for e in evals),
        "best_periodic": best,
        "periodic_with_20_or_more_rounds": len(full),
        "periodic": evals,
        "best_pt_fresh_eval": fresh,
        "success_pool_share_of_transitions": stats["success_pool_share_of_transitions"],
        "entropy_last50": stats["entropy_last50"],
        "alpha_last50": stats["alpha_last50"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    arms = [arm(r) for r in args.runs]
    args.json.write_text(json.dumps({"command": "python scripts/discrete_arms.py " + " ".join(
        str(r) for r in args.runs) + f" --json {args.json}", "arms": arms}, indent=1) + "\n")
    for a in arms:
        b, f = a["best_periodic"], a["best_pt_fresh_eval"]
        print(f"{a['run']:>14}  table {a['table'][0][0]:.3g}/{a['table'][1][0]:.3g} m/s  ratio "
              f"{a['target_entropy_ratio']}  n {a['n_step']}  ep {a['episodes']}  best periodic "
              f"{b['success_rate'] if b else None} @ {b['episode'] if b else None}  fresh "
              f"{f['success_rate'] if f else None}  alpha {a['alpha_last50']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
