# Parameters of uav_sim's sim_node, with their defaults (docs/architecture.md: topics and lockstep protocol).
#   ros2 run uav_sim sim_node --ros-args --params-file $(ros2 pkg prefix uav_sim)/share/uav_sim/config/sim_node.yaml
# `/**` applies them whatever the node is named or namespaced (the launcher renames it per simulator).
/**:
  ros__parameters:
    world: env1               # env1, env2, env3, random, random:<seed> or a world YAML path (reset can switch)
    obstacle_order: ""        # e.g. "45231" for worlds with slots; "" = the world's default order
    seed: -1                  # RNG seed of the first episode (start jitter, noise, gusts); < 0 = unseeded
    renderer: analytic        # analytic (NumPy ray caster) | pybullet (TinyRenderer)
    image_width: 64           # depth image size, px
    image_height: 64
    hfov_deg: 90.0            # horizontal field of view, deg (camera_info K follows from it)
    max_range: 20.0           # far plane, m: no-return pixels read this
    control_period: 0.25      # simulated s per step; /clock and stamps advance by it
    max_steps: 400            # steps per episode before truncation (outcome max_steps)
    mode: lockstep            # lockstep (step when the cmd_vel answering the newest observation arrives) | realtime
    command_timeout: 0.5      # realtime: hover when the newest command is older than this, s (wall clock)
    republish_timeout: 1.0    # lockstep: publish the observation again after this long without an answer, s
    auto_reset: false         # true: start the next episode right after a terminal step (flying without a trainer)
    cmd_vel_stamped: true     # false: cmd_vel is a plain geometry_msgs/Twist (lockstep then takes any Twist)
    zero_command_hovers: true # an exact zero command hovers instead of being clipped up to v_min
    start_time: -1.0          # simulated time of the first observation, s; < 0: 1 s in lockstep, wall clock in realtime
    warn_period: 5.0          # s between repeats of one warning
    camera_info_period: 1.0   # s (wall clock) between depth/camera_info messages (latched; 0 = every observation)
    # world_dirs: ["/srv/dacsac/worlds"]   # read-only: folders whose .yaml worlds a reset may load (default none)
