"""Choose the covert guard's options on validation episodes: each option's values against its
default, every policy guarded both ways on the same episodes, paired.

    .venv/bin/python studies/guard_choice.py --out runs/guard-choice --episodes 200 \\
        --run bc=runs/paper/stages/train-bc-s0-HASH/run --run %bc=runs/paper/stages/train-bc-...-s0-HASH/run

The policies are the scripted covert controllers and the runs given. The options (``GRID``):
``margin``, ``target_uncertainty`` and ``forming`` on the paper's world; ``target_sigmas`` under
sensing noise of sigma = 10 m on the target position (every policy senses it). A row prints, per
policy, success and the violations after the first covert step at each value, and the success
difference against the default with its 95 % interval over episodes and the verdict, and the
violations' difference (pooled over the episodes' steps after their first covert one) with its
interval. The rule of docs/evidence.md: an option leaves its default only where another value is
shown better. Resumable: each (policy, option, value) rollout's summary is kept in OUT as JSON
(summaries written before they held per-episode violation counts give the violations' difference
as "—"; remove them to replay).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.evaluation.rollout import after_first_covert, rollout, summarise
from covert_hunt.evaluation.statistics import difference, ratio_difference
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.guard import guarded

SCRIPTED = ("covert", "noisy-covert", "late-covert")
NOISE = ["sensing.target_noise=10"]
# option: (environment overrides, the default's value, the other values); None = the guard's own rule
GRID = {
    "margin": ([], 0.5, (0.3, 0.7)),
    "target_uncertainty": ([], 3.0, (1.5, 6.0)),
    "forming": ([], "keep", ("calm",)),
    "target_sigmas": (NOISE, None, (1.0, 1.5)),
}


def play(name: str, runs: dict, env: list[str], options: dict, episodes: int):
    cfg = EnvConfig().override(env)
    if name in runs:
        from covert_hunt.learn.runs import load_policy

        policy = load_policy(runs[name], cfg)
    else:
        policy = make_hunter_policy(name, cfg)
    hunters = guarded(policy, "covert", cfg=cfg, **options)
    return rollout(cfg, hunters, make_target_policy("ddpg", cfg), episodes, 0, split="validation")


def cached(out: Path, key: str, make) -> dict:
    path = out / f"{key}.json"
    if path.exists():
        return json.loads(path.read_text())
    ro = make()
    m = summarise(ro)
    after = after_first_covert(ro)
    result = {"captured": ro.captured.astype(int).tolist(),
              "violations_after_first_covert": m["violation_rate_after_first_covert"],
              "success": m["success_rate"],
              "violations": (after & ~ro.covert_ok).sum(0).tolist(), "covert_steps": after.sum(0).tolist()}
    path.write_text(json.dumps(result))
    return result


def points(d: dict, digits: int) -> str:
    """A difference of rates as points with its 95 % interval."""
    return f"{100 * d['value']:+.{digits}f} [{100 * d['low']:+.{digits}f}, {100 * d['high']:+.{digits}f}]"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--run", action="append", default=[], metavar="NAME=RUN", help="a trained run to guard")
    p.add_argument("--options", nargs="+", default=list(GRID), choices=list(GRID))
    args = p.parse_args()
    try:
        runs = dict(item.split("=", 1) for item in args.run)
    except ValueError:
        raise SystemExit("error: --run takes NAME=RUN_FOLDER, e.g. --run bc=runs/bc") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    policies = [*SCRIPTED, *runs]
    start = time.perf_counter()
    for option in args.options:
        env, default, others = GRID[option]
        print(f"\n### `{option}` (default {default if default is not None else 'by policy'}"
              f"{', under ' + ' '.join(env) if env else ''}; {args.episodes} validation episodes)\n")
        print("| policy | value | success | violations after first covert step | success − default, points "
              "[95 % CI] | verdict | violations − default, points [95 % CI] |\n|---|---|---|---|---|---|---|")
        for name in policies:
            tag = name.replace("%", "pct")
            for value in (default, *others):
                options = {} if value is None else {option: value}
                try:
                    res = cached(out, f"{tag}--{option}-{value}--{'-'.join(env) or 'paper'}",
                                 lambda n=name, e=env, o=options: play(n, runs, e, o, args.episodes))
                except ConfigError as err:
                    raise SystemExit(f"error: {err}") from None
                if value == default:
                    base, diff, verdict, vdiff = res, "—", "default", "—"
                else:
                    d = difference(np.array([base["captured"]], float), np.array([res["captured"]], float))
                    diff, verdict = points(d, 1), d["verdict"]
                    vdiff = "—"
                    if "violations" in base and "violations" in res:
                        v = ratio_difference(*[tuple(np.array([x[k]], float) for k in ("violations", "covert_steps"))
                                               for x in (base, res)])
                        vdiff = f"{points(v, 2)} ({v['verdict']})"
                print(f"| {name} | {value if value is not None else 'by policy'} | {res['success']:.1%} | "
                      f"{res['violations_after_first_covert']:.2%} | {diff} | {verdict} | {vdiff} |", flush=True)
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
