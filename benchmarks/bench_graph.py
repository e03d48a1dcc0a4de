"""Speed and size of the partition and the bounce visibility graph.

Prints, for seeded random star polygons with n = 10 ... 320 and for the paper's worst-case
family (§4.0.1), the time of Algorithm 1 and of the graph, the numbers of segments, arcs and
safe arcs, peak traced memory, and the growth exponent of graph time against arcs fitted by
least squares on log-log axes. Beside the vectorised builder it times a straightforward
per-pair loop (one target at a time through the same exact predicates) on the small cases,
so the gain from vectorising is measured in the same run.

Targets (issue 3, 2-core machine): n = 80 in under 1 s, n = 320 in under 60 s. Peak memory is
what tracemalloc sees of Python and numpy allocations, in a run of its own.

Usage: ``python benchmarks/bench_graph.py [--max-n 320] [--reps 1]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import tracemalloc

import numpy as np

import synth
from synth.generate import random_star, worst_case
from synth.graph import bounce_graph, graph_stats
from synth.partitioning import partition
from synth.safety import _arcs_from

SEED = 0
IRREGULARITY, SPIKINESS = 0.4, 0.3


def measure(env, reps=1):
    """Best-of-reps times of partition and graph, then a separate traced run for the peak
    memory (tracemalloc slows numpy-heavy code several-fold, so it never overlaps timing)."""
    best = None
    for _ in range(reps):
        t0 = time.perf_counter()
        part = partition(env)
        t1 = time.perf_counter()
        G = bounce_graph(part)
        t2 = time.perf_counter()
        rec = (t1 - t0, t2 - t1)
        best = rec if best is None or sum(rec) < sum(best) else best
    st = graph_stats(G)
    del G
    tracemalloc.start()
    bounce_graph(partition(env))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {"partition_s": best[0], "graph_s": best[1], "peak_mb": peak / 2**20,
            "segments": st.n_segments, "arcs": st.n_arcs, "safe_arcs": st.n_safe_arcs}


def per_pair_loop_seconds(env) -> tuple[float, int]:
    """The straightforward version: every ordered pair through the exact test on its own."""
    part = partition(env)
    e, u0 = part.seg_edge, part.seg_offset
    u1 = u0 + part.seg_length
    t0 = time.perf_counter()
    arcs = 0
    for i in range(part.n_segments):
        for j in range(part.n_segments):
            if i != j:
                T, _ = _arcs_from(part.env, int(e[i]), float(u0[i]), float(u1[i]),
                                  e[j : j + 1], u0[j : j + 1], u1[j : j + 1])
                arcs += len(T)
    return time.perf_counter() - t0, arcs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=320)
    ap.add_argument("--reps", type=int, default=3, help="timed repetitions; the best is kept")
    args = ap.parse_args()
    print(f"# synth {synth.__version__}, numpy {np.__version__}, python {platform.python_version()}"
          f", {platform.machine()}, {os.cpu_count()} cores; star polygons seed={SEED} "
          f"irregularity={IRREGULARITY} spikiness={SPIKINESS}")
    rows = []
    print(f"{'case':>16} {'n':>4} {'segments':>8} {'arcs':>8} {'safe':>7} {'part s':>7} "
          f"{'graph s':>8} {'peak MB':>8}")
    cases = [(f"star n={n}", random_star(n, irregularity=IRREGULARITY, spikiness=SPIKINESS,
                                         seed=SEED))
             for n in (10, 20, 40, 80, 160, 320) if n <= args.max_n]
    cases += [(f"worst t={t}", worst_case(t)) for t in (2, 4, 6, 8, 12)
              if 4 * t + 2 <= args.max_n]
    for name, env in cases:
        r = measure(env, args.reps)
        rows.append((name, env.n_edges, r))
        print(f"{name:>16} {env.n_edges:>4} {r['segments']:>8} {r['arcs']:>8} {r['safe_arcs']:>7}"
              f" {r['partition_s']:>7.3f} {r['graph_s']:>8.3f} {r['peak_mb']:>8.1f}", flush=True)
    for fam in ("star", "worst"):
        pts = [(r["arcs"], r["graph_s"]) for name, _, r in rows if name.startswith(fam)
               and r["arcs"] > 1000]
        if len(pts) >= 2:
            a, t = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            slope = np.polyfit(a, t, 1)[0]
            print(f"# {fam}: fitted exponent of graph time vs arcs: {slope:.2f} "
                  f"(1.0 = linear in arcs)")
    for name, _n, r in rows:
        if name == "star n=80":
            ok = r["partition_s"] + r["graph_s"] < 1.0
            print(f"# target n=80 under 1 s: {r['partition_s'] + r['graph_s']:.2f} s "
                  f"({'met' if ok else 'MISSED'})")
        if name == "star n=320":
            ok = r["partition_s"] + r["graph_s"] < 60.0
            print(f"# target n=320 under 60 s: {r['partition_s'] + r['graph_s']:.2f} s "
                  f"({'met' if ok else 'MISSED'})")
    print("# straightforward per-pair loop (same predicates, one target per call):")
    for n in (10, 20):
        env = random_star(n, irregularity=IRREGULARITY, spikiness=SPIKINESS, seed=SEED)
        loop_s, loop_arcs = per_pair_loop_seconds(env)
        t0 = time.perf_counter()
        G = bounce_graph(env)
        fast = time.perf_counter() - t0
        assert loop_arcs == G.number_of_edges(), (loop_arcs, G.number_of_edges())
        print(f"#   star n={n}: loop {loop_s:.3f} s, vectorised {fast:.3f} s, "
              f"speed-up {loop_s / fast:.1f}x, same {loop_arcs} arcs")


if __name__ == "__main__":
    main()
