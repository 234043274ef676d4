"""Inference wrapper around one actor: depth in metres + heading state -> physical action.

Used by policy_node, evaluation and export. No trainer or simulator imports.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dacsac_policy.classified import (
    SCORE_HIGH,
    SCORE_LOW,
    ClassifiedError,
    check_dead_band,
    classified_meta,
    classify,
    dead_band_of,
)
from dacsac_policy.networks import Actor, ActorConfig, squashed_gaussian_sample
from dacsac_policy.preprocess import INVALID_RULES, camera_of, depth_to_input
from dacsac_policy.weights import (
    WEIGHTS_FORMAT,
    WeightsError,
    check_version,
    decode_weights,
    encode_weights,
    validate_state_dict,
)

DEFAULT_MAX_RANGE_M = 20.0  # uav_sim EnvConfig.max_range; used when a payload names none
DEFAULT_FOV_DEG = (90.0, 90.0)  # uav_sim EnvConfig: hfov 90 deg, square image; payloads without "fov_deg"
Table = tuple[tuple[float, float], ...]  # (v m/s, yaw rate rad/s) per action index
# uav_sim EnvConfig().discrete_table() (forward, turn left, turn right as (v m/s, yaw rate rad/s)), for
# categorical and classified payloads without "discrete_actions" (made before the table travelled)
DEFAULT_DISCRETE_ACTIONS = ((2.0, 0.0), (1.25, 1.0471975511965976), (1.25, -1.0471975511965976))
# payload meta "exploration": how a sampling (training) policy picks actions
EXPLORE_POLICY = "policy"  # sample the actor's distribution
EXPLORE_UNIFORM = "uniform"  # the learner's data-acquisition stage: uniform random actions


def actor_payload_meta(version: int, config: ActorConfig, max_range_m: float, fov_deg: Sequence[float],
                       discrete_actions: Table | None = None, classified: float | None = None,
                       camera: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The meta of an actor payload, the same for a saved policy and for the trainer's weights:
    version, ActorConfig, depth max range (m), field of view (deg, horizontal and vertical), and where
    the actor has them its action table ((v m/s, yaw rate rad/s) per index), its classified dead band
    and its camera."""
    meta: dict[str, Any] = {"version": int(version), "config": config.to_dict(),
                            "max_range_m": float(max_range_m), "fov_deg": list(fov_deg)}
    if discrete_actions is not None:
        meta["discrete_actions"] = [list(a) for a in discrete_actions]
    if classified is not None:
        meta["classified"] = classified_meta(classified)
    if camera is not None:
        meta["camera"] = dict(camera)
    return meta


class Policy:
    """A frozen actor for acting.

    ``act(depth_m, state, deterministic)`` takes depth in metres ((H, W) or (1, H, W), any size;
    no-return pixels may be NaN/0/inf) and the heading state (cos, sin), and returns a float32 array
    ``[forward speed m/s, yaw rate rad/s]`` (continuous) or an int action index (discrete).
    ``version`` is the weight version loaded; ``load_weights`` swaps in a newer payload after
    validating it, leaving the old weights in place on any error. ``fov_deg`` is the (horizontal,
    vertical) field of view of the camera the actor was trained with; ``invalid_depth`` the rule for
    REP 118 invalid pixels (dacsac_policy.preprocess: fill, near or far). ``discrete_actions`` is the
    (v, yaw rate) of each action index of a categorical actor, the table it was trained with (payload
    meta "discrete_actions"; ``twist`` maps an action to it); None for continuous actors.
    ``classified``: the dead band of a classified actor (dacsac_policy.classified, payload meta
    "classified"): a one-output Gaussian actor whose score u in [-1, 1] ``twist`` classifies into the
    index of ``discrete_actions`` and flies that entry; None for the other kinds.
    ``random_actions``: the payload came from a learner still in its data-acquisition stage (meta
    "exploration" = "uniform", the paper's random first stage): sampled actions (``deterministic``
    False) are then uniform over the action bounds or the discrete table, not the untrained actor's;
    deterministic actions always come from the network. ``camera``: the camera the actor was trained
    on (payload meta "camera": name, width, height, fx, fy, cx, cy in pixels of the trained image,
    min_range, max_range in m) or None for payloads made before cameras were recorded (their
    ``fov_deg`` still decides the crop); gate.CameraFit names it when it refuses a camera.
    """

    def __init__(
        self,
        config: ActorConfig,
        state_dict: dict[str, torch.Tensor] | None = None,
        version: int = 0,
        max_range_m: float = DEFAULT_MAX_RANGE_M,
        seed: int | None = None,
        fov_deg: tuple[float, float] = DEFAULT_FOV_DEG,
        invalid_depth: str = "fill",
        discrete_actions: Any = None,
        camera: dict[str, Any] | None = None,
        classified: float | None = None,
    ) -> None:
        if invalid_depth not in INVALID_RULES:
            raise ValueError(f"invalid_depth must be one of {INVALID_RULES}, got {invalid_depth!r}")
        self.config = config
        self.max_range_m = float(max_range_m)
        self.fov_deg = (float(fov_deg[0]), float(fov_deg[1]))
        self.invalid_depth = invalid_depth
        self.camera = camera
        self.version = int(version)
        self.classified = _dead_band(config, classified)
        self.discrete_actions = _table(config, discrete_actions, self.classified is not None)
        self.actor = Actor(config).eval()
        for p in self.actor.parameters():
            p.requires_grad_(False)
        if state_dict is not None:
            validate_state_dict(state_dict, self.actor)
            self.actor.load_state_dict(state_dict)
        self._gen = torch.Generator().manual_seed(seed if seed is not None else 0)
        self.random_actions = False

    # construction -----------------------------------------------------------------------------
    @classmethod
    def from_weights(cls, payload: bytes, seed: int | None = None) -> Policy:
        """Build from a ``weights.encode_weights`` payload whose meta carries the ActorConfig."""
        state, meta = decode_weights(payload)
        if not isinstance(meta.get("config"), dict):
            raise WeightsError("weights payload has no actor config")
        try:
            cfg = ActorConfig.from_dict(meta["config"])
        except (TypeError, ValueError) as exc:
            raise WeightsError(f"weights payload has an invalid actor config: {exc}") from exc
        max_range = float(meta.get("max_range_m", DEFAULT_MAX_RANGE_M))
        policy = cls(cfg, state, version=meta["version"], max_range_m=max_range, seed=seed,
                     fov_deg=_fov_of(meta), discrete_actions=_discrete_of(meta), camera=_camera_of(meta),
                     classified=_classified_of(meta))
        policy.random_actions = _exploration_of(meta) == EXPLORE_UNIFORM
        return policy

    @classmethod
    def from_checkpoint(cls, path: str | Path, seed: int | None = None) -> Policy:
        """Build from a trainer checkpoint (``torch.load(weights_only=True)``, key ``actor_weights``)
        or from a raw ``.safetensors`` actor payload. Raises WeightsError if missing or unreadable."""
        path = Path(path)
        if not path.is_file():
            raise WeightsError(f"checkpoint {path} does not exist")
        raw = path.read_bytes()
        if path.suffix == ".safetensors":
            return cls.from_weights(raw, seed=seed)
        try:
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many types for corrupt files
            raise WeightsError(f"checkpoint {path} cannot be read: {exc}") from exc
        if not isinstance(ckpt, dict) or "actor_weights" not in ckpt:
            raise WeightsError(f"checkpoint {path} has no 'actor_weights' entry")
        return cls.from_weights(ckpt["actor_weights"].numpy().tobytes(), seed=seed)

    def to_weights(self) -> bytes:
        """This policy as a payload (config, version, max range)."""
        meta = actor_payload_meta(self.version, self.config, self.max_range_m, self.fov_deg,
                                  self.discrete_actions, self.classified, self.camera)
        return encode_weights(self.actor.state_dict(), meta)

    @classmethod
    def swap_in(cls, current: Policy | None, payload: bytes, seed: int | None = None,
                invalid_depth: str = "fill", fmt: str = WEIGHTS_FORMAT) -> tuple[Policy, int]:
        """The policy after a weights payload of format ``fmt``: a new one when there is none yet (with
        ``seed`` and ``invalid_depth``), else ``current`` with the payload loaded (it must be newer).
        Returns it with the payload's version; WeightsError (nothing changed) for a payload that is
        refused, or of another format than WEIGHTS_FORMAT."""
        if fmt != WEIGHTS_FORMAT:
            raise WeightsError(f"format {fmt!r} is not {WEIGHTS_FORMAT!r}")
        if current is None:
            policy = cls.from_weights(payload, seed=seed)
            policy.invalid_depth = invalid_depth
            return policy, policy.version
        return current, current.load_weights(payload)

    def load_weights(self, payload: bytes, require_newer: bool = True) -> int:
        """Validate and swap in new weights; return the new version. Raises WeightsError, keeping the
        current weights, if the payload is garbage, its config, discrete table, field of view or shapes
        differ, or it is not newer."""
        state, meta = decode_weights(payload)
        try:
            same = ActorConfig.from_dict(meta["config"]).to_dict() == self.config.to_dict()
        except (KeyError, TypeError, ValueError):
            same = False
        if not same:
            raise WeightsError("weights payload was made for a different actor config")
        check_version(meta["version"], self.version if require_newer else None)
        dead_band = _classified_of(meta)
        if dead_band != self.classified:
            raise WeightsError(f"weights payload classifies with dead band {dead_band} (this policy: "
                               f"{self.classified})")
        table = _table(self.config, _discrete_of(meta), dead_band is not None)
        if table != self.discrete_actions:
            raise WeightsError(f"weights payload has another discrete action table {table} "
                               f"(this policy: {self.discrete_actions})")
        fov = _fov_of(meta)
        if fov != self.fov_deg:  # the camera crop was fitted to this policy's field of view
            raise WeightsError(f"weights payload was trained for a field of view of {fov[0]:g} x "
                               f"{fov[1]:g} deg (this policy: {self.fov_deg[0]:g} x {self.fov_deg[1]:g} deg)")
        camera = _camera_of(meta)
        if camera is not None and self.camera is not None and camera != self.camera:
            raise WeightsError(f"weights payload was trained on camera {camera.get('name')!r}, this policy "
                               f"on {self.camera.get('name')!r}")
        validate_state_dict(state, self.actor)
        fresh = Actor(self.config).eval()
        fresh.load_state_dict(state)
        for p in fresh.parameters():
            p.requires_grad_(False)
        self.actor = fresh
        self.version = meta["version"]
        self.random_actions = _exploration_of(meta) == EXPLORE_UNIFORM
        return self.version

    # acting -----------------------------------------------------------------------------------
    def twist(self, action: Any) -> tuple[float, float]:
        """An ``act`` result -> (forward speed m/s, yaw rate rad/s): a discrete index, or a classified
        actor's score through ``classify``, to its table entry; raises ValueError for an index outside
        the table or a non-finite score."""
        if self.classified is not None:
            return self.discrete_actions[classify(action, self.classified)]
        if self.discrete_actions is None:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
            return float(a[0]), float(a[1]) if a.size > 1 else 0.0
        index = int(action)
        if not 0 <= index < len(self.discrete_actions):
            raise ValueError(f"discrete action {index} is not in [0, {len(self.discrete_actions)})")
        return self.discrete_actions[index]

    def network_input(self, depth_m: np.ndarray) -> np.ndarray:
        """Depth metres (H, W) -> the network's float32 (1, S, S), resampled through the trained image's
        size when the payload records its camera (preprocess.depth_to_input ``via``)."""
        cam = self.camera
        via = (int(cam["height"]), int(cam["width"])) if cam is not None else None
        size = self.config.encoder.input_size
        return depth_to_input(depth_m, size, self.max_range_m, self.invalid_depth, via)

    def prepare(self, depth_m: np.ndarray, state: Any = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Depth metres + state -> batched network tensors (1, 1, S, S), (1, state_dim) or None."""
        x = torch.from_numpy(self.network_input(depth_m))[None]
        if self.config.encoder.state_dim == 0:
            return x, None
        if state is None:
            raise ValueError("this policy needs the heading state (cos, sin)")
        s = torch.as_tensor(np.asarray(state, dtype=np.float32).reshape(1, -1))
        return x, s

    @torch.inference_mode()
    def act(self, depth_m: np.ndarray, state: Any = None, deterministic: bool = True) -> np.ndarray | int:
        """One observation -> physical action (float32 [v m/s, yaw rate rad/s]) or discrete index."""
        x, s = self.prepare(depth_m, state)  # validates the observation even when acting at random
        if self.random_actions and not deterministic:
            return self.random_action()
        actor = self.actor
        feat = actor.encoder(x, s)
        if self.config.kind == "categorical":
            logits, _ = actor.dist_params(feat)
            if deterministic:
                return int(logits.argmax(dim=1).item())
            probs = torch.softmax(logits, dim=1)
            return int(torch.multinomial(probs, 1, generator=self._gen).item())
        if deterministic or self.config.kind == "deterministic":
            a = actor.deterministic(feat)
        else:
            mean, log_std = actor.dist_params(feat)
            eps = torch.randn(mean.shape, generator=self._gen)
            a, _ = squashed_gaussian_sample(mean, log_std, eps)
        return actor.to_physical(a)[0].numpy().astype(np.float32)


    @torch.inference_mode()
    def act_batch(self, depth_m: np.ndarray, state: Any = None) -> np.ndarray:
        """Deterministic actions of B observations at once: depth (B, H, W) or (B, 1, H, W) metres and
        state (B, state_dim) -> float32 (B, 2) [v m/s, yaw rate rad/s] or int64 (B,) indices.

        Each image goes through the same ``depth_to_input`` as ``act``; only the network runs batched,
        so an action can differ from ``act``'s in the last float bits (batched matrix products)."""
        d = np.asarray(depth_m, dtype=np.float32)
        if d.ndim == 4 and d.shape[1] == 1:
            d = d[:, 0]
        if d.ndim != 3:
            raise ValueError(f"act_batch: depth must be (B, H, W) or (B, 1, H, W), got {d.shape}")
        x = torch.from_numpy(np.stack([self.network_input(img) for img in d]))
        s = None
        if self.config.encoder.state_dim:
            if state is None:
                raise ValueError("this policy needs the heading state (cos, sin)")
            s = torch.as_tensor(np.asarray(state, dtype=np.float32).reshape(len(d), -1))
        actor = self.actor
        feat = actor.encoder(x, s)
        if self.config.kind == "categorical":
            logits, _ = actor.dist_params(feat)
            return logits.argmax(dim=1).numpy().astype(np.int64)
        return actor.to_physical(actor.deterministic(feat)).numpy().astype(np.float32)

    def random_action(self) -> np.ndarray | int:
        """A uniform action: an index of the discrete table, or uniform within the physical bounds."""
        if self.config.kind == "categorical":
            return int(torch.randint(self.config.n_actions, (1,), generator=self._gen).item())
        low = torch.tensor(self.config.action_low, dtype=torch.float32)
        high = torch.tensor(self.config.action_high, dtype=torch.float32)
        u = torch.rand(low.shape, generator=self._gen)
        return (low + u * (high - low)).numpy().astype(np.float32)


def decode_range(max_range_m: float, policy: Policy | None) -> float:
    """The no-return depth (m) that decodes and clips images: ``max_range_m`` when > 0, else the
    policy's own, else DEFAULT_MAX_RANGE_M (no weights yet)."""
    if max_range_m > 0.0:
        return float(max_range_m)
    return policy.max_range_m if policy is not None else DEFAULT_MAX_RANGE_M


def _exploration_of(meta: dict[str, Any]) -> str:
    """A payload's meta "exploration": EXPLORE_UNIFORM or EXPLORE_POLICY (the default)."""
    value = str(meta.get("exploration", EXPLORE_POLICY))
    if value not in (EXPLORE_UNIFORM, EXPLORE_POLICY):
        raise WeightsError(f"weights payload has an unknown exploration {value!r}")
    return value


def _fov_of(meta: dict[str, Any]) -> tuple[float, float]:
    """(hfov, vfov) in degrees from a payload's meta; DEFAULT_FOV_DEG when it has none."""
    fov = meta.get("fov_deg")
    if fov is None:
        return DEFAULT_FOV_DEG
    try:
        h, v = (float(x) for x in (json.loads(fov) if isinstance(fov, str) else fov))
    except (TypeError, ValueError) as exc:  # json.JSONDecodeError is a ValueError
        raise WeightsError(f"weights payload has an invalid fov_deg {fov!r}") from exc
    if not (0.0 < h < 180.0 and 0.0 < v < 180.0):
        raise WeightsError(f"weights payload fov_deg {fov!r} is outside (0, 180) degrees")
    return h, v


def _camera_of(meta: dict[str, Any]) -> dict[str, Any] | None:
    """The trained camera record of a payload's meta (preprocess.camera_of), WeightsError if malformed."""
    try:
        return camera_of(meta)
    except ValueError as exc:
        raise WeightsError(str(exc)) from None


def _discrete_of(meta: dict[str, Any]) -> Any:
    """The "discrete_actions" of a payload's meta (JSON text or a list); None when it has none."""
    table = meta.get("discrete_actions")
    if isinstance(table, str):
        try:
            table = json.loads(table)
        except ValueError as exc:
            raise WeightsError(f"weights payload has an invalid discrete_actions {table!r}") from exc
    return table


def _classified_of(meta: dict[str, Any]) -> float | None:
    """The dead band of a payload's meta "classified" entry; None when it has none."""
    try:
        return dead_band_of(meta)
    except ClassifiedError as exc:
        raise WeightsError(f"weights payload: {exc}") from None


def _dead_band(config: ActorConfig, dead_band: float | None) -> float | None:
    """A classified actor's validated dead band (None: not classified); WeightsError when the actor is
    no one-output Gaussian in [-1, 1] or the dead band is outside (0, 1)."""
    if dead_band is None:
        return None
    if config.kind != "gaussian" or config.action_low != SCORE_LOW or config.action_high != SCORE_HIGH:
        raise WeightsError(f"a classified actor is a one-output gaussian in [-1, 1], not {config.kind} "
                           f"{config.action_low}..{config.action_high}")
    try:
        return check_dead_band(dead_band)
    except ClassifiedError as exc:
        raise WeightsError(str(exc)) from None


def _table(config: ActorConfig, table: Any, classified: bool = False) -> Table | None:
    """Validated (v, yaw rate) per action of a categorical or classified actor (DEFAULT_DISCRETE_ACTIONS
    when None); None for a continuous actor. Raises WeightsError for a table that does not fit."""
    if config.kind != "categorical" and not classified:
        return None
    if table is None:
        table = DEFAULT_DISCRETE_ACTIONS
    try:
        out = tuple((float(v), float(w)) for v, w in table)
    except (TypeError, ValueError) as exc:
        raise WeightsError(f"discrete_actions {table!r} is not a list of (v, yaw rate) pairs") from exc
    if len(out) != config.n_actions or not all(math.isfinite(x) for a in out for x in a):
        raise WeightsError(f"discrete_actions {table!r}: need {config.n_actions} finite (v, yaw rate) pairs")
    return out
