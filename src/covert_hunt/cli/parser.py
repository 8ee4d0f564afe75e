"""The flags of every ``covert-hunt`` sub-command (one-line errors, not argparse's usage block)."""

from __future__ import annotations

import argparse

from covert_hunt.cli.commands import (
    cmd_collect,
    cmd_compare,
    cmd_config,
    cmd_dataset_info,
    cmd_evaluate,
    cmd_evaluate_evader,
    cmd_reproduce,
    cmd_simulate,
    cmd_train,
    cmd_train_evader,
)
from covert_hunt.policies.ddpg_evader import RESIDUAL_BASES
from covert_hunt.world.seeding import SPLITS


class UsageError(Exception):
    """A bad command line, reported in one line (not argparse's usage block)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{self.prog}: {message} (see `{self.prog} --help`)")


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


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="YAML file of config sections (see `covert-hunt config`)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override one config key, e.g. --set world.num_hunters=4 (repeatable)")


def _add_guard_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--guard", default="none",
                   help="none or covert: wrap the hunters in the covert guard (docs/guard.md)")
    p.add_argument("--guard-opt", action="append", metavar="KEY=VALUE",
                   help="guard option, e.g. --guard-opt margin=0.3 (repeatable; see docs/guard.md)")


def build_parser() -> argparse.ArgumentParser:
    from covert_hunt.learn.registry import ALGORITHMS
    from covert_hunt.policies import HUNTER_POLICIES, TARGET_POLICIES

    parser = _Parser(prog="covert-hunt", description="The covert-hunt command line.")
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
    p.add_argument("--residual", default="scripted", choices=[*RESIDUAL_BASES, "none"],
                   help="learn a residual on this target policy (none: the action from scratch)")
    p.add_argument("--residual-scale", type=float, default=1.0,
                   help="the residual's velocity is up to this fraction of the target's top speed, in (0, 1]")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_config_args(p)
    p.set_defaults(func=cmd_train_evader)

    p = sub.add_parser("train", help=f"train an offline learner ({', '.join(ALGORITHMS)})",
                       description=cmd_train.__doc__)
    p.add_argument("algorithm", choices=list(ALGORITHMS), help="offline learner")
    p.add_argument("--dataset", required=True, help="dataset FILE.h5 from `covert-hunt collect`")
    p.add_argument("--preset", default="paper", help="hyper-parameter preset: paper (Table I) or quick")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE",
                   help="override one hyper-parameter, e.g. --opt train_steps=5000 (repeatable)")
    p.add_argument("--set", action="append", metavar="reward.KEY=VALUE",
                   help="learn from another reward than the dataset's, its rewards recomputed from the stored "
                        "episodes, e.g. --set reward.capture=14600 (reward keys only; repeatable)")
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
    p.add_argument("--resumable", action="store_true",
                   help="keep a snapshot of the rollout in the (first) output folder every two minutes, and "
                        "continue from it when the same command runs again")
    p.add_argument("--threads", type=_int_at_least(1), default=2, help="threads for torch and the simulator")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="change one key of the run's environment for this evaluation, e.g. --set "
                        "world.wall_block_distance=8 or sensing.target_noise=10 (repeatable; not the "
                        "observation's size)")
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
    p.add_argument("--preset", default="quick", choices=["paper", "alert-gated", "demo", "quick"],
                   help="paper: Table I, 400-episode dataset, 5 seeds x 200 test episodes; alert-gated: the "
                        "same learners where being heard costs the hunt (configs/alert_gated.yaml), 3 seeds; "
                        "demo: ~8 min, captures; quick: seconds, smoke test")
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
    p.add_argument("--target", choices=sorted(TARGET_POLICIES),
                   help="target policy (default: the preset's; alert-gated: gap-seeker, the others: ddpg)")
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
    p.add_argument("--continue-from", metavar="DIR",
                   help="take every stage that DIR/ledger/ holds (a published table's per-episode record, e.g. "
                        "docs) from it and run only the rest; a stage rerun beside its entry is checked against it")
    p.add_argument("--status", action="store_true",
                   help="run and write nothing: print each row's stages done, the job time spent and the job time "
                        "left, estimated from the finished stages")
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
    p.add_argument("--split", default="test", choices=list(SPLITS),
                   help="episode stream: test (reports) or validation (choosing an evader)")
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
