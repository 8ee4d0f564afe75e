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
   joint combinations that drive two hunters through each other (:meth:`CovertGuard.apart`): the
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

Under sensing noise (the world's sensing model, ``sensing.target_noise`` sigma [m] per measurement
and ``sensing.target_sensors`` = k fused a decision: every policy observes the target so; the guard
reads the same observations) it filters the target's position and velocity with a Kalman filter
that knows the noise (:mod:`~covert_hunt.policies.target_filter`;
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
gives the options and where the guard stands; docs/log/guard.md every measurement behind its
defaults, dated.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from covert_hunt.config import ConfigError, EnvConfig
from covert_hunt.physics import covert
from covert_hunt.physics.dynamics import X, Y
from covert_hunt.policies import guard_search
from covert_hunt.policies.base import Policy, cap_norm, target_velocity_step
from covert_hunt.policies.decode import decode_hunters
from covert_hunt.policies.guard_config import (
    CHANGE_COST,
    GUARDS,
    KALMAN_ACCEL_FRACTION,
    KALMAN_SIGMAS,
    KALMAN_SIGMAS_UNPLANNED,
    MAX_COMBINATIONS,
    GuardConfig,
)
from covert_hunt.policies.guard_predict import HunterPredictor
from covert_hunt.policies.target_filter import TargetKalman
from covert_hunt.world import scenario

#: which step of the search decided each decision (``CovertGuard.tier``, the evaluation's per-tier
#: violations): the target unknown (no guarding); the proposal kept (its worst-case D under the
#: budget); the cheapest combination under the budget; the cheapest under the bound itself (the
#: margin could not be kept); nothing under the bound while the formation is still forming (the
#: proposal, ``forming=keep``, or the calmest, ``calm``); nothing under the bound once it has been
#: covert (the fastest way back)
TIERS = ("blind", "kept", "margin", "bound", "forming", "recovering")
BLIND, KEPT, MARGIN, BOUND, FORMING_TIER, RECOVERING = range(len(TIERS))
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

    def __init__(self, policy: Policy, cfg: EnvConfig | None = None, config: GuardConfig | None = None,
                 **options):
        super().__init__(cfg or policy.cfg)
        self.config = config if config is not None else GuardConfig(**options)  # checked, in one line
        c = self.config
        margin, headings, clearance = c.margin, c.headings, c.clearance
        memory, target_uncertainty, smoothing = c.memory, c.target_uncertainty, c.smoothing
        target_filter, viability, recovery = c.target_filter, c.viability, c.recovery
        forming, target_accel, target_sigmas = c.forming, c.target_accel, c.target_sigmas
        covert_once, blind, guide_planner = c.covert_once, c.blind, c.guide_planner
        noisy = self.cfg.sensing.target_noise > 0  # what the hunters observe (config.SensingConfig)
        if target_filter == "kalman" and not noisy:
            raise ConfigError("guard target_filter=kalman filters sensing noise: set sensing.target_noise > 0 "
                              "(without noise the exponential filter is exact)")
        self.target_uncertainty, self.smoothing, self.viability = target_uncertainty, smoothing, viability
        # the Kalman filter's typical target acceleration: calibrated on the evader's tracks in the
        # mixed tier (studies/target_filter_calibration.py: least position error at 1/16 of the limit)
        self.target_accel = self.cfg.world.target_max_accel * KALMAN_ACCEL_FRACTION if target_accel is None \
            else target_accel
        self.recovery = recovery
        self.forming = forming
        self.covert_once_rule = covert_once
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
            target_filter = "kalman" if noisy else "exponential"
        if target_sigmas is None:  # by what the policy knows of the bound, under noise
            by_policy = KALMAN_SIGMAS if getattr(policy, "plans_covertly", False) else KALMAN_SIGMAS_UNPLANNED
            target_sigmas = by_policy if target_filter == "kalman" else 0.0
        if target_sigmas > 0 and target_filter != "kalman":
            raise ConfigError("guard target_sigmas widens the worst case by the Kalman filter's error: set "
                              "sensing.target_noise > 0 and guard target_filter auto or kalman")
        self.target_filter, self.target_sigmas = target_filter, target_sigmas
        self._kalman = None
        self.now_uncertainty = 0.0   # how far "covert once" lets the target be off its estimate now [m]
        if target_sigmas > 0:
            # the worst case also covers target_sigmas standard deviations of the filter's settled
            # one-decision prediction error, in quadrature with the noise-free target_uncertainty
            kalman = self.make_filter(1)
            self.target_uncertainty = math.hypot(target_uncertainty, target_sigmas * kalman.steady_prediction_std())
            if covert_once == "plausible":
                self.now_uncertainty = target_sigmas * kalman.steady_prediction_std(ahead=0)
        # guide_planner's default: on under sensing noise, where a planner guided at the
        # guard's 6.8-m worst case violates a third as often as one guided at none, at its success
        wanted = noisy if guide_planner is None else guide_planner
        guided = self._guided(policy, given=guide_planner is not None) if wanted else None
        self.guide_planner = guided is not None  # whether it did
        if guided is not None:
            self.policy = guided
        self.predictor = HunterPredictor(self.cfg, self.hunter_layout, clearance)
        self._vel = self._prev = self._last = self._age = self._reached = self._ended = None
        self.proposed_divergence = self.predicted_divergence = self.met = self.doomed = None
        self.predicted_target = self.tier = None
        self.stats = {"decisions": 0, "guarded": 0, "changed": 0, "infeasible": 0, "blind": 0}

    def _guided(self, policy: Policy, given: bool = True) -> Policy | None:
        """``guide_planner``: a diffusion planner with D-guided sampling, as a copy that plans for this
        guard's worst case (``covert_guidance_radius`` = ``target_uncertainty``, 3 m without noise,
        6.79 m under sigma = 10 m), so that its proposals are ones the guard keeps; the policy given
        is not changed. None for any other policy, and by default (not ``given``) for a planner
        given a radius of its own (kept)."""
        if getattr(policy, "covert_guidance", 0.0) <= 0 or not hasattr(policy, "covert_guidance_radius"):
            return None
        if not given and policy.covert_guidance_radius != 0.0:
            return None
        if policy.covert_guidance_radius not in (0.0, self.target_uncertainty):
            raise ConfigError(f"guard guide_planner=true sets the planner's covert_guidance_radius to the guard's "
                              f"{self.target_uncertainty:.2f} m, but it was given "
                              f"{policy.covert_guidance_radius} m: drop one of the two")
        guided = copy.copy(policy)  # the networks shared
        guided.covert_guidance_radius = self.target_uncertainty
        return guided

    # ------------------------------------------------------------------ memory
    def reset(self, batch_size, mask=None):
        self.policy.reset(batch_size, mask)
        if self._vel is None or mask is None or len(self._vel) != batch_size:
            self._vel = np.zeros((batch_size, 2))
            self._prev = np.full((batch_size, 2), np.nan)
            self._last = np.full((batch_size, 2), np.nan)
            self._age = np.full(batch_size, 10**9)
            self._reached = np.zeros(batch_size, bool)
            self._ended = np.zeros(batch_size, bool)
            if self.target_filter == "kalman":
                self._kalman = self.make_filter(batch_size)
        else:
            mask = np.asarray(mask, bool)
            self._vel[mask], self._prev[mask], self._last[mask], self._age[mask] = 0.0, np.nan, np.nan, 10**9
            self._reached[mask] = self._ended[mask] = False
            if self._kalman is not None:
                self._kalman.reset(mask)

    def finish(self, ended):
        self.policy.finish(ended)
        self._ended = np.asarray(ended, bool).copy()

    def make_filter(self, batch_size: int) -> TargetKalman:
        """The guard's Kalman filter of the target for ``batch_size`` episodes (its noise and model)."""
        w = self.cfg.world
        return TargetKalman(batch_size, w.decision_period, self.cfg.sensing.sigma, self.target_accel,
                            w.target_max_speed)

    def _target(self, view) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The target now [m] and its estimated velocity [m/s], (B, 2) each, and whether it is known."""
        w = self.cfg.world
        seen = view.target  # as sensed: exact, or with the world's sensing noise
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

    def covert_now(self, distances: np.ndarray) -> np.ndarray:
        """The step's D (...,) now, as "covert once" reads it (``covert_once``): at the target's
        estimate (``estimate``), or at its best for a target the filter's error off it
        (``plausible``: ``target_sigmas`` standard deviations of the filtered position, the jammer
        that far nearer, every transmitter that far further; the estimate itself without noise).
        Under noise the estimate misses first covert steps the world counts, and the guard leaves a
        formation it takes for still forming to the policy: MACQL's seed 0, sigma = 10 m, made 199 of
        its 272 violations after the first covert step in the 2.1 % of those steps."""
        return _divergence_off(distances, -self.now_uncertainty, self.cfg)

    @property
    def covert_once(self) -> np.ndarray | None:
        """(B,) whether each episode's formation has met the bound, by the guard's own estimate of
        the target: what the ``forming`` tier reads (step 4 above; docs/guard.md's step 6), a
        formation not yet covert being "forming"; None before the first decision."""
        return None if self._reached is None else self._reached.copy()

    def assume_covert_once(self, mask=None) -> None:
        """Treat the episodes in ``mask`` (all by default) as having met the bound before: a hunt
        picked up mid-way, whose formation left the bound (the ``recovering`` tier, not ``forming``).
        Call after :meth:`reset`."""
        if self._reached is None:
            raise RuntimeError("assume_covert_once needs reset(batch_size) first")
        self._reached[slice(None) if mask is None else np.asarray(mask, bool)] = True

    # -------------------------------------------------------------------- act
    def act(self, obs):
        raw = np.asarray(self.policy.act(obs), dtype=float)
        proposed = np.clip(raw, -1.0, 1.0)  # as the world reads it
        w = self.cfg.world
        view = decode_hunters(obs, self.hunter_layout, w.arena_size, w.hunter_max_speed)
        now, vel, tracked = self._target(view)  # sensed, or dead-reckoned within memory
        if self._ended is None or len(self._ended) != len(proposed):
            self._ended = np.zeros(len(proposed), bool)
        live = ~self._ended  # an episode that is over is neither counted nor searched
        self.stats["decisions"] += int(live.sum())
        self.stats["blind"] += int((~tracked & live).sum())
        known = tracked.copy()
        if self.blind == "worst" and not tracked.all():  # guard against the worst place it can be
            lost = np.flatnonzero(~tracked)
            now[lost], vel[lost] = self._worst_unsensed(view.hunters[lost]), 0.0
            known[lost] = np.isfinite(now[lost, 0])
        nxt = now + vel * w.decision_period
        self.predicted_target = np.where(known[:, None], nxt, np.nan)
        states = self.predictor.rebuild_states(obs, view)
        pos = self.predictor.predict(states, proposed, view.obstacles)
        d_next = self.divergence(np.linalg.norm(pos - nxt[:, None], axis=-1))
        if self._reached is None or len(self._reached) != len(proposed):
            self._reached = np.zeros(len(proposed), bool)
        over = known & live & (d_next > self.budget)
        self.doomed = np.zeros(len(proposed), bool)
        if self.viability:  # a covert step into a formation no next action keeps under the bound is not covert
            check = np.flatnonzero(known & live & ~over)
            if len(check):
                ahead = self.predictor.advance(states[check], proposed[check], view.obstacles[check])
                later = now[check] + 2 * vel[check] * w.decision_period
                self.doomed[check] = ~self._viable(ahead, proposed[check], later, view.obstacles[check])
                over |= self.doomed
        guard = np.flatnonzero(over)
        self.stats["guarded"] += len(guard)
        self.proposed_divergence = np.where(known, d_next, np.nan)
        self.predicted_divergence = self.proposed_divergence.copy()  # of the actions returned
        self.met = np.ones(len(proposed), bool)
        dist_now = np.linalg.norm(view.hunters - now[:, None], axis=-1)  # "covert once" is the guard's own estimate
        self._reached |= tracked & (self.covert_now(dist_now) <= self.budget / self.margin)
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
        cand, later = self.predictor.candidates(proposed, states, self.headings)                     # (b, M, C, 2) each
        C = cand.shape[2]
        one = self.predictor.advance(states[:, :, None], cand, obstacles)              # (b, M, C, 8)
        step = vel * self.cfg.world.decision_period
        terms = [self._pair_terms(one[..., [X, Y]], now + step, 1)]
        # Forming (kept without a combination under the bound) and recovering formations (sent to
        # the recovery search without one): the joint search reads the second decision only of
        # candidates that can be under the bound at the first (often a tenth); the rest come below.
        recovering = self.recovery > 2
        needed = np.ones(cand.shape[:3], bool)
        lean = (~reached if self.forming == "keep" else np.zeros(b, bool)) | (reached if recovering else False)
        needed[lean] = guard_search.live_candidates(terms[0][lean], self.budget / self.margin)
        two = self.predictor.advance_where(one, later, obstacles, needed)
        start = states[..., [X, Y]]
        terms.append(self._pair_terms(two[..., [X, Y]], now + 2 * step, 2))
        apart = [self._pair_apart(one[..., [X, Y]], start), self._pair_apart(two[..., [X, Y]], start)]
        turn = np.abs((cand[..., 0] - proposed[:, :, None, 0] + 1.0) % 2.0 - 1.0)
        cost = CHANGE_COST + turn + 0.5 * np.abs(cand[..., 1] - proposed[:, :, None, 1])
        cost[:, :, 0] = 0.0
        blocked = self.predictor.blocked(one[..., [X, Y]], start, obstacles)
        cost = np.where(blocked & (np.arange(C) > 0), np.inf, cost)
        # Under the bound itself (worst case, both decisions) when the margin cannot be kept: the
        # cheapest again. Without this tier a formation that sits between margin and bound was
        # pulled to least D every decision and never closed (BC, sequential detector: 48 % vs 90 %).
        # Nothing meets the bound either: a formation that has been covert recovers as fast as it
        # can (least D over the two decisions); one still forming keeps hunting, only never
        # getting less covert than it is (``calm``) or the policy's own way (``keep``).
        pick, met, near, d_pick = guard_search.pick_joint(
            np.stack(terms, 1), cost, np.stack(apart, 1), self.budget, self.budget / self.margin,
            np.asarray(d_now, float), np.asarray(reached, bool), self.forming == "keep", recovering=recovering)
        # Recovering with nothing under the bound: two decisions are too short to see a hunter turn
        # round (a 180-degree turn takes about two), so a jammer facing away stops instead of
        # going back for the target, every decision again. Judge recovery over `recovery` decisions.
        stuck = np.flatnonzero(reached & ~near)
        if recovering and len(stuck):
            rest = np.zeros_like(needed)  # their candidates' second decision, not predicted above
            rest[stuck] = ~needed[stuck]
            if rest.any():
                self.predictor.advance_where(one, later, obstacles, rest, out=two)
            ahead = two[stuck]
            terms_s = [terms[0][stuck], self._pair_terms(ahead[..., [X, Y]], now[stuck] + 2 * step[stuck], 2)]
            apart_s = [apart[0][stuck], self._pair_apart(ahead[..., [X, Y]], start[stuck])]
            for k in range(3, self.recovery + 1):
                ahead = self.predictor.advance(ahead, later[stuck], obstacles[stuck])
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
        """(b, P, C, C) :func:`~covert_hunt.policies.guard_search.pair_apart` at the world's separation."""
        return guard_search.pair_apart(pos, start, self.cfg.world.min_separation)

    def apart(self, pos: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(b, C**M) whether every pair of hunters in each joint combination of ``pos`` stays apart
        (:meth:`_pair_apart`, combined over pairs)."""
        return guard_search.combine(self._pair_apart(pos, start), pos.shape[1], "and")

    def _viable(self, states, proposed, target, obstacles) -> np.ndarray:
        """(b,) whether some joint candidate from vehicle ``states`` (b, M, 8) keeps the step after
        under the bound itself, worst case for a target predicted at ``target`` (b, 2) two
        decisions ahead (the ``viability`` option)."""
        cand, _ = self.predictor.candidates(proposed, states, self.headings)
        bound = self.budget / self.margin

        def least(rows, cands):
            two = self.predictor.advance(states[rows][:, :, None], cands, obstacles[rows])
            return guard_search.least_divergence(self._pair_terms(two[..., [X, Y]], target[rows], 2)[:, None])

        # one combination under the bound is enough, and a covert formation holding its proposal
        # one more decision usually is: the other candidates are predicted only where it is not
        viable = least(slice(None), cand[:, :, :1]) <= bound
        rest = np.flatnonzero(~viable)
        if len(rest):
            viable[rest] = least(rest, cand[rest]) <= bound
        return viable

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


def guarded(policy: Policy, guard: str | None, cfg: EnvConfig | None = None, **options) -> Policy:
    """``policy`` wrapped by the guard named ``guard`` (``none``/None: unchanged, ``covert``)."""
    if guard in (None, "none"):
        if options:
            raise ConfigError("guard options were given without a guard; add --guard covert")
        return policy
    if guard == "covert":
        return CovertGuard(policy, cfg, **options)
    raise ConfigError(f"unknown guard '{guard}'; choose one of {', '.join(GUARDS)}")
