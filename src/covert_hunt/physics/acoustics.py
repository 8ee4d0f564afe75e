"""Underwater acoustic channel: Thorp absorption, spreading loss, ambient noise (eq. 3-5).

Conventions (``docs/model.md``): every level is in dB; powers add in linear units, never in
dB. The spreading term uses metres re 1 m and the absorption term kilometres, as ns-3's
``UanPropModelThorp`` does: 10 lg A(d, f) = m * 10 lg(d / 1 m) + (d / 1 km) * a(f).
"""

from __future__ import annotations

import numpy as np

#: Source level of a 1 W omnidirectional projector, dB re 1 uPa @ 1 m (DOSITS).
SOURCE_LEVEL_1W_DB = 170.8


def thorp_absorption_db_per_km(f_khz):
    """Thorp's absorption coefficient 10 lg a(f) in dB/km, f in kHz (eq. 4)."""
    f2 = np.square(np.asarray(f_khz, dtype=float))
    return 3.3e-3 + 0.11 * f2 / (1.0 + f2) + 44.0 * f2 / (4100.0 + f2) + 3.0e-4 * f2


def path_loss_db(distance_m, f_khz, spreading=1.5):
    """Transmission loss 10 lg A(d, f) in dB (eq. 3).

    Distances under 1 m are evaluated at 1 m: the spreading law is referenced to 1 m and has
    no meaning inside the projector's near field.
    """
    d = np.maximum(np.asarray(distance_m, dtype=float), 1.0)
    return spreading * 10.0 * np.log10(d) + d / 1000.0 * thorp_absorption_db_per_km(f_khz)


def noise_components_db(f_khz, shipping=0.5, wind_mps=0.0):
    """Turbulence, shipping, wind and thermal noise PSDs in dB re uPa^2/Hz (eq. 5)."""
    f = np.asarray(f_khz, dtype=float)
    lf = np.log10(f)
    turbulence = 17.0 - 30.0 * lf
    ship = 40.0 + 20.0 * (shipping - 0.5) + 26.0 * lf - 60.0 * np.log10(f + 0.03)
    wind = 50.0 + 7.5 * np.sqrt(wind_mps) + 20.0 * lf - 40.0 * np.log10(f + 0.4)
    thermal = -15.0 + 20.0 * lf
    return turbulence, ship, wind, thermal


def noise_psd_db(f_khz, shipping=0.5, wind_mps=0.0):
    """Total ambient noise PSD N_u(f) in dB re uPa^2/Hz: the four sources summed in power."""
    parts = noise_components_db(f_khz, shipping, wind_mps)
    return 10.0 * np.log10(sum(db_to_power(p) for p in parts))


def source_level_db(power_w):
    """Source level SL = 170.8 + 10 lg(P / 1 W) dB re uPa @ 1 m of an ideal projector."""
    return SOURCE_LEVEL_1W_DB + 10.0 * np.log10(np.asarray(power_w, dtype=float))


def db_to_power(level_db):
    """10^(L/10): a level in dB to linear power units."""
    return np.power(10.0, np.asarray(level_db, dtype=float) / 10.0)
