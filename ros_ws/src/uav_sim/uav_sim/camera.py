"""Depth camera intrinsics and mounting, shared by both depth backends (depth.py, scene.py).

Pixel sampling follows PyBullet's TinyRenderer (corner sampling, see depth.py); the slopes below are
what both backends cast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class CameraConfig:
    """Depth camera intrinsics and mounting.

    width, height: pixels. hfov_deg: horizontal field of view (deg). max_range: far plane (m).
    near: near plane (m). forward_offset / up_offset: camera position relative to the drone centre (m),
    along the body x axis and world z.
    """

    width: int = 64
    height: int = 64
    hfov_deg: float = 90.0
    max_range: float = 20.0
    near: float = 0.05
    forward_offset: float = 0.0
    up_offset: float = 0.0

    @property
    def tan_half_h(self) -> float:
        return math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def tan_half_v(self) -> float:
        return self.tan_half_h * self.height / self.width

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.tan_half_v))

    def column_slopes(self) -> NDArray[np.float64]:
        """(W,) rightward ray slope per column (TinyRenderer corner sampling)."""
        j = np.arange(self.width, dtype=np.float64)
        return (-1.0 + 2.0 * j / self.width) * self.tan_half_h

    def row_slopes(self) -> NDArray[np.float64]:
        """(H,) upward ray slope per row (TinyRenderer corner sampling)."""
        i = np.arange(self.height, dtype=np.float64)
        return (1.0 - 2.0 * (i + 1.0) / self.height) * self.tan_half_v


def camera_positions(
    cfg: CameraConfig, pos: NDArray[np.float64], yaw: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Camera centres (B, 3) for drone centres pos (B, 3) and yaws (B,)."""
    off = np.stack(
        [
            cfg.forward_offset * np.cos(yaw),
            cfg.forward_offset * np.sin(yaw),
            np.full_like(yaw, cfg.up_offset),
        ],
        1,
    )
    return pos + off
