"""The exceptions synth raises for misuse and bad input.

Every class also subclasses the matching builtin, so ``except ValueError`` keeps working
for callers that do not know synth. An infeasible query is never an exception: it is a
result with status ``infeasible``.
"""

from __future__ import annotations


class SynthError(Exception):
    """Base class of every error synth raises on purpose."""


class InvalidEnvironmentError(SynthError, ValueError):
    """The polygon is not a valid environment (self-crossing ring, hole outside, ...)."""


class ModelFileError(SynthError, ValueError):
    """A model or plan file cannot be read: missing, unreadable, malformed, unknown name."""


class InvalidQueryError(SynthError, ValueError):
    """A query names something that does not exist or is out of range."""


def did_you_mean(word: str, known) -> str:
    """`` (did you mean 'x'?)`` for the known name closest to a misspelt one, or "".

    >>> did_you_mean("hole", ["outer", "holes"]), did_you_mean("zzz", ["outer"])
    (" (did you mean 'holes'?)", '')
    """
    import difflib

    near = difflib.get_close_matches(str(word), list(known), n=1)
    return f" (did you mean {near[0]!r}?)" if near else ""
