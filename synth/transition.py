"""One transition between two boundary segments: frame, beam, hit map, contraction.

Frame (DESIGN §3): the source segment s lies on the x-axis from (0, 0) to (ℓ, 0), free space
above. A ray leaving (x, 0) with heading θ has direction ∝ (cot θ, 1); with c = cot θ the
landing arc length on a target segment j (measured from j's start) is affine in x:

    u(x) = (x + c·J0_y − J0_x) / (cos ψ − c·sin ψ),

where J0 is j's start in the frame and ψ the direction of j relative to s. Its slope
m = 1 / (cos ψ − c·sin ψ) is the contraction coefficient's signed version (Def. 11).

The beam of positions [x_lo, x_hi] and actions [lo, hi] is the quadrilateral
Q = (x_lo, x_hi, hit(x_hi, lo), hit(x_lo, hi)). :func:`beam_is_safe` is the test (in floats,
with a margin of ``env.tolerances.certify``) used to certify every interval synth reports:
both corner hits on j, no vertex of P in Q (sides included), no edge crossing Q's sides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth import _native
from synth._arrays import per_row, runs
from synth.clearance import (
    _held,
    _limit,
    clearance_ok,
    end_corners,
    end_vertex_ok,
    inset,
    segment_distance,
)

__all__ = [
    "Frame",
    "segment_frames",
    "hit_affine",
    "contraction",
    "landing_interval",
    "beam_is_safe",
    "compose_affine",
]


#: Relative length margin of the beam certificate: with the graph's inward rounding of 1e-6
#: rad, a ray passes a binding vertex at distance d with clearance ~1e-6 d, well above it.


@dataclass(frozen=True)
class Frame:
    """Frames of segments: ``origin`` (k, 2), unit ``tangent`` (k, 2), ``normal`` (k, 2)."""

    origin: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Points (..., 2) expressed in every frame: shape (k, ..., 2) (or broadcast)."""
        rel = np.asarray(points, dtype=float) - self.origin
        t, nr = self.tangent, self.normal
        if rel.ndim == 2 and rel.shape == t.shape:
            # One point per frame (the beam test's rows): np.sum's bits, which add each row's
            # two products to 0.0 (only a zero's sign shows it), without its reduction over
            # an axis of length two, eight times slower.
            out = np.empty_like(rel)
            out[:, 0] = (0.0 + rel[:, 0] * t[:, 0]) + rel[:, 1] * t[:, 1]
            out[:, 1] = (0.0 + rel[:, 0] * nr[:, 0]) + rel[:, 1] * nr[:, 1]
            return out
        return np.stack([np.sum(rel * t, axis=-1), np.sum(rel * nr, axis=-1)], axis=-1)


def segment_frames(start: np.ndarray, end: np.ndarray) -> Frame:
    """Frames of directed segments given by their endpoints (k, 2)."""
    start = np.asarray(start, dtype=float)
    d = np.asarray(end, dtype=float) - start
    t = d / np.hypot(d[..., 0], d[..., 1])[..., None]
    nrm = np.stack([-t[..., 1], t[..., 0]], axis=-1)
    return Frame(start, t, nrm)


def _local_target(part, i, j):
    f = segment_frames(part.seg_start[i], part.seg_end[i])
    j0 = f.to_local(part.seg_start[j])
    j1 = f.to_local(part.seg_end[j])
    return j0, j1


def hit_affine(part, i, j, theta):
    """Affine landing map of heading ``theta`` from segment i onto segment j's line.

    Returns ``(slope, intercept)`` with landing arc length ``u = intercept + slope * x`` for a
    departure at arc length x on segment i. Broadcasts over i, j, theta.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> p = partition(load_environment("square"))
    >>> slope, icpt = hit_affine(p, 0, 1, np.pi / 4)   # 45° in the unit-free square
    >>> round(float(slope), 12)
    -1.0
    """
    j0, j1 = _local_target(part, np.asarray(i), np.asarray(j))
    d = j1 - j0
    psi = np.arctan2(d[..., 1], d[..., 0])
    c = 1.0 / np.tan(theta)
    m = 1.0 / (np.cos(psi) - c * np.sin(psi))
    return m, (c * j0[..., 1] - j0[..., 0]) * m


def contraction(psi, theta):
    """Contraction coefficient |m| = |1 / (cos ψ − cot θ · sin ψ)| (Def. 11, DESIGN §3).

    Examples
    --------
    >>> phi = np.pi / 2                               # square corner, right transition
    >>> bool(np.isclose(contraction(np.pi - phi, 0.3), np.sin(0.3) / np.sin(0.3 + phi)))
    True
    """
    c = 1.0 / np.tan(theta)
    return np.abs(1.0 / (np.cos(psi) - c * np.sin(psi)))


def compose_affine(maps):
    """Compose affine maps [(slope, intercept), ...] applied in order: (slope, intercept)."""
    a, b = 1.0, 0.0
    for m, q in maps:
        a, b = m * a, m * b + q
    return a, b


def landing_interval(j0, psi, x_lo, x_hi, lo, hi):
    """Where a beam lands on the target line: the hits of its two corner rays (DESIGN §4).

    The beam leaves positions [x_lo, x_hi] of the source with headings [lo, hi]. In the
    source's frame every ray of it lies between the right corner ray (x_hi, lo) and the left
    corner ray (x_lo, hi), so where every ray hits the target line forward, the beam lands in
    the interval between those two hits. This is the one landing rule of synth: the beam
    certificate (:func:`beam_is_safe`) and set propagation
    (:func:`synth.safety.propagate_sets`) both use it.

    Parameters
    ----------
    j0 : (..., 2) float
        A point of the target line in the source's frame (arc lengths are measured from it).
    psi : float or (...) float
        Direction of the target line relative to the source (radians).
    x_lo, x_hi : float or array
        Source positions (arc lengths along the source line).
    lo, hi : float or array
        Headings in (0, π).

    Returns
    -------
    right, left : float arrays
        Arc lengths along the target line hit by the corner rays (x_hi, lo) and (x_lo, hi),
        in this order (not sorted: for a beam that lands, ``right <= left``). Vectorised;
        a ray parallel to the target gives ±inf, which callers must tolerate.

    Examples
    --------
    The square's bottom edge to its right edge (ψ = π/2, the line x = 100): from [50, 100]
    at 45° the beam lands on [0, 50].

    >>> r, l = landing_interval(np.array([100.0, 0.0]), np.pi / 2, 50.0, 100.0, np.pi / 4,
    ...                         np.pi / 4)
    >>> round(float(r), 9) + 0.0, round(float(l), 9)
    (0.0, 50.0)
    """

    def hit(theta, x):  # arc length along the target line of the ray from (x, 0)
        c = 1.0 / np.tan(theta)
        return (x + c * j0[..., 1] - j0[..., 0]) / (np.cos(psi) - c * np.sin(psi))

    return hit(lo, x_hi), hit(hi, x_lo)


def beam_is_safe(env, source, target, lo, hi, *, tol=None, blockers: bool = True) -> np.ndarray:
    """Test that every ray of a beam lands on the target piece first (vectorised).

    Every ray leaving the source piece (positions [x_lo, x_hi] of its original edge) with a
    heading in [lo, hi] hits the target piece [u_lo, u_hi] of its edge before any other
    boundary point iff both corner rays land inside the piece, no vertex of P lies in the beam
    quadrilateral Q (its sides included, up to ``tol``), and no edge of P crosses Q's sides.
    Touching counts as failing, so an interval that passes is safe with a margin of ``tol``.
    When ``env.clearance`` D is > 0 the beam must also land at least D inside the target
    piece and pass every wall by D (:mod:`synth.clearance`). Decided in floats with that
    tolerance (the plan certificate re-decides exactly).

    Parameters
    ----------
    env : Environment
    source, target : Piece
        ``(edge, lo, hi)`` in arc lengths along original edges
        (:class:`synth.environment.Piece`); each field an int/float or a (K,) array.
    lo, hi : float or (K,) float
        Action intervals (radians).
    tol : float, optional
        Length tolerance, default ``env.tolerances.certify``.
    blockers : bool
        Also test vertices and edges against the beam (default). ``False`` checks only that
        both corner rays land inside the target, which suffices when the caller knows that
        nothing of the boundary lies in conv(source ∪ target).

    Returns
    -------
    (K,) bool

    Examples
    --------
    >>> from synth.environment import Piece
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> L = float(env.edge_length[0])
    >>> src, dst = Piece([0, 0], 0.0, L), Piece([1, 1], 0.0, L)
    >>> beam_is_safe(env, src, dst, [0.1, 0.1], [0.7, 0.9]).tolist()
    [True, False]
    """
    return _beam_test(env, source, target, lo, hi, tol=tol, blockers=blockers)[0]


def _beam_test(env, source, target, lo, hi, *, tol=None, blockers: bool = True,
               witness=None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`beam_is_safe`, and for every row a blocker that failed it (a witness).

    ``witness`` (K,) int64, from an earlier test of the same rows with other actions (-1:
    none): a vertex ``v`` is ``v``, side s (0 right, 1 left) crossed by edge ``e`` is
    ``n_vertices + 2 e + s``. A row whose witness is among the pairs its box keeps and
    fails it again fails without its other pairs (a row fails when any pair does), which
    spares the retries of :func:`synth.safety._certify` most of their work. Returns
    ``(ok, witness)``, the witness updated for the rows the blockers failed.
    """
    src_edge, x_lo, x_hi = source
    dst_edge, u_lo, u_hi = target
    tol = env.tolerances.certify if tol is None else tol
    D = float(getattr(env, "clearance", 0.0))
    i = np.atleast_1d(np.asarray(src_edge, dtype=np.int64))
    j = np.atleast_1d(np.asarray(dst_edge, dtype=np.int64))
    K = max(len(i), len(j))
    i, j = np.broadcast_to(i, (K,)), np.broadcast_to(j, (K,))
    x_lo, x_hi, u_lo, u_hi, lo, hi = (per_row(v, K) for v in (x_lo, x_hi, u_lo, u_hi, lo, hi))
    if D > 0:  # test 1 of synth.clearance: land at least D inside the target piece
        u_lo, u_hi = inset(u_lo, u_hi, D)
    witness = (np.full(K, -1, dtype=np.int64) if witness is None
               else np.array(witness, dtype=np.int64))
    if _native.AVAILABLE:
        # The same expressions in one loop each side of numpy's trig (its arctan2 and tan
        # need not round as libm's do).
        t, j0, j1, lj, tj = _native.beam_frames(i, j, u_lo, u_hi, env.edge_start,
                                                env.edge_end, env.edge_length)
        psi = np.arctan2(tj[:, 1], tj[:, 0])
        ok, h_r, h_l, deg_r, deg_l = _native.beam_corners(
            x_lo, x_hi, lo, hi, u_lo, u_hi, j0, j1, lj, tj, np.cos(psi), np.sin(psi),
            np.tan(lo), np.tan(hi), tol)
        if not blockers and D == 0:
            return ok, witness
        f = Frame(env.edge_start[i], t, np.stack([-t[:, 1], t[:, 0]], axis=-1))
    else:
        ok = (lo > 0) & (hi < math.pi) & (lo <= hi) & (x_lo <= x_hi) & (u_lo < u_hi)
        f = segment_frames(env.edge_start[i], env.edge_end[i])
        le = env.edge_length[j]
        te = (env.edge_end[j] - env.edge_start[j]) / le[:, None]
        j0 = f.to_local(env.edge_start[j] + te * u_lo[:, None])
        j1 = f.to_local(env.edge_start[j] + te * u_hi[:, None])
        lj = u_hi - u_lo
        tj = (j1 - j0) / lj[:, None]
        psi = np.arctan2(tj[:, 1], tj[:, 0])
        u_r, u_l = landing_interval(j0, psi, x_lo, x_hi, lo, hi)
        # A corner of the beam that is also the target's endpoint (adjacent pieces sharing
        # a vertex) degenerates: every heading from it "lands" on that shared vertex.
        deg_r = np.hypot(j0[:, 0] - x_hi, j0[:, 1]) <= tol
        deg_l = np.hypot(j1[:, 0] - x_lo, j1[:, 1]) <= tol
        u_r = np.where(deg_r, 0.0, u_r)
        u_l = np.where(deg_l, lj, u_l)
        ok &= ((u_r > tol) | deg_r) & (u_r < lj - tol) & (u_l > tol) & ((u_l < lj - tol) | deg_l)
        h_r = j0 + u_r[:, None] * tj
        h_l = j0 + u_l[:, None] * tj
        # Forward rays only: the hits must lie above the source edge.
        ok &= ((h_r[:, 1] > tol) | deg_r) & ((h_l[:, 1] > tol) | deg_l)
    a = np.stack([x_lo, np.zeros(K)], axis=-1)
    b = np.stack([x_hi, np.zeros(K)], axis=-1)
    if D > 0 and _REFERENCE:  # tests 2 and 3 of synth.clearance, dense, on every row
        skip = np.zeros((K, env.n_edges), dtype=bool)
        skip[np.arange(K), i] = True
        skip[np.arange(K), j] = True
        nj = np.stack([-tj[:, 1], tj[:, 0]], -1)
        ok &= clearance_ok(_to_frames(f, env.vertices), _to_frames(f, env.edge_start),
                           _to_frames(f, env.edge_end), a, b, h_r, h_l, j0, nj, skip, D, tol,
                           end_corners(env, i, x_lo, x_hi, tol, j0, nj))
    elif D > 0:  # the same tests whatever ``blockers`` says, on the pairs near each beam
        # Only on the rows still safe (the others fail whatever these say; rows are
        # independent, frames and distances element by element).
        rows = np.flatnonzero(ok)
        nj = np.stack([-tj[:, 1], tj[:, 0]], -1)
        ok[rows] = _vertex_clearance_pairs(env, f, rows, a, b, h_r, h_l, j0, nj, D, tol)
        # ... and no ray heads towards a corner under an end of the piece (end_corners).
        rows = np.flatnonzero(ok)
        ends = end_corners(env, i[rows], x_lo[rows], x_hi[rows], tol, j0[rows], nj[rows])
        ok[rows] = end_vertex_ok(*ends, a[rows], b[rows], h_r[rows], h_l[rows], tol)
        rows = np.flatnonzero(ok)
        ok[rows] = _hit_clearance_pairs(env, f, rows, h_r, h_l, i, j, D, tol)
    if not blockers:
        return ok, witness
    quad = np.stack([a, b, h_r, h_l], axis=1)  # (K, 4, 2), counter-clockwise
    live = np.nonzero(ok)[0]
    if _REFERENCE:
        return ok & _blockers_reference(env, f, i, j, quad, j0, tj, a, b, h_r, h_l, deg_r,
                                        deg_l, live, tol), witness
    passed = _blockers_pass(env, f, i, j, quad, j0, tj, deg_r, deg_l, live, tol, witness)
    return ok & passed, witness


#: Run :func:`beam_is_safe` as first written: the clearance tests on every row, the blocker
#: tests on pairs from dense box tests, every test on every pair, no witness. The reference
#: the tests compare the fast path with.
_REFERENCE = False


def _blockers_reference(env, f, i, j, quad, j0, tj, a, b, h_r, h_l, deg_r, deg_l, live,
                        tol) -> np.ndarray:
    """The blocker tests of :func:`beam_is_safe` on the rows ``live``: (K,) bool, False for
    a row a vertex or an edge blocks (the reference :func:`_blockers_pass` equals)."""
    K = len(i)
    ok = np.ones(K, dtype=bool)
    rv, cv, re_, ce = _near_beam(f, quad, live, env, tol)
    bad = np.zeros(K, dtype=bool)
    if len(rv):
        vx, vy = _pair_frames(f, rv, env.vertices[cv])
        inside = np.ones(len(rv), dtype=bool)
        q = quad[rv]
        for e in range(4):
            p0 = q[:, e]
            d = q[:, (e + 1) % 4] - p0
            ln = np.hypot(d[:, 0], d[:, 1])
            cross = d[:, 0] * (vy - p0[:, 1]) - d[:, 1] * (vx - p0[:, 0])
            inside &= cross >= -tol * ln
        nj = np.stack([-tj[rv, 1], tj[rv, 0]], -1)
        vp = np.stack([vx, vy], -1)
        off_j = np.abs(np.sum((vp - j0[rv]) * nj, axis=-1)) > tol
        inside &= (vy > tol) & off_j
        bad[rv[inside]] = True
    ok &= ~bad
    # Edges crossing the two side segments (the edges carrying s and j excepted).
    if len(re_):
        keep = (ce != i[re_]) & (ce != j[re_])
        re_, ce = re_[keep], ce[keep]
    if len(re_):
        e0x, e0y = _pair_frames(f, re_, env.edge_start[ce])
        e1x, e1y = _pair_frames(f, re_, env.edge_end[ce])
        E0, E1 = np.stack([e0x, e0y], -1), np.stack([e1x, e1y], -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            for p0, p1, deg in ((b, h_r, deg_r), (a, h_l, deg_l)):
                crosses = _proper_cross(p0[re_], p1[re_], E0, E1, tol)
                hit = np.zeros(K, dtype=bool)
                hit[re_[crosses]] = True
                ok &= ~hit | deg
    return ok


def _blockers_pass(env, f, i, j, quad, j0, tj, deg_r, deg_l, live, tol,
                   witness) -> np.ndarray:
    """The blocker tests of :func:`beam_is_safe` on the rows ``live``, with the answers of
    :func:`_blockers_reference` bit for bit: (K,) bool, False for a row a vertex or an edge
    blocks; ``witness`` (:func:`_beam_test`) is read and updated in place.

    The same (row, vertex) and (row, edge) pairs (:func:`_box_pairs`: the dense box test
    on ranges of sorted coordinates), the same float expressions on each pair, with these
    changes that cannot change a row's answer, as a row fails when any of its pairs fails
    it: a row whose witness is one of its pairs and fails again is decided by it; each test
    runs only on the pairs that passed the earlier ones, and the edge tests only on rows no
    vertex blocked and, per side, whose corner is not degenerate (those pass it); terms of
    one row (side vectors, lengths) are computed per row and gathered; and points are moved
    into a frame once per source edge (:func:`_frame_points`), by the same expression as
    per pair.
    """
    K = len(i)
    ok = np.ones(K, dtype=bool)
    if len(live) == 0:
        return ok
    if _native.AVAILABLE:
        geo = np.concatenate([quad[live].reshape(-1, 8), j0[live], tj[live], f.origin[live],
                              f.tangent[live], f.normal[live]], axis=1)
        w = np.ascontiguousarray(witness[live])
        # The boxes of _beam_boxes, by its expressions, from the same rows.
        box = _native.beam_boxes(geo, tol, _MIN_SIDE_TOLS, _MIN_HALF_SINE)
        ok[live] = _native.beam_blockers(
            box, geo, np.column_stack([i[live], j[live]]),
            np.column_stack([deg_r[live], deg_l[live]]), _blocker_tables(env), tol, w)
        witness[live] = w
        return ok
    x0, x1, y0, y1 = (v[:, 0] for v in _beam_boxes(f, quad, live, tol))
    V, S, E = env.vertices, env.edge_start, env.edge_end
    nv = len(V)
    ex0, ex1 = np.minimum(S[:, 0], E[:, 0]), np.maximum(S[:, 0], E[:, 0])
    ey0, ey1 = np.minimum(S[:, 1], E[:, 1]), np.maximum(S[:, 1], E[:, 1])
    sides = ((quad[:, 1], quad[:, 2], deg_r), (quad[:, 0], quad[:, 3], deg_l))
    cache: dict = {}  # frame tables of V, S, E (_frame_points)
    # Witnesses first: (position in live, vertex) and (position in live, edge, side).
    w = witness[live]
    k = np.flatnonzero((w >= 0) & (w < nv))
    c = w[k]
    k = k[(V[c, 0] >= x0[k]) & (V[c, 0] <= x1[k]) & (V[c, 1] >= y0[k]) & (V[c, 1] <= y1[k])]
    if len(k):
        rv, cv = live[k], w[k]
        ok[rv[_vertex_fails(f, i, live, quad, j0, tj, rv, cv, V, tol, cache)]] = False
    for side, (p0, p1, deg) in enumerate(sides):
        k = np.flatnonzero((w >= nv) & (w < nv + 2 * len(S)) & ((w - nv) % 2 == side))
        c = (w[k] - nv) // 2
        rr = live[k]
        k = k[(ex1[c] >= x0[k]) & (ex0[c] <= x1[k]) & (ey1[c] >= y0[k]) & (ey0[c] <= y1[k])
              & (c != i[rr]) & (c != j[rr]) & ~deg[rr] & ok[rr]]
        if len(k):
            rr, cc = live[k], (w[k] - nv) // 2
            ok[rr[_edge_crosses(f, i, live, p0, p1, rr, cc, S, E, tol, cache)]] = False
    todo = np.flatnonzero(ok[live])      # positions in live of rows still undecided
    r, c = _box_pairs(x0[todo], x1[todo], y0[todo], y1[todo], V[:, 0], V[:, 0], V[:, 1],
                      V[:, 1])
    rv, cv = live[todo][r], c
    if len(rv):
        bad = _vertex_fails(f, i, live, quad, j0, tj, rv, cv, V, tol, cache)
        ok[rv[bad]] = False
        witness[rv[bad]] = cv[bad]
    # Edges crossing the two side segments (the edges carrying s and j excepted).
    todo = todo[ok[live[todo]]]
    if len(todo) == 0:
        return ok
    r, ce = _box_pairs(x0[todo], x1[todo], y0[todo], y1[todo], ex0, ex1, ey0, ey1)
    re_ = live[todo][r]
    keep = (ce != i[re_]) & (ce != j[re_])
    re_, ce = re_[keep], ce[keep]
    for side, (p0, p1, deg) in enumerate(sides):
        keep = ok[re_] & ~deg[re_]
        rr, cc = re_[keep], ce[keep]
        if len(rr):
            hit = _edge_crosses(f, i, live, p0, p1, rr, cc, S, E, tol, cache)
            ok[rr[hit]] = False
            witness[rr[hit]] = nv + 2 * cc[hit] + side
    return ok


#: :func:`_blocker_tables`' last answer, (environment, tables), read and replaced whole.
_LAST_TABLES: list = [None]


def _blocker_tables(env) -> dict:
    """The environment's vertices and edge boxes filed in a uniform grid
    (:func:`_beam_grid`), as :func:`synth._native.beam_blockers` reads them (kept for the
    last environment asked: certification calls the pass batch by batch)."""
    last = _LAST_TABLES[0]
    if last is not None and last[0] is env:
        return last[1]
    V, S, E = env.vertices, env.edge_start, env.edge_end
    ebox = np.column_stack([np.minimum(S[:, 0], E[:, 0]), np.maximum(S[:, 0], E[:, 0]),
                            np.minimum(S[:, 1], E[:, 1]), np.maximum(S[:, 1], E[:, 1])])
    tables = {"V": V, "S": S, "E": E, "ebox": ebox, **_beam_grid(V, ebox)}
    _LAST_TABLES[0] = (env, tables)
    return tables


#: :func:`_beam_grid`'s cells: about this many vertices a cell.
_GRID_VERTICES = 2
#: An edge whose box spans more than this many cells is filed once, in a list every beam
#: row tries, not in each cell (a long diagonal wall would fill the grid).
_GRID_BIG_CELLS = 64


def _beam_grid(V: np.ndarray, ebox: np.ndarray) -> dict:
    """A uniform grid over the vertices' box for the compiled blocker pass: the grid's
    origin and inverse cell sizes (``grid``: x0, y0, 1/w, 1/h) and ``shape`` (gx, gy); each
    cell's vertices (``vptr``, ``vids``, cell ``cy * gx + cx``) and the edges whose boxes
    meet it (``eptr``, ``eids``), less those spanning over ``_GRID_BIG_CELLS`` cells
    (``big``). A point's cell on each axis is floor((x - x0) / w) clamped to the grid, the
    expression the compiled pass finds a box's cells by (monotone in x: the cells of a box
    hold every vertex and edge box that meets it).

    >>> g = _beam_grid(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]),
    ...                np.array([[0.0, 4.0, 0.0, 0.0]]))
    >>> g["shape"], int(g["vptr"][-1]), int(g["eptr"][-1]) + len(g["big"])
    ((2, 2), 4, 2)
    """
    lo, hi = V.min(axis=0), V.max(axis=0)
    span = np.maximum(hi - lo, 1e-300)
    n_cells = max(1, len(V) // _GRID_VERTICES)
    if (hi - lo).min() > 0:
        side = float(np.sqrt(span[0] * span[1] / n_cells))
    else:                                   # the vertices on a line: cells along it
        side = float(span.max() / n_cells)
    shape = tuple(int(min(1024, max(1, np.ceil(s / side)))) for s in span)
    inv = np.array(shape, dtype=float) / span
    grid = np.array([lo[0], lo[1], inv[0], inv[1]])

    def cell(x, axis):
        f = np.floor((x - lo[axis]) * inv[axis])
        return np.clip(f, 0, shape[axis] - 1).astype(np.int64)

    gx, gy = shape
    vc = cell(V[:, 1], 1) * gx + cell(V[:, 0], 0)
    vids = np.argsort(vc, kind="stable")
    vptr = np.concatenate([[0], np.cumsum(np.bincount(vc, minlength=gx * gy))])
    cx0, cx1 = cell(ebox[:, 0], 0), cell(ebox[:, 1], 0)
    cy0, cy1 = cell(ebox[:, 2], 1), cell(ebox[:, 3], 1)
    nx, ny = cx1 - cx0 + 1, cy1 - cy0 + 1
    is_big = nx * ny > _GRID_BIG_CELLS
    small = np.flatnonzero(~is_big)
    cnt = (nx * ny)[small]
    e = np.repeat(small, cnt)
    k = np.arange(len(e)) - np.repeat(np.cumsum(cnt) - cnt, cnt)   # place in its edge's cells
    ec = (cy0[e] + k // nx[e]) * gx + cx0[e] + k % nx[e]
    srt = np.argsort(ec, kind="stable")
    eptr = np.concatenate([[0], np.cumsum(np.bincount(ec, minlength=gx * gy))])
    return {"grid": grid, "shape": shape, "vptr": vptr, "vids": vids, "eptr": eptr,
            "eids": e[srt], "big": np.flatnonzero(is_big)}


def _vertex_fails(f, i, live, quad, j0, tj, rv, cv, V, tol, cache=None) -> np.ndarray:
    """Whether vertex ``cv[k]`` lies in the beam quadrilateral of row ``rv[k]`` (sides
    included up to ``tol``, above the source, off the target's line): the reference's
    expressions, each test on the pairs that passed the ones before."""
    vx, vy = _frame_points(f, i, live, rv, cv, V, cache)
    idx = np.flatnonzero(vy > tol)
    for e in (1, 3, 2, 0):               # the corner rays first: they cut the box most
        p0 = quad[:, e]
        d = quad[:, (e + 1) % 4] - p0
        ln = np.hypot(d[:, 0], d[:, 1])
        thr = -tol * ln
        r, x, y = rv[idx], vx[idx], vy[idx]
        cross = d[r, 0] * (y - p0[r, 1]) - d[r, 1] * (x - p0[r, 0])
        idx = idx[cross >= thr[r]]
    r = rv[idx]
    nj = np.stack([-tj[r, 1], tj[r, 0]], -1)
    vp = np.stack([vx[idx], vy[idx]], -1)
    off_j = np.abs(np.sum((vp - j0[r]) * nj, axis=-1)) > tol
    out = np.zeros(len(rv), dtype=bool)
    out[idx[off_j]] = True
    return out


def _edge_crosses(f, i, live, p0, p1, rr, cc, S, E, tol, cache=None) -> np.ndarray:
    """:func:`_proper_cross` of side segment p0 p1 of row ``rr[k]`` and edge ``cc[k]``, by
    the same expressions (terms of a row computed per row), the second half of the test
    only on the pairs that passed the first."""
    e0x, e0y = _frame_points(f, i, live, rr, cc, S, cache)
    e1x, e1y = _frame_points(f, i, live, rr, cc, E, cache)
    dp = p1 - p0
    lp = np.hypot(dp[:, 0], dp[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        d1 = (dp[rr, 0] * (e0y - p0[rr, 1]) - dp[rr, 1] * (e0x - p0[rr, 0])) / lp[rr]
        d2 = (dp[rr, 0] * (e1y - p0[rr, 1]) - dp[rr, 1] * (e1x - p0[rr, 0])) / lp[rr]
        idx = np.flatnonzero(d1 * d2 < 0)
        r = rr[idx]
        ax, ay, bx, by = e0x[idx], e0y[idx], e1x[idx], e1y[idx]
        dex, dey = bx - ax, by - ay
        le = np.maximum(np.hypot(dex, dey), 1e-300)
        d3 = (dex * (p0[r, 1] - ay) - dey * (p0[r, 0] - ax)) / le
        d4 = (dex * (p1[r, 1] - ay) - dey * (p1[r, 0] - ax)) / le
        crosses = (d3 * d4 < 0) & (np.abs(d3) > tol) & (np.abs(d4) > tol)
    out = np.zeros(len(rr), dtype=bool)
    out[idx[crosses]] = True
    return out


def _frame_points(f: Frame, i, live, rows, cols, pts, cache: dict | None = None):
    """Point ``cols[k]`` of ``pts`` in frame ``rows[k]``, as :func:`_pair_frames` computes it
    (the same subtraction and einsum, element by element), but once per source edge and
    point when that is less work: every row of one source edge has the same frame.
    ``cache`` (a dict kept for one ``f``, ``i`` and ``live``) keeps those tables."""
    cache = {} if cache is None else cache
    if "edges" not in cache:
        cache["edges"] = np.unique(i[live], return_index=True)
    ue, first = cache["edges"]
    n = len(pts)
    key = id(pts)
    if key not in cache:
        if len(ue) * n > 4 * len(rows) + 4096:
            return _pair_frames(f, rows, pts[cols])
        rep = live[first]
        rel = (pts[None, :, :] - f.origin[rep][:, None, :]).reshape(-1, 2)
        cache[key] = (np.einsum("pd,pd->p", rel, np.repeat(f.tangent[rep], n, axis=0)),
                      np.einsum("pd,pd->p", rel, np.repeat(f.normal[rep], n, axis=0)), pts)
    tx, ty, _ = cache[key]
    at = np.searchsorted(ue, i[rows]) * n + cols
    return tx[at], ty[at]


def _box_pairs(qx0, qx1, qy0, qy1, bx0, bx1, by0, by1):
    """The (query, box) pairs with bx1 >= qx0, bx0 <= qx1, by1 >= qy0 and by0 <= qy1:
    exactly the pairs of that dense test, in another order, from ranges of sorted box
    coordinates.

    On one axis the boxes fall into width classes (up to their median, 80th, 95th
    percentile and maximum width W), each sorted by its low end b0: the range of b0 in
    [q0 - W, q1] (a margin of 1e-6 W + 1e-9 |q0| covers every rounding) holds every box of
    the class meeting [q0, q1] on that axis, and only boxes with b0 <= q1; for a class of
    zero width (points: b1 = b0) the range of b0 in [q0, q1] is exact. Each query takes
    the axis with fewer candidates (a query with a NaN bound takes every box), and the
    comparisons the range does not settle keep the pairs.
    """
    nq, nb = len(qx0), len(bx0)
    z = np.zeros(0, dtype=np.int64)
    if nq == 0 or nb == 0:
        return z, z
    axes = []
    for q0, q1, b0, b1 in ((qx0, qx1, bx0, bx1), (qy0, qy1, by0, by1)):
        classes, total = [], np.zeros(nq, dtype=np.int64)
        for W, order in _width_classes(b0, b1):
            keys = b0[order]
            lo = q0 if W == 0 else q0 - W * (1 + 1e-6) - 1e-9 * np.abs(q0) - 1e-300
            start = np.searchsorted(keys, lo, side="left")
            end = np.maximum(np.searchsorted(keys, q1, side="right"), start)
            classes.append((start, end, order, W == 0))
            total += end - start
        axes.append((total, classes))
    nan = np.isnan(qx0) | np.isnan(qx1) | np.isnan(qy0) | np.isnan(qy1)
    use_x = axes[0][0] <= axes[1][0]
    x = (qx0, qx1, bx0, bx1)
    y = (qy0, qy1, by0, by1)
    out_r, out_c = [], []
    for sel, (_, classes), (q0, _q1, _b0, b1), (p0, p1, c0, c1) in (
            (use_x & ~nan, axes[0], x, y), (~use_x & ~nan, axes[1], y, x)):
        q = np.flatnonzero(sel)
        for start, end, order, exact in classes:
            cnt = end[q] - start[q]
            off = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            r = np.repeat(q, cnt)
            c = order[np.repeat(start[q], cnt) + off]
            hit = (c1[c] >= p0[r]) & (c0[c] <= p1[r])       # the other axis
            if not exact:
                hit &= b1[c] >= q0[r]
            out_r.append(r[hit])
            out_c.append(c[hit])
    q = np.flatnonzero(nan)
    r = np.repeat(q, nb)
    c = np.tile(np.arange(nb), len(q))
    hit = (bx1[c] >= qx0[r]) & (bx0[c] <= qx1[r]) & (by1[c] >= qy0[r]) & (by0[c] <= qy1[r])
    out_r.append(r[hit])
    out_c.append(c[hit])
    return np.concatenate(out_r), np.concatenate(out_c)


def _width_classes(b0: np.ndarray, b1: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """The boxes' width classes on one axis (:func:`_box_pairs`): per class its largest
    width W (the median, 80th, 95th percentile and maximum of b1 - b0) and its members
    sorted by b0 (stable)."""
    ext = b1 - b0
    widths = np.unique(np.quantile(ext, [0.5, 0.8, 0.95, 1.0], method="higher"))
    level = np.searchsorted(widths, ext, side="left")       # ext <= widths[level]
    out = []
    for k, W in enumerate(widths.tolist()):
        members = np.flatnonzero(level == k)
        out.append((W, members[np.argsort(b0[members], kind="stable")]))
    return out


#: Rows of a beam test whose quadrilateral has an angle this sharp, or a side this short
#: (in length tolerances), are tested against every vertex and edge (no culling).
_MIN_HALF_SINE, _MIN_SIDE_TOLS = 1e-6, 1e3


def _near_beam(f, quad, live, env, tol):
    """(row, vertex) and (row, edge) pairs that may fail the blocker tests of the beams.

    A vertex passes all four side tests of ``beam_is_safe`` (each admits points up to
    ``tol`` outside its side) only inside the quadrilateral offset outward by ``tol``; for a
    convex quadrilateral every corner of that offset lies within tol / sin(angle / 2) of the
    original corner, so a vertex farther than twice that (plus ten tolerances) from the
    quadrilateral's bounding box cannot pass. An edge can cross a side only where its
    bounding box meets the side's, which lies in the same box. Rows with a non-convex or
    near-degenerate quadrilateral keep every pair. Boxes are in world coordinates (the
    vertices' own), so nothing is transformed for the pairs dropped.
    """
    z = np.zeros(0, dtype=np.int64)
    if len(live) == 0:
        return z, z, z, z
    x0, x1, y0, y1 = _beam_boxes(f, quad, live, tol)
    V = env.vertices
    r, c = np.nonzero((V[None, :, 0] >= x0) & (V[None, :, 0] <= x1)
                      & (V[None, :, 1] >= y0) & (V[None, :, 1] <= y1))
    S, E = env.edge_start, env.edge_end
    ex0, ex1 = np.minimum(S[:, 0], E[:, 0]), np.maximum(S[:, 0], E[:, 0])
    ey0, ey1 = np.minimum(S[:, 1], E[:, 1]), np.maximum(S[:, 1], E[:, 1])
    re_, ce = np.nonzero((ex1[None] >= x0) & (ex0[None] <= x1) & (ey1[None] >= y0)
                         & (ey0[None] <= y1))
    return live[r], c, live[re_], ce


def _beam_boxes(f, quad, live, tol):
    """World boxes (x0, x1, y0, y1), each (L, 1), outside which nothing can fail the blocker
    tests of the beams ``live`` (:func:`_near_beam`)."""
    q = quad[live]
    nxt = np.roll(q, -1, axis=1)
    prv = np.roll(q, 1, axis=1)
    u, w = nxt - q, prv - q                            # the two sides at each corner
    lu, lw = np.hypot(u[..., 0], u[..., 1]), np.hypot(w[..., 0], w[..., 1])
    crs = u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]   # > 0 at a convex (ccw) corner
    dot = u[..., 0] * w[..., 0] + u[..., 1] * w[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cos_a = np.clip(dot / (lu * lw), -1.0, 1.0)
        half_sine = np.sqrt(0.5 * (1.0 - cos_a))        # sin(angle / 2)
        hs = _corners(np.minimum, half_sine)
        margin = 2.0 * tol / hs + 10.0 * tol
    prunable = ((crs[:, 0] > 0) & (crs[:, 1] > 0) & (crs[:, 2] > 0) & (crs[:, 3] > 0)
                & (_corners(np.minimum, np.minimum(lu, lw)) > _MIN_SIDE_TOLS * tol)
                & (hs > _MIN_HALF_SINE))
    o, t, n = f.origin[live], f.tangent[live], f.normal[live]
    gx = o[:, None, 0] + q[..., 0] * t[:, None, 0] + q[..., 1] * n[:, None, 0]
    gy = o[:, None, 1] + q[..., 0] * t[:, None, 1] + q[..., 1] * n[:, None, 1]
    inf = np.where(prunable, margin, np.inf)[:, None]
    x0, x1 = _corners(np.minimum, gx)[:, None] - inf, _corners(np.maximum, gx)[:, None] + inf
    y0, y1 = _corners(np.minimum, gy)[:, None] - inf, _corners(np.maximum, gy)[:, None] + inf
    return x0, x1, y0, y1


def _corners(op, a: np.ndarray) -> np.ndarray:
    """``op.reduce(a, axis=1)`` for (L, 4) ``a`` as three column operations (a reduction
    over an axis of four is several times slower): the same values, NaN propagating alike;
    only the sign of a zero may differ, which no comparison sees (the boxes are compared
    only)."""
    return op(op(a[:, 0], a[:, 1]), op(a[:, 2], a[:, 3]))


def _vertex_clearance_pairs(env, f: Frame, rows, a, b, h_r, h_l, j0, nj, D: float,
                            tol: float):
    """Test 2. of :mod:`synth.clearance` (:func:`synth.clearance.vertex_clearance_ok`) on
    rows ``rows``: (len(rows),) bool, the dense test's answers.

    A vertex less than D from a corner ray lies less than D plus a margin of 1e-6 of the
    environment's size (far above the rounding between the frames) from that ray's segment
    in world coordinates: only those (row, vertex) pairs are tested
    (:class:`_VertexColumns`, a thin band along each ray, where the beam's box held every
    vertex between the corners: thousands on a beam across a real map), with the dense
    test's arithmetic pair by pair."""
    out = np.ones(len(rows), dtype=bool)
    if not len(rows):
        return out
    rad = D + 1e-6 * env.scale
    o, t, n = f.origin[rows], f.tangent[rows], f.normal[rows]

    def world(p):
        p = p[rows]
        return np.stack([o[:, 0] + p[:, 0] * t[:, 0] + p[:, 1] * n[:, 0],
                         o[:, 1] + p[:, 0] * t[:, 1] + p[:, 1] * n[:, 1]], 1)
    V = env.vertices
    cols = _VertexColumns(V, rad)
    k = len(rows)
    # The two corner rays of every row: from the source's right end to the right hit, and
    # from its left end to the left hit.
    r, v = cols.pairs(np.concatenate([world(b), world(a)]),
                      np.concatenate([world(h_r), world(h_l)]))
    r = np.where(r < k, r, r - k)
    out[_vertex_clearance_fails(env, f, rows, r, v, a, b, h_r, h_l, j0, nj, D, tol)] = False
    return out


def _vertex_clearance_fails(env, f: Frame, rows, r, v, a, b, h_r, h_l, j0, nj, D: float,
                            tol: float) -> np.ndarray:
    """Test 2. of :mod:`synth.clearance` on the (row, vertex) pairs ``(rows[r], v)``: the
    entries of ``r`` whose vertex fails it (a superset of the pairs that can fail gives the
    dense test's answers)."""
    q = rows[r]
    x, y = _pair_frames(f, q, env.vertices[v])
    # synth.clearance._considered and vertex_clearance_ok, element by element.
    beyond = (y > -D) & ((x < a[q, 0] - tol) | (x > b[q, 0] + tol))
    P = np.stack([x, y], -1)
    considered = _held(y, np.sum((P - j0[q]) * nj[q], axis=-1), beyond, tol)
    r, q, P = r[considered], q[considered], P[considered]
    d = np.minimum(segment_distance(P, b[q], h_r[q]), segment_distance(P, a[q], h_l[q]))
    return r[d < _limit(D, tol)]


class _VertexColumns:
    """Points binned in columns of width ``c`` (by x) and, inside a column, in cells of
    height ``c`` (by y), sorted by (column, cell): a run of cells of one column is one slice.

    :meth:`pairs` gives, for segments, every point that may lie less than ``rad`` from them:
    per column the segment crosses (widened by ``rad``), the cells between the lowest and the
    highest y of the segment's part within ``rad`` of the column, widened by ``rad``. The
    cells and columns are those of ``floor``, which rounds monotonically, so a point inside
    the band is in one of its cells whatever the rounding of the point's own cell.
    """

    def __init__(self, pts: np.ndarray, rad: float):
        self.rad = rad
        self.x0 = pts.min(axis=0) - rad
        span = float((pts.max(axis=0) + rad - self.x0).max())
        # Wider columns mean fewer slices a segment and more points a slice: a 128th of the
        # span was the fastest of 32nd to 512th on the warehouse map's goal-set queries.
        self.c = max(4.0 * rad, span / 128)
        cell = np.floor((pts - self.x0) / self.c).astype(np.int64)
        self.n = cell.max(axis=0) + 1
        key = cell[:, 0] * self.n[1] + cell[:, 1]
        self.order = np.argsort(key, kind="stable")
        self.keys = key[self.order]
        self.slack = 1e-9 * span

    def pairs(self, P: np.ndarray, Q: np.ndarray):
        """(segment, point) index arrays: a superset of the points less than ``rad`` from
        segment ``P[s] Q[s]``."""
        rad, c = self.rad, self.c
        xa, xb = np.minimum(P[:, 0], Q[:, 0]), np.maximum(P[:, 0], Q[:, 0])
        ya, yb = np.minimum(P[:, 1], Q[:, 1]), np.maximum(P[:, 1], Q[:, 1])
        c0 = np.floor((xa - rad - self.x0[0]) / c).astype(np.int64)
        c1 = np.floor((xb + rad - self.x0[0]) / c).astype(np.int64)
        c0, c1 = np.maximum(c0, 0), np.minimum(c1, self.n[0] - 1)
        cnt = np.maximum(c1 - c0 + 1, 0)
        s = np.repeat(np.arange(len(P)), cnt)
        col = runs(c0, cnt)
        # The segment's part whose x is within rad of the column (clipped to the segment).
        X0 = self.x0[0] + col * c
        u0 = np.maximum(xa[s], X0 - rad - self.slack)
        u1 = np.minimum(xb[s], X0 + c + rad + self.slack)
        dx = Q[s, 0] - P[s, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = (Q[s, 1] - P[s, 1]) / dx
            y0 = P[s, 1] + (u0 - P[s, 0]) * slope
            y1 = P[s, 1] + (u1 - P[s, 0]) * slope
        steep = ~(np.abs(dx) > 0) | ~np.isfinite(y0) | ~np.isfinite(y1)
        lo = np.where(steep, ya[s], np.clip(np.minimum(y0, y1), ya[s], yb[s])) - rad
        hi = np.where(steep, yb[s], np.clip(np.maximum(y0, y1), ya[s], yb[s])) + rad
        lo_c = np.maximum(np.floor((lo - self.slack - self.x0[1]) / c).astype(np.int64), 0)
        hi_c = np.minimum(np.floor((hi + self.slack - self.x0[1]) / c).astype(np.int64),
                          self.n[1] - 1)
        ok = lo_c <= hi_c
        s, col, lo_c, hi_c = s[ok], col[ok], lo_c[ok], hi_c[ok]
        first = np.searchsorted(self.keys, col * self.n[1] + lo_c, side="left")
        last = np.searchsorted(self.keys, col * self.n[1] + hi_c, side="right")
        m = last - first
        return np.repeat(s, m), self.order[runs(first, m)]


def _hit_clearance_pairs(env, f: Frame, rows, h_r, h_l, i, j, D: float, tol: float):
    """Test 3. of :mod:`synth.clearance` (:func:`synth.clearance.hit_clearance_ok`) on rows
    ``rows`` of the beams in frames ``f``: (len(rows),) bool, the dense test's answers.

    Only the (row, edge) pairs whose edge's bounding box, widened by D and a margin of 1e-6
    of the environment's size (far above the rounding between the beam's frame and the
    map's), holds the corner hit are tested, with the dense test's arithmetic pair by pair:
    an edge less than D from the hit has the hit inside that box. The boxes are binned on a
    grid once per call, and each hit reads its own cell."""
    out = np.ones(len(rows), dtype=bool)
    if not len(rows):
        return out
    cells = _EdgeCells(env, D + 1e-6 * env.scale)
    lim = _limit(D, tol)
    ii, jj = i[rows], j[rows]
    for h in (h_r, h_l):
        hl = h[rows]
        hw = f.origin[rows] + hl[:, :1] * f.tangent[rows] + hl[:, 1:] * f.normal[rows]
        r, e = cells.pairs(hw)
        keep = (e != ii[r]) & (e != jj[r]) & out[r]
        r, e = r[keep], e[keep]
        E0 = np.stack(_pair_frames(f, rows[r], env.edge_start[e]), -1)
        E1 = np.stack(_pair_frames(f, rows[r], env.edge_end[e]), -1)
        out[r[segment_distance(hl[r], E0, E1) < lim]] = False
    return out


class _EdgeCells:
    """The environment's edges binned on a square grid by their bounding boxes widened by
    ``rad``: :meth:`pairs` gives, for points, every edge whose widened box may hold them."""

    def __init__(self, env, rad: float):
        lo = np.minimum(env.edge_start, env.edge_end) - rad
        hi = np.maximum(env.edge_start, env.edge_end) + rad
        self.x0 = lo.min(axis=0)
        span = float((hi.max(axis=0) - self.x0).max())
        self.c = max(4.0 * rad, span / 256)
        c0 = np.floor((lo - self.x0) / self.c).astype(np.int64)
        c1 = np.floor((hi - self.x0) / self.c).astype(np.int64)
        self.n = c1.max(axis=0) + 1
        nx, ny = c1[:, 0] - c0[:, 0] + 1, c1[:, 1] - c0[:, 1] + 1
        cnt = nx * ny
        e = np.repeat(np.arange(len(lo)), cnt)
        k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)  # within edge
        cx = c0[e, 0] + k // ny[e]
        cy = c0[e, 1] + k % ny[e]
        key = cx * self.n[1] + cy
        order = np.argsort(key, kind="stable")
        self.edges = e[order]
        self.start = np.concatenate(
            [[0], np.cumsum(np.bincount(key, minlength=int(self.n[0] * self.n[1])))])

    def pairs(self, pts: np.ndarray):
        """(point, edge) index arrays: each point with the edges of its cell."""
        c = np.floor((pts - self.x0) / self.c).astype(np.int64)
        inside = ((c >= 0) & (c < self.n)).all(axis=1)
        p = np.flatnonzero(inside)
        key = c[p, 0] * self.n[1] + c[p, 1]
        cnt = self.start[key + 1] - self.start[key]
        return np.repeat(p, cnt), self.edges[runs(self.start[key], cnt)]


def _pair_frames(f: Frame, rows: np.ndarray, pts: np.ndarray):
    """Point k of ``pts`` (P, 2) in frame ``rows[k]``: :func:`_to_frames`, pair by pair."""
    rel = pts - f.origin[rows]
    return (np.einsum("pd,pd->p", rel, f.tangent[rows]),
            np.einsum("pd,pd->p", rel, f.normal[rows]))


def _to_frames(f: Frame, pts: np.ndarray) -> np.ndarray:
    """Points (n, 2) in each of K frames: (K, n, 2)."""
    rel = pts[None] - f.origin[:, None]
    return np.stack([np.einsum("knd,kd->kn", rel, f.tangent),
                     np.einsum("knd,kd->kn", rel, f.normal)], -1)


def _cross2(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def _proper_cross(P0, P1, E0, E1, tol):
    """Segments P0P1 and E0E1 cross at a point interior to both (tolerant: near-touch counts)."""
    lp = np.hypot(*(P1 - P0).transpose(-1, *range(P0.ndim - 1)))
    le = np.hypot(*(E1 - E0).transpose(-1, *range(E0.ndim - 1)))
    d1 = _cross2(P0, P1, E0) / lp
    d2 = _cross2(P0, P1, E1) / lp
    d3 = _cross2(E0, E1, P0) / np.maximum(le, 1e-300)
    d4 = _cross2(E0, E1, P1) / np.maximum(le, 1e-300)
    # Edge endpoints strictly on both sides of the side segment, side endpoints on both sides
    # of the edge; the side's own start (on s) is allowed to touch.
    return (d1 * d2 < 0) & (d3 * d4 < 0) & (np.abs(d3) > tol) & (np.abs(d4) > tol)
