"""The compiled per-pair loops (synth/_kernels.c through synth._native) against the numpy
code they stand in for: the same answers, bit for bit, on random inputs made to be close to
degenerate (snapped coordinates, shared endpoints) and on every model's whole graph.

When the library is not built these tests are skipped, except the one that says it should
have been (a C compiler is here, so ``pip install`` built it).
"""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from oracles import switched_off

from synth import _native
from synth import safety as saf
from synth import visibility as vis
from synth.environment import Environment
from synth.graph import _bounce_graph, _facing_upper, small_pages
from synth.model_files import load_environment, model_names
from synth.partitioning import partition

needs_native = pytest.mark.skipif(not _native.AVAILABLE, reason="synth._kernels not built")


def test_the_compiled_loops_are_built_where_a_compiler_is():
    if os.environ.get("SYNTH_NATIVE") == "0":
        pytest.skip("turned off by SYNTH_NATIVE=0")
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler here")
    assert _native.AVAILABLE



@needs_native
def test_pointers_gives_the_addresses_ctypes_gives():
    a, b = np.arange(6.0), np.zeros((3, 2), dtype=np.int64)
    fast = _native._MODULE.pointers(3, a, None, b[1:], 2.5)
    assert fast == _native._pointers_py(3, a, None, b[1:], 2.5)
    assert fast[1] == a.ctypes.data and fast[3] == b.ctypes.data + 16
    assert fast[2] is None and fast[4] == 2.5
    zero_d = np.array(2.5)                    # a 0-d array is no pointer: ctypes refuses it
    assert _native._MODULE.pointers(zero_d)[0] is zero_d
    assert _native._pointers_py(zero_d)[0] is zero_d
    with pytest.raises(TypeError, match="argument 1 is not C-contiguous"):
        _native._MODULE.pointers(a, a[::2])


@needs_native
def test_counting_order_is_the_stable_argsort():
    rng = np.random.default_rng(11)
    for n, nb in ((0, 3), (1, 1), (1000, 7), (50_000, 3000)):
        key = rng.integers(0, nb, n)
        key[: n // 3] = np.sort(key[: n // 3])           # a run, as arcs come by source
        order, at = _native.counting_order(key, nb)
        want = np.argsort(key, kind="stable")
        assert np.array_equal(order, want)
        assert np.array_equal(at, np.searchsorted(key[want], np.arange(nb + 1)))
    with pytest.raises(ValueError, match="outside"):
        _native.counting_order(np.array([0, 3]), 3)

def _scene(seed: int, k: int, n_edges: int, snap: float | None):
    """A source [x_lo, x_hi] on the x axis (per row: three source pieces), k targets above
    it and n_edges walls, some of them sharing target endpoints; coordinates snapped to a
    grid of ``snap`` (ties and collinear points) when given."""
    rng = np.random.default_rng(seed)

    def pts(n, lo=-2.0, hi=6.0):
        p = np.column_stack([rng.uniform(lo, hi, n), rng.uniform(0.0, 5.0, n)])
        return np.round(p / snap) * snap if snap else p

    cuts = np.sort(rng.choice(np.arange(0.0, 4.01, 0.5), 4, replace=False))
    piece = rng.integers(0, 3, k)
    x_lo, x_hi = cuts[piece], cuts[piece + 1]
    order = np.argsort(piece, kind="stable")          # rows come source by source
    x_lo, x_hi = x_lo[order], x_hi[order]
    j0 = pts(k)
    j1 = j0 + rng.normal(0.0, 1.0, (k, 2))            # targets of every length and slope
    j1[:, 1] = np.abs(j1[:, 1])
    if snap:
        j1 = np.round(j1 / snap) * snap
    j1[(j1 == j0).all(axis=1), 0] += 0.5               # no zero-length targets
    j0[:, 1] += 0.05
    j1[:, 1] += 0.05
    A = pts(n_edges)
    B = A + rng.normal(0.0, 0.15, (n_edges, 2))      # short walls: some targets stay clear
    if snap:
        B = np.round(B / snap) * snap
    B[(B == A).all(axis=1), 0] += 0.25                 # nor walls
    share = rng.random(n_edges) < 0.2                 # walls ending on a target's end
    A[share] = j0[rng.integers(0, k, share.sum())]
    for c in np.flatnonzero(rng.random(n_edges - 1) < 0.3) + 1:
        A[c] = B[c - 1]                               # chains: a wall starts where one ends
        if rng.random() < 0.3:
            A[c, 1] += 0.5                            # or just above it
        B[c] = A[c] + rng.normal(0.0, 0.15, 2)
        if snap:
            B[c] = np.round(B[c] / snap) * snap
        if (B[c] == A[c]).all():
            B[c, 0] += 0.25
    own = rng.integers(-1, n_edges, k)
    allowed = rng.random((k, n_edges)) < 0.9
    W = np.vstack([A, B, pts(20)])
    return x_lo, x_hi, j0, j1, A, B, own, allowed, W


SCENES = [(s, k, e, snap) for s, (k, e, snap) in enumerate(
    [(40, 30, None), (60, 10, 0.5), (200, 60, 0.25), (300, 200, None), (80, 40, 1.0),
     (400, 100, 0.125)])]


def _both(monkeypatch, fn, *args, **kw):
    """fn's answer with the compiled loops, then without them."""
    return switched_off(monkeypatch, _native, "AVAILABLE", fn, *args, **kw)


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).view(np.int64)


@needs_native
@pytest.mark.parametrize("seed, axis_aligned", [(0, False), (1, True), (2, True), (3, False)])
def test_front_rows_match_the_numpy_steps(seed, axis_aligned):
    """_arcs_from's first steps (frame, clip to s's line, the facing test) compiled and in
    numpy: the same kept rows and the same bits, signs of zeros included, on targets that
    cross s's line, end on it or lie along it, in batches of every size down to one row."""
    rng = np.random.default_rng(seed)
    n = 400
    if axis_aligned:   # a frame whose products cancel exactly: zeros and their signs
        o = np.array([1.0, 2.0])
        t = np.array([-1.0, 0.0]) if seed == 1 else np.array([0.0, 1.0])
    else:
        o = rng.normal(size=2)
        ang = rng.uniform(0, 2 * np.pi)
        t = np.array([np.cos(ang), np.sin(ang)])
    nrm = np.array([-t[1], t[0]])
    snap = 0.25 if axis_aligned else None
    P0 = o + rng.uniform(-3, 3, (n, 2))
    P1 = P0 + rng.normal(0.0, 1.5, (n, 2))
    if snap:
        P0, P1 = np.round(P0 / snap) * snap, np.round(P1 / snap) * snap
    on = rng.random(n) < 0.2                      # end points on s's line
    P1[on] = o + t * np.round(rng.uniform(-3, 3, on.sum()))[:, None]
    x_lo = np.repeat([0.0, 0.5, 1.25], [150, 150, 100])
    x_hi = x_lo + 0.5
    t_edge = rng.integers(0, 5, n)
    tol = 1e-9
    rows_cut = 0
    for a, b in [(0, n), (7, 8), (8, 40), (40, 41), (100, 400)]:
        got = _native.front_rows(P0[a:b], P1[a:b], o, t, nrm, x_lo[a:b], x_hi[a:b],
                                 t_edge[a:b], 2, tol)
        want = saf._front_numpy(P0[a:b], P1[a:b], o, t, nrm, x_lo[a:b], x_hi[a:b],
                                t_edge[a:b], 2, tol)
        assert np.array_equal(got[0], want[0])
        for g, w in zip(got[1:], want[1:], strict=True):
            assert np.array_equal(_bits(g), _bits(w))
        if a == 0:
            J = saf._local(o, t, nrm, P0)
            rows_cut = int(((J[:, 1] < 0) & (saf._local(o, t, nrm, P1)[:, 1] > 0)).sum())
            assert 20 < len(got[0]) < n and (got[1][:, 1] == 0).any()
    assert rows_cut > 10                          # the clip was exercised


@needs_native
def test_beam_boxes_match_the_numpy_boxes():
    """The compiled beam boxes are transition._beam_boxes' bit for bit, on random beams with
    repeated corners (zero sides), reflex and straight corners and thin ones (pruned and
    unpruned boxes both occur)."""
    from synth.transition import _MIN_HALF_SINE, _MIN_SIDE_TOLS, Frame, _beam_boxes

    rng = np.random.default_rng(9)
    K, tol = 4000, 1e-9
    quad = rng.uniform(-5, 5, (K, 4, 2))
    quad[::7, 1] = quad[::7, 0]                                  # a zero side
    quad[1::7, 2] = 0.5 * (quad[1::7, 1] + quad[1::7, 3])        # a straight corner
    quad[2::7, 3] = quad[2::7, 0] + 1e-12                        # a tiny side
    ang = rng.uniform(0, 2 * np.pi, K)
    t = np.stack([np.cos(ang), np.sin(ang)], 1)
    f = Frame(rng.uniform(-50, 50, (K, 2)), t, np.stack([-t[:, 1], t[:, 0]], 1))
    live = np.flatnonzero(rng.random(K) < 0.8)
    want = np.hstack(_beam_boxes(f, quad, live, tol))
    geo = np.concatenate([quad[live].reshape(-1, 8), np.zeros((len(live), 4)),
                          f.origin[live], f.tangent[live], f.normal[live]], axis=1)
    got = _native.beam_boxes(geo, tol, _MIN_SIDE_TOLS, _MIN_HALF_SINE)
    assert np.array_equal(got, want)
    finite = np.isfinite(want[:, 0])
    assert 100 < finite.sum() < len(live) - 100                  # pruned and unpruned


@needs_native
@pytest.mark.parametrize("name", ["two_holes", "office"])
def test_pair_sides_match_the_ring_arithmetic(name):
    """The compiled sides of (target, vertex) pairs are safety._sides_of's, for sources on
    every ring and pairs within and across rings (both sides and free ones occur)."""
    env = load_environment(name)
    rng = np.random.default_rng(5)
    got_kinds = set()
    for e_s in rng.choice(env.n_edges, min(12, env.n_edges), replace=False).tolist():
        k, n = 30, 200
        tedge = rng.integers(0, env.n_edges, k)
        vsel = rng.permutation(len(env.vertices))[:50]
        r = np.sort(rng.integers(0, k, n))
        c = rng.integers(0, len(vsel), n)
        right, left, free = saf._sides_of(env, e_s, tedge[r], vsel[c])
        want = np.where(right, 0, np.where(left, 1, 2))
        got = _native.pair_sides((r, c), tedge, vsel, env.edge_ring, env.ring_offsets, e_s)
        assert got.dtype == np.int8 and np.array_equal(got, want)
        got_kinds |= set(want.tolist())
    assert got_kinds == ({0, 1, 2} if len(env.ring_offsets) > 2 else {0, 1})


@needs_native
@pytest.mark.parametrize("seed, sizes", [(0, [5]), (1, [3, 0, 7, 1]), (2, [40, 2, 0, 0, 9])])
def test_near_edges_match_the_numpy_boxes(seed, sizes):
    """The edges that may block each source's tested rows, compiled and in numpy: the same
    union and the same per-row masks (None for one source), empty sources included."""
    rng = np.random.default_rng(seed)
    tt = np.concatenate([[0], np.cumsum(sizes)])
    k, ne = int(tt[-1]), 60
    tj0, tj1 = rng.uniform(-2, 6, (k, 2)), rng.uniform(-2, 6, (k, 2))
    xl = np.repeat(rng.uniform(0, 2, len(sizes)), sizes)
    xh = xl + 0.5
    ex0 = rng.uniform(-8, 8, ne)
    ex1 = ex0 + rng.uniform(0, 3, ne)
    ey0 = rng.uniform(-1, 8, ne)
    up = rng.random(ne) < 0.8
    m = 0.25
    got = _native.near_groups(tt, tj0, tj1, xl, xh, up, ex0, ex1, ey0, 3, m)
    want = saf._near_edges(tt, tj0, tj1, xl, xh, up, ex0, ex1, ey0, 3, m)
    assert np.array_equal(got[0], want[0]) and 0 < len(want[0]) < ne and 3 not in got[0]
    if len(sizes) == 1:
        assert got[1] is None and want[1] is None
    else:
        assert got[1].dtype == want[1].dtype and np.array_equal(got[1], want[1])
        assert not want[1].all()                   # some edges masked for some source


def test_frame_bits_do_not_depend_on_the_batch():
    """A row transformed alone, or at any place of a batch, gets the same bits (numpy's
    matmul rounds a single row otherwise than BLAS does a batch: _local pads it)."""
    rng = np.random.default_rng(5)
    P = rng.normal(0.0, 20.0, (64, 2))
    o, t = np.array([0.3, -1.7]), np.array([0.6, 0.8])
    nrm = np.array([-t[1], t[0]])
    whole = saf._local(o, t, nrm, P)
    for i in range(len(P)):
        assert np.array_equal(_bits(saf._local(o, t, nrm, P[i:i + 1])), _bits(whole[i:i + 1]))
    for a, b in [(0, 2), (3, 10), (17, 64)]:
        assert np.array_equal(_bits(saf._local(o, t, nrm, P[a:b])), _bits(whole[a:b]))


@needs_native
@pytest.mark.parametrize("seed, k, n_edges, snap", SCENES)
def test_blockers_match_the_numpy_cull_and_the_dense_rule(monkeypatch, seed, k, n_edges, snap):
    x_lo, x_hi, j0, j1, _A, _B, _own, _al, W = _scene(seed, k, n_edges, snap)
    tol = 1e-9
    got, want = _both(monkeypatch, saf._blocker_pairs, W, x_lo, x_hi, j0, j1, tol)
    dense = np.vstack([saf.blockers(W, x_lo[r], x_hi[r], j0[r:r + 1], j1[r:r + 1], tol)
                       for r in range(k)])
    for pairs in (got, want):                         # row-major, as np.nonzero orders them
        assert all(np.array_equal(p, d) for p, d in zip(pairs, np.nonzero(dense), strict=True))
    assert dense.any() and not dense.all()            # the scenes do have blockers


@needs_native
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_blockers_of_wall_pieces_share_walks_with_the_same_answers(seed):
    """Rows as the graph's passes make them: per source piece, runs of consecutive pieces of
    one wall (sharing ends, some clipped at the source's line), among vertices scattered and
    on the walls. The compiled cull's shared band walks (rows of one source and key) give the
    dense rule's pairs whatever the keys: the walls' ids, none, a key per row, random ones."""
    rng = np.random.default_rng(seed)
    W = np.column_stack([rng.uniform(-3, 7, 400), rng.uniform(0.0, 6.0, 400)])
    rows = []
    for x_lo, x_hi in ((0.0, 0.5), (0.5, 1.75), (1.75, 2.0)):
        for wall in range(12):
            a = rng.uniform([-3, -0.5], [7, 6])
            b = a + rng.normal(0.0, 3.0, 2)
            cuts = np.sort(np.concatenate([[0.0, 1.0], rng.random(rng.integers(1, 30))]))
            for u, v in zip(cuts[:-1], cuts[1:], strict=True):
                p, q = a + u * (b - a), a + v * (b - a)
                if max(p[1], q[1]) <= 0.01:
                    continue
                if min(p[1], q[1]) < 0.01:            # clipped at the source's line
                    w = (0.01 - p[1]) / (q[1] - p[1])
                    p, q = (p + w * (q - p), q) if p[1] < q[1] else (p, q + w * (p - q))
                rows.append((x_lo, x_hi, p, q, wall))
    x_lo, x_hi = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    j0, j1 = np.array([r[2] for r in rows]), np.array([r[3] for r in rows])
    walls = np.array([r[4] for r in rows])
    W = np.vstack([W, j0[::7] + 1e-3 * rng.normal(size=(len(j0[::7]), 2))])  # on the walls
    tol = 1e-9
    dense = np.vstack([saf.blockers(W, x_lo[r], x_hi[r], j0[r:r + 1], j1[r:r + 1], tol)
                       for r in range(len(rows))])
    want = np.nonzero(dense)
    bands = saf._bands(W, tol)
    for key in (walls, None, np.arange(len(rows)), rng.integers(0, 3, len(rows))):
        got = saf._blocker_pairs(W, x_lo, x_hi, j0, j1, tol, bands, key=key)
        assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))
    assert len(rows) > 300 and 100 < len(want[0]) < dense.size // 4


@needs_native
@pytest.mark.parametrize("seed, k, n_edges, snap", SCENES)
@pytest.mark.parametrize("masked", [False, True])
def test_sides_crossed_match_the_bins_and_the_dense_test(monkeypatch, seed, k, n_edges, snap,
                                                         masked):
    x_lo, x_hi, j0, j1, A, B, own, allowed, _W = _scene(seed, k, n_edges, snap)
    al = allowed if masked else None
    tol = 1e-9
    got, want = _both(monkeypatch, vis._sides_crossed, A, B, own, x_lo, x_hi, j0, j1, tol, al)
    dense = vis._sides_crossed_dense(A, B, own, x_lo, x_hi, j0, j1, tol, al)
    for g, w, d in zip(got, want, dense, strict=True):
        assert np.array_equal(g, w) and np.array_equal(g, d)
    blocked, clear = got
    assert blocked.any() and (~blocked & ~clear).sum() + clear.sum() > 0


@needs_native
@pytest.mark.parametrize("seed, k, n_edges, snap", SCENES)
def test_separation_matches_the_numpy_test(monkeypatch, seed, k, n_edges, snap):
    x_lo, x_hi, j0, j1, A, B, own, allowed, _W = _scene(seed, k, n_edges, snap)
    for al in (None, allowed):
        got, want = _both(monkeypatch, vis._separated, A, B, own, x_lo, x_hi, j0, j1, 1e-9, al)
        assert np.array_equal(got, want)
    assert got.any()


@needs_native
@pytest.mark.parametrize("seed, k, n_edges, snap", SCENES)
@pytest.mark.parametrize("fg", [(0.5, 0.5), (0.0, 1.0)])
def test_sightlines_match_the_dense_test(monkeypatch, seed, k, n_edges, snap, fg):
    x_lo, x_hi, j0, j1, A, B, own, allowed, _W = _scene(seed, k, max(4, n_edges // 10), snap)
    tol = 1e-9
    for al in (None, allowed[:, : len(A)]):
        got, want = _both(monkeypatch, vis._sightline_clear, A, B, own % len(A), x_lo, x_hi,
                          j0, j1, tol, *fg, al)
        dense = vis._sightline_clear_dense(A, B, own % len(A), x_lo, x_hi, j0, j1, tol, *fg, al)
        assert np.array_equal(got, want) and np.array_equal(got, dense)
    assert got.any() and not got.all()


@needs_native
@pytest.mark.parametrize("seed, k, n_edges, snap", SCENES)
def test_sampled_visibility_matches_the_numpy_test(monkeypatch, seed, k, n_edges, snap):
    x_lo, x_hi, j0, j1, A, B, own, allowed, W = _scene(seed, k, n_edges, snap)
    tol = 1e-9
    inh = saf._blocker_pairs(W, x_lo, x_hi, j0, j1, tol)
    for al in (None, allowed):
        got, want = _both(monkeypatch, vis._visibility_sampled, W, A, B, own, j0, j1, inh,
                          x_lo, x_hi, tol, al)
        assert np.array_equal(got, want)
        assert want.any() and not want.all()          # the scenes do hide some targets


@needs_native
@pytest.mark.parametrize("seed, k, n_edges, snap", SCENES)
def test_relevant_edges_match_the_numpy_mask(monkeypatch, seed, k, n_edges, snap):
    x_lo, x_hi, j0, j1, A, B, own, allowed, _W = _scene(seed, k, n_edges, snap)
    for al in (None, allowed):
        got, want = _both(monkeypatch, vis._relevant_edges, A, B, own, x_lo, x_hi, j0, j1,
                          1e-9, al)
        for g, w in zip(got, want, strict=True):
            assert g.shape == w.shape and np.array_equal(g, w)
    ok = got[2]
    assert ok.any() and (ok.sum(axis=1) < n_edges).all()   # some kept, some dropped per row
    # The rows' kept edges as CSR (the sampled test's form) are the mask's nonzeros, also
    # when they outnumber the first guess at their count (a retry).
    for al in (None, allowed):
        mask = _native.relevant_edges(A, B, own, x_lo, x_hi, j0, j1, 1e-9, al)
        r, c = np.nonzero(mask)
        ptr, ids = _native.relevant_edges(A, B, own, x_lo, x_hi, j0, j1, 1e-9, al, csr=True)
        assert np.array_equal(ids, c)
        assert np.array_equal(ptr, np.concatenate([[0], np.cumsum(mask.sum(axis=1))]))
    # Both kinds of rows (the loop computes each row's convexity; numpy's _convex above).
    assert 0 < vis._convex(x_lo, x_hi, np.zeros(k), j0, j1).sum() < k


@needs_native
@pytest.mark.parametrize("seed", [0, 1])
def test_relevant_edges_of_wall_chains_match_the_numpy_mask(monkeypatch, seed):
    """Walls as maps have them: long chains of short edges (the compiled loop drops whole
    runs of consecutive edges lying beyond one line of a row), with targets and sources
    through the chains' own vertices, so that edge ends lie on the lines: numpy's mask."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, 0.15, (600, 2)) + [0.05, 0.0]
    P = np.cumsum(steps, axis=0) + [-4.0, 0.3]
    P[:, 1] = np.abs(P[:, 1] - 0.3) + 0.3          # above the source's line
    A, B = P[:-1], P[1:]
    k = 400
    first = rng.integers(0, len(P) - 1, k)
    pick = np.column_stack([first, np.minimum(first + rng.integers(1, 20, k), len(P) - 1)])
    j0, j1 = P[pick[:, 0]], P[pick[:, 1]]                # pieces of the chain, short or long
    x_lo = np.round((j0[:, 0] + rng.normal(0.0, 2.0, k)) / 0.5) * 0.5
    x_hi = x_lo + rng.choice([0.25, 0.5, 1.0], k)
    on_line = rng.random(k) < 0.2                  # sources under a chain vertex
    x_lo[on_line] = P[pick[on_line, 0], 0]
    own = np.where(rng.random(k) < 0.5, np.minimum(pick[:, 0], len(A) - 1), -1)
    for al in (None, rng.random((k, len(A))) < 0.9):
        got, want = _both(monkeypatch, vis._relevant_edges, A, B, own, x_lo, x_hi, j0, j1,
                          1e-9, al)
        for g, w in zip(got, want, strict=True):
            assert g.shape == w.shape and np.array_equal(g, w)
        mask = _native.relevant_edges(A, B, own, x_lo, x_hi, j0, j1, 1e-9, al)
        ptr, ids = _native.relevant_edges(A, B, own, x_lo, x_hi, j0, j1, 1e-9, al, csr=True)
        assert np.array_equal(ids, np.nonzero(mask)[1])
        kept = mask.sum(axis=1)
        assert (kept > 0).mean() > 0.5 and (kept < len(A) / 10).mean() > 0.2


@needs_native
def test_relevant_edges_as_csr_past_the_first_capacity():
    # One row (source [0, 4] under target (4, 5) -> (0, 5)) and 2,000 walls inside their
    # hull: more kept edges than the first guess (16 a row + 1024), so the call is retried.
    rng = np.random.default_rng(7)
    A = np.column_stack([rng.uniform(0.5, 3.5, 2000), rng.uniform(1.0, 4.0, 2000)])
    B = A + [0.01, 0.0]
    one = (np.array([0.0]), np.array([4.0]), np.array([[4.0, 5.0]]), np.array([[0.0, 5.0]]))
    own = np.array([-1])
    mask = _native.relevant_edges(A, B, own, *one, 1e-9, None)
    ptr, ids = _native.relevant_edges(A, B, own, *one, 1e-9, None, csr=True)
    assert mask.sum() == 2000 and np.array_equal(ptr, [0, 2000])
    assert np.array_equal(ids, np.arange(2000))

@needs_native
@pytest.mark.parametrize("name", ["two_rooms", "office"])
def test_facing_pairs_match_the_numpy_test(monkeypatch, name):
    from synth.visibility import candidate_pairs

    part = partition(load_environment(name))
    cand = candidate_pairs(part)
    got, want = _both(monkeypatch, _facing_upper, part, cand, part.env.tolerance)
    assert got.nnz > 0 and got.nnz == want.nnz
    assert np.array_equal(got.indptr, want.indptr)
    assert np.array_equal(got.indices, want.indices)


@needs_native
@pytest.mark.parametrize("name", model_names())
def test_model_graphs_are_the_same_with_and_without_the_loops(monkeypatch, name):
    env = load_environment(name)

    def arrays():
        d: dict = {}
        _bounce_graph(env, timings=None, workers=1, sweep=True, arrays_out=d)
        return d

    got, want = _both(monkeypatch, arrays)
    for key in want:
        assert got[key].dtype == want[key].dtype and np.array_equal(got[key], want[key]), key


def test_small_pages_restores_numpy_setting():
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:
        pytest.skip("numpy without the huge-page switch")
    before = _set_madvise_hugepage(True)
    try:
        with small_pages():
            inside = _set_madvise_hugepage(False)    # reads the setting (and keeps it)
        after = _set_madvise_hugepage(True)
        assert inside is False and after is True
    finally:
        _set_madvise_hugepage(before)


def test_builds_pause_the_garbage_collector_and_restore_it():
    import gc

    from synth.graph import _no_collector
    env = load_environment("two_rooms")
    was = gc.isenabled()
    try:
        for state in (True, False):
            (gc.enable if state else gc.disable)()
            with _no_collector():
                assert not gc.isenabled()
            assert gc.isenabled() is state
            G = _bounce_graph(env, timings=None, workers=1, sweep=True)   # the build's block
            assert gc.isenabled() is state and G.number_of_edges() > 0
    finally:
        (gc.enable if was else gc.disable)()


def _grid_of_pillars() -> Environment:
    """A 12 x 12 room, notched from above, with nine square pillars on a grid: many vertices
    in line with each other (equal r among free blockers, as on pixel maps), blockers of
    other rings and, around the notch, of the room's own."""
    holes = [[[x, y], [x, y + 1], [x + 1, y + 1], [x + 1, y]]
             for x in (2, 5, 9) for y in (2, 5, 9)]
    outer = [[0, 0], [12, 0], [12, 12], [8, 12], [8, 7], [7, 7], [7, 12], [0, 12]]
    return Environment(outer, holes=holes, name="pillars")


@needs_native
@pytest.mark.parametrize("name", ["pillars", "office_walls", "two_holes"])
def test_candidates_match_the_numpy_code_from_every_source(monkeypatch, name):
    """Every source segment's targets and candidate intervals, with the compiled candidate
    loop and with the numpy code: the same, bit for bit, in the same order (the graph alone
    would hide candidates that certification drops)."""
    env = _grid_of_pillars() if name == "pillars" else load_environment(name)
    part = partition(env)
    e, u0 = part.seg_edge, part.seg_offset
    u1 = u0 + part.seg_length
    n_cand = n_multi = 0
    for i in range(part.n_segments):
        got, want = _both(monkeypatch, saf._arcs_from, env, int(e[i]), float(u0[i]),
                          float(u1[i]), e, u0, u1)
        assert np.array_equal(got[0], want[0])
        for g, w in zip(got[1], want[1], strict=True):
            assert g.dtype == w.dtype and np.array_equal(g, w)
        n_cand += len(want[1][0])
        n_multi += int((np.bincount(want[1][0]) > 1).sum()) if len(want[1][0]) else 0
    assert n_cand > 100 and n_multi > 5            # free blockers add candidates here


@needs_native
@pytest.mark.parametrize("name", ["two_holes", "office", "pillars", "star"])
def test_beam_blockers_match_the_numpy_pass(monkeypatch, name):
    """Random beams with random witnesses (any vertex, any edge and side, the beam's own
    target edge, none) through the beam test's blocker pass, compiled and in numpy: the
    same answers; and the witnesses each returns, given back with narrower actions (the
    certification's retries), the same answers again. Each failed row has a witness."""
    from test_certify_batched import _random_beams, _random_witnesses

    from synth.generate import random_star
    from synth.transition import _beam_test, beam_is_safe

    env = {"pillars": _grid_of_pillars,
           "star": lambda: random_star(40, seed=5, irregularity=0.5, spikiness=0.4)}.get(
        name, lambda: load_environment(name))()
    rng = np.random.default_rng(3)
    src, dst, lo, hi = _random_beams(env, rng, 20000)
    wit = _random_witnesses(env, rng, dst)
    (got, back), (want, back_np) = _both(monkeypatch, _beam_test, env, src, dst, lo, hi,
                                         witness=wit)
    assert np.array_equal(got, want)
    narrow = [_beam_test(env, src, dst, lo + 1e-4, hi - 1e-4, witness=b)[0]
              for b in (back, back_np)]
    assert np.array_equal(narrow[0], narrow[1])
    corners = beam_is_safe(env, src, dst, lo, hi, blockers=False)
    failed = corners & ~want
    assert want.sum() > 50 and failed.sum() > 20                # blockers decided some
    assert (back[failed] >= 0).all() and (back_np[failed] >= 0).all()


def test_beam_grid_cells_hold_every_box_they_meet():
    """The blocker pass's grid (:func:`synth.transition._beam_grid`): for random boxes, the
    vertices and edges filed in the cells the compiled pass visits (the same clamped floor
    expression, here in numpy) include every vertex inside the box and every edge whose box
    meets it, for coarse and fine grids and with long edges filed as big."""
    from synth import transition as tr

    env = _grid_of_pillars()
    V = env.vertices
    S, E = env.edge_start, env.edge_end
    ebox = np.column_stack([np.minimum(S[:, 0], E[:, 0]), np.maximum(S[:, 0], E[:, 0]),
                            np.minimum(S[:, 1], E[:, 1]), np.maximum(S[:, 1], E[:, 1])])
    rng = np.random.default_rng(11)
    lo, hi = V.min(axis=0), V.max(axis=0)
    for per, big in ((0.3, 64), (2, 64), (50, 64), (0.5, 1)):
        old = tr._GRID_VERTICES, tr._GRID_BIG_CELLS
        tr._GRID_VERTICES, tr._GRID_BIG_CELLS = per, big
        try:
            g = tr._beam_grid(V, ebox)
        finally:
            tr._GRID_VERTICES, tr._GRID_BIG_CELLS = old
        (x0g, y0g, ix, iy), (gx, gy) = g["grid"], g["shape"]
        assert (np.diff(g["vptr"]) >= 0).all() and g["vptr"][-1] == len(V)
        if big == 1:
            assert len(g["big"]) > 0
        for _ in range(300):
            a = rng.uniform(lo - 1, hi + 1, size=(2, 2))
            if rng.random() < 0.2:                       # boxes on vertices' coordinates
                a[0] = V[rng.integers(len(V))]
            bx0, bx1 = np.sort(a[:, 0])
            by0, by1 = np.sort(a[:, 1])
            cx = np.clip(np.floor((np.array([bx0, bx1]) - x0g) * ix), 0, gx - 1).astype(int)
            cy = np.clip(np.floor((np.array([by0, by1]) - y0g) * iy), 0, gy - 1).astype(int)
            cells = [y * gx + x for y in range(cy[0], cy[1] + 1)
                     for x in range(cx[0], cx[1] + 1)]
            vs = {int(v) for c in cells for v in g["vids"][g["vptr"][c]:g["vptr"][c + 1]]}
            es = {int(e) for c in cells for e in g["eids"][g["eptr"][c]:g["eptr"][c + 1]]}
            es |= set(g["big"].tolist())
            inside = np.flatnonzero((V[:, 0] >= bx0) & (V[:, 0] <= bx1) & (V[:, 1] >= by0)
                                    & (V[:, 1] <= by1))
            meets = np.flatnonzero((ebox[:, 1] >= bx0) & (ebox[:, 0] <= bx1)
                                   & (ebox[:, 3] >= by0) & (ebox[:, 2] <= by1))
            assert set(inside.tolist()) <= vs and set(meets.tolist()) <= es


@needs_native
@pytest.mark.parametrize("per, big", [(0.3, 64), (50, 64), (0.5, 1)])
def test_beam_blockers_answers_do_not_depend_on_the_grid(monkeypatch, per, big):
    """The compiled blocker pass on grids from very fine to one cell, and with every edge
    that spans two cells filed as big, gives the numpy pass's answers."""
    from test_certify_batched import _random_beams, _random_witnesses

    from synth import transition as tr

    env = _grid_of_pillars()
    rng = np.random.default_rng(5)
    src, dst, lo, hi = _random_beams(env, rng, 20000)
    wit = _random_witnesses(env, rng, dst)
    monkeypatch.setattr(tr, "_GRID_VERTICES", per)
    monkeypatch.setattr(tr, "_GRID_BIG_CELLS", big)
    monkeypatch.setattr(tr, "_LAST_TABLES", [None])
    (got, _b), (want, _w) = _both(monkeypatch, tr._beam_test, env, src, dst, lo, hi,
                                  witness=wit)
    assert np.array_equal(got, want)
    assert want.sum() > 50 and (~want).sum() > 50


@needs_native
@pytest.mark.parametrize("objective", ["bottleneck", "sum"])
def test_plan_layers_match_the_numpy_layers(monkeypatch, objective):
    """synth.navigate._layers over random blocks of arcs (widths on a coarse grid: many ties,
    which the smallest arc id must break; unreachable nodes; two blocks, as graph and query
    rows come), compiled and in numpy: the same values and parents, bit for bit."""
    from synth import navigate as nav

    rng = np.random.default_rng(4)
    n, k = 300, 8
    blocks = []
    first = 0
    for n_arcs in (3000, 400):
        u = rng.integers(0, n - 20, n_arcs)                  # the last 20 nodes: no arcs out
        v = rng.integers(0, n - 10, n_arcs)                  # ... and 10 never reached
        lo = np.round(rng.uniform(0.0, 1.0, n_arcs), 1)
        hi = lo + np.round(rng.uniform(0.1, 1.0, n_arcs), 1)
        blocks.append(nav._Block.make(u, v, lo, hi, first, n))
        first += n_arcs
    combine, init = (nav._bottleneck, np.inf) if objective == "bottleneck" else (nav._sum, 0.0)
    (val, par), (val_np, par_np) = _both(monkeypatch, nav._layers, blocks, n, 0, k, combine,
                                         init)
    assert np.array_equal(val, val_np) and np.array_equal(par, par_np)
    assert np.isfinite(val[k]).sum() > 100 and (par[k] == -1).sum() >= 10
    ties = [int((blocks[0].width == w).sum()) for w in np.unique(blocks[0].width)]
    assert max(ties) > 100                                   # ties are the rule here


@needs_native
def test_clipped_blocks_match_the_numpy_clip(monkeypatch):
    """synth.navigate._Block.clip, compiled and in numpy: the same arcs kept, in order, with
    the same intervals and widths, bit for bit (intervals inside, across and outside the
    cut, touching it, and NaN bounds)."""
    from synth import navigate as nav

    rng = np.random.default_rng(6)
    n_arcs, n = 5000, 200
    lo = rng.choice([0.0, 0.05, 0.1, 0.3, 1.0, 3.0, np.nan], n_arcs)
    hi = lo + rng.choice([0.0, 0.02, 0.05, 0.5, 2.0, np.nan], n_arcs)
    blk = nav._Block.make(rng.integers(0, n, n_arcs), rng.integers(0, n, n_arcs), lo, hi, 7,
                          n)
    got, want = _both(monkeypatch, blk.clip, 0.05, n)
    for name in ("u", "v", "lo", "hi", "width", "ids", "offsets"):
        g, w = getattr(got, name), getattr(want, name)
        assert g.dtype == w.dtype and np.array_equal(g, w), name
    assert 0 < len(want.u) < n_arcs and (want.lo == 0.05).any()


def _ray_scene(seed: int, n_rays: int, snap: float):
    """Segments on a lattice (collinear runs, shared and dangling ends) and rays among them:
    from vertices and lattice points, many aimed exactly at vertices (the float filter
    cannot certify their sides) and some from far outside the box."""
    rng = np.random.default_rng(seed)
    ring = np.round(np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 41)[:-1]),
                                     np.sin(np.linspace(0, 2 * np.pi, 41)[:-1])])
                    * rng.uniform(3, 5, (40, 1)) / snap) * snap
    loose = np.round(rng.uniform(-2, 2, (30, 2)) / snap) * snap
    starts = np.vstack([ring, loose])
    ends = np.vstack([np.roll(ring, -1, axis=0), loose + np.round(rng.normal(0, 0.6, (30, 2))
                                                                 / snap) * snap])
    keep = (ends != starts).any(axis=1)
    starts, ends = starts[keep], ends[keep]
    verts = np.vstack([starts, ends])
    o = np.vstack([verts[rng.integers(0, len(verts), n_rays // 2)],
                   np.round(rng.uniform(-4, 4, (n_rays // 2, 2)) / snap) * snap])
    aim = verts[rng.integers(0, len(verts), n_rays)] - o
    d = np.where(rng.random((n_rays, 1)) < 0.6, aim, rng.normal(0, 1, (n_rays, 2)))
    far = rng.random(n_rays) < 0.05
    o[far] = o[far] * 20
    keep = (d != 0).any(axis=1)
    return starts, ends, o[keep], d[keep]


@needs_native
@pytest.mark.parametrize("seed, snap", [(0, 0.1), (1, 0.3), (2, 1e-3)])
def test_ray_walk_matches_the_numpy_walk(monkeypatch, seed, snap):
    from synth.raycast import _shoot

    starts, ends, o, d = _ray_scene(seed, 6000, snap)
    excl = np.random.default_rng(seed).integers(-1, len(starts), len(o))
    redone = []
    walk = _native.ray_walk

    def counted(*a, **k):
        redo = walk(*a, **k)
        redone.append((int(redo.sum()), len(redo)))
        return redo

    monkeypatch.setattr(_native, "ray_walk", counted)
    for tol in (1e-9, 0.05):
        for cells in (None, 4, 2000):
            got, want = _both(monkeypatch, _shoot, starts, ends, o, d, None, excl, tol, None,
                              cells=cells)
            for name in ("segment", "position", "distance", "point"):
                assert getattr(got, name).tobytes() == getattr(want, name).tobytes(), name
            assert (got.segment >= 0).sum() > len(o) // 2
    # Both paths ran: most rays in the compiled walk, some left to the exact decisions
    # (rays through collinear lattice points that are not dyadic).
    assert all(0 < k < n // 2 for k, n in redone)


def _sweep_inputs(env):
    part = partition(env)
    t = (part.seg_end - part.seg_start) / part.seg_length[:, None]
    o = 0.5 * (part.seg_start + part.seg_end)
    return o, t, np.asarray(part.seg_edge)


def _lattice_rooms():
    """Rooms on a unit lattice with aligned holes: many vertices collinear with the
    segment midpoints, so gaps are narrow and rays pass close to vertices."""
    from synth.generate import rooms_and_corridors

    holes = [[[x, y], [x + 1, y], [x + 1, y + 1], [x, y + 1]] for x in (2, 5, 8)
             for y in (2, 5)]
    return [Environment([[0, 0], [11, 0], [11, 8], [0, 8]], holes),
            rooms_and_corridors(5, seed=3)]


@needs_native
@pytest.mark.parametrize("lazy", [False, True])
@pytest.mark.parametrize("which", ["office", "two_holes", "lattice", "rooms"])
def test_sweep_gaps_match_the_numpy_sweep(monkeypatch, which, lazy):
    """The compiled gap loop finds numpy's edges, its rays given by numpy (lazy False) or
    made by the loop where it needs them (True: where libm's cos and sin are numpy's)."""
    if lazy and not _native.libm_trig():
        pytest.skip("numpy's cos and sin are not the C library's here")
    monkeypatch.setattr(_native, "_LIBM_TRIG", lazy)
    env = (load_environment(which) if which in ("office", "two_holes")
           else _lattice_rooms()[which == "rooms"])
    o, t, ex = _sweep_inputs(env)
    seen = []
    sweep = _native.sweep_gaps

    def counted(*a, **k):
        out = sweep(*a, **k)
        seen.append((int(out[3].sum()), len(out[3]), len(out[4])))
        return out

    monkeypatch.setattr(_native, "sweep_gaps", counted)
    got, want = _both(monkeypatch, vis.seen_edges, env, o, t, exclude=ex)
    assert got.nnz > 0 and (got != want).nnz == 0
    shot, gaps, _ = map(sum, zip(*seen, strict=True))
    assert shot < gaps / 2                            # most gaps inferred, not shot
    # The shots whose sides the float filter cannot certify go to the numpy shooter: with an
    # error bound 1e12 times too cautious there are many, and the answer stays the same.
    monkeypatch.setattr(vis, "_ERR", vis._ERR * 1e12)
    seen.clear()
    assert (vis.seen_edges(env, o, t, exclude=ex) != want).nnz == 0
    if which != "lattice":                            # (none come up on the lattice)
        assert sum(s[2] for s in seen) > 0


@needs_native
def test_trig_probe_tells_numpys_cos_and_sin_from_others(monkeypatch):
    """libm_trig answers whether numpy's cos and sin are the C library's (then the gap loop
    makes its rays itself); a cos or sin one ulp off on some angles is told apart."""
    monkeypatch.setattr(_native, "_LIBM_TRIG", None)
    here = _native.libm_trig()
    assert isinstance(here, bool) and _native._LIBM_TRIG is here
    if here:    # and on more angles than the probe's
        x = np.random.default_rng(7).uniform(-4.0, 4.0, 1 << 17)
        c, s = np.empty_like(x), np.empty_like(x)
        _native._LIB.libm_trig(*_native._pointers(len(x), x, c, s))
        assert np.array_equal(c, np.cos(x)) and np.array_equal(s, np.sin(x))
    cos = np.cos

    def off(x, *a, **k):                        # one ulp up on a few angles in [2, 2.001)
        y = cos(x, *a, **k)
        return np.where((x >= 2.0) & (x < 2.001), np.nextafter(y, np.inf), y)

    monkeypatch.setattr(np, "cos", off)
    monkeypatch.setattr(_native, "_LIBM_TRIG", None)
    assert _native.libm_trig() is False


def _numpy_gaps(knots: np.ndarray):
    """_sweep_block's gaps in numpy's knots (row-major): rows, columns, the knots each side."""
    f = np.flatnonzero((knots[:, 1:] - knots[:, :-1]) > 1e-13)
    r, c = f // (knots.shape[1] - 1), f % (knots.shape[1] - 1)
    return r, c, knots[r, c], knots[r, c + 1]


@needs_native
@pytest.mark.parametrize("which", ["office", "two_holes", "lattice", "rooms"])
def test_sweep_gaps_are_those_of_the_numpy_knots(which):
    """sweep_gaps_of: the gaps _sweep_block finds in _sweep_rows' knots (row-major), their
    two knots' bits, rho's bits, and an order that sorts the angles as the knots do."""
    env = (load_environment(which) if which in ("office", "two_holes")
           else _lattice_rooms()[which == "rooms"])
    o, t, _ = _sweep_inputs(env)
    V, tol = env.vertices, env.tolerance
    want, _, w_rho = vis._sweep_rows(V, o, t, tol, order=True)
    w_r, w_c, w_lo, w_hi = _numpy_gaps(want)
    r, c, lo, hi, order, rho = _native.sweep_gaps_of(V, o, t, tol)
    assert r.dtype == c.dtype == np.int64 and len(r) == len(w_r) > len(o)
    assert np.array_equal(r, w_r) and np.array_equal(c, w_c)
    assert np.array_equal(_bits(lo), _bits(w_lo)) and np.array_equal(_bits(hi), _bits(w_hi))
    assert np.array_equal(_bits(rho), _bits(w_rho))
    # order: each row a permutation of the vertices putting their angles in knot order, the
    # ties (the lattice's collinear vertices) in increasing vertex where numpy's argsort
    # leaves them as it likes.
    rel = V[None] - o[:, None]
    y = rel[..., 1] * t[:, None, 0] - rel[..., 0] * t[:, None, 1]
    ang = np.where(y > tol, np.arctan2(y, rel[..., 0] * t[:, None, 0]
                                       + rel[..., 1] * t[:, None, 1]), np.pi)
    assert np.array_equal(np.sort(order, axis=1), np.broadcast_to(np.arange(len(V)), order.shape))
    kv = np.take_along_axis(ang, order, axis=1)
    assert np.array_equal(_bits(kv), _bits(want[:, 1:-1]))
    tie = kv[:, 1:] == kv[:, :-1]
    assert (order[:, 1:][tie] > order[:, :-1][tie]).all()
    if which == "lattice":
        assert tie.sum() > len(o)                     # ties do come up


@needs_native
def test_sweep_gaps_keep_numpy_s_nan_order():
    # An infinite vertex (no environment has one) left of a point with a NaN angle
    # (arctan2(inf, inf - inf)): numpy sorts it after the pi's, and no gap touches it.
    V = np.array([[1.0, 1.0], [np.inf, np.inf], [-1.0, 1.0], [2.0, -1.0]])
    o, t = np.zeros((2, 2)), np.array([[0.6, -0.8], [0.0, 1.0]])
    with np.errstate(invalid="ignore"):
        r, c, lo, hi, order, rho = _native.sweep_gaps_of(V, o, t, 1e-9)
        want, w_order, w_rho = vis._sweep_rows(V, o, t, 1e-9, order=True)
    assert np.isnan(want[0, len(V)]) and order[0, -1] == 1 == w_order[0, -1]
    for g, w in zip((r, c, lo, hi), _numpy_gaps(want), strict=True):
        assert np.array_equal(g, w)
    assert np.isnan(rho).all() and np.isnan(w_rho).all()


@needs_native
def test_lower_slots_are_the_csc_transpose():
    from scipy import sparse

    rng = np.random.default_rng(5)
    for m, p in ((1, 0.0), (7, 0.5), (300, 0.05), (2000, 0.003)):
        up = sparse.random(m, m, density=p, format="csr", random_state=rng, dtype=bool)
        up.sort_indices()
        ptr, src, slot = _native.lower_slots(up.indptr, up.indices)
        csc = up.tocsc()
        csc.sort_indices()
        assert np.array_equal(ptr, csc.indptr) and np.array_equal(src, csc.indices)
        rows = np.repeat(np.arange(m), np.diff(up.indptr))
        assert np.array_equal(np.sort(slot), np.arange(up.nnz))      # a permutation
        assert np.array_equal(src[slot], rows)                       # into its row's place
        col_of = np.repeat(np.arange(m), np.diff(ptr))
        assert np.array_equal(col_of[slot], up.indices)              # in its column
    with pytest.raises(ValueError, match="outside"):
        _native.lower_slots(np.array([0, 1]), np.array([3], dtype=np.int32))


@needs_native
def test_pair_rows_match_the_numpy_renumbering(monkeypatch):
    rng = np.random.default_rng(9)
    for n, npairs in ((0, 0), (5, 0), (40, 300), (3000, 20000)):
        r = np.sort(rng.integers(0, max(n, 1), npairs))
        c = rng.integers(0, 50, npairs)
        for frac in (0.0, 0.3, 1.0):
            rows = np.flatnonzero(rng.random(n) < frac)
            got, want = _both(monkeypatch, vis._pair_rows, (r, c), rows, n)
            assert all(np.array_equal(g, w) and g.dtype == w.dtype
                       for g, w in zip(got, want, strict=True))
            assert frac == 0.0 or npairs == 0 or len(got[0]) > 0


@needs_native
def test_cached_memory_gives_sound_arrays():
    """Arrays from the allocator cache: zeros are zero on reused (dirty) blocks, contents
    survive resizing and other arrays' reuse, the handler is numpy's own again afterwards,
    and arrays made inside stay valid after it."""
    from numpy._core.multiarray import get_handler_name

    rng = np.random.default_rng(5)
    sizes = (rng.integers(1, 1 << 16, 300) * rng.choice([1, 4, 16], 300)).tolist()
    live: dict = {}
    with _native.cached_memory() as stats:
        assert get_handler_name() == "synth_cache"
        for n, size in enumerate(sizes):
            a = np.full(size, float(n))               # dirty every block it gets
            if n % 3 == 0:
                z = np.zeros(size)                    # often a reused block of a freed one
                assert not z.any()
                live[n] = (a, n)
            if n % 5 == 0 and live:
                k = next(iter(live))
                b, v = live.pop(k)
                assert (b == v).all()                 # not overwritten by later arrays
            if n % 7 == 0:
                c = np.arange(size, dtype=np.float64)
                c.resize(size * 3 // 2 + 1, refcheck=False)   # realloc, content kept
                assert (c[:size] == np.arange(size)).all() and not c[size:].any()
    assert get_handler_name() == "default_allocator"
    assert stats["hits"] > 50 and stats["misses"] > 0
    for b, v in live.values():
        assert (b == v).all()
    del live                                          # freed after the cache is gone


@needs_native
def test_cached_pages_serve_blocks_of_any_size():
    """Blocks of 1 MB and more are kept as pages: a freed block's pages serve a larger
    request (several freed blocks moved side by side) or a smaller one (a piece of one),
    and each live array keeps its own memory and contents. Zeros are zero on reused pages,
    resizing keeps the contents, and the bytes faulted in fresh stay near the live peak,
    not the bytes asked for."""
    mb = 1 << 17                                      # float64 elements in a MB
    live: list = []

    def check_apart():                                # no two live arrays share a byte
        spans = sorted((a.ctypes.data, a.ctypes.data + a.nbytes) for a, _v in live)
        assert all(e0 <= s1 for (_s0, e0), (s1, _e1) in zip(spans, spans[1:], strict=False))
        for a, v in live:
            assert (a == v).all()

    with _native.cached_memory() as stats:
        big = [np.full(40 * mb, float(k)) for k in range(3)]     # fresh mappings
        del big
        z = np.zeros(100 * mb)                        # three freed blocks' pages and fresh ones
        assert not z.any()
        live.append((z, 0.0))
        z[:] = 7.0
        live[-1] = (z, 7.0)
        for k in range(6):                            # pieces of one freed block
            a = np.full((k % 3 + 1) * 3 * mb, 10.0 + k)
            live.append((a, 10.0 + k))
        check_apart()
        del z, live[0]
        for k in range(4):                            # medium and large, reused pages
            a = np.zeros((5 + 20 * k) * mb)
            assert not a.any()
            a += 20.0 + k
            live.append((a, 20.0 + k))
        check_apart()
        c = np.arange(48 * mb, dtype=np.float64)
        c.resize(80 * mb, refcheck=False)             # realloc of a mapped block
        assert (c[: 48 * mb] == np.arange(48 * mb)).all() and not c[48 * mb :].any()
        del c
        asked = 3 * 40 + 100 + 36 + sum(5 + 20 * k for k in range(4)) + 48 + 80   # MB
        check_apart()
    assert stats["fresh"] < 0.75 * (asked << 20)
    check_apart()                                     # arrays outlive the cache
    live.clear()                                      # freed after the cache is gone


@needs_native
def test_graphs_are_the_same_with_the_allocator_cache(monkeypatch):
    env = load_environment("office")

    def arrays():
        d: dict = {}
        _bounce_graph(env, timings=None, workers=1, sweep=True, arrays_out=d)
        return d

    with monkeypatch.context() as mp:                  # numpy's own allocator
        mp.setattr(_native, "_MODULE", None)
        want = arrays()
    hits = []
    use = _native._MODULE.use_cache

    def counted(budget):
        hits.append(budget)
        return use(budget)

    monkeypatch.setattr(_native._MODULE, "use_cache", counted)
    got = arrays()                                    # every build uses the cache
    assert hits
    for key in want:
        assert got[key].dtype == want[key].dtype and np.array_equal(got[key], want[key]), key


@needs_native
@pytest.mark.parametrize("name", ["two_holes", "office", "star"])
def test_beam_corners_match_the_numpy_corners(monkeypatch, name):
    """The beam test's frames and corner rays, compiled and in numpy, on random beams
    (whole edges among them: corners shared with the target), with and without the
    blockers and at a clearance: the same answers, bit for bit."""
    from test_certify_batched import _random_beams

    from synth.generate import random_star
    from synth.transition import _beam_test

    env = (random_star(40, seed=5, irregularity=0.5, spikiness=0.4) if name == "star"
           else load_environment(name))
    rng = np.random.default_rng(8)
    src, dst, lo, hi = _random_beams(env, rng, 20000)
    lo[:50], hi[:50] = 0.0, np.pi                     # actions outside (0, pi) too
    # Whole edges into the next one, starting a third of the tolerance past the shared
    # corner (a degenerate corner), the lowest heading parallel to the target.
    from synth.environment import Piece
    from synth.transition import segment_frames

    k = np.arange(env.n_edges)
    n = env.edge_next[k]
    f = segment_frames(env.edge_start[k], env.edge_end[k])
    d = env.edge_end[n] - env.edge_start[n]
    par = np.arctan2((d * f.normal).sum(axis=1), (d * f.tangent).sum(axis=1))
    use = (par > 0.05) & (par < 3.0)
    k, n, par = k[use], n[use], par[use]
    src = Piece(np.concatenate([src[0], k]), np.concatenate([src[1], 0 * par]),
                np.concatenate([src[2], env.edge_length[k]]))
    dst = Piece(np.concatenate([dst[0], n]),
                np.concatenate([dst[1], 0 * par + env.tolerances.certify / 3]),
                np.concatenate([dst[2], env.edge_length[n]]))
    lo, hi = np.concatenate([lo, par]), np.concatenate([hi, par + 0.02])
    for e in (env, env.with_clearance(0.01 * env.scale)):
        for blockers in (False, True):
            with np.errstate(all="ignore"):           # numpy's tan(0) and the like
                (got, _), (want, _) = _both(monkeypatch, _beam_test, e, src, dst, lo, hi,
                                            blockers=blockers)
            assert got.tobytes() == want.tobytes()
            # Some beams of each kind (at 1 % clearance on the office only 10 with the
            # blockers: whole-edge sources send no beam into a reflex corner at their ends).
            assert 5 < want.sum() < len(want) - 10
