"""The one learner protocol: every learner trains through one loop, resumes exactly, validates
its config in one line, and a run folder refuses what it was not trained with."""

import json
import math
import os

import numpy as np
import pytest
import torch

from covert_hunt import jsonio
from covert_hunt.cli import main
from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.data.schema import Dataset
from covert_hunt.learn.loop import run_lock
from covert_hunt.learn.registry import ALGORITHMS, learner
from covert_hunt.learn.runs import load_run

TINY = {"amadp": {"train_steps": 8, "horizon": 16, "dim": 8, "sampling_steps": 2},
        "madiff": {"train_steps": 8, "horizon": 16, "dim": 8, "sampling_steps": 2},
        "bc": {"train_steps": 8, "batch_size": 32, "hidden_dim": 16},
        "macql": {"train_steps": 8, "batch_size": 32},
        "omar": {"train_steps": 8, "batch_size": 32}}


@pytest.fixture(scope="module")
def tiny_dataset():
    cfg = EnvConfig().override(["world.max_steps=30"])
    return Dataset(*collect(cfg, "mixed", 6, seed=0, target="scripted"))


def tiny_config(name, **kw):
    """The learner's quick preset shrunk further (a learner not in TINY: its quick preset, 8 steps)."""
    return learner(name).make_config("quick", **{**TINY.get(name, {"train_steps": 8}), "eval_every": 4,
                                                 "eval_episodes": 2, "checkpoint_every": 3, **kw})


@pytest.mark.parametrize("name", ALGORITHMS)
def test_every_learner_trains_through_the_loop_and_resumes_exactly(name, tiny_dataset, tmp_path):
    algo, cfg = learner(name), tiny_config(name)
    algo.train(tiny_dataset, cfg, tmp_path / "a", target="scripted", progress=False)
    algo.train(tiny_dataset, cfg, tmp_path / "b", target="scripted", progress=False, stop_after=5)
    evaluated = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["extra"]["eval_time_s"]
    algo.train(tiny_dataset, cfg, tmp_path / "b", target="scripted", progress=False)
    sa = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)
    sb = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    assert sa["step"] == sb["step"] == 8
    for module, state in sa["modules"].items():
        if "opt" in module:
            continue
        for key, value in state.items():
            assert torch.equal(value, sb["modules"][module][key]), (module, key)
    assert (tmp_path / "a" / "metrics.csv").read_text() == (tmp_path / "b" / "metrics.csv").read_text()
    meta = json.loads((tmp_path / "a" / "config.json").read_text())
    assert meta["algorithm"] == name and meta["hyperparameters"]["train_steps"] == 8   # one key, every learner
    assert meta["provenance"]["torch_threads"] == torch.get_num_threads()           # bit-exact at this count only
    assert sb["extra"]["train_time_s"] > 0                                            # kept across sessions
    clock = json.loads((tmp_path / "b" / "train_time.json").read_text())  # the evaluations at 4 and 8, apart
    assert 0 < evaluated < clock["periodic_evaluation_s_total"] < clock["wall_time_s_total"]
    assert json.loads((tmp_path / "b" / "progress.json").read_text()) == {"step": 8, "train_steps": 8}
    run = load_run(tmp_path / "a")
    assert run.algorithm == name and run.cfg == cfg
    policy = run.policy()
    obs = np.zeros((2, 3, tiny_dataset["observations"].shape[-1]), np.float32)
    obs[..., :] = tiny_dataset["observations"][:2]
    policy.reset(2)
    assert policy.act(obs).shape == (2, 3, 2)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_every_config_rejects_a_typo_and_a_bad_value_in_one_line(name):
    algo = learner(name)
    for kwargs, match in (({"learning_rat": 1e-3}, "unknown .* option"), ({"batch_size": 0}, "batch_size"),
                          ({"train_steps": "many"}, "train_steps"), ({"seed": [1]}, "seed")):
        with pytest.raises(ConfigError, match=match) as err:
            algo.make_config("paper", **kwargs)
        assert "\n" not in str(err.value)


def test_a_run_folder_refuses_other_settings_and_a_second_trainer(tiny_dataset, tmp_path):
    bc = learner("bc")
    run = tmp_path / "run"
    bc.train(tiny_dataset, tiny_config("bc"), run, target="scripted", progress=False)
    with pytest.raises(ConfigError, match="learning_rate=0.001, now 0.002"):
        bc.train(tiny_dataset, tiny_config("bc", learning_rate=2e-3), run, target="scripted", progress=False)
    with pytest.raises(ConfigError, match="holds a run of bc, not of amadp"):
        learner("amadp").train(tiny_dataset, tiny_config("amadp"), run, target="scripted", progress=False)
    other = Dataset(*collect(tiny_dataset.config, "mixed", 6, seed=1, target="scripted"))
    other.attrs["checksum"] = "another"
    tiny_dataset.attrs.setdefault("checksum", "in-memory")
    with pytest.raises(ConfigError, match="checksums differ"):
        bc.train(other, tiny_config("bc"), run, target="scripted", progress=False)
    with run_lock(run), pytest.raises(ConfigError, match=f"process {os.getpid()} is training into"):
        bc.train(tiny_dataset, tiny_config("bc"), run, target="scripted", progress=False)


def test_a_run_written_before_an_option_existed_resumes_with_the_value_it_was_trained_with(tiny_dataset,
                                                                                             tmp_path):
    amadp, run, legacy = learner("amadp"), tmp_path / "run", tiny_config("amadp", top_fraction=1.0)
    amadp.train(tiny_dataset, legacy, run, target="scripted", progress=False, stop_after=3)
    meta = json.loads((run / "config.json").read_text())
    del meta["hyperparameters"]["top_fraction"]  # as a run written before the option was added
    (run / "config.json").write_text(json.dumps(meta))
    assert tiny_config("amadp").top_fraction == 0.8  # today's default is not what that run used
    with pytest.raises(ConfigError, match="top_fraction=1.0, now 0.8"):
        amadp.train(tiny_dataset, tiny_config("amadp"), run, target="scripted", progress=False)
    amadp.train(tiny_dataset, legacy, run, target="scripted", progress=False)
    assert load_run(run).cfg.top_fraction == 1.0


def test_a_truncated_checkpoint_is_named(tiny_dataset, tmp_path):
    run = tmp_path / "run"
    learner("bc").train(tiny_dataset, tiny_config("bc"), run, target="scripted", progress=False)
    data = (run / "checkpoint.pt").read_bytes()
    (run / "checkpoint.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(ConfigError, match="cannot read checkpoint .*checkpoint.pt"):
        load_run(run)
    with pytest.raises(ConfigError, match="cannot resume from .*checkpoint.pt"):
        learner("bc").train(tiny_dataset, tiny_config("bc"), run, target="scripted", progress=False)


class _Payload:
    """A pickle that, when unpickled, creates the file it names: what a hostile run folder holds."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_loading_a_checkpoint_never_executes_code(tiny_dataset, tmp_path):
    run, marker = tmp_path / "run", tmp_path / "pwned"
    learner("bc").train(tiny_dataset, tiny_config("bc"), run, target="scripted", progress=False)
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    state["extra"]["payload"] = _Payload(marker)
    torch.save(state, run / "checkpoint.pt")
    with pytest.raises(ConfigError, match="not a weights-only checkpoint"):
        load_run(run)
    with pytest.raises(ConfigError, match="cannot resume from"):
        learner("bc").train(tiny_dataset, tiny_config("bc"), run, target="scripted", progress=False)
    assert not marker.exists()


def test_resuming_into_an_empty_config_json_is_one_line(tiny_dataset, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("")
    with pytest.raises(ConfigError, match="empty or not valid JSON"):
        learner("bc").train(tiny_dataset, tiny_config("bc"), run, target="scripted", progress=False)


def test_json_is_strict(tmp_path):
    path = jsonio.write_json(tmp_path / "m.json", {"a": math.nan, "b": [np.float32(1.5), np.inf], "c": np.int64(3)})
    text = path.read_text()
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict {c}")) == \
        {"a": None, "b": [1.5, None], "c": 3}


@pytest.mark.parametrize("argv", [
    ["simulate", "--seed", "-1"], ["collect", "--seed", "-1", "--out", "x.h5"],
    ["evaluate", "run", "--seed", "-1"], ["evaluate", "run", "--episodes", "0"],
    ["evaluate", "run", "--episodes", "-1"], ["evaluate", "run", "--threads", "0"],
    ["collect", "--batch-size", "0", "--out", "x.h5"], ["evaluate-evader", "--episodes", "0"],
    ["reproduce", "--episodes", "0"], ["reproduce", "--dataset-episodes", "0"], ["train", "bc"],
])
def test_bad_command_lines_are_one_line_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("covert-hunt: error:") and "Traceback" not in err[0]
    flag = next((a for a in argv if a.startswith("--")), None)
    assert flag is None or flag in err[0]


def test_filtered_bc_and_the_covert_weight_change_the_data_as_documented(tiny_dataset):
    ep = tiny_dataset.episodes
    full = learner("bc").build(tiny_config("bc"), tiny_dataset.config)
    full.attach(tiny_dataset)
    half = learner("bc").build(tiny_config("bc", top_fraction=0.5), tiny_dataset.config)
    half.attach(tiny_dataset)
    best = ep["returns"] >= np.median(ep["returns"])
    assert len(full.data.act) == tiny_dataset.num_transitions
    assert len(half.data.act) == int(ep["lengths"][best].sum()) < len(full.data.act)
    iql_half = learner("iql").build(tiny_config("iql", top_fraction=0.5), tiny_dataset.config)
    iql_half.attach(tiny_dataset)  # the same episodes, with their rewards and next observations
    assert torch.equal(iql_half.data.act, half.data.act) and len(iql_half.data.rew) == len(half.data.act)
    plain = learner("macql").build(tiny_config("macql"), tiny_dataset.config)
    plain.attach(tiny_dataset)
    shaped = learner("macql").build(tiny_config("macql", covert_weight=50.0), tiny_dataset.config)
    shaped.attach(tiny_dataset)
    sign = np.where(tiny_dataset["covert_ok"], 1.0, -1.0)[:, None]
    np.testing.assert_allclose((shaped.data.rew - plain.data.rew).numpy(), 50.0 * sign.repeat(3, 1), atol=1e-3)


def test_filtered_planners_train_on_the_best_episodes_windows_only(tiny_dataset):
    ep = tiny_dataset.episodes
    best = np.flatnonzero(ep["returns"] >= np.median(ep["returns"]))
    half = learner("amadp").build(tiny_config("amadp", top_fraction=0.5), tiny_dataset.config)
    half.attach(tiny_dataset)
    episode_of_window = np.repeat(np.arange(len(ep["lengths"])), ep["lengths"])
    drawn = half.data.sample(4096, np.random.default_rng(0))
    assert len(half.data.kept) == int(ep["lengths"][best].sum())
    assert set(episode_of_window[half.data.kept]) == set(best)
    padded_start = {int(half.data.starts[i]) for i in half.data.kept}
    first_obs = drawn["plan"][:, 0, 0]  # every drawn window starts at a kept transition
    kept_obs = half.data.plan[sorted(padded_start), 0]
    assert all(bool((kept_obs == row).all(-1).any()) for row in first_obs[:64])


def test_the_covert_filter_keeps_the_episodes_covert_after_their_first_covert_step():
    from covert_hunt.learn.mlp import covert_shares, top_episode_rows

    # three episodes: covert from step 1 on except one step (share 3/4), never covert, covert at the end
    ok = np.array([0, 1, 1, 0, 1] + [0, 0, 0] + [0, 0, 1], bool)
    episodes = {"starts": np.array([0, 5, 8]), "lengths": np.array([5, 3, 3]), "returns": np.array([3.0, 9.0, 1.0])}
    ds = type("DS", (), {"episodes": episodes, "num_transitions": 11, "__getitem__": lambda self, k: ok})()
    np.testing.assert_allclose(covert_shares(ds), [0.75, 0.0, 1.0])
    np.testing.assert_array_equal(top_episode_rows(ds, 1.0, 0.7), [0, 1, 2, 3, 4, 8, 9, 10])
    np.testing.assert_array_equal(top_episode_rows(ds, 0.5, 0.7), [0, 1, 2, 3, 4])  # then the better return
    np.testing.assert_array_equal(top_episode_rows(ds, 1.0, 0.0), np.arange(11))
    with pytest.raises(ConfigError, match="keeps no episode"):
        top_episode_rows(ds, 1.0, 1.0 + 1e-9)
    with pytest.raises(ConfigError, match="min_covert_share"):
        tiny_config("amadp", min_covert_share=1.5)


def test_an_option_added_at_its_former_value_keeps_finished_stages_found():
    from covert_hunt.experiments.presets import make_plan
    from covert_hunt.experiments.reproduce import _resolved_config
    from covert_hunt.rows import Row

    plan, amadp = make_plan("quick"), Row("amadp")
    assert "min_covert_share" not in _resolved_config(plan, amadp, {}, 0)  # as before it existed
    assert _resolved_config(plan, amadp, {"min_covert_share": 0.8}, 0)["min_covert_share"] == 0.8
    assert _resolved_config(plan, amadp, {"min_covert_share": 0.0}, 0)["min_covert_share"] == 0.0  # asked for


def test_atomic_writes_leave_the_old_file_on_failure(tmp_path):
    from covert_hunt.files import atomic_path, write_text

    path = write_text(tmp_path / "a.txt", "old")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed mid-write")
    assert path.read_text() == "old" and list(tmp_path.iterdir()) == [path]   # no partial left
    write_text(path, "new")
    assert path.read_text() == "new"


def test_bc_with_an_ema_acts_with_the_averaged_weights_and_resumes_exactly(tiny_dataset, tmp_path):
    bc, cfg = learner("bc"), tiny_config("bc", ema_decay=0.5)
    bc.train(tiny_dataset, cfg, tmp_path / "a", target="scripted", progress=False)
    bc.train(tiny_dataset, cfg, tmp_path / "b", target="scripted", progress=False, stop_after=5)
    bc.train(tiny_dataset, cfg, tmp_path / "b", target="scripted", progress=False)
    sa = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)
    sb = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    for key, value in sa["modules"]["ema"].items():
        assert torch.equal(value, sb["modules"]["ema"][key]), key
    run = load_run(tmp_path / "a")
    ema, actor = run.learner.core.ema.module, run.learner.core.actor
    assert run.policy().actor is ema
    assert any(not torch.equal(p, q) for p, q in zip(ema.parameters(), actor.parameters(), strict=True))


def test_an_unfinished_run_is_not_reported_as_final(tiny_dataset, tmp_path):
    from covert_hunt.learn.runs import evaluate_run

    run, cfg = tmp_path / "run", tiny_config("bc")
    learner("bc").train(tiny_dataset, cfg, run, target="scripted", progress=False, stop_after=3)
    with pytest.raises(ConfigError, match=f"trained 3 of {cfg.train_steps} steps"):
        evaluate_run(run, 2, target="scripted", figures=False)
    metrics, _ = evaluate_run(run, 2, target="scripted", figures=False, partial=True)
    assert metrics["checkpoint_step"] == 3 and metrics["training_finished"] is False
    learner("bc").train(tiny_dataset, cfg, run, target="scripted", progress=False)  # resumes to the end
    assert not (run / "eval").exists() and (run / "eval-step3" / "metrics.json").is_file()
    metrics, _ = evaluate_run(run, 2, target="scripted", figures=False)
    assert metrics["checkpoint_step"] == cfg.train_steps and metrics["training_finished"] is True


def test_iqls_episode_filter_leaves_the_stages_trained_before_it_existed_alone():
    from covert_hunt.experiments.presets import make_plan
    from covert_hunt.experiments.reproduce import _resolved_config
    from covert_hunt.rows import Row

    plan = make_plan("paper")
    assert "top_fraction" not in _resolved_config(plan, Row.parse("iql"), {}, 0)  # the same stage hash as before
    assert _resolved_config(plan, Row.parse("iql:top_fraction=0.8"), {"top_fraction": 0.8}, 0)["top_fraction"] == 0.8
    with pytest.raises(ConfigError, match="top_fraction"):
        tiny_config("iql", top_fraction=0.0)
