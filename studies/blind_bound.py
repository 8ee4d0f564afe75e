"""Can any formation be covert against a target that no hunter senses? (issue 12, docs/guard.md)

    python studies/blind_bound.py [--set KEY=VALUE ...]

A guard only moves hunters; every transmitter still sends once per step. While the target is
more than R_1 (``world.sensing_radius``) from every hunter, its position is unknown, so a
formation is safe only if it is covert wherever the target may be. This scans formations — the
jammer at the centre, the M - 1 transmitters evenly round it at ``spread`` metres — against
targets on rings at R_1 and beyond from the nearest hunter, every 1 degree, and prints the least
D over the directions (in multiples of the bound) and the share of directions that are covert. The channel is
the configuration's (world.scenario.step_divergence, eq. 8-11); no simulation.

The short form of the same answer comes first: an unsensed target is more than R_1 from the
jammer too, and at that jammer distance every transmitter must be farther from the target than
world.scenario.CovertRadius(R_1) — compared here with the arena's diagonal, the farthest any
hunter can be from anything in it.
"""

from __future__ import annotations

import argparse

import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.physics.covert import covert_bound
from covert_hunt.world.scenario import CovertRadius, step_divergence

SPREADS = (30.0, 120.0, 300.0, 600.0)
BEYOND = (0.0, 200.0, 700.0)    # metres beyond R_1 from the nearest hunter


def blind_table(cfg: EnvConfig, spreads=SPREADS, beyond=BEYOND, directions: int = 360) -> list[dict]:
    M, r1 = cfg.world.num_hunters, cfg.world.sensing_radius
    bound = covert_bound(cfg.covert.epsilon)
    angles = 2 * np.pi * np.arange(M - 1) / (M - 1) + np.pi / (M - 1)
    phi = 2 * np.pi * np.arange(directions) / directions
    rows = []
    for spread in spreads:
        hunters = np.r_[[[0.0, 0.0]], spread * np.c_[np.cos(angles), np.sin(angles)]]       # (M, 2)
        for extra in beyond:
            # walk out along each direction until the nearest hunter is R_1 + extra away
            u = np.c_[np.cos(phi), np.sin(phi)]
            r = np.full(directions, r1 + extra)
            for _ in range(60):
                near = np.linalg.norm(u[:, None] * r[:, None, None] - hunters, axis=-1).min(-1)
                r += (r1 + extra) - near
            target = u * r[:, None]
            d = step_divergence(np.linalg.norm(target[:, None] - hunters, axis=-1), cfg) / bound
            rows.append({"spread_m": spread, "nearest_m": r1 + extra, "least_D_over_bound": float(d.min()),
                         "covert_share": float((d <= 1.0).mean())})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a config override")
    args = parser.parse_args()
    cfg = EnvConfig().override(args.set)
    print(f"M = {cfg.world.num_hunters}, R_1 = {cfg.world.sensing_radius:.0f} m, bound 2 eps^2 = "
          f"{covert_bound(cfg.covert.epsilon):.4f}, L = {cfg.covert.channel_uses}")
    radius = float(CovertRadius(cfg)(cfg.world.sensing_radius))
    print(f"jammer {cfg.world.sensing_radius:.0f} m from the target: every transmitter must be beyond {radius:.0f} m "
          f"of it; the arena's diagonal is {np.sqrt(2) * cfg.world.arena_size:.0f} m")
    print("transmitters at [m] | target's nearest hunter [m] | least D / bound | directions covert")
    for row in blind_table(cfg):
        print(f"{row['spread_m']:19.0f} | {row['nearest_m']:27.0f} | {row['least_D_over_bound']:15.1f} | "
              f"{row['covert_share']:.0%}")


if __name__ == "__main__":
    main()
