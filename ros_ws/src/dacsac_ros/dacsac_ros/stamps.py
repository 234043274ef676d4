"""Stamps as integer nanoseconds (the key the nodes pair messages by) and yaw from a quaternion.

ROS-free: it reads and makes the fields of a builtin_interfaces/Time (``sec``, ``nanosec``) of any
object that has them (an rclpy message, a rosbags one, a test's), so the bag readers, which run
without rclpy, share it with the nodes."""

from __future__ import annotations

import math
from typing import Any

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (or anything with ``sec`` and ``nanosec``)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def stamp_fields(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time for integer nanoseconds (>= 0; Time's sec is int32):
    ``Time(sec=..., nanosec=...)`` of them is the stamp."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"a stamp cannot be negative, got {ns} ns")
    sec, nanosec = divmod(ns, NS_PER_S)
    if sec >= 2**31:
        raise ValueError(f"stamp {ns} ns overflows builtin_interfaces/Time (int32 seconds)")
    return sec, nanosec


def yaw_from_quaternion(q: Any) -> float:
    """Yaw (rad, about +z, in (-pi, pi]) of a quaternion with fields x, y, z, w (ZYX convention).

    Works for non-unit quaternions (atan2 is scale-free); the zero quaternion gives 0.
    """
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2.0 * (w * z + x * y), (w * w + x * x) - (y * y + z * z))


def odometry_pose(odom: Any) -> tuple[float, float, float] | None:
    """(x m, y m, yaw rad) of a ``nav_msgs/Odometry`` (its pose.pose, in its header frame), None for None."""
    if odom is None:
        return None
    p = odom.pose.pose
    return float(p.position.x), float(p.position.y), yaw_from_quaternion(p.orientation)
