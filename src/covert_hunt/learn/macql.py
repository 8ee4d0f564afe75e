"""MACQL: independent TD3 per hunter (:mod:`covert_hunt.learn.td3`) with a CQL term on its critics.

As in OMAR (Pan et al. 2022, repo ling-pan/OMAR), every method is independent TD3 with
decentralised twin critics and continuous actions; MACQL is that code with the CQL term and no
actor rectification. "MACQL" names different variants across papers; ours is:

* critic: TD3's (twin Q_i, Polyak targets, clipped double-Q target with target-policy smoothing,
  done = termination only) plus the CQL(H) term, per hunter and per twin:
  ``logsumexp_j (Q(o, a_j) - log p(a_j)) - Q(o, a_data)``, weighted by ``cql_alpha``, with the
  importance-sampled estimator of the CQL paper (Kumar et al. 2020, app. F) and OMAR's MA-MuJoCo
  code: 10 uniform actions (log p = log 0.5^2) plus 10 noisy policy actions at o and 10 at o'
  (Gaussian noise 0.2, log p its density), all evaluated at o. ``cql_policy_actions=False`` keeps
  the uniform ones only (OMAR's MPE code, 4x cheaper) — but then nothing pushes Q down where the
  actor is: on Pendulum the conservative Q turns U-shaped in the action and the deterministic
  actor saturates at one bound (-1285, worse than random; with policy actions -125, see
  ``studies/sanity_offline_rl.py``);
* actor: TD3's, ``-Q1(o, pi(o)) + 1e-3 ||pi(o)||^2`` (:meth:`~covert_hunt.learn.td3.TD3Learner.actor_loss`,
  the one method OMAR replaces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import torch

from covert_hunt.learn.configs import check_ranges
from covert_hunt.learn.mlp import DEMO, QUICK, MLPLearner, per_agent_mean
from covert_hunt.learn.protocol import LearnerSpec
from covert_hunt.learn.td3 import TD3Config, TD3Learner


@dataclass
class MACQLConfig(TD3Config):
    """MACQL hyper-parameters: OMAR's MPE setting (hidden 64, lr 0.01, batch 1024, gamma 0.95,
    tau 0.01, 10 CQL samples) with the medium-replay tier's cql_alpha (0.5, MPE tag), the tier
    closest to our mixed one. OMAR's MPE runs make 2000 (medium-replay: 1000) gradient updates
    (one per 100 loop steps of 2e5); the paper preset makes 2000: ~250 ms a step on one core with
    the policy-action CQL term (60 ms with uniform actions only), 462 s for seed 2 with its four
    evaluations of 10 episodes (sharing the machine with two training jobs)."""

    ADDED_OPTIONS: ClassVar[dict] = {"time_feature": True}  # learn.common.added_options

    cql_alpha: float = 0.5
    """weight of the CQL term (OMAR MPE tag medium-replay: 0.5; medium 5.0, expert 5.0)"""
    cql_samples: int = 10
    """sampled actions per kind in the logsumexp (OMAR: 10)"""
    cql_policy_actions: bool = True
    """add noisy policy actions at o and o' to the uniform ones (the CQL paper's estimator, OMAR's
    MA-MuJoCo code); False: uniform only (OMAR's MPE code, 4x cheaper, fails the sanity check)"""
    cql_noise: float = 0.2
    """std of the noise on the CQL policy actions (OMAR: 0.2)"""

    def __post_init__(self):
        super().__post_init__()
        check_ranges(self, {"cql_alpha": (0.0, None), "cql_samples": (1, None), "cql_noise": (1e-6, None)})


PRESETS = {"paper": {}, "quick": QUICK, "demo": {**DEMO, "train_steps": 300, "eval_every": 150, "batch_size": 256}}


class MACQLLearner(TD3Learner):
    """Independent TD3 + CQL for M hunters."""

    def critic_loss(self, o, act, rew, o2, done) -> tuple[torch.Tensor, dict]:
        """Clipped double-Q TD error of both twins + cql_alpha x CQL term; inputs normalised."""
        td, q1, q2 = self.td_loss(o, act, rew, o2, done)
        cql = self.cql_term(o, o2, q1, q2) if self.cfg.cql_alpha > 0 else torch.zeros(())
        loss = td + self.cfg.cql_alpha * cql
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


SPEC = LearnerSpec("macql", MACQLConfig, PRESETS, lambda cfg, env_cfg: MLPLearner("macql", MACQLLearner, cfg, env_cfg))
