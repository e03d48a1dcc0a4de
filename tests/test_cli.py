"""The ``synth`` command line (the synth/cli/ package), run in-process."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from synth.cli import _MODULES, COMMANDS, build_parser, command_module, main
from synth.model_files import environment_from_dict, load_environment


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _assert_one_line_error(code, out, err, *words):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("synth: error: ")
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])


# ---------------------------------------------------------------------------- show
def test_show_prints_summary(capsys):
    code, out, err = _run(capsys, "show", "two_rooms")
    assert code == 0 and not err
    assert "name: two_rooms" in out
    assert "vertices: 11" in out and "edges: 11" in out and "holes: 0" in out
    # The paper's vertices (Figs. 11-13), perimeter summed here independently.
    ring = [(0, 0), (800, 0), (800, 200), (1700, 300), (2160, -160), (2720, 400), (2160, 960),
            (1700, 500), (800, 600), (800, 800), (0, 800)]
    perimeter = sum(math.dist(a, b) for a, b in zip(ring, ring[1:] + ring[:1], strict=True))
    assert f"perimeter: {perimeter:.6g}" in out


def test_show_holes_and_json(capsys, tmp_path):
    out_json = tmp_path / "env.json"
    code, out, _ = _run(capsys, "show", "two_holes", "--json", str(out_json))
    assert code == 0 and "holes: 2" in out and "edges: 11" in out
    data = json.loads(out_json.read_text())
    back = environment_from_dict(data)
    env = load_environment("two_holes")
    np.testing.assert_array_equal(back.outer, env.outer)
    assert data["holes"] == [h.tolist() for h in env.holes]  # oriented (clockwise) holes


def test_show_accepts_a_path_and_reorients(capsys, tmp_path):
    p = tmp_path / "cw.json"
    p.write_text(json.dumps({"outer": [[0, 0], [0, 5], [5, 5], [5, 0]]}))
    out_json = tmp_path / "oriented.json"
    code, out, _ = _run(capsys, "show", str(p), "--json", str(out_json))
    assert code == 0 and "name: cw" in out and "perimeter: 20" in out
    assert json.loads(out_json.read_text())["outer"] == [[0, 0], [5, 0], [5, 5], [0, 5]]


def test_show_plot_png_and_svg(capsys, tmp_path):
    for suffix in ("png", "svg"):
        path = tmp_path / f"fig.{suffix}"
        code, out, _ = _run(capsys, "show", "l_shape", "--plot", str(path))
        assert code == 0 and path.stat().st_size > 1000
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in (tmp_path / "fig.svg").read_bytes()[:2000]


# ------------------------------------------------------------------------ simulate
def test_simulate_fixed_square_table(capsys, tmp_path):
    out_json = tmp_path / "sim.json"
    code, out, err = _run(capsys, "simulate", "square", "--rule", "fixed", "--theta", "0.4",
                          "--start", "0:30", "--bounces", "6", "--json", str(out_json))
    assert code == 0 and not err
    rows = [line.split() for line in out.splitlines() if line[:4].strip().isdigit()]
    assert [int(r[0]) for r in rows] == list(range(7))
    assert [int(r[1]) for r in rows] == [0, 1, 2, 3, 0, 1, 2]  # Lemma 3: round the square
    # First bounce by hand: from (30, 0) at 0.4 rad the ray meets x = 100 at 70 tan 0.4.
    assert float(rows[1][2]) == pytest.approx(70 * math.tan(0.4), rel=1e-4)
    assert "robots: 1, alive: 1" in out
    data = json.loads(out_json.read_text())
    assert data["rule"] == {"kind": "fixed", "theta": 0.4, "interval": None}
    assert data["bounces"] == 6 and data["robots"] == 1 and data["seed"] == 0
    assert data["segments"][0] == [0, 1, 2, 3, 0, 1, 2]
    assert data["points"][0][1][0] == pytest.approx(100.0)
    assert data["points"][0][1][1] == pytest.approx(70 * math.tan(0.4))
    assert all(h == pytest.approx(0.4) for h in data["headings"][0])


def test_simulate_segment_ids_are_those_of_the_partition(capsys, tmp_path):
    from synth.partitioning import partition

    env = load_environment("l_shape")
    part = partition(env)
    seg = int(np.argmax(part.seg_offset))  # a segment that does not start its edge
    assert part.seg_offset[seg] > 0
    pos = 0.5 * float(part.seg_length[seg])
    out_json = tmp_path / "sim.json"
    code, _, err = _run(capsys, "simulate", "l_shape", "--rule", "specular", "--heading", "1.2",
                        "--start", f"{seg}:{pos}", "--bounces", "3", "--json", str(out_json))
    assert code == 0, err
    data = json.loads(out_json.read_text())
    assert data["segments"][0][0] == seg
    assert data["segment_positions"][0][0] == pytest.approx(pos)
    assert data["edges"][0][0] == int(part.seg_edge[seg])
    assert data["edge_positions"][0][0] == pytest.approx(part.seg_offset[seg] + pos)
    expected = part.point_at(seg, pos)
    np.testing.assert_allclose(data["points"][0][0], expected)


def test_simulate_many_robots_interval_and_plot(capsys, tmp_path):
    fig = tmp_path / "roll.png"
    code, out, err = _run(capsys, "simulate", "two_rooms", "--rule", "relative", "--interval",
                          "0.5", "1.0", "--start", "3", "--bounces", "10", "--robots", "50",
                          "--seed", "4", "--plot", str(fig))
    assert code == 0, err
    assert "robots: 50, alive: 50, escaped: 0" in out
    assert "final segment (count):" in out
    assert fig.stat().st_size > 1000
    again = _run(capsys, "simulate", "two_rooms", "--rule", "relative", "--interval", "0.5",
                 "1.0", "--start", "3", "--bounces", "10", "--robots", "50", "--seed", "4")
    assert again[1].splitlines()[:12] == out.splitlines()[:12]  # same seed, same table


# ------------------------------------------------------------------------ generate
@pytest.mark.parametrize(("argv", "check"), [
    (["star", "--n", "15", "--seed", "3"], lambda env: env.n_edges == 15),
    (["rooms", "--rooms", "4", "--seed", "1"], lambda env: not env.holes),
    (["worst-case", "--t", "3"], lambda env: env.n_edges == 14 and env.reflex().sum() == 6),
])
def test_generate_writes_loadable_model(capsys, tmp_path, argv, check):
    out = tmp_path / "gen.json"
    code, text, err = _run(capsys, "generate", *argv, "--out", str(out))
    assert code == 0, err
    assert f"wrote {out}" in text
    env = load_environment(out)
    assert check(env)
    assert "synth.generate" in env.source


def test_generate_is_deterministic(capsys, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for p in (a, b):
        assert _run(capsys, "generate", "star", "--n", "12", "--seed", "7", "--out", str(p))[0] == 0
    assert a.read_text() == b.read_text()


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(("argv", "words"), [
    (["show", "no_such_model"], ["unknown model 'no_such_model'"]),
    (["show", "missing.json"], ["missing.json", "no such file"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start", "9:1",
      "--bounces", "3"], ["--start 9:1", "segment 9 does not exist", "0..3"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start", "0:101",
      "--bounces", "3"], ["position 101", "segment 0", "length 100"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start", "0:-1",
      "--bounces", "3"], ["position -1"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start", "x:1",
      "--bounces", "3"], ["SEG must be an integer"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start", "0:abc",
      "--bounces", "3"], ["POS must be a number"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "3.2", "--start", "0:1",
      "--bounces", "3"], ["--theta", "not in (0, pi)"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0", "--start", "0:1",
      "--bounces", "3"], ["--theta", "not in (0, pi)"]),
    (["simulate", "square", "--rule", "fixed", "--interval", "0.5", "4", "--start", "0:1",
      "--bounces", "3"], ["--interval"]),
    (["simulate", "square", "--rule", "fixed", "--interval", "0.5", "0.2", "--start", "0:1",
      "--bounces", "3"], ["LO > HI"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--heading", "-1",
      "--start", "0:1", "--bounces", "3"], ["--heading"]),
    (["simulate", "square", "--rule", "fixed", "--start", "0:1", "--bounces", "3"],
     ["exactly one of --theta, --interval"]),
    (["simulate", "square", "--rule", "specular", "--start", "0:1", "--bounces", "3"],
     ["--heading"]),
    (["simulate", "square", "--rule", "bouncy", "--theta", "0.4", "--start", "0:1",
      "--bounces", "3"], ["--rule", "invalid choice"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start", "0:1"],
     ["--bounces"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start", "0:1",
      "--bounces", "-2"], ["--bounces"]),
    (["simulate", "square", "--rule", "fixed", "--theta", "0.4", "--start", "0:1",
      "--bounces", "2", "--robots", "0"], ["--robots"]),
    (["generate", "star", "--n", "2", "--out", "x.json"], ["n must be an integer >= 3"]),
    (["generate", "star", "--irregularity", "2", "--out", "x.json"], ["irregularity"]),
    (["generate", "hexagon", "--out", "x.json"], ["invalid choice"]),
    (["generate", "star"], ["--out"]),
    (["frobnicate"], ["invalid choice"]),
    ([], ["required"]),
])
def test_bad_input_is_one_line_exit_2(capsys, argv, words):
    code, out, err = _run(capsys, *argv)
    _assert_one_line_error(code, out, err, *words)


def test_bad_files_are_one_line_exit_2(capsys, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"outer": [[0, 0], [1, 0]')
    _assert_one_line_error(*_run(capsys, "show", str(bad)), str(bad), "malformed JSON")
    cross = tmp_path / "cross.json"
    cross.write_text(json.dumps({"outer": [[0, 0], [2, 2], [2, 0], [0, 2]]}))
    _assert_one_line_error(*_run(capsys, "show", str(cross)), str(cross), "(1, 1)")
    wkt = tmp_path / "bad.wkt"
    wkt.write_text("POLYGON ((0 0, 1")
    _assert_one_line_error(*_run(capsys, "simulate", str(wkt), "--rule", "fixed", "--theta",
                                 "0.3", "--start", "0:1", "--bounces", "2"), "malformed WKT")


def test_unwritable_outputs_are_one_line_exit_2(capsys, tmp_path):
    missing_dir = tmp_path / "no" / "such" / "dir"
    _assert_one_line_error(*_run(capsys, "show", "square", "--json", str(missing_dir / "a.json")),
                           "cannot write")
    # PDF is a figure format now (issue 14); an unknown suffix is still refused.
    _assert_one_line_error(*_run(capsys, "show", "square", "--plot", str(tmp_path / "a.gif")),
                           "a.gif", ".png, .svg or .pdf")
    _assert_one_line_error(*_run(capsys, "generate", "worst-case", "--out",
                                 str(missing_dir / "w.json")), "cannot write")


def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    assert "simulate" in capsys.readouterr().out


def test_commands_registry_shape():
    # Each command is a module with add_parser and run; the parser knows every one of them.
    assert set(COMMANDS) >= {"show", "simulate", "generate"}
    for name in COMMANDS:
        module = command_module(name)
        assert module.__name__ == f"synth.cli.{_MODULES.get(name, name)}"
        assert callable(module.add_parser) and callable(module.run)
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert list(sub.choices) == list(COMMANDS)
    assert all(sub.choices[name].get_default("_run") is command_module(name).run
               for name in COMMANDS)


def test_a_command_imports_only_its_own_module():
    # `synth plan` must start about as fast as numpy + shapely + networkx: no other command
    # module, no cvxpy/CasADi (patrol, funnel NLP) and no matplotlib unless a figure is written.
    import subprocess
    import sys

    code = ("import sys\n"
            "from synth.cli import main\n"
            "assert main(['plan', 'square', '--start', '0', '--goal', '2']) == 0\n"
            "loaded = {m.split('.')[0] for m in sys.modules} | set(sys.modules)\n"
            "bad = {'matplotlib', 'cvxpy', 'casadi', 'synth.plot', 'synth.cli.patrol',\n"
            "       'synth.cli.show', 'synth.cli.localize'} & loaded\n"
            "assert not bad, sorted(bad)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def test_full_and_lean_parsers_agree(capsys):
    # main() builds only the running command's parser; the errors and help that depend on the
    # other commands must read as with the full parser.
    _assert_one_line_error(*_run(capsys, "frobnicate"),
                           "invalid choice: 'frobnicate' (choose from 'plan', 'show'")
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for name in COMMANDS:
        assert name in text
    assert "guaranteed navigation plan from a start set to a goal set" in text
    assert "stable patrol cycle visiting walls in order" in text
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("synth ")


def test_every_option_help_states_its_default():
    """Issue 14: every option's --help states its default (or that it is required, or has
    none); flags say what they switch."""
    import argparse

    from synth.cli import build_parser

    ap = build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, p in sub.choices.items():
        for a in p._actions:
            if not a.option_strings or "-h" in a.option_strings:
                continue
            text = (a.help or "").lower()
            flag = isinstance(a, (argparse._StoreTrueAction, argparse._StoreFalseAction))
            if not text or not (flag or a.required or "default" in text
                                or "required" in text):
                missing.append(f"{name} {a.option_strings[0]}")
    assert missing == []
