"""A tiny real gymnasium corridor for learner tests (no simulator needed).

The drone starts at x = 0 on the centre line with a heading error of 40-80 degrees either way and
must reach x >= length without leaving |y| < half_width. Observation follows the CorridorEnv
contract: {"depth": (1, 16, 16) metres, "state": (cos, sin) of the heading error}; action
[forward speed m/s in [0.5, 2], yaw rate rad/s in [-1.05, 1.05]]. Flying straight at the start
heading hits a wall, so success needs the heading state.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ToyCorridor(gym.Env):
    DISCRETE_TABLE = np.array([[2.0, 0.0], [1.25, 1.05], [1.25, -1.05]], np.float32)  # forward, left, right

    def __init__(
        self,
        length: float = 5.0,
        half_width: float = 1.5,
        dt: float = 0.5,
        max_steps: int = 30,
        discrete: bool = False,
    ) -> None:
        self.length, self.half_width, self.dt, self.max_steps = length, half_width, dt, max_steps
        self.box = spaces.Box(np.array([0.5, -1.05], np.float32), np.array([2.0, 1.05], np.float32))
        self.discrete = discrete
        self.action_space = spaces.Discrete(3) if discrete else self.box
        self.observation_space = spaces.Dict(
            {
                "depth": spaces.Box(0.0, 10.0, (1, 16, 16), np.float32),
                "state": spaces.Box(-1.0, 1.0, (2,), np.float32),
            }
        )
        self.max_range = 10.0

    def _obs(self) -> dict:
        err = math.atan2(-self.y, self.length + 1.0 - self.x) - self.yaw
        cols = np.linspace(-0.6, 0.6, 16)
        # distance along each column's ray to the nearest side wall
        ang = self.yaw + cols
        with np.errstate(divide="ignore"):
            d = np.where(
                np.sin(ang) > 0,
                (self.half_width - self.y) / np.sin(ang),
                (-self.half_width - self.y) / np.sin(ang),
            )
        d = np.clip(np.nan_to_num(d, nan=10.0, posinf=10.0), 0.1, 10.0).astype(np.float32)
        depth = np.broadcast_to(d, (1, 16, 16)).copy()
        return {"depth": depth, "state": np.array([math.cos(err), math.sin(err)], np.float32)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        side = self.np_random.choice([-1.0, 1.0])
        self.x, self.y = 0.0, 0.0
        self.yaw = side * math.radians(self.np_random.uniform(40.0, 80.0))
        self.steps = 0
        return self._obs(), {"outcome": "running"}

    def step(self, action):
        if self.discrete:
            action = self.DISCRETE_TABLE[int(action)]
        v, w = np.clip(action, self.box.low, self.box.high)
        self.yaw += float(w) * self.dt
        self.x += float(v) * math.cos(self.yaw) * self.dt
        self.y += float(v) * math.sin(self.yaw) * self.dt
        self.steps += 1
        reward = float(v) * math.cos(self.yaw) * self.dt
        outcome = "running"
        if abs(self.y) >= self.half_width:
            outcome, reward = "collision", reward - 5.0
        elif self.x >= self.length:
            outcome, reward = "arrived", reward + 10.0
        elif self.steps >= self.max_steps:
            outcome, reward = "max_steps", reward - 2.0
        terminated = outcome in ("collision", "arrived")
        truncated = outcome == "max_steps"
        return self._obs(), reward, terminated, truncated, {"outcome": outcome}


def small_overrides() -> dict:
    """A fast learner config for tests: 16x16 input, narrow convs, batch 32, no warm-up."""
    return {
        "network": {
            "encoder": {"input_size": 16, "channels": [4, 8, 8, 8], "feature_dim": 32},
            "hidden_dim": 64,
        },
        "sac": {"batch_size": 32},
        "buffer": {"success_capacity": 5000, "failure_capacity": 5000},
        "learning": {"warmup_steps": 0, "min_buffer": 32, "update_ratio": 0.5},
    }
