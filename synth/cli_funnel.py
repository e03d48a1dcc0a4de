"""CLI pieces for contraction-aware queries, as functions for :mod:`synth.cli`.

``synth localize MODEL [--start SET] --epsilon E [--json OUT] [--plot OUT]`` prints a
constant localising action interval, the worst-case bounces and the final pieces. SET is
``all`` (default: the whole boundary), ``eK`` (original edge K), ``S`` (segment S of P') or
``S:LO:HI`` (arc lengths on segment S).

Registration in :mod:`synth.cli` (its ``COMMANDS`` list): ``(add_localize_parser,
run_localize)``. ``synth plan --objective funnel`` (or ``funnel-localize``) calls
:func:`funnel_plan`.
"""

from __future__ import annotations

import argparse

from synth.cli_args import check_plot_path, nonneg_int, save_plot, write_json
from synth.cli_args import positive_float as _positive
from synth.environment import load_environment
from synth.errors import InvalidQueryError

__all__ = ["add_localize_parser", "run_localize", "funnel_plan", "FUNNEL_PLAN_OBJECTIVES",
           "parse_start_pieces"]

#: ``synth plan`` objective names served by :func:`funnel_plan`.
FUNNEL_PLAN_OBJECTIVES = ("funnel", "funnel-localize")


def funnel_plan(G, start, goal, objective: str = "funnel", *, max_bounces: int = 6,
                min_width: float = 0.0):
    """The plan for ``synth plan --objective funnel|funnel-localize`` (a :class:`Plan`).

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.environment import load_environment
    >>> G = bounce_graph(load_environment("square"))
    >>> funnel_plan(G, "0:20:80", "2:40:60", max_bounces=2).objective
    'funnel'
    """
    from synth.funnel import plan_funnel

    if objective not in FUNNEL_PLAN_OBJECTIVES:
        raise InvalidQueryError(f"objective {objective!r} is not one of "
                                f"{', '.join(FUNNEL_PLAN_OBJECTIVES)}")
    return plan_funnel(G, start, goal, max_bounces=max_bounces, min_width=min_width,
                       objective="widest" if objective == "funnel" else "localize")


def parse_start_pieces(text: str | None, env):
    """``all``/None, ``eK``, ``S`` or ``S:LO:HI`` as start pieces (edge, lo, hi), or None."""
    if text is None or text.strip().lower() == "all":
        return None
    from synth.navigate import resolve_set
    from synth.partition import partition

    return (resolve_set(partition(env), text, "start").piece,)


def add_localize_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``synth localize`` on an argparse subparsers object."""
    p = subparsers.add_parser("localize", help="a constant action interval that localises")
    p.add_argument("model", metavar="MODEL", help="model file or built-in model name")
    p.add_argument("--start", metavar="SET", default=None,
                   help="all (default), eEDGE, SEG or SEG:LO:HI")
    p.add_argument("--epsilon", type=_positive, required=True, metavar="E",
                   help="final uncertainty, model length units")
    p.add_argument("--max-bounces", type=nonneg_int, default=200, metavar="K")
    p.add_argument("--json", metavar="OUT", help="write the localisation record as JSON")
    p.add_argument("--plot", metavar="OUT", help="write a figure of the final pieces")
    return p


def run_localize(args) -> int:
    """Run ``synth localize``; prints a summary, returns 0 (found) or 1 (none found)."""
    from synth.localize import localize

    check_plot_path(args.plot)
    env = load_environment(args.model)
    loc = localize(env, parse_start_pieces(args.start, env), epsilon=args.epsilon,
                   max_bounces=int(args.max_bounces))
    print(f"localize on {env.name or args.model}: start {args.start or 'all'}, "
          f"epsilon {args.epsilon:g}  [{loc.status}]")
    if loc.found:
        lo, hi = loc.actions
        print(f"constant actions [{lo:.4f}, {hi:.4f}] rad (accuracy {0.5 * (hi - lo):.4f})")
        print(f"worst case {loc.bounces} bounce(s); then inside one of {len(loc.final)} "
              "piece(s):")
        for e, a, b in loc.final:
            print(f"  edge {e:3d}  [{a:.4f}, {b:.4f}]  length {b - a:.4g}")
    else:
        print(f"  {loc.reason}")
    if args.json:
        write_json(args.json, loc.to_dict())
    if args.plot:
        save_plot(args.plot, lambda: _draw_pieces(env, loc))
    return 0 if loc.found else 1


def _draw_pieces(env, loc):
    """The environment with the final pieces in red; returns the Axes."""
    from synth.plot import plot_environment

    ax = plot_environment(env)
    for e, a, b in loc.final:
        t = (env.edge_end[e] - env.edge_start[e]) / env.edge_length[e]
        p, q = env.edge_start[e] + t * a, env.edge_start[e] + t * b
        ax.plot([p[0], q[0]], [p[1], q[1]], color="crimson", lw=4)
    return ax
