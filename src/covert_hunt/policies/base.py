"""The one interface every controller, planner and learned policy implements."""

from __future__ import annotations

import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.world import scenario


class Policy:
    """Maps a batch of observations to a batch of normalised actions.

    Stateful policies (velocity estimators, planners that keep a plan) clear their memory for
    the episodes in ``mask`` on :meth:`reset`; evaluation calls it whenever episodes restart.
    """

    name = "policy"
    #: whether the policy computes its actions against the covert bound (eq. 10-11) itself, as the
    #: scripted covert controllers and the D-guided planners do; the covert guard widens its worst
    #: case for a policy that does not (``policies/guard.py``, ``KALMAN_SIGMAS_UNPLANNED``)
    plans_covertly = False

    def __init__(self, cfg: EnvConfig):
        self.cfg = cfg
        w = cfg.world
        self.hunter_layout = scenario.hunter_layout(w.num_hunters, w.num_obstacles)
        self.target_layout = scenario.target_layout(w.num_hunters, w.num_obstacles)

    def reset(self, batch_size: int, mask: np.ndarray | None = None) -> None:
        """Forget per-episode memory for the episodes in ``mask`` (all when None)."""

    def finish(self, ended: np.ndarray) -> None:
        """The episodes in ``ended`` (B,) are over: the world ignores their actions until they are
        reset, so a costly policy may stop computing them (an evaluation's batch runs until its
        longest episode ends: half a planner's plans were for episodes already over)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def velocity_to_action(vel: np.ndarray, vmax: float) -> np.ndarray:
    """A desired through-water velocity (..., 2) [m/s] to a normalised action, speed capped."""
    speed = np.minimum(np.linalg.norm(vel, axis=-1), vmax)
    return scenario.commands_to_actions(np.arctan2(vel[..., 1], vel[..., 0]), speed, vmax)


def cap_norm(vec: np.ndarray, limit: float) -> np.ndarray:
    """Scale vectors (..., 2) down to at most ``limit`` in norm."""
    norm = np.linalg.norm(vec, axis=-1, keepdims=True)
    return vec * np.minimum(1.0, limit / np.maximum(norm, 1e-12))


def avoidance(pos: np.ndarray, obstacles: np.ndarray, arena_size: float, reach: float) -> np.ndarray:
    """Repulsive velocity (..., 2) away from obstacles and walls within ``reach`` metres.

    ``pos`` (B, n, 2) metres, ``obstacles`` (B, K, 3). Strength grows linearly from 0 at
    ``reach`` to 1 at contact, so it only bends paths that would touch something.
    """
    push = np.zeros_like(pos)
    if obstacles.shape[1]:
        rel = pos[:, :, None, :] - obstacles[:, None, :, :2]
        dist = np.linalg.norm(rel, axis=-1)
        clearance = dist - obstacles[:, None, :, 2]
        strength = np.clip(1.0 - clearance / reach, 0.0, 1.0) * (obstacles[:, None, :, 2] > 0)
        push += (strength[..., None] * rel / np.maximum(dist, 1e-9)[..., None]).sum(axis=2)
    for axis in range(2):
        push[..., axis] += np.clip(1.0 - pos[..., axis] / reach, 0.0, 1.0)
        push[..., axis] -= np.clip(1.0 - (arena_size - pos[..., axis]) / reach, 0.0, 1.0)
    return push


SMOOTHING = 0.3
"""weight of a new measurement in :func:`target_velocity_step` (0.7 stays with the estimate)"""


def target_velocity_step(vel: np.ndarray, prev: np.ndarray, target: np.ndarray, sensed: np.ndarray,
                         decision_period: float, smoothing: float = SMOOTHING) -> tuple[np.ndarray, np.ndarray]:
    """One decision of the hunters' estimate of the target's velocity [m/s].

    An exponential filter of the target's displacement between two decisions at which it was
    sensed: vel <- 0.7 vel + 0.3 (x_t - x_{t-1}) / T_d; it holds while the target is unsensed.
    ``vel``, ``prev`` (last sensed position [m], NaN when none), ``target`` [m]: (..., 2);
    ``sensed`` (...,); ``smoothing`` the weight of the new measurement (0.3 above).
    Returns the new (vel, prev). The scripted hunters act on it and the
    learners' features (:mod:`covert_hunt.learn.features`) read it, so both see the same estimate.
    """
    fresh = sensed & np.isfinite(prev[..., 0])
    raw = (target - np.nan_to_num(prev)) / decision_period
    vel = np.where(fresh[..., None], (1.0 - smoothing) * vel + smoothing * raw, vel)
    prev = np.where(sensed[..., None], target, np.nan)
    return vel, prev
