"""Policies by name, for the CLI and configs."""

from __future__ import annotations

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.policies.scripted_evader import ScriptedEvader, StationaryTarget
from covert_hunt.policies.scripted_hunters import CovertEncirclement, GreedyPursuit, RandomHunters

HUNTER_POLICIES = {p.name: p for p in (CovertEncirclement, GreedyPursuit, RandomHunters)}
TARGET_POLICIES = {p.name: p for p in (ScriptedEvader, StationaryTarget)}


def make_hunter_policy(name: str, cfg: EnvConfig, **kwargs):
    if name not in HUNTER_POLICIES:
        raise ConfigError(f"unknown hunter policy '{name}'; choose one of {', '.join(HUNTER_POLICIES)}")
    return HUNTER_POLICIES[name](cfg, **kwargs)


def make_target_policy(name: str, cfg: EnvConfig, **kwargs):
    if name not in TARGET_POLICIES:
        raise ConfigError(f"unknown target policy '{name}'; choose one of {', '.join(TARGET_POLICIES)}")
    return TARGET_POLICIES[name](cfg, **kwargs)
