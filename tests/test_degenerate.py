"""Features below the resolved size (issue 16): refused at load with one line, and above it
analysed correctly; the certificate never passes a plan the simulator fails.

The four files in ``tests/data/regressions`` are fuzz findings: holes within 1e-7 to 2e-7 of
the outer ring (about 1e-9 of the environment's size), where synth once reported unsafe arcs
and certified plans on them, and missed others.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from oracles import REFUSAL, smallest_feature, unsafe_arcs

import synth.environment as environment
from synth.certify import certify_plan, simulate_plan
from synth.cli import main
from synth.environment import Environment
from synth.errors import InvalidEnvironmentError
from synth.funnel import plan_funnel
from synth.graph import bounce_graph, safe_graph
from synth.model_files import load_environment
from synth.navigate import plan_navigation
from synth.tolerance import Tolerances

DATA = Path(__file__).parent / "data" / "regressions"
FILES = sorted(DATA.glob("*.json"))


def _closest_hole_vertex(path: Path) -> tuple[float, set[int], set[int]]:
    """Gap between hole 0 and the outer ring as given, and the input vertex / edge indices
    attaining it (within 1e-12): brute force on the file's own numbering."""
    d = json.loads(path.read_text())
    outer, hole = np.array(d["outer"]), np.array(d["holes"][0])
    a, b = outer, np.roll(outer, -1, axis=0)
    dist = np.empty((len(hole), len(outer)))
    for v, p in enumerate(hole):
        t = np.clip(((p - a) * (b - a)).sum(1) / ((b - a) ** 2).sum(1), 0, 1)
        dist[v] = np.hypot(*(p - (a + t[:, None] * (b - a))).T)
    gap = float(dist.min())
    close = np.argwhere(dist <= gap + 1e-12)
    return gap, {int(v) for v, _ in close}, {int(e) for _, e in close}


def test_the_four_fixtures_are_present():
    assert [p.name for p in FILES] == ["hole_gap_1e-9.json", "near_touch_100010.json",
                                       "near_touch_100434.json", "near_touch_100538.json"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_regression_file_is_refused_naming_the_feature(path):
    gap, verts, edges = _closest_hole_vertex(path)
    with pytest.raises(InvalidEnvironmentError) as info:
        load_environment(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: hole 0 is too close to the outer ring (hole 0 vertex ")
    named_v = int(msg.split("hole 0 vertex ")[1].split()[0])
    named_e = int(msg.split("outer ring edge ")[1].split(")")[0])
    assert named_v in verts and named_e in edges
    assert f"gap {gap:.3g};" in msg
    env_scale = float(np.ptp(np.concatenate([np.array(json.loads(path.read_text())["outer"])]),
                             axis=0).max())
    limit = Tolerances(scale=env_scale).feature
    assert f"{REFUSAL} {limit:.3g} " in msg
    assert gap < limit


@pytest.mark.parametrize("argv", [
    ["plan", "near_touch_100010.json", "--start", "13", "--goal", "1", "--objective",
     "widest", "--max-bounces", "1"],
    ["plan", "hole_gap_1e-9.json", "--start", "8", "--goal", "16", "--objective", "funnel"],
])
def test_cli_refuses_with_one_line(capsys, argv):
    argv = [argv[0], str(DATA / argv[1]), *argv[2:]]
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2
    assert err.startswith("synth: error: ") and err.count("\n") == 1
    assert "is too close to the outer ring" in err and REFUSAL in err


@pytest.fixture
def unchecked(monkeypatch):
    """Load environments without the feature check: what synth did before issue 16, to show
    that the certificate and the queries hold up on their own."""
    monkeypatch.setattr(environment, "check_features", lambda *a, **k: None)


def test_certificate_rejects_the_issue_plan_by_itself(unchecked):
    env = load_environment(DATA / "near_touch_100010.json")
    plan = plan_navigation(bounce_graph(env), 13, 1, objective="widest", max_bounces=1)
    d = plan.to_dict()
    assert certify_plan(d) != [] or not plan.found
    if plan.found:
        assert simulate_plan(d, robots=2000, seed=1).failures > 0


@pytest.mark.parametrize("name", ["near_touch_100010", "hole_gap_1e-9"])
def test_certified_plans_never_fail_in_simulation(unchecked, name):
    """Below the limit the graph is wrong, but a plan that certifies must still be safe."""
    env = load_environment(DATA / f"{name}.json")
    G = bounce_graph(env)
    m = G.number_of_nodes()
    certified = 0
    for s in range(m):
        for g in range(m):
            if s == g:
                continue
            p = plan_navigation(G, s, g, objective="widest", max_bounces=2)
            if p.found and certify_plan(p) == []:
                certified += 1
                assert simulate_plan(p, robots=300, seed=s * m + g).failures == 0, (s, g)
    assert certified > 50


def test_funnel_to_an_unreachable_goal_is_an_answer(unchecked, capsys):
    env = load_environment(DATA / "hole_gap_1e-9.json")
    r = plan_funnel(bounce_graph(env), 8, 16)
    assert not r.found and r.reason
    code = main(["plan", str(DATA / "hole_gap_1e-9.json"), "--start", "8", "--goal", "16",
                 "--objective", "funnel"])
    out, err = capsys.readouterr()
    assert code == 1 and "Traceback" not in err and "infeasible" in out


def _hole_gap(gap: float) -> Environment:
    return Environment([[0, 0], [100, 0], [100, 100], [0, 100]],
                       holes=[[[40, gap], [60, gap], [50, 30]]])


@pytest.mark.parametrize("rel", [3e-6, 1e-5])
def test_just_above_the_limit_every_arc_is_safe_and_the_gap_is_seen(rel):
    env = _hole_gap(rel * 100)
    G = bounce_graph(env)
    checked, bad = unsafe_arcs(env, G)
    assert checked > 80 and bad == []
    part = G.graph["partition"]
    under = [k for k in range(part.n_segments) if part.seg_edge[k] == 6]  # the hole's floor
    S = safe_graph(G)
    assert under and all(S.in_degree(k) > 0 for k in under)
    for s in range(part.n_segments):
        for g in under:
            if s != g:
                p = plan_navigation(G, s, g, objective="widest", max_bounces=2)
                if p.found:
                    assert certify_plan(p) == []
                    assert simulate_plan(p, robots=300, seed=s).failures == 0
    r = plan_funnel(G, 8, under[0])
    assert r.status is not None  # answered, feasible or not


def test_limit_is_relative_to_the_size():
    tol = Tolerances(scale=200.0)
    assert tol.feature == pytest.approx(200.0 * tol.feature_rel)
    assert tol.certify < tol.feature / 1000
    # A hole 1.1 and 0.9 limits from the floor, and the same at another scale.
    for scale in (1.0, 1e4):
        ring = np.array([[0, 0], [100, 0], [100, 100], [0, 100]]) * scale / 100
        lim = Tolerances(scale=scale).feature
        Environment(ring, holes=[[[40 * scale / 100, 1.1 * lim], [60 * scale / 100, 1.1 * lim],
                                  [50 * scale / 100, 30 * scale / 100]]])
        with pytest.raises(InvalidEnvironmentError, match="hole 0 is too close"):
            Environment(ring, holes=[[[40 * scale / 100, 0.9 * lim],
                                      [60 * scale / 100, 0.9 * lim],
                                      [50 * scale / 100, 30 * scale / 100]]])


def test_refusal_names_features_in_the_given_numbering():
    lim = Tolerances(scale=100.0).feature
    # Clockwise input with a repeated vertex (both normalised away inside synth): the short
    # edge runs from given vertex 3 to given vertex 4.
    ring = [[0, 0], [0, 100], [100, 100], [100, 100], [100, 50 + lim / 2], [100, 50], [100, 0]]
    with pytest.raises(InvalidEnvironmentError) as info:
        Environment(ring)
    assert str(info.value).startswith(f"outer ring edge 4 is too short: length {lim / 2:.3g};")
    # A spike whose tip vertex 2 nearly touches edge 4 of the same ring (given numbering).
    spike = [[0, 0], [100, 0], [50, 50], [50 + lim, 100], [0, 100], [50 - lim / 3, 50.0]]
    with pytest.raises(InvalidEnvironmentError) as info:
        Environment(spike)
    msg = str(info.value)
    assert "is too close to outer ring edge" in msg and "distance" in msg
    # Two holes: the later one is named against the earlier one.
    with pytest.raises(InvalidEnvironmentError, match=r"^hole 1 is too close to hole 0 "):
        Environment([[0, 0], [100, 0], [100, 100], [0, 100]],
                    holes=[[[10, 10], [40, 10], [40, 40]],
                           [[40 + lim / 4, 10], [70, 10], [70, 40], [40 + lim / 4, 40]]])


@pytest.mark.parametrize("seed", range(8))
def test_refusal_agrees_with_brute_force(seed, monkeypatch):
    """Refused exactly when the independent O(n^2) measure is below the limit."""
    rng = np.random.default_rng(seed)
    n = 12
    ang = np.sort(rng.uniform(0, 2 * math.pi, n))
    r = rng.uniform(50, 100, n)
    ring = np.c_[r * np.cos(ang), r * np.sin(ang)]
    # Pull one vertex towards its neighbour, to within 10^u of the size, u around the limit.
    k = int(rng.integers(n))
    d = ring[(k + 1) % n] - ring[k]
    ring[k] = ring[(k + 1) % n] - d / np.hypot(*d) * 10 ** rng.uniform(-7.5, -4.5) * 200
    try:
        Environment(ring)
        refused = False
    except InvalidEnvironmentError as exc:
        refused = True
        assert REFUSAL in str(exc)
    with monkeypatch.context() as mp:
        mp.setattr(environment, "check_features", lambda *a, **k: None)
        env = Environment(ring)
    small, lim = smallest_feature(env), env.tolerances.feature
    if abs(small - lim) > 1e-9 * lim:
        assert refused == (small < lim), (small, lim)


#: Micro-edge fuzz findings (tests/test_fuzz.py, session 25): a segment of about a micrometre
#: at the end of an edge, next to the micro edge it shares a vertex with, and an arc from it
#: into that edge whose interval reaches to pi less the rounding margin.
MICRO_EDGE_FINDINGS = [
    [[46.48019470633264, 80.50605877706208], [-45.878346283070606, 79.50215536379207],
     [-45.90045284808924, 79.50191642331018], [-64.7122026549368, 3.666295012940233e-14],
     [-47.39329656854302, -82.08759759489614], [43.459831746019525, -75.27463667250078],
     [60.0, -1.469576158976824e-14]],
    [[41.60473508203455, 72.06151499752713], [-48.5147875938515, 84.03007703096308],
     [-76.11793855243354, 4.31249141677591e-14], [-31.60227477512895, -54.736745545275596],
     [30.691335553271266, -53.27850031060984], [30.759436484084212, -53.276906802621745],
     [83.20947016406909, -2.038044225903488e-14]],
    [[21.920461461983713, 55.85242491865225], [-54.03951452610498, 26.040330981365706],
     [-54.05813207414514, 26.033024347053495], [-43.983112309789576, -40.81036426625517],
     [21.920461461983674, -55.85242491865227], [60.0, -1.469576158976824e-14]],
]


@pytest.mark.parametrize("k", range(len(MICRO_EDGE_FINDINGS)))
def test_micro_edge_findings_land_on_their_targets(k):
    """The arcs the micro-edge fuzz flagged: every sampled ray at least a length tolerance
    from the source's ends lands on the target (the oracle's rays from 1e-9 of a micrometre
    piece away from the shared corner, a micro-radian off the wall, passed that vertex
    within an ulp and missed both edges: false alarms, not unsafe arcs)."""
    env = Environment(MICRO_EDGE_FINDINGS[k])
    G = bounce_graph(env, workers=1)
    part = G.graph["partition"]
    grazing = [(i, j) for i, j, d in G.edges(data=True)
               if part.seg_length[i] < 1e3 * env.tolerance
               and any(hi > math.pi - 2 * env.tolerances.rounding for _, hi in d["intervals"])]
    assert grazing                      # the kind of arc the fuzz flagged is there
    checked, bad = unsafe_arcs(env, G)
    assert checked > 10 and not bad
