"""The certified stop of every plan: a contingency the vehicle can always fall back to.

As in runtime-assurance designs, every plan the scheduler hands the vehicle comes
with a stop: a braking plan that branches off it at t_{s+1} (where the next plan
should take over, or the end of the plan's certified interval if that is earlier),
brings the vehicle to rest on the plan's own path (``braking``: the path
retimed), and has its own reach tube checked against the
obstacles (eqs. 3-4) all the way to rest. It is made at the check that makes the
plan, before the plan's certificate runs out, and it sits in the player's segments
behind the plan, so when no new plan takes over at t_{s+1} (a check that aborts,
misses its deadline or cannot certify a step) the vehicle flies the stop without
any further computation, and the mission ends at rest.

The stop's tube is the plan's own tube continued: the same initial set, the plan's
inputs up to the branch, then the stop's (the tube's shapes do not depend on the
inputs, so the continuation costs only its centres), with the lag predicted over
the whole sequence and a U that covers both (``lag_certificate.certify_lag``). A
stop whose tube reaches an obstacle before rest is not certified: the shorter,
harder stops are tried, and if none is certified the best one is kept and says so
(``certified_until`` before its end: that flight time counts as uncertified).
While stopping, the promise is safety (no collision), not the lambda_d corridor of
the mission's plans.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from drake_reach.attitude_lag import PredictedLag, filter_state
from drake_reach.lag_certificate import certify_lag
from drake_reach.monitor import inflated
from drake_reach.reach_tube import reach_tube
from drake_reach.scheduling import next_check
from drake_reach.segments import InputSegment

#: Jerk scales tried for a stop, first to last: a hard stop is short (its tube
#: grows less before rest, but its lag is larger, and so its U: a new shape
#: table), the planner's own jerk is gentle (its U is usually the plan's, whose
#: table is cached). Measured with the retimed path (``braking``) on square,
#: experiment, crossing and line, seeds 0-2 (63 plans): (2, 1) certifies 41
#: stops to rest in 0.64 s of computation, (1, 2) 41 in 0.66 s, (4, 2, 1) 41 in
#: 1.01 s, (1,) 41 in 0.54 s and (2,) 40 in 0.55 s.
STOP_JERK_SCALES = (2.0, 1.0)


def contingency_stop(settings, replanner, record, history, branch_tick: int, grid):
    """The stop of ``record``'s plan, branching at the tick ``branch_tick``, as a
    ``CheckRecord`` with ``contingency`` set (its ``plan_start_time`` is the
    branch, ``certified_until`` the end of what its tube certifies: its last sample
    when the whole stop is certified), or None when no stop can be planned there.

    Args:
        settings: the ``settings.PolicySettings``.
        replanner: the ``replanning.Replanner``.
        record: the check's ``CheckRecord`` (its plan, tube's initial set and U).
        history: the commands held before the plan (``lag_certificate.command_history``).
        grid: the ``timing.ControllerGrid``.
    """
    plan = record.plan
    k = branch_tick - grid.tick_of(record.plan_start_time)
    if not 0 <= k <= len(plan.inputs):
        return None
    return _best_stop(settings, replanner, record, history, plan.inputs[:k],
                      plan.states[k], grid.time(branch_tick), plan.trajectory)


def reserved_stop(make, steps: int, reserve: bool):
    """``(stop, steps, moved)``: the plan's stop branching ``steps`` ticks after its
    start (``make(k)`` plans and certifies the one branching after ``k`` ticks)
    and, with ``reserve``, t_{s+1} moved earlier to the latest tick whose stop is
    certified to rest when that one is not (``moved``: it was). No tick with a
    certified stop keeps ``steps`` and the stop certified longest there.

    The search is a bisection over [1, steps]: a stop branching earlier starts
    from a smaller set, further from what it could hit, so certification is
    (almost always) monotone in the branch; where it is not, a certified branch
    found is still certified (each candidate is checked), only maybe not the
    latest.
    """
    stop = make(steps)
    if not reserve or stop is None or certified_to_rest(stop):
        return stop, steps, False
    low, high, best = 0, steps, None          # ``high``: not certified to rest
    while high - low > 1:
        middle = (low + high) // 2
        candidate = make(middle)
        if candidate is not None and certified_to_rest(candidate):
            low, best = middle, candidate
        else:
            high = middle
    if best is None:
        return stop, steps, False
    return best, low, True


def fresh_stop(settings, replanner, record, history, path):
    """A stop planned from a check's own measurement: ``record``'s initial set
    (the measured set carried to its ``plan_start_time``, the branch) and
    ``history`` (the commands held before it), along ``path`` (the trajectory
    in force); like ``contingency_stop``."""
    return _best_stop(settings, replanner, record, history, np.zeros((0, 2)),
                      record.initial_set.center, record.plan_start_time, path)


def better_stop(first, second):
    """The stop to fly of two (either may be None): one certified to rest over one
    that is not, then the one certified longer, then the one at rest sooner
    (``first`` on a tie)."""
    if first is None or second is None:
        return first if second is None else second
    rank = lambda stop: (certified_to_rest(stop), stop.certified_until, -stop.tube.times[-1])
    return second if rank(second) > rank(first) else first


def planned_stops(replanner, start, branch: float, lag_state, path, certify):
    """The best of the stops from ``start`` at ``branch`` braking along ``path``
    (``Replanner.stop``) at each of ``STOP_JERK_SCALES`` (``better_stop``: the first
    certified to rest, else the one certified longest), each made a
    ``CheckRecord`` by ``certify(stop_plan)``.

    Args:
        replanner: the ``replanning.Replanner``.
        start: (4,) the nominal state at the branch.
        lag_state: the cascade lag's filter state there (None: no prediction).
        path: the trajectory in force (the stop comes to rest along it), or None.
        certify: ``stop_plan -> CheckRecord`` (``stop_record`` with its tube).
    """
    best = None
    for scale in STOP_JERK_SCALES:
        best = better_stop(best, certify(replanner.stop(start, branch, scale, lag_state,
                                                        path=path)))
        if certified_to_rest(best):
            break
    return best


def stop_record(record, branch: float, stop, tube, decision, *, lag_bound, input_shape,
                predicted_lag, **fields):
    """``record`` made the stop ``stop`` (a ``Trajectory``'s plan) branching at
    ``branch`` with its ``tube`` and collision ``decision`` (a ``CheckRecord`` with
    ``contingency`` set; ``fields`` as well)."""
    return replace(record, plan_start_time=branch, plan=stop, tube=tube, decision=decision,
                   next_time=math.inf, forced=False, lag_bound=lag_bound,
                   input_shape=input_shape, predicted_lag=predicted_lag,
                   certified_until=max(decision.next_time, branch), failure=None,
                   goal_reached=False, aborted=False, stops=(), contingency=True, **fields)


def stop_decision(settings, tube, stop, forecast):
    """eq. 4 alone for a stop's ``tube`` (a stop promises no corridor)."""
    s = settings
    return next_check(tube, stop.planned_positions, s.task.obstacles,
                      s.task.deviation_bound, vehicle_radius=s.task.vehicle_radius,
                      liveness=False, plan_acceleration_bound=stop.plan_acceleration_bound,
                      moving_obstacles=forecast)


def _best_stop(settings, replanner, record, history, flown, start, branch, path):
    # The stop from ``start`` at ``branch`` after the inputs ``flown`` since
    # ``record``'s initial set (``planned_stops``).
    lag_state = (filter_state(settings.dt, np.vstack([history, flown]), settings.lag.model)
                 if settings.lag.predicted else None)
    return planned_stops(replanner, start, branch, lag_state, path, lambda stop: (
        _certified(settings, record, history, flown, stop, branch)))


def _certified(settings, record, history, flown, stop, branch: float):
    # ``record``'s tube continued with the inputs ``flown`` then the stop's, from
    # the branch on (sample ``k``).
    s = settings
    k = len(flown)
    inputs = np.vstack([flown, stop.inputs])
    lag_bound, input_shape, predicted = certify_lag(s.lag, s.tube, history, inputs)
    input_shape = _reused_shape(record.input_shape,
                                record.inflation * np.asarray(input_shape, dtype=float))
    tube = reach_tube(s.tube.model, record.initial_set, inputs, s.dt, input_shape,
                      disturbance=inflated(s.tube.wind_bound, record.inflation),
                      method=s.tube.method, start_time=record.plan_start_time,
                      lag=predicted).from_step(k)
    return stop_record(record, branch, stop, tube,
                       stop_decision(s, tube, stop, record.obstacle_forecast),
                       lag_bound=lag_bound, input_shape=input_shape,
                       predicted_lag=None if predicted is None else from_step(predicted, k))


def _reused_shape(plan_shape, needed):
    """The plan's U when it contains the U the stop needs (a larger U is sound, and
    the plan's tube shapes are then the stop's, cached: ``reach_tube``'s shape
    table is per initial shape and U), else the stop's own."""
    plan_shape = np.asarray(plan_shape, dtype=float)
    if plan_shape.shape == needed.shape and np.linalg.eigvalsh(plan_shape - needed)[0] >= 0.0:
        return plan_shape
    return needed


def from_step(lag: PredictedLag, k: int) -> PredictedLag:
    """``lag`` from step ``k`` on (its offsets stay those of the whole sequence)."""
    return PredictedLag(offsets=lag.offsets[k:], step_means=lag.step_means[k:],
                        step_bounds=lag.step_bounds[k:])


def stop_segment(stop, dt: float) -> InputSegment:
    """The stop's inputs for the player, from its branch (then zero: hover)."""
    return InputSegment(stop.plan_start_time, dt, stop.plan.inputs, hold_last=False)


def stop_sentence(stop) -> str:
    """What an aborted mission's reason adds about its stop."""
    x, y = stop.plan.planned_positions[-1]
    sentence = (f"; the vehicle brakes from t = {stop.plan_start_time:.2f} s to a stop "
                f"planned at ({x:.2f}, {y:.2f}) m")
    if certified_to_rest(stop):
        return sentence + ", its stop certified clear of the obstacles all the way"
    return sentence + (f", but no certified stop existed: its tube is certified only "
                       f"until t = {stop.certified_until:.2f} s")


def certified_to_rest(stop) -> bool:
    """Whether ``stop``'s tube certifies it all the way to rest."""
    return stop.certified_until >= stop.tube.times[-1] - 1e-9
