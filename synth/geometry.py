"""Geometric predicates with an exact fallback, and vectorised ray shooting.

The combinatorics of every later stage (which side of a line a vertex lies on, which wall a
ray touches first) is decided here, the way DESIGN §5 prescribes: each sign is computed in
floats together with a forward error bound, and only the entries whose sign the bound cannot
certify are re-decided exactly with :class:`fractions.Fraction` on the float inputs (a float
converts to a Fraction exactly, so the re-decision is the true sign for the given numbers).

Ray shooting works on any set of directed segments (the edges of an
:class:`~synth.environment.Environment` or the partitioned boundary of Algorithm 1). One
kernel evaluates (ray, segment) pairs as flat arrays. For few pairs it sees every pair at
once (one dense block); otherwise the segments are binned in a uniform grid and all rays of
a chunk walk it together, cell by cell (a vectorised DDA with empty-space skipping), each
stopping once its best contact lies before the cell it is leaving. Cells list every segment
within ``tol`` plus a rounding margin, so both ways give identical answers (tested). The
only Python loops are the chunk loop, the walk's steps (about the grid's width) and the rare
exact re-decisions. The prepared grid is cached by the segments' content.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from synth.errors import InvalidQueryError

__all__ = ["orient", "on_segment", "RayHits", "ray_shoot", "DEFAULT_RELATIVE_TOLERANCE"]

log = logging.getLogger(__name__)

#: Default length tolerance of :func:`ray_shoot`, relative to the segments' bounding box.
DEFAULT_RELATIVE_TOLERANCE = 1e-9

_EPS = 2.0**-53
# Shewchuk's first-stage bound for a 2x2 determinant of rounded differences,
# |det - fl(det)| <= (3 eps + 16 eps^2) (|l| + |r|), l and r the two computed products.
_ERR = (3.0 + 16.0 * _EPS) * _EPS
# Absolute slack for products that underflow into the subnormal range, where the relative
# bound above no longer holds; generous, it only sends microscopic values to the exact path.
_TINY = 2.0**-1000
# Ray-segment pairs per step of a chunk (bounds memory: a few dozen float arrays this long).
_DEFAULT_CHUNK_ENTRIES = 1 << 18
# Below this many ray-segment pairs one dense block is cheaper than the grid walk.
_DENSE_ENTRIES = 1 << 16


# ---------------------------------------------------------------------------- predicates
def _exact_cross(ux, uy, vx, vy, px, py, qx, qy) -> Fraction:
    """Exact (ux - vx) * (py - qy) - (uy - vy) * (px - qx) for float inputs."""
    try:
        f = [Fraction(float(z)) for z in (ux, uy, vx, vy, px, py, qx, qy)]
    except (OverflowError, ValueError):
        raise InvalidQueryError(
            f"orientation of non-finite coordinates {[ux, uy, vx, vy, px, py, qx, qy]}"
        ) from None
    return (f[0] - f[2]) * (f[5] - f[7]) - (f[1] - f[3]) * (f[4] - f[6])


def _exact_cross_sign(ux, uy, vx, vy, px, py, qx, qy) -> int:
    """Exact sign of (ux - vx) * (py - qy) - (uy - vy) * (px - qx) for float inputs."""
    det = _exact_cross(ux, uy, vx, vy, px, py, qx, qy)
    return (det > 0) - (det < 0)


def orient(a, b, c) -> np.ndarray:
    """Sign of ``cross(b - a, c - a)``, exact.

    Computed in floats with Shewchuk's forward error bound; the entries whose sign the bound
    cannot certify are re-decided exactly with :class:`fractions.Fraction` on the float inputs.

    Parameters
    ----------
    a, b, c : array_like, shape (..., 2)
        Points, broadcast against each other (converted to float64).

    Returns
    -------
    numpy.ndarray of int8, the broadcast shape without the last axis
        +1 where ``a, b, c`` make a left (counter-clockwise) turn, -1 for a right turn, 0 where
        the three points are exactly collinear. A 0-d array for single points.

    Raises
    ------
    InvalidQueryError
        If an undecidable entry has a non-finite coordinate.

    Examples
    --------
    >>> int(orient([0, 0], [1, 0], [0, 1]))
    1
    >>> int(orient([0.1, 0.3], [0.2, 0.6], [0.4, 1.2]))  # exactly collinear; floats say -1
    0
    >>> orient([0, 0], [1, 1], [[2, 2], [2, 3], [3, 2]]).tolist()
    [0, 1, -1]
    """
    a, b, c = (np.asarray(p, dtype=float) for p in (a, b, c))
    a, b, c = np.broadcast_arrays(a, b, c)
    if a.shape[-1:] != (2,):
        raise InvalidQueryError(f"orient: points must have shape (..., 2), got {a.shape}")
    ux, uy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    vx, vy = c[..., 0] - a[..., 0], c[..., 1] - a[..., 1]
    left = ux * vy
    right = uy * vx
    det = left - right
    bound = _ERR * (np.abs(left) + np.abs(right)) + _TINY
    out = np.array(np.sign(det), dtype=np.int8)  # an ndarray even for 0-d results
    # "not >" also catches nan from overflowing products. A float difference is 0 only for
    # equal inputs, so a zero factor in both products certifies an exact 0 (axis-aligned
    # collinear points, the common degenerate case) without the exact path.
    unsure = ~(np.abs(det) > bound) & ~(((ux == 0) | (vy == 0)) & ((uy == 0) | (vx == 0)))
    if unsure.any():
        # c equal to b (a point tested against a line through itself, e.g. a segment's own
        # endpoint) is exactly collinear too: certify it without the exact path.
        same = (b[..., 0] == c[..., 0]) & (b[..., 1] == c[..., 1])
        out[unsure & same] = 0
        unsure &= ~same
    if unsure.any():
        fa, fb, fc = (p.reshape(-1, 2) for p in (a, b, c))
        for k in np.flatnonzero(unsure).tolist():
            out.flat[k] = _exact_cross_sign(fb[k, 0], fb[k, 1], fa[k, 0], fa[k, 1],
                                        fc[k, 0], fc[k, 1], fa[k, 0], fa[k, 1])
    return out


def on_segment(p, a, b) -> np.ndarray:
    """True where point ``p`` lies on the closed segment ``[a, b]``, decided exactly.

    The point must be exactly collinear with the segment (:func:`orient` is 0) and inside its
    bounding box (float comparisons are exact).

    Parameters
    ----------
    p, a, b : array_like, shape (..., 2)
        Points and segment endpoints, broadcast against each other.

    Returns
    -------
    numpy.ndarray of bool, the broadcast shape without the last axis

    Examples
    --------
    >>> bool(on_segment([0.3, 0.3], [0.1, 0.1], [0.7, 0.7]))
    True
    >>> on_segment([[1, 1], [3, 3], [1, 1.5]], [0, 0], [2, 2]).tolist()
    [True, False, False]
    """
    p, a, b = (np.asarray(q, dtype=float) for q in (p, a, b))
    p, a, b = np.broadcast_arrays(p, a, b)
    col = orient(a, b, p) == 0
    inside = ((np.minimum(a, b) <= p) & (p <= np.maximum(a, b))).all(axis=-1)
    return col & inside


# --------------------------------------------------------------------------- ray shooting
@dataclass(frozen=True)
class RayHits:
    """Where each of N rays first touches the boundary (read-only arrays).

    Attributes
    ----------
    segment : numpy.ndarray of int64, shape (N,)
        Index of the segment hit, -1 when the ray touches nothing.
    position : numpy.ndarray of float, shape (N,)
        Arc length of the hit from that segment's start vertex (nan when nothing is hit).
    distance : numpy.ndarray of float, shape (N,)
        Euclidean distance from the ray's origin to the hit point (inf when nothing is hit).
    point : numpy.ndarray of float, shape (N, 2)
        The hit point (nan where nothing is hit). For a vertex hit it is the vertex itself.
    """

    segment: np.ndarray
    position: np.ndarray
    distance: np.ndarray
    point: np.ndarray

    def __len__(self) -> int:
        return len(self.segment)

    @property
    def hit(self) -> np.ndarray:
        """Boolean mask of the rays that touch a segment."""
        return self.segment >= 0


def _as_points(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidQueryError(f"ray_shoot: {name} must have shape (n, 2), got {arr.shape}")
    if not np.isfinite(arr).all():
        k = int(np.argmax(~np.isfinite(arr).all(axis=1)))
        raise InvalidQueryError(f"ray_shoot: {name}[{k}] is not finite: {arr[k].tolist()}")
    return arr


def _successors(starts: np.ndarray, ends: np.ndarray, tol: float) -> np.ndarray:
    """For each segment, the segment starting where it ends (-1 if none): exact match first,
    then the nearest start within ``tol``."""
    s_key = starts[:, 0] + 1j * starts[:, 1]  # complex sorts lexicographically (x, then y)
    e_key = ends[:, 0] + 1j * ends[:, 1]
    order = np.argsort(s_key, kind="stable")
    pos = np.clip(np.searchsorted(s_key[order], e_key), 0, len(order) - 1)
    nxt = np.where(s_key[order][pos] == e_key, order[pos], -1).astype(np.int64)
    loose = np.nonzero(nxt < 0)[0]
    if len(loose):
        d = np.hypot(ends[loose, None, 0] - starts[None, :, 0],
                     ends[loose, None, 1] - starts[None, :, 1])
        j = np.argmin(d, axis=1)
        ok = d[np.arange(len(loose)), j] <= tol
        nxt[loose[ok]] = j[ok]
    return nxt


@dataclass(frozen=True)
class _Boundary:
    """Segments prepared for shooting: vertex table and the maps between the two."""

    verts: np.ndarray  # (V, 2): segment starts, then the ends that start no segment
    vx: np.ndarray  # (V,) its columns, contiguous
    vy: np.ndarray
    end_vertex: np.ndarray  # (M,) vertex index of each segment's end
    owner: np.ndarray  # (V,) segment a vertex hit is reported on
    owner_pos: np.ndarray  # (V,) its position there (0, or the length for a dangling end)
    starts: np.ndarray
    ends: np.ndarray
    length: np.ndarray


def _prepare(starts, ends, next_index, tol) -> _Boundary:
    m = len(starts)
    nxt = _successors(starts, ends, tol) if next_index is None else next_index
    dangling = np.nonzero(nxt < 0)[0]
    end_vertex = nxt.copy()
    end_vertex[dangling] = m + np.arange(len(dangling))
    length = np.hypot(*(ends - starts).T)
    verts = np.concatenate([starts, ends[dangling]])
    return _Boundary(
        verts=verts,
        vx=np.ascontiguousarray(verts[:, 0]),
        vy=np.ascontiguousarray(verts[:, 1]),
        end_vertex=end_vertex,
        owner=np.concatenate([np.arange(m), dangling]).astype(np.int64),
        owner_pos=np.concatenate([np.zeros(m), length[dangling]]),
        starts=starts,
        ends=ends,
        length=length,
    )


def _exact_sides(cr, idx, ox, oy, dx, dy, vx, vy) -> None:
    """Overwrite cr[idx] by cross(d, v - o) computed exactly, then rounded (sign kept)."""
    for k in idx.tolist():
        det = _exact_cross(dx[k], dy[k], 0.0, 0.0, vx[k], vy[k], ox[k], oy[k])
        val = float(det)
        if val == 0.0 and det != 0:
            val = 5e-324 if det > 0 else -5e-324  # underflow: keep the sign
        cr[k] = val


def _sides(ox, oy, dx, dy, vx, vy):
    """For pair arrays: |d| times the signed distance of v to the ray's line (its sign
    exact), |d| times the distance of v along the ray, and v - o."""
    rx = vx - ox
    ry = vy - oy
    p1 = dx * ry
    p2 = dy * rx
    cr = p1 - p2
    # As in orient: a zero factor in both products is an exact 0 (axis-aligned cases).
    unsure = np.flatnonzero((np.abs(cr) <= _ERR * (np.abs(p1) + np.abs(p2)) + _TINY)
                            & ~(((dx == 0) | (ry == 0)) & ((dy == 0) | (rx == 0))))
    if len(unsure):
        _exact_sides(cr, unsure, ox, oy, dx, dy, vx, vy)
    return cr, dx * rx + dy * ry, rx, ry


def _vertex_contact(cr, al, rx, ry, dx, dy, tol_d, tol):
    """Vertex within tol of the ray's line (exactly on it when tol == 0) and ahead of it."""
    if tol > 0:
        return (np.abs(cr) <= tol_d) & (al > tol_d)
    # On the line v - o = lambda d exactly, and rounding keeps each component's sign.
    ahead = (((np.sign(rx) == np.sign(dx)) & (dx != 0))
             | ((np.sign(ry) == np.sign(dy)) & (dy != 0)))
    return (cr == 0) & ahead


def _pair_candidates(b: _Boundary, ox, oy, dx, dy, tol_d, seg, excl_pair, tol):
    """Contacts of P (ray, segment) pairs, given as 1-d arrays (the pair's ray and segment).

    Returns (key_v, vert, key_i, u): the best vertex contact the pair provides (its key and
    vertex index: the segment's start vertex, its dangling end, or a crossing folded onto an
    endpoint by the vertex rule) and the interior crossing (key, parameter u). Keys are |d|
    times the distance along the ray, inf where there is no contact.
    """
    ev = b.end_vertex[seg]
    cra, ala, rxa, rya = _sides(ox, oy, dx, dy, b.vx[seg], b.vy[seg])
    crb, alb, rxb, ryb = _sides(ox, oy, dx, dy, b.vx[ev], b.vy[ev])
    inf = np.inf
    key_v = np.where(_vertex_contact(cra, ala, rxa, rya, dx, dy, tol_d, tol), ala, inf)
    vert = seg
    dangling = ev >= len(b.starts)
    if dangling.any():
        kd = np.where(dangling & _vertex_contact(crb, alb, rxb, ryb, dx, dy, tol_d, tol),
                      alb, inf)
        better = kd < key_v
        key_v = np.where(better, kd, key_v)
        vert = np.where(better, ev, vert)
    # Endpoints strictly on opposite sides of the line (exact signs): the line crosses the
    # segment inside it; collinear and parallel segments never qualify.
    straddle = (np.sign(cra) * np.sign(crb) < 0) & (seg != excl_pair)
    with np.errstate(invalid="ignore", divide="ignore"):
        # |cra - crb| = |cra| + |crb| on a straddle: no cancellation.
        u = np.where(straddle, cra / (cra - crb), 0.0)
    alc = ala + u * (alb - ala)
    if tol > 0:
        ok = straddle & (alc > tol_d)
    else:
        ok = straddle.copy()
        si = np.flatnonzero(straddle)
        if len(si):
            # sign(t) = orient(o, s, e) * sign(crb) exactly on a strict straddle.
            o = np.column_stack([ox[si], oy[si]])
            ts = orient(o, b.verts[seg[si]], b.verts[ev[si]]) * np.sign(crb[si])
            ok[si[ts <= 0]] = False
    key_i = np.where(ok, alc, inf)
    # The vertex rule: a crossing within tol of an endpoint is a contact with that vertex.
    # (A vertex that close is within tol of the line, so this only guards rounding.)
    length = b.length[seg]
    pos = u * length
    for near, vid in ((ok & (pos <= tol), seg), (ok & (pos >= length - tol), ev)):
        if near.any():
            fold = near & (key_i < key_v)
            key_v = np.where(fold, key_i, key_v)
            vert = np.where(fold, vid, vert)
            key_i = np.where(near, inf, key_i)
    return key_v, vert, key_i, u


@dataclass(frozen=True)
class _Grid:
    """Uniform grid over the segments' bounding box; cell c lists items[off[c]:off[c+1]]."""

    lo: np.ndarray  # (2,) lower corner
    h: float  # cell size
    shape: tuple  # (gx, gy)
    off: np.ndarray
    items: np.ndarray
    clear: np.ndarray  # (gx * gy,) Chebyshev distance in cells to the nearest listed cell


def _clearance(count: np.ndarray, gx: int, gy: int) -> np.ndarray:
    """Chebyshev distance (in cells) from every cell to the nearest non-empty one."""
    occ = (count > 0).reshape(gx, gy)
    dist = np.where(occ, 0, gx + gy).astype(np.int64)
    reach = occ.copy()
    for r in range(1, max(gx, gy)):
        if reach.all():
            break
        grown = reach.copy()
        grown[1:, :] |= reach[:-1, :]
        grown[:-1, :] |= reach[1:, :]
        grown[:, 1:] |= grown[:, :-1].copy()
        grown[:, :-1] |= grown[:, 1:].copy()
        dist[grown & ~reach] = r
        reach = grown
    return dist.reshape(-1)


def _build_grid(b: _Boundary, margin: float, cells: int | None) -> _Grid:
    m = len(b.starts)
    pts = np.concatenate([b.starts, b.ends])
    lo = pts.min(axis=0) - 2 * margin
    span = pts.max(axis=0) + 2 * margin - lo
    if cells is None:
        # About two cells per segment; a handful of segments is cheapest as one dense block.
        cells = 1 if m <= 24 else 2 * m
    h = float(max(span.max(), 1e-300) if cells <= 1 else
              max(np.sqrt(span[0] * span[1] / cells), span.max() / cells, 1e-300))
    gx, gy = (max(1, int(np.ceil(s / h))) for s in span)
    e = b.ends
    # Cells overlapping each segment's bounding box inflated by the margin...
    c0 = np.floor((np.minimum(b.starts, e) - margin - lo) / h).astype(np.int64)
    c1 = np.floor((np.maximum(b.starts, e) + margin - lo) / h).astype(np.int64)
    c0 = np.clip(c0, 0, [gx - 1, gy - 1])
    c1 = np.clip(c1, 0, [gx - 1, gy - 1])
    nx, ny = c1[:, 0] - c0[:, 0] + 1, c1[:, 1] - c0[:, 1] + 1
    cnt = nx * ny
    seg = np.repeat(np.arange(m), cnt)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx = c0[seg, 0] + k // ny[seg]
    cy = c0[seg, 1] + k % ny[seg]
    # ... and near the segment's line (centre within half a diagonal plus the margin).
    cen = lo + (np.column_stack([cx, cy]) + 0.5) * h
    t = e[seg] - b.starts[seg]
    w = cen - b.starts[seg]
    ln = np.maximum(b.length[seg], 1e-300)
    keep = np.abs(t[:, 0] * w[:, 1] - t[:, 1] * w[:, 0]) / ln <= 0.7072 * h + margin
    cell = (cx * gy + cy)[keep]
    seg = seg[keep]
    order = np.argsort(cell, kind="stable")
    count = np.bincount(cell, minlength=gx * gy)
    off = np.concatenate([[0], np.cumsum(count)])
    return _Grid(lo=lo, h=h, shape=(gx, gy), off=off.astype(np.int64), items=seg[order],
                 clear=_clearance(count, gx, gy))


def _shoot_chunk(b: _Boundary, g: _Grid, o, d, excl, tol):
    """Shoot one chunk of rays by walking each through the grid cells it crosses (DDA),
    all rays in step; a ray stops once its best contact lies before the current cell's exit."""
    n = len(o)
    gx, gy = g.shape
    lox, loy = float(g.lo[0]), float(g.lo[1])
    hi = g.lo + np.array([gx, gy]) * g.h
    # Parameter interval of each ray inside the grid box (slab method), from t = 0.
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (g.lo - o) / d
        tb = (hi - o) / d
    tmin = np.where(d != 0, np.minimum(ta, tb), -np.inf)
    tmax = np.where(d != 0, np.maximum(ta, tb), np.inf)
    inside = ((d != 0) | ((o >= g.lo) & (o <= hi))).all(axis=1)
    t0 = np.maximum(tmin.max(axis=1), 0.0)
    t1 = tmax.min(axis=1)
    cell = np.clip(np.floor((o + t0[:, None] * d - g.lo) / g.h).astype(np.int64), 0,
                   [gx - 1, gy - 1])
    # State of the rays still walking, compacted as they finish.
    rid = np.flatnonzero(inside & (t0 <= t1))
    ox, oy = o[rid, 0], o[rid, 1]
    dx, dy = d[rid, 0], d[rid, 1]
    dd2 = dx * dx + dy * dy
    dn = np.hypot(dx, dy)
    tol_d = tol * dn
    ex = np.full(len(rid), -2, dtype=np.int64) if excl is None else excl[rid]
    t1 = t1[rid]
    tc = t0[rid]  # where each ray is now
    cx, cy = cell[rid, 0], cell[rid, 1]
    sx, sy = np.where(dx > 0, 1, -1), np.where(dy > 0, 1, -1)
    # Exit parameters are (c h + a) / d with a = lo + (d > 0) h - o; a zero component
    # never exits through that side (a huge offset times an infinite inverse).
    with np.errstate(divide="ignore"):
        idx, idy = 1.0 / np.abs(dx), 1.0 / np.abs(dy)
    ax = np.where(dx > 0, lox + g.h - ox, np.where(dx < 0, ox - lox, 1e300))
    ay = np.where(dy > 0, loy + g.h - oy, np.where(dy < 0, oy - loy, 1e300))
    hx, hy = np.where(dx < 0, -1.0, 1.0), np.where(dy < 0, -1.0, 1.0)
    bv = np.full(len(rid), np.inf)
    bvert = np.zeros(len(rid), dtype=np.int64)
    bi = np.full(len(rid), np.inf)
    bseg = np.zeros(len(rid), dtype=np.int64)
    bu = np.zeros(len(rid))
    res_v = np.full(n, np.inf)
    res_vert = np.zeros(n, dtype=np.int64)
    res_i = np.full(n, np.inf)
    res_seg = np.zeros(n, dtype=np.int64)
    res_u = np.zeros(n)
    gcount = np.diff(g.off)
    gclear = g.clear
    while len(rid):
        cid = cx * gy + cy
        cnt = gcount[cid]
        grp = np.flatnonzero(cnt)
        if len(grp):
            cg = cnt[grp]
            rep = np.repeat(grp, cg)
            first = np.cumsum(cg) - cg
            seg = g.items[np.repeat(g.off[cid[grp]] - first, cg) + np.arange(len(rep))]
            kv, vert, ki, u = _pair_candidates(b, ox[rep], oy[rep], dx[rep], dy[rep],
                                               tol_d[rep], seg, ex[rep], tol)
            ar = np.arange(len(rep))
            mv = np.minimum.reduceat(kv, first)
            jv = np.minimum.reduceat(np.where(kv == np.repeat(mv, cg), ar, len(ar)), first)
            up = mv < bv[grp]
            bv[grp[up]] = mv[up]
            bvert[grp[up]] = vert[jv[up]]
            mi = np.minimum.reduceat(ki, first)
            ji = np.minimum.reduceat(np.where(ki == np.repeat(mi, cg), ar, len(ar)), first)
            up = mi < bi[grp]
            bi[grp[up]] = mi[up]
            bseg[grp[up]] = seg[ji[up]]
            bu[grp[up]] = u[ji[up]]
        # Leave the cell through its nearer side; stop once the best contact is behind it.
        tx = (hx * cx * g.h + ax) * idx
        ty = (hy * cy * g.h + ay) * idy
        go_x = tx <= ty
        t_exit = np.where(go_x, tx, ty)
        cx = np.where(go_x, cx + sx, cx)
        cy = np.where(go_x, cy, cy + sy)
        stop = ((np.minimum(bv, bi) <= t_exit * dd2) | (t_exit > t1)
                | (cx < 0) | (cx >= gx) | (cy < 0) | (cy >= gy))
        # Empty-space skipping: from an empty cell at Chebyshev clearance K, every cell
        # within K - 1 rings is empty, so the ray may jump (K - 1) cell sizes at once.
        jump = tc + (gclear[cid] - 1) * g.h / dn
        far = (jump > t_exit) & ~stop
        tc = np.where(far, jump, t_exit)
        if far.any():
            fi = np.flatnonzero(far)
            cx[fi] = np.floor((ox[fi] + jump[fi] * dx[fi] - lox) / g.h).astype(np.int64)
            cy[fi] = np.floor((oy[fi] + jump[fi] * dy[fi] - loy) / g.h).astype(np.int64)
            stop[fi] = ((jump[fi] > t1[fi]) | (cx[fi] < 0) | (cx[fi] >= gx) | (cy[fi] < 0)
                        | (cy[fi] >= gy))
        if stop.any():
            r = rid[stop]
            res_v[r], res_vert[r], res_i[r] = bv[stop], bvert[stop], bi[stop]
            res_seg[r], res_u[r] = bseg[stop], bu[stop]
            keep = ~stop
            rid, ox, oy, dx, dy, dd2, dn, tol_d, ex, t1, tc = (
                z[keep] for z in (rid, ox, oy, dx, dy, dd2, dn, tol_d, ex, t1, tc))
            cx, cy, sx, sy, ax, ay, idx, idy, hx, hy = (
                z[keep] for z in (cx, cy, sx, sy, ax, ay, idx, idy, hx, hy))
            bv, bvert, bi, bseg, bu = (z[keep] for z in (bv, bvert, bi, bseg, bu))

    use_v = res_v <= res_i  # a tie is the same point: report it as the vertex
    found = np.minimum(res_v, res_i) < np.inf
    seg = np.where(use_v, b.owner[res_vert], res_seg)
    st, en = b.starts[res_seg], b.ends[res_seg]
    pt_i = st + res_u[:, None] * (en - st)
    point = np.where(use_v[:, None], b.verts[res_vert], pt_i)
    ln = b.length[res_seg]
    position = np.where(use_v, b.owner_pos[res_vert], np.clip(res_u * ln, 0.0, ln))
    seg = np.where(found, seg, -1)
    position = np.where(found, position, np.nan)
    point = np.where(found[:, None], point, np.nan)
    distance = np.where(found, np.hypot(*(point - o).T), np.inf)
    return seg, position, distance, point


def ray_shoot(starts, ends, origins, directions, *, next_index=None, exclude=None,
              tol=None, chunk=None) -> RayHits:
    """First boundary point touched by each of N rays, against M directed segments.

    Conventions:

    - A ray is the half-line ``origin + t * direction``, ``t > 0`` (directions need not be
      unit). Contacts at distance <= ``tol`` from the origin are ignored (the robot is
      leaving the boundary there), and the ``exclude`` segment's own interior is ignored.
    - The answer is the first point touched, crossing or touching, over all segments.
    - Touching a vertex counts as contact (deliberately conservative): a crossing within
      ``tol`` of a segment endpoint, or a vertex within ``tol`` of the ray's line (a ray that
      grazes a reflex corner), is a hit on that vertex. It is reported on the segment that
      STARTS there, at position 0.0 (``next_index`` names it); an end that starts no segment
      (``next_index`` -1) is reported on its own segment at its length.
    - A segment collinear with the ray is not counted itself: the ray first touches its nearer
      endpoint, which the neighbouring segment provides (the vertex rule then applies).
      Parallel segments off the ray's line are never hit.
    - Which side of a ray's line each vertex lies on is decided exactly (float filter, exact
      Fraction fallback); with ``tol=0`` every decision is exact (vertex contact means exactly
      on the line, "ahead" means t > 0 exactly). Positions and distances are floats;
      "distance <= tol" is measured along the ray.

    Parameters
    ----------
    starts, ends : array_like, shape (M, 2)
        Segment endpoints in boundary direction. When ``next_index[k] >= 0`` the end of
        segment k is taken to be the start of segment ``next_index[k]``.
    origins, directions : array_like, shape (N, 2)
        Ray origins and directions (nonzero).
    next_index : array_like of int, shape (M,), optional
        Index of the segment that starts where segment k ends, -1 for none (for an
        :class:`~synth.environment.Environment` pass ``env.edge_next``). When None it is found
        by matching endpoints (exactly, then the nearest start within ``tol``).
    exclude : array_like of int, shape (N,) or int, optional
        Segment to ignore per ray (the one the ray leaves from), -1 for none. Its interior
        is never hit; its endpoints are vertices shared with its neighbours and still count
        (only a ray running back along it, heading ~pi, can touch them).
    tol : float, optional
        Absolute length tolerance >= 0; default ``1e-9`` times the bounding-box size of the
        segments.
    chunk : int, optional
        Rays processed together (default: about 2.6e5 ray-segment pairs per step). Only
        memory and speed depend on it, never the answer.

    Returns
    -------
    RayHits
        ``segment`` (-1: nothing hit), ``position``, ``distance`` and ``point`` per ray.

    Raises
    ------
    InvalidQueryError
        On malformed shapes, non-finite input, a zero direction or bad indices.

    Notes
    -----
    Cost is O(N M) for one dense block, and about O(N (sqrt(M) + k)) with the grid (k the
    segments in the cells a ray visits): 3e5 to 6e5 rays/s for 100 or 1,000 edges on one core
    (``benchmarks/bench_raycast.py``).

    Examples
    --------
    >>> from synth.environment import Environment
    >>> env = Environment([[0, 0], [4, 0], [4, 3], [0, 3]])
    >>> hits = ray_shoot(env.edge_start, env.edge_end, [[1, 0], [0, 0]], [[0, 1], [1, 1]],
    ...                  next_index=env.edge_next, exclude=[0, 0])
    >>> hits.segment.tolist(), hits.position.tolist(), hits.distance.tolist()
    ([2, 2], [3.0, 1.0], [3.0, 4.242640687119285])
    >>> hits = ray_shoot(env.edge_start, env.edge_end, [1, 0], [3, 3], exclude=0)
    >>> hits.segment.tolist(), hits.position.tolist()  # exactly at the corner (4, 3)
    ([2], [0.0])
    """
    starts = _as_points(starts, "starts")
    ends = _as_points(ends, "ends")
    if len(starts) != len(ends):
        raise InvalidQueryError(
            f"ray_shoot: {len(starts)} segment starts but {len(ends)} ends"
        )
    origins = _as_points(origins, "origins")
    directions = _as_points(directions, "directions")
    n, m = len(origins), len(starts)
    if len(directions) != n:
        raise InvalidQueryError(f"ray_shoot: {n} origins but {len(directions)} directions")
    zero = ~(directions != 0).any(axis=1)
    if zero.any():
        raise InvalidQueryError(f"ray_shoot: directions[{int(np.argmax(zero))}] is zero")
    if tol is None:
        span = float(np.ptp(np.concatenate([starts, ends]), axis=0).max()) if m else 1.0
        tol = DEFAULT_RELATIVE_TOLERANCE * (span if span > 0 else 1.0)
    tol = float(tol)
    if not (np.isfinite(tol) and tol >= 0):
        raise InvalidQueryError(f"ray_shoot: tol must be finite and >= 0, got {tol}")
    excl = None
    if exclude is not None:
        excl = np.broadcast_to(np.asarray(exclude), (n,))
        if not np.issubdtype(excl.dtype, np.integer):
            raise InvalidQueryError(f"ray_shoot: exclude must be integers, got {excl.dtype}")
        bad = (excl < -1) | (excl >= m)
        if bad.any():
            k = int(np.argmax(bad))
            raise InvalidQueryError(
                f"ray_shoot: exclude[{k}] = {excl[k]} is not a segment (0..{m - 1}) or -1"
            )
        excl = excl.astype(np.int64)

    if next_index is not None:
        nxt = np.asarray(next_index)
        if nxt.shape != (m,) or not np.issubdtype(nxt.dtype, np.integer):
            raise InvalidQueryError(
                f"ray_shoot: next_index must be ({m},) integers, got {nxt.shape} {nxt.dtype}"
            )
        bad = (nxt < -1) | (nxt >= m)
        if bad.any():
            k = int(np.argmax(bad))
            raise InvalidQueryError(
                f"ray_shoot: next_index[{k}] = {nxt[k]} is not a segment (0..{m - 1}) or -1"
            )
        next_index = nxt.astype(np.int64)
    return _shoot(starts, ends, origins, directions, next_index, excl, tol, chunk, cells=None)


@functools.lru_cache(maxsize=16)
def _prepared(starts: bytes, ends: bytes, next_index: bytes | None, tol: float,
              cells: int | None) -> tuple[_Boundary, _Grid]:
    """Vertex table and grid of a segment set, cached by content: a simulation shoots
    against the same boundary again and again."""
    st = np.frombuffer(starts, dtype=float).reshape(-1, 2)
    en = np.frombuffer(ends, dtype=float).reshape(-1, 2)
    nxt = None if next_index is None else np.frombuffer(next_index, dtype=np.int64)
    b = _prepare(st, en, nxt, tol)
    span = float(np.ptp(b.verts, axis=0).max())
    # Cells list every segment passing within this margin, so a contact up to tol off
    # the ray, or a cell boundary misplaced by rounding, is never missed.
    g = _build_grid(b, tol + 1e-7 * max(span, 1e-300), cells)
    for arr in (*vars(b).values(), *vars(g).values()):
        if isinstance(arr, np.ndarray):
            arr.setflags(write=False)
    return b, g


def _shoot(starts, ends, origins, directions, next_index, excl, tol, chunk, *, cells):
    """ray_shoot after validation; ``cells`` overrides the grid size (1: one dense block)."""
    n, m = len(origins), len(starts)
    seg = np.full(n, -1, dtype=np.int64)
    position = np.full(n, np.nan)
    distance = np.full(n, np.inf)
    point = np.full((n, 2), np.nan)
    if m and n:
        if cells is None and n * m <= _DENSE_ENTRIES:
            cells = 1  # few rays: one dense block beats walking the grid step by step
        nxt = None if next_index is None else np.ascontiguousarray(next_index, dtype=np.int64)
        b, g = _prepared(starts.tobytes(), ends.tobytes(),
                         None if nxt is None else nxt.tobytes(), float(tol), cells)
        if chunk is None:
            chunk = max(1, _DEFAULT_CHUNK_ENTRIES // max(1, int(np.diff(g.off).max())))
        chunk = int(chunk)
        if chunk < 1:
            raise InvalidQueryError(f"ray_shoot: chunk must be >= 1, got {chunk}")
        for lo in range(0, n, chunk):
            sl = slice(lo, min(n, lo + chunk))
            out = _shoot_chunk(b, g, origins[sl], directions[sl],
                               None if excl is None else excl[sl], tol)
            seg[sl], position[sl], distance[sl], point[sl] = out
    for arr in (seg, position, distance, point):
        arr.setflags(write=False)
    return RayHits(segment=seg, position=position, distance=distance, point=point)
