"""Real robot maps: import time, polygon size, Hausdorff, and the bounce graph on top.

For each map in ``../shared/maps`` (found beside the repository or one folder further up,
as from a git worktree): the import (YAML + image -> Environment, best of ``--reps``), its
vertices and holes after simplification, the measured Hausdorff distance to the pixel
boundary, the partition's segment count and the bounce graph's build time and arcs (in a
child process with a time limit: a large map may take long), and a figure of the polygon
over the map image in ``benchmarks/reports/bench_maps_<name>.png``. A map that cannot be
imported is reported with its one-line error.

Flights (issue 11, "Show"; ``--flights``, report ``benchmarks/reports/bench_maps_flights.txt``):
plans made on imported maps and flown on the occupancy grid itself
(:func:`synth.grid_sim.simulate_plan_on_grid`: ray marching through pixels). From the middle
half of each of the longest segments to each other one (widest plans of up to 8 bounces),
robots are flown for: point plans at the default clearance (the recorded Hausdorff
distance) and at clearance 0; plans for a disc of radius 0.2 m (eroded map, default
clearance) and the point plans of the same start sets, both flown as that disc. Maps: a
synthetic 8 x 6 m room with two shelves rotated by 20 degrees (every wall a staircase) and a
7.5 m crop of the shared warehouse (its full graph cannot be built yet, issue 12), both
written as ROS maps into a temporary folder.

Usage: ``python benchmarks/bench_maps.py [--reps 3] [--graph-timeout 600] [--flights]``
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
from synth.graph import bounce_graph
from synth.grid_sim import grid_world, simulate_plan_on_grid
from synth.map_import import import_map
from synth.navigate import plan_navigation
from synth.occupancy import FREE, OCCUPIED, read_occupancy, write_map
from synth.plot import plot_map_import, plot_plan_on_map, save_figure
from synth.robot import robot_environment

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


# ------------------------------------------------------------------------------ flights
SUPER = 4  # a disc is marched on pixels split 4 x 4 (its mask errs by a quarter diagonal)


def rotated_room(folder: Path, res: float = 0.05, yaw_deg: float = 20.0) -> Path:
    """An 8 x 6 m room with two 3 x 0.6 m shelves, rotated, rasterised (cell centres)."""
    from shapely import affinity
    from shapely.geometry import Polygon

    room = Polygon([(0, 0), (8, 0), (8, 6), (0, 6)])
    shelves = shapely.union_all([Polygon([(2, 1.5), (5, 1.5), (5, 2.1), (2, 2.1)]),
                                 Polygon([(3, 3.8), (6, 3.8), (6, 4.4), (3, 4.4)])])
    free = affinity.rotate(room.difference(shelves), yaw_deg, origin=(4, 3))
    minx, miny, maxx, maxy = free.bounds
    w, h = int((maxx - minx) / res) + 10, int((maxy - miny) / res) + 10
    ox, oy = minx - 5 * res, miny - 5 * res
    X, Y = np.meshgrid(ox + (np.arange(w) + 0.5) * res, oy + (h - 0.5 - np.arange(h)) * res)
    cells = np.where(shapely.contains_xy(free, X, Y), FREE, OCCUPIED).astype(np.uint8)
    return write_map(folder / "rotated_room.yaml", cells, res, (ox, oy, 0.0))


def warehouse_crop(folder: Path, src: Path, rows=(900, 1150), cols=(100, 350)) -> Path:
    """A crop of the warehouse map (its shelves), origin kept in the warehouse's frame."""
    g = read_occupancy(src)
    h = g.shape[0]
    cells = g.cells[rows[0]:rows[1], cols[0]:cols[1]]
    # The crop's lower-left pixel is (row rows[1] - 1, col cols[0]) of the full image.
    ox = g.origin[0] + cols[0] * g.resolution
    oy = g.origin[1] + (h - rows[1]) * g.resolution
    return write_map(folder / "warehouse_crop.yaml", cells, g.resolution, (ox, oy, 0.0))


def fly(imp, *, plan_radius: float, clearance: float, sim_radius: float, starts=None,
        pieces: int = 8, robots: int = 50, max_bounces: int = 8, figure: Path | None = None):
    """Widest plans between the middle halves of the longest segments, flown on the grid.

    Returns (failures, robots, plans, seconds for the graph). ``starts`` (a list of map
    points) picks the start segments nearest them instead (so that a disc and a point
    robot leave from the same walls)."""
    res = imp.resolution
    arc = res / 4 if plan_radius > 0 else None
    rob = robot_environment(imp.env, radius=plan_radius, clearance=clearance, arc_bound=arc)
    t0 = time.perf_counter()
    G = bounce_graph(rob.env)
    t_graph = time.perf_counter() - t0
    part = G.graph["partition"]
    longest = [int(k) for k in np.argsort(-part.seg_length)[:pieces]]
    if starts is not None:
        mids = 0.5 * (part.seg_start + part.seg_end)
        longest = [int(np.argmin(np.hypot(*(mids - p).T))) for p in starts]
    sets = {k: f"{k}:{0.25 * float(part.seg_length[k])!r}:{0.75 * float(part.seg_length[k])!r}"
            for k in longest}
    world = grid_world(imp.grid, radius=sim_radius, supersample=SUPER if sim_radius else 1)
    reach = imp.hausdorff + (res / 4 if plan_radius > 0 else 0.0)
    reach += np.sqrt(2) * res / SUPER if sim_radius > 0 else 1e-9
    judge = "wall" if sim_radius > plan_radius else "centre"
    fails = total = plans = 0
    worst = None
    for a in longest:
        for b in longest:
            if a == b:
                continue
            p = plan_navigation(G, sets[a], b, objective="widest", max_bounces=max_bounces)
            if not p.found:
                continue
            d = p.to_dict()
            run = simulate_plan_on_grid(d, world, robots=robots, seed=a * 7919 + b,
                                        reach=reach, judge=judge)
            fails += run.failures
            total += run.robots
            plans += 1
            if worst is None or run.failures > worst[1].failures:
                worst = (d, run)
    if figure is not None and worst is not None:
        ax = plot_plan_on_map(imp, worst[0], run=worst[1])
        # Say which case the figure is: its worst plan, flown as what, planned how.
        robot = f"disc R={sim_radius:g} m" if sim_radius else "point robot"
        made = (f"planned for radius {plan_radius:g} m" if plan_radius else
                "planned for a point")
        ax.set_title(f"{robot}, {made}, clearance {clearance:.3g} m; worst plan: "
                     f"{ax.get_title()}", fontsize=9)
        save_figure(ax.figure, figure)
    mids = 0.5 * (part.seg_start + part.seg_end)
    return fails, total, plans, t_graph, [mids[k] for k in longest]


def flights() -> None:
    import tempfile

    folder = shared_maps()
    lines = []

    def say(text):
        print(text, flush=True)
        lines.append(text)

    say(f"# synth {synth.__version__}, numpy {np.__version__}, python "
        f"{platform.python_version()}, {platform.machine()}, {os.cpu_count()} cores")
    say("# widest plans (<= 8 bounces) between the middle halves of the 8 longest segments, "
        "50 robots each, flown on the grid")
    REPORTS.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        maps = [rotated_room(Path(tmp))]
        if folder is not None and (folder / "warehouse.yaml").exists():
            maps.append(warehouse_crop(Path(tmp), folder / "warehouse.yaml"))
        for path in maps:
            imp = import_map(path)
            h, w = imp.grid.shape
            say(f"{path.stem}: {w}x{h} px at {imp.resolution:g} m/px, {imp.env.n_edges} "
                f"vertices, {len(imp.env.holes)} holes, Hausdorff {imp.hausdorff:.4g} m")
            D = imp.hausdorff
            f, n, k, tg, _ = fly(imp, plan_radius=0.0, clearance=D, sim_radius=0.0)
            f0, n0, k0, tg0, _ = fly(imp, plan_radius=0.0, clearance=0.0, sim_radius=0.0,
                                     figure=REPORTS / f"bench_maps_flight_{path.stem}.png")
            say(f"  point robot, clearance {D:.4g} m (default): {f}/{n} robots missed a "
                f"wall ({k} plans; graph {tg:.1f} s)")
            say(f"  point robot, clearance 0:            {f0}/{n0} robots missed a wall "
                f"({k0} plans; graph {tg0:.1f} s)  rate {f0 / max(n0, 1):.3f}")
            R = 0.2
            Dr = D + imp.resolution / 4
            fr, nr, kr, tgr, mids = fly(imp, plan_radius=R, clearance=Dr, sim_radius=R)
            fp, np_, kp, _, _ = fly(imp, plan_radius=0.0, clearance=0.0, sim_radius=R,
                                    starts=mids,
                                    figure=REPORTS / f"bench_maps_flight_{path.stem}_disc.png")
            say(f"  disc R={R} m, radius plan (clearance {Dr:.4g} m): {fr}/{nr} robots "
                f"missed a wall ({kr} plans; graph {tgr:.1f} s)")
            say(f"  disc R={R} m, point plans from the same walls (judged where the disc "
                f"touches): {fp}/{np_} missed ({kp} plans)  rate {fp / max(np_, 1):.3f}")
    REPORTS.mkdir(exist_ok=True)
    (REPORTS / "bench_maps_flights.txt").write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="timed imports; the best is kept")
    ap.add_argument("--graph-timeout", type=float, default=600.0, metavar="S")
    ap.add_argument("--flights", action="store_true",
                    help="only the grid flights (report bench_maps_flights.txt)")
    args = ap.parse_args()
    if args.flights:
        flights()
        return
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
