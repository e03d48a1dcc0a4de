"""Patrol synthesis against the paper's closed forms and the independent simulator.

Known answers: Theorem 1's d_FP (and, in regular polygons, the symmetric fixed point
x = C·a / (1 + C)), Def. 11/12's product of contraction coefficients and Corollary 4's lap
count, all written out here from vertex coordinates. Lemma 3's range is compared with a
brute-force scan of θ by simulation. Every returned cycle is flown by
:mod:`synth.simulate`, which shoots rays against the original edges and knows nothing of the
partition, graph or transition maps the planner used.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from synth.cycles import cycle_data, lemma3_range, theorem1_fixed_point
from synth.errors import InvalidQueryError
from synth.graph import bounce_graph, safe_graph
from synth.model_files import load_environment
from synth.patrol import PatrolQuery, convex_patrol, plan_patrol
from synth.patrol_query import candidate_cycles
from synth.report import patrol_report
from synth.rules import Rule
from synth.simulate import rollout, run_schedule

CONVEX = ("square", "pentagon", "heptagon")


def interior_angles(v):
    """Interior angle at every vertex of a convex CCW ring, from dot products."""
    a = np.roll(v, 1, axis=0) - v
    b = np.roll(v, -1, axis=0) - v
    cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.arccos(np.clip(cos, -1, 1))


def def11_product(env, theta):
    """Def. 12: product of Def. 11's right-transition coefficients sin θ / sin(θ + φ)."""
    phi = interior_angles(env.outer)
    # The bounce from edge k to edge k+1 turns at vertex k+1.
    return float(np.prod(np.sin(theta) / np.sin(theta + np.roll(phi, -1))))


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("name", CONVEX)
@pytest.mark.parametrize("frac", [0.3, 0.6, 0.9])
def test_theorem1_fixed_point_and_contraction(graphs, name, frac):
    G = graphs(name)
    env = G.graph["environment"]
    _, th_max = lemma3_range(env)
    theta = frac * th_max
    res = convex_patrol(G, theta=theta)
    assert res.status == "optimal" and res.verified
    assert res.edges == tuple(range(env.n_edges))
    C = def11_product(env, theta)
    assert res.cycle.contraction == pytest.approx(C, rel=1e-9)
    d_fp = theorem1_fixed_point(env, theta)
    assert res.cycle.positions[0] == pytest.approx(d_fp, abs=1e-9 * env.scale)
    phi = interior_angles(env.outer)
    if np.ptp(phi) < 1e-9 and np.ptp(env.edge_length) < 1e-6:
        # Regular polygon: by symmetry every contact sits at x = C1 (a − x).
        c1 = math.sin(theta) / math.sin(theta + phi[0])
        a = float(env.edge_length[0])
        assert d_fp == pytest.approx(c1 * a / (1 + c1), rel=1e-9)
        assert np.allclose(res.cycle.positions, c1 * a / (1 + c1), rtol=1e-9)
    # The simulator converges to the predicted contacts (Fig. 9), from anywhere on edge 0.
    n = env.n_edges
    laps = min(400, math.ceil(math.log(1e-10) / math.log(C)) + 2)
    rng = np.random.default_rng(0)
    starts = rng.uniform(0, env.edge_length[0], 20)
    sim = rollout(env, Rule("fixed", theta=theta), start_edge=0, start_positions=starts,
                  first_heading=theta, bounces=n * laps)
    assert np.all(sim.edges[:, :: 1] == np.arange(n * laps + 1) % n)
    last = sim.points[:, n * (laps - 1): n * laps]
    assert np.allclose(last, res.cycle.points[None], atol=1e-6 * env.scale)


@pytest.mark.parametrize("name", ("square", "pentagon"))
def test_lemma3_range_matches_brute_force_scan(graphs, name):
    _brute_force_lemma3(graphs(name).graph["environment"], regular=True)


def test_lemma3_range_irregular_heptagon(graphs):
    _brute_force_lemma3(graphs("heptagon").graph["environment"], regular=False)


def _brute_force_lemma3(env, *, regular):
    """Scan θ: a θ is good when every bounce from every edge lands on the next edge (one
    bounce from 41 positions per edge, including near the ends) and a simulated lap
    contracts. Lemma 3 is exact for regular polygons and sufficient in general."""
    n = env.n_edges
    step = 0.002
    thetas = np.arange(step, math.pi / 2, step)
    safe = np.ones(len(thetas), dtype=bool)
    for e in range(n):
        ell = float(env.edge_length[e])
        pos = np.concatenate([[1e-7 * ell], np.linspace(0, ell, 41)[1:-1], [ell * (1 - 1e-7)]])
        P, T = np.meshgrid(pos, thetas)
        sim = rollout(env, Rule("fixed", theta=0.5), start_edge=e, start_positions=P.ravel(),
                      first_heading=T.ravel(), bounces=1)
        lands = (sim.edges[:, 1] == (e + 1) % n).reshape(T.shape)
        safe &= lands.all(axis=1)
    contracts = np.zeros(len(thetas), dtype=bool)
    a = 0.5 * float(env.edge_length[0])
    for k, th in enumerate(thetas):
        if not safe[k]:
            continue
        sim = rollout(env, Rule("fixed", theta=float(th)), start_edge=0,
                      start_positions=[a - 1e-3, a + 1e-3], first_heading=float(th), bounces=n)
        ratio = abs(np.diff(sim.positions[:, n])[0]) / 2e-3
        contracts[k] = ratio < 1.0
    good = safe & contracts
    lo, th_max = lemma3_range(env)
    assert lo == 0.0
    # Lemma 3's range is sufficient: every scanned θ inside it is good.
    assert good[thetas < th_max - 1e-9].all()
    # Its safety term is exact: the largest θ whose bounces all land on the next edge.
    v = env.outer
    reach = []
    for i in range(n):
        p, q, r = v[i], v[(i + 1) % n], v[(i + 2) % n]
        u, w = q - p, r - p
        reach.append(math.acos(np.dot(u, w) / (np.linalg.norm(u) * np.linalg.norm(w))))
    last_safe = thetas[safe].max()
    assert min(reach) - step <= last_safe <= min(reach) + 1e-9
    if regular:
        # Regular polygons: both terms coincide and the range is exactly the good set.
        assert th_max - step <= thetas[good].max() <= th_max
        assert not good[thetas > th_max + 1e-9].any()


@pytest.mark.parametrize("name", CONVEX)
def test_corollary4_laps_to_epsilon(graphs, name):
    G = graphs(name)
    env = G.graph["environment"]
    _, th_max = lemma3_range(env)
    theta = 0.8 * th_max
    eps = 1e-3 * float(env.edge_length[0])
    res = convex_patrol(G, theta=theta, epsilon=eps)
    C = def11_product(env, theta)
    ell = float(env.edge_length[0])
    k = math.ceil(math.log(eps / (2 * ell)) / math.log(C))
    assert res.cycle.laps_to_epsilon == k
    assert res.cycle.bounces_to_epsilon == k * env.n_edges
    n = env.n_edges
    sim = rollout(env, Rule("fixed", theta=theta), start_edge=0,
                  start_positions=np.linspace(0, ell, 1002)[1:-1], first_heading=theta,
                  bounces=n * k)
    assert np.ptp(sim.positions[:, n * k]) < eps


def test_constant_patrol_square_closed_form(graphs):
    # One interval [margin, hi] for all four bounces: the worst case tan(hi)^4 meets rho.
    G = graphs("square")
    res = convex_patrol(G, rho=0.3)
    assert res.status == "optimal" and res.query.constant
    assert np.ptp(res.intervals[:, 1]) == 0
    assert res.intervals[0, 1] == pytest.approx(math.atan(0.3**0.25), abs=1e-6)
    assert res.cycle.worst_contraction == pytest.approx(0.3, rel=1e-5)


# ------------------------------------------------------------------------- optimality
@pytest.mark.parametrize("name", ("square", "pentagon", "heptagon"))
@pytest.mark.parametrize("constant", [False, True])
def test_patrol_width_matches_grid_search(graphs, name, constant):
    """The widest narrowest interval over a real cycle vs a dense grid over placements."""
    G = graphs(name)
    env = G.graph["environment"]
    n = env.n_edges
    res = plan_patrol(G, edges=tuple(range(n)), rho=0.3, constant=constant)
    assert res.status == "optimal"
    # Grid search with the paper's coefficients: stage k has worst case at an end of its
    # interval; the safe range is (0, θ_reach,k) with the margin kept from 0.
    phi = np.roll(interior_angles(env.outer), -1)
    v = env.outer
    reach = np.array([_angle(v[i], v[(i + 1) % n], v[(i + 2) % n]) for i in range(n)])
    margin = res.query.margin
    x = np.linspace(margin, reach.max(), 20001)

    def Lk(t, k):
        return np.log(np.sin(t) / np.sin(t + phi[k]))

    def h(w):
        if constant:
            top = reach.min() - w
            xs = x[x <= top]
            if len(xs) == 0:
                return math.inf
            return float(sum(np.maximum(Lk(xs, k), Lk(xs + w, k)) for k in range(n)).min())
        tot = 0.0
        for k in range(n):
            xs = x[x <= reach[k] - w]
            if len(xs) == 0:
                return math.inf
            tot += float(np.maximum(Lk(xs, k), Lk(xs + w, k)).min())
        return tot

    a, b = 0.0, float(reach.min() - margin)
    if h(b) <= math.log(0.3):
        a = b
    for _ in range(40):
        m = 0.5 * (a + b)
        a, b = (m, b) if h(m) <= math.log(0.3) else (a, m)
    assert abs(res.width - a) < 1e-4, (res.width, a)


def _angle(p, q, r):
    u, w = q - p, r - p
    return math.acos(np.dot(u, w) / (np.linalg.norm(u) * np.linalg.norm(w)))


def test_tradeoff_curve_monotone(graphs):
    G = graphs("pentagon")
    rhos = (0.02, 0.1, 0.3, 0.5, 0.7, 0.9, 0.98)
    res = plan_patrol(G, edges=(0, 1, 2, 3, 4), objective="tradeoff", rhos=rhos, rho=0.5)
    assert res.status == "optimal"
    assert np.allclose(res.curve[:, 0], rhos)
    w = res.curve[:, 1]
    assert np.all(np.isfinite(w))
    assert np.all(np.diff(w) > 0)  # in a regular polygon the budget always binds
    assert res.width == pytest.approx(w[rhos.index(0.5)], abs=1e-7)


# ------------------------------------------------------------------------- simulation
CASES = [
    ("square", dict(edges=(0, 1, 2, 3), rho=0.5)),
    ("square", dict(edges=(0, 2), max_bounces=4, rho=0.5)),
    ("pentagon", dict(edges=(0, 1, 2, 3, 4), rho=0.9, constant=True)),
    ("heptagon", dict(edges=tuple(range(7)), objective="contraction", width=0.05)),
    ("heptagon", dict(edges=tuple(range(7)), objective="contraction")),
    ("office", dict(edges=(3, 4, 5, 6), rho=0.5)),
    ("office", dict(edges=(3, 4, 5), objective="contraction", width=0.02)),
]


@pytest.mark.parametrize("name,options", CASES)
def test_returned_cycles_hold_in_simulation(graphs, name, options):
    G = graphs(name)
    env = G.graph["environment"]
    part = G.graph["partition"]
    res = plan_patrol(G, **options)
    assert res.status == "optimal" and res.verified, res.reason
    c = res.cycle
    L = len(res.segments)
    s0 = res.segments[0]
    off, ell = float(part.seg_offset[s0]), float(part.seg_length[s0])
    rho = c.worst_contraction
    conf = c.confinement[0]
    d0 = max(conf[0], ell - conf[1])
    laps = int(min(40, max(3, math.ceil(math.log(1e-9) / math.log(max(rho, 1e-300))))))
    sim = run_schedule(env, start_edge=int(part.seg_edge[s0]), start_positions=(off, off + ell),
                       robots=1000, intervals=np.tile(res.intervals, (laps, 1)), seed=5)
    # Every lap follows the cycle: same original edges, and inside the cycle's segments.
    seg_of_stage = np.array(res.segments * laps + res.segments[:1])
    assert np.all(sim.alive)
    assert np.all(sim.edges == part.seg_edge[seg_of_stage][None])
    local = sim.positions - part.seg_offset[seg_of_stage][None]
    tol = 1e-7 * env.scale
    assert np.all(local >= -tol) and np.all(local <= part.seg_length[seg_of_stage][None] + tol)
    # The possible positions on the first segment approach the confinement interval at least
    # as fast as the predicted worst-case factor per lap (Hausdorff contraction).
    for j in range(laps + 1):
        p = local[:, j * L]
        excess = max(conf[0] - p.min(), p.max() - conf[1], 0.0)
        assert excess <= rho**j * d0 + tol, (j, excess, rho**j * d0)
        assert np.ptp(p) <= (conf[1] - conf[0]) + 2 * rho**j * d0 + tol
    if rho**laps * d0 < 1e-6 * ell:
        # Converged: every contact of the last lap lies in its stage's confinement interval.
        for k in range(L):
            p = local[:, (laps - 1) * L + k]
            lo, hi = c.confinement[k]
            slack = 1e-5 * ell + tol
            assert p.min() >= lo - slack and p.max() <= hi + slack
    if res.width == 0:
        # Fixed headings: Corollary 3, |x_k − x*| <= C^k ℓ.
        err = np.abs(local[:, ::L] - c.positions[0])
        assert np.all(err <= c.contraction ** np.arange(laps + 1) * ell + tol)
    else:
        # The predicted confinement is not loose: the robots fill most of it.
        seen = local[:, (laps // 2) * L::L]
        assert np.ptp(seen) >= 0.5 * (conf[1] - conf[0])


def test_funnel_rate_is_the_predicted_factor(graphs):
    """Narrow intervals near Lemma 3's limit contract slowly, so the per-lap bound binds."""
    G = graphs("pentagon")
    env = G.graph["environment"]
    part = G.graph["partition"]
    _, th_max = lemma3_range(env)
    theta = 0.955 * th_max
    iv = np.tile([theta - 0.002, theta + 0.002], (5, 1))
    c = cycle_data(part, (0, 1, 2, 3, 4), np.full(5, theta), iv)
    rho, conf, ell = c.worst_contraction, c.confinement[0], float(env.edge_length[0])
    assert 0.6 < c.contraction < rho < 0.95  # slow: the bound matters for many laps
    d0 = max(conf[0], ell - conf[1])
    laps = 40
    sim = run_schedule(env, start_edge=0, start_positions=(0.0, ell), robots=1000,
                       intervals=np.tile(iv, (laps, 1)), seed=9)
    assert np.all(sim.edges == np.arange(5 * laps + 1) % 5)
    p = sim.positions[:, ::5]
    excess = np.maximum.reduce([conf[0] - p.min(axis=0), p.max(axis=0) - conf[1],
                                np.zeros(laps + 1)])
    bound = rho ** np.arange(laps + 1) * d0
    assert np.all(excess <= bound + 1e-9 * env.scale)
    # ... and is nearly attained early on (the worst case is a real case, not slack).
    assert excess[3] >= 0.3 * bound[3]
    # Fixed headings: the distance to the fixed point shrinks by exactly C per lap.
    fixed = rollout(env, Rule("fixed", theta=theta), start_edge=0,
                    start_positions=[0.1 * ell, 0.9 * ell], first_heading=theta, bounces=50)
    c0 = cycle_data(part, (0, 1, 2, 3, 4), np.full(5, theta))
    d = np.abs(fixed.positions[:, ::5] - c0.positions[0])
    assert np.allclose(d[:, 1:] / d[:, :-1], c0.contraction, rtol=1e-6)


# ------------------------------------------------------------------- non-convex example
def test_office_room_patrol_found_and_verified(graphs):
    G = graphs("office")
    part = G.graph["partition"]
    # Room below the corridor's left end: left wall 3, floor 4, right wall 5, top wall 6.
    res = plan_patrol(G, edges=(3, 4, 5, 6), rho=0.5)
    assert res.status == "optimal" and res.verified
    assert res.edges == (3, 4, 5, 6)
    assert res.width > 0.1
    assert res.cycle.worst_contraction <= 0.5 * (1 + 1e-9)
    # The same cycle asked for by segments.
    seg = plan_patrol(G, segments=res.segments, rho=0.5)
    assert seg.segments == res.segments
    assert seg.width == pytest.approx(res.width, abs=1e-7)
    # The room's contacts all lie inside the room.
    pts = res.cycle.points
    assert np.all((pts[:, 0] >= 0) & (pts[:, 0] <= 240) & (pts[:, 1] >= 100)
                  & (pts[:, 1] <= 390))
    assert part.n_segments > part.env.n_edges  # really a partitioned, non-convex boundary


def test_office_impossible_requests_say_why(graphs):
    G = graphs("office")
    # The room's top wall is split by the door into collinear edges 6 and 2: no bounce
    # can go from one to the other, so the room's five walls cannot be patrolled in order.
    res = plan_patrol(G, edges=(2, 3, 4, 5, 6))
    assert res.status == "infeasible" and not res.found
    assert "no safe bounce from edge 6 to edge 2" in res.reason
    d = res.to_plan_dict()
    assert d["status"] == "infeasible" and "cycle" not in d and d["certified"] is False
    # A contraction budget no cycle can meet.
    res = plan_patrol(G, edges=(3, 4, 5, 6), rho=1e-30)
    assert res.status == "infeasible"
    assert "contract" in res.reason and res.candidates_tried >= 1
    # One interval for every stage: the room's stages share no safe action.
    res = plan_patrol(G, edges=(3, 4, 5), constant=True)
    assert res.status == "infeasible"
    assert "no single action is safe for every stage" in res.reason


# -------------------------------------------------------------------------- candidates
def _brute_cycles(G, query):
    """Every closed walk of the safe graph obeying the colour rule, by exhaustive product."""
    part = G.graph["partition"]
    S = safe_graph(G)
    seq = query.sequence
    colour = part.seg_edge
    out = []
    nodes = list(S.nodes)
    for length in range(query.min_bounces, query.max_bounces + 1):
        for walk in itertools.product(nodes, repeat=length):
            if colour[walk[0]] != seq[0]:
                continue
            if not all(S.has_edge(a, b) for a, b in zip(walk, walk[1:] + walk[:1],
                                                        strict=True)):
                continue
            requested = [colour[s] for s in walk if colour[s] in seq]
            others_ok = all(colour[s] in seq or query.max_bounces > len(seq) for s in walk)
            if requested == list(seq) and others_ok:
                out.append(tuple(int(s) for s in walk))
    return out


@pytest.mark.parametrize("name,edges,maxb", [("square", (0, 2), 4), ("square", (0, 1), 4),
                                             ("pentagon", (0, 2, 4), 5),
                                             ("pentagon", (1, 3), 4)])
def test_candidates_match_exhaustive_enumeration(graphs, name, edges, maxb):
    G = graphs(name)
    q = PatrolQuery(edges=edges, max_bounces=maxb, cap=10_000)
    got = candidate_cycles(G, q)
    ref = _brute_cycles(G, q)
    assert sorted(got.cycles) == sorted(ref)
    assert not got.truncated
    lengths = [len(c) for c in got.cycles]
    assert lengths == sorted(lengths)  # shortest first


def test_candidate_cap_is_reported(graphs):
    G = graphs("pentagon")
    full = candidate_cycles(G, PatrolQuery(edges=(0, 2), max_bounces=7, cap=10_000))
    capped = candidate_cycles(G, PatrolQuery(edges=(0, 2), max_bounces=7, cap=3))
    assert full.count > 3 and not full.truncated
    assert capped.count == 3 and capped.truncated and capped.cap == 3
    assert [len(c) for c in capped.cycles] == sorted(len(c) for c in full.cycles)[:3]
    res = plan_patrol(G, edges=(0, 2), max_bounces=7, cap=3)
    assert (res.candidates, res.cap, res.truncated) == (3, 3, True)
    assert 1 <= res.candidates_tried <= 3


# ----------------------------------------------------------------------- records, I/O
def test_plan_dict_is_the_design_format(graphs):
    G = graphs("office")
    part = G.graph["partition"]
    res = plan_patrol(G, edges=(3, 4, 5, 6), rho=0.5)
    d = json.loads(json.dumps(res.to_plan_dict()))
    assert d["kind"] == "patrol" and d["status"] == "optimal"
    assert d["certified"] is True and res.to_plan_dict(certify=False)["certified"] is False
    assert d["environment"]["outer"] == part.env.outer.tolist()
    st = d["stages"]
    assert [s["from"] for s in st] == list(res.segments)
    assert [s["to"] for s in st] == list(res.segments[1:] + res.segments[:1])
    for s, iv in zip(st, res.intervals, strict=True):
        assert s["from_endpoints"] == [part.seg_start[s["from"]].tolist(),
                                       part.seg_end[s["from"]].tolist()]
        assert s["actions"] == iv.tolist()
    assert d["required_accuracy"] == pytest.approx(res.width / 2)
    assert d["start"]["segment"] == res.segments[0]
    cyc = d["cycle"]
    assert np.allclose(cyc["contact_points"], res.cycle.points)
    assert len(cyc["confinement"]) == len(res.segments)
    assert cyc["laps_to_epsilon"] == res.cycle.laps_to_epsilon
    assert d["candidates"]["count"] == res.candidates


def test_report_table(graphs):
    res = plan_patrol(graphs("square"), edges=(0, 1, 2, 3), rho=0.5)
    text = patrol_report(res)
    lines = text.splitlines()
    assert lines[0] == "patrol of edges 0, 1, 2, 3: optimal"
    assert sum(1 for ln in lines if ln.split()[:1] in (["0"], ["1"], ["2"], ["3"])) == 4
    assert "contraction per lap" in text and "candidates: 1 (cap 100)" in text
    bad = patrol_report(plan_patrol(graphs("square"), edges=(0, 2)))
    assert "infeasible" in bad and "reason:" in bad


def test_result_record_fields(graphs):
    res = plan_patrol(graphs("square"), edges=(0, 1, 2, 3), rho=0.5)
    assert set(res.timings) == {"candidates", "optimise", "cycle", "total"}
    assert res.solves >= 1 and res.candidates_tried == 1
    with pytest.raises(AttributeError):
        res.status = "x"
    with pytest.raises(ValueError):
        res.intervals[0, 0] = 1.0


def test_invariance_under_rotation_scaling_translation():
    env = load_environment("pentagon")
    moved = env.transformed(matrix=[[0, -1], [1, 0]], offset=(500.0, -20.0), scale=3.0)
    a = plan_patrol(bounce_graph(env), edges=(0, 1, 2, 3, 4), rho=0.4)
    b = plan_patrol(bounce_graph(moved), edges=(0, 1, 2, 3, 4), rho=0.4)
    assert a.segments == b.segments
    assert np.allclose(a.intervals, b.intervals, atol=1e-7)
    # Positions follow the headings, which agree to the solver's tolerance.
    assert np.allclose(3.0 * a.cycle.positions, b.cycle.positions, rtol=1e-5)
    assert np.allclose(3.0 * a.cycle.confinement, b.cycle.confinement, rtol=1e-5, atol=1e-5)


def test_query_validation(graphs):
    G = graphs("square")
    with pytest.raises(InvalidQueryError, match="edge 9 does not exist"):
        plan_patrol(G, edges=(0, 9))
    with pytest.raises(InvalidQueryError, match="objective"):
        PatrolQuery(edges=(0, 1), objective="fastest")
    with pytest.raises(InvalidQueryError, match="rho"):
        PatrolQuery(edges=(0, 1), rho=1.0)
    with pytest.raises(InvalidQueryError, match="exactly one"):
        PatrolQuery(edges=(0, 1), segments=(0, 1))
    with pytest.raises(InvalidQueryError, match="bounces"):
        PatrolQuery(edges=(0, 1, 2), max_bounces=2)
    with pytest.raises(InvalidQueryError, match="convex"):
        lemma3_range(load_environment("office"))
    res = plan_patrol(G, edges=(1, 1))
    assert res.status == "infeasible" and "follows itself" in res.reason


def test_degenerate_answers_are_named(graphs):
    # Two adjacent walls of the square: the cycle collapses into their shared corner, and the
    # record says so instead of a plain "optimal"; the four-wall lap is not degenerate.
    corner = plan_patrol(graphs("square"), edges=(0, 1))
    assert corner.found and any("collapses onto the corners" in w for w in corner.warnings)
    assert corner.to_plan_dict()["warnings"] == list(corner.warnings)
    assert "warning: the limit cycle collapses" in patrol_report(corner)
    lap = plan_patrol(graphs("square"), edges=(0, 1, 2, 3))
    assert lap.found and lap.warnings == ()


@pytest.mark.parametrize("name, request_", [
    ("square", {"edges": (0, 1, 2, 3)}), ("pentagon", {"edges": (0, 1, 2, 3, 4)}),
    ("heptagon", {"edges": (0, 2, 4)}), ("two_rooms", {"segments": (5, 6, 12, 16)})])
@pytest.mark.parametrize("frac", [0.001, 0.01])
def test_patrols_at_a_clearance_pass_their_certificate_and_simulation(name, request_, frac):
    """At a clearance D every stage lands D inside the piece the plan records and the next
    leaves from that piece less D, so a tracked set is recorded widened by D and the lap
    lands D inside the goal. The patrols were found but recorded as the sets themselves,
    and every one of these failed its certificate ("stage 0: the beam is not safe")."""
    from synth.certify import certify_plan, simulate_plan

    env = load_environment(name)
    G = bounce_graph(env.with_clearance(frac * env.scale))
    r = plan_patrol(G, **request_)
    assert r.found
    plan = r.to_plan()
    assert certify_plan(plan) == []
    assert plan.certified
    sim = simulate_plan(plan, robots=100, laps=3)
    assert sim.failures == 0 and sim.on_plan.all()


@pytest.mark.parametrize("name, edges", [("square", (0, 1, 2, 3)), ("pentagon", (0, 1, 2, 3, 4))])
def test_entering_a_patrol_at_a_clearance(name, edges):
    """A funnel into an invariant patrol at a clearance of 1 %: certified, and robots flown
    from the start set through two laps stay on the plan (every entry here was infeasible
    when the funnel kept the NLP's intervals, which no beam passes by D)."""
    from synth.certify import certify_plan, simulate_plan
    from synth.patrol_entry import enter_patrol

    env = load_environment(name)
    G = bounce_graph(env.with_clearance(0.01 * env.scale))
    plan = enter_patrol(G, plan_patrol(G, edges=edges), "e2:10:30")
    assert plan.found and plan.certified, plan.reason
    assert certify_plan(plan) == []
    sim = simulate_plan(plan, robots=100, laps=2)
    assert sim.failures == 0 and sim.on_plan.all()


def test_whole_segment_patrol_at_a_clearance_is_checked_from_the_segment_less_d(caplog):
    """two_rooms' patrol of walls 0, 9, 10 at a clearance of 1 %: its whole-segment cycles
    leave each segment from D inside it (where the stage before lands, and the graph's arcs
    leave from). The re-check took them from the whole segment, corners included, which a
    corner's rule fails: every candidate was dropped with a warning and only an invariant
    patrol was found. Now the whole-segment patrol is found, certified and flown."""
    import logging

    from synth.certify import certify_plan, simulate_plan
    env = load_environment("two_rooms")
    G = bounce_graph(env.with_clearance(0.01 * env.scale))
    with caplog.at_level(logging.WARNING, logger="synth"):
        r = plan_patrol(G, PatrolQuery(edges=(0, 9, 10)))
    assert not [m for m in caplog.messages if "failed beam_is_safe" in m]
    assert r.status == "optimal" and "invariant" not in (r.reason or "")
    plan = r.to_plan()
    assert certify_plan(plan) == []
    assert simulate_plan(plan, robots=200, laps=3).failures == 0
