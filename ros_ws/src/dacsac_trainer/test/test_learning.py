"""A short training run on the toy corridor raises the deterministic success rate."""

import numpy as np
from dacsac_trainer.config import TrainConfig
from dacsac_trainer.learner import Learner
from dacsac_trainer.rollout import evaluate_learner, run_episode
from toy_env import ToyCorridor


def test_short_training_raises_success_rate():
    cfg = TrainConfig().with_overrides(
        {
            "network": {
                "encoder": {"input_size": 16, "channels": [4, 8, 8, 8], "feature_dim": 32},
                "hidden_dim": 64,
            },
            "sac": {"batch_size": 64, "init_alpha": 0.05},
            "buffer": {"success_capacity": 20000, "failure_capacity": 20000, "success_fraction": 0.3},
            "learning": {"warmup_steps": 300, "min_buffer": 128, "update_ratio": 1.0},
            "seed": 3,
        }
    )
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg)
    before = evaluate_learner(learner, env, 30, seed=5000)["success_rate"]
    for ep in range(150):
        res = run_episode(env, lambda o: learner.act(o), seed=ep)
        learner.observe_episode(res.transitions, res.success)
    after = evaluate_learner(learner, env, 30, seed=5000)["success_rate"]
    assert learner.version > 0 and learner.total_updates > 500
    assert after >= 0.8, (before, after)
    assert after > before + 0.2, (before, after)
    assert np.isfinite(learner.agent.alpha)
