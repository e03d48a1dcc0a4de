"""``synth plan``: guaranteed navigation plans, printed as stage tables.

``synth plan [MODEL] [--start SET] [--goal SET] [--objective NAME ...] [--max-bounces K]
[--min-width W] [--json OUT] [--plot OUT]`` prints a stage table like the paper's (§7.1.2).
A SET is ``12`` (segment 12 of P'), ``12:100:120`` (arc lengths 100 to 120 on segment 12) or
``e3`` (original edge 3). With no arguments it answers the paper's query on ``two_rooms``,
segment 0 to segment 16, and prints the ``fewest`` and ``widest`` plans side by side.

The objectives are the graph searches of :data:`synth.navigate.OBJECTIVES` and, under the
names of :data:`FUNNEL_ALIASES`, the tracked-set planner's :data:`synth.funnel.FUNNEL_OBJECTIVES`.
The stage table is also what ``synth simulate PLAN.json`` prints (:func:`format_plan_table`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

from synth.cli.common import (
    incidence,
    load_model,
    nonneg_width,
    positive_int,
    save_plot,
    write_json,
)
from synth.cli.graph_options import add_graph_options, graph_for, progress_for
from synth.cli.robot_options import (
    add_robot_options,
    format_contacts,
    map_import_of,
    robot_for,
    robot_record,
)
from synth.errors import InvalidQueryError
from synth.funnel import FUNNEL_OBJECTIVES, plan_funnel
from synth.model_files import DEFAULT_MODEL
from synth.navigate import OBJECTIVES, plan_navigation
from synth.plan import Plan
from synth.robot import plan_geojson, wall_contacts
from synth.rule_plans import DEFAULT_MAX_CANDIDATES, RULE_OBJECTIVES, plan_rule_navigation
from synth.rules import RULE_KINDS
from synth.sets import BoundarySet, check_edge_set, edge_text, plan_set_text
from synth.tolerance import MIN_INCIDENCE

__all__ = ["add_parser", "run", "format_plan_table", "format_side_by_side", "funnel_plan",
           "set_text", "with_query", "FUNNEL_ALIASES", "PLAN_OBJECTIVES",
           "DEFAULT_OBJECTIVES"]

#: The paper's query (§7.1.2), answered when ``synth plan`` gets no arguments.
DEFAULT_START, DEFAULT_GOAL = "0", "16"
DEFAULT_OBJECTIVES = ("fewest", "widest")

#: ``synth plan`` names of the funnel planner's objectives: its ``widest`` is ``funnel`` (a
#: bare ``widest`` already names the graph search), every other one ``funnel-NAME``.
FUNNEL_ALIASES: dict[str, str] = {
    ("funnel" if name == "widest" else f"funnel-{name}"): name for name in FUNNEL_OBJECTIVES
}

#: Every ``--objective`` choice: the graph searches first, then the funnel's aliases.
PLAN_OBJECTIVES: tuple[str, ...] = (*OBJECTIVES, *FUNNEL_ALIASES)


def set_text(plan: Plan, which: str) -> str:
    """The plan's start or goal set in the query's notation (:func:`synth.report.plan_set_text`)."""
    return plan_set_text(plan, which)


def _edge_text(plan: Plan, edge: int) -> str:
    return edge_text(plan, edge)


def _ids(ids) -> str:
    return str(ids[0]) if len(ids) == 1 else "e"  # an edge set: its id is in the header


def with_query(plan: Plan, start: str, goal: str) -> Plan:
    """``plan`` recording the query's own words for its start and goal (``extra["query"]``),
    so its table, figure and file speak the user's notation."""
    return dataclasses.replace(plan, extra={**dict(plan.extra),
                                            "query": {"start": str(start), "goal": str(goal)}})


def format_plan_table(plan: Plan) -> str:
    """The plan as a stage table (stage, from, to, interval, width), like the paper's.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> from synth.navigate import plan_navigation
    >>> p = plan_navigation(bounce_graph(load_environment("two_rooms")), 5, 4,
    ...                     objective="constant")
    >>> print(format_plan_table(p).splitlines()[3])
        1     5    6  [0.0363, 0.1767]  0.1404
    """
    env = plan.environment
    rule = "" if plan.rule == "fixed" else f" ({plan.rule} rule)"
    head = (f"{plan.objective} plan{rule} on {env.name or 'environment'}: "
            f"{set_text(plan, 'start')} -> {set_text(plan, 'goal')}  [{plan.status}]")
    if not plan.found:
        return "\n".join([head, f"  {plan.reason or 'no plan'}",
                          f"  (max bounces {plan.max_bounces}, min width {plan.min_width:g})"])
    lines = [head, f"{plan.bounces} bounce(s){', constant' if plan.constant else ''}",
             "stage  from   to  interval (rad)    width"
             + ("  command (launch, then rule)" if plan.rule_commands else "")]
    cmds = plan.rule_commands or (None,) * plan.bounces
    for k, (s, c) in enumerate(zip(plan.stages, cmds, strict=True), 1):
        src = _ids(s.source) if len(s.source) == 1 else _edge_text(plan, plan.start.edge)
        dst = _ids(s.target) if len(s.target) == 1 else _edge_text(plan, plan.goal.edge)
        # Under another rule the interval is the headings the robot leaves with; the
        # command is what it is told (the launch, then the rule's parameter; - for specular).
        cmd = "" if not plan.rule_commands else (
            "  -" if c is None else f"  [{c[0]:.4f}, {c[1]:.4f}]")
        lines.append(f"{k:5d} {src:>5} {dst:>4}  [{s.actions[0]:.4f}, {s.actions[1]:.4f}]"
                     f"  {s.width:.4f}{cmd}")
    eps = plan.required_accuracy
    lines.append(f"narrowest {plan.narrowest_width:.4f} rad, accuracy eps = {eps:.4f} rad "
                 f"({math.degrees(eps):.2f} deg)")
    lines.append(f"objective {plan.objective} = {plan.value:.6g}, "
                 f"certified: {'yes' if plan.certified else 'NO'}")
    lines += [f"warning: {w}" for w in plan.warnings]
    return "\n".join(lines)


def format_side_by_side(plans, gap: str = "   |   ") -> str:
    """Several plan tables next to each other (the default ``synth plan`` output)."""
    blocks = [format_plan_table(p).splitlines() for p in plans]
    widths = [max(len(x) for x in b) for b in blocks]
    rows = max(len(b) for b in blocks)
    out = []
    for r in range(rows):
        cells = [(b[r] if r < len(b) else "").ljust(w) for b, w in zip(blocks, widths, strict=True)]
        out.append(gap.join(cells).rstrip())
    return "\n".join(out)


def funnel_plan(G, start, goal, objective: str = "funnel", *, max_bounces: int = 6,
                min_width: float = 0.0, min_incidence: float = MIN_INCIDENCE,
                progress=None) -> Plan:
    """The plan for ``synth plan --objective funnel|funnel-localize`` (a :class:`Plan`).

    Parameters
    ----------
    G : networkx.DiGraph
        The bounce visibility graph (:func:`synth.graph.bounce_graph`).
    start, goal
        Boundary sets, as :func:`synth.funnel.plan_funnel` takes them.
    objective : str
        One of :data:`FUNNEL_ALIASES`; the plan records this name as its objective.
    max_bounces : int
        Longest candidate path.
    min_width : float
        Narrowest stage interval allowed, radians.
    min_incidence : float
        Grazing margin, radians (default :data:`synth.tolerance.MIN_INCIDENCE`).
    progress : callable, optional
        Progress callback over the candidate paths (:func:`synth.funnel.plan_funnel`).

    Raises
    ------
    InvalidQueryError
        ``objective`` is not a funnel alias.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> funnel_plan(G, "0:20:80", "2:40:60", max_bounces=2).objective
    'funnel'
    """
    if objective not in FUNNEL_ALIASES:
        raise InvalidQueryError(f"objective {objective!r} is not one of "
                                f"{', '.join(FUNNEL_ALIASES)}")
    return plan_funnel(G, start, goal, max_bounces=max_bounces, min_width=min_width,
                       objective=FUNNEL_ALIASES[objective], min_incidence=min_incidence,
                       progress=progress)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``plan`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "plan", help="guaranteed navigation plan from a start set to a goal set",
        description="With no arguments: the paper's query on two_rooms (segment 0 to 16), "
                    "fewest and widest plans side by side.")
    p.add_argument("model", metavar="MODEL", nargs="?", default=None,
                   help=f"model file or built-in name (default {DEFAULT_MODEL})")
    sets = ("SEG (segment of P', see synth show), SEG:LO:HI (arc lengths in model units "
            "from the segment's start), eK (your edge K: input vertex K to K+1) or eK:LO:HI "
            "(arc lengths on your edge K from vertex K)")
    p.add_argument("--start", metavar="SET", help=f"start set: {sets}; default 0 on "
                   f"{DEFAULT_MODEL} with no model")
    p.add_argument("--goal", metavar="SET", help="goal set, as --start; default 16 on "
                   f"{DEFAULT_MODEL} with no model")
    p.add_argument("--objective", action="append", choices=PLAN_OBJECTIVES, metavar="NAME",
                   help=f"one of {', '.join(PLAN_OBJECTIVES)} (funnel: track "
                        "the position set, contraction-aware); repeat for several "
                        "(default: fewest and widest)")
    p.add_argument("--max-bounces", type=positive_int, default=10, metavar="K",
                   help="longest plan, in bounces (default 10; at most 8 for funnel)")
    p.add_argument("--min-width", type=nonneg_width, default=0.0, metavar="W",
                   help="only stages at least W radians wide (default 0)")
    p.add_argument("--min-incidence", type=incidence(0.5 * math.pi), default=MIN_INCIDENCE,
                   metavar="A", help="no stage leaves within A radians of its wall: intervals "
                   f"cut to [A, pi - A] (default {MIN_INCIDENCE:g} rad, every planner's "
                   "grazing margin; 0: the safe intervals as certified)")
    p.add_argument("--revisits", action="store_true",
                   help="total-width only: allow plans that visit a segment more than once "
                        "(default: no segment twice, no intermediate stop on the start or "
                        "goal set)")
    p.add_argument("--rule", choices=RULE_KINDS, default="fixed",
                   help="bounce rule the robot follows (DESIGN 1): fixed, monotonic, relative "
                        f"or specular (default fixed); other rules take the objectives "
                        f"{', '.join(RULE_OBJECTIVES)}")
    p.add_argument("--max-candidates", type=positive_int, default=DEFAULT_MAX_CANDIDATES,
                   metavar="N", help="relative rule, constant objective: candidate paths "
                   f"examined at most, a count (default {DEFAULT_MAX_CANDIDATES})")
    p.add_argument("--json", metavar="OUT", help="write the plan file (one per objective "
                   "when several: OUT.NAME.json; - for standard output; default: not written)")
    p.add_argument("--plot", metavar="OUT", help="write a figure of simulated robots "
                   "(.png, .svg or .pdf; for a ROS map .yaml: the first plan over the map "
                   "image, axes in metres; default: not drawn)")
    add_graph_options(p)
    add_robot_options(p, geojson=True)
    return p


def _json_paths(out: str, objectives) -> list[Path]:
    path = Path(out)
    if len(objectives) == 1:
        return [path]
    return [path.with_name(f"{path.stem}.{name}{path.suffix or '.json'}") for name in objectives]


def _plan_one(G, start: str, goal: str, name: str, args) -> Plan:
    rule = getattr(args, "rule", "fixed")
    if rule != "fixed":
        return plan_rule_navigation(G, BoundarySet.parse(start), BoundarySet.parse(goal),
                                    rule=rule, objective=name, max_bounces=args.max_bounces,
                                    min_width=args.min_width,
                                    min_incidence=args.min_incidence,
                                    max_candidates=args.max_candidates)
    if name in FUNNEL_ALIASES:
        cb, stop = progress_for(args)
        try:
            return funnel_plan(G, start, goal, name, max_bounces=min(args.max_bounces, 8),
                               min_width=args.min_width, min_incidence=args.min_incidence,
                               progress=cb)
        finally:
            stop()
    return plan_navigation(G, BoundarySet.parse(start), BoundarySet.parse(goal),
                           objective=name, max_bounces=args.max_bounces,
                           min_width=args.min_width, min_incidence=args.min_incidence,
                           revisits=args.revisits)


def run(args: argparse.Namespace) -> int:
    """Run ``synth plan``: 0 when every requested plan exists, 1 when one is infeasible."""
    if args.model is None and args.start is None and args.goal is None:
        start, goal = DEFAULT_START, DEFAULT_GOAL
    elif args.start is None or args.goal is None:
        raise InvalidQueryError("plan: give both --start SET and --goal SET")
    else:
        start, goal = args.start, args.goal
    objectives = list(dict.fromkeys(args.objective or DEFAULT_OBJECTIVES))
    bad = [o for o in objectives if o not in RULE_OBJECTIVES]
    if getattr(args, "rule", "fixed") != "fixed" and bad:
        raise InvalidQueryError(f"--objective {bad[0]}: the {args.rule} rule takes "
                                f"{', '.join(RULE_OBJECTIVES)}")
    if args.json == "-" and len(objectives) > 1:
        raise InvalidQueryError("--json -: one plan file at a time on standard output "
                                "(give one --objective)")
    sets = {"--start": BoundarySet.parse(start), "--goal": BoundarySet.parse(goal)}
    env = load_model(args.model or DEFAULT_MODEL)
    robot = robot_for(args.model, env, args)
    env = robot.env
    for flag, bs in sets.items():  # the user's edges and their intervals: before the graph
        try:
            check_edge_set(env, bs, flag.lstrip("-"))
        except InvalidQueryError as exc:
            raise InvalidQueryError(f"{flag} {bs}: {exc}") from None
    # The funnel planner reads the arcs' dicts; the graph searches read the arc table.
    G = graph_for(env, args, needs_fill=any(name in FUNNEL_ALIASES for name in objectives))
    plans = [with_query(_plan_one(G, start, goal, name, args), start, goal)
             for name in objectives]
    print(format_side_by_side(plans) if len(plans) > 1 else format_plan_table(plans[0]))
    for plan in plans:
        if text := format_contacts(plan.to_dict(), robot):
            print(text)
    if args.json:
        paths = [args.json] if args.json == "-" else _json_paths(args.json, objectives)
        for plan, path in zip(plans, paths, strict=True):
            write_json(path, robot_record(plan.to_dict(), robot), "navigation")
    if args.geojson:
        paths = [args.geojson] if args.geojson == "-" else _json_paths(args.geojson, objectives)
        for plan, path in zip(plans, paths, strict=True):
            d = plan.to_dict()
            contacts = wall_contacts(d, robot) if robot.radius > 0 and d["stages"] else None
            write_json(path, plan_geojson(d, contacts=contacts))
    imp = map_import_of(args.model) if args.plot else None
    if args.plot and imp is not None and imp.grid.origin[2] == 0.0:  # over the map image
        save_plot(args.plot, "plot_plans_on_map", imp, plans)
    elif args.plot:
        save_plot(args.plot, "plot_plans", plans, partition=G.graph["partition"], robots=100,
                  seed=0)
    return 0 if all(p.found for p in plans) else 1
