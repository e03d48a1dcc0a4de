"""Occupancy grid to environment: the free region's boundary, simplified with a bound.

The import (:func:`import_map`) takes one 4-connected free component of a grid
(:mod:`synth.occupancy`), traces its pixel boundary exactly (outer ring and holes, the image
frame counting as wall), drops specks and holes below ``min_area``, simplifies the pixel
staircases to straight walls within a bound ``simplify`` while keeping long axis-parallel
walls exact and the topology intact, measures the Hausdorff distance it actually caused,
optionally erodes by a robot radius, and rotates the result into the map frame.
"""

from __future__ import annotations

import hashlib
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import MultiLineString, Polygon

from synth.environment import Environment
from synth.errors import InvalidEnvironmentError, ModelFileError
from synth.occupancy import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    label_components,
    read_map_info,
    read_occupancy,
)

__all__ = ["MapImport", "import_map", "load_map"]

log = logging.getLogger(__name__)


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
        Obstacle islands below ``min_area`` turned free. A radius import still erodes
        around them (a disc's rim can touch a speck that a point robot may ignore).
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
            why = (f"is within radius {radius:g} m of a wall" if poly.covers(shapely.Point(at))
                   else "is not in the free region")
            raise InvalidEnvironmentError(f"{where}: at ({at[0]:g}, {at[1]:g}) {why}")
        return mine[0], q
    big = [g for g in pieces if g.area >= min_area] or pieces
    if len(big) > 1:
        areas = sorted((g.area for g in big), reverse=True)
        raise InvalidEnvironmentError(
            f"{where}: radius {radius:g} m splits the free region into {len(big)} pieces "
            f"(areas {', '.join(f'{a:.3g}' for a in areas[:4])}"
            f"{', ...' if len(areas) > 4 else ''} m²); give a point inside one (--at X,Y, or "
            "at=(x, y) from Python), or a smaller radius")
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
        4.5 pixels. With ``radius`` > 0 dropped wall islands still count as obstacles: the
        erosion keeps the robot's centre ``radius`` away from their pixels.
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
    # The CLI imports a map to load it and again for its provenance (the clearance): the
    # last import is kept, keyed by both files' contents and every option.
    key = (_file_state(path), _file_state(info.image), unknown,
           None if at is None else tuple(float(v) for v in np.ravel(at)), min_area, simplify,
           radius, arc_bound)
    last = _LAST_IMPORT[0]
    if last is not None and last[0] == key and None not in key[:2]:
        return last[1]
    imp = _import(path, info, where, unknown, at, min_area, simplify, radius, arc_bound)
    _LAST_IMPORT[0] = (key, imp)
    return imp


#: import_map's last (key, MapImport), replaced whole.
_LAST_IMPORT: list = [None]


def _file_state(path) -> tuple | None:
    """A file's resolved path and the digest of its bytes (None when it cannot be read):
    modification times can repeat within a clock tick, contents cannot fool a digest."""
    try:
        p = Path(path).resolve()
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError:
        return None
    return (str(p), digest)


def _import(path, info, where, unknown, at, min_area, simplify, radius, arc_bound) -> MapImport:
    """:func:`import_map` after its map file is read."""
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
    walls_before = ~region
    dropped = _drop_small_holes(region, min_px)
    specks = walls_before & region  # wall pixels the drop turned free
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
        # A speck too small to be a wall for a point is still an obstacle a disc's rim can
        # touch: the erosion dilates it by the radius like any hole (found on the warehouse,
        # where radius plans flown as a disc hit dropped specks).
        free_poly = env.polygon()
        if dropped:
            free_poly = free_poly.difference(_speck_hulls(specks, grid))
        eroded, q = _erode(free_poly, radius, arc_bound, min_area, at, where)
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


def _speck_hulls(mask: np.ndarray, grid: OccupancyGrid):
    """Each 8-connected wall speck of ``mask`` as the map-frame convex hull of its pixels.

    The hull covers the speck (so keeping the centre off it keeps it off the pixels) and is
    one clean polygon even where pixels meet only at a corner (whose dilations would share
    a vertex and leave a zero-length edge)."""
    labels, n = label_components(mask, connectivity=8)
    h = mask.shape[0]
    rows, cols = np.nonzero(labels)             # the speck pixels once, grouped by speck
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")
    u, v = cols[order].astype(float), (h - 1 - rows[order]).astype(float)
    corners = grid.to_map(np.stack([np.stack([u + du, v + dv], -1)
                                    for du in (0, 1) for dv in (0, 1)], 1))  # (pixels, 4, 2)
    cuts = np.searchsorted(lab[order], np.arange(2, n + 1))
    return shapely.union_all([shapely.MultiPoint(c.reshape(-1, 2)).convex_hull
                              for c in np.split(corners, cuts)])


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
