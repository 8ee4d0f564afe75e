"""Degraded behaviour policies: the sources of the medium, mixed and random dataset tiers."""

from __future__ import annotations

import numpy as np

from covert_hunt.policies.base import Policy
from covert_hunt.policies.scripted_hunters import CovertEncirclement, GreedyPursuit


class NoisyActions(Policy):
    """Gaussian noise of std ``sigma`` on another policy's normalised actions, then clipped."""

    def __init__(self, cfg, base: Policy, sigma: float, seed: int = 0, name: str | None = None):
        super().__init__(cfg)
        self.base, self.sigma = base, sigma
        self.rng = np.random.default_rng(seed)
        self.name = name or f"noisy-{base.name}"

    @property
    def plans_covertly(self) -> bool:
        """The base policy's: noise on its actions does not change what it aims at."""
        return self.base.plans_covertly

    def reset(self, batch_size, mask=None):
        self.base.reset(batch_size, mask)

    def act(self, obs):
        a = self.base.act(obs)
        return np.clip(a + self.sigma * self.rng.standard_normal(a.shape), -1.0, 1.0)


class LateFormation(Policy):
    """Greedy pursuit for the first ``delay`` decisions, covert encirclement after: the role
    assignment reaches the formation late, so it spends its start in the open."""

    name = "late-covert"
    plans_covertly = True  # the covert controller, once it takes over

    def __init__(self, cfg, delay: int = 60):
        super().__init__(cfg)
        self.delay = delay
        self.greedy, self.covert = GreedyPursuit(cfg), CovertEncirclement(cfg)

    def reset(self, batch_size, mask=None):
        self.greedy.reset(batch_size, mask)
        self.covert.reset(batch_size, mask)

    def act(self, obs):
        w = self.cfg.world
        step = np.rint(self.hunter_layout.take(obs[:, 0], "time")[:, 0] * w.max_steps)
        late = (step >= self.delay)[:, None, None]
        return np.where(late, self.covert.act(obs), self.greedy.act(obs))


def noisy_covert(cfg, sigma: float = 0.3, seed: int = 0):
    return NoisyActions(cfg, CovertEncirclement(cfg), sigma, seed, name="noisy-covert")


def noisy_greedy(cfg, sigma: float = 0.3, seed: int = 0):
    return NoisyActions(cfg, GreedyPursuit(cfg), sigma, seed, name="noisy-greedy")


def wrong_roles(cfg):
    """Covert encirclement that believes hunter 1 carries the jammer (roles 0 and 1 swapped)."""
    M = cfg.world.num_hunters
    roles = np.arange(M)
    roles[[0, 1]] = roles[[1, 0]]
    policy = CovertEncirclement(cfg, roles=roles)
    policy.name = "wrong-roles"
    return policy
