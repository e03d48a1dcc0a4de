"""Figures of a sweep (``synth report``): Fig. 15/16 heat maps, accuracy CDFs, gains.

Every function takes the plain aggregates of :mod:`synth.sweep_report` and returns a new
``matplotlib.figure.Figure`` (no pyplot, so no global state, and no backend chosen here).

Examples
--------
>>> fig = heatmaps_figure({"mean_unreachable": [[0.0, 0.01], [0.02, 0.03]]},
...                       irregularity=[0.1, 0.4], spikiness=[0.1, 0.5], title="demo")
>>> len(fig.axes) >= 1
True
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

__all__ = ["heatmaps_figure", "accuracy_cdf_figure", "answerable_figure", "gain_figure",
           "PANELS"]

#: Heat-map panels: aggregate name -> (title, number format).
PANELS = {
    "mean_unreachable": ("mean unreachable fraction (Fig. 15)", "{:.4f}"),
    "worst_unreachable": ("worst unreachable fraction", "{:.4f}"),
    "mean_scc": ("mean SCC (Fig. 16)", "{:.1f}"),
    "mean_wcc": ("mean WCC (Fig. 16)", "{:.2f}"),
}


def heatmaps_figure(grids: dict, *, irregularity, spikiness, title: str) -> Figure:
    """One heat map per grid (rows irregularity, columns spikiness), values written in.

    Parameters
    ----------
    grids : dict
        Name (a key of :data:`PANELS`) -> 2-D list, rows irregularity, None for empty cells.
    irregularity, spikiness : sequence of float
        Row and column values.
    title : str
    """
    names = [k for k in PANELS if k in grids]
    fig = Figure(figsize=(3.6 * len(names), 3.4), layout="constrained")
    for k, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), k + 1)
        a = np.array([[np.nan if v is None else v for v in row] for row in grids[name]], float)
        im = ax.imshow(a, origin="lower", cmap="viridis", aspect="auto")
        fig.colorbar(im, ax=ax, shrink=0.8)
        fmt = PANELS[name][1]
        for (i, j), v in np.ndenumerate(a):
            if math.isfinite(v):
                ax.text(j, i, fmt.format(v), ha="center", va="center", fontsize=6.5,
                        color="white" if v < np.nanmean(a) else "black")
        ax.set_xticks(range(len(spikiness)), [f"{s:g}" for s in spikiness], fontsize=7)
        ax.set_yticks(range(len(irregularity)), [f"{i:.3g}" for i in irregularity], fontsize=7)
        ax.set_xlabel("spikiness")
        ax.set_ylabel("irregularity")
        ax.set_title(PANELS[name][0], fontsize=9)
    fig.suptitle(title, fontsize=10)
    return fig


def accuracy_cdf_figure(accuracies: dict, totals: dict) -> Figure:
    """CDF of the best achievable required accuracy ε per objective (log axis).

    The curve of an objective ends at the share of its queries that have a strategy, so
    the gap to 1 is the infeasible share.
    """
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.add_subplot()
    for obj, acc in accuracies.items():
        if not totals.get(obj):
            continue
        x = np.sort(np.asarray(acc, float))
        y = np.arange(1, len(x) + 1) / totals[obj]
        ax.step(x, y, where="post", label=f"{obj} ({len(x)}/{totals[obj]} answered)")
    ax.set_xscale("log")
    ax.set_xlabel("best required accuracy ε (rad)")
    ax.set_ylabel("share of queries with ε ≤ x")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("best accuracy per objective", fontsize=9)
    return fig


def answerable_figure(accuracies: dict, totals: dict, eps) -> Figure:
    """Share of queries answerable by a robot of accuracy ε (plan needs ε or less), over ε."""
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.add_subplot()
    eps = np.asarray(eps, float)
    for obj, acc in accuracies.items():
        if not totals.get(obj):
            continue
        a = np.asarray(acc, float)
        ax.plot(eps, [(a >= e).sum() / totals[obj] for e in eps], label=obj)
    ax.set_xscale("log")
    ax.set_xlabel("robot's accuracy ε (rad)")
    ax.set_ylabel("share of queries answerable")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("queries answerable at accuracy ε", fontsize=9)
    return fig


def gain_figure(ratios: dict) -> Figure:
    """Sorted per-query ratios of accuracy (e.g. widest / fewest), log scale, 1 marked."""
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.add_subplot()
    for name, r in ratios.items():
        r = np.sort(np.asarray(r, float))
        if len(r):
            ax.plot(np.linspace(0, 1, len(r)), r, label=f"{name} (median {np.median(r):.2f})")
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("share of queries (sorted)")
    ax.set_ylabel("accuracy ratio")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("gain in tolerated error", fontsize=9)
    return fig
