"""Tests of synth.geometry (exact predicates) and synth.raycast (vectorised ray shooting).

Oracles: hand-derived known answers, Fraction brute force (orient) and a per-ray, per-edge
Python reference written here from the documented conventions (ray_shoot).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.geometry import on_segment, orient, readonly
from synth.raycast import ray_shoot


# ------------------------------------------------------------------------ helpers
def exact_orient(a, b, c) -> int:
    """Brute-force sign of cross(b - a, c - a) in exact rational arithmetic."""
    ax, ay, bx, by, cx, cy = (Fraction(float(v)) for v in (*a, *b, *c))
    det = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    return (det > 0) - (det < 0)


def naive_orient(a, b, c) -> int:
    det = float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    return (det > 0) - (det < 0)


def reference_shoot(env: Environment, origin, direction, exclude: int, tol: float):
    """Straightforward float reference: one ray, every edge, parametric intersection.

    Returns (segment, position, distance) with the documented conventions: contacts within
    tol of the origin ignored; a crossing within tol of an endpoint, or a vertex within tol of
    the ray's line, is a vertex hit reported on the edge starting there at 0; collinear edges
    are skipped (their endpoints come through the vertex rule).
    """
    ox, oy = float(origin[0]), float(origin[1])
    dx, dy = float(direction[0]), float(direction[1])
    dn = math.hypot(dx, dy)
    best = (math.inf, -1, math.nan)
    starts = env.edge_start.tolist()
    ends = env.edge_end.tolist()
    nxt = env.edge_next.tolist()
    for k, ((sx, sy), (ex, ey)) in enumerate(zip(starts, ends, strict=True)):
        wx, wy = sx - ox, sy - oy
        perp = (dx * wy - dy * wx) / dn
        along = (dx * wx + dy * wy) / dn
        if abs(perp) <= tol and along > tol and along < best[0]:
            best = (along, k, 0.0)
        if k == exclude:
            continue
        fx, fy = ex - sx, ey - sy
        length = math.hypot(fx, fy)
        den = dx * fy - dy * fx
        if abs(den) <= 1e-13 * dn * length:
            continue
        t = (wx * fy - wy * fx) / den
        u = (wx * dy - wy * dx) / den
        dist, pos = t * dn, u * length
        if dist <= tol or pos < -tol or pos > length + tol or dist >= best[0]:
            continue
        if pos <= tol:
            best = (dist, k, 0.0)
        elif pos >= length - tol:
            best = (dist, nxt[k], 0.0)
        else:
            best = (dist, k, pos)
    return best[1], best[2], best[0]


def shoot_env(env: Environment, origins, directions, exclude, **kw):
    return ray_shoot(env.edge_start, env.edge_end, origins, directions,
                     next_index=env.edge_next, exclude=exclude, **kw)


def random_boundary_rays(env: Environment, n: int, seed: int):
    """Rays from uniform random boundary points, heading theta in (0, pi) into free space."""
    rng = np.random.default_rng(seed)
    k = rng.integers(env.n_edges, size=n)
    x = rng.uniform(0.0, 1.0, size=n)
    s, e = env.edge_start[k], env.edge_end[k]
    origins = s + x[:, None] * (e - s)
    theta = rng.uniform(1e-3, np.pi - 1e-3, size=n)
    t = e - s
    c, sn = np.cos(theta), np.sin(theta)
    directions = np.column_stack([c * t[:, 0] - sn * t[:, 1], sn * t[:, 0] + c * t[:, 1]])
    return origins, directions, k


def edge_from(env: Environment, a, b) -> int:
    """Index of the edge running from vertex a to vertex b."""
    hit = np.nonzero((env.edge_start == a).all(axis=1) & (env.edge_end == b).all(axis=1))[0]
    assert len(hit) == 1, (a, b)
    return int(hit[0])


# ----------------------------------------------------------------------- polygons
SQUARE = Environment([[0, 0], [4, 0], [4, 4], [0, 4]], name="square")
L_SHAPE = Environment([[0, 0], [4, 0], [4, 2], [2, 2], [2, 4], [0, 4]], name="l")
# Axis-aligned comb: five slots cut from the top, reflex corners all on y = 2, and a
# collinear vertex (4.5, 0) on the bottom edge.
COMB = Environment([[0, 0], [4.5, 0], [9, 0], [9, 4], [8, 4], [8, 2], [7, 2], [7, 4], [6, 4],
                    [6, 2], [5, 2], [5, 4], [4, 4], [4, 2], [3, 2], [3, 4], [0, 4]], name="comb")
TWO_HOLES = Environment([[0, 0], [10, 0], [10, 8], [0, 8]],
                        ([[2, 2], [4, 2], [4, 4], [2, 4]], [[6, 3], [8, 5], [6.5, 6]]),
                        name="two holes")


def _star(n: int, seed: int) -> Environment:
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = rng.uniform(2.0, 5.0, n)
    return Environment(np.column_stack([r * np.cos(ang), r * np.sin(ang)]), name="star")


STAR = _star(30, 7)
POLYGONS = [SQUARE, L_SHAPE, COMB, TWO_HOLES, STAR]


# ------------------------------------------------------------------------- orient
def test_orient_known_signs():
    assert int(orient([0, 0], [1, 0], [0, 1])) == 1
    assert int(orient([0, 0], [0, 1], [1, 0])) == -1
    assert int(orient([0, 0], [1, 1], [3, 3])) == 0
    assert int(orient([0, 0], [1, 1], [1, 1])) == 0  # repeated point
    out = orient([0, 0], [2, 0], [[1, 1], [1, -1], [5, 0]])
    assert out.dtype == np.int8 and out.shape == (3,)
    assert out.tolist() == [1, -1, 0]
    assert orient([0, 0], [1, 0], [0, 1]).shape == ()


def test_orient_exactly_collinear_tenths():
    # Points (0.1 k, 0.3 k) in floats: some triples are exactly collinear (as rationals) while
    # the plain float determinant is nonzero; orient must return 0 for all of them.
    pts = [(0.1 * k, 0.3 * k) for k in range(1, 25)]
    triples = [(a, b, c) for i, a in enumerate(pts) for j, b in enumerate(pts[i + 1:], i + 1)
               for c in pts[j + 1:]]
    a, b, c = (np.array(x) for x in zip(*triples, strict=True))
    want = np.array([exact_orient(*t) for t in triples])
    got = orient(a, b, c)
    np.testing.assert_array_equal(got, want)
    collinear_float_wrong = [(w == 0) and naive_orient(*t) != 0 for w, t in zip(want, triples,
                                                                            strict=True)]
    assert sum(collinear_float_wrong) >= 10  # the case is genuinely hard for floats
    assert int(orient((0.1, 0.3), (0.2, 0.6), (0.4, 1.2))) == 0


def test_orient_shewchuk_grid():
    # Shewchuk's near-degenerate grid: a = (0.5 + i ulp, 0.5 + j ulp), b = (12, 12),
    # c = (24, 24). Floats give a ragged, wrong sign pattern; the exact determinant is
    # 12 (a_y - a_x), so the answer is sign(j - i).
    ulp = np.spacing(0.5)
    i, j = np.meshgrid(np.arange(64), np.arange(64), indexing="ij")
    a = np.stack([0.5 + i * ulp, 0.5 + j * ulp], axis=-1)
    got = orient(a, [12.0, 12.0], [24.0, 24.0])
    want = np.array([[exact_orient(a[p, q], (12, 12), (24, 24)) for q in range(64)]
                     for p in range(64)])
    np.testing.assert_array_equal(got, want)
    # Known closed form: the line y = x; a left of b->c iff a_y > a_x.
    np.testing.assert_array_equal(got, np.sign(j - i))
    naive = np.array([[naive_orient(a[p, q], (12, 12), (24, 24)) for q in range(64)]
                      for p in range(64)])
    assert (naive != want).sum() > 100


@st.composite
def near_collinear(draw):
    coord = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
    a = np.array([draw(coord), draw(coord)])
    b = np.array([draw(coord), draw(coord)])
    lam = draw(st.floats(-4, 4, allow_nan=False))
    c = a + lam * (b - a)
    steps = draw(st.tuples(st.integers(-3, 3), st.integers(-3, 3)))
    for axis, s in enumerate(steps):
        for _ in range(abs(s)):
            c[axis] = np.nextafter(c[axis], np.inf if s > 0 else -np.inf)
    return a, b, c


@settings(max_examples=400, deadline=None)
@given(near_collinear())
def test_orient_matches_fraction_brute_force(tri):
    a, b, c = tri
    want = exact_orient(a, b, c)
    assert int(orient(a, b, c)) == want
    # Permutations flip or keep the sign as the determinant does.
    assert int(orient(b, a, c)) == -want
    assert int(orient(b, c, a)) == want


def test_orient_axis_aligned_and_underflow():
    # Axis-aligned collinear points are exact zeros (certified without the exact path);
    # one-ulp offsets are decided; products that underflow to 0 are not trusted.
    x = np.arange(-50, 50) * 0.1
    a = np.column_stack([x, np.full_like(x, 0.7)])
    up = np.column_stack([x + 0.3, np.nextafter(np.full_like(x, 0.7), 1)])
    cases = [(a, a + [1.0, 0.0], a + [2.5, 0.0]), (a, a + [1.0, 0.0], up),
             (a[:, ::-1], a[:, ::-1] + [0.0, 1.0], a[:, ::-1] + [0.0, -3.0])]
    for p, q, r in cases:
        want = [exact_orient(*t) for t in zip(p, q, r, strict=True)]
        np.testing.assert_array_equal(orient(p, q, r), want)
    assert set(orient(*cases[1]).tolist()) == {1}
    tiny = [[0.0, 0.0], [1e-200, 1e-200], [1e-200, 2e-200]]
    assert naive_orient(*tiny) == 0  # both products underflow to 0
    assert int(orient(*tiny)) == 1 == exact_orient(*tiny)


def test_orient_compiled_filter_matches_fraction_brute_force(monkeypatch):
    """Long rows go through the compiled filter (synth._kernels): on near-collinear rows one
    to three ulps off a line, the tenths, Shewchuk's grid, axis-aligned rows, repeated
    points and underflowing products, its signs are the exact ones and numpy's path's."""
    from synth import _native, geometry

    if not _native.AVAILABLE:
        pytest.skip("synth._kernels not built")
    rng = np.random.default_rng(12)
    k = 3000
    a = rng.uniform(-1e3, 1e3, (k, 2))
    b = rng.uniform(-1e3, 1e3, (k, 2))
    c = a + rng.uniform(-4, 4, (k, 1)) * (b - a)
    steps = rng.integers(-3, 4, (k, 2))
    for s in (1, 2, 3):                                # nudge c by s ulps, either way
        c = np.where(np.abs(steps) >= s, np.nextafter(c, np.where(steps > 0, np.inf, -np.inf)), c)
    pts = np.array([(0.1 * q, 0.3 * q) for q in range(1, 25)])
    tri = [(p, q, r) for p in range(24) for q in range(p + 1, 24) for r in range(q + 1, 24)]
    ta, tb, tc = (pts[list(z)] for z in zip(*tri, strict=True))
    ulp = np.spacing(0.5)
    gi, gj = np.meshgrid(np.arange(64), np.arange(64), indexing="ij")
    ga = np.stack([0.5 + gi * ulp, 0.5 + gj * ulp], axis=-1).reshape(-1, 2)
    gb, gc = np.full_like(ga, 12.0), np.full_like(ga, 24.0)
    x = np.arange(-50, 50) * 0.1
    ax_ = np.column_stack([x, np.full_like(x, 0.7)])
    tiny = np.array([[0.0, 0.0], [1e-200, 1e-200], [1e-200, 2e-200]] * 100)
    A = np.concatenate([a, ta, ga, ax_, ax_, a, tiny[0::3]])
    B = np.concatenate([b, tb, gb, ax_ + [1.0, 0.0], ax_ + [1.0, 0.0], b, tiny[1::3]])
    C = np.concatenate([c, tc, gc, ax_ + [2.5, 0.0], ax_ + [0.3, 1e-300], b, tiny[2::3]])
    assert len(A) >= 2 * geometry._NATIVE_MIN
    want = np.array([exact_orient(*t) for t in zip(A, B, C, strict=True)])
    calls = []
    real = _native.orient_filter
    monkeypatch.setattr(_native, "orient_filter", lambda *z: calls.append(1) or real(*z))
    got = orient(A, B, C)
    assert calls                                       # the compiled filter decided them
    np.testing.assert_array_equal(got, want)
    assert (want == 0).sum() > 1000 and (want != 0).sum() > 3000
    monkeypatch.setattr(_native, "AVAILABLE", False)   # numpy's filter: the same signs
    np.testing.assert_array_equal(orient(A, B, C), want)
    assert len(calls) == 1


def test_orient_rejects_bad_shape():
    with pytest.raises(InvalidQueryError):
        orient([0, 0, 0], [1, 0, 0], [0, 1, 0])


def test_on_segment():
    a, b = (0.1, 0.3), (0.4, 1.2)
    assert bool(on_segment((0.2, 0.6), a, b))  # exactly collinear, inside
    assert not bool(on_segment((0.8, 2.4), a, b))  # collinear but beyond b
    assert bool(on_segment(a, a, b)) and bool(on_segment(b, a, b))  # closed segment
    p = (0.1 * 3, 0.3 * 3)
    assert bool(on_segment(p, a, b)) == (exact_orient(a, b, p) == 0)
    assert on_segment([[1, 1], [3, 3], [1, 1.5], [-1, -1]], [0, 0], [2, 2]).tolist() == [
        True, False, False, False]


# ----------------------------------------------------------------------- readonly
def test_readonly_never_freezes_the_callers_array():
    x = np.arange(6.0)
    r = readonly(x)
    assert not r.flags.writeable and x.flags.writeable
    x[0] = 99.0  # the caller may go on writing: the frozen copy does not change
    assert r[0] == 0.0
    v = readonly(x[::2])  # a view of a writable array is copied too
    assert v.flags.c_contiguous and v.flags.owndata and not v.flags.writeable
    assert readonly(r) is r  # already frozen and owning its data: no copy
    assert readonly(r, np.int64) is not r and readonly(r, np.int64).dtype == np.int64
    assert readonly(np.array([True, False]), None).dtype == bool
    ring = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])
    env = Environment(ring)
    assert ring.flags.writeable and not env.outer.flags.writeable


# ---------------------------------------------------------------------- ray_shoot
def test_random_rays_match_reference_in_every_model(any_model):
    """The same check on every built-in model file (models/)."""
    test_random_rays_match_reference(any_model)


@pytest.mark.parametrize("env", POLYGONS, ids=lambda e: e.name)
def test_random_rays_match_reference(env):
    n = 10_000
    origins, directions, k = random_boundary_rays(env, n, seed=11)
    tol = env.tolerance
    hits = shoot_env(env, origins, directions, k)
    ref = [reference_shoot(env, o, d, int(e), tol)
           for o, d, e in zip(origins, directions, k, strict=True)]
    seg = np.array([r[0] for r in ref])
    pos = np.array([r[1] for r in ref])
    dist = np.array([r[2] for r in ref])
    np.testing.assert_array_equal(hits.segment, seg)
    assert (seg >= 0).all()  # from inside a closed boundary every ray hits something
    np.testing.assert_allclose(hits.position, pos, rtol=0, atol=1e-9 * env.scale)
    np.testing.assert_allclose(hits.distance, dist, rtol=0, atol=1e-9 * env.scale)
    # The point is on the reported segment at the reported position.
    s, e = env.edge_start[hits.segment], env.edge_end[hits.segment]
    want_pt = s + (e - s) * (hits.position / env.edge_length[hits.segment])[:, None]
    np.testing.assert_allclose(hits.point, want_pt, rtol=0, atol=1e-9 * env.scale)


def _comb_vertex_rays():
    """Rays from dyadic boundary points aimed exactly at every comb vertex."""
    env = COMB
    origins, exclude = [], []
    for x in np.arange(0.25, 9.0, 0.75):  # bottom edges, dyadic x
        origins.append((x, 0.0))
        exclude.append(env.locate((x, 0.0))[0])
    for y in np.arange(0.25, 4.0, 0.5):  # both side walls
        origins += [(0.0, y), (9.0, y)]
        exclude += [env.locate((0.0, y))[0], env.locate((9.0, y))[0]]
    o = np.repeat(np.array(origins), env.n_edges, axis=0)
    ex = np.repeat(np.array(exclude), env.n_edges)
    v = np.tile(env.vertices, (len(origins), 1))
    keep = ~(v == o).all(axis=1)
    return o[keep], v[keep] - o[keep], ex[keep]


def test_comb_rays_exactly_at_vertices():
    env = COMB
    o, d, ex = _comb_vertex_rays()
    hits = shoot_env(env, o, d, ex)
    ref = [reference_shoot(env, a, b, int(e), env.tolerance)
           for a, b, e in zip(o, d, ex, strict=True)]
    np.testing.assert_array_equal(hits.segment, [r[0] for r in ref])
    np.testing.assert_allclose(hits.position, [r[1] for r in ref], atol=1e-9 * env.scale)
    # Whenever the aimed-at vertex is the first contact, the hit is the edge starting there at
    # position 0, and the point is the vertex itself.
    target = (o + d)
    at_target = np.hypot(*(hits.point - target).T) <= 1e-12
    assert at_target.sum() > 100
    starts_there = env.edge_start[hits.segment[at_target]]
    np.testing.assert_array_equal(starts_there, target[at_target])
    np.testing.assert_array_equal(hits.position[at_target], 0.0)
    # Exact mode (tol = 0) agrees on these exactly representable rays.
    exact = shoot_env(env, o, d, ex, tol=0.0)
    np.testing.assert_array_equal(exact.segment, hits.segment)


def test_known_answers_aligned_reflex_and_edges():
    env = COMB
    up = lambda x: edge_from(env, (x, 2), (x, 4))  # noqa: E731
    cases = [
        # Along y = 2 from the left wall: first touches reflex (3, 2), the start of its
        # upward edge; the collinear edges on y = 2 are not counted.
        ((0, 2), (1, 0), env.locate((0, 2))[0], up(3)),
        # From the right wall: first touches (8, 2), start of the collinear edge to (7, 2).
        ((9, 2), (-1, 0), env.locate((9, 2))[0], edge_from(env, (8, 2), (7, 2))),
        # Along the bottom edge: the collinear vertex (4.5, 0) is touched first.
        ((1, 0), (1, 0), 0, edge_from(env, (4.5, 0), (9, 0))),
        ((1, 0), (3, 0), 0, edge_from(env, (4.5, 0), (9, 0))),
        # Grazing reflex (8, 2): both of its edges lie left of the ray.
        ((6.5, 0), (1.5, 2), 1, edge_from(env, (8, 2), (7, 2))),
        # Straight up through the slot centre: hits the top edge of the tooth.
    ]
    for o, d, ex, seg in cases:
        h = shoot_env(env, [o], [d], [ex])
        assert h.segment[0] == seg, (o, d)
        assert h.position[0] == 0.0, (o, d)
        for tol in (0.0, None):
            h0 = shoot_env(env, [o], [d], [ex], tol=tol)
            assert h0.segment[0] == seg and h0.position[0] == 0.0, (o, d, tol)
    h = shoot_env(env, [(6.5, 0)], [(0, 1)], [1])
    assert h.segment[0] == edge_from(env, (7, 4), (6, 4))
    assert h.position[0] == pytest.approx(0.5) and h.distance[0] == pytest.approx(4.0)
    # L-shape: graze the reflex corner (2, 2) from the top edge, continue to the bottom.
    L = L_SHAPE
    h = shoot_env(L, [(1, 4)], [(1, -2)], [L.locate((1, 4))[0]])
    assert h.segment[0] == edge_from(L, (2, 2), (2, 4)) and h.position[0] == 0.0
    assert h.distance[0] == pytest.approx(math.sqrt(5))
    # Square: an interior ray parallel to an edge never hits that edge.
    h = shoot_env(SQUARE, [(0, 1)], [(1, 0)], [SQUARE.locate((0, 1))[0]])
    assert h.segment[0] == 1 and h.position[0] == pytest.approx(1.0)


def test_rays_along_edges_reach_the_next_vertex():
    # Every edge of every polygon: a ray from its midpoint along its direction touches its end
    # vertex first, reported on the next edge at 0 (collinear successors do not count).
    for env in POLYGONS:
        mid = 0.5 * (env.edge_start + env.edge_end)
        d = env.edge_end - env.edge_start
        h = shoot_env(env, mid, d, np.arange(env.n_edges))
        np.testing.assert_array_equal(h.segment, env.edge_next)
        np.testing.assert_array_equal(h.position, 0.0)
        np.testing.assert_allclose(h.distance, 0.5 * env.edge_length, rtol=1e-12)


def test_collinear_successor_is_skipped():
    env = COMB  # edges (0,0)->(4.5,0)->(9,0) are collinear; from the first, heading along
    h = shoot_env(env, [(1, 0)], [(1, 0)], [-1])
    assert h.segment[0] == 1 and h.position[0] == 0.0  # (4.5, 0), not anything on edge 1


def test_no_hit_and_dangling_end():
    h = shoot_env(SQUARE, [(5, 5)], [(1, 0)], [-1])
    assert h.segment[0] == -1 and math.isnan(h.position[0]) and h.distance[0] == math.inf
    assert np.isnan(h.point).all()
    # A lone segment: its end starts no segment, so a hit there stays on it at its length.
    h = ray_shoot([[0, 0]], [[1, 0]], [[0.5, 1], [0.5, 1]], [[0.5, -1], [-0.25, -0.5]])
    assert h.segment.tolist() == [0, 0]
    assert h.position.tolist() == [1.0, 0.0]


def test_next_index_found_by_matching_and_chunks_identical():
    env = STAR
    o, d, k = random_boundary_rays(env, 3000, seed=5)
    a = shoot_env(env, o, d, k)
    b = ray_shoot(env.edge_start, env.edge_end, o, d, exclude=k)  # next_index matched
    c = shoot_env(env, o, d, k, chunk=7)
    for other in (b, c):
        np.testing.assert_array_equal(a.segment, other.segment)
        np.testing.assert_array_equal(a.position, other.position)
        np.testing.assert_array_equal(a.point, other.point)


def test_exact_mode_agrees_on_generic_rays():
    env = TWO_HOLES
    o, d, k = random_boundary_rays(env, 3000, seed=3)
    a = shoot_env(env, o, d, k)
    b = shoot_env(env, o, d, k, tol=0.0)
    np.testing.assert_array_equal(a.segment, b.segment)
    np.testing.assert_allclose(a.position, b.position, atol=1e-9 * env.scale)


def test_leaving_a_vertex_ignores_the_origin():
    # From the corner (4, 0) of the square with no exclusion: the contacts at the origin
    # itself (distance 0) are ignored; the diagonal reaches the opposite corner (0, 4).
    h = shoot_env(SQUARE, [(4, 0)], [(-1, 1)], [-1])
    assert h.segment[0] == 3 and h.position[0] == 0.0
    assert h.distance[0] == pytest.approx(4 * math.sqrt(2))


def test_errors():
    s, e = SQUARE.edge_start, SQUARE.edge_end
    with pytest.raises(InvalidQueryError, match="zero"):
        ray_shoot(s, e, [[1, 1]], [[0, 0]])
    with pytest.raises(InvalidQueryError, match="directions"):
        ray_shoot(s, e, [[1, 1], [2, 2]], [[1, 0]])
    with pytest.raises(InvalidQueryError, match="exclude"):
        ray_shoot(s, e, [[1, 1]], [[1, 0]], exclude=[4])
    with pytest.raises(InvalidQueryError, match="next_index"):
        ray_shoot(s, e, [[1, 1]], [[1, 0]], next_index=[1, 2, 3])
    with pytest.raises(InvalidQueryError, match="finite"):
        ray_shoot(s, e, [[np.nan, 1]], [[1, 0]])
    with pytest.raises(ValueError):  # the error classes are ValueErrors too
        ray_shoot(s, e, [[1, 1]], [[1, 0]], tol=-1.0)


# ---------------------------------------------------------------------- invariance
_ROT = {90: [[0, -1], [1, 0]], 180: [[-1, 0], [0, -1]], 270: [[0, 1], [-1, 0]]}
TRANSFORMS = [
    ("translate", np.eye(2), (1234.567, -89.1), 1.0),
    *[(f"rot{deg}", np.array(m, float), (0.0, 0.0), 1.0) for deg, m in _ROT.items()],
    ("scale1e-3", np.eye(2), (0.0, 0.0), 1e-3),
    ("scale1e6", np.eye(2), (0.0, 0.0), 1e6),
    ("rot90+shift+scale", np.array(_ROT[90], float), (-3.5, 17.25), 1e6),
]


@pytest.mark.parametrize("name, m, off, sc", TRANSFORMS, ids=[t[0] for t in TRANSFORMS])
@pytest.mark.parametrize("env", [COMB, STAR, TWO_HOLES], ids=lambda e: e.name)
def test_invariance(env, name, m, off, sc):
    o, d, k = random_boundary_rays(env, 2000, seed=23)
    if env is COMB:
        vo, vd, vk = _comb_vertex_rays()
        o, d, k = np.concatenate([o, vo]), np.concatenate([d, vd]), np.concatenate([k, vk])
    base = shoot_env(env, o, d, k)
    moved = env.transformed(m, off, sc)
    # Same vertex order (orientation is preserved), so edge ids carry over.
    np.testing.assert_allclose(moved.edge_start, sc * env.edge_start @ m.T + off,
                               rtol=0, atol=1e-12 * moved.scale)
    h = shoot_env(moved, sc * (o @ m.T) + np.asarray(off), sc * (d @ m.T), k)
    np.testing.assert_array_equal(h.segment, base.segment)
    np.testing.assert_allclose(h.position, sc * base.position, rtol=0,
                               atol=1e-9 * moved.scale)
    np.testing.assert_allclose(h.distance, sc * base.distance, rtol=0,
                               atol=1e-9 * moved.scale)


# ------------------------------------------------------- grid acceleration == dense
def _mixed_rays(env: Environment, seed: int):
    """Boundary rays, rays aimed exactly at vertices, and rays from far outside."""
    rng = np.random.default_rng(seed)
    o, d, k = random_boundary_rays(env, 2000, seed)
    j = rng.integers(env.n_edges, size=500)
    vo = o[:500]
    vd = env.vertices[j] - vo  # at vertices (exact up to one rounding of the difference)
    far = rng.uniform(-3, 3, size=(500, 2)) * env.scale
    fd = rng.normal(size=(500, 2))
    oo = np.concatenate([o, vo, far])
    dd = np.concatenate([d, vd, fd])
    kk = np.concatenate([k, k[:500], np.full(500, -1)])
    keep = (dd != 0).any(axis=1)
    return oo[keep], dd[keep], kk[keep]


@pytest.mark.parametrize("env", [STAR, _star(300, 2), COMB, TWO_HOLES], ids=lambda e: e.name
                         + str(e.n_edges))
def test_grid_matches_dense(env):
    from synth.raycast import _shoot

    o, d, k = _mixed_rays(env, 9)
    args = (env.edge_start, env.edge_end, o, d, env.edge_next, k)
    # A coarse tolerance makes contacts up to tol off the ray common, so the cells' margin
    # (every segment within tol of a cell is listed in it) is exercised too.
    for tol in (env.tolerance, 0.0, 0.02 * env.scale):
        dense = _shoot(*args, tol, None, cells=1)
        for cells in (None, 4, 20 * env.n_edges):
            grid = _shoot(*args, tol, None, cells=cells)
            np.testing.assert_array_equal(grid.segment, dense.segment)
            np.testing.assert_array_equal(grid.position, dense.position)
            np.testing.assert_array_equal(grid.point, dense.point)
    assert (dense.segment == -1).sum() > 50  # some far rays miss everything


@pytest.mark.parametrize("env", [_star(300, 2), TWO_HOLES], ids=lambda e: e.name
                         + str(e.n_edges))
def test_small_walking_pool_matches_default(env):
    # ray_shoot walks `chunk` rays at a time and refills the pool from the waiting rays as
    # others stop; rays that miss the grid box entirely (from far outside) are dropped at
    # admission. Any bookkeeping slip there (a ray's index, its state) shows up as a
    # different answer for some later ray.
    o, d, k = _mixed_rays(env, 11)
    base = shoot_env(env, o, d, k)
    assert (base.segment == -1).sum() > 50
    for chunk in (1, 7, 300):
        h = shoot_env(env, o, d, k, chunk=chunk)
        for name in ("segment", "position", "distance", "point"):
            np.testing.assert_array_equal(getattr(h, name), getattr(base, name))


def test_large_star_matches_reference():
    env = _star(300, 4)
    o, d, k = random_boundary_rays(env, 1500, seed=8)
    h = shoot_env(env, o, d, k)
    ref = [reference_shoot(env, a, b, int(e), env.tolerance)
           for a, b, e in zip(o, d, k, strict=True)]
    np.testing.assert_array_equal(h.segment, [r[0] for r in ref])
    np.testing.assert_allclose(h.position, [r[1] for r in ref], atol=1e-9 * env.scale)


def test_exact_mode_decides_near_collinear_vertices():
    # Rays from (0.1 a, 0.3 a) along (0.1 b, 0.3 b) towards a lone segment starting at
    # v = (0.1 c, 0.3 c) and leaving the line to the right. In rationals v is on the ray's
    # line, just left of it (the segment is crossed next to v) or just right (missed); floats
    # alone cannot tell these apart, the Fraction oracle can.
    seen = {-1: 0, 0: 0, 1: 0}
    for a in range(1, 8):
        for b in range(1, 8):
            for c in range(a + 1, 30):
                o = (0.1 * a, 0.3 * a)
                d = (0.1 * b, 0.3 * b)
                v = (0.1 * c, 0.3 * c)
                # Oracle: the sign of cross(d, v - o) in rationals on the float inputs.
                fo, fd, fv = ([Fraction(x) for x in p] for p in (o, d, v))
                cr = fd[0] * (fv[1] - fo[1]) - fd[1] * (fv[0] - fo[0])
                side = (cr > 0) - (cr < 0)
                seen[side] += 1
                end = (v[0] + 1.0, v[1] - 1.0)
                h = ray_shoot([v], [end], [o], [d], next_index=[-1], tol=0.0)
                if side == 0:
                    assert (h.segment[0], h.position[0]) == (0, 0.0), (a, b, c)
                elif side > 0:
                    assert h.segment[0] == 0 and h.position[0] < 1e-12, (a, b, c)
                else:
                    assert h.segment[0] == -1, (a, b, c)
                # With the default tolerance all three are contacts with the vertex.
                h = ray_shoot([v], [end], [o], [d], next_index=[-1])
                assert (h.segment[0], h.position[0]) == (0, 0.0), (a, b, c)
    assert min(seen.values()) >= 20, seen


# ------------------------------------------------------------- the exact fallback itself
_coords = st.one_of(
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
    st.floats(min_value=-1e-300, max_value=1e-300, allow_nan=False),  # tiny: underflow
    st.sampled_from([0.0, -0.0, 1.0, 0.1, 1e150, -1e150, 5e-324]),  # products stay finite
)


@settings(max_examples=400, deadline=None)
@given(st.lists(_coords, min_size=8, max_size=8))
def test_exact_cross_is_the_rational_value_correctly_rounded(v):
    from synth.geometry import _exact_cross, _exact_cross_float, _exact_cross_sign

    f = [Fraction(x) for x in v]
    det = (f[0] - f[2]) * (f[5] - f[7]) - (f[1] - f[3]) * (f[4] - f[6])
    n, k = _exact_cross(*v)
    assert Fraction(n, 2**k) == det
    assert _exact_cross_sign(*v) == (det > 0) - (det < 0)
    want = float(det)  # Fraction's float is correctly rounded
    if want == 0.0 and det != 0:
        want = math.copysign(5e-324, det)
    assert _exact_cross_float(*v) == want


def test_exact_cross_of_near_collinear_points_and_non_finite_input():
    from synth.geometry import _exact_cross_float, _exact_cross_sign

    # c = a + t (b - a) rounded: the float cross product is noise, the exact one is not.
    a, b = (0.1, 0.7), (1.3, 2.9000000000000004)
    c = (a[0] + 0.3 * (b[0] - a[0]), a[1] + 0.3 * (b[1] - a[1]))
    exact = exact_orient(a, b, c)
    assert _exact_cross_sign(b[0], b[1], a[0], a[1], c[0], c[1], a[0], a[1]) == exact
    assert math.copysign(1, _exact_cross_float(b[0], b[1], a[0], a[1], c[0], c[1], a[0],
                                               a[1])) == exact or exact == 0
    with pytest.raises(InvalidQueryError, match="non-finite"):
        _exact_cross_sign(math.inf, 0, 0, 0, 0, 0, 0, 0)
    with pytest.raises(InvalidQueryError, match="non-finite"):
        _exact_cross_sign(math.nan, 0, 0, 0, 0, 0, 0, 0)
