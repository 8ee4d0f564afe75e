"""Whose behaviour a learner imitates where it fails: the dataset's behaviour shares near its states.

    python studies/behaviour_share.py data/mixed.h5 runs/paper/stages/train-bc-s*/eval

A learner that imitates a mixture of behaviour policies acts, in each state, like the mixture's
transitions near it. This describes a state by two numbers — the decision t and the hunters' mean
distance to the target d — and, for every state of an evaluation (its ``rollout.npz``), counts the
dataset's transitions within ``--dt`` decisions and ``--dd`` metres of it by the behaviour policy
that made them. Printed per evaluation folder: the random policy's share near the states of the
captured episodes and near those of the last 100 decisions of the failed ones, and how many failed
episodes ended lost (hunters more than 300 m from the target, on the median, over those decisions).

docs/baselines.md quotes its figures (why plain BC stays under 90 % on the mixed tier).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import h5py
import numpy as np

LOST = 300.0   # [m] mean hunter-target distance of a hunt that has lost its target
TAIL = 100     # decisions at the end of a failed episode


def dataset_grid(path: str, dt: int, dd: float) -> tuple[np.ndarray, list[str]]:
    """Transitions per (t bin, d bin, behaviour policy), and the behaviour names."""
    with h5py.File(path, "r") as f:
        M = f["actions"].shape[1]
        pos, t = f["positions"][:], f["timesteps"][:]
        policy = f["episodes/policy"][:][f["episode_ids"][:]]
        names = json.loads(f.attrs["policies"])
    d = np.linalg.norm(pos[:, :M] - pos[:, M:M + 1], axis=-1).mean(-1)
    K = int(policy.max()) + 1
    grid = np.zeros((t.max() // dt + 2, int(d.max() // dd) + 2, K))
    np.add.at(grid, (t // dt, (d // dd).astype(int), policy), 1.0)
    return grid, names


def share_near(grid: np.ndarray, t: np.ndarray, d: np.ndarray, dt: int, dd: float, k: int) -> float:
    """Behaviour ``k``'s share of the dataset's transitions near the states (t, d), state-averaged."""
    ti = np.clip(t // dt, 0, grid.shape[0] - 1)
    di = np.clip((d // dd).astype(int), 0, grid.shape[1] - 1)
    counts = grid[ti, di]                                   # (N, K)
    total = counts.sum(-1)
    seen = total > 0
    return float(np.mean(counts[seen, k] / total[seen])) if seen.any() else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset")
    parser.add_argument("evals", nargs="+", help="evaluation folders holding rollout.npz")
    parser.add_argument("--dt", type=int, default=25, help="decision bin")
    parser.add_argument("--dd", type=float, default=50.0, help="distance bin [m]")
    parser.add_argument("--behaviour", default="random", help="the behaviour whose share is printed")
    args = parser.parse_args()
    grid, names = dataset_grid(args.dataset, args.dt, args.dd)
    if args.behaviour not in names:
        parser.error(f"no behaviour '{args.behaviour}' in {args.dataset}; choose from {', '.join(names)}")
    k = names.index(args.behaviour)
    print(f"{names[k]}: {grid[..., k].sum() / grid.sum():.1%} of the dataset's transitions")
    print("| evaluation | success | share near captured | share near failed (last 100) | failed lost / failed |")
    print("|---|---|---|---|---|")
    for folder in map(Path, args.evals):
        z = np.load(folder / "rollout.npz")
        pos, active, captured = z["positions"][1:], z["active"].astype(bool), z["captured"]
        M = pos.shape[2] - 1
        d = np.linalg.norm(pos[:, :, :M] - pos[:, :, M:], axis=-1).mean(-1)          # (T, B)
        t = np.broadcast_to(np.arange(d.shape[0])[:, None], d.shape)
        lengths = active.sum(0)
        tail = active & (t >= lengths[None] - TAIL) & ~captured[None]
        near_cap = share_near(grid, t[active & captured[None]], d[active & captured[None]], args.dt, args.dd, k)
        near_fail = share_near(grid, t[tail], d[tail], args.dt, args.dd, k)
        lost = sum(np.median(d[tail[:, b], b]) > LOST for b in np.flatnonzero(~captured))
        print(f"| {folder.parent.name if folder.name == 'eval' else folder} | {captured.mean():.0%} | "
              f"{_pct(near_cap)} | {_pct(near_fail)} | {lost} / {int((~captured).sum())} |")


def _pct(share: float) -> str:
    return "no transitions near" if np.isnan(share) else f"{share:.1%}"


if __name__ == "__main__":
    main()
