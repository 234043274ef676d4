"""Train DAC-SAC (or a baseline) in-process over uav_sim's CorridorEnv, without ROS.

Writes to --out: progress.csv (one row per episode), TensorBoard scalars (tb/), reward_curve.png
(raw and smoothed cumulative reward per episode, like the paper's Figs 15-19), last.pt every
--checkpoint-every episodes and at the end, best.pt (highest periodic evaluation success rate) and
summary.json. --world takes a world name or YAML path, a comma list (episodes cycle through it),
and ``random`` (a freshly generated solvable world per episode); --order sets the obstacle order.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dacsac_trainer.checkpoint import load_learner, save_checkpoint
from dacsac_trainer.config import BASELINES, TrainConfig, load_config
from dacsac_trainer.learner import Learner
from dacsac_trainer.transition import Transition

CSV_FIELDS = [
    "episode", "world", "steps", "reward", "outcome", "success", "n_updates", "version",
    "alpha", "critic_loss", "q_mean", "update_s", "wall_s",
]  # fmt: skip


@dataclass
class EpisodeResult:
    """One flown episode: transitions, outcome, summed reward, xy trajectory (m)."""

    transitions: list[Transition]
    outcome: str
    reward: float
    trajectory: np.ndarray | None = None

    @property
    def success(self) -> bool:
        return self.outcome == "arrived"


def run_episode(
    env: Any,
    act: Callable[[Any], Any],
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    keep_transitions: bool = True,
) -> EpisodeResult:
    """Fly one episode with ``act(obs) -> action``; consecutive transitions share observation objects."""
    obs, info = env.reset(seed=seed, options=options)
    transitions: list[Transition] = []
    total = 0.0
    outcome = str(info.get("outcome", "running"))
    while True:
        action = act(obs)
        nxt, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        if keep_transitions:
            transitions.append(Transition(obs, action, float(reward), nxt, bool(terminated), bool(truncated)))
        obs = nxt
        if terminated or truncated:
            outcome = str(info.get("outcome", "arrived" if terminated else "max_steps"))
            break
    traj = getattr(env, "trajectory", None)  # CorridorEnv: (N, 2) xy property; may be a method elsewhere
    if callable(traj):
        traj = traj()
    return EpisodeResult(transitions, outcome, total, traj)


def evaluate_learner(
    learner: Learner, env: Any, episodes: int, seed: int, options: dict[str, Any] | None = None
) -> dict[str, float]:
    """Deterministic success rate and mean reward over ``episodes`` seeded rounds."""
    results = [
        run_episode(
            env, lambda o: learner.act(o, deterministic=True), seed + i, options, keep_transitions=False
        )
        for i in range(episodes)
    ]
    return {
        "success_rate": float(np.mean([r.success for r in results])) if results else 0.0,
        "mean_reward": float(np.mean([r.reward for r in results])) if results else 0.0,
    }


class WorldCycle:
    """Per-episode world choice from a spec like ``env1``, ``env1,env2`` or ``env1,random``."""

    def __init__(self, spec: str, order: str | None, seed: int) -> None:
        self.names = [s.strip() for s in spec.split(",") if s.strip()]
        if not self.names:
            raise ValueError("--world needs at least one world")
        self.order = order
        self.seed = seed

    def options(self, episode: int) -> tuple[str, dict[str, Any]]:
        name = self.names[episode % len(self.names)]
        if name == "random":
            from uav_sim.generator import generate_world

            world = generate_world(self.seed * 1_000_003 + episode)
            return f"random:{self.seed * 1_000_003 + episode}", {"world": world, "obstacle_order": None}
        return name, {"world": name, "obstacle_order": self.order}

    def first(self) -> tuple[str | Any, str | None]:
        _, opts = self.options(0)
        return opts["world"], opts["obstacle_order"]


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


def make_env(cfg: TrainConfig, world: Any, order: str | None, seed: int) -> Any:
    from uav_sim.env import CorridorEnv, EnvConfig

    env_cfg = EnvConfig(**{**cfg.env, "action_mode": cfg.action_mode})
    return CorridorEnv(world=world, obstacle_order=order, seed=seed, config=env_cfg)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--world", default="env1", help="world name/YAML, comma list, or 'random' (default env1)"
    )
    parser.add_argument("--order", default=None, help="obstacle order, e.g. 12345 (env2)")
    parser.add_argument("--episodes", type=int, default=1000, help="training episodes (default 1000)")
    parser.add_argument("--config", help="YAML config (default: config/default.yaml)")
    parser.add_argument("--baseline", choices=sorted(BASELINES), help="switch to a baseline (td3, ebp, ...)")
    parser.add_argument("--out", type=Path, default=Path("runs/train"), help="output directory")
    parser.add_argument("--seed", type=int, default=None, help="overrides the config seed")
    parser.add_argument("--resume", type=Path, help="continue from a checkpoint (its config is used)")
    parser.add_argument("--checkpoint-every", type=int, default=50, help="write last.pt every N episodes")
    parser.add_argument("--no-buffers", action="store_true", help="leave the pools out of checkpoints")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (default 1: tiny ops on a shared 2-core CPU stall with 2)",
    )
    parser.add_argument("--no-tensorboard", action="store_true", help="skip TensorBoard event files")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    torch.set_num_threads(max(1, args.threads))
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    extra: dict[str, Any] = {}
    if args.resume:
        learner, extra = load_learner(args.resume)
        cfg = learner.config
    else:
        cfg = load_config(args.config, args.baseline)
        if args.seed is not None:
            cfg = cfg.with_overrides({"seed": args.seed})
    worlds = WorldCycle(args.world, args.order, cfg.seed)
    world0, order0 = worlds.first()
    env = make_env(cfg, world0, order0, cfg.seed)
    if not args.resume:
        learner = Learner.from_env(env, cfg)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    writer = None
    if not args.no_tensorboard:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out / "tb"))
    start = int(extra.get("episode", 0))
    best = float(extra.get("best_success", -1.0))
    rewards: list[float] = list(extra.get("rewards", []))
    successes: list[bool] = list(extra.get("successes", []))
    csv_path = out / "progress.csv"
    new_csv = not csv_path.exists() or start == 0
    fh = csv_path.open("w" if new_csv else "a", newline="")
    rows = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
    if new_csv:
        rows.writeheader()
    from tqdm import tqdm

    bar = tqdm(range(start, args.episodes), initial=start, total=args.episodes, disable=args.quiet, unit="ep")
    t_run = time.perf_counter()
    for ep in bar:
        name, opts = worlds.options(ep)
        t0 = time.perf_counter()
        res = run_episode(env, lambda o: learner.act(o), seed=cfg.seed * 1_000_003 + ep, options=opts)
        for t in res.transitions:
            learner.add_transition(t)
        stats = learner.end_episode(res.success)
        rewards.append(res.reward)
        successes.append(res.success)
        loss = stats.losses
        row = {
            "episode": ep + 1, "world": name, "steps": len(res.transitions), "reward": round(res.reward, 4),
            "outcome": res.outcome, "success": int(res.success), "n_updates": stats.n_updates,
            "version": stats.version, "alpha": round(loss.get("alpha", math.nan), 6),
            "critic_loss": round(loss.get("critic_loss", math.nan), 6),
            "q_mean": round(loss.get("q_mean", math.nan), 4),
            "update_s": round(stats.seconds, 4), "wall_s": round(time.perf_counter() - t0, 4),
        }  # fmt: skip
        rows.writerow(row)
        recent = successes[-50:]
        if writer is not None:
            writer.add_scalar("episode/reward", res.reward, ep + 1)
            writer.add_scalar("episode/success_rate_50", float(np.mean(recent)), ep + 1)
            writer.add_scalar("episode/steps", len(res.transitions), ep + 1)
            for k, v in loss.items():
                writer.add_scalar(f"update/{k}", v, ep + 1)
        bar.set_postfix(succ=f"{np.mean(recent):.2f}", rew=f"{res.reward:.1f}", ver=stats.version)
        e = cfg.eval
        if e.every_episodes and e.episodes and (ep + 1) % e.every_episodes == 0:
            ev = evaluate_learner(
                learner, env, e.episodes, seed=10_000_000 + ep * 1000, options=worlds.options(0)[1]
            )
            if writer is not None:
                writer.add_scalar("eval/success_rate", ev["success_rate"], ep + 1)
                writer.add_scalar("eval/mean_reward", ev["mean_reward"], ep + 1)
            if e.keep_best and ev["success_rate"] > best:
                best = ev["success_rate"]
                save_checkpoint(
                    learner, out / "best.pt", include_buffers=False, extra={"episode": ep + 1, **ev}
                )
        if (ep + 1) % max(1, args.checkpoint_every) == 0 or ep + 1 == args.episodes:
            fh.flush()
            state = {"episode": ep + 1, "best_success": best, "rewards": rewards, "successes": successes}
            save_checkpoint(learner, out / "last.pt", include_buffers=not args.no_buffers, extra=state)
    fh.close()
    if writer is not None:
        writer.close()
    plot_rewards(rewards, out / "reward_curve.png", title=f"{cfg.algo} on {args.world}")
    summary = {
        "episodes": len(rewards),
        "success_rate_last_50": float(np.mean(successes[-50:])) if successes else 0.0,
        "mean_reward_last_50": float(np.mean(rewards[-50:])) if rewards else 0.0,
        "best_eval_success": best,
        "total_updates": learner.total_updates,
        "total_steps": learner.total_steps,
        "version": learner.version,
        "wall_s": time.perf_counter() - t_run,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0
