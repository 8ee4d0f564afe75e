"""What every run folder records: resolved config, code version, packages, metrics."""

from __future__ import annotations

import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import yaml

from covert_hunt import __version__
from covert_hunt.jsonio import write_json
from covert_hunt.world.core import ENV_ID

_PACKAGES = ("numpy", "scipy", "numba", "torch", "gymnasium", "pettingzoo", "h5py")


def git_commit() -> str | None:
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                             timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return (out.stdout.strip() + ("-dirty" if dirty else "")) if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def provenance() -> dict:
    versions = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"covert_hunt": __version__, "env_id": ENV_ID, "git_commit": git_commit(),
            "python": sys.version.split()[0], "platform": platform.platform(),
            "command": " ".join(sys.argv), "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "packages": versions, "torch_threads": _torch_threads()}


def _torch_threads() -> int | None:
    """torch's intra-op threads, where torch is loaded: its float sums are ordered by them, so a
    training run is bit-reproducible at the same count only (AMADP, 300 steps: weights equal at 1
    thread twice, 1.6e-7 apart at 1 against 2; the README's "Reproducible")."""
    torch = sys.modules.get("torch")
    return torch.get_num_threads() if torch is not None else None


def write_run_files(out: Path, cfg, args: dict, metrics: dict) -> None:
    """config.yaml, provenance.json (with the CLI arguments) and metrics.json in ``out``."""
    out = Path(out)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    prov = provenance()
    prov["arguments"] = {k: v for k, v in args.items() if k != "func"}
    write_json(out / "provenance.json", prov)
    write_json(out / "metrics.json", metrics)
