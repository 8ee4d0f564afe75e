"""Behaviour cloning: each hunter's own MLP regresses the dataset's actions from its observation.

The lower reference of the offline baselines: it imitates the whole mixture (including its
random episodes), so it can do no better than the average behaviour. Same actor network as
MACQL and OMAR (:func:`~covert_hunt.learn.mlp.make_actor`), MSE on the tanh output.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import torch

from covert_hunt.learn.common import adam, stored_config
from covert_hunt.learn.loop import load_run, train_learner
from covert_hunt.learn.mlp import (
    DEMO,
    QUICK,
    BaseConfig,
    Batch,
    MLPHunterPolicy,
    MLPLearner,
    ObsNorm,
    action_features,
    check_ranges,
    make_actor,
    make_dataclass_config,
    optimise,
    per_agent_mean,
)

NAME = "bc"


@dataclass
class BCConfig(BaseConfig):
    """BC hyper-parameters: the plain MLP that measured the feature representation
    (``../shared/diagnostics/bc_features.py``: 2 x 256 ReLU, batch 512, Adam 1e-3, 20 000 steps),
    one network per hunter, on the egocentric features with the heading as (cos, sin)."""

    # options added after runs were written, at the value those runs had (learn.common.added_options)
    ADDED_OPTIONS: ClassVar[dict] = {"min_covert_share": 0.0, "ema_decay": 0.0, "time_feature": True}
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
        check_ranges(self, {"top_fraction": (1e-3, 1.0), "min_covert_share": (0.0, 1.0), "ema_decay": (0.0, 1.0)})


PRESETS = {"paper": {}, "quick": QUICK, "demo": {**DEMO, "train_steps": 3000}}


def make_config(preset: str = "paper", **overrides) -> BCConfig:
    return make_dataclass_config(BCConfig, PRESETS, preset, overrides, "BC")


class BCLearner:
    """min_pi sum_i E ||pi_i(o_i) - a_i||^2 over the dataset."""

    def __init__(self, cfg: BCConfig, num_agents: int, obs_dim: int, act_dim: int, obs_mean, obs_std):
        self.cfg, self.M = cfg, num_agents
        self.norm = ObsNorm(obs_mean, obs_std)
        self.actor = make_actor(cfg, num_agents, obs_dim, act_dim, linear_speed=True)  # regressed, not maximised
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


def make_learner(cfg: BCConfig, env_cfg) -> MLPLearner:
    return MLPLearner(NAME, BCLearner, cfg, env_cfg)


def config_from_dict(values: dict) -> BCConfig:
    return stored_config(BCConfig, values, "BC")


def train(ds, cfg: BCConfig, out: str | Path, target: str = "ddpg", progress: bool = True,
          stop_after: int | None = None, device: str = "cpu") -> Path:
    """Train (or resume) in ``out``; returns the checkpoint (see :func:`covert_hunt.learn.loop.train_learner`)."""
    return train_learner(NAME, make_learner, cfg, ds, out, target, progress, stop_after, device)


def load_policy(run: str | Path, env_cfg=None, **overrides) -> MLPHunterPolicy:
    """The BC actor of a run folder (or checkpoint file) as a policy."""
    return load_run(run, env_cfg, expect=NAME).policy(**overrides)
