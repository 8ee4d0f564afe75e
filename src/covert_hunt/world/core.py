"""The batched simulator core: B independent episodes of the covert hunt, stepped at once.

Everything that simulates the game (datasets, evaluation, the PettingZoo and Gymnasium
adapters) drives this one class. Arrays carry a leading episode axis B; vehicles are indexed
``0..M-1`` for the hunters (hunter 0 carries the jammer, hunters 1..M-1 transmit in their own
TDMA slots) and ``M`` for the target.

Randomness is explicit: each episode owns a ``numpy.random.Generator`` seeded from its stream's
entropy ``(purpose, seed, episode index, reset count)`` (:mod:`covert_hunt.world.seeding`), so a
batch of B episodes reproduces B single-episode runs exactly, a dataset can be replayed from its
seed, and no evaluation replays a dataset's episodes. Noisy sensing of the target
(``config.SensingConfig``) draws from a second generator spawned from the same entropy, so it
changes no other draw; the alert-gated target's speed limit (``world/evasion.py``) is the
world's, not its policy's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from covert_hunt.config import ConfigError, EnvConfig, validate
from covert_hunt.physics import covert
from covert_hunt.physics.dynamics import PSI, PSI_REF, STATE_DIM, Contacts, VehicleDynamics, X, Y, ground_velocity
from covert_hunt.world import arena, observe, scenario, seeding
from covert_hunt.world.current import current_velocity, initial_current, step_current
from covert_hunt.world.evasion import SpeedGate

#: Version of the environment's dynamics, observations and rewards. Bump on any change.
ENV_VERSION = 0
ENV_ID = f"covert_hunt_v{ENV_VERSION}"
_NEVER = np.iinfo(np.int64).max // 2
# Decisions of per-episode randomness drawn at once: per-step draws then cost no Python loop
# over episodes, and each episode's stream stays its own (batch == single runs).
_CHUNK = 64


@dataclass
class StepInfo:
    """What happened in one decision step, per episode (arrays with leading axis B)."""

    kl: np.ndarray            # per-step D = sum over transmitters of D(beta_i, L)  (B,)
    covert_ok: np.ndarray     # D <= 2 eps^2  (B,)
    beta: np.ndarray          # beta_T of each transmitter slot  (B, M-1)
    detected: np.ndarray      # the target's radiometer decided H1 in some slot  (B,)
    captured: np.ndarray      # success this step  (B,)
    collisions: np.ndarray    # contact of each vehicle this step, hunters then target  (B, M+1)
    distances: np.ndarray     # hunter-target distances [m]  (B, M)
    max_gap: np.ndarray       # largest angular gap between hunters seen from the target [rad]
    target_sensed: np.ndarray  # some hunter within R_1 of the target  (B,)
    active: np.ndarray        # episodes that were still running and stepped  (B,)
    # deepest any vehicle went into an obstacle or through a wall before being put back [m], and
    # the closest two hunters came [m], over the checks of the decision (world.contact_checks)
    contact_depth: np.ndarray | None = None      # (B, M+1)
    closest_hunters: np.ndarray | None = None    # (B,)
    reward_terms: dict = field(default_factory=dict)


class HuntWorld:
    """B episodes of M hunters chasing one eavesdropping target."""

    def __init__(self, cfg: EnvConfig | None = None, batch_size: int = 1):
        self.cfg = validate(cfg or EnvConfig())
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        w = self.cfg.world
        self.B, self.M, self.K = batch_size, w.num_hunters, w.num_obstacles
        self.N = self.M + 1
        self.dynamics = VehicleDynamics(self.cfg.dynamics)
        # an alert-gated target's top speed is its sprint (world/evasion.py caps it each decision)
        self.vmax = np.array([w.hunter_max_speed] * self.M + [scenario.target_top_speed(self.cfg)])
        self.amax = np.array([w.hunter_max_accel] * self.M + [w.target_max_accel])
        self._vmax_flat = np.tile(self.vmax, self.B)
        self._amax_flat = np.tile(self.amax, self.B)
        self.hunter_layout = scenario.hunter_layout(self.M, self.K)
        self.target_layout = scenario.target_layout(self.M, self.K)
        self.kl_bound = covert.covert_bound(self.cfg.covert.epsilon)
        a = self.cfg.acoustics
        self._channel = dict(f_khz=a.frequency_khz, spreading=a.spreading,
                             bandwidth_hz=a.bandwidth_hz, shipping=a.shipping, wind_mps=a.wind_mps)
        self.vehicles = np.zeros((self.B, self.N, STATE_DIM))
        self.obstacles = np.zeros((self.B, self.K, 3))
        self.current_state = np.zeros((self.B, 2))
        self.t = np.zeros(self.B, dtype=np.int64)
        self.done = np.ones(self.B, dtype=bool)
        self.captured = np.zeros(self.B, dtype=bool)
        self.known_pos = np.zeros((self.B, self.M, 2))
        self.known_age = np.full((self.B, self.M), _NEVER, dtype=np.int64)
        self.alert_age = np.full(self.B, _NEVER, dtype=np.int64)
        self.rngs: list[np.random.Generator | None] = [None] * self.B
        self._chi2 = np.ones((self.B, _CHUNK, self.M - 1))
        self._normals = np.zeros((self.B, _CHUNK, 2))
        self._cursor = np.zeros(self.B, dtype=np.int64)
        # the hunters' sensing of the target (config.SensingConfig): its own generators, so that
        # exact sensing draws nothing and noisy sensing leaves every other draw as it was
        self._sensing_rngs: list[np.random.Generator | None] = [None] * self.B
        self._sensing_draws = np.zeros((self.B, _CHUNK, 3))  # two normals (error), one uniform (dropout)
        self._no_error, self._all_kept = np.zeros((self.B, 2)), np.ones(self.B, dtype=bool)
        self._exact_sensing = self.cfg.sensing.exact  # read on every observation: decided once
        self.speed_gate = SpeedGate(self.cfg, self.B) if self.cfg.evasion.gated else None
        self.cusum = np.zeros(self.B)
        self._seed: int | None = None
        self._stream, self._first = "env", 0
        self._resets = np.zeros(self.B, dtype=np.int64)

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, mask: np.ndarray | None = None,
              episode_seeds: list | None = None, stream: str = "env", first_episode: int = 0) -> None:
        """(Re)start the episodes in ``mask`` (all by default).

        ``seed`` fixes the batch's base seed; the k-th start of episode b is seeded from
        :func:`~covert_hunt.world.seeding.episode_entropy` ``(stream, seed, first_episode + b, k)``,
        so the episodes of one purpose (``collect``, ``train-eval``, ``validation``, ``test``,
        ``env``) never replay another's; ``reset(seed=s, stream=p, first_episode=b)`` on a world of
        one episode replays episode b of a batch as a single run. ``episode_seeds`` (one raw entropy
        value or tuple per episode) overrides the streams, for a caller that manages its own.
        """
        if seed is not None:
            self._seed = int(seed)
            self._resets[:] = 0
            self._stream, self._first = stream, int(first_episode)
            seeding.episode_entropy(stream, self._seed, self._first)  # one line for a bad stream or seed
        elif self._seed is None:
            self._seed = int(np.random.SeedSequence().entropy % (2**63))
            self._stream, self._first = stream, int(first_episode)
        mask = np.ones(self.B, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        for b in np.flatnonzero(mask):
            entropy = episode_seeds[b] if episode_seeds is not None else \
                seeding.episode_entropy(self._stream, self._seed, self._first + b, self._resets[b])
            self._resets[b] += 1
            self.rngs[b] = rng = np.random.default_rng(entropy)
            if not self._exact_sensing:
                self._sensing_rngs[b] = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(1,)))
            self._reset_episode(b, rng)

    def _reset_episode(self, b: int, rng: np.random.Generator) -> None:
        w = self.cfg.world
        start = np.array([w.start_x, w.start_y])
        angles = 2 * np.pi * np.arange(self.M) / self.M + rng.uniform(-np.pi, np.pi)
        hunters = start + w.start_spread * np.stack([np.cos(angles), np.sin(angles)], -1)
        for _ in range(10000):
            target = rng.uniform(0.0, w.arena_size, size=2)
            if np.linalg.norm(target - start) >= w.target_min_start_distance:
                break
        else:
            raise arena.LayoutError("no target start point at world.target_min_start_distance "
                                    "from the hunters' start; lower it")
        self.obstacles[b] = arena.sample_obstacles(rng, w, np.vstack([hunters, target]))
        self.vehicles[b] = 0.0
        self.vehicles[b, :self.M, X], self.vehicles[b, :self.M, Y] = hunters[:, 0], hunters[:, 1]
        self.vehicles[b, self.M, X], self.vehicles[b, self.M, Y] = target
        heading = rng.uniform(-np.pi, np.pi, size=self.N)
        self.vehicles[b, :, PSI] = heading
        self.vehicles[b, :, PSI_REF] = heading
        self.current_state[b] = initial_current(rng, w) if w.current else 0.0
        self._draw_chunk(b)
        self.t[b] = 0
        self.done[b] = False
        self.captured[b] = False
        self.known_age[b] = _NEVER
        self.known_pos[b] = 0.0
        self.alert_age[b] = _NEVER
        self.cusum[b] = 0.0
        if self.speed_gate is not None:
            self.speed_gate.reset(b)
        self._update_passive_sonar(np.eye(self.B, dtype=bool)[b])

    # ------------------------------------------------------------------- step
    def step(self, hunter_actions: np.ndarray, target_actions: np.ndarray):
        """Advance every running episode by one decision period T_d.

        ``hunter_actions`` (B, M, 2) and ``target_actions`` (B, 2) are normalised actions in
        [-1, 1]^2 (see :func:`scenario.actions_to_commands`). Finished episodes stay frozen
        until reset. Returns ``(reward (B,), terminated (B,), truncated (B,), StepInfo)``.
        """
        w = self.cfg.world
        actions = np.concatenate([np.asarray(hunter_actions, dtype=float).reshape(self.B, self.M, 2),
                                  np.asarray(target_actions, dtype=float).reshape(self.B, 1, 2)], 1)
        if not np.all(np.isfinite(actions)):
            raise ValueError("actions contain NaN or inf; policies must output finite values")
        active = ~self.done
        commands = scenario.actions_to_commands(actions, self.vmax).reshape(-1, 2)
        if self.speed_gate is not None:  # the alarm, not the policy, decides how fast the target can go
            self._vmax_flat.reshape(self.B, self.N)[:, self.M] = self.speed_gate.limits()
        water = np.repeat(self._water(), self.N, axis=0)
        inside = None
        if w.contact_checks == "substep":  # contacts where they happen, at every RK4 substep
            inside = Contacts(self.obstacles, self.M, w.arena_size, w.min_separation)
        during = self.dynamics.advance_flat(self.vehicles.reshape(-1, STATE_DIM), commands, self._vmax_flat,
                                            self._amax_flat, water, np.repeat(active, self.N), w.decision_period,
                                            contacts=inside)
        if not np.all(np.isfinite(self.vehicles)):
            raise ConfigError(f"the vehicle dynamics diverged with dynamics.dt = {self.cfg.dynamics.dt} s "
                              "for these speed/acceleration limits; lower dynamics.dt (e.g. 0.1)")
        if during is None:  # "decision": what the check after the decision finds is all there is
            depth, closest = arena.contact_depths(self.vehicles, self.obstacles, w.arena_size, self.M)
            collisions = np.zeros((self.B, self.N), dtype=bool)
        else:
            hit, depth, closest = during
            collisions, depth = hit.reshape(self.B, self.N), depth.reshape(self.B, self.N)
        # a last settling pass (inside the integration it finds nothing to do but in rare
        # corners: a push off one surface onto another)
        collisions = collisions | arena.resolve_contacts(self.vehicles, self.obstacles, active, w.min_separation,
                                                         self.M, w.arena_size)

        hunters, target = self.hunter_positions(), self.target_position()
        dist = self._distances()
        beta = scenario.transmitter_snr(dist, self.cfg)
        kl = covert.kl_divergence(beta, self.cfg.covert.channel_uses).sum(axis=-1)
        covert_ok = kl <= self.kl_bound
        detected_slots = self._radiometer(dist[:, 0], beta, active)
        detected = detected_slots.any(axis=-1)
        self._update_knowledge(detected_slots, active)
        if self.speed_gate is not None:
            self.speed_gate.update(detected, active)

        gap = scenario.max_angular_gap(hunters, target, w.arena_size, w.wall_block_distance)
        captured = scenario.is_captured(dist, gap, self.cfg) & active
        reward, terms = scenario.hunter_reward(hunters, target, collisions[:, :self.M], covert_ok, self.cfg,
                                                captured)
        reward = np.where(active, reward, 0.0)

        self.t += active
        self.captured |= captured
        terminated = captured
        truncated = active & ~captured & (self.t >= w.max_steps)
        self.done |= terminated | truncated
        self._advance_randomness(active)
        info = StepInfo(kl=np.where(active, kl, 0.0), covert_ok=covert_ok & active, beta=beta,
                        detected=detected & active, captured=captured, collisions=collisions,
                        distances=dist, max_gap=gap, target_sensed=self.target_sensed(),
                        active=active, contact_depth=np.where(active[:, None], depth, 0.0),
                        closest_hunters=np.where(active, closest, np.inf), reward_terms=terms)
        return reward, terminated, truncated, info

    def _draw_chunk(self, b: int) -> None:
        rng, L = self.rngs[b], self.cfg.covert.channel_uses
        self._chi2[b] = rng.chisquare(L, size=self._chi2.shape[1:]) / L
        if self.cfg.world.current:
            self._normals[b] = rng.standard_normal(self._normals.shape[1:])
        if (sensing := self._sensing_rngs[b]) is not None:
            self._sensing_draws[b, :, :2] = sensing.standard_normal((_CHUNK, 2))
            self._sensing_draws[b, :, 2] = sensing.random(_CHUNK)
        self._cursor[b] = 0

    def _radiometer(self, jam_dist, beta, active):
        """The target listens to each transmitter's slot and draws Y (eq. 7).

        ``radiometer``: a slot is detected when Y > alpha* (eq. 8), each step on its own.
        ``sequential``: the target sums the readings' log-likelihood ratios in a CUSUM and
        detects every slot when the sum reaches ``covert.sequential_threshold`` (then restarts).
        """
        a, c = self.cfg.acoustics, self.cfg.covert
        noise = covert.noise_at_target(jam_dist, jammer_power_w=a.jammer_power_w, **self._channel)
        chi2 = self._chi2[np.arange(self.B), self._cursor]
        y = covert.radiometer_from_chi2(chi2, noise[:, None], beta)
        if c.detector == "radiometer":
            return covert.radiometer_decides_h1(y, noise[:, None], beta) & active[:, None]
        llr = covert.log_likelihood_ratio(y, noise[:, None], beta, c.channel_uses).sum(axis=-1)
        self.cusum = np.where(active, np.maximum(0.0, self.cusum + llr), self.cusum)
        alarm = active & (self.cusum >= c.sequential_threshold)
        self.cusum[alarm] = 0.0
        return np.broadcast_to(alarm[:, None], beta.shape).copy()

    def _update_knowledge(self, detected_slots, active):
        """A detection reveals the transmitter's position to the target and raises its alert."""
        self.known_age += active[:, None]
        self.alert_age += active
        revealed = np.zeros_like(self.known_age, dtype=bool)
        revealed[:, 1:] = detected_slots
        self.known_pos[revealed] = self.vehicles[:, :self.M, X:Y + 1][revealed]
        self.known_age[revealed] = 0
        self.alert_age[detected_slots.any(-1)] = 0
        self._update_passive_sonar(active)

    def _update_passive_sonar(self, mask):
        near = (self._distances() <= self.cfg.world.target_sensing_radius) & mask[:, None]
        self.known_pos[near] = self.vehicles[:, :self.M, X:Y + 1][near]
        self.known_age[near] = 0

    def _advance_randomness(self, active):
        """Step the current with this decision's draws, then move every running cursor on."""
        if self.cfg.world.current:
            noise = self._normals[np.arange(self.B), self._cursor]
            stepped = step_current(self.current_state.T, noise.T, self.cfg.world).T
            self.current_state[active] = stepped[active]
        self._cursor += active
        for b in np.flatnonzero(self._cursor >= _CHUNK):
            self._draw_chunk(b)

    # ------------------------------------------------------------ observations
    def hunter_positions(self) -> np.ndarray:
        """(B, M, 2) [m], a copy."""
        return self.vehicles[:, :self.M, X:Y + 1].copy()

    def target_position(self) -> np.ndarray:
        """(B, 2) [m], a copy."""
        return self.vehicles[:, self.M, X:Y + 1].copy()

    def _distances(self) -> np.ndarray:
        """Hunter-target distances (B, M) [m]."""
        rel = self.vehicles[:, :self.M, X:Y + 1] - self.vehicles[:, self.M:, X:Y + 1]
        return np.hypot(rel[..., 0], rel[..., 1])

    def target_sensed(self) -> np.ndarray:
        """Some hunter is within R_1 of the target and this decision's measurement arrived: the
        hunters share its position (section II-D; ``sensing.dropout`` loses a measurement)."""
        within = np.any(self._distances() < self.cfg.world.sensing_radius, axis=-1)
        return within if self._exact_sensing else within & self._sensing_now()[1]

    def sensed_target(self) -> tuple[np.ndarray, np.ndarray]:
        """What the hunters sense of the target this decision: its measured position (B, 2) [m]
        (exact, or with ``sensing.target_noise`` / sqrt(``target_sensors``) of Gaussian error,
        held inside the arena) and whether it is sensed (B,) (docs/model.md, "Sensing")."""
        true = self.vehicles[:, self.M, X:Y + 1].copy()
        if self._exact_sensing:
            return true, self.target_sensed()
        error, kept = self._sensing_now()
        within = np.any(self._distances() < self.cfg.world.sensing_radius, axis=-1)
        return np.clip(true + error, 0.0, self.cfg.world.arena_size), within & kept

    def _sensing_now(self) -> tuple[np.ndarray, np.ndarray]:
        """This decision's sensing error (B, 2) [m] and whether its measurement arrived (B,)."""
        if self._exact_sensing:
            return self._no_error, self._all_kept
        s = self.cfg.sensing
        draws = self._sensing_draws[np.arange(self.B), self._cursor]
        return s.sigma * draws[:, :2], draws[:, 2] >= s.dropout

    def _water(self) -> np.ndarray:
        """Water velocity (B, 2) [m/s]."""
        if not self.cfg.world.current:
            return np.zeros((self.B, 2))
        return current_velocity(self.current_state)

    def alerted(self) -> np.ndarray:
        return self.alert_age < self.cfg.world.alert_memory

    def _common(self, vehicles: slice):
        """Own velocity, heading, position and time of a slice of the vehicles: (B, n, 7)."""
        w = self.cfg.world
        veh = self.vehicles[:, vehicles]
        vel = ground_velocity(veh, self._water()[:, None]) / self.vmax[vehicles, None]
        pos = scenario.normalise_position(veh[..., X:Y + 1], w.arena_size)
        time = np.broadcast_to((self.t / w.max_steps)[:, None, None], veh.shape[:2] + (1,))
        return np.concatenate([vel, np.cos(veh[..., PSI:PSI + 1]), np.sin(veh[..., PSI:PSI + 1]), pos, time], -1)

    def _obstacle_features(self):
        size = self.cfg.world.arena_size
        obs = self.obstacles / size
        obs[..., :2] = 2.0 * obs[..., :2] - 1.0   # normalise_position, as a fraction of the arena
        return obs.reshape(self.B, 3 * self.K)

    def hunter_observations(self) -> np.ndarray:
        """(B, M, obs_dim) float32, laid out by :attr:`hunter_layout` (eq. 14)."""
        w = self.cfg.world
        out = np.empty((self.B, self.M, self.hunter_layout.dim), dtype=np.float32)
        error, kept = self._sensing_now()
        observe.hunter_observations(self.vehicles, self.obstacles, self.t / w.max_steps, self._water(),
                                    self.vmax, float(w.arena_size), float(w.sensing_radius), error, kept,
                                    not self._exact_sensing, out)
        return out

    def target_observation(self) -> np.ndarray:
        """(B, obs_dim) float32, laid out by :attr:`target_layout`."""
        w = self.cfg.world
        out = np.empty((self.B, self.target_layout.dim), dtype=np.float32)
        observe.target_observation(self.vehicles, self.obstacles, self.t / w.max_steps, self._water(),
                                   self.vmax, float(w.arena_size), self.known_pos,
                                   self.known_age <= w.alert_memory, self.alerted(), out)
        return out

    def global_state(self) -> np.ndarray:
        """(B, state_dim) float32: every vehicle's own features and the obstacles (for CTDE)."""
        own = self._common(slice(0, self.N)).reshape(self.B, -1)
        return np.concatenate([own, self._obstacle_features()], -1).astype(np.float32)
