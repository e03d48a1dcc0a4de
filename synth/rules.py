"""Bounce rules (paper Fig. 2, DESIGN §1), vectorised over many robots.

Angles. An action or heading θ ∈ (0, π) is measured counter-clockwise from the boundary
tangent (the direction of the directed edge), so the heading is the tangent rotated by θ and
points into free space. The incoming angle α ∈ (0, π) is the angle, counter-clockwise from
the tangent, of the *reversed* incoming direction (pointing back where the robot came from);
with this choice the specular rule reads u = π − α.

Rules:

- ``fixed``: u = θ.
- ``monotonic``: u = θ or π − θ, whichever keeps the sign of the heading's x component
  (global x axis) equal to that of the incoming direction; θ is taken when neither does
  (a wall whose tangent is vertical cannot preserve x monotonicity).
- ``relative``: u = α − θ_r, rotated again by −θ_r (mod 2π) while u is not in (0, π).
- ``specular``: u = π − α.

A non-deterministic rule carries an interval [lo, hi] ⊂ (0, π) instead of θ and draws θ
uniformly from it at every bounce (independently per robot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.errors import InvalidQueryError

__all__ = ["Rule", "RULE_KINDS", "incoming_angle", "heading_vectors", "arrival_interval",
           "departure_interval", "monotonic_flips", "monotonic_breaks", "SIGN_SLACK",
           "PATROL_LAPS", "LAP_TOL"]

#: The rule names the library and the CLI accept.
RULE_KINDS = ("fixed", "monotonic", "relative", "specular")

_TWO_PI = 2.0 * math.pi


def _check_angle(value: float, what: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and 0.0 < value < math.pi):
        raise InvalidQueryError(f"{what} {value:g} is not an angle in (0, pi)")
    return value


def heading_vectors(tangent: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Unit headings: the unit ``tangent`` (M, 2) rotated counter-clockwise by ``u`` (M,)."""
    c, s = np.cos(u), np.sin(u)
    tx, ty = tangent[..., 0], tangent[..., 1]
    return np.stack([c * tx - s * ty, s * tx + c * ty], axis=-1)


def incoming_angle(tangent: np.ndarray, incoming: np.ndarray) -> np.ndarray:
    """α: CCW angle from the unit ``tangent`` to the reversed ``incoming`` direction, (M,).

    For a robot arriving from free space (on the left of the tangent) α lies in (0, π).

    Examples
    --------
    >>> round(float(incoming_angle(np.array([[1.0, 0.0]]), np.array([[1.0, -1.0]]))[0]), 4)
    2.3562
    """
    back = -np.asarray(incoming, dtype=float)
    cross = tangent[..., 0] * back[..., 1] - tangent[..., 1] * back[..., 0]
    dot = np.einsum("...k,...k->...", tangent, back)
    return np.mod(np.arctan2(cross, dot), _TWO_PI)


@dataclass(frozen=True)
class Rule:
    """A bounce rule, deterministic (``theta``) or non-deterministic (``interval``).

    Parameters
    ----------
    kind : {"fixed", "monotonic", "relative", "specular"}
    theta : float, optional
        The rule's control angle θ ∈ (0, π) (θ_f, θ_m or θ_r of Fig. 2).
    interval : (float, float), optional
        ``(lo, hi)`` with 0 < lo <= hi < π: θ is drawn uniformly from it at every bounce.
        Exactly one of ``theta`` and ``interval`` is given, except for ``specular``, which
        takes neither.

    Examples
    --------
    >>> rule = Rule("fixed", theta=0.5)
    >>> rng = np.random.default_rng(0)
    >>> t = np.array([[1.0, 0.0]])
    >>> float(rule.apply(np.array([1.0]), t, np.array([[0.0, -1.0]]), rng)[0])
    0.5
    >>> float(Rule("specular").apply(np.array([1.0]), t, np.array([[0.0, -1.0]]), rng)[0])
    2.141592653589793
    """

    kind: str
    theta: float | None = None
    interval: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in RULE_KINDS:
            raise InvalidQueryError(
                f"unknown bounce rule {self.kind!r} (choose from {', '.join(RULE_KINDS)})"
            )
        if self.kind == "specular":
            if self.theta is not None or self.interval is not None:
                raise InvalidQueryError("the specular rule takes no theta or interval")
            return
        if (self.theta is None) == (self.interval is None):
            raise InvalidQueryError(f"the {self.kind} rule needs exactly one of theta, interval")
        if self.theta is not None:
            object.__setattr__(self, "theta", _check_angle(self.theta, f"{self.kind} theta"))
        else:
            try:
                lo, hi = self.interval
            except (TypeError, ValueError):
                raise InvalidQueryError("interval must be a pair (lo, hi)") from None
            lo = _check_angle(lo, "interval lower end")
            hi = _check_angle(hi, "interval upper end")
            if lo > hi:
                raise InvalidQueryError(f"interval ({lo:g}, {hi:g}) has lo > hi")
            object.__setattr__(self, "interval", (lo, hi))

    @property
    def deterministic(self) -> bool:
        """True when every bounce takes the same θ (or the rule is specular)."""
        return self.interval is None

    def sample_theta(self, rng: np.random.Generator, m: int) -> np.ndarray:
        """θ for ``m`` robots: the fixed value, or uniform draws from the interval."""
        if self.interval is not None:
            return rng.uniform(self.interval[0], self.interval[1], m)
        if self.theta is None:
            raise InvalidQueryError("the specular rule has no theta to draw")
        return np.full(m, self.theta)

    def apply(
        self,
        alpha: np.ndarray,
        tangent: np.ndarray,
        incoming: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """New headings u ∈ (0, π) relative to ``tangent``, one per robot.

        Parameters
        ----------
        alpha : (M,) float
            Incoming angles α (see :func:`incoming_angle`).
        tangent : (M, 2) float
            Unit tangent of the edge each robot touches.
        incoming : (M, 2) float
            Incoming direction of travel (used by ``monotonic``).
        rng : numpy.random.Generator
            Source of the θ draws of a non-deterministic rule.
        """
        alpha = np.asarray(alpha, dtype=float)
        m = alpha.shape[0]
        if self.kind == "specular":
            return np.pi - alpha
        theta = self.sample_theta(rng, m)
        if self.kind == "fixed":
            return theta
        if self.kind == "monotonic":
            heading_x = heading_vectors(tangent, theta)[:, 0]
            flip = np.sign(heading_x) != np.sign(incoming[:, 0])
            mirrored_x = heading_vectors(tangent, np.pi - theta)[:, 0]
            # Take π − θ only when it actually restores the sign; otherwise keep θ.
            flip &= np.sign(mirrored_x) == np.sign(incoming[:, 0])
            return np.where(flip, np.pi - theta, theta)
        # relative: rotate clockwise by θ_r until the heading points into free space. From
        # u0 = α − θ_r outside (0, π), i.e. in [π, 2π), the rotations that stay outside are
        # those with u0 − jθ_r >= π, so the first one inside takes j = floor((u0 − π)/θ_r) + 1
        # more steps and lands in (π − θ_r, π) ⊂ (0, π) (θ_r < π): no loop needed.
        u = np.mod(alpha - theta, _TWO_PI)
        u = np.where(u == 0.0, _TWO_PI, u)  # exactly along the tangent: still outside
        out = u >= np.pi
        steps = np.floor((u - np.pi) / theta) + 1.0
        return np.where(out, u - steps * theta, u)


# --------------------------------------------------------------------------- interval images
# What a whole set of robots does at one bounce: the headings u they may leave with, as an
# interval (a hull when the exact set is not one), given the interval of their incoming
# travel directions. Planners and the certificate use these to turn a rule's parameter into
# the fixed-heading interval the bounce graph's safe sets are written in (DESIGN §3).

#: Laps a patrol certificate follows, at most, before a lap's heading set must repeat.
PATROL_LAPS = 4
#: Radians by which a lap's heading set may exceed an earlier lap's and still count as the
#: same set: the float rounding of the lap map (a composition of exact reflections).
LAP_TOL = 1e-12

#: Angles this close (radians) to a sign change of a direction's x component are treated as
#: undecided: both signs are assumed, so every image below is a superset of the true one.
SIGN_SLACK = 1e-9


def arrival_interval(tangent_angle: float,
                     incoming: tuple[float, float]) -> tuple[float, float]:
    """α interval of robots arriving with global travel directions in ``incoming``.

    Parameters
    ----------
    tangent_angle : float
        Direction of the wall reached (global angle of its tangent), radians.
    incoming : (lo, hi)
        Global angles of the incoming travel directions, lo <= hi, hi - lo < π.

    Returns
    -------
    (lo, hi)
        α = angle of the reversed incoming direction, CCW from the tangent (see
        :func:`incoming_angle`), continuous over the interval; inside (0, π) for robots that
        really arrive from free space.

    Examples
    --------
    >>> [round(a, 4) for a in arrival_interval(0.0, (-2.0, -1.0))]
    [1.1416, 2.1416]
    """
    lo, hi = float(incoming[0]), float(incoming[1])
    a = math.fmod(lo + math.pi - tangent_angle, _TWO_PI)
    a += _TWO_PI if a < 0 else 0.0
    return a, a + (hi - lo)


def _hull(pieces) -> tuple[float, float]:
    return min(p[0] for p in pieces), max(p[1] for p in pieces)


def _x_signs(incoming: tuple[float, float]) -> set[int]:
    """Signs the x component of a direction in the closed angle interval may take."""
    lo, hi = float(incoming[0]), float(incoming[1])
    signs = {int(np.sign(math.cos(lo))), int(np.sign(math.cos(hi)))}
    # A zero of cos (π/2 + jπ) inside [lo - slack, hi + slack]: all three signs possible.
    j = math.ceil((lo - SIGN_SLACK - 0.5 * math.pi) / math.pi)
    if 0.5 * math.pi + j * math.pi <= hi + SIGN_SLACK:
        signs |= {-1, 0, 1}
    return signs


def monotonic_flips(tangent_angle: float, theta: float, sign: int) -> bool:
    """Whether the monotonic rule takes π − θ (not θ) for an incoming x sign ``sign``.

    The same decision as :meth:`Rule.apply` for one robot, written out for one angle.

    Examples
    --------
    >>> monotonic_flips(0.0, 0.5, -1), monotonic_flips(0.0, 0.5, 1)
    (True, False)
    """
    hx = int(np.sign(math.cos(tangent_angle + theta)))
    mx = int(np.sign(math.cos(tangent_angle + math.pi - theta)))
    return hx != sign and mx == sign


def monotonic_breaks(tangent_angle: float) -> list[float]:
    """θ ∈ (0, π) where the monotonic rule's decision may change on this wall: the zeros of
    the x components of the headings θ and π − θ.

    Examples
    --------
    >>> [round(b, 4) for b in monotonic_breaks(0.0)]
    [1.5708]
    """
    out = set()
    for z in (0.5 * math.pi - tangent_angle, 0.5 * math.pi + tangent_angle):
        z = math.fmod(z, math.pi)
        z += math.pi if z < 0 else 0.0
        if SIGN_SLACK < z < math.pi - SIGN_SLACK:
            out.add(z)
    return sorted(out)


def _monotonic_image(tangent_angle, command, signs) -> tuple[float, float]:
    lo, hi = float(command[0]), float(command[1])
    cuts = [b for b in monotonic_breaks(tangent_angle) if lo < b < hi]
    edges = [lo, *cuts, hi]
    pieces = []
    for s in signs:
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            flip = monotonic_flips(tangent_angle, 0.5 * (a + b), s)
            pieces.append((math.pi - b, math.pi - a) if flip else (a, b))
        # An end of the command at a break: the robot there may be decided either way.
        for end in (lo, hi):
            if any(abs(end - b) <= SIGN_SLACK for b in monotonic_breaks(tangent_angle)):
                pieces += [(end, end), (math.pi - end, math.pi - end)]
    return _hull(pieces)


def _relative_image(alpha, command) -> tuple[float, float]:
    a_lo, a_hi = alpha
    r_lo, r_hi = float(command[0]), float(command[1])
    pieces = []
    if a_hi > r_lo:                # some α − θ_r > 0: u = α − θ_r, no extra rotation
        pieces.append((max(a_lo - r_hi, 0.0), a_hi - r_lo))
    if a_lo <= r_hi:               # some α − θ_r <= 0: rotated n times, u in (π − θ_r, π)
        n_lo = math.floor((a_lo + math.pi) / r_hi) + 1
        n_hi = math.floor((a_hi + math.pi) / r_lo) + 1
        if n_hi - n_lo > 64:
            pieces.append((math.pi - r_hi, math.pi))
        for n in range(n_lo, min(n_hi, n_lo + 64) + 1):
            pieces.append((max(a_lo + _TWO_PI - n * r_hi, math.pi - r_hi),
                           min(a_hi + _TWO_PI - n * r_lo, math.pi)))
        pieces = [p for p in pieces if p[0] <= p[1]] or [(math.pi - r_hi, math.pi)]
    return _hull(pieces)


def departure_interval(kind: str, tangent_angle: float, incoming: tuple[float, float],
                       command: tuple[float, float] | None) -> tuple[float, float]:
    """Headings u (relative to the wall's tangent) the rule may choose for every robot.

    Parameters
    ----------
    kind : {"fixed", "monotonic", "relative", "specular"}
    tangent_angle : float
        Global angle of the tangent of the wall the robots reached.
    incoming : (lo, hi)
        Global angles of their incoming travel directions (hi - lo < π).
    command : (lo, hi) or None
        The rule's parameter interval (θ, θ_m or θ_r); None for ``specular``.

    Returns
    -------
    (lo, hi)
        An interval that contains every heading the rule produces for every incoming direction
        and parameter in the intervals: the exact image for ``fixed``, ``specular`` and for
        ``relative`` without a wrap (α − θ_r > 0 throughout), a hull otherwise.

    Examples
    --------
    A robot falling onto a floor (tangent angle 0) at global angles -2.0 to -1.9:

    >>> departure_interval("specular", 0.0, (-2.0, -1.9), None)
    (1.9, 2.0)
    >>> [round(x, 4) for x in departure_interval("relative", 0.0, (-2.0, -1.9), (0.2, 0.3))]
    [0.8416, 1.0416]
    >>> departure_interval("monotonic", 0.0, (-0.5, -0.4), (2.0, 2.5))
    (0.6415926535897931, 1.1415926535897931)
    """
    if kind not in RULE_KINDS:
        raise InvalidQueryError(f"unknown bounce rule {kind!r}")
    if kind == "specular":
        a_lo, a_hi = arrival_interval(tangent_angle, incoming)
        return math.pi - a_hi, math.pi - a_lo
    if command is None:
        raise InvalidQueryError(f"the {kind} rule needs a parameter interval")
    if kind == "fixed":
        return float(command[0]), float(command[1])
    if kind == "monotonic":
        return _monotonic_image(tangent_angle, command, _x_signs(incoming))
    return _relative_image(arrival_interval(tangent_angle, incoming), command)
