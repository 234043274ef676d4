"""dacsac_policy: the DAC-SAC networks (self-attention CNN actor and critic), depth-image
preprocessing, safe weight transport and the inference wrapper used by the ROS 2 policy node.

Nothing here depends on the simulator or on training code, so a drone needs only this package."""
