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
4. **Invariant sets** (:mod:`synth.invariant`), when no cycle is safe from whole segments:
   candidate cycles over every visible arc, each answered with position sets that the lap
   maps into themselves and that every stage is safe from (certified for those sets).

A cycle whose contacts collapse onto vertices, whose invariant sets shrink onto a vertex, or
whose accuracy is below ``Tolerances.accuracy_floor`` is *degenerate*: the planner prefers a
non-degenerate candidate when one exists and names the degeneracy in ``reason`` and
``warnings`` otherwise.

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
from synth.clearance import inset
from synth.cycles import CycleData, convex_ring, cycle_data
from synth.environment import Piece
from synth.errors import InvalidQueryError
from synth.geometry import readonly
from synth.invariant import InvariantCycle, invariant_cycle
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
from synth.plan import Plan, Stage
from synth.sets import cycle_ends, widened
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
        Every stage re-checked by :func:`synth.transition.beam_is_safe` over its interval
        (from its whole segment, or from its invariant set).
    sets : (L, 2) float
        Invariant position set of each stage's source, arc lengths along its segment: the
        whole segments for a whole-segment cycle, smaller sets for an invariant patrol
        (empty when none is found).
    invariant : bool
        The cycle is safe only from its invariant sets (found by :mod:`synth.invariant`).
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
    sets: np.ndarray = field(default_factory=lambda: readonly(np.zeros((0, 2))))
    invariant: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))
        if self.cycle is not None and len(self.sets) == 0 and self.partition is not None:
            # A whole-segment cycle: its sets are the whole segments.
            ln = self.partition.seg_length[np.array(self.segments, dtype=np.int64)]
            object.__setattr__(self, "sets", readonly(np.column_stack([np.zeros(len(ln)),
                                                                       ln])))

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
        wall, a limit cycle collapsed onto a vertex (every contact at a segment end), or
        invariant sets shrunk onto a vertex."""
        if not self.found:
            return ()
        return _degeneracy(self.partition, self.segments, self.intervals, self.cycle,
                           self.sets if self.invariant else None)

    @property
    def degenerate(self) -> bool:
        """A found cycle with a warning (see :attr:`warnings`)."""
        return bool(self.warnings)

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
            stages = _cycle_stages(part, self.segments, self.intervals, self.nominal,
                                   self.sets if self.invariant else None)
            start, goal = cycle_ends(part, self.segments[0],
                                      self.sets[0] if self.invariant else None)
            extra["cycle"] = self.cycle.to_dict()
            extra["invariant"] = bool(self.invariant)
            extra["invariant_sets"] = _sets_json(part, self.segments, self.sets)
        else:
            goal = None
        plan = Plan(environment=part.env, start=start, goal=goal, stages=stages,
                    constant=bool(q.constant), objective=q.objective, value=self.value,
                    status=self.status, reason=self.reason, max_bounces=q.max_bounces or 0,
                    candidates=self.candidates, timings=self.timings, kind="patrol",
                    min_incidence=float(q.margin), extra=extra)
        if certify and stages:
            plan = replace(plan, certified=not certify_plan(plan))
        return plan

    def _repr_png_(self) -> bytes:
        """A notebook shows the patrol: its cycle and simulated robots, or the environment
        with the reason when there is no cycle (drawn through :meth:`to_plan`)."""
        return self.to_plan()._repr_png_()

    def to_plan_dict(self, *, certify: bool = True) -> dict:
        """The plan-file object of DESIGN §1: ``self.to_plan(certify=certify).to_dict()``."""
        return self.to_plan(certify=certify).to_dict()


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _ends(part: Partition, s: int) -> tuple:
    return tuple(map(float, part.seg_start[s])), tuple(map(float, part.seg_end[s]))


def _edge_points(part: Partition, s: int, lo: float, hi: float) -> tuple:
    """Endpoints of arc lengths [lo, hi] of segment s (the line a tracked set lies on)."""
    a, b = part.seg_start[s], part.seg_end[s]
    t = (b - a) / part.seg_length[s]
    p, q = a + t * lo, a + t * hi
    return (float(p[0]), float(p[1])), (float(q[0]), float(q[1]))


def _cycle_stages(part: Partition, segs, intervals, nominal, sets) -> tuple[Stage, ...]:
    """The lap's stages. With invariant ``sets`` every stage but the first starts from its
    set's line piece and every stage but the last ends on the next one's (DESIGN §1 funnel
    reading: the first source and last target are the start set on its segment); at a
    clearance the pieces are the sets widened by it (:func:`synth.sets.widened`)."""
    L = len(segs)
    out = []
    for k, (a, b) in enumerate(zip(segs, segs[1:] + segs[:1], strict=True)):
        if sets is None:
            fe, te = _ends(part, a), _ends(part, b)
        else:
            fe = _ends(part, a) if k == 0 else _edge_points(part, a, *widened(part, a, sets[k]))
            te = (_ends(part, b) if k == L - 1
                  else _edge_points(part, b, *widened(part, b, sets[k + 1])))
        out.append(Stage((int(a),), (int(b),), fe, te,
                         (float(intervals[k][0]), float(intervals[k][1])), float(nominal[k])))
    return tuple(out)


def _sets_json(part: Partition, segs, sets) -> list:
    return [{"segment": int(s), "edge": int(part.seg_edge[s]),
             "interval": [float(iv[0]), float(iv[1])],
             "edge_interval": [float(part.seg_offset[s] + iv[0]),
                               float(part.seg_offset[s] + iv[1])]}
            for s, iv in zip(segs, sets, strict=True)]


def _degeneracy(part: Partition, segs, intervals, cycle, sets) -> tuple[str, ...]:
    """The warnings of a found cycle (see :attr:`PatrolResult.warnings`)."""
    tol = part.env.tolerances
    iv = np.asarray(intervals, dtype=float)
    acc = 0.5 * float((iv[:, 1] - iv[:, 0]).min())
    out = list(accuracy_warnings(acc, tol.accuracy_floor, [tuple(v) for v in iv]))
    ln = part.seg_length[list(segs)]
    pos = np.asarray(cycle.positions)
    near = np.minimum(pos, ln - pos) <= tol.feature
    if near.all():
        out.append("the limit cycle collapses onto the corners of its segments (every "
                   "contact within the feature size of a vertex): degenerate")
    if sets is not None:
        st = np.asarray(sets, dtype=float)
        tiny = (st[:, 1] - st[:, 0] <= tol.feature) & (
            (st[:, 1] <= tol.feature) | (st[:, 0] >= ln - tol.feature))
        if tiny.any():
            k = int(np.argmax(tiny))
            out.append(f"the invariant set of stage {k + 1} shrinks onto a vertex of segment "
                       f"{int(segs[k])}: degenerate")
    return tuple(out)


# --------------------------------------------------------------------------- planner
def _verify(part: Partition, cycle, intervals) -> bool:
    """Every stage of a whole-segment cycle safe, each from its segment, less the clearance
    D at both ends where there is one (where the stage before it lands, and the graph's
    arcs leave from: a whole segment at a corner would hold the corner's rule)."""
    src = np.array(cycle)
    dst = np.roll(src, -1)
    iv = np.asarray(intervals)
    s = part.piece(src)
    ok = beam_is_safe(part.env, Piece(s.edge, *inset(s.lo, s.hi, part.env.clearance)),
                      part.piece(dst), iv[:, 0], iv[:, 1])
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


def _ticker(progress, stage: str, total: int):
    """``tick(done)``: calls ``progress(stage, done, total, rate)``, or does nothing."""
    if progress is None or total == 0:
        return lambda done: None
    t0 = time.perf_counter()
    return lambda done: progress(stage, done, total,
                                 done / max(time.perf_counter() - t0, 1e-9))


def _best(G, cands, query, bank, rho, stages_of, progress=None):
    """Best candidate for one budget: (index, solution, tried, solves, reasons).

    A non-degenerate candidate beats every degenerate one (:func:`_degeneracy`); among
    equals the objective decides."""
    part = G.graph["partition"]
    best_i, best, best_key, tried, solves, reasons = None, None, None, 0, 0, []
    tick = _ticker(progress, "candidate cycles", len(cands.cycles))
    for i, cyc in enumerate(cands.cycles):
        tick(i + 1)
        st = stages_of(i)
        if query.objective != "contraction" and best is not None and best_key[0]:
            # Width cannot exceed the narrowest safe interval: skip hopeless candidates.
            if _upper_bound(st, query) <= best.width:
                continue
        sol = _solve_candidate(st, query, bank, rho)
        tried += 1
        solves += sol.solves
        if not sol.found:
            reasons.append(sol.reason)
            continue
        if not _verify(part, cyc, sol.intervals):
            reasons.append(f"cycle {cyc}: intervals failed the geometric re-check")
            log.warning("patrol: candidate %s failed beam_is_safe; dropped", cyc)
            continue
        data = cycle_data(part, cyc, sol.nominal, sol.intervals, epsilon=query.epsilon)
        key = (not _degeneracy(part, cyc, sol.intervals, data, None),
               _score(sol, query.objective))
        if best is None or key[0] > best_key[0] or (
                key[0] == best_key[0] and key[1] > best_key[1] + 1e-12):
            best_i, best, best_key = i, sol, key
    return best_i, best, tried, solves, reasons


def _invariant_best(G, query, bank, progress=None):
    """Best invariant patrol over the candidate cycles of every visible arc:
    (InvariantCycle or None, CandidateSet, reasons)."""
    part = G.graph["partition"]
    cands = candidate_cycles(G, query, safe_only=False)
    best, best_key, reasons, solves = None, None, [], 0
    tick = _ticker(progress, "invariant cycles", len(cands.cycles))
    for n_done, cyc in enumerate(cands.cycles, 1):
        tick(n_done)
        inv = invariant_cycle(G, cyc, rho=query.rho, objective=(
            "contraction" if query.objective == "contraction" else "width"),
            width=query.width, constant=query.constant, margin=query.margin,
            epsilon=query.epsilon, bank=bank)
        solves += inv.solves
        if not inv.found:
            reasons.append(inv.reason)
            continue
        if query.objective == "contraction" and not inv.worst_contraction < 1.0:
            reasons.append(f"cycle {cyc}: does not contract")
            continue
        clean = not _degeneracy(part, cyc, inv.intervals, inv.cycle, inv.sets)
        score = (-math.log(max(inv.worst_contraction, 1e-300))
                 if query.objective == "contraction" else inv.width)
        key = (clean, score)
        if best is None or key > best_key:
            best, best_key = inv, key
    if best is not None:
        best = replace(best, solves=solves)
    return best, cands, reasons


def plan_patrol(G: nx.DiGraph, query: PatrolQuery | None = None, *, progress=None,
                **options) -> PatrolResult:
    """Answer a patrol request on a bounce graph (paper Def. 15).

    Parameters
    ----------
    G : networkx.DiGraph
        From :func:`synth.graph.bounce_graph` (built once, reused, never copied).
    query : PatrolQuery, optional
        The request; or give its fields as keyword ``options``.
    progress : callable, optional
        ``progress(stage, done, total, rate)`` over the candidate cycles (stages ``"candidate
        cycles"`` and ``"invariant cycles"``), for a progress bar.

    Returns
    -------
    PatrolResult
        Status "infeasible" with a reason when no candidate cycle exists or none can be made
        safe and contracting; the reported intervals were re-checked geometrically. When no
        whole-segment cycle exists (or only degenerate ones), the candidates of every
        visible arc are tried for invariant sets (:mod:`synth.invariant`; not for the
        "tradeoff" objective): such an answer has ``invariant`` True and status "feasible"
        (the best found, not proven optimal).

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
    bank = ModelBank()
    if not cands.cycles:
        inv, icands, ireasons = (_invariant_best(G, query, bank, progress)
                                 if query.objective != "tradeoff" else (None, None, []))
        if inv is not None:
            return _invariant_result(part, query, inv, icands, cands, 0, inv.solves, t0, t1)
        reason = cands.reason
        if icands is not None:
            reason += "; invariant sets: " + (_summarise(ireasons, icands) if icands.cycles
                                             else icands.reason)
        return PatrolResult(Status.INFEASIBLE, reason, timings=_times(t0, t1, t1, t1),
                            **base)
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
    best_i, best, tr, sv, reasons = _best(G, cands, query, bank, query.rho, stages_of, progress)
    tried, solves = tried + tr, solves + sv
    data = None
    if best is not None:
        cyc = cands.cycles[best_i]
        data = cycle_data(part, cyc, best.nominal, best.intervals, epsilon=query.epsilon)
    clean = best is not None and not _degeneracy(part, cyc, best.intervals, data, None)
    if not clean and query.objective != "tradeoff":
        # No whole-segment cycle, or only degenerate ones: cycles that are safe from a set of
        # positions the lap keeps (synth.invariant), over every visible arc.
        inv, icands, ireasons = _invariant_best(G, query, bank, progress)
        if inv is not None and (best is None or not _degeneracy(
                part, inv.segments, inv.intervals, inv.cycle, inv.sets)):
            return _invariant_result(part, query, inv, icands, cands, tried,
                                     solves + inv.solves, t0, t1)
        if best is None:
            reason = _summarise(reasons, cands)
            reason += "; invariant sets: " + (_summarise(ireasons, icands) if icands.cycles
                                             else icands.reason)
            t2 = time.perf_counter()
            return PatrolResult(Status.INFEASIBLE, reason, curve=readonly(curve),
                                candidates_tried=tried, solves=solves,
                                timings=_times(t0, t1, t2, t2), **base)
    t2 = time.perf_counter()
    if best is None:
        reason = _summarise(reasons, cands)
        return PatrolResult(Status.INFEASIBLE, reason, curve=readonly(curve),
                            candidates_tried=tried, solves=solves,
                            timings=_times(t0, t1, t2, t2), **base)
    t3 = time.perf_counter()
    value = best.worst_contraction if query.objective == "contraction" else best.width
    status, reason = best.status, best.reason
    if cands.truncated and status == Status.OPTIMAL:
        status = Status.LIMIT
        reason = (f"best of the first {cands.cap} candidate cycles (the enumeration was "
                  "truncated at its cap): not proven best over all cycles")
    sets = np.column_stack([np.zeros(len(cyc)), part.seg_length[np.array(cyc)]])
    warn = _degeneracy(part, cyc, best.intervals, data, None)
    if warn:
        reason = ("degenerate (no non-degenerate cycle found): " + warn[0]
                  + (f"; {reason}" if reason else ""))
    return _certified(PatrolResult(
        status, reason, segments=cyc,
        edges=tuple(int(part.seg_edge[s]) for s in cyc), intervals=best.intervals,
        nominal=best.nominal, value=float(value), width=float(best.width), cycle=data,
        curve=readonly(curve), candidates_tried=tried, solves=solves, verified=True,
        timings=_times(t0, t1, t2, t3), sets=readonly(sets), **base))


def _certified(result: PatrolResult) -> PatrolResult:
    """The planner does not vouch for itself: a found patrol whose plan record fails
    :func:`synth.certify.certify_plan` is a solver error (its reason says why), as a
    navigation plan's or a funnel's is."""
    fails = certify_plan(result.to_plan(certify=False)) if result.found else []
    if not fails:
        return result
    return replace(result, status=Status.SOLVER_ERROR,
                   reason="certificate failed: " + "; ".join(fails))


def _invariant_result(part, query, inv: InvariantCycle, icands, cands, tried, solves, t0, t1):
    t2 = time.perf_counter()
    value = inv.worst_contraction if query.objective == "contraction" else inv.width
    reason = ("invariant patrol: every stage is certified safe from its invariant set, not "
              "from its whole segment; the best of the candidate cycles by convex programs "
              "over set-dependent bounds (not proven optimal)")
    warn = _degeneracy(part, inv.segments, inv.intervals, inv.cycle, inv.sets)
    if warn:
        reason = "degenerate (no non-degenerate cycle found): " + warn[0] + "; " + reason
    # The re-check: the recorded sets carried round the lap land back inside the first one.
    sets = inv.sets
    verified = _verify_sets(part, inv.segments, inv.intervals, sets)
    return _certified(PatrolResult(
        Status.FEASIBLE, reason, query=query, segments=inv.segments,
        edges=tuple(int(part.seg_edge[s]) for s in inv.segments), intervals=inv.intervals,
        nominal=inv.nominal, value=float(value), width=float(inv.width), cycle=inv.cycle,
        candidates=icands.count, cap=icands.cap, truncated=icands.truncated,
        candidates_tried=tried + icands.count, solves=solves, verified=verified,
        timings=_times(t0, t1, t2, t2), partition=part, sets=sets, invariant=True))


def _verify_sets(part: Partition, cycle, intervals, sets) -> bool:
    """Every stage safe from its set into the next set (the last into the first)."""
    src = np.array(cycle)
    dst = np.roll(src, -1)
    st = np.asarray(sets, dtype=float)
    off = part.seg_offset
    iv = np.asarray(intervals)
    ok = beam_is_safe(part.env, Piece(part.seg_edge[src], off[src] + st[:, 0],
                                      off[src] + st[:, 1]),
                      Piece(part.seg_edge[dst], off[dst] + np.roll(st[:, 0], -1),
                            off[dst] + np.roll(st[:, 1], -1)), iv[:, 0], iv[:, 1])
    return bool(np.all(ok))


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
