"""The continuous action bounds a learner acts in: forward speed (m/s) and yaw rate (rad/s, +CCW),
body frame, as uav_sim's EnvConfig clips commands. ROS-free and torch-free."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

DEFAULT_ACTION_LOW = (0.5, -1.0471975511965976)  # uav_sim EnvConfig defaults: v_min, -yaw_rate_max (60 deg/s)
DEFAULT_ACTION_HIGH = (2.0, 1.0471975511965976)  # v_max, +yaw_rate_max


def action_bounds(env: Mapping[str, Any] | None) -> tuple[list[float], list[float]]:
    """(low, high) for a learner config's ``env`` section: its v_min, v_max and yaw_rate_max where it
    sets them, the defaults otherwise."""
    env = env or {}
    low, high = list(DEFAULT_ACTION_LOW), list(DEFAULT_ACTION_HIGH)
    if "v_min" in env:
        low[0] = float(env["v_min"])
    if "v_max" in env:
        high[0] = float(env["v_max"])
    if "yaw_rate_max" in env:
        low[1], high[1] = -float(env["yaw_rate_max"]), float(env["yaw_rate_max"])
    return low, high
