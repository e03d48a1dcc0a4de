"""Throughput of synth.raycast.ray_shoot beside plain per-ray Python loops over edges.

Run: ``python benchmarks/bench_raycast.py [--rays N] [--seed S] [--loop-rays K]``

For random star polygons with 100 and 1,000 edges (built here from a seeded numpy
generator), 100,000 rays leave uniform random boundary points with a uniform heading in
(0, pi). Two loop baselines are timed on the first K rays only and extrapolated to the full
count (it is said so in the output):

- the bare intersection loop: nearest parametric crossing per ray, nothing else (less
  logic than ray_shoot's semantics, though not faster in practice: it divides twice per
  edge where the same-semantics loop can stop after one; compared by segment only);
- the same-semantics loop: ray_shoot's documented conventions (tolerance, the vertex rule,
  vertices grazed within tol, the origin segment's interior excluded, collinear and parallel
  segments skipped) in plain Python floats; its answers are compared by segment and by
  position (within 1e-9 times the polygon's size).

Both are written the way one would by hand: coordinates as Python lists up front, local
variables, no numpy inside the per-edge loop.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

# Run from a checkout without installing: the package lives one folder up.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synth.environment import Environment  # noqa: E402
from synth.raycast import ray_shoot  # noqa: E402


def star_polygon(n: int, rng: np.random.Generator) -> Environment:
    ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
    r = rng.uniform(2.0, 5.0, n)
    return Environment(np.column_stack([r * np.cos(ang), r * np.sin(ang)]), name=f"star{n}")


def boundary_rays(env: Environment, n: int, rng: np.random.Generator):
    k = rng.integers(env.n_edges, size=n)
    x = rng.uniform(0.0, 1.0, size=n)
    s, e = env.edge_start[k], env.edge_end[k]
    theta = rng.uniform(1e-3, np.pi - 1e-3, size=n)
    t = e - s
    c, sn = np.cos(theta), np.sin(theta)
    d = np.column_stack([c * t[:, 0] - sn * t[:, 1], sn * t[:, 0] + c * t[:, 1]])
    return s + x[:, None] * t, d, k


def loop_shoot(env: Environment, origins, directions, exclude, tol: float):
    """The straightforward way: for each ray, for each edge, intersect and keep the nearest."""
    starts, ends, nxt = env.edge_start.tolist(), env.edge_end.tolist(), env.edge_next.tolist()
    out = []
    for (ox, oy), (dx, dy), ex in zip(origins.tolist(), directions.tolist(), exclude.tolist(),
                                      strict=True):
        dn = math.hypot(dx, dy)
        best, seg = math.inf, -1
        for k, ((sx, sy), (qx, qy)) in enumerate(zip(starts, ends, strict=True)):
            if k == ex:
                continue
            fx, fy = qx - sx, qy - sy
            den = dx * fy - dy * fx
            if den == 0.0:
                continue
            wx, wy = sx - ox, sy - oy
            t = (wx * fy - wy * fx) / den
            u = (wx * dy - wy * dx) / den
            if t * dn > tol and -1e-12 <= u <= 1 + 1e-12 and t * dn < best:
                best = t * dn
                seg = nxt[k] if u >= 1 - 1e-12 else k
        out.append(seg)
    return np.array(out)


def same_semantics_shoot(env: Environment, origins, directions, exclude, tol: float):
    """ray_shoot's conventions, one ray and one edge at a time, in floats.

    Per edge: its start vertex is a contact if it lies within tol of the ray's line and more
    than tol ahead; unless the edge is the ray's own, a crossing more than tol ahead is a
    contact, folded onto the edge's start (position 0) or onto the next edge's start when
    within tol of an endpoint. Collinear and parallel edges give no crossing (their vertices
    still count). The nearest contact wins. Returns (segment, position) arrays.
    """
    edges = [(sx, sy, ex - sx, ey - sy, math.hypot(ex - sx, ey - sy), nk)
             for (sx, sy), (ex, ey), nk in zip(env.edge_start.tolist(), env.edge_end.tolist(),
                                              env.edge_next.tolist(), strict=True)]
    hypot = math.hypot
    inf = math.inf
    segs, poss = [], []
    for (ox, oy), (dx, dy), own in zip(origins.tolist(), directions.tolist(), exclude.tolist(),
                                       strict=True):
        dn = hypot(dx, dy)
        ux, uy = dx / dn, dy / dn
        best, seg, pos = inf, -1, math.nan
        for k, (sx, sy, fx, fy, ln, nk) in enumerate(edges):
            wx, wy = sx - ox, sy - oy
            along = ux * wx + uy * wy
            if tol < along < best and abs(ux * wy - uy * wx) <= tol:
                best, seg, pos = along, k, 0.0
            if k == own:
                continue
            den = ux * fy - uy * fx
            if abs(den) <= 1e-13 * ln:
                continue  # parallel or collinear
            dist = (wx * fy - wy * fx) / den
            if dist <= tol or dist >= best:
                continue
            p = (wx * uy - wy * ux) / den * ln
            if p < -tol or p > ln + tol:
                continue
            if p <= tol:
                best, seg, pos = dist, k, 0.0
            elif p >= ln - tol:
                best, seg, pos = dist, nk, 0.0
            else:
                best, seg, pos = dist, k, p
        segs.append(seg)
        poss.append(pos)
    return np.array(segs), np.array(poss)


def timed(fn, repeat: int = 3) -> tuple[float, object]:
    best, result = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rays", type=int, default=100_000)
    ap.add_argument("--loop-rays", type=int, default=2_000)
    ap.add_argument("--seed", type=int, default=20240601)
    ap.add_argument("--edges", type=int, nargs="+", default=[100, 1000])
    args = ap.parse_args()
    print("synth ray_shoot benchmark")
    print(f"  numpy {np.__version__}, python {platform.python_version()}, "
          f"{platform.machine()} {platform.processor() or ''}".rstrip())
    print(f"  machine: {platform.node()} / {platform.platform()}")
    print(f"  seed {args.seed}; timings are the best of 3 runs (ray_shoot), 1 run (loops)")
    print(f"  load average at start {os.getloadavg()[0]:.2f} on {os.cpu_count()} cpus "
          "(other jobs make both figures noisy)")
    print("  bare intersection loop = nearest crossing per ray and edge, without the "
          "tolerance/vertex rules")
    print("  same-semantics loop    = ray_shoot's conventions per ray and edge in plain floats")
    for n_edges in args.edges:
        rng = np.random.default_rng([args.seed, n_edges])
        env = star_polygon(n_edges, rng)
        o, d, k = boundary_rays(env, args.rays, rng)
        t_fast, hits = timed(partial(ray_shoot, env.edge_start, env.edge_end, o, d,
                                     next_index=env.edge_next, exclude=k))
        m = min(args.loop_rays, args.rays)
        t_bare, bare_seg = timed(partial(loop_shoot, env, o[:m], d[:m], k[:m], env.tolerance),
                                 repeat=1)
        t_same, (same_seg, same_pos) = timed(
            partial(same_semantics_shoot, env, o[:m], d[:m], k[:m], env.tolerance), repeat=1)
        bare_agree = float(np.mean(bare_seg == hits.segment[:m]))
        same_agree = float(np.mean((same_seg == hits.segment[:m])
                                   & (np.abs(same_pos - hits.position[:m])
                                      <= 1e-9 * env.scale)))
        fast_rate = args.rays / t_fast
        print(f"\n{n_edges}-edge star polygon, {args.rays:,} rays")
        print(f"  ray_shoot              : {t_fast:8.3f} s   {fast_rate:12,.0f} rays/s")
        for name, t_loop in (("bare intersection loop", t_bare),
                             ("same-semantics loop   ", t_same)):
            rate = m / t_loop
            print(f"  {name} : {t_loop:8.3f} s on {m:,} rays, extrapolated "
                  f"{args.rays / rate:6.1f} s   {rate:10,.0f} rays/s")
        print(f"  speedup vs bare intersection loop : {fast_rate * t_bare / m:7.1f}x   "
              f"(same segment on {100 * bare_agree:.2f}% of its rays)")
        print(f"  speedup vs same-semantics loop    : {fast_rate * t_same / m:7.1f}x   "
              f"(same segment and position on {100 * same_agree:.2f}% of its rays)")
        print(f"  missed : {int((hits.segment < 0).sum())} rays hit nothing")


if __name__ == "__main__":
    main()
