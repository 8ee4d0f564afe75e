"""The units of work of a reproduction. Each is a plain function of one job of
:mod:`~covert_hunt.experiments.plan`, so it runs the same in-process or as a Ray task on any node,
and each is idempotent: it returns the cached result of a finished stage and resumes an unfinished
one from its checkpoint (training) or its rollout snapshot (evaluation)."""

from __future__ import annotations

import json
import time
from pathlib import Path

from covert_hunt.data.collect import collect_to_file
from covert_hunt.data.relabel import relabel
from covert_hunt.data.schema import read_dataset
from covert_hunt.evaluation import snapshot
from covert_hunt.evaluation.evaluate import evaluate_policy
from covert_hunt.experiments.plan import DatasetJob, GuardJob, ReferenceJob, TrainJob
from covert_hunt.experiments.stages import mark_done, read_done
from covert_hunt.jsonio import write_json
from covert_hunt.learn.common import RunLogger
from covert_hunt.learn.registry import learner
from covert_hunt.learn.runs import evaluate_run
from covert_hunt.policies import make_hunter_policy
from covert_hunt.policies.guard import guarded
from covert_hunt.threads import set_threads


def collect_dataset(job: DatasetJob) -> dict:
    """Collect the offline dataset (written atomically, so an interrupted one is simply redone)."""
    folder = Path(job.dir)
    if (done := read_done(folder)) is not None:
        return {**done, "path": str(folder / "dataset.h5")}  # the folder may have moved since
    start = time.perf_counter()
    path = folder / "dataset.h5"
    folder.mkdir(parents=True, exist_ok=True)
    # a file without done.json is from a session killed after the rename: rewrite it
    key = job.key
    card = collect_to_file(job.env, key["tier"], key["episodes"], key["seed"], path, target=key["target"],
                           overwrite=True)
    card.pop("collection_wall_time_s")
    return mark_done(folder, {"path": str(path), "card": card, "wall_time_s": time.perf_counter() - start})


def train_and_evaluate(job: TrainJob) -> dict:
    """Train one algorithm with one seed (resuming any checkpoint), then evaluate it.

    ``train_time_s`` is the training loop's own total over every session that trained this run
    (``run/train_time.json``: time spent after a killed session's last checkpoint is lost with
    the work), so a stage resumed after a kill reports all its training, not its last part."""
    folder = Path(job.dir)
    if (done := read_done(folder)) is not None:
        if job.guard:
            evaluate_guarded(job.guard)
        return done
    set_threads(job.threads)
    algo = learner(job.row.learner)  # the variant's options are in job.overrides
    cfg = algo.make_config(job.preset, **{**job.overrides, "seed": job.seed})
    ds = read_dataset(job.dataset)
    ds = relabel(ds, job.row.reward_overrides)  # amadp:reward.capture=...: the same episodes, relabelled
    run = folder / "run"
    algo.train(ds, cfg, run, target=job.target, progress=job.progress, stop_after=job.stop_after)
    timing = {"train_time_s": json.loads((run / "train_time.json").read_text())["wall_time_s_total"]}
    write_json(folder / "timing.json", timing)
    if job.stop_after is not None:  # an interruption, for tests: leave the stage unfinished
        return {"interrupted": True}
    metrics, _ = evaluate_run(run, job.episodes, job.eval_seed, job.target, out=folder / "eval", figures=False,
                              snapshot=folder / snapshot.FILENAME)
    curve = RunLogger(run).read("eval/success_rate")
    done = mark_done(folder, {"algorithm": str(job.row), "seed": job.seed, "metrics": metrics,
                              "curve": curve, "eval_dir": str(folder / "eval"), **timing})
    if job.guard:  # its +guard row, while this worker holds the run
        evaluate_guarded(job.guard)
    return done


def evaluate_guarded(job: GuardJob) -> dict:
    """Evaluate a finished training stage's run again: inside the covert guard (a ``+guard`` row)
    and/or with the sampling options of an ``@`` row."""
    folder = Path(job.dir)
    if (done := read_done(folder)) is not None:
        return done
    trained = read_done(Path(job.train_dir))
    if trained is None:
        raise RuntimeError(f"training stage {job.train_dir} has not finished; rerun reproduce")
    set_threads(job.threads)
    sampling = {"plan_options": job.plan_options} if job.plan_options else {}
    metrics, _ = evaluate_run(Path(job.train_dir) / "run", job.episodes, job.eval_seed, job.target,
                              out=folder / "eval", figures=False, guard=job.guard, guard_options=job.guard_options,
                              env_overrides=job.env_overrides, snapshot=folder / snapshot.FILENAME, **sampling)
    return mark_done(folder, {"algorithm": str(job.row), "seed": job.seed, "metrics": metrics,
                              "curve": trained["curve"], "train_time_s": trained["train_time_s"],
                              "eval_dir": str(folder / "eval"), **({"setting": job.setting} if job.setting else {})})


def evaluate_reference(job: ReferenceJob) -> dict:
    """Score a scripted hunter controller (the dataset's behaviour policies) with the same evaluator."""
    folder = Path(job.dir)
    setting = {"setting": job.setting} if job.setting else {}
    if (done := read_done(folder)) is not None:
        return {**done, "eval_dir": str(folder / "eval"), **setting}
    policy = guarded(make_hunter_policy(job.row.learner, job.env), "covert" if job.row.guarded else None,
                     **job.guard_options)
    extra = {"env_overrides": list(job.env_overrides)} if job.env_overrides else None
    metrics, _ = evaluate_policy(policy, job.episodes, job.eval_seed, job.target, folder / "eval", figures=False,
                                 extra=extra, snapshot=folder / snapshot.FILENAME)
    return mark_done(folder, {"algorithm": str(job.row), "metrics": metrics, "eval_dir": str(folder / "eval"),
                              **setting})
