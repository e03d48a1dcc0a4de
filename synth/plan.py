"""Plan records: the answer to a navigation query, and its self-contained JSON file.

A :class:`Plan` is frozen and carries everything an independent checker needs (DESIGN §1):
the environment as oriented by synth, the start and goal sets as coordinates, and for every
stage the endpoints of its source and target pieces and its action interval. An infeasible
query is a plan too, with no stages, status ``infeasible`` and a ``reason``.

The JSON object of :meth:`Plan.to_dict` is the DESIGN §1 plan-file format; the keys it adds
(``narrowest_width``, ``bounces``, ``max_bounces``, ``min_width``, ``reason``, ``timings``,
``start.edge``, ``goal.edge``) only add information.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from synth.environment import Environment
from synth.errors import ModelFileError
from synth.model_files import environment_from_dict, parse_json
from synth.status import Outcome, Status, accuracy_warnings
from synth.status import timings as as_timings

__all__ = ["KINDS", "PlanSet", "Stage", "Plan", "load_plan"]

#: The plan-file kinds :class:`Plan` reads and writes.
KINDS = ("navigation", "patrol")
#: Keys every stage plan file has (anything else is the kind's ``extra``).
_COMMON = frozenset({"kind", "environment", "start", "goal", "stages", "constant", "objective",
                     "required_accuracy", "narrowest_width", "bounces", "max_bounces",
                     "min_width", "min_incidence", "candidates", "status", "reason", "certified",
                     "timings", "warnings"})

Point = tuple[float, float]


def _pt(p) -> Point:
    return (float(p[0]), float(p[1]))


def _pair(v, what: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in v)
    except (TypeError, ValueError):
        raise ModelFileError(f"plan: {what} must be a pair of numbers, got {v!r}") from None
    return (a, b)


def _endpoints(v, what: str) -> tuple[Point, Point]:
    try:
        p, q = v
        return (_pair(p, what), _pair(q, what))
    except (TypeError, ValueError):
        raise ModelFileError(f"plan: {what} must be two [x, y] points, got {v!r}") from None


def _ids(v) -> tuple[int, ...]:
    return tuple(int(x) for x in v) if isinstance(v, (list, tuple)) else (int(v),)


def _ids_json(ids: tuple[int, ...]):
    return ids[0] if len(ids) == 1 else list(ids)


@dataclass(frozen=True)
class PlanSet:
    """A start or goal set as stored in a plan: a piece of one line segment of the boundary.

    Attributes
    ----------
    segments : tuple of int
        The segments of P' the set covers (one, or all segments of an original edge).
    edge : int
        The original edge the set lies on.
    endpoints : ((x, y), (x, y))
        Start and end of the line segment the set lies on: the segment's, or the edge's when
        the set spans several segments.
    interval : (lo, hi)
        Arc lengths along ``endpoints`` from its first point.

    Examples
    --------
    >>> s = PlanSet((0,), 0, ((0.0, 0.0), (200.0, 0.0)), (0.0, 200.0))
    >>> s.to_dict()["segment"], PlanSet.from_dict(s.to_dict()) == s
    (0, True)
    """

    segments: tuple[int, ...]
    edge: int
    endpoints: tuple[Point, Point]
    interval: tuple[float, float]

    @property
    def length(self) -> float:
        """Length of the line segment ``endpoints``."""
        (x0, y0), (x1, y1) = self.endpoints
        return math.hypot(x1 - x0, y1 - y0)

    @property
    def whole(self) -> bool:
        """True when the set is the whole line segment (not a sub-interval)."""
        return self.interval[0] <= 0.0 and self.interval[1] >= self.length * (1 - 1e-12)

    def to_dict(self) -> dict:
        d: dict = {}
        if len(self.segments) == 1:
            d["segment"] = self.segments[0]
        else:
            d["segments"] = list(self.segments)
        d["edge"] = self.edge
        d["endpoints"] = [list(self.endpoints[0]), list(self.endpoints[1])]
        d["interval"] = list(self.interval)
        return d

    @classmethod
    def from_dict(cls, d: dict, what: str = "set") -> PlanSet:
        if not isinstance(d, dict):
            raise ModelFileError(f"plan: {what} must be an object")
        if "segment" in d:
            segs = (int(d["segment"]),)
        elif "segments" in d:
            segs = _ids(d["segments"])
        else:
            raise ModelFileError(f"plan: {what} has neither 'segment' nor 'segments'")
        return cls(segs, int(d.get("edge", -1)),
                   _endpoints(d.get("endpoints"), f"{what}.endpoints"),
                   _pair(d.get("interval"), f"{what}.interval"))


@dataclass(frozen=True)
class Stage:
    """One stage: from anywhere in the source piece, any action in ``actions`` lands the robot
    in the target piece.

    Attributes
    ----------
    source, target : tuple of int
        Segment ids (several when the piece is a whole original edge of several segments).
    source_endpoints, target_endpoints : ((x, y), (x, y))
        The line segments the source and target lie on (segment, or edge for a whole edge).
    actions : (lo, hi)
        Action interval in radians, CCW from the source's direction (DESIGN §1).
    nominal : float or None
        The nominal heading inside ``actions`` (patrol stages), written when set.
    """

    source: tuple[int, ...]
    target: tuple[int, ...]
    source_endpoints: tuple[Point, Point]
    target_endpoints: tuple[Point, Point]
    actions: tuple[float, float]
    nominal: float | None = None

    @property
    def width(self) -> float:
        return self.actions[1] - self.actions[0]

    def to_dict(self) -> dict:
        d = {
            "from": _ids_json(self.source),
            "to": _ids_json(self.target),
            "from_endpoints": [list(p) for p in self.source_endpoints],
            "to_endpoints": [list(p) for p in self.target_endpoints],
            "actions": list(self.actions),
        }
        if self.nominal is not None:
            d["nominal"] = self.nominal
        return d

    @classmethod
    def from_dict(cls, d: dict, k: int = 0) -> Stage:
        what = f"stage {k}"
        if not isinstance(d, dict):
            raise ModelFileError(f"plan: {what} must be an object")
        try:
            src, dst = _ids(d["from"]), _ids(d["to"])
        except (KeyError, TypeError, ValueError):
            raise ModelFileError(f"plan: {what} needs integer 'from' and 'to'") from None
        nominal = d.get("nominal")
        return cls(src, dst, _endpoints(d.get("from_endpoints"), f"{what}.from_endpoints"),
                   _endpoints(d.get("to_endpoints"), f"{what}.to_endpoints"),
                   _pair(d.get("actions"), f"{what}.actions"),
                   None if nominal is None else float(nominal))


@dataclass(frozen=True, eq=False)
class Plan(Outcome):
    """A plan file's record (or the record that no strategy exists), immutable.

    The one reader and writer of DESIGN §1's plan file for the stage plans: navigation and
    funnel plans (kind ``navigation``) and patrols (kind ``patrol``: the stages form a cycle
    from ``start`` back to it, and ``extra`` holds the ``cycle`` and ``request`` objects).

    Attributes
    ----------
    environment : Environment
    start, goal : PlanSet or None
        None only for a patrol without a cycle. A patrol's goal is its start.
    stages : tuple of Stage
        Empty when infeasible.
    constant : bool
        One action interval serves every stage.
    objective : str
        ``fewest``, ``constant``, ``widest`` or ``total-width``.
    value : float or None
        The objective's value: bounces (fewest), interval width (constant), narrowest width
        (widest), sum of widths (total-width); None when infeasible.
    status : Status
        A graph search is exact, so navigation plans are ``optimal`` or ``infeasible``; a
        funnel plan (a local NLP optimum over candidate paths) is ``feasible``;
        ``solver_error`` marks a plan whose geometric re-check failed (reported, not hidden).
    reason : str
        Why the plan is infeasible (or failed its check, or what its status means); may be
        empty when optimal.
    certified : bool
        True when :func:`synth.certify.certify_plan` found no failure.
    max_bounces : int
    min_width : float
    min_incidence : float
        The grazing margin the plan was made with (radians): no stage leaves within it of
        its wall (0 for files written before it was recorded).
    candidates : int
        Candidate paths searched (funnel plans; 0 for the exact graph searches).
    timings : mapping
        Stage name -> seconds.
    kind : str
        ``navigation`` or ``patrol``.
    extra : mapping
        Kind-specific JSON objects written beside the common keys (and read back).

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> from synth.navigate import plan_navigation
    >>> plan = plan_navigation(bounce_graph(load_environment("two_rooms")), 0, 16)
    >>> plan.status, plan.found, plan.path, round(plan.required_accuracy, 4)
    ('optimal', True, (0, 18, 9, 16), 0.0622)
    >>> Plan.from_dict(plan.to_dict()).to_dict() == plan.to_dict()
    True
    """

    environment: Environment
    start: PlanSet | None
    goal: PlanSet | None
    stages: tuple[Stage, ...]
    constant: bool
    objective: str
    value: float | None
    status: Status
    reason: str = ""
    certified: bool = False
    max_bounces: int = 0
    min_width: float = 0.0
    min_incidence: float = 0.0
    candidates: int = 0
    timings: Mapping[str, float] = field(default_factory=as_timings, repr=False)
    kind: str = "navigation"
    extra: Mapping = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))
        object.__setattr__(self, "timings", as_timings(**dict(self.timings)))

    # ------------------------------------------------------------------ derived facts
    def _has_strategy(self) -> bool:
        return len(self.stages) > 0

    @property
    def bounces(self) -> int:
        return len(self.stages)

    @property
    def intervals(self) -> tuple[tuple[float, float], ...]:
        return tuple(s.actions for s in self.stages)

    @property
    def path(self) -> tuple[int, ...]:
        """Segment sequence (the first segment of a multi-segment start or goal)."""
        if not self.stages:
            return ()
        return (self.stages[0].source[0], *(s.target[0] for s in self.stages))

    @property
    def narrowest_width(self) -> float | None:
        """Narrowest interval the robot must execute: a stage's actions under the fixed rule;
        under another rule (``extra["rule"]``) the narrowest of its commands (the launch and
        the rule's parameter intervals), since the stage actions are then their effect."""
        if not self.stages:
            return None
        cmds = [c for c in self.rule_commands if c is not None]
        if cmds:
            return min(c[1] - c[0] for c in cmds)
        return min(s.width for s in self.stages)

    @property
    def rule(self) -> str:
        """The bounce rule the plan is executed with (DESIGN §1); ``fixed`` unless the file's
        ``rule`` object names another."""
        r = self.extra.get("rule")
        return str(r.get("name", "fixed")) if isinstance(r, Mapping) else "fixed"

    @property
    def rule_commands(self) -> tuple:
        """Per stage, what the robot is told under a non-fixed rule: the launch interval at
        stage 0, then the rule's parameter interval at each bounce (None for ``specular``).
        Empty for the fixed rule, whose commands are the stage actions."""
        r = self.extra.get("rule")
        if not isinstance(r, Mapping) or r.get("name", "fixed") == "fixed":
            return ()
        return tuple(None if c is None else (float(c[0]), float(c[1]))
                     for c in r.get("commands", ()))

    @property
    def warnings(self) -> tuple[str, ...]:
        """Why a found plan is degenerate (accuracy below the floor, a stage grazing its wall);
        empty when it is not (:func:`synth.status.accuracy_warnings`)."""
        if not self.found:
            return ()
        return accuracy_warnings(self.required_accuracy,
                                 self.environment.tolerances.accuracy_floor, self.intervals)

    @property
    def required_accuracy(self) -> float | None:
        """ε = narrowest width / 2: the robot may err by ε from each interval's midpoint."""
        w = self.narrowest_width
        return None if w is None else 0.5 * w

    # ------------------------------------------------------------------ display
    def _repr_png_(self) -> bytes:
        """A notebook shows the plan: environment, start and goal sets, simulated robots."""
        from synth.plot import plan_png  # the figure stage, on use (see the layering test)

        return plan_png(self)

    @property
    def __geo_interface__(self) -> dict:
        """GeoJSON FeatureCollection: the environment polygon and each stage's source and
        target line pieces (properties: stage, role, actions in radians)."""
        feats = [{"type": "Feature", "properties": {"role": "environment"},
                  "geometry": self.environment.__geo_interface__}]
        for k, s in enumerate(self.stages):
            for role, ends in (("from", s.source_endpoints), ("to", s.target_endpoints)):
                feats.append({"type": "Feature",
                              "properties": {"stage": k, "role": role,
                                             "actions": list(s.actions)},
                              "geometry": {"type": "LineString",
                                           "coordinates": [list(p) for p in ends]}})
        return {"type": "FeatureCollection", "features": feats}

    # ------------------------------------------------------------------ conversion
    def to_dict(self) -> dict:
        """The DESIGN §1 plan-file object (JSON-ready)."""
        d = {
            "kind": self.kind,
            "environment": self.environment.to_dict(),
            "start": None if self.start is None else self.start.to_dict(),
            "goal": None if self.goal is None else self.goal.to_dict(),
            "stages": [s.to_dict() for s in self.stages],
            "constant": self.constant,
            "objective": {"name": self.objective, "value": self.value},
            "required_accuracy": self.required_accuracy,
            "narrowest_width": self.narrowest_width,
            "bounces": self.bounces,
            "max_bounces": self.max_bounces,
            "min_width": self.min_width,
            "min_incidence": self.min_incidence,
            "candidates": self.candidates,
            "status": self.status,
            "reason": self.reason,
            "certified": self.certified,
            "warnings": list(self.warnings),
            "timings": dict(self.timings),
        }
        d.update(self.extra)
        return d

    def to_json(self, path=None) -> str:
        """The plan as JSON text; also written to ``path`` when given."""
        text = json.dumps(self.to_dict(), indent=1) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, d: dict) -> Plan:
        """Rebuild a plan from its plan-file object (raises ModelFileError when malformed)."""
        if not isinstance(d, dict):
            raise ModelFileError("plan: expected a JSON object")
        needed = ("environment", "stages", "status") + (
            ("start", "goal") if d.get("kind", "navigation") == "navigation" else ())
        for key in needed:
            if key not in d:
                raise ModelFileError(f"plan: missing key {key!r}")
        kind = d.get("kind", "navigation")
        if kind not in KINDS:
            raise ModelFileError(f"plan: kind {kind!r} is not a stage plan "
                                 f"({', '.join(KINDS)})")
        if d["status"] not in set(Status):
            raise ModelFileError(f"plan: unknown status {d['status']!r}")
        env = environment_from_dict(d["environment"], where="plan environment")
        obj = d.get("objective") or {}
        stages = d["stages"]
        if not isinstance(stages, list):
            raise ModelFileError("plan: 'stages' must be a list")
        value = obj.get("value")
        start = None if d.get("start") is None else PlanSet.from_dict(d["start"], "start")
        # A patrol's goal is the first invariant set of its cycle: its start, unless the plan
        # enters the cycle from another start set (``entry`` stages first).
        goal = (PlanSet.from_dict(d["goal"], "goal") if d.get("goal") is not None
                else start if kind == "patrol" else PlanSet.from_dict(d["goal"], "goal"))
        count = d.get("candidates", 0)
        return cls(
            environment=env,
            start=start,
            goal=goal,
            stages=tuple(Stage.from_dict(s, k) for k, s in enumerate(stages)),
            constant=bool(d.get("constant", False)),
            objective=str(obj.get("name", "")),
            value=None if value is None else float(value),
            status=Status(d["status"]),
            reason=str(d.get("reason", "")),
            certified=bool(d.get("certified", False)),
            max_bounces=int(d.get("max_bounces", len(stages))),
            min_width=float(d.get("min_width", 0.0)),
            min_incidence=float(d.get("min_incidence", 0.0)),
            candidates=int(count["count"] if isinstance(count, dict) else count),
            timings=as_timings(**{str(k): float(v) for k, v in (d.get("timings") or {}).items()}),
            kind=kind,
            extra={k: v for k, v in d.items() if k not in _COMMON},
        )


def load_plan(path) -> Plan:
    """Read a plan file written by :meth:`Plan.to_json`.

    Examples
    --------
    >>> import tempfile, os
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> from synth.navigate import plan_navigation
    >>> plan = plan_navigation(bounce_graph(load_environment("square")), 0, 2)
    >>> out = os.path.join(tempfile.mkdtemp(), "p.json")
    >>> load_plan(plan.to_json(out) and out).path == plan.path
    True
    """
    where = str(path)
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{where}: cannot read plan ({exc.__class__.__name__})") from None
    data = parse_json(text, where)
    try:
        return Plan.from_dict(data)
    except ModelFileError as exc:
        raise ModelFileError(f"{where}: {exc}") from None
