"""Weight payloads from untrusted peers are bounded before anything is allocated."""

from __future__ import annotations

import json
import struct
import time

import pytest
from dacsac_policy.networks import Actor, ActorConfig, EncoderConfig
from dacsac_policy.policy import Policy
from dacsac_policy.weights import (
    MAX_HEADER_BYTES,
    MAX_TENSORS,
    WEIGHTS_FORMAT,
    WeightsError,
    decode_weights,
    encode_weights,
)

SMALL = ActorConfig(encoder=EncoderConfig(input_size=16, channels=(4, 4, 4, 4), feature_dim=8), hidden_dim=16)


def _payload(cfg: ActorConfig | dict = SMALL, version: int = 1) -> bytes:
    config = cfg if isinstance(cfg, dict) else cfg.to_dict()
    actor = Actor(ActorConfig.from_dict(config) if isinstance(cfg, dict) else cfg)
    return encode_weights(actor.state_dict(), {"version": version, "config": config})


def _raw(header: dict, data: bytes = b"") -> bytes:
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + data


def _meta(config: dict | None = None) -> dict:
    md = {"format": WEIGHTS_FORMAT, "version": "1"}
    if config is not None:
        md["config"] = json.dumps(config)
    return {"__metadata__": md}


def test_a_valid_payload_decodes() -> None:
    state, meta = decode_weights(_payload())
    assert meta["version"] == 1 and set(state) == set(Actor(SMALL).state_dict())


def test_an_oversized_payload_is_refused_by_its_length() -> None:
    payload = _payload()
    with pytest.raises(WeightsError, match="exceeds the limit"):
        decode_weights(payload, max_bytes=len(payload) - 1)
    with pytest.raises(WeightsError, match="exceeds the limit"):
        decode_weights(memoryview(bytes(200)), max_bytes=100)


def test_a_huge_header_is_refused() -> None:
    header_len = MAX_HEADER_BYTES + 1
    payload = struct.pack("<Q", header_len) + b" " * header_len
    with pytest.raises(WeightsError, match="header of"):
        decode_weights(payload)


@pytest.mark.parametrize(("header", "needle"), [
    ({**_meta(), "t": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8000]}}, "outside the payload"),
    ({**_meta(), "t": {"dtype": "F32", "shape": [10**12], "data_offsets": [0, 8]}}, "shape"),
    ({**_meta(), "t": {"dtype": "F32", "shape": [3], "data_offsets": [0, 8]}}, "do not match"),
    ({**_meta(), "t": {"dtype": "PICKLE", "shape": [2], "data_offsets": [0, 8]}}, "dtype"),
    ({**_meta(), "t": {"dtype": "F32", "shape": [1] * 20, "data_offsets": [0, 4]}}, "at most 8"),
    ({**_meta(), **{f"t{i}": {"dtype": "U8", "shape": [0], "data_offsets": [0, 0]}
                    for i in range(MAX_TENSORS + 1)}}, "more than"),
    ({"__metadata__": {"format": WEIGHTS_FORMAT, "version": 1}}, "strings to strings"),
])
def test_malformed_headers_are_refused(header: dict, needle: str) -> None:
    with pytest.raises(WeightsError, match=needle):
        decode_weights(_raw(header, bytes(8)))


@pytest.mark.parametrize(("change", "field"), [
    ({"encoder": {"channels": [10**6, 4, 4, 4]}}, "encoder.channels"),
    ({"encoder": {"channels": [4] * 100}}, "encoder.channels"),
    ({"encoder": {"channels": "4444"}}, "encoder.channels"),
    ({"encoder": {"input_size": 100_000}}, "encoder.input_size"),
    ({"encoder": {"feature_dim": -1}}, "encoder.feature_dim"),
    ({"encoder": {"input_size": True}}, "encoder.input_size"),
    ({"hidden_dim": 10**9}, "hidden_dim"),
    ({"n_actions": 10**6}, "n_actions"),
    ({"action_low": [0.0] * 1000}, "action_low"),
    ({"action_high": [float("nan"), 1.0]}, "action_high"),
])
def test_absurd_architecture_fields_are_refused_with_the_field(change: dict, field: str) -> None:
    config = SMALL.to_dict()
    for k, v in change.items():
        config[k] = {**config[k], **v} if isinstance(v, dict) else v
    state = Actor(SMALL).state_dict()
    payload = encode_weights(state, {"version": 1, "config": config})
    with pytest.raises(WeightsError, match=f"weights config {field}"):
        decode_weights(payload)
    with pytest.raises(WeightsError):
        Policy.from_weights(payload)


def test_a_config_larger_than_its_tensors_is_refused_before_building_it() -> None:
    big = ActorConfig(encoder=EncoderConfig(input_size=512, channels=(1024,) * 4, feature_dim=8192),
                      hidden_dim=8192)  # every field in range, ~10^10 values: never allocated
    payload = encode_weights(Actor(SMALL).state_dict(), {"version": 1, "config": big.to_dict()})
    decode_weights(_payload())  # the meta device's first use is slow; time the check itself
    t0 = time.perf_counter()
    with pytest.raises(WeightsError, match="do not fit"):
        Policy.from_weights(payload)
    assert time.perf_counter() - t0 < 10.0


def test_garbage_is_refused_quickly() -> None:
    garbage = (b"", b"\x00" * 7, b"\xff" * 64, struct.pack("<Q", 2) + b"[]",
               struct.pack("<Q", 4) + b"\xff\xfe{}")
    for payload in garbage:
        with pytest.raises(WeightsError):
            decode_weights(payload)
