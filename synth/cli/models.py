"""``synth models``: list the built-in models (names any command takes for MODEL).

Prints one line per model: its name, vertices, holes, units and description.
"""

from __future__ import annotations

import argparse

from synth.model_files import load_environment, model_names, models_dir

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``models`` to an argparse subparsers object; returns its parser."""
    return subparsers.add_parser("models", help="list the built-in models")


def run(args: argparse.Namespace) -> int:
    """Run ``synth models``; returns 0."""
    print(f"built-in models (in {models_dir()}):")
    for name in model_names():
        env = load_environment(name)
        print(f"  {name:<14} {env.n_edges:>4} vertices, {len(env.holes)} holes, {env.units}"
              f"{'  ' + env.description if env.description else ''}")
    return 0
