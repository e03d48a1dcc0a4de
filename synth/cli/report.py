"""``synth report DIR``: a sweep's report (HTML and Markdown, figures as PNG beside them).

``synth report DIR [--out OUT] [--reference FILE]`` runs
:func:`synth.sweep_report.write_report` on the folder ``synth sweep`` wrote. ``--reference``
names a JSON file of figures to show beside the sweep's (keys ``title``,
``irregularity``, ``spikiness``, ``mean_unreachable``, ``mean_scc``, ``mean_wcc``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from synth.errors import InvalidQueryError
from synth.sweep_report import write_report

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``report`` to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser("report", help="HTML and Markdown report of a sweep")
    p.add_argument("dir", metavar="DIR", help="folder written by synth sweep")
    p.add_argument("--out", metavar="OUT", help="where to write (default: DIR)")
    p.add_argument("--reference", metavar="FILE", help="JSON figures to show beside (default: "
                   "none)")
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``synth report``; returns 0."""
    folder = Path(args.dir)
    if not (folder / "sweep.json").is_file() or not (folder / "environments.csv").is_file():
        raise InvalidQueryError(f"{folder}: not a sweep folder (no sweep.json and "
                                "environments.csv; run synth sweep SPEC --out DIR first)")
    reference = None
    if args.reference:
        try:
            reference = json.loads(Path(args.reference).read_text())
        except (OSError, ValueError) as exc:
            raise InvalidQueryError(f"{args.reference}: cannot read reference figures "
                                    f"({exc})") from None
    for path in write_report(folder, args.out, reference=reference):
        print(f"wrote {path}")
    return 0
