"""Plans under the monotonic, relative and specular rules (synth.rule_plans, issue #15 item 3).

The checks do not trust the planner: effective intervals are compared with the simulator's own
rule implementation (``Rule.apply`` on sampled robots), plans are flown by
``run_rule_schedule`` (ray shooting on the original edges, the rule applied at every
contact), closed forms on the square fix the widths, and the fixed-rule path search is
compared with the exact graph search of ``synth.navigate``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from test_schemas import SCHEMAS, validate

from synth.certify import certify_plan, simulate_plan
from synth.cli import main
from synth.graph import bounce_graph
from synth.model_files import load_environment
from synth.navigate import plan_navigation
from synth.patrol import PatrolQuery
from synth.plan import Plan
from synth.rule_plans import (
    plan_rule_navigation,
    plan_rule_patrol,
    rows_graph,
    search_paths,
    search_walks,
)
from synth.rules import Rule, departure_interval, heading_vectors, incoming_angle
from synth.simulate import run_rule_schedule


@pytest.fixture(scope="module")
def two_rooms():
    return bounce_graph(load_environment("two_rooms"))


@pytest.fixture(scope="module")
def square():
    return bounce_graph(load_environment("square"))


# --------------------------------------------------------------------------- one bounce
def _sampled_departures(kind, phi, incoming, command, n=20000, seed=0):
    """Headings Rule.apply gives robots arriving at directions drawn from ``incoming``."""
    rng = np.random.default_rng(seed)
    h = rng.uniform(incoming[0], incoming[1], n)
    h[:2] = incoming                       # the ends too
    d = np.stack([np.cos(h), np.sin(h)], -1)
    t = np.tile([math.cos(phi), math.sin(phi)], (n, 1))
    rule = Rule("specular") if kind == "specular" else Rule(kind, interval=command)
    return rule.apply(incoming_angle(t, d), t, d, rng)


@pytest.mark.parametrize("kind, phi, incoming, command", [
    ("specular", 0.0, (-2.0, -1.2), None),
    ("specular", 0.9, (-1.5, -0.4), None),
    ("relative", 0.0, (-2.0, -1.6), (0.2, 0.5)),
    ("relative", 2.0, (-0.3, 0.4), (0.1, 0.3)),
    ("relative", 0.0, (-2.9, -2.5), (0.4, 0.8)),      # α < θ_r: the rotation wraps
    ("monotonic", 0.0, (-0.9, -0.4), (2.0, 2.6)),     # mirrored on a floor
    ("monotonic", 0.0, (-2.9, -2.4), (0.3, 2.6)),     # split at the vertical
    ("monotonic", 0.5 * math.pi, (-0.5, 0.5), (0.4, 1.2)),  # vertical wall: kept
    ("monotonic", 0.3, (-1.4, -1.0), (1.0, 1.6)),
    ("monotonic", 0.0, (-1.9, -1.2), (0.3, 1.0)),     # incoming straddles the vertical
])
def test_departure_interval_contains_every_simulated_heading(kind, phi, incoming, command):
    lo, hi = departure_interval(kind, phi, incoming, command)
    u = _sampled_departures(kind, phi, incoming, command)
    assert u.min() >= lo - 1e-12 and u.max() <= hi + 1e-12
    if kind == "specular" or (kind == "relative" and incoming != (-2.9, -2.5)):
        # exact images there: the samples fill the interval
        assert u.min() < lo + 1e-2 and u.max() > hi - 1e-2


def test_specular_departure_is_the_mirror_image():
    # floor, arriving from the upper left at global angle -pi/3: leaves at pi/3
    lo, hi = departure_interval("specular", 0.0, (-math.pi / 3, -math.pi / 3), None)
    assert lo == pytest.approx(math.pi / 3) and hi == pytest.approx(math.pi / 3)
    v = heading_vectors(np.array([[1.0, 0.0]]), np.array([lo]))[0]
    assert v == pytest.approx([0.5, math.sqrt(3) / 2])


# --------------------------------------------------------------------------- closed forms
def test_square_two_stage_widths_closed_form(square):
    # Bottom (0) -> right (1) -> top (2) of the square, at most 2 stages. Whole-segment safe
    # headings are (0, pi/4] at both stages. Fixed and monotonic (the right wall is vertical:
    # nothing is mirrored) reach pi/4. Relative: the launch [d, d + w] and theta_r w wide
    # give an effective [., . + 2w] inside (0, pi/4], so w = pi/8. Specular: a launch theta
    # leaves the right wall at pi/2 - theta >= pi/4: only theta = pi/4, width 0, infeasible.
    q = dict(max_bounces=2, objective="widest", min_incidence=0.0)  # the safe sets as they are
    rnd = 3e-6  # the graph rounds safe intervals inward by 1e-6 rad at each end
    fixed = plan_rule_navigation(square, 0, 2, rule="fixed", **q)
    mono = plan_rule_navigation(square, 0, 2, rule="monotonic", **q)
    rel = plan_rule_navigation(square, 0, 2, rule="relative", **q)
    spec = plan_rule_navigation(square, 0, 2, rule="specular", **q)
    assert fixed.narrowest_width == pytest.approx(math.pi / 4, abs=rnd)
    assert mono.narrowest_width == pytest.approx(math.pi / 4, abs=rnd)
    assert rel.narrowest_width == pytest.approx(math.pi / 8, abs=rnd)
    assert rel.required_accuracy == pytest.approx(math.pi / 16, abs=rnd)
    assert not spec.found and spec.status == "infeasible"
    assert mono.certified and rel.certified and rel.status == "optimal"
    # the relative plan's second stage leaves with an interval twice its commands' width
    assert rel.stages[1].width == pytest.approx(2 * rel.narrowest_width, rel=1e-6)


# --------------------------------------------------------------------------- vs navigate
PAIRS = [(0, 16), (13, 6), (5, 4), (2, 20), (9, 1), (25, 11), (14, 3), (7, 22)]


@pytest.mark.parametrize("objective", ["fewest", "widest", "constant"])
def test_fixed_path_search_matches_exact_graph_search(two_rooms, objective):
    # The candidate-path machinery run for the fixed rule must give navigate's exact optimum
    # whenever its enumeration is complete (navigate searches walks; the optimum of these
    # objectives never needs to revisit a segment). Few bounces keep enumeration complete.
    m = two_rooms.number_of_nodes()
    checked = 0
    for s, g in PAIRS:
        exact = plan_navigation(two_rooms, s, g, objective=objective, max_bounces=4,
                                min_incidence=0.0)  # rows_graph cuts nothing by default
        H, angle_of, _, _ = rows_graph(two_rooms, s, g)
        best, path, info = search_paths(H, m, m + 1, angle_of, "fixed", objective,
                                        max_bounces=4, max_candidates=100000)
        assert info["complete"]
        assert (best is None) == (not exact.found)
        if best is None:
            continue
        checked += 1
        if objective == "fewest":
            assert len(path) - 1 == exact.bounces
        else:
            assert best.value == pytest.approx(exact.value, abs=1e-9)
    assert checked >= 3


@pytest.mark.parametrize("rule, objective", [
    ("specular", "widest"), ("specular", "fewest"), ("monotonic", "widest"),
    ("monotonic", "fewest"), ("monotonic", "constant"), ("relative", "widest"),
    ("relative", "fewest"),
])
def test_walk_searches_agree_with_exhaustive_path_enumeration(two_rooms, rule, objective):
    # Two searches written apart: the graph search over walks (bottleneck recursion, or
    # interval labels with dominance) and the evaluation of every simple path of at most 4
    # stages. A walk may revisit a segment, so it can only do as well or better; when the
    # best walk is a simple path the values agree.
    m = two_rooms.number_of_nodes()
    agree = 0
    for s, g in PAIRS:
        H, angle_of, _, _ = rows_graph(two_rooms, s, g)
        pb, path, info = search_paths(H, m, m + 1, angle_of, rule, objective, max_bounces=4,
                                      max_candidates=100000)
        wb, walk, winfo = search_walks(H, m, m + 1, angle_of, rule, objective, max_bounces=4)
        assert info["complete"] and winfo["complete"]
        if pb is not None:
            assert wb is not None
        if wb is None or pb is None:
            continue
        if objective == "fewest":
            assert len(walk) <= len(path)
        else:
            assert wb.value >= pb.value - 1e-9
        if len(set(walk)) == len(walk):
            if objective == "fewest":
                assert len(walk) == len(path)
            else:  # (the relative search bisects: equal to its 2^-48 resolution)
                assert wb.value == pytest.approx(pb.value, abs=1e-9)
            agree += 1
    assert agree >= 3


def test_other_rules_never_beat_fixed_on_widest(two_rooms):
    # Every rule's effective intervals form a fixed-rule plan as wide as its commands, so the
    # fixed rule's (exact) widest bounds them all.
    for s, g in PAIRS[:4]:
        fixed = plan_navigation(two_rooms, s, g, objective="widest", max_bounces=4)
        for rule in ("monotonic", "relative", "specular"):
            p = plan_rule_navigation(two_rooms, s, g, rule=rule, objective="widest",
                                     max_bounces=4)
            if p.found:
                assert fixed.found and p.narrowest_width <= fixed.narrowest_width + 1e-9


# --------------------------------------------------------------------------- simulation
@pytest.mark.parametrize("rule, objective", [
    ("specular", "fewest"), ("specular", "widest"), ("relative", "fewest"),
    ("relative", "widest"), ("monotonic", "widest"), ("monotonic", "fewest"),
])
def test_rule_plans_hold_for_ten_thousand_simulated_robots(two_rooms, rule, objective):
    p = plan_rule_navigation(two_rooms, 0, 16, rule=rule, objective=objective,
                             max_candidates=200)
    assert p.found and p.certified and p.rule == rule
    sim = simulate_plan(p, robots=10_000, seed=3)
    assert sim.failures == 0 and sim.on_plan.all()
    # the robots really ran the rule: at bounce 1 a specular robot leaves at pi - alpha
    roll = sim.rollout
    if rule == "specular":
        t = np.array(p.stages[1].source_endpoints)
        tan = (t[1] - t[0]) / np.linalg.norm(t[1] - t[0])
        d = roll.points[:, 1] - roll.points[:, 0]
        d /= np.linalg.norm(d, axis=1)[:, None]
        alpha = incoming_angle(np.tile(tan, (len(d), 1)), d)
        assert roll.headings[:, 1] == pytest.approx(math.pi - alpha, abs=1e-9)


def test_relative_plan_of_a_sub_interval_start(two_rooms):
    p = plan_rule_navigation(two_rooms, "0:50:150", "e8", rule="relative", objective="fewest",
                             max_candidates=200)
    assert p.found and p.certified
    assert simulate_plan(p, robots=10_000, seed=5).failures == 0


# --------------------------------------------------------------------------- a family wins
def test_specular_is_strictly_better_than_constant_fixed(two_rooms):
    # Two rooms, segment 0 to 16, one rule parameter for every bounce: no constant fixed
    # interval reaches the goal within 10 bounces (navigate's constant search is exact over
    # walks), while a specular robot, told only its launch interval, does; 10,000 simulated
    # robots confirm it.
    fixed = plan_navigation(two_rooms, 0, 16, objective="constant", max_bounces=10)
    spec = plan_rule_navigation(two_rooms, 0, 16, rule="specular", objective="constant",
                                max_bounces=10, max_candidates=200)
    assert not fixed.found and fixed.status == "infeasible"
    assert spec.found and spec.certified and spec.narrowest_width > 0.005
    assert simulate_plan(spec, robots=10_000, seed=7).failures == 0


# --------------------------------------------------------------------------- plan files
def test_rule_plan_round_trip_and_certificate_catches_tampering(two_rooms):
    p = plan_rule_navigation(two_rooms, 0, 16, rule="relative", objective="fewest")
    d = json.loads(p.to_json())
    assert d["rule"]["name"] == "relative" and len(d["rule"]["commands"]) == p.bounces
    again = Plan.from_dict(d)
    assert again.rule == "relative" and again.to_dict() == p.to_dict()
    cmds = [c for c in d["rule"]["commands"] if c is not None]
    assert d["required_accuracy"] == pytest.approx(0.5 * min(b - a for a, b in cmds))
    assert certify_plan(d) == []
    wide = json.loads(json.dumps(d))
    wide["rule"]["commands"][1][0] -= 0.05            # a wider theta_r at bounce 1
    wide["narrowest_width"] = wide["required_accuracy"] = None
    fails = certify_plan(wide)
    assert any("under the relative rule" in f for f in fails)
    other = json.loads(json.dumps(d))
    other["rule"]["name"] = "specular"                 # same numbers, other rule
    assert certify_plan(other)
    spec = plan_rule_navigation(two_rooms, 0, 16, rule="specular").to_dict()
    spec["stages"][0]["actions"] = [spec["stages"][0]["actions"][0] - 0.02,
                                    spec["stages"][0]["actions"][1]]
    spec["rule"]["commands"][0] = spec["stages"][0]["actions"]
    spec["narrowest_width"] = None
    spec["required_accuracy"] = 0.5 * (spec["rule"]["commands"][0][1]
                                       - spec["rule"]["commands"][0][0])
    assert any("under the specular rule" in f or "not safe" in f for f in certify_plan(spec))


def test_bad_rule_and_objective_are_refused(two_rooms):
    with pytest.raises(ValueError, match="rule"):
        plan_rule_navigation(two_rooms, 0, 16, rule="bouncy")
    with pytest.raises(ValueError, match="total-width"):
        plan_rule_navigation(two_rooms, 0, 16, rule="specular", objective="total-width")


# --------------------------------------------------------------------------- CLI
def test_cli_plan_rule_writes_and_simulates_with_the_rule(tmp_path, capsys):
    out = tmp_path / "p.json"
    code = main(["plan", "two_rooms", "--start", "0", "--goal", "16", "--rule", "specular",
                 "--objective", "constant", "--json", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "specular" in text
    d = json.loads(out.read_text())
    assert d["rule"]["name"] == "specular" and d["certified"]
    assert validate(d, json.loads((SCHEMAS / "navigation.schema.json").read_text())) == []
    assert main(["simulate", str(out), "--robots", "2000"]) == 0
    assert "specular" in capsys.readouterr().out
    assert main(["plan", "two_rooms", "--start", "0", "--goal", "16", "--objective",
                 "constant"]) == 1  # fixed: no constant plan
    capsys.readouterr()


def test_monotonic_constant_plan_uses_the_mirror_and_beats_fixed(two_rooms):
    # Two rooms, your edge 2 to your edge 4, one interval for the launch and every bounce,
    # no heading within 0.05 rad of its wall: none exists for the fixed rule, even within 10
    # bounces and with no incidence bound (exact searches), while a monotonic robot, whose
    # rule mirrors the command at the second wall (it leaves at pi - theta there), gets
    # through in 2 bounces.
    for k, inc in ((10, 0.05), (10, 0.0)):
        assert not plan_navigation(two_rooms, "e2", "e4", objective="constant",
                                   max_bounces=k, min_incidence=inc).found
    mono = plan_rule_navigation(two_rooms, "e2", "e4", rule="monotonic", objective="constant",
                                max_bounces=6, min_incidence=0.05)
    assert mono.found and mono.certified and mono.status == "optimal" and not mono.warnings
    assert mono.bounces == 2 and mono.narrowest_width > 0.08
    (c0, c1) = mono.rule_commands
    assert c0 == c1
    lo, hi = mono.stages[1].actions
    assert lo == pytest.approx(math.pi - c1[1]) and hi == pytest.approx(math.pi - c1[0])
    sim = simulate_plan(mono, robots=10_000, seed=11)
    assert sim.failures == 0
    u = sim.rollout.headings[:, 1]
    assert (u >= lo - 1e-12).all() and (u <= hi + 1e-12).all()


def test_relative_constant_plan_is_wider_than_constant_fixed(two_rooms):
    # Your edge 2 to your edge 0, constant strategies, headings kept 0.05 rad off the walls:
    # the fixed rule's best constant interval (exact, within 10 bounces) is narrower than a
    # relative robot's: launch and theta_r intervals each wider than it.
    fixed = plan_navigation(two_rooms, "e2", "e0", objective="constant", max_bounces=10,
                            min_incidence=0.05)
    rel = plan_rule_navigation(two_rooms, "e2", "e0", rule="relative", objective="constant",
                               max_bounces=6, min_incidence=0.05)
    assert fixed.found and rel.found and rel.certified and rel.status == "optimal"
    assert rel.narrowest_width > fixed.narrowest_width + 0.05
    assert rel.required_accuracy == pytest.approx(0.5 * rel.narrowest_width)
    # the second stage's headings are the Minkowski difference: twice as wide
    assert rel.stages[1].width == pytest.approx(2 * rel.narrowest_width, rel=1e-6)
    assert simulate_plan(rel, robots=10_000, seed=13).failures == 0


# --------------------------------------------------------------------------- patrols
def test_square_rule_patrols_closed_form_and_many_laps(square):
    # Square, walls 0,1,2,3 counter-clockwise. Whole-segment safe headings are (0, pi/4] at
    # every stage, cut to [margin, pi/4] (margin 0.01 rad, the patrol default). Monotonic:
    # nothing is mirrored on this cycle, so the width is pi/4 - 0.01 (the graph's 1e-6
    # rounding aside). Specular: theta leaves the next wall at pi/2 - theta, inside
    # (0, pi/4] only for theta = pi/4: none. Relative: widens every bounce: none.
    q = PatrolQuery(edges=(0, 1, 2, 3))
    mono = plan_rule_patrol(square, q, rule="monotonic")
    assert mono.found and mono.certified and mono.kind == "patrol"
    assert mono.narrowest_width == pytest.approx(math.pi / 4 - 0.01, abs=3e-6)
    assert not plan_rule_patrol(square, q, rule="specular").found
    rel = plan_rule_patrol(square, q, rule="relative")
    assert not rel.found and "widens" in rel.reason
    # 10,000 robots launched once, then 20 laps under the monotonic rule: every contact on
    # the next wall of the cycle.
    env = square.graph["environment"]
    cmd = mono.rule_commands
    laps = 20
    rules = [Rule("monotonic", interval=cmd[(k + 1) % 4]) for k in range(4 * laps - 1)]
    roll = run_rule_schedule(env, start_edge=0, start_positions=(0.0, 100.0), launch=cmd[0],
                             rules=rules, robots=10_000, seed=2)
    expected = np.tile([0, 1, 2, 3], laps + 1)[: 4 * laps + 1]
    assert (roll.edges == expected).all()


def test_patrol_certificate_follows_the_laps(square):
    d = plan_rule_patrol(square, PatrolQuery(edges=(0, 1, 2, 3)), rule="monotonic").to_dict()
    assert certify_plan(d) == []
    spec = json.loads(json.dumps(d))
    spec["rule"] = {"name": "specular", "commands": [d["rule"]["commands"][0]] + [None] * 3}
    assert certify_plan(spec)                          # the same launch does not repeat
    rel = json.loads(json.dumps(d))
    rel["rule"]["name"] = "relative"
    assert any("relative" in f for f in certify_plan(rel))


def test_cli_patrol_rule(tmp_path, capsys):
    out = tmp_path / "patrol.json"
    assert main(["patrol", "square", "--edges", "0,1,2,3", "--rule", "monotonic",
                 "--json", str(out)]) == 0
    assert "monotonic rule" in capsys.readouterr().out
    d = json.loads(out.read_text())
    assert d["kind"] == "patrol" and d["rule"]["name"] == "monotonic" and d["certified"]
    assert validate(d, json.loads((SCHEMAS / "patrol.schema.json").read_text())) == []
    assert main(["patrol", "square", "--edges", "0,1,2,3", "--rule", "relative"]) == 1
    assert main(["patrol", "square", "--edges", "0,1,2,3", "--rule", "specular",
                 "--objective", "contraction"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "width only" in err


def _specular_laps_ok(phis, alts, e, laps=6):
    """Brute force: launch at e, reflect with Rule('specular') wall after wall; all inside?"""
    rng = np.random.default_rng(0)
    u = np.asarray(e, dtype=float)
    ok = np.ones(len(u), bool)
    n = len(phis)
    for k in range(laps * n):
        a, b = alts[k % n]
        ok &= (u >= a) & (u <= b)
        phi, nxt = phis[k % n], phis[(k + 1) % n]
        h = phi + u
        d = np.stack([np.cos(h), np.sin(h)], -1)
        t = np.tile([math.cos(nxt), math.sin(nxt)], (len(u), 1))
        u = Rule("specular").apply(incoming_angle(t, d), t, d, rng)
    return ok


@pytest.mark.parametrize("alts", [
    [(0.2, 1.2), (0.3, 1.0), (0.1, 0.9)],
    [(0.5, 1.6), (0.2, 1.9), (0.9, 1.4)],
    [(0.2, 0.6), (0.2, 0.6), (0.2, 0.6)],
])
def test_odd_specular_lap_matches_brute_force(alts):
    # A 3-stage cycle with the tangent angles of an equilateral triangle: the lap map is a
    # reflection, so the widest launch whose laps all stay safe is the widest run of launches
    # that brute-force iteration (6 laps) keeps inside every interval.
    from synth.rule_plans import PathStage, _lap_closing_specular

    phis = [0.0, 2 * math.pi / 3, 4 * math.pi / 3]
    st = [PathStage((alts[k],), phis[k], phis[(k + 1) % 3]) for k in range(3)]
    got = _lap_closing_specular(st, 0.0)
    grid = np.linspace(1e-4, math.pi - 1e-4, 40001)
    ok = _specular_laps_ok(phis, alts, grid)
    # widest run of consecutive feasible grid points
    best = run = 0
    for v in ok:
        run = run + 1 if v else 0
        best = max(best, run)
    width = max(best - 1, 0) * (grid[1] - grid[0])
    if got is None:
        assert width < 2 * (grid[1] - grid[0])
        return
    assert got.value == pytest.approx(width, abs=3 * (grid[1] - grid[0]))
    inside = np.linspace(got.commands[0][0], got.commands[0][1], 2001)
    assert _specular_laps_ok(phis, alts, inside).all()


def test_relative_plan_uses_the_rules_repeated_rotation(two_rooms):
    # The paper's query 0 -> 16: with the "repeat until into free space" rotation a relative
    # robot needs as few bounces as the fixed rule (3). At the second stage every robot
    # arrives with alpha below its theta_r, so the rule turns it twice and its headings are
    # three commands wide (the launch's, and twice theta_r's).
    fixed = plan_navigation(two_rooms, 0, 16, objective="fewest")
    rel = plan_rule_navigation(two_rooms, 0, 16, rule="relative", objective="fewest")
    assert rel.found and rel.certified and rel.bounces == fixed.bounces == 3
    w = rel.narrowest_width
    assert rel.stages[1].width == pytest.approx(3 * w, rel=1e-6)
    sim = simulate_plan(rel, robots=10_000, seed=17)
    assert sim.failures == 0
    r = sim.rollout
    d = r.points[:, 1] - r.points[:, 0]
    d /= np.linalg.norm(d, axis=1)[:, None]
    t = np.array(rel.stages[1].source_endpoints)
    tan = (t[1] - t[0]) / np.linalg.norm(t[1] - t[0])
    alpha = incoming_angle(np.tile(tan, (len(d), 1)), d)
    assert (alpha < rel.rule_commands[1][0]).all()       # alpha - theta_r < 0: rotated again


def test_relative_constant_plan_with_second_turns(two_rooms):
    # Your edge 0 to your edge 2, one theta_r interval for every bounce: the plan turns every
    # robot twice at both bounces, so its headings are 1, 3 and 5 commands wide; no constant
    # fixed interval exists within 10 bounces. 10,000 robots running the rule confirm it.
    rel = plan_rule_navigation(two_rooms, "e0", "e2", rule="relative", objective="constant",
                               max_bounces=5, max_candidates=60)
    assert rel.found and rel.certified and rel.status == "optimal"
    w = rel.narrowest_width
    assert [round(s.width / w, 6) for s in rel.stages] == [1.0, 3.0, 5.0]
    assert rel.rule_commands[1] == rel.rule_commands[2]
    assert not plan_navigation(two_rooms, "e0", "e2", objective="constant",
                               max_bounces=10).found
    assert simulate_plan(rel, robots=10_000, seed=19).failures == 0


def test_rule_patrol_at_a_clearance_starts_d_inside_its_segment():
    """A rule patrol's first stage leaves from its whole first segment less D at a clearance
    D (where the graph's arcs leave from) and the lap lands D inside the segment. Its start
    set was the whole segment, corners included, and this fuzz-found patrol came back as
    'certificate failed'."""
    from pathlib import Path

    from synth.patrol_query import PatrolQuery
    from synth.rule_plans import plan_rule_patrol

    env = load_environment(Path(__file__).parent / "data" / "fuzz" / "rule_patrol_clearance.json")
    G = bounce_graph(env.with_clearance(0.01 * env.scale))
    plan = plan_rule_patrol(G, PatrolQuery(edges=(1, 2, 0)), rule="monotonic")
    assert plan.found and plan.certified, plan.reason
    assert certify_plan(plan) == []
    D = G.graph["environment"].clearance
    assert plan.start.interval[0] == pytest.approx(D)
    assert simulate_plan(plan, robots=100).failures == 0
