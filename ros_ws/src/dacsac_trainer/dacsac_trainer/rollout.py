"""Flying episodes in-process (ROS-free): one episode of any ``act(obs) -> action`` over a Gymnasium
env, the actor of a policy, the deterministic evaluation of a learner, and the env a learner config
describes. ``dacsac train``, ``dacsac eval``, the periodic evaluation of a run (run.py) and the benches
fly through these."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from dacsac_policy.policy import Policy

from dacsac_trainer.config import TrainConfig
from dacsac_trainer.learner import Learner
from dacsac_trainer.transition import Transition


@dataclass
class EpisodeResult:
    """One flown episode: transitions, outcome, summed reward, xy trajectory (m)."""

    transitions: list[Transition]
    outcome: str
    reward: float
    trajectory: np.ndarray | None = None

    @property
    def success(self) -> bool:
        return self.outcome == "arrived"


def run_episode(
    env: Any,
    act: Callable[[Any], Any],
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    keep_transitions: bool = True,
) -> EpisodeResult:
    """Fly one episode with ``act(obs) -> action``; consecutive transitions share observation objects."""
    obs, info = env.reset(seed=seed, options=options)
    transitions: list[Transition] = []
    total = 0.0
    outcome = str(info.get("outcome", "running"))
    while True:
        action = act(obs)
        nxt, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        if keep_transitions:
            transitions.append(Transition(obs, action, float(reward), nxt, bool(terminated), bool(truncated)))
        obs = nxt
        if terminated or truncated:
            outcome = str(info.get("outcome", "arrived" if terminated else "max_steps"))
            break
    traj = getattr(env, "trajectory", None)  # CorridorEnv: (N, 2) xy property; may be a method elsewhere
    if callable(traj):
        traj = traj()
    return EpisodeResult(transitions, outcome, total, traj)


def observation_actor(policy: Any) -> Callable[[Any], Any]:
    """``obs -> action`` for ``run_episode`` from anything with ``dacsac_policy.Policy.act``'s signature:
    deterministic actions on an env observation (``{"depth", "state"}`` or a bare depth array)."""

    def act(obs: Any) -> Any:
        if isinstance(obs, dict):
            return policy.act(obs["depth"], obs.get("state"), deterministic=True)
        return policy.act(obs, None, deterministic=True)

    return act


def evaluate_learner(
    learner: Learner,
    env: Any,
    episodes: int,
    seed: int,
    options: dict[str, Any] | None = None,
    max_failures: int | None = None,
    exported: bool = False,
) -> dict[str, Any]:
    """Deterministic success rate and mean reward over ``episodes`` seeded rounds (round i: seed + i).

    ``max_failures``: stop once more rounds than this have failed (the result can no longer pass);
    the rates then cover the rounds flown, ``rounds`` < ``episodes`` and ``rejected`` is True.
    ``exported``: fly the actor as it is exported (``dacsac_policy.Policy`` from ``actor_weights()``,
    what policy_node, ``dacsac eval`` and a drone run) instead of the learner's own modules. The two
    agree to ~1e-6 per action, but a long flight amplifies that: on one checkpoint they differed in 5
    of 50 seeded rounds, so an evaluation that picks best.pt must fly what is shipped."""
    results: list[EpisodeResult] = []
    failures = 0
    act: Callable[[Any], Any] = (observation_actor(Policy.from_weights(learner.actor_weights()[1]))
                                 if exported else (lambda o: learner.act(o, deterministic=True)))
    for i in range(episodes):
        r = run_episode(env, act, seed + i, options, keep_transitions=False)
        results.append(r)
        failures += not r.success
        if max_failures is not None and failures > max_failures:
            break
    return {
        "success_rate": float(np.mean([r.success for r in results])) if results else 0.0,
        "mean_reward": float(np.mean([r.reward for r in results])) if results else 0.0,
        "rounds": len(results),
        "rejected": len(results) < episodes,
    }


OUTCOMES = ("arrived", "collision", "max_steps", "height_overrun")  # uav_sim's episode outcomes


def env_config(cfg: TrainConfig) -> Any:
    """The uav_sim EnvConfig a learner config describes: its env section and action mode."""
    from uav_sim.env import EnvConfig

    return EnvConfig(**{**cfg.env, "action_mode": cfg.action_mode})


def make_env(cfg: TrainConfig, world: Any, order: str | None, seed: int) -> Any:
    from uav_sim.env import CorridorEnv

    return CorridorEnv(world=world, obstacle_order=order, seed=seed, config=env_config(cfg))


def rounds_summary(outcomes: list[str], rewards: list[float], trajectories: list[Any]) -> dict[str, Any]:
    """Flown rounds -> rounds, successes, success_rate, outcome counts, mean_reward, and the private
    per-round ``_trajectories`` and ``_outcomes`` (dacsac eval, one by one or side by side)."""
    counts = Counter(outcomes)
    rounds = len(outcomes)
    return {
        "rounds": rounds,
        "successes": counts.get("arrived", 0),
        "success_rate": counts.get("arrived", 0) / rounds if rounds else 0.0,
        "outcomes": {o: counts.get(o, 0) for o in sorted(set(OUTCOMES) | set(counts))},
        "mean_reward": float(np.mean(rewards)) if rewards else 0.0,
        "_trajectories": list(trajectories),
        "_outcomes": list(outcomes),
    }


def flight_overrides(policy: Any, cfg: TrainConfig) -> dict[str, Any]:
    """The config overrides that make the env fly ``policy``'s actions as its payload says: the action
    mode of its kind and, for a discrete or classified actor, its own table (and dead band), so that the
    env step maps an output exactly as Policy.twist (policy_node, fly-mavlink) does; and the state the
    actor reads (env.state_command for an encoder whose state_layout is heading_command)."""
    if policy.config.kind == "categorical":
        mode = "discrete"
    else:
        mode = "classified" if getattr(policy, "classified", None) is not None else "continuous"
    env = dict(cfg.env)
    if mode != "continuous":
        env["discrete_actions"] = [list(a) for a in policy.discrete_actions]
    if mode == "classified":
        env["classify_dead_band"] = float(policy.classified)
    enc = policy.config.encoder
    env["state_command"] = enc.state_has_command
    return {"action_mode": mode, "env": env,
            "network": {"encoder": {"state_layout": enc.state_layout, "state_dim": enc.state_dim}}}
