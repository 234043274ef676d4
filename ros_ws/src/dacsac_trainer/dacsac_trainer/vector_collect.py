"""Training episodes flown side by side (ROS-free): one round of N episodes in one
``uav_sim.CorridorVectorEnv``, one batched actor forward pass per control step (``Learner.act_batch``).

Delayed learning holds at the round's scale: the actor is fixed while the round flies, and the
learner gets the round's episodes (each with its own update batch, ``Learner.observe_episode``) only
once every drone has ended, so no update runs while any of them is in flight. Drone i of a round is
seeded ``seeds[i]`` and all of them fly the round's world. A drone whose episode has ended keeps
flying (the vector env resets it) until the round is over; only its first episode is kept.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dacsac_trainer.rollout import EpisodeResult, env_config
from dacsac_trainer.transition import Transition


def _row(obs: Any, i: int) -> Any:
    if isinstance(obs, dict):
        return {k: np.array(v[i]) for k, v in obs.items()}
    return np.array(obs[i])


def _action(actions: np.ndarray, i: int) -> Any:
    a = actions[i]
    return int(a) if np.ndim(a) == 0 else np.array(a, dtype=np.float32)


def fly_round(venv: Any, learner: Any, seeds: list[int], options: dict[str, Any] | None = None
              ) -> list[EpisodeResult]:
    """Fly one episode per drone of ``venv`` (``len(seeds)`` drones) with the learner's sampled actions;
    returns the episodes in drone order. Nothing is learned here (the caller hands them to the
    learner)."""
    n = venv.num_envs
    if len(seeds) != n:
        raise ValueError(f"fly_round: {len(seeds)} seeds for {n} drones")
    obs, info = venv.reset(seed=list(seeds), options=options)
    live = np.ones(n, dtype=bool)
    transitions: list[list[Transition]] = [[] for _ in range(n)]
    total = np.zeros(n)
    outcome = ["running"] * n
    flown = 0
    while live.any():
        actions = learner.act_batch(obs, pending_steps=flown)
        nxt, reward, terminated, truncated, info = venv.step(actions)
        done = terminated | truncated
        final = info.get("final_obs")
        last = info.get("final_info", info)
        for i in np.flatnonzero(live):
            after = final[i] if done[i] else _row(nxt, i)
            transitions[i].append(Transition(_row(obs, i), _action(actions, i), float(reward[i]), after,
                                             bool(terminated[i]), bool(truncated[i]), len(transitions[i])))
            total[i] += float(reward[i])
            if done[i]:
                outcome[i] = str(last["outcome"][i])
        flown += int(live.sum())
        live &= ~done
        obs = nxt
    return [EpisodeResult(transitions[i], outcome[i], float(total[i])) for i in range(n)]


def make_vector_env(cfg: Any, n: int, world: Any, order: str | None) -> Any:
    """The vector env of ``n`` drones a learner config describes (its env section and action mode)."""
    from uav_sim.vector_env import CorridorVectorEnv

    return CorridorVectorEnv(n, world=world, obstacle_order=order, config=env_config(cfg))
