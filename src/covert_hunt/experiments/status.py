"""``covert-hunt reproduce --status``: what of a plan is done in an output folder, what is left, and
the job time the rest will take, estimated from the stages already finished there.

Nothing is run or written (the folder may be in use by a running pipeline). A pending stage's
estimate is the median job time of the finished stages of the same learner and kind (training
with its evaluation; ``+guard``; an ``@`` row; a harder setting), scaled by what a training still
has to do. Where that learner has none of that kind yet, the nearest stand-in: for an ``@`` row or
a harder setting the learner's own final evaluation (the same episodes played again), for a
guarded ``@`` row its ``+guard`` evaluation, and otherwise the same (then the stand-in's) kind of
the learners of its family (the diffusion planners, or the others). What has no stand-in either is counted apart.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from statistics import median

from covert_hunt.experiments import ledger
from covert_hunt.experiments.plan import Plan, TrainJob
from covert_hunt.experiments.reproduce import planned_jobs
from covert_hunt.experiments.stages import read_done
from covert_hunt.learn.registry import plans


def _kind(job) -> str:
    if isinstance(job, TrainJob):
        return "train"
    if job.setting:
        return f"setting {job.setting}"
    if job.plan_options:
        return "sampling+guard" if job.guard == "covert" else "sampling"
    return "guard"


def _job_time(job, done: dict) -> float:
    """Seconds of one finished stage: a training job's training plus its evaluation."""
    wall = float(done.get("metrics", {}).get("wall_time_s") or 0.0)
    return wall + float(done.get("train_time_s") or 0.0) if isinstance(job, TrainJob) else wall


def _trained_share(job: TrainJob) -> float:
    """The part of a training job still to do, from its checkpointed progress (1 if none)."""
    try:
        progress = json.loads(Path(job.progress_file).read_text())
        return max(0.0, 1.0 - progress["step"] / progress["train_steps"])
    except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
        return 1.0


def plan_status(plan: Plan, out: str | Path, continue_from: str | Path | None = None) -> dict:
    """Per row (in the plan's order): stages done and in all, job time spent, estimated left. With
    ``continue_from``, a stage its ledger holds counts as done, with the job time it took there."""
    _, train_jobs, _ = planned_jobs(plan, Path(out), plan.target)
    published = ledger.read(continue_from) if continue_from is not None else {}
    stages: list[tuple[str, str, object]] = []  # (row, learner, job)
    for job in train_jobs:
        stages.append((str(job.row), job.row.learner, job))
        for extra in ([job.guard] if job.guard else []) + list(job.variants or []):
            label = str(extra.row) + (f" [{extra.setting}]" if extra.setting else "")
            stages.append((label, job.row.learner, extra))
    finished = {id(job): done for _, _, job in stages
                if (done := read_done(Path(job.dir)) or published.get(Path(job.dir).name)) is not None}
    spent = defaultdict(list)
    for _, learner, job in stages:
        if id(job) in finished:
            done = finished[id(job)]
            spent[(learner, _kind(job))].append(_job_time(job, done))
            if isinstance(job, TrainJob):  # its final evaluation alone: the stand-in for re-evaluations
                spent[(learner, "evaluate")].append(float(done.get("metrics", {}).get("wall_time_s") or 0.0))

    def estimate(learner: str, kind: str) -> float | None:
        stand_ins = {"sampling": ["evaluate"], "sampling+guard": ["guard"]}.get(kind, [])
        if kind.startswith("setting"):
            stand_ins = ["evaluate"]
        for key in [(learner, kind), *((learner, k) for k in stand_ins)]:
            if spent[key]:
                return median(spent[key])
        for want in (kind, *stand_ins):
            family = [t for (name, k), times in spent.items() if k == want and plans(name) == plans(learner)
                      for t in times]
            if family:
                return median(family)
        return None

    rows: dict[str, dict] = {}
    for label, learner, job in stages:
        row = rows.setdefault(label, {"row": label, "stages": 0, "done": 0, "spent_s": 0.0, "left_s": 0.0,
                                      "unestimated": 0})
        row["stages"] += 1
        if id(job) in finished:
            row["done"] += 1
            row["spent_s"] += _job_time(job, finished[id(job)])
        elif (each := estimate(learner, _kind(job))) is not None:
            row["left_s"] += (_trained_share(job) if isinstance(job, TrainJob) else 1.0) * each
        else:
            row["unestimated"] += 1
    table = list(rows.values())
    total = {key: sum(r[key] for r in table) for key in ("stages", "done", "spent_s", "left_s", "unestimated")}
    return {"rows": table, "total": total}


def format_status(status: dict, workers: int) -> str:
    def hours(s):
        return f"{s / 3600:.1f} h"

    width = max(len(r["row"]) for r in status["rows"])
    lines = [f"{'row':<{width}} {'done':>7} {'job time':>9} {'left (est.)':>12}"]
    for r in status["rows"]:
        left = hours(r["left_s"]) + (f" + {r['unestimated']} ?" if r["unestimated"] else "")
        lines.append(f"{r['row']:<{width}} {r['done']:>3}/{r['stages']:<3} {hours(r['spent_s']):>9} "
                     f"{'—' if r['done'] == r['stages'] else left:>12}")
    t = status["total"]
    lines.append(f"{t['done']} of {t['stages']} stages done ({hours(t['spent_s'])} of job time); left: "
                 f"{hours(t['left_s'])} of job time estimated, about {hours(t['left_s'] / max(workers, 1))} on "
                 f"{workers} worker(s)" + (f", and {t['unestimated']} stages of kinds not yet timed here"
                                           if t["unestimated"] else ""))
    return "\n".join(lines)

