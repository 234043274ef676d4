"""Depth image decoding and network input preparation (no ROS imports).

Pipeline: sensor_msgs/Image fields -> ``decode_depth_image`` -> float32 metres (H, W), no-return
pixels (NaN, inf, 0, negative) set to ``max_range_m`` -> ``depth_to_input`` -> float32 (1, S, S)
in [0, 1] (metres / max_range_m, area-downsampled to the network side S).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.nn import functional as F

SUPPORTED_ENCODINGS = ("32FC1", "16UC1", "mono16")


class ImageError(ValueError):
    """A depth image that cannot be decoded; the message names the reason."""


def decode_depth_image(
    encoding: str,
    height: int,
    width: int,
    step: int,
    data: bytes | bytearray | memoryview | np.ndarray,
    is_bigendian: bool = False,
    max_range_m: float = 10.0,
) -> np.ndarray:
    """sensor_msgs/Image fields -> float32 depth in metres, shape (height, width).

    32FC1 holds metres; 16UC1 (and mono16) hold millimetres. ``step`` is the row length in bytes and
    may include padding. NaN, +-inf, 0 and negative values mean "no return" and read ``max_range_m``;
    values beyond ``max_range_m`` are clipped to it.
    Raises ImageError for an unknown encoding, non-positive size, a step shorter than one row or not a
    whole number of pixels, or a data buffer whose length is not step * height.
    """
    if encoding not in SUPPORTED_ENCODINGS:
        raise ImageError(f"unsupported depth encoding {encoding!r}; expected one of {SUPPORTED_ENCODINGS}")
    if height <= 0 or width <= 0:
        raise ImageError(f"image size must be positive, got height={height} width={width}")
    bpp = 4 if encoding == "32FC1" else 2
    if step < width * bpp:
        raise ImageError(f"step {step} bytes is shorter than one row ({width} px x {bpp} B = {width * bpp})")
    if step % bpp != 0:
        raise ImageError(f"step {step} is not a multiple of the pixel size {bpp} B")
    buf = (
        np.frombuffer(data, dtype=np.uint8)
        if not isinstance(data, np.ndarray)
        else data.view(np.uint8).ravel()
    )
    if buf.size != step * height:
        raise ImageError(
            f"data has {buf.size} bytes, expected step x height = {step} x {height} = {step * height}"
        )
    order = ">" if is_bigendian else "<"
    dtype = np.dtype(f"{order}f4") if bpp == 4 else np.dtype(f"{order}u2")
    rows = buf.reshape(height, step)[:, : width * bpp]
    img = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
    metres = img.astype(np.float32) if bpp == 4 else img.astype(np.float32) * np.float32(0.001)
    return clean_depth(metres, max_range_m)


def clean_depth(depth_m: np.ndarray, max_range_m: float) -> np.ndarray:
    """Replace no-return pixels (NaN, inf, <= 0) by ``max_range_m`` and clip to [0, max_range_m]."""
    d = np.asarray(depth_m, dtype=np.float32)
    bad = ~np.isfinite(d) | (d <= 0.0)
    if bad.any():
        d = np.where(bad, np.float32(max_range_m), d)
    return np.minimum(d, np.float32(max_range_m))


def depth_to_input(depth_m: np.ndarray, size: int, max_range_m: float) -> np.ndarray:
    """Metres (H, W) or (1, H, W) -> float32 (1, size, size) in [0, 1].

    Downsampling averages pixel areas (block mean when H and W are multiples of ``size``, torch
    area interpolation otherwise); smaller images are upsampled bilinearly. No-return pixels are
    treated as ``max_range_m`` first.
    """
    d = np.asarray(depth_m, dtype=np.float32)
    if d.ndim == 3:
        if d.shape[0] != 1:
            raise ImageError(f"depth must be (H, W) or (1, H, W), got shape {d.shape}")
        d = d[0]
    if d.ndim != 2:
        raise ImageError(f"depth must be (H, W) or (1, H, W), got shape {d.shape}")
    d = clean_depth(d, max_range_m) * np.float32(1.0 / max_range_m)
    h, w = d.shape
    if (h, w) == (size, size):
        out = d
    elif h % size == 0 and w % size == 0:
        out = d.reshape(size, h // size, size, w // size).mean(axis=(1, 3), dtype=np.float32)
    else:
        t = torch.from_numpy(np.ascontiguousarray(d))[None, None]
        mode = "area" if h >= size and w >= size else "bilinear"
        kwargs = {} if mode == "area" else {"align_corners": False}
        out = F.interpolate(t, size=(size, size), mode=mode, **kwargs)[0, 0].numpy()
    return np.ascontiguousarray(out, dtype=np.float32)[None]


def heading_state(x: float, y: float, yaw: float, goal_x: float, goal_y: float) -> tuple[float, float]:
    """(cos, sin) of the heading error e = atan2(goal_y - y, goal_x - x) - yaw (rad, world frame odom).

    e > 0 means the goal lies to the left (counter-clockwise) of the nose; (1, 0) is pointing at it.
    """
    err = math.atan2(goal_y - y, goal_x - x) - yaw
    return math.cos(err), math.sin(err)
