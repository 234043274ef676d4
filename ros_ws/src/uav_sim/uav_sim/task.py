"""The DAC-SAC task: outcome classification and reward (paper Sec. III.G, Table I, eqs. 6-8).

Pure functions on plain numbers or NumPy arrays (element-wise), so the single and the vectorized
environment share them. Distances in metres, angles in radians.

Reward of one control step (eq. 8, R = R_X + R_D, with R_D summed over steps as in eq. 7)::

    r = R_X(outcome) + (-distance_weight * D + heading_weight * cos(yaw_err)) + progress_weight * progress

where D is the Euclidean distance (m) from the drone to the goal (the safety-zone centre at the start
altitude) after the step, yaw_err the heading relative to the goal direction, progress the decrease
of D during the step (m, about v * dt * cos(yaw_err)) and R_X the conditional reward of Table I
(0 while running). The step term is also paid on the terminal step.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


class Outcome(enum.StrEnum):
    """How a step left the episode. The values are the strings published in `info["outcome"]`."""

    RUNNING = "running"
    COLLISION = "collision"
    ARRIVED = "arrived"
    HEIGHT_OVERRUN = "height_overrun"
    MAX_STEPS = "max_steps"

    def __str__(self) -> str:
        return self.value


OUTCOMES: tuple[Outcome, ...] = tuple(Outcome)
_CODE = {o: i for i, o in enumerate(OUTCOMES)}


@dataclass(frozen=True)
class RewardConfig:
    """Reward constants. Defaults are the paper's Table I and eq. 7 (progress_weight = 0)."""

    collision: float = -30.0
    arrival: float = 200.0
    height_overrun: float = -20.0
    max_steps: float = -20.0
    distance_weight: float = 0.01
    heading_weight: float = 1.0
    progress_weight: float = 0.0

    def terminal(self, outcome: Outcome | str) -> float:
        """Conditional reward R_X of eq. 6 for an outcome (0 for running)."""
        o = Outcome(outcome)
        return {
            Outcome.RUNNING: 0.0,
            Outcome.COLLISION: self.collision,
            Outcome.ARRIVED: self.arrival,
            Outcome.HEIGHT_OVERRUN: self.height_overrun,
            Outcome.MAX_STEPS: self.max_steps,
        }[o]


def wrap_angle(a: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap angles (rad) to [-pi, pi)."""
    out = (np.asarray(a, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi
    return float(out) if out.ndim == 0 else out


def heading_error(x: ArrayLike, y: ArrayLike, yaw: ArrayLike, goal_xy: tuple[float, float]) -> ArrayLike:
    """Heading error (rad, [-pi, pi)): goal bearing minus yaw; positive means the goal is to the left."""
    bearing = np.arctan2(
        goal_xy[1] - np.asarray(y, dtype=np.float64), goal_xy[0] - np.asarray(x, dtype=np.float64)
    )
    return wrap_angle(bearing - np.asarray(yaw, dtype=np.float64))


def step_reward(
    distance: ArrayLike, yaw_err: ArrayLike, progress: ArrayLike = 0.0, cfg: RewardConfig = RewardConfig()
) -> ArrayLike:
    """Per-step flight-distance reward of eq. 7 (one summand) plus the optional progress term."""
    d = np.asarray(distance, dtype=np.float64)
    r = (
        -cfg.distance_weight * d
        + cfg.heading_weight * np.cos(yaw_err)
        + cfg.progress_weight * np.asarray(progress)
    )
    return float(r) if np.ndim(r) == 0 else r


def classify(
    collided: ArrayLike, arrived: ArrayLike, height_overrun: ArrayLike, step: ArrayLike, max_steps: int
) -> NDArray[np.int64]:
    """Outcome codes (indices into OUTCOMES). Priority: collision > arrival > height overrun > max steps.

    `step` is the number of steps taken including this one; max steps is reached when step >= max_steps.
    """
    c = np.asarray(collided, dtype=bool)
    a = np.asarray(arrived, dtype=bool)
    h = np.asarray(height_overrun, dtype=bool)
    m = np.asarray(step) >= max_steps
    code = np.full(np.broadcast(c, a, h, m).shape, _CODE[Outcome.RUNNING], dtype=np.int64)
    code = np.where(m, _CODE[Outcome.MAX_STEPS], code)
    code = np.where(h, _CODE[Outcome.HEIGHT_OVERRUN], code)
    code = np.where(a, _CODE[Outcome.ARRIVED], code)
    return np.where(c, _CODE[Outcome.COLLISION], code)


def classify_one(collided: bool, arrived: bool, height_overrun: bool, step: int, max_steps: int) -> Outcome:
    """Scalar form of classify()."""
    return OUTCOMES[int(classify(collided, arrived, height_overrun, step, max_steps))]


def terminal_rewards(codes: ArrayLike, cfg: RewardConfig = RewardConfig()) -> NDArray[np.float64]:
    """R_X for an array of outcome codes."""
    table = np.array([cfg.terminal(o) for o in OUTCOMES])
    return table[np.asarray(codes, dtype=np.int64)]


def total_reward(
    outcome: Outcome | str,
    distance: float,
    yaw_err: float,
    progress: float = 0.0,
    cfg: RewardConfig = RewardConfig(),
) -> float:
    """Reward of one step (eq. 8): R_X(outcome) + the eq. 7 step term (+ progress term)."""
    return cfg.terminal(outcome) + float(step_reward(distance, yaw_err, progress, cfg))
