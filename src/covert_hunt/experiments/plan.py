"""What a reproduction is made of, as types: the resolved experiment (:class:`Plan`) and its units
of work (:class:`DatasetJob`, :class:`TrainJob`, :class:`GuardJob`, :class:`ReferenceJob`).

Every job is a plain dataclass of JSON-able fields and rows, so it pickles to a Ray worker on any node,
and carries ``key``: the part of it that decides its result. A stage folder is named by the hash
of its key (:func:`~covert_hunt.experiments.stages.stage_dir`); where a job runs, how many threads
it has and whether it shows progress are not in it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import cached_property

from covert_hunt.config import EnvConfig
from covert_hunt.rows import Row


@dataclass(frozen=True)
class DatasetSpec:
    """The offline dataset of docs/datasets.md: a behaviour tier, its size and its seed."""

    tier: str
    episodes: int
    seed: int


@dataclass(frozen=True)
class EvaderSpec:
    """How ``reproduce --retrain-evader`` trains the target's DDPG evader."""

    steps: int
    seed: int


@dataclass(frozen=True)
class Plan:
    """The resolved experiment: everything that decides its results (written as ``plan.json``)."""

    preset: str
    seeds: int
    algorithms: tuple[Row, ...]
    """learners (and their variants, ``amadp:attention=off``) trained, ``+guard`` rows included"""
    references: tuple[Row, ...]
    """scripted hunter controllers scored beside them"""
    target: str
    env: tuple[str, ...]
    """``section.key=value`` overrides of the environment"""
    dataset: DatasetSpec
    algo_preset: str
    algo_overrides: dict = field(default_factory=dict)
    episodes: int = 50
    """final evaluation episodes"""
    evader: EvaderSpec = EvaderSpec(100_000, 0)
    guard: str = "none"
    guard_options: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    """harder evaluation settings: name -> ``section.key=value`` overrides of the test episodes'
    environment (not of what the hunters were trained on), each a second evaluation of every
    unguarded row"""
    row_seeds: dict = field(default_factory=dict)
    """trained row (as text) -> its number of training seeds where it is not :attr:`seeds` (the
    paper preset's ablations: 3)"""

    def seeds_of(self, trained: Row) -> int:
        """Training seeds of a trained row (seeds 0 .. n-1)."""
        return int(self.row_seeds.get(str(trained), self.seeds))

    @cached_property
    def env_config(self) -> EnvConfig:
        """The environment's config, parsed once from :attr:`env`."""
        return EnvConfig().override(list(self.env))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["algorithms"], d["references"] = [str(r) for r in self.algorithms], [str(r) for r in self.references]
        d["env"] = list(self.env)
        return d


@dataclass
class DatasetJob:
    """Collect the plan's dataset into ``dir``."""

    key: dict
    """tier, episodes, seed, the environment (a dict) and the target's identity"""
    dir: str
    name: str = "dataset"

    @property
    def env(self) -> EnvConfig:
        return EnvConfig.from_dict(self.key["env"])


@dataclass
class GuardJob:
    """Evaluate a finished training stage's run again: inside the covert guard (a ``+guard`` row)
    and/or with other sampling options (an ``@`` row, ``plan_options``; ``guard`` ``none``)."""

    key: dict
    name: str
    dir: str
    row: Row
    seed: int
    train_dir: str
    episodes: int
    target: str
    guard_options: dict
    eval_seed: int = 0
    threads: int = 1
    guard: str = "covert"
    plan_options: dict | None = None
    setting: str | None = None
    """the harder evaluation setting this job scores (None: the plan's own environment)"""
    env_overrides: list | None = None


@dataclass
class TrainJob:
    """Train one learner with one seed (resuming its checkpoint), then evaluate the final policy."""

    key: dict
    """what decides the result: the algorithm, its preset, overrides and resolved config, the seed,
    the dataset's hash, the target's identity and the evaluation"""
    name: str
    dir: str
    row: Row
    """the trained row (``amadp:attention=off``: no guard, no sampling options)"""
    preset: str
    overrides: dict
    seed: int
    dataset: str
    """the dataset file's path"""
    target: str
    episodes: int
    eval_seed: int = 0
    threads: int = 1
    stop_after: int | None = None
    """train only this far and stop, as a kill would (tests of resumption)"""
    progress: bool = False
    progress_file: str | None = None
    """where the training loop records its step (the runner reports it from Ray workers)"""
    guard: GuardJob | None = None
    """its ``+guard`` row, evaluated by the same worker right after it"""
    variants: list[GuardJob] | None = None
    """its ``@`` rows (other sampling options, guarded or not), evaluated once it has finished"""


@dataclass
class ReferenceJob:
    """Score a scripted hunter controller with the learners' evaluator."""

    key: dict
    name: str
    dir: str
    row: Row
    """the scripted controller (``covert``, ``covert+guard``)"""
    episodes: int
    target: str
    guard_options: dict = field(default_factory=dict)
    eval_seed: int = 0
    setting: str | None = None
    env_overrides: list | None = None

    @property
    def env(self) -> EnvConfig:
        return EnvConfig.from_dict(self.key["env"]).override(list(self.env_overrides or []))
