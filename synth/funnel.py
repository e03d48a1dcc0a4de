"""Funnel plans: contraction-aware strategies over tracked position sets (DESIGN §4).

A funnel stage starts from the tracked set X_k (:mod:`synth.reach`), not from a whole segment,
so small sets pass where whole segments cannot (the paper's Fig. 14: a wide start set
funnelled through a narrow doorway). :func:`plan_funnel` works over candidate segment paths
from S to G (:func:`candidate_paths`: graph paths, shortest first, whose first stage is safe
from the start set). For each it prepares the stage geometry (:func:`_stage_geom`: frames and
blockers), a warm start (:func:`_warm_start`) and the blocker sides, then solves the smooth
nonconvex NLP of :mod:`synth.nlp` (:class:`synth.nlp.FunnelModel`, CasADi ``Opti`` + IPOPT,
compiled once per path length): maximise the narrowest θ-width (``objective="widest"``) or
minimise the final position interval (``objective="localize"``). A hole in a stage's way is
passed on the warm start's side and, in further solves, wholly on the other
(:data:`MAX_FLIPS`); the best solution is re-checked by set propagation
(:func:`synth.reach.propagate_path`, intervals rounded inward) and returned as a
:class:`synth.plan.Plan` with objective ``funnel`` (or ``funnel-localize``).
:func:`solve_path` runs one candidate's solve and returns the raw :class:`FunnelSolution`.

Plan records: a funnel stage starts from the tracked set, not from a whole segment, so its
``from_endpoints`` / ``to_endpoints`` are the endpoints of the tracked sets X_k, X_{k+1} (the
first stage's source and last stage's target are the start and goal sets, as usual). Read that
way :func:`synth.certify.certify_plan` checks exactly the funnel's claims.
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from dataclasses import dataclass, replace

import networkx as nx
import numpy as np

from synth.certify import certify_plan
from synth.environment import Environment, Piece
from synth.errors import InvalidQueryError
from synth.graph import INTERVAL
from synth.navigate import check_options
from synth.nlp import FUNNEL_OBJECTIVES, _model
from synth.partitioning import Partition
from synth.plan import Plan, Stage
from synth.reach import PathSets, _first_stage_intervals, propagate_path
from synth.safety import (
    blocker_sides,
    blockers,
    propagate_sets,
    safe_intervals,
)
from synth.sets import ResolvedSet, resolve_set
from synth.status import Status, timings
from synth.tolerance import MIN_INCIDENCE
from synth.transition import segment_frames

__all__ = [
    "FUNNEL_OBJECTIVES",
    "candidate_paths",
    "FunnelSolution",
    "solve_path",
    "plan_funnel",
]

log = logging.getLogger(__name__)

#: Homotopy classes tried per candidate path beyond the default (one hole moved at a time).
MAX_FLIPS = 4
#: Default narrowest interval of the ``localize`` objective (radians): without one, zero-width
#: actions would localise perfectly and be useless to a real robot.
LOCALIZE_MIN_WIDTH = 0.01


# --------------------------------------------------------------------------- stage pieces


def candidate_paths(G: nx.DiGraph, start, goal, *, max_bounces: int = 6,
                    max_candidates: int = 40) -> list[tuple[int, ...]]:
    """Candidate segment paths for funnel plans, shortest first.

    A candidate is a path s_0 -> ... -> s_K of graph arcs (each stage feasible for some
    position sub-interval, Def. 5) with K <= ``max_bounces``, whose first stage is safe from
    the whole start set (the start set is given, so that stage's source cannot shrink).
    Paths from every first target are merged by length (Yen's algorithm per first target).

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> candidate_paths(G, (0, 20.0, 80.0), 2)[:2]
    [(0, 2), (0, 1, 2)]
    """
    part: Partition = G.graph["partition"]
    env = part.env
    S, T = resolve_set(part, start, "start"), resolve_set(part, goal, "goal")
    succ = sorted({int(j) for s in S.segments for j in G.successors(s)})
    first = _first_stage_intervals(env, part, S, np.array(succ, dtype=np.int64)) if succ else {}
    goals = set(T.segments)
    gens = []
    order = sorted(first, key=lambda t: -max(b - a for a, b in first[t]))
    for t in order:
        if t in goals:
            gens.append(iter([[t]]))
            continue
        for g in T.segments:
            gens.append(nx.shortest_simple_paths(G, t, g))

    def keyed(gen, rank):
        # A goal the first target cannot reach is no candidate, not an error: networkx's
        # generator raises NetworkXNoPath on its first step then (no strategy is an answer).
        try:
            for p in gen:
                if len(p) > max_bounces:
                    return
                yield (len(p), rank, tuple(p))
        except nx.NetworkXNoPath:
            return

    out, seen = [], set()
    s0 = S.segments[0]
    merged = heapq.merge(*(keyed(g, r) for r, g in enumerate(gens)))
    for _, _, p in merged:
        if any(v in S.segments for v in p) or any(v in goals for v in p[:-1]):
            continue
        key = p[:-1]  # the last node only names the goal (one piece)
        if key in seen:
            continue
        seen.add(key)
        out.append((s0, *p))
        if len(out) >= max_candidates:
            break
    return out


# --------------------------------------------------------------------------- stage data
@dataclass(frozen=True)
class _StageGeom:
    """One stage in its source edge's frame: hit-map data and blockers (model units)."""

    src_edge: int
    dst_edge: int
    e0: np.ndarray          # target edge start in the source frame
    cpsi: float
    spsi: float
    t_lo: float             # target piece on the target edge
    t_hi: float
    right: np.ndarray       # (r, 2) right blockers (w_x, w_y)
    left: np.ndarray        # (l, 2) left blockers
    free: np.ndarray        # (f, 2) blockers of other rings, side decided later
    free_ring: np.ndarray   # (f,) their ring, -1 on the source's or the target's ring
    open_lo: bool           # the piece's start is off the source line (a hit must clear it)
    open_hi: bool


def _stage_geom(env: Environment, src: tuple, dst: tuple) -> _StageGeom:
    """Blockers of a stage from the source piece ``src`` into the target piece ``dst``.

    The blockers are the vertices inside conv(source piece ∪ target piece) on the near side
    of the target's line (DESIGN §3); same-ring vertices have forced sides (the boundary chain
    from the source's end to the target's start lies right of the beam), the rest are free.
    Vertices of the hull of the whole source piece that leave the hull of a smaller X only add
    implied constraints, so one blocker set serves every sub-interval.
    """
    tol = env.tolerance
    es, x0, x1 = int(src[0]), float(src[1]), float(src[2])
    ej, u0, u1 = int(dst[0]), float(dst[1]), float(dst[2])
    f = segment_frames(env.edge_start[es], env.edge_end[es])
    te = (env.edge_end[ej] - env.edge_start[ej]) / env.edge_length[ej]
    e0 = f.to_local(env.edge_start[ej])
    j0 = f.to_local(env.edge_start[ej] + te * u0)
    j1 = f.to_local(env.edge_start[ej] + te * u1)
    d = j1 - j0
    psi = math.atan2(d[1], d[0])
    W = f.to_local(env.vertices)
    inh = blockers(W, x0, x1, j0[None], j1[None], tol)[0]
    ring = env.edge_ring
    vid = np.arange(len(W))
    right, left, free = (inh & side[0] for side in blocker_sides(env, es, [ej], vid))
    R = [W[right]]
    L = [W[left]]
    # The target piece's ends block too (unless they sit on the source's line: adjacent).
    if j0[1] > tol:
        R.append(j0[None])
    if j1[1] > tol:
        L.append(j1[None])
    # A ring that holds neither the source nor the target lies on one side of the beam as a
    # whole (its boundary would cross the beam otherwise): its side is one choice, a homotopy
    # class. Vertices of the source's or the target's ring may sit on both sides.
    fr = ring[vid][free]
    fr = np.where((fr == ring[es]) | (fr == ring[ej]), -1, fr)
    return _StageGeom(es, ej, e0, math.cos(psi), math.sin(psi), u0, u1,
                      np.concatenate(R), np.concatenate(L), W[free], fr, bool(j0[1] > tol),
                      bool(j1[1] > tol))


# --------------------------------------------------------------------------- one candidate
@dataclass(frozen=True)
class FunnelSolution:
    """Raw outcome of one candidate solve (before the re-check).

    ``actions`` are the NLP's intervals in radians (not rounded), ``sets`` the NLP's X_1..X_K
    (edge coordinates), ``value`` the objective (narrowest width, or final set length).
    ``classes`` lists the other homotopy classes of the path, as ``sides`` entries of
    :func:`solve_path` (stage, ring, right): a hole in a stage's way passed wholly on the
    side the default assignment did not use.
    """

    status: Status
    return_status: str
    actions: tuple[tuple[float, float], ...]
    sets: tuple[tuple[float, float], ...]
    value: float
    seconds: float
    solve_seconds: float = 0.0
    classes: tuple[tuple[int, int], ...] = ()


def _targets_of(part, T: ResolvedSet, path) -> list:
    """Each stage's target piece: the path's segments, then the goal set."""
    return [part.piece(s) for s in path[1:-1]] + [T.piece]


def _stages_of(env, part, S: ResolvedSet, T: ResolvedSet, path) -> list:
    """Stage geometry for a path: sources are whole segments (the start set for stage 0)."""
    sources = [S.piece] + [part.piece(s) for s in path[1:-1]]
    targets = _targets_of(part, T, path)
    return [_stage_geom(env, a, b) for a, b in zip(sources, targets, strict=True)], targets


def _heading_c(x, tgt_local):
    """cot of the heading from (x, 0) to a point in the source frame."""
    return (tgt_local[0] - x) / max(tgt_local[1], 1e-12)


def _warm_start(env, G, part, S: ResolvedSet, path, geoms, targets, min_width):
    """A start point: whole-segment arc intervals where the graph has them, else a greedy
    exact choice (the middle of the safe interval from the propagated set), else a thin beam
    toward the target's middle. Returns (actions, sets, whole) with ``whole`` True when the
    whole-segment plan applies to every stage after the first."""
    actions, sets = [], []
    cur = S.piece
    whole = True
    for k, g in enumerate(geoms):
        tgt = targets[k]
        iv = None
        if k > 0:
            iv = G[path[k]][path[k + 1]][INTERVAL] if k < len(path) - 1 else None
            if k == len(geoms) - 1:
                ivs = _safe_from(env, cur, tgt)
                iv = ivs[0] if ivs else None
        else:
            ivs = _safe_from(env, cur, tgt)
            iv = ivs[0] if ivs else None
        if iv is None or (k > 0 and iv[1] - iv[0] < min_width):
            whole = whole and k == 0
            ivs = _safe_from(env, cur, tgt)
            if ivs:
                lo, hi = ivs[0]
                w = hi - lo
                iv = (lo + w / 3, hi - w / 3)
        if iv is None:
            f = segment_frames(env.edge_start[g.src_edge], env.edge_end[g.src_edge])
            te = (env.edge_end[g.dst_edge] - env.edge_start[g.dst_edge]) / env.edge_length[
                g.dst_edge]
            mid = f.to_local(env.edge_start[g.dst_edge] + te * 0.5 * (tgt[1] + tgt[2]))
            c = _heading_c(0.5 * (cur[1] + cur[2]), mid)
            th = math.atan2(1.0, c)
            iv = (max(th - 1e-3, 1e-3), min(th + 1e-3, math.pi - 1e-3))
        actions.append(iv)
        ok, a, b = propagate_sets(env, Piece(*cur), Piece(*tgt), *iv)
        a0 = float(np.clip(a[0], tgt[1], tgt[2])) if np.isfinite(a[0]) else tgt[1]
        b0 = float(np.clip(b[0], tgt[1], tgt[2])) if np.isfinite(b[0]) else tgt[2]
        if a0 > b0:
            a0 = b0 = 0.5 * (a0 + b0)
        cur = (tgt[0], a0, b0)
        sets.append((a0, b0))
    return actions, sets, whole


def _safe_from(env, src, dst) -> tuple:
    if src[2] - src[1] < 0:
        return ()
    return safe_intervals(env, src, dst)


def solve_path(G: nx.DiGraph, start, goal, path, *, objective: str = "widest",
               min_width: float = 0.0, init=None, sides=(),
               min_incidence: float = MIN_INCIDENCE) -> FunnelSolution:
    """Solve the funnel NLP on one candidate path (no re-check: see :func:`plan_funnel`).

    Parameters
    ----------
    G : networkx.DiGraph
    start, goal : boundary sets (see :func:`synth.navigate.plan_navigation`)
    path : sequence of int
        Segments s_0 .. s_K (s_0 a segment of the start set, s_K one of the goal set).
    objective : {"widest", "localize"}
    min_width : float
        Narrowest allowed interval (radians).
    init : sequence of (lo, hi), optional
        Warm-start actions; default :func:`_warm_start`'s.
    sides : iterable of (stage, ring, right), optional
        Homotopy classes. By default every vertex of another ring in a stage's way is kept
        on the side of the warm start's central ray; an entry here puts all of that ring's
        vertices on the right (``right`` True) or on the left of the beam instead. The
        solution's ``classes`` lists the entries that give other classes.
    min_incidence : float
        Grazing margin (radians): every heading stays in [min_incidence, π − min_incidence].

    Returns
    -------
    FunnelSolution

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> sol = solve_path(G, (0, 20.0, 80.0), (2, 40.0, 60.0), (0, 1, 2))
    >>> sol.status, round(sol.value, 3) > 0
    ('optimal', True)
    """
    t0 = time.perf_counter()
    part: Partition = G.graph["partition"]
    S, T = resolve_set(part, start, "start"), resolve_set(part, goal, "goal")
    path = tuple(int(p) for p in path)
    if len(path) < 2:
        raise InvalidQueryError("a funnel path needs at least two segments")
    prep = _prepare_path(G, S, T, path, min_width, init)
    return _solve_prepared(prep, objective, min_width, sides, t0, min_incidence)


@dataclass(frozen=True)
class _PathPrep:
    """What every solve of one candidate path shares, whatever its homotopy class."""

    env: Environment
    S: ResolvedSet
    geoms: list
    acts: list
    sets: list


def _prepare_path(G, S: ResolvedSet, T: ResolvedSet, path, min_width, init=None) -> _PathPrep:
    part: Partition = G.graph["partition"]
    env = part.env
    geoms, targets = _stages_of(env, part, S, T, path)
    acts, sets, _ = _warm_start(env, G, part, S, path, geoms, targets, min_width)
    if init is not None:
        acts = [tuple(map(float, v)) for v in init]
    return _PathPrep(env, S, geoms, acts, sets)


def _solve_prepared(prep: _PathPrep, objective, min_width, sides, t0,
                    min_incidence: float = MIN_INCIDENCE) -> FunnelSolution:
    env, S, geoms, acts, sets = prep.env, prep.S, prep.geoms, prep.acts, prep.sets
    K = len(geoms)
    sc = env.scale
    # Free blockers take the side of the warm start's central ray, unless ``sides`` puts a
    # whole hole on one side. A hole that holds neither the stage's source nor its target is
    # passed wholly on one side, so "all right" and "all left" are its classes (a central
    # ray through the hole splits it: then both are alternatives).
    forced = {(int(k), int(r)): bool(right) for k, r, right in sides}
    R, L = [], []
    classes = []
    cur = (S.piece.lo, S.piece.hi)
    for k, g in enumerate(geoms):
        right, left = [g.right], [g.left]
        if len(g.free):
            cm = 1.0 / math.tan(0.5 * (acts[k][0] + acts[k][1]))
            xm = 0.5 * (cur[0] + cur[1])
            on_right = g.free[:, 0] >= xm + cm * g.free[:, 1]
            for r in np.unique(g.free_ring[g.free_ring >= 0]).tolist():
                mine = g.free_ring == r
                classes.extend((k, r, side) for side in (True, False)
                               if not (on_right[mine] == side).all())
                if (k, r) in forced:
                    on_right[mine] = forced[k, r]
            right.append(g.free[on_right])
            left.append(g.free[~on_right])
        R.append(np.concatenate(right))
        L.append(np.concatenate(left))
        cur = sets[k]
    classes = tuple(classes)
    nb = max(max(len(r) for r in R), max(len(q) for q in L), 1)
    model = _model(K, nb, objective)
    nbp = model.n_blockers
    Rx = np.full((K, nbp), 1e6)
    Ry = np.ones((K, nbp))
    Lx = np.full((K, nbp), -1e6)
    Ly = np.ones((K, nbp))
    geo = np.zeros((K, 6))
    for k, g in enumerate(geoms):
        Rx[k, :len(R[k])], Ry[k, :len(R[k])] = R[k][:, 0] / sc, R[k][:, 1] / sc
        Lx[k, :len(L[k])], Ly[k, :len(L[k])] = L[k][:, 0] / sc, L[k][:, 1] / sc
        # Landings keep tolerances.end_rel from piece ends the beam test must see them clear of.
        m_lo = env.tolerances.end_rel if g.open_lo else 0.0
        m_hi = env.tolerances.end_rel if g.open_hi else 0.0
        geo[k] = (g.e0[0] / sc, g.e0[1] / sc, g.cpsi, g.spsi, g.t_lo / sc + m_lo,
                  g.t_hi / sc - m_hi)
    wmin = float(min_width)
    if objective == "localize" and min_width <= 0:
        wmin = LOCALIZE_MIN_WIDTH
    # Room for the inward rounding of the re-check (up to 10 × rounding at each end). Also
    # when no minimum is asked: a narrower interval cannot be certified, and without a floor
    # IPOPT crawls toward a degenerate zero-width optimum instead of reporting infeasibility.
    wmin += 20 * env.tolerances.rounding
    th_lo = np.clip([lo for lo, _ in acts], min_incidence, math.pi - min_incidence)
    th_hi = np.clip([hi for _, hi in acts], min_incidence, math.pi - min_incidence)
    a0 = np.array([s[0] for s in sets]) / sc
    b0 = np.array([s[1] for s in sets]) / sc
    t_init = float(min(hi - lo for lo, hi in acts))
    ts = time.perf_counter()
    status, ret, out = model.solve([S.piece.lo / sc, S.piece.hi / sc], geo, Rx, Ry, Lx, Ly, wmin,
                                   [th_lo, th_hi, a0, b0, t_init], min_incidence=min_incidence)
    t_end = time.perf_counter()
    dt, ds = t_end - t0, t_end - ts
    if not out:
        return FunnelSolution(status, ret, (), (), math.nan, dt, ds, classes)
    lo, hi, a, b, t = out
    actions = tuple((float(x), float(y)) for x, y in zip(lo, hi, strict=True))
    sets_out = tuple((float(x * sc), float(y * sc)) for x, y in zip(a, b, strict=True))
    if objective == "widest":
        value = float(min(h - lo for lo, h in actions))
    else:
        value = float(sets_out[-1][1] - sets_out[-1][0])
    return FunnelSolution(status, ret, actions, sets_out, value, dt, ds, classes)


# --------------------------------------------------------------------------- the query
def _round_in(actions, r):
    return [(lo + r, hi - r) for lo, hi in actions]


def _check(env, S: ResolvedSet, targets, actions):
    """Re-check by set propagation with inward rounding: the tracked sets, or None. At a
    clearance the NLP's answer (which models the geometry without it) is then clipped to
    the clearance's safe intervals, stage by stage (:func:`_clip_to_clearance`)."""
    for r in env.tolerances.margins[:3]:
        acts = _round_in(actions, r)
        if any(hi <= lo for lo, hi in acts):
            return None
        ps = propagate_path(env, S.piece, targets, acts)
        if ps.safe:
            return acts, ps
    if env.clearance > 0:
        return _clip_to_clearance(env, S, targets, actions)
    return None


def _clip_to_clearance(env, S: ResolvedSet, targets, actions):
    """Each stage's NLP interval cut to the safe interval (at the clearance) from its
    tracked set that overlaps it most, the sets carried forward: (actions, sets) when every
    stage keeps a part, else None.

    The NLP's optimum touches its constraints (a blocker grazed, a landing at the target's
    end), where a beam cannot pass by D; the certified intervals from the tracked sets can.
    """
    cur = S.piece
    acts = []
    for (lo, hi), tgt in zip(actions, targets, strict=True):
        ivs = _safe_from(env, cur, tgt)
        cut = [(max(lo, a), min(hi, b)) for a, b in ivs]
        cut = [c for c in cut if c[1] > c[0]]
        if not cut:
            return None
        a, b = max(cut, key=lambda c: c[1] - c[0])
        acts.append((float(a), float(b)))
        ok, x0, x1 = propagate_sets(env, Piece(*cur), Piece(*tgt), a, b, pad=env.tolerances.pad)
        if not ok[0]:
            return None
        cur = Piece(int(tgt[0]), float(x0[0]), float(x1[0]))
    ps = propagate_path(env, S.piece, targets, acts)
    return (acts, ps) if ps.safe else None


def _edge_endpoints(env, e, lo, hi):
    t = (env.edge_end[e] - env.edge_start[e]) / env.edge_length[e]
    p = env.edge_start[e] + t * lo
    q = env.edge_start[e] + t * hi
    return (float(p[0]), float(p[1])), (float(q[0]), float(q[1]))


def _plan(part, S: ResolvedSet, T: ResolvedSet, path, acts, ps: PathSets, *, objective, value,
          reason, max_bounces, min_width, times, candidates, min_incidence) -> Plan:
    env = part.env
    D = env.clearance

    def piece(k):
        # A tracked set as the plan records it: widened by the clearance, within its
        # segment (each stage lands D inside the recorded piece, the next leaves from it
        # less D: synth.certify.certify_plan; without a clearance the set itself).
        e, lo, hi = ps.sets[k]
        seg = part.piece(path[k])
        return _edge_endpoints(env, e, max(seg.lo, lo - D), min(seg.hi, hi + D))
    stages = []
    K = len(acts)
    for k in range(K):
        src = S.record.segments if k == 0 else (path[k],)
        dst = T.record.segments if k == K - 1 else (path[k + 1],)
        se = S.record.endpoints if k == 0 else piece(k)
        de = T.record.endpoints if k == K - 1 else piece(k + 1)
        stages.append(Stage(src, dst, se, de, (float(acts[k][0]), float(acts[k][1]))))
    # A local NLP optimum over a finite set of candidate paths: a certified strategy, not a
    # proven optimum, hence "feasible" (the reason says what was searched).
    plan = Plan(environment=env, start=S.record, goal=T.record, stages=tuple(stages),
                constant=False, objective=objective, value=value, status=Status.FEASIBLE,
                reason=reason, max_bounces=max_bounces, min_width=min_width, timings=times,
                candidates=candidates, min_incidence=float(min_incidence))
    fails = certify_plan(plan)
    if not fails:
        return replace(plan, certified=True)
    return replace(plan, status=Status.SOLVER_ERROR,
                   reason="certificate failed: " + "; ".join(fails))


def plan_funnel(G: nx.DiGraph, start, goal, *, objective: str = "widest", max_bounces: int = 6,
                min_width: float = 0.0, max_candidates: int = 40,
                min_incidence: float = MIN_INCIDENCE, progress=None) -> Plan:
    """A contraction-aware (funnel) plan from ``start`` to ``goal``, tracking position sets.

    Parameters
    ----------
    G : networkx.DiGraph
        A bounce graph; read, never copied.
    start, goal : int, (segment, lo, hi), ("edge", e), str or BoundarySet
    objective : {"widest", "localize"}
        ``widest``: maximise the narrowest action interval (plan objective ``funnel``);
        ``localize``: minimise the final position interval (``funnel-localize``), with
        intervals at least ``min_width`` (default :data:`LOCALIZE_MIN_WIDTH`) wide.
    max_bounces : int
        Longest candidate path (stages).
    min_width : float
        Narrowest allowed action interval (radians).
    max_candidates : int
        How many candidate paths (shortest first) get an NLP solve.
    min_incidence : float
        Grazing margin in [0, π/2) radians, default :data:`synth.tolerance.MIN_INCIDENCE`:
        no stage leaves within it of its wall.
    progress : callable, optional
        ``progress("candidate paths", done, total, rate)`` after each candidate path's
        solves, for a progress bar.

    Returns
    -------
    Plan
        Status ``feasible``: the best of the candidate paths' local NLP optima (IPOPT), with
        stages re-checked by set propagation and :func:`synth.certify.certify_plan`; not
        proven globally optimal, and ``reason`` says how many candidates were searched.
        ``infeasible`` when no candidate gives a certified plan. ``timings`` has the mean NLP
        time per candidate solve (``nlp_mean``); ``candidates`` counts the candidate paths.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> p = plan_funnel(G, (0, 20.0, 80.0), (2, 40.0, 60.0), max_bounces=2)
    >>> p.status, p.objective, p.certified, p.found
    ('feasible', 'funnel', True, True)
    """
    t0 = time.perf_counter()
    if objective not in FUNNEL_OBJECTIVES:
        raise InvalidQueryError(f"objective {objective!r} is not one of "
                                f"{', '.join(FUNNEL_OBJECTIVES)}")
    check_options(max_bounces, min_width, min_incidence)
    part: Partition = G.graph["partition"]
    env = part.env
    S, T = resolve_set(part, start, "start"), resolve_set(part, goal, "goal")
    name = "funnel" if objective == "widest" else "funnel-localize"
    paths = candidate_paths(G, start, goal, max_bounces=int(max_bounces),
                            max_candidates=int(max_candidates))
    t1 = time.perf_counter()
    best = None
    nlp_times, statuses = [], []
    for n_done, path in enumerate(paths):
        if progress is not None:
            progress("candidate paths", n_done, len(paths),
                     n_done / max(time.perf_counter() - t1, 1e-9))
        t_path = time.perf_counter()  # the first solve's time includes the shared set-up
        prep = _prepare_path(G, S, T, path, min_width)
        targets = _targets_of(part, T, path)
        variants = [()]
        for sides in variants:
            sol = _solve_prepared(prep, objective, min_width, sides,
                                  t_path if not sides else time.perf_counter(), min_incidence)
            nlp_times.append(sol.seconds)
            statuses.append(sol.status)
            if not sides:
                # The other homotopy classes: each hole in a stage's way passed wholly on
                # the side the warm start did not take, one hole at a time.
                variants.extend((c,) for c in sol.classes[:MAX_FLIPS])
            if sol.status not in (Status.OPTIMAL, Status.INACCURATE):
                continue
            got = _check(env, S, targets, sol.actions)
            if got is None:
                log.debug("funnel: candidate %s %s failed the re-check", path, sides)
                continue
            acts, ps = got
            w = min(hi - lo for lo, hi in acts)
            if w < min_width - 1e-12:
                continue
            fin = ps.final
            value = w if objective == "widest" else fin[2] - fin[1]
            better = (best is None or (value > best[0] + 1e-9 if objective == "widest"
                                       else value < best[0] - 1e-9 * env.scale))
            if better:
                best = (value, path, acts, ps)
    t2 = time.perf_counter()

    def times():
        return timings(prepare=t1 - t0, search=t2 - t1,
                       nlp_mean=float(np.mean(nlp_times)) if nlp_times else 0.0,
                       total=time.perf_counter() - t0)

    if best is None:
        why = ("no candidate path: no stage is safe from the start set"
               if not paths else f"no certified funnel over {len(paths)} candidate path(s) "
               f"(solver statuses: {', '.join(sorted(set(statuses)))})")
        return Plan(environment=env, start=S.record, goal=T.record, stages=(), constant=False,
                    objective=name, value=None, status=Status.INFEASIBLE, reason=why,
                    max_bounces=int(max_bounces), min_width=float(min_width),
                    min_incidence=float(min_incidence), candidates=len(paths), timings=times())
    value, path, acts, ps = best
    reason = (f"best of {len(paths)} candidate path(s) of at most {int(max_bounces)} bounces, "
              "each a local optimum of the funnel NLP (IPOPT): not proven globally optimal")
    return _plan(part, S, T, path, acts, ps, objective=name, value=float(value), reason=reason,
                 max_bounces=int(max_bounces), min_width=float(min_width), times=times(),
                 candidates=len(paths), min_incidence=min_incidence)
