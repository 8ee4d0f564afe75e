"""Arena geometry: random circular obstacles and physical contact resolution (numba kernels)."""

from __future__ import annotations

import math

import numba
import numpy as np

from covert_hunt.config import ConfigError, WorldConfig
from covert_hunt.physics.dynamics import PSI, U, V, X, Y


class LayoutError(ConfigError):
    """Obstacles do not fit in the arena with the requested clearances."""


def sample_obstacles(rng: np.random.Generator, cfg: WorldConfig, keep_clear: np.ndarray,
                     tries: int = 2000) -> np.ndarray:
    """Non-overlapping circles (n, 3) = (x, y, radius), clear of the points ``keep_clear`` (k, 2).

    Rejection sampling: each candidate must keep ``obstacle_clearance`` metres from the start
    points and from the other obstacles, and lie wholly inside the arena.
    """
    out = np.zeros((cfg.num_obstacles, 3))
    for k in range(cfg.num_obstacles):
        for _ in range(tries):
            rad = rng.uniform(cfg.obstacle_radius_min, cfg.obstacle_radius_max)
            c = rng.uniform(rad, cfg.arena_size - rad, size=2)
            if np.any(np.linalg.norm(keep_clear - c, axis=1) < rad + cfg.obstacle_clearance):
                continue
            gaps = np.linalg.norm(out[:k, :2] - c, axis=1) - out[:k, 2] - rad
            if np.any(gaps < cfg.obstacle_clearance):
                continue
            out[k] = (c[0], c[1], rad)
            break
        else:
            raise LayoutError(f"could not place obstacle {k + 1} of {cfg.num_obstacles}; lower "
                              "world.num_obstacles, world.obstacle_radius_max or "
                              "world.obstacle_clearance")
    return out


@numba.njit(cache=True, inline="always")
def _remove_inward_velocity(veh, n, nx, ny):
    """Inelastic contact: drop vehicle n's body velocity component along the inward normal."""
    c, s = math.cos(veh[n, PSI]), math.sin(veh[n, PSI])
    vx = veh[n, U] * c - veh[n, V] * s
    vy = veh[n, U] * s + veh[n, V] * c
    into = vx * nx + vy * ny
    if into < 0.0:
        vx -= into * nx
        vy -= into * ny
    veh[n, U] = vx * c + vy * s
    veh[n, V] = -vx * s + vy * c


@numba.njit(cache=True)
def _separate(veh, min_separation, count, hit):
    """Push apart the first ``count`` vehicles closer than ``min_separation`` (one episode).

    Each pair too close moves apart symmetrically along its line of centres to exactly the
    minimum separation, every push computed from the positions before the pass (at these speeds
    overlaps are centimetres deep). Coincident vehicles part along x, by index.
    """
    push = np.zeros((count, 2))
    for i in range(count):
        for j in range(count):
            if i == j:
                continue
            rx, ry = veh[i, X] - veh[j, X], veh[i, Y] - veh[j, Y]
            d = math.sqrt(rx * rx + ry * ry)
            if d < min_separation:
                hit[i] = True
                if d > 1e-9:
                    ux, uy = rx / d, ry / d
                else:
                    ux, uy = (1.0 if i > j else -1.0), 0.0
                push[i, 0] += 0.5 * (min_separation - d) * ux
                push[i, 1] += 0.5 * (min_separation - d) * uy
    for i in range(count):
        veh[i, X] += push[i, 0]
        veh[i, Y] += push[i, 1]


@numba.njit(cache=True)
def _leave_obstacles(veh, obstacles, hit):
    """Move vehicles inside an obstacle to its edge along the line from its centre (one episode)."""
    for n in range(veh.shape[0]):
        for k in range(obstacles.shape[0]):
            rx, ry = veh[n, X] - obstacles[k, 0], veh[n, Y] - obstacles[k, 1]
            d = math.sqrt(rx * rx + ry * ry)
            if d < obstacles[k, 2]:
                d = max(d, 1e-9)
                nx, ny = rx / d, ry / d
                veh[n, X] = obstacles[k, 0] + nx * obstacles[k, 2]
                veh[n, Y] = obstacles[k, 1] + ny * obstacles[k, 2]
                _remove_inward_velocity(veh, n, nx, ny)
                hit[n] = True


@numba.njit(cache=True)
def _stay_inside(veh, size, hit):
    """Project vehicles back inside [0, size]^2 (one episode)."""
    for n in range(veh.shape[0]):
        x, y = min(max(veh[n, X], 0.0), size), min(max(veh[n, Y], 0.0), size)
        nx, ny = np.sign(x - veh[n, X]), np.sign(y - veh[n, Y])
        if nx != 0.0 or ny != 0.0:
            norm = math.sqrt(nx * nx + ny * ny)
            veh[n, X], veh[n, Y] = x, y
            _remove_inward_velocity(veh, n, nx / norm, ny / norm)
            hit[n] = True


@numba.njit(cache=True)
def resolve_contacts(vehicles, obstacles, active, min_separation, hunters, size, passes=2):
    """Resolve the contacts of every active episode; return the (B, N) contact mask.

    Per pass: hunters apart first, then obstacles, then walls (last, so nobody leaves the
    arena); a second pass settles what one push caused against another surface.
    ``vehicles`` (B, N, 8) is changed in place, ``obstacles`` (B, K, 3) = (x, y, radius).
    """
    hit = np.zeros(vehicles.shape[:2], dtype=np.bool_)
    for b in range(vehicles.shape[0]):
        if not active[b]:
            continue
        for _ in range(passes):
            _separate(vehicles[b], min_separation, hunters, hit[b])
            _leave_obstacles(vehicles[b], obstacles[b], hit[b])
            _stay_inside(vehicles[b], size, hit[b])
    return hit


def contact_depths(vehicles: np.ndarray, obstacles: np.ndarray, size: float, hunters: int):
    """How deep each vehicle (B, N, 8) is inside an obstacle or beyond a wall [m] (B, N), and the
    closest hunter pair [m] (B,): what a check of contacts finds before resolving them."""
    pos = vehicles[..., [X, Y]]
    depth = np.maximum(np.maximum(-pos, pos - size).max(-1), 0.0)
    if obstacles.shape[1]:
        gap = np.linalg.norm(pos[:, :, None] - obstacles[:, None, :, :2], axis=-1) - obstacles[:, None, :, 2]
        depth = np.maximum(depth, np.maximum(-gap, 0.0).max(-1))
    h = pos[:, :hunters]
    pair = np.linalg.norm(h[:, :, None] - h[:, None], axis=-1) + np.where(np.eye(hunters, dtype=bool), np.inf, 0.0)
    return depth, pair.min(axis=(1, 2)) if hunters > 1 else np.full(len(pos), np.inf)
