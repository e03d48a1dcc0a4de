"""The graph options shared by commands that build a bounce graph: cache, size limit, progress.

Kept in its own file so a command needs two one-line hunks: ``add_graph_options(parser)`` and
``graph_for(env, args)``.
"""

from __future__ import annotations

import argparse
import sys

from synth.cache import cached_bounce_graph
from synth.graph import DEFAULT_MAX_ARCS

__all__ = ["add_graph_options", "add_quiet", "graph_for", "progress_for"]


def add_graph_options(p: argparse.ArgumentParser, *, cache: bool = True) -> None:
    """``--no-cache`` (when ``cache``), ``--max-arcs N``, ``--quiet``."""
    if cache:
        p.add_argument("--no-cache", action="store_true",
                       help="build the graph even if a stored one exists, and do not store it "
                            "(cache: $SYNTH_CACHE or ~/.cache/synth)")
    p.add_argument("--max-arcs", type=int, default=DEFAULT_MAX_ARCS, metavar="N",
                   help=f"refuse environments whose graph would exceed N arcs "
                        f"(default {DEFAULT_MAX_ARCS:,}, about 8 GiB; refused early when a "
                        f"sampled lower bound on the arcs is over N)")
    add_quiet(p)


def add_quiet(p: argparse.ArgumentParser) -> None:
    """``--quiet``: no progress bars (they are drawn only when stderr is a terminal)."""
    p.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (default: progress bars when stderr is a "
                        "terminal)")


def progress_for(args: argparse.Namespace):
    """``(callback, stop)`` for ``args.quiet``: see :func:`_progress`."""
    return _progress(getattr(args, "quiet", False))


def _progress(quiet: bool):
    """A progress callback ``cb(stage, done, total, rate)`` drawing on stderr when it is a
    terminal (rich if installed), and the function that stops drawing; ``(None, no-op)``
    when quiet or not a terminal."""
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    try:
        from rich.console import Console
        from rich.progress import Progress
    except ImportError:
        def plain(stage, done, total, rate):
            end = "\n" if done == total else ""
            print(f"\r{stage}: {done}/{total} ({100 * done / total:.0f} %, {rate:.0f}/s)",
                  end=end, file=sys.stderr, flush=True)
        return plain, lambda: None
    # rich draws on standard output unless told: progress belongs on stderr.
    bar = Progress(console=Console(stderr=True), transient=True)
    bar.start()
    tasks: dict = {}

    def draw(stage, done, total, rate):
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=total)
        bar.update(tasks[stage], completed=done, description=f"{stage} ({rate:.0f}/s)")
    return draw, bar.stop


def graph_for(env, args: argparse.Namespace, *, needs_fill: bool = False):
    """The bounce graph of ``env`` with the options of :func:`add_graph_options`;
    ``needs_fill``: the command reads the arcs through networkx (see
    :func:`synth.graph.check_fill`)."""
    cb, done = _progress(getattr(args, "quiet", False))
    try:
        return cached_bounce_graph(env, cache=not getattr(args, "no_cache", False),
                                   max_arcs=getattr(args, "max_arcs", DEFAULT_MAX_ARCS),
                                   progress=cb, needs_fill=needs_fill)
    finally:
        done()
