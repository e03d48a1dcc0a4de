"""Limit cycles of bounce cycles: fixed points, contraction, confinement, lap counts.

A cycle of stages with fixed headings is a composition of affine hit maps (DESIGN §3), so its
return map on the first segment is affine: :func:`cycle_data` gives its fixed point (the limit
cycle; Theorem 1 for any segment cycle), the contact points, the contraction per lap, the
interval each contact is confined to when the actions vary inside their intervals, and the
laps to reach ε by Corollary 4 (:func:`laps_to_epsilon`, the one lap count of synth).

Convex polygons have closed forms: :func:`lemma3_range` (Lemma 3's fixed-angle range) and
:func:`theorem1_fixed_point` (Theorem 1's d_FP).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.geometry import readonly
from synth.partitioning import Partition
from synth.transition import compose_affine, hit_affine

__all__ = [
    "laps_to_epsilon",
    "CycleData",
    "cycle_data",
    "convex_ring",
    "interior_angles",
    "lemma3_range",
    "theorem1_fixed_point",
]

log = logging.getLogger(__name__)


def laps_to_epsilon(contraction: float, length: float, epsilon: float) -> int:
    """Corollary 4: laps of a cycle with contraction C until an interval of length ℓ is
    within ε, the fewest k >= 0 with ``C**k * 2ℓ <= ε``: ``⌈log(ε / 2ℓ) / log C⌉``.

    Examples
    --------
    >>> laps_to_epsilon(0.5, 100.0, 1.0)
    8
    >>> laps_to_epsilon(0.5, 0.4, 1.0)   # already within ε
    0
    """
    if not (math.isfinite(contraction) and 0 <= contraction < 1):
        raise InvalidQueryError(f"contraction {contraction!r} must be in [0, 1)")
    if not (epsilon > 0 and length >= 0):
        raise InvalidQueryError("length must be >= 0 and epsilon positive")
    if 2.0 * length <= epsilon:
        return 0
    if contraction == 0.0:
        return 1
    # The nudge keeps an exact power (k = 3.0000000001 from rounding) from costing a lap.
    return max(0, math.ceil(math.log(epsilon / (2.0 * length)) / math.log(contraction) - 1e-12))


@dataclass(frozen=True, eq=False)
class CycleData:
    """The limit cycle of a segment cycle under fixed nominal headings, and its funnel.

    Attributes
    ----------
    segments : tuple of int
        The cycle (the last stage returns to ``segments[0]``).
    headings : (L,) float
        Nominal heading of each stage.
    positions : (L,) float
        Contact arc lengths of the limit cycle (``positions[0]`` is the fixed point of the
        return map on the first segment).
    points : (L, 2) float
        Contact points of the limit cycle.
    slope, offset : float
        The return map on the first segment, ``x -> slope * x + offset``.
    contraction : float
        ``|slope|``: per-lap contraction at the nominal headings (Def. 12).
    worst_contraction : float
        Largest per-lap contraction over actions inside the intervals.
    confinement : (L, 2) float
        Interval of arc lengths on each stage's segment that the robot is confined to after
        convergence when its actions vary inside their intervals (the invariant interval of
        the interval-valued return map); ``[p, p]`` for fixed headings.
    epsilon : float
        The accuracy of the counts below (model units).
    laps_to_epsilon, bounces_to_epsilon : int
        Corollary 4 at the nominal headings: laps ``⌈log(ε / 2ℓ) / log C⌉`` after which the
        possible positions on the first segment span less than ε, and the bounces they take.
    laps_to_confinement : int or None
        Laps after which every possible position is within ε/2 of the confinement interval
        when the actions vary in their intervals (Hausdorff contraction by the worst case);
        None when the worst case does not contract.
    """

    segments: tuple
    headings: np.ndarray
    positions: np.ndarray
    points: np.ndarray
    slope: float
    offset: float
    contraction: float
    worst_contraction: float
    confinement: np.ndarray
    epsilon: float
    laps_to_epsilon: int
    bounces_to_epsilon: int
    laps_to_confinement: int | None

    def to_dict(self) -> dict:
        """The plan file's ``cycle`` object (DESIGN §1)."""
        return {
            "segments": list(self.segments),
            "contact_points": self.points.tolist(),
            "positions": self.positions.tolist(),
            "headings": self.headings.tolist(),
            "return_map": [self.slope, self.offset],
            "contraction": self.contraction,
            "worst_contraction": self.worst_contraction,
            "confinement": [{"segment": int(s), "interval": list(map(float, iv))}
                            for s, iv in zip(self.segments, self.confinement, strict=True)],
            "epsilon": self.epsilon,
            "laps_to_epsilon": self.laps_to_epsilon,
            "bounces_to_epsilon": self.bounces_to_epsilon,
            "laps_to_confinement": self.laps_to_confinement,
        }


def cycle_data(part: Partition, cycle, headings, intervals=None, *,
               epsilon: float | None = None, max_laps: int = 100_000) -> CycleData:
    """Fixed point, contact points, contraction and confinement of a segment cycle.

    Parameters
    ----------
    part : Partition
    cycle : sequence of int
        Segments ``s_0, ..., s_{L-1}``; stage k flies from ``s_k`` to ``s_{k+1}`` (cyclic).
    headings : (L,) float
        Nominal heading of each stage.
    intervals : (L, 2) float, optional
        Action intervals (default: the fixed headings).
    epsilon : float, optional
        Accuracy for the lap counts, default 1e-3 of the first segment's length.
    max_laps : int
        Iteration cap of the confinement interval (reached only when the worst case barely
        contracts).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> p = partition(load_environment("square"))
    >>> c = cycle_data(p, (0, 1, 2, 3), [math.atan(0.5)] * 4)
    >>> round(float(c.positions[0]), 9), round(c.contraction, 9)    # 100 tan θ / (1 + tan θ)
    (33.333333333, 0.0625)
    """
    cyc = tuple(int(s) for s in cycle)
    L = len(cyc)
    src = np.array(cyc)
    dst = np.roll(src, -1)
    th = np.broadcast_to(np.asarray(headings, dtype=float), (L,))
    iv = (np.column_stack([th, th]) if intervals is None
          else np.asarray(intervals, dtype=float).reshape(L, 2))
    m, b = hit_affine(part, src, dst, th)
    m, b = np.atleast_1d(m), np.atleast_1d(b)
    slope, offset = compose_affine(zip(m.tolist(), b.tolist(), strict=True))
    ell0 = float(part.seg_length[cyc[0]])
    eps = 1e-3 * ell0 if epsilon is None else float(epsilon)
    if abs(slope) >= 1.0:
        raise InvalidQueryError(
            f"cycle {cyc} does not contract at these headings (|slope| = {abs(slope):.6g})"
        )
    x = offset / (1.0 - slope)
    pos = np.empty(L)
    pos[0] = x
    for k in range(L - 1):
        pos[k + 1] = m[k] * pos[k] + b[k]
    t = (part.seg_end[src] - part.seg_start[src]) / part.seg_length[src][:, None]
    pts = part.seg_start[src] + t * pos[:, None]
    # Corner rays bound the reachable interval (DESIGN §4): (x_hi, lo) and (x_lo, hi).
    m_lo, b_lo = (np.atleast_1d(v) for v in hit_affine(part, src, dst, iv[:, 0]))
    m_hi, b_hi = (np.atleast_1d(v) for v in hit_affine(part, src, dst, iv[:, 1]))
    worst = float(np.prod(np.maximum(np.abs(m_lo), np.abs(m_hi))))
    conf = _confinement(m_lo.tolist(), b_lo.tolist(), m_hi.tolist(), b_hi.tolist(), ell0,
                        worst, part.seg_length[src], max_laps)
    C = abs(slope)
    laps = laps_to_epsilon(C, ell0, eps)
    # Every possible position is within ε/2 of the confinement interval once the worst-case
    # contraction has shrunk the farthest start d0 below it: Corollary 4 with ℓ = d0.
    d0 = max(conf[0, 0], ell0 - conf[0, 1])
    laps_c = laps_to_epsilon(worst, d0, eps) if worst < 1.0 else None
    return CycleData(cyc, readonly(th), readonly(pos), readonly(pts), float(slope),
                     float(offset), C, worst, readonly(conf), eps, laps, laps * L, laps_c)


def _confinement(m_lo, b_lo, m_hi, b_hi, ell0, worst, lengths, max_laps) -> np.ndarray:
    """Invariant interval of the interval-valued return map, per stage (fixed-point iteration
    from the whole first segment; the map contracts in the Hausdorff metric by ``worst``)."""
    L = len(m_lo)
    lo, hi = 0.0, ell0
    tol = 1e-13 * max(ell0, 1.0)
    out = np.empty((L, 2))
    for _ in range(max_laps):
        a, b = lo, hi
        for k in range(L):
            out[k] = (a, b)
            u = m_lo[k] * b + b_lo[k]
            v = m_hi[k] * a + b_hi[k]
            a, b = (u, v) if u <= v else (v, u)
        done = abs(a - lo) <= tol and abs(b - hi) <= tol
        lo, hi = a, b
        if done:
            break
    else:
        log.warning("confinement interval not converged after %d laps (worst case %.6g)",
                    max_laps, worst)
    return np.clip(out, 0.0, np.asarray(lengths, dtype=float)[:, None])


# --------------------------------------------------------------------- convex polygons
def convex_ring(env: Environment) -> np.ndarray:
    """The outer ring of a strictly convex polygon without holes (else InvalidQueryError).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> convex_ring(load_environment("square")).shape
    (4, 2)
    """
    if env.holes:
        raise InvalidQueryError(f"{env.name or 'environment'}: has holes; Lemma 3 and "
                                "Theorem 1 need a convex polygon")
    v = env.outer
    a = np.roll(v, 1, axis=0)
    b = np.roll(v, -1, axis=0)
    cross = (v[:, 0] - a[:, 0]) * (b[:, 1] - v[:, 1]) - (v[:, 1] - a[:, 1]) * (b[:, 0] - v[:, 0])
    if np.any(cross <= 1e-12 * env.scale**2):
        k = int(np.argmax(cross <= 1e-12 * env.scale**2))
        raise InvalidQueryError(
            f"{env.name or 'environment'}: vertex {k} is not strictly convex; Lemma 3 and "
            "Theorem 1 need a strictly convex polygon"
        )
    return v


def interior_angles(v: np.ndarray) -> np.ndarray:
    """φ_i, the interior angle at vertex i (between edges i-1 and i)."""
    a = np.roll(v, 1, axis=0) - v
    b = np.roll(v, -1, axis=0) - v
    return np.arctan2(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a * b, axis=1))


def lemma3_range(env: Environment) -> tuple[float, float]:
    """Lemma 3: fixed angles θ in ``(0, θ_max)`` give a counter-clockwise cycle visiting
    every edge of a convex polygon in order, from any start.

    ``θ_max = min(min_i ∠v_{i+2} v_i v_{i+1}, min_i (π/2 − φ_i / 2))``: the first term keeps
    every bounce on the next edge, the second makes every bounce contract (Lemma 2). The
    clockwise cycle is the mirror image, θ in ``(π − θ_max, π)``.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> lo, hi = lemma3_range(load_environment("square"))
    >>> lo, round(hi / math.pi, 12)
    (0.0, 0.25)
    """
    v = convex_ring(env)
    v1 = np.roll(v, -1, axis=0)
    v2 = np.roll(v, -2, axis=0)
    a, b = v1 - v, v2 - v
    reach = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))
    phi = interior_angles(v)
    return 0.0, float(min(reach.min(), (0.5 * math.pi - 0.5 * phi).min()))


def theorem1_fixed_point(env: Environment, theta: float) -> float:
    """Theorem 1's ``d_FP``: distance from ``v_0`` of the limit cycle's contact on edge 0 under
    the fixed rule ``θ`` (counter-clockwise cycle, θ in Lemma 3's range).

    ``d_FP = Σ_j (−1)^{n−j−1} ℓ_j Π_{k=j}^{n−1} C_k / (1 − (−1)^n Π_k C_k)`` with
    ``C_k = sin θ / sin(θ + φ_{k+1})`` (Def. 11, right transition at vertex ``k + 1``).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> round(theorem1_fixed_point(load_environment("square"), math.atan(0.5)), 9)
    33.333333333
    """
    v = convex_ring(env)
    n = len(v)
    if not (0.0 < theta <= 0.5 * math.pi):
        raise InvalidQueryError(f"theta {theta!r} must lie in (0, π/2] (Theorem 1)")
    phi = interior_angles(v)
    ell = env.edge_length
    C = np.sin(theta) / np.sin(theta + np.roll(phi, -1))  # C_k for the bounce k -> k+1
    tail = np.cumprod(C[::-1])[::-1]                      # Π_{k=j}^{n-1} C_k
    sign = (-1.0) ** (n - np.arange(n) - 1)
    return float(np.sum(sign * ell * tail) / (1.0 - (-1.0) ** n * np.prod(C)))
