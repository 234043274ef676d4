# Learner config of the integration tests: a small batch and a low minimum so updates start at once.
sac:
  batch_size: 8
learning:
  update_ratio: 0.5
  warmup_steps: 0
  min_buffer: 8
buffer:
  success_capacity: 2000
  failure_capacity: 2000
env:
  max_steps: 12
  image_width: 32
  image_height: 32
eval:
  every_episodes: 2           # exercise the periodic evaluation and best.pt
  episodes: 1
