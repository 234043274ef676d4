# Tiny stack for the integration tests (tests/test_trainer_node.py, tests/test_stack.py): a few short
# episodes, a small learner (see ros_test_learner.yaml) so that every episode ends with an update.
/dacsac_stack:
  ros__parameters:
    world: env1
    episodes: 3
    num_sims: 1
    out_dir: runs/ros-test
    seed: 0
    train_config: ros_test_learner.yaml
    eval_rounds: 2
    eval_world: env1

/**/sim_node:
  ros__parameters:
    mode: lockstep
    image_width: 32
    image_height: 32
    max_steps: 12
    republish_timeout: 2.0

/**/policy_node:
  ros__parameters:
    mode: lockstep
    sensor_qos: reliable      # lockstep simulation: a lost observation would cost a republish
    deterministic: false

/**/trainer_node:
  ros__parameters:
    checkpoint_every: 0
    torch_threads: 1
    wait_for_policy_s: 20.0
    episode_flush_s: 3.0
