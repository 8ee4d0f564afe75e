"""IQL, implicit Q-learning (Kostrikov, Nair & Levine 2022), multi-agent as MACQL is: per hunter,
decentralised twin critics Q_i(o_i, a_i) and a value V_i(o_i), a parameter-shared actor, the same
features.

IQL never evaluates an action outside the data, so it needs no conservative term:

* value: expectile regression of V(o) on the target critics' min_k Q_k(o, a_data),
  ``|expectile - 1(u < 0)| u^2`` with u = Q - V (eq. 5): V approaches the best in-data action's
  value as ``expectile`` -> 1;
* critics: (r + gamma (1 - done) V(o') - Q_k(o, a))^2 (eq. 6; done = termination only), targets by
  Polyak ``tau``;
* actor: advantage-weighted regression onto the data's actions (eq. 7), weights
  exp(beta (min_k Q_k^target(o, a) - V(o))) clipped at ``max_weight`` (the authors' code: 100); the
  deterministic actor's regression is on the action features (cos theta, sin theta, a_1), as BC's.

Rewards are the dataset's shared hunter reward times ``reward_scale``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import ClassVar

import torch

from covert_hunt.config import ConfigError
from covert_hunt.learn.common import adam
from covert_hunt.learn.configs import check_ranges
from covert_hunt.learn.mlp import (
    DEMO,
    QUICK,
    AgentMLP,
    Batch,
    MLPLearner,
    ObsNorm,
    TwinCritic,
    action_features,
    make_actor,
    optimise,
    per_agent_mean,
    soft_update,
)
from covert_hunt.learn.protocol import LearnerSpec
from covert_hunt.learn.td3 import CriticConfig


@dataclass
class IQLConfig(CriticConfig):
    """IQL hyper-parameters: the paper's MuJoCo setting (2 x 256, batch 256, tau 0.005, expectile
    0.7, beta 3) with the discount and reward scale of the other Q-learners (gamma 0.95, rewards x
    0.01), BC's budget of gradient steps (20 000) and the learning rate chosen on validation
    episodes within that budget (docs/baselines.md, "Tuning on validation")."""

    ADDED_OPTIONS: ClassVar[dict] = {"top_fraction": 1.0}  # learn.configs.added_options

    learning_rate: float = 3e-3
    """Adam learning rate of every network (IQL: 3e-4 over 1M steps; within 20 000 steps 1e-3 captures
    35.5 points more validation episodes than 3e-4, shown, and 3e-3 the most; docs/baselines.md)"""
    hidden_dim: int = 256
    """units per hidden layer (IQL: 256)"""
    batch_size: int = 256
    """transitions per batch (IQL: 256)"""
    grad_clip: float = 0.0
    """per-hunter gradient-norm clip (IQL: none)"""
    tau: float = 0.005
    """Polyak rate of the target critics (IQL: 0.005)"""
    expectile: float = 0.7
    """the value's expectile of the in-data Q (IQL MuJoCo: 0.7; AntMaze 0.9); 0.5 is SARSA's mean"""
    beta: float = 3.0
    """inverse temperature of the advantage weights (IQL MuJoCo: 3; AntMaze 10); 0 is plain BC. The paper
    preset's row on %BC's episodes paying for capture names 0.3, chosen on validation (docs/baselines.md)"""
    max_weight: float = 100.0
    """the advantage weights are clipped at this (the authors' code: 100)"""
    train_steps: int = 20_000
    """gradient steps (BC's budget)"""
    eval_every: int = 2000
    """steps between success-rate evaluations (0: never)"""
    checkpoint_every: int = 2000
    """steps between checkpoints"""
    top_fraction: float = 1.0
    """learn only from the transitions of the episodes whose return ranks in this top fraction, as
    %BC does (1: all); beyond IQL, which weighs every transition by its advantage instead"""

    def __post_init__(self):
        super().__post_init__()
        check_ranges(self, {"expectile": (0.5, 1.0), "beta": (0.0, None), "max_weight": (1e-6, None),
                            "top_fraction": (1e-3, 1.0)})
        if self.expectile >= 1.0:  # the range's open end
            raise ConfigError(f"IQL option expectile={self.expectile} must be below 1 (at 1 the value would be the "
                              "maximum over the data's actions, which the loss cannot fit); use e.g. 0.9")


PRESETS = {"paper": {}, "quick": QUICK, "demo": {**DEMO, "train_steps": 1000, "batch_size": 256}}


def expectile_loss(u: torch.Tensor, expectile: float) -> torch.Tensor:
    """|expectile - 1(u < 0)| u^2 (IQL eq. 5), elementwise."""
    return torch.where(u < 0, 1.0 - expectile, expectile) * u * u


class IQLLearner:
    """IQL for M hunters, all hunters' networks stacked (one call each)."""

    def __init__(self, cfg: IQLConfig, num_agents: int, obs_dim: int, act_dim: int, obs_mean, obs_std):
        self.cfg, self.M = cfg, num_agents
        self.norm = ObsNorm(obs_mean, obs_std)
        # regressed, not maximised: a linear speed reaches full speed (as BC's)
        self.actor = make_actor(cfg, num_agents, obs_dim, act_dim, linear_speed=True)
        self.critic = TwinCritic(num_agents, obs_dim, act_dim, cfg.hidden_dim, cfg.hidden_layers,
                                 heading=cfg.heading_features)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.value = AgentMLP(num_agents, obs_dim, 1, cfg.hidden_dim, cfg.hidden_layers)
        self.actor_opt = adam(self.actor.parameters(), cfg.learning_rate)
        self.critic_opt = adam(self.critic.parameters(), cfg.learning_rate)
        self.value_opt = adam(self.value.parameters(), cfg.learning_rate)
        self.modules = {"norm": self.norm, "actor": self.actor, "critic": self.critic,
                        "critic_target": self.critic_target, "value": self.value, "actor_opt": self.actor_opt,
                        "critic_opt": self.critic_opt, "value_opt": self.value_opt}

    def v(self, o: torch.Tensor) -> torch.Tensor:
        return self.value(o)[..., 0]

    def value_loss(self, o, act) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The expectile loss of V (eq. 5), and the target critics' min Q and V at (o, a_data)."""
        with torch.no_grad():
            q_data = torch.min(*self.critic_target(o, act))                       # (B, M)
        v = self.v(o)
        return per_agent_mean(expectile_loss(q_data - v, self.cfg.expectile)), q_data, v

    def critic_loss(self, o, act, rew, o2, done) -> tuple[torch.Tensor, dict]:
        """Both twins' squared error to r + gamma (1 - done) V(o') (eq. 6); inputs normalised."""
        cfg = self.cfg
        with torch.no_grad():
            y = cfg.reward_scale * rew + cfg.gamma * (1.0 - done[:, None]) * self.v(o2)
        q1, q2 = self.critic(o, act)
        loss = per_agent_mean((q1 - y) ** 2 + (q2 - y) ** 2)
        return loss, {"train/critic_loss": loss.item() / self.M, "train/q_data": q1.mean().item()}

    def actor_loss(self, o, act, advantage) -> tuple[torch.Tensor, dict]:
        """Advantage-weighted regression onto the data's actions (eq. 7)."""
        cfg = self.cfg
        weight = torch.exp(cfg.beta * advantage).clamp(max=cfg.max_weight)
        if cfg.heading_features:
            error = ((self.actor.circular(o) - action_features(act, True)) ** 2).mean(-1)
        else:
            error = ((self.actor(o) - act) ** 2).mean(-1)
        loss = per_agent_mean(weight * error)
        return loss, {"train/actor_loss": loss.item() / self.M, "train/advantage": advantage.mean().item(),
                      "train/weight": weight.mean().item()}

    def update(self, b: Batch, step: int) -> dict:
        cfg = self.cfg
        o, o2 = self.norm(b.obs), self.norm(b.next_obs)
        value_loss, q_data, v = self.value_loss(o, b.act)
        optimise(self.value_opt, value_loss, self.value, self.M, cfg.grad_clip)
        critic_loss, scalars = self.critic_loss(o, b.act, b.rew, o2, b.done)
        optimise(self.critic_opt, critic_loss, self.critic, self.M, cfg.grad_clip)
        actor_loss, actor_scalars = self.actor_loss(o, b.act, q_data - v.detach())
        optimise(self.actor_opt, actor_loss, self.actor, self.M, cfg.grad_clip)
        soft_update(self.critic_target, self.critic, cfg.tau)
        return {**scalars, **actor_scalars, "train/value_loss": value_loss.item() / self.M}


SPEC = LearnerSpec("iql", IQLConfig, PRESETS, lambda cfg, env_cfg: MLPLearner("iql", IQLLearner, cfg, env_cfg))
