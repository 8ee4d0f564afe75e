"""The one learner protocol: what every offline learner is, and what the package does with it.

A learner is two things:

* an update rule, :class:`Learner` — built from a config and the environment's config, it
  attaches to a dataset, samples batches, updates its networks and acts as a policy; the one
  training loop (:func:`~covert_hunt.learn.loop.train_learner`) and the one loader
  (:func:`~covert_hunt.learn.runs.load_run`) drive it;
* a :class:`LearnerSpec` — its name, config class and presets, and how to build the update rule.
  Each learner module defines ``SPEC``, and :mod:`covert_hunt.learn.registry` lists it.

Adding a learner: a module with its config dataclass, its update rule and ``SPEC``, and one line
in the registry (docs/baselines.md, "Adding a learner").
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.learn.configs import coerce_option, make_dataclass_config, stored_config
from covert_hunt.learn.loop import train_learner


class Learner(Protocol):
    """An update rule on the hunt, as :func:`~covert_hunt.learn.loop.train_learner` drives it."""

    modules: dict
    """name -> module or optimiser: everything a checkpoint holds"""
    extra: dict
    """JSON-able state that is not a tensor (e.g. the planner's target return), checkpointed too"""

    def attach(self, ds) -> None:
        """Take the dataset: statistics, batches (called once, before any update)."""

    def sample(self, batch_size: int, rng: np.random.Generator) -> Any:
        """One training batch drawn with ``rng`` (the loop's generator: resumption replays it)."""

    def update(self, batch, step: int) -> dict:
        """One gradient step; returns the scalars to log."""

    def policy(self, env_cfg, **overrides):
        """The trained hunters as a :class:`~covert_hunt.policies.base.Policy`."""


@dataclass(frozen=True)
class LearnerSpec:
    """A learner by name: its config, presets and update rule."""

    name: str
    config: type
    """its hyper-parameters, a dataclass (stored in a run's config.json)"""
    presets: Mapping[str, dict]
    """preset name (``paper``, ``demo``, ``quick``) -> config values"""
    build: Callable[[Any, Any], Learner]
    """``build(cfg, env_cfg)``: the update rule, networks initialised from the torch seed"""
    defaults: Mapping[str, Any] = field(default_factory=dict)
    """values every preset takes for this learner (MADiff: AMADP's presets with its attention)"""
    sampling_options: tuple[str, ...] = ()
    """options of the config that change how a trained run acts, not what it learned (the
    diffusion planners': an ``@`` row sets them at evaluation); empty for a learner that does not plan"""

    @property
    def plans(self) -> bool:
        return bool(self.sampling_options)

    def make_config(self, preset: str = "paper", **overrides):
        """A preset with typed overrides; ConfigError (one line) on any unknown key or bad value."""
        return make_dataclass_config(self.config, self.presets, preset, {**self.defaults, **overrides},
                                     self.name.upper())

    def config_from_dict(self, values: dict):
        """The config a run's config.json recorded."""
        return stored_config(self.config, values, self.name.upper())

    def with_sampling_options(self, cfg, options: Mapping[str, Any] | None):
        """``cfg`` with sampling options changed (:func:`with_sampling_options`)."""
        if options and not self.plans:
            raise ConfigError(f"{self.name} has no sampling options (the diffusion planners have); drop them")
        return with_sampling_options(cfg, options, self.sampling_options, self.name.upper())

    def train(self, ds, cfg, out: str | Path, target: str = "ddpg", progress: bool = True,
              stop_after: int | None = None, device: str = "cpu") -> Path:
        """Train (or resume) in ``out``; returns the checkpoint (:func:`~covert_hunt.learn.loop.train_learner`)."""
        return train_learner(self.name, self.build, cfg, ds, out, target, progress, stop_after, device)


def with_sampling_options(cfg, options: Mapping[str, Any] | None, allowed: tuple[str, ...], name: str):
    """``cfg`` with sampling options changed (strings typed as the option's default); a one-line
    ConfigError for an option outside ``allowed`` (it changes what was learned) or a bad value."""
    options = dict(options or {})
    bad = sorted(set(options) - set(allowed))
    if bad:
        raise ConfigError(f"{bad} not sampling option(s) of a trained {name} run (they change what it "
                          f"learned: retrain); choose from {', '.join(allowed)}")
    if not options:
        return cfg
    sampling = cfg.sampling  # the learner's SamplingConfig (learn/planner.py)
    typed = {k: coerce_option(name, k, v, getattr(sampling, k)) for k, v in options.items()}
    return replace(cfg, sampling=replace(sampling, **typed))
