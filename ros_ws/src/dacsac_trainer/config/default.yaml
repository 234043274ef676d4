# DAC-SAC learner defaults (dacsac_trainer.config.TrainConfig). Every key is optional; unknown keys
# are errors. [paper] = the DAC-SAC paper, [trial] = picked in an early compact-SAC prototype trial on
# the 2-core CPU, [sac] = SAC/DrQ literature default, [cpu] = chosen for speed on the 2-core CPU (docs/learner.md).
algo: sac                     # sac | td3 (baseline)
action_mode: continuous       # continuous | discrete (SAC-Discrete: forward, left, right)
seed: 0
network:
  encoder:
    input_size: 32            # px, square; env depth is area-downsampled to it [trial, cpu]
    channels: [8, 16, 16, 32] # conv1..conv4 [cpu]
    attention: true           # false = "SAC without attention" baseline [paper Fig 16]
    attention_layout: late    # late: both attention layers on 4x4 maps; early: 8x8 then 4x4 [cpu]
    attention_reduction: 8    # Q/K channels = C / 8 (SAGAN)
    feature_dim: 64           # FC after the conv trunk
    state_dim: 2              # heading state (cos, sin) appended after the FC [trial]
  hidden_dim: 128             # actor FC and Q-head width
  actor_shares_encoder: true  # actor reads the critic's encoder output, detached [trial]
  next_action_from_target_encoder: true   # a' for the TD target from target-encoder features [cpu]
sac:
  gamma: 0.99                 # [sac]
  tau: 0.01                   # Polyak rate of the Q-head targets [sac]
  encoder_tau: 0.05           # Polyak rate of the target encoder [SAC-AE]
  batch_size: 128             # [trial]
  critic_lr: 0.0003
  actor_lr: 0.0003
  alpha_lr: 0.0003
  init_alpha: 0.1
  target_entropy: null        # null = -|A| (continuous), ratio * log(n) (discrete) [sac, eq 4]
  discrete_target_entropy_ratio: 0.5
  actor_update_every: 1       # actor + alpha step every k critic steps
  grad_clip: 10.0             # max gradient norm, null = off
  n_step: 1                   # rewards summed before the TD target bootstraps (1 = one-step SAC) [paper]
td3:
  policy_noise: 0.2
  noise_clip: 0.5
  policy_delay: 2
  exploration_noise: 0.1
buffer:
  mode: dual                  # dual = DEBP [paper III.E], single = EBP ablation [paper Fig 15]
  success_fraction: 0.3       # share of each batch from the success pool [trial: 25-50 %]
  success_capacity: 500000    # transitions
  failure_capacity: 500000
  depth_dtype: uint8          # uint8 | float16
learning:
  delayed: true               # updates only when an episode ends [paper III.F]; false = every step
  update_ratio: 0.5           # updates per env step [trial]
  warmup_steps: 1000          # random actions first (data acquisition stage) [paper IV.D]
  min_buffer: 256             # transitions before the first update
  max_updates_per_episode: null
  lr_after_pass: 1.0          # learning rates x this from the first passing evaluation on (1 = unchanged)
  clone_after_pass: 0.0       # clone term on success-pool rows from the first passing evaluation on (0 = off)
  entropy_after_pass: null    # SAC temperature target (nats) from the first passing evaluation on (null = off)
augment:
  random_shift: false         # DrQ random shift, candidate for holding success [trial]
  pad: 2
eval:
  every_episodes: 50          # deterministic evaluation during training; 0 = off
  episodes: 50                # rounds per evaluation: best.pt is chosen on them
  keep_best: true             # best.pt = best evaluation, complete above cut short [trial, paper IV.I]
  target_success: 0.95        # an evaluation at or above it passes
  stop_after_passes: 0        # end training after this many passing evaluations in a row (0 = never)
  early_reject: false         # cut an evaluation short once it cannot pass (make_train_learner.yaml: true)
offline:                      # dacsac train-offline, then dacsac train --resume on its checkpoint
  bc_weight: 1.0              # clone term on the success pool's rows (TD3+BC form) [TD3+BC]
  q_weight: 2.5               # TD3+BC lambda numerator [TD3+BC]
  bc_decay_updates: 5000      # online: clone weight goes linearly to bc_final_weight over these updates
  bc_final_weight: 0.5        # online, after the decay (0 = plain SAC: dipped to 0.48, docs/offline.md)
  critic_warmup_updates: 500  # online: first updates train the critic only
env: {}                       # overrides for uav_sim EnvConfig, e.g. {max_steps: 400}
