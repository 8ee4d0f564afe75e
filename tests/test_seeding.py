"""Seed streams by purpose: no dataset, training check, validation or test episode is another's."""

import json

import numpy as np
import pytest

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.world import HuntWorld, seeding

PURPOSES = ("collect", "train-eval", "validation", "test")


def _starts(purpose: str, seed: int, n: int) -> np.ndarray:
    """Everything an episode start draws, one row per episode: hunters, target, obstacles and the
    first channel draws."""
    w = HuntWorld(EnvConfig(), batch_size=n)
    w.reset(seed=seed, stream=purpose)
    parts = [w.vehicles[..., :2].reshape(n, -1), w.obstacles.reshape(n, -1),
             w._chi2[:, 0].reshape(n, -1), w._normals[:, 0].reshape(n, -1)]
    return np.round(np.concatenate(parts, axis=1), 9)


def test_a_thousand_starts_per_purpose_share_none():
    rows = {p: np.concatenate([_starts(p, seed, 250) for seed in range(4)]) for p in PURPOSES}
    seen = {}
    for purpose, starts in rows.items():
        assert len({r.tobytes() for r in starts}) == 1000, f"{purpose} repeats a start within itself"
        for r in starts:
            other = seen.setdefault(r.tobytes(), purpose)
            assert other == purpose, f"a {purpose} start is also a {other} start"


def test_entropy_words_are_distinct_per_purpose_and_bounded():
    words = {seeding.episode_entropy(p, 0, 0) for p in seeding.PURPOSES}
    assert len(words) == len(seeding.PURPOSES)
    assert all(0 <= x < 2**32 for w in words for x in w)
    with pytest.raises(ConfigError, match="unknown seed stream"):
        seeding.episode_entropy("train", 0, 0)
    with pytest.raises(ConfigError, match="seed must be"):
        seeding.episode_entropy("test", -1, 0)


def test_dataset_episodes_are_not_evaluation_episodes():
    """The leak of the legacy seeding: evaluation seed 0 replayed the dataset's first expert batch."""
    cfg = EnvConfig().override(["world.max_steps=3"])
    arrays, eps, attrs = collect(cfg, "mixed", 12, seed=0, target="stationary")
    assert attrs["seed_scheme"] == seeding.SEED_SCHEME
    data_starts = np.round(arrays["positions"][eps["starts"]].reshape(len(eps["starts"]), -1), 6)
    for split in seeding.SPLITS:
        w = HuntWorld(cfg, batch_size=50)
        w.reset(seed=0, stream=split)
        evaluated = np.round(w.vehicles[..., :2].reshape(50, -1), 6)  # hunters and target
        shared = {r.tobytes() for r in data_starts} & {r.tobytes() for r in evaluated}
        assert not shared, f"{len(shared)} {split} episodes replay dataset episodes"


def test_legacy_scheme_overlapped_and_is_refused():
    legacy = {"seed": 0, "policies": json.dumps(["covert", "greedy"]),
              "policy_episodes": json.dumps({"covert": 300, "greedy": 100})}
    seeding_ = seeding.dataset_seeding(legacy)
    assert seeding_["scheme"] == seeding.LEGACY_SCHEME
    overlap = seeding.dataset_entropies(seeding_) & seeding.legacy_evaluation_entropies(0, 50)
    assert len(overlap) == 50  # the old evaluation's 50 episodes were the dataset's first 50
    # streams never meet a legacy dataset, nor a new one
    seeding.check_disjoint(seeding_, "test", 0, 200)
    new = {**seeding_, "scheme": seeding.SEED_SCHEME}
    for split in seeding.SPLITS:
        seeding.check_disjoint(new, split, 0, 400)
    forged = {"scheme": seeding.SEED_SCHEME, "seed": 0, "policy_episodes": [10]}
    with pytest.raises(ConfigError, match="in the dataset"):
        # a hand-made overlap: the check compares starts, whatever produced them
        seeding.check_disjoint(forged, "test", 0, 5, entropies=seeding.stream_entropies("collect", 0, 5))


def test_batches_of_a_stream_are_one_stream():
    """Episode b of a stream is the same start whether played in one batch or from first_episode."""
    whole = _starts("test", 3, 6)
    w = HuntWorld(EnvConfig(), batch_size=2)
    w.reset(seed=3, stream="test", first_episode=4)
    assert np.allclose(w.vehicles[..., :2].reshape(2, -1), whole[4:, : w.N * 2])


def test_metrics_record_the_split_and_stream(tmp_path):
    from covert_hunt import cli

    out = tmp_path / "sim"
    assert cli.main(["simulate", "--episodes", "2", "--split", "validation", "--seed", "4", "--out", str(out),
                     "--no-gif", "--quiet", "--set", "world.max_steps=5"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["split"] == "validation" and metrics["seed"] == 4
    assert metrics["stream"] == "validation/4/0-1" and metrics["seed_scheme"] == seeding.SEED_SCHEME
    assert cli.main(["simulate", "--split", "train", "--out", str(tmp_path / "x")]) == 2
