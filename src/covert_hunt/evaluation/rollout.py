"""Run B episodes at once with any hunter and target policy; record and score them."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.evaluation import snapshot as snap
from covert_hunt.policies.base import Policy
from covert_hunt.policies.guard import TIERS
from covert_hunt.world import HuntWorld, seeding


@dataclass
class Rollout:
    """Per-step records of a batch of episodes; arrays are (T, B, ...) with T = max length."""

    positions: np.ndarray    # (T+1, B, M+1, 2) [m], step 0 is the start
    kl: np.ndarray           # (T, B) per-step D
    covert_ok: np.ndarray    # (T, B)
    detected: np.ndarray     # (T, B)
    collisions: np.ndarray   # (T, B, M+1)
    rewards: np.ndarray      # (T, B)
    active: np.ndarray       # (T, B) the episode was running at this step
    captured: np.ndarray     # (B,)
    lengths: np.ndarray      # (B,) decisions played
    obstacles: np.ndarray    # (B, K, 3)
    kl_bound: float
    max_gap: float = float("nan")  # the encirclement threshold [rad] (world.encirclement_max_gap_deg)
    guard_tier: np.ndarray | None = None  # (T, B) a covert guard's tier of each decision (guard.TIERS)
    elapsed_s: float = float("nan")  # the rollout's wall time, every resumed part included
    resumed_at: int = 0  # the decision a snapshot resumed it from (0: played in one go)


class PolicyBlocks(Policy):
    """Several hunter policies on one batch: policy s acts for episodes s·B .. (s+1)·B − 1."""

    def __init__(self, policies: list[Policy], block: int):
        super().__init__(policies[0].cfg)
        self.policies, self.block = list(policies), int(block)
        self.name = "+".join(p.name for p in self.policies)

    def _parts(self, x):
        return [x[s * self.block:(s + 1) * self.block] for s in range(len(self.policies))]

    def reset(self, batch_size, mask=None):
        if batch_size != self.block * len(self.policies):
            raise ValueError(f"PolicyBlocks of {len(self.policies)} x {self.block} episodes reset for {batch_size}")
        for p, m in zip(self.policies, self._parts(mask) if mask is not None else [None] * len(self.policies),
                        strict=True):
            p.reset(self.block, m)

    def finish(self, ended):
        for p, e in zip(self.policies, self._parts(ended), strict=True):
            p.finish(e)

    def act(self, obs):
        return np.concatenate([np.asarray(p.act(o), dtype=float) for p, o in zip(self.policies, self._parts(obs),
                                                                               strict=True)])

    @property
    def tier(self):
        """The covert guards' tiers (:data:`~covert_hunt.policies.guard.TIERS`) when every policy is guarded."""
        tiers = [getattr(p, "tier", None) for p in self.policies]
        return None if any(t is None for t in tiers) else np.concatenate(tiers)


SNAPSHOT_EVERY_S = 120.0
"""seconds between a rollout's snapshots: a 3-MB pickle of a planner's evaluation takes ~30 ms"""


def rollout(cfg: EnvConfig, hunters: Policy, target: Policy, episodes: int, seed: int,
            progress=None, split: str = "test") -> Rollout:
    """Play episodes 0..``episodes``-1 of seed stream (``split``, ``seed``) in one batch until
    every one has ended (:mod:`covert_hunt.world.seeding`: ``test`` reports, ``validation``
    chooses, ``train-eval`` checks a training run)."""
    return rollout_many(cfg, [hunters], target, episodes, seed, progress, split)[0]


def rollout_many(cfg: EnvConfig, hunters: list[Policy], target: Policy, episodes: int, seed: int,
                 progress=None, split: str = "test", snapshot: str | Path | None = None,
                 snapshot_every_s: float | None = None, snapshot_key: dict | None = None) -> list[Rollout]:
    """:func:`rollout` of several hunter policies (several seeds of a learner, say) on the same
    episodes in one world of ``len(hunters)`` × ``episodes``: the simulator, the target policy and
    each step's bookkeeping run once for all of them. Returns one Rollout per policy, each as
    :func:`rollout` of that policy alone would record it.

    With a ``snapshot`` path the rollout pickles its whole state there every ``snapshot_every_s``
    seconds (default :data:`SNAPSHOT_EVERY_S`; 0: every decision) and, when that file exists,
    continues from it instead of starting (:mod:`~covert_hunt.evaluation.snapshot`): an
    evaluation cut off by the end of its process resumes where it was and ends as it would have.
    The file is removed when the rollout ends; ``snapshot_key`` (JSON-able) is part of what a
    snapshot must match, e.g. the trained runs."""
    start, S = time.perf_counter(), len(hunters)
    expected = snap.fingerprint(cfg, hunters, target, episodes, seed, split, snapshot_key) if snapshot else None
    saved = snap.load(snapshot, expected) if snapshot is not None else None
    policy = hunters[0] if S == 1 else PolicyBlocks(hunters, episodes)
    if saved is None:
        world = HuntWorld(cfg, batch_size=S * episodes)
        starts = [seeding.episode_entropy(split, seed, b) for b in range(episodes)]
        world.reset(seed=seed, stream=split, episode_seeds=starts * S)
        policy.reset(S * episodes)
        target.reset(S * episodes)
        pos = [world.vehicles[..., :2].copy()]
        rec = {k: [] for k in ("kl", "covert_ok", "detected", "collisions", "rewards", "active")}
        tiers, before, resumed_at = [], 0.0, 0
    else:  # the caller's policy objects take their saved state: what it reads of them afterwards is true
        for p, kept in zip([*hunters, target], [*saved["hunters"], saved["target"]], strict=True):
            snap.adopt(p, kept)
        world, pos, rec, tiers = saved["world"], saved["pos"], saved["rec"], saved["tiers"]
        before, resumed_at = saved["elapsed_s"], len(pos) - 1
    every, last = SNAPSHOT_EVERY_S if snapshot_every_s is None else snapshot_every_s, time.perf_counter()
    while not world.done.all():
        policy.finish(world.done.copy())
        actions = policy.act(world.hunter_observations())
        if getattr(policy, "tier", None) is not None:  # a covert guard: which of its steps decided
            tiers.append(policy.tier.astype(np.int8))
        reward, _, _, info = world.step(actions, target.act(world.target_observation()))
        pos.append(world.vehicles[..., :2].copy())
        for key, val in (("kl", info.kl), ("covert_ok", info.covert_ok), ("detected", info.detected),
                         ("collisions", info.collisions), ("rewards", reward), ("active", info.active)):
            rec[key].append(val)
        if progress is not None:
            progress(int(world.done.sum()))
        now = time.perf_counter()
        if snapshot is not None and now - last >= every and not world.done.all():
            snap.save(snapshot, {"fingerprint": expected, "world": world, "hunters": hunters, "target": target,
                                 "pos": pos, "rec": rec, "tiers": tiers, "elapsed_s": before + now - start},
                      progress={"decision": len(pos) - 1, "ended": int(world.done.sum()),
                                "episodes": int(world.done.size)})
            last = now
    elapsed = before + time.perf_counter() - start
    snap.remove(snapshot)
    positions, steps = np.stack(pos), {k: np.stack(v) for k, v in rec.items()}
    tier = np.stack(tiers) if tiers else None
    out = []
    for s in range(S):
        rows = slice(s * episodes, (s + 1) * episodes)
        T = int(world.t[rows].max())  # the length this block alone would have been played for
        out.append(Rollout(positions=positions[:T + 1, rows], **{k: v[:T, rows] for k, v in steps.items()},
                           captured=world.captured[rows].copy(), lengths=world.t[rows].copy(),
                           obstacles=world.obstacles[rows].copy(), kl_bound=world.kl_bound,
                           max_gap=float(np.radians(cfg.world.encirclement_max_gap_deg)),
                           guard_tier=None if tier is None else tier[:T, rows], elapsed_s=elapsed,
                           resumed_at=resumed_at))
    return out


def strict_captures(ro: Rollout) -> np.ndarray:
    """Captured episodes (B,) whose hunters alone surround the target at the capture step (its
    largest angular gap, walls not counted, under the threshold): the target inside their hull."""
    from covert_hunt.world.scenario import max_angular_gap

    B = ro.captured.shape[0]
    final = ro.positions[ro.lengths, np.arange(B)]                       # (B, M+1, 2)
    gap = max_angular_gap(final[:, :-1], final[:, -1])
    return ro.captured & (gap < ro.max_gap)


def first_covert_index(covert_ok: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Index (B,) of the first covert active step of each episode in (T, B) masks; -1 if none."""
    ok = covert_ok & active
    return np.where(ok.any(axis=0), np.argmax(ok, axis=0), -1)


def first_covert_step(ro: Rollout) -> np.ndarray:
    """Index of the first covert step of each episode (-1 if it never was covert)."""
    return first_covert_index(ro.covert_ok, ro.active)


def after_first_covert(ro: Rollout) -> np.ndarray:
    """(T, B) the active steps from each episode's first covert step on."""
    first = first_covert_step(ro)
    t = np.arange(ro.active.shape[0])[:, None]
    return ro.active & (first[None] >= 0) & (t >= first[None])


def guard_tiers(ro: Rollout) -> dict | None:
    """Where a guarded rollout's violations come from: for each of the guard's tiers
    (:data:`~covert_hunt.policies.guard.TIERS`), the share of the steps after the first covert
    step that it decided and the violations among them (count, and rate within the tier);
    None for an unguarded rollout. The guard's tier is its own judgement (its estimate of the
    target), the violation the world's truth: under sensing noise a step the guard kept can violate."""
    if ro.guard_tier is None:
        return None
    after = after_first_covert(ro)
    viol = after & ~ro.covert_ok
    total = max(int(after.sum()), 1)
    out = {}
    for i, name in enumerate(TIERS):
        steps = after & (ro.guard_tier == i)
        n = int(steps.sum())
        out[name] = {"share_of_steps": n / total, "violations": int((viol & steps).sum()),
                     "violation_rate": float((viol & steps).sum() / n) if n else float("nan")}
    return out


# (label, key of summarise(), format): what every table of results shows, CLI and report alike
METRIC_COLUMNS = [
    ("success rate", "success_rate", "pct"),
    ("success, target inside the hunters' hull", "strict_success_rate", "pct"),
    ("steps to capture", "steps_to_capture_mean", "f1"),
    ("covert violations (all steps)", "violation_rate", "pct"),
    ("violations after first covert step", "violation_rate_after_first_covert", "pct"),
    ("first covert step (median)", "first_covert_step_median", "f0"),
    ("never covert", "never_covert_fraction", "pct"),
    ("detections per step", "detection_rate", "pct"),
    ("collisions per episode", "collisions_per_episode", "f2"),
]


def format_metric(value: float, kind: str, half: float = float("nan")) -> str:
    """``kind`` "pct" (a rate shown in percent) or "fN" (N decimals); ``half`` a CI half-width."""
    if not np.isfinite(value):
        return "—"
    scale, digits = (100.0, 1) if kind == "pct" else (1.0, int(kind[1:]))
    text = f"{value * scale:.{digits}f}"
    if np.isfinite(half):
        text += f" ± {half * scale:.{digits}f}"
    return text + (" %" if kind == "pct" else "")


def summarise(ro: Rollout) -> dict:
    """The evaluation metrics (section IV plus what the covertness analysis needs).

    Violation rates are over all steps of all episodes, and over the steps after each
    episode's formation first met the bound (the co-located start cannot be covert, see
    ``docs/model.md``).
    """
    act = ro.active
    steps = act.sum()
    first = first_covert_step(ro)
    after = after_first_covert(ro)
    viol = act & ~ro.covert_ok
    hunter_hits = ro.collisions[..., :-1].any(-1) & act
    def median_or_nan(x):
        return float(np.median(x)) if x.size else float("nan")

    return {
        "episodes": int(act.shape[1]),
        "success_rate": float(ro.captured.mean()),
        # the capture rule lets a wall within R_2 stand in for a hunter; strictly, the hunters alone
        # must surround the target (max gap without walls) at the capture step
        "strict_success_rate": float(strict_captures(ro).mean()),
        "steps_to_capture_mean": float(ro.lengths[ro.captured].mean()) if ro.captured.any() else float("nan"),
        "steps_to_capture_median": median_or_nan(ro.lengths[ro.captured]),
        "violation_rate": float(viol.sum() / max(steps, 1)),
        # undefined (nan), not 0, when no formation ever met the bound
        "violation_rate_after_first_covert": float((viol & after).sum() / after.sum()) if after.any() else float("nan"),
        "first_covert_step_median": median_or_nan(first[first >= 0]),
        "never_covert_fraction": float((first < 0).mean()),
        "detection_rate": float((ro.detected & act).sum() / max(steps, 1)),
        "mean_kl": float(ro.kl[act].mean()),
        "collisions_per_episode": float(hunter_hits.sum() / act.shape[1]),
        "mean_return": float(ro.rewards.sum(0).mean()),
    }
