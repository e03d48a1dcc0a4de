"""synth beside the authors' reference implementation (the corpus outside the repository).

Where the two disagree, these tests show which is right by brute force: the visibility
property for partition points, dense sampling for arcs, ray sampling for safe intervals.
Everything skips cleanly when ``../shared/corpus`` is absent.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from oracles import brute_arcs_pairs, collinear, sample_rays, visible_vertex_sets

from synth.graph import bounce_graph
from synth.model_files import load_environment
from synth.partitioning import partition
from synth.tolerance import Tolerances

MARGINS = Tolerances().margins  # the inward margins the certificate may take

MASTER = "master_HEAD_152343e"
#: Small hole-free polygons of the corpus that also have the reference's arc lists.
SAMPLE = ["rand_star_scaled_n20_irr0.25_spk0.3_seed1", "rand_star_scaled_n10_irr0.4_spk0.5_seed0",
          "hob_rooms_r2_v10_CONSTANT_seed0", "map_concave_quad_1"]


@pytest.fixture(scope="module")
def corpus(reference_dir):
    figs = json.loads((reference_dir / "reference-figures.json").read_text())
    return {e["id"]: e for e in figs}


@pytest.fixture(scope="module")
def ref_graphs(shared_dir):
    path = shared_dir / "reference" / "bounce_viz" / "graphs.json"
    if not path.exists():
        pytest.skip("reference graphs absent")
    return json.loads(path.read_text())


def _env(reference_dir, name):
    return load_environment(reference_dir / "models" / f"{name}.json")


def test_partition_points_agree_or_the_reference_is_wrong(reference_dir, corpus):
    """Every point synth inserts, the reference inserts too; each point only the reference
    has is a duplicate vertex or no visibility event (same visible vertices on both sides)."""
    checked = differ = 0
    for name, entry in sorted(corpus.items()):
        r = entry["results"].get(MASTER, {})
        if r.get("status") != "ok" or entry["n"] > 45:
            continue
        env = _env(reference_dir, name)
        if env.holes:
            continue
        p = partition(env)
        ref = np.array(r["partitioned_outer"])
        mine = p.seg_start
        checked += 1
        for q in mine:
            assert np.min(np.hypot(*(ref - q).T)) < 1e-6 * env.scale, (name, q)
        if len(ref) == len(mine):
            continue
        differ += 1
        for k, q in enumerate(ref):
            if np.min(np.hypot(*(mine - q).T)) < 1e-6 * env.scale:
                continue
            others = np.delete(ref, k, axis=0)
            if np.min(np.hypot(*(others - q).T)) < 1e-9 * env.scale:
                continue  # a duplicated vertex: a zero-length segment in the reference
            e, _ = env.locate(q)
            t = (env.edge_end[e] - env.edge_start[e]) / env.edge_length[e]
            h = 1e-4 * env.scale
            a, b = visible_vertex_sets(env, np.array([q - h * t, q + h * t]))
            assert a == b, f"{name}: reference point {q} is a real event synth missed"
    assert checked >= 60 and differ >= 1


@pytest.mark.parametrize("name", SAMPLE)
def test_every_reference_safe_arc_is_found_and_extras_are_safe(reference_dir, ref_graphs, name):
    env = _env(reference_dir, name)
    G = bounce_graph(env)
    part = G.graph["partition"]
    ref = {(a, b): (x, y) for a, b, x, y in ref_graphs[name][MASTER]["safe_arcs_i_j_thetar_thetal"]}
    wrong = 0
    for (i, j), (th_r, th_l) in ref.items():
        # synth's maximal interval contains the reference's, up to the inward rounding, or
        # the reference's interval is not safe: some sampled ray lands elsewhere.
        ivs = G[i][j]["intervals"] if G.has_edge(i, j) else ()
        if not any(lo <= max(th_r, 0.0) + MARGINS[-1] and hi >= min(th_l, np.pi) - MARGINS[-1]
                   for lo, hi in ivs):
            a, b = max(th_r, 0.0) + MARGINS[-1], min(th_l, np.pi) - MARGINS[-1]
            assert np.any(sample_rays(env, part, i, a, b, nx=41, nt=41) != j), (name, i, j)
            wrong += 1
    assert wrong <= len(ref) // 10
    extra = [(i, j) for i, j in G.edges if G[i][j]["intervals"] and (i, j) not in ref]
    for i, j in extra[:120]:
        lo, hi = G[i][j]["interval"]
        assert np.all(sample_rays(env, part, i, lo, hi, nx=21, nt=11) == j), (name, i, j)


def test_reference_extra_arcs_are_not_sightlines(reference_dir, ref_graphs):
    """Arcs only the reference has: collinear pairs, or not confirmed by 200 x 200 samples;
    arcs only synth has are confirmed by the same sampling."""
    name = SAMPLE[0]
    env = _env(reference_dir, name)
    G = bounce_graph(env)
    part = G.graph["partition"]
    ref = set(map(tuple, ref_graphs[name][MASTER]["bvg_arcs"]))
    mine = set(G.edges)
    theirs = [k for k in sorted(ref - mine) if not collinear(part, *k)]
    assert theirs and not brute_arcs_pairs(env, part, theirs[:40], samples=200)
    ours = sorted(mine - ref)[:40]
    assert brute_arcs_pairs(env, part, ours, samples=200) == set(ours)
