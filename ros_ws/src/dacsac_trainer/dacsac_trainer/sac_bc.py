"""SAC with a behaviour-cloning term on the success pool (TD3+BC form): the algorithm of
``dacsac train-offline`` (bags/offline.py, which loads the bags) and of the online fine-tuning of its
checkpoints (``dacsac train --resume``, ``learner.finetune_agent``), and the clone term the Learner can add
after a pass (``learning.clone_after_pass``).

    actor loss = E[ alpha log pi(a|s) - lam Q(s, a~pi) ] + bc_weight * E_success[ |mu(s) - a_data|^2 ]
    lam = q_weight / mean |Q(s, a~pi)|   (detached, so the Q term's scale does not depend on rewards)

with mu the actor's deterministic (tanh mean) action and a_data the recorded action, both in normalised
units. The clone term applies to the batch rows flagged ``bc_mask`` (the success pool's share of a DEBP
batch), so the actor imitates flights that arrived and never the random or crashing ones. The critic,
targets, temperature and encoder are SAC's, unchanged. ROS-free, bag-free.
"""

from __future__ import annotations

from typing import Any

import torch

from dacsac_trainer.sac import SAC


def bc_weight_at(weight: float, decay_updates: int, online_updates: int, final: float = 0.0) -> float:
    """The clone term's weight at online update ``online_updates`` (0, 1, ...) after an offline phase:
    ``weight`` going linearly to ``final`` over ``decay_updates`` updates, then ``final``
    (``decay_updates`` 0: ``final`` at once)."""
    if decay_updates <= 0 or online_updates >= decay_updates:
        return float(final)
    frac = max(0, online_updates) / decay_updates
    return float(weight) + (float(final) - float(weight)) * frac


class OfflineSAC(SAC):
    """SAC whose actor step adds the clone term on the batch rows flagged ``bc_mask`` (module doc).

    SAC's own actor step runs unchanged; two hooks add to it: ``_actor_features`` keeps the features
    the actor head reads, ``_step`` adds ``bc_weight * mean|Q| / q_weight * BC`` to the actor loss. That
    is TD3+BC's ``lam Q - BC`` divided by ``lam`` (Adam is invariant to the scale of a loss), with mean|Q|
    a running mean over the critic's recent batches.

    Offline (``online_from`` None) the weight is ``bc_weight`` throughout. Online (``online_from`` = the
    update count the offline phase ended at) it is :func:`bc_weight_at` of the online updates so far,
    and the first ``critic_warmup_updates`` online updates skip the actor and temperature steps."""

    uses_success_mask = True  # Learner.sample_batch adds bc_mask
    bc_weight = 1.0
    q_weight = 2.5

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._q_scale: float | None = None
        self._afeat: torch.Tensor | None = None
        self._bc = 0.0
        self.online_from: int | None = None
        self.bc_decay_updates = 0
        self.bc_final_weight = 0.0
        self.critic_warmup_updates = 0

    def online_updates(self) -> int:
        return 0 if self.online_from is None else self.updates - self.online_from

    def current_bc_weight(self) -> float:
        if self.online_from is None:
            return self.bc_weight
        u = self.online_updates()
        return bc_weight_at(self.bc_weight, self.bc_decay_updates, u, self.bc_final_weight)

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        self._batch = batch
        self._bc = 0.0
        weight = self.current_bc_weight()
        stats = super().update(batch)
        q = abs(stats["q_mean"])
        self._q_scale = max(q, 1e-3) if self._q_scale is None else 0.99 * self._q_scale + 0.01 * q
        stats["bc_loss"] = self._bc
        stats["bc_weight"] = weight
        return stats

    def _update_actor(
        self, obs: torch.Tensor, st: torch.Tensor | None, feat: torch.Tensor
    ) -> dict[str, float]:
        if self.online_from is not None and self.online_updates() < self.critic_warmup_updates:
            return {}  # online critic warm-up: the actor keeps its offline policy
        return super()._update_actor(obs, st, feat)

    def state_dict(self) -> dict[str, Any]:
        d = super().state_dict()
        d["bc_q_scale"] = -1.0 if self._q_scale is None else float(self._q_scale)
        return d

    def load_state_dict(self, d: dict[str, Any]) -> None:
        super().load_state_dict(d)
        q = float(d.get("bc_q_scale", -1.0))
        self._q_scale = None if q < 0 else q

    def _actor_features(
        self, obs: torch.Tensor, state: torch.Tensor | None, critic_feat: torch.Tensor
    ) -> torch.Tensor:
        self._afeat = super()._actor_features(obs, state, critic_feat)
        return self._afeat

    def _step(self, opt: torch.optim.Optimizer, loss: torch.Tensor, params: list[Any]) -> None:
        weight = self.current_bc_weight()
        if opt is self.actor_opt and weight > 0 and self._afeat is not None:
            batch = self._batch
            err = (
                (self.actor.deterministic(self._afeat) - self.actor.to_normalized(batch["action"])) ** 2
            ).sum(1)
            mask = batch.get("bc_mask")
            bc = err.mean() if mask is None else (err * mask).sum() / mask.sum().clamp_min(1.0)
            self._bc = float(bc.detach())
            q_scale = 1.0 if self._q_scale is None else max(self._q_scale, 1e-3)
            loss = loss + weight * q_scale / self.q_weight * bc
        super()._step(opt, loss, params)


def is_offline_checkpoint(extra: dict[str, Any] | None) -> bool:
    """A checkpoint written by train-offline (or by a fine-tuning run resumed from one)."""
    return bool(extra) and "offline_updates" in extra  # type: ignore[operator]
