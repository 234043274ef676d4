"""The train / eval / bench command modules end to end on small settings."""

import argparse
import csv
import json

import pytest
import yaml
from dacsac_trainer import bench_learner, evaluate, train
from dacsac_trainer.config import TrainConfig
from dacsac_trainer.learner import Learner
from toy_env import ToyCorridor, small_overrides


def _parse(module, argv):
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return parser.parse_args(argv)


@pytest.fixture
def small_yaml(tmp_path):
    over = small_overrides()
    over["eval"] = {"every_episodes": 2, "episodes": 2}
    over["env"] = {"max_steps": 40}
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(over))
    return path


def test_train_then_eval_write_their_outputs(tmp_path, small_yaml):
    pytest.importorskip("uav_sim.env")
    out = tmp_path / "run"
    args = _parse(
        train, ["--world", "env1", "--episodes", "4", "--config", str(small_yaml), "--out", str(out)]
    )
    args.quiet = True
    assert train.main(args) == 0
    assert any((out / "tb").iterdir())
    for name in ("progress.csv", "reward_curve.png", "last.pt", "best.pt", "summary.json"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4]
    ev_out = tmp_path / "eval"
    eargs = _parse(evaluate, [str(out / "last.pt"), "--rounds", "2", "3", "--out", str(ev_out)])
    assert evaluate.main(eargs) == 0
    report = json.loads((ev_out / "results.json").read_text())
    blocks = report["results"][0]["blocks"]
    assert [b["rounds"] for b in blocks] == [2, 3]
    assert all(sum(b["outcomes"].values()) == b["rounds"] for b in blocks)
    assert "success rate" in (ev_out / "results.md").read_text()


def test_fly_counts_outcomes_on_any_env():
    learner = Learner.from_env(ToyCorridor(), TrainConfig().with_overrides(small_overrides()))
    from dacsac_policy.policy import Policy

    policy = Policy.from_weights(learner.actor_weights()[1])
    res = evaluate.fly(policy, ToyCorridor(), 5, seed=0)
    assert res["rounds"] == 5 and sum(res["outcomes"].values()) == 5
    assert 0.0 <= res["success_rate"] <= 1.0


def test_missing_checkpoint_is_an_error_exit(tmp_path, capsys):
    args = _parse(evaluate, [str(tmp_path / "none.pt"), "--out", str(tmp_path / "e")])
    assert evaluate.main(args) == 1
    assert "does not exist" in capsys.readouterr().out


def test_bench_learner_reports_numbers(tmp_path, small_yaml):
    result = bench_learner.run(str(small_yaml), updates=3, acts=20, threads=1, image=32)
    assert result["updates_per_s"] > 0 and result["inference_ms_p99"] >= result["inference_ms_p50"] > 0
    assert result["batch_size"] == 32
