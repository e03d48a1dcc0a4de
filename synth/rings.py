"""Rings as given, made valid: cleaning, simplicity, the user's edge numbering, feature sizes.

The checks :class:`synth.environment.Environment` runs once on every ring it is given: repeated
vertices merged (the user's indices kept), self-crossings explained, the user's edge numbering
(:class:`EdgeNumbering`: edge ``eK`` runs from input vertex ``K`` to ``K + 1`` of the ring as
written), and features smaller than the tolerance policy resolves refused in the user's
numbering (:func:`check_features`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LinearRing, Polygon
from shapely.validation import explain_validity

from synth.errors import InvalidEnvironmentError, ModelFileError
from synth.geometry import orient
from synth.tolerance import Tolerances

__all__ = ["EdgeNumbering", "MAX_COORDINATE", "signed_area", "clean_ring", "clean_ring_indexed",
           "user_edge_ids", "fmt_point", "ring_name", "check_simple", "check_features",
           "check_numbering"]

#: Largest coordinate magnitude accepted: the geometry squares coordinate differences.
MAX_COORDINATE = 1e150


def signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def fmt_point(p) -> str:
    return f"({p[0]:.6g}, {p[1]:.6g})"


def clean_ring(coords, what: str) -> np.ndarray:
    """Finite float array, closing vertex and consecutive repeats merged, >= 3 vertices."""
    return clean_ring_indexed(coords, what)[0]


def clean_ring_indexed(coords, what: str) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`_clean_ring`, per kept vertex its index in the ring as given, and the number of
    vertices as given without the closing repeats of the first vertex."""
    try:
        ring = np.array(coords, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidEnvironmentError(f"{what}: coordinates are not numbers ({exc})") from None
    if ring.ndim != 2 or ring.shape[1] != 2:
        raise InvalidEnvironmentError(f"{what}: expected a list of [x, y] pairs")
    bad = ~np.isfinite(ring).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise InvalidEnvironmentError(f"{what}: vertex {k} is not finite: {ring[k].tolist()}")
    big = np.abs(ring).max(axis=1) > MAX_COORDINATE
    if big.any():
        k = int(np.argmax(big))
        raise InvalidEnvironmentError(
            f"{what}: vertex {k} {ring[k].tolist()} is too large: synth squares coordinates, "
            f"keep them below {MAX_COORDINATE:g} in magnitude (rescale the model)")
    keep = [0]
    for k in range(1, len(ring)):
        if not np.array_equal(ring[k], ring[keep[-1]]):
            keep.append(k)
    n_given = len(ring)
    ring = ring[keep]
    while len(ring) > 1 and np.array_equal(ring[0], ring[-1]):
        n_given = keep[len(ring) - 1]
        ring = ring[:-1]
    distinct = len(np.unique(ring, axis=0))
    if distinct < 3:
        raise InvalidEnvironmentError(
            f"{what}: needs at least 3 distinct vertices, has {distinct}"
        )
    return ring, np.asarray(keep[: len(ring)], dtype=np.int64), int(n_given)


def user_edge_ids(keep: np.ndarray, n_given: int, flipped: bool) -> np.ndarray:
    """The ring's user edge ids (local to the ring) in synth's stored order.

    ``keep`` is :func:`clean_ring_indexed`'s, in the order given (before any flip).

    In the order given, kept vertex ``j`` starts a run of equal input vertices; the real edge
    leaving it is the user's edge from the run's last vertex, ``keep[j + 1] - 1`` (the ring's
    last edge is ``n_given - 1``). A re-oriented ring stores its given edge ``n - 1 - i`` as
    edge ``i`` (reversed, first input vertex kept first).
    """
    given_order = np.append(keep[1:] - 1, n_given - 1)
    if not flipped:
        return given_order
    n = len(given_order)
    return given_order[(n - 1 - np.arange(n)) % n]


@dataclass(frozen=True)
class EdgeNumbering:
    """The user's edge ids of an environment's internal edges (see the module docstring).

    Attributes
    ----------
    ids : tuple of int
        ``ids[k]`` is the user's id of internal edge ``k``.
    reversed : tuple of bool
        Per ring (outer first): whether synth stores the ring reversed (given clockwise for
        the outer ring, counter-clockwise for a hole).
    counts : tuple of int
        Per ring: how many user edge ids it has (its input vertices without the closing
        repeat); ids that no internal edge has are zero-length edges between repeated
        vertices, which synth merged.

    Examples
    --------
    >>> from synth.environment import Environment
    >>> env = Environment([[0, 0], [0, 3], [4, 3], [4, 0]])   # clockwise: stored reversed
    >>> env.numbering.reversed, env.numbering.ids
    ((True,), (3, 2, 1, 0))
    >>> env.edge_of_user(0), env.edge_start[env.edge_of_user(0)].tolist()
    (3, [0.0, 3.0])
    """

    ids: tuple[int, ...]
    reversed: tuple[bool, ...]
    counts: tuple[int, ...]

    @property
    def identity(self) -> bool:
        """True when the user's ids are the internal ones (no re-orientation, no merge)."""
        return (not any(self.reversed) and sum(self.counts) == len(self.ids)
                and self.ids == tuple(range(len(self.ids))))

    @property
    def n_user(self) -> int:
        """Number of user edge ids (zero-length ones included)."""
        return int(sum(self.counts))

    def to_dict(self) -> dict:
        return {"edge_ids": list(self.ids), "reversed": list(self.reversed),
                "counts": list(self.counts)}

    @classmethod
    def from_dict(cls, d, where: str = "model") -> EdgeNumbering:
        """Read ``{"edge_ids", "reversed", "counts"}`` (raises ModelFileError)."""
        try:
            ids = tuple(int(x) for x in d["edge_ids"])
            rev = tuple(bool(x) for x in d["reversed"])
            counts = tuple(int(x) for x in d["counts"])
        except (KeyError, TypeError, ValueError):
            raise ModelFileError(f"{where}: 'numbering' needs integer lists 'edge_ids', "
                                 "'counts' and a boolean list 'reversed'") from None
        return cls(ids, rev, counts)



def _all_collinear(ring: np.ndarray) -> bool:
    """True when every vertex lies on one line (decided exactly with orient)."""
    far = int(np.argmax(np.hypot(*(ring - ring[0]).T)))
    return bool(np.all(orient(ring[0], ring[far], ring) == 0))


def check_simple(ring: np.ndarray, what: str) -> None:
    if _all_collinear(ring):
        raise InvalidEnvironmentError(f"{what}: has zero area (all vertices collinear)")
    lr = LinearRing(ring)
    if lr.is_simple and signed_area(ring) != 0:
        return
    reason = explain_validity(Polygon(ring))
    # explain_validity reports e.g. "Self-intersection[3 4]": name the point in our words.
    where = ""
    if "[" in reason:
        where = " at (" + reason[reason.index("[") + 1 : reason.index("]")].replace(" ", ", ") + ")"
    raise InvalidEnvironmentError(f"{what} crosses or touches itself{where}")


def ring_name(r: int) -> str:
    return "outer ring" if r == 0 else f"hole {r - 1}"


def check_features(verts: np.ndarray, nxt: np.ndarray, prv: np.ndarray, ring_of: np.ndarray,
                    length: np.ndarray, tol: Tolerances, given_index: list,
                    local_ids: list) -> None:
    """Refuse features smaller than :attr:`Tolerances.feature` (one line naming the smallest).

    Checked: every vertex's turn (one that is nonzero, decided exactly, and below
    :attr:`Tolerances.turn` radians is refused), every edge's length, and every vertex's
    distance to every edge not incident to it (in any ring). The distance between two rings, or
    between two non-adjacent edges, is always attained at a vertex of one of them, so this also
    bounds hole-to-ring and hole-to-hole gaps. Vertex-edge pairs within the limit are found with
    a shapely STRtree (``dwithin``), so the cost is O(n log n) plus the few close pairs.
    Features are named in the user's numbering: vertex indices of the ring as given, and edge k
    of a ring running from its given vertex k to the next (before synth re-orients or merges
    repeats).
    """
    scale = tol.scale
    limit = tol.feature
    rel = tol.feature_rel
    offsets = np.concatenate([[0], np.cumsum([len(g) for g in given_index])])
    local = np.arange(len(verts)) - offsets[ring_of]

    def vname(v: int) -> str:
        r = int(ring_of[v])
        return f"{ring_name(r)} vertex {int(given_index[r][local[v]])}"

    def ename(e: int) -> str:
        r = int(ring_of[e])
        return f"{ring_name(r)} edge {int(local_ids[r][local[e]])}"

    def refuse(what: str, size: float) -> None:
        raise InvalidEnvironmentError(
            f"{what} {size:.3g}; synth resolves no feature smaller than {limit:.3g} "
            f"({rel:g} of the environment's size {scale:.6g}): move it apart or remove it"
        )

    prev_pt, nxt_pt = verts[prv], verts[nxt]
    u, w = verts - prev_pt, nxt_pt - verts
    turn = np.abs(np.arctan2(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0], np.einsum("ij,ij->i", u, w)))
    min_turn = tol.turn
    sharp = np.flatnonzero(turn < min_turn)
    sharp = sharp[orient(prev_pt[sharp], verts[sharp], nxt_pt[sharp]) != 0]  # exact 0 is fine
    if len(sharp):
        v = int(sharp[np.argmin(turn[sharp])])
        raise InvalidEnvironmentError(
            f"{vname(v)} is nearly collinear with its neighbours: turn {turn[v]:.3g} rad; synth "
            f"resolves no turn smaller than {min_turn:g} rad other than exactly 0: make the "
            "three vertices collinear or move it"
        )
    short = np.flatnonzero(length < limit)
    pairs_v, pairs_e = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if len(verts) >= 4:
        lines = shapely.linestrings(np.stack([verts, verts[nxt]], axis=1))
        tree = shapely.STRtree(lines)
        pv, pe = tree.query(shapely.points(verts), predicate="dwithin", distance=limit)
        keep = (pe != pv) & (pe != prv[pv])  # the two edges incident to the vertex
        pairs_v, pairs_e = pv[keep], pe[keep]
    dist = shapely.distance(shapely.points(verts[pairs_v]),
                            shapely.linestrings(np.stack([verts[pairs_e],
                                                          verts[nxt[pairs_e]]], axis=1)))
    best_e = float(length[short].min()) if len(short) else math.inf
    best_v = float(dist.min()) if len(dist) else math.inf
    if best_e < limit:  # a short edge first: it also puts its ends near the next edges
        e = int(short[np.argmin(length[short])])
        refuse(f"{ename(e)} is too short: length", best_e)
    if best_v < limit:
        k = int(np.argmin(dist))
        v, e = int(pairs_v[k]), int(pairs_e[k])
        rv, re_ = int(ring_of[v]), int(ring_of[e])
        if rv != re_:
            near, far = max(rv, re_), min(rv, re_)  # as "hole 1 overlaps hole 0" reads
            refuse(f"{ring_name(near)} is too close to {'the ' if far == 0 else ''}"
                   f"{ring_name(far)} ({vname(v)} to {ename(e)}): gap", best_v)
        refuse(f"{vname(v)} is too close to {ename(e)}: distance", best_v)



def check_numbering(nb: EdgeNumbering, n_edges: int, n_rings: int) -> EdgeNumbering:
    ids = nb.ids
    if (len(ids) != n_edges or len(set(ids)) != n_edges or len(nb.reversed) != n_rings
            or len(nb.counts) != n_rings or min(ids) < 0 or max(ids) >= nb.n_user):
        raise InvalidEnvironmentError(
            f"numbering does not fit the rings: needs {n_edges} distinct edge ids below the "
            f"sum of 'counts' and one 'reversed' flag per ring ({n_rings})")
    return nb
