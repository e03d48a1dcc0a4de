"""A disc robot on a map: the centre's environment, contacts on the real walls, GeoJSON.

A robot of radius R plans in the free space eroded by R (:func:`robot_environment`, the same
erosion as ``synth import --radius``: :func:`synth.map_import._erode`, whose arcs are chains of
chords within a recorded bound of the true circle). Its plans are for the centre; where the
disc touches a real wall is the point of the original boundary nearest the centre
(:func:`wall_contacts`). :func:`plan_geojson` writes a plan as a GeoJSON FeatureCollection in
the environment's own frame (for an imported map: the map frame, metres).

Why a module of its own: the erosion and the contacts belong to neither the import (which
never sees a plan) nor the planners (which never see the real walls).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point

from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.map_import import _erode

__all__ = ["RobotEnvironment", "robot_environment", "wall_contacts", "plan_geojson",
           "DEFAULT_ARC_FRACTION"]

#: Default chord-to-arc bound of the erosion, as a fraction of the radius (when no map
#: resolution says better): 1 % of R is well below any clearance that matters for R.
DEFAULT_ARC_FRACTION = 0.01


@dataclass(frozen=True, eq=False)
class RobotEnvironment:
    """Where a robot's centre plans, and the walls it really touches.

    Attributes
    ----------
    env : Environment
        The environment the planner gets: eroded by ``radius`` (when > 0), with
        ``clearance``.
    walls : Environment
        The original environment (the real walls).
    radius : float
        The robot's radius (model units).
    arc_bound : float
        Largest distance between the erosion's chords and the true arcs (0 without radius).
    clearance : float
        The clearance the plans are made with (``env.clearance``).
    """

    env: Environment
    walls: Environment
    radius: float = 0.0
    arc_bound: float = 0.0
    clearance: float = 0.0

    def to_dict(self) -> dict:
        return {"radius": self.radius, "arc_bound": self.arc_bound,
                "clearance": self.clearance}


def robot_environment(env: Environment, *, radius: float = 0.0, clearance: float = 0.0,
                      arc_bound: float | None = None, at=None,
                      min_area: float = 0.0) -> RobotEnvironment:
    """The environment a robot of ``radius`` plans in, with ``clearance``.

    Parameters
    ----------
    env : Environment
        The real walls.
    radius : float
        Robot radius (model units, >= 0); 0 is a point robot (no erosion).
    clearance : float
        Clearance of every planned beam (model units, >= 0; :mod:`synth.clearance`).
    arc_bound : float, optional
        Chord-to-arc bound of the erosion; default :data:`DEFAULT_ARC_FRACTION` of the radius.
    at : (x, y), optional
        A point in the piece to keep when the erosion splits the free space.
    min_area : float
        Pieces of the erosion smaller than this (model units squared) are specks: dropped,
        and no split without ``at`` (a map's import min area; default 0: every piece counts).

    Raises
    ------
    InvalidQueryError
        A negative or non-finite radius or clearance; an erosion that leaves nothing or
        splits the free space (how many pieces) without ``at``.

    Examples
    --------
    The erosion is by the radius plus the arc bound (0.5 + 1 %), so that its chords, cutting
    inside the true arcs, keep the centre at least R from every wall:

    >>> box = Environment([[0, 0], [4, 0], [4, 3], [0, 3]])
    >>> r = robot_environment(box, radius=0.5, clearance=0.01)
    >>> r.env.outer.tolist(), r.env.clearance
    ([[0.505, 0.505], [3.495, 0.505], [3.495, 2.495], [0.505, 2.495]], 0.01)
    """
    for name, v in (("radius", radius), ("clearance", clearance)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InvalidQueryError(f"{name} must be a number >= 0, got {v!r}")
    radius, clearance = float(radius), float(clearance)
    if radius == 0:
        return RobotEnvironment(env.with_clearance(clearance), env, 0.0, 0.0, clearance)
    bound = DEFAULT_ARC_FRACTION * radius if arc_bound is None else float(arc_bound)
    where = env.name or "environment"
    try:
        poly, _ = _erode(env.polygon(), radius, bound, float(min_area), at, where)
    except ValueError as exc:  # InvalidEnvironmentError: nothing left, or split
        raise InvalidQueryError(str(exc)) from None
    poly = shapely.set_precision(poly, 0.0)
    eroded = Environment(np.asarray(poly.exterior.coords),
                         tuple(np.asarray(r.coords) for r in poly.interiors),
                         name=env.name, description=f"{env.description}, radius {radius:g}",
                         source=env.source, units=env.units, clearance=clearance)
    return RobotEnvironment(eroded, env, radius, bound, clearance)


def wall_contacts(plan: dict, robot: RobotEnvironment) -> list[dict]:
    """Where each stage's disc touches the real walls: the ends of where it lands (the target
    piece less the clearance at both ends) moved onto the nearest points of the original
    boundary.

    Returns one dict per stage: ``stage``, ``points`` (the two contact points, model units),
    and, when both lie on one real edge, ``edge`` (the user's ``eK``) and ``interval`` (arc
    lengths from the user's start vertex of that edge). A point robot's contacts are its
    target pieces themselves.

    Examples
    --------
    >>> box = Environment([[0, 0], [4, 0], [4, 3], [0, 3]])
    >>> r = robot_environment(box, radius=0.5)
    >>> plan = {"stages": [{"to_endpoints": [[3.5, 2.5], [0.5, 2.5]]}],
    ...         "goal": {"interval": [1.0, 2.0]}}
    >>> c = wall_contacts(plan, r)[0]
    >>> c["edge"], [round(v, 4) for v in c["interval"]]
    ('e2', [1.5, 2.5])
    """
    walls = robot.walls
    boundary = walls.polygon().boundary
    stages = plan.get("stages") or []
    out = []
    for k, st in enumerate(stages):
        a, b = (np.asarray(p, float) for p in st["to_endpoints"])
        ln = float(np.hypot(*(b - a)))
        lo, hi = (plan["goal"]["interval"] if k == len(stages) - 1 and plan.get("goal")
                  else (0.0, ln))
        t = (b - a) / ln
        # Where the centre lands: at least the clearance inside the piece (and a hair
        # inside, so that a piece ending at a rounded corner is not taken for the wall next
        # to it, which lies exactly as far).
        inset = min(max(robot.clearance, 1e-6 * ln), 0.5 * (hi - lo))
        ends = [a + (lo + inset) * t, a + (hi - inset) * t]
        pts = [boundary.interpolate(boundary.project(Point(p))) for p in ends]
        xy = [[round(q.x, 12), round(q.y, 12)] for q in pts]
        rec = {"stage": k, "points": xy}
        try:
            (e0, s0), (e1, s1) = (walls.locate(p) for p in xy)
        except (ValueError, InvalidQueryError):
            e0, e1 = -1, -2
        if e0 == e1:
            u0, u1 = walls.user_interval(e0, min(s0, s1), max(s0, s1))
            rec.update(edge=walls.edge_name(e0), interval=[round(u0, 12), round(u1, 12)])
        out.append(rec)
    return out


def _ray_hit(p, d, a, b):
    """Where the ray p + s d meets the line a -> b (None when parallel or behind)."""
    e = b - a
    den = d[0] * e[1] - d[1] * e[0]
    if abs(den) < 1e-300:
        return None
    s = ((a[0] - p[0]) * e[1] - (a[1] - p[1]) * e[0]) / den
    return None if s <= 0 else p + s * d


def plan_geojson(plan: dict, *, contacts: list[dict] | None = None) -> dict:
    """A navigation plan as a GeoJSON FeatureCollection (the environment's frame).

    Features: the environment polygon (``role: environment``); the start and goal sets as
    LineStrings (``role: start`` / ``goal``); one LineString per stage (``role: stage``) from
    the middle of its source piece along the middle of its action interval to the target's
    line, with properties ``stage``, ``from``, ``to``, ``actions`` ([lo, hi] radians),
    ``actions_deg``, ``width``, ``from_endpoints``, ``to_endpoints``; and, given
    ``contacts`` (:func:`wall_contacts`), each stage's contact on the real walls
    (``role: wall contact``). The collection carries ``clearance`` and ``units`` as
    members of its own.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> from synth.navigate import plan_navigation
    >>> d = plan_navigation(bounce_graph(load_environment("two_rooms")), 0, 16).to_dict()
    >>> g = plan_geojson(d)
    >>> [f["properties"]["role"] for f in g["features"]][:4]
    ['environment', 'start', 'goal', 'stage']
    >>> g["features"][3]["geometry"]["type"], len(g["features"][3]["properties"]["actions"])
    ('LineString', 2)
    """
    env = plan["environment"]
    rings = [env["outer"], *env.get("holes", [])]
    feats = [{"type": "Feature", "properties": {"role": "environment",
                                                "name": env.get("name", "")},
              "geometry": {"type": "Polygon",
                           "coordinates": [[*r, r[0]] for r in rings]}}]

    def piece(s, role):
        a, b = (np.asarray(p, float) for p in s["endpoints"])
        t = (b - a) / float(np.hypot(*(b - a)))
        lo, hi = s["interval"]
        return {"type": "Feature", "properties": {"role": role, "interval": [lo, hi]},
                "geometry": {"type": "LineString",
                             "coordinates": [(a + lo * t).tolist(), (a + hi * t).tolist()]}}

    for role in ("start", "goal"):
        if plan.get(role):
            feats.append(piece(plan[role], role))
    stages = plan.get("stages") or []
    for k, st in enumerate(stages):
        a, b = (np.asarray(p, float) for p in st["from_endpoints"])
        ln = float(np.hypot(*(b - a)))
        t = (b - a) / ln
        nrm = np.array([-t[1], t[0]])
        lo, hi = (plan["start"]["interval"] if k == 0 else (0.0, ln))
        p = a + 0.5 * (lo + hi) * t
        th = 0.5 * (st["actions"][0] + st["actions"][1])
        ta, tb = (np.asarray(q, float) for q in st["to_endpoints"])
        q = _ray_hit(p, math.cos(th) * t + math.sin(th) * nrm, ta, tb)
        q = 0.5 * (ta + tb) if q is None else q
        lo_a, hi_a = st["actions"]
        feats.append({"type": "Feature",
                      "properties": {"role": "stage", "stage": k, "from": st.get("from"),
                                     "to": st.get("to"), "actions": [lo_a, hi_a],
                                     "actions_deg": [math.degrees(lo_a), math.degrees(hi_a)],
                                     "width": hi_a - lo_a,
                                     "from_endpoints": st["from_endpoints"],
                                     "to_endpoints": st["to_endpoints"]},
                      "geometry": {"type": "LineString",
                                   "coordinates": [p.tolist(), q.tolist()]}})
    for c in contacts or []:
        props = {"role": "wall contact", "stage": c["stage"]}
        props.update({k: c[k] for k in ("edge", "interval") if k in c})
        feats.append({"type": "Feature", "properties": props,
                      "geometry": {"type": "LineString", "coordinates": c["points"]}})
    return {"type": "FeatureCollection", "units": env.get("units", ""),
            "clearance": env.get("clearance", 0.0), "features": feats}
