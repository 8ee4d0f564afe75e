"""Policies act on batched observations: hunters (B, M, obs) -> (B, M, 2), target (B, obs) -> (B, 2).

Actions are normalised to [-1, 1]^2 (see ``covert_hunt.world.scenario.actions_to_commands``).
"""

from covert_hunt.policies.base import Policy
from covert_hunt.policies.registry import (
    HUNTER_POLICIES,
    TARGET_POLICIES,
    make_hunter_policy,
    make_target_policy,
)

__all__ = ["Policy", "HUNTER_POLICIES", "TARGET_POLICIES", "make_hunter_policy", "make_target_policy"]
