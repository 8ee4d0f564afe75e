"""Paired comparison of evaluations that played the same episodes: a guard's cost, an option's effect.

Two evaluations with the same evaluation seed and number of episodes play the same episodes —
the start, the obstacles and the target's first draws come from the seed — so their outcomes are
paired episode by episode, and the difference of two success rates is measured with most of the
episode-to-episode variation removed. A criterion such as "success within 3 points of the same
policy unguarded" is read here as a difference with its interval and minimum detectable difference.

:func:`load_outcomes` reads an evaluation folder (``metrics.json`` and ``rollout.npz``, as
``covert-hunt evaluate`` and ``simulate`` write them); :func:`paired_difference` compares lists of
them pair by pair (one pair a training seed) with the crossed bootstrap of the published tables.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.evaluation import statistics as st
from covert_hunt.evaluation.rollout import first_covert_index


@dataclass
class Outcomes:
    """Per-episode outcomes (B,) of one evaluation folder."""

    folder: str
    seed: int | None
    captured: np.ndarray      # bool
    violations: np.ndarray    # steps over the bound after the episode's first covert step
    steps: np.ndarray         # active steps from the first covert step on (0: never covert)
    first_covert: np.ndarray  # index of the first covert step, -1 if never
    start: np.ndarray         # (B, M+1, 2) the start positions [m]: the episodes' identity
    obstacles: np.ndarray     # (B, K, 3)
    split: str | None = None              # the seed stream's split (None: before seed streams)
    lengths: np.ndarray | None = None     # decisions played
    strict: np.ndarray | None = None      # captured with the target inside the hunters' hull
    collisions: np.ndarray | None = None  # decisions with a hunter in contact


def load_outcomes(folder: str | Path) -> Outcomes:
    """The outcomes of the evaluation written into ``folder``; a missing or unreadable file is a
    one-line error naming it."""
    folder = Path(folder)
    paths = folder / "metrics.json", folder / "rollout.npz"
    for path in paths:
        if not path.is_file():
            raise ConfigError(f"'{path}' is missing: compare reads folders written by `covert-hunt evaluate` or "
                              "`covert-hunt simulate` (rerun it to write rollout.npz)")
    try:
        recorded = json.loads(paths[0].read_text())
        seed, split = recorded.get("seed"), recorded.get("split")
        with np.load(paths[1]) as data:
            kl, active, bound = data["kl"], data["active"].astype(bool), float(data["bound"])
            captured, start, obstacles = data["captured"].astype(bool), data["positions"][0], data["obstacles"]
            extra = {key: data[key] for key in ("lengths", "strict", "collisions") if key in data.files}
    except (OSError, ValueError, KeyError, AttributeError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"cannot read the evaluation in '{folder}' ({exc.__class__.__name__}: {exc}); "
                          "rerun the evaluation") from None
    ok = (kl <= bound) & active
    first = first_covert_index(ok, active)
    after = active & (first[None] >= 0) & (np.arange(len(kl))[:, None] >= first[None])
    return Outcomes(str(folder), seed, captured, (after & ~ok).sum(0), after.sum(0), first,
                    np.asarray(start, float), np.asarray(obstacles, float), split, **extra)


def paired_difference(base: list[Outcomes], other: list[Outcomes]) -> dict:
    """``other`` minus ``base``, pair by pair (pair s: one training seed's run evaluated two ways,
    or two runs of seed s), over the same episodes.

    The pairs form S × E matrices and the differences are :mod:`covert_hunt.evaluation.statistics`'
    crossed bootstrap with the seeds paired: episodes cluster by training seed, so a second seed
    adds its own variation instead of halving the error. ``success``: the two rates, their
    difference and its standard error, with ``success_ci``, ``success_mdd`` and ``success_verdict``;
    ``won`` and ``lost`` the episodes only ``other`` or only ``base`` captured; ``violations``: the
    two pooled rates after the first covert step, their difference and its standard error (with
    ``violations_ci``); ``first_covert``: the median change of the first covert step [decisions]
    over the episodes covert on both sides."""
    if len(base) != len(other) or not base:
        raise ConfigError(f"compare takes pairs: as many base folders as others, got {len(base)} and {len(other)}")
    for b, o in zip(base, other, strict=True):
        same = b.start.shape == o.start.shape and np.allclose(b.start, o.start, atol=1e-3) \
            and b.obstacles.shape == o.obstacles.shape and np.allclose(b.obstacles, o.obstacles, atol=1e-3)
        if not same:
            if (b.seed, b.split, len(b.captured)) == (o.seed, o.split, len(o.captured)):
                hint = ("their split, seed and episodes agree, so their environments differ: evaluate both with "
                        "the same --config and --set")
            else:
                hint = (f"splits {b.split} and {o.split}, seeds {b.seed} and {o.seed}, {len(b.captured)} and "
                        f"{len(o.captured)} episodes: evaluate both with the same --split, --seed and --episodes")
            raise ConfigError(f"'{b.folder}' and '{o.folder}' did not play the same episodes ({hint})")
    counts = sorted({len(x.captured) for x in base})
    if len(counts) > 1:
        raise ConfigError(f"the pairs hold {' and '.join(map(str, counts))} episodes: evaluate every pair on as many "
                          "episodes (--episodes)")
    m = {key: [np.stack([getattr(x, key) for x in side]).astype(float) for side in (base, other)]
         for key in ("captured", "violations", "steps", "first_covert")}
    success = st.difference(m["captured"][0], m["captured"][1], paired_seeds=True)
    viol = st.ratio_difference((m["violations"][0], m["steps"][0]), (m["violations"][1], m["steps"][1]),
                               paired_seeds=True)
    diff = m["captured"][1] - m["captured"][0]
    first = m["first_covert"]
    both = (first[0] >= 0) & (first[1] >= 0)
    return {
        "episodes": diff.size, "pairs": len(base),
        "success": (float(m["captured"][0].mean()), float(m["captured"][1].mean()), success["value"], success["se"]),
        "success_ci": (success["low"], success["high"]), "success_mdd": success["mdd"],
        "success_verdict": success["verdict"],
        "won": int((diff > 0).sum()), "lost": int((diff < 0).sum()),
        "violations": (viol["base_rate"], viol["other_rate"], viol["value"], viol["se"]),
        "violations_ci": (viol["low"], viol["high"]),
        "first_covert": float(np.median(first[1][both] - first[0][both])) if both.any() else float("nan"),
    }


def format_comparison(result: dict) -> str:
    """The comparison as the CLI prints it."""
    base, other, d, se = result["success"]
    lo, hi = result["success_ci"]
    vb, vo, dv, sev = result["violations"]
    vlo, vhi = result["violations_ci"]
    lines = [f"paired comparison: {result['episodes']} episodes in {result['pairs']} pair(s), other minus base",
             "-" * 78,
             f"{'success rate':36s} {100 * base:6.1f} % -> {100 * other:6.1f} %   {100 * d:+6.1f} ± {100 * se:.1f} "
             f"points [{100 * lo:+.1f}, {100 * hi:+.1f}]  (+{result['won']} / -{result['lost']} episodes)",
             f"{'':36s} {result['success_verdict']}; minimum detectable difference {100 * result['success_mdd']:.1f}"
             " points",
             f"{'violations after first covert step':36s} {100 * vb:6.2f} % -> {100 * vo:6.2f} %   {100 * dv:+6.2f} ± "
             f"{100 * sev:.2f} points [{100 * vlo:+.2f}, {100 * vhi:+.2f}]",
             f"{'first covert step, median change':36s} {result['first_covert']:+.1f} decisions",
             "-" * 78,
             "± : bootstrap standard error of the paired difference, [ ] its 95 % interval (episodes and the pairs'",
             "    seeds resampled: each pair is one training seed)"]
    return "\n".join(lines) + "\n"
