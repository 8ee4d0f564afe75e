"""Ecosystem adapters over the batched world: PettingZoo (hunters) and Gymnasium (target),
single-episode and batched (:mod:`covert_hunt.env.vector`; SB3 views in :mod:`covert_hunt.env.sb3`)."""

import gymnasium

from covert_hunt.env import covert_hunt_v0
from covert_hunt.env.target_env import CovertHuntTargetEnv

if "CovertHuntTarget-v0" not in gymnasium.registry:
    gymnasium.register("CovertHuntTarget-v0", entry_point="covert_hunt.env.target_env:CovertHuntTargetEnv",
                       vector_entry_point="covert_hunt.env.vector:TargetVectorEnv")

__all__ = ["covert_hunt_v0", "CovertHuntTargetEnv"]
