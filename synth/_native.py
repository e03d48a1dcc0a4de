"""The compiled per-pair loops of the graph build and the plan search's per-arc steps
(``synth/_kernels.c``), through ctypes.

:data:`AVAILABLE` says whether the library was built (``pip install`` compiles it where a C
compiler is found); ``SYNTH_NATIVE=0`` in the environment turns it off. The library also
holds an allocator for numpy that reuses freed blocks (:func:`cached_memory`, which graph
builds run in), reached through two Python methods, and a third that gives ctypes the arrays'
addresses (``_pointers``). The callers in :mod:`synth.safety`, :mod:`synth.visibility`,
:mod:`synth.transition`, :mod:`synth.navigate`, :mod:`synth.graph` and :mod:`synth.raycast`
use the numpy code they always had when it is off; the loops compute the same expressions,
so the answers are the same bits either way (tests/test_native.py compares them).
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import os

import numpy as np

from synth._arrays import per_row

_LIB = None
if os.environ.get("SYNTH_NATIVE", "1") != "0":
    try:
        _spec = importlib.util.find_spec("synth._kernels")
        if _spec is not None and _spec.origin:
            _LIB = ctypes.CDLL(_spec.origin)
    except (ImportError, OSError):  # not built, or built for another interpreter
        _LIB = None

#: Whether the compiled loops are used.
AVAILABLE = _LIB is not None

_MODULE = None   # the same library imported as a module: its allocator's Python methods
if _LIB is not None:
    try:
        from synth import _kernels as _MODULE
    except ImportError:
        _MODULE = None
_CACHING = False


def _pointers_py(*args) -> tuple:
    """``_kernels.pointers``: the arguments, each numpy array replaced by its address."""
    return tuple(a.ctypes.data if isinstance(a, np.ndarray) and a.ndim else a for a in args)


#: A ctypes call's arguments with its arrays as addresses (``_LIB.f(*_pointers(...))``):
#: ``a.ctypes.data`` makes an object per call, 700k of them in a warehouse graph build.
_pointers = _MODULE.pointers if _MODULE is not None else _pointers_py


def _cache_budget() -> int:
    """Bytes the allocator cache may hold: an eighth of the memory, at most 2 GiB."""
    try:
        mem = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        mem = 1 << 32
    return int(min(1 << 31, max(mem // 8, 1 << 26)))


@contextlib.contextmanager
def cached_memory():
    """Within this block numpy's arrays of 64 KB and more come from a cache of freed blocks
    (``_kernels.c``'s allocator) instead of fresh memory from the kernel.

    On the virtual machines we build on, memory freed goes back to the host and faulting it
    in again costs more than the arithmetic on it; a graph build frees and allocates
    gigabytes (on the warehouse the kernel's page clearing was a sixth of the build, the
    cache halves it). Yields the allocator's counters afterwards: a dict filled on exit with
    ``hits``, ``misses``, ``fresh`` and ``released`` (bytes). Nested blocks, threads other
    than the first to enter, and builds without the library use numpy's own allocator.

    Examples
    --------
    >>> with cached_memory() as stats:
    ...     a = np.ones(1 << 20); del a; b = np.zeros(1 << 20)
    >>> bool(b.any()), not AVAILABLE or stats["hits"] >= 1
    (False, True)
    """
    global _CACHING
    stats: dict = {}
    if _MODULE is None or _CACHING:
        yield stats
        return
    _CACHING = True
    old = _MODULE.use_cache(_cache_budget())
    try:
        yield stats
    finally:
        _CACHING = False
        hits, misses, fresh, released = _MODULE.restore_handler(old)
        stats.update(hits=hits, misses=misses, fresh=fresh, released=released)

_P, _I, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double
if _LIB is not None:
    _LIB.blockers_boxed.restype = _I
    _LIB.blockers_boxed.argtypes = [_I, _P, _P, _P, _P, _P, _D, _D, _D, _P, _P, _I, _P, _P,
                                    _P, _P, _P, _I, _I, _P, _P]
    _LIB.sightline.restype = ctypes.c_int
    _LIB.sightline.argtypes = [_I] + [_P] * 6 + [_I] + [_P] * 4 + [_D, _D, _D, _I, _P]
    _LIB.relevant_edges.restype = _I
    _LIB.relevant_edges.argtypes = [_I, _I] + [_P] * 7 + [_D, _P, _P, _I, _P, _P]
    _LIB.facing_upper.restype = _I
    _LIB.facing_upper.argtypes = [_I] + [_P] * 12
    _LIB.candidates.restype = _I
    _LIB.candidates.argtypes = [_I, _P, _P, _P, _P, _D, _I] + [_P] * 9
    _LIB.beam_blockers.restype = ctypes.c_int
    _LIB.beam_blockers.argtypes = ([_I] + [_P] * 4 + [_I, _P, _I] + [_P] * 3 + [_I, _I]
                                   + [_P] * 5 + [_I, _P, _D, _P, _P])
    _LIB.orient_filter.restype = None
    _LIB.orient_filter.argtypes = [_I, _P, _P, _P, _D, _D, _P]
    _LIB.sample_points.restype = _I
    _LIB.sample_points.argtypes = [_I, _I] + [_P] * 7 + [_D] + [_P] * 3
    _LIB.sample_clip.restype = _I
    _LIB.sample_clip.argtypes = [_I] + [_P] * 13
    _LIB.sample_gaps.restype = None
    _LIB.sample_gaps.argtypes = [_I] + [_P] * 5 + [_D, _P, _P]
    _LIB.layer_step.restype = None
    _LIB.layer_step.argtypes = [ctypes.c_int, _I] + [_P] * 7
    _LIB.counting_order.restype = ctypes.c_int
    _LIB.counting_order.argtypes = [_I, _P, _I, _P, ctypes.c_int, _P]
    _LIB.clip_block.restype = _I
    _LIB.clip_block.argtypes = [_I] + [_P] * 5 + [_D, _D] + [_P] * 6
    _LIB.ray_walk.restype = _I
    _LIB.ray_walk.argtypes = [_I, _P, _P, _P, _I, _I, _I, _P, _P, _P, _P, _P, _P]
    _LIB.sweep_gaps.restype = _I
    _LIB.sweep_gaps.argtypes = [_I] + [_P] * 9 + [_I] + [_P] * 6 + [_I, _I, _I] + [_P] * 7
    _LIB.libm_trig.restype = None
    _LIB.libm_trig.argtypes = [_I, _P, _P, _P]
    _LIB.beam_frames.restype = None
    _LIB.beam_frames.argtypes = [_I] + [_P] * 12
    _LIB.beam_corners.restype = None
    _LIB.beam_corners.argtypes = [_I] + [_P] * 14 + [_D] + [_P] * 5
    _LIB.front_rows.restype = _I
    _LIB.front_rows.argtypes = [_I, _P, _P] + [_D] * 6 + [_P] * 3 + [_I, _D, _P, _P, _P]
    _LIB.near_groups.restype = _I
    _LIB.near_groups.argtypes = [_I] + [_P] * 5 + [_I] + [_P] * 4 + [_I, _D, _P, _P]
    _LIB.fill_allowed.restype = None
    _LIB.fill_allowed.argtypes = [_I, _P, _I, _P, _I, _P, _P]
    _LIB.visible_rows.restype = _I
    _LIB.visible_rows.argtypes = ([_I] + [_P] * 4 + [_I] + [_P] * 4 + [_I, _P, _D, _D, _I, _I,
                                                                      _P, _P, _D, _D, _D,
                                                                      _I, ctypes.c_int]
                                  + [_P] * 3)
    _LIB.beam_boxes.restype = None
    _LIB.beam_boxes.argtypes = [_I, _P, _D, _D, _D, _P]
    _LIB.pair_sides.restype = None
    _LIB.pair_sides.argtypes = [_I] + [_P] * 6 + [_I, _P]
    _LIB.lower_slots.restype = ctypes.c_int
    _LIB.lower_slots.argtypes = [_I] + [_P] * 5
    _LIB.light_frames.restype = None
    _LIB.light_frames.argtypes = [_I] + [_P] * 10
    _LIB.light_corners.restype = None
    _LIB.light_corners.argtypes = [_I] + [_P] * 12 + [_D, _P]
    _LIB.light_quick.restype = _I
    _LIB.light_quick.argtypes = [_I] + [_P] * 7 + [_D] + [_P] * 3 + [_D, _P, _P]
    _LIB.pass_new.restype = _P
    _LIB.pass_new.argtypes = []
    _LIB.pass_free.restype = None
    _LIB.pass_free.argtypes = [_P]
    _LIB.pass_front.restype = _I
    _LIB.pass_front.argtypes = [_P] * 5 + [_I, _P, _P, _I, _P, _I]
    _LIB.pass_finish.restype = ctypes.c_int
    _LIB.pass_finish.argtypes = [_P] * 6 + [_I, _P, _I, _P, _P]
    _LIB.pair_rows.restype = _I
    _LIB.pair_rows.argtypes = [_I, _P, _P, _I, _P, _I, _P, _P]
    _LIB.sweep_left.restype = _I
    _LIB.sweep_left.argtypes = [_I, _I, _P, _P, _P, _D] + [_P] * 5
    _LIB.sweep_order_gaps.restype = _I
    _LIB.sweep_order_gaps.argtypes = [_I, _I] + [_P] * 8
    _LIB.sides.restype = ctypes.c_int
    _LIB.sides.argtypes = [ctypes.c_int, _I, _P, _P, _P, _P, _I, _P, _P, _P, _P, _D, _D, _I,
                           _P, _P]


def _f(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def _i(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64)


def near_groups(tt, tj0, tj1, xl, xh, up, ex0, ex1, ey0, e_s: int, m: float
                ) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`synth.safety._near_edges`' answers (esel, allowed) from the tested rows'
    source ranges ``tt`` and the edges' boxes."""
    ng, ne = len(tt) - 1, len(up)
    tt = _i(tt)
    per = np.empty((ng, ne), dtype=bool)
    esel = np.empty(ne, dtype=np.int64)
    up = np.ascontiguousarray(up, dtype=bool)
    ns = _LIB.near_groups(*_pointers(ng, tt, _f(tj0), _f(tj1), _f(xl), _f(xh), ne, up,
                                     _f(ex0), _f(ex1), _f(ey0), int(e_s), m, per, esel))
    esel = esel[:ns]
    if ng == 1:
        return esel, None
    allowed = np.empty((int(tt[-1]), ns), dtype=bool)
    _LIB.fill_allowed(*_pointers(ng, tt, ne, per, ns, esel, allowed))
    return esel, allowed


def front_rows(P0, P1, o, t, nrm, x_lo, x_hi, t_edge, e_s: int, tol: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`synth.safety._front_numpy`'s answers (kept rows, their clipped ends in the
    source's frame), from the target rows' world ends ``P0``, ``P1`` and the frame."""
    n = len(P0)
    P0, P1 = _f(P0), _f(P1)
    xl, xh = _f(per_row(x_lo, n)), _f(per_row(x_hi, n))
    te = _i(t_edge)
    T = np.empty(n, dtype=np.int64)
    j0, j1 = np.empty((n, 2)), np.empty((n, 2))
    cnt = _LIB.front_rows(*_pointers(n, P0, P1, float(o[0]), float(o[1]), float(t[0]),
                                     float(t[1]), float(nrm[0]), float(nrm[1]), xl, xh, te,
                                     int(e_s), tol, T, j0, j1))
    return T[:cnt], j0[:cnt], j1[:cnt]


def blockers_boxed(x_lo, x_hi, j0, j1, tol: float, m: float, far: float, wx, wy, band_ptr,
                   order, sx, ya, yb, key=None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`synth.safety._blocker_pairs`' answers, the (row, vertex) pairs in row-major
    order, given its bands (``band_ptr`` into ``order``, the vertices of each band by x, with
    their x values ``sx`` and the band's widened y range ``ya``, ``yb``). ``key`` (per row,
    optional: the target's original edge) keeps the rows that share a band walk to one key
    (the answers are the same for any key; a key keeps the shared walks narrow)."""
    k = len(j0)
    xl, xh, a, b = _f(x_lo), _f(x_hi), _f(j0), _f(j1)
    wx, wy, sx, ya, yb = _f(wx), _f(wy), _f(sx), _f(ya), _f(yb)
    band_ptr, order = _i(band_ptr), _i(order)
    key = None if key is None else _i(key)
    cap = 4 * k + 1024                     # a few blockers a row; retried when there are more
    while True:
        pr = np.empty(cap, dtype=np.int64)
        pc = np.empty(cap, dtype=np.int64)
        n = _LIB.blockers_boxed(*_pointers(k, xl, xh, a, b, key, tol, m, far, wx, wy, len(ya),
                                           band_ptr, order, sx, ya, yb, len(wx), cap, pr, pc))
        if n < 0:
            raise MemoryError("synth._kernels.blockers_boxed: out of memory")
        if n <= cap:
            return pr[:n], pc[:n]
        cap = n


def candidates(x_lo, x_hi, j0, j1, tol: float, r, c, side, W
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`synth.safety._candidates`' answers (target row, c_lo, c_hi) from its
    (row, vertex) pairs in row-major order and their sides (0 right, 1 left, 2 free)."""
    k, n = len(j0), len(r)
    xl = _f(per_row(x_lo, k))
    xh = _f(per_row(x_hi, k))
    a, b, W = _f(j0), _f(j1), _f(W)
    r, c = _i(r), _i(c)
    side = np.ascontiguousarray(side, dtype=np.int8)
    ct = np.empty(k + n, dtype=np.int64)
    clo, chi = np.empty(k + n), np.empty(k + n)
    rl, suf = np.empty(2 * max(n, 1)), np.empty(max(n, 1))
    cnt = _LIB.candidates(*_pointers(k, xl, xh, a, b, tol, n, r, c, side, W, ct, clo, chi, rl,
                                     suf))
    return ct[:cnt], clo[:cnt], chi[:cnt]


def pair_sides(pairs, tedge, vsel, ring, off, src_edge: int) -> np.ndarray:
    """:func:`synth.safety._sides_of` of (row, vertex) pairs as :func:`candidates` takes them
    (int8: 0 right, 1 left, 2 free), given each row's target edge, the vertex ids, the edges'
    rings and the rings' first edges."""
    pr, pc = _i(pairs[0]), _i(pairs[1])
    side = np.empty(len(pr), dtype=np.int8)
    _LIB.pair_sides(*_pointers(len(pr), pr, pc, _i(tedge), _i(vsel), _i(ring), _i(off),
                               int(src_edge), side))
    return side


def sides(mode: int, x_lo, x_hi, j0, j1, A, B, own, allowed, tol: float, band: float,
          nbins: int) -> tuple[np.ndarray, np.ndarray]:
    """The loop of ``synth/_kernels.c``'s ``sides``: mode 0 returns
    :func:`synth.visibility._sides_crossed`'s (blocked, touched); mode 1 returns
    (:func:`synth.visibility._separated` before its convexity mask, unused)."""
    k = len(j0)
    blocked = np.zeros(k, dtype=bool)
    touched = np.zeros(k, dtype=bool)
    if k == 0 or len(A) == 0:
        return blocked, touched
    xl, xh, a, b = _f(x_lo), _f(x_hi), _f(j0), _f(j1)
    A, B, own = _f(A), _f(B), _i(own)
    al = None if allowed is None else np.ascontiguousarray(allowed, dtype=bool)
    rc = _LIB.sides(*_pointers(mode, k, xl, xh, a, b, len(A), A, B, own, al, tol, band, nbins,
                               blocked, touched))
    if rc != 0:
        raise MemoryError("synth._kernels.sides: out of memory")
    return blocked, touched


def visible_rows(x_lo, x_hi, j0, j1, A, B, own, allowed, pair_rows, tol: float,
                 side_band: float, nbins: int, sightlines, M: float, sight_band: float,
                 near: float, sight_bins: int, separate: bool
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`synth.visibility.visible_targets` but its sampled test, in one loop: (seen,
    clear, the rows left for the sampled test), given the rows of its (row, vertex) pairs,
    the sightlines (f, g) to try and :func:`synth.visibility._sightline_clear`'s margin,
    band, near distance and bins."""
    k = len(j0)
    seen, clear = np.zeros(k, dtype=bool), np.zeros(k, dtype=bool)
    rest = np.empty(max(k, 1), dtype=np.int64)
    if k == 0:
        return seen, clear, rest[:0]
    xl, xh, a, b = _f(x_lo), _f(x_hi), _f(j0), _f(j1)
    A, B, own, pr = _f(A), _f(B), _i(own), _i(pair_rows)
    al = None if allowed is None else np.ascontiguousarray(allowed, dtype=bool)
    fs = _f([f for f, _g in sightlines] or [0.0])
    gs = _f([g for _f0, g in sightlines] or [0.0])
    n = _LIB.visible_rows(*_pointers(k, xl, xh, a, b, len(A), A, B, own, al, len(pr), pr, tol,
                                     side_band, nbins, len(sightlines), fs, gs, M, sight_band,
                                     near, int(sight_bins), int(bool(separate)), seen, clear,
                                     rest))
    if n < 0:
        raise MemoryError("synth._kernels.visible_rows: out of memory")
    return seen, clear, rest[:n]


def facing_upper(indptr, indices, ax, ay, bx, by, dx, dy, tl, edge
                 ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`synth.graph._facing_upper`'s kept columns (int32) and counts per row, from a
    CSR matrix's sorted rows (``indptr``, ``indices``)."""
    m = len(indptr) - 1
    indptr, indices = _i(indptr), np.ascontiguousarray(indices, dtype=np.int32)
    v = [_f(x) for x in (ax, ay, bx, by, dx, dy, tl)]
    edge = _i(edge)
    cols = np.empty(int(indptr[-1]), dtype=np.int32)
    counts = np.empty(m, dtype=np.int64)
    n = _LIB.facing_upper(*_pointers(m, indptr, indices, *v, edge, cols, counts))
    return cols[:n], counts


def sightline(px, qx, qy, L, ux, uy, A, B, own, allowed, M: float, band: float, near: float,
              nbins: int) -> np.ndarray:
    """:func:`synth.visibility._sightline_clear`'s answers (sure, per row), from its
    sightlines (feet ``px``, far ends, lengths and directions)."""
    k = len(px)
    sure = np.ones(k, dtype=bool)
    if k == 0 or len(A) == 0:
        return sure
    v = [_f(x) for x in (px, qx, qy, L, ux, uy)]
    A, B, own = _f(A), _f(B), _i(own)
    al = None if allowed is None else np.ascontiguousarray(allowed, dtype=bool)
    rc = _LIB.sightline(*_pointers(k, *v, len(A), A, B, own, al, M, band, near, nbins, sure))
    if rc != 0:
        raise MemoryError("synth._kernels.sightline: out of memory")
    return sure


def relevant_edges(A, B, own, x_lo, x_hi, j0, j1, tol: float, allowed, csr: bool = False):
    """:func:`synth.visibility._relevant_edges`' (k, e) mask of the edges kept per target
    (each row's convexity :func:`synth.visibility._convex`'s at height 0, computed in the
    loop); with ``csr``, each row's kept edges instead (ptr, ids: what ``np.nonzero`` of the
    mask gives, without the mask)."""
    k, ne = len(j0), len(A)
    if k == 0 or ne == 0:
        return ((np.zeros(k + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)) if csr
                else np.zeros((k, ne), dtype=bool))
    A, B, own = _f(A), _f(B), _i(own)
    v = [_f(x) for x in (x_lo, x_hi, j0, j1)]
    al = None if allowed is None else np.ascontiguousarray(allowed, dtype=bool)
    if not csr:
        keep = np.empty((k, ne), dtype=bool)
        if _LIB.relevant_edges(*_pointers(k, ne, A, B, own, *v, tol, al, keep, 0, None,
                                          None)) < 0:
            raise MemoryError("synth._kernels.relevant_edges: out of memory")
        return keep
    ptr = np.empty(k + 1, dtype=np.int64)
    cap = 16 * k + 1024                     # a few edges a row; retried when there are more
    while True:
        ids = np.empty(cap, dtype=np.int64)
        n = _LIB.relevant_edges(*_pointers(k, ne, A, B, own, *v, tol, al, None, cap, ptr,
                                           ids))
        if n < 0:
            raise MemoryError("synth._kernels.relevant_edges: out of memory")
        if n <= cap:
            return ptr, ids[:n]
        cap = n


def lower_slots(indptr, indices) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:class:`synth.graph._LowerSources`' columns of a square CSR pattern: (ptr, src, slot),
    the transpose's indptr and indices (rows increasing in each column) and each entry's
    place in them, by one counting sort (see ``_kernels.c``)."""
    m = len(indptr) - 1
    indptr, indices = _i(indptr), np.ascontiguousarray(indices, dtype=np.int32)
    ptr = np.empty(m + 1, dtype=np.int64)
    src = np.empty(int(indptr[-1]), dtype=np.int64)
    slot = np.empty(int(indptr[-1]), dtype=np.int64)
    rc = _LIB.lower_slots(*_pointers(m, indptr, indices, ptr, src, slot))
    if rc == -1:
        raise ValueError(f"lower_slots: a column outside [0, {m})")
    if rc != 0:
        raise MemoryError("synth._kernels.lower_slots: out of memory")
    return ptr, src, slot


def pair_rows(pairs, rows, n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`synth.visibility._pair_rows` (the pairs of ``rows`` of an n-row table,
    renumbered) in one loop."""
    r, c = _i(pairs[0]), _i(pairs[1])
    rows = _i(rows)
    out_r, out_c = np.empty(len(r), dtype=np.int64), np.empty(len(r), dtype=np.int64)
    k = _LIB.pair_rows(*_pointers(len(r), r, c, len(rows), rows, int(n), out_r, out_c))
    if k < 0:
        raise MemoryError("synth._kernels.pair_rows: out of memory")
    return out_r[:k], out_c[:k]


def _sweep_left(V, o, t, tol: float) -> tuple:
    """The sweep's first step (``_kernels.c``: ``sweep_left``): per point its frame's
    vertices left of it, with numpy's arctan2 of them: (P, nv, angles, vertex ids, counts
    per point, rho)."""
    V, o, t = _f(V), _f(o), _f(t)
    P, nv = len(o), len(V)
    Y, X = np.empty(P * nv), np.empty(P * nv)
    ids = np.empty(P * nv, dtype=np.int64)
    cnt = np.empty(P, dtype=np.int64)
    rho = np.empty(P)
    n = _LIB.sweep_left(*_pointers(P, nv, V, o, t, float(tol), Y, X, ids, cnt, rho))
    return P, nv, np.arctan2(Y[:n], X[:n]), ids, cnt, rho


def sweep_gaps_of(V, o, t, tol: float) -> tuple:
    """:func:`synth.visibility._sweep_rows` with ``order=True`` for all points at once, as
    the gaps :func:`synth.visibility._sweep_block` finds in its knots (``knots[:, 1:] -
    knots[:, :-1] > 1e-13``, row-major), without the knots: (r, c, lo, hi, order, rho), lo
    and hi the knots either side of gap (r, c). The frames and the sort are compiled, the
    angles numpy's arctan2 of the vertices left of each point only (``_kernels.c``:
    ``sweep_left``, ``sweep_order_gaps``). The gaps' knots and rho are the same bits; order
    is a valid argsort of the angles, ties in increasing vertex."""
    P, nv, ang, ids, cnt, rho = _sweep_left(V, o, t, tol)
    order = np.empty((P, nv), dtype=np.int64)
    cap = max(1, P * (nv + 1))            # pages past the gaps found are never touched
    r, c = np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64)
    lo, hi = np.empty(cap), np.empty(cap)
    G = _LIB.sweep_order_gaps(*_pointers(P, nv, ang, ids, cnt, order, r, c, lo, hi))
    if G < 0:
        raise MemoryError("synth._kernels.sweep_order_gaps: out of memory")
    return r[:G], c[:G], lo[:G], hi[:G], order, rho


def beam_boxes(geo, tol: float, min_side_tols: float, min_half_sine: float) -> np.ndarray:
    """:func:`synth.transition._beam_boxes` (as one (L, 4) array: x0, x1, y0, y1) from
    :func:`beam_blockers`' geometry rows."""
    geo = _f(geo)
    box = np.empty((len(geo), 4))
    _LIB.beam_boxes(*_pointers(len(geo), geo, tol, min_side_tols, min_half_sine, box))
    return box


def beam_blockers(box, geo, ij, deg, tables: dict, tol: float, witness) -> np.ndarray:
    """:func:`synth.transition._blockers_pass`' answers on its live rows (bool), given each
    row's box (x0 x1 y0 y1), geometry (the quadrilateral, j0, tj, the frame's origin,
    tangent and normal: 18 numbers), source and target edges and degenerate corners, and
    the map's vertices and edges with their grid (:func:`synth.transition._blocker_tables`).
    ``witness`` (int64, contiguous) is read and updated in place."""
    k = len(box)
    ok = np.ones(k, dtype=bool)
    if k == 0:
        return ok
    box, geo, ij = _f(box), _f(geo), _i(ij)
    deg = np.ascontiguousarray(deg, dtype=bool)
    V, S, E, ebox, g = (_f(tables[n]) for n in ("V", "S", "E", "ebox", "grid"))
    vptr, vids, eptr, eids, big = (_i(tables[n]) for n in ("vptr", "vids", "eptr", "eids",
                                                           "big"))
    gx, gy = tables["shape"]
    assert witness.dtype == np.int64 and witness.flags.c_contiguous
    rc = _LIB.beam_blockers(*_pointers(k, box, geo, ij, deg, len(V), V, len(S), S, E, ebox,
                                       int(gx), int(gy), g, vptr, vids, eptr, eids, len(big),
                                       big, tol, witness, ok))
    if rc != 0:
        raise MemoryError("synth._kernels.beam_blockers: out of memory")
    return ok


def sample_points(pairs, W, j0, j1, x_lo, x_hi, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`synth.visibility._visibility_sampled`'s samples (row, position on the
    source), rows ascending, each row's positions ascending, from its (row, vertex) pairs
    in row-major order."""
    k = len(j0)
    pr, pc = _i(pairs[0]), _i(pairs[1])
    W, a, b, xl, xh = _f(W), _f(j0), _f(j1), _f(x_lo), _f(x_hi)
    cap = 2 * len(pr) + k
    buf = np.empty(max(2 * len(pr), 1))
    st, xs = np.empty(cap, dtype=np.int64), np.empty(cap)
    n = _LIB.sample_points(*_pointers(k, len(pr), pr, pc, W, a, b, xl, xh, tol, buf, st, xs))
    return st[:n], xs[:n]


def sample_clip(st, xs, j0, j1, eptr, eid, A, B):
    """:func:`synth.visibility._visible_from`'s clipped (sample, edge) pairs: each sample's
    range ``ptr`` of pairs and their clipped ends (y, and x minus the sample's x)."""
    S = len(st)
    st, xs, eptr, eid = _i(st), _f(xs), _i(eptr), _i(eid)
    a, b, A, B = _f(j0), _f(j1), _f(A), _f(B)
    cap = max(int((eptr[st + 1] - eptr[st]).sum()), 1)
    ptr = np.empty(S + 1, dtype=np.int64)
    out = [np.empty(cap) for _ in range(4)]
    n = _LIB.sample_clip(*_pointers(S, st, xs, a, b, eptr, eid, A, B, ptr, *out))
    return (ptr, *(o[:n] for o in out))


def sample_gaps(ptr, ta, tb, th_s, th_e, eps: float) -> np.ndarray:
    """:func:`synth.visibility._visible_from`'s answers per sample from its pairs' angles
    (``ptr``: each sample's range of pairs)."""
    S = len(ptr) - 1
    ptr, ta, tb, th_s, th_e = _i(ptr), _f(ta), _f(tb), _f(th_s), _f(th_e)
    widest = int(np.diff(ptr).max()) if S else 0
    work = np.empty(2 * max(widest, 1))
    vis = np.zeros(S, dtype=bool)
    _LIB.sample_gaps(*_pointers(S, ptr, ta, tb, th_s, th_e, eps, work, vis))
    return vis


def layer_step(mode: int, u, v, w, ids, prev, cur: np.ndarray, best: np.ndarray) -> None:
    """One layer of :func:`synth.navigate._layers` on one block of arcs (mode 0: bottleneck,
    1: sum), ``cur`` (float64) and ``best`` (int64) updated in place."""
    assert cur.dtype == np.float64 and cur.flags.c_contiguous
    assert best.dtype == np.int64 and best.flags.c_contiguous
    u, v, ids, w, prev = _i(u), _i(v), _i(ids), _f(w), _f(prev)
    _LIB.layer_step(*_pointers(mode, len(u), u, v, w, ids, prev, cur, best))


def counting_order(key, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.argsort(key, kind="stable")`` and each key's start in it (``at``, nb + 1 long),
    for keys in [0, nb), by a counting sort; the order in int32 when it fits."""
    key = _i(key)
    wide = len(key) >= 2**31
    order = np.empty(len(key), dtype=np.int64 if wide else np.int32)
    at = np.empty(nb + 1, dtype=np.int64)
    rc = _LIB.counting_order(*_pointers(len(key), key, nb, order, int(wide), at))
    if rc == -1:
        raise ValueError(f"counting_order: a key outside [0, {nb})")
    if rc != 0:
        raise MemoryError("synth._kernels.counting_order: out of memory")
    return order, at


def clip_block(u, v, lo, hi, ids, angle: float, top: float):
    """:func:`synth.navigate._Block.clip`'s arrays: (u, v, lo, hi, width, ids) of the arcs
    whose interval cut to [angle, top] is not empty, in order."""
    u, v, ids, lo, hi = _i(u), _i(v), _i(ids), _f(lo), _f(hi)
    n = len(u)
    out = [np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty(n),
           np.empty(n), np.empty(n), np.empty(n, dtype=np.int64)]
    k = _LIB.clip_block(*_pointers(n, u, v, lo, hi, ids, angle, top, *out))
    return tuple(o[:k] for o in out)


def _table(arrays) -> np.ndarray:
    """The addresses of C-contiguous arrays, as a C array of pointers (keep the arrays
    alive while it is used)."""
    return np.array(_pointers(*arrays), dtype=np.uintp)


def _shooter(grid, bound):
    """The ray shooter's grid and boundary arrays, as ray_walk and sweep_gaps read them."""
    gr = [_i(grid.new_off), _i(grid.new_items), _i(grid.clear)]
    bd = [_f(bound.vx), _f(bound.vy), _f(bound.length), _i(bound.end_vertex),
          _i(bound.owner), _f(bound.owner_pos)]
    return gr, bd


def _shooter_params(grid, bound, tol: float, err_tiny, *more) -> np.ndarray:
    """The scalars ray_walk and sweep_gaps read (``par`` in ``_kernels.c``), the largest
    |coordinate| of a vertex as synth.raycast._shoot_chunk takes it among them."""
    vmax = float(max(np.abs(bound.vx).max(), np.abs(bound.vy).max()))
    return np.array([float(grid.lo[0]), float(grid.lo[1]), float(grid.h), tol,
                     float(err_tiny[0]), float(err_tiny[1]), vmax, *more])


def ray_walk(rays, grid, bound, tol: float, err_tiny, res_key, res_isv, res_id,
             res_u) -> np.ndarray:
    """:func:`synth.raycast._shoot_chunk`'s walk for tol > 0 on every ray of ``rays`` (ox,
    oy, dx, dy, excl per ray), the best contacts written to res_*; returns the rays whose
    answer needs the exact side decisions and so the numpy walk (their res_* entries are to
    be reset and redone)."""
    for a, t in ((res_key, np.float64), (res_isv, np.bool_), (res_id, np.int64),
                 (res_u, np.float64)):
        assert a.dtype == t and a.flags.c_contiguous
    ry = [_f(z) for z in rays[:4]] + [_i(rays[4])]
    gr, bd = _shooter(grid, bound)
    par = _shooter_params(grid, bound, tol, err_tiny)
    redo = np.empty(len(res_key), dtype=bool)
    gx, gy = grid.shape
    tabs = [_table(z) for z in (ry, gr, bd)]
    _LIB.ray_walk(*_pointers(len(res_key), *tabs, int(gx), int(gy), len(bound.starts), par,
                             res_key, res_isv, res_id, res_u, redo))
    return redo


#: Whether numpy's float64 cos and sin are the C library's on this machine (None: not probed
#: yet; :func:`libm_trig`).
_LIBM_TRIG = None


def libm_trig() -> bool:
    """Whether numpy's float64 ``cos`` and ``sin`` give the C library's bits here, probed once
    on 82,000 angles (most in [0, pi], as the sweep's are, some beyond, and special values).
    numpy calls the C library's on many machines (x86-64 without AVX-512, for one) and its
    own vector code on others; the compiled loops make angles themselves only where this
    holds, and otherwise are given numpy's."""
    global _LIBM_TRIG
    if _LIBM_TRIG is None:
        if _LIB is None:
            _LIBM_TRIG = False
            return False
        rng = np.random.default_rng(20261218)
        x = np.concatenate([rng.uniform(0.0, np.pi, 1 << 16), rng.uniform(-60.0, 60.0, 1 << 14),
                            [0.0, -0.0, np.pi, np.pi / 2, np.nextafter(np.pi, 0.0), 1e-300,
                             5e-324, 1e-8, 1e5, -np.pi]])
        c, s = np.empty_like(x), np.empty_like(x)
        _LIB.libm_trig(*_pointers(len(x), x, c, s))
        _LIBM_TRIG = bool(np.array_equal(np.cos(x).view(np.uint64), c.view(np.uint64))
                          and np.array_equal(np.sin(x).view(np.uint64), s.view(np.uint64)))
    return _LIBM_TRIG


def sweep_gaps(gaps, order_f, nv: int, points, excl, edges, grid, bound, tol: float,
               err_tiny, ang_round: float):
    """The gap loop of ``synth/_kernels.c``'s ``sweep_gaps`` (see there): ``gaps`` is
    (r, c, mid, lead, wide, ncl, wv, dx, dy) per gap (dx, dy None: made by the loop where it
    needs them, which takes :func:`libm_trig`), ``points`` (P, 4) ox, oy, tx, ty,
    ``edges`` (ax, ay, bx, by, L, next, prev, vx, vy) of the environment. Returns
    (rows, cols, edge per gap, shot per gap, the gaps left to the exact shooter)."""
    r, c, mid, lead, wide, ncl, wv, dx, dy = gaps
    G = len(r)
    gp = [_i(r), _i(c), _f(mid), np.ascontiguousarray(lead, dtype=bool),
          np.ascontiguousarray(wide, dtype=bool), _i(ncl), _i(wv),
          None if dx is None else _f(dx), None if dy is None else _f(dy)]
    order_f, pts, excl = _i(order_f), _f(points), _i(excl)
    ed = [_f(z) for z in edges[:5]] + [_i(edges[5]), _i(edges[6])] + [_f(z) for z in edges[7:]]
    gr, bd = _shooter(grid, bound)
    par = _shooter_params(grid, bound, tol, err_tiny, ang_round)
    rows = np.empty(3 * G + 1, dtype=np.int64)
    cols = np.empty(3 * G + 1, dtype=np.int64)
    ge = np.empty(G, dtype=np.int64)
    shot = np.empty(G, dtype=bool)
    later = np.empty(G + 1, dtype=np.int64)
    n_later = np.zeros(1, dtype=np.int64)
    tabs = [_table(z) for z in (ed, gr, bd)]
    gx, gy = grid.shape
    n = _LIB.sweep_gaps(*_pointers(G, *gp, nv, order_f, pts, excl, *tabs, int(gx), int(gy),
                                   len(bound.starts), par, rows, cols, ge, shot, later, n_later))
    return rows[:n], cols[:n], ge, shot, later[:int(n_later[0])]


def orient_filter(a, b, c, err: float, tiny: float) -> np.ndarray:
    """:func:`synth.geometry.orient`'s float filter on rows of points, shape (n, 2) each:
    int8 signs, 2 where the bound does not certify the sign (see ``_kernels.c``)."""
    a, b, c = _f(a), _f(b), _f(c)
    out = np.empty(len(a), dtype=np.int8)
    _LIB.orient_filter(*_pointers(len(a), a, b, c, float(err), float(tiny), out))
    return out


def beam_frames(i, j, u_lo, u_hi, start, end, length):
    """:func:`synth.transition._beam_test`'s frames: (t, j0, j1, lj, tj), see ``_kernels.c``."""
    i, j, u_lo, u_hi = _i(i), _i(j), _f(u_lo), _f(u_hi)
    start, end, length = _f(start), _f(end), _f(length)
    K = len(i)
    t, j0, j1, tj = (np.empty((K, 2)) for _ in range(4))
    lj = np.empty(K)
    _LIB.beam_frames(*_pointers(K, i, j, u_lo, u_hi, start, end, length, t, j0, j1, lj, tj))
    return t, j0, j1, lj, tj


def beam_corners(x_lo, x_hi, lo, hi, u_lo, u_hi, j0, j1, lj, tj, cp, sp, tl, th, tol: float):
    """:func:`synth.transition._beam_test`'s corner rays: (ok, h_r, h_l, deg_r, deg_l)."""
    ins = [_f(z) for z in (x_lo, x_hi, lo, hi, u_lo, u_hi, j0, j1, lj, tj, cp, sp, tl, th)]
    K = len(ins[0])
    ok, deg_r, deg_l = (np.empty(K, dtype=bool) for _ in range(3))
    h_r, h_l = np.empty((K, 2)), np.empty((K, 2))
    _LIB.beam_corners(*_pointers(K, *ins, tol, ok, h_r, h_l, deg_r, deg_l))
    return ok, h_r, h_l, deg_r, deg_l


def light_certify(sel, se, sx0, sx1, te, tu0, tu1, lo, hi, start, end, length, tol: float,
                  cert: np.ndarray, quick=None) -> None:
    """:func:`synth.safety._certify`'s corner-only beams (``_beam_test`` without blockers
    at clearance 0) on its rows ``sel`` (indices into the other columns), each answer
    written to ``cert[sel]``: the same frames and corner test as ``beam_frames`` and
    ``beam_corners``, and the same trigonometry (numpy's) between them.

    ``quick`` = (c_lo, c_hi, margin), where ``lo = arctan2(1, c_lo) + margin`` and
    ``hi = arctan2(1, c_hi) - margin`` (numpy's arctan2, as ``_certify`` makes them): the
    rows the compiled ``light_quick`` is sure of, from trigonometry without trigonometric
    functions and a bound on its distance from numpy's, are answered there, and only the
    others take numpy's trigonometry (the same answers: tests/test_graph_fused.py)."""
    assert cert.dtype == np.bool_ and cert.flags.c_contiguous
    K = len(sel)
    sel, se, te = _i(sel), _i(se), _i(te)
    sx0, sx1, tu0, tu1, lo, hi = (_f(z) for z in (sx0, sx1, tu0, tu1, lo, hi))
    start, end, length = _f(start), _f(end), _f(length)
    fr, tj = np.empty((K, 9)), np.empty((K, 2))
    _LIB.light_frames(*_pointers(K, sel, se, te, tu0, tu1, start, end, length, fr, tj))
    if quick is not None:
        c_lo, c_hi, margin = quick
        und = np.empty(K, dtype=np.int64)
        n = _LIB.light_quick(*_pointers(K, sel, sx0, sx1, lo, hi, _f(c_lo), _f(c_hi),
                                        float(margin), tu0, tu1, fr, tol, cert, und))
        und = und[:n]
        K, sel, fr, tj = n, sel.take(und), fr.take(und, axis=0), tj.take(und, axis=0)
    psi = np.arctan2(tj[:, 1], tj[:, 0])
    cp, sp = np.cos(psi), np.sin(psi)
    tl, th = np.tan(lo.take(sel)), np.tan(hi.take(sel))
    _LIB.light_corners(*_pointers(K, sel, sx0, sx1, lo, hi, tu0, tu1, fr, cp, sp, tl, th, tol,
                                  cert))


class FusedPass:
    """``_kernels.c``'s one-pass batches (``pass_front``, ``pass_finish``): the driver of
    :func:`synth.graph._one_pass_fused`. ``build`` is the table of the build's arrays and
    ``params`` its scalars (see ``_kernels.c``); :meth:`frame` sets the source edge's,
    :meth:`front` and :meth:`finish` run one batch. The arrays given are kept alive here
    while the pass uses them."""

    def __init__(self, build: list, params: np.ndarray, room: int = 1 << 14):
        self._build = build
        self._bt = _table(build)
        self._bp = _f(params)
        self._ps = _LIB.pass_new()
        if not self._ps:
            raise MemoryError("synth._kernels.pass_new: out of memory")
        self.info = np.zeros(5, dtype=np.int64)
        # The sampled test's pairs and samples (room grows as batches ask for more).
        self._clip, self._angp, self._tmp = (np.empty((4, room)), np.empty((2, room)),
                                             np.empty(room))
        self._th, self._angs = np.empty((4, room)), np.empty((2, room))
        self._frame = self._ft = self._fp = None

    def close(self) -> None:
        if self._ps:
            _LIB.pass_free(self._ps)
            self._ps = None

    def frame(self, arrays: list, params: np.ndarray) -> None:
        self._frame = arrays
        self._ft = _table(arrays)
        self._fp = _f(params)

    def front(self, j: int) -> int:
        """The batch from source j, up to the sampled test's angles (taken here, by numpy,
        whose bits they are); returns the batch's end."""
        while True:
            b = _LIB.pass_front(*_pointers(self._ps, self._bt, self._bp, self._ft, self._fp, j,
                                           self.info, self._clip, self._clip.shape[1],
                                           self._th, self._th.shape[1]))
            if b != -2:
                break
            need, S = int(self.info[0]), int(self.info[1])
            if need > self._clip.shape[1]:
                cap = max(need, 2 * self._clip.shape[1])
                self._clip, self._angp, self._tmp = (np.empty((4, cap)), np.empty((2, cap)),
                                                     np.empty(cap))
            if S > self._th.shape[1]:
                cap = max(S, 2 * self._th.shape[1])
                self._th, self._angs = np.empty((4, cap)), np.empty((2, cap))
        if b < 0:
            raise MemoryError("synth._kernels.pass_front: out of memory")
        NP, S = int(self.info[0]), int(self.info[1])
        if S:
            c, t, tmp = self._clip, self._th, self._tmp[:NP]
            # synth.visibility._visibility_sampled_native's angles, expression for expression
            np.arctan2(np.maximum(c[0, :NP], 0.0, out=tmp), c[1, :NP], out=self._angp[0, :NP])
            np.arctan2(np.maximum(c[2, :NP], 0.0, out=tmp), c[3, :NP], out=self._angp[1, :NP])
            np.arctan2(t[0, :S], t[1, :S], out=self._angs[0, :S])
            np.arctan2(t[2, :S], t[3, :S], out=self._angs[1, :S])
        return b

    def finish(self, out_table: np.ndarray, counts: np.ndarray) -> None:
        """The batch's arcs and candidates appended to the arrays of ``out_table``."""
        rc = _LIB.pass_finish(*_pointers(self._ps, self._bt, self._bp, self._ft, self._fp,
                                         self._angp, self._angp.shape[1], self._angs,
                                         self._angs.shape[1], out_table, counts))
        if rc != 0:
            raise MemoryError("synth._kernels.pass_finish: out of memory")
