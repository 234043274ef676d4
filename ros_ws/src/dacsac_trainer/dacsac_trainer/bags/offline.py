"""``dacsac train-offline``: train DAC-SAC's networks from recorded bags alone (no simulator in the loop).

Plain SAC over-estimates on a fixed data set: its actor climbs the critic towards actions the data
never tried, whose values nothing corrects. The regulariser here is behaviour cloning in the TD3+BC
form, kept on SAC and on the dual pools (``--algo sac-bc``, default):

    actor loss = E[ alpha log pi(a|s) - lam Q(s, a~pi) ] + bc_weight * E_success[ |mu(s) - a_data|^2 ]
    lam = q_weight / mean |Q(s, a~pi)|   (detached, so the Q term's scale does not depend on rewards)

with mu the actor's deterministic (tanh mean) action and a_data the recorded action, both in normalised
units. DEBP stays as it is: every batch draws ``buffer.success_fraction`` of its transitions from the
success pool and the rest from the failure pool; the critic learns from both (failures teach it what
collisions cost), and the clone term is applied to the success pool's share of the batch only, so the
actor imitates flights that arrived and never the random or crashing ones. ``--algo sac`` (no clone
term) is there to show the over-estimation. The critic, targets, temperature and encoder are SAC's,
unchanged.

The result is an ordinary checkpoint (``checkpoint.pt`` and ``best.pt`` of the periodic evaluation,
both with the pools, ``extra["offline_updates"]`` marking them offline): ``dacsac eval`` flies it,
``dacsac train --resume`` fine-tunes it online (``learner.finetune_agent``): the offline data stays in the
DEBP pools, the first ``offline.critic_warmup_updates`` online updates train the critic only, and the
clone term (on the success pool's rows, offline and online arrivals alike) goes linearly from
``offline.bc_weight`` to ``offline.bc_final_weight`` over ``offline.bc_decay_updates`` online updates
and stays there (:func:`bc_weight_at`; a final weight of 0 is plain SAC after the decay).
Run files (``dacsac_trainer.runlog.RunLog``): ``config.json``, ``offline.csv`` (losses, Q, evaluation
per block of updates), TensorBoard scalars, ``summary.json``, ``data.json`` (what the bags held).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch

from dacsac_trainer.bags.raw import BagError
from dacsac_trainer.bags.reader import EpisodeReader
from dacsac_trainer.bags.tools import add_drone_arguments, drone_rules
from dacsac_trainer.checkpoint import save_checkpoint
from dacsac_trainer.config import load_config
from dacsac_trainer.learner import Learner
from dacsac_trainer.rollout import evaluate_learner, make_env
from dacsac_trainer.runlog import RunLog
from dacsac_trainer.sac_bc import OfflineSAC

ALGOS = ("sac-bc", "sac")
OFFLINE_FIELDS = [
    "updates",
    "critic_loss",
    "actor_loss",
    "bc_loss",
    "q_mean",
    "alpha",
    "eval_success",
    "eval_reward",
    "seconds",
]


def load_bags(learner: Learner, bags: list[Path], rules: Any, force_drone: bool = False) -> dict[str, Any]:
    """Every rebuilt episode into the learner's dual pools (success / failure), no update run."""
    reader = EpisodeReader(
        bags,
        learner.actor_config.action_low,
        learner.actor_config.action_high,
        max_range_m=learner.max_range_m,
        drone=rules,
        force_drone=force_drone,
        command_state=learner.actor_config.encoder.state_has_command,
    )
    ratio = learner.config.learning.update_ratio
    learner.config.learning.update_ratio = 0.0  # storing only: observe_episode then runs no update
    try:
        for _ns, ep in reader.episodes():
            learner.observe_episode(ep.transitions, ep.success)
    finally:
        learner.config.learning.update_ratio = ratio
    st = reader.stats
    return {
        "episodes": st.episodes,
        "successes": st.successes,
        "transitions": st.transitions,
        "outcomes": dict(st.outcomes),
        "pool_sizes": learner.pool.sizes(),
        "files": reader.report.files,
        "topics": dict(reader.report.counts),
        "problems": reader.report.problem_lines(),
        "mode": st.mode,
        "rejected": {ns: dict(c) for ns, c in st.per_ns.items()},
    }


def offline_update(learner: Learner) -> dict[str, float]:
    """One update on a DEBP batch; the success pool's rows carry the clone mask (Learner.sample_batch)."""
    return learner.agent.update(learner.sample_batch())


def save_offline_checkpoint(
    learner: Learner, path: Path, offline_updates: int, extra: dict[str, Any] | None = None
) -> Path:
    """An offline checkpoint: the pools included (online fine-tuning keeps the offline data in them),
    at episode 0, marked with ``offline_updates`` (where :func:`finetune_agent` starts counting)."""
    info = {**(extra or {}), "episode": 0, "offline_updates": int(offline_updates)}
    info.update(rewards=[], successes=[])
    return save_checkpoint(learner, path, include_buffers=True, extra=info)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", nargs="+", type=Path, required=True, dest="bags", help="bag folder(s)")
    parser.add_argument(
        "--out", type=Path, required=True, help="output folder (checkpoint.pt, best.pt, logs)"
    )
    parser.add_argument("--updates", type=int, default=20000, help="gradient updates (default 20000)")
    parser.add_argument("--algo", choices=ALGOS, default="sac-bc", help="sac-bc (default) or plain sac")
    parser.add_argument(
        "--bc-weight", type=float, default=None, help="weight of the clone term (default offline.bc_weight)"
    )
    parser.add_argument(
        "--q-weight", type=float, default=None, help="TD3+BC lambda numerator (default offline.q_weight)"
    )
    parser.add_argument(
        "--config",
        help="learner YAML (default config/default.yaml); its env section must "
        "match the bags' images for the evaluation",
    )
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--eval-every", type=int, default=2000, help="evaluate every N updates (0 = off)")
    parser.add_argument("--eval-rounds", type=int, default=20, help="deterministic rounds per evaluation")
    parser.add_argument("--eval-world", default="env1")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--no-tensorboard", action="store_true")
    add_drone_arguments(parser)


def main(args: argparse.Namespace) -> int:
    torch.set_num_threads(max(1, args.threads))
    cfg = load_config(args.config)
    if args.seed is not None:
        cfg = cfg.with_overrides({"seed": args.seed})
    over = {k: v for k, v in (("bc_weight", args.bc_weight), ("q_weight", args.q_weight)) if v is not None}
    if args.algo == "sac":
        over["bc_weight"] = 0.0
    cfg = cfg.with_overrides({"offline": over})  # the checkpoint's config carries what was used
    if cfg.action_mode != "continuous" or cfg.algo != "sac":
        print("train-offline: needs a continuous SAC config", file=sys.stderr)
        return 2
    env = make_env(cfg, args.eval_world, None, cfg.seed)
    learner = Learner.from_env(env, cfg)
    learner.agent = OfflineSAC(cfg, learner.actor_config, learner.gen)
    learner.agent.bc_weight = cfg.offline.bc_weight
    learner.agent.q_weight = cfg.offline.q_weight
    out: Path = args.out
    log = RunLog(out, tensorboard=not args.no_tensorboard, csv_logs=["offline.csv"])
    log.start(None)
    log.write_json(
        "config.json",
        {
            **cfg.to_dict(),
            "offline": {
                **cfg.to_dict()["offline"],
                "algo": args.algo,
                "updates": args.updates,
                "bags": [str(b) for b in args.bags],
            },
        },
    )
    t0 = time.perf_counter()
    try:
        data = load_bags(learner, list(args.bags), drone_rules(args), force_drone=args.drone)
    except (BagError, ValueError) as exc:
        print(f"train-offline: {exc}", file=sys.stderr)
        return 2
    data["load_s"] = round(time.perf_counter() - t0, 2)
    log.write_json("data.json", data)
    for line in data["problems"]:
        print(f"train-offline: problem: {line}", file=sys.stderr)
    if len(learner.pool) < cfg.sac.batch_size:
        print(
            f"train-offline: only {len(learner.pool)} transitions in {', '.join(map(str, args.bags))}; "
            f"need at least a batch ({cfg.sac.batch_size})",
            file=sys.stderr,
        )
        return 2
    print(
        f"train-offline: {data['episodes']} episodes ({data['successes']} arrived), {data['transitions']} "
        f"transitions, pools {data['pool_sizes']}, loaded in {data['load_s']} s",
        file=sys.stderr,
    )
    best = -1.0
    block = max(1, min(args.eval_every or args.updates, args.updates))
    done = 0
    t_train = time.perf_counter()
    while done < args.updates:
        n = min(block, args.updates - done)
        sums: dict[str, float] = {}
        tb = time.perf_counter()
        for _ in range(n):
            for k, v in offline_update(learner).items():
                sums[k] = sums.get(k, 0.0) + v
        done += n
        learner.total_updates += n
        learner.version += 1
        row: dict[str, Any] = {k: round(v / n, 6) for k, v in sums.items()}
        row.update(updates=done, seconds=round(time.perf_counter() - tb, 2))
        if args.eval_every and args.eval_rounds:
            ev = evaluate_learner(learner, env, args.eval_rounds, seed=10_000_000 + done)
            row.update(eval_success=ev["success_rate"], eval_reward=round(ev["mean_reward"], 3))
            if ev["success_rate"] > best:
                best = ev["success_rate"]
                save_offline_checkpoint(learner, out / "best.pt", done, ev)
            if log.tb is not None:
                log.tb.add_scalar("eval/success_rate", ev["success_rate"], done)
        if log.tb is not None:
            for k, v in row.items():
                if k in sums:
                    log.tb.add_scalar(f"offline/{k}", v, done)
        log.append_csv("offline.csv", OFFLINE_FIELDS, row)
        print("train-offline: " + json.dumps(row), file=sys.stderr, flush=True)
    save_offline_checkpoint(learner, out / "checkpoint.pt", done, {"best_success": best})
    log.close()
    summary = log.write_summary(
        best_eval_success=best,
        total_updates=learner.total_updates,
        total_steps=learner.total_steps,
        version=learner.version,
        wall_s=time.perf_counter() - t_train,
    )
    print(
        json.dumps(
            {**summary, "data": {k: data[k] for k in ("episodes", "successes", "transitions")}}, indent=2
        )
    )
    return 0
