"""Ecosystem adapters over the batched world: PettingZoo (hunters) and Gymnasium (target)."""

import gymnasium

from covert_hunt.env import covert_hunt_v0
from covert_hunt.env.target_env import CovertHuntTargetEnv

if "CovertHuntTarget-v0" not in gymnasium.registry:
    gymnasium.register("CovertHuntTarget-v0", entry_point="covert_hunt.env.target_env:CovertHuntTargetEnv")

__all__ = ["covert_hunt_v0", "CovertHuntTargetEnv"]
