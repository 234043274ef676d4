"""SAC update rules on batches (continuous tanh-Gaussian and SAC-Discrete); nothing about environments.

Batches are dicts of float32 tensors from ``buffers.DualPool.sample``: depth, state, action
(physical units; discrete: index), reward, next_depth, next_state, done (1 = terminated, no bootstrap)
and discount (gamma^m of an m-step transition, sac.n_step).
Temperature: alpha = exp(log_alpha), trained on eq. 4, F(alpha) = E[-alpha log pi(a|s) - alpha H_target],
through log_alpha; with sac.max_alpha set, clipped to that ceiling after each step.
Flight actor: with sac.flight_ema set, ``flight_actor`` (what acts and is exported) is a Polyak average
of the trained ``actor``, encoder included; otherwise it is the trained actor itself.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import torch
from dacsac_policy.networks import Actor, ActorConfig
from torch import nn
from torch.nn import functional as F

from dacsac_trainer.config import TrainConfig
from dacsac_trainer.critic import Critic


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source, parameter by parameter (Polyak)."""
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            t.lerp_(s, tau)


def random_shift(x: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """DrQ random shift: replicate-pad by ``pad`` px, crop back at a random offset per sample."""
    b, c, h, w = x.shape
    padded = F.pad(x, (pad, pad, pad, pad), mode="replicate")
    ox = torch.randint(0, 2 * pad + 1, (b,), generator=generator)
    oy = torch.randint(0, 2 * pad + 1, (b,), generator=generator)
    rows = (oy.view(b, 1) + torch.arange(h).view(1, h)).view(b, 1, h, 1).expand(b, c, h, w + 2 * pad)
    taken = padded.gather(2, rows)
    cols = (ox.view(b, 1) + torch.arange(w).view(1, w)).view(b, 1, 1, w).expand(b, c, h, w)
    return taken.gather(3, cols)


def actor_config_for(
    cfg: TrainConfig, action_low: Any, action_high: Any, n_actions: int, kind: str
) -> ActorConfig:
    return ActorConfig(
        encoder=copy.deepcopy(cfg.network.encoder),
        kind=kind,
        hidden_dim=cfg.network.hidden_dim,
        action_low=tuple(float(v) for v in action_low),
        action_high=tuple(float(v) for v in action_high),
        n_actions=n_actions,
    )


class Agent:
    """Shared parts of SAC and TD3: critic, target critic, actor on the (shared) encoder, augmentation."""

    actor_kind = "gaussian"

    def __init__(self, cfg: TrainConfig, actor_cfg: ActorConfig, generator: torch.Generator) -> None:
        self.cfg = cfg
        self.actor_cfg = actor_cfg
        self.gen = generator
        # channels_last (NHWC) weights: oneDNN then runs the trunk's convs, pools and their backward in
        # NHWC, about 13 % less time per update at batch 128 on the 2-core CPU (interleaved A/B in one
        # process, median of 15 blocks: 20.1 vs 23.1 ms). Values are unchanged; exported weights are
        # made contiguous (dacsac_policy.weights.encode_weights).
        self.critic = Critic(actor_cfg).to(memory_format=torch.channels_last)
        self.critic_target = copy.deepcopy(self.critic)
        for p in self.critic_target.parameters():
            p.requires_grad_(False)
        shared = cfg.network.actor_shares_encoder
        self.actor = Actor(actor_cfg, encoder=self.critic.encoder if shared else None)
        if not shared:
            self.actor.encoder.to(memory_format=torch.channels_last)
        self.flight_actor = self.actor  # what acts and is exported (SAC may average it: sac.flight_ema)
        actor_params = self.actor.head_params() if shared else list(self.actor.parameters())
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.sac.critic_lr, fused=True)
        self.actor_opt = torch.optim.Adam(actor_params, lr=cfg.sac.actor_lr, fused=True)
        self.updates = 0

    @property
    def shared(self) -> bool:
        return self.cfg.network.actor_shares_encoder

    def _augment(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        obs, nxt = batch["depth"], batch["next_depth"]
        if self.cfg.augment.random_shift:
            obs = random_shift(obs, self.cfg.augment.pad, self.gen)
            nxt = random_shift(nxt, self.cfg.augment.pad, self.gen)
        return obs, nxt

    def _state(self, s: torch.Tensor) -> torch.Tensor | None:
        return s if self.actor_cfg.encoder.state_dim else None

    def _actor_features(
        self, obs: torch.Tensor, state: torch.Tensor | None, critic_feat: torch.Tensor
    ) -> torch.Tensor:
        return critic_feat.detach() if self.shared else self.actor.encoder(obs, state)

    def _step(self, opt: torch.optim.Optimizer, loss: torch.Tensor, params: list[nn.Parameter]) -> None:
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.sac.grad_clip:
            nn.utils.clip_grad_norm_(params, self.cfg.sac.grad_clip, foreach=True)
        opt.step()

    def _update_targets(self) -> None:
        enc_t, enc = self.critic_target.encoder, self.critic.encoder
        soft_update(enc_t, enc, self.cfg.sac.encoder_tau)
        for name in ("q1", "q2"):
            soft_update(getattr(self.critic_target, name), getattr(self.critic, name), self.cfg.sac.tau)

    def attention_gammas(self) -> dict[str, float]:
        """The critic encoder's attention scales (logged as update/gamma_* in TensorBoard)."""
        enc = self.critic.encoder
        return {
            f"gamma_{name}": float(layer.gamma.detach())
            for name, layer in (("attn1", enc.attn1), ("attn2", enc.attn2))
            if hasattr(layer, "gamma")
        }

    def optimizers(self) -> dict[str, tuple[torch.optim.Optimizer, float]]:
        """Every optimizer with its configured learning rate (Learner._apply_lr_scale scales them)."""
        sac = self.cfg.sac
        return {"critic": (self.critic_opt, sac.critic_lr), "actor": (self.actor_opt, sac.actor_lr)}

    def base_state_dict(self) -> dict[str, Any]:
        return {
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor": self.actor.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "updates": self.updates,
        }

    def load_base_state_dict(self, d: dict[str, Any]) -> None:
        self.critic.load_state_dict(d["critic"])
        self.critic_target.load_state_dict(d["critic_target"])
        self.actor.load_state_dict(d["actor"])
        self.critic_opt.load_state_dict(d["critic_opt"])
        self.actor_opt.load_state_dict(d["actor_opt"])
        self.updates = int(d["updates"])


class SAC(Agent):
    """Soft actor-critic with twin critics, Polyak targets and automatic temperature."""

    def __init__(self, cfg: TrainConfig, actor_cfg: ActorConfig, generator: torch.Generator) -> None:
        super().__init__(cfg, actor_cfg, generator)
        self.discrete = actor_cfg.kind == "categorical"
        self.log_alpha = torch.tensor(math.log(cfg.sac.init_alpha), requires_grad=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.sac.alpha_lr, fused=True)
        if cfg.sac.target_entropy is not None:
            self.target_entropy = float(cfg.sac.target_entropy)
        elif self.discrete:
            self.target_entropy = cfg.sac.discrete_target_entropy_ratio * math.log(actor_cfg.n_actions)
        else:
            self.target_entropy = -float(actor_cfg.action_dim)
        if cfg.sac.flight_ema is not None:
            self.flight_actor = copy.deepcopy(self.actor)  # its own encoder, even when the actor shares
            for p in self.flight_actor.parameters():
                p.requires_grad_(False)

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    # acting ------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, depth: torch.Tensor, state: torch.Tensor | None, deterministic: bool) -> np.ndarray | int:
        out = self.act_batch(depth, state, deterministic)
        return int(out[0]) if self.discrete else out[0]

    @torch.no_grad()
    def act_batch(self, depth: torch.Tensor, state: torch.Tensor | None, deterministic: bool) -> np.ndarray:
        """Actions of a batch from the flight actor: float32 (B, action_dim) physical, or int64 (B,)
        indices (discrete)."""
        actor = self.flight_actor
        feat = actor.encoder(depth, state)
        if self.discrete:
            logits, _ = actor.dist_params(feat)
            if deterministic:
                return logits.argmax(1).numpy().astype(np.int64)
            picks = torch.multinomial(torch.softmax(logits, 1), 1, generator=self.gen)
            return picks[:, 0].numpy().astype(np.int64)
        a = actor.deterministic(feat) if deterministic else actor.sample(feat, self.gen)[0]
        return actor.to_physical(a).numpy().astype(np.float32)

    # learning ----------------------------------------------------------------------------------
    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """One gradient step of critic, actor and temperature; returns scalar diagnostics."""
        obs, nxt = self._augment(batch)
        st, nst = self._state(batch["state"]), self._state(batch["next_state"])
        reward, done = batch["reward"], batch["done"]
        gamma = batch.get("discount", self.cfg.sac.gamma)  # gamma^m of an m-step transition
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            tfeat = self.critic_target.encoder(nxt, nst)
            if self.cfg.network.next_action_from_target_encoder and self.shared:
                nfeat = tfeat  # the actor head reads (target) critic-encoder features
            else:
                nfeat = self.critic.encoder(nxt, nst) if self.shared else self.actor.encoder(nxt, nst)
            if self.discrete:
                logits, _ = self.actor.dist_params(nfeat)
                logp = F.log_softmax(logits, 1)
                tq1, tq2 = self.critic_target.q_all(tfeat)
                v = (logp.exp() * (torch.min(tq1, tq2) - alpha * logp)).sum(1)
            else:
                na, nlogp = self.actor.sample(nfeat, self.gen)
                tq1, tq2 = self.critic_target.q(tfeat, na)
                v = torch.min(tq1, tq2) - alpha * nlogp
            target = reward + gamma * (1.0 - done) * v
        feat = self.critic.encoder(obs, st)
        action = batch["action"] if self.discrete else self.actor.to_normalized(batch["action"])
        q1, q2 = self.critic.q(feat, action)
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        self._step(self.critic_opt, critic_loss, list(self.critic.parameters()))
        stats = {
            "critic_loss": float(critic_loss.detach()),
            "q_mean": float(q1.detach().mean()),
            "alpha": float(alpha),
        }
        if self.updates % self.cfg.sac.actor_update_every == 0:
            stats.update(self._update_actor(obs, st, feat))
        self._update_targets()
        self.updates += 1
        stats.update(self.attention_gammas())
        return stats

    def _update_actor(
        self, obs: torch.Tensor, st: torch.Tensor | None, feat: torch.Tensor
    ) -> dict[str, float]:
        afeat = self._actor_features(obs, st, feat)
        qfeat = feat.detach()
        alpha = self.log_alpha.detach().exp()
        critic_params = list(self.critic.q1.parameters()) + list(self.critic.q2.parameters())
        for p in critic_params:
            p.requires_grad_(False)
        try:
            if self.discrete:
                logits, _ = self.actor.dist_params(afeat)
                logp_all = F.log_softmax(logits, 1)
                p_all = logp_all.exp()
                q1, q2 = self.critic.q_all(qfeat)
                actor_loss = (p_all * (alpha * logp_all - torch.min(q1, q2))).sum(1).mean()
                logp = (p_all * logp_all).sum(1)  # = -entropy per state
            else:
                a, logp = self.actor.sample(afeat, self.gen)
                q1, q2 = self.critic.q(qfeat, a)
                actor_loss = (alpha * logp - torch.min(q1, q2)).mean()
        finally:
            for p in critic_params:
                p.requires_grad_(True)
        params = [p for g in self.actor_opt.param_groups for p in g["params"]]
        self._step(self.actor_opt, actor_loss, params)
        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()
        if self.cfg.sac.max_alpha is not None:
            with torch.no_grad():
                self.log_alpha.clamp_(max=math.log(float(self.cfg.sac.max_alpha)))
        if self.flight_actor is not self.actor:
            soft_update(self.flight_actor, self.actor, float(self.cfg.sac.flight_ema))
        return {
            "actor_loss": float(actor_loss.detach()),
            "entropy": float(-logp.detach().mean()),
            "alpha_loss": float(alpha_loss.detach()),
        }

    def optimizers(self) -> dict[str, tuple[torch.optim.Optimizer, float]]:
        return {**super().optimizers(), "alpha": (self.alpha_opt, self.cfg.sac.alpha_lr)}

    def state_dict(self) -> dict[str, Any]:
        d = self.base_state_dict()
        d["log_alpha"] = self.log_alpha.detach().clone()
        d["alpha_opt"] = self.alpha_opt.state_dict()
        if self.flight_actor is not self.actor:
            d["flight_actor"] = self.flight_actor.state_dict()
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self.load_base_state_dict(d)
        with torch.no_grad():
            self.log_alpha.copy_(d["log_alpha"])
        self.alpha_opt.load_state_dict(d["alpha_opt"])
        if self.flight_actor is not self.actor:
            # a checkpoint made without the average starts it at the trained actor
            self.flight_actor.load_state_dict(d.get("flight_actor", d["actor"]))
