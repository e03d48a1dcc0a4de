"""Plan records: DESIGN §1 JSON, round trip, the independent certificate, the plan CLI."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from synth.certify import certify_plan, edge_piece, simulate_plan
from synth.cli.plan import add_parser as add_plan_parser
from synth.cli.plan import format_plan_table
from synth.cli.plan import run as run_plan
from synth.cli.simulate import add_parser as add_simulate_parser
from synth.cli.simulate import is_plan_file
from synth.cli.simulate import run_plan_file as run_simulate_plan
from synth.errors import InvalidQueryError, ModelFileError
from synth.graph import bounce_graph
from synth.model_files import load_environment
from synth.navigate import plan_navigation
from synth.plan import Plan, load_plan


@pytest.fixture(scope="module")
def G2():
    return bounce_graph(load_environment("two_rooms"))


@pytest.fixture(scope="module")
def plans(G2):
    return {
        "fewest": plan_navigation(G2, 0, 16),
        "constant": plan_navigation(G2, 5, 4, objective="constant"),
        "edge": plan_navigation(G2, "e0", "e4", objective="widest"),
        "piece": plan_navigation(G2, (0, 0.0, 100.0), (16, 10.0, 300.0), objective="widest"),
        "infeasible": plan_navigation(G2, 0, 7),
    }


def _signed_area(ring):
    r = np.asarray(ring)
    return 0.5 * float(np.dot(r[:, 0], np.roll(r[:, 1], -1)) - np.dot(np.roll(r[:, 0], -1),
                                                                         r[:, 1]))


def test_design_plan_file_format(plans, G2):
    d = plans["fewest"].to_dict()
    assert d["kind"] == "navigation"
    assert _signed_area(d["environment"]["outer"]) > 0          # stored CCW
    assert d["environment"]["holes"] == []
    part = G2.graph["partition"]
    assert d["start"]["segment"] == 0
    assert d["start"]["endpoints"] == [part.seg_start[0].tolist(), part.seg_end[0].tolist()]
    assert d["start"]["interval"] == [0.0, float(part.seg_length[0])]
    assert d["goal"]["segment"] == 16
    assert [s["from"] for s in d["stages"]] == [0, 18, 9]
    assert [s["to"] for s in d["stages"]] == [18, 9, 16]
    for s in d["stages"]:
        assert s["from_endpoints"] == [part.seg_start[s["from"]].tolist(),
                                       part.seg_end[s["from"]].tolist()]
        assert s["to_endpoints"] == [part.seg_start[s["to"]].tolist(),
                                     part.seg_end[s["to"]].tolist()]
        assert 0 < s["actions"][0] < s["actions"][1] < math.pi
    assert d["constant"] is False and d["status"] == "optimal" and d["certified"] is True
    assert d["objective"] == {"name": "fewest", "value": 3.0}
    narrow = min(b - a for a, b in (s["actions"] for s in d["stages"]))
    assert d["required_accuracy"] == pytest.approx(narrow / 2, abs=0)
    json.dumps(d, allow_nan=False)                             # plain JSON, no NaN


def test_edge_sets_use_segments_and_edge_endpoints(plans, G2):
    d = plans["edge"].to_dict()
    env = G2.graph["environment"]
    part = G2.graph["partition"]
    assert d["start"]["segments"] == part.segments_of_edge(0).tolist()
    assert d["start"]["endpoints"] == [env.edge_start[0].tolist(), env.edge_end[0].tolist()]
    assert d["start"]["interval"] == [0.0, float(env.edge_length[0])]
    assert d["stages"][0]["from_endpoints"] == d["start"]["endpoints"]
    assert d["stages"][-1]["to_endpoints"] == d["goal"]["endpoints"]
    assert d["goal"]["segments"] == part.segments_of_edge(4).tolist()


@pytest.mark.parametrize("key", ["fewest", "constant", "edge", "piece", "infeasible"])
def test_json_round_trip(plans, key, tmp_path):
    plan = plans[key]
    path = tmp_path / f"{key}.json"
    plan.to_json(path)
    back = load_plan(path)
    assert back.to_dict() == plan.to_dict()
    assert back.path == plan.path and back.intervals == plan.intervals
    assert back.required_accuracy == plan.required_accuracy
    assert back.found == plan.found and back.reason == plan.reason
    assert is_plan_file(path)


def test_certificate_accepts_and_rejects(plans):
    for key in ("fewest", "constant", "edge", "piece"):
        assert certify_plan(plans[key]) == []
    d = plans["fewest"].to_dict()

    def broken(change):
        x = json.loads(json.dumps(d))
        change(x)
        return certify_plan(x)

    def widen(x):
        x["stages"][1]["actions"][0] -= 0.2
        narrow = min(b - a for a, b in (s["actions"] for s in x["stages"]))
        x["narrowest_width"], x["required_accuracy"] = narrow, narrow / 2

    assert broken(widen) == ["stage 1: the beam is not safe (a ray of actions "
                             "[2.81, 3.13] misses the target)"]

    def unchain(x):
        x["stages"][0]["to_endpoints"] = x["stages"][2]["to_endpoints"]

    assert any("ends where stage 1 does not start" in f for f in broken(unchain))

    def lie(x):
        x["required_accuracy"] = 0.3

    assert any("required_accuracy" in f for f in broken(lie))

    def not_constant(x):
        x["constant"] = True

    assert broken(not_constant) == ["constant plan uses more than one action interval"]

    def off_boundary(x):
        x["stages"][1]["from_endpoints"] = [[1.0, 1.0], [2.0, 2.0]]

    assert any("does not lie on one edge" in f for f in broken(off_boundary))

    def bad_env(x):
        x["environment"] = {"outer": [[0, 0], [1, 1]]}

    assert broken(bad_env)[0].startswith("environment: cannot rebuild")

    def empty_but_optimal(x):
        x["stages"] = []

    assert broken(empty_but_optimal) == ["status 'optimal' but the plan has no stage"]


def test_certificate_is_frame_independent(plans):
    """Rotating every coordinate of a plan by 90° and scaling it keeps it certified."""
    R = np.array([[0.0, -1.0], [1.0, 0.0]]) * 3.0

    def move(v):
        a = np.asarray(v, dtype=float)
        return (a @ R.T).tolist()

    for key in ("fewest", "edge", "piece"):
        d = json.loads(json.dumps(plans[key].to_dict()))
        d["environment"]["outer"] = move(d["environment"]["outer"])
        for s in (d["start"], d["goal"]):
            s["endpoints"] = move(s["endpoints"])
            s["interval"] = [3.0 * v for v in s["interval"]]
        for s in d["stages"]:
            s["from_endpoints"] = move(s["from_endpoints"])
            s["to_endpoints"] = move(s["to_endpoints"])
        assert certify_plan(d) == []


def test_edge_piece_maps_to_original_edges(G2):
    env = G2.graph["environment"]
    part = G2.graph["partition"]
    for s in range(part.n_segments):
        e, lo, hi = edge_piece(env, (part.seg_start[s], part.seg_end[s]), (0.0, 1.0))
        assert e == part.seg_edge[s]
        assert lo == pytest.approx(part.seg_offset[s], abs=1e-9)
        assert hi == pytest.approx(part.seg_offset[s] + 1.0, abs=1e-9)
    with pytest.raises(InvalidQueryError, match="does not lie on one edge"):
        edge_piece(env, (part.seg_end[0], part.seg_start[0]), (0.0, 1.0))   # reversed


def test_edge_piece_ends_at_a_vertex_exactly():
    # A segment ending at its edge's end vertex, and a piece ending there: the piece's end
    # is the edge's length itself, not the projection's rounding of it (an ulp short put a
    # simulated robot beside the corner instead of in it).
    for name in ("pentagon", "simple_bit", "two_rooms"):
        env = load_environment(name)
        part = bounce_graph(env).graph["partition"]
        for s in range(part.n_segments):
            a, b, ln = part.seg_start[s], part.seg_end[s], float(part.seg_length[s])
            e = int(part.seg_edge[s])
            _, lo, hi = edge_piece(env, (a, b), (0.0, ln))
            if (b == env.edge_end[e]).all():
                assert hi == env.edge_length[e]
            if (a == env.edge_start[e]).all():
                assert lo == 0.0
            assert lo == pytest.approx(part.seg_offset[s], abs=1e-9)


@pytest.mark.parametrize("name", ["pentagon", "simple_bit", "two_rooms"])
def test_plans_from_a_corner_simulate_from_the_corner(name):
    # A start point at an edge's end is a corner of the polygon; the robots start in it,
    # leave into the free wedge and reach the goal. Before the corner was placed exactly,
    # some robots started an ulp outside it and touched the next edge at once (4 of 40
    # plans on the pentagon, 3 of 50 on simple_bit, 2 of 210 on two_rooms failed).
    env = load_environment(name)
    G = bounce_graph(env)
    found = 0
    for k in range(env.n_edges):
        L = float(env.edge_length[k])
        for pos in (0.0, L):
            for g in range(env.n_edges):
                if g == k:
                    continue
                plan = plan_navigation(G, f"e{k}:{pos!r}:{pos!r}", f"e{g}", max_bounces=4)
                if not plan.found:
                    continue
                found += 1
                sim = simulate_plan(plan, robots=20, seed=0)
                assert sim.failures == 0, (k, pos, g, plan.intervals)
    assert found >= 40


def test_load_plan_errors(tmp_path, plans):
    with pytest.raises(ModelFileError, match="cannot read plan"):
        load_plan(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{\"kind\": ")
    with pytest.raises(ModelFileError, match="malformed JSON at line 1"):
        load_plan(bad)
    d = plans["fewest"].to_dict()
    for key, value, msg in [("stages", None, "missing key 'stages'"),
                            ("status", "great", "unknown status 'great'"),
                            ("kind", "localization", "not a stage plan")]:
        x = dict(d)
        if value is None:
            del x[key]
        else:
            x[key] = value
        bad.write_text(json.dumps(x))
        with pytest.raises(ModelFileError, match=msg):
            load_plan(bad)
    x = json.loads(json.dumps(d))
    x["stages"][0]["actions"] = "wide"
    with pytest.raises(ModelFileError, match="stage 0.actions must be a pair"):
        Plan.from_dict(x)


def test_simulate_plan_requires_stages(plans):
    with pytest.raises(InvalidQueryError, match="no stage to simulate"):
        simulate_plan(plans["infeasible"], robots=10)


# --------------------------------------------------------------------------- CLI functions
def _parser():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    add_plan_parser(sub)
    add_simulate_parser(sub)
    return ap


def test_cli_plan_default_is_the_papers_query(capsys, tmp_path):
    out = tmp_path / "p.json"
    args = _parser().parse_args(["plan", "--json", str(out)])
    assert run_plan(args) == 0
    text = capsys.readouterr().out
    first = text.splitlines()[0]
    assert "fewest plan on two_rooms: 0 -> 16" in first and "widest plan" in first
    # The paper's query: the widest interval of stage 2 is [3.0073, pi] (0.1343 rad) cut by
    # the default grazing margin 0.01 to 0.1243 rad, so eps = 0.0622 rad.
    assert "accuracy eps = 0.0622 rad" in text
    assert "    1     0   18  [0.3906, 0.6435]  0.2529" in text
    for name in ("fewest", "widest"):
        back = load_plan(tmp_path / f"p.{name}.json")
        assert back.objective == name and back.certified


def test_cli_plan_sets_objectives_and_infeasible(capsys, tmp_path):
    ap = _parser()
    args = ap.parse_args(["plan", "two_rooms", "--start", "5", "--goal", "4",
                          "--objective", "constant", "--json", str(tmp_path / "c.json")])
    assert run_plan(args) == 0
    text = capsys.readouterr().out
    assert "constant plan on two_rooms: 5 -> 4  [optimal]" in text
    assert "[0.0363, 0.1767]" in text
    args = ap.parse_args(["plan", "two_rooms", "--start", "0:0:100", "--goal", "e2",
                          "--objective", "widest", "--max-bounces", "2"])
    run_plan(args)
    assert "0:0:100 -> e2" in capsys.readouterr().out
    args = ap.parse_args(["plan", "two_rooms", "--start", "0", "--goal", "7"])
    assert run_plan(args) == 1
    assert "no strategy: no safe stage from a whole segment lands inside G" in (
        capsys.readouterr().out)
    with pytest.raises(InvalidQueryError, match="give both --start SET and --goal SET"):
        run_plan(ap.parse_args(["plan", "square", "--start", "0"]))
    with pytest.raises(InvalidQueryError, match="boundary set 'x1'"):
        run_plan(ap.parse_args(["plan", "square", "--start", "x1", "--goal", "2"]))


def test_cli_simulate_plan(capsys, tmp_path, plans):
    path = tmp_path / "c.json"
    plans["constant"].to_json(path)
    fig = tmp_path / "c.png"
    args = _parser().parse_args(["simulate", str(path), "--robots", "3000", "--seed",
                                 "2", "--plot", str(fig)])
    assert run_simulate_plan(args) == 0
    text = capsys.readouterr().out
    assert "certificate: ok" in text
    assert "robots 3000, seed 2: reached goal 3000 (100.00%)" in text
    assert fig.stat().st_size > 0
    # dispatched from ``synth simulate PLAN.json``: the file arrives as args.model
    ns = argparse.Namespace(model=str(path), robots=500, seed=1, plot=None)
    assert run_simulate_plan(ns) == 0
    plans["infeasible"].to_json(path)
    with pytest.raises(InvalidQueryError, match="the plan has no stage"):
        run_simulate_plan(ns)
    assert not is_plan_file(tmp_path / "nothing.json")


def test_format_plan_table(plans):
    t = format_plan_table(plans["fewest"]).splitlines()
    assert t[0] == "fewest plan on two_rooms: 0 -> 16  [optimal]"
    assert t[2] == "stage  from   to  interval (rad)    width"
    # head, bounces, header, 3 stages, 2 summary lines, then one line per warning
    assert len(t) == 3 + 3 + 2 + len(plans["fewest"].warnings)
    assert all(line.startswith("warning: ") for line in t[8:])
    e = format_plan_table(plans["edge"])
    assert "e0 -> e4" in e.splitlines()[0]
    inf = format_plan_table(plans["infeasible"]).splitlines()
    assert inf[0].endswith("[infeasible]")
    assert inf[1] == "  no strategy: no safe stage from a whole segment lands inside G"


def test_plans_that_graze_a_wall_or_need_absurd_accuracy_say_so():
    from synth.graph import bounce_graph
    from synth.model_files import load_environment
    from synth.navigate import plan_navigation
    from synth.status import accuracy_warnings

    G = bounce_graph(load_environment("two_rooms"))
    plan = plan_navigation(G, 0, 16, objective="widest", min_incidence=0.0)
    # stage 2's safe interval reaches heading pi (rounded inward by 1e-6 only): it grazes
    assert plan.intervals[1][1] > math.pi - 1e-4
    assert [w.split(" leaves")[0] for w in plan.warnings] == ["stage 2"]
    assert plan.to_dict()["warnings"] == list(plan.warnings)
    assert accuracy_warnings(5e-5, 1e-4)[0].startswith("needs turning accuracy 5e-05 rad")
    assert accuracy_warnings(0.1, 1e-4, [(0.2, 0.4)]) == ()
