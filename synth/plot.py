"""Figures: environments, partitions, trajectories, rollouts and imported maps (matplotlib).

Functions draw on a given ``Axes`` (or a new :class:`matplotlib.figure.Figure`, not pyplot's
global registry) and return the ``Axes``; nothing here shows a window, and importing this
module selects no backend, so a notebook's own ``plt.show()`` keeps working.
:func:`save_figure` writes PNG, SVG or PDF, chosen by the file suffix.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch
from matplotlib.path import Path as MplPath

from synth.environment import Environment
from synth.errors import InvalidQueryError
from synth.map_import import MapImport

__all__ = ["plot_environment", "plot_trajectory", "plot_rollouts", "plot_safe_graph",
           "plot_analysis", "plot_patrol", "plot_plans", "plot_plan_simulation",
           "plot_localization", "plot_map_import", "plot_plan_on_map", "plot_plans_on_map",
           "save_figure", "png_bytes",
           "environment_png", "plan_png"]

_SUFFIXES = {".png": "png", ".svg": "svg", ".pdf": "pdf"}


def _axes(ax: Axes | None) -> Axes:
    if ax is not None:
        return ax
    fig = Figure(figsize=(7, 7))  # not pyplot: no global figure registry to leak into
    return fig.add_subplot()


def _ring_path(env: Environment) -> MplPath:
    verts, codes = [], []
    for ring in env.rings:
        verts += [*ring.tolist(), ring[0].tolist()]
        codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(ring) - 1) + [MplPath.CLOSEPOLY]
    return MplPath(np.array(verts), codes)


LABELS = ("edges", "segments", "none")


def _set_line(env: Environment, planset) -> np.ndarray:
    """The two end points of a plan's start or goal set (a :class:`synth.plan.PlanSet`)."""
    (x0, y0), (x1, y1) = planset.endpoints
    a, b = np.array([x0, y0]), np.array([x1, y1])
    ln = float(np.hypot(*(b - a))) or 1.0
    lo, hi = planset.interval
    return np.array([a + (b - a) * (lo / ln), a + (b - a) * (hi / ln)])


def _place_labels(ax: Axes, env: Environment, where: np.ndarray, texts: list[str],
                  priority: np.ndarray, fontsize: float) -> int:
    """Draw the labels that do not overlap one placed before (longest feature first).

    Each label is taken as a box of its text's size (about 0.6 em per character, 1.2 em
    high) in data units at the figure's size; returns how many were drawn.
    """
    fig_w = float(ax.figure.get_size_inches()[0]) * ax.get_position().width or 5.0
    span = 1.08 * env.scale
    em = fontsize / 72.0 / fig_w * span  # one em, in data units
    air = 1.0 if len(texts) <= 200 else 1.8  # dense boundaries: more air between labels
    half_w = air * np.array([0.3 * em * len(t) + 0.1 * em for t in texts])
    half_h = air * 0.6 * em
    placed: list[int] = []
    for k in np.argsort(-priority, kind="stable"):
        if placed:
            p = np.asarray(placed)
            dx = np.abs(where[p, 0] - where[k, 0])
            dy = np.abs(where[p, 1] - where[k, 1])
            if np.any((dx < half_w[p] + half_w[k]) & (dy < 2 * half_h)):
                continue
        placed.append(int(k))
    for k in sorted(placed):
        ax.text(*where[k], texts[k], fontsize=fontsize, ha="center", va="center",
                color="#00507a")
    return len(placed)


def plot_environment(
    env: Environment,
    *,
    partition=None,
    ax: Axes | None = None,
    labels: str | None = None,
    label_segments: bool | None = None,
    fontsize: float = 7.0,
    start=None,
    goal=None,
) -> Axes:
    """Draw the free space, the boundary, the edge (or segment) ids and the start/goal sets.

    Parameters
    ----------
    env : Environment
    partition : synth.partitioning.Partition, optional
        When given, the vertices Algorithm 1 inserted are marked (and segment ids can be
        drawn).
    ax : matplotlib Axes, optional
        Where to draw; a new figure by default.
    labels : {"edges", "segments", "none"}, optional
        ``edges`` (the default): the user's edge ids ``eK`` (input vertex K to K+1) at the
        edges' midpoints; ``segments``: the ids of the segments of P' (needs ``partition``);
        ``none``. Labels that would overlap are thinned (longest edge or segment first) and a
        note says how many are shown.
    label_segments : bool, optional
        Older spelling: False means ``labels="none"``, True ``"segments"`` with a partition
        and ``"edges"`` without.
    fontsize : float
        Size of the id labels.
    start, goal : synth.plan.PlanSet, optional
        Drawn as thick green (start) and red (goal) lines.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> ax = plot_environment(load_environment("l_shape"))
    >>> len(ax.texts), ax.texts[0].get_text()
    (6, 'e0')
    """
    if labels is None:
        labels = ("none" if label_segments is False else
                  "segments" if (label_segments and partition is not None) else "edges")
    if labels not in LABELS:
        raise InvalidQueryError(f"labels {labels!r} is not one of {', '.join(LABELS)}")
    if labels == "segments" and partition is None:
        raise InvalidQueryError("labels 'segments' needs the partition")
    ax = _axes(ax)
    ax.add_patch(PathPatch(_ring_path(env), facecolor="#eef3f8", edgecolor="#1f2d3d",
                           lw=1.4 if env.n_edges <= 300 else 0.5))
    ax.plot(*env.vertices.T, "o", color="#1f2d3d", ms=2.5 if env.n_edges <= 300 else 1.0)
    if partition is not None:
        inserted = np.asarray(partition.inserted).reshape(-1, 2)
        if len(inserted):
            ax.plot(*inserted.T, "D", color="#d1495b", ms=3.5 if len(inserted) <= 300 else 1.5,
                    label="inserted vertex")
    ax.set_aspect("equal")
    pad = 0.04 * env.scale
    lo, hi = env.vertices.min(axis=0) - pad, env.vertices.max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if labels != "none":
        if labels == "segments":
            starts, ends = partition.seg_start, partition.seg_end
            texts = [str(k) for k in range(len(starts))]
        else:
            starts, ends = env.edge_start, env.edge_end
            texts = [env.edge_name(k) for k in range(env.n_edges)]
        mid = 0.5 * (starts + ends)
        d = ends - starts
        ln = np.hypot(*d.T)
        normal = np.c_[-d[:, 1], d[:, 0]] / ln[:, None]
        # Labels sit just inside the free space (left of each directed segment).
        where = mid + normal * 0.015 * env.scale
        shown = _place_labels(ax, env, where, texts, ln, fontsize)
        if shown < len(texts):
            ax.text(0.01, 0.01, f"{shown} of {len(texts)} {labels} labelled "
                    "(the others would overlap)", transform=ax.transAxes, fontsize=fontsize,
                    color="#555555", ha="left", va="bottom")
    for which, planset, color in (("start", start, "#2a9d8f"), ("goal", goal, "#d1495b")):
        if planset is not None:
            ax.plot(*_set_line(env, planset).T, "-", color=color, lw=5, alpha=0.75,
                    solid_capstyle="butt", label=f"{which} set", zorder=3)
    if start is not None or goal is not None:
        ax.legend(loc="best", fontsize=fontsize)
    if env.name:
        ax.set_title(env.name)
    return ax


def plot_trajectory(
    env: Environment,
    points,
    *,
    ax: Axes | None = None,
    color: str = "#e07a1f",
    lw: float = 1.0,
    alpha: float = 1.0,
    markers: bool = True,
    draw_environment: bool = True,
) -> Axes:
    """Draw one trajectory: a polyline through its contact points (K+1, 2).

    NaN rows (after a robot died) are skipped. The start is a filled circle.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> ax = plot_trajectory(load_environment("square"), [[50, 0], [100, 50], [50, 100]])
    >>> len(ax.lines) >= 2
    True
    """
    ax = _axes(ax)
    if draw_environment:
        plot_environment(env, ax=ax, labels="none")
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    ax.plot(*pts.T, "-", color=color, lw=lw, alpha=alpha)
    if markers and len(pts):
        ax.plot(*pts[1:].T, ".", color=color, ms=4, alpha=alpha)
        ax.plot(*pts[0], "o", color=color, ms=5)
    return ax


def plot_rollouts(
    env: Environment,
    rollout,
    *,
    ax: Axes | None = None,
    max_robots: int = 200,
    color: str = "#e07a1f",
    alpha: float | None = None,
    partition=None,
    labels: str | None = None,
    start=None,
    goal=None,
) -> Axes:
    """Draw the trajectories of (at most ``max_robots``) robots of a rollout.

    ``labels``, ``start`` and ``goal`` are :func:`plot_environment`'s (default: segment ids
    with a partition, edge ids without).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.simulate import run_schedule
    >>> env = load_environment("square")
    >>> r = run_schedule(env, start_edge=0, start_positions=(10, 90), intervals=[(0.2, 0.4)],
    ...                  robots=5)
    >>> ax = plot_rollouts(env, r)
    """
    ax = _axes(ax)
    if labels is None:
        labels = "segments" if partition is not None else "edges"
    plot_environment(env, ax=ax, partition=partition, labels=labels, start=start, goal=goal)
    m = min(rollout.robots, int(max_robots))
    a = alpha if alpha is not None else max(0.05, min(1.0, 3.0 / max(m, 1)))
    for i in range(m):
        plot_trajectory(env, rollout.points[i], ax=ax, color=color, alpha=a, lw=0.8,
                        markers=m <= 5, draw_environment=False)
    starts = rollout.points[:m, 0]
    ax.plot(*starts.T, "o", color="#2a9d8f", ms=3, label="start")
    return ax


def plot_safe_graph(G, *, ax: Axes | None = None, fontsize: float = 7.0) -> Axes:
    """The safe bounce visibility graph drawn on the environment (paper Fig. 10).

    Each node sits at its segment's midpoint, pulled a little into free space; each safe arc
    is an arrow, coloured by its widest interval's width; segments with no incoming safe arc
    (Prop. 5) are ringed in red.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> ax = plot_safe_graph(bounce_graph(load_environment("simple_bit")))
    """
    from matplotlib.collections import LineCollection

    from synth.graph import INTERVAL, safe_graph

    part = G.graph["partition"]
    env = part.env
    ax = _axes(ax)
    plot_environment(env, partition=part, ax=ax, labels="segments", fontsize=fontsize)
    mid = 0.5 * (part.seg_start + part.seg_end)
    d = part.seg_end - part.seg_start
    pos = mid + np.c_[-d[:, 1], d[:, 0]] / np.hypot(*d.T)[:, None] * 0.04 * env.scale
    S = safe_graph(G)
    arcs = [(i, j, S[i][j][INTERVAL][1] - S[i][j][INTERVAL][0]) for i, j in S.edges]
    if arcs:
        seg = np.array([[pos[i], pos[j]] for i, j, _ in arcs])
        w = np.array([a[2] for a in arcs])
        lc = LineCollection(seg, array=w, cmap="viridis", linewidths=0.6, alpha=0.6)
        ax.add_collection(lc)
        ax.figure.colorbar(lc, ax=ax, shrink=0.7, label="safe interval width (rad)")
    unreach = [v for v in S.nodes if S.in_degree(v) == 0]
    if unreach:
        ax.plot(*pos[unreach].T, "o", mfc="none", mec="#d1495b", ms=9, mew=1.5,
                label="no incoming safe arc")
        ax.legend(loc="best", fontsize=fontsize)
    ax.set_title(f"{env.name}: safe graph, {S.number_of_edges()} arcs")
    return ax


def plot_analysis(G) -> Axes:
    """Two panels: the partition P' with segment ids (Fig. 11) and the safe graph (Fig. 10).

    Returns the first panel's Axes (``ax.figure`` is the whole figure).
    """
    fig = Figure(figsize=(14, 7))
    a, b = fig.subplots(1, 2)
    part = G.graph["partition"]
    plot_environment(part.env, partition=part, ax=a, labels="segments")
    a.set_title(f"{part.env.name}: partition, {part.n_segments} segments")
    plot_safe_graph(G, ax=b)
    return a


def _no_strategy_title(head: str, reason: str) -> str:
    """A figure title for a query without an answer: ``head`` (which ends in "no strategy"),
    then the reason the printed table gives, shortened to one line (without the "no
    strategy: " that navigation's reasons start with: the head says it).

    >>> _no_strategy_title("fewest: 0 -> 2: no strategy", "no strategy: goal not within 1")
    'fewest: 0 -> 2: no strategy\\ngoal not within 1'
    """
    why = textwrap.shorten((reason or "").removeprefix("no strategy: "), 90, placeholder=" ...")
    return head + (f"\n{why}" if why else "")


def _patrol_walls(env: Environment, query) -> str:
    """A patrol query's walls as the user named them (segments of P' or edges eK)."""
    return (f"segments {', '.join(map(str, query.sequence))}" if query.by_segment else
            f"edges {', '.join(env.edge_name(int(e)) for e in query.sequence)}")


def plot_no_patrol(part, query, reason: str = "", *, ax: Axes | None = None) -> Axes:
    """An unanswered patrol request: the environment with the requested walls drawn thick,
    titled "no strategy" and the reason (shortened to a line).

    Parameters
    ----------
    part : synth.partitioning.Partition
    query : synth.patrol_query.PatrolQuery
        The request: its walls are segments of P' or the user's edges.
    reason : str
        Why there is no patrol (the result's ``reason``).
    ax : matplotlib Axes, optional
        Where to draw; a new figure by default.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.partitioning import partition
    >>> from synth.patrol_query import PatrolQuery
    >>> ax = plot_no_patrol(partition(load_environment("square")), PatrolQuery(edges=[0, 2]))
    >>> ax.get_title(), ax.get_legend().get_texts()[-1].get_text()
    ('square: patrol of edges e0, e2: no strategy', 'requested walls')
    """
    env = part.env
    ax = plot_environment(env, partition=part, ax=ax,
                          labels="segments" if query.by_segment else "edges")
    segs = (query.sequence if query.by_segment else
            np.flatnonzero(np.isin(part.seg_edge, query.sequence)))
    # Above the inserted-vertex markers and in a colour of its own: on a map those markers
    # cover the walls.
    for k, s in enumerate(segs):
        a, b = part.seg_start[s], part.seg_end[s]
        ax.plot([a[0], b[0]], [a[1], b[1]], color="#7b2cbf", lw=4, alpha=0.85, zorder=5,
                solid_capstyle="butt", label="requested walls" if k == 0 else None)
    ax.legend(loc="best", fontsize=7)
    ax.set_title(_no_strategy_title(
        f"{env.name}: patrol of {_patrol_walls(env, query)}: no strategy", reason),
        fontsize="medium")
    return ax


def plot_patrol(G, result, *, robots: int = 60, laps: int = 6, seed: int = 0) -> Axes:
    """A patrol: robots simulated from random starts on the first segment, with random
    actions inside the stage intervals, converging to the predicted cycle (as Fig. 9).

    Without a cycle (an infeasible request) the panel is the environment with the requested
    walls drawn thick, titled "no strategy" and the reason.

    Examples
    --------
    >>> from synth.graph import bounce_graph
    >>> from synth.model_files import load_environment
    >>> from synth.patrol import plan_patrol
    >>> G = bounce_graph(load_environment("square"))
    >>> ax = plot_patrol(G, plan_patrol(G, edges=[0, 2]))
    >>> ax.get_title().splitlines()[0]
    'square: patrol of edges e0, e2: no strategy'
    """
    from synth.simulate import run_schedule

    part = G.graph["partition"]
    env = part.env
    cyc = result.cycle
    if cyc is None:
        return plot_no_patrol(part, result.query, result.reason)
    s0 = int(result.segments[0])
    lo = float(part.seg_offset[s0])
    hi = lo + float(part.seg_length[s0])
    if getattr(result, "invariant", False):  # safe only from its first invariant set
        lo, hi = lo + float(result.sets[0][0]), lo + float(result.sets[0][1])
    eps = 1e-6 * (hi - lo)
    intervals = [tuple(map(float, iv)) for iv in result.intervals] * laps
    roll = run_schedule(env, start_edge=int(part.seg_edge[s0]), start_positions=(lo + eps,
                        hi - eps), intervals=intervals, robots=robots, seed=seed)
    ax = plot_rollouts(env, roll, partition=part, labels="edges", max_robots=robots)
    pts = np.asarray(cyc.points)
    closed = np.vstack([pts, pts[:1]])
    ax.plot(*closed.T, "-", color="#264653", lw=1.2, label="predicted limit cycle")
    ax.plot(*pts.T, "o", mfc="#f4d35e", mec="#264653", ms=8, label="predicted contacts")
    ax.legend(loc="best", fontsize=7)
    ax.set_title(f"{env.name}: patrol of {_patrol_walls(env, result.query)}, "
                 f"eps = {result.required_accuracy:.4f} rad, C = {cyc.contraction:.3g}/lap")
    return ax


def plot_plans(plans, *, partition=None, robots: int = 100, seed: int = 0,
               labels: str = "edges") -> Axes:
    """Navigation plans side by side, one panel each, with simulated robots executing them.

    A feasible plan's panel shows ``robots`` rollouts of :func:`synth.certify.simulate_plan`
    and is titled with its path and required accuracy; an infeasible plan's panel shows the
    environment with the start and goal sets, titled "no strategy" and the reason.

    Parameters
    ----------
    plans : sequence of synth.plan.Plan
        At least one plan; each panel is drawn on the plan's own environment.
    partition : synth.partitioning.Partition, optional
        The partition P' (marks inserted vertices; needed for ``labels="segments"``).
    robots : int
        Robots simulated per feasible plan.
    seed : int
        Seed of the simulation (the same for every plan).
    labels : {"edges", "segments", "none"}
        What the panels label (:func:`plot_environment`); the start and goal sets are marked
        and the title names them in the query's notation.

    Returns
    -------
    matplotlib Axes
        The first panel; ``ax.figure`` is the whole figure.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> from synth.navigate import plan_navigation
    >>> G = bounce_graph(load_environment("square"))
    >>> ax = plot_plans([plan_navigation(G, 0, 2), plan_navigation(G, 0, 0)], robots=5)
    >>> len(ax.figure.axes), ax.get_title().startswith("fewest: 0 -> ")
    (2, True)
    """
    from synth.certify import simulate_plan  # the validation stage, only for figures

    fig = Figure(figsize=(7 * len(plans), 7))
    axes = fig.subplots(1, len(plans), squeeze=False)[0]
    from synth.sets import plan_set_text

    for ax, plan in zip(axes, plans, strict=True):
        query = f"{plan_set_text(plan, 'start')} -> {plan_set_text(plan, 'goal')}"
        if plan.found:
            sim = simulate_plan(plan, robots=robots, seed=seed)
            plot_rollouts(plan.environment, sim.rollout, ax=ax, partition=partition,
                          labels=labels, start=plan.start, goal=plan.goal)
            # Two lines: side by side, one line per panel ran into its neighbour's.
            ax.set_title(f"{plan.objective}: {query}\nvia segments "
                         f"{' -> '.join(map(str, plan.path))}, "
                         f"eps = {plan.required_accuracy:.4f} rad", fontsize="medium")
        else:
            plot_environment(plan.environment, partition=partition, ax=ax, labels=labels,
                             start=plan.start, goal=plan.goal)
            ax.set_title(_no_strategy_title(f"{plan.objective}: {query}: no strategy",
                                            plan.reason), fontsize="medium")
    return axes[0]


def plot_plan_simulation(plan, simulation, *, ax: Axes | None = None) -> Axes:
    """The rollouts of a plan's simulation, titled with how many robots reached the goal.

    Parameters
    ----------
    plan : synth.plan.Plan
        The plan that was simulated (its environment and objective name are drawn).
    simulation : synth.certify.PlanSimulation
        The result of :func:`synth.certify.simulate_plan` for ``plan``.
    ax : matplotlib Axes, optional
        Where to draw; a new figure by default.

    Examples
    --------
    >>> from synth.certify import simulate_plan
    >>> from synth.model_files import load_environment
    >>> from synth.graph import bounce_graph
    >>> from synth.navigate import plan_navigation
    >>> plan = plan_navigation(bounce_graph(load_environment("square")), 0, 2)
    >>> plot_plan_simulation(plan, simulate_plan(plan, robots=20)).get_title()
    'fewest: 20/20 robots reach the goal'
    """
    ax = plot_rollouts(plan.environment, simulation.rollout, ax=ax, start=plan.start,
                       goal=plan.goal)
    reached = int(simulation.reached.sum())
    if getattr(plan, "kind", "navigation") == "patrol":
        ax.set_title(f"patrol ({plan.objective}): {reached}/{simulation.robots} robots end "
                     "their laps in the cycle's set")
    else:
        ax.set_title(f"{plan.objective}: {reached}/{simulation.robots} robots reach the goal")
    return ax


def plot_localization(env: Environment, localization, *, ax: Axes | None = None) -> Axes:
    """The environment with a localisation's final pieces drawn thick in red.

    Parameters
    ----------
    env : Environment
        The environment the localisation was computed on.
    localization : synth.localization.Localization
        Its ``final`` pieces ``(edge, lo, hi)`` (arc lengths on original edges) are drawn.
    ax : matplotlib Axes, optional
        Where to draw; a new figure by default.

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> from synth.localization import localize
    >>> env = load_environment("square")
    >>> loc = localize(env, [(0, 0.0, 100.0)], epsilon=1.0)
    >>> ax = plot_localization(env, loc)
    >>> len(ax.lines) - 1 == len(loc.final)  # one line is the vertex markers
    True
    """
    ax = plot_environment(env, ax=ax)
    for e, a, b in localization.final:
        t = (env.edge_end[e] - env.edge_start[e]) / env.edge_length[e]
        p, q = env.edge_start[e] + t * a, env.edge_start[e] + t * b
        ax.plot([p[0], q[0]], [p[1], q[1]], color="crimson", lw=4)
    loc = localization
    if loc.found:
        ax.set_title(f"{env.name}: localised to {len(loc.final)} piece(s) of at most "
                     f"{loc.epsilon:g} after {loc.bounces} bounces", fontsize="medium")
    else:  # the pieces drawn are where the search stopped, not a guarantee
        n = len(loc.final)
        ax.set_title(_no_strategy_title(
            f"{env.name}: localisation to {loc.epsilon:g}: no strategy ({loc.status})"
            + (f"; {n} piece(s) drawn where it stopped" if n else ""), loc.reason),
            fontsize="medium")
    return ax


def png_bytes(ax: Axes, dpi: int = 80) -> bytes:
    """The figure of ``ax`` as PNG bytes (what a notebook shows for ``_repr_png_``).

    Examples
    --------
    >>> from synth.model_files import load_environment
    >>> png_bytes(plot_environment(load_environment("square")))[:4]
    b'\\x89PNG'
    """
    import io

    buf = io.BytesIO()
    ax.figure.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return buf.getvalue()


def environment_png(env: Environment) -> bytes:
    """PNG of the environment with its edge ids (``Environment._repr_png_``)."""
    return png_bytes(plot_environment(env))


def graph_png(G) -> bytes:
    """PNG of a bounce graph: its partition and safe graph (``BounceGraph._repr_png_``)."""
    return png_bytes(plot_analysis(G), dpi=60)


def plan_png(plan) -> bytes:
    """PNG of a plan: its environment, start and goal sets and 50 simulated robots
    (``Plan._repr_png_``)."""
    if plan.found:
        from synth.certify import simulate_plan

        sim = simulate_plan(plan, robots=50, seed=0)
        ax = plot_plan_simulation(plan, sim)
    else:
        ax = plot_environment(plan.environment, start=plan.start, goal=plan.goal)
        ax.set_title(f"{plan.objective}: no strategy ({plan.status})")
    return png_bytes(ax)


def save_figure(fig: Figure, path) -> Path:
    """Write ``fig`` as PNG, SVG or PDF, chosen by the suffix of ``path``; returns the path.

    Raises
    ------
    InvalidQueryError
        The suffix is not .png, .svg or .pdf, or the file cannot be written.

    Examples
    --------
    >>> import tempfile, os
    >>> from synth.model_files import load_environment
    >>> ax = plot_environment(load_environment("square"))
    >>> out = save_figure(ax.figure, os.path.join(tempfile.mkdtemp(), "square.svg"))
    >>> out.suffix
    '.svg'
    """
    path = Path(path)
    fmt = _SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise InvalidQueryError(
            f"{path}: cannot write a figure with suffix {path.suffix or '(none)'!r} "
            "(use .png, .svg or .pdf)"
        )
    try:
        fig.savefig(path, format=fmt, dpi=150, bbox_inches="tight")
    except OSError as exc:
        raise InvalidQueryError(f"{path}: cannot write figure ({exc.strerror or exc})") from None
    finally:
        plt.close(fig)  # harmless for Figure() objects, frees pyplot ones
    return path


def plot_map_import(imp: MapImport, *, ax=None, title: str | None = None):
    """Draw the imported polygon over the map image, axes in map metres; returns the Axes.

    Free pixels are white, unknown grey, occupied black; the outer ring is blue, holes red.
    With a non-zero yaw the image is drawn unrotated (origin at its lower-left corner) and
    the polygon is rotated back onto it, so the two always line up.
    """
    grid = imp.grid
    h, w = grid.shape
    if ax is None:
        fig = Figure(figsize=(7, 7 * h / max(w, 1)))
        ax = fig.add_subplot()
    shade = np.array([255, 0, 205], dtype=np.uint8)[grid.cells]
    x0, y0 = grid.origin[:2]
    r = grid.resolution
    yaw = grid.origin[2]
    ax.imshow(shade, cmap="gray", vmin=0, vmax=255, extent=(x0, x0 + w * r, y0, y0 + h * r),
              interpolation="nearest", origin="upper")

    def draw(ring, color):
        xy = np.asarray(ring, dtype=float)
        if yaw != 0.0:  # the image is drawn unrotated: rotate the polygon back onto it
            xy = grid.to_pixel(xy) * r + np.asarray([x0, y0])
        xy = np.vstack([xy, xy[:1]])
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=0.8)

    draw(imp.env.outer, "tab:blue")
    for hole in imp.env.holes:
        draw(hole, "tab:red")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or (f"{imp.env.name}: {imp.env.n_edges} vertices, "
                           f"{len(imp.env.holes)} holes, Hausdorff {imp.hausdorff:.3g} m"))
    return ax


def plot_plans_on_map(imp: MapImport, plans) -> Axes:
    """Navigation plans over their map image side by side, one panel each
    (:func:`plot_plan_on_map`), titled as :func:`plot_plans` titles them: the objective, the
    query in its own notation, and the bounces and required accuracy, or "no strategy" and
    the reason.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from synth.graph import bounce_graph
    >>> from synth.map_import import import_map
    >>> from synth.navigate import plan_navigation
    >>> from synth.occupancy import write_map
    >>> cells = np.ones((8, 8), np.uint8); cells[1:-1, 1:-1] = 0
    >>> imp = import_map(write_map(Path(tempfile.mkdtemp()) / "box.yaml", cells, 0.5))
    >>> G = bounce_graph(imp.env)
    >>> ax = plot_plans_on_map(imp, [plan_navigation(G, "e0", "e2"),
    ...                              plan_navigation(G, "e0", "e0", max_bounces=1)])
    >>> len(ax.figure.axes), [a.get_title().split(":")[0] for a in ax.figure.axes]
    (2, ['fewest', 'fewest'])
    """
    from synth.sets import plan_set_text

    h, w = imp.grid.shape
    fig = Figure(figsize=(7 * len(plans), 7 * h / max(w, 1)))
    axes = fig.subplots(1, len(plans), squeeze=False)[0]
    for ax, plan in zip(axes, plans, strict=True):
        query = f"{plan_set_text(plan, 'start')} -> {plan_set_text(plan, 'goal')}"
        if plan.found:
            title = (f"{plan.objective}: {query}, {plan.bounces} bounce(s), "
                     f"eps = {plan.required_accuracy:.4f} rad")
        else:
            title = _no_strategy_title(f"{plan.objective}: {query}: no strategy", plan.reason)
        plot_plan_on_map(imp, plan.to_dict(), ax=ax, title=title)
        ax.title.set_fontsize("medium")
    return axes[0]


def plot_plan_on_map(imp: MapImport, plan: dict, *, run=None, ax=None,
                     title: str | None = None):
    """A plan over its map image, axes in map metres: the imported polygon
    (:func:`plot_map_import`), the plan environment's rings (eroded for a disc) dashed, each
    stage's middle ray, and, given a :class:`synth.grid_sim.GridPlanRun`, the robots' contact
    points on the grid (green: reached the goal, red: missed a wall). Maps without yaw only
    (the contacts are drawn in the map frame).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from synth.map_import import import_map
    >>> from synth.occupancy import write_map
    >>> cells = np.ones((6, 8), np.uint8); cells[1:-1, 1:-1] = 0
    >>> imp = import_map(write_map(Path(tempfile.mkdtemp()) / "box.yaml", cells, 0.5))
    >>> ax = plot_plan_on_map(imp, {"environment": imp.env.to_dict(), "stages": []})
    >>> ax.get_xlabel(), ax.get_ylabel()
    ('x (m)', 'y (m)')
    """
    from synth.robot import plan_geojson  # a helper stage before the figures

    ax = plot_map_import(imp, ax=ax, title=title or "")
    env = plan["environment"]
    for ring in [env["outer"], *env.get("holes", [])]:
        xy = np.vstack([ring, ring[:1]])
        ax.plot(xy[:, 0], xy[:, 1], color="tab:gray", lw=0.6, ls="--")
    for f in plan_geojson(plan)["features"]:
        role = f["properties"]["role"]
        if role in ("stage", "start", "goal"):
            xy = np.asarray(f["geometry"]["coordinates"])
            style = {"stage": ("tab:orange", 1.2), "start": ("tab:green", 3.0),
                     "goal": ("tab:purple", 3.0)}[role]
            ax.plot(xy[:, 0], xy[:, 1], color=style[0], lw=style[1])
    if run is not None:
        ok = run.failed_stage < 0
        for mask, color in ((ok, "tab:green"), (~ok, "tab:red")):
            pts = run.contacts[mask].reshape(-1, 2)
            pts = pts[np.isfinite(pts).all(axis=1)]
            if len(pts):
                ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color=color)
        if title is None:
            ax.set_title(f"{run.failures}/{run.robots} robots missed a wall on the grid")
    return ax
