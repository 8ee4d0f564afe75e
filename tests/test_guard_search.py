"""The guard's compiled joint search picks exactly what its (b, C**M) array definition does."""

import numpy as np
import pytest

from covert_hunt.policies import guard_search


@pytest.mark.parametrize("M,C", [(2, 7), (3, 6), (4, 4)])
@pytest.mark.parametrize("keep", [True, False])
@pytest.mark.parametrize("recovering", [True, False])
def test_pick_joint_is_the_arrays_argmin(M, C, keep, recovering):
    rng = np.random.default_rng(M * 10 + C)
    b, P = 40, M * (M - 1) // 2
    # a coarse grid of values makes ties, which the first-minimum rule must break as argmin does
    terms = rng.integers(0, 6, size=(b, 2, M - 1, C, C)) * 0.002
    cost = 10.0 + rng.integers(0, 3, size=(b, M, C)) * 0.5
    cost[:, :, 0] = 0.0
    cost[rng.random((b, M, C)) < 0.1] = np.inf
    apart = rng.random((b, 2, P, C, C)) > 0.1
    d_now = rng.random(b) * 0.02
    reached = rng.random(b) < 0.5
    got = guard_search.pick_joint(terms, cost, apart, 0.005, 0.01, d_now, reached, keep, recovering)
    want = guard_search.pick_joint_arrays(terms, cost, apart, 0.005, 0.01, d_now, reached, keep, recovering)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("budget", [0.004, 0.012, 1.0])
def test_the_pruned_search_keeps_the_first_cheapest_met_combination(budget):
    """Branch and bound: once a combination meets the budget, combinations whose first hunters
    already cost as much are skipped, and where only the tiers under the bound count, prefixes
    already over it; with many combinations under the budget (or few), costs on a coarse grid
    (ties) and blocked candidates, the pick is still the arrays' first minimum."""
    rng = np.random.default_rng(int(budget * 1000))
    b, M, C = 60, 3, 12
    terms = rng.integers(0, 5, size=(b, 2, M - 1, C, C)) * 0.002
    cost = 0.5 + rng.integers(0, 4, size=(b, M, C)) * 0.25
    cost[:, :, 0] = 0.0
    cost[rng.random((b, M, C)) < 0.15] = np.inf
    apart = rng.random((b, 2, 3, C, C)) > 0.05
    d_now, reached = rng.random(b) * 0.02, rng.random(b) < 0.5
    got = guard_search.pick_joint(terms, cost, apart, budget, 2 * budget, d_now, reached, True, True)
    want = guard_search.pick_joint_arrays(terms, cost, apart, budget, 2 * budget, d_now, reached, True, True)
    assert budget < 0.01 or want[1].mean() > 0.5  # the loose budgets: most episodes met, the cost pruning runs
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)


def test_negative_terms_are_refused():
    terms, cost, apart = -np.ones((1, 2, 1, 2, 2)), np.zeros((1, 2, 2)), np.ones((1, 2, 1, 2, 2), bool)
    with pytest.raises(ValueError, match=">= 0"):
        guard_search.pick_joint(terms, cost, apart, 0.1, 0.2, np.zeros(1), np.zeros(1, bool), True)
    with pytest.raises(ValueError, match=">= 0"):
        guard_search.pick_recovery(terms, cost, apart, 0.1)


@pytest.mark.parametrize("b,M,C,K", [(30, 3, 5, 5), (40, 3, 9, 4), (20, 4, 5, 3)])
def test_pick_recovery_and_least_divergence(b, M, C, K):
    """The recovery search (pruned by its partial sums) picks the arrays' first minimum."""
    rng = np.random.default_rng(b + M + C + K)
    terms = rng.integers(0, 8, size=(b, K, M - 1, C, C)) * 0.003
    cost = 10.0 + rng.random((b, M, C))
    cost[rng.random((b, M, C)) < 0.1] = np.inf
    apart = rng.random((b, K, M * (M - 1) // 2, C, C)) > 0.15
    D = [guard_search.combine(terms[:, k], M, "sum") for k in range(K)]
    ok = [guard_search.combine(apart[:, k], M, "and") for k in range(K)]
    total = sum(cost[:, i].reshape([b] + [1] * i + [C] + [1] * (M - 1 - i)) for i in range(M))
    open_ = np.isfinite(np.broadcast_to(total, (b,) + (C,) * M).reshape(b, -1)) & ok[0] & ok[1]
    total_d, later = D[0] + D[1], open_.copy()
    for k in range(2, K):
        total_d, later = total_d + D[k], later & ok[k]
    score = np.where(open_, 2e6, 3e6) + (total_d / 0.01 + np.where(later, 0.0, 1e5))
    pick, d1 = guard_search.pick_recovery(terms, cost, apart, 0.01)
    np.testing.assert_array_equal(pick, np.argmin(score, axis=1))
    np.testing.assert_array_equal(d1, D[0][np.arange(b), pick])
    np.testing.assert_array_equal(guard_search.least_divergence(terms[:, :1]), D[0].min(axis=1))


@pytest.mark.parametrize("M", [2, 3, 4])
def test_least_divergence_is_the_least_over_every_combination_bit_for_bit(M):
    rng = np.random.default_rng(M)
    terms = rng.random((25, 1, M - 1, 6, 6)) ** 3 * 0.01
    terms[0, 0, 0, 2, 3] = np.nan  # a combination with a NaN term is never the least
    D = guard_search.combine(terms[:, 0], M, "sum")
    np.testing.assert_array_equal(guard_search.least_divergence(terms), np.where(np.isnan(D), np.inf, D).min(axis=1))


def test_the_benchmarks_guard_row_runs_the_search_as_the_guard_calls_it(capsys, monkeypatch):
    """benchmarks/bench_learners.py times the search on the guard's own inputs (keywords included)."""
    import importlib.util
    from pathlib import Path

    from covert_hunt.config import EnvConfig

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_learners.py"
    monkeypatch.syspath_prepend(str(path.parent))  # its sibling modules
    spec = importlib.util.spec_from_file_location("bench_learners", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    bench.guard_rows(EnvConfig(), 4)
    assert "same picks: True" in capsys.readouterr().out
