"""The published ledger: a table's stages with their per-episode outcomes, beside the table, from
which a fresh run folder rebuilds the same table, runs only what the ledger lacks, and checks a
rerun stage against its entry."""

import json
import shutil
from pathlib import Path

import pytest

from covert_hunt.config import ConfigError
from covert_hunt.experiments import ledger
from covert_hunt.experiments.presets import make_plan
from covert_hunt.experiments.reproduce import reproduce
from covert_hunt.experiments.status import plan_status

TINY_MLP = {"train_steps": 6, "eval_every": 3, "eval_episodes": 2, "checkpoint_every": 2}


def plan(seeds=1, guard="none"):
    return make_plan("quick", seeds=seeds, algorithms=("bc",), algo_overrides=TINY_MLP,
                     env_overrides=["world.max_steps=20"], episodes=3, dataset_episodes=4, guard=guard)


def evidence(results) -> str:
    return json.dumps([{k: v for k, v in row.items()} for row in results["evidence"]], sort_keys=True)


def trained_stages(out: Path) -> list[str]:
    return sorted(p.name for p in (out / "stages").glob("train-*"))


@pytest.fixture(scope="module")
def published(tmp_path_factory):
    """A guarded two-seed reproduction published into docs/ (its ledger beside results.md)."""
    root = tmp_path_factory.mktemp("published")
    results = reproduce(plan(seeds=2, guard="covert"), root / "run", progress=False, publish=root / "docs")
    return root, results


def test_publishing_writes_one_entry_per_reported_stage(published):
    root, results = published
    folder = root / "docs" / "ledger"
    stages = sorted(p.name for p in folder.glob("*.json") if p.name != ledger.DATASET)
    # bc, bc+guard and bc under the current for two seeds, and the scripted references
    assert len([s for s in stages if s.startswith(("train-", "guard-", "setting-"))]) == 6
    assert any(s.startswith("reference-covert") for s in stages)
    assert len(list(folder.glob("episodes-*.npz"))) == 1  # one episode set: every row plays the same
    entries = ledger.read(root / "docs")
    assert sorted(f"{name}.json" for name in entries) == stages
    train = next(e for name, e in entries.items() if name.startswith("train-bc-s1"))
    assert train["algorithm"] == "bc" and train["seed"] == 1 and len(train["outcomes"].captured) == 3
    assert "eval_dir" not in json.loads((folder / f"{train['stage']}.json").read_text())["record"]


def test_a_fresh_folder_rebuilds_the_published_table_without_training(published, tmp_path):
    root, results = published
    again = reproduce(plan(seeds=2, guard="covert"), tmp_path / "run", progress=False, continue_from=root / "docs")
    assert evidence(again) == evidence(results)
    assert trained_stages(tmp_path / "run") == []  # nothing trained, no dataset collected
    assert not list((tmp_path / "run" / "stages").glob("dataset-*"))
    assert again["session"]["ledger"]["used"] == len(ledger.read(root / "docs"))
    assert "from the published ledger" in (tmp_path / "run" / "results.md").read_text()
    report = reproduce(plan(seeds=2, guard="covert"), tmp_path / "report", progress=False, report_only=True,
                       continue_from=root / "docs")  # the table from the ledger alone, into no folder yet
    assert evidence(report) == evidence(results) and report["session"]["missing"] == []


def test_only_what_the_ledger_lacks_runs_and_a_rerun_is_checked_against_it(published, tmp_path):
    root, results = published
    docs = tmp_path / "docs"
    shutil.copytree(root / "docs", docs)
    (dropped,) = [p for p in (docs / "ledger").glob("guard-bc-s1-*.json")]
    dropped.unlink()  # the +guard row of seed 1: its run is trained again, and its entry checked
    again = reproduce(plan(seeds=2, guard="covert"), tmp_path / "run", progress=False, continue_from=docs,
                      publish=docs)
    assert [name.split("-")[1:3] for name in trained_stages(tmp_path / "run")] == [["bc", "s1"]]
    assert evidence(again) == evidence(results)
    record = again["session"]["ledger"]
    assert record["checked"] == 1 and record["differ"] == []  # seed 1's training, rerun, as published
    assert dropped.exists()  # republished: the ledger holds the table's every stage again


def test_status_counts_published_stages_as_done(published, tmp_path):
    root, _ = published
    status = plan_status(plan(seeds=2, guard="covert"), tmp_path, continue_from=root / "docs")
    assert status["total"]["done"] == status["total"]["stages"] == 6  # bc, bc+guard, bc [current]
    assert plan_status(plan(seeds=2, guard="covert"), tmp_path)["total"]["done"] == 0


def test_a_bad_ledger_is_refused_in_one_line(published, tmp_path):
    root, _ = published
    with pytest.raises(ConfigError, match="no ledger at"):
        reproduce(plan(), tmp_path / "run", progress=False, continue_from=tmp_path / "nowhere")
    docs = tmp_path / "docs"
    shutil.copytree(root / "docs", docs)
    entry = next((docs / "ledger").glob("train-*.json"))
    data = json.loads(entry.read_text())
    entry.write_text(json.dumps({**data, "ledger_version": 99}))
    with pytest.raises(ConfigError, match="ledger version 99") as info:
        ledger.read(docs)
    assert "\n" not in str(info.value)
    entry.write_text("{not json")
    with pytest.raises(ConfigError, match="cannot read the ledger entry"):
        ledger.read(docs)


def test_a_moved_run_folder_publishes_the_same_ledger(published, tmp_path):
    """Its done-records name the old evaluation folders; the ledger is read from where they are now."""
    root, results = published
    moved = tmp_path / "moved"
    shutil.copytree(root / "run", moved)
    (root / "run").rename(root / "away")  # where the records point is gone
    try:
        again = reproduce(plan(seeds=2, guard="covert"), moved, progress=False, report_only=True,
                          publish=tmp_path / "docs")
    finally:
        (root / "away").rename(root / "run")
    assert sorted(ledger.read(tmp_path / "docs")) == sorted(ledger.read(root / "docs"))
    assert evidence(again) == evidence(results)
