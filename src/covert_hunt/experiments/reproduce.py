"""``covert-hunt reproduce``: section IV of the paper as one resumable pipeline.

Stages, each cached by the hash of its config (``OUT/stages/NAME-HASH``): the target's evader
(shipped, or retrained), the offline dataset, one job per (algorithm, seed) that trains with
periodic success-rate evaluation and then evaluates the final policy, the scripted reference
controllers, and the report (table, figures, ``results.md``). Kill it anywhere and rerun the same
command: finished stages are skipped, an interrupted training resumes from its checkpoint.
"""

from __future__ import annotations

import time
from contextlib import nullcontext
from dataclasses import asdict
from pathlib import Path

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.experiments import jobs
from covert_hunt.experiments.plan import (
    DatasetJob,
    DatasetSpec,
    EvaderSpec,
    GuardJob,
    Plan,
    ReferenceJob,
    TrainJob,
)
from covert_hunt.experiments.runner import run_jobs
from covert_hunt.experiments.stages import config_hash, mark_done, read_done, stage_dir
from covert_hunt.files import folder_lock
from covert_hunt.jsonio import write_json
from covert_hunt.learn.registry import (
    ALGORITHMS,
    SAMPLING_MARK,
    parse_variant,
    split_guard,
    split_sampling,
    trained_name,
    with_guard,
)
from covert_hunt.policies.guard import GUARD_REVISION, NOISY_REVISION
from covert_hunt.world.seeding import SEED_SCHEME

PRESETS = {
    # Table I for every learner, the mixed dataset of docs/datasets.md, 200 test episodes, 5 seeds.
    "paper": {"env": [], "dataset": {"tier": "mixed", "episodes": 400, "seed": 0}, "algo_preset": "paper",
              "episodes": 200, "seeds": 5,
              "algorithms": [*ALGORITHMS, "bc:top_fraction=0.8",  # %BC: the floor of docs/baselines.md
                             "bc:min_covert_share=0.8",  # BC on the covert-seeking episodes
                             # the same planner runs executed as the paper's: the learned inverse
                             # dynamics on unguided plans
                             "amadp@inverse_model=learned,covert_guidance=0",
                             "madiff@inverse_model=learned,covert_guidance=0"],
              # claim 3, the attention ablation: rows of the same table without +guard twins
              "ablations": ["amadp:attention=self", "amadp:attention=off"],
              "references": ["covert", "noisy-covert", "late-covert", "greedy", "random"],  # the mixed tier's
              # off the ceiling: the test episodes again under the ocean current no dataset episode had
              "settings": {"current": ["world.current=true"]},
              "evader": {"steps": 100_000, "seed": 0}, "guard": "covert"},
    # `make demo`: the whole pipeline in about five minutes on two cores, long enough to capture.
    # AMADP as shipped (D-guided plans, the vehicle model) beside the paper's execution (the @ row);
    # guard_rows name rows without their ':' options, so the @ row gets no +guard twin here.
    "demo": {"env": [], "dataset": {"tier": "mixed", "episodes": 200, "seed": 0}, "algo_preset": "demo",
             "episodes": 10, "references": ["covert", "greedy"],
             "algorithms": [*ALGORITHMS, "amadp@inverse_model=learned,covert_guidance=0",
                            "madiff@inverse_model=learned,covert_guidance=0"],
             "evader": {"steps": 2_000, "seed": 0}, "guard": "covert", "guard_rows": ["amadp", "bc", "covert"],
             "settings": {"current": ["world.current=true"]}},
    # The same pipeline in seconds (tests): short episodes, a tiny dataset, a few hundred steps.
    "quick": {"env": ["world.max_steps=120"], "dataset": {"tier": "mixed", "episodes": 16, "seed": 0},
              "algo_preset": "quick", "episodes": 8, "references": ["covert", "greedy"],
              "evader": {"steps": 2_000, "seed": 0}, "guard": "none", "settings": {"current": ["world.current=true"]}},
}


def make_plan(preset: str, seeds: int | None = None, algorithms=None, target: str = "ddpg",
              algo_overrides: dict | None = None, env_overrides: list[str] | None = None,
              episodes: int | None = None, dataset_episodes: int | None = None, guard: str | None = None,
              guard_options: dict | None = None) -> Plan:
    """The resolved experiment: everything that decides its results (and so its stage hashes).

    ``algorithms`` default to the preset's (every learner; the paper preset adds %BC, BC on the
    covert-seeking episodes, the paper's execution of AMADP and the attention ablation).
    ``guard`` (default: the preset's; paper and demo ``covert``) adds a ``+guard`` row for every
    learner and scripted reference: the same policy evaluated inside the covert guard."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown reproduce preset '{preset}'; choose one of {', '.join(PRESETS)}")
    ablations = list(PRESETS[preset].get("ablations", [])) if algorithms is None else []
    if algorithms is None:
        algorithms = PRESETS[preset].get("algorithms", ALGORITHMS)
    if seeds is None:
        seeds = PRESETS[preset].get("seeds", 3)
    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds}")
    for name in [*algorithms, *ablations]:
        parse_variant(name)  # one-line error for an unknown learner or a malformed variant
        _check_sampling_row(name, PRESETS[preset]["algo_preset"])
    base = PRESETS[preset]
    algorithms, references = list(algorithms), list(base["references"])
    if guard is not None:
        from covert_hunt.policies.guard import GUARDS

        if guard not in GUARDS:
            raise ConfigError(f"unknown guard '{guard}'; choose one of {', '.join(GUARDS)}")
    chosen = base["guard"] if guard is None else guard
    if chosen == "covert":  # a +guard row beside each (the preset's guard_rows: those only)
        rows = base.get("guard_rows") if guard is None else None
        algorithms, references = _with_guard_rows(algorithms, rows), _with_guard_rows(references, rows)
    algorithms += ablations
    dataset = DatasetSpec(**{**base["dataset"], **({} if dataset_episodes is None else {"episodes": dataset_episodes})})
    plan = Plan(preset=preset, seeds=seeds, algorithms=tuple(dict.fromkeys(algorithms)),
                references=tuple(dict.fromkeys(references)), target=target,
                env=(*base["env"], *(env_overrides or [])), dataset=dataset, algo_preset=base["algo_preset"],
                algo_overrides=dict(algo_overrides or {}), episodes=base["episodes"] if episodes is None else episodes,
                evader=EvaderSpec(**base["evader"]), guard=chosen, guard_options=dict(guard_options or {}),
                settings={k: list(v) for k, v in base.get("settings", {}).items()})
    _ = plan.env_config  # a bad environment override fails here, in one line
    for overrides in plan.settings.values():
        plan.env_config.override(list(overrides))
    return plan


def _check_sampling_row(name: str, algo_preset: str) -> None:
    """One line, before any work, for an ``@`` row whose options its learner cannot take."""
    from covert_hunt.learn.registry import learner

    if SAMPLING_MARK not in name:
        return
    base, options = parse_variant(name)[0], split_sampling(name)[1]
    module = learner(base)
    if not hasattr(module, "with_sampling_options"):
        raise ConfigError(f"variant '{name}': {base} has no sampling options (the diffusion planners have); "
                          "drop the @ part")
    if not options:
        raise ConfigError(f"variant '{name}': no sampling option after '@', e.g. amadp@inverse_model=vehicle")
    module.with_sampling_options(module.make_config(algo_preset), options, base.upper())


def _with_guard_rows(names: list[str], rows: list[str] | None) -> list[str]:
    """``names`` and, after them, the ``+guard`` row of each unguarded one (of ``rows`` only: row
    names without their ':' options, ``amadp`` for ``amadp:attention=off``; an ``@`` row keeps its
    sampling options, ``amadp@inverse_model=vehicle``)."""
    def row(name: str) -> str:
        head, sep, sampling = name.partition(SAMPLING_MARK)
        return head.partition(":")[0] + sep + sampling

    return [*names, *(with_guard(a) for a in names
                      if not split_guard(a)[1] and (rows is None or row(a) in rows))]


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
    from covert_hunt.experiments import report

    start = time.perf_counter()
    _check_algorithms(plan)
    for algorithm in dict.fromkeys(trained_name(a) for a in plan.algorithms):  # every variant's options, now
        _resolved_config(plan, algorithm, _overrides(plan, algorithm), 0)
    if publish is not None and Path(publish).exists() and not Path(publish).is_dir():
        raise ConfigError(f"--publish '{publish}' is a file; pass a folder (e.g. docs) to publish results.md into")
    write_json(out / "plan.json", plan.to_dict())
    env_cfg, target = plan.env_config, plan.target
    if retrain_evader:
        target = _retrained_evader(plan, env_cfg, out, progress)
    env = env_cfg.to_dict()

    evader = target_identity(target)
    ds_key = {**asdict(plan.dataset), "env": env, **evader, "seed_scheme": SEED_SCHEME}
    dataset = jobs.collect_dataset(DatasetJob(ds_key, str(stage_dir(out, "dataset", ds_key))))

    in_process = workers <= 1 and address is None
    if threads is None:
        threads = 2 if in_process else 1  # parallel workers get one core each
    train_jobs = _train_jobs(plan, ds_key, dataset["path"], evader, target, out, threads, stop_after,
                             progress and in_process)
    ref_jobs = _reference_jobs(plan, env, evader, target, out)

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


def _train_jobs(plan: Plan, ds_key: dict, dataset: str, evader: dict, target: str, out: Path, threads: int,
                stop_after: int | None, progress: bool) -> list[TrainJob]:
    """One job per (learner, seed), each with its ``+guard`` evaluation where the plan asks for it."""
    made = []
    trained_names = list(dict.fromkeys(trained_name(a) for a in plan.algorithms))
    # the slow diffusion learners first, so parallel workers finish together
    for algorithm in sorted(trained_names, key=lambda a: parse_variant(a)[0] not in ("amadp", "madiff")):
        slug = _slug(algorithm)
        for seed in range(plan.seeds):
            overrides = _overrides(plan, algorithm)
            key = {"algorithm": algorithm, "preset": plan.algo_preset, "overrides": overrides,
                   "config": _resolved_config(plan, algorithm, overrides, seed), "seed": seed,
                   "dataset_hash": config_hash(ds_key), **evader, "episodes": plan.episodes, "eval_seed": 0,
                   "split": "test"}
            folder = stage_dir(out, f"train-{slug}-s{seed}", key)
            job = TrainJob(key, name=f"{algorithm}/seed{seed}", dir=str(folder), algorithm=algorithm,
                           preset=plan.algo_preset, overrides=overrides, seed=seed, dataset=dataset,
                           target=target, episodes=plan.episodes, threads=threads, stop_after=stop_after,
                           progress=progress,
                           progress_file=str(folder / "run" / "progress.json"))  # loop.PROGRESS_FILE
            if with_guard(algorithm) in plan.algorithms:
                gkey = {"train": key, "guard": "covert", **_guard_key(plan)}
                job.guard = GuardJob(gkey, name=f"{with_guard(algorithm)}/seed{seed}",
                                     dir=str(stage_dir(out, f"guard-{slug}-s{seed}", gkey)),
                                     algorithm=with_guard(algorithm), seed=seed, train_dir=job.dir,
                                     episodes=plan.episodes, target=target, guard_options=plan.guard_options,
                                     threads=threads)
            job.variants = [_variant_job(plan, row, key, job, target, out, threads) for row in plan.algorithms
                            if SAMPLING_MARK in row and trained_name(row) == algorithm]
            job.variants += _setting_jobs(plan, algorithm, key, job, target, out, threads)
            made.append(job)
    return made


def _variant_job(plan: Plan, row: str, train_key: dict, job: TrainJob, target: str, out: Path,
                 threads: int) -> GuardJob:
    """An ``@`` row of a training job: its run evaluated with the row's sampling options."""
    guarded, options = split_guard(row)[1], split_sampling(row)[1]
    guard = "covert" if guarded else "none"
    key = {"train": train_key, "plan_options": options, "guard": guard,
           **(_guard_key(plan) if guarded else {})}
    return GuardJob(key, name=f"{row}/seed{job.seed}",
                    dir=str(stage_dir(out, f"eval-{_slug(row)}-s{job.seed}", key)),
                    algorithm=row, seed=job.seed, train_dir=job.dir, episodes=plan.episodes, target=target,
                    guard_options=plan.guard_options if guarded else {}, threads=threads,
                    guard=guard, plan_options=options)


def _guard_key(plan: Plan) -> dict:
    """What a guarded stage's result depends on beyond its policy: the guard's options and revisions
    (the noisy revision only where the target is sensed with noise, so a change to the noise filter
    re-evaluates those stages alone)."""
    key = {"guard_options": plan.guard_options, "guard_revision": GUARD_REVISION}
    if float(plan.guard_options.get("target_noise", 0.0)) > 0:
        key["noisy_revision"] = NOISY_REVISION
    return key


def _slug(name: str) -> str:
    """A row's name as a folder name: ``amadp:attention=off`` -> ``amadp-attention-off``."""
    return name.replace(":", "-").replace("=", "-").replace(",", "-").replace(SAMPLING_MARK, "-at-")


def _reference_jobs(plan: Plan, env: dict, evader: dict, target: str, out: Path) -> list[ReferenceJob]:
    """One evaluation of each scripted reference controller (guarded or not)."""
    ref_jobs = []
    for hunters in plan.references:
        key = {"hunters": hunters, "env": env, **evader, "episodes": plan.episodes, "eval_seed": 0,
               "split": "test", "seed_scheme": SEED_SCHEME}
        if split_guard(hunters)[1]:
            key.update(_guard_key(plan))
        ref_jobs.append(ReferenceJob(key, name=hunters, dir=str(stage_dir(out, f"reference-{hunters}", key)),
                                     hunters=hunters, episodes=plan.episodes, target=target,
                                     guard_options=key.get("guard_options", {})))
        if split_guard(hunters)[1]:
            continue
        for name, overrides in plan.settings.items():  # the harder settings, unguarded rows only
            skey = {**key, "setting": name, "setting_overrides": list(overrides)}
            ref_jobs.append(ReferenceJob(skey, name=f"{hunters} [{name}]",
                                         dir=str(stage_dir(out, f"reference-{hunters}-{name}", skey)),
                                         hunters=hunters, episodes=plan.episodes, target=target,
                                         setting=name, env_overrides=list(overrides)))
    return ref_jobs


def _setting_jobs(plan: Plan, row: str, train_key: dict, job: TrainJob, target: str, out: Path,
                  threads: int) -> list[GuardJob]:
    """A training job's run scored again in each of the plan's harder settings (unguarded)."""
    made = []
    for name, overrides in plan.settings.items():
        key = {"train": train_key, "guard": "none", "setting": name, "setting_overrides": list(overrides)}
        made.append(GuardJob(key, name=f"{row} [{name}]/seed{job.seed}",
                             dir=str(stage_dir(out, f"setting-{_slug(row)}-{name}-s{job.seed}", key)),
                             algorithm=row, seed=job.seed, train_dir=job.dir, episodes=plan.episodes, target=target,
                             guard_options={}, threads=threads, guard="none", setting=name,
                             env_overrides=list(overrides)))
    return made


def target_identity(target: str) -> dict:
    """What a stage depends on of the target: its name and, for a DDPG evader, the SHA-256 of its
    weights, so that shipping or retraining an evader invalidates every stage played against it."""
    import hashlib

    from covert_hunt.policies.ddpg_evader import shipped_weights

    if target != "ddpg" and not target.startswith("ddpg:"):
        return {"target": target}
    path = Path(target.split(":", 1)[1]) if ":" in target else shipped_weights()
    if not path.is_file():
        raise ConfigError(f"evader weights '{path}' not found; train them with `covert-hunt train-evader`")
    return {"target": target, "target_sha256": hashlib.sha256(path.read_bytes()).hexdigest()[:16]}


def _resolved_config(plan: Plan, algorithm: str, overrides: dict, seed: int) -> dict:
    """The learner's full hyper-parameters, defaults included: a changed default is a new stage.
    An option added after stages were written (``ADDED_OPTIONS``) that sits at the value it had
    before it existed, unasked, is left out: it changes nothing trained, so finished stages stay."""
    from covert_hunt.learn.common import added_options
    from covert_hunt.learn.registry import learner

    cfg = learner(parse_variant(algorithm)[0]).make_config(plan.algo_preset, **overrides, seed=seed)
    legacy = {k: v for k, v in added_options(type(cfg)).items() if k not in overrides}
    return {k: v for k, v in asdict(cfg).items() if k not in legacy or legacy[k] != v}


def _overrides(plan: Plan, algorithm: str) -> dict:
    """Overrides that apply to this learner (diffusion-only options are not given to MLP learners),
    then the variant's own (``amadp:attention=off``), which win."""
    from covert_hunt.learn.registry import learner

    base, variant = parse_variant(algorithm)
    known = set(learner(base).make_config(plan.algo_preset).__dataclass_fields__)
    bad = sorted(set(variant) - known)
    if bad:
        raise ConfigError(f"variant '{algorithm}': {base} has no option(s) {bad}; check the spelling")
    return {**{k: v for k, v in plan.algo_overrides.items() if k in known}, **variant}


def _check_algorithms(plan: Plan) -> None:
    """Fail in one line before any work if an override is unknown to every learner."""
    from covert_hunt.learn.registry import learner

    known = set()
    for algorithm in plan.algorithms:
        known |= set(learner(parse_variant(algorithm)[0]).make_config(plan.algo_preset).__dataclass_fields__)
    bad = sorted(set(plan.algo_overrides) - known)
    if bad:
        raise ConfigError(f"option(s) {bad} belong to none of {list(plan.algorithms)}; check the spelling")


def _retrained_evader(plan: Plan, env_cfg: EnvConfig, out: Path, progress: bool) -> str:
    """Retrain the DDPG evader as a cached stage; the target that plays it."""
    from covert_hunt.learn.evader_ddpg import EvaderTrainConfig, train_evader

    key = {**asdict(plan.evader), "env": env_cfg.to_dict()}
    folder = stage_dir(out, "evader", key)
    if (done := read_done(folder)) is None:
        weights = train_evader(env_cfg, EvaderTrainConfig(steps=plan.evader.steps, seed=plan.evader.seed), folder,
                               progress=progress)
        done = mark_done(folder, {"weights": str(weights)})
    return f"ddpg:{done['weights']}"
