"""Scripted escape policy of the target: flee what it knows, cruise when it knows nothing."""

from __future__ import annotations

import numpy as np

from covert_hunt.policies.base import Policy, avoidance, velocity_to_action
from covert_hunt.policies.decode import decode_target
from covert_hunt.world.scenario import target_top_speed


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
        return velocity_to_action(unit * speed[:, None], target_top_speed(self.cfg))


class GapSeekingEvader(Policy):
    """Flee along the bisector of the widest angular gap between the hunters it knows, pushed off
    walls and obstacles within ``reach`` metres and pulled towards the arena centre with weight
    ``centre`` (away from the corners, where the walls close the ring), always at full speed:
    the best escape docs/evader.md found (it escapes greedy hunters when it is faster than them).
    Knowing no hunter, it keeps its heading."""

    name = "gap-seeker"

    def __init__(self, cfg, centre: float = 3.0, reach: float = 120.0, wall_weight: float = 2.0):
        super().__init__(cfg)
        self.centre, self.reach, self.wall_weight = centre, reach, wall_weight

    def act(self, obs: np.ndarray) -> np.ndarray:
        w = self.cfg.world
        view = decode_target(obs, self.target_layout, w.arena_size)
        rel = view.hunters - view.position[:, None]
        heading = view.heading.copy()
        count = view.known.sum(axis=1)
        # the known hunters' bearings sorted, the unknown ones (4 pi, past any bearing) after them;
        # gap j runs from bearing j to the next known one, the last known one's gap wraps to the first
        bearings = np.sort(np.where(view.known, np.arctan2(rel[..., 1], rel[..., 0]), 4 * np.pi), axis=1)
        j = np.arange(bearings.shape[1])
        nxt = np.where(j + 1 < count[:, None], np.roll(bearings, -1, axis=1), bearings[:, :1] + 2 * np.pi)
        gaps = np.where(j < count[:, None], nxt - bearings, -np.inf)
        i = np.argmax(gaps, axis=1)[:, None]
        aim = (np.take_along_axis(bearings, i, 1) + np.take_along_axis(gaps, i, 1) / 2)[:, 0]
        many = count >= 2
        heading[many] = np.stack([np.cos(aim[many]), np.sin(aim[many])], -1)
        one = count == 1
        heading[one] = -rel[one][view.known[one]]
        heading /= np.maximum(np.linalg.norm(heading, axis=-1, keepdims=True), 1e-9)
        centre = (w.arena_size / 2 - view.position) / w.arena_size
        push = avoidance(view.position[:, None], view.obstacles, w.arena_size, self.reach)[:, 0]
        desired = heading + self.wall_weight * push + self.centre * centre
        unit = desired / np.maximum(np.linalg.norm(desired, axis=-1, keepdims=True), 1e-9)
        top = target_top_speed(self.cfg)
        return velocity_to_action(unit * top, top)


class StationaryTarget(Policy):
    """A target that holds still (for tests and debugging)."""

    name = "stationary"

    def act(self, obs: np.ndarray) -> np.ndarray:
        out = np.zeros((obs.shape[0], 2))
        out[:, 1] = -1.0
        return out
