"""Model files: reading and writing environments (JSON, GeoJSON, WKT; ROS maps), built-ins.

JSON model files are ``{"name", "description", "source", "units", "outer", "holes"}`` (plus
``"tolerances"`` and ``"numbering"`` when synth wrote them); GeoJSON is a Polygon, a Feature or a
FeatureCollection holding one polygon; WKT is a POLYGON. A ROS map ``.yaml`` is read by
:mod:`synth.map_import`.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import shapely

from synth.environment import DEFAULT_UNITS, Environment
from synth.errors import (
    InvalidEnvironmentError,
    InvalidQueryError,
    ModelFileError,
    did_you_mean,
)
from synth.rings import EdgeNumbering
from synth.tolerance import Tolerances

__all__ = ["DEFAULT_MODEL", "load_environment", "environment_from_dict", "environment_from_text",
           "environment_to_text", "default_environment", "model_names", "models_dir",
           "parse_json"]

#: The model the CLI uses when none is named: the paper's two rooms and corridor.
DEFAULT_MODEL = "two_rooms"


def models_dir() -> Path:
    """Folder of the built-in model files (``models/`` in the repository)."""
    return Path(str(resources.files("synth") / "models"))


def model_names() -> list[str]:
    """Names of the built-in models."""
    return sorted(p.stem for p in models_dir().iterdir() if p.suffix in {".json", ".geojson",
                                                                          ".wkt"})


def default_environment() -> Environment:
    """The paper's two-rooms-and-corridor example (Figs. 11-13)."""
    return load_environment(DEFAULT_MODEL)


_GEOGRAPHIC_CRS = ("4326", "CRS84", "4258", "4269", "WGS84", "WGS 84")


def _check_not_geographic(data: dict, rings: list, where: str, units_given: bool) -> None:
    """Refuse a GeoJSON polygon in longitude/latitude degrees (synth plans in lengths).

    The rule (docs/formats.md): a ``crs`` member naming a geographic CRS (EPSG:4326, CRS84,
    ...) is refused. Without one, RFC 7946 GeoJSON is WGS 84 lon/lat by definition, so a
    polygon is refused when every coordinate is a valid lon/lat (|x| <= 180, |y| <= 90), its
    extent is below 0.1 (degrees: about 11 km) and it lies farther from (0, 0) than its own
    extent (a floor plan in metres starts near the origin; a geographic one does not). A
    model that states its ``units`` in ``properties`` is taken at its word.
    """
    crs = data.get("crs")
    name = ""
    if isinstance(crs, dict):
        name = str((crs.get("properties") or {}).get("name", ""))
    elif crs is not None:
        name = str(crs)
    if name and any(tag in name.upper() for tag in _GEOGRAPHIC_CRS):
        raise InvalidEnvironmentError(
            f"{where}: coordinates are longitude/latitude degrees (crs {name}); synth needs "
            "lengths: project the polygon to metres (e.g. a UTM zone) first")
    if units_given or name:
        return
    try:
        xy = np.concatenate([np.asarray(r, dtype=float).reshape(-1, 2) for r in rings])
    except (TypeError, ValueError):
        return  # the Environment explains malformed coordinates
    if not len(xy) or not np.isfinite(xy).all():
        return
    extent = float(np.ptp(xy, axis=0).max())
    lonlat = bool((np.abs(xy[:, 0]) <= 180).all() and (np.abs(xy[:, 1]) <= 90).all())
    if lonlat and extent < 0.1 and float(np.abs(xy).max()) > extent:
        raise InvalidEnvironmentError(
            f"{where}: coordinates look like longitude/latitude degrees (all within lon/lat "
            f"range, extent {extent:.3g}); synth needs lengths: project the polygon to metres "
            "first, or state the length unit with properties.units")


def environment_from_dict(data: dict, *, where: str = "model", name: str = "") -> Environment:
    """Build an environment from a model-file object or a GeoJSON object.

    ``name`` is used when the object names none (the file's stem, say).
    """
    if not isinstance(data, dict):
        raise ModelFileError(f"{where}: expected a JSON object, got {type(data).__name__}")
    kind = data.get("type")
    if kind == "FeatureCollection":
        feats = data.get("features") or []
        polys = [f for f in feats if isinstance(f, dict)
                 and (f.get("geometry") or {}).get("type") == "Polygon"]
        if len(polys) != 1:
            raise ModelFileError(f"{where}: a FeatureCollection must hold exactly one Polygon")
        feat = dict(polys[0])
        if "crs" in data and "crs" not in feat:
            feat["crs"] = data["crs"]
        return environment_from_dict(feat, where=where, name=name)
    if kind == "Feature":
        props = data.get("properties") or {}
        geom = dict(data.get("geometry") or {})
        if "crs" in data and "crs" not in geom:
            geom["crs"] = data["crs"]
        return _from_geojson_polygon(geom, where, props, name)
    if kind == "Polygon":
        return _from_geojson_polygon(data, where, {}, name)
    if kind is not None:
        raise ModelFileError(f"{where}: unsupported GeoJSON type {kind!r} (need a Polygon)")
    if "outer" not in data:
        raise ModelFileError(f"{where}: missing key 'outer' (list of [x, y] vertices)")
    _check_keys(data, where)
    holes = data.get("holes") or []
    if not isinstance(holes, list):
        raise ModelFileError(f"{where}: 'holes' must be a list of rings")
    tol = data.get("tolerances")
    if tol is not None and not isinstance(tol, dict):
        raise ModelFileError(f"{where}: 'tolerances' must be an object")
    try:
        tolerances = None if tol is None else Tolerances.from_dict(tol, scale=1.0)
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{where}: tolerances: {exc}") from None
    numbering = data.get("numbering")
    if numbering is not None:
        numbering = EdgeNumbering.from_dict(numbering, where)
    clearance = data.get("clearance", 0.0)  # written by synth only when > 0
    return Environment(data["outer"], tuple(holes), name=str(data.get("name") or name),
                       description=str(data.get("description", "")),
                       source=str(data.get("source", "")), tolerances=tolerances,
                       units=str(data.get("units") or DEFAULT_UNITS), numbering=numbering,
                       clearance=clearance)


#: The keys of a JSON model file (Environment.to_dict writes them; GeoJSON's free-form
#: ``properties`` are not checked).
MODEL_KEYS = ("name", "description", "source", "units", "outer", "holes", "tolerances",
              "numbering", "clearance")
#: What else synth writes into a model file and does not read back: the stamp of every file
#: (synth.cli.common.stamp), ``synth import``'s provenance and ``synth show --json``'s table.
WRITTEN_KEYS = ("kind", "synth_version", "angles", "import", "edges")


def _check_keys(data: dict, where: str) -> None:
    """Refuse a key synth does not read: a misspelt ``"hole"`` would otherwise be dropped
    in silence, and every answer computed on a room without its obstacles.

    >>> try:
    ...     _check_keys({"outer": [], "hole": []}, "room.json")
    ... except ModelFileError as exc:
    ...     print(str(exc)[:58])
    room.json: unknown key 'hole' (did you mean 'holes'?); a m
    """
    unknown = [k for k in data if k not in MODEL_KEYS and k not in WRITTEN_KEYS]
    if not unknown:
        return
    k = unknown[0]
    more = f" and {len(unknown) - 1} more" if len(unknown) > 1 else ""
    raise ModelFileError(f"{where}: unknown key {k!r}{did_you_mean(k, MODEL_KEYS)}{more}; a "
                         f"model file has {', '.join(MODEL_KEYS)} (notes go in 'description')")


def _from_geojson_polygon(geom: dict, where: str, props: dict, name: str) -> Environment:
    if geom.get("type") != "Polygon":
        raise ModelFileError(f"{where}: unsupported GeoJSON geometry "
                             f"{geom.get('type')!r} (need a Polygon)")
    rings = geom.get("coordinates")
    if not isinstance(rings, list) or not rings:
        raise ModelFileError(f"{where}: GeoJSON Polygon has no coordinates")
    _check_not_geographic(geom, rings, where, bool(props.get("units")))
    return Environment(rings[0], tuple(rings[1:]), name=str(props.get("name") or name),
                       description=str(props.get("description", "")),
                       source=str(props.get("source", "")),
                       units=str(props.get("units") or DEFAULT_UNITS))


def _from_wkt(text: str, where: str, name: str = "") -> Environment:
    try:
        geom = shapely.from_wkt(text.strip())
    except Exception as exc:  # shapely raises GEOSException with a parse message
        raise ModelFileError(f"{where}: malformed WKT ({str(exc).splitlines()[0]})") from None
    if geom.geom_type == "MultiPolygon" and len(geom.geoms) == 1:
        geom = geom.geoms[0]
    if geom.geom_type != "Polygon":
        raise ModelFileError(f"{where}: WKT must be a POLYGON, got {geom.geom_type}")
    return Environment(np.asarray(geom.exterior.coords),
                       tuple(np.asarray(r.coords) for r in geom.interiors), name=name)


def environment_from_text(text: str, *, where: str = "model", name: str = "",
                          fmt: str | None = None) -> Environment:
    """Build an environment from the text of a model file (JSON, GeoJSON or WKT).

    ``fmt`` is ``"wkt"`` or ``"json"``; by default WKT is recognised by its first word.

    Examples
    --------
    >>> environment_from_text("POLYGON ((0 0, 4 0, 4 3, 0 3, 0 0))").n_edges
    4
    """
    try:
        if fmt == "wkt" or (fmt is None and text.lstrip()[:7].upper() in {"POLYGON",
                                                                         "MULTIPO"}):
            return _from_wkt(text, where, name)
        return environment_from_dict(parse_json(text, where), where=where, name=name)
    except InvalidEnvironmentError as exc:
        msg = str(exc)
        raise InvalidEnvironmentError(msg if msg.startswith(where) else
                                      f"{where}: {msg}") from None


def environment_to_text(env: Environment, fmt: str) -> str:
    """The model file text of ``env`` in format ``"json"``, ``"geojson"`` or ``"wkt"``.

    Every format reads back with :func:`environment_from_text`; JSON keeps the user's edge
    numbering and the provenance, GeoJSON keeps them in ``properties``, WKT keeps only the
    rings (as synth stores them).

    Examples
    --------
    >>> env = load_environment("square")
    >>> environment_from_text(environment_to_text(env, "wkt")).n_edges
    4
    """
    if fmt == "json":
        return json.dumps(env.to_dict(), indent=1) + "\n"
    if fmt == "geojson":
        d = env.to_dict()
        closed = [[*r, r[0]] for r in (d["outer"], *d["holes"])]
        props = {k: d[k] for k in ("name", "description", "source", "units")}
        return json.dumps({"type": "Feature", "properties": props,
                           "geometry": {"type": "Polygon", "coordinates": closed}},
                          indent=1) + "\n"
    if fmt == "wkt":
        return env.polygon().wkt + "\n"
    raise InvalidQueryError(f"unknown model format {fmt!r} (json, geojson or wkt)")


def parse_json(text: str, where: str):
    """JSON text of a file, with a one-line ModelFileError naming the file and the place."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelFileError(
            f"{where}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None


def load_environment(source: str | Path) -> Environment:
    """Read a model file, or a built-in model by name.

    Parameters
    ----------
    source : str or Path
        A path to a ``.json``, ``.geojson`` or ``.wkt`` file, a ROS map ``.yaml``
        (:func:`synth.map_import.load_map` with its defaults), or the name of a built-in
        model (see :func:`model_names`).

    Examples
    --------
    >>> env = load_environment("square")
    >>> env.n_edges
    4
    """
    path = Path(source)
    # Only a file shadows a built-in name: a folder called "office" in the working directory
    # must not hide the built-in office plan.
    if not path.is_file():
        for ext in (".json", ".geojson", ".wkt"):
            cand = models_dir() / f"{source}{ext}"
            if cand.exists():
                path = cand
                break
        else:
            if path.is_dir():
                raise ModelFileError(f"{source}: is a folder, not a model file")
            if path.suffix or "/" in str(source):
                raise ModelFileError(f"{source}: no such file")
            known = ", ".join(model_names())
            raise ModelFileError(
                f"unknown model {str(source)!r}: not a file, and not one of {known}")
    where = str(path)
    if path.suffix.lower() in (".yaml", ".yml"):  # a ROS occupancy-grid map
        # Imported on use: PyYAML and Pillow load only for maps.
        from synth.map_import import load_map

        return load_map(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{where}: cannot read ({exc.__class__.__name__})") from None
    return environment_from_text(text, where=where, name=path.stem,
                                 fmt="wkt" if path.suffix.lower() == ".wkt" else None)
