"""The files a training run writes, one implementation for ``dacsac train`` and ``trainer_node`` (ROS-free).

In the run folder:

- ``progress.csv``: one row per learned episode, columns :data:`CSV_FIELDS`;
- ``tb/``: TensorBoard scalars ``episode/reward``, ``episode/success_rate_50``, ``episode/steps``,
  ``update/<loss>`` per episode and ``eval/success_rate``, ``eval/mean_reward`` per evaluation;
- ``summary.json``: episodes, success rate and mean reward of the last 50, best evaluation, counters;
- ``reward_curve.png``: per-episode reward and its moving average (:func:`plot_rewards`);
- ``eval.csv``: the periodic evaluations, columns :data:`EVAL_FIELDS` (:meth:`RunLog.record_evaluation`);
- ``config.json`` and any other JSON or CSV file the caller names (``write_json``, ``append_csv``).

A fresh run deletes the CSV logs an earlier run left in the folder; a resumed run keeps their rows up to
the checkpoint's episode (later rows belong to a future that the checkpoint does not know) and takes the
reward and success history from the checkpoint (:meth:`RunLog.start`).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

CSV_FIELDS = [
    "episode", "world", "steps", "reward", "outcome", "success", "n_updates", "version",
    "alpha", "critic_loss", "q_mean", "update_s", "wall_s",
]  # fmt: skip
PROGRESS_CSV = "progress.csv"
EVAL_CSV = "eval.csv"  # one row per periodic evaluation (run.periodic_evaluation's result)
EVAL_FIELDS = ["episode", "success_rate", "mean_reward", "rounds", "rejected", "passed", "seconds"]
SUMMARY_WINDOW = 50  # episodes in summary.json's "last 50" figures and the success_rate_50 scalar


def smooth(values: Sequence[float], window: int) -> np.ndarray:
    """Trailing moving average (the first points average what exists so far)."""
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return v
    c = np.cumsum(np.insert(v, 0, 0.0))
    idx = np.arange(1, len(v) + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def plot_rewards(rewards: Sequence[float], path: str | Path, title: str = "", window: int = 20) -> Path:
    """PNG of per-episode cumulative reward (faint) and its moving average (bold)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(1, len(rewards) + 1)
    ax.plot(x, rewards, color="tab:blue", alpha=0.25, lw=0.8, label="episode reward")
    ax.plot(x, smooth(rewards, window), color="tab:blue", lw=2.0, label=f"moving average ({window})")
    ax.set_xlabel("training round (episode)")
    ax.set_ylabel("cumulative reward")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if len(values) else 0.0


def truncate_csv(path: Path, last_episode: int) -> None:
    """Keep the header and the rows whose first column is an episode number <= ``last_episode``."""
    if not path.exists():
        return
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [r for r in rows[1:] if r and r[0].isdigit() and int(r[0]) <= last_episode]
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows[:1] + keep)


class RunLog:
    """progress.csv, TensorBoard, summary.json, reward plot and the reward/success history of one run.

    ``csv_logs`` names further per-episode CSV files (first column: episode number) that the caller
    appends to with :meth:`append_csv`; they are reset and truncated on resume like progress.csv.
    """

    def __init__(self, out_dir: str | Path, tensorboard: bool = True, csv_logs: Iterable[str] = ()) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.csv_logs = [PROGRESS_CSV, *csv_logs]
        self.rewards: list[float] = []
        self.successes: list[bool] = []
        self.tb: Any = None
        self.tb_error: str | None = None  # why there is no TensorBoard output, when asked for
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.tb = SummaryWriter(str(self.out_dir / "tb"))
            except Exception as exc:  # tensorboard missing: the CSV logs remain
                self.tb_error = f"{type(exc).__name__}: {exc}"

    # ------------------------------------------------------------------------- start / resume
    def start(self, resumed: Mapping[str, Any] | None = None) -> int:
        """Begin a fresh run (``resumed`` None) or continue after a checkpoint's ``extra`` dict.

        Returns the number of episodes already done (the checkpoint's ``episode``, else 0)."""
        if resumed is None:
            for name in self.csv_logs:
                (self.out_dir / name).unlink(missing_ok=True)  # do not mix this run's logs with an old one's
            self.rewards, self.successes = [], []
            return 0
        done = int(resumed.get("episode", len(resumed.get("rewards", []))))
        for name in self.csv_logs:
            truncate_csv(self.out_dir / name, done)
        self.rewards = [float(r) for r in resumed.get("rewards", [])][:done]
        self.successes = [bool(s) for s in resumed.get("successes", [])][:done]
        return done

    def history(self) -> dict[str, list]:
        """The keys a checkpoint's ``extra`` carries so that :meth:`start` can resume from it."""
        return {"rewards": list(self.rewards), "successes": list(self.successes)}

    # ----------------------------------------------------------------------------- per episode
    def log_episode(self, *, episode: int, world: str, steps: int, reward: float, outcome: str,
                    success: bool, n_updates: int, version: int, losses: Mapping[str, float],
                    update_s: float, wall_s: float) -> dict[str, Any]:
        """Append one learned episode to the history, progress.csv and TensorBoard; returns the row."""
        self.rewards.append(float(reward))
        self.successes.append(bool(success))
        row = {
            "episode": int(episode), "world": world, "steps": int(steps), "reward": round(float(reward), 4),
            "outcome": outcome, "success": int(bool(success)), "n_updates": int(n_updates),
            "version": int(version), "alpha": round(losses.get("alpha", math.nan), 6),
            "critic_loss": round(losses.get("critic_loss", math.nan), 6),
            "q_mean": round(losses.get("q_mean", math.nan), 4),
            "update_s": round(float(update_s), 4), "wall_s": round(float(wall_s), 4),
        }  # fmt: skip
        self.append_csv(PROGRESS_CSV, CSV_FIELDS, row)
        if self.tb is not None:
            self.tb.add_scalar("episode/reward", float(reward), episode)
            self.tb.add_scalar("episode/success_rate_50", self.success_rate(SUMMARY_WINDOW), episode)
            self.tb.add_scalar("episode/steps", int(steps), episode)
            for k, v in losses.items():
                self.tb.add_scalar(f"update/{k}", v, episode)
        return row

    def log_evaluation(self, episode: int, success_rate: float, mean_reward: float) -> None:
        if self.tb is not None:
            self.tb.add_scalar("eval/success_rate", success_rate, episode)
            self.tb.add_scalar("eval/mean_reward", mean_reward, episode)

    def record_evaluation(self, ev: Mapping[str, Any]) -> None:
        """A periodic evaluation's result: TensorBoard scalars and a row of eval.csv (name it in
        ``csv_logs`` so that a fresh run starts the file anew)."""
        self.log_evaluation(int(ev["episode"]), float(ev["success_rate"]), float(ev["mean_reward"]))
        self.append_csv(EVAL_CSV, EVAL_FIELDS, ev)

    def success_rate(self, window: int) -> float:
        """Share of arrivals among the last ``window`` episodes (0 before the first)."""
        return _mean(self.successes[-window:])

    def mean_reward(self, window: int) -> float:
        return _mean(self.rewards[-window:])

    # ------------------------------------------------------------------------------ run files
    def append_csv(self, name: str, fields: Sequence[str], row: Mapping[str, Any]) -> None:
        """Append ``row`` to ``name`` (header first when the file is new); unknown keys are left out."""
        path = self.out_dir / name
        new = not path.exists()
        with path.open("a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(fields), extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow(row)

    def write_json(self, name: str, data: Any) -> Path:
        path = self.out_dir / name
        path.write_text(json.dumps(data, indent=2) + "\n")
        return path

    def write_summary(self, *, best_eval_success: float, total_updates: int, total_steps: int, version: int,
                      wall_s: float, history: Mapping[str, Sequence] | None = None) -> dict[str, Any]:
        """summary.json: the same keys for ``dacsac train`` and ``trainer_node``.

        ``history`` (a :meth:`history` snapshot) replaces the live history, for a writer on another
        thread that must describe the same episodes as the checkpoint it saves."""
        rewards, successes = self._history(history)
        summary = {
            "episodes": len(rewards),
            "success_rate_last_50": _mean(successes[-SUMMARY_WINDOW:]),
            "mean_reward_last_50": _mean(rewards[-SUMMARY_WINDOW:]),
            "best_eval_success": float(best_eval_success),
            "total_updates": int(total_updates),
            "total_steps": int(total_steps),
            "version": int(version),
            "wall_s": float(wall_s),
        }
        self.write_json("summary.json", summary)
        return summary

    def plot(self, title: str, history: Mapping[str, Sequence] | None = None) -> Path:
        """reward_curve.png of the history (or of the ``history`` snapshot)."""
        return plot_rewards(list(self._history(history)[0]), self.out_dir / "reward_curve.png", title=title)

    def _history(self, history: Mapping[str, Sequence] | None) -> tuple[Sequence[float], Sequence[bool]]:
        if history is None:
            return self.rewards, self.successes
        return history["rewards"], history["successes"]

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()
            self.tb = None
