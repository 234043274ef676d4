# d435_sim2real.yaml with the previous command in the state (issue #19, item 3): the actor reads
# (cos, sin, v_prev m/s, w_prev rad/s), so under the randomised 30-150 ms latency it can tell which
# command is still acting. env is restated whole (an extending file's env replaces its parent's).
#   dacsac train --world env1,env2,random --order 12345 --episodes 600 --seed 1 \
#     --config ros_ws/src/dacsac_trainer/config/d435_sim2real_command.yaml
extends: d435_sim2real.yaml
network:
  encoder:
    state_layout: heading_command
    state_dim: 4
env:
  camera: d435
  sensor_model: true
  sim2real: sim2real.yaml
  state_command: true
