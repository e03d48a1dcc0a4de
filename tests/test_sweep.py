"""Sweeps (synth/sweep.py), their reports and the paper's star generator.

The corpus tests skip when ``../shared`` is absent; the Dask tests skip without
``dask[distributed]``. The paper's experiment at full size is ``benchmarks/bench_sweep.py``.
"""

from __future__ import annotations

import json
import os
import random
import sys
from pathlib import Path

import pytest

from synth.cli import main
from synth.errors import InvalidEnvironmentError
from synth.generate import paper_star, paper_star_ring
from synth.sweep import (
    SweepError,
    SweepOptions,
    compared_columns,
    expand_spec,
    parse_values,
    read_table,
    run_environment,
    run_sweep,
)

SMALL = "star:convention=paper:n=10:irregularity=0.1,0.4:spikiness=0.1,0.5:seeds=0..2"
OPTS = SweepOptions(queries="pairs=2:seed=3", objectives=("fewest", "widest", "constant"))


def _compared(folder, table):
    rows = read_table(Path(folder) / table)
    cols = compared_columns(rows[0]) if rows else []
    return [{c: r[c] for c in cols} for r in rows]


# ------------------------------------------------------------------ paper generator
def test_paper_star_reproduces_every_stored_reference_polygon(shared_dir):
    data = json.loads((shared_dir / "reference/bounce_viz/results.json").read_text())
    stars = [p for p in data["polygons"] if p["category"] == "random_star"]
    assert len(stars) == 72
    for p in stars:
        g = p["generator"]
        ring = paper_star_ring(random.Random(g["seed"]), g["n"], g["irregularity_argument_passed"],
                               g["spikeyness"])
        assert ring == [tuple(v) for v in p["outer"]], p["id"]  # bit for bit
        if p["family"] == "literal":  # the paper's convention: a valid draw is an environment
            if p["shapely_valid"]:
                env = paper_star(g["n"], irregularity=g["irregularity_argument_passed"],
                                 spikiness=g["spikeyness"], seed=g["seed"])
                assert env.outer.tolist() == p["outer"]
            else:
                with pytest.raises(InvalidEnvironmentError, match="rejected"):
                    paper_star(g["n"], irregularity=g["irregularity_argument_passed"],
                               spikiness=g["spikeyness"], seed=g["seed"])


def test_chained_grid_reproduces_the_papers_experiment_sequence(shared_dir):
    """experiments.py draws its 250 polygons from one stream after random.seed(0)."""
    exp = json.loads((shared_dir / "reference/bounce_viz/ijrr_experiments.json").read_text())
    polys = exp["experiments_seed0_process_isolated"]["per_polygon"]
    items = expand_spec("star:convention=paper:n=20:irregularity=0.1..0.4/5:"
                        "spikiness=0.1..0.5/5:repeats=10:chain=0")
    assert len(items) == len(polys) == 250
    rejected = 0
    for it, p in zip(items, polys, strict=True):
        meta = it.payload["meta"]
        assert (meta["repeat"], meta["irregularity"], meta["spikiness"]) == (
            p["iteration"], p["irregularity"], p["spikeyness"])
        if "outer" in it.payload:
            assert it.payload["outer"] == p["outer"], p["id"]
        else:
            rejected += 1
            assert not p["shapely_valid"] and it.payload["status"] == "rejected"
    assert rejected == sum(not p["shapely_valid"] for p in polys) > 0


def test_generate_cli_paper_convention(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["generate", "star", "--convention", "paper", "--n", "20", "--irregularity",
                 "0.1", "--spikiness", "0.1", "--seed", "0", "--out", str(out)]) == 0
    ring = json.loads(out.read_text())["outer"]
    assert ring == [list(p) for p in paper_star_ring(random.Random(0), 20, 0.1, 0.1)]
    assert main(["generate", "star", "--convention", "paper", "--n", "20", "--irregularity",
                 "0.4", "--spikiness", "0.5", "--seed", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("synth: error: paper_star(") and "rejected" in err[0]


# ------------------------------------------------------------------ SPEC
def test_spec_values_and_grid_order():
    assert parse_values("0.1..0.4/5", "i")[1] == 0.17500000000000002  # the paper's value
    assert parse_values("3", "n") == [3] and parse_values("0.5", "s") == [0.5]
    items = expand_spec("star:n=8,9:irregularity=0.1,0.2:spikiness=0.3:seeds=0..1")
    assert [i.index for i in items] == list(range(8))
    assert [(i.payload["meta"]["n"], i.payload["meta"]["seed"]) for i in items[:3]] == [
        (8, 0), (8, 1), (8, 0)]
    rooms = expand_spec("rooms:rooms=2:vertices=6:seeds=0..1")
    assert [i.label for i in rooms] == ["rooms_r2_v6_seed0", "rooms_r2_v6_seed1"]


@pytest.mark.parametrize("spec,msg", [
    ("star:n=x", "not a value"), ("star:size=3", "unknown key"), ("star:n", "KEY=VALUES"),
    ("star:repeats=3", "chain"), ("star:convention=odd", "convention"),
    ("/no/such/folder", "not a folder"), ("", "empty")])
def test_bad_spec_is_a_sweep_error(spec, msg):
    with pytest.raises(SweepError, match=msg):
        expand_spec(spec)


@pytest.mark.parametrize("argv,msg", [
    (["sweep", "star:n=x"], "is not a value"),
    (["sweep", "{empty}"], "the folder is empty"),
    (["sweep", "star:n=8", "--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask"),
    (["sweep", "star:n=8", "--objectives", "fastest"], "objectives fastest"),
])
def test_cli_bad_input_one_line_exit_2(tmp_path, capsys, argv, msg):
    if "--scheduler" in argv:
        pytest.importorskip("distributed")
    (tmp_path / "empty").mkdir()
    argv = [a.replace("{empty}", str(tmp_path / "empty")) for a in argv]
    assert main(argv + ["--out", str(tmp_path / "out"), "--workers", "0"]
                if "--scheduler" not in argv else argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("synth: error: ") and msg in err[0]


# ------------------------------------------------------------------ results
def test_environment_row_matches_graph_stats_and_queries_are_answers():
    from synth.graph import bounce_graph, graph_stats
    from synth.navigate import plan_navigation

    item = expand_spec("star:convention=paper:n=10:irregularity=0.25:spikiness=0.3:seeds=1")[0]
    row, rows = run_environment(item.payload, OPTS)
    env = paper_star(10, irregularity=0.25, spikiness=0.3, seed=1)
    G = bounce_graph(env)
    st = graph_stats(G)
    assert (row["segments"], row["arcs"], row["safe_arcs"], row["scc"], row["wcc"]) == (
        st.n_segments, st.n_arcs, st.n_safe_arcs, st.scc, st.wcc)
    assert row["unreachable_fraction"] == pytest.approx(st.unreachable_fraction)
    assert len(rows) == 2
    for q in rows:
        for obj in OPTS.objectives:
            p = plan_navigation(G, q["start"], q["goal"], objective=obj)
            assert q[f"{obj}_accuracy"] == (p.required_accuracy if p.found else None)
            assert q[f"{obj}_status"] == p.status
        if q["widest_accuracy"] is not None:  # widest maximises what fewest ties on
            assert q["widest_accuracy"] >= q["fewest_accuracy"] - 1e-12


def test_folder_with_a_bad_file_goes_on_and_the_report_lists_it(tmp_path, load_model):
    src = tmp_path / "envs"
    src.mkdir()
    for name in ("square", "l_shape"):
        (src / f"{name}.json").write_text(json.dumps(load_model(name).to_dict()))
    (src / "notes.txt").write_text("not an environment\n")
    out = tmp_path / "out"
    assert main(["sweep", str(src), "--out", str(out), "--workers", "0",
                 "--queries", "pairs=2"]) == 0
    envs = read_table(out / "environments")
    assert [(r["file"], r["status"]) for r in envs] == [
        ("l_shape.json", "ok"), ("notes.txt", "error"), ("square.json", "ok")]
    assert "notes.txt" in envs[1]["reason"]
    assert len(read_table(out / "queries")) == 4
    prov = json.loads((out / "sweep.json").read_text())
    assert prov["counts"]["by_status"] == {"error": 1, "ok": 2}
    assert {"synth", "numpy", "python"} <= set(prov["versions"]) and prov["machine"]["cpus"]
    assert main(["report", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "notes.txt" in md and "| error |" in md
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "notes.txt" in html


def test_report_heat_maps_agree_with_the_table(tmp_path):
    from synth.sweep_report import summarize

    run_sweep(SMALL, tmp_path, options=OPTS, workers=0)
    envs = read_table(tmp_path / "environments")
    s = summarize(tmp_path)
    g = s["grids"]["10"]
    assert g["irregularity"] == [0.1, 0.4] and g["spikiness"] == [0.1, 0.5]
    cell = [r for r in envs if r["irregularity"] == 0.4 and r["spikiness"] == 0.5]
    good = [r["unreachable_fraction"] for r in cell if r["status"] == "ok"]
    assert g["ok"][1][1] + g["rejected"][1][1] == 3 == len(cell)
    if good:
        assert g["worst_unreachable"][1][1] == max(good)
        assert g["mean_unreachable"][1][1] == pytest.approx(sum(good) / len(good))
    assert s["objectives"]["widest"]["total"] == 2 * sum(r["status"] == "ok" for r in envs)


def test_resume_never_recomputes_a_finished_environment(tmp_path):
    calls = []

    def counting(payload, options, key):
        calls.append(key)
        return run_environment(payload, options, key)

    spec = "star:n=8:seeds=0..3"
    first = run_sweep(spec, tmp_path, workers=0, task=counting)
    assert first.computed == 4 and len(calls) == 4
    (tmp_path / "cache" / f"{first.environments[2]['key']}.json").unlink()  # as if killed
    again = run_sweep(spec, tmp_path, workers=0, task=counting, resume=True)
    assert (again.computed, again.cached, len(calls)) == (1, 3, 5)
    assert _compared(tmp_path, "environments") == [
        {c: r[c] for c in compared_columns(r)} for r in first.environments]


def test_in_process_task_failure_is_retried_once_then_recorded(tmp_path):
    attempts: dict = {}

    def flaky(payload, options, key):
        attempts[key] = attempts.get(key, 0) + 1
        if payload["meta"]["seed"] == 0 and attempts[key] == 1:
            raise RuntimeError("transient")
        if payload["meta"]["seed"] == 1:
            raise RuntimeError("always")
        return run_environment(payload, options, key)

    res = run_sweep("star:n=8:seeds=0..2", tmp_path, workers=0, task=flaky)
    assert [r["status"] for r in res.environments] == ["ok", "failed", "ok"]
    assert "always" in res.environments[1]["reason"] and res.failed == 1
    assert sorted(attempts.values()) == [1, 2, 2]


# ------------------------------------------------------------------ Dask
def _kill_once(payload, options, key):
    """Kill this worker process the first time any task runs (a marker file remembers).

    Created atomically (O_EXCL): with a check-then-write, two workers starting tasks at the
    same moment could both see no marker and both die, and a task on two dead workers is
    (rightly) a failure with one allowed retry.
    """
    marker = Path(os.environ["SWEEP_TEST_MARKER"])  # workers inherit the test's environment
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return run_environment(payload, options, key)
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    os._exit(1)


@pytest.fixture
def by_value():
    """Workers import synth but not this test module: send its functions by value."""
    cloudpickle = pytest.importorskip("cloudpickle")
    pytest.importorskip("distributed")
    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)
    yield
    cloudpickle.unregister_pickle_by_value(module)


def test_one_and_two_dask_workers_give_the_in_process_tables(tmp_path):
    pytest.importorskip("distributed")
    run_sweep(SMALL, tmp_path / "w0", options=OPTS, workers=0)
    for w in (1, 2):
        res = run_sweep(SMALL, tmp_path / f"w{w}", options=OPTS, workers=w)
        assert res.provenance["execution"]["executor"] == "dask"
        assert res.provenance["execution"]["workers"] == w
    for table in ("environments", "queries"):
        ref = _compared(tmp_path / "w0", table)
        assert ref and _compared(tmp_path / "w1", table) == ref
        assert _compared(tmp_path / "w2", table) == ref
    pq = pytest.importorskip("pyarrow.parquet")
    a = pq.read_table(tmp_path / "w1" / "queries.parquet").drop_columns(
        [c for c in pq.read_schema(tmp_path / "w1" / "queries.parquet").names
         if c.startswith("time_")])
    b = pq.read_table(tmp_path / "w2" / "queries.parquet").select(a.column_names)
    assert a.equals(b)


def test_a_killed_worker_costs_a_retry_not_a_result(tmp_path, by_value, monkeypatch):
    marker = tmp_path / "killed"
    opts = SweepOptions(queries="none")
    monkeypatch.setenv("SWEEP_TEST_MARKER", str(marker))
    spec = "star:n=8:seeds=0..3"
    ref = run_sweep(spec, tmp_path / "ref", options=opts, workers=0)
    res = run_sweep(spec, tmp_path / "dask", options=opts, workers=2, task=_kill_once)
    assert marker.exists()  # a worker really died
    assert res.failed == 0 and [r["status"] for r in res.environments] == ["ok"] * 4
    assert _compared(tmp_path / "dask", "environments") == [
        {c: r[c] for c in compared_columns(r)} for r in ref.environments]


# ------------------------------------------------------------------ reference corpus
CELLS = {(0.1, 0.1), (0.25, 0.3), (0.4, 0.5)}


def test_paper_cells_on_the_corpus_agree_in_segment_counts(reference_dir, tmp_path):
    """The corpus' star polygons (the paper's generator, three cells of its grid, n <= 20)
    swept: every partition has as many segments as the reference's."""
    figs = {e["id"]: e for e in json.loads((reference_dir / "reference-figures.json")
                                           .read_text())}
    res = run_sweep(str(reference_dir / "models" / "rand_star_literal_n[12]0_*.json"),
                    tmp_path, workers=0)
    assert len(res.environments) >= 10
    for r in res.environments:
        ref = figs[r["label"]]["results"]["master_HEAD_152343e"]
        meta = r["label"].split("_")
        assert (float(meta[4][3:]), float(meta[5][3:])) in CELLS
        assert r["status"] == "ok" and r["segments"] == ref["n_partitioned"], r["label"]
