"""Vehicle dynamics (eq. 1-2) and the autopilot: limits, turns, integration error, current."""

import math

import numpy as np
import pytest
from hypothesis import Phase, example, given, settings
from hypothesis import strategies as st

from covert_hunt.config import DynamicsConfig
from covert_hunt.physics.dynamics import (
    PSI,
    PSI_REF,
    STATE_DIM,
    U,
    V,
    VehicleDynamics,
    X,
    Y,
    ground_velocity,
    mass_matrix,
    water_speed,
)

DECISION = 20.0
# (vmax, amax): hunter, target (MODEL.md, "AUV dynamics").
VMAX = np.array([0.3, 0.2])
AMAX = np.array([0.01, 0.02])


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def _rest_states(heading=0.0, n=2):
    s = np.zeros((n, STATE_DIM))
    s[:, PSI] = heading
    s[:, PSI_REF] = heading
    return s


commands_strategy = st.lists(
    st.tuples(st.floats(-math.pi, math.pi), st.floats(0.0, 1.0),
              st.floats(-math.pi, math.pi), st.floats(0.0, 1.0)),
    min_size=2, max_size=8)


def _drive(commands, heading, current_speed, current_dir):
    """Hunter (row 0) and target (row 1) under ``commands``, one per 20 s decision.

    Integrates each decision in one call and, separately, in 1 s calls, recording the
    through-water speed and the 1 s finite-difference inertial acceleration of the latter.
    """
    dyn = VehicleDynamics(DynamicsConfig())
    current = current_speed * np.array([[math.cos(current_dir), math.sin(current_dir)]] * 2)
    fine = _rest_states(heading)
    coarse = fine.copy()
    speeds, accels = [], []
    prev_vel = ground_velocity(fine, current)
    for th_h, fr_h, th_t, fr_t in commands:
        cmd = np.array([[th_h, fr_h * VMAX[0]], [th_t, fr_t * VMAX[1]]])
        dyn.advance(coarse, cmd, VMAX, AMAX, current, DECISION)
        for _ in range(int(DECISION)):
            dyn.advance(fine, cmd, VMAX, AMAX, current, 1.0)
            assert np.all(np.isfinite(fine))
            vel = ground_velocity(fine, current)
            speeds.append(water_speed(fine))
            accels.append(np.linalg.norm(vel - prev_vel, axis=-1) / 1.0)
            prev_vel = vel
    return fine, coarse, np.array(speeds), np.array(accels)


_given = given(commands=commands_strategy, heading=st.floats(-math.pi, math.pi),
               current_speed=st.floats(0.0, 0.1), current_dir=st.floats(-math.pi, math.pi))


@settings(max_examples=25, deadline=None, database=None)
@_given
def test_random_commands_respect_speed_limit(commands, heading, current_speed, current_dir):
    fine, coarse, speeds, _ = _drive(commands, heading, current_speed, current_dir)
    # Through-water speed: the reference is capped at V_max; 2 % allows the autopilot's overshoot
    # (an exhaustive grid of 3-decision extreme commands peaks at 1.017 V_max for the target).
    assert np.all(speeds <= VMAX * 1.02), speeds.max(axis=0)
    # Advancing 1 s at a time is the same integration as one 20 s call (same dt).
    np.testing.assert_allclose(fine[:, [X, Y, U, V]], coarse[:, [X, Y, U, V]], atol=1e-6)
    assert np.all(np.abs(_wrap(fine[:, PSI] - coarse[:, PSI])) < 1e-6)


@settings(max_examples=25, deadline=None, database=None,
          phases=[Phase.explicit, Phase.reuse, Phase.generate])  # no shrinking: keeps it fast
@example(commands=[(2.0, 0.25, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0)], heading=0.0, current_speed=0.0,
         current_dir=0.0)
@_given
def test_random_commands_respect_acceleration_limit(commands, heading, current_speed, current_dir):
    _, _, _, accels = _drive(commands, heading, current_speed, current_dir)
    # Inertial acceleration: the reference is capped at 0.9 a_max and MODEL.md reports the closed
    # loop at 0.95 a_max; tolerance 10 % over a_max (a 1 s finite difference only smooths peaks).
    assert np.all(accels <= AMAX * 1.1), accels.max(axis=0)


@pytest.mark.parametrize("vmax, amax, limit_s", [(0.3, 0.01, 70.0), (0.2, 0.02, 30.0)])
def test_ninety_degree_turn_settles(vmax, amax, limit_s):
    dyn = VehicleDynamics(DynamicsConfig())
    s = _rest_states(0.0, n=1)
    zero = np.zeros((1, 2))
    dyn.advance(s, np.array([[0.0, vmax]]), vmax, amax, zero, 600.0)
    assert water_speed(s)[0] == pytest.approx(vmax, rel=0.01)
    errors = []
    for _ in range(300):
        dyn.advance(s, np.array([[math.pi / 2, vmax]]), vmax, amax, zero, 1.0)
        errors.append(abs(_wrap(s[0, PSI] - math.pi / 2)))
    errors = np.degrees(errors)
    outside = np.flatnonzero(errors > 5.0)
    settle = 0.0 if outside.size == 0 else float(outside[-1] + 2)  # first second after the last miss
    assert 0 < settle < limit_s
    # The turn is a real manoeuvre, not a jump: after 5 s it is still far from done.
    assert errors[4] > 45.0
    # Speed is held through the turn (to within the acceleration budget).
    assert water_speed(s)[0] == pytest.approx(vmax, rel=0.02)


def test_integration_step_convergence():
    rng = np.random.default_rng(123)
    cmds = np.stack([rng.uniform(-math.pi, math.pi, (60, 2)), rng.uniform(0, 1, (60, 2)) * VMAX], -1)
    ends = []
    for dt in (0.5, 0.05):
        dyn = VehicleDynamics(DynamicsConfig(dt=dt))
        s = _rest_states(0.3)
        for k in range(60):
            dyn.advance(s, cmds[k], VMAX, AMAX, np.zeros((2, 2)), DECISION)
        ends.append(s.copy())
    coarse, fine = ends
    assert DynamicsConfig().dt == 0.5
    gap = np.linalg.norm(coarse[:, [X, Y]] - fine[:, [X, Y]], axis=-1)
    assert np.all(gap < 0.1), gap
    # The vehicles did travel (hundreds of metres), so the check is not vacuous.
    assert np.all(np.linalg.norm(fine[:, [X, Y]], axis=-1) > 20.0)


def test_mass_matrix_matches_model():
    expected = np.array([[31.41, 0.0, 0.0], [0.0, 65.98, -1.93], [0.0, -1.93, 8.33]])
    np.testing.assert_allclose(mass_matrix(DynamicsConfig()), expected, atol=0.005)


def test_constant_current_drift_at_zero_speed():
    dyn = VehicleDynamics(DynamicsConfig())
    s = _rest_states(0.0, n=1)
    s[0, X], s[0, Y] = 100.0, 200.0
    current = np.array([[0.05, 0.0]])
    t = 0.0
    for duration in (20.0, 100.0, 880.0):
        dyn.advance(s, np.array([[0.0, 0.0]]), 0.3, 0.01, current, duration)
        t += duration
        assert s[0, X] == pytest.approx(100.0 + 0.05 * t, abs=1e-9)
        assert s[0, Y] == pytest.approx(200.0, abs=1e-9)
    assert water_speed(s)[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(ground_velocity(s, current), current, atol=1e-12)


def test_speed_limit_applies_through_water_with_current():
    dyn = VehicleDynamics(DynamicsConfig())
    s = _rest_states(0.0, n=1)
    current = np.array([[0.05, 0.0]])
    # Asked for more than V_max downstream: through-water speed stays at V_max, ground speed adds.
    dyn.advance(s, np.array([[0.0, 1.0]]), 0.3, 0.01, current, 600.0)
    assert water_speed(s)[0] == pytest.approx(0.3, rel=0.01)
    assert np.linalg.norm(ground_velocity(s, current)[0]) == pytest.approx(0.35, rel=0.01)


def test_inactive_vehicles_do_not_move():
    dyn = VehicleDynamics(DynamicsConfig())
    s = _rest_states(0.0)
    s[:, U] = 0.2
    before = s.copy()
    dyn.advance(s, np.array([[1.0, 0.3], [1.0, 0.2]]), VMAX, AMAX, np.full((2, 2), 0.05), 20.0,
                active=np.array([False, True]))
    np.testing.assert_array_equal(s[0], before[0])
    assert not np.allclose(s[1], before[1])


def test_batched_leading_shape_matches_flat():
    rng = np.random.default_rng(4)
    dyn = VehicleDynamics(DynamicsConfig())
    s = np.zeros((3, 2, STATE_DIM))
    s[..., PSI] = s[..., PSI_REF] = rng.uniform(-math.pi, math.pi, (3, 2))
    cmd = np.stack([rng.uniform(-math.pi, math.pi, (3, 2)), rng.uniform(0, 0.2, (3, 2))], -1)
    flat = s.reshape(-1, STATE_DIM).copy()
    dyn.advance(s, cmd, VMAX, AMAX, np.zeros((3, 2, 2)), 40.0)
    dyn.advance(flat, cmd.reshape(-1, 2), np.tile(VMAX, 3), np.tile(AMAX, 3), np.zeros((6, 2)), 40.0)
    np.testing.assert_allclose(s.reshape(-1, STATE_DIM), flat, rtol=0, atol=1e-12)
    assert np.any(s[..., X] != 0)


def test_kernel_lanes_do_not_change_a_vehicles_arithmetic():
    """37 vehicles (three SIMD chunks, the last partly idle) integrated together end bit for bit
    where each one integrated alone ends: the batch-equals-single guarantee at its root."""
    rng = np.random.default_rng(4)
    n = 37
    dyn = VehicleDynamics(DynamicsConfig())
    states = _rest_states(n=n)
    states[:, X:Y + 1] = rng.uniform(0, 1000, (n, 2))
    states[:, PSI] = states[:, PSI_REF] = rng.uniform(-np.pi, np.pi, n)
    vmax, amax = np.where(np.arange(n) % 4 == 3, 0.2, 0.3), np.where(np.arange(n) % 4 == 3, 0.02, 0.01)
    current = rng.normal(0.0, 0.03, (n, 2))
    alone = states.copy()
    for _ in range(5):
        commands = np.stack([rng.uniform(-4, 4, n), rng.uniform(0, 0.35, n)], -1)
        dyn.advance(states, commands, vmax, amax, current, DECISION)
        for i in range(n):
            dyn.advance(alone[i:i + 1], commands[i:i + 1], vmax[i:i + 1], amax[i:i + 1], current[i:i + 1], DECISION)
    np.testing.assert_array_equal(states, alone)


def test_vectorisable_sincos_matches_libm():
    import numba

    from covert_hunt.physics.dynamics import _sincos

    sincos = numba.njit(lambda a: _sincos(a))
    for a in np.linspace(-40.0, 40.0, 4001):
        s, c = sincos(a)
        assert abs(s - math.sin(a)) <= 2.3e-16 and abs(c - math.cos(a)) <= 2.3e-16
