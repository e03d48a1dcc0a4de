"""The pipeline commands: analyze, plan, simulate PLAN.json, patrol (in-process)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from synth.cli import main


def _run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _first_hit(rings, origin, direction):
    """Plain-numpy ray cast against every ring edge (no synth code): (ring, edge, t)."""
    best = (None, None, math.inf)
    for g, ring in enumerate(rings):
        a = np.asarray(ring, dtype=float)
        b = np.roll(a, -1, axis=0)
        d = b - a
        den = direction[0] * d[:, 1] - direction[1] * d[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a[:, 0] - origin[0]) * d[:, 1] - (a[:, 1] - origin[1]) * d[:, 0]) / den
            u = ((a[:, 0] - origin[0]) * direction[1] - (a[:, 1] - origin[1]) * direction[0]) / den
        ok = (np.abs(den) > 1e-15) & (t > 1e-9) & (u >= 0) & (u <= 1)
        if ok.any():
            k = int(np.argmin(np.where(ok, t, np.inf)))
            if t[k] < best[2]:
                best = (g, k, float(t[k]))
    return best


def test_analyze_json_is_self_contained(tmp_path, capsys):
    out = tmp_path / "g.json"
    rc, text, _ = _run(capsys, "analyze", "two_rooms", "--json", str(out))
    assert rc == 0
    assert "segments of P'        27" in text and "safe arcs" in text and "time arcs" in text
    rep = json.loads(out.read_text())
    assert rep["summary"]["segments"] == 27 and rep["summary"]["unreachable"] == [7, 14]
    segs = {s["id"]: s for s in rep["segments"]}
    rings = [rep["environment"]["outer"], *rep["environment"]["holes"]]
    # Check a few arcs' intervals from the file alone: rays from across the source segment at
    # headings across the interval must hit the target segment's stretch of boundary first.
    checked = 0
    for arc in rep["arcs"]:
        if not arc["intervals"] or checked >= 12:
            continue
        src, dst = segs[arc["from"]], segs[arc["to"]]
        a, b = np.array(src["start"]), np.array(src["end"])
        t = (b - a) / np.linalg.norm(b - a)
        n = np.array([-t[1], t[0]])
        p0, p1 = np.array(dst["start"]), np.array(dst["end"])
        lo, hi = arc["intervals"][0]
        for x in np.linspace(0.02, 0.98, 7):
            for th in np.linspace(lo, hi, 5):
                o = a + x * (b - a)
                d = math.cos(th) * t + math.sin(th) * n
                _, _, tt = _first_hit(rings, o, d)
                q = o + tt * d
                # q lies on the target segment
                v = p1 - p0
                s = np.dot(q - p0, v) / np.dot(v, v)
                assert -1e-9 <= s <= 1 + 1e-9
                assert abs(v[0] * (q - p0)[1] - v[1] * (q - p0)[0]) <= 1e-6 * np.dot(v, v)
        checked += 1
    assert checked == 12
    assert {"side", "psi"} <= set(rep["arcs"][0])


def test_analyze_plot(tmp_path, capsys):
    out = tmp_path / "g.png"
    rc, text, _ = _run(capsys, "analyze", "simple_bit", "--plot", str(out))
    assert rc == 0 and out.stat().st_size > 10_000


def test_plan_default_is_the_papers_query(capsys):
    rc, text, _ = _run(capsys, "plan")
    assert rc == 0
    assert "fewest plan on two_rooms: 0 -> 16" in text and "widest plan on two_rooms" in text
    assert "accuracy eps" in text and "certified: yes" in text


def test_plan_file_round_trip_through_simulate(tmp_path, capsys):
    out = tmp_path / "p.json"
    rc, _, _ = _run(capsys, "plan", "two_rooms", "--start", "5", "--goal", "4", "--objective",
                    "constant", "--json", str(out))
    assert rc == 0
    plan = json.loads(out.read_text())
    assert plan["kind"] == "navigation" and plan["constant"] is True
    lo, hi = plan["stages"][0]["actions"]
    assert lo == pytest.approx(0.0363, abs=1e-4) and hi == pytest.approx(0.1767, abs=1e-4)
    summary = tmp_path / "sim.json"
    rc, text, _ = _run(capsys, "simulate", str(out), "--robots", "3000", "--seed", "3",
                       "--json", str(summary))
    assert rc == 0 and "failures 0" in text and "reached goal 3000" in text
    rec = json.loads(summary.read_text())
    assert rec["reached_goal"] == 3000 and rec["failures"] == 0 and rec["certificate"] == []


def test_plan_infeasible_is_an_answer(capsys):
    rc, text, err = _run(capsys, "plan", "two_rooms", "--start", "0", "--goal", "16",
                         "--max-bounces", "2")
    assert rc == 1 and "no strategy" in text and err == ""


@pytest.mark.parametrize("argv, needle", [
    (["plan", "two_rooms", "--start", "99", "--goal", "1"], "segment 99 does not exist"),
    (["plan", "two_rooms", "--start", "0", "--goal", "1:500:900"],
     "[500, 900] is not an interval inside segment 1"),
    (["plan", "nosuchmodel", "--start", "0", "--goal", "1"], "unknown model"),
    (["simulate", "square", "--rule", "fixed", "--theta", "4", "--start", "0:1",
      "--bounces", "3"], "not in (0, pi)"),
    (["simulate", "square", "--start", "0:1", "--bounces", "3"], "--rule is required"),
    (["patrol", "square", "--edges", "0,1,9"], "edge 9 does not exist"),
    (["patrol", "square", "--edges", "0,1,2,3", "--rho", "1.5"], "not in (0, 1)"),
    (["analyze", "square", "--plot", "x.gif"], "suffix"),  # .pdf is accepted since issue 14
])
def test_bad_input_is_one_line_exit_2(capsys, argv, needle):
    rc, out, err = _run(capsys, *argv)
    assert rc == 2, (rc, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("synth: error:"), err
    assert needle in lines[0]


def test_patrol_command(tmp_path, capsys):
    out = tmp_path / "patrol.json"
    fig = tmp_path / "patrol.png"
    rc, text, _ = _run(capsys, "patrol", "pentagon", "--edges", "0,1,2,3,4", "--json",
                       str(out), "--plot", str(fig))
    assert rc == 0 and "optimal" in text
    plan = json.loads(out.read_text())
    assert plan["kind"] == "patrol" and plan["certified"] is True
    assert plan["stages"][-1]["to"] == plan["stages"][0]["from"]
    # The certificate is independent of the planner: widen one stage and it fails.
    from synth.certify import certify_plan

    assert certify_plan(plan) == []
    lo, hi = plan["stages"][1]["actions"]
    plan["stages"][1]["actions"] = [lo, min(hi + 0.5, 3.1)]
    assert any("not safe" in f for f in certify_plan(plan))
    assert "cycle" in plan and fig.stat().st_size > 10_000
    rc, text, _ = _run(capsys, "patrol", "office", "--edges", "2,3,4,5,6")
    assert rc == 1 and "infeasible" in text and "no safe bounce from edge 6 to edge 2" in text


def test_generate_writes_model_and_figure(tmp_path, capsys):
    out, fig = tmp_path / "w.json", tmp_path / "w.svg"
    rc, text, _ = _run(capsys, "generate", "worst-case", "--t", "3", "--out", str(out),
                       "--plot", str(fig))
    assert rc == 0 and "14 vertices, 6 reflex" in text
    assert json.loads(out.read_text())["outer"] and fig.read_text().startswith("<?xml")


def test_plan_and_localize_plots(tmp_path, capsys):
    # Every --plot goes through synth.plot by name: each drawing function must exist and draw.
    fig = tmp_path / "plans.png"
    rc, text, _ = _run(capsys, "plan", "square", "--start", "0", "--goal", "2", "--objective",
                       "fewest", "--objective", "constant", "--plot", str(fig))
    assert rc == 0 and f"wrote {fig}" in text and fig.stat().st_size > 10_000
    fig = tmp_path / "loc.svg"
    rc, text, _ = _run(capsys, "localize", "square", "--epsilon", "1", "--start", "e0",
                       "--plot", str(fig))
    assert rc == 0 and f"wrote {fig}" in text and b"<svg" in fig.read_bytes()[:2000]


@pytest.mark.parametrize("rule", ["fixed", "specular"])
def test_an_infeasible_patrol_still_writes_its_figure(tmp_path, capsys, rule):
    # --plot on a request with no answer draws the request and says "no strategy" (it used
    # to write nothing and say nothing).
    fig = tmp_path / "patrol.png"
    rc, text, _ = _run(capsys, "patrol", "two_rooms", "--edges", "0,6", "--rule", rule,
                       "--plot", str(fig))
    assert rc == 1 and f"wrote {fig}" in text and fig.stat().st_size > 10_000


def test_figures_of_unanswered_queries_say_no_strategy_and_why():
    import matplotlib.pyplot as plt

    from synth.graph import bounce_graph
    from synth.localization import localize
    from synth.model_files import load_environment
    from synth.navigate import plan_navigation
    from synth.patrol import plan_patrol
    from synth.plot import plot_localization, plot_patrol, plot_plans

    env = load_environment("two_rooms")
    G = bounce_graph(env)
    res = plan_patrol(G, edges=[0, 6])
    assert not res.found
    title = plot_patrol(G, res).get_title()
    assert title.startswith("two_rooms: patrol of edges e0, e6: no strategy\n")
    assert "no safe bounce from edge 0 to edge 6" in res.reason
    assert title.splitlines()[1] == res.reason[:len(title.splitlines()[1]) - 4] + " ..."
    plan = plan_navigation(G, 0, 16, objective="fewest", max_bounces=1)
    assert not plan.found
    title = plot_plans([plan]).get_title()
    assert plan.reason.startswith("no strategy: goal not within 1 bounces")
    assert title == f"fewest: 0 -> 16: no strategy\n{plan.reason[len('no strategy: '):]}"
    square = load_environment("square")
    loc = localize(square, [(0, 0.0, 100.0)], epsilon=1.0, max_bounces=1)
    assert not loc.found and plot_localization(square, loc).get_title().startswith(
        "square: localisation to 1: no strategy (infeasible)\nnot a proof: ")
    loc = localize(square, [(0, 0.0, 100.0)], epsilon=1.0)
    assert plot_localization(loc.environment, loc).get_title() == (
        f"square: localised to {len(loc.final)} piece(s) of at most 1 after "
        f"{loc.bounces} bounces")
    plt.close("all")


def test_plan_objectives_come_from_the_library():
    from synth.cli.plan import FUNNEL_ALIASES, PLAN_OBJECTIVES
    from synth.funnel import FUNNEL_OBJECTIVES
    from synth.navigate import OBJECTIVES

    assert PLAN_OBJECTIVES[:len(OBJECTIVES)] == OBJECTIVES
    assert sorted(FUNNEL_ALIASES.values()) == sorted(FUNNEL_OBJECTIVES)
    assert FUNNEL_ALIASES == {"funnel": "widest", "funnel-localize": "localize"}


def test_patrol_min_incidence_bounds_every_stage(tmp_path):
    import json

    from synth.cli import main

    out = tmp_path / "p.json"
    assert main(["patrol", "square", "--edges", "0,1,2,3", "--min-incidence", "0.1",
                 "--json", str(out), "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["certified"] and all(0.1 - 1e-9 <= s["actions"][0] < s["actions"][1]
                                  <= math.pi - 0.1 + 1e-9 for s in d["stages"])


@pytest.mark.parametrize("argv,msg", [
    (["plan", "two_rooms", "--start", "0", "--goal", "16", "--min-incidence", "2"],
     "--min-incidence: 2 is not an angle in [0, 1.571) radians"),
    (["patrol", "square", "--edges", "0,1,2,3", "--min-incidence", "0"],
     "--min-incidence: 0 is not an angle in (0, 0.5) radians"),
])
def test_min_incidence_out_of_range_is_refused_before_any_work(argv, msg, capsys, monkeypatch):
    import synth.cli.patrol as patrol_cli
    import synth.cli.plan as plan_cli
    from synth.cli import main

    built = []
    for mod in (plan_cli, patrol_cli):
        monkeypatch.setattr(mod, "graph_for", lambda env, args: built.append(1))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1 and built == []
