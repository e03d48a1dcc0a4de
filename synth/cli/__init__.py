"""The ``synth`` command line: one module per subcommand.

Each command is a module ``synth.cli.NAME`` with ``add_parser(subparsers) -> parser`` and
``run(args) -> int``, listed in :data:`COMMANDS`; :func:`build_parser` builds the parser from
that list and :func:`main` runs it. To add a command, write the module and append its name.
Shared argument types and output helpers are in :mod:`synth.cli.common`.

A command module imports what it needs at its top level, and :func:`main` imports only the
module of the command that runs, so ``synth plan`` never loads cvxpy (patrol) and no command
loads matplotlib unless it writes a figure.

Exit statuses (docs/cli.md): 0 an answer, 1 no strategy (or a plan that fails its check),
2 bad input (one line ``synth: error: <what and where>`` on stderr), 3 an internal error (one
line and a request to report it), 130 interrupted (Ctrl-C). A closed output pipe (``| head``)
ends the command quietly. Arguments and output paths are checked before any computation;
``--json -`` writes the JSON to standard output and the command's text to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
from collections.abc import Iterable
from types import ModuleType

from synth import __version__
from synth.errors import SynthError

__all__ = ["main", "build_parser", "COMMANDS", "command_module"]

#: The subcommands, in ``synth --help`` order: each is the module ``synth.cli.NAME``.
COMMANDS: tuple[str, ...] = ("plan", "show", "analyze", "simulate", "patrol", "localize",
                             "generate", "import", "models", "sweep", "report")
#: Commands whose module is not named like the command (``import`` is a Python keyword).
_MODULES = {"import": "import_map"}

EXIT_OK, EXIT_NO_STRATEGY, EXIT_ERROR, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: Where to report an internal error.
REPORT_URL = "the synth issue tracker"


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
    """Run the ``synth`` command; returns the exit status (0 answer, 1 no strategy, 2 bad
    input, 3 internal error, 130 interrupted).

    Examples
    --------
    >>> main(["show", "square"])  # doctest: +ELLIPSIS
    name: square
    ...
    0
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    from synth.cli import common

    try:
        args = build_parser(_commands_needed(argv)).parse_args(argv)
        common.check_outputs(args)
        to_stdout = "-" in (getattr(args, "json", None), getattr(args, "out", None))
        if not to_stdout:
            return int(args._run(args) or 0)
        # --json -: the file owns standard output, the command's own text goes to stderr.
        common._stdout = sys.stdout
        try:
            with contextlib.redirect_stdout(sys.stderr):
                return int(args._run(args) or 0)
        finally:
            common._stdout = None
    except _UsageError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
    except SynthError as exc:
        print(f"synth: error: {exc}", file=sys.stderr)
    except SystemExit as exc:  # --help, --version: argparse's own exits
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_ERROR
    except KeyboardInterrupt:
        print("synth: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader (e.g. `| head`) closed the pipe: stop quietly. Point stdout at devnull so
        # the interpreter's final flush does not raise again.
        with contextlib.suppress(OSError, ValueError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except Exception as exc:  # noqa: BLE001 - the last resort: one line, never a traceback
        first = (str(exc).splitlines() or [""])[0]
        print(f"synth: internal error: {type(exc).__name__}: {first} (this is a bug in "
              f"synth {__version__}: please report it to {REPORT_URL} with the command line)",
              file=sys.stderr)
        return EXIT_INTERNAL
    return EXIT_ERROR
