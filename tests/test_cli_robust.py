"""Issue 14: the command line as a new user meets it — checked before computing, one line per
bad input, honest exit codes, ``-`` for standard streams, formats by suffix, honest simulate."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest

import synth.cli as cli
from synth.cli import main
from synth.model_files import load_environment


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(code, err, needle, status=2):
    assert code == status, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("synth: "), err
    assert "Traceback" not in err
    assert needle in lines[0], (needle, lines[0])


@pytest.mark.parametrize("argv, needle", [
    (["patrol", "square", "--edges", ""], "--edges: empty list"),
    (["patrol", "square", "--edges", "3,4,,5"], "'3,4,,5': item 3 is empty"),
    (["patrol", "square", "--edges", "0,x"], "'x' is not an integer"),
    (["patrol", "square", "--edges", "0,-1"], "-1 is negative"),
    (["patrol", "square", "--segments", "0,,1"], "item 2 is empty"),
    (["patrol", "square", "--edges", "0,1,2,3", "--rho", "1.5"], "1.5 is not in (0, 1)"),
    (["patrol", "square", "--edges", "0,1,2,3", "--epsilon", "-1"], "must be a positive"),
    (["plan", "square", "--start", "0", "--goal", "2", "--plot", "x.gif"], "use .png, .svg"),
    (["generate", "star", "--out", "x.txt"], "use .json, .geojson, .wkt"),
    (["plan", "square", "--start", "e9", "--goal", "2"], "--start e9: edge e9 does not exist"),
])
def test_bad_arguments_are_one_line_exit_2(capsys, argv, needle):
    code, _, err = _run(capsys, *argv)
    _one_line(code, err, needle)


def test_unwritable_json_is_refused_before_the_graph_is_built(capsys, tmp_path, monkeypatch):
    import synth.cli.patrol as patrol_cli

    called = []
    monkeypatch.setattr(patrol_cli, "graph_for", lambda env, args: called.append(1))
    code, _, err = _run(capsys, "patrol", "square", "--edges", "0,1,2,3", "--json",
                        str(tmp_path / "missing" / "p.json"))
    _one_line(code, err, "cannot write: folder")
    assert called == []  # nothing was computed
    (tmp_path / "d").mkdir()
    code, _, err = _run(capsys, "show", "square", "--json", str(tmp_path / "d"))
    _one_line(code, err, "cannot write: it is a folder")


@pytest.mark.parametrize("start, goal, needle", [
    ("e1:0:200", "2", "--start e1:0:200: [0, 200] is not an interval inside edge e1 (length 100)"),
    ("0", "e2:50:50", "--goal e2:50:50: [50, 50] is not an interval inside edge e2"),
    ("e9", "2", "--start e9: edge e9 does not exist"),
])
def test_bad_edge_sets_are_refused_before_the_graph_is_built(capsys, monkeypatch, start,
                                                             goal, needle):
    """An edge that does not exist, or an interval outside its edge (a goal of one point),
    is refused from the environment alone: on a real map the graph takes seconds."""
    import synth.cli.plan as plan_cli

    called = []
    monkeypatch.setattr(plan_cli, "graph_for", lambda env, args, **kw: called.append(1))
    code, _, err = _run(capsys, "plan", "square", "--start", start, "--goal", goal)
    _one_line(code, err, needle)
    assert called == []


def test_bad_patrol_start_edge_is_refused_before_the_graph_is_built(capsys, monkeypatch):
    import synth.cli.patrol as patrol_cli

    called = []
    monkeypatch.setattr(patrol_cli, "graph_for", lambda env, args, **kw: called.append(1))
    code, _, err = _run(capsys, "patrol", "square", "--edges", "0,1,2,3", "--start",
                        "e0:-5:10")
    _one_line(code, err, "--start e0:-5:10: [-5, 10] is not an interval inside edge e0")
    assert called == []


def test_huge_coordinates_are_refused_in_one_line(capsys, tmp_path, recwarn):
    p = tmp_path / "huge.json"
    p.write_text(json.dumps({"outer": [[0, 0], [1e300, 0], [1e300, 1e300], [0, 1e300]]}))
    code, _, err = _run(capsys, "plan", str(p), "--start", "0", "--goal", "2")
    _one_line(code, err, "is too large: synth squares coordinates")
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_lonlat_geojson_is_refused(capsys, tmp_path):
    ring = [[13.40, 52.52], [13.401, 52.52], [13.401, 52.521], [13.40, 52.521], [13.40, 52.52]]
    p = tmp_path / "berlin.geojson"
    p.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    code, _, err = _run(capsys, "show", str(p))
    _one_line(code, err, "look like longitude/latitude degrees")
    named = {"type": "Feature", "crs": {"type": "name", "properties": {
        "name": "urn:ogc:def:crs:EPSG::4326"}}, "properties": {},
        "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [5, 0], [5, 5], [0, 0]]]}}
    p.write_text(json.dumps(named))
    code, _, err = _run(capsys, "show", str(p))
    _one_line(code, err, "longitude/latitude degrees (crs urn:ogc:def:crs:EPSG::4326)")
    # Stating the units takes the model at its word; a floor plan near the origin passes.
    stated = {"type": "Feature", "properties": {"units": "km"},
              "geometry": {"type": "Polygon", "coordinates": [ring]}}
    p.write_text(json.dumps(stated))
    code, out, _ = _run(capsys, "show", str(p))
    assert code == 0 and "units: km" in out


def test_internal_error_is_one_line_exit_3(capsys, monkeypatch):
    import synth.cli.show as show_cli

    def boom(*a, **k):
        raise RuntimeError("kaboom\nsecond line")

    monkeypatch.setattr(show_cli, "partition", boom)
    code, _, err = _run(capsys, "show", "square")
    _one_line(code, err, "internal error: RuntimeError: kaboom", status=3)
    assert "please report" in err


def test_ctrl_c_is_exit_130(capsys, monkeypatch):
    import synth.cli.show as show_cli

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(show_cli, "partition", interrupted)
    code, _, err = _run(capsys, "show", "square")
    assert code == 130 and err.strip() == "synth: interrupted"


def test_closed_pipe_is_quiet():
    # `synth show office | head -1`: the reader leaves early; no traceback, status 0.
    proc = subprocess.run(f"{sys.executable} -m synth.cli show office | head -1", shell=True,
                          capture_output=True, text=True, timeout=120)
    assert proc.stdout.strip() == "name: office"
    assert "Traceback" not in proc.stderr and "Error" not in proc.stderr


def test_stdin_model_and_stdout_json(capsys, monkeypatch):
    text = json.dumps({"outer": [[0, 0], [10, 0], [10, 10], [0, 10]], "units": "m"})
    monkeypatch.setattr(sys, "stdin", io.StringIO(text))
    code, out, err = _run(capsys, "show", "-", "--json", "-")
    assert code == 0
    data = json.loads(out)  # stdout holds the JSON alone; the summary went to stderr
    assert data["kind"] == "environment" and data["units"] == "m"
    assert "name: stdin" in err and "units: m" in err


@pytest.mark.parametrize("suffix", [".json", ".geojson", ".wkt"])
def test_generate_writes_the_format_its_suffix_names(capsys, tmp_path, suffix):
    out = tmp_path / f"star{suffix}"
    code, _, _ = _run(capsys, "generate", "star", "--n", "12", "--out", str(out))
    assert code == 0
    text = out.read_text()
    assert text.startswith("POLYGON") == (suffix == ".wkt")
    if suffix == ".geojson":
        assert json.loads(text)["type"] == "Feature"
    assert load_environment(out).n_edges == 12  # reads back


@pytest.mark.parametrize("suffix, magic", [(".pdf", b"%PDF"), (".png", b"\x89PNG"),
                                            (".svg", b"<?xml")])
def test_figure_formats_by_suffix(capsys, tmp_path, suffix, magic):
    out = tmp_path / f"f{suffix}"
    code, _, _ = _run(capsys, "show", "l_shape", "--plot", str(out))
    assert code == 0 and out.read_bytes().startswith(magic)


def test_models_lists_the_builtins(capsys):
    code, out, _ = _run(capsys, "models")
    assert code == 0
    names = [line.split()[0] for line in out.splitlines()[1:]]
    from synth.model_files import model_names

    assert names == model_names()


# ------------------------------------------------------------------- honest simulate
def _plan_file(capsys, tmp_path, name="plan.json"):
    out = tmp_path / name
    code, _, _ = _run(capsys, "plan", "two_rooms", "--start", "0", "--goal", "16",
                      "--objective", "widest", "--json", str(out))
    assert code == 0
    return out


def test_simulate_recertifies_a_tampered_plan(capsys, tmp_path):
    out = _plan_file(capsys, tmp_path)
    data = json.loads(out.read_text())
    assert data["certified"] is True
    data["stages"][1]["actions"] = [0.3, 2.9]  # far wider than safe; "certified" left true
    out.write_text(json.dumps(data))
    code, text, _ = _run(capsys, "simulate", str(out), "--robots", "500")
    assert code == 1
    lines = text.splitlines()
    assert lines[0].startswith("certificate: FAILED: stage 1")
    assert "(the file claims certified: yes)" in lines[0]
    table = "\n".join(lines[1:])
    assert "certified: NO" in table and "certified: yes" not in table
    assert lines[-1].startswith("verdict: FAILED")


def test_simulate_of_an_honest_plan_passes(capsys, tmp_path):
    out = _plan_file(capsys, tmp_path)
    code, text, _ = _run(capsys, "simulate", str(out), "--robots", "300")
    assert code == 0
    assert text.splitlines()[0] == "certificate: ok"
    assert text.splitlines()[-1] == "verdict: ok"


def test_simulate_patrol_and_localization_files(capsys, tmp_path):
    patrol = tmp_path / "patrol.json"
    assert _run(capsys, "patrol", "pentagon", "--edges", "0,1,2,3,4", "--json",
                str(patrol))[0] == 0
    code, text, _ = _run(capsys, "simulate", str(patrol), "--robots", "200")
    assert code == 0 and text.startswith("certificate: ok")
    loc = tmp_path / "loc.json"
    assert _run(capsys, "localize", "square", "--epsilon", "1", "--constant", "--json",
                str(loc))[0] == 0
    code, text, _ = _run(capsys, "simulate", str(loc), "--robots", "300")
    assert code == 0 and text.startswith("certificate: ok") and "failures 0" in text
    data = json.loads(loc.read_text())
    data["actions"] = [0.2, 1.4]  # not the localising interval
    loc.write_text(json.dumps(data))
    code, text, _ = _run(capsys, "simulate", str(loc), "--robots", "300")
    assert code == 1 and text.startswith("certificate: FAILED")


def test_exit_codes_are_documented_constants():
    assert (cli.EXIT_OK, cli.EXIT_NO_STRATEGY, cli.EXIT_ERROR, cli.EXIT_INTERNAL,
            cli.EXIT_INTERRUPTED) == (0, 1, 2, 3, 130)


class _Terminal(io.StringIO):
    """A stderr that says it is a terminal, so progress bars are drawn into it."""

    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize(("command", "stage"), [
    (["analyze", "office"], "arcs"),
    (["plan", "office", "--start", "e3", "--goal", "e6", "--no-cache"], "arcs"),
    (["simulate", "square", "--rule", "fixed", "--interval", "0.2", "0.4", "--start", "0",
      "--bounces", "30", "--robots", "500"], "bounces"),
    (["localize", "l_shape", "--epsilon", "1"], "merging pieces"),
    (["simulate", "PLAN", "--robots", "2000"], "bounces"),
    (["patrol", "two_rooms", "--edges", "3,4,5,6"], "invariant cycles"),
    (["plan", "doorway", "--start", "e0", "--goal", "e6", "--objective", "funnel"],
     "candidate paths"),
])
def test_progress_goes_to_a_terminal_stderr_and_quiet_silences_it(command, stage, monkeypatch,
                                                                 capsys, tmp_path):
    """Graph builds and simulations show their stages on stderr when it is a terminal, never
    on stdout; ``--quiet`` draws nothing."""
    from synth.cli import main

    if "PLAN" in command:  # a plan file written here first
        plan = tmp_path / "plan.json"
        assert main(["plan", "--objective", "widest", "--json", str(plan), "--quiet"]) == 0
        command = [str(plan) if c == "PLAN" else c for c in command]
    fake = _Terminal()
    monkeypatch.setattr(sys, "stderr", fake)
    assert main(command) == 0
    out = capsys.readouterr().out
    assert stage in fake.getvalue() and "/s" in fake.getvalue()
    assert "/s)" not in out
    quiet = _Terminal()
    monkeypatch.setattr(sys, "stderr", quiet)
    assert main([*command, "--quiet"]) == 0
    assert quiet.getvalue() == ""
