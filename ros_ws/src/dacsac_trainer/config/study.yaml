# Learner config the `dacsac study` arms switch from (docs/results.md, the paper's comparisons):
# make train's learner (default.yaml with 3-step TD targets), with no evaluation during training, so
# every arm gets the same episode budget and nothing else; the study flies each run's last.pt.
extends: default.yaml
sac:
  n_step: 3
eval:
  every_episodes: 0
