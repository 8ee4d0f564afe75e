"""The covert guard's measurements (issue 12; docs/log/guard.md, the first study): every policy with and without the
guard, 50 episodes against the shipped DDPG evader, then the robustness rows (sigma = 10 m on the
target position the guard uses; the sequential detector) and D-guided sampling.

    python studies/guard_study.py --runs runs --out runs/guard_study   # resumable, row by row

``--runs`` holds trained run folders named ALGO_sSEED (e.g. runs/bc_s0, runs/amadp_s2), trained on
the seed-0 400-episode mixed dataset. Each finished row is a line of OUT/rows.jsonl; rerun to go on.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np
import torch

from covert_hunt.config import EnvConfig
from covert_hunt.evaluation.rollout import rollout, summarise
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.guard import CovertGuard

KEYS = ("success_rate", "violation_rate_after_first_covert", "violation_rate", "first_covert_step_median",
        "never_covert_fraction", "detection_rate")


def policy_for(name: str, runs: Path, cfg: EnvConfig, **overrides):
    if name in ("covert", "noisy-covert", "late-covert", "greedy"):
        return make_hunter_policy(name, cfg)
    from covert_hunt.learn.runs import load_policy

    return load_policy(runs / name, cfg, **overrides)


KINDS = ("default", "robustness", "guidance")


def rows(runs: Path, kinds=KINDS):
    """(key, policy name, guard options or None, env overrides, loader overrides) of every row of
    the chosen kinds: ``default`` (every policy with and without the guard), ``robustness`` (the
    noisy target position, sensed by every policy; the sequential detector) and ``guidance``
    (D-guided sampling)."""
    learners = sorted(p.name for p in runs.glob("*_s[0-9]") if (p / "checkpoint.pt").exists())
    if "default" in kinds:
        for name in ["covert", "noisy-covert", "late-covert", "greedy", *learners]:
            for guard in (None, {}):
                yield name, guard, [], {}
    if "robustness" in kinds:  # every BC seed, AMADP's first (its evaluations take minutes each here)
        for name in ["covert", *[n for n in learners if n.startswith("bc") or n == "amadp_s0"]]:
            yield name, {}, ["sensing.target_noise=10"], {}  # the guarded policy senses the noisy target too
            for guard in (None, {}):
                yield name, guard, ["covert.detector=sequential"], {}
    if "guidance" in kinds:
        for name in [n for n in learners if n.startswith("amadp")]:
            for guard in (None, {}) if name == "amadp_s0" else (None,):
                yield name, guard, [], {"covert_guidance": 1000.0}


def table(lines: list[dict]) -> str:
    """Markdown: one row per (policy, guard, condition), mean ± 95 % CI over training seeds."""
    from covert_hunt.evaluation.rollout import format_metric
    from covert_hunt.viz.figures import mean_ci95

    groups: dict[tuple, list[dict]] = {}
    for row in lines:
        family = row["policy"].rsplit("_s", 1)[0]
        guard = "—" if row["guard"] is None else ("guard" + "".join(f", {k}={v}" for k, v in row["guard"].items()))
        cond = ", ".join(row["env"] + [f"{k}={v}" for k, v in row["overrides"].items()]) or "default"
        groups.setdefault((family, cond, guard), []).append(row)
    cols = [("success", "success_rate", "pct"),
            ("violations after first covert", "violation_rate_after_first_covert", "pct"),
            ("violations (all steps)", "violation_rate", "pct"),
            ("first covert step (median)", "first_covert_step_median", "f0"),
            ("never covert", "never_covert_fraction", "pct"), ("detections per step", "detection_rate", "pct"),
            ("decisions changed", "changed", "pct")]
    out = ["| policy | condition | guard | seeds | " + " | ".join(c for c, _, _ in cols) + " |",
           "|" + "---|" * (len(cols) + 4)]
    for (family, cond, guard), rows in groups.items():
        for r in rows:
            st = r.get("guard_stats")
            r["changed"] = st["changed"] / max(st["decisions"], 1) if st else float("nan")
        cells = []
        for _, key, kind in cols:
            mean, half = mean_ci95([r[key] for r in rows])
            cells.append(format_metric(mean, kind, half))
        out.append(f"| {family} | {cond} | {guard} | {len(rows)} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs")
    ap.add_argument("--out", default="runs/guard_study")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--only", help="rows whose policy name starts with this")
    ap.add_argument("--skip", help="no rows whose policy name starts with this")
    ap.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS), help="which rows (default: all)")
    ap.add_argument("--table", action="store_true", help="print the finished rows as a markdown table and stop")
    args = ap.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    finished = [json.loads(line) for line in (out / "rows.jsonl").open()] if (out / "rows.jsonl").exists() else []
    if args.table:
        print(table(finished), end="")
        return
    done = {row["key"] for row in finished}
    claims = out / "claims"  # several processes may share OUT: each row is claimed by one
    claims.mkdir(exist_ok=True)
    for name, guard, env, over in rows(Path(args.runs), args.kinds):
        key = json.dumps([name, guard, env, over])
        if key in done or (args.only and not name.startswith(args.only)) or \
                (args.skip and name.startswith(args.skip)):
            continue
        claim = claims / hashlib.sha256(key.encode()).hexdigest()[:16]
        try:
            claim.open("x").close()
        except FileExistsError:
            continue
        cfg = EnvConfig().override(env)
        policy = policy_for(name, Path(args.runs), cfg, **over)
        if guard is not None:
            policy = CovertGuard(policy, cfg, **guard)
        start = time.perf_counter()
        ro = rollout(cfg, policy, make_target_policy("ddpg", cfg), args.episodes, 0, split="validation")
        m = summarise(ro)
        row = {"key": key, "policy": name, "guard": guard, "env": env, "overrides": over,
               **{k: m[k] for k in KEYS}, "wall_s": time.perf_counter() - start,
               "guard_stats": getattr(policy, "stats", None)}
        with (out / "rows.jsonl").open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(f"{name:14s} guard={guard} env={env} {over} success {100 * m['success_rate']:5.1f} "
              f"viol_after {100 * np.nan_to_num(m['violation_rate_after_first_covert'], nan=-1):5.2f} "
              f"first {m['first_covert_step_median']} det {100 * m['detection_rate']:.1f} "
              f"{row['wall_s']:.0f}s", flush=True)


if __name__ == "__main__":
    main()
