"""The graph's certification (synth.safety._certify) and its parts, fast path against the
implementation first written, bit for bit.

The reference is kept in two places: module flags that run the first code of the beam test
(``synth.transition._REFERENCE``: clearance tests on every row, blocker pairs from dense box
tests, every test on every pair) and of the clearance bounds' strip filter
(``synth.clearance._MATRIX_STRIP``), and here the certification loop and test 3's stretch
gathering as they were (:func:`_certify_reference`, :func:`_off_exclusions_reference`).
Inputs: the candidate arrays the bounce graph certifies on built-in models, corpus polygons
and random polygons, with and without a clearance, and random beams with random witnesses.
"""

from __future__ import annotations

import numpy as np
import pytest

import synth.clearance
import synth.graph
import synth.transition
from synth.environment import Piece
from synth.generate import random_star
from synth.graph import _bounce_graph
from synth.model_files import load_environment
from synth.safety import _certify
from synth.transition import _beam_test, _box_pairs, beam_is_safe


def _off_exclusions_reference(lo, hi, x0, x1, J, tdl, j, excl):
    """synth.clearance._off_exclusions as first written: the stretches gathered row by row
    from the dict (``excl`` may be the module's table, turned back into the dict)."""
    from synth.clearance import _heading

    if not isinstance(excl, dict):
        cnt, first, flat = excl
        excl = {e: flat[first[e]: first[e] + cnt[e]] for e in range(len(cnt))}
    lo, hi = lo.copy(), hi.copy()
    n = len(lo)
    counts = np.array([len(excl[int(e)]) for e in j], dtype=np.int64)
    live = (counts > 0) & (lo < hi)
    if not live.any():
        return lo, hi
    counts = np.where(live, counts, 0)
    row = np.repeat(np.arange(n), counts)
    ex = np.concatenate([excl[int(e)] for e, c in zip(j, counts, strict=True) if c]
                        ) if counts.sum() else np.zeros((0, 2))
    killed = np.zeros(n, dtype=bool)
    bound = {}
    for which, px, th in (("r", x1, lo.copy()), ("l", x0, hi.copy())):
        d0, d1 = np.cos(th), np.sin(th)
        den = d0 * tdl[:, 1] - d1 * tdl[:, 0]
        ok = np.abs(den) >= 1e-300
        r0, r1 = J[:, 0] - px, J[:, 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = (d1 * r0 - d0 * r1) / den
        ur = u[row]
        hit = ok[row] & (ex[:, 0] < ur) & (ur < ex[:, 1])
        got = np.full(n, -1, dtype=np.int64)
        got[row[hit][::-1]] = np.nonzero(hit)[0][::-1]
        has = got >= 0
        u2 = np.where(has, ex[np.maximum(got, 0), 1 if which == "r" else 0], 0.0)
        inf = has & ~np.isfinite(u2)
        u2 = np.where(inf, 0.0, u2)
        p = J + tdl * u2[:, None]
        h = _heading(px, p[:, 0], p[:, 1])
        bound[which] = (has & ~inf & ~killed, h, p[:, 1])
        killed |= inf
    m, h, _ = bound["r"]
    lo = np.where(m, np.maximum(lo, h), lo)
    m, h, py = bound["l"]
    hi = np.where(m, np.minimum(hi, np.where(py > 0, h, 0.0)), hi)
    lo = np.where(killed, np.pi, lo)
    hi = np.where(killed, 0.0, hi)
    return lo, hi


def _certify_reference(env, se, sx0, sx1, te, tu0, tu1, c_lo, c_hi, corners_only=None,
                       whole_segments=False):
    """synth.safety._certify as first written: batches of 2048 rows, no witnesses (run
    with the reference flags set)."""
    lo0 = np.arctan2(1.0, c_lo)
    hi0 = np.arctan2(1.0, c_hi)
    D = env.clearance
    if D > 0:
        if whole_segments:
            sx0, sx1 = sx0 + D, sx1 - D
        lo0, hi0 = synth.clearance.clearance_bounds(env, se, sx0, sx1, te, tu0, tu1, lo0,
                                                    hi0, D)
        hi0 = np.where(sx0 < sx1, hi0, lo0)
    tols = env.tolerances
    lo = lo0 + tols.rounding
    hi = hi0 - tols.rounding
    cert = np.zeros(len(lo), dtype=bool)
    for margin in tols.margins:
        todo = np.nonzero(~cert & (hi0 - lo0 > 2 * margin))[0]
        lo[todo] = lo0[todo] + margin
        hi[todo] = hi0[todo] - margin
        light = np.zeros(len(lo), dtype=bool) if corners_only is None else corners_only
        for mask, full in ((light, False), (~light, True)):
            sel = todo[mask[todo]]
            for c0 in range(0, len(sel), 2048):
                sl = sel[c0: c0 + 2048]
                cert[sl] = beam_is_safe(env, Piece(se[sl], sx0[sl], sx1[sl]),
                                        Piece(te[sl], tu0[sl], tu1[sl]), lo[sl], hi[sl],
                                        blockers=full)
    return lo, hi, cert


def _graph_candidates(env):
    """The arguments the bounce graph's build passes to _certify."""
    got = []

    def record(*args, **kw):
        got.append((args, kw))
        return _certify(*args, **kw)

    orig = synth.graph._certify
    synth.graph._certify = record
    try:
        _bounce_graph(env, timings=None, workers=1, sweep=True)
    finally:
        synth.graph._certify = orig
    assert len(got) == 1
    return got[0]


def _assert_certify_equal(monkeypatch, env):
    """_certify's (lo, hi, cert) equal the reference's on the graph's candidates, at the
    environment's clearance; returns how many candidates and certified ones there were."""
    args, kw = _graph_candidates(env)
    got = _certify(*args, **kw)
    with monkeypatch.context() as m:
        m.setattr(synth.transition, "_REFERENCE", True)
        m.setattr(synth.clearance, "_MATRIX_STRIP", True)
        m.setattr(synth.clearance, "_off_exclusions", _off_exclusions_reference)
        want = _certify_reference(*args, **kw)
    # Every caller keeps the certified rows only; the others' bounds mean nothing (a source
    # shorter than 2 D is not even bounded).
    assert np.array_equal(got[2], want[2])
    for a, b in zip(got[:2], want[:2], strict=True):
        assert np.array_equal(a[want[2]], b[want[2]])
    return len(want[2]), int(want[2].sum())


def _with_clearances(env):
    return (env, env.with_clearance(0.01 * env.scale))


@pytest.mark.parametrize("name", ["office", "two_holes", "simple_bit", "comb", "doorway"])
def test_graph_certification_equals_the_reference_on_models(monkeypatch, name):
    seen = []
    for env in _with_clearances(load_environment(name)):
        seen.append(_assert_certify_equal(monkeypatch, env))
    (n0, c0), (n1, c1) = seen
    print(name, seen)
    assert n0 > 20 and 0 < c1 < c0                   # the clearance decides some


def test_graph_certification_equals_the_reference_on_corpus(monkeypatch, reference_dir):
    names = ["map_office", "map_two_holes", "map_orthogonal_env_holes",
             "rand_star_scaled_n40_irr0.25_spk0.3_seed0"]
    for name in names:
        env = load_environment(reference_dir / "models" / f"{name}.json")
        for e in _with_clearances(env):
            n, c = _assert_certify_equal(monkeypatch, e)
            assert n > 20 and c > 0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_graph_certification_equals_the_reference_on_random_polygons(monkeypatch, seed):
    env = random_star(30, seed=seed, irregularity=0.5, spikiness=0.4)
    for e in _with_clearances(env):
        n, c = _assert_certify_equal(monkeypatch, e)
        assert n > 20 and c > 0


def _random_beams(env, rng, K):
    i = rng.integers(0, env.n_edges, K)
    j = rng.integers(0, env.n_edges, K)
    Li, Lj = env.edge_length[i], env.edge_length[j]
    xa, xb = np.sort(rng.uniform(0, 1, (2, K)), axis=0) * Li
    ua, ub = np.sort(rng.uniform(0, 1, (2, K)), axis=0) * Lj
    whole = rng.random(K) < 0.3            # whole edges: beams sharing a corner included
    xa, xb = np.where(whole, 0.0, xa), np.where(whole, Li, xb)
    ua, ub = np.where(whole, 0.0, ua), np.where(whole, Lj, ub)
    lo = rng.uniform(0.01, 3.1, K)
    hi = np.minimum(lo + rng.exponential(0.05, K), 3.13)
    return Piece(i, xa, xb), Piece(j, ua, ub), lo, hi


def _random_witnesses(env, rng, dst):
    """A witness per beam: any vertex, any edge and side, none (-1), and for a tenth of the
    beams a side of their own target edge."""
    K, nv = len(dst[0]), len(env.vertices)
    wit = rng.integers(-1, nv + 2 * env.n_edges, K)
    own = rng.random(K) < 0.1
    wit[own] = nv + 2 * dst[0][own] + rng.integers(0, 2, own.sum())
    return wit


@pytest.mark.parametrize("name", ["two_rooms", "two_holes", "office", "star"])
def test_beam_test_with_witnesses_equals_the_reference(monkeypatch, name):
    """Random beams, each with a random witness (any vertex, any edge and side, the beam's
    own edges, none): the answers are the reference's; and the witnesses the test returns,
    given back with narrower actions (the certification's retries), too."""
    env = (random_star(40, seed=5, irregularity=0.5, spikiness=0.4) if name == "star"
           else load_environment(name))
    rng = np.random.default_rng(11)
    K = 20000
    src, dst, lo, hi = _random_beams(env, rng, K)
    wit = _random_witnesses(env, rng, dst)
    with monkeypatch.context() as m:
        m.setattr(synth.transition, "_REFERENCE", True)
        want = beam_is_safe(env, src, dst, lo, hi)
        narrow = beam_is_safe(env, src, dst, lo + 1e-4, hi - 1e-4)
    got, back = _beam_test(env, src, dst, lo, hi, witness=wit)
    assert np.array_equal(got, want)
    assert np.array_equal(beam_is_safe(env, src, dst, lo, hi), want)
    assert np.array_equal(_beam_test(env, src, dst, lo + 1e-4, hi - 1e-4, witness=back)[0],
                          narrow)
    corners = beam_is_safe(env, src, dst, lo, hi, blockers=False)
    assert want.sum() > 50 and (corners & ~want).sum() > 20   # blockers decided some
    failed = corners & ~want
    assert (back[failed] >= 0).all()                           # each has a witness


def test_box_pairs_equal_the_dense_test():
    """Pairs of query boxes and item boxes that meet, from sorted ranges: exactly the dense
    comparison's pairs, with points, long boxes, unbounded and NaN queries."""
    rng = np.random.default_rng(4)
    for trial in range(30):
        n, q = int(rng.integers(1, 200)), int(rng.integers(1, 300))
        c = rng.uniform(-50, 50, (n, 2))
        w = rng.exponential(1.0, (n, 2)) * (rng.random((n, 2)) < 0.8)   # zero widths too
        w[rng.random(n) < 0.05] *= 40                                   # a few long walls
        b0, b1 = c - w, c + w
        if trial % 3 == 0:
            b1 = b0.copy()                                              # points
        qc = rng.uniform(-60, 60, (q, 2))
        qw = rng.exponential(5.0, (q, 2))
        q0, q1 = qc - qw, qc + qw
        q0[rng.random(q) < 0.05, 0] = -np.inf
        q1[rng.random(q) < 0.05, 1] = np.inf
        q0[rng.random(q) < 0.02, 1] = np.nan
        q0[:3], q1[:3] = b0[:3], b0[:3]                                 # touching exactly
        r, k = _box_pairs(q0[:, 0], q1[:, 0], q0[:, 1], q1[:, 1], b0[:, 0], b1[:, 0],
                          b0[:, 1], b1[:, 1])
        dense = ((b1[None, :, 0] >= q0[:, None, 0]) & (b0[None, :, 0] <= q1[:, None, 0])
                 & (b1[None, :, 1] >= q0[:, None, 1]) & (b0[None, :, 1] <= q1[:, None, 1]))
        want = np.stack(np.nonzero(dense), 1)
        got = np.stack([r, k], 1)
        got = got[np.lexsort((got[:, 1], got[:, 0]))]
        assert np.array_equal(got, want)


def test_strip_pairs_keep_every_pair_of_the_strip_test():
    """The float32 pre-filter of the clearance strip keeps every pair whose float64 side
    value lies in the range, at the range's edge too."""
    from synth.clearance import _strip_pairs

    rng = np.random.default_rng(9)
    for scale in (1e-3, 1.0, 1e4):
        X = rng.uniform(-30, 30, 500) * scale
        Yc = np.maximum(rng.uniform(-5, 30, 500), 0.0) * scale
        px = rng.uniform(-20, 20, 300) * scale
        ray = rng.uniform(0.01, 3.13, 300)
        sn, cs = np.sin(ray), np.cos(ray)
        for sign in (1.0, -1.0):
            side = sign * ((X[None] - px[:, None]) * sn[:, None] - Yc[None] * cs[:, None])
            lo_b, hi_b = -1e-9 * scale, 0.09 * scale
            # Put some pairs exactly on the range's ends.
            r, c = rng.integers(0, 300, 50), rng.integers(0, 500, 50)
            lo_b = min(lo_b, float(side[r[0], c[0]]))
            want = np.stack(np.nonzero((side > lo_b) & (side < hi_b)), 1)
            row, col = _strip_pairs(X, Yc, px, sn, cs, sign, lo_b, hi_b)
            got = {(a, b) for a, b in zip(row.tolist(), col.tolist(), strict=True)}
            assert len(want) > 100
            assert all((a, b) in got for a, b in want.tolist())
            assert len(got) < 1.2 * len(want) + 50                  # and not many more


@pytest.mark.parametrize("name", ["office", "two_holes", "comb"])
def test_hit_clearance_on_near_pairs_equals_every_edge(name):
    """Test 3 of synth.clearance on the grid's (row, edge) pairs only gives the dense
    test's answers: hits on and around edges (inside, at and beyond D), in the frames of
    random source edges, with some hits on the source's or target's own edge."""
    from synth.clearance import hit_clearance_ok
    from synth.transition import Frame, _hit_clearance_pairs, _to_frames, segment_frames

    env = load_environment(name)
    rng = np.random.default_rng(11)
    K, D, tol = 3000, 0.01 * env.scale, env.tolerances.certify
    i = rng.integers(0, env.n_edges, K)
    j = rng.integers(0, env.n_edges, K)
    f = segment_frames(env.edge_start[i], env.edge_end[i])
    # World hits near a random edge: a point of it moved off by up to 2 D (some within D).
    def hits():
        e = rng.integers(0, env.n_edges, K)
        t = rng.uniform(-0.05, 1.05, K)[:, None]
        p = env.edge_start[e] + t * (env.edge_end[e] - env.edge_start[e])
        p = p + rng.normal(0, 1, (K, 2)) * rng.choice([0.0, 0.5, 1.0, 2.0], K)[:, None] * D
        return f.to_local(p)
    h_r, h_l = hits(), hits()
    skip = np.zeros((K, env.n_edges), dtype=bool)
    skip[np.arange(K), i] = skip[np.arange(K), j] = True
    want = hit_clearance_ok(_to_frames(f, env.edge_start), _to_frames(f, env.edge_end), h_r,
                            h_l, skip, D, tol)
    rows = np.arange(K)
    got = _hit_clearance_pairs(env, Frame(f.origin, f.tangent, f.normal), rows, h_r, h_l, i, j,
                               D, tol)
    assert np.array_equal(got, want)
    assert 0.02 * K < int((~want).sum()) < 0.98 * K        # both answers occur
    sub = rows[::7]                                         # any subset of rows
    assert np.array_equal(_hit_clearance_pairs(env, f, sub, h_r, h_l, i, j, D, tol), want[sub])


@pytest.mark.parametrize("name", ["office", "two_holes", "comb"])
@pytest.mark.parametrize("dfrac", [0.01, 0.0005])
def test_vertex_clearance_on_near_pairs_equals_every_vertex(name, dfrac):
    """Test 2 of synth.clearance on the (row, vertex) pairs near each corner ray only gives
    the dense test's answers: corner rays aimed at points around the vertices (some passing
    them within D, some not), from random pieces of random source edges; with the larger D
    the band's columns are four bands wide, with the smaller a 128th of the model."""
    from synth.clearance import vertex_clearance_ok
    from synth.transition import _to_frames, _vertex_clearance_pairs, segment_frames

    env = load_environment(name)
    rng = np.random.default_rng(12)
    K, D, tol = 3000, dfrac * env.scale, env.tolerances.certify
    i = rng.integers(0, env.n_edges, K)
    f = segment_frames(env.edge_start[i], env.edge_end[i])
    L = env.edge_length[i]
    u = np.sort(rng.uniform(0, 1, (K, 2)), axis=1) * L[:, None]
    a = np.stack([u[:, 0], np.zeros(K)], -1)
    b = np.stack([u[:, 1], np.zeros(K)], -1)

    def aim():  # past a random vertex, off it by up to 2 D, then on by a random factor
        v = env.vertices[rng.integers(0, len(env.vertices), K)]
        p = v + rng.normal(0, 1, (K, 2)) * rng.choice([0.0, 0.5, 1.0, 2.0], K)[:, None] * D
        return f.to_local(p)
    h_r = b + (aim() - b) * rng.uniform(0.5, 2.0, K)[:, None]
    h_l = a + (aim() - a) * rng.uniform(0.5, 2.0, K)[:, None]
    d = h_l - h_r
    nj = np.stack([-d[:, 1], d[:, 0]], -1) / np.hypot(d[:, 0], d[:, 1])[:, None]
    want = vertex_clearance_ok(_to_frames(f, env.vertices), a, b, h_r, h_l, h_r, nj, D, tol)
    rows = np.arange(K)
    got = _vertex_clearance_pairs(env, f, rows, a, b, h_r, h_l, h_r, nj, D, tol)
    assert np.array_equal(got, want)
    assert 0.02 * K < int((~want).sum()) < 0.98 * K        # both answers occur
    sub = rows[::5]
    assert np.array_equal(_vertex_clearance_pairs(env, f, sub, a, b, h_r, h_l, h_r, nj, D, tol),
                          want[sub])


def test_vertex_columns_hold_every_point_near_a_segment():
    """synth.transition._VertexColumns.pairs keeps every point less than rad from each
    segment (brute force over all pairs): segments of every slope, axis-parallel ones, points
    and segments that leave the points' box, and points exactly rad off a segment's line."""
    from synth.clearance import segment_distance
    from synth.transition import _VertexColumns

    rng = np.random.default_rng(5)
    pts = np.concatenate([rng.uniform(0, 50, (1500, 2)),
                          np.repeat(rng.uniform(0, 50, (40, 1)), 10, axis=0)
                          * [1, 0] + rng.uniform(0, 50, (400, 1)) * [0, 1]])
    for rad in (0.03, 0.5, 3.0):
        P = rng.uniform(-5, 55, (600, 2))
        Q = P + rng.normal(0, 20, (600, 2)) * rng.choice([0.0, 0.01, 1.0], (600, 1))
        Q[:100, 0] = P[:100, 0]                          # vertical
        Q[100:200, 1] = P[100:200, 1]                    # horizontal
        P[200:240] = pts[:40] + [0.0, rad]               # a point exactly rad above
        Q[200:240] = P[200:240] + [7.0, 0.0]
        s, v = _VertexColumns(pts, rad).pairs(P, Q)
        got = np.zeros((len(P), len(pts)), dtype=bool)
        got[s, v] = True
        near = segment_distance(pts[None], P[:, None], Q[:, None]) < rad
        assert near.sum() > 100
        assert not (near & ~got).any()
        if rad > 1:
            continue  # columns 12 wide: no thinner than the boxes
        # and a band, not the segments' boxes, on the long diagonal ones
        d = np.abs(Q - P)
        long = np.flatnonzero((d > 10).all(axis=1))
        box = (np.abs(pts[None] - 0.5 * (P + Q)[long, None]) <= 0.5 * d[long, None]
               + rad).all(-1)
        assert len(long) > 30 and got[long].sum() < 0.3 * box.sum()


def test_frames_one_point_a_row_equal_the_summed_products():
    """Frame.to_local on one point per frame (the beam test's rows) returns np.sum's bits,
    the sign of every zero included (np.sum adds each row's two products to 0.0, where a
    plain sum of two negative zeros is -0.0), for row counts below, at and above numpy's
    buffer size."""
    from synth.transition import segment_frames

    rng = np.random.default_rng(8)
    naive_differs = False
    for K in (1, 5, 8192, 20001):
        start = np.round(rng.normal(size=(K, 2)), 1)
        end = start + np.round(rng.normal(size=(K, 2)), 1)
        end[(end == start).all(axis=1), 0] += 1.0
        f = segment_frames(start, end)
        pts = np.round(rng.normal(size=(K, 2)), 1)
        pts[::3] = start[::3]                            # zero offsets: signed zeros
        got = f.to_local(pts)
        rel = pts - f.origin
        want = np.stack([np.sum(rel * f.tangent, axis=-1), np.sum(rel * f.normal, axis=-1)],
                        axis=-1)
        assert np.array_equal(got, want) and np.array_equal(np.signbit(got),
                                                            np.signbit(want))
        naive = rel[:, 0] * f.tangent[:, 0] + rel[:, 1] * f.tangent[:, 1]
        naive_differs |= bool((np.signbit(naive) != np.signbit(want[:, 0])).any())
    assert naive_differs                                 # the zeros' signs are exercised
