"""synth beside the authors' reference implementation on the 112-polygon corpus.

For every polygon of ``../shared/corpus/models`` (outside the repository; the script exits
cleanly when it is absent) it computes the partition and the bounce graph and prints, beside
the figures the reference implementation computed (``reference-figures.json``, master HEAD):
segments of P', arcs, safe arcs, unreachable fraction, strongly/weakly connected components
and the total time of both. A summary counts agreements and lists the disagreements; the
reference is fallible (its README lists known faults), so a difference is a question, and
``tests/test_graph.py`` shows which side is right on the models where they differ.

Usage: ``python benchmarks/bench_corpus.py [--limit N] [--max-n N]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import synth
from synth.errors import SynthError
from synth.graph import bounce_graph, graph_stats
from synth.model_files import load_environment
from synth.partitioning import partition

CORPUS = Path(__file__).resolve().parents[2] / "shared" / "corpus"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="only the first N polygons")
    ap.add_argument("--max-n", type=int, default=90, help="skip polygons with more vertices")
    args = ap.parse_args()
    if not (CORPUS / "reference-figures.json").exists():
        print(f"# reference corpus not present at {CORPUS}: nothing to compare")
        return 0
    ref = {e["id"]: e for e in json.loads((CORPUS / "reference-figures.json").read_text())}
    print(f"# synth {synth.__version__}, numpy {np.__version__}, python "
          f"{platform.python_version()}, {os.cpu_count()} cores; corpus {CORPUS}")
    print(f"{'polygon':<46} {'n':>4} {'seg':>9} {'arcs':>13} {'safe':>13} {'unreach':>15} "
          f"{'scc':>7} {'wcc':>5} {'time s':>13}")
    agree = {"segments": 0, "arcs": 0, "safe": 0, "scc": 0, "wcc": 0}
    compared = 0
    ratios = []
    diffs = []
    names = sorted(ref)[: args.limit]
    for name in names:
        path = CORPUS / "models" / f"{name}.json"
        r = ref[name]["results"].get("master_HEAD_152343e", {})
        try:
            env = load_environment(path)
        except SynthError as exc:
            print(f"{name:<46} rejected: {exc}")
            continue
        if env.n_edges > args.max_n:
            continue
        t0 = time.perf_counter()
        G = bounce_graph(partition(env))
        dt = time.perf_counter() - t0
        st = graph_stats(G)
        ok = r.get("status") == "ok"
        rt = r.get("t_total_s")

        def pair(mine, theirs, fmt="{}"):
            t = fmt.format(theirs) if theirs is not None else "-"
            return f"{fmt.format(mine)}/{t}"

        fu = pair(st.unreachable_fraction, r.get("frac_unreachable") if ok else None, "{:.4f}")
        print(f"{name:<46} {env.n_edges:>4} {pair(st.n_segments, r.get('n_partitioned')):>9} "
              f"{pair(st.n_arcs, r.get('bvg_arcs') if ok else None):>13} "
              f"{pair(st.n_safe_arcs, r.get('safe_arcs') if ok else None):>13} "
              f"{fu:>15} "
              f"{pair(st.scc, r.get('scc') if ok else None):>7} "
              f"{pair(st.wcc, r.get('wcc') if ok else None):>5} "
              f"{pair(dt, rt, '{:.2f}'):>13}", flush=True)
        if not ok:
            continue
        compared += 1
        for key, mine, theirs in (("segments", st.n_segments, r.get("n_partitioned")),
                                  ("arcs", st.n_arcs, r.get("bvg_arcs")),
                                  ("safe", st.n_safe_arcs, r.get("safe_arcs")),
                                  ("scc", st.scc, r.get("scc")), ("wcc", st.wcc, r.get("wcc"))):
            if mine == theirs:
                agree[key] += 1
            elif key == "segments":
                diffs.append(f"{name}: segments {mine} vs {theirs}")
        if rt:
            ratios.append(rt / dt)
    print(f"# compared with the reference's successful runs: {compared} polygons")
    for key, k in agree.items():
        print(f"#   {key:<8} equal on {k}/{compared}")
    if ratios:
        print(f"# reference time / synth time: median {np.median(ratios):.1f}x, "
              f"min {np.min(ratios):.1f}x, max {np.max(ratios):.1f}x")
    for d in diffs:
        print(f"#   differs: {d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
