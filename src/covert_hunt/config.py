"""Typed, validated configuration of the covert hunting world.

Every physical constant of ``docs/model.md`` and every parameter of the paper's Table I is a
field here, with its default, a one-line docstring (the ``doc`` metadata) and its allowed range.
Configs load from YAML, take ``section.key=value`` overrides, and fail with one line that names
the key and what is allowed (:class:`ConfigError`), never with a traceback.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A configuration key, type or value is not allowed; the message says what to do."""


def param(default: Any, doc: str, lo: float | None = None, hi: float | None = None,
          choices: tuple | None = None, lo_open: bool = False):
    """A dataclass field with its documentation and its allowed range (inclusive unless open)."""
    return field(default=default, metadata={"doc": doc, "lo": lo, "hi": hi,
                                            "choices": choices, "lo_open": lo_open})


@dataclass
class DynamicsConfig:
    """3-DOF Fossen model of a REMUS-100 (eq. 1-2; Prestero 2001) and its autopilot."""

    mass: float = param(30.48, "rigid-body mass m [kg]", 1.0, 1e4)
    inertia_z: float = param(3.45, "yaw moment of inertia I_z [kg m^2]", 0.01, 1e4)
    x_udot: float = param(-0.93, "surge added mass X_u' [kg]", -1e4, 0.0)
    y_vdot: float = param(-35.5, "sway added mass Y_v' [kg]", -1e4, 0.0)
    n_rdot: float = param(-4.88, "yaw added inertia N_r' [kg m^2]", -1e4, 0.0)
    y_rdot: float = param(1.93, "sway-yaw added mass coupling Y_r' = N_v' [kg m]", -1e3, 1e3)
    x_uu: float = param(-1.62, "quadratic surge damping X_u|u| [kg/m]", -1e4, 0.0)
    y_vv: float = param(-131.0, "quadratic sway damping Y_v|v| [kg/m]", -1e5, 0.0)
    n_rr: float = param(-94.0, "quadratic yaw damping N_r|r| [kg m^2]", -1e5, 0.0)
    y_uv: float = param(-28.6, "sway lift-damping Y_uv [kg/m]", -1e4, 0.0)
    surge_time_constant: float = param(20.0, "linear surge/sway damping time constant [s]", 0.1, 1e4)
    yaw_time_constant: float = param(1.0, "linear yaw damping time constant [s]", 0.01, 1e3)
    max_force: float = param(10.0, "surge thrust saturation |X| [N]", 0.01, 1e4)
    max_moment: float = param(1.0, "yaw moment saturation |N| [N m] (low-speed yaw thruster)", 0.001, 1e3)
    max_turn_rate: float = param(0.06, "reference-model turn-rate cap [rad/s] (the 1 N m moment "
                                 "sustains ~0.068 rad/s against yaw damping)", 0.001, 10.0)
    accel_margin: float = param(0.9, "reference acceleration as a fraction of a_max", 0.1, 1.0)
    heading_bandwidth: float = param(0.5, "heading PD natural frequency [rad/s]", 0.01, 10.0)
    surge_gain: float = param(0.2, "surge speed feedback gain [1/s]", 0.001, 10.0)
    dt: float = param(0.5, "integration step of RK4 [s] (error vs dt=0.05 s in docs/model.md)",
                      0.01, 5.0)


@dataclass
class AcousticsConfig:
    """Acoustic channel at the target (eq. 3-5) and the projector model."""

    frequency_khz: float = param(25.0, "carrier frequency f [kHz]", 0.1, 200.0)
    spreading: float = param(1.5, "spreading factor m (1 cylindrical, 2 spherical)", 1.0, 2.0)
    shipping: float = param(0.5, "shipping activity s", 0.0, 1.0)
    wind_mps: float = param(0.0, "wind speed w [m/s]", 0.0, 40.0)
    bandwidth_hz: float = param(5000.0, "receiver bandwidth B [Hz]", 1.0, 1e6)
    tx_power_w: float = param(0.1, "transmit power P_S [W] (Table I)", 1e-9, 1e4, lo_open=True)
    jammer_power_w: float = param(0.2, "jammer power N_j [W] (Table I 'N_T', an erratum)", 0.0, 1e4)


@dataclass
class CovertConfig:
    """Covert-communication constraint (eq. 9-11)."""

    epsilon: float = param(0.04, "covertness level eps; bound is D <= 2 eps^2", 0.0, 1.0, lo_open=True)
    channel_uses: int = param(1, "channel uses L per transmitter per step", 1, 100000)
    detector: str = param("radiometer", "target's detector: 'radiometer' (eq. 7-8, every step on its "
                          "own) or 'sequential' (CUSUM of the radiometer's log-likelihood ratios)",
                          choices=("radiometer", "sequential"))
    sequential_threshold: float = param(4.6, "CUSUM alarm threshold h [nats] (4.6 = ln 100)",
                                        0.0, 1e4, lo_open=True)


@dataclass
class WorldConfig:
    """Arena, vehicles and the pursuit rules (section II-D, section IV, Table I)."""

    num_hunters: int = param(3, "number of hunter AUVs M (hunter 1 jams, 2..M transmit); at most 15, so "
                             "that an episode's vehicles share one SIMD chunk of the integrator", 2, 15)
    arena_size: float = param(1200.0, "side of the square arena [m]", 100.0, 1e5)
    depth: float = param(200.0, "operating depth z [m] (constant; enters nothing in 2-D)", 0.0, 1e4)
    start_x: float = param(500.0, "hunters' start centre x [m]", 0.0, 1e5)
    start_y: float = param(500.0, "hunters' start centre y [m]", 0.0, 1e5)
    start_spread: float = param(15.0, "radius of the hunters' start circle [m]", 0.0, 1e3)
    target_min_start_distance: float = param(300.0, "least target start distance [m]", 0.0, 1e5)
    num_obstacles: int = param(4, "number of circular obstacles", 0, 64)
    obstacle_radius_min: float = param(20.0, "smallest obstacle radius [m]", 1.0, 1e4)
    obstacle_radius_max: float = param(50.0, "largest obstacle radius [m]", 1.0, 1e4)
    obstacle_clearance: float = param(60.0, "free distance around start points [m]", 0.0, 1e4)
    hunter_max_speed: float = param(0.3, "hunter speed limit V_1 [m/s]", 0.01, 10.0)
    target_max_speed: float = param(0.2, "target speed limit V_2 [m/s]", 0.01, 10.0)
    hunter_max_accel: float = param(0.01, "hunter acceleration limit [m/s^2]", 1e-4, 10.0)
    target_max_accel: float = param(0.02, "target acceleration limit [m/s^2]", 1e-4, 10.0)
    decision_period: float = param(20.0, "decision period T_d [s]", 0.1, 1e4)
    max_steps: int = param(500, "episode horizon h [decisions]", 1, 100000)
    sensing_radius: float = param(800.0, "hunters' sensing radius R_1 [m]", 0.0, 1e5)
    attack_radius: float = param(150.0, "capture radius R_2 [m]", 1.0, 1e5)
    wall_block_distance: float = param(
        8.0, "an arena wall nearer the target than this stands in for a hunter in the capture rule "
        "[m]: 2 V_2 T_d, what the target covers in two decisions (docs/model.md); 0: walls never "
        "block; runs made before this key existed keep R_2 = 150 m", 0.0, 1e5)
    encirclement_max_gap_deg: float = param(
        180.0, "largest angular gap between hunters seen from the target at capture [deg]",
        1.0, 360.0, lo_open=True)
    min_separation: float = param(10.0, "r_min: hunter-hunter distance counted a collision [m]",
                                  0.0, 1e3)
    contact_checks: str = param(
        "substep", "when contacts are resolved: substep (after every RK4 substep, inside the "
        "integration) or decision (once after each decision, the earlier rule)",
        choices=("substep", "decision"))
    target_sensing_radius: float = param(250.0, "target's passive sonar range [m]", 0.0, 1e5)
    alert_memory: int = param(10, "decisions an alert lasts after the last detection", 0, 100000)
    current: bool = param(False, "ocean current on (Gauss-Markov speed, random-walk direction)")
    current_mean: float = param(0.05, "mean current speed [m/s]", 0.0, 2.0)
    current_sigma: float = param(0.02, "stationary std of current speed [m/s]", 0.0, 2.0)
    current_time_constant: float = param(600.0, "current speed correlation time [s]", 1.0, 1e6)
    current_max: float = param(0.1, "current speed clip [m/s]", 0.0, 5.0)
    current_turn_deg_per_min: float = param(2.0, "direction random-walk std [deg/sqrt(min)]",
                                            0.0, 360.0)


@dataclass
class RewardConfig:
    """Hunter reward, eq. 16-19 (Table I: lambda, zeta, nu = 20, 6000, 10)."""

    lam: float = param(20.0, "lambda: weight of the spread sigma_s (eq. 16)", 0.0, 1e6)
    zeta: float = param(6000.0, "zeta: weight of (d_g* - d_g) (eq. 16)", 0.0, 1e8)
    nu: float = param(10.0, "nu: collision / covertness reward magnitude (eq. 17-18)", 0.0, 1e6)
    desired_distance: float = param(120.0, "d_g*: centroid-target distance for the bonus [m]",
                                    0.0, 1e5)
    distance_unit: float = param(1000.0, "metres per distance unit inside eq. 16 (1 km)",
                                 1e-3, 1e6, lo_open=True)
    capture: float = param(0.0, "reward paid to every hunter on the capture step, beyond the paper (eq. 19 pays "
                           "nothing for capture, so a return maximiser is paid to hover near the target: "
                           "docs/model.md, 'Paying for capture'); 0: the paper's reward", 0.0, 1e9)

    @property
    def best_step(self) -> float:
        """The most one step of eq. 19 pays: the formation bonus at d_g = 0 (eq. 16, spread 0),
        no collision, covert (eq. 18)."""
        return self.zeta * self.desired_distance / self.distance_unit + self.nu

    def absorbing_capture(self, gamma: float) -> float:
        """The capture reward that values capture as an absorbing state holding the best step
        reward forever: best_step / (1 - gamma), the most any non-terminal state can be worth at
        discount gamma (so that capturing is never worth less than not capturing)."""
        return self.best_step / (1.0 - gamma)


@dataclass
class SensingConfig:
    """How the hunters sense the target's position while one of them is within R_1 of it
    (docs/model.md, "Sensing"): exact by default, as in the paper."""

    target_noise: float = param(0.0, "sigma [m] of one measurement of the target's position, per axis "
                                "(Gaussian, independent each decision; 0: exact, the paper's)", 0.0, 1e4)
    target_sensors: int = param(1, "independent measurements the formation fuses each decision (its "
                                "sonars): the position it shares has sigma target_noise / sqrt(k)", 1, 64)
    dropout: float = param(0.0, "probability that a decision's measurement is lost although a hunter is "
                           "within R_1 (the target then unsensed for that decision)", 0.0, 0.99)

    @property
    def exact(self) -> bool:
        return self == SensingConfig()

    @property
    def sigma(self) -> float:
        """sigma [m] of the fused position the hunters observe."""
        return self.target_noise / math.sqrt(self.target_sensors)


@dataclass
class EvasionConfig:
    """When the target may sprint (docs/model.md, "The alert-gated target"): throughout at
    ``world.target_max_speed`` (the paper's), or only once its detector has heard the hunters."""

    gate: str = param("none", "none: the target moves at up to world.target_max_speed throughout (the "
                      "paper's); alarm: unaware, it patrols at up to patrol_speed until its detector first "
                      "detects a transmission, then it sprints at up to sprint_speed for sprint_budget seconds "
                      "and moves at up to world.target_max_speed after", choices=("none", "alarm"))
    patrol_speed: float = param(0.1, "the target's speed limit while unaware [m/s] (gate=alarm)", 0.0, 10.0)
    sprint_speed: float = param(0.35, "the target's speed limit while it sprints [m/s] (gate=alarm)", 0.01, 10.0)
    sprint_budget: float = param(1200.0, "how long after the alarm the target can sprint [s] (gate=alarm): "
                                 "the energy its battery spares for a burst", 0.0, 1e6)

    @property
    def gated(self) -> bool:
        return self.gate == "alarm"


#: sections a config stores only where they are not at their defaults, so that files and stage
#: keys written before a section existed read as that section's default
OPTIONAL_SECTIONS = ("sensing", "evasion")
#: keys a config stores only where they are not at their defaults, for the same reason
OPTIONAL_KEYS = (("reward", "capture"),)


@dataclass
class EnvConfig:
    """The whole world: one object, serialised with every dataset and run."""

    world: WorldConfig = field(default_factory=WorldConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    acoustics: AcousticsConfig = field(default_factory=AcousticsConfig)
    covert: CovertConfig = field(default_factory=CovertConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    evasion: EvasionConfig = field(default_factory=EvasionConfig)

    def to_dict(self) -> dict:
        """Every section; an :data:`OPTIONAL_SECTIONS` one (and an :data:`OPTIONAL_KEYS` key) only
        where it is not at its defaults (exact sensing, the paper's target, the paper's reward), so
        the datasets, runs and stage keys of those read as they were written before it existed."""
        d = dataclasses.asdict(self)
        for name in OPTIONAL_SECTIONS:
            if getattr(self, name) == type(getattr(self, name))():
                del d[name]
        for section, key in OPTIONAL_KEYS:
            if section in d and d[section][key] == getattr(type(getattr(self, section))(), key):
                del d[section][key]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict | None) -> EnvConfig:
        cfg = cls()
        for section, values in (data or {}).items():
            if not hasattr(cfg, section) or not dataclasses.is_dataclass(getattr(cfg, section)):
                raise ConfigError(f"unknown config section '{section}'; allowed: "
                                  f"{', '.join(f.name for f in dataclasses.fields(cls))}")
            if not isinstance(values, dict):
                raise ConfigError(f"config section '{section}' must be a mapping of key: value")
            for key, value in values.items():
                _set(cfg, f"{section}.{key}", value)
        validate(cfg)
        return cfg

    @classmethod
    def from_stored(cls, data: dict | None) -> EnvConfig:
        """A config that :meth:`to_dict` wrote into a dataset or a run: a key added since then
        takes the value the writing code used, not today's default (see :data:`_ADDED_KEYS`)."""
        data = {section: dict(values) if isinstance(values, dict) else values
                for section, values in (data or {}).items()}
        for (section, key), then in _ADDED_KEYS.items():
            values = data.get(section)
            if isinstance(values, dict) and key not in values:
                values[key] = then(values)
        return cls.from_dict(data)

    @classmethod
    def from_yaml(cls, path: str | Path) -> EnvConfig:
        path = Path(path)
        if path.is_dir():
            raise ConfigError(f"config '{path}' is a folder; pass a YAML file (e.g. {path}/config.yaml)")
        if not path.is_file():
            raise ConfigError(f"config file '{path}' not found; pass an existing YAML file")
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except UnicodeDecodeError:
            raise ConfigError(f"config file '{path}' is not UTF-8 text (a binary file?); pass a YAML file") from None
        except yaml.YAMLError as exc:
            raise ConfigError(f"config file '{path}' is not valid YAML: {exc}".splitlines()[0]) from None
        if data is not None and not isinstance(data, dict):
            raise ConfigError(f"config file '{path}' must hold a mapping of sections")
        return cls.from_dict(data)

    def override(self, assignments: list[str] | tuple[str, ...]) -> EnvConfig:
        """Return a copy with ``section.key=value`` assignments applied (values parsed as YAML)."""
        cfg = dataclasses.replace(self, **{f.name: dataclasses.replace(getattr(self, f.name))
                                           for f in dataclasses.fields(self)})
        for item in assignments:
            if "=" not in item:
                raise ConfigError(f"override '{item}' must look like section.key=value")
            key, raw = item.split("=", 1)
            try:
                value = yaml.safe_load(raw)
            except yaml.YAMLError:
                value = raw
            _set(cfg, key.strip(), value)
        validate(cfg)
        return cfg


def _set(cfg: EnvConfig, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    if len(parts) != 2:
        raise ConfigError(f"config key '{dotted}' must be section.key, e.g. world.num_hunters")
    section, key = parts
    sub = getattr(cfg, section, None)
    if sub is None or not dataclasses.is_dataclass(sub):
        raise ConfigError(f"unknown config section '{section}' in '{dotted}'; allowed: "
                          f"{', '.join(f.name for f in dataclasses.fields(cfg))}")
    fields = {f.name: f for f in dataclasses.fields(sub)}
    if key not in fields:
        close = difflib.get_close_matches(key, fields, n=1)
        hint = (f"did you mean '{section}.{close[0]}'?" if close
                else f"keys of '{section}': {', '.join(fields)}")
        raise ConfigError(f"unknown config key '{dotted}'; {hint}")
    kind = type(fields[key].default)
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{dotted}' must be true or false, got {value!r}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key '{dotted}' must be an integer, got {value!r}")
    elif kind is str:
        choices = fields[key].metadata.get("choices")
        if not isinstance(value, str) or (choices and value not in choices):
            allowed = ", ".join(choices or ())
            raise ConfigError(f"config key '{dotted}' must be one of {allowed}, got {value!r}")
    elif kind is float:
        if isinstance(value, str):
            # YAML 1.1 reads '1e-3' as a string; accept anything float() reads.
            try:
                value = float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key '{dotted}' must be a number, got {value!r}")
        value = float(value)
    setattr(sub, key, value)


def _check_range(name: str, value: Any, meta: dict) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"config key '{name}' must be finite, got {value}")
    if lo is None or isinstance(value, bool):
        return
    low_ok = value > lo if meta.get("lo_open") else value >= lo
    if not low_ok or value > hi:
        bracket = "(" if meta.get("lo_open") else "["
        raise ConfigError(f"config key '{name}' = {value} is out of range; allowed {bracket}{lo}, {hi}]")


def validate(cfg: EnvConfig) -> EnvConfig:
    """Check every field's range and the cross-field rules; raise :class:`ConfigError`."""
    for section in dataclasses.fields(cfg):
        sub = getattr(cfg, section.name)
        for f in dataclasses.fields(sub):
            _check_range(f"{section.name}.{f.name}", getattr(sub, f.name), f.metadata)
    w = cfg.world
    if w.obstacle_radius_min > w.obstacle_radius_max:
        raise ConfigError("world.obstacle_radius_min must not exceed world.obstacle_radius_max")
    if not (0 <= w.start_x <= w.arena_size and 0 <= w.start_y <= w.arena_size):
        raise ConfigError(f"world.start_x/start_y must lie inside the arena [0, {w.arena_size}]")
    if min(w.start_x, w.start_y, w.arena_size - w.start_x, w.arena_size - w.start_y) < w.start_spread:
        raise ConfigError(f"the hunters' start circle (world.start_spread={w.start_spread} m around "
                          f"({w.start_x}, {w.start_y})) leaves the {w.arena_size} m arena; lower it or move the start")
    if 2 * w.obstacle_radius_max >= w.arena_size:
        raise ConfigError(f"world.obstacle_radius_max ({w.obstacle_radius_max} m) must be under half the arena "
                          f"({w.arena_size / 2} m) for an obstacle to fit")
    if w.num_hunters == 2 and w.encirclement_max_gap_deg <= 180.0:
        raise ConfigError("with world.num_hunters=2 the largest gap is always >= 180 deg; "
                          "set world.encirclement_max_gap_deg above 180 (e.g. 200)")
    e = cfg.evasion
    if e.gated and not e.patrol_speed <= w.target_max_speed <= e.sprint_speed:
        raise ConfigError(f"evasion.gate=alarm needs evasion.patrol_speed <= world.target_max_speed <= "
                          f"evasion.sprint_speed; got {e.patrol_speed}, {w.target_max_speed}, {e.sprint_speed}")
    if cfg.dynamics.dt > w.decision_period:
        raise ConfigError("dynamics.dt must not exceed world.decision_period")
    substeps = w.decision_period / cfg.dynamics.dt
    if abs(substeps - round(substeps)) > 1e-6:
        raise ConfigError(f"world.decision_period ({w.decision_period}) must be a whole multiple "
                          f"of dynamics.dt ({cfg.dynamics.dt})")
    return cfg


def describe() -> list[tuple[str, Any, str]]:
    """(key, default, doc) of every field, for ``--help`` and the docs."""
    rows = []
    cfg = EnvConfig()
    for section in dataclasses.fields(cfg):
        for f in dataclasses.fields(getattr(cfg, section.name)):
            rows.append((f"{section.name}.{f.name}", f.default, f.metadata["doc"]))
    return rows


#: keys added to the config after files were written, and the value the code had then (from the
#: stored section): a dataset or run from before keeps the rule it was made under.
_ADDED_KEYS = {
    # before this key, a wall within R_2 stood in for a hunter
    ("world", "wall_block_distance"): lambda world: world.get("attack_radius", 150.0),
    # before this key, contacts were resolved once after each decision
    ("world", "contact_checks"): lambda world: "decision",
}
