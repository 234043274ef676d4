"""dacsac_trainer: the DAC-SAC learner (SAC with automatic temperature, dual experience buffer pool,
delayed learning, TD3 and ablation baselines as config switches), the training, evaluation and
benchmark commands behind ``dacsac``, and the ROS 2 trainer node and multi-process launcher."""
