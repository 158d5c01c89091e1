"""Algorithm 1 of the paper as a plant-agnostic core: self-triggered scheduling and
replanning that knows nothing of Drake's systems framework.

A vehicle, simulated or real, is driven by a loop of a few lines::

    policy = SelfTriggeredPolicy(scenario, "safety-liveness")
    step = policy.start(y0)                    # y0: measured [x, y, v_x, v_y] at t = 0
    while not step.done:
        ...                                    # fly step.command(t) for t < step.measure_at
        step = policy.check(step.measure_at, y)   # y measured at step.measure_at
    print(step.outcome, step.outcome_reason, policy.records)

At every check (lines 9-17) the policy reads y, stops if ``||y_p - p_g|| <=
lambda_g`` with only the final goal left, otherwise replans a minimum-acceleration
trajectory and its open-loop inputs u(t_s : t_s + T) (``replanning``), computes its
reach tube R (``reach_tube``) and decides t_{s+1} by eq. 6 (``scheduling.next_check``).
Around that sit named pieces, each testable on its own: the compute budget t_r and
its deadline (``timing``), the assumption monitor (``monitor``), the checks moved
earlier near a goal and the stall rule (``goal_caps``), the cascade's lag
certificate (``lag_certificate``) and the moving obstacles' forecasts.

Compute time t_r is handled soundly: the measurement is taken at t_{s+1} - t_r while
the old plan is still flown (its tube is certified up to t_{s+1}), the measured set
eps(y, N_x) is propagated through the old inputs over t_r, and the new plan and
tube start from that set at t_{s+1}.

The state between checks is an immutable ``PolicyState``: ``advance(state, time,
y)`` returns the next one and changes nothing else, which is what the Drake block
(``drake_reach.scheduler``) keeps in its Context. ``start`` and ``check`` are the
same calls on a state the policy object keeps for a plain loop.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from drake_reach.attitude_lag import filter_state
from drake_reach.ellipsoid import Ellipsoid
from drake_reach import goal_caps, monitor
from drake_reach.lag_certificate import certify_lag, command_history, commanded
from drake_reach.measured_set import carried_set, covering_shape
from drake_reach.planning import NoFeasibleTrajectoryError, PlanningError, remaining_goals
from drake_reach.segments import InputSegment, take_over
from drake_reach.policy_state import PolicyState, Reading, Step
from drake_reach.reach_tube import reach_tube
from drake_reach.contingency import (better_stop, certified_to_rest, contingency_stop,
                                     fresh_stop, reserved_stop, stop_segment, stop_sentence)
from drake_reach.records import DEADLINE_FAILURE, schedule_row
from drake_reach.replanning import Replanner
from drake_reach.scheduling import next_check
from drake_reach.settings import settings_for
from drake_reach.timing import ComputeClock, ControllerGrid, measured_budget
from drake_reach.validation import as_finite_array

# Plan start times live on the controller grid; comparisons of times computed two
# ways (a tick, a tube sample) allow for their round-off.
_GRID_TOLERANCE = 1e-9


class Policy:
    """What the policies have in common: settings, the compute clock, the state a
    plain loop keeps, the validation of a check's arguments, the reading of a
    measurement and the ends of a mission (the goal confirmed, an abort).

    Subclasses set ``MODES`` and implement ``advance``.
    """

    #: The modes the policy flies.
    MODES = ()

    def __init__(self, scenario=None, mode: str | None = None, *, settings=None,
                 clock: ComputeClock | None = None):
        settings = settings_for(scenario, mode, settings)
        if settings.mode not in self.MODES:
            raise ValueError(f"mode must be one of {', '.join(self.MODES)} for a "
                             f"{type(self).__name__}, got {settings.mode!r} "
                             "(drake_reach.make_policy picks the policy of a mode)")
        self._settings = settings
        self._grid = ControllerGrid(settings.tube.dt)
        self._replanner = Replanner(settings)
        self._clock = ComputeClock() if clock is None else clock
        self._state = None

    @property
    def settings(self):
        return self._settings

    @property
    def grid(self) -> ControllerGrid:
        return self._grid

    @property
    def moving_obstacle_count(self) -> int:
        """m, the moving obstacles whose positions every check takes."""
        return 0 if self._settings.moving is None else len(self._settings.moving)

    @property
    def state(self) -> PolicyState | None:
        """The state ``start``/``check`` keep (None before ``start``)."""
        return self._state

    @property
    def records(self) -> tuple:
        """The ``CheckRecord``s of the checks made by ``start``/``check``."""
        return () if self._state is None else self._state.records

    def initial_state(self) -> PolicyState:
        """The state before the first check (due at t = 0)."""
        return PolicyState(goals=np.asarray(self._settings.task.goals))

    def start(self, measurement, obstacles=None) -> Step:
        """The first check (Algorithm 1, lines 1-5), at t = 0."""
        self._state = self.advance(self.initial_state(), 0.0, measurement, obstacles)
        return self._state.step

    def check(self, time: float, measurement, obstacles=None) -> Step:
        """A check at ``time`` (normally ``step.measure_at``) with ``measurement``
        y = [x, y, v_x, v_y] measured then (lines 9-17)."""
        if self._state is None:
            raise ValueError("check before start: call policy.start(y0) first")
        self._state = self.advance(self._state, time, measurement, obstacles)
        return self._state.step

    def advance(self, state: PolicyState, time: float, measurement,
                obstacles=None) -> PolicyState:
        """The state after a check at ``time`` with ``measurement`` (a pure
        function of its arguments and the compute clock)."""
        raise NotImplementedError

    def event_grids(self) -> list[tuple[float, float]]:
        """(period, offset) of the periodic grids every measurement time lies on
        (``offset + k period``, exactly as Drake times a periodic event)."""
        raise NotImplementedError

    @property
    def observes_velocity(self) -> bool:
        """Whether the policy takes a velocity measurement at every tick
        (``observe``; ``drake_reach.two_rate``)."""
        return False

    def observe(self, state: PolicyState, time: float, velocity) -> PolicyState:
        """The state after the velocity ``velocity`` measured at the tick ``time``
        (every tick k dt, in order, before the check at the tick after it; pure).
        Only the policies with a velocity channel take it (``observes_velocity``)."""
        raise ValueError(f"a {type(self).__name__} has no velocity channel "
                         "(uncertainty.velocity_sensor); it observes nothing per tick")

    # --- one check -------------------------------------------------------------------

    def _validated(self, state, time, measurement, obstacles):
        if state.done:
            raise ValueError(f"the mission is over ({state.outcome}: "
                             f"{state.outcome_reason}); it takes no more checks")
        time = float(as_finite_array("time", time, shape=()))
        if not state.records and time != 0.0:
            raise ValueError(f"time of the first check must be 0, got {time!r}")
        if state.records and time <= state.records[-1].measurement_time:
            raise ValueError(f"time must be after the last check at "
                             f"{state.records[-1].measurement_time!r} s, got {time!r}")
        y = as_finite_array("measurement", measurement, shape=(4,)).copy()
        count = self.moving_obstacle_count
        if count:
            if obstacles is None:
                raise ValueError(f"obstacles must give the {count} moving obstacles' "
                                 "measured positions, got None")
            obstacles = as_finite_array("obstacles", obstacles).reshape(-1, 2) \
                if np.size(obstacles) == 2 * count else as_finite_array(
                    "obstacles", obstacles, shape=(count, 2))
        elif obstacles is not None and np.size(obstacles):
            raise ValueError(f"obstacles must be None: the scenario has no moving "
                             f"obstacles, got {np.shape(obstacles)}")
        return time, y, obstacles

    def _read(self, state, time, y, obstacles) -> Reading:
        # The measurement, the monitor's verdict and the tube's initial set.
        s = self._settings
        clock = self._clock.start(s.timing.compute_time)
        first = not state.records
        forecast, obstacle_violations, obstacle_inflation = self._forecast(state, time,
                                                                           obstacles)
        measured = Ellipsoid(y, s.tube.sensor_shape)
        # The plan computed now starts when the t_r this check was scheduled with
        # is over (the first check's compute time is spent before take-off).
        budget = 0.0 if first else state.budget
        plan_tick = 0 if first else (
            state.next_plan_tick if time == state.next_measurement_time
            else self._grid.first_tick_at_or_after(time + budget))
        plan_start = self._grid.time(plan_tick)
        violation = not first and self._contradicted(state, time, measured)
        inflation = state.inflation * (s.monitor.violation_inflation if violation else 1.0)
        cover, initial_set = covering_shape(state.initial_cover, carried_set(
            s, self._grid, state, measured, time, plan_start, inflation))
        previous = state.last_flown()
        # (No plan flown yet: the first check's plan was not certified, its stop holds.)
        goals = state.goals if previous is None else remaining_goals(
            state.goals, previous.plan, plan_start, y[:2], s.task.goal_tolerance)
        return Reading(time=time, y=y, first=first, budget=budget, plan_tick=plan_tick,
                        plan_start=plan_start, violation=violation, inflation=inflation,
                        initial_set=initial_set, cover=cover, goals=goals,
                        previous=previous, forecast=forecast,
                        obstacle_violations=obstacle_violations,
                        obstacle_inflation=obstacle_inflation, clock=clock)

    def _end_before_planning(self, state, reading):
        """(the state if the mission ends at this check before any planning, else
        None; the stall rule's progress mark)."""
        s, r = self._settings, reading
        y, goals = r.y, r.goals
        if len(goals) == 0:
            # remaining_goals retires the final goal only when the measurement is
            # within lambda_g of it: Algorithm 1's loop condition (line 6) fails.
            return replace(state, next_measurement_time=math.inf, goals=goals,
                           records=state.records + (r.record(goal_reached=True),),
                           done=True, outcome="goal", outcome_reason=(
                               "the final goal was confirmed within lambda_g = "
                               f"{s.task.goal_tolerance:g} m")), None
        limit = s.monitor.max_inflation
        if r.inflation > limit:
            return self._abort(state, r.record(), r, (
                "the measurements kept contradicting the reach tubes after the wind "
                f"and eta_u bounds were enlarged {limit:g} times: the disturbance is "
                "beyond what the mission can certify")), None
        if r.obstacle_inflation is not None and max(r.obstacle_inflation) > limit:
            j = int(np.argmax(r.obstacle_inflation))
            return self._abort(state, r.record(), r, (
                f"the measurements of moving obstacle {j} kept contradicting its "
                f"forecast after its velocity bound {s.moving.velocity_bounds[j]:g} m/s "
                f"was enlarged {limit:g} times: its motion is beyond what the mission "
                "can certify"), names_broken_bound=True), None
        hit = monitor.obstacle_at(r.initial_set.center, s.task.obstacles,
                                  s.task.vehicle_radius)
        # What the sensor says, not what happened: the truth is the flight's to
        # tell (evaluation.evaluate_flight decides `collided`).
        where = (f"the measurement put the vehicle at ({y[0]:.3f}, {y[1]:.3f}) m, "
                 f"within the sensor's error of {_sensor_radius(s):.3f} m")
        if hit is not None:
            return self._abort(state, r.record(), r, (
                f"{where}, inside obstacle {hit}'s disc grown by the vehicle radius "
                "(a measured contact)")), None
        if r.forecast is not None:
            hit = monitor.obstacle_at(r.initial_set.center, np.column_stack(
                [r.forecast.positions, r.forecast.radii]), s.task.vehicle_radius)
            if hit is not None:
                return self._abort(state, r.record(), r, (
                    f"{where}, inside moving obstacle {hit}'s measured disc grown by the "
                    "vehicle radius (a measured contact)")), None
        progress, stalled = goal_caps.progress(state.progress, r.time, goals, y,
                                               s.timing.stall_time,
                                               s.timing.progress_distance)
        if stalled:
            return self._abort(state, r.record(), r, (
                f"no progress toward the goal ({goals[0][0]:g}, {goals[0][1]:g}) m for "
                f"{s.timing.stall_time:g} s (still "
                f"{np.linalg.norm(y[:2] - goals[0]):.2f} m away)")), progress
        return None, progress

    def _abort(self, state, last_record, reading, reason, real=None,
               names_broken_bound: bool = False) -> PolicyState:
        """Ends the mission: the vehicle brakes to rest on the better of the stop of
        the plan in force (its contingency, ``drake_reach.contingency``) and one
        planned from this check's measurement, and the mission ends at rest with
        outcome "aborted" (at the first check at once, the vehicle still at its
        start; without a stop, when the plan in force's certified interval or this
        check's computation is over). Unless ``reason`` already
        ``names_broken_bound``, it is told when a moving obstacle broke its bound."""
        r, grid = reading, self._grid
        stops, stop, state = ((), None, state) if r.first else self._take_stops(
            state, r, self._stop_branch(r, real))
        last_record = replace(last_record, plan=None, tube=None, next_time=math.inf,
                              certified_until=None, aborted=True, stops=stops)
        broken = [(record.measurement_time, j)
                  for record in state.records + (last_record,)
                  for j in record.obstacle_violations]
        if broken and not names_broken_bound:
            # A broken obstacle assumption is part of why (the sets the tubes were
            # checked against did not hold the obstacle).
            time, j = broken[0]
            reason += (f"; moving obstacle {j} had broken its velocity bound (its "
                       f"measurement at t = {time:.2f} s contradicted its forecast)")
        if stop is not None:
            reason += stop_sentence(stop)
        new = replace(state, records=state.records + (last_record,), outcome="aborted",
                      outcome_reason=reason)
        if r.first:
            end = None
        elif stop is not None:
            end = round(stop.tube.times[-1] / grid.dt)   # at rest
        else:
            flown = state.last_flown()
            end = self._abort_end(r, None if flown is None else flown.certified_until, real)
        if end is None or grid.time(end) <= r.time:
            return replace(new, next_measurement_time=math.inf, done=True)
        return replace(new, next_measurement_time=grid.time(end), ending=True)

    def _stop_branch(self, reading, real) -> int:
        """Where a stop planned at this check can start: its plan's start, or the
        first tick after its computation is over when that is later."""
        r, grid = reading, self._grid
        if real is None or real <= r.budget + _GRID_TOLERANCE:
            return r.plan_tick
        return max(r.plan_tick, grid.first_tick_at_or_after(r.time + real))

    def _take_stops(self, state, reading, branch_tick: int):
        """``(stops, stop, state)`` when no new plan takes over: the stops handed over
        to (the plan in force's contingency, flown from its branch, and one planned
        from this measurement from ``branch_tick`` if it is better), the one that
        ends the flight (None without any), and the state with it in the player's
        segments, marked as flown."""
        pending = None if state.contingency_used else state.contingency
        fresh = self._fresh_stop(state, reading, branch_tick)
        stop = better_stop(state.contingency, fresh)
        stops = ()
        if pending is not None and (stop is pending or (
                fresh is not None and fresh.plan_start_time > pending.plan_start_time)):
            stops += (pending,)
        segments = state.segments
        if stop is not None and stop is fresh:
            stops += (fresh,)
            segments = take_over(segments, self._stop_segment(fresh))
        return stops, stop, replace(state, segments=segments, contingency=stop,
                                    contingency_used=stop is not None)

    def _fresh_stop(self, state, reading, branch_tick: int):
        """A stop from this check's measurement, carried to ``branch_tick``."""
        s, r, grid = self._settings, reading, self._grid
        branch = grid.time(branch_tick)
        initial = r.initial_set if branch == r.plan_start else carried_set(
            s, grid, state, Ellipsoid(r.y, s.tube.sensor_shape), r.time, branch,
            r.inflation)
        previous = state.last_flown()
        history = command_history(state.segments, state.history,
                                  None if previous is None else previous.plan_start_time,
                                  branch, s.dt, s.lag.model)
        return fresh_stop(s, self._replanner, r.record(plan_start_time=branch,
                                                       initial_set=initial), history,
                          None if previous is None else previous.plan.trajectory)

    def _abort_end(self, reading, certified, real) -> int:
        """The tick at which an aborted mission without a stop ends: when this
        check's computation is over, or the end of the certified interval in force
        if later."""
        r, grid = reading, self._grid
        tick, steps = grid.tick_of(r.time), grid.whole_steps(r.budget)
        if (real is None or real <= r.budget) and tick is not None and steps is not None:
            ready = tick + steps
        else:
            ready = grid.first_tick_at_or_after(
                r.time + (r.budget if real is None else max(real, r.budget)))
        # certified_until is a tube sample (or a plan start): on the grid.
        return ready if certified is None else max(ready, round(certified / grid.dt))

    # --- hooks of the policies with a velocity channel (drake_reach.two_rate) ---------

    def _contradicted(self, state, time, measured) -> bool:
        """Whether the check's measured set proves the tube in force wrong."""
        return monitor.contradicts_tube(state.record_in_force(time), time, measured)

    def _plan_tube(self, state, reading, plan, history) -> dict:
        """The plan's tube and what its record keeps: tube, lag_bound, input_shape
        (U, times the inflation), predicted_lag."""
        s, r = self._settings, reading
        lag_bound, input_shape, predicted = certify_lag(s.lag, s.tube, history, plan.inputs)
        input_shape = r.inflation * np.asarray(input_shape, dtype=float)
        tube = reach_tube(s.tube.model, r.initial_set, plan.inputs, s.tube.dt, input_shape,
                          disturbance=monitor.inflated(s.tube.wind_bound, r.inflation),
                          method=s.tube.method, start_time=r.plan_start, lag=predicted)
        return dict(tube=tube, lag_bound=lag_bound, input_shape=input_shape,
                    predicted_lag=predicted)

    def _goals_to_plan(self, state, reading) -> np.ndarray:
        """The goals the replanner aims at (the remaining goals)."""
        return reading.goals

    def _segment(self, plan_start, plan, certificate) -> InputSegment:
        """What the player flies for a certified plan."""
        return InputSegment(plan_start, self._settings.tube.dt, plan.inputs, hold_last=False)

    def _contingency(self, state, record, history, branch_tick: int):
        """The stop of ``record``'s plan branching at ``branch_tick``
        (``contingency_stop``), or None; ``state`` is the check's."""
        return contingency_stop(self._settings, self._replanner, record, history,
                                branch_tick, self._grid)

    def _stop_segment(self, stop) -> InputSegment:
        """What the player flies for a stop (``contingency.stop_segment``)."""
        return stop_segment(stop, self._settings.dt)

    # --- helpers ---------------------------------------------------------------------

    def _plan_tick_after(self, measurement_tick: int, budget: float) -> int:
        """The tick at which a plan computed from a measurement at the tick
        ``measurement_tick`` with a compute budget ``budget`` starts."""
        steps = self._grid.whole_steps(budget)
        if steps is not None:
            return measurement_tick + steps
        return self._grid.first_tick_at_or_after(self._grid.time(measurement_tick) + budget)

    def _budget(self, recent) -> float:
        """t_r for the next check: the scenario's, or (measured) the largest of
        the last real compute times times ``budget_factor``, rounded up to steps."""
        timing = self._settings.timing
        if timing.compute_time is not None:
            return timing.compute_time
        return measured_budget(recent, self._settings.tube.dt, timing.budget_factor)

    def _forecast(self, state, time, obstacles):
        s = self._settings
        if s.moving is None:
            return None, (), None
        previous = next((r.obstacle_forecast for r in reversed(state.records)
                         if r.obstacle_forecast is not None), None)
        return monitor.forecast_obstacles(s.moving, time, obstacles, previous,
                                          state.obstacle_inflation,
                                          s.monitor.violation_inflation)

    def _with_rows(self, old: PolicyState, new: PolicyState) -> PolicyState:
        """``new`` with the schedule rows of the records it added to ``old``."""
        added = new.records[len(old.records):]
        if not added:
            return new
        rows = old.rows
        forced = int(rows[-1][-1]) if rows else 0
        for count, record in enumerate(added, start=len(old.records) + 1):
            forced += bool(record.forced)
            next_check = (math.inf if record.goal_reached or new.done
                          else new.next_measurement_time)
            rows = rows + (schedule_row(record, self._settings.mode, next_check, count,
                                        forced),)
        return replace(new, rows=rows)


class SelfTriggeredPolicy(Policy):
    """Algorithm 1: self-triggered scheduling and replanning, for any vehicle.

    Construct it from a scenario and a mode ("safety": t_{s+1} = t_c or T;
    "safety-liveness": eq. 6), or from ``settings`` (``settings.PolicySettings``,
    e.g. a changed copy of ``settings.policy_settings(scenario, mode)``). Drive it
    with ``start`` and ``check`` (see the module docstring), or functionally with
    ``initial_state`` and ``advance``. With moving obstacles every check also takes
    their measured positions (``obstacles``, (m, 2)).

    When only the final goal remains, the next check is also capped at the plan's
    arrival time there, so that the loop condition of Algorithm 1 (line 6) is
    tested when the goal can be confirmed; a check that would come in the last
    ``timing.goal_lead_time`` before the plan passes an intermediate goal comes that
    long before it (``goal_caps``). Both only move checks earlier, which Lemma 1
    allows.

    Args:
        scenario: a ``Scenario`` or the name/path of one (with ``mode``).
        mode: "safety" or "safety-liveness".
        settings: the settings instead of ``scenario`` and ``mode``.
        clock: the ``timing.ComputeClock`` that measures each check's compute
            time (a compute overrun is injected there).
    """

    MODES = ("safety", "safety-liveness")

    def event_grids(self) -> list[tuple[float, float]]:
        """The controller grid, and (a fixed t_r that is not whole steps) the grid
        of the measurements t_{s+1} - t_r."""
        dt, compute_time = self._settings.tube.dt, self._settings.timing.compute_time
        phase = 0.0 if compute_time is None else self._grid.phase(compute_time)
        return [(dt, 0.0)] + ([(dt, phase)] if phase else [])

    def advance(self, state: PolicyState, time: float, measurement,
                obstacles=None) -> PolicyState:
        """The state after a check at ``time`` with ``measurement`` (a pure
        function of its arguments and the compute clock)."""
        time, y, obstacles = self._validated(state, time, measurement, obstacles)
        if state.ending:
            # The end of the last certified interval after an abort: no check.
            return replace(state, next_measurement_time=math.inf, done=True)
        reading = self._read(state, time, y, obstacles)
        ended, progress = self._end_before_planning(state, reading)
        if ended is None:
            ended = self._plan_and_schedule(state, reading, progress)
        return self._with_rows(state, ended)

    def _plan_and_schedule(self, state, reading, progress) -> PolicyState:
        # Lines 13-17: replan, the plan's tube and lag certificate, then t_{s+1}.
        s, r = self._settings, reading
        dt = s.tube.dt
        y, goals, previous = r.y, r.goals, r.previous
        # Checks at the plan's arrival that could not confirm the final goal: the
        # drift over the approach exceeded lambda_g. After the second such miss,
        # approach with checks close enough to confirm it (``cap_for_confirmation``).
        near = float(np.linalg.norm(y[:2] - goals[0])) < 3.0 * s.task.goal_tolerance
        missed = state.missed_arrivals + int(
            previous is not None and len(goals) == 1 and (previous.reason == "goal" or near))
        history = command_history(state.segments, state.history,
                                  None if previous is None else previous.plan_start_time,
                                  r.plan_start, dt, s.lag.model)
        # With the predicted lag, the online simulation flies the lagged model from
        # the filter state the commands so far leave (the vehicle's acceleration now).
        lag_state = (filter_state(dt, history, s.lag.model)
                     if s.lag.predicted else None)
        try:
            plan = self._replanner.plan(r.initial_set.center,
                                        self._goals_to_plan(state, r), r.plan_start,
                                        None if previous is None else previous.plan,
                                        commanded(state.segments, r.plan_start, dt),
                                        forecast=r.forecast, lag_state=lag_state)
        except NoFeasibleTrajectoryError as error:
            return self._abort(state, r.record(), r,
                               "no feasible trajectory: " + " ".join(str(error).split()))
        except PlanningError as error:
            # The planner's own checks (a start it finds inside an obstacle after
            # the t_r propagation): in flight an outcome, not bad input.
            return self._abort(state, r.record(), r,
                               "replanning failed: " + " ".join(str(error).split()))
        certificate = self._certify(state, r, plan, history, goals, reapproach=missed >= 2)
        return self._schedule(state, r, plan, certificate, history, progress, missed)

    def _certify(self, state, reading, plan, history, goals, reapproach: bool) -> dict:
        """The plan's tube, decision and the steps to t_{s+1} (capped near goals);
        ``forced`` when not even its first step is certified."""
        s, r = self._settings, reading
        dt = s.tube.dt
        parts = self._plan_tube(state, r, plan, history)
        tube = parts["tube"]
        decision = next_check(tube, plan.planned_positions, s.task.obstacles,
                              s.task.deviation_bound, vehicle_radius=s.task.vehicle_radius,
                              liveness=s.mode == "safety-liveness",
                              plan_acceleration_bound=plan.plan_acceleration_bound,
                              moving_obstacles=r.forecast)
        # Lemma 1 holds on [t_{s+1}, decision.next_time], a tube sample.
        steps = round((decision.next_time - r.plan_start) / dt)
        certificate = dict(parts, decision=decision, steps=steps, forced=steps <= 0,
                           certified_until=max(decision.next_time, r.plan_start))
        if steps <= 0:
            return certificate
        spacing = max(1, math.ceil(s.timing.goal_check_spacing / dt - 1e-9))
        steps = goal_caps.cap_at_goal_arrival(steps, plan, len(goals), r.plan_start, dt,
                                              s.timing.goal_lead_time, spacing)
        if reapproach:
            steps = goal_caps.cap_for_confirmation(steps, tube, s.tube.sensor_shape,
                                                   s.task.goal_tolerance, spacing)
        certificate["steps"] = steps
        return certificate

    def _schedule(self, state, reading, plan, certificate, history, progress,
                  missed) -> PolicyState:
        """t_r and the deadline: when the next check reads the sensor. The plan's
        stop (``contingency_stop``, branching at t_{s+1}) is part of the check's
        computation, and of its compute time."""
        s, r, grid = self._settings, reading, self._grid
        stop, reserved = None, False
        planned = r.record(plan=plan, input_shape=certificate["input_shape"],
                           velocity_tube=certificate.get("velocity_tube"))
        if not certificate["forced"]:
            stop, certificate["steps"], reserved = reserved_stop(
                lambda k: self._contingency(state, planned, history, r.plan_tick + k),
                certificate["steps"], s.timing.stop_reserve)
        elapsed = r.clock.wall()
        real = r.clock.real()
        recent = (state.recent_compute + (real,))[-s.timing.budget_history:]
        if not r.first and real > r.budget + _GRID_TOLERANCE:
            # The plan is not ready when it should start: this plan (from a state
            # that will not be) is dropped, the stop of the plan in force takes over,
            # and the sensor is read again as soon as the computation is over.
            failure = (f"{DEADLINE_FAILURE}: the check took {real:.3f} s, more than the "
                       f"{r.budget:.3f} s it was scheduled with")
            return self._hand_over(state, r, r.record(failure=failure), real, recent,
                                   grid.first_tick_after(r.time + real))
        if certificate["forced"]:
            failure = ("not one step of the new reach tube could be certified "
                       f"({certificate['decision'].reason} at once)")
            return self._hand_over(state, r, r.record(
                decision=certificate["decision"], forced=True, failure=failure), real,
                recent, grid.first_tick_after(r.time))
        if self._keeps_certified_stop(state, stop):
            failure = ("the new plan's stop could not be certified to rest from any "
                       "tick (the stop in force is)")
            return self._hand_over(state, r, r.record(
                decision=certificate["decision"], forced=True, failure=failure), real,
                recent, grid.first_tick_after(r.time))
        budget = self._budget(recent)
        next_tick = r.plan_tick + certificate["steps"]
        next_measurement = grid.measurement_time(next_tick, budget)
        earliest = grid.first_tick_after(r.time)
        forced, failure = False, None
        record_next = grid.time(next_tick)
        if next_measurement < grid.time(earliest) - _GRID_TOLERANCE:
            # The next plan cannot start by t_{s+1}: this plan's stop takes over at
            # the end of its certified interval until it does.
            failure = (f"t_r = {budget:.3f} s does not fit in the certified interval "
                       f"[{r.plan_start:.3f}, {record_next:.3f}] s")
            forced, next_measurement = True, grid.time(earliest)
            next_tick = self._plan_tick_after(earliest, budget)
        record = r.record(plan=plan, tube=certificate["tube"],
                          decision=certificate["decision"], next_time=record_next,
                          forced=forced, compute_time=elapsed,
                          lag_bound=certificate["lag_bound"],
                          input_shape=certificate["input_shape"],
                          predicted_lag=certificate["predicted_lag"],
                          certified_until=certificate["certified_until"], failure=failure,
                          stops=self._superseded_stop(state, r.plan_start),
                          stop_reserved=reserved,
                          velocity_tube=certificate.get("velocity_tube"))
        failures = state.failures + 1 if failure else 0
        if failures >= s.timing.max_failed_checks:
            return self._abort(state, record, r, (
                f"{failures} checks in a row could not be certified (last: {failure})"),
                real=real)
        segments = take_over(tuple(seg for seg in state.segments
                                   if seg.end_time > r.time + _GRID_TOLERANCE),
                             self._segment(r.plan_start, plan, certificate))
        if stop is not None:
            segments = take_over(segments, self._stop_segment(stop))
        return replace(state, next_measurement_time=next_measurement,
                       next_plan_tick=next_tick, next_plan_start=grid.time(next_tick),
                       segments=segments, goals=r.goals, records=state.records + (record,),
                       history=history, compute_time=state.compute_time + elapsed,
                       budget=budget, recent_compute=recent, failures=failures,
                       inflation=r.inflation, obstacle_inflation=r.obstacle_inflation,
                       progress=progress, missed_arrivals=missed, initial_cover=r.cover,
                       contingency=stop, contingency_used=False)

    def _keeps_certified_stop(self, state, stop) -> bool:
        """With ``stop_reserve``: whether a new plan is refused because its stop is
        not certified to rest while the stop in force (the contingency of the plan
        in force, branching where the new plan would start) is, so the vehicle
        never trades a certified stop for none."""
        pending = None if state.contingency_used else state.contingency
        return (self._settings.timing.stop_reserve and pending is not None
                and certified_to_rest(pending)
                and (stop is None or not certified_to_rest(stop)))

    @staticmethod
    def _superseded_stop(state, plan_start: float) -> tuple:
        """The contingency in force, if the new plan starts after its branch (it
        was flown meanwhile) and it is not recorded yet."""
        stop = state.contingency
        if stop is None or state.contingency_used:
            return ()
        return (stop,) if plan_start > stop.plan_start_time + _GRID_TOLERANCE else ()

    def _hand_over(self, state, reading, record, real, recent, retry) -> PolicyState:
        """A check whose plan is not flown (a missed deadline, not one step
        certified): a stop takes over (``_take_stops``), and the sensor is read
        again at the tick ``retry``; the second such check in a row aborts."""
        r, grid = reading, self._grid
        record = replace(record, next_time=grid.time(retry))
        failures = state.failures + 1
        if failures >= self._settings.timing.max_failed_checks:
            return self._abort(state, record, r, (
                f"{failures} checks in a row could not be certified (last: "
                f"{record.failure})"), real=real)
        stops, _, state = self._take_stops(state, r, self._stop_branch(r, real))
        # The goals stay those of the plan in force (this check's plan is dropped).
        budget = self._budget(recent)
        tick = self._plan_tick_after(retry, budget)
        return replace(state, next_measurement_time=grid.time(retry), next_plan_tick=tick,
                       next_plan_start=grid.time(tick),
                       records=state.records + (replace(record, stops=stops),),
                       budget=budget, recent_compute=recent, failures=failures,
                       inflation=r.inflation, obstacle_inflation=r.obstacle_inflation,
                       initial_cover=r.cover)


def make_policy(settings, clock: ComputeClock | None = None) -> Policy:
    """The policy that flies ``settings.mode``: a ``SelfTriggeredPolicy`` for
    "safety" and "safety-liveness" (with a velocity channel,
    ``settings.sensing``, ``two_rate``'s ``VelocityMonitoredPolicy`` or, for
    two-rate sensing, ``TwoRatePolicy``), the baselines' ``OpenLoopPolicy`` and
    ``PeriodicPolicy`` for "open-loop" and "periodic" (which measure no velocity
    per tick)."""
    from drake_reach.baselines import OpenLoopPolicy, PeriodicPolicy
    from drake_reach.two_rate import policy_kind

    kinds = {"open-loop": OpenLoopPolicy, "periodic": PeriodicPolicy}
    kind = kinds.get(getattr(settings, "mode", None)) or policy_kind(settings,
                                                                     SelfTriggeredPolicy)
    return kind(settings=settings, clock=clock)


def _sensor_radius(settings) -> float:
    """The largest position error of the sensor (the radius of N_x's position block)."""
    block = np.asarray(settings.tube.sensor_shape)[:2, :2]
    return float(np.sqrt(max(np.linalg.eigvalsh(block)[-1], 0.0)))
