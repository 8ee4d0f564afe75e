"""The evidence of a reproduction: each row's outcomes on the test episodes as seeds × episodes
matrices, bootstrap intervals and IQMs (:mod:`covert_hunt.evaluation.statistics`), the paper's
claims as differences with their power, and the performance profiles beside Fig. 3c."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.evaluation import statistics as st
from covert_hunt.evaluation.compare import Outcomes, load_outcomes
from covert_hunt.learn.registry import plans
from covert_hunt.rows import Row

#: The paper's claims as (row, compared with): 1 AMADP over MADiff, 2 over the baselines,
#: 3 adaptive attention over self-attention and none; each also as the paper executes them.
CLAIMS = [
    ("1: AMADP vs MADiff", "amadp", "madiff"),
    ("1: AMADP vs MADiff, as the paper executes both", "amadp@inverse_model=learned,covert_guidance=0",
     "madiff@inverse_model=learned,covert_guidance=0"),
    ("2: AMADP vs MACQL", "amadp", "macql"),
    ("2: AMADP vs OMAR", "amadp", "omar"),
    ("2: AMADP vs IQL", "amadp", "iql"),
    ("2: AMADP vs TD3+BC", "amadp", "td3bc"),
    ("2: AMADP vs BC", "amadp", "bc"),
    ("2: AMADP vs %BC", "amadp", "bc:top_fraction=0.8"),
    ("2: AMADP vs IQL on %BC's episodes at beta 0.3, capture paid", "amadp",
     "iql:reward.capture=14600,top_fraction=0.8,beta=0.3"),
    ("3: adaptive vs self-attention", "amadp", "amadp:attention=self"),
    ("3: adaptive vs no attention", "amadp", "amadp:attention=off"),
    # the baselines' checks (docs/baselines.md): offline RL against BC and %BC, and what paying
    # for capture does to the learners that read rewards
    ("B: IQL, capture paid, vs %BC", "iql:reward.capture=14600", "bc:top_fraction=0.8"),
    ("B: TD3+BC, capture paid, vs %BC", "td3bc:reward.capture=14600", "bc:top_fraction=0.8"),
    ("B: IQL on %BC's episodes, capture paid, vs %BC", "iql:reward.capture=14600,top_fraction=0.8",
     "bc:top_fraction=0.8"),
    ("B: IQL on %BC's episodes vs on every episode, capture paid", "iql:reward.capture=14600,top_fraction=0.8",
     "iql:reward.capture=14600"),
    ("B: IQL on %BC's episodes at beta 0.3, capture paid, vs %BC", "iql:reward.capture=14600,top_fraction=0.8,beta=0.3",
     "bc:top_fraction=0.8"),
    ("B: IQL on %BC's episodes, beta 0.3 vs 3, capture paid", "iql:reward.capture=14600,top_fraction=0.8,beta=0.3",
     "iql:reward.capture=14600,top_fraction=0.8"),
    ("B: IQL vs BC", "iql", "bc"),
    ("B: TD3+BC vs BC", "td3bc", "bc"),
    ("B: MACQL vs BC", "macql", "bc"),
    ("B: OMAR vs BC", "omar", "bc"),
    ("B: IQL, capture paid vs the paper's reward", "iql:reward.capture=14600", "iql"),
    ("B: TD3+BC, capture paid vs the paper's reward", "td3bc:reward.capture=14600", "td3bc"),
]

SCRIPTED = " (scripted)"


def row_outcomes(trained: list[dict], references: list[dict]) -> dict[str, list[Outcomes]]:
    """Every row's evaluations in seed order (a scripted row is one evaluation): each record's
    ``outcomes`` where it carries them (``reproduce`` attaches them, from its folders or a ledger),
    else its evaluation folder's; rows whose folders cannot be read are left out."""
    rows: dict[str, list[tuple[int, Outcomes | str]]] = {}
    for record, suffix in [(job, "") for job in trained] + [(ref, SCRIPTED) for ref in references]:
        if (found := record.get("outcomes") or record.get("eval_dir")) is not None:
            rows.setdefault(record["algorithm"] + suffix, []).append((record.get("seed", 0), found))
    out = {}
    for name, runs in rows.items():
        try:
            out[name] = [o if isinstance(o, Outcomes) else load_outcomes(o)
                         for _, o in sorted(runs, key=lambda r: r[0])]
        except ConfigError:
            continue
    return out


def matrices(runs: list[Outcomes]) -> dict[str, np.ndarray]:
    """Per-episode metrics of one row as seeds × episodes matrices (NaN where undefined)."""
    def stack(f):
        return np.stack([np.asarray(f(o), dtype=float) for o in runs])

    nan = np.nan
    return {
        "success": stack(lambda o: o.captured),
        "strict": stack(lambda o: o.strict if o.strict is not None else np.full(len(o.captured), nan)),
        "steps_to_capture": stack(lambda o: np.where(o.captured, o.lengths, nan) if o.lengths is not None
                                  else np.full(len(o.captured), nan)),
        "violations": stack(lambda o: o.violations),
        "covert_steps": stack(lambda o: o.steps),
        "violation_share": stack(lambda o: np.where(o.steps > 0, o.violations / np.maximum(o.steps, 1), nan)),
        "first_covert": stack(lambda o: np.where(o.first_covert >= 0, o.first_covert, nan)),
        "collisions": stack(lambda o: o.collisions if o.collisions is not None else np.full(len(o.captured), nan)),
    }


def evidence_rows(outcomes: dict[str, list[Outcomes]]) -> list[dict]:
    """One row per entry: its seeds and episodes, and every metric's estimate and interval."""
    rows = []
    for name, runs in outcomes.items():
        m = matrices(runs)
        rows.append({
            "algorithm": name, "seeds": m["success"].shape[0], "episodes": m["success"].shape[1],
            "success": st.interval(m["success"]).as_dict(),
            "strict_success": st.interval(m["strict"]).as_dict(),
            "steps_to_capture_iqm": st.interval(m["steps_to_capture"], "iqm").as_dict(),
            "violation_rate_after_first_covert": st.ratio_interval(m["violations"], m["covert_steps"]).as_dict(),
            "violation_share_iqm": st.interval(m["violation_share"], "iqm").as_dict(),
            "first_covert_iqm": st.interval(m["first_covert"], "iqm").as_dict(),
            "collisions_iqm": st.interval(m["collisions"], "iqm").as_dict(),
        })
    return rows


def _cell(e: dict, pct: bool = False, digits: int = 1, unit: str | None = None) -> str:
    if not np.isfinite(e["value"]):
        return "—"
    k = 100.0 if pct else 1.0
    text = f"{k * e['value']:.{digits}f}"
    if np.isfinite(e["low"]):
        text += f" [{k * e['low']:.{digits}f}, {k * e['high']:.{digits}f}]"
    unit = (" %" if pct else "") if unit is None else unit
    return text + unit


COLUMNS = [("success", "success", True, 1), ("success, target inside the hunters' hull", "strict_success", True, 1),
           ("steps to capture (IQM)", "steps_to_capture_iqm", False, 0),
           ("violations after first covert step", "violation_rate_after_first_covert", True, 2),
           ("per-episode violation share (IQM)", "violation_share_iqm", True, 2),
           ("first covert step (IQM)", "first_covert_iqm", False, 0),
           ("collisions per episode (IQM)", "collisions_iqm", False, 1)]


def evidence_table(rows: list[dict], executes) -> str:
    """The results table: 95 % bootstrap intervals in brackets (seeds and episodes resampled)."""
    head = "| row | executes | seeds × episodes | " + " | ".join(c for c, *_ in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 3)]
    for r in rows:
        cells = [_cell(r[key], pct, digits) for _, key, pct, digits in COLUMNS]
        lines.append(f"| {r['algorithm']} | {executes(r['algorithm'])} | {r['seeds']} × {r['episodes']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def claims(outcomes: dict[str, list[Outcomes]], pairs=CLAIMS, settings: list[dict] = ()) -> list[dict]:
    """Each claim whose two rows were run: the difference in success (points) and in violations
    after the first covert step, with interval, MDD and verdict, and P(row > other) of the seeds'
    success rates over the evaluation settings (the plan's own and each harder one the rows have)."""
    out = []
    for label, row, other in pairs:
        if row not in outcomes or other not in outcomes:
            continue
        a, b = matrices(outcomes[other]), matrices(outcomes[row])
        if a["success"].shape[1] != b["success"].shape[1]:
            continue
        success = st.difference(a["success"], b["success"])
        share = st.difference(a["violation_share"], b["violation_share"])
        columns = [(b["success"].mean(1), a["success"].mean(1))]
        for setting in settings:
            if row in setting and other in setting and len(setting[row]) == len(outcomes[row]) \
                    and len(setting[other]) == len(outcomes[other]):
                columns.append((matrices(setting[row])["success"].mean(1), matrices(setting[other])["success"].mean(1)))
        # a Mann-Whitney over one seed a side is no estimate
        x, y = np.stack([c[0] for c in columns], 1), np.stack([c[1] for c in columns], 1)
        poi = st.probability_of_improvement(x, y) if min(len(x), len(y)) >= 2 else st.Estimate(*[float("nan")] * 4)
        out.append({"claim": label, "row": row, "other": other, "seeds": (b["success"].shape[0], a["success"].shape[0]),
                    "success_difference": success, "violation_share_difference": share,
                    "probability_of_improvement": poi.as_dict(), "settings": len(columns)})
    return out


def claims_table(rows: list[dict]) -> str:
    if not rows:
        return ""
    lines = ["| claim | seeds | success difference, points [95 % CI] | minimum detectable difference | verdict "
             "| P(row > other), seeds' success rates [95 % CI] | violation share difference, points [95 % CI] "
             "| verdict |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s, v, p = r["success_difference"], r["violation_share_difference"], r["probability_of_improvement"]
        n = r.get("settings", 1)
        poi_text = (f"{_cell(p, digits=2)} ({n} setting{'s' if n > 1 else ''})" if np.isfinite(p["value"])
                    else "— (one seed)")
        lines.append(f"| {r['claim']} (`{r['row']}` − `{r['other']}`) | {r['seeds'][0]} / {r['seeds'][1]} | "
                     f"{_cell(s, True, unit='')} | {100 * s['mdd']:.1f} | {s['verdict']} | {poi_text} | "
                     f"{_cell(v, True, 2, unit='')} | {v['verdict']} |")
    return ("\nThe paper's claims (1–3) and the baselines' checks (B) on the test episodes: row minus other, "
            "episodes paired, seeds resampled "
            "within each row; *shown* where the 95 % interval excludes 0, else *not shown at this power*, "
            "with the smallest difference this design detects 80 % of the time beside it.\n\n"
            + "\n".join(lines) + "\n")


def guard_costs(outcomes: dict[str, list[Outcomes]]) -> list[dict]:
    """Each ``+guard`` row against the same runs unguarded (seeds paired, episodes paired)."""
    rows = []
    for name, runs in outcomes.items():
        row = Row.parse(name.removesuffix(SCRIPTED))
        base = str(row.unguarded) + (SCRIPTED if name.endswith(SCRIPTED) else "")
        if not row.guarded or base not in outcomes or len(outcomes[base]) != len(runs):
            continue
        a, b = matrices(outcomes[base]), matrices(runs)
        rows.append({"algorithm": name, "unguarded": base, "seeds": len(runs), "episodes": a["success"].shape[1],
                     "success": (float(a["success"].mean()), float(b["success"].mean())),
                     "success_difference": st.difference(a["success"], b["success"], paired_seeds=True),
                     "violations": (st.ratio_interval(a["violations"], a["covert_steps"]).value,
                                    st.ratio_interval(b["violations"], b["covert_steps"]).value)})
    return rows


def _rate(value: float) -> str:
    return f"{100 * value:.2f} %" if np.isfinite(value) else "— (never covert)"


def guard_cost_table(rows: list[dict]) -> str:
    if not rows:
        return ""
    lines = ["| guarded row | seeds × episodes | success, unguarded → guarded | change, points [95 % CI] "
             "| minimum detectable difference | violations after first covert step, unguarded → guarded |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        (b, o), d, (vb, vo) = r["success"], r["success_difference"], r["violations"]
        lines.append(f"| {r['algorithm']} | {r['seeds']} × {r['episodes']} | {100 * b:.1f} → {100 * o:.1f} % | "
                     f"{_cell(d, True, unit='')} | {100 * d['mdd']:.1f} | {_rate(vb)} → {_rate(vo)} |")
    return ("\nThe guard's cost: each `+guard` row against the same runs unguarded on the same episodes "
            "(seeds and episodes paired).\n\n" + "\n".join(lines) + "\n")


def profile_figure(outcomes: dict[str, list[Outcomes]], path: str | Path) -> None:
    """Performance profiles (rliable): the fraction of runs whose success rate exceeds each level,
    and whose violation rate after the first covert step stays below each level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learners = {k: v for k, v in outcomes.items() if not k.endswith(SCRIPTED)}
    if not learners:
        return
    success = {k: matrices(v)["success"].mean(1, keepdims=True) for k, v in learners.items()}
    violations = {}
    for k, v in learners.items():
        m = matrices(v)
        with np.errstate(invalid="ignore", divide="ignore"):
            violations[k] = -(m["violations"].sum(1) / m["covert_steps"].sum(1))[:, None]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=150)
    # violations span 0.1 % (guarded) to 70 % (unguarded): a log axis shows both
    for ax, scores, taus, label in ((axes[0], success, np.linspace(0, 1, 101), "success rate τ"),
                                    (axes[1], violations, -np.logspace(-4, 0, 101), "violation rate τ")):
        finite = {k: np.nan_to_num(v, nan=-1.0) for k, v in scores.items()}
        profiles, cis = st.performance_profile(finite, taus)
        for name in finite:
            x = np.abs(taus) if ax is axes[1] else taus
            ax.plot(100 * x, profiles[name], label=name)
            ax.fill_between(100 * x, cis[name][0], cis[name][1], alpha=0.15)
        ax.set_xlabel(f"{label} [%]")
        ax.grid(alpha=0.3)
    axes[1].set_xscale("log")
    axes[0].set_ylabel("fraction of runs with success > τ")
    axes[1].set_ylabel("fraction of runs with violations < τ")
    axes[1].legend(fontsize=6, loc="lower right")
    fig.suptitle("Performance profiles on the test episodes (95 % bootstrap bands)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def executes(row: str) -> str:
    """What a row runs, in words: which execution of a planner (the package's default or the
    paper's), whether the covert guard wraps it, or a scripted controller."""
    if row.endswith(SCRIPTED):
        return "scripted controller" + (" + covert guard" if Row.parse(row.removesuffix(SCRIPTED)).guarded else "")
    parsed = Row.parse(row)
    guard = " + covert guard" if parsed.guarded else ""
    if not plans(parsed.learner):
        return "trained policy" + guard
    sampling = parsed.sampling_options
    paper = str(sampling.get("inverse_model")) == "learned" and float(sampling.get("covert_guidance", 1)) == 0
    if paper:
        return "paper's execution: learned inverse dynamics, unguided plans" + guard
    if sampling:
        return "package default with " + ", ".join(f"{k}={v}" for k, v in sampling.items()) + guard
    return "package default: D-guided plans, vehicle inverse model" + guard
