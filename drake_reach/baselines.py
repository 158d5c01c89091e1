"""The two baselines of Table I, as policies of the scheduling core.

``OpenLoopPolicy`` (row 1) makes the initial check only and plays the whole
mission open loop. ``PeriodicPolicy`` (row 4) is the closed loop: the state is
checked at ``timing.rate`` and the PD law ``u = a_tau + K_P (p_tau - y_p) + K_D
(v_tau - y_v)`` acts on each measurement until the next. Both plan the whole
mission once, at the first check, with no tube (so no t_c, t_d or certificate).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from drake_reach.lag_certificate import certify_lag
from drake_reach.planning import NoFeasibleTrajectoryError, PlanningError, remaining_goals
from drake_reach.segments import InputSegment
from drake_reach.policy import Policy
from drake_reach.policy_state import PolicyState
from drake_reach.records import CheckRecord


class _WholeMissionPolicy(Policy):
    """A policy whose first check plans the whole mission (the baselines)."""

    def _first_check(self, state, time, y, obstacles) -> PolicyState:
        reading = self._read(state, time, y, obstacles)
        ended, progress = self._end_before_planning(state, reading)
        if ended is not None:
            return ended
        s, r = self._settings, reading
        try:
            plan = self._replanner.plan(r.initial_set.center, r.goals, r.plan_start, None,
                                        np.zeros(2), forecast=r.forecast,
                                        whole_mission=True)
        except NoFeasibleTrajectoryError as error:
            return self._abort(state, r.record(), r,
                               "no feasible trajectory: " + " ".join(str(error).split()))
        except PlanningError as error:
            return self._abort(state, r.record(), r,
                               "replanning failed: " + " ".join(str(error).split()))
        # Its online simulation does not fly the lag: the bounded reading.
        lag_bound, input_shape, _ = certify_lag(s.lag, s.tube, np.zeros((0, 2)),
                                                plan.inputs, predict=False)
        record = r.record(plan=plan, compute_time=r.clock.wall(), lag_bound=lag_bound,
                          input_shape=r.inflation * np.asarray(input_shape, dtype=float))
        segment = InputSegment(r.plan_start, s.tube.dt, plan.inputs, hold_last=False)
        return replace(state, next_measurement_time=self._after_first_check(),
                       segments=(segment,), goals=r.goals, records=(record,),
                       history=np.zeros((0, 2)), compute_time=record.compute_time,
                       budget=self._budget((r.clock.real(),)),
                       recent_compute=(r.clock.real(),), progress=progress,
                       obstacle_inflation=r.obstacle_inflation, initial_cover=r.cover)

    def _after_first_check(self) -> float:
        raise NotImplementedError


class OpenLoopPolicy(_WholeMissionPolicy):
    """Table I, row 1: one check at t = 0, then the whole mission open loop.

    ``step.measure_at`` is inf after the first check: the mission ends when the
    plan does (a Drake simulation stops at ``MissionParts.time_limit``).
    """

    MODES = ("open-loop",)

    def event_grids(self) -> list[tuple[float, float]]:
        return []

    def advance(self, state: PolicyState, time: float, measurement,
                obstacles=None) -> PolicyState:
        time, y, obstacles = self._validated(state, time, measurement, obstacles)
        if state.records:
            raise ValueError("an open-loop mission takes one check, at t = 0; got a "
                             f"second at t = {time!r}")
        return self._with_rows(state, self._first_check(state, time, y, obstacles))

    def _after_first_check(self) -> float:
        return math.inf


class PeriodicPolicy(_WholeMissionPolicy):
    """Table I, row 4: the closed-loop baseline, a check every 1 / ``timing.rate`` s.

    Each check reads y and holds ``u = a_tau + K_P (p_tau - y_p) + K_D (v_tau -
    y_v)`` (the whole-mission plan's p_tau, v_tau, a_tau at that instant) until
    the next one; the mission ends when a check confirms the final goal.
    """

    MODES = ("periodic",)

    @property
    def period(self) -> float:
        return 1.0 / self._settings.timing.rate

    def event_grids(self) -> list[tuple[float, float]]:
        return [(self.period, 0.0)]

    def advance(self, state: PolicyState, time: float, measurement,
                obstacles=None) -> PolicyState:
        time, y, obstacles = self._validated(state, time, measurement, obstacles)
        if not state.records:
            return self._with_rows(state, self._first_check(state, time, y, obstacles))
        return self._with_rows(state, self._closed_loop_check(state, time, y))

    def _after_first_check(self) -> float:
        return self.period

    def _next_sample(self, time: float) -> float:
        # The next tick of the periodic event, computed as Drake computes it
        # (k * period, offset 0).
        return (round(time / self.period) + 1) * self.period

    def _closed_loop_check(self, state, time, y) -> PolicyState:
        s = self._settings
        clock = self._clock.start(s.timing.compute_time)
        plan = state.records[0].plan
        # The one plan runs through all the goals.
        goals = remaining_goals(s.task.goals, plan, time, y[:2], s.task.goal_tolerance)
        if len(goals) == 0:
            record = CheckRecord(time, y, time, None, None, None, None, math.inf, False,
                                 clock.wall(), goal_reached=True)
            return replace(state, next_measurement_time=math.inf, goals=goals,
                           records=state.records + (record,), done=True, outcome="goal",
                           outcome_reason="the final goal was confirmed within "
                           f"lambda_g = {s.task.goal_tolerance:g} m")
        p_tau, v_tau, a_tau = (value[0] for value in plan.trajectory.evaluate([time]))
        k_p, k_d = plan.gains
        command = a_tau + k_p * (p_tau - y[:2]) + k_d * (v_tau - y[2:])
        segment = InputSegment(time, s.tube.dt, command[None, :], hold_last=True)
        elapsed = clock.wall()
        record = CheckRecord(time, y, time, None, None, None, None, time + self.period,
                             False, elapsed)
        return replace(state, next_measurement_time=self._next_sample(time),
                       segments=(segment,), goals=goals, records=state.records + (record,),
                       compute_time=state.compute_time + elapsed)
