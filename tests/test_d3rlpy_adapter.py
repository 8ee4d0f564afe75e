"""benchmarks/d3rlpy_check.py feeds d3rlpy the package's per-hunter transitions (skipped where the
benchmark-only extra is not installed: `make d3rlpy` installs it)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from covert_hunt.config import EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.data.schema import Dataset

pytest.importorskip("d3rlpy")
BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "d3rlpy_check.py"


def load_bench():
    """benchmarks/d3rlpy_check.py as a module (benchmarks/ is not a package)."""
    spec = importlib.util.spec_from_file_location("d3rlpy_check", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_per_hunter_episodes_and_a_policy_that_acts():
    bench = load_bench()
    cfg = EnvConfig().override(["world.max_steps=30"])
    ds = Dataset(*collect(cfg, "mixed", 4, seed=0, target="scripted"))
    data = bench.per_hunter_dataset(ds)
    M = cfg.world.num_hunters
    assert data.size() == 4 * M                                       # each hunter's part of each episode
    assert sum(ep.size() for ep in data.episodes) == ds.num_transitions * M
    first = data.episodes[0]
    stored = ds["actions"][:first.size(), 0]
    theta = np.pi * stored[:, 0]                                      # the heading as (cos, sin), the speed beside it
    np.testing.assert_allclose(first.actions, np.stack([np.cos(theta), np.sin(theta), stored[:, 1]], -1), atol=1e-6)
    np.testing.assert_allclose(bench.from_heading(first.actions), stored, atol=1e-5)
    raw = bench.per_hunter_dataset(ds, action="raw").episodes[0]
    np.testing.assert_array_equal(raw.actions, stored)
    np.testing.assert_allclose(first.rewards[:, 0], ds["rewards"][:first.size(), 0])
    algo = bench.make_algo("bc", 0)
    algo.fit(data, n_steps=2, n_steps_per_epoch=2, show_progress=False,
             logger_adapter=__import__("d3rlpy").logging.NoopAdapterFactory())
    policy = bench.D3RLPYPolicy(cfg, algo, "bc")
    policy.reset(2)
    from covert_hunt.world import HuntWorld

    world = HuntWorld(cfg, 2)
    world.reset(seed=5)
    act = policy.act(world.hunter_observations())
    assert act.shape == (2, M, 2) and np.all(np.abs(act) <= 1)


def test_a_result_of_other_settings_is_refused_not_read_back(tmp_path):
    import json

    from covert_hunt.config import ConfigError

    bench = load_bench()
    wanted = {"d3rlpy": "iql", "training_seed": 0, "steps": 20_000, "settings": bench.settings("iql")}
    assert bench.recorded(tmp_path, wanted) is None
    (tmp_path / "metrics.json").write_text(json.dumps({**wanted, "success_rate": 0.5}))
    assert bench.recorded(tmp_path, wanted)["success_rate"] == 0.5
    with pytest.raises(ConfigError, match="other settings.*another --out"):
        bench.recorded(tmp_path, {**wanted, "settings": {**wanted["settings"], "learning_rate": 3e-4}})
    # a result made before the options existed was d3rlpy's own actor at the package's batch
    assert bench.recorded(tmp_path, {**wanted, "iql_actor": "gaussian", "batch_per_hunter": False}) is not None
    with pytest.raises(ConfigError, match="other batch_per_hunter, iql_actor"):
        bench.recorded(tmp_path, {**wanted, "iql_actor": "regression", "batch_per_hunter": True})


def test_iql_given_the_package_actor_loss_leaves_the_gaussian_deviation_alone():
    import d3rlpy
    import torch

    bench = load_bench()
    cfg = EnvConfig().override(["world.max_steps=30"])
    data = bench.per_hunter_dataset(Dataset(*collect(cfg, "mixed", 4, seed=0, target="scripted")))
    moved = {}
    for actor in bench.IQL_ACTORS:
        algo = bench.make_algo("iql", 0)
        if actor == "regression":
            bench.use_regression_actor(algo, data)
        else:
            algo.build_with_dataset(data)
        logstd = [p for n, p in algo.impl.modules.policy.named_parameters() if "logstd" in n]
        before = [p.detach().clone() for p in logstd]
        algo.fit(data, n_steps=3, n_steps_per_epoch=3, show_progress=False,
                 logger_adapter=d3rlpy.logging.NoopAdapterFactory())
        moved[actor] = any(not torch.equal(a, b) for a, b in zip(before, logstd, strict=True))
    assert moved == {"gaussian": True, "regression": False}        # only the likelihood fits the deviation


def test_options_replace_the_package_settings_and_bad_ones_are_one_line_errors():
    from covert_hunt.config import ConfigError
    from covert_hunt.rows import parse_options

    bench = load_bench()
    ours = bench.settings("td3bc")
    given = bench.settings("td3bc", parse_options(["bc_alpha=2.5"], "--opt", "--opt bc_alpha=2.5"))
    assert given == {**ours, "bc_alpha": 2.5} and isinstance(given["batch_size"], int)
    assert bench.make_algo("td3bc", 0, overrides={"bc_alpha": "2.5"}).config.alpha == 2.5
    with pytest.raises(ConfigError, match="no such setting; choose from batch_size"):
        bench.settings("td3bc", {"expectile": "0.9"})
    with pytest.raises(ConfigError, match="option 'batch_size' must be a int"):
        bench.settings("bc", {"batch_size": "big"})


def test_actor_data_mse_is_the_squared_error_against_the_data_actions():
    bench = load_bench()
    cfg = EnvConfig().override(["world.max_steps=20"])
    data = bench.per_hunter_dataset(Dataset(*collect(cfg, "mixed", 2, seed=0, target="scripted")))

    class Echo:  # an actor that replays the data's actions, then one off by 0.5 everywhere
        shift = 0.0

        def predict(self, obs):
            act = np.concatenate([ep.actions for ep in data.episodes])
            return act + self.shift

    echo = Echo()
    assert bench.actor_data_mse(echo, data) == 0.0
    echo.shift = 0.5
    assert bench.actor_data_mse(echo, data) == pytest.approx(0.25)
