"""The midpoint sweep (synth.visibility.seen_edges, candidate_pairs) against its reference.

``seen_edges`` shoots only some of the sweep's rays and infers the others' answers
(``_sweep_block``); ``_seen_edges_reference`` shoots one ray per angular gap, as the sweep was
first written, and ``_candidate_pairs_reference`` builds the pairs by the sparse product with
the segment-of-edge matrix. The fast path must give the same matrices on every input, and
every gap answer it infers must be the answer ``ray_shoot`` gives for that gap's ray.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from synth import visibility as vis
from synth.environment import Environment
from synth.errors import InvalidEnvironmentError
from synth.generate import random_star, rooms_and_corridors, worst_case
from synth.model_files import load_environment, model_names
from synth.partitioning import partition
from synth.raycast import ray_shoot

WAREHOUSE = Path(__file__).resolve().parents[2] / "shared" / "maps" / "warehouse.yaml"


def _frames(part):
    t = (part.seg_end - part.seg_start) / part.seg_length[:, None]
    return 0.5 * (part.seg_start + part.seg_end), t, np.asarray(part.seg_edge)


def _same(a, b):
    assert a.shape == b.shape
    assert (a != b).nnz == 0, f"{(a != b).nnz} entries differ"


def _check_part(part, every=1):
    """Both matrices equal to the reference's, and every inferred gap answer right (on
    every ``every``-th point)."""
    env = part.env
    o, t, ex = _frames(part)
    A = vis.seen_edges(env, o, t, exclude=ex)
    _same(A, vis._seen_edges_reference(env, o, t, exclude=ex))
    _same(vis.candidate_pairs(part), vis._candidate_pairs_reference(part))
    _check_inferred(env, o[::every], t[::every], ex[::every])
    return A


def _check_inferred(env, o, t, ex):
    """Shoot every gap's ray (as the reference does) and compare with what the sweep
    recorded for it: an inferred gap must be a hit on that edge's interior, so it adds
    nothing the matrix does not already hold through the shot rays."""
    near = vis._near_other_edge(env, o, ex, vis._NEAR_EDGE * env.tolerance)
    _, _, info = vis._sweep_block(env, o, t, ex, ~near, detail=True)
    if not info:
        return
    r, c = info["r"], info["c"]
    knots = vis._angular_knots_reference(env.vertices, o, t, env.tolerance)
    mid = 0.5 * (knots[r, c] + knots[r, c + 1])
    d = (np.cos(mid)[:, None] * t[r]
         + np.sin(mid)[:, None] * np.stack([-t[r, 1], t[r, 0]], axis=1))
    hits = ray_shoot(env.edge_start, env.edge_end, o[r], d, next_index=env.edge_next,
                     exclude=ex[r], tol=env.tolerance)
    inf = ~info["shot"]
    tol = env.tolerance
    seg, pos = hits.segment[inf], hits.position[inf]
    assert (info["edge"][inf] == seg).all()
    assert ((pos > 2 * tol) & (pos < env.edge_length[seg] - 2 * tol)).all()


@pytest.mark.parametrize("name", model_names())
def test_sweep_matches_reference_on_models(name):
    _check_part(partition(load_environment(name)))


def test_corpus_sample_matches_reference(reference_dir):
    files = sorted((reference_dir / "models").glob("*.json"))
    for f in files[::9]:
        _check_part(partition(load_environment(f)))


def _star_with_holes(seed: int) -> Environment:
    """A random star (radius about 100) with a few random triangles and boxes inside."""
    rng = np.random.default_rng(seed)
    for attempt in range(50):
        outer = random_star(int(rng.integers(12, 40)), irregularity=0.3, spikiness=0.1,
                            seed=seed * 100 + attempt).outer
        holes = []
        for _ in range(int(rng.integers(1, 6))):
            c = rng.uniform(-45, 45, 2)
            k = int(rng.choice([3, 4, 5]))
            ang = np.sort(rng.uniform(0, 2 * np.pi, k))
            rad = rng.uniform(2, 9, k)
            holes.append(c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
        try:
            return Environment(outer, holes)
        except InvalidEnvironmentError:
            continue
    raise AssertionError("no valid polygon with holes drawn")


@pytest.mark.parametrize("seed", range(6))
def test_random_polygons_with_holes_match_reference(seed):
    env = _star_with_holes(seed)
    assert len(env.holes) >= 1
    _check_part(partition(env))


@pytest.mark.parametrize("make", [lambda: worst_case(6), lambda: worst_case(10),
                                  lambda: rooms_and_corridors(6, seed=1),
                                  lambda: random_star(60, irregularity=0.5, spikiness=0.5,
                                                      seed=2)])
def test_generated_polygons_match_reference(make):
    # The paper's worst case (every reflex vertex sees every other), corridors, spiky stars.
    _check_part(partition(make()))


def test_sweep_shortcut_is_taken():
    # The equality tests mean something only if most gaps are inferred, not shot.
    part = partition(load_environment("office"))
    o, t, ex = _frames(part)
    near = vis._near_other_edge(part.env, o, ex, vis._NEAR_EDGE * part.env.tolerance)
    _, _, info = vis._sweep_block(part.env, o, t, ex, ~near, detail=True)
    assert info["shot"].mean() < 0.5


def test_arbitrary_points_tangents_and_chunks_match_reference():
    # Points off the boundary, tangents that are not unit vectors (the shortcut is then
    # refused), points near other edges, and one point per block.
    env = load_environment("two_holes")
    rng = np.random.default_rng(3)
    poly = env.polygon()
    lo, hi = np.array(poly.bounds[:2]), np.array(poly.bounds[2:])
    pts = rng.uniform(lo, hi, (200, 2))
    from shapely import contains_xy

    pts = pts[contains_xy(poly, pts[:, 0], pts[:, 1])]
    ang = rng.uniform(0, 2 * np.pi, len(pts))
    t = np.column_stack([np.cos(ang), np.sin(ang)])
    scale = np.where(rng.random(len(pts)) < 0.3, 2.0, 1.0)[:, None]
    ex = rng.integers(-1, env.n_edges, len(pts))
    for tt in (t, t * scale):
        want = vis._seen_edges_reference(env, pts, tt, exclude=ex)
        _same(vis.seen_edges(env, pts, tt, exclude=ex), want)
        _same(vis.seen_edges(env, pts, tt, exclude=ex, chunk=1), want)
    # Points on an edge within a few tolerances of its end, next to the neighbour edge.
    tol = env.tolerance
    e = np.arange(env.n_edges)
    u = (env.edge_end - env.edge_start) / env.edge_length[:, None]
    for k in (0.5, 3.0, 20.0):
        p = env.edge_end - k * tol * u
        _same(vis.seen_edges(env, p, u, exclude=e),
              vis._seen_edges_reference(env, p, u, exclude=e))
    assert vis._near_other_edge(env, env.edge_end - 3 * tol * u, e, 8 * tol).all()


def test_angular_knots_match_reference_across_blocks():
    part = partition(load_environment("office"))
    o, t, _ = _frames(part)
    assert len(o) > vis._SWEEP_ROWS
    got = vis.angular_knots(part.env.vertices, o, t, part.env.tolerance)
    want = vis._angular_knots_reference(part.env.vertices, o, t, part.env.tolerance)
    assert np.array_equal(got, want)


def test_mutual_pairs_with_any_segment_numbering():
    # The partition numbers segments edge by edge; another numbering takes the sorting path.
    part = partition(load_environment("office"))
    o, t, ex = _frames(part)
    A = vis.seen_edges(part.env, o, t, exclude=ex)
    perm = np.random.default_rng(0).permutation(part.n_segments)
    got = vis._mutual_pairs(A[perm], ex[perm], part.env.n_edges)
    want = vis._mutual_pairs_reference(A[perm], ex[perm], part.env.n_edges)
    _same(got, want)
    assert got.has_sorted_indices
    # Brute force on a few rows: (i, j) iff i sees j's edge and j sees i's.
    Ad = A[perm].toarray()
    for i in range(0, part.n_segments, 37):
        row = np.flatnonzero(Ad[i, ex[perm]] & Ad[:, ex[perm][i]])
        assert got.indices[got.indptr[i] : got.indptr[i + 1]].tolist() == row.tolist()


@pytest.mark.slow
def test_warehouse_matches_reference():
    # The issue #12 map (15,572 segments): about 2 minutes, mostly the two references and
    # the shot-by-shot check of every 31st point.
    if not WAREHOUSE.is_file():
        pytest.skip(f"{WAREHOUSE} not present")
    part = partition(load_environment(WAREHOUSE))
    A = _check_part(part, every=31)
    assert A.shape == (15572, 1062)


def test_sweep_blocks_in_worker_processes_give_the_same_edges():
    """The graph's pool sweeps seen_edges' blocks in two forked workers (its map_blocks):
    the matrix is the in-process one, and the blocks did run through the pool."""
    from synth.graph import _pool_map

    part = partition(load_environment("office"))
    env = part.env
    o, t, _ = _frames(part)
    ex = np.asarray(part.seg_edge)
    want = vis.seen_edges(env, o, t, exclude=ex, chunk=16)
    stages = []
    got = vis.seen_edges(env, o, t, exclude=ex, chunk=16,
                         map_blocks=_pool_map(2, lambda stage, done, total, rate:
                                              stages.append((stage, done, total))))
    _same(got, want)
    assert stages[-1] == ("visibility", -(-len(o) // 16), -(-len(o) // 16)) and len(o) > 64
