"""Environments: a polygon with holes, validated and oriented once, then immutable.

Conventions (DESIGN §1): the outer ring is stored counter-clockwise and every hole clockwise,
so free space lies on the left of every directed boundary edge. Internal edge ``k`` runs from
stored vertex ``k`` to the next stored vertex of its ring; edges are numbered ring by ring, the
outer ring first, starting at the first input vertex. Collinear vertices are kept (they are
real vertices of the floor plan); repeated consecutive vertices are merged.

Two numberings of the edges (:class:`EdgeNumbering`):

- **the user's**: edge ``eK`` runs from input vertex ``K`` to input vertex ``K + 1`` of the
  ring as written (a closing vertex equal to the first is not counted; a hole's ids continue
  after the previous ring's). This is the only numbering the CLI shows and the one every
  ``eK`` string means (:mod:`synth.sets`, ``synth patrol --edges``, ``synth show``).
- **the internal one**: the index into :attr:`Environment.edge_start` and friends, after
  re-orientation and merging; every algorithm and every integer ``edge`` field of a plan
  file uses it (so a plan file's ``edge`` indexes the rings it stores).

The two are the same for a ring given in synth's orientation without repeated vertices
(every built-in model). :meth:`Environment.user_edge` and :meth:`Environment.edge_of_user`
convert; the numbering travels in model and plan files as ``"numbering"``.

Model files are JSON ``{"name", "description", "source", "units", "outer", "holes"}``, GeoJSON
(Polygon, Feature or a FeatureCollection holding one polygon) or WKT.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np
import shapely
from shapely.geometry import LinearRing, Point, Polygon
from shapely.validation import explain_validity

from synth.errors import InvalidEnvironmentError, InvalidQueryError, ModelFileError
from synth.geometry import orient, readonly
from synth.tolerance import Tolerances

__all__ = [
    "Environment",
    "EdgeNumbering",
    "DEFAULT_UNITS",
    "Piece",
    "load_environment",
    "environment_from_dict",
    "environment_from_text",
    "environment_to_text",
    "default_environment",
    "model_names",
    "models_dir",
]

#: The model the CLI uses when none is named: the paper's two rooms and corridor.
DEFAULT_MODEL = "two_rooms"
#: The length unit of a model file that names none.
DEFAULT_UNITS = "model units"
#: Largest coordinate magnitude accepted: the geometry squares coordinate differences.
MAX_COORDINATE = 1e150


def _signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _fmt(p) -> str:
    return f"({p[0]:.6g}, {p[1]:.6g})"


def _clean_ring(coords, what: str) -> np.ndarray:
    """Finite float array, closing vertex and consecutive repeats merged, >= 3 vertices."""
    return _clean_ring_indexed(coords, what)[0]


def _clean_ring_indexed(coords, what: str) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`_clean_ring`, per kept vertex its index in the ring as given, and the number of
    vertices as given without the closing repeats of the first vertex."""
    try:
        ring = np.array(coords, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidEnvironmentError(f"{what}: coordinates are not numbers ({exc})") from None
    if ring.ndim != 2 or ring.shape[1] != 2:
        raise InvalidEnvironmentError(f"{what}: expected a list of [x, y] pairs")
    bad = ~np.isfinite(ring).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise InvalidEnvironmentError(f"{what}: vertex {k} is not finite: {ring[k].tolist()}")
    big = np.abs(ring).max(axis=1) > MAX_COORDINATE
    if big.any():
        k = int(np.argmax(big))
        raise InvalidEnvironmentError(
            f"{what}: vertex {k} {ring[k].tolist()} is too large: synth squares coordinates, "
            f"keep them below {MAX_COORDINATE:g} in magnitude (rescale the model)")
    keep = [0]
    for k in range(1, len(ring)):
        if not np.array_equal(ring[k], ring[keep[-1]]):
            keep.append(k)
    n_given = len(ring)
    ring = ring[keep]
    while len(ring) > 1 and np.array_equal(ring[0], ring[-1]):
        n_given = keep[len(ring) - 1]
        ring = ring[:-1]
    distinct = len(np.unique(ring, axis=0))
    if distinct < 3:
        raise InvalidEnvironmentError(
            f"{what}: needs at least 3 distinct vertices, has {distinct}"
        )
    return ring, np.asarray(keep[: len(ring)], dtype=np.int64), int(n_given)


def _user_ids(keep: np.ndarray, n_given: int, flipped: bool) -> np.ndarray:
    """The ring's user edge ids (local to the ring) in synth's stored order.

    ``keep`` is :func:`_clean_ring_indexed`'s, in the order given (before any flip).

    In the order given, kept vertex ``j`` starts a run of equal input vertices; the real edge
    leaving it is the user's edge from the run's last vertex, ``keep[j + 1] - 1`` (the ring's
    last edge is ``n_given - 1``). A re-oriented ring stores its given edge ``n - 1 - i`` as
    edge ``i`` (reversed, first input vertex kept first).
    """
    given_order = np.append(keep[1:] - 1, n_given - 1)
    if not flipped:
        return given_order
    n = len(given_order)
    return given_order[(n - 1 - np.arange(n)) % n]


@dataclass(frozen=True)
class EdgeNumbering:
    """The user's edge ids of an environment's internal edges (see the module docstring).

    Attributes
    ----------
    ids : tuple of int
        ``ids[k]`` is the user's id of internal edge ``k``.
    reversed : tuple of bool
        Per ring (outer first): whether synth stores the ring reversed (given clockwise for
        the outer ring, counter-clockwise for a hole).
    counts : tuple of int
        Per ring: how many user edge ids it has (its input vertices without the closing
        repeat); ids that no internal edge has are zero-length edges between repeated
        vertices, which synth merged.

    Examples
    --------
    >>> env = Environment([[0, 0], [0, 3], [4, 3], [4, 0]])   # clockwise: stored reversed
    >>> env.numbering.reversed, env.numbering.ids
    ((True,), (3, 2, 1, 0))
    >>> env.edge_of_user(0), env.edge_start[env.edge_of_user(0)].tolist()
    (3, [0.0, 3.0])
    """

    ids: tuple[int, ...]
    reversed: tuple[bool, ...]
    counts: tuple[int, ...]

    @property
    def identity(self) -> bool:
        """True when the user's ids are the internal ones (no re-orientation, no merge)."""
        return (not any(self.reversed) and sum(self.counts) == len(self.ids)
                and self.ids == tuple(range(len(self.ids))))

    @property
    def n_user(self) -> int:
        """Number of user edge ids (zero-length ones included)."""
        return int(sum(self.counts))

    def to_dict(self) -> dict:
        return {"edge_ids": list(self.ids), "reversed": list(self.reversed),
                "counts": list(self.counts)}

    @classmethod
    def from_dict(cls, d, where: str = "model") -> EdgeNumbering:
        """Read ``{"edge_ids", "reversed", "counts"}`` (raises ModelFileError)."""
        try:
            ids = tuple(int(x) for x in d["edge_ids"])
            rev = tuple(bool(x) for x in d["reversed"])
            counts = tuple(int(x) for x in d["counts"])
        except (KeyError, TypeError, ValueError):
            raise ModelFileError(f"{where}: 'numbering' needs integer lists 'edge_ids', "
                                 "'counts' and a boolean list 'reversed'") from None
        return cls(ids, rev, counts)



def _all_collinear(ring: np.ndarray) -> bool:
    """True when every vertex lies on one line (decided exactly with orient)."""
    far = int(np.argmax(np.hypot(*(ring - ring[0]).T)))
    return bool(np.all(orient(ring[0], ring[far], ring) == 0))


def _check_simple(ring: np.ndarray, what: str) -> None:
    if _all_collinear(ring):
        raise InvalidEnvironmentError(f"{what}: has zero area (all vertices collinear)")
    lr = LinearRing(ring)
    if lr.is_simple and _signed_area(ring) != 0:
        return
    reason = explain_validity(Polygon(ring))
    # explain_validity reports e.g. "Self-intersection[3 4]": name the point in our words.
    where = ""
    if "[" in reason:
        where = " at (" + reason[reason.index("[") + 1 : reason.index("]")].replace(" ", ", ") + ")"
    raise InvalidEnvironmentError(f"{what} crosses or touches itself{where}")


def _ring_name(r: int) -> str:
    return "outer ring" if r == 0 else f"hole {r - 1}"


def _check_features(verts: np.ndarray, nxt: np.ndarray, prv: np.ndarray, ring_of: np.ndarray,
                    length: np.ndarray, tol: Tolerances, given_index: list,
                    local_ids: list) -> None:
    """Refuse features smaller than :attr:`Tolerances.feature` (one line naming the smallest).

    Checked: every vertex's turn (one that is nonzero, decided exactly, and below
    :attr:`Tolerances.turn` radians is refused), every edge's length, and every vertex's
    distance to every edge not incident to it (in any ring). The distance between two rings, or
    between two non-adjacent edges, is always attained at a vertex of one of them, so this also
    bounds hole-to-ring and hole-to-hole gaps. Vertex-edge pairs within the limit are found with
    a shapely STRtree (``dwithin``), so the cost is O(n log n) plus the few close pairs.
    Features are named in the user's numbering: vertex indices of the ring as given, and edge k
    of a ring running from its given vertex k to the next (before synth re-orients or merges
    repeats).
    """
    scale = tol.scale
    limit = tol.feature
    rel = tol.feature_rel
    offsets = np.concatenate([[0], np.cumsum([len(g) for g in given_index])])
    local = np.arange(len(verts)) - offsets[ring_of]

    def vname(v: int) -> str:
        r = int(ring_of[v])
        return f"{_ring_name(r)} vertex {int(given_index[r][local[v]])}"

    def ename(e: int) -> str:
        r = int(ring_of[e])
        return f"{_ring_name(r)} edge {int(local_ids[r][local[e]])}"

    def refuse(what: str, size: float) -> None:
        raise InvalidEnvironmentError(
            f"{what} {size:.3g}; synth resolves no feature smaller than {limit:.3g} "
            f"({rel:g} of the environment's size {scale:.6g}): move it apart or remove it"
        )

    prev_pt, nxt_pt = verts[prv], verts[nxt]
    u, w = verts - prev_pt, nxt_pt - verts
    turn = np.abs(np.arctan2(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0], np.einsum("ij,ij->i", u, w)))
    min_turn = tol.turn
    sharp = np.flatnonzero(turn < min_turn)
    sharp = sharp[orient(prev_pt[sharp], verts[sharp], nxt_pt[sharp]) != 0]  # exact 0 is fine
    if len(sharp):
        v = int(sharp[np.argmin(turn[sharp])])
        raise InvalidEnvironmentError(
            f"{vname(v)} is nearly collinear with its neighbours: turn {turn[v]:.3g} rad; synth "
            f"resolves no turn smaller than {min_turn:g} rad other than exactly 0: make the "
            "three vertices collinear or move it"
        )
    short = np.flatnonzero(length < limit)
    pairs_v, pairs_e = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if len(verts) >= 4:
        lines = shapely.linestrings(np.stack([verts, verts[nxt]], axis=1))
        tree = shapely.STRtree(lines)
        pv, pe = tree.query(shapely.points(verts), predicate="dwithin", distance=limit)
        keep = (pe != pv) & (pe != prv[pv])  # the two edges incident to the vertex
        pairs_v, pairs_e = pv[keep], pe[keep]
    dist = shapely.distance(shapely.points(verts[pairs_v]),
                            shapely.linestrings(np.stack([verts[pairs_e],
                                                          verts[nxt[pairs_e]]], axis=1)))
    best_e = float(length[short].min()) if len(short) else math.inf
    best_v = float(dist.min()) if len(dist) else math.inf
    if best_e < limit:  # a short edge first: it also puts its ends near the next edges
        e = int(short[np.argmin(length[short])])
        refuse(f"{ename(e)} is too short: length", best_e)
    if best_v < limit:
        k = int(np.argmin(dist))
        v, e = int(pairs_v[k]), int(pairs_e[k])
        rv, re_ = int(ring_of[v]), int(ring_of[e])
        if rv != re_:
            near, far = max(rv, re_), min(rv, re_)  # as "hole 1 overlaps hole 0" reads
            refuse(f"{_ring_name(near)} is too close to {'the ' if far == 0 else ''}"
                   f"{_ring_name(far)} ({vname(v)} to {ename(e)}): gap", best_v)
        refuse(f"{vname(v)} is too close to {ename(e)}: distance", best_v)


@dataclass(frozen=True, eq=False)
class Environment:
    """A validated polygonal environment with holes (outer CCW, holes CW).

    Parameters
    ----------
    outer : array_like, shape (k, 2)
        Outer ring, either orientation; the closing vertex may be repeated.
    holes : sequence of array_like
        Hole rings, either orientation.
    name, description, source : str
        Provenance, kept in files and reports.
    tolerances : Tolerances, optional
        The tolerance policy (:mod:`synth.tolerance`): its relative values are kept, its
        scale becomes this environment's. Default: the documented defaults. Every stage
        decides with ``env.tolerances``; every file synth writes records it.
    units : str
        The length unit of the coordinates, as the model file names it (``"m"``, ``"mm"``);
        default :data:`DEFAULT_UNITS`. Only reported: synth never converts lengths.
    numbering : EdgeNumbering, optional
        The user's edge ids of rings already stored as synth orients them (read from a file
        synth wrote); computed from the rings as given otherwise.

    Examples
    --------
    >>> env = Environment([[0, 0], [4, 0], [4, 3], [0, 3]], name="box")
    >>> env.n_edges, float(env.edge_length[0])
    (4, 4.0)
    >>> env.locate([4, 1])
    (1, 1.0)
    """

    outer: np.ndarray
    holes: tuple = ()
    name: str = ""
    description: str = ""
    source: str = ""
    tolerances: Tolerances | None = field(default=None, repr=False)
    units: str = DEFAULT_UNITS
    numbering: EdgeNumbering | None = field(default=None, repr=False)
    # Derived arrays, filled in __post_init__ (immutable afterwards).
    vertices: np.ndarray = field(init=False, repr=False)
    edge_start: np.ndarray = field(init=False, repr=False)
    edge_end: np.ndarray = field(init=False, repr=False)
    edge_length: np.ndarray = field(init=False, repr=False)
    edge_ring: np.ndarray = field(init=False, repr=False)
    edge_next: np.ndarray = field(init=False, repr=False)
    edge_prev: np.ndarray = field(init=False, repr=False)
    ring_offsets: np.ndarray = field(init=False, repr=False)
    scale: float = field(init=False, repr=False)
    _internal_of_user: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        outer, idx, m = _clean_ring_indexed(self.outer, "outer ring")
        n_given = [m]
        keeps = [idx]
        _check_simple(outer, "outer ring")
        flipped = [False]
        if _signed_area(outer) < 0:
            outer = outer[::-1]
            outer = np.roll(outer, 1, axis=0)  # keep the first input vertex first
            idx = np.roll(idx[::-1], 1)
            flipped[0] = True
        given_index = [idx]
        holes = []
        outer_poly = Polygon(outer)
        outer_ring = LinearRing(outer)
        given = () if self.holes is None else self.holes
        if isinstance(given, (str, bytes)) or not hasattr(given, "__iter__"):
            raise InvalidEnvironmentError(
                f"holes must be a sequence of rings, got {type(given).__name__}")
        for h, coords in enumerate(given):
            what = f"hole {h}"
            ring, idx, m = _clean_ring_indexed(coords, what)
            keeps.append(idx)
            _check_simple(ring, what)
            flip = _signed_area(ring) > 0
            if flip:
                ring = np.roll(ring[::-1], 1, axis=0)
                idx = np.roll(idx[::-1], 1)
            hr = LinearRing(ring)
            if hr.intersects(outer_ring):
                p = hr.intersection(outer_ring).representative_point()
                raise InvalidEnvironmentError(
                    f"{what} touches or crosses the outer ring at {_fmt((p.x, p.y))}"
                )
            if not outer_poly.contains(Point(ring[0])):
                raise InvalidEnvironmentError(
                    f"{what} lies outside the outer ring (vertex 0 at {_fmt(ring[0])})"
                )
            for g, other in enumerate(holes):
                if Polygon(ring).intersects(Polygon(other)):
                    p = Polygon(ring).intersection(Polygon(other)).representative_point()
                    raise InvalidEnvironmentError(
                        f"{what} overlaps or touches hole {g} at {_fmt((p.x, p.y))}"
                    )
            holes.append(ring)
            given_index.append(idx)
            flipped.append(bool(flip))
            n_given.append(m)
        rings = [outer, *holes]
        sizes = [len(r) for r in rings]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        verts = np.concatenate(rings)
        idx = np.arange(len(verts))
        ring_of = np.repeat(np.arange(len(rings)), sizes)
        nxt = idx + 1
        ends = offsets[1:] - 1
        nxt[ends] = offsets[:-1]
        prv = idx - 1
        prv[offsets[:-1]] = ends
        start = verts
        end = verts[nxt]
        length = np.hypot(*(end - start).T)
        span = float(np.ptp(verts, axis=0).max())
        tol = dataclasses.replace(self.tolerances or Tolerances(), scale=span if span > 0 else 1.0)
        local_ids = [_user_ids(k, m, f) for k, m, f in zip(keeps, n_given, flipped,
                                                             strict=True)]
        _check_features(verts, nxt, prv, ring_of, length, tol, given_index, local_ids)
        user_offsets = np.concatenate([[0], np.cumsum(n_given)])
        computed = EdgeNumbering(
            tuple(int(i) for r, ids in enumerate(local_ids) for i in ids + user_offsets[r]),
            tuple(flipped), tuple(int(m) for m in n_given))
        numbering = self.numbering
        if numbering is None:
            numbering = computed
        elif not computed.identity:
            raise InvalidEnvironmentError(
                "a stored numbering needs rings as synth stores them (outer counter-clockwise, "
                "holes clockwise, no repeated vertices)")
        else:
            numbering = _check_numbering(numbering, len(verts), len(rings))
        set_ = object.__setattr__
        set_(self, "outer", readonly(outer))
        set_(self, "holes", tuple(readonly(h) for h in holes))
        set_(self, "vertices", readonly(verts))
        set_(self, "edge_start", readonly(start))
        set_(self, "edge_end", readonly(end))
        set_(self, "edge_length", readonly(length))
        for name, arr in (("edge_ring", ring_of), ("edge_next", nxt), ("edge_prev", prv),
                          ("ring_offsets", offsets)):
            set_(self, name, readonly(arr, np.int64))
        set_(self, "scale", tol.scale)
        set_(self, "tolerances", tol)
        set_(self, "numbering", numbering)
        set_(self, "units", str(self.units or DEFAULT_UNITS))
        user = np.full(numbering.n_user, -1, dtype=np.int64)
        user[list(numbering.ids)] = np.arange(len(verts))
        user.setflags(write=False)
        set_(self, "_internal_of_user", user)

    # ------------------------------------------------------------------ basic facts
    @property
    def rings(self) -> tuple[np.ndarray, ...]:
        """Outer ring then holes, as oriented by synth."""
        return (self.outer, *self.holes)

    @property
    def n_edges(self) -> int:
        return len(self.vertices)

    @property
    def perimeter(self) -> float:
        return float(self.edge_length.sum())

    @property
    def tolerance(self) -> float:
        """Absolute length tolerance used by the geometric predicates (scaled to the size)."""
        return self.tolerances.length

    def polygon(self) -> Polygon:
        """The environment as a shapely polygon."""
        return Polygon(self.outer, [h for h in self.holes])

    def reflex(self) -> np.ndarray:
        """Boolean mask of reflex vertices (interior angle > π), decided exactly."""
        return orient(self.edge_start[self.edge_prev], self.edge_start, self.edge_end) < 0

    # ------------------------------------------------------------ boundary coordinates
    def point_at(self, edge: int, s: float) -> np.ndarray:
        """The point at arc length ``s`` from the start vertex of ``edge``."""
        edge = self.check_edge(edge)
        ln = self.edge_length[edge]
        if not (-self.tolerance <= s <= ln + self.tolerance):
            raise_position(s, ln, f"edge {edge}")
        return self.edge_start[edge] + (self.edge_end[edge] - self.edge_start[edge]) * (s / ln)

    def locate(self, point) -> tuple[int, float]:
        """Edge and arc length of the boundary point nearest to ``point``.

        A vertex belongs to the edge that starts there (arc length 0).
        """
        return _locate(self.edge_start, self.edge_end, self.edge_length, point)

    def check_edge(self, edge) -> int:
        """Validate an original edge id, raising InvalidQueryError naming the valid range."""
        if not isinstance(edge, (int, np.integer)) or not 0 <= edge < self.n_edges:
            raise InvalidQueryError(
                f"edge {edge!r} does not exist (edges are 0..{self.n_edges - 1})"
            )
        return int(edge)

    # ------------------------------------------------------------ the user's numbering
    def user_edge(self, edge: int) -> int:
        """The user's id ``K`` (as in ``eK``) of internal edge ``edge``.

        Examples
        --------
        >>> env = Environment([[0, 0], [0, 3], [4, 3], [4, 0]])   # given clockwise
        >>> [env.user_edge(k) for k in range(env.n_edges)]
        [3, 2, 1, 0]
        """
        return int(self.numbering.ids[self.check_edge(edge)])

    def edge_name(self, edge: int) -> str:
        """``"eK"``: internal edge ``edge`` in the user's words."""
        return f"e{self.user_edge(edge)}"

    def edge_of_user(self, user_edge, *, prefix: str = "e") -> int:
        """The internal edge of the user's edge ``eK`` (from input vertex K to K + 1).

        ``prefix`` is how the message writes the id (``"e"``: ``e3``; ``""`` for a plain
        number list such as ``synth patrol --edges``).

        Raises
        ------
        InvalidQueryError
            No such edge, or a zero-length one (its two input vertices coincide; synth
            merged them); the message names the user's range.

        Examples
        --------
        >>> env = Environment([[0, 0], [4, 0], [4, 0], [4, 3], [0, 3]])   # vertex 2 repeats 1
        >>> env.edge_of_user(2), env.edge_of_user(3)
        (1, 2)
        >>> env.edge_of_user(1)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        synth.errors.InvalidQueryError: edge e1 has zero length (input vertices 1 and 2 ...
        """
        n = self.numbering.n_user
        if (not isinstance(user_edge, (int, np.integer)) or isinstance(user_edge, bool)
                or not 0 <= user_edge < n):
            raise InvalidQueryError(f"edge {prefix}{user_edge} does not exist (edges are "
                                    f"{prefix}0..{prefix}{n - 1})")
        k = int(self._internal_of_user[int(user_edge)])
        if k < 0:
            starts = np.concatenate([[0], np.cumsum(self.numbering.counts)])
            r = int(np.searchsorted(starts, int(user_edge), side="right") - 1)
            v = int(user_edge) - int(starts[r])
            raise InvalidQueryError(
                f"edge {prefix}{user_edge} has zero length (input vertices {v} and "
                f"{(v + 1) % self.numbering.counts[r]} of the {_ring_name(r)} coincide; "
                "synth merged them)")
        return k

    def user_reversed(self, edge: int) -> bool:
        """Whether internal edge ``edge`` runs against the user's edge direction."""
        return bool(self.numbering.reversed[int(self.edge_ring[self.check_edge(edge)])])

    def user_interval(self, edge: int, lo: float, hi: float) -> tuple[float, float]:
        """Arc lengths ``[lo, hi]`` on internal edge ``edge`` measured from the user's start
        vertex of the edge (the same numbers unless the ring was stored reversed).

        Examples
        --------
        >>> env = Environment([[0, 0], [0, 3], [4, 3], [4, 0]])
        >>> env.user_interval(0, 0.0, 1.0)   # internal edge 0 is the user's e3, reversed
        (3.0, 4.0)
        """
        if not self.user_reversed(edge):
            return (float(lo), float(hi))
        ln = float(self.edge_length[edge])
        return (ln - float(hi), ln - float(lo))

    def numbering_note(self) -> str:
        """One sentence on how synth re-numbered the input, or ``""`` when it did not."""
        nb = self.numbering
        parts = []
        for r, rev in enumerate(nb.reversed):
            if rev:
                given = "clockwise" if r == 0 else "counter-clockwise"
                parts.append(f"{'the ' if r == 0 else ''}{_ring_name(r)} was given {given}, "
                             "synth stores it reversed")
        merged = nb.n_user - len(nb.ids)
        if merged:
            parts.append(f"{merged} repeated input vertex(es) merged (their zero-length edges "
                         "do not exist)")
        if not parts:
            return ""
        return ("; ".join(parts) + ". Edge ids eK are yours (input vertex K to K+1); "
                "segment ids and plan files' 'edge' fields are synth's stored order.")

    # ------------------------------------------------------------------ display
    def _repr_png_(self) -> bytes:
        """A notebook shows the environment with its edge ids (drawn by :mod:`synth.plot`)."""
        from synth.plot import environment_png  # the figure stage, on use (see layering)

        return environment_png(self)

    def __repr__(self) -> str:
        return (f"Environment({self.name or 'unnamed'!r}: {self.n_edges} edges, "
                f"{len(self.holes)} holes, units {self.units!r})")

    @property
    def __geo_interface__(self) -> dict:
        """GeoJSON Polygon (rings closed, as synth stores them): shapely and geopandas read it.

        Examples
        --------
        >>> load_environment("square").__geo_interface__["coordinates"][0][-1]
        [0.0, 0.0]
        """
        return {"type": "Polygon",
                "coordinates": [[*r.tolist(), r[0].tolist()] for r in self.rings]}

    # ------------------------------------------------------------------ conversion
    def to_dict(self) -> dict:
        """The model-file JSON object (as oriented by synth).

        ``"numbering"`` (:meth:`EdgeNumbering.to_dict`) is written only when the user's edge
        ids differ from the stored order, so reading the file back keeps the user's ids.
        """
        d = {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "units": self.units,
            "outer": self.outer.tolist(),
            "holes": [h.tolist() for h in self.holes],
            "tolerances": self.tolerances.to_dict(),
        }
        if not self.numbering.identity:
            d["numbering"] = self.numbering.to_dict()
        return d

    def transformed(self, matrix=None, offset=(0.0, 0.0), scale: float = 1.0) -> Environment:
        """A copy moved by ``x -> scale * matrix @ x + offset`` (for invariance tests)."""
        m = np.eye(2) if matrix is None else np.asarray(matrix, dtype=float)
        f = lambda r: (scale * (np.asarray(r) @ m.T)) + np.asarray(offset)  # noqa: E731
        keep = np.linalg.det(m) * scale > 0  # a reflection re-orients: numbering anew
        return Environment(f(self.outer), tuple(f(h) for h in self.holes), name=self.name,
                           description=self.description, source=self.source,
                           tolerances=self.tolerances, units=self.units,
                           numbering=self.numbering if keep else None)


def _check_numbering(nb: EdgeNumbering, n_edges: int, n_rings: int) -> EdgeNumbering:
    ids = nb.ids
    if (len(ids) != n_edges or len(set(ids)) != n_edges or len(nb.reversed) != n_rings
            or len(nb.counts) != n_rings or min(ids) < 0 or max(ids) >= nb.n_user):
        raise InvalidEnvironmentError(
            f"numbering does not fit the rings: needs {n_edges} distinct edge ids below the "
            f"sum of 'counts' and one 'reversed' flag per ring ({n_rings})")
    return nb


def raise_position(s: float, length: float, where: str):
    raise InvalidQueryError(f"position {s:g} is outside {where} (length {length:g})")


def _locate(start, end, length, point) -> tuple[int, float]:
    p = np.asarray(point, dtype=float)
    d = end - start
    t = np.clip(np.einsum("ij,ij->i", p - start, d) / (length**2), 0.0, 1.0)
    proj = start + d * t[:, None]
    dist = np.hypot(*(proj - p).T)
    # Prefer the edge that starts at a vertex over the one that ends there.
    k = int(np.argmin(dist + 1e-12 * (t >= 1.0) * length))
    s = float(t[k] * length[k])
    if s >= length[k] * (1 - 1e-15):
        return int(_next_index(k, start, end)), 0.0
    return k, s


def _next_index(k: int, start, end) -> int:
    hits = np.nonzero((start == end[k]).all(axis=1))[0]
    return int(hits[0]) if len(hits) else k


# ------------------------------------------------------------------------ model files
def models_dir() -> Path:
    """Folder of the built-in model files (``models/`` in the repository)."""
    return Path(str(resources.files("synth") / "models"))


def model_names() -> list[str]:
    """Names of the built-in models."""
    return sorted(p.stem for p in models_dir().iterdir() if p.suffix in {".json", ".geojson",
                                                                          ".wkt"})


def default_environment() -> Environment:
    """The paper's two-rooms-and-corridor example (Figs. 11-13)."""
    return load_environment(DEFAULT_MODEL)


_GEOGRAPHIC_CRS = ("4326", "CRS84", "4258", "4269", "WGS84", "WGS 84")


def _check_not_geographic(data: dict, rings: list, where: str, units_given: bool) -> None:
    """Refuse a GeoJSON polygon in longitude/latitude degrees (synth plans in lengths).

    The rule (docs/formats.md): a ``crs`` member naming a geographic CRS (EPSG:4326, CRS84,
    ...) is refused. Without one, RFC 7946 GeoJSON is WGS 84 lon/lat by definition, so a
    polygon is refused when every coordinate is a valid lon/lat (|x| <= 180, |y| <= 90), its
    extent is below 0.1 (degrees: about 11 km) and it lies farther from (0, 0) than its own
    extent (a floor plan in metres starts near the origin; a geographic one does not). A
    model that states its ``units`` in ``properties`` is taken at its word.
    """
    crs = data.get("crs")
    name = ""
    if isinstance(crs, dict):
        name = str((crs.get("properties") or {}).get("name", ""))
    elif crs is not None:
        name = str(crs)
    if name and any(tag in name.upper() for tag in _GEOGRAPHIC_CRS):
        raise InvalidEnvironmentError(
            f"{where}: coordinates are longitude/latitude degrees (crs {name}); synth needs "
            "lengths: project the polygon to metres (e.g. a UTM zone) first")
    if units_given or name:
        return
    try:
        xy = np.concatenate([np.asarray(r, dtype=float).reshape(-1, 2) for r in rings])
    except (TypeError, ValueError):
        return  # the Environment explains malformed coordinates
    if not len(xy) or not np.isfinite(xy).all():
        return
    extent = float(np.ptp(xy, axis=0).max())
    lonlat = bool((np.abs(xy[:, 0]) <= 180).all() and (np.abs(xy[:, 1]) <= 90).all())
    if lonlat and extent < 0.1 and float(np.abs(xy).max()) > extent:
        raise InvalidEnvironmentError(
            f"{where}: coordinates look like longitude/latitude degrees (all within lon/lat "
            f"range, extent {extent:.3g}); synth needs lengths: project the polygon to metres "
            "first, or state the length unit with properties.units")


def environment_from_dict(data: dict, *, where: str = "model", name: str = "") -> Environment:
    """Build an environment from a model-file object or a GeoJSON object.

    ``name`` is used when the object names none (the file's stem, say).
    """
    if not isinstance(data, dict):
        raise ModelFileError(f"{where}: expected a JSON object, got {type(data).__name__}")
    kind = data.get("type")
    if kind == "FeatureCollection":
        feats = data.get("features") or []
        polys = [f for f in feats if isinstance(f, dict)
                 and (f.get("geometry") or {}).get("type") == "Polygon"]
        if len(polys) != 1:
            raise ModelFileError(f"{where}: a FeatureCollection must hold exactly one Polygon")
        feat = dict(polys[0])
        if "crs" in data and "crs" not in feat:
            feat["crs"] = data["crs"]
        return environment_from_dict(feat, where=where, name=name)
    if kind == "Feature":
        props = data.get("properties") or {}
        geom = dict(data.get("geometry") or {})
        if "crs" in data and "crs" not in geom:
            geom["crs"] = data["crs"]
        return _from_geojson_polygon(geom, where, props, name)
    if kind == "Polygon":
        return _from_geojson_polygon(data, where, {}, name)
    if kind is not None:
        raise ModelFileError(f"{where}: unsupported GeoJSON type {kind!r} (need a Polygon)")
    if "outer" not in data:
        raise ModelFileError(f"{where}: missing key 'outer' (list of [x, y] vertices)")
    holes = data.get("holes") or []
    if not isinstance(holes, list):
        raise ModelFileError(f"{where}: 'holes' must be a list of rings")
    tol = data.get("tolerances")
    if tol is not None and not isinstance(tol, dict):
        raise ModelFileError(f"{where}: 'tolerances' must be an object")
    try:
        tolerances = None if tol is None else Tolerances.from_dict(tol, scale=1.0)
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{where}: tolerances: {exc}") from None
    numbering = data.get("numbering")
    if numbering is not None:
        numbering = EdgeNumbering.from_dict(numbering, where)
    return Environment(data["outer"], tuple(holes), name=str(data.get("name") or name),
                       description=str(data.get("description", "")),
                       source=str(data.get("source", "")), tolerances=tolerances,
                       units=str(data.get("units") or DEFAULT_UNITS), numbering=numbering)


def _from_geojson_polygon(geom: dict, where: str, props: dict, name: str) -> Environment:
    if geom.get("type") != "Polygon":
        raise ModelFileError(f"{where}: unsupported GeoJSON geometry "
                             f"{geom.get('type')!r} (need a Polygon)")
    rings = geom.get("coordinates")
    if not isinstance(rings, list) or not rings:
        raise ModelFileError(f"{where}: GeoJSON Polygon has no coordinates")
    _check_not_geographic(geom, rings, where, bool(props.get("units")))
    return Environment(rings[0], tuple(rings[1:]), name=str(props.get("name") or name),
                       description=str(props.get("description", "")),
                       source=str(props.get("source", "")),
                       units=str(props.get("units") or DEFAULT_UNITS))


def _from_wkt(text: str, where: str, name: str = "") -> Environment:
    try:
        geom = shapely.from_wkt(text.strip())
    except Exception as exc:  # shapely raises GEOSException with a parse message
        raise ModelFileError(f"{where}: malformed WKT ({str(exc).splitlines()[0]})") from None
    if geom.geom_type == "MultiPolygon" and len(geom.geoms) == 1:
        geom = geom.geoms[0]
    if geom.geom_type != "Polygon":
        raise ModelFileError(f"{where}: WKT must be a POLYGON, got {geom.geom_type}")
    return Environment(np.asarray(geom.exterior.coords),
                       tuple(np.asarray(r.coords) for r in geom.interiors), name=name)


def environment_from_text(text: str, *, where: str = "model", name: str = "",
                          fmt: str | None = None) -> Environment:
    """Build an environment from the text of a model file (JSON, GeoJSON or WKT).

    ``fmt`` is ``"wkt"`` or ``"json"``; by default WKT is recognised by its first word.

    Examples
    --------
    >>> environment_from_text("POLYGON ((0 0, 4 0, 4 3, 0 3, 0 0))").n_edges
    4
    """
    try:
        if fmt == "wkt" or (fmt is None and text.lstrip()[:7].upper() in {"POLYGON",
                                                                         "MULTIPO"}):
            return _from_wkt(text, where, name)
        return environment_from_dict(parse_json(text, where), where=where, name=name)
    except InvalidEnvironmentError as exc:
        msg = str(exc)
        raise InvalidEnvironmentError(msg if msg.startswith(where) else
                                      f"{where}: {msg}") from None


def environment_to_text(env: Environment, fmt: str) -> str:
    """The model file text of ``env`` in format ``"json"``, ``"geojson"`` or ``"wkt"``.

    Every format reads back with :func:`environment_from_text`; JSON keeps the user's edge
    numbering and the provenance, GeoJSON keeps them in ``properties``, WKT keeps only the
    rings (as synth stores them).

    Examples
    --------
    >>> env = load_environment("square")
    >>> environment_from_text(environment_to_text(env, "wkt")).n_edges
    4
    """
    if fmt == "json":
        return json.dumps(env.to_dict(), indent=1) + "\n"
    if fmt == "geojson":
        d = env.to_dict()
        closed = [[*r, r[0]] for r in (d["outer"], *d["holes"])]
        props = {k: d[k] for k in ("name", "description", "source", "units")}
        return json.dumps({"type": "Feature", "properties": props,
                           "geometry": {"type": "Polygon", "coordinates": closed}},
                          indent=1) + "\n"
    if fmt == "wkt":
        return env.polygon().wkt + "\n"
    raise InvalidQueryError(f"unknown model format {fmt!r} (json, geojson or wkt)")


def parse_json(text: str, where: str):
    """JSON text of a file, with a one-line ModelFileError naming the file and the place."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelFileError(
            f"{where}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None


def load_environment(source: str | Path) -> Environment:
    """Read a model file, or a built-in model by name.

    Parameters
    ----------
    source : str or Path
        A path to a ``.json``, ``.geojson`` or ``.wkt`` file, a ROS map ``.yaml``
        (:func:`synth.map_import.load_map` with its defaults), or the name of a built-in
        model (see :func:`model_names`).

    Examples
    --------
    >>> env = load_environment("square")
    >>> env.n_edges
    4
    """
    path = Path(source)
    # Only a file shadows a built-in name: a folder called "office" in the working directory
    # must not hide the built-in office plan.
    if not path.is_file():
        for ext in (".json", ".geojson", ".wkt"):
            cand = models_dir() / f"{source}{ext}"
            if cand.exists():
                path = cand
                break
        else:
            if path.is_dir():
                raise ModelFileError(f"{source}: is a folder, not a model file")
            if path.suffix or "/" in str(source):
                raise ModelFileError(f"{source}: no such file")
            known = ", ".join(model_names())
            raise ModelFileError(
                f"unknown model {str(source)!r}: not a file, and not one of {known}")
    where = str(path)
    if path.suffix.lower() in (".yaml", ".yml"):  # a ROS occupancy-grid map
        # The map-import stage comes after this one (it builds Environments): imported here,
        # on use, so PyYAML and Pillow load only for maps (an allowed exception in the
        # layering test).
        from synth.map_import import load_map

        return load_map(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{where}: cannot read ({exc.__class__.__name__})") from None
    return environment_from_text(text, where=where, name=path.stem,
                                 fmt="wkt" if path.suffix.lower() == ".wkt" else None)


def angle_ok(theta: float) -> bool:
    """True when ``theta`` is a valid action: strictly inside (0, π)."""
    return math.isfinite(theta) and 0.0 < theta < math.pi


# ------------------------------------------------------------------------ pieces
class Piece(NamedTuple):
    """Arc lengths ``[lo, hi]`` along original edge ``edge``: the one type for part of a wall.

    Measured from the edge's start vertex (DESIGN §1). Every one-stage geometry function
    (safe intervals, beam certificates, set propagation) takes pieces; a segment of the
    partition P' is the piece ``Partition.piece(s)`` of its edge. Being a named tuple,
    ``edge, lo, hi = piece`` works, and the fields may be equal-length arrays (many pieces)
    for the vectorised functions.

    Examples
    --------
    >>> env = load_environment("square")
    >>> p = Piece(1, 25.0, 75.0)
    >>> p.length, p.contains(30.0), p.endpoints(env)
    (50.0, True, ((100.0, 25.0), (100.0, 75.0)))
    >>> Piece.whole(env, 2)
    Piece(edge=2, lo=0.0, hi=100.0)
    """

    edge: int
    lo: float
    hi: float

    @classmethod
    def whole(cls, env: Environment, edge: int) -> Piece:
        """The whole original edge ``edge``."""
        e = env.check_edge(edge)
        return cls(e, 0.0, float(env.edge_length[e]))

    @property
    def length(self) -> float:
        return self.hi - self.lo

    def contains(self, x, tol: float = 0.0):
        """Whether arc length(s) ``x`` lie in the piece, within ``tol``."""
        return (self.lo - tol <= x) & (x <= self.hi + tol)

    def endpoints(self, env: Environment) -> tuple[tuple[float, float], tuple[float, float]]:
        """The piece's first and last point (boundary direction)."""
        a, b = env.edge_start[self.edge], env.edge_end[self.edge]
        t = (b - a) / env.edge_length[self.edge]
        p, q = a + t * self.lo, a + t * self.hi
        return (float(p[0]), float(p[1])), (float(q[0]), float(q[1]))
