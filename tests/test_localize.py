"""Localisation (paper §6.2, Prop. 4, Cor. 4; §8.4): guarantees by set propagation, checked by
simulation (synth.simulate shares nothing with the propagation) and closed forms. Sequenced
strategies end in a single piece; constant ones (``constant=True``) in one piece per edge of a
limit cycle."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from synth.certify import certify_localization, coalesce_pieces, propagate_localization
from synth.cli.localize import add_parser as add_localize_parser
from synth.cli.localize import run as run_localize
from synth.cli.plan import funnel_plan
from synth.cycles import laps_to_epsilon
from synth.errors import InvalidQueryError
from synth.graph import bounce_graph
from synth.localization import Localization, localize, rotations
from synth.model_files import load_environment
from synth.safety import propagate_pieces, whole_boundary
from synth.simulate import run_schedule


def _simulate_whole_boundary(env, actions, bounces, robots, seed):
    """Robots uniform on the whole boundary; returns (edges, positions) of shape (M, K+1)."""
    rng = np.random.default_rng(seed)
    per = rng.multinomial(robots, env.edge_length / env.edge_length.sum())
    E, P = [], []
    for e, m in enumerate(per.tolist()):
        if m == 0:
            continue
        r = run_schedule(env, start_edge=e, start_positions=(0.0, float(env.edge_length[e])),
                         intervals=[actions] * bounces, robots=m, seed=seed + e)
        E.append(r.edges)
        P.append(r.positions)
    return np.concatenate(E), np.concatenate(P)


def _simulate_schedule(env, start, intervals, robots, seed):
    """Robots uniform on the start pieces, a fresh uniform draw from each bounce's interval;
    returns (edge, position) of every robot's last contact (dead robots: edge -1)."""
    rng = np.random.default_rng(seed)
    lengths = np.array([b - a for _, a, b in start])
    per = rng.multinomial(robots, lengths / lengths.sum())
    E, P = [], []
    for k, ((e, a, b), m) in enumerate(zip(start, per.tolist(), strict=True)):
        if m == 0:
            continue
        r = run_schedule(env, start_edge=e, start_positions=(a, b), intervals=list(intervals),
                         robots=m, seed=seed + k)
        E.append(np.where(r.alive, r.edges[:, -1], -1))
        P.append(r.positions[:, -1])
    return np.concatenate(E), np.concatenate(P)


def _inside(env, edges, pos, pieces):
    tol = 1e-6 * env.scale
    inside = np.zeros(len(edges), dtype=bool)
    for e, a, b in pieces:
        inside |= (edges == e) & (pos >= a - tol) & (pos <= b + tol)
    return inside


def _clusters_ok(edges, pos, eps):
    """Every gap-separated cluster of positions on every edge spans at most eps."""
    for e in np.unique(edges):
        x = np.sort(pos[edges == e])
        cut = np.nonzero(np.diff(x) > eps)[0]
        for part in np.split(x, cut + 1):
            if part[-1] - part[0] > eps:
                return False
    return True


@pytest.mark.parametrize("name", ["square", "pentagon", "heptagon", "two_rooms"])
def test_constant_localisation_guarantee_holds_in_simulation(name):
    env = load_environment(name)
    eps = 0.01 * env.scale
    loc = localize(env, epsilon=eps, constant=True)
    assert loc.status == "feasible" and loc.found and loc.constant
    assert all(b - a <= eps for _, a, b in loc.final)
    N = loc.bounces
    edges, pos = _simulate_whole_boundary(env, loc.actions, N + loc.lap, 10_000, seed=7)
    tol = 1e-6 * env.scale
    inside = np.zeros(len(edges), dtype=bool)
    for e, a, b in loc.final:
        inside |= (edges[:, N] == e) & (pos[:, N] >= a - tol) & (pos[:, N] <= b + tol)
    assert inside.all(), f"{(~inside).sum()} robots outside the guaranteed pieces"
    k_emp = next(k for k in range(N + 1) if _clusters_ok(edges[:, k], pos[:, k], eps))
    print(name, "actions", loc.actions, "worst case", N, "simulated", k_emp, "lap", loc.lap)
    assert N - loc.lap <= k_emp <= N


def test_deterministic_square_matches_closed_form_and_corollary_4():
    """Square, θ = 0.6 at every corner: each bounce scales an interval by tan θ (Lemma 2,
    sin θ / sin(θ + π/2)); Corollary 4's lap count bounds the bounces from above."""
    env = load_environment("square")
    theta, eps = 0.6, 1.0
    loc = localize(env, [(0, 0.0, 100.0)], epsilon=eps, centres=(theta,), widths=(1e-9,),
                   margin=1.0, constant=True, refine=False)
    expected = math.ceil(math.log(eps / 100.0) / math.log(math.tan(theta)))
    assert loc.bounces == expected == 13
    lap_c = math.tan(theta) ** 4
    assert 4 * laps_to_epsilon(lap_c, 100.0, eps) >= loc.bounces
    assert laps_to_epsilon(0.5, 100.0, 1.0) == math.ceil(math.log(1 / 200) / math.log(0.5))
    got = propagate_pieces(env, [(0, 0.0, 100.0)], theta, theta)
    assert got[0][0] == 1 and got[0][2] == pytest.approx(100 * math.tan(theta), abs=1e-5)


@pytest.mark.parametrize("name", ["square", "pentagon"])
def test_whole_boundary_in_a_regular_polygon_ends_in_one_piece_per_edge(name):
    """Why a whole-boundary start ends in several pieces, not one interval: every bounce rule
    is defined relative to the contact edge, so a rotation that maps a regular polygon to
    itself maps the set of possible positions to itself, at every bounce and under every
    strategy. A single interval shorter than an edge is never rotation invariant, so from the
    whole boundary no strategy localises to one interval; the best possible answer is one
    piece per edge, each a rotation of the others. Set propagation keeps that symmetry."""
    env = load_environment(name)
    n = env.n_edges
    loc = localize(env, epsilon=2.0, constant=True)
    assert loc.found
    assert sorted(e for e, _, _ in loc.final) == list(range(n))
    lo = np.array([p[1] for p in loc.final])
    hi = np.array([p[2] for p in loc.final])
    tol = 1e-6 * env.scale
    assert np.ptp(lo) <= tol and np.ptp(hi) <= tol
    assert (hi - lo).max() <= 2.0
    # A one-edge start has no such symmetry to keep: it ends in a single piece.
    one = localize(env, [(0, 0.0, float(env.edge_length[0]))], epsilon=2.0, constant=True)
    assert one.found and len(one.final) == 1


def test_start_piece_and_errors():
    env = load_environment("pentagon")
    loc = localize(env, [(2, 10.0, 60.0)], epsilon=2.0, constant=True)
    assert loc.found and loc.widths[0] == pytest.approx(50.0)
    with pytest.raises(InvalidQueryError):
        localize(env, epsilon=0.0)
    with pytest.raises(InvalidQueryError):
        localize(env, [(2, 10.0, 1e6)], epsilon=1.0)
    with pytest.raises(InvalidQueryError):
        laps_to_epsilon(1.5, 1.0, 1.0)


def test_cli_localize_writes_json(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="synth")
    add_localize_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "loc.json"
    args = parser.parse_args(["localize", "square", "--epsilon", "1", "--start", "e0",
                              "--json", str(out)])
    assert run_localize(args) == 0
    data = json.loads(out.read_text())
    assert data["kind"] == "localization" and data["certified"]
    assert all(p["interval"][1] - p["interval"][0] <= 1.0 for p in data["final"])
    assert "worst case" in capsys.readouterr().out


def test_funnel_plan_for_the_plan_cli():
    G = bounce_graph(load_environment("square"))
    p = funnel_plan(G, "0:20:80", "2:40:60", "funnel-localize", max_bounces=2, min_width=0.02)
    assert p.objective == "funnel-localize" and p.certified
    with pytest.raises(InvalidQueryError):
        funnel_plan(G, 0, 2, "widest")


def test_localization_certificate_is_a_real_check():
    # The record's "certified" is the certificate's verdict, and the certificate fails
    # every tampered claim: a wider interval, fewer bounces, a final piece moved away.
    env = load_environment("pentagon")
    loc = localize(env, [(2, 10.0, 60.0)], epsilon=2.0, constant=True)
    d = loc.to_dict()
    assert d["certified"] and certify_localization(d) == []
    wide = dict(d, actions=[d["actions"][0], d["actions"][1] + 0.5],
                required_accuracy=0.5 * (d["actions"][1] + 0.5 - d["actions"][0]))
    assert certify_localization(wide) != []
    assert certify_localization(dict(d, bounces=0)) != []
    moved = [{"edge": (p["edge"] + 1) % env.n_edges, "interval": p["interval"]}
             for p in d["final"]]
    assert any("in no final piece" in f for f in certify_localization(dict(d, final=moved)))
    nothing = localize(env, epsilon=1e-9, widths=(0.2,), max_bounces=3, constant=True,
                       refine=False)
    assert nothing.status == "infeasible" and not nothing.to_dict()["certified"]
    assert "not a proof" in nothing.reason


# ------------------------------------------------------------------ sequenced strategies
def _check_single_piece(env, loc, eps, robots, seed):
    """The claim of a sequenced localisation, checked independently: the record's own
    certificate, and robots from the whole start set (fresh draws in every interval) all
    inside the one final piece after ``bounces`` bounces."""
    assert loc.status == "feasible" and loc.found and not loc.constant
    assert len(loc.final) == 1 and loc.final[0].length <= eps
    assert loc.bounces == len(loc.schedule) == sum(k for _, k in loc.phases)
    assert all(0 < lo < hi < math.pi for lo, hi in loc.schedule)
    assert certify_localization(loc.to_dict(certify=False)) == []
    edges, pos = _simulate_schedule(env, loc.start, loc.schedule, robots, seed)
    inside = _inside(env, edges, pos, loc.final)
    assert inside.all(), f"{(~inside).sum()} of {robots} robots outside the final piece"
    return edges, pos


def test_two_rooms_whole_boundary_ends_in_one_piece():
    """Issue 15.4: from anywhere on the boundary of two_rooms (no rotational symmetry), one
    piece at most ε = 0.01 × size, validated by 20,000 simulated robots."""
    env = load_environment("two_rooms")
    eps = 0.01 * env.scale
    loc = localize(env, epsilon=eps)
    _check_single_piece(env, loc, eps, 20_000, seed=3)
    print("two_rooms", loc.bounces, "bounces", loc.phases, loc.final)
    assert "not proven" in loc.reason and "optimal" not in loc.reason


@pytest.mark.slow
def test_office_whole_boundary_ends_in_one_piece():
    """Issue 15.4: the 58-vertex office (seven rooms off a corridor) from its whole boundary
    into one piece ≤ 0.01 × size (about 40 s), validated by 20,000 simulated robots."""
    env = load_environment("office")
    eps = 0.01 * env.scale
    loc = localize(env, epsilon=eps)
    _check_single_piece(env, loc, eps, 20_000, seed=5)
    print("office", loc.bounces, "bounces", loc.phases, loc.final)


def test_sequenced_from_one_edge_of_a_symmetric_polygon():
    """A start set the symmetry does not keep (one edge of the square) localises to one
    piece; a given start piece is honoured (its robots are the ones simulated)."""
    env = load_environment("square")
    loc = localize(env, [(0, 0.0, 100.0)], epsilon=1.0)
    _check_single_piece(env, loc, 1.0, 5_000, seed=1)
    part = localize(env, [(2, 20.0, 70.0)], epsilon=1.0)
    _check_single_piece(env, part, 1.0, 5_000, seed=2)
    assert part.widths[0] == pytest.approx(50.0)


def test_start_inside_epsilon_needs_no_bounce():
    env = load_environment("square")
    loc = localize(env, [(1, 10.0, 10.5)], epsilon=1.0)
    assert loc.found and loc.bounces == 0 and loc.final == ((1, 10.0, 10.5),)
    d = loc.to_dict()
    assert d["certified"] and Localization.from_dict(d).found


def test_rotations_of_regular_polygons_and_none_of_two_rooms():
    """Closed forms: the square has the rotations by 90, 180, 270 degrees (edge e -> e + k),
    the regular pentagon four (by multiples of 72 degrees); a rotated, scaled copy keeps
    them; two_rooms, office and the irregular heptagon have none."""
    sq = rotations(load_environment("square"))
    assert [round(math.degrees(a)) for a, _ in sq] == [90, 180, 270]
    assert [p for _, p in sq] == [tuple((e + k) % 4 for e in range(4)) for k in (1, 2, 3)]
    pent = load_environment("pentagon")
    assert [round(math.degrees(a)) for a, _ in rotations(pent)] == [72, 144, 216, 288]
    c, s = math.cos(0.3), math.sin(0.3)
    moved = pent.transformed(np.array([[c, -s], [s, c]]), (5.0, -2.0), 3.0)
    assert len(rotations(moved)) == 4
    for name in ("two_rooms", "office", "heptagon", "l_shape"):
        assert rotations(load_environment(name)) == [], name


@pytest.mark.parametrize("name", ["square", "pentagon"])
def test_symmetric_polygon_from_whole_boundary_is_proven_infeasible(name):
    """The proof in the reason, checked by brute force: under random schedules of narrow
    intervals, robots from the whole boundary still end on every edge (so in no single
    piece), whatever the schedule."""
    env = load_environment(name)
    loc = localize(env, epsilon=1.0)
    assert loc.status == "infeasible" and not loc.found and loc.reason.startswith("proof")
    rng = np.random.default_rng(0)
    for trial in range(3):
        centres = rng.uniform(0.05, math.pi - 0.05, 30)
        sched = [(c - 0.001, c + 0.001) for c in centres]
        edges, _ = _simulate_schedule(env, whole_boundary(env), sched, 4_000, seed=trial)
        assert set(edges.tolist()) == set(range(env.n_edges))


def test_hull_merging_contains_simulated_landings():
    """propagate_localization = propagate_pieces, then pieces of one edge within
    merge_within become their hull: the result contains every simulated landing point, and
    pieces farther apart than the limit stay apart."""
    env = load_environment("l_shape")
    start = [(0, 5.0, 9.0), (0, 30.0, 34.0), (3, 10.0, 20.0)]
    got = propagate_localization(env, start, 0.3, 0.32, merge_within=40.0)
    plain = propagate_pieces(env, start, 0.3, 0.32)
    assert len(got) < len(plain)
    for e, a, b in start:
        r = run_schedule(env, start_edge=e, start_positions=(a, b), intervals=[(0.3, 0.32)],
                         robots=2_000, seed=e)
        assert _inside(env, r.edges[:, -1], r.positions[:, -1], got).all()
    assert coalesce_pieces([(0, 1.0, 2.0), (0, 2.5, 3.0)], 2.0) == [(0, 1.0, 3.0)]
    assert len(coalesce_pieces([(0, 1.0, 2.0), (0, 2.5, 3.0)], 1.9)) == 2


def test_sequenced_certificate_is_a_real_check():
    """Every tampered claim of a sequenced file fails: a widened interval at one bounce, a
    bounce dropped, the final piece moved or stretched past ε, hull merging beyond ε."""
    env = load_environment("l_shape")
    loc = localize(env, epsilon=1.0)
    d = loc.to_dict()
    assert d["certified"] and certify_localization(d) == [] and d["constant"] is False
    k = len(d["schedule"]) // 2
    wide = [list(v) for v in d["schedule"]]
    wide[k] = [wide[k][0] - 0.3, wide[k][1] + 0.3]
    assert certify_localization(dict(d, schedule=wide)) != []
    short = dict(d, schedule=d["schedule"][:-1], bounces=d["bounces"] - 1)
    assert certify_localization(short) != []
    assert certify_localization(dict(d, bounces=d["bounces"] - 1)) != []
    e, (a, b) = d["final"][0]["edge"], d["final"][0]["interval"]
    moved = [{"edge": (e + 1) % env.n_edges, "interval": [a, b]}]
    assert any("in no final piece" in f for f in certify_localization(dict(d, final=moved)))
    long = [{"edge": e, "interval": [b - 1.5, b] if b >= 1.5 else [a, a + 1.5]}]  # ε = 1
    assert any("longer than epsilon" in f for f in certify_localization(dict(d, final=long)))
    assert certify_localization(dict(d, merge_within=10.0)) != []
    back = Localization.from_dict(d)
    assert back.schedule == loc.schedule and back.intervals == loc.schedule


def test_cli_localize_sequenced_and_constant(tmp_path, capsys):
    """Default: one piece (sequenced); --constant: one interval; a symmetric whole boundary
    exits 1 with the proof; the written file passes 'synth simulate FILE'."""
    from synth.cli import main

    out = tmp_path / "loc.json"
    assert main(["localize", "l_shape", "--epsilon", "1", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "sequenced actions" in text and "inside 1 piece(s)" in text
    data = json.loads(out.read_text())
    assert data["certified"] and data["constant"] is False and len(data["final"]) == 1
    assert main(["simulate", str(out), "--robots", "2000"]) == 0
    assert "verdict: ok" in capsys.readouterr().out
    assert main(["localize", "square", "--epsilon", "1", "--constant"]) == 0
    assert "constant actions" in capsys.readouterr().out
    assert main(["localize", "square", "--epsilon", "1"]) == 1
    assert "proof" in capsys.readouterr().out


# ------------------------------------------------------------------ the reference corpus
#: Corpus polygons where the coarse constant grid alone finds nothing at ε = 0.01 × size
#: (issue 15.4: they were reported "infeasible"); smaller angles localise them.
COARSE_FAILS = ["map_hallway", "map_thintriangle", "map_thintriangle2", "map_tworooms",
                "map_tworooms2", "map_tworoomsgp", "rand_star_literal_n10_irr0.1_spk0.1_seed0",
                "rand_star_scaled_n10_irr0.1_spk0.1_seed0"]


def _corpus_case(reference_dir, name, sequenced):
    env = load_environment(reference_dir / "models" / f"{name}.json")
    eps = 0.01 * env.scale
    coarse = localize(env, epsilon=eps, constant=True, refine=False)
    assert coarse.status == "infeasible" and "not a proof" in coarse.reason
    loc = localize(env, epsilon=eps, constant=True)
    assert loc.found and loc.status == "feasible" and all(p.length <= eps for p in loc.final)
    edges, pos = _simulate_schedule(env, whole_boundary(env), loc.intervals, 5_000, seed=9)
    assert _inside(env, edges, pos, loc.final).all()
    if sequenced:
        _check_single_piece(env, localize(env, epsilon=eps), eps, 5_000, seed=11)


def test_corpus_case_the_coarse_grid_missed(reference_dir):
    """map_tworooms: coarse grid finds nothing, the finer one localises (constant, one piece
    per edge of the cycle), and a sequenced strategy ends in one piece; all by simulation."""
    _corpus_case(reference_dir, "map_tworooms", sequenced=True)


@pytest.mark.slow
@pytest.mark.parametrize("name", COARSE_FAILS)
def test_every_corpus_case_the_coarse_grid_missed(reference_dir, name):
    _corpus_case(reference_dir, name, sequenced=True)


def test_localisation_from_a_piece_ending_at_a_reflex_corner_keeps_its_clearance():
    """The fuzz case of tests/data/fuzz/localize_reflex_end.json: the start piece ends at the
    corner (-70, 20), where the wall turns away. Before the fix the strategy's first beams
    ran at 0.05 rad along the wall past that corner, every robot within 0.9 of it. Now every
    flown robot (shapely distances, nothing of synth's geometry) passes the corner no closer
    than the clearance or than it stood, and ends in a final piece."""
    from pathlib import Path

    from shapely.geometry import LineString, Point
    path = Path(__file__).parent / "data" / "fuzz" / "localize_reflex_end.json"
    D = 0.9
    env = load_environment(path).with_clearance(D)
    start = (2, 21.575006155470145, float(env.edge_length[2]))
    loc = localize(env, [start], epsilon=3.6, max_bounces=60, refine=False)
    assert loc.found, loc.reason
    d = loc.to_dict()
    assert certify_localization(d) == []
    corner = Point(env.edge_end[2])
    assert corner.distance(Point(-70.0, 20.0)) < 1e-9
    r = run_schedule(env, start_edge=2, start_positions=start[1:],
                     intervals=[tuple(iv) for iv in d["schedule"]], robots=200, seed=3)
    assert r.alive.all()
    for k in range(1, r.points.shape[1]):
        for p, q in zip(r.points[:, k - 1], r.points[:, k], strict=True):
            stood = corner.distance(Point(p))
            assert LineString([p, q]).distance(corner) >= min(D, stood) - 1e-9
    final = [(f["edge"], *f["interval"]) for f in d["final"]]
    tol = 1e-6 * env.scale
    assert all(any(e == fe and a - tol <= u <= b + tol for fe, a, b in final)
               for e, u in zip(r.edges[:, -1], r.positions[:, -1], strict=True))


def test_start_holding_two_turning_corners_is_proved_infeasible_at_a_clearance():
    """two_rooms' e2 runs between two reflex corners: at a clearance no beam may head
    towards either from e2, one forbids headings below pi/2, the other above, so no interval
    of positive width is safe from all of e2: a proof, named. Brute force: no interval
    [theta, theta + 0.01] over (0, pi) propagates e2 safely. Half of e2 (one corner) is
    localised; the office's whole boundary (its reflex corners) is refused at once."""
    env = load_environment("two_rooms").with_clearance(3.0)
    e2 = (2, 0.0, float(env.edge_length[2]))
    loc = localize(env, [e2], epsilon=20.0)
    assert loc.status == "infeasible" and loc.reason.startswith("proof:")
    assert "(1700, 300)" in loc.reason and "(800, 200)" in loc.reason
    for th in np.arange(0.02, math.pi - 0.02, 0.05):
        assert propagate_localization(env, [e2], th, th + 0.01) is None, th
    assert localize(env, [(2, 0.0, 300.0)], epsilon=20.0).found
    office = localize(load_environment("office").with_clearance(0.5), epsilon=1.0)
    assert office.status == "infeasible" and office.reason.startswith("proof:")
    assert "turn away" in office.reason
    free = localize(load_environment("two_rooms"), [e2], epsilon=20.0, max_bounces=20,
                    refine=False)
    assert "turn away" not in free.reason
