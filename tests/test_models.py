"""The built-in model corpus (synth/models/*.json): every file loads, validates, is oriented,
round-trips, and each model has the property it was made for."""

from __future__ import annotations

import json
import math

import numpy as np
from shapely.geometry import Point

from synth.model_files import environment_from_dict, model_names, models_dir

EXPECTED_MODELS = {"square", "pentagon", "heptagon", "l_shape", "two_holes", "comb", "office",
                   "office_walls", "simple_bit", "two_rooms", "doorway"}


def _signed_area(ring) -> float:
    x, y = np.asarray(ring, float).T
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _interior_angles(ring) -> np.ndarray:
    """Interior angles of a CCW ring, in (0, 2π)."""
    a_in = ring - np.roll(ring, 1, axis=0)
    a_out = np.roll(ring, -1, axis=0) - ring
    turn = np.arctan2(a_in[:, 0] * a_out[:, 1] - a_in[:, 1] * a_out[:, 0],
                      np.einsum("ij,ij->i", a_in, a_out))
    return math.pi - turn


def test_expected_models_present():
    assert EXPECTED_MODELS <= set(model_names())


def test_model_files_have_provenance():
    for path in sorted(models_dir().glob("*.json")):
        data = json.loads(path.read_text())
        assert set(data) == {"name", "description", "source", "outer", "holes"}, path
        assert data["name"] == path.stem
        assert data["description"].strip() and data["source"].strip(), path


def test_model_loads_and_is_oriented(any_model):
    env = any_model
    assert _signed_area(env.outer) > 0
    for hole in env.holes:
        assert _signed_area(hole) < 0
    assert env.polygon().is_valid
    assert np.all(env.edge_length > env.tolerance)
    # Free space on the left of every directed edge (DESIGN §1), checked by shapely.
    d = env.edge_end - env.edge_start
    mid = 0.5 * (env.edge_start + env.edge_end)
    left = mid + 1e-4 * env.scale * np.c_[-d[:, 1], d[:, 0]] / env.edge_length[:, None]
    right = mid - 1e-4 * env.scale * np.c_[-d[:, 1], d[:, 0]] / env.edge_length[:, None]
    poly = env.polygon()
    assert all(poly.contains(Point(p)) for p in left)
    assert not any(poly.contains(Point(p)) for p in right)


def test_model_round_trips_through_to_dict(any_model):
    env = any_model
    data = json.loads(json.dumps(env.to_dict()))
    back = environment_from_dict(data)
    assert back.name == env.name and back.source == env.source
    np.testing.assert_array_equal(back.outer, env.outer)
    assert len(back.holes) == len(env.holes)
    for h1, h2 in zip(back.holes, env.holes, strict=True):
        np.testing.assert_array_equal(h1, h2)
    np.testing.assert_array_equal(back.edge_next, env.edge_next)


def test_boundary_coordinates_round_trip(any_model):
    env = any_model
    tol = 1e-9 * env.scale
    for e in range(env.n_edges):
        length = float(env.edge_length[e])
        for s in np.linspace(0.0, length, 41)[:-1]:
            p = env.point_at(e, s)
            e2, s2 = env.locate(p)
            assert e2 == e and abs(s2 - s) <= tol, (env.name, e, s, e2, s2)
        # The end vertex belongs to the edge that starts there.
        assert env.locate(env.edge_end[e]) == (int(env.edge_next[e]), 0.0)


def test_convex_models_are_convex(convex_model):
    assert not convex_model.reflex().any()
    assert np.all(_interior_angles(convex_model.outer) < math.pi)


def test_pentagon_is_regular(load_model):
    env = load_model("pentagon")
    assert env.n_edges == 5
    np.testing.assert_allclose(env.edge_length, env.edge_length[0], rtol=1e-9)
    np.testing.assert_allclose(_interior_angles(env.outer), 3 * math.pi / 5, rtol=1e-9)


def test_heptagon_is_irregular(load_model):
    env = load_model("heptagon")
    assert env.n_edges == 7
    assert np.ptp(env.edge_length) > 0.1 * env.edge_length.mean()


def test_reflex_counts(load_model):
    assert int(load_model("l_shape").reflex().sum()) == 1
    assert len(load_model("two_holes").holes) == 2
    assert len(load_model("office_walls").holes) >= 2


def test_comb_has_aligned_reflex_vertices(load_model):
    env = load_model("comb")
    d = env.edge_end - env.edge_start
    assert np.all((d[:, 0] == 0) | (d[:, 1] == 0)), "comb must be axis-aligned"
    reflex = env.vertices[env.reflex()]
    assert len(reflex) >= 3
    assert np.all(reflex[:, 1] == reflex[0, 1]), "reflex vertices share one line"


def test_office_is_a_large_simple_polygon(load_model):
    env = load_model("office")
    assert env.n_edges >= 40 and not env.holes
    assert int(env.reflex().sum()) >= 10


def test_simple_bit_is_paper_figure_10(load_model):
    data = json.loads((models_dir() / "simple_bit.json").read_text())
    assert data["outer"] == [[250, 250], [-100, 0], [-250, 250], [-250, -250], [150, -100],
                             [250, -250]]
    env = load_model("simple_bit")
    assert env.outer[0].tolist() == [250, 250]
    assert set(map(tuple, env.outer.tolist())) == set(map(tuple, data["outer"]))


def test_two_rooms_is_paper_figures_11_13(load_model):
    expected = [[0, 0], [800, 0], [800, 200], [1700, 300], [2160, -160], [2720, 400],
                [2160, 960], [1700, 500], [800, 600], [800, 800], [0, 800]]
    env = load_model("two_rooms")
    assert env.outer.tolist() == expected  # already counter-clockwise: kept in this order
    assert int(env.reflex().sum()) == 4


def test_doorway_cannot_be_passed_from_any_whole_wall(load_model):
    """Fig. 14's situation, checked by brute-force ray sampling.

    The model is a 400 x 300 room (walls: bottom e0, right e1, top pieces e2 and e10, left
    e11) whose exit is a 20 wide doorway at 190 <= x <= 210 into a small room above y = 310
    (edges e4..e8). Pointwise the doorway is reachable from the bottom wall, but for no
    single heading θ do the rays from ALL points of a wall pass it: so no action interval
    (which contains some θ) is a safe whole-wall transition through the doorway.
    """
    from synth.raycast import ray_shoot

    env = load_model("doorway")
    assert env.outer[2].tolist() == [400, 300] and env.outer[10].tolist() == [190, 300]
    small_room = {4, 5, 6, 7, 8}
    thetas = np.linspace(0.0, math.pi, 1441)[1:-1]
    reached_pointwise = False
    for wall in (0, 1, 2, 10, 11):
        length = float(env.edge_length[wall])
        s = np.linspace(0.0, length, 81)[1:-1]
        tangent = (env.edge_end[wall] - env.edge_start[wall]) / length
        origins = env.edge_start[wall] + s[:, None] * tangent
        th, ss = np.meshgrid(thetas, np.arange(len(s)), indexing="ij")
        c, si = np.cos(th.ravel()), np.sin(th.ravel())
        dirs = np.c_[c * tangent[0] - si * tangent[1], si * tangent[0] + c * tangent[1]]
        hits = ray_shoot(env.edge_start, env.edge_end, origins[ss.ravel()], dirs,
                         next_index=env.edge_next, exclude=np.full(len(dirs), wall))
        through = np.isin(hits.segment, list(small_room)).reshape(th.shape)
        assert not through.all(axis=1).any(), f"wall {wall} has a safe heading"
        reached_pointwise |= bool(through.any())
    assert reached_pointwise, "the doorway should be reachable from some wall point"
