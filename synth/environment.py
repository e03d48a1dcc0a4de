"""Environments: a polygon with holes, validated and oriented once, then immutable.

Conventions (DESIGN §1): the outer ring is counter-clockwise and every hole clockwise, so
free space lies on the left of every directed boundary edge. Edge ``k`` runs from vertex
``k`` to the next vertex of its ring; edges are numbered ring by ring, the outer ring first,
starting at the first input vertex. Collinear vertices are kept (they are real vertices of
the floor plan); repeated consecutive vertices are merged.

Model files are JSON ``{"name", "description", "source", "outer", "holes"}``, GeoJSON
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
    "Piece",
    "load_environment",
    "environment_from_dict",
    "default_environment",
    "model_names",
    "models_dir",
]

#: The model the CLI uses when none is named: the paper's two rooms and corridor.
DEFAULT_MODEL = "two_rooms"


def _signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _fmt(p) -> str:
    return f"({p[0]:.6g}, {p[1]:.6g})"


def _clean_ring(coords, what: str) -> np.ndarray:
    """Finite float array, closing vertex and consecutive repeats merged, >= 3 vertices."""
    return _clean_ring_indexed(coords, what)[0]


def _clean_ring_indexed(coords, what: str) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_clean_ring` and, per kept vertex, its index in the ring as given."""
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
    keep = [0]
    for k in range(1, len(ring)):
        if not np.array_equal(ring[k], ring[keep[-1]]):
            keep.append(k)
    ring = ring[keep]
    while len(ring) > 1 and np.array_equal(ring[0], ring[-1]):
        ring = ring[:-1]
    distinct = len(np.unique(ring, axis=0))
    if distinct < 3:
        raise InvalidEnvironmentError(
            f"{what}: needs at least 3 distinct vertices, has {distinct}"
        )
    return ring, np.asarray(keep[: len(ring)], dtype=np.int64)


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
                    length: np.ndarray, tol: Tolerances, given_index: list, flipped: list,
                    n_given: list) -> None:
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
        # Synth edge e runs from its vertex e to nxt[e]; in the ring as given the same edge
        # ends at the later of the two (reversed ring) or starts just before the next vertex.
        r = int(ring_of[e])
        gi = given_index[r]
        k = int(gi[local[e]]) if flipped[r] else int(gi[local[nxt[e]]])
        return f"{_ring_name(r)} edge {(k - 1) % n_given[r]}"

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

    def __post_init__(self) -> None:
        n_given = [len(self.outer)]
        outer, idx = _clean_ring_indexed(self.outer, "outer ring")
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
            ring, idx = _clean_ring_indexed(coords, what)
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
            n_given.append(len(coords))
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
        _check_features(verts, nxt, prv, ring_of, length, tol, given_index, flipped, n_given)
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

    # ------------------------------------------------------------------ conversion
    def to_dict(self) -> dict:
        """The model-file JSON object (as oriented by synth)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "outer": self.outer.tolist(),
            "holes": [h.tolist() for h in self.holes],
            "tolerances": self.tolerances.to_dict(),
        }

    def transformed(self, matrix=None, offset=(0.0, 0.0), scale: float = 1.0) -> Environment:
        """A copy moved by ``x -> scale * matrix @ x + offset`` (for invariance tests)."""
        m = np.eye(2) if matrix is None else np.asarray(matrix, dtype=float)
        f = lambda r: (scale * (np.asarray(r) @ m.T)) + np.asarray(offset)  # noqa: E731
        return Environment(f(self.outer), tuple(f(h) for h in self.holes), name=self.name,
                           description=self.description, source=self.source,
                           tolerances=self.tolerances)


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


def environment_from_dict(data: dict, *, where: str = "model") -> Environment:
    """Build an environment from a model-file object or a GeoJSON object."""
    if not isinstance(data, dict):
        raise ModelFileError(f"{where}: expected a JSON object, got {type(data).__name__}")
    kind = data.get("type")
    if kind == "FeatureCollection":
        feats = data.get("features") or []
        polys = [f for f in feats if (f.get("geometry") or {}).get("type") == "Polygon"]
        if len(polys) != 1:
            raise ModelFileError(f"{where}: a FeatureCollection must hold exactly one Polygon")
        return environment_from_dict(polys[0], where=where)
    if kind == "Feature":
        props = data.get("properties") or {}
        env = environment_from_dict(data.get("geometry") or {}, where=where)
        return Environment(env.outer, env.holes, name=str(props.get("name", "")),
                           description=str(props.get("description", "")),
                           source=str(props.get("source", "")))
    if kind == "Polygon":
        rings = data.get("coordinates")
        if not isinstance(rings, list) or not rings:
            raise ModelFileError(f"{where}: GeoJSON Polygon has no coordinates")
        return Environment(rings[0], tuple(rings[1:]))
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
    return Environment(data["outer"], tuple(holes), name=str(data.get("name", "")),
                       description=str(data.get("description", "")),
                       source=str(data.get("source", "")), tolerances=tolerances)


def _from_wkt(text: str, where: str) -> Environment:
    try:
        geom = shapely.from_wkt(text.strip())
    except Exception as exc:  # shapely raises GEOSException with a parse message
        raise ModelFileError(f"{where}: malformed WKT ({str(exc).splitlines()[0]})") from None
    if geom.geom_type == "MultiPolygon" and len(geom.geoms) == 1:
        geom = geom.geoms[0]
    if geom.geom_type != "Polygon":
        raise ModelFileError(f"{where}: WKT must be a POLYGON, got {geom.geom_type}")
    return Environment(np.asarray(geom.exterior.coords),
                       tuple(np.asarray(r.coords) for r in geom.interiors))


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
    name = path.stem
    if path.suffix.lower() == ".wkt" or text.lstrip()[:7].upper() in {"POLYGON", "MULTIPO"}:
        try:
            env = _from_wkt(text, where)
        except InvalidEnvironmentError as exc:
            raise InvalidEnvironmentError(f"{where}: {exc}") from None
    else:
        data = parse_json(text, where)
        try:
            env = environment_from_dict(data, where=where)
        except InvalidEnvironmentError as exc:
            raise InvalidEnvironmentError(f"{where}: {exc}") from None
    if not env.name:
        env = Environment(env.outer, env.holes, name=name, description=env.description,
                          source=env.source)
    return env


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
