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

The result is an ordinary checkpoint (``checkpoint.pt``, the pools included, and ``best.pt`` of the
periodic evaluation): ``dacsac eval`` flies it, ``dacsac train --resume`` and ``dacsac ros-train
--resume`` fine-tune it online (plain SAC then; the offline data stays in the pools).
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

from dacsac_trainer.bags.reader import BagError, EpisodeReader
from dacsac_trainer.bags.tools import add_drone_arguments, drone_rules
from dacsac_trainer.checkpoint import save_checkpoint
from dacsac_trainer.config import load_config
from dacsac_trainer.learner import Learner
from dacsac_trainer.runlog import RunLog
from dacsac_trainer.sac import SAC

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


class OfflineSAC(SAC):
    """SAC whose actor step adds the clone term on the batch rows flagged ``bc_mask`` (module doc).

    SAC's own actor step runs unchanged; two hooks add to it: ``_actor_features`` keeps the features
    the actor head reads, ``_step`` adds ``bc_weight * mean|Q| / q_weight * BC`` to the actor loss. That
    is TD3+BC's ``lam Q - BC`` divided by ``lam`` (Adam is invariant to the scale of a loss), with mean|Q|
    a running mean over the critic's recent batches."""

    bc_weight = 1.0
    q_weight = 2.5

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._q_scale = 1.0
        self._afeat: torch.Tensor | None = None
        self._bc = 0.0

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        self._batch = batch
        stats = super().update(batch)
        self._q_scale = (
            0.99 * self._q_scale + 0.01 * abs(stats["q_mean"])
            if self.updates > 1
            else max(abs(stats["q_mean"]), 1e-3)
        )
        stats["bc_loss"] = self._bc
        return stats

    def _actor_features(
        self, obs: torch.Tensor, state: torch.Tensor | None, critic_feat: torch.Tensor
    ) -> torch.Tensor:
        self._afeat = super()._actor_features(obs, state, critic_feat)
        return self._afeat

    def _step(self, opt: torch.optim.Optimizer, loss: torch.Tensor, params: list[Any]) -> None:
        if opt is self.actor_opt and self.bc_weight > 0 and self._afeat is not None:
            batch = self._batch
            err = (
                (self.actor.deterministic(self._afeat) - self.actor.to_normalized(batch["action"])) ** 2
            ).sum(1)
            mask = batch.get("bc_mask")
            bc = err.mean() if mask is None else (err * mask).sum() / mask.sum().clamp_min(1.0)
            self._bc = float(bc.detach())
            loss = loss + self.bc_weight * max(self._q_scale, 1e-3) / self.q_weight * bc
        super()._step(opt, loss, params)


def load_bags(learner: Learner, bags: list[Path], rules: Any, force_drone: bool = False) -> dict[str, Any]:
    """Every rebuilt episode into the learner's dual pools (success / failure), no update run."""
    reader = EpisodeReader(
        bags,
        learner.actor_config.action_low,
        learner.actor_config.action_high,
        max_range_m=learner.max_range_m,
        drone=rules,
        force_drone=force_drone,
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


def offline_update(learner: Learner, use_mask: bool) -> dict[str, float]:
    """One update on a DEBP batch; the success pool's rows carry the clone mask."""
    n = learner.config.sac.batch_size
    batch = learner.pool.sample(n, learner.rng)
    if use_mask:
        k = learner.pool.split(n).get("success", 0)
        mask = torch.zeros(n)
        mask[:k] = 1.0
        batch["bc_mask"] = mask
    return learner.agent.update(batch)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", nargs="+", type=Path, required=True, dest="bags", help="bag folder(s)")
    parser.add_argument(
        "--out", type=Path, required=True, help="output folder (checkpoint.pt, best.pt, logs)"
    )
    parser.add_argument("--updates", type=int, default=20000, help="gradient updates (default 20000)")
    parser.add_argument("--algo", choices=ALGOS, default="sac-bc", help="sac-bc (default) or plain sac")
    parser.add_argument("--bc-weight", type=float, default=1.0, help="weight of the clone term")
    parser.add_argument("--q-weight", type=float, default=2.5, help="TD3+BC lambda numerator")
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
    from dacsac_trainer.train import evaluate_learner, make_env

    torch.set_num_threads(max(1, args.threads))
    cfg = load_config(args.config)
    if args.seed is not None:
        cfg = cfg.with_overrides({"seed": args.seed})
    if cfg.action_mode != "continuous" or cfg.algo != "sac":
        print("train-offline: needs a continuous SAC config", file=sys.stderr)
        return 2
    env = make_env(cfg, args.eval_world, None, cfg.seed)
    learner = Learner.from_env(env, cfg)
    learner.agent = OfflineSAC(cfg, learner.actor_config, learner.gen)
    learner.agent.bc_weight = args.bc_weight if args.algo == "sac-bc" else 0.0
    learner.agent.q_weight = args.q_weight
    out: Path = args.out
    log = RunLog(out, tensorboard=not args.no_tensorboard, csv_logs=["offline.csv"])
    log.start(None)
    log.write_json(
        "config.json",
        {
            **cfg.to_dict(),
            "offline": {
                "algo": args.algo,
                "bc_weight": args.bc_weight,
                "q_weight": args.q_weight,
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
    use_mask = args.algo == "sac-bc"
    while done < args.updates:
        n = min(block, args.updates - done)
        sums: dict[str, float] = {}
        tb = time.perf_counter()
        for _ in range(n):
            for k, v in offline_update(learner, use_mask).items():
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
                save_checkpoint(
                    learner,
                    out / "best.pt",
                    include_buffers=False,
                    extra={"episode": 0, "offline_updates": done, **ev},
                )
            if log.tb is not None:
                log.tb.add_scalar("eval/success_rate", ev["success_rate"], done)
        if log.tb is not None:
            for k, v in row.items():
                if k in sums:
                    log.tb.add_scalar(f"offline/{k}", v, done)
        log.append_csv("offline.csv", OFFLINE_FIELDS, row)
        print("train-offline: " + json.dumps(row), file=sys.stderr, flush=True)
    save_checkpoint(
        learner,
        out / "checkpoint.pt",
        include_buffers=True,
        extra={"episode": 0, "best_success": best, "offline_updates": done, "rewards": [], "successes": []},
    )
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
