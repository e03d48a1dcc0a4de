"""The ray shooter's prepared boundary and the uniform grid it walks (:mod:`synth.raycast`).

:func:`prepare` turns segment arrays into a :class:`Boundary` (directions, lengths, the
successor of every segment for the vertex rule); :func:`build_grid` buckets the segments into
a uniform grid sized to the input, with per-cell clearance so a walk can skip empty space;
:func:`walk_start` enters a batch of rays into the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Boundary", "Grid", "successors", "prepare", "clearance", "build_grid", "walk_start"]


def successors(starts: np.ndarray, ends: np.ndarray, tol: float) -> np.ndarray:
    """For each segment, the segment starting where it ends (-1 if none): exact match first,
    then the nearest start within ``tol``."""
    s_key = starts[:, 0] + 1j * starts[:, 1]  # complex sorts lexicographically (x, then y)
    e_key = ends[:, 0] + 1j * ends[:, 1]
    order = np.argsort(s_key, kind="stable")
    pos = np.clip(np.searchsorted(s_key[order], e_key), 0, len(order) - 1)
    nxt = np.where(s_key[order][pos] == e_key, order[pos], -1).astype(np.int64)
    loose = np.nonzero(nxt < 0)[0]
    if len(loose):
        d = np.hypot(ends[loose, None, 0] - starts[None, :, 0],
                     ends[loose, None, 1] - starts[None, :, 1])
        j = np.argmin(d, axis=1)
        ok = d[np.arange(len(loose)), j] <= tol
        nxt[loose[ok]] = j[ok]
    return nxt


@dataclass(frozen=True)
class Boundary:
    """Segments prepared for shooting: vertex table and the maps between the two."""

    verts: np.ndarray  # (V, 2): segment starts, then the ends that start no segment
    vx: np.ndarray  # (V,) its columns, contiguous
    vy: np.ndarray
    end_vertex: np.ndarray  # (M,) vertex index of each segment's end
    owner: np.ndarray  # (V,) segment a vertex hit is reported on
    owner_pos: np.ndarray  # (V,) its position there (0, or the length for a dangling end)
    starts: np.ndarray
    ends: np.ndarray
    ex: np.ndarray  # (M,) columns of ends, contiguous
    ey: np.ndarray
    length: np.ndarray


def prepare(starts, ends, next_index, tol) -> Boundary:
    m = len(starts)
    nxt = successors(starts, ends, tol) if next_index is None else next_index
    dangling = np.nonzero(nxt < 0)[0]
    end_vertex = nxt.copy()
    end_vertex[dangling] = m + np.arange(len(dangling))
    length = np.hypot(*(ends - starts).T)
    verts = np.concatenate([starts, ends[dangling]])
    return Boundary(
        verts=verts,
        vx=np.ascontiguousarray(verts[:, 0]),
        vy=np.ascontiguousarray(verts[:, 1]),
        end_vertex=end_vertex,
        owner=np.concatenate([np.arange(m), dangling]).astype(np.int64),
        owner_pos=np.concatenate([np.zeros(m), length[dangling]]),
        starts=starts,
        ends=ends,
        ex=np.ascontiguousarray(ends[:, 0]),
        ey=np.ascontiguousarray(ends[:, 1]),
        length=length,
    )


@dataclass(frozen=True)
class Grid:
    """Uniform grid over the segments' bounding box, listing the segments near each cell."""

    lo: np.ndarray  # (2,) lower corner
    h: float  # cell size
    shape: tuple  # (gx, gy)
    max_list: int  # the longest cell list
    clear: np.ndarray  # (gx * gy,) Chebyshev distance in cells to the nearest listed cell
    # Cell c's list minus what the neighbour a ray came from lists: entry list s of cell c
    # is new_items[new_off[s * gx * gy + c]:...], s = 0 (entered moving +x), 1 (-x), 2 (+y),
    # 3 (-y); s = 4 is the whole list (first cell, or after a jump).
    new_off: np.ndarray
    new_items: np.ndarray


def clearance(count: np.ndarray, gx: int, gy: int) -> np.ndarray:
    """Chebyshev distance (in cells) from every cell to the nearest non-empty one."""
    occ = (count > 0).reshape(gx, gy)
    dist = np.where(occ, 0, gx + gy).astype(np.int64)
    reach = occ.copy()
    for r in range(1, max(gx, gy)):
        if reach.all():
            break
        grown = reach.copy()
        grown[1:, :] |= reach[:-1, :]
        grown[:-1, :] |= reach[1:, :]
        grown[:, 1:] |= grown[:, :-1].copy()
        grown[:, :-1] |= grown[:, 1:].copy()
        dist[grown & ~reach] = r
        reach = grown
    return dist.reshape(-1)


def build_grid(b: Boundary, margin: float, cells: int | None) -> Grid:
    m = len(b.starts)
    pts = np.concatenate([b.starts, b.ends])
    lo = pts.min(axis=0) - 2 * margin
    span = pts.max(axis=0) + 2 * margin - lo
    if cells is None:
        # About two cells per segment; a handful of segments is cheapest as one dense block.
        cells = 1 if m <= 24 else 2 * m
    h = float(max(span.max(), 1e-300) if cells <= 1 else
              max(np.sqrt(span[0] * span[1] / cells), span.max() / cells, 1e-300))
    gx, gy = (max(1, int(np.ceil(s / h))) for s in span)
    e = b.ends
    # Cells overlapping each segment's bounding box inflated by the margin...
    c0 = np.floor((np.minimum(b.starts, e) - margin - lo) / h).astype(np.int64)
    c1 = np.floor((np.maximum(b.starts, e) + margin - lo) / h).astype(np.int64)
    c0 = np.clip(c0, 0, [gx - 1, gy - 1])
    c1 = np.clip(c1, 0, [gx - 1, gy - 1])
    nx, ny = c1[:, 0] - c0[:, 0] + 1, c1[:, 1] - c0[:, 1] + 1
    cnt = nx * ny
    seg = np.repeat(np.arange(m), cnt)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx = c0[seg, 0] + k // ny[seg]
    cy = c0[seg, 1] + k % ny[seg]
    # ... and near the segment's line (centre within half a diagonal plus the margin).
    cen = lo + (np.column_stack([cx, cy]) + 0.5) * h
    t = e[seg] - b.starts[seg]
    w = cen - b.starts[seg]
    ln = np.maximum(b.length[seg], 1e-300)
    keep = np.abs(t[:, 0] * w[:, 1] - t[:, 1] * w[:, 0]) / ln <= 0.7072 * h + margin
    cell = (cx * gy + cy)[keep]
    seg = seg[keep]
    order = np.argsort(cell, kind="stable")
    cell, seg = cell[order], seg[order]
    nc = gx * gy
    count = np.bincount(cell, minlength=nc)
    # A ray stepping into a cell has just evaluated its pairs with the cell it left: skip the
    # segments listed in both (repeating a pair cannot change the best contact).
    key = cell * m + seg
    known = np.sort(key)
    cx, cy = cell // gy, cell % gy
    lists = []
    for prev, valid in ((cell - gy, cx > 0), (cell + gy, cx < gx - 1),
                        (cell - 1, cy > 0), (cell + 1, cy < gy - 1)):
        pk = prev * m + seg
        at = np.clip(np.searchsorted(known, pk), 0, len(known) - 1)
        lists.append(~(valid & (known[at] == pk)))
    lists.append(np.ones(len(cell), dtype=bool))
    new_cell = np.concatenate([s * nc + cell[f] for s, f in enumerate(lists)])
    new_items = np.concatenate([seg[f] for f in lists])
    new_off = np.concatenate([[0], np.cumsum(np.bincount(new_cell, minlength=5 * nc))])
    return Grid(lo=lo, h=h, shape=(gx, gy), max_list=int(count.max(initial=0)),
                 clear=clearance(count, gx, gy), new_off=new_off.astype(np.int64),
                 new_items=new_items)


def walk_start(g: Grid, ox, oy, dx, dy, dn, lo: int):
    """Walking state of the rays ox[lo:] ... that meet the grid box (the others touch
    nothing): chunk index, cell, where each ray is now (t), where it leaves the box (t1),
    and the constants of its steps. Returned as a tuple in the order _shoot_chunk uses."""
    gx, gy = g.shape
    h = g.h
    lox, loy = float(g.lo[0]), float(g.lo[1])
    hix, hiy = lox + gx * h, loy + gy * h
    # Parameter interval of each ray inside the grid box (slab method), from t = 0.
    with np.errstate(divide="ignore", invalid="ignore"):
        tax, tbx = (lox - ox) / dx, (hix - ox) / dx
        tay, tby = (loy - oy) / dy, (hiy - oy) / dy
    nzx, nzy = dx != 0, dy != 0
    t0 = np.maximum(np.maximum(np.where(nzx, np.minimum(tax, tbx), -np.inf),
                               np.where(nzy, np.minimum(tay, tby), -np.inf)), 0.0)
    t1 = np.minimum(np.where(nzx, np.maximum(tax, tbx), np.inf),
                    np.where(nzy, np.maximum(tay, tby), np.inf))
    inside = ((nzx | ((ox >= lox) & (ox <= hix))) & (nzy | ((oy >= loy) & (oy <= hiy)))
              & (t0 <= t1))
    w = np.flatnonzero(inside)
    if len(w) < len(ox):
        ox, oy, dx, dy, dn, t0, t1 = (z.take(w) for z in (ox, oy, dx, dy, dn, t0, t1))
    cx = np.clip(np.floor((ox + t0 * dx - lox) / h).astype(np.int64), 0, gx - 1)
    cy = np.clip(np.floor((oy + t0 * dy - loy) / h).astype(np.int64), 0, gy - 1)
    # Exit parameters are (c h + a) / d with a = lo + (d > 0) h - o; a zero component
    # never exits through that side (a huge offset times an infinite inverse).
    with np.errstate(divide="ignore"):
        idx, idy = 1.0 / np.abs(dx), 1.0 / np.abs(dy)
    px, py = dx > 0, dy > 0
    return (w + lo, cx, cy, t0, t1, dx * dx + dy * dy, h / dn,
            np.where(px, 1, -1), np.where(py, 1, -1),
            np.where(px, lox + h - ox, np.where(dx < 0, ox - lox, 1e300)),
            np.where(py, loy + h - oy, np.where(dy < 0, oy - loy, 1e300)),
            idx, idy, np.where(dx < 0, -h, h), np.where(dy < 0, -h, h),
            np.full(len(w), 4, dtype=np.int64))
