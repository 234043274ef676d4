"""Checkpoints: the learner's whole state in one file, loaded with ``torch.load(weights_only=True)``.

Contents (a dict of tensors, numbers, strings, lists and dicts only): ``format`` ("dacsac-ckpt/1"),
``learner`` (``Learner.state_dict``: networks, target networks, optimizers, log_alpha, counters,
torch and numpy RNG states, optionally both pools), ``actor_weights`` (uint8 tensor holding the
safetensors actor payload, read by ``dacsac_policy.Policy.from_checkpoint``) and ``extra`` (caller's
dict, e.g. episode and best evaluation). Writes go to a temporary file renamed into place.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dacsac_trainer.config import TrainConfig
from dacsac_trainer.learner import Learner

CHECKPOINT_FORMAT = "dacsac-ckpt/1"


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, unreadable or of another format."""


def save_checkpoint(
    learner: Learner, path: str | Path, include_buffers: bool = True, extra: dict[str, Any] | None = None
) -> Path:
    """Write ``learner`` to ``path`` atomically; return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _, payload = learner.actor_weights()
    data = {
        "format": CHECKPOINT_FORMAT,
        "learner": learner.state_dict(include_buffers=include_buffers),
        "actor_weights": torch.from_numpy(np.frombuffer(payload, dtype=np.uint8).copy()),
        "extra": dict(extra or {}),
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load and check a checkpoint dict (weights_only). Raises CheckpointError with the reason."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt zip, truncated file, disallowed pickle content
        raise CheckpointError(f"checkpoint {path} is corrupt or not a dacsac checkpoint: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint {path} is not in format {CHECKPOINT_FORMAT}")
    return data


def load_learner(path: str | Path, config: TrainConfig | None = None) -> tuple[Learner, dict[str, Any]]:
    """Rebuild the learner saved at ``path`` (its own config unless ``config`` is given) and return it
    with the checkpoint's ``extra`` dict. Resuming continues the same run bit for bit."""
    data = read_checkpoint(path)
    state = data["learner"]
    cfg = config or TrainConfig.from_dict(state["config"])
    ac = state["actor_config"]
    discrete = ac["kind"] == "categorical"
    try:
        learner = Learner(
            cfg,
            action_low=ac["action_low"],
            action_high=ac["action_high"],
            n_actions=ac["n_actions"] if discrete else 3,
            max_range_m=state["max_range_m"],
            seed=state["counters"]["seed"],
        )
        learner.load_state_dict(state)
    except (KeyError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint {path} does not fit the learner: {exc}") from exc
    return learner, data.get("extra", {})
