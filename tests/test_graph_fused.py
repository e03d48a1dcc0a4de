"""Issue 12: one worker's pass as compiled batches (graph._one_pass_fused) gives the arrays
of the Python batches (graph._one_pass, then graph._arc_arrays), bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from synth import _native
from synth.generate import random_star
from synth.graph import BATCH_ROWS, _arc_arrays, _facing_upper, _one_pass, _one_pass_fused
from synth.model_files import load_environment, model_names
from synth.partitioning import partition
from synth.visibility import candidate_pairs

pytestmark = pytest.mark.skipif(not _native.AVAILABLE, reason="synth._kernels not built")

NAMES = ("ai", "aj", "arc_of", "ci", "cj", "clo", "chi", "corners")


def _ctx(env):
    part = partition(env)
    up = _facing_upper(part, candidate_pairs(part), env.tolerance)
    return (part, env, part.seg_edge, part.seg_offset, part.seg_offset + part.seg_length,
            up), part.n_segments


def _compare(env, batch_rows: int = BATCH_ROWS, room: int | None = None) -> dict:
    """Both passes' arrays on ``env``, asserted equal; returns the Python one's."""
    ctx, m = _ctx(env)
    res1, res2 = _one_pass(ctx, m, None, batch_rows)
    ai, aj, _clear, arc_of, ci, cj, clo, chi, corners = _arc_arrays(res1 + res2)
    want = dict(zip(NAMES, (ai, aj, arc_of, ci, cj, clo, chi, corners), strict=True))
    ctx, m = _ctx(env)                      # a fresh record of the lower sources
    got = dict(zip(NAMES, _one_pass_fused(ctx, m, None, batch_rows, room=room), strict=True))
    for k in NAMES:
        assert got[k].dtype == want[k].dtype, k
        # bit for bit: the intervals' -0.0, inf and NaN included
        assert np.array_equal(got[k].view(np.uint8) if got[k].dtype == bool else got[k],
                              want[k], equal_nan=got[k].dtype.kind == "f"), k
        if got[k].dtype.kind == "f":
            assert np.array_equal(np.signbit(got[k]), np.signbit(want[k])), k
    return want


@pytest.mark.parametrize("name", model_names())
def test_compiled_batches_equal_the_python_batches_on_every_model(name):
    want = _compare(load_environment(name))
    assert len(want["ai"]) > 0 and len(want["clo"]) > 0


@pytest.mark.parametrize("name, clearance", [("office", 0.5), ("two_rooms", 10.0),
                                             ("two_rooms", 30.0)])
def test_compiled_batches_equal_the_python_batches_at_a_clearance(name, clearance):
    """At a clearance the candidates skip the pairs too short to carry an interval."""
    env = load_environment(name).with_clearance(clearance)
    full = _compare(load_environment(name))
    want = _compare(env)
    assert np.array_equal(want["ai"], full["ai"])   # the same arcs, fewer candidates
    assert 0 < len(want["clo"]) < len(full["clo"])


@pytest.mark.parametrize("batch_rows", [1, 40])
@pytest.mark.parametrize("seed", [1, 2])
def test_compiled_batches_equal_the_python_batches_on_stars_in_small_rooms(batch_rows, seed):
    """Stars of 80 vertices (several segments an edge, so batches of several sources at
    budgets from one source a batch up), with every buffer started at one entry so that
    each grows."""
    env = random_star(80, irregularity=0.5, spikiness=0.4, seed=seed)
    want = _compare(env, batch_rows=batch_rows, room=1)
    assert len(np.unique(want["ai"])) > 100


def test_compiled_batches_equal_the_python_batches_on_corpus_polygons(reference_dir):
    paths = sorted((reference_dir / "models").glob("*.json"))[::7]
    for path in paths:
        _compare(load_environment(path))
    assert len(paths) >= 10


def _certified(env, clo, chi, ci, cj, corners, fused: bool, monkeypatch):
    from synth import safety

    monkeypatch.setattr(safety, "_LIGHT_FUSED", fused)
    e, u0 = env.partition.seg_edge, env.partition.seg_offset
    u1 = u0 + env.partition.seg_length
    return safety._certify(env.env, e[ci], u0[ci], u1[ci], e[cj], u0[cj], u1[cj], clo, chi,
                           corners, whole_segments=True)


@pytest.mark.parametrize("name", ["office", "two_rooms", "comb", "two_holes"])
def test_compiled_corner_certificates_equal_the_beam_test(name, monkeypatch):
    """The corner-only certificates of entirely visible pairs (native.light_certify) are
    _beam_test's, on every candidate of a model and on the candidates widened beyond what
    is safe (so that many fail)."""
    from types import SimpleNamespace

    env = load_environment(name)
    ctx, m = _ctx(env)
    ai, aj, arc_of, ci, cj, clo, chi, corners = _one_pass_fused(ctx, m)
    both = SimpleNamespace(env=env, partition=ctx[0])
    assert corners.sum() > 100
    for widen in (0.0, 0.3):
        lo_c, hi_c = clo + widen, chi - widen      # cot: lower angle, higher angle
        got = _certified(both, lo_c, hi_c, ci, cj, corners, True, monkeypatch)
        want = _certified(both, lo_c, hi_c, ci, cj, corners, False, monkeypatch)
        for g, w in zip(got, want, strict=True):
            assert np.array_equal(g, w)
        fails = int((~want[2] & corners).sum())
        # as computed, nearly all certify (a few do not: two_rooms 3 of 117); widened by 0.3
        # in cot, most fail
        assert (fails < 0.05 * corners.sum()) if widen == 0 else (fails > 0.5 * corners.sum())


@pytest.mark.parametrize("rows", [1, 7, 1000])
def test_certification_in_runs_equals_one_run(rows, monkeypatch):
    """graph._certify_runs writes each run's answers into the whole arrays: the answers of
    one run over all candidates, whatever the runs' length."""
    from synth import graph

    env = load_environment("office")
    ctx, m = _ctx(env)
    _ai, _aj, _arc_of, ci, cj, clo, chi, corners = _one_pass_fused(ctx, m)
    cand = ((ctx[2], ctx[3], ctx[4]), ci, cj, clo, chi, corners)
    want = graph._certify_span(env, cand, 0, len(ci))
    monkeypatch.setattr(graph, "CERTIFY_ROWS", rows)
    got = graph._certify_runs(env, cand, 0, len(ci))
    assert len(ci) > 3 * rows and want[2].sum() > 1000
    for g, w in zip(got, want, strict=True):
        assert g.dtype == w.dtype and np.array_equal(g, w)


def _light(env, part, ci, cj, c_lo, c_hi, margin, quick: bool):
    """native.light_certify's answers on candidates (ci -> cj, cot bounds c_lo, c_hi) at one
    margin, the angles made as synth.safety._certify makes them."""
    e, u0 = part.seg_edge, part.seg_offset
    u1 = u0 + part.seg_length
    lo = np.arctan2(1.0, c_lo) + margin
    hi = np.arctan2(1.0, c_hi) - margin
    cert = np.zeros(len(ci), dtype=bool)
    _native.light_certify(np.arange(len(ci)), e[ci], u0[ci], u1[ci], e[cj], u0[cj], u1[cj],
                          lo, hi, env.edge_start, env.edge_end, env.edge_length,
                          env.tolerances.certify, cert,
                          quick=(c_lo, c_hi, margin) if quick else None)
    return cert


@pytest.mark.parametrize("name", ["office", "comb", "two_holes"])
def test_quick_corner_certificates_equal_numpys_trigonometry_at_their_flips(name, monkeypatch):
    """light_certify's quick rows (cot and cos without trigonometric functions, decided only
    beyond a bound on their distance from numpy's) answer as numpy's trigonometry does: on
    every candidate widened (in cot) by amounts from none to most failing, and on rows put
    at the very widening where their exact answer flips (found by bisection), and a few ulps
    either side of it, where only the bound keeps the quick path from answering wrongly."""
    env = load_environment(name)
    ctx, m = _ctx(env)
    part = ctx[0]
    _ai, _aj, _arc_of, ci, cj, clo, chi, corners = _one_pass_fused(ctx, m)
    ci, cj, clo, chi = ci[corners], cj[corners], clo[corners], chi[corners]
    rng = np.random.default_rng(0)
    seen = {"rows": 0, "undecided": 0}
    quick = _native._LIB.light_quick

    def counted(*args):
        n = quick(*args)
        seen["rows"] += args[0]
        seen["undecided"] += n
        return n

    monkeypatch.setattr(_native._LIB, "light_quick", counted)
    margin = env.tolerances.rounding
    for widen in (0.0, 1e-12, 1e-9, 1e-6, 1e-3, 0.3):
        w = widen * rng.random(len(ci))
        for mg in (margin, 30 * margin):
            got = _light(env, part, ci, cj, clo + w, chi - w, mg, True)
            assert np.array_equal(got, _light(env, part, ci, cj, clo + w, chi - w, mg, False))
            if widen == 0 and mg == margin:   # as the build asks: the quick path answers most
                assert seen["undecided"] < 0.05 * seen["rows"], seen
    # Per row, the widening in [0, 0.5] where the exact answer flips from safe to not.
    ok0 = _light(env, part, ci, cj, clo, chi, margin, False)
    k = np.flatnonzero(ok0)[:400]
    a, b = np.zeros(len(k)), np.full(len(k), 0.5)
    assert not _light(env, part, ci[k], cj[k], clo[k] + b, chi[k] - b, margin, False).any()
    for _ in range(80):
        mid = 0.5 * (a + b)
        ok = _light(env, part, ci[k], cj[k], clo[k] + mid, chi[k] - mid, margin, False)
        a, b = np.where(ok, mid, a), np.where(ok, b, mid)
    seen["undecided"] = seen["rows"] = 0
    flips = 0
    for w in (a, b, *(np.nextafter(a, a + s * np.inf) for s in (-1, 1)),
              *(a + s * 1e-15 * np.maximum(1.0, np.abs(np.nan_to_num(clo[k], posinf=1.0)))
                for s in (-3, 3))):
        got = _light(env, part, ci[k], cj[k], clo[k] + w, chi[k] - w, margin, True)
        want = _light(env, part, ci[k], cj[k], clo[k] + w, chi[k] - w, margin, False)
        assert np.array_equal(got, want)
        flips += int(want.sum())
    assert seen["undecided"] > 0.5 * seen["rows"] and 0 < flips < seen["rows"]
