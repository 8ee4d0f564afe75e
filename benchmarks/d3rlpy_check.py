"""The package's offline-RL learners checked against an independent library: d3rlpy's IQL,
TD3+BC, CQL and BC trained on the same per-hunter transitions and scored by the same evaluator.

What d3rlpy sees is what the package's MLP learners see: every hunter's egocentric features
(:mod:`covert_hunt.learn.features`, with the agent id, so one network serves all hunters as the
package's shared actor does), its action as the package's learners see it (below), the shared
hunter reward (the dataset's, or relabelled with ``--set reward.capture=...``), termination at
capture only (a truncation at the horizon is a timeout, which bootstraps). Each hunter's part of
an episode is one d3rlpy episode. The trained d3rlpy algorithm acts through the same feature
encoder and target tracker as the package's policies and is evaluated on the same split's
episodes.

The action d3rlpy learns is, by default (``--action heading``), the package's learners' action
features: the heading theta = pi a_0 as (cos theta, sin theta) and the speed a_1
(:func:`covert_hunt.learn.mlp.action_features`), decoded when acting by atan2 as the package's
heading actors are — so its actors regress, and its critics read, what the package's do.
``--action raw`` gives it the normalised action itself, on which a_0 = -1 and +1 (both due west)
are the two ends of a line.

Differences that remain, by construction: d3rlpy's actors squash every output with tanh (the
package's heading actor leaves (u, v) free, only their direction is read); d3rlpy's CQL is
SAC-based (Kumar et al. 2020's continuous CQL), the package's MACQL is TD3-based (OMAR's); d3rlpy
bootstraps a timed-out episode's last transition from a zero observation; d3rlpy's IQL actor is a
Gaussian (state-independent, per-dimension deviation) fitted by weighted log-likelihood, the
package's a deterministic one fitted by weighted regression (``--iql-actor regression`` gives
d3rlpy's IQL the package's actor loss, everything else d3rlpy's).
The package's critics and values are one network per hunter, each fitted on a batch of its own
hunter's transitions a step; d3rlpy's are one network for all hunters (the agent id tells them
apart) fitted on one batch of all hunters' transitions, a third as many per hunter at M = 3
(``--batch-per-hunter`` multiplies d3rlpy's batch by M).

    make d3rlpy                      # the benchmark-only extra in .venv (d3rlpy without its pins), then this
    python benchmarks/d3rlpy_check.py --dataset runs/paper --out runs/d3rlpy-heading [--set reward.capture=14600]
    python benchmarks/d3rlpy_check.py ... --algos td3bc --opt bc_alpha=2.5   # a setting other than the package's

Each result records the settings it was made with and its actor's squared error against the
data's actions (``actor_data_mse``, the figure ``benchmarks/bench_critics.py`` gives the package's).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.data.relabel import relabel
from covert_hunt.data.schema import read_dataset
from covert_hunt.experiments.stages import dataset_file
from covert_hunt.learn.configs import coerce_option
from covert_hunt.learn.features import EgoFeatures
from covert_hunt.learn.mlp import FeaturePolicy, action_features, action_from_features, transition_features
from covert_hunt.learn.registry import learner
from covert_hunt.rows import parse_options

ALGOS = ("iql", "td3bc", "cql", "bc")
ACTIONS = ("heading", "raw")
IQL_ACTORS = ("gaussian", "regression")
#: what a result made before these options existed was made with
OPTION_DEFAULTS = {"iql_actor": "gaussian", "batch_per_hunter": False}
GAMMA, REWARD_SCALE = 0.95, 0.01  # the package's Q-learners'


def hunter_features(env_cfg, features: str = "egocentric") -> EgoFeatures:
    """The package's MLP learners' feature encoder (their default options: the clock included)."""
    return EgoFeatures(env_cfg, covert=features == "covert", time=True)


def to_heading(act: np.ndarray) -> np.ndarray:
    """Normalised actions (..., 2) as the package's learners see them: (cos pi a_0, sin pi a_0, a_1)."""
    import torch

    return action_features(torch.as_tensor(np.asarray(act, np.float32)), heading=True).numpy()


def from_heading(h: np.ndarray) -> np.ndarray:
    """The normalised action (..., 2) of action features (u, v, s) (..., 3): (atan2(v, u) / pi, s)."""
    import torch

    return action_from_features(torch.as_tensor(np.asarray(h, np.float32))).numpy()


def per_hunter_dataset(ds, features: str = "egocentric", action: str = "heading"):
    """d3rlpy's MDPDataset of every hunter's transitions, each hunter's part of an episode one
    episode; ``action``: what it learns of an action (:data:`ACTIONS`, the module's docstring)."""
    import d3rlpy

    if action not in ACTIONS:
        raise ConfigError(f"unknown action representation '{action}'; choose from {', '.join(ACTIONS)}")
    obs, _ = transition_features(ds, hunter_features(ds.config, features))
    act, rew = np.asarray(ds["actions"]), np.asarray(ds["rewards"])
    act = to_heading(act) if action == "heading" else act
    ep, term, trunc = ds.episodes, np.asarray(ds["terminations"]), np.asarray(ds["truncations"])
    order = [(s, n, i) for s, n in zip(ep["starts"], ep["lengths"], strict=True) for i in range(obs.shape[1])]
    idx = np.concatenate([np.arange(s, s + n) for s, n, _ in order])
    agent = np.concatenate([np.full(n, i) for _, n, i in order])
    return d3rlpy.dataset.MDPDataset(
        observations=obs[idx, agent].astype(np.float32), actions=act[idx, agent].astype(np.float32),
        rewards=rew[idx, agent].astype(np.float32), terminals=term[idx].astype(np.float32),
        timeouts=trunc[idx].astype(np.float32), action_space=d3rlpy.ActionSpace.CONTINUOUS)


def settings(name: str, overrides: dict | None = None) -> dict:
    """The package's ``paper`` settings of learner ``name`` that d3rlpy is given (CQL: d3rlpy's
    defaults at batch 256), with ``overrides`` (``--opt KEY=VALUE``) in place of the package's;
    recorded with every result, so a result of other settings is never read back as this one."""
    if name == "cql":
        ours = {"batch_size": 256}
    else:
        keys = {"iql": ("batch_size", "learning_rate", "tau", "expectile", "beta", "max_weight"),
                "td3bc": ("batch_size", "learning_rate", "tau", "bc_alpha"), "bc": ("batch_size", "learning_rate")}
        if name not in keys:
            raise ConfigError(f"unknown d3rlpy algorithm '{name}'; choose from {', '.join(ALGOS)}")
        cfg = learner(name).make_config("paper")
        ours = {key: getattr(cfg, key) for key in keys[name]}
    for key, value in (overrides or {}).items():
        if key not in ours:
            raise ConfigError(f"--opt {key}: d3rlpy's {name} is given no such setting; choose from {', '.join(ours)}")
        ours[key] = coerce_option(f"--opt: d3rlpy's {name}", key, value, ours[key])
    return ours


def actor_data_mse(algo, data) -> float:
    """How far a trained actor sits from the data's actions: the mean over every transition of the
    squared error of its output (the action features it regresses) against the data's, as the
    package's learners log it (``train/mimic_loss``, ``train/bc_loss``)."""
    obs = np.concatenate([ep.observations for ep in data.episodes])
    act = np.concatenate([ep.actions for ep in data.episodes])
    pred = np.concatenate([algo.predict(obs[i:i + 65_536]) for i in range(0, len(obs), 65_536)])
    return float(((pred - act) ** 2).mean())


def regression_actor_loss(impl, batch, action):
    """IQL's advantage-weighted regression as the package's actor does it (eq. 7 with a
    deterministic actor): the weighted squared error of d3rlpy's squashed mean against the data's
    action, in place of the Gaussian log-likelihood with its learned per-dimension deviation."""
    import torch
    from d3rlpy.algos.qlearning.torch.ddpg_impl import DDPGBaseActorLoss

    with torch.no_grad():
        weight = impl._compute_weight(batch)
    error = ((action.squashed_mu - batch.actions) ** 2).sum(-1, keepdim=True)
    return DDPGBaseActorLoss((weight * error).mean())


def use_regression_actor(algo, data) -> None:
    """Build d3rlpy's IQL ``algo`` for ``data`` and give it :func:`regression_actor_loss`."""
    algo.build_with_dataset(data)
    algo.impl.compute_actor_loss = regression_actor_loss.__get__(algo.impl)


def make_algo(name: str, seed: int, batch_scale: int = 1, overrides: dict | None = None):
    """d3rlpy's algorithm with the package's ``paper`` settings of the same learner
    (:func:`settings`: width, learning rate, batch size, tau, expectile, beta, alpha; gamma 0.95,
    rewards x 0.01, observations standardised); CQL with d3rlpy's defaults at the shared width.
    ``batch_scale``: d3rlpy's batch is the package's times this (the number of hunters gives each
    hunter as many transitions a step as the package's per-hunter networks see)."""
    import d3rlpy
    from d3rlpy.models import VectorEncoderFactory

    d3rlpy.seed(seed)
    ours = settings(name, overrides)
    ours["batch_size"] *= batch_scale
    enc = VectorEncoderFactory(hidden_units=[256, 256])
    common = {"gamma": GAMMA, "observation_scaler": d3rlpy.preprocessing.StandardObservationScaler(),
              "reward_scaler": d3rlpy.preprocessing.MultiplyRewardScaler(REWARD_SCALE)}
    lr = {"actor_learning_rate": ours.get("learning_rate"), "critic_learning_rate": ours.get("learning_rate")}
    if name == "iql":
        return d3rlpy.algos.IQLConfig(batch_size=ours["batch_size"], **lr, actor_encoder_factory=enc,
                                      critic_encoder_factory=enc, value_encoder_factory=enc, tau=ours["tau"],
                                      expectile=ours["expectile"], weight_temp=ours["beta"],
                                      max_weight=ours["max_weight"], **common).create(device="cpu:0")
    if name == "td3bc":
        return d3rlpy.algos.TD3PlusBCConfig(batch_size=ours["batch_size"], **lr, actor_encoder_factory=enc,
                                            critic_encoder_factory=enc, tau=ours["tau"], alpha=ours["bc_alpha"],
                                            **common).create(device="cpu:0")
    if name == "cql":
        return d3rlpy.algos.CQLConfig(batch_size=ours["batch_size"], actor_encoder_factory=enc,
                                      critic_encoder_factory=enc, **common).create(device="cpu:0")
    return d3rlpy.algos.BCConfig(batch_size=ours["batch_size"], learning_rate=ours["learning_rate"],
                                 encoder_factory=enc, policy_type="deterministic",
                                 observation_scaler=common["observation_scaler"]).create(device="cpu:0")


def recorded(folder: Path, wanted: dict) -> dict | None:
    """The metrics of a finished result in ``folder`` if it was made as ``wanted`` says (None if
    there is none); one made otherwise is refused in one line, never overwritten."""
    path = folder / "metrics.json"
    if not path.is_file():
        return None
    metrics = json.loads(path.read_text())
    differ = sorted(k for k, v in wanted.items() if metrics.get(k, OPTION_DEFAULTS.get(k)) != v)
    if differ:
        raise ConfigError(f"'{folder}' holds a result made with other {', '.join(differ)} (the package's settings "
                          "moved since?); pass another --out, or move it away to redo it")
    return metrics


class D3RLPYPolicy(FeaturePolicy):
    """A trained d3rlpy algorithm acting for every hunter through the package's feature encoder."""

    def __init__(self, env_cfg, algo, name: str, action: str = "heading"):
        super().__init__(env_cfg, f"d3rlpy-{name}", hunter_features(env_cfg))
        self.algo, self.heading = algo, action == "heading"

    def decide(self, x):
        out = self.algo.predict(x.reshape(-1, x.shape[-1]).astype(np.float32)).reshape(*x.shape[:-1], -1)
        return from_heading(out) if self.heading else out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True,
                   help="dataset FILE.h5, or a reproduction's --out folder (its dataset stage)")
    p.add_argument("--out", required=True, help="folder for each algorithm's metrics")
    p.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    p.add_argument("--steps", type=int, default=20_000, help="gradient steps (the package's learners': 20 000)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--split", default="validation", choices=["validation", "test"])
    p.add_argument("--set", action="append", metavar="reward.KEY=VALUE", help="relabel the dataset's reward")
    p.add_argument("--action", default="heading", choices=ACTIONS,
                   help="what d3rlpy learns of an action: the package's (cos, sin, speed) or the raw normalised action")
    p.add_argument("--iql-actor", default="gaussian", choices=IQL_ACTORS,
                   help="IQL's actor loss: d3rlpy's own (weighted Gaussian log-likelihood) or the package's "
                        "(weighted regression of the squashed mean)")
    p.add_argument("--batch-per-hunter", action="store_true",
                   help="d3rlpy's batch times the number of hunters: its one network then sees as many of each "
                        "hunter's transitions a step as each of the package's per-hunter networks does")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE",
                   help="give d3rlpy this setting in place of the package's (e.g. bc_alpha=2.5; repeatable)")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    if min(args.threads, args.steps, args.episodes) < 1:
        p.error("--threads, --steps and --episodes must be >= 1")
    import d3rlpy

    from covert_hunt.evaluation.evaluate import evaluate_policy
    from covert_hunt.threads import set_threads
    from covert_hunt.world.seeding import check_disjoint, dataset_seeding

    set_threads(args.threads)  # torch's and the simulator kernel's: the evaluation steps the world too
    import logging

    import structlog  # d3rlpy's logger: its per-epoch records would bury the table

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    try:
        ds = relabel(read_dataset(dataset_file(args.dataset)), args.set)
        check_disjoint(dataset_seeding(ds.attrs), args.split, 0, args.episodes, what="d3rlpy")
        opts = parse_options(args.opt, "--opt", "--opt bc_alpha=2.5")
        for name in args.algos:
            settings(name, opts)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    data = per_hunter_dataset(ds, action=args.action)
    out = Path(args.out)
    reward = json.loads(ds.attrs["config"])["reward"]
    for name in args.algos:
        for seed in args.seeds:
            folder = out / f"{name}-s{seed}"
            wanted = {"d3rlpy": name, "training_seed": seed, "steps": args.steps, "settings": settings(name, opts),
                      "reward": reward, "split": args.split, "episodes": args.episodes, "action": args.action}
            wanted["batch_per_hunter"] = args.batch_per_hunter
            if name == "iql":
                wanted["iql_actor"] = args.iql_actor
            try:
                if recorded(folder, wanted) is not None:
                    print(f"{folder}: done")
                    continue
            except ConfigError as err:
                print(f"error: {err}", file=sys.stderr)
                return 2
            algo = make_algo(name, seed, ds.config.world.num_hunters if args.batch_per_hunter else 1, opts)
            if name == "iql" and args.iql_actor == "regression":
                use_regression_actor(algo, data)
            start = time.perf_counter()
            algo.fit(data, n_steps=args.steps, n_steps_per_epoch=args.steps, show_progress=False,
                     logger_adapter=d3rlpy.logging.NoopAdapterFactory())
            train_s = time.perf_counter() - start
            extra = {k: v for k, v in wanted.items() if k not in ("split", "episodes")}
            metrics, _ = evaluate_policy(D3RLPYPolicy(ds.config, algo, name, args.action), args.episodes, 0, "ddpg",
                                         folder, figures=False, split=args.split,
                                         extra={**extra, "train_time_s": train_s,
                                                "actor_data_mse": actor_data_mse(algo, data)})
            print(f"d3rlpy {name} seed {seed}: success {metrics['success_rate']:.1%}, violations after first covert "
                  f"{metrics.get('violation_rate_after_first_covert', float('nan')):.1%}, trained {train_s:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
