"""Tracked position sets: propagation along a path, and the reach of a start set.

The paper's planner lets the robot be anywhere on its current segment at every stage. Here the
set of possible positions is *tracked*: stage k starts from an interval X_k of arc lengths on an
original edge, and with actions [lo_k, hi_k] the robot lands in X_{k+1}, bounded by the hits of
the corner rays (x_hi, lo) and (x_lo, hi) (DESIGN §4). No optimisation happens here:

- **Set propagation** (:func:`propagate_path`): :func:`synth.safety.propagate_sets` (the beam
  test plus the landing interval, padded outward) composed along a path. Every reported set is
  padded outward by ``env.tolerances.pad``, so rounding can only make a plan
  more conservative. The funnel planner (:mod:`synth.funnel`) re-checks its NLP solutions
  with it.
- **Reach** (:func:`tracked_reach`): which segments a start set reaches when sets are tracked,
  against reachability in the whole-segment safe graph.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from synth.environment import Environment, Piece
from synth.graph import safe_graph
from synth.partitioning import Partition
from synth.safety import certified_arcs, propagate_sets
from synth.sets import ResolvedSet, resolve_set

__all__ = [
    "propagate_path",
    "PathSets",
    "Reach",
    "tracked_reach",
]


# --------------------------------------------------------------------------- propagation
@dataclass(frozen=True)
class PathSets:
    """Tracked sets along a path: ``sets[k]`` = (edge, lo, hi) before stage k (k = 0..K).

    ``safe`` is False when stage ``failed`` is not certified (``sets`` then stops there).
    """

    sets: tuple[tuple[int, float, float], ...]
    safe: bool
    failed: int = -1

    @property
    def final(self) -> tuple[int, float, float]:
        """The last tracked set (after the last certified stage)."""
        return self.sets[-1]


def propagate_path(env: Environment, start, targets, actions, *, pad: float | None = None
                   ) -> PathSets:
    """Compose set propagation along a path of target pieces.

    Parameters
    ----------
    env : Environment
    start : (edge, lo, hi)
        The start set, arc lengths along an original edge.
    targets : sequence of (edge, lo, hi)
        The piece stage k must land in (a segment in edge coordinates, or the goal set).
    actions : sequence of (lo, hi)
    pad : float, optional
        Outward padding of every landing set, default ``env.tolerances.pad``; the padded
        set, clipped to its piece, is the next stage's source.

    Returns
    -------
    PathSets

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> ps = propagate_path(env, (0, 50.0, 100.0), [(1, 0.0, 100.0), (2, 0.0, 100.0)],
    ...                     [(0.78, 0.79), (0.6, 0.7)])
    >>> ps.safe, [round(v, 1) for v in ps.final[1:]]
    (True, [33.9, 84.2])
    """
    pad = env.tolerances.pad if pad is None else float(pad)
    sets = [(int(start[0]), float(start[1]), float(start[2]))]
    for k, ((e, t0, t1), (lo, hi)) in enumerate(zip(targets, actions, strict=True)):
        s = sets[-1]
        ok, a, b = propagate_sets(env, Piece(*s), Piece(int(e), t0, t1), lo, hi, pad=pad)
        if not ok[0]:
            return PathSets(tuple(sets), False, k)
        sets.append((int(e), float(a[0]), float(b[0])))
    return PathSets(tuple(sets), True)


# --------------------------------------------------------------------------- first stages
def _first_stage_intervals(env, part, S: ResolvedSet, targets: np.ndarray):
    """Certified safe intervals from the whole start set into each target segment."""
    tu0 = part.seg_offset[targets]
    t, lo, hi = certified_arcs(env, S.piece, part.seg_edge[targets], tu0,
                               tu0 + part.seg_length[targets])
    out: dict[int, list] = {}
    for j, a, b in zip(targets[t].tolist(), lo.tolist(), hi.tolist(), strict=True):
        out.setdefault(j, []).append((a, b))
    return out


# --------------------------------------------------------------------------- reach
@dataclass(frozen=True)
class Reach:
    """Segments reachable from a start set with tracked sets, against the safe graph.

    Attributes
    ----------
    tracked : frozenset of int
        Segments reached when position sets are tracked.
    safe : frozenset of int
        Segments reached through whole-segment safe arcs (the first stage from the start set).
    witness : dict
        For every tracked segment: ``(segments, actions, sets)``, a certified chain of stages
        (segment path, action intervals, tracked sets (edge, lo, hi) before every stage).
    tracked_length, safe_length : float
        Boundary length of the two sets of segments.
    """

    tracked: frozenset
    safe: frozenset
    witness: dict = field(repr=False)
    tracked_length: float
    safe_length: float

    @property
    def gained(self) -> frozenset:
        """Segments reached only when sets are tracked."""
        return self.tracked - self.safe


def _windows(lo, hi, width):
    """Sub-intervals of [lo, hi] tried for tracking: both ends and the middle."""
    if hi - lo <= width:
        return [(lo, hi)]
    m = 0.5 * (lo + hi)
    return [(lo, lo + width), (m - width / 2, m + width / 2), (hi - width, hi)]


def tracked_reach(G: nx.DiGraph, start, *, max_bounces: int = 10, window: float = 0.02,
                  keep: int = 3) -> Reach:
    """Segments reachable from ``start`` when the robot's position set is tracked.

    Breadth-first over states (segment, tracked set): from a state, every successor segment
    with a certified safe interval from the *tracked* set (DESIGN §3 with x_lo, x_hi) is
    reached; the new set is the exact landing of a sub-window (``window`` radians: both ends
    and the middle of each safe interval), padded outward. Each segment keeps at most ``keep``
    sets, none containing another. Whole-segment safe arcs are valid from every subset, so the
    tracked set contains the safe graph's reach within ``max_bounces``.

    Parameters
    ----------
    G : networkx.DiGraph
        A bounce graph; read, never copied.
    start : int, (segment, lo, hi), ("edge", e), str or BoundarySet
        The start set (see :func:`synth.navigate.plan_navigation`).
    max_bounces : int
        Stages of the breadth-first search.
    window : float
        Width (radians) of the sub-windows of a safe interval that are propagated.
    keep : int
        Most tracked sets stored per segment.

    Returns
    -------
    Reach
        The tracked and the safe-graph reach, with a certified witness chain per tracked
        segment.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> r = tracked_reach(bounce_graph(load_environment("doorway")), 0, max_bounces=3)
    >>> r.safe <= r.tracked
    True
    """
    part: Partition = G.graph["partition"]
    env = part.env
    S = resolve_set(part, start, "start")
    pad = env.tolerances.pad
    # Safe-graph reach: the first stage from the start set, then whole-segment safe arcs.
    succ = sorted({int(j) for s in S.segments for j in G.successors(s)})
    first = _first_stage_intervals(env, part, S, np.array(succ, dtype=np.int64)) if succ else {}
    SG = safe_graph(G)
    safe = set(first)
    for t in list(first):
        safe |= nx.descendants(SG, t)
    # Tracked reach.
    stored: dict[int, list] = {}
    witness: dict[int, tuple] = {}
    queue = [((S.segments[0],), (), (S.piece,))]
    depth = 0
    while queue and depth < max_bounces:
        nxt = []
        for segs, acts, sets in queue:
            cur = sets[-1]
            here = segs[-1] if len(segs) > 1 else None
            src_nodes = S.segments if here is None else (here,)
            cand = np.array(sorted({int(j) for s in src_nodes for j in G.successors(s)}),
                            dtype=np.int64)
            if len(cand) == 0:
                continue
            tu0 = part.seg_offset[cand]
            t, lo, hi = certified_arcs(env, cur, part.seg_edge[cand], tu0,
                                       tu0 + part.seg_length[cand])
            rows = []
            for j, a, b in zip(cand[t].tolist(), lo.tolist(), hi.tolist(), strict=True):
                for w in _windows(a, b, window):
                    rows.append((j, w))
            if not rows:
                continue
            js = np.array([r[0] for r in rows])
            wl = np.array([r[1][0] for r in rows])
            wh = np.array([r[1][1] for r in rows])
            ok, la, lb = propagate_sets(env, Piece(*cur), part.piece(js), wl, wh, pad=pad)
            for r in np.nonzero(ok)[0].tolist():
                j = int(js[r])
                new = (int(part.seg_edge[j]), float(la[r]), float(lb[r]))
                have = stored.setdefault(j, [])
                # A set containing a stored one reaches nothing more: skip it.
                if any(new[1] <= h[1] + 1e-12 and h[2] <= new[2] + 1e-12 for h in have):
                    continue
                if len(have) >= keep:
                    continue
                have.append(new)
                state = (segs + (j,), acts + ((float(wl[r]), float(wh[r])),), sets + (new,))
                witness.setdefault(j, (state[0], state[1], state[2]))
                nxt.append(state)
        queue = nxt
        depth += 1
    tracked = frozenset(witness)
    length = part.seg_length
    return Reach(tracked=frozenset(tracked), safe=frozenset(safe), witness=witness,
                 tracked_length=float(length[list(tracked)].sum()) if tracked else 0.0,
                 safe_length=float(length[list(safe)].sum()) if safe else 0.0)
