"""The replanner of Algorithm 1 (lines 13-14): which plan a check flies.

``Replanner.plan`` walks the planner's fallback ladder (``planning.FALLBACK_LADDER``:
the full clearance margin at the jerk limit, then the jerk limit raised, then the
margin halved and dropped; at each, the continued plan and a fresh one, the earlier
arrival at the final goal flown) and runs the online simulation over one horizon.
The margin and the jerk limit are the planner's; safety is the tube's to certify
against radius + vehicle radius alone, so a relaxed plan is only checked sooner.
With moving obstacles the ladder is walked one clearance scale at a time and a plan
that comes close to an obstacle's predicted set is made again around its sweep
(``plan_around_moving``, docs/planning.md). ``plan(..., whole_mission=True)`` is the
plan of the two baselines (open loop, the closed loop): to the final goal's arrival plus
a second of hover.
"""

from __future__ import annotations

import math

import numpy as np

from drake_reach.braking import braking_trajectory
from drake_reach.online_simulation import OpenLoopPlan, replan, simulate_tracking
from drake_reach.planning import (DEFAULT_ACCELERATION_LIMIT, DEFAULT_JERK_LIMIT,
                                  NoFeasibleTrajectoryError, as_obstacles, plan_trajectory,
                                  swept_discs)

# Plan start times and tube samples lie on the controller grid (round-off only).
_GRID_TOLERANCE = 1e-9


def rungs_by_clearance(ladder) -> list[tuple]:
    """``ladder``'s rungs grouped by clearance scale, in order of first appearance
    (each group in ladder order): the moving-obstacle replan walks one at a time."""
    groups = {}
    for attempt in ladder:
        groups.setdefault(attempt.clearance_scale, []).append(attempt)
    return [tuple(group) for group in groups.values()]


class Replanner:
    """The plans of one mission's checks.

    Args:
        settings: the ``settings.PolicySettings``.
    """

    def __init__(self, settings):
        self._settings = settings

    def plan(self, state, goals, start_time: float, previous, start_acceleration,
             forecast=None, lag_state=None, whole_mission: bool = False) -> OpenLoopPlan:
        """The plan from ``state`` (measured or propagated [x, y, v_x, v_y] at
        ``start_time``) through ``goals``, from the first rung of the ladder that
        has one; ``forecast`` (an ``ObstacleForecast``) routes around the moving
        obstacles. Its ``trajectory.attempt`` says which rung. ``lag_state``: the
        cascade's filter state at the seam, for an online simulation that flies
        the lag (None: the plain double integrator). The online simulation runs
        over one horizon T, or (``whole_mission``, the baselines' one plan) to the
        final goal's arrival plus a second of hover."""
        ladder = self._settings.planner.ladder
        make = self._whole_mission if whole_mission else self._horizon_plan
        if forecast is None:
            return make(state, goals, start_time, previous, start_acceleration, ladder,
                        lag_state=lag_state)
        fallback = None
        rungs = rungs_by_clearance(ladder)
        for index, group in enumerate(rungs):
            try:
                plan = make(state, goals, start_time, previous, start_acceleration, group,
                            lag_state=lag_state)
            except NoFeasibleTrajectoryError:
                if index == len(rungs) - 1 and fallback is None:
                    raise
                continue
            fallback = plan if fallback is None else fallback
            moved = self.plan_around_moving(plan, forecast, state, goals, start_time,
                                            start_acceleration, group, make,
                                            lag_state=lag_state)
            if moved is not None:
                return moved
        return fallback

    def _whole_mission(self, state, goals, start_time, previous, start_acceleration,
                       ladder, obstacles=None, lag_state=None) -> OpenLoopPlan:
        # The baselines fly one plan from the start (``previous`` is None) on the
        # plain double integrator (``lag_state`` is None).
        s = self._settings
        trajectory = plan_trajectory(
            state[:2], state[2:], goals, s.task.obstacles if obstacles is None else obstacles,
            max_speed=s.planner.max_speed, clearance=s.planner.clearance,
            vehicle_radius=s.task.vehicle_radius, start_time=start_time,
            start_acceleration=start_acceleration, ladder=ladder, **s.planner.jerk_limits)
        dt = s.tube.dt
        steps = math.ceil((trajectory.end_time - start_time) / dt - 1e-9)
        return simulate_tracking(trajectory, state, start_time=start_time,
                                 horizon_steps=steps + round(1.0 / dt), dt=dt,
                                 model=s.tube.model, gains=s.planner.gains)

    def stop(self, state, start_time: float, jerk_scale: float = 1.0, lag_state=None,
             path=None) -> OpenLoopPlan:
        """A plan that brings the vehicle from ``state`` ([x, y, v_x, v_y] at
        ``start_time``) to rest: ``path`` (the plan it branches from, or None for
        the straight line ahead of ``state``) retimed to rest within the planner's
        acceleration limit and ``jerk_scale`` times its jerk limit
        (``braking.braking_trajectory``), flown by the online simulation until half
        a second after the arrival at rest. At rest it is a hover in place."""
        s = self._settings
        state = np.asarray(state, dtype=float)
        jerk = jerk_scale * (s.planner.jerk_limit or DEFAULT_JERK_LIMIT)
        discs = as_obstacles(s.task.obstacles)
        trajectory = braking_trajectory(
            path, state[:2], state[2:], start_time, dt=s.tube.dt,
            acceleration_limit=DEFAULT_ACCELERATION_LIMIT, jerk_limit=jerk,
            speed_limit=s.planner.max_speed, obstacles=discs,
            required=discs[:, 2] + s.task.vehicle_radius)
        dt = s.tube.dt
        steps = math.ceil((trajectory.end_time - start_time) / dt - 1e-9) + round(0.5 / dt)
        return simulate_tracking(trajectory, state, start_time=start_time,
                                 horizon_steps=max(steps, 1), dt=dt, model=s.tube.model,
                                 gains=s.planner.gains,
                                 attitude_frequency=None if lag_state is None else s.lag.model,
                                 lag_state=lag_state)

    def _horizon_plan(self, state, goals, start_time, previous, start_acceleration,
                      ladder, obstacles=None, lag_state=None) -> OpenLoopPlan:
        # The warm rungs continue the plan in force (its route, stretch-only
        # timing); the fresh ones re-time from scratch. Both are certified plans
        # from the same state and seam acceleration: the ladder flies the one
        # that arrives first.
        s = self._settings
        return replan(state, goals, s.task.obstacles if obstacles is None else obstacles,
                      start_time=start_time, horizon_steps=s.tube.horizon_steps,
                      dt=s.tube.dt, max_speed=s.planner.max_speed,
                      clearance=s.planner.clearance, vehicle_radius=s.task.vehicle_radius,
                      model=s.tube.model, gains=s.planner.gains, previous=previous,
                      start_acceleration=start_acceleration, ladder=ladder,
                      attitude_frequency=None if lag_state is None else s.lag.model,
                      lag_state=lag_state, **s.planner.jerk_limits)

    def plan_around_moving(self, plan, forecast, state, goals, start_time,
                           start_acceleration, ladder, make, lag_state=None):
        """The planner's answer to moving obstacles (docs/planning.md).

        A plan around the static obstacles is kept unless, within one horizon T
        of its start, it comes closer than ``radius + vehicle_radius +
        clearance`` to a moving obstacle's predicted set. Then the plan is made
        again around the discs covering each such obstacle's nominal sweep over
        ``obstacle_sweep`` horizons, from where it is predicted a little before the
        first plan comes closest to it (by the time it needs to cover the required
        distance): a long sweep makes passing behind the obstacle the short way
        round. Sweep discs that hold the start or a goal are left out. ``make``
        makes the plan (over one horizon or the whole mission). Returns
        None if no such plan exists (``plan`` then relaxes the clearance, and in
        the end keeps the first plan: safety is the tube's to certify).
        """
        s = self._settings
        clearance = s.planner.clearance * ladder[0].clearance_scale
        horizon = s.tube.horizon
        window = plan.times <= start_time + horizon + _GRID_TOLERANCE
        times = plan.times[window]
        offsets = plan.planned_positions[window][:, None, :] - forecast.centers(times)
        required = (forecast.radii + s.task.vehicle_radius + clearance)[None, :] + (
            forecast.set_radii(times))
        conflict = np.any(np.linalg.norm(offsets, axis=2) < required, axis=0)
        if not conflict.any():
            return plan
        # The sweep starts where the obstacle is when the plan comes closest to its
        # nominal position, less the time it takes to cover the required distance
        # there (so the new route passes behind the obstacle's set), but not
        # before the plan's start.
        closest = np.argmin(np.linalg.norm(offsets, axis=2), axis=0)
        reach = required[closest, np.arange(len(forecast))][conflict]
        closest = closest[conflict]
        speed = np.linalg.norm(forecast.velocities[conflict], axis=1)
        sweep_start = np.maximum(start_time, times[closest] - reach / np.maximum(speed, 1e-9))
        centers = forecast.centers(sweep_start)[np.arange(len(sweep_start)),
                                                np.flatnonzero(conflict)]
        # The nominal motion only: the set's growth is the tube test's to account.
        discs = swept_discs(centers, (forecast.radii + forecast.position_error)[conflict],
                            forecast.velocities[conflict], s.planner.obstacle_sweep * horizon)
        ends = np.vstack([state[None, :2], goals])
        distance = np.linalg.norm(ends[:, None, :] - discs[None, :, :2], axis=2)
        keep = np.all(distance > discs[None, :, 2] + s.task.vehicle_radius + clearance, axis=0)
        obstacles = np.vstack([np.asarray(s.task.obstacles, dtype=float).reshape(-1, 3),
                               discs[keep]])
        try:
            return make(state, goals, start_time, None, start_acceleration, ladder,
                        obstacles=obstacles, lag_state=lag_state)
        except NoFeasibleTrajectoryError:
            return None
