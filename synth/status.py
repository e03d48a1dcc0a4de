"""One status vocabulary for every synth result, and the translations from the solvers'.

Every result record (navigation plan, patrol, funnel plan, localisation) carries the same four
facts: ``status`` (a :class:`Status`), ``reason`` (a sentence, empty when there is nothing to
say), ``timings`` (stage name -> seconds) and ``found`` (whether the record holds a strategy).
"No answer" is ``None``, never ``nan`` or -1.

:class:`Status` is a ``str`` enum, so a status compares equal to its value and JSON files keep
the plain strings they always had.

Examples
--------
>>> Status.OPTIMAL == "optimal", Status("limit") is Status.LIMIT
(True, True)
>>> Status.FEASIBLE in SOLVED, Status.INFEASIBLE in SOLVED
(True, False)
>>> from_ipopt("Infeasible_Problem_Detected"), from_cvxpy("optimal_inaccurate")
('infeasible', 'inaccurate')
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from types import MappingProxyType

__all__ = ["Status", "SOLVED", "from_cvxpy", "from_ipopt", "timings", "Outcome",
           "accuracy_warnings"]


class Status(enum.StrEnum):
    """How a query or a solve ended."""

    #: Proven best for the stated model (an exact search, or a solver's optimality certificate).
    OPTIMAL = "optimal"
    #: The solver stopped near the optimum without its full certificate.
    INACCURATE = "inaccurate"
    #: A valid strategy that is not proven best, e.g. the best point of a finite grid searched.
    FEASIBLE = "feasible"
    #: No strategy exists for the stated model (or the candidates tried); ``reason`` says which.
    INFEASIBLE = "infeasible"
    #: A budget (iterations, solves, candidates) ran out; the best answer so far, if any.
    LIMIT = "limit"
    #: The solver failed or its answer did not pass the geometric re-check.
    SOLVER_ERROR = "solver_error"

    def __repr__(self) -> str:  # shown as the plain string it equals (and JSON writes)
        return repr(self.value)


#: Statuses that may carry a strategy (a record also needs a non-empty one to be ``found``).
SOLVED = frozenset({Status.OPTIMAL, Status.INACCURATE, Status.FEASIBLE, Status.LIMIT})

_CVXPY = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.INACCURATE,
    "infeasible": Status.INFEASIBLE,
    "infeasible_inaccurate": Status.INFEASIBLE,
    "unbounded": Status.SOLVER_ERROR,
    "unbounded_inaccurate": Status.SOLVER_ERROR,
    "user_limit": Status.LIMIT,
}

_IPOPT = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.INACCURATE,
    "Feasible_Point_Found": Status.INACCURATE,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Maximum_Iterations_Exceeded": Status.LIMIT,
    "Maximum_CpuTime_Exceeded": Status.LIMIT,
    "Maximum_WallTime_Exceeded": Status.LIMIT,
}


def from_cvxpy(status: str | None) -> Status:
    """Translate a cvxpy ``problem.status`` (unknown or None -> solver error)."""
    return _CVXPY.get(str(status), Status.SOLVER_ERROR)


def from_ipopt(return_status: str | None) -> Status:
    """Translate IPOPT's ``return_status`` as CasADi reports it (unknown -> solver error)."""
    return _IPOPT.get(str(return_status), Status.SOLVER_ERROR)


def timings(**seconds: float) -> Mapping[str, float]:
    """A read-only stage name -> seconds mapping, the one shape of every result's timings.

    >>> dict(timings(graph=0.5, search=0.25))
    {'graph': 0.5, 'search': 0.25}
    """
    return MappingProxyType({k: float(v) for k, v in seconds.items()})


class Outcome:
    """Mixin for result records: ``found`` from ``status`` and the record's own payload.

    A record defines ``status``, ``reason`` and ``timings`` fields and ``_has_strategy()``.
    """

    status: Status
    reason: str
    timings: Mapping[str, float]

    def _has_strategy(self) -> bool:  # pragma: no cover - every record overrides it
        raise NotImplementedError

    @property
    def found(self) -> bool:
        """Whether the record holds a strategy (a solved status and a non-empty payload)."""
        return Status(self.status) in SOLVED and self._has_strategy()


def accuracy_warnings(accuracy: float | None, floor: float,
                      intervals=()) -> tuple[str, ...]:
    """What makes a found strategy degenerate: ε below ``floor``, or an action interval that
    starts or ends on a wall (heading 0 or π within ``floor``: driving along the wall).

    >>> accuracy_warnings(0.05, 1e-4, [(0.0, 0.3)])
    ('stage 1 leaves within 0 rad of its wall (heading [0, 0.3] rad): it grazes the wall',)
    >>> accuracy_warnings(1e-6, 1e-4)[0].startswith("needs turning accuracy")
    True
    """
    out = []
    if accuracy is not None and accuracy < floor:
        out.append(f"needs turning accuracy {accuracy:.3g} rad, below the floor {floor:g} rad: "
                   "no real robot executes it (degenerate)")
    for k, (lo, hi) in enumerate(intervals, 1):
        gap = min(lo, math.pi - hi)
        if gap < floor:
            out.append(f"stage {k} leaves within {gap:.2g} rad of its wall (heading "
                       f"[{lo:.3g}, {hi:.3g}] rad): it grazes the wall")
    return tuple(out)
