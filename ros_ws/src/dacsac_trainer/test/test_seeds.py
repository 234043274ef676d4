"""dacsac ros-train-seeds: the per-seed table, its aggregate and the evaluation curves."""

import argparse
import json

from dacsac_trainer.launcher import seeds
from dacsac_trainer.runlog import EVAL_FIELDS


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


def test_held_is_judged_from_the_first_evaluation_at_target_on(tmp_path):
    """A run that trained on after reaching 0.95: held when every later evaluation stays >= 0.90. A
    cut-short evaluation never counts as reaching, and a run with nothing after its first good
    evaluation is not judged."""
    _fake_run(tmp_path, 0, 1.0, 600.0, [(10, 0.96, 5, True, False), (20, 0.98, 50, False, True),
                                         (30, 0.92, 50, False, False), (40, 1.0, 50, False, True)])
    _fake_run(tmp_path, 1, 0.99, 600.0, [(10, 0.96, 50, False, False), (20, 1.0, 50, False, True),
                                          (30, 0.38, 50, False, False), (40, 0.96, 50, False, False)])
    _fake_run(tmp_path, 2, 0.98, 300.0, [(10, 0.2, 4, True, False), (20, 0.98, 100, False, True)])
    parser = argparse.ArgumentParser()
    seeds.add_arguments(parser)
    seeds.main(parser.parse_args(["--seeds", "0,1,2", "--out", str(tmp_path), "--summarize"]))
    agg = json.loads((tmp_path / "seeds.json").read_text())
    rows = {r["seed"]: r for r in agg["runs"]}
    assert (rows[0]["reached_episode"], rows[0]["later_evaluations"], rows[0]["later_min"]) == (20, 2, 0.92)
    assert rows[0]["held"] is True
    assert (rows[1]["reached_episode"], rows[1]["later_min"], rows[1]["held"]) == (10, 0.38, False)
    assert (rows[2]["reached_episode"], rows[2]["later_evaluations"], rows[2]["held"]) == (20, 0, None)
    assert (agg["held_seeds"], agg["held_judged"], agg["later_min_worst"]) == (1, 2, 0.38)
    table = (tmp_path / "seeds.md").read_text()
    assert "| 20 | 2 (0.92) |" in table and "| 10 | 3 (0.38) |" in table
    assert "Held (every evaluation after the first >= 0.95 stays >= 0.90): 1 of 2 seeds" in table


def test_bad_seed_list_is_a_clear_error(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    seeds.add_arguments(parser)
    assert seeds.main(parser.parse_args(["--seeds", "0,x", "--out", str(tmp_path)])) == 2
    assert "comma list of integers" in capsys.readouterr().err
