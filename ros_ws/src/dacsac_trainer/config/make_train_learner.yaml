# Learner config of `make train` (make_train.yaml): config/default.yaml with 3-step TD targets, plus an
# evaluation schedule that ends training once the result is good enough to hold on fresh rounds.
#
# sac.n_step 3: the target sums three rewards before it bootstraps, so the arrival bonus reaches the
# start of a 100-step flight in a third of the updates. Over five seeds it took make train from
# 3 of 5 seeds >= 0.95 in 6.6-8.8 min to 5 of 5 in 3.7-6.2 min (docs/ros.md, make train over seeds).
# The paper's one-step SAC stays the default of default.yaml (dacsac train).
#
# Every 10 episodes, 100 deterministic Env1 rounds of the exported actor, cut short as soon as more
# than 3 fail (so a poor policy costs a few rounds); the first evaluation with >= 97 % ends the run and
# is best.pt. Training on after a pass did not hold it, and a pass at 95 % over 50 rounds flew 0.90 on
# fresh rounds once (docs/ros.md, make train), hence the stricter bar; the launcher then flies best.pt
# on 100 fresh rounds.
#
# env.v_min 0.75: forward speed 0.75-2 m/s instead of default.yaml's 0.5-2. At 0.5 m/s a 400-step flight
# (0.25 s each) covers 50 m, less than the way to the safety zone, and the per-step reward pays a drone
# that creeps: two of five seeds timed out in half their flights and ran into the budget (0.00 and 0.87).
# With 0.75 the same five seeds all passed (0.96-1.00, 3.5-9.0 min; docs/ros.md, make train over seeds).
extends: default.yaml
env:
  v_min: 0.75
  discrete_actions: [[1.0, 0.0], [1.0, 0.6], [1.0, -0.6]]
sac:
  n_step: 3
  discrete_target_entropy_ratio: 0.1
eval:
  every_episodes: 10
  episodes: 100
  target_success: 0.97
  early_reject: true
  stop_after_passes: 1
#
# Discrete and classified modes only (`--action-mode discrete`; continuous ignores both keys):
# env.discrete_actions: forward, left and right all at 1.0 m/s, the turns at 0.6 rad/s (34 deg/s, 8.6
# degrees per 0.25 s step). The default table's forward is v_max (2 m/s) and its turns the mid speed,
# and SAC-Discrete then flew Env1 by zig-zagging left and right (forward was greedy in 0.3 % of steps:
# docs/learner.md). With every entry at 1.0 m/s and the turns at the full 60 deg/s the evaluations
# plateaued at 0.82-0.96 and 1 of 5 seeds passed over ROS: a 15-degree heading step is too coarse for
# Env1's 1 m gaps. At 0.6 rad/s all five seeds passed over ROS (docs/ros.md, discrete actions;
# docs/learner.md, an averaged flight actor and a gentler turn). sac.discrete_target_entropy_ratio 0.1
# (0.11 nats): at the default 0.5 (0.55 nats) 16-24 % of every training flight's steps are a
# non-greedy action (docs/results/issue21_discrete_arms.json).
