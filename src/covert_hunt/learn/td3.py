"""Independent TD3 per hunter with decentralised twin critics Q_i(o_i, a_i): the base of MACQL,
OMAR and TD3+BC.

As in OMAR's code (Pan et al. 2022, repo ling-pan/OMAR) every hunter has its own twin critics on
its own observation and action, and the actor is shared or per hunter (``share_actor``):

* critic: twin Q_i, target networks (Polyak ``tau``), the clipped double-Q target with
  target-policy smoothing (Fujimoto et al. 2018), done = termination only (a truncation at the
  horizon bootstraps); a subclass adds a term to it (:meth:`TD3Learner.critic_loss`, MACQL's CQL);
* actor: delayed (``policy_delay``), ``-Q1(o, pi(o)) + 1e-3 ||pi(o)||^2``; a subclass replaces
  :meth:`TD3Learner.actor_loss` (OMAR's rectification, TD3+BC's imitation term).

Rewards are the dataset's shared hunter reward times ``reward_scale``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch

from covert_hunt.learn.common import adam
from covert_hunt.learn.configs import check_ranges
from covert_hunt.learn.mlp import (
    BaseConfig,
    Batch,
    HeadingActor,
    ObsNorm,
    TwinCritic,
    action_from_features,
    make_actor,
    optimise,
    per_agent_mean,
    soft_update,
)


@dataclass
class CriticConfig(BaseConfig):
    """The fields of every learner with per-hunter critics (MACQL, OMAR, TD3+BC, IQL): discount,
    target networks and reward (OMAR's MPE values by default)."""

    gamma: float = 0.95
    """discount (OMAR MPE)"""
    tau: float = 0.01
    """Polyak rate of the target networks (OMAR MPE)"""
    reward_scale: float = 0.01
    """rewards are multiplied by this: ours are in [-24, 724] per step (1e-2 brings them to MPE
    tag's scale, about +10 per catch, so Q stays O(100) at gamma 0.95)"""
    covert_weight: float = 0.0
    """beyond the paper: add covert_weight x (+1 covert step, -1 not) to the dataset's reward,
    whose own covert term (eq. 18, +-nu = +-10) is ~1 % of the formation bonus (eq. 16, up to
    720), too small for a Q-function to tell covert actions apart; 0 keeps eq. 19's reward"""

    def __post_init__(self):
        super().__post_init__()
        check_ranges(self, {"gamma": (0.0, 1.0), "tau": (0.0, 1.0), "reward_scale": (0.0, None),
                            "covert_weight": (0.0, None)})


@dataclass
class TD3Config(CriticConfig):
    """The TD3 fields every independent-TD3 learner has (TD3's values)."""

    target_noise: float = 0.2
    """std of the target-policy smoothing noise (TD3; OMAR's code uses none: 0)"""
    noise_clip: float = 0.5
    """the smoothing noise is clipped to +-this (TD3)"""
    policy_delay: int = 2
    """critic updates per actor and target update (TD3; OMAR's code: 1)"""

    def __post_init__(self):
        super().__post_init__()
        check_ranges(self, {"target_noise": (0.0, None), "noise_clip": (0.0, None), "policy_delay": (1, None)})


class TD3Learner:
    """Independent TD3 for M hunters, all hunters' networks stacked (one call each)."""

    linear_speed = False
    """the actor's speed is tanh-bounded: a maximised Q would otherwise push it past the bound"""

    def __init__(self, cfg: TD3Config, num_agents: int, obs_dim: int, act_dim: int, obs_mean, obs_std):
        self.cfg, self.M, self.act_dim = cfg, num_agents, act_dim
        self.norm = ObsNorm(obs_mean, obs_std)
        self.actor = make_actor(cfg, num_agents, obs_dim, act_dim, linear_speed=self.linear_speed)
        self.critic = TwinCritic(num_agents, obs_dim, act_dim, cfg.hidden_dim, cfg.hidden_layers,
                                 heading=cfg.heading_features)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = adam(self.actor.parameters(), cfg.learning_rate)
        self.critic_opt = adam(self.critic.parameters(), cfg.learning_rate)
        self.modules = {"norm": self.norm, "actor": self.actor, "critic": self.critic,
                        "actor_target": self.actor_target, "critic_target": self.critic_target,
                        "actor_opt": self.actor_opt, "critic_opt": self.critic_opt}

    def update(self, b: Batch, step: int) -> dict:
        o, o2 = self.norm(b.obs), self.norm(b.next_obs)
        scalars = self.critic_update(o, b.act, b.rew, o2, b.done)
        if (step + 1) % self.cfg.policy_delay == 0:
            scalars.update(self.actor_update(o, b.act))
            soft_update(self.critic_target, self.critic, self.cfg.tau)
            soft_update(self.actor_target, self.actor, self.cfg.tau)
        return scalars

    # --- critic

    def td_loss(self, o, act, rew, o2, done) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Both twins' squared error to the clipped double-Q target (summed over hunters), and Q1, Q2
        at the data's actions; inputs normalised."""
        cfg = self.cfg
        with torch.no_grad():
            a2 = self.actor_target(o2)
            noise = (torch.randn_like(a2) * cfg.target_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
            q1t, q2t = self.critic_target(o2, (a2 + noise).clamp(-1.0, 1.0))
            y = cfg.reward_scale * rew + cfg.gamma * (1.0 - done[:, None]) * torch.min(q1t, q2t)
        q1, q2 = self.critic(o, act)
        return per_agent_mean((q1 - y) ** 2 + (q2 - y) ** 2), q1, q2

    def critic_loss(self, o, act, rew, o2, done) -> tuple[torch.Tensor, dict]:
        """TD3's: the clipped double-Q TD error of both twins."""
        td, q1, _ = self.td_loss(o, act, rew, o2, done)
        return td, {"train/critic_loss": td.item() / self.M, "train/q_data": q1.mean().item()}

    def critic_update(self, o, act, rew, o2, done) -> dict:
        loss, scalars = self.critic_loss(o, act, rew, o2, done)
        optimise(self.critic_opt, loss, self.critic, self.M, self.cfg.grad_clip)
        return scalars

    # --- actor

    def actor_loss(self, o, act, pi, q_pi, raw) -> tuple[torch.Tensor, dict]:
        """TD3's: -Q1(o, pi(o)) (+ the shared action penalty in :meth:`actor_update`). ``raw``: the
        actor's action features (:meth:`HeadingActor.circular`) that ``pi`` was read from, or None
        without heading features: what an imitation term regresses."""
        loss = per_agent_mean(-q_pi)
        return loss, {"train/actor_loss": loss.item() / self.M}

    def actor_q(self, o, pi, raw) -> torch.Tensor:
        """Q1 at the actor's action, the term its loss maximises (TD3+BC may read ``raw`` instead)."""
        return self.critic.q1(o, pi)

    def actor_update(self, o, act) -> dict:
        self.critic.requires_grad_(False)   # the actor's loss differentiates Q in a only
        if isinstance(self.actor, HeadingActor):
            raw = self.actor.circular(o)
            pi = action_from_features(raw)
        else:
            raw, pi = None, self.actor(o)
        loss, scalars = self.actor_loss(o, act, pi, self.actor_q(o, pi, raw), raw)
        loss = loss + 1e-3 * per_agent_mean((pi ** 2).mean(-1))
        optimise(self.actor_opt, loss, self.actor, self.M, self.cfg.grad_clip)
        self.critic.requires_grad_(True)
        return scalars
