"""The simulated vehicle in a uav_sim world, ROS-free: where the world lies in the autopilot's local
frame, how a flight ends there (as CorridorEnv decides), how fast its velocity and yaw loops answer
(as uav_sim's drone does), and what a RealSense-style driver publishes.

Frames and units:
  world   uav_sim's corridor frame: x along the corridor, y to its left, z up, metres; yaw in rad,
          counter-clockwise from +x (docs/architecture.md).
  NED     the autopilot's local frame (dacsac_drone.vehicle): metres, z down, yaw clockwise from North.
The autopilot's local origin ("home") is the world point (home_x, home_y) on the floor (z = 0), and
the world's +x axis points at compass heading `heading` (rad, clockwise from North). A real vehicle
is never aligned with its corridor; the mission layer (dacsac_drone.mission) finds the corridor from
the vehicle's pose at enable instead of knowing this placement.

Airframe: the vehicle tracks its velocity setpoint in local NED (dacsac_drone.vehicle_dynamics), as an
autopilot's velocity loop does, where uav_sim moves its drone along its heading; in a turn the
vehicle's velocity trails its heading by about atan(yaw rate x lag). With the vehicle's former 0.25 s
velocity / 0.15 s yaw-rate lags (uav_sim: 0.15 s / 0.08 s) that carried it about 0.3 m further
toward what it turned away from than uav_sim's drone in a full-rate turn, and the 4 Hz chain lost
Env3 rounds at the x = 17 m wall that dacsac eval flies (docs/real_drone.md, "The 4 Hz gap"):
uav_sim_airframe() gives the vehicle uav_sim's lags, so fly-mavlink and dacsac eval fly one drone.

Depth images: uav_sim's cameras give metric z-depth (m, float32) with no-return pixels at max_range;
the driver form is 16UC1 millimetres (REP 118: 0 = no data). No-return pixels are sent as max_range in
millimetres, what the actor saw in training, not as 0 (which the policy would fill from neighbours).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from uav_sim.batch import CorridorBatch
from uav_sim.config import EnvConfig
from uav_sim.dynamics import DynamicsConfig as UavDynamics
from uav_sim.geometry import clearance
from uav_sim.task import Outcome, classify_one
from uav_sim.world import World

from dacsac_drone.vehicle_dynamics import DynamicsConfig, Vector3


@dataclass(frozen=True)
class WorldPlacement:
    """The world in local NED: home (world x, y in m, on the floor) and the heading of world +x (rad,
    clockwise from North)."""

    home_x: float = 0.0
    home_y: float = 0.0
    heading: float = 0.0

    def world_to_ned(self, p: Vector3) -> Vector3:
        dx, dy = p[0] - self.home_x, p[1] - self.home_y
        c, s = math.cos(self.heading), math.sin(self.heading)
        return (dx * c + dy * s, dx * s - dy * c, -p[2])

    def ned_to_world(self, p: Vector3) -> Vector3:
        c, s = math.cos(self.heading), math.sin(self.heading)
        return (self.home_x + p[0] * c + p[1] * s, self.home_y + p[0] * s - p[1] * c, -p[2])

    def yaw_world_to_ned(self, yaw: float) -> float:
        return _wrap(self.heading - yaw)

    def yaw_ned_to_world(self, yaw: float) -> float:
        return _wrap(self.heading - yaw)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def uav_sim_airframe(dynamics: UavDynamics | None = None) -> DynamicsConfig:
    """The vehicle's motion constants for uav_sim's drone (default: EnvConfig's): its velocity loop
    lags as uav_sim's forward speed does (speed_tau, s), its yaw-rate loop as uav_sim's yaw rate
    (yaw_rate_tau, s); the position loop, land speed and drift stay the vehicle's own."""
    d = dynamics or UavDynamics()
    return DynamicsConfig(time_constant_s=d.speed_tau, yaw_time_constant_s=d.yaw_rate_tau)


def start_pose(world: World, seed: int, config: EnvConfig | None = None) -> tuple[Vector3, float]:
    """The start of a CorridorEnv episode with this seed: the world's start pose plus its seeded
    jitter, redrawn while it would touch something (uav_sim's CorridorBatch.reset_one). World frame."""
    batch = CorridorBatch(1, world, config or EnvConfig())
    try:
        batch.reset_one(0, np.random.default_rng(seed))
        pos = batch.drones.pos[0]
        return (float(pos[0]), float(pos[1]), float(pos[2])), float(batch.drones.yaw[0])
    finally:
        batch.close()


class RoundJudge:
    """How a flight ends in `world`, checked every physics step as CorridorEnv's step does: a
    collision where the drone sphere (world.drone_radius) touches a solid, arrival inside the
    safety zone, a height overrun outside the world's altitude limits. The first event ends the round
    and is kept; min_height is the lowest world z (m) flown this round."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.outcome = Outcome.RUNNING
        self.min_height = math.inf
        self.end_position: Vector3 | None = None
        self.end_time: float | None = None

    def reset(self) -> None:
        self.outcome, self.min_height = Outcome.RUNNING, math.inf
        self.end_position, self.end_time = None, None

    def check(self, p: Vector3, now: float) -> Outcome:
        """Judge world position p (m) at time now (s); returns the round's outcome so far."""
        if self.outcome is not Outcome.RUNNING:
            return self.outcome
        self.min_height = min(self.min_height, p[2])
        w = self.world
        hit = bool(clearance(w, np.array([p], dtype=np.float64))[0] < w.drone_radius)
        z = w.safety_zone
        arrived = z.x_min <= p[0] <= z.x_max and z.y_min <= p[1] <= z.y_max
        over = p[2] < w.altitude.min or p[2] > w.altitude.max
        outcome = classify_one(hit, arrived, over, 0, 1)
        if outcome is not Outcome.RUNNING:
            self.outcome, self.end_position, self.end_time = outcome, p, now
        return self.outcome


def depth_to_millimetres(depth_m: NDArray[np.float32], max_range: float) -> NDArray[np.uint16]:
    """Metric depth (m) -> 16UC1 millimetres; beyond max_range reads max_range, non-finite reads 0."""
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=max_range, neginf=0.0)
    return np.clip(np.rint(np.minimum(d, max_range) * 1000.0), 0, 65535).astype(np.uint16)

