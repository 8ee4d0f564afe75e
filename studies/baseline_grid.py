"""Choose a learner's settings on validation episodes: train each row of a grid, score it on the
validation split, print success with its interval. Resumable: a row whose evaluation exists is
read back, a half-trained run resumes from its checkpoint.

A row is the reproduction's grammar (``iql``, ``iql:beta=10``, ``td3bc:reward.capture=14600``);
its training options override the learner's ``paper`` preset. The test split is never touched
here: the chosen settings become the preset, and `make reproduce` scores them on test once.

    python studies/baseline_grid.py --dataset runs/paper \\
        --out runs/grid --rows iql iql:reward.capture=14600 td3bc --seeds 0 1 --episodes 200
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True, help="dataset FILE.h5, or a reproduction's --out folder")
    p.add_argument("--out", required=True)
    p.add_argument("--rows", nargs="+", required=True)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)

    from covert_hunt.config import ConfigError
    from covert_hunt.data.relabel import relabel
    from covert_hunt.data.schema import read_dataset
    from covert_hunt.evaluation.statistics import interval
    from covert_hunt.experiments.stages import dataset_file
    from covert_hunt.learn.configs import flat_config
    from covert_hunt.learn.registry import check_row, learner
    from covert_hunt.learn.runs import evaluate_runs
    from covert_hunt.rows import Row
    from covert_hunt.threads import set_threads

    set_threads(args.threads)
    try:
        rows = [check_row(Row.parse(text)) for text in args.rows]
        ds = read_dataset(dataset_file(args.dataset))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    table = []
    for row in rows:
        spec = learner(row.learner)
        data = relabel(ds, row.reward_overrides)
        captured = []
        for seed in args.seeds:
            run = out / f"{row.slug}-s{seed}"
            metrics_path = run / "eval" / "metrics.json"
            cfg = spec.make_config("paper", **{**row.training_options, "seed": seed})
            if metrics_path.is_file():  # read back only what this row asks for (defaults may have moved)
                trained = json.loads((run / "config.json").read_text())["hyperparameters"]
                moved = {k: (trained.get(k), v) for k, v in flat_config(cfg).items() if trained.get(k) != v}
                if moved:
                    print(f"error: {run} was trained with {', '.join(f'{k}={a!r}' for k, (a, _) in moved.items())}, "
                          f"the row '{row}' now means {', '.join(f'{k}={b!r}' for k, (_, b) in moved.items())}: "
                          "name the option in the row, or use another --out", file=sys.stderr)
                    return 2
            else:
                spec.train(data, cfg, run, progress=False)
                evaluate_runs([run], args.episodes, 0, "ddpg", figures=False, split="validation")
            rollout = np.load(run / "eval" / "rollout.npz")
            captured.append(rollout["captured"].astype(float))
            m = json.loads(metrics_path.read_text())
            print(f"{row} seed {seed}: success {m['success_rate']:.1%}, violations after first covert "
                  f"{m['violation_rate_after_first_covert']:.1%}", flush=True)
        est = interval(np.stack(captured))
        table.append((str(row), len(args.seeds), est))
    print(f"\n{'row':<44} seeds  success on {args.episodes} validation episodes (95 % interval)")
    for name, seeds, est in table:
        print(f"{name:<44} {seeds:>5}  {est.value:.1%} [{est.low:.1%}, {est.high:.1%}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
