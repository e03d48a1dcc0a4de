"""The ``synth`` command line: one module per subcommand.

Each command is a module ``synth.cli.NAME`` with ``add_parser(subparsers) -> parser`` and
``run(args) -> int``, listed in :data:`COMMANDS`; :func:`build_parser` builds the parser from
that list and :func:`main` runs it. To add a command, write the module and append its name.
Shared argument types and output helpers are in :mod:`synth.cli.common`.

A command module imports what it needs at its top level, and :func:`main` imports only the
module of the command that runs, so ``synth plan`` never loads cvxpy (patrol) and no command
loads matplotlib unless it writes a figure.

Every failure (bad input file, unknown model, out-of-range segment, bad argument) prints one
line ``synth: error: <what and where>`` to stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Iterable
from types import ModuleType

from synth import __version__
from synth.errors import SynthError

__all__ = ["main", "build_parser", "COMMANDS", "command_module"]

#: The subcommands, in ``synth --help`` order: each is the module ``synth.cli.NAME``.
COMMANDS: tuple[str, ...] = ("plan", "show", "analyze", "simulate", "patrol", "localize",
                             "generate", "import", "sweep", "report")
#: Commands whose module is not named like the command (``import`` is a Python keyword).
_MODULES = {"import": "import_map"}

EXIT_ERROR = 2


class _UsageError(Exception):
    """An argparse error, turned into one line by :func:`main`."""


class _Parser(argparse.ArgumentParser):
    # argparse prints the usage and exits; we want one line and a return code instead.
    def error(self, message: str):  # type: ignore[override]
        where = self.prog.partition(" ")[2]  # "synth simulate" -> "simulate"
        raise _UsageError(f"{where}: {message}" if where else message)


def command_module(name: str) -> ModuleType:
    """The module implementing command ``name`` (imported on first use).

    Examples
    --------
    >>> command_module("show").__name__
    'synth.cli.show'
    """
    if name not in COMMANDS:
        raise KeyError(f"no synth command {name!r}")
    return importlib.import_module(f"{__name__}.{_MODULES.get(name, name)}")


def build_parser(commands: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The ``synth`` argument parser.

    Parameters
    ----------
    commands : iterable of str, optional
        The commands whose modules are imported and whose parsers are built (default: all
        of :data:`COMMANDS`). Every other command gets an empty placeholder parser, so the
        choices (and the ``invalid choice`` message) stay those of the full parser.

    Examples
    --------
    >>> sub = next(a for a in build_parser(["show"])._actions if a.dest == "command")
    >>> list(sub.choices) == list(COMMANDS)
    True
    """
    full = set(COMMANDS if commands is None else commands)
    parser = _Parser(prog="synth", description="Bouncing-robot strategy synthesis.")
    parser.add_argument("--version", action="version", version=f"synth {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        if name in full:
            module = command_module(name)
            module.add_parser(sub).set_defaults(_run=module.run)
        else:
            sub.add_parser(name)
    return parser


def _commands_needed(argv: list[str]) -> list[str] | None:
    """The commands :func:`main` must build parsers for, or None for all of them.

    argparse hands everything after the command name to that command's parser alone, so
    only that one is needed. An option before the command (``--help``, ``--version``, or an
    abbreviation of either) may print the whole help, which needs every parser.
    """
    for token in argv:
        if token.startswith("-"):
            return None
        return [token] if token in COMMANDS else []
    return []


def main(argv: list[str] | None = None) -> int:
    """Run the ``synth`` command; returns the exit status (0 ok, 2 error).

    Examples
    --------
    >>> main(["show", "square"])  # doctest: +ELLIPSIS
    name: square
    ...
    0
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser(_commands_needed(argv)).parse_args(argv)
        return int(args._run(args) or 0)
    except _UsageError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
    except SynthError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
    except SystemExit as exc:  # --help, --version: argparse's own exits
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_ERROR
    return EXIT_ERROR
