"""Behaviour cloning: each hunter's own MLP regresses the dataset's actions from its observation.

The lower reference of the offline baselines: it imitates the whole mixture (including its
random episodes). Same actor network as MACQL and OMAR (:func:`~covert_hunt.learn.mlp.make_actor`),
MSE on the action features; or, with ``head=gmm``, the maximum-likelihood fit of a Gaussian
mixture over them (:class:`MixtureActor`), which imitates the mixture's dominant behaviour in
each state instead of the average of its behaviours (on the mixed tier it captures far less
than the MSE head: docs/log/baselines.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import distributions as D
from torch.nn import functional as F

from covert_hunt.config import ConfigError
from covert_hunt.learn.common import adam
from covert_hunt.learn.configs import check_choices, check_ranges
from covert_hunt.learn.mlp import (
    DEMO,
    QUICK,
    AgentMLP,
    BaseConfig,
    Batch,
    MLPLearner,
    ObsNorm,
    action_features,
    action_from_features,
    make_actor,
    optimise,
    per_agent_mean,
)
from covert_hunt.learn.protocol import LearnerSpec


@dataclass
class BCConfig(BaseConfig):
    """BC hyper-parameters: the plain MLP that measured the feature representation
    (a standalone diagnostic, not shipped: 2 x 256 ReLU, batch 512, Adam 1e-3, 20 000 steps),
    one network per hunter, on the egocentric features with the heading as (cos, sin)."""

    # options added after runs were written, at the value those runs had (learn.common.added_options)
    ADDED_OPTIONS: ClassVar[dict] = {"min_covert_share": 0.0, "ema_decay": 0.0, "time_feature": True,
                                     "head": "mse", "components": 5}
    learning_rate: float = 1e-3
    """Adam learning rate (the usual 1e-3; not tuned)"""
    hidden_dim: int = 256
    """units per hidden layer"""
    batch_size: int = 512
    """transitions per batch"""
    top_fraction: float = 1.0
    """imitate only the episodes whose return is in this top fraction (%BC, Chen et al. 2021's
    filtered behaviour cloning); 1: the whole dataset, the plain BC baseline"""
    min_covert_share: float = 0.0
    """first imitate only the episodes that are covert in at least this share of their steps from
    their first covert step on (a covert filter beside %BC's; beyond the paper); 0: every episode"""

    head: str = "mse"
    """what the actor fits to the action features (cos theta, sin theta, a_1): mse (their mean
    given the features, the plain regression) or gmm (a mixture of ``components`` diagonal
    Gaussians by maximum likelihood, Bishop's mixture density network as in robomimic's BC-GMM;
    it acts with the mean of the most probable component, so where the data's behaviours
    disagree it follows the commonest one instead of their average; needs heading_features;
    on the mixed tier 37 % success against mse's 83 %, docs/log/baselines.md)"""
    components: int = 5
    """Gaussians of the gmm head (robomimic's BC-GMM: 5)"""

    ema_decay: float = 0.0
    """the policy is an exponential moving average of the actor's weights with this decay (Polyak
    averaging, as the diffusion planners' denoiser); 0: the last weights"""

    train_steps: int = 20_000
    """gradient steps"""
    eval_every: int = 2000
    """steps between success-rate evaluations (0: never)"""
    checkpoint_every: int = 2000
    """steps between checkpoints"""

    def __post_init__(self):
        super().__post_init__()
        check_ranges(self, {"top_fraction": (1e-3, 1.0), "min_covert_share": (0.0, 1.0), "ema_decay": (0.0, 1.0),
                            "components": (1, None)})
        check_choices(self, {"head": ("mse", "gmm")})
        if self.head == "gmm" and not self.heading_features:
            raise ConfigError("BC option head=gmm models the heading as (cos, sin): it needs heading_features=true")


PRESETS = {"paper": {}, "quick": QUICK, "demo": {**DEMO, "train_steps": 3000}}


class MixtureActor(AgentMLP):
    """``n`` actors that output a mixture of K diagonal Gaussians over the action features
    (cos theta, sin theta, a_1) (Bishop 1994), and act with the mean of the most probable one.

    The output layer holds K logits, K means and K softplus scales (floored at ``min_std``: the
    speed command sits exactly at 1 in a third of the mixed data, a point a free scale would
    collapse onto)."""

    def __init__(self, n: int, inp: int, components: int, hidden: int = 64, layers: int = 2,
                 shared: bool = False, min_std: float = 0.01):
        super().__init__(n, inp, 7 * components, hidden, layers, shared=shared)
        self.K, self.min_std = components, min_std

    def mixture(self, x: torch.Tensor, nets: slice = slice(None)) -> D.MixtureSameFamily:
        h = AgentMLP.forward(self, x, nets)
        K = self.K
        mean = h[..., K:4 * K].unflatten(-1, (K, 3))
        std = F.softplus(h[..., 4 * K:].unflatten(-1, (K, 3))) + self.min_std
        return D.MixtureSameFamily(D.Categorical(logits=h[..., :K]), D.Independent(D.Normal(mean, std), 1))

    def forward(self, x: torch.Tensor, nets: slice = slice(None)) -> torch.Tensor:
        mix = self.mixture(x, nets)
        means = mix.component_distribution.base_dist.loc                       # (..., K, 3)
        # the heaviest component's mean (the likeliest of the K means instead: fewer captures,
        # docs/log/baselines.md)
        best = mix.mixture_distribution.logits.argmax(-1)[..., None, None]
        return action_from_features(torch.take_along_dim(means, best, dim=-2)[..., 0, :])


class BCLearner:
    """min_pi sum_i E ||pi_i(o_i) - a_i||^2 over the dataset (``head=gmm``: max_pi sum_i E log pi_i(a_i | o_i))."""

    def __init__(self, cfg: BCConfig, num_agents: int, obs_dim: int, act_dim: int, obs_mean, obs_std):
        self.cfg, self.M = cfg, num_agents
        self.norm = ObsNorm(obs_mean, obs_std)
        if cfg.head == "gmm":
            self.actor = MixtureActor(num_agents, obs_dim, cfg.components, cfg.hidden_dim, cfg.hidden_layers,
                                      shared=cfg.share_actor)
        else:  # regressed, not maximised: a linear speed reaches full speed
            self.actor = make_actor(cfg, num_agents, obs_dim, act_dim, linear_speed=True)
        self.opt = adam(self.actor.parameters(), cfg.learning_rate)
        self.modules = {"norm": self.norm, "actor": self.actor, "actor_opt": self.opt}
        self.ema = None
        if cfg.ema_decay > 0:
            swa = torch.optim.swa_utils
            self.ema = swa.AveragedModel(self.actor, multi_avg_fn=swa.get_ema_multi_avg_fn(cfg.ema_decay))
            self.modules["ema"] = self.ema

    @property
    def policy_actor(self):
        """The actor the policy acts with: the EMA's when there is one."""
        return self.actor if self.ema is None else self.ema.module

    def loss(self, b: Batch) -> torch.Tensor:
        x, h = self.norm(b.obs), self.cfg.heading_features
        if self.cfg.head == "gmm":
            return per_agent_mean(-self.actor.mixture(x).log_prob(action_features(b.act, True))) / self.M
        # with heading features the error is on (cos, sin) of the heading, not across +-1 (due west)
        pred = self.actor.circular(x) if h else self.actor(x)
        act = action_features(b.act, h)
        return per_agent_mean(((pred - act) ** 2).mean(-1)) / self.M

    def update(self, b: Batch, step: int) -> dict:
        loss = self.loss(b)
        optimise(self.opt, loss * self.M, self.actor, self.M, self.cfg.grad_clip)
        if self.ema is not None:
            self.ema.update_parameters(self.actor)
        return {"train/bc_loss": loss.item()}


SPEC = LearnerSpec("bc", BCConfig, PRESETS, lambda cfg, env_cfg: MLPLearner("bc", BCLearner, cfg, env_cfg))
