"""Issue 14 item 6: synth objects draw themselves in a notebook, and no backend is forced."""

from __future__ import annotations

import io
import subprocess
import sys

import pytest
import shapely
from PIL import Image

from synth.graph import bounce_graph, safe_graph
from synth.model_files import load_environment
from synth.navigate import plan_navigation


def _image(png: bytes) -> Image.Image:
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img = Image.open(io.BytesIO(png))
    img.load()
    return img


@pytest.fixture(scope="module")
def G():
    return bounce_graph(load_environment("two_rooms"))


def test_environment_graph_and_plan_render_as_png(G):
    env = G.graph["environment"]
    for obj in (env, G, safe_graph(G), plan_navigation(G, 0, 16, objective="widest")):
        img = _image(obj._repr_png_())
        w, h = img.size
        assert w > 200 and h > 150, type(obj)
        # Not a blank canvas: something was drawn.
        assert len(img.convert("L").getcolors(maxcolors=1 << 16)) > 10, type(obj)


def test_patrols_render_as_png_found_or_not(G):
    from synth.patrol import PatrolQuery, plan_patrol

    found = plan_patrol(G, PatrolQuery(edges=(0, 1, 9, 10)))
    none = plan_patrol(G, PatrolQuery(edges=(0, 5)))
    assert found.found and not none.found
    for r in (found, none):
        img = _image(r._repr_png_())
        assert img.size[0] > 200 and len(img.convert("L").getcolors(maxcolors=1 << 16)) > 10


def test_graph_repr_names_the_model_and_its_size(G):
    assert repr(G) == (f"BounceGraph('two_rooms': {G.number_of_nodes()} segments, "
                       f"{G.number_of_edges()} arcs)")


def test_geo_interfaces_are_valid_geojson(G):
    env = G.graph["environment"]
    poly = shapely.geometry.shape(env.__geo_interface__)
    assert poly.is_valid and poly.area == pytest.approx(env.polygon().area)
    plan = plan_navigation(G, 0, 16)
    feats = plan.__geo_interface__["features"]
    roles = {f["properties"]["role"] for f in feats}
    assert "environment" in roles
    for f in feats:
        assert shapely.geometry.shape(f["geometry"]).is_valid


def test_importing_synth_plot_forces_no_backend():
    """A notebook keeps its own backend: importing synth.plot must not switch it."""
    code = ("import matplotlib; matplotlib.use('svg'); import synth.plot, synth; "
            "import matplotlib.pyplot as plt; print(matplotlib.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "svg"
