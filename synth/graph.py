"""The bounce visibility graph of P' with certified safe-action intervals on its arcs.

Nodes are the segments of P' (:mod:`synth.partitioning`). An arc (i, j) exists when some point
of open segment i sees some point of open segment j through the interior (Def. 5). Each arc
carries the maximal whole-segment safe intervals: the actions θ with which the robot lands on
j from *anywhere* on i (Def. 7). They come from DESIGN §3's linear constraints in cotangent
coordinates, one interval per homotopy class of the beam around holes, and every one is
certified by :func:`synth.transition.beam_is_safe` and rounded inward before it is stored.

This module holds the passes over segment pairs, the worker pool and the assembly into a
``networkx.DiGraph`` (whose arcs' attribute dicts are made on first use of the adjacency:
:class:`BounceGraph`); the geometry of one source piece against its targets is
:mod:`synth.visibility`'s (which targets it sees) and :mod:`synth.safety`'s (blockers,
candidate intervals, certification). Visibility is
symmetric, so each unordered pair is tested once; the graph returned is frozen
(``nx.freeze``): queries read it and never change it (``G.graph`` stays a plain dict).

Attribute names are module constants (units: radians and model length units):

- node: ``start``, ``end`` (2-tuples), ``length``, ``edge`` (original edge), ``ring``
- arc: ``side`` ("left" / "right" / "parallel", Def. 8, by where j's line meets s's line:
  before s's midpoint is left), ``psi`` (direction of j relative to s, in (−π, π]),
  ``intervals`` (tuple of (lo, hi), widest first; empty when no safe action), ``interval``
  (the widest or None), ``width`` (its width or 0.0).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import logging
import multiprocessing as mp
import os
import time
from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy import sparse

from synth import _native
from synth._arrays import runs
from synth.clearance import inset
from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.graph_size import SAMPLE_MIN_SEGMENTS, check_size, estimate_arcs
from synth.partitioning import Partition, partition
from synth.safety import _arcs_from, _certify, _pareto, _piece_ends
from synth.visibility import candidate_pairs, facing

__all__ = [
    "BounceGraph",
    "bounce_graph",
    "check_fill",
    "safe_graph",
    "GraphStats",
    "graph_stats",
    "SIDE",
    "PSI",
    "INTERVALS",
    "INTERVAL",
    "WIDTH",
]

log = logging.getLogger(__name__)

SIDE, PSI, INTERVALS, INTERVAL, WIDTH = "side", "psi", "intervals", "interval", "width"


#: The build's inputs inside a worker process, set once by the pool's initializer (the
#: parent never touches it, so concurrent builds in one process cannot interfere).
_WORKER_CTX = None
#: Graphs with fewer segments are built in one process: the one-worker sweep does both
#: directions of a pair in one call, so two workers pay only on large graphs (on the
#: 2-core machines we target: 0.75-0.96x of one worker at 2,913 segments, star n = 320, in
#: three alternating pairs, 0.90-0.91x in benchmarks/bench_graph.py's runs; 0.88-1.52x, five
#: pairs of six above 1, at 4,003, the coarse warehouse import). With the compiled loops the
#: pass itself runs in one process whatever the workers (:func:`_one_pass_fused`); the
#: workers split the visibility sweep and the certification.
PARALLEL_MIN_SEGMENTS = 3500
#: Candidate intervals are certified in the worker processes (contiguous runs of rows, each
#: decided on its own) when there are at least this many; fewer do not pay for the fork.
PARALLEL_MIN_CANDIDATES = 200_000
#: Default bound on the arcs of one build: ~8 GiB at the ~200 B per arc a build takes at its
#: peak with the arcs' dicts pending (the default-import warehouse, 17.3M arcs: 3.3 GB peak
#: resident), leaving room on a 24 GiB machine for the queries.
DEFAULT_MAX_ARCS = 40_000_000
#: The arcs' networkx attribute dicts (made on first use, :class:`BounceGraph`) take about
#: this many bytes an arc beyond the build's arrays; a graph with more than
#: ``FILL_MAX_ARCS`` arcs refuses to make them (~8 GiB) rather than swap: the queries that
#: read the arc table answer on it, the others say so in one line. None: no limit.
FILL_BYTES_PER_ARC = 700
FILL_MAX_ARCS: int | None = 12_000_000


def _live(env, u0, u1, src=None):
    """Per target row, whether both segments can carry an interval at the environment's
    clearance D (None when D is 0: all can). A source or target with ``u0 + D >= u1 - D``
    cannot: certification starts every beam D inside its source segment and lands it D
    inside its target (:func:`synth.safety._certify`, :func:`synth.transition.beam_is_safe`,
    with :func:`synth.clearance.inset`, as here), so its candidates could never be certified.
    ``src``: the source's (u0, u1), scalars or per row."""
    D = env.clearance
    if D <= 0:
        return None
    a, b = inset(u0, u1, D)
    ok = a < b
    if src is not None:
        a, b = inset(src[0], src[1], D)
        ok &= a < b
    return ok


def _pass1(ctx, i: int):
    _part, env, e, u0, u1, _up = ctx
    rest = _rest(ctx, i)
    clr: list = []
    T, cand = _arcs_from(env, int(e[i]), float(u0[i]), float(u1[i]), e[rest], u0[rest],
                         u1[rest], clear_out=clr,
                         live=_live(env, u0[rest], u1[rest], (u0[i], u1[i])))
    return i, rest[T], cand, (clr[0] if clr else np.zeros(len(T), dtype=bool))


def _facing_upper(part: Partition, cand, tol: float, chunk: int = 1 << 20):
    """The candidate pairs i < j that pass :func:`synth.visibility.facing`, as a CSR matrix
    (sorted rows).

    That test over all pairs at once (the same arithmetic, element by element, on the
    segments' coordinates), so pass 1 reads each source's targets from a row instead of
    testing them per source. The upper triangle is cut from ``cand``'s rows directly (a
    scipy ``triu`` went through a COO copy of all 2x the pairs: 2.1 s of 5.5 on the
    default-import warehouse).
    """
    m = part.n_segments
    if not cand.has_sorted_indices:
        cand = cand.copy()
        cand.sort_indices()
    a, b, edge = part.seg_start, part.seg_end, part.seg_edge
    ax, ay = a[:, 0].copy(), a[:, 1].copy()
    bx, by = b[:, 0].copy(), b[:, 1].copy()
    d = b - a
    dx, dy = d[:, 0].copy(), d[:, 1].copy()
    tl = tol * np.hypot(d[:, 0], d[:, 1])             # tol * |d| per segment, as facing's
    indptr = cand.indptr.astype(np.int64)
    if _native.AVAILABLE and m < 2**31:
        cols, counts = _native.facing_upper(indptr, cand.indices, ax, ay, bx, by, dx, dy, tl,
                                            edge)
        new_ptr = np.concatenate([[0], np.cumsum(counts)])
        return sparse.csr_matrix((np.ones(len(cols), dtype=bool), cols, new_ptr),
                                 shape=(m, m))

    def left(px, py, vx, vy, qx, qy):  # as in facing: q left of p + t v, scaled by |v|
        return vx * (qy - py) - vy * (qx - px)

    keep_cols, counts = [], np.zeros(m, dtype=np.int64)
    r0 = 0
    while r0 < m:
        # A run of rows holding about ``chunk`` pairs (at least one row).
        r1 = max(r0 + 1, int(np.searchsorted(indptr, indptr[r0] + chunk, side="right")) - 1)
        r1 = min(r1, m)
        n = np.diff(indptr[r0 : r1 + 1])
        r = np.repeat(np.arange(r0, r1), n)
        c = cand.indices[indptr[r0] : indptr[r1]].astype(np.int64)
        up = c > r
        r, c = r[up], c[up]
        arx, ary, drx, dry = ax[r], ay[r], dx[r], dy[r]
        acx, acy, dcx, dcy = ax[c], ay[c], dx[c], dy[c]
        ok = np.maximum(left(arx, ary, drx, dry, acx, acy),
                        left(arx, ary, drx, dry, bx[c], by[c])) > tl[r]
        ok &= np.maximum(left(acx, acy, dcx, dcy, arx, ary),
                         left(acx, acy, dcx, dcy, bx[r], by[r])) > tl[c]
        ok &= edge[c] != edge[r]
        keep_cols.append(c[ok])
        counts[r0:r1] = np.bincount(r[ok] - r0, minlength=r1 - r0)
        r0 = r1
    cols = np.concatenate(keep_cols) if keep_cols else np.zeros(0, dtype=np.int64)
    new_ptr = np.concatenate([[0], np.cumsum(counts)])
    return sparse.csr_matrix((np.ones(len(cols), dtype=bool), cols, new_ptr), shape=(m, m))


def _rest(ctx, i: int) -> np.ndarray:
    """Pass 1's targets of source i: its higher-numbered candidates that face it."""
    part, env, e, _u0, _u1, up = ctx
    if up is None:
        return facing(part, i, np.arange(i + 1, len(e)), env.tolerance)
    return up.indices[up.indptr[i] : up.indptr[i + 1]].astype(np.int64)


#: On one worker, consecutive sources on one original edge go through one
#: :func:`synth.safety._arcs_from` call (they share its frame and never see each other) while
#: their targets number at most this many (memory only).
BATCH_ROWS = 4096
#: Whether the pass runs as the compiled batches (:func:`_one_pass_fused`: one process,
#: whatever the workers) where the library is built.
FUSED = True


def _per_source(T, ct, clo, chi, clear, lens):
    """Split one batched :func:`synth.safety._arcs_from` answer by source: per source (rows
    ``lens[q]`` long, in order), its visible rows, its candidates (indices into those rows)
    and its clear mask, as one call per source returns them."""
    off = np.concatenate([[0], np.cumsum(lens)])
    tb = np.searchsorted(T, off).tolist()
    # The candidates come source by source, each source's rows within its range of T (in
    # no order inside it), so "ct >= tb[q]" is false and then true along ct: bisection
    # finds each source's run, where a mask a source cost a pass over all of them.
    cb = np.searchsorted(ct, tb).tolist()
    for q in range(len(lens)):
        a, z, c0, c1 = tb[q], tb[q + 1], cb[q], cb[q + 1]
        yield T[a:z] - off[q], (ct[c0:c1] - a, clo[c0:c1], chi[c0:c1]), clear[a:z]


def _one_pass(ctx, m: int, progress=None, batch_rows: int = BATCH_ROWS):
    """Both passes in one sweep over the sources, in one process.

    Taken in increasing order, source j already knows every lower i that sees it (pass 1 of
    i ran before), so j's reverse arcs (pass 2) and its own pass-1 targets go through one
    :func:`synth.safety._arcs_from` call: half the per-source calls, each target decided on
    its own row, so the answers are those of the two passes, in their order.
    Consecutive sources on one original edge share that call too (a segment never sees
    another of its own edge, so none of them is a lower source of another): on small graphs
    the per-call overhead, not the arithmetic, is most of the cost. Each call's answer stays
    one entry a pass (its sources as ``(ids, arcs of each)``, :func:`_arc_arrays`), not split
    into one slice per source.
    """
    _part, env, e, u0, u1, up = ctx
    lower = _LowerSources(up, m)
    P0, P1 = _piece_ends(env, e, u0, u1)            # every segment's ends, once
    res1, res2 = [], []
    step = max(1, m // 50)
    t0 = time.perf_counter()
    zi = np.zeros(0, dtype=np.int64)
    done = 0
    j = 0
    while j < m:
        # The batch: sources j .. b-1, all on e[j], within the row budget (at least one).
        Ps, Pcs, rests, rows_n = [], [], [], 0
        b = j
        while b < m and e[b] == e[j]:
            P, Pc = lower.of(b)
            rest = _rest(ctx, b) if b < m - 1 else zi
            if b > j and rows_n + len(P) + len(rest) > batch_rows:
                break
            Ps.append(P)
            Pcs.append(Pc)
            rests.append(rest)
            rows_n += len(P) + len(rest)
            b += 1
        srcs = list(range(j, b))
        rows = np.concatenate([x for P, rest in zip(Ps, rests, strict=True) for x in (P, rest)])
        # Per source its known rows (P), then its rest: runs of True and False.
        runs = np.array([(len(P), len(rest)) for P, rest in zip(Ps, rests, strict=True)])
        known = np.repeat(np.tile([True, False], len(Ps)), runs.ravel())
        kc = np.zeros(rows_n, dtype=bool)
        kc[known] = np.concatenate(Pcs)
        lens = runs.sum(axis=1)
        sid = np.repeat(np.arange(len(srcs)), lens)
        clr: list = []
        x0, x1 = np.repeat(u0[srcs], lens), np.repeat(u1[srcs], lens)
        # The targets' pieces only where the clearance asks (their ends are given).
        live = _live(env, u0[rows], u1[rows], (x0, x1)) if env.clearance > 0 else None
        T, (ct, clo, chi) = _arcs_from(env, int(e[j]), x0, x1, e[rows], None, None,
                                       known=known, known_clear=kc, clear_out=clr,
                                       src=sid if len(srcs) > 1 else None, live=live,
                                       ends=(P0.take(rows, axis=0), P1.take(rows, axis=0)))
        clear = clr[0] if clr else np.zeros(len(T), dtype=bool)
        # The batch's answers as two entries (its pass-2 arcs, its pass-1 arcs), each with
        # its sources and their arcs' counts: in source order, as the per-source entries
        # they replace, so _build's arrays are the same (a source's entries were one run).
        kT = known[T]
        sT = sid[T]
        r2 = np.cumsum(kT) - 1                      # each visible row's place in its part
        r1 = np.arange(len(T)) - r2 - 1
        i2, i1 = np.flatnonzero(kT), np.flatnonzero(~kT)
        kc_ct = kT[ct]
        c2, c1 = np.flatnonzero(kc_ct), np.flatnonzero(~kc_ct)
        ids = np.arange(j, b)
        if len(i2):
            res2.append(((ids, np.bincount(sT[i2], minlength=len(ids))), rows[T[i2]],
                         (r2[ct[c2]], clo[c2], chi[c2]), kc[T[i2]]))
        if len(i1):
            T1, clear1 = rows[T[i1]], clear[i1]
            res1.append(((ids, np.bincount(sT[i1], minlength=len(ids))), T1,
                         (r1[ct[c1]], clo[c1], chi[c1]), clear1))
            # Each arc's place in its source's row of ``up`` (its rest): rows are laid out
            # per source as its known rows, then its rest.
            rest0 = np.concatenate([[0], np.cumsum(lens)[:-1]]) + runs[:, 0]
            lower.add(j + sT[i1], T[i1] - rest0[sT[i1]], T1, clear1)
        prev, done = done, done + len(srcs)
        if progress is not None and (done // step > prev // step or done == m):
            progress("arcs", done, m, done / max(time.perf_counter() - t0, 1e-9))
        j = b
    return res1, res2


def _one_pass_fused(ctx, m: int, progress=None, batch_rows: int = BATCH_ROWS, *,
                    room: int | None = None) -> tuple:
    """:func:`_one_pass` and :func:`_arc_arrays` by the compiled batches (``_kernels.c``'s
    ``pass_front`` and ``pass_finish``): the same batches, each through the steps of
    :func:`synth.safety._arcs_from` on the same rows (numpy takes the sampled test's
    angles, as there), its arcs and candidates appended to the passes' flat arrays and its
    pass-1 arcs recorded for their targets in :class:`_LowerSources`' slots. The same
    arrays as ``_arc_arrays(res1 + res2)`` but the arcs' clear flags (only the candidates'
    are read), bit for bit (tests/test_graph_fused.py); the Python steps between the loops
    were a third of the warehouse's one-worker pass. Needs the compiled library and the
    facing pairs ``up``. ``room``: the first room for candidates and sampled pairs (tests:
    a small one makes every buffer grow)."""
    from synth import safety
    from synth import visibility as vis

    _part, env, e, u0, u1, up = ctx
    tol = env.tolerance
    lower = _LowerSources(up, m)
    P0, P1 = _piece_ends(env, e, u0, u1)
    f, i = _native._f, _native._i
    sights = vis._SIGHTLINES if vis._SIGHTLINE_FIRST else ()
    M = vis._SIGHT_MARGIN * tol
    build = [i(e), f(u0), f(u1), f(P0), f(P1), i(up.indptr),
             np.ascontiguousarray(up.indices, dtype=np.int32), i(lower._ptr), i(lower._src),
             i(lower._slot), lower._seen, lower._clear, i(env.edge_ring), i(env.ring_offsets),
             f([a for a, _b in sights] or [0.0]), f([b for _a, b in sights] or [0.0])]
    params = [m, tol, safety._BOX_MARGIN * tol, safety._WEDGE_MIN * tol, env.clearance,
              vis._SIDE_BAND, vis._SIDE_BINS, len(sights), M, vis._SIGHT_BAND,
              4 * M / np.sin(vis._SIGHT_BAND), vis._SIGHT_BINS, float(vis._SEPARATION_FIRST),
              batch_rows, vis._ANG_EPS]
    fp = _native.FusedPass(build, np.array(params, dtype=np.float64),
                           *(() if room is None else (room,)))
    # Per pass its arcs (sources, targets) and candidates (arc, source, target, corner
    # flag, c_lo, c_hi). A pass has at most nnz(up) arcs (pass 2's are pass 1's reversed):
    # pass 2's go to the second half of pass 1's arrays and are moved down to follow pass
    # 1's at the end (pages never written cost nothing; a separate pass-2 array and its
    # copy cost 108 MB more at the build's peak on the warehouse). The candidates, whose
    # count is known only at the end, share arrays the same way, pass 2's at an offset
    # (both grow, together, when either outgrows its room): the move down then writes pages
    # pass 2 had written (141 MB less at the warehouse's peak than two arrays and a copy).
    cap_a = up.nnz + 1
    cap_c = (up.nnz // 2 + 1024,) * 2 if room is None else (room, room)
    kinds = (np.int64, np.int64, np.int64, np.int64, np.int64, np.bool_, np.float64, np.float64)
    whole = [np.empty(2 * cap_a, dtype=t) for t in kinds[:2]]
    arcs = [whole, [a[cap_a:] for a in whole]]

    def shared(caps, old=None, used=(0, 0)):
        """Candidate arrays with room caps[0] for pass 1 and caps[1] for pass 2 after it,
        the ``used`` rows of ``old`` (such a pair) copied in; returns the pair of views."""
        buf = [np.empty(caps[0] + caps[1], dtype=t) for t in kinds[2:]]
        if old is not None:
            for b, o1, o2 in zip(buf, *old, strict=True):
                b[: used[0]] = o1[: used[0]]
                b[caps[0] : caps[0] + used[1]] = o2[: used[1]]
        return [[b[: caps[0]] for b in buf], [b[caps[0] :] for b in buf]]

    cands = shared(cap_c)
    table = _native._table(arcs[0] + cands[0] + arcs[1] + cands[1])
    counts = np.zeros(4, dtype=np.int64)
    step = max(1, m // 50)
    t0 = time.perf_counter()
    cur = -1
    j = 0
    try:
        while j < m:
            if e[j] != cur:
                cur = int(e[j])
                o, t, nrm, vsel, W, bands, (A, B, up_e, ex0, ex1, ey0) = safety._edge_frame(
                    env, cur)
                if bands is None:
                    ptr, order, ya, yb = np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), \
                        np.zeros(0), np.zeros(0)
                else:
                    order, ptr, ya, yb = bands
                wx, wy = f(W[:, 0]), f(W[:, 1])
                fp.frame([f(W), wx, wy, i(vsel), i(ptr), i(order), f(wx[order]), f(ya), f(yb),
                          f(A), f(B), np.ascontiguousarray(up_e, dtype=bool), f(ex0), f(ex1),
                          f(ey0)],
                         np.array([cur, o[0], o[1], t[0], t[1], nrm[0], nrm[1], len(W),
                                   len(ya), len(A)], dtype=np.float64))
            b = fp.front(j)
            nT, npairs = int(fp.info[3]), int(fp.info[4])
            used = (int(counts[1]), int(counts[3]))
            caps = tuple(max(u + nT + npairs, 2 * len(c[0])) if u + nT + npairs > len(c[0])
                         else len(c[0]) for u, c in zip(used, cands, strict=True))
            if caps != (len(cands[0][0]), len(cands[1][0])):
                cands = shared(caps, cands, used)
                table = _native._table(arcs[0] + cands[0] + arcs[1] + cands[1])
            fp.finish(table, counts)
            if progress is not None and (b // step > j // step or b == m):
                progress("arcs", b, m, b / max(time.perf_counter() - t0, 1e-9))
            j = b
    finally:
        fp.close()
    n1, c1, n2, c2 = (int(c) for c in counts)
    ai, aj = whole
    for a in whole:                         # pass 2's arcs after pass 1's (they overlap)
        ctypes.memmove(a[n1:].ctypes.data, a[cap_a:].ctypes.data, n2 * a.itemsize)
    del arcs, whole
    cap1 = len(cands[0][0])
    buf = [a.base if a.base is not None else a for a in cands[0]]
    del cands
    for a in buf:                           # pass 2's candidates after pass 1's
        ctypes.memmove(a[c1:].ctypes.data, a[cap1:].ctypes.data, c2 * a.itemsize)
    arc_of, ci, cj, corners, clo, chi = (a[: c1 + c2] for a in buf)
    del buf
    arc_of[c1:] += n1                       # pass 2's arcs follow pass 1's
    ai, aj = ai[: n1 + n2], aj[: n1 + n2]
    return ai, aj, arc_of, ci, cj, clo, chi, corners


class _LowerSources:
    """For :func:`_one_pass`: per target j, the lower sources i < j whose pass 1 saw j (in
    increasing i) and whether each saw it entirely, filled as pass 1 goes.

    With the facing pairs ``up`` (CSR), every (i, j) pass 1 can see has a fixed slot in j's
    column of ``up``'s transpose (a CSR to CSC counting sort: increasing i in each column),
    so a source's answers are written into their slots at once and a target reads its
    column; appending each (i, j) to a Python list per target cost 0.9 s of the
    warehouse's 37 s one-worker pass. Without ``up`` (the pre-sweep path) the lists remain.
    """

    def __init__(self, up, m: int):
        self._up = up
        if up is None:
            self._lists: list[list[int]] = [[] for _ in range(m)]
            self._list_clear: list[list[bool]] = [[] for _ in range(m)]
            return
        nnz = up.nnz
        if _native.AVAILABLE and m < 2**31:
            # One counting sort gives the columns and each entry's slot.
            self._ptr, self._src, self._slot = _native.lower_slots(up.indptr, up.indices)
        else:
            idx_t = np.int32 if nnz < np.iinfo(np.int32).max else np.int64
            col = sparse.csr_matrix((np.arange(nnz, dtype=idx_t), up.indices.astype(idx_t),
                                     up.indptr.astype(idx_t)), shape=(m, m)).tocsc()
            self._ptr = col.indptr.astype(np.int64)
            self._src = col.indices.astype(np.int64)
            self._slot = np.empty(nnz, dtype=np.int64)     # CSR entry -> its column slot
            self._slot[col.data] = np.arange(nnz)
        self._row0 = up.indptr.astype(np.int64)
        self._seen = np.zeros(nnz, dtype=bool)
        self._clear = np.zeros(nnz, dtype=bool)

    def add(self, src: np.ndarray, at: np.ndarray, targets: np.ndarray,
            clear: np.ndarray) -> None:
        """Sources see targets: row k says source ``src[k]`` sees ``targets[k]`` (its row
        of ``up`` at place ``at[k]``) and whether entirely; rows in increasing source."""
        if self._up is None:
            for s, i, c in zip(src.tolist(), targets.tolist(), clear.tolist(), strict=True):
                self._lists[i].append(s)
                self._list_clear[i].append(c)
            return
        k = self._slot[self._row0[src] + at]
        self._seen[k] = True
        self._clear[k] = clear

    def of(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Target j's lower sources seen so far (increasing) and their clear flags."""
        if self._up is None:
            return (np.array(self._lists[j], dtype=np.int64),
                    np.array(self._list_clear[j], dtype=bool))
        a, b = self._ptr[j], self._ptr[j + 1]
        s = self._seen[a:b]
        return self._src[a:b][s], self._clear[a:b][s]


def _pass2(ctx, task):
    j, P, clear = task
    _, env, e, u0, u1, _up = ctx
    T, cand = _arcs_from(env, int(e[j]), float(u0[j]), float(u1[j]), e[P], u0[P], u1[P],
                         assume_visible=True, known_clear=clear,
                         live=_live(env, u0[P], u1[P], (u0[j], u1[j])))
    return j, P[T], cand, clear[T]


def _workers(workers: int | None, m: int) -> int:
    if workers is None and os.environ.get("SYNTH_WORKERS"):
        workers = int(os.environ["SYNTH_WORKERS"])  # e.g. SYNTH_WORKERS=1: never fork
    if mp.current_process().daemon:
        return 1  # a daemonic process (multiprocessing, Dask, joblib workers) may not fork
    if workers is not None:
        return max(1, int(workers))
    if m < PARALLEL_MIN_SEGMENTS or "fork" not in mp.get_all_start_methods():
        return 1
    return max(1, min(_cpus(), 8))


def _cpus() -> int:
    """CPUs this process may run on (affinity, cgroup-pinned containers), not the machine's."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _set_worker_ctx(ctx) -> None:
    global _WORKER_CTX
    _WORKER_CTX = ctx


def _in_worker(job):
    fn, source = job
    return fn(_WORKER_CTX, source)


class _Sources:
    """Runs ``fn(ctx, source)`` over sources, in forked worker processes when asked.

    One pool serves both passes (a fork costs ~20 ms). The workers receive ``ctx`` through
    the pool initializer, inherited by the fork rather than pickled, so only source ids and
    small result arrays cross process boundaries.
    """

    def __init__(self, n_workers: int, ctx):
        self.n = n_workers
        self.ctx = ctx
        self.pool = None

    def __enter__(self):
        if self.n > 1:
            self.pool = mp.get_context("fork").Pool(self.n, initializer=_set_worker_ctx,
                                                    initargs=(self.ctx,))
        return self

    def __exit__(self, *exc):
        if self.pool is not None:
            self.pool.terminate()
        return False

    def __call__(self, fn, sources, stage: str = "", progress=None) -> list:
        sources = list(sources)
        total = len(sources)
        step = max(1, total // 50)
        t0 = time.perf_counter()

        def tick(done):
            if progress is not None and (done % step == 0 or done == total):
                progress(stage, done, total, done / max(time.perf_counter() - t0, 1e-9))

        out = []
        if self.pool is None or total < 2 * self.n:
            for k, src in enumerate(sources, 1):
                out.append(fn(self.ctx, src))
                tick(k)
            return out
        it = self.pool.imap(_in_worker, [(fn, s) for s in sources],
                            chunksize=max(1, min(64, total // (8 * self.n))))
        for k, res in enumerate(it, 1):
            out.append(res)
            tick(k)
        return out


def bounce_graph(env: Environment | Partition, *, timings: dict | None = None,
                 workers: int | None = None, max_arcs: int | None = DEFAULT_MAX_ARCS,
                 progress=None, clearance: float | None = None,
                 needs_fill: bool = False) -> nx.DiGraph:
    """Build the bounce visibility graph with safe-action intervals (paper §§4-5).

    Parameters
    ----------
    env : Environment or Partition
        An environment (partitioned here) or an existing partition.
    timings : dict, optional
        Filled with seconds per stage: ``partition``, ``arcs``, ``certify``, ``graph``.
    workers : int, optional
        Processes for the per-source passes. Default: the environment variable
        ``SYNTH_WORKERS`` if set, else one per core (at most 8) for graphs of at least
        ``PARALLEL_MIN_SEGMENTS`` segments where the platform can fork, else 1. The result
        does not depend on it.
    max_arcs : int or None
        Refuse (``InvalidQueryError``, before the expensive passes) when the arcs exceed
        this: first when a sampled lower bound on them does
        (:func:`synth.graph_size.check_size`: 0.1 s on a 15,000-segment map clearly within
        the limit, 0.3 s when it is close), then
        when the sweep's candidate pairs (an upper bound) do; None: no limit. The default
        is sized for 24 GiB of memory.
    progress : callable, optional
        Called as ``progress(stage, done, total, rate)`` (rate in sources per second) about
        50 times per pass: stage ``"visibility"`` (the candidate sweep, in blocks of
        boundary points), ``"arcs"`` (on one worker both directions of every pair
        are done in that one sweep), then ``"reverse arcs"`` on several, and ``"certify"``
        when several workers certify the candidates (``PARALLEL_MIN_CANDIDATES``): for a
        progress bar.
    clearance : float, optional
        Build for ``env.with_clearance(clearance)`` (model units): every arc's interval then
        lands at least that far inside its target from anywhere that far inside its source,
        passing every wall by it (:mod:`synth.clearance`). Default: the environment's own
        (0 unless set), which gives exactly the clearance-free graph.
    needs_fill : bool
        The caller will read the arcs through networkx (their dicts are made on first use):
        refuse before building when the sampled lower bound on the arcs is over
        ``FILL_MAX_ARCS`` (:func:`check_fill`), rather than build for minutes and refuse
        at the first read.

    Returns
    -------
    networkx.DiGraph
        Frozen (:func:`networkx.freeze`): adding or removing nodes or arcs raises.
        ``G.graph["partition"]``, ``G.graph["environment"]``; attributes as in the module doc.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> sorted(G.successors(0))
    [1, 2, 3]
    >>> G[0][1]["side"], [round(x, 4) for x in G[0][1]["interval"]]
    ('right', [0.0, 0.7854])
    """
    if clearance is not None:
        base = env.env if isinstance(env, Partition) else env
        if float(clearance) != base.clearance:
            env = base.with_clearance(clearance)
    return _bounce_graph(env, timings=timings, workers=workers, sweep=True, max_arcs=max_arcs,
                         progress=progress, needs_fill=needs_fill)


try:  # numpy's switch for its huge-page madvise (private; returns the previous setting)
    from numpy._core.multiarray import _set_madvise_hugepage as _SET_HUGEPAGE
except ImportError:  # numpy < 2
    try:
        from numpy.core.multiarray import _set_madvise_hugepage as _SET_HUGEPAGE
    except ImportError:
        _SET_HUGEPAGE = None


@contextlib.contextmanager
def small_pages():
    """Within this block numpy does not ask the kernel for transparent huge pages.

    numpy madvises its arrays of 4 MB and more for huge pages (Linux). On the virtual
    machines we build on, memory a process has freed goes back to the host, and huge pages
    are then slow to fault in again: a fresh 400 MB array 2 s after 2 GB were freed takes
    0.6-1.0 s with them and 0.13 s without (``benchmarks/bench_graph.py`` prints it). A
    graph build frees and allocates like that throughout. The previous setting is restored
    on exit; forked workers inherit it. A no-op where numpy has no such switch.
    """
    if _SET_HUGEPAGE is None:
        yield
        return
    was = _SET_HUGEPAGE(False)
    try:
        yield
    finally:
        _SET_HUGEPAGE(was)


@contextlib.contextmanager
def _no_collector():
    """Within this block Python's cyclic garbage collector does not run (its state is
    restored on exit).

    A build makes no reference cycles: its arrays go as their last reference does. But
    the passes keep tens of thousands of answers (tuples of arrays) alive, and every few
    hundred allocations of containers the collector walked them all: 0.35 s of the
    warehouse's one-worker build (py-spy), for nothing to collect.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def check_fill(part: Partition, est=None) -> None:
    """Refuse (one line) a graph too big for its arcs' networkx dicts, before building it.

    ``est`` is an :class:`synth.graph_size.ArcEstimate` already made, else one is made
    (partitions under ``SAMPLE_MIN_SEGMENTS`` segments are never refused: too small).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> check_fill(partition(load_environment("office"))) is None
    True
    """
    if FILL_MAX_ARCS is None or part.n_segments < SAMPLE_MIN_SEGMENTS:
        return
    est = est if est is not None else estimate_arcs(part)
    if est.lower > FILL_MAX_ARCS:
        raise InvalidQueryError(
            f"this query reads the bounce graph's arcs through networkx, and the graph would "
            f"have {est}: over {FILL_MAX_ARCS:,} arcs their attribute dicts would take about "
            f"{est.lower * FILL_BYTES_PER_ARC / 2**30:.0f} GiB or more; use an objective that "
            f"reads the arc table (fewest, widest, total-width, constant) or simplify the map")


def _batch(ctx, srcs, rows_per, clear_per, assume_visible: bool):
    """:func:`_pass1` (``assume_visible`` False) or :func:`_pass2` (True) for consecutive
    sources on one original edge in one :func:`synth.safety._arcs_from` call, as
    :func:`_one_pass` batches them; answers per source, bit for bit those of one call each."""
    _part, env, e, u0, u1, _up = ctx
    srcs = np.asarray(srcs, dtype=np.int64)
    lens = np.array([len(r) for r in rows_per], dtype=np.int64)
    rows = np.concatenate(rows_per)
    sid = np.repeat(np.arange(len(srcs)), lens)
    clr: list = []
    x0, x1 = u0[srcs][sid], u1[srcs][sid]
    T, (ct, clo, chi) = _arcs_from(
        env, int(e[srcs[0]]), x0, x1, e[rows], u0[rows], u1[rows],
        assume_visible=assume_visible,
        known_clear=np.concatenate(clear_per) if clear_per is not None else None,
        clear_out=None if assume_visible else clr, src=sid if len(srcs) > 1 else None,
        live=_live(env, u0[rows], u1[rows], (x0, x1)))
    clear = clr[0] if clr else np.zeros(len(T), dtype=bool)
    known = clear_per if assume_visible else [None] * len(rows_per)
    return [(s, r[Tq], cand, kn[Tq] if assume_visible else clq)
            for s, r, kn, (Tq, cand, clq) in zip(srcs.tolist(), rows_per, known,
                                                     _per_source(T, ct, clo, chi, clear, lens),
                                                     strict=True)]


#: Candidates are certified in runs of this many rows (each row is decided on its own, so the
#: split changes no bit): the columns and the test's temporaries of one run at a time, not of
#: all 8.4M candidates of the warehouse at once (fresh memory is slow to fault in on the VMs
#: we measure on once a process has grown: ``benchmarks/bench_graph.py`` prints it).
CERTIFY_ROWS = 1 << 19


def _certify_span(env, cand, a: int, b: int):
    """:func:`synth.safety._certify` on candidates ``a:b``: ``cand`` is the partition's
    segment columns (edge, u0, u1), then the candidates' source and target segments, their
    cot bounds and their corners-only flags (or None)."""
    (e_all, u0_all, u1_all), ci, cj, clo, chi, corners_only = cand
    i, j = ci[a:b], cj[a:b]
    return _certify(env, e_all[i], u0_all[i], u1_all[i], e_all[j], u0_all[j], u1_all[j],
                    clo[a:b], chi[a:b], None if corners_only is None else corners_only[a:b],
                    whole_segments=True)


def _certify_rows(ctx, span):
    """:func:`_certify_span` on rows ``span[0]:span[1]`` of the build's candidates, in runs
    of ``CERTIFY_ROWS`` (in a worker: the split changes no bit)."""
    env, cand = ctx
    return _certify_runs(env, cand, *span)


def _certify_runs(env, cand, a: int, b: int):
    """:func:`_certify_span` on rows ``a:b`` in runs of ``CERTIFY_ROWS``, joined: each run's
    answers written into the whole arrays, made first (a run's own arrays are then freed
    and reused by the next; kept for a join, each run's took fresh memory, and the join
    more: 74k page faults of the warehouse's certification, a quarter second)."""
    cuts = list(range(a, b, CERTIFY_ROWS)) + [b]
    if len(cuts) <= 2:
        return _certify_span(env, cand, a, b)
    out = (np.empty(b - a), np.empty(b - a), np.empty(b - a, dtype=bool))
    for x, y in zip(cuts[:-1], cuts[1:], strict=True):
        for whole, part in zip(out, _certify_span(env, cand, x, y), strict=True):
            whole[x - a : y - a] = part
    return out


def _certify_all(env, cand, n_workers: int, progress=None):
    """Certify every candidate (``cand`` as :func:`_certify_span` takes it): in runs in this
    process, or split over ``n_workers`` forked processes (4 runs a worker, so an uneven run
    does not leave a core idle) on large builds."""
    n = len(cand[1])
    if n_workers == 1 or n < PARALLEL_MIN_CANDIDATES:
        return _certify_runs(env, cand, 0, n)
    cuts = np.linspace(0, n, 4 * n_workers + 1).astype(np.int64).tolist()
    with _Sources(n_workers, (env, cand)) as run:
        parts = run(_certify_rows, list(zip(cuts[:-1], cuts[1:], strict=True)), "certify",
                    progress)
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))


def _pool_map(n_workers: int, progress=None):
    """A ``map_blocks`` for :func:`synth.visibility.seen_edges`: its sweep blocks in a pool
    of ``n_workers`` forked processes (in this one on one worker), with progress as stage
    "visibility"."""

    def run(fn, ctx, items):
        with _Sources(n_workers, ctx) as pool:
            return pool(fn, items, "visibility", progress)
    return run


def _pass1_batch(ctx, srcs):
    return _batch(ctx, srcs, [_rest(ctx, s) for s in srcs], None, False)


def _pass2_batch(ctx, tasks):
    return _batch(ctx, [t[0] for t in tasks], [t[1] for t in tasks], [t[2] for t in tasks],
                  True)


def _runs(e, sources, sizes, budget: int = BATCH_ROWS) -> list[list[int]]:
    """Positions in ``sources`` of its runs of consecutive sources on one original edge, at
    most ``budget`` target rows a run (at least one source): the batched passes' tasks."""
    groups: list[list[int]] = []
    n = 0
    for q, (s, k) in enumerate(zip(sources, sizes, strict=True)):
        if groups and e[s] == e[sources[groups[-1][0]]] and n + k <= budget:
            groups[-1].append(q)
            n += k
        else:
            groups.append([q])
            n = k
    return groups


def _reverse_tasks(res1, m: int) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """Pass 2's tasks from pass 1's answers: per target j that some lower source sees, in
    increasing j, (j, those sources in increasing order, whether each sees j entirely)."""
    if not res1:
        return []
    n_of = np.zeros(m, dtype=np.int64)
    src_ids = np.array([i for i, _T, _c, _cl in res1], dtype=np.int64)
    n_of[src_ids] = [len(T) for _i, T, _c, _cl in res1]
    tgt = np.concatenate([T for _i, T, _c, _cl in res1])
    clr = np.concatenate([cl for _i, _T, _c, cl in res1]).astype(bool, copy=False)
    # Transposed by scipy's counting sort (CSR to CSC): each target's sources come in
    # increasing order, as appending them source by source did; the data carry each
    # entry's place, for its clear flag. (A stable argsort of 8.6M targets took 1-3 s.)
    idx_t = np.int32 if len(tgt) < np.iinfo(np.int32).max else np.int64
    rows = sparse.csr_matrix((np.arange(len(tgt), dtype=idx_t), tgt.astype(idx_t, copy=False),
                              np.concatenate([[0], np.cumsum(n_of)]).astype(idx_t)),
                             shape=(m, m)).tocsc()
    ptr = rows.indptr.astype(np.int64)
    srcs, at = rows.indices.astype(np.int64), rows.data
    return [(j, srcs[ptr[j]:ptr[j + 1]], clr[at[ptr[j]:ptr[j + 1]]])
            for j in np.flatnonzero(np.diff(ptr)).tolist()]


def _two_passes(ctx, m: int, n_workers: int, progress=None, batched: bool = True):
    """Pass 1 over all sources, then pass 2, each split over the worker processes.

    ``batched``: the tasks are runs of sources on one original edge (:func:`_batch`), as
    :func:`_one_pass` takes them; False: one task per source (the reference the tests
    compare with).
    """
    _part, _env, e, _u0, _u1, up = ctx
    with _Sources(n_workers, ctx) as run:
        if batched and up is not None:
            sizes = np.diff(up.indptr)[: m - 1].tolist()
            res1 = [r for out in run(_pass1_batch, _runs(e, list(range(m - 1)), sizes),
                                     "arcs", progress) for r in out]
        else:
            res1 = run(_pass1, range(m - 1), "arcs", progress)
        tasks = _reverse_tasks(res1, m)
        if batched:
            groups = _runs(e, [t[0] for t in tasks], [len(t[1]) for t in tasks])
            res2 = [r for out in run(_pass2_batch, [[tasks[q] for q in g] for g in groups],
                                     "reverse arcs", progress) for r in out]
        else:
            res2 = run(_pass2, tasks, "reverse arcs", progress)
    return res1, res2


def _bounce_graph(env, *, timings, workers, sweep: bool, max_arcs=None,
                  progress=None, arrays_out: dict | None = None,
                  needs_fill: bool = False) -> nx.DiGraph:
    """:func:`bounce_graph`; ``sweep=False`` tests every facing pair (the pre-issue-12 path,
    kept for the tests' and the benchmark's comparison). Every build runs without numpy's
    huge pages and with the allocator cache (:func:`small_pages`,
    :func:`synth._native.cached_memory`), whoever calls it (the graph cache does), and
    without the cyclic garbage collector (:func:`_no_collector`)."""
    with small_pages(), _native.cached_memory(), _no_collector():
        return _build(env, timings=timings, workers=workers, sweep=sweep, max_arcs=max_arcs,
                      progress=progress, arrays_out=arrays_out, needs_fill=needs_fill)


def _build(env, *, timings, workers, sweep: bool, max_arcs, progress, arrays_out,
           needs_fill) -> nx.DiGraph:
    """:func:`_bounce_graph`'s work."""
    t0 = time.perf_counter()
    part = env if isinstance(env, Partition) else partition(env)
    env = part.env
    t1 = time.perf_counter()
    m = part.n_segments
    e_all = part.seg_edge
    u0_all = part.seg_offset
    u1_all = part.seg_offset + part.seg_length
    # Pass 1: visibility is symmetric (Def. 5), so each unordered pair is tested once, from
    # its lower id, together with that direction's safe-interval candidates.  Pass 2: the
    # other direction of every arc, in its own source's frame.  Both passes split their
    # sources over worker processes on large graphs (the 2-core machines we target); on one
    # worker they are one sweep (_one_pass), half the per-source calls for the same answers.
    n_workers = _workers(workers, m)
    if sweep:
        est = check_size(part, max_arcs,  # a sampled lower bound refuses before the sweep
                         other_limit=FILL_MAX_ARCS if needs_fill else None)
        if needs_fill:
            check_fill(part, est)
    cand = candidate_pairs(part, _pool_map(n_workers, progress)) if sweep else None
    estimate = cand.nnz if cand is not None else m * (m - 1)
    log.debug("graph: %d segments, at most %d arcs", m, estimate)
    if max_arcs is not None and estimate > max_arcs:
        raise InvalidQueryError(
            f"the bounce graph would have up to {estimate:,} arcs ({m:,} segments), over "
            f"max_arcs={max_arcs:,}: simplify the map or raise the limit (--max-arcs)")
    up = _facing_upper(part, cand, env.tolerance) if cand is not None else None
    del cand   # (105 MB on the warehouse) its pages serve the passes' arrays instead
    ctx = (part, env, e_all, u0_all, u1_all, up)
    if _native.AVAILABLE and up is not None and FUSED:
        # One process whatever the workers: the compiled batches take about what two
        # workers' passes take (the warehouse: 9.3-13.1 s against 10.4-13.5 s, alternating
        # fresh processes on a noisy machine); the sweep and certification still split.
        ai, aj, arc_of, ci, cj, clo, chi, corners_only = _one_pass_fused(ctx, m, progress)
        del ctx, up
    else:
        if n_workers == 1:
            res1, res2 = _one_pass(ctx, m, progress)
        else:
            res1, res2 = _two_passes(ctx, m, n_workers, progress)
        del ctx, up
        # The passes' answers as flat arrays, each made once, and freed as soon as they are
        # read: the build's peak memory is time on machines where fresh memory is slow to
        # fault in.
        res = res1 + res2
        del res1, res2
        ai, aj, clear, arc_of, ci, cj, clo, chi, corners_only = _arc_arrays(res)
        del res, clear
    t2 = time.perf_counter()
    if len(ci):
        todo = ((e_all, u0_all, u1_all), ci, cj, clo, chi, corners_only)
        lo, hi, cert = _certify_all(env, todo, n_workers, progress)
        del todo, corners_only, clo, chi
        if not cert.all():
            log.debug("graph: %d of %d candidate intervals failed certification",
                      int((~cert).sum()), len(cert))
        ci, cj, lo, hi, arc_of = _compress_in_place((ci, cj, lo, hi, arc_of), cert)
    else:
        ci = cj = arc_of = np.zeros(0, dtype=np.int64)
        lo = hi = np.zeros(0)
    t3 = time.perf_counter()
    if arrays_out is not None:
        arrays_out.update(ai=ai, aj=aj, ci=ci, cj=cj, lo=lo, hi=hi)
    # The interval columns handed over (not kept here): the assembly frees each once read,
    # and its own arrays reuse their pages (the build's peak memory is its page faults).
    cols = [ci, cj, lo, hi, arc_of]
    del ci, cj, lo, hi, arc_of
    G = _assemble(part, ai, aj, cols)
    nx.freeze(G)
    t4 = time.perf_counter()
    if timings is not None:
        timings.update(partition=t1 - t0, arcs=t2 - t1, certify=t3 - t2, graph=t4 - t3)
    return G


def _arc_arrays(res: list) -> tuple:
    """The passes' answers as flat arrays: per arc its source, its target and pass 1's clear
    flag (``ai``, ``aj``, ``clear``); per candidate its arc (``arc_of``, into those), its
    pair (``ci``, ``cj``), its interval (``clo``, ``chi``, cot coordinates) and its arc's
    flag (``corners_only``: the pair is entirely visible, so its beam needs only the corner
    test). An entry is one source's answer ``(id, targets, (rows, lo, hi), flags)``, or a
    batch's, with ``(ids, arcs of each)`` for the id; entries and their arcs keep their
    order.

    >>> one = (3, np.array([5, 7]), (np.array([1]), np.array([0.5]), np.array([0.9])),
    ...        np.array([True, False]))
    >>> batch = ((np.array([4, 5]), np.array([1, 1])), np.array([8, 9]),
    ...          (np.array([0, 1]), np.array([0.1, 0.2]), np.array([0.3, 0.4])),
    ...          np.array([False, True]))
    >>> ai, aj, clear, arc_of, ci, cj, clo, chi, corners = _arc_arrays([one, batch])
    >>> ai.tolist(), aj.tolist(), arc_of.tolist(), ci.tolist(), cj.tolist()
    ([3, 3, 4, 5], [5, 7, 8, 9], [1, 2, 3], [3, 4, 5], [7, 8, 9])
    >>> corners.tolist()
    [False, False, True]
    """
    zi = np.zeros(0, dtype=np.int64)
    n_arcs = [len(r[1]) for r in res]
    runs = [r[0] if isinstance(r[0], tuple) else ((r[0],), (n,))
            for r, n in zip(res, n_arcs, strict=True)]
    ai = np.repeat(np.concatenate([np.asarray(i, dtype=np.int64) for i, _n in runs] or [zi]),
                   np.concatenate([np.asarray(n, dtype=np.int64) for _i, n in runs] or [zi]))
    del runs
    aj = np.concatenate([r[1] for r in res] or [zi]).astype(np.int64, copy=False)
    clear = np.concatenate([r[3] for r in res]
                           or [np.zeros(0, dtype=bool)]).astype(bool, copy=False)
    # Each candidate's arc: its row of its answer's targets, placed as ai/aj place them.
    first = np.concatenate([[0], np.cumsum(n_arcs)]).tolist()
    arc_of = np.concatenate([f + r[2][0] for f, r in zip(first[:-1], res, strict=True)]
                            or [zi]).astype(np.int64, copy=False)
    clo = np.concatenate([r[2][1] for r in res] or [np.zeros(0)])
    chi = np.concatenate([r[2][2] for r in res] or [np.zeros(0)])
    # take, not fancy indexing: the same elements, 30 % faster on these 8M-row gathers.
    return ai, aj, clear, arc_of, ai.take(arc_of), aj.take(arc_of), clo, chi, clear.take(arc_of)


def _compress_in_place(arrays, keep: np.ndarray, chunk: int = 1 << 20) -> list:
    """``[a[keep] for a in arrays]``, written over each array's own prefix chunk by chunk
    (the arrays are the caller's to overwrite): a kept element only moves down, so every
    chunk's source lies at or past where it goes. Five 8M-row copies of fresh memory took
    1.7 s at the warehouse build's peak.

    >>> a = np.arange(6.0)
    >>> _compress_in_place([a], np.array([1, 0, 1, 1, 0, 1], bool), chunk=2)[0].tolist()
    [0.0, 2.0, 3.0, 5.0]
    """
    n = len(keep)
    w = 0
    for a in range(0, n, chunk):
        k = keep[a : a + chunk]
        c = int(np.count_nonzero(k))
        for x in arrays:
            x[w : w + c] = x[a : a + chunk][k]
        w += c
    return [x[:w] for x in arrays]


class _LazyAdjacency:
    """A data descriptor for ``_adj``/``_succ``/``_pred`` of :class:`BounceGraph`: reading
    one first fills the adjacency from the arrays the assembly left pending
    (:func:`_materialize`); setting one is networkx's own descriptor's (which also resets the
    cached views)."""

    def __init__(self, nx_descriptor):
        self._nx = nx_descriptor

    def __set_name__(self, owner, name):
        self._name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        od = obj.__dict__
        if "_pending" in od:
            _materialize(obj)
        return od[self._name]

    def __set__(self, obj, value):
        self._nx.__set__(obj, value)


class BounceGraph(nx.DiGraph):
    """The bounce visibility graph: a :class:`networkx.DiGraph` that a notebook can draw.

    Added: display, and ``_safe_rows``, the safe arcs as arrays (source, target, lo, hi; one
    row per interval, sorted by arc) gathered while it is assembled, which
    :func:`synth.navigate.arc_table` reads instead of walking every arc. Every query reads
    it as a plain ``DiGraph`` (copies and views lack the rows and are walked).

    The arcs' attribute dicts (about 700 bytes and 2-4 µs an arc) are made on first use of
    the adjacency, not by the build: a query that reads only the arc table, the arc count
    and the successors or predecessors of a few segments (a widest plan) never pays for
    them. What it then sees is what the adjacency holds (tested on every model).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> isinstance(G, nx.DiGraph), G._repr_png_()[:4]
    (True, b'\\x89PNG')
    """

    _adj = _LazyAdjacency(nx.DiGraph.__dict__["_adj"])
    _succ = _LazyAdjacency(nx.DiGraph.__dict__["_succ"])
    _pred = _LazyAdjacency(nx.DiGraph.__dict__["_pred"])

    def _arrays(self):
        return self.__dict__.get("_pending")

    def number_of_edges(self, u=None, v=None) -> int:
        p = self._arrays()
        if p is not None and u is None and v is None:
            return len(p.ai)
        return super().number_of_edges(u, v)

    def size(self, weight=None):
        p = self._arrays()
        if p is not None and weight is None:
            return len(p.ai)
        return super().size(weight)

    def _pending_neighbours(self, n, which: str):
        """Node n's successors or predecessors from the pending arrays (None: filled)."""
        p = self._arrays()
        if p is None:
            return None
        if n not in self._node:
            raise nx.NetworkXError(f"The node {n} is not in the digraph.")
        return iter(getattr(p, which)(n))

    def successors(self, n):
        it = self._pending_neighbours(n, "successors")
        return super().successors(n) if it is None else it

    neighbors = successors

    def predecessors(self, n):
        it = self._pending_neighbours(n, "predecessors")
        return super().predecessors(n) if it is None else it

    def _repr_png_(self) -> bytes | None:
        """The partition and the safe graph (Figs. 11 and 10), drawn by :mod:`synth.plot`."""
        if "partition" not in self.graph:   # an empty graph made by networkx itself
            return None
        from synth.plot import graph_png  # the figure stage, on use (see the layering test)

        return graph_png(self)

    def __repr__(self) -> str:
        part = self.graph.get("partition")
        name = part.env.name if part is not None else ""
        return (f"BounceGraph({name!r}: {self.number_of_nodes()} segments, "
                f"{self.number_of_edges()} arcs)")


class _Pending:
    """The arcs of a :class:`BounceGraph` whose attribute dicts are not made yet: arc k runs
    ``ai[k] -> aj[k]`` (in the order the adjacency is filled); ``one`` (arcs, lo, hi) each safe
    arc's first interval, ``multi`` the interval tuples of the arcs with more (they take
    those instead). Their sides and directions are
    computed when the dicts are made; ``by_source``/``by_target`` (made on first use) index
    the arcs by source and by target, in fill order."""

    def __init__(self, part, ai, aj, one, multi):
        self.part, self.ai, self.aj, self.one, self.multi = part, ai, aj, one, multi
        self._index: dict = {}

    def _by(self, key: np.ndarray, name: str):
        if name not in self._index:
            m = self.part.n_segments
            with small_pages():  # a first query's index of 17M arcs (see small_pages)
                if _native.AVAILABLE:   # the same order, by a counting sort
                    order, at = _native.counting_order(key, m)
                else:
                    order = np.argsort(key, kind="stable")
                    at = np.searchsorted(key[order], np.arange(m + 1))
            self._index[name] = (order, at)
        return self._index[name]

    def successors(self, n: int) -> list:
        order, at = self._by(self.ai, "out")
        return self.aj[order[at[n] : at[n + 1]]].tolist()

    def predecessors(self, n: int) -> list:
        order, at = self._by(self.aj, "in")
        return self.ai[order[at[n] : at[n + 1]]].tolist()

    def counts(self, nodes: np.ndarray, which: str) -> np.ndarray:
        """Per segment, how many of ``nodes`` have it as a successor (``which`` is
        "successors") or a predecessor: one gather over the index, not a list a node."""
        key, other, name = ((self.ai, self.aj, "out") if which == "successors"
                            else (self.aj, self.ai, "in"))
        order, at = self._by(key, name)
        a, b = at[nodes], at[nodes + 1]
        return np.bincount(other[order[runs(a, b - a)]], minlength=self.part.n_segments)


def neighbour_counts(G: nx.DiGraph, nodes, which: str = "successors") -> np.ndarray:
    """Per node of the bounce graph, how many of ``nodes`` have it as a successor (``which``
    "successors") or as a predecessor ("predecessors"); read from the arc arrays when the
    arcs' dicts are not made yet (:class:`BounceGraph`), else from the adjacency.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> neighbour_counts(G, [0, 1]).tolist()
    [1, 1, 2, 2]
    """
    nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
    p = G._arrays() if isinstance(G, BounceGraph) else None
    if p is not None:
        return p.counts(nodes, which)
    out = np.zeros(G.number_of_nodes(), dtype=np.int64)
    nb = G.successors if which == "successors" else G.predecessors
    for n in nodes.tolist():
        out[list(nb(n))] += 1
    return out


def graph_from_arrays(part: Partition, ai, aj, ci, cj, lo, hi, arc_of=None) -> nx.DiGraph:
    """The frozen graph from its arcs ``(ai, aj)`` and certified intervals ``(ci, cj, lo,
    hi)``: what :func:`bounce_graph` assembles, and what a stored graph is rebuilt from.
    ``arc_of``, when the caller knows it: the place in ``ai``/``aj`` of each interval's arc
    (otherwise it is looked up by key)."""
    G = _assemble(part, ai, aj, [ci, cj, lo, hi, arc_of])
    # Built once, read by every query (DESIGN §2): a frozen graph refuses node and arc
    # changes, so no query can alter what the next one sees. G.graph stays a plain dict.
    nx.freeze(G)
    return G


def _positions(keys: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Where each of ``q`` (ascending) lies in ``keys`` (distinct), -1 where it is absent.

    For graphs rebuilt from arrays (a stored graph; the build says where its intervals'
    arcs are). A build's arc keys are a few ascending runs (pass 1's, then pass 2's): each
    run is searched as it is (ascending queries into an ascending run), without a sort of
    all of them, which cost 0.6 s and one more array of the arcs' size on the warehouse;
    keys in other orders are sorted first."""
    pos = np.full(len(q), -1, dtype=np.int64)
    if len(keys) == 0 or len(q) == 0:
        return pos
    cuts = np.flatnonzero(keys[1:] < keys[:-1]) + 1
    if len(cuts) > 16:
        srt = np.argsort(keys)
        w = np.minimum(np.searchsorted(keys, q, sorter=srt), len(keys) - 1)
        hit = keys[srt[w]] == q
        pos[hit] = srt[w[hit]]
        return pos
    bounds = [0, *cuts.tolist(), len(keys)]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        run = keys[a:b]
        w = np.minimum(np.searchsorted(run, q), b - a - 1)
        hit = run[w] == q
        pos[hit] = a + w[hit]
    return pos


def _assemble(part, ai, aj, cols: list) -> nx.DiGraph:
    """The networkx graph from arc and certified-interval arrays (its arcs' dicts pending).
    ``cols`` is the list ``[ci, cj, lo, hi, arc_of]`` (arc_of may be None), emptied here: the
    columns are freed as soon as they are read, unless the caller keeps them."""
    ci, cj, lo, hi, arc_of = cols
    cols.clear()
    m = part.n_segments
    # The intervals of each arc, found by sorting keys (not by a dict of tuple keys: building
    # those tuples cost as much as the arcs' own dicts). Candidates come in groups per arc, in
    # the order the passes produced them; a stable sort keeps that order within an arc.
    z = np.zeros(0, dtype=np.int64)
    one_iv: tuple = (z, np.zeros(0), np.zeros(0))
    multi: dict = {}
    if len(ci):
        ci, cj = np.asarray(ci, dtype=np.int64), np.asarray(cj, dtype=np.int64)
        lo, hi = np.asarray(lo), np.asarray(hi)
        # Keys in int32 where they fit (the same stable order, half the bytes: the assembly
        # runs at the build's peak memory, where fresh pages are slow on our VMs), each
        # group's first candidate gathered once (idx), and no full sorted copies.
        kt = np.int32 if m * m < 2**31 else np.int64
        key = ci.astype(kt) * kt(m) + cj.astype(kt)
        del ci, cj                              # an arc's rows are its own: ai, aj below
        order = np.argsort(key, kind="stable")
        ck = key[order]
        del key
        new = np.empty(len(ck), dtype=bool)
        new[0] = True
        np.not_equal(ck[1:], ck[:-1], out=new[1:])
        starts = np.flatnonzero(new)
        del new
        size = np.diff(starts, append=len(ck))
        idx = order.take(starts)
        # Arc keys are distinct, so each interval group belongs to one arc (an interval on a
        # pair that is not an arc is dropped, as the dict lookup did).
        if arc_of is None:
            pos = _positions(ai * m + aj, ck[starts].astype(np.int64))
        else:
            pos = np.asarray(arc_of, dtype=np.int64).take(idx)
        del ck, arc_of
        hit = pos >= 0
        if not hit.all():
            pos, idx, starts, size = pos[hit], idx[hit], starts[hit], size[hit]
        arc = pos
        many = np.flatnonzero(size > 1)         # most arcs: one interval, nothing to sort
        k0s, k1s = starts[many], starts[many] + size[many]
        del starts, size, pos, hit
        lo_1, hi_1 = lo.take(idx), hi.take(idx)  # each arc's first (its only, for most)
        del idx
        # The arcs' own ends: each interval group's (source, target) is its arc's, the key
        # they matched on.
        ri = np.asarray(ai).take(arc).astype(np.int64, copy=False)
        rj = np.asarray(aj).take(arc).astype(np.int64, copy=False)
        one_iv = (arc, lo_1, hi_1)              # the arcs in multi take their tuples instead
        for a, k0, k1 in zip(arc[many].tolist(), k0s.tolist(), k1s.tolist(), strict=True):
            sel = order[k0:k1]
            pairs = list(zip(lo[sel].tolist(), hi[sel].tolist(), strict=True))
            multi[a] = tuple(sorted(_pareto(pairs), key=lambda v: v[0] - v[1]))
        del order, lo, hi
        # The safe arcs as rows (arc, interval), for synth.navigate.arc_table, sorted by arc:
        # the groups already are (their key is the arc's). One-interval arcs' rows are the
        # arrays above (shared with one_iv: nothing writes either); each arc with more puts
        # its tuple's rows (widest first) in its place, between runs of the others.
        rlo, rhi = lo_1, hi_1
        if len(many):
            cuts = [0, *many.tolist(), len(arc)]
            parts: list = [[], [], [], []]
            for q, (a0, g) in enumerate(zip(cuts[:-1], cuts[1:], strict=True)):
                b0 = a0 if q == 0 else a0 + 1
                for part_q, x in zip(parts, (ri, rj, rlo, rhi), strict=True):
                    part_q.append(x[b0:g])
                if g < len(arc):
                    ivs = multi[int(arc[g])]
                    parts[0].append(np.full(len(ivs), ri[g]))
                    parts[1].append(np.full(len(ivs), rj[g]))
                    parts[2].append(np.array([iv[0] for iv in ivs], dtype=float))
                    parts[3].append(np.array([iv[1] for iv in ivs], dtype=float))
            # A column at a time, each old one freed before the next is made (lo_1 and hi_1
            # stay: one_iv holds them).
            del ri, rj, x, part_q
            made = []
            for q in range(4):
                made.append(np.concatenate(parts[q]))
                parts[q] = None
            ri, rj, rlo, rhi = made
        safe_rows = (ri, rj, rlo, rhi)
    else:
        safe_rows = (z, z, np.zeros(0), np.zeros(0))
    G = BounceGraph(partition=part, environment=part.env)
    G._safe_rows = safe_rows
    # The nodes' attributes from whole columns (a call per node cost twice as much).
    starts, ends = list(map(tuple, part.seg_start)), list(map(tuple, part.seg_end))
    lengths, edges = part.seg_length.astype(float).tolist(), part.seg_edge.tolist()
    rings = part.seg_ring.tolist()
    G.add_nodes_from((s, {"start": starts[s], "end": ends[s], "length": lengths[s],
                          "edge": int(edges[s]), "ring": int(rings[s])}) for s in range(m))
    # Set last: adding the nodes above filled their (empty) adjacency dicts.
    G.__dict__["_pending"] = _Pending(part=part, ai=ai, aj=aj, one=one_iv, multi=multi)
    return G


def _materialize(G: BounceGraph) -> None:
    """Fill the pending arcs' attribute dicts into the adjacency (once, on first use);
    refused (:class:`InvalidQueryError`, the graph left pending) past ``FILL_MAX_ARCS``."""
    od = G.__dict__
    n = len(od["_pending"].ai)
    if FILL_MAX_ARCS is not None and n > FILL_MAX_ARCS:
        raise InvalidQueryError(
            f"this query reads the bounce graph's {n:,} arcs through networkx, whose "
            f"attribute dicts would take about {n * FILL_BYTES_PER_ARC / 2**30:.0f} GiB (over "
            f"{FILL_MAX_ARCS:,} arcs): use an objective that reads the arc table (fewest, "
            f"widest, total-width, constant) or simplify the map")
    p: _Pending = od.pop("_pending")
    part, ai, aj = p.part, p.ai, p.aj
    d = part.seg_end - part.seg_start
    ang = np.arctan2(d[:, 1], d[:, 0])
    psi = np.angle(np.exp(1j * (ang[aj] - ang[ai])))
    # side: where j's line meets s's line, in s's frame
    t_i = d[ai] / part.seg_length[ai][:, None]
    n_i = np.stack([-t_i[:, 1], t_i[:, 0]], -1)
    rel = part.seg_start[aj] - part.seg_start[ai]
    jx = np.einsum("kd,kd->k", rel, t_i)
    jy = np.einsum("kd,kd->k", rel, n_i)
    djx = np.einsum("kd,kd->k", d[aj], t_i)
    djy = np.einsum("kd,kd->k", d[aj], n_i)
    par = np.abs(np.sin(psi)) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        xstar = jx - jy * djx / djy
    code = np.where(par, 2, np.where(xstar < 0.5 * part.seg_length[ai], 0, 1))
    iv_of: list = [None] * len(ai)
    for a, lo, hi in zip(p.one[0].tolist(), p.one[1].tolist(), p.one[2].tolist(),
                         strict=True):
        iv_of[a] = ((lo, hi),)
    for a, iv in p.multi.items():
        iv_of[a] = iv
    names = ("left", "right", "parallel")
    # The adjacency dicts are filled directly: add_edges_from's per-arc checks and dict
    # merges cost a third of the assembly on tens of thousands of arcs, for arcs that are
    # new, distinct and between existing nodes by construction. The insertion order is the
    # same, so the graph equals the add_edges_from one (tested against it). Tens of
    # thousands of small dicts: the cyclic garbage collector would rescan them all several
    # times while they are made, for nothing (none of them forms a cycle).
    succ, pred = od["_succ"], od["_pred"]
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for a, b, ps, sd, iv in zip(ai.tolist(), aj.tolist(), psi.tolist(), code.tolist(),
                                    iv_of, strict=True):
            if iv is None:
                data = {SIDE: names[sd], PSI: ps, INTERVALS: (), INTERVAL: None, WIDTH: 0.0}
            else:
                w = iv[0]
                data = {SIDE: names[sd], PSI: ps, INTERVALS: iv, INTERVAL: w,
                        WIDTH: w[1] - w[0]}
            succ[a][b] = data
            pred[b][a] = data
    finally:
        if gc_was:
            gc.enable()


def safe_graph(G: nx.DiGraph) -> nx.DiGraph:
    """View of the arcs that carry a safe interval (never a copy).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> safe_graph(G).number_of_edges() <= G.number_of_edges()
    True
    """
    return nx.subgraph_view(G, filter_edge=lambda u, v: G[u][v][INTERVAL] is not None)


@dataclass(frozen=True)
class GraphStats:
    """Reachability and connectivity figures of the safe graph (paper §§7.3-7.4)."""

    n_vertices: int
    n_segments: int
    n_arcs: int
    n_safe_arcs: int
    unreachable: tuple       # segments with no incoming safe arc
    unreachable_fraction: float  # their length over the perimeter (Fig. 15)
    sinks: tuple             # segments with no outgoing safe arc
    scc: int
    wcc: int

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def graph_stats(G: nx.DiGraph) -> GraphStats:
    """Fig. 15/16 figures of a bounce graph's safe view."""
    S = safe_graph(G)
    part: Partition = G.graph["partition"]
    unreach = tuple(int(v) for v in S.nodes if S.in_degree(v) == 0)
    sinks = tuple(int(v) for v in S.nodes if S.out_degree(v) == 0)
    frac = float(part.seg_length[list(unreach)].sum() / part.seg_length.sum()) if unreach else 0.0
    return GraphStats(
        n_vertices=part.env.n_edges,
        n_segments=part.n_segments,
        n_arcs=G.number_of_edges(),
        n_safe_arcs=S.number_of_edges(),
        unreachable=unreach,
        unreachable_fraction=frac,
        sinks=sinks,
        scc=nx.number_strongly_connected_components(S),
        wcc=nx.number_weakly_connected_components(S),
    )

