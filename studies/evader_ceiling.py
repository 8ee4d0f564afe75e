"""How often can *any* evader escape? The escape rate of several target policies against the
greedy and noisy hunters, at the calibrated target speed V_2 = 0.2 m/s and at faster ones.

Issue 3 asks that the DDPG evader escape the greedy and noisy hunters more often than the
scripted evader. This script measures the ceiling that the game itself puts on that: besides the
scripted and the shipped DDPG evader it plays two hand-made strategies (run for the widest gap
between the known hunters; the same, pulled towards the arena centre, away from the corners
where walls help close the ring), and repeats the scripted and gap-seeking ones with the target
as fast as the hunters (V_1 = 0.3 m/s) and faster. The DDPG evader only plays at V_2 = 0.2 m/s,
the speed it was trained at.

    .venv/bin/python studies/evader_ceiling.py [--episodes 200] [--out results.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.evaluation.rollout import rollout
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.base import Policy, avoidance, velocity_to_action
from covert_hunt.policies.decode import decode_target

HUNTERS = ("greedy", "noisy-greedy", "noisy-covert")
SPEEDS = (0.2, 0.3, 0.35)


class GapSeeker(Policy):
    """Flee along the bisector of the widest angular gap between the hunters it knows, pushed
    off walls and obstacles, and pulled towards the arena centre with weight ``centre``."""

    def __init__(self, cfg, centre: float = 0.0):
        super().__init__(cfg)
        self.centre = centre
        self.name = f"gap-seeker (centre {centre:g})"

    def act(self, obs):
        w = self.cfg.world
        view = decode_target(obs, self.target_layout, w.arena_size)
        rel = view.hunters - view.position[:, None]
        bearings = np.arctan2(rel[..., 1], rel[..., 0])
        heading = view.heading.copy()
        for b in range(len(bearings)):
            known = np.sort(bearings[b][view.known[b]])
            if known.size == 1:
                heading[b] = -rel[b][view.known[b]][0]
            elif known.size > 1:
                gaps = np.diff(np.r_[known, known[0] + 2 * np.pi])
                i = int(np.argmax(gaps))
                aim = known[i] + gaps[i] / 2
                heading[b] = np.cos(aim), np.sin(aim)
        heading /= np.maximum(np.linalg.norm(heading, axis=-1, keepdims=True), 1e-9)
        centre = (w.arena_size / 2 - view.position) / w.arena_size
        push = avoidance(view.position[:, None], view.obstacles, w.arena_size, 120.0)[:, 0]
        desired = heading + 2.0 * push + self.centre * centre
        unit = desired / np.maximum(np.linalg.norm(desired, axis=-1, keepdims=True), 1e-9)
        return velocity_to_action(unit * w.target_max_speed, w.target_max_speed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--out", default=None, help="write the rows here as JSON")
    args = parser.parse_args()
    rows, start = [], time.perf_counter()
    print("| V_2 [m/s] | hunters | target | escape rate | mean decisions to capture |\n|---|---|---|---|---|")
    for speed in SPEEDS:
        cfg = EnvConfig().override([f"world.target_max_speed={speed}"])
        targets = [make_target_policy("scripted", cfg), GapSeeker(cfg), GapSeeker(cfg, centre=3.0)]
        if speed == 0.2:
            targets.insert(1, make_target_policy("ddpg", cfg))
        for hunters in HUNTERS:
            for target in targets:
                ro = rollout(cfg, make_hunter_policy(hunters, cfg), target, args.episodes, seed=0, split="validation")
                steps = float(ro.lengths[ro.captured].mean()) if ro.captured.any() else float("nan")
                row = {"target_speed": speed, "hunters": hunters, "target": target.name,
                       "escape_rate": float(1 - ro.captured.mean()), "steps_to_capture_mean": steps}
                rows.append(row)
                print(f"| {speed} | {hunters} | {target.name} | {row['escape_rate']:.1%} | {steps:.1f} |", flush=True)
    print(f"({args.episodes} episodes per row, seed 0, {time.perf_counter() - start:.0f} s)")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
