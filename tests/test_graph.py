"""Bounce visibility graph: arcs and safe intervals against brute force and known answers."""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from oracles import brute_arcs, brute_arcs_pairs, sample_rays

from synth.environment import Environment
from synth.graph import bounce_graph, graph_stats, safe_graph
from synth.partitioning import partition
from synth.safety import safe_intervals
from synth.tolerance import Tolerances

ROUNDING = Tolerances().rounding  # the inward rounding of every stored interval

SMALL = ["square", "pentagon", "heptagon", "l_shape", "comb", "simple_bit", "two_rooms",
         "two_holes", "doorway"]


# -------------------------------------------------------------------------------- arcs
@pytest.mark.parametrize("name", SMALL)
def test_arcs_equal_dense_sampling(load_model, graphs, name):
    env = load_model(name)
    G = graphs(name)
    part = G.graph["partition"]
    brute = brute_arcs(env, part)
    mine = set(G.edges)
    assert brute <= mine, f"missed arcs {sorted(brute - mine)[:10]}"
    # Arcs the sampling misses must be thin visibility windows: re-sample those pairs densely.
    extra = sorted(mine - brute)
    if extra:
        sub = brute_arcs_pairs(env, part, extra, samples=400)
        missing = sorted(set(extra) - sub)
        assert not missing, f"arcs not confirmed by dense sampling: {missing}"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["office", "office_walls"])
def test_arcs_equal_dense_sampling_large_models(load_model, graphs, name):
    """The same brute-force check on the large plans (minutes: run with -m slow)."""
    test_arcs_equal_dense_sampling(load_model, graphs, name)


@pytest.mark.parametrize("name", ["square", "pentagon", "heptagon"])
def test_convex_polygon_every_pair_is_an_arc(graphs, name):
    G = graphs(name)
    n = G.number_of_nodes()
    assert G.number_of_edges() == n * (n - 1)


def test_arc_attributes(graphs):
    G = graphs("square")
    a = G[0][1]
    assert a["side"] == "right" and G[0][3]["side"] == "left" and G[0][2]["side"] == "parallel"
    assert math.isclose(a["psi"], math.pi / 2)
    assert a["interval"] == a["intervals"][0]
    assert math.isclose(a["width"], a["interval"][1] - a["interval"][0])


# ---------------------------------------------------------------------- safe intervals
def prop2(part, i, j):
    """Prop. 2: theta_r = pi - angle(v_j, v_{i+1}, v_i), theta_l = angle(v_{j+1}, v_i, v_{i+1})."""
    vi, vi1 = part.seg_start[i], part.seg_end[i]
    vj, vj1 = part.seg_start[j], part.seg_end[j]

    def ang(a, b, c):  # angle at b between ba and bc
        u, v = a - b, c - b
        return math.atan2(abs(u[0] * v[1] - u[1] * v[0]), float(u @ v))

    th_r = 0.0 if np.allclose(vj, vi1) else math.pi - ang(vj, vi1, vi)
    th_l = math.pi if np.allclose(vj1, vi) else ang(vj1, vi, vi1)
    return th_r, th_l


@pytest.mark.parametrize("name", ["square", "pentagon", "heptagon"])
def test_intervals_equal_prop2_on_entirely_visible_pairs(graphs, name):
    G = graphs(name)
    part = G.graph["partition"]
    for i, j, d in G.edges(data=True):
        th_r, th_l = prop2(part, i, j)
        if th_l - th_r > 4 * ROUNDING:
            assert d["interval"] is not None, (i, j)
            lo, hi = d["interval"]
            assert lo == pytest.approx(th_r + ROUNDING, abs=1e-9)
            assert hi == pytest.approx(th_l - ROUNDING, abs=1e-9)
        else:
            assert d["interval"] is None, (i, j)


@pytest.mark.parametrize("name", SMALL + ["office_walls"])
def test_every_interval_confirmed_by_ray_sampling(load_model, graphs, name):
    env = load_model(name)
    G = graphs(name)
    part = G.graph["partition"]
    # 41 x 21 rays per interval; 15 x 9 on the 1,100-arc office_walls to keep the run short.
    dens = {"nx": 15, "nt": 9} if name == "office_walls" else {}
    checked = 0
    for i, j, d in G.edges(data=True):
        for lo, hi in d["intervals"]:
            seg = sample_rays(env, part, i, lo, hi, **dens)
            assert np.all(seg == j), f"{name} arc {i}->{j} [{lo}, {hi}] lands on {set(seg)}"
            checked += 1
            if len(d["intervals"]) > 1:
                continue
            # Maximality: just outside either end some ray fails (unless the end is 0 or π);
            # the binding rays leave from (next to) the segment's ends: sample there.
            delta = 1e-3
            if lo - delta > 0:
                seg = sample_rays(env, part, i, lo - delta, lo - delta, nt=1, clip=1e-6)
                assert np.any(seg != j), (name, i, j, "lo not maximal")
            if hi + delta < math.pi:
                seg = sample_rays(env, part, i, hi + delta, hi + delta, nt=1, clip=1e-6)
                assert np.any(seg != j), (name, i, j, "hi not maximal")
    assert checked >= safe_graph(G).number_of_edges() > 0


def test_two_rooms_matches_reference_safe_arcs(graphs, shared_dir):
    path = shared_dir / "reference" / "bounce_viz" / "paper_two_rooms_example.json"
    if not path.exists():
        pytest.skip("reference example absent")
    ref = json.loads(path.read_text())["strategies_branch"]["safe_arcs_i_j_thetar_thetal"]
    G = graphs("two_rooms")
    for i, j, th_r, th_l in ref:
        assert G.has_edge(i, j) and G[i][j]["interval"] is not None, (i, j)
        lo, hi = G[i][j]["interval"]
        assert lo == pytest.approx(max(th_r, 0.0) + ROUNDING, abs=1e-7)
        assert hi == pytest.approx(min(th_l, math.pi) - ROUNDING, abs=1e-7)
    # synth finds more: arcs between segments visible but not entirely visible, where
    # Prop. 2 does not apply; each is confirmed by the ray-sampling test above.
    assert safe_graph(G).number_of_edges() > len(ref)


def test_paper_fewest_bounce_arcs(graphs):
    """The intervals of the paper's §7.1.2 plan 0 -> 17 -> 6 -> 16."""
    G = graphs("two_rooms")
    paper = {(0, 17): (0.3217, 0.3419), (17, 6): (2.4668, 2.6949), (6, 16): (1.0382, 1.3940)}
    for (i, j), (lo, hi) in paper.items():
        got = G[i][j]["interval"]
        assert got[0] == pytest.approx(lo, abs=1e-4) and got[1] == pytest.approx(hi, abs=1e-4)


def test_one_interval_per_homotopy_class_around_a_hole():
    # A pillar between a short piece of the floor and the whole ceiling: the beam can pass
    # left or right of it, never through it.
    env = Environment([[0, 0], [400, 0], [400, 100], [0, 100]],
                      holes=[[[190, 40], [210, 40], [210, 60], [190, 60]]])
    ivs = safe_intervals(env, (0, 195.0, 205.0), (2, 0.0, 400.0))
    assert len(ivs) == 2
    (a0, a1), (b0, b1) = sorted(ivs)
    # Right of the pillar: from x = 205 the ray must land before the far corner (400, 100),
    # and from x = 195 pass right of the pillar's corner (210, 40).
    assert a0 == pytest.approx(math.atan2(100, 195) + ROUNDING, abs=1e-9)
    assert a1 == pytest.approx(math.atan2(40, 15) - ROUNDING, abs=1e-9)
    # Left of the pillar: mirror image.
    assert b0 == pytest.approx(math.pi - math.atan2(40, 15) + ROUNDING, abs=1e-9)
    assert b1 == pytest.approx(math.pi - math.atan2(100, 195) - ROUNDING, abs=1e-9)
    assert a1 < b0  # the headings in between hit the pillar


def test_sub_interval_source_can_be_wider(load_model):
    env = load_model("two_rooms")
    part = partition(env)
    e, off, ln = int(part.seg_edge[0]), part.seg_offset[0], part.seg_length[0]
    whole = safe_intervals(env, (e, off, off + ln), (7, 0.0, float(env.edge_length[7])))
    half = safe_intervals(env, (e, off, off + ln / 2), (7, 0.0, float(env.edge_length[7])))
    w = lambda ivs: max((b - a for a, b in ivs), default=0.0)  # noqa: E731
    assert w(half) > w(whole)


# ------------------------------------------------------------- propositions and stats
@pytest.mark.parametrize("name", SMALL + ["office", "office_walls"])
def test_prop3_two_outgoing_safe_arcs(graphs, name):
    S = safe_graph(graphs(name))
    assert min(S.out_degree(v) for v in S) >= 2


def test_simple_bit_has_unreachable_segment(graphs):
    """Prop. 5 / Fig. 10: node 10 (edge v10 v11 of P') has no incoming safe arc."""
    stats = graph_stats(graphs("simple_bit"))
    assert stats.unreachable == (10,)
    part = graphs("simple_bit").graph["partition"]
    assert stats.unreachable_fraction == pytest.approx(part.seg_length[10] / part.seg_length.sum())


def test_two_rooms_stats_match_reference(graphs):
    stats = graph_stats(graphs("two_rooms"))
    # The reference's master pipeline: unreachable nodes [7, 14], fraction 0.0078894, 3 SCC,
    # 1 WCC (paper_two_rooms_example.json).
    assert stats.unreachable == (7, 14)
    assert stats.unreachable_fraction == pytest.approx(0.007889443217585335, rel=1e-9)
    assert (stats.scc, stats.wcc) == (3, 1)


@st.composite
def star_polygons(draw):
    n = draw(st.integers(5, 14))
    steps = np.array(draw(st.lists(st.floats(0.5, 1.5), min_size=n, max_size=n)))
    ang = np.cumsum(steps) / steps.sum() * 2 * np.pi
    r = np.array(draw(st.lists(st.floats(20.0, 100.0), min_size=n, max_size=n)))
    return np.c_[r * np.cos(ang), r * np.sin(ang)]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(star_polygons())
def test_prop3_on_random_polygons(ring):
    try:
        env = Environment(ring)
    except ValueError:
        return  # a draw that is not a simple polygon
    S = safe_graph(bounce_graph(env))
    assert min(S.out_degree(v) for v in S) >= 2


def test_built_graph_is_frozen(graphs):
    """Queries share one graph: it refuses structural changes (its G.graph dict stays open)."""
    G = graphs("square")
    assert nx.is_frozen(G)
    with pytest.raises(nx.NetworkXError):
        G.add_edge(0, 2)
    with pytest.raises(nx.NetworkXError):
        G.remove_node(0)
    assert G.number_of_edges() == 12


def test_parallel_build_equals_serial(load_model, graphs):
    """The office plan (285 segments) is built in worker processes by default; one process
    gives the same arcs and intervals."""
    G = graphs("office")
    H = bounce_graph(load_model("office"), workers=1)
    assert set(H.edges) == set(G.edges)
    assert all(H[i][j]["intervals"] == d["intervals"] for i, j, d in G.edges(data=True))


#: Draws that once failed: crossings 1e-11 before a corner (a sharp spike), from segments
#: 0.017 and 0.0033 long, which a vertex tolerance or the rounded hit point put on the corner.
_CORNER_RINGS = [np.array([
    [16.3823304, 11.4725434], [10.7496484, 16.8654991], [4.00835571, 19.5942105],
    [-3.61437902, 19.6706956], [-15.4946299, 12.6458073], [-19.8994138, 2.00332987],
    [-18.4281492, -7.77195704], [-12.869032, -15.309736], [-4.57454233, -19.4698116],
    [6.07846626, -19.05393], [57.1887728, -47.746144], [19.1910012, -5.6307613],
    [20.0, -4.8985872e-15]]), np.array([
    [16.4138628, 11.4273841], [8.25028074, 18.2190249], [-2.90055585, 25.7433596],
    [-13.7028156, 14.5682135], [-17.8154841, 9.08892325], [-31.1423215, -7.35906314],
    [-57.4168601, -38.1534151], [-9.4953124, -17.6022454], [4.74822764, -19.428184],
    [16.1923263, -11.7391894], [19.116461, -5.87885352], [32.0, -7.83773951e-15]])]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(star_polygons())
@example(_CORNER_RINGS[0])
@example(_CORNER_RINGS[1])
def test_intervals_confirmed_by_ray_sampling_on_random_polygons(ring):
    try:
        env = Environment(ring)
    except ValueError:
        return  # a draw that is not a simple polygon
    G = bounce_graph(env)
    part = G.graph["partition"]
    for i, j, d in G.edges(data=True):
        for lo, hi in d["intervals"]:
            seg = sample_rays(env, part, i, lo, hi, nx=11, nt=7)
            assert np.all(seg == j), (i, j, lo, hi, set(seg.tolist()))


def test_graph_invariant_under_similarity(load_model, graphs):
    env = load_model("two_rooms")
    G = graphs("two_rooms")
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    for kw in ({"offset": (1234.5, -77.0)}, {"matrix": rot}, {"matrix": -np.eye(2)},
               {"scale": 1e-3}, {"scale": 1e6}):
        H = bounce_graph(env.transformed(**kw))
        assert set(H.edges) == set(G.edges), kw
        for i, j, d in G.edges(data=True):
            e = H[i][j]
            assert len(e["intervals"]) == len(d["intervals"]), (kw, i, j)
            for a, b in zip(e["intervals"], d["intervals"], strict=True):
                assert np.allclose(a, b, atol=1e-9), (kw, i, j)
