"""Safe weight payloads: a state_dict plus metadata as safetensors bytes (never pickle).

Payload format "safetensors/v1": the safetensors header's ``__metadata__`` (str -> str) holds
``format`` ("safetensors/v1"), ``version`` (decimal int, the trainer's weight version) and
``config`` (JSON of the model config, e.g. ``ActorConfig.to_dict()``), plus any extra str keys.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import nn

WEIGHTS_FORMAT = "safetensors/v1"


class WeightsError(ValueError):
    """A weight payload that cannot be decoded or does not fit the target model."""


def encode_weights(state_dict: Mapping[str, torch.Tensor], meta: Mapping[str, Any]) -> bytes:
    """state_dict (tensors only) + metadata -> safetensors bytes.

    ``meta`` should carry ``version`` (int) and ``config`` (dict, stored as JSON); other values are
    stored as strings (dicts and lists as JSON). Shared tensors are copied so each key stands alone.
    """
    tensors: dict[str, torch.Tensor] = {}
    for k, v in state_dict.items():
        if not isinstance(v, torch.Tensor):
            raise WeightsError(f"state_dict entry {k!r} is {type(v).__name__}, not a tensor")
        tensors[k] = v.detach().to("cpu").contiguous().clone()
    md = {"format": WEIGHTS_FORMAT}
    for k, v in meta.items():
        md[str(k)] = json.dumps(v) if isinstance(v, dict | list) else str(v)
    md["version"] = str(int(meta.get("version", 0)))
    return st_save(tensors, metadata=md)


def decode_weights(payload: bytes) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """safetensors bytes -> (state_dict, meta) with meta["version"] an int and meta["config"] a dict.

    Raises WeightsError for bytes that are not safetensors, a wrong or missing format tag, or a
    missing/invalid version or config.
    """
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise WeightsError(f"weights payload must be bytes, got {type(payload).__name__}")
    payload = bytes(payload)
    if len(payload) < 8:
        raise WeightsError(f"weights payload of {len(payload)} bytes is too short to be safetensors")
    header_len = int.from_bytes(payload[:8], "little")
    if header_len <= 0 or header_len > len(payload) - 8:
        raise WeightsError("weights payload is not safetensors (bad header length)")
    try:
        header = json.loads(payload[8 : 8 + header_len])
        state = st_load(payload)
    except (SafetensorError, ValueError, UnicodeDecodeError) as exc:
        raise WeightsError(f"weights payload is not valid safetensors: {exc}") from exc
    md = dict(header.get("__metadata__") or {})
    if md.get("format") != WEIGHTS_FORMAT:
        raise WeightsError(f"weights format {md.get('format')!r} is not {WEIGHTS_FORMAT!r}")
    meta: dict[str, Any] = dict(md)
    try:
        meta["version"] = int(md["version"])
        meta["config"] = json.loads(md["config"]) if "config" in md else None
    except (KeyError, ValueError) as exc:
        raise WeightsError(f"weights metadata has a missing or invalid version/config: {exc}") from exc
    return state, meta


def validate_state_dict(state_dict: Mapping[str, torch.Tensor], model: nn.Module) -> None:
    """Raise WeightsError unless ``state_dict`` has exactly the model's keys, shapes and dtypes."""
    target = model.state_dict()
    missing = sorted(set(target) - set(state_dict))
    extra = sorted(set(state_dict) - set(target))
    if missing or extra:
        raise WeightsError(
            f"weights keys do not match the model: missing {missing[:5]}, unexpected {extra[:5]}"
        )
    for k, t in target.items():
        v = state_dict[k]
        if tuple(v.shape) != tuple(t.shape):
            raise WeightsError(f"weights {k!r} has shape {tuple(v.shape)}, model expects {tuple(t.shape)}")
        if v.dtype != t.dtype:
            raise WeightsError(f"weights {k!r} has dtype {v.dtype}, model expects {t.dtype}")
        if v.is_floating_point() and not torch.isfinite(v).all():
            raise WeightsError(f"weights {k!r} contains NaN or inf")


def check_version(new_version: int, current_version: int | None) -> None:
    """Raise WeightsError unless ``new_version`` is newer than ``current_version`` (None accepts any)."""
    if new_version < 0:
        raise WeightsError(f"weights version {new_version} is negative")
    if current_version is not None and new_version <= current_version:
        raise WeightsError(f"weights version {new_version} is not newer than the loaded {current_version}")
