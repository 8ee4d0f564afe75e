"""A rollout cut off mid-way resumes from its snapshot and ends as the uninterrupted one."""

import json

import numpy as np
import pytest

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.evaluation import snapshot as snap
from covert_hunt.evaluation.rollout import rollout_many
from covert_hunt.policies import make_hunter_policy, make_target_policy
from covert_hunt.policies.guard import guarded

FIELDS = ("positions", "kl", "covert_ok", "detected", "collisions", "rewards", "active", "captured", "lengths",
          "obstacles", "guard_tier")


class Cut(Exception):
    """The end of a process, as the rollout sees it."""


def _cut_after(decisions: int):
    calls = []

    def progress(_done):
        calls.append(1)
        if len(calls) == decisions:
            raise Cut
    return progress


@pytest.fixture
def cfg():
    return EnvConfig().override(["world.max_steps=40"])


def _hunters(cfg):
    return [guarded(make_hunter_policy("covert", cfg), "covert"), make_hunter_policy("noisy-covert", cfg)]


def test_a_cut_rollout_resumes_to_the_same_end(cfg, tmp_path):
    whole_hunters = _hunters(cfg)
    whole = rollout_many(cfg, whole_hunters, make_target_policy("ddpg", cfg), 3, seed=1, split="validation")
    path = tmp_path / "rollout.snapshot"
    with pytest.raises(Cut):
        rollout_many(cfg, _hunters(cfg), make_target_policy("ddpg", cfg), 3, seed=1, split="validation",
                     progress=_cut_after(17), snapshot=path, snapshot_every_s=0)
    assert path.is_file()
    assert json.loads(snap.progress_path(path).read_text()) == {"decision": 16, "ended": 0, "episodes": 6}
    resumed_hunters = _hunters(cfg)  # a new process: fresh policies, their state from the snapshot
    resumed = rollout_many(cfg, resumed_hunters, make_target_policy("ddpg", cfg), 3, seed=1, split="validation",
                           snapshot=path, snapshot_every_s=0)
    assert not path.exists() and not snap.progress_path(path).exists()  # removed once the rollout ended
    for a, b in zip(whole, resumed, strict=True):
        assert b.resumed_at == 16 and a.resumed_at == 0  # the 17th decision, cut before its snapshot, replayed
        for key in FIELDS:
            np.testing.assert_array_equal(getattr(b, key), getattr(a, key), err_msg=key)
    assert resumed_hunters[0].stats == whole_hunters[0].stats  # the guard's counters, whole sessions


def test_a_snapshot_of_another_evaluation_is_refused(cfg, tmp_path):
    path = tmp_path / "rollout.snapshot"
    with pytest.raises(Cut):
        rollout_many(cfg, _hunters(cfg), make_target_policy("ddpg", cfg), 3, seed=1, split="validation",
                     progress=_cut_after(3), snapshot=path, snapshot_every_s=0)
    with pytest.raises(ConfigError, match="another evaluation's.*delete it"):
        rollout_many(cfg, _hunters(cfg), make_target_policy("ddpg", cfg), 4, seed=1, split="validation",
                     snapshot=path)
    assert path.is_file()  # refused, not overwritten


def test_an_unreadable_snapshot_is_refused(cfg, tmp_path):
    path = tmp_path / "rollout.snapshot"
    path.write_bytes(b"not a pickle")
    with pytest.raises(ConfigError, match="cannot be read.*delete it"):
        rollout_many(cfg, _hunters(cfg), make_target_policy("ddpg", cfg), 3, seed=1, split="validation",
                     snapshot=path)


def test_the_fingerprint_names_what_decides_the_episodes(cfg):
    hunters, target = _hunters(cfg), make_target_policy("ddpg", cfg)
    base = snap.fingerprint(cfg, hunters, target, 3, 1, "validation")
    assert base == snap.fingerprint(cfg, _hunters(cfg), target, 3, 1, "validation")
    assert base != snap.fingerprint(cfg, hunters, target, 3, 1, "test")
    assert base != snap.fingerprint(cfg, hunters[:1], target, 3, 1, "validation")
    assert base != snap.fingerprint(EnvConfig(), hunters, target, 3, 1, "validation")
    # two trained runs of one learner share its name: the caller's key tells them apart
    assert snap.fingerprint(cfg, hunters, target, 3, 1, "validation", {"runs": ["a"]}) != \
        snap.fingerprint(cfg, hunters, target, 3, 1, "validation", {"runs": ["b"]})
