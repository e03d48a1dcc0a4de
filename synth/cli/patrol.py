"""``synth patrol``: a stable patrol cycle visiting walls in a given cyclic order.

``synth patrol MODEL (--edges I,J,K | --segments I,J,K) [--objective NAME] [--rho R]
[--constant] [--max-bounces K] [--epsilon E] [--json OUT] [--plot OUT]`` prints the patrol
report (:func:`synth.report.patrol_report`); the objectives are
:data:`synth.patrol.OBJECTIVES`. Exit status 1 when no cycle exists.
"""

from __future__ import annotations

import argparse

from synth.cli.common import check_plot_path, positive_int, save_plot, write_json
from synth.environment import load_environment
from synth.errors import InvalidQueryError
from synth.graph import bounce_graph
from synth.patrol import OBJECTIVES, PatrolQuery, plan_patrol
from synth.report import patrol_report

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``patrol`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("patrol", help="stable patrol cycle visiting walls in order")
    p.add_argument("model", metavar="MODEL", help="model file or built-in model name")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--edges", metavar="I,J,K", help="original edges to visit cyclically")
    g.add_argument("--segments", metavar="I,J,K", help="segments of P' to visit cyclically")
    p.add_argument("--objective", choices=OBJECTIVES, default="width")
    p.add_argument("--rho", type=float, default=0.9, metavar="R",
                   help="worst-case contraction per lap, in (0, 1)")
    p.add_argument("--constant", action="store_true", help="one action interval for every stage")
    p.add_argument("--max-bounces", type=positive_int, default=None, metavar="K",
                   help="bounces per lap (more than the walls allows intermediate bounces)")
    p.add_argument("--epsilon", type=float, default=None, metavar="E",
                   help="position accuracy for the laps-to-epsilon count (model units)")
    p.add_argument("--json", metavar="OUT", help="write the patrol plan file")
    p.add_argument("--plot", metavar="OUT", help="figure: predicted cycle and simulated robots")
    return p


def _id_list(text: str, what: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise InvalidQueryError(f"{what} {text!r}: expected comma-separated integers") from None
    if not ids:
        raise InvalidQueryError(f"{what}: empty list")
    return ids


def run(args: argparse.Namespace) -> int:
    """Run ``synth patrol``: 0 when a cycle exists, 1 when none does."""
    check_plot_path(args.plot)
    if not 0.0 < args.rho < 1.0:
        raise InvalidQueryError(f"--rho {args.rho:g} is not in (0, 1)")
    if args.epsilon is not None and not args.epsilon > 0:
        raise InvalidQueryError(f"--epsilon {args.epsilon:g} must be positive")
    env = load_environment(args.model)
    G = bounce_graph(env)
    kw = {"edges": _id_list(args.edges, "--edges")} if args.edges else {
        "segments": _id_list(args.segments, "--segments")}
    query = PatrolQuery(**kw, objective=args.objective, rho=args.rho, constant=args.constant,
                        max_bounces=args.max_bounces, epsilon=args.epsilon)
    result = plan_patrol(G, query)
    print(patrol_report(result))
    if args.json:
        write_json(args.json, result.to_plan_dict())
    if args.plot and result.cycle is not None:
        save_plot(args.plot, "plot_patrol", G, result)
    return 0 if result.cycle is not None else 1
