"""Navigation queries (issue 4): the paper's numbers, brute-force optimality, simulation.

Known answers come from the paper (§7.1.2) and from the reference implementation's measured
output (``../shared/reference/bounce_viz/paper_two_rooms_example.json``, quoted below as
numbers). synth rounds every interval inward by ``Tolerances.rounding`` = 1e-6 rad, so the paper's
4-decimal figures are compared with an absolute tolerance of 1e-4.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from synth.certify import certify_plan, simulate_plan
from synth.errors import InvalidQueryError
from synth.graph import INTERVALS, safe_graph
from synth.model_files import model_names
from synth.navigate import OBJECTIVES, arc_table, plan_navigation
from synth.safety import safe_intervals
from synth.sets import BoundarySet
from synth.tolerance import MIN_INCIDENCE, Tolerances

ROUNDING = Tolerances().rounding  # the inward rounding of every stored interval

PAPER_TOL = 1e-4
LEFT_ROOM = (0, 1, 2, 19, 20, 21, 22, 23, 24, 25, 26)
CORRIDOR = (3, 4, 17, 18)
RIGHT_ROOM = tuple(range(5, 17))
# The walls of the rooms as original edges of two_rooms (edge -> its segments of P').
LEFT_WALLS = (0, 1, 8, 9, 10)
RIGHT_WALLS = (4, 5, 6)


@pytest.fixture(scope="module")
def G2(graphs):
    return graphs("two_rooms")


def _ivs(plan):
    return [tuple(iv) for iv in plan.intervals]


# --------------------------------------------------------------------------- brute force
def _walks(G, first, last, direct, k, min_width=0.0, min_incidence=MIN_INCIDENCE):
    """Every walk S -> ... -> G of 1..k stages with one interval alternative per stage.

    ``first[j]`` / ``last[i]`` / ``direct`` are the interval lists of the first stage into
    segment j, of the last stage out of segment i and of a one-stage plan. Middle stages use
    the graph's arcs directly (nx API, nothing shared with the planner). Every interval is
    cut to [min_incidence, pi - min_incidence] (the planners' default grazing margin) and
    dropped when that leaves nothing. Yields (segments, intervals).
    """
    S = safe_graph(G)

    def cut(ivs):
        for a, b in ivs:
            a, b = max(a, min_incidence), min(b, math.pi - min_incidence)
            if b - a >= min_width and (b > a or min_incidence <= 0):
                yield (a, b)

    for iv in cut(direct):
        yield ("S", "G"), (iv,)

    def dfs(node, segs, ivs):
        if len(ivs) + 1 <= k:
            for iv in cut(last.get(node, ())):
                yield (*segs, "G"), (*ivs, iv)
        if len(ivs) + 2 <= k:
            for nxt in S.successors(node):
                for iv in cut(S[node][nxt][INTERVALS]):
                    yield from dfs(nxt, (*segs, nxt), (*ivs, iv))

    for j, ivs in first.items():
        for iv in cut(ivs):
            yield from dfs(j, ("S", j), (iv,))


def _whole_segment_sets(G, s, g):
    first = {j: list(G[s][j][INTERVALS]) for j in G.successors(s)}
    last = {i: list(G[i][g][INTERVALS]) for i in G.predecessors(g)}
    direct = list(G[s][g][INTERVALS]) if G.has_edge(s, g) else []
    return first, last, direct


def _brute_optima(walks):
    """Optimum value of every objective over an iterable of walks (None when no walk)."""
    best = {"fewest": None, "widest": None, "total-width": None, "constant": None}
    fewest_key = None
    for _, ivs in walks:
        w = [b - a for a, b in ivs]
        key = (len(ivs), -min(w))
        if fewest_key is None or key < fewest_key:
            fewest_key = key
        best["widest"] = max(best["widest"] or -1.0, min(w))
        best["total-width"] = max(best["total-width"] or -1.0, sum(w))
        lo, hi = max(a for a, _ in ivs), min(b for _, b in ivs)
        if hi > lo:
            best["constant"] = max(best["constant"] or -1.0, hi - lo)
    if fewest_key is not None:
        best["fewest"] = fewest_key
    return best


def _check_against_brute(plan, objective, brute):
    if brute is None:
        assert plan.status == "infeasible", (objective, plan.path, plan.intervals)
        return
    assert plan.status == "optimal" and plan.certified, (objective, plan.reason)
    w = [b - a for a, b in plan.intervals]
    if objective == "fewest":
        L, neg_bottleneck = brute
        assert plan.bounces == L
        assert min(w) == pytest.approx(-neg_bottleneck, abs=1e-12)
    elif objective == "constant":
        assert len(set(plan.intervals)) == 1
        assert plan.value == pytest.approx(brute, abs=1e-12)
    elif objective == "widest":
        assert plan.value == pytest.approx(brute, abs=1e-12) == min(w)
    else:
        assert plan.value == pytest.approx(brute, abs=1e-12)
        assert sum(w) == pytest.approx(brute, abs=1e-12)


# --------------------------------------------------------------------------- the paper
def test_paper_fewest_bounce_plan_two_rooms(G2):
    """Paper §7.1.2: fewest-bounce plan e0 -> e16 is 0 -> 17 -> 6 -> 16 with intervals
    (0.3217, 0.3419), (2.4668, 2.6949), (1.0382, 1.3940).

    Difference, explained: there are four 3-bounce plans (the reference lists the same four);
    the paper's breadth-first search returns the first it meets, synth breaks the tie by the
    wider narrowest interval, as the issue asks, and returns 0 -> 18 -> 9 -> 16 (narrowest
    0.1343 rad instead of 0.0202). The paper's plan is one of the four, with its numbers.
    The paper has no grazing margin: these are asked with ``min_incidence=0``.
    """
    walks = list(_walks(G2, *_whole_segment_sets(G2, 0, 16), k=3, min_incidence=0.0))
    paths = {tuple(int(x) for x in p[1:-1]): ivs for p, ivs in walks}
    assert min(len(ivs) for ivs in paths.values()) == 3
    assert set(paths) == {(17, 6), (17, 8), (17, 9), (18, 9)}   # the reference's four
    paper = [(0.3217, 0.3419), (2.4668, 2.6949), (1.0382, 1.3940)]
    for got, want in zip(paths[(17, 6)], paper, strict=True):
        assert got == pytest.approx(want, abs=PAPER_TOL)
    plan = plan_navigation(G2, 0, 16, objective="fewest", min_incidence=0.0)
    assert plan.status == "optimal" and plan.certified and plan.bounces == 3
    assert plan.path == (0, 18, 9, 16)
    widths = {k: min(b - a for a, b in v) for k, v in paths.items()}
    assert plan.narrowest_width == pytest.approx(max(widths.values()), abs=1e-12)
    assert plan.narrowest_width > 6 * widths[(17, 6)]
    # Reference (strategies branch) endpoints of 0 -> 18 -> 9 -> 16, rounded inward by 1e-6.
    ref = [(0.39060704369768695, 0.6435011087932844), (3.007271211636824, 3.141592653589793),
           (1.549371034346361, 1.9696380572525098)]
    for got, (a, b) in zip(plan.intervals, ref, strict=True):
        assert got[0] == pytest.approx(a + ROUNDING, abs=1e-8)
        assert got[1] == pytest.approx(b - ROUNDING, abs=1e-8)


def test_paper_constant_strategy_5_to_4(G2):
    """Paper: constant strategy e5 -> e4 with θ ∈ (0.0363, 0.1767), found along 5,6,12,16,4.

    synth returns the widest constant strategy: the same one. The reference's exhaustive
    search also finds (1.5e-8, 0.0214) along 5,6,11,16,4, narrower; brute force here sees
    both.
    The paper has no grazing margin: these are asked with ``min_incidence=0``.
    """
    plan = plan_navigation(G2, 5, 4, objective="constant", min_incidence=0.0)
    assert plan.status == "optimal" and plan.certified and plan.constant
    assert plan.path == (5, 6, 12, 16, 4)
    assert len(set(plan.intervals)) == 1
    assert plan.intervals[0] == pytest.approx((0.0363, 0.1767), abs=PAPER_TOL)
    consts = {}
    for segs, ivs in _walks(G2, *_whole_segment_sets(G2, 5, 4), k=4, min_incidence=0.0):
        lo, hi = max(a for a, _ in ivs), min(b for _, b in ivs)
        if hi > lo:
            consts[tuple(segs[1:-1])] = (lo, hi)
    assert consts[(6, 11, 16)] == pytest.approx((1.5e-8, 0.0214), abs=PAPER_TOL)
    assert max(b - a for a, b in consts.values()) == pytest.approx(plan.value, abs=1e-12)


def test_paper_no_constant_strategy_between_rooms(G2):
    """Paper: "you cannot reach either room from the other under a constant strategy".

    What synth finds, and how it reads the claim:

    - Segment to segment, the claim is false as stated. One-stage plans cross the corridor
      (23 -> 9 and 25 -> 12, the reference's exhaustive search finds exactly these, with
      these intervals); a one-stage plan is trivially constant. synth's graph has six safe
      arcs more than the reference (pairs visible but not entirely visible, confirmed by
      ray sampling and here by simulation), and with them there are also one-stage
      crossings 23 -> 8, 25 -> 13, 10 -> 24, 11 -> 24 and two-stage constant crossings
      23 -> 8 -> 16 and 25 -> 13 -> 5. So "multi-stage only" does not rescue the claim
      either on synth's (larger, still certified) graph.
    - Room to room with whole walls (original edges as start and goal sets, which is what a
      robot placed anywhere in a room faces), the claim holds: no constant strategy crosses
      between the rooms in either direction within 10 bounces, although non-constant plans
      do (checked below for every pair of walls).
    """
    crossing = {}
    for a, b in [(LEFT_ROOM, RIGHT_ROOM), (RIGHT_ROOM, LEFT_ROOM)]:
        for s in a:
            for g in b:
                p = plan_navigation(G2, s, g, objective="constant", max_bounces=10)
                if p.found:
                    crossing[(s, g)] = p
    one_stage = {k: p.intervals[0] for k, p in crossing.items() if p.bounces == 1}
    multi = {k: p.path for k, p in crossing.items() if p.bounces > 1}
    assert one_stage[(23, 9)] == pytest.approx((1.3767, 1.4601), abs=PAPER_TOL)
    assert one_stage[(25, 12)] == pytest.approx((1.6815, 1.7649), abs=PAPER_TOL)
    assert set(one_stage) == {(23, 9), (25, 12), (23, 8), (25, 13), (10, 24), (11, 24)}
    assert multi == {(23, 16): (23, 8, 16), (25, 5): (25, 13, 5)}
    for p in crossing.values():  # every crossing is real: the simulator agrees
        assert simulate_plan(p, robots=2000, seed=3).failures == 0
    for a, b in [(LEFT_WALLS, RIGHT_WALLS), (RIGHT_WALLS, LEFT_WALLS)]:
        for s in a:
            for g in b:
                const = plan_navigation(G2, ("edge", s), ("edge", g), objective="constant")
                assert const.status == "infeasible", (s, g, const.path)
                assert "constant" in const.reason
                assert plan_navigation(G2, ("edge", s), ("edge", g)).found


def test_widest_strictly_wider_than_fewest(G2):
    """Issue: widest beats the fewest-bounce plan's 0.02 rad (accuracy 0.01 rad).

    On 0 -> 16 the widest plan of any length <= 10 has narrowest width 0.1343 rad
    (accuracy 0.0672 rad), strictly wider than the paper's fewest-bounce plan (0.0202 rad).
    synth's own fewest plan already breaks ties by width and happens to be that widest plan
    (so the two are equal there); on 13 -> 6 the widest plan is strictly wider than synth's
    fewest plan too: the direct arc is 0.092 rad wide, the 2-stage detour 0.4636 rad.
    The paper has no grazing margin: these are asked with ``min_incidence=0``.
    """
    widest = plan_navigation(G2, 0, 16, objective="widest", min_incidence=0.0)
    paper_fewest_width = 0.3419 - 0.3217
    assert widest.narrowest_width > paper_fewest_width + 0.1
    assert widest.required_accuracy == pytest.approx(widest.narrowest_width / 2)
    assert widest.required_accuracy == pytest.approx(0.0672, abs=PAPER_TOL)
    print(f"0 -> 16: widest narrowest {widest.narrowest_width:.4f} rad, "
          f"accuracy {widest.required_accuracy:.4f} rad; paper fewest {paper_fewest_width:.4f}")
    f = plan_navigation(G2, 13, 6, objective="fewest", min_incidence=0.0)
    w = plan_navigation(G2, 13, 6, objective="widest", min_incidence=0.0)
    assert f.path == (13, 6) and w.path == (13, 5, 6)
    assert w.narrowest_width > f.narrowest_width + 0.3
    assert w.narrowest_width == pytest.approx(math.atan(0.5), abs=2 * ROUNDING + 1e-12)


# --------------------------------------------------------------------------- brute force
@pytest.mark.parametrize("name,k,stride", [("square", 6, 1), ("l_shape", 5, 1),
                                           ("two_rooms", 3, 2), ("two_rooms", 4, 5)])
def test_every_objective_matches_brute_force(graphs, name, k, stride):
    """On small models, enumerating every safe walk of <= k stages gives each optimum."""
    G = graphs(name)
    m = G.number_of_nodes()
    for s in range(0, m, stride):
        for g in range(m):
            walks = list(_walks(G, *_whole_segment_sets(G, s, g), k=k))
            brute = _brute_optima(walks)
            for obj in OBJECTIVES:
                # total-width over all walks here; simple walks (the default) are
                # checked by test_total_width_plans_visit_no_segment_twice.
                plan = plan_navigation(G, s, g, objective=obj, max_bounces=k, revisits=True)
                _check_against_brute(plan, obj, brute[obj])


@pytest.mark.parametrize("min_width", [0.05, 0.2])
def test_min_width_matches_brute_force(graphs, min_width):
    G = graphs("two_rooms")
    k = 3
    for s in range(0, 27, 3):
        for g in range(27):
            sets = _whole_segment_sets(G, s, g)
            brute = _brute_optima(_walks(G, *sets, k=k, min_width=min_width))
            # constant: the common interval itself must be at least W wide
            const = [iv for _, iv in _walks(G, *sets, k=k)]
            cw = [min(b for _, b in ivs) - max(a for a, _ in ivs) for ivs in const]
            cw = [w for w in cw if w >= min_width]
            brute["constant"] = max(cw) if cw else None
            for obj in OBJECTIVES:
                plan = plan_navigation(G, s, g, objective=obj, max_bounces=k,
                                       min_width=min_width, revisits=True)
                _check_against_brute(plan, obj, brute[obj])
                assert all(b - a >= min_width for a, b in plan.intervals)


def _set_rows(G, S, T):
    """First / last / direct intervals of edge or piece sets, straight from safe_intervals."""
    part = G.graph["partition"]
    env = part.env

    def piece(x):
        if x[0] == "edge":
            e = x[1]
            return (e, 0.0, float(env.edge_length[e])), tuple(part.segments_of_edge(e))
        s, lo, hi = x
        off = float(part.seg_offset[s])
        return (int(part.seg_edge[s]), off + lo, off + hi), (s,)

    def seg(j):
        return (int(part.seg_edge[j]), float(part.seg_offset[j]),
                float(part.seg_offset[j] + part.seg_length[j]))

    ps, segs_s = piece(S)
    pt, segs_t = piece(T)
    first = {j: list(safe_intervals(env, ps, seg(j))) for j in range(G.number_of_nodes())}
    last = {i: list(safe_intervals(env, seg(i), pt)) for i in range(G.number_of_nodes())}
    return first, last, list(safe_intervals(env, ps, pt))


@pytest.mark.parametrize("S,T", [(("edge", 0), ("edge", 4)), (("edge", 10), ("edge", 6)),
                                 ((0, 0.0, 100.0), ("edge", 2)), ((4, 0.0, 56.0), (14, 5, 9)),
                                 (("edge", 4), (16, 10.0, 200.0))])
def test_edge_and_piece_sets_match_brute_force(graphs, S, T):
    G = graphs("two_rooms")
    k = 4
    brute = _brute_optima(_walks(G, *_set_rows(G, S, T), k=k))
    for obj in OBJECTIVES:
        _check_against_brute(plan_navigation(G, S, T, objective=obj, max_bounces=k,
                                             revisits=True), obj,
                             brute[obj])


# --------------------------------------------------------------------------- simulation
def _fixed_pairs(G, n_pairs=2):
    """Deterministic start/goal pairs with some plan within 6 bounces, plus edge 0 -> last."""
    m = G.number_of_nodes()
    rng = np.random.default_rng(4)
    pairs = []
    for s, g in rng.permutation([(s, g) for s in range(m) for g in range(m)]):
        if len(pairs) == n_pairs:
            break
        if plan_navigation(G, int(s), int(g), max_bounces=6).found:
            pairs.append((int(s), int(g)))
    env = G.graph["environment"]
    pairs.append((("edge", 0), ("edge", env.n_edges - 1)))
    return pairs


@pytest.mark.parametrize("name", model_names())
def test_every_plan_succeeds_in_simulation(graphs, name):
    """Every plan of every objective, 10,000 seeded robots each, zero failures.

    The simulator (synth.simulate) shoots rays with exact decisions (RAY_TOL = 0), so a robot
    passing a vertex at any clearance is followed as the geometry says.
    """
    G = graphs(name)
    n_sim = 0
    for s, g in _fixed_pairs(G):
        for obj in OBJECTIVES:
            plan = plan_navigation(G, s, g, objective=obj, max_bounces=6)
            if not plan.found:
                assert plan.status == "infeasible" and plan.reason.startswith("no strategy")
                continue
            assert plan.certified and certify_plan(plan.to_dict()) == []
            sim = simulate_plan(plan, robots=10_000, seed=11)
            assert sim.failures == 0, (name, s, g, obj, plan.path)
            assert sim.on_plan.all()
            n_sim += 1
    assert n_sim >= 1


def test_sub_interval_start_wider_and_only_way(G2):
    """A start set smaller than a segment: its first-stage interval is the exact safe set.

    From the first 100 units of segment 0 the robot reaches segment 17 with (0.3029, 0.3419),
    wider than the whole-segment (0.3217, 0.3419); a robot
    reaches segment 14 from the first quarter of segment 4, which no whole-segment plan
    reaches at all. Both are confirmed by
    10,000 simulated robots, and the wider interval does fail from the whole segment.
    """
    whole = plan_navigation(G2, 0, 17, objective="widest", max_bounces=1)
    piece = plan_navigation(G2, (0, 0.0, 100.0), 17, objective="widest", max_bounces=1)
    assert piece.path == whole.path == (0, 17)
    assert piece.intervals[0][1] == pytest.approx(whole.intervals[0][1], abs=1e-12)
    assert piece.intervals[0][0] < whole.intervals[0][0] - 0.018
    assert simulate_plan(piece, robots=10_000, seed=5).failures == 0
    d = piece.to_dict()
    d["start"]["interval"] = [0.0, float(G2.nodes[0]["length"])]   # same actions, whole seg
    assert simulate_plan(d, robots=10_000, seed=5).failures > 0
    assert certify_plan(d)

    quarter = float(G2.nodes[4]["length"]) / 4
    assert plan_navigation(G2, 4, 14).reason == ("no strategy: no safe stage from a whole "
                                                 "segment lands inside G")
    p = plan_navigation(G2, (4, 0.0, quarter), 14)
    assert p.found and p.certified and p.path == (4, 14)
    sim = simulate_plan(p, robots=10_000, seed=6)
    assert sim.failures == 0 and sim.on_plan.all()


def _pillared_corridor():
    from synth import environment_from_dict

    def pillar(cx):
        return [[cx - 0.1, 0.4], [cx - 0.1, 0.6], [cx + 0.1, 0.6], [cx + 0.1, 0.4]]
    return environment_from_dict({"name": "corridor", "outer": [[0, 0], [10, 0], [10, 1],
                                                                [0, 1]],
                                  "holes": [pillar(2.5), pillar(5.0), pillar(7.5)]})


def test_infeasible_reasons_say_which_end_fails():
    """A whole long wall as S: with actions kept near the normal, every beam from all of it
    meets a pillar, so no first stage exists (checked against safe_intervals from the whole
    wall to every segment), while a short part of it has plans. A goal no longer than twice
    the clearance: no beam lands that far inside it."""
    from synth.environment import Piece
    from synth.graph import bounce_graph
    env = _pillared_corridor()
    G = bounce_graph(env)
    part = G.graph["partition"]
    A = 1.4
    r = plan_navigation(G, "e0", "e2", min_incidence=A).reason
    n0 = int((part.seg_edge == 0).sum())
    assert n0 > 5
    assert r.startswith(f"no strategy: no action is safe from all of S ({n0} segments of P'; "
                        "a part of it may have one)")
    whole = Piece(0, 0.0, 10.0)
    assert all(_cut_empty(safe_intervals(env, whole, part.piece(j)), A)
               for j in range(part.n_segments))
    assert plan_navigation(G, "e0:0.5:0.6", "e2", min_incidence=A).found
    # The goal: the shortest segment, 0.0196 long, under a clearance of 0.06.
    GE = bounce_graph(env.with_clearance(0.06))
    j = int(np.argmin(part.seg_length))
    assert part.seg_length[j] < 0.12
    r = plan_navigation(GE, "e0:0.5:0.6", j).reason
    assert r == (f"no strategy: G is {part.seg_length[j]:g} long, not longer than twice the "
                 "clearance 0.06: no beam lands that far inside it")
    assert plan_navigation(GE, "e0:0.5:0.6", "e2").found


# --------------------------------------------------------------------------- records, errors
def _cut_empty(intervals, A: float = MIN_INCIDENCE) -> bool:
    return all(min(hi, math.pi - A) <= max(lo, A) for lo, hi in intervals)


def test_infeasible_reasons(G2):
    assert plan_navigation(G2, 0, 7).reason == (
        "no strategy: no safe stage from a whole segment lands inside G")
    # and so it is: no arc into segment 7 keeps a safe interval inside [A, pi - A]
    assert G2.in_degree(7) > 0
    assert all(_cut_empty(d[INTERVALS]) for _, _, d in G2.in_edges(7, data=True))
    r = plan_navigation(G2, 0, 16, max_bounces=2)
    assert r.status == "infeasible" and r.stages == () and r.value is None
    assert r.reason == "no strategy: goal not within 2 bounces (the fewest needs 3)"
    r = plan_navigation(G2, 0, 16, objective="widest", min_width=0.5)
    assert r.reason == "no strategy: no stage at least 0.5 rad wide"
    r = plan_navigation(G2, 0, 16, objective="constant")
    assert r.reason == "no strategy: no constant interval reaches the goal within 10 bounces"
    assert r.narrowest_width is None and r.required_accuracy is None
    assert certify_plan(r) == []


def test_total_width_plans_visit_no_segment_twice(G2):
    """total-width: by default the best *simple* walk (brute force over every walk of at most
    4 stages, keeping those whose intermediate segments are distinct and off the start and
    goal segments); ``revisits=True`` is the best walk of all, which ping-pongs."""
    k = 4
    for s in range(0, 27, 4):
        for g in range(0, 27, 3):
            best_simple, best_any = None, None
            for segs, ivs in _walks(G2, *_whole_segment_sets(G2, s, g), k=k):
                total = sum(b - a for a, b in ivs)
                best_any = total if best_any is None else max(best_any, total)
                mid = [x for x in segs[1:-1]]
                if len(set(mid)) == len(mid) and not {s, g} & set(mid):
                    best_simple = total if best_simple is None else max(best_simple, total)
            p = plan_navigation(G2, s, g, objective="total-width", max_bounces=k)
            r = plan_navigation(G2, s, g, objective="total-width", max_bounces=k,
                                revisits=True)
            if best_simple is None:
                assert not p.found, (s, g)
            else:
                assert p.status == "optimal" and p.certified, (s, g)
                assert p.value == pytest.approx(best_simple, abs=1e-9), (s, g)
                mid = p.path[1:-1]
                assert len(set(mid)) == len(mid) and not {s, g} & set(mid), (s, g, p.path)
            if best_any is not None:
                assert r.value == pytest.approx(best_any, abs=1e-9), (s, g)
    walk = plan_navigation(G2, 0, 16, objective="total-width", max_bounces=10, revisits=True)
    assert len(set(walk.path)) < len(walk.path)  # the unrestricted optimum revisits
    simple = plan_navigation(G2, 0, 16, objective="total-width", max_bounces=10)
    assert len(set(simple.path)) == len(simple.path) and simple.value < walk.value


def test_boundary_set_parsing():
    assert BoundarySet.parse("12") == BoundarySet("segment", 12)
    assert BoundarySet.parse(" e3 ") == BoundarySet("edge", 3)
    assert BoundarySet.parse("12:100:120") == BoundarySet("piece", 12, 100.0, 120.0)
    assert BoundarySet.of(5) == BoundarySet("segment", 5)
    assert BoundarySet.of((5, 1, 2)) == BoundarySet("piece", 5, 1.0, 2.0)
    assert str(BoundarySet.parse("12:100:120")) == "12:100:120"
    for bad in ["", "x", "1:2", "e", "1:a:3", "e1.5"]:
        with pytest.raises(InvalidQueryError, match="boundary set"):
            BoundarySet.parse(bad)
    with pytest.raises(InvalidQueryError):
        BoundarySet.of([1, 2])


def test_bad_queries(G2):
    with pytest.raises(InvalidQueryError, match="objective 'best'"):
        plan_navigation(G2, 0, 16, objective="best")
    with pytest.raises(InvalidQueryError, match="max_bounces"):
        plan_navigation(G2, 0, 16, max_bounces=0)
    with pytest.raises(InvalidQueryError, match="min_width"):
        plan_navigation(G2, 0, 16, min_width=-1.0)
    with pytest.raises(InvalidQueryError, match="start 99: segment 99 does not exist"):
        plan_navigation(G2, 99, 16)
    with pytest.raises(InvalidQueryError, match="goal e40: edge e40 does not exist"):
        plan_navigation(G2, 0, "e40")
    with pytest.raises(InvalidQueryError, match=r"goal 16:5:5: \[5, 5\] is not an interval"):
        plan_navigation(G2, 0, (16, 5.0, 5.0))
    with pytest.raises(InvalidQueryError, match="not an interval inside segment 0"):
        plan_navigation(G2, (0, 0.0, 1e6), 16)


def test_graph_is_read_not_copied(G2):
    """The planner caches one array table per graph and never changes the graph."""
    before = (G2.number_of_nodes(), G2.number_of_edges(), dict(G2.graph))
    t1 = arc_table(G2)
    plan_navigation(G2, "e0", "e4", objective="widest")
    assert arc_table(G2) is t1
    assert (G2.number_of_nodes(), G2.number_of_edges(), dict(G2.graph)) == before
    assert len(t1.u) == sum(len(d[INTERVALS]) for *_, d in G2.edges(data=True))


def test_min_incidence_keeps_every_stage_off_its_wall(G2):
    # The widest 0 -> 16 plan's stage 2 reaches heading pi (it grazes its wall); with a
    # minimum incidence A every interval lies in [A, pi - A], the plan is certified and
    # no wider plan of at most 4 bounces exists under it (brute force over clipped walks).
    free = plan_navigation(G2, 0, 16, objective="widest", min_incidence=0.0)
    assert free.warnings and free.min_incidence == 0.0
    assert max(hi for _, hi in free.intervals) > math.pi - 1e-5
    # The default is the planners' one grazing margin: the same query no longer grazes.
    default = plan_navigation(G2, 0, 16, objective="widest")
    assert default.min_incidence == MIN_INCIDENCE and default.warnings == ()
    assert all(MIN_INCIDENCE <= lo < hi <= math.pi - MIN_INCIDENCE
               for lo, hi in default.intervals)
    assert default.narrowest_width < free.narrowest_width
    assert certify_plan(default) == []
    A = 0.05
    cut = plan_navigation(G2, 0, 16, objective="widest", min_incidence=A, max_bounces=4)
    assert cut.found and cut.certified and cut.warnings == ()
    assert all(A <= lo < hi <= math.pi - A for lo, hi in cut.intervals)
    assert cut.narrowest_width <= free.narrowest_width
    best = 0.0
    for _segs, ivs in _walks(G2, *_whole_segment_sets(G2, 0, 16), k=4, min_incidence=0.0):
        clipped = [(max(a, A), min(b, math.pi - A)) for a, b in ivs]
        if all(b > a for a, b in clipped):
            best = max(best, min(b - a for a, b in clipped))
    assert cut.narrowest_width == pytest.approx(best, abs=1e-12)
    none = plan_navigation(G2, 0, 16, objective="widest", min_incidence=1.5)
    assert not none.found and "cut to [1.5" in none.reason
    with pytest.raises(InvalidQueryError, match="min_incidence"):
        plan_navigation(G2, 0, 16, min_incidence=2.0)


# --------------------------------------------------------------------------- set stages
def _query_sets(part, rng, n, points: bool):
    """Start and goal sets of every kind: whole edges, parts of edges across several
    segments (some from a segment's end), pieces of one segment, and (for starts) points,
    some on the vertex between two segments."""
    env = part.env
    out = []
    for _ in range(n):
        k = int(rng.integers(env.n_edges))
        L = float(env.edge_length[k])
        # the ends of edge k's segments, measured either way (the user's edge may run
        # against synth's)
        ends = part.seg_offset[part.seg_edge == env.edge_of_user(k)].tolist()[1:] or [0.0]
        end = float(rng.choice(ends))
        end = end if rng.random() < 0.5 else L - end
        kind = rng.integers(6 if points else 4)
        if kind == 0:
            out.append(f"e{k}")
        elif kind == 1:
            a, b = np.sort(rng.uniform(0, L, 2)).tolist()
            out.append(f"e{k}:{a!r}:{b!r}")
        elif kind == 2:
            a, b = sorted([end, float(rng.uniform(0, L))])
            out.append(f"e{k}:{a!r}:{b!r}")
        elif kind == 3:
            s = int(rng.integers(part.n_segments))
            ln = float(part.seg_length[s])
            a, b = np.sort(rng.uniform(0, ln, 2)).tolist()
            out.append(f"{s}:{a!r}:{b!r}")
        elif kind == 4:
            out.append(f"e{k}:{end!r}:{end!r}")
        else:
            s = int(rng.integers(part.n_segments))
            x = float(part.seg_length[s]) * float(rng.integers(2) if rng.random() < 0.5
                                                   else rng.random())
            out.append(f"{s}:{x!r}:{x!r}")
    return out


@pytest.mark.parametrize("name,D", [("two_rooms", 0.0), ("office", 0.0), ("two_holes", 0.0),
                                    ("comb", 0.0), ("two_rooms", 3.0), ("office", 0.5)])
def test_set_stages_from_the_graph_equal_those_from_every_segment(name, D):
    """The first and last stages of sets that are not whole segments (navigate.query_rows:
    candidates narrowed by the graph, visibility taken from it) equal the safe intervals
    computed from the set to every segment of P' and from every segment to the set, row for
    row and bit for bit; with a clearance D, the last stage from D inside every segment longer
    than 2 D (no stage lands in a shorter one, nor nearer than D to its ends)."""
    from dataclasses import replace

    from synth.clearance import inset
    from synth.graph import bounce_graph
    from synth.model_files import load_environment
    from synth.navigate import _covered, query_rows
    from synth.safety import safe_interval_table
    from synth.sets import resolve_set

    G = bounce_graph(replace(load_environment(name), clearance=D))
    part = G.graph["partition"]
    env = part.env
    m = part.n_segments
    segs = [part.piece(j) for j in range(m)]
    rng = np.random.default_rng(31)
    starts, goals = _query_sets(part, rng, 30, True), _query_sets(part, rng, 30, False)
    narrowed = 0
    for s_txt, g_txt in zip(starts, goals, strict=True):
        S, T = resolve_set(part, s_txt, "start"), resolve_set(part, g_txt, "goal")
        if S.whole_segment is not None or T.whole_segment is not None:
            continue
        rows = query_rows(G, part, S, T)
        first = sorted((int(v), lo, hi) for u, v, lo, hi in rows if u == m and v < m)
        last = sorted((int(u), lo, hi) for u, v, lo, hi in rows if v == m + 1 and u < m)
        ivs = safe_interval_table(env, [S.piece] * m, segs)
        want_first = sorted((j, lo, hi) for j in range(m) for lo, hi in ivs[j])
        # the last stage leaves from D inside its segment, where the stage before landed
        pc = part.piece(np.arange(m))
        lo_in, hi_in = inset(pc.lo, pc.hi, D)
        live = np.flatnonzero(lo_in < hi_in)
        ivs = safe_interval_table(env, [(int(pc.edge[i]), lo_in[i], hi_in[i]) for i in live],
                                  [T.piece] * len(live))
        want_last = sorted((int(i), lo, hi) for i, iv in zip(live, ivs, strict=True)
                           for lo, hi in iv)
        assert first == want_first, (s_txt, g_txt)
        assert last == want_last, (s_txt, g_txt)
        inner = _covered(part, S)[0]
        union = {j for s in S.segments for j in G.successors(s)}
        narrowed += bool(inner) and len(set.intersection(*(set(G.successors(s))
                                                           for s in inner))) < len(union)
    assert narrowed  # start sets whose candidates were narrowed, and rows still complete


@pytest.mark.parametrize("name,D,some_plan", [("two_rooms", 3.0, True), ("office", 0.5, True),
                                              ("l_shape", 5.0, True), ("comb", 1.0, False)])
def test_last_stages_at_a_clearance_are_safe_from_where_the_robot_is(name, D, some_plan):
    """With a clearance D a stage lands at least D inside its target, so the last stage into
    a goal set leaves from D inside its segment: every last-stage row is safe from there
    (beam_is_safe), and every plan into such a goal set passes its certificate. (The rows
    were computed from the whole segment, and the beam test is not monotone in its source at
    a clearance: on these models 14 of 56, 99 of 661, 4 of 8 and 17 of 75 rows failed, and
    plans into whole edges of the warehouse map ended in solver_error.) The plans from whole
    edges (and from their middle halves) also pass the exact clearance re-check, which took
    a start set's own end corner for an obstacle when the set's arc length rounded below the
    edge's (two_rooms e2 -> e0)."""
    from dataclasses import replace

    from synth.environment import Piece
    from synth.graph import bounce_graph
    from synth.model_files import load_environment
    from synth.navigate import query_rows
    from synth.sets import resolve_set
    from synth.transition import beam_is_safe

    G = bounce_graph(replace(load_environment(name), clearance=D))
    part = G.graph["partition"]
    env = part.env
    m = part.n_segments
    rows_seen = plans = 0
    for k in range(env.n_edges):
        T = resolve_set(part, f"e{k}", "goal")
        if T.whole_segment is not None:
            continue
        start = f"e{(k + 2) % env.n_edges}"
        rows = [r for r in query_rows(G, part, resolve_set(part, start, "start"), T)
                if r[1] == m + 1 and r[0] < m]
        if rows:
            pc = part.piece(np.array([r[0] for r in rows]))
            n = len(rows)
            ok = beam_is_safe(env, Piece(pc.edge, pc.lo + D, pc.hi - D),
                              Piece(np.full(n, T.piece[0]), np.full(n, T.piece[1]),
                                    np.full(n, T.piece[2])),
                              np.array([r[2] for r in rows]), np.array([r[3] for r in rows]))
            assert ok.all(), (k, int((~ok).sum()), n)
            rows_seen += n
        # Whole start edges, and their middle halves: a whole edge that ends at a reflex
        # corner sends no beam towards it (robots at the corner would skim past it), so on
        # these models whole edges into whole edges find no plan at these clearances.
        j = (k + 2) % env.n_edges
        half = f"e{j}:{env.edge_length[j] / 4}:{3 * env.edge_length[j] / 4}"
        for st in (start, half):
            for obj in ("fewest", "widest"):
                p = plan_navigation(G, st, f"e{k}", objective=obj, max_bounces=6)
                assert p.status != "solver_error", (st, k, obj, p.reason)
                plans += p.found
    assert rows_seen and (plans > 0 or not some_plan)


def test_no_plan_fails_its_certificate_at_any_clearance():
    """Every model at clearances of 0 to 3 % of its size, random start and goal sets of
    every kind (whole edges, parts of edges, pieces, points), every objective: each answer
    is a certified plan or an infeasible one, never a plan that fails its certificate
    (solver_error). Found this way: a start edge of one segment was taken for that graph
    segment, whose arcs leave from D inside it (comb at 3 %, e6 -> e5)."""
    from dataclasses import replace

    from synth.graph import bounce_graph
    from synth.model_files import load_environment

    rng = np.random.default_rng(1)
    status: dict = {}
    for name in model_names():
        env = load_environment(name)
        for frac in (0.0, 0.002, 0.01, 0.03):
            G = bounce_graph(replace(env, clearance=frac * env.scale))
            part = G.graph["partition"]
            for s, g in zip(_query_sets(part, rng, 8, True), _query_sets(part, rng, 8, False),
                            strict=True):
                for obj in OBJECTIVES:
                    p = plan_navigation(G, s, g, objective=obj, max_bounces=5)
                    assert p.status != "solver_error", (name, frac, s, g, obj, p.reason)
                    status[p.status] = status.get(p.status, 0) + 1
    assert status.get("optimal", 0) > 300 and status.get("infeasible", 0) > 300
    comb = load_environment("comb")
    G = bounce_graph(replace(comb, clearance=0.03 * comb.scale))
    assert plan_navigation(G, "e6", "e5").status == "infeasible"


def test_infeasible_start_at_a_turning_corner_names_the_corner():
    """two_rooms' e2 (the corridor's lower wall) runs between two reflex corners, (800, 200)
    and (1700, 300): at a clearance no beam from the whole wall may head towards either (a
    robot at a corner would skim past it), so none leaves it; the reason names both. Its
    middle has plans, and without a clearance the reason has no such clause."""
    from synth.graph import bounce_graph
    from synth.model_files import load_environment
    env = load_environment("two_rooms")
    G = bounce_graph(env.with_clearance(3.0))
    r = plan_navigation(G, "e2", "e0").reason
    assert "no action is safe from all of S" in r
    assert "corners at (1700, 300) and (800, 200), where the wall turns away" in r
    assert plan_navigation(G, "e2:300:600", "e0").found
    r0 = plan_navigation(bounce_graph(env), "e2", "e4", min_incidence=1.5).reason
    assert r0.startswith("no strategy: no action is safe from all of S") and "turns" not in r0
