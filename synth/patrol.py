"""Patrol synthesis: stable bounce cycles that visit a sequence of walls (paper §6.1, §7.2).

A patrol request (Def. 15) names original edges (or segments of P') to visit cyclically. The
query is answered in three steps:

1. **Candidate cycles** (:func:`synth.patrol_query.candidate_cycles`): closed walks of the
   safe graph whose original edges follow the request, shortest first up to a cap.
2. **Optimisation** (:mod:`synth.optimize`): every stage of a candidate is safe from its whole
   segment, so a candidate is only its per-stage ``psi`` and safe interval; the best widths
   or contraction come from convex programs compiled once per cycle length.
3. **The cycle** (:func:`synth.cycles.cycle_data`): for the chosen nominal headings, the
   limit cycle, its contraction and confinement, and the laps to reach ε (Corollary 4).

:func:`convex_patrol` is the constant fixed-angle patrol of all edges of a convex polygon in
counter-clockwise order (Lemma 3, Theorem 1: :mod:`synth.cycles`). The table ``synth patrol``
prints is :func:`synth.report.patrol_report`.

Examples
--------
>>> from synth.model_files import load_environment
>>> from synth.graph import bounce_graph
>>> G = bounce_graph(load_environment("square"))
>>> res = plan_patrol(G, PatrolQuery(edges=(0, 1, 2, 3), rho=0.5))
>>> res.status, res.segments, round(res.width, 4)
('optimal', (0, 1, 2, 3), 0.6892)
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import networkx as nx
import numpy as np

from synth.certify import certify_plan
from synth.cycles import CycleData, convex_ring, cycle_data
from synth.errors import InvalidQueryError
from synth.geometry import readonly
from synth.optimize import (
    DEFAULT_MARGIN,
    CycleSolution,
    ModelBank,
    Stages,
    max_width,
    min_contraction,
)
from synth.partitioning import Partition
from synth.patrol_query import (
    OBJECTIVES,
    CandidateSet,
    PatrolQuery,
    candidate_cycles,
    cycle_stages,
)
from synth.plan import Plan, PlanSet, Stage
from synth.status import Outcome, Status, accuracy_warnings, timings
from synth.transition import beam_is_safe, hit_affine

# The request type and its objective names are the planner's too (re-exported).
__all__ = ["OBJECTIVES", "PatrolQuery", "PatrolResult", "plan_patrol", "convex_patrol"]

log = logging.getLogger(__name__)

# ---------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class PatrolResult(Outcome):
    """The answer to a patrol request (a record: infeasible is an answer, not an error).

    Attributes
    ----------
    status : Status
        ``optimal`` over the candidate cycles; ``limit`` when the candidate enumeration was
        truncated at its cap (the best of those enumerated, not proven best).
    reason : str
        Why, when no cycle is returned (or what limited the answer).
    query : PatrolQuery
    segments, edges : tuple of int
        The chosen cycle and its original edges (empty when none).
    intervals : (L, 2) float
        Action interval of each stage (radians).
    nominal : (L,) float
        Nominal heading of each stage.
    objective : str
        The query's objective name ("width", "contraction" or "tradeoff").
    value : float or None
        The objective's value: width (rad) for width/tradeoff, contraction for contraction;
        None when no cycle is found.
    width : float or None
        Narrowest interval width (rad); ``required_accuracy`` is half of it.
    cycle : CycleData or None
    curve : (K, 2) float
        The tradeoff curve ``(rho, best width)`` (nan: no cycle contracts by rho); empty
        unless the objective is "tradeoff".
    candidates : int
        Candidate cycles enumerated; ``cap`` and ``truncated`` say whether the cap bound.
    candidates_tried : int
        Candidates whose optimisation problem was solved (the others were pruned by bounds).
    solves : int
        Convex problems solved.
    verified : bool
        Every stage re-checked by :func:`synth.transition.beam_is_safe` over its interval.
    timings : mapping
        Seconds: ``candidates``, ``optimise``, ``cycle``, ``total``.
    """

    status: str
    reason: str
    query: PatrolQuery
    segments: tuple = ()
    edges: tuple = ()
    intervals: np.ndarray = field(default_factory=lambda: readonly(np.zeros((0, 2))))
    nominal: np.ndarray = field(default_factory=lambda: readonly(np.zeros(0)))
    value: float | None = None
    width: float | None = None
    cycle: CycleData | None = None
    curve: np.ndarray = field(default_factory=lambda: readonly(np.zeros((0, 2))))
    candidates: int = 0
    cap: int = 0
    truncated: bool = False
    candidates_tried: int = 0
    solves: int = 0
    verified: bool = False
    timings: Mapping[str, float] = field(default_factory=timings)
    partition: Partition | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    def _has_strategy(self) -> bool:
        return self.cycle is not None

    @property
    def objective(self) -> str:
        return self.query.objective

    @property
    def required_accuracy(self) -> float | None:
        return 0.5 * self.width if self.found and self.width is not None else None

    @property
    def warnings(self) -> tuple[str, ...]:
        """Why a found cycle is degenerate: accuracy below the floor, a stage grazing its
        wall, or a limit cycle collapsed onto a vertex (every contact at a segment end)."""
        if not self.found:
            return ()
        tol = self.partition.env.tolerances
        out = list(accuracy_warnings(self.required_accuracy, tol.accuracy_floor,
                                     [tuple(iv) for iv in self.intervals]))
        ln = self.partition.seg_length[list(self.segments)]
        pos = np.asarray(self.cycle.positions)
        near = np.minimum(pos, ln - pos) <= tol.feature
        if near.all():
            out.append("the limit cycle collapses onto the corners of its segments (every "
                       "contact within the feature size of a vertex): degenerate")
        return tuple(out)

    def to_plan(self, *, certify: bool = True) -> Plan:
        """The patrol as a plan record (kind "patrol": stages from the cycle's first segment
        back to it, the ``cycle`` and ``request`` objects in ``extra``).

        ``certified`` is the verdict of :func:`synth.certify.certify_plan` on the record
        (False when ``certify`` is False or there is no cycle): the planner does not vouch
        for itself.

        Examples
        --------
        >>> from synth.model_files import load_environment
        >>> from synth.graph import bounce_graph
        >>> G = bounce_graph(load_environment("square"))
        >>> p = plan_patrol(G, PatrolQuery(edges=(0, 1, 2, 3))).to_plan()
        >>> p.kind, p.stages[-1].target == p.stages[0].source, p.certified
        ('patrol', True, True)
        """
        part = self.partition
        q = self.query
        extra: dict = {
            "request": {"edges" if not q.by_segment else "segments": list(q.sequence),
                        "min_bounces": q.min_bounces, "max_bounces": q.max_bounces},
            "objective": {"name": q.objective, "value": self.value, "rho": q.rho},
            "verified": bool(self.verified),
            "warnings": list(self.warnings),
            "candidates": {"count": self.candidates, "cap": self.cap,
                           "truncated": self.truncated, "tried": self.candidates_tried},
        }
        if q.objective == "tradeoff":
            extra["tradeoff"] = [[float(r), _num(w)] for r, w in self.curve]
        start, stages = None, ()
        if self.found:
            segs = self.segments
            start = PlanSet((segs[0],), int(part.seg_edge[segs[0]]), _ends(part, segs[0]),
                            (0.0, float(part.seg_length[segs[0]])))
            stages = tuple(
                Stage((int(a),), (int(b),), _ends(part, a), _ends(part, b),
                      (float(self.intervals[k][0]), float(self.intervals[k][1])),
                      float(self.nominal[k]))
                for k, (a, b) in enumerate(zip(segs, segs[1:] + segs[:1], strict=True)))
            extra["cycle"] = self.cycle.to_dict()
        plan = Plan(environment=part.env, start=start, goal=start, stages=stages,
                    constant=bool(q.constant), objective=q.objective, value=self.value,
                    status=self.status, reason=self.reason, max_bounces=q.max_bounces or 0,
                    candidates=self.candidates, timings=self.timings, kind="patrol",
                    extra=extra)
        if certify and stages:
            plan = replace(plan, certified=not certify_plan(plan))
        return plan

    def to_plan_dict(self, *, certify: bool = True) -> dict:
        """The plan-file object of DESIGN §1: ``self.to_plan(certify=certify).to_dict()``."""
        return self.to_plan(certify=certify).to_dict()


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _ends(part: Partition, s: int) -> tuple:
    return tuple(map(float, part.seg_start[s])), tuple(map(float, part.seg_end[s]))


# --------------------------------------------------------------------------- planner
def _verify(part: Partition, cycle, intervals) -> bool:
    src = np.array(cycle)
    dst = np.roll(src, -1)
    iv = np.asarray(intervals)
    ok = beam_is_safe(part.env, part.piece(src), part.piece(dst), iv[:, 0], iv[:, 1])
    return bool(np.all(ok))


def _solve_candidate(st: Stages, query: PatrolQuery, bank: ModelBank, rho: float):
    if query.objective == "contraction":
        sol = min_contraction(st, width=query.width, constant=query.constant,
                              margin=query.margin, bank=bank)
        if sol.found and not sol.worst_contraction < 1.0:
            return CycleSolution(Status.INFEASIBLE, sol.objective, sol.intervals[:0],
                                 sol.nominal[:0], math.nan, math.nan, math.nan, sol.solves,
                                 sol.solve_time,
                                 f"least contraction per lap is {sol.worst_contraction:.6g} "
                                 ">= 1: no stable cycle")
        return sol
    return max_width(st, rho=rho, constant=query.constant, margin=query.margin, bank=bank)


def _score(sol: CycleSolution, objective: str) -> float:
    """Larger is better."""
    if objective == "contraction":
        return -math.log(sol.worst_contraction) if sol.worst_contraction > 0 else math.inf
    return sol.width


def _upper_bound(st: Stages, query: PatrolQuery) -> float:
    lo = np.maximum(st.lo, query.margin)
    hi = np.minimum(st.hi, math.pi - query.margin)
    if query.constant:
        return float(hi.min() - lo.max())
    return float((hi - lo).min())


def _best(G, cands, query, bank, rho, stages_of):
    """Best candidate for one budget: (index, solution, tried, solves, reasons)."""
    best_i, best, tried, solves, reasons = None, None, 0, 0, []
    for i, cyc in enumerate(cands.cycles):
        st = stages_of(i)
        if query.objective != "contraction" and best is not None:
            # Width cannot exceed the narrowest safe interval: skip hopeless candidates.
            if _upper_bound(st, query) <= best.width:
                continue
        sol = _solve_candidate(st, query, bank, rho)
        tried += 1
        solves += sol.solves
        if not sol.found:
            reasons.append(sol.reason)
            continue
        if not _verify(G.graph["partition"], cyc, sol.intervals):
            reasons.append(f"cycle {cyc}: intervals failed the geometric re-check")
            log.warning("patrol: candidate %s failed beam_is_safe; dropped", cyc)
            continue
        if best is None or _score(sol, query.objective) > _score(best, query.objective) + 1e-12:
            best_i, best = i, sol
    return best_i, best, tried, solves, reasons


def plan_patrol(G: nx.DiGraph, query: PatrolQuery | None = None, **options) -> PatrolResult:
    """Answer a patrol request on a bounce graph (paper Def. 15).

    Parameters
    ----------
    G : networkx.DiGraph
        From :func:`synth.graph.bounce_graph` (built once, reused, never copied).
    query : PatrolQuery, optional
        The request; or give its fields as keyword ``options``.

    Returns
    -------
    PatrolResult
        Status "infeasible" with a reason when no candidate cycle exists or none can be made
        safe and contracting; the reported intervals were re-checked geometrically.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> G = bounce_graph(load_environment("pentagon"))
    >>> r = plan_patrol(G, edges=(0, 1, 2, 3, 4), objective="contraction", width=0.1)
    >>> r.status, r.cycle.worst_contraction < 1
    ('optimal', True)
    """
    if query is None:
        query = PatrolQuery(**options)
    elif options:
        raise InvalidQueryError("plan_patrol: give a PatrolQuery or keyword options, not both")
    t0 = time.perf_counter()
    part: Partition = G.graph["partition"]
    cands = candidate_cycles(G, query)
    t1 = time.perf_counter()
    base = dict(query=query, candidates=cands.count, cap=cands.cap, truncated=cands.truncated,
                partition=part)
    if not cands.cycles:
        return PatrolResult(Status.INFEASIBLE, cands.reason, timings=_times(t0, t1, t1, t1),
                            **base)
    bank = ModelBank()
    cache: dict[int, Stages] = {}

    def stages_of(i):
        if i not in cache:
            cache[i] = cycle_stages(G, cands.cycles[i])
        return cache[i]

    curve = np.zeros((0, 2))
    tried = solves = 0
    reasons: list[str] = []
    if query.objective == "tradeoff":
        rows = []
        for r in query.rhos:
            _, sol, tr, sv, _ = _best(G, cands, query, bank, r, stages_of)
            tried, solves = tried + tr, solves + sv
            rows.append((r, sol.width if sol is not None else math.nan))
        curve = np.array(rows)
    best_i, best, tr, sv, reasons = _best(G, cands, query, bank, query.rho, stages_of)
    tried, solves = tried + tr, solves + sv
    t2 = time.perf_counter()
    if best is None:
        reason = _summarise(reasons, cands)
        return PatrolResult(Status.INFEASIBLE, reason, curve=readonly(curve),
                            candidates_tried=tried, solves=solves,
                            timings=_times(t0, t1, t2, t2), **base)
    cyc = cands.cycles[best_i]
    data = cycle_data(part, cyc, best.nominal, best.intervals, epsilon=query.epsilon)
    t3 = time.perf_counter()
    value = best.worst_contraction if query.objective == "contraction" else best.width
    status, reason = best.status, best.reason
    if cands.truncated and status == Status.OPTIMAL:
        status = Status.LIMIT
        reason = (f"best of the first {cands.cap} candidate cycles (the enumeration was "
                  "truncated at its cap): not proven best over all cycles")
    return PatrolResult(
        status, reason, segments=cyc,
        edges=tuple(int(part.seg_edge[s]) for s in cyc), intervals=best.intervals,
        nominal=best.nominal, value=float(value), width=float(best.width), cycle=data,
        curve=readonly(curve), candidates_tried=tried, solves=solves, verified=True,
        timings=_times(t0, t1, t2, t3), **base)


def _summarise(reasons: list[str], cands: CandidateSet) -> str:
    if not reasons:
        return "no candidate cycle could be solved"
    uniq = list(dict.fromkeys(reasons))
    head = f"none of the {cands.count} candidate cycles works: "
    more = len(reasons) - 1
    return head + uniq[0] + (f" ({more} more candidates fail too)" if more else "")


def _times(t0, t1, t2, t3) -> Mapping[str, float]:
    return timings(candidates=t1 - t0, optimise=t2 - t1, cycle=t3 - t2, total=t3 - t0)


def convex_patrol(G: nx.DiGraph, *, theta: float | None = None, objective: str = "width",
                  rho: float = 0.9, epsilon: float | None = None,
                  margin: float = DEFAULT_MARGIN) -> PatrolResult:
    """The constant fixed-angle patrol of every edge of a convex polygon, counter-clockwise.

    With ``theta`` the robot uses that one angle at every bounce (checked against the safe
    intervals); otherwise one interval for every stage is optimised (``objective`` "width"
    within the budget ``rho``, or "contraction").

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> G = bounce_graph(load_environment("square"))
    >>> r = convex_patrol(G, theta=math.atan(0.5))
    >>> round(float(r.cycle.positions[0]), 6), round(r.cycle.contraction, 6)
    (33.333333, 0.0625)
    """
    part: Partition = G.graph["partition"]
    env = part.env
    convex_ring(env)
    edges = tuple(range(env.n_edges))
    if theta is None:
        return plan_patrol(G, PatrolQuery(edges=edges, objective=objective, rho=rho,
                                          constant=True, epsilon=epsilon, margin=margin))
    t0 = time.perf_counter()
    query = PatrolQuery(edges=edges, objective="contraction", constant=True, epsilon=epsilon,
                        margin=margin)
    cands = candidate_cycles(G, query)
    base = dict(query=query, candidates=cands.count, cap=cands.cap, truncated=cands.truncated,
                partition=part)
    if not cands.cycles:
        return PatrolResult(Status.INFEASIBLE, cands.reason, **base)
    cyc = cands.cycles[0]
    st = cycle_stages(G, cyc)
    if not np.all((st.lo <= theta) & (theta <= st.hi)):
        k = int(np.argmax(~((st.lo <= theta) & (theta <= st.hi))))
        return PatrolResult(Status.INFEASIBLE, f"theta {theta:.6g} is not safe for stage {k} "
                            f"(safe [{st.lo[k]:.6g}, {st.hi[k]:.6g}])", **base)
    th = np.full(len(cyc), float(theta))
    m, _ = hit_affine(part, np.array(cyc), np.roll(np.array(cyc), -1), th)
    C = float(np.prod(np.abs(m)))
    if not C < 1.0:
        return PatrolResult(Status.INFEASIBLE,
                            f"theta {theta:.6g} does not contract: C = {C:.6g}",
                            **base)
    data = cycle_data(part, cyc, th, epsilon=epsilon)
    t1 = time.perf_counter()
    return PatrolResult(Status.OPTIMAL, "", segments=cyc,
                        edges=tuple(int(part.seg_edge[s]) for s in cyc),
                        intervals=readonly(np.column_stack([th, th])), nominal=readonly(th),
                        value=C, width=0.0, cycle=data,
                        verified=_verify(part, cyc, np.column_stack([th, th])),
                        timings=_times(t0, t0, t0, t1), **base)
