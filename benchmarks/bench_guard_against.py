"""The covert guard's decision time, this tree against another checkout's, interleaved in one run.

    git worktree add /tmp/before REV
    python benchmarks/bench_guard_against.py --other /tmp/before [--episodes 50 200] [--rounds 3]

Each round times, in a fresh process per tree (one thread), 60 decisions of the guard around greedy
pursuit (never covert: nearly every decision is searched) against the shipped DDPG evader on the
same validation episodes, its wrapped policy's own time taken out, and prints the median of the
last 50 decisions. Rounds alternate the trees, so a drift of the machine falls on both; the ratio
of the medians is the figure. Run nothing else meanwhile.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

# Run in the child process: only APIs that the guard has had since it was written.
CHILD = r"""
import inspect, sys, time
import numpy as np
from covert_hunt import threads
from covert_hunt.config import EnvConfig
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.guard import CovertGuard
from covert_hunt.world import HuntWorld

threads.set_threads(1)
episodes = int(sys.argv[1])
cfg = EnvConfig()
inner = make_hunter_policy("greedy", cfg)
guard = CovertGuard(inner, cfg)
world = HuntWorld(cfg, batch_size=episodes)
# trees older than the seed streams know one stream only
world.reset(seed=0, **({"stream": "validation"} if "stream" in inspect.signature(world.reset).parameters else {}))
target = make_target_policy("ddpg", cfg)
guard.reset(episodes)
target.reset(episodes)
times = []
for _ in range(60):
    obs = world.hunter_observations()
    start = time.perf_counter()
    inner.act(obs)
    inner_s = time.perf_counter() - start
    start = time.perf_counter()
    actions = guard.act(obs)
    times.append(time.perf_counter() - start - inner_s)
    world.step(actions, target.act(world.target_observation()))
print(float(np.median(times[10:])))
"""


def decision_s(src: Path, episodes: int) -> float:
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD, str(episodes)], env=env, capture_output=True, text=True)
    if out.returncode:
        sys.exit(f"the guard of {src} did not run: {out.stderr.strip().splitlines()[-1]}")
    return float(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--other", required=True, type=Path, help="root of the other checkout (its src/ is imported)")
    p.add_argument("--episodes", type=int, nargs="+", default=[50, 200])
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args(argv)
    here = Path(__file__).resolve().parents[1] / "src"
    other = args.other.resolve() / "src"
    if not (other / "covert_hunt").is_dir():
        sys.exit(f"--other {args.other}: no src/covert_hunt there; give the root of a checkout (git worktree add)")
    for episodes in args.episodes:
        times = {"other": [], "this": []}
        for _ in range(args.rounds):
            times["other"].append(decision_s(other, episodes))
            times["this"].append(decision_s(here, episodes))
        o, t = statistics.median(times["other"]), statistics.median(times["this"])
        print(f"guard, {episodes} episodes, greedy inside: other tree {o * 1e3:.1f} ms, this tree {t * 1e3:.1f} ms "
              f"a decision ({o / t:.2f}x; medians of {args.rounds} interleaved rounds)")


if __name__ == "__main__":
    main()
