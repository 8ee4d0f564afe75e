"""Learners' configs: typed presets and overrides, ranges and choices checked in one line, and
configs read back from a run's ``config.json`` (with options added since it was written).

A config may hold another config as a field (AMADP's ``sampling``, the options that change how a
trained planner acts, not what it learned: diffusers keeps its scheduler apart from its model the
same way). Its options are still named flat, as users type them (``--opt sampling_steps=10``), and
stored flat (:func:`flat_config`), so a run's ``config.json`` and a stage's key read the same
whichever config an option lives in.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, fields, is_dataclass

from covert_hunt.config import ConfigError


def nested_configs(cls) -> dict[str, type]:
    """The fields of config class ``cls`` that are configs themselves: field name -> class."""
    return {f.name: f.default_factory for f in fields(cls)
            if f.default_factory is not MISSING and is_dataclass(f.default_factory)}


def option_defaults(cls) -> dict:
    """Every option of ``cls`` by its flat name, with its default (a nested config's included)."""
    nested = nested_configs(cls)
    out = {f.name: f.default for f in fields(cls) if f.name not in nested}
    for sub in nested.values():
        out.update(option_defaults(sub))
    return out


def flat_config(cfg) -> dict:
    """``cfg`` as one flat dict of its options (a nested config's options beside the others)."""
    nested = nested_configs(type(cfg))
    out = {k: v for k, v in asdict(cfg).items() if k not in nested}
    for name in nested:
        out.update(flat_config(getattr(cfg, name)))
    return out


def _build(cls, values: dict):
    """``cls`` from flat ``values``, each nested config's options routed into it."""
    nested = nested_configs(cls)
    parts = {name: _build(sub, {k: values[k] for k in option_defaults(sub) if k in values})
             for name, sub in nested.items()}
    own = {f.name for f in fields(cls)} - set(nested)
    return cls(**{k: v for k, v in values.items() if k in own}, **parts)


def added_options(cls) -> dict:
    """Options a config class gained after runs were written, each with the value that reproduces
    the behaviour from before it existed (``cls.ADDED_OPTIONS``): a run's config.json that lacks
    one was trained with that value, whatever the default is now."""
    return dict(getattr(cls, "ADDED_OPTIONS", {}))


def stored_config(cls, values: dict, name: str):
    """A config dataclass from a run's config.json; ConfigError if another version wrote it."""
    bad = sorted(set(values) - set(option_defaults(cls)))
    if bad:
        raise ConfigError(f"the run's config.json has unknown {name} option(s) {bad}: another version of "
                          "covert-hunt wrote it; retrain the run")
    return _build(cls, {**added_options(cls), **values})


def coerce_option(name: str, key: str, value, default):
    """Command-line strings to the option's type; other values must already have it."""
    kind = type(default)
    try:
        if isinstance(value, str) and kind is not str:
            if kind is bool:
                if value.lower() not in ("true", "false"):
                    raise ValueError
                return value.lower() == "true"
            number = float(value)
            if kind is int and not number.is_integer():
                raise ValueError
            return kind(number)
    except ValueError:
        raise ConfigError(f"{name} option '{key}' must be a {kind.__name__}, got '{value}'") from None
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    if type(value) is not kind:
        raise ConfigError(f"{name} option '{key}' must be a {kind.__name__}, got {value!r}")
    return value


def check_ranges(cfg, ranges: dict) -> None:
    """ConfigError naming the first field outside its inclusive [lo, hi] (None: unbounded)."""
    for key, (lo, hi) in ranges.items():
        v = getattr(cfg, key)
        bad = isinstance(v, float) and not math.isfinite(v)
        if bad or (lo is not None and v < lo) or (hi is not None and v > hi):
            span = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise ConfigError(f"{type(cfg).__name__} option '{key}' must be {span}, got {v}")


def check_choices(cfg, choices: dict) -> None:
    """ConfigError naming the first field whose value is not one of its allowed strings."""
    for key, allowed in choices.items():
        v = getattr(cfg, key)
        if v not in allowed:
            raise ConfigError(f"{type(cfg).__name__} option '{key}' must be one of {', '.join(allowed)}, got '{v}'")


def make_dataclass_config(cls, presets: dict, preset: str, overrides: dict, name: str):
    """``cls(**presets[preset], **overrides)`` with typed overrides; ConfigError (one line) on
    an unknown preset, an unknown option or a value of the wrong type."""
    if preset not in presets:
        raise ConfigError(f"unknown preset '{preset}'; choose one of {', '.join(presets)}")
    known = option_defaults(cls)
    bad = sorted(set(overrides) - set(known))
    if bad:
        raise ConfigError(f"unknown {name} option(s) {bad}; allowed: {', '.join(sorted(known))}")
    typed = {k: coerce_option(name, k, v, known[k]) for k, v in overrides.items()}
    return _build(cls, {**presets[preset], **typed})
