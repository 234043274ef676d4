"""DAC-SAC networks: convolutional self-attention, depth encoder, actors and twin critics.

Layout (paper Sec. III.C/D, Fig. 3; placement chosen for a 2-core CPU, see docs/learner.md):

    depth (1, S, S) in [0, 1]  (S = input_size, default 32)
      conv1 3x3 stride 2  -> c1 x S/2 x S/2    (16x16 at S = 32)
      conv2 3x3 stride 2  -> c2 x S/4          (8x8)
      attn1               (S/4)^2 positions    (64)
      conv3 3x3 stride 1  -> c3 x S/4
      pool1 max 2         -> c3 x S/8          (4x4)
      attn2               (S/8)^2 positions    (16)
      conv4 3x3 stride 1  -> c4 x S/8
      pool2 max 2         -> c4 x S/16         (2x2)
      flatten, FC -> feature_dim, LayerNorm, tanh
      concat heading state (cos, sin) -> feature_dim + 2

Every module here works on tensors only; nothing depends on the simulator or the trainer.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from dacsac_policy.network_config import ActorConfig, EncoderConfig

LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0


class ConvSelfAttention(nn.Module):
    """Convolutional self-attention (paper Sec. III.D, eq. 5; SAGAN form).

    Q, K, V are 1x1 convolutions of X (B, C, H, W), computed together as one per-position linear map
    ``qkv`` (a 1x1 convolution is exactly that; one matmul is ~2x faster on CPU than three convs).
    A = softmax over positions of Q K^T (B, N, N) with N = H W; O = V A^T reshaped to (B, C, H, W);
    Y = gamma * O + X with gamma a learnable scalar initialised to 0, so a fresh layer is the identity.
    """

    def __init__(self, channels: int, reduction: int = 8) -> None:
        super().__init__()
        self.channels = channels
        self.qk_dim = max(1, channels // reduction)
        self.qkv = nn.Linear(channels, 2 * self.qk_dim + channels)
        self.gamma = nn.Parameter(torch.zeros(1))

    def project(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Q (B, N, d), K (B, N, d), V (B, N, C) of positions n = row * W + col."""
        qkv = self.qkv(x.flatten(2).transpose(1, 2))
        q, k, v = qkv.split([self.qk_dim, self.qk_dim, self.channels], dim=2)
        return q, k, v

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        q, k, v = self.project(x)
        a = torch.softmax(q @ k.transpose(1, 2), dim=-1)
        o = (a @ v).transpose(1, 2).reshape(b, c, h, w)  # O = V A^T in channel-major form
        return self.gamma * o + x


class Encoder(nn.Module):
    """Depth (B, 1, S, S) in [0, 1] plus heading state (B, state_dim) -> features (B, out_dim)."""

    def __init__(self, cfg: EncoderConfig) -> None:
        super().__init__()
        self.cfg = cfg
        c1, c2, c3, c4 = cfg.channels
        self.conv1 = nn.Conv2d(1, c1, 3, stride=2, padding=1)
        self.conv2 = nn.Conv2d(c1, c2, 3, stride=2, padding=1)
        self.conv3 = nn.Conv2d(c2, c3, 3, padding=1)
        self.pool1 = nn.MaxPool2d(2)
        self.conv4 = nn.Conv2d(c3, c4, 3, padding=1)
        self.pool2 = nn.MaxPool2d(2)
        self.late = cfg.attention_layout == "late"
        a1, a2 = (c3, c4) if self.late else (c2, c3)
        r = cfg.attention_reduction
        self.attn1: nn.Module = ConvSelfAttention(a1, r) if cfg.attention else nn.Identity()
        self.attn2: nn.Module = ConvSelfAttention(a2, r) if cfg.attention else nn.Identity()
        side = cfg.input_size // 16
        self.fc = nn.Linear(c4 * side * side, cfg.feature_dim)
        self.norm = nn.LayerNorm(cfg.feature_dim)
        self.out_dim = cfg.feature_dim + cfg.state_dim

    def trunk(self, depth: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.conv1(depth))
        x = F.relu(self.conv2(x))
        if self.late:
            x = self.attn1(self.pool1(F.relu(self.conv3(x))))
            x = self.pool2(self.attn2(F.relu(self.conv4(x))))
        else:
            x = self.attn2(self.pool1(F.relu(self.conv3(self.attn1(x)))))
            x = self.pool2(F.relu(self.conv4(x)))
        return torch.tanh(self.norm(self.fc(x.flatten(1))))

    def forward(self, depth: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        feat = self.trunk(depth)
        if self.cfg.state_dim:
            if state is None:
                raise ValueError("Encoder was built with state_dim > 0 but no state was given")
            feat = torch.cat([feat, state], dim=1)
        return feat


def mlp(inp: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inp, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, out)
    )


class Actor(nn.Module):
    """Encoder + FC + heads. Outputs normalized actions in [-1, 1] (continuous) or logits (categorical).

    The encoder may be the critic's own module (shared); the learner then feeds ``head`` detached
    features and only optimises the head, while the exported actor stays self-contained.
    """

    def __init__(self, cfg: ActorConfig, encoder: Encoder | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = encoder if encoder is not None else Encoder(cfg.encoder)
        d = self.encoder.out_dim
        self.fc = nn.Sequential(nn.Linear(d, cfg.hidden_dim), nn.ReLU())
        if cfg.kind == "gaussian":
            self.mean = nn.Linear(cfg.hidden_dim, cfg.action_dim)
            self.log_std = nn.Linear(cfg.hidden_dim, cfg.action_dim)
        else:
            self.mean = nn.Linear(cfg.hidden_dim, cfg.action_dim)
        # Centre and half-range in numpy float32 (the same values as torch float32 arithmetic): on meta
        # tensors (weights.actor_numel builds the actor there) that arithmetic goes through a torch
        # reference op that imports torch._dynamo, ~1.2 s at a node's first weights message.
        low = np.asarray(cfg.action_low, dtype=np.float32)
        high = np.asarray(cfg.action_high, dtype=np.float32)
        self.register_buffer("action_center", torch.tensor((high + low) / 2), persistent=False)
        self.register_buffer("action_scale", torch.tensor((high - low) / 2), persistent=False)

    def head_params(self) -> list[nn.Parameter]:
        """Parameters outside the encoder (what the actor optimiser trains when sharing)."""
        enc = {id(p) for p in self.encoder.parameters()}
        return [p for p in self.parameters() if id(p) not in enc]

    def dist_params(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Gaussian: (mean, log_std) of the pre-tanh normal; others: (output, None)."""
        h = self.fc(feat)
        if self.cfg.kind == "gaussian":
            log_std = torch.clamp(self.log_std(h), LOG_STD_MIN, LOG_STD_MAX)
            return self.mean(h), log_std
        return self.mean(h), None

    def sample(
        self, feat: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Gaussian only: reparameterised normalized action in (-1, 1) and its log-prob (B,)."""
        mean, log_std = self.dist_params(feat)
        assert log_std is not None
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        return squashed_gaussian_sample(mean, log_std, eps)

    def deterministic(self, feat: torch.Tensor) -> torch.Tensor:
        """Normalized deterministic action (tanh of mean), or argmax index as float for categorical."""
        out, _ = self.dist_params(feat)
        if self.cfg.kind == "categorical":
            return out.argmax(dim=1, keepdim=True).to(torch.float32)
        return torch.tanh(out)

    def to_physical(self, a_norm: torch.Tensor) -> torch.Tensor:
        """[-1, 1] -> physical units (m/s, rad/s)."""
        return a_norm * self.action_scale + self.action_center

    def to_normalized(self, a_phys: torch.Tensor) -> torch.Tensor:
        """Physical units -> [-1, 1], clamped."""
        return torch.clamp((a_phys - self.action_center) / self.action_scale, -1.0, 1.0)

    def forward(self, depth: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        """Deterministic physical action (B, action_dim), or (B, 1) action index for categorical."""
        a = self.deterministic(self.encoder(depth, state))
        return a if self.cfg.kind == "categorical" else self.to_physical(a)


def squashed_gaussian_sample(
    mean: torch.Tensor, log_std: torch.Tensor, eps: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """a = tanh(mean + std * eps) and log p(a) (B,) of the squashed density on (-1, 1)^d.

    log p(a) = sum_i [log N(u_i; mean_i, std_i) - log(1 - tanh(u_i)^2)], the tanh Jacobian computed
    stably as 2 (log 2 - u - softplus(-2u)). Add -sum(log scale) for the density of physical actions.
    """
    u = mean + log_std.exp() * eps
    normal_lp = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)
    jac = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return torch.tanh(u), (normal_lp - jac).sum(dim=1)
