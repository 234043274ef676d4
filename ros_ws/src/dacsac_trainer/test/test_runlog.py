"""RunLog without ROS: the run files, the same for dacsac train and trainer_node, and resume."""

from __future__ import annotations

import csv
import json
import math

from dacsac_trainer.runlog import CSV_FIELDS, RunLog, smooth, truncate_csv


def _episode(log: RunLog, n: int, success: bool, losses=None) -> dict:
    return log.log_episode(episode=n, world="env1", steps=10 + n, reward=n * 1.23456789, outcome="arrived"
                           if success else "collision", success=success, n_updates=5, version=n,
                           losses=losses or {}, update_s=0.123456, wall_s=1.0)


def _rows(path) -> list[dict]:
    return list(csv.DictReader(path.open()))


def test_progress_csv_summary_and_history(tmp_path) -> None:
    log = RunLog(tmp_path, tensorboard=False, csv_logs=["episodes.csv"])
    assert log.start(None) == 0
    row = _episode(log, 1, True, {"alpha": 0.2, "critic_loss": 1.5, "q_mean": 3.0, "actor_loss": 0.1})
    _episode(log, 2, False)
    log.append_csv("episodes.csv", ["episode", "ns"], {"episode": 1, "ns": "sim0", "extra": "left out"})
    assert row["reward"] == 1.2346 and row["success"] == 1 and row["update_s"] == 0.1235
    rows = _rows(tmp_path / "progress.csv")
    assert list(rows[0]) == CSV_FIELDS and [r["episode"] for r in rows] == ["1", "2"]
    assert rows[0]["alpha"] == "0.2" and rows[1]["alpha"] == "nan"
    assert _rows(tmp_path / "episodes.csv") == [{"episode": "1", "ns": "sim0"}]
    assert log.success_rate(1) == 0.0 and log.success_rate(50) == 0.5
    assert math.isclose(log.mean_reward(2), (1.23456789 + 2.46913578) / 2)
    summary = log.write_summary(best_eval_success=0.25, total_updates=10, total_steps=23, version=2,
                                wall_s=3.5)
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    assert summary["episodes"] == 2 and summary["success_rate_last_50"] == 0.5
    assert set(summary) == {"episodes", "success_rate_last_50", "mean_reward_last_50", "best_eval_success",
                            "total_updates", "total_steps", "version", "wall_s"}
    # a snapshot describes the episodes it was taken at, not later ones
    snap = log.history()
    _episode(log, 3, True)
    assert log.write_summary(best_eval_success=0, total_updates=0, total_steps=0, version=0, wall_s=0,
                             history=snap)["episodes"] == 2
    assert log.plot("t", snap).is_file()


def test_a_fresh_run_deletes_old_logs_and_a_resumed_one_keeps_rows_up_to_its_checkpoint(tmp_path) -> None:
    log = RunLog(tmp_path, tensorboard=False, csv_logs=["episodes.csv"])
    log.start(None)
    for n in range(1, 6):
        _episode(log, n, n % 2 == 0)
        log.append_csv("episodes.csv", ["episode"], {"episode": n})
    extra = {"episode": 3, **{k: v[:3] for k, v in log.history().items()}}
    resumed = RunLog(tmp_path, tensorboard=False, csv_logs=["episodes.csv"])
    assert resumed.start(extra) == 3
    assert [r["episode"] for r in _rows(tmp_path / "progress.csv")] == ["1", "2", "3"]
    assert [r["episode"] for r in _rows(tmp_path / "episodes.csv")] == ["1", "2", "3"]
    assert resumed.successes == [False, True, False] and len(resumed.rewards) == 3
    _episode(resumed, 4, True)
    assert [r["episode"] for r in _rows(tmp_path / "progress.csv")] == ["1", "2", "3", "4"]
    fresh = RunLog(tmp_path, tensorboard=False, csv_logs=["episodes.csv"])
    fresh.start(None)
    assert not (tmp_path / "progress.csv").exists() and not (tmp_path / "episodes.csv").exists()
    assert fresh.rewards == []


def test_tensorboard_scalars(tmp_path) -> None:
    log = RunLog(tmp_path, tensorboard=True)
    assert log.tb_error is None
    log.start(None)
    _episode(log, 1, True, {"critic_loss": 2.0})
    log.log_evaluation(1, 1.0, 12.0)
    log.close()
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tmp_path / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"episode/reward", "episode/success_rate_50", "episode/steps", "update/critic_loss",
            "eval/success_rate", "eval/mean_reward"} <= tags
    assert acc.Scalars("episode/success_rate_50")[0].value == 1.0


def test_truncate_and_smooth(tmp_path) -> None:
    path = tmp_path / "x.csv"
    path.write_text("episode,a\n1,x\n2,y\n\nbad,z\n3,w\n")
    truncate_csv(path, 2)
    assert path.read_text().splitlines() == ["episode,a", "1,x", "2,y"]
    truncate_csv(tmp_path / "missing.csv", 2)  # nothing to do
    assert list(smooth([1.0, 3.0, 5.0], 2)) == [1.0, 2.0, 4.0]
