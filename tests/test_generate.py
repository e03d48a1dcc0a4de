"""Random and worst-case generators (synth/generate.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.generate import random_star, rooms_and_corridors, worst_case


def _signed_area(ring) -> float:
    x, y = np.asarray(ring, float).T
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


# ------------------------------------------------------------------------ random_star
@pytest.mark.parametrize("irregularity", [0.0, 0.5, 0.99])
@pytest.mark.parametrize("spikiness", [0.0, 0.3, 0.8])
def test_random_star_valid_for_many_seeds(irregularity, spikiness):
    for seed in range(40):
        env = random_star(17, irregularity=irregularity, spikiness=spikiness, seed=seed)
        assert isinstance(env, Environment) and env.n_edges == 17
        assert env.polygon().is_valid and _signed_area(env.outer) > 0
        r = np.hypot(*env.outer.T)
        assert np.all(r >= 0.05 * 100 - 1e-9) and np.all(r <= 2 * 100 + 1e-9)
        # Star-shaped around the origin: vertices in strictly increasing angle (CCW).
        ang = np.unwrap(np.arctan2(env.outer[:, 1], env.outer[:, 0]))
        assert np.all(np.diff(ang) > 0) and ang[-1] - ang[0] < 2 * math.pi


def test_random_star_regular_when_parameters_are_zero():
    env = random_star(9, irregularity=0.0, spikiness=0.0, seed=3, radius=50.0)
    np.testing.assert_allclose(np.hypot(*env.outer.T), 50.0)
    np.testing.assert_allclose(env.edge_length, 2 * 50.0 * math.sin(math.pi / 9))


def test_random_star_angular_steps_follow_irregularity():
    # Steps are drawn in [(1 - i), (1 + i)] * 2π/n then rescaled by a factor close to 1.
    n, irr = 40, 0.3
    for seed in range(10):
        env = random_star(n, irregularity=irr, spikiness=0.0, seed=seed)
        ang = np.unwrap(np.arctan2(env.outer[:, 1], env.outer[:, 0]))
        steps = np.diff(np.r_[ang, ang[0] + 2 * math.pi]) / (2 * math.pi / n)
        assert steps.min() > (1 - irr) * 0.8 and steps.max() < (1 + irr) * 1.2
        assert steps.sum() == pytest.approx(n)


def test_random_star_deterministic_under_seed():
    a = random_star(25, irregularity=0.7, spikiness=0.5, seed=11)
    b = random_star(25, irregularity=0.7, spikiness=0.5, seed=11)
    c = random_star(25, irregularity=0.7, spikiness=0.5, seed=12)
    np.testing.assert_array_equal(a.outer, b.outer)
    assert a.source == b.source and "seed=11" in a.source
    assert not np.array_equal(a.outer, c.outer)


def test_random_star_redraws_invalid_draws():
    # irregularity 1 allows steps near 0 and, with n = 4, a step above π: some draws are
    # invalid (a few percent) and must be redrawn; every result is valid and reproducible.
    redrawn = 0
    for seed in range(100):
        env = random_star(4, irregularity=1.0, spikiness=1.0, seed=seed)
        assert env.polygon().is_valid
        again = random_star(4, irregularity=1.0, spikiness=1.0, seed=seed)
        np.testing.assert_array_equal(env.outer, again.outer)
        redrawn += not env.source.endswith("draw 0")
    assert redrawn > 0


@pytest.mark.parametrize("kwargs", [
    {"n": 2, "irregularity": 0.5, "spikiness": 0.1, "seed": 0},
    {"n": 10, "irregularity": 1.5, "spikiness": 0.1, "seed": 0},
    {"n": 10, "irregularity": 0.5, "spikiness": -1, "seed": 0},
    {"n": 10, "irregularity": 0.5, "spikiness": 0.1, "seed": -3},
])
def test_random_star_rejects_bad_parameters(kwargs):
    n = kwargs.pop("n")
    with pytest.raises(InvalidQueryError):
        random_star(n, **kwargs)


# ---------------------------------------------------------------- rooms_and_corridors
@pytest.mark.parametrize("rooms", [1, 2, 4, 7])
def test_rooms_and_corridors_valid(rooms):
    for seed in range(15):
        env = rooms_and_corridors(rooms, seed=seed)
        assert not env.holes and env.polygon().is_valid
        # Each room keeps most of its 8 corners; each corridor adds 4 vertices at most.
        assert 3 * rooms <= env.n_edges <= 8 * rooms + 4 * 2 * (rooms - 1)
        if rooms > 1:
            assert env.reflex().sum() >= 2 * (rooms - 1)  # two reflex corners per junction end


def test_rooms_are_joined_a_tree_of_rooms():
    # Room centres sit on a 100-grid: with R rooms the polygon contains R grid points and
    # each corridor joins two of them by a segment inside the polygon.
    env = rooms_and_corridors(6, seed=4)
    poly = env.polygon()
    xs = np.arange(-600, 601, 100)
    centres = [(x, y) for x in xs for y in xs if poly.contains(Point(x, y))]
    assert len(centres) == 6
    inside = sum(poly.contains(LineString([a, b]))
                 for i, a in enumerate(centres) for b in centres[i + 1:]
                 if math.dist(a, b) == 100)
    assert inside >= 5  # a spanning tree of adjacent grid cells


def test_rooms_vertices_per_room_and_determinism():
    a = rooms_and_corridors(3, seed=9, vertices_per_room=5)
    b = rooms_and_corridors(3, seed=9, vertices_per_room=5)
    np.testing.assert_array_equal(a.outer, b.outer)
    one = rooms_and_corridors(1, seed=2, vertices_per_room=11)
    assert one.n_edges == 11 and not one.reflex().any()
    with pytest.raises(InvalidQueryError):
        rooms_and_corridors(3, seed=0, vertices_per_room=3)
    with pytest.raises(InvalidQueryError):
        rooms_and_corridors(0, seed=0)


# ------------------------------------------------------------------------- worst_case
@pytest.mark.parametrize("t", [2, 3, 4, 5, 6])
def test_worst_case_counts(t):
    env = worst_case(t)
    assert env.n_edges == 4 * t + 2
    reflex = env.reflex()
    assert int(reflex.sum()) == 2 * t
    # Reflex vertices on one circle (radius 100), convex vertices outside it.
    np.testing.assert_allclose(np.hypot(*env.vertices[reflex].T), 100.0)
    assert np.all(np.hypot(*env.vertices[~reflex].T) > 100.0)


@pytest.mark.parametrize("t", [2, 4, 6])
def test_worst_case_symmetric_and_reflex_mutually_visible(t):
    env = worst_case(t)
    v = env.vertices
    mirrored = {(round(x, 9), round(-y, 9)) for x, y in v.tolist()}
    assert mirrored == {(round(x, 9), round(y, 9)) for x, y in v.tolist()}
    poly = env.polygon()
    r = v[env.reflex()]
    for i in range(len(r)):
        for j in range(i + 1, len(r)):
            seg = LineString([r[i], r[j]])
            # The chord stays in the closed polygon and touches the boundary only at its ends.
            assert poly.covers(seg)
            assert poly.exterior.intersection(seg).equals(
                LineString([r[i], r[j]]).boundary)


def test_worst_case_rejects_bad_t():
    with pytest.raises(InvalidQueryError):
        worst_case(0)
