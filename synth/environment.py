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

Rings are cleaned and validated by :mod:`synth.rings`; model files are read and written by
:mod:`synth.model_files`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from shapely.geometry import LinearRing, Point, Polygon

from synth.errors import InvalidEnvironmentError, InvalidQueryError
from synth.geometry import orient, readonly
from synth.rings import (
    EdgeNumbering,
    check_features,
    check_numbering,
    check_simple,
    clean_ring_indexed,
    fmt_point,
    ring_name,
    signed_area,
    user_edge_ids,
)
from synth.tolerance import Tolerances

__all__ = ["Environment", "EdgeNumbering", "DEFAULT_UNITS", "Piece", "angle_ok"]

#: The length unit of a model file that names none.
DEFAULT_UNITS = "model units"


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
    clearance : float
        Length (model units, >= 0) by which every certified beam must pass every wall and
        land inside its target (:func:`synth.clearance.beam_clearance_ok`): plans on this
        environment still hold when the walls are off by up to it. Default 0 (the exact
        certificate only). :meth:`with_clearance` makes a copy with another value.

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
    clearance: float = 0.0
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
        c = self.clearance
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not (
                math.isfinite(c) and c >= 0):
            raise InvalidEnvironmentError(f"clearance must be a number >= 0, got {c!r}")
        object.__setattr__(self, "clearance", float(c))
        outer, idx, m = clean_ring_indexed(self.outer, "outer ring")
        n_given = [m]
        keeps = [idx]
        check_simple(outer, "outer ring")
        flipped = [False]
        if signed_area(outer) < 0:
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
            ring, idx, m = clean_ring_indexed(coords, what)
            keeps.append(idx)
            check_simple(ring, what)
            flip = signed_area(ring) > 0
            if flip:
                ring = np.roll(ring[::-1], 1, axis=0)
                idx = np.roll(idx[::-1], 1)
            hr = LinearRing(ring)
            if hr.intersects(outer_ring):
                p = hr.intersection(outer_ring).representative_point()
                raise InvalidEnvironmentError(
                    f"{what} touches or crosses the outer ring at {fmt_point((p.x, p.y))}"
                )
            if not outer_poly.contains(Point(ring[0])):
                raise InvalidEnvironmentError(
                    f"{what} lies outside the outer ring (vertex 0 at {fmt_point(ring[0])})"
                )
            for g, other in enumerate(holes):
                if Polygon(ring).intersects(Polygon(other)):
                    p = Polygon(ring).intersection(Polygon(other)).representative_point()
                    raise InvalidEnvironmentError(
                        f"{what} overlaps or touches hole {g} at {fmt_point((p.x, p.y))}"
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
        local_ids = [user_edge_ids(k, m, f) for k, m, f in zip(keeps, n_given, flipped,
                                                             strict=True)]
        check_features(verts, nxt, prv, ring_of, length, tol, given_index, local_ids)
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
            numbering = check_numbering(numbering, len(verts), len(rings))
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
                f"{(v + 1) % self.numbering.counts[r]} of the {ring_name(r)} coincide; "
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
                parts.append(f"{'the ' if r == 0 else ''}{ring_name(r)} was given {given}, "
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
        >>> from synth.model_files import load_environment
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
        if self.clearance > 0:  # written only when set: clearance-free files stay as they were
            d["clearance"] = self.clearance
        return d

    def with_clearance(self, clearance: float) -> Environment:
        """This environment with another :attr:`clearance` (model units).

        Examples
        --------
        >>> env = Environment([[0, 0], [4, 0], [4, 3], [0, 3]])
        >>> env.with_clearance(0.1).clearance, env.clearance
        (0.1, 0.0)
        """
        if float(clearance) == self.clearance:
            return self
        return dataclasses.replace(self, clearance=clearance)

    def transformed(self, matrix=None, offset=(0.0, 0.0), scale: float = 1.0) -> Environment:
        """A copy moved by ``x -> scale * matrix @ x + offset`` (for invariance tests)."""
        m = np.eye(2) if matrix is None else np.asarray(matrix, dtype=float)
        f = lambda r: (scale * (np.asarray(r) @ m.T)) + np.asarray(offset)  # noqa: E731
        keep = np.linalg.det(m) * scale > 0  # a reflection re-orients: numbering anew
        return Environment(f(self.outer), tuple(f(h) for h in self.holes), name=self.name,
                           description=self.description, source=self.source,
                           tolerances=self.tolerances, units=self.units,
                           numbering=self.numbering if keep else None,
                           clearance=self.clearance * abs(scale))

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
    >>> from synth.model_files import load_environment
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
