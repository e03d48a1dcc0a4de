"""Vectorised Monte Carlo rollouts of bounce rules and of stage schedules (plans).

The simulator shoots rays against the ORIGINAL edges of the environment with
:func:`synth.raycast.ray_shoot`; it shares nothing with the planner's partition, graph or
transition geometry, so a plan validated here is checked independently of how it was found.

Angles follow :mod:`synth.rules`: a heading θ ∈ (0, π) is measured counter-clockwise from
the tangent of the edge the robot touches.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.geometry import readonly
from synth.rules import Rule, heading_vectors, incoming_angle

__all__ = ["Rollout", "rollout", "run_schedule", "run_rule_schedule"]

log = logging.getLogger(__name__)

#: Tolerance passed to ``ray_shoot``. Zero (exact decisions): contracting plans drive robots
#: geometrically into corners, and a positive tolerance (1e-9 x size by default) would drop
#: the hit on the neighbouring edge once a robot is closer than that to the vertex, letting
#: the ray leave the polygon. Exact "t > 0" keeps following them down to float resolution.
RAY_TOL = 0.0


@dataclass(frozen=True, eq=False)
class Rollout:
    """Contacts of M robots over K bounces (K + 1 contacts, the start included).

    Attributes
    ----------
    points : (M, K+1, 2) float
        Contact points (NaN after a robot died).
    edges : (M, K+1) int
        Original edge of each contact (-1 after a robot died).
    positions : (M, K+1) float
        Arc length of the contact from the start vertex of that edge.
    headings : (M, K+1) float
        Action θ ∈ (0, π) taken at each contact, relative to the edge tangent (NaN where
        no action was taken: after death, and at the last contact of a schedule).
    alive : (M,) bool
        False once a ray hit nothing (it escaped), which cannot happen in a closed
        polygon unless the geometry is degenerate.
    """

    points: np.ndarray
    edges: np.ndarray
    positions: np.ndarray
    headings: np.ndarray
    alive: np.ndarray

    @property
    def robots(self) -> int:
        return self.points.shape[0]

    @property
    def bounces(self) -> int:
        return self.points.shape[1] - 1


def _unit_tangents(env: Environment) -> np.ndarray:
    d = env.edge_end - env.edge_start
    return d / env.edge_length[:, None]


def _start_state(env: Environment, start_edge, start_positions) -> tuple[int, np.ndarray]:
    edge = env.check_edge(start_edge)
    pos = np.atleast_1d(np.asarray(start_positions, dtype=float))
    if pos.ndim != 1 or len(pos) == 0:
        raise InvalidQueryError("start_positions must be a non-empty 1-D array")
    length = float(env.edge_length[edge])
    bad = ~((pos >= -env.tolerance) & (pos <= length + env.tolerance))
    if bad.any():
        raise InvalidQueryError(
            f"start position {pos[bad][0]:g} is outside edge {edge} (length {length:g})"
        )
    return edge, np.clip(pos, 0.0, length)


def _draw_starts(rng, start_positions, robots):
    """Start arc lengths: as given, or (``robots`` given) that many drawn uniformly from the
    interval ``start_positions = (lo, hi)``."""
    if robots is None:
        return start_positions
    if not isinstance(robots, (int, np.integer)) or robots < 1:
        raise InvalidQueryError(f"robots must be a positive integer, got {robots!r}")
    lo, hi = np.asarray(start_positions, dtype=float).reshape(2)
    if lo > hi:
        raise InvalidQueryError(f"start interval ({lo:g}, {hi:g}) has lo > hi")
    return rng.uniform(lo, hi, int(robots))


def _simulate(
    env: Environment,
    edge: int,
    pos: np.ndarray,
    first: np.ndarray,
    bounces: int,
    choose: Callable[..., np.ndarray],
    *,
    last_action: bool,
    progress: Callable[[str, int, int, float], None] | None = None,
) -> Rollout:
    """Fly M robots for ``bounces`` bounces; ``choose(k, alpha, tangent, incoming, ids)`` gives
    the actions at contact k >= 1 of the live robots ``ids``. ``progress(stage, done, total,
    rate)`` (rate in bounces per second) is called after every bounce, for a progress bar."""
    from synth.raycast import ray_shoot  # an earlier stage; imported late on purpose

    if not isinstance(bounces, (int, np.integer)) or bounces < 0:
        raise InvalidQueryError(f"bounces must be a non-negative integer, got {bounces!r}")
    m = len(pos)
    tangents = _unit_tangents(env)
    points = np.full((m, bounces + 1, 2), np.nan)
    edges = np.full((m, bounces + 1), -1, dtype=np.int64)
    positions = np.full((m, bounces + 1), np.nan)
    headings = np.full((m, bounces + 1), np.nan)
    alive = np.ones(m, dtype=bool)

    cur_edge = np.full(m, edge, dtype=np.int64)
    cur_pos = pos.copy()
    # A start at an end of the edge is that vertex, exactly: start + t * L rounds off it, and
    # a ray from just outside the corner touches the neighbouring edge at once.
    at_end = pos[:, None] >= env.edge_length[edge]
    cur_pt = np.where(at_end, env.edge_end[edge],
                      np.where(pos[:, None] <= 0.0, env.edge_start[edge],
                               env.edge_start[edge] + tangents[edge] * pos[:, None]))
    u = np.asarray(first, dtype=float)
    points[:, 0], edges[:, 0], positions[:, 0], headings[:, 0] = cur_pt, cur_edge, cur_pos, u
    t0 = time.perf_counter()
    for k in range(1, bounces + 1):
        if progress is not None and k > 1:
            progress("bounces", k - 1, bounces, (k - 1) / max(time.perf_counter() - t0, 1e-9))
        idx = np.nonzero(alive)[0]
        if len(idx) == 0:
            break
        d = heading_vectors(tangents[cur_edge[idx]], u[idx])
        hits = ray_shoot(env.edge_start, env.edge_end, cur_pt[idx], d,
                         next_index=env.edge_next, exclude=cur_edge[idx], tol=RAY_TOL)
        escaped = np.asarray(hits.segment) < 0
        if escaped.any():
            log.warning("%d ray(s) escaped the environment at bounce %d", int(escaped.sum()), k)
            alive[idx[escaped]] = False
        ok = idx[~escaped]
        seg = np.asarray(hits.segment)[~escaped]
        cur_edge[ok] = seg
        cur_pos[ok] = np.asarray(hits.position)[~escaped]
        cur_pt[ok] = np.asarray(hits.point)[~escaped]
        points[ok, k], edges[ok, k], positions[ok, k] = cur_pt[ok], seg, cur_pos[ok]
        if k < bounces or last_action:
            t = tangents[seg]
            d_ok = d[~escaped]
            u_new = np.full(m, np.nan)
            u_new[ok] = choose(k, incoming_angle(t, d_ok), t, d_ok, ok)
            u = u_new
            headings[ok, k] = u[ok]
    if progress is not None and bounces:
        progress("bounces", bounces, bounces, bounces / max(time.perf_counter() - t0, 1e-9))
    return Rollout(points=readonly(points), edges=readonly(edges, np.int64),
                   positions=readonly(positions), headings=readonly(headings),
                   alive=readonly(alive, bool))


def rollout(
    env: Environment,
    rule: Rule,
    *,
    start_edge: int,
    start_positions,
    first_heading=None,
    bounces: int,
    seed: int = 0,
    progress: Callable[[str, int, int, float], None] | None = None,
) -> Rollout:
    """Simulate M robots that follow one bounce rule for K bounces.

    Parameters
    ----------
    env : Environment
    rule : Rule
        The bounce rule applied at every contact after the first.
    start_edge : int
        Original edge all robots start on.
    start_positions : (M,) float
        Arc lengths on ``start_edge``.
    first_heading : float or (M,) float, optional
        Launch heading θ ∈ (0, π) relative to the start edge's tangent. Default: drawn from
        the rule (its θ, or uniform from its interval); required for ``specular``.
    bounces : int
        K, the number of bounces simulated.
    seed : int
        Seed of the generator that draws non-deterministic θ.
    progress : callable, optional
        ``progress(stage, done, total, rate)`` after every bounce (for a progress bar).

    Returns
    -------
    Rollout
        ``headings[:, k]`` is the action taken at contact k (the rule's output for k >= 1).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> r = rollout(env, Rule("fixed", theta=0.3), start_edge=0, start_positions=[50.0],
    ...             bounces=4)
    >>> r.edges[0].tolist()
    [0, 1, 2, 3, 0]
    """
    edge, pos = _start_state(env, start_edge, start_positions)
    m = len(pos)
    rng = np.random.default_rng(seed)
    if first_heading is None:
        if rule.kind == "specular":
            raise InvalidQueryError("the specular rule needs a first_heading")
        first = rule.sample_theta(rng, m)
    else:
        first = np.broadcast_to(np.asarray(first_heading, dtype=float), (m,)).copy()
    bad = ~((first > 0.0) & (first < math.pi))
    if bad.any():
        raise InvalidQueryError(f"first heading {first[bad][0]:g} is not an angle in (0, pi)")

    def choose(k, alpha, tangent, incoming, ok):
        return rule.apply(alpha, tangent, incoming, rng)

    return _simulate(env, edge, pos, first, bounces, choose, last_action=True,
                     progress=progress)


def run_schedule(
    env: Environment,
    *,
    start_edge: int,
    start_positions,
    intervals: Sequence[tuple[float, float]],
    robots: int | None = None,
    seed: int = 0,
    constant: bool = False,
    progress: Callable[[str, int, int, float], None] | None = None,
) -> Rollout:
    """Simulate a stage schedule: at stage k the action is drawn uniformly from intervals[k].

    This is how plans are validated: the simulator knows only the original edges and the
    action intervals, not the planner's geometry. There are ``len(intervals)`` stages, so
    the rollout has ``len(intervals) + 1`` contacts and no action at the last one.

    Parameters
    ----------
    env : Environment
    start_edge : int
        Original edge of the start set.
    start_positions : (M,) float, or (lo, hi)
        Start arc lengths on ``start_edge``. When ``robots`` is given this is an interval
        ``(lo, hi)`` and ``robots`` positions are drawn uniformly from it.
    intervals : sequence of (lo, hi)
        Action interval of each stage, inside (0, π).
    robots : int, optional
        Number of robots to draw (see ``start_positions``).
    seed : int
        Seed of ``numpy.random.default_rng`` for positions and actions.
    constant : bool
        Draw one θ per robot from ``intervals[0]`` and use it at every stage (a constant
        strategy), instead of a fresh draw per stage.
    progress : callable, optional
        ``progress(stage, done, total, rate)`` after every stage (for a progress bar).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> r = run_schedule(env, start_edge=0, start_positions=(10.0, 90.0),
    ...                  intervals=[(0.2, 0.4)] * 3, robots=50, seed=1)
    >>> sorted(set(r.edges[:, -1].tolist()))
    [3]
    """
    rng = np.random.default_rng(seed)
    ivals = np.asarray(intervals, dtype=float)
    if ivals.ndim != 2 or ivals.shape[1] != 2 or len(ivals) == 0:
        raise InvalidQueryError("intervals must be a non-empty list of (lo, hi) pairs")
    bad = ~((ivals[:, 0] > 0) & (ivals[:, 0] <= ivals[:, 1]) & (ivals[:, 1] < math.pi))
    if bad.any():
        k = int(np.argmax(bad))
        raise InvalidQueryError(
            f"stage {k}: action interval ({ivals[k, 0]:g}, {ivals[k, 1]:g}) is not inside (0, pi)"
        )
    edge, pos = _start_state(env, start_edge, _draw_starts(rng, start_positions, robots))
    m = len(pos)
    const = rng.uniform(ivals[0, 0], ivals[0, 1], m) if constant else None

    def draw(k, ok):
        if constant:
            return const[ok]
        return rng.uniform(ivals[k, 0], ivals[k, 1], len(ok))

    first = draw(0, np.arange(m))

    def choose(k, alpha, tangent, incoming, ok):
        return draw(k, ok)

    return _simulate(env, edge, pos, first, len(ivals), choose, last_action=False,
                     progress=progress)


def run_rule_schedule(
    env: Environment,
    *,
    start_edge: int,
    start_positions,
    launch: tuple[float, float],
    rules: Sequence[Rule],
    robots: int | None = None,
    seed: int = 0,
    progress: Callable[[str, int, int, float], None] | None = None,
) -> Rollout:
    """Simulate a plan under bounce rules: a launch interval, then one rule per bounce.

    Each robot leaves the start edge with a heading drawn uniformly from ``launch``; at
    contact k (1 <= k <= len(rules)) it applies ``rules[k - 1]`` (:meth:`Rule.apply`: a
    non-deterministic rule draws a fresh θ per robot and bounce). The rollout has
    ``len(rules) + 1`` stages and no action at its last contact.

    Parameters
    ----------
    env : Environment
    start_edge : int
        Original edge of the start set.
    start_positions : (M,) float, or (lo, hi) with ``robots``
        As in :func:`run_schedule`.
    launch : (lo, hi)
        Launch headings θ ∈ (0, π) relative to the start edge.
    rules : sequence of Rule
        The rule applied at each bounce before the last contact.
    robots : int, optional
    seed : int
    progress : callable, optional
        ``progress(stage, done, total, rate)`` after every bounce (for a progress bar).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> r = run_rule_schedule(env, start_edge=0, start_positions=(10.0, 90.0),
    ...                       launch=(0.2, 0.4), rules=[Rule("specular")] * 2, robots=50)
    >>> r.edges[:, 1].tolist() == [1] * 50, r.bounces
    (True, 3)
    """
    rng = np.random.default_rng(seed)
    lo, hi = (float(v) for v in launch)
    if not (0.0 < lo <= hi < math.pi):
        raise InvalidQueryError(f"launch interval ({lo:g}, {hi:g}) is not inside (0, pi)")
    rules = list(rules)
    edge, pos = _start_state(env, start_edge, _draw_starts(rng, start_positions, robots))
    first = rng.uniform(lo, hi, len(pos))

    def choose(k, alpha, tangent, incoming, ok):
        return rules[k - 1].apply(alpha, tangent, incoming, rng)

    return _simulate(env, edge, pos, first, len(rules) + 1, choose, last_action=False,
                     progress=progress)
