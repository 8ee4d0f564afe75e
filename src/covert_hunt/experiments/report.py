"""The results of a reproduction: table (Markdown, CSV, JSON), Fig. 3a/3b/3c, a GIF, results.md."""

from __future__ import annotations

import csv
import io
import os
import shutil
from pathlib import Path

import numpy as np

from covert_hunt.evaluation.rollout import format_metric
from covert_hunt.experiments import evidence
from covert_hunt.experiments.plan import Plan
from covert_hunt.experiments.presets import PRESETS, make_plan
from covert_hunt.files import write_text
from covert_hunt.jsonio import write_json
from covert_hunt.provenance import provenance
from covert_hunt.rows import Row
from covert_hunt.viz import figures, plots

# what the evidence table does not show: per-seed medians of the rest of the metrics and the costs
COLUMNS = [("detections per step", "detection_rate", "pct"), ("never covert", "never_covert_fraction", "pct"),
           ("violations, all steps", "violation_rate", "pct"), ("training time [min]", "train_time_min", "f1"),
           ("decision latency [ms]", "decision_latency_ms", "f0")]


def aggregate(trained: list[dict], references: list[dict]) -> list[dict]:
    """One row per algorithm: the median over seeds of every column of :data:`COLUMNS`."""
    by_algo: dict[str, list[dict]] = {}
    for job in trained:
        by_algo.setdefault(job["algorithm"], []).append({**job["metrics"], "train_time_min": job["train_time_s"] / 60})
    for ref in references:
        by_algo.setdefault(ref["algorithm"] + evidence.SCRIPTED, []).append(dict(ref["metrics"]))
    rows = []
    for algo, seeds in by_algo.items():
        row = {"algorithm": algo, "seeds": len(seeds)}
        for _, key, _ in COLUMNS:
            values = np.array([s.get(key, np.nan) for s in seeds], dtype=float)
            row[key] = float(np.median(values[np.isfinite(values)])) if np.isfinite(values).any() else float("nan")
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    head = "| row | seeds | " + " | ".join(c for c, _, _ in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    for r in rows:
        cells = [format_metric(r[k], kind) for _, k, kind in COLUMNS]
        lines.append(f"| {r['algorithm']} | {r['seeds']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(plan: Plan, dataset: dict, trained: list[dict], references: list[dict], out: Path,
                 session: dict) -> dict:
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    def in_setting(records, name):
        return [r for r in records if r.get("setting") == name]

    setting_outcomes = {name: evidence.row_outcomes(in_setting(trained, name), in_setting(references, name))
                        for name in plan.settings}
    trained, references = in_setting(trained, None), in_setting(references, None)
    outcomes = evidence.row_outcomes(trained, references)
    ev_rows = evidence.evidence_rows(outcomes)
    setting_rows = {name: evidence.evidence_rows(o) for name, o in setting_outcomes.items()}
    claims = evidence.claims(outcomes, settings=list(setting_outcomes.values()))
    rows = aggregate(trained, references)
    costs = evidence.guard_costs(outcomes)
    write_text(out / "results.md", results_markdown(plan, dataset, rows, session, costs, ev_rows, claims,
                                                    setting_rows))
    table = io.StringIO(newline="")
    flat = [{"row": r["algorithm"], "executes": evidence.executes(r["algorithm"]), "seeds": r["seeds"],
             "episodes": r["episodes"], **{f"{key}_{part}": r[key][part] for _, key, *_ in evidence.COLUMNS
                                           for part in ("value", "low", "high")}} for r in ev_rows]
    writer = csv.DictWriter(table, fieldnames=list(flat[0]))
    writer.writeheader()
    writer.writerows(flat)
    write_text(out / "results.csv", table.getvalue())
    results = {"plan": plan.to_dict(), "evidence": ev_rows, "settings": setting_rows, "claims": claims, "rows": rows,
               "guard_costs": costs, "per_seed": [_portable(r) for r in trained],
               "references": [_portable(r) for r in references], "dataset_card": dataset["card"], "session": session,
               "provenance": provenance()}
    write_json(out / "results.json", results)
    _figures(plan, trained, references, fig_dir)
    evidence.profile_figure(outcomes, fig_dir / "performance_profiles.png")
    return results


def _portable(record: dict) -> dict:
    """A stage's record as results.json keeps it: its per-episode outcomes are the ledger's."""
    return {k: v for k, v in record.items() if k != "outcomes"}


def _figures(plan, trained, references, fig_dir: Path) -> None:
    """Fig. 3c from every row's training curve; Fig. 3a/3b and the GIF from the rollouts of the
    evaluations in this run folder (a ledger's rows have no rollout; with none, they are not drawn)."""
    w = plan.env_config.world
    curves: dict[str, list] = {}
    for job in trained:
        row = Row.parse(job["algorithm"])
        if not row.guarded and not row.sampling:  # an evaluation row's curve is its run's
            curves.setdefault(job["algorithm"], []).append(job["curve"])
    figures.success_curves_figure(curves, fig_dir / "fig3c_success_rate.png")

    def rollout(record) -> Path | None:
        path = Path(record["eval_dir"]) / "rollout.npz" if record.get("eval_dir") else None
        return path if path is not None and path.is_file() else None

    first_seed = {}  # each algorithm's lowest seed evaluated here (seed 0 unless a report is partial)
    for job in sorted(trained, key=lambda j: j["seed"]):
        if (path := rollout(job)) is not None:
            first_seed.setdefault(job["algorithm"], path)
    if not first_seed:
        return
    traces, bound = {}, None
    for algo, path in first_seed.items():
        data = np.load(path)
        traces[algo], bound = (data["kl"], data["active"]), float(data["bound"])
    extremes = ("covert", "greedy", "covert+guard", "greedy+guard")
    for ref in (r for r in references if r["algorithm"] in extremes):  # the two extremes, guarded or not
        if (path := rollout(ref)) is not None:
            data = np.load(path)
            traces[f"{ref['algorithm']} (scripted)"] = (data["kl"], data["active"])
    figures.kl_comparison_figure(traces, bound, w.decision_period, fig_dir / "fig3b_kl_per_step.png")

    shown_algo = "amadp" if "amadp" in first_seed else next(iter(first_seed))
    data = np.load(first_seed[shown_algo])
    plots.episode_figures(data["positions"], data["obstacles"], data["kl"], data["active"], data["captured"],
                          data["lengths"], float(data["bound"]), w.decision_period, w.arena_size, w.attack_radius,
                          fig_dir, trajectory="fig3a_hunt.png", kl_name=None, gif="hunt.gif",
                          label=shown_algo.upper())


def _fewer_seeds(plan: Plan) -> str:
    """The rows trained with fewer seeds than the plan's (the ablations), as a clause."""
    fewer = [f"`{row}` {n}" for row, n in plan.row_seeds.items() if n != plan.seeds]
    return f" ({', '.join(fewer)})" if fewer else ""


def results_markdown(plan: Plan, dataset: dict, rows: list[dict], session: dict, costs: list[dict] = (),
                     ev_rows: list[dict] = (), claims: list[dict] = (), setting_rows: dict | None = None) -> str:
    prov = provenance()
    card = dataset["card"]
    seeds = plan.seeds
    cmd = f"covert-hunt reproduce --preset {plan.preset} --seeds {seeds} --workers {session['workers']}"
    if plan.algorithms != make_plan(plan.preset, guard=plan.guard).algorithms:  # not the preset's own
        cmd += " --algorithms " + " ".join(map(str, plan.algorithms))
    cmd += "".join(f" --opt {k}={v}" for k, v in plan.algo_overrides.items())
    preset = PRESETS[plan.preset]
    cmd += "".join(f" --set {o}" for o in plan.env[len(preset["env"]):])  # beyond the preset's own
    if plan.target != preset.get("target", "ddpg"):
        cmd += f" --target {plan.target}"
    if (record := session.get("ledger")) is not None:
        cmd += f" --continue-from {record['from']}"
    if session.get("missing"):
        cmd += " --report-only"
    return f"""# Results ({plan.preset} preset)

Generated by `{cmd}` (this file is rewritten by every run).

- Machine: {prov['platform']}, {os.cpu_count()} CPU cores, Python {prov['python']}, torch
  {prov['packages']['torch']}; wall time of the session that finished the
  run: {session['wall_time_s_this_session'] / 60:.1f} min (stages cached from earlier sessions are not
  counted; each job's own training time is in the last table).
- Dataset: tier `{plan.dataset.tier}`, {card.get('episodes')} episodes (seed stream `collect/{plan.dataset.seed}`),
  {card.get('transitions')} transitions, behaviour success {card.get('success_rate', float('nan')):.1%}, against
  target `{plan.target}`.
- Learners: preset `{plan.algo_preset}` of each (`covert-hunt train ALGO --preset {plan.algo_preset}`),
  {seeds} seeds each{_fewer_seeds(plan)}; overrides {plan.algo_overrides or 'none'}.
- Final evaluation: episodes 0–{plan.episodes - 1} of the **test** stream, seed 0 (`test/0`: the same
  episodes for every row, none of them in the dataset or in any training run's periodic checks), against
  the target `{plan.target}`, scored once. Scripted rows are the dataset's behaviour controllers on the
  same episodes.{_ledger_line(session)}
- Statistics (`covert_hunt.evaluation.statistics`): brackets are 95 % percentile intervals of the crossed
  bootstrap (training seeds and test episodes resampled), so no interval leaves [0, 100 %]; steps to
  capture, violation shares, first covert step and collisions are interquartile means (IQM) over every
  (seed, episode). Violations after the first covert step pool the steps of every episode.

{evidence.evidence_table(list(ev_rows), evidence.executes)}{_settings_md(plan, setting_rows or {})}\
{evidence.claims_table(list(claims))}{evidence.guard_cost_table(list(costs))}
Per-seed medians of the other metrics and the costs:

{markdown_table(rows)}{_missing_note(session)}
Figures: `figures/fig3a_hunt.png` (a hunt), `figures/fig3b_kl_per_step.png` (per-step D, the lowest
finished seed of each learner, with the 2ε² line), `figures/fig3c_success_rate.png` (success rate on the
training runs' own `train-eval` episodes vs training step, mean and 95 % CI over seeds),
`figures/performance_profiles.png` (the fraction of runs above each success level and below each
violation level, rliable), `figures/hunt.gif`.
"""


def _ledger_line(session: dict) -> str:
    """Where the stages came from, when a published ledger supplied some of them."""
    record = session.get("ledger")
    if record is None:
        return ""
    differ = record["differ"]
    checked = (f"; {record['checked']} rerun beside their entry, "
               + (f"{len(differ)} of them not as published ({', '.join(differ)})" if differ
                  else "every one episode for episode as published")) if record["checked"] else ""
    return (f"\n- Stages: {record['used']} from the published ledger `{record['from']}/ledger/` (each stage's "
            f"per-episode outcomes, named by the hash of its whole config){checked}; the rest run for this table.")


def _settings_md(plan: Plan, setting_rows: dict) -> str:
    """Each harder evaluation setting's table: the same runs on the same test episodes, changed."""
    parts = []
    for name, rows in setting_rows.items():
        if rows:
            change = ", ".join(f"`{o}`" for o in plan.settings[name])
            parts.append(f"\n**Harder setting `{name}`** ({change}; the same runs and test episodes, "
                         "unguarded rows):\n\n" + evidence.evidence_table(rows, evidence.executes))
    return "".join(parts)


def _missing_note(session: dict) -> str:
    if not session.get("missing"):
        return ""
    return (f"\n**Partial report**: {len(session['missing'])} job(s) had not finished when it was written "
            f"({', '.join(session['missing'])}); rerun the command without `--report-only` to finish them.\n")


HISTORY = "## History"


def publish(out: Path, docs: str | Path) -> None:
    """Copy results.md and the figures into a docs folder (``docs/results.md``, ``docs/figures/``;
    the reproduction writes the table's ledger beside them, :mod:`~covert_hunt.experiments.ledger`).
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
