"""Simulator benchmarks: integration error, core throughput, env throughput, SB3 PPO's loop.

Run with ``make bench`` (nothing else should be running: the figures are wall-clock). In one run:

1. integration error vs step size, worst of 6 seeds of 500 random decisions against dt = 0.05 s;
2. decision-steps/s of the batched core at B = 1, 64, 1024 and 4096 beside mpe2's ``simple_tag``
   (newest version; parallel env, 3 adversaries, 1 prey, 2 obstacles, continuous random actions);
3. env-steps/s of the single-episode envs and of the vector envs (random actions);
4. env-steps/s of Stable-Baselines3 PPO's whole training loop on the target's single env and on
   its vector env, same PPO settings.

Medians over repeats; ratios are taken within this run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from covert_hunt.config import DynamicsConfig, EnvConfig
from covert_hunt.physics.dynamics import VehicleDynamics
from covert_hunt.world import HuntWorld

DTS = (0.05, 0.1, 0.25, 0.5, 1.0)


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
    for dt in DTS:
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


def env_rate(make, steps: int, repeats: int = 3) -> float:
    """Median env-steps/s (episodes x steps) of a single or vector env under random actions."""
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    hunters = getattr(env, "possible_agents", None)
    n = getattr(env, "num_envs", 1)

    def actions():
        shape = (n, 2) if n > 1 else (2,)
        if hunters is None:
            return rng.uniform(-1, 1, shape)
        return {a: rng.uniform(-1, 1, shape) for a in hunters}

    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            out = env.step(actions())
            if n == 1 and _episode_over(out):
                env.reset()
        rates.append(n * steps / (time.perf_counter() - start))
    return statistics.median(rates)


def _episode_over(out) -> bool:
    term, trunc = out[2], out[3]
    if isinstance(term, dict):
        return any(term.values()) or any(trunc.values())
    return bool(np.any(term) or np.any(trunc))


def ppo_rate(vector: bool, timesteps: int) -> float:
    """Env-steps/s of SB3 PPO's whole loop (rollouts + updates), rollout 2048, batch 256."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from covert_hunt.env import CovertHuntTargetEnv
    from covert_hunt.env.sb3 import SB3VecEnv
    from covert_hunt.env.vector import TargetVectorEnv

    torch.set_num_threads(1)
    env = SB3VecEnv(TargetVectorEnv(64)) if vector else DummyVecEnv([CovertHuntTargetEnv])
    model = PPO("MlpPolicy", env, n_steps=2048 // env.num_envs, batch_size=256, seed=0, device="cpu")
    start = time.perf_counter()
    model.learn(timesteps)
    return model.num_timesteps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (smoke run)")
    args = parser.parse_args()
    scale = 0.05 if args.quick else 1.0

    seeds = (0,) if args.quick else tuple(range(6))
    rows = [integration_error(seed=seed) for seed in seeds]
    print(f"1. Integration error after 500 random decisions (10 000 s) vs dt = 0.05 s, worst of {len(seeds)} seeds")
    print(f"{'dt [s]':>8} {'final-position error [m]':>26} {'s / episode (2 vehicles)':>26}")
    for i, dt in enumerate(DTS):
        print(f"{dt:8.2f} {max(r[i][1] for r in rows):26.4f} {statistics.median(r[i][2] for r in rows):26.3f}")
    cfg = EnvConfig()
    print(f"Default dynamics.dt = {cfg.dynamics.dt} s "
          f"({int(cfg.world.decision_period / cfg.dynamics.dt)} RK4 substeps per decision)\n")

    base = mpe2_rate(max(200, int(20000 * scale)))
    tag = simple_tag().__name__.split(".")[-1]
    print("2. Batched core (random actions, observations included) beside mpe2")
    print(f"{'simulator':32s} {'B':>6} {'decision-steps/s':>18} {'x mpe2':>8}")
    print(f"{f'mpe2 {tag} (parallel)':32s} {1:6d} {base:18,.0f} {1.0:8.2f}")
    legacy = cfg.override(["world.contact_checks=decision"])
    for batch, steps in ((1, 4000), (64, 600), (1024, 100), (4096, 30)):
        rate = covert_hunt_rate(batch, max(5, int(steps * scale)), cfg)
        print(f"{'covert_hunt_v0 core':32s} {batch:6d} {rate:18,.0f} {rate / base:8.2f}")
        # contacts once per decision (the rule before 2026-12-17): what checking every substep costs
        old = covert_hunt_rate(batch, max(5, int(steps * scale)), legacy)
        print(f"{'  contacts once per decision':32s} {batch:6d} {old:18,.0f} {old / base:8.2f}")

    from covert_hunt.env import CovertHuntTargetEnv, covert_hunt_v0
    from covert_hunt.env.vector import HunterVectorEnv, TargetVectorEnv

    print("\n3. Envs (random actions; the target env's scripted hunters and the hunters' env's DDPG evader included)")
    print(f"{'env':44s} {'episodes':>8} {'env-steps/s':>14} {'x mpe2':>8}")
    envs = [("CovertHuntTarget-v0 (Gymnasium)", 1, CovertHuntTargetEnv, 2000),
            ("TargetVectorEnv (gymnasium.make_vec)", 64, lambda: TargetVectorEnv(64), 300),
            ("TargetVectorEnv (gymnasium.make_vec)", 1024, lambda: TargetVectorEnv(1024), 40),
            ("covert_hunt_v0 parallel_env (PettingZoo)", 1, covert_hunt_v0.parallel_env, 2000),
            ("HunterVectorEnv", 64, lambda: HunterVectorEnv(64), 300),
            ("HunterVectorEnv", 1024, lambda: HunterVectorEnv(1024), 40)]
    for name, n, make, steps in envs:
        rate = env_rate(make, max(5, int(steps * scale)))
        print(f"{name:44s} {n:8d} {rate:14,.0f} {rate / base:8.2f}")

    print("\n4. SB3 PPO on the target's side: whole training loop (rollout 2048, batch 256, 10 epochs, 1 torch thread)")
    single = ppo_rate(False, max(2048, int(8192 * scale)))
    vector = ppo_rate(True, max(2048, int(65536 * scale)))
    print(f"{'single env (DummyVecEnv of 1)':44s} {single:14,.0f} env-steps/s")
    print(f"{'SB3VecEnv(TargetVectorEnv(64))':44s} {vector:14,.0f} env-steps/s   x {vector / single:.1f}")


if __name__ == "__main__":
    main()
