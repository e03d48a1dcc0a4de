"""Patrol requests and their candidate cycles in the safe graph (paper Def. 15).

A :class:`PatrolQuery` names original edges (or segments of P') to visit cyclically; it is
plain data. :func:`candidate_cycles` enumerates the closed walks of the safe graph whose
original edges follow the request (nodes coloured by edge; a walk may bounce on unrequested
edges in between when ``max_bounces`` allows), shortest first up to a cap, and
:func:`cycle_stages` gives a candidate's per-stage data for the optimiser. The planner that
solves them is :mod:`synth.patrol`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import networkx as nx
import numpy as np

from synth.errors import InvalidQueryError
from synth.graph import INTERVAL, PSI, safe_graph
from synth.optimize import DEFAULT_MARGIN, Stages
from synth.partitioning import Partition

__all__ = ["OBJECTIVES", "DEFAULT_RHOS", "PatrolQuery", "CandidateSet", "candidate_cycles",
           "cycle_stages"]

OBJECTIVES = ("width", "contraction", "tradeoff")

#: Budgets of the default tradeoff curve (contraction per lap).
DEFAULT_RHOS = (0.01, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)


# ----------------------------------------------------------------------------- query
@dataclass(frozen=True)
class PatrolQuery:
    """A patrol request: plain data, validated against a graph by :func:`plan_patrol`.

    Parameters
    ----------
    edges : sequence of int, optional
        Original edges to visit in this cyclic order (exactly one of ``edges``/``segments``).
    segments : sequence of int, optional
        Segments of P' to visit in this cyclic order.
    objective : {"width", "contraction", "tradeoff"}
        ``width``: widest narrowest interval with worst-case contraction per lap <= ``rho``;
        ``contraction``: least contraction per lap (with intervals of at least ``width``
        around the nominal headings); ``tradeoff``: best width for each budget in ``rhos``
        (the result's cycle is the one for ``rho``).
    rho : float
        Contraction budget per lap, in (0, 1).
    width : float
        Required interval width (radians) for the ``contraction`` objective; 0 = fixed angles.
    min_bounces, max_bounces : int, optional
        Bounds on the stages per lap. Default: exactly one bounce per requested wall; a larger
        ``max_bounces`` allows intermediate bounces on walls that are not requested.
    constant : bool
        One action interval serves every stage (a single mechanical bounce angle).
    epsilon : float, optional
        Position accuracy (model units) for the laps-to-ε counts; default 1e-3 of the first
        segment's length.
    cap : int
        Most candidate cycles enumerated (shortest first).
    rhos : sequence of float
        Budgets of the tradeoff curve.
    margin : float
        Headings stay inside [margin, π − margin].

    Examples
    --------
    >>> PatrolQuery(edges=[0, 1, 2]).sequence
    (0, 1, 2)
    """

    edges: tuple | None = None
    segments: tuple | None = None
    objective: str = "width"
    rho: float = 0.9
    width: float = 0.0
    min_bounces: int | None = None
    max_bounces: int | None = None
    constant: bool = False
    epsilon: float | None = None
    cap: int = 100
    rhos: tuple = DEFAULT_RHOS
    margin: float = DEFAULT_MARGIN

    def __post_init__(self) -> None:
        if (self.edges is None) == (self.segments is None):
            raise InvalidQueryError("patrol: give exactly one of edges or segments to visit")
        seq = self.edges if self.edges is not None else self.segments
        try:
            seq = tuple(int(v) for v in seq)
        except (TypeError, ValueError):
            raise InvalidQueryError(f"patrol: {seq!r} is not a sequence of integers") from None
        if not seq:
            raise InvalidQueryError("patrol: the sequence to visit is empty")
        object.__setattr__(self, "edges" if self.edges is not None else "segments", seq)
        if self.objective not in OBJECTIVES:
            raise InvalidQueryError(
                f"patrol: objective {self.objective!r} is not one of {', '.join(OBJECTIVES)}"
            )
        if not (0.0 < float(self.rho) < 1.0):
            raise InvalidQueryError(f"patrol: rho {self.rho!r} must lie in (0, 1)")
        rhos = tuple(float(r) for r in self.rhos)
        if not rhos or not all(0.0 < r < 1.0 for r in rhos):
            raise InvalidQueryError("patrol: every tradeoff budget in rhos must lie in (0, 1)")
        object.__setattr__(self, "rhos", tuple(sorted(rhos)))
        if not (0.0 <= float(self.width) < math.pi and math.isfinite(self.width)):
            raise InvalidQueryError(f"patrol: width {self.width!r} must be in [0, π)")
        if not (0.0 < float(self.margin) < 0.5):
            raise InvalidQueryError(f"patrol: margin {self.margin!r} must be in (0, 0.5) rad")
        if self.epsilon is not None and not (float(self.epsilon) > 0):
            raise InvalidQueryError(f"patrol: epsilon {self.epsilon!r} must be positive")
        if not isinstance(self.cap, (int, np.integer)) or self.cap < 1:
            raise InvalidQueryError(f"patrol: cap {self.cap!r} must be a positive integer")
        lo = len(seq) if self.min_bounces is None else int(self.min_bounces)
        hi = max(lo, len(seq)) if self.max_bounces is None else int(self.max_bounces)
        if lo < 1 or hi < lo:
            raise InvalidQueryError(
                f"patrol: bounces per lap must satisfy 1 <= min ({lo}) <= max ({hi})"
            )
        object.__setattr__(self, "min_bounces", max(lo, len(seq)))
        object.__setattr__(self, "max_bounces", hi)

    @property
    def sequence(self) -> tuple:
        return self.edges if self.edges is not None else self.segments

    @property
    def by_segment(self) -> bool:
        return self.segments is not None


# ------------------------------------------------------------------------ candidates
@dataclass(frozen=True)
class CandidateSet:
    """Candidate cycles of a request, shortest first.

    Attributes
    ----------
    cycles : tuple of tuple of int
        Segment cycles (first segment first; the last stage returns to it).
    cap : int
        Most cycles enumerated.
    truncated : bool
        True when the cap stopped the enumeration (longer or equally long cycles exist).
    reason : str
        Why there is no cycle, when there is none.
    """

    cycles: tuple
    cap: int
    truncated: bool
    reason: str = ""

    @property
    def count(self) -> int:
        return len(self.cycles)


def _allowed(part: Partition, query: PatrolQuery) -> list[np.ndarray]:
    if query.by_segment:
        return [np.array([part.check_segment(s)]) for s in query.segments]
    env = part.env
    for e in query.edges:
        env.check_edge(e)
    return [part.segments_of_edge(e) for e in query.edges]


def candidate_cycles(G: nx.DiGraph, query: PatrolQuery, *, safe_only: bool = True
                     ) -> CandidateSet:
    """Segment cycles of the safe graph that visit the requested walls in order.

    Nodes are coloured by their original edge (or are themselves, for a segment request).
    A cycle starts on a segment of the first requested wall, visits one segment of each
    requested wall in order and returns to its first segment; between requested walls it may
    bounce on walls that are not requested, as long as a lap has between ``min_bounces`` and
    ``max_bounces`` stages. Cycles are enumerated shortest first (ties in segment order) by a
    depth-first search pruned by the exact distance to closing the cycle.

    ``safe_only`` (default) walks the safe graph (arcs safe from their whole segment); False
    walks every visible arc, the candidates of invariant patrols (:mod:`synth.invariant`),
    whose stages need only be safe from a set of positions.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> G = bounce_graph(load_environment("square"))
    >>> candidate_cycles(G, PatrolQuery(edges=(0, 1, 2, 3))).cycles
    ((0, 1, 2, 3),)
    >>> candidate_cycles(G, PatrolQuery(edges=(0, 2), max_bounces=4)).cycles
    ((0, 1, 2, 1), (0, 1, 2, 3), (0, 3, 2, 1), (0, 3, 2, 3))
    """
    part: Partition = G.graph["partition"]
    S = safe_graph(G) if safe_only else G
    allowed = _allowed(part, query)
    k = len(allowed)
    seq = query.sequence
    for a in range(k):
        if seq[a] == seq[(a + 1) % k] and k > 1:
            what = "segment" if query.by_segment else "edge"
            return CandidateSet((), query.cap, False,
                                f"{what} {seq[a]} follows itself: a robot cannot bounce from a "
                                "wall to the same wall")
    if query.by_segment:
        requested = set(int(s) for s in query.segments)
        inter = np.array([s not in requested for s in range(part.n_segments)])
    else:
        inter = ~np.isin(part.seg_edge, np.array(seq))
    member = np.full((k, part.n_segments), False)
    for a, segs in enumerate(allowed):
        member[a, segs] = True
    succ = {v: sorted(S.successors(v)) for v in S.nodes}
    pred = {v: sorted(S.predecessors(v)) for v in S.nodes}
    use_inter = query.max_bounces > k

    def step(a, w, s0):
        """Automaton move onto segment w from index a: the new index, or None."""
        if a + 1 == k:
            if w == s0:
                return k  # the lap closes on its first segment
        elif member[a + 1, w]:
            return a + 1
        if use_inter and inter[w]:
            return a
        return None

    def closing_distance(s0):
        """Exact number of arcs from each state (v, a) to the closed lap: backward BFS."""
        dist = {(s0, k): 0}
        queue = deque([(s0, k)])
        while queue:
            w, b = queue.popleft()
            back = []
            if b == k:
                back.append(k - 1)
            elif b >= 1 and member[b, w]:
                back.append(b - 1)
            if b < k and use_inter and inter[w]:
                back.append(b)
            for a in back:
                for v in pred.get(w, ()):
                    if (v, a) not in dist:
                        dist[(v, a)] = dist[(w, b)] + 1
                        queue.append((v, a))
        return dist

    starts = [int(s) for s in allowed[0]]
    dists = {s0: closing_distance(s0) for s0 in starts}
    lengths = [d[(s0, 0)] for s0, d in dists.items() if (s0, 0) in d]
    cycles: list = []
    truncated = False
    if lengths:
        for length in range(max(query.min_bounces, min(lengths)), query.max_bounces + 1):
            for s0 in starts:
                d = dists[s0]
                if d.get((s0, 0), math.inf) > length:
                    continue
                _dfs(s0, k, length, succ, step, d, cycles, query.cap + 1)
            if len(cycles) > query.cap:
                truncated = True
                break
    cycles = cycles[: query.cap]
    result = tuple(cycles)
    reason = ""
    if not result:
        what = "segments" if query.by_segment else "edges"
        graph = "safe graph" if safe_only else "bounce graph"
        reason = (f"no cycle of the {graph} visits {what} "
                  f"{', '.join(map(str, seq))} in this order within {query.max_bounces} "
                  "bounces per lap")
        if not use_inter:
            # Name the first consecutive pair with no safe bounce at all: the usual culprit.
            for a in range(k):
                b = (a + 1) % k
                if not any(member[b, w] for v in allowed[a] for w in succ.get(int(v), ())):
                    one = what[:-1]
                    safe = "safe " if safe_only else ""
                    reason += (f": no {safe}bounce from {one} {seq[a]} to {one} {seq[b]}")
                    break
    return CandidateSet(result, query.cap, truncated, reason)


def _dfs(s0, k, length, succ, step, dist, out, cap):
    """Append to ``out`` the closed walks from (s0, 0) to (s0, k) of exactly ``length`` arcs,
    in lexicographic order, until ``out`` holds ``cap`` walks."""
    path = [s0]

    def rec(v, a, depth):
        remaining = length - depth
        for w in succ.get(v, ()):
            if len(out) >= cap:
                return
            b = step(a, w, s0)
            if b is None:
                continue
            if b == k:
                if remaining == 1:
                    out.append(tuple(path))
                continue
            dw = dist.get((w, b))
            if dw is None or dw > remaining - 1:
                continue
            path.append(w)
            rec(w, b, depth + 1)
            path.pop()

    rec(s0, 0, 0)


# ------------------------------------------------------------------------- the cycle
def cycle_stages(G: nx.DiGraph, cycle) -> Stages:
    """The optimiser's view of a segment cycle: per stage ``psi`` and widest safe interval.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> G = bounce_graph(load_environment("square"))
    >>> st = cycle_stages(G, (0, 1, 2, 3))
    >>> np.round(st.psi, 6).tolist(), np.round(st.hi, 4).tolist()
    ([1.570796, 1.570796, 1.570796, 1.570796], [0.7854, 0.7854, 0.7854, 0.7854])
    """
    cyc = tuple(int(s) for s in cycle)
    psi, lo, hi = [], [], []
    for a, b in zip(cyc, cyc[1:] + cyc[:1], strict=True):
        if not G.has_edge(a, b) or G[a][b][INTERVAL] is None:
            raise InvalidQueryError(f"stage {a} -> {b} has no safe action in the graph")
        d = G[a][b]
        psi.append(d[PSI])
        lo.append(d[INTERVAL][0])
        hi.append(d[INTERVAL][1])
    return Stages(psi=psi, lo=lo, hi=hi)
