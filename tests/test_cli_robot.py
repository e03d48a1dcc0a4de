"""``--radius``, ``--clearance`` and ``--geojson`` on the planning commands (issue 11)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from synth.certify import certify_plan
from synth.cli import main
from synth.map_import import import_map
from synth.occupancy import FREE, OCCUPIED, write_map


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def slanted(tmp_path_factory):
    """A 60 x 40 pixel room (5 cm pixels) whose left wall is a 1-in-4 staircase, so the
    import's Hausdorff distance (the default clearance) is not zero."""
    cells = np.full((40, 60), OCCUPIED, np.uint8)
    for r in range(2, 38):
        cells[r, 2 + (37 - r) // 4 : 58] = FREE
    return write_map(tmp_path_factory.mktemp("slanted") / "slanted.yaml", cells, 0.05,
                     (-1.0, 2.0, 0.0))


def test_default_clearance_of_a_map_is_its_recorded_error(capsys, tmp_path, slanted):
    imp = import_map(slanted)
    assert imp.hausdorff > 0
    out = tmp_path / "p.json"
    gj = tmp_path / "p.geojson"
    code, text, err = _run(capsys, "plan", slanted, "--start", "0:0.3:0.6", "--goal", "e2",
                           "--objective", "widest", "--json", out, "--geojson", gj, "--quiet",
                           "--plot", tmp_path / "p.png")
    assert code == 0, err
    assert (tmp_path / "p.png").stat().st_size > 0
    d = json.loads(out.read_text())
    assert d["environment"]["clearance"] == pytest.approx(imp.hausdorff)
    assert d["robot"]["clearance"] == pytest.approx(imp.hausdorff)
    assert certify_plan(d) == []
    g = json.loads(gj.read_text())
    stages = [f for f in g["features"] if f["properties"]["role"] == "stage"]
    assert len(stages) == len(d["stages"])
    for f, s in zip(stages, d["stages"], strict=True):
        assert f["geometry"]["type"] == "LineString"
        assert f["properties"]["actions"] == s["actions"]
    # Map frame: every stage line starts on the map (origin (-1, 2), 3 x 2 m).
    for f in stages:
        x, y = f["geometry"]["coordinates"][0]
        assert -1.0 <= x <= 2.0 and 2.0 <= y <= 4.0


def test_clearance_zero_gives_the_plain_plan_file(capsys, tmp_path, slanted):
    out = tmp_path / "p.json"
    code, _, err = _run(capsys, "plan", slanted, "--start", "e0", "--goal", "e2",
                        "--objective", "fewest", "--clearance", "0", "--json", out, "--quiet")
    assert code == 0, err
    d = json.loads(out.read_text())
    assert "clearance" not in d["environment"] and "robot" not in d


def test_radius_reports_contacts_on_the_real_walls(capsys, tmp_path, slanted):
    out = tmp_path / "p.json"
    code, text, err = _run(capsys, "plan", slanted, "--start", "e0", "--goal", "e2",
                           "--objective", "fewest", "--radius", "0.3", "--clearance", "0",
                           "--json", out, "--quiet")
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["robot"]["radius"] == 0.3
    walls = import_map(slanted).env.polygon().boundary
    from shapely.geometry import Point

    for c, s in zip(d["robot"]["wall_contacts"], d["stages"], strict=True):
        for p in c["points"]:
            assert walls.distance(Point(p)) < 1e-9  # on a real wall
        # ... at the radius (plus the erosion's arc bound) from the centre's target line
        a, b = np.asarray(s["to_endpoints"], float)
        t = (b - a) / np.linalg.norm(b - a)
        for p in c["points"]:
            q = np.asarray(p) - a
            off = abs(t[0] * q[1] - t[1] * q[0])
            assert 0.3 - 1e-9 <= off <= 0.3 + 0.05 / 4 + 1e-9
    assert "contacts on the real walls (radius 0.3)" in text


@pytest.mark.parametrize("argv, needle", [
    (["--radius", "-1"], "--radius"),
    (["--clearance", "nan"], "--clearance"),
    (["--radius", "5"], "erodes the free region to nothing"),
])
def test_bad_robot_options_are_one_line_exit_2(capsys, slanted, argv, needle):
    code, _, err = _run(capsys, "plan", slanted, "--start", "e0", "--goal", "e2", *argv)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err


@pytest.mark.parametrize("command", ["plan", "patrol", "localize"])
def test_help_states_defaults_and_units(capsys, command):
    main([command, "--help"])  # main turns argparse's exit into a status
    text = " ".join(capsys.readouterr().out.split())
    assert "--radius R robot radius, model units (metres for a map)" in text
    assert "(default 0: a point robot)" in text
    assert "--clearance D" in text and "(default: for a ROS map .yaml" in text
    if command == "plan":
        assert "--geojson OUT" in text and "(default: not written)" in text


def test_whole_edge_start_with_clearance_is_no_strategy(capsys, slanted):
    """From the whole floor (its corners included) nothing can land the clearance inside
    the next wall: an answer (exit 1), not an error."""
    code, text, _ = _run(capsys, "plan", slanted, "--start", "e0", "--goal", "e2",
                         "--objective", "widest", "--quiet")
    assert code == 1 and "infeasible" in text


def _rooms(tmp_path, pocket: bool):
    """Two 3.0 x 3.3 m rooms (10 cm pixels) joined by a 0.4 m doorway; with ``pocket``, one
    big room with a 0.7 m square alcove behind a 0.3 m neck in its top wall."""
    cells = np.full((40, 80), OCCUPIED, np.uint8)
    cells[2:38, 2:78] = FREE
    if pocket:
        cells[2:38, 40:43] = FREE
        cells[0:2, 10:13] = FREE            # the neck, through the top wall ...
        cells = np.vstack([np.full((8, 80), OCCUPIED, np.uint8), cells])
        cells[8:10, 10:13] = FREE
        cells[1:8, 8:15] = FREE             # ... into the alcove above it
    else:
        cells[5:35, 40:43] = OCCUPIED
        cells[2:5, 40:43] = OCCUPIED
        cells[35:38, 40:43] = OCCUPIED
        cells[18:22, 40:43] = FREE          # the doorway
    return write_map(tmp_path / ("pocket.yaml" if pocket else "rooms.yaml"), cells, 0.1,
                     (0.0, 0.0, 0.0))


def test_at_picks_the_piece_a_radius_leaves(capsys, tmp_path):
    """A radius wider than the doorway splits the free space: the error names --at, and
    --at X,Y plans in the piece holding that point (rc 0 or 1: an answer either way)."""
    y = _rooms(tmp_path, pocket=False)
    code, _out, err = _run(capsys, "plan", y, "--radius", 0.3, "--start", "e0", "--goal", "e2",
                           "--quiet")
    assert code == 2 and "splits the free region into 2 pieces" in err and "--at X,Y" in err
    assert err.count("\n") == 1
    out = tmp_path / "left.json"
    code, _text, err = _run(capsys, "plan", y, "--radius", 0.3, "--at", "1.0,1.5", "--start",
                            "e0", "--goal", "e2", "--objective", "widest", "--json", out,
                            "--quiet")
    assert code in (0, 1), err
    xs = np.array(json.loads(out.read_text())["environment"]["outer"])[:, 0]
    assert xs.max() < 4.0                    # the left room only
    code, _out, err = _run(capsys, "plan", y, "--radius", 0.3, "--at", "0.3,1.5", "--start",
                           "e0", "--goal", "e2", "--quiet")      # free, 0.1 m off the wall
    assert code == 2 and "within radius 0.3 m of a wall" in err
    code, _out, err = _run(capsys, "plan", y, "--radius", 0.3, "--at", "4.05,1.0", "--start",
                           "e0", "--goal", "e2", "--quiet")      # in the wall between rooms
    assert code == 2 and "at (4.05, 1) is not in the free region" in err
    code, _out, err = _run(capsys, "plan", y, "--radius", 0.3, "--at", "100,100", "--start",
                           "e0", "--goal", "e2", "--quiet")
    assert code == 2 and "at (100, 100) is not in the free region" in err
    code, _out, err = _run(capsys, "plan", y, "--at", "1,x", "--quiet")
    assert code == 2 and "is not X,Y" in err
    code, _out, err = _run(capsys, "plan", y, "--at", "1.0,1.5", "--start", "e0", "--goal",
                           "e2", "--quiet")
    assert code == 2 and "give --radius R too" in err and err.count("\n") == 1


def test_a_speck_the_radius_leaves_does_not_split_a_map(capsys, tmp_path):
    """An alcove behind a neck narrower than the disc leaves a speck of free space smaller
    than the map's import min area: noise, as synth import drops it, not a second piece."""
    from synth.cli.robot_options import robot_for
    from synth.model_files import load_environment
    from synth.robot import robot_environment

    y = _rooms(tmp_path, pocket=True)
    env = load_environment(str(y))
    with pytest.raises(Exception, match="splits the free region into 2 pieces"):
        robot_environment(env, radius=0.25)            # a model: every piece counts
    import argparse

    r = robot_for(str(y), env, argparse.Namespace(radius=0.25, clearance=None, at=None))
    assert r.env.outer[:, 1].max() < 3.8               # the room, not the alcove above it
    code, _out, err = _run(capsys, "plan", y, "--radius", 0.25, "--start", "e0", "--goal",
                           "e2", "--quiet")
    assert code in (0, 1), err


def test_plot_on_a_map_draws_every_objective(capsys, tmp_path, slanted):
    """On a map, --plot draws each objective's plan over the map image, one panel each (it
    drew the first objective's only), titled with the objective."""
    from PIL import Image

    png = tmp_path / "p.png"
    code, _text, err = _run(capsys, "plan", slanted, "--start", "0:0.3:0.6", "--goal", "e2",
                            "--plot", png, "--quiet")
    assert code in (0, 1), err
    w, h = Image.open(png).size
    assert w > 2.5 * h  # two map panels side by side (one is about 1.5 wide a height)
