"""The ``covert-hunt`` command line.

Every sub-command takes ``--config FILE.yaml`` and repeatable ``--set section.key=value``
overrides; a bad key, type or value ends with one line on stderr naming it and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from covert_hunt.config import ConfigError, EnvConfig, describe


def _load_config(args) -> EnvConfig:
    cfg = EnvConfig.from_yaml(args.config) if args.config else EnvConfig()
    return cfg.override(args.set or [])


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="YAML file of config sections (see `covert-hunt config`)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override one config key, e.g. --set world.num_hunters=4 (repeatable)")


def cmd_config(args) -> int:
    """Print every config key with its default and meaning."""
    cfg = _load_config(args)
    if args.yaml:
        import yaml
        print(yaml.safe_dump(cfg.to_dict(), sort_keys=False), end="")
        return 0
    values = {f"{s}.{k}": v for s, sec in cfg.to_dict().items() for k, v in sec.items()}
    for key, _, doc in describe():
        print(f"{key:42s} {values[key]!s:>10}  {doc}")
    return 0


def cmd_simulate(args) -> int:
    """Run scripted hunters against a target policy; print metrics, write figures."""
    from tqdm import tqdm

    from covert_hunt.evaluation.rollout import rollout, summarise
    from covert_hunt.policies import make_hunter_policy, make_target_policy
    from covert_hunt.provenance import write_run_files
    from covert_hunt.viz import plots

    cfg = _load_config(args)
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    hunters = make_hunter_policy(args.hunters, cfg)
    target = make_target_policy(args.target, cfg)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with tqdm(total=args.episodes, desc=f"simulate {args.hunters} vs {args.target}", unit="ep",
              disable=args.quiet) as bar:
        ro = rollout(cfg, hunters, target, args.episodes, args.seed,
                     progress=lambda done: bar.update(done - bar.n))
    wall = time.perf_counter() - start
    metrics = summarise(ro)
    metrics["wall_time_s"] = wall
    _print_table(metrics, f"{args.hunters} hunters vs {args.target} target, seed {args.seed}")

    shown = int(ro.captured.argmax()) if ro.captured.any() else 0
    T = int(ro.lengths[shown])
    w = cfg.world
    plots.trajectory_figure(ro.positions[:T + 1, shown], ro.obstacles[shown], ro.kl[:T, shown],
                            ro.kl_bound, w.arena_size, w.attack_radius, bool(ro.captured[shown]),
                            out / "trajectory.png",
                            title=f"episode {shown}: {'captured' if ro.captured[shown] else 'escaped'} "
                                  f"after {T} decisions ({args.hunters})")
    plots.kl_figure(ro.kl, ro.active, ro.kl_bound, w.decision_period, out / "kl_per_step.png",
                    title=f"Per-step D over {args.episodes} episodes ({args.hunters})")
    if not args.no_gif:
        plots.animate(ro.positions[:T + 1, shown], ro.obstacles[shown], ro.kl[:T, shown], ro.kl_bound,
                      w.arena_size, w.attack_radius, out / "hunt.gif")
    write_run_files(out, cfg, vars(args), metrics)
    print(f"wrote {out}/trajectory.png, kl_per_step.png{'' if args.no_gif else ', hunt.gif'}, "
          "metrics.json, config.yaml, provenance.json")
    return 0


def _print_table(metrics: dict, title: str) -> None:
    rows = [("episodes", "episodes", "{:.0f}"), ("success rate", "success_rate", "{:.1%}"),
            ("steps to capture (mean)", "steps_to_capture_mean", "{:.1f}"),
            ("covert-violation rate (all steps)", "violation_rate", "{:.1%}"),
            ("violation rate after first covert step", "violation_rate_after_first_covert", "{:.1%}"),
            ("first covert step (median)", "first_covert_step_median", "{:.0f}"),
            ("detection rate (per step)", "detection_rate", "{:.1%}"),
            ("hunter collisions per episode", "collisions_per_episode", "{:.2f}"),
            ("wall time [s]", "wall_time_s", "{:.1f}")]
    print(title)
    print("-" * 56)
    for label, key, fmt in rows:
        print(f"{label:42s} {fmt.format(metrics[key]):>12}")
    print("-" * 56)


def build_parser() -> argparse.ArgumentParser:
    from covert_hunt.policies import HUNTER_POLICIES, TARGET_POLICIES

    parser = argparse.ArgumentParser(prog="covert-hunt", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("simulate", aliases=["demo"], help="simulate scripted hunters and write figures",
                       description=cmd_simulate.__doc__)
    p.add_argument("--hunters", default="covert", choices=sorted(HUNTER_POLICIES),
                   help="hunter controller: covert (covert-aware encirclement), greedy, random")
    p.add_argument("--target", default="scripted", choices=sorted(TARGET_POLICIES),
                   help="target policy (default: the scripted evader)")
    p.add_argument("--episodes", type=int, default=20, help="episodes, simulated as one batch")
    p.add_argument("--seed", type=int, default=0, help="base seed; episode b uses (seed, b)")
    p.add_argument("--out", default="runs/simulate", help="output folder")
    p.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_config_args(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("config", help="list every config key with its default and meaning",
                       description=cmd_config.__doc__)
    p.add_argument("--yaml", action="store_true", help="print the resolved config as YAML")
    _add_config_args(p)
    p.set_defaults(func=cmd_config)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"covert-hunt: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"covert-hunt: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

