"""``synth localize``: a bounce strategy that shrinks the position uncertainty below ε.

``synth localize MODEL [--start SET] --epsilon E [--constant] [--max-bounces K] [--json OUT]
[--plot OUT]`` prints a sequenced strategy (one action interval per bounce) after which every
robot lies in a single piece at most E long, with the worst-case bounces; ``--constant`` asks
for one interval for every bounce instead (the robot then ends in one of the pieces of a limit
cycle). SET is ``all`` (default: the whole boundary), ``eK`` (original edge K), ``S`` (segment
S of P') or ``S:LO:HI`` (arc lengths on segment S).
"""

from __future__ import annotations

import argparse

from synth.cli.common import load_model, nonneg_int, positive_float, save_plot, write_json
from synth.cli.graph_options import add_quiet, progress_for
from synth.environment import Environment
from synth.localization import localize
from synth.partitioning import partition
from synth.sets import resolve_set

__all__ = ["add_parser", "run", "parse_start_pieces"]


def parse_start_pieces(text: str | None, env: Environment) -> tuple | None:
    """``all``/None, ``eK``, ``S`` or ``S:LO:HI`` as start pieces ``(Piece,)``.

    None (the whole boundary) for ``all`` or no text.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> parse_start_pieces("e0", load_environment("square"))
    (Piece(edge=0, lo=0.0, hi=100.0),)
    >>> parse_start_pieces("all", load_environment("square")) is None
    True
    """
    if text is None or text.strip().lower() == "all":
        return None
    return (resolve_set(partition(env), text, "start").piece,)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``localize`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("localize", help="a bounce strategy that localises the robot")
    p.add_argument("model", metavar="MODEL", help="model file or built-in model name")
    p.add_argument("--start", metavar="SET", default=None,
                   help="all (default: the whole boundary), eK (your edge K), eK:LO:HI (arc "
                        "lengths in model units on your edge K from vertex K), SEG or "
                        "SEG:LO:HI (arc lengths in model units on segment SEG)")
    p.add_argument("--epsilon", type=positive_float, required=True, metavar="E",
                   help="final uncertainty, model length units (required)")
    p.add_argument("--constant", action="store_true",
                   help="one action interval for every bounce (ends in one piece per edge "
                        "of a limit cycle); default off: a sequenced strategy ending in a "
                        "single piece")
    p.add_argument("--max-bounces", type=nonneg_int, default=200, metavar="K",
                   help="bounces, a count (default 200): the schedule's length at most, or "
                        "with --constant the bounces tried per candidate interval")
    p.add_argument("--json", metavar="OUT", help="write the localisation record as JSON "
                   "(- for standard output; default: not written)")
    p.add_argument("--plot", metavar="OUT", help="write a figure of the final pieces "
                   "(.png, .svg or .pdf; default: not drawn)")
    add_quiet(p)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``synth localize``; prints a summary, returns 0 (found) or 1 (none found)."""
    env = load_model(args.model)
    cb, stop = progress_for(args)
    try:
        loc = localize(env, parse_start_pieces(args.start, env), epsilon=args.epsilon,
                       max_bounces=int(args.max_bounces), constant=bool(args.constant),
                       progress=cb)
    finally:
        stop()
    print(f"localize on {env.name or args.model}: start {args.start or 'all'}, "
          f"epsilon {args.epsilon:g}  [{loc.status}]")
    if loc.found and loc.constant:
        lo, hi = loc.actions
        print(f"constant actions [{lo:.4f}, {hi:.4f}] rad (accuracy {0.5 * (hi - lo):.4f})")
    elif loc.found and loc.schedule:
        print(f"sequenced actions: {len(loc.schedule)} intervals ("
              + ", ".join(f"{k} {n}" for n, k in loc.phases) + f"), accuracy "
              f"{min(0.5 * (b - a) for a, b in loc.schedule):.4f} rad; the schedule is in "
              "--json")
    if loc.found:
        print(f"worst case {loc.bounces} bounce(s); then inside "
              + ("one of " if len(loc.final) > 1 else "") + f"{len(loc.final)} piece(s):")
        for e, a, b in loc.final:  # the user's edge, arc lengths from the user's start vertex
            ua, ub = env.user_interval(e, a, b)
            print(f"  {env.edge_name(e):>5}  [{ua:.4f}, {ub:.4f}]  length {b - a:.4g}")
    print(f"  {loc.reason}")
    if args.json:
        write_json(args.json, loc.to_dict(), "localization")
    if args.plot:
        save_plot(args.plot, "plot_localization", env, loc)
    return 0 if loc.found else 1
