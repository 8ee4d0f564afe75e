"""The published record of a reproduction: every stage a published table reports, with its
per-episode outcomes, kept beside the table (``DIR/ledger/``) in a few kilobytes a stage.

A run folder holds checkpoints and rollouts (gigabytes) on one machine; the ledger holds what the
table is computed from — each stage's done-record (metrics, training curve and time) and, per test
episode, captured / violations / covert steps / first covert step / decisions played / strict
capture / contacts, with the episodes' start positions and obstacles once per episode set so that
paired comparisons still check they compare the same episodes. It is named by the same
``NAME-HASH`` as the stage folder (:func:`~covert_hunt.experiments.stages.stage_dir`), so an entry
is used only by a plan whose stage has exactly that key.

With it a table can be rebuilt and extended on another machine: ``reproduce --continue-from DIR``
takes every stage the ledger holds from it and runs the rest, and a stage rerun beside its entry is
checked against it episode by episode (:func:`agreement`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.evaluation.compare import Outcomes
from covert_hunt.jsonio import write_json

LEDGER_VERSION = 1
FOLDER = "ledger"
DATASET = "dataset.json"

#: the per-episode fields of :class:`~covert_hunt.evaluation.compare.Outcomes` written as integers
#: (the optional ones only where the evaluation recorded them)
FIELDS = ("captured", "violations", "steps", "first_covert")
OPTIONAL = ("lengths", "strict", "collisions")
#: the machine-local parts of a stage's done-record, left out of the ledger
LOCAL = ("eval_dir", "outcomes", "stage", "published")


def folder_of(path: str | Path) -> Path:
    """The ledger folder of a published folder (``docs`` -> ``docs/ledger``), or the folder itself."""
    path = Path(path)
    return path if path.name == FOLDER else path / FOLDER


def _episodes_digest(outcomes: Outcomes) -> str:
    start = np.round(np.asarray(outcomes.start, float), 4)
    obstacles = np.round(np.asarray(outcomes.obstacles, float), 4)
    h = hashlib.sha256(start.tobytes() + str(start.shape).encode() + obstacles.tobytes()
                       + str(obstacles.shape).encode())
    return h.hexdigest()[:12]


def write(published: str | Path, records: list[dict], dataset: dict | None = None) -> Path:
    """Write the ledger of ``records`` (done-records carrying ``stage`` and ``outcomes``) into
    ``published/ledger/``, replacing what was there: the ledger is exactly what the table reports."""
    folder = folder_of(published)
    folder.mkdir(parents=True, exist_ok=True)
    keep: set[str] = set()
    for record in records:
        outcomes: Outcomes = record["outcomes"]
        digest = _episodes_digest(outcomes)
        episodes = folder / f"episodes-{digest}.npz"
        if not episodes.exists():
            np.savez_compressed(episodes, start=np.asarray(outcomes.start, float),
                                obstacles=np.asarray(outcomes.obstacles, float))
        keep.add(episodes.name)
        per_episode = {f: np.asarray(getattr(outcomes, f)).astype(int) for f in FIELDS}
        per_episode.update({f: np.asarray(v).astype(int) for f in OPTIONAL
                            if (v := getattr(outcomes, f)) is not None})
        entry = {"ledger_version": LEDGER_VERSION, "stage": record["stage"],
                 "record": {k: v for k, v in record.items() if k not in LOCAL},
                 "seed": outcomes.seed, "split": outcomes.split, "episodes": digest, "outcomes": per_episode}
        name = f"{record['stage']}.json"
        write_json(folder / name, entry, indent=None)
        keep.add(name)
    if dataset is not None:
        write_json(folder / DATASET, {"ledger_version": LEDGER_VERSION, **dataset})
        keep.add(DATASET)
    for stale in folder.iterdir():
        if stale.is_file() and stale.name not in keep and stale.suffix in (".json", ".npz"):
            stale.unlink()
    return folder


def read(published: str | Path) -> dict[str, dict]:
    """Stage name -> its done-record, with ``outcomes`` (an :class:`Outcomes`) and ``published``
    (the entry's file). A missing folder, an unreadable entry or another ledger version is a
    one-line error naming the file."""
    folder = folder_of(published)
    if not folder.is_dir():
        raise ConfigError(f"--continue-from '{published}': no ledger at '{folder}' (publish a table with "
                          "`reproduce --publish DIR` first, or drop --continue-from)")
    episodes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    entries = {}
    for path in sorted(folder.glob("*.json")):
        if path.name == DATASET:
            continue
        try:
            entry = json.loads(path.read_text(encoding="utf-8"))
            version = entry.get("ledger_version")
            if version != LEDGER_VERSION:
                raise ConfigError(f"'{path}' is ledger version {version}, this package reads {LEDGER_VERSION}: "
                                  "republish the table with this package")
            digest = entry["episodes"]
            if digest not in episodes:
                with np.load(folder / f"episodes-{digest}.npz") as data:
                    episodes[digest] = data["start"], data["obstacles"]
            start, obstacles = episodes[digest]
            per = {k: np.asarray(v) for k, v in entry["outcomes"].items()}
            outcomes = Outcomes(str(path), entry.get("seed"), per["captured"].astype(bool), per["violations"],
                                per["steps"], per["first_covert"], start, obstacles, entry.get("split"),
                                lengths=per.get("lengths"),
                                strict=per["strict"].astype(bool) if "strict" in per else None,
                                collisions=per.get("collisions"))
            entries[entry["stage"]] = {**entry["record"], "stage": entry["stage"], "outcomes": outcomes,
                                       "published": str(path)}
        except ConfigError:
            raise
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ConfigError(f"cannot read the ledger entry '{path}' ({exc.__class__.__name__}: {exc}); "
                              "restore it from git or drop --continue-from") from None
    return entries


def read_dataset(published: str | Path) -> dict | None:
    """The dataset stage's record the ledger was published with (None if it has none)."""
    path = folder_of(published) / DATASET
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read '{path}' ({exc}); restore it from git or drop --continue-from") from None


def agreement(rerun: Outcomes, entry: Outcomes) -> bool:
    """Whether a stage rerun here played out as its published entry did, episode by episode."""
    def same(a, b):
        return (a is None) == (b is None) and (a is None or np.array_equal(np.asarray(a, int), np.asarray(b, int)))

    return all(same(getattr(rerun, f), getattr(entry, f)) for f in FIELDS + OPTIONAL)
