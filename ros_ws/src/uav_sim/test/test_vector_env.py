"""The vector env flies exactly like single envs seeded seed + i, including autoreset."""

import numpy as np
import pytest
from uav_sim.depth import DepthNoise
from uav_sim.env import CorridorEnv, EnvConfig
from uav_sim.vector_env import CorridorVectorEnv


@pytest.mark.parametrize("config", [EnvConfig(), EnvConfig(depth_noise=DepthNoise(std_m=0.02, dropout=0.02))])
def test_vector_env_equals_single_envs(config):
    n, steps = 3, 60
    rng = np.random.default_rng(0)
    actions = rng.uniform([0.5, -1.0], [2.0, 1.0], size=(steps, n, 2))
    venv = CorridorVectorEnv(n, "env1", seed=10, config=config)
    singles = [CorridorEnv("env1", seed=10 + i, config=config) for i in range(n)]
    vobs, _ = venv.reset()
    sobs = [e.reset()[0] for e in singles]
    for i in range(n):
        np.testing.assert_allclose(vobs["depth"][i], sobs[i]["depth"], atol=1e-5)
    ended = 0
    for t in range(steps):
        vobs, vr, vterm, vtrunc, vinfo = venv.step(actions[t])
        for i, env in enumerate(singles):
            o, r, term, trunc, info = env.step(actions[t, i])
            assert (term, trunc) == (vterm[i], vtrunc[i])
            assert r == pytest.approx(vr[i], abs=1e-9)
            if term or trunc:
                ended += 1
                assert vinfo["_final_obs"][i]
                np.testing.assert_allclose(vinfo["final_obs"][i]["depth"], o["depth"], atol=1e-5)
                assert vinfo["final_info"]["outcome"][i] == info["outcome"]
                o, info = env.reset()
            np.testing.assert_allclose(vobs["depth"][i], o["depth"], atol=1e-5)
            np.testing.assert_allclose(vobs["state"][i], o["state"], atol=1e-6)
            np.testing.assert_allclose(vinfo["position"][i], info["position"], atol=1e-9)
            assert vinfo["outcome"][i] == info["outcome"]
    assert ended > 0  # the comparison covered autoreset
    venv.close()


def test_vector_spaces_and_discrete():
    venv = CorridorVectorEnv(
        4, "env2", obstacle_order="23145", seed=0, config=EnvConfig(action_mode="discrete")
    )
    obs, info = venv.reset()
    assert obs["depth"].shape == (4, 1, 64, 64) and obs["state"].shape == (4, 2)
    assert venv.observation_space["depth"].shape == (4, 1, 64, 64)
    obs, r, _, _, info = venv.step(np.array([0, 1, 2, 0]))
    assert r.shape == (4,) and info["position"].shape == (4, 3)
    assert venv.world.obstacle_order == "23145"


def test_make_vec_uses_the_batched_env():
    import gymnasium as gym
    import uav_sim

    venv = gym.make_vec(
        uav_sim.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", world="env3", seed=0
    )
    assert isinstance(venv, CorridorVectorEnv)
    obs, _ = venv.reset()
    assert obs["depth"].shape == (2, 1, 64, 64)
