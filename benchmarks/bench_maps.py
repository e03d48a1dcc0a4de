"""Real robot maps: import time, polygon size, Hausdorff, and the bounce graph on top.

For each map in ``../shared/maps`` (found beside the repository or one folder further up,
as from a git worktree): the import (YAML + image -> Environment, best of ``--reps``), its
vertices and holes after simplification, the measured Hausdorff distance to the pixel
boundary, the partition's segment count and the bounce graph's build time and arcs (in a
child process with a time limit: a large map may take long), and a figure of the polygon
over the map image in ``benchmarks/reports/bench_maps_<name>.png``. A map that cannot be
imported is reported with its one-line error.

Usage: ``python benchmarks/bench_maps.py [--reps 3] [--graph-timeout 600]``
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import time
from pathlib import Path

import numpy as np
import PIL
import shapely
import yaml

import synth
from synth.errors import SynthError
from synth.map_import import import_map
from synth.plot import plot_map_import, save_figure

REPORTS = Path(__file__).resolve().parent / "reports"


def shared_maps() -> Path | None:
    for parent in Path(__file__).resolve().parents[1:]:
        if (parent / "shared" / "maps").is_dir():
            return parent / "shared" / "maps"
    return None


def _graph_child(env, queue) -> None:
    from synth.graph import bounce_graph, graph_stats
    from synth.partitioning import partition

    t0 = time.perf_counter()
    part = partition(env)
    t1 = time.perf_counter()
    queue.put(("partition", t1 - t0, part.n_segments))
    G = bounce_graph(part)
    st = graph_stats(G)
    queue.put(("graph", time.perf_counter() - t1, st.n_arcs, st.n_safe_arcs))


def graph_measure(env, timeout: float) -> dict:
    """Partition and graph in a child process; what finished within ``timeout`` seconds."""
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_graph_child, args=(env, queue))
    t0 = time.perf_counter()
    proc.start()
    out: dict = {}
    while time.perf_counter() - t0 < timeout:
        try:
            msg = queue.get(timeout=1.0)
        except Exception:  # queue.Empty: keep waiting
            if not proc.is_alive() and queue.empty():
                break
            continue
        if msg[0] == "partition":
            out.update(partition_s=msg[1], segments=msg[2])
        else:
            out.update(graph_s=msg[1], arcs=msg[2], safe_arcs=msg[3])
            break
    if proc.is_alive():
        proc.terminate()  # our own child, by its handle
        out["timeout_s"] = timeout
    proc.join()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="timed imports; the best is kept")
    ap.add_argument("--graph-timeout", type=float, default=600.0, metavar="S")
    args = ap.parse_args()
    print(f"# synth {synth.__version__}, numpy {np.__version__}, shapely {shapely.__version__}"
          f", pillow {PIL.__version__}, pyyaml {yaml.__version__}, python "
          f"{platform.python_version()}, {platform.machine()}, {os.cpu_count()} cores; "
          f"import best of {args.reps}")
    folder = shared_maps()
    if folder is None:
        print("# ../shared/maps not present: nothing to measure")
        return
    print(f"# maps from {folder}")
    REPORTS.mkdir(exist_ok=True)
    for path in sorted(folder.glob("*.yaml")):
        try:
            best, imp = None, None
            for _ in range(args.reps):
                t0 = time.perf_counter()
                imp = import_map(path)
                dt = time.perf_counter() - t0
                best = dt if best is None else min(best, dt)
        except SynthError as exc:
            print(f"{path.name}: error: {exc}")
            continue
        env = imp.env
        h, w = imp.grid.shape
        px = imp.pixel_polygon
        px_vertices = len(px.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in px.interiors)
        print(f"{path.name}: {w}x{h} px at {imp.resolution:g} m/px, import {best:.3f} s")
        print(f"  pixel boundary: {px_vertices} vertices, {len(px.interiors)} holes; "
              f"{imp.holes_dropped} holes < {imp.min_area:.3g} m² dropped, "
              f"{imp.pinches_closed} corner pinches closed, bounded={imp.bounded}")
        print(f"  simplified (bound {imp.simplify:g} m): {env.n_edges} vertices, "
              f"{len(env.holes)} holes, Hausdorff {imp.hausdorff:.4g} m, "
              f"area {env.polygon().area:.1f} m², {int(env.reflex().sum())} reflex vertices")
        ax = plot_map_import(imp)
        fig_path = REPORTS / f"bench_maps_{path.stem}.png"
        save_figure(ax.figure, fig_path)
        print(f"  figure {fig_path.relative_to(REPORTS.parent.parent)}")
        g = graph_measure(env, args.graph_timeout)
        if "partition_s" in g:
            print(f"  partition {g['partition_s']:.2f} s, {g['segments']} segments")
        if "graph_s" in g:
            print(f"  bounce graph {g['graph_s']:.1f} s, {g['arcs']} arcs, "
                  f"{g['safe_arcs']} safe")
        elif "timeout_s" in g:
            stage = "bounce graph" if "partition_s" in g else "partition (Algorithm 1)"
            print(f"  {stage}: not done within {g['timeout_s']:.0f} s (stopped)")
        else:
            print("  bounce graph: the child process ended without a result")


if __name__ == "__main__":
    main()
