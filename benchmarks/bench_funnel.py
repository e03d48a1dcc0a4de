"""Funnel NLP solve time per candidate and the reach gained over the safe graph.

Prints (1) the compiled IPOPT solve time per candidate path (``opti.to_function``; target
under 50 ms for paths of up to 8 stages) for both objectives on every candidate path of
``doorway`` and ``two_rooms`` (up to 4 stages) and on laps of 5 to 8 stages around the
``heptagon``, (2) whole ``plan_funnel`` queries end to end, and (3) for the
seeded random star polygons of the graph benchmark (``bench_graph.py``: irregularity 0.4,
spikiness 0.3, seed 0), the boundary length reachable from segment 0 with tracked sets against
the whole-segment safe graph. Provenance (seed, versions, machine) is printed first.

Usage: ``python benchmarks/bench_funnel.py [--max-n 80]``
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import casadi
import numpy as np

import synth
from synth.funnel import FUNNEL_OBJECTIVES, candidate_paths, plan_funnel, solve_path
from synth.generate import random_star
from synth.graph import bounce_graph
from synth.model_files import load_environment
from synth.reach import tracked_reach

SEED = 0
#: plan_funnel queries timed end to end: the paper's doorway and rooms, a model with holes.
QUERIES = (("doorway", "e0", "e6"), ("two_rooms", 0, 16), ("two_holes", 6, 13))
IRREGULARITY, SPIKINESS = 0.4, 0.3


def nlp_times(name, start, goal, objective, max_bounces=8, n=40):
    G = bounce_graph(load_environment(name))
    rows = {}
    for p in candidate_paths(G, start, goal, max_bounces=max_bounces, max_candidates=n):
        solve_path(G, start, goal, p, objective=objective)  # first call per length compiles
        sol = solve_path(G, start, goal, p, objective=objective)
        rows.setdefault(len(p) - 1, []).append((sol.solve_seconds, sol.seconds, sol.status))
    return rows


def heptagon_laps(objective):
    """Laps around the heptagon (segments repeat), 5 to 8 stages, from ten start pieces."""
    G = bounce_graph(load_environment("heptagon"))
    starts = [(s, lo, lo + w) for s in (0, 3) for lo, w in ((5, 40), (10, 50), (20, 30),
                                                              (30, 40), (40, 20))]
    rows = {}
    for K in range(5, 9):
        for s0, lo, hi in starts:
            p = [(s0 + k) % 7 for k in range(K + 1)]
            solve_path(G, (s0, lo, hi), p[-1], p, objective=objective)  # compiles
            sol = solve_path(G, (s0, lo, hi), p[-1], p, objective=objective)
            rows.setdefault(K, []).append((sol.solve_seconds, sol.seconds, sol.status))
    return rows


def print_rows(name, objective, rows, every):
    for K, rr in sorted(rows.items()):
        sv = np.array([r[0] for r in rr]) * 1e3
        tv = np.array([r[1] for r in rr]) * 1e3
        ok = np.array([r[2] == "optimal" for r in rr])
        every.extend(zip(sv, ok, strict=True))
        st = ",".join(f"{s}:{sum(r[2] == s for r in rr)}" for s in sorted({r[2] for r in rr}))
        opt = f"{sv[ok].mean():6.1f}" if ok.any() else "     -"
        rest = f"{sv[~ok].mean():6.1f}" if (~ok).any() else "     -"
        print(f"{name:10s} {objective:8s} {K:3d} {len(rr):5d}  {sv.mean():6.1f} "
              f"{np.percentile(sv, 95):6.1f} {sv.max():6.1f}  {opt} {rest}  {tv.mean():7.1f}  {st}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-n", type=int, default=80)
    args = ap.parse_args()
    print(f"synth {getattr(synth, '__version__', '?')}, casadi {casadi.__version__}, "
          f"numpy {np.__version__}, python {platform.python_version()}, "
          f"{platform.machine()} x{os.cpu_count()}, seed {SEED}")
    print("\nNLP solve time per candidate, ms (compiled solver; second solve of each candidate,")
    print("the first compiles; 'opt'/'other' = mean over optimal / other outcomes; total adds")
    print("the warm start and blocker set-up)")
    print("model      objective  K  cands    mean    p95    max     opt  other    total  statuses")
    every = []
    for objective in FUNNEL_OBJECTIVES:
        for name, s, g in (("doorway", "e0", "e6"), ("two_rooms", 0, 16)):
            print_rows(name, objective, nlp_times(name, s, g, objective), every)
        print_rows("heptagon", objective, heptagon_laps(objective), every)
    ms = np.array([e[0] for e in every])
    ok = np.array([e[1] for e in every])
    print(f"all {len(ms)} solves: mean {ms.mean():.1f} ms, p95 {np.percentile(ms, 95):.1f} ms, "
          f"max {ms.max():.1f} ms; {(ms < 50).mean():.1%} under 50 ms")
    print(f"  optimal solves: {ok.sum()}, max {ms[ok].max():.1f} ms; other outcomes "
          f"(infeasible, limit): {(~ok).sum()}, max {ms[~ok].max():.1f} ms")
    print("\nplan_funnel queries, seconds (best of 3 after a first run that compiles; up to 40")
    print("candidate paths, plus the other homotopy classes on models with holes)")
    print("model      query       objective  status     value      seconds  candidates")
    for name, s, g in QUERIES:
        G = bounce_graph(load_environment(name))
        for objective in FUNNEL_OBJECTIVES:
            plan_funnel(G, s, g, objective=objective)
            dt = math.inf
            for _ in range(3):
                t0 = time.perf_counter()
                p = plan_funnel(G, s, g, objective=objective)
                dt = min(dt, time.perf_counter() - t0)
            print(f"{name:10s} {f'{s}->{g}':10s}  {objective:9s}  {p.status:9s} "
                  f"{p.value if p.value is not None else math.nan:8.4f}  {dt:9.2f}  "
                  f"{p.candidates:10d}")
    print("\nreach from segment 0: tracked sets vs safe graph (random stars)")
    print("    n  segs  safe_len  tracked_len  gain  gained_segs  seconds")
    n = 10
    while n <= args.max_n:
        env = random_star(n, irregularity=IRREGULARITY, spikiness=SPIKINESS, seed=SEED)
        G = bounce_graph(env)
        t0 = time.perf_counter()
        r = tracked_reach(G, 0, max_bounces=6)
        dt = time.perf_counter() - t0
        print(f"{n:5d} {G.number_of_nodes():5d} {r.safe_length:9.1f} {r.tracked_length:12.1f}"
              f" {r.tracked_length - r.safe_length:6.1f} {len(r.gained):11d} {dt:8.2f}")
        n *= 2


if __name__ == "__main__":
    main()
