"""Where a flight is evaluated: the logged steps and points between them, and the
one collision decision read off them.

The mission logs its true state at every integrator step, and the integrator
(RK5, ``mission.configure_simulator``) takes about one step per controller tick,
so the log alone says little about the path between ticks. ``evaluation_points``
adds points inside every tick, at most ``EVALUATION_GAP`` apart (``k dt + j dt / n``,
n = ``points_per_tick(dt)``: 8 at 1/40 s; the ticks are logged steps), and any
times a caller needs (the corners of a
moving obstacle's path), by cubic Hermite interpolation of the logged positions
and their derivatives (the velocity plus the wind, eq. 2) over each logged step. Ticks are logged steps (every periodic event
ends a step), so no step spans a tick, where the commands and the acceleration's
derivative jump; inside a step the interpolant is within ``h^4 / 384 sup |p''''|``
of the integrated path (measured: analysis/results/bench_integrator.md).

``flight_clearance`` is the collision decision: the smallest distance of the
interpolated path to an obstacle (static discs, and moving obstacles along their
true paths) less its radius and the vehicle's, as a lower bound: between two
points the path lies within ``g^2 / 8 max |p''|`` (g the gap) of their chord, so
the distance to the chord less that deviation bounds it from below; the clearance
at the points themselves bounds it from above. ``MissionResult.min_clearance`` is
the lower bound, ``clearance_resolution`` the width of that bracket, and
``collided`` is ``min_clearance <= 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_reach.routes import segment_distances

#: The longest gap between a flight's evaluation points, s: 8 points per tick at
#: dt = 1/40 s (``points_per_tick``).
EVALUATION_GAP = 1.0 / 320.0
# Times closer than this are one point (log times and ticks computed two ways).
_SAME_TIME = 1e-9


def points_per_tick(dt: float) -> int:
    """How many evaluation points a tick of ``dt`` gets (the tick itself and
    equally spaced ones after it): gaps of at most ``EVALUATION_GAP``."""
    return max(1, math.ceil(dt / EVALUATION_GAP - 1e-9))


@dataclass(frozen=True, eq=False)
class FlightPoints:
    """The points at which a flight is evaluated (``evaluation_points``).

    Attributes:
        times: (N,) increasing times: the logged steps, the points between them and
            the caller's extra times.
        planar: (N, 4) the planning state [x, y, v_x, v_y] there (logged values at
            the logged steps, the cubic Hermite interpolant elsewhere).
        curvature: (N - 1,) a bound on |p''| of the interpolant on each interval
            [times[i], times[i+1]].
        logged: (N,) True where the point is a logged step.
    """

    times: np.ndarray
    planar: np.ndarray
    curvature: np.ndarray
    logged: np.ndarray


def evaluation_points(times, states, dt: float, extra_times=(), winds=None,
                      per_tick: int | None = None) -> FlightPoints:
    """The logged steps (one per time, the last of repeated ones), the ticks k dt
    and ``per_tick - 1`` points inside every tick between the first and last step
    (in a mission the ticks are logged steps), and ``extra_times`` inside that
    span.

    Args:
        times: (T,) logged times, nondecreasing, T >= 1.
        states: (T, 12) the logged q of eq. 2 (positions 0:2, velocities 6:8).
        dt: the controller step, s.
        extra_times: more times to evaluate (e.g. ``MovingObstacleSource.track``'s
            corners).
        winds: None, or ``(times, values (W, 2))`` of the true wind w: the
            position's derivative is ``v_xy + w`` (eq. 2). The wind is held over
            each step, so a step's is the value logged at its end (a log at t
            records the value before that instant's update).
        per_tick: points per tick (>= 1; 1: the ticks, the logged steps and the
            extras only), None for ``points_per_tick(dt)``.
    """
    per_tick = points_per_tick(dt) if per_tick is None else int(per_tick)
    times = np.asarray(times, dtype=float)
    planar = np.asarray(states, dtype=float).reshape(len(times), -1)[:, [0, 1, 6, 7]]
    keep = np.append(np.diff(times) > 0.0, True)
    times, planar = times[keep], planar[keep]
    if len(times) < 2:
        return FlightPoints(times, planar, np.zeros(0), np.ones(len(times), dtype=bool))
    first, last = times[0], times[-1]
    ticks = dt * np.arange(np.floor(first / dt), np.ceil(last / dt) + 1)
    inner = (ticks[:, None] + dt * np.arange(per_tick)[None, :] / per_tick).ravel()
    extra = np.asarray(extra_times, dtype=float).ravel()
    candidates = np.concatenate([inner, extra])
    candidates = np.unique(candidates[(candidates > first) & (candidates < last)])
    # Leave out candidates that are (within round-off) a logged step.
    index = np.clip(np.searchsorted(times, candidates), 1, len(times) - 1)
    near = np.minimum(np.abs(candidates - times[index - 1]), np.abs(candidates - times[index]))
    candidates = candidates[near > _SAME_TIME]
    if len(candidates):
        candidates = candidates[np.append(np.diff(candidates) > _SAME_TIME, True)]

    all_times = np.concatenate([times, candidates])
    order = np.argsort(all_times, kind="stable")
    logged = (order < len(times))
    step = np.clip(np.searchsorted(times, all_times[order], side="right") - 1, 0,
                   len(times) - 2)
    wind = np.zeros((len(times) - 1, 2))
    if winds is not None and len(winds[0]):
        wind_values = np.asarray(winds[1], dtype=float).reshape(len(winds[0]), 2)
        wind = np.stack([np.interp(times[1:], winds[0], wind_values[:, i])
                         for i in range(2)], axis=1)
    values, second = _hermite(times, planar, wind, step, all_times[order])
    values[logged] = planar[order[logged]]
    return FlightPoints(all_times[order], values, second[step[:-1]], logged)


def _hermite(times, planar, wind, step, at):
    """(values (N, 4), |p''| bound per logged step (T - 1,)) of the cubic Hermite
    interpolant of positions planar[:, :2] with derivatives planar[:, 2:] + the
    step's ``wind``; the velocities are its derivative less the wind."""
    t0, h = times[:-1], np.diff(times)
    p0, p1 = planar[:-1, :2], planar[1:, :2]
    v0, v1 = planar[:-1, 2:] + wind, planar[1:, 2:] + wind
    chord = (p1 - p0) / h[:, None]
    # p(t0 + s h) = p0 + h (v0 s + c2 s^2 + c3 s^3), per logged step.
    c2 = 3.0 * chord - 2.0 * v0 - v1
    c3 = v0 + v1 - 2.0 * chord
    s = ((at - t0[step]) / h[step])[:, None]
    hh = h[step][:, None]
    positions = p0[step] + hh * s * (v0[step] + s * (c2[step] + s * c3[step]))
    velocities = v0[step] + s * (2.0 * c2[step] + 3.0 * s * c3[step]) - wind[step]
    # p'' is linear on a step: its norm is largest at an end.
    ends = np.stack([2.0 * c2, 2.0 * c2 + 6.0 * c3]) / h[None, :, None]
    second = np.linalg.norm(ends, axis=2).max(axis=0)
    return np.hstack([positions, velocities]), second


def flight_clearance(points: FlightPoints, discs, vehicle_radius: float,
                     moving=None) -> tuple[float, float]:
    """(min clearance, resolution): the collision decision (module docstring).

    Args:
        points: the flight's ``FlightPoints``.
        discs: (n, 3) static obstacles [x, y, radius].
        vehicle_radius: m.
        moving: None, or ``(positions (N, m, 2) at points.times, radii (m,))`` of
            the moving obstacles along their true paths, linear between the points.

    Returns:
        The lower bound of min over t and obstacles of ``|p(t) - p_o(t)| - radius -
        vehicle_radius`` (inf without obstacles) and how far above it the
        clearance at the points themselves lies (the true minimum is between).
    """
    positions = points.planar[:, :2]
    deviation = np.diff(points.times)**2 / 8.0 * points.curvature
    lower, upper = [np.inf], [np.inf]
    discs = np.asarray(discs, dtype=float).reshape(-1, 3)
    if len(discs):
        radii = discs[:, 2] + vehicle_radius
        upper.append(float((np.linalg.norm(positions[:, None, :] - discs[None, :, :2],
                                           axis=2) - radii).min()))
        if len(positions) > 1:
            chords = segment_distances(positions[:-1], positions[1:], discs[:, :2])
            lower.append(float((chords - radii - deviation[:, None]).min()))
    if moving is not None and np.size(moving[0]):
        track, radii = np.asarray(moving[0], dtype=float), np.asarray(moving[1]) + \
            vehicle_radius
        relative = positions[:, None, :] - track
        upper.append(float((np.linalg.norm(relative, axis=2) - radii).min()))
        if len(positions) > 1:
            origin = np.zeros((1, 2))
            lower += [float((segment_distances(relative[:-1, j], relative[1:, j], origin)[:, 0]
                             - radii[j] - deviation).min()) for j in range(len(radii))]
    low, high = min(min(lower), min(upper)), min(upper)
    return low, (high - low if np.isfinite(high) else 0.0)
