"""``synth analyze``: the partition, the bounce visibility graph and its safe arcs.

``synth analyze MODEL [--json OUT] [--plot OUT]`` prints the graph report
(:func:`synth.report.format_graph_report`); ``--json`` writes every segment and arc with its
side, psi and safe intervals, ``--plot`` the partition (Fig. 11) beside the safe graph
(Fig. 10).
"""

from __future__ import annotations

import argparse

from synth.cli.common import load_model, save_plot, write_json
from synth.cli.graph_options import add_graph_options, progress_for
from synth.graph import bounce_graph
from synth.report import format_graph_report, graph_report

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``analyze`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("analyze", help="partition, bounce graph and safe-graph figures")
    p.add_argument("model", metavar="MODEL", help="model file, built-in model name or - "
                   "(standard input)")
    p.add_argument("--json", metavar="OUT", help="write segments (with your edge ids) and "
                   "every arc with its side, psi and safe intervals (- for standard output; "
                   "default: not written)")
    p.add_argument("--plot", metavar="OUT", help="figure: partition (Fig. 11) and safe graph "
                   "(Fig. 10) (.png, .svg or .pdf; default: not drawn)")
    # Always a fresh build: the report prints the build's own timings.
    add_graph_options(p, cache=False)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``synth analyze``; returns 0."""
    env = load_model(args.model)
    timings: dict = {}
    cb, stop = progress_for(args)
    try:
        G = bounce_graph(env, timings=timings, max_arcs=args.max_arcs, progress=cb,
                         needs_fill=True)  # the report reads every arc's dict
    finally:
        stop()
    rep = graph_report(G, timings)
    print(format_graph_report(rep))
    if args.json:
        write_json(args.json, rep, "graph")
    if args.plot:
        save_plot(args.plot, "plot_analysis", G)
    return 0
