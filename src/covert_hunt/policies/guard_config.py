"""The covert guard's options, typed and checked (:class:`GuardConfig`), and its revisions.

Every option is a field of :class:`GuardConfig`, so the command line (``--guard-opt KEY=VALUE``),
the reproduction's plans and :class:`~covert_hunt.policies.guard.CovertGuard` read the same names,
types and defaults; docs/guard.md explains each.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, fields

from covert_hunt.config import ConfigError

#: most joint combinations examined per guarded episode and decision; with M hunters the
#: number of candidate actions per hunter is the largest C with C**M under it (C = 34 for M = 3).
MAX_COMBINATIONS = 50_000

#: a changed hunter costs this much more than any change of heading and speed, so the guard
#: first changes as few hunters as it can, then changes them as little as it can.
CHANGE_COST = 10.0

#: how the guard estimates the target's motion: the hunters' exponential velocity filter, or a
#: Kalman filter of position and velocity for a known sensing noise (``sensing.target_noise``); ``auto``:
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


@dataclass(frozen=True)
class GuardConfig:
    """The guard's options (docs/guard.md, "Options"); a bad value is a one-line ConfigError."""

    margin: float = 0.5
    """the budget: a decision is kept when its worst-case D <= margin * 2 eps^2"""
    headings: int = 16
    """bearings offered to each hunter (at full and at half speed), capped by the search's size"""
    clearance: float = 5.0
    """metres from a rock, a wall or a teammate under which a candidate is not offered"""
    memory: int = 15
    """decisions the target is dead-reckoned after the last hunter lost it"""
    target_uncertainty: float = 3.0
    """metres off its prediction the worst case places the target"""
    smoothing: float = 0.6
    """the exponential velocity filter's weight of the newest measurement"""
    target_filter: str = "auto"
    """one of TARGET_FILTERS"""
    viability: bool = True
    """refuse a covert step into a formation no next action keeps under the bound"""
    recovery: int = 5
    """decisions the way back to the bound is summed over"""
    forming: str = "keep"
    """one of FORMING"""
    target_accel: float | None = None
    """the Kalman filter's typical target acceleration [m/s^2] (None: KALMAN_ACCEL_FRACTION of the limit)"""
    target_sigmas: float | None = None
    """filter errors the worst case covers (None: by what the wrapped policy knows of the bound)"""
    covert_once: str = "estimate"
    """one of COVERT_ONCE"""
    blind: str = "wait"
    """one of BLIND_RULES"""
    guide_planner: bool | None = None
    """plan a wrapped D-guided planner at the guard's worst case (None: on under sensing noise)"""

    def __post_init__(self):
        if not 0.0 < self.margin <= 1.0:
            raise ConfigError(f"guard margin must be in (0, 1], got {self.margin}")
        if self.headings < 2 or min(self.clearance, self.memory, self.target_uncertainty) < 0:
            raise ConfigError("guard needs headings >= 2 and clearance, memory, target_uncertainty >= 0; got "
                              f"headings={self.headings}, clearance={self.clearance}, memory={self.memory}, "
                              f"target_uncertainty={self.target_uncertainty}")
        if not 0.0 < self.smoothing <= 1.0:
            raise ConfigError(f"guard smoothing must be in (0, 1], got {self.smoothing}")
        if self.target_filter not in TARGET_FILTERS:
            raise ConfigError(f"guard target_filter must be one of {', '.join(TARGET_FILTERS)}, "
                              f"got '{self.target_filter}'")
        if self.target_sigmas is not None and self.target_sigmas < 0:
            raise ConfigError(f"guard target_sigmas must be >= 0 standard deviations, got {self.target_sigmas}")
        if self.target_accel is not None and self.target_accel < 0:
            raise ConfigError(f"guard target_accel must be >= 0 m/s^2 (or left out: calibrated), "
                              f"got {self.target_accel}")
        if self.recovery < 2:
            raise ConfigError(f"guard recovery must be >= 2 decisions, got {self.recovery}")
        for key, allowed in (("forming", FORMING), ("covert_once", COVERT_ONCE), ("blind", BLIND_RULES)):
            if getattr(self, key) not in allowed:
                raise ConfigError(f"guard {key} must be one of {', '.join(allowed)}, got '{getattr(self, key)}'")


def _option_types() -> dict[str, type]:
    hints = typing.get_type_hints(GuardConfig)
    return {f.name: next(t for t in typing.get_args(hints[f.name]) or (hints[f.name],) if t is not type(None))
            for f in fields(GuardConfig)}


GUARD_OPTIONS = _option_types()
"""each option's type, for ``--guard-opt KEY=VALUE`` and reproduce variants"""

GUARDS = ("none", "covert")

#: the guard's behaviour, dated: part of every guarded stage's key in ``covert-hunt reproduce``, so a
#: changed guard re-evaluates the ``+guard`` rows instead of reusing the former guard's. Bump it
#: with any change to what the guard returns.
GUARD_REVISION = "2026-12-20b"   # b: the Kalman filter by default under sensing noise

#: the revision of what the guard does under sensing noise alone (``sensing.target_noise`` > 0): part of
#: the key of noisy guarded stages only, so a change to the filter leaves the noise-free rows' stages valid
NOISY_REVISION = "2026-12-23"   # 20c: the filter's acceleration calibrated; 20d: its error in the worst
#                                 case; 22f: that width by the policy, and planners guided at it; 23: the
#                                 noise is the world's sensing model, observed by every policy


#: former guard options that are now the world's sensing model (every policy senses the target so)
MOVED_TO_SENSING = {"target_noise": "sensing.target_noise", "target_sensors": "sensing.target_sensors",
                    "seed": None}


def guard_options(items: dict[str, str] | None) -> dict:
    """Typed guard options from ``{key: text}`` (``--guard-opt KEY=VALUE``, reproduce variants); an
    unknown key or a bad value is a one-line error. Only the given keys: a plan records what was asked."""
    out = {}
    for key, text in (items or {}).items():
        if key in MOVED_TO_SENSING:
            where = MOVED_TO_SENSING[key]
            raise ConfigError(f"guard option '{key}' is now the world's sensing model (what every policy observes): "
                              + (f"use --set {where}={text}" if where else
                                 "the sensing noise is drawn from each episode's own stream; drop it"))
        if key not in GUARD_OPTIONS:
            raise ConfigError(f"unknown guard option '{key}'; choose from {', '.join(GUARD_OPTIONS)}")
        try:
            if GUARD_OPTIONS[key] is bool and str(text).lower() not in ("true", "false"):
                raise ValueError
            out[key] = str(text).lower() == "true" if GUARD_OPTIONS[key] is bool else GUARD_OPTIONS[key](text)
        except (TypeError, ValueError):
            raise ConfigError(f"guard option {key}={text!r} is not a {GUARD_OPTIONS[key].__name__}") from None
    return out


