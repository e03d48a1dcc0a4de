"""Tracked position sets, funnel plans and reach beyond the safe graph (issue 6).

Known answers: the square's closed-form hit map; a brute-force grid over a two-stage example.
Every plan is checked by simulation (synth.simulate shares nothing with the planner).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from synth.certify import certify_plan, simulate_plan
from synth.environment import Piece
from synth.errors import InvalidQueryError
from synth.funnel import candidate_paths, plan_funnel, solve_path
from synth.graph import bounce_graph, graph_stats
from synth.model_files import load_environment
from synth.navigate import plan_navigation
from synth.nlp import FunnelModel
from synth.reach import propagate_path, tracked_reach
from synth.safety import propagate_sets
from synth.simulate import run_schedule


# --------------------------------------------------------------------------- propagation
def test_landing_matches_square_closed_form():
    """Bottom wall -> right wall of the 100 square: hit height (100 - x) tan θ."""
    env = load_environment("square")
    ok, a, b = propagate_sets(env, Piece(0, 30.0, 70.0), Piece(1, 0.0, 100.0), 0.4, 0.9)
    assert ok[0]
    assert a[0] == pytest.approx(30.0 * math.tan(0.4), abs=1e-9)
    assert b[0] == pytest.approx(70.0 * math.tan(0.9), abs=1e-9)
    ok, _, _ = propagate_sets(env, Piece(0, 30.0, 70.0), Piece(1, 0.0, 100.0), 0.4,
                              1.0)  # 70 tan 1 > 100
    assert not ok[0]


def test_propagation_contains_simulation_and_is_tight():
    """Exact landing sets bound 3000 simulated robots, and the corner rays attain them."""
    env = load_environment("two_rooms")
    G = bounce_graph(env)
    part = G.graph["partition"]
    plan = plan_navigation(G, 0, 16)
    targets = [(int(part.seg_edge[s]), float(part.seg_offset[s]),
                float(part.seg_offset[s] + part.seg_length[s])) for s in plan.path[1:]]
    e0 = int(part.seg_edge[0])
    start = (e0, float(part.seg_offset[0]) + 50.0, float(part.seg_offset[0]) + 150.0)
    ps = propagate_path(env, start, targets, plan.intervals)
    assert ps.safe and len(ps.sets) == 4
    roll = run_schedule(env, start_edge=e0, start_positions=start[1:], intervals=plan.intervals,
                        robots=3000, seed=3)
    tol = 1e-6 * env.scale
    for k, (e, lo, hi) in enumerate(ps.sets[1:], 1):
        assert np.all(roll.edges[:, k] == e)
        pos = roll.positions[:, k]
        assert pos.min() >= lo - tol and pos.max() <= hi + tol
    # The corner rays (x_hi, lo) and (x_lo, hi) land exactly on the ends of the first set.
    for x, th, end in ((start[2], plan.intervals[0][0], 1), (start[1], plan.intervals[0][1], 2)):
        r = run_schedule(env, start_edge=e0, start_positions=[x], intervals=[(th, th)])
        got = float(r.positions[0, 1])
        assert abs(got - ps.sets[1][end]) <= 2 * 1e-8 * env.scale + 1e-9


# --------------------------------------------------------------------------- Fig. 14
def test_doorway_funnel_passes_where_whole_segments_cannot(graphs):
    """Fig. 14: from the whole bottom wall into the small room above the 20-wide doorway."""
    G = graphs("doorway")
    whole = plan_navigation(G, "e0", "e6", objective="widest", max_bounces=8)
    assert whole.status == "infeasible"
    plan = plan_funnel(G, "e0", "e6", max_bounces=3, max_candidates=30)
    print("doorway funnel:", plan.path, plan.intervals, plan.value)
    assert plan.status == "feasible" and plan.certified and plan.objective == "funnel"
    assert certify_plan(plan.to_dict()) == []
    sim = simulate_plan(plan, robots=10_000, seed=14)
    assert sim.failures == 0 and sim.on_plan.all()


# --------------------------------------------------------------------------- the NLP
def test_nlp_contains_the_whole_segment_plan(graphs):
    """On the widest whole-segment plan's own path the NLP does at least as well."""
    G = graphs("two_rooms")
    best = plan_navigation(G, 0, 16, objective="widest")
    sol = solve_path(G, 0, 16, best.path)
    print("two_rooms widest", best.narrowest_width, "NLP", sol.value, sol.status)
    assert sol.status == "optimal"
    assert sol.value >= best.narrowest_width - 1e-6
    plan = plan_funnel(G, 0, 16, max_bounces=len(best.path) - 1)
    assert plan.certified and plan.value >= best.narrowest_width - 1e-5
    assert simulate_plan(plan, robots=2000, seed=2).failures == 0


def _brute_two_stage():
    """Square, bottom [20, 80] -> right wall -> top piece [40, 60] (arc from (100, 100)).

    Stage 0 lands on the right wall at heights [20 tan lo0, 80 tan hi0] (must stay below
    100); stage 1 from heights [a, b] lands at top arc (100 - y) tan θ, inside [40, 60] iff
    θ in [atan(40 / (100 - b)), atan(60 / (100 - a))]. Maximise the narrower width; θ >= 0.005
    as in the NLP. Coarse-to-fine grid over (lo0, hi0).
    """
    lo_r, hi_r = (0.005, 1.2), (0.005, math.atan(100 / 80))
    best = (-1.0, None)
    for _ in range(6):
        lo0 = np.linspace(*lo_r, 401)[:, None]
        hi0 = np.linspace(*hi_r, 401)[None, :]
        a = 20 * np.tan(lo0)
        with np.errstate(invalid="ignore", divide="ignore"):
            b = 80 * np.tan(hi0)
            w1 = np.arctan(60 / (100 - a)) - np.arctan(40 / (100 - b))
        w = np.where((hi0 > lo0) & (b < 100), np.minimum(hi0 - lo0, w1), -1.0)
        i, j = np.unravel_index(np.nanargmax(w), w.shape)
        best = (float(w[i, j]), (float(lo0[i, 0]), float(hi0[0, j])))
        dl, dh = (lo_r[1] - lo_r[0]) / 40, (hi_r[1] - hi_r[0]) / 40
        lo_r = (max(0.005, best[1][0] - dl), best[1][0] + dl)
        hi_r = (max(0.005, best[1][1] - dh), min(math.atan(100 / 80), best[1][1] + dh))
    return best


def test_nlp_agrees_with_brute_force_two_stage(graphs):
    G = graphs("square")
    value, _ = _brute_two_stage()
    sol = solve_path(G, (0, 20.0, 80.0), (2, 40.0, 60.0), (0, 1, 2))
    print("two-stage brute force", value, "NLP", sol.value)
    assert sol.status == "optimal"
    assert abs(sol.value - value) <= 1e-3


def test_localize_objective_shrinks_the_final_set(graphs):
    G = graphs("square")
    wide = plan_funnel(G, (0, 20.0, 80.0), 2, max_bounces=2)
    tight = plan_funnel(G, (0, 20.0, 80.0), 2, objective="localize", max_bounces=2,
                        min_width=0.02)
    assert wide.certified and tight.certified and tight.objective == "funnel-localize"
    assert tight.narrowest_width >= 0.02 - 1e-9
    sim = simulate_plan(tight, robots=3000, seed=5)
    final = sim.rollout.positions[:, -1]
    wide_sim = simulate_plan(wide, robots=3000, seed=5).rollout.positions[:, -1]
    assert sim.failures == 0
    assert final.max() - final.min() <= tight.value + 1e-6
    assert np.ptp(final) < np.ptp(wide_sim)


def test_min_width_and_infeasible_status(graphs):
    G = graphs("square")
    p = plan_funnel(G, (0, 20.0, 80.0), (2, 40.0, 60.0), max_bounces=2, min_width=1.0)
    assert p.status == "infeasible" and p.stages == () and p.reason
    p = plan_funnel(G, (0, 20.0, 80.0), (2, 40.0, 60.0), max_bounces=2, min_width=0.05)
    assert p.certified and p.narrowest_width >= 0.05


def test_bad_queries_raise():
    G = bounce_graph(load_environment("square"))
    with pytest.raises(InvalidQueryError):
        plan_funnel(G, 0, 2, objective="fastest")
    with pytest.raises(InvalidQueryError):
        plan_funnel(G, 0, 2, max_bounces=0)
    with pytest.raises(InvalidQueryError):
        plan_funnel(G, 99, 2)
    with pytest.raises(InvalidQueryError):
        FunnelModel(2, 4, "nope")


def test_candidates_start_safe_from_the_start_set(graphs):
    G = graphs("doorway")
    paths = candidate_paths(G, "e0", "e6", max_bounces=3, max_candidates=20)
    assert paths and all(1 <= len(p) - 1 <= 3 for p in paths)
    assert [len(p) for p in paths] == sorted(len(p) for p in paths)


# --------------------------------------------------------------------------- reach
REACH_MODELS = ("comb", "doorway", "simple_bit", "two_rooms")


def test_reach_beyond_the_safe_graph(graphs):
    """On models with segments lacking an incoming safe arc, tracking reaches more."""
    gains = {}
    for name in REACH_MODELS:
        G = graphs(name)
        assert graph_stats(G).unreachable
        r = tracked_reach(G, 0, max_bounces=6)
        assert r.safe <= r.tracked
        assert r.tracked_length >= r.safe_length
        gains[name] = (r.tracked_length - r.safe_length, sorted(r.gained))
        env = G.graph["environment"]
        part = G.graph["partition"]
        # Every newly reached segment: its witness chain flown by 500 robots.
        for seg in sorted(r.gained):
            segs, acts, sets = r.witness[seg]
            e0, lo, hi = sets[0]
            roll = run_schedule(env, start_edge=e0, start_positions=(lo, hi), intervals=acts,
                                robots=500, seed=seg)
            tol = 1e-6 * env.scale
            for k, (e, a, b) in enumerate(sets[1:], 1):
                assert np.all(roll.edges[:, k] == e), (name, seg, k)
                assert roll.positions[:, k].min() >= a - tol
                assert roll.positions[:, k].max() <= b + tol
            assert part.seg_edge[seg] == sets[-1][0]
    print("reach gains (length, segments):", gains)
    assert any(g[0] > 0 for g in gains.values())


def test_other_homotopy_class_around_a_pillar(monkeypatch):
    """A hole in a stage's way may be passed on either side. The warm start picks one side;
    plan_funnel also tries the other, one hole at a time. Here the best plan passes the
    pillar on the side the warm start did not choose: strictly wider than the best plan
    without the flips, certified exactly and flown by simulation."""
    import synth.funnel as funnel
    from synth.environment import Environment

    env = Environment([[0, 0], [400, 0], [400, 100], [0, 100]],
                      holes=[[[185, 40], [205, 40], [205, 60], [185, 60]]])
    G = bounce_graph(env)
    plan = plan_funnel(G, 22, 14, max_bounces=3, max_candidates=15)
    monkeypatch.setattr(funnel, "MAX_FLIPS", 0)
    default_only = plan_funnel(G, 22, 14, max_bounces=3, max_candidates=15)
    print("with flips", plan.value, "default side only", default_only.value)
    assert plan.status == default_only.status == "feasible"
    assert plan.value > default_only.value + 0.01
    path = tuple(s.source[0] for s in plan.stages) + (plan.stages[-1].target[0],)
    sol = solve_path(G, 22, 14, path)
    assert sol.classes  # the pillar is in some stage's way on this path
    flipped = [solve_path(G, 22, 14, path, sides=(c,)) for c in sol.classes]
    assert max(f.value for f in flipped if f.status == "optimal") >= plan.value - 1e-6
    assert plan.certified and certify_plan(plan.to_dict()) == []
    assert simulate_plan(plan, robots=3000, seed=8).failures == 0


def test_funnel_at_a_clearance_records_its_sets_widened_by_it():
    """A funnel's tracked sets at a clearance D are recorded widened by D (the next stage
    leaves from the recorded piece less D): this plan came back as 'certificate failed'
    when they were recorded as they are."""
    env = load_environment("two_rooms")
    G = bounce_graph(env.with_clearance(1e-4 * env.scale))
    plan = plan_funnel(G, 1, 16, max_bounces=4)
    assert plan.found and plan.certified and len(plan.stages) >= 2
    assert certify_plan(plan) == []
    assert simulate_plan(plan, robots=200).failures == 0


@pytest.mark.parametrize("start", [0, "e0:100:300"])
def test_funnel_at_a_clearance_clips_the_nlp_answer_to_the_clearance(start):
    """The funnel NLP models the geometry without the clearance, and its optimum grazes its
    constraints, where no beam passes by D: at a clearance its intervals are cut to the
    certified ones from the tracked sets. These funnels were 'no certified funnel over 40
    candidate paths' before."""
    env = load_environment("two_rooms")
    G = bounce_graph(env.with_clearance(1e-3 * env.scale))
    plan = plan_funnel(G, start, 16, max_bounces=4)
    assert plan.found and plan.certified, plan.reason
    assert certify_plan(plan) == []
    assert simulate_plan(plan, robots=200).failures == 0
