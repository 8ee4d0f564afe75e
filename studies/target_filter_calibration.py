"""Calibrate the guard's Kalman filter on a dataset's target tracks (no simulation).

    python studies/target_filter_calibration.py data/mixed.h5 --sigma 10 --sensors 1 3

The guard's constant-velocity Kalman filter (:mod:`covert_hunt.policies.target_filter`) models the
target's acceleration as white noise of one typical size. Too large and it follows every noisy
measurement; too small and it lags the target's turns. This replays every episode's true target
track (``positions[:, M]`` of the dataset, the evader the hunters chase), adds Gaussian noise of
``sigma`` / sqrt(k) metres (k fused measurements a decision, the world's ``sensing.target_sensors``), and
prints the filter's position error against the truth for a range of accelerations, given as
fractions of the target's acceleration limit (the guard's ``KALMAN_ACCEL_FRACTION``). Decisions
before the 20th of an episode (the filter's start-up) are left out.

docs/log/guard.md quotes its figures (the guard's default, 1/16, is the least error on the mixed tier).
"""

from __future__ import annotations

import argparse

import h5py
import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.policies.guard_config import KALMAN_ACCEL_FRACTION
from covert_hunt.policies.target_filter import TargetKalman

FRACTIONS = (1 / 64, 1 / 32, 1 / 24, 1 / 16, 1 / 12, 1 / 8, 1 / 4)
START_UP = 20


def tracks(path: str) -> np.ndarray:
    """Every episode's target track (T, B, 2) [m], NaN after the episode's end."""
    with h5py.File(path, "r") as f:
        M = f["actions"].shape[1]
        pos = f["positions"][:, M]
        starts, lengths = f["episodes/starts"][:], f["episodes/lengths"][:]
    out = np.full((lengths.max(), len(starts), 2), np.nan)
    for b, (s, n) in enumerate(zip(starts, lengths, strict=True)):
        out[:n, b] = pos[s:s + n]
    return out


def position_error(track: np.ndarray, sigma: float, accel: float, cfg: EnvConfig, seed: int = 0) -> np.ndarray:
    """The filter's position errors [m] on ``track`` (T, B, 2) measured with noise ``sigma``."""
    w = cfg.world
    T, B, _ = track.shape
    kf = TargetKalman(B, w.decision_period, sigma, accel, w.target_max_speed)
    rng = np.random.default_rng(seed)
    errors = []
    for t in range(T):
        live = np.isfinite(track[t, :, 0])
        measured = np.where(live[:, None], track[t], 0.0) + rng.normal(0.0, sigma, (B, 2))
        estimate, _ = kf.step(measured, live)
        if t >= START_UP:
            errors.append(np.linalg.norm(estimate - track[t], axis=-1)[live])
    return np.concatenate(errors)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", help="an HDF5 dataset (covert-hunt collect)")
    parser.add_argument("--sigma", type=float, default=10.0, help="noise of one measurement [m]")
    parser.add_argument("--sensors", type=int, nargs="+", default=[1], help="measurements fused a decision")
    args = parser.parse_args()
    cfg = EnvConfig()
    track = tracks(args.dataset)
    print(f"{track.shape[1]} target tracks; the guard's default fraction: 1/{round(1 / KALMAN_ACCEL_FRACTION)}")
    for k in args.sensors:
        sigma = args.sigma / np.sqrt(k)
        raw = np.sqrt(2.0) * sigma
        print(f"\nsigma {args.sigma:g} m, {k} measurement(s) a decision: the measurement's RMS error {raw:.2f} m")
        print("| acceleration (of the limit) | m/s^2 | RMS error [m] | 90th percentile [m] |")
        print("|---|---|---|---|")
        for fraction in FRACTIONS:
            accel = cfg.world.target_max_accel * fraction
            e = position_error(track, sigma, accel, cfg)
            rms, p90 = np.sqrt(np.mean(e ** 2)), np.quantile(e, 0.9)
            print(f"| 1/{round(1 / fraction)} | {accel:.5f} | {rms:.2f} | {p90:.2f} |")


if __name__ == "__main__":
    main()
