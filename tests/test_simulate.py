"""Bounce rules (synth/rules.py) and the Monte Carlo simulator (synth/simulate.py).

Known answers: billiard orbits in rectangles by unfolding, the limit cycle of Theorem 1
(eq. 1, implemented here from the paper, independently of the library), Prop. 2's safe
interval between adjacent edges of a square; brute force: every flight checked by shapely.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString

from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.rules import Rule, heading_vectors, incoming_angle
from synth.simulate import rollout, run_schedule


# ------------------------------------------------------------------------------ rules
def test_incoming_angle_known_values():
    t = np.array([[1.0, 0.0]] * 4)
    incoming = np.array([[1.0, -1.0], [-1.0, -1.0], [0.0, -1.0], [3.0, -1e-3]])
    alpha = incoming_angle(t, incoming)
    np.testing.assert_allclose(alpha[:3], [3 * math.pi / 4, math.pi / 4, math.pi / 2])
    assert math.pi - 1e-3 < alpha[3] < math.pi
    # Tangent pointing up (a right-hand wall of a CCW room): arriving heading +x.
    a = incoming_angle(np.array([[0.0, 1.0]]), np.array([[1.0, 0.0]]))
    np.testing.assert_allclose(a, [math.pi / 2])


def test_specular_and_fixed_rules():
    rng = np.random.default_rng(0)
    alpha = np.linspace(0.05, 3.0, 9)
    t = np.tile([1.0, 0.0], (9, 1))
    d = -heading_vectors(t, alpha)  # the incoming direction whose reverse is at angle α
    np.testing.assert_allclose(incoming_angle(t, d), alpha)
    u = Rule("specular").apply(alpha, t, d, rng)
    np.testing.assert_allclose(u, math.pi - alpha)
    # Specular keeps the tangential component and flips the normal one.
    out = heading_vectors(t, u)
    np.testing.assert_allclose(out[:, 0], d[:, 0])
    np.testing.assert_allclose(out[:, 1], -d[:, 1])
    np.testing.assert_allclose(Rule("fixed", theta=0.7).apply(alpha, t, d, rng), 0.7)


def test_monotonic_rule_keeps_x_direction():
    rng = np.random.default_rng(0)
    theta = 0.6
    rule = Rule("monotonic", theta=theta)
    # Floor (tangent +x) and ceiling (tangent -x) of a CCW room; both travel directions.
    t = np.array([[1.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]])
    d = np.array([[1.0, -1.0], [-1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    u = rule.apply(incoming_angle(t, d), t, d, rng)
    np.testing.assert_allclose(u, [theta, math.pi - theta, math.pi - theta, theta])
    assert np.all(np.sign(heading_vectors(t, u)[:, 0]) == np.sign(d[:, 0]))


def test_relative_rule_rotates_until_free():
    rng = np.random.default_rng(1)
    alpha = rng.uniform(0.01, math.pi - 0.01, 400)
    theta = rng.uniform(0.05, 3.0, 400)
    t = np.tile([0.0, 1.0], (400, 1))
    d = -heading_vectors(t, alpha)
    expected = []
    for a, th in zip(alpha, theta, strict=True):  # brute force: smallest j >= 1 that works
        j = 1
        while not 0 < (a - j * th) % (2 * math.pi) < math.pi:
            j += 1
        expected.append((a - j * th) % (2 * math.pi))
    got = np.array([Rule("relative", theta=float(th)).apply(np.array([a]), t[:1], d[:1], rng)[0]
                    for a, th in zip(alpha, theta, strict=True)])
    np.testing.assert_allclose(got, expected, atol=1e-12)
    # Vectorised over robots with one interval: every result points into free space.
    u = Rule("relative", interval=(0.05, 3.0)).apply(alpha, t, d, rng)
    assert np.all((u > 0) & (u < math.pi))


def test_non_deterministic_rules_draw_inside_interval():
    alpha = np.full(5000, 1.0)
    t = np.tile([1.0, 0.0], (5000, 1))
    d = -heading_vectors(t, alpha)
    rule = Rule("fixed", interval=(0.4, 0.9))
    u1 = rule.apply(alpha, t, d, np.random.default_rng(5))
    u2 = rule.apply(alpha, t, d, np.random.default_rng(5))
    np.testing.assert_array_equal(u1, u2)
    assert u1.min() >= 0.4 and u1.max() <= 0.9
    assert u1.min() < 0.41 and u1.max() > 0.89  # spread over the whole interval
    assert not rule.deterministic and Rule("fixed", theta=0.5).deterministic


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"kind": "bogus", "theta": 0.5}, "unknown bounce rule"),
    ({"kind": "fixed"}, "exactly one"),
    ({"kind": "fixed", "theta": 0.5, "interval": (0.1, 0.2)}, "exactly one"),
    ({"kind": "fixed", "theta": 0.0}, "not an angle"),
    ({"kind": "monotonic", "theta": math.pi}, "not an angle"),
    ({"kind": "relative", "interval": (0.5, 0.2)}, "lo > hi"),
    ({"kind": "fixed", "interval": (0.5, 4.0)}, "not an angle"),
    ({"kind": "specular", "theta": 0.5}, "no theta"),
])
def test_rule_validation(kwargs, words):
    with pytest.raises(InvalidQueryError, match=words):
        Rule(**kwargs)


# ------------------------------------------------------------- billiards in rectangles
def _fold(u: np.ndarray, length: float) -> np.ndarray:
    """Position in [0, L] of the unfolded coordinate u (reflection across multiples of L)."""
    return length - np.abs(np.mod(u, 2 * length) - length)


@pytest.mark.parametrize(("w", "h"), [(3, 2), (4, 3)])
def test_specular_45_degrees_returns_after_unfolding_count(w, h):
    """Unfold the rectangle: a 45° billiard path becomes the line (x0 + t, t). It is back at
    its start point with its start direction first when t = lcm(2W, 2H); on the way it
    meets t/W vertical and t/H horizontal walls (x0 = 1.5 keeps it off the corners, since
    1.5 + t is never an integer when t is), so it returns after lcm(2W,2H)/W +
    lcm(2W,2H)/H bounces: 4 + 6 = 10 for 3 x 2, 6 + 8 = 14 for 4 x 3."""
    scale = 100.0
    env = Environment([(0, 0), (w * scale, 0), (w * scale, h * scale), (0, h * scale)])
    period = math.lcm(2 * w, 2 * h)
    count = period // w + period // h
    assert count == {(3, 2): 10, (4, 3): 14}[(w, h)]
    x0 = 1.5 * scale
    r = rollout(env, Rule("specular"), start_edge=0, start_positions=[x0],
                first_heading=math.pi / 4, bounces=2 * count)
    pts = r.points[0]
    np.testing.assert_allclose(pts[count], pts[0], atol=1e-9 * scale)
    np.testing.assert_allclose(pts[2 * count], pts[0], atol=1e-9 * scale)
    gaps = np.hypot(*(pts[1:count] - pts[0]).T)
    assert gaps.min() > 1e-3 * scale, "no earlier return"
    assert r.alive.all()
    # Every contact, predicted by unfolding: walls are met at t = k·W·s - x0 and t = k·H·s.
    tmax = period * scale
    tv = np.arange(1, 2 * period) * w * scale - x0
    th = np.arange(1, 2 * period) * h * scale
    times = np.sort(np.r_[tv[(tv > 0) & (tv <= tmax)], th[th <= tmax]])
    assert len(times) == count
    predicted = np.c_[_fold(x0 + times, w * scale), _fold(times, h * scale)]
    np.testing.assert_allclose(pts[1:count + 1], predicted, atol=1e-9 * scale)


def test_specular_general_slope_matches_unfolding():
    # Heading atan(1/2) from (150, 0) in a 500 x 300 box: unfolded line (150 + 2s, s). It
    # never meets a corner: 150 + 2s = 500k with s = 300l needs 3 + 12l = 10k (odd = even).
    env = Environment([(0, 0), (500, 0), (500, 300), (0, 300)])
    r = rollout(env, Rule("specular"), start_edge=0, start_positions=[150.0],
                first_heading=math.atan2(1, 2), bounces=25)
    sv = (np.arange(1, 40) * 500 - 150) / 2
    sh = np.arange(1, 40) * 300.0
    s = np.sort(np.r_[sv, sh])[:25]
    predicted = np.c_[_fold(150 + 2 * s, 500), _fold(s, 300)]
    np.testing.assert_allclose(r.points[0, 1:], predicted, atol=1e-7)


# ------------------------------------------------------------ Theorem 1 limit cycles
def _interior_angles(ring: np.ndarray) -> np.ndarray:
    """φ_i, the interior angle at vertex i of a CCW ring."""
    to_prev = np.roll(ring, 1, axis=0) - ring
    to_next = np.roll(ring, -1, axis=0) - ring
    cos = np.einsum("ij,ij->i", to_prev, to_next) / (np.hypot(*to_prev.T) * np.hypot(*to_next.T))
    return np.arccos(np.clip(cos, -1, 1))  # convex polygon: every angle below π


def _lemma3_bound(ring: np.ndarray) -> float:
    """Lemma 3: θ < min(min_i ∠v_{i+2} v_i v_{i+1}, min_i (π/2 − φ_i/2))."""
    v1, v2 = np.roll(ring, -1, axis=0) - ring, np.roll(ring, -2, axis=0) - ring
    cos = np.einsum("ij,ij->i", v1, v2) / (np.hypot(*v1.T) * np.hypot(*v2.T))
    reach = np.arccos(np.clip(cos, -1, 1)).min()
    return float(min(reach, (math.pi / 2 - _interior_angles(ring) / 2).min()))


def _d_fp(ring: np.ndarray, theta: float) -> float:
    """Theorem 1, eq. (1): the limit cycle's distance from v_0 along e_0.

    d_FP = Σ_j (-1)^(n-j-1) ℓ_j Π_{k=j}^{n-1} C_k / (1 - (-1)^n Π_k C_k), with
    C_k = C(θ, φ_{k,k+1}) = sin θ / sin(θ + φ_{k,k+1}), φ_{k,k+1} the interior angle at the
    vertex shared by e_k and e_{k+1} (vertex k + 1).
    """
    n = len(ring)
    lengths = np.hypot(*(np.roll(ring, -1, axis=0) - ring).T)
    phi = np.roll(_interior_angles(ring), -1)  # phi[k] = angle at vertex k + 1
    c = math.sin(theta) / np.sin(theta + phi)
    num = sum((-1) ** (n - j - 1) * lengths[j] * np.prod(c[j:]) for j in range(n))
    return float(num / (1 - (-1) ** n * np.prod(c)))


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.9])
def test_fixed_rule_converges_to_theorem1_limit_cycle(convex_model, fraction):
    env = convex_model
    ring = env.outer
    n = len(ring)
    theta = fraction * _lemma3_bound(ring)
    lengths = env.edge_length
    c = math.sin(theta) / np.sin(theta + np.roll(_interior_angles(ring), -1))
    lap = float(np.prod(c))
    assert lap < 1
    laps = int(math.ceil(math.log(1e-14) / math.log(lap))) + 2
    starts = np.linspace(0.02, 0.98, 15) * lengths[0]
    r = rollout(env, Rule("fixed", theta=theta), start_edge=0, start_positions=starts,
                bounces=n * laps)
    assert r.alive.all()
    # Lemma 3: the robot visits every edge in counter-clockwise order, from anywhere.
    expected_edges = np.arange(n * laps + 1) % n
    assert (r.edges == expected_edges).all()
    # Theorem 1 on every edge (re-index the ring so that edge j is e_0).
    for j in range(n):
        d_fp = _d_fp(np.roll(ring, -j, axis=0), theta)
        final = r.positions[:, n * (laps - 1) + j]
        np.testing.assert_allclose(final, d_fp, rtol=1e-9, atol=1e-12 * env.scale)
    # Corollary 3: the distance to the fixed point shrinks by the lap contraction Π C_k.
    # (One lap only: after two, strong contractions leave float noise, not a signal.)
    d0 = _d_fp(ring, theta)
    err0, err1 = np.abs(r.positions[:, 0] - d0), np.abs(r.positions[:, n] - d0)
    assert err1.min() > 1e-6 * env.scale * lap
    np.testing.assert_allclose(err1 / err0, lap, rtol=1e-6)


# ----------------------------------------------------------------- brute-force checks
@pytest.mark.parametrize("name", ["office", "two_holes", "office_walls", "comb", "two_rooms"])
@pytest.mark.parametrize("kind", ["fixed", "relative", "monotonic"])
def test_every_flight_stays_in_free_space(load_model, name, kind):
    env = load_model(name)
    poly = env.polygon()
    rule = Rule(kind, interval=(0.2, 2.9))
    starts = np.linspace(0.05, 0.95, 12) * env.edge_length[0]
    r = rollout(env, rule, start_edge=0, start_positions=starts, bounces=25, seed=3)
    assert r.alive.all()
    assert np.all((r.headings > 0) & (r.headings < math.pi))
    for i in range(r.robots):
        for k in range(r.bounces + 1):
            p = env.point_at(int(r.edges[i, k]), float(r.positions[i, k]))
            np.testing.assert_allclose(p, r.points[i, k], atol=1e-9 * env.scale)
        for k in range(r.bounces):
            a, b = r.points[i, k], r.points[i, k + 1]
            flight = LineString([a, b])
            # Inside the closed free space, and meeting the boundary only at its two ends.
            assert poly.buffer(1e-7 * env.scale).covers(flight)
            inner = LineString([a + 1e-6 * (b - a), b - 1e-6 * (b - a)])
            assert not inner.intersects(poly.boundary), (name, i, k)


def test_rollout_invariant_under_similarity(load_model):
    env = load_model("two_holes")
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    moved = env.transformed(rot, offset=(1000.0, -50.0), scale=3.0)
    starts = [20.0, 150.0, 280.0]
    kw = {"start_edge": 0, "bounces": 20, "seed": 4}
    rule = Rule("relative", interval=(0.3, 2.5))
    a = rollout(env, rule, start_positions=starts, **kw)
    b = rollout(moved, rule, start_positions=3 * np.array(starts), **kw)
    assert (a.edges == b.edges).all()
    np.testing.assert_allclose(b.positions, 3 * a.positions, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.headings, a.headings, atol=1e-9)


def test_rollout_deterministic_and_default_heading(load_model):
    env = load_model("heptagon")
    rule = Rule("fixed", interval=(0.2, 0.5))
    a = rollout(env, rule, start_edge=2, start_positions=[10.0, 40.0], bounces=8, seed=9)
    b = rollout(env, rule, start_edge=2, start_positions=[10.0, 40.0], bounces=8, seed=9)
    np.testing.assert_array_equal(a.points, b.points)
    assert a.points.shape == (2, 9, 2) and a.edges.shape == (2, 9)
    assert np.all((a.headings >= 0.2) & (a.headings <= 0.5))
    fixed = rollout(env, Rule("fixed", theta=0.3), start_edge=2, start_positions=[10.0],
                    bounces=3)
    np.testing.assert_allclose(fixed.headings, 0.3)


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"start_edge": 7}, "edge 7 does not exist"),
    ({"start_positions": [150.0]}, "outside edge 0"),
    ({"first_heading": 3.5}, "not an angle"),
    ({"bounces": -1}, "bounces"),
])
def test_rollout_bad_input(load_model, kwargs, words):
    env = load_model("square")
    args = {"start_edge": 0, "start_positions": [50.0], "bounces": 3} | kwargs
    with pytest.raises(InvalidQueryError, match=words):
        rollout(env, Rule("fixed", theta=0.5), **args)
    with pytest.raises(InvalidQueryError, match="first_heading"):
        rollout(env, Rule("specular"), start_edge=0, start_positions=[5.0], bounces=2)


# --------------------------------------------------------------------- run_schedule
def test_schedule_proposition2_adjacent_edges_of_square(load_model):
    """Prop. 2 for e0 -> e1 of a square: θ_l = ∠v2 v0 v1 = π/4 and θ_r = 0, so any θ in
    (0, π/4) takes every point of e0 to e1; slightly above π/4 some start points miss."""
    env = load_model("square")
    safe = run_schedule(env, start_edge=0, start_positions=(0.0, 100.0),
                        intervals=[(1e-3, math.pi / 4 - 1e-3)] * 4, robots=3000, seed=2)
    assert (safe.edges == [0, 1, 2, 3, 0]).all()
    assert np.isnan(safe.headings[:, -1]).all()
    unsafe = run_schedule(env, start_edge=0, start_positions=(0.0, 100.0),
                          intervals=[(math.pi / 4 + 0.05, math.pi / 4 + 0.1)], robots=3000,
                          seed=2)
    missed = unsafe.edges[:, 1] != 1
    assert missed.any() and (~missed).any()
    # From (x, 0) at θ > π/4 the ray meets x = 100 at height (100 - x) tan θ: it misses e1
    # (height above 100) exactly when x < 100 - 100 / tan θ.
    x, th = unsafe.positions[:, 0], unsafe.headings[:, 0]
    assert (missed == (x < 100 - 100 / np.tan(th))).all()


def test_schedule_stage_intervals_and_constant(load_model):
    env = load_model("pentagon")
    ivals = [(0.1, 0.2), (0.3, 0.4), (0.5, 0.6)]
    r = run_schedule(env, start_edge=0, start_positions=(5.0, 100.0), intervals=ivals,
                     robots=500, seed=1)
    assert r.points.shape == (500, 4, 2)
    for k, (lo, hi) in enumerate(ivals):
        assert np.all((r.headings[:, k] >= lo) & (r.headings[:, k] <= hi))
    assert np.all((r.positions[:, 0] >= 5.0) & (r.positions[:, 0] <= 100.0))
    const = run_schedule(env, start_edge=0, start_positions=(5.0, 100.0), intervals=ivals,
                         robots=500, seed=1, constant=True)
    h = const.headings[:, :-1]
    assert np.all(h == h[:, :1]) and np.all((h >= 0.1) & (h <= 0.2))
    assert np.ptp(h[:, 0]) > 0.05  # one draw per robot, different robots differ
    explicit = run_schedule(env, start_edge=0, start_positions=[10.0, 20.0],
                            intervals=[(0.2, 0.2)], seed=0)
    assert explicit.robots == 2 and np.all(explicit.headings[:, 0] == 0.2)


@pytest.mark.parametrize(("kwargs", "words"), [
    ({"intervals": []}, "non-empty"),
    ({"intervals": [(0.5, 0.2)]}, "stage 0"),
    ({"intervals": [(0.1, 0.2), (0.0, 0.2)]}, "stage 1"),
    ({"robots": 0}, "robots"),
    ({"start_positions": (50.0, 10.0)}, "lo > hi"),
])
def test_schedule_bad_input(load_model, kwargs, words):
    args = {"start_edge": 0, "start_positions": (10.0, 50.0), "intervals": [(0.1, 0.2)],
            "robots": 5} | kwargs
    with pytest.raises(InvalidQueryError, match=words):
        run_schedule(load_model("square"), **args)


def test_robots_driven_into_a_corner_stay_alive(load_model):
    """A plan alternating e0 -> e3 -> e0 of the square contracts the robots into the corner
    v0 = (0, 0): by the law of sines the distance x to v0 becomes x·tan(π − θ) on the left
    transition e0 -> e3 and x·tan θ on the right one e3 -> e0. After 20 stages the robots
    are ~1e-11 from the corner, far below the environment tolerance (1e-7 here) but above
    float resolution (~1e-14 at coordinates of size 100): the simulator must still follow
    them (with a tolerance-based ray shooter they were lost as "escaped")."""
    env = load_model("square")
    ivals = [(2.8, 3.0), (0.15, 0.3)] * 10
    r = run_schedule(env, start_edge=0, start_positions=(20.0, 80.0), intervals=ivals,
                     robots=400, seed=6)
    assert r.alive.all()
    assert (r.edges == np.r_[[0, 3] * 10, 0]).all()
    x = r.positions[:, 0].copy()
    for k in range(len(ivals)):
        th = r.headings[:, k]
        x = x * (np.tan(math.pi - th) if k % 2 == 0 else np.tan(th))
        # Absolute float error ~1e-14·scale per contact (positions are measured from a
        # segment's start vertex, which for e3 is the far end).
        np.testing.assert_allclose(np.hypot(*r.points[:, k + 1].T), x, rtol=1e-9,
                                   atol=1e-14 * env.scale)
    assert x.max() < 1e-9 * env.scale
