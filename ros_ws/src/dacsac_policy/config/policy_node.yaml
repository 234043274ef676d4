# Parameters of dacsac_policy's policy_node, with their defaults (docs/architecture.md: topics).
#   ros2 run dacsac_policy policy_node --ros-args --params-file \
#       $(ros2 pkg prefix dacsac_policy)/share/dacsac_policy/config/policy_node.yaml -p checkpoint:=runs/x/best.pt
# `/**` applies them whatever the node is named or namespaced (the launcher renames it per simulator).
/**:
  ros__parameters:
    checkpoint: ""               # trainer checkpoint (.pt) or actor payload (.safetensors); "" = wait for policy/weights
    deterministic: true          # true: mean action (flight, evaluation); false: sampled (training)
    seed: -1                     # action sampler seed; < 0 = 0
    mode: lockstep               # lockstep (answer depth once odom with the same stamp is there) | realtime
    cmd_vel_stamped: true        # false: publish plain geometry_msgs/Twist
    max_speed: 2.0               # |linear.x| limit, m/s
    max_yaw_rate: 1.0471975511965976  # |angular.z| limit, rad/s (60 deg/s)
    depth_timeout: 0.5           # realtime: zero velocity when the newest depth is older than this, s
    odom_timeout: 0.5            # realtime: zero velocity when no odometry arrived for this long, s
    sensor_qos: best_effort      # depth, camera_info, odom subscriptions: best_effort (matches every publisher) | reliable
    invalid_depth: fill          # REP 118 invalid pixels: fill (from valid neighbours) | near | far (unsafe)
    max_invalid_fraction: 0.4    # more invalid pixels than this: blind frame, zero velocity
    use_camera_info: true        # crop images to the trained field of view with depth/camera_info
    require_camera_info: false   # zero velocity until camera_info matching the image arrived
    fov_tolerance_deg: 2.0       # a camera may be this much narrower (deg per side) than training
    watchdog_period: 0.1         # realtime: stale-depth watchdog period, s
    max_range_m: 0.0             # no-return value / clip used to decode images, m; 0 = the policy's own
    diagnostics_period: 1.0      # s between /diagnostics messages
    torch_threads: 1             # torch intra-op threads for inference (more costs latency on a busy CPU)
    warn_period: 5.0             # s between repeats of one warning
