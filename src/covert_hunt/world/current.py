"""Slowly varying, spatially uniform ocean current (Fossen's Handbook ch. 8, 10).

Speed is a first-order Gauss-Markov process around its mean (exact discretisation over one
decision period), clipped to [0, current_max]; direction is a Gaussian random walk.
"""

from __future__ import annotations

import numpy as np

from covert_hunt.config import WorldConfig


def initial_current(rng: np.random.Generator, cfg: WorldConfig) -> np.ndarray:
    """(speed, direction) at the start of an episode, speed drawn from the stationary law."""
    speed = np.clip(cfg.current_mean + cfg.current_sigma * rng.standard_normal(), 0.0, cfg.current_max)
    return np.array([speed, rng.uniform(-np.pi, np.pi)])


def step_current(state: np.ndarray, noise: np.ndarray, cfg: WorldConfig) -> np.ndarray:
    """Advance (speed, direction) by one decision period given two standard normals."""
    phi = np.exp(-cfg.decision_period / cfg.current_time_constant)
    speed = cfg.current_mean + phi * (state[0] - cfg.current_mean) \
        + cfg.current_sigma * np.sqrt(1.0 - phi**2) * noise[0]
    turn = np.radians(cfg.current_turn_deg_per_min) * np.sqrt(cfg.decision_period / 60.0)
    return np.array([np.clip(speed, 0.0, cfg.current_max), state[1] + turn * noise[1]])


def current_velocity(state: np.ndarray) -> np.ndarray:
    """(..., 2) water velocity from (..., 2) (speed, direction)."""
    return np.stack([state[..., 0] * np.cos(state[..., 1]), state[..., 0] * np.sin(state[..., 1])], -1)
