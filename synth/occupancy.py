"""Occupancy-grid maps: reading a ROS map_server YAML and its image, labelling free space.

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

:mod:`synth.map_import` turns a grid into an environment. Only numpy, PyYAML and Pillow are
used here.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synth.errors import ModelFileError
from synth.geometry import readonly

__all__ = [
    "FREE", "OCCUPIED", "UNKNOWN", "MapInfo", "OccupancyGrid", "read_map_info",
    "read_occupancy", "label_components", "write_map",
]

log = logging.getLogger(__name__)

#: Cell classes of :attr:`OccupancyGrid.cells`.
FREE, OCCUPIED, UNKNOWN = 0, 1, 2


MODES = ("trinary", "scale", "raw")

#: nav2 map_saver's defaults, used when a YAML leaves a threshold or negate out.
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196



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
        object.__setattr__(self, "cells", readonly(self.cells, np.uint8))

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


def write_map(yaml_path: str | Path, cells: np.ndarray, resolution: float,
              origin=(0.0, 0.0, 0.0)) -> Path:
    """Write classified cells as a ROS map: a trinary PGM beside a YAML naming it.

    Free cells are written 254, occupied 0, unknown 205 (map_saver's shades), with the
    default thresholds, so :func:`read_occupancy` reads the same cells back. Used to make
    maps in tests and benchmarks (a crop of a real map, a synthetic room).

    Examples
    --------
    >>> import tempfile
    >>> cells = np.array([[OCCUPIED, FREE], [UNKNOWN, FREE]], np.uint8)
    >>> y = write_map(Path(tempfile.mkdtemp()) / "m.yaml", cells, 0.05, (1.0, 2.0, 0.0))
    >>> read_occupancy(y).cells.tolist(), read_map_info(y).origin
    ([[1, 0], [2, 0]], (1.0, 2.0, 0.0))
    """
    from PIL import Image

    yaml_path = Path(yaml_path)
    shade = np.array([254, 0, 205], dtype=np.uint8)[np.asarray(cells, dtype=np.uint8)]
    image = yaml_path.with_suffix(".pgm")
    Image.fromarray(shade).save(image)
    x, y, yaw = (float(v) for v in origin)
    yaml_path.write_text(f"image: {image.name}\nresolution: {float(resolution)!r}\n"
                         f"origin: [{x!r}, {y!r}, {yaw!r}]\nnegate: 0\n"
                         f"occupied_thresh: {DEFAULT_OCCUPIED_THRESH}\n"
                         f"free_thresh: {DEFAULT_FREE_THRESH}\nmode: trinary\n")
    return yaml_path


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
