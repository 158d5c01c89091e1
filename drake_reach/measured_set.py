"""The measured set eps(y, N_x) carried from the measurement to t_{s+1}.

With a compute time t_r the sensor is read at t_{s+1} - t_r while the plan in force
is flown, and the new plan and tube start at t_{s+1} from the measured set carried
through the inputs held meanwhile (Algorithm 1 with t_r > 0). The carrying is the
tube's own step (``reach_tube.propagate_set``: the held input, U and the wind
bound), plan by plan with the U of the tube in force.

The vehicle's lag behind those inputs is known, as it is for the tubes: when every
plan in force over the interval follows the predicted lag and the interval is
whole controller steps from a tick, the carried set is the reach tube of the held
inputs from the measured set at t_{s+1} (``reach_tube`` with the lag predicted from
the commands before the measurement, ``attitude_lag.predict_lag``, and the plans'
own U, which covers what the prediction can miss; the largest if several).
Otherwise the whole certified lag is added to U (``unpredicted_shape``), which is
sound for any lag within its bound but grows the set by the whole lag in every
direction: over a long t_r near an obstacle that alone can leave no step of the
next tube certifiable.
"""

from __future__ import annotations

import numpy as np

from drake_reach.attitude_lag import predict_lag
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.lag_certificate import command_history, unpredicted_shape
from drake_reach.monitor import inflated
from drake_reach.reach_tube import propagate_set, reach_tube
from drake_reach.segments import active_segment

# Plan start times live on the controller grid (round-off only).
_GRID_TOLERANCE = 1e-9


def carried_set(settings, grid, state, measured: Ellipsoid, time: float, plan_start: float,
                inflation: float = 1.0) -> Ellipsoid:
    """``measured`` = E(y, N_x) at ``time`` carried to ``plan_start`` (t_{s+1})
    through the inputs the player holds meanwhile (those of every plan in force
    over [time, t_{s+1}]: with a long t_r the measurement may come before the last
    plan has even started), each with the noise bound of its own tube times
    ``inflation`` (a violation found at this check widens it at once).

    Args:
        settings: the ``settings.PolicySettings``.
        grid: the ``timing.ControllerGrid``.
        state: the ``PolicyState`` before this check (segments, records, history).
    """
    if plan_start <= time + _GRID_TOLERANCE:
        return measured
    s = settings
    wind = inflated(s.tube.wind_bound, inflation)
    steps = _whole_steps(grid, time, plan_start)
    records = _records_in_force(state, grid, time, plan_start)
    if s.lag.predicted and steps is not None and all(
            r is not None and r.predicted_lag is not None for r in records):
        return _following_the_lag(s, state, measured, time, steps, records, wind, inflation)
    sets = measured
    while time < plan_start - _GRID_TOLERANCE:
        end = min(grid.time(grid.first_tick_after(time)), plan_start)
        record = state.record_in_force(time)
        if record is not None and record.input_shape is not None:
            input_shape = (inflation / record.inflation) * unpredicted_shape(record)
        else:
            input_shape = inflation * np.asarray(s.tube.input_shape, dtype=float)
        sets = propagate_set(s.tube.model, sets, _held(state, time), end - time, input_shape,
                             disturbance=wind)
        time = end
    return sets


def _following_the_lag(s, state, measured, time, steps, records, wind, inflation):
    # The reach tube of the held inputs from the measured set, with the lag's
    # prediction from the commands before the measurement and the largest U of the
    # plans in force (each covers its own plan's eta_u): its set at t_{s+1}.
    dt = s.tube.dt
    previous = state.last_flown()
    history = command_history(state.segments, state.history,
                              None if previous is None else previous.plan_start_time,
                              time, dt, s.lag.model)
    held = np.array([_held(state, time + k * dt) for k in range(steps)])
    lag = predict_lag(s.tube.model, dt, history, held, s.lag.model)
    radius = max(float(np.sqrt(np.linalg.eigvalsh((inflation / r.inflation)
                                                  * np.asarray(r.input_shape))[-1]))
                 for r in records)
    tube = reach_tube(s.tube.model, measured, held, dt, radius**2 * np.eye(2),
                      disturbance=wind, method=s.tube.method, start_time=time, lag=lag)
    return tube[steps]


def _held(state, time: float) -> np.ndarray:
    segment = active_segment(state.segments, time)
    return np.zeros(2) if segment is None else segment.input_at(time)


def _whole_steps(grid, time: float, plan_start: float) -> int | None:
    """The steps from ``time`` to ``plan_start`` when ``time`` is a tick, else None."""
    start, end = grid.tick_of(time), grid.tick_of(plan_start)
    return None if start is None or end is None else end - start


def _records_in_force(state, grid, time: float, plan_start: float) -> list:
    """The record in force on each whole step of [time, plan_start] (an empty list
    when the interval is not whole steps)."""
    steps = _whole_steps(grid, time, plan_start)
    if steps is None:
        return []
    start = grid.tick_of(time)
    return [state.record_in_force(grid.time(start + k)) for k in range(steps)]


def covering_shape(cover, initial: Ellipsoid):
    """(cover, ``initial`` with its shape replaced by ``cover`` where that contains it).

    Every new initial shape is a new tube configuration whose shapes cost an SDP
    per step. A larger initial set gives a larger, still sound tube (every
    Minkowski outer bound of a superset bounds the subset), so a shape inflated by
    0.1% is reused for as long as it contains the exact one.
    """
    shape = initial.shape
    if cover is not None:
        factor = np.linalg.cholesky(cover)
        relative = np.linalg.solve(factor, np.linalg.solve(factor, shape).T)
        if np.linalg.eigvalsh(0.5 * (relative + relative.T))[-1] <= 1.0:
            return cover, Ellipsoid(initial.center, cover)
    # A new cover: 0.1% larger, and positive definite so that it can be factored.
    scale = max(float(np.max(np.abs(shape))), 1e-300)
    cover = 1.001 * shape + 1e-12 * scale * np.eye(len(shape))
    return cover, Ellipsoid(initial.center, cover)
