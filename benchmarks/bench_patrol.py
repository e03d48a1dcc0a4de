"""Patrol synthesis: compiled (parameterised) convex problems vs rebuilding them, a whole
request on the office model, and the width / contraction tradeoff figure.

Run: ``python benchmarks/bench_patrol.py [--solves N] [--seed S] [--out DIR]``

1. Per-candidate solve time. For cycles of the office model's room patrol (4 stages) the
   width model h(w) is solved ``N`` times at random widths, (a) re-using one compiled cvxpy
   problem (parameters only change: DPP, the way synth.patrol works) and (b) building and
   compiling a new problem for every solve. The same is timed for a whole candidate (the
   bisection of :func:`synth.optimize.max_width`) with and without a shared ModelBank.
2. The total time of patrol requests on the office model (graph built once, timed apart).
3. The tradeoff curve (best narrowest width against the contraction budget rho) for the
   pentagon, the heptagon (per-stage and constant intervals) and the office room, written to
   ``reports/patrol_tradeoff.png`` (matplotlib Agg) with a provenance JSON beside it.
4. Invariant patrols (issue 15): requests with no whole-segment cycle (two_rooms 3,4,5,6 and
   random strictly convex polygons), the planner's time, the width found, the certificate,
   and entering each from another start set (``--invariant-only`` runs just this part).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

# Run from a checkout without installing: the package lives one folder up.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synth.graph import bounce_graph  # noqa: E402
from synth.model_files import load_environment  # noqa: E402
from synth.optimize import ModelBank, WidthModel, max_width  # noqa: E402
from synth.patrol import PatrolQuery, plan_patrol  # noqa: E402
from synth.patrol_query import cycle_stages  # noqa: E402
from synth.report import patrol_report  # noqa: E402

ROOM = (3, 4, 5, 6)  # the office's first room below the corridor: left, floor, right, top


def _versions() -> dict:
    import cvxpy
    import matplotlib
    import networkx

    return {"python": platform.python_version(), "numpy": np.__version__,
            "cvxpy": cvxpy.__version__, "networkx": networkx.__version__,
            "matplotlib": matplotlib.__version__, "machine": platform.machine(),
            "processor": platform.processor() or platform.uname().machine,
            "system": platform.platform()}


def bench_solves(G, n_solves: int, rng: np.random.Generator) -> dict:
    res = plan_patrol(G, edges=ROOM, rho=0.5)
    st = cycle_stages(G, res.segments)
    w_top = float((np.minimum(st.hi, math.pi - 0.01) - np.maximum(st.lo, 0.01)).min())
    widths = rng.uniform(0.05 * w_top, 0.9 * w_top, n_solves)
    model = WidthModel(st.n)
    model.solve(st, float(widths[0]))  # first solve compiles; not counted
    t0 = time.perf_counter()
    for w in widths:
        model.solve(st, float(w))
    compiled = (time.perf_counter() - t0) / n_solves
    t0 = time.perf_counter()
    for w in widths:
        WidthModel(st.n).solve(st, float(w))
    rebuilt = (time.perf_counter() - t0) / n_solves
    # A whole candidate: the bisection on the width, with a budget that binds.
    rho = 1e-3
    bank = ModelBank()
    max_width(st, rho=rho, bank=bank)
    reps = max(3, n_solves // 10)
    t0 = time.perf_counter()
    for _ in range(reps):
        sol = max_width(st, rho=rho, bank=bank)
    cand_compiled = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        max_width(st, rho=rho)
    cand_rebuilt = (time.perf_counter() - t0) / reps
    return {"cycle": list(res.segments), "stages": st.n, "solve_compiled_s": compiled,
            "solve_rebuilt_s": rebuilt, "candidate_compiled_s": cand_compiled,
            "candidate_rebuilt_s": cand_rebuilt, "candidate_solves": sol.solves,
            "candidate_status": sol.status, "candidate_rho": rho}


def bench_requests(G) -> list[dict]:
    rows = []
    for label, q in [
        ("room 3,4,5,6 width rho=0.5", PatrolQuery(edges=ROOM, rho=0.5)),
        ("room 3,4,5,6 width rho=0.02", PatrolQuery(edges=ROOM, rho=0.02)),
        ("room 3,4,5,6 contraction w=0.05", PatrolQuery(edges=ROOM, objective="contraction",
                                                        width=0.05)),
        ("room 3,4,5 <=5 bounces", PatrolQuery(edges=(3, 4, 5), max_bounces=5, rho=0.3)),
        ("room 3,4,5,6 tradeoff", PatrolQuery(edges=ROOM, objective="tradeoff")),
        ("room 2..6 (impossible)", PatrolQuery(edges=(2, 3, 4, 5, 6))),
    ]:
        t0 = time.perf_counter()
        r = plan_patrol(G, q)
        dt = time.perf_counter() - t0
        rows.append({"request": label, "status": r.status, "seconds": dt,
                     "candidates": r.candidates, "truncated": r.truncated,
                     "tried": r.candidates_tried, "solves": r.solves,
                     "width_deg": math.degrees(r.width) if r.found else None,
                     "reason": r.reason})
    return rows


def tradeoff_figure(graphs: dict, out: Path, rhos) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    curves = {}
    for label, (G, edges, constant) in graphs.items():
        r = plan_patrol(G, edges=edges, objective="tradeoff", rhos=rhos, constant=constant)
        w = np.degrees(r.curve[:, 1])
        curves[label] = {"rho": r.curve[:, 0].tolist(), "width_deg": w.tolist(),
                         "cycle": list(r.segments)}
        ax.plot(r.curve[:, 0], w, marker="o", ms=3, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("contraction budget per lap  rho")
    ax.set_ylabel("best narrowest action interval (deg)")
    ax.set_title("patrol: tolerance of turning error vs contraction")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return curves


def bench_invariant(n_random: int, seed: int) -> list[dict]:
    from synth.certify import simulate_plan
    from synth.environment import Environment
    from synth.generate import random_star
    from synth.patrol_entry import enter_patrol
    from synth.patrol_query import candidate_cycles
    from synth.simulate import run_schedule

    cases = [("two_rooms 3,4,5,6", load_environment("two_rooms"), (3, 4, 5, 6), "e0")]
    # Strictly convex polygons (n random angles on a circle) with no whole-segment cycle for
    # the request, where a fixed angle settles into it (tests/test_invariant.py's cases).
    for n, s, seq in ((6, 1, (0, 2, 3)), (6, 11, (0, 2, 4)), (9, 7, (0, 2, 4)),
                      (9, 13, (0, 2, 4)), (12, 1, (0, 4, 8))):
        a = np.sort(np.random.default_rng(s).uniform(0, 2 * np.pi, n))
        env = Environment(100 * np.column_stack([np.cos(a), np.sin(a)]))
        cases.append((f"convex {n}-gon seed {s} {seq}", env, seq, "e1"))
    # Random stars: the edge sequence a fixed-angle robot settles into from edge 0.
    for s in range(n_random):
        env = random_star(10, irregularity=0.4, spikiness=0.25, seed=seed + s)
        ell = float(env.edge_length[0])
        sim = run_schedule(env, start_edge=0, start_positions=[0.5 * ell],
                           intervals=[(0.5, 0.5)] * 120)
        tail = sim.edges[0, -24:].tolist()
        for p in range(3, 7):
            if all(tail[i] == tail[i + p] for i in range(len(tail) - p)) and \
                    len(set(tail[-p:])) == p:
                seq = tuple(tail[-p:])
                cases.append((f"star seed {seed + s} {seq}", env, seq,
                              "e1" if seq[0] == 0 else "e0"))
                break
    rows = []
    for label, env, edges, start in cases:
        G = bounce_graph(env)
        q = PatrolQuery(edges=edges)
        whole = bool(candidate_cycles(G, q).cycles)
        t0 = time.perf_counter()
        r = plan_patrol(G, q)
        t_plan = time.perf_counter() - t0
        row = {"request": label, "whole_segment_cycle": whole, "status": r.status,
               "invariant": r.invariant, "seconds": t_plan,
               "width_deg": math.degrees(r.width) if r.found else None,
               "certified": r.to_plan().certified if r.found else None}
        if r.found:
            t0 = time.perf_counter()
            p = enter_patrol(G, r, start)
            row["entry_seconds"] = time.perf_counter() - t0
            row["entry_certified"] = p.certified
            if p.found:
                sim = simulate_plan(p, robots=2000, seed=seed, laps=20)
                row["entry_failures"] = sim.failures
        rows.append(row)
        print(f"  {label:34s} whole {str(whole):5s} {r.status:11s} inv {str(r.invariant):5s} "
              f"{t_plan * 1e3:8.1f} ms  width {row['width_deg'] or 0:7.3f} deg  certified "
              f"{row['certified']}  entry {row.get('entry_seconds', 0) * 1e3:7.1f} ms "
              f"certified {row.get('entry_certified')} failures {row.get('entry_failures')}")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solves", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "reports")
    ap.add_argument("--random", type=int, default=10,
                    help="random star polygons in part 4 (default 10)")
    ap.add_argument("--invariant-only", action="store_true", help="run part 4 only")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    if args.invariant_only:
        print("invariant patrols (no whole-segment cycle unless 'whole True'):")
        rows = bench_invariant(args.random, args.seed)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "patrol_invariant.json").write_text(json.dumps(
            {"seed": args.seed, "versions": _versions(), "rows": rows}, indent=1))
        return 0

    t0 = time.perf_counter()
    office = bounce_graph(load_environment("office"))
    t_graph = time.perf_counter() - t0
    print(f"office graph: {office.number_of_nodes()} segments, {office.number_of_edges()} arcs, "
          f"built in {t_graph:.2f} s (once per environment, not part of a request)")

    s = bench_solves(office, args.solves, rng)
    print(f"\nper-candidate solve, {s['stages']}-stage cycle {s['cycle']} ({args.solves} solves):")
    print(f"  compiled (parameters only):  {s['solve_compiled_s'] * 1e3:8.2f} ms / solve"
          f"   (target < 20 ms)")
    print(f"  rebuilt every time:          {s['solve_rebuilt_s'] * 1e3:8.2f} ms / solve"
          f"   ({s['solve_rebuilt_s'] / s['solve_compiled_s']:.1f}x slower)")
    print(f"  whole candidate, rho={s['candidate_rho']} ({s['candidate_solves']} solves, "
          f"{s['candidate_status']}): {s['candidate_compiled_s'] * 1e3:.1f} ms compiled, "
          f"{s['candidate_rebuilt_s'] * 1e3:.1f} ms rebuilt")

    rows = bench_requests(office)
    print("\nrequests on the office model (graph reused):")
    print(f"  {'request':34s} {'status':11s} {'ms':>8s} {'cands':>6s} {'tried':>6s} "
          f"{'solves':>6s} {'width deg':>9s}")
    for r in rows:
        wd = f"{r['width_deg']:9.3f}" if r["width_deg"] is not None else "        -"
        cand = f"{r['candidates']}{'+' if r['truncated'] else ''}"
        print(f"  {r['request']:34s} {r['status']:11s} {r['seconds'] * 1e3:8.1f} {cand:>6s} "
              f"{r['tried']:6d} {r['solves']:6d} {wd}")
    imp = rows[-1]
    print(f"  impossible request reason: {imp['reason']}")
    print("\n" + patrol_report(plan_patrol(office, edges=ROOM, rho=0.5)))

    rhos = tuple(float(r) for r in np.geomspace(1e-3, 0.99, 15))
    pent = bounce_graph(load_environment("pentagon"))
    hept = bounce_graph(load_environment("heptagon"))
    fig_path = args.out / "patrol_tradeoff.png"
    t0 = time.perf_counter()
    curves = tradeoff_figure({
        "pentagon, all edges": (pent, (0, 1, 2, 3, 4), False),
        "heptagon, all edges": (hept, tuple(range(7)), False),
        "heptagon, all edges, constant": (hept, tuple(range(7)), True),
        "office room 3,4,5,6": (office, ROOM, False),
    }, fig_path, rhos)
    t_fig = time.perf_counter() - t0
    print(f"\ntradeoff curves ({len(rhos)} budgets each) in {t_fig:.2f} s -> {fig_path}")
    for label, c in curves.items():
        w = c["width_deg"]
        print(f"  {label:32s} width {w[0]:7.3f} deg at rho={rhos[0]:.3g} .. "
              f"{w[-1]:7.3f} deg at rho={rhos[-1]:.3g}")
    prov = {"seed": args.seed, "solves": args.solves, "versions": _versions(),
            "graph_seconds": t_graph, "solve": s, "requests": rows, "tradeoff": curves}
    (args.out / "patrol_tradeoff.json").write_text(json.dumps(prov, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
