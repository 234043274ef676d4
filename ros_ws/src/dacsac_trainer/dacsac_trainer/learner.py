"""Learner: finished episodes in, DEBP routing, delayed learning, versioned actor weights out.

Shared by the in-process trainer (``dacsac train``) and ``trainer_node``. Observations are what
``uav_sim.env.CorridorEnv`` returns: ``{"depth": (1, H, W) or (H, W) metres, "state": (cos, sin)}``
(or a bare depth array when the encoder has state_dim 0). Transitions are any objects with
``obs, action, reward, next_obs, terminated, truncated`` (``dacsac_trainer.transition.Transition``); actions
in physical units (m/s, rad/s), a discrete index, or a classified actor's score u in [-1, 1] (what it
output, not the table entry flown: dacsac_policy.classified).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from dacsac_policy.policy import DEFAULT_FOV_DEG, EXPLORE_POLICY, EXPLORE_UNIFORM, actor_payload_meta
from dacsac_policy.preprocess import depth_to_input
from dacsac_policy.weights import encode_weights

from dacsac_trainer.action_bounds import DEFAULT_ACTION_HIGH, DEFAULT_ACTION_LOW, mode_actions
from dacsac_trainer.buffers import DualPool, EpisodeArrays
from dacsac_trainer.config import TrainConfig
from dacsac_trainer.sac import SAC, actor_config_for
from dacsac_trainer.sac_bc import OfflineSAC
from dacsac_trainer.td3 import TD3


@dataclass
class UpdateStats:
    """What one ``end_episode`` / ``observe_episode`` did."""

    n_updates: int = 0
    version: int = 0
    pool: str = ""
    pool_sizes: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    losses: dict[str, float] = field(default_factory=dict)  # means over the updates

    @property
    def updates_per_s(self) -> float:
        return self.n_updates / self.seconds if self.seconds > 0 else 0.0


class Learner:
    """DAC-SAC (or a baseline) learner.

    ``act(obs, deterministic)`` -> action for the env; ``add_transition`` + ``end_episode(success)``
    or ``observe_episode(transitions, success)``; ``actor_weights()`` -> (version, safetensors bytes)
    for ``dacsac_policy.Policy.load_weights``; ``state_dict()`` / ``load_state_dict()`` for checkpoints.
    The weight version starts at 0 and rises by one after every batch of updates.
    """

    def __init__(
        self,
        config: TrainConfig,
        action_low: Sequence[float] = DEFAULT_ACTION_LOW,
        action_high: Sequence[float] = DEFAULT_ACTION_HIGH,
        n_actions: int = 3,
        max_range_m: float = 20.0,
        seed: int | None = None,
        fov_deg: tuple[float, float] = DEFAULT_FOV_DEG,
        discrete_actions: Sequence[Sequence[float]] | None = None,
        camera: dict[str, Any] | None = None,
    ) -> None:
        self.config = config
        self.max_range_m = float(max_range_m)
        self.fov_deg = (float(fov_deg[0]), float(fov_deg[1]))  # camera (hfov, vfov), deg: in the payload
        self.camera = camera  # trained camera's record (uav_sim CameraModel.payload_record): in the payload
        self.seed = config.seed if seed is None else int(seed)
        torch.manual_seed(self.seed)  # network initialisation
        self.gen = torch.Generator().manual_seed(self.seed)
        self.rng = np.random.default_rng(self.seed)
        self.discrete = config.action_mode == "discrete"
        # discrete and classified: (v, yaw rate) of each action, the env's table (uav_sim
        # EnvConfig.discrete_table() of the config's env section unless given); classified: a one-score
        # Gaussian actor whose output every flight classifies into that table with this dead band. Both
        # travel in the weights payload to policy_node (meta "discrete_actions", "classified").
        action_low, action_high, self.discrete_actions, self.classified = mode_actions(
            config, action_low, action_high, discrete_actions)
        if self.discrete_actions is not None and len(self.discrete_actions) != n_actions:
            raise ValueError(f"discrete_actions: {len(self.discrete_actions)} entries, not {n_actions}")
        kind = "categorical" if self.discrete else ("deterministic" if config.algo == "td3" else "gaussian")
        self.actor_config = actor_config_for(config, action_low, action_high, n_actions, kind)
        agent_cls = TD3 if config.algo == "td3" else SAC
        self.agent: SAC | TD3 = agent_cls(config, self.actor_config, self.gen)
        enc = self.actor_config.encoder
        self.input_size = enc.input_size
        self.state_dim = enc.state_dim
        b = config.buffer
        self.pool = DualPool(
            b.mode,
            b.success_fraction,
            b.success_capacity,
            b.failure_capacity,
            (1, enc.input_size, enc.input_size),
            enc.state_dim,
            1 if self.discrete else len(self.actor_config.action_low),
            b.depth_dtype,
        )
        self.version = 0
        self.total_steps = 0
        self.total_updates = 0
        self.episodes = 0
        self._credit = 0.0  # fractional updates carried between episodes / steps
        self._current: list[Any] = []
        self.lr_scale = 1.0  # learning.lr_after_pass once an evaluation passed (note_evaluation)
        self._applied_lr_scale = 1.0  # what the optimizers run with (set before the next updates)
        self.clone_weight = 0.0  # learning.clone_after_pass once an evaluation passed (note_evaluation)
        self.target_entropy: float | None = None  # learning.entropy_after_pass once an evaluation passed

    @classmethod
    def from_env(cls, env: Any, config: TrainConfig, seed: int | None = None) -> Learner:
        """Take action bounds and max range from a CorridorEnv-like env."""
        space = env.action_space
        env_cfg = getattr(env, "config", None)
        max_range = float(getattr(env_cfg, "max_range", 20.0))
        fov = DEFAULT_FOV_DEG
        camera = getattr(env_cfg, "camera", None)  # uav_sim CameraModel of an EnvConfig
        record = None
        if camera is not None:
            fov = (float(camera.hfov_deg), float(camera.vfov_deg))
            record = camera.payload_record() if hasattr(camera, "payload_record") else None
        if hasattr(space, "n") or config.action_mode == "classified":
            table = env_cfg.discrete_table() if hasattr(env_cfg, "discrete_table") else None
            return cls(config, n_actions=int(getattr(space, "n", 3)), max_range_m=max_range, seed=seed,
                       fov_deg=fov, discrete_actions=table, camera=record)
        return cls(config, space.low, space.high, max_range_m=max_range, seed=seed, fov_deg=fov,
                   camera=record)

    # observations ------------------------------------------------------------------------------
    def _split_obs(self, obs: Any) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(obs, dict):
            depth, state = obs["depth"], obs.get("state")
        else:
            depth, state = obs, None
        x = depth_to_input(np.asarray(depth), self.input_size, self.max_range_m)
        if self.state_dim:
            if state is None:
                raise ValueError("observation has no 'state' but the encoder expects one")
            s = np.asarray(state, dtype=np.float32).reshape(self.state_dim)
        else:
            s = np.zeros(0, dtype=np.float32)
        return x, s

    def act(self, obs: Any, deterministic: bool = False) -> np.ndarray | int:
        """Action for one observation; uniform random during the first ``warmup_steps`` unless
        deterministic."""
        if self._acts_at_random(len(self._current), deterministic):
            return self.random_action()
        x, s = self._split_obs(obs)
        st = torch.from_numpy(s)[None] if self.state_dim else None
        return self.agent.act(torch.from_numpy(x)[None], st, deterministic)

    def act_batch(self, obs: Any, pending_steps: int = 0, deterministic: bool = False) -> np.ndarray:
        """Actions for a batch of B observations (``{"depth": (B, 1, H, W), "state": (B, state_dim)}`` or a
        bare depth batch): float32 (B, action_dim) or int64 (B,) indices. During the data-acquisition
        stage (``warmup_steps``, counting ``pending_steps`` flown but not yet learned) every row is a
        uniform random action, unless deterministic. One batched forward pass; with B = 1 the same
        actions and generator draws as ``act``."""
        depth = obs["depth"] if isinstance(obs, dict) else obs
        state = obs.get("state") if isinstance(obs, dict) else None
        n = len(depth)
        if self._acts_at_random(pending_steps, deterministic):
            rows = [self.random_action() for _ in range(n)]
            return np.asarray(rows, dtype=np.int64 if self.discrete else np.float32)
        pairs = [self._split_obs(depth[i] if state is None else {"depth": depth[i], "state": state[i]})
                 for i in range(n)]
        x = torch.from_numpy(np.stack([p[0] for p in pairs]))
        st = torch.from_numpy(np.stack([p[1] for p in pairs])) if self.state_dim else None
        return self.agent.act_batch(x, st, deterministic)

    def _acts_at_random(self, pending_steps: int, deterministic: bool) -> bool:
        """A sampled action is uniform while the learned steps plus ``pending_steps`` (flown, not yet
        learned) are fewer than ``learning.warmup_steps``, the data-acquisition stage."""
        return not deterministic and self.total_steps + pending_steps < self.config.learning.warmup_steps

    @property
    def in_warmup(self) -> bool:
        """True while the learned episodes hold fewer than ``learning.warmup_steps`` transitions: the
        data-acquisition stage [paper IV.D], random actions (checked per episode over ROS)."""
        return self.total_steps < self.config.learning.warmup_steps

    def random_action(self) -> np.ndarray | int:
        if self.discrete:
            return int(self.rng.integers(self.actor_config.n_actions))
        lo, hi = np.array(self.actor_config.action_low), np.array(self.actor_config.action_high)
        return self.rng.uniform(lo, hi).astype(np.float32)

    # episodes ----------------------------------------------------------------------------------
    def add_transition(self, transition: Any) -> UpdateStats:
        """Record one step. With delayed learning nothing is updated here; without it (ablation)
        ``update_ratio`` updates run now on the pools of earlier episodes."""
        self._current.append(transition)
        if self.config.learning.delayed:
            return UpdateStats(version=self.version)
        return self._run_updates(1)

    def end_episode(self, success: bool) -> UpdateStats:
        """Route the recorded episode to the success or failure pool and, with delayed learning, run
        N = steps x update_ratio updates; the version rises if any update ran."""
        episode, self._current = self._current, []
        pool = self._store(episode, success)
        self.total_steps += len(episode)
        self.episodes += 1
        stats = (
            self._run_updates(len(episode))
            if self.config.learning.delayed
            else UpdateStats(version=self.version)
        )
        stats.pool = pool
        stats.pool_sizes = self.pool.sizes()
        return stats

    def observe_episode(self, transitions: Iterable[Any], success: bool) -> UpdateStats:
        """A whole finished episode at once (what trainer_node gets from the assembler)."""
        if self._current:
            raise RuntimeError("observe_episode called while add_transition has an episode open")
        if self.config.learning.delayed:
            self._current = list(transitions)
            return self.end_episode(success)
        n = 0
        agg = UpdateStats(version=self.version)
        for t in transitions:
            s = self.add_transition(t)
            n += s.n_updates
            agg.seconds += s.seconds
        out = self.end_episode(success)
        out.n_updates, out.seconds = n, agg.seconds
        return out

    def _store(self, episode: list[Any], success: bool) -> str:
        if not episode:
            return ""
        ep = self._episode_arrays(episode)
        return self.pool.add(ep, success)

    def _episode_arrays(self, episode: list[Any]) -> EpisodeArrays:
        depths, states, actions, rewards, terms, valid = [], [], [], [], [], []

        def push(obs: Any, action: np.ndarray, reward: float, terminated: bool, is_valid: bool) -> None:
            x, s = self._split_obs(obs)
            depths.append(x)
            states.append(s)
            actions.append(action)
            rewards.append(reward)
            terms.append(terminated)
            valid.append(is_valid)

        def close_chain(next_obs: Any) -> None:
            """The frame after a chain's last transition: stored, never sampled as a transition."""
            push(next_obs, np.zeros(actions[-1].shape, np.float32), 0.0, False, False)

        prev_next: Any = None
        for i, t in enumerate(episode):
            if i > 0 and not _same_obs(t.obs, prev_next):  # a gap: end the chain with its next frame
                close_chain(prev_next)
            push(t.obs, np.asarray(t.action, dtype=np.float32).reshape(-1), float(t.reward),
                 bool(t.terminated), True)
            prev_next = t.next_obs
        close_chain(prev_next)
        return EpisodeArrays(
            depth=np.stack(depths),
            state=np.stack(states),
            action=np.stack(actions),
            reward=np.asarray(rewards, np.float32),
            terminated=np.asarray(terms, bool),
            valid=np.asarray(valid, bool),
        )

    # updates -----------------------------------------------------------------------------------
    def ready(self) -> bool:
        return len(self.pool) >= max(self.config.learning.min_buffer, 1)

    def sample_batch(self) -> dict[str, torch.Tensor]:
        """One DEBP batch. An agent with ``uses_success_mask`` (sac_bc.py's clone term) also gets
        ``bc_mask``: 1 on the rows drawn from the success pool (they come first), else 0."""
        n = self.config.sac.batch_size
        batch = self.pool.sample(n, self.rng, self.config.sac.n_step, self.config.sac.gamma)
        if getattr(self.agent, "uses_success_mask", False):
            mask = torch.zeros(n)
            mask[: self.pool.split(n).get("success", 0)] = 1.0
            batch["bc_mask"] = mask
        return batch

    def _run_updates(self, steps: int) -> UpdateStats:
        self._credit += steps * self.config.learning.update_ratio
        n = int(self._credit)
        cap = self.config.learning.max_updates_per_episode
        if cap is not None:
            n = min(n, cap)
        if not self.ready():
            n = 0
        self._credit -= int(self._credit)  # drop whole updates that were not run
        stats = UpdateStats(version=self.version)
        if n == 0:
            return stats
        t0 = time.perf_counter()
        self._apply_clone_weight()
        self._apply_target_entropy()
        if self.lr_scale != self._applied_lr_scale:
            self._apply_lr_scale()
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}
        for _ in range(n):
            for k, v in self.agent.update(self.sample_batch()).items():
                sums[k] = sums.get(k, 0.0) + v
                counts[k] = counts.get(k, 0) + 1
        self.total_updates += n
        self.version += 1
        stats.n_updates = n
        stats.version = self.version
        stats.seconds = time.perf_counter() - t0
        stats.losses = {k: sums[k] / counts[k] for k in sums}
        return stats

    def note_evaluation(self, passed: bool) -> bool:
        """A periodic evaluation's verdict: the first pass sets ``lr_scale`` to learning.lr_after_pass,
        ``clone_weight`` to learning.clone_after_pass and ``target_entropy`` to learning.entropy_after_pass
        (all applied before the next updates, on whichever thread runs them). True when this call changed
        any of them."""
        if not passed:
            return False
        factor = float(self.config.learning.lr_after_pass)
        clone = float(self.config.learning.clone_after_pass)
        changed = False
        if factor != 1.0 and self.lr_scale != factor:
            self.lr_scale, changed = factor, True
        if clone > 0 and self.clone_weight != clone:
            self.clone_weight, changed = clone, True
        entropy = self.config.learning.entropy_after_pass
        if entropy is not None and self.target_entropy != float(entropy):
            self.target_entropy, changed = float(entropy), True
        return changed

    def after_pass_summary(self) -> str:
        """What a pass changed, for the logs: e.g. 'learning rates x 0.1, clone term 0.5 on success rows'."""
        parts = []
        if self.lr_scale != 1.0:
            parts.append(f"learning rates x {self.lr_scale:g} (learning.lr_after_pass)")
        if self.clone_weight > 0:
            parts.append(f"clone term {self.clone_weight:g} on success-pool rows (learning.clone_after_pass)")
        if self.target_entropy is not None:
            parts.append(f"target entropy {self.target_entropy:g} nats (learning.entropy_after_pass)")
        return ", ".join(parts) or "nothing"

    def _apply_clone_weight(self) -> None:
        """Once ``clone_weight`` > 0, swap the SAC agent for train-offline's clone-term SAC with the same
        state and a constant clone weight ``clone_weight`` (the optimizer states come along, so the
        learning rates stay). Nothing to do before a pass, or when the agent already has a clone term."""
        if self.clone_weight <= 0 or getattr(self.agent, "uses_success_mask", False):
            return
        agent = OfflineSAC(self.config, self.actor_config, self.gen)
        agent.load_state_dict(self.agent.state_dict())
        agent.bc_weight = self.clone_weight
        agent.q_weight = self.config.offline.q_weight
        self.agent = agent

    def _apply_target_entropy(self) -> None:
        """The temperature's target from a pass on (the SAC agents read ``target_entropy`` in each update;
        the clone-term agent swapped in by _apply_clone_weight is one of them)."""
        if self.target_entropy is not None:
            self.agent.target_entropy = self.target_entropy

    def _apply_lr_scale(self) -> None:
        for opt, base in self.agent.optimizers().values():
            for group in opt.param_groups:
                group["lr"] = base * self.lr_scale
        self._applied_lr_scale = self.lr_scale

    # weights and state -------------------------------------------------------------------------
    def actor_weights(self) -> tuple[int, bytes]:
        """(version, payload) with the actor's own self-contained state_dict and ActorConfig."""
        meta = actor_payload_meta(self.version, self.actor_config, self.max_range_m, self.fov_deg,
                                  self.discrete_actions, self.classified, self.camera)
        # a policy node that samples (training) acts uniformly while the learner is still in its
        # data-acquisition stage, as ``act`` does in-process
        meta["exploration"] = EXPLORE_UNIFORM if self.in_warmup else EXPLORE_POLICY
        return self.version, encode_weights(self.agent.flight_actor.state_dict(), meta)

    def state_dict(self, include_buffers: bool = True) -> dict[str, Any]:
        return {
            "config": self.config.to_dict(),
            "actor_config": self.actor_config.to_dict(),
            "max_range_m": self.max_range_m,
            "agent": self.agent.state_dict(),
            "counters": {
                "version": self.version,
                "total_steps": self.total_steps,
                "total_updates": self.total_updates,
                "episodes": self.episodes,
                "credit": self._credit,
                "seed": self.seed,
                "lr_scale": self.lr_scale,
                "clone_weight": self.clone_weight,
                "target_entropy": self.target_entropy,
            },
            "rng": {"torch": self.gen.get_state(), "numpy": self.rng.bit_generator.state},
            "buffers": self.pool.state_dict() if include_buffers else None,
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        if d["actor_config"] != self.actor_config.to_dict():
            raise ValueError("checkpoint was made for a different actor config")
        c = d["counters"]
        self.clone_weight = float(c.get("clone_weight", 0.0))  # checkpoints before clone_after_pass: 0
        self._apply_clone_weight()  # before the agent's state, so that the clone term's |Q| scale loads too
        self.agent.load_state_dict(d["agent"])
        entropy = c.get("target_entropy")  # checkpoints before entropy_after_pass: none
        self.target_entropy = None if entropy is None else float(entropy)
        self._apply_target_entropy()
        self.version, self.total_steps = int(c["version"]), int(c["total_steps"])
        self.total_updates, self.episodes = int(c["total_updates"]), int(c["episodes"])
        self._credit = float(c["credit"])
        self.lr_scale = float(c.get("lr_scale", 1.0))  # checkpoints before lr_after_pass: unchanged
        self._apply_lr_scale()  # the loaded optimizer states carry the lr they were saved with
        self.gen.set_state(d["rng"]["torch"])
        self.rng.bit_generator.state = d["rng"]["numpy"]
        if d.get("buffers") is not None:
            self.pool.load_state_dict(d["buffers"])
        self._current = []


def _same_obs(a: Any, b: Any) -> bool:
    """True when two observations are the same object or hold equal arrays."""
    if a is b:
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(np.array_equal(np.asarray(a[k]), np.asarray(b[k])) for k in a)
    return np.array_equal(np.asarray(a), np.asarray(b))


def finetune_agent(learner: Learner, offline_updates: int, cfg: TrainConfig | None = None) -> OfflineSAC:
    """Swap the learner's SAC agent (just loaded from an offline checkpoint) for an :class:`OfflineSAC`
    with the same state whose clone weight and critic warm-up follow ``cfg.offline`` (default: the
    learner's config), counted from update ``offline_updates`` (where the offline phase ended)."""
    cfg = cfg or learner.config
    agent = OfflineSAC(cfg, learner.actor_config, learner.gen)
    agent.load_state_dict(learner.agent.state_dict())
    agent.bc_weight = cfg.offline.bc_weight
    agent.q_weight = cfg.offline.q_weight
    agent.bc_decay_updates = cfg.offline.bc_decay_updates
    agent.bc_final_weight = cfg.offline.bc_final_weight
    agent.critic_warmup_updates = cfg.offline.critic_warmup_updates
    agent.online_from = int(offline_updates)
    learner.agent = agent
    return agent
