"""Which bounce rule family does better where (paper §8.2), over a subset of the corpus.

For polygons of ``../shared/corpus/models`` (evenly spread over those of 5 to 20 vertices;
outside the repository, the script exits cleanly when it is absent) it builds the bounce
graph once and asks, for a seeded sample of ordered pairs of original edges (whole-edge
start and goal sets), the ``widest`` and the ``constant`` plan under each rule (fixed: the
exact graph search of synth.navigate; the others: the walk searches of synth.rule_plans,
except relative constant: its candidate paths). Per rule and objective it prints the
reachable fraction of the pairs, the distribution of the required accuracy ε (half the
narrowest command) over the pairs reached, how many plans are proven optimal (exact
searches; relative constant: every candidate path examined), and how many pairs the rule
answers strictly better than the fixed rule (it has a plan where fixed has none, or a wider
one) or strictly worse. Every plan found is certified by the planner; the count of plans
whose certificate failed is printed too (it should be 0).

Usage: ``python benchmarks/bench_rules.py [--models N] [--min-n A] [--max-n B] [--pairs P]
[--max-bounces K] [--candidates C] [--out FILE]`` (defaults 16, 5, 20, 30, 6, 100,
benchmarks/reports/bench_rules.txt).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import networkx as nx
import numpy as np

import synth
from synth.graph import bounce_graph
from synth.model_files import load_environment
from synth.rule_plans import plan_rule_navigation
from synth.rules import RULE_KINDS

CORPUS = Path(__file__).resolve().parents[2] / "shared" / "corpus"
SEED = 0
OBJECTIVES = ("widest", "constant")


def _quantiles(xs) -> str:
    if not xs:
        return f"{'-':>29s}"
    q = np.quantile(xs, [0.25, 0.5, 0.75])
    return f"{q[0]:9.4f} {q[1]:9.4f} {q[2]:9.4f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", type=int, default=16,
                    help="polygons, evenly spread over the eligible sizes (default 16)")
    ap.add_argument("--min-n", type=int, default=5, help="fewest vertices (default 5)")
    ap.add_argument("--max-n", type=int, default=20, help="most vertices (default 20)")
    ap.add_argument("--pairs", type=int, default=30, help="edge pairs per polygon (default 30)")
    ap.add_argument("--max-bounces", type=int, default=6, help="longest plan (default 6)")
    ap.add_argument("--candidates", type=int, default=100,
                    help="candidate paths per query, relative constant (default 100)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "reports" / "bench_rules.txt"))
    args = ap.parse_args()
    models_dir = CORPUS / "models"
    if not models_dir.is_dir():
        print(f"corpus not found at {models_dir}: nothing to do")
        return 0
    lines: list[str] = []

    def out(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    out(f"synth {synth.__version__}, numpy {np.__version__}, networkx {nx.__version__}, "
        f"python {platform.python_version()}, {platform.machine()}, seed {SEED}")
    out(f"bench_rules: {args.models} corpus polygons of {args.min_n}-{args.max_n} vertices, "
        f"{args.pairs} ordered edge pairs each (whole edges), k = {args.max_bounces}, "
        f"{args.candidates} candidate paths (relative constant)")
    files = sorted(models_dir.glob("*.json"))
    sizes = []
    for f in files:
        d = json.loads(f.read_text())
        n = len(d["outer"]) + sum(len(h) for h in d.get("holes", []))
        sizes.append((n, f.name, f))
    sizes.sort()
    eligible = [x for x in sizes if args.min_n <= x[0] <= args.max_n]
    idx = np.unique(np.linspace(0, len(eligible) - 1, min(args.models, len(eligible)))
                    .round().astype(int))
    chosen = [eligible[i] for i in idx]
    rng = np.random.default_rng(SEED)
    res = {(r, o): [] for r in RULE_KINDS for o in OBJECTIVES}  # (model, pair, plan facts)
    secs = {(r, o): 0.0 for r in RULE_KINDS for o in OBJECTIVES}
    t_all = time.perf_counter()
    for n, name, f in chosen:
        env = load_environment(str(f))
        t = time.perf_counter()
        G = bounce_graph(env)
        build = time.perf_counter() - t
        ne = env.n_edges
        allp = [(a, b) for a in range(ne) for b in range(ne) if a != b]
        pick = rng.choice(len(allp), size=min(args.pairs, len(allp)), replace=False)
        t = time.perf_counter()
        for i in sorted(pick.tolist()):
            a, b = allp[i]
            for rule in RULE_KINDS:
                for obj in OBJECTIVES:
                    t0 = time.perf_counter()
                    p = plan_rule_navigation(G, f"e{a}", f"e{b}", rule=rule, objective=obj,
                                             max_bounces=args.max_bounces,
                                             max_candidates=args.candidates)
                    secs[(rule, obj)] += time.perf_counter() - t0
                    res[(rule, obj)].append(
                        dict(model=name, pair=(a, b), found=p.found, status=str(p.status),
                             eps=p.required_accuracy, certified=p.certified))
        out(f"  {name:45s} n={n:3d} {G.number_of_nodes():4d} segments "
            f"{G.number_of_edges():6d} arcs, graph {build:5.2f} s, queries "
            f"{time.perf_counter() - t:6.1f} s")
    out()
    out(f"{'rule':10s} {'objective':9s} {'reached':>9s} {'eps q25':>9s} {'median':>9s} "
        f"{'q75':>9s} {'optimal':>8s} {'better':>7s} {'worse':>6s} {'cert.fail':>9s} "
        f"{'s/query':>8s}")
    for obj in OBJECTIVES:
        base = res[("fixed", obj)]
        for rule in RULE_KINDS:
            rows = res[(rule, obj)]
            found = [r for r in rows if r["found"]]
            eps = [r["eps"] for r in found]
            opt = sum(r["status"] == "optimal" for r in found)
            better = sum(1 for r, f0 in zip(rows, base, strict=True) if r["found"] and (
                not f0["found"] or r["eps"] > f0["eps"] + 1e-9))
            worse = sum(1 for r, f0 in zip(rows, base, strict=True) if f0["found"] and (
                not r["found"] or r["eps"] < f0["eps"] - 1e-9))
            fails = sum(r["status"] == "solver_error" for r in rows)
            out(f"{rule:10s} {obj:9s} {len(found):4d}/{len(rows):<4d} {_quantiles(eps)} "
                f"{opt:8d} {better:7d} {worse:6d} {fails:9d} "
                f"{secs[(rule, obj)] / max(len(rows), 1):8.3f}")
    out()
    out("reached: pairs with a plan; eps: required accuracy (rad) over the pairs reached; "
        "optimal: plans proven best (graph searches over walks; relative constant: over every "
        "candidate path); "
        "better: pairs where the rule has a plan and fixed none, or a larger eps; worse: the "
        "reverse.")
    wins = [(rule, r["model"], r["pair"], r["eps"]) for rule in RULE_KINDS if rule != "fixed"
            for r, f0 in zip(res[(rule, "constant")], res[("fixed", "constant")], strict=True)
            if r["found"] and not f0["found"]]
    if wins:
        out("constant plans where fixed has none (first 10): "
            + "; ".join(f"{ru} {m} e{a}->e{b} eps {e:.4f}" for ru, m, (a, b), e in wins[:10]))
    out(f"total {time.perf_counter() - t_all:.1f} s")
    Path(args.out).write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
