"""ROS occupancy-grid import: rasterise known polygons, import them back, compare.

Every grid is made here (PGM, plain PGM and PNG written to tmp_path beside a YAML); the two
shared maps in ``../shared/maps`` are used when present and skipped cleanly otherwise.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from PIL import Image
from shapely.geometry import Polygon

from synth.cli import main
from synth.errors import InvalidEnvironmentError, ModelFileError
from synth.grid_sim import cast_rays, grid_world
from synth.map_import import import_map, load_map
from synth.model_files import load_environment
from synth.occupancy import FREE, OCCUPIED, UNKNOWN, label_components, read_occupancy


def _shared_maps() -> Path:
    """``shared/maps`` beside the repository (``../shared``), or beside a folder holding it
    (a git worktree such as ``wt/maps`` has the shared folder one level further up)."""
    for parent in Path(__file__).resolve().parents[1:]:
        if (parent / "shared" / "maps").is_dir():
            return parent / "shared" / "maps"
    return Path(__file__).resolve().parents[2] / "shared" / "maps"


SHARED_MAPS = _shared_maps()


# ---------------------------------------------------------------------------- helpers
def rasterise(poly: Polygon, res: float, shape: tuple[int, int]) -> np.ndarray:
    """Greyscale image (row 0 on top): 254 free where the pixel centre is in ``poly``, 0
    elsewhere; the map frame origin (0, 0) is the lower-left pixel corner."""
    h, w = shape
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    x = (cols + 0.5) * res
    y = (h - 1 - rows + 0.5) * res
    inside = shapely.contains_xy(poly, x.ravel(), y.ravel()).reshape(shape)
    return np.where(inside, 254, 0).astype(np.uint8)


def write_map(tmp_path: Path, img: np.ndarray, *, name="m", fmt="pgm", res=0.05,
              origin=(0.0, 0.0, 0.0), extra: str = "", plain=False) -> Path:
    image = tmp_path / f"{name}.{fmt}"
    if plain:  # ASCII PGM (P2)
        h, w = img.shape
        body = "\n".join(" ".join(str(v) for v in row) for row in img)
        image.write_text(f"P2\n{w} {h}\n255\n{body}\n")
    else:
        Image.fromarray(img).save(image)
    yaml = tmp_path / f"{name}.yaml"
    yaml.write_text(f"image: {image.name}\nresolution: {res}\norigin: {list(origin)}\n"
                    f"negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}")
    return yaml


def room_with_holes() -> Polygon:
    """A 4 m x 3 m room (a diagonal cut off one corner), a square and a triangle hole."""
    return Polygon([(0.5, 0.5), (4.5, 0.5), (4.5, 2.5), (3.5, 3.5), (0.5, 3.5)],
                   [[(1.0, 1.0), (1.0, 2.0), (2.0, 2.0), (2.0, 1.0)],
                    [(3.0, 1.0), (3.5, 2.2), (4.0, 1.0)]])


def axis_edges(ring: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    nxt = np.roll(ring, -1, axis=0)
    return [(a, b) for a, b in zip(ring, nxt, strict=True) if a[0] == b[0] or a[1] == b[1]]


def box_image(h=40, w=60, border=5, value_free=254, value_wall=0) -> np.ndarray:
    img = np.full((h, w), value_wall, np.uint8)
    img[border:-border, border:-border] = value_free
    return img


# -------------------------------------------------------------------- round trips
@pytest.mark.parametrize("fmt,plain", [("pgm", False), ("pgm", True), ("png", False)])
def test_rasterised_polygon_comes_back(tmp_path, fmt, plain):
    res = 0.05
    poly = room_with_holes()
    img = rasterise(poly, res, (80, 100))
    imp = import_map(write_map(tmp_path, img, fmt=fmt, plain=plain, res=res))
    env = imp.env
    assert len(env.holes) == 2
    assert env.source.endswith("m.yaml") and imp.resolution == res
    assert imp.simplify == pytest.approx(res) and imp.hausdorff <= imp.simplify + 1e-12
    # The recorded Hausdorff bounds the one shapely measures (densified).
    pixel = imp.pixel_polygon
    measured = shapely.hausdorff_distance(shapely.affinity.scale(
        pixel.boundary, res, res, origin=(0, 0)), env.polygon().boundary, densify=0.05)
    assert measured <= imp.hausdorff + 1e-9
    # And the map's polygon is within half a pixel + the bound of the true one.
    assert shapely.hausdorff_distance(env.polygon().boundary, poly.boundary,
                                      densify=0.05) <= res + imp.hausdorff + 1e-9
    assert env.polygon().area == pytest.approx(poly.area, rel=0.03)
    # The long axis-parallel walls are single exact edges on the pixel lines.
    walls = {(a[0], a[1], b[0], b[1]) for a, b in axis_edges(env.outer)}
    assert (0.5, 0.5, 4.5, 0.5) in walls and (4.5, 0.5, 4.5, 2.5) in walls
    assert (0.5, 3.5, 0.5, 0.5) in walls
    assert any(len(h) == 4 and len(axis_edges(h)) == 4 for h in env.holes)  # the square
    # The diagonal staircase became a few straight edges, not ~20 steps.
    assert env.n_edges < 4 + 4 + 3 + 12


def test_simplify_zero_keeps_the_pixel_boundary(tmp_path):
    img = rasterise(room_with_holes(), 0.05, (80, 100))
    imp = import_map(write_map(tmp_path, img), simplify=0)
    assert imp.hausdorff == 0.0 and imp.simplify == 0.0
    px = shapely.affinity.scale(imp.pixel_polygon, 0.05, 0.05, origin=(0, 0))
    assert imp.env.polygon().symmetric_difference(px).area < 1e-9
    coarse = import_map(write_map(tmp_path, img), simplify=0.15)
    assert coarse.env.n_edges < imp.env.n_edges
    assert coarse.hausdorff <= 0.15 + 1e-12


def test_yaw_and_origin_rotate_into_the_map_frame(tmp_path):
    img = box_image()  # free 50 x 30 px at 0.1 m, 5 px wall
    yaw = 0.3
    base = import_map(write_map(tmp_path, img, res=0.1, name="a")).env
    env = import_map(write_map(tmp_path, img, res=0.1, origin=(2.0, -1.0, yaw), name="b")).env
    c, s = math.cos(yaw), math.sin(yaw)
    want = base.outer @ np.array([[c, -s], [s, c]]).T + [2.0, -1.0]
    assert np.allclose(env.outer, want)
    assert np.allclose(base.outer, [[0.5, 0.5], [5.5, 0.5], [5.5, 3.5], [0.5, 3.5]])


# ------------------------------------------------------------------ classification
def test_trinary_scale_raw_and_negate(tmp_path):
    v = np.array([[0, 100, 205, 230, 254, 255]], np.uint8)
    cls = lambda extra, img=v: read_occupancy(  # noqa: E731
        write_map(tmp_path, img, extra=extra)).cells[0].tolist()
    # occ = (255 - v) / 255 = 1, .61, .196, .098, .004, 0 -> >0.65 occ, <0.196 free
    assert cls("") == [OCCUPIED, UNKNOWN, UNKNOWN, FREE, FREE, FREE]
    assert cls("mode: scale\n") == [OCCUPIED, UNKNOWN, UNKNOWN, FREE, FREE, FREE]
    neg = write_map(tmp_path, v, extra="").read_text().replace("negate: 0", "negate: 1")
    (tmp_path / "m.yaml").write_text(neg)
    # negated: occ = v / 255 = 0, .39, .80, .90, 1, 1
    assert read_occupancy(tmp_path / "m.yaml").cells[0].tolist() == [
        FREE, UNKNOWN, OCCUPIED, OCCUPIED, OCCUPIED, OCCUPIED]
    raw = np.array([[0, 10, 50, 66, 100, 101, 255]], np.uint8)  # percent; >100 unknown
    assert cls("mode: raw\n", raw) == [FREE, FREE, UNKNOWN, OCCUPIED, OCCUPIED, UNKNOWN,
                                       UNKNOWN]


def test_scale_mode_alpha_is_unknown(tmp_path):
    rgba = np.zeros((1, 2, 4), np.uint8)
    rgba[0, :, :3] = 255
    rgba[0, 0, 3] = 255
    rgba[0, 1, 3] = 128  # translucent
    Image.fromarray(rgba, "RGBA").save(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 1\norigin: [0, 0, 0]\n"
                                     "mode: scale\n")
    assert read_occupancy(tmp_path / "m.yaml").cells.tolist() == [[FREE, UNKNOWN]]


def test_unknown_wall_or_free(tmp_path):
    img = box_image()
    img[15:25, 20:30] = 205  # an unknown block in the room
    y = write_map(tmp_path, img, res=0.1)
    assert len(load_map(y).holes) == 1
    assert len(load_map(y, unknown="free").holes) == 0


# ------------------------------------------------------------------- region choice
def test_at_picks_the_component_and_must_be_free(tmp_path):
    img = box_image(40, 80)
    img[:, 40] = 0  # two rooms: x in [0.5, 4.0] and [4.1, 7.5] at 0.1 m
    y = write_map(tmp_path, img, res=0.1)
    left = load_map(y, at=(1.0, 1.0))
    right = load_map(y, at=(6.0, 1.0))
    assert left.outer[:, 0].max() == pytest.approx(4.0)
    assert right.outer[:, 0].min() == pytest.approx(4.1)
    with pytest.raises(ModelFileError, match=r"at \(4.05, 1\) is not free \(pixel row 29, "
                                             r"column 40 is occupied\)"):
        load_map(y, at=(4.05, 1.0))
    with pytest.raises(ModelFileError, match=r"at \(100, 1\) is outside the map"):
        load_map(y, at=(100.0, 1.0))


def test_min_area_drops_specks_and_small_holes(tmp_path):
    img = box_image(60, 60)
    img[20, 20] = 0  # a one-pixel speck
    img[30:32, 30:32] = 0  # 4 px
    img[40:45, 40:45] = 0  # 25 px: a real pillar
    img[1:3, 1:3] = 254  # a free speck outside the room
    y = write_map(tmp_path, img, res=0.1)
    imp = import_map(y)
    assert len(imp.env.holes) == 1 and imp.holes_dropped == 2
    assert len(load_map(y, min_area=0.0).holes) == 3
    assert len(load_map(y, min_area=0.3).holes) == 0  # 25 px = 0.25 m² < 0.3


def test_border_touching_line_drawing_gives_the_room(tmp_path):
    img = np.full((100, 120), 255, np.uint8)  # white page, the room drawn in black lines
    img[20, 30:90] = 0
    img[70, 30:90] = 0
    img[20:71, 30] = 0
    img[20:71, 89] = 0
    imp = import_map(write_map(tmp_path, img, res=0.1))
    assert imp.bounded
    assert imp.env.polygon().area == pytest.approx(5.8 * 4.9)  # 58 x 49 px inside


def test_gaps_to_the_frame_close_with_the_frame(tmp_path):
    img = np.full((50, 50), 205, np.uint8)  # unknown around, as robots save maps
    img[5:45, 5:45] = 0
    img[6:44, 6:44] = 254
    img[20:30, 5] = 254  # a door in the left wall ...
    img[20:30, 0:5] = 254  # ... open to the frame
    imp = import_map(write_map(tmp_path, img, res=0.1))
    assert not imp.bounded
    assert imp.env.outer[:, 0].min() == pytest.approx(0.0)  # the frame is the wall there
    assert imp.pixels == 38 * 38 + 10 * 6


def test_corner_pinch_is_closed(tmp_path):
    img = box_image(30, 30)
    img[10:15, 10:15] = 0
    img[15:20, 15:20] = 0  # touches the first block at one corner only
    imp = import_map(write_map(tmp_path, img, res=0.1))
    assert imp.pinches_closed == 1 and len(imp.env.holes) == 1


# ----------------------------------------------------------------------- radius
def test_radius_erodes_a_rectangle(tmp_path):
    y = write_map(tmp_path, box_image(), res=0.1)  # 5 m x 3 m free
    imp = import_map(y, radius=0.4)
    w, h, r = 5.0, 3.0, 0.4
    assert imp.env.polygon().area == pytest.approx((w - 2 * r) * (h - 2 * r), abs=2 * (w + h)
                                                   * imp.arc_bound)
    assert imp.arc_bound == pytest.approx(0.025) and imp.quad_segs >= 1
    assert imp.env.polygon().area <= (w - 2 * r) * (h - 2 * r)  # never larger


def test_radius_around_a_hole_within_the_arc_bound(tmp_path):
    img = box_image(60, 60)  # 5 m x 5 m free at 0.1 m
    img[25:35, 25:35] = 0  # a 1 m pillar
    imp = import_map(write_map(tmp_path, img, res=0.1), radius=0.5)
    r, a = 0.5, 1.0
    exact = (5 - 2 * r) ** 2 - ((a + 2 * r) ** 2 - (4 - math.pi) * r * r)
    area = imp.env.polygon().area
    assert exact - 8 * (a + 5) * imp.arc_bound <= area <= exact + 1e-9
    assert len(imp.env.holes) == 1


@pytest.mark.parametrize("yaw", [0.0, 0.4])
def test_radius_import_keeps_the_centre_off_dropped_specks(tmp_path, yaw):
    img = box_image(60, 60)  # 5 m x 5 m free at 0.1 m
    img[20, 20] = 0  # a one-pixel speck: noise for a point robot, an obstacle for a disc
    y = write_map(tmp_path, img, res=0.1, origin=(1.0, -2.0, yaw))
    point = import_map(y)
    assert point.holes_dropped == 1 and len(point.env.holes) == 0
    r = 0.3
    imp = import_map(y, radius=r)
    assert len(imp.env.holes) == 1
    grid = imp.grid
    speck = Polygon(grid.to_map([[20, 39], [21, 39], [21, 40], [20, 40]]))  # row 20 of 60
    assert grid.pixel_of(speck.centroid.coords[0]) == (20, 20)
    assert imp.env.polygon().distance(speck) >= r - 1e-9
    # The hole is the speck dilated by r (to within the arc bound): s^2 + 4 s r + pi r^2.
    hole = Polygon(imp.env.holes[0]).area
    exact = 0.01 + 4 * 0.1 * r + math.pi * r * r
    assert exact - 1e-9 <= hole <= exact + 2 * math.pi * (r + 0.1) * imp.arc_bound + 1e-9


def test_radius_split_and_nothing_left(tmp_path):
    img = box_image(40, 80)
    img[5:35, 40:43] = 0
    img[18:22, 40:43] = 254  # a 0.4 m doorway between two rooms
    y = write_map(tmp_path, img, res=0.1)
    with pytest.raises(InvalidEnvironmentError, match=r"radius 0.3 m splits the free region "
                                                      r"into 2 pieces"):
        load_map(y, radius=0.3)
    assert load_map(y, radius=0.3, at=(1.0, 1.5)).outer[:, 0].max() < 4.0
    with pytest.raises(InvalidEnvironmentError, match="radius 2 m erodes the free region to "
                                                      "nothing"):
        load_map(y, radius=2.0)


# --------------------------------------------------------------------- bad input
@pytest.mark.parametrize("text,message", [
    ("resolution: 1\norigin: [0, 0, 0]\n", "missing key 'image'"),
    ("image: m.pgm\norigin: [0, 0, 0]\n", "missing key 'resolution'"),
    ("image: m.pgm\nresolution: 1\n", "missing key 'origin'"),
    ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", "resolution must be > 0"),
    ("image: m.pgm\nresolution: 1\norigin: [0, 0]\n", r"origin must be \[x, y, yaw\]"),
    ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\noccupied_thresh: 1.5\n",
     r"occupied_thresh 1.5 is outside \[0, 1\]"),
    ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nfree_thresh: -0.1\n",
     r"free_thresh -0.1 is outside \[0, 1\]"),
    ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nfree_thresh: 0.7\n"
     "occupied_thresh: 0.6\n", "free_thresh 0.7 is above occupied_thresh 0.6"),
    ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nmode: fancy\n",
     "mode 'fancy' is not one of trinary, scale, raw"),
    ("image: [m.pgm\n", "malformed YAML at line"),
    ("- a\n- b\n", "expected a YAML mapping"),
])
def test_bad_yaml(tmp_path, text, message):
    Image.fromarray(box_image()).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text(text)
    with pytest.raises(ModelFileError, match=message) as err:
        load_map(tmp_path / "m.yaml")
    assert "\n" not in str(err.value) and str(tmp_path / "m.yaml") in str(err.value)


def test_missing_and_unreadable_image(tmp_path):
    (tmp_path / "m.yaml").write_text("image: gone.pgm\nresolution: 1\norigin: [0, 0, 0]\n")
    with pytest.raises(ModelFileError, match=r"image 'gone.pgm' not found \(looked for "
                                             + str(tmp_path / "gone.pgm")):
        load_map(tmp_path / "m.yaml")
    (tmp_path / "gone.pgm").write_bytes(b"P5\n10 10\n255\n\x00\x01")  # truncated
    with pytest.raises(ModelFileError, match="cannot read the map image"):
        load_map(tmp_path / "m.yaml")
    with pytest.raises(ModelFileError, match="no such file"):
        load_map(tmp_path / "nothere.yaml")


def test_no_free_region(tmp_path):
    with pytest.raises(ModelFileError, match="the map has no free pixels"):
        load_map(write_map(tmp_path, np.zeros((10, 10), np.uint8)))


def test_load_environment_dispatches_yaml(tmp_path):
    y = write_map(tmp_path, box_image(), res=0.1)
    assert load_environment(y).n_edges == 4
    assert load_environment(str(y)).name == "m"



def test_a_repeated_import_is_reused_until_a_file_changes(tmp_path):
    # The CLI imports a map twice (to load it, and for its provenance): the second is the
    # first's record, while both files and every option are the same.
    y = write_map(tmp_path, box_image(), res=0.1)
    first = import_map(y)
    assert import_map(y) is first
    assert import_map(y, simplify=0.0) is not first
    # A new image of the same size, written at once (within the clock's tick), is read.
    img = box_image()
    img[15:20, 20:30] = 0
    Image.fromarray(img).save(tmp_path / "m.pgm")
    again = import_map(y)
    assert again is not first and len(again.env.holes) == 1 and len(first.env.holes) == 0

# ------------------------------------------------------------------ labelling, CLI
def test_label_components_against_flood_fill():
    rng = np.random.default_rng(3)
    mask = rng.random((40, 50)) < 0.55
    for conn in (4, 8):
        labels, n = label_components(mask, connectivity=conn)
        # Brute force: BFS from every unlabelled pixel.
        ref = np.zeros(mask.shape, int)
        k = 0
        nbrs = [(1, 0), (-1, 0), (0, 1), (0, -1)]
        if conn == 8:
            nbrs += [(1, 1), (1, -1), (-1, 1), (-1, -1)]
        for start in zip(*np.nonzero(mask), strict=True):
            if ref[start]:
                continue
            k += 1
            stack = [start]
            ref[start] = k
            while stack:
                r, c = stack.pop()
                for dr, dc in nbrs:
                    q = (r + dr, c + dc)
                    if 0 <= q[0] < 40 and 0 <= q[1] < 50 and mask[q] and not ref[q]:
                        ref[q] = k
                        stack.append(q)
        assert n == k
        pairs = set(zip(labels[mask].tolist(), ref[mask].tolist(), strict=True))
        assert len(pairs) == k  # a bijection between the two labellings


@pytest.mark.parametrize("suffix", [".json", ".geojson", ".wkt"])
def test_cli_import_writes_a_loadable_model(tmp_path, suffix, capsys):
    y = write_map(tmp_path, rasterise(room_with_holes(), 0.05, (80, 100)))
    out = tmp_path / f"env{suffix}"
    assert main(["import", str(y), "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    env = load_environment(out)
    assert len(env.holes) == 2 and np.allclose(env.outer, load_map(y).outer)


# -------------------------------------------------------------------- grid simulator
def test_grid_rays_hit_the_pixel_walls(tmp_path):
    img = box_image()  # free x in [0.5, 5.5], y in [0.5, 3.5] at 0.1 m
    grid = read_occupancy(write_map(tmp_path, img, res=0.1))
    w = grid_world(grid)
    hits = cast_rays(w, [[0.5, 2.0], [0.5, 2.0], [3.0, 0.5]], [0.0, math.atan2(1.5, 5.0),
                                                               math.pi / 2])
    assert np.allclose(hits.points, [[5.5, 2.0], [5.5, 3.5], [3.0, 3.5]])
    assert hits.cells.tolist()[0] == [19, 55] and hits.cells.tolist()[2] == [4, 30]
    assert np.allclose(hits.normals[0], [-1, 0]) and np.allclose(hits.normals[2], [0, -1])
    # A disc of radius 0.3 touches 0.3 m earlier, at most a pixel diagonal before that.
    disc = cast_rays(grid_world(grid, radius=0.3), [[3.0, 2.0]], [0.0])
    assert 5.2 - 0.1 * math.sqrt(2) <= disc.points[0, 0] <= 5.2 + 1e-9


def test_grid_rays_agree_with_the_imported_polygon(tmp_path):
    res = 0.05
    y = write_map(tmp_path, rasterise(room_with_holes(), res, (80, 100)), res=res)
    imp = import_map(y, simplify=0)  # the exact pixel boundary
    rng = np.random.default_rng(1)
    n = 300
    start = np.tile([[2.7, 3.0]], (n, 1))
    heading = rng.uniform(0, 2 * np.pi, n)
    hits = cast_rays(grid_world(imp.grid), start, heading)
    boundary = imp.env.polygon().boundary
    far = start + 20 * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    for k in range(n):
        seg = shapely.LineString([start[k], far[k]])
        pts = np.array([g.coords[0] for g in shapely.get_parts(seg.intersection(boundary))])
        d = np.hypot(*(pts - start[k]).T).min()
        assert d == pytest.approx(hits.distances[k], abs=1e-9)


# ------------------------------------------------------------------------ shared maps
@pytest.mark.skipif(not (SHARED_MAPS / "warehouse.yaml").exists(),
                    reason="../shared/maps is not present")
def test_shared_warehouse_imports():
    imp = import_map(SHARED_MAPS / "warehouse.yaml")
    env = imp.env
    assert imp.grid.shape == (1674, 1006)
    assert 500 <= env.n_edges <= 3000
    assert 20 <= len(env.holes) <= 120
    assert imp.hausdorff <= imp.simplify + 1e-12 and imp.simplify == pytest.approx(0.03)
    assert env.polygon().area == pytest.approx(imp.pixels * 0.03**2, rel=0.02)


@pytest.mark.skipif(not (SHARED_MAPS / "empty_room.yaml").exists(),
                    reason="../shared/maps is not present")
def test_shared_empty_room_names_a_missing_image():
    with pytest.raises(ModelFileError, match=r"image 'empty.pgm' not found \(looked for "
                                             r".*shared/maps/empty.pgm\)"):
        load_map(SHARED_MAPS / "empty_room.yaml")
