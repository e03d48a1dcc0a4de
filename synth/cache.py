"""Bounce graphs stored on disk, keyed by the environment's content and synth's version.

A graph is stored as arrays (``.npz``: its arcs and certified intervals, the partition's new
vertices and its segment endpoints as a check) and one JSON header (format, synth version,
key), never as a pickle. Loading lays the partition out from the stored new vertices
(:func:`synth.partitioning.partition_from_cuts`) and rebuilds the ``networkx`` graph with
:func:`synth.graph.graph_from_arrays`; an entry that fails any check (unreadable, another
version or key, shapes, index ranges, new vertices off their edges or out of order, segments
that differ from the layout) is rebuilt from a fresh partition and overwritten, never
trusted.

The folder is ``$SYNTH_CACHE`` if set, else ``~/.cache/synth``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from pathlib import Path

import networkx as nx
import numpy as np

import synth
from synth import _native
from synth.environment import Environment
from synth.graph import (
    DEFAULT_MAX_ARCS,
    _bounce_graph,
    check_fill,
    graph_from_arrays,
    small_pages,
)
from synth.partitioning import partition, partition_from_cuts

__all__ = ["cached_bounce_graph", "cache_dir", "graph_key"]

log = logging.getLogger(__name__)

FORMAT = 2   # 2: the partition's cuts stored
#: Revision of the clearance-aware interval search, in the keys of graphs at a clearance
#: only (the version string does not change with it): 2 found the intervals that revision 1
#: missed (a vertex exactly D away, mirrored corner hits, the source's own edge); 3 holds
#: the target's own corners (vertices on its line) to D where a beam passes them.
CLEARANCE_REV = 3
_ARRAYS = ("ai", "aj", "ci", "cj", "lo", "hi")


def cache_dir() -> Path:
    """``$SYNTH_CACHE`` or ``~/.cache/synth``."""
    env = os.environ.get("SYNTH_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "synth"


def graph_key(env: Environment) -> str:
    """Hex digest of the environment's geometry, its tolerance, its clearance (when > 0) and
    synth's version.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> len(graph_key(env)), graph_key(env) == graph_key(env.with_clearance(1.0))
    (64, False)
    """
    key = {"format": FORMAT, "version": synth.__version__,
           "outer": env.outer.tolist(), "holes": [h.tolist() for h in env.holes],
           "tolerance": float(env.tolerance)}
    if env.clearance > 0:  # a clearance-aware graph is another graph; 0 keeps today's keys
        key["clearance"] = float(env.clearance)
        key["clearance_rev"] = CLEARANCE_REV
    blob = json.dumps(key, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def cached_bounce_graph(env: Environment, *, cache: bool = True, directory=None,
                        workers: int | None = None, max_arcs: int | None = DEFAULT_MAX_ARCS,
                        progress=None, needs_fill: bool = False) -> nx.DiGraph:
    """:func:`synth.graph.bounce_graph`, read from the disk cache when a valid entry exists.

    Parameters
    ----------
    env : Environment
    cache : bool
        False: build and neither read nor write (``--no-cache``).
    directory : path, optional
        Cache folder (default :func:`cache_dir`).
    workers, max_arcs, progress
        As for :func:`synth.graph.bounce_graph` (used when building).
    needs_fill : bool
        As for :func:`synth.graph.bounce_graph`: checked before a stored graph is read too.

    Returns
    -------
    networkx.DiGraph
        Equal to ``bounce_graph(env)``; ``G.graph["cache"]`` is ``"hit"``, ``"stored"`` or
        ``"off"``.

    Examples
    --------
    >>> import tempfile
    >>> from synth.model_files import load_environment
    >>> env = load_environment("square")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     a = cached_bounce_graph(env, directory=d)
    ...     b = cached_bounce_graph(env, directory=d)
    >>> a.graph["cache"], b.graph["cache"], sorted(a.edges) == sorted(b.edges)
    ('stored', 'hit', True)
    """
    if not cache:
        G = _bounce_graph(env, timings=None, workers=workers, sweep=True, max_arcs=max_arcs,
                          progress=progress, needs_fill=needs_fill)
        G.graph["cache"] = "off"
        return G
    folder = Path(directory) if directory is not None else cache_dir()
    key = graph_key(env)
    path = folder / f"{key}.npz"
    part = None
    if path.exists():
        try:
            part = _load_partition(path, key, env)
        except Exception as exc:  # noqa: BLE001 - any defect means: rebuild, never trust
            log.warning("graph cache entry %s unusable (%s): rebuilding", path, exc)
    if part is not None:
        if needs_fill:
            check_fill(part)
        try:
            with small_pages(), _native.cached_memory():   # as a build's (see _bounce_graph)
                G = _load(path, key, part)
            G.graph["cache"] = "hit"
            return G
        except Exception as exc:  # noqa: BLE001 - any defect means: rebuild, never trust
            log.warning("graph cache entry %s unusable (%s): rebuilding", path, exc)
    part = partition(env)                 # a fresh one: nothing of the entry is kept
    arrays: dict = {}
    G = _bounce_graph(part, timings=None, workers=workers, sweep=True, max_arcs=max_arcs,
                      progress=progress, arrays_out=arrays, needs_fill=needs_fill)
    try:
        _store(path, key, part, arrays)
        G.graph["cache"] = "stored"
    except OSError as exc:
        log.warning("graph cache: could not write %s (%s)", path, exc)
        G.graph["cache"] = "off"
    return G


def _header(key: str, part) -> dict:
    return {"format": FORMAT, "version": synth.__version__, "key": key,
            "segments": int(part.n_segments)}


def _store(path: Path, key: str, part, arrays: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    header = np.frombuffer(json.dumps(_header(key, part)).encode(), dtype=np.uint8)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            cut = np.asarray(part.start_inserted)
            np.savez(f, header=header, cut_edge=np.asarray(part.seg_edge)[cut],
                     cut_offset=np.asarray(part.seg_offset)[cut],
                     seg_start=np.asarray(part.seg_start), seg_end=np.asarray(part.seg_end),
                     **{k: arrays[k] for k in _ARRAYS})
        os.replace(tmp, path)  # atomic: a reader sees the old entry or the new one
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _load_partition(path: Path, key: str, env: Environment):
    """The entry's partition, laid out from its stored cuts (Algorithm 1's new vertices) by
    :func:`synth.partitioning.partition_from_cuts` (which refuses a cut off its edge), when
    the header is this key's and the cuts are as synth writes them: in increasing order, more
    than the tolerance apart (as the partition merges them). Computing the partition again
    took a third of a stored warehouse plan."""
    with np.load(path, allow_pickle=False) as z:
        header = json.loads(bytes(z["header"]).decode())
        want = {"format": FORMAT, "version": synth.__version__, "key": key}
        if not isinstance(header, dict) or any(header.get(k) != v for k, v in want.items()):
            raise ValueError(f"stale header {header}")
        ce, cs = z["cut_edge"], z["cut_offset"]
    tol = env.tolerance
    if (ce.ndim != 1 or cs.shape != ce.shape or ce.dtype.kind != "i" or cs.dtype.kind != "f"
            or not np.isfinite(cs).all()):
        raise ValueError("malformed cuts")
    same = np.diff(ce) == 0
    if (np.diff(ce) < 0).any() or (np.diff(cs)[same] <= tol).any():
        raise ValueError("cuts out of order, or not apart")
    return partition_from_cuts(env, ce, cs)    # a cut off its edge: InvalidQueryError


def _load(path: Path, key: str, part) -> nx.DiGraph:
    with np.load(path, allow_pickle=False) as z:
        header = json.loads(bytes(z["header"]).decode())
        if header != _header(key, part):
            raise ValueError(f"stale header {header}")
        if not (np.array_equal(z["seg_start"], part.seg_start)
                and np.array_equal(z["seg_end"], part.seg_end)):
            raise ValueError("segments differ from the partition")
        a = {k: z[k] for k in _ARRAYS}
    m = part.n_segments
    n_arcs, n_iv = len(a["ai"]), len(a["ci"])
    ints = [a[k] for k in ("ai", "aj", "ci", "cj")]
    if (len(a["aj"]) != n_arcs or any(len(a[k]) != n_iv for k in ("cj", "lo", "hi"))
            or any(x.dtype.kind != "i" or x.ndim != 1 for x in ints)
            or any(len(x) and (x.min() < 0 or x.max() >= m) for x in ints)
            or any(a[k].dtype.kind != "f" or not np.isfinite(a[k]).all() for k in ("lo", "hi"))
            or (a["lo"] > a["hi"]).any()):
        raise ValueError("malformed arrays")
    # Arc keys sorted once: duplicates sit side by side, and every interval's arc is found
    # by bisection (Python sets of 17M tuples took half a minute on the warehouse).
    arcs = np.sort(a["ai"].astype(np.int64) * m + a["aj"])
    if n_arcs and (np.diff(arcs) == 0).any():
        raise ValueError("duplicate arcs")
    keys = a["ci"].astype(np.int64) * m + a["cj"]
    at = np.minimum(np.searchsorted(arcs, keys), max(n_arcs - 1, 0))
    if n_iv and (not n_arcs or (arcs[at] != keys).any()):
        raise ValueError("intervals on arcs that do not exist")
    return graph_from_arrays(part, *(a[k] for k in _ARRAYS))
