"""Seed streams by purpose: which episodes a dataset, a training run's checks, a validation and a
test evaluation play, disjoint by construction.

Every episode start of :class:`~covert_hunt.world.HuntWorld` is seeded by one entropy word list,
made here and nowhere else::

    episode_entropy(purpose, seed, episode, reset) = (STREAM_WORD, PURPOSES[purpose],
                                                      seed mod 2^32, seed div 2^32, episode, reset)

Each element is below 2^32, so NumPy's ``SeedSequence`` sees exactly these six words: two starts
with different (purpose, seed, episode, reset) hash different word lists, and no purpose can ever
replay another's episode, whatever the seeds. ``collect`` numbers a dataset's episodes 0..N-1
across its behaviour policies; ``train-eval`` the training loop's periodic checks (seeded by their
step); ``validation`` what options are chosen on; ``test`` what a published table reports, once;
``env`` the interactive adapters (PettingZoo, Gymnasium) and anything else that names none.

Datasets written before this scheme (attribute ``seed_scheme`` absent, :data:`LEGACY_SCHEME`)
seeded batch b of behaviour policy p with ``seed*1000003 + p*1009 + b`` and episode i of it with
``(batch_seed, i, 0)``, the same three-word form the evaluations used: evaluation seed 0 replayed
the dataset's first expert batch. :func:`dataset_entropies` rebuilds either scheme's set so an
evaluation can be checked against a run's training data (:func:`check_disjoint`).
"""

from __future__ import annotations

import json

from covert_hunt.config import ConfigError

#: Written into every new dataset's attributes and every evaluation's metrics.
SEED_SCHEME = "streams-v1"
#: What a dataset without a ``seed_scheme`` attribute was seeded by.
LEGACY_SCHEME = "legacy-v0"
#: The purposes, each its own entropy word. Never renumber: the number is part of every episode.
PURPOSES = {"collect": 1, "train-eval": 2, "validation": 3, "test": 4, "env": 5}
#: The splits an evaluation may report on (``--split``).
SPLITS = ("validation", "test")
# 'CvHt': marks an entropy list as this scheme's, apart from any list a user passes by hand.
STREAM_WORD = 0x43764874
_WORD = 2**32
# batch size of the legacy collector (its batch seeds depend on it)
_LEGACY_BATCH = 256


def episode_entropy(purpose: str, seed: int, episode: int, reset: int = 0) -> tuple[int, ...]:
    """The entropy of start ``reset`` of episode ``episode`` in stream (``purpose``, ``seed``)."""
    if purpose not in PURPOSES:
        raise ConfigError(f"unknown seed stream '{purpose}'; choose one of {', '.join(PURPOSES)}")
    seed, episode, reset = int(seed), int(episode), int(reset)
    if not 0 <= seed < _WORD**2:
        raise ConfigError(f"seed must be in [0, 2^64), got {seed}")
    if not 0 <= episode < _WORD or not 0 <= reset < _WORD:
        raise ConfigError(f"episode index and reset count must be in [0, 2^32), got {episode} and {reset}")
    return (STREAM_WORD, PURPOSES[purpose], seed % _WORD, seed // _WORD, episode, reset)


def stream_entropies(purpose: str, seed: int, episodes: int, first: int = 0) -> set[tuple[int, ...]]:
    """The first starts of episodes ``first .. first+episodes-1`` of one stream."""
    return {episode_entropy(purpose, seed, first + b) for b in range(episodes)}


def legacy_dataset_entropies(seed: int, policy_episodes: list[int], batch_size: int = _LEGACY_BATCH) -> set:
    """Every episode start of a dataset collected before seed streams (see the module docstring)."""
    out = set()
    for p_idx, count in enumerate(policy_episodes):
        for b_idx, start in enumerate(range(0, count, batch_size)):
            batch_seed = seed * 1000003 + p_idx * 1009 + b_idx
            out |= {(batch_seed, i, 0) for i in range(min(batch_size, count - start))}
    return out


def legacy_evaluation_entropies(seed: int, episodes: int) -> set:
    """The starts an evaluation with ``--seed seed`` played before seed streams."""
    return {(int(seed), b, 0) for b in range(episodes)}


def dataset_seeding(attrs: dict) -> dict:
    """What decides a dataset's episode starts, from its attributes: scheme, seed, episodes per
    behaviour policy (in collection order)."""
    def field(key, default):  # HDF5 stores dicts and lists as JSON text
        value = attrs.get(key, default)
        return json.loads(value) if isinstance(value, str) else value

    counts, names = field("policy_episodes", {}), field("policies", None)
    return {"scheme": attrs.get("seed_scheme", LEGACY_SCHEME), "seed": int(attrs.get("seed", 0)),
            "policy_episodes": [int(counts[name]) for name in (names or counts)]}


def dataset_entropies(seeding: dict) -> set:
    """Every episode start of a dataset described by :func:`dataset_seeding`."""
    if seeding["scheme"] == LEGACY_SCHEME:
        return legacy_dataset_entropies(seeding["seed"], seeding["policy_episodes"])
    if seeding["scheme"] == SEED_SCHEME:
        return stream_entropies("collect", seeding["seed"], sum(seeding["policy_episodes"]))
    raise ConfigError(f"unknown dataset seed scheme '{seeding['scheme']}'; collect the dataset again "
                      "with this version")


def evaluation_entropies(split: str, seed: int, episodes: int) -> set:
    """The starts an evaluation of ``episodes`` episodes on ``split`` with ``seed`` plays."""
    if split not in SPLITS:
        raise ConfigError(f"unknown split '{split}'; choose one of {', '.join(SPLITS)}")
    return stream_entropies(split, seed, episodes)


def check_disjoint(seeding: dict | None, split: str, seed: int, episodes: int, what: str = "the run",
                   entropies: set | None = None) -> None:
    """Refuse, in one line, an evaluation that would replay episodes of the training data
    (``entropies``: the evaluation's starts, when they are not the split's stream)."""
    if seeding is None:
        return
    played = evaluation_entropies(split, seed, episodes) if entropies is None else entropies
    shared = dataset_entropies(seeding) & played
    if shared:
        raise ConfigError(f"{len(shared)} of these {episodes} {split} episodes are in the dataset {what} was "
                          f"trained on (seed scheme {seeding['scheme']}): collect the dataset again with this "
                          "version, or evaluate on other episodes")
