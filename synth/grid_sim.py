"""Bouncing robots simulated on the occupancy grid itself, not on the imported polygon.

The check that a plan made on an imported map holds on the *map*: rays are marched through
the pixels (Amanatides-Woo DDA, vectorised over robots) until the robot's centre enters a
blocked cell. It shares nothing with the polygon pipeline (no tracing, no simplification, no
shapely), which is the point: DESIGN's "a solver's word is not proof" applied to the import.

Blocked cells are the occupied ones (and unknown ones unless ``unknown="free"``), and the
image frame. For a disc robot of radius R the occupied mask is dilated first: a cell is
blocked when some point of it is within R of an occupied pixel square, so the reported
contact is never later than the true one and at most one pixel diagonal earlier.

:func:`simulate_plan_on_grid` flies robots through a plan's stages this way: the check that
a plan made on the imported polygon (eroded for a disc) reaches its walls on the map itself.

Why a module of its own: it is the validation stage (after the planners) and imports only the
grid record of :mod:`synth.occupancy`; plans come in as plan-file objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.occupancy import FREE, UNKNOWN, OccupancyGrid

__all__ = ["GridWorld", "GridHits", "GridPlanRun", "grid_world", "fine_grid", "cast_rays",
           "simulate_plan_on_grid"]


@dataclass(frozen=True, eq=False)
class GridWorld:
    """A blocked-cell mask ready for ray marching (row 0 at the top, like the image).

    ``blocked`` is padded by one cell of wall on every side, so the frame is a wall and
    ``blocked[r + 1, c + 1]`` is image pixel ``(r, c)``.
    """

    grid: OccupancyGrid
    blocked: np.ndarray
    radius: float = 0.0


@dataclass(frozen=True, eq=False)
class GridHits:
    """Where rays first touch a blocked cell.

    Attributes
    ----------
    points : ndarray, shape (n, 2)
        Contact points of the robot's centre, map frame (m).
    cells : ndarray of int, shape (n, 2)
        ``(row, col)`` image pixel entered (-1 or H / W: the image frame).
    normals : ndarray, shape (n, 2)
        Unit normal of the pixel face crossed, pointing back into free space (map frame).
    distances : ndarray, shape (n,)
        Travel from the start (m).
    free_from : ndarray, shape (n,), optional
        Travel (m) until the ray first entered a free cell (0 for a start in free space).
    """

    points: np.ndarray
    cells: np.ndarray
    normals: np.ndarray
    distances: np.ndarray
    free_from: np.ndarray | None = None


def _dilate_rows(mask: np.ndarray, w: int) -> np.ndarray:
    """Each row's cells within ``w`` columns of a True cell (a sliding window by cumsum)."""
    h, n = mask.shape
    c = np.zeros((h, n + 2 * w + 1), dtype=np.int64)
    c[:, w + 1 : w + 1 + n] = mask
    c = np.cumsum(c, axis=1)
    return (c[:, 2 * w + 1 :] - c[:, : n]) > 0


def fine_grid(grid: OccupancyGrid, factor: int) -> OccupancyGrid:
    """``grid`` with every pixel split into ``factor`` x ``factor`` pixels (same frame).

    >>> g = OccupancyGrid(np.array([[1, 0]], np.uint8), 1.0, (0.0, 0.0, 0.0))
    >>> fine_grid(g, 2).cells.tolist(), fine_grid(g, 2).resolution
    ([[1, 1, 0, 0], [1, 1, 0, 0]], 0.5)
    """
    if factor == 1:
        return grid
    cells = np.kron(grid.cells, np.ones((factor, factor), dtype=np.uint8))
    return OccupancyGrid(cells, grid.resolution / factor, grid.origin, source=grid.source)


def grid_world(grid: OccupancyGrid, *, radius: float = 0.0, unknown: str = "wall",
               supersample: int = 1) -> GridWorld:
    """The blocked mask for a robot of ``radius`` (m).

    ``supersample`` splits every pixel into that many per side first, so that a disc's
    dilated mask is conservative by at most a *fine* pixel's diagonal (the map itself is
    unchanged: every fine pixel keeps its pixel's class).

    Examples
    --------
    One occupied pixel at the left of the middle row of a 5 x 6 map, 1 m pixels; the
    frame is a wall too:

    >>> cells = np.zeros((5, 6), np.uint8); cells[2, 0] = 1
    >>> g = OccupancyGrid(cells, 1.0, (0.0, 0.0, 0.0))
    >>> grid_world(g).blocked[3, 1:-1].astype(int).tolist()
    [1, 0, 0, 0, 0, 0]
    >>> grid_world(g, radius=0.9).blocked[3, 1:-1].astype(int).tolist()
    [1, 1, 0, 0, 0, 1]
    """
    if unknown not in ("wall", "free"):
        raise ValueError(f"unknown={unknown!r}: must be 'wall' or 'free'")
    if not (math.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius must be a number >= 0, got {radius!r}")
    grid = fine_grid(grid, int(supersample))
    wall = grid.cells != FREE
    if unknown == "free":
        wall &= grid.cells != UNKNOWN
    h, w = wall.shape
    k = int(math.floor(radius / grid.resolution)) + 1 if radius > 0 else 0
    base = np.ones((h + 2 + 2 * k, w + 2 + 2 * k), dtype=bool)  # frame and beyond: wall
    base[1 + k : 1 + k + h, 1 + k : 1 + k + w] = wall
    out = base[k : k + h + 2, k : k + w + 2].copy()
    r_px = radius / grid.resolution
    # Gap between two unit squares whose indices differ by (dy, dx): the disc of radius R
    # around any point of one square reaches the other when the gap is <= R.
    # Per row offset dy the reachable column offsets form one window |dx| <= half: a row
    # shift and a sliding-window dilation each, instead of one shift per (dy, dx).
    for dy in range(-k, k + 1):
        a = max(abs(dy) - 1, 0)
        if a > r_px:
            continue
        half = int(math.floor(math.sqrt(max(r_px * r_px - a * a, 0.0)))) + 1
        half = min(half, k)
        rows = base[k + dy : k + dy + h + 2]
        out |= _dilate_rows(rows, half)[:, k : k + w + 2]
    out.setflags(write=False)
    return GridWorld(grid, out, float(radius))


def cast_rays(world: GridWorld, starts, headings) -> GridHits:
    """March rays from map points with headings (rad, map frame) to the first blocked cell.

    A start on a wall (a contact point of a previous bounce) is fine: blocked cells are
    passed until the ray has been in a free cell, then the next blocked one stops it.

    Examples
    --------
    A 3 x 4 room of free pixels inside a one-pixel wall, 1 m per pixel:

    >>> cells = np.ones((5, 6), np.uint8); cells[1:-1, 1:-1] = 0
    >>> w = grid_world(OccupancyGrid(cells, 1.0, (0.0, 0.0, 0.0)))
    >>> hit = cast_rays(w, [[1.0, 2.5]], [0.0])
    >>> hit.points.tolist(), hit.cells.tolist(), hit.normals.tolist()
    ([[5.0, 2.5]], [[2, 5]], [[-1.0, 0.0]])
    """
    grid = world.grid
    h, w = grid.shape
    p = grid.to_pixel(np.atleast_2d(np.asarray(starts, dtype=float)))
    th = np.atleast_1d(np.asarray(headings, dtype=float)) - grid.origin[2]
    n = len(p)
    d = np.stack([np.cos(th), np.sin(th)], axis=1)
    # Pixel coordinates run up; the padded mask's row index of pixel v-cell j is h - j.
    step = np.where(d >= 0, 1, -1).astype(np.int64)
    with np.errstate(divide="ignore"):
        t_delta = np.where(d != 0, 1.0 / np.abs(d), np.inf)
    # The starting cell: the one the ray enters from the start point (ties on a pixel line
    # are resolved in the direction of travel).
    cell = np.floor(p).astype(np.int64)
    on_line = p == np.floor(p)
    cell = np.where(on_line & (d < 0), cell - 1, cell)
    nxt = np.where(d > 0, cell + 1, cell).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_max = np.where(d != 0, (nxt - p) / d, np.inf)
    t_max = np.where(np.isnan(t_max), np.inf, t_max)
    t_hit = np.full(n, np.nan)
    face = np.zeros(n, dtype=np.int64)  # 0: crossed a vertical line (x face), 1: horizontal
    live = np.ones(n, dtype=bool)
    blocked = world.blocked
    # A ray stops at a blocked cell only after it has been in a free one: a start on (or,
    # for a disc, just inside the dilation of) the wall it bounced from is left first.
    escaped = np.zeros(n, dtype=bool)
    t_free = np.zeros(n)
    limit = 4 * (h + w) + 8
    for _ in range(limit):
        idx = np.nonzero(live)[0]
        if not len(idx):
            break
        c = cell[idx]
        inside = (c[:, 0] >= -1) & (c[:, 0] <= w) & (c[:, 1] >= -1) & (c[:, 1] <= h)
        rows = np.clip(h - c[:, 1], 0, h + 1)
        cols = np.clip(c[:, 0] + 1, 0, w + 1)
        wall = blocked[rows, cols]
        stop = ~inside | (wall & escaped[idx])
        first = idx[~wall & ~escaped[idx]]  # entering free space now: where it left the wall
        t_free[first] = np.nan_to_num(t_hit[first], nan=0.0)
        escaped[idx] |= ~wall
        done = idx[stop]
        live[done] = False
        go = idx[~stop]
        axis = np.where(t_max[go, 0] <= t_max[go, 1], 0, 1)
        t_hit[go] = t_max[go, axis]
        face[go] = axis
        cell[go, axis] += step[go, axis]
        t_max[go, axis] += t_delta[go, axis]
    # t_hit holds the parameter where the last cell (the blocked one) was entered.
    pts_px = p + d * t_hit[:, None]
    # Snap the crossed coordinate onto its pixel line: exact contacts on axis walls.
    rows_ = np.arange(n)
    pts_px[rows_, face] = np.where(d[rows_, face] > 0, cell[rows_, face],
                                   cell[rows_, face] + 1)
    normal_px = np.zeros((n, 2))
    normal_px[rows_, face] = -step[rows_, face]
    c, s = math.cos(grid.origin[2]), math.sin(grid.origin[2])
    normals = normal_px @ np.array([[c, -s], [s, c]]).T
    cells = np.stack([h - 1 - cell[:, 1], cell[:, 0]], axis=1)
    return GridHits(points=grid.to_map(pts_px), cells=cells, normals=normals,
                    distances=t_hit * grid.resolution, free_from=t_free * grid.resolution)


@dataclass(frozen=True, eq=False)
class GridPlanRun:
    """Robots flown through a plan's stages on the grid (:func:`simulate_plan_on_grid`).

    Attributes
    ----------
    robots : int
        Robots started.
    failed_stage : ndarray of int, shape (robots,)
        The stage whose target wall the robot missed (0-based), -1 for a robot that reached
        the goal set.
    contacts : ndarray, shape (robots, stages, 2)
        Each robot's centre at each contact (map frame, m); NaN after a failure.
    wall_contacts : ndarray, shape (robots, stages, 2)
        The same contacts on the real walls: the centre moved by the radius against the face
        normal (equal to ``contacts`` for a point robot).
    miss : ndarray, shape (robots,)
        Distance (m) from the failing contact to the stage's target piece (0 when reached).
    """

    robots: int
    failed_stage: np.ndarray
    contacts: np.ndarray
    wall_contacts: np.ndarray
    miss: np.ndarray

    @property
    def failures(self) -> int:
        """Robots that missed some stage's target."""
        return int((self.failed_stage >= 0).sum())

    @property
    def failure_rate(self) -> float:
        return self.failures / max(self.robots, 1)


def _piece_distance(p: np.ndarray, a, b, lo: float, hi: float) -> np.ndarray:
    """Distance from points p (n, 2) to the piece [lo, hi] (arc lengths) of segment a -> b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ln = float(np.hypot(*(b - a)))
    t = (b - a) / ln
    s = np.clip((p - a) @ t, lo, hi)
    q = a + s[:, None] * t
    return np.hypot(*(p - q).T)


def _edges(env: dict | None) -> np.ndarray:
    """The polygon's edges (k, 2, 2) from a plan file's environment (empty without one)."""
    if not env:
        return np.zeros((0, 2, 2))
    out = []
    for ring in [env["outer"], *env.get("holes", [])]:
        r = np.asarray(ring, float)
        out.append(np.stack([r, np.roll(r, -1, axis=0)], axis=1))
    return np.concatenate(out)


def _wall_of(edges: np.ndarray, a, b, tol: float):
    """The polygon edge the segment a -> b lies on (the robot's wall), else a -> b itself."""
    if len(edges):
        d = edges[:, 1] - edges[:, 0]
        ln = np.hypot(d[:, 0], d[:, 1])
        off = [np.abs(d[:, 0] * (p[1] - edges[:, 0, 1]) - d[:, 1] * (p[0] - edges[:, 0, 0]))
               / ln for p in (a, b)]
        t = [((p - edges[:, 0]) * d).sum(1) / ln for p in (a, b)]
        on = ((off[0] <= tol) & (off[1] <= tol) & (t[0] >= -tol) & (t[1] <= ln + tol)
              & (t[1] > t[0]))
        if on.any():
            k = int(np.argmin(np.where(on, off[0] + off[1], np.inf)))
            return edges[k, 0], edges[k, 1]
    return a, b




def _leave_own_wall(world: GridWorld, pos, th, a, b, reach: float, target,
                    shift: float = 0.0) -> GridHits:
    """:func:`cast_rays`, passing through contacts within ``reach`` of the departure wall.

    The polygon's wall is straight; the map's is a pixel staircase within ``reach`` of it,
    whose steps a ray leaving at a shallow angle meets at once. The plan's robot stands on
    the wall the map describes to within ``reach``, and that wall cannot stop it: a contact
    that close to the segment it leaves (from ``a`` to ``b``) is passed and the march goes
    on along the same ray. Every other contact counts, and so does one that is also within
    ``reach`` of the stage's ``target`` piece ``(a, b, lo, hi)`` (a corner shared by both).
    Contacts are judged at the centre less ``shift`` along the face normal (the disc's
    touching point, for plans made for a point).
    """
    hit = cast_rays(world, pos, th)
    pts, cells, normals, dist = (np.array(x) for x in (hit.points, hit.cells, hit.normals,
                                                       hit.distances))
    todo = np.arange(len(pts))
    h, w = world.grid.shape
    for _ in range(2 * (h + w)):  # a ray meets at most one step per pixel row or column
        at = pts[todo] - shift * normals[todo]
        own = _piece_distance(at, a, b, 0.0, float(np.hypot(*(b - a)))) <= reach
        own &= _piece_distance(at, *target) > reach
        todo = todo[own]
        if not len(todo):
            break
        # Restart just past the face it stopped on, inside the step: the march then passes
        # the step's blocked cells and goes on from the next free one.
        nudge = 1e-6 * world.grid.resolution
        d = np.stack([np.cos(th[todo]), np.sin(th[todo])], axis=1)
        start = pts[todo] + nudge * d
        again = cast_rays(world, start, th[todo])
        # Through a step of the wall only: where the ray comes out into free space again must
        # still be within ``reach`` of that wall (else it went through a corner: the contact
        # stands and the robot has missed, or reached, whatever it hit).
        out = start + d * again.free_from[:, None]
        hugs = _piece_distance(out - shift * normals[todo], a, b, 0.0,
                               float(np.hypot(*(b - a)))) <= reach
        todo = todo[hugs]
        pts[todo], cells[todo] = again.points[hugs], again.cells[hugs]
        normals[todo] = again.normals[hugs]
        dist[todo] += again.distances[hugs]
    return GridHits(points=pts, cells=cells, normals=normals, distances=dist)


def simulate_plan_on_grid(plan, world: GridWorld, *, robots: int = 200, seed: int = 0,
                          reach: float, judge: str = "centre") -> GridPlanRun:
    """Fly robots through a navigation plan on the occupancy grid (not on its polygon).

    Every robot starts at a uniform random point of the plan's start set; at each stage it
    picks a uniform random heading in the stage's action interval, measured from the
    direction of the wall it stands on as the plan names it (the stage's ``from_endpoints``),
    and moves until its centre enters a blocked cell of ``world`` (:func:`cast_rays`; for a
    disc the mask is dilated by its radius). It has reached the stage's target when that
    contact lies within ``reach`` of the target piece (the last stage's: the goal interval);
    otherwise it fails there. The next stage leaves from the contact itself. A contact within
    ``reach`` of the wall the robot leaves (the polygon edge under the stage's source, when the
    plan carries its environment) is a pixel step of that wall, not a bounce: the march goes
    on through it (the polygon's straight wall is what the robot stands on).

    Parameters
    ----------
    plan : Plan or dict
        A navigation plan (or its plan-file object) made on the map's polygon (for a disc
        robot: on the polygon eroded by the radius, so positions are the centre's).
    world : GridWorld
        :func:`grid_world` of the map, with the robot's radius.
    robots : int
        How many robots.
    seed : int
        Random seed (starts and headings).
    reach : float
        How far (m) a contact may lie from the target piece and still be on it: the
        polygon's deviation from the pixel walls (the import's Hausdorff distance, plus the
        erosion's arc bound for a disc) plus the march's own error (none on a pixel face
        for a point, up to a pixel diagonal earlier for a disc).
    judge : {"centre", "wall"}
        ``"centre"`` (a plan for the centre: made on the eroded polygon): the plan's points
        are the centre's, and so are the contacts judged. ``"wall"`` (a plan made for a
        point, flown by a disc): the plan's points are on the real walls; the disc starts
        with its centre the radius off the start wall, and a stage reaches its target when
        the point where the disc touches (the centre less the radius along the face
        normal) is within ``reach`` of it.

    Returns
    -------
    GridPlanRun

    Examples
    --------
    A 4 x 4 m room of 1 m pixels (walls all round); a plan from the floor straight up to the
    ceiling:

    >>> cells = np.ones((6, 6), np.uint8); cells[1:-1, 1:-1] = 0
    >>> w = grid_world(OccupancyGrid(cells, 1.0, (0.0, 0.0, 0.0)))
    >>> plan = {"start": {"endpoints": [[1, 1], [5, 1]], "interval": [1, 3]},
    ...         "goal": {"endpoints": [[5, 5], [1, 5]], "interval": [0, 4]},
    ...         "stages": [{"from_endpoints": [[1, 1], [5, 1]],
    ...                     "to_endpoints": [[5, 5], [1, 5]], "actions": [1.4, 1.7]}]}
    >>> run = simulate_plan_on_grid(plan, w, robots=50, reach=1e-9)
    >>> run.failures, bool(np.allclose(run.contacts[:, 0, 1], 5.0))
    (0, True)
    """
    d = plan.to_dict() if hasattr(plan, "to_dict") else plan
    stages = d.get("stages") or []
    n, m = int(robots), len(stages)
    rng = np.random.default_rng(seed)
    contacts = np.full((n, m, 2), np.nan)
    walls = np.full((n, m, 2), np.nan)
    failed = np.full(n, -1, dtype=np.int64)
    miss = np.zeros(n)
    if m == 0 or n == 0:
        return GridPlanRun(n, failed, contacts, walls, miss)
    edges = _edges(d.get("environment"))
    s0, s1 = (np.asarray(p, float) for p in d["start"]["endpoints"])
    lo, hi = d["start"]["interval"]
    if judge not in ("centre", "wall"):
        raise ValueError(f"judge={judge!r}: must be 'centre' or 'wall'")
    by_wall = judge == "wall"
    tan = (s1 - s0) / np.hypot(*(s1 - s0))
    pos = s0 + rng.uniform(lo, hi, n)[:, None] * tan
    if by_wall:  # the disc's centre, the radius off its start wall into free space
        pos = pos + world.radius * np.array([-tan[1], tan[0]])
    alive = np.ones(n, dtype=bool)
    for k, st in enumerate(stages):
        a, b = (np.asarray(p, float) for p in st["from_endpoints"])
        base = math.atan2(b[1] - a[1], b[0] - a[0])
        th = base + rng.uniform(st["actions"][0], st["actions"][1], n)
        idx = np.nonzero(alive)[0]
        if not len(idx):
            break
        ta, tb = (np.asarray(p, float) for p in st["to_endpoints"])
        if k == m - 1:
            glo, ghi = d["goal"]["interval"]
        else:
            glo, ghi = 0.0, float(np.hypot(*(tb - ta)))
        wa, wb = _wall_of(edges, a, b, reach)
        shift = world.radius if by_wall else 0.0
        hit = _leave_own_wall(world, pos[idx], th[idx], wa, wb, reach, (ta, tb, glo, ghi),
                              shift)
        judged = hit.points - shift * hit.normals
        dist = _piece_distance(judged, ta, tb, glo, ghi)
        ok = dist <= reach
        contacts[idx, k] = hit.points
        walls[idx, k] = hit.points - world.radius * hit.normals
        bad = idx[~ok]
        failed[bad] = k
        miss[bad] = dist[~ok]
        alive[bad] = False
        pos[idx] = hit.points
    return GridPlanRun(n, failed, contacts, walls, miss)
