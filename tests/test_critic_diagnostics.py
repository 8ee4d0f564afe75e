"""benchmarks/bench_critics.py reads a Q-learner's run back and measures its critic on its own data."""

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from covert_hunt.config import EnvConfig
from covert_hunt.data.collect import collect
from covert_hunt.data.schema import write_dataset
from covert_hunt.learn import bc, iql

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_critics.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_critics", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_critic_diagnostics_of_a_trained_run(tmp_path, capsys):
    cfg = EnvConfig().override(["world.max_steps=40", "world.target_max_speed=0.01", "world.attack_radius=400",
                                "world.target_min_start_distance=0", "world.wall_block_distance=400"])
    arrays, episodes, attrs = collect(cfg, "mixed", 6, seed=0, target="scripted")
    path = write_dataset(tmp_path / "d.h5", arrays, episodes, attrs)
    from covert_hunt.data.schema import read_dataset

    ds = read_dataset(path)
    run = tmp_path / "iql"
    iql.SPEC.train(ds, iql.SPEC.make_config("quick", train_steps=20, eval_every=0), run, progress=False)
    bench = _bench()
    out = bench.diagnose(run)
    assert out["algorithm"] == "iql" and -1.0 <= out["spearman"] <= 1.0
    assert np.isfinite(out["q_capture"]) and np.isfinite(out["rtg_capture"])
    assert out["far_states"] > 0 and np.isfinite(out["wall_gain"])
    # the return-to-go at capture is the capture step's own scaled reward (nothing after it)
    captured = np.asarray(ds["captured"])
    assert out["rtg_capture"] == pytest.approx(0.01 * ds["rewards"][captured, 0].mean(), rel=1e-5)
    assert bench.main([str(run)]) == 0 and "rho(Q,G)" in capsys.readouterr().out

    assert 0.0 < out["actor_data_mse"] < 10.0 and 0.0 <= out["short_heading_share"] <= 1.0
    # IQL's advantage weights: a share of the data in (0, 1]; at beta 0 every transition weighs 1 (BC's)
    assert 0.0 < out["weight_ess"] <= 1.0
    loaded = bench.load_run(run)
    loaded.learner.attach(ds)
    flat = dataclasses.replace(loaded.cfg, beta=0.0)
    assert bench.weight_ess(loaded.learner.core, loaded.learner.data, flat) == pytest.approx(1.0)

    # BC has no critic: only the actor's distance from the data's actions is measured
    bc.SPEC.train(ds, bc.SPEC.make_config("quick", train_steps=2, eval_every=0), tmp_path / "bc", progress=False)
    plain = bench.diagnose(tmp_path / "bc")
    assert plain["algorithm"] == "bc" and np.isnan(plain["spearman"]) and np.isnan(plain["weight_ess"])
    assert np.isfinite(plain["actor_data_mse"])
    assert bench.main([str(tmp_path / "nothing")]) == 2
    assert bench.spearman(np.arange(5.0), np.arange(5.0) ** 3) == pytest.approx(1.0)
