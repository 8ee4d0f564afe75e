"""MACQL: independent TD3 per hunter with decentralised critics Q_i(o_i, a_i) and a CQL term.

As in OMAR (Pan et al. 2022, repo ling-pan/OMAR), every method is independent TD3 with
decentralised twin critics and continuous actions; MACQL is that code with the CQL term and no
actor rectification. "MACQL" names different variants across papers; ours is:

* critic: twin Q_i, target networks (Polyak tau), clipped double-Q target with target-policy
  smoothing, done = termination only (a truncation at the horizon bootstraps);
* CQL(H) term, per hunter and per twin: ``logsumexp_j (Q(o, a_j) - log p(a_j)) - Q(o, a_data)``,
  weighted by ``cql_alpha``, with the importance-sampled estimator of the CQL paper (Kumar et al.
  2020, app. F) and OMAR's MA-MuJoCo code: 10 uniform actions (log p = log 0.5^2) plus 10 noisy
  policy actions at o and 10 at o' (Gaussian noise 0.2, log p its density), all evaluated at o.
  ``cql_policy_actions=False`` keeps the uniform ones only (OMAR's MPE code, 4x cheaper) — but
  then nothing pushes Q down where the actor is: on Pendulum the conservative Q turns U-shaped
  in the action and the deterministic actor saturates at one bound (-1285, worse than random;
  with policy actions -125, see ``studies/sanity_offline_rl.py``);
* actor: delayed, ``-Q1(o, pi(o)) + 1e-3 ||pi(o)||^2`` (:meth:`MACQLLearner.actor_loss`, the one
  method OMAR replaces).

Rewards are the dataset's shared hunter reward times ``reward_scale``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import ClassVar

import torch

from covert_hunt.learn.common import adam
from covert_hunt.learn.configs import check_ranges
from covert_hunt.learn.mlp import (
    DEMO,
    QUICK,
    BaseConfig,
    Batch,
    MLPLearner,
    ObsNorm,
    TwinCritic,
    make_actor,
    optimise,
    per_agent_mean,
    soft_update,
)
from covert_hunt.learn.protocol import LearnerSpec


@dataclass
class MACQLConfig(BaseConfig):
    """MACQL hyper-parameters: OMAR's MPE setting (hidden 64, lr 0.01, batch 1024, gamma 0.95,
    tau 0.01, 10 CQL samples) with the medium-replay tier's cql_alpha (0.5, MPE tag), the tier
    closest to our mixed one. OMAR's MPE runs make 2000 (medium-replay: 1000) gradient updates
    (one per 100 loop steps of 2e5); the paper preset makes 2000: ~250 ms a step on one core with
    the policy-action CQL term (60 ms with uniform actions only), 462 s for seed 2 with its four
    evaluations of 10 episodes (sharing the machine with two training jobs)."""

    ADDED_OPTIONS: ClassVar[dict] = {"time_feature": True}  # learn.common.added_options

    gamma: float = 0.95
    """discount (OMAR MPE)"""
    tau: float = 0.01
    """Polyak rate of the target networks (OMAR MPE)"""
    reward_scale: float = 0.01
    """rewards are multiplied by this: ours are in [-24, 724] per step (1e-2 brings them to MPE
    tag's scale, about +10 per catch, so Q stays O(100) at gamma 0.95)"""
    target_noise: float = 0.2
    """std of the target-policy smoothing noise (TD3; OMAR's code uses none: 0)"""
    noise_clip: float = 0.5
    """the smoothing noise is clipped to +-this (TD3)"""
    policy_delay: int = 2
    """critic updates per actor and target update (TD3; OMAR's code: 1)"""
    cql_alpha: float = 0.5
    """weight of the CQL term (OMAR MPE tag medium-replay: 0.5; medium 5.0, expert 5.0)"""
    cql_samples: int = 10
    """sampled actions per kind in the logsumexp (OMAR: 10)"""
    cql_policy_actions: bool = True
    """add noisy policy actions at o and o' to the uniform ones (the CQL paper's estimator, OMAR's
    MA-MuJoCo code); False: uniform only (OMAR's MPE code, 4x cheaper, fails the sanity check)"""
    cql_noise: float = 0.2
    """std of the noise on the CQL policy actions (OMAR: 0.2)"""
    covert_weight: float = 0.0
    """beyond the paper: add covert_weight x (+1 covert step, -1 not) to the dataset's reward,
    whose own covert term (eq. 18, +-nu = +-10) is ~1 % of the formation bonus (eq. 16, up to
    720), too small for a Q-function to tell covert actions apart; 0 keeps eq. 19's reward"""

    def __post_init__(self):
        super().__post_init__()
        check_ranges(self, {"gamma": (0.0, 1.0), "tau": (0.0, 1.0), "reward_scale": (0.0, None),
                            "target_noise": (0.0, None), "noise_clip": (0.0, None), "policy_delay": (1, None),
                            "cql_alpha": (0.0, None), "cql_samples": (1, None), "cql_noise": (1e-6, None),
                            "covert_weight": (0.0, None)})


PRESETS = {"paper": {}, "quick": QUICK, "demo": {**DEMO, "train_steps": 300, "eval_every": 150, "batch_size": 256}}


class MACQLLearner:
    """Independent TD3 + CQL for M hunters, all hunters' networks stacked (one call each)."""

    def __init__(self, cfg: MACQLConfig, num_agents: int, obs_dim: int, act_dim: int, obs_mean, obs_std):
        self.cfg, self.M, self.act_dim = cfg, num_agents, act_dim
        self.norm = ObsNorm(obs_mean, obs_std)
        self.actor = make_actor(cfg, num_agents, obs_dim, act_dim)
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

    # --- critic (shared with OMAR)

    def critic_loss(self, o, act, rew, o2, done) -> tuple[torch.Tensor, dict]:
        """Clipped double-Q TD error of both twins + cql_alpha x CQL term; inputs normalised."""
        cfg = self.cfg
        with torch.no_grad():
            a2 = self.actor_target(o2)
            noise = (torch.randn_like(a2) * cfg.target_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
            q1t, q2t = self.critic_target(o2, (a2 + noise).clamp(-1.0, 1.0))
            y = cfg.reward_scale * rew + cfg.gamma * (1.0 - done[:, None]) * torch.min(q1t, q2t)
        q1, q2 = self.critic(o, act)
        td = per_agent_mean((q1 - y) ** 2 + (q2 - y) ** 2)
        cql = self.cql_term(o, o2, q1, q2) if cfg.cql_alpha > 0 else torch.zeros(())
        loss = td + cfg.cql_alpha * cql
        return loss, {"train/critic_loss": td.item() / self.M, "train/cql_term": cql.item() / self.M,
                      "train/q_data": q1.mean().item()}

    def cql_term(self, o, o2, q1, q2) -> torch.Tensor:
        """Sum over hunters of E[logsumexp_j(Q(o, a_j) - log p(a_j)) - Q(o, a)] for both twins."""
        cfg, K, A = self.cfg, self.cfg.cql_samples, self.act_dim
        B, M, _ = o.shape
        acts = [torch.rand(B, K, M, A) * 2.0 - 1.0]
        logp = [torch.full((B, K, M), A * math.log(0.5))]
        if cfg.cql_policy_actions:
            with torch.no_grad():
                for x in (o, o2):
                    noise = torch.randn(B, K, M, A) * cfg.cql_noise
                    acts.append((self.actor(x)[:, None] + noise).clamp(-1.0, 1.0))
                    logp.append((-0.5 * (noise / cfg.cql_noise) ** 2).sum(-1)
                                - A * math.log(cfg.cql_noise * math.sqrt(2 * math.pi)))
        acts, logp = torch.cat(acts, 1), torch.cat(logp, 1)
        r1, r2 = self.critic(o[:, None].expand(-1, acts.shape[1], -1, -1), acts)   # (B, nK, M)
        return (per_agent_mean(torch.logsumexp(r1 - logp, 1) - q1)
                + per_agent_mean(torch.logsumexp(r2 - logp, 1) - q2))

    def critic_update(self, o, act, rew, o2, done) -> dict:
        loss, scalars = self.critic_loss(o, act, rew, o2, done)
        optimise(self.critic_opt, loss, self.critic, self.M, self.cfg.grad_clip)
        return scalars

    # --- actor

    def actor_loss(self, o, act, pi, q_pi) -> tuple[torch.Tensor, dict]:
        """MACQL: -Q1(o, pi(o)) (+ the shared action penalty in :meth:`actor_update`)."""
        loss = per_agent_mean(-q_pi)
        return loss, {"train/actor_loss": loss.item() / self.M}

    def actor_update(self, o, act) -> dict:
        self.critic.requires_grad_(False)   # the actor's loss differentiates Q in a only
        pi = self.actor(o)
        loss, scalars = self.actor_loss(o, act, pi, self.critic.q1(o, pi))
        loss = loss + 1e-3 * per_agent_mean((pi ** 2).mean(-1))
        optimise(self.actor_opt, loss, self.actor, self.M, self.cfg.grad_clip)
        self.critic.requires_grad_(True)
        return scalars


SPEC = LearnerSpec("macql", MACQLConfig, PRESETS, lambda cfg, env_cfg: MLPLearner("macql", MACQLLearner, cfg, env_cfg))
