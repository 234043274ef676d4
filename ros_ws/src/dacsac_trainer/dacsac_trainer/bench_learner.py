"""Benchmark the learner: SAC updates/s at the configured batch size and actor inference latency.

Fills the pools with synthetic episodes (random depth, no simulator), times ``--updates`` gradient
steps after a warm-up, then times ``Policy.act`` on one observation ``--acts`` times. Prints one
JSON object and writes it to ``--json`` if given. Targets on the 2-core CPU: >= 50 updates/s at
batch 128, p99 <= 2 ms per observation.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from dacsac_policy.policy import Policy

from dacsac_trainer.config import BASELINES, load_config
from dacsac_trainer.json_out import emit_json
from dacsac_trainer.learner import Learner


class _T:
    """Minimal transition record for synthetic episodes."""

    def __init__(self, obs: Any, action: Any, reward: float, next_obs: Any, terminated: bool) -> None:
        self.obs, self.action, self.reward, self.next_obs = obs, action, reward, next_obs
        self.terminated, self.truncated = terminated, False


def synthetic_episode(learner: Learner, rng: np.random.Generator, steps: int, image: int) -> list[_T]:
    obs = [
        {"depth": rng.uniform(0.3, learner.max_range_m, (1, image, image)).astype(np.float32),
         "state": rng.normal(size=2).astype(np.float32)}
        for _ in range(steps + 1)
    ]  # fmt: skip
    return [
        _T(obs[i], learner.random_action(), float(rng.normal()), obs[i + 1], i == steps - 1)
        for i in range(steps)
    ]


def run(
    config_path: str | None = None,
    baseline: str | None = None,
    updates: int = 100,
    acts: int = 1000,
    threads: int = 1,
    act_threads: int = 1,
    image: int = 64,
    profile: int = 0,
) -> dict[str, Any]:
    cfg = load_config(config_path, baseline)
    torch.set_num_threads(threads)
    learner = Learner(cfg, seed=0)
    rng = np.random.default_rng(0)
    for i in range(6):
        for t in synthetic_episode(learner, rng, 100, image):
            learner._current.append(t)
        ep, learner._current = learner._current, []
        learner._store(ep, success=i % 2 == 0)
    batch_size = cfg.sac.batch_size
    for _ in range(10):
        learner.agent.update(learner.sample_batch())
    t0 = time.perf_counter()
    for _ in range(updates):
        learner.agent.update(learner.sample_batch())
    dt = time.perf_counter() - t0
    top_ops = profile_updates(learner, profile) if profile > 0 else None
    torch.set_num_threads(act_threads)
    _, payload = learner.actor_weights()
    policy = Policy.from_weights(payload)
    depth = rng.uniform(0.3, learner.max_range_m, (1, image, image)).astype(np.float32)
    state = np.array([1.0, 0.0], np.float32)
    for _ in range(50):
        policy.act(depth, state)
    lat = []
    for _ in range(acts):
        a = time.perf_counter()
        policy.act(depth, state, deterministic=True)
        lat.append(time.perf_counter() - a)
    ms = np.asarray(lat) * 1e3
    enc = cfg.network.encoder
    return {
        "updates_per_s": updates / dt,
        "update_ms": dt / updates * 1e3,
        "batch_size": batch_size,
        "algo": cfg.algo,
        "baseline": baseline or "dac-sac",
        "input_size": enc.input_size,
        "channels": list(enc.channels),
        "attention": enc.attention,
        "actor_shares_encoder": cfg.network.actor_shares_encoder,
        "train_threads": threads,
        "act_threads": act_threads,
        "image_px": image,
        "inference_ms_p50": float(np.percentile(ms, 50)),
        "inference_ms_p99": float(np.percentile(ms, 99)),
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        **({"profile_top_ops": top_ops} if top_ops is not None else {}),
    }


def profile_updates(learner: Learner, updates: int, top: int = 12) -> list[dict[str, Any]]:
    """torch.profiler over ``updates`` more updates: the operators with the most self CPU time, per
    update (ms and calls), to show where an update's time goes."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(updates):
            learner.agent.update(learner.sample_batch())
    rows = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)[:top]
    return [{"op": e.key, "self_ms_per_update": round(e.self_cpu_time_total / 1e3 / updates, 3),
             "calls_per_update": round(e.count / updates, 1)} for e in rows]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="YAML config (default: config/default.yaml)")
    parser.add_argument("--baseline", choices=sorted(BASELINES), help="apply a baseline's switches")
    parser.add_argument("--updates", type=int, default=100, help="timed gradient steps (default 100)")
    parser.add_argument(
        "--acts", type=int, default=1000, help="timed single-observation actions (default 1000)"
    )
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads for updates (default 1, as train)"
    )
    parser.add_argument("--act-threads", type=int, default=1, help="torch threads for inference (default 1)")
    parser.add_argument(
        "--image", type=int, default=64, help="side of the synthetic depth image in px (default 64)"
    )
    parser.add_argument("--profile", type=int, default=0, metavar="N",
                        help="also profile N more updates (torch.profiler): the top operators by self CPU "
                             "time per update (default 0 = off)")
    parser.add_argument("--json", type=Path, help="also write the result here")


def main(args: argparse.Namespace) -> int:
    result = run(
        args.config, args.baseline, args.updates, args.acts, args.threads, args.act_threads, args.image,
        args.profile,
    )
    emit_json(result, args.json)
    return 0
