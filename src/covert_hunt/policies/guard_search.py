"""The covert guard's joint search (:meth:`CovertGuard._search`) as compiled loops over combinations.

A guarded episode has C candidate actions per hunter and C**M joint combinations (39 304 for
C = 34, M = 3). Everything the search asks of a combination decomposes by hunter or by pair of
hunters, so the arrays built here are small and per pair:

* ``terms`` (b, K, M-1, C, C): transmitter i's KL term (eq. 10-11) at decision k for the jammer's
  candidate and its own (the jammer's candidate sets the noise every transmitter is heard in);
  a combination's D at decision k is their sum over i, added in the order i = 1 .. M-1;
* ``cost`` (b, M, C): each hunter's change cost, inf where the candidate is blocked;
* ``apart`` (b, K, P, C, C): whether hunters i < j (P pairs, in that order) stay apart at decision k.

The kernels walk the combinations in C order (the last hunter fastest, as ``np.unravel_index``
reads a flat index) and keep the first minimum, so they pick exactly what the equivalent
(b, C**M) NumPy arrays would, with the same floating-point sums; episodes run in parallel.
:func:`pick_joint` skips the subtrees of combinations that cannot be picked (branch and bound on
the partial sums of costs and KL terms, both >= 0): after a combination met the budget, those
already costing as much, and, where only the tiers under the bound decide (a formation still
forming, one whose fall-back is the recovery search), those already over it.
"""

from __future__ import annotations

import numba
import numpy as np

#: score offsets of the search's tiers (the budget met, the bound met, no less covert than now, neither)
_NEAR, _CALM, _OPEN, _CLOSED = 5e5, 1e6, 2e6, 3e6
#: added to a recovery whose hunters would pass through each other after the second decision
_CROSSING = 1e5


def _pair_index(M: int) -> np.ndarray:
    """(M, M): the index of pair (i, j), i < j, in the order i = 0 .. M-1, j = i+1 .. M-1."""
    table = np.zeros((M, M), np.int64)
    p = 0
    for i in range(M):
        for j in range(i + 1, M):
            table[i, j] = p
            p += 1
    return table


@numba.njit(cache=True, inline="always")
def _next(idx, C, levels):
    """Advance the odometer over hunters 0..``levels``-1 of ``idx`` (M,) to the next combination
    (the last of them fastest); the lowest hunter whose candidate changed, -1 after the last."""
    for h in range(levels - 1, -1, -1):
        idx[h] += 1
        if idx[h] < C:
            return h
        idx[h] = 0
    return -1


@numba.njit(cache=True, inline="always")
def _fill(terms, cost, apart, pair, b, idx, h0, h1, dp, cp, okp):
    """Partial sums over hunters 0..h for ``h0`` <= h < ``h1`` (those below h0 are unchanged since
    the last combination): D at each decision ``dp`` (K, M), cost ``cp`` (M,), pairs apart ``okp``
    (K, M). Sums run in the order of the full ones (0 + t_1 + ... + t_{M-1}), so they are equal."""
    for h in range(h0, h1):
        c = idx[h]
        cp[h] = (cp[h - 1] if h > 0 else 0.0) + cost[b, h, c]
        for k in range(dp.shape[0]):
            if h == 0:
                dp[k, 0] = 0.0
                okp[k, 0] = True
                continue
            dp[k, h] = dp[k, h - 1] + terms[b, k, h - 1, idx[0], c]
            ok = okp[k, h - 1]
            i = 0
            while ok and i < h:
                ok = apart[b, k, pair[i, h], idx[i], c]
                i += 1
            okp[k, h] = ok


@numba.njit(cache=True, inline="always")
def _hopeless_prefix(cp, dp, L, best, only_near, bound):
    """The lowest hunter h < ``L`` such that no combination sharing candidates 0..h can still be
    picked, -1 if none (branch and bound: the search skips them, and picks the same). Costs and
    KL terms are >= 0, so a prefix's partial sums (``cp`` cost, ``dp`` D at both decisions) bound
    every completion's from below: once a combination met the budget (``best`` below the near
    tier, score = cost), a prefix costing no less cannot win; where only the tiers under the bound
    count (``only_near``), a prefix already over the bound at either decision cannot."""
    for h in range(L):
        if best < _NEAR and cp[h] >= best:
            return h
        if only_near and (dp[0, h] > bound or dp[1, h] > bound):
            return h
    return -1


@numba.njit(cache=True, inline="always")
def _skip_subtree(idx, C, s, L):
    """Move the odometer to the last combination sharing ``idx[0..s]`` (levels s+1..L-1 at C-1);
    returns how many outer combinations that passes over, the current one included."""
    rest = 0
    for h in range(s + 1, L):
        rest = rest * C + (C - 1 - idx[h])
        idx[h] = C - 1
    return rest + 1


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _pick_joint(terms, cost, apart, pair, budget, bound, d_now, reached, keep_forming, recovering):
    B, M, C = cost.shape
    pick = np.zeros(B, np.int64)
    met_any = np.zeros(B, np.bool_)
    near_any = np.zeros(B, np.bool_)
    d_pick = np.zeros(B)
    for b in numba.prange(B):
        idx = np.zeros(M, np.int64)
        dp, cp, okp = np.zeros((2, M)), np.zeros(M), np.zeros((2, M), np.bool_)
        best, best_d, flat, at = np.inf, 0.0, 0, -1
        best_offset, best_x = -1.0, np.inf
        met_b, near_b, L = False, False, M - 1
        last_ok = np.ones(C, np.bool_)
        # where nothing above the bound can be the answer: a formation still forming keeps its
        # proposal without one under the bound, one that has been covert goes to the recovery search
        only_near = (keep_forming and not reached[b]) or (recovering and reached[b])
        h = 0
        while h >= 0:  # over the other hunters' candidates; the last hunter's C in the loop inside
            _fill(terms, cost, apart, pair, b, idx, h, L, dp, cp, okp)
            s = _hopeless_prefix(cp, dp, L, best, only_near, bound)
            if s >= 0:
                flat += _skip_subtree(idx, C, s, L) * C
                h = _next(idx, C, L)
                continue
            if L == 0:
                base1 = base2 = base_cost = 0.0
                last_ok[:] = True
            else:
                base1, base2, base_cost = dp[0, L - 1], dp[1, L - 1], cp[L - 1]
                last_ok[:] = okp[0, L - 1] and okp[1, L - 1]
                for i in range(L):
                    for c in range(C):
                        last_ok[c] &= apart[b, 0, pair[i, L], idx[i], c] & apart[b, 1, pair[i, L], idx[i], c]
            j, reached_b, now_b = idx[0], reached[b], d_now[b]
            for c in range(C):
                if L == 0:
                    d1 = d2 = 0.0
                else:
                    d1 = base1 + terms[b, 0, L - 1, j, c]
                    d2 = base2 + terms[b, 1, L - 1, j, c]
                if only_near and (d1 > bound or d2 > bound):
                    continue
                total = base_cost + cost[b, L, c]
                open_ = last_ok[c] and np.isfinite(total)
                met = d1 <= budget and d2 <= budget and open_
                near = d1 <= bound and d2 <= bound and open_
                met_b |= met
                near_b |= near
                offset = -1.0  # a tier scored by cost
                if met:
                    score = total
                elif near:
                    score = _NEAR + total
                elif open_ and not reached_b and d1 <= now_b:
                    score = _CALM + total
                else:
                    # offset + x / budget, both terms >= 0: it cannot beat the best if the offset
                    # does not, nor within the best's own tier if x does not (rounding is monotonic)
                    offset = _OPEN if open_ else _CLOSED
                    x = d1 + d2 if reached_b else d1
                    if offset >= best or (offset == best_offset and x >= best_x):
                        continue
                    score = offset + x / budget
                if score < best or at < 0:  # np.argmin's choice: the first minimum
                    best, best_d, at, best_offset = score, d1, flat + c, offset
                    if offset >= 0.0:
                        best_x = x
            flat += C
            h = _next(idx, C, L)
        met_any[b], near_any[b] = met_b, near_b
        if only_near and not near_any[b]:  # forming: the proposal; recovering: replaced by pick_recovery
            at = 0
            best_d = 0.0  # combination 0: every hunter's first candidate
            for i in range(1, M):
                best_d += terms[b, 0, i - 1, 0, 0]
        pick[b], d_pick[b] = at, best_d
    return pick, met_any, near_any, d_pick


def pick_joint(terms, cost, apart, budget, bound, d_now, reached, keep_forming, recovering=False):
    """The search's tiers for b episodes over two decisions (``terms`` (b, 2, M-1, C, C),
    ``cost`` (b, M, C), ``apart`` (b, 2, P, C, C)).

    Score of a combination (lowest wins): its cost where both decisions meet ``budget``; 5e5 +
    cost where both meet ``bound``; 1e6 + cost, for a formation not yet ``reached``, where the
    first decision is no less covert than ``d_now``; else 2e6 (3e6 if not apart or blocked) +
    (D1 + D2 once reached, D1 before) / budget. ``keep_forming``: an episode not yet reached with
    nothing under the bound takes combination 0 (every proposal). ``recovering``: the caller
    replaces the pick of every ``reached`` episode with nothing under the bound (the guard's
    recovery search), so the search spends nothing on it and returns combination 0 there. Returns
    the flat pick (b,), whether some combination met the budget (b,) and the bound (b,), and D1 at
    the pick (b,). KL terms and costs must be >= 0 (the search bounds subtrees by partial sums)."""
    terms, cost = np.ascontiguousarray(terms, float), np.ascontiguousarray(cost, float)
    if (terms < 0).any() or (cost < 0).any():
        raise ValueError("the joint search needs KL terms and change costs >= 0")
    return _pick_joint(terms, cost, np.ascontiguousarray(apart, bool), _pair_index(cost.shape[1]), float(budget),
                       float(bound), np.ascontiguousarray(d_now, float), np.ascontiguousarray(reached, bool),
                       bool(keep_forming), bool(recovering))


@numba.njit(cache=True, inline="always")
def _no_better_recovery(dp, M, best, budget):
    """The lowest hunter h < M-1 whose prefix's D, summed over the decisions as the score sums it,
    already puts every completion at or above ``best`` (the score is >= 2e6 + that sum / budget,
    terms >= 0 and rounding monotonic), -1 if none: branch and bound, the same pick."""
    if not np.isfinite(best):
        return -1
    for h in range(M - 1):
        lower = dp[0, h] + dp[1, h]
        for k in range(2, dp.shape[0]):
            lower += dp[k, h]
        if _OPEN + lower / budget >= best:
            return h
    return -1


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _pick_recovery(terms, cost, apart, pair, budget):
    B, M, C = cost.shape
    K = terms.shape[1]
    pick = np.zeros(B, np.int64)
    d_pick = np.zeros(B)
    for b in numba.prange(B):
        idx = np.zeros(M, np.int64)
        dp, cp, okp = np.zeros((K, M)), np.zeros(M), np.zeros((K, M), np.bool_)
        best, best_d, flat, at = np.inf, 0.0, 0, -1
        h = 0
        while h >= 0:
            _fill(terms, cost, apart, pair, b, idx, h, M, dp, cp, okp)
            s = _no_better_recovery(dp, M, best, budget)
            if s >= 0:  # every completion of hunters 0..s scores no better than the best so far
                flat += _skip_subtree(idx, C, s, M)
                h = _next(idx, C, M)
                continue
            d1 = dp[0, M - 1]
            total_d = d1 + dp[1, M - 1]
            for k in range(2, K):
                total_d += dp[k, M - 1]
            open_ = np.isfinite(cp[M - 1]) and okp[0, M - 1] and okp[1, M - 1]
            apart_later = open_
            for k in range(2, K):
                apart_later = apart_later and okp[k, M - 1]
            score = (_OPEN if open_ else _CLOSED) + (total_d / budget + (0.0 if apart_later else _CROSSING))
            if score < best or at < 0:
                best, best_d, at = score, d1, flat
            flat += 1
            h = _next(idx, C, M)
        pick[b], d_pick[b] = at, best_d
    return pick, d_pick


def live_candidates(terms, bound) -> np.ndarray:
    """(b, M, C): the candidates that can be part of a combination whose D at the first decision
    is within ``bound``, from that decision's ``terms`` (b, M-1, C, C) — a superset (separations
    and blocking not counted). The terms are >= 0 and added in order, so such a combination's
    every term, and the jammer candidate's sum of each transmitter's least term, are within it."""
    transmitter = terms.min(axis=2) <= bound                       # (b, M-1, Ci)
    least = terms.min(axis=3)                                      # (b, M-1, Cj)
    total = np.zeros((least.shape[0], least.shape[2]))
    for i in range(least.shape[1]):  # in the search's order
        total = total + least[:, i]
    return np.concatenate([(total <= bound)[:, None], transmitter], axis=1)


def pick_recovery(terms, cost, apart, budget):
    """For formations that have been covert and have nothing under the bound: the least D summed
    over all K decisions (``terms`` (b, K, M-1, C, C), ``apart`` (b, K, P, C, C)), scored 2e6
    (3e6 where blocked or not apart over the first two) + sum / budget, plus 1e5 where two
    hunters would meet in decisions 3..K. Returns the flat pick (b,) and D1 at it (b,). KL terms must
    be >= 0 (the search bounds subtrees by partial sums)."""
    terms = np.ascontiguousarray(terms, float)
    if (terms < 0).any():
        raise ValueError("the recovery search needs KL terms >= 0")
    return _pick_recovery(terms, np.ascontiguousarray(cost, float), np.ascontiguousarray(apart, bool),
                          _pair_index(cost.shape[1]), float(budget))


def least_divergence(terms):
    """(b,) the least D over every joint combination, for ``terms`` (b, 1, M-1, C, C).

    A combination's D is its transmitters' terms summed for the jammer's candidate they share,
    each term depending on its own transmitter's candidate alone: the least is, for each jammer
    candidate, the sum of each transmitter's least term, least over the jammer's — O(M C²) where
    walking the C**M combinations is O(C**M). Summed in the walk's order, with terms >= 0 and
    rounding monotonic, it is the walk's minimum bit for bit (a NaN term counted as +inf: the walk
    never takes a NaN sum)."""
    terms = np.asarray(terms, float)[:, 0]
    t = np.where(np.isnan(terms), np.inf, terms).min(axis=3)      # (b, M-1, Cj): each transmitter's least
    total = np.zeros((t.shape[0], t.shape[2]))
    for i in range(t.shape[1]):  # in the walk's order: 0 + t_1 + ... + t_{M-1}
        total = total + t[:, i]
    return total.min(axis=1)


def pair_apart(pos: np.ndarray, start: np.ndarray, separation: float) -> np.ndarray:
    """(b, P, C, C) for the P pairs of hunters i < j (in that order): whether candidates (ci, cj)
    of positions ``pos`` (b, M, C, 2) stay ``separation`` apart, or no nearer than the pair is now
    at ``start`` (b, M, 2). Each candidate is predicted alone; two that pass through each other
    are a plan the world stops at contact, so their D is a fiction."""
    b, M, C = pos.shape[:3]
    pairs = pairs_of(M)
    out = np.empty((b, len(pairs), C, C), bool)
    for p, (i, j) in enumerate(pairs):
        gap = np.linalg.norm(pos[:, i, :, None] - pos[:, j, None, :], axis=-1)     # (b, C, C)
        now = np.linalg.norm(start[:, i] - start[:, j], axis=-1)[:, None, None]
        out[:, p] = (gap >= separation) | (gap >= now - 0.5)
    return out


def pairs_of(M: int) -> list[tuple[int, int]]:
    """The hunter pairs i < j in the order of ``apart``'s pair axis."""
    return [(i, j) for i in range(M) for j in range(i + 1, M)]


def combine(tables: np.ndarray, M: int, op: str) -> np.ndarray:
    """(b, C**M) over joint combinations from per-pair tables: ``op`` "sum" adds transmitter
    terms (b, M-1, C, C) (pairs (0, i), in the order i = 1 .. M-1), "and" joins separations
    (b, P, C, C) (:func:`pairs_of`)."""
    b, _, C, _ = tables.shape
    pairs = [(0, i) for i in range(1, M)] if op == "sum" else pairs_of(M)
    out = np.zeros((b,) + (C,) * M) if op == "sum" else np.ones((b,) + (C,) * M, bool)
    for (i, j), table in zip(pairs, tables.transpose(1, 0, 2, 3), strict=True):
        shape = [b] + [1] * M
        shape[1 + i] = shape[1 + j] = C
        out = out + table.reshape(shape) if op == "sum" else out & table.reshape(shape)
    return out.reshape(b, -1)


def pick_joint_arrays(terms, cost, apart, budget, bound, d_now, reached, keep_forming, recovering=False):
    """:func:`pick_joint` written as (b, C**M) arrays: its definition, for tests and the benchmark
    (a few dozen passes over b × C**M values: the former implementation)."""
    b, M, C = cost.shape
    D1, D2 = combine(terms[:, 0], M, "sum"), combine(terms[:, 1], M, "sum")
    total = sum(cost[:, i].reshape([b] + [1] * i + [C] + [1] * (M - 1 - i)) for i in range(M))
    total = np.broadcast_to(total, (b,) + (C,) * M).reshape(b, -1)
    open_ = np.isfinite(total) & combine(apart[:, 0], M, "and") & combine(apart[:, 1], M, "and")
    met = (D1 <= budget) & (D2 <= budget) & open_
    near = (D1 <= bound) & (D2 <= bound) & open_
    calm = (D1 <= d_now[:, None]) & open_ & ~reached[:, None]
    fallback = np.where(reached[:, None], D1 + D2, D1) / budget
    score = np.where(met, total, np.where(near, _NEAR + total, np.where(calm, _CALM + total,
                                                                        np.where(open_, _OPEN, _CLOSED) + fallback)))
    pick = np.argmin(score, axis=1)
    if keep_forming:
        pick = np.where(~reached & ~near.any(axis=1), 0, pick)
    if recovering:
        pick = np.where(reached & ~near.any(axis=1), 0, pick)
    return pick, met.any(axis=1), near.any(axis=1), D1[np.arange(b), pick]
