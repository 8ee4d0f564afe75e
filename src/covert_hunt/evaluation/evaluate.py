"""The one evaluator every hunter policy is scored by (CLI and reproduce); a trained run is
loaded and evaluated by :func:`covert_hunt.learn.registry.evaluate_run`."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from covert_hunt.evaluation.rollout import Rollout, guard_tiers, rollout, summarise
from covert_hunt.jsonio import write_json


def evaluate_policy(policy, episodes: int, seed: int, target: str, out: str | Path,
                    figures: bool = True, extra: dict | None = None) -> tuple[dict, Rollout]:
    """Play ``episodes`` episodes (one batch) with a hunter policy; write ``metrics.json``,
    ``rollout.npz`` (tracks, per-step D: Fig. 3a/3b data) and, with ``figures``, the trajectory
    and per-step D figures into ``out``.

    ``decision_latency_ms`` is the wall time of one decision for the whole batch (all episodes
    and hunters planned together), ``latency_per_episode_ms`` that divided by the episodes.
    ``extra`` is recorded in the metrics as it is (what was changed for this evaluation)."""
    from covert_hunt.policies import make_target_policy

    cfg = policy.cfg
    start = time.perf_counter()
    ro = rollout(cfg, policy, make_target_policy(target, cfg), episodes, seed)
    wall = time.perf_counter() - start
    metrics = summarise(ro)
    decisions = int(ro.active.shape[0])
    metrics.update(algorithm=policy.name, target=target, seed=seed, wall_time_s=wall,
                   decision_latency_ms=1e3 * wall / max(decisions, 1),
                   latency_per_episode_ms=1e3 * wall / max(decisions, 1) / episodes, **(extra or {}))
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
    out = Path(out)
    save_rollout(out, ro)
    if figures:
        from covert_hunt.viz import plots

        w = cfg.world
        plots.episode_figures(ro.positions, ro.obstacles, ro.kl, ro.active, ro.captured, ro.lengths, ro.kl_bound,
                              w.decision_period, w.arena_size, w.attack_radius, out)
    write_json(out / "metrics.json", metrics)
    return metrics, ro


def save_rollout(out: str | Path, ro: Rollout) -> Path:
    """Write ``out/rollout.npz``: the tracks, per-step D and outcomes (Fig. 3a/3b data, and what
    ``covert-hunt compare`` pairs episodes by)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "rollout.npz", positions=ro.positions.astype(np.float32), kl=ro.kl,
                        active=ro.active, captured=ro.captured, lengths=ro.lengths, obstacles=ro.obstacles,
                        bound=ro.kl_bound, **({} if ro.guard_tier is None else {"guard_tier": ro.guard_tier}))
    return out / "rollout.npz"
