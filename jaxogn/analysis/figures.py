"""Figures of ``jaxogn report``: each function draws one PNG from plain arrays.

Figures are built on ``matplotlib.figure.Figure`` (Agg canvas, no pyplot), so drawing
them touches no global matplotlib state. A ``Style`` per method (colour, line style,
marker) is passed in by the caller, so one method looks the same in every figure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import patheffects
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Annulus, Circle, Patch, Rectangle

from jaxogn.analysis.stats import Estimate

DPI = 130
STEPS_LABEL = "environment steps per seed (thousands)"
SUCCESS_COLOUR, FAILURE_COLOUR = "tab:purple", "tab:orange"
AREA_COLOUR, GOAL_COLOUR, RISK_COLOUR = "tab:blue", "tab:green", "#f4a6c8"
OBSTACLE_COLOUR = "dimgrey"
#: Point-estimate ticks: black with a white outline, visible on any bar colour.
TICK = dict(
    color="black",
    linewidth=1.5,
    path_effects=[patheffects.withStroke(linewidth=3.5, foreground="white")],
)


@dataclass(frozen=True)
class Style:
    """How one method is drawn."""

    colour: str
    linestyle: str = "-"
    marker: str = "o"


@dataclass(frozen=True)
class Band:
    """A curve with a shaded band: x (n,), centre, low, high (n,)."""

    x: np.ndarray
    centre: np.ndarray
    low: np.ndarray
    high: np.ndarray


def aggregates_figure(
    estimates: Mapping[str, Estimate], names: Sequence[str], styles: Mapping[str, Style], path: Path
) -> Path:
    """rliable-style interval plot: one panel per aggregate (``names``), one row per method.

    A bar spans the 95 % CI, a black tick marks the point estimate. Methods are listed
    top to bottom in the order of ``estimates``.
    """
    methods = list(estimates)
    fig = Figure(
        figsize=(3.0 * len(names) + 1.5, 0.45 * len(methods) + 1.8), dpi=DPI, layout="constrained"
    )
    axes = fig.subplots(1, len(names), sharey=True)
    y = np.arange(len(methods))[::-1]
    for i, (ax, name) in enumerate(zip(np.atleast_1d(axes), names, strict=True)):
        for row, m in zip(y, methods, strict=True):
            e = estimates[m]
            ax.barh(
                row,
                e.high[i] - e.low[i],
                left=e.low[i],
                height=0.6,
                color=styles[m].colour,
                alpha=0.75,
            )
            ax.vlines(e.point[i], row - 0.3, row + 0.3, **TICK)
        ax.set_title(name + (" (lower is better)" if name == "Optimality gap" else ""))
        ax.set_xlabel("normalised score")
        ax.grid(axis="x", alpha=0.3)
        ax.set_yticks(y, methods)
    fig.suptitle("Aggregate normalised score at the last checkpoint (95 % bootstrap CI)")
    return _save(fig, path)


def bands_figure(
    bands: Mapping[str, Band],
    styles: Mapping[str, Style],
    path: Path,
    *,
    title: str,
    xlabel: str,
    ylabel: str,
    ylim: tuple[float, float] | None = None,
    markers: bool = True,
) -> Path:
    """One axes of curves with shaded bands (IQM curves, performance profiles)."""
    fig = Figure(figsize=(6.4, 4.2), dpi=DPI)
    ax = fig.subplots()
    for m, band in bands.items():
        _draw_band(ax, band, styles[m], m, markers)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return _save(fig, path)


def navigation_figure(
    panels: Sequence[tuple[str, Mapping[str, Band], tuple[float, float]]],
    styles: Mapping[str, Style],
    path: Path,
    *,
    title: str,
) -> Path:
    """Side-by-side panels (ylabel, method -> mean +/- std band, ylim) over env steps."""
    fig = Figure(figsize=(4.2 * len(panels), 3.9), dpi=DPI, layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (ylabel, bands, ylim) in zip(axes, panels, strict=True):
        for m, band in bands.items():
            _draw_band(ax, band, styles[m], m, True)
        ax.set_xlabel(STEPS_LABEL)
        ax.set_ylabel(ylabel)
        ax.set_ylim(*ylim)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4))
    fig.suptitle(title)
    return _save(fig, path)


def improvement_figure(
    estimates: Mapping[tuple[str, str], Estimate], styles: Mapping[str, Style], path: Path
) -> Path:
    """Probability of improvement P(X > Y) per pair: X on the left, Y on the right."""
    pairs = list(estimates)
    fig = Figure(figsize=(7.0, 0.55 * len(pairs) + 1.5), dpi=DPI, layout="constrained")
    ax = fig.subplots()
    y = np.arange(len(pairs))[::-1]
    for row, (x_m, y_m) in zip(y, pairs, strict=True):
        e = estimates[(x_m, y_m)]
        ax.barh(row, e.high - e.low, left=e.low, height=0.6, color=styles[x_m].colour, alpha=0.75)
        ax.vlines(e.point, row - 0.3, row + 0.3, **TICK)
    ax.axvline(0.5, color="grey", linestyle="--", linewidth=1)
    ax.set_xlim(0.0, 1.0)
    ax.set_yticks(y, [x for x, _ in pairs])
    right = ax.twinx()
    right.set_ylim(ax.get_ylim())
    right.set_yticks(y, [y_ for _, y_ in pairs])
    ax.set_ylabel("algorithm X")
    right.set_ylabel("algorithm Y")
    ax.set_xlabel("P(X > Y): probability that X scores higher than Y on a target")
    ax.grid(axis="x", alpha=0.3)
    ax.set_title("Probability of improvement (95 % bootstrap CI)")
    return _save(fig, path)


@dataclass(frozen=True)
class Arena:
    """Geometry drawn under trajectories, m: flight-area corners, the task's radii
    (risk distance D_risk, goal distance D_g, goal zone's outer radius), start."""

    low: np.ndarray
    high: np.ndarray
    d_risk: float
    d_goal: float
    goal_outer: float
    start: np.ndarray


def trajectories_figure(
    arena: Arena,
    target: np.ndarray,
    positions: np.ndarray,
    valid: np.ndarray,
    success: np.ndarray,
    path: Path,
    *,
    title: str,
    obstacles: np.ndarray | None = None,
) -> Path:
    """Top (x, y) and side (x, z) views of all trials towards one target.

    Args:
        target (3,); positions (trials, T, 3) after each agent step; valid (trials, T)
        steps before the episode ended; success (trials,); obstacles (trials, count, 3)
        the cylinders (x, y, radius) m of each trial (obstacles variant), drawn as
        circles from above and as floor-to-ceiling bands from the side.
    """
    fig = Figure(figsize=(11.0, 5.2), dpi=DPI, layout="constrained")
    top, side = fig.subplots(1, 2)
    views = ((top, (0, 1), "top view", "y (m)"), (side, (0, 2), "side view", "z (m)"))
    for ax, (i, j), name, ylabel in views:
        lo, hi = arena.low[[i, j]], arena.high[[i, j]]
        ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, edgecolor=AREA_COLOUR, linewidth=1.5))
        centre = target[[i, j]]
        ring = arena.goal_outer - arena.d_risk
        ax.add_patch(Annulus(centre, arena.goal_outer, ring, color=GOAL_COLOUR, alpha=0.15))
        ax.add_patch(Circle(centre, arena.goal_outer, fill=False, edgecolor=GOAL_COLOUR))
        ax.add_patch(Circle(centre, arena.d_risk, color=RISK_COLOUR, alpha=0.8))
        extent = [lo, hi, centre - arena.goal_outer, centre + arena.goal_outer]
        for x, y, r in [] if obstacles is None else obstacles.reshape(-1, 3):
            if abs(x) > 100:  # parked (not placed) cylinders
                continue
            if j == 1:
                ax.add_patch(Circle((x, y), r, color=OBSTACLE_COLOUR, alpha=0.35, linewidth=0))
            else:
                height = hi[1] - lo[1]
                ax.add_patch(
                    Rectangle((x - r, lo[1]), 2 * r, height, color=OBSTACLE_COLOUR, alpha=0.2)
                )
        for k in range(positions.shape[0]):
            pts = np.concatenate([arena.start[None], positions[k][valid[k]]])[:, [i, j]]
            colour = SUCCESS_COLOUR if success[k] else FAILURE_COLOUR
            ax.plot(pts[:, 0], pts[:, 1], color=colour, linewidth=1.1, alpha=0.8)
            ax.plot(*pts[-1], marker="o" if success[k] else "x", color=colour, markersize=5)
            extent.append(pts.min(0))
            extent.append(pts.max(0))
        ax.plot(*arena.start[[i, j]], marker="^", color="black", markersize=8, zorder=5)
        ax.plot(*centre, marker="*", color="darkgreen", markersize=12, zorder=5)
        low, high = np.min(extent, 0) - 0.1, np.max(extent, 0) + 0.1
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(ylabel)
        ax.set_title(name)
        ax.grid(alpha=0.3)
    n_ok = int(np.sum(success))
    handles = [
        Line2D([], [], color=SUCCESS_COLOUR, label=f"success ({n_ok})"),
        Line2D([], [], color=FAILURE_COLOUR, label=f"failure ({len(success) - n_ok})"),
        Line2D([], [], marker="^", color="black", linestyle="none", label="start"),
        Line2D([], [], marker="o", color="grey", linestyle="none", label="end of a success"),
        Line2D([], [], marker="x", color="grey", linestyle="none", label="end of a failure"),
        Line2D(
            [], [], marker="*", color="darkgreen", markersize=12, linestyle="none", label="target"
        ),
        Patch(
            facecolor=GOAL_COLOUR,
            alpha=0.3,
            edgecolor=GOAL_COLOUR,
            label=f"goal zone ({arena.d_risk:.2f}-{arena.goal_outer:.2f} m, "
            f"D_g = {arena.d_goal:.3g} m)",
        ),
        Patch(facecolor=RISK_COLOUR, label=f"risk zone (< {arena.d_risk:.2f} m)"),
        Patch(fill=False, edgecolor=AREA_COLOUR, label="flight area"),
    ]
    if obstacles is not None:
        handles.append(Patch(facecolor=OBSTACLE_COLOUR, alpha=0.35, label="obstacles"))
    fig.legend(handles=handles, loc="outside right center")
    fig.suptitle(title)
    return _save(fig, path)


def _draw_band(ax, band: Band, style: Style, label: str, markers: bool) -> None:
    ax.plot(
        band.x,
        band.centre,
        color=style.colour,
        linestyle=style.linestyle,
        marker=style.marker if markers else None,
        markersize=4,
        label=label,
    )
    ax.fill_between(band.x, band.low, band.high, color=style.colour, alpha=0.2, linewidth=0)


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    return path
