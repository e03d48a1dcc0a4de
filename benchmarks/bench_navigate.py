"""Navigation benchmark: query latency per objective and a robustness table per model.

Run: ``python benchmarks/bench_navigate.py [--quick]``.

1. Latency: the bounce graph of a seeded n = 80 random star polygon is built once; then each
   objective answers the same seeded segment pairs with k = 5 and k = 10 (target: < 50 ms a
   query once the graph is built).
2. The paper's query (two_rooms, 0 -> 16): width and accuracy of each objective's plan.
3. Robustness per built-in model: over all ordered pairs of original edges (whole-edge start
   and goal sets, k = 6), the fraction of pairs with any plan and, per objective, the best
   (largest) and median narrowest stage width over the pairs that have one.

Provenance (seed, versions, machine) is printed first.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import networkx as nx
import numpy as np

import synth
from synth.generate import random_star
from synth.graph import bounce_graph
from synth.model_files import load_environment, model_names
from synth.navigate import OBJECTIVES, plan_navigation

SEED = 0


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer queries, no office model")
    args = ap.parse_args()
    print(provenance())
    latency(20 if args.quick else 100)
    paper_query()
    models = [m for m in model_names() if m != "office"] if args.quick else model_names()
    robustness(models, k=6)


if __name__ == "__main__":
    main()
