"""Snapshots of a rollout in progress, so a long evaluation survives the end of its process.

A guarded planner's 200-episode evaluation runs for most of an hour on one core; a session that
stops in the middle would lose it all. :func:`~covert_hunt.evaluation.rollout.rollout_many` with a
``snapshot`` path pickles, every ``snapshot_every_s`` seconds, everything the rest of the rollout
depends on — the world (its vehicles, channel and random generator), every policy (networks,
plans, the planner's torch generator, a guard's filter and counters), the target policy and the
records so far — and a rerun of the same evaluation continues from it. Because nothing outside
those objects decides a step, the resumed rollout is the uninterrupted one, step for step.

A snapshot is written atomically (a temporary file, then a rename) and names the evaluation it
belongs to (:func:`fingerprint`); one from another evaluation, or one that cannot be read, is
refused in one line rather than silently mixed in.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

from covert_hunt.config import ConfigError
from covert_hunt.jsonio import write_json

FORMAT = 1
"""the snapshot layout's version: a snapshot of another version is refused"""

FILENAME = "rollout.snapshot"
"""a snapshot's name in the folder of the evaluation it belongs to (a reproduction's stage,
``evaluate --resumable``'s output folder)"""


def fingerprint(cfg, policies, target, episodes: int, seed: int, split: str, key: dict | None = None) -> dict:
    """What identifies one evaluation: the environment, the policies' and the target's names, the
    episode stream, and the caller's ``key`` (which trained runs the policies are: two runs of one
    learner share its name)."""
    return {"format": FORMAT, "env": cfg.to_dict(), "policies": [p.name for p in policies],
            "target": getattr(target, "name", type(target).__name__), "episodes": int(episodes),
            "seed": int(seed), "split": split, "key": key}


def progress_path(path: str | Path) -> Path:
    """Where a snapshot's progress is written (JSON: decisions played, episodes ended of all), for
    whoever watches the evaluation (``reproduce``'s Ray runner prints it)."""
    path = Path(path)
    return path.with_name(path.name + ".progress.json")


def save(path: str | Path, state: dict, progress: dict | None = None) -> None:
    """Write ``state`` (with its ``fingerprint``) to ``path`` atomically, and ``progress`` beside it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)
    if progress is not None:
        write_json(progress_path(path), progress)


def load(path: str | Path, expected: dict) -> dict | None:
    """The snapshot at ``path`` if there is one (None if not), refused in one line when it cannot
    be read or belongs to another evaluation."""
    path = Path(path)
    if not path.is_file():
        return None
    fix = "delete it to start this evaluation from its first decision"
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)  # noqa: S301 - the package's own file, in its own output folder
    except Exception as err:  # a truncated or foreign file: any unpickling error says the same
        raise ConfigError(f"rollout snapshot '{path}' cannot be read ({type(err).__name__}); {fix}") from None
    found = state.get("fingerprint") if isinstance(state, dict) else None
    if found != expected:
        other = isinstance(found, dict) and found.get("format") != FORMAT
        what = "another version's" if other else "another evaluation's (environment, policies, target or episodes)"
        raise ConfigError(f"rollout snapshot '{path}' is {what}; {fix}")
    return state


def adopt(obj, saved) -> None:
    """Give ``obj`` the state of its snapshot copy ``saved``, so the caller's references (a
    guard's counters read after the rollout, say) see the resumed state."""
    if type(obj) is not type(saved):
        raise ConfigError(f"rollout snapshot holds a {type(saved).__name__} where this evaluation has a "
                          f"{type(obj).__name__}; delete the snapshot to start again")
    obj.__dict__.clear()
    obj.__dict__.update(saved.__dict__)


def remove(path: str | Path | None) -> None:
    """Remove a finished rollout's snapshot and its progress."""
    if path is not None:
        Path(path).unlink(missing_ok=True)
        progress_path(path).unlink(missing_ok=True)
