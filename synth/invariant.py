"""Invariant patrols: cycles that are safe only from a set of positions the lap keeps.

A whole-segment patrol (:mod:`synth.patrol`) needs every stage of the cycle to be safe from
its *whole* source segment. A stable cycle needs less: position sets ``I_0, ..., I_{L-1}``, one
on each contact segment, such that every action of stage k takes the robot from anywhere in
``I_k`` into ``I_{k+1}`` (and the last stage back into ``I_0``). Then a robot started in
``I_0`` stays on the cycle forever: the image of a subset is a subset of the image.

:func:`invariant_cycle` finds such sets for one candidate segment cycle:

1. **Stage bounds from sets.** Each stage's action bounds are the widest certified safe
   interval from its current source set into its target segment
   (:func:`synth.safety.safe_intervals`). A stage that is not safe from its whole segment
   starts from the best of a few sub-pieces of it.
2. **Intervals.** The convex width program of :mod:`synth.optimize` (contraction budget
   ``rho``, as for whole-segment cycles) picks the action intervals inside those bounds.
3. **Sets.** The attractor of the interval-valued lap (the confinement intervals of
   :func:`synth.cycles.cycle_data`) is widened by a radius r on the first segment and carried
   once round the lap by :func:`synth.safety.propagate_sets` (beam test + landing interval,
   padded outward). The largest r (bisection) for which every stage is safe and the lap lands
   back inside the widened set gives the invariant sets. When even a tiny r fails, the sets
   shrink to the attractor and the bounds are recomputed from them (steps 1-3 repeat).
   When the intervals had to be narrowed to fit, the bounds are recomputed from the sets
   found (up to :data:`REFINE` times) and the widest certified answer is kept.

The answer is re-checked by the same propagation; the plan certificate
(:func:`synth.certify.certify_plan`) re-decides every stage exactly from the recorded sets.

Examples
--------
>>> from synth.model_files import load_environment
>>> from synth.graph import bounce_graph
>>> G = bounce_graph(load_environment("two_rooms"))
>>> inv = invariant_cycle(G, (5, 6, 12, 16), rho=0.9)
>>> inv.found, inv.segments, inv.width > 0.01
(True, (5, 6, 12, 16), True)
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import networkx as nx
import numpy as np

from synth.cycles import CycleData, cycle_data
from synth.environment import Environment, Piece
from synth.errors import InvalidQueryError
from synth.geometry import readonly
from synth.graph import PSI
from synth.optimize import DEFAULT_MARGIN, ModelBank, Stages, max_width, min_contraction
from synth.partitioning import Partition
from synth.safety import propagate_sets, safe_intervals
from synth.transition import hit_affine

__all__ = ["InvariantCycle", "invariant_cycle", "lap_sets", "SPLIT", "ROUNDS"]

log = logging.getLogger(__name__)

#: A stage unsafe from its whole segment is tried from this many equal sub-pieces of it.
SPLIT = 8
#: Most rounds of "bounds from sets, intervals, sets" per candidate cycle.
ROUNDS = 6
#: Rounds that re-derive the bounds from invariant sets already found (to widen them).
REFINE = 2
#: Bisection steps on the radius of the first invariant set.
BISECT = 30
#: Fractions of the optimal widths tried round the same nominal headings (never 0: a
#: fixed heading is no interval, and the certificate refuses it).
SHRINK = (1.0, 0.5, 0.25, 0.1, 0.03, 0.01, 0.003)


@dataclass(frozen=True, eq=False)
class InvariantCycle:
    """Invariant position sets of one segment cycle, or why there are none.

    Attributes
    ----------
    segments : tuple of int
        The cycle (stage k flies from ``segments[k]`` to ``segments[k + 1]``, cyclically).
    found : bool
    reason : str
        Why not, when not found.
    intervals : (L, 2) float
        Action interval of each stage (radians).
    nominal : (L,) float
        Nominal heading of each stage.
    sets : (L, 2) float
        Invariant set of each stage's source, arc lengths along the segment (from its start).
    edge_sets : (L, 2) float
        The same sets in arc lengths along the original edge (what the plan file records).
    width : float
        Narrowest action interval (rad).
    worst_contraction : float
        Worst-case contraction per lap over actions in the intervals.
    cycle : CycleData or None
        Limit cycle and confinement at the nominal headings.
    whole_first : bool
        The first set is its whole segment (every robot on it stays on the cycle).
    solves : int
        Convex problems solved.
    """

    segments: tuple
    found: bool
    reason: str = ""
    intervals: np.ndarray = field(default_factory=lambda: readonly(np.zeros((0, 2))))
    nominal: np.ndarray = field(default_factory=lambda: readonly(np.zeros(0)))
    sets: np.ndarray = field(default_factory=lambda: readonly(np.zeros((0, 2))))
    edge_sets: np.ndarray = field(default_factory=lambda: readonly(np.zeros((0, 2))))
    width: float = math.nan
    worst_contraction: float = math.nan
    cycle: CycleData | None = None
    whole_first: bool = False
    solves: int = 0
    value: float = math.nan


def lap_sets(env: Environment, part: Partition, cycle, intervals, first) -> np.ndarray | None:
    """Carry a set on the first segment once round the lap (padded, certified by the beam
    test): the L + 1 sets in edge arc lengths, or None when a stage is not safe from its set.

    ``first`` is ``(lo, hi)`` in arc lengths along the first segment. Row L is where the lap
    lands back on the first segment; the cycle is invariant from ``first`` when row L lies
    inside row 0.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> env = load_environment("square")
    >>> s = lap_sets(env, partition(env), (0, 1, 2, 3), [(0.4, 0.5)] * 4, (0.0, 100.0))
    >>> bool(s[0, 0] <= s[4, 0] and s[4, 1] <= s[0, 1])
    True
    """
    cyc = tuple(int(s) for s in cycle)
    iv = np.asarray(intervals, dtype=float).reshape(len(cyc), 2)
    off0 = float(part.seg_offset[cyc[0]])
    cur = (int(part.seg_edge[cyc[0]]), off0 + float(first[0]), off0 + float(first[1]))
    out = [cur[1:]]
    pad = env.tolerances.pad
    for k, t in enumerate(cyc[1:] + cyc[:1]):
        ok, a, b = propagate_sets(env, Piece(*cur), part.piece(t), iv[k, 0], iv[k, 1], pad=pad)
        if not ok[0]:
            return None
        cur = (int(part.seg_edge[t]), float(a[0]), float(b[0]))
        out.append(cur[1:])
    return np.array(out)


def _slopes(part, cyc, iv):
    src = np.array(cyc)
    dst = np.roll(src, -1)
    m_lo, _ = hit_affine(part, src, dst, iv[:, 0])
    m_hi, _ = hit_affine(part, src, dst, iv[:, 1])
    return np.abs(np.atleast_1d(m_lo)), np.abs(np.atleast_1d(m_hi))


def _inside(inner, outer, tol) -> bool:
    return bool(inner[0] >= outer[0] - tol and inner[1] <= outer[1] + tol)


def _stage_bounds(env, part, cyc, sets):
    """Widest certified safe interval of each stage from its source set (edge arc lengths)
    into its whole target segment; (lo, hi) arrays with nan where there is none."""
    L = len(cyc)
    lo, hi = np.full(L, np.nan), np.full(L, np.nan)
    for k in range(L):
        e = int(part.seg_edge[cyc[k]])
        ivs = safe_intervals(env, Piece(e, float(sets[k][0]), float(sets[k][1])),
                             part.piece(cyc[(k + 1) % L]))
        if ivs:
            lo[k], hi[k] = ivs[0]
    return lo, hi


def _seed_sets(env, part, cyc):
    """Source sets to start from: the whole segment where the stage is safe from it, else
    the sub-piece (of :data:`SPLIT`) with the widest safe interval."""
    L = len(cyc)
    sets = [tuple(part.piece(s))[1:] for s in cyc]
    lo, hi = _stage_bounds(env, part, cyc, sets)
    for k in np.nonzero(np.isnan(lo))[0].tolist():
        a, b = sets[k]
        best, best_w = None, 0.0
        for split in (SPLIT, SPLIT**2):  # finer pieces only when no coarse one is safe
            cuts = np.linspace(a, b, split + 1)
            for x0, x1 in zip(cuts[:-1], cuts[1:], strict=True):
                ivs = safe_intervals(env, Piece(int(part.seg_edge[cyc[k]]), float(x0),
                                                float(x1)), part.piece(cyc[(k + 1) % L]))
                if ivs and ivs[0][1] - ivs[0][0] > best_w:
                    best, best_w = (float(x0), float(x1)), ivs[0][1] - ivs[0][0]
            if best is not None:
                break
        if best is None:
            return None, k
        sets[k] = best
    return sets, -1


def _largest_radius(env, part, cyc, iv, core, ell):
    """Largest r with the first set ``core`` widened by r invariant and safe (bisection;
    safety is monotone in r because beams from nested sets nest): (r, sets) or None."""
    tol = 0.0

    def test(r):
        first = (max(0.0, core[0] - r), min(ell, core[1] + r))
        s = lap_sets(env, part, cyc, iv, first)
        if s is None:
            return None
        off = float(part.seg_offset[cyc[0]])
        return s if _inside(s[-1], (first[0] + off, first[1] + off), tol) else None

    r_hi = max(core[0], ell - core[1])
    got = test(r_hi)
    if got is not None:
        return r_hi, got
    # Padding makes the tracked set grow by ~pad per stage: r must exceed what the lap adds.
    r_lo = 1e3 * env.tolerances.pad * len(cyc)
    best = test(r_lo)
    if best is None:
        return None
    lo, hi = r_lo, r_hi
    for _ in range(BISECT):
        mid = 0.5 * (lo + hi)
        got = test(mid)
        if got is not None:
            lo, best = mid, got
        else:
            hi = mid
        if hi - lo <= 1e-6 * ell:
            break
    return lo, best


def invariant_cycle(G: nx.DiGraph, cycle, *, rho: float = 0.9, objective: str = "width",
                    width: float = 0.0, constant: bool = False,
                    margin: float = DEFAULT_MARGIN, epsilon: float | None = None,
                    bank: ModelBank | None = None) -> InvariantCycle:
    """Invariant sets and action intervals of one segment cycle (see the module docstring).

    Parameters
    ----------
    G : networkx.DiGraph
        A bounce graph (its arcs' ``psi``; the cycle's arcs need not be safe from whole
        segments).
    cycle : sequence of int
        Segment cycle.
    rho : float
        Worst-case contraction budget per lap (objective "width").
    objective : {"width", "contraction"}
        Widest narrowest interval within ``rho``, or least contraction with intervals of
        ``width``.
    width : float
        Interval width of the "contraction" objective (radians).
    constant : bool
        One interval for every stage.
    margin : float
        Headings inside [margin, π − margin].
    epsilon : float, optional
        Accuracy of the lap counts of :func:`synth.cycles.cycle_data`.
    bank : ModelBank, optional
        Compiled convex models to reuse.

    Returns
    -------
    InvariantCycle
        ``found`` False with a reason when no round gives certified invariant sets.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> inv = invariant_cycle(bounce_graph(load_environment("square")), (0, 1, 2, 3))
    >>> inv.found, inv.whole_first, np.round(inv.sets[0], 6).tolist()
    (True, True, [0.0, 100.0])
    """
    part: Partition = G.graph["partition"]
    env = part.env
    cyc = tuple(int(s) for s in cycle)
    L = len(cyc)
    for a, b in zip(cyc, cyc[1:] + cyc[:1], strict=True):
        if not G.has_edge(a, b):
            return InvariantCycle(cyc, False, f"segment {b} is not visible from segment {a}")
    psi = np.array([G[a][b][PSI] for a, b in zip(cyc, cyc[1:] + cyc[:1], strict=True)])
    bank = bank if bank is not None else ModelBank()
    sets, k_bad = _seed_sets(env, part, cyc)
    if sets is None:
        return InvariantCycle(cyc, False, f"stage {k_bad} ({cyc[k_bad]} -> "
                              f"{cyc[(k_bad + 1) % L]}) is safe from no piece of its segment")
    ell0 = float(part.seg_length[cyc[0]])
    solves = 0
    why = ""
    prev = None
    best: InvariantCycle | None = None
    refined = 0
    for _ in range(ROUNDS):
        lo, hi = _stage_bounds(env, part, cyc, sets)
        gap = np.isnan(lo)
        if gap.any():
            if prev is None:
                k = int(np.argmax(gap))
                why = f"stage {k} has no safe action from its set"
                break
            # The bounds only steer the optimiser (the sets are certified below): a stage
            # with none from its new set keeps the bounds of its previous one.
            lo[gap], hi[gap] = prev[0][gap], prev[1][gap]
        prev = (lo, hi)
        st = Stages(psi=psi, lo=lo, hi=hi)
        if objective == "contraction":
            sol = min_contraction(st, width=width, constant=constant, margin=margin, bank=bank)
        else:
            sol = max_width(st, rho=rho, constant=constant, margin=margin, bank=bank)
        solves += sol.solves
        if not sol.found or not sol.worst_contraction < 1.0:
            why = sol.reason or "no contracting intervals inside the stage bounds"
            break
        full = np.asarray(sol.intervals, dtype=float)
        nom = np.asarray(sol.nominal, dtype=float)
        data = None
        for f in SHRINK:
            # Narrower intervals round the same headings: a smaller attractor, which may fit
            # where the stage bounds hold (the widest that does is kept).
            iv = nom[:, None] + f * (full - nom[:, None])
            try:
                data = cycle_data(part, cyc, nom, iv, epsilon=epsilon)
            except InvalidQueryError as exc:
                why = str(exc)
                break
            core = tuple(map(float, data.confinement[0]))
            got = _largest_radius(env, part, cyc, iv, core, ell0)
            if got is None:
                continue
            _, s = got
            off = part.seg_offset[np.array(cyc)]
            edge_sets = s[:L]
            local = edge_sets - off[:, None]
            whole = bool(local[0, 0] <= 0.0 and local[0, 1] >= ell0 * (1 - 1e-12))
            wc = float(np.prod(np.maximum(*_slopes(part, cyc, iv))))
            w = float((iv[:, 1] - iv[:, 0]).min())
            value = wc if objective == "contraction" else w
            found = InvariantCycle(cyc, True, "", readonly(iv), readonly(nom.copy()),
                                   readonly(local), readonly(edge_sets.copy()), w, wc, data,
                                   whole, solves, float(value))
            if best is None or (value < best.value if objective == "contraction"
                                else value > best.value):
                best = found
            break
        if best is not None:
            if f == 1.0 or refined >= REFINE:
                break
            # Propagate, intersect, repeat: the bounds from the invariant sets just found
            # (smaller than the sets they came from, so wider) may admit wider intervals.
            refined += 1
            sets = [tuple(map(float, row)) for row in best.edge_sets]
            continue
        if data is None:
            break
        # Not even the attractor of narrow intervals is safe: recompute the bounds from small
        # sets round the limit cycle of these headings (smaller sets, other safe intervals).
        ln = part.seg_length[np.array(cyc)]
        pos = np.asarray(data.positions, dtype=float)
        grow = 0.02 * ln
        loc = np.column_stack([np.maximum(pos - grow, 0.0), np.minimum(pos + grow, ln)])
        sets = [tuple(map(float, row + part.seg_offset[s])) for row, s in zip(loc, cyc,
                                                                                strict=True)]
        why = "no invariant sets round the limit cycle are safe under its intervals"
    if best is not None:
        return replace(best, solves=solves)
    return InvariantCycle(cyc, False, f"cycle {cyc}: {why}", solves=solves)
