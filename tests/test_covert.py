"""Covert constraint (eq. 6-11): KL divergence, bound, beta at the target, the radiometer."""

import math

import numpy as np
import pytest
from scipy import optimize, stats

from covert_hunt.physics import covert

EPS = 0.04
BOUND = 2 * EPS**2  # 0.0032


def _hand_kl(beta, L=1):
    return L / 2 * (math.log(1 + beta) - beta / (1 + beta))


@pytest.mark.parametrize("beta, L, expected", [
    (1.0, 1, 0.5 * (math.log(2.0) - 0.5)),           # 0.0965736
    (0.5, 2, math.log(1.5) - 1.0 / 3.0),             # 0.0721318
    (0.1, 10, 5 * (math.log(1.1) - 0.1 / 1.1)),      # 0.0219
    (0.0, 7, 0.0),
])
def test_kl_divergence_values(beta, L, expected):
    assert float(covert.kl_divergence(beta, L)) == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_kl_divergence_small_beta_is_quadratic():
    # D ~ L beta^2 / 4 for small beta.
    for beta in (1e-3, 1e-4):
        assert float(covert.kl_divergence(beta, 3)) == pytest.approx(3 * beta**2 / 4, rel=2e-3)


def test_kl_divergence_broadcasts_and_increases():
    beta = np.linspace(0.0, 2.0, 21)
    d = covert.kl_divergence(beta, 1)
    assert d.shape == beta.shape
    assert np.all(np.diff(d) > 0)
    np.testing.assert_allclose(covert.kl_divergence(beta, 10), 10 * d)


def test_covert_bound():
    assert covert.covert_bound(0.04) == pytest.approx(0.0032, rel=1e-12)
    assert covert.covert_bound(0.1) == pytest.approx(0.02, rel=1e-12)


@pytest.mark.parametrize("L, expected", [(1, 0.1222), (10, 0.0367), (100, 0.0114)])
def test_max_covert_beta(L, expected):
    beta = covert.max_covert_beta(EPS, L)
    assert beta == pytest.approx(expected, rel=1e-3, abs=6e-5)
    # At the root, the hand formula sits on the bound.
    assert _hand_kl(beta, L) == pytest.approx(BOUND, rel=1e-6)
    # Small-beta approximation 2 sqrt(2) eps / sqrt(L) (MODEL.md), within a few per cent for large L.
    if L >= 10:
        assert beta == pytest.approx(2 * math.sqrt(2) * EPS / math.sqrt(L), rel=0.05)


def _summed_kl(tx_distances, jammer_distance, **kw):
    beta = covert.snr_at_target(np.asarray(tx_distances, dtype=float), jammer_distance, **kw)
    return float(np.sum(covert.kl_divergence(beta, 1)))


def test_formation_jammer_45_transmitters_140_holds():
    d = _summed_kl([140.0, 140.0], 45.0)
    assert d == pytest.approx(0.00287, abs=3e-5)
    assert d <= BOUND


def test_formation_jammer_50_transmitters_140_fails():
    d = _summed_kl([140.0, 140.0], 50.0)
    assert d == pytest.approx(0.0039, abs=5e-5)
    assert d > BOUND


def test_co_located_start():
    beta = covert.snr_at_target(np.array([300.0, 300.0]), 300.0)
    np.testing.assert_allclose(beta, 0.5, atol=1e-4)  # = P_S / N_j
    assert _summed_kl([300.0, 300.0], 300.0) == pytest.approx(0.072, abs=5e-4)


def test_snr_is_geometry_only_when_jammer_dominates():
    # beta ~ (P_S/N_j) A(d_j)/A(d_s): moving both by the same factor changes beta little
    # only through absorption; at equal distances it is exactly the power ratio.
    for d in (30.0, 100.0, 500.0):
        assert float(covert.snr_at_target(d, d)) == pytest.approx(0.5, rel=1e-3)
    # Farther transmitters, smaller beta; closer jammer, smaller beta.
    assert covert.snr_at_target(200.0, 50.0) < covert.snr_at_target(100.0, 50.0)
    assert covert.snr_at_target(200.0, 30.0) < covert.snr_at_target(200.0, 50.0)


def test_snr_broadcasts():
    beta = covert.snr_at_target(np.full((4, 2), 140.0), np.full((4, 1), 45.0))
    assert beta.shape == (4, 2)
    np.testing.assert_allclose(beta, beta[0, 0])


def _min_tx_distance(dj):
    return optimize.brentq(lambda ds: _summed_kl([ds, ds], dj) - BOUND, dj, 20000.0)


@pytest.mark.parametrize("dj, expected", [(30.0, 93.0), (50.0, 149.0), (100.0, 277.0), (300.0, 684.0)])
def test_minimum_transmitter_distance(dj, expected):
    assert _min_tx_distance(dj) == pytest.approx(expected, abs=1.5)


def test_no_jammer_needs_kilometres():
    # One transmitter, ambient noise only: covert only beyond ~8.5 km.
    def d_single(ds):
        return float(covert.kl_divergence(covert.snr_at_target(ds, 100.0, jammer_power_w=0.0), 1))

    assert d_single(8000.0) > BOUND
    assert d_single(9000.0) < BOUND
    # The jammer distance is irrelevant without a jammer.
    np.testing.assert_allclose(covert.snr_at_target(8500.0, 10.0, jammer_power_w=0.0),
                               covert.snr_at_target(8500.0, 5000.0, jammer_power_w=0.0))
    # Never inside the 1200 m arena.
    assert d_single(1200.0 * math.sqrt(2)) > BOUND


def test_noise_at_target_without_jammer_is_ambient():
    ambient = covert.ambient_noise_power(25.0, 5000.0)
    # N_u + 10 lg B = 59.3 dB (MODEL.md).
    assert 10 * math.log10(float(ambient)) == pytest.approx(59.3, abs=0.02)
    out = covert.noise_at_target(np.array([10.0, 1000.0]), jammer_power_w=0.0)
    np.testing.assert_allclose(out, float(ambient))
    assert np.all(covert.noise_at_target(np.array([10.0, 1000.0])) > float(ambient))


def test_detection_threshold():
    N = 3.7
    for beta in (0.01, 0.1222, 0.5, 2.0):
        assert float(covert.detection_threshold(N, beta)) == pytest.approx(
            N * (1 + 1 / beta) * math.log(1 + beta), rel=1e-12)
    assert float(covert.detection_threshold(N, 0.0)) == pytest.approx(N, rel=1e-12)
    assert float(covert.detection_threshold(N, 1e-8)) == pytest.approx(N, rel=1e-7)
    # The threshold lies between the two hypotheses' means N and N(1+beta).
    beta = np.array([0.0, 1e-6, 0.1, 1.0, 5.0])
    thr = covert.detection_threshold(N, beta)
    assert thr.shape == beta.shape and np.all(np.isfinite(thr))
    assert np.all(thr >= N - 1e-12) and np.all(thr <= N * (1 + beta) + 1e-12)


def _exact_errors(beta, L):
    """P_FA, P_MD of Y = N chi2_L / L vs alpha* from scipy.stats (independent of the code's tails)."""
    ratio = (1 + 1 / beta) * math.log(1 + beta)
    p_fa = stats.chi2.sf(L * ratio, L)
    p_md = stats.chi2.cdf(L * ratio / (1 + beta), L)
    return p_fa, p_md


def test_error_probabilities_at_bound():
    p_fa, p_md = covert.error_probabilities(0.1222, 1)
    assert float(p_fa + p_md) == pytest.approx(0.9721, abs=2e-3)
    ref_fa, ref_md = _exact_errors(0.1222, 1)
    assert float(p_fa) == pytest.approx(ref_fa, rel=1e-9)
    assert float(p_md) == pytest.approx(ref_md, rel=1e-9)


def _mc_error_sum(beta, L, draws, seed):
    rng = np.random.default_rng(seed)
    noise = np.ones(draws)
    y0 = covert.radiometer_statistic(rng, noise, beta, L, transmitting=False)
    y1 = covert.radiometer_statistic(rng, noise, beta, L, transmitting=True)
    assert y0.shape == y1.shape == (draws,)
    p_fa = covert.radiometer_decides_h1(y0, noise, beta).mean()
    p_md = (~covert.radiometer_decides_h1(y1, noise, beta)).mean()
    return p_fa + p_md


def test_radiometer_monte_carlo_at_and_beyond_the_bound():
    beta = covert.max_covert_beta(EPS, 1)
    at_bound = _mc_error_sum(beta, 1, 200_000, seed=1)
    assert at_bound >= 1 - EPS
    assert at_bound == pytest.approx(0.972, abs=0.006)  # ~4 sigma of the MC noise
    beyond = _mc_error_sum(3 * beta, 1, 200_000, seed=2)
    assert beyond < 1 - EPS
    assert beyond == pytest.approx(0.92, abs=0.01)
    p_fa, p_md = covert.error_probabilities(3 * beta, 1)
    assert beyond == pytest.approx(float(p_fa + p_md), abs=0.006)


def test_radiometer_statistic_moments():
    rng = np.random.default_rng(5)
    y = covert.radiometer_statistic(rng, np.full(100_000, 2.0), 0.5, 4, transmitting=True)
    # E[Y] = N (1 + beta), Var[Y] = (N (1 + beta))^2 * 2 / L
    assert y.mean() == pytest.approx(3.0, rel=0.01)
    assert y.var() == pytest.approx(9.0 * 2 / 4, rel=0.03)


PAIRS = [(L, f) for L in (1, 2, 5, 10, 50, 100) for f in (1.0, 0.5, 0.1)]


@pytest.mark.parametrize("L, fraction", PAIRS)
def test_covert_bound_implies_high_error_sum(L, fraction):
    beta = fraction * covert.max_covert_beta(EPS, L)
    assert float(covert.kl_divergence(beta, L)) <= BOUND * (1 + 1e-9)
    p_fa, p_md = covert.error_probabilities(beta, L)
    assert float(p_fa + p_md) >= 1 - EPS
    ref = sum(_exact_errors(beta, L))
    assert float(p_fa + p_md) == pytest.approx(ref, rel=1e-8)
