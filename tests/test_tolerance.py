"""The tolerance policy: one record per environment, used by the stages, kept in files."""

from __future__ import annotations

import dataclasses

import pytest

from synth.environment import Environment
from synth.graph import INTERVALS, bounce_graph
from synth.model_files import environment_from_dict, load_environment
from synth.navigate import plan_navigation
from synth.plan import Plan
from synth.tolerance import Tolerances


def test_record_scales_with_the_environment():
    env = load_environment("square")
    big = env.transformed(scale=1000.0)
    assert env.tolerances.length == pytest.approx(1e-9 * env.scale)
    assert big.tolerances.length == pytest.approx(1000.0 * env.tolerances.length)
    assert dataclasses.replace(big.tolerances, scale=env.scale) == env.tolerances


def test_the_stages_decide_with_the_environment_s_record():
    # A wider inward rounding must reach every stored interval: each one shrinks by the
    # difference at both ends (the intervals are the same safe sets, rounded differently).
    env = load_environment("square")
    coarse = Environment(env.outer, env.holes, tolerances=Tolerances(rounding=1e-4))
    G, H = bounce_graph(env), bounce_graph(coarse)
    assert set(G.edges) == set(H.edges)
    d = 1e-4 - 1e-6
    for u, v in G.edges:
        for (a, b), (c, e) in zip(G.edges[u, v][INTERVALS], H.edges[u, v][INTERVALS],
                                  strict=True):
            assert c == pytest.approx(a + d, abs=1e-12) and e == pytest.approx(b - d, abs=1e-12)


def test_every_plan_file_records_the_tolerances_it_was_made_with():
    env = Environment(load_environment("square").outer, tolerances=Tolerances(rounding=1e-5))
    plan = plan_navigation(bounce_graph(env), 0, 2)
    d = plan.to_dict()
    assert d["environment"]["tolerances"]["rounding"] == 1e-5
    back = Plan.from_dict(d)
    assert back.environment.tolerances == env.tolerances
    assert environment_from_dict(d["environment"]).tolerances.rounding == 1e-5


def test_bad_tolerances_are_one_line_errors():
    from synth.errors import ModelFileError

    with pytest.raises(ModelFileError, match="tolerances: tolerance rounding must be a positive"):
        environment_from_dict({"outer": [[0, 0], [1, 0], [0, 1]], "tolerances": {"rounding": -1}})
