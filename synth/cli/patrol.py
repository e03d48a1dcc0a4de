"""``synth patrol``: a stable patrol cycle visiting walls in a given cyclic order.

``synth patrol MODEL (--edges I,J,K | --segments I,J,K) [--objective NAME] [--rho R]
[--constant] [--max-bounces K] [--epsilon E] [--start SET] [--json OUT] [--plot OUT]``
prints the patrol report (:func:`synth.report.patrol_report`); the objectives are
:data:`synth.patrol.OBJECTIVES`. With ``--start`` the plan enters the patrol from that set
(:func:`synth.patrol_entry.enter_patrol`: a funnel into the cycle's first invariant set, then
the cycle) and ``--json`` writes that one plan. Exit status 1 when no cycle (or no entry)
exists.
"""

from __future__ import annotations

import argparse

from synth.cli.common import (
    id_list,
    incidence,
    load_model,
    positive_float,
    positive_int,
    save_plot,
    unit_interval,
    write_json,
)
from synth.cli.graph_options import add_graph_options, graph_for, progress_for
from synth.cli.robot_options import add_robot_options, robot_for, robot_record
from synth.errors import InvalidQueryError
from synth.optimize import DEFAULT_MARGIN
from synth.patrol import OBJECTIVES, PatrolQuery, plan_patrol
from synth.report import patrol_report
from synth.rule_plans import plan_rule_patrol
from synth.rules import RULE_KINDS
from synth.sets import BoundarySet, check_edge_set, resolve_set

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``patrol`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("patrol", help="stable patrol cycle visiting walls in order")
    p.add_argument("model", metavar="MODEL", help="model file or built-in model name")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--edges", metavar="I,J,K", type=id_list,
                   help="your edges to visit cyclically (edge K: input vertex K to K+1); "
                        "this or --segments is required, no default")
    g.add_argument("--segments", metavar="I,J,K", type=id_list,
                   help="segments of P' to visit cyclically (ids as synth show lists them); "
                        "this or --edges is required, no default")
    p.add_argument("--objective", choices=OBJECTIVES, default="width",
                   help="width: widest narrowest interval within the contraction budget; "
                        "contraction: least contraction per lap; tradeoff: best width per "
                        "budget (default width)")
    p.add_argument("--rho", type=unit_interval, default=0.9, metavar="R",
                   help="worst-case contraction per lap, in (0, 1) (default 0.9)")
    p.add_argument("--constant", action="store_true",
                   help="one action interval for every stage (default: one per stage)")
    p.add_argument("--max-bounces", type=positive_int, default=None, metavar="K",
                   help="bounces per lap; more than the walls allows intermediate bounces "
                        "(default: one per wall)")
    p.add_argument("--min-incidence", type=incidence(0.5, zero=False), default=DEFAULT_MARGIN,
                   metavar="A", help="no stage leaves within A radians of its wall "
                   f"(default {DEFAULT_MARGIN:g})")
    p.add_argument("--epsilon", type=positive_float, default=None, metavar="E",
                   help="position accuracy for the laps-to-epsilon count, model units "
                        "(default 1e-3 of the first segment's length)")
    p.add_argument("--rule", choices=RULE_KINDS, default="fixed",
                   help="bounce rule the robot follows (DESIGN 1): fixed, monotonic, relative "
                        "or specular (default fixed); other rules than fixed keep a heading "
                        "set that repeats lap after lap, objective width only, no --rho")
    p.add_argument("--start", metavar="SET", default=None,
                   help="enter the patrol from this start set: SEG, SEG:LO:HI (arc lengths in "
                        "model units from the segment's start) or eK (your edge K); a funnel "
                        "into the cycle's first invariant set, then the cycle (default: none, "
                        "the robot starts in that set)")
    p.add_argument("--entry-bounces", type=positive_int, default=6, metavar="K",
                   help="most bounces of the entry funnel, in bounces (default 6)")
    p.add_argument("--json", metavar="OUT", help="write the patrol plan file (- for stdout; "
                   "default: not written)")
    p.add_argument("--plot", metavar="OUT", help="figure: predicted cycle and simulated robots "
                   "(.png, .svg or .pdf; default: not drawn)")
    add_graph_options(p)
    add_robot_options(p)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``synth patrol``: 0 when a cycle exists, 1 when none does."""
    env = load_model(args.model)
    robot = robot_for(args.model, env, args)
    env = robot.env
    if args.edges:
        internal = []
        for k in args.edges:
            try:
                internal.append(env.edge_of_user(k, prefix=""))
            except InvalidQueryError as exc:
                raise InvalidQueryError(f"--edges: {exc}") from None
        kw = {"edges": tuple(internal)}
    else:
        kw = {"segments": args.segments}
    start = None
    if args.start is not None:
        if args.rule != "fixed":
            raise InvalidQueryError(f"--start: entering a patrol needs the fixed rule, not "
                                    f"--rule {args.rule}")
        try:
            start = BoundarySet.parse(args.start)
        except (InvalidQueryError, ValueError) as exc:
            raise InvalidQueryError(f"--start: {exc}") from None
        try:  # the user's edge and its interval: before the graph
            check_edge_set(env, start, "--start")
        except InvalidQueryError as exc:
            raise InvalidQueryError(f"--start {start}: {exc}") from None
    G = graph_for(env, args, needs_fill=True)  # cycle search reads the arcs' dicts
    query = PatrolQuery(**kw, objective=args.objective, rho=args.rho, constant=args.constant,
                        max_bounces=args.max_bounces, epsilon=args.epsilon,
                        margin=args.min_incidence)
    if args.rule != "fixed":
        return _run_rule(G, query, args)
    if start is not None:
        resolve_set(G.graph["partition"], start, "--start")  # refuse before planning
    cb, stop = progress_for(args)
    try:
        result = plan_patrol(G, query, progress=cb)
    finally:
        stop()
    print(patrol_report(result, env))
    entered = None
    if start is not None and result.found:
        from synth.patrol_entry import enter_patrol  # the funnel NLP (CasADi) only on use

        entered = enter_patrol(G, result, start, max_bounces=args.entry_bounces)
        print(entry_report(entered))
    if args.json:
        d = result.to_plan_dict() if entered is None else entered.to_dict()
        d["query"] = ({"edges": [f"e{k}" for k in args.edges]} if args.edges
                      else {"segments": list(args.segments)})
        write_json(args.json, robot_record(d, robot), "patrol")
    if args.plot and entered is not None and entered.found:
        # The entered patrol as the user asked for it: robots from the start set, through
        # the entry stages, then laps of the cycle (the plan file's own simulation).
        from synth.certify import simulate_plan

        sim = simulate_plan(entered, robots=100, seed=0, laps=3)
        save_plot(args.plot, "plot_plan_simulation", entered, sim)
    elif args.plot:  # without a cycle: the requested walls, titled "no strategy"
        save_plot(args.plot, "plot_patrol", G, result)
    if entered is not None and not entered.found:
        return 1
    return 0 if result.cycle is not None else 1


def entry_report(plan) -> str:
    """The lines ``synth patrol --start`` adds: the entry's stages and its verdict."""
    entry = plan.extra.get("entry", {})
    k = int(entry.get("stages", 0))
    if not plan.found:
        return f"entry: {plan.status}: {plan.reason}"
    lines = [f"entry: {k} stage(s) into the first invariant set, then the cycle "
             f"[{plan.status}, certified: {'yes' if plan.certified else 'no'}]"]
    for j, st in enumerate(plan.stages[:k]):
        lo, hi = st.actions
        lines.append(f"  entry stage {j}: {st.source[0]} -> {st.target[0]}  actions "
                     f"[{lo:.4f}, {hi:.4f}] rad")
    return "\n".join(lines)


def _run_rule(G, query: PatrolQuery, args: argparse.Namespace) -> int:
    """``synth patrol --rule R`` for a rule other than fixed: the plan table, 0 or 1."""
    from synth.cli.plan import format_plan_table  # the stage table both commands print

    if args.objective != "width":
        raise InvalidQueryError(f"--objective {args.objective}: the {args.rule} rule takes "
                                "width only")
    plan = plan_rule_patrol(G, query, rule=args.rule)
    walls = (", ".join(f"e{k}" for k in args.edges) if args.edges
             else "segments " + ", ".join(str(k) for k in args.segments))
    print(f"patrol of {walls} under the {args.rule} rule")  # the request as the user wrote it
    print(format_plan_table(plan))
    if args.json:
        d = plan.to_dict()
        d["query"] = ({"edges": [f"e{k}" for k in args.edges]} if args.edges
                      else {"segments": list(args.segments)})
        write_json(args.json, d, "patrol")
    if args.plot and plan.found:  # one lap of robots running the rule (synth.certify)
        save_plot(args.plot, "plot_plans", [plan], partition=G.graph["partition"],
                  robots=100, seed=0)
    elif args.plot:
        save_plot(args.plot, "plot_no_patrol", G.graph["partition"], query, plan.reason)
    return 0 if plan.found else 1
