"""Which points of a source piece see which target pieces: segment-pair visibility.

An arc of the bounce graph (Def. 5) needs some point of the source piece to see some point
of the target piece through the interior. :func:`visible_targets` answers that for one source
piece against many target pieces at once, in the source's frame of DESIGN §3 (the source is
[x_lo, x_hi] on the x axis, free space above), and also says which targets are *entirely*
visible (nothing of the boundary inside conv(s ∪ j)), whose beams need only the corner test.
:mod:`synth.safety` prepares the inputs (frames, culled edges, the vertices inside each hull)
and turns the visible pairs into certified safe intervals.

How visibility of a target piece is decided (vectorised over targets and edges): from a point
p on s, piece j is visible iff the angular range of j seen from p is not covered by the
angular intervals of the other edges clipped to the region between s's line and j's line. The
coverage pattern changes only where p is collinear with a vertex inside conv(s ∪ j) and an
endpoint of j (the partition removes vertex-vertex events from open segments), so one test
between consecutive such events decides the whole piece (in floats with the length
tolerance, not exactly). Targets with no vertex in
the hull are decided without sampling: an edge meeting the hull must cross one of its two
connecting sides (tested only against the edges whose directions from the side's foot come
near the side's line: angular bins, so the cost follows the crossings, not targets × edges).
Before sampling, a target whose midpoint sightline from the source's
midpoint passes every edge by a wide margin (``_SIGHT_MARGIN`` tolerances) is visible
without it: most sampled targets of real graphs are, and the tests check that the sampled
test agrees on every one. The per-target inputs (``x_lo``, ``x_hi``, allowed edges) let
several source pieces of one edge, which share its frame, go through one call.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import shapely
from scipy import sparse

from synth import _native
from synth._arrays import per_row, runs
from synth.geometry import _ERR, _TINY
from synth.raycast import _prepared, ray_shoot

if TYPE_CHECKING:
    from synth.partitioning import Partition

__all__ = ["visible_targets", "angular_knots", "seen_edges", "facing", "candidate_pairs"]

_ANG_EPS = 1e-11  # angular gap that counts as a sightline
#: Decide a target visible, without sampling, when the sightline between the midpoints of
#: source and target passes every edge by ``_SIGHT_MARGIN`` length tolerances (private: the
#: tests turn it off to compare with the sampled test alone, which must agree everywhere).
_SIGHTLINE_FIRST = True
#: 1e4 tolerances is ~1e-5 of a model's size: the angular gap seen from the source's midpoint
#: is then ~1e-5 rad, six orders above ``_ANG_EPS``, so float rounding cannot close it.
_SIGHT_MARGIN = 1e4
#: The sightlines tried, in order, on the targets not yet decided: (f, g) joins the source's
#: point at fraction f from x_lo to the target's point at fraction g from j0. More than the
#: middles' one cost more than they saved on n = 80 stars and bigpoly (most targets they
#: would add share their source call with a blocked target, which is sampled anyway).
_SIGHTLINES = ((0.5, 0.5),)
#: Decide a target hidden, without sampling, when one edge crosses both connecting sides of
#: its hull (:func:`_separated`; private: the tests turn it off to compare with sampling).
_SEPARATION_FIRST = True
#: With :mod:`synth._native`'s loops, :func:`visible_targets` runs its steps before the
#: sampling as one compiled call (``visible_rows``), not one call each
#: (:func:`_before_sampling`); private: the tests turn it off to check each step against its
#: dense form, and compare the two.
_FUSED = True
#: Points whose vertex directions one sort handles: (k, n) temporaries this small stay in
#: cache (4096 points of the 1,062-vertex warehouse took ten times longer, in page faults).
_SWEEP_ROWS = 256
#: Points whose gaps go through the sweep's rounds together (every round shoots one batch
#: of rays: more points keep the ray shooter's pool of walking rays full).
_SWEEP_BLOCK = 1024
#: The sweep shoots every this-many-th gap of a point at first, then the ends and middle of
#: each run of gaps its shortcut could not decide. The stride bounds how long a gap no rule
#: decides holds up the gaps after it (on the warehouse 32 beat 16, 64 and 128).
_SEED_STRIDE = 32
#: Radians by which a gap's float bounds and middle direction may be off the true angles
#: of its vertices and its ray (a few ulps of pi; the shortcut's margins are far wider).
_ANG_ROUND = 1e-12
#: The shortcut is argued only for points that no edge but their own passes within this
#: many length tolerances of.
_NEAR_EDGE = 8
#: Passes of the shortcut over a block's undecided gaps before the next batch of rays.
_STEP_ROUNDS = 64
#: Gaps of a run the shortcut looks at from each end per pass.
_WINDOW = 8


def visible_targets(x_lo: float | np.ndarray, x_hi: float | np.ndarray, j0: np.ndarray,
                    j1: np.ndarray, A: np.ndarray, B: np.ndarray, own: np.ndarray, W: np.ndarray,
                    inside: np.ndarray, tol: float, *, allowed: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Which target pieces the source piece sees, and which it sees entirely.

    Everything is in the source's frame: the source piece is [x_lo, x_hi] on the x axis and
    the free side is above it.

    Parameters
    ----------
    x_lo, x_hi : float or (k,) float
        The source piece on the x axis (per target: pieces of one edge share its frame).
    j0, j1 : (k, 2) float
        Start and end of each target piece, on or above the x axis.
    A, B : (e, 2) float
        Endpoints of the boundary edges that may block a sightline (the source's own edge
        left out; edges entirely on or below the x axis may be left out too).
    own : (k,) int
        Row of ``A``/``B`` holding each target's own edge (-1 when it is not there); a
        target never blocks itself.
    W : (n, 2) float
        Boundary vertices that may block.
    inside : (k, n) bool, or its True entries as (rows, columns) in row-major order
        The vertices of ``W`` inside conv(source piece ∪ target piece), strictly above the x
        axis and strictly on the source's side of the target's line (the blocker rule of
        DESIGN §3, :func:`synth.safety.blockers`): the events of the sampling.
    tol : float
        Length tolerance.
    allowed : (k, e) bool, optional
        The edges that may block each target (default: all); the rest are ignored for it.

    Returns
    -------
    seen, clear : (k,) bool
        Some point of the source sees some point of the target; and, among those, no vertex
        lies in the hull and no edge crosses it (the target is entirely visible).

    Examples
    --------
    The top of a 4 x 4 box seen from its bottom, then with a wall across the middle:

    >>> j0, j1 = np.array([[4.0, 4.0]]), np.array([[0.0, 4.0]])
    >>> A = np.array([[4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])  # the other walls, from A to B
    >>> B = np.array([[4.0, 4.0], [0.0, 4.0], [0.0, 0.0]])
    >>> W, inside = np.array([[4.0, 4.0], [0.0, 4.0]]), np.zeros((1, 2), dtype=bool)
    >>> seen, clear = visible_targets(0.0, 4.0, j0, j1, A, B, np.array([1]), W, inside, 1e-9)
    >>> seen.tolist(), clear.tolist()
    ([True], [True])
    >>> A, B = np.vstack([A, [[-1.0, 2.0]]]), np.vstack([B, [[5.0, 2.0]]])
    >>> visible_targets(0.0, 4.0, j0, j1, A, B, np.array([1]), W, inside, 1e-9)[0].tolist()
    [False]
    """
    inh = inside if isinstance(inside, tuple) else np.nonzero(inside)
    k = len(j0)
    x_lo, x_hi = per_row(x_lo, k), per_row(x_hi, k)
    if _native.AVAILABLE and _FUSED:
        # The steps before the sampling as one compiled loop, reading each step's rows
        # through their indices instead of copies of them.
        M = _SIGHT_MARGIN * tol
        seen, clear, rows = _native.visible_rows(
            x_lo, x_hi, j0, j1, A, B, own, allowed, inh[0], tol, _SIDE_BAND, _SIDE_BINS,
            _SIGHTLINES if _SIGHTLINE_FIRST else (), M, _SIGHT_BAND,
            4 * M / np.sin(_SIGHT_BAND), _SIGHT_BINS, _SEPARATION_FIRST)
    else:
        seen, clear, rows = _before_sampling(x_lo, x_hi, j0, j1, A, B, own, inh, tol, allowed)
    if len(rows):
        seen[rows] = _visibility_sampled(W, A, B, own[rows], j0.take(rows, axis=0),
                                         j1.take(rows, axis=0), _pair_rows(inh, rows, k),
                                         x_lo[rows], x_hi[rows], tol,
                                         None if allowed is None else allowed.take(rows, axis=0))
    return seen, clear


def _before_sampling(x_lo, x_hi, j0, j1, A, B, own, inh, tol, allowed):
    """:func:`visible_targets`' steps before its sampled test, one call each: (seen, clear,
    the rows left for the sampled test). ``synth._native.visible_rows`` is their loop."""
    k = len(j0)

    def al(r):  # the allowed edges of rows r
        return None if allowed is None else allowed.take(r, axis=0)

    def rows_of(P, r):  # P[r] for (k, 2) P: take is ten times faster
        return P.take(r, axis=0)
    seen = np.zeros(k, dtype=bool)
    clear = np.zeros(k, dtype=bool)
    todo = np.ones(k, dtype=bool)
    has = np.zeros(k, dtype=bool)
    has[inh[0]] = True
    empty = np.nonzero(~has)[0]
    if len(empty):
        blocked, clr = _sides_crossed(A, B, own[empty], x_lo[empty], x_hi[empty],
                                      rows_of(j0, empty), rows_of(j1, empty), tol, al(empty))
        clear[empty[clr]] = seen[empty[clr]] = True
        todo[empty[clr | blocked]] = False
    rows = np.nonzero(todo)[0]
    if len(rows) and _SIGHTLINE_FIRST:
        # Most sampled targets are visible, and one wide-open sightline proves it: the sampled
        # test (several sorts of angular intervals per target) is left to the rest.
        for f, g in _SIGHTLINES:
            sure = _sightline_clear(A, B, own[rows], x_lo[rows], x_hi[rows], rows_of(j0, rows),
                                    rows_of(j1, rows), tol, f, g, al(rows))
            seen[rows[sure]] = True
            rows = rows[~sure]
            if not len(rows):
                break
    if len(rows) and _SEPARATION_FIRST:
        # Most of the rest are hidden, and one edge across both connecting sides proves it:
        # it cuts the hull between s and j, so every sightline crosses it.
        cut = _separated(A, B, own[rows], x_lo[rows], x_hi[rows], rows_of(j0, rows),
                         rows_of(j1, rows), tol, al(rows))
        rows = rows[~cut]
    return seen, clear, rows


def angular_knots(vertices: np.ndarray, origins: np.ndarray, tangents: np.ndarray,
                  tol: float) -> np.ndarray:
    """The events of an angular sweep from boundary points: per point, 0, the sorted
    directions (radians from the tangent) toward the vertices strictly left of it (π for
    the others), and π. Between two consecutive knots the first edge hit is constant.

    Examples
    --------
    >>> angular_knots(np.array([[1.0, 1.0], [-1.0, 1.0]]), np.zeros((1, 2)),
    ...               np.array([[1.0, 0.0]]), 1e-9).round(4).tolist()
    [[0.0, 0.7854, 2.3562, 3.1416]]
    """
    k = len(origins)
    out = np.empty((k, len(vertices) + 2))
    for c0 in range(0, k, _SWEEP_ROWS):
        out[c0 : c0 + _SWEEP_ROWS] = _sweep_rows(vertices, origins[c0 : c0 + _SWEEP_ROWS],
                                                 tangents[c0 : c0 + _SWEEP_ROWS], tol)[0]
    return out


def _sweep_rows(vertices, origins, tangents, tol, *, order=False):
    """:func:`angular_knots` of a few points (the (k, n) temporaries stay in cache: at 4096
    points they cost ten times more, in page faults), and optionally the vertex behind
    each knot (``order[:, j - 1]`` is knot j's) and each point's distance to its nearest
    vertex."""
    rel = vertices[None] - origins[:, None]
    x = rel[..., 0] * tangents[:, None, 0] + rel[..., 1] * tangents[:, None, 1]
    y = rel[..., 1] * tangents[:, None, 0] - rel[..., 0] * tangents[:, None, 1]
    ang = np.where(y > tol, np.arctan2(y, x), np.pi)
    k = len(origins)
    if order:
        idx = np.argsort(ang, axis=1)
        ang = np.take_along_axis(ang, idx, axis=1)
        near = np.sqrt(np.min(x * x + y * y, axis=1, initial=np.inf))
    else:
        ang.sort(axis=1)
        idx = near = None
    knots = np.concatenate([np.zeros((k, 1)), ang, np.full((k, 1), np.pi)], axis=1)
    return knots, idx, near


def seen_edges(env, origins: np.ndarray, tangents: np.ndarray, *, exclude: np.ndarray,
               chunk: int = _SWEEP_BLOCK, map_blocks=None) -> sparse.csr_matrix:
    """Original edges seen from boundary points, by one ray per angular gap (a sweep).

    From a point, the first edge hit is constant between consecutive directions toward
    vertices (the events of an angular sweep), so one ray through the middle of every gap
    of the free half-plane (left of the tangent) finds every edge seen over an open range
    of directions. A contact at a vertex counts for both edges that meet there.

    Most gaps' rays are not shot, yet the answer is that of every gap's ray (which
    :func:`_seen_edges_reference` shoots): from a ray that meets an edge's interior, the
    next gap's ray provably meets the same edge while the vertices between them lie
    behind it, or the nearest edge at the one vertex between them (:func:`_sweep_block`);
    the gaps no rule decides are shot. On the warehouse map about 6 % of the rays are (3.3 %
    by the compiled loop, which decides each gap from the one before).

    Parameters
    ----------
    env : Environment
    origins, tangents : (k, 2) float
        Boundary points and the unit direction of the boundary there (free space left).
    exclude : (k,) int
        The edge each point lies on (never reported).
    chunk : int
        Points swept together (memory only).
    map_blocks : callable, optional
        ``map_blocks(fn, ctx, items)`` returns ``[fn(ctx, item) for item in items]``, in
        order (the graph's worker pool passes its own; each block is swept on its own, so
        the answer does not depend on where).

    Returns
    -------
    scipy.sparse.csr_matrix of bool, shape (k, n_edges)

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> t = np.array([[1.0, 0.0]])
    >>> seen_edges(env, np.array([[50.0, 0.0]]), t, exclude=np.array([0])).indices.tolist()
    [1, 2, 3]
    """
    origins = np.asarray(origins, dtype=float)
    tangents = np.asarray(tangents, dtype=float)
    exclude = np.broadcast_to(np.asarray(exclude), (len(origins),))
    near = _near_other_edge(env, origins, exclude, _NEAR_EDGE * env.tolerance)
    ctx = (env, origins, tangents, exclude, ~near)
    starts = list(range(0, len(origins), chunk))
    spans = [(c0, min(c0 + chunk, len(origins))) for c0 in starts]
    if map_blocks is None:
        found = [_sweep_span(ctx, sp) for sp in spans]
    else:
        found = map_blocks(_sweep_span, ctx, spans)
    rows_all = [c0 + r for c0, (r, _e) in zip(starts, found, strict=True)]
    cols_all = [e for _r, e in found]
    rows = np.concatenate(rows_all) if rows_all else np.zeros(0, dtype=np.int64)
    cols = np.concatenate(cols_all) if cols_all else np.zeros(0, dtype=np.int64)
    out = sparse.csr_matrix((np.ones(len(rows), dtype=bool), (rows, cols)),
                            shape=(len(origins), env.n_edges))
    out.sum_duplicates()
    return out


def _sweep_span(ctx, span):
    """One block of :func:`seen_edges`' points (its rounds of rays are shot together)."""
    env, origins, tangents, exclude, may_infer = ctx
    sl = slice(*span)
    return _sweep_block(env, origins[sl], tangents[sl], exclude[sl], may_infer[sl])


def _near_other_edge(env, origins, exclude, dist):
    """Points within ``dist`` of an edge other than their own: the sweep's shortcut is
    argued for points that no other edge passes close to."""
    near = np.zeros(len(origins), dtype=bool)
    if not len(origins):
        return near
    lines = shapely.linestrings(np.stack([env.edge_start, env.edge_end], axis=1))
    ok = np.isfinite(origins).all(axis=1)
    p, e = shapely.STRtree(lines).query(shapely.points(origins[ok]), predicate="dwithin",
                                        distance=dist)
    p = np.flatnonzero(ok)[p]
    near[p[e != exclude[p]]] = True
    near |= ~ok
    return near


def _sweep_block(env, o, t, excl, may_infer, *, detail=False):
    """The (point, edge) pairs that :func:`_seen_edges_reference` finds for these points,
    shooting only some of its rays.

    Every gap's ray is the reference's (same directions, bit for bit). Some are shot: every
    ``_SEED_STRIDE``-th gap of a point, its last, and every gap the rules below cannot
    decide. The others' answers are proved to be what ``ray_shoot`` would answer, from a
    neighbouring gap's ray R' (shot or itself decided) that meets an edge e more than
    3 tol inside its ends. For a gap's ray R, let the cone be the directions between R'
    and R, and the cluster the knots between their two gaps (the vertices in the cone).
    Conditions every rule needs (tol is the length tolerance, |R| = 1):

    a. no edge but the point's own (the excluded one, which ray_shoot passes through)
       within ``_NEAR_EDGE`` tol of the point;
    b. ρ sin θ > 8 tol for R and R' (ρ: the point's nearest vertex, θ: the ray's angle to
       the tangent): a vertex not left of the point (y <= tol) within 3 tol of such a
       ray's line lies nearer than ρ, so there is none, and none lies in the cone;
    c. ρ sin(h) > 3 tol, h the half-width of R's gap less ``_ANG_ROUND`` for the rounding
       of the angles: the knots around the gap, and so every vertex ahead, lie more than
       3 tol off R's line (no vertex contact; R crosses every edge it meets by that much,
       more than 3 tol from its ends, and more than 8 tol ahead by a).

    Rule 1 (the answer stays e): every cluster vertex lies beyond e's line, and the point
    before it, by more than tol. An edge s crossing R before e then has no endpoint in
    the cone (the cone's vertices are the cluster's), so it crosses R' too, beyond e (R'
    met e first; not within rounding of e, which a valid environment's features rule
    out, nor within 2 tol of the point, by a) — and so it crosses e inside the cone: not
    in a valid environment.

    Rule 2 (one vertex w in the cluster): the answer is the nearest of e and w's two edges
    that R crosses, when R crosses each clearly or clearly misses it, the nearest leads the
    next by more than 3 tol, none is the excluded edge, and the boundary followed from R'
    along e (and on through w when w ends e) leaves the cone through R. An edge s crossing
    R before that is not incident to w, so it has no endpoint in the cone, crosses R'
    beyond e, and must cross that boundary chain between its two exits: not in a valid
    environment.

    Either way the answer is met inside its edge, so it also serves as R' for the next.

    Where ``synth._kernels`` is built, a compiled loop decides the gaps instead
    (:func:`_sweep_gaps_native`): one point after the other, each gap from the one before
    by the same rules, else shot. The answers are the same, every gap's ray's; which gaps
    are shot differs (``detail`` reports the loop's).
    """
    tol = env.tolerance
    V = env.vertices
    nv = len(V)
    L = env.edge_length
    ax_, ay_ = np.ascontiguousarray(env.edge_start.T)
    bx_, by_ = np.ascontiguousarray(env.edge_end.T)
    vx_, vy_ = np.ascontiguousarray(V.T)
    P = len(o)
    empty = np.zeros(0, dtype=np.int64)
    if P == 0:
        return (empty, empty, {}) if detail else (empty, empty)
    if _native.AVAILABLE:  # the gaps as the compiled sort finds them, without the knots
        r, c, lo, hi, order, rho = _native.sweep_gaps_of(V, o, t, tol)
    else:
        parts = [_sweep_rows(V, o[c0 : c0 + _SWEEP_ROWS], t[c0 : c0 + _SWEEP_ROWS], tol,
                             order=True) for c0 in range(0, P, _SWEEP_ROWS)]
        knots, order, rho = (np.concatenate(z) for z in zip(*parts, strict=True))
        gap = (knots[:, 1:] - knots[:, :-1]) > 1e-13
        f = np.flatnonzero(gap)
        r = f // (nv + 1)
        c = f - r * (nv + 1)
        kf = knots.ravel()
        lo, hi = kf.take(f + r), kf.take(f + r + 1)
    G = len(r)
    if G == 0:
        return (empty, empty, {}) if detail else (empty, empty)
    mid = 0.5 * (lo + hi)
    txy, oxy = np.ascontiguousarray(t.T), np.ascontiguousarray(o.T)

    def directions(rj, mj):  # the reference's directions (operation for operation)
        cs, sn = np.cos(mj), np.sin(mj)
        tx, ty = txy[0].take(rj), txy[1].take(rj)
        return cs * tx + sn * -ty, cs * ty + sn * tx

    def rays(j):  # origins and directions of gaps j
        rj = r.take(j)
        return oxy[0].take(rj), oxy[1].take(rj), *directions(rj, mid.take(j))

    # rho sin(mid) > 8 tol and rho sin(half) > 3 tol, as angle thresholds per point (a
    # little above the arcsine, so rounding only refuses more).
    may = may_infer & (np.abs(np.hypot(t[:, 0], t[:, 1]) - 1.0) < 1e-9) & (rho > 8 * tol)
    with np.errstate(divide="ignore", invalid="ignore"):
        a_lead = np.arcsin(np.minimum(8 * tol / rho, 1.0)) * (1 + 1e-9) + 1e-15
        a_wide = np.arcsin(np.minimum(3 * tol / rho, 1.0)) * (1 + 1e-9) + 1e-15 + _ANG_ROUND
    al = a_lead.take(r)
    lead = (mid > al) & (mid < np.pi - al) & may.take(r)
    wide = lead & (0.5 * (hi - lo) > a_wide.take(r))
    order_f = order.ravel()

    # Per gap, the knots before the next gap and the vertex of the first of them.
    ncl = np.append(c[1:] - c[:-1], 0)
    wv = order_f.take(r * nv + np.minimum(c, nv - 1))

    def lines(e, p):  # per seed edge e (seen from point p): its line, o's side positive
        ex_, ey_ = ax_.take(e), ay_.take(e)
        ux, uy = bx_.take(e) - ex_, by_.take(e) - ey_
        so = ux * (oxy[1].take(p) - ey_) - uy * (oxy[0].take(p) - ex_)
        m = tol * L.take(e)
        sg = np.where(so < 0, -1.0, 1.0)
        return ex_, ey_, ux * sg, uy * sg, m, np.abs(so) > m

    def behind(j0, k, ln):  # test 3: the knots between gaps j0 and j0 + 1 lie beyond
        # line ln[k] (by more than tol, the point more than tol before it)
        ex_, ey_, ux, uy, m, far = ln

        def beyond(w, k):
            sw = (ux.take(k) * (vy_.take(w) - ey_.take(k))
                  - uy.take(k) * (vx_.take(w) - ex_.take(k)))
            return (sw < -m.take(k)) & far.take(k)

        n = ncl.take(j0)
        one = n == 1
        ok = np.zeros(len(j0), dtype=bool)
        ok[one] = beyond(wv.take(j0[one]), k[one])
        more = np.flatnonzero(~one)
        if len(more):  # several knots between the gaps: all must lie beyond
            jm, nm = j0.take(more), n.take(more)
            rep = np.repeat(np.arange(len(more)), nm)
            kn = np.repeat(c.take(jm) + 1 - (np.cumsum(nm) - nm), nm) + np.arange(int(nm.sum()))
            w = order_f.take(r.take(jm).take(rep) * nv + kn - 1)
            bad = ~beyond(w, k.take(more).take(rep))
            ok[more] = np.bincount(rep[bad], minlength=len(more)) == 0
        return ok

    nxt, prv = env.edge_next, env.edge_prev
    if _native.AVAILABLE and tol > 0:
        out = _sweep_gaps_native(env, o, t, excl, (r, c, mid, lead, wide, ncl, wv), order_f,
                                 directions)
        if detail:
            return out[0], out[1], {"r": r, "c": c, "edge": out[2], "shot": out[3],
                                    "rounds": 1}
        return out[0], out[1]

    def step(jt, es, fwd):
        """The answers of gaps jt's rays from their neighbours' (es, met inside, before
        them if fwd, else after) when one vertex w lies between the two gaps: the nearest
        of es and w's two edges that the ray crosses, if es's chain through w leaves the
        sector between the two rays through the ray's side (the proof of _sweep_block)."""
        jl = jt - 1 if fwd else jt
        pr = r.take(jt)
        ok = wide.take(jt) & (ncl.take(jl) == 1)
        w = wv.take(jl)
        at_start, at_end = w == es, w == nxt.take(es)
        chain = at_start | at_end
        far = np.where(at_start, prv.take(w), nxt.take(w))   # the chain's next vertex
        # It must lie beyond the ray, left of the point (its direction as _sweep_rows
        # computes it; the margins only refuse more).
        fx, fy = vx_.take(far) - oxy[0].take(pr), vy_.take(far) - oxy[1].take(pr)
        tx, ty = txy[0].take(pr), txy[1].take(pr)
        x, y = fx * tx + fy * ty, fy * tx - fx * ty
        ang = np.arctan2(y, x) - mid.take(jt)
        beyond = (y > 2 * tol) & ((ang > _ANG_ROUND) if fwd else (ang < -_ANG_ROUND))
        ok &= ~chain | beyond
        cand = np.stack([es, w, prv.take(w)])
        pox, poy, pdx, pdy = rays(jt)
        ax, ay = ax_.take(cand) - pox, ay_.take(cand) - poy
        bx, by = bx_.take(cand) - pox, by_.take(cand) - poy
        ca, cb = pdx * ay - pdy * ax, pdx * by - pdy * bx
        ala, alb = pdx * ax + pdy * ay, pdx * bx + pdy * by
        m = 3 * tol
        strad = ((ca > m) & (cb < -m)) | ((ca < -m) & (cb > m))
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(strad, ca / (ca - cb), 0.0)
        alc = ala + u * (alb - ala)
        at = u * L.take(cand)
        hit = strad & (alc > m) & (at > m) & (at < L.take(cand) - m)
        miss = (((ca > m) & (cb > m)) | ((ca < -m) & (cb < -m)) | ((ala < -m) & (alb < -m))
                | (strad & (alc < -m)))
        dup = np.zeros_like(hit)
        dup[1:] = cand[1:] == es
        # ray_shoot passes through the excluded edge's interior: no shortcut near it.
        ok &= (cand != excl.take(pr)).all(axis=0)
        ok &= (hit | miss | dup).all(axis=0)
        key = np.where(hit & ~dup, alc, np.inf)
        best = np.argmin(key, axis=0)
        k = np.arange(len(jt))
        kb = key[best, k]
        key[best, k] = np.inf
        ok &= (kb < np.inf) & (key.min(axis=0) > kb + m)
        # The chain's exit must be among the hits: es itself, or w's next edge on a chain.
        ok &= np.where(chain, hit[1] | hit[2], hit[0])
        return ok, cand[best, k]

    first = np.searchsorted(r, np.arange(P))
    last = np.append(r[1:] != r[:-1], True)
    shoot = ((np.arange(G) - first.take(r)) % _SEED_STRIDE == 0) | last | ~wide
    det = np.zeros(G, dtype=bool)
    src = np.zeros(G, dtype=bool)  # known to meet an edge's interior, usable as R'
    ge = np.full(G, -1, dtype=np.int64)
    was_shot = np.zeros(G, dtype=bool)
    rows_out, cols_out = [], []
    rounds = 0

    def runs(U):  # maximal runs of undecided gaps of one point: starts, ids, ends
        ru = r.take(U)
        brk = np.concatenate([[True], (np.diff(U) != 1) | (ru[1:] != ru[:-1])])
        st = np.flatnonzero(brk)
        return st, np.cumsum(brk) - 1, np.append(st[1:], len(U)) - 1

    while True:
        rounds += 1
        j = np.flatnonzero(shoot)
        was_shot[j] = True
        rj = r.take(j)
        _, _, jdx, jdy = rays(j)
        got, e, pos, rs, cs = _shoot_gaps(env, o, excl, rj, np.column_stack([jdx, jdy]))
        jg = j[got]
        rows_out += rs
        cols_out += cs
        det[j] = True
        ge[jg] = e
        src[jg] = (pos > 3 * tol) & (pos < L[e] - 3 * tol) & lead[jg]
        # Passes driven by the gaps decided last (the others' neighbours were tried from
        # them already): from each, along its point's undecided gaps both ways, rule 1
        # while it holds (at most _WINDOW gaps a pass), then rule 2 at the first failure.
        fresh = jg[src[jg]]
        steps = np.arange(1, _WINDOW + 1)
        for _ in range(_STEP_ROUNDS):
            if not len(fresh):
                break
            ln = lines(ge.take(fresh), r.take(fresh))
            nxt_fresh = []
            for way in (1, -1):
                # The first and last gap of every point were shot, so a run of undecided
                # gaps never leaves its point (nor the arrays: cc only clips beyond them).
                cc = np.clip(fresh[:, None] + way * steps, 0, G - 1)   # (F, W)
                ok = np.logical_and.accumulate(~det.take(cc), axis=1)  # contiguous, undecided
                good = ok & wide.take(cc)
                fi, ci = np.nonzero(good)
                if len(fi):
                    jj = cc[fi, ci]
                    good[fi, ci] = behind(jj - 1 if way > 0 else jj, fi, ln)
                good = np.logical_and.accumulate(good, axis=1)
                k = good.sum(axis=1)                                    # gaps inferred
                fi, ci = np.nonzero(good)
                jj = cc[fi, ci]
                det[jj] = src[jj] = True
                ge[jj] = ge.take(fresh.take(fi))
                full = k == _WINDOW
                if full.any():                                          # go on next pass
                    nxt_fresh.append(cc[full, -1])
                # Rule 2 at the first gap that failed rule 1.
                at = np.flatnonzero(~full)
                at = at[ok[at, k[at]]]
                if len(at):
                    jt = cc[at, k[at]]
                    good2, f = step(jt, ge.take(fresh.take(at)), way > 0)
                    jt, f = jt[good2], f[good2]
                    det[jt] = src[jt] = True
                    ge[jt] = f
                    rows_out.append(r.take(jt))
                    cols_out.append(f)
                    nxt_fresh.append(jt)
            fresh = np.unique(np.concatenate(nxt_fresh)) if nxt_fresh else np.zeros(0, int)
        U = np.flatnonzero(~det)
        if not len(U):
            break
        st, _, en = runs(U)
        shoot = np.zeros(G, dtype=bool)
        shoot[U[st]] = shoot[U[en]] = True
        shoot[U[(st + en) // 2]] = True
    rows = np.concatenate(rows_out)
    cols = np.concatenate(cols_out)
    if detail:
        return rows, cols, {"r": r, "c": c, "edge": ge, "shot": was_shot, "rounds": rounds}
    return rows, cols


def _sweep_gaps_native(env, o, t, excl, gaps, order_f, directions):
    """_sweep_block's decisions by the compiled gap loop (``_kernels.c: sweep_gaps``): one
    point after the other, each gap from the one before by the same rules, else shot; the
    few shots that need exact side decisions are shot here. Returns (rows, cols, the edge
    of every gap, whether it was shot). ``directions(points, angles)``: _sweep_block's
    rays' directions."""
    tol = env.tolerance
    G = len(gaps[0])
    if _native.libm_trig():
        # The loop makes a gap's ray itself where it needs one (the same expressions and
        # bits): most gaps (97 % on the warehouse) are decided by the rules without it.
        dx = dy = None
    else:
        # Every gap's ray, a cache-sized piece at a time: at once, its (G,) temporaries are
        # fresh memory, and faulting that in cost eight times the arithmetic.
        dx, dy = np.empty(G), np.empty(G)
        for k0 in range(0, G, 1 << 15):
            k1 = min(G, k0 + (1 << 15))
            dx[k0:k1], dy[k0:k1] = directions(gaps[0][k0:k1], gaps[2][k0:k1])
    nxt = np.ascontiguousarray(env.edge_next, dtype=np.int64)
    b, g = _prepared(env.edge_start.tobytes(), env.edge_end.tobytes(), nxt.tobytes(),
                     float(tol), None)
    V = env.vertices
    edges = (env.edge_start[:, 0], env.edge_start[:, 1], env.edge_end[:, 0], env.edge_end[:, 1],
             env.edge_length, env.edge_next, env.edge_prev, V[:, 0], V[:, 1])
    rows, cols, ge, shot, later = _native.sweep_gaps(
        (*gaps, dx, dy), order_f, len(V), np.column_stack([o, t]), excl, edges, g, b, tol,
        (_ERR, _TINY), _ANG_ROUND)
    if len(later):
        if dx is None:
            d = directions(gaps[0].take(later), gaps[2].take(later))
        else:
            d = dx.take(later), dy.take(later)
        got, e, _, rs, cs = _shoot_gaps(env, o, excl, gaps[0].take(later), np.column_stack(d))
        ge[later[got]] = e
        rows, cols = np.concatenate([rows, *rs]), np.concatenate([cols, *cs])
    return rows, cols, ge, shot


def _shoot_gaps(env, o, excl, rj, d):
    """Shoot gaps' rays (from points ``rj`` in directions ``d``): which hit, the edges and
    positions of the hits, and the (point, edge) pairs they give as lists of rows and of
    columns (a hit within 2 tol of an edge's end counts for the edge there too)."""
    tol = env.tolerance
    hits = ray_shoot(env.edge_start, env.edge_end, o[rj], d, next_index=env.edge_next,
                     exclude=excl[rj], tol=tol)
    e, pos = hits.segment, hits.position
    got = e >= 0
    rj, e, pos = rj[got], e[got], pos[got]
    at0 = pos <= 2 * tol
    at1 = pos >= env.edge_length[e] - 2 * tol
    return (got, e, pos, [rj, rj[at0], rj[at1]],
            [e, env.edge_prev[e[at0]], env.edge_next[e[at1]]])


def facing(part: Partition, i: int, rest: np.ndarray, tol: float) -> np.ndarray:
    """Targets among ``rest`` that segment i faces and that face it (both have a point on
    the other's free side): a necessary condition for an arc, as one cheap array test.

    The graph build's first filter, and the size estimate's (:mod:`synth.graph_size`).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> part = partition(load_environment("square"))
    >>> facing(part, 0, np.arange(part.n_segments), part.env.tolerance).tolist()
    [1, 2, 3]
    """
    a, b = part.seg_start, part.seg_end
    d = b[i] - a[i]
    dj = b[rest] - a[rest]

    def left(p0, dv, q):  # q strictly left of the line p0 + t dv, scaled by |dv|
        return dv[..., 0] * (q[..., 1] - p0[..., 1]) - dv[..., 1] * (q[..., 0] - p0[..., 0])

    lj = np.hypot(dj[:, 0], dj[:, 1])
    j_above = np.maximum(left(a[i], d, a[rest]), left(a[i], d, b[rest])) > tol * np.hypot(*d)
    i_above = np.maximum(left(a[rest], dj, a[i]), left(a[rest], dj, b[i])) > tol * lj
    return rest[j_above & i_above & (part.seg_edge[rest] != part.seg_edge[i])]


def candidate_pairs(part, map_blocks=None) -> sparse.csr_matrix:
    """Segment pairs that may see each other: a superset of the arcs, found by a sweep.

    After Algorithm 1 every point of an open segment sees the same set of original edges
    (paper §4), so segment i can see segment j only if the midpoint of i sees j's original
    edge and the midpoint of j sees i's (:func:`seen_edges`). The cost follows the visible
    edges, not the pairs; the exact test (:func:`visible_targets`) then runs only on these.

    Parameters
    ----------
    part : Partition
    map_blocks : callable, optional
        Where the sweep's blocks run (:func:`seen_edges`).

    Returns
    -------
    scipy.sparse.csr_matrix of bool, shape (m, m), symmetric

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> candidate_pairs(partition(load_environment("square"))).nnz
    12
    """
    env = part.env
    d = part.seg_end - part.seg_start
    t = d / part.seg_length[:, None]
    mid = 0.5 * (part.seg_start + part.seg_end)
    A = seen_edges(env, mid, t, exclude=np.asarray(part.seg_edge), map_blocks=map_blocks)
    return _mutual_pairs(A, np.asarray(part.seg_edge), env.n_edges)


def _mutual_pairs(A: sparse.csr_matrix, seg_edge: np.ndarray, n_edges: int
                  ) -> sparse.csr_matrix:
    """Pairs (i, j) with A[i, edge of j] and A[j, edge of i], as a CSR matrix.

    Grouped by edge pairs: the (i, f) entries of A with i on edge e are the segments of e
    that see f, so row i's pairs are, for every f it sees, the segments of f that see e
    (one block of A's entries sorted by (edge, seen edge)). A product with the
    segment-of-edge matrix and a transposed copy built the same matrix three times slower.
    """
    m = len(seg_edge)
    A = A.tocsr()
    A.sum_duplicates()
    ai = np.repeat(np.arange(m), np.diff(A.indptr))
    af = A.indices.astype(np.int64)
    ae = seg_edge[ai].astype(np.int64)
    key = ae * n_edges + af
    srt = np.argsort(key, kind="stable")          # (edge, seen edge), then segment id
    skey, seg = key[srt], ai[srt]
    want = af * n_edges + ae                      # the block of the segments that see back
    lo = np.searchsorted(skey, want, side="left")
    cnt = np.searchsorted(skey, want, side="right") - lo
    total = int(cnt.sum())
    idx_t = np.int32 if max(total, m) < np.iinfo(np.int32).max else np.int64
    indptr = np.zeros(m + 1, dtype=idx_t)
    np.cumsum(np.bincount(ai, weights=cnt, minlength=m).astype(idx_t), out=indptr[1:])
    # The output (tens of millions of ids) is written piece by piece: fresh temporaries
    # that long cost more in page faults than the arithmetic.
    indices = np.empty(total, dtype=idx_t)
    seg = seg.astype(idx_t)
    ends = np.cumsum(cnt)
    step = 1 << 20
    k0 = 0
    while k0 < len(cnt):
        k1 = max(k0 + 1, int(np.searchsorted(ends, ends[k0] - cnt[k0] + step)))
        c, first = cnt[k0:k1], ends[k0] - cnt[k0]
        n = int(ends[k1 - 1] - first)
        at = np.repeat(lo[k0:k1] - (np.cumsum(c) - c), c)
        at += np.arange(n)
        indices[first : first + n] = seg.take(at)
        k0 = k1
    out = sparse.csr_matrix((np.ones(total, dtype=bool), indices, indptr),
                            shape=(m, m))
    # A row's blocks come by increasing seen edge, each by increasing segment id: sorted
    # when segment ids increase with their edge (the partition's numbering), else sort.
    if not (np.diff(seg_edge) >= 0).all():
        out.has_sorted_indices = False
        out.sort_indices()
    return out


#: Half-width (radians) of the angular band around a sightline's line inside which
#: :func:`_sides_crossed` hands an edge to the exact test. An edge outside the band has both
#: endpoints at least this far (in angle, seen from the side's foot) on one side of the line,
#: where the exact test's cross products, rounded to a few ulps, cannot change sign.
_SIDE_BAND = 1e-8
#: Angular bins (over the lines' directions, [0, π)) per foot point of :func:`_sides_crossed`.
_SIDE_BINS = 256
#: The band of :func:`_sightline_clear`'s cull (radians): wide, as its margin is a distance.
_SIGHT_BAND = 1 / 32
#: The compiled sightline cull's bins per foot (any number gives the same answers): a
#: sightline's foot serves few rows, and with its wide band fewer bins cost less to fill
#: than they add to the scans (cachegrind, captured warehouse calls: 4.5 % fewer
#: instructions in visible_rows at 64 than at 256).
_SIGHT_BINS = 64
#: Below this many (side, target, edge) triples the dense tests are cheaper than the bins.
_SIDE_DENSE_MAX = 1 << 15


def _band_pairs(A, B, px, qx, qy, band: float, near: float = 0.0):
    """The (row, edge) pairs whose edge comes near row's line: seen from the row's foot
    (px, 0), some direction toward the edge lies within ``band`` radians of the line through
    the foot and (qx, qy) (either way along it), or the edge passes within ``near`` of the
    foot. Every other edge lies on one side of that line, each endpoint at least ``band``
    (in angle) and, with ``near``, ``near · sin(band)`` (in distance) away from it.

    Output-sensitive: per distinct foot, each edge's directions (an arc of line directions,
    mod π) are put into angular bins, and each row reads its line's bin. The directions
    come from the same rounded vectors (edge end minus foot, and far end minus foot) as the
    callers' cross products, so the angles bound those products' signs.
    """
    # The feet's runs are the groups (rows come source by source: a few runs; a value seen
    # in two runs makes two groups, which changes no pair).
    new_run = np.concatenate([[True], px[1:] != px[:-1]])
    g_of = np.cumsum(new_run) - 1
    fx = px[new_run]
    G, nb = len(fx), _SIDE_BINS
    w = np.pi / nb
    ax, ay, bx, by = A[:, 0], A[:, 1], B[:, 0], B[:, 1]
    # Each edge's directions from each foot, as an arc of line directions (mod π), widened.
    tha = np.arctan2(ay[None], ax[None] - fx[:, None])
    thb = np.arctan2(by[None], bx[None] - fx[:, None])
    dl = thb - tha
    dl = np.where(dl > np.pi, dl - 2 * np.pi, np.where(dl < -np.pi, dl + 2 * np.pi, dl))
    lo = np.mod(np.where(dl >= 0, tha, thb), np.pi) - band
    span = np.abs(dl) + 2 * band
    b0 = np.floor(lo / w).astype(np.int64)
    nbin = np.floor((lo + span) / w).astype(np.int64) - b0 + 1
    # Arcs near a half turn (the foot on or next to the edge) or over a quarter of the bins
    # go to every row of their foot (bin nb of the group), as do edges near the foot.
    wide = (np.abs(dl) > np.pi - 1e-6) | (nbin > nb // 4)
    if near > 0:
        ex, ey = bx - ax, by - ay
        ll = np.maximum(ex * ex + ey * ey, 1e-300)
        t = np.clip(((fx[:, None] - ax[None]) * ex[None] + (0.0 - ay[None]) * ey[None])
                    / ll[None], 0.0, 1.0)
        dist = np.hypot(ax[None] + t * ex[None] - fx[:, None], ay[None] + t * ey[None])
        wide |= dist < near
    gg, ee = np.nonzero(~wide)
    cnt = nbin[gg, ee]
    first = np.repeat(np.cumsum(cnt) - cnt, cnt)
    bins = np.mod(np.repeat(b0[gg, ee], cnt) + np.arange(len(first)) - first, nb)
    keys = np.concatenate([np.repeat(gg, cnt) * (nb + 1) + bins,
                           np.nonzero(wide)[0] * (nb + 1) + nb])
    vals = np.concatenate([np.repeat(ee, cnt), np.nonzero(wide)[1]])
    vals = vals[np.argsort(keys, kind="stable")]
    start = np.concatenate([[0], np.cumsum(np.bincount(keys, minlength=G * (nb + 1)))])
    phi = np.mod(np.arctan2(qy, qx - px), np.pi)
    own_bin = (phi / w).astype(np.int64) % nb      # phi rounded up to π is direction 0
    rows_all, edges_all = [], []
    for key in (g_of * (nb + 1) + own_bin, g_of * (nb + 1) + nb):
        c = start[key + 1] - start[key]
        rows_all.append(np.repeat(np.arange(len(px)), c))
        edges_all.append(vals[runs(start[key], c)])
    rr, e = np.concatenate(rows_all), np.concatenate(edges_all)
    gr = g_of[rr]
    inside = (np.mod(phi[rr] - lo[gr, e], np.pi) <= span[gr, e]) | wide[gr, e]
    return rr[inside], e[inside]


def _sides_crossed(A, B, jedge, x_lo, x_hi, j0, j1, tol, allowed=None):
    """Edges crossing the hull's connecting sides (x_lo,0)-j1 and (x_hi,0)-j0, per target.

    Returns ``(blocked, clear)``: some edge certainly crosses a side (beyond ``tol``), or no
    edge crosses either side even in exact-zero-tolerance floats.  With no vertex in the hull,
    an edge meeting its interior must cross a side, so ``clear`` means entirely visible and
    ``blocked`` means separated; targets that are neither are decided by sampling.
    ``x_lo``, ``x_hi`` are per target; ``allowed`` (k, e), when given, masks the edges.

    Output-sensitive: only the edges whose directions, seen from a side's foot, come within
    ``_SIDE_BAND`` of the side's line are tested on it (angular bins per foot point); every
    other edge lies robustly on one side of that line, where the dense test
    (:func:`_sides_crossed_dense`, the reference; small inputs go there) finds no straddle
    either, so the answers are the same bit for bit. With :mod:`synth._native`'s loops
    built, every input goes to their compiled form of the binned test.
    """
    k = len(j0)
    if _native.AVAILABLE:
        blocked, touched = _native.sides(0, x_lo, x_hi, j0, j1, A, B, jedge, allowed, tol,
                                         _SIDE_BAND, _SIDE_BINS)
        return blocked, ~touched
    if 2 * k * len(A) <= _SIDE_DENSE_MAX:
        return _sides_crossed_dense(A, B, jedge, x_lo, x_hi, j0, j1, tol, allowed)
    _rr, r, e, P, Qx, Qy, d1, d2 = _straddles(A, B, jedge, x_lo, x_hi, j0, j1, allowed)
    return _crossings(k, d1, d2, A[e, 0], A[e, 1], B[e, 0], B[e, 1], P, Qx, Qy, r, tol)


def _proper_strict(d1, d2, Ax, Ay, Bx, By, P, Qx, Qy, tol):
    """For (side, edge) pairs whose edge straddles the side's line: whether the edge crosses
    the side (``proper``), and beyond ``tol`` on both (``strict``)."""
    d3 = (Bx - Ax) * (0.0 - Ay) - (By - Ay) * (P - Ax)
    d4 = (Bx - Ax) * (Qy - Ay) - (By - Ay) * (Qx - Ax)
    proper = d3 * d4 < 0
    lq = np.hypot(Qx - P, Qy)
    le = np.hypot(Bx - Ax, By - Ay)
    strict = proper & (np.minimum(np.abs(d1), np.abs(d2)) > tol * lq) & (
        np.minimum(np.abs(d3), np.abs(d4)) > tol * le)
    return proper, strict


def _straddles(A, B, jedge, x_lo, x_hi, j0, j1, allowed=None, every: bool = False):
    """The (side, edge) pairs whose edge straddles the side's line, for the connecting sides
    (x_lo,0)-j1 (side rows 0..k-1) and (x_hi,0)-j0 (rows k..2k-1): side rows ``rr``, their
    targets ``r``, edges ``e``, the sides' feet ``P`` and far ends ``(Qx, Qy)``, and the
    edge ends' cross products ``d1``, ``d2``. The pairs tested are those of
    :func:`_band_pairs` (``every``: all), less each target's own edge and those ``allowed``
    masks; the products are the dense test's expressions, operand for operand (same bits).
    """
    k = len(j0)
    px = np.concatenate([x_lo, x_hi])                            # the 2k sides' feet
    Q = np.concatenate([j1, j0])                                 # and their far ends
    if every:
        rr = np.repeat(np.arange(2 * k), len(A))
        e = np.tile(np.arange(len(A)), 2 * k)
    else:
        rr, e = _band_pairs(A, B, px, Q[:, 0], Q[:, 1], _SIDE_BAND)
    ax, ay, bx, by = A[:, 0], A[:, 1], B[:, 0], B[:, 1]
    r = rr % k                                                   # the side's target
    keep = jedge[r] != e
    if allowed is not None:
        keep &= allowed[r, e]
    rr, r, e = rr[keep], r[keep], e[keep]
    P, Qx, Qy = px[rr], Q[rr, 0], Q[rr, 1]
    d1 = (Qx - P) * ay[e] - Qy * (ax[e] - P)
    d2 = (Qx - P) * by[e] - Qy * (bx[e] - P)
    st = np.flatnonzero(d1 * d2 < 0)
    return tuple(v[st] for v in (rr, r, e, P, Qx, Qy, d1, d2))


def _crossings(k, d1, d2, Ax, Ay, Bx, By, P, Qx, Qy, r, tol):
    """The end of :func:`_sides_crossed`: of the (side, edge) pairs whose edge straddles the
    side's line (cross products ``d1``, ``d2``), which cross the side (``touched``) and which
    beyond ``tol`` (``blocked``), gathered per target ``r``."""
    blocked = np.zeros(k, dtype=bool)
    touched = np.zeros(k, dtype=bool)
    if len(r) == 0:
        return blocked, ~touched
    proper, strict = _proper_strict(d1, d2, Ax, Ay, Bx, By, P, Qx, Qy, tol)
    blocked[r[strict]] = True
    touched[r[proper]] = True
    return blocked, ~touched


def _separated(A, B, jedge, x_lo, x_hi, j0, j1, tol, allowed=None):
    """Targets cut off from their source by one edge: an edge that crosses both connecting
    sides of the hull, (x_lo,0)-j1 and (x_hi,0)-j0, beyond ``tol`` (the ``blocked`` test of
    :func:`_sides_crossed`, on each side), where the quadrilateral s0 s1 j0 j1 is convex.
    The convex quadrilateral is then conv(s ∪ j), and that edge's chord between its two
    connecting sides splits it into a part holding s and one holding j (the chord's ends
    are inside the sides, beyond ``tol``), so every sightline from s to j crosses the edge:
    the sampled test finds the target hidden too, with an angular margin of about ``tol``
    over the distance. The pairs tested are :func:`_sides_crossed`'s (its angular bins, or
    every edge on small inputs); the compiled loop (:mod:`synth._native`) tests side 0's
    binned edges and, for those crossing it, side 1 directly (such an edge is in side 1's
    bins too).
    """
    k = len(j0)
    out = np.zeros(k, dtype=bool)
    if k == 0 or len(A) == 0:
        return out
    a, b, c, d = j0[:, 0], j0[:, 1], j1[:, 0], j1[:, 1]
    w = x_hi - x_lo
    convex = ((w * b > 0) & ((a - x_hi) * d - b * (c - x_hi) > 0)        # turns at s1, j0,
              & ((c - a) * (0.0 - b) - (d - b) * (x_lo - a) > 0) & (d * w > 0))  # j1, s0
    if _native.AVAILABLE:
        cut, _ = _native.sides(1, x_lo, x_hi, j0, j1, A, B, jedge, allowed, tol, _SIDE_BAND,
                               _SIDE_BINS)
        return cut & convex
    rr, r, e, P, Qx, Qy, d1, d2 = _straddles(A, B, jedge, x_lo, x_hi, j0, j1, allowed,
                                              every=2 * k * len(A) <= _SIDE_DENSE_MAX)
    # _crossings' strict crossings, kept per (target, edge).
    _proper, strict = _proper_strict(d1, d2, A[e, 0], A[e, 1], B[e, 0], B[e, 1], P, Qx, Qy,
                                     tol)
    key = r[strict] * len(A) + e[strict]
    side0 = rr[strict] < k
    out[np.intersect1d(key[side0], key[~side0]) // len(A)] = True
    return out & convex


def _sides_crossed_dense(A, B, jedge, x_lo, x_hi, j0, j1, tol, allowed=None):
    """:func:`_sides_crossed` against every edge at once (a (2, k, e) test): the reference."""
    k = len(j0)
    # Both sides at once: side 0 runs from (x_lo, 0) to j1, side 1 from (x_hi, 0) to j0.
    if k and x_lo.min() == x_lo.max() and x_hi.min() == x_hi.max():
        px = np.array([x_lo[0], x_hi[0]])[:, None, None]        # one source: (2, 1, 1)
    else:
        px = np.stack([x_lo, x_hi])[:, :, None]                 # per target: (2, k, 1)
    Q = np.stack([j1, j0])[:, :, None, :]                       # (2, k, 1, 2)
    qx, qy = Q[..., 0], Q[..., 1]
    ax, ay, bx, by = A[:, 0], A[:, 1], B[:, 0], B[:, 1]
    # Which edges straddle a side's line (cheap, dense); the rest only on those (sparse).
    d1 = (qx - px) * ay - qy * (ax - px)
    d2 = (qx - px) * by - qy * (bx - px)
    sd, r, e = np.nonzero(d1 * d2 < 0)
    keep = jedge[r] != e
    if allowed is not None:
        keep &= allowed[r, e]
    sd, r, e = sd[keep], r[keep], e[keep]
    P = px[sd, r if px.shape[1] > 1 else 0, 0]
    return _crossings(k, d1[sd, r, e], d2[sd, r, e], ax[e], ay[e], bx[e], by[e], P,
                      qx[sd, r, 0], qy[sd, r, 0], r, tol)


def _sightline_clear(A, B, own, x_lo, x_hi, j0, j1, tol, f=0.5, g=0.5, allowed=None):
    """Targets whose sightline from the source's point at fraction ``f`` (from x_lo) to their
    point at fraction ``g`` (from j0) passes every edge of ``A``/``B`` (but the target's own)
    by more than ``_SIGHT_MARGIN`` tolerances.

    An open sightline with room around it means the target is visible: every point of the
    source near its foot sees it too, so the sampled test, which samples every interval
    between events, finds it. Sufficient tests only (an undecided target is sampled): the
    edge lies beyond the margin on one side of the sightline's line, or before its start or
    past its end along it, or the sightline lies beyond the margin on one side of the edge's
    line. ``x_lo``, ``x_hi`` are per target; ``allowed`` (k, e), when given, masks the edges.

    Only the edges near a sightline's line are tested on it (:func:`_band_pairs`, band
    ``_SIGHT_BAND``): every other one lies beyond the margin on one side of that line, which
    the first sufficient test finds too, so the answers are those of the dense test
    (:func:`_sightline_clear_dense`, the reference; small inputs go there), bit for bit.
    With :mod:`synth._native`'s loops built, every input goes to their compiled form of the
    binned test.
    """
    k = len(j0)
    if k * len(A) <= _SIDE_DENSE_MAX and not _native.AVAILABLE:
        return _sightline_clear_dense(A, B, own, x_lo, x_hi, j0, j1, tol, f, g, allowed)
    M = _SIGHT_MARGIN * tol
    px = np.broadcast_to(x_lo + f * (np.asarray(x_hi) - x_lo), (k,))
    qx, qy = j0[:, 0] + g * (j1[:, 0] - j0[:, 0]), j0[:, 1] + g * (j1[:, 1] - j0[:, 1])
    if _native.AVAILABLE:
        L = np.hypot(qx - px, qy)
        return _native.sightline(px, qx, qy, L, (qx - px) / L, qy / L, A, B, own, allowed, M,
                                 _SIGHT_BAND, 4 * M / np.sin(_SIGHT_BAND), _SIGHT_BINS)
    # An edge outside the band and farther than `near` from the foot has both ends more
    # than 4 M from the sightline's line, on one side.
    r, e = _band_pairs(A, B, px, qx, qy, _SIGHT_BAND, near=4 * M / np.sin(_SIGHT_BAND))
    keep = own[r] != e
    if allowed is not None:
        keep &= allowed[r, e]
    r, e = r[keep], e[keep]
    L = np.hypot(qx - px, qy)
    ux, uy = (qx - px) / L, qy / L
    # The dense test's expressions, operand for operand, on the pairs (same bits).
    ax, ay = A[e, 0] - px[r], A[e, 1]
    bx, by = B[e, 0] - px[r], B[e, 1]
    sa, sb = ux[r] * ay - uy[r] * ax, ux[r] * by - uy[r] * bx
    ta, tb = ux[r] * ax + uy[r] * ay, ux[r] * bx + uy[r] * by
    far = ((np.minimum(sa, sb) > M) | (np.maximum(sa, sb) < -M)
           | (np.maximum(ta, tb) < -M) | (np.minimum(ta, tb) > L[r] + M))
    r, e = r[~far], e[~far]
    if len(r):
        dx, dy = B[e, 0] - A[e, 0], B[e, 1] - A[e, 1]
        le = np.hypot(dx, dy)
        dp = (dx * (0.0 - A[e, 1]) - dy * (px[r] - A[e, 0])) / le
        dq = (dx * (qy[r] - A[e, 1]) - dy * (qx[r] - A[e, 0])) / le
        ok = (np.minimum(dp, dq) > M) | (np.maximum(dp, dq) < -M)
        r = r[~ok]
    sure = np.ones(k, dtype=bool)
    sure[r] = False
    return sure


def _sightline_clear_dense(A, B, own, x_lo, x_hi, j0, j1, tol, f=0.5, g=0.5, allowed=None):
    """:func:`_sightline_clear` against every edge at once (a (k, e) test): the reference."""
    k = len(j0)
    M = _SIGHT_MARGIN * tol
    px = np.broadcast_to(x_lo + f * (np.asarray(x_hi) - x_lo), (k,))
    qx, qy = j0[:, 0] + g * (j1[:, 0] - j0[:, 0]), j0[:, 1] + g * (j1[:, 1] - j0[:, 1])
    L = np.hypot(qx - px, qy)
    ux, uy = ((qx - px) / L)[:, None], (qy / L)[:, None]
    ax, ay = A[None, :, 0] - px[:, None], A[None, :, 1]
    bx, by = B[None, :, 0] - px[:, None], B[None, :, 1]
    sa, sb = ux * ay - uy * ax, ux * by - uy * bx           # across the sightline
    ta, tb = ux * ax + uy * ay, ux * bx + uy * by           # along it, from the source
    far = ((np.minimum(sa, sb) > M) | (np.maximum(sa, sb) < -M)
           | (np.maximum(ta, tb) < -M) | (np.minimum(ta, tb) > L[:, None] + M))
    has = own >= 0
    far[np.nonzero(has)[0], own[has]] = True
    if allowed is not None:
        far |= ~allowed
    r, e = np.nonzero(~far)
    if len(r):
        dx, dy = B[e, 0] - A[e, 0], B[e, 1] - A[e, 1]
        le = np.hypot(dx, dy)
        dp = (dx * (0.0 - A[e, 1]) - dy * (px[r] - A[e, 0])) / le
        dq = (dx * (qy[r] - A[e, 1]) - dy * (qx[r] - A[e, 0])) / le
        ok = (np.minimum(dp, dq) > M) | (np.maximum(dp, dq) < -M)
        far[r[ok], e[ok]] = True
    return far.all(axis=1) if k else np.zeros(0, dtype=bool)


def _pair_rows(pairs, rows, n: int):
    """The (row, column) pairs of ``rows`` (ascending) of an n-row table, the rows numbered
    0, 1, ... in that order (row-major order kept)."""
    if _native.AVAILABLE:
        return _native.pair_rows(pairs, rows, n)
    r, c = pairs
    new = np.full(n, -1, dtype=np.int64)
    new[rows] = np.arange(len(rows))
    nr = new[r]
    k = nr >= 0
    return nr[k], c[k]


def _visibility_sampled(W, A, B, own, j0, j1, inh, x_lo, x_hi, tol, allowed=None):
    """Sample positions between events (p, vertex in hull, endpoint of j): one per interval.

    ``inh``: the (target, vertex) pairs of the vertices in each hull, row-major; ``x_lo``,
    ``x_hi`` are per target; ``allowed`` (k, e), when given, masks the edges."""
    k = len(j0)
    if _native.AVAILABLE:
        return _visibility_sampled_native(W, A, B, own, j0, j1, inh, x_lo, x_hi, tol,
                                          allowed)
    xl, xh = x_lo[:, None], x_hi[:, None]
    # The events: where the lines from each end of j through each vertex in its hull meet
    # the source, per pair (the expressions of a targets x vertices table, element by
    # element), then each row's in increasing order, padded with inf.
    r, c = inh
    vals, vrows = [], []
    wx, wy = W[c, 0], W[c, 1]
    for J in (j0, j1):
        jx, jy = J[r, 0], J[r, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = jx + (wx - jx) * jy / (jy - wy)
        ok = (wy < jy - tol) & (xc > x_lo[r] + tol) & (xc < x_hi[r] - tol)
        vals.append(xc[ok])
        vrows.append(r[ok])
    v, vr = np.concatenate(vals), np.concatenate(vrows)
    srt = np.lexsort((v, vr))
    v, vr = v[srt], vr[srt]
    cnt = np.bincount(vr, minlength=k)
    ncrit = int(cnt.max()) if k else 0
    crit = np.full((k, ncrit), np.inf)
    crit[vr, np.arange(len(vr)) - np.repeat(np.cumsum(cnt) - cnt, cnt)] = v
    knots = np.concatenate([xl, crit, np.full((k, 1), np.inf)], axis=1)
    knots = np.where(np.isfinite(knots), knots, xh)
    mids = 0.5 * (knots[:, :-1] + knots[:, 1:])
    valid = (knots[:, 1:] - knots[:, :-1]) > tol
    valid[:, 0] |= ~valid.any(axis=1)
    st, sc = np.nonzero(valid)
    xs = mids[st, sc]
    Ar, Br, ok = _relevant_edges(A, B, own, x_lo, x_hi, j0, j1, tol, allowed)
    vis = _visible_from(xs, j0[st], j1[st], Ar[st], Br[st], ok[st], tol)
    seen = np.zeros(k, dtype=bool)
    np.logical_or.at(seen, st, vis)
    return seen


def _visibility_sampled_native(W, A, B, own, j0, j1, inh, x_lo, x_hi, tol, allowed):
    """:func:`_visibility_sampled` by the compiled loops: the same samples, the same edges
    kept per row (in edge order, unpadded), the same clipping and the same angles (numpy's
    arctan2, whose bits libm's need not have), then each sample's gaps."""
    k = len(j0)
    st, xs = _native.sample_points(inh, W, j0, j1, x_lo, x_hi, tol)
    eptr, eid = _relevant_mask(A, B, own, x_lo, x_hi, j0, j1, tol, allowed, csr=True)
    ptr, ay, ax, by, bx = _native.sample_clip(st, xs, j0, j1, eptr, eid, A, B)
    ta = np.arctan2(np.maximum(ay, 0.0), ax)
    tb = np.arctan2(np.maximum(by, 0.0), bx)
    th_s = np.arctan2(j0[st, 1], j0[st, 0] - xs)
    th_e = np.arctan2(j1[st, 1], j1[st, 0] - xs)
    seen = np.zeros(k, dtype=bool)
    seen[st[_native.sample_gaps(ptr, ta, tb, th_s, th_e, _ANG_EPS)]] = True
    return seen


def _relevant_edges(A, B, jedge, x_lo, x_hi, j0, j1, tol, allowed=None):
    """Per target, the edges that can meet conv(s ∪ j), gathered into (k, K, 2) arrays.

    An edge is dropped when both its endpoints lie strictly outside one side of the hull
    (below s, beyond j, or — when the quadrilateral s0 s1 j0 j1 is convex — outside one of
    its connecting sides); such an edge cannot block a sightline from s to j.  Returns the
    gathered endpoints and a validity mask (padding is invalid).
    """
    k = len(j0)
    if _native.AVAILABLE:
        return _packed(A, B, _relevant_mask(A, B, jedge, x_lo, x_hi, j0, j1, tol, allowed))
    ax, ay, bx, by = A[None, :, 0], A[None, :, 1], B[None, :, 0], B[None, :, 1]
    drop = np.broadcast_to((ay <= tol) & (by <= tol), (k, len(A))).copy()

    def side(px, py, qx, qy):  # > 0 left of p -> q, per target and edge endpoint
        return ((qx - px)[:, None] * (ay - py[:, None]) - (qy - py)[:, None] * (ax - px[:, None]),
                (qx - px)[:, None] * (by - py[:, None]) - (qy - py)[:, None] * (bx - px[:, None]))

    zx0, zx1, zy = x_lo, x_hi, np.zeros(k)                   # per target
    ga, gb = side(j0[:, 0], j0[:, 1], j1[:, 0], j1[:, 1])   # j's line: > 0 on s's side
    drop |= (ga < 0) & (gb < 0)
    ra, rb = side(zx1, zy, j0[:, 0], j0[:, 1])                # right side s1 -> j0
    la, lb = side(j1[:, 0], j1[:, 1], zx0, zy)                # left side j1 -> s0
    convex = _convex(zx0, zx1, zy, j0, j1)
    drop |= convex & (((ra < 0) & (rb < 0)) | ((la < 0) & (lb < 0)))
    has = jedge >= 0
    drop[np.nonzero(has)[0], jedge[has]] = True
    if allowed is not None:
        drop |= ~allowed
    return _packed(A, B, ~drop)


def _relevant_mask(A, B, jedge, x_lo, x_hi, j0, j1, tol, allowed, csr: bool = False):
    """:func:`_relevant_edges`' (k, e) mask of kept edges, by the compiled loop; with ``csr``
    each row's kept edges instead (ptr, ids: the mask's nonzeros, without the mask). The
    loop computes each row's convexity (:func:`_convex`'s expressions at height 0)."""
    return _native.relevant_edges(A, B, jedge, x_lo, x_hi, j0, j1, tol, allowed, csr=csr)


def _convex(zx0, zx1, zy, j0, j1):
    """Per target (a (k, 1) column): whether s0 s1 j0 j1, s = [zx0, zx1] at height zy, turns
    left or goes straight at every corner (:func:`_relevant_edges`' convexity)."""

    def cross(o, p, q):
        return (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])

    s0, s1 = (zx0, zy), (zx1, zy)
    J0, J1 = (j0[:, 0], j0[:, 1]), (j1[:, 0], j1[:, 1])
    return ((cross(s0, s1, J0) >= 0) & (cross(s1, J0, J1) >= 0) & (cross(J0, J1, s0) >= 0)
            & (cross(J1, s0, s1) >= 0))[:, None]


def _packed(A, B, keep):
    """Each row's kept edges of ``keep`` (k, e) gathered into (k, K, 2) endpoint arrays with
    their validity mask: :func:`_relevant_edges`' answer."""
    k = len(keep)
    cnt = keep.sum(axis=1)
    K = max(int(cnt.max()), 1)
    # Each row's kept edges, in edge order, packed to the left (a scatter, not a sort); the
    # padding stays zero and is marked invalid.
    r, c = keep.nonzero()
    pos = np.arange(len(r)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    Ar, Br = np.zeros((k, K, 2)), np.zeros((k, K, 2))
    ok = np.zeros((k, K), dtype=bool)
    Ar[r, pos], Br[r, pos], ok[r, pos] = A[c], B[c], True
    return Ar, Br, ok


def _visible_from(xs, j0, j1, a, b, keep, tol):
    """Whether open segment j is visible from (x, 0) for each sample (vectorised).

    ``a``, ``b`` (S, K, 2) are the endpoints of the edges that may block sample s, ``keep``
    (S, K) marks the real ones (the rest is padding).
    """
    S = len(xs)
    if S == 0:
        return np.zeros(0, dtype=bool)
    px = xs[:, None]
    th_s = np.arctan2(j0[:, 1], j0[:, 0] - xs)
    th_e = np.arctan2(j1[:, 1], j1[:, 0] - xs)
    d = j1 - j0
    # Clip every edge to y >= 0 and to the near side of j's line, g >= 0.
    keep = keep.copy()

    def clip(a, b, fa, fb):
        both_out = (fa < 0) & (fb < 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            tt = np.where(fa != fb, fa / (fa - fb), 0.0)
        pt = a + tt[..., None] * (b - a)
        a2 = np.where((fa < 0)[..., None], pt, a)
        b2 = np.where((fb < 0)[..., None], pt, b)
        return a2, b2, ~both_out

    a, b, k1 = clip(a, b, a[..., 1], b[..., 1])
    ga = d[:, None, 0] * (a[..., 1] - j0[:, None, 1]) - d[:, None, 1] * (a[..., 0] - j0[:, None, 0])
    gb = d[:, None, 0] * (b[..., 1] - j0[:, None, 1]) - d[:, None, 1] * (b[..., 0] - j0[:, None, 0])
    a, b, k2 = clip(a, b, ga, gb)
    keep &= k1 & k2
    ta = np.arctan2(np.maximum(a[..., 1], 0.0), a[..., 0] - px)
    tb = np.arctan2(np.maximum(b[..., 1], 0.0), b[..., 0] - px)
    lo = np.maximum(np.minimum(ta, tb), th_s[:, None])
    hi = np.minimum(np.maximum(ta, tb), th_e[:, None])
    keep &= hi > lo
    lo = np.where(keep, lo, np.inf)
    hi = np.where(keep, hi, -np.inf)
    order = np.argsort(lo, axis=1)
    flat = order + (np.arange(S) * order.shape[1])[:, None]    # take_along_axis, unwrapped
    lo, hi = lo.ravel()[flat], hi.ravel()[flat]
    reach = np.maximum.accumulate(hi, axis=1)
    before = np.concatenate([th_s[:, None], np.maximum(reach[:, :-1], th_s[:, None])], axis=1)
    gap = ((lo > before + _ANG_EPS) & np.isfinite(lo)).any(axis=1)
    gap |= np.maximum(reach[:, -1], th_s) < th_e - _ANG_EPS
    return gap & (th_e > th_s + _ANG_EPS)


# ------------------------------------------------------- the sweep as first written
def _angular_knots_reference(vertices, origins, tangents, tol):
    """:func:`angular_knots` as first written, all points at once: the reference the tests
    compare it with."""
    rel = vertices[None] - origins[:, None]
    x = rel[..., 0] * tangents[:, None, 0] + rel[..., 1] * tangents[:, None, 1]
    y = rel[..., 1] * tangents[:, None, 0] - rel[..., 0] * tangents[:, None, 1]
    ang = np.sort(np.where(y > tol, np.arctan2(y, x), np.pi), axis=1)
    k = len(origins)
    return np.concatenate([np.zeros((k, 1)), ang, np.full((k, 1), np.pi)], axis=1)


def _seen_edges_reference(env, origins, tangents, *, exclude, chunk=4096):
    """:func:`seen_edges` as first written, one ray shot per angular gap: the reference."""
    tol = env.tolerance
    V = env.vertices
    rows_all, cols_all = [], []
    for c0 in range(0, len(origins), chunk):
        o, t = origins[c0 : c0 + chunk], tangents[c0 : c0 + chunk]
        knots = _angular_knots_reference(V, o, t, tol)
        gap = np.diff(knots, axis=1) > 1e-13
        r, c = np.nonzero(gap)
        mid = 0.5 * (knots[r, c] + knots[r, c + 1])
        cs, sn = np.cos(mid), np.sin(mid)
        d = cs[:, None] * t[r] + sn[:, None] * np.stack([-t[r, 1], t[r, 0]], axis=1)
        hits = ray_shoot(env.edge_start, env.edge_end, o[r], d, next_index=env.edge_next,
                         exclude=exclude[c0 + r], tol=tol)
        e = hits.segment
        got = e >= 0
        r, e, pos = r[got], e[got], hits.position[got]
        at0 = pos <= 2 * tol
        at1 = pos >= env.edge_length[e] - 2 * tol
        rows_all += [c0 + r, c0 + r[at0], c0 + r[at1]]
        cols_all += [e, env.edge_prev[e[at0]], env.edge_next[e[at1]]]
    rows = np.concatenate(rows_all) if rows_all else np.zeros(0, dtype=np.int64)
    cols = np.concatenate(cols_all) if cols_all else np.zeros(0, dtype=np.int64)
    out = sparse.csr_matrix((np.ones(len(rows), dtype=bool), (rows, cols)),
                            shape=(len(origins), env.n_edges))
    out.sum_duplicates()
    return out


def _mutual_pairs_reference(A, seg_edge, n_edges):
    m = len(seg_edge)
    S = sparse.csr_matrix((np.ones(m, dtype=bool), (seg_edge, np.arange(m))),
                          shape=(n_edges, m))
    C = (A.astype(np.int32) @ S.astype(np.int32)) > 0
    return C.multiply(C.T).tocsr()


def _candidate_pairs_reference(part):
    d = part.seg_end - part.seg_start
    t = d / part.seg_length[:, None]
    mid = 0.5 * (part.seg_start + part.seg_end)
    A = _seen_edges_reference(part.env, mid, t, exclude=np.asarray(part.seg_edge))
    return _mutual_pairs_reference(A, np.asarray(part.seg_edge), part.env.n_edges)
