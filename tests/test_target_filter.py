"""The guard's Kalman filter of a noisily sensed target: better than the raw measurements."""

import numpy as np
import pytest

from covert_hunt.policies.target_filter import TargetKalman


def track(sigma, turn_every=None, decisions=200, episodes=400, seed=0):
    """A target at 0.15 m/s (reversing every ``turn_every`` decisions), sensed with noise sigma;
    returns the filter's and the raw measurements' position errors and the velocity error [m, m/s]."""
    rng = np.random.default_rng(seed)
    kf = TargetKalman(episodes, decision_period=20.0, sigma=sigma, accel=0.005, max_speed=0.2)
    pos = rng.uniform(200, 1000, (episodes, 2))
    angle = rng.uniform(-np.pi, np.pi, episodes)
    vel = 0.15 * np.stack([np.cos(angle), np.sin(angle)], -1)
    errs, raws, verrs = [], [], []
    for t in range(decisions):
        if turn_every and t and t % turn_every == 0:
            vel = -vel
        pos = pos + vel * 20.0
        z = pos + rng.normal(0.0, sigma, pos.shape)
        est, v = kf.step(z, np.ones(episodes, bool))
        if t >= 20:  # past the filter's start-up
            errs.append(np.linalg.norm(est - pos, axis=-1))
            raws.append(np.linalg.norm(z - pos, axis=-1))
            verrs.append(np.linalg.norm(v - vel, axis=-1))
    return np.sqrt(np.mean(np.square(errs))), np.sqrt(np.mean(np.square(raws))), np.sqrt(np.mean(np.square(verrs)))


def test_a_steady_target_is_located_better_than_the_measurements_and_its_velocity_found():
    est, raw, vel = track(sigma=10.0)
    assert est < 0.7 * raw          # a straight track: the model predicts it, measurements average (8.6 / 14.2 m)
    assert vel < 0.15               # m/s (0.11), against ~0.7 m/s for differenced measurements


def test_a_reversing_target_is_still_tracked_within_the_measurement_noise():
    est, raw, _ = track(sigma=10.0, turn_every=15)
    assert est < raw


def test_an_unsensed_target_is_dead_reckoned_and_an_unseen_one_stays_unknown():
    kf = TargetKalman(2, decision_period=20.0, sigma=5.0, accel=0.02, max_speed=0.2)
    for t in range(30):
        kf.step(np.array([[100.0 + 2.0 * t, 50.0], [0.0, 0.0]]), np.array([True, False]))
    before = kf.pos[0].copy()
    pos, vel = kf.step(np.full((2, 2), np.nan), np.array([False, False]))
    np.testing.assert_allclose(pos[0], before + 20.0 * vel[0])
    np.testing.assert_allclose(vel[0], [0.1, 0.0], atol=0.01)
    assert np.isnan(pos[1]).all()


def test_the_settled_prediction_error_is_what_the_filter_makes_on_its_own_model():
    """steady_prediction_std, the guard's target_sigmas scale, against the measured one-decision
    prediction error (per axis) on tracks that follow the filter's model: white-noise acceleration."""
    sigma, accel, T, n = 10.0, 0.00125, 20.0, 2000
    rng = np.random.default_rng(0)
    kf = TargetKalman(n, decision_period=T, sigma=sigma, accel=accel, max_speed=100.0)  # no speed cap
    pos, vel = rng.uniform(200, 1000, (n, 2)), np.zeros((n, 2))
    errors = []
    for t in range(150):
        est, v = kf.step(pos + rng.normal(0.0, sigma, pos.shape), np.ones(n, bool))
        a = rng.normal(0.0, accel, (n, 2))
        pos, vel = pos + vel * T + a * T ** 2 / 2, vel + a * T
        if t >= 50:
            errors.append(est + v * T - pos)
    measured = np.sqrt(np.mean(np.square(errors)))
    assert kf.steady_prediction_std() == pytest.approx(measured, rel=0.05)
