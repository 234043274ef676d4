# Train DAC-SAC over ROS 2 in three containers on one host: the simulator, the policy node and the
# trainer, as `make train` / `dacsac ros-train` run them (one simulator in /sim0, make_train.yaml).
#
#   docker compose -f docker/compose.train.yaml build
#   docker compose -f docker/compose.train.yaml up --abort-on-container-exit --exit-code-from trainer
#
# The trainer exits 0 once its episode budget is spent; --abort-on-container-exit then stops the other
# two. Checkpoints, logs and plots go to the named volume `runs` (/opt/dacsac/runs in the containers;
# copy them out with `docker compose -f docker/compose.train.yaml cp trainer:/opt/dacsac/runs/compose-train ./runs/`).
# Why `ipc: host` and `network_mode: host`: docs/docker.md.
name: dacsac-train

x-ros-node: &ros-node
  image: dacsac:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host        # one host: DDS discovery on the loopback interface
  ipc: host                 # Fast DDS shared-memory transport between the containers
  init: true                # signals reach the node (checkpoint on stop), zombies are reaped
  environment:
    ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}

services:
  sim:
    <<: *ros-node
    command: [ros2, run, uav_sim, sim_node, --ros-args, -r, "__ns:=/sim0",
              --params-file, ros_ws/src/dacsac_trainer/config/make_train.yaml,
              -p, "world:=env1", -p, "seed:=0"]

  policy:
    <<: *ros-node
    command: [ros2, run, dacsac_policy, policy_node, --ros-args, -r, "__ns:=/sim0",
              --params-file, ros_ws/src/dacsac_trainer/config/make_train.yaml,
              -p, "seed:=1"]

  trainer:
    <<: *ros-node
    depends_on: [sim, policy]
    command: [ros2, run, dacsac_trainer, trainer_node, --ros-args,
              --params-file, ros_ws/src/dacsac_trainer/config/make_train.yaml,
              -p, "namespaces:=[sim0]", -p, "episodes:=150", -p, "world:=env1", -p, "seed:=0",
              -p, "checkpoint_dir:=/opt/dacsac/runs/compose-train"]
    volumes:
      - runs:/opt/dacsac/runs
    stop_grace_period: 60s  # time to write checkpoint.pt on `docker compose stop` / Ctrl-C

volumes:
  runs:
