"""Scripted escape policy of the target: flee what it knows, cruise when it knows nothing."""

from __future__ import annotations

import numpy as np

from covert_hunt.policies.base import Policy, avoidance, velocity_to_action
from covert_hunt.policies.decode import decode_target


class ScriptedEvader(Policy):
    """Potential-field evader.

    When it knows some hunters (passive sonar range, or positions revealed by detecting their
    transmissions) it flees at V_2 along the sum of unit vectors away from them, weighted by
    1/distance; walls and obstacles push it back within ``reach`` metres, so cornered it slides
    along the wall. Knowing nothing, it cruises at ``cruise`` * V_2 on its current heading and
    turns away from walls and obstacles.
    """

    name = "scripted"

    def __init__(self, cfg, reach: float = 120.0, cruise: float = 0.5, wall_weight: float = 2.0):
        super().__init__(cfg)
        self.reach, self.cruise, self.wall_weight = reach, cruise, wall_weight

    def act(self, obs: np.ndarray) -> np.ndarray:
        w = self.cfg.world
        view = decode_target(obs, self.target_layout, w.arena_size)
        rel = view.position[:, None] - view.hunters
        dist = np.maximum(np.linalg.norm(rel, axis=-1, keepdims=True), 1.0)
        flee = (view.known[..., None] * rel / dist**2 * 100.0).sum(axis=1)
        threatened = view.known.any(axis=1)
        norm = np.linalg.norm(flee, axis=-1, keepdims=True)
        direction = np.where(threatened[:, None], flee / np.maximum(norm, 1e-9), view.heading)
        push = avoidance(view.position[:, None], view.obstacles, w.arena_size, self.reach)[:, 0]
        desired = direction + self.wall_weight * push
        speed = np.where(threatened, w.target_max_speed, self.cruise * w.target_max_speed)
        unit = desired / np.maximum(np.linalg.norm(desired, axis=-1, keepdims=True), 1e-9)
        return velocity_to_action(unit * speed[:, None], w.target_max_speed)


class StationaryTarget(Policy):
    """A target that holds still (for tests and debugging)."""

    name = "stationary"

    def act(self, obs: np.ndarray) -> np.ndarray:
        out = np.zeros((obs.shape[0], 2))
        out[:, 1] = -1.0
        return out
