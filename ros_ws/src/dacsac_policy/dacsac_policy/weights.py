"""Safe weight payloads: a state_dict plus metadata as safetensors bytes (never pickle).

Payload format "safetensors/v1": the safetensors header's ``__metadata__`` (str -> str) holds
``format`` ("safetensors/v1"), ``version`` (decimal int, the trainer's weight version) and
``config`` (JSON of the model config, e.g. ``ActorConfig.to_dict()``), plus any extra str keys.

A payload may come from any peer on the DDS domain (``policy/weights``), so ``decode_weights`` bounds
it before anything is allocated: at most ``MAX_PAYLOAD_BYTES`` in all, a header of at most
``MAX_HEADER_BYTES`` listing at most ``MAX_TENSORS`` tensors of known dtypes whose byte ranges lie in
the payload, and an actor config whose architecture fields lie in ``ARCH_LIMITS`` and whose network
(built on PyTorch's meta device: no memory) has exactly as many values as the payload carries, so a
payload cannot make the node build a larger network than the one it sends.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import nn

from dacsac_policy.networks import Actor, ActorConfig

WEIGHTS_FORMAT = "safetensors/v1"
MAX_PAYLOAD_BYTES = 64 << 20  # the default actor is ~0.1 MB; 64 MiB leaves room for much larger ones
MAX_HEADER_BYTES = 1 << 20
MAX_TENSORS = 4096
DTYPE_BYTES = {"F64": 8, "F32": 4, "F16": 2, "BF16": 2, "I64": 8, "I32": 4, "I16": 2, "I8": 1, "U8": 1,
               "BOOL": 1}
# architecture fields of an actor config: (low, high), inclusive
ARCH_LIMITS: dict[str, tuple[int, int]] = {
    "encoder.input_size": (16, 512),
    "encoder.channels[]": (1, 1024),
    "encoder.channels#": (4, 4),
    "encoder.attention_reduction": (1, 1024),
    "encoder.feature_dim": (1, 8192),
    "encoder.state_dim": (0, 64),
    "hidden_dim": (1, 8192),
    "n_actions": (1, 64),
    "action_low#": (1, 16),
    "action_high#": (1, 16),
}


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


def _header(payload: bytes | bytearray | memoryview, max_bytes: int) -> dict[str, Any]:
    """The safetensors header, checked without reading any tensor data."""
    size = len(payload)
    if size > max_bytes:
        raise WeightsError(f"weights payload of {size} bytes exceeds the limit of {max_bytes} bytes")
    if size < 8:
        raise WeightsError(f"weights payload of {size} bytes is too short to be safetensors")
    header_len = int.from_bytes(bytes(payload[:8]), "little")
    if header_len <= 0 or header_len > size - 8:
        raise WeightsError("weights payload is not safetensors (bad header length)")
    if header_len > MAX_HEADER_BYTES:
        raise WeightsError(f"weights header of {header_len} bytes exceeds the limit of {MAX_HEADER_BYTES}")
    try:
        header = json.loads(bytes(payload[8 : 8 + header_len]))
    except (ValueError, UnicodeDecodeError):
        raise WeightsError("weights payload is not safetensors (header is not JSON)") from None
    if not isinstance(header, dict):
        raise WeightsError("weights payload is not safetensors (header is not a JSON object)")
    tensors = {k: v for k, v in header.items() if k != "__metadata__"}
    if len(tensors) > MAX_TENSORS:
        raise WeightsError(f"weights payload lists {len(tensors)} tensors, more than {MAX_TENSORS}")
    data_len = size - 8 - header_len
    for name, info in tensors.items():
        where = f"weights tensor {name[:64]!r}"
        if not isinstance(info, dict) or info.get("dtype") not in DTYPE_BYTES:
            raise WeightsError(f"{where}: missing or unsupported dtype")
        shape, offsets = info.get("shape"), info.get("data_offsets")
        if not (isinstance(shape, list) and len(shape) <= 8 and all(
                isinstance(d, int) and not isinstance(d, bool) and 0 <= d <= max_bytes for d in shape)):
            raise WeightsError(f"{where}: shape must be a list of at most 8 sizes")
        if not (isinstance(offsets, list) and len(offsets) == 2 and all(
                isinstance(o, int) and not isinstance(o, bool) for o in offsets)
                and 0 <= offsets[0] <= offsets[1] <= data_len):
            raise WeightsError(f"{where}: data_offsets outside the payload")
        numel = math.prod(shape)
        if numel * DTYPE_BYTES[info["dtype"]] != offsets[1] - offsets[0]:
            raise WeightsError(f"{where}: shape and dtype do not match its byte range")
    return header


def _int_in(value: Any, key: str) -> int:
    lo, hi = ARCH_LIMITS[key]
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise WeightsError(f"weights config {key.rstrip('[]#')}: {value!r:.40} is not an integer in "
                           f"[{lo}, {hi}]")
    return value


def check_architecture(config: Any) -> None:
    """Raise WeightsError unless an actor config's architecture fields lie in ARCH_LIMITS (fields a
    config leaves out take ActorConfig's defaults, which do)."""
    if not isinstance(config, dict):
        raise WeightsError("weights config must be a JSON object")
    enc = config.get("encoder", {})
    if not isinstance(enc, dict):
        raise WeightsError("weights config encoder must be a JSON object")
    for key in ("input_size", "attention_reduction", "feature_dim", "state_dim"):
        if key in enc:
            _int_in(enc[key], f"encoder.{key}")
    if "channels" in enc:
        channels = enc["channels"]
        if not isinstance(channels, list):
            raise WeightsError("weights config encoder.channels must be a list")
        _int_in(len(channels), "encoder.channels#")
        for c in channels:
            _int_in(c, "encoder.channels[]")
    for key in ("hidden_dim", "n_actions"):
        if key in config:
            _int_in(config[key], key)
    for key in ("action_low", "action_high"):
        if key in config:
            bounds = config[key]
            if not isinstance(bounds, list):
                raise WeightsError(f"weights config {key} must be a list")
            _int_in(len(bounds), f"{key}#")
            if not all(isinstance(b, int | float) and not isinstance(b, bool) and math.isfinite(b)
                       for b in bounds):
                raise WeightsError(f"weights config {key} must hold finite numbers")


def actor_numel(config: dict[str, Any]) -> int:
    """Values (parameters and buffers) of the actor a config describes, counted on the meta device."""
    try:
        cfg = ActorConfig.from_dict(config)
        with torch.device("meta"):
            actor = Actor(cfg)
    except (TypeError, ValueError, KeyError) as exc:
        raise WeightsError(f"weights config is not a valid actor config: {exc}") from None
    return sum(t.numel() for t in actor.state_dict().values())


def decode_weights(payload: bytes, max_bytes: int = MAX_PAYLOAD_BYTES) -> tuple[dict[str, torch.Tensor],
                                                                               dict[str, Any]]:
    """safetensors bytes -> (state_dict, meta) with meta["version"] an int and meta["config"] a dict.

    Raises WeightsError for bytes that are not safetensors or exceed the bounds (module docstring), a
    wrong or missing format tag, a missing/invalid version or config, or an actor config (one with an
    ``encoder``) out of ARCH_LIMITS or describing another number of values than the payload holds.
    All of it is checked on the header before the tensors are read.
    """
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise WeightsError(f"weights payload must be bytes, got {type(payload).__name__}")
    header = _header(payload, max_bytes)
    md = header.get("__metadata__") or {}
    if not isinstance(md, dict) or not all(isinstance(v, str) for v in md.values()):
        raise WeightsError("weights metadata must map strings to strings")
    md = dict(md)
    if md.get("format") != WEIGHTS_FORMAT:
        raise WeightsError(f"weights format {str(md.get('format'))[:40]!r} is not {WEIGHTS_FORMAT!r}")
    meta: dict[str, Any] = dict(md)
    try:
        meta["version"] = int(md["version"])
        meta["config"] = json.loads(md["config"]) if "config" in md else None
    except (KeyError, ValueError) as exc:
        raise WeightsError(f"weights metadata has a missing or invalid version/config: {exc}") from None
    config = meta["config"]
    if isinstance(config, dict) and "encoder" in config:
        check_architecture(config)
        held = sum(math.prod(v["shape"]) for k, v in header.items() if k != "__metadata__")
        described = actor_numel(config)
        if held != described:
            raise WeightsError(f"weights tensors do not fit the payload's own config (tensor shapes of a "
                               f"different actor config): it describes {described} values, the tensors "
                               f"hold {held}")
    try:
        state = st_load(bytes(payload))
    except (SafetensorError, ValueError) as exc:
        raise WeightsError(f"weights payload is not valid safetensors: {exc}") from None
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
