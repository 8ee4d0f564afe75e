"""The results of a reproduction: table (Markdown, CSV, JSON), Fig. 3a/3b/3c, a GIF, results.md."""

from __future__ import annotations

import csv
import io
import os
import shutil
from pathlib import Path

import numpy as np

from covert_hunt.config import ConfigError
from covert_hunt.evaluation.compare import load_outcomes, paired_difference
from covert_hunt.evaluation.rollout import METRIC_COLUMNS, format_metric
from covert_hunt.experiments.plan import Plan, TrainJob
from covert_hunt.files import write_text
from covert_hunt.jsonio import write_json
from covert_hunt.provenance import provenance
from covert_hunt.viz import figures, plots

# the evaluation's metrics, then the training job's timings
COLUMNS = METRIC_COLUMNS + [("training time [min]", "train_time_min", "f1"),
                            ("decision latency [ms]", "decision_latency_ms", "f0")]
TIMING = ("train_time_min", "decision_latency_ms")


def aggregate(trained: list[dict], references: list[dict]) -> list[dict]:
    """One row per algorithm: mean and 95 % CI over seeds of every column."""
    rows = []
    by_algo: dict[str, list[dict]] = {}
    for job in trained:
        values = {**job["metrics"], "train_time_min": job["train_time_s"] / 60}
        if values["never_covert_fraction"] == 1.0:  # stages evaluated before the rate became nan
            values["violation_rate_after_first_covert"] = float("nan")
        by_algo.setdefault(job["algorithm"], []).append(values)
    for ref in references:
        values = dict(ref["metrics"])
        if values["never_covert_fraction"] == 1.0:
            values["violation_rate_after_first_covert"] = float("nan")
        by_algo.setdefault(f"{ref['algorithm']} (scripted)", []).append(values)
    for algo, seeds in by_algo.items():
        row = {"algorithm": algo, "seeds": len(seeds)}
        for _, key, _ in COLUMNS:
            mean, half = figures.mean_ci95([s.get(key, np.nan) for s in seeds])
            row[key], row[key + "_ci95"] = mean, half
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    head = "| algorithm | seeds | " + " | ".join(c for c, _, _ in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    for r in rows:
        cells = [format_metric(r[k], kind, r[k + "_ci95"]) for _, k, kind in COLUMNS]
        lines.append(f"| {r['algorithm']} | {r['seeds']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def guard_costs(trained: list[dict], references: list[dict]) -> list[dict]:
    """Each ``+guard`` row against the same runs unguarded, seed by seed on the same episodes
    (:func:`~covert_hunt.evaluation.compare.paired_difference`): what the guard costs in success,
    with the paired standard error, and what it buys in violations after the first covert step."""
    from covert_hunt.learn.registry import split_guard

    evals: dict[str, dict] = {}
    for job in trained:
        evals.setdefault(job["algorithm"], {})[job.get("seed")] = job.get("eval_dir")
    for ref in references:
        evals.setdefault(f"{ref['algorithm']} (scripted)", {})[None] = ref.get("eval_dir")
    rows = []
    for name, guarded_dirs in evals.items():
        base, is_guarded = split_guard(name.removesuffix(" (scripted)"))
        base += " (scripted)" if name.endswith(" (scripted)") else ""
        plain = evals.get(base, {})
        seeds = [s for s in guarded_dirs if s in plain and guarded_dirs[s] and plain[s]]
        if not is_guarded or not seeds:
            continue
        try:
            result = paired_difference([load_outcomes(plain[s]) for s in seeds],
                                       [load_outcomes(guarded_dirs[s]) for s in seeds])
        except ConfigError:  # an evaluation written before rollouts were kept, or of other episodes
            continue
        rows.append({"algorithm": name, "unguarded": base, **result})
    return rows


def guard_cost_table(rows: list[dict]) -> str:
    """The guard's cost as results.md shows it (empty without ``+guard`` rows)."""
    if not rows:
        return ""
    lines = ["| guarded row | episodes | success, unguarded → guarded | change (paired SE) | episodes won / lost "
             "| violations after first covert step, unguarded → guarded |", "|---|---|---|---|---|---|"]
    for r in rows:
        base, other, d, se = r["success"]
        vb, vo, _, _ = r["violations"]
        lines.append(f"| {r['algorithm']} | {r['episodes']} | {100 * base:.1f} → {100 * other:.1f} % | "
                     f"{100 * d:+.1f} ± {100 * se:.1f} | +{r['won']} / −{r['lost']} | "
                     f"{format_metric(vb, 'pct')} → {format_metric(vo, 'pct')} |")
    return ("\nThe guard's cost, paired: each `+guard` row against the same runs unguarded on the same "
            "episodes (every seed's pair pooled; ± the standard error of the paired difference, "
            "`covert-hunt compare`).\n\n" + "\n".join(lines) + "\n")


def write_report(plan: Plan, dataset: dict, trained: list[dict], references: list[dict], specs: list[TrainJob],
                 out: Path, session: dict) -> dict:
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    rows = aggregate(trained, references)
    costs = guard_costs(trained, references)
    write_text(out / "results.md", results_markdown(plan, dataset, rows, session, costs))
    table = io.StringIO(newline="")
    writer = csv.DictWriter(table, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_text(out / "results.csv", table.getvalue())
    results = {"plan": plan.to_dict(), "rows": rows, "guard_costs": costs, "per_seed": trained,
               "references": references, "dataset_card": dataset["card"], "session": session,
               "provenance": provenance()}
    write_json(out / "results.json", results)
    _figures(plan, trained, references, specs, fig_dir)
    return results


def _figures(plan, trained, references, specs, fig_dir: Path) -> None:
    w = plan.env_config.world
    curves: dict[str, list] = {}
    for job in trained:
        if "+guard" not in job["algorithm"] and "@" not in job["algorithm"]:  # an evaluation row's curve is its run's
            curves.setdefault(job["algorithm"], []).append(job["curve"])
    figures.success_curves_figure(curves, fig_dir / "fig3c_success_rate.png")

    dirs = {s.name: Path(s.dir) for s in specs}
    first_seed = {}  # each algorithm's lowest finished seed (seed 0 unless a report is partial)
    for job in sorted(trained, key=lambda j: j["seed"]):
        where = Path(job["eval_dir"]) if "eval_dir" in job else dirs[f"{job['algorithm']}/seed{job['seed']}"] / "eval"
        first_seed.setdefault(job["algorithm"], where)
    traces, bound = {}, None
    for algo, folder in first_seed.items():
        data = np.load(folder / "rollout.npz")
        traces[algo], bound = (data["kl"], data["active"]), float(data["bound"])
    extremes = ("covert", "greedy", "covert+guard", "greedy+guard")
    for ref in (r for r in references if r["algorithm"] in extremes):  # the two extremes, guarded or not
        data = np.load(Path(ref["eval_dir"]) / "rollout.npz")
        traces[f"{ref['algorithm']} (scripted)"] = (data["kl"], data["active"])
    figures.kl_comparison_figure(traces, bound, w.decision_period, fig_dir / "fig3b_kl_per_step.png")

    shown_algo = "amadp" if "amadp" in first_seed else next(iter(first_seed))
    data = np.load(first_seed[shown_algo] / "rollout.npz")
    plots.episode_figures(data["positions"], data["obstacles"], data["kl"], data["active"], data["captured"],
                          data["lengths"], float(data["bound"]), w.decision_period, w.arena_size, w.attack_radius,
                          fig_dir, trajectory="fig3a_hunt.png", kl_name=None, gif="hunt.gif",
                          label=shown_algo.upper())


def results_markdown(plan: Plan, dataset: dict, rows: list[dict], session: dict, costs: list[dict] = ()) -> str:
    prov = provenance()
    card = dataset["card"]
    seeds = plan.seeds
    cmd = f"covert-hunt reproduce --preset {plan.preset} --seeds {seeds} --workers {session['workers']}"
    from covert_hunt.experiments.reproduce import make_plan

    if plan.algorithms != make_plan(plan.preset, guard=plan.guard).algorithms:  # not the preset's own
        cmd += " --algorithms " + " ".join(plan.algorithms)
    cmd += "".join(f" --opt {k}={v}" for k, v in plan.algo_overrides.items())
    if session.get("missing"):
        cmd += " --report-only"
    return f"""# Results ({plan.preset} preset)

Generated by `{cmd}` (this file is rewritten by every run).

- Machine: {prov['platform']}, {os.cpu_count()} CPU cores, Python {prov['python']}, torch
  {prov['packages']['torch']}; wall time of the session that finished the
  run: {session['wall_time_s_this_session'] / 60:.1f} min (stages cached from earlier sessions are not
  counted; each job's own training time is in the table).
- Dataset: tier `{plan.dataset.tier}`, {card.get('episodes')} episodes, {card.get('transitions')}
  transitions, behaviour success {card.get('success_rate', float('nan')):.1%}, against target `{plan.target}`.
- Learners: preset `{plan.algo_preset}` of each (`covert-hunt train ALGO --preset {plan.algo_preset}`),
  {seeds} seeds each; overrides {plan.algo_overrides or 'none'}.
- Final evaluation: {plan.episodes} episodes (seed 0, the same episodes for every algorithm) against the
  target `{plan.target}`; mean ± 95 % Student-t interval over seeds. Scripted rows are the
  dataset's behaviour controllers scored by the same evaluator.
- Covertness is reported over all steps and over the steps after each formation first met the bound
  (the co-located start cannot be covert; see docs/model.md).

{markdown_table(rows)}{guard_cost_table(list(costs))}{_missing_note(session)}
Figures: `figures/fig3a_hunt.png` (a hunt), `figures/fig3b_kl_per_step.png` (per-step D, the lowest
finished seed of each learner, with the 2ε² line), `figures/fig3c_success_rate.png` (success rate vs
training step, mean and 95 % CI over seeds), `figures/hunt.gif`.
"""


def _missing_note(session: dict) -> str:
    if not session.get("missing"):
        return ""
    return (f"\n**Partial report**: {len(session['missing'])} job(s) had not finished when it was written "
            f"({', '.join(session['missing'])}); rerun the command without `--report-only` to finish them.\n")


HISTORY = "## History"


def publish(out: Path, docs: str | Path) -> None:
    """Copy results.md and the figures into a docs folder (``docs/results.md``, ``docs/figures/``).
    The published file's ``## History`` section, where earlier tables are kept by hand, survives
    (appended after the new report), so republishing never loses a former result."""
    docs = Path(docs)
    (docs / "figures").mkdir(parents=True, exist_ok=True)
    text = (Path(out) / "results.md").read_text().replace("`figures/", f"`{docs.as_posix()}/figures/")
    target = docs / "results.md"
    if target.exists() and (at := target.read_text().find(f"\n{HISTORY}\n")) >= 0:
        text = text.rstrip("\n") + "\n\n" + target.read_text()[at + 1:]
    write_text(target, text)
    for fig in (Path(out) / "figures").iterdir():
        shutil.copy2(fig, docs / "figures" / fig.name)
