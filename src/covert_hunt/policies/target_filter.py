"""A constant-velocity Kalman filter of the target's sensed position, for a guard that knows its
sensing noise (the world's ``sensing.target_noise``).

Without sensing noise the hunters' exponential velocity filter
(:func:`~covert_hunt.policies.base.target_velocity_step`) is all a guard needs: the position is
exact. With Gaussian noise of sigma metres on every sensed position, that filter differences
noisy positions (velocity noise ~ sqrt(2) sigma / T_d, 0.7 m/s for sigma = 10 m against the
target's 0.2 m/s top speed) and the guard takes the noisy position itself as the target's. This
filter weighs each measurement against the prediction instead: per axis the state (p, v),

    predict  x <- F x,  P <- F P F^T + Q,   F = [[1, T], [0, 1]],
    update   K = P H^T / (H P H^T + sigma^2),  x <- x + K (z - H x),  P <- (I - K H) P,  H = [1, 0],

with Q the discrete white-noise-acceleration model for an acceleration of standard deviation
``accel`` (the guard passes 1/16 of the target's acceleration limit, the least position error on
the evader's tracks, studies/target_filter_calibration.py: 7.3 m RMS against the measurements'
14.1 m for sigma = 10 m; a quarter gives 8.6 m):
Q = accel^2 [[T^4/4, T^3/2], [T^3/2, T^2]]. Both axes share P (the same measurement noise and
model); the state is (B, 2) positions and velocities. Unsensed decisions only predict.
"""

from __future__ import annotations

import numpy as np


class TargetKalman:
    """Filtered target position [m] and velocity [m/s], (B, 2) each, from noisy sensed positions."""

    def __init__(self, batch_size: int, decision_period: float, sigma: float, accel: float, max_speed: float):
        T = decision_period
        self.F = np.array([[1.0, T], [0.0, 1.0]])
        self.Q = accel ** 2 * np.array([[T ** 4 / 4, T ** 3 / 2], [T ** 3 / 2, T ** 2]])
        self.R = max(sigma, 1e-3) ** 2
        self.max_speed = max_speed
        self.pos = np.full((batch_size, 2), np.nan)
        self.vel = np.zeros((batch_size, 2))
        self.P = np.zeros((batch_size, 2, 2))

    def steady_prediction_std(self, ahead: int = 1, settle: int = 500) -> float:
        """The standard deviation [m] per axis of the position predicted ``ahead`` decisions from a
        track sensed every decision, once the filter has settled (the Riccati recursion iterated
        ``settle`` times): how far the target the guard scores against is from the true one,
        typically; ``ahead=0``, the filtered position's own (sigma = 10 m, the calibrated filter:
        5.2 m filtered, 6.1 m a decision ahead)."""
        P = np.diag([self.R, self.max_speed ** 2])                    # a track's start, as in step
        for _ in range(settle):
            P = self.F @ P @ self.F.T + self.Q                          # predict
            P = P - np.outer(P[:, 0] / (P[0, 0] + self.R), P[0])        # update
        for _ in range(ahead):
            P = self.F @ P @ self.F.T + self.Q
        return float(np.sqrt(P[0, 0]))

    def reset(self, mask: np.ndarray) -> None:
        self.pos[mask], self.vel[mask], self.P[mask] = np.nan, 0.0, 0.0

    def step(self, measured: np.ndarray, sensed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One decision: predict every track, correct the sensed ones with ``measured`` (B, 2).
        A track's first measurement starts it at that position with velocity 0 (variance: the
        target's top speed squared). Returns (position, velocity)."""
        started = np.isfinite(self.pos[:, 0])
        new = sensed & ~started
        self.pos[new], self.vel[new] = measured[new], 0.0
        self.P[new] = np.diag([self.R, self.max_speed ** 2])
        go = started  # tracks that existed before this decision: predict, then correct if sensed
        self.pos[go] += self.vel[go] * self.F[0, 1]
        self.P[go] = self.F @ self.P[go] @ self.F.T + self.Q
        fix = go & sensed
        if fix.any():
            P = self.P[fix]
            gain = P[:, :, 0] / (P[:, 0, 0] + self.R)[:, None]                  # (b, 2): position, velocity
            innovation = measured[fix] - self.pos[fix]                           # (b, 2) per axis
            self.pos[fix] += gain[:, :1] * innovation
            self.vel[fix] += gain[:, 1:] * innovation
            self.P[fix] = P - gain[:, :, None] * P[:, None, 0, :]                # (I - K H) P
        speed = np.linalg.norm(self.vel, axis=-1, keepdims=True)
        self.vel *= np.minimum(1.0, self.max_speed / np.maximum(speed, 1e-12))
        return self.pos.copy(), self.vel.copy()
