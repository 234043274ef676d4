"""Train DAC-SAC (or a baseline) in-process over uav_sim's CorridorEnv, without ROS.

Writes to --out: progress.csv (one row per episode), TensorBoard scalars (tb/), reward_curve.png
(raw and smoothed cumulative reward per episode, like the paper's Figs 15-19), last.pt every
--checkpoint-every episodes and at the end, best.pt (highest periodic evaluation success rate) and
summary.json; eval.csv lists the periodic evaluations. --world takes a world name or YAML path, a
comma list (episodes cycle through it), and ``random`` (a freshly generated solvable world per
episode); --order sets the obstacle order.

--resume continues a checkpoint with its own config; --seed and the ``eval`` and ``offline`` sections of
--config still apply (a new seed reseeds the learner's generators: no longer the same run bit for bit).
A checkpoint of ``dacsac train-offline`` is fine-tuned online (learner.py ``finetune_agent``: its
pools kept, critic warm-up, the clone term fading over ``offline.bc_decay_updates``), evaluated once
before the first online episode (episode 0 in eval.csv), and its offline best is not carried over.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from dacsac_policy.policy import Policy

from dacsac_trainer.checkpoint import load_learner, save_checkpoint
from dacsac_trainer.config import BASELINES, ConfigError, TrainConfig, load_config
from dacsac_trainer.learner import Learner, finetune_agent
from dacsac_trainer.runlog import CSV_FIELDS, EVAL_CSV, EVAL_FIELDS, RunLog, plot_rewards, smooth
from dacsac_trainer.sac_bc import is_offline_checkpoint
from dacsac_trainer.transition import Transition

__all__ = ["CSV_FIELDS", "EVAL_FIELDS", "EpisodeResult", "HeldEvaluation", "WorldCycle",
           "evaluate_learner", "main", "make_env", "observation_actor",
           "periodic_evaluation", "plot_rewards", "resume_config", "run_episode", "smooth"]

RESUME_SECTIONS = ("eval", "offline")  # what a --config changes in a resumed checkpoint's config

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


def observation_actor(policy: Any) -> Callable[[Any], Any]:
    """``obs -> action`` for ``run_episode`` from anything with ``dacsac_policy.Policy.act``'s signature:
    deterministic actions on an env observation (``{"depth", "state"}`` or a bare depth array)."""

    def act(obs: Any) -> Any:
        if isinstance(obs, dict):
            return policy.act(obs["depth"], obs.get("state"), deterministic=True)
        return policy.act(obs, None, deterministic=True)

    return act


def evaluate_learner(
    learner: Learner,
    env: Any,
    episodes: int,
    seed: int,
    options: dict[str, Any] | None = None,
    max_failures: int | None = None,
    exported: bool = False,
) -> dict[str, Any]:
    """Deterministic success rate and mean reward over ``episodes`` seeded rounds (round i: seed + i).

    ``max_failures``: stop once more rounds than this have failed (the result can no longer pass);
    the rates then cover the rounds flown, ``rounds`` < ``episodes`` and ``rejected`` is True.
    ``exported``: fly the actor as it is exported (``dacsac_policy.Policy`` from ``actor_weights()``,
    what policy_node, ``dacsac eval`` and a drone run) instead of the learner's own modules. The two
    agree to ~1e-6 per action, but a long flight amplifies that: on one checkpoint they differed in 5
    of 50 seeded rounds, so an evaluation that picks best.pt must fly what is shipped."""
    results: list[EpisodeResult] = []
    failures = 0
    act: Callable[[Any], Any] = (observation_actor(Policy.from_weights(learner.actor_weights()[1]))
                                 if exported else (lambda o: learner.act(o, deterministic=True)))
    for i in range(episodes):
        r = run_episode(env, act, seed + i, options, keep_transitions=False)
        results.append(r)
        failures += not r.success
        if max_failures is not None and failures > max_failures:
            break
    return {
        "success_rate": float(np.mean([r.success for r in results])) if results else 0.0,
        "mean_reward": float(np.mean([r.reward for r in results])) if results else 0.0,
        "rounds": len(results),
        "rejected": len(results) < episodes,
    }


def periodic_evaluation(
    learner: Learner,
    env: Any,
    number: int,
    best_success: float,
    out_dir: Path,
    seed: int,
    options: dict[str, Any] | None = None,
) -> dict[str, Any] | None:
    """The evaluation config ``eval`` asks for after episode ``number``, else None.

    Every ``eval.every_episodes`` episodes: ``eval.episodes`` deterministic rounds from ``seed`` with
    the exported actor (cut short once they cannot pass with ``eval.early_reject``). Its ``score`` is
    the success rate, minus 1 for an evaluation cut short, so a complete evaluation always ranks above
    one cut short and those rank among themselves until a complete one exists; with ``eval.keep_best``
    a score above ``best_success`` (the best score so far) saves the actor as ``out_dir/best.pt``
    (``"best": True``). Returns success_rate, mean_reward, rounds, rejected, passed (success_rate >=
    eval.target_success over all rounds), score, episode and seconds."""
    e = learner.config.eval
    if not (e.every_episodes and e.episodes and number % e.every_episodes == 0):
        return None
    t0 = time.perf_counter()
    max_failures = math.floor((1.0 - e.target_success) * e.episodes + 1e-9) if e.early_reject else None
    ev: dict[str, Any] = evaluate_learner(learner, env, e.episodes, seed=seed, options=options,
                                          max_failures=max_failures, exported=True)
    ev["episode"] = number
    ev["passed"] = bool(not ev["rejected"] and ev["success_rate"] >= e.target_success)
    ev["score"] = float(ev["success_rate"]) - (1.0 if ev["rejected"] else 0.0)
    if e.keep_best and ev["score"] > best_success:
        save_checkpoint(learner, Path(out_dir) / "best.pt", include_buffers=False,
                        extra={"episode": number, **ev})
        ev["best"] = True
    ev["seconds"] = round(time.perf_counter() - t0, 2)
    return ev


def best_rate(score: float) -> float:
    """The success rate behind a best-evaluation score (``periodic_evaluation``); -1 = none yet."""
    return score + 1.0 if -1.0 < score < 0.0 else score


class HeldEvaluation:
    """Counts passing periodic evaluations in a row; ``stop`` once ``eval.stop_after_passes`` have
    passed consecutively (a rejected or failing evaluation starts the count again)."""

    def __init__(self, stop_after_passes: int, passes: int = 0) -> None:
        self.stop_after_passes = int(stop_after_passes)
        self.passes = int(passes)

    def record(self, ev: dict[str, Any]) -> None:
        self.passes = self.passes + 1 if ev.get("passed") else 0

    @property
    def stop(self) -> bool:
        return self.stop_after_passes > 0 and self.passes >= self.stop_after_passes


def episode_seed(seed: int, episode: int) -> int:
    """The seed of training episode ``episode`` of a run with config seed ``seed``; a generated world of
    that episode (``--world random``) is ``random:<this seed>``."""
    return seed * 1_000_003 + episode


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

            world_seed = episode_seed(self.seed, episode)
            return f"random:{world_seed}", {"world": generate_world(world_seed), "obstacle_order": None}
        return name, {"world": name, "obstacle_order": self.order}

    def first(self) -> tuple[str | Any, str | None]:
        _, opts = self.options(0)
        return opts["world"], opts["obstacle_order"]


def resume_config(cfg: TrainConfig, config_path: str | Path | None, seed: int | None) -> TrainConfig:
    """A resumed checkpoint's config with ``seed`` and the ``eval`` / ``offline`` sections of the YAML
    at ``config_path`` applied (other sections of it are ignored: the networks and pools are built)."""
    over: dict[str, Any] = {}
    if config_path is not None:
        import yaml

        try:
            data = yaml.safe_load(Path(config_path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read config {config_path}: {exc}") from exc
        if not isinstance(data, dict):
            raise ConfigError(f"config {config_path} must be a mapping at the top level")
        over.update({k: data[k] for k in RESUME_SECTIONS if k in data})
    if seed is not None:
        over["seed"] = int(seed)
    return cfg.with_overrides(over) if over else cfg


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
    parser.add_argument(
        "--resume",
        type=Path,
        help="continue from a checkpoint (its config, with --seed and --config's eval/offline sections); "
        "a train-offline checkpoint is fine-tuned online",
    )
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
    extra: dict[str, Any] | None = None
    offline_updates: int | None = None
    if args.resume:
        learner, extra = load_learner(args.resume)
        try:
            cfg = resume_config(learner.config, args.config, args.seed)
        except ConfigError as exc:
            print(f"dacsac train: {exc}", file=sys.stderr)
            return 2
        if cfg.seed != learner.config.seed:
            learner.seed = cfg.seed
            learner.gen.manual_seed(cfg.seed)
            learner.rng = np.random.default_rng(cfg.seed)
        learner.config = learner.agent.cfg = cfg
        if is_offline_checkpoint(extra) and cfg.algo == "sac" and cfg.action_mode == "continuous":
            offline_updates = int(extra["offline_updates"])  # type: ignore[index]
            finetune_agent(learner, offline_updates)
    else:
        cfg = load_config(args.config, args.baseline)
        if args.seed is not None:
            cfg = cfg.with_overrides({"seed": args.seed})
    worlds = WorldCycle(args.world, args.order, cfg.seed)
    world0, order0 = worlds.first()
    env = make_env(cfg, world0, order0, cfg.seed)
    if not args.resume:
        learner = Learner.from_env(env, cfg)
    log = RunLog(out, tensorboard=not args.no_tensorboard, csv_logs=[EVAL_CSV])
    if log.tb_error:
        print(f"dacsac train: no TensorBoard logs: {log.tb_error}", file=sys.stderr)
    log.write_json("config.json", cfg.to_dict())
    start = log.start(extra)
    best = float((extra or {}).get("best_success", -1.0))
    if offline_updates is not None and start == 0:
        best = -1.0  # the offline phase's best is not this run's; episode 0 evaluates where it starts
        ev = periodic_evaluation(learner, env, 0, best, out, seed=10_000_000 - 1000,
                                 options=worlds.options(0)[1])
        if ev is not None:
            log.record_evaluation(ev)
            best = ev["score"] if ev.get("best") else best
    from tqdm import tqdm

    held = HeldEvaluation(cfg.eval.stop_after_passes)
    bar = tqdm(range(start, args.episodes), initial=start, total=args.episodes, disable=args.quiet, unit="ep")
    t_run = time.perf_counter()
    for ep in bar:
        name, opts = worlds.options(ep)
        t0 = time.perf_counter()
        res = run_episode(env, lambda o: learner.act(o), seed=episode_seed(cfg.seed, ep), options=opts)
        for t in res.transitions:
            learner.add_transition(t)
        stats = learner.end_episode(res.success)
        log.log_episode(episode=ep + 1, world=name, steps=len(res.transitions), reward=res.reward,
                        outcome=res.outcome, success=res.success, n_updates=stats.n_updates,
                        version=stats.version, losses=stats.losses, update_s=stats.seconds,
                        wall_s=time.perf_counter() - t0)
        bar.set_postfix(succ=f"{log.success_rate(50):.2f}", rew=f"{res.reward:.1f}", ver=stats.version)
        ev = periodic_evaluation(learner, env, ep + 1, best, out, seed=10_000_000 + ep * 1000,
                                 options=worlds.options(0)[1])
        if ev is not None:
            log.record_evaluation(ev)
            held.record(ev)
            if learner.note_evaluation(bool(ev.get("passed"))):
                print(f"dacsac train: evaluation passed at episode {ep + 1}; from now on "
                      f"{learner.after_pass_summary()}", flush=True)
            if ev.get("best"):
                best = ev["score"]
        done = held.stop or ep + 1 == args.episodes
        if (ep + 1) % max(1, args.checkpoint_every) == 0 or done:
            state = {"episode": ep + 1, "best_success": best, **log.history()}
            if offline_updates is not None:
                state["offline_updates"] = offline_updates  # a resume continues the fine-tuning schedule
            save_checkpoint(learner, out / "last.pt", include_buffers=not args.no_buffers, extra=state)
        if held.stop:
            print(f"dacsac train: {held.passes} evaluations in a row at >= {cfg.eval.target_success:.0%} "
                  f"by episode {ep + 1}: stopping", file=sys.stderr)
            break
    log.close()
    log.plot(f"{cfg.algo} on {args.world}")
    summary = log.write_summary(best_eval_success=best_rate(best), total_updates=learner.total_updates,
                                total_steps=learner.total_steps, version=learner.version,
                                wall_s=time.perf_counter() - t_run)
    print(json.dumps(summary, indent=2))
    return 0
