"""The robot options shared by the planning commands: ``--radius``, ``--at``, ``--clearance``,
``--geojson``.

Kept in its own file so that ``plan``, ``patrol`` and ``localize`` each need a few one-line
hunks: ``add_robot_options(parser)``, ``robot_for(model, env, args)`` (the environment the
planner gets: eroded by the radius, with the clearance) and, for files,
``robot_record(data, robot)``.

The default clearance of an imported map is its recorded approximation error: the Hausdorff
distance between the simplified polygon and the pixel walls, plus the chord-to-arc bound of
any erosion (the import's and this one's). A model typed by hand has none (0).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from synth.cli.common import nonneg_float, point
from synth.errors import InvalidQueryError, SynthError
from synth.robot import RobotEnvironment, robot_environment, wall_contacts

__all__ = ["add_robot_options", "robot_for", "robot_record", "map_provenance", "map_import_of",
           "format_contacts"]


def add_robot_options(p: argparse.ArgumentParser, *, geojson: bool = False) -> None:
    """``--radius R``, ``--clearance D`` and (``geojson=True``) ``--geojson OUT``."""
    p.add_argument("--radius", type=nonneg_float, default=0.0, metavar="R",
                   help="robot radius, model units (metres for a map): plan for the centre "
                        "in the free space eroded by R, and report where the disc touches "
                        "the real walls (default 0: a point robot)")
    p.add_argument("--at", type=point, default=None, metavar="X,Y",
                   help="with --radius: a point (model units) in the piece of the eroded "
                        "free space to plan in, when the radius splits it (default: the "
                        "only piece; for a map, the only one of at least its import's "
                        "min area)")
    p.add_argument("--clearance", type=nonneg_float, default=None, metavar="D",
                   help="every beam passes every wall by D and lands D inside its target, "
                        "model units (metres for a map) (default: for a ROS map .yaml or a "
                        "file written by synth import, its recorded approximation error "
                        "(Hausdorff distance plus erosion arc bounds); otherwise 0)")
    if geojson:
        p.add_argument("--geojson", metavar="OUT",
                       help="also write the plan as GeoJSON: stages as LineStrings with "
                            "their action intervals (radians) as properties, in the model's "
                            "frame (the map frame, metres, for a map) (default: not written)")


def map_import_of(source: str | None):
    """The :class:`synth.map_import.MapImport` of a ROS map ``.yaml`` source (imported with
    the defaults), for figures over the map image; None for any other source.

    >>> map_import_of("two_rooms") is None
    True
    """
    if not source or Path(source).suffix.lower() not in (".yaml", ".yml"):
        return None
    if not Path(source).is_file():
        return None
    from synth.map_import import import_map

    return import_map(source)


def map_provenance(source: str | None) -> dict | None:
    """The import record of a model source: a ROS map ``.yaml`` (imported with the defaults
    of :func:`synth.map_import.import_map`) or a ``.json`` written by ``synth import`` (its
    ``"import"`` object); None for anything else.

    >>> map_provenance("two_rooms") is None
    True
    """
    if not source or source == "-":
        return None
    path = Path(source)
    if not path.is_file():
        return None
    if path.suffix.lower() in (".yaml", ".yml"):
        from synth.map_import import import_map

        return import_map(path).to_dict()
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        rec = data.get("import") if isinstance(data, dict) else None
        return rec if isinstance(rec, dict) else None
    return None


def robot_for(source: str | None, env, args: argparse.Namespace) -> RobotEnvironment:
    """The robot the options describe, for the model ``source`` loaded as ``env``."""
    radius = float(getattr(args, "radius", 0.0) or 0.0)
    if getattr(args, "at", None) is not None and radius <= 0:
        raise InvalidQueryError("--at X,Y picks a piece of the free space that --radius "
                                "erodes: give --radius R too")
    clearance = getattr(args, "clearance", None)
    prov = map_provenance(source) if (clearance is None or radius > 0) else None
    arc_bound = None
    if prov is not None and radius > 0:
        arc_bound = float(prov.get("resolution", 0.0)) / 4 or None  # as synth import does
    if clearance is None:
        if prov is None:
            clearance = 0.0
        else:
            clearance = float(prov.get("hausdorff", 0.0)) + float(prov.get("arc_bound", 0.0))
            if radius > 0:
                clearance += arc_bound if arc_bound is not None else 0.01 * radius
    # A map's specks below its import's min area are noise there, and here too: a radius
    # that leaves one beside the free space does not split it.
    min_area = float(prov.get("min_area", 0.0)) if prov is not None else 0.0
    try:
        return robot_environment(env, radius=radius, clearance=clearance, arc_bound=arc_bound,
                                 at=getattr(args, "at", None), min_area=min_area)
    except SynthError as exc:
        raise InvalidQueryError(f"--radius {radius:g}: {exc}") from None


def robot_record(data: dict, robot: RobotEnvironment) -> dict:
    """A plan file's object with the robot (radius, arc bound, clearance) and, for a disc,
    each stage's contacts on the real walls, under ``"robot"``; unchanged for a point robot
    without clearance."""
    if robot.radius <= 0 and robot.clearance <= 0:
        return data
    rec = robot.to_dict()
    if robot.radius > 0 and data.get("stages"):
        rec["wall_contacts"] = wall_contacts(data, robot)
    return {**data, "robot": rec}


def format_contacts(data: dict, robot: RobotEnvironment) -> str:
    """The disc's contacts on the real walls, one line per stage (empty for a point)."""
    if robot.radius <= 0 or not data.get("stages"):
        return ""
    lines = [f"contacts on the real walls (radius {robot.radius:g}):"]
    for c in wall_contacts(data, robot):
        (x0, y0), (x1, y1) = c["points"]
        where = (f"{c['edge']} [{c['interval'][0]:.4f}, {c['interval'][1]:.4f}]"
                 if "edge" in c else "corner")
        lines.append(f"  stage {c['stage'] + 1}: {where}  ({x0:.4f}, {y0:.4f}) - "
                     f"({x1:.4f}, {y1:.4f})")
    return "\n".join(lines)
