# Parameters of dacsac_drone's mavlink_bridge, with their defaults (docs/real_drone.md).
#   ros2 run dacsac_drone mavlink_bridge --ros-args --params-file \
#       $(ros2 pkg prefix dacsac_drone)/share/dacsac_drone/config/mavlink_bridge.yaml -p mavlink_url:=/dev/ttyACM0
# All are read-only: the safety envelope is fixed for a flight. Floats need a decimal point (10.0, not 10).
/**:
  ros__parameters:
    mavlink_url: "udpin:0.0.0.0:14540"  # udpin/udpout/tcp:HOST:PORT or a serial device (/dev/ttyACM0)
    baud: 57600                  # serial only
    source_system: 1             # the bridge's MAVLink system id (the vehicle's)
    source_component: 191        # MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: 1             # the autopilot's system id
    target_component: 1          # the autopilot's component id; 0 = any
    setpoint_rate: 20.0          # Hz, 10..100 (PX4 offboard needs > 2 Hz)
    setpoint_frame: body_ned     # body_ned (MAV_FRAME_BODY_NED, PX4 + ArduPilot) | body_offset_ned (ArduPilot only)
    stream_in_hold: true         # hold: stream zero-velocity setpoints (true) or only heartbeats (false)
    cmd_timeout: 0.5             # s without a live (finite, not all-zero) cmd_vel -> hold until enabled again
    enable_ramp: 2.0             # s: after enable the command rises from zero to full over this time
    stop_stream_after: 2.0       # s more in hold without a live cmd_vel -> setpoints stop (autopilot failsafe)
    autopilot_timeout: 3.0       # s without an autopilot heartbeat -> link lost -> hold
    odom_timeout: 0.5            # s without LOCAL_POSITION_NED -> zero velocity
    fence_x_min: -2.0            # geofence in odom ENU (x East, y North), m
    fence_x_max: 30.0
    fence_y_min: -5.0
    fence_y_max: 5.0
    altitude_min: 0.3            # odom z limits, m above the autopilot's local origin
    altitude_max: 3.0
    fence_horizon: 1.0           # s look-ahead: a velocity crossing a face within it is zeroed
    max_horizontal_speed: 2.0    # m/s
    max_vertical_speed: 1.0      # m/s
    max_yaw_rate: 1.0471975511965976  # rad/s (60 deg/s)
    cmd_frame_id: base_link      # accepted cmd_vel frame_id ("" is accepted too)
    odom_frame_id: odom
    base_frame_id: base_link
    poll_period: 0.005           # s between MAVLink reads
    diagnostics_period: 1.0      # s between /diagnostics messages
