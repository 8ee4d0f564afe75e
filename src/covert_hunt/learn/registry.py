"""Every offline learner by name. Each module exposes the same things: ``NAME``, ``PRESETS``,
``make_config(preset, **overrides)``, ``config_from_dict(values)``, ``make_learner(cfg,
env_cfg)`` (the protocol of :mod:`covert_hunt.learn.loop`), ``train(ds, cfg, out, target,
progress, stop_after, device) -> checkpoint`` and ``load_policy(run, env_cfg=None, **overrides)``."""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from covert_hunt.config import ConfigError

if TYPE_CHECKING:
    from covert_hunt.evaluation.rollout import Rollout

ALGORITHMS = ("amadp", "madiff", "omar", "macql", "bc")


def learner(name: str) -> ModuleType:
    """The module of algorithm ``name`` (imported on demand: torch is only needed here)."""
    if name not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm '{name}'; choose one of {', '.join(ALGORITHMS)}")
    return importlib.import_module(f"covert_hunt.learn.{name}")


def parse_options(items, where: str, example: str) -> dict:
    """``["key=value", ...]`` to ``{key: value}`` (strings: the learner's config types them);
    a malformed item is a one-line error naming ``where`` it came from and an ``example``."""
    options = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"{where} '{item}' must look like key=value, e.g. {example}")
        key, value = item.split("=", 1)
        options[key.strip()] = value.strip()
    return options


GUARD_SUFFIX = "+guard"
SAMPLING_MARK = "@"


def split_sampling(name: str) -> tuple[str, dict]:
    """``amadp+guard@inverse_model=vehicle,covert_guidance=1000`` -> (``amadp+guard``, its options):
    an ``@`` row is the same trained planner evaluated with other sampling options (a planner's
    ``SAMPLING_OPTIONS``, strings typed later by its config)."""
    base, sep, opts = name.partition(SAMPLING_MARK)
    if not sep:
        return name, {}
    return base, parse_options(filter(None, opts.split(",")), f"variant '{name}':", "amadp@inverse_model=vehicle")


def split_guard(name: str) -> tuple[str, bool]:
    """``amadp+guard:attention=off`` -> (``amadp:attention=off``, True): a ``+guard`` row is the
    same trained run (or scripted controller) evaluated inside the covert guard."""
    name, sep, sampling = name.partition(SAMPLING_MARK)
    base, colon, opts = name.partition(":")
    if base.endswith(GUARD_SUFFIX):
        return base[: -len(GUARD_SUFFIX)] + colon + opts + sep + sampling, True
    return name + sep + sampling, False


def with_guard(name: str) -> str:
    """The ``+guard`` row of ``name`` (``amadp:attention=off`` -> ``amadp+guard:attention=off``)."""
    if split_guard(name)[1]:
        return name
    head, sep, sampling = name.partition(SAMPLING_MARK)
    base, colon, opts = head.partition(":")
    return base + GUARD_SUFFIX + colon + opts + sep + sampling


def trained_name(name: str) -> str:
    """The training run a result row evaluates: ``amadp+guard@inverse_model=vehicle`` -> ``amadp``."""
    return split_guard(split_sampling(name)[0])[0]


def parse_variant(name: str) -> tuple[str, dict]:
    """Split an algorithm variant ``base[+guard]:key=value,key=value[@...]`` (e.g.
    ``amadp:attention=off``, an ablation) into its learner and its hyper-parameter overrides
    (typed later by the learner)."""
    base, _, opts = trained_name(name).partition(":")
    learner(base)
    return base, parse_options(filter(None, opts.split(",")), f"variant '{name}':", "amadp:attention=off")


def run_algorithm(run: str | Path) -> str:
    """The algorithm that trained a run folder (or a checkpoint inside one)."""
    run = Path(run)
    meta = (run if run.is_dir() else run.parent) / "config.json"
    if not meta.exists():
        raise ConfigError(f"'{run}' is not a run folder (no config.json); train one with `covert-hunt train`")
    from covert_hunt.jsonio import read_json

    recorded = read_json(meta, "retrain the run")
    if not isinstance(recorded, dict) or "algorithm" not in recorded:
        raise ConfigError(f"'{meta}' is corrupt (no 'algorithm' key); retrain the run")
    return recorded["algorithm"]


def load_policy(run: str | Path, env_cfg=None, **overrides):
    """Load any trained run as a hunter policy."""
    from covert_hunt.learn.loop import load_run

    return load_run(run, env_cfg).policy(**overrides)


def evaluate_run(run: str | Path, episodes: int = 50, seed: int = 0, target: str = "ddpg",
                 out: str | Path | None = None, figures: bool = True, guard: str | None = None,
                 guard_options: dict | None = None, env_overrides: list[str] | None = None,
                 split: str = "test", partial: bool = False, **overrides) -> tuple[dict, Rollout]:
    """Load a trained run's policy (``overrides`` go to its loader), wrap it in ``guard``
    (:func:`~covert_hunt.policies.guard.guarded`) and :func:`evaluate_policy` it; ``out``
    defaults to ``RUN/eval`` (``RUN/eval-guard`` when guarded). ``env_overrides``
    (``section.key=value``) change the run's environment for this evaluation only (a capture rule,
    the current, the detector), not what the hunters observe. Episodes of the run's own dataset
    are refused (:func:`~covert_hunt.world.seeding.check_disjoint`), and so is a run that has not
    finished training unless ``partial``; the metrics record the checkpoint's step."""
    return evaluate_runs([run], episodes, seed, target, [out], figures, guard, guard_options, env_overrides,
                         split, partial, **overrides)[0]


def evaluate_runs(runs: list, episodes: int = 50, seed: int = 0, target: str = "ddpg", outs: list | None = None,
                  figures: bool = True, guard: str | None = None, guard_options: dict | None = None,
                  env_overrides: list[str] | None = None, split: str = "test", partial: bool = False,
                  **overrides) -> list[tuple[dict, Rollout]]:
    """:func:`evaluate_run` of several runs (the seeds of one learner) on the same episodes in one
    world (:func:`~covert_hunt.evaluation.evaluate.evaluate_policies`); each writes into its own
    ``outs`` folder (default as :func:`evaluate_run`). The runs must share one environment."""
    from covert_hunt.evaluation.evaluate import evaluate_policies
    from covert_hunt.learn.loop import load_run
    from covert_hunt.policies.guard import guarded
    from covert_hunt.world.seeding import check_disjoint

    default = "eval" if guard in (None, "none") else "eval-guard"
    outs = list(outs) if outs is not None else [None] * len(runs)
    policies, folders, extras, env = [], [], [], None
    for run, out in zip(map(Path, runs), outs, strict=True):
        check_disjoint(run_dataset_seeding(run), split, seed, episodes, what=f"'{run}'")
        folders.append(Path(out) if out is not None else (run if run.is_dir() else run.parent) / default)
        loaded = load_run(run, _changed_env(run, env_overrides) if env_overrides else None)
        if not loaded.finished and not partial:
            raise ConfigError(f"'{loaded.folder}' has trained {loaded.step} of {loaded.cfg.train_steps} steps (still "
                              "training, or interrupted): resume it with the same `covert-hunt train` command, or "
                              "pass --partial to evaluate its checkpoint as it is")
        if env is not None and loaded.env_cfg != env:
            raise ConfigError(f"'{run}' was trained in another environment than '{runs[0]}': runs evaluated together "
                              "share one world; evaluate them one at a time")
        env = loaded.env_cfg
        policies.append(guarded(loaded.policy(**overrides), guard, **(guard_options or {})))
        extras.append({"checkpoint_step": loaded.step, "train_steps": loaded.cfg.train_steps,
                       "training_finished": loaded.finished,
                       **({"env_overrides": list(env_overrides)} if env_overrides else {}),
                       **({"policy_overrides": overrides} if overrides else {})})  # how this evaluation differs
    return evaluate_policies(policies, episodes, seed, target, folders, figures, extras, split=split)


def run_dataset_seeding(run: str | Path) -> dict | None:
    """How the episodes of a run's training dataset were seeded: recorded in its config.json, or
    read from the dataset file for runs trained before that was recorded (None if neither)."""
    from covert_hunt.learn.loop import run_files
    from covert_hunt.world.seeding import dataset_seeding

    meta = run_files(run)[2]
    if "dataset_seeding" in meta:
        return meta["dataset_seeding"]
    path = Path(meta.get("dataset", ""))
    if not path.is_file():
        return None
    from covert_hunt.data.schema import DatasetError, read_dataset

    try:
        return dataset_seeding(read_dataset(path, verify=False).attrs)
    except (DatasetError, OSError):
        return None


def _changed_env(run: Path, env_overrides: list[str]):
    """The run's environment with ``env_overrides``; refused where the trained policy's inputs change."""
    from covert_hunt.config import EnvConfig
    from covert_hunt.learn.loop import run_files

    trained = EnvConfig.from_stored(run_files(run)[2]["env"])
    changed = trained.override(env_overrides)
    for key in ("num_hunters", "num_obstacles"):
        if getattr(changed.world, key) != getattr(trained.world, key):
            raise ConfigError(f"world.{key} sizes the hunters' observation; the run was trained with "
                              f"{getattr(trained.world, key)}: evaluate it with that, or train another run")
    return changed
