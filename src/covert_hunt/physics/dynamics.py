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
from typing import NamedTuple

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


# The kernel's floating-point contract: LLVM may fuse multiply-adds, use reciprocals, ignore
# NaN/inf and signed zeros, but never reassociate. Every vehicle gets the same arithmetic
# whatever lane of whatever batch it sits in, so a batch reproduces single runs bit for bit.
_FASTMATH = {"nnan", "ninf", "nsz", "contract", "arcp", "afn"}
_TWO_PI = 2.0 * math.pi
# Vehicles integrated side by side: one SIMD chunk. With a constant trip count LLVM turns the
# lane loop into whole vector instructions (4 doubles on AVX2), with no scalar remainder whose
# rounding could differ from the vector body's.
LANES = 16

# Taylor coefficients of sin and cos to order 17/16: on |r| <= pi/4 the truncation error is
# below 1e-17, under one rounding.
_SIN = (-1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880, -1.0 / 39916800, 1.0 / 6227020800,
        -1.0 / 1307674368000, 1.0 / 355687428096000)
_COS = (-1.0 / 2, 1.0 / 24, -1.0 / 720, 1.0 / 40320, -1.0 / 3628800, 1.0 / 479001600,
        -1.0 / 87178291200, 1.0 / 20922789888000)
# pi/2 split so that k * _PIO2_HI is exact for the quadrant counts k a heading ever reaches.
_PIO2_HI = 1.5707963267341256
_PIO2_LO = 6.077100506506192e-11


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _wrap(a):
    """Angle wrapped to [-pi, pi)."""
    return a - _TWO_PI * math.floor((a + math.pi) * (1.0 / _TWO_PI))


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _sincos(a):
    """(sin a, cos a) to within a couple of ulps of libm, in arithmetic LLVM can vectorise
    (numba has no vector libm without Intel's SVML)."""
    k = math.floor(a * (2.0 / math.pi) + 0.5)
    r = (a - k * _PIO2_HI) - k * _PIO2_LO
    r2 = r * r
    s0, s1, s2, s3, s4, s5, s6, s7 = _SIN
    c0, c1, c2, c3, c4, c5, c6, c7 = _COS
    sr = r + r * r2 * (s0 + r2 * (s1 + r2 * (s2 + r2 * (s3 + r2 * (s4 + r2 * (s5 + r2 * (s6 + r2 * s7)))))))
    cr = 1.0 + r2 * (c0 + r2 * (c1 + r2 * (c2 + r2 * (c3 + r2 * (c4 + r2 * (c5 + r2 * (c6 + r2 * c7)))))))
    q = k - 4.0 * math.floor(0.25 * k)          # quadrant 0..3
    sn = sr if q == 0.0 else (cr if q == 1.0 else (-sr if q == 2.0 else -cr))
    cs = cr if q == 0.0 else (-sr if q == 1.0 else (-cr if q == 2.0 else sr))
    return sn, cs


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _rates(psi, u, v, r, psir, ur, theta_c, v_c, vmax, amax, cx, cy, p):
    """Time derivative of one vehicle's closed-loop state (position does not enter it)."""
    m11, m22, m23, m33 = p[0], p[1], p[2], p[3]
    d11, d22, d33 = p[4], p[5], p[6]
    xuu, yvv, nrr, yuv = p[7], p[8], p[9], p[10]
    xmax, nmax, rmax, margin, kp, kd, ku = p[11], p[12], p[13], p[14], p[15], p[16], p[17]

    # Reference model: turn and speed up as fast as the acceleration budget allows. The
    # centripetal term uses the larger of the reference's and the vehicle's speed, so a vehicle
    # still faster than its reference is not asked for a turn it cannot take within budget.
    rd = min(max(_REF_GAIN * _wrap(theta_c - psir), -rmax), rmax)
    at = _REF_GAIN * (min(v_c, vmax) - ur)
    budget = margin * amax
    turn = max(ur, u) * rd
    norm = math.sqrt(at * at + turn * turn)
    scale = budget / norm if norm > budget else 1.0
    at *= scale
    rd *= scale

    # Coriolis-centripetal plus damping forces f = C(nu) nu + D(nu) nu.
    f1 = -(m22 * v + m23 * r) * r + d11 * u - xuu * abs(u) * u
    f2 = m11 * u * r + (d22 - yvv * abs(v) - yuv * abs(u)) * v
    f3 = (m22 * v + m23 * r) * u - m11 * u * v + (d33 - nrr * abs(r)) * r

    # Feedback linearisation: choose X, N so that u' and r' follow the PD laws.
    du = at + ku * (ur - u)
    # What the vehicle's own turn (u r) leaves of the acceleration limit bounds its surge
    # acceleration: tracking errors must never be corrected faster than a_max allows.
    centripetal = u * r
    du_max = math.sqrt(max(amax * amax - centripetal * centripetal, 0.0))
    du = min(max(du, -du_max), du_max)
    dr = kp * _wrap(psir - psi) + kd * (rd - r)
    thrust = min(max(m11 * du + f1, -xmax), xmax)
    dv = (-f2 - m23 * dr) / m22
    moment = min(max(m23 * dv + m33 * dr + f3, -nmax), nmax)

    # M nu' = tau - f, with the sway-yaw block inverted in closed form.
    det = m22 * m33 - m23 * m23
    g3 = moment - f3
    sn, c = _sincos(psi)
    return (u * c - v * sn + cx, u * sn + v * c + cy, r, (thrust - f1) / m11,
            (-m33 * f2 - m23 * g3) / det, (m22 * g3 + m23 * f2) / det, rd, at)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _stage(at, s, t, acc, weight, step, th, vc, vm, am, cx, cy, p):
    """One RK4 stage on every lane: k = f(at), acc += weight k, t = s + step k."""
    for j in range(LANES):
        k = _rates(at[2, j], at[3, j], at[4, j], at[5, j], at[6, j], at[7, j],
                   th[j], vc[j], vm[j], am[j], cx[j], cy[j], p)
        for q in range(8):
            acc[q, j] += weight * k[q]
            t[q, j] = s[q, j] + step * k[q]


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _remove_inward(s, j, nx, ny):
    """Inelastic contact: drop lane j's body velocity component along the inward normal (nx, ny)."""
    sn, c = _sincos(s[2, j])
    vx = s[3, j] * c - s[4, j] * sn
    vy = s[3, j] * sn + s[4, j] * c
    into = vx * nx + vy * ny
    if into < 0.0:
        vx -= into * nx
        vy -= into * ny
        s[3, j] = vx * c + vy * sn
        s[4, j] = -vx * sn + vy * c


@numba.njit(cache=True, inline="always")
def _episode_contacts(s, lo, group, hunters, rocks, size, min_sep, hitl, depthl, closest):
    """One pass of contacts for the episode in lanes lo .. lo+group-1 of a chunk, at one substep:
    hunters apart, then out of obstacles, then inside the walls; records each lane's contact and
    deepest penetration [m] and the episode's closest hunter pair [m] (before the pushes).

    Every contact is inelastic and pushes nobody along: a vehicle loses the component of its
    velocity that goes into what it touches (the other hunter, the rock, the wall) and is put
    back on the contact surface; two hunters each move half their overlap apart (at most half a
    substep's closing travel). So no vehicle is carried faster than it drives itself: a hunter
    that runs into a teammate stops closing in, it does not shove the teammate ahead of it."""
    for a in range(hunters):
        for b in range(a + 1, hunters):
            rx, ry = s[0, lo + a] - s[0, lo + b], s[1, lo + a] - s[1, lo + b]
            d = math.sqrt(rx * rx + ry * ry)
            closest = min(closest, d)
            if d < min_sep:
                ux, uy = (rx / d, ry / d) if d > 1e-9 else (-1.0, 0.0)
                half = 0.5 * (min_sep - d)
                s[0, lo + a] += half * ux
                s[1, lo + a] += half * uy
                s[0, lo + b] -= half * ux
                s[1, lo + b] -= half * uy
                _remove_inward(s, lo + a, ux, uy)      # a's motion toward b
                _remove_inward(s, lo + b, -ux, -uy)    # b's motion toward a
                hitl[lo + a] = hitl[lo + b] = True
    for v in range(group):
        j = lo + v
        for k in range(rocks.shape[0]):
            rx, ry = s[0, j] - rocks[k, 0], s[1, j] - rocks[k, 1]
            d = math.sqrt(rx * rx + ry * ry)
            if d < rocks[k, 2]:
                depthl[j] = max(depthl[j], rocks[k, 2] - d)
                d = max(d, 1e-9)
                nx, ny = rx / d, ry / d
                s[0, j], s[1, j] = rocks[k, 0] + nx * rocks[k, 2], rocks[k, 1] + ny * rocks[k, 2]
                _remove_inward(s, j, nx, ny)
                hitl[j] = True
        x, y = min(max(s[0, j], 0.0), size), min(max(s[1, j], 0.0), size)
        if x != s[0, j] or y != s[1, j]:
            depthl[j] = max(depthl[j], abs(x - s[0, j]), abs(y - s[1, j]))
            nx, ny = x - s[0, j], y - s[1, j]
            norm = math.sqrt(nx * nx + ny * ny)
            s[0, j], s[1, j] = x, y
            _remove_inward(s, j, nx / norm, ny / norm)
            hitl[j] = True
    return closest


def _integrate(states, commands, vmax, amax, current, active, p, dt, substeps,
               group, hunters, obstacles, size, min_sep, hit, depth, closest):
    """RK4 of every active vehicle, LANES at a time (one chunk per task, both cores).

    With ``size`` > 0 contacts are resolved after every substep, inside the integration: the
    vehicles come in episodes of ``group`` (the first ``hunters`` of each are hunters, kept
    ``min_sep`` apart), an episode's obstacles are ``obstacles[e]`` and the walls bound [0, size]^2;
    a chunk then holds LANES // group whole episodes. ``hit`` and ``depth`` (n,) receive each
    vehicle's contact and deepest penetration, ``closest`` (episodes,) each episode's closest
    hunter pair over the substeps. With ``size`` = 0 (free flight) ``group`` is 1 and the
    contact arguments are not read.
    """
    n = states.shape[0]
    h2, h6 = 0.5 * dt, dt / 6.0
    per_chunk = LANES // group                    # episodes per chunk
    used = per_chunk * group                      # lanes holding a vehicle
    contacts = size > 0.0
    for chunk in numba.prange((n // group + per_chunk - 1) // per_chunk):
        base = chunk * used
        s = np.zeros((8, LANES))
        t = np.zeros((8, LANES))
        acc = np.zeros((8, LANES))
        hitl, depthl = np.zeros(LANES, dtype=np.bool_), np.zeros(LANES)
        near = np.full(per_chunk, np.inf)
        # idle lanes (past the end, or finished episodes) integrate a vehicle at rest
        th, vc, cx, cy = np.zeros(LANES), np.zeros(LANES), np.zeros(LANES), np.zeros(LANES)
        vm, am = np.ones(LANES), np.ones(LANES)
        for j in range(used):
            i = base + j
            if i < n and active[i]:
                for q in range(8):
                    s[q, j] = states[i, q]
                th[j], vc[j], vm[j], am[j] = commands[i, 0], commands[i, 1], vmax[i], amax[i]
                cx[j], cy[j] = current[i, 0], current[i, 1]
        # Each stage on every lane before the next (t: the next stage's point, acc: the sum
        # k1 + 2 k2 + 2 k3 + k4), so that a stage's lane loop is one stretch of vector code.
        for _ in range(substeps):
            acc[:] = 0.0
            _stage(s, s, t, acc, 1.0, h2, th, vc, vm, am, cx, cy, p)   # k1 at s
            _stage(t, s, t, acc, 2.0, h2, th, vc, vm, am, cx, cy, p)   # k2 at s + h/2 k1
            _stage(t, s, t, acc, 2.0, dt, th, vc, vm, am, cx, cy, p)   # k3 at s + h/2 k2
            for j in range(LANES):                                     # k4 at s + h k3
                k = _rates(t[2, j], t[3, j], t[4, j], t[5, j], t[6, j], t[7, j],
                           th[j], vc[j], vm[j], am[j], cx[j], cy[j], p)
                for q in range(8):
                    s[q, j] += h6 * (acc[q, j] + k[q])
            if contacts:
                for e in range(per_chunk):
                    first = base + e * group
                    if first < n and active[first]:
                        near[e] = _episode_contacts(s, e * group, group, hunters, obstacles[first // group],
                                                    size, min_sep, hitl, depthl, near[e])
        for j in range(used):
            i = base + j
            if i < n and active[i]:
                states[i, X], states[i, Y], states[i, PSI] = s[0, j], s[1, j], _wrap(s[2, j])
                states[i, U], states[i, V], states[i, R] = s[3, j], s[4, j], s[5, j]
                states[i, PSI_REF], states[i, U_REF] = _wrap(s[6, j]), s[7, j]
                if contacts:
                    hit[i], depth[i] = hitl[j], depthl[j]
        if contacts:
            for e in range(per_chunk):
                if base + e * group < n:
                    closest[chunk * per_chunk + e] = near[e]


# One build for every batch size: each vehicle's arithmetic is then the same whatever its lane
# and batch. (Waking the pool costs little: 4 vehicles take ~18 us, as many as a scalar loop.)
_integrate_kernel = numba.njit(cache=True, parallel=True, fastmath=_FASTMATH)(_integrate)

_NO_OBSTACLES = np.zeros((1, 0, 3))
_NO_OBSTACLES.flags.writeable = False             # as every caller's obstacles (_read_only)
_NO_HIT, _NO_DEPTH = np.zeros(0, dtype=np.bool_), np.zeros(0)


@numba.njit(cache=True)
def _rates_array(state, theta_c, v_c, vmax, amax, cx, cy, p):
    return np.array(_rates(state[2], state[3], state[4], state[5], state[6], state[7],
                           theta_c, v_c, vmax, amax, cx, cy, p))


class Contacts(NamedTuple):
    """What :meth:`VehicleDynamics.advance_flat` needs to resolve contacts inside the integration:
    each episode's obstacles (E, K, 3) = (x, y, radius) (E episodes of n / E vehicles, the first
    ``hunters`` of each hunters), the arena side and the hunters' least separation [m]."""

    obstacles: np.ndarray
    hunters: int
    arena_size: float
    min_separation: float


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
        Inputs broadcast against the states' leading shape.
        """
        lead = states.shape[:-1]
        if active is None:
            active = np.ones(lead, dtype=bool)
        flat = states.reshape(-1, STATE_DIM)
        self.advance_flat(flat, _flat(commands, lead, 2), _flat(vmax, lead), _flat(amax, lead),
                          _flat(current, lead, 2), _flat(active, lead, dtype=bool), duration)
        if flat.base is not states and flat is not states:
            states[...] = flat.reshape(states.shape)
        return states

    def advance_flat(self, states, commands, vmax, amax, current, active, duration, contacts=None):
        """:meth:`advance` for C-contiguous (n, 8) states and per-vehicle inputs (n, 2) / (n,),
        without broadcasting: the simulator core's per-step path.

        ``contacts`` (a :class:`Contacts`) resolves contacts at every substep and returns, per
        vehicle, whether it touched anything and its deepest penetration [m] before being put
        back, and per episode the closest hunter pair [m]; without it the vehicles fly free."""
        substeps = int(round(duration / self.cfg.dt))
        commands, vmax, amax, current, active = map(_read_only, (commands, vmax, amax, current, active))
        if contacts is None:
            _integrate_kernel(states, commands, vmax, amax, current, active, self.params,
                              duration / substeps, substeps, 1, 0, _NO_OBSTACLES, 0.0, 0.0, _NO_HIT, _NO_DEPTH,
                              _NO_DEPTH)
            return None
        episodes = contacts.obstacles.shape[0]
        group = states.shape[0] // max(episodes, 1)
        if episodes == 0 or group * episodes != states.shape[0] or group > LANES:
            raise ValueError(f"contacts need whole episodes of at most {LANES} vehicles; got {states.shape[0]} "
                             f"vehicles for {episodes} episodes")
        hit, depth = np.zeros(states.shape[0], dtype=np.bool_), np.zeros(states.shape[0])
        closest = np.full(contacts.obstacles.shape[0], np.inf)
        _integrate_kernel(states, commands, vmax, amax, current, active, self.params, duration / substeps,
                          substeps, group, contacts.hunters, _read_only(contacts.obstacles), contacts.arena_size,
                          contacts.min_separation, hit, depth, closest)
        return hit, depth, closest

    def rates(self, state, command, vmax, amax, current=(0.0, 0.0)):
        """Closed-loop state derivative of one vehicle (for tests and analysis)."""
        return _rates_array(np.asarray(state, dtype=float), float(command[0]), float(command[1]),
                            float(vmax), float(amax), float(current[0]), float(current[1]), self.params)


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only C-contiguous view of ``a``: numba compiles a kernel once per argument type, and
    read-only is part of the type (``np.broadcast_to`` views are read-only, the core's arrays are
    not), so the kernel's inputs always come read-only — one 40-s build instead of several."""
    view = np.ascontiguousarray(a).view()
    view.flags.writeable = False
    return view


def _flat(a, lead, width=None, dtype=float):
    """``a`` broadcast to ``lead`` (+ ``width``), flattened over ``lead``, C-contiguous."""
    shape = lead if width is None else lead + (width,)
    out = np.broadcast_to(np.asarray(a, dtype=dtype), shape)
    return np.ascontiguousarray(out.reshape(-1) if width is None else out.reshape(-1, width))


def ground_velocity(states, current=None):
    """Inertial velocity (vx, vy) over ground of states (..., 8)."""
    psi, u, v = states[..., PSI], states[..., U], states[..., V]
    vel = np.stack([u * np.cos(psi) - v * np.sin(psi), u * np.sin(psi) + v * np.cos(psi)], -1)
    return vel if current is None else vel + current


def water_speed(states):
    """Through-water speed |nu_r| = sqrt(u^2 + v^2)."""
    return np.hypot(states[..., U], states[..., V])
