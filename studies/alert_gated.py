"""Where being heard costs the hunt: the alert-gated target (configs/alert_gated.yaml).

    .venv/bin/python studies/alert_gated.py [--episodes 200] [--split test] [--figures docs/figures]
    .venv/bin/python studies/alert_gated.py --set covert.detector=radiometer --table-only   # a variant

Plays the scripted hunters (greedy, never covert; the covert controller and its degraded
variants; each with and without the covert guard) against the gap-seeking evader in the
alert-gated scenario and prints the table of docs/model.md ("The alert-gated target"), the
covert-minus-greedy paired difference, and two curves: success and time to capture against the
covertness level eps (the covert controller's bound, 2 eps^2), and against the target's sprint
speed (greedy and covert). Every row plays the same episodes of the chosen split.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.evaluation.rollout import rollout, summarise
from covert_hunt.evaluation.statistics import difference, interval
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.guard import guarded

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "alert_gated.yaml"
ROWS = ("greedy", "covert", "noisy-covert", "late-covert", "greedy+guard", "covert+guard")
EPSILONS = (0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32)
SPRINTS = (0.2, 0.3, 0.35, 0.4, 0.45)


def play(cfg: EnvConfig, row: str, episodes: int, split: str):
    base, _, guard = row.partition("+")
    policy = guarded(make_hunter_policy(base, cfg), "covert" if guard else None, cfg=cfg)
    return rollout(cfg, policy, make_target_policy("gap-seeker", cfg), episodes, 0, split=split)


def cell(ro) -> str:
    est = interval(ro.captured[None].astype(float))
    return f"{est.value:.1%} [{est.low:.1%}, {est.high:.1%}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--split", default="test", choices=["validation", "test"])
    parser.add_argument("--figures", help="write alert_gated_eps.png and alert_gated_sprint.png here")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override the scenario (e.g. covert.detector=radiometer)")
    parser.add_argument("--table-only", action="store_true", help="the table and the difference, no curves")
    args = parser.parse_args()
    try:
        start, base = time.perf_counter(), EnvConfig.from_yaml(CONFIG).override(args.set)
    except ConfigError as err:
        raise SystemExit(f"error: {err}") from None

    print(f"| hunters | {args.split} episodes | success [95 % CI] | decisions to capture (median) | "
          "violations after first covert step | detections per step |\n|---|---|---|---|---|---|")
    played = {}
    for row in ROWS:
        ro = played[row] = play(base, row, args.episodes, args.split)
        m = summarise(ro)
        steps = np.median(ro.lengths[ro.captured]) if ro.captured.any() else float("nan")
        print(f"| {row} | {args.episodes} | {cell(ro)} | {steps:.0f} | "
              f"{m['violation_rate_after_first_covert']:.2%} | {m['detection_rate']:.2%} |", flush=True)
    d = difference(played["greedy"].captured[None].astype(float), played["covert"].captured[None].astype(float))
    print(f"\ncovert - greedy, episodes paired: {100 * d['value']:+.1f} [{100 * d['low']:+.1f}, "
          f"{100 * d['high']:+.1f}] points (minimum detectable difference {100 * d['mdd']:.1f}; {d['verdict']})")

    if args.table_only:
        print(f"({time.perf_counter() - start:.0f} s)")
        return
    curves = {"eps": [], "sprint": []}
    for eps in EPSILONS:
        ro = play(base.override([f"covert.epsilon={eps}"]), "covert", args.episodes, args.split)
        curves["eps"].append((eps, ro))
        print(f"eps {eps}: covert {cell(ro)}, median decisions {np.median(ro.lengths[ro.captured]):.0f}", flush=True)
    for v in SPRINTS:
        cfg = base.override([f"evasion.sprint_speed={v}"])
        pair = {row: play(cfg, row, args.episodes, args.split) for row in ("greedy", "covert")}
        curves["sprint"].append((v, pair))
        print(f"sprint {v} m/s: greedy {cell(pair['greedy'])}, covert {cell(pair['covert'])}", flush=True)
    print(f"({time.perf_counter() - start:.0f} s)")
    if args.figures:
        figures(curves, Path(args.figures), args.split, args.episodes)


def figures(curves: dict, folder: Path, split: str, episodes: int) -> None:
    from covert_hunt.viz.plots import plt

    folder.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6), dpi=150)
    eps = [e for e, _ in curves["eps"]]
    rate = [interval(ro.captured[None].astype(float)) for _, ro in curves["eps"]]
    ax[0].errorbar(eps, [100 * r.value for r in rate], yerr=[[100 * (r.value - r.low) for r in rate],
                   [100 * (r.high - r.value) for r in rate]], marker="o", capsize=3)
    ax[0].set_xscale("log")
    ax[1].set_xscale("log")
    ax[0].set_xlabel("covertness level ε (bound 2ε²)")
    ax[0].set_ylabel("success [%]")
    ax[1].plot(eps, [np.median(ro.lengths[ro.captured]) for _, ro in curves["eps"]], marker="o")
    ax[1].set_xlabel("covertness level ε")
    ax[1].set_ylabel("decisions to capture (median)")
    fig.suptitle(f"Covert controller vs the alert-gated gap-seeker ({episodes} {split} episodes)")
    fig.tight_layout()
    fig.savefig(folder / "alert_gated_eps.png")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=150)
    speeds = [v for v, _ in curves["sprint"]]
    for row in ("greedy", "covert"):
        rate = [interval(pair[row].captured[None].astype(float)) for _, pair in curves["sprint"]]
        ax.errorbar(speeds, [100 * r.value for r in rate], yerr=[[100 * (r.value - r.low) for r in rate],
                    [100 * (r.high - r.value) for r in rate]], marker="o", capsize=3, label=row)
    ax.axvline(0.3, color="grey", ls=":", lw=1)
    ax.set_xlabel("target's sprint speed [m/s] (hunters: 0.3)")
    ax.set_ylabel("success [%]")
    ax.legend()
    ax.set_title(f"Alert-gated target, {episodes} {split} episodes", fontsize=9)
    fig.tight_layout()
    fig.savefig(folder / "alert_gated_sprint.png")
    plt.close(fig)


if __name__ == "__main__":
    main()
