"""Localisation strategies: shrink any start set into one piece of at most ε (§6.2, §8.4).

Every guarantee here is by set propagation (beam tests, outward padding): the start set (up to
the whole boundary) is a union of pieces (edge, lo, hi); each bounce maps every piece through
the beam of :func:`synth.transition.beam_is_safe` onto one edge (a piece whose beam would split
is bisected, and where the action spread alone splits it, the action interval is halved:
:func:`synth.certify.propagate_localization`), and overlapping images are merged. N is the
worst case over all starts and all action draws.

**Sequenced** (the default of :func:`localize`): one action interval per bounce, so that after
N bounces every robot lies in a *single* piece at most ε long. Phases:

1. *contract*: a constant interval close to the tangent (Proposition 4: safe and contracting
   from every segment) until every piece is small and the number of pieces stops falling
   (the robots are in the phases of the limit cycles);
2. *merge*: repeatedly take two pieces and find, by breadth-first search over a grid of
   narrow action intervals, a word that lands both on one edge within ε/4 of each other. The
   search runs on a cheap model (the four corner rays of each piece's beam); the word is then
   applied to *every* piece by the certified step and kept only when the number of pieces
   falls. Pieces of one edge whose hull is at most ε/2 long are replaced by the hull
   (``merge_within``), which is sound and lets two converging pieces count as one.

This is a greedy synchronising-word construction (merge two states at a time), so the bounce
count is not minimal; the status is ``feasible`` and ``reason`` says what was searched.

From the whole boundary of a polygon with a rotational symmetry no strategy localises to one
piece: the bounce rules are defined relative to the contact edge, so the set of possible
positions stays invariant under the rotation, and no single piece is (a rotation maps no edge
to itself). :func:`rotations` finds such symmetries; for a start set they keep, the answer is
``infeasible`` with that proof, and ``constant=True`` gives the best kind of answer there is:
one piece per edge.

**Constant** (``constant=True``, Proposition 4 and Corollary 4): one interval [lo, hi] for
every bounce, searched on a grid of centres near 0 and near π and widths, widest first, with a
finer grid (smaller angles, narrower widths) before any "infeasible"; the robot then ends in
one of the pieces of the limit cycle (one per edge of a lap). Corollary 4 counts the laps of a
cycle of contraction C needed to shrink an interval of length ℓ below ε: ⌈log(ε / 2ℓ) / log
C⌉ (:func:`synth.cycles.laps_to_epsilon`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from synth.certify import certify_localization, propagate_localization
from synth.clearance import end_corners
from synth.environment import Environment, Piece
from synth.errors import InvalidQueryError, ModelFileError
from synth.model_files import environment_from_dict
from synth.raycast import ray_shoot
from synth.safety import merge_pieces, propagate_pieces, whole_boundary
from synth.status import Outcome, Status, timings
from synth.transition import segment_frames

__all__ = ["Localization", "localize", "rotations"]

log = logging.getLogger(__name__)

#: Centres (radians from the tangent) of the coarse constant grid, mirrored to π − θ as well.
CENTRES = (0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0)
#: Interval widths of the coarse constant grid, widest first (radians).
WIDTHS = (0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002)
#: The finer constant grid, searched only where the coarse one finds nothing: smaller angles
#: (thin wedges need a robot close to the tangent to slide into their corner) and narrower
#: intervals (a narrow one keeps a limit cycle's spread below ε).
FINE_CENTRES = (0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)
FINE_WIDTHS = (0.001, 0.0005, 0.0002, 0.0001)
#: Contracting intervals (centre, width) tried in turn for the sequenced strategy's first
#: phase, before the constant grids: narrow, close to the tangent (Proposition 4).
CONTRACT = ((0.05, 0.002), (0.02, 0.001), (0.1, 0.002), (0.01, 0.0005))
#: Width (radians) of every action interval of the merge phase.
MERGE_WIDTH = 0.002
#: Centres of the merge phase's action intervals: near the tangent both ways, and a grid.
MERGE_CENTRES = (0.05, *(0.1 + k * (math.pi - 0.2) / 30 for k in range(31)), math.pi - 0.05)


@dataclass(frozen=True)
class Localization(Outcome):
    """A localisation strategy and its guarantee (or the record that none was found).

    Attributes
    ----------
    environment : Environment
    start : tuple of (edge, lo, hi)
    epsilon : float
    actions : (lo, hi) or None
        The constant action interval (radians); None for a sequenced strategy.
    bounces : int or None
        Worst-case bounces N after which every robot lies in one of ``final``.
    final : tuple of (edge, lo, hi)
        The pieces after N bounces, each at most ε long (one for a sequenced strategy).
    lap : int
        Pieces of the final set (constant: the bounces of one lap of the limit cycle).
    widths : tuple of float
        Largest piece after each bounce (worst-case uncertainty, model units).
    status : Status
        ``feasible`` (a strategy, not proven to have the fewest bounces; ``reason`` says what
        was searched), ``infeasible`` (``reason`` says whether that is a proof or the end of
        a finite search) or ``limit`` (the merge search gave up).
    reason : str
    timings : mapping
        Stage name -> seconds (``search``, ``total``).
    schedule : tuple of (lo, hi)
        Sequenced strategy: the action interval of each bounce (``bounces`` of them).
    merge_within : float
        After each bounce, pieces of one edge whose hull is at most this long are replaced by
        that hull (0: only overlapping pieces merge).
    phases : tuple of (name, bounces)
        How the schedule was built (``contract``, ``merge``), for the report.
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
    schedule: tuple = ()
    merge_within: float = 0.0
    phases: tuple = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    def _has_strategy(self) -> bool:
        return self.actions is not None or bool(self.schedule) or (
            self.bounces == 0 and bool(self.final))

    @property
    def constant(self) -> bool:
        """True for a constant strategy (one interval for every bounce)."""
        return self.actions is not None

    @property
    def intervals(self) -> tuple:
        """The action interval of every bounce, constant or sequenced (empty without one).

        >>> from synth.model_files import load_environment
        >>> loc = localize(load_environment("square"), [(0, 0.0, 100.0)], epsilon=1.0)
        >>> len(loc.intervals) == loc.bounces
        True
        """
        if self.schedule:
            return tuple(self.schedule)
        if self.actions is None:
            return ()
        return (tuple(self.actions),) * int(self.bounces or 0)

    def to_dict(self, *, certify: bool = True) -> dict:
        """JSON-ready record (plan-file style, kind ``localization``).

        ``certified`` is the verdict of :func:`synth.certify.certify_localization` on the
        record itself (False without a strategy, or when ``certify`` is False).
        """
        env = self.environment
        ivs = self.intervals
        d = {
            "kind": "localization",
            "environment": env.to_dict(),
            "start": [{"edge": e, "interval": [lo, hi]} for e, lo, hi in self.start],
            "constant": self.constant,
            "actions": None if self.actions is None else list(self.actions),
            "schedule": None if self.constant else [list(v) for v in self.schedule],
            "merge_within": self.merge_within,
            "required_accuracy": None if not ivs
            else min(0.5 * (hi - lo) for lo, hi in ivs),
            "epsilon": self.epsilon,
            "bounces": self.bounces,
            "lap": self.lap,
            "final": [{"edge": e, "interval": [lo, hi]} for e, lo, hi in self.final],
            "worst_width": list(self.widths),
            "phases": [{"phase": n, "bounces": k} for n, k in self.phases],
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
        >>> loc = localize(load_environment("square"), epsilon=1.0, constant=True)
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
            sched = tuple((float(a), float(b)) for a, b in d.get("schedule") or ())
            return cls(
                environment=env,
                start=pieces("start", env), epsilon=float(d["epsilon"]),
                actions=None if acts is None else (float(acts[0]), float(acts[1])),
                bounces=None if d.get("bounces") is None else int(d["bounces"]),
                final=pieces("final", env), lap=int(d.get("lap", 0)),
                widths=tuple(float(w) for w in d.get("worst_width") or ()),
                status=Status(d["status"]), reason=str(d.get("reason", "")),
                timings=timings(**{str(k): float(v) for k, v in (d.get("timings") or {}).items()}),
                schedule=sched, merge_within=float(d.get("merge_within") or 0.0),
                phases=tuple((str(p["phase"]), int(p["bounces"])) for p in d.get("phases") or ()))
        except KeyError as exc:
            raise ModelFileError(f"{where}: missing key {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ModelFileError(f"{where}: {exc}") from None


# ------------------------------------------------------------------------ symmetry
def rotations(env: Environment) -> list[tuple[float, tuple[int, ...]]]:
    """The environment's nontrivial rotational symmetries, as (angle, edge permutation).

    A rotation about the vertex centroid that maps every vertex to a vertex and every edge
    onto an edge (same direction: rotations keep orientation, so arc lengths from an edge's
    start vertex are kept too). ``perm[e]`` is the image of edge e.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> [(round(a, 4), p) for a, p in rotations(load_environment("square"))]
    [(1.5708, (1, 2, 3, 0)), (3.1416, (2, 3, 0, 1)), (4.7124, (3, 0, 1, 2))]
    >>> rotations(load_environment("two_rooms"))
    []
    """
    V = np.asarray(env.vertices, dtype=float)
    c = V.mean(axis=0)
    rel = V - c
    r = np.hypot(rel[:, 0], rel[:, 1])
    tol = 1e3 * env.tolerance
    ref = int(np.argmax(r))
    out = []
    for j in np.nonzero(np.abs(r - r[ref]) <= tol)[0]:
        ang = (math.atan2(rel[j, 1], rel[j, 0]) - math.atan2(rel[ref, 1], rel[ref, 0])) \
            % (2 * math.pi)
        if min(ang, 2 * math.pi - ang) <= 1e-9:
            continue
        R = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        img = rel @ R.T
        d = np.hypot(img[:, None, 0] - rel[None, :, 0], img[:, None, 1] - rel[None, :, 1])
        perm = d.argmin(axis=1)
        if (d[np.arange(len(V)), perm] > tol).any() or len(set(perm.tolist())) != len(V):
            continue
        # vertex v starts edge v: edge v -> edge perm[v] when its end maps to that edge's end
        if (perm[env.edge_next] == env.edge_next[perm]).all():
            out.append((float(ang), tuple(int(v) for v in perm)))
    return sorted(out)


def _invariant(env, pieces, perm) -> bool:
    """Whether the piece set maps onto itself under an edge permutation (arc lengths kept)."""
    tol = env.tolerances.file
    have = merge_pieces(pieces)
    for e, a, b in have:
        if not any(q.edge == perm[e] and abs(q.lo - a) <= tol and abs(q.hi - b) <= tol
                   for q in have):
            return False
    return True


# ------------------------------------------------------------------------ constant search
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


def _grid_search(env, pieces, epsilon, max_bounces, margin, grids, progress=None):
    """Fewest-bounce constant interval over the grids in turn: (found, tried, grids used)."""
    tried, used = 0, []
    t0 = time.perf_counter()
    total = sum(2 * len(cs) * len(ws) for cs, ws in grids)
    for centres, widths in grids:
        used.append((centres, widths))
        for w in widths:
            found = []
            for c in centres:
                for th in (c, math.pi - c):
                    lo, hi = th - w / 2, th + w / 2
                    if lo <= 0 or hi >= math.pi:
                        continue
                    tried += 1
                    if progress is not None:
                        progress("constant intervals", tried, total,
                                 tried / max(time.perf_counter() - t0, 1e-9))
                    got = _run(env, pieces, lo, hi, epsilon, max_bounces, margin)
                    if got is not None:
                        found.append(((lo, hi), got))
            if found:
                return min(found, key=lambda f: f[1][0]), tried, used
    return None, tried, used


def _grid_text(used) -> str:
    return "; ".join(f"centres {', '.join(f'{c:g}' for c in cs)} (and pi minus each), "
                     f"widths {', '.join(f'{w:g}' for w in ws)} rad" for cs, ws in used)


# ------------------------------------------------------------------------ merge search
def _model_step(env, e, lo, hi, th, w):
    """Cheap model of one bounce for many pieces: the hits of the four corner rays.

    (edge, lo, hi, ok) per row; ok where all four rays hit one edge. Not a certificate (a
    vertex inside the beam is not seen): every word it finds is re-checked by the certified
    step before it is kept.
    """
    f = segment_frames(env.edge_start[e], env.edge_end[e])
    org, dirs = [], []
    for x in (lo, hi):
        for t in (th - w / 2, th + w / 2):
            org.append(f.origin + f.tangent * x[:, None])
            dirs.append(np.cos(t)[:, None] * f.tangent + np.sin(t)[:, None] * f.normal)
    hits = ray_shoot(env.edge_start, env.edge_end, np.concatenate(org), np.concatenate(dirs),
                     next_index=env.edge_next, exclude=np.tile(e, 4))
    seg = np.asarray(hits.segment).reshape(4, len(e))
    pos = np.asarray(hits.position).reshape(4, len(e))
    ok = (seg == seg[0]).all(axis=0) & (seg[0] >= 0)
    # fmin/fmax skip the NaN of a ray that hit nothing (that row is not ok anyway)
    return seg[0], np.fmin.reduce(pos, axis=0), np.fmax.reduce(pos, axis=0), ok


def _pair_word(env, a, b, centres, w, target, max_depth, cap, seed):
    """Breadth-first search for a word of centres that lands pieces a and b on one edge
    within ``target`` (hull length), on the model of :func:`_model_step`; None if none.

    States are deduplicated on (edge, position cell) of both pieces; each level keeps at
    most ``cap`` new states (a random sample beyond that, so the search is not exhaustive).
    """
    rng = np.random.default_rng(seed)
    delta = env.scale / 400
    Q = int(float(env.edge_length.max()) / delta) + 2
    EQ = env.n_edges * Q
    th_all = np.asarray(centres, dtype=float)
    L = len(th_all)
    st = np.array([[a[0], a[1], a[2], b[0], b[1], b[2]]], dtype=float)
    parents, letters = [], []
    seen: set[int] = set()
    for depth in range(max_depth):
        F = len(st)
        rep = np.repeat(st, L, axis=0)
        th = np.tile(th_all, F)
        par = np.repeat(np.arange(F), L)
        let = np.tile(np.arange(L), F)
        ea, la, ha, oka = _model_step(env, rep[:, 0].astype(np.int64), rep[:, 1], rep[:, 2],
                                      th, w)
        eb, lb, hb, okb = _model_step(env, rep[:, 3].astype(np.int64), rep[:, 4], rep[:, 5],
                                      th, w)
        ok = oka & okb
        new = np.stack([ea, la, ha, eb, lb, hb], axis=1)[ok]
        par, let = par[ok], let[ok]
        goal = (new[:, 0] == new[:, 3]) & \
            (np.maximum(new[:, 2], new[:, 5]) - np.minimum(new[:, 1], new[:, 4]) <= target)
        if goal.any():
            k = int(np.argmax(goal))
            word = [int(let[k])]
            p = int(par[k])
            for d in range(depth - 1, -1, -1):
                word.append(int(letters[d][p]))
                p = int(parents[d][p])
            return [float(th_all[i]) for i in reversed(word)]
        qa = new[:, 0].astype(np.int64) * Q + (0.5 * (new[:, 1] + new[:, 2]) / delta).astype(
            np.int64)
        qb = new[:, 3].astype(np.int64) * Q + (0.5 * (new[:, 4] + new[:, 5]) / delta).astype(
            np.int64)
        key = np.minimum(qa, qb) * EQ + np.maximum(qa, qb)
        _, first = np.unique(key, return_index=True)
        keep = np.array([i for i in first if int(key[i]) not in seen], dtype=np.int64)
        seen.update(int(k) for k in key[keep])
        if len(keep) == 0:
            return None
        if len(keep) > cap:
            keep = np.sort(rng.choice(keep, cap, replace=False))
        st = new[keep]
        parents.append(par[keep])
        letters.append(let[keep])
    return None


def _apply(env, cur, word, within):
    """The certified image of pieces ``cur`` under a word of intervals, or None."""
    for lo, hi in word:
        cur = propagate_localization(env, cur, lo, hi, merge_within=within)
        if cur is None:
            return None
    return cur


def _sequenced(env, pieces, eps, max_bounces, contract, *, max_depth=12, cap=4000,
               progress=None):
    """Contract, then merge pairs of pieces.

    Returns (schedule, final pieces, phases, (pair searches, merge intervals)), or a
    sentence saying why the contracting phase failed.
    """
    within = 0.5 * eps
    cur = [Piece(*p) for p in merge_pieces(pieces)]
    sched: list[tuple[float, float]] = []
    # Contract until every piece is at most ε/4 and the piece count has not fallen for ten
    # bounces (robots sit near the phases of their limit cycles; merging does the rest).
    best, since = len(cur), 0
    window = 10
    wide = [max(p.length for p in cur)]
    while len(sched) < max_bounces:
        nxt = _apply(env, cur, [contract], within)
        if nxt is None:
            return f"the contracting interval [{contract[0]:.4g}, {contract[1]:.4g}] lost " \
                   f"its certificate after {len(sched)} bounces"
        cur = nxt
        sched.append(contract)
        wide.append(max(p.length for p in cur))
        # small, or no longer shrinking (a limit cycle wider than ε/4: merging may still work)
        small = wide[-1] <= 0.25 * eps or (len(wide) > window
                                           and wide[-1] > 0.99 * wide[-1 - window])
        since = 0 if len(cur) < best else since + 1
        best = min(best, len(cur))
        if small and (len(cur) == 1 or since >= window):
            break
    n_contract = len(sched)
    searched = 0
    w = MERGE_WIDTH
    # The contracting angle joins the grid: in a thin wedge only angles that close to the
    # tangent slide a robot into the corner.
    c = 0.5 * (contract[0] + contract[1])
    centres = tuple(sorted({*MERGE_CENTRES, *(t for t in (c, math.pi - c)
                                               if w / 2 < t < math.pi - w / 2)}))
    n0, t_merge = len(cur), time.perf_counter()
    while len(cur) > 1 or cur[0].length > eps:
        if progress is not None and n0 > 1:
            progress("merging pieces", n0 - len(cur), n0 - 1,
                     (n0 - len(cur)) / max(time.perf_counter() - t_merge, 1e-9))
        if len(cur) == 1:  # one piece, still too long: contract it
            nxt = _apply(env, cur, [contract], within)
            if nxt is None or len(sched) >= max_bounces:
                break
            cur = nxt
            sched.append(contract)
            continue
        done = False
        n = len(cur)
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        for i, j in pairs[: 4 * n]:
            searched += 1
            word = _pair_word(env, cur[i], cur[j], centres, w, 0.25 * eps, max_depth,
                              cap, seed=searched)
            if word is None:
                continue
            ivs = [(t - w / 2, t + w / 2) for t in word]
            nxt = _apply(env, cur, ivs, within)
            if nxt is None or len(nxt) >= n:
                continue
            # re-contract pieces the word widened (bounded: the count must not grow)
            while max(p.length for p in nxt) > 0.25 * eps and len(ivs) < 4 * window:
                more = _apply(env, nxt, [contract], within)
                if more is None or len(more) > len(nxt):
                    break
                nxt = more
                ivs.append(contract)
            if len(sched) + len(ivs) > max_bounces:
                continue
            cur, done = nxt, True
            sched += ivs
            log.info("localize: %d -> %d pieces after %d bounces", n, len(cur), len(sched))
            break
        if not done:
            break
    phases = (("contract", n_contract), ("merge", len(sched) - n_contract))
    return sched, cur, phases, (searched, len(centres))


def localize(env: Environment, start=None, *, epsilon: float, constant: bool = False,
             max_bounces: int = 200, margin: float = 0.5, centres=CENTRES, widths=WIDTHS,
             refine: bool = True, progress=None) -> Localization:
    """A strategy that brings every start in ``start`` into one piece at most ε long.

    Parameters
    ----------
    env : Environment
    start : sequence of (edge, lo, hi), optional
        Start pieces (arc lengths along original edges); default the whole boundary.
    epsilon : float
        Required final uncertainty (model length units): every final piece is at most ε.
    constant : bool
        Only a constant interval (the robot ends in one of the limit cycle's pieces, one per
        edge of a lap). Default: a sequenced strategy ending in a single piece.
    max_bounces : int
        Constant: bounces propagated per candidate interval. Sequenced: the schedule's
        length at most.
    margin : float
        A constant candidate is accepted only if its sets later shrink below ``margin``·ε, so
        the limit cycle's own spread (from the action width) stays well inside ε.
    centres, widths : sequences of float
        Coarse constant grid: centre θ (and π − θ) and width, widest tried first.
    refine : bool
        When the coarse grid finds nothing, search :data:`FINE_CENTRES` × :data:`FINE_WIDTHS`
        before answering "infeasible".
    progress : callable, optional
        ``progress(stage, done, total, rate)`` during the searches (stages ``"constant
        intervals"`` and ``"merging pieces"``), for a progress bar.

    Returns
    -------
    Localization

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> loc = localize(load_environment("square"), epsilon=1.0, constant=True)
    >>> loc.status, loc.found, loc.lap, loc.final[0][2] - loc.final[0][1] <= 1.0
    ('feasible', True, 4, True)
    >>> localize(load_environment("square"), epsilon=1.0).status   # symmetric: a proof
    'infeasible'
    >>> loc = localize(load_environment("l_shape"), epsilon=1.0)
    >>> loc.found, len(loc.final), loc.final[0].length <= 1.0, len(loc.schedule) == loc.bounces
    (True, 1, True, True)
    """
    t0 = time.perf_counter()
    if not (isinstance(epsilon, (int, float)) and math.isfinite(epsilon) and epsilon > 0):
        raise InvalidQueryError(f"epsilon must be a positive length, got {epsilon!r}")
    if not 0 < margin <= 1:
        raise InvalidQueryError(f"margin must be in (0, 1], got {margin!r}")
    pieces = whole_boundary(env) if start is None else tuple(
        Piece(env.check_edge(int(e)), float(a), float(b)) for e, a, b in start)
    for e, a, b in pieces:
        if not (0 <= a <= b <= env.edge_length[e] + env.tolerance):
            raise InvalidQueryError(f"start piece ({e}, {a:g}, {b:g}) is not inside edge {e}")
    if not pieces:
        raise InvalidQueryError("the start set is empty")
    eps = float(epsilon)

    def done(status, reason, *, final=(), bounces=None, widths=(), **kw):
        dt = time.perf_counter() - t0
        return Localization(env, pieces, eps, None, bounces, tuple(final), len(final),
                            tuple(widths), status, reason=reason,
                            timings=timings(search=dt, total=dt), **kw)

    if env.clearance > 0:
        stuck = _turning_corners(env, pieces)
        if stuck is not None:
            return done(Status.INFEASIBLE, stuck)
    if not constant:
        sym = [(a, p) for a, p in rotations(env) if _invariant(env, pieces, p)]
        if sym:
            a = min(a for a, _ in sym)
            return done(Status.INFEASIBLE,
                        f"proof: the environment and the start set are invariant under a "
                        f"rotation by {math.degrees(a):.4g} degrees and bounce rules are "
                        "relative to the contact edge, so the possible positions after any "
                        "strategy are too, and no single piece is (constant=True / "
                        "--constant gives one piece per edge)")
        one = merge_pieces(pieces)
        if len(one) == 1 and one[0].length <= eps:
            return done(Status.OPTIMAL, "the start set is already one piece within epsilon",
                        bounces=0, final=tuple(one), merge_within=0.5 * eps,
                        widths=(one[0].length,))

    grids = [(tuple(centres), tuple(widths))]
    if not constant:
        grids[:0] = [((c,), (w,)) for c, w in CONTRACT]
    if refine:
        grids.append((FINE_CENTRES, FINE_WIDTHS))
    # The sequenced strategy's contracting phase wants a constant interval that shrinks
    # every piece to a quarter of ε, hence the smaller target.
    target = eps if constant else 0.25 * eps
    found, tried, used = _grid_search(env, pieces, target, int(max_bounces), margin, grids,
                                      progress)
    if found is None and not constant:  # a contracting phase that reaches ε will do
        found, more, _ = _grid_search(env, pieces, eps, int(max_bounces), margin, grids,
                                      progress)
        tried += more
    grid_text = f"{tried} constant intervals ({_grid_text(used)})"
    if found is None:
        return done(Status.INFEASIBLE,
                    f"not a proof: no constant interval of a grid of {grid_text} localises "
                    f"within {max_bounces} bounces" + ("" if constant else
                                                       ", so no contracting phase either"))
    acts, (N, fin, ws) = found
    acts = (float(acts[0]), float(acts[1]))
    if constant:
        dt = time.perf_counter() - t0
        return Localization(env, pieces, eps, acts, int(N), fin, len(fin), ws,
                            Status.FEASIBLE,
                            reason=f"fewest bounces over a grid of {grid_text}, widest "
                            "first: not proven optimal",
                            timings=timings(search=dt, total=dt))
    got = _sequenced(env, pieces, eps, int(max_bounces), acts, progress=progress)
    if isinstance(got, str):
        return done(Status.LIMIT, got)
    sched, cur, phases, (searched, n_letters) = got
    searched_text = (f"contracting interval [{acts[0]:.4g}, {acts[1]:.4g}] from {grid_text}; "
                     f"{searched} pair searches (breadth-first, depth <= 12, <= 4000 states "
                     f"a level) over {n_letters} intervals {MERGE_WIDTH:g} rad wide")
    widths_seq = _widths_along(env, pieces, sched, 0.5 * eps)
    if len(cur) == 1 and cur[0].length <= eps:
        dt = time.perf_counter() - t0
        return Localization(env, pieces, eps, None, len(sched), tuple(cur), 1, widths_seq,
                            Status.FEASIBLE,
                            reason=f"single piece after {len(sched)} bounces ("
                            + ", ".join(f"{n} {k}" for n, k in phases)
                            + f"): greedy pairwise merging, not proven fewest; {searched_text}",
                            timings=timings(search=dt, total=dt), schedule=tuple(sched),
                            merge_within=0.5 * eps, phases=phases)
    return done(Status.LIMIT, f"the merge search stopped at {len(cur)} pieces after "
                f"{len(sched)} bounces (bounce budget {max_bounces}); {searched_text}; "
                "constant=True / --constant gives one piece per edge of a limit cycle")


def _turning_corners(env, pieces) -> str | None:
    """At a clearance, a proof that no action interval of positive width is safe from all
    of the start set, or None. A corner where the wall turns away under a piece's far end
    allows no heading below pi/2 from that piece, and one under a piece's start none above
    (:func:`synth.clearance.end_corners`); headings are measured from each contact wall, so
    a start set holding one of each (a whole edge between two reflex corners; both walls
    of any reflex corner) leaves every first interval with an unsafe end. Every strategy's
    first bounce is such an interval."""
    e = np.array([p[0] for p in pieces], dtype=np.int64)
    lo = np.array([p[1] for p in pieces], dtype=float)
    hi = np.array([p[2] for p in pieces], dtype=float)
    at_b, at_a = end_corners(env, e, lo, hi, env.tolerance)
    if not (at_b.any() and at_a.any()):
        return None
    kb, ka = int(np.flatnonzero(at_b)[0]), int(np.flatnonzero(at_a)[0])
    cb, ca = (tuple(float(v) for v in c) for c in (env.edge_end[e[kb]], env.edge_start[e[ka]]))
    nb, na = env.edge_name(e[kb]), env.edge_name(e[ka])
    corners = (f"the corner ({cb[0]:g}, {cb[1]:g}) of {nb} and {na}" if cb == ca else
               f"the corners ({cb[0]:g}, {cb[1]:g}) of {nb} and ({ca[0]:g}, {ca[1]:g}) of {na}")
    return (f"proof: at the clearance {env.clearance:g} the start set holds {corners}, where "
            "the walls turn away; no beam may head towards such a corner from a wall it ends "
            "(robots there would skim past it), and headings are measured from each wall: "
            "here the two ask for first actions on opposite sides of pi/2 (the wall's normal), "
            "so no action interval of positive width is safe")


def _widths_along(env, pieces, sched, within):
    """Largest piece after each bounce of a schedule (the record's ``worst_width``)."""
    cur = merge_pieces(pieces)
    out = [max(p.length for p in cur)]
    for lo, hi in sched:
        cur = propagate_localization(env, cur, lo, hi, merge_within=within)
        out.append(max(p.length for p in cur))
    return tuple(out)
