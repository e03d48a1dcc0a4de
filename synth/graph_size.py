"""How big a bounce graph will be, estimated from its partition before it is built.

:func:`synth.graph.bounce_graph`'s exact size check follows the candidate-pair sweep
(:func:`synth.visibility.candidate_pairs`), which on a real map takes longer than users wait
for a refusal (about 25 s on the 15,572-segment warehouse map). This module answers "is it
certainly too big?" from a random sample of sources in well under a second, and the build asks it
first (:func:`check_size`):

- For every sampled source segment i, the segments seen from its midpoint (one angular
  sweep, :func:`point_seen_segments`). A segment seen from a point of open segment i is seen
  by segment i (Def. 5), so this count :math:`\\ell_i` never exceeds i's out-degree
  :math:`x_i` in the graph: it is cheap and it is a lower bound, source by source.
- For a few of them, the out-degree itself, with the graph's own per-source test
  (:func:`synth.safety._arcs_from` on the facing segments of the edges its midpoint sees,
  :func:`synth.visibility.seen_edges`): the ratio :math:`\\sum x / \\sum \\ell` turns the
  cheap count into the estimate.

The lower bound is distribution-free: the sources are drawn uniformly *with* replacement, so
the :math:`\\ell_i` are i.i.d. and non-negative, and a test martingale (betting, after
Waudby-Smith and Ramdas, "Estimating means of bounded random variables by betting", JRSS B
2024) bounds their mean from below at the stated confidence without any upper range (none is
known: one source may see every other segment). The arcs are :math:`m` times the mean
out-degree, so :math:`m` times that bound is a lower bound on the arcs, and so on the
candidate pairs too (every arc is one). :func:`check_size` refuses only when that bound is
over the limit: a graph that fits is refused with probability at most ``1 - confidence``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from synth._arrays import runs
from synth.errors import InvalidQueryError
from synth.partitioning import Partition
from synth.raycast import ray_shoot
from synth.safety import _arcs_from
from synth.visibility import angular_knots, facing, seen_edges

__all__ = ["ArcEstimate", "estimate_arcs", "check_size", "point_seen_segments", "out_degrees",
           "betting_lower_bound", "SAMPLE_MIN_SEGMENTS"]

#: Partitions with fewer segments are never sampled by :func:`check_size`: their candidate
#: sweep takes well under a second, so the exact check alone is fast enough.
SAMPLE_MIN_SEGMENTS = 2000


@dataclass(frozen=True)
class ArcEstimate:
    """The projected size of a bounce graph (arcs are directed: both directions count).

    Attributes
    ----------
    segments : int
        Segments of the partition (the graph's nodes).
    estimate : float
        Projected number of arcs.
    lower : int
        A lower bound on the arcs (and so on the candidate pairs) that holds with
        probability at least ``confidence`` over the sample.
    confidence : float
        Of ``lower``.
    rel_stderr : float
        Relative standard error of ``estimate`` (delta method over the sample; 0 when every
        source was counted exactly).
    sources : int
        Distinct sources whose midpoint sweep was counted.
    exact_sources : int
        Distinct sources whose out-degree was counted exactly.
    seconds : float
        Wall time of the estimate.
    """

    segments: int
    estimate: float
    lower: int
    confidence: float
    rel_stderr: float
    sources: int
    exact_sources: int
    seconds: float

    def __str__(self) -> str:
        return (f"about {self.estimate:,.0f} arcs (at least {self.lower:,} at "
                f"{100 * self.confidence:g} % confidence, from {self.sources:,} of "
                f"{self.segments:,} segments sampled)")


def _segments_by_edge(part: Partition) -> tuple[np.ndarray, np.ndarray]:
    """Segment ids grouped by original edge: edge e's are ``order[start[e]:start[e + 1]]``,
    ascending (the partition numbers an edge's segments consecutively, but nothing here
    relies on it)."""
    order = np.argsort(part.seg_edge, kind="stable")
    start = np.searchsorted(part.seg_edge[order], np.arange(part.env.n_edges + 1))
    return order, start


def point_seen_segments(part: Partition, sources: np.ndarray) -> list[np.ndarray]:
    """The segments seen from the midpoint of each source segment (sorted ids).

    From a point, the first edge hit is the same over the open angular gap between two
    consecutive directions toward vertices (the sweep of :func:`synth.visibility.seen_edges`),
    and the part of it seen over the gap runs between the crossings of the gap's two bounding
    rays with its line. One ray per gap finds the edge; the bounding rays are nudged inward
    by a thousandth of the gap, so the piece found is inside the piece seen; a segment
    counts when it overlaps that piece by more than ten length tolerances, and only when it
    also passes the graph's facing test.
    Every segment returned is therefore seen by the source segment through the interior
    (Def. 5): the count is a lower bound on the source's out-degree.

    Parameters
    ----------
    part : Partition
    sources : (k,) int
        Source segment ids.

    Returns
    -------
    list of numpy.ndarray of int64
        Per source, the ids of the segments seen from its midpoint.

    Examples
    --------
    From the middle of the square's bottom side, the other three sides:

    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> [s.tolist() for s in point_seen_segments(partition(load_environment("square")), [0])]
    [[1, 2, 3]]
    """
    env = part.env
    tol = env.tolerance
    sources = np.asarray(sources, dtype=np.int64)
    k = len(sources)
    if k == 0:
        return []
    a, b = part.seg_start[sources], part.seg_end[sources]
    o = 0.5 * (a + b)
    t = (b - a) / part.seg_length[sources][:, None]
    knots = angular_knots(env.vertices, o, t, tol)
    width = np.diff(knots, axis=1)
    r, c = np.nonzero(width > 1e-9)
    nrm = np.stack([-t[:, 1], t[:, 0]], 1)

    def direction(th, rows):
        return np.cos(th)[:, None] * t[rows] + np.sin(th)[:, None] * nrm[rows]

    # One ray through the middle of each gap names the edge seen over all of it.
    hits = ray_shoot(env.edge_start, env.edge_end, o[r], direction(0.5 * (knots[r, c]
                     + knots[r, c + 1]), r), next_index=env.edge_next,
                     exclude=part.seg_edge[sources][r], tol=tol)
    e, pm = hits.segment, hits.position
    ok = e >= 0
    ok[ok] = (pm[ok] > 2 * tol) & (pm[ok] < env.edge_length[e[ok]] - 2 * tol)  # no vertex
    r, c, e, pm = r[ok], c[ok], e[ok], pm[ok]
    # The piece of e seen over the gap runs between its two bounding rays' crossings of e's
    # line, here with the rays nudged inward by a thousandth of the gap: s along e solves
    # o + t d = A + s u, so s = cross(o - A, d) / cross(u, d).
    A = env.edge_start[e]
    u = (env.edge_end[e] - A) / env.edge_length[e][:, None]
    w = width[r, c]
    ends = []
    for th in (knots[r, c] + 1e-3 * w, knots[r, c + 1] - 1e-3 * w):
        d = direction(th, r)
        den = u[:, 0] * d[:, 1] - u[:, 1] * d[:, 0]
        num = (o[r, 0] - A[:, 0]) * d[:, 1] - (o[r, 1] - A[:, 1]) * d[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            ends.append((num / den, den))
    (s1, den1), (s2, den2) = ends
    # A bounding ray nearly along e, or crossings that do not bracket the middle ray's hit,
    # would be float noise: such gaps are dropped (the count only gets smaller).
    good = (np.abs(den1) > 1e-6) & (np.abs(den2) > 1e-6) & (np.sign(den1) == np.sign(den2))
    lo_s, hi_s = np.minimum(s1, s2), np.maximum(s1, s2)
    good &= (lo_s <= pm) & (pm <= hi_s)
    plo = np.maximum(lo_s, 0.0) + 10 * tol
    phi = np.minimum(hi_s, env.edge_length[e]) - 10 * tol
    keep = good & (phi > plo)
    r, e, plo, phi = r[keep], e[keep], plo[keep], phi[keep]
    # Segments in (edge, offset) order carry increasing positions along the whole boundary
    # (edge e's start at cum[e]), so each gap's piece is one run of them, found by bisection.
    srt = np.lexsort((part.seg_offset, part.seg_edge))
    cum = np.concatenate([[0.0], np.cumsum(env.edge_length)])
    e_s = part.seg_edge[srt]
    g0 = cum[e_s] + part.seg_offset[srt]
    g1 = g0 + part.seg_length[srt]
    first = np.searchsorted(e_s, np.arange(env.n_edges + 1))
    i0 = np.clip(np.searchsorted(g1, cum[e] + plo, side="right"), first[e], first[e + 1])
    i1 = np.clip(np.searchsorted(g0, cum[e] + phi, side="left"), first[e], first[e + 1])
    n = np.maximum(i1 - i0, 0)
    rows = np.repeat(r, n)
    idx = runs(i0, n)
    m = part.n_segments
    segs = srt[idx]
    # A segment is usually seen over several gaps: a (sources x segments) mask, some rows
    # at a time, removes the repeats faster than sorting the pairs.
    out = []
    step = max(1, (1 << 25) // m)
    bounds = np.searchsorted(rows, np.arange(k + 1))   # rows ascend with the gaps
    for q0 in range(0, k, step):
        q1 = min(k, q0 + step)
        mask = np.zeros((q1 - q0, m), dtype=bool)
        sl = slice(bounds[q0], bounds[q1])
        mask[rows[sl] - q0, segs[sl]] = True
        for q in range(q0, q1):
            out.append(facing(part, int(sources[q]), np.flatnonzero(mask[q - q0]), tol))
    return out


def out_degrees(part: Partition, sources: np.ndarray) -> np.ndarray:
    """The exact out-degree of each source segment in the bounce graph.

    The graph's per-source test (:func:`synth.safety._arcs_from`, visibility only) run from
    the source against the segments that face it on the edges its midpoint sees
    (:func:`synth.visibility.seen_edges`: every segment it can see is on one of them, the
    premise of :func:`synth.visibility.candidate_pairs`).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> out_degrees(partition(load_environment("square")), [0, 1]).tolist()
    [3, 3]
    """
    env = part.env
    sources = np.asarray(sources, dtype=np.int64)
    if len(sources) == 0:
        return np.zeros(0, dtype=np.int64)
    d = part.seg_end[sources] - part.seg_start[sources]
    t = d / part.seg_length[sources][:, None]
    mid = 0.5 * (part.seg_start[sources] + part.seg_end[sources])
    A = seen_edges(env, mid, t, exclude=part.seg_edge[sources])
    order, start = _segments_by_edge(part)
    u0 = part.seg_offset
    u1 = part.seg_offset + part.seg_length
    deg = np.zeros(len(sources), dtype=np.int64)
    for q, i in enumerate(sources.tolist()):
        E = A.indices[A.indptr[q] : A.indptr[q + 1]]
        if len(E) == 0:
            continue
        J = np.sort(np.concatenate([order[start[e] : start[e + 1]] for e in E]))
        R = facing(part, i, J.astype(np.int64), env.tolerance)
        if len(R) == 0:
            continue
        T, _ = _arcs_from(env, int(part.seg_edge[i]), float(u0[i]), float(u1[i]),
                          part.seg_edge[R], u0[R], u1[R], candidates=False)
        deg[q] = len(T)
    return deg


def betting_lower_bound(x: np.ndarray, confidence: float) -> float:
    """A lower confidence bound on the mean of i.i.d. non-negative samples, by betting.

    For a candidate mean μ, the capital :math:`K(μ) = \\prod_i (1 + λ_i (x_i - μ))` with
    :math:`0 \\le λ_i \\le 1/(2μ)` chosen from the samples before i only is non-negative (as
    :math:`x_i \\ge 0`) and has expectation 1 when μ is the true mean, so by Markov's
    inequality :math:`K(μ) \\ge 1/α` has probability at most :math:`α = 1 - ` confidence.
    The bound is the μ at which :math:`K(μ)` falls to :math:`1/α` (K decreases in μ).
    :math:`λ_i` is the predictable plug-in :math:`\\sqrt{2 \\ln(1/α) / (n \\hat σ^2_{i-1})}`.
    Nothing is assumed about how large a sample may be.

    Parameters
    ----------
    x : (n,) float
        Samples, >= 0, in the order they were drawn.
    confidence : float
        In (0, 1).

    Returns
    -------
    float
        0.0 when the samples cannot tell the mean from 0.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = rng.exponential(10.0, 400)         # true mean 10
    >>> 8.0 < betting_lower_bound(x, 0.99) < 10.0
    True
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n == 0 or not np.any(x > 0):
        return 0.0
    alpha = 1.0 - confidence
    target = math.log(1.0 / alpha)
    # Running mean and variance of the samples before each one (predictable), with a prior
    # pseudo-variance of (mean / 2)^2 so that a few equal samples do not bet everything.
    k = np.arange(n)
    csum = np.concatenate([[0.0], np.cumsum(x)[:-1]])
    csq = np.concatenate([[0.0], np.cumsum(x * x)[:-1]])
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(k > 0, csum / np.maximum(k, 1), 0.0)
        ss = np.maximum(csq - k * mean * mean, 0.0)
        var = (mean * mean / 4 + ss) / (k + 1)
        # Nothing to bet on before a positive sample: a zero mean says nothing of the scale.
        lam0 = np.where(mean > 0, np.sqrt(2 * target / (n * var)), 0.0)
    lam0 = np.nan_to_num(lam0, nan=0.0, posinf=np.inf)

    def log_capital(mu: float) -> float:
        lam = np.minimum(lam0, 0.5 / mu)
        return float(np.sum(np.log1p(lam * (x - mu))))

    lo, hi = 0.0, float(x.max())
    if log_capital(hi * 1e-12 + 1e-300) < target:
        return 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if mid <= 0.0:
            break
        if log_capital(mid) >= target:
            lo = mid
        else:
            hi = mid
    return lo


#: :func:`check_size` first counts this many of its draws, and stops there when the graph is
#: clearly within its limits (:data:`SETTLE_FACTOR`).
FIRST_DRAWS = 100
#: ... when this factor times the first draws' estimate is still under the least limit.
SETTLE_FACTOR = 1.5


def estimate_arcs(part: Partition, *, samples: int = 400, exact: int = 8, seed: int = 0,
                  confidence: float = 0.999, settle_below: float | None = None
                  ) -> ArcEstimate:
    """Estimate the arcs of ``bounce_graph(part)`` from a sample of sources, without building.

    Parameters
    ----------
    part : Partition
    samples : int
        Sources drawn (uniformly, with replacement) for the midpoint sweep. When it is at
        least the number of segments, every segment is counted exactly instead.
    exact : int
        How many of the distinct drawn sources also get their exact out-degree (the costly
        count: about 75 ms each on the warehouse map, against about 2 ms for a sweep).
    seed : int
        Of the sample.
    confidence : float
        Of the lower bound.
    settle_below : float, optional
        Stop after the first :data:`FIRST_DRAWS` draws when :data:`SETTLE_FACTOR` times
        their estimate is under this (the caller only asks whether the arcs may exceed it:
        a lower bound over it is then out of reach). The estimate is that of those draws
        (fewer sources, a wider error); otherwise, and by default, that of all the draws,
        the same as without it.

    Returns
    -------
    ArcEstimate

    Examples
    --------
    >>> from synth.generate import random_star
    >>> from synth.partitioning import partition
    >>> part = partition(random_star(40, irregularity=0.4, spikiness=0.3, seed=0))
    >>> est = estimate_arcs(part, samples=60, exact=6)
    >>> est.lower <= 14120 and est.sources <= 60     # the graph has 14,120 arcs
    True
    """
    t0 = time.perf_counter()
    m = part.n_segments
    if samples >= m:
        total = int(out_degrees(part, np.arange(m)).sum())
        return ArcEstimate(m, float(total), total, 1.0, 0.0, m, m, time.perf_counter() - t0)
    rng = np.random.default_rng(seed)
    draw = rng.integers(0, m, samples)
    counts: dict[int, float] = {}     # sweep counts per source (each source's own)
    degrees: dict[int, float] = {}    # exact out-degrees
    if settle_below is not None and FIRST_DRAWS < samples:
        est = _from_draws(part, draw[:FIRST_DRAWS], exact, confidence, counts, degrees, t0)
        if SETTLE_FACTOR * est.estimate < settle_below:
            return est
    return _from_draws(part, draw, exact, confidence, counts, degrees, t0)


def _from_draws(part: Partition, draw: np.ndarray, exact: int, confidence: float,
                counts: dict, degrees: dict, t0: float) -> ArcEstimate:
    """:func:`estimate_arcs` of the draws ``draw``, counting the sources ``counts`` and
    ``degrees`` do not hold yet (and adding them there)."""
    m = part.n_segments
    uniq, inv = np.unique(draw, return_inverse=True)
    new = [int(s) for s in uniq if int(s) not in counts]
    for s, seen in zip(new, point_seen_segments(part, np.array(new, dtype=np.int64)),
                       strict=True):
        counts[s] = float(len(seen))
    ell_u = np.array([counts[int(s)] for s in uniq], dtype=float)
    ell = ell_u[inv]
    # The exact counts go to the first distinct sources in drawing order: a uniform
    # sample of sources too, independent of their sweep counts.
    first = draw[np.sort(np.unique(inv, return_index=True)[1])][: max(0, exact)]
    todo = [int(s) for s in first if int(s) not in degrees]
    for s, x in zip(todo, out_degrees(part, np.array(todo, dtype=np.int64)), strict=True):
        degrees[s] = float(x)
    pos = np.searchsorted(uniq, first)
    x_e = np.array([degrees[int(s)] for s in first], dtype=float)
    l_e = ell_u[pos]
    mean_l = float(ell.mean())
    if len(first) and l_e.sum() > 0:
        ratio = float(x_e.sum() / l_e.sum())
    else:
        ratio = 1.0  # no exact count: the sweep count alone (itself a lower bound)
    est = m * mean_l * ratio
    # Delta method: the relative variance of a product of two independent-ish means.
    rv = ell.var(ddof=1) / (len(ell) * mean_l**2) if mean_l > 0 and len(ell) > 1 else 0.0
    if len(first) > 1 and l_e.sum() > 0:
        res = x_e - ratio * l_e
        rv += res.var(ddof=1) / (len(first) * max(l_e.mean(), 1e-300) ** 2) / ratio**2
    lower = int(math.floor(m * betting_lower_bound(ell, confidence)))
    return ArcEstimate(m, est, lower, confidence, math.sqrt(rv), len(uniq), len(first),
                       time.perf_counter() - t0)


def check_size(part: Partition, max_arcs: int | None, *, other_limit: int | None = None
               ) -> ArcEstimate | None:
    """Refuse a graph that is certainly over ``max_arcs`` arcs, in well under a second.

    Does nothing (returns None) when there is no limit or the partition has fewer than
    :data:`SAMPLE_MIN_SEGMENTS` segments (nothing is sampled: small builds pay nothing), and
    returns the estimate when its lower bound is within the limit (it cannot tell: the exact
    check after the candidate sweep decides). A graph clearly within ``max_arcs`` and
    ``other_limit`` (the least limit the caller holds the estimate to next, if any) is told
    from the first draws alone (``estimate_arcs(..., settle_below=...)``): a quarter of the
    time, and no refusal the full sample would not make (it refuses only when the full
    sample's bound is over the limit, as without them).

    Raises
    ------
    InvalidQueryError
        In one line, with the estimate and its bound, when the lower bound (at 99.9 %
        confidence) exceeds ``max_arcs``.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> check_size(partition(load_environment("square")), 1) is None   # too small to sample
    True
    """
    m = part.n_segments
    if max_arcs is None or m < SAMPLE_MIN_SEGMENTS:
        return None
    est = estimate_arcs(part, settle_below=min(max_arcs, other_limit or max_arcs))
    if est.lower > max_arcs:
        raise InvalidQueryError(
            f"the bounce graph would have {est}, over max_arcs={max_arcs:,}: simplify the "
            f"map or raise the limit (--max-arcs)")
    return est
