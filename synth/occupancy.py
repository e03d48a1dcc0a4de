"""Occupancy-grid maps in: ROS map_server YAML + image -> :class:`Environment`.

A robot's saved map is a greyscale image and a YAML file (ROS ``map_server`` / nav2
``map_io``): ``image`` (relative to the YAML), ``resolution`` (m per pixel), ``origin``
(x, y, yaw: the pose of the lower-left corner of the lower-left pixel), ``negate``,
``occupied_thresh``, ``free_thresh`` and ``mode`` (trinary / scale / raw). Pixel
classification follows nav2 ``loadMapFromFile`` exactly:

- shade = mean of the colour channels / 255 (in trinary mode an alpha channel is averaged in
  too); occ = shade if ``negate`` else 1 - shade;
- trinary and scale: occupied if occ > occupied_thresh, free if occ < free_thresh, else
  unknown (scale: a pixel that is not opaque is unknown; scale's in-between probabilities are
  neither free nor occupied, so they count as unknown here);
- raw: the value round(shade * 255) *is* the occupancy in percent (negate is ignored, as in
  ROS); 0..100 is classified by the same thresholds on value / 100, anything else is unknown.

The import (:func:`import_map`) then takes one 4-connected free component, traces its pixel
boundary exactly (outer ring and holes, the image frame counting as wall), drops specks and
holes below ``min_area``, simplifies the pixel staircases to straight walls within a bound
``simplify`` while keeping long axis-parallel walls exact and the topology intact, measures
the Hausdorff distance it actually caused, optionally erodes by a robot radius, and rotates
the result into the map frame. Only numpy, shapely, PyYAML and Pillow are used.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import MultiLineString, Polygon

from synth.environment import Environment
from synth.errors import InvalidEnvironmentError, ModelFileError

__all__ = [
    "FREE", "OCCUPIED", "UNKNOWN", "MapInfo", "OccupancyGrid", "MapImport",
    "read_map_info", "read_occupancy", "import_map", "load_map", "label_components",
    "plot_map_import",
]

log = logging.getLogger(__name__)

#: Cell classes of :attr:`OccupancyGrid.cells`.
FREE, OCCUPIED, UNKNOWN = 0, 1, 2

MODES = ("trinary", "scale", "raw")

#: nav2 map_saver's defaults, used when a YAML leaves a threshold or negate out.
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196

#: Axis-parallel pixel edges at least this many pixels long (times the simplification bound
#: in pixels, when that is above one) are walls: kept exactly, their end vertices fixed.
#: Shorter steps are staircase treads that the simplification may straighten.
AXIS_WALL_PIXELS = 10

#: Default ``min_area``, in pixels: specks and holes of up to 4 pixels are noise.
DEFAULT_MIN_AREA_PIXELS = 4.5

#: A free component that touches the image frame along more than this fraction of the
#: frame's length is the *outside* of a drawing (the white margin around a room's walls).
OUTSIDE_FRAME_FRACTION = 0.5

#: The largest non-outside component is chosen unless it is smaller than this fraction of
#: the largest outside one (then the free space really is open to the frame).
MIN_INSIDE_FRACTION = 0.01


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True)
class MapInfo:
    """The parsed map YAML (values as ROS reads them; the image path resolved)."""

    yaml_path: Path
    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool = False
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH
    free_thresh: float = DEFAULT_FREE_THRESH
    mode: str = "trinary"


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Classified cells of a map image and the pixel <-> map-frame transform.

    ``cells[r, c]`` is :data:`FREE`, :data:`OCCUPIED` or :data:`UNKNOWN`; row 0 is the top of
    the image (as stored). Pixel coordinates ``(u, v)`` run right and *up* in pixels from the
    lower-left corner of the lower-left pixel, so pixel ``(r, c)`` covers
    ``[c, c + 1] x [H - 1 - r, H - r]``; the map frame is ``origin + R(yaw) @ (res * (u, v))``.

    Examples
    --------
    >>> g = OccupancyGrid(np.zeros((2, 3), np.uint8), 0.5, (1.0, 2.0, 0.0))
    >>> g.to_map([[0, 0], [3, 2]]).tolist()
    [[1.0, 2.0], [2.5, 3.0]]
    >>> g.pixel_of([1.2, 2.9])
    (0, 0)
    """

    cells: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    source: str = ""

    def __post_init__(self) -> None:
        cells = np.ascontiguousarray(self.cells, dtype=np.uint8)
        cells.setflags(write=False)
        object.__setattr__(self, "cells", cells)

    @property
    def shape(self) -> tuple[int, int]:
        return self.cells.shape

    def _rot(self) -> np.ndarray:
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        return np.array([[c, -s], [s, c]])

    def to_map(self, uv) -> np.ndarray:
        """Map-frame points (m) of pixel coordinates ``uv`` (shape (..., 2))."""
        uv = np.asarray(uv, dtype=float) * self.resolution
        if self.origin[2] != 0.0:  # keep yaw-free maps exact: no 1.0 * x + 0.0 * y rounding
            uv = uv @ self._rot().T
        return uv + np.asarray(self.origin[:2])

    def to_pixel(self, xy) -> np.ndarray:
        """Pixel coordinates ``(u, v)`` of map-frame points (the inverse of :meth:`to_map`)."""
        d = np.asarray(xy, dtype=float) - np.asarray(self.origin[:2])
        if self.origin[2] != 0.0:
            d = d @ self._rot()
        return d / self.resolution

    def pixel_of(self, xy) -> tuple[int, int] | None:
        """``(row, col)`` of the pixel containing map point ``xy``; None outside the image."""
        u, v = self.to_pixel(xy)
        h, w = self.shape
        col, row = math.floor(u), h - 1 - math.floor(v)
        if 0 <= row < h and 0 <= col < w:
            return row, col
        return None


@dataclass(frozen=True, eq=False)
class MapImport:
    """An imported map: the environment and how it was made from the grid.

    Attributes
    ----------
    env : Environment
        The free region (map frame, metres); eroded by ``radius`` when that is > 0.
    grid : OccupancyGrid
        The classified cells it came from.
    resolution : float
        Metres per pixel.
    origin : tuple
        ``(x, y, yaw)`` of the map (the lower-left pixel's lower-left corner).
    simplify : float
        The simplification bound actually used (m): at most the one asked for; smaller when
        the asked one would have broken the topology.
    hausdorff : float
        Hausdorff distance (m) between the simplified boundary and the pixel boundary of the
        chosen free region (before simplification, after ``min_area`` drops): an upper bound
        computed vertex-to-replacing-edge, ``<= simplify``.
    min_area : float
        Area threshold (m²) under which holes and free specks were dropped.
    holes_dropped : int
        Obstacle islands below ``min_area`` turned free.
    pinches_closed : int
        Free pixels made walls where two walls touched only at a pixel corner (the region is
        then a proper polygon with holes that do not touch).
    bounded : bool
        False when the region touches the image frame, which then serves as its wall.
    pixels : int
        Free pixels in the region (after drops).
    radius : float
        Robot radius (m) the region was eroded by (0: a point robot).
    arc_bound : float
        Largest distance (m) between a polygonal arc of the erosion and the true circle:
        the eroded region lies inside the exact ``radius`` erosion and contains the exact
        ``radius + arc_bound`` one. 0 when ``radius`` is 0.
    quad_segs : int
        Segments per quarter circle used for the erosion's arcs.
    """

    env: Environment
    grid: OccupancyGrid
    resolution: float
    origin: tuple[float, float, float]
    simplify: float
    hausdorff: float
    min_area: float
    holes_dropped: int = 0
    pinches_closed: int = 0
    bounded: bool = True
    pixels: int = 0
    radius: float = 0.0
    arc_bound: float = 0.0
    quad_segs: int = 0
    pixel_polygon: Polygon | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """Provenance as plain JSON values (for reports and model files)."""
        return {"source": self.env.source, "resolution": self.resolution,
                "origin": list(self.origin), "simplify": self.simplify,
                "hausdorff": self.hausdorff, "min_area": self.min_area,
                "holes_dropped": self.holes_dropped, "pinches_closed": self.pinches_closed,
                "bounded": self.bounded, "pixels": self.pixels, "radius": self.radius,
                "arc_bound": self.arc_bound, "quad_segs": self.quad_segs,
                "vertices": int(self.env.n_edges), "holes": len(self.env.holes)}


# ------------------------------------------------------------------------------ YAML
def _number(data: dict, key: str, where: str, default=None) -> float:
    if key not in data or data[key] is None:
        if default is None:
            raise ModelFileError(f"{where}: missing key {key!r}")
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ModelFileError(f"{where}: {key} must be a finite number, got {value!r}")
    return float(value)


def read_map_info(path: str | Path) -> MapInfo:
    """Parse and check a ROS map YAML file (the image is not opened here).

    ``image``, ``resolution`` and ``origin`` are required; ``negate`` (default 0),
    ``occupied_thresh`` (0.65), ``free_thresh`` (0.196) and ``mode`` (trinary) are optional.

    Examples
    --------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> _ = Path(d, "m.yaml").write_text("image: m.pgm\\nresolution: 0.05\\norigin: [1, 2, 0]\\n")
    >>> info = read_map_info(Path(d, "m.yaml"))
    >>> info.image.name, info.resolution, info.origin, info.mode
    ('m.pgm', 0.05, (1.0, 2.0, 0.0), 'trinary')
    """
    import yaml

    path = Path(path)
    where = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ModelFileError(f"{where}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{where}: cannot read ({exc.__class__.__name__})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1} column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ModelFileError(f"{where}: malformed YAML{at}: {problem}") from None
    if not isinstance(data, dict):
        raise ModelFileError(f"{where}: expected a YAML mapping with image, resolution and "
                             f"origin, got {type(data).__name__}")
    image = data.get("image")
    if image is None:
        raise ModelFileError(f"{where}: missing key 'image' (the map image file)")
    if not isinstance(image, str) or not image.strip():
        raise ModelFileError(f"{where}: image must be a file name, got {image!r}")
    resolution = _number(data, "resolution", where)
    if resolution <= 0:
        raise ModelFileError(f"{where}: resolution must be > 0 m/pixel, got {resolution:g}")
    if "origin" not in data:
        raise ModelFileError(f"{where}: missing key 'origin' ([x, y, yaw] of the lower-left "
                             "pixel)")
    origin = data["origin"]
    if (not isinstance(origin, (list, tuple)) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in origin)):
        raise ModelFileError(f"{where}: origin must be [x, y, yaw] (three numbers), "
                             f"got {origin!r}")
    negate = data.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise ModelFileError(f"{where}: negate must be 0 or 1, got {negate!r}")
    occ = _number(data, "occupied_thresh", where, DEFAULT_OCCUPIED_THRESH)
    free = _number(data, "free_thresh", where, DEFAULT_FREE_THRESH)
    for key, value in (("occupied_thresh", occ), ("free_thresh", free)):
        if not 0.0 <= value <= 1.0:
            raise ModelFileError(f"{where}: {key} {value:g} is outside [0, 1]")
    if free > occ:
        raise ModelFileError(f"{where}: free_thresh {free:g} is above occupied_thresh "
                             f"{occ:g} (need free_thresh <= occupied_thresh)")
    mode = str(data.get("mode", "trinary")).strip().lower()
    if mode not in MODES:
        raise ModelFileError(f"{where}: mode {data.get('mode')!r} is not one of "
                             f"{', '.join(MODES)}")
    img = Path(image).expanduser()
    if not img.is_absolute():
        img = path.parent / img  # ROS: relative to the YAML file, not the working directory
    return MapInfo(path, img, resolution, tuple(float(v) for v in origin), bool(negate),
                   occ, free, mode)


# ----------------------------------------------------------------------------- image
def _classify(img, info: MapInfo) -> np.ndarray:
    """nav2 ``loadMapFromFile`` per-pixel rule -> FREE / OCCUPIED / UNKNOWN."""
    mode = img.mode
    if mode == "P":
        img = img.convert("RGBA" if "transparency" in img.info else "RGB")
    elif mode in ("1", "CMYK", "YCbCr", "LAB", "HSV"):
        img = img.convert("RGB" if mode != "1" else "L")
    elif mode == "PA":
        img = img.convert("RGBA")
    a = np.asarray(img)
    full = 65535.0 if a.dtype.itemsize > 1 or img.mode.startswith("I") else 255.0
    a = a.astype(float) / full
    if a.ndim == 2:
        a = a[:, :, None]
    has_alpha = img.mode in ("LA", "RGBA")
    color = a[:, :, :-1] if has_alpha else a
    alpha = a[:, :, -1] if has_alpha else None
    if info.mode == "trinary" and has_alpha:
        shade = a.mean(axis=2)  # nav2 averages the (opacity) alpha in with the colours
    else:
        shade = color.mean(axis=2)
    cells = np.full(shade.shape, UNKNOWN, dtype=np.uint8)
    if info.mode == "raw":
        value = np.rint(shade * 255.0)
        known = value <= 100.0
        p = value / 100.0
        cells[known & (p > info.occupied_thresh)] = OCCUPIED
        cells[known & (p < info.free_thresh)] = FREE
        return cells
    occ = shade if info.negate else 1.0 - shade
    cells[occ > info.occupied_thresh] = OCCUPIED
    cells[occ < info.free_thresh] = FREE
    if info.mode == "scale" and alpha is not None:
        cells[alpha < 1.0] = UNKNOWN
    return cells


def read_occupancy(source: str | Path | MapInfo) -> OccupancyGrid:
    """Read a map YAML and its image into classified cells.

    Examples
    --------
    >>> import tempfile
    >>> from PIL import Image
    >>> d = Path(tempfile.mkdtemp())
    >>> Image.fromarray(np.array([[0, 205], [254, 255]], np.uint8)).save(d / "m.pgm")
    >>> _ = (d / "m.yaml").write_text("image: m.pgm\\nresolution: 1\\norigin: [0, 0, 0]\\n")
    >>> read_occupancy(d / "m.yaml").cells.tolist()
    [[1, 2], [0, 0]]
    """
    from PIL import Image, UnidentifiedImageError

    info = source if isinstance(source, MapInfo) else read_map_info(source)
    where = str(info.yaml_path)
    if not info.image.is_file():
        what = "is a folder, not an image" if info.image.is_dir() else "not found"
        raise ModelFileError(f"{where}: image {info.image.name!r} {what} (looked for "
                             f"{info.image})")
    try:
        with Image.open(info.image) as img:
            img.load()
            cells = _classify(img, info)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        why = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise ModelFileError(f"{info.image}: cannot read the map image named in {where} "
                             f"({why})") from None
    if cells.size == 0:
        raise ModelFileError(f"{info.image}: the map image is empty")
    return OccupancyGrid(cells, info.resolution, info.origin, source=str(info.yaml_path))


# -------------------------------------------------------------------------- labelling
def _runs(mask: np.ndarray):
    """Horizontal runs of True: (row, start, end) arrays, end exclusive, row-major order."""
    h, w = mask.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    d = np.diff(padded, axis=1)
    r0, c0 = np.nonzero(d == 1)
    _, c1 = np.nonzero(d == -1)
    return r0, c0, c1


def _union_find(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Component root (smallest member) of each of ``n`` nodes joined by edges ``a - b``.

    Vectorised hooking + pointer jumping: every round hooks each root onto the smallest root
    it shares an edge with (parents only ever decrease, so no cycles), then compresses fully.
    """
    parent = np.arange(n)
    while len(a):
        pa, pb = parent[a], parent[b]
        differ = pa != pb
        if not differ.any():
            break
        pa, pb = pa[differ], pb[differ]
        np.minimum.at(parent, np.maximum(pa, pb), np.minimum(pa, pb))
        while True:
            pp = parent[parent]
            if np.array_equal(pp, parent):
                break
            parent = pp
        a, b = a[differ], b[differ]
    return parent


def label_components(mask: np.ndarray, *, connectivity: int = 4) -> tuple[np.ndarray, int]:
    """Label the connected components of a boolean image (scipy-free, run based).

    Parameters
    ----------
    mask : ndarray of bool, shape (H, W)
    connectivity : {4, 8}

    Returns
    -------
    labels : ndarray of int32
        0 for background, 1..n per component (numbered in row-major order of first pixel).
    n : int

    Examples
    --------
    >>> m = np.array([[1, 0, 1], [0, 1, 0]], bool)
    >>> label_components(m)[1], label_components(m, connectivity=8)[1]
    (3, 1)
    """
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity}")
    h, w = mask.shape
    r, c0, c1 = _runs(mask)
    n = len(r)
    labels = np.zeros((h, w), dtype=np.int32)
    if n == 0:
        return labels, 0
    # Runs in row y+1 that overlap run k of row y form a contiguous index range, found with
    # two binary searches on keys row * (w + 2) + column (runs are sorted row-major).
    grow = 1 if connectivity == 8 else 0
    stride = w + 2
    start_key = r * stride + c0
    end_key = r * stride + c1
    nxt = (r + 1) * stride
    lo = np.searchsorted(end_key, nxt + c0 - grow, side="right")
    hi = np.searchsorted(start_key, nxt + c1 + grow, side="left")
    count = np.maximum(hi - lo, 0)
    a = np.repeat(np.arange(n), count)
    b = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + np.repeat(lo, count)
    root = _union_find(n, a, b)
    _, comp = np.unique(root, return_inverse=True)
    labels.reshape(-1)[mask.reshape(-1)] = np.repeat(comp.astype(np.int32) + 1, c1 - c0)
    return labels, int(comp.max()) + 1


# ---------------------------------------------------------------------------- tracing
def _close_pinches(region: np.ndarray) -> int:
    """Make free pixels walls where the region meets itself only at a pixel corner.

    A 2x2 block ``F W / W F`` (or its mirror) is a point where two walls touch; no simple
    polygon with disjoint holes can describe it. Closing one of the two free pixels (the
    upper one) is conservative: free space only shrinks. Repeats until none is left.
    """
    closed = 0
    while True:
        a, b = region[:-1, :-1], region[:-1, 1:]
        c, d = region[1:, :-1], region[1:, 1:]
        main = a & d & ~b & ~c
        anti = b & c & ~a & ~d
        if not (main.any() or anti.any()):
            return closed
        rows, cols = np.nonzero(main)
        region[rows, cols] = False
        rows, cols = np.nonzero(anti & ~main)
        region[rows, cols + 1] = False
        closed += int(main.sum() + (anti & ~main).sum())


def _trace(region: np.ndarray) -> list[np.ndarray]:
    """Boundary rings of a pinch-free pixel region, free space on the left.

    Returns integer rings in pixel coordinates (u right, v up); collinear crack vertices
    are merged, so every vertex is a corner. The outer ring is counter-clockwise, holes
    clockwise. The image frame counts as wall (the region is padded with walls).
    """
    h, w = region.shape
    p = np.zeros((h + 2, w + 2), dtype=bool)
    p[1:-1, 1:-1] = region
    # Corners are (row line i in 0..h, column line j in 0..w) -> id i * (w + 1) + j.
    W1 = w + 1
    # Horizontal cracks on row line i between padded rows i and i + 1 (image rows i-1, i).
    up, down = p[:-1, 1:-1], p[1:, 1:-1]
    i, j = np.nonzero(up & ~down)  # free above: run east (left = up in v)
    starts = [i * W1 + j]
    ends = [i * W1 + j + 1]
    i, j = np.nonzero(down & ~up)  # free below: run west
    starts.append(i * W1 + j + 1)
    ends.append(i * W1 + j)
    # Vertical cracks on column line j between padded cols j and j + 1 (image cols j-1, j).
    left, right = p[1:-1, :-1], p[1:-1, 1:]
    i, j = np.nonzero(left & ~right)  # free on the left (-u): run north = row line i+1 -> i
    starts.append((i + 1) * W1 + j)
    ends.append(i * W1 + j)
    i, j = np.nonzero(right & ~left)  # free on the right: run south
    starts.append(i * W1 + j)
    ends.append((i + 1) * W1 + j)
    s = np.concatenate(starts)
    e = np.concatenate(ends)
    order = np.argsort(s, kind="stable")
    s, e = s[order], e[order]
    if len(s) and np.any(s[1:] == s[:-1]):
        raise AssertionError("pixel boundary has a pinch point; _close_pinches missed it")
    nxt = np.searchsorted(s, e)  # the crack leaving the vertex where this one ends
    seen = np.zeros(len(s), dtype=bool)
    rings = []
    for k0 in range(len(s)):
        if seen[k0]:
            continue
        cyc = [k0]
        seen[k0] = True
        k = int(nxt[k0])
        while k != k0:
            cyc.append(k)
            seen[k] = True
            k = int(nxt[k])
        ids = s[np.array(cyc)]
        row, col = np.divmod(ids, W1)
        ring = np.stack([col, h - row], axis=1).astype(np.int64)
        ring = _merge_collinear(ring)
        first = np.lexsort((ring[:, 0], ring[:, 1]))[0]  # lowest, then leftmost: canonical
        rings.append(np.roll(ring, -first, axis=0))
    return rings


def _merge_collinear(ring: np.ndarray) -> np.ndarray:
    """Drop vertices between collinear edges (exact: integer cross products)."""
    while True:
        prev = np.roll(ring, 1, axis=0)
        nxt = np.roll(ring, -1, axis=0)
        d0, d1 = ring - prev, nxt - ring
        cross = d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]
        dot = d0[:, 0] * d1[:, 0] + d0[:, 1] * d1[:, 1]
        keep = (cross != 0) | (dot < 0)
        if keep.all() or keep.sum() < 3:
            return ring
        ring = ring[keep]


def _ring_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0].astype(float), ring[:, 1].astype(float)
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


# ----------------------------------------------------------------------- simplifying
def _chains(ring: np.ndarray, wall: float):
    """Split a ring at its long axis-parallel walls.

    Returns ``(pieces, fixed)``: consecutive polylines covering the ring in order, each
    starting where the previous ended, and for each whether it is a wall (kept as is).
    A ring without walls is one closed piece.
    """
    n = len(ring)
    d = np.roll(ring, -1, axis=0) - ring
    length = np.abs(d).sum(axis=1)  # every pixel edge is axis-parallel
    long_ = length >= wall
    if not long_.any():
        return [np.vstack([ring, ring[:1]])], [False]
    first = int(np.argmax(long_))
    pieces, fixed = [], []
    k = first
    count = 0
    while count < n:
        if long_[k]:
            pieces.append(ring[[k, (k + 1) % n]])
            fixed.append(True)
            k = (k + 1) % n
            count += 1
            continue
        idx = [k]
        while not long_[k] and count < n:
            k = (k + 1) % n
            idx.append(k)
            count += 1
        pieces.append(ring[idx])
        fixed.append(False)
    return pieces, fixed


def _simplify_rings(rings: list[np.ndarray], tol: float) -> tuple[list[np.ndarray], float]:
    """Topology-preserving simplification of integer rings; returns rings and a Hausdorff
    upper bound (every original vertex to the simplified edge that replaced it)."""
    if tol <= 0:
        return rings, 0.0
    wall = AXIS_WALL_PIXELS * max(1.0, tol)
    split = [_chains(r, wall) for r in rings]
    parts = [p for pieces, _ in split for p in pieces]
    # One MultiLineString: GEOS's topology-preserving simplifier checks every simplified
    # segment against all the others (other chains, other rings), keeps each chain's end
    # points (so walls and their corners stay put) and keeps closed chains >= 4 points.
    simple = shapely.simplify(MultiLineString([p.astype(float) for p in parts]), tol,
                              preserve_topology=True)
    out_parts = [np.asarray(g.coords) for g in shapely.get_parts(simple)]
    if len(out_parts) != len(parts):
        raise AssertionError("simplification changed the number of chains")
    out, worst, k = [], 0.0, 0
    for pieces, fixed in split:
        coords = []
        for piece, is_wall in zip(pieces, fixed, strict=True):
            new = piece if is_wall else np.rint(out_parts[k]).astype(np.int64)
            if not is_wall:
                worst = max(worst, _deviation(piece, new))
            coords.append(new[:-1])  # each piece ends where the next begins
            k += 1
        out.append(_merge_collinear(np.concatenate(coords)))
    return out, worst


def _deviation(orig: np.ndarray, new: np.ndarray) -> float:
    """Largest distance from a vertex of ``orig`` to the edge of ``new`` that replaced it.

    ``new``'s vertices are a subset of ``orig``'s, in order (a closed chain may start at
    another vertex). Every point of an original edge lies within this distance of its
    replacing edge and vice versa (both sides of a Douglas-Peucker step sweep the same
    parameter range), so it bounds the Hausdorff distance of the two chains.
    """
    if len(orig) <= 2:
        return 0.0
    closed = bool(np.array_equal(orig[0], orig[-1]))
    if closed:
        ring = orig[:-1]
        i0 = int(np.nonzero((ring == new[0]).all(axis=1))[0][0])
        ring = np.roll(ring, -i0, axis=0)
        orig = np.vstack([ring, ring[:1]])
    index = {tuple(p): i for i, p in enumerate(orig[:-1].tolist())}
    kept = np.array([index[tuple(p)] for p in new[:-1].tolist()] + [len(orig) - 1])
    if np.any(np.diff(kept) <= 0):
        raise AssertionError("simplified chain is not a subsequence of the original")
    seg = np.searchsorted(kept, np.arange(len(orig)), side="right") - 1
    seg = np.clip(seg, 0, len(kept) - 2)
    a = orig[kept[seg]].astype(float)
    b = orig[kept[seg + 1]].astype(float)
    p = orig.astype(float)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                              1e-300), 0.0, 1.0)
    return float(np.hypot(*(p - a - ab * t[:, None]).T).max())


# ----------------------------------------------------------------------- the import
def _frame_contact(labels: np.ndarray, n: int) -> np.ndarray:
    """Per label 0..n: number of frame-edge pixel sides the component touches."""
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    return np.bincount(edge, minlength=n + 1)


def _choose(grid: OccupancyGrid, free: np.ndarray, at, min_px: float, where: str):
    labels, n = label_components(free)
    h, w = free.shape
    if at is not None:
        pix = grid.pixel_of(at)
        xy = f"({at[0]:g}, {at[1]:g})"
        if pix is None:
            raise ModelFileError(f"{where}: at {xy} is outside the map")
        lab = int(labels[pix])
        if lab == 0:
            cls = {OCCUPIED: "occupied", UNKNOWN: "unknown"}[int(grid.cells[pix])]
            raise ModelFileError(f"{where}: at {xy} is not free (pixel row {pix[0]}, column "
                                 f"{pix[1]} is {cls})")
        return labels == lab
    if n == 0:
        raise ModelFileError(f"{where}: the map has no free pixels")
    area = np.bincount(labels.ravel(), minlength=n + 1)
    area[0] = 0
    contact = _frame_contact(labels, n)
    outside = contact > OUTSIDE_FRAME_FRACTION * 2 * (h + w)
    big = area >= min_px
    if not big.any():
        raise ModelFileError(f"{where}: no free region of at least {min_px:g} pixels "
                             f"(largest has {area.max()})")
    inside = np.where(big & ~outside, area, 0)
    out = np.where(big & outside, area, 0)
    # Prefer what walls enclose (not the margin around a drawing); the frame closes gaps.
    if inside.max() > 0 and inside.max() >= MIN_INSIDE_FRACTION * out.max():
        return labels == int(np.argmax(inside))
    return labels == int(np.argmax(out))


def _drop_small_holes(region: np.ndarray, min_px: float) -> int:
    """Turn wall islands inside the region smaller than ``min_px`` pixels free."""
    walls = ~region
    labels, n = label_components(walls, connectivity=8)  # walls are 8-connected
    if n == 0:
        return 0
    area = np.bincount(labels.ravel(), minlength=n + 1)
    touches = _frame_contact(labels, n) > 0
    # A wall component that does not reach the frame but is not enclosed by the region
    # cannot exist: everything not in the region and not touching the frame is enclosed.
    small = (area < min_px) & ~touches
    small[0] = False
    if not small.any():
        return 0
    region |= small[labels]
    return int(small.sum())


def _largest_piece(region: np.ndarray) -> np.ndarray:
    labels, n = label_components(region)
    if n <= 1:
        return region
    area = np.bincount(labels.ravel(), minlength=n + 1)
    area[0] = 0
    return labels == int(np.argmax(area))


def _erode(poly: Polygon, radius: float, bound: float, min_area: float, at, where: str):
    """Erode by ``radius + bound`` with arcs whose chords stay within ``bound`` of the true
    circle: the result lies inside the exact ``radius`` erosion (chords cut inside the
    circle, by at most ``bound``) and contains the exact ``radius + bound`` one.

    Pieces smaller than ``min_area`` are specks like any other; more than one piece left is
    an error unless ``at`` picks one.
    """
    r = radius + bound
    # Sagitta of a chord spanning pi / (2 q): r (1 - cos(pi / (4 q))) <= bound.
    q = max(1, math.ceil(math.pi / (4.0 * math.acos(max(-1.0, 1.0 - bound / r)))))
    eroded = poly.buffer(-r, quad_segs=q, join_style="round")
    pieces = [g for g in shapely.get_parts(eroded) if not g.is_empty]
    if not pieces:
        raise InvalidEnvironmentError(f"{where}: radius {radius:g} m erodes the free region to "
                                      "nothing (no place is that far from every wall)")
    if at is not None:
        mine = [g for g in pieces if g.covers(shapely.Point(at))]
        if not mine:
            raise InvalidEnvironmentError(
                f"{where}: at ({at[0]:g}, {at[1]:g}) is within radius {radius:g} m of a wall")
        return mine[0], q
    big = [g for g in pieces if g.area >= min_area] or pieces
    if len(big) > 1:
        areas = sorted((g.area for g in big), reverse=True)
        raise InvalidEnvironmentError(
            f"{where}: radius {radius:g} m splits the free region into {len(big)} pieces "
            f"(areas {', '.join(f'{a:.3g}' for a in areas[:4])}"
            f"{', ...' if len(areas) > 4 else ''} m²); pass at=(x, y) inside one, or a "
            "smaller radius")
    return big[0], q


def import_map(path: str | Path, *, unknown: str = "wall", at=None, min_area: float | None = None,
               simplify: float | None = None, radius: float = 0.0,
               arc_bound: float | None = None) -> MapImport:
    """Import a ROS occupancy-grid map as an environment, with its provenance.

    Parameters
    ----------
    path : str or Path
        The map's YAML file.
    unknown : {"wall", "free"}
        How unknown pixels count.
    at : (x, y), optional
        A map-frame point (m) in the free component to import. Default: the largest one
        enclosed by walls (the image frame closing any gaps), not the margin outside a
        drawing.
    min_area : float, optional
        Holes (wall islands) and free specks smaller than this (m²) are dropped. Default
        4.5 pixels.
    simplify : float, optional
        Maximum deviation (m) of the simplified walls from the pixel boundary. Default one
        pixel; 0 keeps the exact pixel boundary.
    radius : float
        Robot radius (m): the result is where the robot's centre may go. Should that be
        in several pieces (of at least ``min_area``), ``at`` picks one; without ``at`` it is
        an error naming how many.
    arc_bound : float, optional
        Largest chord-to-arc distance (m) of the erosion's arcs. Default a quarter pixel.

    Returns
    -------
    MapImport

    Examples
    --------
    A 6 x 4 pixel room with a 3 x 2 pixel wall block inside, at 0.5 m per pixel:

    >>> import tempfile
    >>> from PIL import Image
    >>> a = np.full((6, 8), 0, np.uint8); a[1:-1, 1:-1] = 254; a[2:4, 3:6] = 0
    >>> d = Path(tempfile.mkdtemp()); Image.fromarray(a).save(d / "room.png")
    >>> _ = (d / "room.yaml").write_text("image: room.png\\nresolution: 0.5\\n"
    ...                                  "origin: [0, 0, 0]\\n")
    >>> imp = import_map(d / "room.yaml")
    >>> imp.env.outer.tolist(), len(imp.env.holes), imp.hausdorff
    ([[0.5, 0.5], [3.5, 0.5], [3.5, 2.5], [0.5, 2.5]], 1, 0.0)
    """
    where = str(path)
    if unknown not in ("wall", "free"):
        raise ModelFileError(f"unknown={unknown!r}: must be 'wall' or 'free'")
    info = read_map_info(path)
    grid = read_occupancy(info)
    res = grid.resolution
    px_area = res * res
    min_area = DEFAULT_MIN_AREA_PIXELS * px_area if min_area is None else float(min_area)
    simplify = res if simplify is None else float(simplify)
    arc_bound = res / 4 if arc_bound is None else float(arc_bound)
    for name, value in (("min_area", min_area), ("simplify", simplify), ("radius", radius),
                        ("arc_bound", arc_bound)):
        if not (math.isfinite(value) and value >= 0):
            raise ModelFileError(f"{where}: {name} must be a number >= 0, got {value!r}")
    if radius > 0 and arc_bound <= 0:
        raise ModelFileError(f"{where}: arc_bound must be > 0 when radius > 0")
    min_px = min_area / px_area
    free = grid.cells == FREE
    if unknown == "free":
        free |= grid.cells == UNKNOWN
    region = _choose(grid, free, at, max(min_px, 1.0), where)
    bounded = not (region[0].any() or region[-1].any() or region[:, 0].any()
                   or region[:, -1].any())
    dropped = _drop_small_holes(region, min_px)
    pinches = _close_pinches(region)
    if pinches:
        region = _piece_with(region, grid, at)
    pixels = int(region.sum())
    rings = _trace(region)
    outer = [r for r in rings if _ring_area(r) > 0]
    holes = [r for r in rings if _ring_area(r) < 0]
    if len(outer) != 1:
        raise AssertionError(f"traced {len(outer)} outer rings for one component")
    pixel_poly = Polygon(outer[0], holes)
    tol = simplify / res
    env = None
    for attempt in range(6):
        # Halve the bound until the result is a valid environment; the last try (0) is the
        # pixel boundary itself, always valid.
        t = tol / 2**attempt if attempt < 5 else 0.0
        simple, dev = _simplify_rings([outer[0], *holes], t)
        try:
            env = _environment(grid, simple, Path(path), unknown)
        except InvalidEnvironmentError as exc:
            log.info("simplify %.3g px gave an invalid environment (%s); halving", t, exc)
            continue
        if t < tol:
            log.warning("%s: simplification bound lowered from %.3g to %.3g m to keep the "
                        "topology", where, simplify, t * res)
        break
    assert env is not None
    used = t * res
    q = 0
    if radius > 0:
        eroded, q = _erode(env.polygon(), radius, arc_bound, min_area, at, where)
        env = Environment(np.asarray(eroded.exterior.coords),
                          tuple(np.asarray(r.coords) for r in eroded.interiors),
                          name=env.name, description=env.description + f", radius {radius:g} m",
                          source=env.source)
    if not bounded:
        log.info("%s: the free region touches the image frame; the frame is its wall there",
                    where)
    return MapImport(env=env, grid=grid, resolution=res, origin=grid.origin, simplify=used,
                     hausdorff=dev * res, min_area=min_area, holes_dropped=dropped,
                     pinches_closed=pinches, bounded=bounded, pixels=pixels,
                     radius=float(radius), arc_bound=arc_bound if radius > 0 else 0.0,
                     quad_segs=q, pixel_polygon=pixel_poly)


def _piece_with(region: np.ndarray, grid: OccupancyGrid, at) -> np.ndarray:
    """After closing pinches: the piece holding ``at`` (if still free), else the largest."""
    if at is not None:
        labels, _ = label_components(region)
        pix = grid.pixel_of(at)
        if pix is not None and labels[pix]:
            return labels == labels[pix]
    return _largest_piece(region)


def _environment(grid: OccupancyGrid, rings, path: Path, unknown: str) -> Environment:
    outer, *holes = rings
    h, w = grid.shape
    desc = (f"ROS map {path.name}: {w}x{h} px at {grid.resolution:g} m/px, origin "
            f"{list(grid.origin)}, unknown={unknown}")
    return Environment(grid.to_map(outer), tuple(grid.to_map(r) for r in holes),
                       name=path.stem, description=desc, source=str(path))


def load_map(path: str | Path, *, unknown: str = "wall", at=None, min_area: float | None = None,
             simplify: float | None = None, radius: float = 0.0) -> Environment:
    """The environment of a ROS map (see :func:`import_map`, which also returns provenance).

    Examples
    --------
    >>> import tempfile
    >>> from PIL import Image
    >>> a = np.zeros((5, 5), np.uint8); a[1:-1, 1:-1] = 255
    >>> d = Path(tempfile.mkdtemp()); Image.fromarray(a).save(d / "box.pgm")
    >>> _ = (d / "box.yaml").write_text("image: box.pgm\\nresolution: 1\\norigin: [0, 0, 0]\\n")
    >>> load_map(d / "box.yaml").outer.tolist()
    [[1.0, 1.0], [4.0, 1.0], [4.0, 4.0], [1.0, 4.0]]
    """
    return import_map(path, unknown=unknown, at=at, min_area=min_area, simplify=simplify,
                      radius=radius).env


# ------------------------------------------------------------------------------ figure
def plot_map_import(imp: MapImport, *, ax=None, title: str | None = None):
    """Draw the imported polygon over the map image, axes in map metres; returns the Axes.

    Free pixels are white, unknown grey, occupied black; the outer ring is blue, holes red.
    With a non-zero yaw the image is drawn unrotated (origin at its lower-left corner) and
    the polygon is rotated back onto it, so the two always line up.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    grid = imp.grid
    h, w = grid.shape
    if ax is None:
        fig = Figure(figsize=(7, 7 * h / max(w, 1)))
        ax = fig.add_subplot()
    shade = np.array([255, 0, 205], dtype=np.uint8)[grid.cells]
    x0, y0 = grid.origin[:2]
    r = grid.resolution
    yaw = grid.origin[2]
    ax.imshow(shade, cmap="gray", vmin=0, vmax=255, extent=(x0, x0 + w * r, y0, y0 + h * r),
              interpolation="nearest", origin="upper")

    def draw(ring, color):
        xy = np.asarray(ring, dtype=float)
        if yaw != 0.0:  # the image is drawn unrotated: rotate the polygon back onto it
            xy = grid.to_pixel(xy) * r + np.asarray([x0, y0])
        xy = np.vstack([xy, xy[:1]])
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=0.8)

    draw(imp.env.outer, "tab:blue")
    for hole in imp.env.holes:
        draw(hole, "tab:red")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or (f"{imp.env.name}: {imp.env.n_edges} vertices, "
                           f"{len(imp.env.holes)} holes, Hausdorff {imp.hausdorff:.3g} m"))
    return ax
