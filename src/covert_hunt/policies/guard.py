"""A covert guard: a safety filter that holds the per-step KL bound (eq. 10-11) at execution.

:class:`CovertGuard` wraps any hunter :class:`~covert_hunt.policies.base.Policy` (scripted or
learned). Every decision it

1. predicts where each hunter will be at the end of the decision under the proposed action, by
   running the vehicle model itself (:class:`~covert_hunt.physics.dynamics.VehicleDynamics`: the
   world's RK4, autopilot, and contacts with the rocks and walls the hunter observes) from a state
   rebuilt from the hunter's observation, and where the target will be from the guard's own filter
   of the target's sensed motion;
2. computes the step's D with the game's own function (:func:`scenario.step_divergence`), at its
   worst for a target ``target_uncertainty`` metres off its prediction (:meth:`CovertGuard.divergence`);
3. if D <= ``margin`` * 2 eps^2, returns the proposal untouched. Otherwise it searches joint
   actions: for each hunter the proposal, "stop" and ``headings`` bearings at full and half speed
   (a hunter at rest: turned to on the spot, then driven at full speed), each predicted for two
   decisions. It returns the combination that changes the fewest hunters and, among those, the
   least (heading difference / pi plus speed difference / V_1) whose worst-case D stays under the
   budget at the end of this decision and of the next. "Jam closer" and "transmit from further
   out" come out of the search by themselves, because D falls with both. Candidates that end
   within ``clearance`` of a rock, a wall or a teammate (nearer than now) are not offered, nor
   joint combinations that drive two hunters through each other (:meth:`CovertGuard._apart`): the
   world would stop them, and the one-hunter-at-a-time prediction cannot see it;
4. when no candidate meets the budget, the cheapest under the bound itself for both decisions;
   when none is (the formation cannot be mended in one decision): while the formation has never
   been covert (the co-located start), the proposal untouched (``forming="keep"``: the policy opens
   the formation its own way, and the guard steps in at the first decision it can make covert;
   ``"calm"``, the cheapest combination no less covert than now, made the first covert step later);
   once it has been covert, the fastest way back (least D summed over ``recovery`` decisions, long
   enough to see a hunter turn round).

``viability=True`` also steps in when a covert proposal leads where no next action keeps the step
after under the bound. ``tier`` says which step decided each decision (:data:`TIERS`; the
evaluation reports violations per tier).

It reads only the hunters' observations (eq. 14), never the world, so it runs as the hunters could.
While no hunter senses the target it dead-reckons the last sensed position for ``memory``
decisions, then stops guarding (``blind="wait"``: without a target position D is unknown; with
R_1 = 800 m in the 1.2 km arena the target is nearly always sensed), or guards as if the target
were at the point of the arena beyond R_1 of every hunter where D is highest (``blind="worst"``).

Under sensing noise (``target_noise`` metres of Gaussian noise on every target position it uses;
``target_sensors`` = k fuses k independent measurements a decision) it filters the target's
position and velocity with a Kalman filter that knows the noise (:mod:`~covert_hunt.policies.target_filter`;
``target_filter``), and widens the worst case to hypot(``target_uncertainty``, z sigma_pred), sigma_pred
the filter's settled one-decision prediction error per axis (6.1 m for sigma = 10 m) and z =
``target_sigmas``: by default 1 for a policy that plans against the bound itself
(:attr:`Policy.plans_covertly`, whose formations keep slack) and 1.5 for any other (whose
formations sit at the edge of the bound, where the tail of the filter's error decides).
``covert_once="plausible"`` ends "forming" at the first decision whose D could be under the bound for
a target within that error of its estimate. ``guide_planner`` (on by default under noise) has a
wrapped diffusion planner with D-guided sampling plan for the guard's own worst case, so that it
proposes formations the guard keeps.

What it cannot guarantee: its predictions are one decision ahead from a rebuilt state (the
vehicle's internal reference filter and the current are not observed), the target's next position
is an extrapolation, and a formation too far from covert cannot be mended in one decision;
``stats`` counts interventions and decisions where no candidate met the budget. docs/guard.md
gives the options and where the guard stands; docs/guard_log.md every measurement behind its
defaults, dated.
"""

from __future__ import annotations

import math

import numpy as np

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.physics import covert
from covert_hunt.physics.dynamics import PSI, PSI_REF, STATE_DIM, U_REF, Contacts, U, V, VehicleDynamics, X, Y
from covert_hunt.policies import guard_search
from covert_hunt.policies.base import Policy, cap_norm, target_velocity_step
from covert_hunt.policies.decode import decode_hunters
from covert_hunt.policies.target_filter import TargetKalman
from covert_hunt.world import scenario

#: most joint combinations examined per guarded episode and decision; with M hunters the
#: number of candidate actions per hunter is the largest C with C**M under it (C = 34 for M = 3).
MAX_COMBINATIONS = 50_000

#: how the guard estimates the target's motion: the hunters' exponential velocity filter, or a
#: Kalman filter of position and velocity for a known sensing noise (``target_noise``); ``auto``:
#: the Kalman filter when there is sensing noise, the exponential one (exact) when there is none
TARGET_FILTERS = ("auto", "exponential", "kalman")

#: the Kalman filter's typical target acceleration as a fraction of the target's limit: least position
#: error on the mixed tier's 400 target tracks under sigma = 10 m (7.3 m RMS, against 8.6 m at 1/4)
KALMAN_ACCEL_FRACTION = 1 / 16

#: the Kalman filter's settled prediction errors (standard deviations) the worst case covers by
#: default, by what the wrapped policy knows of the bound: one for a policy that
#: plans against the bound itself (``Policy.plans_covertly``: the D-guided planners, the scripted
#: covert controllers), whose formations keep slack; one and a half for any other (BC, OMAR, MACQL),
#: whose formations sit at the edge of the bound, where the tail of the filter's error decides.
#: Under sigma = 10 m, each is the width that holds those policies (docs/guard.md, "Where it stands").
KALMAN_SIGMAS = 1.0
KALMAN_SIGMAS_UNPLANNED = 1.5

#: what the guard does while the formation has never been covert and nothing meets the bound:
#: ``keep`` (the default), the proposal untouched; ``calm``, the cheapest combination no less covert than now
FORMING = ("keep", "calm")

#: how the guard judges that a formation has met the bound once (and is no longer forming) under
#: sensing noise: at the target's estimate (the default), or wherever the target plausibly is
#: (best case within ``target_sigmas`` of the filter's error); the same without noise
COVERT_ONCE = ("estimate", "plausible")

#: what the guard does while no hunter senses the target (after ``memory`` decisions of dead
#: reckoning): ``wait``, nothing (D is unknown; the default), or ``worst``, guard as if the target
#: were where an unsensed target would hear the transmissions best
BLIND_RULES = ("wait", "worst")

#: which step of the search decided each decision (``CovertGuard.tier``, the evaluation's per-tier
#: violations): the target unknown (no guarding); the proposal kept (its worst-case D under the
#: budget); the cheapest combination under the budget; the cheapest under the bound itself (the
#: margin could not be kept); nothing under the bound while the formation is still forming (the
#: proposal, ``forming=keep``, or the calmest, ``calm``); nothing under the bound once it has been
#: covert (the fastest way back)
TIERS = ("blind", "kept", "margin", "bound", "forming", "recovering")
BLIND, KEPT, MARGIN, BOUND, FORMING_TIER, RECOVERING = range(len(TIERS))

#: a changed hunter costs this much more than any change of heading and speed, so the guard
#: first changes as few hunters as it can, then changes them as little as it can.
_CHANGE_COST = 10.0

#: a hunter slower than this [m/s] (a tenth of V_1 = 0.3 m/s) is at rest: it is offered turns on the spot
_AT_REST = 0.03


class CovertGuard(Policy):
    """Wraps ``policy`` so that every decision's predicted D stays under ``margin`` * 2 eps^2.

    After :meth:`act`: ``proposed_divergence`` and ``predicted_divergence`` (B,), the predicted
    worst-case D of the wrapped policy's actions and of the actions returned (NaN where the
    target is unknown), ``met`` (B,), whether the returned actions meet the budget (or were
    not changed), ``doomed`` (B,), proposals under the budget that ``viability`` rejected
    (no next action would keep the step after under the bound), and ``predicted_target`` (B, 2),
    where the target is expected at the end of the decision (NaN where unknown), and ``tier`` (B,),
    the index in :data:`TIERS` of the step that decided each episode's actions.
    """

    def __init__(self, policy: Policy, cfg: EnvConfig | None = None, margin: float = 0.5,
                 headings: int = 16, clearance: float = 5.0, memory: int = 15,
                 target_uncertainty: float = 3.0, smoothing: float = 0.6,
                 target_noise: float = 0.0, target_filter: str = "auto", viability: bool = True,
                 recovery: int = 5, forming: str = "keep", target_sensors: int = 1,
                 target_accel: float | None = None, target_sigmas: float | None = None,
                 covert_once: str = "estimate", blind: str = "wait", guide_planner: bool | None = None,
                 seed: int = 0):
        super().__init__(cfg or policy.cfg)
        if not 0.0 < margin <= 1.0:
            raise ConfigError(f"guard margin must be in (0, 1], got {margin}")
        if int(seed) < 0:  # a NumPy seed
            raise ConfigError(f"guard seed must be >= 0, got {seed}")
        if headings < 2 or min(clearance, memory, target_uncertainty, target_noise) < 0:
            raise ConfigError("guard needs headings >= 2 and clearance, memory, target_uncertainty, "
                              f"target_noise >= 0; got headings={headings}, clearance={clearance}, "
                              f"memory={memory}, target_uncertainty={target_uncertainty}, "
                              f"target_noise={target_noise}")
        if not 0.0 < smoothing <= 1.0:
            raise ConfigError(f"guard smoothing must be in (0, 1], got {smoothing}")
        if target_filter not in TARGET_FILTERS:
            raise ConfigError(f"guard target_filter must be one of {', '.join(TARGET_FILTERS)}, got '{target_filter}'")
        if target_filter == "kalman" and target_noise <= 0:
            raise ConfigError("guard target_filter=kalman filters sensing noise: give target_noise > 0 "
                              "(without noise the exponential filter is exact)")
        if target_sensors < 1:
            raise ConfigError(f"guard target_sensors must be >= 1 measurement per decision, got {target_sensors}")
        if target_sigmas is not None and target_sigmas < 0:
            raise ConfigError(f"guard target_sigmas must be >= 0 standard deviations, got {target_sigmas}")
        if target_accel is not None and target_accel < 0:
            raise ConfigError(f"guard target_accel must be >= 0 m/s^2 (or left out: calibrated), got {target_accel}")
        self.target_uncertainty, self.smoothing, self.viability = target_uncertainty, smoothing, viability
        self.target_sensors = target_sensors
        # the Kalman filter's typical target acceleration: calibrated on the evader's tracks in the
        # mixed tier (studies/target_filter_calibration.py: least position error at 1/16 of the limit)
        self.target_accel = self.cfg.world.target_max_accel * KALMAN_ACCEL_FRACTION if target_accel is None \
            else target_accel
        if recovery < 2:
            raise ConfigError(f"guard recovery must be >= 2 decisions, got {recovery}")
        self.recovery = recovery
        if forming not in FORMING:
            raise ConfigError(f"guard forming must be one of {', '.join(FORMING)}, got '{forming}'")
        self.forming = forming
        if covert_once not in COVERT_ONCE:
            raise ConfigError(f"guard covert_once must be one of {', '.join(COVERT_ONCE)}, got '{covert_once}'")
        self.covert_once_rule = covert_once
        if blind not in BLIND_RULES:
            raise ConfigError(f"guard blind must be one of {', '.join(BLIND_RULES)}, got '{blind}'")
        self.blind = blind
        axis = np.arange(25.0, self.cfg.world.arena_size, 50.0)  # where a lost target may be: a 50-m grid
        self._arena_grid = np.stack(np.meshgrid(axis, axis), -1).reshape(-1, 2)
        self.policy, self.margin, self.clearance, self.memory = policy, margin, clearance, memory
        self.name = f"{policy.name}+guard"
        w = self.cfg.world
        M = w.num_hunters
        per_hunter = int(math.floor(MAX_COMBINATIONS ** (1.0 / M) + 1e-9))
        self.headings = max(2, min(headings, (per_hunter - 2) // 2))
        self.budget = margin * covert.covert_bound(self.cfg.covert.epsilon)
        if target_filter == "auto":
            target_filter = "kalman" if target_noise > 0 else "exponential"
        if target_sigmas is None:  # by what the policy knows of the bound, under noise
            by_policy = KALMAN_SIGMAS if getattr(policy, "plans_covertly", False) else KALMAN_SIGMAS_UNPLANNED
            target_sigmas = by_policy if target_filter == "kalman" else 0.0
        if target_sigmas > 0 and target_filter != "kalman":
            raise ConfigError("guard target_sigmas widens the worst case by the Kalman filter's error: give "
                              "target_noise > 0 and target_filter auto or kalman")
        self.target_noise, self.target_filter, self.target_sigmas = target_noise, target_filter, target_sigmas
        self._kalman = None
        self._now_uncertainty = 0.0   # how far "covert once" lets the target be off its estimate now [m]
        if target_sigmas > 0:
            # the worst case also covers target_sigmas standard deviations of the filter's settled
            # one-decision prediction error, in quadrature with the noise-free target_uncertainty
            kalman = self._new_kalman(1)
            self.target_uncertainty = math.hypot(target_uncertainty, target_sigmas * kalman.steady_prediction_std())
            if covert_once == "plausible":
                self._now_uncertainty = target_sigmas * kalman.steady_prediction_std(ahead=0)
        # guide_planner's default: on under sensing noise, where a planner guided at the
        # guard's 6.8-m worst case violates a third as often as one guided at none, at its success
        wanted = target_noise > 0 if guide_planner is None else guide_planner
        self.guide_planner = wanted and self._guide(policy, given=guide_planner is not None)  # whether it did
        self.rng = np.random.default_rng(seed)
        self.dynamics = VehicleDynamics(self.cfg.dynamics)
        self._vel = self._prev = self._last = self._age = self._reached = None
        self.proposed_divergence = self.predicted_divergence = self.met = self.doomed = None
        self.predicted_target = self.tier = None
        self.stats = {"decisions": 0, "guarded": 0, "changed": 0, "infeasible": 0, "blind": 0}

    def _guide(self, policy: Policy, given: bool = True) -> bool:
        """``guide_planner``: a wrapped diffusion planner with D-guided sampling on plans for this
        guard's worst case (``covert_guidance_radius`` = ``target_uncertainty``, 3 m without noise,
        6.79 m under sigma = 10 m), so that its proposals are ones the guard keeps; any other policy
        is left as it is. By default (not ``given``) a radius the planner was given is kept. Returns
        whether it set the planner's radius."""
        if getattr(policy, "covert_guidance", 0.0) <= 0 or not hasattr(policy, "covert_guidance_radius"):
            return False
        if not given and policy.covert_guidance_radius != 0.0:
            return False
        if policy.covert_guidance_radius not in (0.0, self.target_uncertainty):
            raise ConfigError(f"guard guide_planner=true sets the planner's covert_guidance_radius to the guard's "
                              f"{self.target_uncertainty:.2f} m, but it was given "
                              f"{policy.covert_guidance_radius} m: drop one of the two")
        policy.covert_guidance_radius = self.target_uncertainty
        return True

    # ------------------------------------------------------------------ memory
    def reset(self, batch_size, mask=None):
        self.policy.reset(batch_size, mask)
        if self._vel is None or mask is None or len(self._vel) != batch_size:
            self._vel = np.zeros((batch_size, 2))
            self._prev = np.full((batch_size, 2), np.nan)
            self._last = np.full((batch_size, 2), np.nan)
            self._age = np.full(batch_size, 10**9)
            self._reached = np.zeros(batch_size, bool)
            if self.target_filter == "kalman":
                self._kalman = self._new_kalman(batch_size)
        else:
            mask = np.asarray(mask, bool)
            self._vel[mask], self._prev[mask], self._last[mask], self._age[mask] = 0.0, np.nan, np.nan, 10**9
            self._reached[mask] = False
            if self._kalman is not None:
                self._kalman.reset(mask)

    def _new_kalman(self, batch_size: int) -> TargetKalman:
        """The guard's Kalman filter of the target for ``batch_size`` episodes (its noise and model)."""
        w = self.cfg.world
        return TargetKalman(batch_size, w.decision_period, self.sensing_sigma, self.target_accel,
                            w.target_max_speed)

    @property
    def sensing_sigma(self) -> float:
        """The noise [m] of the target position the guard reads: ``target_noise`` per measurement,
        the mean of ``target_sensors`` independent ones (each hunter's sonar, shared) sigma / sqrt(k)."""
        return self.target_noise / math.sqrt(self.target_sensors)

    def _target(self, view) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The target now [m] and its estimated velocity [m/s], (B, 2) each, and whether it is known."""
        w = self.cfg.world
        seen = view.target
        if self.target_noise > 0:
            seen = seen + self.rng.normal(0.0, self.sensing_sigma, size=seen.shape)
        if self.target_filter == "kalman":  # filtered position and velocity, the noise known
            seen, self._vel = self._kalman.step(seen, view.sensed)
        else:
            self._vel, self._prev = target_velocity_step(self._vel, self._prev, seen, view.sensed,
                                                         w.decision_period, self.smoothing)
        vel = cap_norm(self._vel, w.target_max_speed)
        self._age = np.where(view.sensed, 0, self._age + 1)
        self._last = np.where(view.sensed[:, None], seen, self._last)
        known = self._age <= self.memory
        now = self._last + vel * w.decision_period * np.minimum(self._age, self.memory)[:, None]
        return now, vel, known

    def divergence(self, distances: np.ndarray) -> np.ndarray:
        """The step's D (...,) for hunter-target distances (..., M), at its worst for a target
        ``target_uncertainty`` metres off its predicted position: the jammer that far further,
        every transmitter that far closer (a bound: no one target position does both)."""
        return _divergence_off(distances, self.target_uncertainty, self.cfg)

    def _worst_unsensed(self, hunters: np.ndarray) -> np.ndarray:
        """For episodes whose target is unknown, hunters (b, M, 2): the point of the arena, on a
        50-m grid, where a target no hunter senses (every hunter at least R_1 from it) would hear
        the hunters' transmissions best (the highest D there); NaN where no grid point is unsensed."""
        w, grid = self.cfg.world, self._arena_grid                                     # (G, 2)
        dist = np.linalg.norm(grid[None, :, None] - hunters[:, None], axis=-1)        # (b, G, M)
        D = np.where((dist >= w.sensing_radius).all(-1), scenario.step_divergence(dist, self.cfg), -np.inf)
        best = np.argmax(D, axis=1)
        return np.where(np.isfinite(D[np.arange(len(D)), best])[:, None], grid[best], np.nan)

    def _covert_now(self, distances: np.ndarray) -> np.ndarray:
        """The step's D (...,) now, as "covert once" reads it (``covert_once``): at the target's
        estimate (``estimate``), or at its best for a target the filter's error off it
        (``plausible``: ``target_sigmas`` standard deviations of the filtered position, the jammer
        that far nearer, every transmitter that far further; the estimate itself without noise).
        Under noise the estimate misses first covert steps the world counts, and the guard leaves a
        formation it takes for still forming to the policy: MACQL's seed 0, sigma = 10 m, made 199 of
        its 272 violations after the first covert step in the 2.1 % of those steps."""
        return _divergence_off(distances, -self._now_uncertainty, self.cfg)

    # -------------------------------------------------------------- prediction
    def _rebuild_states(self, obs: np.ndarray, view) -> np.ndarray:
        """Each hunter's vehicle state (B, M, 8) as its observation gives it: position, heading
        and velocity (taken as through-water: the current is not observed), no turn rate, the
        autopilot's references at the present heading and surge."""
        heading = self.hunter_layout.take(np.asarray(obs, float), "heading")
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

    @property
    def covert_once(self) -> np.ndarray | None:
        """(B,) whether each episode's formation has met the bound, by the guard's own estimate of
        the target: what the ``forming`` tier reads (step 4 above; docs/guard.md's step 6), a
        formation not yet covert being "forming"; None before the first decision."""
        return None if self._reached is None else self._reached.copy()

    def predict(self, states: np.ndarray, actions: np.ndarray, obstacles: np.ndarray | None = None) -> np.ndarray:
        """Positions [m] (b, ..., 2) after one decision from ``states`` (b, ..., 8) under ``actions``
        (b, ..., 2), among ``obstacles`` (b, K, 3) when given (:meth:`advance`)."""
        return self.advance(states, actions, obstacles)[..., [X, Y]]

    def _candidates(self, proposed: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The candidates' actions for this decision and for the next ones, (B, M, C, 2) each: the
        proposal, stop, each bearing at full speed, and each bearing at half speed — or, for a
        hunter at rest (``states`` (B, M, 8)), each bearing turned to in place and then driven
        at full speed. Held for every decision but that last kind: a vehicle starts slowly
        (a = 0.01 m/s^2) and turns round only in about 2.6 decisions, so a hunter stopped facing
        a wall or a teammate found no held candidate that freed it within the lookahead; from
        rest it turns on the spot (the reference's acceleration cap is u_ref r_ref)."""
        B, M = proposed.shape[:2]
        H = self.headings
        heading = np.broadcast_to(np.linspace(-1.0, 1.0, H, endpoint=False), (B, M, H))
        full, half, still = (np.stack([heading, np.full((B, M, H), v)], -1) for v in (1.0, 0.0, -1.0))
        rest = (np.hypot(states[..., U], states[..., V]) < _AT_REST)[..., None, None]
        stop = np.stack([proposed[..., 0], -np.ones((B, M))], -1)[:, :, None]
        first = np.concatenate([proposed[:, :, None], stop, full, np.where(rest, still, half)], 2)
        later = np.concatenate([proposed[:, :, None], stop, full, np.where(rest, full, half)], 2)
        return first, later

    def _room(self, pos: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """Distance [m] from positions (b, ..., 2) to the nearest wall or obstacle surface."""
        size = self.cfg.world.arena_size
        room = np.minimum(pos, size - pos).min(axis=-1)
        if obstacles.shape[1]:
            rocks = obstacles.reshape((len(obstacles),) + (1,) * (pos.ndim - 2) + obstacles.shape[1:])
            gap = np.linalg.norm(pos[..., None, :] - rocks[..., :2], axis=-1) - rocks[..., 2]
            room = np.minimum(room, np.where(rocks[..., 2] > 0, gap, np.inf).min(axis=-1))
        return room

    def _blocked(self, pos: np.ndarray, start: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
        """Candidate end positions (b, M, C, 2) that come within ``clearance`` of a wall, an
        obstacle or a teammate's present position (``min_separation`` + ``clearance``), nearer than
        the hunter is now (``start`` (b, M, 2)): a hunter already close to one may still move
        (by a metre of slack, along it), but not further in."""
        room = self._room(pos, obstacles)
        # a metre of slack: a hunter pressed against a rock (room ~0) may still slide along it
        blocked = (room < self.clearance) & (room < self._room(start, obstacles)[..., None] - 1.0)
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

    # -------------------------------------------------------------------- act
    def act(self, obs):
        raw = np.asarray(self.policy.act(obs), dtype=float)
        proposed = np.clip(raw, -1.0, 1.0)  # as the world reads it
        w = self.cfg.world
        view = decode_hunters(obs, self.hunter_layout, w.arena_size, w.hunter_max_speed)
        now, vel, tracked = self._target(view)  # sensed, or dead-reckoned within memory
        self.stats["decisions"] += len(proposed)
        self.stats["blind"] += int((~tracked).sum())
        known = tracked.copy()
        if self.blind == "worst" and not tracked.all():  # guard against the worst place it can be
            lost = np.flatnonzero(~tracked)
            now[lost], vel[lost] = self._worst_unsensed(view.hunters[lost]), 0.0
            known[lost] = np.isfinite(now[lost, 0])
        nxt = now + vel * w.decision_period
        self.predicted_target = np.where(known[:, None], nxt, np.nan)
        states = self._rebuild_states(obs, view)
        pos = self.predict(states, proposed, view.obstacles)
        d_next = self.divergence(np.linalg.norm(pos - nxt[:, None], axis=-1))
        if self._reached is None or len(self._reached) != len(proposed):
            self._reached = np.zeros(len(proposed), bool)
        over = known & (d_next > self.budget)
        self.doomed = np.zeros(len(proposed), bool)
        if self.viability:  # a covert step into a formation no next action keeps under the bound is not covert
            check = np.flatnonzero(known & ~over)
            if len(check):
                ahead = self.advance(states[check], proposed[check], view.obstacles[check])
                later = now[check] + 2 * vel[check] * w.decision_period
                self.doomed[check] = ~self._viable(ahead, proposed[check], later, view.obstacles[check])
                over |= self.doomed
        guard = np.flatnonzero(over)
        self.stats["guarded"] += len(guard)
        self.proposed_divergence = np.where(known, d_next, np.nan)
        self.predicted_divergence = self.proposed_divergence.copy()  # of the actions returned
        self.met = np.ones(len(proposed), bool)
        dist_now = np.linalg.norm(view.hunters - now[:, None], axis=-1)  # "covert once" is the guard's own estimate
        self._reached |= tracked & (self._covert_now(dist_now) <= self.budget / self.margin)
        self.tier = np.where(tracked, KEPT, BLIND)
        if len(guard) == 0:
            return raw
        d_now = self.divergence(dist_now[guard])
        choice, met, d_choice, self.tier[guard] = self._search(
            proposed[guard], states[guard], now[guard], vel[guard], d_now, view.obstacles[guard], self._reached[guard])
        self.predicted_divergence[guard], self.met[guard] = d_choice, met
        out = raw.copy()
        out[guard] = choice
        self.stats["changed"] += int(np.any(choice != proposed[guard], axis=(1, 2)).sum())
        self.stats["infeasible"] += int((~met).sum())
        return out

    def _search(self, proposed, states, now, vel, d_now, obstacles, reached):
        """The joint candidate for b guarded episodes, in tiers: the cheapest whose worst-case D
        stays under the budget this decision and (held) the next; else the cheapest under the
        bound itself for both; else, forming, the proposal (``keep``) or the cheapest no less covert
        than now (``calm``); once covert, the least D. Returns actions (b, M, 2), whether the budget
        was met (b,), the choice's D (b,) and its tier (b,), an index in :data:`TIERS`.

        The C**M combinations are scored by :mod:`~covert_hunt.policies.guard_search` from
        per-hunter costs and per-pair D terms and separations (the tiers' rules are its
        :func:`~covert_hunt.policies.guard_search.pick_joint`)."""
        b, M = proposed.shape[:2]
        cand, later = self._candidates(proposed, states)                     # (b, M, C, 2) each
        C = cand.shape[2]
        one = self.advance(states[:, :, None], cand, obstacles)              # (b, M, C, 8)
        two = self.advance(one, later, obstacles)
        step = vel * self.cfg.world.decision_period
        start = states[..., [X, Y]]
        terms = [self._pair_terms(one[..., [X, Y]], now + step, 1),
                 self._pair_terms(two[..., [X, Y]], now + 2 * step, 2)]
        apart = [self._pair_apart(one[..., [X, Y]], start), self._pair_apart(two[..., [X, Y]], start)]
        turn = np.abs((cand[..., 0] - proposed[:, :, None, 0] + 1.0) % 2.0 - 1.0)
        cost = _CHANGE_COST + turn + 0.5 * np.abs(cand[..., 1] - proposed[:, :, None, 1])
        cost[:, :, 0] = 0.0
        blocked = self._blocked(one[..., [X, Y]], start, obstacles)
        cost = np.where(blocked & (np.arange(C) > 0), np.inf, cost)
        # Under the bound itself (worst case, both decisions) when the margin cannot be kept: the
        # cheapest again. Without this tier a formation that sits between margin and bound was
        # pulled to least D every decision and never closed (BC, sequential detector: 48 % vs 90 %).
        # Nothing meets the bound either: a formation that has been covert recovers as fast as it
        # can (least D over the two decisions); one still forming keeps hunting, only never
        # getting less covert than it is (``calm``) or the policy's own way (``keep``).
        pick, met, near, d_pick = guard_search.pick_joint(
            np.stack(terms, 1), cost, np.stack(apart, 1), self.budget, self.budget / self.margin,
            np.asarray(d_now, float), np.asarray(reached, bool), self.forming == "keep")
        # Recovering with nothing under the bound: two decisions are too short to see a hunter turn
        # round (a 180-degree turn takes about two), so a jammer facing away stops instead of
        # going back for the target, every decision again. Judge recovery over `recovery` decisions.
        stuck = np.flatnonzero(reached & ~near)
        if self.recovery > 2 and len(stuck):
            ahead = two[stuck]
            terms_s, apart_s = [t[stuck] for t in terms], [a[stuck] for a in apart]
            for k in range(3, self.recovery + 1):
                ahead = self.advance(ahead, later[stuck], obstacles[stuck])
                terms_s.append(self._pair_terms(ahead[..., [X, Y]], now[stuck] + k * step[stuck], k))
                apart_s.append(self._pair_apart(ahead[..., [X, Y]], start[stuck]))
            # a plan that drives two hunters through each other is one the world stops: judged last
            pick[stuck], d_pick[stuck] = guard_search.pick_recovery(np.stack(terms_s, 1), cost[stuck],
                                                                    np.stack(apart_s, 1), self.budget)
        idx = np.stack(np.unravel_index(pick, (C,) * M), 1)                  # (b, M)
        choice = cand[np.arange(b)[:, None], np.arange(M)[None], idx]
        tier = np.where(met, MARGIN, np.where(near, BOUND, np.where(reached, RECOVERING, FORMING_TIER)))
        return choice, met, d_pick, tier

    def _pair_apart(self, pos: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(b, P, C, C) for the P pairs of hunters i < j (in that order): whether candidates
        (ci, cj) of positions ``pos`` (b, M, C, 2) stay ``min_separation`` apart, or no nearer
        than the pair is now at ``start`` (b, M, 2). Each candidate is predicted alone; two that
        pass through each other are a plan the world stops at contact, so their D is a fiction."""
        b, M, C = pos.shape[:3]
        sep = self.cfg.world.min_separation
        pairs = guard_search.pairs_of(M)
        out = np.empty((b, len(pairs), C, C), bool)
        for p, (i, j) in enumerate(pairs):
            gap = np.linalg.norm(pos[:, i, :, None] - pos[:, j, None, :], axis=-1)     # (b, C, C)
            now = np.linalg.norm(start[:, i] - start[:, j], axis=-1)[:, None, None]
            out[:, p] = (gap >= sep) | (gap >= now - 0.5)
        return out

    def _apart(self, pos: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(b, C**M) whether every pair of hunters in each joint combination of ``pos`` stays apart
        (:meth:`_pair_apart`, combined over pairs)."""
        return guard_search.combine(self._pair_apart(pos, start), pos.shape[1], "and")

    def _viable(self, states, proposed, target, obstacles) -> np.ndarray:
        """(b,) whether some joint candidate from vehicle ``states`` (b, M, 8) keeps the step after
        under the bound itself, worst case for a target predicted at ``target`` (b, 2) two
        decisions ahead (the ``viability`` option)."""
        cand, _ = self._candidates(proposed, states)
        two = self.advance(states[:, :, None], cand, obstacles)
        terms = self._pair_terms(two[..., [X, Y]], target, 2)[:, None]
        return guard_search.least_divergence(terms) <= self.budget / self.margin

    def _pair_terms(self, pos: np.ndarray, target: np.ndarray, decisions: int) -> np.ndarray:
        """(b, M-1, C, C): transmitter i's term of the worst-case D (as :meth:`divergence`, the
        target's uncertainty growing with the decisions) for the jammer's candidate and its own
        end position ``pos`` (b, M, C, 2), ``decisions`` ahead of a target predicted at ``target``
        (b, 2); a joint combination's D is the sum over transmitters."""
        dist = np.linalg.norm(pos - target[:, None, None], axis=-1)          # (b, M, C)
        r = self.target_uncertainty * decisions
        jam = dist[:, :1, :, None] + r                                       # (b, 1, Cj, 1)
        tx = np.maximum(dist[:, 1:, None, :] - r, 1.0)                       # (b, M-1, 1, Ci)
        # the jammer's candidate sets the noise every transmitter is heard in
        return covert.kl_divergence(scenario.snr_of_pairs(tx, jam, self.cfg), self.cfg.covert.channel_uses)


def _divergence_off(distances: np.ndarray, r: float, cfg: EnvConfig) -> np.ndarray:
    """The step's D (...,) for hunter-target distances (..., M) with the target ``r`` metres off:
    r > 0, the worst case (the jammer r further, every transmitter r closer); r < 0, the best case."""
    return scenario.step_divergence(scenario.offset_distances(distances, r), cfg)


#: the guard's options, typed, for ``--guard-opt KEY=VALUE`` and reproduce variants
GUARD_OPTIONS = {"margin": float, "headings": int, "clearance": float, "memory": int,
                 "target_uncertainty": float, "smoothing": float, "target_noise": float, "target_filter": str,
                 "viability": bool, "recovery": int, "forming": str, "target_sensors": int,
                 "target_accel": float, "target_sigmas": float, "covert_once": str, "blind": str, "guide_planner": bool,
                 "seed": int}

GUARDS = ("none", "covert")

#: the guard's behaviour, dated: part of every guarded stage's key in ``covert-hunt reproduce``, so a
#: changed guard re-evaluates the ``+guard`` rows instead of reusing the former guard's. Bump it
#: with any change to what the guard returns.
GUARD_REVISION = "2026-12-20b"   # b: the Kalman filter by default under sensing noise

#: the revision of what the guard does under sensing noise alone (``target_noise`` > 0): part of the
#: key of noisy guarded stages only, so a change to the filter leaves the noise-free rows' stages valid
NOISY_REVISION = "2026-12-22f"   # 20c: the filter's acceleration calibrated; 20d: its error in the worst
#                                  case; 22f: that width by the policy, and planners guided at it


def guard_options(items: dict[str, str] | None) -> dict:
    """Typed guard options from ``{key: text}``; an unknown key or a bad value is a one-line error."""
    out = {}
    for key, text in (items or {}).items():
        if key not in GUARD_OPTIONS:
            raise ConfigError(f"unknown guard option '{key}'; choose from {', '.join(GUARD_OPTIONS)}")
        try:
            if GUARD_OPTIONS[key] is bool and str(text).lower() not in ("true", "false"):
                raise ValueError
            out[key] = str(text).lower() == "true" if GUARD_OPTIONS[key] is bool else GUARD_OPTIONS[key](text)
        except (TypeError, ValueError):
            raise ConfigError(f"guard option {key}={text!r} is not a {GUARD_OPTIONS[key].__name__}") from None
    return out


def guarded(policy: Policy, guard: str | None, cfg: EnvConfig | None = None, **options) -> Policy:
    """``policy`` wrapped by the guard named ``guard`` (``none``/None: unchanged, ``covert``)."""
    if guard in (None, "none"):
        if options:
            raise ConfigError("guard options were given without a guard; add --guard covert")
        return policy
    if guard == "covert":
        return CovertGuard(policy, cfg, **options)
    raise ConfigError(f"unknown guard '{guard}'; choose one of {', '.join(GUARDS)}")
