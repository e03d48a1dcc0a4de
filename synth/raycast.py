"""Vectorised ray shooting: the first boundary point each of many rays touches.

Ray shooting works on any set of directed segments (the edges of an
:class:`~synth.environment.Environment` or the partitioned boundary of Algorithm 1). One
kernel evaluates (ray, segment) pairs as flat arrays, rejecting most of them with one float
comparison per endpoint that is exact in effect (both sides certified, same sign, beyond
tol). For few pairs it sees every pair at once (one dense block); otherwise the segments are
binned in a uniform grid and a pool of a few thousand rays walks it together, cell by cell
(a vectorised DDA with empty-space skipping), each stopping once its best contact lies before
the cell it is leaving, and a waiting ray taking its place. A ray stepping into a cell skips
the segments the cell it left also lists. Cells list every segment within ``tol`` plus a
rounding margin, so both ways give identical answers (tested). The only Python loops are the
batch loop, the walk's steps and the rare exact re-decisions. Where ``synth._kernels`` is
built, a compiled loop walks the rays one by one with the same expressions, and leaves to the
numpy walk the rays whose sides need the exact decision (tests/test_native.py compares the
two). The prepared grid is cached by the segments' content.

Which side of a ray's line a vertex lies on is decided by :mod:`synth.geometry`'s float
filter with the exact fallback; this module only organises which pairs are looked at.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import numpy as np

from synth import _native
from synth.errors import InvalidQueryError
from synth.geometry import _ERR, _TINY, _exact_sides, _sides, _uncertain_sides, orient
from synth.raycast_grid import (
    Boundary,
    Grid,
    build_grid,
    prepare,
    walk_start,
)
from synth.tolerance import Tolerances

__all__ = ["RayHits", "ray_shoot", "DEFAULT_RELATIVE_TOLERANCE"]

log = logging.getLogger(__name__)

#: Default length tolerance of :func:`ray_shoot`, relative to the segments' bounding box.
DEFAULT_RELATIVE_TOLERANCE = Tolerances().length_rel

# Ray-segment pairs per step of a chunk (bounds memory: a few dozen float arrays this long).
_DEFAULT_CHUNK_ENTRIES = 1 << 18
# Rays walking the grid together by default: arrays this short stay in a core's cache
# (measured on benchmarks/bench_raycast.py: 4k to 8k rays beat 16k to 43k by 10 to 25%).
_POOL_RAYS = 1 << 13
# Below this many ray-segment pairs one dense block is cheaper than the grid walk.
_DENSE_ENTRIES = 1 << 16
# Rays set up together (the walking pool is refilled from them).
_BATCH_RAYS = 1 << 17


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


def _vertex_contact(cr, al, rx, ry, dx, dy, tol_d, tol):
    """Vertex within tol of the ray's line (exactly on it when tol == 0) and ahead of it."""
    if tol > 0:
        return (np.abs(cr) <= tol_d) & (al > tol_d)
    # On the line v - o = lambda d exactly, and rounding keeps each component's sign.
    ahead = (((np.sign(rx) == np.sign(dx)) & (dx != 0))
             | ((np.sign(ry) == np.sign(dy)) & (dy != 0)))
    return (cr == 0) & ahead


def _pair_candidates(b: Boundary, ox, oy, dx, dy, tol_d, thr, cert, excl, rep, seg, tol):
    """Contacts of P (ray, segment) pairs: pair j is ray rep[j] (an index into the per-ray
    arrays ox ... excl) and segment seg[j]; rep is nondecreasing.

    Returns (pair_ray, key, is_vertex, ident, u) for the pairs with a contact only, in pair
    order: the pair's ray, its best contact's key (|d| times the distance along the ray),
    whether that contact is a vertex (the segment's start vertex, its dangling end, or a
    crossing folded onto an endpoint by the vertex rule; ident is then the vertex index) or
    an interior crossing (ident is the segment, u the parameter along it). A vertex wins a
    tie with the pair's own crossing (the same point).
    """
    ev = b.end_vertex.take(seg)
    pdx, pdy = dx.take(rep), dy.take(rep)
    pox, poy = ox.take(rep), oy.take(rep)
    cra, rxa, rya = _sides(pox, poy, pdx, pdy, b.vx.take(seg), b.vy.take(seg))
    crb, rxb, ryb = _sides(pox, poy, pdx, pdy, b.vx.take(ev), b.vy.take(ev))
    # Cheap rejection, exact in effect: where both float sides exceed thr = max(tol_d, cert)
    # with one sign, both signs are certified and equal (no crossing) and both ends are
    # beyond tol of the line (no vertex contact), so the pair has no contact; the full
    # evaluation below would compute the same values and agree. fmin/fmax skip a nan side
    # (overflow) as the full evaluation does. Typically about half the pairs go on.
    t = thr.take(rep)
    c = np.flatnonzero((np.fmin(cra, crb) <= t) & (np.fmax(cra, crb) >= -t))
    rep, seg, ev = rep.take(c), seg.take(c), ev.take(c)
    pdx, pdy = pdx.take(c), pdy.take(c)
    cra, rxa, rya = cra.take(c), rxa.take(c), rya.take(c)
    crb, rxb, ryb = crb.take(c), rxb.take(c), ryb.take(c)
    pc = cert.take(rep)
    for cr, rx, ry, vid in ((cra, rxa, rya, seg), (crb, rxb, ryb, ev)):
        k = _uncertain_sides(cr, rx, ry, pdx, pdy, pc)
        if len(k):
            r = rep[k]
            _exact_sides(cr, k, ox[r], oy[r], pdx[k], pdy[k], b.vx[vid[k]], b.vy[vid[k]])
    ptol = tol_d.take(rep)
    ala = pdx * rxa + pdy * rya
    alb = pdx * rxb + pdy * ryb
    inf = np.inf
    key_v = np.where(_vertex_contact(cra, ala, rxa, rya, pdx, pdy, ptol, tol), ala, inf)
    vert = seg
    dangling = ev >= len(b.starts)
    if dangling.any():
        kd = np.where(dangling & _vertex_contact(crb, alb, rxb, ryb, pdx, pdy, ptol, tol),
                      alb, inf)
        better = kd < key_v
        key_v = np.where(better, kd, key_v)
        vert = np.where(better, ev, vert)
    # Endpoints strictly on opposite sides of the line (exact signs): the line crosses the
    # segment inside it; collinear and parallel segments never qualify.
    straddle = (((cra < 0) & (crb > 0)) | ((cra > 0) & (crb < 0))) & (seg != excl.take(rep))
    with np.errstate(invalid="ignore", divide="ignore"):
        # |cra - crb| = |cra| + |crb| on a straddle: no cancellation.
        u = np.where(straddle, cra / (cra - crb), 0.0)
    alc = ala + u * (alb - ala)
    if tol > 0:
        ok = straddle & (alc > ptol)
    else:
        ok = straddle.copy()
        si = np.flatnonzero(straddle)
        if len(si):
            # sign(t) = orient(o, s, e) * sign(crb) exactly on a strict straddle.
            r = rep[si]
            o = np.column_stack([ox[r], oy[r]])
            ts = orient(o, b.verts[seg[si]], b.verts[ev[si]]) * np.sign(crb[si])
            ok[si[ts <= 0]] = False
    key_i = np.where(ok, alc, inf)
    # The vertex rule: a crossing within tol of an endpoint is a contact with that vertex.
    # (A vertex that close is within tol of the line, so this only guards rounding.)
    length = b.length.take(seg)
    pos = u * length
    for near, vid in ((ok & (pos <= tol), seg), (ok & (pos >= length - tol), ev)):
        if near.any():
            fold = near & (key_i < key_v)
            key_v = np.where(fold, key_i, key_v)
            vert = np.where(fold, vid, vert)
            key_i = np.where(near, inf, key_i)
    is_v = key_v <= key_i
    key = np.minimum(key_v, key_i)
    f = np.flatnonzero(key < inf)
    return (rep.take(f), key.take(f), is_v.take(f), np.where(is_v, vert, seg).take(f),
            u.take(f))


def _walk(b: Boundary, g: Grid, waiting, rays, tol, pool, res) -> None:
    """The numpy walk of _shoot_chunk: the rays of ``waiting`` (walk_start's state, rays that
    meet the grid box) walk the grid, at most ``pool`` in step, updating ``res`` (each ray's
    best contact: key, vertex or not, vertex or segment index, parameter u) in place."""
    ox_all, oy_all, dx_all, dy_all, tol_all, thr_all, cert_all, ex_all = rays
    res_key, res_isv, res_id, res_u = res
    gx, gy = g.shape
    lox, loy = float(g.lo[0]), float(g.lo[1])
    # At most `pool` rays walk at once, and finished ones are replaced by waiting ones: short
    # arrays stay in cache, and the many rays that stop within a few cells leave no long
    # tail of nearly empty steps (a fixed batch runs as long as its longest walk).
    admitted, n = 0, len(waiting[0])
    state = tuple(z[:0] for z in waiting)
    bkey = np.zeros(0)
    gcount = np.diff(g.new_off)
    gclear = g.clear
    while True:
        # Top up once a quarter of the pool has finished (fewer, larger copies).
        if admitted < n and len(state[0]) <= pool - max(1, pool // 4):
            lo, admitted = admitted, min(n, admitted + pool - len(state[0]))
            new = tuple(z[lo:admitted] for z in waiting)
            state = tuple(np.concatenate([z, w]) for z, w in zip(state, new, strict=True))
            bkey = np.concatenate([bkey, np.full(len(new[0]), np.inf)])
        if not len(state[0]):
            if admitted < n:
                continue
            break
        rid, cx, cy, tc, t1, dd2, hdn, sx, sy, ax, ay, idx, idy, hxh, hyh, side = state
        cid = cx * gy + cy
        code = side * (gx * gy) + cid
        cnt = gcount.take(code)
        grp = np.flatnonzero(cnt)
        if len(grp):
            cg = cnt.take(grp)
            rep = np.repeat(rid.take(grp), cg)  # the pair's ray, by index into the chunk
            first = np.cumsum(cg) - cg
            seg = g.new_items.take(np.repeat(g.new_off.take(code.take(grp)) - first, cg)
                                   + np.arange(len(rep)))
            pr, key, is_v, ident, u = _pair_candidates(b, ox_all, oy_all, dx_all, dy_all,
                                                       tol_all, thr_all, cert_all, ex_all,
                                                       rep, seg, tol)
            if len(pr):
                # Best contact per ray among this cell's: the smallest key, a vertex before a
                # crossing at the same key (the same point), else the first listed.
                st = np.flatnonzero(np.concatenate([[True], pr[1:] != pr[:-1]]))
                mk = np.minimum.reduceat(key, st)
                m = len(key)
                at_min = key == np.repeat(mk, np.diff(np.append(st, m)))
                order = np.arange(m) + m * ~is_v
                j = np.minimum.reduceat(np.where(at_min, order, 2 * m), st) % m
                r = pr.take(st)
                cur = res_key.take(r)
                jv = is_v.take(j)
                up = np.flatnonzero((mk < cur) | ((mk == cur) & jv & ~res_isv.take(r)))
                if len(up):
                    r, j = r.take(up), j.take(up)
                    res_key[r] = mk.take(up)
                    res_isv[r] = jv.take(up)
                    res_id[r] = ident.take(j)
                    res_u[r] = u.take(j)
                    bkey = res_key.take(rid)
        # Leave the cell through its nearer side; stop once the best contact is behind it.
        tx = (hxh * cx + ax) * idx
        ty = (hyh * cy + ay) * idy
        go_x = tx <= ty
        t_exit = np.minimum(tx, ty)
        cx = cx + sx * go_x
        cy = cy + sy * ~go_x
        side = np.where(go_x, (1 - sx) >> 1, (5 - sy) >> 1)  # 0 +x, 1 -x, 2 +y, 3 -y
        # A negative index seen as unsigned is huge: one comparison per axis for both ends.
        stop = ((bkey <= t_exit * dd2) | (t_exit > t1)
                | (cx.view(np.uint64) >= gx) | (cy.view(np.uint64) >= gy))
        # Empty-space skipping: from an empty cell at Chebyshev clearance K, every cell
        # within K - 1 rings is empty, so the ray may jump (K - 1) cell sizes at once.
        # Clearance 1 means no jump: tc + 0 can still exceed a t_exit rounded below tc (a
        # ray entering its cell exactly at a corner), and that zero-length "jump" back onto
        # the same corner looped forever.
        clear = gclear.take(cid)
        jump = tc + (clear - 1) * hdn
        fi = np.flatnonzero((jump > t_exit) & (clear > 1) & ~stop)
        tc = t_exit
        if len(fi):
            jf, rf = jump[fi], rid[fi]
            tc[fi] = jf
            side[fi] = 4
            cx[fi] = np.floor((ox_all[rf] + jf * dx_all[rf] - lox) / g.h).astype(np.int64)
            cy[fi] = np.floor((oy_all[rf] + jf * dy_all[rf] - loy) / g.h).astype(np.int64)
            stop[fi] = ((jf > t1[fi]) | (cx[fi].view(np.uint64) >= gx)
                        | (cy[fi].view(np.uint64) >= gy))
        state = (rid, cx, cy, tc, t1, dd2, hdn, sx, sy, ax, ay, idx, idy, hxh, hyh, side)
        if stop.any():
            keep = np.flatnonzero(~stop)
            state = tuple(z.take(keep) for z in state)
            bkey = bkey.take(keep)


def _shoot_chunk(b: Boundary, g: Grid, o, d, excl, tol, pool):
    """Shoot one chunk of rays by walking each through the grid cells it crosses (DDA),
    at most ``pool`` rays in step; a ray stops once its best contact lies before the
    current cell's exit, and the rays waiting take its place."""
    n = len(o)
    # Per-ray constants, indexed by ray in the chunk (the pairs gather them).
    ox_all, oy_all = np.ascontiguousarray(o[:, 0]), np.ascontiguousarray(o[:, 1])
    dx_all, dy_all = np.ascontiguousarray(d[:, 0]), np.ascontiguousarray(d[:, 1])
    dn_all = np.hypot(dx_all, dy_all)
    tol_all = tol * dn_all
    # An upper bound, per ray, of Shewchuk's bound on every cross(d, v - o) with v a vertex:
    # |d_x (v_y - o_y)| + |d_y (v_x - o_x)| <= (|d_x| + |d_y|) (max |v| + max |o|), with
    # slack for the roundings on both sides. It certifies nearly all signs with one
    # comparison; see _uncertain_sides.
    vmax = float(max(np.abs(b.vx).max(), np.abs(b.vy).max()))
    cert_all = (_ERR * (1.0 + 1e-6) * (np.abs(dx_all) + np.abs(dy_all))
                * (vmax + np.maximum(np.abs(ox_all), np.abs(oy_all))) + 2 * _TINY)
    thr_all = np.maximum(tol_all, cert_all)
    ex_all = np.full(n, -2, dtype=np.int64) if excl is None else excl
    # The best contact per ray: key, vertex or not, vertex or segment index, parameter u.
    res_key = np.full(n, np.inf)
    res_isv = np.zeros(n, dtype=bool)
    res_id = np.zeros(n, dtype=np.int64)
    res_u = np.zeros(n)
    # Every ray's walk depends on its own contacts only: the compiled walk takes them one
    # after the other, and leaves to the numpy walk the few that meet a side the float filter
    # cannot certify (the exact decision) and every ray of an exact (tol = 0) shoot.
    per_ray = (ox_all, oy_all, dx_all, dy_all, dn_all)
    if _native.AVAILABLE and tol > 0 and n:
        redo = _native.ray_walk((ox_all, oy_all, dx_all, dy_all, ex_all), g, b, tol,
                                (_ERR, _TINY), res_key, res_isv, res_id, res_u)
        left = np.flatnonzero(redo)
        res_key[left], res_isv[left], res_id[left], res_u[left] = np.inf, False, 0, 0.0
        state = walk_start(g, *(z.take(left) for z in per_ray), 0)
        state = (left.take(state[0]), *state[1:])   # their indices in the chunk
    else:
        state = walk_start(g, *per_ray, 0)
    _walk(b, g, state, (ox_all, oy_all, dx_all, dy_all, tol_all, thr_all, cert_all, ex_all),
          tol, pool, (res_key, res_isv, res_id, res_u))

    # Report each ray's best contact: a vertex on the segment that starts there (owner), a
    # crossing at its parameter on the segment.
    # Whole-array selects on contiguous columns: several times faster than scattering
    # into (n, 2) arrays through index lists, with the same float operations.
    found = res_key < np.inf
    isv = found & res_isv
    vert = np.where(isv, res_id, 0)
    s = np.where(isv, 0, res_id)
    sx, sy = b.vx.take(s), b.vy.take(s)  # segment starts are the first M vertices
    ui = res_u
    px = np.where(isv, b.vx.take(vert), sx + ui * (b.ex.take(s) - sx))
    py = np.where(isv, b.vy.take(vert), sy + ui * (b.ey.take(s) - sy))
    ln = b.length.take(s)
    seg = np.where(isv, b.owner.take(vert), s)
    position = np.where(isv, b.owner_pos.take(vert), np.clip(ui * ln, 0.0, ln))
    nan = np.nan
    seg = np.where(found, seg, -1)
    position = np.where(found, position, nan)
    px, py = np.where(found, px, nan), np.where(found, py, nan)
    distance = np.where(found, np.hypot(px - ox_all, py - oy_all), np.inf)
    return seg, position, distance, np.column_stack([px, py])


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
        Rays walking the grid together (default 8192, fewer where cells list many
        segments: at most about 2.6e5 ray-segment pairs per step). Only memory and speed
        depend on it, never the answer.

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
    segments in the cells a ray visits): 7e5 to 1.1e6 rays/s for 100 edges and 6e5 to 7e5
    for 1,000 edges on one (shared, busy) core (``benchmarks/bench_raycast.py``).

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
              cells: int | None) -> tuple[Boundary, Grid]:
    """Vertex table and grid of a segment set, cached by content: a simulation shoots
    against the same boundary again and again."""
    st = np.frombuffer(starts, dtype=float).reshape(-1, 2)
    en = np.frombuffer(ends, dtype=float).reshape(-1, 2)
    nxt = None if next_index is None else np.frombuffer(next_index, dtype=np.int64)
    b = prepare(st, en, nxt, tol)
    span = float(np.ptp(b.verts, axis=0).max())
    # Cells list every segment passing within this margin, so a contact up to tol off
    # the ray, or a cell boundary misplaced by rounding, is never missed.
    g = build_grid(b, tol + 1e-7 * max(span, 1e-300), cells)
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
            chunk = max(1, min(_POOL_RAYS,
                               _DEFAULT_CHUNK_ENTRIES // max(1, g.max_list)))
        chunk = int(chunk)
        if chunk < 1:
            raise InvalidQueryError(f"ray_shoot: chunk must be >= 1, got {chunk}")
        # A batch's set-up arrays are a few dozen times its length; `chunk` rays walk at once.
        batch = max(chunk, _BATCH_RAYS)
        for lo in range(0, n, batch):
            sl = slice(lo, min(n, lo + batch))
            out = _shoot_chunk(b, g, origins[sl], directions[sl],
                               None if excl is None else excl[sl], tol, chunk)
            seg[sl], position[sl], distance[sl], point[sl] = out
    for arr in (seg, position, distance, point):
        arr.setflags(write=False)
    return RayHits(segment=seg, position=position, distance=distance, point=point)
