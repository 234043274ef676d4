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
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dacsac_trainer.checkpoint import load_learner
from dacsac_trainer.config import BASELINES, ConfigError, TrainConfig, load_config
from dacsac_trainer.learner import Learner, finetune_agent
from dacsac_trainer.rollout import make_env, run_episode
from dacsac_trainer.run import RunSettings, TrainingRun, best_rate
from dacsac_trainer.sac_bc import is_offline_checkpoint

RESUME_SECTIONS = ("eval", "offline")  # what a --config changes in a resumed checkpoint's config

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

    def options(self, episode: int, slot: int | None = None) -> tuple[str, dict[str, Any]]:
        """(name, reset options) of ``episode``'s world: entry ``slot`` of the list (default the episode
        number) modulo its length; a generated world is seeded by the episode."""
        name = self.names[(episode if slot is None else slot) % len(self.names)]
        if name == "random":
            from uav_sim.generator import generate_world

            world_seed = episode_seed(self.seed, episode)
            return f"random:{world_seed}", {"world": generate_world(world_seed), "obstacle_order": None}
        return name, {"world": name, "obstacle_order": self.order}

    def first(self) -> tuple[str | Any, str | None]:
        _, opts = self.options(0)
        return opts["world"], opts["obstacle_order"]


def flown_episodes(env: Any, learner: Learner, cfg: TrainConfig, worlds: WorldCycle, start: int, end: int,
                   drones: int) -> Iterator[tuple[int, str, Any, float]]:
    """(episode, world name, EpisodeResult, wall s of its flight) for episodes start .. end - 1.

    drones 1: one episode at a time in ``env``, each learned before the next flies. drones N > 1:
    rounds of N episodes flown side by side (vector_collect.fly_round), the worlds of ``worlds`` taking
    turns by round (a generated one seeded by the round's first episode), each episode with its own
    seed, handed out after the whole round (delayed learning at the round's scale); the wall time of a
    round is shared evenly by its episodes."""
    if drones <= 1:
        for ep in range(start, end):
            name, opts = worlds.options(ep)
            t0 = time.perf_counter()
            res = run_episode(env, lambda o: learner.act(o), seed=episode_seed(cfg.seed, ep), options=opts)
            yield ep, name, res, time.perf_counter() - t0
        return
    from dacsac_trainer.vector_collect import fly_round, make_vector_env

    venvs: dict[int, Any] = {}
    try:
        for first in range(start, end, drones):
            n = min(drones, end - first)
            name, opts = worlds.options(first, slot=first // drones)  # the worlds take turns by round
            if n not in venvs:
                venvs[n] = make_vector_env(cfg, n, opts["world"], opts["obstacle_order"])
            t0 = time.perf_counter()
            seeds = [episode_seed(cfg.seed, first + i) for i in range(n)]
            results = fly_round(venvs[n], learner, seeds, opts)
            wall = (time.perf_counter() - t0) / n
            for i, res in enumerate(results):
                yield first + i, name, res, wall
    finally:
        for venv in venvs.values():
            venv.close()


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
    parser.add_argument(
        "--drones",
        type=int,
        default=1,
        help="episodes flown side by side per round in one vector env, learned after the round "
        "(default 1: one at a time, each learned before the next)",
    )
    parser.add_argument("--no-tensorboard", action="store_true", help="skip TensorBoard event files")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    torch.set_num_threads(max(1, args.threads))
    if args.drones < 1:
        print(f"dacsac train: --drones must be >= 1, got {args.drones}", file=sys.stderr)
        return 2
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
    settings = RunSettings(out, args.episodes, checkpoint_name="last.pt",
                           checkpoint_every=max(1, args.checkpoint_every), save_buffers=not args.no_buffers,
                           tensorboard=not args.no_tensorboard)
    run = TrainingRun(learner, settings, extra, eval_env=lambda: env, eval_options=worlds.options(0)[1])
    run.offline_updates = offline_updates
    if run.log.tb_error:
        print(f"dacsac train: no TensorBoard logs: {run.log.tb_error}", file=sys.stderr)
    start = run.episodes_done
    if offline_updates is not None and start == 0:
        run.best_score = -1.0  # the offline phase's best is not this run's; episode 0 evaluates the start
        ev = run.evaluate(0)
        if ev is not None:
            run.record_evaluation(ev)
    from tqdm import tqdm

    run.go()
    bar = tqdm(total=args.episodes, initial=start, disable=args.quiet, unit="ep")
    for ep, name, res, wall in flown_episodes(env, learner, cfg, worlds, start, args.episodes, args.drones):
        bar.update(1)
        t0 = time.perf_counter() - wall
        stats = run.learn(res.transitions, res.success)
        run.episode_done(stats, steps=len(res.transitions), reward=res.reward, outcome=res.outcome,
                         success=res.success, world=name, wall_s=time.perf_counter() - t0)
        bar.set_postfix(succ=f"{run.log.success_rate(50):.2f}", rew=f"{res.reward:.1f}", ver=stats.version)
        ev = run.evaluate(ep + 1)
        if ev is not None:
            for line in run.record_evaluation(ev):
                print(f"dacsac train: at episode {ep + 1}, {line}", flush=True)
        done = run.out_of_budget()
        if run.checkpoint_due() or done:
            run.write_checkpoint(run.checkpoint_state())
        if done:
            if run.held.stop:
                print(f"dacsac train: {run.stop_reason} by episode {ep + 1}: stopping", file=sys.stderr)
            break
    run.close()
    run.log.plot(f"{cfg.algo} on {args.world}")
    summary = run.log.write_summary(best_eval_success=best_rate(run.best_score),
                                    total_updates=learner.total_updates, total_steps=learner.total_steps,
                                    version=learner.version, wall_s=run.wall_s())
    print(json.dumps(summary, indent=2))
    return 0
