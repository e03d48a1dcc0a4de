"""The ``synth`` command line.

Each subcommand is one ``_add_NAME(subparsers) -> parser`` and ``_run_NAME(args) -> int``
pair, registered in :data:`COMMANDS`; :func:`main` builds the parser from that list. To add
a command, write the pair and append it to the list.

Every failure (bad input file, unknown model, out-of-range segment, bad argument) prints one
line ``synth: error: <what and where>`` to stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections import Counter
from collections.abc import Callable

import numpy as np

from synth import __version__
from synth.cli_args import angle as _angle
from synth.cli_args import check_plot_path as _check_plot_path
from synth.cli_args import nonneg_int as _nonneg_int
from synth.cli_args import positive_int as _positive_int
from synth.cli_args import save_plot as _save_plot
from synth.cli_args import write_json as _write_json
from synth.environment import Environment, load_environment
from synth.errors import InvalidQueryError, SynthError

__all__ = ["main", "COMMANDS"]

log = logging.getLogger(__name__)

EXIT_ERROR = 2


class _UsageError(Exception):
    """An argparse error, turned into one line by :func:`main`."""


class _Parser(argparse.ArgumentParser):
    # argparse prints the usage and exits; we want one line and a return code instead.
    def error(self, message: str):  # type: ignore[override]
        where = self.prog.partition(" ")[2]  # "synth simulate" -> "simulate"
        raise _UsageError(f"{where}: {message}" if where else message)


# ------------------------------------------------------------------------ helpers
def _parse_start(text: str, part) -> tuple[int, float | None]:
    """``SEG:POS`` (a point) or ``SEG`` (the whole segment) on the partition P'."""
    seg_text, _, pos_text = text.partition(":")
    try:
        seg = int(seg_text)
    except ValueError:
        raise InvalidQueryError(f"--start {text!r}: SEG must be an integer segment id") from None
    try:
        seg = part.check_segment(seg)
    except InvalidQueryError as exc:
        raise InvalidQueryError(f"--start {text}: {exc}") from None
    if not pos_text:
        return seg, None
    try:
        pos = float(pos_text)
    except ValueError:
        raise InvalidQueryError(f"--start {text!r}: POS must be a number") from None
    length = float(part.seg_length[seg])
    if not (math.isfinite(pos) and 0.0 <= pos <= length):
        raise InvalidQueryError(
            f"--start {text}: position {pos:g} is outside segment {seg} (length {length:g})"
        )
    return seg, pos


# --------------------------------------------------------------------------- show
def _add_show(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("show", help="describe an environment (a model file or built-in name)")
    p.add_argument("model", metavar="MODEL", help="model file or built-in model name")
    p.add_argument("--plot", metavar="OUT", help="write a figure of P' (.png or .svg)")
    p.add_argument("--json", metavar="OUT", help="write the oriented environment as JSON")
    return p


def _run_show(args) -> int:
    _check_plot_path(args.plot)
    env = load_environment(args.model)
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
    if args.json:
        _write_json(args.json, env.to_dict())
    if args.plot:
        from synth.partition import partition
        from synth.plot import plot_environment

        part = partition(env)
        _save_plot(args.plot, lambda: plot_environment(env, partition=part))
    return 0


# ----------------------------------------------------------------------- simulate
def _add_simulate(sub) -> argparse.ArgumentParser:
    from synth.rules import RULE_KINDS

    p = sub.add_parser("simulate", help="Monte Carlo rollout of a bounce rule, or of a plan file",
                       description="synth simulate MODEL --rule ... runs a bounce rule; "
                                   "synth simulate PLAN.json [--robots M] validates a plan.")
    p.add_argument("model", metavar="MODEL|PLAN.json",
                   help="model file or built-in model name, or a plan file")
    p.add_argument("--rule", choices=RULE_KINDS)
    p.add_argument("--theta", type=_angle, metavar="T", help="rule angle in (0, pi), radians")
    p.add_argument("--interval", type=_angle, nargs=2, metavar=("LO", "HI"),
                   help="non-deterministic rule: draw theta uniformly from [LO, HI] per bounce")
    p.add_argument("--start", metavar="SEG:POS",
                   help="segment id of P' and arc length on it; SEG alone spreads the "
                        "robots uniformly over the segment")
    p.add_argument("--heading", type=_angle, metavar="H",
                   help="launch heading in (0, pi) relative to the start segment "
                        "(default: drawn from the rule)")
    p.add_argument("--bounces", type=_nonneg_int, metavar="K")
    p.add_argument("--robots", type=_positive_int, default=None, metavar="M",
                   help="robots (default 1 for a rule, 10000 for a plan)")
    p.add_argument("--seed", type=_nonneg_int, default=0, metavar="S")
    p.add_argument("--json", metavar="OUT", help="write all contacts as JSON")
    p.add_argument("--plot", metavar="OUT", help="write a figure of the rollouts")
    return p


def _run_simulate(args) -> int:
    from synth.cli_plan import is_plan_file, run_simulate_plan
    from synth.partition import partition
    from synth.rules import Rule
    from synth.simulate import rollout

    _check_plot_path(args.plot)
    if is_plan_file(args.model):
        return run_simulate_plan(args)
    for flag, value in (("--rule", args.rule), ("--start", args.start),
                        ("--bounces", args.bounces)):
        if value is None:
            raise InvalidQueryError(f"simulate {args.model}: {flag} is required for a model")
    args.robots = args.robots or 1
    env = load_environment(args.model)
    part = partition(env)
    seg, pos = _parse_start(args.start, part)
    if args.rule == "specular":
        if args.interval is not None:
            raise InvalidQueryError("--interval: the specular rule takes no interval")
        rule = Rule("specular")
        heading = args.heading if args.heading is not None else args.theta
        if heading is None:
            raise InvalidQueryError("--rule specular needs --heading (or --theta) to launch")
    else:
        if (args.theta is None) == (args.interval is None):
            raise InvalidQueryError(f"--rule {args.rule} needs exactly one of --theta, --interval")
        interval = tuple(args.interval) if args.interval is not None else None
        if interval is not None and interval[0] > interval[1]:
            raise InvalidQueryError(f"--interval {interval[0]:g} {interval[1]:g}: LO > HI")
        rule = Rule(args.rule, theta=args.theta, interval=interval)
        heading = args.heading
    # A stream of its own for the start positions: the rollout draws its angles from
    # default_rng(seed), and sharing it would tie each robot's position to its first angle.
    rng = np.random.default_rng([args.seed, 1])
    length = float(part.seg_length[seg])
    seg_pos = (np.full(args.robots, pos) if pos is not None
               else rng.uniform(0.0, length, args.robots))
    edge = int(part.seg_edge[seg])
    result = rollout(env, rule, start_edge=edge,
                     start_positions=part.seg_offset[seg] + seg_pos,
                     first_heading=heading, bounces=args.bounces, seed=args.seed)
    _print_rollout(env, part, result)
    if args.json:
        _write_json(args.json, _rollout_json(env, part, result, args, rule, seg, seg_pos))
    if args.plot:
        from synth.plot import plot_rollouts

        _save_plot(args.plot, lambda: plot_rollouts(env, result, partition=part))
    return 0


def _segments_of(part, rollout) -> tuple[np.ndarray, np.ndarray]:
    """Segments of P' and positions on them for every live contact (-1 / NaN otherwise)."""
    m, k1 = rollout.edges.shape
    segs = np.full((m, k1), -1, dtype=np.int64)
    spos = np.full((m, k1), np.nan)
    live = rollout.edges >= 0
    if live.any():
        s, p = part.from_edge_positions(rollout.edges[live], rollout.positions[live])
        segs[live], spos[live] = s, p
    return segs, spos


def _print_rollout(env: Environment, part, rollout) -> None:
    segs, spos = _segments_of(part, rollout)
    print(f"robot 0: {rollout.bounces} bounces")
    print(f"{'k':>4} {'seg':>5} {'pos':>11} {'edge':>5} {'x':>12} {'y':>12} {'heading':>9}")
    for k in range(rollout.bounces + 1):
        if rollout.edges[0, k] < 0:
            print(f"{k:>4}  (escaped)")
            break
        x, y = rollout.points[0, k]
        h = rollout.headings[0, k]
        print(f"{k:>4} {segs[0, k]:>5} {spos[0, k]:>11.5g} {rollout.edges[0, k]:>5} "
              f"{x:>12.6g} {y:>12.6g} {h:>9.5f}")
    alive = int(rollout.alive.sum())
    print(f"robots: {rollout.robots}, alive: {alive}, escaped: {rollout.robots - alive}")
    final = Counter(segs[rollout.alive, -1].tolist())
    common = ", ".join(f"{s}: {c}" for s, c in final.most_common(5))
    print(f"final segment (count): {common if common else '-'}")


def _rollout_json(env, part, rollout, args, rule, seg, seg_pos) -> dict:
    segs, spos = _segments_of(part, rollout)

    def clean(a):  # JSON has no NaN: use null
        return [[None if not np.isfinite(v) else float(v) for v in row] for row in a]

    return {
        "kind": "rollout",
        "synth_version": __version__,
        "environment": env.to_dict(),
        "rule": {"kind": rule.kind, "theta": rule.theta,
                 "interval": list(rule.interval) if rule.interval else None},
        "start": {"segment": seg, "positions": [float(p) for p in seg_pos],
                  "heading": args.heading},
        "bounces": rollout.bounces,
        "robots": rollout.robots,
        "seed": args.seed,
        "alive": rollout.alive.tolist(),
        "segments": segs.tolist(),
        "segment_positions": clean(spos),
        "edges": rollout.edges.tolist(),
        "edge_positions": clean(rollout.positions),
        "headings": clean(rollout.headings),
        "points": [clean(p) for p in rollout.points],
    }


# ----------------------------------------------------------------------- generate
def _add_generate(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("generate", help="write a random or worst-case environment")
    p.add_argument("kind", choices=("star", "rooms", "worst-case"))
    p.add_argument("--n", type=_positive_int, default=20, metavar="N", help="star: vertices")
    p.add_argument("--irregularity", type=float, default=0.5, metavar="I")
    p.add_argument("--spikiness", type=float, default=0.3, metavar="S")
    p.add_argument("--rooms", type=_positive_int, default=3, metavar="R")
    p.add_argument("--vertices-per-room", type=_positive_int, default=8, metavar="V")
    p.add_argument("--t", type=_positive_int, default=4, metavar="T", help="worst-case: t")
    p.add_argument("--seed", type=_nonneg_int, default=0, metavar="S")
    p.add_argument("--out", "--json", required=True, metavar="FILE", dest="out",
                   help="model file to write (.json)")
    p.add_argument("--plot", metavar="OUT", help="figure of the generated environment")
    return p


def _run_generate(args) -> int:
    from synth import generate

    if args.kind == "star":
        env = generate.random_star(args.n, irregularity=args.irregularity,
                                   spikiness=args.spikiness, seed=args.seed)
    elif args.kind == "rooms":
        env = generate.rooms_and_corridors(args.rooms, seed=args.seed,
                                           vertices_per_room=args.vertices_per_room)
    else:
        env = generate.worst_case(args.t)
    _check_plot_path(args.plot)
    print(f"{env.name}: {env.n_edges} vertices, {int(env.reflex().sum())} reflex, "
          f"{len(env.holes)} holes")
    _write_json(args.out, env.to_dict())
    if args.plot:
        from synth.plot import plot_environment

        _save_plot(args.plot, lambda: plot_environment(env))
    return 0


# ------------------------------------------------------------------------ analyze
def _add_analyze(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("analyze", help="partition, bounce graph and safe-graph figures")
    p.add_argument("model", metavar="MODEL", help="model file or built-in model name")
    p.add_argument("--json", metavar="OUT", help="write segments and every arc with its "
                   "side, psi and safe intervals")
    p.add_argument("--plot", metavar="OUT", help="figure: partition (Fig. 11) and safe graph "
                   "(Fig. 10)")
    return p


def _run_analyze(args) -> int:
    from synth.graph import bounce_graph
    from synth.report import format_graph_report, graph_report

    _check_plot_path(args.plot)
    env = load_environment(args.model)
    timings: dict = {}
    G = bounce_graph(env, timings=timings)  # times the partition too
    rep = graph_report(G, timings)
    print(format_graph_report(rep))
    if args.json:
        _write_json(args.json, rep)
    if args.plot:
        from synth.plot import plot_analysis

        _save_plot(args.plot, lambda: plot_analysis(G))
    return 0


# ------------------------------------------------------------------------- patrol
def _add_patrol(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("patrol", help="stable patrol cycle visiting walls in order")
    p.add_argument("model", metavar="MODEL", help="model file or built-in model name")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--edges", metavar="I,J,K", help="original edges to visit cyclically")
    g.add_argument("--segments", metavar="I,J,K", help="segments of P' to visit cyclically")
    p.add_argument("--objective", choices=("width", "contraction", "tradeoff"), default="width")
    p.add_argument("--rho", type=float, default=0.9, metavar="R",
                   help="worst-case contraction per lap, in (0, 1)")
    p.add_argument("--constant", action="store_true", help="one action interval for every stage")
    p.add_argument("--max-bounces", type=_positive_int, default=None, metavar="K",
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


def _run_patrol(args) -> int:
    from synth.graph import bounce_graph
    from synth.patrol import PatrolQuery, plan_patrol
    from synth.report import patrol_report

    _check_plot_path(args.plot)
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
        _write_json(args.json, result.to_plan_dict())
    if args.plot and result.cycle is not None:
        from synth.plot import plot_patrol

        _save_plot(args.plot, lambda: plot_patrol(G, result))
    return 0 if result.cycle is not None else 1


def _add_plan(sub) -> argparse.ArgumentParser:
    from synth.cli_plan import add_plan_parser

    return add_plan_parser(sub)


def _run_plan(args) -> int:
    from synth.cli_plan import run_plan

    return run_plan(args)


def _add_localize(sub) -> argparse.ArgumentParser:
    from synth.cli_funnel import add_localize_parser

    return add_localize_parser(sub)


def _run_localize(args) -> int:
    from synth.cli_funnel import run_localize

    return run_localize(args)


#: The subcommands: (add, run) pairs. Append new commands here.
COMMANDS: list[tuple[Callable, Callable]] = [
    (_add_plan, _run_plan),
    (_add_show, _run_show),
    (_add_analyze, _run_analyze),
    (_add_simulate, _run_simulate),
    (_add_patrol, _run_patrol),
    (_add_localize, _run_localize),
    (_add_generate, _run_generate),
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = _Parser(prog="synth", description="Bouncing-robot strategy synthesis.")
    parser.add_argument("--version", action="version", version=f"synth {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add, run in COMMANDS:
        add(sub).set_defaults(_run=run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``synth`` command; returns the exit status (0 ok, 2 error).

    Examples
    --------
    >>> main(["show", "square"])  # doctest: +ELLIPSIS
    name: square
    ...
    0
    """
    try:
        args = build_parser().parse_args(argv)
        return int(args._run(args) or 0)
    except _UsageError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
    except SynthError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
    except SystemExit as exc:  # --help, --version: argparse's own exits
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_ERROR
    return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
