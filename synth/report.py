"""Reports: the figures of a bounce graph as a printable table and a self-contained JSON.

The JSON written by ``synth analyze --json`` holds the oriented environment, every segment
(id, endpoints, original edge) and every arc with its side, ψ and safe interval(s), so that the
graph can be checked without the library.
"""

from __future__ import annotations

import networkx as nx

from synth.graph import INTERVALS, PSI, SIDE, graph_stats

__all__ = ["graph_report", "format_graph_report"]


def graph_report(G: nx.DiGraph, timings: dict | None = None) -> dict:
    """Everything ``synth analyze`` prints and writes, as plain JSON-ready data.

    Examples
    --------
    >>> from synth.environment import load_environment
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
         "edge": int(part.seg_edge[s])}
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
