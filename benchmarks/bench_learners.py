"""Where a learner's time goes: AMADP's training step and decision, and the covert guard.

    python benchmarks/bench_learners.py [--threads 2] [--episodes 50 200] [--ddim-steps 10]
        [--sections train decision guard mlp]

Prints, for the paper preset (Table I) with an untrained network on a real dataset batch:

1. the training step's kernels (torch profiler, self time per step) with each one's achieved
   FLOP/s beside this machine's plain ``torch.matmul`` FLOP/s measured in the same run;
2. a decision's stages (denoiser with classifier-free guidance's second pass, D-guided sampling,
   inverse dynamics, features, the rest) for each batch of episodes, at the preset's denoising
   steps and at each of ``--ddim-steps``;
3. the guard's decision and its joint search against the same search written as (b, C**M) NumPy
   arrays, on the same inputs;
4. each MLP learner's training step (paper preset: BC, IQL, TD3+BC, MACQL, OMAR) with its FLOP/s
   against matmul's and the minutes its preset's steps take at that rate.

The reference rows run the same code with ATen's ``nn.Mish`` in place of the package's
(:class:`covert_hunt.learn.networks.Mish`), interleaved with the current rows in one run, so the
ratios compare like with like. Run nothing else meanwhile.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict
from contextlib import contextmanager

import numpy as np
import torch
from torch import nn
from torch.profiler import ProfilerActivity, profile
from torch.utils.flop_counter import FlopCounterMode

from bench_amadp import _median_time as median_time  # the benchmark beside this one
from covert_hunt.config import EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.data.schema import Dataset
from covert_hunt.learn import amadp, guidance, networks
from covert_hunt.learn.features import EgoFeatures
from covert_hunt.policies import guard_search, make_hunter_policy, make_target_policy
from covert_hunt.policies.guard import CovertGuard
from covert_hunt.world import HuntWorld


def matmul_flops(n: int = 1024) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(3):
        a @ b
    return 2 * n**3 / median_time(lambda: a @ b, 20)


def use_activation(module: nn.Module, reference: bool) -> None:
    """Every Mish in ``module`` as ATen's (reference) or the package's."""
    for parent in module.modules():
        for name, child in parent.named_children():
            if isinstance(child, (nn.Mish, networks.Mish)):
                setattr(parent, name, nn.Mish() if reference else networks.Mish())


def kernel_table(step, steps: int, peak: float, label: str) -> float:
    """Self time per step of the heaviest ATen kernels and their FLOP/s; returns the step's FLOP."""
    with FlopCounterMode(display=False) as counter:
        step()
    flops = {str(op).split(".")[-2] if "." in str(op) else str(op): n
             for op, n in counter.get_flop_counts()["Global"].items()}
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    rows = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in rows) / steps / 1e6
    print(f"  {label}: {total * 1e3:.1f} ms of kernel time a step, "
          f"{counter.get_total_flops() / 1e9:.2f} GFLOP -> {counter.get_total_flops() / total / 1e9:.0f} GFLOP/s "
          f"({counter.get_total_flops() / total / peak:.0%} of matmul)")
    for e in rows[:8]:
        t = e.self_cpu_time_total / steps / 1e6
        name = e.key.replace("aten::", "")
        rate = f"{flops[name] / t / 1e9:6.0f} GFLOP/s ({flops[name] / t / peak:4.0%})" if name in flops else ""
        print(f"    {name:<34s} {t * 1e3:6.2f} ms {t / total:4.0%}  {rate}")
    return counter.get_total_flops()


@contextmanager
def stage_timers(totals: dict):
    """Accumulate the wall time of a planner decision's stages into ``totals``."""
    patched = []

    def wrap(owner, attr, key):
        original = getattr(owner, attr)

        def timed(*args, **kwargs):
            t = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                totals[key] += time.perf_counter() - t

        setattr(owner, attr, timed)
        patched.append((owner, attr, original))

    wrap(networks.TemporalUNet, "forward", "denoiser (x2: guidance's unconditioned pass)")
    wrap(guidance.CovertGuidance, "__call__", "D-guided sampling's gradient")
    wrap(networks.InverseDynamics, "forward", "inverse dynamics")
    wrap(EgoFeatures, "__call__", "egocentric features")
    try:
        yield
    finally:
        for owner, attr, original in reversed(patched):
            setattr(owner, attr, original)


def decision_rows(learner, env_cfg, episodes: int, reference: bool, steps: int) -> tuple[float, dict]:
    """Mean wall time of a decision over one replanning period for ``episodes`` episodes at DDIM-``steps``,
    by stage."""
    use_activation(learner.ema.module, reference)
    policy = learner.policy(env_cfg, plan_options={"sampling_steps": steps})
    world = HuntWorld(env_cfg, batch_size=episodes)
    world.reset(seed=0, stream="validation")
    target = make_target_policy("ddpg", env_cfg)
    policy.reset(episodes)
    target.reset(episodes)
    totals = defaultdict(float)
    decisions = policy.replan_every
    with stage_timers(totals):
        start = time.perf_counter()
        for _ in range(decisions):
            world.step(policy.act(world.hunter_observations()), target.act(world.target_observation()))
        wall = time.perf_counter() - start
    use_activation(learner.ema.module, False)
    return wall / decisions, {k: v / decisions for k, v in totals.items()}


def guard_rows(env_cfg, episodes: int) -> None:
    """The guard's decision (its wrapped policy's time taken out) and its search, kernel vs arrays,
    around greedy pursuit: the worst case, a search at nearly every decision."""
    inner = make_hunter_policy("greedy", env_cfg)  # never covert: nearly every decision is searched
    guard = CovertGuard(inner, env_cfg)
    world = HuntWorld(env_cfg, batch_size=episodes)
    world.reset(seed=0, stream="validation")
    target = make_target_policy("ddpg", env_cfg)
    guard.reset(episodes)
    target.reset(episodes)
    captured = {}
    original = guard_search.pick_joint

    def keep_inputs(*args, **kwargs):
        captured["args"], captured["kwargs"] = args, kwargs
        return original(*args, **kwargs)

    guard_search.pick_joint = keep_inputs
    times = []
    try:
        for _ in range(60):
            obs = world.hunter_observations()
            t = time.perf_counter()
            inner.act(obs)
            t_inner = time.perf_counter() - t
            t = time.perf_counter()
            actions = guard.act(obs)
            times.append(time.perf_counter() - t - t_inner)
            world.step(actions, target.act(world.target_observation()))
    finally:
        guard_search.pick_joint = original
    b, M, C = captured["args"][1].shape
    args, kwargs = captured["args"], captured["kwargs"]
    kernel = median_time(lambda: original(*args, **kwargs), 10)
    arrays = median_time(lambda: guard_search.pick_joint_arrays(*args, **kwargs), 3)
    same = all(np.array_equal(a, b) for a, b in zip(original(*args, **kwargs),
                                                    guard_search.pick_joint_arrays(*args, **kwargs), strict=True))
    print(f"  guard, {episodes} episodes (greedy pursuit inside, its own time taken out): "
          f"median {np.median(times[10:]) * 1e3:.1f} ms a decision "
          f"({guard.stats['guarded'] / guard.stats['decisions']:.0%} of decisions searched)")
    print(f"    joint search over {C}**{M} = {C ** M:,} combinations x {b} episodes: compiled {kernel * 1e3:.1f} ms, "
          f"as (b, C**M) arrays {arrays * 1e3:.1f} ms ({arrays / kernel:.1f}x); same picks: {same}")


SECTIONS = ("train", "decision", "guard", "mlp")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--episodes", type=int, nargs="+", default=[50, 200])
    parser.add_argument("--repeats", type=int, default=3, help="interleaved repeats of each decision row")
    parser.add_argument("--ddim-steps", type=int, nargs="+", default=[10],
                        help="denoising step counts timed beside the preset's (docs/amadp.md: DDIM-10 measured "
                             "harmless on validation)")
    parser.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=SECTIONS,
                        help="what to measure (default: all four)")
    args = parser.parse_args()
    if min(args.threads, args.repeats, *args.episodes, *args.ddim_steps) < 1:
        parser.error("--threads, --repeats, --episodes and --ddim-steps must be >= 1")
    from covert_hunt.threads import set_threads
    set_threads(args.threads)  # torch's and the simulator kernel's
    env_cfg = EnvConfig()
    if "train" in args.sections or "decision" in args.sections:
        cfg = amadp.SPEC.make_config("paper")
        ds = Dataset(*collect(env_cfg, "mixed", 20, seed=0, target="scripted"))
        learner = amadp.SPEC.build(cfg, env_cfg)
        learner.attach(ds)
        if "train" in args.sections:  # the kernels' FLOP/s are read against this machine's matmul
            peak = matmul_flops()
            print(f"torch.matmul 1024x1024: {peak / 1e9:.0f} GFLOP/s on {args.threads} threads")
            train_rows(learner, cfg, peak)
        if "decision" in args.sections:
            decision_table(learner, cfg, env_cfg, args.episodes, args.repeats, args.ddim_steps)
    if "guard" in args.sections:
        print("\n3. Covert guard")
        for episodes in args.episodes:
            guard_rows(env_cfg, episodes)
    if "mlp" in args.sections:
        mlp_rows(env_cfg, matmul_flops())


def mlp_rows(env_cfg, peak: float, names=("bc", "iql", "td3bc", "macql", "omar")) -> None:
    """The MLP learners' step at their paper presets: compute-bound where FLOP/s is near matmul's."""
    from covert_hunt.learn.registry import learner as learner_spec

    print(f"\n4. MLP learners' training step (paper presets; torch.matmul {peak / 1e9:.0f} GFLOP/s)")
    ds = Dataset(*collect(env_cfg, "mixed", 20, seed=0, target="scripted"))
    for name in names:
        spec = learner_spec(name)
        cfg = spec.make_config("paper")
        learner = spec.build(cfg, env_cfg)
        learner.attach(ds)
        rng = np.random.default_rng(0)
        batches = [learner.sample(cfg.batch_size, rng) for _ in range(8)]
        for i in range(2):
            learner.update(batches[i], i)
        with FlopCounterMode(display=False) as counter:  # two steps: the delayed actor updates every other
            for i in (2, 3):
                learner.update(batches[i], i)
        flop = counter.get_total_flops() / 2

        def steps(learner=learner, batches=batches):
            for i in range(4, 8):
                learner.update(batches[i], i)

        step = median_time(steps, 3) / 4
        print(f"  {name:<6s} batch {cfg.batch_size:>4d}: {step * 1e3:6.1f} ms a step, {flop / 1e9:.2f} GFLOP -> "
              f"{flop / step / 1e9:.0f} GFLOP/s ({flop / step / peak:.0%} of matmul); "
              f"{cfg.train_steps} steps in {cfg.train_steps * step / 60:.1f} min")


def train_rows(learner, cfg, peak: float) -> None:
    rng = np.random.default_rng(0)

    def step():
        learner.update(learner.sample(cfg.batch_size, rng), 0)

    print("\n1. AMADP training step (paper preset, batch 32)")
    for _ in range(3):
        step()
    times = {"reference": [], "now": []}
    for _ in range(5):  # interleaved, so drifts of the machine hit both
        for kind in times:
            use_activation(learner.net, kind == "reference")
            times[kind].append(median_time(lambda: [step() for _ in range(5)], 1) / 5)
    for kind in times:
        use_activation(learner.net, kind == "reference")
        kernel_table(step, 10, peak, f"{kind} ({'nn.Mish' if kind == 'reference' else 'networks.Mish'})")
    ref, now = statistics.median(times["reference"]), statistics.median(times["now"])
    print(f"  step: reference {ref * 1e3:.1f} ms, now {now * 1e3:.1f} ms ({ref / now:.2f}x); "
          f"{cfg.train_steps} steps in {now * cfg.train_steps / 60:.1f} min")


def decision_table(learner, cfg, env_cfg, episode_counts: list[int], repeats: int, fewer: list[int]) -> None:
    """The preset's decision (DDIM ``sampling_steps``) with ATen's Mish (the reference) and now, and
    now at each of the ``fewer`` step counts; the speed issue's target reads the per-episode cost
    at the largest batch against the reference's at the smallest."""
    sc = cfg.sampling
    print(f"\n2. AMADP decision (DDIM {sc.sampling_steps} steps unless named, replanning every {sc.replan_every}, "
          f"decentralised: one joint plan per hunter)")
    learner.net.eval()
    kinds = {"reference": (True, sc.sampling_steps), "now": (False, sc.sampling_steps),
             **{f"now, DDIM-{n}": (False, n) for n in fewer if n != sc.sampling_steps}}
    per_episode = {}
    for episodes in episode_counts:
        runs = {kind: [] for kind in kinds}
        for _ in range(repeats):  # interleaved; the median of the repeats by wall time
            for kind, (reference, steps) in kinds.items():
                runs[kind].append(decision_rows(learner, env_cfg, episodes, reference, steps))
        rows = {kind: sorted(r, key=lambda row: row[0])[len(r) // 2] for kind, r in runs.items()}
        for kind, (wall, stages) in rows.items():
            parts = ", ".join(f"{k} {v * 1e3:.0f}" for k, v in stages.items())
            print(f"  {episodes} episodes, {kind}: {wall * 1e3:.0f} ms a decision ({wall / episodes * 1e3:.2f} ms an "
                  f"episode): {parts}, rest {(wall - sum(stages.values())) * 1e3:.0f} ms")
            per_episode[kind, episodes] = wall / episodes
        print("    ratio " + ", ".join(f"reference / {kind} {rows['reference'][0] / rows[kind][0]:.2f}x"
                                       for kind in kinds if kind != "reference"))
    small, large = min(episode_counts), max(episode_counts)
    if large > small:
        print(f"  per-episode cost at {large} episodes against the reference's at {small}: " + ", ".join(
            f"{kind} 1/{per_episode['reference', small] / per_episode[kind, large]:.1f}"
            for kind in kinds if kind != "reference"))


if __name__ == "__main__":
    main()
