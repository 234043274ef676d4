"""Benchmark the ROS 2 training loop against the in-process loop: env steps per second and their ratio.

Both loops run the same world, simulator settings, actor network and learner config, collect the same
number of episodes with a stochastic policy and hand every finished episode to the Learner:

  in-process  CorridorEnv.step + Policy.act (the policy node's own inference code) + Learner.observe_episode
  ROS         sim_node, policy_node and trainer_node as separate processes (dacsac ros-train), lockstep

By default the learner makes no updates (``update_ratio`` 0), so the figure is the cost of the loop
itself: messages, serialization, executors and process switches. ``--learn`` keeps the learner config's
update ratio in both loops (end-to-end training speed). The ROS rate counts the steps of the episodes the
trainer learned, over the wall time from its first reset to its last episode (start-up excluded; it is
reported separately). Prints one JSON object; ``--json PATH`` writes it too.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from dacsac_ros.domains import add_domain_argument, announce_domain

from dacsac_trainer.json_out import emit_json
from dacsac_trainer.launcher.config import StackOptions, discovery_range
from dacsac_trainer.launcher.supervise import StackResult, run_stack


def write_learner_yaml(config_path: str | None, learn: bool, max_steps: int, image: int, path: Path) -> Path:
    from dacsac_trainer.config import load_config

    cfg = load_config(config_path)
    over: dict[str, Any] = {"env": {**(cfg.env or {}), "max_steps": max_steps, "image_width": image,
                                    "image_height": image}}
    if not learn:
        over["learning"] = {"update_ratio": 0.0}
    # No periodic evaluation: the in-process loop has none, and in the ROS loop the trainer's 50-round
    # evaluations (default.yaml: every 50 episodes) would take CPU from the simulator and policy.
    over["eval"] = {"every_episodes": 0}
    cfg = cfg.with_overrides(over)
    path.write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    return path


def run_in_process(learner_yaml: Path, world: str, episodes: int, seed: int) -> dict[str, Any]:
    """The in-process loop: env, actor inference as the policy node does it, learner."""
    import numpy as np
    import torch
    from dacsac_policy.policy import Policy
    from uav_sim.env import CorridorEnv, EnvConfig

    from dacsac_trainer.config import load_config
    from dacsac_trainer.learner import Learner
    from dacsac_trainer.transition import Transition

    torch.set_num_threads(1)
    cfg = load_config(str(learner_yaml))
    env_cfg = {k: v for k, v in (cfg.env or {}).items() if k in EnvConfig.__dataclass_fields__}
    env = CorridorEnv(world=world, seed=seed, config=EnvConfig(**env_cfg))
    learner = Learner.from_env(env, cfg, seed=seed)
    policy = Policy.from_weights(learner.actor_weights()[1], seed=seed)
    obs, _info = env.reset()
    for _ in range(5):  # warm-up (first torch calls), not timed: the ROS figure excludes start-up too
        policy.act(obs["depth"][0], obs["state"], deterministic=False)
    steps = 0
    t0 = time.perf_counter()
    for _ in range(episodes):
        obs, _info = env.reset()
        done = False
        transitions = []
        outcome = "running"
        while not done:
            action = policy.act(obs["depth"][0], obs["state"], deterministic=False)
            nxt, reward, terminated, truncated, info = env.step(action)
            transitions.append(Transition(obs, np.asarray(action), float(reward), nxt, terminated, truncated,
                                          len(transitions)))
            obs, done, outcome = nxt, terminated or truncated, info.get("outcome", "running")
        steps += len(transitions)
        stats = learner.observe_episode(transitions, outcome == "arrived")
        if stats.version != policy.version:
            policy.load_weights(learner.actor_weights()[1])
    wall = time.perf_counter() - t0
    return {"steps": steps, "episodes": episodes, "wall_s": round(wall, 3),
            "steps_per_s": round(steps / wall, 1)}


def stack_yaml(out: Path, world: str, episodes: int, num_sims: int, max_steps: int, image: int) -> Path:
    """The benchmark's stack YAML (also every node's params file): lockstep, stochastic policy, no plots."""
    params = {
        "/dacsac_stack": {"ros__parameters": {"world": world, "episodes": episodes, "num_sims": num_sims}},
        "/**/sim_node": {"ros__parameters": {"mode": "lockstep", "image_width": image, "image_height": image,
                                             "max_steps": max_steps, "republish_timeout": 2.0}},
        "/**/policy_node": {"ros__parameters": {"mode": "lockstep", "deterministic": False}},
        "/**/trainer_node": {"ros__parameters": {"checkpoint_every": 0, "torch_threads": 1, "plot": False,
                                                 "save_buffers": False}},
    }
    out.mkdir(parents=True, exist_ok=True)
    path = out / "bench_stack.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def loop_rate(out: Path, episodes: int, result: StackResult) -> dict[str, Any]:
    """Steps/s of a finished stack run from its episodes.csv: the learned steps over the wall time from
    the first episode's start to the last one's end (start-up and shutdown excluded, reported apart)."""
    rows = list(csv.DictReader((out / "episodes.csv").open())) if (out / "episodes.csv").exists() else []
    if result.returncode != 0 or len(rows) < episodes:
        raise RuntimeError(f"ROS loop failed: {result.reason}; {len(rows)} of {episodes} episodes; logs in "
                           f"{out / 'logs'}")
    steps = sum(int(r["steps"]) for r in rows)
    first_start = min(float(r["wall_s"]) - float(r["episode_s"]) for r in rows)
    last_end = max(float(r["wall_s"]) for r in rows)
    loop = last_end - first_start
    return {"steps": steps, "episodes": len(rows), "wall_s": round(loop, 3),
            "steps_per_s": round(steps / loop, 1), "stack_wall_s": round(result.wall_s, 1),
            "startup_and_shutdown_s": round(result.wall_s - loop, 1),
            "updates": sum(int(r["updates"]) for r in rows),
            "ros_domain": result.domain.describe() if result.domain is not None else None}


def run_ros(learner_yaml: Path, world: str, episodes: int, seed: int, max_steps: int, image: int,
            num_sims: int, out: Path, domain_id: int | None) -> dict[str, Any]:
    """The same loop as separate ROS 2 processes, started and stopped by dacsac ros-train's machinery."""
    cfg_path = stack_yaml(out, world, episodes, num_sims, max_steps, image)
    opts = StackOptions(config_path=cfg_path, world=world, episodes=episodes, num_sims=num_sims,
                        out_dir=out, seed=seed, train_config=str(learner_yaml), eval_rounds=0,
                        report=False, progress=False, domain_id=domain_id, discovery=discovery_range(None))
    result = run_stack(opts, announce=lambda domain: announce_domain("bench ros", domain))
    return {**loop_rate(out, episodes, result), "num_sims": num_sims}


def run(world: str = "env1", episodes: int = 20, max_steps: int = 100, image: int = 32, seed: int = 0,
        config: str | None = None, learn: bool = False, num_sims: int = 1, out: Path | None = None,
        domain_id: int | None = None) -> dict[str, Any]:
    out = Path(out or tempfile.mkdtemp(prefix="dacsac-bench-ros-"))
    out.mkdir(parents=True, exist_ok=True)
    learner_path = write_learner_yaml(config, learn, max_steps, image, out / "bench_learner.yaml")
    in_proc = run_in_process(learner_path, world, episodes, seed)
    ros = run_ros(learner_path, world, episodes, seed, max_steps, image, num_sims, out / "ros", domain_id)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "benchmark": "ros-loop-vs-in-process",
        "world": world, "episodes": episodes, "max_steps": max_steps, "image": f"{image}x{image}",
        "learning": "config update ratio" if learn else "off (update_ratio 0)",
        "in_process": in_proc, "ros": ros,
        "ratio": round(ros["steps_per_s"] / in_proc["steps_per_s"], 3),
        "target_ratio": 0.6,
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                    "python": platform.python_version(), "load_average_1_5_15": [round(x, 2) for x in load]},
        "out_dir": str(out),
    }


def add_loop_arguments(parser: argparse.ArgumentParser, episodes_help: str) -> None:
    """The loop's options, shared with ``bench multihost``."""
    parser.add_argument("--world", default="env1")
    parser.add_argument("--episodes", type=int, default=20, help=episodes_help)
    parser.add_argument("--max-steps", dest="max_steps", type=int, default=100, help="episode step limit")
    parser.add_argument("--image", type=int, default=32, help="depth image side in px (default 32)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", help="learner config YAML (default: dacsac_trainer/config/default.yaml)")
    parser.add_argument("--learn", action="store_true", help="keep the config's update ratio")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_loop_arguments(parser, "episodes per loop (default 20)")
    parser.add_argument("--num-sims", dest="num_sims", type=int, default=1, help="simulators in the ROS loop")
    parser.add_argument("--out", type=Path, help="folder for the ROS run's logs (default: a temp folder)")
    add_domain_argument(parser)
    parser.add_argument("--json", type=Path, help="also write the result here")


def main(args: argparse.Namespace) -> int:
    try:
        result = run(args.world, args.episodes, args.max_steps, args.image, args.seed, args.config,
                     args.learn, args.num_sims, args.out, args.domain_id)
    except (RuntimeError, FileNotFoundError, ValueError) as exc:
        print(f"bench ros: {exc}")
        return 1
    emit_json(result, args.json)
    return 0
