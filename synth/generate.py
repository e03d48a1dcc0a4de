"""Random and worst-case environments, for experiments, benchmarks and property tests.

Every generator is deterministic under its ``seed`` (``numpy.random.default_rng``) and
returns a validated :class:`~synth.environment.Environment` whose ``source`` records the
generator and its parameters, so a model file written from it says how to redraw it.
"""

from __future__ import annotations

import logging
import math
import random

import numpy as np
from shapely.geometry import Polygon, box
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from synth.environment import Environment
from synth.errors import InvalidEnvironmentError, InvalidQueryError

__all__ = ["random_star", "paper_star", "paper_star_ring", "rooms_and_corridors", "worst_case",
           "MAX_DRAWS"]

log = logging.getLogger(__name__)

#: How many draws a random generator makes before it gives up (each redraw uses a seed
#: derived from the caller's seed and the attempt number, so results stay reproducible).
MAX_DRAWS = 100


def _rng(seed: int, attempt: int) -> np.random.Generator:
    # Attempt 0 uses the caller's seed as is; later attempts a derived, distinct stream.
    return np.random.default_rng(seed if attempt == 0 else [int(seed), attempt])


def _check_seed(seed) -> int:
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidQueryError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


# --------------------------------------------------------------------------- star polygons
def random_star(
    n: int,
    *,
    irregularity: float,
    spikiness: float,
    seed: int,
    radius: float = 100.0,
) -> Environment:
    """A random star-shaped polygon around the origin (Ounsworth 2015).

    Vertices are placed in angular order around the origin. The angular steps are drawn
    uniformly from ``[(1 - irregularity), (1 + irregularity)] * 2π/n`` (irregularity is a
    fraction of the mean step) and rescaled to sum to 2π; the radii are Gaussian around
    ``radius`` with standard deviation ``spikiness * radius``, clipped to
    ``[0.05, 2] * radius``.

    Invalid draws: a draw is checked by :class:`Environment` (simple ring, non-zero area).
    With ``irregularity < 1`` every step is positive and a draw can only fail when a step
    exceeds π or vertices are (numerically) degenerate, which is rare. A failed draw is
    redrawn with the derived seed ``[seed, attempt]``, up to :data:`MAX_DRAWS` attempts,
    after which :class:`~synth.errors.InvalidQueryError` is raised. The result is therefore
    a deterministic function of the arguments.

    Parameters
    ----------
    n : int
        Number of vertices, at least 3.
    irregularity : float
        Spread of the angular steps as a fraction of 2π/n, in [0, 1].
    spikiness : float
        Standard deviation of the radii as a fraction of ``radius``, at least 0.
    seed : int
        Seed of ``numpy.random.default_rng``.
    radius : float
        Mean radius.

    Examples
    --------
    >>> env = random_star(12, irregularity=0.5, spikiness=0.3, seed=1)
    >>> env.n_edges
    12
    """
    seed = _check_seed(seed)
    if not isinstance(n, (int, np.integer)) or n < 3:
        raise InvalidQueryError(f"random_star: n must be an integer >= 3, got {n!r}")
    if not 0.0 <= irregularity <= 1.0:
        raise InvalidQueryError(f"random_star: irregularity {irregularity} is not in [0, 1]")
    if not (spikiness >= 0.0 and math.isfinite(spikiness)):
        raise InvalidQueryError(f"random_star: spikiness {spikiness} must be >= 0")
    if not (radius > 0.0 and math.isfinite(radius)):
        raise InvalidQueryError(f"random_star: radius {radius} must be > 0")
    mean_step = 2.0 * math.pi / n
    for attempt in range(MAX_DRAWS):
        rng = _rng(seed, attempt)
        steps = rng.uniform(mean_step * (1 - irregularity), mean_step * (1 + irregularity), n)
        steps *= 2.0 * math.pi / steps.sum()
        start = rng.uniform(0.0, 2.0 * math.pi)
        angles = start + np.concatenate([[0.0], np.cumsum(steps[:-1])])
        radii = np.clip(rng.normal(radius, spikiness * radius, n), 0.05 * radius, 2 * radius)
        ring = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
        try:
            return Environment(
                ring,
                name=f"star_n{n}_i{irregularity:g}_s{spikiness:g}_seed{seed}",
                description=f"random star polygon, {n} vertices",
                source=(f"synth.generate.random_star(n={n}, irregularity={irregularity:g}, "
                        f"spikiness={spikiness:g}, seed={seed}, radius={radius:g}), "
                        f"draw {attempt}"),
            )
        except InvalidEnvironmentError as exc:
            log.debug("random_star draw %d invalid: %s", attempt, exc)
    raise InvalidQueryError(
        f"random_star: no valid polygon in {MAX_DRAWS} draws (n={n}, irregularity={irregularity})"
    )


# ------------------------------------------------------- the paper's star polygons (§7.3)
def paper_star_ring(rng: random.Random, n: int, irregularity: float, spikiness: float, *,
                    centre: tuple[float, float] = (250.0, 250.0),
                    radius: float = 100.0) -> list[tuple[float, float]]:
    """One draw of the star generator the paper's experiments used, from ``rng``'s state.

    The authors' variant of Ounsworth's generator: ``n`` angular steps uniform in
    ``2π/n ± irregularity`` (irregularity *in radians*, not a fraction, and not clipped, so
    steps can be negative and the ring can cross itself), rescaled to sum to 2π; a start
    angle uniform in [0, 2π); then per vertex a radius ``gauss(radius, s * radius)`` with
    ``s = spikiness`` clipped to [0, 1], the radius clipped to [0, 2 * radius]. The calls
    on ``rng`` (n ``uniform``, one ``uniform``, n ``gauss``) are those of the original, so
    the same state gives the same polygon to the last bit.

    Parameters
    ----------
    rng : random.Random
        Advanced by the draw (the paper's experiment draws its polygons from one stream).
    n : int
    irregularity : float
        Half-width of the step range, radians.
    spikiness : float
        Standard deviation of the radii as a fraction of ``radius`` (clipped to [0, 1]).
    centre, radius : optional
        The authors' values are (250, 250) and 100.

    Returns
    -------
    list of (x, y)
        The ring as drawn, not validated (see :func:`paper_star`).

    Examples
    --------
    >>> ring = paper_star_ring(random.Random(0), 10, 0.1, 0.1)
    >>> len(ring), [round(c, 4) for c in ring[0]]
    (10, [326.9763, 199.8593])
    """
    def clip(x, lo, hi):
        return min(hi, max(lo, x))

    sigma = clip(spikiness, 0.0, 1.0) * radius
    mean = 2.0 * math.pi / n
    steps = [rng.uniform(mean - irregularity, mean + irregularity) for _ in range(n)]
    k = sum(steps) / (2.0 * math.pi)
    steps = [s / k for s in steps]
    angle = rng.uniform(0.0, 2.0 * math.pi)
    ring = []
    for step in steps:
        r = clip(rng.gauss(radius, sigma), 0.0, 2.0 * radius)
        ring.append((centre[0] + r * math.cos(angle), centre[1] + r * math.sin(angle)))
        angle += step
    return ring


def paper_star(n: int, *, irregularity: float, spikiness: float, seed: int | None = None,
               rng: random.Random | None = None) -> Environment:
    """A star polygon exactly as the paper's experiments drew it, or an error if invalid.

    ``random.seed(seed)`` then one :func:`paper_star_ring` draw (``seed``), or one draw from
    a caller's stream (``rng``, for the experiment's sequence of polygons). Unlike
    :func:`random_star` an invalid draw is *not* redrawn, because a redraw would change
    every later polygon of the experiment: it is rejected with
    :class:`~synth.errors.InvalidEnvironmentError` and the caller counts it (at large
    irregularity many draws cross themselves, which the authors' code did not check).

    Parameters
    ----------
    n : int
        Number of vertices, at least 3.
    irregularity : float
        Radians (the authors' convention), at least 0.
    spikiness : float
        Fraction of the mean radius 100, at least 0.
    seed : int, optional
        Seed of a fresh ``random.Random`` (exactly one of ``seed`` and ``rng``).
    rng : random.Random, optional

    Examples
    --------
    >>> env = paper_star(20, irregularity=0.1, spikiness=0.1, seed=0)
    >>> env.n_edges, env.outer[0].round(4).tolist()
    (20, [214.0996, 340.4291])
    >>> paper_star(20, irregularity=0.4, spikiness=0.5, seed=1)
    Traceback (most recent call last):
    ...
    synth.errors.InvalidEnvironmentError: ...
    """
    if (seed is None) == (rng is None):
        raise InvalidQueryError("paper_star: give exactly one of seed and rng")
    if seed is not None:
        seed = _check_seed(seed)
        rng = random.Random(seed)
    if not isinstance(n, (int, np.integer)) or n < 3:
        raise InvalidQueryError(f"paper_star: n must be an integer >= 3, got {n!r}")
    if not (irregularity >= 0.0 and math.isfinite(irregularity)):
        raise InvalidQueryError(f"paper_star: irregularity {irregularity} must be >= 0")
    if not (spikiness >= 0.0 and math.isfinite(spikiness)):
        raise InvalidQueryError(f"paper_star: spikiness {spikiness} must be >= 0")
    ring = paper_star_ring(rng, int(n), float(irregularity), float(spikiness))
    how = f"seed={seed}" if seed is not None else "rng=<stream>"
    try:
        env = Environment(np.array(ring), name="paper_star")
    except InvalidEnvironmentError as exc:
        raise InvalidEnvironmentError(f"paper_star(n={n}, irregularity={irregularity:g}, "
                                      f"spikiness={spikiness:g}, {how}): invalid draw "
                                      f"rejected: {exc}") from None
    return Environment(
        env.outer,
        name=f"paper_star_n{n}_i{irregularity:g}_s{spikiness:g}"
             + (f"_seed{seed}" if seed is not None else ""),
        description=f"random star polygon, {n} vertices (the paper's generator)",
        source=(f"synth.generate.paper_star(n={n}, irregularity={irregularity!r}, "
                f"spikiness={spikiness!r}, {how}): generatePolygon(ctrX=250, ctrY=250, "
                f"aveRadius=100, ...) after random.seed"),
    )


# ------------------------------------------------------------------- rooms and corridors
_CELL = 100.0  # grid pitch of the room layout, model units
_CORRIDOR = 8.0  # corridor width


def _room(rng: np.random.Generator, centre: np.ndarray, k: int) -> np.ndarray:
    """A convex room: k vertices on a random ellipse, at jittered regular angles."""
    base = 2.0 * math.pi * np.arange(k) / k
    angles = base + rng.uniform(-0.2, 0.2, k) * (2.0 * math.pi / k) + rng.uniform(0, 2 * math.pi)
    a, b = rng.uniform(0.30, 0.42, 2) * _CELL
    return centre + np.c_[a * np.cos(angles), b * np.sin(angles)]


def _drop_collinear(ring: np.ndarray, tol: float) -> np.ndarray:
    prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
    a, b = ring - prev, nxt - ring
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return ring[np.abs(cross) > tol]


def rooms_and_corridors(rooms: int, *, seed: int, vertices_per_room: int = 8) -> Environment:
    """A tree of convex rooms joined by straight corridors (a simple polygon).

    Rooms sit in the cells of a square grid of pitch 100; the layout grows as a random tree
    (each new room is attached to a random free neighbour cell of a random placed room), and
    each tree edge becomes an axis-parallel corridor of width 8 between the two room centres.
    The union of a tree of convex pieces, each meeting only its tree neighbours, is simply
    connected, so the result has no holes. Invalid draws (numerically degenerate unions) are
    redrawn with the derived seed ``[seed, attempt]`` up to :data:`MAX_DRAWS` times.

    Parameters
    ----------
    rooms : int
        Number of rooms, at least 1.
    seed : int
        Seed of ``numpy.random.default_rng``.
    vertices_per_room : int
        Vertices of each convex room before the corridors are cut in, at least 4 (so
        every room contains a disc around its centre wide enough for the corridor ends).

    Examples
    --------
    >>> env = rooms_and_corridors(3, seed=0)
    >>> len(env.holes)
    0
    """
    seed = _check_seed(seed)
    if not isinstance(rooms, (int, np.integer)) or rooms < 1:
        raise InvalidQueryError(
            f"rooms_and_corridors: rooms must be an integer >= 1, got {rooms!r}"
        )
    if not isinstance(vertices_per_room, (int, np.integer)) or vertices_per_room < 4:
        raise InvalidQueryError(
            f"rooms_and_corridors: vertices_per_room must be >= 4, got {vertices_per_room!r}"
        )
    steps = np.array([(1, 0), (-1, 0), (0, 1), (0, -1)])
    for attempt in range(MAX_DRAWS):
        rng = _rng(seed, attempt)
        cells = [(0, 0)]
        links = []
        while len(cells) < rooms:
            parent = cells[rng.integers(len(cells))]
            free = [(parent[0] + dx, parent[1] + dy) for dx, dy in steps
                    if (parent[0] + dx, parent[1] + dy) not in cells]
            if not free:
                continue
            child = free[rng.integers(len(free))]
            cells.append(child)
            links.append((parent, child))
        pieces = [Polygon(_room(rng, np.array(c, float) * _CELL, vertices_per_room))
                  for c in cells]
        h = _CORRIDOR / 2
        for (ax, ay), (bx, by) in links:
            x0, x1 = sorted((ax * _CELL, bx * _CELL))
            y0, y1 = sorted((ay * _CELL, by * _CELL))
            pieces.append(box(x0 - h, y0 - h, x1 + h, y1 + h) if ax == bx
                          else box(x0, y0 - h, x1, y1 + h))
        union = unary_union(pieces)
        if union.geom_type != "Polygon" or union.interiors:
            log.debug("rooms_and_corridors draw %d: union is not a simple polygon", attempt)
            continue
        ring = np.asarray(orient(union, 1.0).exterior.coords)[:-1]
        ring = _drop_collinear(ring, 1e-9 * _CELL**2)
        try:
            return Environment(
                ring,
                name=f"rooms_r{rooms}_v{vertices_per_room}_seed{seed}",
                description=f"{rooms} convex rooms joined by corridors (a tree)",
                source=(f"synth.generate.rooms_and_corridors(rooms={rooms}, seed={seed}, "
                        f"vertices_per_room={vertices_per_room}), draw {attempt}"),
            )
        except InvalidEnvironmentError as exc:
            log.debug("rooms_and_corridors draw %d invalid: %s", attempt, exc)
    raise InvalidQueryError(f"rooms_and_corridors: no valid polygon in {MAX_DRAWS} draws")


# ------------------------------------------------------------------------- worst case
def worst_case(t: int, *, radius: float = 100.0) -> Environment:
    """The paper's §4.0.1 family: n = 4t + 2 vertices, 2t reflex, O(n^4) bounce graph.

    The polygon is symmetric about the x axis. With δ = π / (2t + 2), the top half has
    ``t + 1`` convex spike tips at angles (2j + 1)δ, j = 0..t, and between them ``t`` reflex
    vertices on the circle of radius ``radius`` at angles 2jδ, j = 1..t; the bottom half is
    its mirror image. The tips lie at radius ``1.5 * radius / cos δ``, beyond the tangent
    lines of the circle at the neighbouring reflex vertices, so every edge stays outside the
    circle, the disc lies inside the polygon and all 2t reflex vertices see each other.

    Parameters
    ----------
    t : int
        Positive integer; the polygon has 4t + 2 vertices.
    radius : float
        Radius of the circle through the reflex vertices.

    Examples
    --------
    >>> env = worst_case(4)
    >>> env.n_edges, int(env.reflex().sum())
    (18, 8)
    """
    if not isinstance(t, (int, np.integer)) or t < 1:
        raise InvalidQueryError(f"worst_case: t must be a positive integer, got {t!r}")
    delta = math.pi / (2 * t + 2)
    tip = 1.5 * radius / math.cos(delta)
    top_angles = delta * np.arange(1, 2 * t + 2)  # δ, 2δ, ..., (2t+1)δ: tip, reflex, ..., tip
    top_radii = np.where(np.arange(2 * t + 1) % 2 == 0, tip, radius)
    top = np.c_[top_radii * np.cos(top_angles), top_radii * np.sin(top_angles)]
    bottom = top[::-1] * np.array([1.0, -1.0])  # mirror, continuing counter-clockwise
    return Environment(
        np.concatenate([top, bottom]),
        name=f"worst_case_t{t}",
        description=f"Nilles et al. §4.0.1 worst case, t = {t}: {4 * t + 2} vertices, "
                    f"{2 * t} reflex on a circle",
        source=f"synth.generate.worst_case(t={t}, radius={radius:g}) after Nilles et al. §4.0.1",
    )
