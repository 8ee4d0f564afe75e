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

from covert_hunt.config import EnvConfig
from covert_hunt.evaluation.rollout import rollout
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.scripted_evader import GapSeekingEvader

HUNTERS = ("greedy", "noisy-greedy", "noisy-covert")
SPEEDS = (0.2, 0.3, 0.35)


def GapSeeker(cfg, centre: float = 0.0) -> GapSeekingEvader:  # noqa: N802 (the table's name for it)
    """The package's gap-seeking evader with centre pull ``centre`` (0: none), named for the table."""
    policy = GapSeekingEvader(cfg, centre=centre)
    policy.name = f"gap-seeker (centre {centre:g})"
    return policy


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
