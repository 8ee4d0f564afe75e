"""JSON that strict parsers accept: NaN and infinities become null, files are written atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.files import write_text


def strict(obj):
    """``obj`` with every non-finite float (and NumPy scalar) made JSON-safe, recursively."""
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def dumps(obj, **kw) -> str:
    return json.dumps(strict(obj), allow_nan=False, default=str, **kw)


def write_json(path: str | Path, obj, indent: int = 2) -> Path:
    """Write ``obj`` as strict JSON through ``PATH.PID.partial`` and a rename: never half a file."""
    return write_text(path, dumps(obj, indent=indent))


def read_json(path: str | Path, fix: str):
    """The JSON in ``path``; a missing, undecodable, empty or malformed file is one ConfigError
    naming it, with ``fix`` (what to do about it)."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"'{path}' is missing; {fix}") from None
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ConfigError(f"'{path}' is empty or not valid JSON; {fix}") from None
