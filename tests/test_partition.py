"""Algorithm 1: known answers, and the defining property checked by brute force."""

from __future__ import annotations

import json

import numpy as np
import pytest
from oracles import visible_vertex_sets

from synth.partitioning import partition


def _has_point(points, target, tol=1e-9):
    return bool((np.hypot(*(np.asarray(points) - target).T) < tol).any())


@pytest.mark.parametrize("name", ["square", "pentagon", "heptagon"])
def test_convex_models_get_no_new_vertex(load_model, name):
    env = load_model(name)
    p = partition(env)
    assert p.n_segments == env.n_edges
    assert len(p.inserted) == 0


def test_l_shape_inserted_points_by_hand(load_model):
    # Reflex vertex r = (80, 80).  Rays from the vertices that see r, continued past r:
    #   (200, 80) -> (0, 80);  (80, 200) -> (80, 0);
    #   (200, 0) -> slope -2/3 past r meets x = 0 at y = 80 + 80 * 2/3 = 133.33;
    #   (0, 200) -> by symmetry meets y = 0 at x = 133.33;
    #   (0, 0) -> past r the ray enters the exterior notch: no point.
    p = partition(load_model("l_shape"))
    expected = [(0, 80), (80, 0), (0, 400 / 3), (400 / 3, 0)]
    assert len(p.inserted) == 4
    for q in expected:
        assert _has_point(p.inserted, q), q
    assert p.n_segments == 10


def test_comb_inserted_points_by_hand(load_model):
    # Six reflex corners on y = 80.  The line y = 80 runs through all of them and along the
    # gap bottoms; continued past the outermost corners it meets the side walls at (0, 80) and
    # (420, 80).  From (420, 200) through (360, 80) (slope 2) the ray meets y = 0 at x = 320;
    # from (0, 200) through (60, 80) it meets y = 0 at x = 100.  From (300, 200) through
    # (240, 80) it meets y = 0 at x = 200.
    p = partition(load_model("comb"))
    for q in [(0, 80), (420, 80), (320, 0), (100, 0), (200, 0)]:
        assert _has_point(p.inserted, q), q
    # Aligned events give no duplicate vertex and no zero-length segment.
    assert p.seg_length.min() > 1e-6
    pts = np.round(p.seg_start, 9)
    assert len(np.unique(pts, axis=0)) == len(pts)


def test_inserted_points_lie_on_their_edges(any_model):
    env = any_model
    p = partition(env)
    a = env.edge_start[p.seg_edge]
    b = env.edge_end[p.seg_edge]
    for q in (p.seg_start, p.seg_end):
        d, r = b - a, q - a
        cross = d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0]
        assert np.all(np.abs(cross) / env.edge_length[p.seg_edge] <= 1e-9 * env.scale)
    # Segments chain: each ends where the next starts, and lengths add up to the perimeter.
    assert np.allclose(p.seg_end, p.seg_start[p.seg_next], atol=1e-9 * env.scale)
    assert np.isclose(p.seg_length.sum(), env.perimeter)
    # Offsets along each original edge are increasing and start at 0.
    for e in range(env.n_edges):
        ids = p.segments_of_edge(e)
        assert p.seg_offset[ids[0]] == 0.0
        assert np.all(np.diff(p.seg_offset[ids]) > 0)


def test_two_rooms_has_27_segments_in_paper_order(two_rooms):
    p = partition(two_rooms)
    assert p.n_segments == 27
    assert np.allclose(p.seg_start[0], (0, 0))
    # (200, 0): the ray from the reflex vertex (1700, 500) through the reflex vertex (800, 200)
    # (slope 1/3) meets the floor at x = 800 - 600 = 200, so segment 1 starts there.
    assert np.allclose(p.seg_start[1], (200, 0))
    # Segment 17 starts at the corridor's upper right corner and segment 16 ends there.
    assert np.allclose(p.seg_start[17], (1700, 500))
    assert np.allclose(p.seg_end[16], (1700, 500))


def test_two_rooms_matches_paper_figure_labels(two_rooms, shared_dir):
    """The reference implementation's vertex labels are the paper's Fig. 11 labels."""
    path = shared_dir / "reference" / "bounce_viz" / "paper_two_rooms_example.json"
    if not path.exists():
        pytest.skip("reference example absent")
    ref = np.array(json.loads(path.read_text())["partitioned_polygon_vertices"])
    p = partition(two_rooms)
    assert p.seg_start.shape == ref.shape
    assert np.allclose(p.seg_start, ref, atol=1e-6)


def test_two_holes_partition(load_model):
    env = load_model("two_holes")
    p = partition(env)
    # The square hole [60, 120]^2: its sides, continued past its corners (reflex as seen
    # from free space), meet the walls at x = 60, x = 120 (floor and ceiling) and y = 60,
    # y = 120 (left wall); to the right, y = 60 and y = 120 meet the triangle's edge from
    # (180, 50) to (220, 150) at x = 180 + 40 * (y - 50) / 100, i.e. 184 and 208.
    for q in [(60, 0), (60, 200), (120, 0), (120, 200), (0, 60), (0, 120), (184, 60),
              (208, 120)]:
        assert _has_point(p.inserted, q), q
    # Every ring keeps its own segments, in ring order, and holes are partitioned too.
    for g in range(len(env.rings)):
        ids = np.nonzero(p.seg_ring == g)[0]
        assert len(ids) >= len(env.rings[g])
        assert np.all(np.diff(ids) == 1)
    assert (p.seg_ring > 0).sum() > sum(len(h) for h in env.holes)


# --------------------------------------------------------------- defining property
@pytest.mark.parametrize("name", ["l_shape", "comb", "simple_bit", "two_rooms", "two_holes",
                                  "doorway"])
def test_visible_vertex_set_constant_inside_each_segment(load_model, name):
    env = load_model(name)
    p = partition(env)
    frac = np.linspace(0.03, 0.97, 9)
    for s in range(p.n_segments):
        pts = p.seg_start[s] + frac[:, None] * (p.seg_end[s] - p.seg_start[s])
        sets = visible_vertex_sets(env, pts)
        assert len(set(sets)) == 1, f"{name}: segment {s} sees different vertex sets"


@pytest.mark.parametrize("name", ["l_shape", "comb", "simple_bit", "two_rooms", "two_holes"])
def test_visible_vertex_set_changes_at_inserted_vertices(load_model, name):
    env = load_model(name)
    p = partition(env)
    h = 1e-4 * env.scale
    for s in np.nonzero(p.start_inserted)[0]:
        q = p.seg_start[s]
        before = q - h * (p.seg_end[p.seg_prev[s]] - p.seg_start[p.seg_prev[s]]) / p.seg_length[
            p.seg_prev[s]]
        after = q + h * (p.seg_end[s] - p.seg_start[s]) / p.seg_length[s]
        a, b = visible_vertex_sets(env, np.array([before, after]))
        assert a != b, f"{name}: no visibility change at inserted vertex {q}"


def test_partition_invariant_under_similarity(load_model):
    env = load_model("two_rooms")
    base = partition(env)
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    for kw in ({"offset": (1234.5, -77.0)}, {"matrix": rot}, {"scale": 1e-3}, {"scale": 1e6}):
        moved = env.transformed(**kw)
        p = partition(moved)
        assert p.n_segments == base.n_segments
        s = kw.get("scale", 1.0)
        assert np.allclose(p.seg_length, s * base.seg_length, rtol=1e-9)


def test_edge_positions_map_to_the_nearest_segment(any_model):
    """from_edge_positions agrees with locate_many (nearest boundary point) everywhere,
    including exactly at every segment start."""
    env = any_model
    p = partition(env)
    rng = np.random.default_rng(0)
    e = rng.integers(0, env.n_edges, 5000)
    pos = rng.uniform(0, 1, 5000) * env.edge_length[e]
    e, pos = np.r_[e, p.seg_edge], np.r_[pos, p.seg_offset]
    seg, s = p.from_edge_positions(e, pos)
    pts = env.edge_start[e] + (env.edge_end[e] - env.edge_start[e]) * (
        pos / env.edge_length[e])[:, None]
    ref, ref_s = p.locate_many(pts)
    np.testing.assert_array_equal(seg, ref)
    np.testing.assert_allclose(s, ref_s, atol=1e-9 * env.scale)


# ------------------------------------------------ issue 12: output-sensitive visibility
def _same_partition(env):
    from synth.partitioning import _partition, _visible_pairs_all

    fast, brute = partition(env), _partition(env, _visible_pairs_all)
    assert fast.n_segments == brute.n_segments
    for name in ("seg_start", "seg_end", "seg_edge", "seg_offset", "seg_next", "seg_prev",
                 "inserted", "start_inserted"):
        assert np.array_equal(getattr(fast, name), getattr(brute, name)), name


def test_partition_equals_all_pairs_oracle_on_models(any_model):
    """The ray-shooting visibility gives the same P' as every pair against every edge."""
    _same_partition(any_model)


def test_vertex_visibility_equals_all_pairs_oracle(any_model):
    """Pair by pair, not only through the partition: every (reflex, vertex) pair."""
    from synth.partitioning import _visible_pairs, _visible_pairs_all

    env = any_model
    n = env.n_edges
    r = np.repeat(np.arange(n), n)
    v = np.tile(np.arange(n), n)
    keep = r != v
    r, v = r[keep], v[keep]
    assert np.array_equal(_visible_pairs(env, r, v), _visible_pairs_all(env, r, v))


def test_exact_blocking_test_equals_the_oracle_on_every_open_pair(any_model):
    """_blocked_near alone, on every vertex pair whose end wedges are open (not only the
    few the ray leaves to it, which are almost never blocked): blocked exactly where
    every pair against every edge says not visible. Its crossing test decides most of
    these pairs, so a crossing it missed would show here."""
    from synth.partitioning import _blocked_near, _visible_pairs_all, inside_wedge

    env = any_model
    n = env.n_edges
    r, v = np.repeat(np.arange(n), n), np.tile(np.arange(n), n)
    keep = r != v
    r, v = r[keep], v[keep]
    P = env.vertices
    open_ = (inside_wedge(env, r, P[v], strict=False)
             & inside_wedge(env, v, P[r], strict=False))
    r, v = r[open_], v[open_]
    want = ~_visible_pairs_all(env, r, v)
    assert np.array_equal(_blocked_near(env, r, v), want)
    assert want.any() or not env.holes      # a hole blocks some pair: the test is not idle


def test_partition_equals_all_pairs_oracle_on_corpus(reference_dir):
    paths = sorted((reference_dir / "models").glob("*.json"))
    assert paths
    for path in paths:
        from synth.model_files import load_environment

        _same_partition(load_environment(path))


def test_warehouse_grid_walk_terminates(shared_dir):
    """A ray entering a grid cell exactly at its corner once looped forever in the grid walk
    (clearance-1 'jumps' of length zero); the warehouse map's partition hit it."""
    from synth.environment import Environment
    from synth.model_files import load_environment
    from synth.raycast import ray_shoot

    path = shared_dir / "maps" / "warehouse.yaml"
    if not path.exists():
        pytest.skip("warehouse map absent")
    full = load_environment(path)
    env = Environment(full.outer, full.holes[:15])
    o = np.repeat([[3.11, 17.0]], 200, axis=0)
    d = np.repeat([[-3.37 - 3.11, 12.14 - 17.0]], 200, axis=0)
    hits = ray_shoot(env.edge_start, env.edge_end, o, d, next_index=env.edge_next,
                     tol=env.tolerance)
    dense = ray_shoot(env.edge_start, env.edge_end, o[:1], d[:1], next_index=env.edge_next,
                      tol=env.tolerance)
    assert (hits.segment == dense.segment[0]).all()
    assert np.allclose(hits.distance, dense.distance[0])


def test_partition_from_its_own_cuts_is_the_partition_and_off_edge_cuts_are_refused(load_model):
    from synth.errors import InvalidQueryError
    from synth.partitioning import partition_from_cuts

    env = load_model("office")
    part = partition(env)
    cut = part.start_inserted
    assert cut.any()
    # In any order: the layout sorts each edge's cuts.
    rev = slice(None, None, -1)
    laid = partition_from_cuts(env, part.seg_edge[cut][rev], part.seg_offset[cut][rev])
    for name in ("seg_start", "seg_end", "seg_edge", "seg_offset", "seg_next", "inserted"):
        assert getattr(laid, name).tobytes() == getattr(part, name).tobytes(), name
    tol = env.tolerance
    for e, off in ((0, 0.5 * tol), (0, env.edge_length[0]), (env.n_edges, 1.0), (0, np.nan)):
        with pytest.raises(InvalidQueryError, match="cut 0 .* is not inside an edge"):
            partition_from_cuts(env, np.array([e]), np.array([off]))
