# dacsac eval at the control rate of fly-mavlink's 30 Hz camera: one action per 1/30 s, and the same
# 100 s limit as the default 400 steps of 0.25 s (docs/real_drone.md, "Measured: fly-mavlink").
env:
  control_period: 0.03333333333333333
  max_steps: 3000
