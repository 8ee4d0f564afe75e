"""The observation vectors of eq. 14, filled by numba kernels (layouts: :mod:`scenario`).

One loop over episodes writes each agent's float32 vector in place: at B = 1 a NumPy version
spends ~100 us in a few dozen small array operations, this one ~5 us. Positions are normalised
to [-1, 1] over the arena (``2 p / size - 1``), velocities by the vehicle's speed limit, the
obstacles' radii by the arena size.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from covert_hunt.physics.dynamics import PSI, U, V, X, Y


@numba.njit(cache=True, inline="always")
def _own(out, veh, n, water_x, water_y, vmax, time, size):
    """velocity (2), heading (2), position (2), time (1) of vehicle n into out[0:7]."""
    c, s = math.cos(veh[n, PSI]), math.sin(veh[n, PSI])
    u, v = veh[n, U], veh[n, V]
    out[0] = (u * c - v * s + water_x) / vmax
    out[1] = (u * s + v * c + water_y) / vmax
    out[2], out[3] = c, s
    out[4] = 2.0 * veh[n, X] / size - 1.0
    out[5] = 2.0 * veh[n, Y] / size - 1.0
    out[6] = time


@numba.njit(cache=True, inline="always")
def _obstacles(out, start, obstacles, size):
    for k in range(obstacles.shape[0]):
        out[start + 3 * k] = 2.0 * obstacles[k, 0] / size - 1.0
        out[start + 3 * k + 1] = 2.0 * obstacles[k, 1] / size - 1.0
        out[start + 3 * k + 2] = obstacles[k, 2] / size


@numba.njit(cache=True)
def hunter_observations(vehicles, obstacles, time, water, vmax, size, sensing_radius, error, kept, noisy, out):
    """Fill ``out`` (B, M, obs_dim) float32 with the hunters' observations (eq. 14).

    ``vehicles`` (B, M+1, 8), ``obstacles`` (B, K, 3), ``time`` (B,) t / h, ``water`` (B, 2)
    current velocity, ``vmax`` (M+1,). The target's entry is its position, plus the sensing
    model's ``error`` (B, 2) [m] and held inside the arena where ``noisy``, and 1 while some hunter
    is within ``sensing_radius`` of it (strictly) and this decision's measurement is ``kept`` (B,);
    zeros otherwise (:meth:`~covert_hunt.world.core.HuntWorld.sensed_target`).
    """
    m = vehicles.shape[1] - 1
    k = obstacles.shape[1]
    row = np.empty(out.shape[2])
    for b in range(vehicles.shape[0]):
        sensed = False
        for i in range(m):
            dx, dy = vehicles[b, i, X] - vehicles[b, m, X], vehicles[b, i, Y] - vehicles[b, m, Y]
            sensed |= math.hypot(dx, dy) < sensing_radius
        sensed &= kept[b]
        tx, ty = vehicles[b, m, X] + error[b, 0], vehicles[b, m, Y] + error[b, 1]
        if noisy:
            tx, ty = min(max(tx, 0.0), size), min(max(ty, 0.0), size)
        for i in range(m):
            _own(row, vehicles[b], i, water[b, 0], water[b, 1], vmax[i], time[b], size)
            _obstacles(row, 7, obstacles[b], size)
            at = 7 + 3 * k
            for j in range(m):
                if j != i:
                    row[at] = 2.0 * vehicles[b, j, X] / size - 1.0
                    row[at + 1] = 2.0 * vehicles[b, j, Y] / size - 1.0
                    at += 2
            row[at] = (2.0 * tx / size - 1.0) if sensed else 0.0
            row[at + 1] = (2.0 * ty / size - 1.0) if sensed else 0.0
            row[at + 2] = 1.0 if sensed else 0.0
            for j in range(m):
                row[at + 3 + j] = 1.0 if j == i else 0.0
            for q in range(row.shape[0]):
                out[b, i, q] = row[q]


@numba.njit(cache=True)
def target_observation(vehicles, obstacles, time, water, vmax, size, known_pos, known, alerted, out):
    """Fill ``out`` (B, obs_dim) float32 with the target's observation: its own state, the
    obstacles, each hunter's last known position and whether it is known (``known`` (B, M)),
    and its alert flag (``alerted`` (B,))."""
    m = vehicles.shape[1] - 1
    k = obstacles.shape[1]
    row = np.empty(out.shape[1])
    for b in range(vehicles.shape[0]):
        _own(row, vehicles[b], m, water[b, 0], water[b, 1], vmax[m], time[b], size)
        _obstacles(row, 7, obstacles[b], size)
        at = 7 + 3 * k
        for i in range(m):
            row[at + 3 * i] = (2.0 * known_pos[b, i, 0] / size - 1.0) if known[b, i] else 0.0
            row[at + 3 * i + 1] = (2.0 * known_pos[b, i, 1] / size - 1.0) if known[b, i] else 0.0
            row[at + 3 * i + 2] = 1.0 if known[b, i] else 0.0
        row[at + 3 * m] = 1.0 if alerted[b] else 0.0
        for q in range(row.shape[0]):
            out[b, q] = row[q]
