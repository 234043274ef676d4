# Learner config of `make train` (make_train.yaml): config/default.yaml, plus an evaluation schedule that
# ends training once the result holds. Every 10 episodes, 50 deterministic Env1 rounds (cut short as soon
# as more than 2 fail, so a poor policy costs a few rounds); the first passing evaluation (>= 95 %) ends
# the run and is best.pt. Training on after a pass did not hold it (docs/ros.md, make train), so the
# run keeps the weights that passed; the launcher then flies best.pt on 100 fresh rounds.
extends: default.yaml
eval:
  every_episodes: 10
  episodes: 50
  target_success: 0.95
  early_reject: true
  stop_after_passes: 1
