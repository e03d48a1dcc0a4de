"""Regenerate the figures of docs/ (python docs/figures/make_figures.py)."""

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Arc

from synth.generate import random_star
from synth.model_files import load_environment
from synth.plot import plot_environment, save_figure

HERE = Path(__file__).resolve().parent


def angle_convention() -> None:
    fig = Figure(figsize=(6, 3.2))
    ax = fig.add_subplot()
    ax.fill_between([-0.5, 4.5], 0, 2.2, color="#eef3f8")
    ax.annotate("", xy=(4, 0), xytext=(0, 0),
                arrowprops={"arrowstyle": "-|>", "lw": 2, "color": "#1f2d3d"})
    ax.text(0, -0.25, "segment start", ha="center", fontsize=8)
    ax.text(4, -0.25, "segment end", ha="center", fontsize=8)
    x, th = 1.5, 0.9
    d = np.array([np.cos(th), np.sin(th)]) * 1.8
    ax.annotate("", xy=(x + d[0], d[1]), xytext=(x, 0),
                arrowprops={"arrowstyle": "-|>", "lw": 1.5, "color": "#e07a1f"})
    ax.add_patch(Arc((x, 0), 1.0, 1.0, theta1=0, theta2=np.degrees(th), color="#e07a1f"))
    ax.text(x + 0.62, 0.22, "θ", color="#e07a1f", fontsize=12)
    ax.text(x - 0.1, -0.25, "position s (arc length)", ha="left", fontsize=8)
    ax.text(2.6, 1.7, "free space (left of the directed boundary)", fontsize=8)
    ax.text(0.1, 0.9, "θ → 0: along the segment\nθ → π: back towards its start", fontsize=7)
    ax.set_xlim(-0.6, 4.6)
    ax.set_ylim(-0.5, 2.3)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title("an action θ ∈ (0, π), counter-clockwise from the segment's direction")
    save_figure(fig, HERE / "angle_convention.png")


def office() -> None:
    fig = Figure(figsize=(9, 7))
    ax = fig.add_subplot()
    plot_environment(load_environment("office"), ax=ax)
    ax.set_title("office: the user's edge ids eK (input vertex K to K+1)")
    save_figure(fig, HERE / "office_edges.png")


def star() -> None:
    fig = Figure(figsize=(9, 9))
    ax = fig.add_subplot()
    plot_environment(random_star(1000, irregularity=0.3, spikiness=0.2, seed=1), ax=ax,
                     fontsize=6)
    ax.set_title("random star, 1000 vertices: edge ids eK, thinned so none overlap")
    save_figure(fig, HERE / "star1000_edges.png")


if __name__ == "__main__":
    angle_convention()
    office()
    star()
