"""How many denoising steps a planner needs: evaluate a learner's seeds at several DDIM step counts on
the same validation episodes and compare each count with the first, paired by seed and episode.

Every count plays all the runs together in one world (``learn.runs.evaluate_runs``) with
``sampling_steps`` overridden; a count whose evaluations exist is read back, so a stopped study
resumes where it was. The test split is never played here.

    python studies/denoising_steps.py runs/paper/stages/train-amadp-s*/run \\
        --out runs/ddim-study --steps 20 10 5 --episodes 200
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="run folders of one planner (its training seeds)")
    p.add_argument("--out", required=True)
    p.add_argument("--steps", type=int, nargs="+", default=[20, 10],
                   help="DDIM step counts; the first is the baseline the others are compared with")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0, help="seed of the validation stream")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)

    from covert_hunt.config import ConfigError
    from covert_hunt.evaluation.compare import format_comparison, load_outcomes, paired_difference
    from covert_hunt.learn.runs import evaluate_runs
    from covert_hunt.threads import set_threads

    if any(n < 1 for n in args.steps):
        print(f"error: --steps must be positive integers, got {args.steps}", file=sys.stderr)
        return 2
    set_threads(args.threads)
    runs = [Path(r) for r in args.runs]
    names = [r.parent.name if r.name == "run" else r.name for r in runs]  # a stage's run is STAGE/run
    if len(set(names)) != len(names):
        print(f"error: the runs' folder names repeat ({names}): name each run's folder once", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        for n in args.steps:
            folders = [out / f"steps{n}" / name for name in names]
            if all((f / "metrics.json").is_file() and (f / "rollout.npz").is_file() for f in folders):
                continue
            start = time.perf_counter()
            evaluate_runs(runs, args.episodes, args.seed, "ddpg", folders, figures=False, split="validation",
                          plan_options={"sampler": "ddim", "sampling_steps": n})
            print(f"DDIM-{n}: {len(runs)} runs x {args.episodes} validation episodes in "
                  f"{time.perf_counter() - start:.0f} s", flush=True)
        base = [load_outcomes(out / f"steps{args.steps[0]}" / name) for name in names]
        for n in args.steps[1:]:
            other = [load_outcomes(out / f"steps{n}" / name) for name in names]
            print(f"\nDDIM-{n} minus DDIM-{args.steps[0]}")
            print(format_comparison(paired_difference(base, other)), end="")
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
