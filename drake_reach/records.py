"""What each state check saw and decided: ``CheckRecord``, the check reasons and the
schedule rows (the ``schedule`` port's layout).

A record is written by the scheduling core (``drake_reach.policy``) at every check
and read by everything downstream: the Drake block's ``schedule`` port, the
post-flight audits (``drake_reach.evaluation``), plots and reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.scheduling import CheckDecision, ObstacleForecast

#: Layout of the ``schedule`` vector (the scheduler's output port), one entry per
#: index. Times are absolute simulation times in s. ``SCHEDULE_NEXT_CHECK``: when
#: the next check reads the sensor (t_{s+1} - t_r; t_{s+1} itself when t_r = 0, as
#: in the built-in scenarios); inf when no check is scheduled (open loop after its
#: one check, the mission's end). ``SCHEDULE_COLLISION_TIME``,
#: ``SCHEDULE_DEVIATION_TIME``: t_c (eq. 4) and t_d (eq. 5) of the last check's
#: tube, inf when the tube never hits an obstacle / never leaves lambda_d (or
#: liveness is off), NaN when that check made no tube. ``SCHEDULE_REASON``: one of
#: the ``REASON_*`` codes. ``SCHEDULE_CHECKS``, ``SCHEDULE_FORCED``: checks and
#: forced checks so far.
SCHEDULE_NEXT_CHECK = 0
SCHEDULE_COLLISION_TIME = 1
SCHEDULE_DEVIATION_TIME = 2
SCHEDULE_REASON = 3
SCHEDULE_CHECKS = 4
SCHEDULE_FORCED = 5
SCHEDULE_SIZE = 6

#: Why the next check is when it is (``SCHEDULE_REASON``).
#: none: no next check was scheduled by a tube (open loop's one check).
REASON_NONE = 0
#: collision: eq. 6 chose t_c (eq. 4).
REASON_COLLISION = 1
#: deviation: eq. 6 chose t_d (eq. 5).
REASON_DEVIATION = 2
#: horizon: neither t_c nor t_d fell inside the tube; the next check is at T.
REASON_HORIZON = 3
#: goal: moved earlier to the plan's arrival at (or a lead before) a goal.
REASON_GOAL = 4
#: forced: not even one step could be certified (Lemma 1 not kept to the next check).
REASON_FORCED = 5
#: rate: the closed-loop baseline's next sample at ``schedule.rate``.
REASON_RATE = 6
#: end: this check confirmed the final goal; no next check.
REASON_END = 7
#: aborted: this check ended the mission without the goal (``outcome_reason``).
REASON_ABORTED = 8
#: deadline: this check overran the compute time it was scheduled with; its plan
#: was dropped and the next check comes as soon as the computation is over.
REASON_DEADLINE = 9
#: monitor: a per-tick measurement of the velocity channel contradicted the tube
#: in force (its velocity set, or the U its realized input error must stay in), so
#: the next check was moved to the next tick (``CheckRecord.monitor_alarm``).
REASON_MONITOR = 10
#: stop: moved earlier so that the plan's stop from there is certified to rest.
REASON_STOP = 11
# Codes 12 and up are free for new reasons; add them to REASON_NAMES too.

#: Code -> name.
REASON_NAMES = {REASON_NONE: "none", REASON_COLLISION: "collision",
                REASON_DEVIATION: "deviation", REASON_HORIZON: "horizon",
                REASON_GOAL: "goal", REASON_FORCED: "forced", REASON_RATE: "rate",
                REASON_END: "end", REASON_ABORTED: "aborted",
                REASON_DEADLINE: "deadline", REASON_MONITOR: "monitor",
                REASON_STOP: "stop"}
#: Name -> code.
REASON_CODES = {name: code for code, name in REASON_NAMES.items()}

#: Why the first check was made (``check_reasons``): the mission's start.
START = "start"


def check_reasons(next_check_reasons) -> tuple[str, ...]:
    """Why each check was made, from why each check scheduled the next one
    (``next_check_reasons``, the ``REASON_NAMES`` of the schedule rows): the first
    was the start, every later one was made when the check before it said."""
    reasons = tuple(next_check_reasons)
    return ((START,) + reasons[:-1]) if reasons else ()


@dataclass(frozen=True, eq=False)
class CheckRecord:
    """What one state check (Algorithm 1, lines 9-17) saw and decided.

    Attributes:
        measurement_time: t_{s+1} - t_r, when the sensor was read.
        measurement: y, the measured [x, y, v_x, v_y].
        plan_start_time: t_{s+1}, when the new plan and tube start.
        initial_set: the tube's initial set at plan_start_time (eps(y, N_x),
            propagated through the old inputs over t_r).
        plan: the new open-loop plan, or None when the mission ended here.
        tube: its reach tube (None in the open-loop and periodic modes).
        decision: the eqs. 4-6 decision on the tube, if any.
        next_time: the t_{s+1} scheduled for the next check.
        forced: True when not even the first step of the new tube could be certified
            (or t_r did not fit before it): Lemma 1 cannot be kept up to next_time.
        compute_time: wall time of this check's replan + tube + decision, in s.
        goal_reached: True when this check ended the mission.
        lag_bound: the certified bound on the cascade's lag over the new plan
            (m/s^2), or None.
        input_shape: the U its tube used (times ``inflation``): with the
            "predicted" lag model a ball covering the injected noise and the
            prediction's margin; with "bounded" the scenario's, or larger when
            the plan's certified lag exceeds the allowance.
        predicted_lag: the cascade's predicted lag behind this plan
            (``attitude_lag.PredictedLag``) that the tube's centers follow, or
            None (the "bounded" lag model, no certificate).
        certified_until: the end of the interval [plan_start_time,
            certified_until] on which this plan's tube certifies Lemma 1 (the
            decision's t_{s+1}, or plan_start_time when not one step is); None
            when the plan has no tube or was not flown.
        failure: why this check could not keep Lemma 1 up to the next one (one
            sentence), or None.
        assumption_violation: the measurement E(y, N_x) was disjoint from the
            reach set the tube in force predicted for this instant: the wind or
            eta_u left its bound (or the sensor its N_x).
        inflation: the factor on U and the wind bound of this check's tube (1
            until an assumption violation).
        budget: the t_r this check was scheduled with: its plan starts at
            measurement_time + budget.
        aborted: this check ended the mission without the goal.
        obstacle_violations: the moving obstacles (their indices) whose
            measurement at this check contradicted the forecast of the check
            before (``ObstacleForecast.contradicted_by``). Empty when none did.
        obstacle_inflation: the factors on the moving obstacles' velocity bounds
            in this check's forecast, or None without moving obstacles.
        obstacle_forecast: the moving obstacles' reach sets from this check's
            measurement of them (``ObstacleForecast``), or None.
        stops: the stops this check handed the vehicle over to, in the order
            they take over (``CheckRecord``s with ``contingency`` set, each flown
            from its ``plan_start_time``; ``drake_reach.contingency``): the stop
            of the plan in force, flown when no new plan took over at its branch
            (this check aborted, missed its deadline or could not certify a step,
            or its plan starts later), and a stop planned from this check's own
            measurement where that one is better.
        contingency: this record is a stop, not a check: ``plan`` brakes the
            vehicle to rest from the branch point of the plan it was made for.
        velocity_tube: with two-rate sensing, the closed velocity loop's tube
            (``velocity_loop.VelocityLoopTube``: ``tube`` is its ``ReachTube``, its
            velocity sets are the per-tick monitor's), else None.
        input_violations: controller ticks of this plan's certified time at which
            the per-tick monitor found a window whose realized input error left
            this tube's U (``tick_monitor``; 0 without a velocity channel).
        velocity_violations: ticks of this plan's certified time at which the
            velocity measurement contradicted this tube's velocity set.
        monitor_alarm: "input" or "velocity" when such a tick moved the next check
            to the tick after it (``reason`` "monitor"); None otherwise.
    """

    measurement_time: float
    measurement: np.ndarray
    plan_start_time: float
    initial_set: Ellipsoid | None
    plan: object | None
    tube: object | None
    decision: CheckDecision | None
    next_time: float
    forced: bool
    compute_time: float
    goal_reached: bool = False
    lag_bound: float | None = None
    input_shape: np.ndarray | None = None
    predicted_lag: object | None = None
    certified_until: float | None = None
    failure: str | None = None
    assumption_violation: bool = False
    inflation: float = 1.0
    budget: float = 0.0
    aborted: bool = False
    obstacle_violations: tuple = ()
    obstacle_inflation: tuple | None = None
    obstacle_forecast: ObstacleForecast | None = None
    stops: tuple = ()
    contingency: bool = False
    stop_reserved: bool = False
    velocity_tube: object | None = None
    input_violations: int = 0
    velocity_violations: int = 0
    monitor_alarm: str | None = None

    @property
    def plan_attempt(self):
        """The rung of the planner's fallback ladder (``planning.PlanAttempt``)
        that produced ``plan``, or None."""
        return None if self.plan is None else self.plan.trajectory.attempt

    @property
    def reason(self) -> str | None:
        """Why the next check is at ``next_time``: eq. 6's "collision", "deviation"
        or "horizon"; "goal" when it was moved earlier to the plan's arrival at a
        goal; "stop" when it was moved earlier so that the plan's stop branching
        there is certified to rest (``TimingSettings.stop_reserve``); "forced" when not even one step could be certified (or t_r did not
        fit); "deadline" when the check overran its compute budget and its plan
        was dropped; "monitor" when a per-tick measurement moved it to the next
        tick (``monitor_alarm``); "aborted" when it ended the mission; None when
        there is no tube (open loop, closed loop, the mission's end)."""
        if self.aborted:
            return "aborted"
        if self.failure is not None and self.failure.startswith(DEADLINE_FAILURE):
            return "deadline"
        if self.monitor_alarm is not None:
            return "monitor"
        if self.decision is None:
            return None
        if self.forced:
            return "forced"
        if self.stop_reserved:
            return "stop"
        if self.next_time < self.decision.next_time - 1e-9:
            return "goal"
        return self.decision.reason


#: How a missed deadline's ``CheckRecord.failure`` begins.
DEADLINE_FAILURE = "missed deadline"


def flown_plans(records) -> list:
    """Every plan the vehicle flew, in the order they took over: the checks' plans
    and the stops they handed over to (``CheckRecord.stops``), as ``CheckRecord``s
    (a plan is in force from its ``plan_start_time`` until the next one's)."""
    flown = []
    for record in records:
        flown.extend(record.stops)
        if record.plan is not None and not record.contingency:
            flown.append(record)
    return flown


def check_reason_code(record: CheckRecord, mode: str) -> int:
    """The ``REASON_*`` code of one check (see ``CheckRecord.reason``)."""
    if record.goal_reached:
        return REASON_END
    reason = record.reason
    if reason is not None:
        return REASON_CODES[reason]
    return REASON_RATE if mode == "periodic" else REASON_NONE


def decision_times(record: CheckRecord) -> tuple[float, float]:
    """(t_c, t_d) of a check's decision: inf for "none in the tube", NaN for no tube."""
    decision = record.decision
    if decision is None:
        return math.nan, math.nan
    return tuple(math.inf if value is None else float(value)
                 for value in (decision.collision_time, decision.deviation_time))


def schedule_row(record: CheckRecord, mode: str, next_check: float, checks: int,
                 forced: int) -> tuple:
    """One row of ``check_schedule``: [check time, then the ``SCHEDULE_*`` vector
    this check wrote] (``next_check``: when the next check reads the sensor)."""
    return (record.measurement_time, next_check, *decision_times(record),
            float(check_reason_code(record, mode)), float(checks), float(forced))
