"""Sanity check of the MLP baselines on a standard task, independent of the covert hunt.

Gymnasium ``Pendulum-v1`` with one agent (M = 1): a "medium-replay"-like dataset of 250
episodes (50 000 transitions) from a mixture of a uniform-random policy and a scripted
swing-up controller (energy pumping, then PD at the top) with heavy action noise; BC, MACQL
(TD3 + CQL) and OMAR are trained from it with the same learner classes as on the hunt
(``covert_hunt.learn.{bc,macql,omar}``), and each is scored by its average return over 10
episodes next to the dataset's and the random policy's.

    .venv/bin/python studies/sanity_offline_rl.py [--steps 10000] [--out results.json]
    .venv/bin/python studies/sanity_offline_rl.py --steps 5000 --only macql --opt cql_alpha=0

Settings: hidden 128, lr 3e-4, batch 256, gamma 0.99, tau 0.005 (OMAR's MA-MuJoCo values, the
width halved to fit one core), cql_alpha 1, omar_coe 0.9, the MPE rectification (10 samples,
3 iterations); rewards (in [-16.3, 0]) scaled by 0.1; Pendulum never terminates, so done = 0.

Measured (seed 0, 10 000 steps, one core shared with two other jobs, ~17 min in all):
dataset -686 (random -1208, noisy controller -320, half-random controller -523), random policy
-1091, the controller itself -111; BC -397 (27 s), MACQL -125 (417 s, its default CQL term over
uniform and policy actions), OMAR -136 (599 s, with ``--opt cql_policy_actions=true``; with its
default uniform-only term, OMAR's MPE code, -123 in 171 s). With uniform actions only MACQL
scored -1285: its actor saturated at torque -2 within 300 steps, on a conservative Q that is
U-shaped in the action (nothing pushes Q down where the actor is), which OMAR's sampling escapes.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

from covert_hunt.learn import bc, macql, omar
from covert_hunt.learn.mlp import Batch

MAX_TORQUE = 2.0


def swing_up(obs: np.ndarray) -> np.ndarray:
    """Energy pumping to the upright energy, PD near the top; normalised torque in [-1, 1]."""
    cos, sin, vel = obs
    theta = np.arctan2(sin, cos)                        # 0 is upright
    energy = 0.5 * vel ** 2 + 15.0 * (cos - 1.0)        # 0 at upright rest (theta'' = 15 sin + 3u)
    if cos > 0.85:
        u = -(10.0 * theta + 2.0 * vel)
    else:
        u = 2.0 * np.sign(vel * -energy if vel != 0 else 1.0)
    return np.clip(np.array([u / MAX_TORQUE]), -1.0, 1.0)


def collect(episodes: int, seed: int) -> tuple[dict, np.ndarray]:
    """Episode behaviours: a third uniform random, a third controller + N(0, 0.8) noise, a
    third controller with each action replaced by a random one with probability 0.5."""
    env = gym.make("Pendulum-v1")
    rng = np.random.default_rng(seed)
    data = {k: [] for k in ("obs", "act", "rew", "next_obs", "done")}
    returns = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        kind, total, done = ep % 3, 0.0, False
        while not done:
            a = swing_up(obs)
            if kind == 0 or (kind == 2 and rng.random() < 0.5):
                a = rng.uniform(-1.0, 1.0, 1)
            elif kind == 1:
                a = np.clip(a + rng.normal(0.0, 0.8, 1), -1.0, 1.0)
            nobs, r, term, trunc, _ = env.step(a * MAX_TORQUE)
            for k, v in (("obs", obs), ("act", a), ("rew", r), ("next_obs", nobs), ("done", term)):
                data[k].append(v)
            total += r
            obs, done = nobs, term or trunc
        returns.append(total)
    arrays = {k: np.asarray(v, np.float32) for k, v in data.items()}
    return arrays, np.asarray(returns)


def evaluate(act_fn, episodes: int = 10, seed: int = 10_000) -> float:
    env = gym.make("Pendulum-v1")
    totals = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(act_fn(obs) * MAX_TORQUE)
            total += r
            done = term or trunc
        totals.append(total)
    return float(np.mean(totals))


def train(module, learner_cls, arrays: dict, steps: int, seed: int, **overrides) -> tuple[float, float]:
    torch.manual_seed(seed)
    cfg = module.make_config("paper", **overrides)
    obs = arrays["obs"][:, None]
    learner = learner_cls(cfg, 1, obs.shape[-1], 1, obs.reshape(-1, 3).mean(0), obs.reshape(-1, 3).std(0))
    rng = np.random.default_rng(seed)
    tensors = {"obs": torch.as_tensor(obs), "act": torch.as_tensor(arrays["act"][:, None]),
               "rew": torch.as_tensor(arrays["rew"][:, None]), "next_obs": torch.as_tensor(arrays["next_obs"][:, None]),
               "done": torch.as_tensor(arrays["done"])}
    start = time.perf_counter()
    for step in range(steps):
        i = torch.as_tensor(rng.integers(len(obs), size=cfg.batch_size))
        learner.update(Batch(**{k: v[i] for k, v in tensors.items()}), step)
    wall = time.perf_counter() - start

    def act(o):
        with torch.no_grad():
            return learner.actor(learner.norm(torch.as_tensor(o, dtype=torch.float32)[None, None]))[0, 0].numpy()

    return evaluate(act), wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000, help="gradient steps per algorithm")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the results here as JSON")
    parser.add_argument("--only", nargs="+", choices=["bc", "macql", "omar"], help="train only these")
    parser.add_argument("--opt", action="append", default=[], metavar="KEY=VALUE",
                        help="override a learner option, e.g. --opt cql_policy_actions=false (repeatable)")
    args = parser.parse_args()
    opts = dict(item.split("=", 1) for item in args.opt)
    torch.set_num_threads(1)
    arrays, returns = collect(250, args.seed)
    rng = np.random.default_rng(args.seed)
    results = {"transitions": len(arrays["rew"]), "dataset_return": float(returns.mean()),
               "dataset_return_by_behaviour": {name: float(returns[k::3].mean()) for k, name in
                                               enumerate(("random", "noisy-controller", "half-random-controller"))},
               "random_policy_return": evaluate(lambda o: rng.uniform(-1.0, 1.0, 1)),
               "controller_return": evaluate(swing_up)}
    print(json.dumps(results, indent=1))
    common = dict(hidden_dim=128, learning_rate=3e-4, batch_size=256, eval_every=0, train_steps=args.steps)
    td = dict(gamma=0.99, tau=0.005, reward_scale=0.1)
    for name, module, cls, extra in (
            ("bc", bc, bc.BCLearner, {}),
            ("macql", macql, macql.MACQLLearner, {**td, "cql_alpha": 1.0}),
            ("omar", omar, omar.OMARLearner, {**td, "cql_alpha": 1.0, "omar_coe": 0.9})):
        if args.only and name not in args.only:
            continue
        extra = {**extra, **opts}
        ret, wall = train(module, cls, arrays, args.steps, args.seed, **{**common, **extra})
        results[name] = {"return": ret, "train_wall_s": round(wall, 1), "options": extra}
        print(f"{name}: return {ret:.1f} ({args.steps} steps, {wall:.0f} s)", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
