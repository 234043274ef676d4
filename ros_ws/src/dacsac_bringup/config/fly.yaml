# Parameters for flying a trained policy (fly.launch.py): the simulator restarts episodes by itself and
# the policy takes the mean action. Keep image size, range and control period as in training.
/**/sim_node:
  ros__parameters:
    world: env1
    mode: lockstep
    auto_reset: true
    image_width: 32
    image_height: 32
    max_range: 20.0
    control_period: 0.25
    max_steps: 400

/**/policy_node:
  ros__parameters:
    mode: lockstep
    sensor_qos: reliable      # lockstep simulation: a lost observation would cost a republish
    deterministic: true
