"""Figures of flown missions and reach tubes (matplotlib, imported lazily)."""

from __future__ import annotations

import numpy as np


def _pyplot():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "cairo"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def ellipse_points(center, shape, count: int = 64) -> np.ndarray:
    """(count, 2) points on the boundary of the 2-D ellipsoid E(center, shape)."""
    eigenvalues, eigenvectors = np.linalg.eigh(np.asarray(shape, dtype=float))
    angles = np.linspace(0.0, 2.0 * np.pi, count)
    circle = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return np.asarray(center) + (circle * np.sqrt(np.maximum(eigenvalues, 0.0))) @ eigenvectors.T


def draw_obstacles(axes, scenario, *, label: bool = True) -> None:
    """Red dots at the obstacles, with their radius plus the vehicle's dashed."""
    for i, (x, y, radius) in enumerate(scenario.obstacles):
        axes.plot(x, y, "o", color="red", markersize=6,
                  label="obstacle" if label and i == 0 else None)
        reach = radius + scenario.vehicle.radius
        if reach > 0:
            angles = np.linspace(0.0, 2.0 * np.pi, 64)
            axes.plot(x + reach * np.cos(angles), y + reach * np.sin(angles), "--",
                      color="red", linewidth=0.8)


def draw_tube_positions(axes, tube, *, every: int = 10, until: float | None = None,
                        color="tab:orange", alpha: float = 0.25, label=None) -> None:
    """Position reach sets R_p of ``tube`` (every ``every``-th sample up to ``until``)."""
    _fill_tube_sets(axes, tube, tube.position, every=every, until=until, color=color,
                    alpha=alpha, label=label)


def _fill_tube_sets(axes, tube, project, *, every, until, color, alpha, label) -> None:
    """Fills the planar sets ``project(k)`` of every ``every``-th sample k of ``tube``
    up to ``until``; only the first carries ``label``."""
    for k in range(0, len(tube), every):
        if until is not None and tube.times[k] > until + 1e-9:
            break
        set_k = project(k)
        points = ellipse_points(set_k.center, set_k.shape)
        axes.fill(points[:, 0], points[:, 1], color=color, alpha=alpha, linewidth=0,
                  label=label if k == 0 else None)


def draw_mission(axes, result, *, tubes: bool = True, title: str | None = None) -> None:
    """Desired (red) and actual (blue) paths, obstacles and 'x' at the checks (Fig. 5)."""
    if tubes:
        for i, record in enumerate(result.records):
            if record.tube is not None:
                draw_tube_positions(axes, record.tube, until=record.next_time,
                                    label="reach tube R_p" if i == 0 else None)
    planned = result.planned_positions
    axes.plot(planned[:, 0], planned[:, 1], "-", color="red", linewidth=1.2,
              label="desired p_tau")
    axes.plot(result.states[:, 0], result.states[:, 1], ":", color="tab:blue",
              linewidth=1.8, label="actual")
    draw_obstacles(axes, result.scenario)
    checks = result.check_positions
    if len(checks):
        axes.plot(checks[:, 0], checks[:, 1], "x", color="black", markersize=8,
                  markeredgewidth=1.5, label=f"check{'s' if result.checks != 1 else ''} ({result.checks})")
    goals = result.scenario.mission.goals
    axes.plot(goals[:, 0], goals[:, 1], "s", color="green", markersize=5,
              fillstyle="none", label="goals")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_aspect("equal", adjustable="datalim")
    axes.grid(True, linewidth=0.3)
    axes.set_title(title or f"{result.scenario.name}, {result.mode}: "
                   f"{result.checks} checks, max drift {100 * result.max_drift:.1f} cm")


def plot_mission(result, path) -> None:
    """Writes the path, plan, obstacles, check marks and tubes of ``result`` to ``path``."""
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(7, 6.5))
    draw_mission(axes, result)
    axes.legend(loc="best", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


# --- Helpers for the paper's figures (analysis/figures.py) ----------------------


def pyplot():
    """matplotlib.pyplot on a non-interactive backend (Agg unless a file backend
    is already chosen), imported only when a figure is drawn."""
    return _pyplot()


def draw_tube_velocities(axes, tube, *, every: int = 10, until: float | None = None,
                         color="tab:orange", alpha: float = 0.25, label=None) -> None:
    """Velocity reach sets R_v of ``tube`` in the (v_x, v_y) plane (Fig. 3(b))."""
    _fill_tube_sets(axes, tube, tube.velocity, every=every, until=until, color=color,
                    alpha=alpha, label=label)


def tube_interval(tube, dimension: int, *, until: float | None = None):
    """The projection of each reach set of ``tube`` on one state coordinate.

    The projection of E(c, Q) on the axis e_i is the interval
    c_i +- sqrt(Q_ii), exactly (the support function in the directions +-e_i).

    Args:
        tube: a ``ReachTube``.
        dimension: 0..3 for x, y, v_x, v_y.
        until: drop the samples after this time.

    Returns:
        ``(times, lower, upper)`` arrays.
    """
    times = tube.times
    keep = np.ones(len(times), dtype=bool) if until is None else times <= until + 1e-9
    centers = tube.centers[keep, dimension]
    half_widths = np.sqrt(np.maximum(tube.shapes[keep, dimension, dimension], 0.0))
    return times[keep], centers - half_widths, centers + half_widths


def draw_tube_interval(axes, tube, dimension: int, *, until: float | None = None,
                       color="tab:orange", alpha: float = 0.35, label=None) -> None:
    """The band of ``tube_interval`` against time (Fig. 6)."""
    times, lower, upper = tube_interval(tube, dimension, until=until)
    axes.fill_between(times, lower, upper, color=color, alpha=alpha, linewidth=0,
                      label=label)


def plot_histograms(path, panels, *, title: str | None = None) -> None:
    """Writes overlaid histograms, two panels per row.

    Args:
        path: the output file (.png, .svg, .pdf).
        panels: a list of dicts with ``series`` (label -> 1-D values), ``xlabel``,
            optional ``bins`` (int or edges), ``integer`` (bool: one bin per
            integer value) and ``lines`` (label -> x of a vertical marker).
        title: a figure title.
    """
    plt = _pyplot()
    columns = min(len(panels), 2)
    rows = -(-len(panels) // columns)
    figure, axes_grid = plt.subplots(rows, columns, figsize=(6.0 * columns, 4.0 * rows),
                                     squeeze=False)
    axes_row = axes_grid.ravel()
    for unused in axes_row[len(panels):]:
        unused.set_visible(False)
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    for axes, panel in zip(axes_row, panels):
        series = {label: np.asarray(values, dtype=float)
                  for label, values in panel["series"].items() if len(values)}
        if not series:
            continue
        values = np.concatenate(list(series.values()))
        if panel.get("integer"):
            bins = np.arange(np.floor(values.min()) - 0.5, np.ceil(values.max()) + 1.5)
        else:
            bins = panel.get("bins", 30)
            if isinstance(bins, int):
                low, high = float(values.min()), float(values.max())
                if high <= low:
                    high = low + 1.0
                bins = np.linspace(low, high, bins + 1)
        for color, (label, data) in zip(colors, series.items()):
            axes.hist(data, bins=bins, alpha=0.55, color=color, label=f"{label} ({len(data)})")
        for i, (label, x) in enumerate(panel.get("lines", {}).items()):
            axes.axvline(x, color="black", linestyle=("--", ":", "-.")[i % 3],
                         linewidth=1.0, label=label)
        axes.set_xlabel(panel["xlabel"])
        axes.set_ylabel("flights")
        axes.grid(True, linewidth=0.3)
        axes.legend(fontsize=8)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
