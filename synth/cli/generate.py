"""``synth generate``: write a random or worst-case environment as a model file.

``synth generate (star | rooms | worst-case) [options] --out FILE [--plot OUT]`` writes
:func:`synth.generate.random_star`, :func:`synth.generate.rooms_and_corridors` or
:func:`synth.generate.worst_case`; the same seed writes the same file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from synth import generate
from synth.cli.common import nonneg_int, positive_int, save_plot, write_json, write_text
from synth.errors import InvalidQueryError
from synth.model_files import environment_to_text

#: Model formats ``--out`` writes, by suffix (``-``: JSON on standard output).
FORMATS = {".json": "json", ".geojson": "geojson", ".wkt": "wkt"}

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``generate`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("generate", help="write a random or worst-case environment")
    p.add_argument("kind", choices=("star", "rooms", "worst-case"))
    p.add_argument("--n", type=positive_int, default=20, metavar="N",
                   help="star: vertices (default 20)")
    p.add_argument("--irregularity", type=float, default=0.5, metavar="I",
                   help="star: angular irregularity in [0, 1] (default 0.5)")
    p.add_argument("--spikiness", type=float, default=0.3, metavar="S",
                   help="star: radial spread in [0, 1] (default 0.3)")
    p.add_argument("--rooms", type=positive_int, default=3, metavar="R",
                   help="rooms: number of rooms (default 3)")
    p.add_argument("--vertices-per-room", type=positive_int, default=8, metavar="V",
                   help="rooms: vertices per room (default 8)")
    p.add_argument("--t", type=positive_int, default=4, metavar="T",
                   help="worst-case: the construction's t (default 4)")
    p.add_argument("--seed", type=nonneg_int, default=0, metavar="S",
                   help="random seed (default 0)")
    p.add_argument("--convention", choices=("synth", "paper"), default="synth",
                   help="star: synth (irregularity a fraction of 2pi/n, invalid draws "
                        "redrawn; default) or paper (the authors' generator: radians, "
                        "random.seed, an invalid draw is an error)")
    p.add_argument("--out", "--json", required=True, metavar="FILE", dest="out",
                   help="model file to write: .json, .geojson or .wkt by suffix; - for JSON "
                        "on standard output")
    p.add_argument("--plot", metavar="OUT", help="figure of the generated environment "
                   "(.png, .svg or .pdf; default: not drawn)")
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``synth generate``; returns 0."""
    fmt = "json" if args.out == "-" else FORMATS.get(Path(args.out).suffix.lower())
    if fmt is None:
        raise InvalidQueryError(f"--out {args.out}: cannot write a model file with suffix "
                                f"{Path(args.out).suffix or '(none)'!r} (use "
                                f"{', '.join(FORMATS)}, or - for standard output)")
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
    print(f"{env.name}: {env.n_edges} vertices, {int(env.reflex().sum())} reflex, "
          f"{len(env.holes)} holes")
    if fmt == "json":
        write_json(args.out, env.to_dict(), "environment")
    else:
        write_text(args.out, environment_to_text(env, fmt))
    if args.plot:
        save_plot(args.plot, "plot_environment", env)
    return 0
