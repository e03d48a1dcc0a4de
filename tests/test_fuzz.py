"""Fuzz (slow): degenerate polygons around and on both sides of the feature limit.

Four families of star polygons (radius 60-100, so the size is about 200) carry one
degenerate feature whose size is 10^u of the size, u drawn across the limit
(``Tolerances.feature_rel``): a hole nearly touching a wall (by a vertex or a parallel edge),
a near-collinear vertex, a micro-edge at a corner, and a thin spike (inwards: a thin wall;
outwards: a thin channel). Each environment is either refused with the one-line feature
error, or analysed: every safe interval passes ray sampling (``tests/degenerate.py``, the
oracle of ``tests/test_graph.py``), and every certified plan simulates with 0 failures.
Hypothesis draws the same examples every run (the repeatable profile of ``conftest.py``).
Counts are printed (``pytest -m slow -s``) and kept in ``COUNTS``.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracles import REFUSAL, TURN_REFUSAL, unsafe_arcs

from synth.certify import certify_plan, simulate_plan
from synth.environment import Environment
from synth.errors import InvalidEnvironmentError
from synth.graph import bounce_graph
from synth.navigate import plan_navigation

#: Examples per family (four families: 4,000 polygons; about 2 min on one core).
EXAMPLES = 1000
COUNTS: dict[str, dict[str, int]] = {}


def _star(draw) -> np.ndarray:
    n = draw(st.integers(5, 8))
    steps = np.array(draw(st.lists(st.floats(0.6, 1.4), min_size=n, max_size=n)))
    ang = np.cumsum(steps) / steps.sum() * 2 * np.pi
    r = np.array(draw(st.lists(st.floats(60.0, 100.0), min_size=n, max_size=n)))
    return np.c_[r * np.cos(ang), r * np.sin(ang)]


def _frame(ring, k):
    a, b = ring[k], ring[(k + 1) % len(ring)]
    t = (b - a) / np.hypot(*(b - a))
    return a, b, t, np.array([-t[1], t[0]])  # the star is CCW: n points inwards


_SIZE = st.floats(-7.5, -2.5)  # log10 of the feature relative to the size (limit: -5.7)


@st.composite
def near_touch(draw):
    ring = _star(draw)
    k = draw(st.integers(0, len(ring) - 1))
    a, b, t, n = _frame(ring, k)
    p = a + draw(st.floats(0.3, 0.55)) * (b - a)
    g = 10 ** draw(_SIZE) * 200
    if draw(st.booleans()):  # a vertex of the hole near the wall
        hole = [p + g * n, p + 12 * n + 6 * t, p + 12 * n - 6 * t]
    else:                    # a hole edge parallel to the wall
        hole = [p + g * n + 8 * t, p + g * n, p + 4 * t + 10 * n]
    return ring, [np.array(hole)]


@st.composite
def nearcollinear(draw):
    ring = _star(draw)
    k = draw(st.integers(0, len(ring) - 1))
    a, b, t, n = _frame(ring, k)
    h = 10 ** draw(st.floats(-9.0, -2.5)) * 200 * draw(st.sampled_from([-1.0, 1.0]))
    m = a + draw(st.floats(0.2, 0.8)) * (b - a) + h * n
    return np.insert(ring, k + 1, m, axis=0), []


@st.composite
def micro_edge(draw):
    ring = _star(draw)
    k = draw(st.integers(0, len(ring) - 1))
    a, b, t, n = _frame(ring, k)
    ln = 10 ** draw(_SIZE) * 200
    beta = draw(st.floats(-1.2, 1.2))
    q = b - ln * (math.cos(beta) * t - math.sin(beta) * n)  # just before the corner b
    return np.insert(ring, k + 1, q, axis=0), []


@st.composite
def spike(draw):
    ring = _star(draw)
    k = draw(st.integers(0, len(ring) - 1))
    a, b, t, n = _frame(ring, k)
    w = 10 ** draw(_SIZE) * 200
    m = a + draw(st.floats(0.3, 0.7)) * (b - a)
    tip = m + draw(st.sampled_from([-1.0, 1.0])) * draw(st.floats(5.0, 25.0)) * n
    pts = [m - w / 2 * t, tip, m + w / 2 * t]
    return np.insert(ring, k + 1, pts, axis=0), []


def _check(family: str, ring, holes) -> None:
    c = COUNTS.setdefault(family, dict(polygons=0, refused=0, invalid=0, arcs=0, plans=0,
                                       certified=0, failures=0, unsafe_arcs=0))
    c["polygons"] += 1
    try:
        env = Environment(ring, holes=holes)
    except InvalidEnvironmentError as exc:
        msg = str(exc)
        assert "\n" not in msg
        if REFUSAL in msg or TURN_REFUSAL in msg:
            c["refused"] += 1
        else:
            c["invalid"] += 1  # a draw that is not a valid polygon (crossing, hole outside)
        return
    G = bounce_graph(env, workers=1)
    checked, bad = unsafe_arcs(env, G)
    c["arcs"] += checked
    c["unsafe_arcs"] += len(bad)
    assert not bad, f"{family}: unsafe arcs {bad[:3]} in {env.to_dict()}"
    rng = np.random.default_rng(c["polygons"])
    m = G.number_of_nodes()
    for s, g in rng.integers(0, m, size=(4, 2)).tolist():
        if s == g:
            continue
        p = plan_navigation(G, int(s), int(g), objective="widest", max_bounces=3)
        if not p.found:
            continue
        c["plans"] += 1
        if certify_plan(p) == []:
            c["certified"] += 1
            f = simulate_plan(p, robots=200, seed=int(s)).failures
            c["failures"] += f
            assert f == 0, f"{family}: certified plan {p.path} fails in {env.to_dict()}"


_SETTINGS = settings(max_examples=EXAMPLES, deadline=None, database=None,
                     suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module", autouse=True)
def _report():
    t0 = time.perf_counter()
    yield
    total = {k: sum(c[k] for c in COUNTS.values()) for k in next(iter(COUNTS.values()), {})}
    for fam, c in {**COUNTS, "total": total}.items():
        print(f"\nfuzz {fam}: " + ", ".join(f"{k} {v}" for k, v in c.items()), end="")
    print(f"\nfuzz time {time.perf_counter() - t0:.0f} s")


@pytest.mark.slow
@_SETTINGS
@given(near_touch())
def test_fuzz_near_touching_holes(case):
    _check("near_touch", *case)


@pytest.mark.slow
@_SETTINGS
@given(nearcollinear())
def test_fuzz_near_collinear_vertices(case):
    _check("near_collinear", *case)


@pytest.mark.slow
@_SETTINGS
@given(micro_edge())
def test_fuzz_micro_edges(case):
    _check("micro_edge", *case)


@pytest.mark.slow
@_SETTINGS
@given(spike())
def test_fuzz_spikes(case):
    _check("spike", *case)


@pytest.mark.slow
def test_fuzz_counts_cover_both_sides_of_the_limit():
    """Runs after the four families (file order): both refused and analysed draws."""
    if len(COUNTS) < 4:
        pytest.skip("run the whole file")
    for fam, c in COUNTS.items():
        assert c["polygons"] >= EXAMPLES, fam
        assert c["refused"] > 0.1 * c["polygons"], fam
        assert c["polygons"] - c["refused"] - c["invalid"] > 0.1 * c["polygons"], fam
    assert sum(c["certified"] for c in COUNTS.values()) > EXAMPLES
