"""dacsac study: runs each arm through dacsac train and dacsac eval and tabulates them over seeds."""

import argparse
import json

import yaml
from dacsac_trainer import study
from toy_env import small_overrides


def _parse(argv):
    parser = argparse.ArgumentParser()
    study.add_arguments(parser)
    return parser.parse_args(argv)


def test_study_trains_evaluates_and_tabulates_two_arms(tmp_path):
    cfg = tmp_path / "small.yaml"
    over = small_overrides()
    over["env"] = {"max_steps": 20}
    over["eval"] = {"every_episodes": 0}
    cfg.write_text(yaml.safe_dump(over))
    out = tmp_path / "study"
    args = _parse(["--arms", "dac-sac,ebp", "--worlds", "env2:45231", "--seeds", "1", "--episodes", "2",
                   "--eval-rounds", "2", "--config", str(cfg), "--out", str(out), "--jobs", "2"])
    assert study.main(args) == 0
    table = json.loads((out / "study.json").read_text())
    rows = table["worlds"]["env2-45231"]
    assert set(rows) == {"dac-sac", "ebp"} and all(r["runs"] == 1 for r in rows.values())
    for arm in ("dac-sac", "ebp"):
        run = out / "env2-45231" / arm / "seed0"
        report = json.loads((run / "eval" / "results.json").read_text())
        assert report["results"][0]["blocks"][0]["rounds"] == 2
        assert report["results"][0]["order"] == "45231" or "45231" in json.dumps(report["results"][0])
        used = json.loads((run / "config.json").read_text())
        assert used["buffer"]["mode"] == ("single" if arm == "ebp" else "dual")
        assert 0.0 <= rows[arm]["success"]["mean"] <= 1.0 and rows[arm]["peak_reward"]["mean"] is not None
    # the paper's comparisons: dac-sac's reward above the arm's, episode by episode, and the reward slope
    import csv

    import numpy as np

    rewards = {arm: [float(r["reward"]) for r in csv.DictReader(
        (out / "env2-45231" / arm / "seed0" / "progress.csv").open())] for arm in ("dac-sac", "ebp")}
    n = min(len(v) for v in rewards.values())
    above = float(np.mean(np.array(rewards["dac-sac"][:n]) > np.array(rewards["ebp"][:n])))
    assert rows["ebp"]["reference_above"] == above and rows["dac-sac"]["reference_above"] is None
    slope = np.polyfit(np.arange(len(rewards["ebp"])), rewards["ebp"], 1)[0]
    assert np.isclose(rows["ebp"]["reward_slope"]["mean"], slope)
    assert (out / "reward_curves_env2-45231.png").stat().st_size > 1000
    assert "| ebp | 1 |" in (out / "study.md").read_text()
    # a second call keeps finished runs and only rebuilds the table
    assert study.main(args) == 0


def test_study_refuses_unknown_arms(tmp_path, capsys):
    assert study.main(_parse(["--arms", "dac-sac,ppo", "--out", str(tmp_path)])) == 2
    assert "ppo" in capsys.readouterr().err


def test_share_above_compares_seed_means_episode_by_episode():
    ours = [[1.0, 5.0, 0.0, 9.0], [3.0, 5.0, 0.0, 9.0]]  # seed mean 2, 5, 0, 9
    theirs = [[1.0, 6.0, -1.0]]  # the shortest run sets the length: 3 episodes
    assert study.share_above(ours, theirs) == 2 / 3
    assert study.share_above(ours, []) is None and study.share_above([], theirs) is None
