"""Clearance (issue 11, item 4): beams that pass every wall by D and land D inside.

Checked against closed forms (a blocker's asin bound, a landing limit), against rays sampled
and shot with shapely (nothing of synth's beam test), and for D = 0 against today's graph.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point

from synth.cache import graph_key
from synth.certify import beam_clearance_exact, certify_plan
from synth.environment import Environment
from synth.graph import bounce_graph
from synth.navigate import plan_navigation
from synth.safety import safe_intervals
from synth.transition import beam_is_safe

#: A 10 x 10 room with one 1 x 1 block at [7, 8] x [4, 5] (edge 0 the floor, edge 2 the
#: ceiling, running from (10, 10) to (0, 10)).
ROOM = Environment([[0, 0], [10, 0], [10, 10], [0, 10]],
                   [[[7, 4], [8, 4], [8, 5], [7, 5]]], name="room")


def _first_hit(env, p, d):
    """First boundary point of the ray p + t d (t > 0) by shapely: (point, edge)."""
    far = p + d * 4 * env.scale
    best, edge = None, -1
    for k in range(env.n_edges):
        seg = LineString([env.edge_start[k], env.edge_end[k]])
        x = seg.intersection(LineString([p, far]))
        if x.is_empty:
            continue
        for q in shapely.get_parts(x):
            pts = np.asarray(q.coords)
            for c in pts:
                t = float(np.dot(c - p, d))
                if t > 1e-9 * env.scale and (best is None or t < best[0]):
                    best, edge = (t, c), k
    return (None, -1) if best is None else (best[1], edge)


def brute_clearance(env, seg_s, x_lo, x_hi, seg_t, lo, hi, D, n=9):
    """Worst violation over sampled rays of the three clearance tests (<= 0: all met).

    ``seg_s``/``seg_t`` are (edge, start arc, end arc) of the source and target pieces.
    Returns the largest of: D minus a landing's distance to the target piece's ends (or inf
    when a ray lands elsewhere), D minus a considered vertex's distance to a ray, D minus a
    landing's distance to another edge.
    """
    es, et = seg_s[0], seg_t[0]
    s0, s1 = env.edge_start[es], env.edge_end[es]
    tan = (s1 - s0) / np.linalg.norm(s1 - s0)
    nrm = np.array([-tan[1], tan[0]])
    t0, t1 = env.edge_start[et], env.edge_end[et]
    td = (t1 - t0) / np.linalg.norm(t1 - t0)
    tn = np.array([-td[1], td[0]])
    worst = -np.inf
    walls = [LineString([env.edge_start[k], env.edge_end[k]]) for k in range(env.n_edges)]
    verts = [Point(v) for v in env.vertices]
    above = (env.vertices - s0) @ nrm > 1e-9 * env.scale
    # On the source's side of the target's line, or on that line above the source's (the
    # target's own corners, which a slanting ray passes before it lands).
    near_side = ((env.vertices - t0) @ tn > 1e-9 * env.scale) | (
        (np.abs((env.vertices - t0) @ tn) <= 1e-9 * env.scale) & above)
    for x in np.linspace(x_lo, x_hi, n):
        p = s0 + tan * x
        for th in np.linspace(lo, hi, n):
            d = math.cos(th) * tan + math.sin(th) * nrm
            hit, e = _first_hit(env, p, d)
            if e != et:
                return math.inf
            u = float((hit - t0) @ td)
            worst = max(worst, D - (u - seg_t[1]), D - (seg_t[2] - u))
            ray = LineString([p, hit])
            for k, v in enumerate(verts):
                if above[k] and near_side[k]:
                    worst = max(worst, D - ray.distance(v))
            for k, w in enumerate(walls):
                if k not in (es, et):
                    worst = max(worst, D - w.distance(Point(hit)))
    return worst


# ------------------------------------------------------------------------- closed forms
def test_blocker_bound_is_asin_closed_form():
    """From [4, 6] of the floor to the ceiling, passing left of the block by D = 0.3: the
    narrowest ray must clear the block's corner (7, 5) by 0.3 (theta_w + asin(D / r)), the
    widest land 0.3 inside the ceiling's far end (x >= 0.3)."""
    D = 0.3
    got = safe_intervals(ROOM.with_clearance(D), (0, 4.0, 6.0), (2, 0.0, 10.0))
    lo = math.atan2(5, 1) + math.asin(D / math.hypot(1, 5))
    hi = math.atan2(10, 0.3 - 4)
    assert len(got) == 1
    assert got[0][0] == pytest.approx(lo, abs=2e-6) and got[0][0] >= lo
    assert got[0][1] == pytest.approx(hi, abs=2e-6) and got[0][1] <= hi
    # Without a clearance the same class is bounded by the corner itself.
    free = safe_intervals(ROOM, (0, 4.0, 6.0), (2, 0.0, 10.0))
    assert free[0][0] == pytest.approx(math.atan2(5, 1), abs=2e-6)


def test_interval_meets_the_clearance_by_sampled_rays():
    D = 0.3
    (lo, hi), = safe_intervals(ROOM.with_clearance(D), (0, 4.0, 6.0), (2, 0.0, 10.0))
    assert brute_clearance(ROOM, (0,), 4.0, 6.0, (2, 0.0, 10.0), lo, hi, D) <= 1e-9
    (lo0, hi0), = safe_intervals(ROOM, (0, 4.0, 6.0), (2, 0.0, 10.0))
    assert brute_clearance(ROOM, (0,), 4.0, 6.0, (2, 0.0, 10.0), lo0, hi0, D) > 0.1


def test_exact_certificate_agrees_with_the_closed_form():
    D = 0.3
    lo = math.atan2(5, 1) + math.asin(D / math.hypot(1, 5))
    hi = math.atan2(10, 0.3 - 4)
    env = ROOM.with_clearance(D)
    assert beam_clearance_exact(env, (0, 4.0, 6.0), (2, 0.0, 10.0), lo + 1e-6, hi - 1e-6,
                                D) is None
    why = beam_clearance_exact(env, (0, 4.0, 6.0), (2, 0.0, 10.0), lo - 1e-3, hi - 1e-6, D)
    assert why is not None and "vertex" in why
    why = beam_clearance_exact(env, (0, 4.0, 6.0), (2, 0.0, 10.0), lo + 1e-6, hi + 1e-3, D)
    assert why is not None and "inside the target" in why


# --------------------------------------------------------------------------- the graph
@pytest.mark.parametrize("name", ["two_rooms", "l_shape", "doorway"])
def test_clearance_zero_gives_todays_graph(load_model, name):
    env = load_model(name)
    G, G0 = bounce_graph(env), bounce_graph(env, clearance=0.0)
    assert env.with_clearance(0.0) is env and graph_key(env) == graph_key(env.with_clearance(0))
    assert sorted(G.edges) == sorted(G0.edges)
    for u, v, d in G.edges(data=True):
        assert G0[u][v]["intervals"] == d["intervals"]


def test_every_arc_meets_the_clearance_by_sampled_rays(load_model):
    """Every safe arc of two_rooms at D = 1 % of its size, from D inside its source segment,
    against shapely-shot rays; and clearance-free arcs do violate it (the check can fail)."""
    env = load_model("two_rooms")
    D = 0.01 * env.scale
    G = bounce_graph(env, clearance=D)
    part = G.graph["partition"]
    arcs = [(u, v, d["interval"]) for u, v, d in G.edges(data=True) if d["interval"]]
    assert len(arcs) > 20
    for u, v, (lo, hi) in arcs[:: max(1, len(arcs) // 25)]:
        e_s, off_s, ln_s = part.seg_edge[u], part.seg_offset[u], part.seg_length[u]
        e_t, off_t, ln_t = part.seg_edge[v], part.seg_offset[v], part.seg_length[v]
        worst = brute_clearance(env, (e_s,), off_s + D, off_s + ln_s - D,
                                (e_t, off_t, off_t + ln_t), lo, hi, D, n=5)
        assert worst <= 1e-9 * env.scale, (u, v, worst)
    G0 = bounce_graph(env)
    bad = 0
    for u, v, d in list(G0.edges(data=True))[::7]:
        if d["interval"] is None:
            continue
        lo, hi = d["interval"]
        e_s, off_s, ln_s = part.seg_edge[u], part.seg_offset[u], part.seg_length[u]
        e_t, off_t, ln_t = part.seg_edge[v], part.seg_offset[v], part.seg_length[v]
        bad += brute_clearance(env, (e_s,), off_s + D, off_s + ln_s - D,
                               (e_t, off_t, off_t + ln_t), lo, hi, D, n=3) > 0
    assert bad > 0


def test_plan_with_clearance_is_certified_and_recorded(load_model):
    env = load_model("two_rooms")
    D = 0.005 * env.scale
    G = bounce_graph(env, clearance=D)
    part = G.graph["partition"]
    start = f"0:{0.25 * part.seg_length[0]}:{0.75 * part.seg_length[0]}"
    plan = plan_navigation(G, start, 16, objective="widest")
    assert plan.found
    d = plan.to_dict()
    assert d["environment"]["clearance"] == D
    assert certify_plan(d) == []
    # The same stages without the clearance's narrowing fail its exact re-check.
    plan0 = plan_navigation(bounce_graph(env), start, 16, objective="widest")
    d0 = plan0.to_dict()
    d0["environment"]["clearance"] = D
    fails = certify_plan(d0)
    assert fails and all("clearance" in f for f in fails), fails


#: A floor at y = 2 stepping down at the reflex corner (4, 2) to y = 0; edge 0 is the upper
#: floor (0, 2) -> (4, 2), edge 3 the right wall (10, 0) -> (10, 10).
STEP = Environment([[0, 2], [4, 2], [4, 0], [10, 0], [10, 10], [0, 10]], name="step")


def test_reflex_corner_at_the_source_end_is_passed_by_the_clearance():
    """From [1, 3] of the upper floor to the right wall: the narrowest ray passes the corner
    (4, 2), 1 ahead on the floor's own line, at distance sin(lo), so lo >= asin(D); the
    widest lands D below the wall's top end. Without clearance the corner allows lo -> 0."""
    D = 0.3
    (lo, hi), = safe_intervals(STEP.with_clearance(D), (0, 1.0, 3.0), (3, 0.0, 10.0))
    assert lo == pytest.approx(math.asin(D), abs=2e-6) and lo >= math.asin(D)
    assert hi == pytest.approx(math.atan2(10 - D - 2, 9), abs=2e-6)
    (lo0, _), = safe_intervals(STEP, (0, 1.0, 3.0), (3, 0.0, 10.0))
    assert lo0 < 1e-3
    assert brute_clearance(STEP, (0,), 1.0, 3.0, (3, 0.0, 10.0), lo, hi, D) <= 1e-9
    env = STEP.with_clearance(D)
    assert beam_clearance_exact(env, (0, 1.0, 3.0), (3, 0.0, 10.0), lo, hi, D) is None
    why = beam_clearance_exact(env, (0, 1.0, 3.0), (3, 0.0, 10.0), lo - 1e-3, hi, D)
    assert why is not None and "vertex 1" in why


def _closest_pass(p, hit, w) -> float:
    """Distance from point w to the segment p -> hit (shapely: none of synth's geometry)."""
    return LineString([p, hit]).distance(Point(w))


def test_corner_that_turns_away_under_the_piece_end_is_not_headed_towards():
    """From [1, 4] of the step's upper floor, which ends at the corner (4, 2) where the wall
    drops: a robot at x heading towards the corner at theta passes it at (4 - x) sin theta,
    closer than it stood and than D once x nears 4. No interval to the right wall is safe at
    D (all of its rays head that way); before the fix [1e-6, 0.708] was returned, and a
    robot 0.1 from the corner passed it at 0.002. Towards the ceiling the interval starts at
    pi / 2, and every sampled robot passes the corner no closer than min(D, where it stood).
    """
    D = 0.3
    env = STEP.with_clearance(D)
    corner = np.array([4.0, 2.0])
    assert safe_intervals(env, (0, 1.0, 4.0), (3, 0.0, 10.0)) == ()
    assert safe_intervals(STEP, (0, 1.0, 4.0), (3, 0.0, 10.0))      # without D: one
    # The beam test and the exact certificate refuse a leaning beam, and say why.
    assert not beam_is_safe(env, (0, 1.0, 4.0), (3, 0.0, 10.0), 0.2, 0.3)[0]
    why = beam_clearance_exact(env, (0, 1.0, 4.0), (3, 0.0, 10.0), 0.2, 0.3, D)
    assert why is not None and "vertex 1" in why and "end of the start piece" in why
    p = np.array([3.9, 2.0])                                         # such a robot, by shapely
    hit, e = _first_hit(STEP, p, np.array([math.cos(0.02), math.sin(0.02)]))
    assert e == 3 and _closest_pass(p, hit, corner) < 0.01
    (lo, hi), = safe_intervals(env, (0, 1.0, 4.0), (4, 0.0, 10.0))
    assert lo == pytest.approx(math.pi / 2, abs=2e-6) and lo >= math.pi / 2
    assert beam_clearance_exact(env, (0, 1.0, 4.0), (4, 0.0, 10.0), lo, hi, D) is None
    for x in np.linspace(1.0, 4.0, 13):
        p = np.array([x, 2.0])
        for th in np.linspace(lo, hi, 7):
            hit, e = _first_hit(STEP, p, np.array([math.cos(th), math.sin(th)]))
            assert e == 4
            assert _closest_pass(p, hit, corner) >= min(D, 4.0 - x) - 1e-9


def test_convex_corner_under_the_piece_end_is_not_headed_towards_past_its_wall():
    """The kite's floor [5, 10] ends where its wall rises at 56 degrees (a convex corner).
    Beams to the top that lean towards the corner (lo < pi / 2, as without a clearance)
    skim that wall: a robot 0.1 from the corner at the old lo passes the corner at 0.08 and
    runs within D of the wall for a while (shapely). At a clearance the interval starts at
    pi / 2; from [5, 9], which ends 1 before the corner, beams lean towards it and pass it
    by D (test 2's "beyond")."""
    env = Environment([[0, 0], [10, 0], [14, 6], [0, 10]], name="kite")
    D, top = 0.2, (2, 0.0, float(env.edge_length[2]))
    (lo0, _), = safe_intervals(env, (0, 5.0, 10.0), top)
    assert lo0 < math.pi / 2 - 0.5
    wall = LineString([env.edge_start[1], env.edge_end[1]])
    p = np.array([9.9, 0.0])
    hit, e = _first_hit(env, p, np.array([math.cos(lo0 + 0.01), math.sin(lo0 + 0.01)]))
    path = LineString([p, hit])
    assert e == 2 and path.distance(Point(10.0, 0.0)) < 0.09
    assert path.intersection(wall.buffer(D)).length > 1.0
    (lo, hi), = safe_intervals(env.with_clearance(D), (0, 5.0, 10.0), top)
    assert lo == pytest.approx(math.pi / 2, abs=2e-6) and lo >= math.pi / 2
    assert beam_clearance_exact(env.with_clearance(D), (0, 5.0, 10.0), top, lo, hi, D) is None
    why = beam_clearance_exact(env.with_clearance(D), (0, 5.0, 10.0), top, 1.3, 1.4, D)
    assert why is not None and "end of the start piece" in why
    (lo9, _), = safe_intervals(env.with_clearance(D), (0, 5.0, 9.0), top)
    assert lo9 < math.pi / 2 - 0.5                      # it leans, and passes the corner by D
    hit, e = _first_hit(env, np.array([9.0, 0.0]), np.array([math.cos(lo9), math.sin(lo9)]))
    assert e == 2 and LineString([[9.0, 0.0], hit]).distance(Point(10.0, 0.0)) >= D - 1e-9


#: A 12 x 10 room whose right wall has a ledge: edge 1 runs up from (10, 0) to the reflex
#: corner (10, 4), edge 2 out to (12, 4); edge 5 is the left wall, from (0, 10) down.
LEDGE = Environment([[0, 0], [10, 0], [10, 4], [12, 4], [12, 10], [0, 10]], name="ledge")


def test_target_corner_a_beam_passes_before_landing_is_held_to_the_clearance():
    """From [2, 4] of the left wall (y 8 to 6) down to the wall under the ledge: the widest
    ray, from (0, 8), lands below the ledge's corner (10, 4) after passing it, at
    10 cos(hi) - 4 sin(hi) from it. So hi <= acos(D / sqrt(116)) - atan(0.4), below the
    landing limit atan(10 / 4.5) (D inside the wall's top), which alone bounded hi before:
    its ray passed the corner at 0.456 < D. The corner at the wall's foot, beyond the
    narrowest ray's landing, binds nothing: lo is the landing limit atan(10 / 5.5)."""
    D = 0.5
    env = LEDGE.with_clearance(D)
    (lo, hi), = safe_intervals(env, (5, 2.0, 4.0), (1, 0.0, 4.0))
    closed = math.acos(D / math.hypot(10, 4)) - math.atan2(4, 10)
    assert hi == pytest.approx(closed, abs=2e-6) and hi <= closed
    assert lo == pytest.approx(math.atan2(10, 5.5), abs=2e-6) and lo >= math.atan2(10, 5.5)
    corner = Point(10.0, 4.0)
    old = math.atan2(10, 4.5)
    hit, e = _first_hit(LEDGE, np.array([0.0, 8.0]), np.array([math.sin(old), -math.cos(old)]))
    assert e == 1 and LineString([[0.0, 8.0], hit]).distance(corner) < D - 0.04
    for y in np.linspace(6.0, 8.0, 9):                       # shapely rays of the interval
        p = np.array([0.0, y])
        for th in np.linspace(lo, hi, 9):
            hit, e = _first_hit(LEDGE, p, np.array([math.sin(th), -math.cos(th)]))
            assert e == 1 and LineString([p, hit]).distance(corner) >= D - 1e-9
    assert brute_clearance(LEDGE, (5,), 2.0, 4.0, (1, 0.0, 4.0), lo, hi, D) <= 1e-9
    assert beam_clearance_exact(env, (5, 2.0, 4.0), (1, 0.0, 4.0), lo, hi, D) is None
    why = beam_clearance_exact(env, (5, 2.0, 4.0), (1, 0.0, 4.0), lo, hi + 2e-3, D)
    assert why is not None and "vertex 2" in why
    assert not beam_is_safe(env, (5, 2.0, 4.0), (1, 0.0, 4.0), lo, hi + 2e-3)[0]


def _off_exclusions_loop(lo, hi, x0, x1, J, tdl, j, excl):
    """Test 3 row by row, corner by corner (the batched version's oracle)."""
    import math

    from synth.clearance import _heading

    lo, hi = lo.copy(), hi.copy()
    for k in range(len(lo)):
        ex = excl[int(j[k])]
        if not len(ex) or lo[k] >= hi[k]:
            continue
        for which in ("r", "l"):
            px = x1[k] if which == "r" else x0[k]
            th = lo[k] if which == "r" else hi[k]
            d = np.array([math.cos(th), math.sin(th)])
            den = d[0] * tdl[k, 1] - d[1] * tdl[k, 0]
            if abs(den) < 1e-300:
                continue
            # Where the ray (px, 0) + s d meets the target's line J + u tdl.
            _s, u = np.linalg.solve(np.column_stack([d, -tdl[k]]), J[k] - np.array([px, 0.0]))
            inside = np.nonzero((ex[:, 0] < u) & (u < ex[:, 1]))[0]
            if not len(inside):
                continue
            u2 = ex[inside[0], 1] if which == "r" else ex[inside[0], 0]
            if not math.isfinite(u2):
                lo[k], hi[k] = math.pi, 0.0
                break
            p = J[k] + tdl[k] * u2
            h = float(_heading(px, p[0], p[1]))
            if which == "r":
                lo[k] = max(lo[k], h)
            else:
                hi[k] = min(hi[k], h if p[1] > 0 else 0.0)
    return lo, hi


def test_batched_landing_exclusions_equal_the_row_loop():
    """Test 3 (corner hits moved off stretches near other edges) in one batch equals the
    row-by-row loop, on random rows with bounded, unbounded and no stretches."""
    from synth.clearance import _off_exclusions

    rng = np.random.default_rng(7)
    n = 4000
    excl = {}
    for e in range(12):
        cuts = np.sort(rng.uniform(-20, 120, 2 * rng.integers(0, 4)))
        iv = cuts.reshape(-1, 2)
        if e % 5 == 0 and len(iv):
            iv[0, 0] = -np.inf          # a collinear neighbour: unbounded stretch
        if e % 7 == 0 and len(iv):
            iv[-1, 1] = np.inf
        excl[e] = iv
    lo = rng.uniform(0.05, 3.0, n)
    hi = lo + rng.uniform(-0.2, 1.0, n)
    x0 = rng.uniform(0, 50, n)
    x1 = x0 + rng.uniform(0, 50, n)
    J = rng.uniform(-50, 150, (n, 2))
    J[:, 1] = np.abs(J[:, 1]) + 1
    a = rng.uniform(0, 2 * np.pi, n)
    tdl = np.stack([np.cos(a), np.sin(a)], 1)
    j = rng.integers(0, 12, n)
    got = _off_exclusions(lo, hi, x0, x1, J, tdl, j, excl)
    want = _off_exclusions_loop(lo, hi, x0, x1, J, tdl, j, excl)
    moved = (want[0] != lo) | (want[1] != hi)
    assert moved.sum() > 200 and (want[0] == np.pi).sum() > 10   # the cases occur
    np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)


def test_whole_segment_start_under_a_clearance_is_the_segment_less_d():
    """With a clearance D a whole-segment start set is the segment less D at both ends, in
    the library as on the command line: every plan found is certified (none comes back as a
    failed certificate, which the graph's arcs, made from D inside, gave before) and starts
    on [D, L - D]."""
    from dataclasses import replace

    from synth.errors import InvalidQueryError
    from synth.model_files import load_environment

    D = 2.0
    G = bounce_graph(replace(load_environment("two_rooms"), clearance=D))
    statuses = set()
    found = 0
    for s in range(0, 27, 2):
        for g in range(0, 27, 3):
            if s == g:
                continue
            p = plan_navigation(G, s, g, objective="widest", max_bounces=4)
            statuses.add(p.status)
            if p.found:
                found += 1
                assert p.certified
                ln = G.nodes[s]["length"]
                assert p.start.interval == pytest.approx((D, ln - D))
    assert found > 10 and statuses <= {"optimal", "infeasible"}
    with pytest.raises(InvalidQueryError, match="not longer than twice the clearance"):
        plan_navigation(bounce_graph(replace(load_environment("square"), clearance=60.0)),
                        0, 2)


def test_strip_filtered_vertex_bounds_equal_the_dense_evaluation():
    """Test 2's vertex bounds with the pairs away from the corner rays dropped first equal
    the dense evaluation over every (row, vertex) pair bit for bit (rows grouped by their
    source edge's frame there, each row on its own here), on random rows whose
    vertices crowd the corner rays' strips (beside, inside, below the source's line, within
    D of a corner, on the target's line beside a corner hit) as well as lie far off."""
    from synth.clearance import _vertex_bounds

    rng = np.random.default_rng(11)
    n, D, tol = 600, 0.3, 1e-9
    frame = rng.integers(0, 25, n)          # rows of one source edge share its frame
    a = rng.uniform(0, 2 * np.pi, 25)[frame]
    t = np.stack([np.cos(a), np.sin(a)], 1)
    nrm = np.stack([-t[:, 1], t[:, 0]], 1)
    o = rng.uniform(-5, 5, (25, 2))[frame]
    x0 = rng.uniform(0, 3, n)
    x1 = x0 + rng.uniform(0.01, 3, n)
    lo0 = rng.uniform(0.02, 3.0, n)
    hi0 = np.minimum(lo0 + rng.uniform(0.01, 1.5, n), np.pi - 0.01)
    J = np.stack([rng.uniform(-20, 20, n), rng.uniform(8, 20, n)], 1)
    b = rng.uniform(-0.3, 0.3, n)
    nj = -np.stack([np.cos(b), np.sin(b)], 1)[:, ::-1] * [1, -1]   # target line, s behind
    # Vertices in one map frame: a row sees them through its own frame (o, t).
    k = 400
    u = rng.uniform(0, 12, k)
    off = rng.uniform(-2 * D, 2 * D, k)
    r0 = rng.integers(0, n, k)
    local = []
    for q in range(k):                      # along one row's right or left corner ray
        ray, px = (lo0[r0[q]], x1[r0[q]]) if q % 2 else (hi0[r0[q]], x0[r0[q]])
        d = np.array([np.cos(ray), np.sin(ray)])
        local.append(np.array([px, 0.0]) + u[q] * d + off[q] * np.array([d[1], -d[0]]))
        if k // 8 <= q < k // 2:            # on the row's target line, beside the ray's hit
            tdl = np.array([nj[r0[q], 1], -nj[r0[q], 0]])
            p0 = np.array([px, 0.0])
            hit = p0 + d * ((J[r0[q]] - p0) @ nj[r0[q]]) / (d @ nj[r0[q]])
            local[-1] = hit + rng.uniform(-2 * D, 2 * D) * tdl
    local = np.array(local)
    local[: k // 8, 1] = rng.uniform(-D, 0, k // 8)                    # just below the line
    local = np.vstack([local, rng.uniform(-30, 30, (200, 2))])        # far off
    verts = np.array([o[r0[q % k]] + L[0] * t[r0[q % k]] + L[1] * nrm[r0[q % k]]
                      for q, L in enumerate(local)])
    mid = rng.uniform(-10, 10, n)           # the target piece's middle on its line
    low_f, high_f = _vertex_bounds(verts, frame, o, t, nrm, x0, x1, J, nj, lo0, hi0, tol, D,
                                   mid)
    low_d, high_d = _vertex_bounds(verts, frame, o, t, nrm, x0, x1, J, nj, lo0, hi0, tol, D,
                                   mid, dense=True)
    assert (low_d > lo0).sum() > 50 and (high_d < hi0).sum() > 50   # the bounds bind
    bind_l, bind_h = low_d > lo0, high_d < hi0
    assert np.array_equal(low_f[bind_l], low_d[bind_l])
    assert np.array_equal(high_f[bind_h], high_d[bind_h])
    # Where no vertex binds, the filtered bound may drop non-binding terms, never exceed.
    assert (np.maximum(lo0, low_f) == np.maximum(lo0, low_d)).all()
    assert (np.minimum(hi0, high_f) == np.minimum(hi0, high_d)).all()


def test_clearance_graph_with_the_strip_filter_equals_the_dense_one(monkeypatch, load_model):
    import synth.clearance
    from synth.graph import _bounce_graph

    for name, D in (("office", 0.05), ("two_rooms", 2.0)):
        env = load_model(name).with_clearance(D)
        got, want = {}, {}
        _bounce_graph(env, timings=None, workers=1, sweep=True, arrays_out=got)
        monkeypatch.setattr(synth.clearance, "_DENSE_VERTEX_BOUNDS", True)
        _bounce_graph(env, timings=None, workers=1, sweep=True, arrays_out=want)
        monkeypatch.setattr(synth.clearance, "_DENSE_VERTEX_BOUNDS", False)
        assert len(want["ci"]) > 50
        for key in want:
            assert np.array_equal(got[key], want[key]), (name, key)


def _missed_headings(env0, frac: float):
    """Narrow intervals [θ, θ + 0.004] (θ every 0.01 rad) that the beam test passes from a
    segment less D at both ends (where the graph's arcs leave from) to another segment, and
    that no interval of :func:`safe_intervals` holds: (count passed, list of the missed)."""
    from synth.environment import Piece
    from synth.transition import beam_is_safe

    part = bounce_graph(env0).graph["partition"]
    env = env0.with_clearance(frac * env0.scale)
    D = env.clearance
    th = np.arange(0.01, np.pi - 0.01, 0.01)
    w, k = 0.004, len(th)
    passed, missed = 0, []
    for i in range(part.n_segments):
        p = part.piece(i)
        if p.hi - p.lo <= 2 * D:
            continue
        src = Piece(np.full(k, p.edge), np.full(k, p.lo + D), np.full(k, p.hi - D))
        for j in range(part.n_segments):
            t = part.piece(j)
            if t.edge == p.edge:
                continue
            ok = beam_is_safe(env, src, Piece(np.full(k, t.edge), np.full(k, t.lo),
                                              np.full(k, t.hi)), th, th + w)
            if not ok.any():
                continue
            ivs = safe_intervals(env, Piece(p.edge, p.lo + D, p.hi - D), t)
            for a in th[ok].tolist():
                passed += 1
                if not any(lo <= a + 1e-4 and a + w - 1e-4 <= hi for lo, hi in ivs):
                    missed.append((i, j, a))
    return passed, missed


@pytest.mark.parametrize("name", ["two_rooms", "comb", "simple_bit", "two_holes"])
@pytest.mark.parametrize("frac", [0.0005, 0.01, 0.03])
def test_safe_intervals_hold_every_heading_the_beam_test_passes(load_model, name, frac):
    """At a clearance the interval search misses no heading the beam test accepts (brute
    force over headings, every segment pair). Three bugs made it miss some: a vertex
    exactly D from the source's end (the corner every first and last segment of an edge
    starts D from) allowed no heading at all; test 3 took each corner hit at its mirror
    image on the target's line; and it held the hits to D from the source's own edge,
    which the beam test skips. Before the fixes two_rooms missed 829 of 3,133 headings at
    0.2 %, and office 14,557 of 28,618 at 0.3 %."""
    passed, missed = _missed_headings(load_model(name), frac)
    assert passed > 500
    assert missed == []


@pytest.mark.slow
def test_safe_intervals_hold_every_heading_the_beam_test_passes_on_the_office(load_model):
    passed, missed = _missed_headings(load_model("office"), 0.003)
    assert passed > 20000
    assert missed == []
