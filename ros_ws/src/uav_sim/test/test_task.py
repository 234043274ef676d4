"""Reward and termination of the paper's task (Table I, eqs. 6-8), checked numerically."""

import math

import numpy as np
import pytest
from uav_sim.task import (
    OUTCOMES,
    Outcome,
    RewardConfig,
    classify,
    classify_one,
    heading_error,
    step_reward,
    terminal_rewards,
    total_reward,
)


def test_table_one_defaults():
    cfg = RewardConfig()
    assert cfg.terminal(Outcome.COLLISION) == -30.0
    assert cfg.terminal(Outcome.ARRIVED) == 200.0
    assert cfg.terminal(Outcome.HEIGHT_OVERRUN) == -20.0
    assert cfg.terminal(Outcome.MAX_STEPS) == -20.0
    assert cfg.terminal(Outcome.RUNNING) == 0.0
    assert cfg.progress_weight == 0.0


def test_outcome_strings():
    assert [o.value for o in OUTCOMES] == ["running", "collision", "arrived", "height_overrun", "max_steps"]
    assert Outcome("collision") is Outcome.COLLISION
    assert Outcome.ARRIVED == "arrived"


@pytest.mark.parametrize(
    ("distance", "yaw_err", "expected"),
    [
        (52.5, 0.0, -0.525 + 1.0),
        (10.0, math.pi / 3, -0.1 + 0.5),
        (0.0, math.pi, -1.0),
        (30.0, -math.pi / 2, -0.3),
    ],
)
def test_step_reward_formula(distance, yaw_err, expected):
    assert step_reward(distance, yaw_err) == pytest.approx(expected, abs=1e-12)


def test_progress_term_is_optional():
    cfg = RewardConfig(progress_weight=2.0)
    assert step_reward(10.0, 0.0, 0.4, cfg) == pytest.approx(-0.1 + 1.0 + 0.8)
    assert step_reward(10.0, 0.0, 0.4) == pytest.approx(0.9)


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        ((False, False, False, 5), Outcome.RUNNING),
        ((True, False, False, 5), Outcome.COLLISION),
        ((False, True, False, 5), Outcome.ARRIVED),
        ((False, False, True, 5), Outcome.HEIGHT_OVERRUN),
        ((False, False, False, 400), Outcome.MAX_STEPS),
        ((True, True, True, 400), Outcome.COLLISION),
        ((False, True, True, 400), Outcome.ARRIVED),
        ((False, False, True, 400), Outcome.HEIGHT_OVERRUN),
    ],
)
def test_each_terminal_case_and_priority(flags, expected):
    assert classify_one(*flags, max_steps=400) is expected


def test_total_reward_adds_terminal_and_step_terms():
    assert total_reward("collision", 20.0, 0.0) == pytest.approx(-30.0 - 0.2 + 1.0)
    assert total_reward("arrived", 0.5, 0.0) == pytest.approx(200.0 - 0.005 + 1.0)
    assert total_reward("height_overrun", 40.0, math.pi / 2) == pytest.approx(-20.0 - 0.4)
    assert total_reward("max_steps", 1.0, math.pi) == pytest.approx(-20.0 - 0.01 - 1.0)
    codes = classify([True, False], [False, True], [False, False], [3, 3], 400)
    np.testing.assert_allclose(terminal_rewards(codes), [-30.0, 200.0])


def test_heading_error_sign_and_wrap():
    assert heading_error(0.0, 0.0, 0.0, (10.0, 0.0)) == pytest.approx(0.0)
    assert heading_error(0.0, 0.0, 0.0, (0.0, 10.0)) == pytest.approx(math.pi / 2)  # goal on the left
    assert heading_error(0.0, 0.0, math.pi / 2, (10.0, 0.0)) == pytest.approx(-math.pi / 2)
    e = heading_error(0.0, 0.0, 3.0, (10.0, 0.0))
    assert -math.pi <= e < math.pi and e == pytest.approx(-3.0)
