"""Offline -> online fine-tuning without ROS: the clone weight schedule, the critic warm-up, the success
mask, and `dacsac train --resume` on an offline checkpoint (pools kept, seed and eval applied)."""

from __future__ import annotations

import argparse
import csv
import json

import numpy as np
import pytest
import torch
import yaml
from dacsac_trainer import rollout, train
from dacsac_trainer.bags.offline import offline_update, save_offline_checkpoint
from dacsac_trainer.checkpoint import read_checkpoint
from dacsac_trainer.config import ConfigError, TrainConfig
from dacsac_trainer.learner import Learner, finetune_agent
from dacsac_trainer.sac_bc import OfflineSAC, bc_weight_at
from toy_env import ToyCorridor, small_overrides


def _filled(cfg: TrainConfig, env, episodes: int = 6) -> Learner:
    """A learner whose pools hold ``episodes`` random episodes (no update run), agent = OfflineSAC."""
    learner = Learner.from_env(env, cfg)
    learner.agent = OfflineSAC(cfg, learner.actor_config, learner.gen)
    ratio = cfg.learning.update_ratio
    cfg.learning.update_ratio = 0.0
    rng = np.random.default_rng(1)
    for i in range(episodes):
        res = rollout.run_episode(env, lambda o: rng.uniform(env.action_space.low, env.action_space.high)
                                .astype(np.float32), seed=i)
        # alternate the pools so that both hold data
        learner.observe_episode(res.transitions, i % 2 == 0)
    cfg.learning.update_ratio = ratio
    return learner


def test_bc_weight_goes_linearly_to_its_final_value_over_the_decay_updates() -> None:
    assert [bc_weight_at(2.0, 4, u) for u in range(6)] == [2.0, 1.5, 1.0, 0.5, 0.0, 0.0]
    assert [bc_weight_at(1.0, 4, u, 0.5) for u in range(6)] == [1.0, 0.875, 0.75, 0.625, 0.5, 0.5]
    assert bc_weight_at(1.0, 0, 0) == 0.0  # no decay, final 0: gone at the first online update
    assert bc_weight_at(1.0, 0, 0, 0.3) == 0.3
    assert bc_weight_at(1.0, 1000, 250) == pytest.approx(0.75)


def test_config_keeps_the_offline_keys_and_rejects_bad_ones() -> None:
    o = TrainConfig().offline
    assert (o.bc_weight, o.q_weight, o.bc_decay_updates, o.bc_final_weight, o.critic_warmup_updates) == (
        1.0, 2.5, 5000, 0.5, 500)
    for bad in ({"bc_decay_updates": -1}, {"bc_final_weight": -0.1}, {"q_weight": 0.0}):
        with pytest.raises(ConfigError):
            TrainConfig().with_overrides({"offline": bad})


def test_finetune_agent_warms_the_critic_up_then_decays_the_clone_term(small_config) -> None:
    cfg = small_config.with_overrides(
        {"offline": {"bc_decay_updates": 4, "bc_final_weight": 0.0, "critic_warmup_updates": 2}}
    )
    learner = _filled(cfg, ToyCorridor())
    batch = learner.sample_batch()
    k = learner.pool.split(cfg.sac.batch_size)["success"]
    assert 0 < k < cfg.sac.batch_size
    assert batch["bc_mask"].tolist() == [1.0] * k + [0.0] * (cfg.sac.batch_size - k)
    for _ in range(3):  # the offline phase: constant weight
        assert offline_update(learner)["bc_weight"] == 1.0
    done = learner.agent.updates
    agent = finetune_agent(learner, done)
    assert learner.agent is agent and agent.online_from == done
    weights, actor_moved = [], []
    for _ in range(6):
        before = [p.detach().clone() for p in agent.actor.head_params()]
        stats = learner.agent.update(learner.sample_batch())
        weights.append(stats["bc_weight"])
        actor_moved.append(
            any(not torch.equal(a, b) for a, b in zip(before, agent.actor.head_params(), strict=True))
        )
    assert weights == [1.0, 0.75, 0.5, 0.25, 0.0, 0.0]
    assert actor_moved == [False, False, True, True, True, True]  # the first 2 online updates: critic only


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    args = parser.parse_args(argv)
    args.quiet = True
    return args


def test_train_resume_of_an_offline_checkpoint_keeps_its_pools_and_fine_tunes(tmp_path) -> None:
    over = small_overrides()
    over["env"] = {"max_steps": 30}
    cfg = TrainConfig().with_overrides(over)
    env = rollout.make_env(cfg, "env1", None, 0)
    learner = _filled(cfg, env)
    for _ in range(5):
        offline_update(learner)
    offline_sizes = learner.pool.sizes()
    ck = save_offline_checkpoint(learner, tmp_path / "offline" / "best.pt", 5, {"success_rate": 1.0})
    assert read_checkpoint(ck)["learner"]["buffers"] is not None  # best.pt carries the pools
    ycfg = tmp_path / "ft.yaml"
    ycfg.write_text(yaml.safe_dump({"eval": {"every_episodes": 1, "episodes": 1},
                                    "offline": {"bc_decay_updates": 7}, "sac": {"batch_size": 4}}))
    out = tmp_path / "ft"
    args = _parse(["--resume", str(ck), "--world", "env1", "--episodes", "2", "--seed", "5",
                   "--config", str(ycfg), "--out", str(out), "--no-tensorboard"])
    assert train.main(args) == 0
    rows = list(csv.DictReader((out / "eval.csv").open()))
    assert [int(r["episode"]) for r in rows] == [0, 1, 2]  # evaluated before the first online episode
    used = json.loads((out / "config.json").read_text())
    assert used["seed"] == 5 and used["eval"]["every_episodes"] == 1
    assert used["offline"]["bc_decay_updates"] == 7
    assert used["sac"]["batch_size"] == cfg.sac.batch_size  # other sections stay the checkpoint's
    last = read_checkpoint(out / "last.pt")
    assert last["extra"]["offline_updates"] == 5  # a resume of last.pt continues the schedule
    steps = sum(int(r["steps"]) for r in csv.DictReader((out / "progress.csv").open()))
    sizes = {k: p["size"] for k, p in last["learner"]["buffers"]["pools"].items()}
    assert sum(sizes.values()) == sum(offline_sizes.values()) + steps  # offline data still in the pools
    assert all(sizes[k] >= offline_sizes[k] for k in offline_sizes)
