"""Localisation (paper §6.2, Prop. 4, Cor. 4): guarantees by set propagation, checked by
simulation (synth.simulate shares nothing with the propagation) and closed forms."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from synth.certify import certify_localization
from synth.cli.localize import add_parser as add_localize_parser
from synth.cli.localize import run as run_localize
from synth.cli.plan import funnel_plan
from synth.cycles import laps_to_epsilon
from synth.errors import InvalidQueryError
from synth.graph import bounce_graph
from synth.localization import localize
from synth.model_files import load_environment
from synth.safety import propagate_pieces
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
def test_localisation_guarantee_holds_in_simulation(name):
    env = load_environment(name)
    eps = 0.01 * env.scale
    loc = localize(env, epsilon=eps)
    assert loc.status == "feasible" and loc.found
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
                   margin=1.0)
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
    loc = localize(env, epsilon=2.0)
    assert loc.found
    assert sorted(e for e, _, _ in loc.final) == list(range(n))
    lo = np.array([p[1] for p in loc.final])
    hi = np.array([p[2] for p in loc.final])
    tol = 1e-6 * env.scale
    assert np.ptp(lo) <= tol and np.ptp(hi) <= tol
    assert (hi - lo).max() <= 2.0
    # A one-edge start has no such symmetry to keep: it ends in a single piece.
    one = localize(env, [(0, 0.0, float(env.edge_length[0]))], epsilon=2.0)
    assert one.found and len(one.final) == 1


def test_start_piece_and_errors():
    env = load_environment("pentagon")
    loc = localize(env, [(2, 10.0, 60.0)], epsilon=2.0)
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
    loc = localize(env, [(2, 10.0, 60.0)], epsilon=2.0)
    d = loc.to_dict()
    assert d["certified"] and certify_localization(d) == []
    wide = dict(d, actions=[d["actions"][0], d["actions"][1] + 0.5],
                required_accuracy=0.5 * (d["actions"][1] + 0.5 - d["actions"][0]))
    assert certify_localization(wide) != []
    assert certify_localization(dict(d, bounces=0)) != []
    moved = [{"edge": (p["edge"] + 1) % env.n_edges, "interval": p["interval"]}
             for p in d["final"]]
    assert any("in no final piece" in f for f in certify_localization(dict(d, final=moved)))
    assert not localize(env, epsilon=1e-9, widths=(0.2,), max_bounces=3).to_dict()["certified"]
