"""Batched 3-DOF Fossen maneuvering model with a heading/speed autopilot (eq. 1-2).

Per vehicle the closed-loop state is ``[x, y, psi, u, v, r, psi_ref, u_ref]``:

* kinematics (eq. 2 plus an irrotational current): eta' = R(psi) nu_r + v_c;
* kinetics (eq. 1, G = 0 at neutral buoyancy, tau = [X, 0, N], underactuated in sway):
  M nu_r' + C(nu_r) nu_r + D(nu_r) nu_r = tau, with M and C including added mass;
* reference model: the commanded heading theta and through-water speed v of eq. 15 are
  filtered into (psi_ref, u_ref) whose inertial acceleration [u_ref', u_ref r_ref] is capped at
  ``accel_margin * a_max`` and whose speed is capped at V_max, so the vehicle respects the paper's
  speed and acceleration limits;
* autopilot: feedback linearisation of surge and yaw (the sway-yaw coupling of M solved
  exactly) plus PD on the reference, with the thrust X and moment N saturated.

The controller is part of the ODE, so the RK4 error is purely integration error (measured in
``docs/model.md``). The kernel is compiled by numba; ``NUMBA_DISABLE_JIT=1`` runs the very same
code as plain Python.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from covert_hunt.config import DynamicsConfig

STATE_DIM = 8
X, Y, PSI, U, V, R, PSI_REF, U_REF = range(STATE_DIM)

# Gain of the reference filter: large enough that the acceleration cap, not the filter, sets
# how fast the reference moves.
_REF_GAIN = 0.5


def model_parameters(cfg: DynamicsConfig) -> np.ndarray:
    """Pack the vehicle model and autopilot into the flat array the kernel reads."""
    m11 = cfg.mass - cfg.x_udot
    m22 = cfg.mass - cfg.y_vdot
    m23 = -cfg.y_rdot  # x_g = 0, so M[1, 2] = M[2, 1] = -Y_r'
    m33 = cfg.inertia_z - cfg.n_rdot
    w = cfg.heading_bandwidth
    return np.array([
        m11, m22, m23, m33,
        m11 / cfg.surge_time_constant, m22 / cfg.surge_time_constant, m33 / cfg.yaw_time_constant,
        cfg.x_uu, cfg.y_vv, cfg.n_rr, cfg.y_uv,
        cfg.max_force, cfg.max_moment, cfg.max_turn_rate, cfg.accel_margin,
        w * w, 2.0 * w, cfg.surge_gain,
    ])


def mass_matrix(cfg: DynamicsConfig) -> np.ndarray:
    """The 3x3 inertia matrix M (rigid body plus added mass) of eq. 1."""
    p = model_parameters(cfg)
    return np.array([[p[0], 0.0, 0.0], [0.0, p[1], p[2]], [0.0, p[2], p[3]]])


@numba.njit(cache=True)
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True, inline="always")
def _rates(s, theta_c, v_c, vmax, amax, cx, cy, p):
    """Time derivative of one vehicle's closed-loop state (an 8-tuple in, an 8-tuple out)."""
    m11, m22, m23, m33 = p[0], p[1], p[2], p[3]
    d11, d22, d33 = p[4], p[5], p[6]
    xuu, yvv, nrr, yuv = p[7], p[8], p[9], p[10]
    xmax, nmax, rmax, margin, kp, kd, ku = p[11], p[12], p[13], p[14], p[15], p[16], p[17]
    psi, u, v, r, psir, ur = s[2], s[3], s[4], s[5], s[6], s[7]

    # Reference model: turn and speed up as fast as the acceleration budget allows. The
    # centripetal term uses the larger of the reference's and the vehicle's speed, so a vehicle
    # still faster than its reference is not asked for a turn it cannot take within budget.
    rd = min(max(_REF_GAIN * _wrap(theta_c - psir), -rmax), rmax)
    at = _REF_GAIN * (min(v_c, vmax) - ur)
    budget = margin * amax
    norm = math.sqrt(at * at + (max(ur, u) * rd) ** 2)
    if norm > budget:
        at *= budget / norm
        rd *= budget / norm

    # Coriolis-centripetal plus damping forces f = C(nu) nu + D(nu) nu.
    f1 = -(m22 * v + m23 * r) * r + d11 * u - xuu * abs(u) * u
    f2 = m11 * u * r + (d22 - yvv * abs(v) - yuv * abs(u)) * v
    f3 = (m22 * v + m23 * r) * u - m11 * u * v + (d33 - nrr * abs(r)) * r

    # Feedback linearisation: choose X, N so that u' and r' follow the PD laws.
    du = at + ku * (ur - u)
    # What the vehicle's own turn (u r) leaves of the acceleration limit bounds its surge
    # acceleration: tracking errors must never be corrected faster than a_max allows.
    du_max = math.sqrt(max(amax * amax - (u * r) ** 2, 0.0))
    du = min(max(du, -du_max), du_max)
    dr = kp * _wrap(psir - psi) + kd * (rd - r)
    thrust = min(max(m11 * du + f1, -xmax), xmax)
    dv = (-f2 - m23 * dr) / m22
    moment = min(max(m23 * dv + m33 * dr + f3, -nmax), nmax)

    # M nu' = tau - f, with the sway-yaw block inverted in closed form.
    det = m22 * m33 - m23 * m23
    g3 = moment - f3
    c, sn = math.cos(psi), math.sin(psi)
    return (u * c - v * sn + cx, u * sn + v * c + cy, r, (thrust - f1) / m11,
            (-m33 * f2 - m23 * g3) / det, (m22 * g3 + m23 * f2) / det, rd, at)


@numba.njit(cache=True, inline="always")
def _axpy(s, k, h):
    return (s[0] + h * k[0], s[1] + h * k[1], s[2] + h * k[2], s[3] + h * k[3],
            s[4] + h * k[4], s[5] + h * k[5], s[6] + h * k[6], s[7] + h * k[7])


def _integrate(states, commands, vmax, amax, current, active, p, dt, substeps):
    for i in range(states.shape[0]):
        if not active[i]:
            continue
        th, vc, vm, am = commands[i, 0], commands[i, 1], vmax[i], amax[i]
        cx, cy = current[i, 0], current[i, 1]
        s = (states[i, 0], states[i, 1], states[i, 2], states[i, 3],
             states[i, 4], states[i, 5], states[i, 6], states[i, 7])
        for _ in range(substeps):
            k1 = _rates(s, th, vc, vm, am, cx, cy, p)
            k2 = _rates(_axpy(s, k1, 0.5 * dt), th, vc, vm, am, cx, cy, p)
            k3 = _rates(_axpy(s, k2, 0.5 * dt), th, vc, vm, am, cx, cy, p)
            k4 = _rates(_axpy(s, k3, dt), th, vc, vm, am, cx, cy, p)
            s = (s[0] + dt / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
                 s[1] + dt / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
                 s[2] + dt / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
                 s[3] + dt / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
                 s[4] + dt / 6.0 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
                 s[5] + dt / 6.0 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
                 s[6] + dt / 6.0 * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
                 s[7] + dt / 6.0 * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]))
        states[i, 0], states[i, 1], states[i, 2] = s[0], s[1], _wrap(s[2])
        states[i, 3], states[i, 4], states[i, 5] = s[3], s[4], s[5]
        states[i, 6], states[i, 7] = _wrap(s[6]), s[7]


# One thread: on this 2-vCPU machine a prange build measured slower (40 ms vs 29 ms for 4096
# vehicles x 40 substeps). fastmath lets LLVM reassociate: 20 % faster, same results to 1e-12 m.
_integrate_kernel = numba.njit(cache=True, fastmath=True)(_integrate)


@numba.njit(cache=True)
def _rates_array(state, theta_c, v_c, vmax, amax, cx, cy, p):
    s = (state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7])
    return np.array(_rates(s, theta_c, v_c, vmax, amax, cx, cy, p))


class VehicleDynamics:
    """RK4 integrator of many vehicles at once; arrays carry any leading batch shape."""

    def __init__(self, cfg: DynamicsConfig):
        self.cfg = cfg
        self.params = model_parameters(cfg)

    def advance(self, states, commands, vmax, amax, current, duration, active=None):
        """Advance ``states`` (..., 8) in place by ``duration`` seconds.

        ``commands`` (..., 2) hold (heading theta [rad], through-water speed v [m/s]), held
        constant; ``vmax``/``amax`` (...) are per-vehicle limits; ``current`` (..., 2) the water
        velocity [m/s]; ``active`` (...) masks vehicles that do not move (finished episodes).
        """
        lead = states.shape[:-1]
        flat = states.reshape(-1, STATE_DIM)
        substeps = int(round(duration / self.cfg.dt))
        if active is None:
            active = np.ones(lead, dtype=bool)
        _integrate_kernel(flat,
                   np.ascontiguousarray(np.broadcast_to(commands, lead + (2,)).reshape(-1, 2)),
                   np.ascontiguousarray(np.broadcast_to(vmax, lead).reshape(-1), dtype=float),
                   np.ascontiguousarray(np.broadcast_to(amax, lead).reshape(-1), dtype=float),
                   np.ascontiguousarray(np.broadcast_to(current, lead + (2,)).reshape(-1, 2)),
                   np.ascontiguousarray(np.broadcast_to(active, lead).reshape(-1)),
                   self.params, duration / substeps, substeps)
        if flat.base is not states and flat is not states:
            states[...] = flat.reshape(states.shape)
        return states

    def rates(self, state, command, vmax, amax, current=(0.0, 0.0)):
        """Closed-loop state derivative of one vehicle (for tests and analysis)."""
        return _rates_array(np.asarray(state, dtype=float), float(command[0]), float(command[1]),
                            float(vmax), float(amax), float(current[0]), float(current[1]), self.params)


def ground_velocity(states, current=None):
    """Inertial velocity (vx, vy) over ground of states (..., 8)."""
    psi, u, v = states[..., PSI], states[..., U], states[..., V]
    vel = np.stack([u * np.cos(psi) - v * np.sin(psi), u * np.sin(psi) + v * np.cos(psi)], -1)
    return vel if current is None else vel + current


def water_speed(states):
    """Through-water speed |nu_r| = sqrt(u^2 + v^2)."""
    return np.hypot(states[..., U], states[..., V])
