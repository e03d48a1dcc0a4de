"""Bouncing robots simulated on the occupancy grid itself, not on the imported polygon.

The check that a plan made on an imported map holds on the *map*: rays are marched through
the pixels (Amanatides-Woo DDA, vectorised over robots) until the robot's centre enters a
blocked cell. It shares nothing with the polygon pipeline (no tracing, no simplification, no
shapely), which is the point: DESIGN's "a solver's word is not proof" applied to the import.

Blocked cells are the occupied ones (and unknown ones unless ``unknown="free"``), and the
image frame. For a disc robot of radius R the occupied mask is dilated first: a cell is
blocked when some point of it is within R of an occupied pixel square, so the reported
contact is never later than the true one and at most one pixel diagonal earlier.

Why a module of its own: it is the validation stage (after the planners), imports only the
grid record of :mod:`synth.occupancy`, and will grow the plan rollout on the grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.occupancy import FREE, UNKNOWN, OccupancyGrid

__all__ = ["GridWorld", "GridHits", "grid_world", "cast_rays"]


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
    """

    points: np.ndarray
    cells: np.ndarray
    normals: np.ndarray
    distances: np.ndarray


def grid_world(grid: OccupancyGrid, *, radius: float = 0.0, unknown: str = "wall") -> GridWorld:
    """The blocked mask for a robot of ``radius`` (m).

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
    for dy in range(-k, k + 1):
        for dx in range(-k, k + 1):
            if (dy, dx) == (0, 0):
                continue
            gap = math.hypot(max(abs(dy) - 1, 0), max(abs(dx) - 1, 0))
            if gap <= r_px:
                out |= base[k + dy : k + dy + h + 2, k + dx : k + dx + w + 2]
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
                    distances=t_hit * grid.resolution)
