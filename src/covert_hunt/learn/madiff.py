"""MADiff (Zhu et al. 2023) on the same plumbing as AMADP.

The one difference, kept here and nowhere else: agents meet through standard self-attention
(shared projections, softmax over agents, zero-initialised residual gate) on the bottleneck
*and* on every encoder skip feature before the decoder, instead of AMADP's adaptive attention
at the bottleneck only (eq. 21). Data, scheduler, return-conditioned classifier-free guidance,
inverse dynamics, decentralised execution (MADiff-D: each hunter samples the joint plan from its
own observation and keeps its own slice) and the evaluator are shared with
:mod:`covert_hunt.learn.amadp`, so a comparison measures the attention design alone.

Kept equal to AMADP for a fair comparison (and for this 2-core machine's budget), not to the
published MPE settings: network width, horizon, DDIM sampling and the replanning period (the
published MADiff replans every step; ``--opt replan_every=1`` does that at 8x the cost).
"""

from __future__ import annotations

from pathlib import Path

from covert_hunt.data.schema import Dataset
from covert_hunt.learn import amadp
from covert_hunt.learn.amadp import (  # noqa: F401 (the protocol)
    SAMPLING_OPTIONS,
    AMADPConfig,
    AMADPLearner,
    config_from_dict,
    with_sampling_options,
)
from covert_hunt.learn.loop import load_run, train_learner

NAME = "madiff"
MADIFF = {"attention": "self", "attention_at": "bottleneck+skips"}
PRESETS = {name: {**preset, **MADIFF} for name, preset in amadp.PRESETS.items()}


def make_config(preset: str = "paper", **overrides) -> AMADPConfig:
    """AMADP's presets with MADiff's attention; any option may still be overridden."""
    return amadp.make_config(preset, **{**MADIFF, **overrides})


def make_learner(cfg: AMADPConfig, env_cfg) -> AMADPLearner:
    return AMADPLearner(cfg, env_cfg, NAME)


def train(ds: Dataset, cfg: AMADPConfig, out: str | Path, target: str = "ddpg", progress: bool = True,
          stop_after: int | None = None, device: str = "cpu") -> Path:
    return train_learner(NAME, make_learner, cfg, ds, out, target, progress, stop_after, device)


def load_policy(run: str | Path, env_cfg=None, **overrides):
    return load_run(run, env_cfg, expect=NAME).policy(**overrides)
