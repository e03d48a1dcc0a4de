"""The graph build's culls change no bit: the angular-bin form of the hull-side crossing test
equals the dense (2, k, e) test, the blockers found in the wedge's y bands and the candidate
intervals found from the blocker pairs equal the dense (targets x vertices) tests, on random
and deliberately degenerate configurations, inside every graph build of the models and a
corpus sample, and on a sample of the shared warehouse map's sources."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from oracles import switched_off

import synth.graph as GR
import synth.safety as S
import synth.visibility as V
from synth.graph import bounce_graph
from synth.model_files import load_environment, model_names

_BINNED, _DENSE, _PAIRS = V._sides_crossed, V._sides_crossed_dense, S._blocker_pairs
_SIGHT = V._sightline_clear
_CAND = S._candidates


def _both(A, B, own, x_lo, x_hi, j0, j1, tol, allowed=None):
    old = V._SIDE_DENSE_MAX
    V._SIDE_DENSE_MAX = -1                              # the bins, whatever the size
    try:
        got = _BINNED(A, B, own, x_lo, x_hi, j0, j1, tol, allowed)
    finally:
        V._SIDE_DENSE_MAX = old
    want = _DENSE(A, B, own, x_lo, x_hi, j0, j1, tol, allowed)
    return got, want


def _degenerate_case(rng, k: int, e: int, grid: bool):
    """Targets above the x axis and edges among which many touch, pass through or run along
    the hull sides: endpoints at the feet and at the targets' ends, on the sides' lines, and
    on an integer grid (axis-parallel walls, as maps have)."""
    x_lo = np.repeat(rng.integers(-3, 3, size=-(-k // 7)).astype(float), 7)[:k]
    x_hi = x_lo + rng.integers(1, 3, size=k)
    j0 = rng.integers(-6, 7, size=(k, 2)).astype(float)
    j0[:, 1] = np.abs(j0[:, 1]) + 1
    j1 = j0 + rng.integers(-3, 4, size=(k, 2))
    j1[:, 1] = np.maximum(j1[:, 1], 0.5)
    if not grid:
        j0 += rng.normal(scale=0.3, size=j0.shape)
        j1 += rng.normal(scale=0.3, size=j1.shape)
    pts = rng.integers(-30, 31, size=(2 * e, 2)).astype(float)
    if not grid:
        pts += rng.normal(scale=0.5, size=pts.shape)
    # Endpoints put on the feet, on target ends, and on or next to a point of a side's line.
    r = rng.integers(0, k, size=2 * e)
    t = rng.uniform(-0.5, 1.5, size=2 * e)
    foot = np.stack([np.where(rng.random(2 * e) < 0.5, x_lo[r], x_hi[r]), np.zeros(2 * e)], 1)
    end = np.where((rng.random(2 * e) < 0.5)[:, None], j0[r], j1[r])
    kind = rng.integers(0, 5, size=2 * e)
    on_line = foot + t[:, None] * (end - foot)
    pts = np.where((kind == 0)[:, None], foot, pts)
    pts = np.where((kind == 1)[:, None], end, pts)
    pts = np.where((kind == 2)[:, None], on_line, pts)
    # A tolerance's hundredth off the line: a crossing, but not one beyond the tolerance.
    pts = np.where((kind == 3)[:, None], on_line + rng.normal(scale=1e-11, size=on_line.shape),
                   pts)
    A, B = pts[:e], pts[e:]
    own = rng.integers(-1, e, size=k)
    allowed = rng.random((k, e)) < 0.9 if rng.random() < 0.5 else None
    return A, B, own, x_lo, x_hi, j0, j1, allowed


@pytest.mark.parametrize("grid", [True, False])
def test_bins_equal_the_dense_test_on_degenerate_configurations(grid):
    rng = np.random.default_rng(7 if grid else 8)
    crossings = touched_only = clear = 0
    for _ in range(300):
        A, B, own, x_lo, x_hi, j0, j1, allowed = _degenerate_case(rng, 40, 3, grid)
        (gb, gc), (wb, wc) = _both(A, B, own, x_lo, x_hi, j0, j1, 1e-9, allowed)
        assert np.array_equal(gb, wb) and np.array_equal(gc, wc)
        crossings += int(wb.sum())
        touched_only += int((~wc & ~wb).sum())
        clear += int(wc.sum())
    # The cases are not trivial: blocked and clear targets occur, and, where
    # points put next to a side's line make crossings within the tolerance, undecided ones.
    assert crossings > 100 and clear > 100 and touched_only > 5


@pytest.mark.skipif(not V._native.AVAILABLE, reason="synth._kernels not built")
@pytest.mark.parametrize("grid", [True, False])
def test_fused_visibility_equals_its_steps_on_degenerate_configurations(grid, monkeypatch):
    """visible_rows on the degenerate configurations, with vertices in some hulls (rows
    for the sightlines, the separation and the sampling) and allowed masks: the answers of
    the steps one call each."""
    rng = np.random.default_rng(17 if grid else 18)
    tol = 1e-9
    counts = np.zeros(3, dtype=np.int64)
    for _ in range(200):
        A, B, own, x_lo, x_hi, j0, j1, allowed = _degenerate_case(rng, 40, 8, grid)
        W = np.vstack([A, B])
        W = W[W[:, 1] > tol]
        inh = S._blocker_pairs(W, x_lo, x_hi, j0, j1, tol)
        with np.errstate(invalid="ignore", divide="ignore"):
            got, want = switched_off(monkeypatch, V, "_FUSED", V.visible_targets, x_lo, x_hi,
                                     j0, j1, A, B, own, W, inh, tol, allowed=allowed)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        has = np.zeros(40, dtype=bool)
        has[inh[0]] = True
        counts += [int((want[0] & has).sum()), int((~want[0] & has).sum()), int(want[1].sum())]
    # Rows with vertices in their hulls both seen and hidden, and entirely visible ones.
    assert (counts > 200).all(), counts


def _sight_both(A, B, own, x_lo, x_hi, j0, j1, tol, f=0.5, g=0.5, allowed=None):
    old = V._SIDE_DENSE_MAX
    V._SIDE_DENSE_MAX = -1
    try:
        got = _SIGHT(A, B, own, x_lo, x_hi, j0, j1, tol, f, g, allowed)
    finally:
        V._SIDE_DENSE_MAX = old
    return got, V._sightline_clear_dense(A, B, own, x_lo, x_hi, j0, j1, tol, f, g, allowed)


@pytest.mark.parametrize("grid", [True, False])
def test_banded_sightlines_equal_the_dense_test(grid):
    """Edges at the margin's distance from the sightline (just inside and just outside it),
    ending at the foot or at the target, and long edges far away."""
    rng = np.random.default_rng(31 if grid else 32)
    tol = 1e-6
    M = V._SIGHT_MARGIN * tol
    sure = 0
    for _ in range(200):
        A, B, own, x_lo, x_hi, j0, j1, allowed = _degenerate_case(rng, 30, 4, grid)
        px = 0.5 * (x_lo + x_hi)
        q = 0.5 * (j0 + j1)
        r = rng.integers(0, 30, 6)
        u = q[r] - np.c_[px[r], np.zeros(6)]
        nrm = np.c_[-u[:, 1], u[:, 0]] / np.hypot(u[:, 0], u[:, 1])[:, None]
        t = rng.uniform(-0.2, 1.2, (6, 1))
        off = M * rng.choice([0.5, 0.999, 1.001, 2.0, 4.5], (6, 1))
        mid = np.c_[px[r], np.zeros(6)] + t * u + off * nrm
        A = np.vstack([A, mid])
        B = np.vstack([B, mid + rng.normal(size=(6, 2)) * rng.choice([1e-3, 1.0, 10.0])])
        if allowed is not None:
            allowed = np.hstack([allowed, rng.random((30, 6)) < 0.9])
        with np.errstate(invalid="ignore", divide="ignore"):   # a few edges of length 0
            got, want = _sight_both(A, B, own, x_lo, x_hi, j0, j1, tol, allowed=allowed)
        assert np.array_equal(got, want)
        sure += int(want.sum())
    assert 500 < sure < 200 * 30 - 500


def test_bins_equal_the_dense_test_on_a_small_example():
    """A wall across the box blocks the top from both feet; a short one only touches."""
    j0, j1 = np.array([[4.0, 4.0]]), np.array([[0.0, 4.0]])
    A, B = np.array([[-1.0, 2.0]]), np.array([[5.0, 2.0]])
    (gb, gc), (wb, wc) = _both(A, B, np.array([-1]), np.array([0.0]), np.array([4.0]), j0, j1,
                               1e-9)
    assert gb.tolist() == wb.tolist() == [True] and gc.tolist() == wc.tolist() == [False]


def test_banded_blockers_equal_the_dense_test():
    """Hundreds of vertices (so many bands), per-target source pieces as in batched calls,
    and vertices put on the wedge's lines, on the hull's sides, on the targets and near
    clipped or nearly degenerate corners."""
    rng = np.random.default_rng(21)
    tol = 1e-9
    hits = 0
    for _ in range(60):
        k = 25
        x_lo = np.repeat(np.sort(rng.uniform(-5, 5, 5)), 5)
        x_hi = x_lo + rng.uniform(0.01, 3, k)
        j0 = rng.uniform([-20, 0], [20, 15], (k, 2))
        j1 = rng.uniform([-20, 0], [20, 15], (k, 2))
        j0[0] = (x_hi[0], 0.0)                          # a target starting at the source's end
        j1[1] = (x_lo[1], 0.0)                          # one ending at its start
        j0[2] = (x_hi[2] + 1e-7, 1e-7)                  # a corner within the wedge's limit
        j1[3, 1] = 5e-7                                 # a target barely above the line
        r = rng.integers(0, k, 120)
        t = rng.uniform(0, 1.2, (120, 1))
        W = np.vstack([rng.uniform([-25, tol], [25, 16], (300, 2)),
                       0.5 * (j0 + j1),                 # on the targets
                       np.c_[x_lo[r], np.zeros(120)] + t * (j1[r] - np.c_[x_lo[r], np.zeros(120)]),
                       np.c_[x_hi[r], np.zeros(120)] + t * (j0[r] - np.c_[x_hi[r], np.zeros(120)])])
        W = W[W[:, 1] > 0]
        dense = np.stack([S.blockers(W, x_lo[q], x_hi[q], j0[q : q + 1], j1[q : q + 1], tol)[0]
                          for q in range(k)])
        got = S._blocker_pairs(W, x_lo, x_hi, j0, j1, tol)
        assert all(np.array_equal(p, d) for p, d in zip(got, np.nonzero(dense), strict=True))
        hits += int(dense.sum())
    assert hits > 1000


def _checked(monkeypatch):
    seen = {"calls": 0}

    def both(*args):
        got, want = _both(*args)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        seen["calls"] += 1
        return want

    def pairs(W, x_lo, x_hi, j0, j1, tol, bands=None, key=None):
        got_pairs = _PAIRS(W, x_lo, x_hi, j0, j1, tol, bands, key=key)
        got = np.zeros((len(j0), len(W)), dtype=bool)
        got[got_pairs] = True
        assert np.array_equal(np.nonzero(got), got_pairs)          # row-major, no repeats
        lo = np.broadcast_to(x_lo, (len(j0),))
        hi = np.broadcast_to(x_hi, (len(j0),))
        for a, b in set(zip(lo.tolist(), hi.tolist(), strict=True)):  # source by source
            q = np.nonzero((lo == a) & (hi == b))[0]
            assert np.array_equal(got[q], S.blockers(W, a, b, j0[q], j1[q], tol))
        seen["blockers"] += 1
        return got_pairs

    def sightline(*args):
        got, want = _sight_both(*args)
        assert np.array_equal(got, want)
        seen["sightlines"] += 1
        return want

    def candidates(*args):
        W, (r, c) = args[6], args[10]
        table = np.zeros((len(args[5]), len(W)), dtype=bool)
        table[r, c] = True
        assert np.array_equal(np.nonzero(table), (r, c))
        got = _CAND(*args)
        want = S._candidates_dense(*args[:10], table, *args[11:])
        assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))
        seen["candidates"] += len(want[0])
        return want

    seen["blockers"] = seen["sightlines"] = seen["candidates"] = 0
    monkeypatch.setattr(V, "_FUSED", False)          # each step on its own, checked
    monkeypatch.setattr(GR, "FUSED", False)          # through the Python steps they patch
    monkeypatch.setattr(S, "_candidates", candidates)
    monkeypatch.setattr(V, "_sightline_clear", sightline)
    monkeypatch.setattr(V, "_sides_crossed", both)
    monkeypatch.setattr(S, "_blocker_pairs", pairs)
    return seen


def test_bins_equal_the_dense_test_inside_every_model_graph(monkeypatch):
    seen = _checked(monkeypatch)
    for name in model_names():
        bounce_graph(load_environment(name), workers=1)
    assert seen["calls"] > 20 and seen["blockers"] > 20 and seen["sightlines"] > 20
    assert seen["candidates"] > 1000


def test_bins_equal_the_dense_test_on_corpus_graphs(reference_dir, monkeypatch):
    seen = _checked(monkeypatch)
    for path in sorted((reference_dir / "models").glob("*.json"))[::9]:
        bounce_graph(load_environment(path), workers=1, max_arcs=None)
    assert seen["calls"] > 20 and seen["blockers"] > 20 and seen["sightlines"] > 20
    assert seen["candidates"] > 1000


def _fused_checked(monkeypatch):
    """Every visible_targets call of a build also run step by step (each step's own call, as
    without the compiled visible_rows), the answers compared."""
    seen = {"calls": 0, "seen": 0, "hidden": 0, "clear": 0}
    real = V.visible_targets

    def both(*args, **kwargs):
        got, want = switched_off(monkeypatch, V, "_FUSED", real, *args, **kwargs)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        seen["calls"] += 1
        seen["seen"] += int(want[0].sum())
        seen["hidden"] += int((~want[0]).sum())
        seen["clear"] += int(want[1].sum())
        return got

    monkeypatch.setattr(S, "visible_targets", both)
    monkeypatch.setattr(GR, "FUSED", False)          # through the Python steps it patches
    return seen


@pytest.mark.skipif(not V._native.AVAILABLE, reason="synth._kernels not built")
def test_fused_visibility_equals_its_steps_inside_every_model_graph(monkeypatch):
    """visible_rows (the steps before the sampling in one compiled call) answers what the
    steps answer one call each, on every call of every model's graph build."""
    seen = _fused_checked(monkeypatch)
    for name in model_names():
        bounce_graph(load_environment(name), workers=1)
    assert seen["calls"] > 100 and seen["hidden"] > 1000
    assert 1000 < seen["clear"] < seen["seen"]      # entirely and partly visible targets


@pytest.mark.skipif(not V._native.AVAILABLE, reason="synth._kernels not built")
def test_fused_visibility_equals_its_steps_on_corpus_graphs(reference_dir, monkeypatch):
    seen = _fused_checked(monkeypatch)
    for path in sorted((reference_dir / "models").glob("*.json"))[::9]:
        bounce_graph(load_environment(path), workers=1, max_arcs=None)
    assert seen["calls"] > 100 and 1000 < seen["clear"] < seen["seen"]


WAREHOUSE = Path(__file__).resolve().parents[1] / ".." / "shared" / "maps" / "warehouse.yaml"


@pytest.mark.slow
@pytest.mark.skipif(not WAREHOUSE.exists(), reason="needs ../shared/maps")
def test_bins_equal_the_dense_test_on_warehouse_sources(monkeypatch):
    """The sources of 12 edges of the default-import warehouse (the bins' target: ~1,000
    edges, hundreds of targets a source), each call checked against the dense test."""
    from synth.graph import _facing_upper, _pass1_batch, _runs
    from synth.partitioning import partition
    from synth.visibility import candidate_pairs

    part = partition(load_environment(WAREHOUSE))
    up = _facing_upper(part, candidate_pairs(part), part.env.tolerance)
    ctx = (part, part.env, part.seg_edge, part.seg_offset, part.seg_offset + part.seg_length, up)
    edges = set(np.random.default_rng(3).choice(part.env.n_edges, 12, replace=False).tolist())
    srcs = [s for s in range(part.n_segments - 1) if int(part.seg_edge[s]) in edges]
    seen = _checked(monkeypatch)
    for grp in _runs(part.seg_edge, srcs, np.diff(up.indptr)[srcs].tolist()):
        _pass1_batch(ctx, [srcs[q] for q in grp])
    assert seen["calls"] > 10 and seen["blockers"] > 10 and seen["sightlines"] > 10
    assert seen["candidates"] > 1000


def _safe_intervals_one_call(env, source, target):
    """safe_intervals as it was: one certified_arcs call per pair."""
    _, lo, hi = S.certified_arcs(env, source, np.array([int(target[0])]),
                                 np.array([float(target[1])]), np.array([float(target[2])]))
    ivs = S._pareto([(float(a), float(b)) for a, b in zip(lo, hi, strict=True)])
    return tuple(sorted(ivs, key=lambda v: v[0] - v[1]))


@pytest.mark.parametrize("name", ["office", "two_rooms", "star"])
def test_interval_table_equals_one_call_a_pair(name):
    """The navigation queries' pieces against every segment, both ways, in one table (pairs
    grouped by source edge): the intervals of a call per pair, bit for bit."""
    from synth.generate import random_star
    from synth.partitioning import partition

    env = (random_star(30, irregularity=0.4, spikiness=0.3, seed=4) if name == "star"
           else load_environment(name))
    part = partition(env)
    rng = np.random.default_rng(9)
    found = 0
    for s in rng.choice(part.n_segments, 4, replace=False).tolist():
        e, u0, L = part.piece(s)[0], part.piece(s)[1], part.piece(s)[2] - part.piece(s)[1]
        piece = (e, u0 + 0.2 * L, u0 + 0.7 * L)
        others = [part.piece(j) for j in range(part.n_segments)]
        for srcs, tgts in (([piece] * len(others), others), (others, [piece] * len(others))):
            got = S.safe_interval_table(env, srcs, tgts)
            want = [_safe_intervals_one_call(env, a, b) for a, b in zip(srcs, tgts, strict=True)]
            assert got == want
            found += sum(map(len, want))
    assert found > 20
    assert S.safe_interval_table(env, [], []) == []


def test_free_candidates_are_one_per_distinct_r_whatever_the_order_of_equals():
    """A free blocker with r >= c_lo passes on the beam's right, the others on its left, so the
    candidate at c_lo = r keeps the largest l of the blockers with *smaller* r only: with
    tied r (vertices in line with the source's end, common on pixel maps) one candidate per
    value, and the same whatever order the columns come in (brute force over the rule; l is
    drawn freely here, though in a graph a blocker's l exceeds its r)."""
    rng = np.random.default_rng(5)
    inf = np.inf
    for _ in range(300):
        n = int(rng.integers(1, 9))
        rr = rng.choice([-1.0, 0.0, 0.5, 2.0, -inf], n)      # few values: many ties
        ll = np.where(np.isfinite(rr), rng.choice([-3.0, -1.0, 0.25, 1.0], n), -inf)
        R, L = rng.choice([0.0, 1.0, 3.0]), rng.choice([-inf, -2.0, 0.0])
        want = sorted((r, max([L] + [l for rq, l in zip(rr, ll, strict=True)
                                     if np.isfinite(rq) and rq < r]))
                      for r in set(rr[np.isfinite(rr) & (rr < R)].tolist()))
        for perm in (np.arange(n), rng.permutation(n), rng.permutation(n)):
            q, lo, hi = S._free_candidates(rr[perm][None], ll[perm][None], np.array([R]),
                                           np.array([L]))
            assert (q == 0).all()
            assert sorted(zip(lo.tolist(), hi.tolist(), strict=True)) == want
