"""The guard's compiled joint search picks exactly what its (b, C**M) array definition does."""

import numpy as np
import pytest

from covert_hunt.policies import guard_search


@pytest.mark.parametrize("M,C", [(2, 7), (3, 6), (4, 4)])
@pytest.mark.parametrize("keep", [True, False])
def test_pick_joint_is_the_arrays_argmin(M, C, keep):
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
    got = guard_search.pick_joint(terms, cost, apart, 0.005, 0.01, d_now, reached, keep)
    want = guard_search.pick_joint_arrays(terms, cost, apart, 0.005, 0.01, d_now, reached, keep)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)


def test_pick_recovery_and_least_divergence():
    rng = np.random.default_rng(1)
    b, M, C, K = 30, 3, 5, 5
    terms = rng.integers(0, 8, size=(b, K, M - 1, C, C)) * 0.003
    cost = 10.0 + rng.random((b, M, C))
    cost[rng.random((b, M, C)) < 0.1] = np.inf
    apart = rng.random((b, K, 3, C, C)) > 0.15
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
