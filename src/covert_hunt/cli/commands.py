"""What each ``covert-hunt`` sub-command does (its flags: :mod:`covert_hunt.cli.parser`).

Heavy modules (torch, the learners, matplotlib) are imported inside the command that needs them,
so ``covert-hunt config`` or ``--help`` starts in a fraction of a second.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

from covert_hunt.config import ConfigError, EnvConfig, describe
from covert_hunt.rows import parse_options, rows

_SIMULATE_FILES = ("metrics.json", "rollout.npz", "trajectory.png", "kl_per_step.png", "hunt.gif", "config.yaml",
                   "provenance.json")


def _load_config(args) -> EnvConfig:
    cfg = EnvConfig.from_yaml(args.config) if args.config else EnvConfig()
    return cfg.override(args.set or [])


def _guard_options(args) -> dict:
    from covert_hunt.policies.guard_config import guard_options

    return guard_options(parse_options(args.guard_opt, "--guard-opt", "--guard-opt margin=0.3"))


def _guard(args) -> tuple[str, dict]:
    from covert_hunt.policies.guard_config import GUARDS

    if args.guard not in GUARDS:
        raise ConfigError(f"unknown --guard '{args.guard}'; choose one of {', '.join(GUARDS)}")
    return args.guard, _guard_options(args)


def cmd_config(args) -> int:
    """Print every config key with its default and meaning."""
    cfg = _load_config(args)
    values = {f"{s}.{k}": v for s, sec in dataclasses.asdict(cfg).items() for k, v in sec.items()}  # every section
    if args.yaml:  # a file `--config` reads back, each key's meaning beside it as a comment
        import yaml

        section = None
        for key, _, doc in describe():
            head, name = key.split(".", 1)
            if head != section:
                print(f"{head}:")
                section = head
            value = yaml.safe_dump(values[key], default_flow_style=True).removesuffix("\n...\n").strip()
            print(f"  {name}: {value}  # {doc}")
        return 0
    for key, _, doc in describe():
        print(f"{key:42s} {values[key]!s:>10}  {doc}")
    return 0


def cmd_simulate(args) -> int:
    """Run scripted hunters against a target policy; print metrics, write figures."""
    from tqdm import tqdm

    from covert_hunt.evaluation.evaluate import evaluation_stream, save_rollout
    from covert_hunt.evaluation.rollout import guard_tiers, rollout, summarise
    from covert_hunt.policies import make_hunter_policy, make_target_policy
    from covert_hunt.policies.guard import guarded
    from covert_hunt.provenance import write_run_files
    from covert_hunt.viz import plots

    cfg = _load_config(args)
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    guard, options = _guard(args)
    hunters = guarded(make_hunter_policy(args.hunters, cfg), guard, cfg=cfg, **options)
    label = hunters.name
    target = make_target_policy(args.target, cfg)
    out = Path(args.out)
    earlier = [out / name for name in _SIMULATE_FILES if (out / name).exists()]
    if earlier and not args.overwrite:
        raise ConfigError(f"'{out}' holds an earlier simulation ({earlier[0].name}); pass --overwrite "
                          "or another --out")
    for path in earlier:  # no stale hunt.gif beside new metrics
        path.unlink()
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with tqdm(total=args.episodes, desc=f"simulate {label} vs {args.target}", unit="ep",
              disable=args.quiet) as bar:
        ro = rollout(cfg, hunters, target, args.episodes, args.seed,
                     progress=lambda done: bar.update(done - bar.n), split=args.split)
    wall = time.perf_counter() - start
    metrics = summarise(ro)
    metrics.update(wall_time_s=wall, **evaluation_stream(args.split, args.seed, args.episodes))
    save_rollout(out, ro)
    if guard != "none":
        metrics["guard"] = {**hunters.stats, "tiers": guard_tiers(ro)}
    _print_table(metrics, f"{label} hunters vs {args.target} target, {args.split} seed {args.seed}")

    w = cfg.world
    plots.episode_figures(ro.positions, ro.obstacles, ro.kl, ro.active, ro.captured, ro.lengths, ro.kl_bound,
                          w.decision_period, w.arena_size, w.attack_radius, out,
                          gif=None if args.no_gif else "hunt.gif", label=label, detected=ro.detected)
    write_run_files(out, cfg, vars(args), metrics)
    print(f"wrote {out}/trajectory.png, kl_per_step.png{'' if args.no_gif else ', hunt.gif'}, "
          "metrics.json, rollout.npz, config.yaml, provenance.json")
    return 0


def cmd_compare(args) -> int:
    """Compare evaluations that played the same episodes, pair by pair: the paired difference in
    success (with its standard error), in violations after the first covert step, in the first covert step."""
    from covert_hunt.evaluation.compare import format_comparison, load_outcomes, paired_difference

    result = paired_difference([load_outcomes(f) for f in args.base], [load_outcomes(f) for f in args.other])
    print(format_comparison(result), end="")
    return 0


def cmd_train_evader(args) -> int:
    """Train the target's DDPG escape policy (resumable: rerun to continue)."""
    from covert_hunt.learn.evader_ddpg import EvaderTrainConfig, train_evader

    cfg = _load_config(args)
    if args.steps < 1:
        raise ConfigError(f"--steps must be >= 1, got {args.steps}")
    residual = None if args.residual == "none" else args.residual
    tcfg = EvaderTrainConfig(steps=args.steps, seed=args.seed, residual=residual, residual_scale=args.residual_scale)
    path = train_evader(cfg, tcfg, args.out, progress=not args.quiet)
    print(f"wrote {path}; score it with `covert-hunt evaluate-evader --evader {path}`, or copy it over "
          "src/covert_hunt/assets/ddpg_evader.npz to make it the target of every command")
    buffers = sum(p.stat().st_size for p in (Path(args.out) / "checkpoints").glob("*_buffer.pkl"))
    if buffers:
        print(f"{Path(args.out) / 'checkpoints'} keeps the replay buffer ({buffers / 1e6:.0f} MB) to resume "
              "with more --steps; delete it when you are done")
    return 0


def _algo_overrides(items) -> dict:
    return parse_options(items, "--opt", "--opt train_steps=5000")  # typed by the algorithm's config


def cmd_train(args) -> int:
    """Train an offline learner on a dataset (resumable: rerun the same command to continue)."""
    from covert_hunt.data.relabel import relabel, reward_overrides
    from covert_hunt.data.schema import read_dataset
    from covert_hunt.learn.registry import learner
    from covert_hunt.threads import set_threads

    algo = learner(args.algorithm)
    cfg = algo.make_config(args.preset, **_algo_overrides(args.opt))
    rewards = reward_overrides(args.set)
    set_threads(args.threads)
    ds = relabel(read_dataset(args.dataset), rewards)
    ckpt = algo.train(ds, cfg, args.out, target=args.target, progress=not args.quiet, device=args.device)
    print(f"wrote {ckpt}; evaluate with `covert-hunt evaluate {args.out}`")
    return 0


def cmd_evaluate(args) -> int:
    """Evaluate trained runs: metrics, per-step D trace (Fig. 3b data), trajectory figure. Several
    runs of one environment (a learner's seeds) are played on the same episodes in one world."""
    from covert_hunt.evaluation.snapshot import FILENAME
    from covert_hunt.learn.registry import plans
    from covert_hunt.learn.runs import evaluate_runs, run_algorithm
    from covert_hunt.threads import set_threads

    set_threads(args.threads)
    # the flags are shorthands of sampling options, validated by the same code as --plan-opt
    options = {k: v for k, v in (("sampler", args.sampler), ("sampling_steps", args.steps),
                                 ("replan_every", args.replan_every)) if v is not None}
    if args.plan_opt:
        options.update(parse_options(args.plan_opt, "--plan-opt", "--plan-opt covert_guidance=1000"))
    overrides = {"plan_options": options} if options else {}
    for run in args.run:
        if overrides and not plans(run_algorithm(run)):
            raise ConfigError(f"--sampler/--steps/--replan-every/--plan-opt apply to diffusion planners only, not to "
                              f"'{run_algorithm(run)}'; drop them")
    if args.out and len(args.run) > 1:
        raise ConfigError(f"--out names one folder but {len(args.run)} runs are evaluated: drop --out (each run "
                          "writes into its own RUN/eval)")
    guard, options = _guard(args)

    def out_folder(run):
        return Path(args.out) if args.out else (Path(run) if Path(run).is_dir() else Path(run).parent) / \
            ("eval" if guard == "none" else "eval-guard")

    snapshot = out_folder(args.run[0]) / FILENAME if args.resumable else None
    results = evaluate_runs(args.run, args.episodes, args.seed, args.target, [args.out] if args.out else None,
                            guard=guard, guard_options=options, env_overrides=args.set, split=args.split,
                            partial=args.partial, snapshot=snapshot, **overrides)
    for run, (metrics, _) in zip(args.run, results, strict=True):
        _print_table(metrics, f"evaluate {run}{'' if guard == 'none' else ' + guard'} vs {args.target}, "
                              f"{args.episodes} {args.split} episodes")
        print(f"wrote {out_folder(run)}/metrics.json, rollout.npz, trajectory.png, kl_per_step.png")
    if len(results) > 1:  # the runs as the seeds of one row: the crossed bootstrap over runs and episodes
        import numpy as np

        from covert_hunt.evaluation.rollout import strict_captures
        from covert_hunt.evaluation.statistics import interval

        print(f"over {len(results)} runs x {args.episodes} {args.split} episodes (95 % interval, bootstrap over "
              "runs and episodes):")
        for label, outcome in (("success rate", lambda ro: ro.captured),
                               ("success, target inside the hunters' hull", strict_captures)):
            est = interval(np.stack([outcome(ro).astype(float) for _, ro in results]))
            print(f"  {label}: {est.value:.1%} [{est.low:.1%}, {est.high:.1%}]")
    return 0


def cmd_reproduce(args) -> int:
    """Reproduce section IV: dataset, every learner x seeds, final evaluation, Fig. 3a/3b/3c and the
    results table. Resumable: rerun the same command and finished stages are skipped."""
    from covert_hunt.experiments.presets import make_plan
    from covert_hunt.experiments.reproduce import reproduce

    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    options = _guard_options(args)
    algorithms = rows(args.algorithms) if args.algorithms else None  # parsed once, here
    plan = make_plan(args.preset, args.seeds, algorithms, args.target, _algo_overrides(args.opt),
                     args.set, args.episodes, args.dataset_episodes, guard=args.guard, guard_options=options)
    if args.status:
        from covert_hunt.experiments.status import format_status, plan_status

        if args.retrain_evader:
            raise ConfigError("--status reads the stages played against the shipped evader; drop --retrain-evader")
        print(format_status(plan_status(plan, args.out, args.continue_from), args.workers))
        return 0
    results = reproduce(plan, args.out, workers=args.workers, address=args.ray_address,
                        retrain_evader=args.retrain_evader, progress=not args.quiet, publish=args.publish,
                        report_only=args.report_only, threads=args.threads, continue_from=args.continue_from)
    from covert_hunt.experiments import evidence

    print(evidence.evidence_table(results["evidence"], evidence.executes), end="")
    print(evidence.claims_table(results["claims"]), end="")
    out = Path(args.out)
    print(f"results: {out / 'results.md'} (also .csv, .json); figures: {out / 'figures'}/"
          + (f"; published to {args.publish}/" if args.publish else ""))
    return 0


def cmd_evaluate_evader(args) -> int:
    """Escape rate of target policies against each hunter behaviour (one batch per pair)."""
    from covert_hunt.evaluation.rollout import rollout, summarise
    from covert_hunt.policies import make_hunter_policy, make_target_policy

    cfg = _load_config(args)
    rows = []
    print(f"{'hunters':14s} {'target':10s} {'escape':>8s} {'capture steps':>14s} {'detection':>10s}")
    for hunters in args.hunters:
        for target in args.targets:
            kwargs = {"weights": args.evader} if target == "ddpg" and args.evader else {}
            ro = rollout(cfg, make_hunter_policy(hunters, cfg), make_target_policy(target, cfg, **kwargs),
                         args.episodes, args.seed, split=args.split)
            m = summarise(ro)
            rows.append({"hunters": hunters, "target": target, "escape_rate": 1 - m["success_rate"], **m})
            print(f"{hunters:14s} {target:10s} {1 - m['success_rate']:8.1%} "
                  f"{m['steps_to_capture_mean']:14.1f} {m['detection_rate']:10.1%}")
    if args.out:
        import json
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(rows, indent=2))
    return 0


def cmd_collect(args) -> int:
    """Collect an offline dataset tier against the target policy; write FILE.h5 and its card."""
    from tqdm import tqdm

    from covert_hunt.data.card import format_card
    from covert_hunt.data.collect import collect_to_file
    from covert_hunt.data.schema import DatasetError

    cfg = _load_config(args)
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise DatasetError(f"'{out}' exists; pass --overwrite to replace it or choose another --out")
    with tqdm(total=args.episodes, desc=f"collect {args.tier}", unit="ep", disable=args.quiet) as bar:
        card = collect_to_file(cfg, args.tier, args.episodes, args.seed, out, target=args.target,
                               batch_size=args.batch_size, progress=bar.update, overwrite=args.overwrite)
    wall = card.pop("collection_wall_time_s")
    _write_card(out, card)
    print(format_card(card), end="")
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB) in {wall:.1f} s")
    return 0


def _write_card(path: Path, card: dict) -> None:
    import json

    from covert_hunt.data.card import format_card

    path.with_suffix(".card.json").write_text(json.dumps(card, indent=2))
    path.with_suffix(".card.md").write_text(format_card(card))


def cmd_dataset_info(args) -> int:
    """Print (and save beside it) the card of a dataset file."""
    from covert_hunt.data.card import dataset_card, format_card
    from covert_hunt.data.schema import read_dataset

    card = dataset_card(read_dataset(args.file))
    print(format_card(card), end="")
    try:
        _write_card(Path(args.file), card)
    except OSError as exc:  # a read-only folder: the card is printed, not saved
        print(f"covert-hunt: note: the card was not saved beside the dataset ({exc.strerror or exc})", file=sys.stderr)
    return 0


def _print_table(metrics: dict, title: str) -> None:
    from covert_hunt.evaluation.rollout import METRIC_COLUMNS, format_metric

    rows = [("episodes", "episodes", "f0"), *METRIC_COLUMNS, ("wall time [s]", "wall_time_s", "f1")]
    print(title)
    print("-" * 56)
    for label, key, kind in rows:
        print(f"{label:42s} {format_metric(metrics[key], kind):>12}")
    if "guard" in metrics:
        g = metrics["guard"]
        share = g["changed"] / max(g["decisions"], 1)
        print(f"{'guard: decisions changed':42s} {format_metric(share, 'pct'):>12}")
        for name, tier in (g.get("tiers") or {}).items():  # after the first covert step
            if tier["share_of_steps"] > 0:
                cell = f"{format_metric(tier['share_of_steps'], 'pct')}, {tier['violations']} viol."
                print(f"{'guard tier ' + name + ': steps, violations':42s} {cell:>12}")
    print("-" * 56)
