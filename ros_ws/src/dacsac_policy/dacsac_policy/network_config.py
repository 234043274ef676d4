"""The shapes of the DAC-SAC networks (dacsac_policy.networks): the depth encoder's and the actor's,
plain dataclasses without torch, so that a learner config (dacsac_trainer.config) reads, checks and
writes them in a process that builds no network (``dacsac ros-train`` starting its nodes: importing
torch costs seconds of CPU a process). ``dacsac_policy.networks`` exports both as well."""

from __future__ import annotations

import struct
from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass
class EncoderConfig:
    """Shape of the depth encoder.

    input_size: network input side in pixels (square); the depth image is area-downsampled to it.
    channels: output channels of conv1..conv4.
    attention: False removes both self-attention layers (the "SAC without attention" baseline).
    attention_layout: "late" puts both attention layers on the S/8 map (4x4 = 16 positions at S = 32:
    after pool1 and after conv4); "early" puts attn1 on the S/4 map (8x8 = 64 positions, after conv2)
    and attn2 after pool1.
    feature_dim: width of the fully connected layer after the conv trunk.
    state_dim: length of the heading state appended after the FC layer (0 for depth only).
    state_layout: what the state holds (STATE_LAYOUTS): "heading", (cos, sin) of the heading error to
    the goal (state_dim 2, or 0 for depth only); "heading_command", those plus the command the policy
    issued for the previous frame, v (m/s) and yaw rate (rad/s), 0 and 0 before the first (state_dim 4;
    uav_sim EnvConfig.state_command in training, the node's own last command in flight).
    """

    input_size: int = 32
    channels: tuple[int, int, int, int] = (8, 16, 16, 32)
    attention: bool = True
    attention_layout: str = "late"
    attention_reduction: int = 8
    feature_dim: int = 64
    state_dim: int = 2
    state_layout: str = "heading"

    def __post_init__(self) -> None:
        if self.state_layout not in STATE_LAYOUTS:
            raise ValueError(f"EncoderConfig.state_layout must be one of {sorted(STATE_LAYOUTS)}, "
                             f"got {self.state_layout!r}")
        if self.state_dim not in STATE_LAYOUTS[self.state_layout]:
            raise ValueError(f"EncoderConfig.state_dim {self.state_dim} does not fit state_layout "
                             f"{self.state_layout!r} (allowed: {STATE_LAYOUTS[self.state_layout]})")
        self.channels = tuple(int(c) for c in self.channels)  # YAML gives lists
        if len(self.channels) != 4:
            raise ValueError(f"EncoderConfig.channels needs 4 entries, got {self.channels}")
        if self.attention_layout not in ("early", "late"):
            raise ValueError(
                f"EncoderConfig.attention_layout must be early or late, got {self.attention_layout!r}"
            )
        if self.input_size % 16 != 0 or self.input_size < 16:
            raise ValueError(f"EncoderConfig.input_size must be a multiple of 16, got {self.input_size}")

    @property
    def state_has_command(self) -> bool:
        """True when the state carries the previous command (state_layout heading_command)."""
        return self.state_layout == "heading_command"


STATE_LAYOUTS = {"heading": (0, 2), "heading_command": (4,)}  # layout -> the state_dim values it allows


@dataclass
class ActorConfig:
    """Actor (policy) network and its action space.

    kind: "gaussian" (SAC, tanh-squashed), "deterministic" (TD3) or "categorical" (SAC-Discrete).
    action_low / action_high: physical bounds (m/s, rad/s) for continuous kinds.
    n_actions: number of discrete actions for "categorical" (forward, left, right).
    Bounds are kept at float32 precision, the precision the network computes and a payload stores
    them in, so a config read back from any payload equals the one that made it.
    """

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    kind: str = "gaussian"
    hidden_dim: int = 128
    action_low: tuple[float, ...] = (0.5, -1.0471975511965976)
    action_high: tuple[float, ...] = (2.0, 1.0471975511965976)
    n_actions: int = 3

    def __post_init__(self) -> None:
        if isinstance(self.encoder, dict):
            self.encoder = EncoderConfig(**self.encoder)
        self.action_low = tuple(_float32(v) for v in self.action_low)
        self.action_high = tuple(_float32(v) for v in self.action_high)
        if self.kind not in ("gaussian", "deterministic", "categorical"):
            raise ValueError(
                f"ActorConfig.kind must be gaussian, deterministic or categorical, got {self.kind!r}"
            )
        if len(self.action_low) != len(self.action_high):
            raise ValueError("ActorConfig.action_low and action_high differ in length")
        if any(hi <= lo for lo, hi in zip(self.action_low, self.action_high, strict=True)):
            raise ValueError("ActorConfig.action_high must exceed action_low in every dimension")

    @property
    def action_dim(self) -> int:
        """Length of the continuous action vector (1 index for categorical)."""
        return self.n_actions if self.kind == "categorical" else len(self.action_low)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["encoder"]["channels"] = list(d["encoder"]["channels"])
        d["action_low"] = list(d["action_low"])
        d["action_high"] = list(d["action_high"])
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ActorConfig:
        d = dict(d)
        d["encoder"] = EncoderConfig(**d.get("encoder", {}))
        return ActorConfig(**d)


def _float32(value: float) -> float:
    """``value`` rounded to the nearest float32, as a Python float."""
    return struct.unpack("<f", struct.pack("<f", float(value)))[0]
