"""Statistics of a results table: intervals that are bounded, IQMs, probabilities of improvement,
differences with the power to see them (Agarwal et al. 2021, "Deep RL at the edge of the
statistical precipice"; ``rliable``).

Every row of a published table is S training seeds, each evaluated on the same E test episodes.
A row's per-episode outcomes therefore form an S × E matrix whose rows share their columns: the
design is *crossed* (every seed plays every episode), not nested. The intervals here resample
both axes — seeds with replacement, and one draw of episodes with replacement applied to every
seed — and take percentiles, so they carry both sources of variation (training noise and episode
difficulty), are bounded by the data (a success interval never leaves [0, 1]) and stay
meaningful for one seed (episodes alone). A difference between two rows resamples the episodes
once for both (they are paired by episode) and the seeds of each row on their own (or jointly,
when the two rows are one training run evaluated two ways, e.g. with and without the guard).

Aggregates: the mean for rates, the interquartile mean (IQM, rliable's ``aggregate_iqm``) for
the continuous per-episode metrics; episodes where a metric is undefined (steps to capture of an
episode not captured) are left out of it. Probability of improvement is rliable's
(Mann-Whitney over seeds, per evaluation setting, averaged), its interval rliable's stratified
bootstrap. A claim is *shown* when the difference's 95 % interval excludes zero, otherwise *not
shown at this power*; the minimum detectable difference (two-sided α = 0.05, power 0.8) is
``(z_0.975 + z_0.8) · SE`` with SE the bootstrap standard error of the difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: bootstrap replicates of every interval (fixed generator: the table is reproducible)
REPS = 2000
#: z_{0.975} + z_{0.80}: a difference this many standard errors wide is detected 80 % of the time
MDD_Z = 1.959964 + 0.841621


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95 % bootstrap interval and standard error."""

    value: float
    low: float
    high: float
    se: float

    def as_dict(self) -> dict:
        return {"value": self.value, "low": self.low, "high": self.high, "se": self.se}


def _iqm(values: np.ndarray) -> float:
    from rliable import metrics

    v = values[np.isfinite(values)]
    return float(metrics.aggregate_iqm(v)) if v.size else float("nan")


def _mean(values: np.ndarray) -> float:
    v = values[np.isfinite(values)]
    return float(v.mean()) if v.size else float("nan")


AGGREGATES = {"mean": _mean, "iqm": _iqm}


def _matrix(x) -> np.ndarray:
    m = np.asarray(x, dtype=float)
    if m.ndim == 1:
        m = m[None]
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"expected a (seeds, episodes) matrix, got shape {m.shape}")
    return m


def _estimate(point: float, boot: np.ndarray) -> Estimate:
    boot = boot[np.isfinite(boot)]
    if not np.isfinite(point) or boot.size == 0:
        return Estimate(point, float("nan"), float("nan"), float("nan"))
    low, high = np.percentile(boot, [2.5, 97.5])
    return Estimate(point, float(low), float(high), float(boot.std(ddof=1)) if boot.size > 1 else float("nan"))


def _draws(rng: np.random.Generator, n: int, reps: int) -> np.ndarray:
    return rng.integers(0, n, size=(reps, n))


def _replicates(m: np.ndarray, aggregate: str, s_idx: np.ndarray, e_idx: np.ndarray) -> np.ndarray:
    """``aggregate`` of each bootstrap replicate (seeds ``s_idx[r]``, episodes ``e_idx[r]``)."""
    if aggregate == "mean":  # vectorised: the mean of the defined entries of each replicate
        sample = m[s_idx[:, :, None], e_idx[:, None, :]]
        defined = np.isfinite(sample)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(defined, sample, 0.0).sum(axis=(1, 2)) / defined.sum(axis=(1, 2))
    f = AGGREGATES[aggregate]
    return np.array([f(m[np.ix_(s, e)].ravel()) for s, e in zip(s_idx, e_idx, strict=True)])


def interval(scores, aggregate: str = "mean", reps: int = REPS, seed: int = 0) -> Estimate:
    """``aggregate`` of an S × E matrix of per-episode scores (NaN: undefined), with its 95 %
    percentile interval by the crossed bootstrap over seeds and episodes."""
    m = _matrix(scores)
    rng = np.random.default_rng(seed)
    s_idx, e_idx = _draws(rng, m.shape[0], reps), _draws(rng, m.shape[1], reps)
    return _estimate(AGGREGATES[aggregate](m.ravel()), _replicates(m, aggregate, s_idx, e_idx))


def _pooled(num: np.ndarray, den: np.ndarray, s_idx: np.ndarray | None = None, e_idx: np.ndarray | None = None):
    """sum(num) / sum(den): of the matrices (a float), or of each bootstrap replicate (an array)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        if s_idx is None:
            return float(num.sum() / den.sum()) if den.sum() else float("nan")
        take = (s_idx[:, :, None], e_idx[:, None, :])
        return num[take].sum(axis=(1, 2)) / den[take].sum(axis=(1, 2))


def ratio_interval(numerator, denominator, reps: int = REPS, seed: int = 0) -> Estimate:
    """A pooled rate sum(numerator) / sum(denominator) over S × E matrices (violations over the
    steps after the first covert step), with the crossed bootstrap's interval."""
    num, den = _matrix(numerator), _matrix(denominator)
    rng = np.random.default_rng(seed)
    s_idx, e_idx = _draws(rng, num.shape[0], reps), _draws(rng, num.shape[1], reps)
    return _estimate(_pooled(num, den), _pooled(num, den, s_idx, e_idx))


def ratio_difference(base: tuple, other: tuple, paired_seeds: bool = False, reps: int = REPS, seed: int = 0) -> dict:
    """``other``'s pooled rate minus ``base``'s, each a (numerator, denominator) pair of S × E
    matrices over the same E episodes, resampled as :func:`difference` resamples; the two rates
    themselves as ``base_rate`` and ``other_rate``."""
    (an, ad), (bn, bd) = (tuple(_matrix(x) for x in side) for side in (base, other))
    if an.shape[1] != bn.shape[1]:
        raise ValueError(f"the rows played different episodes ({an.shape[1]} and {bn.shape[1]})")
    if paired_seeds and an.shape[0] != bn.shape[0]:
        raise ValueError("paired seeds need as many seeds on both sides")
    rng = np.random.default_rng(seed)
    e_idx = _draws(rng, an.shape[1], reps)
    sa = _draws(rng, an.shape[0], reps)
    sb = sa if paired_seeds else _draws(rng, bn.shape[0], reps)
    rate_a, rate_b = _pooled(an, ad), _pooled(bn, bd)
    est = _estimate(rate_b - rate_a, _pooled(bn, bd, sb, e_idx) - _pooled(an, ad, sa, e_idx))
    return {**est.as_dict(), "mdd": MDD_Z * est.se, "verdict": verdict(est), "base_rate": rate_a, "other_rate": rate_b}


def difference(base, other, aggregate: str = "mean", paired_seeds: bool = False, reps: int = REPS,
               seed: int = 0) -> dict:
    """``other`` minus ``base`` (S × E matrices over the same E episodes): the difference with its
    interval, standard error, minimum detectable difference and verdict. ``paired_seeds``: row s
    of both is one training run (the same seeds resampled for both)."""
    a, b = _matrix(base), _matrix(other)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"the rows played different episodes ({a.shape[1]} and {b.shape[1]})")
    if paired_seeds and a.shape[0] != b.shape[0]:
        raise ValueError("paired seeds need as many seeds on both sides")
    f = AGGREGATES[aggregate]
    rng = np.random.default_rng(seed)
    e_idx = _draws(rng, a.shape[1], reps)
    sa = _draws(rng, a.shape[0], reps)
    sb = sa if paired_seeds else _draws(rng, b.shape[0], reps)
    boot = _replicates(b, aggregate, sb, e_idx) - _replicates(a, aggregate, sa, e_idx)
    est = _estimate(f(b.ravel()) - f(a.ravel()), boot)
    return {**est.as_dict(), "mdd": MDD_Z * est.se, "verdict": verdict(est)}


def verdict(est: Estimate) -> str:
    """"shown" when the 95 % interval of a difference excludes zero, else "not shown at this power"."""
    if not (np.isfinite(est.low) and np.isfinite(est.high)):
        return "not shown at this power"
    return "shown" if est.low > 0 or est.high < 0 else "not shown at this power"


def probability_of_improvement(x, y, reps: int = REPS, seed: int = 0) -> Estimate:
    """P(X > Y) of rliable: scores are (seeds, settings) matrices of per-seed aggregates (one column
    per evaluation setting); its interval by rliable's stratified bootstrap over seeds."""
    from rliable import library as rly
    from rliable import metrics

    x, y = _matrix(x), _matrix(y)
    if x.shape[1] != y.shape[1]:
        raise ValueError("both sides need the same evaluation settings")
    np.random.seed(seed)  # rliable's bootstrap draws from NumPy's global generator
    point, cis = rly.get_interval_estimates({"pair": (x, y)}, metrics.probability_of_improvement, reps=reps)
    value = float(np.asarray(point["pair"]).ravel()[0])
    low, high = (float(v) for v in np.asarray(cis["pair"]).ravel()[:2])
    return Estimate(value, low, high, float("nan"))


def performance_profile(scores: dict, taus: np.ndarray) -> dict:
    """rliable's performance profile: for each row (a (seeds, settings) matrix) the fraction of runs
    whose score exceeds each threshold in ``taus``, with its interval."""
    from rliable import library as rly

    np.random.seed(0)
    return rly.create_performance_profile({k: _matrix(v) for k, v in scores.items()}, taus, reps=REPS)
