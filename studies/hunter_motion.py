"""Where the hunters of an evaluation drive: the measurement behind docs/log/baselines.md's diagnosis
of the Q-learners (they pin themselves to the arena's walls).

    python studies/hunter_motion.py runs/paper/stages/train-*/eval

For each evaluation folder (its ``rollout.npz``), over the hunters' active steps: the share of
hunter-steps within 10 m of a wall, the median distance moved per step (the vehicle's top speed is
6 m per step) and the share of steps with two hunters within 10 m of each other.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from covert_hunt.config import EnvConfig


def motion(rollout: Path, arena: float, hunters: int) -> dict:
    z = np.load(rollout)
    active = z["active"].astype(bool)  # (T, B)
    pos = z["positions"][:, :, :hunters]  # (T + 1, B, M, 2); the target is the last body
    here = pos[:-1][active]  # (n, M, 2)
    wall = np.minimum(here, arena - here).min(-1)
    moved = np.linalg.norm(pos[1:] - pos[:-1], axis=-1)[active]
    gaps = np.linalg.norm(here[:, :, None] - here[:, None], axis=-1)
    pairs = np.triu_indices(hunters, 1)
    return {"near_wall": float((wall < 10.0).mean()), "median_step_m": float(np.median(moved)),
            "hunters_within_10m": float((gaps[:, pairs[0], pairs[1]].min(-1) < 10.0).mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evals", nargs="+", type=Path, help="evaluation folders holding rollout.npz")
    args = ap.parse_args()
    world = EnvConfig().world
    print("| evaluation | hunter-steps within 10 m of a wall | median step [m] | steps with two hunters within 10 m |")
    print("|---|---|---|---|")
    for folder in args.evals:
        path = folder / "rollout.npz"
        if not path.is_file():
            raise SystemExit(f"{path} not found: evaluate the run first (`covert-hunt evaluate RUN`)")
        m = motion(path, world.arena_size, world.num_hunters)
        print(f"| {folder} | {100 * m['near_wall']:.1f} % | {m['median_step_m']:.2f} | "
              f"{100 * m['hunters_within_10m']:.1f} % |")


if __name__ == "__main__":
    main()
