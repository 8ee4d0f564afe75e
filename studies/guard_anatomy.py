"""Why does a guarded policy still violate the bound? Each violation, classified. Closed loop.

    python studies/guard_anatomy.py runs/paper/stages/train-bc-s2-*/run [--episodes 50]
        [--guard-opt margin=0.3 ...]
    python studies/guard_anatomy.py covert            # a scripted hunter policy by name

Plays ``--episodes`` episodes (seed 0) of the run's policy inside :class:`CovertGuard` against
the DDPG evader and, for every step from each episode's first covert step on that violates the
bound, asks what the guard predicted for the actions it returned:

* **blind**: no target position (unsensed beyond the guard's memory): nothing was predicted;
* **foreseen**: the returned actions' predicted worst-case D was already over the bound (no
  joint candidate met it: the formation could not be mended in one decision);
* **missed**: predicted under the bound, but the step was not covert: a prediction error. For
  these it splits the error: D of the *true* hunter positions with the guard's *predicted*
  target ("target part" covert → the target's motion was the miss) and the error of the
  guard's target prediction in metres.

It also prints, for the foreseen ones, how many decisions before the guard last met its budget
(a long run of foreseen steps is a formation driven out of reach; a short one a sudden turn).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from covert_hunt.config import EnvConfig
from covert_hunt.learn.runs import load_policy
from covert_hunt.physics import covert
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.guard import CovertGuard
from covert_hunt.policies.guard_config import guard_options
from covert_hunt.world import scenario
from covert_hunt.world.core import HuntWorld


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a trained run folder, or a scripted hunter policy's name")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--guard-opt", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                    help="guard options; repeat the flag or list several (as `covert-hunt evaluate --guard-opt`)")
    ap.add_argument("--trace", action="store_true", help="print the worst episode's violations decision by decision")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    opts = guard_options(dict(kv.split("=", 1) for kv in args.guard_opt))
    try:
        policy = load_policy(args.run)
        cfg = policy.cfg
    except Exception:  # a scripted policy's name
        cfg = EnvConfig()
        policy = make_hunter_policy(args.run, cfg)
    guard = CovertGuard(policy, cfg, **opts)
    target = make_target_policy("ddpg", cfg)
    world = HuntWorld(cfg, batch_size=args.episodes)
    world.reset(seed=args.seed, stream="validation")
    guard.reset(args.episodes)
    target.reset(args.episodes)
    bound = world.kl_bound
    rec = {k: [] for k in ("kl", "active", "pred", "met", "tgt_pred", "tgt_true", "hunters", "once")}
    while not world.done.all():
        obs = world.hunter_observations()
        act = guard.act(obs)
        tgt_pred = guard.predicted_target.copy()
        rec["pred"].append(guard.predicted_divergence.copy())
        rec["met"].append(guard.met.copy())
        rec["once"].append(guard.covert_once)
        _, _, _, info = world.step(act, target.act(world.target_observation()))
        rec["kl"].append(info.kl)
        rec["active"].append(info.active)
        rec["tgt_pred"].append(tgt_pred)
        rec["tgt_true"].append(world.vehicles[:, -1, :2].copy())
        rec["hunters"].append(world.vehicles[:, :-1, :2].copy())
    r = {k: np.stack(v) for k, v in rec.items()}
    ok = (r["kl"] <= bound) & r["active"]
    first = np.where(ok.any(0), ok.argmax(0), 10**9)
    after = r["active"] & (np.arange(len(ok))[:, None] >= first[None])
    bad = after & (r["kl"] > bound)
    pred = r["pred"]
    blind = bad & np.isnan(pred)
    foreseen = bad & (pred > bound)
    missed = bad & (pred <= bound)
    dist_hp = np.linalg.norm(r["hunters"] - r["tgt_pred"][:, :, None], axis=-1)
    d_hp = scenario.step_divergence(dist_hp, cfg)
    target_part = missed & (d_hp <= bound)
    err = np.linalg.norm(r["tgt_pred"] - r["tgt_true"], axis=-1)
    n_after, n_bad = int(after.sum()), int(bad.sum())
    print(f"{args.run}: {args.episodes} episodes, guard {opts or 'defaults'}; success {world.captured.mean():.0%}")
    print(f"steps after first covert {n_after}, violating {n_bad} ({n_bad / max(n_after, 1):.2%}); "
          f"bound {covert.covert_bound(cfg.covert.epsilon):.4f}")
    for name, m in (("blind", blind), ("foreseen", foreseen), ("missed", missed)):
        print(f"  {name:9s} {int(m.sum()):5d}  ({m.sum() / max(n_bad, 1):.0%} of violations)")
    if missed.any():
        print(f"  missed: covert with the true hunters and the predicted target {target_part.sum() / missed.sum():.0%} "
              f"(the target's motion was the miss); target prediction error median "
              f"{np.median(err[missed]):.1f} m vs {np.median(err[after & ~bad]):.1f} m at covert steps; "
              f"median D / bound {np.median(r['kl'][missed]) / bound:.2f}")
    if foreseen.any():
        print(f"  foreseen: median D / bound {np.median(r['kl'][foreseen]) / bound:.2f}; "
              f"episodes with any {int(foreseen.any(0).sum())}; the guard still counting the formation "
              f"as forming (never covert by its own estimate) at {(foreseen & ~r['once']).sum()} of them")
        runs = []
        for b in np.flatnonzero(foreseen.any(0)):
            t = np.flatnonzero(foreseen[:, b])
            starts = t[np.r_[True, np.diff(t) > 1]]
            ends = t[np.r_[np.diff(t) > 1, True]]
            runs += list(ends - starts + 1)
        runs = np.array(runs)
        print(f"  foreseen runs (consecutive decisions): {len(runs)}, length median {np.median(runs):.0f}, "
              f"max {runs.max()}, share of foreseen steps in runs >= 5: {runs[runs >= 5].sum() / runs.sum():.0%}")
        t, b = np.nonzero(foreseen)
        d = np.linalg.norm(r["hunters"][t, b] - r["tgt_true"][t, b, None], axis=-1)   # (n, M)
        size = cfg.world.arena_size
        wall = np.minimum(r["tgt_true"][t, b], size - r["tgt_true"][t, b]).min(-1)
        print(f"  foreseen geometry (median): jammer {np.median(d[:, 0]):.0f} m, nearest transmitter "
              f"{np.median(d[:, 1:].min(-1)):.0f} m, target to its nearest wall {np.median(wall):.0f} m "
              f"(within 100 m: {np.mean(wall < 100):.0%})")
    print(f"  guard: {guard.stats}")
    if args.trace and foreseen.any():
        b = int(np.argmax(foreseen.sum(0)))
        t = np.flatnonzero(foreseen[:, b])
        size = cfg.world.arena_size
        print(f"episode {b}: its {len(t)} foreseen violations, decisions {t.min()}..{t.max()}; per decision: "
              "D/bound, distances jammer / transmitters [m], target position [m]")
        for k in range(max(t.min() - 5, 0), min(t.max() + 3, len(r["kl"]))):
            d = np.linalg.norm(r["hunters"][k, b] - r["tgt_true"][k, b], axis=-1)
            tx, ty = r["tgt_true"][k, b]
            print(f"  {k:4d} {r['kl'][k, b] / bound:6.2f}  {d[0]:5.0f} / {' / '.join(f'{x:4.0f}' for x in d[1:])}"
                  f"   target ({tx:5.0f}, {ty:5.0f}) wall {min(tx, ty, size - tx, size - ty):4.0f}"
                  f"   hunters " + " ".join(f"({x:4.0f},{y:4.0f})" for x, y in r["hunters"][k, b]))


if __name__ == "__main__":
    main()
