"""Stages cached by the hash of their config: a stage folder is ``NAME-HASH`` and holds
``done.json`` once complete. Rerunning finds the folder, skips a finished stage and resumes an
unfinished one (every stage's work is itself resumable or atomic)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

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
