"""The paper's comparison figures across algorithms: Fig. 3b (per-step D) and Fig. 3c (success
rate vs training step). Single-episode figures live in :mod:`covert_hunt.viz.plots`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from covert_hunt.rows import Row
from covert_hunt.viz.plots import plt

ALGO_COLOURS = {"amadp": "tab:red", "madiff": "tab:blue", "omar": "tab:green", "macql": "tab:orange",
                "iql": "tab:cyan", "td3bc": "tab:brown", "bc": "tab:gray", "covert": "k", "greedy": "tab:purple"}
# overlapping curves stay visible
ALGO_MARKERS = {"amadp": "o", "madiff": "s", "omar": "^", "macql": "v", "iql": "P", "td3bc": "X", "bc": "D"}
VARIANT_STYLES = ("--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)))  # the k-th variant of one learner


def variant_styles(bases: list[str], variants: list[bool]) -> list:
    """Line styles that tell a learner's variants apart: its own row solid, its k-th variant
    (an option or an @ sampling row) the k-th of VARIANT_STYLES, in the order given, so two
    variants of one colour never share a dash."""
    seen: dict[str, int] = {}
    styles = []
    for base, variant in zip(bases, variants, strict=True):
        if not variant:
            styles.append("-")
            continue
        k = seen.get(base, 0)
        seen[base] = k + 1
        styles.append(VARIANT_STYLES[k % len(VARIANT_STYLES)])
    return styles


def mean_ci95(values) -> tuple[float, float]:
    """Mean and half-width of the 95 % Student-t interval over seeds (nan for one seed)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), float("nan")
    return float(x.mean()), float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))


def success_curves_figure(curves: dict, path: str | Path, title: str = "Success rate during training"):
    """Fig. 3c: ``curves[algorithm]`` is a list over seeds of [(step, success_rate), ...]."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=150)
    all_steps = [s for per_seed in curves.values() for c in per_seed for s, _ in c]
    curves = {algo: [c for c in per_seed if c] for algo, per_seed in curves.items()}
    curves = {algo: per_seed for algo, per_seed in curves.items() if per_seed}
    heads = [Row.parse(algo) for algo in curves]
    styles = variant_styles([r.learner for r in heads], [bool(r.training) for r in heads])
    for per_seed, row, style in zip(curves.values(), heads, styles, strict=True):
        base, variant = row.learner, str(row).partition(":")[2]
        steps = sorted({s for c in per_seed for s, _ in c})
        table = np.array([[dict(c).get(s, np.nan) for s in steps] for c in per_seed])
        stats = [mean_ci95(table[:, j]) for j in range(len(steps))]
        mean = np.array([m for m, _ in stats])
        half = np.nan_to_num(np.array([h for _, h in stats]))
        colour = ALGO_COLOURS.get(base)  # a variant keeps its learner's colour
        seeds = f"{len(per_seed)} seed{'s' if len(per_seed) != 1 else ''}"
        ax.plot(steps, mean, ls=style, marker=ALGO_MARKERS.get(base, "o"), mfc="none",
                color=colour, ms=5, label=f"{base.upper()}{':' + variant if variant else ''} ({seeds})")
        ax.fill_between(steps, np.clip(mean - half, 0, 1), np.clip(mean + half, 0, 1), color=colour,
                        alpha=0.15 if style == "-" else 0.05)  # variants' bands fainter: the learners' stay readable
    if all_steps and max(all_steps) > 20 * min(all_steps):  # learners train for different step counts
        ax.set_xscale("log")
    ax.set_xlabel("training step (gradient updates)")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.14))  # below: curves stay visible
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def kl_comparison_figure(traces: dict, kl_bound: float, decision_period: float, path: str | Path,
                         title: str = "Per-step D, median over evaluation episodes"):
    """Fig. 3b: ``traces[algorithm] = (kl (T, B), active (T, B))``; median over the episodes still
    running, 25-75 % band, and the 2 eps^2 bound. The median, not the mean: late in an episode few
    are still running, and one that never became covert would pull a mean over the bound
    (AMADP seed 0 at decision 350: mean 5.3x the bound over 4 episodes, median 0.24x). Guarded
    rows (``+guard``), when there are any, get a panel of their own beside the policies as they
    act, on the same axes, so neither hides the other."""
    panels = {False: {}, True: {}}
    for algo, trace in traces.items():
        panels[Row.parse(algo.split()[0]).guarded][algo] = trace
    shown = [(guarded, rows) for guarded, rows in panels.items() if rows]
    fig, axes = plt.subplots(1, len(shown), figsize=(6.4 * len(shown), 4.4), dpi=150, sharey=True, squeeze=False)
    for ax, (guarded, rows) in zip(axes[0], shown, strict=True):
        heads = [Row.parse(algo.split()[0]) for algo in rows]  # "bc+guard:top_fraction=0.8", "covert (scripted)"
        styles = variant_styles([r.learner for r in heads], [bool(r.training or r.sampling) for r in heads])
        for (algo, (kl, active)), head, style in zip(rows.items(), heads, styles, strict=True):
            base = head.learner
            kl = np.where(active, kl, np.nan)
            keep = np.isfinite(kl).sum(1) > 0
            steps = np.arange(1, kl.shape[0] + 1)[keep]
            with np.errstate(all="ignore"):
                lo, mid, hi = np.nanpercentile(kl[keep], [25, 50, 75], axis=1)
            colour = ALGO_COLOURS.get(base)  # each learner keeps its colour
            style = ":" if style == "-" and "(" in algo else style  # scripted rows dotted
            ax.plot(steps, mid, color=colour, lw=1.3, ls=style,
                    label=algo.upper() if algo in ALGO_COLOURS else algo)
            ax.fill_between(steps, lo, hi, color=colour, alpha=0.08)
        ax.axhline(kl_bound, color="r", ls="--", lw=1.5, label=r"bound $2\epsilon^2$")
        ax.set_yscale("log")
        ax.set_xlabel(f"decision step (x {decision_period:g} s)")
        ax.set_title(f"{title}, inside the covert guard" if guarded else title, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    axes[0][0].set_ylabel(r"$D(Q_0\|Q_1)$ [nats]")
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
