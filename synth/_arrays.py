"""Array shaping for the graph build's hot paths (called ~100k times a large build)."""

from __future__ import annotations

import numpy as np


def per_row(x, n: int) -> np.ndarray:
    """``x`` as n float values, one per row: ``x`` itself when it already is a float64
    array of shape (n,), else a read-only broadcast view (numpy's broadcast_to costs ~7 us
    a call, 0.6 s of the warehouse's one-worker build). Callers only read it.

    >>> a = np.arange(3.0)
    >>> per_row(a, 3) is a, per_row(2.0, 3).tolist()
    (True, [2.0, 2.0, 2.0])
    """
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (n,):
        return x
    return np.broadcast_to(np.asarray(x, dtype=float), (n,))


def runs(first: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The indices ``first[k], first[k] + 1, ..., first[k] + counts[k] - 1`` of every run k,
    concatenated: the gather of a CSR-like index's slices (counts >= 0).

    >>> runs(np.array([5, 0, 2]), np.array([2, 0, 3])).tolist()
    [5, 6, 2, 3, 4]
    """
    return np.repeat(first - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))
