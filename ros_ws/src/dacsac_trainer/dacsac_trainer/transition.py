"""The ``(s, a, r, s', done)`` record every producer of experience hands to the Learner."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass
class Transition:
    """One step of an episode.

    obs / next_obs: what ``uav_sim.env.CorridorEnv`` returns (``{"depth": metres, "state": (cos, sin)}``)
    or what the trainer node rebuilt from messages; action: physical units (m/s, rad/s) or a discrete
    index; reward: of the step from obs to next_obs; terminated / truncated: as gymnasium defines them;
    step: step id of ``obs`` within its episode (-1 where the producer does not track it).
    """

    obs: Any
    action: Any
    reward: float
    next_obs: Any
    terminated: bool
    truncated: bool = False
    step: int = -1
