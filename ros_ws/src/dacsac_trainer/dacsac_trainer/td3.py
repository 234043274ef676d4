"""TD3 baseline (deterministic actor, twin critics, target smoothing, delayed actor) on the same encoder."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from dacsac_policy.networks import ActorConfig
from torch.nn import functional as F

from dacsac_trainer.config import TrainConfig
from dacsac_trainer.sac import Agent, soft_update


class TD3(Agent):
    """Fujimoto et al. 2018, with noise in normalized action units [-1, 1]."""

    actor_kind = "deterministic"

    def __init__(self, cfg: TrainConfig, actor_cfg: ActorConfig, generator: torch.Generator) -> None:
        super().__init__(cfg, actor_cfg, generator)
        self.actor_target = copy.deepcopy(self.actor)
        if self.shared:  # the target actor reads the target critic's encoder
            self.actor_target.encoder = self.critic_target.encoder
        for p in self.actor_target.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def act(self, depth: torch.Tensor, state: torch.Tensor | None, deterministic: bool) -> np.ndarray:
        return self.act_batch(depth, state, deterministic)[0]

    @torch.no_grad()
    def act_batch(self, depth: torch.Tensor, state: torch.Tensor | None, deterministic: bool) -> np.ndarray:
        """Physical actions float32 (B, action_dim) of a batch, exploration noise unless deterministic."""
        a = self.actor.deterministic(self.actor.encoder(depth, state))
        if not deterministic:
            noise = torch.randn(a.shape, generator=self.gen) * self.cfg.td3.exploration_noise
            a = (a + noise).clamp(-1.0, 1.0)
        return self.actor.to_physical(a).numpy().astype(np.float32)

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        obs, nxt = self._augment(batch)
        st, nst = self._state(batch["state"]), self._state(batch["next_state"])
        td3 = self.cfg.td3
        with torch.no_grad():
            tfeat = self.critic_target.encoder(nxt, nst)
            afeat = tfeat if self.shared else self.actor_target.encoder(nxt, nst)
            na = self.actor_target.deterministic(afeat)
            noise = (torch.randn(na.shape, generator=self.gen) * td3.policy_noise).clamp(
                -td3.noise_clip, td3.noise_clip
            )
            na = (na + noise).clamp(-1.0, 1.0)
            tq1, tq2 = self.critic_target.q(tfeat, na)
            gamma = batch.get("discount", self.cfg.sac.gamma)  # gamma^m of an m-step transition
            target = batch["reward"] + gamma * (1.0 - batch["done"]) * torch.min(tq1, tq2)
        feat = self.critic.encoder(obs, st)
        q1, q2 = self.critic.q(feat, self.actor.to_normalized(batch["action"]))
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        self._step(self.critic_opt, critic_loss, list(self.critic.parameters()))
        stats = {"critic_loss": float(critic_loss.detach()), "q_mean": float(q1.detach().mean())}
        if self.updates % td3.policy_delay == 0:
            f = self._actor_features(obs, st, feat)
            for p in self.critic.q1.parameters():
                p.requires_grad_(False)
            try:
                actor_loss = -self.critic.q1(
                    torch.cat([feat.detach(), self.actor.deterministic(f)], 1)
                ).mean()
            finally:
                for p in self.critic.q1.parameters():
                    p.requires_grad_(True)
            params = [p for g in self.actor_opt.param_groups for p in g["params"]]
            self._step(self.actor_opt, actor_loss, params)
            stats["actor_loss"] = float(actor_loss.detach())
            self._update_targets()
            heads = [m for n, m in self.actor.named_children() if n != "encoder"]
            heads_t = [m for n, m in self.actor_target.named_children() if n != "encoder"]
            for t, s in zip(heads_t, heads, strict=True):
                soft_update(t, s, self.cfg.sac.tau)
            if not self.shared:
                soft_update(self.actor_target.encoder, self.actor.encoder, self.cfg.sac.encoder_tau)
        self.updates += 1
        return stats

    def state_dict(self) -> dict[str, Any]:
        d = self.base_state_dict()
        d["actor_target"] = self.actor_target.state_dict()
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self.load_base_state_dict(d)
        self.actor_target.load_state_dict(d["actor_target"])
