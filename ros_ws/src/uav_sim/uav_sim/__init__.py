"""uav_sim: corridor worlds, a kinematic drone with PyBullet scene, depth cameras, the DAC-SAC task and
a Gymnasium environment (``uav_sim/Corridor-v0``). Importing this package registers the environment and
imports neither pybullet nor torch; the heavy modules load on first use."""

from gymnasium.envs.registration import register, registry

ENV_ID = "uav_sim/Corridor-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="uav_sim.env:CorridorEnv",
        vector_entry_point="uav_sim.vector_env:CorridorVectorEnv",
        disable_env_checker=True,
    )

__all__ = ["ENV_ID"]
