"""CorridorEnv: the Gymnasium environment (registered as ``uav_sim/Corridor-v0``).

Observation: Dict {"depth": float32 (1, H, W) metres in [0, max_range], "state": float32 (2,) =
(cos, sin) of the heading error to the goal}, or the plain depth Box when include_state=False.
Action: Box([v_min, -yaw_rate_max], [v_max, yaw_rate_max]) = body forward speed (m/s) and yaw rate
(rad/s), or Discrete(3) (forward, left, right) with action_mode="discrete", or Box([-1], [1]) with
action_mode="classified" (a score classified into those three; EnvConfig). Out-of-range actions are
clipped; non-finite ones are replaced by hover (zero velocity) and counted in info["invalid_actions"].

Episode end: terminated on collision, arrival or height overrun; truncated when max_steps is reached
(info["outcome"] == "max_steps", with the Table I penalty). Frames and units: docs/architecture.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from uav_sim.batch import CorridorBatch
from uav_sim.config import EnvConfig, classify_index
from uav_sim.world import World, load_world

__all__ = ["CorridorEnv", "DroneState", "EnvConfig", "make_spaces"]


@dataclass(frozen=True)
class DroneState:
    """Odometry of the drone in the world frame ``odom``.

    position (m), orientation quaternion (x, y, z, w) of the body (ZYX: yaw, then pitch and roll, which
    are zero unless tilt is on), linear_velocity (m/s, world frame), yaw_rate (rad/s, about world z).
    """

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    linear_velocity: tuple[float, float, float]
    yaw_rate: float


def quaternion_zyx(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll) (rad, REP 103 body FLU)."""
    cy, sy = np.cos(yaw / 2.0), np.sin(yaw / 2.0)
    cp, sp = np.cos(pitch / 2.0), np.sin(pitch / 2.0)
    cr, sr = np.cos(roll / 2.0), np.sin(roll / 2.0)
    return (
        float(sr * cp * cy - cr * sp * sy),
        float(cr * sp * cy + sr * cp * sy),
        float(cr * cp * sy - sr * sp * cy),
        float(cr * cp * cy + sr * sp * sy),
    )


def _state_space(config: EnvConfig) -> spaces.Box:
    """(cos, sin) of the heading error in [-1, 1], then with state_command the previous (v, w) command."""
    low, high = [-1.0, -1.0], [1.0, 1.0]
    if config.state_command:
        low += [0.0, -config.yaw_rate_max]
        high += [config.v_max, config.yaw_rate_max]
    return spaces.Box(np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32)


def make_spaces(config: EnvConfig) -> tuple[spaces.Space, spaces.Space]:
    """(observation_space, action_space) of one environment for a config."""
    depth = spaces.Box(
        0.0, config.max_range, shape=(1, config.image_height, config.image_width), dtype=np.float32
    )
    if config.include_state:
        obs: spaces.Space = spaces.Dict(
            {"depth": depth, "state": _state_space(config)}
        )
    else:
        obs = depth
    if config.action_mode == "discrete":
        act: spaces.Space = spaces.Discrete(3)
    elif config.action_mode == "classified":
        act = spaces.Box(low=-1.0, high=1.0, shape=(1,), dtype=np.float32)
    else:
        act = spaces.Box(
            low=np.array([config.v_min, -config.yaw_rate_max], dtype=np.float32),
            high=np.array([config.v_max, config.yaw_rate_max], dtype=np.float32),
            dtype=np.float32,
        )
    return obs, act


def resolve_world(world: str | World, obstacle_order: str | None) -> World:
    return world if isinstance(world, World) else load_world(world, obstacle_order)


WorldSpec = tuple[Any, Any]  # (world name / path / World, obstacle order or None)


def apply_world_options(core: CorridorBatch, spec: WorldSpec, options: dict[str, Any]) -> WorldSpec:
    """Switch ``core`` to the world named by reset ``options`` ("world", "obstacle_order"), loading it
    only when it differs from ``spec``; return the spec now in force."""
    if "world" not in options and "obstacle_order" not in options:
        return spec
    new = (options.get("world", spec[0]), options.get("obstacle_order", spec[1]))
    if new != spec:
        core.set_world(resolve_world(*new))
    return new


def action_to_command(action: Any, config: EnvConfig) -> NDArray[np.float64]:
    """Map one action (Box array, Discrete index or classified score) to a [v, yaw rate] command (may be
    non-finite)."""
    if config.action_mode != "continuous":
        table = config.discrete_table()
        if config.action_mode == "classified":
            u = float(np.asarray(action, dtype=np.float64).reshape(1)[0])
            if not np.isfinite(u):
                return np.full(2, np.nan)  # hover, counted as an invalid action (as a continuous NaN)
            idx = classify_index(u, config.classify_dead_band)
        else:
            idx = int(np.asarray(action).reshape(()))
        if not 0 <= idx < len(table):
            raise ValueError(f"discrete action {idx} is not in [0, {len(table)})")
        return np.array(table[idx], dtype=np.float64)
    return np.asarray(action, dtype=np.float64).reshape(2)


class CorridorEnv(gym.Env):
    """A drone flying a corridor world from depth images (the paper's task); see the module docstring."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        world: str | World = "env1",
        obstacle_order: str | None = None,
        seed: int | None = None,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.config = config if config is not None else EnvConfig()
        self.render_mode = render_mode
        self._world_spec = (world, obstacle_order)
        self._core = CorridorBatch(1, resolve_world(world, obstacle_order), self.config)
        self.observation_space, self.action_space = make_spaces(self.config)
        self._init_seed = seed
        self._needs_reset = True
        self._trajectory: list[tuple[float, float]] = []

    @property
    def world(self) -> World:
        return self._core.world

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None and self._init_seed is not None:
            seed, self._init_seed = self._init_seed, None
        super().reset(seed=seed)
        self._world_spec = apply_world_options(self._core, self._world_spec, options or {})
        self._core.reset_one(0, self.np_random)
        self._needs_reset = False
        self._trajectory = [tuple(self._core.drones.pos[0, :2])]
        return self._observe(), self._core.info(0)

    def step(self, action: Any):
        if self._needs_reset:
            raise RuntimeError("CorridorEnv.step() called before reset() or after the episode ended")
        cmd = action_to_command(action, self.config)
        res = self._core.step(cmd[None], [self.np_random], np.array([True]))
        terminated, truncated = bool(res.terminated[0]), bool(res.truncated[0])
        self._needs_reset = terminated or truncated
        self._trajectory.append(tuple(self._core.drones.pos[0, :2]))
        return self._observe(), float(res.reward[0]), terminated, truncated, self._core.info(0)

    def render(self) -> NDArray[np.uint8] | None:
        """rgb_array: the current depth image as a grey picture (near = bright)."""
        if self.render_mode != "rgb_array":
            return None
        d = self._core.depth()[0]
        g = (255.0 * (1.0 - d / self.config.max_range)).astype(np.uint8)
        return np.repeat(g[:, :, None], 3, axis=2)

    def close(self) -> None:
        self._core.close()

    # ------------------------------------------------------------------ extras
    def drone_state(self) -> DroneState:
        """Position, orientation quaternion (x, y, z, w), world-frame velocity and yaw rate (odometry)."""
        d = self._core.drones
        vel = d.velocity()[0]
        return DroneState(
            position=tuple(float(v) for v in d.pos[0]),
            orientation=quaternion_zyx(float(d.yaw[0]), float(d.pitch[0]), float(d.roll[0])),
            linear_velocity=tuple(float(v) for v in vel),
            yaw_rate=float(d.w[0]),
        )

    @property
    def trajectory(self) -> NDArray[np.float64]:
        """(N, 2) xy positions (m) flown in the current episode, for topview overlays."""
        return np.array(self._trajectory, dtype=np.float64).reshape(-1, 2)

    def _observe(self):
        depth = self._core.measure(self._core.depth()[0], self.np_random)
        depth = depth[None].astype(np.float32)
        if not self.config.include_state:
            return depth
        return {"depth": depth, "state": self._core.state_features()[0]}
