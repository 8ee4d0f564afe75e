"""Where an evaluation's covert violations happen, from its ``rollout.npz`` alone (no simulation).

    python studies/violation_anatomy.py runs/paper/stages/train-amadp-s0-*/eval \
        runs/paper/stages/reference-covert-*/eval

For each evaluation folder, over each episode's steps from its first covert step on (the issue's
"violations after the first covert step"):

* the violation share in bins of decisions since that first covert step, and of the episode's
  decision number (a policy that holds the formation for a while and then loses it shows a rising
  row; one that never finds it a flat one);
* the median jammer-target distance (hunter 0) and nearest-transmitter distance at covert and at
  violating steps: a jammer too far away forces the transmitters out (D ~ (d_j / d_s)^3, MODEL.md);
* the median of D / bound at violating steps (how far over the bound they are).

docs/amadp.md quotes its figures.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from covert_hunt.evaluation.rollout import first_covert_index

SINCE = ((0, 10), (10, 50), (50, 150), (150, 10**6))
EPISODE = ((0, 100), (100, 200), (200, 300), (300, 10**6))


def anatomy(rollout: Path, hunters: int) -> dict:
    z = np.load(rollout)
    pos, kl, active, bound = z["positions"], z["kl"], z["active"].astype(bool), float(z["bound"])
    T, B = kl.shape
    # the step's D is that of the positions at the step's end (rollout.py records both after it)
    dist = np.linalg.norm(pos[1:, :, :hunters] - pos[1:, :, hunters:hunters + 1], axis=-1)  # (T, B, M)
    covert = kl <= bound
    t = np.broadcast_to(np.arange(T)[:, None], (T, B))
    first = first_covert_index(covert, active)                       # as the evaluator counts it
    after = active & (first[None] >= 0) & (t >= first[None])
    bad = after & ~covert

    def share(mask):
        n = (after & mask).sum()
        return float((bad & mask).sum() / n) if n else float("nan")

    since = t - first[None]
    jam, near = dist[..., 0], dist[..., 1:].min(-1)
    ok = after & covert
    return {"violations": share(np.ones_like(after)), "steps": int(after.sum()),
            "by_since": [share((since >= a) & (since < b)) for a, b in SINCE],
            "by_episode": [share((t >= a) & (t < b)) for a, b in EPISODE],
            "jammer_covert": float(np.median(jam[ok])) if ok.any() else float("nan"),
            "jammer_violating": float(np.median(jam[bad])) if bad.any() else float("nan"),
            "transmitter_covert": float(np.median(near[ok])) if ok.any() else float("nan"),
            "transmitter_violating": float(np.median(near[bad])) if bad.any() else float("nan"),
            "excess": float(np.median(kl[bad] / bound)) if bad.any() else float("nan")}


def _pct(values) -> str:
    return " / ".join("—" if np.isnan(v) else f"{100 * v:.0f}" for v in values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evals", nargs="+", type=Path, help="evaluation folders holding rollout.npz")
    ap.add_argument("--hunters", type=int, default=3, help="hunters in the rollout (the target is the next body)")
    args = ap.parse_args()
    since = ", ".join(f"{a}–{b}" if b < 10**6 else f"{a}+" for a, b in SINCE)
    episode = ", ".join(f"{a}–{b}" if b < 10**6 else f"{a}+" for a, b in EPISODE)
    print(f"| evaluation | viol. after first covert | by decisions since it ({since}) [%] | "
          f"by decision ({episode}) [%] | jammer d covert / violating [m] | "
          f"nearest transmitter d covert / violating [m] | median D/bound when violating |")
    print("|---|---|---|---|---|---|---|")
    for folder in args.evals:
        path = folder / "rollout.npz"
        if not path.is_file():
            raise SystemExit(f"{path} not found: evaluate the run first (`covert-hunt evaluate RUN`)")
        a = anatomy(path, args.hunters)
        print(f"| {folder} | {100 * a['violations']:.1f} % | {_pct(a['by_since'])} | {_pct(a['by_episode'])} | "
              f"{a['jammer_covert']:.0f} / {a['jammer_violating']:.0f} | "
              f"{a['transmitter_covert']:.0f} / {a['transmitter_violating']:.0f} | {a['excess']:.1f} |")


if __name__ == "__main__":
    main()
