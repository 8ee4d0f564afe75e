"""The report's statistics: bounded intervals, IQMs, differences with their power, rliable's PoI."""

import numpy as np
import pytest
from scipy import stats

from covert_hunt.evaluation import statistics as st


def test_rate_intervals_stay_in_unit_interval_even_at_the_ceiling():
    rng = np.random.default_rng(0)
    for p in (0.02, 0.5, 0.98, 1.0):
        e = st.interval((rng.random((5, 200)) < p).astype(float))
        assert 0.0 <= e.low <= e.value <= e.high <= 1.0


def test_one_seed_interval_is_the_binomial_one():
    rng = np.random.default_rng(1)
    x = (rng.random((1, 400)) < 0.7).astype(float)
    e = st.interval(x)
    assert e.se == pytest.approx(np.sqrt(x.mean() * (1 - x.mean()) / 400), rel=0.15)


def test_training_noise_widens_the_interval():
    """Seeds of different skill on the same episodes: the crossed bootstrap sees the seeds."""
    rng = np.random.default_rng(2)
    episodes = rng.random(200)
    same = np.stack([(episodes < 0.8)] * 5).astype(float)
    spread = np.stack([(episodes < p) for p in (0.6, 0.7, 0.8, 0.9, 1.0)]).astype(float)
    assert st.interval(spread).se > 2 * st.interval(same).se


def test_iqm_is_rliables_and_ignores_undefined_episodes():
    x = np.array([[1.0, 2.0, np.nan, 4.0, 100.0, 5.0, 6.0, 7.0]])
    finite = x[np.isfinite(x)]
    assert st.interval(x, "iqm").value == pytest.approx(stats.trim_mean(finite, 0.25))


def test_differences_are_shown_or_not_shown_with_their_mdd():
    rng = np.random.default_rng(3)
    base = (rng.random((5, 200)) < 0.5).astype(float)
    better = np.maximum(base, (rng.random((5, 200)) < 0.6).astype(float))
    shown = st.difference(base, better)
    assert shown["verdict"] == "shown" and shown["low"] > 0
    assert shown["mdd"] == pytest.approx(st.MDD_Z * shown["se"])
    same = st.difference(base, base.copy(), paired_seeds=True)
    assert same["value"] == 0 and same["verdict"] == "not shown at this power"
    with pytest.raises(ValueError, match="different episodes"):
        st.difference(base, base[:, :10])


def test_ratio_interval_pools_steps():
    num, den = np.array([[1.0, 0.0], [3.0, 0.0]]), np.array([[10.0, 10.0], [10.0, 10.0]])
    e = st.ratio_interval(num, den)
    assert e.value == pytest.approx(4 / 40) and 0 <= e.low <= e.high <= 0.3


def test_probability_of_improvement_is_rliables():
    x, y = np.array([[0.9], [0.95], [0.92]]), np.array([[0.5], [0.6], [0.55]])
    assert st.probability_of_improvement(x, y, reps=200).value == pytest.approx(1.0)
    assert st.probability_of_improvement(x, x, reps=200).value == pytest.approx(0.5)
