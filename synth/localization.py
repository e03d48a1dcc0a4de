"""Localisation strategies: one constant action interval that shrinks any start set (§6.2).

Proposition 4 builds a constant fixed-angle controller with actions close to the boundary
tangent: from every segment such actions are safe and contracting, so every trajectory enters a
stable limit cycle. Corollary 4 counts the laps of a cycle of contraction C needed to shrink an
interval of length ℓ below ε: ⌈log(ε / 2ℓ) / log C⌉ (:func:`synth.cycles.laps_to_epsilon`).

:func:`localize` searches constant intervals [lo, hi] (narrow angles near 0 and near π, widest
first) and *guarantees* the result by set propagation (beam tests, outward padding): the
start set (up to the whole boundary) is a union of pieces (edge, lo, hi); each bounce maps
every piece through the beam of :func:`synth.transition.beam_is_safe` onto one edge (a piece
whose beam would split is bisected until every part lands on one edge), and overlapping
images are merged. The strategy localises when, after N bounces, every piece is at most ε
long: the robot is then, at bounce N, inside one of the known pieces (a phase of the limit
cycle). N is the worst case over all starts and all action draws.

One piece per edge is the best any strategy can promise from the whole boundary of a polygon
with a rotational symmetry: the bounce rules are defined relative to the contact edge, so the
set of possible positions stays invariant under the symmetry, and no single interval shorter
than an edge is (tested on the square and the pentagon). A start set on one edge, as in
Corollary 4, ends in one piece.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

from synth.certify import certify_localization
from synth.environment import Environment, Piece
from synth.errors import InvalidQueryError, ModelFileError
from synth.model_files import environment_from_dict
from synth.safety import merge_pieces, propagate_pieces, whole_boundary
from synth.status import Outcome, Status, timings

__all__ = ["Localization", "localize"]

log = logging.getLogger(__name__)

#: Centres (radians from the tangent) tried by :func:`localize`, mirrored to π − θ as well.
CENTRES = (0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0)
#: Interval widths tried, widest first (radians).
WIDTHS = (0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002)


@dataclass(frozen=True)
class Localization(Outcome):
    """A localisation strategy and its guarantee (or the record that none was found).

    Attributes
    ----------
    environment : Environment
    start : tuple of (edge, lo, hi)
    epsilon : float
    actions : (lo, hi) or None
        The constant action interval (radians).
    bounces : int or None
        Worst-case bounces N after which every robot lies in one of ``final``.
    final : tuple of (edge, lo, hi)
        The pieces after N bounces, each at most ε long.
    lap : int
        Pieces (edges) of the final set: the bounces of one lap of the limit cycle.
    widths : tuple of float
        Largest piece after each bounce (worst-case uncertainty, model units).
    status : Status
        ``feasible`` (the quickest of a finite grid of constant intervals: not proven
        optimal; ``reason`` says what was searched) or ``infeasible``.
    reason : str
    timings : mapping
        Stage name -> seconds (``search``, ``total``).
    """

    environment: Environment
    start: tuple
    epsilon: float
    actions: tuple | None
    bounces: int | None
    final: tuple
    lap: int
    widths: tuple
    status: Status
    reason: str = ""
    timings: Mapping[str, float] = field(default_factory=timings)

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    def _has_strategy(self) -> bool:
        return self.actions is not None

    def to_dict(self, *, certify: bool = True) -> dict:
        """JSON-ready record (plan-file style, kind ``localization``).

        ``certified`` is the verdict of :func:`synth.certify.certify_localization` on the
        record itself (False without a strategy, or when ``certify`` is False).
        """
        env = self.environment
        d = {
            "kind": "localization",
            "environment": env.to_dict(),
            "start": [{"edge": e, "interval": [lo, hi]} for e, lo, hi in self.start],
            "constant": True,
            "actions": None if self.actions is None else list(self.actions),
            "required_accuracy": None if self.actions is None
            else 0.5 * (self.actions[1] - self.actions[0]),
            "epsilon": self.epsilon,
            "bounces": self.bounces,
            "lap": self.lap,
            "final": [{"edge": e, "interval": [lo, hi]} for e, lo, hi in self.final],
            "worst_width": list(self.widths),
            "status": self.status,
            "reason": self.reason,
            "certified": False,
            "timings": dict(self.timings),
        }
        if certify and self.found:
            d["certified"] = not certify_localization(d)
        return d

    @classmethod
    def from_dict(cls, d: dict, *, where: str = "localization") -> Localization:
        """Rebuild a record from :meth:`to_dict`'s object (the one reader of the kind).

        Raises ModelFileError naming the key when the object is malformed.

        Examples
        --------
        >>> from synth.model_files import load_environment
        >>> loc = localize(load_environment("square"), epsilon=1.0)
        >>> back = Localization.from_dict(loc.to_dict())
        >>> back.actions == loc.actions and back.final == loc.final and back.found
        True
        """
        if not isinstance(d, dict) or d.get("kind") != "localization":
            raise ModelFileError(f"{where}: not a localisation record (kind 'localization')")

        def pieces(key, env):
            try:
                out = tuple(Piece(env.check_edge(int(p["edge"])),
                                  *(float(v) for v in p["interval"]))
                            for p in d.get(key) or [])
            except (KeyError, TypeError, ValueError, InvalidQueryError):
                raise ModelFileError(f"{where}: '{key}' must be a list of "
                                     "{edge, interval: [lo, hi]} on existing edges") from None
            for p in out:
                if not (0.0 <= p.lo <= p.hi <= env.edge_length[p.edge] + env.tolerance):
                    raise ModelFileError(f"{where}: {key} [{p.lo:g}, {p.hi:g}] is not inside "
                                         f"edge {p.edge}")
            return out

        try:
            acts = d.get("actions")
            env = environment_from_dict(d["environment"], where=f"{where} environment")
            return cls(
                environment=env,
                start=pieces("start", env), epsilon=float(d["epsilon"]),
                actions=None if acts is None else (float(acts[0]), float(acts[1])),
                bounces=None if d.get("bounces") is None else int(d["bounces"]),
                final=pieces("final", env), lap=int(d.get("lap", 0)),
                widths=tuple(float(w) for w in d.get("worst_width") or ()),
                status=Status(d["status"]), reason=str(d.get("reason", "")),
                timings=timings(**{str(k): float(v) for k, v in (d.get("timings") or {}).items()}))
        except KeyError as exc:
            raise ModelFileError(f"{where}: missing key {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ModelFileError(f"{where}: {exc}") from None


def _run(env, start, lo, hi, epsilon, max_bounces, margin):
    """Propagate until every piece is below margin·ε; (N at ε, pieces at N, widths) or None."""
    cur = merge_pieces(start)
    stall = 2 * env.n_edges + 2
    widths = [max(p[2] - p[1] for p in cur)]
    hit = None
    for k in range(1, max_bounces + 1):
        cur = propagate_pieces(env, cur, lo, hi)
        if cur is None:
            return None
        w = max(p[2] - p[1] for p in cur)
        widths.append(w)
        if hit is None and w <= epsilon:
            hit = (k, tuple(cur))
        if w <= margin * epsilon:
            return hit[0], hit[1], tuple(widths[: hit[0] + 1])
        # Stalled: no 1 % progress over a window of bounces (the limit set is too wide).
        if k >= stall and w > 0.99 * widths[k - stall]:
            return None
    return None


def localize(env: Environment, start=None, *, epsilon: float, max_bounces: int = 200,
             margin: float = 0.5, centres=CENTRES, widths=WIDTHS) -> Localization:
    """A constant action interval that localises every start in ``start`` to within ε.

    Parameters
    ----------
    env : Environment
    start : sequence of (edge, lo, hi), optional
        Start pieces (arc lengths along original edges); default the whole boundary.
    epsilon : float
        Required final uncertainty (model length units): every final piece is at most ε.
    max_bounces : int
        Bounces simulated by set propagation before a candidate is given up.
    margin : float
        A candidate is accepted only if its sets later shrink below ``margin``·ε, so the limit
        cycle's own spread (from the action width) stays well inside ε.
    centres, widths : sequences of float
        Candidate intervals: centre θ (and π − θ) and width, widest tried first.

    Returns
    -------
    Localization

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> loc = localize(load_environment("square"), epsilon=1.0)
    >>> loc.status, loc.found, loc.lap, loc.final[0][2] - loc.final[0][1] <= 1.0
    ('feasible', True, 4, True)
    """
    t0 = time.perf_counter()
    if not (isinstance(epsilon, (int, float)) and math.isfinite(epsilon) and epsilon > 0):
        raise InvalidQueryError(f"epsilon must be a positive length, got {epsilon!r}")
    if not 0 < margin <= 1:
        raise InvalidQueryError(f"margin must be in (0, 1], got {margin!r}")
    pieces = whole_boundary(env) if start is None else tuple(
        (env.check_edge(int(e)), float(a), float(b)) for e, a, b in start)
    for e, a, b in pieces:
        if not (0 <= a <= b <= env.edge_length[e] + env.tolerance):
            raise InvalidQueryError(f"start piece ({e}, {a:g}, {b:g}) is not inside edge {e}")
    tried = 0
    for w in widths:
        found = []
        for c in centres:
            for th in (c, math.pi - c):
                lo, hi = th - w / 2, th + w / 2
                if lo <= 0 or hi >= math.pi:
                    continue
                tried += 1
                got = _run(env, pieces, lo, hi, float(epsilon), int(max_bounces), margin)
                if got is not None:
                    found.append((got[0], (lo, hi), got))
        if found:
            n, acts, (N, fin, ws) = min(found, key=lambda f: f[0])
            dt = time.perf_counter() - t0
            return Localization(env, pieces, float(epsilon), (float(acts[0]), float(acts[1])),
                                int(N), fin, len(fin), ws, Status.FEASIBLE,
                                reason=f"fewest bounces over a grid of {tried} constant "
                                f"intervals (widths {', '.join(f'{x:g}' for x in widths)} "
                                "rad, widest first): not proven optimal",
                                timings=timings(search=dt, total=dt))
    dt = time.perf_counter() - t0
    return Localization(env, pieces, float(epsilon), None, None, (), 0, (), Status.INFEASIBLE,
                        reason=f"no constant interval of a grid of {tried} (widths down to "
                        f"{min(widths):g} rad) localises within {max_bounces} bounces",
                        timings=timings(search=dt, total=dt))
