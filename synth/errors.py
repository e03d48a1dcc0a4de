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
