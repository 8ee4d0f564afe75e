"""World (vehicles, obstacles, current, channel) and scenario (rules, observations, rewards)."""

from covert_hunt.world.core import HuntWorld, StepInfo

__all__ = ["HuntWorld", "StepInfo"]
