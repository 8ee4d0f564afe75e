"""Paired comparison of evaluations of the same episodes (``covert-hunt compare``)."""

import json

import numpy as np
import pytest

from covert_hunt import cli
from covert_hunt.config import ConfigError
from covert_hunt.evaluation.compare import Outcomes, load_outcomes, paired_difference


def outcomes(captured, violations, steps, first=None, start=0.0):
    n = len(captured)
    return Outcomes("x", 0, np.array(captured, bool), np.array(violations), np.array(steps),
                    np.array(first if first is not None else [10] * n), np.full((n, 4, 2), start),
                    np.zeros((n, 2, 3)))


def test_the_paired_difference_its_interval_and_the_seeds_as_clusters():
    """Success: the mean per-episode difference, its bootstrap standard error near the paired
    one (ddof 1) and an interval around it; the episodes each side alone captured; violations: the
    pooled rates after the first covert step; the first covert step: the median change over the
    episodes covert in both. A pair repeated is no new training seed: the error does not shrink."""
    base = outcomes([1, 1, 0, 1, 1, 1, 0, 1], [2, 0, 4, 0] * 2, [100] * 8, first=[10, 12, 14, -1] * 2)
    other = outcomes([1, 0, 1, 1, 1, 1, 1, 1], [0, 0, 1, 1] * 2, [100, 100, 50, 50] * 2, first=[8, 12, 20, 9] * 2)
    r = paired_difference([base], [other])
    d = np.array([0, -1, 1, 0, 0, 0, 1, 0])
    assert r["success"][:3] == pytest.approx((0.75, 0.875, 0.125))
    assert r["success"][3] == pytest.approx(d.std(ddof=1) / np.sqrt(8), rel=0.2)
    assert r["success_ci"][0] < 0.125 < r["success_ci"][1] and r["success_verdict"] == "not shown at this power"
    assert r["success_mdd"] == pytest.approx(2.8016 * r["success"][3], rel=1e-3)
    assert (r["won"], r["lost"]) == (2, 1)
    assert r["violations"][:3] == pytest.approx((12 / 800, 4 / 600, 4 / 600 - 12 / 800))
    assert r["violations"][3] > 0 and r["violations_ci"][0] < r["violations"][2] < r["violations_ci"][1]
    assert r["first_covert"] == pytest.approx(np.median([-2, 0, 6] * 2))
    two = paired_difference([base, base], [other, other])
    assert two["episodes"] == 16 and two["success"][2] == pytest.approx(0.125)
    assert two["success"][3] == pytest.approx(r["success"][3], rel=0.1)
    same = paired_difference([base], [base])
    assert same["success"][2:] == (0.0, 0.0) and same["violations"][2:] == (0.0, 0.0)
    with pytest.raises(ConfigError, match="the pairs hold 4 and 8 episodes"):
        paired_difference([base, outcomes([1] * 4, [0] * 4, [9] * 4)], [other, outcomes([1] * 4, [0] * 4, [9] * 4)])


def test_compare_refuses_evaluations_of_different_episodes():
    with pytest.raises(ConfigError, match="did not play the same episodes"):
        paired_difference([outcomes([1], [0], [10])], [outcomes([1], [0], [10], start=5.0)])
    with pytest.raises(ConfigError, match="compare takes pairs"):
        paired_difference([outcomes([1], [0], [10])], [])


def test_compare_on_two_simulations_of_the_same_episodes(tmp_path, capsys):
    """``simulate`` writes rollout.npz; two hunter policies on the same seed compare, pair by pair;
    another seed, a missing or a corrupt file is a one-line error."""
    common = ["--episodes", "3", "--no-gif", "--quiet", "--set", "world.max_steps=40"]
    for name, hunters, seed in (("a", "covert", 0), ("b", "greedy", 0), ("c", "covert", 1)):
        assert cli.main(["simulate", "--hunters", hunters, "--seed", str(seed), "--out", str(tmp_path / name)]
                        + common) == 0
    capsys.readouterr()
    a, b = load_outcomes(tmp_path / "a"), load_outcomes(tmp_path / "b")
    metrics = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert b.captured.mean() == metrics["success_rate"] and b.seed == 0
    assert cli.main(["compare", "--base", str(tmp_path / "a"), "--other", str(tmp_path / "b")]) == 0
    printed = capsys.readouterr().out
    assert "3 episodes in 1 pair(s)" in printed and "success rate" in printed and "±" in printed
    expected = 100 * (b.captured.mean() - a.captured.mean())
    assert f"{expected:+6.1f}" in printed
    assert cli.main(["compare", "--base", str(tmp_path / "a"), "--other", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "did not play the same episodes (splits test and test, seeds 0 and 1" in err and err.count("\n") == 1
    # the same split, seed and count but another world: the hint names the environment
    assert cli.main(["simulate", "--hunters", "covert", "--out", str(tmp_path / "d")] + common
                    + ["--set", "world.arena_size=1400"]) == 0
    capsys.readouterr()
    assert cli.main(["compare", "--base", str(tmp_path / "a"), "--other", str(tmp_path / "d")]) == 2
    assert "environments differ" in capsys.readouterr().err
    (tmp_path / "b" / "rollout.npz").write_bytes(b"not a zip")
    assert cli.main(["compare", "--base", str(tmp_path / "a"), "--other", str(tmp_path / "b")]) == 2
    assert "cannot read the evaluation" in capsys.readouterr().err
    assert cli.main(["compare", "--base", str(tmp_path / "a"), "--other", str(tmp_path / "nowhere")]) == 2
    assert "is missing" in capsys.readouterr().err


def test_results_md_sets_each_guarded_row_against_its_unguarded_twin(tmp_path, capsys):
    """reproduce's report: a ``+guard`` row (a learner's seeds, or a scripted controller) is compared
    with the same runs unguarded on the same episodes; an unguarded row alone gets no line."""
    from covert_hunt.experiments.evidence import guard_cost_table, guard_costs, row_outcomes

    common = ["--episodes", "3", "--no-gif", "--quiet", "--set", "world.max_steps=40", "--hunters", "greedy"]
    for name, guard in (("plain", "none"), ("guarded", "covert")):
        assert cli.main(["simulate", "--guard", guard, "--out", str(tmp_path / name)] + common) == 0
    capsys.readouterr()
    plain, guarded = str(tmp_path / "plain"), str(tmp_path / "guarded")
    trained = [{"algorithm": "bc", "seed": 0, "eval_dir": plain},
               {"algorithm": "bc+guard", "seed": 0, "eval_dir": guarded},
               {"algorithm": "omar", "seed": 0, "eval_dir": plain}]
    references = [{"algorithm": "greedy", "eval_dir": plain}, {"algorithm": "greedy+guard", "eval_dir": guarded}]
    rows = guard_costs(row_outcomes(trained, references))
    assert [(r["algorithm"], r["unguarded"]) for r in rows] == [("bc+guard", "bc"),
                                                               ("greedy+guard (scripted)", "greedy (scripted)")]
    direct = paired_difference([load_outcomes(plain)], [load_outcomes(guarded)])
    assert rows[0]["success"] == direct["success"][:2]
    assert rows[0]["success_difference"]["value"] == pytest.approx(direct["success"][2])
    assert rows[0]["violations"] == pytest.approx(direct["violations"][:2], nan_ok=True)
    table = guard_cost_table(rows)
    assert table.count("\n| ") == 3 and "| bc+guard | 1 × 3 |" in table and "paired" in table
    assert guard_cost_table([]) == ""
