"""The funnel NLP: a CasADi ``Opti`` model of a chain of tracked-set stages, solved by IPOPT.

The smooth nonconvex program of DESIGN §4 ("tracking the position set couples stages"), beside
the convex cycle models of :mod:`synth.optimize`. A K-stage chain is posed over the action
bounds θ_lo_k < θ_hi_k and the tracked sets X_k = [a_k, b_k], with DESIGN §3's safety
constraints kept exact (multiplied through by sin θ), and compiled once per (K, blocker
count, objective) with ``opti.to_function`` (:func:`_model` keeps the bank). The model knows
nothing of environments, graphs or paths: it takes plain arrays (the start set, per-stage
frame data and blocker coordinates, in units of the environment scale) and returns the raw
solver outcome as a :class:`synth.status.Status` with IPOPT's own return status; the planner
(:mod:`synth.funnel`) builds those arrays, chooses the homotopy classes and re-checks every
solution exactly. CasADi is imported on the first model build, so importing this module stays
cheap.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from synth.errors import InvalidQueryError
from synth.status import Status, from_ipopt
from synth.tolerance import MIN_INCIDENCE

__all__ = [
    "FUNNEL_OBJECTIVES",
    "FunnelModel",
]

log = logging.getLogger(__name__)

#: Objectives of the model and of :func:`synth.funnel.plan_funnel`.
FUNNEL_OBJECTIVES = ("widest", "localize")
#: Denominators cos ψ − cot θ sin ψ of the hit map stay below −_DEN (the landing is a hit).
_DEN = 1e-6


def _pow2(n: int) -> int:
    return max(4, 1 << max(0, int(n) - 1).bit_length())


class FunnelModel:
    """The chained funnel NLP for paths of K stages, compiled once (CasADi ``Opti``, IPOPT).

    Variables (positions divided by the environment scale): the action bounds θ_lo_k <
    θ_hi_k, sets X_k = [a_k, b_k] for k = 1..K, and the narrowest width t. The constraints are
    DESIGN §3's cotangent constraints (c = cot θ) multiplied by sin θ > 0, which keeps the
    feasible set and makes every term bounded: right blockers ``c_lo·w_y + x_hi <= w_x``,
    left blockers ``c_hi·w_y + x_lo >= w_x``; hit-map denominators ``cos ψ − c sin ψ <= −δ``;
    ``a_{k+1}`` below the hit of the corner ray (x_hi, θ_lo) and ``b_{k+1}`` above that of
    (x_lo, θ_hi) (the set contains the landing), without division; ``t_lo <= a_{k+1} <=
    b_{k+1} <= t_hi`` (inside the target piece); ``θ_hi − θ_lo >= t >= w_min``. Objective
    ``widest``: maximise t; ``localize``: minimise b_K − a_K. Blocker lists are padded to
    ``nb`` rows with inactive rows.

    Parameters
    ----------
    n_stages : int
        K, the number of stages of the chain.
    n_blockers : int
        Rows of each stage's right and of its left blocker array.
    objective : {"widest", "localize"}

    Raises
    ------
    InvalidQueryError
        ``objective`` is not one of :data:`FUNNEL_OBJECTIVES`.

    Examples
    --------
    >>> m = FunnelModel(2, 4, "widest")
    >>> m.n_stages, m.n_blockers
    (2, 4)
    """

    def __init__(self, n_stages: int, n_blockers: int, objective: str = "widest"):
        import casadi as ca

        if objective not in FUNNEL_OBJECTIVES:
            raise InvalidQueryError(f"objective {objective!r} is not one of "
                                    f"{', '.join(FUNNEL_OBJECTIVES)}")
        K, nb = int(n_stages), int(n_blockers)
        self.n_stages, self.n_blockers, self.objective = K, nb, objective
        opti = ca.Opti()
        th_lo = opti.variable(K)
        th_hi = opti.variable(K)
        a = opti.variable(K)
        b = opti.variable(K)
        t = opti.variable()
        x0 = opti.parameter(2)
        geo = opti.parameter(K, 6)      # e0x, e0y, cos ψ, sin ψ, t_lo, t_hi
        Rx = opti.parameter(K, nb)
        Ry = opti.parameter(K, nb)
        Lx = opti.parameter(K, nb)
        Ly = opti.parameter(K, nb)
        wmin = opti.parameter()
        thmin = opti.parameter()    # the grazing margin: θ in [thmin, π − thmin]
        for k in range(K):
            xl, xh = (x0[0], x0[1]) if k == 0 else (a[k - 1], b[k - 1])
            e0x, e0y, cp, sp, tl, th = (geo[k, q] for q in range(6))
            s_lo, c_lo = ca.sin(th_lo[k]), ca.cos(th_lo[k])
            s_hi, c_hi = ca.sin(th_hi[k]), ca.cos(th_hi[k])
            # DESIGN §3's cotangent constraints multiplied through by sin θ > 0: the same
            # feasible set, but bounded trigonometric terms instead of cot θ (up to 200) and
            # no division by the hit map's denominator. IPOPT needs far fewer iterations on
            # long chains this way (benchmarks/bench_funnel.py).
            d_lo = s_lo * cp - c_lo * sp    # sin(θ − ψ) = sin θ (cos ψ − cot θ sin ψ)
            d_hi = s_hi * cp - c_hi * sp
            opti.subject_to(d_lo <= -_DEN * s_lo)
            opti.subject_to(d_hi <= -_DEN * s_hi)
            # a_{k+1} <= hit(x_hi, θ_lo) and b_{k+1} >= hit(x_lo, θ_hi), times d < 0.
            opti.subject_to(a[k] * d_lo >= (xh - e0x) * s_lo + e0y * c_lo)
            opti.subject_to(b[k] * d_hi <= (xl - e0x) * s_hi + e0y * c_hi)
            opti.subject_to(opti.bounded(tl, a[k], th))
            opti.subject_to(opti.bounded(tl, b[k], th))
            opti.subject_to(a[k] <= b[k])
            opti.subject_to(c_lo * Ry[k, :].T + (xh - Rx[k, :].T) * s_lo <= 0)
            opti.subject_to(c_hi * Ly[k, :].T + (xl - Lx[k, :].T) * s_hi >= 0)
            opti.subject_to(th_hi[k] - th_lo[k] >= t)
            opti.subject_to(opti.bounded(thmin, th_lo[k], math.pi - thmin))
            opti.subject_to(opti.bounded(thmin, th_hi[k], math.pi - thmin))
        opti.subject_to(t >= wmin)
        if objective == "widest":
            opti.minimize(-t)
        else:
            # A little width reward keeps the actions off the minimum when it costs nothing.
            opti.minimize(b[K - 1] - a[K - 1] - 1e-4 * t)
        # Many candidates are infeasible; IPOPT's restoration phase proves that in a tenth of
        # the iterations when told to expect it, and feasible solves are unaffected (measured
        # on every bench_funnel candidate, both objectives). In 2,332 solves over the models
        # no optimal solve needed more than 112 iterations; the cap of 200 only cuts the tail
        # of infeasible candidates IPOPT cannot prove infeasible (reported as "limit").
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": 200, "tol": 1e-9,
                 "expect_infeasible_problem": "yes"}
        opti.solver("ipopt", {"print_time": False, "error_on_fail": False, "expand": True}, ipopt)
        self._fn = opti.to_function(
            f"funnel_{objective}_{K}_{nb}",
            [x0, geo, Rx, Ry, Lx, Ly, wmin, thmin, th_lo, th_hi, a, b, t],
            [th_lo, th_hi, a, b, t])

    def solve(self, x0, geo, Rx, Ry, Lx, Ly, wmin, init, *, min_incidence: float = MIN_INCIDENCE
              ) -> tuple[Status, str, list]:
        """Run the compiled solver from a warm start.

        Parameters
        ----------
        x0 : (2,) array
            The start set [x_lo, x_hi] on the first source edge (scale units).
        geo : (K, 6) array
            Per stage: the target edge's start (x, y) in the source frame, cos ψ, sin ψ and
            the target piece [t_lo, t_hi] on the target edge (scale units).
        Rx, Ry, Lx, Ly : (K, n_blockers) arrays
            Right and left blockers in each stage's source frame (scale units); inactive rows
            are (1e6, 1) on the right and (−1e6, 1) on the left.
        wmin : float
            Narrowest allowed action interval (radians).
        init : sequence
            Warm start ``[θ_lo, θ_hi, a, b, t]`` (arrays of K, and a float).
        min_incidence : float
            The grazing margin: every heading stays in [min_incidence, π − min_incidence].

        Returns
        -------
        (Status, str, list)
            The translated status, IPOPT's return status, and the outputs ``[θ_lo, θ_hi, a,
            b, t]`` as flat arrays (empty when the solver raised).
        """
        try:
            out = self._fn(x0, geo, Rx, Ry, Lx, Ly, wmin, min_incidence, *init)
            ret = str(self._fn.stats().get("return_status", "unknown"))
        except RuntimeError as exc:  # a NaN in the model or a crashed solve
            log.debug("funnel NLP raised: %s", exc)
            return Status.SOLVER_ERROR, "exception", []
        return from_ipopt(ret), ret, [np.asarray(v).ravel() for v in out]


_MODELS: dict[tuple[int, int, str], FunnelModel] = {}


def _model(K: int, nb: int, objective: str) -> FunnelModel:
    """The compiled model for (K, nb, objective): built once per process (prepare once)."""
    key = (K, _pow2(nb), objective)
    if key not in _MODELS:
        _MODELS[key] = FunnelModel(K, key[1], objective)
    return _MODELS[key]
