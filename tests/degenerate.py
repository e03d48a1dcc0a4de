"""Helpers shared by the degenerate-geometry tests: an independent feature measure and a
batched form of ``test_graph.sample_rays`` (the same oracle: the simulator's ray shooter on
the ORIGINAL edges, exact decisions with tol 0, mapped to segments)."""

from __future__ import annotations

import numpy as np

from synth.raycast import ray_shoot

#: The substring every feature refusal carries (the limit it names follows it).
REFUSAL = "synth resolves no feature smaller than"
#: ... and every refusal of a nearly collinear vertex.
TURN_REFUSAL = "synth resolves no turn smaller than"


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

    Exactly ``sample_rays`` of ``tests/test_graph.py`` (nx points across segment i, the
    outermost ``clip`` of the length inside, nt headings across [lo, hi]), for many intervals
    in one ray-shooting call."""
    if not arcs:
        return np.zeros((0, nx * nt), dtype=np.int64)
    i = np.array([a[0] for a in arcs])
    lo = np.array([a[1] for a in arcs])
    hi = np.array([a[2] for a in arcs])
    f = np.clip(np.linspace(0.0, 1.0, nx), clip, 1 - clip)
    s = np.linspace(0.0, 1.0, nt)
    x = f[None, None, :] * part.seg_length[i][:, None, None]        # (K, 1, nx)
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
