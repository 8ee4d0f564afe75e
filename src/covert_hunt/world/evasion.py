"""The alert-gated target (``config.EvasionConfig``, docs/model.md, "The alert-gated target").

With ``evasion.gate=alarm`` the world, not the target's policy, decides how fast the target can
go: while it has not yet detected a transmission it is an unaware vehicle on patrol, held to
``patrol_speed``; its detector's first detection raises an alarm that lasts the episode, after
which it can sprint at ``sprint_speed`` for ``sprint_budget`` seconds and then keep up
``world.target_max_speed``, what it can sustain. Whatever the target's policy commands, the
integrator caps its speed there, so no policy can flee faster than its alarm allows.
"""

from __future__ import annotations

import numpy as np

from covert_hunt.config import EnvConfig


class SpeedGate:
    """The target's speed limit in each of B episodes, from its alarm and its sprint left."""

    def __init__(self, cfg: EnvConfig, batch_size: int):
        self.cfg = cfg
        self.alarmed = np.zeros(batch_size, dtype=bool)
        """(B,) whether the target has detected a transmission this episode"""
        self.sprint_left = np.full(batch_size, cfg.evasion.sprint_budget)
        """(B,) seconds of sprint it has left"""

    def reset(self, b: int) -> None:
        self.alarmed[b] = False
        self.sprint_left[b] = self.cfg.evasion.sprint_budget

    def limits(self) -> np.ndarray:
        """(B,) the target's speed limit for the coming decision [m/s]."""
        e, sustained = self.cfg.evasion, self.cfg.world.target_max_speed
        return np.where(~self.alarmed, e.patrol_speed, np.where(self.sprint_left > 0, e.sprint_speed, sustained))

    def update(self, detected: np.ndarray, active: np.ndarray) -> None:
        """After a decision: an alarmed target has used that decision of its sprint; a detection
        (B,) raises the alarm for the next one."""
        self.sprint_left -= np.where(self.alarmed & active, self.cfg.world.decision_period, 0.0)
        self.alarmed |= detected & active
