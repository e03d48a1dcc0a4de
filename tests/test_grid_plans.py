"""Plans made on imported maps, flown on the occupancy grid itself (issue 11, "Show").

A room with two shelves, all rotated by 20 degrees so that every wall is a pixel staircase
(the import's Hausdorff distance is then about a pixel), is rasterised here with shapely at
5 cm per pixel; plans are made on the imported polygon and their robots are marched through
the pixels by :func:`synth.grid_sim.simulate_plan_on_grid` (nothing of the polygon's ray
shooting). With the default clearance (the recorded approximation error) no robot misses a
target wall; with clearance 0 some do, and the rate is printed beside it (``pytest -s``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import Polygon

from synth.certify import certify_plan
from synth.graph import bounce_graph
from synth.grid_sim import grid_world, simulate_plan_on_grid
from synth.map_import import import_map
from synth.navigate import plan_navigation
from synth.occupancy import FREE, OCCUPIED, write_map
from synth.robot import robot_environment

RES = 0.05
#: A disc is marched on pixels split 4 x 4, so its mask errs by at most a quarter diagonal.
SUPER = 4


def rotated_room(folder, yaw_deg: float = 20.0):
    """An 8 x 6 m room with two 3 x 0.6 m shelves, rotated by ``yaw_deg``, as a ROS map;
    the map's origin is a non-round point so that the map frame is not the pixel frame."""
    room = Polygon([(0, 0), (8, 0), (8, 6), (0, 6)])
    shelves = [Polygon([(2, 1.5), (5, 1.5), (5, 2.1), (2, 2.1)]),
               Polygon([(3, 3.8), (6, 3.8), (6, 4.4), (3, 4.4)])]
    free = room.difference(shapely.union_all(shelves))
    free = affinity.rotate(free, yaw_deg, origin=(4, 3))
    minx, miny, maxx, maxy = free.bounds
    w = int((maxx - minx) / RES) + 10
    h = int((maxy - miny) / RES) + 10
    ox, oy = minx - 5 * RES, miny - 5 * RES
    xs = ox + (np.arange(w) + 0.5) * RES
    ys = oy + (h - 1 - np.arange(h) + 0.5) * RES
    X, Y = np.meshgrid(xs, ys)
    cells = np.where(shapely.contains_xy(free, X, Y), FREE, OCCUPIED).astype(np.uint8)
    return write_map(folder / "room.yaml", cells, RES, (ox, oy, 0.0))


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return import_map(rotated_room(tmp_path_factory.mktemp("room")))


def _pieces(G, count: int = 6):
    """The middle halves of the ``count`` longest segments (start sets well inside walls)."""
    part = G.graph["partition"]
    longest = np.argsort(-part.seg_length)[:count]
    out = []
    for s in longest:
        ln = float(part.seg_length[s])
        out.append((int(s), f"{s}:{0.25 * ln!r}:{0.75 * ln!r}"))
    return out


def fly(imp, radius: float, clearance: float, *, sim_radius: float, robots: int = 40,
        plan_radius: float | None = None):
    """Plans between the longest segments, flown on the grid: (failures, robots, plans).

    The plans are made for a robot of ``plan_radius`` (default ``radius``) with
    ``clearance``; the robots flown are discs of ``sim_radius``, started where the plan of
    the ``radius`` query starts (``radius`` picks the graph the queries are posed on).
    """
    plan_radius = radius if plan_radius is None else plan_radius
    rob = robot_environment(imp.env, radius=plan_radius, clearance=clearance,
                            arc_bound=RES / 4 if plan_radius > 0 else None)
    G = bounce_graph(rob.env)
    world = grid_world(imp.grid, radius=sim_radius, supersample=SUPER if sim_radius else 1)
    # How far a contact may lie from its polygon wall: the import's deviation, the
    # erosion's chords, and for a disc the dilated mask's up-to-a-fine-diagonal early contact.
    reach = imp.hausdorff + (RES / 4 if plan_radius > 0 else 0.0)
    reach += math.sqrt(2) * RES / SUPER if sim_radius > 0 else 1e-9
    fails = total = plans = 0
    for a, start in _pieces(G, 8):
        for b, _ in _pieces(G, 8):
            if a == b:
                continue
            p = plan_navigation(G, start, b, objective="widest", max_bounces=8)
            if not p.found:
                continue
            d = p.to_dict()
            assert certify_plan(d) == []
            run = simulate_plan_on_grid(d, world, robots=robots, seed=a * 1000 + b,
                                        reach=reach,
                                        judge="wall" if sim_radius > plan_radius else "centre")
            fails += run.failures
            total += run.robots
            plans += 1
    return fails, total, plans


def test_imported_room_is_in_the_map_frame(room):
    """Polygon vertices in map metres: the rotated room's free area and its extent."""
    area = 8 * 6 - 2 * 3 * 0.6
    assert room.env.polygon().area == pytest.approx(area, rel=0.03)
    assert room.hausdorff > 0.5 * RES  # staircases: the default clearance is not zero
    x0, y0 = room.grid.origin[:2]
    h, w = room.grid.shape
    assert (room.env.vertices >= [x0, y0]).all()
    assert (room.env.vertices <= [x0 + w * RES, y0 + h * RES]).all()


def test_point_robot_plans_reach_their_walls_on_the_grid(room):
    fails, total, plans = fly(room, 0.0, room.hausdorff, sim_radius=0.0)
    fails0, total0, plans0 = fly(room, 0.0, 0.0, sim_radius=0.0)
    print(f"\npoint robot, clearance {room.hausdorff:.4f} m: {fails}/{total} robots failed "
          f"({plans} plans); clearance 0: {fails0}/{total0} ({plans0} plans)")
    assert plans >= 3
    assert fails == 0
    assert fails0 > 0


@pytest.mark.slow
def test_disc_robot_plans_reach_their_walls_on_the_grid(room):
    """A 0.2 m disc: its plans (eroded map, default clearance) have no grid failure with the
    disc simulated; the point robot's plans for the same start sets fail with a disc."""
    R = 0.2
    D = room.hausdorff + RES / 4
    fails, total, plans = fly(room, R, D, sim_radius=R)
    # The point robot's plans (no erosion), flown by the same disc: judged where it touches.
    fails_p, total_p, plans_p = fly(room, R, 0.0, sim_radius=R, plan_radius=0.0)
    print(f"\ndisc R={R}: radius plan {fails}/{total} robots failed ({plans} plans); "
          f"point plan with a disc: {fails_p}/{total_p} ({plans_p} plans)")
    assert plans >= 3 and fails == 0
    assert fails_p > 0.1 * total_p


def test_disc_mask_is_the_squares_within_the_radius():
    """Brute force: a cell is blocked iff some occupied square lies within R of it (square
    to square distance), on a random grid, plain and supersampled."""
    rng = np.random.default_rng(3)
    cells = (rng.random((9, 11)) < 0.15).astype(np.uint8)
    from synth.occupancy import OccupancyGrid

    g = OccupancyGrid(cells, 0.1, (0.0, 0.0, 0.0))
    for R, ss in ((0.0, 1), (0.13, 1), (0.27, 1), (0.13, 2)):
        w = grid_world(g, radius=R, supersample=ss)
        fine = np.kron(cells, np.ones((ss, ss), np.uint8))
        occ = np.argwhere(fine == OCCUPIED)
        h, wd = fine.shape
        s = 0.1 / ss
        want = np.ones((h + 2, wd + 2), bool)
        for r in range(h):
            for c in range(wd):
                gy = np.maximum(np.abs(occ[:, 0] - r) - 1, 0) * s
                gx = np.maximum(np.abs(occ[:, 1] - c) - 1, 0) * s
                near = R > 0 and len(occ) and (np.hypot(gx, gy) <= R + 1e-12).any()
                # the frame is a wall: a cell within R of the image border is blocked
                gb = min(r, c, h - 1 - r, wd - 1 - c) * s
                want[r + 1, c + 1] = bool(near) or (R > 0 and gb <= R) or fine[r, c] != FREE
        assert np.array_equal(w.blocked, want), (R, ss)
