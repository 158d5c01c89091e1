"""The assumption monitor: measurements that prove a bound of Lemma 1 broken.

Lemma 1 puts the true state inside the reach set the tube in force predicted for
the check's instant, and the sensor puts it inside E(y, N_x). A measurement whose
set is disjoint from the predicted one therefore proves that the wind, eta_u or
the sensor left its bound (``contradicts_tube``). Likewise a moving obstacle
measured farther from its forecast than its bound allows has broken its velocity
bound (``forecast_obstacles``). The response (``settings.MonitorSettings``)
multiplies the broken bound for later tubes (radii doubled each time, up to a
limit, then the mission is aborted: ``drake_reach.policy``) or only counts it.
"""

from __future__ import annotations

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.scheduling import ObstacleForecast

# Plan start times and tube samples lie on the controller grid; a sample is the
# one at a time when they agree to this (they differ by round-off only).
_GRID_TOLERANCE = 1e-9


def contradicts_tube(record, time: float, measured: Ellipsoid) -> bool:
    """Whether ``measured`` = E(y, N_x) at ``time`` misses the reach set the tube
    of ``record`` (the check whose plan is flown at ``time``) predicted then.

    Only certified time is judged (outside it nothing was predicted). A measurement
    between two tube samples (a t_r that is not whole steps) is compared with the
    nearer sample's set grown by what the state can move in the gap (10 m/s and
    10 m/s^2 are far above this vehicle's), which keeps the test free of false
    alarms.
    """
    if record is None or record.tube is None or record.certified_until is None:
        return False
    if time > record.certified_until + _GRID_TOLERANCE:
        return False
    tube = record.tube
    k = int(round((time - tube.times[0]) / tube.dt))
    if not 0 <= k < len(tube):
        return False
    predicted = tube[k]
    if predicted.contains(measured.center):
        return False
    gap = abs(time - tube.times[k])
    widened = Ellipsoid(predicted.center, predicted.shape + (10.0 * gap + 1e-9)**2
                        * np.eye(predicted.dim))
    return measured.separated_from(widened)


def inflated(bound: Ellipsoid, factor: float) -> Ellipsoid:
    """``bound`` with its shape multiplied by ``factor`` (radii by its root)."""
    if factor == 1.0:
        return bound
    return Ellipsoid(bound.center, factor * bound.shape)


def forecast_obstacles(moving, time: float, measured, previous: ObstacleForecast | None,
                       inflation, violation_inflation: float):
    """``(forecast, violations, inflation)`` for the moving obstacles at a check.

    ``forecast``: their reach sets from the measurement ``measured`` (m, 2) at
    ``time`` (``ObstacleForecast``). ``violations``: the obstacles whose
    measurement contradicts the ``previous`` forecast
    (``ObstacleForecast.contradicted_by``: each left the sets its velocity bound
    allows). ``inflation``: the factors on their velocity bounds (``inflation``
    before, None for all 1), each violator's multiplied by
    ``violation_inflation``; the new forecast uses them.

    Args:
        moving: the ``settings.MovingObstacleSettings``.
    """
    measured = np.asarray(measured, dtype=float).reshape(-1, 2)
    inflation = (np.ones(len(measured)) if inflation is None else np.array(inflation))
    violations = ()
    if previous is not None:
        violated = previous.contradicted_by(time, measured, moving.position_error)
        violations = tuple(int(j) for j in np.flatnonzero(violated))
        inflation = np.where(violated, inflation * violation_inflation, inflation)
    forecast = ObstacleForecast(
        measurement_time=time, positions=measured, radii=moving.discs[:, 2],
        velocities=moving.velocities, velocity_bounds=inflation * moving.velocity_bounds,
        position_error=moving.position_error)
    return forecast, violations, tuple(float(f) for f in inflation)


def obstacle_at(position, discs, vehicle_radius: float) -> int | None:
    """The first disc [x, y, radius] of ``discs`` (n, >= 3) that holds
    ``position``, its radius grown by ``vehicle_radius``, or None."""
    discs = np.asarray(discs, dtype=float)
    if len(discs) == 0:
        return None
    distance = np.linalg.norm(discs[:, :2] - np.asarray(position)[:2], axis=1)
    inside = np.flatnonzero(distance < discs[:, 2] + vehicle_radius)
    return int(inside[0]) if len(inside) else None
