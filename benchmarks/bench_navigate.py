"""Navigation benchmark: query latency per objective and a robustness table per model.

Run: ``python benchmarks/bench_navigate.py [--quick]``.

1. Latency: the bounce graph of a seeded n = 80 random star polygon is built once; then each
   objective answers the same seeded segment pairs with k = 5 and k = 10 (target: < 50 ms a
   query once the graph is built).
2. The paper's query (two_rooms, 0 -> 16): width and accuracy of each objective's plan.
3. Robustness per built-in model: over all ordered pairs of original edges (whole-edge start
   and goal sets, k = 6), the fraction of pairs with any plan and, per objective, the best
   (largest) and median narrowest stage width over the pairs that have one.
4. Set stages on a real map (``../shared/maps/warehouse.yaml`` at its default clearance, as
   ``synth plan`` loads it; skipped when absent): the first and last stages of whole-edge
   sets (:func:`synth.navigate.query_rows`) with the candidates narrowed by the graph,
   against every successor (predecessor) tested, in the same run, alternating, with the rows
   compared; clearance test 2 on the calls of the slowest query's certification, by the
   vertices near each corner ray (:func:`synth.transition._vertex_clearance_pairs`) against
   every vertex in the beam's box (the code it replaced, kept here), on the same arguments,
   with the answers compared; then plans between seeded pairs of long edges, with how many
   were certified.

Provenance (seed, versions, machine) is printed first.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import networkx as nx
import numpy as np

import synth
from synth.generate import random_star
from synth.graph import bounce_graph
from synth.model_files import load_environment, model_names
from synth.navigate import OBJECTIVES, plan_navigation

SEED = 0
SHARED = Path(__file__).resolve().parents[2] / "shared"
WAREHOUSE = SHARED / "maps" / "warehouse.yaml"


def provenance() -> str:
    return (f"synth {synth.__version__}, numpy {np.__version__}, networkx {nx.__version__}, "
            f"python {platform.python_version()}, {platform.machine()}, seed {SEED}")


def latency(n_queries: int) -> None:
    env = random_star(80, irregularity=0.5, spikiness=0.3, seed=SEED)
    t = time.perf_counter()
    G = bounce_graph(env)
    build = time.perf_counter() - t
    m = G.number_of_nodes()
    print(f"random_star(80, irregularity=0.5, spikiness=0.3, seed={SEED}): {m} segments, "
          f"{G.number_of_edges()} arcs, graph built in {build:.2f} s")
    rng = np.random.default_rng(SEED)
    pairs = rng.integers(0, m, size=(n_queries, 2))
    plan_navigation(G, 0, 1)  # gathers the arc table once (prepare once, query many)
    print(f"{'objective':12s} {'k':>3s} {'median ms':>10s} {'max ms':>8s} {'search ms':>10s} "
          f"{'feasible':>9s}")
    for obj in OBJECTIVES:
        for k in (5, 10):
            times, search, ok = [], [], 0
            for s, g in pairs:
                t = time.perf_counter()
                p = plan_navigation(G, int(s), int(g), objective=obj, max_bounces=k)
                times.append(1e3 * (time.perf_counter() - t))
                search.append(1e3 * p.timings["search"])
                ok += p.found
            print(f"{obj:12s} {k:3d} {statistics.median(times):10.2f} {max(times):8.2f} "
                  f"{statistics.median(search):10.2f} {ok:5d}/{len(pairs)}")


def paper_query() -> None:
    G = bounce_graph(load_environment("two_rooms"))
    print("two_rooms 0 -> 16 (paper's fewest-bounce plan: 0->17->6->16, narrowest 0.0202 rad,"
          " accuracy 0.0101 rad)")
    for obj in OBJECTIVES:
        p = plan_navigation(G, 0, 16, objective=obj)
        if p.found:
            print(f"  {obj:12s} path {'->'.join(map(str, p.path)):28s} narrowest "
                  f"{p.narrowest_width:.4f} rad, accuracy {p.required_accuracy:.4f} rad, "
                  f"value {p.value:.4f}")
        else:
            print(f"  {obj:12s} {p.reason}")


def robustness(models, k: int) -> None:
    print(f"robustness over ordered pairs of original edges (whole edges, k = {k}): "
          "best / median narrowest width (rad) per objective")
    head = f"{'model':13s} {'pairs':>6s} {'any plan':>9s}"
    for obj in OBJECTIVES:
        head += f" {obj:>17s}"
    print(head + f" {'seconds':>8s}")
    for name in models:
        env = load_environment(name)
        G = bounce_graph(env)
        t = time.perf_counter()
        n = env.n_edges
        widths = {obj: [] for obj in OBJECTIVES}
        any_plan = 0
        pairs = [(a, b) for a in range(n) for b in range(n) if a != b]
        for a, b in pairs:
            found = False
            for obj in OBJECTIVES:
                p = plan_navigation(G, ("edge", a), ("edge", b), objective=obj, max_bounces=k)
                if p.found:
                    widths[obj].append(p.narrowest_width)
                    found = True
            any_plan += found
        row = f"{name:13s} {len(pairs):6d} {any_plan / len(pairs):9.1%}"
        for obj in OBJECTIVES:
            w = widths[obj]
            row += (f" {max(w):8.4f}/{statistics.median(w):8.4f}" if w else f" {'-':>17s}")
        print(row + f" {time.perf_counter() - t:8.1f}")


def set_stages(reps: int, n_pairs: int) -> None:
    if not WAREHOUSE.exists():
        print(f"# {WAREHOUSE} not present: set stages on a real map not measured")
        return
    from synth import navigate
    from synth.cache import cached_bounce_graph
    from synth.cli.robot_options import robot_for
    from synth.partitioning import partition
    from synth.sets import resolve_set

    # As `synth plan warehouse.yaml` loads it: a point robot at the map's default clearance.
    env = robot_for(str(WAREHOUSE), load_environment(str(WAREHOUSE)),
                    argparse.Namespace(radius=0.0, clearance=None)).env
    t = time.perf_counter()
    G = cached_bounce_graph(env)
    part = partition(env)
    print(f"warehouse map at its default clearance {env.clearance:g} m: {part.n_segments:,} "
          f"segments, {G.number_of_edges():,} arcs (graph ready in "
          f"{time.perf_counter() - t:.1f} s, from the cache when stored)")
    navigate.arc_table(G)
    cache = navigate._set_cache(G)
    counts = np.bincount(part.seg_edge)
    edges = [int(e) for e in np.argsort(-counts, kind="stable")[:4]]
    queries = [(f"e{a}", f"e{b}") for a, b in zip(edges, edges[1:] + edges[:1], strict=True)]
    print(f"first and last stages of whole-edge sets, {reps} alternating runs each: "
          "narrowed by the graph / every successor and predecessor tested")
    print(f"{'start':>6s} {'goal':>6s} {'S segs':>7s} {'T segs':>7s} {'rows':>6s} "
          f"{'narrowed s':>11s} {'all s':>8s} {'speed-up':>9s} same rows")
    for a, b in queries:
        S, T = resolve_set(part, a, "start"), resolve_set(part, b, "goal")
        times: dict = {True: [], False: []}
        rows: dict = {}
        for r in range(reps):
            for prune in ((True, False) if r % 2 == 0 else (False, True)):
                navigate._PRUNE = prune
                cache.clear()
                t = time.perf_counter()
                rows[prune] = sorted(navigate.query_rows(G, part, S, T))
                times[prune].append(time.perf_counter() - t)
        navigate._PRUNE = True
        fast, slow = statistics.mean(times[True]), statistics.mean(times[False])
        print(f"{a:>6s} {b:>6s} {len(S.segments):7d} {len(T.segments):7d} {len(rows[True]):6d} "
              f"{fast:11.2f} {slow:8.2f} {slow / fast:8.1f}x {rows[True] == rows[False]}")
    band_against_box(G, part, queries, resolve_set, navigate)
    rng = np.random.default_rng(SEED)
    long = np.flatnonzero(env.edge_length > 1.0)
    pairs = [tuple(int(x) for x in rng.choice(long, 2, replace=False)) for _ in range(n_pairs)]
    status: dict = {}
    t = time.perf_counter()
    for a, b in pairs:
        for obj in ("fewest", "widest"):
            p = plan_navigation(G, f"e{a}", f"e{b}", objective=obj)
            status[p.status] = status.get(p.status, 0) + 1
    print(f"plans (fewest, widest) between {n_pairs} seeded pairs of edges longer than 1 m: "
          f"{dict(sorted(status.items()))}, {time.perf_counter() - t:.1f} s in all")


def _box_clearance_pairs(env, f, rows, a, b, h_r, h_l, j0, nj, D, tol):
    """Clearance test 2 on every vertex in each beam's box widened by D (and 1e-6 of the
    environment's size): synth.transition._vertex_clearance_pairs before the band (the same
    per-pair test, on more pairs)."""
    from synth.transition import _vertex_clearance_fails

    out = np.ones(len(rows), dtype=bool)
    if not len(rows):
        return out
    rad = D + 1e-6 * env.scale
    o, t, n = f.origin[rows], f.tangent[rows], f.normal[rows]
    corners = [p[rows] for p in (a, b, h_r, h_l)]
    wx = np.stack([o[:, 0] + p[:, 0] * t[:, 0] + p[:, 1] * n[:, 0] for p in corners], 1)
    wy = np.stack([o[:, 1] + p[:, 0] * t[:, 1] + p[:, 1] * n[:, 1] for p in corners], 1)
    V = env.vertices
    order = np.argsort(V[:, 0], kind="stable")
    xs = V[order, 0]
    first = np.searchsorted(xs, wx.min(axis=1) - rad, side="left")
    cnt = np.maximum(np.searchsorted(xs, wx.max(axis=1) + rad, side="right") - first, 0)
    r = np.repeat(np.arange(len(rows)), cnt)
    v = order[np.arange(int(cnt.sum())) + np.repeat(first - (np.cumsum(cnt) - cnt), cnt)]
    in_y = (V[v, 1] >= wy.min(axis=1)[r] - rad) & (V[v, 1] <= wy.max(axis=1)[r] + rad)
    out[_vertex_clearance_fails(env, f, rows, r[in_y], v[in_y], a, b, h_r, h_l, j0, nj, D,
                                tol)] = False
    return out


def band_against_box(G, part, queries, resolve_set, navigate) -> None:
    from synth import transition

    calls = []
    band = transition._vertex_clearance_pairs

    def capture(*args):
        calls.append(args)
        return band(*args)
    transition._vertex_clearance_pairs = capture
    try:
        for a, b in queries:
            navigate._set_cache(G).clear()
            navigate.query_rows(G, part, resolve_set(part, a, "start"),
                                resolve_set(part, b, "goal"))
    finally:
        transition._vertex_clearance_pairs = band
    times: dict = {"band": [], "box": []}
    same = True
    for r in range(3):
        for name in (("band", "box") if r % 2 == 0 else ("box", "band")):
            fn = band if name == "band" else _box_clearance_pairs
            t = time.perf_counter()
            got = [fn(*c) for c in calls]
            times[name].append(time.perf_counter() - t)
            if name == "box":
                want = got
            else:
                mine = got
        same &= all(np.array_equal(x, y) for x, y in zip(mine, want, strict=True))
    rows = sum(len(c[2]) for c in calls)
    tb, tx = statistics.mean(times["band"]), statistics.mean(times["box"])
    print(f"clearance test 2 on the {len(calls)} calls of those stages' certification "
          f"({rows:,} beams), 3 alternating runs: near each corner ray {tb:.2f} s, every vertex "
          f"in the beam's box {tx:.2f} s ({tx / tb:.1f}x), same answers: {same}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer queries, no office model")
    ap.add_argument("--only-map", action="store_true", help="only section 4 (the real map)")
    args = ap.parse_args()
    print(provenance())
    if not args.only_map:
        latency(20 if args.quick else 100)
        paper_query()
        models = [m for m in model_names() if m != "office"] if args.quick else model_names()
        robustness(models, k=6)
    set_stages(reps=2 if args.quick else 3, n_pairs=20 if args.quick else 60)


if __name__ == "__main__":
    main()
