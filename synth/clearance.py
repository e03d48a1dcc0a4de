"""Clearance: beams that pass every wall by a margin D and land at least D inside.

Issue 11's definition, for a stage from a source piece to a target piece with actions
[lo, hi] and an environment whose :attr:`~synth.environment.Environment.clearance` is D:

1. both corner rays land at least D inside the target piece (so every ray does: the beam
   lands between them, DESIGN §3);
2. every vertex of P above the source's line and on the source's side of the target's
   line or on that line (the target's own corners, which a beam landing just past one at a
   slant passes closer than it lands), or less than D below the source's line beyond the
   source piece (the corner at the source's end, a wall turning away by a little, that the
   beam passes) and on the source's side of the target's line, is at distance >= D from
   the beam quadrilateral Q; for such a vertex outside Q the nearest point of Q lies on one
   of Q's two side segments (the corner rays), so the test is its distance to those two
   segments;
3. both corner hits are at distance >= D from every edge other than the source's and the
   target's: with 2., this bounds the distance from every such edge to the beam's far end
   (the nearest points of a segment and a convex polygon include a vertex of one of them).

The beam's start on the source wall is not held to D: the robot stands on that wall. But
a corner under an end of the source piece where the wall turns away (reflex, or straight)
is passed no closer than the robot stood, whatever the target: no ray of the beam heads
towards it (``lo >= π/2`` at the piece's far end, ``hi <= π/2`` at
its start; :func:`end_corners`, :func:`end_vertex_ok`). Without this a start set ending at
such a corner let the robots near it skim past it, less than D away (fuzzing found
localisations doing so); a piece ending short of the corner holds the corner to D (test 2,
"beyond"). A convex corner under the piece's end is held so too, towards every target but
the wall beyond it (whose line runs through it): a beam leaning towards it skims that wall.
When D is 0 every test passes, so a clearance-free environment gives exactly today's answers.

:func:`clearance_ok` is the float test :func:`synth.transition.beam_is_safe` runs when the
environment has a clearance; :func:`clearance_bounds` narrows an exact safe interval to the
widest one meeting 1.-3. (closed forms: a ray at heading θ from a point p passes a vertex w
at distance |w - p| sin(θ - θ_w) while the angle is below π/2, so θ >= θ_w + asin(D / |w - p|)
keeps it D away; a landing point moves monotonically along the target as θ turns). The
certificate :func:`synth.certify.certify_plan` re-decides the same three tests exactly.

Why a module of its own: both the beam test (:mod:`synth.transition`) and the interval
search (:mod:`synth.safety`) need it, and it needs nothing but the environment's arrays.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["clearance_ok", "clearance_bounds", "end_corners", "end_vertex_ok",
           "hit_clearance_ok", "inset", "segment_distance", "vertex_clearance_ok"]


def inset(u0, u1, D: float):
    """The piece [u0, u1] of a segment (arc lengths) less ``D`` at each end: where a beam
    leaves from, and lands on, at clearance D. One definition for every stage (the graph's
    cull of pairs that can never carry an interval, certification's sources,
    :func:`synth.transition.beam_is_safe`'s targets), so they agree to the bit on which
    pieces are empty: those with ``not (u0 + D < u1 - D)``.

    Examples
    --------
    >>> inset(0.0, 1.0, 0.25), inset(0.0, 0.5, 0.25)
    ((0.25, 0.75), (0.25, 0.25))
    """
    return u0 + D, u1 - D


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``[a, b]`` (broadcast over leading axes).

    Examples
    --------
    >>> segment_distance(np.array([[0.0, 1.0], [3.0, 0.0]]), np.array([0.0, 0.0]),
    ...                  np.array([2.0, 0.0])).tolist()
    [1.0, 1.0]
    """
    ab = b - a
    ap = p - a
    den = np.maximum(np.sum(ab * ab, axis=-1), 1e-300)
    t = np.clip(np.sum(ap * ab, axis=-1) / den, 0.0, 1.0)
    d = ap - ab * t[..., None]
    return np.hypot(d[..., 0], d[..., 1])


def _considered(verts, x_lo, x_hi, j0, nj, tol, D):
    """The vertices test 2 holds to D: above the source's line, or less than D below it
    beyond the source piece (a corner at the source's end, or a wall turning away from it
    by a little, that the beam passes), and strictly on the source's side of the target's
    line."""
    y = verts[..., 1]
    x = verts[..., 0]
    beyond = (y > -D) & ((x < x_lo[:, None] - tol) | (x > x_hi[:, None] + tol))
    return _held(y, np.sum((verts - j0[:, None, :]) * nj[:, None, :], axis=-1), beyond, tol)


def _held(y, s, beyond, tol):
    """Test 2's vertex rule from a vertex's height ``y`` above the source's line, its signed
    distance ``s`` from the target's line (positive on the source's side) and whether it
    lies just below the source's line beyond the source piece (``beyond``). A vertex above
    the source's line is held when it lies on the target's line too: the target's own
    corner, which a beam landing just past it at a slant passes closer than it lands (the
    target's corner shared with the source stays free: it lies on the source's line)."""
    front = s > tol
    return ((y > tol) & (front | (s >= -tol))) | (beyond & front)


def clearance_ok(verts, E0, E1, a, b, h_r, h_l, j0, nj, skip, D: float, tol: float,
                 ends=None):
    """Tests 2. and 3. of the module doc for K beams, in their sources' frames.

    Parameters
    ----------
    verts : (K, n, 2)
        The environment's vertices in each beam's source frame.
    E0, E1 : (K, m, 2)
        Edge ends in those frames.
    a, b : (K, 2)
        The source piece's ends (on the x axis).
    h_r, h_l : (K, 2)
        Corner hits of the rays (x_hi, lo) and (x_lo, hi).
    j0, nj : (K, 2)
        A point of the target's line and its unit left normal (towards the source).
    skip : (K, m) bool
        The source's and the target's own edges.
    D : float
        The clearance.
    tol : float
        Length tolerance: a vertex within it of the source's or the target's line is on it.
    ends : ((K,) bool, (K,) bool), optional
        :func:`end_corners` of the rows: the piece ends, or starts, at a corner where the
        wall turns away (default: none does).

    Returns
    -------
    (K,) bool

    Examples
    --------
    A beam straight up from [0, 1] to the line y = 2, with a vertex at (1.5, 1):

    >>> one = lambda *r: np.array([r], float)
    >>> ok = lambda D: clearance_ok(one([1.5, 1.0]), one([9.0, 9.0]), one([9.0, 10.0]),
    ...                             one(0, 0), one(1, 0), one(1, 2), one(0, 2), one(0, 2),
    ...                             one(0, -1), np.zeros((1, 1), bool), D, 1e-9)
    >>> bool(ok(0.4)[0]), bool(ok(0.6)[0])
    (True, False)
    """
    if D <= 0:
        return np.ones(len(a), dtype=bool)
    return (vertex_clearance_ok(verts, a, b, h_r, h_l, j0, nj, D, tol, ends)
            & hit_clearance_ok(E0, E1, h_r, h_l, skip, D, tol))


def vertex_clearance_ok(verts, a, b, h_r, h_l, j0, nj, D: float, tol: float,
                        ends=None) -> np.ndarray:
    """Test 2. of :func:`clearance_ok` alone (the same arguments): (K,) bool. ``ends``:
    :func:`end_corners` of the rows (None: no piece ends at a corner that turns away)."""
    considered = _considered(verts, a[:, 0], b[:, 0], j0, nj, tol, D)
    d_r = segment_distance(verts, b[:, None, :], h_r[:, None, :])
    d_l = segment_distance(verts, a[:, None, :], h_l[:, None, :])
    ok = ~(considered & (np.minimum(d_r, d_l) < _limit(D, tol))).any(axis=1)
    return ok if ends is None else ok & end_vertex_ok(*ends, a, b, h_r, h_l, tol)


def end_corners(env, i, x_lo, x_hi, tol: float, j0=None, nj=None):
    """Per row (source edge ``i``, piece [x_lo, x_hi]): whether the piece ends (``at_b``) or
    starts (``at_a``) within ``tol`` of a corner of its edge that :func:`end_vertex_ok`
    rules on (module doc): one where the wall turns away (the neighbouring edge's far end
    lies on or below the source's line: a reflex or a straight corner), whatever the target
    (one whose line runs through such a corner is never reached from it); and, given the
    target's line through ``j0`` with unit normal ``nj`` towards the source (source frame,
    per row), a convex corner strictly on the source's side of that line. A beam that
    leans towards a convex corner (of a wall rising at more than a right angle) skims the
    wall beyond it; one into that wall, the target, lies on the corner's line and is free.

    Examples
    --------
    The step's upper floor (edge 0, from (0, 2) to (4, 2)) ends where the wall drops, and
    starts where the left wall rises (convex: held towards the right wall only):

    >>> from synth.environment import Environment
    >>> step = Environment([[0, 2], [4, 2], [4, 0], [10, 0], [10, 10], [0, 10]])
    >>> at_b, at_a = end_corners(step, [0], [0.0], [4.0], 1e-9)
    >>> bool(at_b[0]), bool(at_a[0])
    (True, False)
    >>> one = lambda *r: np.array([r], float)
    >>> [bool(v[0]) for v in end_corners(step, [0], [0.0], [4.0], 1e-9, one(10, -2),
    ...                                  one(-1, 0))]
    [True, True]
    """
    i = np.asarray(i, dtype=np.int64)
    x_lo, x_hi = np.asarray(x_lo, float), np.asarray(x_hi, float)
    o = env.edge_start[i]
    t = (env.edge_end[i] - o) / env.edge_length[i][:, None]
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)

    def frame(p):
        rel = p - o
        return np.stack([np.sum(rel * t, 1), np.sum(rel * nrm, 1)], 1)
    out = []
    # The far end: the edge's end vertex, the next edge's far end; the start: the edge's
    # start vertex (the frame's origin), the previous edge's far end.
    for corner, far, px in ((env.edge_end[i], env.edge_end[env.edge_next[i]], x_hi),
                            (o, env.edge_start[env.edge_prev[i]], x_lo)):
        C, F = frame(corner), frame(far)
        held = F[:, 1] <= tol
        if j0 is not None:
            held = held | (np.sum((C - j0) * nj, axis=1) > tol)
        out.append((np.abs(C[:, 0] - px) <= tol) & (np.abs(C[:, 1]) <= tol) & held)
    return out[0], out[1]


def end_vertex_ok(at_b, at_a, a, b, h_r, h_l, tol: float) -> np.ndarray:
    """The rule for a corner under an end of the source piece (module doc,
    :func:`end_corners`): where ``at_b`` (the corner at the far end b), the right corner ray
    (b to h_r) must not head towards +x (beyond ``tol``); where ``at_a``, the left one (a to
    h_l) not towards -x. Every other ray of the beam turns further away. Frames as
    :func:`clearance_ok`'s; (K,) bool.

    Examples
    --------
    From [0, 1] ending at a corner, a beam leaning towards it fails, one leaning away passes:

    >>> one = lambda *r: np.array([r], float)
    >>> yes = np.array([True])
    >>> bool(end_vertex_ok(yes, ~yes, one(0, 0), one(1, 0), one(1.5, 2), one(0, 2), 1e-9)[0])
    False
    >>> bool(end_vertex_ok(yes, ~yes, one(0, 0), one(1, 0), one(0.9, 2), one(0, 2), 1e-9)[0])
    True
    """
    return ~((at_b & (h_r[:, 0] - b[:, 0] > tol)) | (at_a & (a[:, 0] - h_l[:, 0] > tol)))


def hit_clearance_ok(E0, E1, h_r, h_l, skip, D: float, tol: float) -> np.ndarray:
    """Test 3. of :func:`clearance_ok` alone, against every edge (the same arguments):
    (K,) bool. :func:`synth.transition._hit_clearance_pairs` is its culled form."""
    ok = np.ones(len(h_r), dtype=bool)
    for h in (h_r, h_l):
        d = segment_distance(h[:, None, :], E0, E1)
        ok &= ~((d < _limit(D, tol)) & ~skip).any(axis=1)
    return ok


def _limit(D: float, tol: float) -> float:
    # Within ``tol`` of D counts as D: a source piece that ends exactly D before a corner
    # (the graph's) passes that corner at exactly D, and a rounding must not decide it.
    return D - tol


def _stretches(env, e: int, D: float):
    """Where on edge ``e``'s line a landing point is within D of another edge (test 3.): per
    other edge g, the open interval of arc length (from e's start) within D of g, as (the
    edges g, (k, 2) intervals), only the non-empty ones. The points of a line within D of a
    segment are an interval (the line meets a convex stadium): the union of a strip part and
    two discs, solved in closed form."""
    S, T = env.edge_start, env.edge_end
    p0 = S[e]
    t = (T[e] - p0) / env.edge_length[e]
    others = np.array([g for g in range(env.n_edges) if g != e], dtype=np.int64)
    e0, e1 = S[others], T[others]
    L = env.edge_length[others]
    u = (e1 - e0) / L[:, None]
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)
    lo = np.full(len(others), np.inf)
    hi = np.full(len(others), -np.inf)
    # Strip: 0 <= (P - e0).u <= L and |(P - e0).n| < D, with P = p0 + s t (linear in s).
    al, be = np.sum((p0 - e0) * u, 1), u @ t
    ga, de = np.sum((p0 - e0) * n, 1), n @ t
    s_lo = np.full(len(others), -np.inf)
    s_hi = np.full(len(others), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for c0, c1, v0, v1 in ((al, be, 0.0, L), (ga, de, -D, D)):
            # v0 <= c0 + s c1 <= v1
            par = np.abs(c1) < 1e-15
            ra, rb = (v0 - c0) / c1, (v1 - c0) / c1
            s_lo = np.where(par, np.where((c0 >= v0) & (c0 <= v1), s_lo, np.inf),
                            np.maximum(s_lo, np.minimum(ra, rb)))
            s_hi = np.where(par, np.where((c0 >= v0) & (c0 <= v1), s_hi, -np.inf),
                            np.minimum(s_hi, np.maximum(ra, rb)))
    strip = s_lo < s_hi
    lo = np.where(strip, np.minimum(lo, s_lo), lo)
    hi = np.where(strip, np.maximum(hi, s_hi), hi)
    for c in (e0, e1):  # |p0 + s t - c|^2 < D^2
        q = p0 - c
        bq = q @ t
        disc = bq * bq - (np.sum(q * q, 1) - D * D)
        has = disc > 0
        r = np.sqrt(np.where(has, disc, 0.0))
        lo = np.where(has, np.minimum(lo, -bq - r), lo)
        hi = np.where(has, np.maximum(hi, -bq + r), hi)
    keep = lo < hi
    return others[keep], np.stack([lo[keep], hi[keep]], axis=1)


def _merged(iv: np.ndarray) -> np.ndarray:
    """Open intervals (k, 2) as sorted disjoint ones (their union)."""
    iv = iv[np.argsort(iv[:, 0])] if len(iv) else iv.reshape(0, 2)
    merged: list[list[float]] = []
    for x, y in iv.tolist():
        if merged and x <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], y)
        else:
            merged.append([x, y])
    return np.array(merged, dtype=float).reshape(-1, 2)


def _exclusion_keys(env, se, te, D: float):
    """Test 3's stretches for rows (source edge ``se``, target edge ``te``): a dict of
    stretch tables and each row's key in it.

    Test 3 holds the corner hits to D from every edge but the source's and the target's,
    so a row whose source edge comes within D of its target's line has stretches of its
    own: the union over the other edges (key ``n_edges + k``); every other row reads its
    target's union over all edges but the target (key ``te``).

    Examples
    --------
    The square's bottom edge 0 is within 10 of its two neighbours near both corners; a
    stage from edge 1 (a neighbour) is not held to edge 1:

    >>> from synth.model_files import load_environment
    >>> excl, key = _exclusion_keys(load_environment("square"), [2, 1], [0, 0], 10.0)
    >>> [excl[int(k)].round(6).tolist() for k in key]
    [[[-10.0, 10.0], [90.0, 110.0]], [[-10.0, 10.0]]]
    """
    se, te = np.asarray(se, np.int64), np.asarray(te, np.int64)
    key = te.copy()
    excl: dict[int, np.ndarray] = {}
    fresh = env.n_edges
    for e in np.unique(te).tolist():
        g, iv = _stretches(env, e, D)
        excl[e] = _merged(iv)
        rows = np.flatnonzero(te == e)
        for s in np.intersect1d(se[rows], g).tolist():
            excl[fresh] = _merged(iv[g != s])
            key[rows[se[rows] == s]] = fresh
            fresh += 1
    return excl, key


def _off_exclusions(lo, hi, x0, x1, J, tdl, j, excl):
    """Test 3 for a batch of rows: the right corner ray (from x1 at heading lo) and the left
    one (from x0 at hi) meet the target edge's line at arc u; when u lies in an exclusion
    stretch of the target (:func:`_exclusion_keys`), the bound moves to the heading of
    the stretch's far end (the right one beyond it, the left one before it); an unbounded
    stretch leaves nothing. Rows, corners and stretches in one pass: (row, stretch) pairs of
    the row's target edge, at most one stretch holding u (they are disjoint). ``excl`` is
    :func:`_exclusion_keys`' dict or its :func:`_exclusion_table`."""
    lo, hi = lo.copy(), hi.copy()
    n = len(lo)
    cnt, first, flat = _exclusion_table(excl) if isinstance(excl, dict) else excl
    j = np.asarray(j, dtype=np.int64)
    counts = cnt[j]
    live = (counts > 0) & (lo < hi)
    if not live.any():
        return lo, hi
    counts = np.where(live, counts, 0)
    row = np.repeat(np.arange(n), counts)
    # Each row's stretches in their order, rows in theirs: flat[first[j] + 0, 1, ...].
    at = np.arange(len(row)) - np.repeat(np.cumsum(counts) - counts, counts)
    ex = flat[first[j][row] + at]
    killed = np.zeros(n, dtype=bool)
    bound = {}
    for which, px, th in (("r", x1, lo.copy()), ("l", x0, hi.copy())):
        d0, d1 = np.cos(th), np.sin(th)
        den = d0 * tdl[:, 1] - d1 * tdl[:, 0]
        ok = np.abs(den) >= 1e-300
        r0, r1 = J[:, 0] - px, J[:, 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            # The arc on the target edge's line: (px, 0) + s d = J + u tdl, by Cramer's rule
            # (the determinant of [d, -tdl] is -den).
            u = (d1 * r0 - d0 * r1) / den
        ur = u[row]
        hit = ok[row] & (ex[:, 0] < ur) & (ur < ex[:, 1])
        got = np.full(n, -1, dtype=np.int64)
        got[row[hit][::-1]] = np.nonzero(hit)[0][::-1]   # the (only) stretch holding u
        has = got >= 0
        u2 = np.where(has, ex[np.maximum(got, 0), 1 if which == "r" else 0], 0.0)
        inf = has & ~np.isfinite(u2)
        u2 = np.where(inf, 0.0, u2)
        p = J + tdl * u2[:, None]
        h = _heading(px, p[:, 0], p[:, 1])
        bound[which] = (has & ~inf & ~killed, h, p[:, 1])
        killed |= inf
    m, h, _ = bound["r"]
    lo = np.where(m, np.maximum(lo, h), lo)
    m, h, py = bound["l"]
    hi = np.where(m, np.minimum(hi, np.where(py > 0, h, 0.0)), hi)
    lo = np.where(killed, math.pi, lo)
    hi = np.where(killed, 0.0, hi)
    return lo, hi


def _exclusion_table(excl: dict):
    """:func:`_exclusion_keys`' dict as arrays indexed by key: stretch count, index of
    the first stretch in ``flat``, and ``flat`` (k, 2), every edge's stretches in order."""
    size = max(excl, default=-1) + 1
    cnt = np.zeros(size, dtype=np.int64)
    for e, iv in excl.items():
        cnt[e] = len(iv)
    first = np.cumsum(cnt) - cnt
    flat = np.zeros((int(cnt.sum()), 2))
    for e, iv in excl.items():
        flat[first[e]: first[e] + len(iv)] = iv
    return cnt, first, flat


def _heading(px, x, y):
    """Heading (rad) from source point (px, 0) to (x, y); π where y <= 0 (not reachable)."""
    return np.where(y > 0, np.arctan2(y, x - px), math.pi)


#: Evaluate test 2's vertex bounds on every (row, vertex) pair (the reference the tests
#: compare the strip-filtered evaluation with).
_DENSE_VERTEX_BOUNDS = False
#: Run the strip filter on (rows x vertices) matrices, as first written, instead of on the
#: pairs :func:`_strip_pairs` keeps (the reference the tests compare with).
_MATRIX_STRIP = False
#: A vertex farther than this factor times D beside a corner ray (or clearly on its other
#: side) cannot move that ray's bound: it is dropped before the trigonometry, which then
#: runs on the thin strips along the two corner rays only.
_STRIP = 1.01


def _vertex_bounds(verts, frame, o, t, nrm, x0, x1, J, nj, lo0, hi0, tol, D, mid,
                   dense=False):
    """Test 2 for a batch of rows: the lowest right heading and the highest left heading the
    vertices allow (-inf / +inf where none binds).

    A vertex at distance r and heading θ_w from the right corner (x1, 0), right of the beam
    (θ_w <= lo0), raises the right bound to θ_w + asin(D / r) (π when r <= D). That exceeds
    lo0 only when the vertex lies less than D beside the corner ray's line (r sin(lo0 - θ_w)
    < D; one below the source's line counts at heading 0 or π, as in the exact test), so
    the pairs outside the two strips along the corner rays are dropped by a
    conservative cross-product test first; the exact arithmetic on the rest is the dense
    one's, value for value, and a maximum (minimum) over fewer terms that are all below lo0
    (above hi0) leaves max(lo0, bound) (min(hi0, bound)) unchanged. Rows with one source
    edge (``frame``) share its frame: the vertices are moved into it once, and only those
    less than D below its line (the only ones test 2 considers) enter the row tests.
    ``dense``: every (row, vertex) pair, each row in its own frame (the reference).
    ``mid`` (per row, the target piece's middle as arc length on the target's line from
    ``J``): vertices on the target's line bind where a corner ray passes them before it
    lands (:func:`_passed_first`).
    """
    K = len(x0)
    low, high = np.full(K, -np.inf), np.full(K, np.inf)
    if dense:
        vx = verts[None, :, 0] - o[:, 0, None]
        vy = verts[None, :, 1] - o[:, 1, None]
        X = vx * t[:, 0, None] + vy * t[:, 1, None]           # vertices in each row's frame
        Y = vx * nrm[:, 0, None] + vy * nrm[:, 1, None]
        _bind(np.arange(K), X, Y, x0, x1, J, nj, lo0, hi0, mid, tol, D, low, high,
              strip=False)
        return low, high
    for f in np.unique(frame):
        rows = np.flatnonzero(frame == f)
        q = rows[0]
        vx = verts[:, 0] - o[q, 0]
        vy = verts[:, 1] - o[q, 1]
        X = vx * t[q, 0] + vy * t[q, 1]
        Y = vx * nrm[q, 0] + vy * nrm[q, 1]
        cols = np.flatnonzero(Y > -D)
        if len(cols):
            _bind(rows, X[None, cols], Y[None, cols], x0, x1, J, nj, lo0, hi0, mid, tol, D,
                  low, high, strip=True)
    return low, high


def _bound_rays(out, rows, ray, yc, yy, ddx, sign: float, D: float, tol: float) -> None:
    """Raise (``sign`` > 0, the right corner ray) or lower (the left one) each row's bound in
    ``out`` to the heading that passes the vertex at (``ddx``, ``yy``) from the ray's foot by
    D, for the vertices the ray ``ray`` (per pair) does not already pass on their far side.

    A vertex within ``tol`` of D from the foot is passed at D (as :func:`_limit` has it for
    the beam test): the graph's sources start exactly D from the corner at their segment's
    end, and every ray that turns away from that corner passes it by D (the bound is
    θ_w ∓ π/2). Only a vertex nearer than that allows no heading."""
    th = np.arctan2(yc, ddx)
    r = np.hypot(yy, ddx)
    lim = _limit(D, tol)
    with np.errstate(invalid="ignore", divide="ignore"):
        if sign > 0:
            ok = th <= ray + 1e-12
            need = np.where(r >= lim, th + np.arcsin(np.minimum(1.0, D / r)), math.pi)
        else:
            ok = th >= ray - 1e-12
            need = np.where(r >= lim, th - np.arcsin(np.minimum(1.0, D / r)), 0.0)
    (np.maximum if sign > 0 else np.minimum).at(out, rows[ok], need[ok])


def _passed_first(ddx, yy, px, ray, J, nj, s, mid, tol):
    """For test 2's bounds: whether a corner ray from (px, 0) at heading ``ray`` may pass
    the vertex at (px + ddx, yy) before it lands, per pair. Always, unless the vertex lies
    on the target's line (``s``, its signed distance from it, within ``tol``): then only
    when the ray runs along the line away from it (the vertex on the side of ``mid``, the
    target piece's middle as arc length from ``J``, that the ray comes from). Otherwise
    the vertex lies beyond the landing, the nearest point of the ray's segment is the
    landing point, which the landing bound holds, and the asin bound of the endless ray
    would hold it to D across where the segment stops short."""
    on = np.abs(s) <= tol
    tx, ty = nj[:, 1], -nj[:, 0]                     # the target's direction
    along = (ddx + px - J[:, 0]) * tx + (yy - J[:, 1]) * ty
    dt = np.cos(ray) * tx + np.sin(ray) * ty
    return ~on | ((along < mid) & (dt > 0)) | ((along > mid) & (dt < 0))


def _bind(rows, X, Y, x0, x1, J, nj, lo0, hi0, mid, tol, D, low, high, strip: bool) -> None:
    """:func:`_vertex_bounds` on ``rows`` with the vertices ``X``, ``Y`` in their frame
    (one row of them broadcast to every row, or one per row): ``low``, ``high`` updated.
    ``strip`` (one row of vertices): :func:`_bind_pairs` on the (row, vertex) pairs that
    :func:`_strip_pairs` keeps, instead of the (rows x vertices) matrices."""
    if strip and X.shape[0] == 1 and not _MATRIX_STRIP:
        _bind_pairs(rows, X[0], Y[0], x0, x1, J, nj, lo0, hi0, mid, tol, D, low, high)
        return
    x0, x1, J, nj, lo0, hi0, mid = (v[rows] for v in (x0, x1, J, nj, lo0, hi0, mid))
    beyond = (Y > -D) & ((X < x0[:, None] - tol) | (X > x1[:, None] + tol))
    S = (X - J[:, 0, None]) * nj[:, 0, None] + (Y - J[:, 1, None]) * nj[:, 1, None]
    considered = _held(Y, S, beyond, tol)
    Yc = np.maximum(Y, 0.0)  # a vertex on the source's line: heading 0 or pi
    for px, ray, sign, out in ((x1, lo0, 1.0, low), (x0, hi0, -1.0, high)):
        dx = X - px[:, None]
        keep = considered
        if strip:
            # Signed distance beside the corner ray's line, positive on the side that binds
            # (right of the right ray, left of the left one); |dx| + |Y| bounds r.
            # A vertex below the line is taken at heading 0 or π, as the exact test does:
            # its distance there is r sin(ray) >= |dx| sin(ray), so Yc keeps it when it binds.
            side = sign * (dx * np.sin(ray)[:, None] - Yc * np.cos(ray)[:, None])
            keep = considered & (side < _STRIP * D + tol) & (
                side > -1e-9 * (np.abs(dx) + Yc) - tol)
        row, col = np.nonzero(keep)
        ddx = dx[row, col]
        yy = Y[0, col] if X.shape[0] == 1 else Y[row, col]
        first = _passed_first(ddx, yy, px[row], ray[row], J[row], nj[row], S[row, col],
                              mid[row], tol)
        row, col, ddx, yy = row[first], col[first], ddx[first], yy[first]
        yc = Yc[0, col] if X.shape[0] == 1 else Yc[row, col]
        _bound_rays(out, rows[row], ray[row], yc, yy, ddx, sign, D, tol)


def _strip_pairs(X, Yc, px, sn, cs, sign: float, lo_b: float, hi_b: float):
    """A superset of the (row, vertex) pairs whose side value
    ``sign * ((X - px) * sn - Yc * cs)``, as :func:`_bind_pairs` rounds it, lies in
    (lo_b, hi_b).

    |side - mid| for every pair is one float32 matrix product (s, -c, -p s - mid) x
    (X, Yc, 1), mid the middle of the range, compared with its half width widened by a bound
    on the difference: the float32 inputs and each of the product's multiplications and
    sums are off by at most 2^-24 relative to the sum of the terms' magnitudes, at most
    |X| + |Yc| + |px| + |mid| (|sn|, |cs| <= 1), and the float64 value by far less; six such
    roundings stay below 4e-7 of that sum, so a margin of 1e-6 of it (and 1e-30 for
    underflow) keeps every pair the float64 test can keep, in any summation order.
    Coordinates beyond 1e30 (float32 overflow) keep every pair.
    """
    mid, half = 0.5 * (lo_b + hi_b), 0.5 * (hi_b - lo_b)
    m = float(np.abs(X).max(initial=0.0) + np.abs(Yc).max(initial=0.0)
              + np.abs(px).max(initial=0.0) + abs(mid) + half)
    n = len(X)
    if not m < 1e30:
        return np.repeat(np.arange(len(px)), n), np.tile(np.arange(n), len(px))
    A = np.empty((3, n), dtype=np.float32)
    A[0], A[1], A[2] = X, Yc, 1.0
    B = np.empty((len(px), 3), dtype=np.float32)
    B[:, 0], B[:, 1], B[:, 2] = sign * sn, -sign * cs, -sign * (px * sn) - mid
    lim = np.float32(half + 1e-6 * m + 1e-30)
    # Products of at most ~60k entries: small enough to stay in cache, and for OpenBLAS to
    # run them on one thread (its threads spin and stall on a busy machine).
    block = max(1, 60000 // n)
    rows, cols = [], []
    for r0 in range(0, len(px), block):
        S = B[r0: r0 + block] @ A                      # side - mid, (rows, vertices)
        np.abs(S, out=S)
        flat = np.flatnonzero(S < lim)
        row = flat // n
        rows.append(row + r0)
        cols.append(flat - row * n)
    return np.concatenate(rows), np.concatenate(cols)


def _bind_pairs(rows, X, Y, x0, x1, J, nj, lo0, hi0, mid, tol, D, low, high) -> None:
    """:func:`_bind` with ``strip`` for vertices ``X``, ``Y`` (n,) shared by all ``rows``:
    the same tests and bounds, value for value, on the pairs :func:`_strip_pairs` keeps
    (a superset of those the strip test keeps); the others cannot pass the strip test, and
    the maximum (minimum) over the kept pairs is the same whatever their order."""
    x0, x1, J, nj, lo0, hi0, mid = (v[rows] for v in (x0, x1, J, nj, lo0, hi0, mid))
    Yc = np.maximum(Y, 0.0)
    # The strip test's lower limit -1e-9 (|dx| + Yc) - tol is at least this (|dx| is at
    # most (|X| + |px|)(1 + 2^-52)).
    span = float(np.abs(X).max(initial=0.0) + Yc.max(initial=0.0))
    for px, ray, sign, out in ((x1, lo0, 1.0, low), (x0, hi0, -1.0, high)):
        sn, cs = np.sin(ray), np.cos(ray)
        lo_b = -1e-9 * 1.000001 * (span + float(np.abs(px).max(initial=0.0))) - tol
        row, col = _strip_pairs(X, Yc, px, sn, cs, sign, lo_b, _STRIP * D + tol)
        Xp, Yp, Ycp = X[col], Y[col], Yc[col]
        ddx = Xp - px[row]
        side = sign * (ddx * sn[row] - Ycp * cs[row])
        beyond = (Yp > -D) & ((Xp < x0[row] - tol) | (Xp > x1[row] + tol))
        Sp = (Xp - J[row, 0]) * nj[row, 0] + (Yp - J[row, 1]) * nj[row, 1]
        held = _held(Yp, Sp, beyond, tol) & _passed_first(ddx, Yp, px[row], ray[row], J[row],
                                                          nj[row], Sp, mid[row], tol)
        keep = (held & (side < _STRIP * D + tol)
                & (side > -1e-9 * (np.abs(ddx) + Ycp) - tol))
        row, ddx, yc, yy = row[keep], ddx[keep], Ycp[keep], Yp[keep]
        _bound_rays(out, rows[row], ray[row], yc, yy, ddx, sign, D, tol)


def clearance_bounds(env, se, sx0, sx1, te, tu0, tu1, lo0, hi0, D: float):
    """The widest sub-interval of each exact safe interval [lo0, hi0] meeting tests 1.-3.

    All arrays have shape (K,): source edge and piece [sx0, sx1], target edge and piece
    [tu0, tu1], and the interval. The right end is raised past every vertex right of the
    beam (θ >= θ_w + asin(D / r)), to the heading landing D inside the target, and past any
    stretch of the target within D of another edge; the left end likewise. Returns
    ``(lo, hi)``; an interval with nothing left has ``lo >= hi``. The answer is a candidate:
    the beam test (:func:`clearance_ok` inside :func:`synth.transition.beam_is_safe`)
    certifies it.

    Examples
    --------
    From the middle of the square's bottom edge, [40, 60], to its top edge (height 100): the
    corner rays must land 10 inside the top edge, so the ray from 60 reaches x <= 90 at
    most (cot lo <= 0.3) and the one from 40 x >= 10 (cot hi >= -0.3):

    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> lo, hi = clearance_bounds(env, [0], [40.0], [60.0], [2], [0.0], [100.0],
    ...                           [np.pi / 4], [3 * np.pi / 4], 10.0)
    >>> [round(math.degrees(float(v)), 4) for v in (lo[0], hi[0])]
    [73.3008, 106.6992]
    """
    se, te = np.asarray(se, np.int64), np.asarray(te, np.int64)
    sx0, sx1, tu0, tu1, lo0, hi0 = (np.asarray(v, float) for v in (sx0, sx1, tu0, tu1, lo0,
                                                                     hi0))
    K = len(se)
    lo, hi = lo0.copy(), hi0.copy()
    if D <= 0 or K == 0:
        return lo, hi
    tol = env.tolerance
    excl, key = _exclusion_keys(env, se, te, D)
    excl = _exclusion_table(excl)
    step = 8192  # rows are independent: the step only bounds the batch's memory
    for c0 in range(0, K, step):
        sl = slice(c0, min(K, c0 + step))
        i, j = se[sl], te[sl]
        o = env.edge_start[i]
        t = (env.edge_end[i] - o) / env.edge_length[i][:, None]
        nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
        tj = (env.edge_end[j] - env.edge_start[j]) / env.edge_length[j][:, None]
        rel = env.edge_start[j] - o
        J = np.stack([rel[:, 0] * t[:, 0] + rel[:, 1] * t[:, 1],
                      rel[:, 0] * nrm[:, 0] + rel[:, 1] * nrm[:, 1]], 1)  # target start
        tdl = np.stack([tj[:, 0] * t[:, 0] + tj[:, 1] * t[:, 1],
                        tj[:, 0] * nrm[:, 0] + tj[:, 1] * nrm[:, 1]], 1)  # target direction
        nj = np.stack([-tdl[:, 1], tdl[:, 0]], 1)
        x0, x1 = sx0[sl], sx1[sl]
        low, high = _vertex_bounds(env.vertices, i, o, t, nrm, x0, x1, J, nj, lo0[sl], hi0[sl],
                                   tol, D, 0.5 * (tu0[sl] + tu1[sl]),
                                   dense=_DENSE_VERTEX_BOUNDS)
        # A piece ending at a corner that end_corners holds: no ray may head towards it.
        at_b, at_a = end_corners(env, i, x0, x1, tol, J, nj)
        low[at_b] = np.maximum(low[at_b], 0.5 * math.pi)
        high[at_a] = np.minimum(high[at_a], 0.5 * math.pi)
        # A landing limit below the source's line bounds nothing when the target rises
        # through the line there (every reachable point lies beyond it) and leaves nothing
        # when the target descends (every reachable point lies before it).
        up = tdl[:, 1] > 0
        land = J + tdl * (tu0[sl] + D)[:, None]
        low = np.maximum(low, np.where(land[:, 1] > 0, _heading(x1, land[:, 0], land[:, 1]),
                                       np.where(up, 0.0, math.pi)))
        lo[sl] = np.maximum(lo[sl], low)
        land = J + tdl * (tu1[sl] - D)[:, None]
        hy = np.where(land[:, 1] > 0, np.arctan2(land[:, 1], land[:, 0] - x0),
                      np.where(up, 0.0, math.pi))
        high = np.minimum(high, hy)
        hi[sl] = np.minimum(hi[sl], high)
        # Test 3: move a corner hit out of any stretch of the target near another edge.
        lo[sl], hi[sl] = _off_exclusions(lo[sl], hi[sl], x0, x1, J, tdl, key[sl], excl)
    return lo, hi
