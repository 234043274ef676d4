"""All learner hyperparameters in one dataclass tree, loadable from YAML.

``TrainConfig.from_yaml(path)`` reads a nested mapping with the field names below; unknown keys
raise ``ConfigError``. ``config/default.yaml`` spells out every default. Baselines are switches of
the same config (``BASELINES``), not copies: apply one with ``config.with_overrides(BASELINES[name])``.
Source of each default: [paper] the DAC-SAC paper says so, [trial] picked in an early compact-SAC
prototype trial on the 2-core CPU, [sac] the SAC / DrQ literature default.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

import yaml
from dacsac_policy.network_config import EncoderConfig

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[1] / "config" / "default.yaml"
SIM2REAL_CONFIG_PATH = DEFAULT_CONFIG_PATH.with_name("sim2real.yaml")  # the randomisation ranges


class ConfigError(ValueError):
    """A config file or override that does not fit the dataclasses."""


@dataclass
class NetworkConfig:
    """encoder: see dacsac_policy.networks.EncoderConfig (32x32 input [trial, cpu]:
    faster updates than 64x64, see dacsac bench learner).
    hidden_dim: width of the actor FC layer and the Q heads.
    actor_shares_encoder: the actor reads the critic's encoder output, detached, instead of its own
    encoder (halves update cost [trial]); False gives the actor its own encoder trained by the actor loss.
    next_action_from_target_encoder: sample a' for the TD target from target-encoder features (saves one
    encoder pass per update) instead of the online encoder's."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    hidden_dim: int = 128
    actor_shares_encoder: bool = True
    next_action_from_target_encoder: bool = True


@dataclass
class SACConfig:
    """gamma discount; tau Polyak rate of the Q heads' targets, encoder_tau of the target encoder [sac];
    learning rates (Adam); init_alpha temperature at start; target_entropy None = -|A| (continuous,
    [sac]) or discrete_target_entropy_ratio * log(n) (discrete); actor_update_every: actor and alpha
    step every k critic steps; grad_clip: max grad norm (None = off); n_step: the TD target sums
    this many rewards of the stored episode before it bootstraps (1 = one-step SAC [paper]; cut at
    the episode's end, Rainbow/DrQ-v2 n-step returns without off-policy correction); max_alpha: a
    ceiling on the temperature (None = off [paper]): after each temperature step alpha is clipped to
    it, so a policy that has become surer than its entropy target is not pushed back to random
    actions by an ever larger alpha. flight_ema: the actor that flies (training flights, evaluations,
    every exported payload) is a Polyak average of the trained actor, moved by this rate after every
    actor step (None = off [paper]: the trained actor flies); the average has its own copy of a shared
    encoder, so consecutive weight versions differ by a fraction of one step's change."""

    gamma: float = 0.99
    tau: float = 0.01
    encoder_tau: float = 0.05
    batch_size: int = 128
    critic_lr: float = 3e-4
    actor_lr: float = 3e-4
    alpha_lr: float = 3e-4
    init_alpha: float = 0.1
    target_entropy: float | None = None
    discrete_target_entropy_ratio: float = 0.5
    actor_update_every: int = 1
    grad_clip: float | None = 10.0
    n_step: int = 1
    max_alpha: float | None = None
    flight_ema: float | None = None


@dataclass
class TD3Config:
    """TD3 baseline [Fujimoto et al.]: noise in normalized action units."""

    policy_noise: float = 0.2
    noise_clip: float = 0.5
    policy_delay: int = 2
    exploration_noise: float = 0.1


@dataclass
class BufferConfig:
    """mode: "dual" (DEBP: success and failure pools [paper]) or "single" (EBP ablation).
    success_fraction: share of each batch drawn from the success pool [trial: 25-50 %].
    Capacities in transitions; depth is stored at network resolution as depth_dtype ("uint8" =
    1 KiB per 32x32 frame, frames shared between consecutive transitions)."""

    mode: str = "dual"
    success_fraction: float = 0.3
    success_capacity: int = 500_000
    failure_capacity: int = 500_000
    depth_dtype: str = "uint8"


@dataclass
class LearningConfig:
    """delayed: no updates during an episode; at its end N = steps x update_ratio updates and a new
    weight version [paper]. False = update every step (ablation), update_ratio updates per step.
    warmup_steps: random actions for the first steps (data acquisition stage [paper]).
    min_buffer: transitions needed before the first update (>= batch size).
    lr_after_pass: from the first periodic evaluation that passes (eval.target_success) on, the actor,
    critic and temperature learning rates are multiplied by this factor, once (1.0 = unchanged): training
    on after a pass fine-tunes a flying policy rather than moving it as fast as it learned.
    clone_after_pass: from the first passing periodic evaluation on, the actor loss adds a clone term of
    this weight on the batch rows from the success pool (self-imitation of the flights that arrived:
    the squared distance of the actor's deterministic action to the stored one, in normalised units,
    scaled as train-offline's TD3+BC term, bags/offline.py); 0 = off. Continuous SAC only.
    entropy_after_pass: from the first passing periodic evaluation on, SAC's automatic temperature aims
    at this policy entropy (nats) instead of sac.target_entropy: a lower target lets the temperature
    fall, so the entropy bonus stops pulling a converged policy's mean actions away from the ones that
    arrive (tanh squashing rewards means near zero) and the training flights explore less. None =
    unchanged. SAC (continuous or discrete) only."""

    delayed: bool = True
    update_ratio: float = 0.5
    warmup_steps: int = 1000
    min_buffer: int = 256
    max_updates_per_episode: int | None = None
    lr_after_pass: float = 1.0
    clone_after_pass: float = 0.0
    entropy_after_pass: float | None = None


@dataclass
class AugmentConfig:
    """random_shift: DrQ random-shift augmentation of depth batches (pad pixels, replicate edges)."""

    random_shift: bool = False
    pad: int = 2


@dataclass
class EvalConfig:
    """Periodic deterministic evaluation during ``dacsac train`` and ``trainer_node`` (train.py
    ``periodic_evaluation``): ``episodes`` seeded rounds every ``every_episodes`` episodes; keep_best saves
    the best as best.pt [trial, paper IV.I "best model"].

    target_success: an evaluation at or above it *passes*. stop_after_passes: end training after this
    many passing evaluations in a row (a held result, not one lucky evaluation; 0 = never stop early).
    early_reject: stop an evaluation as soon as its failures exceed (1 - target_success) x episodes, so
    it can no longer pass (a poor policy costs a few rounds, not all of them); its success_rate then
    covers the rounds flown (``rounds`` and ``rejected`` say so), and for best.pt it ranks below every
    complete evaluation."""

    every_episodes: int = 50
    episodes: int = 50
    keep_best: bool = True
    target_success: float = 0.95
    stop_after_passes: int = 0
    early_reject: bool = False


@dataclass
class OfflineConfig:
    """``dacsac train-offline`` (SAC + success-pool behaviour cloning, bags/offline.py) and the online
    fine-tuning that ``dacsac train --resume`` runs on an offline checkpoint (docs/offline.md).
    bc_weight: weight of the clone term; q_weight: TD3+BC's lambda numerator. Online, the clone term's
    weight goes linearly from bc_weight to bc_final_weight over the first bc_decay_updates online
    updates and stays there (bc_decay_updates 0: bc_final_weight from the first online update;
    bc_final_weight 0: plain SAC after the decay), and the first critic_warmup_updates online updates
    train the critic only (actor and temperature frozen)."""

    bc_weight: float = 1.0
    q_weight: float = 2.5
    bc_decay_updates: int = 5000
    bc_final_weight: float = 0.5
    critic_warmup_updates: int = 500


ACTION_MODES = ("continuous", "discrete", "classified")


@dataclass
class TrainConfig:
    """algo: "sac" or "td3"; action_mode: "continuous" (default), "discrete" (SAC-Discrete) or
    "classified" (SAC's Gaussian with one output classified into forward / left / right, the paper's
    Sec. II scheme: dacsac_policy.classified; env.classify_dead_band sets its dead band).
    env: overrides for uav_sim's EnvConfig (e.g. {"max_steps": 300})."""

    algo: str = "sac"
    action_mode: str = "continuous"
    seed: int = 0
    network: NetworkConfig = field(default_factory=NetworkConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    td3: TD3Config = field(default_factory=TD3Config)
    buffer: BufferConfig = field(default_factory=BufferConfig)
    learning: LearningConfig = field(default_factory=LearningConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    offline: OfflineConfig = field(default_factory=OfflineConfig)
    env: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if self.algo not in ("sac", "td3"):
            raise ConfigError(f"algo must be 'sac' or 'td3', got {self.algo!r}")
        if self.action_mode not in ACTION_MODES:
            raise ConfigError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        if self.algo == "td3" and self.action_mode != "continuous":
            raise ConfigError("td3 needs action_mode 'continuous'")
        command_state = bool((self.env or {}).get("state_command", False))
        if command_state != self.network.encoder.state_has_command:
            raise ConfigError("env.state_command: true and network.encoder.state_layout: heading_command "
                              "(state_dim: 4) go together: the env's state is what the encoder reads")
        if self.buffer.mode not in ("dual", "single"):
            raise ConfigError(f"buffer.mode must be 'dual' or 'single', got {self.buffer.mode!r}")
        if not 0.0 <= self.buffer.success_fraction <= 1.0:
            raise ConfigError("buffer.success_fraction must be in [0, 1]")
        if self.buffer.depth_dtype not in ("uint8", "float16"):
            raise ConfigError("buffer.depth_dtype must be 'uint8' or 'float16'")
        if self.learning.update_ratio < 0:
            raise ConfigError("learning.update_ratio must be >= 0")
        if not 0.0 < self.learning.lr_after_pass <= 1.0:
            raise ConfigError("learning.lr_after_pass must be in (0, 1]")
        if not 0.0 <= self.learning.clone_after_pass < float("inf"):
            raise ConfigError("learning.clone_after_pass must be a finite number >= 0")
        if self.learning.clone_after_pass > 0 and (self.algo != "sac" or self.action_mode != "continuous"):
            raise ConfigError("learning.clone_after_pass needs algo 'sac' and action_mode 'continuous'")
        if self.sac.batch_size < 1:
            raise ConfigError("sac.batch_size must be >= 1")
        if not 1 <= self.sac.n_step <= 100:
            raise ConfigError("sac.n_step must be in [1, 100]")
        cap = self.sac.max_alpha
        numeric = isinstance(cap, int | float) and not isinstance(cap, bool)
        if cap is not None and (not numeric or not math.isfinite(cap) or cap < self.sac.init_alpha):
            raise ConfigError(f"sac.max_alpha must be null or a finite number >= sac.init_alpha "
                              f"({self.sac.init_alpha:g}), got {cap!r}")
        ema = self.sac.flight_ema
        if ema is not None and (isinstance(ema, bool) or not isinstance(ema, int | float)
                                or not 0.0 < ema <= 1.0 or self.algo != "sac"):
            raise ConfigError(f"sac.flight_ema must be null or a rate in (0, 1] with algo 'sac', got {ema!r}")
        if not 0.0 <= self.eval.target_success <= 1.0:
            raise ConfigError("eval.target_success must be in [0, 1]")
        entropy = self.learning.entropy_after_pass
        if entropy is not None and (isinstance(entropy, bool) or not isinstance(entropy, (int, float))
                                    or not math.isfinite(entropy) or self.algo != "sac"):
            raise ConfigError("learning.entropy_after_pass must be a finite number (nats), with algo 'sac'")
        if self.eval.stop_after_passes < 0 or self.eval.every_episodes < 0 or self.eval.episodes < 0:
            raise ConfigError("eval.every_episodes, eval.episodes and eval.stop_after_passes must be >= 0")
        o = self.offline
        if o.bc_weight < 0 or o.bc_final_weight < 0 or o.q_weight <= 0:
            raise ConfigError("offline.bc_weight and bc_final_weight must be >= 0, offline.q_weight > 0")
        if o.bc_decay_updates < 0 or o.critic_warmup_updates < 0:
            raise ConfigError("offline.bc_decay_updates and offline.critic_warmup_updates must be >= 0")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["network"]["encoder"]["channels"] = list(d["network"]["encoder"]["channels"])
        return d

    @staticmethod
    def from_dict(d: dict[str, Any] | None) -> TrainConfig:
        return _build(TrainConfig, d or {}, "config")

    @staticmethod
    def from_yaml(path: str | Path, _seen: tuple[Path, ...] = ()) -> TrainConfig:
        """A config file; a top-level ``extends: other.yaml`` (relative to this file) starts from that
        file's config and merges this file's keys into it."""
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read config {path}: {exc}") from exc
        if data is not None and not isinstance(data, dict):
            raise ConfigError(f"config {path} must be a mapping at the top level")
        data = dict(data or {})
        base_name = data.pop("extends", None)
        env = data.get("env")
        if isinstance(env, dict) and isinstance(env.get("sim2real"), str):  # ranges file, inlined
            s2r = path.parent / env["sim2real"]
            try:
                ranges = yaml.safe_load(s2r.read_text())
            except (OSError, yaml.YAMLError) as exc:
                raise ConfigError(f"{path}: env.sim2real: cannot read {s2r}: {exc}") from exc
            data["env"] = {**env, "sim2real": ranges}
        try:
            if base_name is None:
                return TrainConfig.from_dict(data)
            base_path = (path.parent / str(base_name)).resolve()
            if base_path in _seen or base_path == path.resolve():
                raise ConfigError(f"extends {base_name}: a config cannot extend itself")
            base = TrainConfig.from_yaml(base_path, (*_seen, path.resolve()))
            return base.with_overrides(data)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from exc

    def with_overrides(self, overrides: dict[str, Any]) -> TrainConfig:
        """A copy with nested ``overrides`` merged in (same shape as the YAML)."""
        return TrainConfig.from_dict(_merge(self.to_dict(), overrides))


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k != "env":
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _build(cls: type, data: dict[str, Any], where: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a mapping, got {type(data).__name__}")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown}; known: {sorted(known)}")
    kwargs: dict[str, Any] = {}
    defaults = cls()
    for name, value in data.items():
        current = getattr(defaults, name)
        if is_dataclass(current):
            kwargs[name] = _build(type(current), value or {}, f"{where}.{name}")
        else:
            kwargs[name] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def load_config(path: str | Path | None = None, baseline: str | None = None) -> TrainConfig:
    """Config from ``path`` (default: config/default.yaml if present, else dataclass defaults),
    with the named baseline's switches applied."""
    if path is not None:
        cfg = TrainConfig.from_yaml(path)
    elif DEFAULT_CONFIG_PATH.is_file():
        cfg = TrainConfig.from_yaml(DEFAULT_CONFIG_PATH)
    else:
        cfg = TrainConfig()
    if baseline:
        if baseline not in BASELINES:
            raise ConfigError(f"unknown baseline {baseline!r}; known: {sorted(BASELINES)}")
        cfg = cfg.with_overrides(BASELINES[baseline])
    return cfg


# The paper's comparisons (Figs 15-19) as switches of one config.
BASELINES: dict[str, dict[str, Any]] = {
    "dac-sac": {},
    "td3": {"algo": "td3"},
    "sac-no-attention": {"network": {"encoder": {"attention": False}}},
    "ebp": {"buffer": {"mode": "single"}},
    "no-delay": {"learning": {"delayed": False}},
    "discrete": {"action_mode": "discrete"},
    "classified": {"action_mode": "classified"},
}
