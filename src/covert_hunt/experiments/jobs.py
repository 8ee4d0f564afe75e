"""The units of work of a reproduction. Each is a plain function of a JSON-able spec, so it runs
the same in-process or as a Ray task on any node, and each is idempotent: it returns the cached
result of a finished stage and resumes an unfinished one from its checkpoint."""

from __future__ import annotations

import json
import time
from pathlib import Path

from covert_hunt.experiments.stages import mark_done, read_done


def collect_dataset(spec: dict) -> dict:
    """Collect the offline dataset (written atomically, so an interrupted one is simply redone)."""
    from covert_hunt.config import EnvConfig
    from covert_hunt.data.collect import collect_to_file

    folder = Path(spec["dir"])
    if (done := read_done(folder)) is not None:
        return {**done, "path": str(folder / "dataset.h5")}  # the folder may have moved since
    start = time.perf_counter()
    path = folder / "dataset.h5"
    folder.mkdir(parents=True, exist_ok=True)
    # a file without done.json is from a session killed after the rename: rewrite it
    card = collect_to_file(EnvConfig.from_dict(spec["env"]), spec["tier"], spec["episodes"], spec["seed"], path,
                           target=spec["target"], overwrite=True)
    card.pop("collection_wall_time_s")
    return mark_done(folder, {"path": str(path), "card": card, "wall_time_s": time.perf_counter() - start})


def train_and_evaluate(spec: dict) -> dict:
    """Train one algorithm with one seed (resuming any checkpoint), then evaluate it.

    ``train_time_s`` adds up the wall time of every session that trained this stage (time spent
    in a session that was killed before its next checkpoint is lost with the work)."""
    from covert_hunt.data.schema import read_dataset
    from covert_hunt.learn.common import RunLogger
    from covert_hunt.learn.registry import evaluate_run, learner, parse_variant
    from covert_hunt.threads import set_threads

    folder = Path(spec["dir"])
    if (done := read_done(folder)) is not None:
        if spec.get("guard_stage"):
            evaluate_guarded(spec["guard_stage"])
        return done
    set_threads(spec.get("threads", 1))
    algo = learner(parse_variant(spec["algorithm"])[0])  # the variant's options are in spec["overrides"]
    cfg = algo.make_config(spec["preset"], **{**spec["overrides"], "seed": spec["seed"]})
    ds = read_dataset(spec["dataset"])
    run = folder / "run"
    timing_path = folder / "timing.json"
    timing = json.loads(timing_path.read_text()) if timing_path.exists() else {"train_time_s": 0.0}
    start = time.perf_counter()
    algo.train(ds, cfg, run, target=spec["target"], progress=spec.get("progress", False),
               stop_after=spec.get("stop_after"))
    timing["train_time_s"] += time.perf_counter() - start
    timing_path.write_text(json.dumps(timing))
    if spec.get("stop_after") is not None:  # an interruption, for tests: leave the stage unfinished
        return {"interrupted": True}
    metrics, _ = evaluate_run(run, spec["episodes"], spec["eval_seed"], spec["target"], out=folder / "eval",
                              figures=False)
    curve = RunLogger(run).read("eval/success_rate")
    done = mark_done(folder, {"algorithm": spec["algorithm"], "seed": spec["seed"], "metrics": metrics,
                              "curve": curve, "eval_dir": str(folder / "eval"), **timing})
    if spec.get("guard_stage"):  # its +guard row, while this worker holds the run
        evaluate_guarded(spec["guard_stage"])
    return done


def evaluate_guarded(spec: dict) -> dict:
    """Evaluate a finished training stage's run inside the covert guard (a ``+guard`` row)."""
    from covert_hunt.learn.registry import evaluate_run
    from covert_hunt.threads import set_threads

    folder = Path(spec["dir"])
    if (done := read_done(folder)) is not None:
        return done
    trained = read_done(Path(spec["train_dir"]))
    if trained is None:
        raise RuntimeError(f"training stage {spec['train_dir']} has not finished; rerun reproduce")
    set_threads(spec.get("threads", 1))
    metrics, _ = evaluate_run(Path(spec["train_dir"]) / "run", spec["episodes"], spec["eval_seed"], spec["target"],
                              out=folder / "eval", figures=False, guard="covert",
                              guard_options=spec["guard_options"])
    return mark_done(folder, {"algorithm": spec["algorithm"], "seed": spec["seed"], "metrics": metrics,
                              "curve": trained["curve"], "train_time_s": trained["train_time_s"],
                              "eval_dir": str(folder / "eval")})


def evaluate_reference(spec: dict) -> dict:
    """Score a scripted hunter controller (the dataset's behaviour policies) with the same evaluator."""
    from covert_hunt.config import EnvConfig
    from covert_hunt.evaluation.evaluate import evaluate_policy
    from covert_hunt.learn.registry import split_guard
    from covert_hunt.policies import make_hunter_policy
    from covert_hunt.policies.guard import guarded

    folder = Path(spec["dir"])
    if (done := read_done(folder)) is not None:
        return {**done, "eval_dir": str(folder / "eval")}
    cfg = EnvConfig.from_dict(spec["env"])
    name, guard = split_guard(spec["hunters"])
    policy = guarded(make_hunter_policy(name, cfg), "covert" if guard else None, **spec.get("guard_options", {}))
    metrics, _ = evaluate_policy(policy, spec["episodes"], spec["eval_seed"], spec["target"], folder / "eval",
                                 figures=False)
    return mark_done(folder, {"algorithm": spec["hunters"], "metrics": metrics, "eval_dir": str(folder / "eval")})
