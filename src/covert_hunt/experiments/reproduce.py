"""``covert-hunt reproduce``: section IV of the paper as one resumable pipeline.

Stages, each cached by the hash of its config (``OUT/stages/NAME-HASH``): the target's evader
(shipped, or retrained), the offline dataset, one job per (algorithm, seed) that trains with
periodic success-rate evaluation and then evaluates the final policy, the scripted reference
controllers, and the report (table, figures, ``results.md``). Kill it anywhere and rerun the same
command: finished stages are skipped, an interrupted training resumes from its checkpoint.
"""

from __future__ import annotations

import hashlib
import time
from contextlib import nullcontext
from dataclasses import asdict
from pathlib import Path

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.experiments import jobs, report
from covert_hunt.experiments.plan import DatasetJob, GuardJob, Plan, ReferenceJob, TrainJob
from covert_hunt.experiments.runner import run_jobs
from covert_hunt.experiments.stages import config_hash, mark_done, read_done, stage_dir
from covert_hunt.files import folder_lock
from covert_hunt.jsonio import write_json
from covert_hunt.learn.configs import added_options, flat_config, option_defaults
from covert_hunt.learn.evader_ddpg import EvaderTrainConfig, train_evader
from covert_hunt.learn.registry import learner, plans
from covert_hunt.policies.ddpg_evader import shipped_weights
from covert_hunt.policies.guard_config import GUARD_REVISION, NOISY_REVISION
from covert_hunt.rows import Row
from covert_hunt.world.seeding import SEED_SCHEME


def reproduce(plan: Plan, out: str | Path, workers: int = 1, address: str | None = None,
              retrain_evader: bool = False, progress: bool = True, publish: str | Path | None = None,
              stop_after: int | None = None, report_only: bool = False, threads: int | None = None) -> dict:
    """Run (or resume) the plan in ``out``; returns the results. ``stop_after`` trains every job
    only that far and stops, as a kill would (for tests of resumption). ``report_only`` trains
    nothing: it reports the jobs that have finished (while others may still be running) and lists
    the missing ones. ``threads``: torch threads per job (default 2 in-process, 1 per Ray worker)."""
    if threads is not None and threads < 1:
        raise ConfigError(f"--threads must be >= 1, got {threads}")
    out = Path(out)
    # one pipeline per output folder: a second would write the same stages and temporary files
    # (a report of what has finished reads beside a running pipeline)
    lock = nullcontext() if report_only else folder_lock(out, "running a reproduction into", name=".reproduce.lock")
    with lock:
        return _reproduce(plan, out, workers, address, retrain_evader, progress, publish, stop_after, report_only,
                          threads)


def _reproduce(plan: Plan, out: Path, workers: int, address: str | None, retrain_evader: bool, progress: bool,
               publish, stop_after: int | None, report_only: bool, threads: int | None) -> dict:
    start = time.perf_counter()
    _check_algorithms(plan)
    for trained in _trained_rows(plan):  # every variant's options, now
        _resolved_config(plan, trained, _overrides(plan, trained), 0)
    if publish is not None and Path(publish).exists() and not Path(publish).is_dir():
        raise ConfigError(f"--publish '{publish}' is a file; pass a folder (e.g. docs) to publish results.md into")
    write_json(out / "plan.json", plan.to_dict())
    env_cfg, target = plan.env_config, plan.target
    if retrain_evader:
        target = _retrained_evader(plan, env_cfg, out, progress)
    in_process = workers <= 1 and address is None
    if threads is None:
        threads = 2 if in_process else 1  # parallel workers get one core each
    ds_job, train_jobs, ref_jobs = planned_jobs(plan, out, target, threads, stop_after, progress and in_process)
    dataset = jobs.collect_dataset(ds_job)

    if report_only:
        finished = [(job, read_done(Path(job.dir))) for job in train_jobs]
        trained = [done for _, done in finished if done is not None]
        missing = [job.name for job, done in finished if done is None]
        if not trained:
            raise ConfigError(f"no finished training job in '{out}' to report; run without --report-only first")
    else:
        trained = run_jobs(jobs.train_and_evaluate, train_jobs, workers, address, progress=progress,
                           desc="train + evaluate")
        missing = []
    if stop_after is not None:
        return {"interrupted": True}
    guard_jobs = [g for job in train_jobs if read_done(Path(job.dir)) is not None
                  for g in ([job.guard] if job.guard else []) + (job.variants or [])]
    # the training jobs evaluated their +guard rows; left to do here are the @ rows and the +guard
    # rows of stages trained before their row was asked for
    pending = [g for g in guard_jobs if read_done(Path(g.dir)) is None]
    if pending and not report_only:
        run_jobs(jobs.evaluate_guarded, pending, workers, address, progress=progress,
                 desc="evaluate + guard / sampling options")
    trained += [done for g in guard_jobs if (done := read_done(Path(g.dir))) is not None]
    references = run_jobs(jobs.evaluate_reference, ref_jobs, workers=1, progress=progress, desc="references")
    session = {"wall_time_s_this_session": time.perf_counter() - start, "workers": workers, "missing": missing}
    results = report.write_report(plan, dataset, trained, references, train_jobs, out, session)
    if publish is not None:
        report.publish(out, publish)
    if not missing:
        mark_done(out / "stages", {"results": str(out / "results.json")})
    return results


def planned_jobs(plan: Plan, out: Path, target: str, threads: int = 1, stop_after: int | None = None,
                 progress: bool = False) -> tuple[DatasetJob, list[TrainJob], list[ReferenceJob]]:
    """Every job of the plan in ``out`` (the dataset's, each training's with its evaluations, the
    references'), done or not; nothing is run or written."""
    env, evader = plan.env_config.to_dict(), target_identity(target)
    ds_key = {**asdict(plan.dataset), "env": env, **evader, "seed_scheme": SEED_SCHEME}
    ds_dir = stage_dir(out, "dataset", ds_key)
    train_jobs = _train_jobs(plan, ds_key, str(ds_dir / "dataset.h5"), evader, target, out, threads, stop_after,
                             progress)
    return DatasetJob(ds_key, str(ds_dir)), train_jobs, _reference_jobs(plan, env, evader, target, out)


def _trained_rows(plan: Plan) -> list[Row]:
    """The training runs the plan's rows evaluate, each once, the slow diffusion learners first (so
    parallel workers finish together)."""
    trained = list(dict.fromkeys(row.trained for row in plan.algorithms))
    return sorted(trained, key=lambda row: not plans(row.learner))


def _train_jobs(plan: Plan, ds_key: dict, dataset: str, evader: dict, target: str, out: Path, threads: int,
                stop_after: int | None, progress: bool) -> list[TrainJob]:
    """One job per (learner, seed), each with its ``+guard`` evaluation where the plan asks for it."""
    made = []
    for trained in _trained_rows(plan):
        for seed in range(plan.seeds_of(trained)):
            overrides = _overrides(plan, trained)
            key = {"algorithm": str(trained), "preset": plan.algo_preset, "overrides": overrides,
                   "config": _resolved_config(plan, trained, overrides, seed), "seed": seed,
                   "dataset_hash": config_hash(ds_key), **evader, "episodes": plan.episodes, "eval_seed": 0,
                   "split": "test"}
            folder = stage_dir(out, f"train-{trained.slug}-s{seed}", key)
            job = TrainJob(key, name=f"{trained}/seed{seed}", dir=str(folder), row=trained,
                           preset=plan.algo_preset, overrides=overrides, seed=seed, dataset=dataset,
                           target=target, episodes=plan.episodes, threads=threads, stop_after=stop_after,
                           progress=progress,
                           progress_file=str(folder / "run" / "progress.json"))  # loop.PROGRESS_FILE
            guarded = trained.with_guard()
            if guarded in plan.algorithms:
                gkey = {"train": key, "guard": "covert", **_guard_key(plan)}
                job.guard = GuardJob(gkey, name=f"{guarded}/seed{seed}",
                                     dir=str(stage_dir(out, f"guard-{trained.slug}-s{seed}", gkey)),
                                     row=guarded, seed=seed, train_dir=job.dir,
                                     episodes=plan.episodes, target=target, guard_options=plan.guard_options,
                                     threads=threads)
            job.variants = [_variant_job(plan, row, key, job, target, out, threads) for row in plan.algorithms
                            if row.sampling and row.trained == trained]
            job.variants += _setting_jobs(plan, trained, key, job, target, out, threads)
            made.append(job)
    return made


def _variant_job(plan: Plan, row: Row, train_key: dict, job: TrainJob, target: str, out: Path,
                 threads: int) -> GuardJob:
    """An ``@`` row of a training job: its run evaluated with the row's sampling options."""
    guard = "covert" if row.guarded else "none"
    key = {"train": train_key, "plan_options": row.sampling_options, "guard": guard,
           **(_guard_key(plan) if row.guarded else {})}
    return GuardJob(key, name=f"{row}/seed{job.seed}",
                    dir=str(stage_dir(out, f"eval-{row.slug}-s{job.seed}", key)),
                    row=row, seed=job.seed, train_dir=job.dir, episodes=plan.episodes, target=target,
                    guard_options=plan.guard_options if row.guarded else {}, threads=threads,
                    guard=guard, plan_options=row.sampling_options)


def _guard_key(plan: Plan) -> dict:
    """What a guarded stage's result depends on beyond its policy: the guard's options and revisions
    (the noisy revision only where the target is sensed with noise, so a change to the noise filter
    re-evaluates those stages alone)."""
    key = {"guard_options": plan.guard_options, "guard_revision": GUARD_REVISION}
    if plan.env_config.sensing.target_noise > 0:
        key["noisy_revision"] = NOISY_REVISION
    return key


def _reference_jobs(plan: Plan, env: dict, evader: dict, target: str, out: Path) -> list[ReferenceJob]:
    """One evaluation of each scripted reference controller (guarded or not)."""
    ref_jobs = []
    for row in plan.references:
        key = {"hunters": str(row), "env": env, **evader, "episodes": plan.episodes, "eval_seed": 0,
               "split": "test", "seed_scheme": SEED_SCHEME}
        if row.guarded:
            key.update(_guard_key(plan))
        ref_jobs.append(ReferenceJob(key, name=str(row), dir=str(stage_dir(out, f"reference-{row}", key)),
                                     row=row, episodes=plan.episodes, target=target,
                                     guard_options=key.get("guard_options", {})))
        if row.guarded:
            continue
        for name, overrides in plan.settings.items():  # the harder settings, unguarded rows only
            skey = {**key, "setting": name, "setting_overrides": list(overrides)}
            ref_jobs.append(ReferenceJob(skey, name=f"{row} [{name}]",
                                         dir=str(stage_dir(out, f"reference-{row}-{name}", skey)),
                                         row=row, episodes=plan.episodes, target=target,
                                         setting=name, env_overrides=list(overrides)))
    return ref_jobs


def _setting_jobs(plan: Plan, row: Row, train_key: dict, job: TrainJob, target: str, out: Path,
                  threads: int) -> list[GuardJob]:
    """A training job's run scored again in each of the plan's harder settings (unguarded)."""
    made = []
    for name, overrides in plan.settings.items():
        key = {"train": train_key, "guard": "none", "setting": name, "setting_overrides": list(overrides)}
        made.append(GuardJob(key, name=f"{row} [{name}]/seed{job.seed}",
                             dir=str(stage_dir(out, f"setting-{row.slug}-{name}-s{job.seed}", key)),
                             row=row, seed=job.seed, train_dir=job.dir, episodes=plan.episodes, target=target,
                             guard_options={}, threads=threads, guard="none", setting=name,
                             env_overrides=list(overrides)))
    return made


def target_identity(target: str) -> dict:
    """What a stage depends on of the target: its name and, for a DDPG evader, the SHA-256 of its
    weights, so that shipping or retraining an evader invalidates every stage played against it."""
    if target != "ddpg" and not target.startswith("ddpg:"):
        return {"target": target}
    path = Path(target.split(":", 1)[1]) if ":" in target else shipped_weights()
    if not path.is_file():
        raise ConfigError(f"evader weights '{path}' not found; train them with `covert-hunt train-evader`")
    return {"target": target, "target_sha256": hashlib.sha256(path.read_bytes()).hexdigest()[:16]}


def _resolved_config(plan: Plan, trained: Row, overrides: dict, seed: int) -> dict:
    """The learner's full hyper-parameters, defaults included: a changed default is a new stage.
    An option added after stages were written (``ADDED_OPTIONS``) that sits at the value it had
    before it existed, unasked, is left out: it changes nothing trained, so finished stages stay."""
    cfg = learner(trained.learner).make_config(plan.algo_preset, **overrides, seed=seed)
    legacy = {k: v for k, v in added_options(type(cfg)).items() if k not in overrides}
    return {k: v for k, v in flat_config(cfg).items() if k not in legacy or legacy[k] != v}


def _overrides(plan: Plan, trained: Row) -> dict:
    """Overrides that apply to this learner (diffusion-only options are not given to MLP learners),
    then the variant's own (``amadp:attention=off``), which win."""
    known = set(option_defaults(learner(trained.learner).config))
    return {**{k: v for k, v in plan.algo_overrides.items() if k in known}, **trained.training_options}


def _check_algorithms(plan: Plan) -> None:
    """Fail in one line before any work if an override is unknown to every learner."""
    known = set()
    for row in plan.algorithms:
        known |= set(option_defaults(learner(row.learner).config))
    bad = sorted(set(plan.algo_overrides) - known)
    if bad:
        raise ConfigError(f"option(s) {bad} belong to none of {[str(r) for r in plan.algorithms]}; check the "
                          "spelling")


def _retrained_evader(plan: Plan, env_cfg: EnvConfig, out: Path, progress: bool) -> str:
    """Retrain the DDPG evader as a cached stage; the target that plays it."""
    key = {**asdict(plan.evader), "env": env_cfg.to_dict()}
    folder = stage_dir(out, "evader", key)
    if (done := read_done(folder)) is None:
        weights = train_evader(env_cfg, EvaderTrainConfig(steps=plan.evader.steps, seed=plan.evader.seed), folder,
                               progress=progress)
        done = mark_done(folder, {"weights": str(weights)})
    return f"ddpg:{done['weights']}"
