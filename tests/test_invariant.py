"""Invariant patrols, entering a patrol, and degenerate cycles (issue 15 items 1, 2, 5).

Every claim is checked with :mod:`synth.simulate` (ray shooting against the original edges,
nothing shared with the planner's partition, beams or landing intervals): robots started in
the invariant sets stay in them, dense grids of positions and actions map each set into the
next, and robots started on a whole start set enter the patrol and stay.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from synth.certify import certify_plan, simulate_plan
from synth.cli import main
from synth.environment import Environment
from synth.generate import random_star
from synth.graph import bounce_graph
from synth.invariant import invariant_cycle
from synth.patrol import plan_patrol
from synth.patrol_entry import enter_patrol
from synth.patrol_query import candidate_cycles
from synth.plan import Plan, load_plan
from synth.simulate import run_schedule


# --------------------------------------------------------------------------- oracles
def in_sets_rollout(env, part, res, robots, laps, seed):
    """Robots drawn uniformly in the first invariant set fly ``laps`` laps: (rollout, the
    stage of every contact)."""
    segs = np.array(res.segments)
    L = len(segs)
    off = part.seg_offset
    s0 = segs[0]
    sim = run_schedule(env, start_edge=int(part.seg_edge[s0]),
                       start_positions=(off[s0] + res.sets[0, 0], off[s0] + res.sets[0, 1]),
                       robots=robots, intervals=np.tile(res.intervals, (laps, 1)), seed=seed)
    return sim, np.arange(L * laps + 1) % L


def assert_stays_in_sets(env, part, res, sim, stage, tol):
    segs = np.array(res.segments)
    st = segs[stage]
    assert sim.alive.all()
    assert np.all(sim.edges == part.seg_edge[st][None])
    loc = sim.positions - part.seg_offset[st][None]
    lo, hi = res.sets[stage, 0][None], res.sets[stage, 1][None]
    assert np.all(loc >= lo - tol) and np.all(loc <= hi + tol)


def brute_force_invariance(env, part, res, n_pos=101, n_act=21):
    """Every ray of a dense grid (positions of I_k up to 1e-9 of the scale from its ends x
    actions of the interval incl. its ends) lands on the next stage's edge inside I_{k+1}:
    the worst overshoot. (A ray started exactly on a polygon vertex is the simulator's
    degenerate case, not the plan's: the grid stays a hair inside.)"""
    segs = list(res.segments)
    L = len(segs)
    worst = -math.inf
    for k in range(L):
        a, b = segs[k], segs[(k + 1) % L]
        h = 1e-9 * env.scale
        x = part.seg_offset[a] + np.linspace(res.sets[k, 0] + h, res.sets[k, 1] - h, n_pos)
        nxt = res.sets[(k + 1) % L]
        for th in np.linspace(res.intervals[k, 0], res.intervals[k, 1], n_act):
            sim = run_schedule(env, start_edge=int(part.seg_edge[a]), start_positions=x,
                               intervals=[(th, th)])
            if not (sim.alive.all() and np.all(sim.edges[:, 1] == part.seg_edge[b])):
                return math.inf
            u = sim.positions[:, 1] - part.seg_offset[b]
            worst = max(worst, float(np.max(nxt[0] - u)), float(np.max(u - nxt[1])))
    return worst


def periodic_request(env, theta, start_edge, bounces=120, period_max=6):
    """The edge sequence a fixed-angle robot settles into (simulation only), or None."""
    ell = float(env.edge_length[start_edge])
    sim = run_schedule(env, start_edge=start_edge, start_positions=[0.5 * ell],
                       intervals=[(theta, theta)] * bounces)
    if not sim.alive.all():
        return None
    tail = sim.edges[0, -4 * period_max:].tolist()
    for p in range(2, period_max + 1):
        if all(tail[i] == tail[i + p] for i in range(len(tail) - p)):
            seq = tail[-p:]
            if len(set(seq)) == p:
                return tuple(seq)
    return None


def convex_polygon(n, seed):
    """A strictly convex n-gon: n random angles on the circle of radius 100."""
    a = np.sort(np.random.default_rng(seed).uniform(0, 2 * np.pi, n))
    return Environment(100 * np.column_stack([np.cos(a), np.sin(a)]))


def fixed_angle_cycle_is_stable(env, seq, theta, laps=30):
    """Simulation only: robots started across edge ``seq[0]`` with the fixed rule θ settle
    into the edge sequence ``seq`` (after 10 laps, for 20 more) and their spread shrinks."""
    L = len(seq)
    ell = float(env.edge_length[seq[0]])
    sim = run_schedule(env, start_edge=seq[0],
                       start_positions=np.linspace(0.05 * ell, 0.95 * ell, 9),
                       intervals=[(theta, theta)] * (L * laps))
    k = np.arange(L * 10, L * laps + 1)
    good = sim.alive & np.all(sim.edges[:, k] == np.array(seq)[k % L][None], axis=1)
    if good.sum() < 2:
        return False
    p = sim.positions[good][:, ::L]
    return bool(np.ptp(p[:, -1]) < 0.5 * np.ptp(p[:, 10]) + 1e-9)


# --------------------------------------------------------------------------- two rooms
@pytest.fixture(scope="module")
def two_rooms_patrol(graphs):
    G = graphs("two_rooms")
    return G, plan_patrol(G, edges=(3, 4, 5, 6))


def test_two_rooms_patrol_found_certified_and_invariant(two_rooms_patrol):
    G, res = two_rooms_patrol
    env = G.graph["environment"]
    part = G.graph["partition"]
    # The whole-segment planner has no cycle here (the false "infeasible") ...
    assert not candidate_cycles(G, res.query).cycles
    # ... the invariant planner has one, verified, contracting, within the budget.
    assert res.found and res.invariant and res.verified and not res.degenerate
    assert res.edges == (3, 4, 5, 6)
    assert res.width > 0.05 and res.cycle.worst_contraction <= 0.9
    plan = res.to_plan()
    assert plan.certified and certify_plan(plan.to_dict()) == []
    # 10,000 robots started in the first invariant set stay in the sets for 20 laps.
    sim, stage = in_sets_rollout(env, part, res, 10_000, 20, seed=7)
    assert_stays_in_sets(env, part, res, sim, stage, tol=1e-9 * env.scale)
    # The sets are not loose: after the first lap the robots spread over most of the
    # confinement interval, which lies inside the first set.
    conf = res.cycle.confinement[0]
    assert res.sets[0, 0] <= conf[0] and conf[1] <= res.sets[0, 1]


def test_two_rooms_invariance_brute_force(two_rooms_patrol):
    G, res = two_rooms_patrol
    env = G.graph["environment"]
    part = G.graph["partition"]
    assert brute_force_invariance(env, part, res) <= 1e-9 * env.scale
    # The oracle can fail: with the second set cut to its lower half, rays land outside it.
    cut = res.sets.copy()
    cut[1, 1] = 0.5 * (cut[1, 0] + cut[1, 1])
    fake = dataclasses.replace(res, sets=cut)
    assert brute_force_invariance(env, part, fake, n_pos=21, n_act=5) > 1.0


def test_plan_file_round_trip_and_certificate_checks_invariance(two_rooms_patrol, tmp_path):
    G, res = two_rooms_patrol
    d = res.to_plan_dict()
    path = tmp_path / "p.json"
    path.write_text(json.dumps(d))
    plan = load_plan(path)
    assert plan.kind == "patrol" and certify_plan(plan) == []
    assert [s["segment"] for s in d["invariant_sets"]] == list(res.segments)
    assert d["invariant"] is True
    # The lap must return into the set its first stage is certified from: a goal wider
    # than that set is refused.
    bad = json.loads(json.dumps(d))
    lo, hi = d["start"]["interval"]
    bad["goal"] = dict(d["start"], interval=[lo, 0.5 * (lo + hi)])
    bad["start"] = dict(d["start"], interval=[lo, 0.5 * (lo + hi)])
    bad["goal"]["interval"] = [lo, hi]
    assert any("not shown invariant" in f for f in certify_plan(bad))
    # A stage's set widened beyond what its beam covers is refused.
    bad = json.loads(json.dumps(d))
    st = bad["stages"][2]
    (x0, y0), (x1, y1) = st["from_endpoints"]
    st["from_endpoints"] = [[x0 - 0.5 * (x1 - x0), y0 - 0.5 * (y1 - y0)], [x1, y1]]
    bad["stages"][1]["to_endpoints"] = st["from_endpoints"]
    assert certify_plan(bad)
    sim = simulate_plan(Plan.from_dict(d), robots=500, seed=2, laps=20)
    assert sim.failures == 0 and sim.on_plan.all()


def test_whole_segment_cycles_stay_as_they_were(graphs):
    res = plan_patrol(graphs("square"), edges=(0, 1, 2, 3), rho=0.5)
    assert res.status == "optimal" and not res.invariant
    assert np.allclose(res.sets, [[0.0, 100.0]] * 4)
    d = res.to_plan_dict()
    assert all(s["from_endpoints"] == [list(map(float, p)) for p in
                                       (d["stages"][k]["from_endpoints"])]
               for k, s in enumerate(d["stages"]))
    assert d["stages"][1]["from_endpoints"] == [[100.0, 0.0], [100.0, 100.0]]


def test_invariant_cycle_of_a_whole_segment_cycle(graphs):
    inv = invariant_cycle(graphs("square"), (0, 1, 2, 3), rho=0.5)
    assert inv.found and inv.whole_first
    # Closed form: θ in the square gives contraction tan(θ)^4 per lap (Def. 11).
    hi = inv.intervals[:, 1]
    assert inv.worst_contraction == pytest.approx(float(np.prod(np.tan(hi))), rel=1e-9)


# --------------------------------------------------------------------------- convex
#: (n, seed, request, θ): random strictly convex polygons where no cycle is safe from whole
#: segments but the fixed rule θ settles into the request (found by scanning θ in simulation;
#: each test re-checks that by simulation before asking the planner).
CONVEX_CASES = [(6, 1, (0, 2, 3), 0.7519), (6, 11, (0, 2, 4), 0.5959),
                (9, 7, (0, 2, 4), 0.7519), (9, 13, (0, 2, 4), 0.7519),
                (12, 1, (0, 4, 8), 0.9757)]


def check_found_patrol(G, res, start, laps=20, robots=2000):
    """The shared claims on a found patrol: certified plan, robots in the sets stay in them,
    the dense grid maps each set into the next, and robots on ``start`` enter and stay."""
    env, part = G.graph["environment"], G.graph["partition"]
    tol = 1e-9 * env.scale
    assert res.found and res.verified and not res.degenerate, res.reason
    assert res.to_plan().certified
    sim, stage = in_sets_rollout(env, part, res, robots, laps, seed=4)
    assert_stays_in_sets(env, part, res, sim, stage, tol)
    assert brute_force_invariance(env, part, res, n_pos=41, n_act=11) <= tol
    plan = enter_patrol(G, res, start, max_candidates=12)
    assert plan.found and plan.certified, plan.reason
    run = simulate_plan(plan, robots=robots, seed=5, laps=laps)
    assert run.failures == 0 and run.on_plan.all()


@pytest.mark.parametrize("n,seed,seq,theta", CONVEX_CASES)
def test_convex_polygons_without_whole_segment_cycle(n, seed, seq, theta):
    env = convex_polygon(n, seed)
    assert fixed_angle_cycle_is_stable(env, seq, theta)
    G = bounce_graph(env)
    res = plan_patrol(G, edges=seq)
    assert not candidate_cycles(G, res.query).cycles  # the old planner's "infeasible"
    assert res.invariant
    assert tuple(dict.fromkeys(res.edges)) == seq
    check_found_patrol(G, res, "e1")


#: Random star-shaped (non-convex) polygons and the edge sequence a fixed-angle robot
#: settles into (periodic_request); none has a whole-segment cycle.
STAR_CASES = [(10, 0.5), (22, 0.5), (23, 0.5), (25, 0.9)]


@pytest.mark.parametrize("seed,theta", STAR_CASES)
def test_nonconvex_invariant_patrols_brute_force(seed, theta):
    env = random_star(10, irregularity=0.4, spikiness=0.25, seed=seed)
    seq = periodic_request(env, theta, 0)
    assert seq is not None
    G = bounce_graph(env)
    res = plan_patrol(G, edges=seq)
    assert G.graph["partition"].n_segments > env.n_edges  # really non-convex
    assert not candidate_cycles(G, res.query).cycles
    assert res.invariant
    check_found_patrol(G, res, "e0" if seq[0] != 0 else "e1")


# --------------------------------------------------------------------------- entering
@pytest.mark.parametrize("start", ["e0", "e7", (5, 10.0, 20.0)])
def test_entering_two_rooms_patrol(two_rooms_patrol, start):
    G, res = two_rooms_patrol
    plan = enter_patrol(G, res, start)
    assert plan.found and plan.certified, plan.reason
    assert certify_plan(plan.to_dict()) == []
    sim = simulate_plan(plan, robots=2000, seed=3, laps=20)
    assert sim.failures == 0 and sim.on_plan.all()
    # Independently: robots from the whole start set, through the entry stages and 20 laps,
    # contact exactly the cycle's edges inside its invariant sets on every lap.
    env, part = G.graph["environment"], G.graph["partition"]
    k = plan.extra["entry"]["stages"]
    S = plan.extra["entry"]["start"]
    from synth.sets import resolve_set

    piece = resolve_set(part, start, "start").piece
    acts = [s.actions for s in plan.stages[:k]] + [tuple(v) for v in res.intervals] * 20
    roll = run_schedule(env, start_edge=piece.edge, start_positions=(piece.lo, piece.hi),
                        robots=2000, intervals=acts, seed=11)
    assert roll.alive.all() and S["interval"] == list(resolve_set(part, start).record.interval)
    L = len(res.segments)
    segs = np.array(res.segments)[np.arange(L * 20 + 1) % L]
    e = roll.edges[:, k:]
    assert np.all(e == part.seg_edge[segs][None])
    loc = roll.positions[:, k:] - part.seg_offset[segs][None]
    stage = np.arange(L * 20 + 1) % L
    tol = 1e-9 * env.scale
    assert np.all(loc >= res.sets[stage, 0][None] - tol)
    assert np.all(loc <= res.sets[stage, 1][None] + tol)


def test_cli_patrol_start_and_simulate(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["patrol", "two_rooms", "--edges", "3,4,5,6", "--start", "e0",
                 "--json", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "invariant set" in text and "entry:" in text and "certified: yes" in text
    d = json.loads(out.read_text())
    assert d["kind"] == "patrol" and d["certified"] and d["entry"]["stages"] >= 1
    assert main(["simulate", str(out), "--robots", "500", "--laps", "20"]) == 0
    text = capsys.readouterr().out
    assert "20 laps" in text and "failures 0" in text


@pytest.mark.parametrize("bad,msg", [("e99", "edge e99 does not exist"),
                                     ("x", "boundary set 'x'"),
                                     ("5:0:99999", "is not an interval inside")])
def test_cli_patrol_bad_start_is_one_line_exit_2(capsys, bad, msg):
    assert main(["patrol", "two_rooms", "--edges", "3,4,5,6", "--start", bad, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and "\n" not in err


# --------------------------------------------------------------------------- degenerate
def test_degenerate_corner_is_named_and_avoided_when_possible(graphs):
    G = graphs("square")
    corner = plan_patrol(G, edges=(0, 1))
    assert corner.found and corner.degenerate
    assert corner.reason.startswith("degenerate")
    # Independently: robots of the corner cycle are driven into the shared vertex (edge 0
    # ends at (100, 0)); within 10 laps every one is within 1 of it (later, float rounding
    # at the vertex lets rays escape: the simulator's view of the degeneracy).
    sim = run_schedule(G.graph["environment"], start_edge=0, start_positions=(0.0, 100.0),
                       robots=200, intervals=np.tile(corner.intervals, (10, 1)), seed=1)
    assert np.all(sim.positions[:, -1] > 99.0)
    # With room for intermediate bounces a non-degenerate lap exists and is preferred,
    # although the two-wall corner cycle is a candidate too.
    wide = plan_patrol(G, edges=(0, 1), max_bounces=4)
    cands = candidate_cycles(G, wide.query).cycles
    assert (0, 1) in cands
    assert wide.found and not wide.degenerate and len(wide.segments) == 4


def test_sets_shrunk_onto_a_vertex_are_named(two_rooms_patrol):
    G, res = two_rooms_patrol
    part = G.graph["partition"]
    from synth.patrol import _degeneracy

    assert _degeneracy(part, res.segments, res.intervals, res.cycle, res.sets) == ()
    # A set of length 1e-9 of the scale at the end of its segment (below the feature size
    # 2e-6 of the scale) is a cycle squeezed into a corner.
    tiny = res.sets.copy()
    ln = float(part.seg_length[res.segments[2]])
    tiny[2] = (ln - 1e-9 * part.env.scale, ln)
    warn = _degeneracy(part, res.segments, res.intervals, res.cycle, tiny)
    assert len(warn) == 1 and "shrinks onto a vertex" in warn[0] and "stage 3" in warn[0]
    # ... and an interval narrower than the accuracy floor (1e-4 rad) is named too.
    narrow = res.intervals.copy()
    narrow[0] = (narrow[0, 0], narrow[0, 0] + 1e-5)
    warn = _degeneracy(part, res.segments, narrow, res.cycle, res.sets)
    assert any("below the floor" in w for w in warn)


def test_cli_entered_patrol_figure_shows_the_entry(tmp_path, monkeypatch):
    """``synth patrol --start SET --plot`` draws the entered plan: robots start on the
    start set (e0), not on the cycle's first invariant set."""
    import synth.plot as plot_mod
    from synth.cli import main

    seen = {}
    real = plot_mod.plot_plan_simulation

    def spy(plan, sim, **kw):
        seen["plan"], seen["sim"] = plan, sim
        return real(plan, sim, **kw)

    monkeypatch.setattr(plot_mod, "plot_plan_simulation", spy)
    out = tmp_path / "p.png"
    assert main(["patrol", "two_rooms", "--edges", "3,4,5,6", "--start", "e0",
                 "--plot", str(out), "--quiet"]) == 0
    assert out.stat().st_size > 0
    plan, sim = seen["plan"], seen["sim"]
    assert plan.kind == "patrol" and plan.extra["entry"]["stages"] >= 1
    e0 = plan.environment.edge_of_user(0)
    assert (sim.rollout.edges[:, 0] == e0).all()   # every robot starts on the user's e0
    assert sim.failures == 0
