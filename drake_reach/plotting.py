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


def draw_obstacles(axes, scenario, *, label: bool = True, static_only: bool = False) -> None:
    """Red dots at the obstacles, with their radius plus the vehicle's dashed (the
    moving ones where they are at t = 0, unless ``static_only``)."""
    shown = [row for row, moving in zip(scenario.obstacles, scenario.moving)
             if not (static_only and moving)]
    for i, (x, y, radius) in enumerate(shown):
        axes.plot(x, y, "o", color="red", markersize=6,
                  label="obstacle" if label and i == 0 else None)
        reach = radius + scenario.vehicle.radius
        if reach > 0:
            angles = np.linspace(0.0, 2.0 * np.pi, 64)
            axes.plot(x + reach * np.cos(angles), y + reach * np.sin(angles), "--",
                      color="red", linewidth=0.8)


def moving_obstacle_positions(result, time: float) -> np.ndarray:
    """(m, 2) the moving obstacles' true positions at ``time``, interpolated in
    their log (``MissionResult.obstacle_positions``); (0, 2) without them."""
    if result.obstacle_positions is None:
        return np.zeros((0, 2))
    track = result.obstacle_positions
    return np.array([[np.interp(time, result.obstacle_times, track[:, j, i])
                      for i in range(2)] for j in range(track.shape[1])])


def closest_approach(result) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Per moving obstacle, ``(time, position, vehicle)``: its true position when it
    came closest to the vehicle, and the vehicle's then (logged instants of the
    obstacles; the vehicle's log interpolated)."""
    if result.obstacle_positions is None:
        return []
    vehicle = np.stack([np.interp(result.obstacle_times, result.times, result.states[:, i])
                        for i in range(2)], axis=1)
    approaches = []
    for j in range(result.obstacle_positions.shape[1]):
        track = result.obstacle_positions[:, j]
        k = int(np.argmin(np.linalg.norm(track - vehicle, axis=1)))
        approaches.append((float(result.obstacle_times[k]), track[k].copy(), vehicle[k]))
    return approaches


def draw_moving_obstacles(axes, result, *, label: bool = True) -> None:
    """Each moving obstacle's true path (dashed), and its disc, radius plus the
    vehicle's, where it came closest to the vehicle (and the vehicle then)."""
    if result.obstacle_positions is None:
        return
    scenario = result.scenario
    radii = scenario.obstacles[scenario.moving, 2] + scenario.vehicle.radius
    for j, (time, position, near) in enumerate(closest_approach(result)):
        first = label and j == 0
        track = result.obstacle_positions[:, j]
        axes.plot(track[:, 0], track[:, 1], "--", color="red", linewidth=0.9,
                  label="moving obstacle's true path" if first else None)
        axes.plot(*ellipse_points(position, radii[j]**2 * np.eye(2)).T, "-", color="red",
                  linewidth=1.0, label=f"... at its closest approach (t = {time:.2f} s)"
                  if first else None)
        axes.plot([near[0], position[0]], [near[1], position[1]], ":", color="red",
                  linewidth=0.8)
        axes.plot(*near, "o", color="tab:blue", markersize=6, fillstyle="none",
                  label="the vehicle then" if first else None)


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


#: The mode whose checks promise the lambda_d corridor (eq. 5 is only tested there).
CORRIDOR_MODES = ("safety-liveness",)

#: Marker colour of a check, by why it was made (the reason of the check before it).
REASON_COLORS = {
    "start": "black",
    "collision": "tab:red",
    "deviation": "tab:purple",
    "horizon": "tab:green",
    "goal": "tab:olive",
    "forced": "magenta",
    "deadline": "tab:brown",
    "rate": "dimgray",
    "monitor": "tab:cyan",
}


def plan_segments(result):
    """``[(record_index, times, positions)]``: each plan over the interval it was in
    force (from its start to the next plan's start, or the flight's end)."""
    records = result.records
    starts = [(i, r.plan_start_time) for i, r in enumerate(records) if r.plan is not None]
    end = float(result.times[-1])
    segments = []
    for j, (i, start) in enumerate(starts):
        stop = starts[j + 1][1] if j + 1 < len(starts) else end
        if stop <= start:
            continue
        times = np.linspace(start, stop, max(2, int(np.ceil((stop - start) / 0.02)) + 1))
        positions = records[i].plan.trajectory.evaluate(times)[0]
        segments.append((i, times, positions))
    return segments


def band_path(polylines, half_width: float, *, spacing: float = 0.02, count: int = 48):
    """The points within ``half_width`` of the ``polylines`` (each (n, 2)), as one
    matplotlib ``Path``: a disc of that radius every ``spacing`` metres along each.
    All discs turn the same way, so the non-zero fill rule fills their union."""
    from matplotlib.path import Path

    angles = np.linspace(0.0, 2.0 * np.pi, count)
    circle = half_width * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    centers = []
    for positions in polylines:
        positions = np.asarray(positions, dtype=float)
        steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(steps)])
        samples = np.arange(0.0, arc[-1] + spacing, spacing) if arc[-1] > 0 else [0.0]
        centers.append(np.column_stack([np.interp(samples, arc, positions[:, j])
                                        for j in range(2)]))
    if not centers:
        # No plan was flown (a mission that ended at its first check).
        return Path(np.zeros((0, 2)))
    centers = np.vstack(centers)
    vertices = (centers[:, None, :] + circle[None, :, :]).reshape(-1, 2)
    codes = np.full((len(centers), count), Path.LINETO, dtype=np.uint8)
    codes[:, 0] = Path.MOVETO
    codes[:, -1] = Path.CLOSEPOLY
    return Path(vertices, codes.ravel())


def band_patch(polylines, half_width: float, *, color="#dce9f7", label=None):
    """``band_path`` as an opaque patch under everything else (add it with
    ``axes.add_patch``)."""
    from matplotlib.patches import PathPatch

    return PathPatch(band_path(polylines, half_width), facecolor=color, edgecolor="none",
                     zorder=0, label=f"{label} ({100 * half_width:.0f} cm)" if label else None)


def corridor_path(result):
    """The lambda_d corridor of ``result`` (eq. 5): the points within lambda_d of
    each plan over the time it was in force (``band_path``)."""
    return band_path([positions for _, _, positions in plan_segments(result)],
                     float(result.scenario.schedule.deviation))


def draw_corridor(axes, result, *, color="#dce9f7", label: str | None = "lambda_d corridor"):
    """The band of half-width lambda_d around each plan over the time it was in
    force (eq. 5's corridor, ``corridor_path``), opaque, under everything else."""
    axes.add_patch(band_patch([positions for _, _, positions in plan_segments(result)],
                              float(result.scenario.schedule.deviation), color=color,
                              label=label))
    axes.autoscale_view()


def decisive_set(record):
    """The position set R_p of ``record``'s tube at its next check time t_{s+1} (the
    set that touched the obstacle or the corridor, or the horizon's), or None."""
    tube = record.tube
    if tube is None or not np.isfinite(record.next_time):
        return None
    k = int(round((min(record.next_time, tube.times[-1]) - tube.times[0]) / tube.dt))
    return tube.position(min(max(k, 0), len(tube) - 1))


def draw_tubes_in_force(axes, result, *, every: int = 20, alpha: float = 0.12) -> None:
    """Each tube over the interval it was in force only, [t_{s+1}, next check]:
    every ``every``-th position set lightly filled, and the set at the next check
    outlined in the colour of the reason that check was made for."""
    reasons = result.check_reasons
    labelled = False
    for i, record in enumerate(result.records):
        if record.tube is None:
            continue
        draw_tube_positions(axes, record.tube, every=every, until=record.next_time,
                            alpha=alpha, label=None if labelled else "reach sets R_p in force")
        labelled = True
        final = decisive_set(record)
        if final is not None:
            points = ellipse_points(final.center, final.shape)
            why = reasons[i + 1] if i + 1 < len(reasons) else record.reason
            axes.plot(points[:, 0], points[:, 1], "-", linewidth=0.9,
                      color=REASON_COLORS.get(why, "tab:orange"), alpha=0.9)


def draw_checks(axes, result, *, annotate: bool | None = None) -> None:
    """'x' at each check, coloured by why it was made (``result.check_reasons``), one
    legend entry per reason with its count; with ``annotate`` (default: 30 checks
    or fewer) each check is numbered."""
    checks = result.check_positions
    if not len(checks):
        return
    reasons = np.array(result.check_reasons)
    many = len(checks) > 30
    for reason in REASON_COLORS:
        mask = reasons == reason
        if not np.any(mask):
            continue
        axes.plot(checks[mask, 0], checks[mask, 1], "x", color=REASON_COLORS[reason],
                  markersize=4 if many else 8, markeredgewidth=1.0 if many else 1.8,
                  label=f"check: {reason} ({int(mask.sum())})", zorder=5)
    if annotate if annotate is not None else not many:
        for j, (x, y) in enumerate(checks):
            axes.annotate(str(j), (x, y), textcoords="offset points", xytext=(4, 4),
                          fontsize=6, color=REASON_COLORS.get(reasons[j], "black"))


def draw_mission(axes, result, *, tubes: bool = True, corridor: bool | None = None,
                 title: str | None = None) -> None:
    """A flight from above (Fig. 5): the plans in force (red), the actual path
    (blue), obstacles, checks labelled by reason; the lambda_d corridor in the
    modes that promise it (``CORRIDOR_MODES``; ``corridor`` overrides); and with
    ``tubes`` each reach tube only over the interval it was in force."""
    if corridor if corridor is not None else result.mode in CORRIDOR_MODES:
        draw_corridor(axes, result)
    if tubes:
        draw_tubes_in_force(axes, result)
    planned = result.planned_positions
    axes.plot(planned[:, 0], planned[:, 1], "-", color="red", linewidth=1.2,
              label="desired p_tau (plan in force)")
    axes.plot(result.states[:, 0], result.states[:, 1], ":", color="tab:blue",
              linewidth=1.8, label="actual")
    moving = result.obstacle_positions is not None
    draw_obstacles(axes, result.scenario, static_only=moving)
    draw_moving_obstacles(axes, result)
    draw_checks(axes, result)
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
    axes.legend(loc="best", fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def schedule_rows(result) -> list[dict]:
    """One row per check that made a decision (eqs. 4-6), from the records:
    ``index``, ``start`` (t_s: when its plan and tube start), ``collision_time``
    (t_c or None), ``deviation_time`` (t_d or None), ``next_time`` (t_{s+1}),
    ``horizon_end`` (t_s + T) and ``reason``."""
    rows = []
    for i, record in enumerate(result.records):
        decision = record.decision
        if decision is None:
            continue
        rows.append(dict(index=i, start=record.plan_start_time,
                         collision_time=decision.collision_time,
                         deviation_time=decision.deviation_time,
                         next_time=record.next_time, horizon_end=float(record.tube.times[-1]),
                         reason=record.reason))
    return rows


def draw_schedule(axes, result, *, label: bool = True) -> None:
    """The schedule over time: for each check s, a grey bar over its horizon
    [t_s, t_s + T], a coloured bar to t_{s+1} (the colour of its reason), and
    markers at t_c (eq. 4, red triangle) and t_d (eq. 5, purple circle) when they
    fall in the horizon."""
    rows = schedule_rows(result)
    for n, row in enumerate(rows):
        y = row["index"]
        axes.plot([row["start"], row["horizon_end"]], [y, y], "-", color="0.85", linewidth=5,
                  solid_capstyle="butt", label="horizon T" if label and n == 0 else None)
        axes.plot([row["start"], row["next_time"]], [y, y], "-", linewidth=5,
                  solid_capstyle="butt", color=REASON_COLORS.get(row["reason"], "tab:orange"))
        axes.plot(row["next_time"], y, "|", color="black", markersize=11)
    seen = set()
    for row in rows:
        for key, marker, color, name in (("collision_time", "v", "tab:red", "t_c (eq. 4)"),
                                         ("deviation_time", "o", "tab:purple", "t_d (eq. 5)")):
            value = row[key]
            if value is None:
                continue
            axes.plot(value, row["index"], marker, color=color, markersize=6,
                      markerfacecolor="none" if key == "deviation_time" else color,
                      label=name if label and name not in seen else None, zorder=4)
            seen.add(name)
    if label:
        for reason in dict.fromkeys(row["reason"] for row in rows):
            axes.plot([], [], "-", linewidth=5, color=REASON_COLORS.get(reason, "tab:orange"),
                      label=f"to t_{{s+1}}: {reason}")
        axes.plot([], [], "|", color="black", markersize=11, label="t_{s+1} (eq. 6)")
    axes.set_xlabel("time (s)")
    axes.set_ylabel("check s")
    axes.invert_yaxis()
    axes.grid(True, linewidth=0.3)


def plot_schedule(result, path) -> None:
    """Writes the schedule-over-time figure (``draw_schedule``) of ``result``."""
    plt = _pyplot()
    rows = max(len(schedule_rows(result)), 1)
    figure, axes = plt.subplots(figsize=(8, 1.6 + 0.28 * rows))
    draw_schedule(axes, result)
    axes.set_title(f"{result.scenario.name}, {result.mode}: when each check planned the next")
    axes.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def _animation_map(axes, result) -> dict:
    """The top view of ``animate_mission``: corridor, obstacles and goals drawn,
    and the artists each frame updates (empty until then), by name."""
    if result.mode in CORRIDOR_MODES:
        draw_corridor(axes, result)
    moving = result.obstacle_positions is not None
    draw_obstacles(axes, result.scenario, static_only=moving)
    # Moving obstacles: their discs where they are at each frame's time.
    scenario = result.scenario
    radii = (scenario.obstacles[scenario.moving, 2] + scenario.vehicle.radius
             if moving else np.zeros(0))
    walkers = [axes.plot([], [], "-", color="red", linewidth=1.0,
                         label="moving obstacle" if j == 0 else None)[0]
               for j in range(len(radii))]
    goals = scenario.mission.goals
    axes.plot(goals[:, 0], goals[:, 1], "s", color="green", markersize=5, fillstyle="none")
    points = np.vstack([result.states[:, :2], goals])
    low, high = points.min(axis=0) - 0.4, points.max(axis=0) + 0.4
    axes.set_xlim(low[0], high[0])
    axes.set_ylim(low[1], high[1])
    axes.set_aspect("equal")
    axes.grid(True, linewidth=0.3)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    artists = dict(
        walkers=walkers, radii=radii,
        reach=axes.fill([], [], color="tab:orange", alpha=0.35, label="R_p in force")[0],
        plan=axes.plot([], [], "-", color="red", linewidth=1.0, label="plan in force")[0],
        flown=axes.plot([], [], "-", color="tab:blue", linewidth=1.2, label="actual")[0],
        vehicle=axes.plot([], [], "o", color="tab:blue", markersize=5)[0],
        checks=axes.plot([], [], "x", color="black", markersize=6, label="checks")[0])
    # Beside the map, where it hides no part of the flight.
    axes.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    # A full-length placeholder, so that tight_layout leaves room for the title.
    artists["title"] = axes.set_title(f"{scenario.name}, {result.mode}: t = 00.00 s, "
                                      "checks 00, set k = 000", fontsize=9)
    return artists


def _draw_animation_frame(artists, result, frame) -> None:
    """Moves ``_animation_map``'s artists to ``frame`` (a ``flight_frames`` frame)."""
    shown = result.times <= frame.time + 1e-9
    artists["flown"].set_data(result.states[shown, 0], result.states[shown, 1])
    artists["vehicle"].set_data([frame.state[0]], [frame.state[1]])
    made = result.check_times <= frame.time + 1e-9
    artists["checks"].set_data(result.check_positions[made, 0],
                               result.check_positions[made, 1])
    if frame.position_set is not None:
        artists["reach"].set_xy(ellipse_points(frame.position_set.center,
                                               frame.position_set.shape))
    else:
        artists["reach"].set_xy(np.zeros((0, 2)))
    records = result.records
    if frame.record_index >= 0 and records[frame.record_index].plan is not None:
        plan = records[frame.record_index].plan.trajectory
        times = np.linspace(records[frame.record_index].plan_start_time,
                            max(plan.end_time, frame.time), 60)
        artists["plan"].set_data(*plan.evaluate(times)[0].T)
    for walker, radius, position in zip(artists["walkers"], artists["radii"],
                                        moving_obstacle_positions(result, frame.time)):
        walker.set_data(*ellipse_points(position, radius**2 * np.eye(2)).T)
    artists["cursor"].set_xdata([frame.time, frame.time])
    sample = "" if frame.tube_sample < 0 else f", set k = {frame.tube_sample}"
    artists["title"].set_text(f"{result.scenario.name}, {result.mode}: t = "
                              f"{frame.time:5.2f} s, checks {frame.checks_so_far}{sample}")


def animate_mission(result, path, *, frames_per_second: float = 5.0,
                    speed: float = 2.0) -> int:
    """Writes a GIF of ``result``: the top view with the lambda_d corridor (in the
    modes that promise it), the obstacles, the flown path so far and the reach set
    in force around the vehicle (reset at each check); below, a strip of the
    schedule with a cursor at the current time.

    Args:
        result: a ``MissionResult``.
        path: the ``.gif`` to write (matplotlib's Pillow writer).
        frames_per_second: frames per simulated second.
        speed: playback speed (simulated seconds per second of GIF).

    Returns:
        The number of frames written (``flight_frames(result, frames_per_second)``).
    """
    from matplotlib.animation import PillowWriter

    from drake_reach.flight_frames import flight_frames

    plt = _pyplot()
    frames = flight_frames(result, frames_per_second)
    figure, (top, strip) = plt.subplots(2, 1, figsize=(8.0, 7.2),
                                        gridspec_kw={"height_ratios": [3.2, 1.0]})
    artists = _animation_map(top, result)
    draw_schedule(strip, result, label=False)
    strip.set_ylabel("check")
    strip.set_xlim(0.0, float(result.times[-1]))
    artists["cursor"] = strip.axvline(0.0, color="black", linewidth=1.0)
    figure.tight_layout()

    def draw(n):
        _draw_animation_frame(artists, result, frames[n])

    # The writer driven frame by frame: FuncAnimation.save would also redraw the
    # canvas once more per frame, for a screen there is none of.
    writer = PillowWriter(fps=max(1, round(frames_per_second * speed)))
    with writer.saving(figure, str(path), dpi=80):
        for n in range(len(frames)):
            draw(n)
            writer.grab_frame()
    plt.close(figure)
    return len(frames)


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
