"""The ``synth plan`` command and ``synth simulate PLAN.json``, as functions for synth.cli.

``synth plan [MODEL] [--start SET] [--goal SET] [--objective NAME ...] [--max-bounces K]
[--min-width W] [--json OUT] [--plot OUT]`` prints a stage table like the paper's (§7.1.2).
A SET is ``12`` (segment 12 of P'), ``12:100:120`` (arc lengths 100 to 120 on segment 12) or
``e3`` (original edge 3). With no arguments it answers the paper's query on ``two_rooms``,
segment 0 to segment 16, and prints the ``fewest`` and ``widest`` plans side by side.

Registration in :mod:`synth.cli` (its ``COMMANDS`` list): ``(add_plan_parser, run_plan)``;
``synth simulate PLAN.json`` is :func:`run_simulate_plan` (see its docstring).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from synth.cli_args import nonneg_int as _nonneg_int
from synth.cli_args import nonneg_width as _nonneg_float
from synth.cli_args import positive_int as _positive_int
from synth.cli_args import save_plot, write_json
from synth.environment import DEFAULT_MODEL, load_environment
from synth.errors import InvalidQueryError
from synth.navigate import OBJECTIVES, BoundarySet, plan_navigation
from synth.plan import Plan, load_plan

__all__ = ["add_plan_parser", "run_plan", "run_simulate_plan", "add_simulate_plan_parser",
           "format_plan_table", "format_side_by_side", "is_plan_file"]

#: The paper's query (§7.1.2), answered when ``synth plan`` gets no arguments.
DEFAULT_START, DEFAULT_GOAL = "0", "16"
DEFAULT_OBJECTIVES = ("fewest", "widest")


def _set_text(s) -> str:
    segs = s.segments
    if len(segs) > 1:
        return f"e{s.edge}"
    if s.whole:
        return str(segs[0])
    return f"{segs[0]}:{s.interval[0]:g}:{s.interval[1]:g}"


def _ids(ids) -> str:
    return str(ids[0]) if len(ids) == 1 else "e"  # an edge set: its id is in the header


def format_plan_table(plan: Plan) -> str:
    """The plan as a stage table (stage, from, to, interval, width), like the paper's.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.environment import load_environment
    >>> from synth.navigate import plan_navigation
    >>> p = plan_navigation(bounce_graph(load_environment("two_rooms")), 5, 4,
    ...                     objective="constant")
    >>> print(format_plan_table(p).splitlines()[3])
        1     5    6  [0.0363, 0.1767]  0.1404
    """
    env = plan.environment
    head = (f"{plan.objective} plan on {env.name or 'environment'}: "
            f"{_set_text(plan.start)} -> {_set_text(plan.goal)}  [{plan.status}]")
    if not plan.found:
        return "\n".join([head, f"  {plan.reason or 'no plan'}",
                          f"  (max bounces {plan.max_bounces}, min width {plan.min_width:g})"])
    lines = [head, f"{plan.bounces} bounce(s){', constant' if plan.constant else ''}",
             "stage  from   to  interval (rad)    width"]
    for k, s in enumerate(plan.stages, 1):
        src = _ids(s.source) if len(s.source) == 1 else f"e{plan.start.edge}"
        dst = _ids(s.target) if len(s.target) == 1 else f"e{plan.goal.edge}"
        lines.append(f"{k:5d} {src:>5} {dst:>4}  [{s.actions[0]:.4f}, {s.actions[1]:.4f}]"
                     f"  {s.width:.4f}")
    eps = plan.required_accuracy
    lines.append(f"narrowest {plan.narrowest_width:.4f} rad, accuracy eps = {eps:.4f} rad "
                 f"({math.degrees(eps):.2f} deg)")
    lines.append(f"objective {plan.objective} = {plan.value:.6g}, "
                 f"certified: {'yes' if plan.certified else 'NO'}")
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


def add_plan_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``plan`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "plan", help="guaranteed navigation plan from a start set to a goal set",
        description="With no arguments: the paper's query on two_rooms (segment 0 to 16), "
                    "fewest and widest plans side by side.")
    p.add_argument("model", metavar="MODEL", nargs="?", default=None,
                   help=f"model file or built-in name (default {DEFAULT_MODEL})")
    p.add_argument("--start", metavar="SET", help="SEG, SEG:LO:HI or eEDGE")
    p.add_argument("--goal", metavar="SET", help="SEG, SEG:LO:HI or eEDGE")
    p.add_argument("--objective", action="append", choices=OBJECTIVES + FUNNEL_OBJECTIVES,
                   metavar="NAME",
                   help=f"one of {', '.join(OBJECTIVES + FUNNEL_OBJECTIVES)} (funnel: track "
                        "the position set, contraction-aware); repeat for several "
                        "(default: fewest and widest)")
    p.add_argument("--max-bounces", type=_positive_int, default=10, metavar="K")
    p.add_argument("--min-width", type=_nonneg_float, default=0.0, metavar="W",
                   help="only stages at least W radians wide")
    p.add_argument("--json", metavar="OUT", help="write the plan file (one per objective "
                   "when several: OUT.NAME.json)")
    p.add_argument("--plot", metavar="OUT", help="write a figure of simulated robots")
    return p


def _json_paths(out: str, objectives) -> list[Path]:
    path = Path(out)
    if len(objectives) == 1:
        return [path]
    return [path.with_name(f"{path.stem}.{name}{path.suffix or '.json'}") for name in objectives]


#: Objectives answered by the tracked-set (funnel) planner rather than the graph search.
FUNNEL_OBJECTIVES = ("funnel", "funnel-localize")


def _plan_one(G, start: str, goal: str, name: str, args) -> Plan:
    if name in FUNNEL_OBJECTIVES:
        from synth.cli_funnel import funnel_plan

        return funnel_plan(G, start, goal, name, max_bounces=min(args.max_bounces, 8),
                           min_width=args.min_width)
    return plan_navigation(G, BoundarySet.parse(start), BoundarySet.parse(goal),
                           objective=name, max_bounces=args.max_bounces,
                           min_width=args.min_width)


def run_plan(args) -> int:
    """Run ``synth plan``: 0 when every requested plan exists, 1 when one is infeasible."""
    from synth.graph import bounce_graph

    if args.model is None and args.start is None and args.goal is None:
        start, goal = DEFAULT_START, DEFAULT_GOAL
    elif args.start is None or args.goal is None:
        raise InvalidQueryError("plan: give both --start SET and --goal SET")
    else:
        start, goal = args.start, args.goal
    env = load_environment(args.model or DEFAULT_MODEL)
    G = bounce_graph(env)
    objectives = list(dict.fromkeys(args.objective or DEFAULT_OBJECTIVES))
    plans = [_plan_one(G, start, goal, name, args) for name in objectives]
    print(format_side_by_side(plans) if len(plans) > 1 else format_plan_table(plans[0]))
    if args.json:
        for plan, path in zip(plans, _json_paths(args.json, objectives), strict=True):
            write_json(path, plan.to_dict())
    if args.plot:
        save_plot(args.plot, lambda: _plot_plans(plans, G.graph["partition"], robots=100,
                                                 seed=0))
    return 0 if all(p.found for p in plans) else 1


def _plot_plans(plans, part, *, robots: int, seed: int):
    """One panel per plan, side by side; returns the first panel's Axes."""
    from matplotlib.figure import Figure

    from synth.certify import simulate_plan
    from synth.plot import plot_environment, plot_rollouts

    fig = Figure(figsize=(7 * len(plans), 7))
    axes = fig.subplots(1, len(plans), squeeze=False)[0]
    for ax, plan in zip(axes, plans, strict=True):
        if plan.found:
            sim = simulate_plan(plan, robots=robots, seed=seed)
            plot_rollouts(plan.environment, sim.rollout, ax=ax, partition=part)
            ax.set_title(f"{plan.objective}: {' -> '.join(map(str, plan.path))}, "
                         f"eps = {plan.required_accuracy:.4f} rad")
        else:
            plot_environment(plan.environment, partition=part, ax=ax)
            ax.set_title(f"{plan.objective}: infeasible")
    return axes[0]


def add_simulate_plan_parser(subparsers, name: str = "simulate-plan") -> argparse.ArgumentParser:
    """Add a stand-alone ``simulate-plan PLAN.json`` subcommand (an alternative to dispatching
    from ``synth simulate``)."""
    p = subparsers.add_parser(name, help="simulate robots executing a plan file")
    p.add_argument("plan", metavar="PLAN.json")
    p.add_argument("--robots", type=_positive_int, default=10000, metavar="M")
    p.add_argument("--seed", type=_nonneg_int, default=0, metavar="S")
    p.add_argument("--plot", metavar="OUT", help="write a figure of the rollouts (Figs. 12-13)")
    return p


def is_plan_file(path) -> bool:
    """True when ``path`` is a JSON file holding a plan (``"kind"`` and ``"stages"`` keys):
    how ``synth simulate`` can tell ``PLAN.json`` from a model."""
    p = Path(str(path))
    if p.suffix.lower() != ".json" or not p.is_file():
        return False
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(data, dict) and "stages" in data and "kind" in data


def run_simulate_plan(args) -> int:
    """Run ``synth simulate PLAN.json --robots M [--seed S] [--plot OUT]``.

    Reads ``args.plan`` (or ``args.model``, when dispatched from ``synth simulate``),
    ``args.robots`` (default 10000), ``args.seed`` and ``args.plot``. Prints how many robots
    reached the goal; returns 0 when all did, 1 otherwise.
    """
    from synth.certify import certify_plan, simulate_plan

    path = getattr(args, "plan", None) or getattr(args, "model", None)
    if path is None:
        raise InvalidQueryError("simulate: name a PLAN.json file")
    plan = load_plan(path)
    if not plan.found:
        raise InvalidQueryError(f"{path}: the plan has no stage (status {plan.status}: "
                                f"{plan.reason})")
    robots = getattr(args, "robots", None) or 10000
    seed = getattr(args, "seed", None) or 0
    failures = certify_plan(plan)
    sim = simulate_plan(plan, robots=robots, seed=seed)
    reached = int(sim.reached.sum())
    print(format_plan_table(plan))
    print(f"certificate: {'ok' if not failures else '; '.join(failures)}")
    print(f"robots {sim.robots}, seed {seed}: reached goal {reached} "
          f"({reached / sim.robots:.2%}), followed the plan {int(sim.on_plan.sum())}, "
          f"failures {sim.failures}")
    out = getattr(args, "json", None)
    if out:
        write_json(out, {"plan": str(path), "robots": int(sim.robots), "seed": int(seed),
                         "reached_goal": reached, "followed_plan": int(sim.on_plan.sum()),
                         "failures": int(sim.failures), "certificate": failures})
    plot = getattr(args, "plot", None)
    if plot:
        from synth.plot import plot_rollouts

        def draw():
            ax = plot_rollouts(plan.environment, sim.rollout)
            ax.set_title(f"{plan.objective}: {reached}/{sim.robots} robots reach the goal")
            return ax

        save_plot(plot, draw)
    return 0 if sim.failures == 0 else 1
