"""Stages cached by the hash of their config: a stage folder is ``NAME-HASH`` and holds
``done.json`` once complete. Rerunning finds the folder, skips a finished stage and resumes an
unfinished one (every stage's work is itself resumable or atomic)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from covert_hunt.config import ConfigError
from covert_hunt.jsonio import write_json


def config_hash(config: dict) -> str:
    """A stable 10-hex-digit digest of a JSON-able config (key order does not matter)."""
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:10]


def stage_dir(root: str | Path, name: str, config: dict) -> Path:
    return Path(root) / "stages" / f"{name}-{config_hash(config)}"


def read_done(folder: Path) -> dict | None:
    """The stage's result if it finished, else None (a corrupt marker counts as unfinished)."""
    marker = Path(folder) / "done.json"
    if not marker.exists():
        return None
    try:
        return json.loads(marker.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None


def mark_done(folder: Path, result: dict) -> dict:
    """Atomically record a stage's result (written last, so its presence means complete)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "done.json", result)
    return result


def dataset_file(path: str | Path) -> Path:
    """A dataset ``FILE.h5`` as given, or the one finished dataset stage of a reproduction's
    folder (``runs/paper`` -> ``runs/paper/stages/dataset-HASH/dataset.h5``), so that tools need
    not name a stage's hash."""
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise ConfigError(f"dataset {path} does not exist: give a dataset .h5 file or a reproduction's --out folder")
    found = sorted(f / "dataset.h5" for f in (path / "stages").glob("dataset-*") if read_done(f) is not None)
    if len(found) != 1:
        what = f"{len(found)} dataset stages ({', '.join(map(str, found))})" if found else "no finished dataset stage"
        raise ConfigError(f"{path} holds {what}: give the dataset .h5 file itself")
    return found[0]
