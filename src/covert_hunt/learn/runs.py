"""Trained runs: read a run folder back, act with it, evaluate it (alone or with its sibling seeds).

A run folder is what :func:`~covert_hunt.learn.loop.train_learner` writes; its ``config.json``
names the learner, whose :class:`~covert_hunt.learn.protocol.LearnerSpec` (from the registry)
rebuilds the update rule before the checkpoint's weights are loaded into it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.data.schema import DatasetError, read_attrs
from covert_hunt.evaluation.evaluate import evaluate_policies
from covert_hunt.jsonio import read_json
from covert_hunt.learn.common import read_checkpoint
from covert_hunt.learn.loop import CLOCKS
from covert_hunt.learn.registry import learner
from covert_hunt.policies.guard import guarded
from covert_hunt.world.seeding import check_disjoint, dataset_seeding

if TYPE_CHECKING:
    from covert_hunt.evaluation.rollout import Rollout


@dataclass
class LoadedRun:
    """A trained run: its algorithm, hyper-parameters, environment and learner (weights loaded)."""

    algorithm: str
    cfg: object
    env_cfg: object
    learner: object
    folder: Path
    step: int = 0
    """the checkpoint's training step (``cfg.train_steps`` once training has finished)"""

    @property
    def finished(self) -> bool:
        return self.step >= self.cfg.train_steps

    def policy(self, env_cfg=None, **overrides):
        return self.learner.policy(env_cfg or self.env_cfg, **overrides)


def run_files(run: str | Path) -> tuple[Path, Path, dict]:
    """(folder, checkpoint, config.json contents) of a run folder or a checkpoint inside one."""
    run = Path(run)
    folder = run if run.is_dir() else run.parent
    ckpt = run / "checkpoint.pt" if run.is_dir() else run
    meta_path = folder / "config.json"
    if not meta_path.exists():
        raise ConfigError(f"no checkpoint in '{folder}': it is not a run folder (no config.json); "
                          "train one with `covert-hunt train`")
    if not ckpt.exists():
        raise ConfigError(f"no checkpoint at '{ckpt}'; train with `covert-hunt train` (rerun it to resume)")
    meta = read_json(meta_path, "retrain the run")
    if not isinstance(meta, dict) or "hyperparameters" not in meta or "algorithm" not in meta:
        raise ConfigError(f"'{meta_path}' predates this version's run layout (no 'hyperparameters'); retrain the run")
    return folder, ckpt, meta


def load_run(run: str | Path, env_cfg=None, expect: str | None = None) -> LoadedRun:
    """The one loader: any learner's run folder (or checkpoint file) with its weights."""
    folder, ckpt, meta = run_files(run)
    if expect is not None and meta["algorithm"] != expect:
        raise ConfigError(f"'{folder}' is a {meta['algorithm']} run, not {expect}")
    spec = learner(meta["algorithm"])
    cfg = spec.config_from_dict(meta["hyperparameters"])
    env_cfg = env_cfg or EnvConfig.from_stored(meta["env"])
    built = spec.build(cfg, env_cfg)
    state = read_checkpoint(ckpt)
    try:
        for key, m in built.modules.items():
            m.load_state_dict(state["modules"][key])
    except (KeyError, RuntimeError, ValueError) as err:
        raise ConfigError(f"checkpoint '{ckpt}' does not fit its config.json ({str(err).splitlines()[0][:120]}); "
                          "retrain the run") from None
    built.extra.update({k: v for k, v in state.get("extra", {}).items() if k not in CLOCKS})
    return LoadedRun(meta["algorithm"], cfg, env_cfg, built, folder, int(state.get("step", 0)))


def run_algorithm(run: str | Path) -> str:
    """The algorithm that trained a run folder (or a checkpoint inside one)."""
    run = Path(run)
    meta = (run if run.is_dir() else run.parent) / "config.json"
    if not meta.exists():
        raise ConfigError(f"'{run}' is not a run folder (no config.json); train one with `covert-hunt train`")
    recorded = read_json(meta, "retrain the run")
    if not isinstance(recorded, dict) or "algorithm" not in recorded:
        raise ConfigError(f"'{meta}' is corrupt (no 'algorithm' key); retrain the run")
    return recorded["algorithm"]


def load_policy(run: str | Path, env_cfg=None, expect: str | None = None, **overrides):
    """Any trained run (of learner ``expect``, if given) as a hunter policy; ``overrides`` go to
    its learner's ``policy`` (a planner's ``plan_options``, ``steps``, ...)."""
    return load_run(run, env_cfg, expect).policy(**overrides)


def evaluate_run(run: str | Path, episodes: int = 50, seed: int = 0, target: str = "ddpg",
                 out: str | Path | None = None, figures: bool = True, guard: str | None = None,
                 guard_options: dict | None = None, env_overrides: list[str] | None = None,
                 split: str = "test", partial: bool = False, snapshot: str | Path | None = None,
                 **overrides) -> tuple[dict, Rollout]:
    """Load a trained run's policy (``overrides`` go to its loader), wrap it in ``guard``
    (:func:`~covert_hunt.policies.guard.guarded`) and :func:`evaluate_policy` it; ``out``
    defaults to ``RUN/eval`` (``RUN/eval-guard`` when guarded). ``env_overrides``
    (``section.key=value``) change the run's environment for this evaluation only (a capture rule,
    the current, the detector, the sensing of the target), not the observation's size. Episodes of the run's own dataset
    are refused (:func:`~covert_hunt.world.seeding.check_disjoint`), and so is a run that has not
    finished training unless ``partial``; the metrics record the checkpoint's step. ``snapshot``: a
    file the rollout keeps its state in and resumes from (:func:`~covert_hunt.evaluation.evaluate.evaluate_policy`)."""
    return evaluate_runs([run], episodes, seed, target, [out], figures, guard, guard_options, env_overrides,
                         split, partial, snapshot, **overrides)[0]


def evaluate_runs(runs: list, episodes: int = 50, seed: int = 0, target: str = "ddpg", outs: list | None = None,
                  figures: bool = True, guard: str | None = None, guard_options: dict | None = None,
                  env_overrides: list[str] | None = None, split: str = "test", partial: bool = False,
                  snapshot: str | Path | None = None, **overrides) -> list[tuple[dict, Rollout]]:
    """:func:`evaluate_run` of several runs (the seeds of one learner) on the same episodes in one
    world (:func:`~covert_hunt.evaluation.evaluate.evaluate_policies`); each writes into its own
    ``outs`` folder (default as :func:`evaluate_run`). The runs must share one environment."""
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
    return evaluate_policies(policies, episodes, seed, target, folders, figures, extras, split=split,
                             snapshot=snapshot, snapshot_key={"runs": [str(Path(r).resolve()) for r in runs]})


def run_dataset_seeding(run: str | Path) -> dict | None:
    """How the episodes of a run's training dataset were seeded: recorded in its config.json, or
    read from the dataset file for runs trained before that was recorded (None if neither)."""
    meta = run_files(run)[2]
    if "dataset_seeding" in meta:
        return meta["dataset_seeding"]
    path = Path(meta.get("dataset", ""))
    if not path.is_file():
        return None
    try:
        return dataset_seeding(read_attrs(path))
    except (DatasetError, OSError):
        return None


def _changed_env(run: Path, env_overrides: list[str]):
    """The run's environment with ``env_overrides``; refused where the trained policy's inputs change."""

    trained = EnvConfig.from_stored(run_files(run)[2]["env"])
    changed = trained.override(env_overrides)
    for key in ("num_hunters", "num_obstacles"):
        if getattr(changed.world, key) != getattr(trained.world, key):
            raise ConfigError(f"world.{key} sizes the hunters' observation; the run was trained with "
                              f"{getattr(trained.world, key)}: evaluate it with that, or train another run")
    return changed
