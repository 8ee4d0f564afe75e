"""Every offline learner by name, and the check of a row against it.

One line per learner: its name, where its :class:`~covert_hunt.learn.protocol.LearnerSpec`
lives, and whether it plans (a diffusion planner, whose rows may carry ``@`` sampling options).
Specs load on first use, as Gymnasium's registry loads an environment from its entry point, so
the command line starts without importing torch.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.learn.configs import option_defaults
from covert_hunt.rows import Row

if TYPE_CHECKING:
    from covert_hunt.learn.protocol import LearnerSpec


@dataclass(frozen=True)
class Entry:
    name: str
    entry_point: str
    """``module:ATTRIBUTE`` of the learner's spec"""
    plans: bool = False


REGISTRY = {entry.name: entry for entry in (
    Entry("amadp", "covert_hunt.learn.amadp:SPEC", plans=True),
    Entry("madiff", "covert_hunt.learn.madiff:SPEC", plans=True),
    Entry("omar", "covert_hunt.learn.omar:SPEC"),
    Entry("macql", "covert_hunt.learn.macql:SPEC"),
    Entry("iql", "covert_hunt.learn.iql:SPEC"),
    Entry("td3bc", "covert_hunt.learn.td3bc:SPEC"),
    Entry("bc", "covert_hunt.learn.bc:SPEC"),
)}
ALGORITHMS = tuple(REGISTRY)


def entry(name: str) -> Entry:
    if name not in REGISTRY:
        raise ConfigError(f"unknown algorithm '{name}'; choose one of {', '.join(ALGORITHMS)}")
    return REGISTRY[name]


def learner(name: str) -> LearnerSpec:
    """The spec of learner ``name`` (its module imported on first use)."""
    module, _, attribute = entry(name).entry_point.partition(":")
    return getattr(importlib.import_module(module), attribute)


def plans(name: str) -> bool:
    """Whether learner ``name`` is a diffusion planner (without importing it)."""
    return entry(name).plans


def check_row(row: Row, preset: str = "paper") -> Row:
    """``row`` if its learner exists and takes its options (``:`` training, ``@`` sampling); else
    a one-line ConfigError naming the option and the fix."""
    spec = learner(row.learner)
    if row.reward_overrides:
        try:
            EnvConfig().override(row.reward_overrides)
        except ConfigError as err:
            raise ConfigError(f"variant '{row}': {err}") from None
    known = set(option_defaults(spec.config))
    bad = sorted(set(row.training_options) - known)
    if bad:
        raise ConfigError(f"variant '{row}': {row.learner} has no option(s) {bad}; check the spelling")
    if row.sampling and not spec.plans:
        raise ConfigError(f"variant '{row}': {row.learner} has no sampling options (the diffusion planners have); "
                          "drop the @ part")
    spec.with_sampling_options(spec.make_config(preset), row.sampling_options)
    return row
