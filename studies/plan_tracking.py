"""Are a diffusion planner's violations in its plans or in their execution? Closed loop.

    python studies/plan_tracking.py runs/paper/stages/train-amadp-s0-*/run [--episodes 10]
        [--set covert_guidance=300]

Plays ``--episodes`` episodes against the DDPG evader (seed 0) and, at every decision, compares
the state each hunter's plan asked for (the planned step the inverse dynamics acts toward) with
where the hunters and the target are after the decision. Over the steps from each episode's first
covert step on it prints:

* the covert share of the *planned* formation (D of the planned hunter-target distances) and of
  the *executed* one, and the share planned covert but executed not (what execution loses);
* per hunter: planned and executed distance to the target, the planned-vs-executed error of the
  relative position, and its two parts: the target's predicted position and the hunter's own.

Planned covert ~ executed covert with metre-scale tracking: the plans themselves are not covert.
docs/amadp.md quotes its figures. ``--set`` takes the planner's sampling options
(:func:`covert_hunt.learn.amadp.make_policy`).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from covert_hunt.evaluation.rollout import first_covert_index
from covert_hunt.learn.features import _TGT, PLAN_UNIT, planned_relative_positions
from covert_hunt.learn.runs import load_policy
from covert_hunt.physics import covert
from covert_hunt.policies import make_target_policy
from covert_hunt.world import scenario
from covert_hunt.world.core import HuntWorld


def planned_states(planner) -> tuple[np.ndarray, np.ndarray]:
    """The step each hunter acts toward: its position relative to the planned target and the
    planned target's position [m], (B, M, 2) each (the planner's age already advanced)."""
    plan = torch.as_tensor(planner.plan)
    B, M, H, _ = plan.shape
    step = np.minimum(planner.age - 1 + planner.lookahead, H - 1)
    rel, _ = planned_relative_positions(plan, planner.plan_norm, torch.as_tensor(planner.origin), planner.frame)
    raw = plan * planner.plan_norm.std + planner.plan_norm.mean
    target = raw[..., _TGT].numpy() * PLAN_UNIT + planner.origin[:, :, None, 2:]
    b = np.arange(B)
    return rel.numpy()[b, :, step], target[b, :, step]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a trained AMADP or MADiff run folder")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--set", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                    help="planner sampling options; repeat the flag or list several")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    overrides = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    planner = load_policy(args.run, **overrides)
    if not hasattr(planner, "plan"):
        raise SystemExit(f"{args.run} is not a diffusion planner's run (AMADP or MADiff)")
    cfg, n, M = planner.cfg, args.episodes, planner.cfg.world.num_hunters
    world = HuntWorld(cfg, batch_size=n)
    world.reset(seed=0, stream="validation")
    evader = make_target_policy("ddpg", cfg)
    planner.reset(n)
    evader.reset(n)
    rec = {k: [] for k in ("active", "planned", "executed", "error", "target_error", "own_error")}
    while not world.done.all():
        active = ~world.done
        actions = planner.act(world.hunter_observations())
        rel, target = planned_states(planner)
        world.step(actions, evader.act(world.target_observation()))
        pos = world.vehicles[..., :2]
        hunters, tgt = pos[:, :M], pos[:, M:M + 1]
        for key, value in (("active", active), ("planned", np.linalg.norm(rel, axis=-1)),
                           ("executed", np.linalg.norm(hunters - tgt, axis=-1)),
                           ("error", np.linalg.norm(rel - (hunters - tgt), axis=-1)),
                           ("target_error", np.linalg.norm(target - tgt, axis=-1)),
                           ("own_error", np.linalg.norm(rel + target - hunters, axis=-1))):
            rec[key].append(value)
    r = {k: np.stack(v) for k, v in rec.items()}
    bound = covert.covert_bound(cfg.covert.epsilon)
    planned_ok = scenario.step_divergence(r["planned"], cfg) <= bound
    executed_ok = scenario.step_divergence(r["executed"], cfg) <= bound
    t = np.arange(len(r["active"]))[:, None]
    first = first_covert_index(executed_ok, r["active"])
    after = r["active"] & (first[None] >= 0) & (t >= first[None])
    print(f"{args.run}: {n} episodes, {after.sum()} steps after the first covert step {overrides or ''}")
    print(f"covert share: planned {planned_ok[after].mean():.3f}, executed {executed_ok[after].mean():.3f}; "
          f"planned covert but executed not {(planned_ok & ~executed_ok)[after].mean():.3f}")
    print("| hunter | planned d [m] | executed d [m] | error median / q90 [m] | target's part | own part |")
    print("|---|---|---|---|---|---|")
    for i in range(M):
        med = {k: np.median(r[k][..., i][after]) for k in ("planned", "executed", "error", "target_error",
                                                           "own_error")}
        q90 = np.quantile(r["error"][..., i][after], 0.9)
        print(f"| {'jammer' if i == 0 else f'transmitter {i}'} | {med['planned']:.0f} | {med['executed']:.0f} | "
              f"{med['error']:.1f} / {q90:.1f} | {med['target_error']:.1f} | {med['own_error']:.1f} |")


if __name__ == "__main__":
    main()
