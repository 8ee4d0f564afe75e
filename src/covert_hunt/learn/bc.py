"""Behaviour cloning: each hunter's own MLP regresses the dataset's actions from its observation.

The lower reference of the offline baselines: it imitates the whole mixture (including its
random episodes), so it can do no better than the average behaviour. Same actor network as
MACQL and OMAR (:func:`~covert_hunt.learn.td3_common.make_actor`), MSE on the tanh output.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from covert_hunt.learn.td3_common import (
    QUICK,
    BaseConfig,
    Batch,
    MLPHunterPolicy,
    ObsNorm,
    action_features,
    load_run_policy,
    make_actor,
    make_dataclass_config,
    optimise,
    per_agent_mean,
    run_training,
)

NAME = "bc"


@dataclass
class BCConfig(BaseConfig):
    """BC hyper-parameters: the actor of OMAR's MPE setting (hidden 64, batch 1024) with a
    standard Adam rate (no published BC setting for this task). A step costs ~4 ms on one core,
    so the paper preset takes 20 000 of them (measured on data/mixed.h5: 113 s on one core,
    ten evaluations of 10 episodes included)."""

    learning_rate: float = 1e-3
    """Adam learning rate (the usual 1e-3; not tuned)"""
    train_steps: int = 20_000
    """gradient steps"""
    eval_every: int = 2000
    """steps between success-rate evaluations (0: never)"""
    checkpoint_every: int = 2000
    """steps between checkpoints"""


PRESETS = {"paper": {}, "quick": QUICK}


def make_config(preset: str = "paper", **overrides) -> BCConfig:
    return make_dataclass_config(BCConfig, PRESETS, preset, overrides, "BC")


class BCLearner:
    """min_pi sum_i E ||pi_i(o_i) - a_i||^2 over the dataset."""

    def __init__(self, cfg: BCConfig, num_agents: int, obs_dim: int, act_dim: int, obs_mean, obs_std):
        self.cfg, self.M = cfg, num_agents
        self.norm = ObsNorm(obs_mean, obs_std)
        self.actor = make_actor(cfg, num_agents, obs_dim, act_dim)
        self.opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.learning_rate)
        self.modules = {"norm": self.norm, "actor": self.actor, "actor_opt": self.opt}

    def loss(self, b: Batch) -> torch.Tensor:
        h = self.cfg.heading_features  # then the error is on the circle of headings, not across +-1
        pred, act = action_features(self.actor(self.norm(b.obs)), h), action_features(b.act, h)
        return per_agent_mean(((pred - act) ** 2).mean(-1)) / self.M

    def update(self, b: Batch, step: int) -> dict:
        loss = self.loss(b)
        optimise(self.opt, loss * self.M, self.actor, self.M, self.cfg.grad_clip)
        return {"train/bc_loss": loss.item()}


def train(ds, cfg: BCConfig, out: str | Path, target: str = "ddpg", progress: bool = True,
          stop_after: int | None = None) -> Path:
    """Train (or resume) in ``out``; returns the checkpoint (see :func:`td3_common.run_training`)."""
    return run_training(NAME, BCLearner, ds, cfg, out, target, progress, stop_after)


def load_policy(run: str | Path, env_cfg=None, **overrides) -> MLPHunterPolicy:
    """The BC actor of a run folder (or checkpoint file) as a policy."""
    return load_run_policy(NAME, BCConfig, BCLearner, run, env_cfg, **overrides)
