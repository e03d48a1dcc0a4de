"""Sweeps: graph figures and best accuracies over many environments (paper §7.3-7.4 at scale).

A sweep takes a SPEC (a folder or glob of environment files, or a generator grid), builds each
environment's bounce graph once, answers the same kind of queries on it for several
objectives, and writes two tables beside a provenance record:

- ``environments`` (one row per environment, valid or not): the Fig. 15/16 figures
  (segments, arcs, safe arcs, unreachable fraction, SCC, WCC) and why a file or a draw was
  rejected. Kept apart from the query rows because those figures are one value per
  environment (a joined table would repeat them per query, and environments without
  queries, or rejected ones, would vanish from it).
- ``queries`` (one row per environment x query): per objective the best achievable
  required accuracy ε (``None`` when no strategy), the bounces and the status.

Rows are sorted by the environment's position in the expanded SPEC, so the tables do not
depend on the worker count; wall-clock columns are named ``time_*`` and are left out of
:func:`compared_columns`. Each environment's result is stored under a content hash (the
polygon, the query options and synth's version) as soon as it is finished, so a resumed
sweep never recomputes it.

Execution: in-process, or on Dask distributed (a ``LocalCluster`` or a scheduler address);
see :func:`run_sweep`.

Examples
--------
>>> items = expand_spec("star:n=12:irregularity=0.1..0.3/3:spikiness=0.2:seeds=0..1")
>>> len(items), items[0].label
(6, 'star_n12_i0.1_s0.2_seed0')
>>> row, rows = run_environment(items[0].payload, SweepOptions(queries="pairs=2"))
>>> row["status"], row["segments"] >= 12, len(rows)
('ok', True, 2)
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import os
import platform
import random
import re
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from synth import __version__
from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.graph import bounce_graph, graph_stats
from synth.sweep_spec import (
    SweepError,
    SweepItem,
    expand_spec,
    parse_values,
    rejected_payload,
)

__all__ = ["SweepItem", "SweepOptions", "SweepResult", "expand_spec", "parse_values",
           "run_environment", "run_sweep", "read_table", "compared_columns",
           "ENV_COLUMNS", "QUERY_COLUMNS", "OBJECTIVES", "SweepError"]

log = logging.getLogger(__name__)

#: Objectives a sweep can ask for; ``funnel`` is the contraction-aware planner.
OBJECTIVES = ("fewest", "widest", "constant", "funnel")



# --------------------------------------------------------------------------- tables
#: The environment table: column -> type ("int", "float", "str", "bool"); None is missing.
ENV_COLUMNS: dict[str, str] = {
    "index": "int", "key": "str", "label": "str", "kind": "str", "file": "str",
    "convention": "str", "n": "int", "irregularity": "float", "spikiness": "float",
    "seed": "int", "repeat": "int", "rooms": "int",
    "status": "str", "reason": "str", "vertices": "int", "holes": "int",
    "segments": "int", "arcs": "int", "safe_arcs": "int", "unreachable_fraction": "float",
    "scc": "int", "wcc": "int", "queries": "int", "time_graph_s": "float",
}
_PER_OBJECTIVE = {"accuracy": "float", "bounces": "int", "status": "str"}
#: The query table; ``{objective}_accuracy`` is the plan's required accuracy (radians).
QUERY_COLUMNS: dict[str, str] = {
    "index": "int", "key": "str", "label": "str", "query": "int", "start": "str", "goal": "str",
    **{f"{o}_{k}": t for o in OBJECTIVES for k, t in _PER_OBJECTIVE.items()},
    **{f"time_{o}_s": "float" for o in OBJECTIVES},
}


def compared_columns(columns: Iterable[str]) -> list[str]:
    """The columns a determinism check compares: all but the wall-clock ``time_*`` ones.

    >>> compared_columns(["index", "scc", "time_graph_s"])
    ['index', 'scc']
    """
    return [c for c in columns if not c.startswith("time_")]


# --------------------------------------------------------------------------- options
@dataclass(frozen=True)
class SweepOptions:
    """What to compute per environment (part of every result's content hash).

    Attributes
    ----------
    queries : str
        ``none``, ``all-pairs`` (every ordered pair of distinct original edges), ``pairs=K``
        or ``pairs=K:seed=S`` (K pairs per environment, drawn from a stream seeded by S and
        the environment's content, so the same environment gets the same pairs), or
        ``file:PATH`` (a JSON list of ``[start, goal]`` sets, as ``synth plan`` writes them).
    objectives : tuple of str
        Among :data:`OBJECTIVES`.
    max_bounces : int
        k for the graph searches.
    funnel_bounces, funnel_candidates : int
        The funnel planner's caps (its candidate enumeration grows fast with both).
    """

    queries: str = "none"
    objectives: tuple[str, ...] = ("fewest", "widest", "constant")
    max_bounces: int = 10
    funnel_bounces: int = 3
    funnel_candidates: int = 10
    query_sets: tuple[tuple[str, str], ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        bad = [o for o in self.objectives if o not in OBJECTIVES]
        if bad or not self.objectives:
            raise SweepError(f"objectives {', '.join(bad) or '(none)'}: use some of "
                             f"{', '.join(OBJECTIVES)}")
        q = self.queries
        if q.startswith("file:") and not self.query_sets:
            object.__setattr__(self, "query_sets", _read_query_file(q[5:]))
        elif not (q in ("none", "all-pairs") or q.startswith("file:")
                  or re.fullmatch(r"pairs=\d+(:seed=\d+)?", q)):
            raise SweepError(f"queries {q!r}: use none, all-pairs, pairs=K[:seed=S] or "
                             "file:PATH")
        for name in ("max_bounces", "funnel_bounces", "funnel_candidates"):
            if int(getattr(self, name)) < 1:
                raise SweepError(f"{name} must be at least 1")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["objectives"] = list(self.objectives)
        d["query_sets"] = [list(p) for p in self.query_sets]
        return d


def _read_query_file(path: str) -> tuple[tuple[str, str], ...]:
    try:
        data = json.loads(Path(path).read_text())
        pairs = tuple((str(a), str(b)) for a, b in
                      ((d["start"], d["goal"]) if isinstance(d, dict) else d for d in data))
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise SweepError(f"queries file {path}: not a JSON list of [start, goal] "
                         f"({exc})") from None
    if not pairs:
        raise SweepError(f"queries file {path}: no queries")
    return pairs


def content_key(payload: dict, options: SweepOptions) -> str:
    """The hash a result is stored under: polygon (or rejection), options, synth version.

    >>> item = expand_spec("star:n=8:seeds=3")[0]
    >>> content_key(item.payload, SweepOptions()) == content_key(dict(item.payload),
    ...                                                          SweepOptions())
    True
    """
    what = {k: payload.get(k) for k in ("outer", "holes", "status", "reason")}
    blob = json.dumps({"env": what, "options": options.to_dict(), "synth": __version__},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


# --------------------------------------------------------------------------- one task
def _queries_for(env: Environment, options: SweepOptions, key: str) -> list[tuple[str, str]]:
    q = options.queries
    edges = range(env.n_edges)
    if q == "none":
        return []
    if q == "all-pairs":
        return [(f"e{a}", f"e{b}") for a in edges for b in edges if a != b]
    if q.startswith("file:"):
        return list(options.query_sets)
    m = re.fullmatch(r"pairs=(\d+)(?::seed=(\d+))?", q)
    k, seed = int(m[1]), int(m[2] or 0)
    # Seeded by the environment's content too: the same polygon always gets the same pairs,
    # whichever worker draws them and in whatever order.
    rng = random.Random(f"{seed}:{key}")
    pairs = [(a, b) for a in edges for b in edges if a != b]
    return [(f"e{a}", f"e{b}") for a, b in rng.sample(pairs, min(k, len(pairs)))]


def _answer(G, start, goal, objective: str, options: SweepOptions):
    from synth.navigate import plan_navigation

    if objective == "funnel":
        from synth.funnel import plan_funnel

        return plan_funnel(G, start, goal, max_bounces=options.funnel_bounces,
                           max_candidates=options.funnel_candidates)
    return plan_navigation(G, start, goal, objective=objective,
                           max_bounces=options.max_bounces)


def run_environment(payload: dict, options: SweepOptions, key: str | None = None
                    ) -> tuple[dict, list[dict]]:
    """One environment's row and its query rows (the unit of work of a sweep).

    Builds the graph once in this process (``workers=1``: inside a Dask worker a process
    pool of its own would compete with the other workers, or could not fork at all) and
    answers every query on it. A query that names a set the environment does not have gets
    status ``invalid`` in its row; it does not fail the environment.

    Examples
    --------
    >>> payload = expand_spec("star:n=10:seeds=1")[0].payload
    >>> row, rows = run_environment(payload, SweepOptions(queries="pairs=1",
    ...                                                   objectives=("widest",)))
    >>> row["scc"] >= 1, rows[0]["widest_status"] in ("optimal", "infeasible")
    (True, True)
    """
    key = key or content_key(payload, options)
    meta = payload.get("meta", {})
    row: dict = {c: None for c in ENV_COLUMNS}
    row.update({k: v for k, v in meta.items() if k in ENV_COLUMNS and k != "kind"})
    row.update(kind=meta.get("kind"), key=key, queries=0)
    if "outer" not in payload:
        row.update(status=payload["status"], reason=payload["reason"])
        return row, []
    env = Environment(payload["outer"], holes=payload.get("holes") or [],
                      name=payload.get("name", "sweep"))
    t0 = time.perf_counter()
    G = bounce_graph(env, workers=1)
    st = graph_stats(G)
    row.update(status="ok", reason=None, vertices=env.n_edges, holes=len(env.holes),
               segments=st.n_segments, arcs=st.n_arcs, safe_arcs=st.n_safe_arcs,
               unreachable_fraction=st.unreachable_fraction, scc=st.scc, wcc=st.wcc,
               time_graph_s=time.perf_counter() - t0)
    rows = []
    for qi, (start, goal) in enumerate(_queries_for(env, options, key)):
        q: dict = {c: None for c in QUERY_COLUMNS}
        q.update(key=key, query=qi, start=start, goal=goal)
        for obj in options.objectives:
            t = time.perf_counter()
            try:
                plan = _answer(G, start, goal, obj, options)
            except InvalidQueryError as exc:
                q[f"{obj}_status"] = "invalid"
                log.info("%s: query %s -> %s: %s", env.name, start, goal, exc)
                continue
            q[f"{obj}_status"] = str(plan.status)
            q[f"{obj}_accuracy"] = plan.required_accuracy if plan.found else None
            q[f"{obj}_bounces"] = plan.bounces if plan.found else None
            q[f"time_{obj}_s"] = time.perf_counter() - t
        rows.append(q)
    row["queries"] = len(rows)
    return row, rows


# --------------------------------------------------------------------------- the sweep
@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did: the tables' rows and the counts behind them.

    Attributes
    ----------
    environments, queries : list of dict
        Rows as in :data:`ENV_COLUMNS` / :data:`QUERY_COLUMNS`, sorted.
    computed, cached : int
        Environments computed in this run, and found already finished (``--resume``).
    failed : int
        Environments whose task failed twice (their row says why).
    provenance : dict
        Written as ``sweep.json`` beside the tables.
    """

    environments: list
    queries: list
    computed: int
    cached: int
    failed: int
    provenance: dict


def _cache_path(out: Path, key: str) -> Path:
    return out / "cache" / f"{key}.json"


def _store(out: Path, key: str, result) -> None:
    path = _cache_path(out, key)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"environment": result[0], "queries": result[1]}))
    os.replace(tmp, path)  # atomic: a killed sweep leaves whole results or none


def _failed_row(payload: dict, key: str, exc: BaseException) -> tuple[dict, list]:
    row, _ = run_environment(rejected_payload("failed", f"{type(exc).__name__}: {exc}",
                                       payload.get("meta", {})), SweepOptions(), key)
    return row, []


def _versions() -> dict:
    from importlib import metadata

    out = {"synth": __version__, "python": sys.version.split()[0]}
    for pkg in ("numpy", "shapely", "networkx", "cvxpy", "casadi", "dask", "distributed",
                "pyarrow", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def _machine() -> dict:
    return {"platform": platform.platform(), "machine": platform.machine(),
            "processor": platform.processor(), "cpus": os.cpu_count(),
            "node": platform.node()}


Task = Callable[[dict, SweepOptions, str], tuple]


def run_sweep(spec: str, out, *, options: SweepOptions | None = None, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False,
              progress: Callable[[int, int, float], None] | None = None,
              task: Task = run_environment) -> SweepResult:
    """Run a sweep and write ``environments`` and ``queries`` tables and ``sweep.json``.

    Parameters
    ----------
    spec : str
        See :func:`expand_spec`.
    out : path
        Output folder (created). Finished environments are kept in ``out/cache``.
    options : SweepOptions
    workers : int, optional
        ``0``: in-process. ``N``: a Dask ``LocalCluster`` of N single-threaded worker
        processes. Default: one worker per core when Dask distributed is installed,
        else in-process.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``), used instead.
    resume : bool
        Keep the finished results found in ``out/cache`` (otherwise they are dropped).
    progress : callable, optional
        Called as ``progress(done, total, elapsed_seconds)`` after each environment.
    task : callable
        The unit of work (``run_environment``); a test may wrap it.

    Returns
    -------
    SweepResult

    Raises
    ------
    SweepError
        Bad SPEC, unreachable scheduler, Dask asked for but not installed.

    Examples
    --------
    >>> import tempfile
    >>> res = run_sweep("star:n=8:seeds=0..2", tempfile.mkdtemp(), workers=0)
    >>> res.computed, [r["status"] for r in res.environments]
    (3, ['ok', 'ok', 'ok'])
    """
    options = options or SweepOptions()
    t_start = time.time()
    items = expand_spec(spec)
    out = Path(out)
    (out / "cache").mkdir(parents=True, exist_ok=True)
    if not resume:
        for old in (out / "cache").glob("*.json"):
            old.unlink()
    keys = [content_key(it.payload, options) for it in items]
    todo: dict[str, dict] = {}
    cached = 0
    for it, key in zip(items, keys, strict=True):
        if key in todo:
            continue
        if _cache_path(out, key).exists():
            cached += 1
            continue
        todo[key] = it.payload
    total, done, failed = len(set(keys)), cached, 0
    t0 = time.perf_counter()

    def finished(key, result):
        nonlocal done
        _store(out, key, result)
        done += 1
        if progress:
            progress(done, total, time.perf_counter() - t0)

    dask_mode = scheduler is not None or workers != 0
    if dask_mode:
        try:
            import distributed  # noqa: F401
        except ImportError:
            if scheduler is not None or workers:
                raise SweepError("Dask distributed is not installed (pip install "
                                 "'synth[dask]'); use --workers 0 to run in-process") from None
            dask_mode = False
    how: dict
    if dask_mode and todo:
        how, failed = _run_dask(todo, options, task, workers, scheduler, finished)
    else:
        how = {"executor": "in-process"}
        for key, payload in todo.items():
            try:
                result = _in_process(task, payload, options, key)
            except Exception as exc:  # noqa: BLE001 - recorded in the row, sweep goes on
                failed += 1
                result = _failed_row(payload, key, exc)
            finished(key, result)
    env_rows, query_rows = [], []
    for it, key in zip(items, keys, strict=True):
        data = json.loads(_cache_path(out, key).read_text())
        # The grid coordinates come from the item: equal polygons (or equal rejections)
        # share one stored result, but each row says where in the SPEC it came from.
        meta = {k: v for k, v in it.payload.get("meta", {}).items() if k in ENV_COLUMNS}
        row = dict(data["environment"], **meta, index=it.index, label=it.label)
        env_rows.append(row)
        for q in data["queries"]:
            query_rows.append(dict(q, index=it.index, label=it.label))
    query_rows.sort(key=lambda r: (r["index"], r["query"]))
    prov = {
        "spec": spec, "options": options.to_dict(), "versions": _versions(),
        "machine": _machine(), "execution": how, "resume": resume,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(t_start)),
        "wall_s": time.time() - t_start,
        "counts": {"environments": len(items), "distinct": total, "computed": len(todo),
                   "cached": cached, "failed": failed,
                   "by_status": _count(r["status"] for r in env_rows),
                   "queries": len(query_rows)},
        "seeds": "per-environment seeds are in the table (seed, repeat); pairs=K:seed=S draws "
                 "from random.Random(f'{S}:{content key}')",
        "tables": {"environments": ENV_COLUMNS, "queries": QUERY_COLUMNS},
        "compared_columns": "all but time_* (wall clock)",
    }
    written = write_table(out / "environments", env_rows, ENV_COLUMNS)
    written += write_table(out / "queries", query_rows, QUERY_COLUMNS)
    prov["files"] = written
    (out / "sweep.json").write_text(json.dumps(prov, indent=1) + "\n")
    return SweepResult(env_rows, query_rows, len(todo), cached, failed, prov)


def _count(values) -> dict:
    out: dict = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return dict(sorted(out.items()))


def _in_process(task, payload, options, key):
    try:
        return task(payload, options, key)
    except Exception as exc:  # noqa: BLE001 - the same one retry as on Dask
        log.warning("environment %s failed (%s); retrying once", key, exc)
        return task(payload, options, key)


def _run_dask(todo: dict, options, task, workers, scheduler, finished) -> tuple[dict, int]:
    import dask
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    # A task whose worker dies is rescheduled; after this many deaths it is given up (the
    # default, 3, would let one poisonous environment kill three workers). A worker that
    # dies is restarted by its nanny.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        try:
            if scheduler is not None:
                client = Client(scheduler, timeout="5s")
            else:
                n = workers if workers else (os.cpu_count() or 1)
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.ERROR)
                client = Client(cluster)
        except (OSError, TimeoutError) as exc:
            if cluster is not None:
                cluster.close()
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler} "
                             f"({type(exc).__name__}: {exc})".rstrip()) from None
        failed = 0
        try:
            keys = list(todo)
            # retries=1: an exception in the task is retried once; pure=False and our own
            # keys, because the content hash already says which results are the same.
            futures = client.map(task, [todo[k] for k in keys], [options] * len(keys), keys,
                                 key=keys, retries=1, pure=False)
            by_future = {f.key: k for f, k in zip(futures, keys, strict=True)}
            n_workers = len(client.scheduler_info().get("workers", {}))
            for fut in as_completed(futures):
                key = by_future[fut.key]
                try:
                    result = fut.result()
                except Exception as exc:  # noqa: BLE001 - recorded in the row
                    failed += 1
                    log.warning("environment %s failed twice: %s", key, exc)
                    result = _failed_row(todo[key], key, exc)
                finished(key, result)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    how = {"executor": "dask", "scheduler": scheduler or "LocalCluster",
           "workers": n_workers, "threads_per_worker": 1 if cluster is not None else None,
           "retries": 1, "allowed_failures": 1}
    return how, failed


# --------------------------------------------------------------------------- table files
def write_table(stem: Path, rows: list[dict], columns: dict[str, str]) -> list[str]:
    """Write ``stem.csv`` and, when pyarrow is installed, ``stem.parquet``; the names.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> write_table(d / "t", [{"a": 1, "b": None}], {"a": "int", "b": "float"})[0]
    't.csv'
    >>> read_table(d / "t", {"a": "int", "b": "float"})
    [{'a': 1, 'b': None}]
    """
    stem = Path(stem)
    with open(stem.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(columns))
        for r in rows:
            w.writerow(["" if r.get(c) is None else
                        (repr(float(r[c])) if columns[c] == "float" else r[c]) for c in columns])
    names = [stem.with_suffix(".csv").name]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        log.info("pyarrow not installed: %s written as CSV only", stem.name)
        return names
    types = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "bool": pa.bool_()}
    schema = pa.schema([(c, types[t]) for c, t in columns.items()])
    table = pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in rows], schema=schema)
    pq.write_table(table, stem.with_suffix(".parquet"))
    return names + [stem.with_suffix(".parquet").name]


def read_table(stem, columns: dict[str, str] | None = None) -> list[dict]:
    """Rows of a table written by :func:`write_table`, read from its CSV (no pyarrow needed).

    An empty cell is None (so a table says nothing with None, never with ""); ``columns``
    gives the types (default: those of the environment and query tables).
    """
    columns = columns or {**ENV_COLUMNS, **QUERY_COLUMNS}
    cast = {"int": int, "float": float, "str": str, "bool": lambda v: v == "True"}
    with open(Path(stem).with_suffix(".csv"), newline="") as fh:
        return [{k: None if v == "" else cast[columns.get(k, "str")](v) for k, v in row.items()}
                for row in csv.DictReader(fh)]
