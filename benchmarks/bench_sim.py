"""Simulator benchmarks: integration error vs step size, and decision-steps per second.

Run with ``make bench`` (nothing else should be running: the figures are wall-clock). Prints
medians over repeats, and the ratio to mpe2's ``simple_tag`` (newest version) parallel env (3 adversaries,
1 prey, 2 obstacles, continuous actions, random actions) measured in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from covert_hunt.config import DynamicsConfig, EnvConfig
from covert_hunt.physics.dynamics import VehicleDynamics
from covert_hunt.world import HuntWorld


def integration_error(decisions: int = 500, seed: int = 0) -> list[tuple[float, float, float]]:
    """Final-position error after ``decisions`` random 20 s commands, against dt = 0.05 s.

    One hunter and one target (their limits differ), commands redrawn every decision.
    Returns rows (dt, worst final-position error [m], seconds per simulated episode).
    """
    rng = np.random.default_rng(seed)
    cmds = np.stack([rng.uniform(-np.pi, np.pi, (decisions, 2)),
                     rng.uniform(0.0, 1.0, (decisions, 2)) * [0.3, 0.2]], -1)
    vmax, amax = np.array([0.3, 0.2]), np.array([0.01, 0.02])
    finals, rows = {}, []
    for dt in (0.05, 0.1, 0.25, 0.5, 1.0):
        dyn = VehicleDynamics(DynamicsConfig(dt=dt))
        s = np.zeros((2, 8))
        dyn.advance(s, cmds[0], vmax, amax, np.zeros((2, 2)), 20.0)  # compile outside the clock
        s[:] = 0.0
        start = time.perf_counter()
        for c in cmds:
            dyn.advance(s, c, vmax, amax, np.zeros((2, 2)), 20.0)
        wall = time.perf_counter() - start
        finals[dt] = s[:, :2].copy()
        rows.append((dt, float(np.linalg.norm(s[:, :2] - finals[0.05], axis=1).max()), wall))
    return rows


def covert_hunt_rate(batch: int, steps: int, cfg: EnvConfig, repeats: int = 3) -> float:
    """Median decision-steps/s (episodes x steps) of the batched core under random actions,
    observations included, finished episodes reset in place."""
    world = HuntWorld(cfg, batch_size=batch)
    world.reset(seed=0)
    rng = np.random.default_rng(0)
    ha = rng.uniform(-1, 1, (16, batch, cfg.world.num_hunters, 2))
    ta = rng.uniform(-1, 1, (16, batch, 2))
    world.step(ha[0], ta[0])
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for k in range(steps):
            world.step(ha[k % 16], ta[k % 16])
            world.hunter_observations()
            world.target_observation()
            if world.done.any():
                world.reset(mask=world.done)
        rates.append(batch * steps / (time.perf_counter() - start))
    return statistics.median(rates)


def simple_tag():
    """mpe2's newest simple_tag module (mpe2 1.2 ships v4; earlier releases v3)."""
    import importlib
    import pkgutil

    import mpe2  # a dev dependency: a missing one is an error, not an n/a column

    versions = sorted(m.name for m in pkgutil.iter_modules(mpe2.__path__) if m.name.startswith("simple_tag_v"))
    if not versions:
        raise ImportError(f"mpe2 {getattr(mpe2, '__version__', '?')} has no simple_tag_v* module")
    return importlib.import_module(f"mpe2.{versions[-1]}")


def mpe2_rate(steps: int, repeats: int = 3) -> float:
    """Median steps/s of mpe2 simple_tag (parallel API, continuous, random actions)."""
    env = simple_tag().parallel_env(num_good=1, num_adversaries=3, num_obstacles=2,
                                     continuous_actions=True, max_cycles=500)
    env.reset(seed=0)
    for a in env.possible_agents:
        env.action_space(a).seed(0)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            if not env.agents:
                env.reset()
            env.step({a: env.action_space(a).sample() for a in env.agents})
        rates.append(steps / (time.perf_counter() - start))
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (smoke run)")
    args = parser.parse_args()
    scale = 0.1 if args.quick else 1.0

    print("Integration error after 500 random decisions (10 000 s), vs dt = 0.05 s")
    print(f"{'dt [s]':>8} {'final-position error [m]':>26} {'s / episode (2 vehicles)':>26}")
    for dt, err, wall in integration_error():
        print(f"{dt:8.2f} {err:26.4f} {wall:26.3f}")
    cfg = EnvConfig()
    print(f"\nDefault dynamics.dt = {cfg.dynamics.dt} s "
          f"({int(cfg.world.decision_period / cfg.dynamics.dt)} RK4 substeps per decision)\n")

    base = mpe2_rate(int(20000 * scale))
    tag = simple_tag().__name__.split(".")[-1]
    print(f"{'simulator':32s} {'B':>6} {'decision-steps/s':>18} {'x mpe2':>8}")
    print(f"{f'mpe2 {tag} (parallel)':32s} {1:6d} {base:18,.0f} {1.0:8.2f}")
    for batch, steps in ((1, 2000), (64, 400), (1024, 60)):
        rate = covert_hunt_rate(batch, max(5, int(steps * scale)), cfg)
        print(f"{'covert_hunt_v0 core':32s} {batch:6d} {rate:18,.0f} {rate / base:8.2f}")


if __name__ == "__main__":
    main()
