"""QoS profiles of the dacsac topics, named by role (docs/ros.md, QoS).

- ``sensor_qos``: SensorDataQoS-style stream (KEEP_LAST, VOLATILE, small depth). Best effort by
  default, so a subscriber with it matches both reliable and best-effort publishers (a reliable
  subscriber never matches a best-effort publisher, such as a camera driver).
- ``reliable_qos``: KEEP_LAST, RELIABLE, VOLATILE; the lockstep loop's observations and commands.
- ``latched_qos``: RELIABLE, TRANSIENT_LOCAL, depth 1; state a late joiner must still receive
  (goal, weights, emergency stop). It matches a publisher only if that one is transient local too.
"""

from __future__ import annotations

from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

RELIABILITY = {"best_effort": QoSReliabilityPolicy.BEST_EFFORT, "reliable": QoSReliabilityPolicy.RELIABLE}


def _check_depth(depth: int) -> int:
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
        raise ValueError(f"QoS depth must be an int >= 1, got {depth!r}")
    return depth


def sensor_qos(depth: int = 5, reliability: str = "best_effort") -> QoSProfile:
    """Sensor stream: KEEP_LAST ``depth``, VOLATILE, ``reliability`` "best_effort" or "reliable"."""
    if reliability not in RELIABILITY:
        raise ValueError(f"reliability must be one of {tuple(RELIABILITY)}, got {reliability!r}")
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST,
        depth=_check_depth(depth),
        reliability=RELIABILITY[reliability],
        durability=QoSDurabilityPolicy.VOLATILE,
    )


def reliable_qos(depth: int = 10) -> QoSProfile:
    """KEEP_LAST ``depth``, RELIABLE, VOLATILE."""
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST,
        depth=_check_depth(depth),
        reliability=QoSReliabilityPolicy.RELIABLE,
        durability=QoSDurabilityPolicy.VOLATILE,
    )


def latched_qos() -> QoSProfile:
    """KEEP_LAST 1, RELIABLE, TRANSIENT_LOCAL: the newest message waits for late subscribers."""
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST,
        depth=1,
        reliability=QoSReliabilityPolicy.RELIABLE,
        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
    )
