"""Why the episodes of an evaluation failed, from its ``rollout.npz`` alone (no simulation).

    python studies/failure_modes.py runs/amadp/eval [runs/bc/eval ...]

For each evaluation folder: success, the quartiles of the capture step, the mean hunter-target
distance every 50 decisions over the captured and the failed episodes (an episode counts while it
runs), and for each failed episode where it ended: the target's distance to the nearest wall and
each hunter's distance to the target. A learner whose failed episodes close in as the captured ones
do and then drift apart loses the target; one whose failures end at a wall is blocked there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def profile(dist: np.ndarray, lengths: np.ndarray, which: np.ndarray, every: int = 50) -> list[float]:
    """Mean over the ``which`` episodes still running of ``dist`` (T, B), every ``every`` decisions."""
    t = np.arange(dist.shape[0])[:, None]
    running = np.where(t <= lengths[None, which], dist[:, which], np.nan)
    return [float(np.nanmean(running[s])) if np.isfinite(running[s]).any() else float("nan")
            for s in range(0, dist.shape[0] - 1, every)]


def arena_size(folder: Path, default: float) -> float:
    """The arena side of the run an evaluation folder sits in (its config.json), else ``default``."""
    meta = folder.parent / "config.json"
    if meta.is_file():
        return float(json.loads(meta.read_text())["env"]["world"]["arena_size"])
    return default


def report(folder: Path, arena: float) -> str:
    d = np.load(folder / "rollout.npz")
    pos, cap, lengths = d["positions"], d["captured"], d["lengths"]
    target, hunters = pos[:, :, -1], pos[:, :, :-1]
    dist = np.linalg.norm(hunters - target[:, :, None], axis=-1)                  # (T, B, M)
    lines = [f"## {folder}", f"success {cap.mean():.0%} of {cap.size}"]
    if cap.any():
        quartiles = np.percentile(lengths[cap], [25, 50, 75])
        lines.append("capture step quartiles " + " / ".join(f"{q:.0f}" for q in quartiles))
    for name, which in (("captured", cap), ("failed", ~cap)):
        if which.any():
            lines.append(f"mean hunter-target distance every 50 decisions, {name}: "
                         + " ".join(f"{v:.0f}" for v in profile(dist.mean(-1), lengths, which)))
    end = pos[lengths, np.arange(cap.size)]
    for b in np.flatnonzero(~cap):
        wall = min(end[b, -1].min(), (arena - end[b, -1]).min())
        lines.append(f"  episode {b}: ended at {lengths[b]}, target {wall:.0f} m from a wall, hunters "
                     + " / ".join(f"{x:.0f}" for x in np.linalg.norm(end[b, :-1] - end[b, -1], axis=-1)) + " m away")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="evaluation folders holding rollout.npz")
    ap.add_argument("--arena", type=float, default=1200.0,
                    help="arena side [m] where the folder is not inside a run (default 1200)")
    args = ap.parse_args()
    for folder in args.folders:
        if not (folder / "rollout.npz").is_file():
            raise SystemExit(f"failure_modes: '{folder}' holds no rollout.npz; pass an evaluation folder "
                             "(covert-hunt evaluate RUN writes RUN/eval)")
        print(report(folder, arena_size(folder, args.arena)) + "\n")


if __name__ == "__main__":
    main()
