"""Sweep throughput (in-process, 1 and 2 Dask workers) and the paper's experiment at 10x.

``python benchmarks/bench_sweep.py`` times the same small sweep in-process and on a Dask
``LocalCluster`` of 1 and 2 workers and prints environments per second and the overhead
per task (wall time on Dask minus the tasks' own compute time, per task), with provenance.

``python benchmarks/bench_sweep.py --paper DIR`` runs (or, with the same DIR, resumes) the
paper's §7.3-7.4 experiment at ten times its size: the paper's generator and single random
stream (``random.seed(0)``), n = 20, the 5 x 5 irregularity x spikiness grid, 100 polygons
per cell, two sampled edge-to-edge queries per polygon; then writes the report to
``benchmarks/reports/sweep_paper/`` with the reference implementation's own grid (the same
stream's first 250 polygons, ``../shared/reference``) beside it, and checks that those 250
polygons' partitions have the reference's segment counts.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from synth import __version__
from synth.sweep import SweepOptions, read_table, run_sweep
from synth.sweep_report import write_report

HERE = Path(__file__).resolve().parent
SHARED = HERE.parents[1] / "shared"
PAPER_SPEC = ("star:convention=paper:n=20:irregularity=0.1..0.4/5:spikiness=0.1..0.5/5:"
              "repeats=100:chain=0")
PAPER_OPTIONS = SweepOptions(queries="pairs=2:seed=0", objectives=("fewest", "widest",
                                                                    "constant"))


def throughput(tmp: Path) -> None:
    spec = "star:convention=paper:n=20:irregularity=0.1,0.25:spikiness=0.1,0.3:seeds=0..9"
    opts = SweepOptions(queries="pairs=2:seed=0")
    print(f"synth {__version__}, {platform.python_version()}, {os.cpu_count()} CPUs, "
          f"{platform.platform()}")
    print(f"SPEC {spec}; options {opts.to_dict()}")
    print(f"{'executor':<12} {'envs':>5} {'wall s':>8} {'env/s':>7} {'task s':>8} "
          f"{'overhead/task ms':>17}")
    for w in (0, 1, 2):
        t0 = time.perf_counter()
        res = run_sweep(spec, tmp / f"w{w}", options=opts, workers=w)
        wall = time.perf_counter() - t0
        qs = read_table(tmp / f"w{w}" / "queries")
        # The tasks' own compute: graph plus queries, as measured inside each task.
        task = sum(r["time_graph_s"] or 0 for r in res.environments) + sum(
            (q[f"time_{o}_s"] or 0) for q in qs for o in opts.objectives)
        n = len(res.environments)
        par = max(w, 1)
        over = (wall - task / par) / n * 1e3
        print(f"{'in-process' if w == 0 else f'dask x{w}':<12} {n:>5} {wall:8.2f} "
              f"{n / wall:7.2f} {task:8.2f} {over:17.1f}")


def paper(folder: Path) -> None:
    def progress(done, total, elapsed):
        if done % 250 == 0 or done == total:
            print(f"  {done}/{total} in {elapsed:.0f} s", flush=True)

    res = run_sweep(PAPER_SPEC, folder, options=PAPER_OPTIONS, workers=2, resume=True,
                    progress=progress)
    print(f"paper sweep: {len(res.environments)} environments, {res.computed} computed, "
          f"{res.cached} resumed; {res.provenance['counts']['by_status']}")
    reference = None
    exp_path = SHARED / "reference" / "bounce_viz" / "ijrr_experiments.json"
    notes = []
    if exp_path.exists():
        exp = json.loads(exp_path.read_text())["experiments_seed0_process_isolated"]
        reference = {"title": "reference implementation, the same stream's first 250 polygons "
                              "(10 per cell, bounce_viz master)",
                     "irregularity": exp["rows_irregularity"],
                     "spikiness": exp["cols_spikeyness"],
                     "mean_unreachable": exp["mean_frac_unreachable"],
                     "mean_scc": exp["mean_scc"], "mean_wcc": exp["mean_wcc"]}
        agree = differ = 0
        for row, p in zip(res.environments[:250], exp["per_polygon"], strict=True):
            if row["status"] == "ok" and p.get("status") == "ok":
                if row["segments"] == p["n_partitioned"]:
                    agree += 1
                else:
                    differ += 1
        notes.append(f"The first 250 polygons are the reference run's (same stream): "
                     f"partition segment counts agree on {agree}, differ on {differ} of the "
                     f"polygons both processed.")
        print(notes[-1])
    out = HERE / "reports" / "sweep_paper"
    notes.append("The paper's Figs. 15/16 are images; its text says at least 95 % of the "
                 "boundary is reachable on average in every cell and usually less than 5 % is "
                 "unreachable. The reference grid shown is the authors' code run on this "
                 "stream's first 10 polygons per cell.")
    for path in write_report(folder, out, reference=reference, notes=tuple(notes)):
        print(f"wrote {path}")
    prov = dict(res.provenance, notes=notes)
    (out / "sweep.json").write_text(json.dumps(prov, indent=1) + "\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paper", metavar="DIR", help="run the paper's experiment at 10x into DIR")
    ap.add_argument("--tmp", default="/tmp/bench_sweep", help="scratch folder")
    args = ap.parse_args()
    if args.paper:
        paper(Path(args.paper))
    else:
        throughput(Path(args.tmp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
