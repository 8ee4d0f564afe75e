"""What the learners see: egocentric features of each hunter, and the diffusion planners' frame.

The environment's observation (eq. 14) gives positions normalised over the whole arena. The
covert capture geometry is a precise *relative* arrangement (jammer ~15-45 m from the target,
transmitters on a radius set by the jammer's distance): in arena coordinates a network must
first learn to subtract positions at 2 % precision. Measured with one plain MLP imitating the
expert (a standalone 2 x 256 ReLU MLP diagnostic, not shipped; 50 legacy episodes): 36 % success on the observation
as it is, 94 % on the features below. So every learner reads these features; the observation
itself stays as eq. 14 defines it.

**Egocentric features** (:class:`EgoFeatures`), per hunter, in this order:

=====================  =====  =================================================================
name                   width  value and unit
=====================  =====  =================================================================
``velocity``           2      own (u, v) over V_1 (as in eq. 14)
``heading``            2      own (cos psi, sin psi)
``walls``              4      distances to the west, east, south and north walls / ``UNIT``
``time``               1      t / h (0 with ``time=False``, the learners' ``time_feature``)
``target``             2      target minus own position / ``UNIT`` (0 when unsensed)
``sensed``             1      1 while some hunter senses the target (eq. 14's flag)
``target_velocity``    2      the hunters' estimate of the target's velocity / V_2 (top speed
                              1): the filter the scripted hunters act on
                              (:func:`~covert_hunt.policies.base.target_velocity_step`)
``velocity_known``     1      1 once the estimate holds a measurement (two sensed decisions)
``teammates``          2(M-1) each teammate minus own position / ``UNIT``, in index order
``obstacles``          3K     each obstacle's centre minus own position and its radius / ``UNIT``
``agent_id``           M      one-hot (hunter 0 jams)
=====================  =====  =================================================================

**Covert features** (``EgoFeatures(cfg, covert=True)``, the learners' ``features=covert``),
appended after ``agent_id``, 0 while the target is unsensed:

=====================  =====  =================================================================
``covert_margin``      1      ln(D / 2 eps^2) of the formation now (eq. 10-11, shared by all
                              hunters), clipped to +-4, over 4: < 0 is covert
``covert_slack``       1      a transmitter: its distance to the target minus the covert radius
                              for the jammer's distance (:class:`~covert_hunt.world.scenario.
                              CovertRadius`); the jammer: the distance at which the nearest
                              transmitter would sit on that radius minus its own; / ``UNIT``,
                              clipped to +-2: > 0 is room
=====================  =====  =================================================================

**Without the clock** (``time=False``): the expert is a stationary policy, its actions a
function of the geometry alone, but the long, late parts of the chase are rare in the data; a
network that reads t / h can act differently there for no reason the data supports. The column
stays (always 0) so that the layout does not depend on the option.

Why the covert features: the covert geometry is a threshold on a nonlinear function of two distances (the jammer's
and each transmitter's); the expert acts on exactly that function, so a network that must
rebuild it from positions imitates the ring but not the radius (docs/log/amadp.md, "Where the
violations are").

``UNIT`` = 150 m, the capture radius R_2: the capture geometry spans about +-1. Translating the
whole scene changes every relative entry by nothing (``tests/test_features.py``). The velocity
estimate is the one piece of memory: :class:`TargetTracker` keeps it for a policy,
:func:`target_estimates` recomputes it along a dataset's episodes. (It matters: the expert's
jammer leads the target by up to 300 s of this estimate, so without it its actions are not a
function of the features; BC on the one-decision displacement alone captured 62-94 % over
evaluation seeds, docs/log/baselines.md.)

**The planners' frame** (:func:`plan_state`, :func:`to_plan_frame`): each hunter's plan state
is [velocity (2), heading (2), own position (2), target position (2), sensed (1)]; in the plan
frame (``PLAN_UNIT`` = 300 m) the target's entry is its displacement since the plan began and
the hunter's own position is either relative to the target at the same step (``target``: an
encirclement is one fixed pattern wherever it happens) or its displacement since the plan
began (``displacement``: a plan is motion, continuous from its inpainted first step). Both are
measured in docs/log/amadp.md.
"""

from __future__ import annotations

import numpy as np
import torch

from covert_hunt.physics.covert import covert_bound
from covert_hunt.policies.base import cap_norm, target_velocity_step
from covert_hunt.world.scenario import CovertRadius, ObsLayout, hunter_layout, step_divergence

UNIT = 150.0
"""metres per unit of every egocentric distance (R_2, the size of the capture geometry)"""
PLAN_UNIT = 300.0
"""metres per unit of positions in the planners' frame"""


class EgoFeatures:
    """Observations (..., M, obs_dim) of hunters -> egocentric features (..., M, dim).

    The target-velocity estimate comes from :class:`TargetTracker` (acting) or
    :func:`target_estimates` (datasets).
    """

    def __init__(self, env_cfg, covert: bool = False, time: bool = True):
        w = env_cfg.world
        self.cfg, self.covert, self.time = env_cfg, covert, time
        self.M, self.K = w.num_hunters, w.num_obstacles
        self.layout: ObsLayout = hunter_layout(self.M, self.K)
        self.half_arena = 0.5 * w.arena_size            # metres per normalised position unit
        self.arena = w.arena_size
        self.target_speed = w.target_max_speed
        widths = [("velocity", 2), ("heading", 2), ("walls", 4), ("time", 1), ("target", 2), ("sensed", 1),
                  ("target_velocity", 2), ("velocity_known", 1), ("teammates", 2 * (self.M - 1)),
                  ("obstacles", 3 * self.K), ("agent_id", self.M)]
        if covert:
            widths += [("covert_margin", 1), ("covert_slack", 1)]
            self.radius = CovertRadius(env_cfg)
            self.bound = covert_bound(env_cfg.covert.epsilon)
        self.names = [n for n, _ in widths]
        self.slices, start = {}, 0
        for n, k in widths:
            self.slices[n] = slice(start, start + k)
            start += k
        self.dim = start

    def metres(self, normalised):
        return (np.asarray(normalised, np.float64) + 1.0) * self.half_arena

    def __call__(self, obs: np.ndarray, estimate: np.ndarray) -> np.ndarray:
        """``obs`` (..., M, obs_dim), ``estimate`` (..., M, 3) from :class:`TargetTracker` or
        :func:`target_estimates` -> features (..., M, dim) float32."""
        lay, M, K = self.layout, self.M, self.K
        lead = obs.shape[:-1]
        own = self.metres(lay.take(obs, "position"))
        tgt = lay.take(obs, "target")
        sensed = tgt[..., 2:3] > 0.5
        target = np.where(sensed, (self.metres(tgt[..., :2]) - own) / UNIT, 0.0)
        walls = np.concatenate([own, self.arena - own], -1)[..., [0, 2, 1, 3]] / UNIT
        mates = self.metres(lay.take(obs, "others").reshape(lead + (M - 1, 2))) - own[..., None, :]
        obst = lay.take(obs, "obstacles").reshape(lead + (K, 3))
        rel_obst = np.concatenate([self.metres(obst[..., :2]) - own[..., None, :],
                                   obst[..., 2:3] * self.half_arena], -1) / UNIT
        clock = lay.take(obs, "time") * (1.0 if self.time else 0.0)
        parts = [lay.take(obs, "velocity"), lay.take(obs, "heading"), walls, clock, target,
                 sensed, estimate[..., :2] / self.target_speed, estimate[..., 2:3],
                 (mates / UNIT).reshape(lead + (2 * (M - 1),)), rel_obst.reshape(lead + (3 * K,)),
                 lay.take(obs, "agent_id")]
        if self.covert:
            parts += self._covert(own, self.metres(tgt[..., :2]), sensed)
        return np.concatenate([np.asarray(p, np.float32) for p in parts], -1)

    def _covert(self, own, target, sensed):
        """``covert_margin`` and ``covert_slack`` (..., M, 1) each. The M axis holds every
        hunter in index order, so the hunters' own positions are the whole formation."""
        dist = np.linalg.norm(own - target, axis=-1)                       # (..., M), hunter 0 jams
        margin = np.log(np.maximum(step_divergence(dist, self.cfg), 1e-30) / self.bound)
        margin = np.broadcast_to(np.clip(margin, -4.0, 4.0)[..., None] / 4.0, dist.shape)
        slack = dist - self.radius(dist[..., :1])
        nearest = dist[..., 1:].min(-1, keepdims=True)
        slack[..., :1] = np.interp(nearest, self.radius.radii, self.radius.jammer_grid) - dist[..., :1]
        slack = np.clip(slack / UNIT, -2.0, 2.0)
        return [np.where(sensed, margin[..., None], 0.0), np.where(sensed, slack[..., None], 0.0)]

    def take(self, feats: np.ndarray, name: str) -> np.ndarray:
        return feats[..., self.slices[name]]


def _sensed_target(obs: np.ndarray, layout: ObsLayout, half_arena: float):
    tgt = layout.take(obs, "target")
    return (tgt[..., :2].astype(np.float64) + 1.0) * half_arena, tgt[..., 2] > 0.5


class TargetTracker:
    """Each episode's estimate of the target's velocity, for policies that read :class:`EgoFeatures`."""

    def __init__(self, env_cfg):
        w = env_cfg.world
        self.layout = hunter_layout(w.num_hunters, w.num_obstacles)
        self.half_arena, self.dt, self.vmax = 0.5 * w.arena_size, w.decision_period, w.target_max_speed
        self.vel = self.prev = self.known = None

    def reset(self, batch_size: int, mask=None) -> None:
        if self.vel is None or mask is None or len(self.vel) != batch_size:
            self.vel = None
        else:
            mask = np.asarray(mask, bool)
            self.vel[mask], self.prev[mask], self.known[mask] = 0.0, np.nan, False

    def update(self, obs: np.ndarray) -> np.ndarray:
        """Take this decision's observations (B, M, D); the estimate (B, M, 3): velocity [m/s], known."""
        target, sensed = _sensed_target(obs, self.layout, self.half_arena)
        if self.vel is None or self.vel.shape != target.shape:
            self.vel, self.prev = np.zeros_like(target), np.full_like(target, np.nan)
            self.known = np.zeros(target.shape[:-1], bool)
        self.known |= sensed & np.isfinite(self.prev[..., 0])
        self.vel, self.prev = target_velocity_step(self.vel, self.prev, target, sensed, self.dt)
        return np.concatenate([cap_norm(self.vel, self.vmax), self.known[..., None]], -1)


def target_estimates(obs: np.ndarray, starts: np.ndarray, lengths: np.ndarray, env_cfg,
                     next_obs: np.ndarray | None = None):
    """:class:`TargetTracker`'s estimate (N, M, 3) at every transition of a dataset, computed
    along each episode, one vectorised step per decision index. With ``next_obs``, also the
    estimate after o_{t+1} (what the features of o_{t+1} read): returns (estimate, next)."""
    w = env_cfg.world
    lay, half, dt, vmax = hunter_layout(w.num_hunters, w.num_obstacles), 0.5 * w.arena_size, w.decision_period, \
        w.target_max_speed
    starts, lengths = np.asarray(starts), np.asarray(lengths)
    E, M = len(starts), obs.shape[1]
    vel, prev, known = np.zeros((E, M, 2)), np.full((E, M, 2), np.nan), np.zeros((E, M), bool)
    out = np.zeros(obs.shape[:-1] + (3,), np.float32)
    out_next = np.zeros_like(out) if next_obs is not None else None

    def step(v, p, k, o):
        target, sensed = _sensed_target(o, lay, half)
        k = k | (sensed & np.isfinite(p[..., 0]))
        v, p = target_velocity_step(v, p, target, sensed, dt)
        return v, p, k, np.concatenate([cap_norm(v, vmax), k[..., None]], -1)

    for t in range(int(lengths.max(initial=0))):
        live = np.flatnonzero(lengths > t)
        rows = starts[live] + t
        v, p, k, out[rows] = step(vel[live], prev[live], known[live], obs[rows])
        vel[live], prev[live], known[live] = v, p, k
        if next_obs is not None:
            out_next[rows] = step(v, p, k, next_obs[rows])[3]
    return out if next_obs is None else (out, out_next)


def teammate_observations(obs_i: np.ndarray, layout: ObsLayout, viewer: int, num_agents: int) -> np.ndarray:
    """Every hunter's observation (..., M, D) as hunter ``viewer`` can rebuild it from its own.

    Positions of teammates, the target and the obstacles are shared knowledge (eq. 14), so a
    teammate's observation is exact except its velocity and heading, which are zero (CTDE).
    """
    M = num_agents
    out = np.repeat(np.asarray(obs_i, np.float32)[..., None, :], M, -2)
    pos = layout.take(obs_i, "position")
    others = layout.take(obs_i, "others").reshape(obs_i.shape[:-1] + (M - 1, 2))
    everyone = np.concatenate([others[..., :viewer, :], pos[..., None, :], others[..., viewer:, :]], -2)
    ids = np.eye(M, dtype=np.float32)
    for j in range(M):
        if j == viewer:
            continue
        out[..., j, layout["velocity"]] = 0.0
        out[..., j, layout["heading"]] = 0.0
        out[..., j, layout["position"]] = everyone[..., j, :]
        out[..., j, layout["others"]] = np.delete(everyone, j, axis=-2).reshape(obs_i.shape[:-1] + (2 * (M - 1),))
        out[..., j, layout["agent_id"]] = ids[j]
    return out


def hide_teammates(x: torch.Tensor, viewer: torch.Tensor) -> torch.Tensor:
    """Zero the velocity and heading (the first 4 entries of both egocentric features and plan
    states) of every hunter but ``viewer`` (B,) in (B, M, F): what the viewer knows of its
    teammates (CTDE), equal to the features of :func:`teammate_observations`."""
    keep = torch.nn.functional.one_hot(viewer, x.shape[1]).to(x.dtype)[..., None]     # (B, M, 1)
    return torch.cat([x[..., :4] * keep, x[..., 4:]], -1)


# ----------------------------------------------------------------------------- planners' frame

PLAN_FEATURES = 9
_POS, _TGT, _SENSED = slice(4, 6), slice(6, 8), 8


def plan_state(obs: np.ndarray, layout: ObsLayout, arena_size: float) -> np.ndarray:
    """(..., M, obs_dim) -> (..., M, 9) [velocity, heading, own position [m], target [m], sensed]."""
    half = 0.5 * arena_size
    tgt = layout.take(obs, "target")
    return np.concatenate([layout.take(obs, "velocity"), layout.take(obs, "heading"),
                           (layout.take(obs, "position") + 1.0) * half, (tgt[..., :2] + 1.0) * half * tgt[..., 2:3],
                           tgt[..., 2:3]], -1).astype(np.float32)


def plan_origin(first: torch.Tensor) -> torch.Tensor:
    """The frame's origin (..., M, 4) from plan states at the plan's start (..., M, 9): each
    hunter's own position and the target's (the hunter's own while the target is unsensed)."""
    sensed = first[..., _SENSED:_SENSED + 1] > 0.5
    return torch.cat([first[..., _POS], torch.where(sensed, first[..., _TGT], first[..., _POS])], -1)


PLAN_FRAMES = ("target", "displacement", "relative")


def to_plan_frame(x: torch.Tensor, origin: torch.Tensor, frame: str = "target") -> torch.Tensor:
    """Plan states (..., M, [H,] 9) in metres -> the plan frame around ``origin`` (..., M, 4), in
    ``PLAN_UNIT``. The target's entry is its displacement since the plan began (0 while unsensed);
    the hunter's own position is, with ``frame``:

    * ``target``: relative to the target at the same step while it is sensed (else to the
      origin's target entry), so an encirclement is one fixed pattern around the origin;
    * ``displacement``: its displacement since the plan began;
    * ``relative``: the target frame's position minus its value at the plan's start, so the
      plan is the *change* of the formation from now: a planned step is a few metres whatever
      the formation, which a denoiser resolves where it cannot resolve 5 m in a 300 m frame.
    """
    o = origin if x.dim() == origin.dim() else origin.unsqueeze(-2)
    sensed = x[..., _SENSED:_SENSED + 1] > 0.5
    if frame in ("target", "relative"):
        own = torch.where(sensed, x[..., _POS] - x[..., _TGT], x[..., _POS] - o[..., 2:]) / PLAN_UNIT
        if frame == "relative":
            own = own - (o[..., :2] - o[..., 2:]) / PLAN_UNIT
    else:
        own = (x[..., _POS] - o[..., :2]) / PLAN_UNIT
    tgt = torch.where(sensed, x[..., _TGT] - o[..., 2:], torch.zeros_like(x[..., _TGT])) / PLAN_UNIT
    return torch.cat([x[..., :4], own, tgt, x[..., _SENSED:]], -1)


def planned_relative_positions(x: torch.Tensor, plan_norm, origin: torch.Tensor,
                               frame: str = "target") -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised plans (B, M, H, F) -> each hunter's planned position relative to the planned
    target [m] (B, M, H, 2) and whether the target is sensed at that step (B, H) (hunter 0's
    view: the shared picture); the inverse of :func:`to_plan_frame` for the positions, with the
    plans' frame origins ``origin`` (B, M, 4) [m]."""
    raw = x * plan_norm.std + plan_norm.mean
    own = raw[..., _POS] * PLAN_UNIT
    o = origin.unsqueeze(-2)
    if frame == "displacement":
        own = own + o[..., :2] - (raw[..., _TGT] * PLAN_UNIT + o[..., 2:])
    elif frame == "relative":
        own = own + o[..., :2] - o[..., 2:]
    return own, raw[:, 0, :, _SENSED] > 0.5
