"""Navigation plans under every bounce rule of DESIGN §1 (fixed, monotonic, relative, specular).

The bounce graph's safe intervals are written for the fixed rule: the headings, relative to
the wall a robot leaves, with which it lands on the next segment from anywhere on the wall.
Under another rule a robot does not choose that heading directly: the rule turns its
incoming direction and a parameter into it. A plan under rule R is therefore a path in the
graph plus one command per stage (the launch interval at stage 0, the rule's parameter
interval at each bounce) whose *effective* heading interval at every stage lies inside the
arc's safe interval. Per rule, along a path of tangent angles φ_0, φ_1, ... (α = e + π − ψ
with ψ = φ_{k+1} − φ_k is the arrival angle of a departure e, :func:`synth.rules.incoming_angle`):

- ``specular``: u = π − α = ψ − e, a reflection. The width is preserved and no error is
  added: the launch is the only command, and the widest plan is pure interval intersection
  (each safe interval mapped back to the launch frame).
- ``relative``: u = α − θ_r over θ_r ∈ [a, b]: a Minkowski difference, so the effective
  width grows by the parameter's width at every bounce. A stage either has α − θ_r > 0 for
  every robot, or turns every robot exactly twice (α − θ_r <= 0, the rule's "repeat until
  into free space", u = α + 2π − 2θ_r: the width grows by twice the parameter's); stages
  that would mix the two, or turn three times or more, are not searched (the certificate
  handles any). With all commands w wide (shrinking a command never hurts), the reachable
  lower ends of the effective intervals form intervals that propagate exactly, so the widest w
  is found by bisection; a constant θ_r interval is one linear programme in (launch position,
  b, w) per path, safe interval and choice of turns per stage.
- ``monotonic``: u = θ or π − θ by the sign of the incoming x direction. Plans keep every
  departure on one side of the vertical (so the next sign is known) and command only headings
  the rule keeps for that sign (then the effective interval is the command); the widest plan
  is a small dynamic programme over the sign along the path. A constant θ_m interval may also
  use the headings the rule mirrors (its effect is then π − θ).

Searches run over every walk of at most ``max_bounces`` stages (:func:`search_walks`): the
bottleneck recursion over (segment, entering x sign) states for monotonic fewest/widest,
interval labels with dominance for specular and for monotonic constant, and for relative
fewest/widest a bisection on the command width over the reachable arrival-angle intervals
(``optimal`` unless :data:`MAX_LABELS` labels did not suffice). The relative constant plan
(one θ_r interval, a linear programme per path) runs over candidate paths
(:func:`search_paths`): the simple paths of the safe graph from S to G, fewest stages first
(:func:`networkx.shortest_simple_paths`), at most ``max_candidates`` of them; it is
``optimal`` when every such path was examined, ``feasible`` when the budget ran out first.
The fixed rule is answered by :func:`synth.navigate.plan_navigation` (an exact graph search
over walks). Every plan is re-checked by :func:`synth.certify.certify_plan`, which
recomputes each stage's effective interval from the commands alone and decides its beam
exactly.

Plan files store, as each stage's ``actions``, the headings the robot may leave with (what
every fixed-rule tool reads), and in ``rule`` the name and the ``commands``; the required
accuracy is half the narrowest command.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import networkx as nx
import numpy as np

from synth.certify import certify_plan
from synth.errors import InvalidQueryError
from synth.graph import INTERVALS
from synth.navigate import arc_table, check_options, plan_navigation, query_rows, query_stage
from synth.partitioning import Partition
from synth.plan import Plan, Stage
from synth.rules import (
    LAP_TOL,
    RULE_KINDS,
    departure_interval,
    monotonic_breaks,
    monotonic_flips,
)
from synth.sets import cycle_ends, resolve_set
from synth.status import Status, timings
from synth.tolerance import MIN_INCIDENCE

if TYPE_CHECKING:  # the patrol stages pull in cvxpy: imported where a patrol is planned
    from synth.patrol_query import PatrolQuery

__all__ = ["RULE_OBJECTIVES", "DEFAULT_MAX_CANDIDATES", "plan_rule_navigation",
           "PathStage", "PathPlan", "path_stages", "evaluate_path", "search_paths",
           "rows_graph", "plan_rule_patrol", "search_walks", "MAX_LABELS"]

log = logging.getLogger(__name__)

#: Objectives :func:`plan_rule_navigation` accepts for a rule other than ``fixed``.
RULE_OBJECTIVES = ("fewest", "widest", "constant")
#: Candidate paths examined per query unless told otherwise.
DEFAULT_MAX_CANDIDATES = 500
#: Radians kept between every effective interval and its safe interval's ends (and (0, π)),
#: so that recomputing an interval in floats cannot leave the certified set.
MARGIN = 1e-9
#: Radians kept between a departure and the vertical direction (monotonic rule), larger than
#: :data:`synth.rules.SIGN_SLACK` so the certificate sees one incoming sign too.
SIGN_MARGIN = 1e-7
#: Objective values closer than this are ties, decided by fewer stages.
_TIE = 1e-9
_BISECTIONS = 48

Interval = tuple[float, float]


@dataclass(frozen=True)
class PathStage:
    """One stage of a candidate path: its safe intervals and the two walls' tangent angles.

    Attributes
    ----------
    alts : tuple of (lo, hi)
        Safe fixed-heading intervals of the arc (one per homotopy class), radians.
    phi, phi_next : float
        Global angles of the source's and the target's tangents.
    """

    alts: tuple[Interval, ...]
    phi: float
    phi_next: float

    def shift(self, mid: float) -> float:
        """c with α = e + c in (0, π) for departures e near ``mid`` (α continuous in e)."""
        a = math.fmod(mid + self.phi + math.pi - self.phi_next, 2 * math.pi)
        a += 2 * math.pi if a < 0 else 0.0
        return a - mid


@dataclass(frozen=True)
class PathPlan:
    """The best commands found along one path: objective value, commands and effects."""

    value: float
    commands: tuple
    effective: tuple[Interval, ...]


# --------------------------------------------------------------------------- intervals
def _prune(items: list) -> list:
    """Drop every (lo, hi, ...) contained in another one (it can only do worse later)."""
    items = sorted(items, key=lambda t: (t[0], -t[1]))
    out, reach = [], -math.inf
    for t in items:
        if t[1] > reach:
            out.append(t)
            reach = t[1]
    return out


def _meet(xs: list[Interval], ys: list[Interval]) -> list[Interval]:
    return [(max(a, c), min(b, d)) for a, b in xs for c, d in ys if min(b, d) > max(a, c)]


def _where(phi: float, pred) -> list[Interval]:
    """Parts of (0, π) where ``pred(θ)`` holds, split at the monotonic breaks of a wall with
    tangent angle ``phi``, each end at a break pulled in by SIGN_MARGIN; adjacent parts
    merged."""
    cuts = [0.0, *monotonic_breaks(phi), math.pi]
    out: list[list[float]] = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        if not pred(0.5 * (a + b)):
            continue
        if out and out[-1][1] == a:
            out[-1][1] = b
        else:
            out.append([a, b])
    return [(a + (SIGN_MARGIN if a > 0 else 0.0), b - (SIGN_MARGIN if b < math.pi else 0.0))
            for a, b in out if b - a > 2 * SIGN_MARGIN]


def _kept(phi: float, s: int) -> list[Interval]:
    return _where(phi, lambda t: not monotonic_flips(phi, t, s))


def _flipped(phi: float, s: int) -> list[Interval]:
    return _where(phi, lambda t: monotonic_flips(phi, t, s))


def _out(phi: float, s: int) -> list[Interval]:
    """Headings θ whose global x direction has sign ``s``."""
    return _where(phi, lambda t: np.sign(math.cos(phi + t)) == s)


def _mirror(ivs: list[Interval]) -> list[Interval]:
    return [(math.pi - b, math.pi - a) for a, b in ivs]


def _union(ivs: list[Interval]) -> list[Interval]:
    out: list[list[float]] = []
    for a, b in sorted(ivs):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _widest(ivs: list[Interval]) -> Interval | None:
    return max(ivs, key=lambda v: v[1] - v[0]) if ivs else None


def _reflect(iv: Interval, psi: float) -> Interval:
    """Specular image ψ − e of the departures e in ``iv``, taken into (0, π) by 2π turns."""
    lo, hi = psi - iv[1], psi - iv[0]
    mid = 0.5 * (lo + hi)
    turn = math.floor(mid / (2 * math.pi)) * 2 * math.pi
    return lo - turn, hi - turn


# --------------------------------------------------------------------------- per path
def _fixed(stages, wmin: float, constant: bool) -> PathPlan | None:
    if not constant:
        best = [_widest(list(st.alts)) for st in stages]
        if any(b is None or b[1] - b[0] < wmin for b in best):
            return None
        return PathPlan(min(b[1] - b[0] for b in best), tuple(best), tuple(best))
    cur = [(0.0, math.pi)]
    for st in stages:
        cur = [v for v in _prune(_meet(cur, list(st.alts))) if v[1] - v[0] >= wmin]
        if not cur:
            return None
    iv = _widest(cur)
    return PathPlan(iv[1] - iv[0], (iv,) * len(stages), (iv,) * len(stages))


def _specular(stages, wmin: float) -> PathPlan | None:
    layers = [[(a + MARGIN, b - MARGIN, -1) for a, b in stages[0].alts
               if b - a - 2 * MARGIN >= max(wmin, 0.0) and b - a > 2 * MARGIN]]
    for k in range(1, len(stages)):
        psi = stages[k - 1].phi_next - stages[k - 1].phi
        nxt = []
        for i, (lo, hi, _) in enumerate(layers[-1]):
            d_lo, d_hi = _reflect((lo, hi), psi)
            for a, b in stages[k].alts:
                x, y = max(d_lo, a + MARGIN), min(d_hi, b - MARGIN)
                if y > x and y - x >= wmin:
                    nxt.append((x, y, i))
        if not nxt:
            return None
        layers.append(_prune(nxt))
    if not layers[-1]:
        return None
    n = len(stages)
    j = max(range(len(layers[-1])), key=lambda i: layers[-1][i][1] - layers[-1][i][0])
    eff = [None] * n
    eff[-1] = layers[-1][j][:2]
    for k in range(n - 1, 0, -1):
        eff[k - 1] = _reflect(eff[k], stages[k - 1].phi_next - stages[k - 1].phi)
    w = eff[-1][1] - eff[-1][0]
    return PathPlan(w, (eff[0],) + (None,) * (n - 1), tuple(eff))


def _relative_step(P: float, Q: float, m: int, alt: Interval, w: float):
    """Departures one relative bounce can give, every command w wide.

    Robots arrive with α in [α_lo, α_lo + m w], α_lo anywhere in [P, Q]; the stage must
    leave inside ``alt``. Yields (n, lo, hi, m'): with n rotations by θ_r (n = 1: u = α − θ_r
    > 0; n = 2: α − θ_r <= 0 and u = α + 2π − 2 θ_r, the rule's repeat), the lower ends
    [lo, hi] of the departure intervals [d, d + m' w] reachable, m' = m + n.
    """
    a, b = alt
    # n = 1: θ_r = α_lo − d in [w + MARGIN, π − MARGIN].
    lo, hi = max(a + MARGIN, P - math.pi + MARGIN), min(b - MARGIN - (m + 1) * w,
                                                        Q - w - MARGIN)
    if lo <= hi:
        yield 1, lo, hi, m + 1
    # n = 2: θ_r = (α_lo + 2π − d) / 2 <= π − MARGIN, and its interval's low end above
    # (α_hi + π) / 2 + MARGIN so that every robot turns exactly twice.
    lo, hi = max(a + MARGIN, P + 2 * MARGIN), min(b - MARGIN - (m + 2) * w,
                                                  math.pi - (m + 2) * w - 2 * MARGIN)
    if lo <= hi:
        yield 2, lo, hi, m + 2


def _relative_back(d: float, n: int, w: float) -> Interval:
    """The α_lo that lead to a departure lower end d with n rotations (see _relative_step)."""
    if n == 1:
        return d + w + MARGIN, d + math.pi - MARGIN
    return -math.inf, d - 2 * MARGIN


def _relative_command(alpha_lo: float, d: float, n: int, w: float) -> Interval:
    b = alpha_lo - d if n == 1 else 0.5 * (alpha_lo + 2 * math.pi - d)
    return b - w, b


def _relative_layers(stages, w: float):
    """Reachable lower ends d_k of the effective intervals [d_k, d_k + m_k w] when every
    command is w wide: per stage, labels (p, q, parent, c, m, n) with c the arrival shift
    into stage k, m_k the width multiple and n the rule's rotations at stage k."""
    layers = [[(a + MARGIN, b - MARGIN - w, -1, 0.0, 1, 0) for a, b in stages[0].alts
               if b - MARGIN - w >= a + MARGIN]]
    for k in range(1, len(stages)):
        nxt = []
        for i, (p, q, _, _, m, _) in enumerate(layers[-1]):
            c = stages[k - 1].shift(0.5 * (p + q + m * w))
            for alt in stages[k].alts:
                for n, x, y, m2 in _relative_step(p + c, q + c, m, alt, w):
                    nxt.append((x, y, i, c, m2, n))
        if not nxt:
            return None
        # containment pruning per width multiple (a narrower future is never worse)
        groups: dict = {}
        for t in nxt:
            groups.setdefault(t[4], []).append(t)
        layers.append([t for g in groups.values() for t in _prune(g)])
    return layers if layers[-1] else None


def _relative(stages, wmin: float, floor: float) -> PathPlan | None:
    n = len(stages)
    hi = min(max((b - a for a, b in st.alts), default=0.0) / (k + 1)
             for k, st in enumerate(stages))
    lo = max(wmin, 1e-9)
    if hi <= max(lo, floor) or _relative_layers(stages, lo) is None:
        return None
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if _relative_layers(stages, mid) is None:
            hi = mid
        else:
            lo = mid
    w = lo
    layers = _relative_layers(stages, w)
    idx = max(range(len(layers[-1])), key=lambda i: layers[-1][i][1] - layers[-1][i][0])
    d = [0.0] * n
    d[-1] = 0.5 * (layers[-1][idx][0] + layers[-1][idx][1])
    alpha = [0.0] * n
    label = [None] * n
    for k in range(n - 1, 0, -1):
        label[k] = layers[k][idx]
        _, _, par, c, _, rot = label[k]
        pp, qq = layers[k - 1][par][:2]
        x, y = _relative_back(d[k], rot, w)
        x, y = max(pp, x - c), min(qq, y - c)
        d[k - 1] = 0.5 * (x + y) if x <= y else min(max(x, pp), qq)
        alpha[k] = d[k - 1] + c
        idx = par
    commands = [(d[0], d[0] + w)]
    eff = [(d[0], d[0] + w)]
    for k in range(1, n):
        _, _, _, _, m, rot = label[k]
        commands.append(_relative_command(alpha[k], d[k], rot, w))
        eff.append((d[k], d[k] + m * w))
    return PathPlan(w, tuple(commands), tuple(eff))


#: Linear programmes a relative constant plan tries per path at most (homotopy classes times
#: the rotations per stage); beyond it, the widest classes without second turns only.
_MAX_COMBOS = 64


def _relative_constant(stages, wmin: float) -> PathPlan | None:
    """One θ_r interval [b − w, b] at every bounce and a launch w wide: max w by LP.

    For a choice of safe interval and of rotations (1, or 2: the rule's second turn) per
    stage, every departure's lower end d_k is affine in x = (d_0, b, w), and so are all the
    constraints (:func:`_relative_step`'s, with b common): one LP in three variables.
    """
    from scipy.optimize import linprog  # on use: `synth plan` starts without scipy

    n = len(stages)
    choices = [sorted(st.alts, key=lambda v: v[0] - v[1]) for st in stages]
    alt_combos = list(itertools.product(*choices)) if math.prod(map(len, choices)) <= 16 \
        else [tuple(c[0] for c in choices)]
    runs = []
    for combo in alt_combos:
        cs = [stages[i].shift(0.5 * (combo[i][0] + combo[i][1])) for i in range(n)]
        rot_opts = [(0,)]
        for k in range(1, n):
            a_lo, a_hi = combo[k - 1][0] + cs[k - 1], combo[k - 1][1] + cs[k - 1]
            opts = tuple(r for r, ok in ((1, combo[k][0] < a_hi), (2, combo[k][1] > a_lo))
                         if ok)
            rot_opts.append(opts)
        for rots in itertools.product(*rot_opts):
            runs.append((combo, cs, rots))
            if len(runs) >= _MAX_COMBOS:
                break
    best = None
    for combo, cs, rots in runs:
        # d_k = coef_k . x + off_k, with x = (d_0, b, w)
        coef, off, m = [np.array([1.0, 0.0, 0.0])], [0.0], [1]
        A, ub = [], []
        for k in range(1, n):
            a_coef, a_off = coef[-1], off[-1] + cs[k - 1]        # α_lo
            if rots[k] == 1:
                coef.append(a_coef + np.array([0.0, -1.0, 0.0]))
                off.append(a_off)
            else:
                coef.append(a_coef + np.array([0.0, -2.0, 0.0]))
                off.append(a_off + 2 * math.pi)
                # θ_r low end above (α_hi + π) / 2 + MARGIN: every robot turns twice
                A.append(a_coef + np.array([0.0, -2.0, 2.0 + m[-1]]))
                ub.append(-a_off - math.pi - 2 * MARGIN)
            m.append(m[-1] + rots[k])
        for k, (lo, hi) in enumerate(combo):
            A.append(-coef[k])                                   # d_k >= lo + MARGIN
            ub.append(off[k] - lo - MARGIN)
            A.append(coef[k] + np.array([0.0, 0.0, m[k]]))       # d_k + m_k w <= hi − MARGIN
            ub.append(hi - MARGIN - off[k])
        A.append(np.array([0.0, -1.0, 1.0]))                     # b − w >= MARGIN: θ_r > 0
        ub.append(-MARGIN)
        res = linprog([0.0, 0.0, -1.0], A_ub=np.array(A), b_ub=np.array(ub),
                      bounds=[(0.0, math.pi), (0.0, math.pi - MARGIN), (max(wmin, 0.0), math.pi)],
                      method="highs")
        if res.status != 0 or res.x[2] <= 0:
            continue
        x = np.asarray(res.x, dtype=float)
        w, b = float(x[2]), float(x[1])
        if best is not None and w <= best.value:
            continue
        d = [float(coef[k] @ x + off[k]) for k in range(n)]
        eff = tuple((d[k], d[k] + m[k] * w) for k in range(n))
        best = PathPlan(w, ((d[0], d[0] + w),) + ((b - w, b),) * (n - 1), eff)
    return best


def _monotonic(stages, wmin: float, *, first_sign: int | None = None,
               last_sign: int | None = None) -> PathPlan | None:
    """Max-min width over sign sequences: each departure keeps to one side of the vertical.

    ``first_sign``: the first stage is also entered with this x sign (a patrol's later
    laps), so its command must be kept for it; ``last_sign``: the last stage leaves with it.
    """
    n = len(stages)
    states = {first_sign: (math.inf, ())}
    final = None
    for k, st in enumerate(stages):
        nxt: dict = {}
        for s_in, (val, hist) in states.items():
            allowed = [(a + MARGIN, b - MARGIN) for a, b in st.alts if b - a > 2 * MARGIN]
            if s_in is not None:
                allowed = _meet(allowed, _kept(st.phi, s_in))
            if k < n - 1:
                outs = [(s, _meet(allowed, _out(st.phi, s))) for s in (-1, 1)]
            elif last_sign is not None:
                outs = [(None, _meet(allowed, _out(st.phi, last_sign)))]
            else:
                outs = [(None, allowed)]
            for s_out, ivs in outs:
                iv = _widest([v for v in ivs if v[1] - v[0] >= wmin])
                if iv is None:
                    continue
                cand = (min(val, iv[1] - iv[0]), hist + (iv,))
                if s_out is None:
                    if final is None or cand[0] > final[0]:
                        final = cand
                elif s_out not in nxt or cand[0] > nxt[s_out][0]:
                    nxt[s_out] = cand
        states = nxt
    if final is None:
        return None
    return PathPlan(final[0], final[1], final[1])


def _monotonic_constant(stages, wmin: float, *, first_sign: int | None = None,
                        last_sign: int | None = None) -> PathPlan | None:
    """One θ_m interval for the launch and every bounce (kept or mirrored per stage); the
    signs as in :func:`_monotonic` (with ``first_sign`` the first command must be kept, so
    that the launch and the later laps' bounce there leave alike)."""
    n = len(stages)
    states: dict = {first_sign: [(0.0, math.pi)]}
    final: list[Interval] = []
    for k, st in enumerate(stages):
        nxt: dict = {}
        for s_in, ivs in states.items():
            for s_out in ((None,) if k == n - 1 else (-1, 1)):
                cmds = []
                for a, b in st.alts:
                    if b - a <= 2 * MARGIN:
                        continue
                    target = [(a + MARGIN, b - MARGIN)]
                    sign = s_out if s_out is not None else last_sign
                    if sign is not None:
                        target = _meet(target, _out(st.phi, sign))
                    if s_in is None:
                        cmds += target
                    elif k == 0:
                        cmds += _meet(target, _kept(st.phi, s_in))
                    else:
                        cmds += _union(_meet(target, _kept(st.phi, s_in))
                                       + _meet(_mirror(target), _flipped(st.phi, s_in)))
                got = [v for v in _meet(ivs, cmds) if v[1] - v[0] >= wmin]
                if s_out is None:
                    final += got
                elif got:
                    nxt[s_out] = _prune(nxt.get(s_out, []) + got)
        states = nxt
    iv = _widest(final)
    if iv is None:
        return None
    eff = [iv]
    for k in range(1, n):
        p = stages[k - 1]
        eff.append(departure_interval("monotonic", stages[k].phi,
                                      (p.phi + eff[-1][0], p.phi + eff[-1][1]), iv))
    return PathPlan(iv[1] - iv[0], (iv,) * n, tuple(eff))


def evaluate_path(stages: list[PathStage], rule: str, objective: str, *,
                  min_width: float = 0.0, floor: float = 0.0) -> PathPlan | None:
    """The best commands along one path under ``rule``, or None when it has none.

    Parameters
    ----------
    stages : list of PathStage
    rule : {"fixed", "monotonic", "relative", "specular"}
    objective : {"fewest", "widest", "constant"}
        ``fewest`` and ``widest`` both maximise the narrowest command along the path.
    min_width : float
        Narrowest command allowed, radians.
    floor : float
        Skip the path (None) unless it can beat this value (an upper bound prunes it).

    Examples
    --------
    A right-angle corner of a square, floor (tangent 0) to right wall (tangent π/2), safe
    headings (0, π/4) on the floor and (0, π) on the wall, then back to the floor:

    >>> st = [PathStage(((0.0, 0.785),), 0.0, 0.5 * math.pi),
    ...       PathStage(((0.0, 3.14),), 0.5 * math.pi, math.pi)]
    >>> p = evaluate_path(st, "specular", "widest")
    >>> round(p.value, 3), p.commands[1]
    (0.785, None)
    """
    if objective == "constant":
        run = {"fixed": lambda: _fixed(stages, min_width, True),
               "specular": lambda: _specular(stages, min_width),
               "relative": lambda: _relative_constant(stages, min_width),
               "monotonic": lambda: _monotonic_constant(stages, min_width)}
    else:
        run = {"fixed": lambda: _fixed(stages, min_width, False),
               "specular": lambda: _specular(stages, min_width),
               "relative": lambda: _relative(stages, min_width, floor),
               "monotonic": lambda: _monotonic(stages, min_width)}
    bound = min(max((b - a for a, b in st.alts), default=0.0) for st in stages)
    if bound <= floor + _TIE:
        return None
    return run[rule]()


# --------------------------------------------------------------------------- the query
def _angles(part: Partition) -> np.ndarray:
    d = part.seg_end - part.seg_start
    return np.arctan2(d[:, 1], d[:, 0])


def rows_graph(G: nx.DiGraph, start, goal, *, min_width: float = 0.0,
               min_incidence: float = 0.0):
    """The safe arcs of a query as a plain DiGraph, and the tangent angle of every node.

    Parameters
    ----------
    G : networkx.DiGraph
        A bounce graph.
    start, goal
        Boundary sets (:func:`synth.sets.resolve_set`).
    min_width, min_incidence : float
        Intervals are cut to [A, π − A] and those narrower than W dropped (radians).

    Returns
    -------
    (H, angle_of, S, T)
        ``H`` has the segments as nodes plus S = m and G = m + 1 (m segments), and an
        ``alts`` list of (lo, hi) per arc (graph arcs and the query's first and last stages);
        ``angle_of(node)`` is the global angle of the node's tangent; ``S``, ``T`` are the
        resolved sets.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> H, angle_of, S, T = rows_graph(bounce_graph(load_environment("square")), 0, 1)
    >>> [round(x, 4) for x in H[4][5]["alts"][0]], round(angle_of(5), 4)
    ([0.0, 0.7854], 1.5708)
    """
    part: Partition = G.graph["partition"]
    S = resolve_set(part, start, "start")
    T = resolve_set(part, goal, "goal")
    table = arc_table(G)
    m = table.m
    rows = [(int(u), int(v), float(lo), float(hi)) for u, v, lo, hi in
            zip(table.u, table.v, table.lo, table.hi, strict=True)]
    rows += [(int(u), int(v), float(lo), float(hi))
             for u, v, lo, hi in query_rows(G, part, S, T)]
    H = nx.DiGraph()
    H.add_nodes_from([m, m + 1])
    for u, v, lo, hi in rows:
        lo, hi = max(lo, min_incidence), min(hi, math.pi - min_incidence)
        if hi - lo < max(min_width, 0.0) or hi <= lo:
            continue
        if H.has_edge(u, v):
            H[u][v]["alts"].append((lo, hi))
        else:
            H.add_edge(u, v, alts=[(lo, hi)])
    ang = _angles(part)

    def angle_of(node: int) -> float:
        seg = S.segments[0] if node == m else T.segments[0] if node == m + 1 else node
        return float(ang[seg])

    return H, angle_of, S, T


def path_stages(H: nx.DiGraph, path, angle_of) -> list[PathStage]:
    """The :class:`PathStage` list of a node path of the rows graph."""
    return [PathStage(tuple(H[u][v]["alts"]), angle_of(u), angle_of(v))
            for u, v in zip(path[:-1], path[1:], strict=True)]


def _paths(H, src, dst, k: int, limit: int, out: dict) -> Iterator[list]:
    """Simple paths src -> dst, fewest arcs first, at most k arcs and ``limit`` paths;
    ``out["complete"]`` says whether every such path was produced."""
    out["complete"], out["count"] = True, 0
    try:
        for path in nx.shortest_simple_paths(H, src, dst):
            if len(path) - 1 > k:
                return
            if out["count"] >= limit:
                out["complete"] = False
                return
            out["count"] += 1
            yield path
    except nx.NetworkXNoPath:
        return


#: Interval labels a walk search keeps at most before it reports a budget limit.
MAX_LABELS = 200_000


def _label_walk(H, src: int, dst: int, k: int, step, objective: str, wmin: float,
                max_labels: int):
    """Best walk src -> dst of at most k arcs over interval labels (node, key, interval).

    ``step(u, key, iv, v, alts)`` yields ``(key', iv')``: the label after arc u -> v (at
    ``dst``, the interval whose width is the objective). Widths only shrink along a walk, so
    a label contained in an earlier one at the same (node, key) is dropped (it has no more
    bounces left and no wider future), and so is any label no wider than the best plan
    found. Returns ``(walk or None, complete)``.
    """
    labels = [(src, None, 0.0, math.pi, -1)]
    seen: dict = {}
    frontier = [0]
    best = None          # (width, layer, parent label)
    complete = True
    for layer in range(1, k + 1):
        nxt = []
        for li in frontier:
            u, key, lo, hi, _ = labels[li]
            for v in H.successors(u):
                for nkey, (a, b) in step(u, key, (lo, hi), v, H[u][v]["alts"]):
                    w = b - a
                    if w <= 0 or w < wmin or (best is not None and w <= best[0] + _TIE):
                        continue
                    if v == dst:
                        best = (w, layer, li)
                        continue
                    have = seen.setdefault((v, nkey), [])
                    if any(x <= a and b <= y for x, y in have):
                        continue
                    have.append((a, b))
                    labels.append((v, nkey, a, b, li))
                    nxt.append(len(labels) - 1)
            if len(labels) > max_labels:
                complete = False
                break
        if not complete or (objective == "fewest" and best is not None):
            break
        frontier = nxt
        if not frontier:
            break
    if best is None:
        return None, complete
    walk, li = [dst], best[2]
    while li >= 0:
        walk.append(labels[li][0])
        li = labels[li][4]
    return walk[::-1], complete


def _walk_specular(H, src, dst, k, angle_of, objective, wmin, max_labels):
    def step(u, key, iv, v, alts):
        psi = angle_of(v) - angle_of(u)
        for a, b in alts:
            x, y = max(iv[0], a + MARGIN), min(iv[1], b - MARGIN)
            if y > x:
                yield None, ((x, y) if v == dst else _reflect((x, y), psi))

    return _label_walk(H, src, dst, k, step, objective, wmin, max_labels)


def _walk_monotonic_constant(H, src, dst, k, angle_of, objective, wmin, max_labels):
    cache: dict = {}

    def commands(u, s_in, s_out, alt):
        """Command intervals at u (entered with x sign s_in) that leave inside ``alt`` with
        x sign s_out (None: any), kept or mirrored by the rule."""
        key = (u, s_in, s_out, alt)
        if key not in cache:
            phi = angle_of(u)
            target = [(alt[0] + MARGIN, alt[1] - MARGIN)] if alt[1] - alt[0] > 2 * MARGIN else []
            if s_out is not None:
                target = _meet(target, _out(phi, s_out))
            if s_in is None:
                cache[key] = target
            else:
                cache[key] = _union(_meet(target, _kept(phi, s_in))
                                    + _meet(_mirror(target), _flipped(phi, s_in)))
        return cache[key]

    def step(u, s_in, iv, v, alts):
        for s_out in ((None,) if v == dst else (-1, 1)):
            for alt in alts:
                for c in _meet([iv], commands(u, s_in, s_out, tuple(alt))):
                    yield s_out, c

    return _label_walk(H, src, dst, k, step, objective, wmin, max_labels)


def _walk_monotonic(H, src, dst, k, angle_of, objective, wmin):
    """Widest (max-min) or fewest walk over (segment, entering x sign) states: the
    bottleneck recursion by number of stages, exact over walks of at most k stages."""
    cache: dict = {}

    def width(u, s_in, v, s_out):
        key = (u, s_in, v, s_out)
        if key not in cache:
            phi = angle_of(u)
            allowed = [(a + MARGIN, b - MARGIN) for a, b in H[u][v]["alts"]
                       if b - a > 2 * MARGIN]
            if s_in is not None:
                allowed = _meet(allowed, _kept(phi, s_in))
            if s_out is not None:
                allowed = _meet(allowed, _out(phi, s_out))
            iv = _widest(allowed)
            cache[key] = 0.0 if iv is None else iv[1] - iv[0]
        return cache[key]

    layers = [{(src, None): (math.inf, None)}]
    finals = []           # (value, layer, state)
    for layer in range(1, k + 1):
        new: dict = {}
        for (u, s), (val, _) in layers[-1].items():
            for v in H.successors(u):
                for s_out in ((None,) if v == dst else (-1, 1)):
                    w = width(u, s, v, s_out)
                    y = min(val, w)
                    if w <= 0 or y < wmin:
                        continue
                    if v == dst:
                        finals.append((y, layer, (u, s)))
                    elif (v, s_out) not in new or y > new[(v, s_out)][0]:
                        new[(v, s_out)] = (y, (u, s))
        layers.append(new)
        if (objective == "fewest" and finals) or not new:
            break
    if not finals:
        return None, True
    if objective == "fewest":
        top = min(f[1] for f in finals)
        finals = [f for f in finals if f[1] == top]
    best_val = max(f[0] for f in finals)
    y, layer, state = min((f for f in finals if f[0] >= best_val - _TIE), key=lambda f: f[1])
    walk = [dst]
    for L in range(layer - 1, -1, -1):
        walk.append(state[0])
        state = layers[L][state][1]
    return walk[::-1], True


def search_paths(H: nx.DiGraph, src: int, dst: int, angle_of, rule: str, objective: str, *,
                 max_bounces: int, max_candidates: int, min_width: float = 0.0):
    """The best :class:`PathPlan` over the candidate paths of a rows graph.

    Returns ``(best, path, info)``: the best plan (None when none), its node path, and
    ``info`` with ``count`` (paths examined) and ``complete`` (every simple path of at most
    ``max_bounces`` arcs examined, or, for ``fewest``, every one of the fewest length).
    Ties (within 1e-9 rad) go to the path found first, i.e. the one with fewer stages.
    """
    info: dict = {}
    best, best_path = None, None
    for path in _paths(H, src, dst, max_bounces, max_candidates, info):
        if objective == "fewest" and best is not None and len(path) > len(best_path):
            info["complete"] = True  # every path of the fewest length was examined
            break
        floor = best.value + _TIE if best is not None else -math.inf
        got = evaluate_path(path_stages(H, path, angle_of), rule, objective,
                            min_width=min_width, floor=floor)
        if got is not None and (best is None or got.value > best.value + _TIE):
            best, best_path = got, path
    return best, best_path, info


def _relative_reach(H, src, dst, k, angle_of, w, max_labels):
    """Walks under the relative rule with every command ``w`` wide: per layer L (stages so
    far), labels (node, P, Q, parent, m): [P, Q] the reachable lower ends of the arrival
    angle interval [α_lo, α_lo + m w] at the node. Returns (labels by layer, the first layer
    whose label reaches ``dst`` with its parent, complete)."""
    layers = [[(src, 0.0, 0.0, -1, 0)]]
    complete = True
    total = 0
    for layer in range(1, k + 1):
        nxt: dict = {}
        for li, (u, P, Q, _, m) in enumerate(layers[-1]):
            for v in H.successors(u):
                for alt in H[u][v]["alts"]:
                    if layer == 1:             # the launch: a fixed heading interval
                        a, b = alt
                        steps = [(0, a + MARGIN, b - MARGIN - w, 1)]
                    else:
                        steps = _relative_step(P, Q, m, alt, w)
                    for _, lo, hi, m2 in steps:
                        if lo > hi:
                            continue
                        if v == dst:
                            return layers, (layer, li), complete
                        c = PathStage((), angle_of(u), angle_of(v)).shift(
                            0.5 * (lo + hi + m2 * w))
                        nxt.setdefault((v, m2), []).append((lo + c, hi + c, li))
        if not nxt:
            break
        new = []
        for (v, m2), items in nxt.items():
            new += [(v, x, y, li, m2) for x, y, li in _prune(items)]
        total += len(new)
        if total > max_labels:
            complete = False
            break
        layers.append(new)
    return layers, None, complete


def _walk_relative(H, src, dst, k, angle_of, objective, wmin, max_labels):
    """Relative fewest/widest over walks: the widest common command width w by bisection on
    reachability (:func:`_relative_reach`, monotone in w), fewest stages first for
    ``fewest``; the walk of the last feasible w."""
    lo = max(wmin, 1e-9)
    layers, hit, complete = _relative_reach(H, src, dst, k, angle_of, lo, max_labels)
    if hit is None:
        return None, complete
    kk = hit[0] if objective == "fewest" else k
    hi = math.pi
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        _, h, ok = _relative_reach(H, src, dst, kk, angle_of, mid, max_labels)
        complete &= ok
        if h is None:
            hi = mid
        else:
            lo = mid
    layers, hit, ok = _relative_reach(H, src, dst, kk, angle_of, lo, max_labels)
    walk, li = [dst], hit[1]
    for layer in range(hit[0] - 1, -1, -1):
        walk.append(layers[layer][li][0])
        li = layers[layer][li][3]
    return walk[::-1], complete and ok


def search_walks(H: nx.DiGraph, src: int, dst: int, angle_of, rule: str, objective: str, *,
                 max_bounces: int, min_width: float = 0.0, max_labels: int = MAX_LABELS):
    """The best :class:`PathPlan` over every walk of at most ``max_bounces`` arcs (graph
    searches, not candidate paths): every rule and objective but relative constant.

    ``monotonic`` fewest/widest: the bottleneck recursion over (segment, entering x sign);
    ``monotonic`` constant and ``specular``: interval labels with dominance
    (:func:`_label_walk`); ``relative``: bisection on reachability (:func:`_walk_relative`).
    The walk found is then evaluated by :func:`evaluate_path`, which gives its commands.
    Returns ``(best, walk, info)`` as :func:`search_paths`; ``info["complete"]`` is False
    when ``max_labels`` stopped the label search.
    """
    args = (H, src, dst, max_bounces, angle_of, objective, min_width)
    if rule == "specular":
        walk, complete = _walk_specular(*args, max_labels)
    elif rule == "relative" and objective != "constant":
        walk, complete = _walk_relative(*args, max_labels)
    elif rule == "monotonic" and objective == "constant":
        walk, complete = _walk_monotonic_constant(*args, max_labels)
    elif rule == "monotonic":
        walk, complete = _walk_monotonic(*args)
    else:
        raise InvalidQueryError(f"search_walks: no walk search for the {rule} rule")
    info = {"complete": complete, "count": 0}
    if walk is None:
        return None, None, info
    best = evaluate_path(path_stages(H, walk, angle_of), rule, objective, min_width=min_width)
    if best is None:  # the two computations disagree: say so rather than answer "none"
        log.error("%s %s: the walk %s found has no commands", rule, objective, walk)
        info["complete"] = False
    return best, walk, info


def plan_rule_navigation(G: nx.DiGraph, start, goal, *, rule: str = "fixed",
                         objective: str = "fewest", max_bounces: int = 10,
                         min_width: float = 0.0, min_incidence: float = MIN_INCIDENCE,
                         max_candidates: int = DEFAULT_MAX_CANDIDATES) -> Plan:
    """The best guaranteed plan from ``start`` to ``goal`` for robots following ``rule``.

    Parameters
    ----------
    G : networkx.DiGraph
        A bounce graph (:func:`synth.graph.bounce_graph`); read, never copied.
    start, goal
        Boundary sets, as :func:`synth.navigate.plan_navigation` takes them.
    rule : {"fixed", "monotonic", "relative", "specular"}
        The bounce rule (DESIGN §1). ``fixed`` is :func:`synth.navigate.plan_navigation`.
    objective : {"fewest", "widest", "constant"}
        Fewest stages (ties: wider), widest narrowest command (ties: fewer stages), or one
        rule parameter interval for every bounce (monotonic: for the launch too; relative:
        the launch is its own interval; specular: the same as ``widest``).
    max_bounces : int
        Longest plan, in stages.
    min_width : float
        Narrowest command allowed, radians.
    min_incidence : float
        No effective heading within this many radians of its wall (default
        :data:`synth.tolerance.MIN_INCIDENCE`, every planner's grazing margin).
    max_candidates : int
        Candidate paths examined at most, relative constant plans only (see the module
        docstring).

    Returns
    -------
    Plan
        ``extra["rule"]`` holds the rule and the per-stage commands; the stage actions are
        the headings the robots may leave with. Status ``optimal`` (every candidate path
        examined), ``feasible`` (budget reached), ``infeasible`` or ``limit`` (no plan among
        the candidates examined); ``solver_error`` if the certificate failed.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> G = bounce_graph(load_environment("two_rooms"))
    >>> p = plan_rule_navigation(G, 0, 16, rule="specular")
    >>> p.status, p.rule, p.certified, p.path, p.rule_commands[1:]
    ('optimal', 'specular', True, (0, 17, 6, 16), (None, None))
    """
    t0 = time.perf_counter()
    if rule not in RULE_KINDS:
        raise InvalidQueryError(f"rule {rule!r} is not one of {', '.join(RULE_KINDS)}")
    if rule == "fixed":
        return plan_navigation(G, start, goal, objective=objective, max_bounces=max_bounces,
                               min_width=min_width, min_incidence=min_incidence)
    if objective not in RULE_OBJECTIVES:
        raise InvalidQueryError(f"objective {objective!r} is not one of "
                                f"{', '.join(RULE_OBJECTIVES)} for the {rule} rule")
    check_options(max_bounces, min_width)
    if not (isinstance(min_incidence, (int, float)) and 0.0 <= min_incidence < 0.5 * math.pi):
        raise InvalidQueryError(f"min_incidence must be in [0, pi/2) radians, got "
                                f"{min_incidence!r}")
    if not isinstance(max_candidates, (int, np.integer)) or max_candidates < 1:
        raise InvalidQueryError(f"max_candidates must be a positive integer, got "
                                f"{max_candidates!r}")
    part: Partition = G.graph["partition"]
    H, angle_of, S, T = rows_graph(G, start, goal, min_width=min_width,
                                   min_incidence=min_incidence)
    SN, GN = part.n_segments, part.n_segments + 1
    t1 = time.perf_counter()
    if rule == "relative" and objective == "constant":
        best, best_path, info = search_paths(H, SN, GN, angle_of, rule, objective,
                                             max_bounces=int(max_bounces),
                                             max_candidates=int(max_candidates),
                                             min_width=min_width)
    else:
        best, best_path, info = search_walks(H, SN, GN, angle_of, rule, objective,
                                             max_bounces=int(max_bounces),
                                             min_width=min_width)
    t2 = time.perf_counter()
    common = dict(environment=part.env, start=S.record, goal=T.record,
                  constant=objective == "constant", objective=objective,
                  max_bounces=int(max_bounces), min_width=float(min_width),
                  candidates=int(info.get("count", 0)))
    if best is None:
        status = Status.INFEASIBLE if info.get("complete", True) else Status.LIMIT
        reason = (f"no strategy under the {rule} rule within {max_bounces} bounces"
                  + ("" if info.get("complete", True) else
                     f" among the first {info['count']} candidate paths"))
        return Plan(stages=(), value=None, status=status, reason=reason, certified=False,
                    timings=timings(prepare=t1 - t0, search=t2 - t1, certify=0.0,
                                    total=time.perf_counter() - t0),
                    extra={"rule": {"name": rule}}, **common)
    stages = tuple(query_stage(part, S, T, u, v, iv, SN, GN) for (u, v), iv in
                   zip(itertools.pairwise(best_path), best.effective, strict=True))
    value = float(len(stages)) if objective == "fewest" else float(best.value)
    extra = {"rule": {"name": rule, "commands": [None if c is None else [float(c[0]),
                                                                         float(c[1])]
                                                 for c in best.commands]}}
    status = Status.OPTIMAL if info.get("complete", True) else Status.FEASIBLE
    reason = "" if status == Status.OPTIMAL else (
        f"best of the first {info['count']} candidate paths (raise max_candidates)")
    plan = Plan(stages=stages, value=value, status=status, reason=reason, extra=extra,
                **common)
    failures = certify_plan(plan)
    t3 = time.perf_counter()
    times = timings(prepare=t1 - t0, search=t2 - t1, certify=t3 - t2, total=t3 - t0)
    if failures:
        log.error("%s plan %s -> %s failed its certificate: %s", rule, S.record.segments,
                  T.record.segments, "; ".join(failures))
        return Plan(stages=stages, value=value, status=Status.SOLVER_ERROR,
                    reason="certificate failed: " + "; ".join(failures), extra=extra,
                    timings=times, **common)
    return Plan(stages=stages, value=value, status=status, reason=reason, certified=True,
                extra=extra, timings=times, **common)


# --------------------------------------------------------------------------- patrols


def _lap_closing_specular(stages, wmin: float) -> PathPlan | None:
    """Widest launch E at the cycle's first segment whose laps stay safe for ever.

    One lap maps a departure e at the first segment to T(e) = ±e + C (a composition of
    reflections). With an odd number of stages T is itself a reflection, an involution, so
    the departures of every lap lie in E ∪ T(E): E must lie in F ∩ T(F), F the launches
    whose first lap is safe. With an even number T is a shift by C and only C = 0 (in the
    float arithmetic the certificate repeats) leaves a set invariant.
    """
    n = len(stages)
    psi = [st.phi_next - st.phi for st in stages]
    # F: every final interval of the layered intersection, mapped back to the launch frame.
    layers = [[(a + MARGIN, b - MARGIN, -1) for a, b in stages[0].alts if b - a > 2 * MARGIN]]
    for k in range(1, n):
        nxt = []
        for i, (lo, hi, _) in enumerate(layers[-1]):
            d_lo, d_hi = _reflect((lo, hi), psi[k - 1])
            for a, b in stages[k].alts:
                x, y = max(d_lo, a + MARGIN), min(d_hi, b - MARGIN)
                if y > x:
                    nxt.append((x, y, i))
        if not nxt:
            return None
        layers.append(nxt)
    F = []
    for lo, hi, _ in layers[-1]:
        iv = (lo, hi)
        for k in range(n - 1, 0, -1):  # back to the launch frame (each map is its own inverse)
            iv = _reflect(iv, psi[k - 1])
        F.append(iv)

    def lap(iv):
        for k in range(n):
            iv = _reflect(iv, psi[k])
        return iv

    if n % 2 == 1:
        cand = _meet(F, [lap(v) for v in F])
    else:
        cand = [v for v in F if abs(lap(v)[0] - v[0]) <= LAP_TOL]
    iv = _widest([v for v in cand if v[1] - v[0] >= max(wmin, 1e-12)])
    if iv is None:
        return None
    eff = [iv]
    for k in range(1, n):
        eff.append(_reflect(eff[-1], psi[k - 1]))
    return PathPlan(iv[1] - iv[0], (iv,) + (None,) * (n - 1), tuple(eff))


def _lap_closing_monotonic(stages, wmin: float, constant: bool) -> PathPlan | None:
    """Monotonic patrol: the x sign entering the first segment is fixed and the last stage
    must leave with it, so every lap repeats the first (commands kept, or mirrored under
    ``constant``); the launch is the first segment's command."""
    best = None
    for s0 in (-1, 1):
        got = (_monotonic_constant if constant else _monotonic)(
            stages, wmin, first_sign=s0, last_sign=s0)
        if got is not None and (best is None or got.value > best.value):
            best = got
    return best


def plan_rule_patrol(G: nx.DiGraph, query: PatrolQuery, *, rule: str = "fixed") -> Plan:
    """A patrol (kind ``patrol`` plan) for robots following ``rule``: the widest commands
    whose heading sets repeat lap after lap, over the request's candidate cycles.

    Every stage starts from a whole segment, so a lap is safe wherever the robot is on its
    segments; what must repeat is the set of headings. Per rule:

    - ``specular``: the lap map is ±e + C; odd cycles repeat every two laps (the launch must
      lie in F ∩ T(F)), even ones only when C = 0.
    - ``monotonic``: the x sign entering the first segment is the one the last stage leaves
      with, so every lap is the first again.
    - ``relative``: every bounce widens the heading set by the command's width, so no set of
      positive width repeats: no patrol exists (reported as infeasible, not searched).
    - ``fixed``: :func:`synth.patrol.plan_patrol` (limit cycles, contraction budget).

    Parameters
    ----------
    G : networkx.DiGraph
        A bounce graph.
    query : PatrolQuery
        The request; other rules than fixed take objective ``width`` (``rho`` and the
        contraction objectives are the fixed planner's), ``constant``, ``margin``, ``cap``
        and the bounce bounds.
    rule : {"fixed", "monotonic", "relative", "specular"}

    Returns
    -------
    Plan
        ``extra["rule"]["commands"]``: the launch on the first segment (monotonic: also the
        parameter at every later bounce there), then per stage; certified by
        :func:`synth.certify.certify_plan`, which follows the laps until the heading sets
        repeat.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> from synth.patrol import PatrolQuery
    >>> G = bounce_graph(load_environment("square"))
    >>> p = plan_rule_patrol(G, PatrolQuery(edges=(0, 1, 2, 3)), rule="monotonic")
    >>> p.kind, p.status, p.certified, p.path
    ('patrol', 'optimal', True, (0, 1, 2, 3, 0))
    >>> plan_rule_patrol(G, PatrolQuery(edges=(0, 1, 2, 3)), rule="relative").status
    'infeasible'
    """
    from synth.patrol import plan_patrol  # the patrol stages (cvxpy), on use
    from synth.patrol_query import PatrolQuery, candidate_cycles

    t0 = time.perf_counter()
    if rule not in RULE_KINDS:
        raise InvalidQueryError(f"rule {rule!r} is not one of {', '.join(RULE_KINDS)}")
    if not isinstance(query, PatrolQuery):
        raise InvalidQueryError("plan_rule_patrol takes a PatrolQuery")
    if rule == "fixed":
        return plan_patrol(G, query).to_plan()
    if query.objective != "width":
        raise InvalidQueryError(f"patrol objective {query.objective!r}: the {rule} rule takes "
                                "width only (contraction objectives are the fixed rule's)")
    part: Partition = G.graph["partition"]
    ang = _angles(part)
    cands = candidate_cycles(G, query)
    best, best_cycle = None, None
    reason = cands.reason
    if rule == "relative":
        cycles = ()
        reason = ("no strategy: under the relative rule every bounce widens the set of "
                  "headings by the command's width, so no heading interval of positive "
                  "width repeats lap after lap")
    else:
        cycles = cands.cycles
    a = float(query.margin)
    for cyc in cycles:
        stages = []
        for u, v in zip(cyc, cyc[1:] + cyc[:1], strict=True):
            alts = tuple((max(lo, a), min(hi, math.pi - a)) for lo, hi in G[u][v][INTERVALS]
                         if min(hi, math.pi - a) > max(lo, a))
            stages.append(PathStage(alts, float(ang[u]), float(ang[v])))
        if any(not st.alts for st in stages):
            continue
        got = (_lap_closing_specular(stages, 0.0) if rule == "specular"
               else _lap_closing_monotonic(stages, 0.0, bool(query.constant)))
        if got is not None and (best is None or got.value > best.value + _TIE):
            best, best_cycle = got, cyc
    t1 = time.perf_counter()
    extra: dict = {"request": {"edges" if not query.by_segment else "segments":
                               list(query.sequence), "min_bounces": query.min_bounces,
                               "max_bounces": query.max_bounces},
                   "rule": {"name": rule}}
    common = dict(environment=part.env, constant=bool(query.constant), objective="width",
                  max_bounces=int(query.max_bounces or 0), candidates=len(cycles),
                  kind="patrol")
    if best is None:
        status = Status.LIMIT if cands.truncated and rule != "relative" else Status.INFEASIBLE
        if not reason:
            reason = (f"no strategy: no heading interval repeats under the {rule} rule on "
                      f"the {len(cycles)} candidate cycle(s)")
        return Plan(start=None, goal=None, stages=(), value=None, status=status,
                    reason=reason, extra=extra,
                    timings=timings(search=t1 - t0, total=time.perf_counter() - t0), **common)

    def ends(s):
        return tuple(map(float, part.seg_start[s])), tuple(map(float, part.seg_end[s]))

    cyc = best_cycle
    start, goal = cycle_ends(part, cyc[0])   # from the whole segment (less D at a clearance)
    stages = tuple(Stage((int(u),), (int(v),), ends(u), ends(v), (float(e[0]), float(e[1])))
                   for (u, v), e in zip(zip(cyc, cyc[1:] + cyc[:1], strict=True),
                                        best.effective, strict=True))
    extra["rule"]["commands"] = [None if c is None else [float(c[0]), float(c[1])]
                                 for c in best.commands]
    # What repeats is the set of headings leaving the first segment (no limit cycle of
    # positions is claimed: every stage is safe from its whole segment).
    first = [best.effective[0]]
    if rule == "specular":  # an odd lap reflects the set: it comes back every second lap
        again = _reflect(best.effective[-1], float(ang[cyc[0]] - ang[cyc[-1]]))
        if max(abs(again[0] - first[0][0]), abs(again[1] - first[0][1])) > LAP_TOL:
            first.append(again)
    extra["cycle"] = {"kind": "heading-invariant", "segments": [int(c) for c in cyc],
                      "period_laps": len(first),
                      "first_segment_headings": [[float(a), float(b)] for a, b in first]}
    status = Status.FEASIBLE if cands.truncated else Status.OPTIMAL
    plan = Plan(start=start, goal=goal, stages=stages, value=float(best.value),
                status=status, reason="" if status == Status.OPTIMAL else
                f"best of the first {len(cycles)} candidate cycles", extra=extra, **common)
    failures = certify_plan(plan)
    t2 = time.perf_counter()
    times = timings(search=t1 - t0, certify=t2 - t1, total=t2 - t0)
    if failures:
        return replace(plan, status=Status.SOLVER_ERROR,
                       reason="certificate failed: " + "; ".join(failures), timings=times)
    return replace(plan, certified=True, timings=times)
