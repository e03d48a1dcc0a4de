"""Entering a patrol: a funnel from a start set into the cycle's first invariant set.

A patrol (:mod:`synth.patrol`) keeps a robot on its cycle once it is in the cycle's first
invariant set ``I_0``. :func:`enter_patrol` answers "and from here?": a funnel plan
(:func:`synth.funnel.plan_funnel`, any number of stages up to ``max_bounces``) from the start
set into ``I_0``, followed by the cycle, as one patrol plan file. Its ``entry`` object counts
the entry stages; :func:`synth.certify.certify_plan` checks the entry stages, that they land in
``I_0`` (the plan's goal) and that the cycle is invariant on it, and
:func:`synth.certify.simulate_plan` flies the entry and then the cycle for any number of laps.

A start set inside ``I_0`` needs no entry stage: the patrol's own plan is returned, with the
start set recorded in ``entry``.

Examples
--------
>>> from synth.model_files import load_environment
>>> from synth.graph import bounce_graph
>>> from synth.patrol import plan_patrol
>>> G = bounce_graph(load_environment("square"))
>>> res = plan_patrol(G, edges=(0, 1, 2, 3))
>>> p = enter_patrol(G, res, "e2")
>>> p.kind, p.extra["entry"]["stages"] >= 1, p.certified
('patrol', True, True)
"""

from __future__ import annotations

import time
from dataclasses import replace

import networkx as nx

from synth.certify import certify_plan
from synth.errors import InvalidQueryError
from synth.funnel import plan_funnel
from synth.partitioning import Partition
from synth.patrol import PatrolResult, _cycle_stages, _edge_points
from synth.plan import Plan, Stage
from synth.sets import resolve_set, segment_set, widened
from synth.status import Status, timings

__all__ = ["enter_patrol"]


def enter_patrol(G: nx.DiGraph, result: PatrolResult, start, *, max_bounces: int = 6,
                 max_candidates: int = 40) -> Plan:
    """One plan: a funnel from ``start`` into the patrol's first invariant set, then the cycle.

    Parameters
    ----------
    G : networkx.DiGraph
        The bounce graph the patrol was planned on.
    result : PatrolResult
        A found patrol (whole-segment or invariant).
    start : int, (segment, lo, hi), "eK", str or BoundarySet
        The start set (anything :func:`synth.sets.resolve_set` accepts).
    max_bounces : int
        Most entry stages.
    max_candidates : int
        Candidate entry paths given an NLP solve (:func:`synth.funnel.plan_funnel`).

    Returns
    -------
    Plan
        Kind ``patrol`` with ``extra["entry"] = {"stages": E, "start": ...}``: stages 0..E-1
        enter, the rest are the cycle; ``goal`` is the cycle's first invariant set.
        Status ``infeasible`` (no stages) with a reason when no certified entry is found;
        ``certified`` is the verdict of :func:`synth.certify.certify_plan`.

    Raises
    ------
    InvalidQueryError
        ``result`` holds no patrol, or the start set is not on the boundary.
    """
    if not result.found:
        raise InvalidQueryError("enter_patrol: the patrol has no cycle to enter")
    t0 = time.perf_counter()
    part: Partition = G.graph["partition"]
    env = part.env
    S = resolve_set(part, start, "start")
    base = result.to_plan(certify=False)
    segs = result.segments
    s0 = segs[0]
    first = result.sets[0]
    entry = {"start": S.record.to_dict()}
    e0 = int(part.seg_edge[s0])
    off = float(part.seg_offset[s0])
    p = S.piece
    slack = env.tolerances.file
    if p.edge == e0 and p.lo >= off + first[0] - slack and p.hi <= off + first[1] + slack:
        # Already inside the invariant set: the patrol itself, from its whole first set.
        plan = replace(base, extra={**base.extra, "entry": {**entry, "stages": 0}})
        return replace(plan, certified=not certify_plan(plan))
    goal = (int(s0), float(first[0]), float(first[1]))
    fun = plan_funnel(G, start, goal, max_bounces=max_bounces,
                      max_candidates=max_candidates)
    times = timings(patrol=float(result.timings.get("total", 0.0)),
                    entry=float(fun.timings.get("total", 0.0)),
                    total=float(result.timings.get("total", 0.0)) + time.perf_counter() - t0)
    # The goal as the plan records it: the first set widened by the clearance (the entry
    # lands D inside it, as the funnel to ``goal`` does), which the lap lands D inside too.
    ring = widened(part, s0, first)
    goal_set = segment_set(part, s0, ring)
    if not fun.found or not fun.certified:
        return replace(base, start=S.record, goal=goal_set, stages=(), value=None,
                       status=Status.INFEASIBLE, certified=False, timings=times,
                       reason=f"no certified entry from {S.record.to_dict()['interval']} on "
                              f"segment {S.segments[0]} into the patrol's first invariant "
                              f"set: {fun.reason}",
                       extra={**base.extra, "entry": {**entry, "stages": 0}})
    enter = list(fun.stages)
    # The entry's last stage ends on the invariant set's own line piece, widened by the
    # clearance (not the goal's segment with an interval): inside the combined plan it is
    # not the last stage.
    last = enter[-1]
    enter[-1] = Stage(last.source, last.target, last.source_endpoints,
                      _edge_points(part, s0, *ring), last.actions, last.nominal)
    sets = result.sets if result.invariant else None
    cyc = list(_cycle_stages(part, segs, result.intervals, result.nominal, sets))
    c0 = cyc[0]
    cyc[0] = Stage(c0.source, c0.target, _edge_points(part, s0, *ring), c0.target_endpoints,
                   c0.actions, c0.nominal)
    status = Status.FEASIBLE
    reason = ("entry: " + fun.reason + "; cycle: " + (result.reason or str(result.status)))
    # The entry's intervals differ from the cycle's: the combined plan is not constant (a
    # constant cycle's stages are still each certified for every action of its interval).
    plan = replace(base, start=S.record, goal=goal_set, stages=tuple(enter + cyc),
                   status=status, reason=reason, timings=times, constant=False,
                   extra={**base.extra, "entry": {**entry, "stages": len(enter),
                                                  "value": fun.value}})
    fails = certify_plan(plan)
    if fails:
        return replace(plan, status=Status.SOLVER_ERROR, certified=False,
                       reason="certificate failed: " + "; ".join(fails))
    return replace(plan, certified=True)
