"""Environment validation, orientation and model-file reading (synth/environment.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from synth.environment import Environment
from synth.errors import InvalidEnvironmentError, ModelFileError, SynthError
from synth.model_files import environment_from_dict, load_environment

SQUARE = [(0, 0), (10, 0), (10, 10), (0, 10)]


def _signed_area(ring) -> float:
    x, y = np.asarray(ring, float).T
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


# ------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("outer", "holes", "words"),
    [
        # bow tie: the two diagonals cross at (1, 1)
        ([(0, 0), (2, 2), (2, 0), (0, 2)], (), ["outer ring", "crosses", "(1, 1)"]),
        (SQUARE, [[(20, 20), (21, 20), (21, 21)]], ["hole 0", "outside"]),
        # the hole's right part leaves the square through x = 10
        (SQUARE, [[(5, 5), (15, 5), (15, 6), (5, 6)]], ["hole 0", "outer ring", "(10, "]),
        (SQUARE, [[(1, 1), (5, 1), (5, 5), (1, 5)], [(3, 3), (7, 3), (7, 7), (3, 7)]],
         ["hole 1", "hole 0", "overlaps"]),
        # a hole inside another hole overlaps it too
        (SQUARE, [[(1, 1), (8, 1), (8, 8), (1, 8)], [(3, 3), (4, 3), (4, 4), (3, 4)]],
         ["hole 1", "hole 0"]),
        # two holes sharing an edge touch
        (SQUARE, [[(1, 1), (3, 1), (3, 3), (1, 3)], [(3, 1), (5, 1), (5, 3), (3, 3)]],
         ["hole 1", "touches"]),
        ([(0, 0), (1, 0)], (), ["outer ring", "at least 3 distinct vertices", "has 2"]),
        # repeats collapse to two distinct vertices
        ([(0, 0), (1, 0), (1, 0), (0, 0)], (), ["at least 3 distinct vertices"]),
        (SQUARE, [[(1, 1), (1, 1), (2, 2)]], ["hole 0", "at least 3 distinct"]),
        ([(0, 0), (math.nan, 0), (10, 10)], (), ["outer ring", "vertex 1", "not finite"]),
        ([(0, 0), (10, 0), (10, math.inf), (0, 10)], (), ["vertex 2", "not finite"]),
        (SQUARE, [[(1, 1), (2, 1), (2, -math.inf)]], ["hole 0", "vertex 2", "not finite"]),
        # a vertex on another edge: the ring touches itself at (5, 0)
        ([(0, 0), (10, 0), (10, 10), (5, 0), (0, 10)], (), ["touches itself", "(5, 0)"]),
        ("abc", (), ["outer ring", "not numbers"]),
        ([[0, 0, 0], [1, 1, 1], [2, 2, 2]], (), ["outer ring", "[x, y] pairs"]),
    ],
)
def test_invalid_environment_messages(outer, holes, words):
    with pytest.raises(InvalidEnvironmentError) as info:
        Environment(outer, tuple(holes))
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)
    # Every synth error is also a ValueError, for callers that do not know synth.
    assert isinstance(info.value, ValueError) and isinstance(info.value, SynthError)


def test_zero_area_ring_is_rejected():
    for ring in ([(0, 0), (1, 0), (2, 0)], [(0, 0), (1, 1), (3, 3), (2, 2)]):
        with pytest.raises(InvalidEnvironmentError):
            Environment(ring)


def test_zero_area_message_says_zero_area():
    with pytest.raises(InvalidEnvironmentError, match="zero area"):
        Environment([(0, 0), (1, 0), (2, 0)])


def test_two_distinct_vertices_non_consecutive():
    with pytest.raises(InvalidEnvironmentError, match="3 distinct vertices"):
        Environment([(0, 0), (1, 0), (0, 0), (1, 0)])


def test_repeated_vertices_are_merged_not_an_error():
    env = Environment([(0, 0), (0, 0), (10, 0), (10, 0), (10, 10), (0, 10), (0, 0)])
    assert env.outer.tolist() == [[0, 0], [10, 0], [10, 10], [0, 10]]
    assert env.n_edges == 4
    assert np.all(env.edge_length > 0)
    hole = Environment(SQUARE, ([(1, 1), (1, 1), (1, 2), (2, 2), (1, 1)],))
    assert len(hole.holes[0]) == 3


def test_clockwise_outer_reoriented_keeping_first_vertex():
    cw = [(5, 0), (0, 0), (0, 10), (10, 10), (10, 0)]
    env = Environment(cw)
    assert _signed_area(env.outer) > 0
    assert env.outer[0].tolist() == [5, 0]
    # Same vertex cycle, traversed the other way round.
    assert env.outer.tolist() == [[5, 0], [10, 0], [10, 10], [0, 10], [0, 0]]


def test_ccw_hole_reoriented_clockwise_keeping_first_vertex():
    env = Environment(SQUARE, ([(1, 1), (3, 1), (3, 3), (1, 3)],))
    hole = env.holes[0]
    assert _signed_area(hole) < 0
    assert hole.tolist() == [[1, 1], [1, 3], [3, 3], [3, 1]]
    # A hole given clockwise is kept as is.
    same = Environment(SQUARE, (hole.tolist(),))
    assert same.holes[0].tolist() == hole.tolist()


def test_free_space_is_left_of_every_edge():
    env = Environment(SQUARE, ([(1, 1), (3, 1), (3, 3), (1, 3)],))
    d = env.edge_end - env.edge_start
    mid = 0.5 * (env.edge_start + env.edge_end)
    left = mid + 1e-3 * np.c_[-d[:, 1], d[:, 0]]
    poly = env.polygon()
    from shapely.geometry import Point

    assert all(poly.contains(Point(p)) for p in left)


def test_arrays_are_read_only():
    env = Environment(SQUARE)
    for a in (env.outer, env.vertices, env.edge_start, env.edge_length, env.edge_next):
        with pytest.raises(ValueError):
            a[0] = 1


# ------------------------------------------------------------------- model files
def _write(tmp_path, name, text, mode="w"):
    p = tmp_path / name
    if mode == "wb":
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


def test_json_file_read(tmp_path):
    p = _write(tmp_path, "room.json", json.dumps(
        {"name": "room", "description": "d", "source": "s",
         "outer": [[0, 0], [0, 10], [10, 10], [10, 0]], "holes": [[[2, 2], [4, 2], [4, 4]]]}))
    env = load_environment(p)
    assert env.name == "room" and env.description == "d" and env.source == "s"
    assert env.outer.tolist() == [[0, 0], [10, 0], [10, 10], [0, 10]]
    assert _signed_area(env.holes[0]) < 0


def test_json_without_name_takes_file_stem(tmp_path):
    p = _write(tmp_path, "nameless.json", json.dumps({"outer": SQUARE}))
    assert load_environment(str(p)).name == "nameless"


def test_geojson_polygon_read(tmp_path):
    p = _write(tmp_path, "poly.geojson", json.dumps(
        {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]],
                                            [[2, 2], [2, 4], [4, 4], [4, 2], [2, 2]]]}))
    env = load_environment(p)
    assert env.outer.tolist() == [[0, 0], [10, 0], [10, 10], [0, 10]]
    assert env.holes[0].tolist() == [[2, 2], [2, 4], [4, 4], [4, 2]]
    assert env.name == "poly"


def test_geojson_feature_read(tmp_path):
    p = _write(tmp_path, "feat.geojson", json.dumps(
        {"type": "Feature", "properties": {"name": "feature room", "source": "test"},
         "geometry": {"type": "Polygon",
                      "coordinates": [[[0, 0], [0, 10], [10, 10], [10, 0], [0, 0]]]}}))
    env = load_environment(p)
    assert env.name == "feature room" and env.source == "test"
    assert _signed_area(env.outer) == pytest.approx(100.0)


def test_geojson_feature_collection_read(tmp_path):
    feat = {"type": "Feature", "properties": {},
            "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [3, 0], [0, 3]]]}}
    p = _write(tmp_path, "fc.geojson", json.dumps({"type": "FeatureCollection",
                                                    "features": [feat]}))
    assert load_environment(p).n_edges == 3


def test_wkt_file_read(tmp_path):
    p = _write(tmp_path, "room.wkt",
               "POLYGON ((0 0, 10 0, 10 10, 0 10, 0 0), (2 2, 4 2, 4 4, 2 4, 2 2))\n")
    env = load_environment(p)
    assert env.outer.tolist() == [[0, 0], [10, 0], [10, 10], [0, 10]]
    assert len(env.holes) == 1 and _signed_area(env.holes[0]) < 0
    assert env.name == "room"


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        ("bad.json", '{"outer": [[0, 0], [1, 0]', ["malformed JSON", "line"]),
        ("bad.wkt", "POLYGON ((0 0, 1 0, 1 1", ["malformed WKT"]),
        ("noouter.json", '{"holes": []}', ["missing key 'outer'"]),
        ("list.json", "[1, 2]", ["expected a JSON object"]),
        ("point.geojson", '{"type": "Point", "coordinates": [0, 0]}', ["Point"]),
        ("line.wkt", "LINESTRING (0 0, 1 1)", ["POLYGON", "LineString"]),
        ("holes.json", '{"outer": [[0, 0], [1, 0], [0, 1]], "holes": 3}', ["'holes'"]),
        ("binary.json", b"\xff\xfe\x00 not text", ["cannot read"]),
        # A misspelt key used to be dropped in silence: a room without its obstacles.
        ("hole.json", '{"outer": [[0, 0], [9, 0], [0, 9]], "hole": [[[1, 1], [2, 1], [1, 2]]]}',
         ["unknown key 'hole' (did you mean 'holes'?)", "outer, holes,"]),
        ("extra.json", '{"outer": [[0, 0], [9, 0], [0, 9]], "author": "me", "colour": 1}',
         ["unknown key 'author' and 1 more", "notes go in 'description'"]),
        ("tol.json", '{"outer": [[0, 0], [9, 0], [0, 9]], "tolerances": {"rouding": 1e-6}}',
         ["tolerances: unknown tolerance 'rouding' (did you mean 'rounding'?)"]),
    ],
)
def test_bad_files_raise_model_file_error_naming_the_file(tmp_path, name, content, words):
    p = _write(tmp_path, name, content, "wb" if isinstance(content, bytes) else "w")
    with pytest.raises(ModelFileError) as info:
        load_environment(p)
    msg = str(info.value)
    assert str(p) in msg and "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_unreadable_file_is_model_file_error(tmp_path):
    folder = tmp_path / "folder.json"
    folder.mkdir()
    with pytest.raises(ModelFileError, match="folder.json: is a folder, not a model file"):
        load_environment(folder)
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00{")  # not UTF-8 (root ignores chmod)
    with pytest.raises(ModelFileError, match="binary.json: cannot read"):
        load_environment(binary)


def test_missing_file_and_unknown_model_name():
    with pytest.raises(ModelFileError, match="nosuch.json: no such file"):
        load_environment("nosuch.json")
    with pytest.raises(ModelFileError) as info:
        load_environment("no_such_model")
    assert "no_such_model" in str(info.value) and "square" in str(info.value)


def test_a_folder_does_not_shadow_a_built_in_model(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "square").mkdir()
    (tmp_path / "plans").mkdir()
    assert load_environment("square").n_edges == 4
    with pytest.raises(ModelFileError, match="plans: is a folder, not a model file"):
        load_environment("plans")
    # A file of that name is the user's own model and wins.
    (tmp_path / "pentagon").write_text(json.dumps({"outer": [[0, 0], [4, 0], [4, 3]]}))
    assert load_environment("pentagon").n_edges == 3


def test_invalid_polygon_in_json_file_names_the_file(tmp_path):
    p = _write(tmp_path, "cross.json", json.dumps({"outer": [[0, 0], [2, 2], [2, 0], [0, 2]]}))
    with pytest.raises(InvalidEnvironmentError) as info:
        load_environment(p)
    assert str(p) in str(info.value) and "(1, 1)" in str(info.value)


def test_invalid_polygon_in_wkt_file_names_the_file(tmp_path):
    p = _write(tmp_path, "cross.wkt", "POLYGON ((0 0, 2 2, 2 0, 0 2, 0 0))")
    with pytest.raises(InvalidEnvironmentError) as info:
        load_environment(p)
    assert str(p) in str(info.value)


def test_environment_from_dict_rejects_non_objects():
    with pytest.raises(ModelFileError, match="here: expected a JSON object"):
        environment_from_dict([1, 2], where="here")


def test_holes_none_means_no_holes_and_a_non_sequence_is_an_error():
    env = Environment([[0, 0], [4, 0], [4, 3]], holes=None)
    assert env.holes == () and env.n_edges == 3
    with pytest.raises(InvalidEnvironmentError, match="holes must be a sequence of rings"):
        Environment([[0, 0], [4, 0], [4, 3]], holes=3)


def test_reference_corpus_loads_unchanged(reference_dir):
    """The 112 corpus polygons are valid and already oriented: synth keeps them as given."""
    files = sorted((reference_dir / "models").glob("*.json"))
    assert len(files) >= 100
    for path in files:
        data = json.loads(path.read_text())
        env = load_environment(path)
        given = np.asarray(data["outer"], float)
        np.testing.assert_array_equal(env.outer, given, err_msg=path.name)
        assert len(env.holes) == len(data.get("holes") or [])
        for h, given in zip(env.holes, data.get("holes") or [], strict=True):
            np.testing.assert_array_equal(h, np.asarray(given, float), err_msg=path.name)


def test_every_file_synth_writes_reads_back_as_a_model(tmp_path, capsys):
    # The key check refuses what synth does not read; what synth itself writes into model
    # files (the stamp, the map import's provenance, show's edge table, a plan's
    # environment) must still load, and give the same environment.
    from synth.cli import main
    from synth.graph import bounce_graph
    from synth.navigate import plan_navigation

    env = load_environment("two_holes")
    outs = {}
    for cmd in (["generate", "star", "--n", "12"], ["show", "two_holes", "--json"]):
        outs[cmd[1]] = tmp_path / f"{cmd[1]}.json"
        assert main([*cmd, *(["--out"] if cmd[0] == "generate" else []),
                     str(outs[cmd[1]])]) == 0
    shown = json.loads(outs["two_holes"].read_text())
    assert {"kind", "synth_version", "angles", "edges"} <= set(shown)
    back = load_environment(outs["two_holes"])
    assert np.array_equal(back.outer, env.outer) and len(back.holes) == len(env.holes)
    assert load_environment(outs["star"]).n_edges == 12
    plan = plan_navigation(bounce_graph(env), 0, 5, objective="fewest")
    d = json.loads(json.dumps(plan.to_dict()))
    assert np.array_equal(environment_from_dict(d["environment"]).outer, env.outer)
    capsys.readouterr()
