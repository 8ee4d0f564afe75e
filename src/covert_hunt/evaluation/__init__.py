"""Batched rollouts and the metrics every policy is scored by."""

from covert_hunt.evaluation.rollout import Rollout, rollout, summarise

__all__ = ["Rollout", "rollout", "summarise"]
