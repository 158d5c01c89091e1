"""Braking to rest along a path: the reference of every stop (``contingency``).

A stop follows the path it branches from, retimed: ``p_b(t) = p(sigma(t))`` with

    sigma'(t) = 1 - S((t - t_b) / T),   S(x) = 10 x^3 - 15 x^4 + 6 x^5,

the quintic smoothstep, so ``sigma`` runs from the branch time t_b at the path's
own pace down to rest after it has advanced ``T / 2`` of the path's time. With

    p_b'   = p' sigma',
    p_b''  = p'' sigma'^2 + p' sigma'',
    p_b''' = p''' sigma'^3 + 3 p'' sigma' sigma'' + p' sigma''',

and ``sigma'' = sigma''' = 0`` at the branch, the reference starts with the path's
position, velocity, acceleration and jerk (the command has no step where the stop
takes over), and it stays on the path's route, which the planner kept clear of the
obstacles. Where there is no path, it is the straight line ahead,
``p(s) = p_0 + v_0 (s - t_b)``.

T is the straight line's jerk- and acceleration-limited braking time for the
path's speed over the stretch the braking covers,
``T = max(1.875 |p'| / a, sqrt(5.774 |p'| / j))`` (S' peaks at 1.875, |S''| at
5.774): the braking's own terms ``p' sigma''`` and ``p' sigma'''`` are then
within the limits, and on a curve the path's ``p''`` adds its own. The limits
are the planner's and soft, as there: what certifies a stop is its reach tube.
Measured on square, experiment, crossing and line (seeds 0-2, 63 plans): 41
stops certified to rest, as many as the spline stops this replaced (planned to a
point 1.5 braking distances ahead, along the path and straight ahead), in 3.3
against 5.4 ms per stop (median); a T that also leaves room for the path's
curvature terms (the added jerk ``5.625 |p''| / T`` more) certified 32.

The reference is a ``PlannedTrajectory``: the C1 cubic Hermite through ``p_b`` and
``p_b'`` at the controller ticks (the online simulation reads it only there), its
speed, acceleration and jerk bounds, its clearance (one chord per tick) and the
trajectory made by ``splines`` as the planner's are. Plain numpy; no optimisation.
"""

from __future__ import annotations

import math

import numpy as np

from drake_reach.splines import assemble, certified_distance, hermite_spline
from drake_reach.trajectory import PlannedTrajectory

#: max S'(x) = 15/8 and max |S''(x)| = 10/sqrt(3) on [0, 1].
_PEAK_RATE, _PEAK_CURVATURE = 15.0 / 8.0, 10.0 / math.sqrt(3.0)


def braking_trajectory(path, position, velocity, start_time: float, *, dt: float,
                       acceleration_limit: float, jerk_limit: float, speed_limit: float,
                       obstacles, required) -> PlannedTrajectory:
    """The stop's reference from ``start_time`` (t_b) to rest (module docstring).

    Args:
        path: the ``PlannedTrajectory`` to brake along (it must have started by
            t_b), or None for the straight line from ``position`` along ``velocity``.
        position, velocity: (2,) the state the straight line starts from.
        dt: the controller tick (the reference's knots), s.
        acceleration_limit, jerk_limit: the soft limits of the braking, > 0.
        speed_limit: v_max (recorded in the result).
        obstacles: (n, 3) discs; required: (n,) the distances R_j certified.
    """
    along = _Path(path, position, velocity, start_time)
    # The path's speed over the stretch a braking from its speed at the branch
    # covers (sigma advances T / 2), sampled at the ticks.
    speed = float(np.linalg.norm(along.derivatives(np.array([start_time]))[1][0]))
    duration = _duration(speed, acceleration_limit, jerk_limit, dt)
    ahead = start_time + np.arange(0.0, duration / 2.0 + dt, dt)
    speed = max(speed, float(np.linalg.norm(along.derivatives(ahead)[1], axis=1).max()))
    duration = _duration(speed, acceleration_limit, jerk_limit, dt)
    steps = max(1, math.ceil(duration / dt - 1e-9))
    breaks = dt * np.arange(steps + 1)
    sigma, rate = _retiming(breaks, steps * dt)
    positions, tangents = along.derivatives(start_time + sigma)
    velocities = tangents * rate[:, None]
    velocities[-1] = 0.0
    # The planner's own certificates and assembly (``splines``), every tick a knot.
    spline = hermite_spline(breaks, positions, velocities, pieces=1)
    discs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    required = np.asarray(required, dtype=float)
    return assemble(spline, certified_distance(spline, discs, required, pieces=1), start_time,
                    positions[-1:], np.array([steps]), speed_limit, discs, required)


class _Path:
    """p and p' of the path at given times (the straight line without one)."""

    def __init__(self, path, position, velocity, start_time):
        usable = path is not None and path.start_time <= start_time + 1e-9
        self._path = path if usable else None
        self._start = np.asarray(position, dtype=float)
        self._velocity = np.asarray(velocity, dtype=float)
        self._time = float(start_time)

    def derivatives(self, times) -> tuple[np.ndarray, np.ndarray]:
        """(positions, velocities), each (len(times), 2)."""
        if self._path is None:
            return (self._start + np.outer(times - self._time, self._velocity),
                    np.tile(self._velocity, (len(times), 1)))
        return self._path.evaluate(times)[:2]


def _retiming(tau, duration):
    """(sigma - t_b, sigma') at ``tau = t - t_b`` for a braking of ``duration``."""
    x = np.clip(tau / duration, 0.0, 1.0)
    smooth = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
    integral = x**4 * (2.5 - 3.0 * x + x**2)          # int_0^x S
    return np.minimum(tau, duration) - duration * integral, 1.0 - smooth


def _duration(speed: float, acceleration_limit: float, jerk_limit: float,
              dt: float) -> float:
    """The shortest T at which the braking's own terms, ``p' sigma''`` (at most
    ``1.875 |p'| / T``) and ``p' sigma'''`` (at most ``5.774 |p'| / T^2``), are
    within the limits, for a path at most ``speed`` fast: the straight line's
    jerk- and acceleration-limited braking. The path's curvature adds
    ``p'' (sigma'^2 - 1)`` and ``3 p'' sigma' sigma''`` on top."""
    return max(_PEAK_RATE * speed / acceleration_limit,
               math.sqrt(_PEAK_CURVATURE * speed / jerk_limit), 2.0 * dt)
