"""Frame conversions between ROS (REP 103 / REP 105) and MAVLink autopilots (PX4, ArduPilot).

ROS side:
  odom       world frame, ENU: x East, y North, z Up (metres); yaw counter-clockwise from +x (East).
  base_link  body frame, FLU: x Forward, y Left, z Up; angular rates right-handed about those axes.
MAVLink side:
  local NED  the autopilot's local frame (origin = EKF origin): x North, y East, z Down (metres);
             yaw clockwise from North.
  body FRD   x Forward, y Right, z Down; ATTITUDE rollspeed/pitchspeed/yawspeed are p, q, r about FRD.

Quaternions are (w, x, y, z) tuples; q_A_B rotates vectors from frame B into frame A
(v_A = R(q_A_B) v_B), which is how both ROS orientations and MAVLink attitudes are defined.
Everything here is pure Python and ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vector3 = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]  # (w, x, y, z)

_S = math.sqrt(0.5)
# R_ENU_NED: swaps x and y and flips z; a half turn about the (1, 1, 0) axis.
Q_ENU_NED: Quaternion = (0.0, _S, _S, 0.0)
# R_FRD_FLU = R_FLU_FRD = diag(1, -1, -1); a half turn about x.
Q_FRD_FLU: Quaternion = (0.0, 1.0, 0.0, 0.0)


@dataclass(frozen=True)
class VelocityCommand:
    """A body-frame velocity setpoint: linear m/s along the frame's axes, yaw rate rad/s about its z."""

    vx: float
    vy: float
    vz: float
    yaw_rate: float

    def is_zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.vz == 0.0 and self.yaw_rate == 0.0

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.vx, self.vy, self.vz, self.yaw_rate))


ZERO_COMMAND = VelocityCommand(0.0, 0.0, 0.0, 0.0)


def flu_to_frd_command(cmd: VelocityCommand) -> VelocityCommand:
    """Body FLU twist (REP 103 cmd_vel: +x forward, +y left, +z up, +yaw rate CCW seen from above)
    -> body FRD setpoint (+x forward, +y right, +z down, +yaw rate clockwise seen from above)."""
    return VelocityCommand(cmd.vx, -cmd.vy, -cmd.vz, -cmd.yaw_rate)


def ned_to_enu(v: Vector3) -> Vector3:
    """A vector (position, velocity) in local NED -> the same vector in ENU: (E, N, U) = (y, x, -z)."""
    return (v[1], v[0], -v[2])


def frd_to_flu(v: Vector3) -> Vector3:
    """A body-frame vector (velocity, angular rate) in FRD -> FLU: (x, -y, -z)."""
    return (v[0], -v[1], -v[2])


def quaternion_multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    """Hamilton product a * b (apply b first, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quaternion_conjugate(q: Quaternion) -> Quaternion:
    return (q[0], -q[1], -q[2], -q[3])


def quaternion_normalize(q: Quaternion) -> Quaternion:
    """Unit quaternion with w >= 0 (q and -q are one rotation); raises ValueError for a zero or
    non-finite quaternion."""
    n = math.sqrt(sum(c * c for c in q))
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"not a rotation quaternion: {q}")
    sign = -1.0 if q[0] < 0.0 else 1.0
    return (sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n)


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> Quaternion:
    """Intrinsic Z-Y-X (yaw, then pitch, then roll) Euler angles in radians -> quaternion.
    The same convention as MAVLink ATTITUDE and ROS tf2 setRPY."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quaternion(q: Quaternion) -> Vector3:
    """Quaternion -> (roll, pitch, yaw) in radians, Z-Y-X, yaw in (-pi, pi]."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def rotate(q: Quaternion, v: Vector3) -> Vector3:
    """R(q) v."""
    p = quaternion_multiply(quaternion_multiply(q, (0.0, *v)), quaternion_conjugate(q))
    return (p[1], p[2], p[3])


def ned_frd_to_enu_flu(q_ned_frd: Quaternion) -> Quaternion:
    """Attitude of body FRD in local NED (MAVLink) -> attitude of base_link FLU in odom ENU (ROS):
    q_ENU_FLU = q_ENU_NED * q_NED_FRD * q_FRD_FLU. In Euler angles this is
    (roll, -pitch, pi/2 - yaw)."""
    return quaternion_normalize(quaternion_multiply(quaternion_multiply(Q_ENU_NED, q_ned_frd), Q_FRD_FLU))


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """Heading clockwise from North -> heading counter-clockwise from East, wrapped to (-pi, pi]."""
    return math.atan2(math.cos(yaw_ned), math.sin(yaw_ned))  # = pi/2 - yaw_ned, wrapped


@dataclass(frozen=True)
class OdometryENU:
    """What nav_msgs/Odometry carries: pose of base_link (FLU) in odom (ENU), twist in base_link.

    position m, orientation (w, x, y, z), linear m/s and angular rad/s both in base_link FLU
    (nav_msgs/Odometry states its twist in child_frame_id)."""

    position: Vector3
    orientation: Quaternion
    linear: Vector3
    angular: Vector3

    @property
    def yaw(self) -> float:
        """Heading of base_link in odom, rad, counter-clockwise from East."""
        return euler_from_quaternion(self.orientation)[2]


def odometry_from_ned(position_ned: Vector3, velocity_ned: Vector3, q_ned_frd: Quaternion,
                      rates_frd: Vector3) -> OdometryENU:
    """LOCAL_POSITION_NED (position m, velocity m/s in local NED) + ATTITUDE (FRD in NED, body rates
    rad/s about FRD) -> ENU/FLU odometry with the linear velocity rotated into base_link."""
    q_enu_flu = ned_frd_to_enu_flu(quaternion_normalize(q_ned_frd))
    linear_body = rotate(quaternion_conjugate(q_enu_flu), ned_to_enu(velocity_ned))
    return OdometryENU(ned_to_enu(position_ned), q_enu_flu, linear_body, frd_to_flu(rates_frd))
