"""Geometric predicates with an exact fallback.

The combinatorics of every later stage (which side of a line a vertex lies on, which wall a
ray touches first) is decided here, the way DESIGN §5 prescribes: each sign is computed in
floats together with a forward error bound, and only the entries whose sign the bound cannot
certify are re-decided exactly on the float inputs (every float is an integer over a power of
two, so integer arithmetic gives the true sign for the given numbers).

Besides :func:`orient` and :func:`on_segment` for points, the same filter is kept here for
the (ray, vertex) pair arrays of :mod:`synth.raycast` (``_sides``, ``_uncertain_sides``,
``_exact_sides``), so every error bound and every exact re-decision lives in this module.

:func:`readonly` is the one way records of every stage freeze their arrays (STYLE "Data").
"""

from __future__ import annotations

import numpy as np

from synth import _native
from synth.errors import InvalidQueryError

__all__ = ["orient", "on_segment", "readonly"]


_EPS = 2.0**-53
# Shewchuk's first-stage bound for a 2x2 determinant of rounded differences,
# |det - fl(det)| <= (3 eps + 16 eps^2) (|l| + |r|), l and r the two computed products.
_ERR = (3.0 + 16.0 * _EPS) * _EPS
# Absolute slack for products that underflow into the subnormal range, where the relative
# bound above no longer holds; generous, it only sends microscopic values to the exact path.
_TINY = 2.0**-1000
#: Rows from which orient runs the compiled filter (below, numpy's is as fast).
_NATIVE_MIN = 256



def readonly(a, dtype=float) -> np.ndarray:
    """A read-only, C-contiguous array of ``a`` that nobody else can write to.

    Records (environments, partitions, rollouts, solutions) freeze their arrays with this.
    It copies, except when ``a`` already is a read-only, C-contiguous ndarray of ``dtype``
    that owns its data (returned as it is). So the caller's array is never made read-only
    (freezing it in place would surprise whoever still holds it), and a view of a writable
    array never passes for frozen (writing the base would change the record).

    Parameters
    ----------
    a : array_like
    dtype : data-type or None
        Default float; None keeps the input's type (as :func:`numpy.array` infers it).

    Returns
    -------
    numpy.ndarray
        With ``flags.writeable`` False.

    Examples
    --------
    >>> x = np.arange(3)
    >>> r = readonly(x, np.int64)
    >>> r.flags.writeable, x.flags.writeable, readonly(r, np.int64) is r
    (False, True, True)
    >>> readonly([1, 2]).dtype, readonly([True], None).dtype
    (dtype('float64'), dtype('bool'))
    """
    if (isinstance(a, np.ndarray) and not a.flags.writeable and a.flags.owndata
            and a.flags.c_contiguous and (dtype is None or a.dtype == np.dtype(dtype))):
        return a
    out = np.array(a, dtype=dtype, order="C")
    out.setflags(write=False)
    return out


# ---------------------------------------------------------------------------- predicates
def _exact_cross(ux, uy, vx, vy, px, py, qx, qy) -> tuple[int, int]:
    """Exact (ux - vx) * (py - qy) - (uy - vy) * (px - qx) for float inputs, as ``(n, k)``
    with the value ``n / 2**k``.

    Every finite float is an integer over a power of two, so on a common power the
    differences and products are Python integers, exact; this is the arithmetic of
    :class:`fractions.Fraction` without its gcd normalisation at every step (5-10x faster:
    the partition of an eroded map asks it ~10^5 times)."""
    try:
        ratios = [float(z).as_integer_ratio() for z in (ux, uy, vx, vy, px, py, qx, qy)]
    except (OverflowError, ValueError):
        raise InvalidQueryError(
            f"orientation of non-finite coordinates {[ux, uy, vx, vy, px, py, qx, qy]}"
        ) from None
    k = max(d.bit_length() for _, d in ratios) - 1  # denominators are powers of two
    a = [n << (k - d.bit_length() + 1) for n, d in ratios]
    return (a[0] - a[2]) * (a[5] - a[7]) - (a[1] - a[3]) * (a[4] - a[6]), 2 * k


def _exact_cross_sign(ux, uy, vx, vy, px, py, qx, qy) -> int:
    """Exact sign of (ux - vx) * (py - qy) - (uy - vy) * (px - qx) for float inputs."""
    det, _ = _exact_cross(ux, uy, vx, vy, px, py, qx, qy)
    return (det > 0) - (det < 0)


def _exact_cross_float(ux, uy, vx, vy, px, py, qx, qy) -> float:
    """:func:`_exact_cross` rounded to the nearest float (Python's integer division is
    correctly rounded), its sign kept where the value underflows."""
    det, k = _exact_cross(ux, uy, vx, vy, px, py, qx, qy)
    val = det / (1 << k)
    if val == 0.0 and det != 0:
        val = 5e-324 if det > 0 else -5e-324  # underflow: keep the sign
    return val


def orient(a, b, c) -> np.ndarray:
    """Sign of ``cross(b - a, c - a)``, exact.

    Computed in floats with Shewchuk's forward error bound; the entries whose sign the bound
    cannot certify are re-decided exactly (integer arithmetic on the float inputs).

    Parameters
    ----------
    a, b, c : array_like, shape (..., 2)
        Points, broadcast against each other (converted to float64).

    Returns
    -------
    numpy.ndarray of int8, the broadcast shape without the last axis
        +1 where ``a, b, c`` make a left (counter-clockwise) turn, -1 for a right turn, 0 where
        the three points are exactly collinear. A 0-d array for single points.

    Raises
    ------
    InvalidQueryError
        If an undecidable entry has a non-finite coordinate.

    Examples
    --------
    >>> int(orient([0, 0], [1, 0], [0, 1]))
    1
    >>> int(orient([0.1, 0.3], [0.2, 0.6], [0.4, 1.2]))  # exactly collinear; floats say -1
    0
    >>> orient([0, 0], [1, 1], [[2, 2], [2, 3], [3, 2]]).tolist()
    [0, 1, -1]
    """
    a, b, c = (np.asarray(p, dtype=float) for p in (a, b, c))
    a, b, c = np.broadcast_arrays(a, b, c)
    if a.shape[-1:] != (2,):
        raise InvalidQueryError(f"orient: points must have shape (..., 2), got {a.shape}")
    if a.size >= 2 * _NATIVE_MIN and _native.AVAILABLE and all(
            p.flags.c_contiguous for p in (a, b, c)):
        # The compiled filter (the same products and bound; signs are exact either way):
        # a tenth of numpy's temporaries' time on the partition's long rows.
        out = _native.orient_filter(a.reshape(-1, 2), b.reshape(-1, 2), c.reshape(-1, 2),
                                    _ERR, _TINY).reshape(a.shape[:-1])
        return _decided_exactly(out, out == 2, a, b, c)
    ux, uy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    vx, vy = c[..., 0] - a[..., 0], c[..., 1] - a[..., 1]
    left = ux * vy
    right = uy * vx
    det = left - right
    bound = _ERR * (np.abs(left) + np.abs(right)) + _TINY
    out = np.array(np.sign(det), dtype=np.int8)  # an ndarray even for 0-d results
    # "not >" also catches nan from overflowing products. A float difference is 0 only for
    # equal inputs, so a zero factor in both products certifies an exact 0 (axis-aligned
    # collinear points, the common degenerate case) without the exact path.
    unsure = ~(np.abs(det) > bound) & ~(((ux == 0) | (vy == 0)) & ((uy == 0) | (vx == 0)))
    if unsure.any():
        # c equal to b (a point tested against a line through itself, e.g. a segment's own
        # endpoint) is exactly collinear too: certify it without the exact path.
        same = (b[..., 0] == c[..., 0]) & (b[..., 1] == c[..., 1])
        out[unsure & same] = 0
        unsure &= ~same
    return _decided_exactly(out, unsure, a, b, c)


def _decided_exactly(out: np.ndarray, unsure: np.ndarray, a, b, c) -> np.ndarray:
    """``out`` with its ``unsure`` entries set to orient's exact signs (integer arithmetic
    on the float inputs: the few the float filter cannot certify)."""
    if unsure.any():
        fa, fb, fc = (p.reshape(-1, 2) for p in (a, b, c))
        for k in np.flatnonzero(unsure).tolist():
            out.flat[k] = _exact_cross_sign(fb[k, 0], fb[k, 1], fa[k, 0], fa[k, 1],
                                            fc[k, 0], fc[k, 1], fa[k, 0], fa[k, 1])
    return out


def on_segment(p, a, b) -> np.ndarray:
    """True where point ``p`` lies on the closed segment ``[a, b]``, decided exactly.

    The point must be exactly collinear with the segment (:func:`orient` is 0) and inside its
    bounding box (float comparisons are exact).

    Parameters
    ----------
    p, a, b : array_like, shape (..., 2)
        Points and segment endpoints, broadcast against each other.

    Returns
    -------
    numpy.ndarray of bool, the broadcast shape without the last axis

    Examples
    --------
    >>> bool(on_segment([0.3, 0.3], [0.1, 0.1], [0.7, 0.7]))
    True
    >>> on_segment([[1, 1], [3, 3], [1, 1.5]], [0, 0], [2, 2]).tolist()
    [True, False, False]
    """
    p, a, b = (np.asarray(q, dtype=float) for q in (p, a, b))
    p, a, b = np.broadcast_arrays(p, a, b)
    col = orient(a, b, p) == 0
    inside = ((np.minimum(a, b) <= p) & (p <= np.maximum(a, b))).all(axis=-1)
    return col & inside


# ----------------------------------------------- sides of (ray, vertex) pairs, for raycast
def _exact_sides(cr, idx, ox, oy, dx, dy, vx, vy) -> None:
    """Overwrite cr[idx[j]] by cross(d, v - o) computed exactly, then rounded (sign kept);
    the other arguments are aligned with idx (entry j belongs to cr[idx[j]])."""
    for j, k in enumerate(idx.tolist()):
        cr[k] = _exact_cross_float(dx[j], dy[j], 0.0, 0.0, vx[j], vy[j], ox[j], oy[j])


def _sides(ox, oy, dx, dy, vx, vy):
    """For pair arrays: cross(d, v - o) in floats (|d| times the signed distance of v to the
    ray's line; its sign is made exact by :func:`_uncertain_sides`), and v - o."""
    rx = vx - ox
    ry = vy - oy
    return dx * ry - dy * rx, rx, ry


def _uncertain_sides(cr, rx, ry, dx, dy, cert):
    """Indices of the entries of cr (from :func:`_sides`) whose sign floats cannot certify.

    ``cert`` bounds Shewchuk's per-entry bound from above (it is per ray, see
    ``synth.raycast._shoot_chunk``), so one comparison clears nearly every entry; the few
    left get the per-entry bound, exactly as :func:`orient` applies it."""
    k = np.flatnonzero(~(np.abs(cr) > cert))  # "not >" also catches nan
    if len(k):
        dxk, dyk, rxk, ryk = dx[k], dy[k], rx[k], ry[k]
        p1, p2 = dxk * ryk, dyk * rxk
        # As in orient: a zero factor in both products is an exact 0 (axis-aligned cases).
        k = k[(np.abs(cr[k]) <= _ERR * (np.abs(p1) + np.abs(p2)) + _TINY)
              & ~(((dxk == 0) | (ryk == 0)) & ((dyk == 0) | (rxk == 0)))]
    return k
