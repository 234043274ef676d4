"""Kinematic multirotor model for N drones at once (NumPy, world frame ``odom``, SI units).

Commands are the body-frame forward speed v_cmd (m/s) and yaw rate w_cmd (rad/s). Each is tracked by
a first-order lag (time constants `speed_tau`, `yaw_rate_tau`) whose change per substep is clipped by
the acceleration limits. Altitude is held at the reference by a proportional climb-rate controller
(gain `altitude_gain`, climb rate clipped at `max_climb_rate`). A seeded vertical gust process
disturbs it; the autopilot's vertical velocity loop (integral action, as in PX4's multicopter velocity
controller) rejects a gust within `gust_rejection_tau`, so the drone is pushed by a decaying remainder of
it, not by the full gust for as long as it blows. A height overrun then needs a gust far outside the
default turbulence (set `gust_rejection_tau` 0 for a drone with no such loop). Roll and pitch are zero by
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
    """Drone model parameters (SI units; angles in rad).

    substeps per control period; speed_tau / yaw_rate_tau: first-order time constants (s); max_accel
    (m/s^2) and max_yaw_accel (rad/s^2) limit the change per substep; altitude_gain (1/s) and
    max_climb_rate (m/s) form the altitude hold. Noise (seeded): Gaussian speed_noise_std (m/s) and
    yaw_rate_noise_std (rad/s) on the commands each step; a vertical gust starts with probability
    gust_probability per step, speed ~ N(0, gust_speed_std) m/s, lasting gust_duration s.

    Gust figures: gust_speed_std 0.77 m/s is the vertical turbulence intensity of the Dryden model at
    low altitude, sigma_w = 0.1 W20, for light turbulence (W20 = 15 kt = 7.7 m/s wind at 20 ft;
    MIL-F-8785C / MIL-HDBK-1797), which is generous for the paper's closed corridor.
    gust_rejection_tau (s): the time constant with which the flight controller's vertical velocity loop
    cancels a new gust (the drone feels gust * exp(-t / tau), t since the gust began); 0.3 s is a
    modelling choice for a loop of about 0.5 Hz bandwidth, not a measured figure; 0 = no rejection
    (the gust adds to the climb rate for its whole duration, against the max_climb_rate limit).
    """

    substeps: int = 5
    speed_tau: float = 0.15
    yaw_rate_tau: float = 0.08
    max_accel: float = 4.0
    max_yaw_accel: float = 6.0
    altitude_gain: float = 2.0
    max_climb_rate: float = 1.0
    speed_noise_std: float = 0.05
    yaw_rate_noise_std: float = 0.02
    gust_probability: float = 0.0005
    gust_speed_std: float = 0.77
    gust_duration: float = 1.5
    gust_rejection_tau: float = 0.3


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
    dv_max, dw_max, climb = cfg.max_accel * dt, cfg.max_yaw_accel * dt, cfg.max_climb_rate
    out = np.empty((len(s.yaw), n_sub, 4))
    out[:, :, :3] = s.pos[:, None, :]
    out[:, :, 3] = s.yaw[:, None]
    idx = np.flatnonzero(active)
    if len(idx) == 0:
        return out
    nz = noise[idx]
    start_gust = nz[:, 2] > 0.5
    gust_vz = np.where(start_gust, nz[:, 3], s.gust_vz[idx])
    gust_left = np.where(start_gust, cfg.gust_duration, s.gust_left[idx])
    v_target = v_cmd[idx] + nz[:, 0]
    w_target = w_cmd[idx] + nz[:, 1]
    x, y, z = s.pos[idx, 0], s.pos[idx, 1], s.pos[idx, 2]
    yaw, v, w, z_ref = s.yaw[idx], s.v[idx], s.w[idx], s.z_ref[idx]
    vz = s.vz[idx]
    tau = float(cfg.gust_rejection_tau)

    def felt(left: NDArray[np.float64]) -> NDArray[np.float64]:
        """The part of the active gust the altitude loop has not cancelled yet (m/s)."""
        g = np.where(left > 0.0, gust_vz, 0.0)
        return g * np.exp(-(cfg.gust_duration - left) / tau) if tau > 0.0 else g

    gust = felt(gust_left)
    hist = []
    for _ in range(n_sub):
        v_new = np.maximum(v + np.minimum(np.maximum((v_target - v) * a_v, -dv_max), dv_max), 0.0)
        w_new = w + np.minimum(np.maximum((w_target - w) * a_w, -dw_max), dw_max)
        yaw_new = yaw + 0.5 * (w + w_new) * dt
        step = 0.5 * (v + v_new) * dt
        yaw_mid = 0.5 * (yaw + yaw_new)
        vz = np.minimum(np.maximum(cfg.altitude_gain * (z_ref - z), -climb), climb) + gust
        x = x + step * np.cos(yaw_mid)
        y = y + step * np.sin(yaw_mid)
        z = z + vz * dt
        yaw = (yaw_new + np.pi) % (2.0 * np.pi) - np.pi
        v, w = v_new, w_new
        gust_left = np.maximum(gust_left - dt, 0.0)
        gust = felt(gust_left)
        hist.append((x, y, z, yaw))
    out[idx] = np.array(hist).transpose(2, 0, 1)
    s.pos[idx, 0], s.pos[idx, 1], s.pos[idx, 2] = x, y, z
    s.yaw[idx], s.v[idx], s.w[idx], s.vz[idx] = yaw, v, w, vz
    s.gust_vz[idx], s.gust_left[idx] = gust_vz, gust_left
    return out
