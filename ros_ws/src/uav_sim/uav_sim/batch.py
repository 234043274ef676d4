"""CorridorBatch: N drones flying one world, the engine shared by CorridorEnv and CorridorVectorEnv.

The single env is a batch of one, so the two give identical flights for identical seeds and actions.
Each drone draws from its own numpy Generator, a fixed number of variates per step.
With EnvConfig.sim2real on, each episode draws its perturbation (latency, rate, mount pitch, wind,
odometry and depth noise; uav_sim.perturb) at reset, and each step draws the wind turbulence
(2 x substeps normals) and odometry noise (3 normals) after the dynamics noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from uav_sim.config import EnvConfig
from uav_sim.depth import DepthCamera, make_camera
from uav_sim.dynamics import DroneBatch, WindInput, draw_noise, integrate
from uav_sim.geometry import collides
from uav_sim.perturb import EpisodePerturbation, delayed_commands
from uav_sim.sensor import DepthSensorModel
from uav_sim.task import OUTCOMES, Outcome, classify, heading_error, step_reward, terminal_rewards
from uav_sim.world import World

_RUNNING = OUTCOMES.index(Outcome.RUNNING)


@dataclass
class StepResult:
    """Per-drone arrays of one batched step (only active drones changed)."""

    reward: NDArray[np.float64]
    code: NDArray[np.int64]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]


class CorridorBatch:
    """N kinematic drones in one World with depth rendering, collision checks and the task."""

    def __init__(self, n: int, world: World, config: EnvConfig) -> None:
        self.n = n
        self.config = config
        self.drones = DroneBatch.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.code = np.full(n, _RUNNING, dtype=np.int64)
        self.invalid_actions = np.zeros(n, dtype=np.int64)
        self.scene = None
        self.camera: DepthCamera
        s2r = config.sim2real
        # sim2real.tilt turns the attitude model on (DynamicsConfig.tilt does the same for every episode)
        self.dynamics = replace(config.dynamics, tilt=True) if s2r.tilt else config.dynamics
        self.period = np.full(n, config.control_period)
        self.step_limit = np.full(n, config.episode_steps(), dtype=np.int64)
        self.perturb = [EpisodePerturbation(control_period=config.control_period) for _ in range(n)]
        self.latency = np.zeros(n)
        self.commands = np.zeros((n, s2r.max_latency_steps(config.control_period), 2))  # newest first
        self.last_command = np.zeros((n, 2))  # the (v, w) flown in the previous step, for state_command
        self.mount_pitch = np.zeros(n)
        self.wind_mean, self.wind_sigma = np.zeros((n, 2)), np.zeros(n)
        self.odom_std, self.drift = np.zeros(n), np.zeros(n)
        self.odom_err = np.zeros((n, 3))  # x, y (m) and heading (rad) error of the policy's estimate
        self.sensor = DepthSensorModel.for_camera(config.camera) if config.sensor_model else None
        self.set_world(world)

    # ------------------------------------------------------------------ world and scene
    def set_world(self, world: World) -> None:
        """Switch every drone to `world` (rebuilds the camera and the PyBullet scene if used)."""
        self.world = world
        if self.scene is not None:
            self.scene.close()
            self.scene = None
        if self.config.renderer == "pybullet" or self.config.collision == "pybullet":
            from uav_sim.scene import Scene

            self.scene = Scene(world)
        self.camera = make_camera(self.config.renderer, world, self.config.camera_config, scene=self.scene)
        self.goal = np.array(world.goal)

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None

    # ------------------------------------------------------------------ reset
    def reset_one(self, i: int, rng: np.random.Generator) -> None:
        """Place drone i at the world's start pose plus seeded jitter (resampled if it would touch)."""
        cfg, st = self.config, self.world.start
        pos, yaw = np.array([st.x, st.y, st.z]), st.yaw
        for _ in range(20):
            j = rng.uniform(-1.0, 1.0, size=4)
            cand = np.array(
                [
                    st.x + j[0] * cfg.start_jitter_xy,
                    st.y + j[1] * cfg.start_jitter_xy,
                    st.z + j[2] * cfg.start_jitter_z,
                ]
            )
            cand_yaw = st.yaw + j[3] * math.radians(cfg.start_jitter_yaw_deg)
            if not self._collides(cand[None])[0]:
                pos, yaw = cand, cand_yaw
                break
        self.drones.reset_one(i, pos, yaw)
        self._draw_episode(i, rng)
        self.steps[i] = 0
        self.code[i] = _RUNNING
        self.invalid_actions[i] = 0

    def _draw_episode(self, i: int, rng: np.random.Generator) -> None:
        """Drone i's per-episode perturbation (draws nothing when sim2real is off)."""
        cfg = self.config
        s2r = cfg.sim2real
        self.commands[i] = 0.0  # hovering before the first command
        self.last_command[i] = 0.0
        self.odom_err[i] = 0.0
        if not s2r.enabled:
            return
        p = s2r.sample(rng, cfg.control_period)
        self.perturb[i] = p
        self.period[i] = p.control_period
        self.step_limit[i] = cfg.episode_steps(p.control_period)
        self.latency[i], self.mount_pitch[i] = p.latency_s, p.mount_pitch
        self.wind_mean[i], self.wind_sigma[i] = p.wind_mean, p.wind_sigma
        self.odom_std[i], self.drift[i] = p.odom_pos_std, p.heading_drift
        # the drone took off in this wind: its velocity loop already holds the mean, turbulence is stationary
        self.drones.comp[i] = p.wind_mean
        self.drones.turb[i] = p.wind_sigma * rng.standard_normal(2)
        self.odom_err[i, :2] = p.odom_pos_std * rng.standard_normal(2)

    # ------------------------------------------------------------------ checks
    def _collides(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        if self.config.collision == "pybullet":
            return self.scene.touching(points, self.world.drone_radius)
        return collides(self.world, points)

    def distance(self) -> NDArray[np.float64]:
        """(N,) Euclidean distance (m) from each drone to the goal."""
        return np.linalg.norm(self.drones.pos - self.goal[None], axis=1)

    def heading_error(self) -> NDArray[np.float64]:
        """(N,) heading error (rad) to the goal as the policy sees it: from the odometry estimate (true
        pose plus odom_err: position noise and heading drift; equal to the true pose when that is off)."""
        d, e = self.drones, self.odom_err
        return np.asarray(
            heading_error(
                d.pos[:, 0] + e[:, 0], d.pos[:, 1] + e[:, 1], d.yaw + e[:, 2], (self.goal[0], self.goal[1])
            )
        )

    def camera_attitude(self, idx: NDArray[np.int64] | slice) -> tuple[NDArray, NDArray]:
        """(pitch, roll) rad of the cameras of drones idx: body attitude plus the episode's mount offset
        (REP 103 body FLU: pitch > 0 nose down, roll > 0 right side down). The offset is added to the
        body pitch, R = Rz Ry(pitch + offset) Rx(roll), which differs from a camera pitched on the rolled
        body, Rz Ry(pitch) Rx(roll) Ry(offset), only at second order (roll x offset); the camera's own
        nominal mount (CameraConfig.mount_pitch_deg) is applied by the caster on top."""
        d = self.drones
        return d.pitch[idx] + self.mount_pitch[idx], d.roll[idx].copy()

    # ------------------------------------------------------------------ actions
    def sanitize(self, actions: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Clip (N, 2) [v, yaw rate] into bounds; non-finite rows become hover (0, 0). Returns them too."""
        cfg = self.config
        a = np.asarray(actions, dtype=np.float64).reshape(self.n, 2)
        bad = ~np.isfinite(a).all(axis=1)
        a = np.where(bad[:, None], 0.0, a)
        v = np.where(bad, 0.0, np.clip(a[:, 0], cfg.v_min, cfg.v_max))
        w = np.clip(a[:, 1], -cfg.yaw_rate_max, cfg.yaw_rate_max)
        return np.stack([v, w], axis=1), bad

    # ------------------------------------------------------------------ step
    def step(
        self, actions: NDArray[np.float64], rngs: list[np.random.Generator], active: NDArray[np.bool_]
    ) -> StepResult:
        """Advance the active drones one control period with (N, 2) [v m/s, yaw rate rad/s] commands."""
        cfg, world = self.config, self.world
        act, bad = self.sanitize(actions)
        self.invalid_actions += (bad & active).astype(np.int64)
        dyn, s2r = self.dynamics, cfg.sim2real
        n_sub = max(1, int(dyn.substeps))
        noise = np.zeros((self.n, 4))
        turb_n, odom_n = np.zeros((self.n, n_sub, 2)), np.zeros((self.n, 3))
        for i in np.flatnonzero(active):
            noise[i] = draw_noise(rngs[i], dyn)
            if s2r.wind:
                turb_n[i] = rngs[i].standard_normal((n_sub, 2))
            if s2r.odometry:
                odom_n[i] = rngs[i].standard_normal(3)
        wind = WindInput(self.wind_mean, self.wind_sigma, turb_n, s2r.wind_length_m, s2r.wind_rejection_tau)
        dist_before = self.distance()
        period = self.period if s2r.enabled else cfg.control_period
        if self.commands.shape[1] > 1:  # a latency: the previous commands act until theirs has arrived
            self.commands[active] = np.roll(self.commands[active], 1, axis=1)
            self.commands[active, 0] = act[active]
            cmd = delayed_commands(self.commands, self.latency, self.period, n_sub)
            v_cmd, w_cmd = cmd[:, :, 0], cmd[:, :, 1]
        else:
            v_cmd, w_cmd = act[:, 0], act[:, 1]
        traj = integrate(self.drones, v_cmd, w_cmd, noise, active, period, dyn, wind if s2r.wind else None)
        self.last_command[active] = act[active]
        if s2r.odometry:
            e = self.odom_err
            e[active, :2] = self.odom_std[active, None] * odom_n[active, :2]
            e[active, 2] += self.drift[active] * np.sqrt(self.period[active]) * odom_n[active, 2]
        pts = traj[:, :, :3].reshape(-1, 3)
        hit = self._collides(pts).reshape(self.n, n_sub)
        z = world.safety_zone
        arrive = (
            (pts[:, 0] >= z.x_min) & (pts[:, 0] <= z.x_max) & (pts[:, 1] >= z.y_min) & (pts[:, 1] <= z.y_max)
        )
        arrive = arrive.reshape(self.n, n_sub)
        alt = world.altitude
        over = ((pts[:, 2] < alt.min) | (pts[:, 2] > alt.max)).reshape(self.n, n_sub)
        event = (hit | arrive | over) & active[:, None]
        any_event = event.any(axis=1)
        k = np.where(any_event, event.argmax(axis=1), n_sub - 1)
        rows = np.arange(self.n)
        # stop an ended flight at the first substep where something happened
        ended = any_event & active
        if ended.any():
            self.drones.pos[ended] = traj[ended, k[ended], :3]
            self.drones.yaw[ended] = traj[ended, k[ended], 3]
        self.steps += active.astype(np.int64)
        code = classify(hit[rows, k], arrive[rows, k], over[rows, k], self.steps, self.step_limit)
        code = np.where(active, code, self.code)
        dist = self.distance()
        yaw_err = self.heading_error()
        reward = terminal_rewards(code, cfg.reward) + np.asarray(
            step_reward(dist, yaw_err, dist_before - dist, cfg.reward)
        )
        reward = np.where(active, reward, 0.0)
        collided = code == OUTCOMES.index(Outcome.COLLISION)
        self.drones.v = np.where(collided & active, 0.0, self.drones.v)
        self.code = code
        truncated = active & (code == OUTCOMES.index(Outcome.MAX_STEPS))
        terminated = active & (code != _RUNNING) & ~truncated
        return StepResult(reward=reward, code=code, terminated=terminated, truncated=truncated)

    # ------------------------------------------------------------------ observations
    def depth(self, idx: NDArray[np.int64] | None = None) -> NDArray[np.float32]:
        """Clean depth images (k, H, W) of the drones idx (default all), metres, from each camera's attitude
        (body pitch / roll plus the episode's mount offset, camera_attitude) when sim2real is on."""
        d = self.drones
        sel = slice(None) if idx is None else idx
        if not self.config.sim2real.enabled:
            return self.camera.render_batch(d.pos[sel], d.yaw[sel])
        pitch, roll = self.camera_attitude(sel)
        return self.camera.render_batch(d.pos[sel], d.yaw[sel], pitch, roll)

    def depth_noise(self, i: int):
        """The DepthNoise drone i's episode applies (its sim2real draw, else the config's)."""
        return self.perturb[i].depth_noise or self.config.depth_noise

    def measure(self, depth: NDArray[np.float32], rng: np.random.Generator, i: int = 0) -> NDArray:
        """What drone i's camera reports for one clean image (H, W): the sensor model
        (EnvConfig.sensor_model) then DepthNoise (depth_noise(i)), each drawing a fixed number of
        variates from rng."""
        if self.sensor is not None:
            depth = self.sensor.apply(depth, rng)
        noise = self.depth_noise(i)
        if noise.enabled:
            depth = noise.apply(depth, rng, self.config.max_range)
        return depth

    def state_features(self) -> NDArray[np.float32]:
        """(N, 2) float32: cos and sin of the heading error to the goal; (N, 4) with EnvConfig.state_command:
        then the command issued in the previous step, v (m/s) and yaw rate (rad/s), as clipped to the
        action bounds (0, 0 before the first step; under a latency it may not be acting yet)."""
        e = self.heading_error()
        cols = [np.cos(e), np.sin(e)]
        if self.config.state_command:
            cols += [self.last_command[:, 0], self.last_command[:, 1]]
        return np.stack(cols, axis=1).astype(np.float32)

    def info(self, i: int) -> dict:
        d = self.drones
        return {
            "outcome": OUTCOMES[int(self.code[i])].value,
            "distance_to_goal": float(np.linalg.norm(d.pos[i] - self.goal)),
            "step": int(self.steps[i]),
            "position": tuple(float(v) for v in d.pos[i]),
            "yaw": float(d.yaw[i]),
            "speed": float(d.v[i]),
            "invalid_actions": int(self.invalid_actions[i]),
        }

    def infos(self, idx: NDArray[np.int64]) -> dict[str, NDArray]:
        """info() of the drones idx as arrays (outcome as an object array of strings)."""
        d = self.drones
        pos = d.pos[idx]
        return {
            "outcome": np.array([OUTCOMES[int(c)].value for c in self.code[idx]], dtype=object),
            "distance_to_goal": np.linalg.norm(pos - self.goal[None], axis=1),
            "step": self.steps[idx].copy(),
            "position": pos.copy(),
            "yaw": d.yaw[idx].copy(),
            "speed": d.v[idx].copy(),
            "invalid_actions": self.invalid_actions[idx].copy(),
        }
