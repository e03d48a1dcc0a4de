"""Query sets: the start and goal sets a user names, located on the partition.

A :class:`BoundarySet` is what a user writes for a start or goal set (``12``, ``12:100:120``,
``e3``, ``e3:0.5:2``); :func:`resolve_set` locates it on the partition as a
:class:`ResolvedSet`, whose :class:`synth.environment.Piece` is the form every one-stage
geometry function takes.

Examples
--------
>>> from synth.model_files import load_environment
>>> from synth.partitioning import partition
>>> part = partition(load_environment("l_shape"))
>>> resolve_set(part, "3:5:15").piece
Piece(edge=1, lo=5.0, hi=15.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.clearance import inset
from synth.environment import Piece
from synth.errors import InvalidQueryError
from synth.partitioning import Partition
from synth.plan import PlanSet

__all__ = ["BoundarySet", "ResolvedSet", "resolve_set", "check_edge_set", "plan_set_text",
           "edge_text"]


@dataclass(frozen=True)
class BoundarySet:
    """A start or goal set as a user names it: a segment of P', a piece of one, or an edge.

    Attributes
    ----------
    kind : str
        ``"segment"``, ``"piece"`` or ``"edge"``.
    index : int
        Segment id (segment, piece) or the user's original edge id (edge): ``eK`` is the edge
        from input vertex K to K + 1 of the ring as written
        (:meth:`synth.environment.Environment.edge_of_user`), whatever synth's stored order.
    lo, hi : float or None
        For a piece: arc lengths on the segment from its start vertex. For an edge, None (the
        whole edge) or a part of it (``eK:LO:HI``): arc lengths from the user's vertex K,
        in model units.

    Examples
    --------
    >>> BoundarySet.parse("12:100:120")
    BoundarySet(kind='piece', index=12, lo=100.0, hi=120.0)
    >>> BoundarySet.of(("edge", 3)) == BoundarySet.parse("e3")
    True
    >>> str(BoundarySet.parse("e3:0.5:2"))
    'e3:0.5:2'
    """

    kind: str
    index: int
    lo: float | None = None
    hi: float | None = None

    @classmethod
    def parse(cls, text: str) -> BoundarySet:
        """Parse ``"12"`` (segment), ``"12:100:120"`` (piece), ``"e3"`` (original edge) or
        ``"e3:0.5:2"`` (part of an original edge, arc lengths from the user's vertex 3)."""
        t = str(text).strip()
        try:
            if t[:1] in ("e", "E"):
                parts = t[1:].split(":")
                if len(parts) == 1:
                    return cls("edge", int(parts[0]))
                if len(parts) == 3:
                    return cls("edge", int(parts[0]), float(parts[1]), float(parts[2]))
                raise ValueError(t)
            parts = t.split(":")
            if len(parts) == 1:
                return cls("segment", int(parts[0]))
            if len(parts) == 3:
                return cls("piece", int(parts[0]), float(parts[1]), float(parts[2]))
        except ValueError:
            pass
        raise InvalidQueryError(
            f"boundary set {text!r}: write SEG, SEG:LO:HI (arc lengths on SEG), eEDGE or "
            "eEDGE:LO:HI (arc lengths on your edge from its first vertex)"
        )

    @classmethod
    def of(cls, value) -> BoundarySet:
        """Coerce an int, ``(seg, lo, hi)``, ``("edge", e)``, a string or a BoundarySet."""
        if isinstance(value, BoundarySet):
            return value
        if isinstance(value, str):
            return cls.parse(value)
        if isinstance(value, (int, np.integer)):
            return cls("segment", int(value))
        if isinstance(value, tuple) and len(value) == 2 and value[0] == "edge":
            return cls("edge", int(value[1]))
        if isinstance(value, tuple) and len(value) == 3:
            return cls("piece", int(value[0]), float(value[1]), float(value[2]))
        raise InvalidQueryError(
            f"boundary set {value!r}: use a segment id, (segment, lo, hi) or ('edge', e)"
        )

    def __str__(self) -> str:
        if self.kind == "edge":
            return (f"e{self.index}" if self.lo is None
                    else f"e{self.index}:{self.lo:g}:{self.hi:g}")
        if self.kind == "piece":
            return f"{self.index}:{self.lo:g}:{self.hi:g}"
        return str(self.index)


@dataclass(frozen=True)
class ResolvedSet:
    """A boundary set located on the partition.

    Attributes
    ----------
    segments : tuple of int
        The segments of P' it covers.
    piece : Piece
        The set on its original edge.
    whole_segment : int or None
        The segment id when the set is exactly one segment.
    record : PlanSet
        The set as a plan file stores it.
    """

    segments: tuple[int, ...]
    piece: Piece
    whole_segment: int | None
    record: PlanSet


def resolve_set(part: Partition, value, what: str = "set") -> ResolvedSet:
    """Locate a boundary set (anything :meth:`BoundarySet.of` accepts) on the partition.

    A whole segment named as the ``"start"`` of an environment with a clearance D is the
    segment less D at both ends (every graph arc leaves from there); an edge (or a part of
    one) covering exactly one segment is, as a start at a clearance, that piece with its
    ends, not the graph's segment (``whole_segment`` None: its stages are computed from it).

    Raises
    ------
    InvalidQueryError
        When the segment or edge does not exist or the piece is not inside it; the message
        starts with ``what`` and the set.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> part = partition(load_environment("square"))
    >>> tuple(resolve_set(part, "e1").piece), tuple(resolve_set(part, (0, 10.0, 20.0)).piece)
    ((1, 0.0, 100.0), (0, 10.0, 20.0))

    ``eK`` names the user's edge K; for a ring given clockwise it is not synth's edge K:

    >>> from synth.environment import Environment
    >>> cw = partition(Environment([[0, 0], [0, 3], [4, 3], [4, 0]]))   # e0: (0,0)->(0,3)
    >>> resolve_set(cw, "e0").record.endpoints
    ((0.0, 3.0), (0.0, 0.0))
    """
    bs = BoundarySet.of(value)
    env = part.env
    try:
        if bs.kind == "edge":
            whole = check_edge_set(env, bs, what)
            segs = tuple(int(s) for s in part.segments_of_edge(whole.edge))
            if bs.lo is None:
                # With a clearance the graph's arcs leave from D inside their segment, and a
                # start edge holds its corners: it is a whole segment only as a goal.
                one = len(segs) == 1 and (env.clearance <= 0 or what != "start")
                return ResolvedSet(segs, whole, segs[0] if one else None,
                                   PlanSet(segs, whole.edge, whole.endpoints(env),
                                           (0.0, whole.hi)))
            return _edge_part(part, bs, whole, segs, what)
        s = part.check_segment(bs.index)
    except InvalidQueryError as exc:
        raise InvalidQueryError(f"{what} {bs}: {exc}") from None
    ln = float(part.seg_length[s])
    lo, hi = (0.0, ln) if bs.kind == "segment" else (float(bs.lo), float(bs.hi))
    D = env.clearance
    if bs.kind == "segment" and what == "start" and D > 0:
        # With a clearance every graph arc leaves from D inside its segment (where the stage
        # before it lands), and no beam from a segment's end passes that end's vertex by D:
        # a whole-segment start set means the segment less D at both ends.
        if ln <= 2 * D:
            raise InvalidQueryError(f"{what} {bs}: segment {s} is {ln:g} long, not longer "
                                    f"than twice the clearance {D:g}")
        lo, hi = inset(0.0, ln, D)
    ok = (math.isfinite(lo) and math.isfinite(hi) and -env.tolerance <= lo
          and hi <= ln + env.tolerance)
    ok &= (lo <= hi) if what == "start" else (lo < hi)
    if not ok:
        raise InvalidQueryError(
            f"{what} {bs}: [{lo:g}, {hi:g}] is not an interval inside segment {s} "
            f"(length {ln:g})"
        )
    lo, hi = max(lo, 0.0), min(hi, ln)
    seg = part.piece(s)
    ends = (tuple(map(float, part.seg_start[s])), tuple(map(float, part.seg_end[s])))
    return ResolvedSet((s,), Piece(seg.edge, seg.lo + lo, seg.lo + hi),
                       s if (lo <= 0.0 and hi >= ln) else None,
                       PlanSet((s,), seg.edge, ends, (lo, hi)))


def segment_set(part: Partition, s: int, iv=None) -> PlanSet:
    """Arc lengths ``iv`` (default the whole) of segment ``s`` as a plan file's set."""
    ln = float(part.seg_length[s])
    lo, hi = (0.0, ln) if iv is None else (float(iv[0]), float(iv[1]))
    ends = (tuple(map(float, part.seg_start[s])), tuple(map(float, part.seg_end[s])))
    return PlanSet((int(s),), int(part.seg_edge[s]), ends, (lo, hi))


def widened(part: Partition, s: int, iv) -> tuple[float, float]:
    """A tracked set (arc lengths along segment ``s``) as a plan file records it at the
    clearance D: widened by D, within its segment.

    Every stage lands at least D inside the piece it records and the next leaves from that
    piece less D (:func:`synth.certify.certify_plan`), so the piece less D is the set itself;
    a whole segment stays whole.

    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> part = partition(load_environment("square").with_clearance(2.0))
    >>> widened(part, 0, (1.0, 50.0)), widened(part, 0, (0.0, 100.0))
    ((0.0, 52.0), (0.0, 100.0))
    """
    D = part.env.clearance
    return max(0.0, float(iv[0]) - D), min(float(part.seg_length[s]), float(iv[1]) + D)


def cycle_ends(part: Partition, s0: int, first=None) -> tuple[PlanSet, PlanSet]:
    """A patrol's start and goal sets on its first segment ``s0``: the set the first stage
    is certified from (``first``, or the whole segment: less D at a clearance D, where the
    graph's arcs leave from) and the set the lap lands in, at least D inside (``first``
    widened by D; the segment). They are one set without a clearance.

    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> part = partition(load_environment("square").with_clearance(2.0))
    >>> [s.interval for s in cycle_ends(part, 0)]
    [(2.0, 98.0), (0.0, 100.0)]
    """
    start = inset(0.0, float(part.seg_length[s0]), part.env.clearance) if first is None \
        else first
    goal = None if first is None else widened(part, s0, first)
    return segment_set(part, s0, start), segment_set(part, s0, goal)


def check_edge_set(env, bs: BoundarySet, what: str) -> Piece | None:
    """An edge set's checks that need no partition, so that a command can refuse a bad one
    before it builds the graph: the user's edge exists, and ``eK:LO:HI`` lies inside it (a
    ``"start"`` may be one point, another set not). Returns the whole edge (None for a set
    of another kind); raises :class:`InvalidQueryError` without the ``what`` prefix, which
    :func:`resolve_set` adds.

    >>> from synth.model_files import load_environment
    >>> check_edge_set(load_environment("square"), BoundarySet.parse("e1:0:200"), "goal")
    Traceback (most recent call last):
    ...
    synth.errors.InvalidQueryError: [0, 200] is not an interval inside edge e1 (length 100)
    """
    if bs.kind != "edge":
        return None
    whole = Piece.whole(env, env.edge_of_user(bs.index))
    if bs.lo is None:
        return whole
    ln = float(whole.hi)
    lo, hi = float(bs.lo), float(bs.hi)
    ok = (math.isfinite(lo) and math.isfinite(hi) and -env.tolerance <= lo
          and hi <= ln + env.tolerance)
    ok &= (lo <= hi) if what == "start" else (lo < hi)
    if not ok:
        raise InvalidQueryError(f"[{lo:g}, {hi:g}] is not an interval inside edge "
                                f"e{bs.index} (length {ln:g})")
    return whole


def _edge_part(part: Partition, bs: BoundarySet, whole: Piece, segs, what: str) -> ResolvedSet:
    """``eK:LO:HI``: the part of the user's edge K from LO to HI (measured from vertex K),
    already checked (:func:`check_edge_set`)."""
    env = part.env
    ln = float(whole.hi)
    lo, hi = float(bs.lo), float(bs.hi)
    # The user measures from input vertex K; synth's edge may run the other way.
    a, b = env.user_interval(whole.edge, max(lo, 0.0), min(hi, ln))
    seg = part.piece(np.asarray(segs))
    touch = (seg.hi > a) & (seg.lo < b) if b > a else (seg.lo <= a) & (seg.hi >= a)
    mine = tuple(int(s) for s, t in zip(segs, touch, strict=True) if t)
    piece = Piece(whole.edge, a, b)
    if len(mine) == 1:
        s = mine[0]
        s0 = float(part.seg_offset[s])
        full = a <= s0 + env.tolerance and b >= s0 + float(part.seg_length[s]) - env.tolerance
        full &= env.clearance <= 0 or what != "start"   # as a whole edge (resolve_set)
        ends = (tuple(map(float, part.seg_start[s])), tuple(map(float, part.seg_end[s])))
        return ResolvedSet(mine, piece, s if full else None,
                           PlanSet(mine, whole.edge, ends, (a - s0, b - s0)))
    return ResolvedSet(mine, piece, None, PlanSet(mine, whole.edge, whole.endpoints(env), (a, b)))


def edge_text(plan, edge: int) -> str:
    """``eK``: the plan environment's internal edge ``edge`` in the user's id."""
    try:
        return plan.environment.edge_name(int(edge))
    except Exception:  # noqa: BLE001 - a file without a valid edge field: say so, do not fail
        return f"e?{edge}"


def plan_set_text(plan, which: str) -> str:
    """A plan's start or goal set (``which``) in the query's own notation.

    The notation the query used when the plan records it (``extra["query"]``, written by
    ``synth plan``); otherwise ``eK`` (the user's edge id) for a set spanning an edge's
    segments (``eK:LO:HI`` for part of the edge), ``SEG`` for a whole segment and
    ``SEG:LO:HI`` for part of one.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> from synth.navigate import plan_navigation
    >>> plan = plan_navigation(bounce_graph(load_environment("square")), "e0", "2:10:20")
    >>> plan_set_text(plan, "start"), plan_set_text(plan, "goal")
    ('0', '2:10:20')
    """
    query = plan.extra.get("query")
    if isinstance(query, dict) and isinstance(query.get(which), str):
        return query[which]
    s = plan.start if which == "start" else plan.goal
    if s is None:
        return "-"
    if len(s.segments) > 1:
        if s.whole:
            return edge_text(plan, s.edge)
        try:
            lo, hi = plan.environment.user_interval(s.edge, *s.interval)
        except Exception:  # noqa: BLE001 - a file without a valid edge field
            lo, hi = s.interval
        return f"{edge_text(plan, s.edge)}:{lo:g}:{hi:g}"
    if s.whole:
        return str(s.segments[0])
    return f"{s.segments[0]}:{s.interval[0]:g}:{s.interval[1]:g}"
