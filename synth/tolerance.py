"""One tolerance policy: every numeric tolerance synth decides with, in one frozen record.

Lengths are relative to the environment's scale (the larger side of its bounding box), so
answers do not change under uniform scaling; angles are absolute radians. An environment makes
its record once (:attr:`synth.environment.Environment.tolerances`); the stage entry points take
it explicitly (``tolerances=``, default the environment's) and every result records the one it
was made with (:meth:`Tolerances.to_dict`).

What is decided *exactly* (rational arithmetic on the float inputs): orientation and
on-segment predicates, the ray-shooting sign tests the float filter cannot decide, and the
exact re-decisions of the certificate. What is decided in floats *with a tolerance*: the
graph's visibility passes and :func:`synth.transition.beam_is_safe`'s beam test (touching
within ``certify`` counts as failing, so a pass keeps that margin).

Numbers that are *not* in this record, because they are model parameters rather than
tolerances (each documented where it is defined): the one default grazing margin of every
planner, :data:`MIN_INCIDENCE` (0.01 rad: no stage leaves within it of its wall unless the
query asks for another ``min_incidence``), ``nlp._DEN`` for the funnel NLP,
``funnel.LOCALIZE_MIN_WIDTH``, the convex models'
``optimize.PIN_BAND``, navigation's objective tie ``navigate._TIE`` (1e-9 rad), the
visibility pass's angular sightline gap ``visibility._ANG_EPS`` (1e-11 rad), the map importer's
component fractions, and the simulator's exact ray decisions (``simulate.RAY_TOL`` = 0).
:func:`synth.raycast.ray_shoot` takes segment arrays, not an environment: its default relative
tolerance equals ``Tolerances().length_rel``.

Examples
--------
>>> tol = Tolerances(scale=100.0)
>>> f"{tol.length:.0e} {tol.feature:.0e} {tol.rounding:.0e}"
'1e-07 2e-04 1e-06'
>>> Tolerances(scale=100.0, length_rel=1e-8).length
1e-06
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from synth.errors import did_you_mean

__all__ = ["MIN_INCIDENCE", "Tolerances"]

#: The default grazing margin (radians) of every planner (navigation, funnel, patrol): no stage
#: leaves within it of its wall, so no plan drives along a wall. 0.01 rad is 0.57 degrees; a
#: heading along the wall is neither executable nor bounded in cot coordinates (cot 0.01 = 100
#: keeps the convex patrol models accurate, where 1e-3 made Clarabel report "inaccurate").
#: Queries take ``min_incidence`` (CLI ``--min-incidence``) to ask for another margin.
MIN_INCIDENCE = 0.01


@dataclass(frozen=True)
class Tolerances:
    """Numeric tolerances of one environment.

    Parameters
    ----------
    scale : float
        The environment's length scale (model units), > 0.
    length_rel : float
        Length tolerance of the float predicates and visibility passes, relative to ``scale``.
    certify_rel : float
        Margin, relative to ``scale``, by which a certified beam must clear every blocker and
        land inside its target (touching within it fails).
    feature_rel : float
        The smallest feature the geometry resolves, relative to ``scale``: a hole closer to
        the outer ring or to another hole, a vertex closer to a non-adjacent edge, or an edge
        shorter than this is refused at load with a one-line error. Why 2e-6: a vertex at
        distance d from a beam's source is cleared by a ray rounded inward by a margin m with
        clearance ~m d, and the certificate needs more than ``certify`` (1e-9 of the scale);
        with the widest margin the graph tries (1e-3 rad) that needs d > 1e-6 of the scale.
        Measured (a hole approaching a wall, two shapes, every arc against ray sampling):
        false arcs up to gaps of 1e-8, missed arcs up to 3e-7, none from 1e-6 up. 2e-6 keeps
        a factor 2 above that and 5 below the smallest feature of the reference corpus
        (9.95e-6, a room-and-corridor polygon).
    turn : float
        Radians: the smallest turn at a vertex other than exactly 0 (a collinear vertex, kept
        and decided exactly). Intervals to an adjacent edge reach within ``rounding`` (1e-6)
        of 0 or π, so a neighbour bent by less than that lies inside them: measured on star
        polygons with one near-collinear vertex, arcs fail ray sampling for turns of 1e-8 to
        1e-7 rad, none from 3e-7. 1e-5 keeps a factor 10 above the rounding; the smallest
        nonzero turn of the corpus and the models is 7.5e-4.
    rounding : float
        Radians: every reported action interval is shrunk by this at both ends; intervals
        that fail the beam certificate at it are retried at :attr:`margins`.
    grazing : float
        Radians: the smallest angle between a planned heading and its wall (no stage leaves
        within this of the wall, whatever the planner).
    pad_rel : float
        Tracked position sets are widened by this fraction of ``scale`` at both ends
        (outward rounding), ten times ``certify_rel`` so a padded set still certifies.
    end_rel : float
        The funnel NLP keeps a landing this fraction of ``scale`` from a target end the beam
        test must see it clear of (100 times ``certify_rel``).
    file_rel : float
        Slack, relative to ``scale``, for coordinates a plan file wrote and the certificate
        reads back (JSON round trips and re-derived arc lengths).
    accuracy_floor : float
        Radians: an answer needing a turning accuracy ε below this is still returned, but
        with a warning that no real robot executes it (1e-4 rad is 0.0057°).
    widen : float
        The exact certificate widens a stage's actions by this many radians and its source
        piece by this fraction of ``scale``: far above the rounding of a float heading or a
        float point on an edge (~1e-16), far below the inward ``rounding``, so it covers every
        ray a simulator can draw and rejects no stored arc.
    """

    scale: float = 1.0
    length_rel: float = 1e-9
    certify_rel: float = 1e-9
    feature_rel: float = 2e-6
    turn: float = 1e-5
    rounding: float = 1e-6
    grazing: float = 1e-6
    pad_rel: float = 1e-8
    end_rel: float = 1e-7
    file_rel: float = 1e-6
    widen: float = 1e-12
    accuracy_floor: float = 1e-4

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"tolerance {name} must be a positive finite number, got {value}")

    @property
    def length(self) -> float:
        """Absolute length tolerance (model units)."""
        return self.length_rel * self.scale

    @property
    def certify(self) -> float:
        """Absolute certificate margin (model units)."""
        return self.certify_rel * self.scale

    @property
    def feature(self) -> float:
        """Absolute smallest resolved feature (model units)."""
        return self.feature_rel * self.scale

    @property
    def margins(self) -> tuple[float, ...]:
        """Inward margins (radians) tried in order when certifying an interval."""
        return tuple(self.rounding * f for f in (1.0, 10.0, 100.0, 1000.0))

    @property
    def pad(self) -> float:
        """Absolute outward padding of tracked sets (model units)."""
        return self.pad_rel * self.scale

    @property
    def file(self) -> float:
        """Absolute slack for coordinates read back from a file (model units)."""
        return self.file_rel * self.scale

    @classmethod
    def from_dict(cls, d: dict, *, scale: float) -> Tolerances:
        """The record of :meth:`to_dict` (relative values) at ``scale``. The values
        :meth:`to_dict` derives (the scale and the absolute tolerances) are not read back;
        any other key is refused (ValueError), so a misspelt tolerance is not dropped in
        silence.

        >>> Tolerances.from_dict(Tolerances(rounding=1e-5).to_dict(), scale=2.0).rounding
        1e-05
        >>> Tolerances.from_dict({"rouding": 1e-5}, scale=1.0)
        Traceback (most recent call last):
        ...
        ValueError: unknown tolerance 'rouding' (did you mean 'rounding'?)
        """
        names = {f for f in asdict(cls()) if f != "scale"}
        derived = set(cls().to_dict()) - names
        unknown = [k for k in d if k not in names and k not in derived]
        if unknown:
            raise ValueError(f"unknown tolerance {unknown[0]!r}"
                             f"{did_you_mean(unknown[0], sorted(names))}")
        return cls(scale=scale, **{k: float(v) for k, v in d.items() if k in names})

    def to_dict(self) -> dict:
        """The record as plain JSON data (relative values, the scale and the absolute ones)."""
        d = asdict(self)
        d.update(length=self.length, certify=self.certify, feature=self.feature, pad=self.pad)
        return d
