"""``synth show``: describe an environment (a model file or a built-in name).

``synth show MODEL [--json OUT] [--plot OUT]`` prints the name, size, holes, reflex vertices
and perimeter; ``--json`` writes the environment as synth oriented it, ``--plot`` a figure of
the partition P'.
"""

from __future__ import annotations

import argparse

from synth.cli.common import check_plot_path, save_plot, write_json
from synth.environment import load_environment
from synth.partitioning import partition

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``show`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("show",
                              help="describe an environment (a model file or built-in name)")
    p.add_argument("model", metavar="MODEL", help="model file or built-in model name")
    p.add_argument("--plot", metavar="OUT", help="write a figure of P' (.png or .svg)")
    p.add_argument("--json", metavar="OUT", help="write the oriented environment as JSON")
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``synth show``; returns 0."""
    check_plot_path(args.plot)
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
        write_json(args.json, env.to_dict())
    if args.plot:
        save_plot(args.plot, "plot_environment", env, partition=partition(env))
    return 0
