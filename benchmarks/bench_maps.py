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
7.5 m crop of the shared warehouse, both written as ROS maps into a temporary folder.

The whole warehouse (``--whole``, report ``benchmarks/reports/bench_maps_whole.txt``): at
the import's defaults (``--simplify 0.03``, report ``bench_maps_whole_default``) its graphs
have 17-23M arcs and take about two minutes each, so by default it is imported with
``--simplify 0.09`` (465 vertices, 6,559 segments) and the same flights are made on it:
point plans at the default clearance and at 0 on the grid, radius-0.2 plans
(``import_map(radius=0.2, at=...)``) flown as the disc, and point plans from the disc's
start walls flown as the disc; with what each failed robot hit. Each graph
(several GB) is built once, asked every query, and dropped before the next; the report
gives import and graph seconds, each build's peak RSS, and every widest plan's time.

Usage: ``python benchmarks/bench_maps.py [--reps 3] [--graph-timeout 600] [--flights]
[--whole [--simplify 0.09] [--cache DIR]]``
"""

from __future__ import annotations

import argparse
import gc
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
from synth.partitioning import partition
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

    Returns (failures, robots, plans, seconds for the graph, the start segments' midpoints).
    ``starts`` (a list of map points) picks the start segments nearest them instead (so that
    a disc and a point robot leave from the same walls)."""
    arc = imp.resolution / 4 if plan_radius > 0 else None
    rob = robot_environment(imp.env, radius=plan_radius, clearance=clearance, arc_bound=arc)
    t0 = time.perf_counter()
    G = bounce_graph(rob.env)
    t_graph = time.perf_counter() - t0
    world = grid_world(imp.grid, radius=sim_radius, supersample=SUPER if sim_radius else 1)
    reach = imp.hausdorff + (imp.resolution / 4 if plan_radius > 0 else 0.0)
    out = fly_graph(G, imp, world, reach=reach, starts=starts, pieces=pieces, robots=robots,
                    max_bounces=max_bounces, judge="wall" if sim_radius > plan_radius
                    else "centre")
    if figure is not None and out["worst"] is not None:
        save_flight_figure(imp, out["worst"], figure, sim_radius=sim_radius,
                           plan_radius=plan_radius, clearance=clearance)
    return out["failures"], out["robots"], out["plans"], t_graph, out["mids"]


def start_segments(part, pieces: int, starts=None) -> list[int]:
    """The ``pieces`` longest segments of a partition, or those nearest the points ``starts``."""
    if starts is None:
        return [int(k) for k in np.argsort(-part.seg_length)[:pieces]]
    mids = 0.5 * (part.seg_start + part.seg_end)
    return [int(np.argmin(np.hypot(*(mids - p).T))) for p in starts]


def fly_graph(G, imp, world, *, reach: float, judge: str, starts=None, pieces: int = 8,
              robots: int = 50, max_bounces: int = 8, causes=None) -> dict:
    """Widest plans on a built graph between the middle halves of its longest segments (or
    those nearest ``starts``), every one flown on ``world``.

    ``reach`` is the polygon's deviation from the pixel walls the plan was made with; the
    disc's mask error is added here. Returns a dict: failures, robots, plans, queries (pairs
    asked), per_query ({(start, goal): (failures, robots)} of the plans found), mids (the
    start segments' midpoints), plan_s (each query's seconds, in order),
    worst ((plan dict, run) with the most failures, else the first), fail_causes (a Counter
    of :func:`failure_cause` over the failed robots, when ``causes`` is the real walls'
    polygon boundary).
    """
    from collections import Counter

    part = G.graph["partition"]
    longest = start_segments(part, pieces, starts)
    sets = {k: f"{k}:{0.25 * float(part.seg_length[k])!r}:{0.75 * float(part.seg_length[k])!r}"
            for k in longest}
    # A disc's dilated mask stops it up to one (supersampled) pixel diagonal early.
    reach = reach + (np.sqrt(2) * world.grid.resolution if world.radius > 0 else 1e-9)
    out = {"failures": 0, "robots": 0, "plans": 0, "queries": 0, "plan_s": [],
           "worst": None, "fail_causes": Counter(), "per_query": {},
           "mids": [0.5 * (part.seg_start[k] + part.seg_end[k]) for k in longest]}
    for a in longest:
        for b in longest:
            if a == b:
                continue
            t0 = time.perf_counter()
            p = plan_navigation(G, sets[a], b, objective="widest", max_bounces=max_bounces)
            out["plan_s"].append(time.perf_counter() - t0)
            out["queries"] += 1
            if not p.found:
                continue
            d = p.to_dict()
            run = simulate_plan_on_grid(d, world, robots=robots, seed=a * 7919 + b,
                                        reach=reach, judge=judge)
            out["failures"] += run.failures
            out["robots"] += run.robots
            out["per_query"][a, b] = (run.failures, run.robots)
            out["plans"] += 1
            if causes is not None and run.failures:
                out["fail_causes"].update(failure_cause(run, causes, reach, world.radius,
                                                        imp.resolution))
            if out["worst"] is None or run.failures > out["worst"][1].failures:
                out["worst"] = (d, run)
    return out


def failure_cause(run, walls, reach: float, radius: float, pixel: float) -> list[str]:
    """Why each failed robot of ``run`` missed: what it hit, judged on the real walls.

    ``walls`` is the (point-robot) import's polygon boundary, within the import's Hausdorff
    distance of every wall pixel the polygon keeps. At a contact the robot's centre is within
    ``radius`` plus the mask's error of some blocked pixel; a centre farther than ``radius +
    reach`` plus one ``pixel`` diagonal from ``walls`` therefore hit a pixel the polygon does
    not have (a wall speck dropped as smaller than ``min_area``). A nearer one hit a wall of
    the polygon that is not the stage's target (the beam passed a corner closer than the
    polygon's deviation from the pixels, or landed beside its target)."""
    out = []
    for i in np.nonzero(run.failed_stage >= 0)[0]:
        p = run.contacts[i, int(run.failed_stage[i])]
        far = walls.distance(shapely.Point(p)) > radius + reach + np.sqrt(2) * pixel
        out.append("an obstacle the polygon lacks" if far else "another polygon wall")
    return out


def save_flight_figure(imp, worst, path: Path, *, sim_radius: float, plan_radius: float,
                       clearance: float) -> None:
    """The worst plan over the map image, titled with the case it shows."""
    d, run = worst
    ax = plot_plan_on_map(imp, d, run=run)
    robot = f"disc R={sim_radius:g} m" if sim_radius else "point robot"
    made = f"planned for radius {plan_radius:g} m" if plan_radius else "planned for a point"
    ax.set_title(f"{robot}, {made}, clearance {clearance:.3g} m; worst plan "
                 f"({run.failures}/{run.robots} missed): {ax.get_title()}", fontsize=9)
    save_figure(ax.figure, path)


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


# ------------------------------------------------------------------------ whole warehouse
#: A map point (m) in the big piece of the warehouse eroded by 0.2 m (the other piece is a
#: 0.01 m² sliver).
WAREHOUSE_AT = (0.0, 0.0)
RADIUS = 0.2


def _vm_gb(field: str) -> float:
    """``VmRSS`` / ``VmHWM`` of this process in GB (Linux ``/proc``), NaN elsewhere."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024 / 1e9
    except OSError:
        pass
    return float("nan")


def _reset_peak() -> None:
    """Reset VmHWM to the current RSS (Linux >= 4.0), so that each build's peak is its own."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def _build(env, *, workers: int | None, cache: Path | None, say, label: str):
    """One bounce graph (no arc limit), timed, with its peak and held memory."""
    from synth.cache import cached_bounce_graph

    gc.collect()
    _reset_peak()
    rss0 = _vm_gb("VmRSS")
    t: dict = {}
    t0 = time.perf_counter()
    if cache is not None:
        G = cached_bounce_graph(env, directory=cache, workers=workers, max_arcs=None)
        how = f"cache {G.graph['cache']}"
    else:
        G = bounce_graph(env, max_arcs=None, workers=workers, timings=t)
        how = ", ".join(f"{k} {v:.1f} s" for k, v in t.items())
    dt = time.perf_counter() - t0
    G.graph.setdefault("cache", "off")
    from synth.graph import _workers

    n_w = _workers(workers, G.number_of_nodes())
    say(f"  graph, {label}: {G.number_of_nodes():,} segments, {G.number_of_edges():,} arcs in "
        f"{dt:.1f} s on {n_w} worker{'s' if n_w > 1 else ''} ({how}); peak RSS "
        f"{_vm_gb('VmHWM'):.2f} GB, RSS grew by {_vm_gb('VmRSS') - rss0:.2f} GB")
    return G, dt


def _flown(name: str, o: dict) -> str:
    causes = ", ".join(f"{n} {c}" for c, n in sorted(o["fail_causes"].items()))
    return (f"  {name}: {o['failures']}/{o['robots']} robots missed a wall ({o['plans']} plans "
            f"of {o['queries']} queries)  rate {o['failures'] / max(o['robots'], 1):.4f}"
            + (f"; hit: {causes}" if causes else ""))


def whole(*, simplify: float, min_area: float | None, workers: int | None, robots: int,
          pieces: int, cache: Path | None, command: str, path: Path | None = None,
          at=WAREHOUSE_AT, report: str = "bench_maps_whole") -> None:
    """The issue 11 demonstrations on the whole warehouse (report bench_maps_whole.txt).

    ``path`` (default the shared warehouse) and ``at`` (a point of the big piece of its
    ``RADIUS`` erosion) let a smaller map stand in for a quick check of this script."""
    folder = shared_maps()
    if path is None:
        if folder is None or not (folder / "warehouse.yaml").exists():
            print("# ../shared/maps/warehouse.yaml not present: nothing to measure")
            return
        path = folder / "warehouse.yaml"
    lines: list[str] = []

    def say(text):
        print(text, flush=True)
        lines.append(text)

    say(f"# synth {synth.__version__}, numpy {np.__version__}, shapely {shapely.__version__}, "
        f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} cores; "
        f"graphs on {workers or 'synth' + chr(39) + 's default number of'} worker(s), each "
        f"built once and reused by every query")
    say(f"# {command}")
    say(f"# widest plans (<= 8 bounces) between the middle halves of the {pieces} longest "
        f"segments (every ordered pair), {robots} robots each, flown on the occupancy grid")
    area = {} if min_area is None else {"min_area": min_area}
    t0 = time.perf_counter()
    imp = import_map(path, simplify=simplify, **area)
    t_imp = time.perf_counter() - t0
    t0 = time.perf_counter()
    imp_r = import_map(path, simplify=simplify, radius=RADIUS, at=at, **area)
    t_imp_r = time.perf_counter() - t0
    h, w = imp.grid.shape
    D = imp.hausdorff
    D_r = imp_r.hausdorff + imp_r.arc_bound  # the default clearance of a radius import
    say(f"{path.name}: {w}x{h} px at {imp.resolution:g} m/px; simplify {imp.simplify:g} m, "
        f"min_area {imp.min_area:.3g} m² ({imp.holes_dropped} wall specks dropped, still on "
        f"the grid)")
    say(f"  point import {t_imp:.2f} s: {imp.env.n_edges} vertices, {len(imp.env.holes)} holes, "
        f"Hausdorff {D:.4g} m")
    say(f"  radius {RADIUS} m import {t_imp_r:.2f} s (piece at {at}): "
        f"{imp_r.env.n_edges} vertices, {len(imp_r.env.holes)} holes, Hausdorff "
        f"{imp_r.hausdorff:.4g} m + arc bound {imp_r.arc_bound:.4g} m")
    point_world = grid_world(imp.grid)
    disc_world = grid_world(imp.grid, radius=RADIUS, supersample=SUPER)
    walls = imp.env.polygon().boundary
    common = {"robots": robots, "pieces": pieces, "causes": walls}
    # The disc's start walls (the eroded partition's longest segments), so that the point
    # plans flown as a disc leave from the same walls as the radius plans.
    part_r = partition(imp_r.env)
    disc_mids = [0.5 * (part_r.seg_start[k] + part_r.seg_end[k])
                 for k in start_segments(part_r, pieces)]
    REPORTS.mkdir(exist_ok=True)
    fig = REPORTS / (report + "_{}.png")
    # One graph at a time (each takes GBs): build, ask every query of it, drop it.
    G, t_graph = _build(imp.env.with_clearance(D), workers=workers, cache=cache, say=say,
                        label=f"point robot, clearance {D:.4g} m (default)")
    o = fly_graph(G, imp, point_world, reach=D, judge="centre", **common)
    say(_flown(f"point robot, clearance {D:.4g} m (default)", o))
    plan_s = np.array(o["plan_s"])
    answered_d = o["per_query"]
    built_d = G.graph["cache"] != "hit"
    save_flight_figure(imp, o["worst"], Path(str(fig).format("point")), sim_radius=0.0,
                       plan_radius=0.0, clearance=D)
    del G, o
    G, _ = _build(imp.env, workers=workers, cache=cache, say=say, label="point robot, "
                  "clearance 0")
    o = fly_graph(G, imp, point_world, reach=D, judge="centre", **common)
    say(_flown("point robot, clearance 0", o))
    both = [o["per_query"][q] for q in answered_d if q in o["per_query"]]
    say(f"  point robot, clearance 0, on the {len(both)} queries the default clearance "
        f"answered: {sum(f for f, _ in both)}/{sum(n for _, n in both)} robots missed")
    save_flight_figure(imp, o["worst"], Path(str(fig).format("point_c0")), sim_radius=0.0,
                       plan_radius=0.0, clearance=0.0)
    o = fly_graph(G, imp, disc_world, reach=D, judge="wall", starts=disc_mids, **common)
    say(_flown(f"point plans (clearance 0) from the disc's start walls flown as the "
               f"{RADIUS} m disc (judged where it touches)", o))
    save_flight_figure(imp, o["worst"], Path(str(fig).format("disc_pointplan")),
                       sim_radius=RADIUS, plan_radius=0.0, clearance=0.0)
    del G, o
    G, _ = _build(imp_r.env.with_clearance(D_r), workers=workers, cache=cache, say=say,
                  label=f"radius {RADIUS} m, clearance {D_r:.4g} m (default)")
    o = fly_graph(G, imp_r, disc_world, reach=D_r, judge="centre", **common)
    say(_flown(f"disc R={RADIUS} m, radius plans (clearance {D_r:.4g} m), flown as the disc",
               o))
    save_flight_figure(imp, o["worst"], Path(str(fig).format("disc")), sim_radius=RADIUS,
                       plan_radius=RADIUS, clearance=D_r)
    del G, o
    say(f"  figures {fig.relative_to(REPORTS.parent.parent)} with {{point, point_c0, "
        f"disc_pointplan, disc}}")
    met = "met" if t_imp + t_graph <= 30 else "MISSED"
    say(f"target: warehouse imported and its graph built within 30 s: {t_imp:.2f} + "
        f"{t_graph:.1f} s ({met}; the default-clearance point graph"
        f"{' built' if built_d else ', read from the cache'})")
    met = "met" if plan_s.max() <= 1 else "MISSED"
    say(f"target: one widest plan within 1 s after the graph: first query {plan_s[0]:.3f} s "
        f"(it also gathers the graph's arc table, once per graph), the other "
        f"{len(plan_s) - 1}: median {np.median(plan_s[1:]):.3f} s, max "
        f"{plan_s[1:].max():.3f} s ({met} counting the first, "
        f"{'met' if plan_s[1:].max() <= 1 else 'MISSED'} after it)")
    (REPORTS / f"{report}.txt").write_text("\n".join(lines) + "\n")


def sizes(bounds: list[float], min_area: float | None) -> None:
    """The whole warehouse's size per simplification bound, without building a graph:
    vertices, holes, segments and the candidate pairs (``max_arcs``'s estimate: an upper
    bound on the arcs), to pick the finest import whose graph fits."""
    from synth.visibility import candidate_pairs

    folder = shared_maps()
    if folder is None or not (folder / "warehouse.yaml").exists():
        print("# ../shared/maps/warehouse.yaml not present: nothing to measure")
        return
    area = {} if min_area is None else {"min_area": min_area}
    for b in bounds:
        t0 = time.perf_counter()
        imp = import_map(folder / "warehouse.yaml", simplify=b, **area)
        t1 = time.perf_counter()
        part = partition(imp.env)
        t2 = time.perf_counter()
        n = candidate_pairs(part).nnz
        t3 = time.perf_counter()
        print(f"simplify {b:g} m, min_area {imp.min_area:.3g} m²: {imp.env.n_edges} vertices, "
              f"{len(imp.env.holes)} holes, Hausdorff {imp.hausdorff:.4g} m; import "
              f"{t1 - t0:.2f} s, partition {t2 - t1:.1f} s: {part.n_segments:,} segments, "
              f"{n:,} candidate pairs ({t3 - t2:.1f} s)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="timed imports; the best is kept")
    ap.add_argument("--graph-timeout", type=float, default=600.0, metavar="S")
    ap.add_argument("--flights", action="store_true",
                    help="only the grid flights (report bench_maps_flights.txt)")
    ap.add_argument("--whole", action="store_true",
                    help="only the whole-warehouse flights (report bench_maps_whole.txt)")
    ap.add_argument("--simplify", type=float, default=0.09, metavar="M",
                    help="--whole: the import's simplification bound in m (default 0.09)")
    ap.add_argument("--min-area", type=float, default=None, metavar="M2",
                    help="--whole: holes below this area (m²) dropped (default: the "
                         "import's, 4.5 pixels)")
    ap.add_argument("--workers", type=int, default=None,
                    help="--whole: processes per graph build (default: synth's, SYNTH_WORKERS "
                         "or one per core from 3,500 segments on, as users get; peak RSS is "
                         "the parent's)")
    ap.add_argument("--robots", type=int, default=50,
                    help="--whole: robots flown per plan (default 50)")
    ap.add_argument("--pieces", type=int, default=8,
                    help="--whole: longest segments the queries join (default 8)")
    ap.add_argument("--cache", type=Path, default=None, metavar="DIR",
                    help="--whole: read and store graphs in this folder (default: none, "
                         "every graph is built)")
    ap.add_argument("--map", type=Path, default=None, metavar="YAML",
                    help="--whole: another map (default ../shared/maps/warehouse.yaml)")
    ap.add_argument("--at", type=float, nargs=2, default=None, metavar=("X", "Y"),
                    help=f"--whole: a point (m, map frame) in the piece of the {RADIUS} m "
                         f"erosion to keep (default {WAREHOUSE_AT}, the warehouse's big one)")
    ap.add_argument("--report", default="bench_maps_whole",
                    help="--whole: report name in benchmarks/reports (default "
                         "bench_maps_whole: .txt and _<case>.png)")
    ap.add_argument("--sizes", type=str, default=None, metavar="M,M,...",
                    help="only the whole warehouse's segments and candidate pairs for these "
                         "simplification bounds (m; no default)")
    args = ap.parse_args()
    if args.sizes:
        sizes([float(v) for v in args.sizes.split(",")], args.min_area)
        return
    if args.whole:
        import sys

        whole(simplify=args.simplify, min_area=args.min_area, workers=args.workers,
              robots=args.robots, pieces=args.pieces, cache=args.cache,
              command="python " + " ".join(sys.argv), path=args.map,
              at=tuple(args.at) if args.at else WAREHOUSE_AT,
              report=args.report)
        return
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
