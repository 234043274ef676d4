"""The end of ``dacsac ros-train``: evaluate the final checkpoint and best.pt in-process and write
``report.json`` / ``report.md``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from dacsac_trainer.launcher.config import StackOptions
from dacsac_trainer.launcher.supervise import StackResult


def write_report(opts: StackOptions, result: StackResult) -> dict[str, Any]:
    """Evaluate the final checkpoint in-process and write ``report.json`` / ``report.md``."""
    out = result.out_dir
    report: dict[str, Any] = {
        "reason": result.reason,
        "wall_s": round(result.wall_s, 1),
        "ros_domain": result.domain.describe() if result.domain is not None else None,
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
        # The run's result is best.pt when the periodic evaluation kept one (make train's drone); the final
        # checkpoint is flown too only when there is no best.pt or opts.eval_final asks for it.
        final = checkpoint if (opts.eval_final or not best.is_file()) else None
        for key, path in (("evaluation", final), ("evaluation_best", best if best.is_file() else None)):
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
    for key in ("reason", "wall_s", "ros_domain", "world", "num_sims", "episodes_budget", "checkpoint",
                "best_checkpoint", "reward_curve"):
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
