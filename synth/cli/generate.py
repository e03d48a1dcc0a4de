"""``synth generate``: write a random or worst-case environment as a model file.

``synth generate (star | rooms | worst-case) [options] --out FILE [--plot OUT]`` writes
:func:`synth.generate.random_star`, :func:`synth.generate.rooms_and_corridors` or
:func:`synth.generate.worst_case`; the same seed writes the same file.
"""

from __future__ import annotations

import argparse

from synth import generate
from synth.cli.common import check_plot_path, nonneg_int, positive_int, save_plot, write_json

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``generate`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("generate", help="write a random or worst-case environment")
    p.add_argument("kind", choices=("star", "rooms", "worst-case"))
    p.add_argument("--n", type=positive_int, default=20, metavar="N", help="star: vertices")
    p.add_argument("--irregularity", type=float, default=0.5, metavar="I")
    p.add_argument("--spikiness", type=float, default=0.3, metavar="S")
    p.add_argument("--rooms", type=positive_int, default=3, metavar="R")
    p.add_argument("--vertices-per-room", type=positive_int, default=8, metavar="V")
    p.add_argument("--t", type=positive_int, default=4, metavar="T", help="worst-case: t")
    p.add_argument("--seed", type=nonneg_int, default=0, metavar="S")
    p.add_argument("--convention", choices=("synth", "paper"), default="synth",
                   help="star: synth (irregularity a fraction of 2pi/n, invalid draws "
                        "redrawn) or paper (the authors' generator: radians, random.seed, "
                        "an invalid draw is an error)")
    p.add_argument("--out", "--json", required=True, metavar="FILE", dest="out",
                   help="model file to write (.json)")
    p.add_argument("--plot", metavar="OUT", help="figure of the generated environment")
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``synth generate``; returns 0."""
    if args.kind == "star" and args.convention == "paper":
        env = generate.paper_star(args.n, irregularity=args.irregularity,
                                  spikiness=args.spikiness, seed=args.seed)
    elif args.kind == "star":
        env = generate.random_star(args.n, irregularity=args.irregularity,
                                   spikiness=args.spikiness, seed=args.seed)
    elif args.kind == "rooms":
        env = generate.rooms_and_corridors(args.rooms, seed=args.seed,
                                           vertices_per_room=args.vertices_per_room)
    else:
        env = generate.worst_case(args.t)
    check_plot_path(args.plot)
    print(f"{env.name}: {env.n_edges} vertices, {int(env.reflex().sum())} reflex, "
          f"{len(env.holes)} holes")
    write_json(args.out, env.to_dict())
    if args.plot:
        save_plot(args.plot, "plot_environment", env)
    return 0
