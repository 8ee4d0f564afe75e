"""The one training loop of every offline learner (:class:`~covert_hunt.learn.protocol.Learner`).

A run folder holds ``config.json`` (``algorithm``, ``hyperparameters``, ``env``, ``dataset``,
``extra``, ``provenance``), ``checkpoint.pt`` (modules, step, every RNG state, the training
time so far: exact resume), ``metrics.csv`` + TensorBoard and ``train_time.json``
(:mod:`covert_hunt.learn.runs` reads it back). Resuming with a different algorithm,
hyper-parameter or dataset is refused with the difference named; a second process training into
the same folder is refused while the first holds its lock.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.files import folder_lock
from covert_hunt.jsonio import read_json
from covert_hunt.learn.common import RunLogger, load_checkpoint, save_checkpoint, write_json
from covert_hunt.learn.configs import added_options, flat_config


def resolve_device(device: str) -> torch.device:
    """``auto`` (a GPU when one is present), ``cpu`` or ``cuda``; ConfigError if unavailable."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device not in ("cpu", "cuda"):
        raise ConfigError(f"--device must be auto, cpu or cuda, got '{device}'")
    if device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("--device cuda: no CUDA GPU is visible to torch here; use --device cpu or auto")
    return torch.device(device)


def _to(batch, device):
    if isinstance(batch, torch.Tensor):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, dict):
        return {k: _to(v, device) for k, v in batch.items()}
    if isinstance(batch, tuple):
        return type(batch)(*(_to(v, device) for v in batch))
    return batch


def _move(learner, device) -> None:
    for m in learner.modules.values():
        if isinstance(m, torch.nn.Module):
            m.to(device)
        else:  # an optimizer: its state follows its parameters
            for state in m.state.values():
                for k, v in state.items():
                    if isinstance(v, torch.Tensor) and v.dim() > 0:
                        state[k] = v.to(device)


def run_lock(folder: Path):
    """Hold ``folder/.lock`` while training; a second holder is refused at once, naming the first."""
    return folder_lock(folder, "training into")


def _check_resume(meta_path: Path, meta: dict, added: dict) -> None:
    """ConfigError naming the first difference between a run folder and what is asked of it. An
    option the run's config.json lacks because it was added to the package later counts as the
    value it was trained with (``added``, :func:`~covert_hunt.learn.common.added_options`)."""
    old = read_json(meta_path, "the run folder is damaged: restore it, or train into a new --out")
    if not isinstance(old, dict):
        raise ConfigError(f"'{meta_path}' does not hold a run's config; train into a new --out")
    if old.get("algorithm") != meta["algorithm"]:
        raise ConfigError(f"'{meta_path.parent}' holds a run of {old.get('algorithm')}, not of {meta['algorithm']}; "
                          "train into a new --out")
    if old.get("dataset_checksum") != meta["dataset_checksum"]:
        raise ConfigError(f"'{meta_path.parent}' was trained on dataset '{old.get('dataset')}', not "
                          f"'{meta['dataset']}' (their checksums differ); resume on the same data or use a new --out")
    was, now = {**added, **old.get("hyperparameters", {})}, meta["hyperparameters"]
    for key in sorted(set(was) | set(now)):
        if was.get(key) != now.get(key):
            raise ConfigError(f"'{meta_path.parent}' was trained with {key}={was.get(key)!r}, now {now.get(key)!r}; "
                              "resume with the same settings or train into a new --out")
    if EnvConfig.from_stored(old.get("env")).to_dict() != meta["env"]:
        raise ConfigError(f"'{meta_path.parent}' was trained on another environment config; "
                          "train into a new --out")


#: A run folder's latest checkpointed step, rewritten at every checkpoint.
PROGRESS_FILE = "progress.json"


#: the loop's own clocks in a checkpoint's extra (not the learner's)
CLOCKS = ("train_time_s", "eval_time_s")


def train_learner(name: str, make_learner, cfg, ds, out: str | Path, target: str = "ddpg", progress: bool = True,
                  stop_after: int | None = None, device: str = "cpu") -> Path:
    """Train (or resume) ``make_learner(cfg, env_cfg)`` on ``ds`` in ``out``; returns the
    checkpoint. ``stop_after`` ends early at that step, as an interruption would; rerunning
    continues exactly (the learner is built after seeding, so its initial weights are the seed's)."""
    from tqdm import tqdm

    from covert_hunt.evaluation.rollout import rollout, summarise
    from covert_hunt.policies import make_target_policy
    from covert_hunt.provenance import provenance
    from covert_hunt.world.seeding import dataset_seeding

    out = Path(out)
    dev = resolve_device(device)
    env_cfg = ds.config
    meta = {"algorithm": name, "hyperparameters": flat_config(cfg), "env": env_cfg.to_dict(), "dataset": str(ds.path),
            "dataset_checksum": ds.attrs.get("checksum", "in-memory"),
            "dataset_seeding": dataset_seeding(ds.attrs)}  # what no evaluation of the run may replay
    with run_lock(out):
        ckpt, meta_path = out / "checkpoint.pt", out / "config.json"
        if meta_path.exists():
            _check_resume(meta_path, meta, added_options(type(cfg)))
        torch.manual_seed(cfg.seed)
        learner = make_learner(cfg, env_cfg)
        learner.attach(ds)
        rng = np.random.default_rng(cfg.seed)
        step, trained_s, evaluated_s = 0, 0.0, 0.0
        logger = RunLogger(out)
        if ckpt.exists():
            try:
                state = load_checkpoint(ckpt, learner.modules, rng)
            except (RuntimeError, EOFError, KeyError, ValueError, OSError) as err:
                raise ConfigError(f"cannot resume from '{ckpt}' ({type(err).__name__}): it is truncated or from "
                                  "another version; delete it to start over, or restore it") from None
            step, trained_s = state["step"], state["extra"].get("train_time_s", 0.0)
            evaluated_s = state["extra"].get("eval_time_s", 0.0)
            learner.extra.update({k: v for k, v in state["extra"].items() if k not in CLOCKS})
            logger.truncate_after(step)
        else:
            write_json(meta_path, {**meta, "extra": learner.extra, "provenance": provenance()})
        _move(learner, dev)
        start = time.perf_counter()
        end = cfg.train_steps if stop_after is None else min(stop_after, cfg.train_steps)
        if step < end:
            _set_aside_evaluations(out)
        bar = tqdm(total=cfg.train_steps, initial=step, desc=f"train {name}", disable=not progress)
        while step < end:
            scalars = learner.update(_to(learner.sample(cfg.batch_size, rng), dev), step)
            step += 1
            bar.update(1)
            if step % 50 == 0 or step == cfg.train_steps:
                logger.log(step, scalars)
            if cfg.eval_every and step % cfg.eval_every == 0:
                t_eval = time.perf_counter()
                _move(learner, "cpu")   # policies act on the CPU, batched over episodes
                m = summarise(rollout(env_cfg, learner.policy(env_cfg), make_target_policy(target, env_cfg),
                                      cfg.eval_episodes, seed=step, split="train-eval"))
                _move(learner, dev)
                for module in learner.modules.values():
                    if isinstance(module, torch.nn.Module):
                        module.train()
                logger.log(step, {"eval/success_rate": m["success_rate"], "eval/violation_rate": m["violation_rate"]})
                bar.set_postfix(success=f"{m['success_rate']:.2f}")
                evaluated_s += time.perf_counter() - t_eval
            if step % cfg.checkpoint_every == 0 or step == end:
                _move(learner, "cpu")
                save_checkpoint(ckpt, step, learner.modules, rng,
                                {**learner.extra, "train_time_s": trained_s + time.perf_counter() - start,
                                 "eval_time_s": evaluated_s})
                _move(learner, dev)
                # what a parallel runner reports while it waits (experiments/runner.py)
                write_json(out / PROGRESS_FILE, {"step": step, "train_steps": cfg.train_steps})
        bar.close()
        _move(learner, "cpu")
        # the periodic evaluations' share, so the training steps' own cost can be read apart
        write_json(out / "train_time.json", {"steps": step, "wall_time_s_this_session": time.perf_counter() - start,
                                             "wall_time_s_total": trained_s + time.perf_counter() - start,
                                             "periodic_evaluation_s_total": evaluated_s})
    return ckpt


def _set_aside_evaluations(out: Path) -> None:
    """Move the run's evaluations of earlier weights out of the way (``eval`` -> ``eval-step100``),
    so that no evaluation of a checkpoint is left beside weights trained further."""
    for name in ("eval", "eval-guard"):
        folder = out / name
        if not folder.is_dir():
            continue
        try:
            step = json.loads((folder / "metrics.json").read_text()).get("checkpoint_step", "unknown")
        except (OSError, ValueError):
            step = "unknown"
        target, n = out / f"{name}-step{step}", 1
        while target.exists():
            target, n = out / f"{name}-step{step}-{n}", n + 1
        folder.rename(target)
