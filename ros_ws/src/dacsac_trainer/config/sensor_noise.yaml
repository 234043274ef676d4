# DAC-SAC trained for a real depth camera: default.yaml plus simulated sensor noise (uav_sim DepthNoise).
# 3 % relative Gaussian noise, 5 % salt dropout and about 5 % of each image in clustered holes (the
# blobs stereo cameras leave on textureless surfaces); invalid pixels read 0 (REP 118 "no return")
# and the learner reads them with the `fill` rule (dacsac_policy.preprocess), as policy_node does.
#   dacsac train --world env1,env2 --order 12345 --episodes 800 --config <this file>
env:
  depth_noise:
    std_rel: 0.03
    dropout: 0.05
    holes: 0.05
