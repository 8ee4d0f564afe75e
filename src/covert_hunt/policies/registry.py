"""Policies by name, for the CLI and configs."""

from __future__ import annotations

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.policies import behaviour
from covert_hunt.policies.ddpg_evader import DDPGEvader
from covert_hunt.policies.scripted_evader import GapSeekingEvader, ScriptedEvader, StationaryTarget
from covert_hunt.policies.scripted_hunters import CovertEncirclement, GreedyPursuit, RandomHunters

#: name -> factory(cfg, **kwargs); each entry's docstring is its one-line description.
HUNTER_POLICIES = {
    "covert": CovertEncirclement,
    "greedy": GreedyPursuit,
    "random": RandomHunters,
    "noisy-covert": behaviour.noisy_covert,
    "noisy-greedy": behaviour.noisy_greedy,
    "late-covert": behaviour.LateFormation,
    "wrong-roles": behaviour.wrong_roles,
}
TARGET_POLICIES = {"ddpg": DDPGEvader, "scripted": ScriptedEvader, "gap-seeker": GapSeekingEvader,
                   "stationary": StationaryTarget}


def make_hunter_policy(name: str, cfg: EnvConfig, **kwargs):
    if name not in HUNTER_POLICIES:
        raise ConfigError(f"unknown hunter policy '{name}'; choose one of {', '.join(HUNTER_POLICIES)}")
    return HUNTER_POLICIES[name](cfg, **kwargs)


def make_target_policy(name: str, cfg: EnvConfig, **kwargs):
    """A target policy by name; ``ddpg:PATH`` is the DDPG evader with the weights at PATH."""
    if name.startswith("ddpg:"):
        name, kwargs = "ddpg", {**kwargs, "weights": name.split(":", 1)[1]}
    if name not in TARGET_POLICIES:
        raise ConfigError(f"unknown target policy '{name}'; choose one of {', '.join(TARGET_POLICIES)}")
    return TARGET_POLICIES[name](cfg, **kwargs)
