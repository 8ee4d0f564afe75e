"""Covert communication at the eavesdropping target (eq. 6-11).

The target listens to each transmitter's TDMA slot with a radiometer (eq. 7). In-band noise
at the target is the ambient noise over the receiver band plus the hunters' jammer, a white
Gaussian source attenuated by the same path loss, so in linear uPa^2

    beta_T = 10^((SL_S - TL(d_s))/10) / (10^((N_u + 10 lg B)/10) + 10^((SL_j - TL(d_j))/10)).

(The paper's N_T = N_u + N_j adds a PSD to a power; this is the consistent form.)
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import optimize, special

from covert_hunt.physics.acoustics import db_to_power, noise_psd_db, path_loss_db, source_level_db


def ambient_noise_power(f_khz, bandwidth_hz, shipping=0.5, wind_mps=0.0):
    """In-band ambient noise power N_u * B in uPa^2."""
    return db_to_power(noise_psd_db(f_khz, shipping, wind_mps) + 10.0 * np.log10(bandwidth_hz))


@functools.lru_cache(maxsize=256)
def _ambient_noise_power_of(f_khz: float, bandwidth_hz: float, shipping: float, wind_mps: float) -> float:
    return float(ambient_noise_power(f_khz, bandwidth_hz, shipping, wind_mps))


def noise_at_target(jammer_distance_m, *, f_khz=25.0, spreading=1.5, bandwidth_hz=5000.0,
                    shipping=0.5, wind_mps=0.0, jammer_power_w=0.2):
    """Total Gaussian noise power N_T at the target in uPa^2: ambient plus received jamming."""
    try:  # the simulator asks every step with the same scalar channel: compute its noise once
        ambient = _ambient_noise_power_of(f_khz, bandwidth_hz, shipping, wind_mps)
    except TypeError:  # arrays (unhashable)
        ambient = ambient_noise_power(f_khz, bandwidth_hz, shipping, wind_mps)
    if jammer_power_w <= 0:
        return ambient + np.zeros_like(np.asarray(jammer_distance_m, dtype=float))
    jam = db_to_power(source_level_db(jammer_power_w)
                      - path_loss_db(jammer_distance_m, f_khz, spreading))
    return ambient + jam


def snr_at_target(tx_distance_m, jammer_distance_m, *, f_khz=25.0, spreading=1.5,
                  bandwidth_hz=5000.0, shipping=0.5, wind_mps=0.0, tx_power_w=0.1,
                  jammer_power_w=0.2):
    """beta_T of eq. 8: received signal power over total noise power N_T at the target."""
    signal = db_to_power(source_level_db(tx_power_w) - path_loss_db(tx_distance_m, f_khz, spreading))
    noise = noise_at_target(jammer_distance_m, f_khz=f_khz, spreading=spreading,
                            bandwidth_hz=bandwidth_hz, shipping=shipping, wind_mps=wind_mps,
                            jammer_power_w=jammer_power_w)
    return signal / noise


def kl_divergence(beta, channel_uses=1):
    """D(Q_0 || Q_1) = L/2 [ln(1 + beta) - beta / (1 + beta)] in nats (eq. 10-11)."""
    beta = np.asarray(beta, dtype=float)
    return 0.5 * channel_uses * (np.log1p(beta) - beta / (1.0 + beta))


def covert_bound(epsilon):
    """Right-hand side 2 eps^2 of the covert constraint (eq. 10-11)."""
    return 2.0 * epsilon**2


def max_covert_beta(epsilon, channel_uses=1):
    """Largest beta with D(beta, L) <= 2 eps^2 (D increases in beta, so a root finder suffices)."""
    bound = covert_bound(epsilon)
    return optimize.brentq(lambda b: kl_divergence(b, channel_uses) - bound, 1e-12, 1e6,
                           xtol=1e-14)


def detection_threshold(noise_power, beta):
    """Optimal radiometer threshold alpha* = N_T (1 + 1/beta) ln(1 + beta) (eq. 8).

    At beta -> 0 the threshold tends to N_T.
    """
    beta = np.asarray(beta, dtype=float)
    safe = np.where(beta > 1e-12, beta, 1.0)
    factor = np.where(beta > 1e-12, (1.0 + 1.0 / safe) * np.log1p(safe), 1.0)
    return np.asarray(noise_power, dtype=float) * factor


def radiometer_statistic(rng: np.random.Generator, noise_power, beta, channel_uses, transmitting=True):
    """Draw the target's average received power Y (eq. 7).

    Y = N_T chi^2_L / L under H_0 and N_T (1 + beta) chi^2_L / L under H_1: the energy of L
    real Gaussian samples.
    """
    shape = np.broadcast_shapes(np.shape(noise_power), np.shape(beta))
    return radiometer_from_chi2(rng.chisquare(channel_uses, size=shape) / channel_uses,
                                noise_power, beta, transmitting)


def radiometer_from_chi2(chi2_over_l, noise_power, beta, transmitting=True):
    """Y of eq. 7 from given chi^2_L / L draws (the simulator pre-draws them per episode)."""
    gain = np.where(transmitting, 1.0 + np.asarray(beta, dtype=float), 1.0)
    return np.asarray(noise_power, dtype=float) * gain * chi2_over_l


def radiometer_decides_h1(y, noise_power, beta):
    """The target's decision (eq. 7): H_1 ("hunters are talking") when Y > alpha*."""
    return np.asarray(y) > detection_threshold(noise_power, beta)


def log_likelihood_ratio(y, noise_power, beta, channel_uses=1):
    """ln q_1(Y) / q_0(Y) of one radiometer reading (eq. 7): (L/2)[(Y/N_T) beta/(1+beta) - ln(1+beta)].

    Its mean is D(Q_1||Q_0) = (L/2)[beta - ln(1+beta)] under H_1 and -D(Q_0||Q_1) under H_0, so a
    sequential test on it detects at a rate set by the per-step KL that eq. 11 bounds.
    """
    beta = np.asarray(beta, dtype=float)
    ratio = np.asarray(y, dtype=float) / np.asarray(noise_power, dtype=float)
    return 0.5 * channel_uses * (ratio * beta / (1.0 + beta) - np.log1p(beta))


def error_probabilities(beta, channel_uses=1):
    """Exact (P_FA, P_MD) of the radiometer with threshold alpha* (chi-square tails)."""
    beta = np.asarray(beta, dtype=float)
    ratio = detection_threshold(1.0, beta)
    half = 0.5 * channel_uses
    p_fa = special.gammaincc(half, half * ratio)
    p_md = special.gammainc(half, half * ratio / (1.0 + beta))
    return p_fa, p_md
