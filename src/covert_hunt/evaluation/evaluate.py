"""The one evaluator every hunter policy is scored by (CLI and reproduce); a trained run is
loaded and evaluated by :func:`covert_hunt.learn.runs.evaluate_run`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.evaluation.rollout import Rollout, guard_tiers, rollout_many, strict_captures, summarise
from covert_hunt.jsonio import write_json


def evaluation_stream(split: str, seed: int, episodes: int) -> dict:
    """What every metrics.json records of the episodes it scored: the split, the seed of its
    stream and the seed scheme (:mod:`covert_hunt.world.seeding`)."""
    from covert_hunt.world.seeding import SEED_SCHEME, SPLITS

    if split not in SPLITS:
        raise ConfigError(f"unknown split '{split}'; choose one of {', '.join(SPLITS)}")
    return {"split": split, "seed": int(seed), "episodes": int(episodes),
            "stream": f"{split}/{int(seed)}/0-{int(episodes) - 1}", "seed_scheme": SEED_SCHEME}


def evaluate_policy(policy, episodes: int, seed: int, target: str, out: str | Path,
                    figures: bool = True, extra: dict | None = None,
                    split: str = "test", snapshot: str | Path | None = None) -> tuple[dict, Rollout]:
    """Play episodes 0..``episodes``-1 of the ``split`` stream with ``seed`` (one batch) with a
    hunter policy; write ``metrics.json``,
    ``rollout.npz`` (tracks, per-step D: Fig. 3a/3b data) and, with ``figures``, the trajectory
    and per-step D figures into ``out``.

    ``decision_latency_ms`` is the wall time of one decision for the whole batch (all episodes
    and hunters planned together), ``latency_per_episode_ms`` that divided by the episodes.
    ``extra`` is recorded in the metrics as it is (what was changed for this evaluation). With
    ``snapshot`` (a file path) the rollout keeps a snapshot there and resumes from one
    (:func:`~covert_hunt.evaluation.rollout.rollout_many`); ``wall_time_s`` then sums every part."""
    return evaluate_policies([policy], episodes, seed, target, [out], figures, [extra], split, snapshot)[0]


def evaluate_policies(policies: list, episodes: int, seed: int, target: str, outs: list, figures: bool = True,
                      extras: list | None = None, split: str = "test", snapshot: str | Path | None = None,
                      snapshot_key: dict | None = None) -> list[tuple[dict, Rollout]]:
    """:func:`evaluate_policy` of several policies (several seeds of one learner) on the same
    episodes, played in one world (:func:`~covert_hunt.evaluation.rollout.rollout_many`); each
    writes into its own folder of ``outs``. The wall time is the joint rollout's, shared out:
    ``wall_time_s`` is its share, ``rollout_shared_by`` the number of policies played together."""
    from covert_hunt.policies import make_target_policy

    if len(outs) != len(policies):
        raise ValueError(f"{len(policies)} policies but {len(outs)} output folders")
    cfg = policies[0].cfg
    stream = evaluation_stream(split, seed, episodes)
    rollouts = rollout_many(cfg, policies, make_target_policy(target, cfg), episodes, seed, split=split,
                            snapshot=snapshot, snapshot_key={"extras": extras, **(snapshot_key or {})})
    wall = rollouts[0].elapsed_s / len(policies)
    results = []
    for policy, ro, out, extra in zip(policies, rollouts, outs, extras or [None] * len(policies), strict=True):
        metrics = summarise(ro)
        decisions = int(ro.active.shape[0])
        metrics.update(algorithm=policy.name, target=target, **stream, wall_time_s=wall,
                       decision_latency_ms=1e3 * wall / max(decisions, 1),
                       latency_per_episode_ms=1e3 * wall / max(decisions, 1) / episodes, **(extra or {}))
        if len(policies) > 1:
            metrics["rollout_shared_by"] = len(policies)
        if ro.resumed_at:
            metrics["resumed_at_decision"] = ro.resumed_at
        _record_policy(metrics, policy, ro)
        out = Path(out)
        save_rollout(out, ro)
        if figures:
            from covert_hunt.viz import plots

            w = cfg.world
            plots.episode_figures(ro.positions, ro.obstacles, ro.kl, ro.active, ro.captured, ro.lengths,
                                  ro.kl_bound, w.decision_period, w.arena_size, w.attack_radius, out)
        write_json(out / "metrics.json", metrics)
        results.append((metrics, ro))
    return results


def _record_policy(metrics: dict, policy, ro: Rollout) -> None:
    """What a planner sampled with and what a guard did, into ``metrics``."""
    planner = getattr(policy, "policy", policy)  # a guard's wrapped policy
    if hasattr(planner, "network_calls"):
        metrics.update(network_calls=planner.network_calls, sampler=planner.scheduler.__class__.__name__,
                       sampling_steps=planner.steps)
    if getattr(planner, "covert_guidance", 0.0) > 0:  # the radius a guard's guide_planner may have set
        metrics.update(covert_guidance=planner.covert_guidance,
                       covert_guidance_radius=planner.covert_guidance_radius)
    if hasattr(policy, "stats"):  # the guard: how often it stepped in, and where the violations are
        metrics["guard"] = {**policy.stats, "target_uncertainty": policy.target_uncertainty,
                            "target_sigmas": policy.target_sigmas, "guide_planner": policy.guide_planner,
                            "tiers": guard_tiers(ro)}


def save_rollout(out: str | Path, ro: Rollout) -> Path:
    """Write ``out/rollout.npz``: the tracks, per-step D and per-episode outcomes (Fig. 3a/3b data,
    what ``covert-hunt compare`` pairs episodes by and what the report's statistics resample)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    hunter_hits = (ro.collisions[..., :-1].any(-1) & ro.active).sum(0)
    np.savez_compressed(out / "rollout.npz", positions=ro.positions.astype(np.float32), kl=ro.kl,
                        active=ro.active, captured=ro.captured, lengths=ro.lengths, obstacles=ro.obstacles,
                        bound=ro.kl_bound, strict=strict_captures(ro), collisions=hunter_hits,
                        detections=(ro.detected & ro.active).sum(0),
                        **({} if ro.guard_tier is None else {"guard_tier": ro.guard_tier}))
    return out / "rollout.npz"
