"""EnvConfig: every knob of the corridor environment (re-exported as uav_sim.env.EnvConfig)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from uav_sim.cameras import CameraError, CameraModel, camera_model
from uav_sim.depth import CameraConfig, DepthNoise
from uav_sim.dynamics import DynamicsConfig
from uav_sim.perturb import Sim2RealConfig
from uav_sim.task import RewardConfig


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of CorridorEnv / CorridorVectorEnv. Units: m, s, rad (degrees where named _deg).

    Camera: ``camera`` is a preset name (uav_sim.cameras.PRESETS: square90, d435, d455, azure_wfov),
    a ROS camera_info YAML path, a mapping ({"preset": "d435", "render_width": 96} or CameraModel
    fields) or a CameraModel; it becomes a CameraModel, and image_width x image_height, hfov_deg and
    max_range then mirror its render size, field of view and maximum range (set to anything else they
    raise ValueError: change the camera, or use with_camera()). Left None (old configs and payloads),
    the legacy camera of image_width x image_height pixels, hfov_deg horizontal field of view and
    max_range far plane (m; no-return pixels read it) is used, exactly as before.
    camera_mount_pitch_deg: camera pitched down relative to the body (deg; 0 keeps the level fast
    path). sensor_model: true applies the camera's depth sensor model (uav_sim.sensor: stereo z^2 noise,
    occlusion shadows, min/max range as 0, speckle; ToF noise) to every observation, before
    ``depth_noise`` (which still applies on top when set); the camera must name a sensor (d435, d455,
    azure_wfov or a YAML with a sensor key). renderer: 'analytic' (NumPy ray caster) or 'pybullet'
    (TinyRenderer). collision: 'analytic' (exact primitive distances) or 'pybullet' (contact points of
    the drone body in the PyBullet scene).
    Control: control_period (s) per env step; an episode lasts episode_time_s (s), i.e.
    round(episode_time_s / control_period) steps (100 s = 400 steps at 0.25 s), unless max_steps
    (steps) is given, which wins (episode_steps()); forward speed in [v_min, v_max]
    (m/s), yaw rate in [-yaw_rate_max, yaw_rate_max] (rad/s). action_mode 'continuous' (Box) or
    'discrete' (Discrete(3): forward, left, right = discrete_actions, (v, yaw rate) pairs; None picks
    (v_max, 0), (mid speed, +yaw_rate_max), (mid speed, -yaw_rate_max)) or 'classified' (Box([-1], [1]):
    the score u of a one-output Gaussian actor, classified into those three actions by
    classify_index(u, classify_dead_band), the paper's Sec. II scheme; dacsac_policy.classified is the
    policy's side of the same rule).
    Randomness (all seeded): start_jitter_xy (m, uniform +-), start_jitter_z (m), start_jitter_yaw_deg,
    actuation noise and gusts in `dynamics`, depth noise in `depth_noise`.
    include_state: observation is a Dict with "depth" and "state" (cos, sin of the heading error to the
    goal); False gives the plain depth Box. state_command: the state also carries the command flown
    in the previous step, (v m/s, yaw rate rad/s; 0, 0 before the first), so a policy can tell what is
    still acting under a latency: state (cos, sin, v_prev, w_prev), the layout "heading_command" of
    dacsac_policy's EncoderConfig.state_layout.
    sim2real: per-episode latency, control rate, tilt, camera mount, wind, odometry and depth-noise
    randomisation (uav_sim.perturb.Sim2RealConfig; all off by default).
    """

    image_width: int = 64
    image_height: int = 64
    hfov_deg: float = 90.0
    max_range: float = 20.0
    renderer: str = "analytic"
    collision: str = "analytic"
    control_period: float = 0.25
    max_steps: int | None = None
    episode_time_s: float = 100.0
    v_min: float = 0.5
    v_max: float = 2.0
    yaw_rate_max: float = math.radians(60.0)
    action_mode: str = "continuous"
    discrete_actions: tuple[tuple[float, float], ...] | None = None
    classify_dead_band: float = 1.0 / 3.0
    include_state: bool = True
    state_command: bool = False
    start_jitter_xy: float = 0.3
    start_jitter_z: float = 0.1
    start_jitter_yaw_deg: float = 5.0
    camera_forward_offset: float = 0.0
    camera: Any = None
    camera_mount_pitch_deg: float = 0.0
    sensor_model: bool = False
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    depth_noise: DepthNoise = field(default_factory=DepthNoise)
    reward: RewardConfig = field(default_factory=RewardConfig)
    sim2real: Sim2RealConfig = field(default_factory=Sim2RealConfig)

    def __post_init__(self) -> None:
        # nested sections may come as plain mappings (YAML / JSON configs); sim2real also as a YAML path
        if isinstance(self.sim2real, str):
            object.__setattr__(self, "sim2real", Sim2RealConfig.from_yaml(self.sim2real))
        for name, cls in (
            ("dynamics", DynamicsConfig),
            ("depth_noise", DepthNoise),
            ("reward", RewardConfig),
            ("sim2real", Sim2RealConfig),
        ):
            value = getattr(self, name)
            if isinstance(value, dict):
                object.__setattr__(self, name, _build(cls, value, f"EnvConfig.{name}"))
            elif not isinstance(value, cls):
                raise TypeError(
                    f"EnvConfig.{name}: expected {cls.__name__} or a mapping, got {type(value).__name__}"
                )
        self._resolve_camera()
        if self.sensor_model and self.camera.sensor is None:
            raise ValueError(f"EnvConfig.sensor_model: camera {self.camera.name!r} names no sensor (an ideal "
                             "camera); use a preset such as d435 or give the camera a sensor")
        if self.discrete_actions is not None:
            table = tuple((float(v), float(w)) for v, w in self.discrete_actions)
            if len(table) != 3:
                raise ValueError(
                    "EnvConfig.discrete_actions: need three (v, yaw rate) pairs: forward, left, right"
                )
            object.__setattr__(self, "discrete_actions", table)
        if self.renderer not in ("analytic", "pybullet"):
            raise ValueError(f"EnvConfig.renderer: {self.renderer!r} is not 'analytic' or 'pybullet'")
        if self.collision not in ("analytic", "pybullet"):
            raise ValueError(f"EnvConfig.collision: {self.collision!r} is not 'analytic' or 'pybullet'")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"EnvConfig.action_mode: {self.action_mode!r} is not one of {ACTION_MODES}")
        if not 0.0 < self.classify_dead_band < 1.0:
            raise ValueError("EnvConfig.classify_dead_band must lie in (0, 1)")
        if self.state_command and not self.include_state:
            raise ValueError("EnvConfig.state_command needs include_state (the command is part of the state)")
        if not 0 <= self.v_min <= self.v_max:
            raise ValueError("EnvConfig: need 0 <= v_min <= v_max")
        if self.control_period <= 0 or self.episode_time_s <= 0 or (self.max_steps or 1) <= 0:
            raise ValueError("EnvConfig: control_period, episode_time_s and max_steps must be > 0")

    def episode_steps(self, control_period: float | None = None) -> int:
        """Steps per episode at control_period (s; default the config's): max_steps if given, else
        round(episode_time_s / control_period), at least 1."""
        if self.max_steps is not None:
            return int(self.max_steps)
        period = self.control_period if control_period is None else control_period
        return max(1, round(self.episode_time_s / period))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EnvConfig:
        """Build from a mapping (e.g. a YAML section); unknown keys raise ValueError naming them."""
        return _build(cls, data, "EnvConfig")

    def _resolve_camera(self) -> None:
        """camera -> a CameraModel; the legacy fields mirror it (class docstring)."""
        cam = self.camera
        if cam is None or (isinstance(cam, CameraModel) and cam.name == _LEGACY):
            object.__setattr__(self, "camera", CameraModel.from_fov(
                self.image_width, self.image_height, self.hfov_deg, self.max_range, name=_LEGACY))
            return
        try:
            model = camera_model(cam)
        except CameraError as exc:
            raise ValueError(f"EnvConfig.camera: {exc}") from None
        mirrored = {"image_width": model.render_width, "image_height": model.render_height,
                    "hfov_deg": model.hfov_deg, "max_range": model.max_range}
        for name, value in mirrored.items():
            given = getattr(self, name)
            if given != _DEFAULTS[name] and not math.isclose(given, value, rel_tol=1e-9):
                raise ValueError(f"EnvConfig.{name} = {given} contradicts camera {model.name!r} ({value:g}); "
                                 "set it through the camera (e.g. render_width) or use with_camera()")
            object.__setattr__(self, name, type(given)(value))
        object.__setattr__(self, "camera", model)

    def with_camera(self, camera: Any) -> EnvConfig:
        """This config with another camera (preset name, YAML path, mapping or CameraModel)."""
        return replace(self, camera=camera, **{k: _DEFAULTS[k] for k in _DEFAULTS})

    @property
    def camera_config(self) -> CameraConfig:
        """The CameraConfig the renderers draw (render size, intrinsics, offsets, mount pitch)."""
        return self.camera.render_config(forward_offset=self.camera_forward_offset,
                                         mount_pitch_deg=self.camera_mount_pitch_deg)

    @property
    def state_dim(self) -> int:
        """Length of the observation's state vector: 2 (cos, sin), 4 with state_command, 0 without a state."""
        return 0 if not self.include_state else 4 if self.state_command else 2

    def discrete_table(self) -> tuple[tuple[float, float], ...]:
        """The (v, yaw rate) presets of the discrete actions: forward, turn left, turn right."""
        if self.discrete_actions is not None:
            return self.discrete_actions
        mid = 0.5 * (self.v_min + self.v_max)
        return ((self.v_max, 0.0), (mid, self.yaw_rate_max), (mid, -self.yaw_rate_max))


ACTION_MODES = ("continuous", "discrete", "classified")


def classify_index(u: float, dead_band: float) -> int:
    """Index into discrete_table() of a classified actor's score u: 1 (left) above the dead band, 2
    (right) below minus it, 0 (forward) within it (docs/learner.md, the classified scheme)."""
    if not math.isfinite(u):
        raise ValueError(f"classified action {u} is not finite")
    return 1 if u > dead_band else (2 if u < -dead_band else 0)


_LEGACY = "legacy"  # the CameraModel name of a config that gives no camera
_DEFAULTS = {"image_width": 64, "image_height": 64, "hfov_deg": 90.0, "max_range": 20.0}


def _build(cls, data: dict[str, Any], where: str):
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown} (known: {sorted(known)})")
    return cls(**data)
