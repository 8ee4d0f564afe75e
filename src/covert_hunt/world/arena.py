"""Arena geometry: random circular obstacles and physical contact resolution."""

from __future__ import annotations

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


def _remove_inward_velocity(states, normal, hit):
    """Inelastic contact: drop the body velocity component along the inward normal."""
    psi = states[..., PSI]
    c, s = np.cos(psi), np.sin(psi)
    vx = states[..., U] * c - states[..., V] * s
    vy = states[..., U] * s + states[..., V] * c
    into = vx * normal[..., 0] + vy * normal[..., 1]
    cut = np.where(hit & (into < 0), into, 0.0)
    vx = vx - cut * normal[..., 0]
    vy = vy - cut * normal[..., 1]
    # only where there was a contact: a rotation there and back moves untouched vehicles by 1e-17
    states[..., U] = np.where(hit, vx * c + vy * s, states[..., U])
    states[..., V] = np.where(hit, -vx * s + vy * c, states[..., V])


def resolve_walls(states, size):
    """Project vehicles (B, N, 8) back inside [0, size]^2; return the (B, N) contact mask."""
    pos = states[..., [X, Y]]
    clipped = np.clip(pos, 0.0, size)
    hit = np.any(clipped != pos, axis=-1)
    if hit.any():
        normal = np.sign(clipped - pos)
        norm = np.linalg.norm(normal, axis=-1, keepdims=True)
        normal = np.divide(normal, norm, out=np.zeros_like(normal), where=norm > 0)
        states[..., X], states[..., Y] = clipped[..., 0], clipped[..., 1]
        _remove_inward_velocity(states, normal, hit)
    return hit


def resolve_obstacles(states, obstacles):
    """Push vehicles (B, N, 8) out of obstacles (B, K, 3); return the (B, N) contact mask."""
    if obstacles.shape[1] == 0:
        return np.zeros(states.shape[:2], dtype=bool)
    rel = states[:, :, None, [X, Y]] - obstacles[:, None, :, :2]
    dist = np.linalg.norm(rel, axis=-1)
    inside = dist < obstacles[:, None, :, 2]
    hit = inside.any(-1)
    if hit.any():
        b, n, k = np.nonzero(inside)
        d = np.maximum(dist[b, n, k], 1e-9)[:, None]
        normal = rel[b, n, k] / d
        edge = obstacles[b, k, :2] + normal * obstacles[b, k, 2:3]
        states[b, n, X], states[b, n, Y] = edge[:, 0], edge[:, 1]
        full = np.zeros(states.shape[:2] + (2,))
        full[b, n] = normal
        _remove_inward_velocity(states, full, hit)
    return hit


def resolve_separation(states, min_separation, count: int):
    """Push apart the first ``count`` vehicles closer than ``min_separation``; return contacts.

    Each pair too close is moved apart symmetrically along its line of centres to exactly the
    minimum separation (one pass; at these speeds overlaps are centimetres deep).
    """
    pos = states[:, :count, [X, Y]]
    rel = pos[:, :, None, :] - pos[:, None, :, :]
    dist = np.linalg.norm(rel, axis=-1)
    close = (dist < min_separation) & ~np.eye(count, dtype=bool)
    hit = close.any(-1)
    if hit.any():
        safe = np.where(dist > 1e-9, dist, 1.0)
        unit = rel / safe[..., None]
        # Coincident vehicles have no line of centres: part them along a fixed direction, by index.
        i, j = np.meshgrid(np.arange(count), np.arange(count), indexing="ij")
        fixed = np.sign(i - j)[..., None] * np.array([1.0, 0.0])
        unit = np.where((dist <= 1e-9)[..., None], fixed, unit)
        push = np.where(close, 0.5 * (min_separation - dist), 0.0)[..., None] * unit
        pos = pos + push.sum(axis=2)
        states[:, :count, X], states[:, :count, Y] = pos[..., 0], pos[..., 1]
    return hit
