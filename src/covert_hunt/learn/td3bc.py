"""TD3+BC (Fujimoto & Gu 2021), multi-agent as MACQL is: independent TD3 per hunter
(:mod:`covert_hunt.learn.td3`, decentralised twin critics, the same features) whose actor also
imitates the data.

The critic is TD3's unchanged; the actor minimises (:meth:`TD3BCLearner.actor_loss`)

    -lambda Q1(o, pi(o)) + ||pi(o) - a||^2,    lambda = bc_alpha / mean |Q1(o, pi(o))| (detached),

so the balance set by ``bc_alpha`` (2.5 in the paper) does not depend on the reward's scale. With
heading features the imitation term is the error on (cos theta, sin theta, a_1), as BC's, so due
west (a_0 = -1 and +1) is one action, and the Q term reads the actor's raw output (u, v, s) there
too (``q_reads``), so that the two terms weigh a heading as ``bc_alpha`` says.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from covert_hunt.config import ConfigError
from covert_hunt.learn.configs import check_ranges
from covert_hunt.learn.mlp import DEMO, QUICK, MLPLearner, action_features, per_agent_mean
from covert_hunt.learn.protocol import LearnerSpec
from covert_hunt.learn.td3 import TD3Config, TD3Learner


@dataclass
class TD3BCConfig(TD3Config):
    """TD3+BC hyper-parameters: the paper's (2 x 256, batch 256, tau 0.005, policy noise 0.2
    clipped at 0.5, delay 2) with the discount and reward scale of the other Q-learners (gamma
    0.95, rewards x 0.01), BC's budget of gradient steps (20 000), and the learning rate, alpha and
    what the Q term reads chosen on validation episodes within that budget (docs/baselines.md,
    "Tuning on validation")."""

    ADDED_OPTIONS: ClassVar[dict] = {"q_reads": "direction"}  # learn.configs.added_options

    learning_rate: float = 1e-3
    """Adam learning rate of actor and critics (TD3+BC: 3e-4 over 1M steps; within 20 000 steps 1e-3
    captures 14.5 points more validation episodes, shown)"""
    hidden_dim: int = 256
    """units per hidden layer (TD3+BC: 256)"""
    batch_size: int = 256
    """transitions per batch (TD3+BC: 256)"""
    tau: float = 0.005
    """Polyak rate of the target networks (TD3+BC: 0.005)"""
    grad_clip: float = 0.0
    """per-hunter gradient-norm clip (TD3+BC: none)"""
    bc_alpha: float = 1.0
    """alpha: the weight of the normalised Q term against the imitation term (TD3+BC: 2.5; 1 captures
    22 points more validation episodes at lr 1e-3, shown; 0 is plain BC with a critic beside it)"""
    q_reads: str = "raw"
    """what of the heading actor's output (u, v) its Q term reads: ``raw``, (u, v) itself, as
    TD3+BC's and d3rlpy's actors feed their critics their output, or ``direction``, the action it
    takes (cos, sin of atan2(v, u); before this option existed). Through the direction the critic's
    pull on the heading grows as 1/|(u, v)| against the imitation term's, and imitation leaves
    |(u, v)| short wherever the data's headings disagree: raw captures 10.5 points more validation
    episodes on the paper's reward (shown) and as many paying for capture (docs/baselines.md, "Why
    TD3+BC falls under BC")."""
    train_steps: int = 20_000
    """gradient steps (BC's budget)"""
    eval_every: int = 2000
    """steps between success-rate evaluations (0: never)"""
    checkpoint_every: int = 2000
    """steps between checkpoints"""

    def __post_init__(self):
        super().__post_init__()
        check_ranges(self, {"bc_alpha": (0.0, None)})
        if self.q_reads not in ("direction", "raw"):
            raise ConfigError(f"q_reads must be 'direction' or 'raw', got '{self.q_reads}'")


PRESETS = {"paper": {}, "quick": QUICK, "demo": {**DEMO, "train_steps": 1000, "batch_size": 256}}


class TD3BCLearner(TD3Learner):
    """Independent TD3 whose actor loss adds behaviour cloning."""

    def actor_q(self, o, pi, raw) -> torch.Tensor:
        """Q1 at the heading actor's raw output (u, v, s) with ``q_reads=raw``, else at its action."""
        if raw is not None and self.cfg.q_reads == "raw":
            return self.critic.q1_of_features(o, raw)
        return self.critic.q1(o, pi)

    def actor_loss(self, o, act, pi, q_pi, raw) -> tuple[torch.Tensor, dict]:
        """TD3+BC: -lambda Q1(o, pi(o)) + ||pi(o) - a||^2 on the action features."""
        cfg = self.cfg
        lam = cfg.bc_alpha / q_pi.abs().mean().detach().clamp(min=1e-6)
        if raw is not None:
            mimic = per_agent_mean(((raw - action_features(act, True)) ** 2).mean(-1))
        else:
            mimic = per_agent_mean(((pi - act) ** 2).mean(-1))
        loss = mimic - lam * per_agent_mean(q_pi)
        return loss, {"train/actor_loss": loss.item() / self.M, "train/mimic_loss": mimic.item() / self.M,
                      "train/lambda": lam.item()}


SPEC = LearnerSpec("td3bc", TD3BCConfig, PRESETS, lambda cfg, env_cfg: MLPLearner("td3bc", TD3BCLearner, cfg, env_cfg))
