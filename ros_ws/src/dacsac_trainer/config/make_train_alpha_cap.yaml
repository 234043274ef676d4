# make train's learner (make_train_learner.yaml) with a ceiling on SAC's temperature: alpha never rises
# above its start, 0.1 (sac.max_alpha). Measured for discrete actions (issue 21):
#   dacsac ros-train-seeds --seeds 0,1,2,3,4 --out runs/alpha-cap -- --action-mode discrete \
#       --train-config ros_ws/src/dacsac_trainer/config/make_train_alpha_cap.yaml
# (docs/ros.md, discrete actions; docs/learner.md, the temperature ceiling).
extends: make_train_learner.yaml
sac:
  discrete_target_entropy_ratio: 0.1
  max_alpha: 0.1
