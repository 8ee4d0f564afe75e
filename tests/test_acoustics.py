"""Acoustic channel (eq. 3-5) against the reference values of ``shared/MODEL.md``."""

import numpy as np
import pytest

from covert_hunt.physics import acoustics as ac

# MODEL.md, "Acoustic channel": f = 25 kHz, m = 1.5.
PATH_LOSS_REFERENCE = {50: 25.79, 100: 30.61, 150: 33.56, 300: 38.99, 800: 48.44, 1200: 53.53}


def test_thorp_absorption_at_25_khz():
    assert float(ac.thorp_absorption_db_per_km(25.0)) == pytest.approx(6.12, abs=0.005)


def test_thorp_absorption_grows_with_frequency():
    f = np.array([1.0, 5.0, 10.0, 25.0, 50.0, 100.0])
    a = ac.thorp_absorption_db_per_km(f)
    assert a.shape == f.shape
    assert np.all(np.diff(a) > 0)


@pytest.mark.parametrize("distance, expected", sorted(PATH_LOSS_REFERENCE.items()))
def test_path_loss_reference_values(distance, expected):
    assert float(ac.path_loss_db(distance, 25.0, 1.5)) == pytest.approx(expected, abs=0.01)


def test_path_loss_broadcasts_over_distances():
    d = np.array(sorted(PATH_LOSS_REFERENCE))
    expected = np.array([PATH_LOSS_REFERENCE[k] for k in d])
    out = ac.path_loss_db(d, 25.0, 1.5)
    assert out.shape == d.shape
    np.testing.assert_allclose(out, expected, atol=0.01)
    grid = ac.path_loss_db(d.reshape(2, 3)[:, :, None] * np.ones((1, 1, 4)), 25.0)
    assert grid.shape == (2, 3, 4)
    np.testing.assert_allclose(grid[..., 2], expected.reshape(2, 3), atol=0.01)


def test_path_loss_spreading_and_absorption_units():
    # Spreading in metres re 1 m, absorption in km: at 1 km the loss is m*30 dB + a(f).
    a = float(ac.thorp_absorption_db_per_km(25.0))
    assert float(ac.path_loss_db(1000.0, 25.0, 1.0)) == pytest.approx(30.0 + a, abs=1e-9)
    assert float(ac.path_loss_db(1000.0, 25.0, 2.0)) == pytest.approx(60.0 + a, abs=1e-9)
    # Doubling the distance adds m * 10 lg 2 plus the extra absorption.
    d1, d2 = ac.path_loss_db(np.array([400.0, 800.0]), 25.0, 1.5)
    assert d2 - d1 == pytest.approx(15.0 * np.log10(2.0) + 0.4 * a, abs=1e-9)


def test_path_loss_monotone_in_distance():
    d = np.geomspace(1.0, 1e4, 50)
    assert np.all(np.diff(ac.path_loss_db(d, 25.0)) > 0)


@pytest.mark.parametrize("wind, n_w, n_u", [(0.0, 21.77, 22.31), (5.0, 38.54, 38.55)])
def test_noise_components_and_total(wind, n_w, n_u):
    turbulence, shipping, wind_db, thermal = ac.noise_components_db(25.0, shipping=0.5, wind_mps=wind)
    assert float(turbulence) == pytest.approx(-24.94, abs=0.01)
    assert float(shipping) == pytest.approx(-7.56, abs=0.01)
    assert float(thermal) == pytest.approx(12.96, abs=0.01)
    assert float(wind_db) == pytest.approx(n_w, abs=0.01)
    assert float(ac.noise_psd_db(25.0, shipping=0.5, wind_mps=wind)) == pytest.approx(n_u, abs=0.01)


def test_noise_adds_in_power_not_in_db():
    parts = ac.noise_components_db(25.0, 0.5, 0.0)
    total = float(ac.noise_psd_db(25.0, 0.5, 0.0))
    # Larger than the loudest component, far below the sum of the dB values.
    assert max(float(p) for p in parts) < total < max(float(p) for p in parts) + 10 * np.log10(4)
    assert total != pytest.approx(sum(float(p) for p in parts), abs=1.0)


def test_noise_broadcasts_over_frequency():
    f = np.array([[1.0, 10.0], [25.0, 50.0]])
    parts = ac.noise_components_db(f, 0.5, 0.0)
    assert all(np.shape(p) == f.shape for p in parts)
    total = ac.noise_psd_db(f, 0.5, 0.0)
    assert total.shape == f.shape
    assert float(total[1, 0]) == pytest.approx(22.31, abs=0.01)


@pytest.mark.parametrize("power, level", [(0.1, 160.8), (0.2, 163.8), (1.0, 170.8), (10.0, 180.8)])
def test_source_level(power, level):
    assert float(ac.source_level_db(power)) == pytest.approx(level, abs=0.02)


def test_source_level_broadcasts():
    out = ac.source_level_db(np.array([0.1, 0.2, 1.0]))
    np.testing.assert_allclose(out, [160.8, 163.81, 170.8], atol=0.01)


def test_db_to_power():
    np.testing.assert_allclose(ac.db_to_power(np.array([0.0, 10.0, 20.0, -10.0])), [1, 10, 100, 0.1])
