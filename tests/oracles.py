"""Test oracles shared by the test modules: brute force that shares nothing with synth's fast
paths (dense sampling with shapely, the simulator's ray shooter on the ORIGINAL edges with
exact decisions, tol 0, mapped to segments), and an independent feature measure."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString

from synth.environment import Environment
from synth.raycast import ray_shoot

#: The substring every feature refusal carries (the limit it names follows it).
REFUSAL = "synth resolves no feature smaller than"
#: ... and every refusal of a nearly collinear vertex.
TURN_REFUSAL = "synth resolves no turn smaller than"


def switched_off(monkeypatch, module, name: str, fn, *args, **kwargs) -> tuple:
    """``fn``'s answer as synth stands, then with the switch ``module.name`` set to False for
    one more call (restored after it): a fast path and the path it stands in for."""
    got = fn(*args, **kwargs)
    old = getattr(module, name)
    monkeypatch.setattr(module, name, False)
    try:
        want = fn(*args, **kwargs)
    finally:
        monkeypatch.setattr(module, name, old)
    return got, want


def smallest_feature(env) -> float:
    """Brute force, O(n^2): min over edge lengths and vertex-to-non-incident-edge distances."""
    a, b = env.edge_start, env.edge_end
    d = b - a
    rel = env.vertices[:, None, :] - a[None]
    t = np.clip((rel * d[None]).sum(-1) / (d**2).sum(-1)[None], 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    dist = np.hypot(*(env.vertices[:, None] - foot).transpose(2, 0, 1))
    k = np.arange(env.n_edges)
    dist[k, k] = np.inf
    dist[k, env.edge_prev] = np.inf
    return float(min(env.edge_length.min(), dist.min()))


def sampled_landings(env, part, arcs, nx: int = 11, nt: int = 7, clip: float = 1e-3):
    """Segments hit first by rays of each (i, lo, hi): (len(arcs), nx * nt) ints.

    ``sample_rays`` of ``tests/test_graph.py`` (nx points across segment i, the outermost
    ``clip`` of the length inside, nt headings across [lo, hi]), for many intervals in one
    ray-shooting call; on a segment so short that ``clip`` of it is under the length
    tolerance, the outermost points are that tolerance inside instead. (Nearer a corner the
    model treats a point as the corner; a ray from 1e-9 of a 1 µm piece away from the
    corner it shares with its target, a micro-radian off the wall, passes the shared
    vertex within an ulp of the coordinates, where a shooter without tolerance may miss
    both edges: the micro-edge fuzz's false alarms.)"""
    if not arcs:
        return np.zeros((0, nx * nt), dtype=np.int64)
    i = np.array([a[0] for a in arcs])
    lo = np.array([a[1] for a in arcs])
    hi = np.array([a[2] for a in arcs])
    L = part.seg_length[i]
    c = np.minimum(np.maximum(clip, env.tolerance / L), 0.5)[:, None, None]
    f = np.clip(np.linspace(0.0, 1.0, nx)[None, None, :], c, 1 - c)
    s = np.linspace(0.0, 1.0, nt)
    x = f * L[:, None, None]                                         # (K, 1, nx)
    th = (lo[:, None] + s[None, :] * (hi - lo)[:, None])[:, :, None]  # (K, nt, 1)
    x, th = np.broadcast_arrays(x, th)
    t = (part.seg_end[i] - part.seg_start[i]) / part.seg_length[i][:, None]
    n = np.stack([-t[:, 1], t[:, 0]], -1)
    o = part.seg_start[i][:, None, None] + x[..., None] * t[:, None, None]
    d = (np.cos(th)[..., None] * t[:, None, None] + np.sin(th)[..., None] * n[:, None, None])
    edge = np.broadcast_to(part.seg_edge[i][:, None, None], x.shape)
    h = ray_shoot(env.edge_start, env.edge_end, o.reshape(-1, 2), d.reshape(-1, 2),
                  next_index=env.edge_next, exclude=edge.reshape(-1), tol=0.0)
    seg, _ = part.from_edge_positions(h.segment, h.position)
    return np.where(h.segment >= 0, seg, -1).reshape(len(arcs), -1)


def unsafe_arcs(env, G, **kw) -> tuple[int, list]:
    """(intervals checked, the (i, j, lo, hi) some sampled ray of which misses j)."""
    part = G.graph["partition"]
    arcs = [(i, lo, hi, j) for i, j, d in G.edges(data=True) for lo, hi in d["intervals"]]
    bad = []
    for c in range(0, len(arcs), 500):
        chunk = arcs[c:c + 500]
        seg = sampled_landings(env, part, [a[:3] for a in chunk], **kw)
        bad += [(i, j, lo, hi) for (i, lo, hi, j), row in zip(chunk, seg, strict=True)
                if not np.all(row == j)]
    return len(arcs), bad


# ------------------------------------------------------------ arcs and visibility
def inward(env, seg_pts, part, segs):
    """Move boundary points a hair into free space (float rounding must not leave P)."""
    t = (part.seg_end[segs] - part.seg_start[segs]) / part.seg_length[segs][:, None]
    return seg_pts + 1e-9 * env.scale * np.stack([-t[:, 1], t[:, 0]], -1)


def collinear(part, i, j):
    a, b = part.seg_start[i], part.seg_end[i]
    d = b - a
    cr = [d[0] * (q[1] - a[1]) - d[1] * (q[0] - a[0]) for q in (part.seg_start[j], part.seg_end[j])]
    return max(abs(c) for c in cr) <= 1e-12 * part.scale * part.seg_length[i]


def brute_arcs(env, part, samples=24):
    """Arcs by dense sampling: some sampled pair of points sees each other through the
    interior (the open segment lies in the interior of P).  `samples` interior points per
    segment, evenly spaced, excluding the endpoints."""
    poly = env.polygon()
    shapely.prepare(poly)
    frac = (np.arange(samples) + 0.5) / samples
    m = part.n_segments
    pts = part.seg_start[:, None] + frac[None, :, None] * (part.seg_end - part.seg_start)[:, None]
    segs = np.repeat(np.arange(m), samples)
    pts = inward(env, pts.reshape(-1, 2), part, segs).reshape(m, samples, 2)
    arcs = set()
    for i in range(m):
        for j in range(i + 1, m):
            if collinear(part, i, j):
                continue  # the only sightlines run along the common line: boundary, not interior
            a = np.repeat(pts[i], samples, axis=0)
            b = np.tile(pts[j], (samples, 1))
            lines = shapely.linestrings(np.stack([a, b], 1))
            if shapely.contains_properly(poly, lines).any():
                arcs |= {(i, j), (j, i)}
    return arcs


def sample_rays(env, part, i, lo, hi, nx=41, nt=21, clip=1e-3):
    """Segments of P' hit first by rays from nx points across segment i (endpoints
    included) at nt headings across [lo, hi] (ends included): the simulator's ray shooter on
    the ORIGINAL edges, mapped to segments; shares nothing with the safe-interval code.
    The segment's endpoints are vertices, where heading is ill-posed (the paper excludes
    trajectories through vertices): the outermost samples sit 1e-3 of the length inside, and
    the shooter decides exactly (tol 0, as the simulator does), so that a ray from near a
    corner shared with the target, which lands within ~x * 1e-6 of that corner (1e-11 on
    hypothesis' sharpest spikes), is not snapped onto the vertex."""
    x = np.clip(np.linspace(0.0, 1.0, nx), clip, 1 - clip) * part.seg_length[i]
    th = np.linspace(lo, hi, nt)
    X, TH = np.meshgrid(x, th)
    t = (part.seg_end[i] - part.seg_start[i]) / part.seg_length[i]
    n = np.array([-t[1], t[0]])
    o = part.seg_start[i] + X.reshape(-1, 1) * t
    d = np.cos(TH).reshape(-1, 1) * t + np.sin(TH).reshape(-1, 1) * n
    h = ray_shoot(env.edge_start, env.edge_end, o, d, next_index=env.edge_next,
                  exclude=np.full(len(o), part.seg_edge[i]), tol=0.0)
    # Map the shooter's own (edge, arc length), not its hit point: a crossing a hair before
    # the end of an edge has a point that rounds onto the corner, which belongs to the next
    # edge (a hypothesis polygon found one, 1e-11 from a corner).
    seg, _ = part.from_edge_positions(h.segment, h.position)
    return np.where(h.segment >= 0, seg, -1)


def brute_arcs_pairs(env, part, pairs, samples):
    poly = env.polygon()
    shapely.prepare(poly)
    frac = (np.arange(samples) + 0.5) / samples
    found = set()
    for i, j in pairs:
        pi = part.seg_start[i] + frac[:, None] * (part.seg_end[i] - part.seg_start[i])
        pj = part.seg_start[j] + frac[:, None] * (part.seg_end[j] - part.seg_start[j])
        pi = inward(env, pi, part, np.full(samples, i))
        pj = inward(env, pj, part, np.full(samples, j))
        lines = shapely.linestrings(np.stack([np.repeat(pi, samples, 0),
                                              np.tile(pj, (samples, 1))], 1))
        if shapely.contains_properly(poly, lines).any():
            found.add((i, j))
    return found


def visible_vertex_sets(env: Environment, points: np.ndarray) -> list[frozenset]:
    """Brute force: vertex v is visible from q when the segment qv lies in closed P.

    Each boundary point is first moved 1e-7 of the environment's size into free space (the
    inward normal of the nearest edge) so that floating-point rounding cannot put it outside.
    """
    poly = env.polygon()
    shapely.prepare(poly)
    out = []
    for q in points:
        e, _ = env.locate(q)
        t = (env.edge_end[e] - env.edge_start[e]) / env.edge_length[e]
        q = q + 1e-7 * env.scale * np.array([-t[1], t[0]])
        lines = [LineString([q, v]) for v in env.vertices]
        vis = shapely.covers(poly, lines)
        out.append(frozenset(np.nonzero(vis)[0].tolist()))
    return out
