"""Run independent jobs in-process, on a local Ray instance, or on an existing Ray cluster.

* ``workers == 1`` and no address: in this process, one after another; no Ray is started.
* ``workers > 1``: a private local Ray instance with ``workers`` CPUs whose servers all listen on
  127.0.0.1 only (Ray otherwise binds every interface on Linux; see :func:`_local_ray`), and that
  goes down with this process however it ends (:mod:`~covert_hunt.experiments.reaper`).
* ``address``: connect to a running cluster (``ray start --head`` elsewhere); the package must be
  installed on its nodes and the output folder reachable from them (a shared filesystem).

A job is any picklable object with a ``name`` (the jobs of :mod:`~covert_hunt.experiments.plan`);
one with a ``progress_file`` has its training step reported while it runs on Ray. A job that
raises, or whose worker process dies, is retried up to ``retries`` times; jobs are idempotent and
resume from their checkpoints, so a retry loses at most the work since the last one.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

from covert_hunt.experiments import reaper


def run_jobs(fn: Callable[[Any], dict], specs: list, workers: int = 1, address: str | None = None,
             retries: int = 2, progress: bool = True, desc: str = "jobs") -> list[dict]:
    """``[fn(job) for job in specs]``, in parallel where asked; results in the order of ``specs``."""
    from tqdm import tqdm

    if not specs:
        return []
    bar = tqdm(total=len(specs), desc=desc, unit="job", disable=not progress)
    try:
        if workers <= 1 and address is None:
            return [_with_retries(fn, spec, retries, bar) for spec in specs]
        return _run_on_ray(fn, specs, workers, address, retries, bar)
    finally:
        bar.close()


def _with_retries(fn, spec, retries, bar):
    for attempt in range(retries + 1):
        try:
            result = fn(spec)
            _finished(bar, spec)
            return result
        except Exception as exc:  # noqa: BLE001 - any failure of a job is retried, then re-raised
            if attempt == retries:
                raise
            bar.write(f"job {getattr(spec, 'name', '?')} failed ({exc!r}); retry {attempt + 1} of {retries}")


def _finished(bar, spec) -> None:
    bar.update(1)
    if getattr(spec, "name", None):
        bar.write(f"done: {spec.name}")


def _report_progress(bar, specs, seen: dict) -> None:
    """One line per job whose progress moved since the last report: a training's ``progress_file``
    (written by the training loop at each checkpoint), an evaluation's snapshot progress
    (:func:`covert_hunt.evaluation.snapshot.progress_path` of the stage's ``rollout.snapshot``, and of
    its ``+guard`` stage's for a training job that runs one)."""
    import json
    from pathlib import Path

    from covert_hunt.evaluation.snapshot import FILENAME, progress_path
    from covert_hunt.experiments.stages import read_done

    for spec in specs:
        guard = getattr(spec, "guard", None)  # a training job evaluates its +guard twin next, in its own folder
        sources = [(spec, getattr(spec, "progress_file", None)),
                   *((job, progress_path(Path(job.dir) / FILENAME))
                     for job in (spec, guard) if getattr(job, "dir", None))]
        for job, path in sources:
            # a finished stage queued again (the training an @ or +guard row reads) says nothing
            finished = getattr(job, "dir", None) and read_done(Path(job.dir)) is not None
            if finished or not path or not Path(path).exists():
                continue
            name = job.name
            try:
                prog = json.loads(Path(path).read_text())
            except (OSError, ValueError):  # being replaced right now: next time
                continue
            if "train_steps" in prog:
                line = f"step {prog['step']} of {prog['train_steps']}"
            else:
                line = f"evaluating: decision {prog['decision']}, {prog['ended']} of {prog['episodes']} episodes ended"
            if seen.get((name, str(path))) != line:
                seen[(name, str(path))] = line
                bar.write(f"  {name}: {line}")


def _run_on_ray(fn, specs, workers, address, retries, bar, report_every: float = 30.0):
    ray, started = _connect(workers, address)
    # a local instance goes down with this process, even if it is SIGKILLed (experiments/reaper.py)
    watcher = reaper.watch() if started and address is None else None
    try:
        task = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=True)(_on_one_core)
        refs = {task.remote(fn, spec): i for i, spec in enumerate(specs)}
        results, pending = [None] * len(specs), list(refs)
        seen: dict[str, int] = {}
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=report_every)
            if not ready:  # nothing finished for a while: say how far the running jobs are
                _report_progress(bar, [specs[refs[r]] for r in pending], seen)
                continue
            results[refs[ready[0]]] = ray.get(ready[0])
            _finished(bar, specs[refs[ready[0]]])
        return results
    finally:
        if started:
            ray.shutdown()
        if watcher is not None:
            os.close(watcher)  # the watcher takes down anything ray.shutdown left behind


def _on_one_core(fn, spec):
    """A Ray task holds one CPU: the simulator kernel gets one thread (the job sets torch's)."""
    from covert_hunt.threads import set_threads

    set_threads(1, torch=False)
    return fn(spec)


def _connect(workers: int, address: str | None):
    if address is None:
        _local_ray()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # nothing leaves the machine
    import ray

    if ray.is_initialized():
        return ray, False
    if address is not None:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=workers, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
    return ray, True


def _local_ray() -> None:
    """Keep a local Ray on the loopback interface.

    ``ray.init(_node_ip_address="127.0.0.1")`` alone is not enough: Ray resolves a loopback
    address to the machine's network address unless its local-only mode (the default on macOS
    and Windows) is selected, and only that mode binds its gRPC servers to 127.0.0.1.
    """
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    constants = sys.modules.get("ray._private.ray_constants")
    if constants is not None:  # ray was imported before the variable was set: its constant is stale
        constants.ENABLE_RAY_CLUSTER = False
