"""Observation and action spaces of the envs (single-episode and batched)."""

from __future__ import annotations

import gymnasium
import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.world.scenario import ObsLayout


def action_box() -> gymnasium.spaces.Box:
    """Every agent's action (a_0, a_1) in [-1, 1]^2: heading theta = pi a_0, speed V_max (a_1 + 1)/2
    (eq. 15). A new instance each call: a space carries its own sampling generator."""
    return gymnasium.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)


def observation_box(layout: ObsLayout, speed_bound: float) -> gymnasium.spaces.Box:
    """Bounds of an observation: [-1, 1] everywhere except velocities (over-ground, so a
    following current can push them past the through-water limit)."""
    low = -np.ones(layout.dim, dtype=np.float32)
    low[layout["velocity"]] = -speed_bound
    return gymnasium.spaces.Box(low, -low, dtype=np.float32)


def speed_bound(cfg: EnvConfig, vmax: float) -> float:
    """Largest |velocity| / V_max an observation can hold, with room for autopilot overshoot."""
    return 1.1 + (cfg.world.current_max / vmax if cfg.world.current else 0.0)
