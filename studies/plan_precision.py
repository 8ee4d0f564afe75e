"""How precise are a diffusion planner's plans? Measured on dataset windows, not in closed loop.

    python studies/plan_precision.py RUN [--bc BC_RUN] [--dataset data/mixed.h5]

For windows of the dataset (decision past 20 % of the episode, all planned steps present) it
samples plans from the first step with the window's own conditions (DDIM, the run's settings,
centralised) and prints:

* the planned own position's error [m] at steps 1, 4, 8 against the data, beside standing still;
* on covert-expert windows, the heading-command error [deg] of the inverse dynamics acting on
  the plan, on the true next state, and (with ``--bc``) of a BC run on the same features.

docs/amadp.md quotes its figures.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from covert_hunt.data.schema import read_dataset
from covert_hunt.learn.amadp import WindowBatches, scheduler_config
from covert_hunt.learn.features import PLAN_UNIT, hide_teammates, plan_origin, to_plan_frame
from covert_hunt.learn.planner import make_scheduler, sample_plans
from covert_hunt.learn.runs import load_run


def heading_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a_0 - b_0| of normalised heading commands, in degrees, wrapped to [0, 180]."""
    d = np.degrees(np.pi * (a - b))
    return np.abs((d + 180.0) % 360.0 - 180.0)


def windows(wb: WindowBatches, rng: np.random.Generator, n: int, policy: np.ndarray | None = None) -> dict:
    """n windows with every step present, past 20 % of their episode (of one behaviour policy)."""
    idx = torch.as_tensor(rng.integers(len(wb.starts), size=40 * n))
    if policy is not None:
        idx = idx[torch.as_tensor(policy)[idx]]
    ii = wb.starts[idx, None] + wb.steps
    b = {"plan": wb.plan[ii].transpose(1, 2), "ego": wb.ego[ii].transpose(1, 2),
         "actions": wb.actions[ii].transpose(1, 2), "mask": wb.mask[ii],
         "conditions": wb.conditions[idx], "time": wb.time[idx]}
    ok = (b["mask"].min(1).values > 0) & (b["time"] > 0.2)
    return {k: v[ok][:n] for k, v in b.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--bc", help="a BC run on the egocentric features, for comparison")
    p.add_argument("--dataset", default="data/mixed.h5")
    p.add_argument("--windows", type=int, default=200)
    args = p.parse_args()
    torch.set_num_threads(2)
    learner = load_run(args.run).learner
    cfg = learner.cfg
    ds = read_dataset(args.dataset, verify=False)
    wb = WindowBatches(ds, cfg)
    episode = np.searchsorted(wb.windows.episode_starts, wb.windows.window_starts, "right") - 1
    expert = ds.episodes["policy"][episode] == 0                     # the covert controller's windows
    scheduler = make_scheduler("ddim", scheduler_config(cfg))
    net, g = learner.ema.module, torch.Generator().manual_seed(0)

    def plans_of(b, central=True):
        raw = to_plan_frame(b["plan"], plan_origin(b["plan"][:, :, 0]), cfg.plan_frame)
        x0, ego = learner.plan_norm(raw), learner.norm(b["ego"][:, :, 0])
        first = x0[:, :, 0]
        if not central:  # hunter 0's view of its teammates
            v = torch.zeros(len(x0), dtype=torch.long)
            first = learner.plan_norm(hide_teammates(raw[:, :, 0], v))
            ego = learner.norm(hide_teammates(b["ego"][:, :, 0], v))
        sc = cfg.sampling
        x = sample_plans(net, scheduler, first, b["conditions"], b["time"], sc.sampling_steps, sc.guidance, 0.5, g,
                         state=ego)
        return raw, x0, x

    b = windows(wb, np.random.default_rng(1), args.windows)
    raw, _, x = plans_of(b)
    planned = x * learner.plan_norm.std + learner.plan_norm.mean
    for j in (1, 4, 8):
        err = (planned[:, :, j, 4:6] - raw[:, :, j, 4:6]).norm(dim=-1).median() * PLAN_UNIT
        still = (raw[:, :, 0, 4:6] - raw[:, :, j, 4:6]).norm(dim=-1).median() * PLAN_UNIT
        print(f"planned position, step {j}: median error {err:6.1f} m   (standing still {still:6.1f} m)")

    b = windows(wb, np.random.default_rng(3), 300, expert)
    true = b["actions"][:, :, 0, 0].numpy()
    ego = learner.norm(b["ego"][:, :, 0])
    with torch.no_grad():
        raw, x0, x = plans_of(b)
        rows = {"inverse dynamics, true next state": learner.inv(x0[:, :, 0], x0[:, :, 1], ego),
                "inverse dynamics on the plan": learner.inv(x0[:, :, 0], x[:, :, 1], ego)}
        _, _, xd = plans_of(b, central=False)
        decentral = learner.inv(x0[:, :, 0], xd[:, :, 1], ego)[:, 0]
        if args.bc:
            bc = load_run(args.bc).learner
            rows["BC on the egocentric features"] = bc.core.actor(bc.core.norm(b["ego"][:, :, 0]))
    print(f"heading command on {len(true)} covert-expert windows (error in degrees):")
    for name, a in rows.items():
        e = heading_error(a.numpy()[..., 0], true)
        print(f"  {name:40s} median {np.median(e):5.1f}   90th percentile {np.quantile(e, 0.9):5.1f}")
    e = heading_error(decentral.numpy()[..., 0], true[:, 0])
    print(f"  {'ID on the plan, decentralised (viewer 0)':40s} median {np.median(e):5.1f}   "
          f"90th percentile {np.quantile(e, 0.9):5.1f}")


if __name__ == "__main__":
    main()
