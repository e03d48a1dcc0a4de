"""Navigation queries: guaranteed plans from a start set to a goal set (paper §7.1, Def. 14).

A plan is a walk S -> v_1 -> ... -> v_{L-1} -> G of L >= 1 stages through the safe bounce
graph; stage k uses an action interval with which *every* robot anywhere in its source lands
in its target. Intermediate sources are whole segments (the paper's safe planning); the first
stage starts from the start set S and the last ends in the goal set G, each a segment, a
sub-interval of a segment or a whole original edge (:class:`BoundarySet`). For sets that are
not whole segments the first and last stages' intervals are the exact safe sets of DESIGN §3
(:func:`synth.safety.safe_intervals`), which may be wider than, or exist where, the
whole-segment ones do not.

Every objective is exact over this model within ``max_bounces`` = k stages:

- ``fewest``: fewest stages (breadth-first by layers); ties broken by the wider narrowest
  interval (a bottleneck recursion within the layer).
- ``constant``: one action interval used at every stage (Algorithm 2,
  SAFECONSTANTFIXEDNAVIGATE), the widest such; the search runs over (segment, interval)
  states and keeps, per segment, only intervals not contained in one found with as few or
  fewer stages, which loses nothing because intersecting can only shrink an interval.
- ``widest``: maximise the narrowest interval (max-min width), by the bottleneck recursion
  over the number of stages; ties broken by fewer stages.
- ``total-width``: maximise the sum of interval widths over plans of at most k stages that
  visit no segment twice (an exact branch and bound over simple walks; ``revisits=True``
  allows walks that revisit, where a wide loop adds width every lap, so that optimum usually
  uses all k stages); ties broken by fewer stages.
- ``min_width`` W (any objective): only stages at least W wide.

An arc carrying several intervals (homotopy classes around holes) offers each as an
alternative. The graph is read, never copied: its arcs are gathered once into arrays cached
per graph (:func:`arc_table`), and the pieces a query adds (first and last stages of sets
that are not whole segments) are cached per set.
"""

from __future__ import annotations

import logging
import math
import time
import weakref
from dataclasses import dataclass

import networkx as nx
import numpy as np

from synth import _native
from synth.certify import certify_plan
from synth.clearance import end_corners, inset
from synth.errors import InvalidQueryError
from synth.geometry import readonly
from synth.graph import INTERVALS, neighbour_counts, small_pages
from synth.partitioning import Partition
from synth.plan import Plan, Stage
from synth.safety import safe_interval_table, safe_intervals
from synth.sets import ResolvedSet, resolve_set
from synth.status import Status, timings
from synth.tolerance import MIN_INCIDENCE

__all__ = ["OBJECTIVES", "ArcTable", "arc_table",
           "plan_navigation"]

log = logging.getLogger(__name__)

#: Objectives :func:`plan_navigation` accepts.
OBJECTIVES = ("fewest", "constant", "widest", "total-width")

_NEG = -np.inf
#: Objective values closer than this (radians) are ties, decided by fewer stages.
_TIE = 1e-9


# --------------------------------------------------------------------------- arc arrays
@dataclass(frozen=True, eq=False)
class ArcTable:
    """The safe arcs of a bounce graph as arrays, one row per (arc, interval) alternative.

    Rows are sorted by source; ``offsets[u]:offsets[u+1]`` are the rows leaving segment u.

    Attributes
    ----------
    u, v : (E,) int
    lo, hi, width : (E,) float
    offsets : (m + 1,) int
    m : int
        Number of segments.
    """

    u: np.ndarray
    v: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    width: np.ndarray
    offsets: np.ndarray
    m: int


_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SET_CACHE_SIZE = 4096


def arc_table(G: nx.DiGraph) -> ArcTable:
    """The safe arcs of ``G`` as arrays (gathered once per graph, then cached).

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> t = arc_table(bounce_graph(load_environment("two_rooms")))
    >>> len(t.u), t.m
    (130, 27)
    """
    entry = _TABLES.get(G)
    if entry is not None and entry[0] == (G.number_of_nodes(), G.number_of_edges()):
        return entry[1]
    rows = getattr(G, "_safe_rows", None)    # gathered by the graph's assembly
    u, v, lo, hi = rows if rows is not None else _walk_rows(G)
    m = G.number_of_nodes()
    table = ArcTable(
        u=readonly(u, np.int64), v=readonly(v, np.int64), lo=readonly(lo, float),
        hi=readonly(hi, float), width=readonly(hi - lo, float),
        offsets=readonly(np.searchsorted(u, np.arange(m + 1)), np.int64), m=m,
    )
    # The set cache lives beside the table: both die with the graph.
    _TABLES[G] = ((G.number_of_nodes(), G.number_of_edges()), table, {})
    return table


def _walk_rows(G: nx.DiGraph) -> tuple:
    """The (arc, interval) rows of any graph, by walking its arcs, sorted by arc."""
    rows = [(a, b, lo, hi) for a, b, ivs in G.edges(data=INTERVALS, default=())
            for lo, hi in ivs]
    arr = np.array(rows, dtype=float).reshape(-1, 4)
    arr = arr[np.lexsort((arr[:, 1], arr[:, 0]))]
    return (arr[:, 0].astype(np.int64), arr[:, 1].astype(np.int64), arr[:, 2].copy(),
            arr[:, 3].copy())


def _set_cache(G) -> dict:
    arc_table(G)
    return _TABLES[G][2]


@dataclass(frozen=True, eq=False)
class _Block:
    """A group of arcs of the search (graph rows or query rows), sorted by source."""

    u: np.ndarray
    v: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    width: np.ndarray
    ids: np.ndarray        # global arc ids
    offsets: np.ndarray    # CSR over nodes 0..m+1

    @classmethod
    def make(cls, u, v, lo, hi, first_id: int, n_nodes: int) -> _Block:
        u = np.asarray(u, dtype=np.int64)
        order = np.argsort(u, kind="stable")
        u = u[order]
        lo = np.asarray(lo, float)[order]
        hi = np.asarray(hi, float)[order]
        return cls(u, np.asarray(v, dtype=np.int64)[order], lo, hi, hi - lo,
                   first_id + np.arange(len(u)), np.searchsorted(u, np.arange(n_nodes + 1)))

    def clip(self, angle: float, n_nodes: int) -> _Block:
        """Every interval cut to [angle, π − angle] (a sub-interval of a safe one is safe);
        arcs left empty are dropped."""
        if _native.AVAILABLE:   # one pass, no (arcs,) temporaries: the same arrays
            u, v, lo, hi, width, ids = _native.clip_block(self.u, self.v, self.lo, self.hi,
                                                          self.ids, angle, math.pi - angle)
            return _Block(u, v, lo, hi, width, ids, np.searchsorted(u, np.arange(n_nodes + 1)))
        lo, hi = np.maximum(self.lo, angle), np.minimum(self.hi, math.pi - angle)
        keep = hi > lo
        u = self.u[keep]
        return _Block(u, self.v[keep], lo[keep], hi[keep], (hi - lo)[keep], self.ids[keep],
                      np.searchsorted(u, np.arange(n_nodes + 1)))

    def select(self, keep: np.ndarray, n_nodes: int) -> _Block:
        if keep.all():
            return self
        u = self.u[keep]
        return _Block(u, self.v[keep], self.lo[keep], self.hi[keep], self.width[keep],
                      self.ids[keep], np.searchsorted(u, np.arange(n_nodes + 1)))


#: Prune and mark the first and last stages' candidates from the graph (:func:`_covered`);
#: False: every successor of a start segment (predecessor of a goal segment) is a candidate
#: and its visibility is tested (the tests' reference).
_PRUNE = True


def _landable(part: Partition, ids: list[int]) -> list[int]:
    """The segments of ``ids`` that a stage can land in: all without a clearance; with a
    clearance D those longer than 2 D (every stage lands at least D inside its target:
    :func:`synth.clearance.inset`, as the beam test and the graph's cull use it)."""
    D = part.env.clearance
    if D <= 0 or not ids:
        return ids
    seg = part.piece(np.asarray(ids, dtype=np.int64))
    a, b = inset(seg.lo, seg.hi, D)
    return np.asarray(ids)[a < b].tolist()


def _leaving(part: Partition, i: int):
    """Where a stage after the first leaves segment i from: the segment, less the clearance
    D at both ends (the last stage, as the graph's arcs and :func:`synth.certify.certify_plan`
    take it; the beam test is not monotone in its source at a clearance, since the source's
    own end vertices are not obstacles to it: a whole segment can pass where the part a
    robot can be in fails)."""
    e, lo, hi = part.piece(i)
    D = part.env.clearance
    return (e, lo, hi) if D <= 0 else (e, *inset(lo, hi, D))


def _covered(part: Partition, R: ResolvedSet) -> tuple[list[int], list[int]]:
    """The segments of set R that R overlaps by more than the length tolerance, and those it
    holds whole (up to the tolerance)."""
    seg = part.piece(np.asarray(R.segments, dtype=np.int64))
    _e, a, b = R.piece
    tol = part.env.tolerance
    over = np.minimum(seg.hi, b) - np.maximum(seg.lo, a)
    whole = (seg.lo >= a - tol) & (seg.hi <= b + tol)
    ids = np.asarray(R.segments)
    return ids[over > tol].tolist(), ids[whole].tolist()


def query_rows(G, part: Partition, S: ResolvedSet, T: ResolvedSet):
    """First-stage, last-stage and direct rows for sets that are not whole segments.

    Returns a list of (u, v, lo, hi) with S = m and G = m + 1 as virtual nodes. Rows that the
    graph holds (whole-segment sets) are taken from the arc table, not recomputed.

    The graph narrows the first and last stages' candidates (``_PRUNE``). An action safe
    from all of S lands every point of S on the target j, so every segment that S overlaps
    by a positive length sees j (Def. 5): the candidates are the targets every such segment
    has an arc to, not those any has. And a target seen from a segment that S holds whole is
    seen from S: its visibility test is skipped (:func:`synth.safety.safe_interval_table`'s
    ``visible``), as is the last stage's from a source with an arc to a segment that T holds
    whole. The candidates' intervals are computed and certified as before.

    With a clearance D the first stage's targets and the last stage's sources are the
    segments a stage can land in (:func:`_landable`): no other target has a safe interval,
    and no plan reaches another source (a start set is never a whole segment then:
    :func:`synth.sets.resolve_set`); the last stage leaves from D inside its segment
    (:func:`_leaving`), where the stage before it landed.
    """
    table = arc_table(G)
    m = table.m
    SN, GN = m, m + 1
    cache = _set_cache(G)
    env = part.env

    def first_rows():
        if S.whole_segment is not None:
            a, b = table.offsets[S.whole_segment], table.offsets[S.whole_segment + 1]
            return [(SN, int(v), lo, hi) for v, lo, hi in
                    zip(table.v[a:b], table.lo[a:b], table.hi[a:b], strict=True)]
        key = ("first", *S.piece)
        if key not in cache:
            inner, whole = _covered(part, S) if _PRUNE else ([], [])
            if inner:   # the targets every segment S overlaps sees
                cand = np.flatnonzero(neighbour_counts(G, inner) == len(inner))
            else:
                cand = np.flatnonzero(neighbour_counts(G, S.segments) > 0)
            cand = _landable(part, cand.tolist())
            seen = neighbour_counts(G, whole) > 0
            ivs = safe_interval_table(env, [S.piece] * len(cand), [part.piece(j) for j in cand],
                                      visible=seen[cand])
            _store(cache, key, [(j, lo, hi) for j, iv in zip(cand, ivs, strict=True)
                                for lo, hi in iv])
        return [(SN, j, lo, hi) for j, lo, hi in cache[key]]

    def last_rows():
        if T.whole_segment is not None:
            sel = np.nonzero(table.v == T.whole_segment)[0]
            return [(int(table.u[r]), GN, float(table.lo[r]), float(table.hi[r])) for r in sel]
        key = ("last", *T.piece)
        if key not in cache:
            cand = _landable(part, np.flatnonzero(
                neighbour_counts(G, T.segments, "predecessors") > 0).tolist())
            whole = _covered(part, T)[1] if _PRUNE else []
            seen = neighbour_counts(G, whole, "predecessors") > 0
            ivs = safe_interval_table(env, [_leaving(part, i) for i in cand],
                                      [T.piece] * len(cand), visible=seen[cand])
            _store(cache, key, [(i, lo, hi) for i, iv in zip(cand, ivs, strict=True)
                                for lo, hi in iv])
        return [(i, GN, lo, hi) for i, lo, hi in cache[key]]

    first, last = first_rows(), last_rows()
    if S.whole_segment is not None:
        direct = [(SN, GN, lo, hi) for i, _, lo, hi in last if i == S.whole_segment]
    elif T.whole_segment is not None:
        direct = [(SN, GN, lo, hi) for _, j, lo, hi in first if j == T.whole_segment]
    else:
        key = ("direct", *S.piece, *T.piece)
        if key not in cache:
            _store(cache, key, list(safe_intervals(env, S.piece, T.piece)))
        direct = [(SN, GN, lo, hi) for lo, hi in cache[key]]
    return first + last + direct


def _store(cache: dict, key, rows) -> None:
    if len(cache) >= _SET_CACHE_SIZE:
        cache.pop(next(iter(cache)))  # oldest first: a bounded cache, not a memory leak
    cache[key] = rows


# --------------------------------------------------------------------------- searches
def _blocks(G, part, S, T, min_width):
    table = arc_table(G)
    n = table.m + 2
    graph = _Block(table.u, table.v, table.lo, table.hi, table.width,
                   np.arange(len(table.u)), np.append(table.offsets,
                                                      [len(table.u)] * 2))
    rows = query_rows(G, part, S, T)
    arr = np.array(rows, dtype=float).reshape(-1, 4)
    query = _Block.make(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], len(table.u), n)
    blocks = [graph, query]
    if min_width > 0:
        blocks = [b.select(b.width >= min_width, n) for b in blocks]
    return blocks, n


def _arc(blocks, aid: int):
    """(u, v, lo, hi) of a global arc id."""
    for b in blocks:
        k = np.searchsorted(b.ids, aid)
        if k < len(b.ids) and b.ids[k] == aid:
            return int(b.u[k]), int(b.v[k]), float(b.lo[k]), float(b.hi[k])
    raise AssertionError(f"arc {aid} not found")  # pragma: no cover - internal invariant


def _layers(blocks, n, src, k, combine, init):
    """Best value of walks with exactly L arcs from ``src`` to every node, L = 0..k.

    ``combine(value_at_u, width)`` is min (bottleneck) or + (sum); the best is the max.
    Returns values (k+1, n) and parents (k+1, n) (global arc ids, -1 for none).
    """
    val = np.full((k + 1, n), _NEG)
    par = np.full((k + 1, n), -1, dtype=np.int64)
    val[0, src] = init
    big = np.iinfo(np.int64).max
    mode = {_bottleneck: 0, _sum: 1}.get(combine) if _native.AVAILABLE else None
    for L in range(1, k + 1):
        prev = val[L - 1]
        cur = val[L]
        if mode is not None:
            # The compiled loop: the same values and the same smallest ids, without the
            # (arcs,) temporaries (3 s a plan on the warehouse's 8.4M safe arcs).
            best = np.full(n, big, dtype=np.int64)
            for b in blocks:
                _native.layer_step(mode, b.u, b.v, b.width, b.ids, prev, cur, best)
            if not np.isfinite(cur).any():
                break
            par[L] = np.where(best == big, -1, best)
            continue
        cands = []
        for b in blocks:
            c = combine(prev[b.u], b.width)
            live = np.isfinite(c)
            c, v, ids = c[live], b.v[live], b.ids[live]
            np.maximum.at(cur, v, c)
            cands.append((c, v, ids))
        if not np.isfinite(cur).any():
            break
        best = np.full(n, big, dtype=np.int64)
        for c, v, ids in cands:
            hit = c == cur[v]
            np.minimum.at(best, v[hit], ids[hit])  # smallest arc id: deterministic ties
        par[L] = np.where(best == big, -1, best)
    return val, par


def _walk(blocks, par, goal, L):
    arcs = []
    node = goal
    for layer in range(L, 0, -1):
        u, v, lo, hi = _arc(blocks, int(par[layer, node]))
        arcs.append((u, v, lo, hi))
        node = u
    return arcs[::-1]


def _bottleneck(a, w):
    return np.minimum(a, w)


def _sum(a, w):
    return a + w


def _search_layers(blocks, n, objective, k):
    SN, GN = n - 2, n - 1
    if objective == "total-width":
        val, par = _layers(blocks, n, SN, k, _sum, 0.0)
    else:
        val, par = _layers(blocks, n, SN, k, _bottleneck, np.inf)
    goal = val[1:, GN]
    if not np.isfinite(goal).any():
        return None
    if objective == "fewest":
        # The bottleneck recursion already picked the widest walk of each length.
        L = int(np.argmax(np.isfinite(goal))) + 1
    else:
        # Fewest stages among ties; widths equal to rounding (two arcs bounded by the same
        # angle, say) count as ties, so a longer walk must be wider by more than _TIE.
        L = int(np.argmax(goal >= goal.max() - _TIE)) + 1
    arcs = _walk(blocks, par, GN, L)
    value = float(L) if objective == "fewest" else float(goal[L - 1])
    return arcs, value


#: Node expansions after which the simple-path total-width search stops (it then returns the
#: best plan found, status ``feasible``: not proven optimal).
SIMPLE_SEARCH_CAP = 200_000


def _search_simple_total(blocks, n, k, forbidden: frozenset):
    """Maximise the sum of widths over *simple* walks S -> G of at most k stages.

    No segment is visited twice, and no intermediate stage lands on a segment of
    ``forbidden`` (the start and goal sets' segments). Longest simple path is NP-hard in
    general, so this is a depth-first branch and bound: the bound at a node with r stages
    left is the best *walk* sum from it to G in at most r stages (a relaxation, so the bound
    never cuts the optimum), and children are tried best bound first. Returns
    ``(arcs, value, proven)`` or None; ``proven`` is False when :data:`SIMPLE_SEARCH_CAP`
    expansions did not finish the search.
    """
    SN, GN = n - 2, n - 1
    u = np.concatenate([b.u for b in blocks])
    v = np.concatenate([b.v for b in blocks])
    w = np.concatenate([b.width for b in blocks])
    ids = np.concatenate([b.ids for b in blocks])
    # back[r, x]: best walk sum from x to G with at most r arcs.
    back = np.full((k + 1, n), _NEG)
    back[0, GN] = 0.0
    for r in range(1, k + 1):
        cur = back[r - 1].copy()
        np.maximum.at(cur, u, w + back[r - 1][v])
        back[r] = cur
    if not np.isfinite(back[k, SN]):
        return None
    order = np.lexsort((-w, u))
    u, v, w, ids = u[order], v[order], w[order], ids[order]
    offs = np.searchsorted(u, np.arange(n + 1))
    best = {"value": _NEG, "arcs": None, "len": 0}
    expansions = 0
    visited = set(forbidden)

    def dfs(node, depth, total, path):
        nonlocal expansions
        expansions += 1
        if expansions > SIMPLE_SEARCH_CAP:
            return False
        a, b = offs[node], offs[node + 1]
        left = k - depth - 1
        cand = []
        for j in range(a, b):
            x = int(v[j])
            if x == GN:
                val = total + float(w[j])
                if val > best["value"] + _TIE or (val > best["value"] - _TIE
                                                  and depth + 1 < best["len"]):
                    best.update(value=val, arcs=(*path, int(ids[j])), len=depth + 1)
                continue
            if left <= 0 or x in visited:
                continue
            bound = total + float(w[j]) + back[left, x]
            if bound > best["value"] + _TIE:
                cand.append((bound, j))
        cand.sort(reverse=True)
        for bound, j in cand:
            if bound <= best["value"] + _TIE:
                break
            x = int(v[j])
            visited.add(x)
            ok = dfs(x, depth + 1, total + float(w[j]), (*path, int(ids[j])))
            visited.discard(x)
            if not ok:
                return False
        return True

    proven = dfs(SN, 0, 0.0, ())
    if best["arcs"] is None:
        return None
    return [_arc(blocks, a) for a in best["arcs"]], float(best["value"]), proven


def _expand(frontier_nodes, b: _Block):
    """All (frontier index, row of b) pairs with the row leaving the frontier's node."""
    a = b.offsets[frontier_nodes]
    cnt = b.offsets[frontier_nodes + 1] - a
    tot = int(cnt.sum())
    if tot == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    fi = np.repeat(np.arange(len(frontier_nodes)), cnt)
    first = np.repeat(np.cumsum(cnt) - cnt, cnt)
    rows = np.repeat(a, cnt) + (np.arange(tot) - first)
    return fi, rows


def _search_constant(blocks, n, k, min_width):
    """Widest single interval usable at every stage of a walk S -> G of <= k stages.

    States (node, lo, hi) per layer; a new state is dropped when an earlier or equal-layer
    state at the same node contains its interval (it can only do worse from there).
    """
    SN, GN = n - 2, n - 1
    eps = max(min_width, 0.0)
    node = np.array([SN], np.int64)
    lo = np.array([0.0])
    hi = np.array([math.pi])
    layer = np.array([0], np.int64)
    parent = np.array([-1], np.int64)
    arc = np.array([-1], np.int64)
    frontier = np.array([0], np.int64)
    for L in range(1, k + 1):
        fnode = node[frontier]
        new = []
        for b in blocks:
            fi, rows = _expand(fnode, b)
            if len(fi) == 0:
                continue
            st = frontier[fi]
            nlo = np.maximum(lo[st], b.lo[rows])
            nhi = np.minimum(hi[st], b.hi[rows])
            ok = (nhi > nlo) & (nhi - nlo >= eps)
            new.append((b.v[rows][ok], nlo[ok], nhi[ok], st[ok], b.ids[rows][ok]))
        if not new:
            break
        nv = np.concatenate([x[0] for x in new])
        nlo = np.concatenate([x[1] for x in new])
        nhi = np.concatenate([x[2] for x in new])
        nst = np.concatenate([x[3] for x in new])
        nid = np.concatenate([x[4] for x in new])
        if len(nv) == 0:
            break
        # Dominance: sort all states (old first on ties) by node, lo ascending, hi descending;
        # a state is dominated when an earlier one at its node reaches at least its hi.
        all_node = np.concatenate([node, nv])
        all_lo = np.concatenate([lo, nlo])
        all_hi = np.concatenate([hi, nhi])
        is_new = np.concatenate([np.zeros(len(node), bool), np.ones(len(nv), bool)])
        order = np.lexsort((is_new, -all_hi, all_lo, all_node))
        key = all_node[order] * 10.0 + all_hi[order]     # hi < 10: groups never mix
        run = np.maximum.accumulate(key)
        prev = np.concatenate([[-np.inf], run[:-1]])
        dominated = np.zeros(len(order), bool)
        dominated[order] = prev >= key
        keep_new = ~dominated[len(node):]
        if not keep_new.any():
            break
        base = len(node)
        node = np.concatenate([node, nv[keep_new]])
        lo = np.concatenate([lo, nlo[keep_new]])
        hi = np.concatenate([hi, nhi[keep_new]])
        layer = np.concatenate([layer, np.full(int(keep_new.sum()), L)])
        parent = np.concatenate([parent, nst[keep_new]])
        arc = np.concatenate([arc, nid[keep_new]])
        added = base + np.arange(int(keep_new.sum()))
        frontier = added[node[added] != GN]   # the goal is absorbing
        if len(frontier) == 0:
            break
    at_goal = np.nonzero(node == GN)[0]
    if len(at_goal) == 0:
        return None
    w = hi[at_goal] - lo[at_goal]
    near = at_goal[w >= w.max() - _TIE]
    best = near[np.lexsort((near, layer[near]))[0]]
    iv = (float(lo[best]), float(hi[best]))
    arcs = []
    s = best
    while parent[s] >= 0:
        u, v, _, _ = _arc(blocks, int(arc[s]))
        arcs.append((u, v, *iv))
        s = parent[s]
    return arcs[::-1], iv[1] - iv[0]


def _fewest_unbounded(blocks, n) -> int | None:
    """Fewest stages S -> G with no bound on their number (breadth-first over nodes)."""
    SN, GN = n - 2, n - 1
    seen = np.zeros(n, bool)
    seen[SN] = True
    frontier = np.array([SN])
    L = 0
    while len(frontier):
        L += 1
        nxt = []
        for b in blocks:
            _, rows = _expand(frontier, b)
            nxt.append(b.v[rows])
        nodes = np.unique(np.concatenate(nxt)) if nxt else np.zeros(0, np.int64)
        if GN in nodes:
            return L
        nodes = nodes[~seen[nodes]]
        seen[nodes] = True
        frontier = nodes
    return None


def _corner_clause(env, piece) -> str:
    """At a clearance: the corners under the ends of a start piece where the wall turns
    away, which no beam from it may head towards (:func:`synth.clearance.end_corners`), as a
    clause of the infeasible reason ("" when there are none)."""
    e = int(piece[0])
    at_b, at_a = end_corners(env, [e], [float(piece[1])], [float(piece[2])], env.tolerance)
    ends = [f"({c[0]:g}, {c[1]:g})" for at, c in ((at_b[0], env.edge_end[e]),
                                                   (at_a[0], env.edge_start[e])) if at]
    if not ends:
        return ""
    return (f"; at the clearance {env.clearance:g} no beam from S heads towards its corner"
            f"{'s' if len(ends) > 1 else ''} at {' and '.join(ends)}, where the wall turns "
            "away (robots there would skim past it)")


def _infeasible_reason(blocks_all, blocks_w, n, objective, k, min_width, S: ResolvedSet,
                       T: ResolvedSet, env) -> str:
    clearance = env.clearance
    if _fewest_unbounded(blocks_all, n) is None:
        SN, GN = n - 2, n - 1

        def span(R: ResolvedSet, more: str = "") -> str:
            return f" ({len(R.segments)} segments of P'{more})" if len(R.segments) > 1 else ""
        # A set is one piece: a stage from S must land on one segment from every point of S,
        # and the last must land inside T from a whole segment. Say which end fails.
        if not any(b.offsets[SN + 1] > b.offsets[SN] for b in blocks_all):
            return ("no strategy: no action is safe from all of S"
                    + span(S, "; a part of it may have one")
                    + (_corner_clause(env, S.piece) if clearance > 0 else ""))
        if not any((b.v == GN).any() for b in blocks_all):
            if clearance > 0 and T.piece.length <= 2 * clearance:
                return (f"no strategy: G is {T.piece.length:g} long, not longer than twice "
                        f"the clearance {clearance:g}: no beam lands that far inside it")
            return "no strategy: no safe stage from a whole segment lands inside G" + span(T)
        return "no strategy: goal not reachable by safe arcs from S"
    L = _fewest_unbounded(blocks_w, n)
    if L is None:
        return f"no strategy: no stage at least {min_width:g} rad wide"
    if objective == "constant":
        if min_width > 0 and _search_constant(blocks_all, n, k, 0.0) is not None:
            return (f"no strategy: no constant interval at least {min_width:g} rad wide "
                    f"within {k} bounces")
        return f"no strategy: no constant interval reaches the goal within {k} bounces"
    if L > k:
        wide = f" with stages at least {min_width:g} rad wide" if min_width > 0 else ""
        return f"no strategy: goal not within {k} bounces{wide} (the fewest needs {L})"
    return "no strategy"  # pragma: no cover - a plan within k exists when L <= k


# --------------------------------------------------------------------------- the query
def _wide(blocks, n, min_width):
    """Only the arcs at least ``min_width`` wide."""
    return [b.select(b.width >= min_width, n) for b in blocks] if min_width > 0 else blocks


def _search(blocks, n, objective, k, min_width, simple: frozenset | None = None):
    """The optimum of ``objective`` over all arcs (narrow ones dropped here), or None.

    Returns ``(arcs, value, proven)``. ``simple`` (total-width only): the segments a
    simple walk may not use as intermediate stops; None allows walks that revisit.
    """
    blocks = _wide(blocks, n, min_width)
    if objective == "total-width" and simple is not None:
        return _search_simple_total(blocks, n, k, simple)
    found = (_search_constant(blocks, n, k, min_width) if objective == "constant"
             else _search_layers(blocks, n, objective, k))
    return None if found is None else (*found, True)


def check_options(max_bounces, min_width, min_incidence: float = 0.0) -> None:
    """Validate the options every navigation query shares (bounce bound, minimum width,
    grazing margin)."""
    if not isinstance(max_bounces, (int, np.integer)) or max_bounces < 1:
        raise InvalidQueryError(f"max_bounces must be a positive integer, got {max_bounces!r}")
    if not (isinstance(min_width, (int, float)) and math.isfinite(min_width)
            and 0.0 <= min_width < math.pi):
        raise InvalidQueryError(f"min_width must be in [0, pi) radians, got {min_width!r}")
    if not (isinstance(min_incidence, (int, float)) and math.isfinite(min_incidence)
            and 0.0 <= min_incidence < 0.5 * math.pi):
        raise InvalidQueryError(f"min_incidence must be in [0, pi/2) radians, got "
                                f"{min_incidence!r}")


@small_pages()  # the first query on a big graph gathers its arc table (cf. bounce_graph)
def plan_navigation(G: nx.DiGraph, start, goal, *, objective: str = "fewest",
                    max_bounces: int = 10, min_width: float = 0.0,
                    min_incidence: float = MIN_INCIDENCE, revisits: bool = False) -> Plan:
    """The optimal guaranteed plan from ``start`` to ``goal`` for one objective.

    Parameters
    ----------
    G : networkx.DiGraph
        A bounce graph (:func:`synth.graph.bounce_graph`); read, never copied.
    start, goal : int, (segment, lo, hi), ("edge", e), str or BoundarySet
        A segment of P', a piece of one (arc lengths from its start vertex), or a whole
        original edge; strings as :meth:`BoundarySet.parse`.
    objective : {"fewest", "constant", "widest", "total-width"}
        See the module docstring; every one is exact over the safe graph.
    max_bounces : int
        k, the largest number of stages (bounces) a plan may have; at least 1.
    min_width : float
        W: only stages whose action interval is at least W radians wide.
    min_incidence : float
        A: no stage leaves within A radians of its wall: every interval is cut to
        [A, π − A] before the search. Default :data:`synth.tolerance.MIN_INCIDENCE`, the one
        grazing margin of every planner; 0 searches the safe intervals as certified (rounded
        inward by ``env.tolerances.rounding``), and a plan that then grazes says so in
        ``Plan.warnings``.
    revisits : bool
        ``total-width`` only: allow walks that visit a segment more than once (a wide loop
        then adds width every lap, which is rarely what a user wants). By default a plan's
        segments are distinct and no intermediate stage lands on the start or goal set.

    Returns
    -------
    Plan
        Status ``optimal`` with the stages, or ``infeasible`` with the reason. Every
        returned plan has been re-checked by :func:`synth.certify.certify_plan`; a plan that
        fails that check is returned with status ``solver_error``.

    Raises
    ------
    InvalidQueryError
        Unknown objective, bad bound, or a set that does not exist.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("two_rooms"))
    >>> p = plan_navigation(G, 0, 16)
    >>> p.path, [tuple(round(x, 4) for x in iv) for iv in p.intervals]
    ((0, 18, 9, 16), [(0.3906, 0.6435), (3.0073, 3.1316), (1.5494, 1.9696)])
    >>> f = plan_navigation(G, 13, 6)
    >>> w = plan_navigation(G, 13, 6, objective="widest")
    >>> f.path, w.path, round(f.narrowest_width, 4), round(w.narrowest_width, 4)
    ((13, 6), (13, 5, 6), 0.092, 0.4536)
    """
    t0 = time.perf_counter()
    if objective not in OBJECTIVES:
        raise InvalidQueryError(
            f"objective {objective!r} is not one of {', '.join(OBJECTIVES)}"
        )
    check_options(max_bounces, min_width, min_incidence)
    part: Partition = G.graph["partition"]
    S = resolve_set(part, start, "start")
    T = resolve_set(part, goal, "goal")
    k = int(max_bounces)
    uncut, n = _blocks(G, part, S, T, 0.0)
    blocks_all = uncut
    if min_incidence > 0:
        blocks_all = [b.clip(float(min_incidence), n) for b in uncut]
    simple = (None if revisits or objective != "total-width"
              else frozenset(S.record.segments) | frozenset(T.record.segments))
    t1 = time.perf_counter()
    found = _search(blocks_all, n, objective, k, min_width, simple)
    t2 = time.perf_counter()
    common = dict(environment=part.env, start=S.record, goal=T.record,
                  constant=objective == "constant", objective=objective,
                  max_bounces=k, min_width=float(min_width),
                  min_incidence=float(min_incidence))
    if found is None:
        reason = _infeasible_reason(blocks_all, _wide(blocks_all, n, min_width), n, objective,
                                    k, min_width, S, T, part.env)
        if min_incidence > 0 and _search(uncut, n, objective, k, min_width, simple) is not None:
            # Only worth saying when the cut is what made it infeasible.
            reason += (f" with every interval cut to [{min_incidence:g}, pi - "
                       f"{min_incidence:g}] (min_incidence); plans grazing a wall exist")
        t3 = time.perf_counter()
        return Plan(stages=(), value=None, status=Status.INFEASIBLE, reason=reason,
                    certified=False, timings=timings(prepare=t1 - t0, search=t2 - t1,
                                                     certify=0.0, total=t3 - t0), **common)
    arcs, value, proven = found
    stages = tuple(query_stage(part, S, T, u, v, (lo, hi), n - 2, n - 1)
                   for u, v, lo, hi in arcs)
    status = Status.OPTIMAL if proven else Status.FEASIBLE
    why = ("" if proven else f"the simple-walk search stopped after {SIMPLE_SEARCH_CAP} "
           "expansions: the best plan found, not proven optimal")
    plan = Plan(stages=stages, value=value, status=status, reason=why, certified=False,
                **common)
    failures = certify_plan(plan)
    t3 = time.perf_counter()
    times = timings(prepare=t1 - t0, search=t2 - t1, certify=t3 - t2, total=t3 - t0)
    if failures:
        log.error("plan %s -> %s (%s) failed its certificate: %s", S.record.segments,
                  T.record.segments, objective, "; ".join(failures))
        return Plan(stages=stages, value=value, status=Status.SOLVER_ERROR,
                    reason="certificate failed: " + "; ".join(failures), certified=False,
                    timings=times, **common)
    return Plan(stages=stages, value=value, status=status, reason=why, certified=True,
                timings=times, **common)


def query_stage(part: Partition, S: ResolvedSet, T: ResolvedSet, u: int, v: int, interval,
                SN: int, GN: int) -> Stage:
    """The plan stage of search arc ``u -> v`` with action ``interval``; the virtual nodes
    ``SN`` and ``GN`` stand for the start and goal sets (shared with :mod:`synth.rule_plans`)."""

    def ends(node):
        if node == SN:
            return S.record.segments, S.record.endpoints
        if node == GN:
            return T.record.segments, T.record.endpoints
        return (node,), (tuple(map(float, part.seg_start[node])),
                         tuple(map(float, part.seg_end[node])))

    (src, se), (dst, de) = ends(u), ends(v)
    return Stage(src, dst, se, de, (float(interval[0]), float(interval[1])))
