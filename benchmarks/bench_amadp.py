"""AMADP cost on this machine: training step, planning call, and the speed/quality trade-off.

    python benchmarks/bench_amadp.py                      # timings with an untrained network
    python benchmarks/bench_amadp.py --run runs/amadp     # plus success rate per sampler setting
                                                          # and the vehicle-followed, D-guided row
                                                          # (any AMADP or MADiff run folder)

Timings are medians of repeats; run nothing else meanwhile.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch

from covert_hunt.config import EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.data.schema import Dataset
from covert_hunt.learn import amadp
from covert_hunt.learn.features import PLAN_FEATURES as FEATURES
from covert_hunt.learn.planner import make_scheduler, sample_plans


def _median_time(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", help="trained AMADP run folder: also measure success per setting")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", help="write the rows as JSON")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = amadp.SPEC.make_config("paper")
    env_cfg = EnvConfig()
    M = env_cfg.world.num_hunters
    ds = Dataset(*collect(env_cfg, "mixed", 20, seed=0, target="scripted"))  # a real batch, seconds to make
    learner = amadp.SPEC.build(cfg, env_cfg)
    learner.attach(ds)
    net = learner.net
    print(f"AMADP paper preset: {sum(p.numel() for p in net.parameters()):,} denoiser parameters, "
          f"{sum(p.numel() for p in learner.inv.parameters()):,} inverse-dynamics parameters, "
          f"{args.threads} torch threads")
    rng = np.random.default_rng(0)

    def train_step():
        learner.update(learner.sample(cfg.batch_size, rng), 0)

    # the learner's fused Adam beside the per-tensor loop it replaced, interleaved in one run
    fused_opt = learner.opt
    loop_opt = torch.optim.Adam([p for g in fused_opt.param_groups for p in g["params"]], lr=cfg.learning_rate,
                                foreach=False)
    times = {"fused": [], "per-tensor": []}
    for _ in range(5):
        for kind, opt in (("fused", fused_opt), ("per-tensor", loop_opt)):
            learner.opt = opt
            times[kind].append(_median_time(lambda: [train_step() for _ in range(5)], repeats=1) / 5)
    learner.opt = fused_opt
    # the inverse dynamics on every pair of each window (the default until 2026-12-19), interleaved too
    every = amadp.SPEC.build(amadp.SPEC.make_config("paper", inverse_pairs=0), env_cfg)
    every.attach(ds)
    times["all pairs"] = []
    for _ in range(5):
        times["all pairs"].append(_median_time(
            lambda: [every.update(every.sample(cfg.batch_size, rng), 0) for _ in range(5)], repeats=1) / 5)
    step = statistics.median(times["fused"])
    unfused = statistics.median(times["per-tensor"])
    all_pairs = statistics.median(times["all pairs"])
    print(f"train step (batch {cfg.batch_size}, sampling included): {step * 1e3:.0f} ms -> {cfg.train_steps} steps "
          f"in {step * cfg.train_steps / 60:.1f} min (per-tensor Adam: {unfused * 1e3:.0f} ms, "
          f"{unfused / step:.2f}x; inverse dynamics on all pairs: {all_pairs * 1e3:.0f} ms, {all_pairs / step:.2f}x)")
    net.eval()
    plans = args.episodes * M  # decentralised: one joint plan per hunter per episode
    first = torch.zeros(plans, M, FEATURES)
    state = torch.zeros(plans, M, net.state_dim)
    cond = torch.ones(plans, 2)
    rows = []
    for sampler, steps in (("ddim", 5), ("ddim", 10), ("ddim", 20), ("ddpm", 200)):
        s = make_scheduler(sampler, amadp.scheduler_config(cfg))

        def plan(sampler=sampler, steps=steps, s=s):
            sample_plans(net, s, first, cond, torch.zeros(plans), steps, cfg.sampling.guidance,
                         0.5, torch.Generator().manual_seed(0), state=state)

        per_call = _median_time(plan, repeats=3 if steps <= 20 else 1)
        calls = 500 / cfg.sampling.replan_every  # worst case: every episode runs the full horizon
        row = {"sampler": sampler, "steps": steps, "plan_call_s": per_call,
               "eval_upper_bound_s": per_call * calls}
        print(f"{sampler}-{steps:<4d} one planning call for {args.episodes} episodes x {M} hunters: "
              f"{per_call:.2f} s; {args.episodes} full-length episodes <= {per_call * calls / 60:.1f} min")
        rows.append(row)
    if args.run:
        from covert_hunt.evaluation.rollout import rollout, summarise
        from covert_hunt.learn.runs import load_run
        from covert_hunt.policies import make_target_policy

        run = load_run(args.run)
        if run.algorithm not in ("amadp", "madiff"):
            raise SystemExit(f"--run: '{args.run}' is a {run.algorithm} run, not a diffusion planner's")
        # the paper preset's @ row (docs/amadp.md): D-guided plans followed by the vehicle model
        rows.append({"sampler": run.cfg.sampling.sampler, "steps": run.cfg.sampling.sampling_steps,
                     "plan_options": {"inverse_model": "vehicle", "covert_guidance": 1000.0}})
        for row in rows:
            options = row.get("plan_options")
            policy = (run.policy(plan_options=options) if options else
                      run.policy(sampler=row["sampler"], steps=row["steps"]))
            t = time.perf_counter()
            m = summarise(rollout(policy.cfg, policy, make_target_policy("ddpg", run.env_cfg), args.episodes,
                                  seed=0, split="validation"))
            row.update(success_rate=m["success_rate"], violation_rate=m["violation_rate"],
                       eval_wall_s=time.perf_counter() - t)
            label = f"{row['sampler']}-{row['steps']}" + (" vehicle model, D-guided (w = 1000)" if options else "")
            print(f"{run.algorithm} {label}: success {m['success_rate']:.1%}, "
                  f"violations {m['violation_rate']:.1%}, {args.episodes} episodes in {row['eval_wall_s']:.0f} s")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=2)
    np.set_printoptions()


if __name__ == "__main__":
    main()
