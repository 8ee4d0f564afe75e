"""Plumbing every learner shares: run folders, CSV + TensorBoard logging, exact-resume checkpoints."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import torch

from covert_hunt import jsonio
from covert_hunt.config import ConfigError
from covert_hunt.files import atomic_path


class RunLogger:
    """Scalars to ``metrics.csv`` (one row per call) and TensorBoard, tags namespaced
    (``train/loss``, ``eval/success_rate``)."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.folder / "metrics.csv"
        try:
            from torch.utils.tensorboard import SummaryWriter
            self.tb = SummaryWriter(str(self.folder / "tensorboard"))
        except ImportError:  # tensorboard is optional; the CSV is the record
            self.tb = None

    def log(self, step: int, scalars: dict) -> None:
        row = {"step": step, **{k: float(v) for k, v in scalars.items()}}
        new = not self.csv_path.exists()
        with self.csv_path.open("a", newline="") as f:
            writer = csv.writer(f)
            if new:
                writer.writerow(["step", "tag", "value"])
            for tag, value in row.items():
                if tag != "step":
                    writer.writerow([step, tag, value])
        if self.tb is not None:
            for tag, value in scalars.items():
                self.tb.add_scalar(tag, float(value), step)
            self.tb.flush()

    def read(self, tag: str) -> list[tuple[int, float]]:
        if not self.csv_path.exists():
            return []
        with self.csv_path.open() as f:
            return [(int(r["step"]), float(r["value"])) for r in csv.DictReader(f) if r["tag"] == tag]

    def truncate_after(self, step: int) -> None:
        """Drop rows logged after ``step`` (a resumed run rewrites them)."""
        if not self.csv_path.exists():
            return
        with self.csv_path.open() as f:
            rows = [r for r in csv.DictReader(f) if int(r["step"]) <= step]
        with self.csv_path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["step", "tag", "value"])
            writer.writerows([[r["step"], r["tag"], r["value"]] for r in rows])


def adam(params, lr: float) -> torch.optim.Adam:
    """Adam as every learner uses it: the fused kernel (one pass over all tensors), 1.05-1.15x
    (median 1.07x) faster per AMADP training step on this CPU than the per-tensor loop
    (``benchmarks/bench_amadp.py`` times both side by side).
    Same update rule; a checkpoint written by the unfused optimizer resumes unfused."""
    return torch.optim.Adam(params, lr=lr, fused=True)


def save_checkpoint(path: Path, step: int, modules: dict, rng: np.random.Generator, extra: dict) -> None:
    """Atomically save module/optimizer states, the step and every RNG state (exact resume)."""
    with atomic_path(path) as tmp:
        torch.save({"step": step, "modules": {k: m.state_dict() for k, m in modules.items()},
                    "numpy_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                    "extra": extra}, tmp)


def read_checkpoint(path: Path) -> dict:
    """A checkpoint's contents, read with ``weights_only=True``: tensors, numbers, strings and
    containers only, so a run folder from anywhere cannot execute code when it is loaded. Anything
    else (a truncated file, a foreign pickle) is a one-line ConfigError naming the file."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # UnpicklingError, EOFError, RuntimeError, ...: the file is not ours
        raise ConfigError(f"cannot read checkpoint '{path}' ({type(err).__name__}): it is truncated, from another "
                          "version, or not a weights-only checkpoint (nothing in it was run); retrain or restore "
                          "it") from None


def load_checkpoint(path: Path, modules: dict, rng: np.random.Generator) -> dict:
    state = read_checkpoint(path)
    for k, m in modules.items():
        m.load_state_dict(state["modules"][k])
    rng.bit_generator.state = state["numpy_rng"]
    torch.set_rng_state(state["torch_rng"])
    return state


def write_json(path: Path, data: dict) -> None:
    jsonio.write_json(path, data)


