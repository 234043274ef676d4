"""What trainer_node reports per episode and per evaluation, ROS-free: the row of episodes.csv, the
``DACSAC_PROGRESS {json}`` line that ``dacsac ros-train`` reads (launcher/progress.py), and the log
lines. Times in seconds; ``ns`` is the simulator's namespace."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dacsac_trainer.assembler import FinishedEpisode
    from dacsac_trainer.run import TrainingRun

PROGRESS_PREFIX = "DACSAC_PROGRESS "
EPISODES_CSV = "episodes.csv"
EPISODE_FIELDS = ["episode", "ns", "episode_id", "steps", "outcome", "success", "reward", "distance_to_goal",
                  "complete", "updates", "update_s", "version", "transitions", "wall_s", "episode_s"]


def episode_row(run: TrainingRun, ns: str, ep: FinishedEpisode, stats: Any, version: int,
                episode_s: float) -> dict[str, Any]:
    """The episodes.csv row of the episode the run just counted (``stats``: the learner's, or None)."""
    return {
        "episode": run.episodes_done, "ns": ns, "episode_id": ep.episode_id, "steps": ep.length,
        "outcome": ep.outcome, "success": bool(ep.success), "reward": round(ep.total_reward, 4),
        "distance_to_goal": round(ep.final_distance, 3) if math.isfinite(ep.final_distance) else None,
        "complete": ep.complete, "updates": int(stats.n_updates) if stats else 0,
        "update_s": round(float(stats.seconds), 3) if stats else 0.0,
        "version": int(version), "transitions": int(run.transitions),
        "wall_s": round(run.wall_s(), 2), "episode_s": round(float(episode_s), 3),
    }


def progress_line(run: TrainingRun, version: int, window: int, row: dict[str, Any] | None = None) -> str:
    """The progress record after an episode (``row``) or at start and end (None)."""
    log = run.log
    seen = bool(log.rewards)
    progress: dict[str, Any] = {
        "episode": run.episodes_done, "episodes": run.settings.budget, "version": int(version),
        "transitions": int(run.transitions),
        "success_rate": log.success_rate(window) if seen else None,
        "mean_reward": log.mean_reward(window) if seen else None,
        "wall_s": round(run.wall_s(), 2),
    }
    if row is not None:
        progress.update({k: row[k] for k in ("reward", "outcome", "steps", "ns", "episode_id", "updates")})
    return PROGRESS_PREFIX + json.dumps(progress)


def episode_text(run: TrainingRun, row: dict[str, Any], label: str, window: int) -> str:
    shown = min(window, len(run.log.rewards))
    return (f"episode {run.episodes_done}/{run.settings.budget} [{label}] {row['outcome']} "
            f"steps {row['steps']} reward {row['reward']:.1f} success({shown}) "
            f"{run.log.success_rate(window):.0%} updates {row['updates']} ({row['update_s']:.1f} s) "
            f"v{row['version']}")


def evaluation_line(run: TrainingRun, ev: dict[str, Any]) -> str:
    """The progress record of an evaluation (after ``run.record_evaluation``)."""
    return PROGRESS_PREFIX + json.dumps({
        "episode": run.episodes_done, "episodes": run.settings.budget,
        "eval_success_rate": ev["success_rate"], "eval_mean_reward": ev["mean_reward"],
        "eval_rounds": ev.get("rounds"), "eval_passed": ev.get("passed"), "held_passes": run.held.passes})


def evaluation_text(run: TrainingRun, ev: dict[str, Any]) -> str:
    cut = f", stopped after {ev['rounds']} rounds: cannot pass" if ev.get("rejected") else ""
    best = "; new best.pt" if ev.get("best") else ""
    passed = f"; passed ({run.held.passes} in a row)" if ev.get("passed") else ""
    return (f"evaluation after episode {ev['episode']}: success {ev['success_rate']:.0%}{cut}, mean reward "
            f"{ev['mean_reward']:.1f} ({ev['seconds']:.1f} s){best}{passed}")
