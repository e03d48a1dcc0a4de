"""Speed and size of the partition and the bounce visibility graph (issue 12 targets).

Prints, per case (seeded random star polygons n = 10 ... 320, the paper's worst-case family
§4.0.1, a 253-vertex ``map_bigpoly`` from the reference corpus or a generated rooms polygon of
that size when the corpus is absent, and the shared warehouse map when present): the time of
Algorithm 1 and of the graph on one worker (its arcs' networkx attribute dicts are made on
first use: "dicts s" is that first fill, which the widest-plan queries never pay), the numbers
of segments, arcs and safe arcs, the cost per arc, peak traced memory per arc (the build,
without the dicts), today's time (the pre-issue-12 all-pairs partition
and graph, ``synth.partitioning._visible_pairs_all`` and ``synth.graph._bounce_graph(sweep=False)``)
in the same run, and the speed-up of 2 workers over 1. Then the growth exponents of graph time
fitted against arcs and against segments (log-log least squares).

Targets (single worker): map_bigpoly-sized input under 1.5 s, star n = 80 under 0.5 s,
n = 320 under 8 s, the warehouse under 10 s.

The warehouse is built with the default ``max_arcs`` (peak traced memory beside it; its
arcs' dicts are not made: over ``synth.graph.FILL_MAX_ARCS``); when the sweep's estimate
exceeds it, the time to the refusal and the estimate are printed instead. The fast refusal
(map import + partition + the sampled estimate of :func:`synth.graph_size.check_size`) is
timed at ``--max-arcs 12,000,000``.
The warehouse imported coarser (``import_map(path, simplify=0.09, min_area=0.03)``) is then
estimated and built with no limit on one worker, in a fresh process (time, peak resident
memory). Cases of 1,000 segments or more also print :func:`synth.graph_size.estimate_arcs`'s
estimate and lower bound beside the built count. ``--before PATH`` also times
each case (partition and graph, one worker, one fresh process per case) with the ``synth``
package found under PATH (e.g. a checkout of the main branch): the same run's before/after.

Usage: ``python benchmarks/bench_graph.py [--max-n 320] [--reps 1] [--old-max-segments 2000]
[--before /work/main] [--pairs N] [--numpy] [--no-memory] [--no-warehouse] [--no-coarse-build]
[--only TEXT]``

``--pairs N`` (with ``--before``) also times each target case N times with each synth, in
fresh processes, alternately: on machines whose speed drifts within minutes, the mean of such
pairs says more than one before and one after timed minutes apart. Beside them it prints the
same runs' page faults, kernel time and peak resident memory, which do not drift.

``--numpy`` also times each target case with the compiled loops off (``SYNTH_NATIVE=0``). The
first lines print whether the loops are on, the first-touch cost of fresh memory after a
large free, with and without numpy's huge pages (``synth.graph.small_pages``), and that cost
per 256 MB as one process grows to 3 GB (on the VMs we measure on, past about 1.5 GB it is many
times the first blocks': a build's large arrays pay it).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

import synth
from synth import _native
from synth.errors import InvalidQueryError
from synth.generate import random_star, rooms_and_corridors, worst_case
from synth.graph import DEFAULT_MAX_ARCS, _bounce_graph, bounce_graph, graph_stats
from synth.graph_size import check_size, estimate_arcs
from synth.model_files import load_environment
from synth.partitioning import _partition, _visible_pairs_all, partition

SEED = 0
IRREGULARITY, SPIKINESS = 0.4, 0.3
SHARED = Path(__file__).resolve().parents[2] / "shared"
#: This checkout (for --numpy: its own synth in a fresh process).
REPO = Path(__file__).resolve().parents[1]
TARGETS = {"bigpoly": 1.5, "star n=80": 0.5, "star n=320": 8.0, "warehouse": 10.0}


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def measure(env, reps, old_max_segments, memory):
    best = None
    for _ in range(reps):
        part, tp = timed(lambda: partition(env))
        G, tg = timed(lambda p=part: bounce_graph(p, workers=1, max_arcs=None))
        _, tf = timed(lambda g=G: g._succ)      # the arcs' dicts, made on first use
        best = (tp, tg, tf) if best is None or tp + tg < best[0] + best[1] else best
    st = graph_stats(G)
    del G
    # Best of as many runs as the one-worker time, so the speed-up compares like with like.
    t2 = min(timed(lambda: bounce_graph(part, workers=2, max_arcs=None))[1]
             for _ in range(reps))
    old = None
    if part.n_segments <= old_max_segments:
        p_old, tpo = timed(lambda: _partition(env, _visible_pairs_all))
        _, tgo = timed(lambda: _bounce_graph(p_old, timings=None, workers=1, sweep=False))
        old = tpo + tgo
    peak = None
    if memory:
        tracemalloc.start()
        bounce_graph(partition(env), workers=1, max_arcs=None)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    est = estimate_arcs(part) if part.n_segments >= 1000 else None
    return {"partition_s": best[0], "graph_s": best[1], "fill_s": best[2], "two_s": t2,
            "old_s": old, "est": est,
            "peak_mb": None if peak is None else peak / 2**20, "segments": st.n_segments,
            "arcs": st.n_arcs, "safe_arcs": st.n_safe_arcs}


#: Run in a fresh process with another synth on its path: prints partition + graph seconds,
#: then their page faults, kernel seconds (mostly faulting pages in) and the process's peak
#: resident MB: on the VMs we measure on, wall times wander and these do not.
_BEFORE = """
import resource, sys, time
sys.path.insert(0, sys.argv[1])
import synth
assert synth.__file__.startswith(sys.argv[1]), synth.__file__
from synth.generate import random_star, rooms_and_corridors, worst_case
from synth.graph import bounce_graph
from synth.model_files import load_environment
from synth.partitioning import partition
kind, arg = sys.argv[2], sys.argv[3]
env = (random_star(int(arg), irregularity=0.4, spikiness=0.3, seed=0) if kind == "star"
       else worst_case(int(arg)) if kind == "worst" else load_environment(arg) if kind == "file"
       else rooms_and_corridors(19, seed=0, vertices_per_room=10))
r0 = resource.getrusage(resource.RUSAGE_SELF)
t0 = time.perf_counter()
try:
    bounce_graph(partition(env), workers=1)
    t = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    print(t, r1.ru_minflt - r0.ru_minflt, r1.ru_stime - r0.ru_stime, r1.ru_maxrss / 1024)
except Exception as exc:
    print(f"{time.perf_counter() - t0} refused: {exc}")
"""


#: Run in a fresh process with a synth on its path: the warehouse as ``synth plan MAP.yaml``
#: builds it, at the map's default clearance (its recorded approximation error); prints the
#: clearance, partition + graph seconds on one worker, arcs and safe arcs.
_AT_CLEARANCE = """
import argparse, sys, time
sys.path.insert(0, sys.argv[1])
import synth
assert synth.__file__.startswith(sys.argv[1]), synth.__file__
from synth.cli.robot_options import robot_for
import numpy as np
from synth.graph import bounce_graph
from synth.model_files import load_environment
from synth.partitioning import partition
env = load_environment(sys.argv[2])
env = robot_for(sys.argv[2], env, argparse.Namespace(radius=0.0, clearance=None)).env
t0 = time.perf_counter()
part = partition(env)
G = bounce_graph(part, workers=1)
t = time.perf_counter() - t0
u, v = G._safe_rows[:2]   # from the arrays: the arcs' dicts are not made
print(env.clearance, t, G.number_of_edges(), len(np.unique(u * part.n_segments + v)))
"""


def at_clearance(path, wh) -> tuple[float, float, int, int]:
    """:data:`_AT_CLEARANCE` with the synth under ``path``: (clearance, seconds, arcs, safe
    arcs)."""
    out = subprocess.run([sys.executable, "-c", _AT_CLEARANCE, str(path), str(wh)], check=True,
                         capture_output=True, text=True,
                         env={**os.environ, "SYNTH_WORKERS": "1"}).stdout.split()
    return float(out[0]), float(out[1]), int(out[2]), int(out[3])


def before(path, spec, native: bool = True):
    """Seconds of partition + graph with the synth under ``path`` (None: no such run),
    whether that synth refused the graph, and (page faults, kernel seconds, peak resident MB)
    of the run (None if refused). ``native=False``: with ``SYNTH_NATIVE=0`` (its numpy code
    instead of the compiled loops)."""
    if path is None or spec is None:
        return None, False, None
    env = {**os.environ, "SYNTH_WORKERS": "1"}
    if not native:
        env["SYNTH_NATIVE"] = "0"
    out = subprocess.run([sys.executable, "-c", _BEFORE, str(path), *spec], check=True,
                         capture_output=True, text=True, env=env).stdout.split()
    refused = len(out) > 1 and out[1] == "refused:"
    counts = None if refused else (int(out[1]), float(out[2]), float(out[3]))
    return float(out[0]), refused, counts


#: Run in a fresh process, as a graph build does it: touch 2 GB, free it, and 2 s later time the
#: first touch of a fresh 400 MB array, numpy's huge pages on (argv[1] == "1") or off
#: (synth.graph.small_pages). (On the VMs we measure on, freed memory goes back to the host,
#: and huge pages are slow to fault in again.)
_PAGES = """
import contextlib, sys, time
import numpy as np
from synth.graph import small_pages
with small_pages() if sys.argv[1] == "0" else contextlib.nullcontext():
    big = [np.ones(12_500_000) for _ in range(20)]
    del big
    time.sleep(2.0)
    t = time.perf_counter()
    a = np.empty(50_000_000)
    a[:] = 1.0
    print(time.perf_counter() - t)
"""


#: Run in a fresh process (huge pages off): the first touch of 12 fresh 256 MB arrays, kept,
#: as a build's process grows to 3 GB; prints each block's seconds.
_GROWTH = """
import time
import numpy as np
from synth.graph import small_pages
keep = []
with small_pages():
    for _ in range(12):
        t = time.perf_counter()
        keep.append(np.ones(32_000_000))
        print(time.perf_counter() - t)
"""


def growth_cost() -> list[float]:
    """Seconds to first touch each 256 MB block as one fresh process grows to 3 GB."""
    out = subprocess.run([sys.executable, "-c", _GROWTH], check=True, capture_output=True,
                         text=True).stdout
    return [float(x) for x in out.split()]


def page_cost() -> tuple[float, float]:
    """First touch of a fresh 400 MB array after 2 GB were freed, with numpy's huge pages and
    without, in seconds (each in a fresh process, best of 2 processes)."""
    return tuple(min(float(subprocess.run([sys.executable, "-c", _PAGES, on], check=True,
                                          capture_output=True, text=True).stdout)
                     for _ in range(2))
                 for on in ("1", "0"))


#: The fast refusal is shown at this limit (the default before the arcs' dicts were made on
#: first use), below the warehouse's arcs.
REFUSE_AT = 12_000_000


def measure_refusable(path):
    """The warehouse: the fast refusal at ``REFUSE_AT`` (map import + partition + sampled
    estimate, :func:`synth.graph_size.check_size`), then the graph with the default
    max_arcs on one worker (or its refusal)."""
    t0 = time.perf_counter()
    env = load_environment(path)
    part = partition(env)
    tp = time.perf_counter() - t0
    fast = None
    try:
        check_size(part, REFUSE_AT)
    except InvalidQueryError as exc:
        fast = {"fast_s": time.perf_counter() - t0, "fast": str(exc)}
    # The check the build itself makes first, at the default limit (the graph fits it).
    t1 = time.perf_counter()
    est = check_size(part, DEFAULT_MAX_ARCS)
    fast = {**(fast or {}), "check_s": time.perf_counter() - t1,
            "check_sources": None if est is None else est.sources}
    t0 = time.perf_counter()
    stages: dict = {}
    try:
        G = bounce_graph(part, workers=1, timings=stages)
    except InvalidQueryError as exc:
        return {"partition_s": tp, "refused": str(exc), "segments": part.n_segments,
                "refused_s": time.perf_counter() - t0, "sampled": sampled_arcs(part),
                **(fast or {})}
    tg = time.perf_counter() - t0
    # Not traced (tracemalloc slowed this build 2.5x): the process's peak resident memory,
    # which the smaller cases before it stay far below.
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    # One widest plan between the middles of two long walls (it also gathers the arc table).
    from synth.navigate import plan_navigation

    longest = np.argsort(-part.seg_length)[:2]
    pieces = [(int(s), part.seg_length[s] / 4, 3 * part.seg_length[s] / 4) for s in longest]
    t1 = time.perf_counter()
    plan = plan_navigation(G, *pieces, objective="widest")
    stages["first widest plan"] = time.perf_counter() - t1
    stages["plan found"] = plan.found
    # Then three more, between the next longest walls: what each later query costs.
    times = []
    for q in range(3):
        nxt = np.argsort(-part.seg_length)[2 + 2 * q : 4 + 2 * q]
        pieces = [(int(s), part.seg_length[s] / 4, 3 * part.seg_length[s] / 4) for s in nxt]
        t1 = time.perf_counter()
        plan_navigation(G, *pieces, objective="widest")
        times.append(time.perf_counter() - t1)
    stages["next widest plans (median of 3)"] = float(np.median(times))
    # From the arrays: graph_stats would make the arcs' dicts, refused past FILL_MAX_ARCS.
    u, v = G._safe_rows[:2]
    return {"partition_s": tp, "graph_s": tg, "two_s": None, "old_s": None, "peak_mb": None,
            "rss_mb": rss, "stages": stages, "segments": part.n_segments,
            "arcs": G.number_of_edges(),
            "safe_arcs": len(np.unique(u * part.n_segments + v)), **(fast or {})}


#: The coarse warehouse in a fresh process: its estimate, then its graph on one worker with
#: no limit; prints one JSON line (peak resident memory of the whole process included).
_COARSE = """
import json, resource, sys, time
from synth.graph import bounce_graph
from synth.graph_size import estimate_arcs
from synth.map_import import import_map
from synth.partitioning import partition
t0 = time.perf_counter()
env = import_map(sys.argv[1], simplify=0.09, min_area=0.03).env
part = partition(env)
t1 = time.perf_counter()
est = estimate_arcs(part)
out = {"n": env.n_edges, "segments": part.n_segments, "partition_s": t1 - t0,
       "estimate": est.estimate, "lower": est.lower, "rel_stderr": est.rel_stderr,
       "estimate_s": est.seconds, "sources": est.sources}
if sys.argv[2] == "build":
    t2 = time.perf_counter()
    G = bounce_graph(part, workers=1, max_arcs=None)
    out.update(graph_s=time.perf_counter() - t2, arcs=G.number_of_edges())
# VmHWM, not ru_maxrss: a child's ru_maxrss starts from its parent's peak on Linux.
with open("/proc/self/status") as f:
    hwm = [ln for ln in f if ln.startswith("VmHWM:")]
out["peak_rss_mb"] = (int(hwm[0].split()[1]) if hwm else
                      resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) / 1024
print(json.dumps(out))
"""


def measure_coarse(path, build: bool):
    """The warehouse imported coarser (about 4,000 segments, 1.2M arcs), in a fresh process."""
    out = subprocess.run([sys.executable, "-c", _COARSE, str(path),
                          "build" if build else "estimate"], check=True, capture_output=True,
                         text=True, env={**os.environ, "SYNTH_WORKERS": "1"}).stdout
    return json.loads(out.strip().splitlines()[-1])


def sampled_arcs(part, k=200):
    """Arcs per candidate pair on a random sample of pass-1 sources, and the arc count it
    projects: how far the refusal's upper bound (the candidate pairs) is from the graph."""
    from synth.graph import _facing_upper, _pass1
    from synth.visibility import candidate_pairs

    cand = candidate_pairs(part)
    up = _facing_upper(part, cand, part.env.tolerance)
    ctx = (part, part.env, part.seg_edge, part.seg_offset, part.seg_offset + part.seg_length, up)
    rng = np.random.default_rng(SEED)
    src = rng.choice(part.n_segments - 1, min(k, part.n_segments - 1), replace=False)
    t0 = time.perf_counter()
    n_arc = sum(len(_pass1(ctx, int(i))[1]) for i in src)
    ms = 1e3 * (time.perf_counter() - t0) / len(src)
    n_cand = 0
    for i in src:
        row = cand.indices[cand.indptr[i] : cand.indptr[i + 1]]
        n_cand += int((row > i).sum())
    return (f"a sample of {len(src)} sources: {n_arc} arcs of {n_cand} candidates "
            f"({n_arc / max(n_cand, 1):.3f}), about {cand.nnz * n_arc / max(n_cand, 1):,.0f} "
            f"arcs in all; pass 1 {ms:.1f} ms per source")


def bigpoly():
    path = SHARED / "corpus" / "models" / "map_bigpoly.json"
    if path.exists():
        return "bigpoly", load_environment(path)
    return "bigpoly (generated)", rooms_and_corridors(19, seed=SEED, vertices_per_room=10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=320)
    ap.add_argument("--reps", type=int, default=1, help="timed repetitions; the best is kept")
    ap.add_argument("--old-max-segments", type=int, default=2000,
                    help="time today's all-pairs path only up to this many segments")
    ap.add_argument("--no-memory", action="store_true", help="skip the tracemalloc runs")
    ap.add_argument("--no-warehouse", action="store_true")
    ap.add_argument("--no-coarse-build", action="store_true",
                    help="estimate the coarse warehouse only, do not build it (default: build "
                         "it, about 25 s and 1.2 GB)")
    ap.add_argument("--only", default=None,
                    help="run only the cases whose name contains this text (default: all)")
    ap.add_argument("--before", default=None,
                    help="a directory holding another synth package to time beside this one")
    ap.add_argument("--pairs", type=int, default=0,
                    help="with --before: also time the target cases this many times each in "
                         "fresh processes, the other synth and this one alternately (a before "
                         "and an after a minute apart, where a machine's speed drifts)")
    ap.add_argument("--numpy", action="store_true",
                    help="also time the target cases with SYNTH_NATIVE=0 (numpy code instead "
                         "of the compiled loops; same answers)")
    args = ap.parse_args()
    print(f"# synth {synth.__version__}, numpy {np.__version__}, python "
          f"{platform.python_version()}, {platform.machine()}, {os.cpu_count()} cores "
          f"(affinity {len(os.sched_getaffinity(0))}); stars seed={SEED} "
          f"irregularity={IRREGULARITY} spikiness={SPIKINESS}; times on 1 worker; compiled "
          f"loops {'on' if _native.AVAILABLE else 'off'}")
    on, off = page_cost()
    print(f"# first touch of a fresh 400 MB array, 2 s after 2 GB were freed: {on:.3f} s with "
          f"numpy's huge pages, {off:.3f} s without (graph builds and queries run without: "
          f"synth.graph.small_pages)", flush=True)
    grow = growth_cost()
    print("# first touch of fresh memory as one process grows to 3 GB, s per 256 MB block: "
          + " ".join(f"{x:.2f}" for x in grow), flush=True)
    cases = [(f"star n={n}", random_star(n, irregularity=IRREGULARITY, spikiness=SPIKINESS,
                                         seed=SEED), ("star", str(n)))
             for n in (10, 20, 40, 80, 160, 320) if n <= args.max_n]
    cases += [(f"worst t={t}", worst_case(t), ("worst", str(t)))
              for t in (2, 4, 8, 12) if 4 * t + 2 <= args.max_n]
    name, env = bigpoly()
    big_path = SHARED / "corpus" / "models" / "map_bigpoly.json"
    cases.append((name, env, ("file", str(big_path)) if big_path.exists() else ("rooms", "")))
    wh = SHARED / "maps" / "warehouse.yaml"
    if wh.exists() and not args.no_warehouse:
        cases.append(("warehouse", load_environment(wh), ("file", str(wh))))
        cases.append(("warehouse coarse", None, None))
    if args.only:
        cases = [c for c in cases if args.only in c[0]]
    print(f"{'case':>20} {'n':>5} {'segs':>6} {'arcs':>8} {'safe':>7} {'part s':>7} "
          f"{'graph s':>8} {'dicts s':>7} {'us/arc':>7} {'peak MB':>8} {'B/arc':>6} {'today s':>8} "
          f"{'before s':>8} {'x2 wrk':>6}", flush=True)
    rows = []
    for name, env, spec in cases:
        timed = name in TARGETS or name.startswith("bigpoly")
        b, b_refused, _ = before(args.before, spec) if timed else (None, False, None)
        bef = f"{b:8.2f}" if b is not None else f"{'-':>8}"
        if args.pairs and args.before and (name in TARGETS or name.startswith("bigpoly")):
            runs = [(before(args.before, spec), before(REPO, spec)) for _ in range(args.pairs)]
            pairs = [(x[0], y[0]) for x, y in runs]
            bs, ts = (np.array(z) for z in zip(*pairs, strict=True))
            print(f"# {name}: {args.pairs} alternating fresh processes, before / this code: "
                  + ", ".join(f"{x:.2f} / {y:.2f}" for x, y in pairs)
                  + f" s; means {bs.mean():.2f} / {ts.mean():.2f} s ({ts.mean() / bs.mean():.2f}x)",
                  flush=True)
            if all(x[2] and y[2] for x, y in runs):
                cb, ct = (np.array([r[k][2] for r in runs]).mean(axis=0) for k in (0, 1))
                print(f"# {name}: the same runs' means, before / this code: page faults "
                      f"{cb[0]:,.0f} / {ct[0]:,.0f}, kernel time {cb[1]:.2f} / {ct[1]:.2f} s, "
                      f"peak resident {cb[2]:,.0f} / {ct[2]:,.0f} MB", flush=True)
        if args.numpy and (name in TARGETS or name.startswith("bigpoly")):
            t_np = before(REPO, spec, native=False)[0]
            t_c = before(REPO, spec)[0]
            print(f"# {name}: partition + graph in a fresh process {t_c:.2f} s with the "
                  f"compiled loops, {t_np:.2f} s without (SYNTH_NATIVE=0)", flush=True)
        if name == "warehouse":
            r = measure_refusable(wh)
            r["before_s"], r["before_refused"] = b, b_refused
            rows.append((name, env, r))
            print(f"# {name}: at --max-arcs {REFUSE_AT:,}, "
                  + (f"refused {r['fast_s']:.2f} s after the start (import + partition + "
                     f"estimate): {r['fast']}" if "fast" in r else "no fast refusal"),
                  flush=True)
            print(f"# {name}: the build's own size check at the default max_arcs "
                  f"{DEFAULT_MAX_ARCS:,}: passed in {r['check_s']:.2f} s from "
                  f"{r['check_sources']} sampled sources", flush=True)
            if "refused" in r:
                print(f"{name:>20} {env.n_edges:>5} {r['segments']:>6} refused at the default "
                      f"max_arcs after {r['partition_s']:.2f} s import + partition + "
                      f"{r['refused_s']:.2f} s (before: {bef.strip()} s)", flush=True)
                print(f"# {name}: {r['refused']}", flush=True)
                print(f"# {name}: {r['sampled']}", flush=True)
                continue
            # What a user gets: synth plan MAP.yaml builds at the map's default clearance.
            pairs = [(at_clearance(args.before, wh) if args.before else None,
                      at_clearance(REPO, wh)) for _ in range(max(1, args.pairs))]
            d, _t, arcs, safe = pairs[0][1]
            ts = np.array([p[1][1] for p in pairs])
            bs = (np.array([p[0][1] for p in pairs]) if args.before else None)
            print(f"# {name} at the map's default clearance {d:.3g} m (as synth plan builds it): "
                  f"{arcs:,} arcs, {safe:,} safe; partition + graph, one worker, fresh "
                  f"processes: " + ", ".join(f"{t:.2f}" for t in ts) + f" s (mean {ts.mean():.2f})"
                  + ("" if bs is None else "; before: " + ", ".join(f"{t:.2f}" for t in bs)
                     + f" s (mean {bs.mean():.2f}, {ts.mean() / bs.mean():.2f}x)"), flush=True)
        elif name == "warehouse coarse":
            c = measure_coarse(wh, not args.no_coarse_build)
            print(f"{name:>20} {c['n']:>5} {c['segments']:>6} "
                  + (f"{c['arcs']:>8} {'':>7} {c['partition_s']:>7.3f} {c['graph_s']:>8.3f} "
                     f"{1e6 * (c['partition_s'] + c['graph_s']) / c['arcs']:>7.1f} "
                     f"(peak RSS {c['peak_rss_mb']:.0f} MB, whole process)"
                     if "arcs" in c else "not built"), flush=True)
            print(f"# {name}: estimate {c['estimate']:,.0f} arcs +- {100 * c['rel_stderr']:.1f} "
                  f"%, at least {c['lower']:,} at 99.9 %, from {c['sources']} sources in "
                  f"{c['estimate_s']:.2f} s"
                  + (f"; built: {c['arcs']:,} arcs" if "arcs" in c else ""), flush=True)
            continue
        else:
            r = measure(env, args.reps, args.old_max_segments, not args.no_memory)
            r["before_s"] = b
            rows.append((name, env, r))
        tot = r["partition_s"] + r["graph_s"]
        if r.get("rss_mb") is not None:
            print(f"# {name}: peak resident memory of the whole process {r['rss_mb']:,.0f} MB "
                  f"({r['rss_mb'] * 2**20 / r['arcs']:.0f} B an arc); stages "
                  + ", ".join(f"{k} {v:.2f} s" if isinstance(v, float) else f"{k} {v}"
                              for k, v in r["stages"].items()), flush=True)
        old = f"{r['old_s']:8.2f}" if r["old_s"] is not None else f"{'-':>8}"
        mem = (f"{r['peak_mb']:8.1f} {r['peak_mb'] * 2**20 / max(r['arcs'], 1):6.0f}"
               if r["peak_mb"] is not None else f"{'-':>8} {'-':>6}")
        two = f"{r['graph_s'] / r['two_s']:>6.2f}" if r["two_s"] else f"{'-':>6}"
        fill = f"{r['fill_s']:>7.3f}" if r.get("fill_s") is not None else f"{'-':>7}"
        print(f"{name:>20} {env.n_edges:>5} {r['segments']:>6} {r['arcs']:>8} "
              f"{r['safe_arcs']:>7} {r['partition_s']:>7.3f} {r['graph_s']:>8.3f} {fill} "
              f"{1e6 * tot / max(r['arcs'], 1):>7.1f} {mem} {old} {bef} {two}", flush=True)
    for name, _env, r in rows:
        if r.get("est") is not None:
            e = r["est"]
            print(f"# {name}: estimate {e.estimate:,.0f} arcs +- {100 * e.rel_stderr:.1f} %, "
                  f"at least {e.lower:,} at 99.9 % ({e.sources} sources, {e.seconds:.2f} s); "
                  f"built {r['arcs']:,} (estimate {100 * (e.estimate / r['arcs'] - 1):+.1f} %)")
    built = [r for _, _, r in rows if "refused" not in r]
    big = [(r["arcs"], r["segments"], r["partition_s"] + r["graph_s"]) for r in built
           if r["arcs"] > 1000]
    if len(big) >= 2:
        a, sg, t = (np.log([b[k] for b in big]) for k in range(3))
        print(f"# fitted exponent of build time vs arcs: {np.polyfit(a, t, 1)[0]:.2f}, "
              f"vs segments: {np.polyfit(sg, t, 1)[0]:.2f} (over {len(big)} cases)")
    mem = [(r["arcs"], r["peak_mb"]) for r in built if r["peak_mb"] and r["arcs"] > 1000]
    if len(mem) >= 2:
        a, pk = (np.log([x[k] for x in mem]) for k in range(2))
        print(f"# fitted exponent of peak memory vs arcs: {np.polyfit(a, pk, 1)[0]:.2f}")
    for name, _env, r in rows:
        key = "bigpoly" if name.startswith("bigpoly") else name
        if key in TARGETS:
            bef = "" if r.get("before_s") is None else f", before {r['before_s']:.2f} s"
            if "refused" in r:
                print(f"# target {name} under {TARGETS[key]} s: refused (MISSED){bef}")
                continue
            tot = r["partition_s"] + r["graph_s"]
            if r.get("before_refused"):
                bef = f", before: refused after {r['before_s']:.2f} s"
            old = "" if r["old_s"] is None else f", today {r['old_s']:.2f} s"
            print(f"# target {name} under {TARGETS[key]} s: {tot:.2f} s "
                  f"({'met' if tot < TARGETS[key] else 'MISSED'}){old}{bef}")


if __name__ == "__main__":
    main()
