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

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LinearRing, Point, Polygon
from shapely.validation import explain_validity

from synth.errors import InvalidEnvironmentError, ModelFileError
from synth.tolerance import Tolerances

__all__ = [
    "Environment",
    "load_environment",
    "environment_from_dict",
    "default_environment",
    "model_names",
    "models_dir",
]

#: The model the CLI uses when none is named: the paper's two rooms and corridor.
DEFAULT_MODEL = "two_rooms"


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def _signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _fmt(p) -> str:
    return f"({p[0]:.6g}, {p[1]:.6g})"


def _clean_ring(coords, what: str) -> np.ndarray:
    """Finite float array, closing vertex and consecutive repeats merged, >= 3 vertices."""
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
    return ring


def _all_collinear(ring: np.ndarray) -> bool:
    """True when every vertex lies on one line (decided exactly with orient)."""
    from synth.geometry import orient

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
        outer = _clean_ring(self.outer, "outer ring")
        _check_simple(outer, "outer ring")
        if _signed_area(outer) < 0:
            outer = outer[::-1]
            outer = np.roll(outer, 1, axis=0)  # keep the first input vertex first
        holes = []
        outer_poly = Polygon(outer)
        outer_ring = LinearRing(outer)
        given = () if self.holes is None else self.holes
        if isinstance(given, (str, bytes)) or not hasattr(given, "__iter__"):
            raise InvalidEnvironmentError(
                f"holes must be a sequence of rings, got {type(given).__name__}")
        for h, coords in enumerate(given):
            what = f"hole {h}"
            ring = _clean_ring(coords, what)
            _check_simple(ring, what)
            if _signed_area(ring) > 0:
                ring = np.roll(ring[::-1], 1, axis=0)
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
        set_ = object.__setattr__
        set_(self, "outer", _readonly(outer))
        set_(self, "holes", tuple(_readonly(h) for h in holes))
        set_(self, "vertices", _readonly(verts))
        set_(self, "edge_start", _readonly(start))
        set_(self, "edge_end", _readonly(end))
        set_(self, "edge_length", _readonly(length))
        for name, arr in (("edge_ring", ring_of), ("edge_next", nxt), ("edge_prev", prv),
                          ("ring_offsets", offsets)):
            arr = np.asarray(arr, dtype=np.int64)
            arr.setflags(write=False)
            set_(self, name, arr)
        set_(self, "scale", span if span > 0 else 1.0)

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
    def tolerances(self) -> Tolerances:
        """The environment's tolerance record (:mod:`synth.tolerance`), scaled to its size."""
        return Tolerances(scale=self.scale)

    @property
    def tolerance(self) -> float:
        """Absolute length tolerance used by the geometric predicates (scaled to the size)."""
        return self.tolerances.length

    def polygon(self) -> Polygon:
        """The environment as a shapely polygon."""
        return Polygon(self.outer, [h for h in self.holes])

    def reflex(self) -> np.ndarray:
        """Boolean mask of reflex vertices (interior angle > π), decided exactly."""
        from synth.geometry import orient

        return orient(self.edge_start[self.edge_prev], self.edge_start, self.edge_end) < 0

    # ------------------------------------------------------------ boundary coordinates
    def point_at(self, edge: int, s: float) -> np.ndarray:
        """The point at arc length ``s`` from the start vertex of ``edge``."""
        edge = self._check_edge(edge)
        ln = self.edge_length[edge]
        if not (-self.tolerance <= s <= ln + self.tolerance):
            raise_position(s, ln, f"edge {edge}")
        return self.edge_start[edge] + (self.edge_end[edge] - self.edge_start[edge]) * (s / ln)

    def locate(self, point) -> tuple[int, float]:
        """Edge and arc length of the boundary point nearest to ``point``.

        A vertex belongs to the edge that starts there (arc length 0).
        """
        return _locate(self.edge_start, self.edge_end, self.edge_length, point)

    def _check_edge(self, edge) -> int:
        from synth.errors import InvalidQueryError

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
        }

    def transformed(self, matrix=None, offset=(0.0, 0.0), scale: float = 1.0) -> Environment:
        """A copy moved by ``x -> scale * matrix @ x + offset`` (for invariance tests)."""
        m = np.eye(2) if matrix is None else np.asarray(matrix, dtype=float)
        f = lambda r: (scale * (np.asarray(r) @ m.T)) + np.asarray(offset)  # noqa: E731
        return Environment(f(self.outer), tuple(f(h) for h in self.holes), name=self.name,
                           description=self.description, source=self.source)


def raise_position(s: float, length: float, where: str):
    from synth.errors import InvalidQueryError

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
    return Environment(data["outer"], tuple(holes), name=str(data.get("name", "")),
                       description=str(data.get("description", "")),
                       source=str(data.get("source", "")))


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
        (:func:`synth.occupancy.load_map` with its defaults), or the name of a built-in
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
        from synth.occupancy import load_map  # lazy: PyYAML and Pillow only when needed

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
