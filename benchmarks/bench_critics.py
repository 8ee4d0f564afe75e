"""What the Q-learners' critics learned, measured on their own training data.

For every trained run of a learner with a critic (MACQL, OMAR, IQL, TD3+BC) it prints:

* **rank correlation** (Spearman) of Q1(o, a_data) with the discounted return-to-go of the same
  transition under the run's own reward, discount and scale: a critic that ranks the data's
  transitions as their returns do is at least consistent with what it was trained on;
* **capture against hovering**: the mean Q at the capturing transitions and at the non-terminal
  transitions where the formation bonus is on (centroid within d_g* of the target, eq. 16), with
  the return-to-go of each. Under the paper's reward the second exceeds the first (capture ends
  the episode and pays nothing): the objective itself says not to capture;
* **the value of walls**: in transitions with the target farther than 500 m from every hunter,
  the mean change of Q when only the hunter's distance to its nearest wall is set to 7.5 m (a
  state the data holds almost only in cornered-target captures). A critic that reads "near a
  wall" as "about to capture" raises Q there; CQL does not penalise it (it penalises unseen
  actions, not unseen states);
* **the actor's distance from the data**: the mean squared error of the actor's output (the
  action features it regresses, (cos theta, sin theta, a_1) with heading features) against the
  data's actions over every transition — how far the critic's term moved a TD3+BC or IQL actor from
  what BC (also accepted here, without the critic's columns) fits. ``benchmarks/d3rlpy_check.py``
  records the same figure for d3rlpy's actors; and for a heading actor the share of transitions
  whose heading vector (u, v) is short (|(u, v)| < 0.5), where an actor that maximises Q through
  the heading's direction feels the critic twice as strongly or more (TD3+BC's ``q_reads``);
* **IQL's effective sample share**: (sum w)^2 / (N sum w^2) of the actor's advantage weights
  w = min(exp(beta (Q - V)), max_weight) over the data's transitions (1: every transition counts
  alike, as in BC; 0.08: the regression learns from about one transition in twelve).

    python benchmarks/bench_critics.py runs/paper            # every Q-learner run of a reproduction
    python benchmarks/bench_critics.py RUN [RUN ...]          # run folders of `covert-hunt train`
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from covert_hunt.config import ConfigError
from covert_hunt.data.relabel import with_reward
from covert_hunt.data.samplers import returns_to_go
from covert_hunt.data.schema import read_dataset
from covert_hunt.learn.features import UNIT
from covert_hunt.learn.mlp import HeadingActor, action_features
from covert_hunt.learn.runs import load_run, run_files

CRITICS = ("macql", "omar", "iql", "td3bc")
ACTORS = (*CRITICS, "bc")
WALL_PROBE_M = 7.5
FAR_M = 500.0
SHORT = 0.5  # a heading vector this short: the critic's pull on its direction doubled or more
WALLS = slice(4, 8)  # the egocentric features' wall distances (learn/features.py)


def mean(x: np.ndarray) -> float:
    """The mean, NaN for no values (a dataset without captures, say)."""
    return float(x.mean()) if x.size else float("nan")


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def find_runs(paths: list[str]) -> list[Path]:
    found = []
    for p in map(Path, paths):
        if (p / "checkpoint.pt").is_file():
            found.append(p)
        elif (p / "stages").is_dir():
            found += sorted(r for r in (p / "stages").glob("train-*/run")
                            if (r / "checkpoint.pt").is_file() and r.parent.name.split("-")[1] in ACTORS)
        else:
            raise ConfigError(f"'{p}' is neither a run folder (with checkpoint.pt) nor a reproduction (with stages/)")
    return found


@torch.no_grad()
def diagnose(run: Path, chunk: int = 8192) -> dict:
    loaded = load_run(run)
    if loaded.algorithm not in ACTORS:
        raise ConfigError(f"'{run}' is a {loaded.algorithm} run: it has no critic and no MLP actor "
                          f"(choose {', '.join(ACTORS)})")
    ds = with_reward(read_dataset(run_files(run)[2]["dataset"]), loaded.env_cfg)
    learner, cfg = loaded.learner, loaded.cfg
    learner.attach(ds)
    core, data = learner.core, learner.data
    if len(data.act) != ds.num_transitions:
        raise ConfigError(f"'{run}' trained on a filtered part of its dataset; the diagnostics need all of it")

    def q(obs: torch.Tensor, act: torch.Tensor) -> np.ndarray:
        return np.concatenate([core.critic.q1(core.norm(obs[i:i + chunk]), act[i:i + chunk]).mean(-1).numpy()
                               for i in range(0, len(obs), chunk)])

    mse, short = actor_error(core, data, chunk)
    row = {"run": str(run), "algorithm": loaded.algorithm, "capture": ds.config.reward.capture,
           "actor_data_mse": mse, "short_heading_share": short}
    if loaded.algorithm not in CRITICS:
        return {**row, **dict.fromkeys(("spearman", "weight_ess", "q_capture", "rtg_capture", "q_hover", "rtg_hover",
                                        "q_far", "wall_gain"), float("nan")), "far_states": 0}
    q_data = q(data.obs, data.act)
    ep = ds.episodes
    rewards = ds["rewards"][:, 0] + getattr(cfg, "covert_weight", 0.0) * np.where(ds["covert_ok"], 1.0, -1.0)
    rtg = cfg.reward_scale * returns_to_go(rewards, ep["starts"], ep["lengths"], cfg.gamma)

    after = np.asarray(ds["next_positions"])
    hunters, target = after[:, :-1], after[:, -1]
    d_g = np.linalg.norm(hunters.mean(1) - target, axis=-1)
    captured = np.asarray(ds["captured"], bool)
    hovering = ~captured & (d_g <= ds.config.reward.desired_distance)

    far = np.linalg.norm(hunters - target[:, None], axis=-1).min(1) > FAR_M
    rows = torch.as_tensor(np.flatnonzero(far))
    probe = data.obs[rows].clone()
    walls = probe[..., WALLS]
    nearest = walls.argmin(-1, keepdim=True)
    probe[..., WALLS] = walls.scatter(-1, nearest, WALL_PROBE_M / UNIT)
    wall_gain = q(probe, data.act[rows]) - q_data[far]
    return {**row, "spearman": spearman(q_data, rtg), "weight_ess": weight_ess(core, data, cfg, chunk),
            "q_capture": mean(q_data[captured]), "rtg_capture": mean(rtg[captured]),
            "q_hover": mean(q_data[hovering]), "rtg_hover": mean(rtg[hovering]),
            "q_far": mean(q_data[far]), "wall_gain": mean(wall_gain), "far_states": int(far.sum())}


def weight_ess(core, data, cfg, chunk: int = 8192) -> float:
    """The effective share of the data in IQL's advantage-weighted regression (eq. 7), Kish's
    (sum w)^2 / (N sum w^2) of the weights the actor's loss gives the data's transitions under the
    trained target critics and value; NaN for learners without advantage weights."""
    if not hasattr(cfg, "beta"):
        return float("nan")
    weights = []
    for i in range(0, len(data.obs), chunk):
        obs, act = core.norm(data.obs[i:i + chunk]), data.act[i:i + chunk]
        advantage = torch.min(*core.critic_target(obs, act)) - core.v(obs)
        weights.append(torch.exp(cfg.beta * advantage).clamp(max=cfg.max_weight).flatten().double())
    w = torch.cat(weights)
    return float(w.sum() ** 2 / (len(w) * (w * w).sum()))


def actor_error(core, data, chunk: int = 8192) -> tuple[float, float]:
    """The mean squared error of the acting network's output against the data's actions, on the
    action features it regresses (:meth:`HeadingActor.circular`), or on the action itself; and
    for a heading actor the share of transitions whose heading vector |(u, v)| is under
    :data:`SHORT` (NaN for others): where the data's headings disagree BC shrinks it, and an actor
    that maximises Q through its direction (TD3+BC) feels the critic's pull there 1/|(u, v)| as
    strongly as the imitation's."""
    actor = getattr(core, "policy_actor", core.actor)  # BC's EMA when it keeps one
    total, short = 0.0, 0
    for i in range(0, len(data.obs), chunk):
        obs, act = core.norm(data.obs[i:i + chunk]), data.act[i:i + chunk]
        if isinstance(actor, HeadingActor):
            out, want = actor.circular(obs), action_features(act, True)
            short += int((out[..., :2].norm(dim=-1) < SHORT).sum())
        else:
            out, want = actor(obs), act
        total += float(((out - want) ** 2).mean(-1).sum())
    count = len(data.obs) * data.obs.shape[1]
    return total / count, short / count if isinstance(actor, HeadingActor) else float("nan")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders or reproduction folders (runs/paper)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        runs = find_runs(args.runs)
        if not runs:
            raise ConfigError(f"no run of {', '.join(ACTORS)} under {args.runs}; train one first")
        rows = [diagnose(r) for r in runs]
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"{'run':<58} {'capture':>8} {'rho(Q,G)':>9} {'Q capture':>10} {'G capture':>10} {'Q hover':>8} "
          f"{'G hover':>8} {'Q far':>7} {'wall +Q':>8} {'|pi-a|^2':>9} {'|uv|<0.5':>9} {'ESS':>6}")
    for r in rows:
        print(f"{r['run'][-58:]:<58} {r['capture']:>8.0f} {r['spearman']:>9.3f} {r['q_capture']:>10.2f} "
              f"{r['rtg_capture']:>10.2f} {r['q_hover']:>8.2f} {r['rtg_hover']:>8.2f} {r['q_far']:>7.2f} "
              f"{r['wall_gain']:>8.2f} {r['actor_data_mse']:>9.4f} {r['short_heading_share']:>9.3f} "
              f"{r['weight_ess']:>6.3f}")
    print(f"G: the discounted return-to-go of the same transitions (the run's gamma and reward scale); Q far: the "
          f"mean Q in states with the target > {FAR_M:.0f} m from every hunter; wall +Q: Q there with the nearest wall "
          f"at {WALL_PROBE_M} m minus Q as stored; |pi-a|^2: the actor's squared error against the data's actions "
          f"(per action feature); |uv|<0.5: the share of transitions where a heading actor's (u, v) is shorter "
          f"than {SHORT}; ESS: IQL's effective share of the data in its actor's advantage-weighted regression")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
