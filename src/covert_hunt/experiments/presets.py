"""The reproduction's presets and :func:`make_plan`, which resolves one into a :class:`Plan`.

A preset names the rows of its table (:class:`~covert_hunt.rows.Row`, as users type them), the
dataset, the evaluation (test episodes, harder settings) and the guard; :func:`make_plan` checks
every row against the learner registry before any work, in one line for a bad one.
"""

from __future__ import annotations

from covert_hunt.config import ConfigError
from covert_hunt.experiments.plan import DatasetSpec, EvaderSpec, Plan
from covert_hunt.learn.registry import ALGORITHMS, check_row
from covert_hunt.policies.guard_config import GUARDS
from covert_hunt.rows import Row, rows

CAPTURE_REWARD = 14_600.0
"""reward.capture of the aligned rows: capture as the absorbing success state at gamma 0.95
(``RewardConfig.absorbing_capture(0.95)``, docs/model.md "Paying for capture")"""

PAPER_EXECUTION = "@inverse_model=learned,covert_guidance=0"
"""a planner executed as the paper does: the learned inverse dynamics on unguided plans"""

PRESETS = {
    # Table I for every learner, the mixed dataset of docs/datasets.md, 200 test episodes, 5 seeds.
    "paper": {"env": [], "dataset": {"tier": "mixed", "episodes": 400, "seed": 0}, "algo_preset": "paper",
              "episodes": 200, "seeds": 5,
              "algorithms": [*ALGORITHMS, "bc:top_fraction=0.8",  # %BC: the floor of docs/baselines.md
                             "bc:min_covert_share=0.8",  # BC on the covert-seeking episodes
                             # the objective that pays for capture (docs/baselines.md), beside the paper's
                             *(f"{name}:reward.capture={CAPTURE_REWARD:g}" for name in ("iql", "td3bc")),
                             # IQL on %BC's episodes, at its beta and at 0.3, chosen on validation (docs/baselines.md)
                             f"iql:reward.capture={CAPTURE_REWARD:g},top_fraction=0.8",
                             f"iql:reward.capture={CAPTURE_REWARD:g},top_fraction=0.8,beta=0.3",
                             "amadp" + PAPER_EXECUTION, "madiff" + PAPER_EXECUTION],
              # claim 3, the attention ablation: rows of the same table without +guard twins, 3 seeds
              "ablations": ["amadp:attention=self", "amadp:attention=off"], "ablation_seeds": 3,
              "references": ["covert", "noisy-covert", "late-covert", "greedy", "random"],  # the mixed tier's
              # off the ceiling: the test episodes again under the ocean current no dataset episode had
              "settings": {"current": ["world.current=true"]},
              "evader": {"steps": 100_000, "seed": 0}, "guard": "covert"},
    # Where being heard costs the hunt (configs/alert_gated.yaml, docs/model.md): its own mixed dataset
    # against the alert-gated gap-seeker, every learner's paper preset retrained there, 3 seeds x 200
    # test episodes; `make reproduce-alert` publishes it to docs/alert-gated/.
    "alert-gated": {"env": ["covert.detector=sequential", "covert.sequential_threshold=6.9", "evasion.gate=alarm",
                            "evasion.patrol_speed=0.1", "evasion.sprint_speed=0.4", "evasion.sprint_budget=8000"],
                    "target": "gap-seeker", "dataset": {"tier": "mixed", "episodes": 400, "seed": 0},
                    "algo_preset": "paper", "episodes": 200, "seeds": 3,
                    "algorithms": [*ALGORITHMS, "bc:top_fraction=0.8"],
                    "references": ["covert", "noisy-covert", "late-covert", "greedy", "random"],
                    "evader": {"steps": 100_000, "seed": 0}, "guard": "covert"},
    # `make demo`: the whole pipeline in about eight minutes on two cores, long enough to capture.
    # AMADP as shipped (D-guided plans, the vehicle model) beside the paper's execution (the @ row);
    # guard_rows name rows without their ':' options, so the @ row gets no +guard twin here.
    "demo": {"env": [], "dataset": {"tier": "mixed", "episodes": 200, "seed": 0}, "algo_preset": "demo",
             "episodes": 10, "references": ["covert", "greedy"],
             "algorithms": [*ALGORITHMS, "amadp" + PAPER_EXECUTION, "madiff" + PAPER_EXECUTION],
             "evader": {"steps": 2_000, "seed": 0}, "guard": "covert", "guard_rows": ["amadp", "bc", "covert"],
             "settings": {"current": ["world.current=true"]}},
    # The same pipeline in seconds (tests): short episodes, a tiny dataset, a few hundred steps.
    "quick": {"env": ["world.max_steps=120"], "dataset": {"tier": "mixed", "episodes": 16, "seed": 0},
              "algo_preset": "quick", "episodes": 8, "references": ["covert", "greedy"],
              "evader": {"steps": 2_000, "seed": 0}, "guard": "none", "settings": {"current": ["world.current=true"]}},
}


def make_plan(preset: str, seeds: int | None = None, algorithms=None, target: str | None = None,
              algo_overrides: dict | None = None, env_overrides: list[str] | None = None,
              episodes: int | None = None, dataset_episodes: int | None = None, guard: str | None = None,
              guard_options: dict | None = None) -> Plan:
    """The resolved experiment: everything that decides its results (and so its stage hashes).

    ``algorithms`` (rows, or their text) default to the preset's (every learner; the paper preset
    adds %BC, BC on the covert-seeking episodes, the paper's execution of the planners and the
    attention ablation). ``guard`` (default: the preset's; paper and demo ``covert``) adds a
    ``+guard`` row for every learner and scripted reference: the same policy inside the covert guard.
    A named row that is one of the preset's ablations keeps the ablation's seeds and has no twin."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown reproduce preset '{preset}'; choose one of {', '.join(PRESETS)}")
    base = PRESETS[preset]
    ablations = rows(base.get("ablations", []))
    learners = rows(base.get("algorithms", ALGORITHMS) if algorithms is None else algorithms)
    if algorithms is not None:  # a named row the preset ablates stays its ablation row: its seeds, no twin
        ablations = tuple(row for row in ablations if row in learners)
        learners = tuple(row for row in learners if row not in ablations)
    seeds = base.get("seeds", 3) if seeds is None else seeds
    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds}")
    for row in (*learners, *ablations):
        check_row(row, base["algo_preset"])
    references = rows(base["references"])
    if guard is not None and guard not in GUARDS:
        raise ConfigError(f"unknown guard '{guard}'; choose one of {', '.join(GUARDS)}")
    chosen = base["guard"] if guard is None else guard
    if chosen == "covert":  # a +guard row beside each (the preset's guard_rows: those only)
        twins = base.get("guard_rows") if guard is None else None
        learners, references = _with_guard_rows(learners, twins), _with_guard_rows(references, twins)
    dataset = DatasetSpec(**{**base["dataset"], **({} if dataset_episodes is None else {"episodes": dataset_episodes})})
    plan = Plan(preset=preset, seeds=seeds, algorithms=rows((*learners, *ablations)), references=references,
                target=base.get("target", "ddpg") if target is None else target,
                env=(*base["env"], *(env_overrides or [])), dataset=dataset,
                algo_preset=base["algo_preset"], algo_overrides=dict(algo_overrides or {}),
                episodes=base["episodes"] if episodes is None else episodes, evader=EvaderSpec(**base["evader"]),
                guard=chosen, guard_options=dict(guard_options or {}),
                settings={k: list(v) for k, v in base.get("settings", {}).items()},
                row_seeds={str(row.trained): min(seeds, base["ablation_seeds"]) for row in ablations
                           if "ablation_seeds" in base})
    _ = plan.env_config  # a bad environment override fails here, in one line
    for overrides in plan.settings.values():
        plan.env_config.override(list(overrides))
    return plan


def _with_guard_rows(names: tuple[Row, ...], twins: list[str] | None) -> tuple[Row, ...]:
    """``names`` and, after them, the ``+guard`` row of each unguarded one (of ``twins`` only: rows
    named without their ':' options, ``amadp`` for ``amadp:attention=off``; an ``@`` row keeps its
    sampling options, ``amadp@inverse_model=vehicle``)."""
    return rows((*names, *(row.with_guard() for row in names
                           if not row.guarded and (twins is None or row.family in twins))))
