"""The ``covert-hunt`` command line.

Every sub-command takes ``--config FILE.yaml`` and repeatable ``--set section.key=value``
overrides; a bad key, type or value ends with one line on stderr naming it and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from pathlib import Path

from covert_hunt.config import ConfigError, EnvConfig, describe
from covert_hunt.data.schema import DatasetError
from covert_hunt.world.seeding import SPLITS


class _UsageError(Exception):
    """A bad command line, reported in one line (not argparse's usage block)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _UsageError(f"{self.prog}: {message} (see `{self.prog} --help`)")


def _int_at_least(minimum: int):
    """An argparse type: an integer >= ``minimum`` (argparse then exits 2 with one line)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got '{text}'") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value
    parse.__name__ = f"integer >= {minimum}"
    return parse

def _load_config(args) -> EnvConfig:
    cfg = EnvConfig.from_yaml(args.config) if args.config else EnvConfig()
    return cfg.override(args.set or [])


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="YAML file of config sections (see `covert-hunt config`)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override one config key, e.g. --set world.num_hunters=4 (repeatable)")


def _add_guard_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--guard", default="none",
                   help="none or covert: wrap the hunters in the covert guard (docs/guard.md)")
    p.add_argument("--guard-opt", action="append", metavar="KEY=VALUE",
                   help="guard option, e.g. --guard-opt margin=0.3 (repeatable; see docs/guard.md)")


def _guard_options(args) -> dict:
    from covert_hunt.learn.registry import parse_options
    from covert_hunt.policies.guard import guard_options

    return guard_options(parse_options(args.guard_opt, "--guard-opt", "--guard-opt margin=0.3"))


def _guard(args) -> tuple[str, dict]:
    from covert_hunt.policies.guard import GUARDS  # here, not at start-up: it loads the vehicle model

    if args.guard not in GUARDS:
        raise ConfigError(f"unknown --guard '{args.guard}'; choose one of {', '.join(GUARDS)}")
    return args.guard, _guard_options(args)


def cmd_config(args) -> int:
    """Print every config key with its default and meaning."""
    cfg = _load_config(args)
    values = {f"{s}.{k}": v for s, sec in cfg.to_dict().items() for k, v in sec.items()}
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


_SIMULATE_FILES = ("metrics.json", "rollout.npz", "trajectory.png", "kl_per_step.png", "hunt.gif", "config.yaml",
                   "provenance.json")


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
                          gif=None if args.no_gif else "hunt.gif", label=label)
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
    tcfg = EvaderTrainConfig(steps=args.steps, seed=args.seed)
    path = train_evader(cfg, tcfg, args.out, progress=not args.quiet)
    print(f"wrote {path}; score it with `covert-hunt evaluate-evader --evader {path}`, or copy it over "
          "src/covert_hunt/assets/ddpg_evader.npz to make it the target of every command")
    buffers = sum(p.stat().st_size for p in (Path(args.out) / "checkpoints").glob("*_buffer.pkl"))
    if buffers:
        print(f"{Path(args.out) / 'checkpoints'} keeps the replay buffer ({buffers / 1e6:.0f} MB) to resume "
              "with more --steps; delete it when you are done")
    return 0


def _algo_overrides(items) -> dict:
    from covert_hunt.learn.registry import parse_options

    return parse_options(items, "--opt", "--opt train_steps=5000")  # typed by the algorithm's config


def cmd_train(args) -> int:
    """Train an offline learner on a dataset (resumable: rerun the same command to continue)."""
    from covert_hunt.data.schema import read_dataset
    from covert_hunt.learn.registry import learner
    from covert_hunt.threads import set_threads

    algo = learner(args.algorithm)
    cfg = algo.make_config(args.preset, **_algo_overrides(args.opt))
    set_threads(args.threads)
    ds = read_dataset(args.dataset)
    ckpt = algo.train(ds, cfg, args.out, target=args.target, progress=not args.quiet, device=args.device)
    print(f"wrote {ckpt}; evaluate with `covert-hunt evaluate {args.out}`")
    return 0


def cmd_evaluate(args) -> int:
    """Evaluate trained runs: metrics, per-step D trace (Fig. 3b data), trajectory figure. Several
    runs of one environment (a learner's seeds) are played on the same episodes in one world."""
    from covert_hunt.learn.registry import evaluate_runs, run_algorithm
    from covert_hunt.threads import set_threads

    set_threads(args.threads)
    # the flags are shorthands of sampling options, validated by the same code as --plan-opt
    options = {k: v for k, v in (("sampler", args.sampler), ("sampling_steps", args.steps),
                                 ("replan_every", args.replan_every)) if v is not None}
    if args.plan_opt:
        from covert_hunt.learn.registry import parse_options

        options.update(parse_options(args.plan_opt, "--plan-opt", "--plan-opt covert_guidance=1000"))
    overrides = {"plan_options": options} if options else {}
    for run in args.run:
        if overrides and run_algorithm(run) not in ("amadp", "madiff"):
            raise ConfigError(f"--sampler/--steps/--replan-every/--plan-opt apply to diffusion planners only, not to "
                              f"'{run_algorithm(run)}'; drop them")
    if args.out and len(args.run) > 1:
        raise ConfigError(f"--out names one folder but {len(args.run)} runs are evaluated: drop --out (each run "
                          "writes into its own RUN/eval)")
    guard, options = _guard(args)
    results = evaluate_runs(args.run, args.episodes, args.seed, args.target, [args.out] if args.out else None,
                            guard=guard, guard_options=options, env_overrides=args.set, split=args.split,
                            partial=args.partial, **overrides)
    for run, (metrics, _) in zip(args.run, results, strict=True):
        _print_table(metrics, f"evaluate {run}{'' if guard == 'none' else ' + guard'} vs {args.target}, "
                              f"{args.episodes} {args.split} episodes")
        out = Path(args.out) if args.out else (Path(run) if Path(run).is_dir() else Path(run).parent) / \
            ("eval" if guard == "none" else "eval-guard")
        print(f"wrote {out}/metrics.json, rollout.npz, trajectory.png, kl_per_step.png")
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
    from covert_hunt.experiments.reproduce import make_plan, reproduce

    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    options = _guard_options(args)
    plan = make_plan(args.preset, args.seeds, args.algorithms, args.target, _algo_overrides(args.opt),
                     args.set, args.episodes, args.dataset_episodes, guard=args.guard, guard_options=options)
    results = reproduce(plan, args.out, workers=args.workers, address=args.ray_address,
                        retrain_evader=args.retrain_evader, progress=not args.quiet, publish=args.publish,
                        report_only=args.report_only, threads=args.threads)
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
                         args.episodes, args.seed)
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


def build_parser() -> argparse.ArgumentParser:
    from covert_hunt.learn.registry import ALGORITHMS
    from covert_hunt.policies import HUNTER_POLICIES, TARGET_POLICIES

    parser = _Parser(prog="covert-hunt", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("simulate", aliases=["demo"], help="simulate scripted hunters and write figures",
                       description=cmd_simulate.__doc__)
    p.add_argument("--hunters", default="covert", choices=sorted(HUNTER_POLICIES),
                   help="hunter controller: covert (covert-aware encirclement), greedy, random")
    p.add_argument("--target", default="ddpg", choices=sorted(TARGET_POLICIES),
                   help="target policy (default: the shipped DDPG evader)")
    p.add_argument("--episodes", type=_int_at_least(1), default=20, help="episodes, simulated as one batch")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="seed of the split's episode stream")
    p.add_argument("--split", default="test", choices=list(SPLITS),
                   help="episode stream: test (what a published table reports) or validation (what options "
                        "are chosen on); never a dataset's episodes")
    p.add_argument("--out", default="runs/simulate", help="output folder")
    p.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier simulation in --out")
    _add_guard_args(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_config_args(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("train-evader", help="train the target's DDPG escape policy",
                       description=cmd_train_evader.__doc__)
    p.add_argument("--steps", type=int, default=60_000, help="environment steps of training")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="seed")
    p.add_argument("--out", default="runs/evader", help="run folder (checkpoints; rerun to resume)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_config_args(p)
    p.set_defaults(func=cmd_train_evader)

    p = sub.add_parser("train", help="train an offline learner (amadp, madiff, omar, macql, bc)",
                       description=cmd_train.__doc__)
    p.add_argument("algorithm", choices=list(ALGORITHMS), help="offline learner")
    p.add_argument("--dataset", required=True, help="dataset FILE.h5 from `covert-hunt collect`")
    p.add_argument("--preset", default="paper", help="hyper-parameter preset: paper (Table I) or quick")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE",
                   help="override one hyper-parameter, e.g. --opt train_steps=5000 (repeatable)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, metrics.csv, tensorboard)")
    p.add_argument("--target", default="ddpg", choices=sorted(TARGET_POLICIES),
                   help="target policy of the periodic evaluations")
    p.add_argument("--threads", type=_int_at_least(1), default=2, help="threads for torch and the simulator")
    p.add_argument("--device", default="auto", help="auto (a GPU when one is present), cpu or cuda")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="evaluate a trained run (any learner)", description=cmd_evaluate.__doc__)
    p.add_argument("run", nargs="+", help="run folder (or its checkpoint.pt); several: played together")
    p.add_argument("--episodes", type=_int_at_least(1), default=50, help="episodes, simulated and planned as one batch")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="seed of the split's episode stream")
    p.add_argument("--split", default="test", choices=list(SPLITS),
                   help="episode stream: test (what a published table reports) or validation (what options "
                        "are chosen on); never a dataset's episodes")
    p.add_argument("--target", default="ddpg", choices=sorted(TARGET_POLICIES), help="target policy")
    p.add_argument("--sampler", choices=["ddpm", "ddim"], help="override the run's sampler")
    p.add_argument("--steps", type=int, help="DDIM steps")
    p.add_argument("--replan-every", type=int, help="decisions between replans")
    p.add_argument("--plan-opt", action="append", metavar="KEY=VALUE",
                   help="a planner's sampling option for this evaluation, named as in its config, e.g. "
                        "--plan-opt covert_guidance=1000 --plan-opt inverse_model=vehicle (repeatable)")
    p.add_argument("--out", help="output folder (default RUN/eval, RUN/eval-guard when guarded)")
    p.add_argument("--partial", action="store_true",
                   help="evaluate a run that has not finished training (its checkpoint as it is; recorded)")
    p.add_argument("--threads", type=_int_at_least(1), default=2, help="threads for torch and the simulator")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="change one key of the run's environment for this evaluation, e.g. --set "
                        "world.wall_block_distance=8 (repeatable; not what the hunters observe)")
    _add_guard_args(p)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("compare", help="paired comparison of evaluations of the same episodes (a guard's cost)",
                       description=cmd_compare.__doc__)
    p.add_argument("--base", nargs="+", required=True, metavar="DIR",
                   help="evaluation folders (metrics.json, rollout.npz), e.g. one per training seed")
    p.add_argument("--other", nargs="+", required=True, metavar="DIR",
                   help="as many folders, in the same order, that played the same episodes (same --seed, --episodes)")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("reproduce", help="reproduce the paper's experiments (resumable, parallel on Ray)",
                       description=cmd_reproduce.__doc__)
    p.add_argument("--preset", default="quick", choices=["paper", "demo", "quick"],
                   help="paper: Table I, 400-episode dataset, 50 final episodes; demo: ~5 min, captures; "
                        "quick: seconds, smoke test")
    p.add_argument("--seeds", type=_int_at_least(1), default=None,
                   help="training seeds per algorithm (default: the preset's; paper 5, others 3)")
    p.add_argument("--out", default="runs/reproduce", help="output folder (rerun to resume)")
    p.add_argument("--algorithms", nargs="+", metavar="ALGO[:KEY=VALUE,...]",
                   help=f"learners to train (default: the preset's, {', '.join(ALGORITHMS)}; paper adds "
                        "bc:top_fraction=0.8); a variant such as amadp:attention=off "
                        "is an ablation row of its own, amadp+guard the run evaluated inside the covert guard")
    p.add_argument("--workers", type=int, default=1,
                   help="parallel jobs; >1 starts a local Ray on 127.0.0.1 (1 torch thread per job)")
    p.add_argument("--ray-address", help="connect to an existing Ray cluster (e.g. 10.0.0.1:6379)")
    p.add_argument("--threads", type=_int_at_least(1),
                   help="torch threads per job (default: 2 in-process, 1 per Ray worker)")
    p.add_argument("--target", default="ddpg", choices=sorted(TARGET_POLICIES), help="target policy")
    p.add_argument("--retrain-evader", action="store_true", help="retrain the DDPG evader instead of the shipped one")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE",
                   help="override a learner hyper-parameter for every learner that has it (repeatable)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override an environment config key")
    p.add_argument("--episodes", type=_int_at_least(1), help="final evaluation episodes (default: the preset's)")
    p.add_argument("--dataset-episodes", type=_int_at_least(1), help="dataset episodes (default: the preset's)")
    p.add_argument("--guard",
                   help="none or covert: a +guard row beside every learner and reference (default: the preset's; "
                        "paper and demo: covert)")
    p.add_argument("--guard-opt", action="append", metavar="KEY=VALUE", help="guard option (docs/guard.md)")
    p.add_argument("--publish", metavar="DIR", help="also copy results.md and figures into DIR (e.g. docs)")
    p.add_argument("--report-only", action="store_true",
                   help="train nothing: report the finished jobs (others may still be running) and list the rest")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("evaluate-evader", help="escape rates of target policies vs hunter behaviours",
                       description=cmd_evaluate_evader.__doc__)
    p.add_argument("--hunters", nargs="+", default=["covert", "greedy", "noisy-covert", "noisy-greedy"],
                   choices=sorted(HUNTER_POLICIES), help="hunter behaviours")
    p.add_argument("--targets", nargs="+", default=["ddpg", "scripted"], choices=sorted(TARGET_POLICIES),
                   help="target policies")
    p.add_argument("--evader", help="DDPG weights (.npz); default: the shipped ones")
    p.add_argument("--episodes", type=_int_at_least(1), default=200, help="episodes per pair")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="seed (the same episodes for every pair)")
    p.add_argument("--out", help="write the table as JSON here")
    _add_config_args(p)
    p.set_defaults(func=cmd_evaluate_evader)

    from covert_hunt.data.collect import TIERS

    p = sub.add_parser("collect", help="collect an offline dataset tier (HDF5)",
                       description=cmd_collect.__doc__)
    p.add_argument("--tier", required=True, choices=list(TIERS),
                   help="expert (covert), medium (noisy/late covert), mixed, random")
    p.add_argument("--episodes", type=_int_at_least(1), default=200, help="episodes to collect")
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="seed; the same seed gives the same file")
    p.add_argument("--out", required=True, help="output FILE.h5 (written atomically)")
    p.add_argument("--target", default="ddpg", choices=sorted(TARGET_POLICIES),
                   help="target policy (default: the shipped DDPG evader)")
    p.add_argument("--batch-size", type=_int_at_least(1), default=256, help="episodes simulated at once")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_config_args(p)
    p.set_defaults(func=cmd_collect)

    p = sub.add_parser("dataset-info", help="print a dataset's card", description=cmd_dataset_info.__doc__)
    p.add_argument("file", help="dataset FILE.h5")
    p.set_defaults(func=cmd_dataset_info)

    p = sub.add_parser("config", help="list every config key with its default and meaning",
                       description=cmd_config.__doc__)
    p.add_argument("--yaml", action="store_true", help="print the resolved config as YAML")
    _add_config_args(p)
    p.set_defaults(func=cmd_config)
    return parser


#: what an interrupted command leaves behind to resume from (the others write only when done)
_KEPT_ON_INTERRUPT = {
    "train": "the last checkpoint is kept",
    "train-evader": "the last checkpoint is kept",
    "reproduce": "finished stages and the last checkpoint of each training job are kept",
}


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except _UsageError as exc:
        print(f"covert-hunt: error: {exc}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except KeyboardInterrupt:
        again = "covert-hunt " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
        kept = _KEPT_ON_INTERRUPT.get(args.command)
        print(f"covert-hunt: interrupted; {kept + f'; rerun `{again}` to resume' if kept else 'nothing was written'}",
              file=sys.stderr)
        return 130
    except (ConfigError, DatasetError) as exc:
        print(f"covert-hunt: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`covert-hunt config | head`): nothing to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit's flush is quiet too
        return 0
    except OSError as exc:
        print(f"covert-hunt: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

