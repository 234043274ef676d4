"""Benchmark the in-process training loop: one drone at a time against N drones side by side.

For each ``--drones`` value a fresh learner (seed 0) first flies and learns at least ``--fill``
episodes and until its data-acquisition stage (``learning.warmup_steps`` of uniform actions) is
over, so that the actor flies every timed step. It then trains ``--episodes`` episodes exactly as
``dacsac train --drones N`` does (train.flown_episodes, then Learner.observe_episode per episode,
delayed learning). Reported per row: steps flown, seconds spent flying (collection: rendering,
dynamics, actor passes) and learning (the update batches), collection steps/s, updates/s and
overall training steps/s. The learners differ between rows (different flights), so the update
counts differ with the steps flown; the rates are what compare. Prints one JSON object and writes
it to ``--json`` if given.

    dacsac bench collect --config ros_ws/src/dacsac_trainer/config/study.yaml --drones 1 8 \\
        --json docs/results/bench_collect.json
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path
from typing import Any

import torch

from dacsac_trainer.config import load_config
from dacsac_trainer.json_out import emit_json
from dacsac_trainer.learner import Learner
from dacsac_trainer.rollout import make_env
from dacsac_trainer.train import WorldCycle, flown_episodes


def one_row(config: str | None, world: str, drones: int, fill: int, episodes: int) -> dict[str, Any]:
    cfg = load_config(config, None)
    worlds = WorldCycle(world, None, cfg.seed)
    w0, o0 = worlds.first()
    env = make_env(cfg, w0, o0, cfg.seed)
    learner = Learner.from_env(env, cfg, seed=0)
    filled = 0
    warm = flown_episodes(env, learner, cfg, worlds, 0, 10**6, drones)
    for filled, (_ep, _name, res, _wall) in enumerate(warm):
        learner.observe_episode(res.transitions, res.success)
        if filled + 1 >= fill and not learner.in_warmup:
            break
    first = filled + 1
    updates0, steps = learner.total_updates, 0
    fly_s = learn_s = 0.0
    for _ep, _name, res, wall in flown_episodes(env, learner, cfg, worlds, first, first + episodes, drones):
        fly_s += wall
        t0 = time.perf_counter()
        learner.observe_episode(res.transitions, res.success)
        learn_s += time.perf_counter() - t0
        steps += len(res.transitions)
    updates = learner.total_updates - updates0
    return {
        "drones": drones, "episodes": episodes, "steps": steps, "updates": updates,
        "fly_s": fly_s, "learn_s": learn_s,
        "collection_steps_per_s": steps / fly_s if fly_s else 0.0,
        "updates_per_s": updates / learn_s if learn_s else 0.0,
        "training_steps_per_s": steps / (fly_s + learn_s) if fly_s + learn_s else 0.0,
        "collection_share": fly_s / (fly_s + learn_s) if fly_s + learn_s else 0.0,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="learner YAML (default: config/default.yaml)")
    parser.add_argument("--world", default="env1", help="world spec as dacsac train's --world (default env1)")
    parser.add_argument("--drones", type=int, nargs="+", default=[1, 8], help="rows: drones per round")
    parser.add_argument("--fill", type=int, default=16,
                        help="episodes flown before timing, at least until the warm-up ends (default 16)")
    parser.add_argument("--episodes", type=int, default=32, help="timed training episodes (default 32)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as train)")
    parser.add_argument("--json", type=Path, help="also write the result here")


def main(args: argparse.Namespace) -> int:
    if min(args.drones) < 1 or args.episodes < 1 or args.fill < 0:
        print("dacsac bench collect: --drones >= 1, --episodes >= 1 and --fill >= 0")
        return 2
    torch.set_num_threads(max(1, args.threads))
    rows = [one_row(args.config, args.world, n, args.fill, args.episodes) for n in args.drones]
    result = {"config": args.config, "world": args.world, "fill": args.fill, "rows": rows,
              "threads": args.threads, "cpu_count": os.cpu_count(),
              "machine": platform.processor() or platform.machine(), "torch": torch.__version__}
    emit_json(result, args.json)
    return 0
