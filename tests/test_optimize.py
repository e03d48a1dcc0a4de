"""The convex cycle models of synth.optimize against closed forms and dense grid searches.

The grid searches work directly in θ with the paper's contraction coefficient
|sin θ / sin(θ − ψ)| (Def. 11 written with ψ, DESIGN §3), sharing nothing with the cvxpy
models except the problem statement.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest

from synth.errors import InvalidQueryError
from synth.optimize import (
    ModelBank,
    NominalModel,
    Stages,
    WidthModel,
    max_width,
    min_contraction,
    tradeoff_curve,
    worst_log_contraction,
)
from synth.status import Status

MARGIN = 0.01


def L(theta, psi):
    """log of Def. 11's contraction coefficient, written out independently."""
    return np.log(np.abs(np.sin(theta) / np.sin(theta - psi)))


def random_stages(rng, n):
    """Stages whose safe box stays on one side of the parallel heading θ = ψ (mod π)."""
    psi, lo, hi = [], [], []
    while len(psi) < n:
        p = rng.uniform(-math.pi, math.pi)
        par = p % math.pi  # the heading parallel to the target line
        if rng.random() < 0.5:
            a, b = 0.0, par
        else:
            a, b = par, math.pi
        a, b = a + 0.05, b - 0.05
        if b - a < 0.3:
            continue
        x, y = np.sort(rng.uniform(a, b, 2))
        if y - x < 0.2:
            continue
        psi.append(p)
        lo.append(x)
        hi.append(y)
    return Stages(psi=psi, lo=lo, hi=hi)


def grid_h(stages, w, *, constant, n_grid=40001):
    """Least worst-case log-contraction at width w by a dense grid over interval placements."""
    lo_box = np.maximum(stages.lo, MARGIN)
    hi_box = np.minimum(stages.hi, math.pi - MARGIN)
    if constant:
        a, b = lo_box.max(), hi_box.min()
        if b - a < w:
            return math.inf
        x = np.linspace(a, b - w, n_grid)[:, None]
        val = np.maximum(L(x, stages.psi), L(x + w, stages.psi)).sum(axis=1)
        return float(val.min())
    total = 0.0
    for k in range(stages.n):
        if hi_box[k] - lo_box[k] < w:
            return math.inf
        x = np.linspace(lo_box[k], hi_box[k] - w, n_grid)
        total += float(np.maximum(L(x, stages.psi[k]), L(x + w, stages.psi[k])).min())
    return total


def grid_max_width(stages, rho, *, constant):
    """Largest w whose grid h(w) is within log rho (bisection on the grid-evaluated h)."""
    lo_box = np.maximum(stages.lo, MARGIN)
    hi_box = np.minimum(stages.hi, math.pi - MARGIN)
    w_hi = (hi_box.min() - lo_box.max()) if constant else (hi_box - lo_box).min()
    a, b = 0.0, float(w_hi)
    if grid_h(stages, b, constant=constant) <= math.log(rho):
        return b
    for _ in range(40):
        m = 0.5 * (a + b)
        if grid_h(stages, m, constant=constant) <= math.log(rho):
            a = m
        else:
            b = m
    return a


# ---------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("rho", [0.01, 0.2, 0.5, 0.9, 0.99])
@pytest.mark.parametrize("constant", [False, True])
def test_square_width_closed_form(rho, constant):
    # Square corners: a right transition at a right angle has |m| = tan θ, so a lap of four
    # bounces in [lo, hi] has worst case tan(hi)^4 and the best hi is arctan(rho^(1/4)).
    st = Stages(psi=[math.pi / 2] * 4, lo=[0.0] * 4, hi=[math.pi / 4] * 4)
    sol = max_width(st, rho=rho, constant=constant, margin=MARGIN)
    assert sol.status == "optimal"
    hi = math.atan(rho**0.25)
    assert sol.width == pytest.approx(hi - MARGIN, abs=1e-6)
    assert sol.worst_contraction <= rho * (1 + 1e-12)
    assert sol.worst_contraction == pytest.approx(math.tan(sol.intervals[:, 1].max()) ** 4)


def test_square_contraction_closed_form():
    # Fixed headings: the least contraction is at the smallest allowed angle.
    st = Stages(psi=[math.pi / 2] * 4, lo=[0.0] * 4, hi=[math.pi / 4] * 4)
    sol = min_contraction(st, margin=MARGIN)
    assert sol.status == "optimal"
    assert np.allclose(sol.nominal, MARGIN, atol=1e-7)
    assert sol.contraction == pytest.approx(math.tan(MARGIN) ** 4, rel=1e-5)


def test_worst_case_sits_at_an_endpoint():
    # DESIGN §4: log|m| is convex in cot θ, so its max over an interval is at an endpoint.
    rng = np.random.default_rng(3)
    st = random_stages(rng, 40)
    for k in range(st.n):
        theta = np.linspace(st.lo[k], st.hi[k], 2001)
        dense = L(theta, st.psi[k]).max()
        ends = worst_log_contraction([st.lo[k]], [st.hi[k]], [st.psi[k]])
        assert dense <= ends + 1e-9


# ------------------------------------------------------------------------- vs grid search
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("constant", [False, True])
def test_max_width_matches_grid_search(seed, constant):
    rng = np.random.default_rng(seed)
    n = 2 + seed % 2
    while True:
        if constant:
            st = _common_range(rng.uniform(-math.pi, math.pi, n))
            if st is None:
                continue
        else:
            st = random_stages(rng, n)
        lo_box = np.maximum(st.lo, MARGIN)
        hi_box = np.minimum(st.hi, math.pi - MARGIN)
        w_top = float((hi_box.min() - lo_box.max()) if constant else (hi_box - lo_box).min())
        h0 = grid_h(st, 1e-9, constant=constant)
        h1 = grid_h(st, w_top, constant=constant)
        # A budget below 1 strictly between the fixed-angle optimum and the whole boxes binds.
        log_rho = min(h0 + 0.5 * (h1 - h0), math.log(0.95))
        if log_rho > h0 + 0.05:
            break
    rho = math.exp(log_rho)
    sol = max_width(st, rho=rho, constant=constant, margin=MARGIN)
    assert sol.status == "optimal"
    ref = grid_max_width(st, rho, constant=constant)
    assert abs(sol.width - ref) < 1e-4, (sol.width, ref)
    # The answer is honest: inside the safe boxes and within the budget (θ-space check).
    assert np.all(sol.intervals[:, 0] >= st.lo - 1e-12)
    assert np.all(sol.intervals[:, 1] <= st.hi + 1e-12)
    assert worst_log_contraction(sol.intervals[:, 0], sol.intervals[:, 1], st.psi) <= (
        math.log(rho) + 1e-9)


def _common_range(psi):
    """A common safe range [a, b] on one side of every stage's parallel heading, or None."""
    par = np.sort(np.asarray(psi) % math.pi)
    edges = np.concatenate([[0.0], par, [math.pi]])
    gaps = np.diff(edges)
    k = int(np.argmax(gaps))
    a, b = edges[k] + 0.05, edges[k + 1] - 0.05
    if b - a < 0.3:
        return None
    n = len(psi)
    return Stages(psi=psi, lo=[a] * n, hi=[b] * n)


@pytest.mark.parametrize("seed", range(4))
def test_constant_contraction_matches_grid(seed):
    # One fixed angle for all stages: min Σ log|m_k(θ)| may sit inside the range.
    rng = np.random.default_rng(100 + seed)
    st = None
    while st is None:
        st = _common_range(rng.uniform(-math.pi, math.pi, 3))
    sol = min_contraction(st, constant=True, margin=MARGIN)
    assert sol.status == "optimal"
    theta = np.linspace(max(st.lo[0], MARGIN), min(st.hi[0], math.pi - MARGIN), 200001)
    vals = L(theta[:, None], st.psi).sum(axis=1)
    best = theta[int(np.argmin(vals))]
    assert math.log(sol.contraction) == pytest.approx(vals.min(), abs=1e-7)
    assert abs(sol.nominal[0] - best) < 1e-4


@pytest.mark.parametrize("constant", [False, True])
def test_contraction_with_width_matches_grid(constant):
    rng = np.random.default_rng(7)
    st = None
    while st is None:
        st = _common_range(rng.uniform(-math.pi, math.pi, 3))
    w = 0.15
    sol = min_contraction(st, width=w, constant=constant, margin=MARGIN)
    assert sol.status == "optimal"
    assert sol.width >= w - 1e-7
    ref = grid_h(st, w, constant=constant)
    assert math.log(sol.worst_contraction) == pytest.approx(ref, abs=1e-5)


def test_tradeoff_curve_is_monotone():
    rng = np.random.default_rng(11)
    st = random_stages(rng, 3)
    rhos = np.linspace(0.05, 0.95, 10)
    r, w, sols = tradeoff_curve(st, rhos, margin=MARGIN)
    assert np.all(np.isfinite(w[np.array([s.found for s in sols])]))
    ok = np.isfinite(w)
    assert ok.sum() >= 5
    assert np.all(np.diff(w[ok]) >= -1e-6)
    for rho, s in zip(r, sols, strict=True):
        if s.found:
            assert s.worst_contraction <= rho * (1 + 1e-9)


# ------------------------------------------------------------------------ models, statuses
def test_models_are_dpp_and_reused():
    wm = WidthModel(5)
    nm = NominalModel(5, constant=True)
    assert wm.problem.is_dcp(dpp=True)
    assert nm.problem.is_dcp(dpp=True)
    bank = ModelBank()
    st = Stages(psi=[math.pi / 2] * 4, lo=[0.0] * 4, hi=[math.pi / 4] * 4)
    max_width(st, rho=0.3, bank=bank)
    max_width(st, rho=0.6, bank=bank)
    assert len(bank.models) == 2  # one width model and one nominal model, both reused
    assert bank.width(4, False).solves >= 2


def test_infeasible_budget_reports_reason():
    st = Stages(psi=[math.pi / 2] * 4, lo=[0.0] * 4, hi=[math.pi / 4] * 4)
    sol = max_width(st, rho=1e-12, margin=0.2)
    assert sol.status == "infeasible"
    assert not sol.found
    assert "least contraction" in sol.reason


def test_constant_without_common_action_is_infeasible():
    st = Stages(psi=[math.pi / 2, -math.pi / 2], lo=[0.0, 2.4], hi=[0.7, 3.1])
    sol = max_width(st, rho=0.9, constant=True)
    assert sol.status == "infeasible"
    assert "no single action" in sol.reason


def test_solver_errors_become_statuses(monkeypatch):
    def boom(self, *args, **kwargs):
        raise cp.error.SolverError("simulated breakdown")

    monkeypatch.setattr(cp.Problem, "solve", boom)
    st = Stages(psi=[math.pi / 2] * 4, lo=[0.0] * 4, hi=[math.pi / 4] * 4)
    sol = max_width(st, rho=0.1)
    assert sol.status == "solver_error"
    assert sol.status in set(Status)
    sol = min_contraction(st)
    assert sol.status == "solver_error"


def test_bad_input_raises():
    with pytest.raises(InvalidQueryError, match="stage 1"):
        Stages(psi=[0.0, 0.0], lo=[0.1, 0.5], hi=[0.2, 0.4])
    st = Stages(psi=[math.pi / 2] * 4, lo=[0.0] * 4, hi=[math.pi / 4] * 4)
    with pytest.raises(InvalidQueryError, match="rho"):
        max_width(st, rho=1.5)
    with pytest.raises(InvalidQueryError, match="width"):
        min_contraction(st, width=-1.0)
