"""dacsac ros-train-seeds: the per-seed table, its aggregate and the evaluation curves."""

import argparse
import json

from dacsac_trainer.launcher import seeds
from dacsac_trainer.train import EVAL_FIELDS


def _fake_run(out, seed, success, wall_s, evals):
    run = out / f"seed{seed}"
    run.mkdir(parents=True)
    (run / "seed_run.json").write_text(json.dumps({"seed": seed, "returncode": 0, "process_wall_s": wall_s}))
    (run / "report.json").write_text(json.dumps({"wall_s": wall_s - 60, "evaluation_best": {
        "checkpoint": str(run / "best.pt"), "rounds": 100, "success_rate": success,
        "outcomes": {"arrived": round(success * 100)}}}))
    (run / "trainer_summary.json").write_text(json.dumps({"episodes": 150, "stop_reason": "passed"}))
    lines = [",".join(EVAL_FIELDS)]
    for ep, rate, rounds, rejected, passed in evals:
        lines.append(f"{ep},{rate},0.0,{rounds},{rejected},{passed},1.0")
    (run / "eval.csv").write_text("\n".join(lines) + "\n")


def test_table_over_seeds_names_the_worst_and_the_slow(tmp_path):
    _fake_run(tmp_path, 0, 0.98, 540.0, [(10, 0.0, 3, True, False), (20, 1.0, 50, False, True)])
    _fake_run(tmp_path, 1, 0.90, 500.0, [(10, 0.5, 6, True, False), (20, 0.96, 50, False, True)])
    _fake_run(tmp_path, 2, 0.99, 660.0, [(10, 0.96, 50, False, True)])
    parser = argparse.ArgumentParser()
    seeds.add_arguments(parser)
    args = parser.parse_args(["--seeds", "0,1,2", "--out", str(tmp_path), "--summarize"])
    assert seeds.main(args) == 1  # seed 1 is below 0.95 and seed 2 took 11 minutes
    agg = json.loads((tmp_path / "seeds.json").read_text())
    assert agg["success_worst"] == 0.90 and abs(agg["success_mean"] - (0.98 + 0.90 + 0.99) / 3) < 1e-9
    assert [r["ok"] for r in agg["runs"]] == [True, False, False]
    assert [r["first_pass_episode"] for r in agg["runs"]] == [20, 20, 10]
    assert agg["wall_worst_s"] == 660.0 and not agg["all_ok"]
    table = (tmp_path / "seeds.md").read_text()
    assert "| 1 | 0.90 | best.pt | 150 | 20 |" in table and "worst seed 0.90" in table
    assert (tmp_path / "eval_curves.png").stat().st_size > 1000


def test_bad_seed_list_is_a_clear_error(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    seeds.add_arguments(parser)
    assert seeds.main(parser.parse_args(["--seeds", "0,x", "--out", str(tmp_path)])) == 2
    assert "comma list of integers" in capsys.readouterr().err
