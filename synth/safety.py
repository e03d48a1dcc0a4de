"""One stage's safe sets: blockers, certified safe intervals, and where a beam lands.

Everything here is about a single transition from a *piece* of one original edge (the robot
may be anywhere in [x_lo, x_hi]) to a piece of another, in the source's frame of DESIGN §3;
nothing here touches the bounce graph. :mod:`synth.graph` runs these functions over every pair
of segments and stores the answers on arcs; the queries (:mod:`synth.navigate`,
:mod:`synth.funnel`, :mod:`synth.localization`) call them directly for start and goal sets that
are not whole segments and for tracked position sets.

- **Blockers** (:func:`in_hull`, :func:`blockers`, :func:`blocker_sides`): the boundary
  vertices inside conv(source ∪ target) that a beam must pass, and the side of the beam each
  one must lie on (the chains of DESIGN §3; vertices of other rings are free: one homotopy
  class per side).
- **Safe intervals** (:func:`safe_intervals`, :func:`certified_arcs`): the Pareto-maximal
  intervals of DESIGN §3's linear constraints in cotangent coordinates, each certified by the
  beam test :func:`synth.transition.beam_is_safe` (floats with a margin) after rounding
  inward by
  ``env.tolerances.rounding`` (wider ``env.tolerances.margins`` where near-degenerate
  geometry needs them).
- **Set propagation** (:func:`propagate_sets`): whether a beam is safe and the interval it
  lands in, by the one corner-ray landing rule :func:`synth.transition.landing_interval`
  (the certificate needs it too, so it lives one stage earlier), optionally padded outward
  by ``env.tolerances.pad`` so that rounding can only make a tracked set larger.

Positions are arc lengths along original edges from their start vertices; actions are
radians in (0, π) from the edge's direction.

Which target pieces are visible at all is :mod:`synth.visibility`'s question; this module
prepares its inputs in the source's frame and turns the visible pairs into intervals.
"""

from __future__ import annotations

import math

import numpy as np

from synth import _native
from synth._arrays import per_row, runs
from synth.clearance import clearance_bounds, inset
from synth.environment import Environment, Piece
from synth.raycast import ray_shoot
from synth.transition import beam_is_safe, landing_interval, segment_frames
from synth.visibility import _pair_rows, visible_targets

__all__ = [
    "whole_boundary",
    "merge_pieces",
    "propagate_pieces",
    "MAX_SPLIT",
    "in_hull",
    "blockers",
    "blocker_sides",
    "safe_intervals",
    "certified_arcs",
    "propagate_sets",
]



def _local(origin, t, nrm, pts):
    """Points ``pts`` (n, 2) in the frame (origin, tangent t, normal nrm).

    The coordinates are numpy's ``rel @ t``: OpenBLAS's dgemv, which on the x86-64 machines
    we build on rounds each row as fma(rx, tx, ry * ty + 0.0), whatever the row's place in
    the batch (:func:`synth._native.front_rows` computes that expression; tests/test_native.py
    compares the two). numpy's matmul skips BLAS for a single row, whose plain dot rounds
    otherwise: one row is transformed as a pair, so a row's bits never depend on the size of
    its batch.
    """
    rel = pts - origin
    n = len(rel)
    if n == 1:
        rel = np.concatenate([rel, rel])
    out = np.empty((len(rel), 2))                 # np.stack's values, without its wrapper
    out[:, 0] = rel @ t
    out[:, 1] = rel @ nrm
    return out[:n]


def in_hull(W: np.ndarray, x_lo: float, x_hi: float, j0: np.ndarray, j1: np.ndarray,
            tol: float) -> np.ndarray:
    """Closed test of points W against conv(source piece ∪ target piece), per target.

    All in the source's frame: the source piece is [x_lo, x_hi] on the x axis, target k runs
    from j0[k] to j1[k], and every point of W lies on or above the x axis (the free side).
    conv{s0, s1, j0, j1} is the union of the four triangles on its points (Carathéodory);
    their edges use five distinct directed lines, since every point lies left of s0 -> s1.

    Parameters
    ----------
    W : (n, 2) float
        Points in the source's frame.
    x_lo, x_hi : float
        The source piece on the x axis.
    j0, j1 : (k, 2) float
        Start and end of each target piece, in the source's frame.
    tol : float
        Length tolerance: within it (squared, on the triangle tests) counts as inside.

    Returns
    -------
    (k, n) bool

    Examples
    --------
    >>> W = np.array([[0.5, 0.5], [3.0, 0.5]])
    >>> in_hull(W, 0.0, 1.0, np.array([[0.0, 1.0]]), np.array([[1.0, 1.0]]), 1e-9).tolist()
    [[True, False]]
    """
    wx, wy = W[None, :, 0], W[None, :, 1]

    def D(px, py, qx, qy):  # > 0 where w is left of p -> q
        return (qx - px)[:, None] * (wy - py[:, None]) - (qy - py)[:, None] * (wx - px[:, None])

    return _four_triangles(D, x_lo, x_hi, j0[:, 0], j0[:, 1], j1[:, 0], j1[:, 1], tol)


def _four_triangles(D, x_lo, x_hi, a, b, c, d, tol):
    """conv{s0, s1, j0, j1} as the union of its four triangles, with the orientation
    function ``D(px, py, qx, qy)`` (> 0 where the point is left of p -> q): broadcast over
    (target, point) in :func:`in_hull`, element by element in :func:`_blockers_pairs`."""
    k = len(a)
    # x_lo, x_hi: scalars, or per target (pieces of one edge share the source's frame)
    zx0, zx1, zy = np.broadcast_to(x_lo, (k,)), np.broadcast_to(x_hi, (k,)), np.zeros(k)
    s1j0 = D(zx1, zy, a, b)
    s0j0 = D(zx0, zy, a, b)
    j0j1 = D(a, b, c, d)
    s0j1 = D(zx0, zy, c, d)
    s1j1 = D(zx1, zy, c, d)
    e = tol * tol

    def tri(u, v, w):  # all of one sign (zeros allowed)
        return ~(((u < -e) | (v < -e) | (w < -e)) & ((u > e) | (v > e) | (w > e)))

    def tri1(u, v):  # tri(1, u, v) without the array of ones
        neg = (u < -e) | (v < -e)
        return ~neg if 1.0 > e else ~(neg & ((u > e) | (v > e)))

    return (tri1(s1j0, -s0j0) | tri(s0j0, j0j1, -s0j1) | tri1(s1j1, -s0j1)
            | tri(s1j0, j0j1, -s1j1))


def blockers(W: np.ndarray, x_lo: float, x_hi: float, j0: np.ndarray, j1: np.ndarray,
             tol: float) -> np.ndarray:
    """Which points can block a beam from a source piece into each target piece.

    The blocker rule of DESIGN §3, in the source's frame: a point of W blocks target k when
    it lies in the closed conv(source piece ∪ target piece) (:func:`in_hull`), strictly above
    the source's line and strictly on the source's side of the target's line (beyond ``tol``):
    points on the target's line or on the source's cannot stop a ray that lands.

    Parameters
    ----------
    W : (n, 2) float
        Candidate points (boundary vertices), in the source's frame.
    x_lo, x_hi : float
        The source piece on the x axis.
    j0, j1 : (k, 2) float
        Start and end of each target piece, in the source's frame.
    tol : float
        Length tolerance.

    Returns
    -------
    (k, n) bool

    Examples
    --------
    A vertex between the bottom and the top of a unit box blocks; one beside it does not,
    nor one on the target itself.

    >>> W = np.array([[0.5, 0.5], [3.0, 0.5], [0.5, 1.0]])
    >>> blockers(W, 0.0, 1.0, np.array([[1.0, 1.0]]), np.array([[0.0, 1.0]]), 1e-9).tolist()
    [[True, False, False]]
    """
    d = j1 - j0
    lj = np.hypot(d[:, 0], d[:, 1])
    gw = (d[:, None, 0] * (W[None, :, 1] - j0[:, None, 1])
          - d[:, None, 1] * (W[None, :, 0] - j0[:, None, 0])) / lj[:, None]
    return in_hull(W, x_lo, x_hi, j0, j1, tol) & (W[None, :, 1] > tol) & (gw > tol)


#: Bounding-box culls (vertices, edges) use this many length tolerances of margin. The
#: tolerance tests they stand in front of admit points about one tolerance outside a hull
#: whose corners are at least a tolerance apart; hull corners closer than that (a target
#: starting within rounding of the source's end) could in principle admit a far point, which
#: the cull would then not flag as a blocker. That only widens a candidate, which the beam
#: test still certifies, so safety never rests on the cull; the built graphs of every model
#: and corpus polygon were compared bit for bit with the unculled build (issue 12).
_BOX_MARGIN = 1e4


#: Targets whose hull corners are all this many tolerances apart (and above the source's
#: line) are culled by the beam's wedge in y bands (:func:`_blocker_pairs`); the exact test
#: then admits only points within a thousandth of a tolerance of the hull, far inside the
#: margin. The others keep the bounding box alone.
_WEDGE_MIN = 1e3
#: The y bands of the wedge cull: about this many vertices a band (at most 32 bands).
_BAND_VERTICES = 32


def _bands(W, tol):
    """:func:`_blocker_pairs`' bands of the vertices ``W``: by height, each band's by x, with
    the band's y range widened by the margin: (order, band pointers, lower and upper y),
    band q's vertices ``order[ptr[q]:ptr[q + 1]]`` by x."""
    m = _BOX_MARGIN * tol
    wx, wy = W[:, 0], W[:, 1]
    n = len(W)
    nb = max(1, min(32, n // _BAND_VERTICES))
    by_y = np.argsort(wy, kind="stable")
    q, r = divmod(n, nb)                     # np.array_split's bands: the first r one longer
    sizes = np.full(nb, q, dtype=np.int64)
    sizes[:r] += 1
    ptr = np.concatenate([[0], np.cumsum(sizes)])
    # By band, then by x, ties in the band's (height) order: each band's stable x sort.
    order = by_y[np.lexsort((wx[by_y], np.repeat(np.arange(nb), sizes)))]
    ys = wy[by_y]                            # ascending: a band's extremes are its ends
    ya, yb = ys[ptr[:-1]] - m, ys[ptr[1:] - 1] + m
    return order, ptr, ya, yb


def _blocker_pairs(W, x_lo, x_hi, j0, j1, tol, bands=None, key=None):
    """The True entries (rows, vertices) of :func:`blockers`' table in row-major order,
    evaluated only on the (target, vertex) pairs whose vertex may lie in the target's hull.

    A vertex can only block inside the hull's bounding box and inside the beam's wedge: seen
    from the source's ends, the hull lies between the lines from (x_lo, 0) and (x_hi, 0)
    through its target's outermost end (every hull point is a convex combination of the
    corners). The vertices are cut into bands of height, each sorted by x, and each target's
    box ∩ wedge over a band (widened by ``_BOX_MARGIN`` tolerances in x and y) is a run found
    by bisection. The per-pair arithmetic is :func:`blockers`' own, element by element, so
    the answers are the same bits; only pairs that cannot pass are never computed. ``x_lo``
    and ``x_hi`` may be per target (pieces of one edge). A (targets x vertices) table, as
    the build first kept them, cost more than the test itself on the warehouse map (a few
    blockers a row, hundreds of vertices above the line): its one-worker pass took 37 s with
    tables, 27 s with pairs. ``bands``: :func:`_bands` of ``W``, when the caller has them.
    ``key`` (per row, optional): the rows' target edges, which let the compiled loop share
    one band walk among consecutive rows of one source and edge (no answer changes).
    """
    k = len(j0)
    x_lo, x_hi = per_row(x_lo, k), per_row(x_hi, k)
    none = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    if k == 0 or len(W) == 0:
        return none
    m = _BOX_MARGIN * tol
    far = _WEDGE_MIN * tol
    wx, wy = W[:, 0], W[:, 1]
    if bands is None:
        bands = _bands(W, tol)
    order, ptr, ya, yb = bands
    if _native.AVAILABLE:
        # The same boxes, wedges and exact test below, as one compiled loop over rows.
        return _native.blockers_boxed(x_lo, x_hi, j0, j1, tol, m, far, wx, wy, ptr, order,
                                      wx[order], ya, yb, key=key)
    lo_x = np.minimum(np.minimum(j0[:, 0], j1[:, 0]), x_lo) - m
    hi_x = np.maximum(np.maximum(j0[:, 0], j1[:, 0]), x_hi) + m
    hi_y = np.maximum(j0[:, 1], j1[:, 1]) + m
    # The wedge, where the hull is well conditioned: slopes (cot from each source end) of
    # the lines bounding it, x >= x_lo + c0 y and x <= x_hi + c1 y.
    wedge = (np.minimum(j0[:, 1], j1[:, 1]) > far) & (
        np.hypot(j1[:, 0] - j0[:, 0], j1[:, 1] - j0[:, 1]) > far)
    for px, J in ((x_hi, j0), (x_lo, j0), (x_lo, j1), (x_hi, j1)):  # source end to target end
        wedge &= np.hypot(J[:, 0] - px, J[:, 1]) > far
    y0 = np.where(wedge, j0[:, 1], 1.0)
    y1 = np.where(wedge, j1[:, 1], 1.0)
    c0 = np.minimum((j0[:, 0] - x_lo) / y0, (j1[:, 0] - x_lo) / y1)
    c1 = np.maximum((j0[:, 0] - x_hi) / y0, (j1[:, 0] - x_hi) / y1)
    rs, cs = [], []
    for band, ya_q, yb_q in zip(np.split(order, ptr[1:-1]), ya.tolist(), yb.tolist(),
                                strict=True):
        # Only the targets whose boxes reach the band (the others keep none of its vertices).
        on = np.flatnonzero(hi_y >= ya_q)
        if not len(on):
            continue
        lo, hi = lo_x[on], hi_x[on]
        wg = wedge[on]
        xa, xb, ca, cb = x_lo[on][wg], x_hi[on][wg], c0[on][wg], c1[on][wg]
        lo[wg] = np.maximum(lo[wg], xa + np.minimum(ca * ya_q, ca * yb_q) - m)
        hi[wg] = np.minimum(hi[wg], xb + np.maximum(cb * ya_q, cb * yb_q) + m)
        # The band's x range is a run of its vertices sorted by x (bisection, not a dense
        # targets x vertices test).
        sx = wx[band]
        first = np.searchsorted(sx, lo, side="left")          # sx >= lo from here
        cnt = np.maximum(np.searchsorted(sx, hi, side="right") - first, 0)  # ... to <= hi
        rs.append(np.repeat(on, cnt))
        cs.append(band[runs(first, cnt)])
    if not rs:
        return none
    r, c = np.concatenate(rs), np.concatenate(cs)
    keep = wy[c] <= hi_y[r]
    r, c = r[keep], c[keep]
    if len(r) == 0:
        return none
    ok = _blockers_pairs(wx[c], wy[c], x_lo[r], x_hi[r], j0[r], j1[r], tol)
    r, c = r[ok], c[ok]
    order = np.lexsort((c, r))
    return r[order], c[order]


def _blockers_pairs(wx, wy, x_lo, x_hi, j0, j1, tol):
    """:func:`blockers` for paired points and targets (one vertex, source piece and target
    per row)."""
    a, b, c, d = j0[:, 0], j0[:, 1], j1[:, 0], j1[:, 1]
    dx, dy = c - a, d - b
    lj = np.hypot(dx, dy)
    gw = (dx * (wy - b) - dy * (wx - a)) / lj
    out = (wy > tol) & (gw > tol)
    # The hull test (four triangles) only where the cheap conditions hold: same values.
    s = out.nonzero()[0]
    a, b, c, d, wx, wy = a[s], b[s], c[s], d[s], wx[s], wy[s]
    x_lo, x_hi = x_lo[s], x_hi[s]

    def D(px, py, qx, qy):  # > 0 where w is left of p -> q (as in in_hull)
        return (qx - px) * (wy - py) - (qy - py) * (wx - px)

    out[s] = _four_triangles(D, x_lo, x_hi, a, b, c, d, tol)
    return out


def blocker_sides(env: Environment, src_edge: int, dst_edges, vertices
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The side of the beam each vertex must pass on, per target edge (DESIGN §3).

    When the source and the target lie on one ring, the vertices of that ring's chain from the
    source's end to the target's start lie right of every beam between them and the rest of
    the ring lies left (the ring would cross the beam otherwise). Any other vertex (another
    ring's, or every vertex when the target is on another ring than the source) may pass on
    either side: each feasible choice is its own homotopy class. Only the vertices that are
    :func:`blockers` matter; this rule is purely combinatorial (ring order).

    Parameters
    ----------
    env : Environment
    src_edge : int
        The source's original edge.
    dst_edges : (k,) int
        Target edges.
    vertices : (n,) int
        Vertex ids (vertex v starts edge v).

    Returns
    -------
    right, left, free : (k, n) bool
        A partition of the (target, vertex) pairs.

    Examples
    --------
    In the square, from the bottom edge 0 to the top edge 2, vertex 2 (the top right corner,
    on the chain 0 -> 2) is right of the beam and vertex 3 left.

    >>> from synth.model_files import load_environment
    >>> r, l, f = blocker_sides(load_environment("square"), 0, np.array([2]), np.array([2, 3]))
    >>> r.tolist(), l.tolist(), f.tolist()
    ([[True, False]], [[False, True]], [[False, False]])
    """
    dst_edges = np.asarray(dst_edges, dtype=np.int64)
    vertices = np.asarray(vertices, dtype=np.int64)
    return _sides_of(env, src_edge, dst_edges[:, None], vertices[None])


def _sides_of(env: Environment, src_edge: int, dst_edges: np.ndarray, vertices: np.ndarray):
    """:func:`blocker_sides` for broadcastable arrays of target edges and vertex ids: (k, 1)
    and (1, n) for the table, or two (p,) arrays for p (target, vertex) pairs."""
    ring_i = env.edge_ring[src_edge]
    off = env.ring_offsets
    vring = env.edge_ring                         # vertex v starts edge v: the same ring
    N = (off[1:] - off[:-1])[vring[vertices]]     # ring size per vertex
    kw = vertices - off[vring[vertices]]          # local index per vertex
    es = src_edge - off[ring_i]
    ej = dst_edges - off[vring[dst_edges]]
    same = (vring[dst_edges] == ring_i) & (vring[vertices] == ring_i)
    dw = (kw - es) % N
    dj_ = (ej - es) % N
    right = same & (dw > 0) & (dw <= dj_)
    return right, same & ~right, ~same


#: :func:`_edge_frame`'s last answer as one (environment, edge, frame) tuple, read and replaced
#: whole (so builds on several threads never pair one edge's frame with another's): the
#: graph's passes call :func:`_arcs_from` for runs of sources on one edge.
_LAST_FRAME: list = [None]


def _edge_frame(env: Environment, e_s: int):
    """What :func:`_arcs_from` derives from its source edge alone: the edge's frame (origin,
    tangent, normal), the vertices above its line (ids, points in the frame) with
    their :func:`_bands`, and the edges (A -> B in the frame) with their boxes and whether
    they reach above the line. Kept for the last edge asked (the caller's runs of calls on
    one edge pay once: 1.7 s of the warehouse's one-worker pass)."""
    last = _LAST_FRAME[0]
    if last is not None and last[0] is env and last[1] == e_s:
        return last[2]
    tol = env.tolerance
    o = env.edge_start[e_s]
    t = (env.edge_end[e_s] - o) / env.edge_length[e_s]
    nrm = np.array([-t[1], t[0]])
    V = _local(o, t, nrm, env.vertices)            # (n, 2) original vertices
    vsel = np.nonzero(V[:, 1] > tol)[0]
    W = V.take(vsel, axis=0)
    bands = _bands(W, tol) if len(W) else None
    A, B = V, V.take(env.edge_next, axis=0)        # edge k runs from vertex k to its next
    up = (np.maximum(A[:, 1], B[:, 1]) > tol)
    ex0, ex1 = np.minimum(A[:, 0], B[:, 0]), np.maximum(A[:, 0], B[:, 0])
    ey0 = np.minimum(A[:, 1], B[:, 1])
    frame = (o, t, nrm, vsel, W, bands, (A, B, up, ex0, ex1, ey0))
    _LAST_FRAME[0] = (env, e_s, frame)
    return frame


def _piece_ends(env: Environment, edge: np.ndarray, u0: np.ndarray, u1: np.ndarray):
    """World end points (P0, P1), each (n, 2), of the pieces [u0, u1] of edges ``edge``
    (row by row: a row's bits are the same in any batch)."""
    S, E = env.edge_start.take(edge, axis=0), env.edge_end.take(edge, axis=0)
    te = (E - S) / env.edge_length[edge][:, None]
    return S + te * u0[:, None], S + te * u1[:, None]


def _front_numpy(P0, P1, o, t, nrm, x_lo, x_hi, t_edge, e_s, tol):
    """:func:`_arcs_from`'s first steps in numpy (:func:`synth._native.front_rows` is their
    loop): the target rows (world ends P0, P1) in the source's frame, clipped to the part
    above s's line, and the rows kept: those rising above the line (beyond tol) with s on
    their free side, not on s's edge and not degenerate. Returns (T, j0, j1): the kept rows
    and their clipped ends."""
    J0, J1 = _local(o, t, nrm, P0), _local(o, t, nrm, P1)
    # Only the part of a target above s's line can be reached: clip it there.
    for P, Q in ((J0, J1), (J1, J0)):
        cut = (P[:, 1] < 0) & (Q[:, 1] > 0)
        if cut.any():
            w = P[cut, 1] / (P[cut, 1] - Q[cut, 1])
            P[cut] = P[cut] + w[:, None] * (Q[cut] - P[cut])
            P[cut, 1] = 0.0
    dj = J1 - J0
    lj = np.hypot(dj[:, 0], dj[:, 1])
    # j must rise above s's line, and s must lie on j's free (left) side.
    front = (J0[:, 1] > tol) | (J1[:, 1] > tol)
    gs0 = dj[:, 0] * (0.0 - J0[:, 1]) - dj[:, 1] * (x_lo - J0[:, 0])
    gs1 = dj[:, 0] * (0.0 - J0[:, 1]) - dj[:, 1] * (x_hi - J0[:, 0])
    with np.errstate(invalid="ignore"):
        front &= (np.maximum(gs0, gs1) > tol * lj) & (t_edge != e_s) & (lj > tol)
    T = np.nonzero(front)[0]
    return T, J0.take(T, axis=0), J1.take(T, axis=0)  # take: 10x faster than J0[T] on (n, 2)


def _near_edges(tt, tj0, tj1, xl, xh, up, ex0, ex1, ey0, e_s: int, m: float):
    """The edges that may block the tested rows of :func:`_arcs_from`, per source (its rows
    ``tt[g]:tt[g + 1]`` of ``tj0``, ``tj1``, ``xl``, ``xh``): those reaching above s's line
    (``up``) whose bounding box (``ex0``, ``ex1``, ``ey0``) meets the box of the source's
    hulls widened by ``m`` (far above the rounding of the crossing tests: any other can
    neither cross a hull side nor cover a sightline), never s's own edge. Returns ``(esel,
    allowed)``: their union (ascending) and each row's mask over it, None for one source.
    :func:`synth._native.near_groups` is its loop."""
    nears = []
    for a, b in zip(tt[:-1].tolist(), tt[1:].tolist(), strict=True):
        if a == b:
            nears.append(np.zeros(len(up), dtype=bool))
            continue
        s0, s1 = tj0[a:b], tj1[a:b]
        xa, xb = float(xl[a]), float(xh[a])
        bx0 = min(xa, float(s0[:, 0].min()), float(s1[:, 0].min())) - m
        bx1 = max(xb, float(s0[:, 0].max()), float(s1[:, 0].max())) + m
        by1 = max(float(s0[:, 1].max()), float(s1[:, 1].max())) + m
        near = up & (ex1 >= bx0) & (ex0 <= bx1) & (ey0 <= by1)
        near[e_s] = False
        nears.append(near)
    if len(nears) == 1:
        return np.nonzero(nears[0])[0], None
    esel = np.nonzero(np.logical_or.reduce(nears))[0]
    per = np.stack([nr[esel] for nr in nears])
    return esel, per[np.repeat(np.arange(len(nears)), np.diff(tt))]


def _source_bounds(src: np.ndarray) -> np.ndarray:
    """The row ranges of the sources that have rows, from a non-decreasing numbering of the
    rows by source: 0, where each such source but the first starts, and the row count (a
    bisection per source number, where a difference of all rows cost a pass over them).

    >>> _source_bounds(np.array([0, 0, 2, 2, 2, 5])).tolist()
    [0, 2, 5, 6]
    """
    n = len(src)
    if n == 0:
        return np.array([0, 0])
    starts = np.searchsorted(src, np.arange(int(src[0]) + 1, int(src[-1]) + 1))
    return np.concatenate([[0], np.unique(starts), [n]])


def _arcs_from(env: Environment, e_s: int, x_lo, x_hi, t_edge: np.ndarray,
               t_u0: np.ndarray | None, t_u1: np.ndarray | None, *,
               assume_visible: bool = False,
               candidates: bool = True, clear_out: list | None = None,
               known_clear: np.ndarray | None = None, known: np.ndarray | None = None,
               src: np.ndarray | None = None, live: np.ndarray | None = None,
               ends: tuple | None = None):
    """Visible target pieces of a source piece, with safe-interval candidates.

    The source is the piece [x_lo, x_hi] (arc lengths) of original edge ``e_s``; the targets
    are pieces [t_u0, t_u1] of original edges ``t_edge``.  Returns ``(T, (ct, c_lo, c_hi))``:
    the indices of visible targets and candidate maximal intervals in cot coordinates
    (c_lo = cot lo, c_hi = cot hi) for target ``T[ct]``.  ``assume_visible`` skips the
    visibility test (the caller knows the pairs are arcs: visibility is symmetric, so the
    graph tests each unordered pair once); ``candidates=False`` skips the intervals. When
    ``clear_out`` is a list, the mask of visible targets that are *entirely* visible (nothing
    of the boundary inside conv(s ∪ j)) is appended to it; ``known_clear`` (per target) marks
    pairs already known to be entirely visible, whose hull test is skipped. ``known`` (per
    target) marks the targets known to be visible, as ``assume_visible`` does for all: the
    rest are tested, and ``clear_out`` then says False for the known ones. Every target is
    decided on its own (row by row), so splitting targets over calls changes no answer.

    Several source pieces of edge ``e_s`` (they share its frame) go in one call when ``src``
    numbers the source of each target row (non-decreasing, 0, 1, ...) and ``x_lo``, ``x_hi``
    are per target row: the answers are those of one call per source, bit for bit (the
    steps whose bits could depend on the batch, the culled edge and vertex sets and numpy's
    candidates' sort, are still done per source; the frame's products and the compiled
    candidates depend on each row's own values only: :func:`_local`).

    ``live`` (per target row) limits the candidates to its rows (the graph's: the pairs
    whose two segments are long enough to carry an interval at the clearance); each row's
    candidates are what they are without it, in the same order.

    ``ends``: the targets' world end points, :func:`_piece_ends` of the target rows, when
    the caller has them (the graph's passes make them once per segment); ``t_u0`` and
    ``t_u1`` may then be None.
    """
    tol = env.tolerance
    n = len(t_edge)
    x_lo, x_hi = per_row(x_lo, n), per_row(x_hi, n)
    # Row ranges of the sources (one range when src is None).
    bounds = np.array([0, n]) if src is None else _source_bounds(src)
    o, t, nrm, vsel, W, bands, edges_up = _edge_frame(env, e_s)
    P0, P1 = _piece_ends(env, t_edge, t_u0, t_u1) if ends is None else ends
    if _native.AVAILABLE:
        T, j0, j1 = _native.front_rows(P0, P1, o, t, nrm, x_lo, x_hi, t_edge, e_s, tol)
    else:
        T, j0, j1 = _front_numpy(P0, P1, o, t, nrm, x_lo, x_hi, t_edge, e_s, tol)
    empty = (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))
    if len(T) == 0:
        if clear_out is not None and not assume_visible:
            clear_out.append(np.zeros(0, dtype=bool))
        return T, empty
    tb = np.searchsorted(T, bounds)                 # each source's range of T
    xl, xh = x_lo[T], x_hi[T]
    # The blockers as (row, vertex) pairs in row-major order: ``inh``.
    rows = np.arange(len(T)) if known_clear is None else np.nonzero(~known_clear[T])[0]
    br, bc = _blocker_pairs(W, xl[rows], xh[rows], j0.take(rows, axis=0),
                            j1.take(rows, axis=0), tol, bands, key=t_edge.take(T.take(rows)))
    br = rows[br]
    # A vertex that blocks no target plays no further part (every later use of W is through
    # inh): numpy's steps drop it here, which narrows every (targets x vertices) table that
    # follows, and per source: their candidates' sort must see the columns a lone call
    # would. The compiled steps read the pairs' own vertices (no tables) and decide each row
    # from its own pairs' values, whatever the columns' numbers: W stays whole, and all
    # sources' rows go in one candidates call.
    used_src = None
    if not _native.AVAILABLE:
        pb = np.searchsorted(br, tb)
        used_src = []
        for a, b in zip(pb[:-1].tolist(), pb[1:].tolist(), strict=True):
            u = np.zeros(len(W), dtype=bool)
            u[bc[a:b]] = True
            used_src.append(u)
        used = np.logical_or.reduce(used_src) if len(used_src) > 1 else used_src[0]
        if not used.all():
            W, vsel, bc = W.compress(used, axis=0), vsel[used], (np.cumsum(used) - 1)[bc]
            used_src = [u[used] for u in used_src]
    inh = (br, bc)
    if assume_visible:
        test = np.zeros(0, dtype=np.int64)
    elif known is None:
        test = np.arange(len(T))
    else:
        test = np.nonzero(~known[T])[0]
    seen = None                                     # every row of T is visible
    if len(test):
        tj0, tj1 = j0.take(test, axis=0), j1.take(test, axis=0)
        txl, txh = xl[test], xh[test]
        # Only edges near some tested hull of the same source can block (_near_edges).
        A, B, up, ex0, ex1, ey0 = edges_up
        tt = np.searchsorted(test, tb)
        esel, allowed = (_native.near_groups if _native.AVAILABLE else _near_edges)(
            tt, tj0, tj1, txl, txh, up, ex0, ex1, ey0, e_s, _BOX_MARGIN * tol)
        A, B = A.take(esel, axis=0), B.take(esel, axis=0)
        emap = np.full(env.n_edges, -1)
        emap[esel] = np.arange(len(esel))
        seen_t, clear_t = visible_targets(txl, txh, tj0, tj1, A, B,
                                          emap[t_edge[T[test]]], W,
                                          _pair_rows(inh, test, len(T)), tol,
                                          allowed=allowed)
        seen = np.ones(len(T), dtype=bool)
        seen[test] = seen_t
        if clear_out is not None:
            clear = np.zeros(len(T), dtype=bool)
            clear[test] = clear_t
            clear_out.append(clear[seen])
    elif clear_out is not None and not assume_visible:
        clear_out.append(np.zeros(len(T), dtype=bool))
    if used_src is None:
        # Every source's rows in one compiled call: each row's candidates are its own, and
        # a stable sort by source restores the per-source order (each source's rows' first
        # candidates, then those its free blockers add). The rows are read from T's rows
        # before the hidden ones are dropped (a row's values are the same either way).
        T_all = T
        if seen is not None:
            T = T[seen]
        if len(T) == 0 or not candidates:
            return T, empty
        keep = seen if live is None else (live[T_all] if seen is None else seen & live[T_all])
        rk = np.arange(len(T_all)) if keep is None else np.flatnonzero(keep)
        if not len(rk):
            return T, empty
        ct, clo, chi = _candidates(env, e_s, xl[rk], xh[rk], t_edge, T_all[rk], W, vsel,
                                   j0.take(rk, axis=0), j1.take(rk, axis=0),
                                   _pair_rows(inh, rk, len(T_all)), tol)
        # The candidates' rows among the visible ones (T's rows after the drop).
        ct = rk[ct] if seen is None else (np.cumsum(seen) - 1)[rk[ct]]
        if len(tb) > 2:
            if seen is not None:
                tb = np.cumsum(np.concatenate([[0], seen]))[tb]   # new source ranges of T
            by = np.argsort(np.searchsorted(tb, ct, side="right"), kind="stable")
            ct, clo, chi = ct[by], clo[by], chi[by]
        return T, (ct, clo, chi)
    if seen is not None:
        tb = np.cumsum(np.concatenate([[0], seen]))[tb]           # new source ranges of T
        inh = _pair_rows(inh, np.flatnonzero(seen), len(T))
        T, xl, xh = T[seen], xl[seen], xh[seen]
        j0, j1 = j0.compress(seen, axis=0), j1.compress(seen, axis=0)
    if len(T) == 0 or not candidates:
        return T, empty
    # The rows that want candidates, per source (a row's candidates depend only on its own
    # row and its source's columns of W, which stay those of all its rows).
    parts = []
    for a, b, u in zip(tb[:-1].tolist(), tb[1:].tolist(), used_src, strict=True):
        rk = np.arange(a, b) if live is None else a + np.flatnonzero(live[T[a:b]])
        if not len(rk):
            continue
        iq = _pair_rows(inh, rk, len(T))
        if len(used_src) == 1:
            Wq, vq = W, vsel
        else:
            Wq, vq, iq = W.compress(u, axis=0), vsel[u], (iq[0], (np.cumsum(u) - 1)[iq[1]])
        ct, clo, chi = _candidates(env, e_s, xl[rk], xh[rk], t_edge, T[rk], Wq, vq,
                                   j0.take(rk, axis=0), j1.take(rk, axis=0), iq, tol)
        parts.append((rk[ct], clo, chi))
    if not parts:
        return T, empty
    return T, tuple(np.concatenate([p[i] for p in parts]) for i in range(3))


def _candidates(env, e_s, x_lo, x_hi, t_edge, T, W, vsel, j0, j1, inh, tol):
    """Pareto-maximal safe intervals in cot coordinates: blockers with forced sides (same
    ring: the chains of DESIGN §3) or free (other rings: either side, one class each).

    ``inh`` holds the (target, blocker) pairs in row-major order (a few per target):
    evaluated on them only, with the table's expressions element by element; the rows with
    a free blocker are laid out as table rows for their sort, as :func:`_candidates_dense`
    (the reference, on the table) sorts them."""
    k = len(T)
    inf = np.inf
    r, c = inh
    if _native.AVAILABLE:
        # The same expressions, row by row, as compiled loops.
        side = _native.pair_sides(inh, t_edge.take(T), vsel, env.edge_ring, env.ring_offsets,
                                  e_s)
        return _native.candidates(x_lo, x_hi, j0, j1, tol, r, c, side, W)
    right, left, free = _sides_of(env, e_s, t_edge[T][r], vsel[c])
    wy = W[c, 1]                                     # blockers lie above the line (> tol)
    xh = x_hi[r] if np.ndim(x_hi) else x_hi
    xl = x_lo[r] if np.ndim(x_lo) else x_lo
    r_w = (W[c, 0] - xh) / wy
    l_w = (W[c, 0] - xl) / wy
    rj, lj_ = _target_cots(x_lo, x_hi, j0, j1, tol)
    Rb = np.full(k, inf)
    np.minimum.at(Rb, r[right], r_w[right])
    R = np.minimum(rj, Rb)
    Lb = np.full(k, -inf)
    np.maximum.at(Lb, r[left], l_w[left])
    L = np.maximum(lj_, Lb)
    # Pareto-maximal (c_lo, c_hi): free blockers with r_w >= c_lo pass on the right, the
    # others on the left.  Candidates: c_lo = R, and c_lo = r_w of each free blocker below R.
    below = free & (r_w < R[r])
    Hb = np.full(k, -inf)
    np.maximum.at(Hb, r[below], l_w[below])
    hi0 = np.maximum(L, Hb)
    rf = r[free]                                     # sorted: np.nonzero is row-major
    fr_rows = rf[np.concatenate([[True], rf[1:] != rf[:-1]])] if len(rf) else rf
    if len(fr_rows):
        # Only rows with a free blocker add candidates; each row is sorted on its own, so
        # sorting those rows alone, as table rows, gives their orders bit for bit.
        at = np.searchsorted(fr_rows, r[free])
        rr_f = np.full((len(fr_rows), len(W)), -inf)
        ll_f = np.full((len(fr_rows), len(W)), -inf)
        rr_f[at, c[free]] = r_w[free]
        ll_f[at, c[free]] = l_w[free]
        return _gather(R, hi0, fr_rows, rr_f, ll_f, L)
    return _gather(R, hi0, fr_rows, None, None, L)


def _gather(R, hi0, fr_rows, rr_f, ll_f, L):
    """The candidates (target, c_lo, c_hi) with c_lo > c_hi: each target's (R, hi0), then
    those its free blockers add (rows ``fr_rows`` of the (r, l) tables ``rr_f``, ``ll_f``)."""
    cand_t, cand_lo, cand_hi = [np.arange(len(R))], [R], [hi0]
    if len(fr_rows):
        q_f, q_lo, q_hi = _free_candidates(rr_f, ll_f, R[fr_rows], L[fr_rows])
        cand_t.append(fr_rows[q_f])
        cand_lo.append(q_lo)
        cand_hi.append(q_hi)
    ct = np.concatenate(cand_t)
    clo = np.concatenate(cand_lo)
    chi = np.concatenate(cand_hi)
    good = clo > chi
    return ct[good], clo[good], chi[good]


def _target_cots(x_lo, x_hi, j0, j1, tol):
    """Per target, the cot bounds its own ends put on a beam from [x_lo, x_hi]."""
    inf = np.inf
    y0 = np.where(j0[:, 1] > tol, j0[:, 1], 1.0)
    y1 = np.where(j1[:, 1] > tol, j1[:, 1], 1.0)
    rj = np.where(j0[:, 1] > tol, (j0[:, 0] - x_hi) / y0,
                  np.where(j0[:, 0] > x_hi - tol, inf, -inf))
    lj_ = np.where(j1[:, 1] > tol, (j1[:, 0] - x_lo) / y1,
                   np.where(j1[:, 0] < x_lo + tol, -inf, inf))
    return rj, lj_


def _free_candidates(rr, ll, R, L):
    """The candidates the free blockers add, rows of (r, l) tables (-inf: not a free
    blocker): per row, c_lo = r of each free blocker below R, with c_hi the largest l of
    the free blockers whose r lies below it. Returns (row, c_lo, c_hi)."""
    order = np.argsort(-rr, axis=1)
    rs = np.take_along_axis(rr, order, axis=1)
    ls = np.take_along_axis(ll, order, axis=1)
    # suffix max of l over positions strictly after q (their r lies below rs[q])
    suf = np.maximum.accumulate(ls[:, ::-1], axis=1)[:, ::-1]
    suf = np.concatenate([suf[:, 1:], np.full((len(rr), 1), -np.inf)], axis=1)
    # One candidate per distinct r: at the last of blockers with equal r, whose suffix holds
    # exactly the blockers with smaller r. An earlier one's would hold its equals' l too,
    # and a blocker's l exceeds its r (x_lo < x_hi): an empty interval, which the callers'
    # c_lo > c_hi drops anyway; without them the answer does not depend on the order the
    # sort leaves equal r in.
    last = np.ones(rs.shape, dtype=bool)
    last[:, :-1] = rs[:, :-1] != rs[:, 1:]
    q_f, q_c = np.nonzero(np.isfinite(rs) & (rs < R[:, None]) & last)
    return q_f, rs[q_f, q_c], np.maximum(L[q_f], suf[q_f, q_c])


def _candidates_dense(env, e_s, x_lo, x_hi, t_edge, T, W, vsel, j0, j1, inh, tol):
    """:func:`_candidates` on the whole (targets x vertices) table: the reference."""
    right, left, free = blocker_sides(env, e_s, t_edge[T], vsel)
    wy = np.where(W[:, 1] > tol, W[:, 1], np.nan)
    if np.ndim(x_hi):                                # per target: (targets x vertices)
        r_w = (W[None, :, 0] - x_hi[:, None]) / wy[None]
        l_w = (W[None, :, 0] - x_lo[:, None]) / wy[None]
    else:
        r_w = ((W[:, 0] - x_hi) / wy)[None]
        l_w = ((W[:, 0] - x_lo) / wy)[None]
    inf = np.inf
    rj, lj_ = _target_cots(x_lo, x_hi, j0, j1, tol)
    R = np.minimum(rj, np.where(inh & right, r_w, inf).min(axis=1, initial=inf))
    L = np.maximum(lj_, np.where(inh & left, l_w, -inf).max(axis=1, initial=-inf))
    fr = inh & free
    rr = np.where(fr, r_w, -inf)
    ll = np.where(fr, l_w, -inf)
    below = rr < R[:, None]
    hi0 = np.maximum(L, np.where(below, ll, -inf).max(axis=1, initial=-inf))
    fr_rows = np.nonzero(fr.any(axis=1))[0]
    return _gather(R, hi0, fr_rows, rr[fr_rows], ll[fr_rows], L)


#: The corner-only beams of :func:`_certify` are tested in runs of this many rows (memory
#: only: each row is decided on its own).
_LIGHT_ROWS = 1 << 16
#: Whether they go through :func:`synth._native.light_certify` (off: through
#: :func:`synth.transition._beam_test`, which the tests compare it with).
_LIGHT_FUSED = True
#: Whether light_certify first answers the rows it is sure of without numpy's trigonometry
#: (its ``quick``; off: every row takes it, which the tests compare with).
_LIGHT_QUICK = True


def _certify(env, se, sx0, sx1, te, tu0, tu1, c_lo, c_hi, corners_only=None,
             whole_segments: bool = False):
    """Angles from cot bounds, rounded inward, and the beam check of each candidate.

    Every interval is shrunk at both ends by ``env.tolerances.rounding`` (rounded inward, so
    a robot executing any action inside it keeps a margin from the exact boundary of
    safety); a candidate that fails there is retried with the wider inward
    ``env.tolerances.margins``: near-degenerate geometry (a tiny collinear segment between
    the source and a target corner) needs an angular clearance of ~tol / distance for the
    corner ray to clear the corner by the length tolerance. Shrinking an interval only makes
    it more conservative.
    ``corners_only`` marks entirely visible pairs (nothing of the boundary in conv(s ∪ j)):
    their beams need only the corner-landing part of the test.

    With a clearance D (``env.clearance > 0``) each exact interval is first narrowed by
    :func:`synth.clearance.clearance_bounds` (and the beam test checks the clearance too).
    ``whole_segments`` (the graph's arcs) then also starts the beam D inside its source
    segment: every stage lands at least D inside its target, so that is where the next one
    leaves from, and a robot exactly at a corner could never land D inside the wall next to
    it. Narrowing a safe interval keeps it safe; the exact bounds are from the whole piece,
    so the narrowed interval is a (slightly conservative) safe one for the shorter piece.

    Each retry (and each candidate without a failure of its own) first tries a blocker
    that failed a beam before (:func:`synth.transition._beam_test`'s witnesses): the
    answers are those of :func:`synth.transition.beam_is_safe`, bit for bit, most failing
    retries decided by one pair (tests/test_certify_batched.py).

    Returns ``(lo, hi, cert)``; ``lo`` and ``hi`` mean something only where ``cert`` holds.
    """
    from synth.transition import _beam_test  # here: the rest of this module is not mine

    lo0 = np.arctan2(1.0, c_lo)
    hi0 = np.arctan2(1.0, c_hi)
    D = env.clearance
    if D > 0:
        if whole_segments:
            sx0, sx1 = inset(sx0, sx1, D)
        live = sx0 < sx1  # a source shorter than 2 D: no interval, and no bounds to compute
        if live.all():
            lo0, hi0 = clearance_bounds(env, se, sx0, sx1, te, tu0, tu1, lo0, hi0, D)
        else:  # rows are independent: the live ones get the bits they get in any batch
            k = np.flatnonzero(live)
            bounds = clearance_bounds(env, se[k], sx0[k], sx1[k], te[k], tu0[k], tu1[k],
                                      lo0[k], hi0[k], D)
            hi0 = lo0.copy()                         # the dead rows' empty interval
            lo0[k], hi0[k] = bounds
    tols = env.tolerances
    lo = lo0 + tols.rounding
    hi = hi0 - tols.rounding
    cert = np.zeros(len(lo), dtype=bool)
    # A blocker that failed a candidate at one margin is tried first at the next
    # (synth.transition._beam_test): the same answers, most retries decided by one pair.
    witness = np.full(len(lo), -1, dtype=np.int64)
    # A row with no witness of its own tries the last one found for its target edge (any
    # pair may be tried: the test checks that it is one of the row's pairs).
    recent = np.full(env.n_edges, -1, dtype=np.int64)
    light = np.zeros(len(lo), dtype=bool) if corners_only is None else corners_only
    for margin in tols.margins:
        todo = np.nonzero(~cert & (hi0 - lo0 > 2 * margin))[0]
        if margin != tols.rounding:  # at the rounding, lo and hi are these bits already
            lo[todo] = lo0[todo] + margin
            hi[todo] = hi0[todo] - margin
        # Rows are independent: the step only bounds a batch's memory, which the clearance
        # test's (rows x vertices) matrices make large.
        for mask, full in ((light, False), (~light, True)):
            step = (2048 if D > 0 else 8192) // (8 if full else 1)
            sel = todo[mask[todo]]
            if not full and D == 0 and _native.AVAILABLE and _LIGHT_FUSED:
                # _beam_test's corner test, its rows read through their indices (the same
                # frames, trigonometry and test: the same answers); no witnesses to keep.
                for c0 in range(0, len(sel), _LIGHT_ROWS):
                    _native.light_certify(sel[c0 : c0 + _LIGHT_ROWS], se, sx0, sx1, te, tu0, tu1,
                                          lo, hi,
                                          env.edge_start, env.edge_end, env.edge_length,
                                          tols.certify, cert,
                                          quick=(c_lo, c_hi, margin) if _LIGHT_QUICK else None)
                continue
            for c0 in range(0, len(sel), step):
                sl = sel[c0 : c0 + step]
                w = witness[sl]
                if full:
                    w = np.where(w >= 0, w, recent[te[sl]])
                cert[sl], witness[sl] = _beam_test(
                    env, Piece(se[sl], sx0[sl], sx1[sl]), Piece(te[sl], tu0[sl], tu1[sl]),
                    lo[sl], hi[sl], blockers=full, witness=w)
                if full:
                    got = ~cert[sl] & (witness[sl] >= 0)
                    recent[te[sl][got]] = witness[sl][got]
    return lo, hi, cert



def safe_intervals(env: Environment, source: Piece, target: Piece) -> tuple:
    """Maximal safe action intervals from a piece of one edge to a piece of another.

    Parameters
    ----------
    env : Environment
    source, target : (edge, lo, hi)
        Pieces of original edges as arc lengths from the edge's start vertex. The robot may
        be anywhere in the source piece; every action of a returned interval lands it inside
        the target piece.

    Returns
    -------
    tuple of (lo, hi)
        Certified, inward-rounded intervals, widest first (one per homotopy class); empty
        when no safe action exists.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> L = float(env.edge_length[0])
    >>> [round(v, 4) for v in safe_intervals(env, (0, 0.0, L), (1, 0.0, L))[0]]
    [0.0, 0.7854]
    """
    return safe_interval_table(env, [source], [target])[0]


def safe_interval_table(env: Environment, sources, targets, *, visible=None) -> list[tuple]:
    """:func:`safe_intervals` of many (source piece, target piece) pairs at once.

    The pairs whose sources lie on one original edge share one :func:`_arcs_from` call (as
    the graph's batched passes do: each row decided on its own, bit for bit a call per
    pair) and every candidate one certification, instead of two calls per pair.

    Parameters
    ----------
    env : Environment
    sources, targets : sequences of (edge, lo, hi), the same length
    visible : sequence of bool, optional
        Per pair, whether the caller knows that some point of the source sees some point of
        the target (from the bounce graph): those pairs skip the visibility test. Their
        candidates are certified as any others, so a wrong True costs time, never safety.

    Returns
    -------
    list of tuple
        Per pair, what :func:`safe_intervals` returns.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> L = float(env.edge_length[0])
    >>> [len(t) for t in safe_interval_table(env, [(0, 0.0, L)] * 3,
    ...                                      [(1, 0.0, L), (2, 0.0, L), (3, 0.0, L)])]
    [1, 0, 1]
    """
    n = len(sources)
    src = np.array([[float(p[1]), float(p[2])] for p in sources]).reshape(n, 2)
    se = np.array([int(p[0]) for p in sources], dtype=np.int64)
    te = np.array([int(p[0]) for p in targets], dtype=np.int64)
    tu = np.array([[float(p[1]), float(p[2])] for p in targets]).reshape(n, 2)
    known = None if visible is None else np.asarray(visible, dtype=bool).reshape(n)
    order = np.argsort(se, kind="stable")
    cuts = np.flatnonzero(np.diff(se[order])) + 1
    pair, clo, chi = [], [], []
    for idx in np.split(order, cuts) if n else []:
        T, (ct, lo, hi) = _arcs_from(env, int(se[idx[0]]), src[idx, 0], src[idx, 1], te[idx],
                                     tu[idx, 0], tu[idx, 1],
                                     src=np.arange(len(idx)) if len(idx) > 1 else None,
                                     known=None if known is None else known[idx])
        pair.append(idx[T[ct]])
        clo.append(lo)
        chi.append(hi)
    out: list[tuple] = [()] * n
    if not pair or not sum(len(p) for p in pair):
        return out
    pr = np.concatenate(pair)
    a, b, cert = _certify(env, se[pr], src[pr, 0], src[pr, 1], te[pr], tu[pr, 0], tu[pr, 1],
                          np.concatenate(clo), np.concatenate(chi))
    ivs: dict = {}
    for q, x, y in zip(pr[cert].tolist(), a[cert].tolist(), b[cert].tolist(), strict=True):
        ivs.setdefault(q, []).append((x, y))
    for q, v in ivs.items():
        out[q] = tuple(sorted(_pareto(v), key=lambda w: w[0] - w[1]))
    return out


def certified_arcs(env: Environment, source: tuple, edges, lo, hi
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Certified safe intervals from one source piece into many target pieces at once.

    Parameters
    ----------
    env : Environment
    source : (edge, lo, hi)
        The source piece (arc lengths along an original edge).
    edges, lo, hi : array_like, shape (T,)
        Target pieces: original edge and arc-length interval of each.

    Returns
    -------
    (target, lo, hi) : numpy arrays
        One row per certified interval (several per target: one per homotopy class):
        the target's index into ``edges`` and the inward-rounded interval.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> L = float(env.edge_length[0])
    >>> t, lo, hi = certified_arcs(env, (0, 0.0, L), [1, 2, 3], [0.0] * 3, [L] * 3)
    >>> t.tolist(), [round(float(v), 4) for v in lo], [round(float(v), 4) for v in hi]
    ([0, 2], [0.0, 2.3562], [0.7854, 3.1416])
    """
    e_s, x0, x1 = int(source[0]), float(source[1]), float(source[2])
    te = np.asarray(edges, dtype=np.int64)
    tu0, tu1 = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    T, (ct, clo, chi) = _arcs_from(env, e_s, x0, x1, te, tu0, tu1)
    if len(ct) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    tt = T[ct]
    k = len(ct)
    a, b, cert = _certify(env, np.full(k, e_s), np.full(k, x0), np.full(k, x1), te[tt],
                          tu0[tt], tu1[tt], clo, chi)
    return tt[cert], a[cert], b[cert]



def _pareto(ivs):
    """Drop intervals contained in another (each kept one is a separate homotopy class)."""
    out = []
    for a in ivs:
        if not any(b[0] <= a[0] and a[1] <= b[1] and b != a for b in ivs) and a not in out:
            out.append(a)
    return out


# --------------------------------------------------------------------------- propagation
def propagate_sets(env: Environment, source, target, lo, hi, *,
                   pad: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Safety (the beam test) and landing interval of stages (vectorised, edge coordinates).

    The landing interval is bounded by the hits of the corner rays (x_hi, lo) and (x_lo, hi)
    (:func:`synth.transition.landing_interval`). A tracked position set is that interval
    padded outward (``pad``, usually ``env.tolerances.pad``) and clipped to the
    target piece: padding makes rounding err on the side of a larger set, clipping keeps it
    where the certificate says the robot is.

    Parameters
    ----------
    env : Environment
    source : Piece
        The source set ``(edge, x_lo, x_hi)`` (arc lengths along the edge); fields scalars
        or (K,) arrays.
    target : Piece
        The target piece ``(edge, u_lo, u_hi)`` the robot must land in.
    lo, hi : (K,) float
        Action intervals (radians).
    pad : float, optional
        Widen the landing interval by this length at both ends and clip it to
        [u_lo, u_hi]. Default: the exact landing interval, not clipped.

    Returns
    -------
    safe : (K,) bool
        :func:`synth.transition.beam_is_safe`.
    land_lo, land_hi : (K,) float
        Landing interval on ``dst_edge`` (arc lengths; meaningful where ``safe``).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> src, dst = Piece(0, 50.0, 100.0), Piece(1, 0.0, 100.0)
    >>> ok, a, b = propagate_sets(env, src, dst, np.pi / 4, np.pi / 4)
    >>> bool(ok[0]), abs(round(float(a[0]), 9)), round(float(b[0]), 9)
    (True, 0.0, 50.0)
    >>> _, a, b = propagate_sets(env, src, dst, np.pi / 4, np.pi / 4, pad=env.tolerances.pad)
    >>> float(a[0]), round(float(b[0]), 9)                    # clipped at 0, widened at 50
    (0.0, 50.000001)
    """
    src_edge, x_lo, x_hi = source
    dst_edge, u_lo, u_hi = target
    i = np.atleast_1d(np.asarray(src_edge, dtype=np.int64))
    j = np.atleast_1d(np.asarray(dst_edge, dtype=np.int64))
    arrs = np.broadcast_arrays(i, j, *(np.asarray(v, dtype=float)
                                       for v in (x_lo, x_hi, u_lo, u_hi, lo, hi)))
    i, j = arrs[0].astype(np.int64), arrs[1].astype(np.int64)
    x_lo, x_hi, u_lo, u_hi, lo, hi = arrs[2:]
    safe = beam_is_safe(env, Piece(i, x_lo, x_hi), Piece(j, u_lo, u_hi), lo, hi)
    f = segment_frames(env.edge_start[i], env.edge_end[i])
    e0 = f.to_local(env.edge_start[j])
    e1 = f.to_local(env.edge_end[j])
    psi = np.arctan2(e1[..., 1] - e0[..., 1], e1[..., 0] - e0[..., 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = landing_interval(e0, psi, x_lo, x_hi, lo, hi)
        # Sorted: a beam that does not land forward (unsafe) may give its corners either way.
        a, b = np.minimum(a, b), np.maximum(a, b)
        if pad is not None:
            a, b = np.maximum(a - pad, u_lo), np.minimum(b + pad, u_hi)
    return safe, a, b


# ------------------------------------------------------------------- sets of pieces
#: A piece whose beam does not land on one edge is bisected at most this many times.
MAX_SPLIT = 10


def whole_boundary(env: Environment) -> tuple[Piece, ...]:
    """Every edge as a piece: the largest start set."""
    return tuple(Piece.whole(env, e) for e in range(env.n_edges))


def merge_pieces(pieces) -> list[Piece]:
    """Union of pieces per edge (overlapping or touching intervals merged).

    >>> merge_pieces([(0, 5.0, 9.0), (0, 1.0, 6.0), (2, 0.0, 1.0)])
    [Piece(edge=0, lo=1.0, hi=9.0), Piece(edge=2, lo=0.0, hi=1.0)]
    """
    out = []
    for e in sorted({p[0] for p in pieces}):
        ivs = sorted((p[1], p[2]) for p in pieces if p[0] == e)
        cur = list(ivs[0])
        for a, b in ivs[1:]:
            if a <= cur[1]:
                cur[1] = max(cur[1], b)
            else:
                out.append(Piece(e, cur[0], cur[1]))
                cur = [a, b]
        out.append(Piece(e, cur[0], cur[1]))
    return out


def _target_edges(env, pieces, lo, hi):
    """Edge hit by the middle ray of each piece (the candidate target of its beam)."""
    e = np.array([p[0] for p in pieces])
    x = np.array([0.5 * (p[1] + p[2]) for p in pieces])
    f = segment_frames(env.edge_start[e], env.edge_end[e])
    th = 0.5 * (lo + hi)
    d = math.cos(th) * f.tangent + math.sin(th) * f.normal
    hits = ray_shoot(env.edge_start, env.edge_end, f.origin + f.tangent * x[:, None], d,
                     next_index=env.edge_next, exclude=e)
    return np.asarray(hits.segment)


def propagate_pieces(env: Environment, pieces, lo: float, hi: float):
    """One bounce of a set of pieces under actions [lo, hi]: the merged image, or None.

    Every piece's beam must land entirely on one edge (a piece is bisected up to
    ``2**MAX_SPLIT`` parts until each part's does); None when some part cannot be certified.
    The localisation planner and its certificate both propagate with this function.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> [tuple(round(v, 3) for v in p[1:]) for p in propagate_pieces(env, [(0, 0.0, 100.0)],
    ...                                                               0.6, 0.6)]
    [(0.0, 68.414)]
    """
    pad = env.tolerances.pad
    todo = [tuple(p) for p in pieces]
    out = []
    for _ in range(MAX_SPLIT + 1):
        if not todo:
            return merge_pieces(out)
        tgt = _target_edges(env, todo, lo, hi)
        e = np.array([p[0] for p in todo])
        ok = tgt >= 0
        tg = np.where(ok, tgt, 0)
        src = Piece(e, np.array([p[1] for p in todo]), np.array([p[2] for p in todo]))
        safe, a, b = propagate_sets(env, src, Piece(tg, 0.0, env.edge_length[tg]), lo, hi,
                                    pad=pad)
        safe &= ok
        nxt = []
        for k in range(len(todo)):
            if safe[k]:
                out.append((int(tg[k]), float(a[k]), float(b[k])))
            else:
                p = todo[k]
                m = 0.5 * (p[1] + p[2])
                nxt += [(p[0], p[1], m), (p[0], m, p[2])]
        todo = nxt
    return None
