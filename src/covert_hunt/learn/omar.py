"""OMAR: MACQL's critic plus actor rectification by zeroth-order optimisation (Pan et al. 2022).

The critic is :class:`~covert_hunt.learn.macql.MACQLLearner`'s unchanged (independent TD3 +
CQL, decentralised twin Q_i(o_i, a_i)); only its default CQL estimator differs (uniform actions,
as OMAR's MPE code; see ``OMARConfig.cql_policy_actions``). The one algorithmic difference is
:meth:`OMARLearner.actor_loss`:

1. per hunter and observation, sample ``omar_samples`` actions from N(mu, sigma) clipped to
   [-1, 1], starting at mu = ``omar_mu`` (0), sigma = ``omar_sigma`` (2.0); for
   ``omar_iters`` iterations refit mu as the softmax(Q1)-weighted mean of the samples and sigma
   as their RMS deviation from it (OMAR's MPE code);
2. a* = the better, by Q1, of pi(o) and the best sample of the last iteration;
3. loss = coe * ||pi(o) - a*||^2 - (1 - coe) * Q1(o, pi(o)) (+ 1e-3 ||pi||^2, shared).

``normalise_q`` divides the Q term by the batch's mean |Q1| (detached), as TD3+BC does, so the
balance set by ``omar_coe`` does not depend on the reward scale; off by default (the published
loss).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from covert_hunt.learn.configs import check_ranges
from covert_hunt.learn.macql import MACQLConfig, MACQLLearner
from covert_hunt.learn.mlp import (
    DEMO,
    QUICK,
    MLPLearner,
    per_agent_mean,
)
from covert_hunt.learn.protocol import LearnerSpec


@dataclass
class OMARConfig(MACQLConfig):
    """OMAR hyper-parameters: MACQL's (OMAR's MPE setting) plus rectification with its MPE
    values; (omar_coe, cql_alpha) = (0.9, 0.5), MPE tag medium-replay, the tier closest to our
    mixed one (random and medium-replay share it; medium is (0.7, 5.0), expert (0.9, 5.0)).
    Paper preset (2000 steps): 195 s on data/mixed.h5 on one core (~80 ms a step), four
    evaluations of 10 episodes included."""

    omar_coe: float = 0.9
    """weight of the imitation of a* (1 - coe weights -Q1); MPE tag medium-replay"""
    omar_iters: int = 3
    """refits of the sampling distribution (OMAR MPE: 3)"""
    omar_samples: int = 10
    """actions sampled per iteration (OMAR MPE: 10)"""
    omar_mu: float = 0.0
    """initial mean of the sampling Gaussian (OMAR: 0)"""
    omar_sigma: float = 2.0
    """initial std of the sampling Gaussian (OMAR: 2.0)"""
    normalise_q: bool = False
    """divide the Q term by mean |Q1| (TD3+BC style); False is the published loss"""
    cql_policy_actions: bool = False
    """OMAR keeps the uniform-only CQL estimator of its MPE code: its rectification escapes the
    U-shaped conservative Q that defeats MACQL's actor there (Pendulum: -123; -136 with policy
    actions) at a quarter of the critic's cost; true gives MACQL's critic exactly"""

    def __post_init__(self):
        super().__post_init__()
        check_ranges(self, {"omar_coe": (0.0, 1.0), "omar_iters": (1, None), "omar_samples": (1, None),
                            "omar_mu": (-1.0, 1.0), "omar_sigma": (1e-6, None)})


PRESETS = {"paper": {}, "quick": QUICK, "demo": {**DEMO, "train_steps": 500, "eval_every": 250, "batch_size": 256}}


class OMARLearner(MACQLLearner):
    """MACQL with the rectified actor loss."""

    @torch.no_grad()
    def rectified_actions(self, o, pi, q_pi) -> tuple[torch.Tensor, torch.Tensor]:
        """a* (B, M, A) and where the sampled action beat pi(o) (B, M) bool."""
        cfg, (B, M, A) = self.cfg, pi.shape
        K = cfg.omar_samples
        mu = torch.full((B, M, A), cfg.omar_mu)
        sigma = torch.full((B, M, A), cfg.omar_sigma)
        ok = o[:, None].expand(-1, K, -1, -1)
        for _ in range(cfg.omar_iters):
            samples = (mu[:, None] + sigma[:, None] * torch.randn(B, K, M, A)).clamp(-1.0, 1.0)
            q = self.critic.q1(ok, samples)                                     # (B, K, M)
            mu = (torch.softmax(q, 1)[..., None] * samples).sum(1)
            sigma = ((samples - mu[:, None]) ** 2).mean(1).sqrt()
        best_q, best = q.max(1)                                                  # (B, M)
        best_a = samples.gather(1, best[:, None, :, None].expand(-1, 1, -1, A))[:, 0]
        better = best_q > q_pi
        return torch.where(better[..., None], best_a, pi), better

    def actor_loss(self, o, act, pi, q_pi, raw) -> tuple[torch.Tensor, dict]:
        """OMAR: coe ||pi - a*||^2 - (1 - coe) Q1(o, pi) (replaces MACQL's -Q1)."""
        cfg = self.cfg
        target, better = self.rectified_actions(o, pi.detach(), q_pi.detach())
        mimic = per_agent_mean(((pi - target) ** 2).mean(-1))
        q_term = q_pi / q_pi.abs().mean(0, keepdim=True).detach().clamp(min=1e-6) if cfg.normalise_q else q_pi
        loss = cfg.omar_coe * mimic - (1.0 - cfg.omar_coe) * per_agent_mean(q_term)
        return loss, {"train/actor_loss": loss.item() / self.M, "train/mimic_loss": mimic.item() / self.M,
                      "train/rectified_fraction": better.float().mean().item()}


SPEC = LearnerSpec("omar", OMARConfig, PRESETS, lambda cfg, env_cfg: MLPLearner("omar", OMARLearner, cfg, env_cfg))
