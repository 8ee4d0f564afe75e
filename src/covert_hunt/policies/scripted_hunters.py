"""Scripted hunter controllers: a covert-aware encirclement and a greedy pursuer.

Both act on the hunters' observations only. Every hunter's observation carries the same
shared picture (own and teammates' positions, the target when sensed), so one joint
computation equals M decentralised ones.
"""

from __future__ import annotations

import numpy as np

from covert_hunt.policies.base import Policy, avoidance, cap_norm, target_velocity_step, velocity_to_action
from covert_hunt.policies.decode import decode_hunters
from covert_hunt.world.scenario import CovertRadius


class _Pursuer(Policy):
    """Shared plumbing: target-velocity estimate, search when blind, obstacle avoidance."""

    def __init__(self, cfg, reach: float = 60.0, gain: float = 0.02, roles=None):
        super().__init__(cfg)
        self.reach, self.gain = reach, gain
        # roles[k] = the hunter this controller drives as role k (role 0 jams). A permutation
        # other than the identity is a wrong role assignment: the physical jammer is hunter 0.
        M = cfg.world.num_hunters
        self.roles = np.arange(M) if roles is None else np.asarray(roles)
        if sorted(self.roles.tolist()) != list(range(M)):
            raise ValueError(f"roles must be a permutation of 0..{M - 1}, got {list(self.roles)}")
        self._prev = None
        self._vel = None

    def reset(self, batch_size, mask=None):
        if self._prev is None or self._prev.shape[0] != batch_size or mask is None:
            self._prev = np.full((batch_size, 2), np.nan)
            self._vel = np.zeros((batch_size, 2))
        else:
            self._prev[mask] = np.nan
            self._vel[mask] = 0.0

    def _target_velocity(self, target, sensed):
        if self._prev is None or self._prev.shape[0] != target.shape[0]:
            self.reset(target.shape[0])
        self._vel, self._prev = target_velocity_step(self._vel, self._prev, target, sensed,
                                                     self.cfg.world.decision_period)
        return cap_norm(self._vel, self.cfg.world.target_max_speed)

    wall_margin = 20.0  # metres the controllers keep their aim points off the walls

    def _inside_bearing(self, target, radius, angle):
        """The bearing nearest ``angle`` whose point at ``radius`` from ``target`` lies inside
        the arena: a slot behind a wall is moved round the circle, never pulled closer."""
        size, m = self.cfg.world.arena_size, self.wall_margin
        point = target + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
        blocked = ~np.all((point >= m) & (point <= size - m), axis=-1)
        if not blocked.any():  # the usual case: the slot itself is free (offset 0 wins below)
            return angle
        angle, out = angle[blocked], angle.copy()
        target, radius = target[blocked], radius[blocked]
        offsets = np.linspace(-np.pi, np.pi, 73)[:-1]   # offsets[36] == 0.0 exactly
        cand = angle[:, None] + offsets[None, :]
        pts = target[:, None] + radius[:, None, None] * np.stack([np.cos(cand), np.sin(cand)], -1)
        inside = np.all((pts >= m) & (pts <= size - m), axis=-1)
        score = np.where(inside, np.abs(offsets)[None], np.inf)
        best = np.argmin(score, axis=1)
        out[blocked] = np.where(inside.any(1), cand[np.arange(len(best)), best], angle)
        return out

    def _search_point(self, view):
        """Blind hunters head for the arena centre (from there R_1 covers almost everything)."""
        size = self.cfg.world.arena_size
        return np.broadcast_to(np.array([size / 2, size / 2]), view.target.shape)

    def act(self, obs):
        w = self.cfg.world
        view = decode_hunters(obs, self.hunter_layout, w.arena_size, w.hunter_max_speed)
        view.hunters, view.velocity = view.hunters[:, self.roles], view.velocity[:, self.roles]
        tvel = self._target_velocity(view.target, view.sensed)
        target = np.where(view.sensed[:, None], view.target, self._search_point(view))
        desired = self._desired_velocity(view, target, np.where(view.sensed[:, None], tvel, 0.0))
        desired = desired + w.hunter_max_speed * avoidance(view.hunters, view.obstacles,
                                                           w.arena_size, self.reach)
        actions = np.empty_like(desired)
        actions[:, self.roles] = velocity_to_action(desired, w.hunter_max_speed)
        return actions

    def _desired_velocity(self, view, target, tvel):
        raise NotImplementedError


class CovertEncirclement(_Pursuer):
    """Covert-aware encirclement (``covert``), the expert behaviour.

    * Hunter 0, the jammer, intercepts the target and holds ``jammer_standoff`` metres from it:
      close jamming is what makes the transmitters' beta small (beta ~ (P_S/N_j) A(d_j)/A(d_s)).
    * Transmitters k = 1..M-1 hold slots at bearing (jammer bearing + 2 pi k / M) around the
      target, at the smallest radius that keeps the summed per-step D under
      ``margin`` * 2 eps^2 given the jammer's current distance (a table solved from eq. 10 with
      the physics functions); when that radius is beyond reach they keep their distance, sliding
      round the target, so the ring closes as the jammer does.
    """

    name = "covert"
    plans_covertly = True  # its transmitters' radius is solved from eq. 10 every decision

    def __init__(self, cfg, jammer_standoff: float = 15.0, margin: float = 0.6, **kw):
        super().__init__(cfg, **kw)
        self.jammer_standoff, self.margin = jammer_standoff, margin
        self._radius = CovertRadius(cfg, margin)

    def min_transmitter_radius(self, jammer_distance):
        """Smallest transmitter-target distance that keeps the step covert [m]."""
        return self._radius(jammer_distance)

    def _desired_velocity(self, view, target, tvel):
        w = self.cfg.world
        M, V1 = self.cfg.world.num_hunters, w.hunter_max_speed
        rel = view.hunters - target[:, None]
        dist = np.maximum(np.linalg.norm(rel, axis=-1), 1e-6)
        radial = rel / dist[..., None]
        tangent = np.stack([-radial[..., 1], radial[..., 0]], -1)
        out = np.zeros_like(view.hunters)

        # Jammer: lead the target by the time it takes to close, stop at the standoff.
        lead = np.clip(dist[:, 0] / V1, 0.0, 300.0)[:, None]
        aim = target + tvel * lead + self.jammer_standoff * radial[:, 0]
        aim = np.clip(aim, self.wall_margin, w.arena_size - self.wall_margin)
        out[:, 0] = cap_norm(self.gain * 3 * (aim - view.hunters[:, 0]), V1) + tvel

        # Transmitters: polar slot-keeping around the target.
        jam_bearing = np.arctan2(rel[:, 0, 1], rel[:, 0, 0])
        radius = self.min_transmitter_radius(dist[:, 0])
        capture_radius = 0.9 * w.attack_radius
        for k in range(1, M):
            slot = self._inside_bearing(target, np.maximum(radius, 0.5 * capture_radius),
                                        jam_bearing + 2 * np.pi * k / M)
            bearing = np.arctan2(rel[:, k, 1], rel[:, k, 0])
            err = (slot - bearing + np.pi) % (2 * np.pi) - np.pi
            want = np.where(radius <= capture_radius, np.maximum(radius, 0.5 * capture_radius),
                            dist[:, k])
            v_rad = np.clip(self.gain * 3 * (want - dist[:, k]), -V1, V1)
            v_tan = np.clip(self.gain * dist[:, k] * err, -V1, V1)
            # Never let sliding round eat the speed needed to back off to a covert radius.
            v_tan *= np.sqrt(np.clip(1 - (v_rad / V1) ** 2, 0.0, 1.0))
            out[:, k] = v_rad[:, None] * radial[:, k] + v_tan[:, None] * tangent[:, k] + tvel
        return out


class GreedyPursuit(_Pursuer):
    """Greedy encirclement (``greedy``): every hunter runs for its slot on a tight ring of
    ``ring`` metres around the target, ignoring covertness."""

    name = "greedy"

    def __init__(self, cfg, ring: float = 60.0, **kw):
        super().__init__(cfg, **kw)
        self.ring = ring

    def _desired_velocity(self, view, target, tvel):
        w = self.cfg.world
        M, V1 = w.num_hunters, w.hunter_max_speed
        rel0 = view.hunters[:, 0] - target
        base = np.arctan2(rel0[:, 1], rel0[:, 0])
        out = np.zeros_like(view.hunters)
        for k in range(M):
            ang = self._inside_bearing(target, np.full(len(base), self.ring), base + 2 * np.pi * k / M)
            dist = np.linalg.norm(view.hunters[:, k] - target, axis=-1)
            lead = np.clip(dist / V1, 0.0, 300.0)[:, None]
            slot = target + tvel * lead + self.ring * np.stack([np.cos(ang), np.sin(ang)], -1)
            out[:, k] = cap_norm(self.gain * 3 * (slot - view.hunters[:, k]), V1) + tvel
        return out


class RandomHunters(Policy):
    """Uniform random normalised actions (``random``), seeded."""

    name = "random"

    def __init__(self, cfg, seed: int = 0):
        super().__init__(cfg)
        self.rng = np.random.default_rng(seed)

    def act(self, obs):
        return self.rng.uniform(-1.0, 1.0, size=obs.shape[:2] + (2,))
