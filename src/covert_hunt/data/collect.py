"""Collect offline multi-agent datasets with the batched simulator.

Tiers follow the offline-MARL convention (OG-MARL's Good/Medium/Poor, OMAR's
expert/medium/medium-replay/random); ``docs/datasets.md`` lists what each holds and its
measured statistics.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from covert_hunt import __version__
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.world import HuntWorld
from covert_hunt.world.scenario import actions_to_commands
from covert_hunt.world.seeding import SEED_SCHEME

#: tier -> [(behaviour policy, share of the episodes)]
TIERS: dict[str, list[tuple[str, float]]] = {
    "expert": [("covert", 1.0)],
    "medium": [("noisy-covert", 0.5), ("late-covert", 0.5)],
    "mixed": [("covert", 0.4), ("noisy-covert", 0.15), ("late-covert", 0.15), ("greedy", 0.15),
              ("random", 0.15)],
    "random": [("random", 1.0)],
}


def split_episodes(tier: str, episodes: int) -> list[tuple[str, int]]:
    """Episode counts per policy of a tier, summing exactly to ``episodes``."""
    if tier not in TIERS:
        raise ConfigError(f"unknown tier '{tier}'; choose one of {', '.join(TIERS)}")
    mix = TIERS[tier]
    counts = [int(np.floor(share * episodes)) for _, share in mix]
    remainders = [-((share * episodes) % 1) for _, share in mix]
    for i in np.argsort(remainders, kind="stable")[: episodes - sum(counts)]:
        counts[i] += 1
    return [(name, n) for (name, _), n in zip(mix, counts, strict=True) if n > 0]


def _run_batch(cfg, policy, target, n, seed, first_episode):
    """Play episodes first_episode.. of the dataset's ``collect`` stream at once; return
    per-episode lists of per-step records."""
    world = HuntWorld(cfg, batch_size=n)
    world.reset(seed=seed, stream="collect", first_episode=first_episode)
    policy.reset(n)
    target.reset(n)
    steps = []
    obs, state, tobs = world.hunter_observations(), world.global_state(), world.target_observation()
    pos = world.vehicles[..., :2].copy()
    while not world.done.all():
        act = np.clip(policy.act(obs), -1.0, 1.0)
        t_act = target.act(tobs)
        timestep = world.t.copy()
        reward, term, trunc, info = world.step(act, t_act)
        nobs, nstate, ntobs = world.hunter_observations(), world.global_state(), world.target_observation()
        npos = world.vehicles[..., :2].copy()
        steps.append(dict(observations=obs, next_observations=nobs, states=state, next_states=nstate,
                          positions=pos, next_positions=npos,
                          target_observations=tobs, actions=act.astype(np.float32),
                          rewards=np.repeat(reward[:, None], cfg.world.num_hunters, 1),
                          terminations=term, truncations=trunc, kl=info.kl, covert_ok=info.covert_ok,
                          detected=info.detected, captured=info.captured,
                          collisions=info.collisions[:, :-1], timesteps=timestep, active=info.active))
        obs, state, tobs, pos = nobs, nstate, ntobs, npos
    return steps, world.t.copy(), world.captured.copy()


def collect(cfg: EnvConfig, tier: str, episodes: int, seed: int, target: str = "ddpg",
            batch_size: int = 256, progress=None):
    """Collect a tier; return (arrays, episodes, attrs) ready for :func:`schema.write_dataset`."""
    if episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {episodes}")
    plan = split_episodes(tier, episodes)
    target_policy = make_target_policy(target, cfg)
    chunks, ep_policy, lengths, success = [], [], [], []
    for p_idx, (name, count) in enumerate(plan):
        seeded = name in ("random", "noisy-covert", "noisy-greedy")
        policy = make_hunter_policy(name, cfg, **({"seed": seed + 7919 * p_idx} if seeded else {}))
        for start in range(0, count, batch_size):
            n = min(batch_size, count - start)
            steps, lens, caps = _run_batch(cfg, policy, target_policy, n, seed, first_episode=len(lengths))
            stacked = {k: np.stack([s[k] for s in steps]) for k in steps[0]}
            for b in range(n):
                chunks.append({k: v[: lens[b], b] for k, v in stacked.items() if k != "active"})
            ep_policy += [p_idx] * n
            lengths += lens.tolist()
            success += caps.tolist()
            if progress is not None:
                progress(n)
    arrays = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
    vmax = cfg.world.hunter_max_speed
    arrays["actions_physical"] = actions_to_commands(arrays["actions"], vmax).astype(np.float32)
    lengths = np.asarray(lengths, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    arrays["episode_ids"] = np.repeat(np.arange(len(lengths), dtype=np.int32), lengths)
    for key in ("observations", "next_observations", "states", "next_states", "target_observations",
                "rewards", "kl"):
        arrays[key] = arrays[key].astype(np.float32)
    arrays["timesteps"] = arrays["timesteps"].astype(np.int32)
    returns = np.add.reduceat(arrays["rewards"][:, 0], starts).astype(np.float32)
    eps = {"starts": starts, "lengths": lengths, "policy": np.asarray(ep_policy, dtype=np.int32),
           "success": np.asarray(success, dtype=bool), "returns": returns}
    attrs = {"tier": tier, "policies": [name for name, _ in plan],
             "policy_episodes": {name: n for name, n in plan}, "target_policy": target,
             "seed": seed, "seed_scheme": SEED_SCHEME, "config": cfg.to_json(),
             "created_by": f"covert-hunt {__version__}",
             "roles": ["jammer"] + ["transmitter"] * (cfg.world.num_hunters - 1) + ["target"]}
    return arrays, eps, attrs


def fit_normalisers(arrays: dict) -> dict:
    """Per-feature statistics of observations, states and actions (over transitions and agents)."""
    out = {}
    for name in ("observations", "states", "actions"):
        x = arrays[name].reshape(-1, arrays[name].shape[-1]).astype(np.float64)
        out[name] = {"mean": x.mean(0), "std": x.std(0), "min": x.min(0), "max": x.max(0)}
    return out


def collect_to_file(cfg: EnvConfig, tier: str, episodes: int, seed: int, path: str | Path, target: str = "ddpg",
                    batch_size: int = 256, progress=None, overwrite: bool = False) -> dict:
    """Collect a tier and write it to ``path`` (atomically, with its normalisers); return its
    dataset card, read back from the file, with ``collection_wall_time_s``. The one collection
    path of ``covert-hunt collect`` and the reproduction's dataset stage."""
    from covert_hunt.data.card import dataset_card
    from covert_hunt.data.schema import read_dataset, write_dataset

    start = time.perf_counter()
    arrays, eps, attrs = collect(cfg, tier, episodes, seed, target=target, batch_size=batch_size, progress=progress)
    attrs["collection_wall_time_s"] = time.perf_counter() - start
    write_dataset(path, arrays, eps, attrs, normalisers=fit_normalisers(arrays), overwrite=overwrite)
    return {**dataset_card(read_dataset(path)), "collection_wall_time_s": attrs["collection_wall_time_s"]}
