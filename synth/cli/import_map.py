"""``synth import MAP.yaml --out ENV.json|.geojson|.wkt``: a ROS map as a model file.

Options: ``--unknown free`` (unknown pixels are free; default wall), ``--at X,Y`` (map
metres: import the free component there), ``--min-area A`` (m²), ``--simplify D`` (m),
``--radius R`` (m, erode for a disc robot), ``--plot OUT`` (the polygon over the map).

Registration (the CLI's command list): ``(add_parser, run)``. The ``.json`` file is the one
``synth generate --out`` writes (:meth:`Environment.to_dict` through
:func:`synth.cli.common.write_json`), with the import's provenance under ``"import"``; every
file written loads back with :func:`synth.load_environment`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from synth.cli.common import nonneg_float, point, save_plot, write_json
from synth.errors import InvalidQueryError
from synth.map_import import import_map
from synth.model_files import environment_to_text

__all__ = ["add_parser", "run"]

SUFFIXES = (".json", ".geojson", ".wkt")


def add_parser(sub) -> argparse.ArgumentParser:
    """Add ``import`` to an ``add_subparsers()`` object; returns its parser."""
    p = sub.add_parser("import", help="turn a ROS occupancy-grid map (YAML + image) into a "
                                      "model file")
    p.add_argument("map", metavar="MAP.yaml", help="ROS map_server YAML file")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="model file to write (.json, .geojson or .wkt)")
    p.add_argument("--unknown", choices=("wall", "free"), default="wall",
                   help="how unknown pixels count (default: wall)")
    p.add_argument("--at", type=point, metavar="X,Y",
                   help="a free point (map metres) in the region to import (default: the "
                        "largest region enclosed by walls)")
    p.add_argument("--min-area", type=nonneg_float, metavar="A",
                   help="drop holes and specks smaller than A m² (default 4.5 pixels; with "
                        "--radius dropped wall specks still keep the disc's centre R away)")
    p.add_argument("--simplify", type=nonneg_float, metavar="D",
                   help="largest wall deviation in metres (default one pixel; 0: exact "
                        "pixel boundary)")
    p.add_argument("--radius", type=nonneg_float, default=0.0, metavar="R",
                   help="robot radius in metres: erode the free space by R (default 0: a "
                        "point robot)")
    p.add_argument("--plot", metavar="OUT", help="figure of the polygon over the map (.png, "
                   ".svg or .pdf; default: not drawn)")
    return p


def run(args) -> int:
    """Import the map, print what came out, write ``--out`` (and ``--plot``)."""
    out = Path(args.out)
    if out.suffix.lower() not in SUFFIXES:
        raise InvalidQueryError(f"{args.out}: cannot write a model file with suffix "
                                f"{out.suffix or '(none)'!r} (use {', '.join(SUFFIXES)})")
    imp = import_map(args.map, unknown=args.unknown, at=args.at, min_area=args.min_area,
                     simplify=args.simplify, radius=args.radius)
    env = imp.env
    print(f"{env.name}: {env.n_edges} vertices, {len(env.holes)} holes, "
          f"{imp.grid.shape[1]}x{imp.grid.shape[0]} px at {imp.resolution:g} m/px")
    print(f"simplify {imp.simplify:g} m, Hausdorff to the pixel boundary {imp.hausdorff:.4g} m"
          f"; {imp.holes_dropped} holes below {imp.min_area:.3g} m² dropped"
          + (f"; {imp.pinches_closed} corner pinches closed" if imp.pinches_closed else ""))
    if imp.radius > 0:
        print(f"eroded by radius {imp.radius:g} m (arcs within {imp.arc_bound:.3g} m, "
              f"{imp.quad_segs} segments per quarter circle"
              + (f"; around the {imp.holes_dropped} dropped specks too" if imp.holes_dropped
                 else "") + ")")
    if not imp.bounded:
        print("note: the region reaches the image frame, which serves as its wall there")
    if out.suffix.lower() == ".json":
        data = env.to_dict()
        data["import"] = imp.to_dict()
        write_json(args.out, data, "environment")
    else:
        try:
            # GeoJSON and WKT carry the rings (and GeoJSON the provenance); the import record
            # goes into the JSON form only.
            out.write_text(environment_to_text(env, out.suffix.lower().lstrip(".")))
        except OSError as exc:
            raise InvalidQueryError(f"{args.out}: cannot write ({exc.strerror or exc})") from None
        print(f"wrote {args.out}")
    if args.plot:
        save_plot(args.plot, "plot_map_import", imp)
    return 0
