# Sim-to-real randomisation ranges (uav_sim.perturb.Sim2RealConfig), each [lo, hi] drawn uniformly per
# episode from the drone's seeded generator. A training config points at this file with
#   env: {sim2real: sim2real.yaml}     (a path relative to the config, see d435_sim2real.yaml)
# and `dacsac eval --perturb KEY=on` flies a factor at the top of its range here. Models, formulas and
# the choice of each figure: docs/sim2real.md, "Latency, attitude, wind and odometry".

# Sensor-to-actuation delay (s): image exposure to the setpoint acting. A 30 fps depth stream is 33 ms
# per frame and the D4xx pipeline adds about one more frame of processing; the chain measured here
# (docs/real_drone.md: frame publish -> MAVLink setpoint 8-28 ms incl. the bridge's 20 Hz tick, up to
# 50 ms) comes on top, and PX4 offboard velocity setpoints then pass its 50-250 Hz loops. 30-150 ms is
# the range issue #19 asks for and spans a fast onboard chain to a slow companion computer.
latency_s: [0.03, 0.15]

# Control rate (Hz). [0, 0] keeps the training config's control_period (4 Hz: the paper's 0.25 s);
# randomising it changes the steps per episode and the per-step reward sums, so it stays off here.
# The flight stack answers every 30 Hz frame; dacsac eval --perturb rate=30 flies that rate.
control_hz: [0.0, 0.0]

# Attitude from acceleration (pitch = atan(a_x / g), roll from the lateral and centripetal
# acceleration, first-order attitude lag): ~22 deg at 4 m/s^2, the issue's ~20 deg.
tilt: true

# Camera mount pitch offset (deg, > 0 down) on top of the camera's nominal mount: the issue's
# +-5 deg, the spread of hand-made mounts and of the airframe's trim pitch in forward flight.
mount_pitch_deg: [-5.0, 5.0]

# Mean horizontal wind (m/s), direction uniform. 0-3 m/s: "light air" to "light breeze" (Beaufort 1-2,
# <= 3.3 m/s), what an indoor-ish corridor flight or a calm outdoor day sees; PX4 multicopters are
# usually rated for 10+ m/s, so this is far from the airframe's limit but enough to lean (~5 deg).
wind_mean: [0.0, 3.0]

# Dryden turbulence intensity sigma_u = sigma_v (m/s). MIL-F-8785C low altitude: sigma_w = 0.1 W20
# (W20: the mean wind at 20 ft) and sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4 = 1.96 sigma_w at the
# model's 10 ft floor, so sigma_u = 0.196 W20: 0.59 m/s for the 3 m/s top of wind_mean, the top of
# this range. (Until 2026-12-22 the top was 1.5 m/s, the standard's "light turbulence" at W20 = 15 kt
# = 7.7 m/s: the gustiness of a wind 2.6 times the strongest mean wind drawn here.)
wind_sigma: [0.0, 0.6]
# Dryden length scale L_u (m): h / (0.177 + 0.000823 h)^1.2 at the 10 ft floor = 23 m.
wind_length_m: 23.0
# Time constant (s) with which the horizontal velocity loop cancels a wind change (integral action).
# A modelling choice, not a measured figure (as the vertical gust_rejection_tau 0.3 s): a gust of
# speed W displaces the drone by W * tau before the loop has it.
wind_rejection_tau: 0.5

# Odometry seen by the policy (its heading-error state), not the true pose. Position: white noise,
# std per axis (m); visual-inertial odometry on small drones drifts ~0.5-1 % of the distance flown
# (e.g. the RealSense T265 and VINS-Mono class), i.e. 0.25-0.5 m over a 55 m corridor; 0.3 m bounds it.
odom_pos_std: [0.0, 0.3]
# Heading random walk (rad/sqrt(s)): 0.01 rad/sqrt(s) is 0.1 rad (5.7 deg) after 100 s, the yaw drift
# of a magnetometer-free VIO/gyro heading over a flight (MEMS gyro bias instability of a few deg/h
# plus the VIO's yaw drift).
heading_drift: [0.0, 0.01]

# Depth noise (uav_sim DepthNoise fields) per episode, from clean to sensor_noise.yaml's levels.
depth_noise:
  std_rel: [0.0, 0.03]
  dropout: [0.0, 0.05]
  holes: [0.0, 0.05]
