"""The graph-size estimate (synth.graph_size) against built graphs, and the fast refusal.

The exact counts come from :func:`synth.graph.bounce_graph` (the graph that would be
built); the lower bound's statistics are checked against distributions with a known mean.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from synth import graph_size
from synth.errors import InvalidQueryError
from synth.generate import random_star
from synth.graph import DEFAULT_MAX_ARCS, bounce_graph
from synth.graph_size import (
    SAMPLE_MIN_SEGMENTS,
    betting_lower_bound,
    check_size,
    estimate_arcs,
    out_degrees,
    point_seen_segments,
)
from synth.model_files import load_environment, model_names
from synth.partitioning import partition

WAREHOUSE = Path(__file__).resolve().parents[2] / "shared" / "maps" / "warehouse.yaml"
STARS = [(n, s) for n in (20, 40, 80) for s in range(3)]

_built: dict = {}


def _graph(key, make):
    """(partition, graph) of an environment, built once per test session."""
    if key not in _built:
        part = partition(make())
        _built[key] = (part, bounce_graph(part, workers=1, max_arcs=None))
    return _built[key]


def _star(n, seed):
    return _graph(("star", n, seed), lambda: random_star(n, irregularity=0.4, spikiness=0.3,
                                                         seed=seed))


def _corpus_files(reference_dir, every: int):
    files = sorted((reference_dir / "models").glob("*.json"))
    return [f for f in files if f.stem != "map_bigpoly"][::every]


@pytest.mark.parametrize("name", model_names())
def test_midpoint_sweep_finds_only_successors_and_degrees_are_exact_on_models(name):
    part, G = _graph(("model", name), lambda: load_environment(name))
    m = part.n_segments
    seen = point_seen_segments(part, np.arange(m))
    for i in range(m):
        assert set(seen[i].tolist()) <= set(G.successors(i)), (name, i)
    assert out_degrees(part, np.arange(m)).tolist() == [G.out_degree(i) for i in range(m)]


@pytest.mark.parametrize("n,seed", STARS)
def test_midpoint_sweep_is_a_lower_bound_and_nearly_all_on_stars(n, seed):
    part, G = _star(n, seed)
    m = part.n_segments
    seen = point_seen_segments(part, np.arange(m))
    for i in range(m):
        assert set(seen[i].tolist()) <= set(G.successors(i)), (n, seed, i)
    found = sum(len(s) for s in seen)
    # From one point of a short segment one sees almost everything the segment sees.
    assert found >= 0.9 * G.number_of_edges()
    deg = out_degrees(part, np.arange(m))
    assert deg.tolist() == [G.out_degree(i) for i in range(m)]


def test_midpoint_sweep_on_corpus_polygons(reference_dir):
    for path in _corpus_files(reference_dir, 6):
        part, G = _graph(("corpus", path.stem), lambda p=path: load_environment(p))
        m = part.n_segments
        seen = point_seen_segments(part, np.arange(m))
        for i in range(m):
            assert set(seen[i].tolist()) <= set(G.successors(i)), (path.stem, i)


def _estimate_cases(reference_dir):
    cases = [(f"star {n} {s}", *_star(n, s)) for n, s in STARS]
    for name in ("office", "two_holes", "comb", "two_rooms"):
        cases.append((name, *_graph(("model", name), lambda nm=name: load_environment(nm))))
    for path in _corpus_files(reference_dir, 6):
        cases.append((path.stem, *_graph(("corpus", path.stem),
                                         lambda p=path: load_environment(p))))
    return cases


def test_estimate_against_exact_counts(reference_dir):
    cases = [c for c in _estimate_cases(reference_dir) if c[1].n_segments >= 20]
    within = 0
    for label, part, G in cases:
        exact = G.number_of_edges()
        m = part.n_segments
        for seed in (0, 1):
            est = estimate_arcs(part, samples=max(10, m // 3), exact=4, seed=seed)
            assert est.segments == m and est.sources <= m // 3 + 10
            assert 0 <= est.lower <= exact, (label, seed, est, exact)
            within += abs(est.estimate - exact) <= 3 * est.rel_stderr * est.estimate
    assert within >= 0.85 * 2 * len(cases), (within, 2 * len(cases))


@pytest.mark.slow
def test_estimate_on_the_whole_corpus_and_larger_stars(reference_dir):
    # Every corpus polygon (map_bigpoly too) and stars up to n = 320: the default
    # 400-source sample where it is smaller than the partition, else a third of it.
    files = sorted((reference_dir / "models").glob("*.json"))
    cases = [(p.stem, *_graph(("corpus", p.stem), lambda p=p: load_environment(p)))
             for p in files]
    cases += [(f"star {n} {s}", *_star(n, s)) for n in (160, 320) for s in range(2)]
    within = total = 0
    for label, part, G in cases:
        exact, m = G.number_of_edges(), part.n_segments
        if m < 20:
            continue
        est = estimate_arcs(part, samples=400 if m > 1200 else m // 3, seed=3)
        assert est.lower <= exact, (label, est, exact)
        total += 1
        within += abs(est.estimate - exact) <= 3 * est.rel_stderr * est.estimate
    assert within >= 0.85 * total, (within, total)


def test_estimate_counts_everything_when_samples_cover_the_partition():
    part, G = _star(40, 0)
    est = estimate_arcs(part, samples=part.n_segments)
    assert est.estimate == est.lower == G.number_of_edges()
    assert est.confidence == 1.0 and est.exact_sources == part.n_segments


@pytest.mark.parametrize("dist,useful", [("exponential", 0.75), ("rare_large", 0.35),
                                          ("uniform", 0.75)])
def test_betting_bound_covers_the_true_mean(dist, useful):
    # Known means; the bound must be below the mean in at least ~confidence of the draws
    # (here 90 %: 200 draws, 20 misses expected at most, 32 allowed), and not trivially low
    # (a normal-approximation bound would be at 0.93, 0.75 and 0.96 of the mean).
    rng = np.random.default_rng(5)
    make, mean = {"exponential": (lambda k: rng.exponential(3.0, k), 3.0),
                  "rare_large": (lambda k: 1000.0 * (rng.random(k) < 0.05), 50.0),
                  "uniform": (lambda k: rng.uniform(0, 2, k), 1.0)}[dist]
    bounds = np.array([betting_lower_bound(make(300), 0.9) for _ in range(200)])
    assert (bounds > mean).sum() <= 32
    assert np.median(bounds) > useful * mean


def test_betting_bound_edge_cases():
    assert betting_lower_bound(np.zeros(50), 0.99) == 0.0
    assert betting_lower_bound(np.zeros(0), 0.99) == 0.0
    b = betting_lower_bound(np.full(100, 7.0), 0.99)
    assert 5.0 < b <= 7.0


def test_check_size_skips_small_partitions(monkeypatch):
    part, _ = _star(80, 0)
    assert part.n_segments < SAMPLE_MIN_SEGMENTS

    def boom(*a, **k):
        raise AssertionError("sampled a small partition")

    monkeypatch.setattr(graph_size, "estimate_arcs", boom)
    assert check_size(part, 1) is None
    assert check_size(part, None) is None


@pytest.mark.parametrize("n,seed", STARS[3:])
def test_check_size_refuses_only_past_the_bound(monkeypatch, n, seed):
    monkeypatch.setattr(graph_size, "SAMPLE_MIN_SEGMENTS", 0)
    part, G = _star(n, seed)
    exact = G.number_of_edges()
    est = check_size(part, exact)       # the graph fits: never refused
    assert est is not None and est.lower <= exact
    with pytest.raises(InvalidQueryError) as info:
        check_size(part, est.lower - 1)
    msg = str(info.value)
    assert "\n" not in msg and f"at least {est.lower:,}" in msg
    assert f"about {est.estimate:,.0f} arcs" in msg and "--max-arcs" in msg


@pytest.fixture(scope="module")
def warehouse():
    if not WAREHOUSE.exists():
        pytest.skip(f"no warehouse map at {WAREHOUSE}")
    return partition(load_environment(WAREHOUSE))


def test_warehouse_is_refused_fast_by_its_estimate(warehouse):
    # At the limit the default was before the arcs' dicts were made on first use (the
    # warehouse's ~17M arcs now fit the default).
    limit = 12_000_000
    assert warehouse.n_segments > SAMPLE_MIN_SEGMENTS and limit < DEFAULT_MAX_ARCS
    with pytest.raises(InvalidQueryError) as info:
        check_size(warehouse, limit)
    msg = str(info.value)
    assert "\n" not in msg
    got = re.search(r"about ([\d,]+) arcs \(at least ([\d,]+) at 99.9 % confidence", msg)
    assert got, msg
    est, low = (int(g.replace(",", "")) for g in got.groups())
    assert limit < low <= est


@pytest.mark.slow
def test_warehouse_bound_is_below_its_candidate_pairs(warehouse):
    # The exact sizing (about 7 s): the candidate pairs bound the arcs from above, so the
    # lower bound must stay under them, and a limit at their count is never refused.
    from synth.visibility import candidate_pairs

    nnz = candidate_pairs(warehouse).nnz
    est = check_size(warehouse, nnz)
    assert est is not None and est.lower <= nnz


def test_the_build_refuses_in_one_line_before_the_sweep(monkeypatch, capsys):
    # synth.graph._bounce_graph calls check_size(part, max_arcs) before candidate_pairs:
    # with the exact sweep made to fail, the command must stop at the estimate (exit 2,
    # one line on stderr naming the bound).
    import synth.graph
    from synth.cli import main

    monkeypatch.setattr(graph_size, "SAMPLE_MIN_SEGMENTS", 0)
    limit = 1000

    def sweep(part):
        raise AssertionError("the exact sweep ran")

    monkeypatch.setattr(synth.graph, "candidate_pairs", sweep)
    code = main(["analyze", "office", "--max-arcs", str(limit), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "at least" in err and "max_arcs=1,000" in err


def test_first_draws_settle_only_a_graph_clearly_within_its_limits(monkeypatch):
    # The first FIRST_DRAWS draws answer "within the limit?" alone when 1.5 times their
    # estimate is under it; otherwise the full sample decides, with the same estimate as
    # without the shortcut (the first draws' counts are reused, source by source).
    part, G = _star(80, 1)
    exact, m = G.number_of_edges(), part.n_segments
    assert m > 400                                     # the default 400 draws are sampled

    def fields(est):
        return {k: v for k, v in vars(est).items() if k != "seconds"}

    full = estimate_arcs(part)
    assert full.sources > graph_size.FIRST_DRAWS
    assert fields(estimate_arcs(part, settle_below=exact)) == fields(full)
    quick = estimate_arcs(part, settle_below=10 * exact)
    assert quick.sources <= graph_size.FIRST_DRAWS and 0 < quick.lower <= exact
    assert abs(quick.estimate - exact) <= 4 * quick.rel_stderr * quick.estimate
    monkeypatch.setattr(graph_size, "SAMPLE_MIN_SEGMENTS", 0)
    assert fields(check_size(part, 10 * exact)) == fields(quick)
    # A second limit close to the graph (the arcs' dicts, say) brings the full sample back.
    assert fields(check_size(part, 10 * exact, other_limit=exact)) == fields(full)
