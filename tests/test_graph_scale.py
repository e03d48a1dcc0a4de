"""Issue 12: the sweep-pruned graph equals the all-pairs graph; workers inside workers.

The sweep (:func:`synth.visibility.candidate_pairs`) only decides which pairs reach the exact
test, so the graphs must be identical: nodes, arcs, sides, and intervals to 1e-12.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing as mp

import numpy as np
import pytest
from oracles import switched_off

from synth import graph
from synth import safety as saf
from synth.generate import random_star
from synth.graph import INTERVALS, PSI, SIDE, _bounce_graph, bounce_graph
from synth.model_files import load_environment, model_names
from synth.partitioning import partition


def assert_same_graph(G0, G1):
    assert list(G0.nodes) == list(G1.nodes)
    assert set(G0.edges) == set(G1.edges)
    for u, v, a in G0.edges(data=True):
        b = G1[u][v]
        assert a[SIDE] == b[SIDE]
        assert abs(a[PSI] - b[PSI]) <= 1e-12
        assert len(a[INTERVALS]) == len(b[INTERVALS]), (u, v)
        for p, q in zip(a[INTERVALS], b[INTERVALS], strict=True):
            assert np.allclose(p, q, rtol=0, atol=1e-12), (u, v, p, q)


def _old(env):
    return _bounce_graph(env, timings=None, workers=1, sweep=False)


@pytest.mark.parametrize("name", model_names())
def test_sweep_graph_equals_all_pairs_on_models(name):
    env = load_environment(name)
    assert_same_graph(_old(env), bounce_graph(env, workers=1))


def _corpus(reference_dir, small: bool):
    from synth.partitioning import partition

    out = []
    for path in sorted((reference_dir / "models").glob("*.json")):
        env = load_environment(path)
        if (partition(env).n_segments <= 300) == small:
            out.append(env)
    return out


def test_sweep_graph_equals_all_pairs_on_small_corpus(reference_dir):
    envs = _corpus(reference_dir, small=True)
    assert len(envs) > 50
    for env in envs:
        assert_same_graph(_old(env), bounce_graph(env, workers=1))


@pytest.mark.slow
def test_sweep_graph_equals_all_pairs_on_large_corpus(reference_dir):
    for env in _corpus(reference_dir, small=False):
        assert_same_graph(_old(env), bounce_graph(env, workers=1))


def _arcs_in_child(name):
    G = bounce_graph(load_environment(name), workers=2)
    return sorted(G.edges), [G[u][v][INTERVALS] for u, v in sorted(G.edges)]


def _daemon_target(name, q):
    q.put(_arcs_in_child(name))


def test_graph_inside_a_daemonic_multiprocessing_worker():
    """A daemonic process may not fork a pool: the build falls back to one process."""
    ref = _arcs_in_child("office")
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_daemon_target, args=("office", q), daemon=True)
    p.start()
    got = q.get(timeout=600)
    p.join(timeout=60)
    assert got == ref


def test_graph_inside_a_process_pool_executor():
    ref = _arcs_in_child("office")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=mp.get_context("fork")) as ex:
        got = ex.submit(_arcs_in_child, "office").result(timeout=600)
    assert got == ref


@pytest.mark.parametrize("name, clearance", [("office", None), ("two_rooms", 2.0),
                                             ("office", 1.0)])
def test_certification_in_workers_gives_the_same_graph(monkeypatch, name, clearance):
    """Candidates certified in two worker processes (any build over the threshold; here
    forced) give the graph of one process, bit for bit."""
    import synth.graph as graph_module

    env = load_environment(name)
    seen = []
    want = bounce_graph(env, workers=1, clearance=clearance)
    monkeypatch.setattr(graph_module, "PARALLEL_MIN_CANDIDATES", 0)
    got = bounce_graph(env, workers=2, clearance=clearance,
                       progress=lambda stage, *rest: seen.append(stage))
    assert "certify" in seen
    assert list(got.edges) == list(want.edges)
    assert all(got[u][v] == d for u, v, d in want.edges(data=True))


def test_max_arcs_refuses_with_the_estimate():
    from synth.errors import InvalidQueryError

    env = load_environment("two_rooms")
    n = bounce_graph(env).number_of_edges()
    with pytest.raises(InvalidQueryError, match="max_arcs=10"):
        bounce_graph(env, max_arcs=10)
    assert bounce_graph(env, max_arcs=None).number_of_edges() == n


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("workers", [1, 2])
def test_progress_reports_every_stage_to_the_end(workers, fused, monkeypatch):
    """One worker, or the compiled batches (one process whatever the workers): both
    directions in one sweep; two workers' Python passes: a stage each."""
    monkeypatch.setattr(graph, "FUSED", fused)
    one = workers == 1 or (fused and graph._native.AVAILABLE)
    expected = {"visibility", "arcs"} if one else {"visibility", "arcs", "reverse arcs"}
    seen = []
    bounce_graph(load_environment("two_rooms"), workers=workers,
                 progress=lambda stage, done, total, rate: seen.append((stage, done, total)))
    stages = {s for s, _, _ in seen}
    assert stages == expected          # one worker: both directions in one sweep
    for st in stages:
        last = [x for x in seen if x[0] == st][-1]
        assert last[1] == last[2] > 0


# ---------------------------------------------------------------------------- disk cache
def test_cache_round_trip_gives_the_same_graph(tmp_path):
    from synth.cache import cached_bounce_graph

    env = load_environment("office")
    a = cached_bounce_graph(env, directory=tmp_path)
    b = cached_bounce_graph(env, directory=tmp_path)
    assert (a.graph["cache"], b.graph["cache"]) == ("stored", "hit")
    assert_same_graph(bounce_graph(env), b)
    assert_same_graph(a, b)


def test_cache_rebuilds_a_corrupt_or_stale_entry(tmp_path):
    from synth.cache import cached_bounce_graph, graph_key

    env = load_environment("two_rooms")
    ref = bounce_graph(env)
    cached_bounce_graph(env, directory=tmp_path)
    path = tmp_path / f"{graph_key(env)}.npz"
    path.write_bytes(path.read_bytes()[:200])            # truncated
    G = cached_bounce_graph(env, directory=tmp_path)
    assert G.graph["cache"] == "stored"
    assert_same_graph(ref, G)
    # An entry of another environment under this key (stale or tampered): never trusted.
    other = tmp_path / "other"
    cached_bounce_graph(load_environment("office"), directory=other)
    (other / f"{graph_key(load_environment('office'))}.npz").replace(path)
    G = cached_bounce_graph(env, directory=tmp_path)
    assert G.graph["cache"] == "stored"
    assert_same_graph(ref, G)
    assert cached_bounce_graph(env, directory=tmp_path).graph["cache"] == "hit"


def _stored_entry(tmp_path, name: str):
    """A model's graph (built without the cache), its cache entry's path and arrays."""
    from synth.cache import cached_bounce_graph, graph_key

    env = load_environment(name)
    cached_bounce_graph(env, directory=tmp_path)
    path = tmp_path / f"{graph_key(env)}.npz"
    with np.load(path) as z:
        arrays = {k: z[k].copy() for k in z.files}
    return env, bounce_graph(env), path, arrays


def _assert_rebuilt(tmp_path, env, ref, path, arrays):
    """The entry written with these arrays is rebuilt (never trusted), then read."""
    from synth.cache import cached_bounce_graph

    with open(path, "wb") as f:
        np.savez(f, **arrays)
    G = cached_bounce_graph(env, directory=tmp_path)
    assert G.graph["cache"] == "stored"
    assert_same_graph(ref, G)
    assert cached_bounce_graph(env, directory=tmp_path).graph["cache"] == "hit"


@pytest.mark.parametrize("defect", ["duplicate arc", "interval off every arc"])
def test_cache_rebuilds_an_entry_with_inconsistent_arrays(tmp_path, defect):
    env, ref, path, a = _stored_entry(tmp_path, "two_rooms")
    m = ref.number_of_nodes()
    if defect == "duplicate arc":
        a["aj"][1], a["ai"][1] = a["aj"][0], a["ai"][0]
    else:  # an interval whose (i, j) is no arc: a pair that does not see each other
        arcs = set(ref.edges)
        i, j = next((i, j) for i in range(m) for j in range(m) if i != j and (i, j) not in arcs)
        a["ci"][0], a["cj"][0] = i, j
    _assert_rebuilt(tmp_path, env, ref, path, a)


def test_cache_hit_lays_out_the_stored_partition_without_computing_it(tmp_path,
                                                                       monkeypatch):
    import synth.cache as cache

    env = load_environment("office")
    part = partition(env)
    assert part.start_inserted.any()                  # the office's partition adds vertices
    cache.cached_bounce_graph(env, directory=tmp_path)

    def no_partition(_env):
        raise AssertionError("partition computed on a hit")

    monkeypatch.setattr(cache, "partition", no_partition)
    G = cache.cached_bounce_graph(env, directory=tmp_path)
    assert G.graph["cache"] == "hit"
    assert_same_graph(bounce_graph(env), G)
    laid = cache._load_partition(tmp_path / f"{cache.graph_key(env)}.npz",
                                 cache.graph_key(env), env)
    for name in ("seg_start", "seg_end", "seg_length", "seg_edge", "seg_offset", "seg_next",
                 "seg_prev", "inserted", "start_inserted"):
        a, b = getattr(part, name), getattr(laid, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name


@pytest.mark.parametrize("defect", ["off the edge", "out of order", "not apart", "no cuts",
                                    "format 1"])
def test_cache_rebuilds_an_entry_with_bad_cuts(tmp_path, defect):
    env, ref, path, a = _stored_entry(tmp_path, "office")
    ce, cs = a["cut_edge"], a["cut_offset"]
    assert len(ce) >= 2
    if defect == "off the edge":
        cs[0] = env.edge_length[ce[0]] + 1.0
    elif defect == "out of order":
        a["cut_edge"], a["cut_offset"] = ce[::-1].copy(), cs[::-1].copy()
    elif defect == "not apart":
        k = int(np.flatnonzero(np.diff(ce) == 0)[0]) if (np.diff(ce) == 0).any() else None
        if k is None:   # no edge with two cuts: repeat one
            a["cut_edge"], a["cut_offset"] = np.insert(ce, 0, ce[0]), np.insert(cs, 0, cs[0])
        else:
            cs[k + 1] = cs[k]
    elif defect == "no cuts":
        del a["cut_edge"]
    else:   # an entry of the previous format: no cuts, and its header says so
        import json

        head = json.loads(bytes(a["header"]).decode())
        a["header"] = np.frombuffer(json.dumps({**head, "format": 1}).encode(), dtype=np.uint8)
        del a["cut_edge"], a["cut_offset"]
    _assert_rebuilt(tmp_path, env, ref, path, a)

def test_cache_off_and_environment_variable(tmp_path, monkeypatch):
    from synth.cache import cache_dir, cached_bounce_graph

    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    env = load_environment("square")
    assert cached_bounce_graph(env, cache=False).graph["cache"] == "off"
    assert not (tmp_path / "c").exists()
    assert cached_bounce_graph(env).graph["cache"] == "stored"


def test_directly_filled_adjacency_is_what_networkx_would_build():
    """The graph's adjacency is filled without add_edges_from: it must be the graph
    add_edges_from builds from the same arcs (same successor and predecessor order, one
    shared data dict per arc), and networkx's own algorithms must agree on it."""
    import networkx as nx

    G = bounce_graph(load_environment("office"))
    H = nx.DiGraph()
    H.add_nodes_from(G.nodes(data=True))
    H.add_edges_from((u, v, dict(d)) for u, v, d in G.edges(data=True))
    for n in G:
        assert list(G.successors(n)) == list(H.successors(n))
        assert list(G.predecessors(n)) == list(H.predecessors(n))
        for p in G.predecessors(n):
            assert G.pred[n][p] is G.succ[p][n]
    assert dict(G.in_degree()) == dict(H.in_degree())
    assert nx.number_strongly_connected_components(G) == \
        nx.number_strongly_connected_components(H)
    assert sorted(nx.reverse_view(G).edges()) == sorted(H.reverse(copy=True).edges())


@pytest.mark.parametrize("n, snap", [(1, None), (31, 0.5), (33, None), (100, 0.5),
                                     (1025, None), (5000, 0.25)])
def test_bands_are_each_bands_stable_sort(n, snap):
    """_bands at once (one lexsort) against its definition: np.array_split of the vertices
    by height into bands, each sorted by x (stable), with the band's y range widened."""
    rng = np.random.default_rng(n)
    W = rng.uniform(0, 10, (n, 2))
    if snap:
        W = np.round(W / snap) * snap                 # ties in x and in y
    tol = 1e-9
    m = saf._BOX_MARGIN * tol
    nb = max(1, min(32, n // saf._BAND_VERTICES))
    bands = np.array_split(np.argsort(W[:, 1], kind="stable"), nb)
    want = [b[np.argsort(W[b, 0], kind="stable")] for b in bands]
    order, ptr, ya, yb = saf._bands(W, tol)
    assert len(ptr) == nb + 1
    assert all(np.array_equal(order[ptr[q] : ptr[q + 1]], w) for q, w in enumerate(want))
    assert np.array_equal(order, np.concatenate(want))
    assert ptr.tolist() == [0, *np.cumsum([len(b) for b in bands]).tolist()]
    assert ya.tolist() == [float(W[b, 1].min()) - m for b in bands]
    assert yb.tolist() == [float(W[b, 1].max()) + m for b in bands]


# ------------------------------------------------------------- culled per-pair tests (#12)
def test_boxed_blockers_equal_the_dense_test():
    """Blockers evaluated only inside each hull's box are the dense test's, bit for bit,
    including points on the hull's sides, on the target's line and far outside."""
    from synth.safety import _blocker_pairs, blockers

    rng = np.random.default_rng(12)
    tol = 1e-9
    for _ in range(200):
        x_lo, x_hi = sorted(rng.uniform(-5, 5, 2))
        j0 = rng.uniform([-10, 0], [10, 10], (7, 2))
        j1 = rng.uniform([-10, 0], [10, 10], (7, 2))
        j0[0] = (x_hi, 0.0)                      # a target starting at the source's end
        W = np.vstack([rng.uniform([-15, tol], [15, 12], (30, 2)),
                       0.5 * (j0 + j1),              # on the targets
                       0.5 * (j1 + [[x_lo, 0.0]])])  # on a connecting side
        dense = blockers(W, x_lo, x_hi, j0, j1, tol)
        got = _blocker_pairs(W, x_lo, x_hi, j0, j1, tol)
        assert all(np.array_equal(p, d) for p, d in zip(got, np.nonzero(dense), strict=True))
    assert dense.any() and not dense.all()


def _dense_blocker_test(env, src, dst, lo, hi, tol):
    """The vertex-in-quadrilateral and edge-crossing tests of ``beam_is_safe`` over every
    vertex and edge (no culling), on the beams whose corner rays land."""
    from synth.transition import _proper_cross, _to_frames, landing_interval, segment_frames

    i, x_lo, x_hi = (np.asarray(v) for v in src)
    j, u_lo, u_hi = (np.asarray(v) for v in dst)
    K = len(i)
    f = segment_frames(env.edge_start[i], env.edge_end[i])
    te = (env.edge_end[j] - env.edge_start[j]) / env.edge_length[j][:, None]
    j0 = f.to_local(env.edge_start[j] + te * u_lo[:, None])
    j1 = f.to_local(env.edge_start[j] + te * u_hi[:, None])
    tj = (j1 - j0) / (u_hi - u_lo)[:, None]
    u_r, u_l = landing_interval(j0, np.arctan2(tj[:, 1], tj[:, 0]), x_lo, x_hi, lo, hi)
    h_r, h_l = j0 + u_r[:, None] * tj, j0 + u_l[:, None] * tj
    a = np.stack([x_lo, np.zeros(K)], -1)
    b = np.stack([x_hi, np.zeros(K)], -1)
    quad = np.stack([a, b, h_r, h_l], axis=1)
    verts = _to_frames(f, env.vertices)
    inside = np.ones(verts.shape[:2], dtype=bool)
    for e in range(4):
        p0 = quad[:, e][:, None, :]
        d = quad[:, (e + 1) % 4][:, None, :] - p0
        cross = d[..., 0] * (verts[..., 1] - p0[..., 1]) - d[..., 1] * (verts[..., 0] - p0[..., 0])
        inside &= cross >= -tol * np.hypot(d[..., 0], d[..., 1])
    nj = np.stack([-tj[:, 1], tj[:, 0]], -1)[:, None, :]
    inside &= (verts[..., 1] > tol) & (np.abs(np.sum((verts - j0[:, None]) * nj, -1)) > tol)
    ok = ~inside.any(axis=1)
    E0, E1 = _to_frames(f, env.edge_start), _to_frames(f, env.edge_end)
    skip = np.zeros(E0.shape[:2], dtype=bool)
    skip[np.arange(K), i] = skip[np.arange(K), j] = True
    with np.errstate(divide="ignore", invalid="ignore"):
        for p0, p1 in ((b, h_r), (a, h_l)):
            ok &= ~(_proper_cross(p0[:, None], p1[:, None], E0, E1, tol) & ~skip).any(axis=1)
    return ok


@pytest.mark.parametrize("name", ["two_rooms", "simple_bit", "two_holes", "office"])
def test_culled_beam_test_equals_the_dense_test(name):
    """beam_is_safe (blocker tests culled to the beam's box) = its corner test and the
    dense blocker tests over every vertex and edge, on random whole-edge beams."""
    from synth.environment import Piece
    from synth.transition import beam_is_safe

    env = load_environment(name)
    rng = np.random.default_rng(3)
    K = 30000
    i = rng.integers(0, env.n_edges, K)
    j = rng.integers(0, env.n_edges, K)
    Li, Lj = env.edge_length[i], env.edge_length[j]
    xa, xb = np.sort(rng.uniform(0, 1, (2, K)), axis=0) * Li
    ua, ub = np.sort(rng.uniform(0, 1, (2, K)), axis=0) * Lj
    lo = rng.uniform(0.01, 3.1, K)
    hi = np.minimum(lo + rng.exponential(0.05, K), 3.13)
    src, dst = Piece(i, xa, xb), Piece(j, ua, ub)
    tol = env.tolerances.certify
    got = beam_is_safe(env, src, dst, lo, hi)
    corners = beam_is_safe(env, src, dst, lo, hi, blockers=False)
    want = corners & _dense_blocker_test(env, src, dst, lo, hi, tol)
    assert np.array_equal(got, want)
    assert got.sum() > 50 and (corners & ~got).sum() > 20   # blockers decided some of them


def _same_passes(got, want):
    """Both passes' answers are the same arrays (arcs, their flags, candidates and where
    each candidate's arc is), bit for bit, whether their entries are per source or per
    batch of sources (graph._arc_arrays reads both)."""
    from synth.graph import _arc_arrays

    for res_got, res_want in zip(got, want, strict=True):
        a, b = _arc_arrays(res_got), _arc_arrays(res_want)
        assert all(x.dtype == y.dtype and np.array_equal(x, y)
                   for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("name,workers", [("office", 1), ("office", 2), ("two_rooms", 2),
                                          ("star", 2)])
def test_batched_worker_passes_equal_one_task_per_source(name, workers):
    """The worker passes' tasks, runs of sources on one original edge, return what one task
    per source returns, in forked workers too, list for list and bit for bit."""
    from synth.graph import _facing_upper, _runs, _two_passes
    from synth.partitioning import partition
    from synth.visibility import candidate_pairs

    env = (random_star(40, seed=3, irregularity=0.4, spikiness=0.3) if name == "star"
           else load_environment(name))
    part = partition(env)
    up = _facing_upper(part, candidate_pairs(part), part.env.tolerance)
    ctx = (part, part.env, part.seg_edge, part.seg_offset, part.seg_offset + part.seg_length, up)
    m = part.n_segments
    runs = _runs(part.seg_edge, list(range(m - 1)), np.diff(up.indptr)[: m - 1].tolist())
    assert len(runs) < m - 1 and max(len(r) for r in runs) > 1    # sources do share tasks
    got = _two_passes(ctx, m, workers, batched=True)
    want = _two_passes(ctx, m, 1, batched=False)
    assert sum(len(r[1]) for r in want[0] + want[1]) > 0
    _same_passes(got, want)


@pytest.mark.parametrize("name", model_names())
def test_one_sweep_equals_the_two_passes(name):
    """The one-worker sweep (both directions per source call) returns what the two passes
    return, list for list and bit for bit."""
    from synth.graph import _facing_upper, _one_pass, _two_passes
    from synth.partitioning import partition
    from synth.visibility import candidate_pairs

    part = partition(load_environment(name))
    up = _facing_upper(part, candidate_pairs(part), part.env.tolerance)
    ctx = (part, part.env, part.seg_edge, part.seg_offset, part.seg_offset + part.seg_length, up)
    m = part.n_segments
    got, want = _one_pass(ctx, m), _two_passes(ctx, m, 1, batched=False)
    assert sum(len(r[1]) for r in want[0] + want[1]) > 0
    _same_passes(got, want)


def test_facing_pairs_at_once_equal_the_per_source_test():
    """_facing_upper (all candidate pairs in one array pass) keeps, row by row, exactly the
    higher-numbered candidates that the per-source _facing keeps (on every pair, so that
    the test rejects some)."""
    from scipy import sparse

    from synth.graph import _facing_upper
    from synth.partitioning import partition
    from synth.visibility import facing as _facing  # per source, the reference

    part = partition(load_environment("office"))
    m = part.n_segments
    cand = sparse.csr_matrix(~np.eye(m, dtype=bool))
    tol = part.env.tolerance
    up = _facing_upper(part, cand, tol, chunk=1000)        # several chunks
    kept = 0
    for i in range(m):
        want = _facing(part, i, np.arange(i + 1, m), tol)
        got = up.indices[up.indptr[i] : up.indptr[i + 1]]
        assert np.array_equal(got, want)
        kept += len(want)
    assert 0 < kept < cand.nnz // 4


# ------------------------------------------------------- sightline before sampling (#12)
def test_sightline_clear_decides_only_open_sightlines():
    """A 4 x 4 box, source the bottom wall, target the top: a short wall far beside the
    midpoint sightline leaves it clear; one across it, or within the margin of it, does not
    (the margin case is left to the sampled test, not decided blocked)."""
    from synth.visibility import _SIGHT_MARGIN, _sightline_clear

    tol = 1e-9
    j0, j1 = np.array([[4.0, 4.0]]), np.array([[0.0, 4.0]])
    walls = np.array([[4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]), np.array([[4.0, 4.0], [0.0, 4.0],
                                                                       [0.0, 0.0]])
    own = np.array([1])

    def clear(a, b):
        A, B = np.vstack([walls[0], [a]]), np.vstack([walls[1], [b]])
        return bool(_sightline_clear(A, B, own, 0.0, 4.0, j0, j1, tol)[0])

    assert clear([3.0, 1.0], [3.0, 3.0])                     # 1 from the sightline x = 2
    assert not clear([1.0, 2.0], [3.0, 2.0])                 # across it
    near = 2.0 + 0.5 * _SIGHT_MARGIN * tol                   # inside the margin, not across
    assert not clear([near, 1.0], [near, 3.0])
    assert clear([2.0 + 2 * _SIGHT_MARGIN * tol, 1.0], [3.0, 3.0])
    assert not clear([2.0, 4.5], [2.0, 3.5])                 # a spike down through the target


def _arrays(env, monkeypatch, first: bool, switch: str = "_SIGHTLINE_FIRST"):
    """The build's arrays with the shortcut ``switch`` of synth.visibility on or off."""
    import synth.visibility as vis

    monkeypatch.setattr(vis, switch, first)
    d: dict = {}
    _bounce_graph(env, timings=None, workers=1, sweep=True, arrays_out=d)
    return d


def _shortcut_checked(monkeypatch):
    """Wrap the visibility test so that every call is also answered without the shortcut,
    which must give the same seen and clear masks; returns the counts of targets the
    sightlines were asked about and decided."""
    import synth.visibility as vis

    seen = {"sure": 0, "rows": 0}
    orig_vt, orig_sc = vis.visible_targets, vis._sightline_clear

    def sightline_clear(*args):
        sure = orig_sc(*args)
        seen["rows"] += len(sure)
        seen["sure"] += int(sure.sum())
        return sure

    def visible_targets(*args, **kw):
        got, want = switched_off(monkeypatch, vis, "_SIGHTLINE_FIRST", orig_vt, *args, **kw)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        return got

    monkeypatch.setattr(vis, "_FUSED", False)        # the steps one call each: counted
    monkeypatch.setattr(graph, "FUSED", False)       # through the Python steps patched here
    monkeypatch.setattr(vis, "_sightline_clear", sightline_clear)
    monkeypatch.setattr(saf, "visible_targets", visible_targets)
    return seen


@pytest.mark.parametrize("name", model_names())
def test_sightline_shortcut_agrees_with_the_sampled_test(name, monkeypatch):
    """Every target the midpoint sightline decides, the sampled test also finds visible, and
    the graph built with the shortcut is the sampled-only graph, bit for bit."""
    env = load_environment(name)
    want = _arrays(env, monkeypatch, False)
    seen = _shortcut_checked(monkeypatch)
    got = _arrays(env, monkeypatch, True)
    assert set(got) == set(want)
    for k in want:
        assert got[k].dtype == want[k].dtype and np.array_equal(got[k], want[k]), k
    assert seen["rows"] == 0 or seen["sure"] > 0


@pytest.mark.parametrize("switch, share", [("_SIGHTLINE_FIRST", 0.3),
                                           ("_SEPARATION_FIRST", 0.0)])
def test_shortcuts_decide_sampled_targets_on_a_star(monkeypatch, switch, share):
    """On a 40-vertex star each shortcut decides some of the targets it is asked about (the
    midpoint sightline most of the sampled test's; else it would be cost without effect)
    and the graph is still the one built without it."""
    from synth.generate import random_star

    env = random_star(40, irregularity=0.4, spikiness=0.3, seed=1)
    want = _arrays(env, monkeypatch, False, switch)
    count = _shortcut_checked if switch == "_SIGHTLINE_FIRST" else _separations_counted
    seen = count(monkeypatch)
    got = _arrays(env, monkeypatch, True, switch)
    for k in want:
        assert np.array_equal(got[k], want[k]), k
    assert seen["rows"] > seen["sure"] > share * seen["rows"]


@pytest.mark.slow
def test_sightline_shortcut_agrees_on_the_corpus(reference_dir, monkeypatch):
    for path in sorted((reference_dir / "models").glob("*.json")):
        env = load_environment(path)
        want = _arrays(env, monkeypatch, False)
        _shortcut_checked(monkeypatch)
        got = _arrays(env, monkeypatch, True)
        for k in want:
            assert np.array_equal(got[k], want[k]), (path.stem, k)


@pytest.mark.parametrize("batch_rows", [1, 40, 4096])
def test_sources_of_one_edge_batched_equal_one_call_each(batch_rows):
    """On a star (several segments per edge), the one-worker sweep with the sources of an
    edge batched into one call (row budgets from one source per call to whole edges)
    returns what the two passes (one call per source) return, bit for bit."""
    from synth.generate import random_star
    from synth.graph import _facing_upper, _one_pass, _two_passes
    from synth.partitioning import partition
    from synth.visibility import candidate_pairs

    part = partition(random_star(30, irregularity=0.4, spikiness=0.3, seed=2))
    m = part.n_segments
    assert m > 2 * part.env.n_edges                       # batches of several sources exist
    up = _facing_upper(part, candidate_pairs(part), part.env.tolerance)
    ctx = (part, part.env, part.seg_edge, part.seg_offset, part.seg_offset + part.seg_length, up)
    got, want = _one_pass(ctx, m, batch_rows=batch_rows), _two_passes(ctx, m, 1,
                                                                      batched=False)
    assert sum(len(r[2][0]) for r in want[0] + want[1]) > 100
    _same_passes(got, want)


def test_source_bounds_are_where_the_numbering_changes():
    # Numberings with sources that have no rows (numbers skipped), at the start too.
    rng = np.random.default_rng(3)
    gaps = 0
    for _ in range(2000):
        n = int(rng.integers(0, 30))
        src = np.sort(rng.integers(0, rng.integers(1, 8), n)) + rng.integers(0, 3)
        want = np.concatenate([[0], np.flatnonzero(np.diff(src)) + 1, [n]])
        got = saf._source_bounds(src)
        assert got.dtype == want.dtype and np.array_equal(got, want)
        gaps += n > 0 and len(np.unique(src)) < int(src[-1]) + 1
    assert gaps > 100


def test_assembled_safe_rows_equal_a_walk_over_the_arcs():
    """The safe-arc rows the assembly gathers for arc_table equal, row for row and bit for
    bit, the rows found by walking every arc's intervals (graphs with several intervals on
    one arc included), and a copy of the graph, which lacks them, gives the same table."""
    from synth.navigate import _walk_rows, arc_table
    from synth.partitioning import partition

    multi = 0
    for name in model_names():
        G = bounce_graph(load_environment(name), workers=1)
        got, want = G._safe_rows, _walk_rows(G)
        assert all(np.array_equal(x, y) and x.dtype == y.dtype
                   for x, y in zip(got, want, strict=True)), name
        multi += sum(len(d[INTERVALS]) > 1 for _, _, d in G.edges(data=True))
        t, t2 = arc_table(G), arc_table(G.copy())
        assert np.array_equal(t.offsets, t2.offsets) and np.array_equal(t.lo, t2.lo)
    # No model has an arc with several intervals (two homotopy classes both maximal): give
    # two arcs of office extra, mutually non-nested candidates, as the passes would.
    from synth.graph import graph_from_arrays

    env = load_environment("office")
    arrays: dict = {}
    _bounce_graph(env, timings=None, workers=1, sweep=True, arrays_out=arrays)
    ci, cj, lo, hi = (arrays[k] for k in ("ci", "cj", "lo", "hi"))
    extra = np.array([0, 0, 5])
    G = graph_from_arrays(partition(env), arrays["ai"],
                          arrays["aj"], np.concatenate([ci, ci[extra]]),
                          np.concatenate([cj, cj[extra]]),
                          np.concatenate([lo, lo[extra] - [0.01, 0.02, 0.03]]),
                          np.concatenate([hi, hi[extra] - [0.02, 0.01, 0.05]]))
    multi += sum(len(d[INTERVALS]) > 1 for _, _, d in G.edges(data=True))
    got, want = G._safe_rows, _walk_rows(G)
    assert all(np.array_equal(x, y) for x, y in zip(got, want, strict=True))
    assert multi == 2


# ----------------------------------------------------------- arcs' dicts made on first use
def _pending(G) -> bool:
    return "_pending" in G.__dict__


@pytest.mark.parametrize("name", model_names())
def test_pending_graph_answers_what_its_adjacency_holds(name):
    """Before its arcs' dicts are made, the graph's arc count and every segment's successors
    and predecessors (in order) are those its filled adjacency then gives, and a missing
    node is refused in both states."""
    import networkx as nx

    G = bounce_graph(load_environment(name), workers=1)
    assert _pending(G)
    before = (G.number_of_edges(), G.size(), str(G), repr(G),
              [list(G.successors(n)) for n in G], [list(G.predecessors(n)) for n in G])
    with pytest.raises(nx.NetworkXError):
        G.successors(len(G))
    assert _pending(G)
    after = (len(G.edges), nx.DiGraph.size(G), str(G), repr(G),
             [list(nx.DiGraph.successors(G, n)) for n in G],
             [list(nx.DiGraph.predecessors(G, n)) for n in G])
    assert not _pending(G)
    assert before == after and before[0] > 0
    assert (G.number_of_edges(), [list(G.successors(n)) for n in G]) == (before[0], before[4])
    with pytest.raises(nx.NetworkXError):
        G.predecessors(-1)


def test_widest_plans_leave_the_arcs_pending():
    """A widest plan between whole segments and one between pieces read the arc table and a
    few segments' neighbours only: the arcs' dicts are never made, and the plans are those
    made on a graph whose dicts are (and on a plain networkx copy, walked)."""
    import pickle

    import networkx as nx

    from synth.navigate import plan_navigation

    env = load_environment("office")
    G = bounce_graph(env, workers=1)
    L = [G.nodes[n]["length"] for n in G]
    queries = [(0, 9), ((3, 0.0, L[3] / 2), (12, L[12] / 4, 3 * L[12] / 4)), (5, 2),
               ((7, L[7] / 4, 3 * L[7] / 4), (1, L[1] / 4, 3 * L[1] / 4))]
    got = [plan_navigation(G, s, t, objective="widest") for s, t in queries]
    assert _pending(G)
    H = pickle.loads(pickle.dumps(G))              # a stored graph stays pending
    assert _pending(H) and H.number_of_edges() == G.number_of_edges()
    H.edges                                         # noqa: B018  (fills the dicts)
    assert not _pending(H)
    plain = nx.DiGraph(H)
    for q, p in zip(queries, got, strict=True):
        for other in (H, plain):
            o = plan_navigation(other, *q, objective="widest")
            assert (o.found, o.path, o.intervals) == (p.found, p.path, p.intervals), q
    assert sum(p.found for p in got) >= 2
    assert_same_graph(H, bounce_graph(env, workers=1))


def test_filling_past_the_limit_is_refused_in_one_line(monkeypatch, capsys):
    """Past FILL_MAX_ARCS a query that needs networkx's arc dicts stops with one line (exit
    2) and leaves the graph pending; a widest plan, which reads the arc table, still works."""
    import synth.graph as graph_module
    from synth.cli import main
    from synth.errors import InvalidQueryError
    from synth.navigate import plan_navigation

    monkeypatch.setattr(graph_module, "FILL_MAX_ARCS", 100)
    G = bounce_graph(load_environment("office"), workers=1)
    assert G.number_of_edges() > 100
    with pytest.raises(InvalidQueryError, match="simplify the map"):
        G.edges                                    # noqa: B018
    assert _pending(G)
    assert plan_navigation(G, 0, 9, objective="widest").found
    code = main(["analyze", "office", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "over 100 arcs" in err, err
    monkeypatch.setattr(graph_module, "FILL_MAX_ARCS", None)
    assert main(["analyze", "office", "--quiet"]) == 0


def test_commands_that_fill_refuse_before_building(monkeypatch, capsys, tmp_path):
    """A command that reads the arcs through networkx is refused from the sampled estimate
    before any build (and before a stored graph is read); the graph searches still run."""
    import synth.graph as graph_module
    from synth.cli import main

    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path))
    plan = ["plan", "office", "--start", "0", "--goal", "9", "--quiet"]
    assert main([*plan, "--objective", "widest"]) == 0  # stored in the cache
    capsys.readouterr()
    monkeypatch.setattr(graph_module, "FILL_MAX_ARCS", 100)
    monkeypatch.setattr(graph_module, "SAMPLE_MIN_SEGMENTS", 0)  # office is sampled

    def no_build(*args, **kwargs):
        raise AssertionError("built or read a graph that was to be refused")

    monkeypatch.setattr(graph_module, "candidate_pairs", no_build)
    monkeypatch.setattr("synth.cache._load", no_build)
    for argv in (["analyze", "office", "--quiet"], [*plan, "--objective", "funnel"],
                 ["patrol", "office", "--edges", "0,2", "--quiet"]):
        code = main(argv)
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1, (argv, err)
        assert "reads the bounce graph's arcs" in err and "over 100 arcs" in err, err
    monkeypatch.undo()
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path))
    assert main([*plan, "--objective", "funnel"]) == 0  # from the stored graph


@pytest.mark.parametrize("name", ["office", "two_holes", "star"])
def test_pass_two_carries_pass_one_clear_flags(name):
    """Each answer's flags (pass 1's own; pass 2's carried for its known rows) say of each
    target what pass 1 said of the unordered pair: the flag a candidate's beam test reads
    equals the membership of its pair among pass 1's entirely visible pairs, on the
    one-worker sweep and on the two passes."""
    from synth.generate import random_star
    from synth.graph import _arc_arrays, _facing_upper, _one_pass, _two_passes
    from synth.partitioning import partition
    from synth.visibility import candidate_pairs

    env = (random_star(30, irregularity=0.4, spikiness=0.3, seed=2) if name == "star"
           else load_environment(name))
    part = partition(env)
    m = part.n_segments
    up = _facing_upper(part, candidate_pairs(part), part.env.tolerance)
    ctx = (part, part.env, part.seg_edge, part.seg_offset, part.seg_offset + part.seg_length, up)
    for res1, res2 in (_one_pass(ctx, m), _two_passes(ctx, m, 1, batched=False)):
        ai, aj, flags = _arc_arrays(res1)[:3]
        clear_pairs = ai[flags] * m + aj[flags]
        assert np.all(ai < aj) and 0 < len(clear_pairs) < len(ai)
        for res in (res1, res2):
            ai, aj, flags = _arc_arrays(res)[:3]
            pairs = np.minimum(ai, aj) * m + np.maximum(ai, aj)
            assert np.array_equal(flags, np.isin(pairs, clear_pairs))


@pytest.mark.parametrize("name, clearance", [("two_rooms", 10.0), ("office", 1.0),
                                             ("two_holes", 3.0)])
def test_clearance_graph_skips_only_candidates_that_never_certify(monkeypatch, name,
                                                                  clearance):
    """At a clearance D the passes compute no candidates for pairs with a segment of
    u0 + D >= u1 - D (graph._live): the graph is the one built with every candidate
    certified (where such segments exist, so the cull did drop candidates)."""
    import synth.graph as graph_module
    from synth.partitioning import partition

    env = load_environment(name).with_clearance(clearance)
    part = partition(env)
    dead = ~graph_module._live(env, part.seg_offset, part.seg_offset + part.seg_length)
    assert 0 < dead.sum() < part.n_segments
    for workers in (1, 2):
        got = bounce_graph(env, workers=workers)
        with monkeypatch.context() as mpatch:
            mpatch.setattr(graph_module, "_live", lambda *a, **k: None)
            want = bounce_graph(env, workers=workers)
        assert list(got.edges) == list(want.edges)
        assert all(got[u][v] == d for u, v, d in want.edges(data=True))
        assert any(d[INTERVALS] for _u, _v, d in got.edges(data=True))


@pytest.mark.parametrize("batched", [False, True])
def test_live_rows_get_the_candidates_they_get_among_all(batched):
    """safety._arcs_from's ``live``: the candidates of the live rows are those of a call
    without it, in the same order, and the visible targets do not change."""
    from synth.partitioning import partition
    from synth.safety import _arcs_from

    part = partition(load_environment("office"))
    env = part.env
    e, u0 = part.seg_edge, part.seg_offset
    u1 = u0 + part.seg_length
    rng = np.random.default_rng(5)
    checked = 0
    for i in range(0, part.n_segments - 3, 7):
        srcs = [i, i + 1, i + 2] if batched and e[i + 2] == e[i] else [i]
        rest = [np.flatnonzero(e != e[s]) for s in srcs]
        rows = np.concatenate(rest)
        sid = np.repeat(np.arange(len(srcs)), [len(r) for r in rest])
        live = rng.random(len(rows)) < 0.6
        args = (env, int(e[i]), u0[srcs][sid], u1[srcs][sid], e[rows], u0[rows], u1[rows])
        kw = {"src": sid if len(srcs) > 1 else None}
        T, (ct, lo, hi) = _arcs_from(*args, **kw)
        T2, (ct2, lo2, hi2) = _arcs_from(*args, live=live, **kw)
        assert np.array_equal(T, T2)
        k = live[T[ct]]
        assert np.array_equal(ct[k], ct2)
        assert np.array_equal(lo[k], lo2) and np.array_equal(hi[k], hi2)
        checked += bool(k.any() and (~k).any())   # the mask kept some and dropped some
    assert checked > 0


# ------------------------------------------------ one edge across the hull: hidden (#12)
def _separation_arrays(env, monkeypatch, first: bool):
    return _arrays(env, monkeypatch, first, "_SEPARATION_FIRST")


def _separations_counted(monkeypatch):
    import synth.visibility as vis

    seen = {"sure": 0, "rows": 0}
    orig = vis._separated

    def separated(*args):
        cut = orig(*args)
        seen["rows"] += len(cut)
        seen["sure"] += int(cut.sum())
        return cut

    monkeypatch.setattr(vis, "_FUSED", False)        # the steps one call each: counted
    monkeypatch.setattr(graph, "FUSED", False)       # through the Python steps patched here
    monkeypatch.setattr(vis, "_separated", separated)
    return seen


@pytest.mark.parametrize("name", model_names())
def test_separation_shortcut_builds_the_sampled_graph(name, monkeypatch):
    """Targets decided hidden by one edge across both connecting sides: the graph is the
    one the sampled test alone builds, bit for bit."""
    want = _separation_arrays(load_environment(name), monkeypatch, False)
    got = _separation_arrays(load_environment(name), monkeypatch, True)
    assert set(got) == set(want)
    for k in want:
        assert got[k].dtype == want[k].dtype and np.array_equal(got[k], want[k]), k


@pytest.mark.slow
def test_separation_shortcut_builds_the_sampled_graph_on_the_corpus(reference_dir,
                                                                    monkeypatch):
    for path in sorted((reference_dir / "models").glob("*.json")):
        env = load_environment(path)
        want = _separation_arrays(env, monkeypatch, False)
        got = _separation_arrays(env, monkeypatch, True)
        for k in want:
            assert np.array_equal(got[k], want[k]), (path.stem, k)


def test_separated_needs_one_edge_across_both_sides_of_a_convex_hull():
    """From [0, 4] on the x axis to the target from (4, 4) to (0, 4): a wall across the hull
    separates; one that ends inside it or one beside it does not, and neither does a wall
    across both connecting sides of a quadrilateral s0 s1 j0 j1 that is not convex
    (crossed, or reflex at j1): the argument is not made there, hidden or not."""
    from synth.visibility import _separated

    tol = 1e-9
    j0, j1 = np.array([[4.0, 4.0]]), np.array([[0.0, 4.0]])

    def cut(a, b, j0=j0, j1=j1):
        A, B = np.array([a], float), np.array([b], float)
        return bool(_separated(A, B, np.array([-1]), np.array([0.0]), np.array([4.0]), j0, j1,
                               tol)[0])

    assert cut([-1.0, 2.0], [5.0, 2.0])
    assert cut([5.0, 1.0], [-1.0, 3.0])                      # slanted, still across
    assert not cut([-1.0, 2.0], [2.0, 2.0])                  # ends inside the hull
    assert not cut([5.0, 2.0], [7.0, 2.0])                   # beside it
    assert not cut([-1.0, 1.0], [5.0, 1.0], j0=np.array([[1.0, 4.0]]),
                   j1=np.array([[3.0, 4.0]]))                # crossed: s1-j0 meets j1-s0
    assert not cut([-1.0, 0.25], [6.0, 0.25], j0=np.array([[5.0, 3.0]]),
                   j1=np.array([[2.0, 0.5]]))                # reflex at j1


@pytest.mark.parametrize("runs", [1, 2, 5, 40])
def test_positions_of_keys_in_runs_match_a_dictionary(runs):
    """The assembly's key lookup: arc keys in a few ascending runs (the passes' order) are
    searched run by run, many runs (a stored graph in any order) after a sort; either way
    each query's place, or -1, as a dictionary of the keys says."""
    from synth.graph import _positions

    rng = np.random.default_rng(runs)
    keys = rng.choice(10_000, 3_000, replace=False)
    parts = np.array_split(keys, runs)
    keys = np.concatenate([np.sort(p) for p in parts])
    q = np.sort(rng.choice(10_000, 2_000, replace=False))
    where = {int(k): i for i, k in enumerate(keys.tolist())}
    want = np.array([where.get(int(x), -1) for x in q.tolist()])
    got = _positions(keys, q)
    assert np.array_equal(got, want)
    assert (got >= 0).sum() > 100 and (got < 0).sum() > 100
    assert np.array_equal(_positions(keys[:0], q), np.full(len(q), -1))


@pytest.mark.parametrize("with_arc_of", [False, True])
def test_assembly_of_arcs_with_several_intervals_matches_a_dictionary(with_arc_of):
    """Arcs that carry several intervals (homotopy classes; rare in the models) assembled from
    arrays: each arc's intervals are its candidates less the dominated ones, widest first,
    and the safe rows (arc_table's) are each arc's intervals in arc order, whether the
    intervals' arcs are looked up by key or given (``arc_of``, as the build gives them)."""
    from synth.graph import _pareto, graph_from_arrays
    from synth.partitioning import partition

    env = load_environment("office")
    arr: dict = {}
    _bounce_graph(env, timings=None, workers=1, sweep=True, arrays_out=arr)
    part = partition(env)
    ai, aj, ci, cj, lo, hi = (arr[k] for k in ("ai", "aj", "ci", "cj", "lo", "hi"))
    rng = np.random.default_rng(3)
    pick = rng.choice(len(ci), 40, replace=False)      # extra intervals on 40 safe arcs
    w = hi[pick] - lo[pick]
    extra_lo = np.concatenate([lo[pick] + 0.25 * w, lo[pick] - 0.1, lo[pick][:10]])
    extra_hi = np.concatenate([hi[pick] - 0.25 * w, lo[pick] + 0.2 * w, hi[pick][:10]])
    ci2 = np.concatenate([ci, ci[pick], ci[pick], ci[pick][:10]])
    cj2 = np.concatenate([cj, cj[pick], cj[pick], cj[pick][:10]])
    lo2, hi2 = np.concatenate([lo, extra_lo]), np.concatenate([hi, extra_hi])
    shuffle = rng.permutation(len(ci2))
    ci2, cj2, lo2, hi2 = ci2[shuffle], cj2[shuffle], lo2[shuffle], hi2[shuffle]
    where = {(a, b): k for k, (a, b) in enumerate(zip(ai.tolist(), aj.tolist(), strict=True))}
    arc_of = np.array([where[(a, b)] for a, b in zip(ci2.tolist(), cj2.tolist(), strict=True)])
    G = graph_from_arrays(part, ai, aj, ci2, cj2, lo2, hi2,
                          arc_of if with_arc_of else None)
    cands: dict = {}
    for a, b, x, y in zip(ci2.tolist(), cj2.tolist(), lo2.tolist(), hi2.tolist(), strict=True):
        cands.setdefault((a, b), []).append((x, y))
    want = {k: tuple(sorted(_pareto(v), key=lambda iv: iv[0] - iv[1]))
            for k, v in cands.items()}
    assert sum(len(v) > 1 for v in want.values()) >= 30
    rows = [(a, b, x, y) for (a, b) in sorted(want) for x, y in want[(a, b)]]
    got_rows = list(zip(*(c.tolist() for c in G._safe_rows), strict=True))
    assert got_rows == rows
    assert G._safe_rows[0].dtype == np.int64 and G._safe_rows[2].dtype == np.float64
    for (a, b), ivs in want.items():                   # the arcs' dicts, made on first use
        assert G[a][b][INTERVALS] == ivs
    assert sum(1 for *_e, d in G.edges(data=INTERVALS) if d) == len(want)
