"""policy_node's ROS parameters: the declared table (name: default, description, descriptor extras,
read-only) and the checks its descriptors cannot express. Units are in each description."""

from __future__ import annotations

from typing import Any

from dacsac_ros.params import ParameterTable, float_range, int_range

from dacsac_policy.preprocess import INVALID_RULES

MODES = ("lockstep", "realtime")
SENSOR_QOS = ("best_effort", "reliable")


# name: (default, description, extra descriptor fields, read_only)
PARAMETERS: ParameterTable = {
    "checkpoint": ("", "trainer checkpoint (.pt) or actor payload (.safetensors) loaded at start-up; "
                   "empty = wait for policy/weights", {}, True),
    "deterministic": (True, "true: mean action (flight, evaluation); false: sample (training)", {}, False),
    "seed": (-1, "seed of the action sampler; < 0 = 0", int_range(-1, 2**31 - 1), True),
    "mode": ("lockstep", "lockstep (pair depth and odom by stamp) or realtime (newest odom, staleness "
             "checks)", {}, True),
    "cmd_vel_stamped": (True, "publish TwistStamped (true) or plain Twist (false) on cmd_vel", {}, True),
    "max_speed": (2.0, "limit on |linear.x| (m/s)", float_range(0.0, 20.0), False),
    "max_yaw_rate": (1.0471975511965976, "limit on |angular.z| (rad/s)",
                     float_range(0.0, 10.0), False),
    "depth_timeout": (0.5, "realtime: zero velocity when the newest depth is older than this (s)",
                      float_range(0.01, 60.0), False),
    "odom_timeout": (0.5, "realtime: zero velocity when no odometry arrived for this long (s, steady clock)",
                     float_range(0.01, 60.0), False),
    "sensor_qos": ("best_effort", "reliability of the depth, camera_info and odom subscriptions: "
                   "best_effort (matches every publisher) or reliable (only reliable publishers)", {}, True),
    "invalid_depth": ("fill", "REP 118 invalid pixels (NaN, 0, -Inf): fill (from valid neighbours), "
                      "near (obstacle at the lens) or far (free space: unsafe)", {}, False),
    "max_invalid_fraction": (0.4, "a frame with a larger share of invalid pixels is blind: zero velocity",
                             float_range(0.0, 1.0), False),
    "use_camera_info": (True, "crop images to the trained field of view using depth/camera_info", {}, True),
    "require_camera_info": (False, "zero velocity until a depth/camera_info matching the image arrived",
                            {}, False),
    "fov_tolerance_deg": (2.0, "how much narrower (deg, per side) than training a camera may be",
                          float_range(0.0, 45.0), False),
    "watchdog_period": (0.1, "realtime: how often the stale-depth watchdog runs (s)",
                        float_range(0.01, 10.0), True),
    "max_range_m": (0.0, "depth no-return value and clip (m) used to decode images; 0 = the policy's own",
                    float_range(0.0, 1000.0), False),
    "diagnostics_period": (1.0, "seconds between /diagnostics messages",
                           float_range(0.05, 60.0), True),
    "torch_threads": (1, "torch intra-op threads for inference (one small image gains nothing from more; "
                      "more threads on a busy CPU cost 10x latency)", int_range(1, 256), True),
    "warn_period": (5.0, "seconds between repeats of one warning",
                    float_range(0.0, 3600.0), False),
}


def validate_parameters(values: dict[str, Any]) -> str | None:
    """Cross-field checks the descriptors cannot express; returns an error text or None."""
    if "mode" in values and values["mode"] not in MODES:
        return f"mode must be one of {MODES}, got {values['mode']!r}"
    if "sensor_qos" in values and values["sensor_qos"] not in SENSOR_QOS:
        return f"sensor_qos must be one of {SENSOR_QOS}, got {values['sensor_qos']!r}"
    if "invalid_depth" in values and values["invalid_depth"] not in INVALID_RULES:
        return f"invalid_depth must be one of {INVALID_RULES}, got {values['invalid_depth']!r}"
    return None
