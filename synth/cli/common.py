"""Argument types and output helpers shared by the ``synth`` subcommands.

Every helper turns bad input into a one-line message (argparse's ``ArgumentTypeError`` or
:class:`~synth.errors.InvalidQueryError`), which :func:`synth.cli.main` prints as
``synth: error: ...`` with exit status 2.

Figures are drawn by :mod:`synth.plot`; a command names the drawing function and its
arguments to :func:`save_plot`, which is the one place the CLI imports matplotlib.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from synth.errors import InvalidQueryError

__all__ = ["angle", "positive_int", "nonneg_int", "nonneg_width", "positive_float",
           "write_json", "check_plot_path", "save_plot"]


def _number(text: str, cast):
    try:
        return cast(text)
    except ValueError:
        what = "an integer" if cast is int else "a number"
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None


def angle(text: str) -> float:
    """argparse type: a float strictly inside (0, π).

    Examples
    --------
    >>> angle("0.5")
    0.5
    """
    value = _number(text, float)
    if not (math.isfinite(value) and 0.0 < value < math.pi):
        raise argparse.ArgumentTypeError(f"angle {text} is not in (0, pi) radians")
    return value


def nonneg_width(text: str) -> float:
    """argparse type: an interval width in [0, π)."""
    value = _number(text, float)
    if not (math.isfinite(value) and 0.0 <= value < math.pi):
        raise argparse.ArgumentTypeError(f"{text} is not a width in [0, pi) radians")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    value = _number(text, float)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text} must be a positive number")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be a positive integer")
    return value


def nonneg_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} must be a non-negative integer")
    return value


def write_json(path: str, data: dict) -> None:
    """Write ``data`` as indented JSON and say so; an unwritable path is a one-line error."""
    try:
        Path(path).write_text(json.dumps(data, indent=1) + "\n")
    except OSError as exc:
        raise InvalidQueryError(f"{path}: cannot write ({exc.strerror or exc})") from None
    print(f"wrote {path}")


def check_plot_path(path: str | None) -> None:
    """Refuse an unknown figure suffix before any work is done."""
    if path is not None and Path(path).suffix.lower() not in {".png", ".svg"}:
        raise InvalidQueryError(
            f"{path}: cannot write a figure with suffix {Path(path).suffix or '(none)'!r} "
            "(use .png or .svg)"
        )


def save_plot(path: str, draw: str, /, *args, **kwargs) -> None:
    """Draw a figure with ``synth.plot.<draw>(*args, **kwargs)``, save it to ``path``, say so.

    Parameters
    ----------
    path : str
        Where to write: the suffix (.png or .svg) chooses the format.
    draw : str
        Name of a :mod:`synth.plot` function that returns an Axes (its figure is saved).
    *args, **kwargs
        Passed to that function.

    Examples
    --------
    >>> import os, tempfile
    >>> from synth.environment import load_environment
    >>> out = os.path.join(tempfile.mkdtemp(), "square.svg")
    >>> save_plot(out, "plot_environment", load_environment("square"))  # doctest: +ELLIPSIS
    wrote ....svg
    """
    # matplotlib takes longer to import than numpy, shapely and networkx together: only a
    # command that writes a figure pays for it, so this is the one deferred import.
    from synth import plot

    ax = getattr(plot, draw)(*args, **kwargs)
    plot.save_figure(ax.figure, path)
    print(f"wrote {path}")
