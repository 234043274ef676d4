"""The training-only critic: twin Q heads over the actor's encoder, continuous and categorical."""

import numpy as np
import torch
from dacsac_policy.networks import Actor, ActorConfig
from dacsac_trainer.critic import Critic


def test_critic_twin_heads_and_discrete_mode():
    cfg = ActorConfig()
    critic = Critic(cfg)
    q1, q2 = critic(torch.rand(4, 1, 32, 32), torch.zeros(4, 2), torch.zeros(4, 2))
    assert q1.shape == (4,) and q2.shape == (4,) and not torch.equal(q1, q2)
    dcfg = ActorConfig(kind="categorical", n_actions=3)
    dcritic, dactor = Critic(dcfg), Actor(dcfg)
    feat = dcritic.encoder(torch.rand(4, 1, 32, 32), torch.zeros(4, 2))
    q1_all, _ = dcritic.q_all(feat)
    assert q1_all.shape == (4, 3)
    idx = dactor(torch.rand(4, 1, 32, 32), torch.zeros(4, 2))
    assert idx.shape == (4, 1) and set(np.unique(idx.numpy())) <= {0.0, 1.0, 2.0}
