"""The dataset card: what a file holds, in numbers (``covert-hunt dataset-info FILE``)."""

from __future__ import annotations

import json

import numpy as np

from covert_hunt.data.schema import Dataset
from covert_hunt.world.seeding import LEGACY_SCHEME


def dataset_card(ds: Dataset, grid: int = 10) -> dict:
    """Episodes, transitions, success, returns, capture time, covertness, action coverage.

    Action coverage: the fraction of a ``grid`` x ``grid`` partition of the normalised action
    square that the hunters' actions visit.
    """
    ep, a = ds.episodes, ds.arrays
    starts, lengths = ep["starts"], ep["lengths"]
    ok = a["covert_ok"]
    first = np.full(len(starts), -1)
    after = np.zeros_like(ok)
    for i, (s, n) in enumerate(zip(starts, lengths, strict=True)):
        hit = np.flatnonzero(ok[s:s + n])
        if hit.size:
            first[i] = hit[0]
            after[s + hit[0]:s + n] = True
    cells = np.clip(((a["actions"].reshape(-1, 2) + 1) / 2 * grid).astype(int), 0, grid - 1)
    coverage = len(np.unique(cells[:, 0] * grid + cells[:, 1])) / grid**2
    returns = ep["returns"]
    per_policy = {}
    names = ds.attrs["policies"]
    for idx, name in enumerate(json.loads(names) if isinstance(names, str) else names):
        sel = ep["policy"] == idx
        per_policy[name] = {"episodes": int(sel.sum()), "success_rate": float(ep["success"][sel].mean())}
    return {
        "file": str(ds.path) if ds.path else None,
        "tier": ds.attrs.get("tier"), "env_id": ds.attrs.get("env_id"),
        "target_policy": ds.attrs.get("target_policy"), "seed": int(ds.attrs.get("seed", -1)),
        "seed_scheme": ds.attrs.get("seed_scheme", LEGACY_SCHEME),
        "episodes": ds.num_episodes, "transitions": ds.num_transitions,
        "success_rate": float(ep["success"].mean()),
        "return_mean": float(returns.mean()),
        "return_p10_p50_p90": [float(x) for x in np.percentile(returns, [10, 50, 90])],
        "steps_to_capture_mean": float(lengths[ep["success"]].mean()) if ep["success"].any() else None,
        "violation_rate": float(1 - ok.mean()),
        "violation_rate_after_first_covert": float((~ok & after).sum() / max(after.sum(), 1)),
        "first_covert_step_median": float(np.median(first[first >= 0])) if (first >= 0).any() else None,
        "detection_rate": float(a["detected"].mean()),
        "collisions_per_episode": float(a["collisions"].any(-1).sum() / ds.num_episodes),
        "action_coverage": coverage,
        "per_policy": per_policy,
    }


def format_card(card: dict) -> str:
    lines = [f"# Dataset card: {card['file']}", ""]
    for key, value in card.items():
        if key in ("file", "per_policy"):
            continue
        shown = f"{value:.4g}" if isinstance(value, float) else value
        lines.append(f"- {key.replace('_', ' ')}: {shown}")
    lines.append("- per behaviour policy:")
    for name, stats in card["per_policy"].items():
        lines.append(f"  - {name}: {stats['episodes']} episodes, success {stats['success_rate']:.1%}")
    return "\n".join(lines) + "\n"
