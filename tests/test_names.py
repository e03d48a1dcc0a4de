"""Issue 14: the user's edge numbering is the only one a user sees.

Edge ``eK`` is the edge from input vertex K to K+1 of the ring as written, whatever synth's
stored order (outer ring re-oriented counter-clockwise, holes clockwise, repeated vertices
merged). These tests build rings that synth must re-orient or merge and check that every
place a user names or reads an edge means the user's edge.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from synth.cli import main
from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.graph import bounce_graph
from synth.model_files import environment_from_dict, load_environment
from synth.navigate import plan_navigation
from synth.partitioning import partition
from synth.plan import load_plan
from synth.sets import resolve_set

#: A 10 x 10 room given CLOCKWISE, with a repeated vertex (input vertex 3 repeats 2) and a
#: counter-clockwise hole: synth must reverse both rings and merge the repeat.
CW_ROOM = {"outer": [[0, 0], [0, 10], [10, 10], [10, 10], [10, 0]],
           "holes": [[[4, 4], [6, 4], [6, 6], [4, 6]]]}


def _user_edge(ring, k):
    """The user's edge k of a ring as written: (vertex k, vertex k+1)."""
    return np.array(ring[k], float), np.array(ring[(k + 1) % len(ring)], float)


def _same_line(a, b, p, q):
    """Whether segment (p, q) is segment (a, b), in either direction."""
    return (np.allclose(a, p) and np.allclose(b, q)) or (np.allclose(a, q) and np.allclose(b, p))


def test_numbering_of_a_reversed_ring_with_a_repeat():
    env = environment_from_dict(CW_ROOM)
    nb = env.numbering
    assert nb.reversed == (True, True) and nb.counts == (5, 4)
    assert not nb.identity
    # Every existing user edge maps to the stored edge between the same two points.
    for k in (0, 1, 3, 4):
        a, b = _user_edge(CW_ROOM["outer"], k)
        e = env.edge_of_user(k)
        assert env.user_edge(e) == k
        assert _same_line(a, b, env.edge_start[e], env.edge_end[e])
        assert env.user_reversed(e)  # stored the other way round
    for k in range(4):
        a, b = _user_edge(CW_ROOM["holes"][0], k)
        e = env.edge_of_user(5 + k)
        assert _same_line(a, b, env.edge_start[e], env.edge_end[e])


def test_zero_length_and_missing_user_edges_are_explained():
    env = environment_from_dict(CW_ROOM)
    with pytest.raises(InvalidQueryError, match=r"edge e2 has zero length \(input vertices 2 "
                                                r"and 3 of the outer ring coincide"):
        env.edge_of_user(2)
    with pytest.raises(InvalidQueryError, match=r"edge e9 does not exist \(edges are e0\.\.e8\)"):
        env.edge_of_user(9)


def test_identity_for_every_builtin_model():
    # The built-in models are written in synth's orientation without repeats: nothing changes.
    from synth.model_files import model_names

    for name in model_names():
        env = load_environment(name)
        assert env.numbering.identity, name
        assert "numbering" not in env.to_dict()


def test_merged_vertex_alone_keeps_later_ids():
    # Counter-clockwise, input vertex 2 repeats vertex 1: e2 is the wall (4,0)->(4,3).
    ring = [[0, 0], [4, 0], [4, 0], [4, 3], [0, 3]]
    env = Environment(ring)
    assert env.n_edges == 4 and env.numbering.ids == (0, 2, 3, 4)
    e = env.edge_of_user(2)
    np.testing.assert_array_equal(env.edge_start[e], [4, 0])
    np.testing.assert_array_equal(env.edge_end[e], [4, 3])


def test_eK_set_is_the_users_edge():
    env = environment_from_dict(CW_ROOM)
    part = partition(env)
    a, b = _user_edge(CW_ROOM["outer"], 0)  # (0,0) -> (0,10)
    rec = resolve_set(part, "e0", "start").record
    assert _same_line(a, b, *rec.endpoints)
    # Synth's own edge 0 is a different wall: the bottom one.
    assert not _same_line(a, b, env.edge_start[0], env.edge_end[0])


def test_a_plan_from_e0_starts_on_the_users_wall_0():
    env = environment_from_dict(CW_ROOM)
    G = bounce_graph(env)
    plan = plan_navigation(G, "e0", "e3", objective="widest")
    assert plan.found and plan.certified
    a, b = _user_edge(CW_ROOM["outer"], 0)
    assert _same_line(a, b, *plan.start.endpoints)
    assert _same_line(a, b, *plan.stages[0].source_endpoints)
    c, d = _user_edge(CW_ROOM["outer"], 3)  # (10,10) -> (10,0)
    assert _same_line(c, d, *plan.goal.endpoints)


def _point_on(rec, t):
    """The point at arc length t of a plan-file set's line segment (its endpoints)."""
    p, q = (np.array(e, float) for e in rec.endpoints)
    return p + (q - p) * (t / np.linalg.norm(q - p))


def test_eK_LO_HI_is_measured_from_the_users_vertex_K():
    """``e0:1:3`` on a clockwise ring: the part of the user's edge 0 from 1 to 3 units past
    its first input vertex (0, 0), although synth stores that edge the other way round."""
    env = environment_from_dict(CW_ROOM)
    part = partition(env)
    rec = resolve_set(part, "e0:1:3", "start").record
    got = sorted(tuple(np.round(_point_on(rec, t), 9)) for t in rec.interval)
    assert got == [(0.0, 1.0), (0.0, 3.0)]   # user's vertex 0 is (0, 0), vertex 1 (0, 10)
    with pytest.raises(InvalidQueryError, match=r"^start e0:4:12: \[4, 12\] is not an "
                                                 r"interval inside edge e0 \(length 10\)$"):
        resolve_set(part, "e0:4:12", "start")
    for bad in ("e0:1", "e0:a:2", "e0:1:2:3"):
        with pytest.raises(InvalidQueryError, match="eEDGE:LO:HI"):
            resolve_set(part, bad, "start")


def test_part_of_an_edge_spanning_segments_is_planned_and_holds():
    """A start set over two segments of one edge (two_rooms e0 = segments 0 and 1): the
    plan is certified, 5,000 robots drawn on the set all reach the goal, and it is at least
    as tolerant as the plan from the whole edge (a smaller start set can only widen the safe
    actions)."""
    from synth.certify import simulate_plan
    from synth.sets import plan_set_text

    G = bounce_graph(load_environment("two_rooms"))
    part = G.graph["partition"]
    S = resolve_set(part, "e0:100:400", "start")
    assert S.segments == (0, 1) and S.whole_segment is None
    assert tuple(S.piece) == (part.seg_edge[0], 100.0, 400.0)
    part_plan = plan_navigation(G, "e0:100:400", "e6", objective="widest")
    whole = plan_navigation(G, "e0", "e6", objective="widest")
    assert part_plan.found and part_plan.certified
    assert part_plan.narrowest_width >= whole.narrowest_width - 1e-12
    assert simulate_plan(part_plan, robots=5000, seed=2).failures == 0
    assert plan_set_text(part_plan, "start") == "e0:100:400"


def test_cli_plan_file_keeps_users_names_and_stays_checkable(tmp_path, capsys):
    model = tmp_path / "cw.json"
    model.write_text(json.dumps(CW_ROOM))
    out = tmp_path / "plan.json"
    rc = main(["plan", str(model), "--start", "e0", "--goal", "e3", "--objective", "widest",
               "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "widest plan on cw: e0 -> e3" in text
    data = json.loads(out.read_text())
    # The file's "edge" indexes the rings it stores (checkable without synth) ...
    stored = data["environment"]["outer"]
    k = data["start"]["edge"]
    a, b = _user_edge(CW_ROOM["outer"], 0)
    assert _same_line(a, b, stored[k], stored[(k + 1) % len(stored)])
    # ... and the numbering it carries maps it back to the user's id.
    assert data["environment"]["numbering"]["edge_ids"][k] == 0
    assert data["query"] == {"start": "e0", "goal": "e3"}
    plan = load_plan(out)
    assert plan.environment.user_edge(plan.start.edge) == 0
    # simulate of the file speaks the user's notation too.
    rc = main(["simulate", str(out), "--robots", "50"])
    text = capsys.readouterr().out
    assert rc == 0 and "e0 -> e3" in text


def test_cli_zero_length_edge_is_a_one_line_error(tmp_path, capsys):
    model = tmp_path / "cw.json"
    model.write_text(json.dumps(CW_ROOM))
    rc = main(["plan", str(model), "--start", "e2", "--goal", "e3"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "--start e2: edge e2 has zero length" in err[0]


def test_cli_patrol_edges_are_the_users(tmp_path, capsys):
    # The square given clockwise: the user's edges 0,1,2,3 are synth's 3,2,1,0.
    model = tmp_path / "cw_square.json"
    model.write_text(json.dumps({"outer": [[0, 0], [0, 100], [100, 100], [100, 0]]}))
    rc = main(["patrol", str(model), "--edges", "0,1,2,3"])
    text = capsys.readouterr().out
    assert rc == 0
    assert text.splitlines()[0].startswith("patrol of edges 0, 1, 2, 3:")
    rc = main(["patrol", str(model), "--edges", "0,1,7"])
    err = capsys.readouterr().err
    assert rc == 2 and "--edges: edge 7 does not exist (edges are 0..3)" in err


def test_show_prints_the_edge_table_and_the_renumbering(tmp_path, capsys):
    model = tmp_path / "cw.json"
    model.write_text(json.dumps(CW_ROOM))
    out = tmp_path / "show.json"
    rc = main(["show", str(model), "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "the outer ring was given clockwise, synth stores it reversed" in text
    assert "1 repeated input vertex(es) merged" in text
    row0 = next(line for line in text.splitlines() if line.strip().startswith("e0 "))
    assert "(0, 0)" in row0 and "(0, 10)" in row0
    assert "zero length" in next(line for line in text.splitlines()
                                 if line.strip().startswith("e2 "))
    data = json.loads(out.read_text())
    assert data["kind"] == "environment"
    rows = {r["edge"]: r for r in data["edges"]}
    assert rows[0]["start"] == [0.0, 0.0] and rows[0]["end"] == [0.0, 10.0]
    assert rows[2]["segments"] == [] and rows[2]["length"] == 0.0
    # Segments on e0 cover it from the user's start vertex to its end.
    segs = rows[0]["segments"]
    assert segs[0]["interval"][0] == 0.0 and segs[-1]["interval"][1] == pytest.approx(10.0)
    # The file is a model: read back, it keeps the user's numbering.
    back = environment_from_dict(data)
    assert back.numbering == environment_from_dict(CW_ROOM).numbering


def test_transformed_keeps_numbering_under_rotation():
    env = environment_from_dict(CW_ROOM)
    rot = env.transformed(np.array([[0, -1], [1, 0]]), offset=(3, 4), scale=2.0)
    assert rot.numbering == env.numbering
