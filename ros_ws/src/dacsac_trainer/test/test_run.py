"""TrainingRun, the orchestrator that dacsac train and trainer_node share: budgets and their reasons,
the latched held stop, checkpoint timing and contents, and a resume that continues the counts."""

from __future__ import annotations

import time
from pathlib import Path

from dacsac_trainer.checkpoint import load_learner
from dacsac_trainer.config import TrainConfig
from dacsac_trainer.learner import Learner
from dacsac_trainer.run import RunSettings, TrainingRun, eval_seed
from toy_env import small_overrides


def _run(tmp_path: Path, **settings) -> TrainingRun:
    cfg = TrainConfig().with_overrides({**small_overrides(), "eval": {"stop_after_passes": 2}})
    learner = Learner(cfg, seed=0)
    return TrainingRun(learner, RunSettings(tmp_path, **{"budget": 4, "tensorboard": False, **settings}))


def _count(run: TrainingRun, n: int = 1) -> None:
    for _ in range(n):
        run.episode_done(None, steps=10, reward=1.0, outcome="collision", success=False, world="env1",
                         wall_s=0.1)


def test_episode_budget_counts_episodes_in_flight(tmp_path: Path) -> None:
    run = _run(tmp_path)
    _count(run, 3)
    assert not run.out_of_budget() and run.out_of_budget(in_flight=1)
    assert run.stop_reason == "episode budget 4 reached"
    assert run.transitions == 30 and run.episodes_done == 3


def test_time_budget_counts_from_go(tmp_path: Path) -> None:
    run = _run(tmp_path, time_budget_s=0.05)
    time.sleep(0.1)
    assert not run.out_of_budget()  # not started yet (an operator's start holds it)
    run.go()
    time.sleep(0.1)
    assert run.out_of_budget() and run.stop_reason == "time budget 0 s reached"


def test_passes_in_a_row_latch_the_stop(tmp_path: Path) -> None:
    run = _run(tmp_path, budget=100)
    passed = {"success_rate": 1.0, "mean_reward": 1.0, "rounds": 10, "passed": True, "episode": 1}
    run.record_evaluation(passed)
    assert not run.out_of_budget()
    said = run.record_evaluation({**passed, "episode": 2, "best": True, "score": 1.0})
    assert isinstance(said, list) and run.best_score == 1.0
    assert run.out_of_budget() and run.stop_reason.startswith("2 evaluations in a row passed (>= ")
    run.record_evaluation({**passed, "passed": False, "episode": 3})
    assert run.out_of_budget(), "a later failing evaluation does not undo the stop"
    assert (tmp_path / "eval.csv").read_text().count("\n") == 4  # header + 3


def test_checkpoints_carry_the_run_and_a_resume_continues(tmp_path: Path) -> None:
    run = _run(tmp_path, budget=6, checkpoint_every=2, checkpoint_name="checkpoint.pt")
    _count(run)
    assert not run.checkpoint_due()
    _count(run)
    assert run.checkpoint_due()
    run.offline_updates = 7
    path = run.write_checkpoint(run.checkpoint_state())
    assert path == tmp_path / "checkpoint.pt" and (tmp_path / "summary.json").is_file()
    learner, extra = load_learner(path)
    assert extra["episode"] == 2 and extra["transitions"] == 20 and extra["offline_updates"] == 7
    assert extra["successes"] == [False, False] and extra["held_passes"] == 0
    again = TrainingRun(learner, RunSettings(tmp_path, budget=6, tensorboard=False), extra)
    assert again.episodes_done == 2 and again.transitions == 20 and again.offline_updates == 7
    _count(again, 4)
    assert again.out_of_budget() and not again.checkpoint_due()  # the last one is the driver's to write


def test_evaluation_seeds_are_blocks_of_their_own() -> None:
    assert eval_seed(1) == 10_000_000 and eval_seed(0) == 9_999_000 and eval_seed(3) - eval_seed(2) == 1000
