# `make train` / `dacsac ros-train --config <this file>`: train DAC-SAC over the ROS 2 nodes.
#
# One file for the launcher and for every node: it is a ROS 2 parameter file (each node reads its own
# section, the `/**/` wildcard matches it in any namespace) plus the launcher's `/dacsac_stack` section,
# which no node reads. `ros2 launch dacsac_bringup train.launch.py` (apt / Docker ROS) reads it too.
# Command-line options of `dacsac ros-train` (--episodes, --world, --num-sims, --out, ...) override it.
/dacsac_stack:
  ros__parameters:
    world: env1
    episodes: 400             # cap; training normally ends earlier, at the first passing evaluation
                              # (make_train_learner.yaml) or at time_budget_s
    time_budget_s: 480.0      # training time (s): no episode starts after it; with start-up and the
                              # final evaluation the run fits 10 minutes (docs/ros.md, make train)
    num_sims: 1
    out_dir: runs/make-train
    seed: 0
    train_config: make_train_learner.yaml   # learner YAML (TrainConfig), relative to this file
    action_mode: discrete     # the paper's forward / left / right (SAC-Discrete); it matched continuous
                              # commands over five seeds each (docs/ros.md, discrete actions);
                              # --action-mode continuous trains a continuous actor
    eval_rounds: 100          # deterministic Env1 evaluation of best.pt and the final checkpoint (in-process)
    eval_world: env1

/**/sim_node:
  ros__parameters:
    mode: lockstep
    renderer: analytic        # image size, range, period and max_steps as uav_sim EnvConfig (what the
    max_range: 20.0           # evaluation flies); a learner config's env section overrides them
    control_period: 0.25
    max_steps: 400
    republish_timeout: 2.0    # lockstep: resend an unanswered observation after this (s, wall clock)

/**/policy_node:
  ros__parameters:
    mode: lockstep
    sensor_qos: reliable      # lockstep simulation: a lost observation would cost a republish
    deterministic: false      # training: sample actions (exploration); flight uses the mean

/**/trainer_node:
  ros__parameters:
    checkpoint_every: 25
    torch_threads: 1          # measured: 2 threads on a busy 2-core machine ran 9x slower than 1
    learn_while_flying: true  # the simulator flies the next episode (fixed weights) while this one is
                              # learned, instead of idling: docs/ros.md, make train
    save_buffers: true
    wait_for_policy_s: 20.0
    episode_flush_s: 5.0
