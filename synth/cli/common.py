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
import os
import sys
from pathlib import Path

from synth import __version__
from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.model_files import environment_from_text, load_environment

__all__ = ["angle", "positive_int", "nonneg_int", "nonneg_width", "nonneg_float", "positive_float",
           "unit_interval", "id_list", "load_model", "write_json", "write_text",
           "check_plot_path", "check_out_path", "check_outputs", "save_plot", "stamp",
           "ANGLE_CONVENTION", "FIGURE_SUFFIXES"]

#: The one-line angle convention every JSON file synth writes carries (DESIGN §1).
ANGLE_CONVENTION = ("radians; an action theta in (0, pi) is measured counter-clockwise from "
                    "the direction of the boundary segment the robot leaves (free space on "
                    "its left)")
#: Figure formats, chosen by the suffix of ``--plot OUT``.
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")

#: Where ``--json -`` writes: the real standard output (the command's own text goes to
#: stderr meanwhile, see :func:`synth.cli.main`).
_stdout = None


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


def incidence(upper: float, *, zero: bool = True):
    """argparse type factory: a minimum incidence angle in [0, upper) radians ((0, upper)
    when ``zero`` is False), checked before any computation.

    >>> incidence(0.5, zero=False)("0.1")
    0.1
    """
    def parse(text: str) -> float:
        value = _number(text, float)
        ok = math.isfinite(value) and (value >= 0 if zero else value > 0) and value < upper
        if not ok:
            lo = "[0" if zero else "(0"
            raise argparse.ArgumentTypeError(f"{text} is not an angle in {lo}, {upper:.4g}) "
                                             "radians")
        return value

    return parse


def nonneg_float(text: str) -> float:
    """argparse type: a finite float >= 0 (a length, a radius, a clearance).

    >>> nonneg_float("0.2")
    0.2
    """
    value = _number(text, float)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"{text} must be a number >= 0")
    return value


def point(text: str) -> tuple[float, float]:
    """argparse type: ``X,Y``, a point in model units (map metres for a map).

    >>> point("1.5,-2")
    (1.5, -2.0)
    """
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not X,Y (two numbers)") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite point")
    return x, y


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


def unit_interval(text: str) -> float:
    """argparse type: a number strictly inside (0, 1) (a contraction per lap).

    Examples
    --------
    >>> unit_interval("0.5")
    0.5
    """
    value = _number(text, float)
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise argparse.ArgumentTypeError(f"{text} is not in (0, 1)")
    return value


def id_list(text: str) -> tuple[int, ...]:
    """argparse type: comma-separated non-negative integers, no empty item.

    Examples
    --------
    >>> id_list("3, 4,5")
    (3, 4, 5)
    >>> id_list("3,4,,5")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: '3,4,,5': item 3 is empty ...
    """
    items = text.split(",")
    if not text.strip():
        raise argparse.ArgumentTypeError("empty list (write comma-separated integers, "
                                         "e.g. 3,4,5)")
    ids = []
    for k, item in enumerate(items, 1):
        t = item.strip()
        if not t:
            raise argparse.ArgumentTypeError(
                f"{text!r}: item {k} is empty (write comma-separated integers, e.g. 3,4,5)")
        try:
            v = int(t)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: {t!r} is not an integer") from None
        if v < 0:
            raise argparse.ArgumentTypeError(f"{text!r}: {v} is negative")
        ids.append(v)
    return tuple(ids)


def load_model(source: str) -> Environment:
    """The model a command names: a file, a built-in name, or ``-`` (JSON/GeoJSON/WKT on
    standard input)."""
    if source == "-":
        return environment_from_text(sys.stdin.read(), where="<stdin>", name="stdin")
    return load_environment(source)


def stamp(data: dict, kind: str | None = None) -> dict:
    """``data`` with the self-description every file synth writes carries.

    Adds ``kind`` (when given and missing), ``synth_version``, ``units`` (the length unit of
    the environment in ``data``, or of ``data`` itself when it is a model) and ``angles`` (the
    angle convention, :data:`ANGLE_CONVENTION`), in front of the other keys.

    Examples
    --------
    >>> sorted(stamp({"outer": []}, "environment"))
    ['angles', 'kind', 'outer', 'synth_version', 'units']
    """
    env = data.get("environment") if isinstance(data.get("environment"), dict) else data
    head = {"kind": data.get("kind", kind), "synth_version": __version__,
            "units": data.get("units") or env.get("units") or "model units",
            "angles": ANGLE_CONVENTION}
    if head["kind"] is None:
        del head["kind"]
    return {**head, **{k: v for k, v in data.items() if k not in head}}


def write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` (``-``: standard output) and say so on the command's
    output; an unwritable path is a one-line error."""
    if str(path) == "-":
        out = _stdout or sys.stdout
        out.write(text)
        out.flush()
        return
    try:
        Path(path).write_text(text)
    except OSError as exc:
        raise InvalidQueryError(f"{path}: cannot write ({exc.strerror or exc})") from None
    print(f"wrote {path}")


def write_json(path: str, data: dict, kind: str | None = None) -> None:
    """Write ``stamp(data, kind)`` as indented JSON (``-``: standard output) and say so."""
    write_text(path, json.dumps(stamp(data, kind), indent=1) + "\n")


def check_out_path(path: str | None, what: str = "--json") -> None:
    """Refuse, before any work is done, an output path that cannot be written.

    ``-`` (standard output) is always fine; otherwise the folder must exist and be writable
    and the path must not be a folder or a read-only file.

    Examples
    --------
    >>> check_out_path("/no/such/folder/x.json")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    synth.errors.InvalidQueryError: --json /no/such/folder/x.json: cannot write: folder ...
    """
    if path is None or str(path) == "-":
        return
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise InvalidQueryError(f"{what} {path}: cannot write: it is a folder")
    if not folder.is_dir():
        raise InvalidQueryError(f"{what} {path}: cannot write: folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise InvalidQueryError(f"{what} {path}: cannot write (permission denied)")


def check_plot_path(path: str | None) -> None:
    """Refuse an unknown figure suffix or an unwritable path before any work is done."""
    if path is None:
        return
    if Path(path).suffix.lower() not in FIGURE_SUFFIXES:
        raise InvalidQueryError(
            f"{path}: cannot write a figure with suffix {Path(path).suffix or '(none)'!r} "
            "(use .png, .svg or .pdf)"
        )
    check_out_path(path, "--plot")


def check_outputs(args: argparse.Namespace) -> None:
    """Check every output path a command was given (``--json``, ``--plot``, ``--out``)
    before it computes anything; :func:`synth.cli.main` calls it for every command."""
    check_out_path(getattr(args, "json", None), "--json")
    check_plot_path(getattr(args, "plot", None))
    check_out_path(getattr(args, "out", None), "--out")
    check_out_path(getattr(args, "geojson", None), "--geojson")


def save_plot(path: str, draw: str, /, *args, **kwargs) -> None:
    """Draw a figure with ``synth.plot.<draw>(*args, **kwargs)``, save it to ``path``, say so.

    Parameters
    ----------
    path : str
        Where to write: the suffix (.png, .svg or .pdf) chooses the format.
    draw : str
        Name of a :mod:`synth.plot` function that returns an Axes (its figure is saved).
    *args, **kwargs
        Passed to that function.

    Examples
    --------
    >>> import os, tempfile
    >>> from synth.model_files import load_environment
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
