"""Reports: a bounce graph's figures and a patrol's table, as printable text and JSON.

The JSON written by ``synth analyze --json`` holds the oriented environment, every segment
(id, endpoints, original edge in synth's stored order and the user's id ``user_edge``) and every
arc with its side, ψ and safe interval(s), so that the
graph can be checked without the library.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np

from synth.graph import INTERVALS, PSI, SIDE, graph_stats
from synth.patrol import PatrolResult

__all__ = ["graph_report", "format_graph_report", "patrol_report"]


def graph_report(G: nx.DiGraph, timings: dict | None = None) -> dict:
    """Everything ``synth analyze`` prints and writes, as plain JSON-ready data.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> rep = graph_report(bounce_graph(load_environment("square")))
    >>> rep["summary"]["segments"], rep["summary"]["safe_arcs"]
    (4, 8)
    """
    part = G.graph["partition"]
    env = part.env
    st = graph_stats(G)
    summary = {
        "model": env.name,
        "vertices": env.n_edges,
        "holes": len(env.holes),
        "segments": st.n_segments,
        "arcs": st.n_arcs,
        "safe_arcs": st.n_safe_arcs,
        "unreachable_fraction": st.unreachable_fraction,
        "unreachable": list(st.unreachable),
        "sinks": list(st.sinks),
        "strongly_connected": st.scc,
        "weakly_connected": st.wcc,
    }
    segments = [
        {"id": int(s), "start": part.seg_start[s].tolist(), "end": part.seg_end[s].tolist(),
         "edge": int(part.seg_edge[s]), "user_edge": env.user_edge(int(part.seg_edge[s]))}
        for s in range(part.n_segments)
    ]
    arcs = [
        {"from": int(i), "to": int(j), "side": d[SIDE], "psi": d[PSI],
         "intervals": [list(iv) for iv in d[INTERVALS]]}
        for i, j, d in G.edges(data=True)
    ]
    return {"summary": summary, "timings_s": dict(timings or {}),
            "environment": env.to_dict(), "segments": segments, "arcs": arcs}


def format_graph_report(rep: dict) -> str:
    """The table ``synth analyze`` prints."""
    s = rep["summary"]
    lines = [
        f"model                 {s['model']}",
        f"original vertices     {s['vertices']} ({s['holes']} holes)",
        f"segments of P'        {s['segments']}",
        f"arcs                  {s['arcs']}",
        f"safe arcs             {s['safe_arcs']}",
        f"unreachable fraction  {s['unreachable_fraction']:.4f} "
        f"(segments {', '.join(map(str, s['unreachable'])) or 'none'})",
        f"sinks                 {', '.join(map(str, s['sinks'])) or 'none'}",
        f"strongly connected    {s['strongly_connected']}",
        f"weakly connected      {s['weakly_connected']}",
    ]
    for k, v in rep["timings_s"].items():
        lines.append(f"time {k:<16} {v * 1e3:.1f} ms")
    return "\n".join(lines)


def patrol_report(result: PatrolResult, env=None) -> str:
    """The table ``synth patrol`` prints: cycle, intervals, limit cycle, confinement.

    With ``env`` (the environment patrolled), edges are written in the user's ids
    (:meth:`synth.environment.Environment.user_edge`); otherwise in synth's stored order.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> from synth.patrol import PatrolQuery, plan_patrol
    >>> G = bounce_graph(load_environment("square"))
    >>> print(patrol_report(plan_patrol(G, PatrolQuery(edges=(0, 1, 2, 3)))).splitlines()[0])
    patrol of edges 0, 1, 2, 3: optimal
    """
    q = result.query
    what = "segments" if q.by_segment else "edges"

    def edge(e: int) -> int:
        return int(e) if env is None else env.user_edge(int(e))

    seq = q.sequence if q.by_segment else tuple(edge(e) for e in q.sequence)
    lines = [f"patrol of {what} {', '.join(map(str, seq))}: {result.status}"]
    cand = f"candidates: {result.candidates} (cap {result.cap}"
    cand += ", truncated)" if result.truncated else ")"
    cand += f", solved {result.candidates_tried}, {result.solves} convex solves"
    lines.append(cand)
    if result.reason:
        lines.append(f"reason: {result.reason}")
    if q.objective == "tradeoff" and len(result.curve):
        lines.append("tradeoff:    rho   best width (deg)")
        for r, w in result.curve:
            ws = f"{math.degrees(w):10.4f}" if math.isfinite(w) else "      none"
            lines.append(f"          {r:6.3f}   {ws}")
    if not result.found:
        return "\n".join(lines)
    c = result.cycle
    lines.append(f"objective {q.objective}: {result.value:.6g}   narrowest width "
                 f"{math.degrees(result.width):.4f} deg   required accuracy "
                 f"{math.degrees(result.required_accuracy):.4f} deg")
    lines.append(f"contraction per lap: {c.contraction:.6g} nominal, "
                 f"{c.worst_contraction:.6g} worst case")
    lines.append(f"laps to eps={c.epsilon:.4g}: {c.laps_to_epsilon} ({c.bounces_to_epsilon} "
                 f"bounces); laps to confinement: {c.laps_to_confinement}")
    inv = bool(getattr(result, "invariant", False))
    if inv:
        lines.append("invariant sets: every stage is safe from its set (arc lengths along its "
                     "segment), not from its whole segment")
    head = (f"{'stage':>5} {'from':>5} {'to':>5} {'edge':>5} {'lo deg':>9} {'hi deg':>9} "
            f"{'contact':>22} {'confined to':>22}" + (f" {'invariant set':>22}" if inv else ""))
    lines.append(head)
    segs = result.segments
    for k, (a, b) in enumerate(zip(segs, segs[1:] + segs[:1], strict=True)):
        lo, hi = np.degrees(result.intervals[k])
        px, py = c.points[k]
        cl, ch = c.confinement[k]
        lines.append(f"{k:>5} {a:>5} {b:>5} {edge(result.edges[k]):>5} {lo:9.4f} {hi:9.4f} "
                     f"{f'({px:.4g}, {py:.4g})':>22} {f'[{cl:.4g}, {ch:.4g}]':>22}"
                     + (f" {f'[{result.sets[k][0]:.4g}, {result.sets[k][1]:.4g}]':>22}"
                        if inv else ""))
    lines += [f"warning: {w}" for w in result.warnings]
    t = result.timings
    lines.append("time: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in t.items()))
    return "\n".join(lines)
