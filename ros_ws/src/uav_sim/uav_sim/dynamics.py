"""Kinematic multirotor model for N drones at once (NumPy, world frame ``odom``, SI units).

Commands are the body-frame forward speed v_cmd (m/s) and yaw rate w_cmd (rad/s). Each is tracked by
a first-order lag (time constants `speed_tau`, `yaw_rate_tau`) whose change per substep is clipped by
the acceleration limits. Altitude is held at the reference by a proportional climb-rate controller
(gain `altitude_gain`, climb rate clipped at `max_climb_rate`); a seeded vertical gust process can push
the drone off, so a height overrun can happen (rarely with the defaults). Roll and pitch are zero by
construction: the body, and so the camera, stays level (the analytic depth caster relies on this).

The drone is kinematic: PyBullet (scene.py) holds its collision body, placed at the integrated pose.
All randomness comes from the per-drone numpy Generators handed in, a fixed number of draws per step,
so a seed replays a flight exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class DynamicsConfig:
    """Drone model parameters (SI units; angles in rad)."""

    substeps: int = 5
    speed_tau: float = 0.15
    yaw_rate_tau: float = 0.08
    max_accel: float = 4.0
    max_yaw_accel: float = 6.0
    altitude_gain: float = 2.0
    max_climb_rate: float = 1.0
    speed_noise_std: float = 0.05
    yaw_rate_noise_std: float = 0.02
    gust_probability: float = 0.002
    gust_speed_std: float = 1.5
    gust_duration: float = 1.5


@dataclass
class DroneBatch:
    """State of N drones, arrays of shape (N,) or (N, 3).

    pos: centre (m, odom); yaw (rad); v: forward speed (m/s); w: yaw rate (rad/s); vz: climb rate (m/s);
    z_ref: altitude reference (m); gust_vz (m/s) and gust_left (s): the active vertical gust.
    """

    pos: NDArray[np.float64]
    yaw: NDArray[np.float64]
    v: NDArray[np.float64]
    w: NDArray[np.float64]
    vz: NDArray[np.float64]
    z_ref: NDArray[np.float64]
    gust_vz: NDArray[np.float64]
    gust_left: NDArray[np.float64]

    @classmethod
    def zeros(cls, n: int) -> DroneBatch:
        z = np.zeros(n)
        return cls(np.zeros((n, 3)), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy())

    def reset_one(self, i: int, pos: NDArray[np.float64], yaw: float) -> None:
        """Place drone i at rest at pos (m) with yaw (rad); the altitude reference is pos z."""
        self.pos[i] = pos
        self.yaw[i] = yaw
        self.v[i] = self.w[i] = self.vz[i] = self.gust_vz[i] = self.gust_left[i] = 0.0
        self.z_ref[i] = pos[2]

    def velocity(self) -> NDArray[np.float64]:
        """World-frame linear velocity (N, 3), m/s."""
        return np.stack([self.v * np.cos(self.yaw), self.v * np.sin(self.yaw), self.vz], axis=1)


def draw_noise(rng: np.random.Generator, cfg: DynamicsConfig) -> NDArray[np.float64]:
    """One step's random numbers for one drone: [speed noise, yaw-rate noise, gust start?, gust vz].

    Always four draws, whatever the config, so a seed replays exactly.
    """
    n = rng.standard_normal(3)
    u = rng.random()
    return np.array(
        [
            n[0] * cfg.speed_noise_std,
            n[1] * cfg.yaw_rate_noise_std,
            1.0 if u < cfg.gust_probability else 0.0,
            n[2] * cfg.gust_speed_std,
        ]
    )


def integrate(
    s: DroneBatch,
    v_cmd: NDArray[np.float64],
    w_cmd: NDArray[np.float64],
    noise: NDArray[np.float64],
    active: NDArray[np.bool_],
    control_period: float,
    cfg: DynamicsConfig,
) -> NDArray[np.float64]:
    """Advance the active drones by one control period (s), in `cfg.substeps` substeps; updates s in place.

    noise: (N, 4) from draw_noise. Returns the substep poses (N, substeps, 4) = x, y, z, yaw for collision
    and zone checks (inactive drones repeat their pose). Speed noise acts on the achieved speed, so the
    drone never flies backwards (v >= 0 is kept).
    """
    n_sub = max(1, int(cfg.substeps))
    dt = control_period / n_sub
    a_v = 1.0 - np.exp(-dt / cfg.speed_tau)
    a_w = 1.0 - np.exp(-dt / cfg.yaw_rate_tau)
    start_gust = active & (noise[:, 2] > 0.5)
    s.gust_vz = np.where(start_gust, noise[:, 3], s.gust_vz)
    s.gust_left = np.where(start_gust, cfg.gust_duration, s.gust_left)
    v_target = v_cmd + noise[:, 0]
    w_target = w_cmd + noise[:, 1]
    out = np.empty((len(s.yaw), n_sub, 4))
    for k in range(n_sub):
        dv = np.clip((v_target - s.v) * a_v, -cfg.max_accel * dt, cfg.max_accel * dt)
        dw = np.clip((w_target - s.w) * a_w, -cfg.max_yaw_accel * dt, cfg.max_yaw_accel * dt)
        v = np.where(active, np.maximum(s.v + dv, 0.0), s.v)
        w = np.where(active, s.w + dw, s.w)
        yaw = s.yaw + 0.5 * (s.w + w) * dt
        v_mid = 0.5 * (s.v + v)
        yaw_mid = 0.5 * (s.yaw + yaw)
        gust = np.where(s.gust_left > 0.0, s.gust_vz, 0.0)
        vz = (
            np.clip(cfg.altitude_gain * (s.z_ref - s.pos[:, 2]), -cfg.max_climb_rate, cfg.max_climb_rate)
            + gust
        )
        vz = np.where(active, vz, 0.0)
        step = np.stack([v_mid * np.cos(yaw_mid) * dt, v_mid * np.sin(yaw_mid) * dt, vz * dt], axis=1)
        s.pos = np.where(active[:, None], s.pos + step, s.pos)
        s.yaw = np.where(active, (yaw + np.pi) % (2.0 * np.pi) - np.pi, s.yaw)
        s.v, s.w, s.vz = v, w, vz
        s.gust_left = np.where(active, np.maximum(s.gust_left - dt, 0.0), s.gust_left)
        out[:, k, :3] = s.pos
        out[:, k, 3] = s.yaw
    return out
