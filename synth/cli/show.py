"""``synth show``: describe an environment (a model file, a built-in name or ``-``).

``synth show MODEL [--json OUT] [--plot OUT] [--labels edges|segments|none]`` prints the name,
size, holes, reflex vertices, perimeter and units, how synth re-numbered the input (said once,
here), then a table of the user's edges ``eK`` (input vertex K to K+1) with the segments of
P' on each. ``--json`` writes the model file (as synth stores it, with the user's numbering)
plus that table under ``"edges"``; ``--plot`` a figure labelled with the edge ids (default),
the segment ids or nothing.
"""

from __future__ import annotations

import argparse

from synth.cli.common import load_model, save_plot, write_json
from synth.environment import Environment
from synth.partitioning import Partition, partition

__all__ = ["add_parser", "run", "edge_table"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``show`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("show",
                              help="describe an environment: its edges and their segments")
    p.add_argument("model", metavar="MODEL",
                   help="model file (.json, .geojson, .wkt), built-in model name (synth "
                        "models lists them) or - for standard input")
    p.add_argument("--plot", metavar="OUT", help="write a figure (.png, .svg or .pdf; "
                   "default: not drawn)")
    p.add_argument("--labels", choices=("edges", "segments", "none"), default="edges",
                   help="what the figure labels: your edge ids eK, the segment ids of P', or "
                        "nothing (default edges)")
    p.add_argument("--json", metavar="OUT", help="write the environment as synth stores it "
                   "and the edge table (- for standard output; default: not written)")
    return p


def edge_table(env: Environment, part: Partition) -> list[dict]:
    """One row per user edge ``eK``, in the user's order, with the segments on it.

    Each row: ``edge`` (the user's K), ``ring``, ``from_vertex``/``to_vertex`` (input vertex
    indices in the ring as written), ``start``/``end`` (coordinates in the user's direction),
    ``length``, ``stored_as`` (synth's internal edge id) and ``reversed`` (synth stores the
    edge the other way round), and ``segments``: every segment of P' on the edge with its
    arc lengths ``[lo, hi]`` measured from the user's start vertex K. A zero-length edge
    (repeated vertex) has ``length`` 0 and no segments.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("l_shape")
    >>> rows = edge_table(env, partition(env))
    >>> rows[0]["edge"], [s["id"] for s in rows[0]["segments"]]
    (0, [0, 1, 2])
    """
    nb = env.numbering
    starts = [0]
    for c in nb.counts:
        starts.append(starts[-1] + c)
    rows = []
    for user in range(nb.n_user):
        r = max(k for k in range(len(nb.counts)) if starts[k] <= user)
        v = user - starts[r]
        row = {"edge": user, "ring": "outer" if r == 0 else f"hole {r - 1}",
               "from_vertex": v, "to_vertex": (v + 1) % nb.counts[r]}
        k = int(env._internal_of_user[user])
        if k < 0:
            row.update(start=None, end=None, length=0.0, stored_as=None, reversed=None,
                       segments=[])
            rows.append(row)
            continue
        rev = env.user_reversed(k)
        a, b = env.edge_start[k].tolist(), env.edge_end[k].tolist()
        segs = []
        for s in part.segments_of_edge(k):
            piece = part.piece(int(s))
            lo, hi = env.user_interval(k, piece.lo, piece.hi)
            segs.append({"id": int(s), "interval": [lo, hi]})
        segs.sort(key=lambda d: d["interval"][0])
        row.update(start=b if rev else a, end=a if rev else b,
                   length=float(env.edge_length[k]), stored_as=k, reversed=rev,
                   segments=segs)
        rows.append(row)
    return rows


def _fmt_pt(p) -> str:
    return "-" if p is None else f"({p[0]:.6g}, {p[1]:.6g})"


def run(args: argparse.Namespace) -> int:
    """Run ``synth show``; returns 0."""
    env = load_model(args.model)
    part = partition(env)
    print(f"name: {env.name}")
    if env.description:
        print(f"description: {env.description}")
    if env.source:
        print(f"source: {env.source}")
    print(f"vertices: {len(env.vertices)}")
    print(f"edges: {env.n_edges}")
    print(f"holes: {len(env.holes)}")
    print(f"reflex vertices: {int(env.reflex().sum())}")
    print(f"perimeter: {env.perimeter:.6g}")
    print(f"units: {env.units}")
    print(f"segments of P': {part.n_segments}")
    note = env.numbering_note()
    if note:
        print(f"numbering: {note}")
    rows = edge_table(env, part)
    print(f"{'edge':>6}  {'ring':<7} {'vertices':>9}  {'from':>22} {'to':>22} {'length':>10}"
          "  segments (arc lengths from the edge's start)")
    for row in rows:
        verts = f"{row['from_vertex']}->{row['to_vertex']}"
        if row["stored_as"] is None:
            segs = "(zero length: repeated vertex, merged)"
        else:
            segs = ", ".join(f"{s['id']} [{s['interval'][0]:.4g}, {s['interval'][1]:.4g}]"
                             for s in row["segments"])
        print(f"{'e' + str(row['edge']):>6}  {row['ring']:<7} {verts:>9}  "
              f"{_fmt_pt(row['start']):>22} {_fmt_pt(row['end']):>22} {row['length']:>10.5g}"
              f"  {segs}")
    if args.json:
        write_json(args.json, {**env.to_dict(), "edges": rows}, "environment")
    if args.plot:
        save_plot(args.plot, "plot_environment", env, partition=part, labels=args.labels)
    return 0
