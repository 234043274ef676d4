"""First-order multirotor motion in local NED for the simulated vehicle (dacsac_drone.vehicle).

Everything is in the autopilot's local NED frame: positions in metres (z down, so altitude = -z, the
ground at z = 0), velocities in m/s, yaw in radians clockwise from North, yaw rate in rad/s. The
vehicle stays level (roll = pitch = 0): only what a velocity-commanding companion computer sees
(position, velocity, heading) is modelled, not attitude dynamics.

Targets:
  VelocityTarget  track a NED velocity and a yaw rate. `drift` (m/s, NED) is added to what the
                  vehicle reaches: a pure velocity controller does not notice a slowly wandering
                  velocity estimate or wind it has integrated into its estimate, so it drifts.
  PositionTarget  hold (or fly to) a NED position with a proportional position loop; drift is
                  rejected because the loop closes on position.
  LandTarget      hold the horizontal position and descend at the land speed until on the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

Vector3 = tuple[float, float, float]


@dataclass(frozen=True)
class DynamicsConfig:
    """time_constant_s: first-order lag of the velocity loop (s); position_gain: m/s per m of
    position error (1/s); max_speed: m/s cap of the position loop; land_speed: m/s down;
    yaw_time_constant_s: lag of the yaw-rate loop (s); drift: NED m/s added in velocity control."""

    time_constant_s: float = 0.25
    position_gain: float = 1.5
    max_speed: float = 3.0
    land_speed: float = 0.7
    yaw_time_constant_s: float = 0.15
    drift: Vector3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class VelocityTarget:
    velocity: Vector3
    yaw_rate: float = 0.0
    drifts: bool = True


@dataclass(frozen=True)
class PositionTarget:
    position: Vector3


@dataclass(frozen=True)
class LandTarget:
    north: float
    east: float


Target = VelocityTarget | PositionTarget | LandTarget


@dataclass
class VehicleState:
    """Mutable state: position (m) and velocity (m/s) in local NED, yaw (rad, CW from North) and yaw
    rate (rad/s)."""

    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    yaw: float = 0.0
    yaw_rate: float = 0.0

    @property
    def on_ground(self) -> bool:
        return self.position[2] >= -1e-3

    def position_tuple(self) -> Vector3:
        return (self.position[0], self.position[1], self.position[2])


def body_to_ned(v: Vector3, yaw: float) -> Vector3:
    """A heading-aligned body vector (x forward, y right, z down) -> local NED, rotating by yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def _lag(value: float, goal: float, dt: float, tau: float) -> float:
    return value + (goal - value) * min(1.0, dt / tau)


def step(state: VehicleState, target: Target | None, dt: float, config: DynamicsConfig) -> None:
    """Advance `state` by dt seconds toward `target` (None: motors off, the vehicle sits or falls to
    the ground and stops there)."""
    if dt <= 0.0:
        return
    yaw_rate_goal = 0.0
    if target is None:
        goal: Vector3 = (0.0, 0.0, 0.0) if state.on_ground else (0.0, 0.0, config.land_speed * 3)
    elif isinstance(target, VelocityTarget):
        d = config.drift if target.drifts else (0.0, 0.0, 0.0)
        goal = (target.velocity[0] + d[0], target.velocity[1] + d[1], target.velocity[2] + d[2])
        yaw_rate_goal = target.yaw_rate
    elif isinstance(target, PositionTarget):
        err = [t - p for t, p in zip(target.position, state.position, strict=True)]
        goal = _capped(tuple(config.position_gain * e for e in err), config.max_speed)
    else:
        err_n, err_e = target.north - state.position[0], target.east - state.position[1]
        n, e, _ = _capped((config.position_gain * err_n, config.position_gain * err_e, 0.0), config.max_speed)
        goal = (n, e, config.land_speed)
    for i in range(3):
        state.velocity[i] = _lag(state.velocity[i], goal[i], dt, config.time_constant_s)
        state.position[i] += state.velocity[i] * dt
    state.yaw_rate = _lag(state.yaw_rate, yaw_rate_goal, dt, config.yaw_time_constant_s)
    state.yaw = math.atan2(
        math.sin(state.yaw + state.yaw_rate * dt), math.cos(state.yaw + state.yaw_rate * dt)
    )
    if state.position[2] > 0.0:  # the ground
        state.position[2] = 0.0
        state.velocity = (
            [0.0, 0.0, 0.0]
            if target is None or isinstance(target, LandTarget)
            else [state.velocity[0], state.velocity[1], min(0.0, state.velocity[2])]
        )


def _capped(v: tuple[float, ...], limit: float) -> Vector3:
    n = math.sqrt(sum(c * c for c in v))
    scale = limit / n if n > limit else 1.0
    return (v[0] * scale, v[1] * scale, v[2] * scale)
