"""Contacts inside the integration against contacts once per decision, on the scripted hunters.

    python studies/contacts.py [--episodes 100] [--seed 0]

For each scripted hunter policy against the shipped DDPG evader, each ``world.contact_checks``
mode plays the same episodes and reports, over every decision of every episode: the deepest any
vehicle was inside an obstacle or beyond a wall when a check found it (``StepInfo.contact_depth``),
the closest two hunters came at a check (``closest_hunters``), the largest distance a hunter moved
in one decision (against V_1 T_d), hunter contacts per episode and success. With ``decision`` a
check sees only the end of each decision, so its depth and separation understate what happened
inside it; with ``substep`` every RK4 substep is checked.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.world import HuntWorld

POLICIES = ("covert", "noisy-covert", "greedy", "random")


def measure(cfg: EnvConfig, hunters: str, episodes: int, seed: int) -> dict:
    world = HuntWorld(cfg, batch_size=episodes)
    hunter, target = make_hunter_policy(hunters, cfg), make_target_policy("ddpg", cfg)
    world.reset(seed=seed)
    hunter.reset(episodes)
    target.reset(episodes)
    depth, closest, moved, contacts = 0.0, np.inf, 0.0, 0
    obs_h, obs_t = world.hunter_observations(), world.target_observation()
    while not world.done.all():
        before = world.hunter_positions().copy()
        *_, info = world.step(hunter.act(obs_h), target.act(obs_t))
        act = info.active
        depth = max(depth, float(info.contact_depth[act].max(initial=0.0)))
        closest = min(closest, float(info.closest_hunters[act].min(initial=np.inf)))
        moved = max(moved, float(np.linalg.norm(world.hunter_positions() - before, axis=-1)[act].max(initial=0.0)))
        contacts += int(info.collisions[act, :world.M].sum())
        obs_h, obs_t = world.hunter_observations(), world.target_observation()
    return {"depth": depth, "closest": closest, "moved": moved, "contacts": contacts / episodes,
            "success": float(world.captured.mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    base = EnvConfig()
    w = base.world
    print(f"limits: V_1 T_d = {w.hunter_max_speed * w.decision_period:.1f} m per decision, r_min = "
          f"{w.min_separation:.1f} m, one substep's travel {w.hunter_max_speed * base.dynamics.dt:.2f} m\n")
    print("| hunters | contact checks | deepest [m] | closest hunters [m] | largest move [m] | "
          "hunter contacts / episode | success | wall time [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for hunters in POLICIES:
        for mode in ("decision", "substep"):
            cfg = base.override([f"world.contact_checks={mode}"])
            start = time.perf_counter()
            r = measure(cfg, hunters, args.episodes, args.seed)
            print(f"| {hunters} | {mode} | {r['depth']:.3f} | {r['closest']:.2f} | {r['moved']:.2f} | "
                  f"{r['contacts']:.1f} | {r['success']:.0%} | {time.perf_counter() - start:.1f} |", flush=True)


if __name__ == "__main__":
    main()
