"""``synth sweep``: graph figures and best accuracies over many environments, on Dask.

``synth sweep SPEC --out DIR [--queries Q] [--objectives LIST] [--workers N | --scheduler
ADDRESS] [--resume]`` runs :func:`synth.sweep.run_sweep` and writes
``DIR/environments.{parquet,csv}``, ``DIR/queries.{parquet,csv}`` and ``DIR/sweep.json``.
Progress (done / total, rate, ETA) goes to stderr, only when stderr is a terminal and
``--quiet`` is not given.
"""

from __future__ import annotations

import argparse
import sys

from synth.cli.common import nonneg_int, positive_int
from synth.cli.graph_options import add_quiet
from synth.sweep import OBJECTIVES, SweepError, SweepOptions, run_sweep

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``sweep`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "sweep", help="graph figures and best accuracies over many environments",
        # The grids are long tokens that argparse's wrapping would cut mid-word.
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="SPEC: a folder, glob or file of environments, or a grid such as\n"
                    "  star:convention=paper:n=20:irregularity=0.1..0.4/5:"
                    "spikiness=0.1..0.5/5:seeds=0..99\n"
                    "or\n  rooms:rooms=2,3:vertices=8:seeds=0..9")
    p.add_argument("spec", metavar="SPEC")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--queries", default="none", metavar="Q",
                   help="none, all-pairs, pairs=K[:seed=S] (original edges) or a JSON file "
                        "of [start, goal] sets (default none: graph figures only)")
    p.add_argument("--objectives", default="fewest,widest,constant", metavar="LIST",
                   help=f"comma-separated among {', '.join(OBJECTIVES)} (default "
                        "fewest,widest,constant)")
    p.add_argument("--max-bounces", type=positive_int, default=10, metavar="K",
                   help="longest plan in bounces (default 10)")
    p.add_argument("--funnel-bounces", type=positive_int, default=3, metavar="K",
                   help="longest funnel plan in bounces (default 3)")
    p.add_argument("--funnel-candidates", type=positive_int, default=10, metavar="C",
                   help="candidate paths per funnel query (default 10)")
    p.add_argument("--workers", type=nonneg_int, default=None, metavar="N",
                   help="Dask LocalCluster workers (default: one per core; 0: in-process)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (default: "
                   "a LocalCluster, or in-process with --workers 0)")
    p.add_argument("--resume", action="store_true",
                   help="keep finished environments from an earlier run into DIR")
    add_quiet(p)
    return p


class _Progress:
    def __init__(self, stream):
        self.stream = stream

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else float("nan")
        self.stream.write(f"\rsweep: {done}/{total}  {rate:.2f} env/s  ETA {eta:.0f} s ")
        if done == total:
            self.stream.write("\n")
        self.stream.flush()


def run(args: argparse.Namespace) -> int:
    """Run ``synth sweep``; returns 0."""
    queries = args.queries
    if queries not in ("none", "all-pairs") and not queries.startswith(("pairs=", "file:")):
        queries = f"file:{queries}"
    objectives = tuple(o.strip() for o in args.objectives.split(",") if o.strip())
    options = SweepOptions(queries=queries, objectives=objectives,
                           max_bounces=args.max_bounces, funnel_bounces=args.funnel_bounces,
                           funnel_candidates=args.funnel_candidates)
    if args.scheduler is not None and args.workers:
        raise SweepError("give --workers or --scheduler, not both")
    progress = _Progress(sys.stderr) if sys.stderr.isatty() and not args.quiet else None
    res = run_sweep(args.spec, args.out, options=options, workers=args.workers,
                    scheduler=args.scheduler, resume=args.resume, progress=progress)
    counts = res.provenance["counts"]
    print(f"{counts['environments']} environments ({res.computed} computed, {res.cached} "
          f"already done, {res.failed} failed), {counts['queries']} query rows; "
          f"status: {', '.join(f'{k} {v}' for k, v in counts['by_status'].items())}")
    for r in res.environments:
        if r["status"] in ("error", "failed"):
            print(f"  {r['label']}: {r['status']}: {r['reason']}")
    print(f"wrote {args.out}: {', '.join(res.provenance['files'])}, sweep.json")
    return 0
