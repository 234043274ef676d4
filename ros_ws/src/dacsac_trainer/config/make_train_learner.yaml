# Learner config of `make train` (make_train.yaml): config/default.yaml, plus an evaluation schedule that
# ends training once the result is good enough to hold on fresh rounds. Every 10 episodes, 100
# deterministic Env1 rounds of the exported actor, cut short as soon as more than 3 fail (so a poor
# policy costs a few rounds); the first evaluation with >= 97 % ends the run and is best.pt. Training on
# after a pass did not hold it, and a pass at 95 % over 50 rounds flew 0.90 on fresh rounds once
# (docs/ros.md, make train), hence the stricter bar; the launcher then flies best.pt on 100 fresh rounds.
extends: default.yaml
eval:
  every_episodes: 10
  episodes: 100
  target_success: 0.97
  early_reject: true
  stop_after_passes: 1
