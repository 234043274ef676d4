"""Throttled logging, the same in every node: one line per key at most once per period (seconds, steady
clock), so a stream of bad messages (30 Hz) gives a line every few seconds, not a flood.

Severity has its own call site per level: rclpy refuses a logger call site that changes severity
between calls. ROS-free: it takes any logger with ``warning`` and ``error``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any


class ThrottledLog:
    """``warn(key, text)`` / ``error(key, text)``, each key at most once per ``period()`` seconds."""

    def __init__(self, logger: Any, period: Callable[[], float]) -> None:
        self._logger = logger
        self._period = period
        self._last: dict[str, float] = {}
        self.last_text = ""  # the newest text given, logged or not (for diagnostics)

    def _due(self, key: str, text: str) -> bool:
        self.last_text = text
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= float(self._period()):
            self._last[key] = now
            return True
        return False

    def warn(self, key: str, text: str) -> None:
        if self._due(key, text):
            self._logger.warning(text)

    def error(self, key: str, text: str) -> None:
        if self._due(key, text):
            self._logger.error(text)
