"""The capture reward (``reward.capture``): paid by the world on the capturing step, recomputed
from a stored dataset without collecting again, carried by rows and the train command."""

import dataclasses

import numpy as np
import pytest

from covert_hunt.cli import main
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.data.relabel import recompute_rewards, reward_overrides, with_reward
from covert_hunt.data.schema import Dataset, write_dataset
from covert_hunt.experiments.presets import CAPTURE_REWARD, make_plan
from covert_hunt.learn.registry import check_row
from covert_hunt.rows import Row

# a slow target that may start close and a wide capture radius: some episodes capture in 40 decisions
SHORT = ["world.max_steps=40", "world.target_max_speed=0.01", "world.target_min_start_distance=0",
         "world.attack_radius=400", "world.wall_block_distance=400"]


@pytest.fixture(scope="module")
def paper_and_paid():
    """The same episodes collected under the paper's reward and with a capture reward of 5000."""
    base = EnvConfig().override(SHORT)
    paid = base.override(["reward.capture=5000"])
    out = []
    for cfg in (base, paid):
        arrays, episodes, attrs = collect(cfg, "mixed", 8, seed=0, target="scripted")
        out.append(Dataset(arrays, episodes, attrs))
    return out


def test_the_world_pays_the_capture_reward_on_the_capturing_step_only(paper_and_paid):
    paper, paid = paper_and_paid
    captured = paper["captured"]
    assert captured.any() and np.array_equal(captured, paid["captured"])  # the reward changes no episode
    diff = paid["rewards"] - paper["rewards"]
    np.testing.assert_allclose(diff[captured], 5000.0, atol=1e-2)
    assert np.all(diff[~captured] == 0.0)


def test_rewards_recompute_exactly_from_what_a_dataset_stores(paper_and_paid):
    paper, paid = paper_and_paid
    assert np.array_equal(recompute_rewards(paper, paper.config), paper["rewards"])
    relabelled = with_reward(paper, paid.config)
    assert np.array_equal(relabelled["rewards"], paid["rewards"])
    assert np.array_equal(relabelled.episodes["returns"], paid.episodes["returns"])
    assert relabelled.config.reward.capture == 5000.0 and paper.config.reward.capture == 0.0
    assert with_reward(paper, paper.config) is paper
    # any reward key, not only the capture: eq. 16's weight
    other = with_reward(paper, paper.config.override(["reward.zeta=0"]))
    assert np.all(other["rewards"] <= paper["rewards"] + 1e-3)


def test_only_the_reward_can_change_without_collecting_again(paper_and_paid):
    paper, _ = paper_and_paid
    with pytest.raises(ConfigError, match=r"only the reward.*\['covert'\]"):
        with_reward(paper, paper.config.override(["covert.epsilon=0.2", "reward.capture=1"]))
    assert reward_overrides(["reward.capture=1"]) == ["reward.capture=1"]
    with pytest.raises(ConfigError, match="only the reward"):
        reward_overrides(["world.num_hunters=4"])


def test_a_default_capture_reward_leaves_stored_configs_and_stage_keys_as_they_were():
    assert "capture" not in EnvConfig().to_dict()["reward"]
    assert EnvConfig().override(["reward.capture=1"]).to_dict()["reward"]["capture"] == 1.0
    assert EnvConfig.from_stored(EnvConfig().to_dict()) == EnvConfig()
    reward = EnvConfig().reward
    assert reward.best_step == pytest.approx(730.0)                    # zeta d*/1 km + nu
    assert reward.absorbing_capture(0.95) == pytest.approx(14600.0) == CAPTURE_REWARD
    aligned = [str(r) for r in make_plan("paper").algorithms if r.reward_overrides]
    assert aligned == ["iql:reward.capture=14600", "td3bc:reward.capture=14600",    # the paper preset's
                       "iql:reward.capture=14600,top_fraction=0.8",                 # aligned rows
                       "iql:reward.capture=14600,top_fraction=0.8,beta=0.3",
                       "iql+guard:reward.capture=14600", "td3bc+guard:reward.capture=14600",
                       "iql+guard:reward.capture=14600,top_fraction=0.8",
                       "iql+guard:reward.capture=14600,top_fraction=0.8,beta=0.3"]
    with pytest.raises(ConfigError, match="reward.capture"):
        EnvConfig().override(["reward.capture=-1"])


def test_rows_carry_the_reward_apart_from_the_learner_options():
    row = Row.parse("macql:reward.capture=14600,cql_alpha=1")
    assert row.training_options == {"cql_alpha": "1"}
    assert row.reward_overrides == ("reward.capture=14600",)
    assert str(row) == "macql:reward.capture=14600,cql_alpha=1" and row.trained == row
    assert check_row(row) is row
    with pytest.raises(ConfigError, match="reward.captur"):
        check_row(Row.parse("macql:reward.captur=1"))
    with pytest.raises(ConfigError, match="out of range"):
        check_row(Row.parse("iql:reward.capture=-5"))


def test_train_learns_from_the_relabelled_reward_and_refuses_other_keys(paper_and_paid, tmp_path, capsys):
    paper, _ = paper_and_paid
    path = write_dataset(tmp_path / "d.h5", paper.arrays, paper.episodes, paper.attrs)
    args = ["train", "iql", "--dataset", str(path), "--preset", "quick", "--opt", "train_steps=2",
            "--opt", "eval_every=0", "--quiet", "--threads", "1"]
    assert main(args + ["--out", str(tmp_path / "run"), "--set", "reward.capture=14600"]) == 0
    from covert_hunt.learn.runs import load_run

    assert load_run(tmp_path / "run").env_cfg.reward.capture == 14600.0
    assert main(args + ["--out", str(tmp_path / "bad"), "--set", "world.max_steps=10"]) == 2
    assert "only the reward" in capsys.readouterr().err
    assert dataclasses.asdict(paper.config.reward)["capture"] == 0.0
