"""Training episodes flown side by side (vector_collect, ``dacsac train --drones N``)."""

from __future__ import annotations

import argparse
import csv
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from dacsac_trainer import train
from dacsac_trainer.config import TrainConfig
from dacsac_trainer.learner import Learner
from dacsac_trainer.rollout import make_env, run_episode
from dacsac_trainer.vector_collect import fly_round, make_vector_env
from toy_env import small_overrides


def _config(**learning) -> TrainConfig:
    over = small_overrides()
    over["learning"].update(learning)
    over["env"] = {"max_steps": 30, "image_width": 32, "image_height": 32}
    return TrainConfig().with_overrides(over)


def _small_yaml(tmp_path, **learning) -> Path:
    """small_overrides() with 30-step episodes as a YAML file, for the command-line tests."""
    over = small_overrides()
    over["learning"].update(learning)
    over["env"] = {"max_steps": 30}
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(over))
    return path


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return all(np.array_equal(a[k], b[k]) for k in a)
    return np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
def test_a_round_of_one_is_the_one_drone_episode(mode: str) -> None:
    """Same seed, same learner state: the vector round of one drone flies exactly run_episode's episode
    (the vector env's contract, and act_batch draws what act draws)."""
    cfg = _config().with_overrides({"action_mode": mode})
    env = make_env(cfg, "env1", None, 0)
    one, two = Learner.from_env(env, cfg, seed=3), Learner.from_env(env, cfg, seed=3)
    ref = run_episode(env, lambda o: one.act(o), seed=11)
    got = fly_round(make_vector_env(cfg, 1, "env1", None), two, [11])[0]
    assert got.outcome == ref.outcome and got.reward == pytest.approx(ref.reward, abs=1e-9)
    assert len(got.transitions) == len(ref.transitions)
    for g, r in zip(got.transitions, ref.transitions, strict=True):
        assert _same(g.obs, r.obs) and _same(g.next_obs, r.next_obs) and _same(g.action, r.action)
        assert (g.reward, g.terminated, g.truncated) == (r.reward, r.terminated, r.truncated)


def test_a_round_keeps_each_drones_first_episode_whole_and_learns_nothing() -> None:
    cfg = _config(warmup_steps=50)
    env = make_env(cfg, "env1", None, 0)
    learner = Learner.from_env(env, cfg, seed=0)
    seeds = [5, 6, 7, 8, 9]
    results = fly_round(make_vector_env(cfg, len(seeds), "env1", None), learner, seeds)
    assert learner.version == 0 and learner.total_updates == 0  # delayed learning: the round only flies
    for res, seed in zip(results, seeds, strict=True):
        ts = res.transitions
        assert ts and [t.step for t in ts] == list(range(len(ts)))
        assert all(not (t.terminated or t.truncated) for t in ts[:-1])
        assert ts[-1].terminated or ts[-1].truncated
        for a, b in itertools.pairwise(ts):  # consecutive: s' of one step is s of the next
            assert _same(a.next_obs, b.obs)
        assert res.reward == pytest.approx(sum(t.reward for t in ts))
        actions = iter([t.action for t in ts])
        alone = run_episode(make_env(cfg, "env1", None, 0), lambda _o, it=actions: next(it),
                            seed=seed)  # the same actions one by one: the same flight
        assert alone.outcome == res.outcome and len(alone.transitions) == len(ts)


def test_act_batch_is_uniform_during_warm_up_and_the_network_after() -> None:
    cfg = _config(warmup_steps=100)
    env = make_env(cfg, "env1", None, 0)
    learner = Learner.from_env(env, cfg, seed=0)
    obs, _ = make_vector_env(cfg, 6, "env1", None).reset(seed=0)
    random = learner.act_batch(obs, pending_steps=0)
    assert random.shape == (6, 2) and len({tuple(r) for r in random}) == 6
    net = learner.act_batch(obs, pending_steps=100, deterministic=False)  # warm-up flown: sampled actor
    det = learner.act_batch(obs, pending_steps=100, deterministic=True)
    for i in range(6):
        row = {"depth": obs["depth"][i], "state": obs["state"][i]}
        assert det[i] == pytest.approx(learner.act(row, deterministic=True), abs=1e-5)
    low, high = np.array(learner.actor_config.action_low), np.array(learner.actor_config.action_high)
    assert ((net >= low - 1e-6) & (net <= high + 1e-6)).all()


def test_train_with_drones_takes_worlds_by_round_and_refuses_zero(tmp_path) -> None:
    path = _small_yaml(tmp_path)
    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    out = tmp_path / "run"
    args = parser.parse_args(["--world", "env1,random", "--episodes", "10", "--drones", "4",
                              "--config", str(path), "--out", str(out), "--quiet", "--no-tensorboard"])
    assert train.main(args) == 0
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert [int(r["episode"]) for r in rows] == list(range(1, 11))
    worlds = [r["world"] for r in rows]
    assert worlds[:4] == ["env1"] * 4 and len(set(worlds[4:8])) == 1 and worlds[4].startswith("random:")
    assert worlds[8:] == ["env1"] * 2  # the last, short round
    summary = json.loads((out / "summary.json").read_text())
    assert summary["total_steps"] == sum(int(r["steps"]) for r in rows)  # every flown episode was learned
    args.drones = 0
    assert train.main(args) == 2


def test_bench_collect_times_both_loops_past_the_warm_up(tmp_path) -> None:
    from dacsac_trainer import bench_collect

    path = _small_yaml(tmp_path, warmup_steps=60)
    parser = argparse.ArgumentParser()
    bench_collect.add_arguments(parser)
    out = tmp_path / "bench.json"
    args = parser.parse_args(["--config", str(path), "--drones", "1", "3", "--fill", "1", "--episodes", "3",
                              "--json", str(out)])
    assert bench_collect.main(args) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["drones"] for r in rows] == [1, 3]
    for r in rows:
        assert r["episodes"] == 3 and r["steps"] > 0 and r["updates"] > 0
        assert r["collection_steps_per_s"] > 0 and r["updates_per_s"] > 0 and 0 < r["collection_share"] < 1
