"""Algorithm 1 (PARTITIONPOLY): split the boundary where the visibility structure changes.

For every reflex vertex r and every vertex v that sees r, the ray from v through r is
continued past r; where it continues into free space, its first boundary hit is inserted as a
new vertex. The result P' is a list of directed segments, each a piece of one original edge,
numbered in boundary order (outer ring from the first input vertex, then each hole), so that
segment ids follow the paper's figures.

Visibility here is closed visibility: the segment rv may run along the boundary and through
other vertices (collinear and axis-aligned input is normal input), as long as it never leaves
the closed polygon. A ray that grazes a further vertex stops there (no point is inserted; the
pair of v and that vertex continues the line if it is reflex).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import shapely

from synth.environment import Environment, Piece, raise_position
from synth.errors import InvalidQueryError
from synth.geometry import orient, readonly
from synth.raycast import ray_shoot

__all__ = ["Partition", "partition", "partition_from_cuts", "inside_wedge"]

log = logging.getLogger(__name__)


def inside_wedge(env: Environment, vertex: np.ndarray, toward: np.ndarray, *,
                 strict: bool, away: bool = False) -> np.ndarray:
    """Whether the direction from each vertex toward a point enters free space there.

    Parameters
    ----------
    env : Environment
    vertex : (K,) int
        Vertex ids (a vertex id is the id of the edge that starts there).
    toward : (K, 2) float
        Points giving the directions ``toward - vertex`` (or ``vertex - toward`` with
        ``away``). Points, not direction vectors, so that the test is exact: no rounded
        ``vertex + direction`` is ever formed.
    strict : bool
        Open wedge (strictly into free space) or closed wedge (along an edge allowed).
    away : bool
        Test the direction pointing away from ``toward`` (a ray continued past the vertex).

    Examples
    --------
    >>> env = Environment([[0, 0], [2, 0], [2, 2], [0, 2]])
    >>> inside_wedge(env, np.array([0, 0]), np.array([[1.0, 1.0], [-1.0, 1.0]]), strict=True)
    array([ True, False])
    """
    w = env.vertices[vertex]
    a = env.vertices[env.edge_prev[vertex]]
    b = env.edge_end[vertex]
    sign = -1 if away else 1
    # Free space is left of a->w and left of w->b; orient(a, w, q) is the side of the
    # direction q - w relative to the incoming edge, and 2w - q flips it exactly.
    o_out = sign * orient(w, b, toward)
    o_in = sign * orient(a, w, toward)
    turn = orient(a, w, b)
    if strict:
        in_conv = (o_out > 0) & (o_in > 0)
        in_refl = (o_out > 0) | (o_in > 0)
        in_str = o_out > 0
    else:
        in_conv = (o_out >= 0) & (o_in >= 0)
        in_refl = (o_out >= 0) | (o_in >= 0)
        in_str = o_out >= 0
    # A collinear vertex (straight angle): free space is the left half-plane.
    return np.where(turn == 0, in_str, np.where(turn > 0, in_conv, in_refl))


@dataclass(frozen=True, eq=False)
class Partition:
    """The partitioned boundary P': directed segments, each on one original edge.

    Attributes
    ----------
    env : Environment
    seg_start, seg_end : (m, 2) float
    seg_length : (m,) float
    seg_edge : (m,) int, the original edge containing the segment
    seg_offset : (m,) float, arc length of the segment start along its original edge
    seg_ring : (m,) int
    seg_next, seg_prev : (m,) int, neighbouring segments in boundary order
    inserted : (k, 2) float, the points Algorithm 1 added

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> p = partition(load_environment("two_rooms"))
    >>> p.n_segments
    27
    """

    env: Environment
    seg_start: np.ndarray
    seg_end: np.ndarray
    seg_length: np.ndarray
    seg_edge: np.ndarray
    seg_offset: np.ndarray
    seg_ring: np.ndarray
    seg_next: np.ndarray
    seg_prev: np.ndarray
    inserted: np.ndarray
    start_inserted: np.ndarray = field(repr=False)  # (m,) bool: segment starts at a new vertex

    @property
    def n_segments(self) -> int:
        return len(self.seg_length)

    @property
    def scale(self) -> float:
        return self.env.scale

    def check_segment(self, seg) -> int:
        """Validate a segment id, raising InvalidQueryError naming the valid range."""
        if not isinstance(seg, (int, np.integer)) or not 0 <= seg < self.n_segments:
            raise InvalidQueryError(
                f"segment {seg!r} does not exist (segments are 0..{self.n_segments - 1})"
            )
        return int(seg)

    def point_at(self, seg: int, s: float) -> np.ndarray:
        """The point at arc length ``s`` from the start of segment ``seg``."""
        seg = self.check_segment(seg)
        ln = self.seg_length[seg]
        if not (-self.env.tolerance <= s <= ln + self.env.tolerance):
            raise_position(s, ln, f"segment {seg}")
        return self.seg_start[seg] + (self.seg_end[seg] - self.seg_start[seg]) * (s / ln)

    def locate_many(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Segments and arc lengths of the boundary points nearest to ``points`` (N, 2).

        A point at a vertex belongs to the segment that starts there.
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        d = self.seg_end - self.seg_start
        rel = p[:, None, :] - self.seg_start[None]
        t = np.clip(np.einsum("nmk,mk->nm", rel, d) / self.seg_length**2, 0.0, 1.0)
        proj = self.seg_start[None] + t[..., None] * d[None]
        dist = np.hypot(*(proj - p[:, None, :]).transpose(2, 0, 1))
        # A vertex is shared by the end of one segment and the start of the next: prefer the
        # start, by charging an ending projection a tiny extra distance.
        dist = dist + (t >= 1.0) * self.env.tolerance * 1e-3
        k = np.argmin(dist, axis=1)
        s = t[np.arange(len(p)), k] * self.seg_length[k]
        at_end = s >= self.seg_length[k] - 1e-12 * self.scale
        k = np.where(at_end, self.seg_next[k], k)
        s = np.where(at_end, 0.0, s)
        return k.astype(np.int64), s

    def locate(self, point) -> tuple[int, float]:
        """Segment and arc length of the boundary point nearest to ``point``."""
        k, s = self.locate_many(point)
        return int(k[0]), float(s[0])

    def segments_of_edge(self, edge: int) -> np.ndarray:
        """Ids of the segments of original edge ``edge``, in boundary order."""
        self.env.check_edge(edge)
        return np.nonzero(self.seg_edge == edge)[0]

    def piece(self, seg) -> Piece:
        """Segment(s) ``seg`` as the piece(s) of their original edge(s): the one conversion.

        ``seg`` may be an int or an integer array (a Piece of arrays).

        Examples
        --------
        >>> from synth.model_files import load_environment
        >>> p = partition(load_environment("l_shape"))
        >>> p.piece(2)
        Piece(edge=0, lo=133.33333333333331, hi=200.0)
        >>> p.piece([0, 3]).edge.tolist()
        [0, 1]
        """
        if np.ndim(seg) == 0:
            s = self.check_segment(seg)
            off = float(self.seg_offset[s])
            return Piece(int(self.seg_edge[s]), off, off + float(self.seg_length[s]))
        s = np.asarray(seg, dtype=np.int64)
        return Piece(self.seg_edge[s], self.seg_offset[s],
                     self.seg_offset[s] + self.seg_length[s])

    def edge_position(self, seg: int, s: float) -> float:
        """Arc length along the original edge of the point at ``s`` on segment ``seg``."""
        return float(self.seg_offset[seg] + s)

    def from_edge_positions(self, edges: np.ndarray, positions: np.ndarray):
        """Convert (original edge, arc length) pairs to (segment, arc length) pairs.

        A point at an inserted vertex belongs to the segment that starts there.

        Examples
        --------
        >>> from synth.model_files import load_environment
        >>> p = partition(load_environment("l_shape"))
        >>> seg, s = p.from_edge_positions([0, 0], [10.0, 100.0])
        >>> seg.tolist(), s.tolist()
        ([0, 1], [10.0, 20.0])
        """
        edges = np.asarray(edges, dtype=np.int64)
        positions = np.asarray(positions, dtype=float)
        # Segment ids already run in (edge, offset) order, so one lexicographic search finds
        # the last segment starting at or before each position.
        key = np.dtype([("e", np.int64), ("s", float)])
        table = np.rec.fromarrays([self.seg_edge, self.seg_offset], dtype=key)
        query = np.rec.fromarrays([edges, positions], dtype=key)
        seg = np.searchsorted(table, query, side="right") - 1
        # a position a hair below 0 stays on its own edge's first segment
        seg = np.maximum(seg, np.searchsorted(self.seg_edge, edges, side="left"))
        return seg.astype(np.int64), positions - self.seg_offset[seg]


def _visible_pairs(env: Environment, r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Closed visibility between vertex pairs (r[k], v[k]): the segment stays in closed P.

    Output-sensitive and exact, with the same answer as :func:`_visible_pairs_all`: one ray
    from r toward v (:func:`synth.raycast.ray_shoot`, a grid walk) finds the first boundary
    contact; when it is a crossing of an edge's interior well before v, confirmed by the exact
    proper-crossing test on that one edge, the pair is blocked. Every other pair (the visible
    ones and the grazing ones) gets the exact test, but only against the edges whose bounding
    box meets the pair's: an edge that does not cannot cross the segment nor put a vertex on
    it (float comparisons of input coordinates, no rounding).
    """
    P = env.vertices
    a, b = P[r], P[v]
    ok = inside_wedge(env, r, b, strict=False) & inside_wedge(env, v, a, strict=False)
    idx = np.nonzero(ok)[0]
    if len(idx) == 0:
        return ok
    E0, E1 = env.edge_start, env.edge_end
    tol = env.tolerance
    hits = ray_shoot(E0, E1, a[idx], b[idx] - a[idx], next_index=env.edge_next, tol=tol)
    e = hits.segment
    ln = np.hypot(*(b[idx] - a[idx]).T)
    eln = env.edge_length[np.maximum(e, 0)]
    early = ((e >= 0) & (hits.distance < ln - 2 * tol) & (hits.position > 2 * tol)
             & (hits.position < eln - 2 * tol))
    k = np.nonzero(early)[0]
    sure = np.zeros(len(idx), dtype=bool)
    if len(k):
        A, B, ek = a[idx[k]], b[idx[k]], e[k]
        sure[k] = ((orient(A, B, E0[ek]) * orient(A, B, E1[ek]) < 0)
                   & (orient(E0[ek], E1[ek], A) * orient(E0[ek], E1[ek], B) < 0))
    ok[idx[sure]] = False
    rest = idx[~sure]
    if len(rest):
        ok[rest] = ~_blocked_near(env, r[rest], v[rest])
    return ok


def _blocked_near(env: Environment, r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The exact blocking test of :func:`_visible_pairs_all` on the (pair, edge) couples whose
    bounding boxes meet, for pairs whose end wedges are already known to be open."""
    P = env.vertices
    a, b = P[r], P[v]
    E0, E1 = env.edge_start, env.edge_end
    blocked = np.zeros(len(r), dtype=bool)
    # The (pair, edge) couples whose closed bounding boxes meet, from a tree of the edges'
    # boxes (GEOS compares the coordinates themselves, as a dense box test does; that test
    # costs pairs x edges). Each pair's couples come in one chunk, and every test below is
    # per couple.
    tree = shapely.STRtree(shapely.linestrings(np.stack([E0, E1], axis=1)))
    chunk = 1 << 16
    for c0 in range(0, len(r), chunk):
        sl = slice(c0, c0 + chunk)
        kk, ee = tree.query(shapely.linestrings(np.stack([a[sl], b[sl]], axis=1)))
        kk = kk + c0
        A, B = a[kk], b[kk]
        o1 = orient(A, B, E0[ee])
        o2 = orient(A, B, E1[ee])
        # A proper crossing needs the edge's ends strictly on both sides of the pair's line:
        # the edge's two signs only where they are (most couples of a long diagonal are not).
        x = np.flatnonzero(o1 * o2 < 0)
        ex = ee[x]
        proper = orient(E0[ex], E1[ex], A[x]) * orient(E0[ex], E1[ex], B[x]) < 0
        np.logical_or.at(blocked, kk[x[proper]], True)
        # Vertex ee (edge ee starts there) on the open segment: it must stay inside there.
        z = np.flatnonzero((o1 == 0) & (ee != r[kk]) & (ee != v[kk]))
        kz, ez = kk[z], ee[z]
        d = B[z] - A[z]
        w = E0[ez] - A[z]
        t = (w[:, 0] * d[:, 0] + w[:, 1] * d[:, 1]) / (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        on = (t > 0) & (t < 1) & ~blocked[kz]
        if on.any():
            ko, wo = kz[on], ez[on]
            fwd = inside_wedge(env, wo, b[ko], strict=False)
            back = inside_wedge(env, wo, a[ko], strict=False)
            np.logical_or.at(blocked, ko, ~(fwd & back))
    return blocked


def _visible_pairs_all(env: Environment, r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Closed visibility between vertex pairs, every pair against every edge (the pre-issue-12
    test, O(pairs x edges)): kept as the oracle of :func:`_visible_pairs` and for the
    benchmark's comparison."""
    P = env.vertices
    a, b = P[r], P[v]
    ok = inside_wedge(env, r, b, strict=False) & inside_wedge(env, v, a, strict=False)
    idx = np.nonzero(ok)[0]
    if len(idx) == 0:
        return ok
    E0, E1 = env.edge_start, env.edge_end
    n = env.n_edges
    chunk = max(1, int(2e6 // n))
    for c0 in range(0, len(idx), chunk):
        sel = idx[c0 : c0 + chunk]
        A, B = a[sel][:, None, :], b[sel][:, None, :]
        o1 = orient(A, B, E0[None])
        o2 = orient(A, B, E1[None])
        o3 = orient(E0[None], E1[None], A)
        o4 = orient(E0[None], E1[None], B)
        proper = (o1 * o2 < 0) & (o3 * o4 < 0)
        blocked = proper.any(axis=1)
        # Vertices lying on the open segment: the segment must stay inside at each of them.
        d = (B - A)[:, 0, :]
        w = P[None] - a[sel][:, None, :]
        t = np.einsum("kij,kj->ki", w, d) / np.einsum("kj,kj->k", d, d)[:, None]
        on = (o1 == 0) & (t > 0) & (t < 1)
        on[np.arange(len(sel)), r[sel]] = False
        on[np.arange(len(sel)), v[sel]] = False
        kk, ww = np.nonzero(on & ~blocked[:, None])
        if len(kk):
            fwd = inside_wedge(env, ww, b[sel][kk], strict=False)
            back = inside_wedge(env, ww, a[sel][kk], strict=False)
            bad = np.zeros(len(sel), dtype=bool)
            np.logical_or.at(bad, kk, ~(fwd & back))
            blocked |= bad
        ok[sel] = ~blocked
    return ok


def partition(env: Environment) -> Partition:
    """Partition the boundary at visibility events (paper Algorithm 1), holes included.

    Parameters
    ----------
    env : Environment

    Returns
    -------
    Partition
        The segments of P' in boundary order; a convex polygon gets no new vertex.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> partition(load_environment("square")).n_segments
    4
    """
    return _partition(env, _visible_pairs)


def _partition(env: Environment, visible_pairs) -> Partition:
    """:func:`partition` with a chosen vertex-pair visibility test (``_visible_pairs`` or the
    all-pairs oracle ``_visible_pairs_all``, for tests and the benchmark's comparison)."""
    return partition_from_cuts(env, *_event_cuts(env, visible_pairs))


def _event_cuts(env: Environment, visible_pairs) -> tuple[np.ndarray, np.ndarray]:
    """The new vertices of Algorithm 1 as (edge, arc length) pairs, in no order: where the
    rays through visible reflex vertex pairs next meet the boundary, inside an edge."""
    n = env.n_edges
    reflex = np.nonzero(env.reflex())[0]
    tol = env.tolerance
    cuts = [np.empty(0, dtype=np.int64)], [np.empty(0)]  # (edge, arc length) of new points
    if len(reflex):
        r = np.repeat(reflex, n)
        v = np.tile(np.arange(n), len(reflex))
        keep = r != v
        r, v = r[keep], v[keep]
        vis = visible_pairs(env, r, v)
        r, v = r[vis], v[vis]
        cont = inside_wedge(env, r, env.vertices[v], strict=True, away=True)
        r, v = r[cont], v[cont]
        d = env.vertices[r] - env.vertices[v]
        if len(r):
            # The ray starts at r: its two incident edges are touched at distance 0, which
            # ray_shoot ignores (hits closer than tol).
            hits = ray_shoot(env.edge_start, env.edge_end, env.vertices[r], d,
                             next_index=env.edge_next, tol=tol)
            got = hits.segment >= 0
            e, s = hits.segment[got], hits.position[got]
            inner = (s > tol) & (s < env.edge_length[e] - tol)
            cuts[0].append(e[inner])
            cuts[1].append(s[inner])
    return np.concatenate(cuts[0]), np.concatenate(cuts[1])


def partition_from_cuts(env: Environment, cut_edge, cut_offset) -> Partition:
    """The partition of ``env`` with new vertices at arc lengths ``cut_offset`` of edges
    ``cut_edge`` (in any order, each more than the tolerance inside its edge; cuts closer
    than the tolerance are merged), laid out as :func:`partition` lays out its own: the same
    bits from the same cuts. A stored graph's partition is rebuilt from its cuts
    (:mod:`synth.cache`), not recomputed. A cut off its edge is an InvalidQueryError.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> part = partition_from_cuts(env, np.array([0]), np.array([25.0]))
    >>> part.n_segments, part.seg_offset.tolist()
    (5, [0.0, 25.0, 0.0, 0.0, 0.0])
    """
    n = env.n_edges
    tol = env.tolerance
    ce = np.asarray(cut_edge, dtype=np.int64)
    cs = np.asarray(cut_offset, dtype=float)
    if ce.shape != cs.shape or ce.ndim != 1:
        raise InvalidQueryError(f"cuts: {ce.shape} edges for {cs.shape} offsets")
    if len(ce):
        on = (ce >= 0) & (ce < n)
        inside = np.zeros(len(ce), dtype=bool)
        inside[on] = (cs[on] > tol) & (cs[on] < env.edge_length[ce[on]] - tol)
        if not inside.all():
            k = int(np.flatnonzero(~inside)[0])
            raise InvalidQueryError(f"cut {k} (edge {int(ce[k])}, offset {float(cs[k])!r}) is not "
                                    f"inside an edge of {env.name or 'the environment'} by "
                                    f"more than the tolerance")
    by_edge = np.argsort(ce, kind="stable")      # each edge's cuts, a run (sorted below)
    bounds = np.searchsorted(ce[by_edge], np.arange(n + 1))
    cs = cs[by_edge]
    starts, ends, edge_of, offs, ins = [], [], [], [], []
    inserted = []
    for k in range(n):  # one pass over edges to lay out segments in boundary order
        s = np.sort(cs[bounds[k] : bounds[k + 1]])
        if len(s):
            # merge cuts closer than the tolerance (several rays hitting one point)
            s = s[np.concatenate([[True], np.diff(s) > tol])]
        ln = env.edge_length[k]
        knots = np.concatenate([[0.0], s, [ln]])
        p0, p1 = env.edge_start[k], env.edge_end[k]
        pts = p0 + (p1 - p0) * (knots / ln)[:, None]
        pts[-1] = p1  # exact original vertices at both ends
        starts.append(pts[:-1])
        ends.append(pts[1:])
        edge_of.append(np.full(len(knots) - 1, k))
        offs.append(knots[:-1])
        ins.append(np.arange(len(knots) - 1) > 0)
        inserted.append(pts[1:-1])
    seg_start = np.concatenate(starts)
    seg_end = np.concatenate(ends)
    seg_edge = np.concatenate(edge_of)
    m = len(seg_start)
    ring = env.edge_ring[seg_edge]
    idx = np.arange(m)
    nxt = idx + 1
    prv = idx - 1
    for g in range(len(env.rings)):
        ids = np.nonzero(ring == g)[0]
        nxt[ids[-1]] = ids[0]
        prv[ids[0]] = ids[-1]
    length = np.hypot(*(seg_end - seg_start).T)
    log.debug("partition: %d edges, %d cuts, %d segments", n, len(ce), m)
    return Partition(
        env=env,
        seg_start=readonly(seg_start),
        seg_end=readonly(seg_end),
        seg_length=readonly(length),
        seg_edge=readonly(seg_edge, np.int64),
        seg_offset=readonly(np.concatenate(offs)),
        seg_ring=readonly(ring, np.int64),
        seg_next=readonly(nxt, np.int64),
        seg_prev=readonly(prv, np.int64),
        inserted=readonly(np.concatenate(inserted) if inserted else np.empty((0, 2))),
        start_inserted=readonly(np.concatenate(ins), bool),
    )
