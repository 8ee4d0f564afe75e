"""A row of a results table: which policy, trained how, executed how, guarded or not.

Users type a row as text, and tables, stage keys and folder names show that same text::

    LEARNER[+guard][:key=value,...][@key=value,...]

``LEARNER`` is an offline learner (``amadp``) or a scripted controller (``covert``); ``+guard``
evaluates it inside the covert guard; the ``:`` options are training hyper-parameters (a variant
such as the ablation ``amadp:attention=off`` is a training run of its own), or the reward it learns
from (``macql:reward.capture=14600``, a ``reward`` key of the world's config); the ``@`` options are
a diffusion planner's sampling options (the same trained run executed otherwise, e.g. the paper's
execution ``amadp@inverse_model=learned,covert_guidance=0``). :meth:`Row.parse` reads the text
once, at the command line; everything after it carries the :class:`Row`.

Which learners exist and which options they take is the learner registry's to check
(:func:`covert_hunt.learn.registry.check_row`): this module knows only the grammar.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from covert_hunt.config import ConfigError

GUARD_SUFFIX = "+guard"
SAMPLING_MARK = "@"
REWARD_PREFIX = "reward."
"""a training option that names a key of the reward section (``amadp:reward.capture=14600``):
the dataset is relabelled under that reward (:mod:`covert_hunt.data.relabel`), not recollected"""
Options = tuple[tuple[str, str], ...]


def parse_options(items, where: str, example: str) -> dict[str, str]:
    """``["key=value", ...]`` to ``{key: value}`` (strings: the learner's or the guard's config
    types them); a malformed item is a one-line error naming ``where`` it came from and an ``example``."""
    options = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"{where} '{item}' must look like key=value, e.g. {example}")
        key, value = item.split("=", 1)
        options[key.strip()] = value.strip()
    return options


def _options_text(mark: str, options: Options) -> str:
    return mark + ",".join(f"{k}={v}" for k, v in options) if options else ""


@dataclass(frozen=True)
class Row:
    """One row, typed; ``str(row)`` is its text form (what users type)."""

    learner: str
    """an offline learner (``amadp``) or a scripted controller (``covert``)"""
    training: Options = ()
    """training hyper-parameter overrides, as typed (the learner's config types them)"""
    sampling: Options = ()
    """a planner's sampling options for this evaluation, as typed"""
    guarded: bool = False
    """evaluated inside the covert guard"""

    @classmethod
    def parse(cls, text: str | Row) -> Row:
        """Read ``amadp+guard:attention=off@inverse_model=vehicle`` (a :class:`Row` is returned as is)."""
        if isinstance(text, Row):
            return text
        if not isinstance(text, str) or not text.strip():
            raise ConfigError(f"a row must be a name such as amadp or amadp+guard:attention=off, got {text!r}")
        head, mark, sampling = text.strip().partition(SAMPLING_MARK)
        name, _, training = head.partition(":")
        guarded = name.endswith(GUARD_SUFFIX)
        learner = name.removesuffix(GUARD_SUFFIX)
        if not learner or GUARD_SUFFIX in learner:
            raise ConfigError(f"row '{text}': expected LEARNER[+guard][:key=value,...][@key=value,...], "
                              "e.g. amadp+guard:attention=off")
        where = f"variant '{text}':"
        train = parse_options(filter(None, training.split(",")), where, "amadp:attention=off")
        plan = parse_options(filter(None, sampling.split(",")), where, "amadp@inverse_model=vehicle")
        if mark and not plan:
            raise ConfigError(f"variant '{text}': no sampling option after '@', e.g. amadp@inverse_model=vehicle")
        return cls(learner, tuple(train.items()), tuple(plan.items()), guarded)

    def __str__(self) -> str:
        guard = GUARD_SUFFIX if self.guarded else ""
        return self.learner + guard + _options_text(":", self.training) + _options_text(SAMPLING_MARK, self.sampling)

    @property
    def training_options(self) -> dict[str, str]:
        """The learner's own hyper-parameters among the training options (no ``reward.`` key)."""
        return {k: v for k, v in self.training if not k.startswith(REWARD_PREFIX)}

    @property
    def reward_overrides(self) -> tuple[str, ...]:
        """The ``reward.KEY=VALUE`` training options, as ``--set`` items of the training data's reward."""
        return tuple(f"{k}={v}" for k, v in self.training if k.startswith(REWARD_PREFIX))

    @property
    def sampling_options(self) -> dict[str, str]:
        return dict(self.sampling)

    @property
    def trained(self) -> Row:
        """The training run this row evaluates: ``amadp+guard:attention=off@...`` -> ``amadp:attention=off``."""
        return Row(self.learner, self.training)

    @property
    def unguarded(self) -> Row:
        return replace(self, guarded=False)

    def with_guard(self) -> Row:
        """The same row inside the covert guard."""
        return replace(self, guarded=True)

    @property
    def family(self) -> str:
        """The row without its training options (``amadp+guard@...`` for ``amadp+guard:attention=off@...``):
        how a preset's ``guard_rows`` names the rows that get a ``+guard`` twin."""
        return str(Row(self.learner, (), self.sampling, self.guarded))

    @property
    def slug(self) -> str:
        """The row as a folder name: ``amadp:attention=off`` -> ``amadp-attention-off``."""
        return str(self).replace(":", "-").replace("=", "-").replace(",", "-").replace(SAMPLING_MARK, "-at-")


def rows(texts) -> tuple[Row, ...]:
    """Each of ``texts`` parsed (rows as they are), duplicates dropped, order kept."""
    return tuple(dict.fromkeys(Row.parse(t) for t in texts))
