"""The hunting game's rules: observations (eq. 14), actions (eq. 15), rewards (eq. 16-19),
capture (section II-D). Pure functions of the world's arrays; no state of their own.

Observation vectors are flat float32 arrays whose layout is described by :class:`ObsLayout`,
so scripted controllers and learners decode them the same way. Positions are normalised to
[-1, 1] over the arena, velocities by the vehicle's speed limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.physics import covert


@dataclass(frozen=True)
class ObsLayout:
    """Named slices of one agent's observation vector."""

    slices: dict[str, slice]
    dim: int

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]

    def take(self, obs: np.ndarray, name: str) -> np.ndarray:
        return obs[..., self.slices[name]]


def _layout(parts: list[tuple[str, int]]) -> ObsLayout:
    slices, start = {}, 0
    for name, width in parts:
        slices[name] = slice(start, start + width)
        start += width
    return ObsLayout(slices, start)


def hunter_layout(num_hunters: int, num_obstacles: int) -> ObsLayout:
    """Eq. 14 for hunter i, plus its heading, the elapsed time and a one-hot agent id.

    velocity (2), heading cos/sin (2), position (2), time t/h (1), obstacles (K x [x, y, r]),
    other hunters' positions in index order ((M-1) x 2), target [x, y, sensed] (3), id (M).
    The target's entry is zero with ``sensed`` = 0 unless some hunter is within R_1 of it (the
    hunters share what any of them senses).
    """
    return _layout([("velocity", 2), ("heading", 2), ("position", 2), ("time", 1),
                    ("obstacles", 3 * num_obstacles), ("others", 2 * (num_hunters - 1)),
                    ("target", 3), ("agent_id", num_hunters)])


def target_layout(num_hunters: int, num_obstacles: int) -> ObsLayout:
    """Eq. 14 for the target: what it knows of the hunters, and its alert flag.

    velocity (2), heading (2), position (2), time (1), obstacles (3K), hunters
    (M x [x, y, known]), alert (1). A hunter is known while it is inside the target's passive
    sonar range or for ``alert_memory`` decisions after the target detected its transmission
    (the last detected position is kept).
    """
    return _layout([("velocity", 2), ("heading", 2), ("position", 2), ("time", 1),
                    ("obstacles", 3 * num_obstacles), ("hunters", 3 * num_hunters), ("alert", 1)])


def normalise_position(pos, arena_size):
    return 2.0 * np.asarray(pos) / arena_size - 1.0


def denormalise_position(pos, arena_size):
    return (np.asarray(pos) + 1.0) * 0.5 * arena_size


def target_top_speed(cfg: EnvConfig) -> float:
    """The target's top speed [m/s], what its full-speed action commands: ``world.target_max_speed``,
    or an alert-gated target's sprint (``evasion.sprint_speed``; the world caps it by its alarm)."""
    return cfg.evasion.sprint_speed if cfg.evasion.gated else cfg.world.target_max_speed


def actions_to_commands(actions: np.ndarray, vmax) -> np.ndarray:
    """Normalised actions in [-1, 1]^2 to (heading theta [rad], speed v [m/s]) of eq. 15.

    theta = pi * a_0 (east = 0, counter-clockwise), v = V_max (a_1 + 1) / 2. Values outside
    [-1, 1] are clipped, as Box action spaces are.
    """
    a = np.clip(actions, -1.0, 1.0)
    return np.stack([np.pi * a[..., 0], 0.5 * (a[..., 1] + 1.0) * vmax], axis=-1)


def commands_to_actions(heading, speed, vmax) -> np.ndarray:
    """Inverse of :func:`actions_to_commands` (heading wrapped to [-pi, pi))."""
    theta = (np.asarray(heading) + np.pi) % (2 * np.pi) - np.pi
    return np.stack([theta / np.pi, 2.0 * np.asarray(speed) / vmax - 1.0], axis=-1)


def transmitter_snr(distances: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """beta_T of eq. 8 of every transmitter (..., M-1) from the hunters' distances to the target
    (..., M) [m]; hunter 0 jams, hunters 1..M-1 transmit."""
    return snr_of_pairs(distances[..., 1:], distances[..., :1], cfg)


def snr_of_pairs(tx_distances: np.ndarray, jammer_distances: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """beta_T of eq. 8 for transmitter distances and jammer distances [m] broadcast together: each
    transmitter heard in the jamming noise of the jammer at its distance (every pair of a
    transmitter's and the jammer's candidates, when their axes differ)."""
    a = cfg.acoustics
    return covert.snr_at_target(tx_distances, jammer_distances, f_khz=a.frequency_khz,
                                spreading=a.spreading, bandwidth_hz=a.bandwidth_hz, shipping=a.shipping,
                                wind_mps=a.wind_mps, tx_power_w=a.tx_power_w, jammer_power_w=a.jammer_power_w)


def step_divergence(distances: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """The step's D (...,): the sum over transmitters of D(beta_i, L) (eq. 10-11), to be held
    under :func:`~covert_hunt.physics.covert.covert_bound` (2 eps^2)."""
    return covert.kl_divergence(transmitter_snr(distances, cfg), cfg.covert.channel_uses).sum(axis=-1)


def offset_distances(distances: np.ndarray, r: float) -> np.ndarray:
    """Hunter-target distances (..., M), jammer first, for a target ``r`` metres off: r > 0 the
    worst case for covertness (the jammer r further, every transmitter r nearer), r < 0 the best;
    a distance brought nearer is floored at 1 m. A bound, not one target position (no single
    position moves away from the jammer and toward every transmitter at once): the covert guard's
    worst case and D-guided sampling's at the guard's radius."""
    if r == 0:
        return distances
    off = np.where(np.arange(distances.shape[-1]) == 0, r, -r)
    return np.where(off < 0, np.maximum(distances + off, 1.0), distances + off)


class CovertRadius:
    """The smallest transmitter-target distance that keeps the step covert for a given jammer
    distance (eq. 9-11 solved once on a grid with the physics functions): every one of the
    M - 1 transmitters at this radius gives a step D of ``margin`` * 2 eps^2.

    The covert geometry of MODEL.md (jammer at 30 / 50 / 100 m: transmitters beyond 93 / 149 /
    277 m for M = 3) as one function; the scripted covert controller holds its transmitters on
    it and the learners' ``covert`` features read it.
    """

    def __init__(self, cfg: EnvConfig, margin: float = 1.0):
        a, c = cfg.acoustics, cfg.covert
        self.jammer_grid = np.geomspace(1.0, 3.0 * cfg.world.arena_size, 200)
        n_tx = cfg.world.num_hunters - 1
        probe = np.geomspace(1.0, 1e5, 4000)
        radii = []
        for dj in self.jammer_grid:
            beta = covert.snr_at_target(probe, dj, f_khz=a.frequency_khz, spreading=a.spreading,
                                        bandwidth_hz=a.bandwidth_hz, shipping=a.shipping,
                                        wind_mps=a.wind_mps, tx_power_w=a.tx_power_w,
                                        jammer_power_w=a.jammer_power_w)
            ok = n_tx * covert.kl_divergence(beta, c.channel_uses) <= margin * covert.covert_bound(c.epsilon)
            radii.append(probe[np.argmax(ok)] if ok.any() else probe[-1])
        self.radii = np.array(radii)

    def __call__(self, jammer_distance):
        """Radius [m] for jammer-target distances [m] (any shape)."""
        return np.interp(jammer_distance, self.jammer_grid, self.radii)


@numba.njit(cache=True)
def _wall_arcs(x, y, arena_size, reach, samples, out):
    """Fill ``out`` (4 * samples,) with the bearings the walls within ``reach`` of (x, y) block
    (NaN for a wall farther away): see :func:`wall_bearings`."""
    dist = (x, arena_size - x, y, arena_size - y)
    normal = (math.pi, 0.0, -math.pi / 2, math.pi / 2)
    for w in range(4):
        half = math.acos(min(max(dist[w] / reach, 0.0), 1.0))
        for i in range(samples):
            frac = -1.0 + 2.0 * i / (samples - 1) if samples > 1 else 0.0
            out[w * samples + i] = normal[w] + half * frac if dist[w] < reach else np.nan


def wall_bearings(target: np.ndarray, arena_size: float, reach: float, samples: int = 9) -> np.ndarray:
    """Bearings (B, 4 * samples) of escape directions that an arena wall within ``reach`` blocks.

    A wall at distance d < reach blocks the directions within arccos(d / reach) of its normal
    (where the target would hit the wall before getting ``reach`` away); they are sampled at
    ``samples`` points across that arc. Walls farther than ``reach`` contribute NaN.
    """
    target = np.asarray(target, dtype=float)
    out = np.empty((target.shape[0], 4 * samples))
    for b in range(target.shape[0]):
        _wall_arcs(target[b, 0], target[b, 1], float(arena_size), float(reach), samples, out[b])
    return out


@numba.njit(cache=True)
def _max_gaps(hunters, target, arena_size, reach, walls, samples):
    m = hunters.shape[1]
    gaps = np.empty(hunters.shape[0])
    arcs = np.empty(4 * samples)
    bearing = np.empty(m + 4 * samples)
    for b in range(hunters.shape[0]):
        for i in range(m):
            bearing[i] = math.atan2(hunters[b, i, 1] - target[b, 1], hunters[b, i, 0] - target[b, 0])
        n = m
        x, y = target[b, 0], target[b, 1]
        if walls and min(x, y, arena_size - x, arena_size - y) < reach:
            _wall_arcs(x, y, arena_size, reach, samples, arcs)
            for a in arcs:
                if not np.isnan(a):  # a wall farther than reach blocks nothing
                    bearing[n] = (a + math.pi) % (2 * math.pi) - math.pi
                    n += 1
        # insertion sort: a few dozen bearings at most
        for i in range(1, n):
            a, j = bearing[i], i - 1
            while j >= 0 and bearing[j] > a:
                bearing[j + 1] = bearing[j]
                j -= 1
            bearing[j + 1] = a
        widest = bearing[0] + 2 * math.pi - bearing[n - 1]
        for i in range(n - 1):
            widest = max(widest, bearing[i + 1] - bearing[i])
        gaps[b] = widest
    return gaps


def max_angular_gap(hunters: np.ndarray, target: np.ndarray, arena_size: float | None = None,
                    reach: float | None = None) -> np.ndarray:
    """Largest gap (rad) in the target's blocked escape directions, as seen from the target.

    Blockers are the hunters' bearings and, when ``arena_size`` and ``reach`` are given, the
    arcs that arena walls within ``reach`` (``world.wall_block_distance``) cut off
    (:func:`wall_bearings`). ``hunters``
    (B, M, 2), ``target`` (B, 2). Below pi the target cannot move away from its hunters without
    heading between them or into a wall: that is our encirclement. Without walls it means the
    target lies strictly inside the hunters' convex hull. (Counting walls keeps a target pressed
    against the boundary capturable: no hunter can get behind it.)
    """
    walls = arena_size is not None and reach is not None
    return _max_gaps(np.ascontiguousarray(hunters, dtype=float), np.ascontiguousarray(target, dtype=float),
                     float(arena_size or 0.0), float(reach or 0.0), walls, 9)


def is_captured(distances: np.ndarray, gap: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """Success (section II-D): every hunter within R_2 and the target encircled (``gap`` from
    :func:`max_angular_gap` with the walls)."""
    w = cfg.world
    return np.all(distances < w.attack_radius, axis=-1) & (gap < np.radians(w.encirclement_max_gap_deg))


def hunter_reward(hunters, target, collided, covert_ok, cfg: EnvConfig, captured=None):
    """Shared hunter reward R = R^E + R^C + R^P (eq. 16-19) (+ R^K), one value per episode.

    R^E (eq. 16) = -lambda sigma_s + zeta (d_g* - d_g) [when d_g <= d_g*], with d_g the distance
    from the hunters' centroid to the target and sigma_s the standard deviation of the
    hunter-target distances, both in ``reward.distance_unit`` metres (1 km by default, which
    keeps zeta (d_g* - d_g) <= 720 per step, commensurate with the return scale 3000 of
    Table I). R^C (eq. 17) = -nu if any hunter collided this step. R^P (eq. 18) = +nu if the
    step was covert, -nu otherwise. R^K = ``reward.capture`` on the step that ``captured`` (beyond
    the paper, whose reward is R^K = 0: the capture ends the episode and pays nothing).
    """
    rc = cfg.reward
    unit = rc.distance_unit
    # np.mean and np.std by their own formulas (sum / n), without their per-call overhead
    m = hunters.shape[1]
    centre = hunters.sum(axis=1) / m - target
    d_g = np.hypot(centre[..., 0], centre[..., 1]) / unit
    rel = hunters - target[:, None]
    dist = np.hypot(rel[..., 0], rel[..., 1])
    spread = dist - dist.sum(axis=-1, keepdims=True) / m
    sigma_s = np.sqrt((spread * spread).sum(axis=-1) / m) / unit
    d_star = rc.desired_distance / unit
    r_e = -rc.lam * sigma_s + np.where(d_g <= d_star, rc.zeta * (d_star - d_g), 0.0)
    r_c = np.where(np.any(collided, axis=-1), -rc.nu, 0.0)
    r_p = np.where(covert_ok, rc.nu, -rc.nu)
    terms = {"formation": r_e, "collision": r_c, "covert": r_p}
    if rc.capture and captured is not None:
        terms["capture"] = np.where(captured, rc.capture, 0.0)
    return sum(terms.values()), terms


# The target's reward (the evader's side of the game): per-decision weights.
ALIVE_BONUS = 0.1
GAP_WEIGHT = 0.2
CAPTURE_PENALTY = 20.0
ESCAPE_BONUS = 10.0
COLLISION_PENALTY = 0.5


def evader_reward(info, terminated, truncated, cfg: EnvConfig):
    """The target's reward per episode (B,) (the evader's game, beyond the paper; the terms are
    described in :mod:`covert_hunt.env.target_env`). ``info`` is the world's ``StepInfo``."""
    spread = info.distances.mean(axis=-1) / 1000.0
    openness = GAP_WEIGHT * (np.minimum(info.max_gap, 2 * np.pi) / np.pi - 1.0)
    reward = ALIVE_BONUS + 0.5 * spread + openness - CAPTURE_PENALTY * terminated + ESCAPE_BONUS * truncated
    reward = reward - COLLISION_PENALTY * info.collisions[:, -1]
    return np.where(info.active, reward, 0.0)
