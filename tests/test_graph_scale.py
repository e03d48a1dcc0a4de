"""Issue 12: the sweep-pruned graph equals the all-pairs graph; workers inside workers.

The sweep (:func:`synth.visibility.candidate_pairs`) only decides which pairs reach the exact
test, so the graphs must be identical: nodes, arcs, sides, and intervals to 1e-12.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing as mp

import numpy as np
import pytest

from synth.graph import INTERVALS, PSI, SIDE, _bounce_graph, bounce_graph
from synth.model_files import load_environment, model_names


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


def test_max_arcs_refuses_with_the_estimate():
    from synth.errors import InvalidQueryError

    env = load_environment("two_rooms")
    n = bounce_graph(env).number_of_edges()
    with pytest.raises(InvalidQueryError, match="max_arcs=10"):
        bounce_graph(env, max_arcs=10)
    assert bounce_graph(env, max_arcs=None).number_of_edges() == n


@pytest.mark.parametrize("workers, expected", [(1, {"arcs"}), (2, {"arcs", "reverse arcs"})])
def test_progress_reports_every_stage_to_the_end(workers, expected):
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
