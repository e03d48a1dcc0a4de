"""Validation of navigation plans, independent of the planner that found them.

:func:`certify_plan` re-checks a plan from its own coordinates only: it rebuilds the
environment stored in the plan, finds the original edge under every stage's source and target
pieces, and runs the exact beam test :func:`synth.transition.beam_is_safe` on every stage
(DESIGN §3). It never looks at a partition or a bounce graph.

:func:`simulate_plan` flies robots through the plan with :func:`synth.simulate.run_schedule`
(ray shooting against the original edges) and counts how many end in the goal set.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import shapely

from synth.clearance import segment_distance
from synth.environment import Environment, Piece
from synth.errors import InvalidQueryError, ModelFileError
from synth.model_files import environment_from_dict
from synth.plan import Plan
from synth.safety import merge_pieces, propagate_pieces
from synth.status import SOLVED
from synth.transition import beam_is_safe

__all__ = ["certify_plan", "certify_localization", "simulate_plan", "PlanSimulation",
           "edge_piece", "beam_is_clear", "beam_clearance_exact", "propagate_localization",
           "coalesce_pieces"]

log = logging.getLogger(__name__)


def edge_piece(env: Environment, endpoints, interval) -> tuple[int, float, float]:
    """The original edge under a line segment and a piece of it, in edge arc lengths.

    Parameters
    ----------
    env : Environment
    endpoints : ((x, y), (x, y))
        A line segment lying on one edge, in the edge's direction.
    interval : (lo, hi)
        Arc lengths along ``endpoints`` from its first point.

    Returns
    -------
    (edge, lo, hi)
        Arc lengths along the edge from its start vertex.

    Raises
    ------
    InvalidQueryError
        The segment does not lie on one edge in its direction.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("two_rooms")
    >>> edge_piece(env, ((200.0, 0.0), (800.0, 0.0)), (0.0, 100.0))
    (0, 200.0, 300.0)
    """
    p = np.asarray(endpoints, dtype=float).reshape(2, 2)
    d = env.edge_end - env.edge_start
    ln = env.edge_length
    rel = p[:, None, :] - env.edge_start[None]                    # (2, n, 2)
    t = np.einsum("knd,nd->kn", rel, d) / ln                       # arc length along each edge
    off = np.abs(rel[..., 0] * d[:, 1] - rel[..., 1] * d[:, 0]) / ln
    tol = env.tolerances.file  # coordinates written to JSON and read back: a little slack
    on = (off <= tol) & (t >= -tol) & (t <= ln + tol)
    ok = on.all(axis=0) & (t[1] > t[0])
    if not ok.any():
        raise InvalidQueryError(
            f"line segment {p[0].tolist()} -> {p[1].tolist()} does not lie on one edge "
            "in its direction"
        )
    e = int(np.argmin(np.where(ok, off.sum(axis=0), np.inf)))
    length = math.hypot(*(p[1] - p[0]))
    lo, hi = (float(v) for v in interval)
    # An end of the segment that is the edge's vertex is at 0 or the edge's length exactly
    # (the projection rounds), and so is a piece's end within rounding of that end (the
    # segment's length was computed another way): a point start at a corner must be that
    # corner, not a point an ulp off it (beyond it, or outside the polygon).
    t0 = 0.0 if (p[0] == env.edge_start[e]).all() else float(t[0, e])
    t1 = float(ln[e]) if (p[1] == env.edge_end[e]).all() else float(t[1, e])
    scale = (t1 - t0) / length
    ulps = 16 * np.spacing(max(length, float(ln[e])))

    def at(v):
        return t0 if abs(v) <= ulps else t1 if abs(v - length) <= ulps else t0 + v * scale
    return e, at(lo), at(hi)


def _as_dict(plan) -> dict:
    return plan.to_dict() if isinstance(plan, Plan) else plan


def _close(p, q, tol) -> bool:
    return bool(np.hypot(*(np.asarray(p, float) - np.asarray(q, float)).T).max() <= tol)


def _q(p) -> tuple[Fraction, Fraction]:
    return Fraction(float(p[0])), Fraction(float(p[1]))


def _cross(o, a, b) -> Fraction:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _sgn(v: Fraction) -> int:
    return (v > 0) - (v < 0)


def _on_closed(p, a, b) -> bool:
    """p on the closed segment [a, b], given that the three are collinear."""
    return (min(a[0], b[0]) <= p[0] <= max(a[0], b[0])
            and min(a[1], b[1]) <= p[1] <= max(a[1], b[1]))


def _segments_meet(p0, p1, q0, q1) -> bool:
    """Closed segments [p0, p1] and [q0, q1] share a point (exact)."""
    d1, d2 = _sgn(_cross(q0, q1, p0)), _sgn(_cross(q0, q1, p1))
    d3, d4 = _sgn(_cross(p0, p1, q0)), _sgn(_cross(p0, p1, q1))
    if d1 * d2 < 0 and d3 * d4 < 0:
        return True
    return ((d1 == 0 and _on_closed(p0, q0, q1)) or (d2 == 0 and _on_closed(p1, q0, q1))
            or (d3 == 0 and _on_closed(q0, p0, p1)) or (d4 == 0 and _on_closed(q1, p0, p1)))


def _point_on_edge(a, b, t: float, snap: float):
    """The point at parameter t of edge [a, b]; within ``snap`` (a parameter) of an end, that
    end (arc lengths read back from a plan file differ from the edge's own by a rounding)."""
    if t <= snap:
        return a
    if t >= 1.0 - snap:
        return b
    f = Fraction(t)
    return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])


def beam_is_clear(env: Environment, src: tuple[int, float, float],
                  dst: tuple[int, float, float], lo: float, hi: float) -> str | None:
    """Exact re-decision of one beam: None when every ray lands on the target piece first.

    The rays leave the source piece (edge, arc lengths) with headings in [lo, hi] widened by
    ``env.tolerances.widen``; their float direction vectors and the pieces' float points are
    converted to :class:`fractions.Fraction` exactly, so every sign below is exact for
    them. The beam is the convex quadrilateral Q = (A, B, H_r, H_l): the source piece and the
    two corner rays' exact hits on the target line, which must lie strictly inside the
    target piece (except a corner the two edges share; a target piece's end within the
    widening of its edge's vertex is that vertex). Every edge but the source's and the
    target's must miss the closed Q (touching fails, as the simulator's vertex rule counts a
    grazed vertex as a hit); an edge that only shares a source vertex that is a corner of Q
    must leave Q's cone there. A float filter (shapely ``dwithin`` by the length tolerance
    plus a rounding bound) leaves out the edges certainly away from Q.

    Parameters
    ----------
    env : Environment
    src, dst : (edge, lo, hi)
        Source and target pieces in original-edge arc lengths.
    lo, hi : float
        The action interval, radians.

    Returns
    -------
    str or None
        Why the beam is not safe, or None.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> L = float(env.edge_length[0])
    >>> beam_is_clear(env, (0, 0.0, L), (1, 0.0, L), 0.1, 0.7) is None
    True
    >>> beam_is_clear(env, (0, 0.0, L), (1, 0.0, L), 0.1, 0.9)
    'the ray from the source start at the widest action misses the target piece'
    """
    es, x_lo, x_hi = int(src[0]), float(src[1]), float(src[2])
    et, u_lo, u_hi = int(dst[0]), float(dst[1]), float(dst[2])
    ls, lt = float(env.edge_length[es]), float(env.edge_length[et])
    widen = env.tolerances.widen * env.scale
    s0, s1 = _q(env.edge_start[es]), _q(env.edge_end[es])
    t0, t1 = _q(env.edge_start[et]), _q(env.edge_end[et])
    A = _point_on_edge(s0, s1, (x_lo - widen) / ls, 0.0)
    B = _point_on_edge(s0, s1, (x_hi + widen) / ls, 0.0)
    C = _point_on_edge(t0, t1, u_lo / lt, widen / lt)
    D = _point_on_edge(t0, t1, u_hi / lt, widen / lt)
    tan = (env.edge_end[es] - env.edge_start[es]) / ls
    nrm = np.array([-tan[1], tan[0]])

    def direction(theta: float):
        return _q(math.cos(theta) * tan + math.sin(theta) * nrm)

    e = (D[0] - C[0], D[1] - C[1])
    corners = {}
    for name, P, theta, shared in (("H_r", B, lo - env.tolerances.widen, C),
                                   ("H_l", A, hi + env.tolerances.widen, D)):
        if P == shared:  # adjacent pieces meeting at this corner: the ray starts on it
            corners[name] = P
            continue
        d = direction(theta)
        den = d[0] * e[1] - d[1] * e[0]
        cp = (C[0] - P[0], C[1] - P[1])
        where = "end at the narrowest" if name == "H_r" else "start at the widest"
        if den == 0:
            return f"the ray from the source {where} action is parallel to the target"
        s = (cp[0] * e[1] - cp[1] * e[0]) / den
        w = (cp[0] * d[1] - cp[1] * d[0]) / den
        if not (s > 0 and 0 < w < 1):
            return f"the ray from the source {where} action misses the target piece"
        corners[name] = (P[0] + s * d[0], P[1] + s * d[1])
    quad = []
    for p in (A, B, corners["H_r"], corners["H_l"]):
        if not quad or quad[-1] != p:
            quad.append(p)
    if len(quad) > 1 and quad[-1] == quad[0]:
        quad.pop()
    k = len(quad)
    if k >= 3 and any(_cross(quad[i], quad[(i + 1) % k], quad[(i + 2) % k]) < 0
                      for i in range(k)):
        return "the beam is not convex"
    # Float filter: edges farther than the tolerance plus any rounding from Q cannot meet it.
    hull = shapely.convex_hull(shapely.multipoints([[float(x), float(y)] for x, y in quad]))
    big = float(np.abs(env.vertices).max()) + env.scale
    lines = shapely.linestrings(np.stack([env.edge_start, env.edge_end], axis=1))
    near = np.flatnonzero(shapely.dwithin(lines, hull, env.tolerance + 1e-12 * big))
    src_vertices = {p for p in (A, B) if p in (s0, s1)}
    for g in near.tolist():
        if g in (es, et):
            continue
        p0, p1 = _q(env.edge_start[g]), _q(env.edge_end[g])
        shared = [(p, q) for p, q in ((p0, p1), (p1, p0)) if p in src_vertices]
        if shared:
            x, other = shared[0]
            i = quad.index(x)
            nxt, prv = quad[(i + 1) % k], quad[(i - 1) % k]
            if k < 3 or (_cross(x, nxt, other) >= 0 and _cross(prv, x, other) >= 0):
                return f"edge {g} enters the beam at a corner of the source"
            continue
        inside = k >= 3 and any(all(_cross(quad[i], quad[(i + 1) % k], p) >= 0
                                    for i in range(k)) for p in (p0, p1))
        if inside or any(_segments_meet(p0, p1, quad[i], quad[(i + 1) % k])
                         for i in range(k if k > 1 else 0)) or (
                k == 1 and _segments_meet(p0, p1, quad[0], quad[0])):
            return f"edge {g} meets the beam"
    return None


def _dist2_segment(p, a, b) -> Fraction:
    """Squared distance from point p to the closed segment [a, b] (exact, Fractions)."""
    ab = (b[0] - a[0], b[1] - a[1])
    ap = (p[0] - a[0], p[1] - a[1])
    den = ab[0] * ab[0] + ab[1] * ab[1]
    t = Fraction(0) if den == 0 else (ap[0] * ab[0] + ap[1] * ab[1]) / den
    t = min(Fraction(1), max(Fraction(0), t))
    dx, dy = ap[0] - t * ab[0], ap[1] - t * ab[1]
    return dx * dx + dy * dy


def beam_clearance_exact(env: Environment, src: tuple[int, float, float],
                         dst: tuple[int, float, float], lo: float, hi: float,
                         clearance: float) -> str | None:
    """Exact re-decision of the clearance tests of :mod:`synth.clearance`; None when met.

    With the corner rays of :func:`beam_is_clear` (actions widened by
    ``env.tolerances.widen``) converted to :class:`fractions.Fraction`: both corner hits at
    least ``clearance`` inside the target piece (squared arc lengths against the squared
    bound), every vertex strictly left of the source's line (or less than the clearance below
    it, outside the source piece) and strictly on the source's side of the target's line at
    squared distance >= clearance² from both side segments (a vertex on the target's line
    above the source's, the target's own corner, too; and a corner under an end of
    the piece not headed towards by that end's corner ray, as
    :func:`synth.clearance.end_corners` and :func:`~synth.clearance.end_vertex_ok` have
    it), and both corner hits at
    squared distance >= clearance² from every edge but the source's and the target's. A
    float filter leaves out what is certainly farther than the clearance.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> beam_clearance_exact(env, (0, 40.0, 60.0), (2, 0.0, 100.0), 1.30, 1.84, 10.0)
    >>> beam_clearance_exact(env, (0, 40.0, 60.0), (2, 0.0, 100.0), 1.20, 1.84, 10.0)
    'the narrowest corner ray lands less than 10 inside the target piece'
    """
    D = Fraction(float(clearance))
    if D <= 0:
        return None
    es, x_lo, x_hi = int(src[0]), float(src[1]), float(src[2])
    et, u_lo, u_hi = int(dst[0]), float(dst[1]), float(dst[2])
    ls = float(env.edge_length[es])
    w = env.tolerances.widen
    s0, s1 = _q(env.edge_start[es]), _q(env.edge_end[es])
    t0, t1 = _q(env.edge_start[et]), _q(env.edge_end[et])
    A = _point_on_edge(s0, s1, x_lo / ls, 0.0)
    B = _point_on_edge(s0, s1, x_hi / ls, 0.0)
    tan = (env.edge_end[es] - env.edge_start[es]) / ls
    nrm = np.array([-tan[1], tan[0]])
    e = (t1[0] - t0[0], t1[1] - t0[1])
    L2 = e[0] * e[0] + e[1] * e[1]
    hits = {}
    for name, P, theta in (("narrowest", B, lo - w), ("widest", A, hi + w)):
        d = _q(math.cos(theta) * tan + math.sin(theta) * nrm)
        den = d[0] * e[1] - d[1] * e[0]
        if den == 0:
            return f"the {name} corner ray is parallel to the target"
        cp = (t0[0] - P[0], t0[1] - P[1])
        s = (cp[0] * e[1] - cp[1] * e[0]) / den
        if s <= 0:
            return f"the {name} corner ray misses the target line"
        H = (P[0] + s * d[0], P[1] + s * d[1])
        arc = (H[0] - t0[0]) * e[0] + (H[1] - t0[1]) * e[1]   # arc length times |e|
        lo_b, hi_b = Fraction(u_lo) + D, Fraction(u_hi) - D
        if arc < 0 or arc * arc < lo_b * lo_b * L2 or (hi_b < 0 or arc * arc > hi_b * hi_b * L2):
            return (f"the {name} corner ray lands less than {float(D):g} inside the target "
                    "piece")
        hits[name] = H
    H_r, H_l = hits["narrowest"], hits["widest"]
    # Distances within the certificate tolerance of D count as D, as in the float test: a
    # source piece ending exactly D before a corner passes it at exactly D.
    Dd = D - Fraction(env.tolerances.certify)
    D2 = Dd * Dd
    near = float(D) * (1 + 1e-9) + env.tolerance
    # The float test's margin beyond the source piece, in the units of ``along`` below (arc
    # length times the edge's length).
    slack_al = Fraction(env.tolerances.certify) * Fraction(ls)
    tol2 = Fraction(env.tolerances.certify) ** 2
    fl = np.array([[float(v) for v in p] for p in (A, B, H_r, H_l)])
    verts = env.vertices
    dv = np.minimum(segment_distance(verts, fl[1], fl[2]), segment_distance(verts, fl[0], fl[3]))
    tx, ty = s1[0] - s0[0], s1[1] - s0[1]
    a_al = (A[0] - s0[0]) * tx + (A[1] - s0[1]) * ty
    b_al = (B[0] - s0[0]) * tx + (B[1] - s0[1]) * ty
    ls2 = tx * tx + ty * ty
    for k in np.flatnonzero(dv < near).tolist():
        q = _q(verts[k])
        side = _cross(s0, s1, q)
        along = (q[0] - s0[0]) * tx + (q[1] - s0[1]) * ty
        ct = _cross(t0, t1, q)
        if side * side <= slack_al * slack_al:
            # On the source's line: a corner under an end of the piece where the wall turns
            # away (whatever the target), or a convex one strictly on the source's side of
            # the target's line, must not be headed towards (synth.clearance.end_corners,
            # end_vertex_ok): that end's corner ray leans away from it.
            front = ct > 0 and ct * ct > tol2 * L2
            for at, far, P, H, sgn in ((b_al, env.edge_end[env.edge_next[es]], B, H_r, 1),
                                       (a_al, env.edge_start[env.edge_prev[es]], A, H_l, -1)):
                if abs(along - at) <= slack_al \
                        and (front or _cross(s0, s1, _q(far)) <= slack_al) \
                        and sgn * ((H[0] - P[0]) * tx + (H[1] - P[1]) * ty) > slack_al:
                    return (f"the beam heads towards vertex {k}, a corner under an end of "
                            "the start piece")
        # Beyond the target's line, or on it and not above the source's (on it and above:
        # the target's own corner, which a slanting beam passes before it lands; the float
        # test's synth.clearance._held, with the certificate tolerance).
        if ct <= 0 and not (ct * ct <= tol2 * L2 and side > slack_al):
            continue
        if side <= 0:
            if side * side >= D2 * ls2:
                continue  # at least D below the source's line
            # On or just below it: only beyond the source piece (not under the robot), by
            # more than the certificate tolerance, as in the float test: a start set ending
            # at a corner holds that corner, whatever the rounding of its arc length (its
            # end corners were ruled on above).
            if a_al - slack_al <= along <= b_al + slack_al:
                continue
        if min(_dist2_segment(q, B, H_r), _dist2_segment(q, A, H_l)) < D2:
            return f"vertex {k} is closer than {float(D):g} to the beam"
    for name, H, h in (("narrowest", H_r, fl[2]), ("widest", H_l, fl[3])):
        de = segment_distance(h, env.edge_start, env.edge_end)
        for g in np.flatnonzero(de < near).tolist():
            if g in (es, et):
                continue
            if _dist2_segment(H, _q(env.edge_start[g]), _q(env.edge_end[g])) < D2:
                return f"the {name} corner ray lands closer than {float(D):g} to edge {g}"
    return None


def certify_plan(plan: Plan | dict) -> list[str]:
    """Re-check a plan geometrically from its own coordinates; the list of failures.

    Checks: the environment rebuilds; stage 0 starts from the start set and the last stage
    ends in the goal set; consecutive stages chain (each target is the next source); every
    action interval lies inside (0, π) and is non-empty; a constant plan uses one interval;
    the recorded narrowest width and required accuracy match the stages; and every stage's
    beam is safe (:func:`synth.transition.beam_is_safe`), the first stage from the start set's
    interval and the last into the goal set's interval. When the plan's environment has a
    clearance D (its ``"clearance"`` key), every stage after the first leaves from D inside
    its segment and every stage's clearance is re-decided exactly
    (:func:`beam_clearance_exact`).

    Parameters
    ----------
    plan : Plan or dict
        A plan or its plan-file object (DESIGN §1).

    Returns
    -------
    list of str
        One line per failure; empty when the plan is certified. An infeasible plan (no stages)
        is certified when its record is consistent.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> from synth.navigate import plan_navigation
    >>> d = plan_navigation(bounce_graph(load_environment("two_rooms")), 0, 16).to_dict()
    >>> certify_plan(d)
    []
    >>> d["stages"][2]["actions"] = [1.0, 1.9]       # wider than the safe interval
    >>> certify_plan(d)
    ['stage 2: the beam is not safe (a ray of actions [1, 1.9] misses the target)']
    """
    d = _as_dict(plan)
    try:
        env = environment_from_dict(d["environment"], where="plan environment")
    except (KeyError, TypeError, ModelFileError, ValueError) as exc:
        return [f"environment: cannot rebuild ({exc})"]
    stages = d.get("stages") or []
    fail: list[str] = []
    if not stages:
        if d.get("status") in SOLVED:
            fail.append(f"status {d.get('status')!r} but the plan has no stage")
        return fail
    tol = env.tolerances.file
    start = d["start"]
    # A patrol's stages form a cycle: it returns to its start set, which is also its goal.
    goal = d.get("goal") or (start if d.get("kind") == "patrol" else None)
    if goal is None:
        return ["plan has no goal set"]
    patrol = d.get("kind") == "patrol"
    # A patrol may enter its cycle first: ``entry.stages`` stages from the start set into
    # the goal (the cycle's first invariant set), then the cycle back into that set.
    first = int((d.get("entry") or {}).get("stages", 0)) if patrol else 0
    if not 0 <= first < len(stages):
        return [f"entry stages {first} is not below the {len(stages)} stages"]
    if patrol and stages[-1].get("to") != stages[first].get("from"):
        fail.append("patrol stages do not close a cycle")
    if not _close(stages[0]["from_endpoints"], start["endpoints"], tol):
        fail.append("stage 0 does not start on the start set's line segment")
    if not _close(stages[-1]["to_endpoints"], goal["endpoints"], tol):
        fail.append(f"stage {len(stages) - 1} does not end on the goal set's line segment")
    for k in range(len(stages) - 1):
        if not _close(stages[k]["to_endpoints"], stages[k + 1]["from_endpoints"], tol):
            fail.append(f"stage {k} ends where stage {k + 1} does not start")
    acts = np.array([s["actions"] for s in stages], dtype=float)
    # A closed interval, one heading at least: a zero-width patrol (the contraction objective
    # without a width) is a strategy, degenerate by its warning, not an invalid record.
    bad = ~((acts[:, 0] > 0) & (acts[:, 1] < math.pi) & (acts[:, 0] <= acts[:, 1]))
    for k in np.nonzero(bad)[0]:
        fail.append(f"stage {k}: actions {acts[k].tolist()} are not an interval inside (0, pi)")
    rule, commands, rule_fail = _rule_commands(d, len(stages))
    fail += rule_fail
    if rule != "fixed":
        # The stage actions are the rule's effect; the robot executes the commands.
        given = [c for c in commands if c is not None]
        narrow = min(c[1] - c[0] for c in given) if given else 0.0
        shared = commands[1:] if rule == "relative" else commands
        if d.get("constant") and any(c is not None and not np.allclose(c, shared[0], rtol=0,
                                                                       atol=1e-12)
                                     for c in shared):
            fail.append(f"constant {rule} plan uses more than one rule interval")
    else:
        if d.get("constant") and not np.allclose(acts, acts[0], rtol=0, atol=1e-12):
            fail.append("constant plan uses more than one action interval")
        narrow = float((acts[:, 1] - acts[:, 0]).min())
    rec = d.get("narrowest_width")
    if rec is not None and abs(rec - narrow) > 1e-12:
        fail.append(f"narrowest_width {rec:g} is not the narrowest stage width {narrow:g}")
    acc = d.get("required_accuracy")
    if acc is None or abs(acc - narrow / 2) > 1e-12:
        fail.append(f"required_accuracy {acc} is not half the narrowest width {narrow / 2:g}")
    # Pieces in edge coordinates: whole line segments, except the start and goal intervals.
    # With a clearance D every stage lands at least D inside its target, so every stage after
    # the first leaves from at least D inside its segment (synth.safety._certify).
    D = env.clearance
    src, dst = [], []
    for k, s in enumerate(stages):
        try:
            fe = s["from_endpoints"]
            te = s["to_endpoints"]
            fl = math.dist(*np.asarray(fe, float))
            tl = math.dist(*np.asarray(te, float))
            src.append(edge_piece(env, fe, start["interval"] if k == 0 else (D, fl - D)))
            dst.append(edge_piece(env, te, goal["interval"] if k == len(stages) - 1
                                  else (0.0, tl)))
        except (InvalidQueryError, KeyError, TypeError, ValueError) as exc:
            fail.append(f"stage {k}: {exc}")
            return fail
    src_a, dst_a = np.array(src), np.array(dst)
    safe = beam_is_safe(env, Piece(src_a[:, 0].astype(int), src_a[:, 1], src_a[:, 2]),
                        Piece(dst_a[:, 0].astype(int), dst_a[:, 1], dst_a[:, 2]),
                        acts[:, 0], acts[:, 1])
    for k in np.nonzero(~safe & ~bad)[0]:
        why = "misses the target" if D <= 0 else f"misses the target or clearance {D:g}"
        fail.append(f"stage {k}: the beam is not safe (a ray of actions "
                    f"[{acts[k, 0]:.3g}, {acts[k, 1]:.3g}] {why})")
    # beam_is_safe decides in floats with a tolerance (a vertex within it of the source or
    # the target line is not a blocker, a crossing within it of a side's end is none):
    # every stage it passes is re-decided exactly, and the pieces must chain exactly (the
    # float check above allows 1e3 length tolerances between consecutive endpoints).
    slack = env.tolerances.widen * env.scale  # the source widening of beam_is_clear covers it
    for k in np.nonzero(safe & ~bad)[0].tolist():
        why = beam_is_clear(env, src[k], dst[k], float(acts[k, 0]), float(acts[k, 1]))
        if why is not None:
            fail.append(f"stage {k}: the beam is not safe ({why}, decided exactly)")
    if D > 0:
        for k in np.nonzero(safe & ~bad)[0].tolist():
            why = beam_clearance_exact(env, src[k], dst[k], float(acts[k, 0]),
                                       float(acts[k, 1]), D)
            if why is not None:
                fail.append(f"stage {k}: clearance {D:g} not met ({why}, decided exactly)")
    for k in range(len(stages) - 1):
        (e0, a0, b0), (e1, a1, b1) = dst[k], src[k + 1]
        a0, b0 = a0 + D, b0 - D  # the landing is at least D inside the target
        if e0 != e1 or a0 < a1 - slack or b0 > b1 + slack:
            fail.append(f"stage {k} lands outside the piece stage {k + 1} starts from")
    if patrol:
        # Invariance: the lap lands in the goal (checked above), which must contain the set
        # the cycle's first stage is certified from, so every later lap starts inside it.
        try:
            g = edge_piece(env, goal["endpoints"], goal["interval"])
        except (InvalidQueryError, KeyError, TypeError, ValueError) as exc:
            return fail + [f"goal: {exc}"]
        # The lap lands at least D inside the goal (as each stage inside the next's piece).
        e1, a1, b1 = src[first]
        if g[0] != e1 or a1 > g[1] + D + slack or b1 < g[2] - D - slack:
            less = " less the clearance" if D > 0 else ""
            fail.append(f"the cycle (stage {first} on) is not certified from its whole "
                        f"goal set{less}: its laps are not shown invariant")
    if rule != "fixed" and not rule_fail:
        fail += _rule_failures(env, rule, commands, stages, acts, src, dst,
                               patrol=d.get("kind") == "patrol")
    return fail


# --------------------------------------------------------------------------- other rules
def _rule_commands(d: dict, n: int):
    """(rule name, per-stage commands, failures) of a plan file's ``rule`` object."""
    from synth.rules import RULE_KINDS

    r = d.get("rule")
    if r is None:
        return "fixed", [], []
    name = r.get("name") if isinstance(r, dict) else None
    if name not in RULE_KINDS:
        return "fixed", [], [f"rule {name!r} is not one of {', '.join(RULE_KINDS)}"]
    if name == "fixed":
        return name, [], []
    cmds = r.get("commands")
    if not isinstance(cmds, list) or len(cmds) != n:
        return name, [], [f"the {name} rule needs one command per stage ({n})"]
    out, fail = [], []
    for k, c in enumerate(cmds):
        if c is None and (k == 0 or name != "specular"):
            fail.append(f"stage {k}: the {name} rule needs a command interval")
            out.append(None)
            continue
        if c is not None and name == "specular" and k > 0:
            fail.append(f"stage {k}: the specular rule takes no command")
        if c is None:
            out.append(None)
            continue
        lo, hi = float(c[0]), float(c[1])
        if not (0.0 < lo <= hi < math.pi):
            fail.append(f"stage {k}: command [{lo:g}, {hi:g}] is not an interval in (0, pi)")
        out.append((lo, hi))
    return name, out, fail


def _rule_failures(env: Environment, rule: str, commands, stages, acts, src, dst, *,
                   patrol: bool = False) -> list[str]:
    """Recompute, from the commands alone, the headings each stage leaves with under the
    rule (:func:`synth.rules.departure_interval`, a superset of the true set), and decide
    each of those beams exactly (:func:`beam_is_clear`). The stored stage actions must
    contain the recomputed headings (they are what the file shows).

    A patrol's laps are followed on (the first segment's command is the rule's parameter
    there after the launch; none for ``specular``) until the headings leaving the first
    segment lie inside those of an earlier lap (up to ``LAP_TOL``): the images are monotone
    under inclusion, so every later lap is then inside one already decided."""
    from synth.rules import LAP_TOL, PATROL_LAPS, departure_interval

    fail = []
    if patrol:
        fail += _lap_failures(env, rule, commands, stages, src, dst, departure_interval,
                              LAP_TOL, PATROL_LAPS)
    tangent = []
    for k in range(len(stages)):
        (x0, y0), (x1, y1) = np.asarray(stages[k]["from_endpoints"], float)
        tangent.append(math.atan2(y1 - y0, x1 - x0))
    eff = commands[0]
    for k in range(len(stages)):
        if k > 0:
            incoming = (tangent[k - 1] + eff[0], tangent[k - 1] + eff[1])
            eff = departure_interval(rule, tangent[k], incoming, commands[k])
        lo, hi = eff
        if not (0.0 < lo <= hi < math.pi):
            fail.append(f"stage {k}: under the {rule} rule the robot may leave at "
                        f"[{lo:.6g}, {hi:.6g}], not a heading interval inside (0, pi)")
            return fail
        if lo < acts[k, 0] - 1e-9 or hi > acts[k, 1] + 1e-9:
            fail.append(f"stage {k}: under the {rule} rule the robot may leave at "
                        f"[{lo:.6g}, {hi:.6g}], outside the stage's actions")
        why = beam_is_clear(env, src[k], dst[k], lo, hi)
        if why is not None:
            fail.append(f"stage {k}: under the {rule} rule the beam is not safe ({why}, "
                        "decided exactly)")
    return fail


def coalesce_pieces(pieces, within: float) -> list[Piece]:
    """Merged pieces, and pieces of one edge whose hull is at most ``within`` long as that hull.

    Sound for a tracked position set: the hull contains both pieces. ``within`` 0 merges only
    pieces that overlap or touch (:func:`synth.safety.merge_pieces`).

    >>> coalesce_pieces([(0, 1.0, 2.0), (0, 2.5, 3.0), (0, 9.0, 9.5), (1, 0.0, 1.0)], 2.5)
    [Piece(edge=0, lo=1.0, hi=3.0), Piece(edge=0, lo=9.0, hi=9.5), Piece(edge=1, lo=0.0, hi=1.0)]
    """
    out: list[Piece] = []
    for p in merge_pieces(pieces):
        q = out[-1] if out else None
        if q is not None and q.edge == p.edge and max(p.hi, q.hi) - q.lo <= within:
            out[-1] = Piece(q.edge, q.lo, max(p.hi, q.hi))
        else:
            out.append(p)
    return out


def propagate_localization(env: Environment, pieces, lo: float, hi: float, *,
                           merge_within: float = 0.0):
    """One certified bounce of a position set under actions [lo, hi]; None if not certified.

    :func:`synth.safety.propagate_pieces` (every piece's beam certified onto one edge), then
    :func:`coalesce_pieces` with ``merge_within``. The localisation planner and its
    certificate both step with this function.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> [tuple(round(v, 3) for v in p[1:])
    ...  for p in propagate_localization(env, [(0, 0.0, 100.0)], 0.6, 0.6)]
    [(0.0, 68.414)]
    """
    got = propagate_pieces(env, pieces, lo, hi)
    return None if got is None else coalesce_pieces(got, merge_within)


def _schedule_of(record: dict) -> list[tuple[float, float]]:
    """The per-bounce action intervals of a localisation record (constant or sequenced)."""
    if record.get("constant", True) is False or record.get("schedule") is not None:
        return [(float(a), float(b)) for a, b in record.get("schedule") or ()]
    lo, hi = (float(v) for v in record["actions"])
    return [(lo, hi)] * int(record["bounces"])


def certify_localization(record: dict) -> list[str]:
    """Re-check a localisation file (kind ``localization``): the failures, [] when sound.

    From the file alone: the environment is rebuilt from its coordinates, the start pieces
    are propagated through the file's actions by exact beam tests
    (:func:`propagate_localization`: every piece's beam certified onto one edge, pieces of
    one edge within ``merge_within`` replaced by their hull) — ``bounces`` times under the
    constant interval ``actions``, or once per entry of ``schedule`` for a sequenced
    strategy (then ``bounces`` must be its length) — and then every resulting piece must lie
    inside one of the file's ``final`` pieces, and every final piece must be at most
    ``epsilon`` long; ``required_accuracy`` must be half the narrowest interval.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.localization import localize
    >>> d = localize(load_environment("square"), epsilon=1.0, constant=True).to_dict()
    >>> certify_localization(d)
    []
    >>> d["epsilon"] = 1e-6
    >>> certify_localization(d)[0].startswith("after")
    True
    """
    try:
        env = environment_from_dict(record["environment"], where="plan environment")
        if record.get("actions") is None and record.get("schedule") is None \
                and record.get("bounces") != 0:
            return ([f"status {record.get('status')!r} but the file has no actions"]
                    if record.get("status") in SOLVED else [])
        sched = _schedule_of(record)
        n, eps = int(record["bounces"]), float(record["epsilon"])
        within = float(record.get("merge_within") or 0.0)
        start = [Piece(int(p["edge"]), *map(float, p["interval"])) for p in record["start"]]
        final = [Piece(int(p["edge"]), *map(float, p["interval"])) for p in record["final"]]
    except (KeyError, TypeError, ValueError, ModelFileError) as exc:
        return [f"localization: cannot read the record ({exc})"]
    fail = []
    if len(sched) != n:
        fail.append(f"bounces {n} but the schedule has {len(sched)} action intervals")
    bad = [k for k, (lo, hi) in enumerate(sched) if not 0.0 < lo <= hi < math.pi]
    if bad:
        return fail + [f"bounce {bad[0] + 1}: actions {list(sched[bad[0]])} are not an "
                       "interval inside (0, pi)"]
    if not 0.0 <= within <= eps:
        fail.append(f"merge_within {within:g} is not in [0, epsilon]")
    acc = record.get("required_accuracy")
    half = min((0.5 * (hi - lo) for lo, hi in sched), default=0.0)
    if sched and (acc is None
                  or not math.isclose(float(acc), half, rel_tol=1e-9, abs_tol=1e-15)):
        fail.append(f"required_accuracy {acc} is not half the narrowest interval {half:g}")
    cur = merge_pieces(start)
    for k, (lo, hi) in enumerate(sched, start=1):
        cur = propagate_localization(env, cur, lo, hi, merge_within=within)
        if cur is None:
            return fail + [f"bounce {k}: a piece's beam under [{lo:.6g}, {hi:.6g}] does not "
                           "land on one edge (not certified)"]
    tol = env.tolerances.file  # the file's numbers went through JSON
    for p in cur:
        if p.length > eps + tol:
            fail.append(f"after {n} bounces a piece on edge {p.edge} is {p.length:.6g} long, "
                        f"more than epsilon {eps:g}")
        elif not any(q.edge == p.edge and q.lo - tol <= p.lo and p.hi <= q.hi + tol
                     for q in final):
            fail.append(f"after {n} bounces the piece [{p.lo:.6g}, {p.hi:.6g}] of edge "
                        f"{p.edge} is in no final piece of the file")
    for q in final:
        if q.length > eps + tol:
            fail.append(f"the final piece [{q.lo:.6g}, {q.hi:.6g}] of edge {q.edge} is longer "
                        f"than epsilon {eps:g}")
    return fail


@dataclass(frozen=True, eq=False)
class PlanSimulation:
    """Outcome of :func:`simulate_plan`.

    Attributes
    ----------
    rollout : synth.simulate.Rollout
    reached : (M,) bool
        The robot's last contact lies in the goal set.
    on_plan : (M,) bool
        Every contact lies in the stage's target piece (the robot followed the plan).
    goal : (edge, lo, hi)
        The goal set in original-edge coordinates.
    """

    rollout: object
    reached: np.ndarray
    on_plan: np.ndarray
    goal: tuple[int, float, float]

    @property
    def robots(self) -> int:
        return len(self.reached)

    @property
    def failures(self) -> int:
        return int((~self.reached).sum())


def simulate_plan(plan: Plan | dict, *, robots: int, seed: int = 0,
                  laps: int = 1, progress=None) -> PlanSimulation:
    """Fly ``robots`` robots through a plan and check where they end (Monte Carlo).

    Robots start uniformly in the start set; at each stage each draws an action uniformly
    from the stage's interval (one draw kept for all stages when the plan is constant). The
    simulator, :func:`synth.simulate.run_schedule`, knows only the original edges. A patrol's
    cycle (the stages after its ``entry`` stages) is flown ``laps`` times; ``on_plan`` then
    says every contact of every lap lay in its stage's recorded piece (its invariant set).

    Parameters
    ----------
    plan : Plan or dict
    robots : int
    seed : int
    laps : int
        Laps of a patrol's cycle (ignored for other plans).
    progress : callable, optional
        ``progress(stage, done, total, rate)`` after every bounce, for a progress bar.

    Returns
    -------
    PlanSimulation

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> from synth.navigate import plan_navigation
    >>> plan = plan_navigation(bounce_graph(load_environment("two_rooms")), 0, 16)
    >>> simulate_plan(plan, robots=500, seed=1).failures
    0
    """
    from synth.simulate import run_schedule  # the validation stage's simulator

    d = _as_dict(plan)
    stages = d.get("stages") or []
    if not stages:
        raise InvalidQueryError("plan has no stage to simulate (status "
                                f"{d.get('status')!r}: {d.get('reason', '')})")
    env = environment_from_dict(d["environment"], where="plan environment")
    s_edge, s_lo, s_hi = edge_piece(env, d["start"]["endpoints"], d["start"]["interval"])
    g_edge, g_lo, g_hi = edge_piece(env, d["goal"]["endpoints"], d["goal"]["interval"])
    rule, commands, bad = _rule_commands(d, len(stages))
    if bad:
        raise InvalidQueryError("plan: " + "; ".join(bad))
    first = 0
    if d.get("kind") == "patrol":
        if not (isinstance(laps, (int, np.integer)) and laps >= 1):
            raise InvalidQueryError(f"laps must be a positive integer, got {laps!r}")
        first = int((d.get("entry") or {}).get("stages", 0))
        if rule != "fixed":
            laps = 1  # a rule patrol's file holds its own laps (synth.rule_plans)
        stages = stages[:first] + stages[first:] * int(laps)
    acts = [tuple(s["actions"]) for s in stages]
    if rule != "fixed":
        # The robots run the rule itself (synth.rules.Rule.apply), not the stage actions.
        from synth.rules import Rule
        from synth.simulate import run_rule_schedule

        rules = [Rule("specular") if c is None else Rule(rule, interval=c)
                 for c in commands[1:]]
        roll = run_rule_schedule(env, start_edge=s_edge, start_positions=(s_lo, s_hi),
                                 launch=commands[0], rules=rules, robots=int(robots),
                                 seed=int(seed), progress=progress)
    else:
        roll = run_schedule(env, start_edge=s_edge, start_positions=(s_lo, s_hi),
                            intervals=acts, robots=int(robots), seed=int(seed),
                            constant=bool(d.get("constant")), progress=progress)
    tol = 10 * env.tolerance
    on_plan = np.ones(roll.robots, dtype=bool)
    n = len(stages)
    lap_end = set()
    if d.get("kind") == "patrol":  # each lap of the cycle ends in the goal set
        L = (n - first) // int(laps)
        lap_end = {first + j * L - 1 for j in range(1, int(laps) + 1)}
    for k, s in enumerate(stages):
        e, lo, hi = (g_edge, g_lo, g_hi) if k == n - 1 or k in lap_end else edge_piece(
            env, s["to_endpoints"], (0.0, math.dist(*np.asarray(s["to_endpoints"], float))))
        pos = roll.positions[:, k + 1]
        on_plan &= (roll.edges[:, k + 1] == e) & (pos >= lo - tol) & (pos <= hi + tol)
    last = roll.positions[:, -1]
    reached = (roll.edges[:, -1] == g_edge) & (last >= g_lo - tol) & (last <= g_hi + tol)
    if not reached.all():
        log.info("simulate_plan: %d of %d robots missed the goal", int((~reached).sum()),
                 roll.robots)
    return PlanSimulation(rollout=roll, reached=reached, on_plan=on_plan,
                          goal=(g_edge, g_lo, g_hi))


def _lap_failures(env, rule, commands, stages, src, dst, departure_interval, lap_tol,
                  laps) -> list[str]:
    if rule == "relative":
        return ["a relative patrol has no rule parameter at the first segment after the "
                "launch (and widens its headings every bounce)"]
    n = len(stages)
    tangent = []
    for k in range(n):
        (x0, y0), (x1, y1) = np.asarray(stages[k]["from_endpoints"], float)
        tangent.append(math.atan2(y1 - y0, x1 - x0))
    at_first = [commands[0]]
    eff = commands[0]
    for k in range(1, n):
        eff = departure_interval(rule, tangent[k], (tangent[k - 1] + eff[0],
                                                    tangent[k - 1] + eff[1]), commands[k])
    for lap in range(2, laps + 2):
        for k in range(n):
            prev = tangent[k - 1]  # k = 0: the last stage of the previous lap
            cmd = None if (rule == "specular" and k == 0) else commands[k]
            eff = departure_interval(rule, tangent[k], (prev + eff[0], prev + eff[1]), cmd)
            if k == 0:
                if any(a - lap_tol <= eff[0] and eff[1] <= b + lap_tol for a, b in at_first):
                    return []
                at_first.append(eff)
            lo, hi = eff
            why = (None if 0.0 < lo <= hi < math.pi else "not a heading interval") or \
                beam_is_clear(env, src[k], dst[k], lo, hi)
            if why is not None:
                return [f"lap {lap}, stage {k}: under the {rule} rule the robot may leave at "
                        f"[{lo:.6g}, {hi:.6g}] and the beam is not safe ({why})"]
    return [f"the headings leaving the first segment do not repeat within {laps} laps"]
