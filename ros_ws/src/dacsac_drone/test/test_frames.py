"""frames: FLU -> FRD command signs, NED -> ENU positions, attitudes and body twist (REP 103 / 105)."""

from __future__ import annotations

import math

import pytest
from dacsac_drone.frames import (
    VelocityCommand,
    euler_from_quaternion,
    flu_to_frd_command,
    ned_frd_to_enu_flu,
    ned_to_enu,
    odometry_from_ned,
    quaternion_from_euler,
    quaternion_normalize,
    rotate,
    yaw_ned_to_enu,
)


def test_flu_command_to_frd_flips_y_z_and_yaw_rate() -> None:
    assert flu_to_frd_command(VelocityCommand(1.5, 0.5, 0.25, 0.3)) == VelocityCommand(1.5, -0.5, -0.25, -0.3)


def test_ned_position_to_enu() -> None:
    # 3 m north, 1 m east, 1.5 m up  ->  ENU x = east, y = north, z = up
    assert ned_to_enu((3.0, 1.0, -1.5)) == (1.0, 3.0, 1.5)


@pytest.mark.parametrize(("yaw_ned", "yaw_enu"), [
    (0.0, math.pi / 2),          # facing north
    (math.pi / 2, 0.0),          # facing east
    (math.pi, -math.pi / 2),     # facing south
    (-math.pi / 2, math.pi),     # facing west
    (0.3, math.pi / 2 - 0.3),
])
def test_heading_ned_to_enu(yaw_ned: float, yaw_enu: float) -> None:
    assert yaw_ned_to_enu(yaw_ned) == pytest.approx(yaw_enu, abs=1e-12)
    q = ned_frd_to_enu_flu(quaternion_from_euler(0.0, 0.0, yaw_ned))
    assert math.cos(euler_from_quaternion(q)[2] - yaw_enu) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("rpy", [(0.1, 0.05, 0.3), (-0.4, 0.3, 2.5), (0.2, -0.6, -1.9)])
def test_attitude_quaternion_matches_the_euler_rule(rpy: tuple[float, float, float]) -> None:
    """q_ENU_FLU from the frame rotations equals Euler (roll, -pitch, pi/2 - yaw)."""
    roll, pitch, yaw = rpy
    got = ned_frd_to_enu_flu(quaternion_from_euler(roll, pitch, yaw))
    want = quaternion_normalize(quaternion_from_euler(roll, -pitch, math.pi / 2 - yaw))
    assert got == pytest.approx(want, abs=1e-12)


def test_nose_up_and_right_wing_down_in_enu_flu() -> None:
    """Physical checks: the FLU nose (x) and left wing (y) of a tilted vehicle, seen in ENU."""
    # pitch +0.2 in FRD is nose up: the nose points up in ENU
    nose = rotate(ned_frd_to_enu_flu(quaternion_from_euler(0.0, 0.2, 0.0)), (1.0, 0.0, 0.0))
    assert nose == pytest.approx((0.0, math.cos(0.2), math.sin(0.2)), abs=1e-12)
    # roll +0.2 in FRD is right wing down: the left wing (FLU +y) points up
    left = rotate(ned_frd_to_enu_flu(quaternion_from_euler(0.2, 0.0, 0.0)), (0.0, 1.0, 0.0))
    assert left[2] == pytest.approx(math.sin(0.2), abs=1e-12)


def test_odometry_twist_is_in_base_link_flu() -> None:
    rates = (0.1, 0.2, 0.3)
    # facing east (yaw_ned = pi/2), moving north: that is to the vehicle's left
    odom = odometry_from_ned((3.0, 1.0, -1.5), (1.0, 0.0, 0.0), quaternion_from_euler(0.0, 0.0, math.pi / 2),
                             rates)
    assert odom.position == (1.0, 3.0, 1.5)
    assert odom.linear == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    assert odom.angular == (0.1, -0.2, -0.3)
    assert odom.yaw == pytest.approx(0.0, abs=1e-12)
    # facing north, descending at 0.5 m/s: body z (up) is -0.5
    odom = odometry_from_ned((0.0, 0.0, 0.0), (2.0, 0.0, 0.5), quaternion_from_euler(0.0, 0.0, 0.0), rates)
    assert odom.linear == pytest.approx((2.0, 0.0, -0.5), abs=1e-12)
    assert odom.yaw == pytest.approx(math.pi / 2, abs=1e-12)


def test_bad_quaternion_raises() -> None:
    with pytest.raises(ValueError, match="not a rotation"):
        quaternion_normalize((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="not a rotation"):
        odometry_from_ned((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
