"""The covert guard's one-step predictor: where each hunter will be after a decision.

The guard does not trust the wrapped policy's intent: it runs the vehicle model itself
(:class:`~covert_hunt.physics.dynamics.VehicleDynamics`: the world's RK4, autopilot and contacts
with the rocks and walls the hunter observes) from a state rebuilt from the hunter's observation,
for the proposal and for every candidate the search may offer instead.
"""

from __future__ import annotations

import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.physics.dynamics import PSI, PSI_REF, STATE_DIM, U_REF, Contacts, U, V, VehicleDynamics, X, Y
from covert_hunt.world import scenario

#: a hunter slower than this [m/s] (a tenth of V_1 = 0.3 m/s) is at rest: it is offered turns on the spot
_AT_REST = 0.03



class HunterPredictor:
    """One decision of the hunters' vehicles, predicted from what they observe; ``clearance`` [m]
    is the distance from a rock, a wall or a teammate under which a candidate is :meth:`blocked`."""

    def __init__(self, cfg: EnvConfig, layout, clearance: float):
        self.cfg, self.layout, self.clearance = cfg, layout, clearance
        self.dynamics = VehicleDynamics(cfg.dynamics)

    def rebuild_states(self, obs: np.ndarray, view) -> np.ndarray:
        """Each hunter's vehicle state (B, M, 8) as its observation gives it: position, heading
        and velocity (taken as through-water: the current is not observed), no turn rate, the
        autopilot's references at the present heading and surge."""
        heading = self.layout.take(np.asarray(obs, float), "heading")
        psi = np.arctan2(heading[..., 1], heading[..., 0])
        c, s = np.cos(psi), np.sin(psi)
        vx, vy = view.velocity[..., 0], view.velocity[..., 1]
        st = np.zeros(view.hunters.shape[:2] + (STATE_DIM,))
        st[..., X], st[..., Y], st[..., PSI], st[..., PSI_REF] = view.hunters[..., 0], view.hunters[..., 1], psi, psi
        st[..., U], st[..., V] = c * vx + s * vy, -s * vx + c * vy
        st[..., U_REF] = np.maximum(st[..., U], 0.0)
        return st

    def advance(self, states: np.ndarray, actions: np.ndarray, obstacles: np.ndarray | None = None) -> np.ndarray:
        """Vehicle states (b, ..., 8) after one decision from ``states`` under ``actions`` (b, ..., 2).

        With ``obstacles`` (b, K, 3), episode b's as the hunters observe them, each vehicle meets
        the rocks and the walls as the world resolves them (at every substep; teammates are not
        modelled: each candidate is predicted on its own)."""
        w = self.cfg.world
        run = np.array(np.broadcast_to(states, actions.shape[:-1] + (STATE_DIM,)))
        commands = scenario.actions_to_commands(actions, w.hunter_max_speed)
        if obstacles is None or w.contact_checks != "substep":
            self.dynamics.advance(run, commands, w.hunter_max_speed, w.hunter_max_accel, np.zeros(2),
                                  w.decision_period)
            return run
        per_episode = int(np.prod(run.shape[1:-1]))
        rocks = np.ascontiguousarray(np.repeat(obstacles, per_episode, axis=0), dtype=float)
        flat = run.reshape(-1, STATE_DIM)
        n = len(flat)
        self.dynamics.advance_flat(flat, np.ascontiguousarray(commands.reshape(n, 2)), np.full(n, w.hunter_max_speed),
                                   np.full(n, w.hunter_max_accel), np.zeros((n, 2)), np.ones(n, dtype=bool),
                                   w.decision_period, contacts=Contacts(rocks, 0, w.arena_size, 0.0))
        return flat.reshape(run.shape)

    def advance_where(self, states: np.ndarray, actions: np.ndarray, obstacles: np.ndarray, where: np.ndarray,
                      out: np.ndarray | None = None) -> np.ndarray:
        """:meth:`advance` of the vehicles ``where`` (b, ...) is true only; the others keep their
        ``states`` (b, ..., 8), or what ``out`` holds when given (written in place and returned).
        Each vehicle is integrated on its own, so those advanced end exactly as in a call over them all."""
        out = np.array(states) if out is None else out
        b = np.nonzero(where)[0]  # each chosen vehicle's episode, for its obstacles
        if len(b):
            out[where] = self.advance(states[where][:, None], actions[where][:, None], obstacles[b])[:, 0]
        return out

    def predict(self, states: np.ndarray, actions: np.ndarray, obstacles: np.ndarray | None = None) -> np.ndarray:
        """Positions [m] (b, ..., 2) after one decision from ``states`` (b, ..., 8) under ``actions``
        (b, ..., 2), among ``obstacles`` (b, K, 3) when given (:meth:`advance`)."""
        return self.advance(states, actions, obstacles)[..., [X, Y]]

    def candidates(self, proposed: np.ndarray, states: np.ndarray, headings: int) -> tuple[np.ndarray, np.ndarray]:
        """The candidates' actions for this decision and for the next ones, (B, M, C, 2) each: the
        proposal, stop, each bearing at full speed, and each bearing at half speed — or, for a
        hunter at rest (``states`` (B, M, 8)), each bearing turned to in place and then driven
        at full speed. Held for every decision but that last kind: a vehicle starts slowly
        (a = 0.01 m/s^2) and turns round only in about 2.6 decisions, so a hunter stopped facing
        a wall or a teammate found no held candidate that freed it within the lookahead; from
        rest it turns on the spot (the reference's acceleration cap is u_ref r_ref)."""
        B, M = proposed.shape[:2]
        H = headings
        heading = np.broadcast_to(np.linspace(-1.0, 1.0, H, endpoint=False), (B, M, H))
        full, half, still = (np.stack([heading, np.full((B, M, H), v)], -1) for v in (1.0, 0.0, -1.0))
        rest = (np.hypot(states[..., U], states[..., V]) < _AT_REST)[..., None, None]
        stop = np.stack([proposed[..., 0], -np.ones((B, M))], -1)[:, :, None]
        first = np.concatenate([proposed[:, :, None], stop, full, np.where(rest, still, half)], 2)
        later = np.concatenate([proposed[:, :, None], stop, full, np.where(rest, full, half)], 2)
        return first, later

    def room(self, pos: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """Distance [m] from positions (b, ..., 2) to the nearest wall or obstacle surface."""
        size = self.cfg.world.arena_size
        room = np.minimum(pos, size - pos).min(axis=-1)
        if obstacles.shape[1]:
            rocks = obstacles.reshape((len(obstacles),) + (1,) * (pos.ndim - 2) + obstacles.shape[1:])
            gap = np.linalg.norm(pos[..., None, :] - rocks[..., :2], axis=-1) - rocks[..., 2]
            room = np.minimum(room, np.where(rocks[..., 2] > 0, gap, np.inf).min(axis=-1))
        return room

    def blocked(self, pos: np.ndarray, start: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """Candidate end positions (b, M, C, 2) that come within ``clearance`` of a wall, an
        obstacle or a teammate's present position (``min_separation`` + ``clearance``), nearer than
        the hunter is now (``start`` (b, M, 2)): a hunter already close to one may still move
        (by a metre of slack, along it), but not further in."""
        room = self.room(pos, obstacles)
        # a metre of slack: a hunter pressed against a rock (room ~0) may still slide along it
        blocked = (room < self.clearance) & (room < self.room(start, obstacles)[..., None] - 1.0)
        # Teammates, where they are now: each candidate is predicted alone, and a hunter that drives
        # into a teammate is stopped by it (the world's contacts), so the prediction would lie.
        M, sep = start.shape[1], self.cfg.world.min_separation
        for j in range(M):
            gap = np.linalg.norm(pos - start[:, None, j, None], axis=-1)          # (b, M, C)
            gap_now = np.linalg.norm(start - start[:, j, None], axis=-1)[..., None]
            into = (gap < sep + self.clearance) & (gap < gap_now - 1.0)
            into[:, j] = False
            blocked |= into
        return blocked
