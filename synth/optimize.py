"""Convex models of a cycle's bounce actions (cvxpy + Clarabel), DESIGN §4.

A cycle of ``n`` stages is described, for the optimiser, only by per-stage numbers: the
direction ``psi`` of the target segment relative to the source segment, and the safe action
interval ``[lo, hi]`` of the stage (whole-segment safety, so the stages decouple except
through the lap's contraction). Everything is posed in cotangent coordinates ``c = cot θ``:

* safety is a box ``cot hi <= c <= cot lo``;
* the hit-map slope is ``m = 1 / (cos ψ − c sin ψ)`` (:mod:`synth.transition`), so
  ``log|m| = −log(σ (cos ψ − c sin ψ))`` is convex in ``c`` (``σ`` is the constant sign of
  the affine function on the safe side) and the worst case over an action interval sits at
  an endpoint;
* a θ-width of at least ``w`` between ``c_lo = cot lo`` and ``c_hi = cot hi`` is the convex
  constraint ``c_hi <= cot w − csc²w / (c_lo + cot w)``.

For a fixed width ``w`` the least worst-case log-contraction per lap, ``h(w)``, is therefore a
convex program, and ``h`` is nondecreasing in ``w`` (shrinking an interval never raises its
worst case). The widest cycle within a contraction budget ``rho`` is the largest ``w`` with
``h(w) <= log rho``, found by a bracketing root search on ``w`` (bisection safeguarded
regula falsi). Each model is compiled once per cycle length with cvxpy parameters (DPP) and
re-solved for every candidate. Solver outcomes are translated into
:class:`synth.status.Status`; no solver exception escapes.

Examples
--------
Two facing walls of a 2 x 1 rectangle cannot contract (``|m| = 1``); the square's corner
bounces can (``|m| = tan θ`` for a right transition at a right angle):

>>> import numpy as np
>>> st = Stages(psi=[np.pi / 2] * 4, lo=[0.0] * 4, hi=[np.pi / 4] * 4)
>>> sol = max_width(st, rho=0.5)
>>> sol.status, round(sol.width, 4)        # tan(θ)^4 <= 0.5 <=> θ <= 0.6991; θ >= 0.01
('optimal', 0.6892)
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from synth.errors import InvalidQueryError
from synth.geometry import readonly
from synth.status import SOLVED, Status, from_cvxpy
from synth.tolerance import MIN_INCIDENCE
from synth.transition import contraction

__all__ = [
    "Stages",
    "CycleSolution",
    "WidthModel",
    "NominalModel",
    "ModelBank",
    "log_contraction",
    "worst_log_contraction",
    "max_width",
    "min_contraction",
    "tradeoff_curve",
]

log = logging.getLogger(__name__)

#: Default distance (radians) kept from the grazing headings 0 and π: the planners' one
#: grazing margin, :data:`synth.tolerance.MIN_INCIDENCE`.
DEFAULT_MARGIN = MIN_INCIDENCE

_SOLVER = cp.CLARABEL


def log_contraction(theta, psi):
    """``log |m|`` of a stage at heading ``theta`` (Def. 11 via
    :func:`synth.transition.contraction`; broadcasts).

    Examples
    --------
    >>> round(float(np.exp(log_contraction(np.pi / 6, np.pi / 2))), 6)   # square: tan θ
    0.57735
    """
    return np.log(contraction(np.asarray(psi, dtype=float), np.asarray(theta, dtype=float)))


def worst_log_contraction(lo, hi, psi) -> float:
    """Worst-case log-contraction of a lap whose stage ``k`` acts anywhere in ``[lo_k, hi_k]``.

    ``log|m|`` is convex in ``cot θ`` so its maximum over an interval sits at an endpoint.

    Examples
    --------
    >>> round(math.exp(worst_log_contraction([0.1] * 4, [0.3] * 4, [np.pi / 2] * 4)), 6)
    0.009156
    """
    a = log_contraction(np.asarray(lo, dtype=float), psi)
    b = log_contraction(np.asarray(hi, dtype=float), psi)
    return float(np.maximum(a, b).sum())


@dataclass(frozen=True, eq=False)
class Stages:
    """Per-stage data of one cycle, all the optimiser sees.

    Parameters
    ----------
    psi : (n,) float
        Direction of each stage's target segment relative to its source segment, radians.
    lo, hi : (n,) float
        The stage's safe action interval (whole source segment), radians in [0, π].

    Examples
    --------
    >>> Stages(psi=[1.0, 2.0], lo=[0.1, 0.2], hi=[0.5, 0.9]).n
    2
    """

    psi: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self) -> None:
        psi, lo, hi = (np.atleast_1d(np.asarray(v, dtype=float)) for v in
                       (self.psi, self.lo, self.hi))
        if not (psi.shape == lo.shape == hi.shape) or psi.ndim != 1 or len(psi) == 0:
            raise InvalidQueryError("stages: psi, lo and hi must be equal-length 1-D arrays")
        if not (np.isfinite(psi).all() and np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise InvalidQueryError("stages: psi, lo and hi must be finite")
        bad = np.nonzero((lo < 0) | (hi > math.pi) | (lo > hi))[0]
        if len(bad):
            k = int(bad[0])
            raise InvalidQueryError(
                f"stage {k}: safe interval [{lo[k]:.6g}, {hi[k]:.6g}] is not inside [0, π]"
            )
        for name, v in (("psi", psi), ("lo", lo), ("hi", hi)):
            object.__setattr__(self, name, readonly(v))

    @property
    def n(self) -> int:
        return len(self.psi)


@dataclass(frozen=True, eq=False)
class CycleSolution:
    """The optimiser's answer for one cycle.

    Attributes
    ----------
    status : Status
    objective : str
        "width", "contraction" or "nominal".
    intervals : (n, 2) float
        Action interval of each stage (radians, rounded inward into the safe box); a
        singleton ``[θ, θ]`` is a fixed angle. Empty ``(0, 2)`` when there is no answer.
    nominal : (n,) float
        Nominal heading of each stage (the interval's midpoint).
    width : float
        Narrowest interval width (nan when there is no answer).
    worst_contraction : float
        Largest per-lap contraction over all actions inside the intervals.
    contraction : float
        Per-lap contraction at the nominal headings.
    solves : int
        Convex problems solved.
    solve_time : float
        Seconds spent in cvxpy's ``solve`` (compile + solver).
    reason : str
        Why the answer is what it is, when not optimal.
    """

    status: Status
    objective: str
    intervals: np.ndarray
    nominal: np.ndarray
    width: float
    worst_contraction: float
    contraction: float
    solves: int = 0
    solve_time: float = 0.0
    reason: str = ""

    @property
    def found(self) -> bool:
        return self.status in SOLVED and len(self.intervals) > 0


def _empty(objective: str, status: Status, reason: str, solves=0, solve_time=0.0):
    return CycleSolution(status, objective, readonly(np.zeros((0, 2))), readonly(np.zeros(0)),
                         math.nan, math.nan, math.nan, solves, solve_time, reason)


def _solve(problem: cp.Problem) -> tuple[Status, float]:
    """Solve with Clarabel; return (status, seconds). Never raises on solver trouble."""
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            # cvxpy warns on inaccurate solutions; the status says so already.
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=_SOLVER)
        status = from_cvxpy(problem.status)
    except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
        # Clarabel reports numerical breakdown as SolverError; bad parameter values (nan) as
        # ValueError. Both are outcomes of this candidate, not bugs of the caller.
        log.debug("solver failed: %s", exc)
        status = Status.SOLVER_ERROR
    return status, time.perf_counter() - t0


def _sign(stages: Stages, lo, hi) -> np.ndarray:
    """σ_k: the sign of ``cos ψ − c sin ψ`` (of ``sin(θ − ψ)``) on the stage's safe side."""
    mid = 0.5 * (np.asarray(lo) + np.asarray(hi))
    s = np.sign(np.sin(mid - stages.psi))
    return np.where(s == 0, 1.0, s)


def _slope_coefficients(psi, sig):
    """``(σ cos ψ, σ sin ψ)``, with parallel targets (ψ = 0 or ±π) made exactly parallel:
    their slope is ±1 for every heading, and a rounding-level ``sin ψ`` only makes the
    solver chase a flat direction."""
    p = sig * np.cos(psi)
    q = sig * np.sin(psi)
    q = np.where(np.abs(q) < 1e-12, 0.0, q)
    return p, q


def _box(stages: Stages, constant: bool, margin: float):
    lo = np.maximum(stages.lo, margin)
    hi = np.minimum(stages.hi, math.pi - margin)
    if constant:
        lo = np.full(stages.n, lo.max())
        hi = np.full(stages.n, hi.min())
    return lo, hi


class WidthModel:
    """Least worst-case log-contraction per lap at a given action width: ``h(w)``.

    Compiled once for cycles of ``n_stages`` stages (``constant``: one interval serves every
    stage); :meth:`solve` only sets parameter values and re-solves. A stage whose safe box is
    less than :data:`PIN_BAND` wider than ``w`` is *pinned*: interior-point solvers lose
    accuracy as its feasible set shrinks to a point, so it is taken out of the solve (its own
    width parameter relaxed) and placed exactly at the better end of its box afterwards. For a
    fixed ``w`` the stages decouple (the objective is a sum), so this keeps the others optimal.

    Examples
    --------
    >>> m = WidthModel(4)
    >>> st = Stages(psi=[np.pi / 2] * 4, lo=[0.0] * 4, hi=[np.pi / 4] * 4)
    >>> status, lo, hi, _ = m.solve(st, 0.2, margin=0.1)
    >>> status, np.round(hi - lo, 6).tolist()
    ('optimal', [0.2, 0.2, 0.2, 0.2])
    """

    def __init__(self, n_stages: int, *, constant: bool = False) -> None:
        n = int(n_stages)
        k = 1 if constant else n
        self.n, self.constant = n, bool(constant)
        self.c_lo = cp.Variable(k, name="c_lo")
        self.c_hi = cp.Variable(k, name="c_hi")
        u = cp.Variable(k, name="u")  # c_lo + cot w, kept separate so the model is DPP
        t = cp.Variable(n, name="t")
        self.cot_w = cp.Parameter(k, name="cot_w")
        self.csc2_w = cp.Parameter(k, nonneg=True, name="csc2_w")
        self.ub = cp.Parameter(k, name="cot_safe_lo")
        self.lb = cp.Parameter(k, name="cot_safe_hi")
        self.p = cp.Parameter(n, name="sigma_cos_psi")
        self.q = cp.Parameter(n, name="sigma_sin_psi")
        c_lo = self.c_lo if not constant else cp.hstack([self.c_lo] * n)
        c_hi = self.c_hi if not constant else cp.hstack([self.c_hi] * n)
        cons = [
            self.c_lo <= self.ub,
            self.c_hi >= self.lb,
            u == self.c_lo + self.cot_w,
            self.c_hi <= self.cot_w - cp.multiply(self.csc2_w, cp.inv_pos(u)),
            t >= -cp.log(self.p - cp.multiply(self.q, c_lo)),
            t >= -cp.log(self.p - cp.multiply(self.q, c_hi)),
        ]
        self.problem = cp.Problem(cp.Minimize(cp.sum(t)), cons)
        self.solves = 0

    def _check(self, stages: Stages) -> None:
        if stages.n != self.n:
            raise InvalidQueryError(f"model is for {self.n} stages, candidate has {stages.n}")

    def set(self, stages: Stages, width, *, margin: float = DEFAULT_MARGIN) -> None:
        """Load one candidate's numbers (and per-stage widths) into the parameters."""
        self._check(stages)
        lo, hi = _box(stages, self.constant, margin)
        sig = _sign(stages, lo, hi)
        k = 1 if self.constant else self.n
        w = np.broadcast_to(np.asarray(width, dtype=float), (k,))
        self.ub.value = 1.0 / np.tan(lo[:k])
        self.lb.value = 1.0 / np.tan(hi[:k])
        self.p.value, self.q.value = _slope_coefficients(stages.psi, sig)
        self.cot_w.value = 1.0 / np.tan(w)
        self.csc2_w.value = 1.0 / np.sin(w) ** 2

    def solve(self, stages: Stages, width: float, *, margin: float = DEFAULT_MARGIN):
        """``(status, lo, hi, seconds)``: intervals of width >= ``width`` minimising h.

        ``lo``/``hi`` are None when the solver gave no usable answer.
        """
        self._check(stages)
        lo_box, hi_box = _box(stages, self.constant, margin)
        k = 1 if self.constant else self.n
        slack = (hi_box - lo_box)[:k] - width
        pinned = slack < PIN_BAND
        status, dt = Status.OPTIMAL, 0.0
        lo = np.empty(self.n)
        hi = np.empty(self.n)
        if not pinned.all():
            # Pinned stages get a width they meet comfortably; they are replaced below.
            w = np.where(pinned, np.maximum((hi_box - lo_box)[:k] - 2 * PIN_BAND, 1e-6), width)
            self.set(stages, w, margin=margin)
            status, dt = _solve(self.problem)
            self.solves += 1
            if status not in (Status.OPTIMAL, Status.INACCURATE) or self.c_lo.value is None:
                return status, None, None, dt
            lo = np.clip(_arccot(np.broadcast_to(self.c_lo.value, (self.n,))), lo_box, hi_box)
            hi = np.clip(_arccot(np.broadcast_to(self.c_hi.value, (self.n,))), lo_box, hi_box)
            # The solver meets the width only to its tolerance: widen inside the box so the
            # reported width is exact (the worst case is re-evaluated by the caller).
            hi = np.minimum(np.maximum(hi, lo + width), hi_box)
            lo = np.maximum(np.minimum(lo, hi - width), lo_box)
        if pinned.any():
            if self.constant:
                lo, hi = _place_constant(stages, lo_box[0], hi_box[0], width)
            else:
                idx = np.nonzero(pinned)[0]
                lo[idx], hi[idx] = _place_ends(stages.psi[idx], lo_box[idx], hi_box[idx], width)
        return status, lo, hi, dt


#: Radians of slack below which a stage's interval is placed exactly instead of solved for.
PIN_BAND = 1e-4


def _place_ends(psi, lo_box, hi_box, width):
    """Interval of ``width`` at the end of each box with the smaller worst case (log|m| is
    monotone in θ over a safe box, so one of the two ends is optimal)."""
    w = np.minimum(width, hi_box - lo_box)
    a_lo, a_hi = lo_box, lo_box + w
    b_lo, b_hi = hi_box - w, hi_box
    wa = np.maximum(log_contraction(a_lo, psi), log_contraction(a_hi, psi))
    wb = np.maximum(log_contraction(b_lo, psi), log_contraction(b_hi, psi))
    take_a = wa <= wb
    return np.where(take_a, a_lo, b_lo), np.where(take_a, a_hi, b_hi)


def _place_constant(stages: Stages, lo_box: float, hi_box: float, width: float):
    w = min(width, hi_box - lo_box)
    n = stages.n
    cands = [(lo_box, lo_box + w), (hi_box - w, hi_box)]
    vals = [worst_log_contraction([a] * n, [b] * n, stages.psi) for a, b in cands]
    a, b = cands[int(np.argmin(vals))]
    return np.full(n, a), np.full(n, b)


class NominalModel:
    """Least log-contraction per lap over fixed headings inside the safe boxes.

    Examples
    --------
    >>> m = NominalModel(1, constant=True)
    >>> st = Stages(psi=[2.0], lo=[0.3], hi=[2.5])
    >>> status, theta, _ = m.solve(st)
    >>> status, round(float(theta[0]), 4)      # |sin θ / sin(θ − 2)| is least at θ = 0.3
    ('optimal', 0.3)
    """

    def __init__(self, n_stages: int, *, constant: bool = False) -> None:
        n = int(n_stages)
        k = 1 if constant else n
        self.n, self.constant = n, bool(constant)
        self.c = cp.Variable(k, name="c")
        self.ub = cp.Parameter(k, name="cot_safe_lo")
        self.lb = cp.Parameter(k, name="cot_safe_hi")
        self.p = cp.Parameter(n, name="sigma_cos_psi")
        self.q = cp.Parameter(n, name="sigma_sin_psi")
        c = self.c if not constant else cp.hstack([self.c] * n)
        obj = cp.sum(-cp.log(self.p - cp.multiply(self.q, c)))
        self.problem = cp.Problem(cp.Minimize(obj), [self.c <= self.ub, self.c >= self.lb])
        self.solves = 0

    def solve(self, stages: Stages, *, margin: float = DEFAULT_MARGIN):
        """``(status, theta, seconds)`` with ``theta`` the best fixed headings."""
        if stages.n != self.n:
            raise InvalidQueryError(f"model is for {self.n} stages, candidate has {stages.n}")
        lo, hi = _box(stages, self.constant, margin)
        sig = _sign(stages, lo, hi)
        if self.constant:
            lo, hi = lo[:1], hi[:1]
        self.ub.value = 1.0 / np.tan(lo)
        self.lb.value = 1.0 / np.tan(hi)
        self.p.value, self.q.value = _slope_coefficients(stages.psi, sig)
        status, dt = _solve(self.problem)
        self.solves += 1
        if status not in (Status.OPTIMAL, Status.INACCURATE) or self.c.value is None:
            return status, None, dt
        lo_box, hi_box = _box(stages, self.constant, margin)
        theta = np.clip(_arccot(np.broadcast_to(self.c.value, (self.n,))), lo_box, hi_box)
        return status, theta, dt


@dataclass
class ModelBank:
    """Compiled models of one request, one per (kind, cycle length, constant): prepare once,
    re-solve per candidate.

    Examples
    --------
    >>> bank = ModelBank()
    >>> bank.width(3, False) is bank.width(3, False)
    True
    """

    models: dict = field(default_factory=dict)

    def width(self, n: int, constant: bool) -> WidthModel:
        key = ("width", int(n), bool(constant))
        if key not in self.models:
            self.models[key] = WidthModel(n, constant=constant)
        return self.models[key]

    def nominal(self, n: int, constant: bool) -> NominalModel:
        key = ("nominal", int(n), bool(constant))
        if key not in self.models:
            self.models[key] = NominalModel(n, constant=constant)
        return self.models[key]


def _arccot(c) -> np.ndarray:
    # arctan2 keeps arccot continuous through c = 0 and inside (0, π).
    return np.arctan2(1.0, np.asarray(c, dtype=float))


def _solution(objective, status, stages, lo, hi, solves, dt, reason=""):
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    nominal = 0.5 * (lo + hi)
    worst = math.exp(worst_log_contraction(lo, hi, stages.psi))
    nom = math.exp(float(log_contraction(nominal, stages.psi).sum()))
    return CycleSolution(status, objective, readonly(np.column_stack([lo, hi])), readonly(nominal),
                         float((hi - lo).min()), worst, nom, solves, dt, reason)


def _max_width_bound(stages: Stages, constant: bool, margin: float) -> float:
    lo, hi = _box(stages, constant, margin)
    return float((hi - lo).min())


def max_width(stages: Stages, *, rho: float, constant: bool = False,
              margin: float = DEFAULT_MARGIN, tol: float = 1e-7, max_solves: int = 60,
              bank: ModelBank | None = None) -> CycleSolution:
    """Widest action intervals (max of the narrowest θ-width) with worst-case contraction
    per lap <= ``rho``.

    Parameters
    ----------
    stages : Stages
    rho : float
        Contraction budget per lap, in (0, 1].
    constant : bool
        One interval for every stage.
    margin : float
        Headings are kept inside ``[margin, π − margin]``.
    tol : float
        Width tolerance (radians) of the search; the returned width is feasible (checked in
        θ coordinates) and within ``tol`` of the optimum when the status is "optimal".
    max_solves : int
        Give up (status "limit", best feasible answer so far) after this many solves.
    bank : ModelBank, optional
        Compiled models to reuse across candidates.

    Examples
    --------
    >>> st = Stages(psi=[np.pi / 2] * 4, lo=[0.0] * 4, hi=[np.pi / 4] * 4)
    >>> sol = max_width(st, rho=0.99, constant=True)
    >>> sol.status, round(float(sol.intervals[0, 1]), 4)   # tan(θ)^4 <= 0.99
    ('optimal', 0.7841)
    """
    if not (0.0 < rho <= 1.0) or not math.isfinite(rho):
        raise InvalidQueryError(f"rho {rho!r} must be in (0, 1]")
    bank = bank if bank is not None else ModelBank()
    w_max = _max_width_bound(stages, constant, margin)
    if w_max <= 0:
        blo, bhi = _box(stages, constant, margin)
        why = ("no single action is safe for every stage" if constant else
               f"stage {int(np.argmin(bhi - blo))} has no safe action")
        return _empty("width", Status.INFEASIBLE, why)
    log_rho = math.log(rho)
    wm = bank.width(stages.n, constant)
    solves, dt_total, statuses = 0, 0.0, []

    def h(w):
        nonlocal solves, dt_total
        status, lo, hi, dt = wm.solve(stages, w, margin=margin)
        solves += 1
        dt_total += dt
        statuses.append(status)
        if lo is None:
            return math.inf, None
        # Judge on the θ-space re-evaluation, not the solver's objective.
        return worst_log_contraction(lo, hi, stages.psi), (lo, hi)

    # The whole safe boxes first (no solve): often the contraction budget does not bind, and
    # then every stage keeps its whole box, the widest answer there is.
    box = _box(stages, constant, margin)
    if worst_log_contraction(*box, stages.psi) <= log_rho:
        return _solution("width", Status.OPTIMAL, stages, *box, 0, 0.0)
    # The widest width next (a pinned stage keeps its whole box, the others are solved).
    val, sol = h(w_max)
    if sol is not None and val <= log_rho:
        return _solution("width", _agg(statuses), stages, *sol, solves, dt_total)
    # Fixed headings give the smallest contraction any interval can have.
    nm = bank.nominal(stages.n, constant)
    st0, theta, dt = nm.solve(stages, margin=margin)
    solves += 1
    dt_total += dt
    statuses.append(st0)
    if theta is None:
        return _empty("width", st0, "the fixed-heading problem failed", solves, dt_total)
    h0 = float(log_contraction(theta, stages.psi).sum())
    if h0 > log_rho:
        return _empty("width", Status.INFEASIBLE,
                      f"no actions contract by rho={rho:g} per lap: the least contraction is "
                      f"{math.exp(h0):.6g}", solves, dt_total)
    # Bracket [a, b]: a feasible (h(a) <= log rho), b not. Regula falsi on h, with a
    # bisection step whenever two steps in a row moved the same end (h has kinks where the
    # worst-case endpoint of a stage switches).
    a, fa, best = 0.0, h0 - log_rho, (theta, theta)
    b, fb = w_max, (val - log_rho) if math.isfinite(val) else math.inf
    last, same = None, 0
    status = None
    while b - a > tol:
        if solves >= max_solves:
            status = Status.LIMIT
            break
        if same < 2 and math.isfinite(fb) and fb > fa:
            w = b - fb * (b - a) / (fb - fa)
            w = min(max(w, a + 0.01 * (b - a)), b - 0.01 * (b - a))
        else:
            w, same = 0.5 * (a + b), 0
        val, sol = h(w)
        if sol is not None and val <= log_rho:
            a, fa, best, side = w, val - log_rho, sol, "a"
        else:
            b, fb, side = w, (val - log_rho) if math.isfinite(val) else math.inf, "b"
        same = same + 1 if side == last else 1
        last = side
    if status is None:
        status = _agg(statuses)
    return _solution("width", status, stages, *best, solves, dt_total)


def _agg(statuses) -> str:
    """Overall status of a search whose answer is verified: optimal unless a solve was not."""
    return Status.OPTIMAL if all(s == Status.OPTIMAL for s in statuses) else Status.INACCURATE


def min_contraction(stages: Stages, *, width: float = 0.0, constant: bool = False,
                    margin: float = DEFAULT_MARGIN,
                    bank: ModelBank | None = None) -> CycleSolution:
    """Least per-lap contraction (Def. 12) over nominal headings, optionally with intervals of
    at least ``width`` around them (then the worst case over the intervals is minimised).

    Examples
    --------
    >>> st = Stages(psi=[np.pi / 2] * 4, lo=[0.0] * 4, hi=[np.pi / 4] * 4)
    >>> sol = min_contraction(st, width=0.1, margin=0.05)
    >>> np.round(sol.intervals[0], 6).tolist(), round(sol.worst_contraction, 8)
    ([0.05, 0.15], 0.00052175)
    """
    bank = bank if bank is not None else ModelBank()
    w_max = _max_width_bound(stages, constant, margin)
    if not (width >= 0 and math.isfinite(width)):
        raise InvalidQueryError(f"width {width!r} must be a finite number >= 0")
    if w_max < width or w_max < 0:
        return _empty("contraction", Status.INFEASIBLE,
                      f"required width {width:g} rad exceeds the widest safe interval "
                      f"{max(w_max, 0):g} rad")
    if width == 0:
        status, theta, dt = bank.nominal(stages.n, constant).solve(stages, margin=margin)
        if theta is None:
            return _empty("contraction", status, "solver failed", 1, dt)
        return _solution("contraction", status, stages, theta, theta, 1, dt)
    status, lo, hi, dt = bank.width(stages.n, constant).solve(stages, width, margin=margin)
    if lo is None:
        return _empty("contraction", status, "solver failed", 1, dt)
    return _solution("contraction", status, stages, lo, hi, 1, dt)


def tradeoff_curve(stages: Stages, rhos, *, constant: bool = False,
                   margin: float = DEFAULT_MARGIN, tol: float = 1e-7,
                   bank: ModelBank | None = None) -> tuple[np.ndarray, np.ndarray, list]:
    """Best narrowest width against the contraction budget ``rho``.

    Returns ``(rhos, widths, solutions)``; the width is nan where no actions contract by
    ``rho``. Widths are nondecreasing in ``rho`` up to ``tol``.

    Examples
    --------
    >>> st = Stages(psi=[np.pi / 2] * 4, lo=[0.0] * 4, hi=[np.pi / 4] * 4)
    >>> r, w, _ = tradeoff_curve(st, [0.1, 0.5, 0.9])
    >>> bool(np.all(np.diff(w) > 0))
    True
    """
    bank = bank if bank is not None else ModelBank()
    rhos = np.asarray(rhos, dtype=float)
    sols = [max_width(stages, rho=float(r), constant=constant, margin=margin, tol=tol,
                      bank=bank) for r in rhos]
    widths = np.array([s.width if s.found else math.nan for s in sols])
    return readonly(rhos), readonly(widths), sols
