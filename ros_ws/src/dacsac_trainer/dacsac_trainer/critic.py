"""The training-only critic of DAC-SAC: the actor's encoder (dacsac_policy.networks, the paper's CNN
with two convolutional self-attention layers) followed by twin Q heads. Flight needs only the actor, so
the critic lives here, beside the algorithms that train it."""

from __future__ import annotations

import torch
from dacsac_policy.networks import ActorConfig, Encoder, mlp
from torch import nn


class Critic(nn.Module):
    """Encoder + action -> twin Q heads (one shared encoder, SAC-AE/DrQ practice).

    Continuous: q(feat, a_norm) -> (q1, q2), each (B,). Categorical: q_all(feat) -> (B, n) twice.
    """

    def __init__(self, cfg: ActorConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg.encoder)
        d = self.encoder.out_dim
        discrete = cfg.kind == "categorical"
        inp = d if discrete else d + cfg.action_dim
        out = cfg.action_dim if discrete else 1
        self.q1 = mlp(inp, cfg.hidden_dim, out)
        self.q2 = mlp(inp, cfg.hidden_dim, out)

    def q(self, feat: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.cfg.kind == "categorical":
            q1, q2 = self.q1(feat), self.q2(feat)
            idx = action.long().view(-1, 1)
            return q1.gather(1, idx).squeeze(1), q2.gather(1, idx).squeeze(1)
        x = torch.cat([feat, action], dim=1)
        return self.q1(x).squeeze(1), self.q2(x).squeeze(1)

    def q_all(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q1(feat), self.q2(feat)

    def forward(
        self, depth: torch.Tensor, state: torch.Tensor | None, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q(self.encoder(depth, state), action)
