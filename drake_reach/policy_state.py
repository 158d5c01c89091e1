"""The scheduling core's data: the state between checks and what a check hands on.

``PolicyState`` is all a policy (``drake_reach.policy``) needs between checks, as one
immutable value (the Drake block keeps it in its Context); ``Step`` is what the
vehicle must do until the next check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.segments import active_segment
from drake_reach.records import CheckRecord, flown_plans

# Plan start times live on the controller grid; a plan in force at a time that
# agrees with its start up to round-off has started.
_GRID_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class Step:
    """What the vehicle must do until the next check.

    Attributes:
        measure_at: when to take the next measurement (t_{s+1} - t_r); inf when
            no check is scheduled.
        next_check_time: t_{s+1}, when the next plan will start (inf: none).
        reason: why the next check is when it is (``CheckRecord.reason``).
        plan: the plan this check made (``OpenLoopPlan``), or None.
        tube: its reach tube, or None.
        decision: the eqs. 4-6 decision on the tube, or None.
        done: the mission is over: no more checks.
        outcome: "goal" or "aborted" once ``done``; None before.
        outcome_reason: one sentence saying why.
        record: the ``CheckRecord`` of this check (None before the first).
        segments: the ``InputSegment``s the vehicle flies meanwhile.
    """

    measure_at: float
    next_check_time: float
    reason: str | None
    plan: object | None
    tube: object | None
    decision: object | None
    done: bool
    outcome: str | None
    outcome_reason: str | None
    record: CheckRecord | None
    segments: tuple

    def command(self, time: float) -> np.ndarray:
        """The planned acceleration held at ``time`` (2,), zero when no plan is
        in force (the zero-order hold of ``player.OpenLoopInputPlayer``)."""
        segment = active_segment(self.segments, time)
        return np.zeros(2) if segment is None else segment.input_at(time)


@dataclass(frozen=True, eq=False)
class PolicyState:
    """The scheduling state between checks (immutable).

    Attributes:
        next_measurement_time: when the next check reads the sensor (inf: none).
        next_plan_tick: the controller tick of t_{s+1}, the next plan's start.
        next_plan_start: t_{s+1} itself (``next_plan_tick`` dt), s.
        segments: the plan segments the player may still need.
        goals: the goals still to visit.
        records: the ``CheckRecord``s so far.
        rows: one ``records.schedule_row`` per check.
        history: the commands held before the last flown plan (its last second).
        done, outcome, outcome_reason: whether and how the mission ended.
        budget: the t_r the pending measurement was scheduled with.
        recent_compute: real compute times of the last checks (a measured t_r).
        failures: consecutive checks that could not keep Lemma 1.
        inflation: the factor on U and the wind bound (assumption monitor).
        obstacle_inflation: the factors on the moving obstacles' bounds.
        progress: the stall rule's mark (``goal_caps.progress``).
        ending: after an abort, the mission ends at next_measurement_time.
        missed_arrivals: checks at the final goal's arrival that could not
            confirm it.
        initial_cover: the shape that covers the tubes' initial sets
            (``measured_set.covering_shape``).
        compute_time: total wall time of the checks, s.
        contingency: the certified stop of the plan in force (``drake_reach.
            contingency``), in the player's segments from its branch on, or None.
        contingency_used: it was handed over to (the vehicle flies it).
    """

    next_measurement_time: float = 0.0
    next_plan_tick: int = 0
    next_plan_start: float = 0.0
    segments: tuple = ()
    goals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    records: tuple = ()
    rows: tuple = ()
    history: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    done: bool = False
    outcome: str | None = None
    outcome_reason: str | None = None
    budget: float = 0.0
    recent_compute: tuple = ()
    failures: int = 0
    inflation: float = 1.0
    obstacle_inflation: tuple | None = None
    progress: tuple | None = None
    ending: bool = False
    missed_arrivals: int = 0
    initial_cover: np.ndarray | None = None
    compute_time: float = 0.0
    contingency: CheckRecord | None = None
    contingency_used: bool = False

    def __deepcopy__(self, memo):
        # Drake deep-copies abstract state whenever it clones a context; this value
        # is immutable (its tuples hold immutable records), so sharing it is a
        # correct and O(1) copy.
        return self

    def last_flown(self) -> CheckRecord | None:
        """The last check whose plan was flown (or is about to be)."""
        for record in reversed(self.records):
            if record.plan is not None:
                return record
        return None

    def record_in_force(self, time: float) -> CheckRecord | None:
        """The plan flown at ``time``: a check's, or the stop one handed over to
        (``records.flown_plans``)."""
        pending = self.contingency
        if (pending is not None and not self.contingency_used
                and pending.plan_start_time < time - _GRID_TOLERANCE):
            # Past its branch no new plan took over (or the check deciding it is
            # being made): the stop is flown.
            return pending
        for record in reversed(flown_plans(self.records)):
            if record.plan_start_time <= time + _GRID_TOLERANCE:
                return record
        return None

    @property
    def step(self) -> Step:
        """The ``Step`` this state stands for (what to fly until the next check)."""
        record = self.records[-1] if self.records else None
        return Step(
            measure_at=self.next_measurement_time,
            next_check_time=(math.inf if self.done or not math.isfinite(
                self.next_measurement_time) else self.next_plan_start),
            reason=None if record is None else record.reason,
            plan=None if record is None else record.plan,
            tube=None if record is None else record.tube,
            decision=None if record is None else record.decision,
            done=self.done, outcome=self.outcome, outcome_reason=self.outcome_reason,
            record=record, segments=self.segments)


@dataclass(frozen=True, eq=False)
class Reading:
    """One check's measurement and what follows from it before any planning (the
    policy's working value inside one ``advance``; ``record`` makes its
    ``CheckRecord``)."""

    time: float
    y: np.ndarray
    first: bool
    budget: float
    plan_tick: int
    plan_start: float
    violation: bool
    inflation: float
    initial_set: Ellipsoid
    cover: np.ndarray
    goals: np.ndarray
    previous: CheckRecord | None
    forecast: object | None
    obstacle_violations: tuple
    obstacle_inflation: tuple | None
    clock: object

    def record(self, **fields) -> CheckRecord:
        """This check's ``CheckRecord``, with ``fields`` set."""
        values = dict(measurement_time=self.time, measurement=self.y,
                      plan_start_time=self.plan_start, initial_set=self.initial_set,
                      plan=None, tube=None, decision=None, next_time=math.inf,
                      forced=False, compute_time=self.clock.wall(),
                      assumption_violation=self.violation, inflation=self.inflation,
                      budget=self.budget, obstacle_violations=self.obstacle_violations,
                      obstacle_inflation=self.obstacle_inflation,
                      obstacle_forecast=self.forecast)
        values.update(fields)
        return CheckRecord(**values)
