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

__all__ = ["Rule", "RULE_KINDS", "incoming_angle", "heading_vectors"]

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
