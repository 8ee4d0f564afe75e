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
from dataclasses import asdict, replace
from pathlib import Path

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.evaluation.compare import load_outcomes
from covert_hunt.experiments import jobs, ledger, report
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
              stop_after: int | None = None, report_only: bool = False, threads: int | None = None,
              continue_from: str | Path | None = None) -> dict:
    """Run (or resume) the plan in ``out``; returns the results. ``stop_after`` trains every job
    only that far and stops, as a kill would (for tests of resumption). ``report_only`` trains
    nothing: it reports the jobs that have finished (while others may still be running) and lists
    the missing ones. ``threads``: torch threads per job (default 2 in-process, 1 per Ray worker).
    ``continue_from``: a published folder whose ledger (:mod:`~covert_hunt.experiments.ledger`)
    supplies every stage it holds, so only the rest runs here."""
    if threads is not None and threads < 1:
        raise ConfigError(f"--threads must be >= 1, got {threads}")
    out = Path(out)
    # one pipeline per output folder: a second would write the same stages and temporary files
    # (a report of what has finished reads beside a running pipeline)
    lock = nullcontext() if report_only else folder_lock(out, "running a reproduction into", name=".reproduce.lock")
    with lock:
        return _reproduce(plan, out, workers, address, retrain_evader, progress, publish, stop_after, report_only,
                          threads, continue_from)


def _extras(job: TrainJob) -> list[GuardJob]:
    """The evaluations of a training job's run beyond its own: its +guard, @ and setting rows."""
    return ([job.guard] if job.guard else []) + list(job.variants or [])


def _reproduce(plan: Plan, out: Path, workers: int, address: str | None, retrain_evader: bool, progress: bool,
               publish, stop_after: int | None, report_only: bool, threads: int | None, continue_from) -> dict:
    start = time.perf_counter()
    _check_algorithms(plan)
    for trained in _trained_rows(plan):  # every variant's options, now
        _resolved_config(plan, trained, _overrides(plan, trained), 0)
    if publish is not None and Path(publish).exists() and not Path(publish).is_dir():
        raise ConfigError(f"--publish '{publish}' is a file; pass a folder (e.g. docs) to publish results.md into")
    published = ledger.read(continue_from) if continue_from is not None else {}
    out.mkdir(parents=True, exist_ok=True)  # a report of a ledger alone starts from no folder
    write_json(out / "plan.json", plan.to_dict())
    env_cfg, target = plan.env_config, plan.target
    if retrain_evader:
        target = _retrained_evader(plan, env_cfg, out, progress)
    in_process = workers <= 1 and address is None
    if threads is None:
        threads = 2 if in_process else 1  # parallel workers get one core each
    ds_job, train_jobs, ref_jobs = planned_jobs(plan, out, target, threads, stop_after, progress and in_process)

    def has(job) -> bool:
        return Path(job.dir).name in published or read_done(Path(job.dir)) is not None

    # a run is trained only where one of its rows is in neither this folder nor the ledger, and its
    # worker evaluates the +guard row right after only where that row is not published either
    to_train = [replace(job, guard=job.guard if job.guard and not has(job.guard) else None)
                for job in train_jobs if not all(has(j) for j in [job, *_extras(job)])]
    if report_only and not any(has(job) for job in train_jobs):
        raise ConfigError(f"no finished training job in '{out}' to report; run without --report-only first")
    dataset = _dataset(ds_job, continue_from if published else None, needed=bool(to_train) and not report_only)
    if not report_only:
        run_jobs(jobs.train_and_evaluate, to_train, workers, address, progress=progress, desc="train + evaluate")
    if stop_after is not None:
        return {"interrupted": True}
    # left to do here: the @ rows and the +guard rows of stages trained before their row was asked for
    pending = [g for job in train_jobs if read_done(Path(job.dir)) is not None for g in _extras(job) if not has(g)]
    if pending and not report_only:
        run_jobs(jobs.evaluate_guarded, pending, workers, address, progress=progress,
                 desc="evaluate + guard / sampling options")
    run_jobs(jobs.evaluate_reference, [r for r in ref_jobs if not has(r)], workers=1, progress=progress,
             desc="references")
    trained, missing = _records([s for job in train_jobs for s in [job, *_extras(job)]], published)
    references, missing_refs = _records(ref_jobs, published)
    session = {"wall_time_s_this_session": time.perf_counter() - start, "workers": workers,
               "missing": missing + missing_refs, "ledger": _checked(trained + references, published, continue_from)}
    results = report.write_report(plan, dataset, trained, references, out, session)
    if publish is not None:
        report.publish(out, publish)
        ledger.write(publish, [r for r in trained + references if "outcomes" in r],
                     {"stage": Path(ds_job.dir).name, "card": dataset["card"]})
    if not session["missing"]:
        mark_done(out / "stages", {"results": str(out / "results.json")})
    return results


def _dataset(job: DatasetJob, continue_from, needed: bool) -> dict:
    """The dataset stage's record: collected (or found) here, or, where nothing is left to train
    (or only a report is asked for), the published one of the same stage."""
    if not needed and read_done(Path(job.dir)) is None and continue_from:
        record = ledger.read_dataset(continue_from)
        if record is not None and record.get("stage") == Path(job.dir).name:
            return record
    return jobs.collect_dataset(job)


def _records(stage_jobs: list, published: dict) -> tuple[list[dict], list[str]]:
    """Every stage's done-record with its ``stage`` name and ``outcomes`` (this folder's where it
    finished here, else the ledger's), and the names of the stages in neither."""
    records, missing = [], []
    for job in stage_jobs:
        name = Path(job.dir).name
        done = read_done(Path(job.dir))
        if done is None:
            if name in published:
                records.append(published[name])
            else:
                missing.append(job.name)
            continue
        record = {**done, "stage": name, "eval_dir": str(Path(job.dir) / "eval")}  # the folder may have moved
        if isinstance(job, ReferenceJob) and job.setting:
            record["setting"] = job.setting
        try:
            record["outcomes"] = load_outcomes(record["eval_dir"])
        except ConfigError:
            pass  # reported from its metrics alone, as before the ledger
        records.append(record)
    return records, missing


def _checked(records: list[dict], published: dict, continue_from) -> dict | None:
    """What the ledger gave the table, and whether the stages rerun beside their entries agree."""
    if continue_from is None:
        return None
    used = sum("published" in r for r in records)
    rerun = [r for r in records if "published" not in r and r["stage"] in published and "outcomes" in r]
    differ = [r["stage"] for r in rerun if not ledger.agreement(r["outcomes"], published[r["stage"]]["outcomes"])]
    return {"from": str(continue_from), "used": used, "checked": len(rerun), "differ": differ}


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
