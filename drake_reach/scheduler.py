"""The self-triggered scheduler: Algorithm 1 of the paper as a Drake LeafSystem."""

from __future__ import annotations

import math
import time as wall_clock
from dataclasses import dataclass, field, replace

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from drake_reach.attitude_lag import RESIDUAL_FLOOR, PredictedLag, filter_state, predict_lag
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel
from drake_reach.online_simulation import DEFAULT_GAINS, OpenLoopPlan, replan, simulate_tracking
from drake_reach.planning import (FALLBACK_LADDER, NoFeasibleTrajectoryError, plan_trajectory,
                                  remaining_goals, swept_discs)
from drake_reach.cascade import lag_error_bound
from drake_reach.player import InputSegment, active_segment
from drake_reach.reach_tube import (DEFAULT_METHOD, METHODS, ReachTube, propagate_set,
                                    reach_tube, shape_computation_seconds)
from drake_reach.scheduling import CheckDecision, ObstacleForecast, next_check

#: The scheduling modes of Table I.
MODES = ("open-loop", "safety", "safety-liveness", "periodic")

#: How the tubes treat the cascade's lag behind the commands
#: (``SchedulerSettings.lag_model``, ``schedule.cascade_lag``): "predicted" puts its
#: linear prediction into the tube's centers and only the prediction's margin into
#: eta_u (``attitude_lag``); "bounded" puts the whole certified bound into eta_u.
LAG_MODELS = ("predicted", "bounded")

#: Tube input radii are rounded up to this (m/s^2), so that the tubes of different
#: plans share a few cached shape configurations.
INPUT_RADIUS_STEP = 0.005

# Plan start times live on the controller grid k * dt; snapping removes round-off.
_GRID_TOLERANCE = 1e-9

#: The witness's zero is put this long before the check time t_m. Witness isolation
#: cannot place a zero that falls exactly on a step end (the controller ticks end
#: steps, and t_m is usually a tick): each bisection sees no trigger at its midpoint
#: and the step shrinks to one ulp. Strictly inside the step, isolation brackets it
#: to the window 0.01 * accuracy = 1 us, so the event fires in (t_m - 0.5 us, t_m],
#: before the player's tick at t_m; the measured set is propagated over that gap.
WITNESS_LEAD = 0.5e-6

#: Consecutive checks that could not keep Lemma 1 up to the next one (no step of
#: the new tube certified, t_r not fitting in the certified interval, or a missed
#: compute deadline) before the mission is aborted. One such check is retried from a
#: fresh measurement at the earliest tick; a second in a row ends the mission.
MAX_FAILED_CHECKS = 2

#: When a measurement contradicts the tube in force (the wind or eta_u left its
#: bound), U and the wind bound of every later tube are multiplied by this (their
#: radii doubled; ``SchedulerSettings.violation_inflation``) ...
VIOLATION_INFLATION = 4.0
#: ... up to this factor (radii x 8); a violation beyond it aborts the mission.
MAX_INFLATION = VIOLATION_INFLATION ** 3

#: A measured compute time is budgeted with this factor on the largest of the
#: last few checks' (wall times jitter; a budget overrun is a missed deadline).
COMPUTE_BUDGET_FACTOR = 1.25
_COMPUTE_HISTORY = 4

#: Layout of the ``schedule`` output port, one entry per index. Times are absolute
#: simulation times in s. ``SCHEDULE_NEXT_CHECK``: when the next check reads the
#: sensor (t_{s+1} - t_r; t_{s+1} itself when t_r = 0, as in the built-in
#: scenarios); inf when no check is scheduled (open loop after its one check, the
#: mission's end). ``SCHEDULE_COLLISION_TIME``, ``SCHEDULE_DEVIATION_TIME``: t_c
#: (eq. 4) and t_d (eq. 5) of the last check's tube, inf when the tube never hits
#: an obstacle / never leaves lambda_d (or liveness is off), NaN when that check
#: made no tube. ``SCHEDULE_REASON``: one of the ``REASON_*`` codes.
#: ``SCHEDULE_CHECKS``, ``SCHEDULE_FORCED``: checks and forced checks so far.
SCHEDULE_NEXT_CHECK = 0
SCHEDULE_COLLISION_TIME = 1
SCHEDULE_DEVIATION_TIME = 2
SCHEDULE_REASON = 3
SCHEDULE_CHECKS = 4
SCHEDULE_FORCED = 5
SCHEDULE_SIZE = 6

#: Why the next check is when it is (``SCHEDULE_REASON``, ``MissionResult.check_reasons``).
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
# Codes 10 and up are free for new reasons; add them to REASON_NAMES too.

#: Code -> name, the strings of ``MissionResult.check_reasons``.
REASON_NAMES = {REASON_NONE: "none", REASON_COLLISION: "collision",
                REASON_DEVIATION: "deviation", REASON_HORIZON: "horizon",
                REASON_GOAL: "goal", REASON_FORCED: "forced", REASON_RATE: "rate",
                REASON_END: "end", REASON_ABORTED: "aborted",
                REASON_DEADLINE: "deadline"}
#: Name -> code.
REASON_CODES = {name: code for code, name in REASON_NAMES.items()}


def _input_ball(radius: float) -> np.ndarray:
    """The shape of the 2-D ball whose radius is ``radius`` rounded up to
    ``INPUT_RADIUS_STEP`` (never below it: a tube's U must cover eta_u)."""
    return (math.ceil(radius / INPUT_RADIUS_STEP) * INPUT_RADIUS_STEP)**2 * np.eye(2)


@dataclass(frozen=True)
class SchedulerSettings:
    """Everything Algorithm 1 needs to know, in SI units.

    Args:
        mode: one of ``MODES``.
        model: the planning model (eq. 3).
        dt: the controller step delta t (= T / N).
        horizon_steps: N, the reach sets per tube (T = N dt).
        sensor_shape: N_x, the shape of the sensor noise eta_x (4x4).
        input_shape: U, the shape of the input noise eta_u (2x2).
        wind_bound: the ellipsoid the wind d stays in, as the tube assumes it.
        goals: (k, 2) goals in visiting order; the last is p_g.
        obstacles: (n, 3) discs [x, y, radius].
        goal_tolerance: lambda_g.
        deviation_bound: lambda_d.
        vehicle_radius: added to every obstacle radius.
        max_speed: v_max of the planner.
        clearance: the planner's margin beyond obstacle and vehicle radii.
        compute_time: t_r in seconds, or None for "measured": the CPU time of
            the last checks (without tube-shape computations), times
            ``COMPUTE_BUDGET_FACTOR``, rounded up to whole controller steps.
        rate: the closed-loop baseline's check rate in Hz (mode "periodic").
        gains: (K_P, K_D) of the tracking law (online simulation and baseline).
        attitude_frequency: omega_n of the cascade's roll/pitch loops (rad/s), for
            the lag certificate; None skips it (U is then trusted as given).
        lag_allowance: the radius of U reserved for the cascade's lag (m/s^2).
        lag_margin: factor on the linear lag prediction.
        injected_noise_radius: the rest of U's radius (actuator noise).
        lag_model: one of ``LAG_MODELS``: "predicted" (the tube's centers follow
            the cascade's predicted lag; U's radius is the injected noise plus
            ``(lag_margin - 1)`` times the lag bound) or "bounded" (U's radius
            keeps ``lag_allowance`` for the whole certified lag).
        tube_method: the reach tubes' Minkowski bound (``reach_tube.METHODS``).
        jerk_limit: the planner's jerk limit (m/s^3), or None for its default.
        goal_lead_time: how long before the plan passes an intermediate goal the
            last check ahead of it may come (s); 0 disables the rule.
        compute_overrun: seconds added to every real compute time (fault
            injection, ``[faults] compute_overrun``): a check whose real t_r
            exceeds the one it was scheduled with misses its deadline.
        stall_time: the mission is aborted when the vehicle has come no closer
            (by ``progress_distance``) to the goal it is heading for, nor passed a
            goal, for this long (s).
        progress_distance: see ``stall_time`` (m).
        violation_inflation: the factor on U and the wind bound after an
            assumption violation (``VIOLATION_INFLATION``; 1 only counts it).
        moving_obstacles: (m, 3) discs [x, y, radius] of the moving obstacles
            at t = 0 (``obstacles`` holds the static ones), or None. With them the
            scheduler has an ``obstacle_measurement`` input (2m) and turns each
            check's reading into an ``ObstacleForecast``.
        obstacle_velocities: (m, 2) their nominal velocities (m/s).
        obstacle_velocity_bounds: (m,) the bounds on the deviation (m/s).
        obstacle_position_error: the radius of a ball holding the obstacle
            measurement's error (m).
        obstacle_sweep: the planner routes around a moving obstacle's nominal
            sweep over this many horizons T (``_plan_around_moving``).
    """

    mode: str
    model: LinearModel
    dt: float
    horizon_steps: int
    sensor_shape: np.ndarray
    input_shape: np.ndarray
    wind_bound: Ellipsoid
    goals: np.ndarray
    obstacles: np.ndarray
    goal_tolerance: float
    deviation_bound: float
    vehicle_radius: float
    max_speed: float
    clearance: float
    compute_time: float | None = 0.0
    rate: float = 40.0
    gains: tuple[float, float] | None = None
    attitude_frequency: float | None = None
    lag_allowance: float = 0.0
    lag_margin: float = 1.25
    injected_noise_radius: float = 0.0
    lag_model: str = "predicted"
    tube_method: str = DEFAULT_METHOD
    jerk_limit: float | None = None
    goal_lead_time: float = 1.0
    compute_overrun: float = 0.0
    stall_time: float = 10.0
    progress_distance: float = 0.1
    violation_inflation: float = 4.0
    moving_obstacles: np.ndarray | None = None
    obstacle_velocities: np.ndarray | None = None
    obstacle_velocity_bounds: np.ndarray | None = None
    obstacle_position_error: float = 0.0
    obstacle_sweep: float = 4.0

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}; got {self.mode!r}")
        if self.tube_method not in METHODS:
            raise ValueError(f"tube_method must be one of {', '.join(METHODS)}; got "
                             f"{self.tube_method!r}")
        if self.lag_model not in LAG_MODELS:
            raise ValueError(f"lag_model must be one of {', '.join(LAG_MODELS)}; got "
                             f"{self.lag_model!r}")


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
        tube: its reach tube (None in the open-loop and periodic modes' later checks).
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
            before (``ObstacleForecast.contradicted_by``): each left the sets its
            velocity bound allows. Empty when none did or there are none.
        obstacle_inflation: the factors on the moving obstacles' velocity bounds
            in this check's forecast (all 1 until a violation; the monitor
            multiplies a violator's by ``violation_inflation``), or None without
            moving obstacles.
        obstacle_forecast: the moving obstacles' reach sets from this check's
            measurement of them (``ObstacleForecast``), or None without moving
            obstacles.
    """

    measurement_time: float
    measurement: np.ndarray
    plan_start_time: float
    initial_set: Ellipsoid | None
    plan: OpenLoopPlan | None
    tube: ReachTube | None
    decision: CheckDecision | None
    next_time: float
    forced: bool
    compute_time: float
    goal_reached: bool = False
    lag_bound: float | None = None
    input_shape: np.ndarray | None = None
    predicted_lag: PredictedLag | None = None
    certified_until: float | None = None
    failure: str | None = None
    assumption_violation: bool = False
    inflation: float = 1.0
    budget: float = 0.0
    aborted: bool = False
    obstacle_violations: tuple = ()
    obstacle_inflation: tuple | None = None
    obstacle_forecast: ObstacleForecast | None = None

    @property
    def plan_attempt(self):
        """The rung of the planner's fallback ladder (``planning.PlanAttempt``:
        clearance and jerk scales, warm or fresh) that produced ``plan``, or None."""
        return None if self.plan is None else self.plan.trajectory.attempt

    @property
    def reason(self) -> str | None:
        """Why the next check is at ``next_time``: eq. 6's "collision", "deviation"
        or "horizon"; "goal" when it was moved earlier to the plan's arrival at the
        final goal; "forced" when not even one step could be certified (or t_r
        did not fit); "deadline" when the check overran its compute budget and
        its plan was dropped; "aborted" when it ended the mission; None when
        there is no tube (open loop, closed loop, the mission's end)."""
        if self.aborted:
            return "aborted"
        if self.plan is None and self.failure is not None:
            return "deadline"
        if self.decision is None:
            return None
        if self.forced:
            return "forced"
        if self.next_time < self.decision.next_time - 1e-9:
            return "goal"
        return self.decision.reason


def check_reason_code(record: CheckRecord, mode: str) -> int:
    """The ``REASON_*`` code of one check (see ``CheckRecord.reason``)."""
    if record.goal_reached:
        return REASON_END
    reason = record.reason
    if reason is not None:
        return REASON_CODES[reason]
    return REASON_RATE if mode == "periodic" else REASON_NONE


def _decision_times(record: CheckRecord) -> tuple[float, float]:
    """(t_c, t_d) of a check's decision: inf for "none in the tube", NaN for no tube."""
    decision = record.decision
    if decision is None:
        return math.nan, math.nan
    return tuple(math.inf if value is None else float(value)
                 for value in (decision.collision_time, decision.deviation_time))


def _rungs_by_clearance(ladder) -> list[tuple]:
    """``ladder``'s rungs grouped by clearance scale, in order of first appearance
    (each group in ladder order): the moving-obstacle replan walks one at a time."""
    groups = {}
    for attempt in ladder:
        groups.setdefault(attempt.clearance_scale, []).append(attempt)
    return [tuple(group) for group in groups.values()]


class _Rows(tuple):
    """The per-check schedule rows: an immutable tuple whose deep copy is itself.
    Drake deep-copies abstract state whenever it copies a state (every event of
    the closed loop's 40 Hz checks); copying thousands of rows each time made
    long closed-loop flights quadratic."""

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True, eq=False)
class _State:
    # The scheduler's abstract state: the plan segments the player may need,
    # the next measurement time, the goals still to visit and the check log.
    next_measurement_time: float
    segments: tuple = ()
    goals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    records: tuple = ()
    history: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    done: bool = False
    compute_time: float = 0.0
    # The t_r the pending measurement was scheduled with (its plan starts then).
    budget: float = 0.0
    # Real compute times of the last checks (for a measured t_r).
    recent_compute: tuple = ()
    failures: int = 0
    inflation: float = 1.0
    # The factors on the moving obstacles' velocity bounds (None: all 1).
    obstacle_inflation: tuple | None = None
    # (time, goals left, distance to the next goal) when the vehicle last got closer.
    progress: tuple | None = None
    # After an abort: the mission ends at next_measurement_time, without a check.
    ending: bool = False
    missed_arrivals: int = 0
    outcome: str | None = None
    outcome_reason: str | None = None

    def __deepcopy__(self, memo):
        # Drake deep-copies abstract state whenever it clones a context or state;
        # this value is immutable, so sharing it is a correct and O(1) copy.
        return self


class SelfTriggeredScheduler(LeafSystem):
    """Algorithm 1: self-triggered scheduling and trajectory replanning.

    .. pydrake_system::

        name: SelfTriggeredScheduler
        input_ports:
        - measurement
        - obstacle_measurement (only with moving obstacles)
        output_ports:
        - plan
        - schedule

    At every check (Algorithm 1, lines 9-17) it reads y from ``measurement``,
    stops if ||y_p - p_g|| <= lambda_g with only the final goal left, otherwise
    replans a minimum-acceleration trajectory and its open-loop inputs u(t_s : t_s+T)
    (``replan``), computes the reach tube R (``reach_tube``), decides t_{s+1} by
    eq. 6 (``next_check``) and hands the inputs to the player through ``plan`` (a
    tuple of ``InputSegment``: the one in force and the new one).

    The first check is an initialization event at t = 0. The later ones are
    unrestricted-update events fired by a witness function ``t_m - t`` from
    inside ``Simulator.AdvanceTo``, where ``t_m = t_{s+1} - t_r``; nothing polls.
    The witness needs ``context.SetAccuracy``; its isolation window is
    0.01 * accuracy, so accuracy 1e-4 puts the event within 1 us of t_m.

    Compute time t_r is handled soundly: the measurement is taken at
    t_{s+1} - t_r while the old plan is still flown (its tube is certified up to
    t_{s+1}), the measured set eps(y, N_x) is propagated through the old inputs
    over t_r, and the new plan and tube start from that set at t_{s+1}.

    Moving obstacles (``settings.moving_obstacles``): each check also reads
    ``obstacle_measurement`` (their measured positions, at the same instant as
    y), makes their reach sets (``ObstacleForecast``), plans around their
    predicted motion (``_plan_around_moving``) and lets eq. 4's t_c see their sets
    (``next_check(moving_obstacles=...)``); the forecast is kept in the
    ``CheckRecord``.

    Modes: ``open-loop`` makes the initial check only and plays the whole mission
    open loop (Table I, row 1); ``safety`` sets t_{s+1} = t_c or T; ``safety-liveness``
    uses eq. 6; ``periodic`` is the closed-loop baseline: the state is checked at
    ``rate`` and the PD law acts on the measurement (Table I, row 4).

    When only the final goal remains, the next check is also capped at the plan's
    arrival time there, so that the loop condition of Algorithm 1 (line 6) is
    tested when the goal can be confirmed rather than a horizon later; and a check
    that would come in the last second before the plan passes an intermediate goal
    comes a second before it (see ``_cap_at_goal_arrival``). Both only move
    checks earlier, which Lemma 1 allows.

    ``schedule`` is the schedule itself as a vector (layout ``SCHEDULE_*``):
    [next check time, t_c, t_d, reason code, checks so far, forced so far], held
    in discrete state that every check event rewrites, so ``LogVectorOutput``
    records it over time (a logger at t shows the value before that instant's
    check). Its times, like ``check_times``, are the scheduled times on the
    controller grid, not the instants the witness fired (up to 1.5 us earlier,
    see ``WITNESS_LEAD``).

    Args:
        settings: a ``SchedulerSettings``.
    """

    def __init__(self, *, settings: SchedulerSettings):
        super().__init__()
        self._settings = settings
        self._initial_shape = None
        self._measurement = self.DeclareVectorInputPort("measurement", 4)
        self._obstacle_measurement = None
        if settings.moving_obstacles is not None and len(settings.moving_obstacles):
            self._obstacle_measurement = self.DeclareVectorInputPort(
                "obstacle_measurement", 2 * len(settings.moving_obstacles))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(
            _State(next_measurement_time=math.inf, goals=np.asarray(settings.goals))))
        self.DeclareAbstractOutputPort(
            "plan", lambda: AbstractValue.Make(()), self._calc_plan,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})
        # Before the first check: the initial check is due at t = 0.
        self._schedule_index = self.DeclareDiscreteState(BasicVector(
            [0.0, math.nan, math.nan, REASON_NONE, 0.0, 0.0]))
        self.DeclareStateOutputPort("schedule", self._schedule_index)
        # Per check: [check time, next check time, t_c, t_d, reason, checks, forced],
        # the rows behind ``check_schedule`` (the discrete state keeps only the last).
        self._check_rows_index = self.DeclareAbstractState(AbstractValue.Make(_Rows()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._on_initial_check)
        if settings.mode == "periodic":
            # Offset 0 so the ticks coincide exactly with the player's when the
            # rate is 1/dt; the tick at t = 0 is the initial check's (skipped).
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                1.0 / settings.rate, 0.0, self._on_periodic_check)
        else:
            # Checks on the controller grid fire from this tick exactly at k * dt;
            # the witness is asked for only while an off-grid time is pending.
            self.DeclarePeriodicUnrestrictedUpdateEvent(settings.dt, 0.0, self._on_tick)
            self._witness = self.MakeWitnessFunction(
                "next check", WitnessFunctionDirection.kPositiveThenNonPositive,
                self._time_to_check, UnrestrictedUpdateEvent(self._on_check))

    @property
    def _predicts_lag(self) -> bool:
        s = self._settings
        return s.lag_model == "predicted" and s.attitude_frequency is not None

    @property
    def settings(self) -> SchedulerSettings:
        return self._settings

    def records(self, context) -> tuple:
        """The ``CheckRecord``s so far, from this system's context."""
        return self._state(context).records

    def outcome(self, context) -> tuple[str | None, str | None]:
        """(outcome, reason) once the mission is over: ``"goal"`` or ``"aborted"``
        with one sentence saying why; (None, None) while it goes on."""
        state = self._state(context)
        return state.outcome, state.outcome_reason

    def check_schedule(self, context) -> np.ndarray:
        """One row per check so far: [check time, then the ``schedule`` vector
        that check wrote] (columns 1.. in the ``SCHEDULE_*`` layout, shifted by one).

        The check time is the one the check was scheduled for (on the controller
        grid when it is on it), without the witness's internal lead.
        """
        rows = context.get_abstract_state(self._check_rows_index).get_value()
        return np.array(rows, dtype=float).reshape(-1, 1 + SCHEDULE_SIZE)

    def check_times(self, context) -> np.ndarray:
        """The user-facing times of the checks so far (see ``check_schedule``)."""
        return self.check_schedule(context)[:, 0]

    def DoGetGraphvizFragment(self, params):
        # The mode and how checks are triggered: otherwise every mode draws alike.
        s = self._settings
        trigger = (f"checks at {s.rate:g} Hz" if s.mode == "periodic"
                   else "checks: witness at t_{s+1} - t_r")
        params.header_lines = list(params.header_lines) + [f"mode={s.mode}", trigger]
        return super().DoGetGraphvizFragment(params)

    # --- Drake plumbing -------------------------------------------------------

    def DoGetWitnessFunctions(self, context):
        if self._settings.mode == "periodic":
            return []
        next_time = self._state(context).next_measurement_time
        if not math.isfinite(next_time) or self._on_grid(next_time):
            return []
        return [self._witness]

    def _on_grid(self, time: float) -> bool:
        # Exactly a tick of the periodic event: Drake times it at 0 + k * dt.
        return round(time / self._settings.dt) * self._settings.dt == time

    def _state(self, context) -> _State:
        return context.get_abstract_state(self._state_index).get_value()

    def _time_to_check(self, context):
        # Evaluated at both ends of every integrator step (about 9 times per
        # controller tick): the state read is inlined rather than via _state.
        next_time = context.get_abstract_state(self._state_index).get_value() \
            .next_measurement_time
        # A large finite value keeps the witness well defined after the last check.
        return ((next_time if math.isfinite(next_time) else 1e9) - WITNESS_LEAD
                - context.get_time())

    def _calc_plan(self, context, output):
        output.set_value(self._state(context).segments)

    def _write(self, state, new_state: _State):
        self._write_schedule(state, new_state)
        state.get_mutable_abstract_state(self._state_index).set_value(new_state)
        if new_state.done:
            return EventStatus.ReachedTermination(
                self, new_state.outcome_reason or "mission over")
        return EventStatus.Succeeded()

    def _write_schedule(self, state, new_state: _State):
        """Updates the ``schedule`` discrete state and the per-check rows for the
        records ``new_state`` adds. ``state`` still holds the values from before
        this event (Drake initializes an unrestricted update's output state with
        the context's state)."""
        old = state.get_abstract_state(self._state_index).get_value()
        rows = state.get_abstract_state(self._check_rows_index).get_value()
        added = new_state.records[len(old.records):]
        if not added:
            return
        scheduled = old.next_measurement_time
        forced = int(rows[-1][-1]) if rows else 0
        for count, record in enumerate(added, start=len(old.records) + 1):
            forced += bool(record.forced)
            row = (self._user_check_time(record, scheduled),
                   self._next_check_time(record, new_state), *_decision_times(record),
                   float(check_reason_code(record, self._settings.mode)), float(count),
                   float(forced))
            rows = _Rows(rows + (row,))
            scheduled = math.inf
        state.get_mutable_abstract_state(self._check_rows_index).set_value(rows)
        state.get_mutable_discrete_state(self._schedule_index).set_value(
            np.array(rows[-1][1:], dtype=float))

    def _user_check_time(self, record, scheduled: float) -> float:
        # A witness check fires WITNESS_LEAD plus up to the isolation window
        # (0.01 * accuracy: 1 us at the mission's accuracy, 0.1 ms at a coarse 1e-2)
        # before the time it was scheduled for; report the scheduled time. Periodic
        # checks are at Drake's exact k * period; the first is at t = 0.
        now = record.measurement_time
        if math.isfinite(scheduled) and scheduled - 1e-4 <= now <= scheduled + 1e-9:
            return scheduled
        return self._snap(now)

    def _next_check_time(self, record, new_state: _State) -> float:
        if record.goal_reached or new_state.done:
            return math.inf
        if self._settings.mode == "periodic":
            # The next tick of DeclarePeriodicUnrestrictedUpdateEvent, computed as
            # Drake computes it (k * period, offset 0), then reported like the
            # check it will be (_user_check_time).
            period = 1.0 / self._settings.rate
            return self._snap((round(record.measurement_time / period) + 1) * period)
        return new_state.next_measurement_time

    # --- Algorithm 1 ----------------------------------------------------------

    def _on_initial_check(self, context, state):
        # Lines 1-5: the first measurement at t = 0 plans from the start.
        return self._write(state, self._check(context, self._state(context)))

    def _on_check(self, context, event, state):
        # Lines 9-17, at t = t_{s+1} - t_r.
        return self._write(state, self._check(context, self._state(context)))

    def _on_tick(self, context, state):
        old = self._state(context)
        if old.next_measurement_time != context.get_time():
            return EventStatus.DidNothing()
        return self._write(state, self._check(context, old))

    def _on_periodic_check(self, context, state):
        old = self._state(context)
        if old.done or old.records[-1].measurement_time >= context.get_time():
            return EventStatus.DidNothing()
        return self._write(state, self._closed_loop_check(context, self._state(context)))

    def _check(self, context, old: _State) -> _State:
        s = self._settings
        if old.ending:
            # The end of the last certified interval after an abort: no check.
            return replace(old, next_measurement_time=math.inf, done=True)
        started = wall_clock.perf_counter()
        cpu_started = wall_clock.thread_time()
        shapes_started = shape_computation_seconds()
        now = context.get_time()
        y = np.array(self._measurement.Eval(context), dtype=float)
        first = not old.records
        forecast, obstacle_violations, obstacle_inflation = self._forecast(context, now,
                                                                           old)
        measured_set = Ellipsoid(y, s.sensor_shape)
        # The plan computed now starts when the t_r this check was scheduled with
        # is over (the first check's compute time is spent before take-off).
        budget = 0.0 if first else old.budget
        plan_start = 0.0 if first else self._snap(now + budget)
        violation = not first and self._contradicts_tube(old, now, measured_set)
        inflation = old.inflation * (s.violation_inflation if violation else 1.0)
        initial_set = self._covering_shape(
            self._propagate(measured_set, old, now, plan_start, inflation))
        previous = self._last_flown(old)
        goals = old.goals if first else remaining_goals(
            old.goals, previous.plan, plan_start, y[:2], s.goal_tolerance)

        def record(**fields):
            values = dict(measurement_time=now, measurement=y, plan_start_time=plan_start,
                          initial_set=initial_set, plan=None, tube=None, decision=None,
                          next_time=math.inf, forced=False,
                          compute_time=wall_clock.perf_counter() - started,
                          assumption_violation=violation, inflation=inflation,
                          budget=budget, obstacle_violations=obstacle_violations,
                          obstacle_inflation=obstacle_inflation, obstacle_forecast=forecast)
            values.update(fields)
            return CheckRecord(**values)

        if self._final_goal_confirmed(goals):
            return replace(old, next_measurement_time=math.inf, goals=goals,
                           records=old.records + (record(goal_reached=True),), done=True,
                           outcome="goal", outcome_reason="the final goal was confirmed "
                           f"within lambda_g = {s.goal_tolerance:g} m")
        if inflation > MAX_INFLATION:
            return self._abort(old, record(), now, first, budget, (
                "the measurements kept contradicting the reach tubes after the wind "
                f"and eta_u bounds were enlarged {MAX_INFLATION:g} times: the "
                "disturbance is beyond what the mission can certify"))
        if obstacle_inflation is not None and max(obstacle_inflation) > MAX_INFLATION:
            j = int(np.argmax(obstacle_inflation))
            return self._abort(old, record(), now, first, budget, (
                f"the measurements of moving obstacle {j} kept contradicting its "
                f"forecast after its velocity bound "
                f"{s.obstacle_velocity_bounds[j]:g} m/s was enlarged {MAX_INFLATION:g} "
                "times: its motion is beyond what the mission can certify"),
                names_broken_bound=True)
        hit = self._obstacle_at(initial_set.center)
        if hit is not None:
            return self._abort(old, record(), now, first, budget, (
                f"the vehicle was measured at ({y[0]:.3f}, {y[1]:.3f}) m, inside obstacle "
                f"{hit} (a collision)"))
        hit = self._moving_obstacle_at(initial_set.center, forecast)
        if hit is not None:
            return self._abort(old, record(), now, first, budget, (
                f"the vehicle was measured at ({y[0]:.3f}, {y[1]:.3f}) m, inside moving "
                f"obstacle {hit} (a collision)"))
        progress, stalled = self._progress(old, now, goals, y)
        if stalled:
            return self._abort(old, record(), now, first, budget, (
                f"no progress toward the goal ({goals[0][0]:g}, {goals[0][1]:g}) m for "
                f"{s.stall_time:g} s (still {np.linalg.norm(y[:2] - goals[0]):.2f} m away)"))

        whole_mission = s.mode in ("open-loop", "periodic")
        # Checks at the plan's arrival that could not confirm the final goal: the
        # drift over the approach exceeded lambda_g. After the second such miss,
        # approach with checks close enough to confirm it (``_cap_for_confirmation``).
        near = float(np.linalg.norm(y[:2] - goals[0])) < 3.0 * s.goal_tolerance
        missed = old.missed_arrivals + int(
            previous is not None and len(goals) == 1 and (previous.reason == "goal" or near))
        reapproach = missed >= 2
        history = self._command_history(old, plan_start)
        # With the predicted lag, the online simulation flies the lagged model from
        # the filter state the commands so far leave (the vehicle's acceleration now).
        lag_state = (filter_state(s.dt, history, s.attitude_frequency)
                     if self._predicts_lag and not whole_mission else None)
        try:
            plan = self._replan(initial_set.center, goals, plan_start, whole_mission,
                                previous.plan if previous else None,
                                self._commanded(old, plan_start), forecast=forecast,
                                lag_state=lag_state)
        except NoFeasibleTrajectoryError as error:
            return self._abort(old, record(), now, first, budget,
                               "no feasible trajectory: " + " ".join(str(error).split()))
        except ValueError as error:
            # The planner's own checks (a start it finds inside an obstacle after
            # the t_r propagation, ...): in flight this is an outcome, not bad input.
            return self._abort(old, record(), now, first, budget,
                               "replanning failed: " + " ".join(str(error).split()))
        segment = InputSegment(plan_start, s.dt, plan.inputs, hold_last=False)

        tube = decision = None
        forced = False
        failure = None
        certified_until = None
        # A whole-mission plan (open loop, the closed-loop baseline) has no tube and
        # its online simulation does not fly the lag: it keeps the bounded reading.
        lag, input_shape, predicted = self._lag_certificate(history, plan.inputs,
                                                            predict=not whole_mission)
        input_shape = inflation * np.asarray(input_shape, dtype=float)
        if whole_mission:
            next_time = math.inf
        else:
            tube = reach_tube(s.model, initial_set, plan.inputs, s.dt, input_shape,
                              disturbance=self._wind_bound(inflation),
                              method=s.tube_method, start_time=plan_start, lag=predicted)
            decision = next_check(tube, plan.planned_positions, s.obstacles,
                                  s.deviation_bound, vehicle_radius=s.vehicle_radius,
                                  liveness=s.mode == "safety-liveness",
                                  plan_acceleration_bound=plan.plan_acceleration_bound,
                                  moving_obstacles=forecast)
            next_time = decision.next_time
            certified_until = max(next_time, plan_start)
            if next_time <= plan_start + _GRID_TOLERANCE:
                # Not even [t_{s+1}, t_{s+1} + dt] is certified.
                forced, next_time = True, plan_start + s.dt
                failure = ("not one step of the new reach tube could be certified "
                           f"({decision.reason} at once)")
            next_time = self._cap_at_goal_arrival(next_time, plan, goals, plan_start)
            if reapproach:
                next_time = self._cap_for_confirmation(next_time, tube, plan_start)

        elapsed = wall_clock.perf_counter() - started
        # The real compute time: the scenario's t_r, or the CPU time of this check
        # without the tube shapes (a per-configuration table, computed once). CPU,
        # not wall, time: what the vehicle's own computer would spend, whatever
        # else shares the simulating machine.
        real = (s.compute_time if s.compute_time is not None else
                wall_clock.thread_time() - cpu_started
                - (shape_computation_seconds() - shapes_started)) + s.compute_overrun
        recent = (old.recent_compute + (real,))[-_COMPUTE_HISTORY:]
        if not first and real > budget + _GRID_TOLERANCE:
            # The plan is not ready when it should start: the one in force goes on
            # past its certified end, and this plan (from a state that will not be)
            # is dropped. Measure again as soon as the computation is over.
            failure = (f"the check took {real:.3f} s, more than the {budget:.3f} s "
                       "it was scheduled with (missed deadline)")
            return self._failed(old, record(failure=failure,
                                            next_time=self._next_tick(now + real)),
                                now, first, budget, real, recent)
        next_budget = self._budget(recent)
        next_measurement = self._snap(self._snap(next_time) - next_budget)
        earliest = self._next_tick(now)
        if next_measurement < earliest - _GRID_TOLERANCE:
            failure = failure or (
                f"t_r = {next_budget:.3f} s does not fit in the certified interval "
                f"[{plan_start:.3f}, {next_time:.3f}] s")
            forced, next_measurement = True, earliest
        new_record = record(plan=plan, tube=tube, decision=decision,
                            next_time=self._snap(next_time), forced=forced,
                            compute_time=elapsed, lag_bound=lag, input_shape=input_shape,
                            predicted_lag=predicted,
                            certified_until=certified_until, failure=failure)
        failures = old.failures + 1 if failure else 0
        if failures >= MAX_FAILED_CHECKS:
            return self._abort(old, new_record, now, first, budget, (
                f"{failures} checks in a row could not be certified (last: {failure})"),
                real=real)
        segments = tuple(seg for seg in old.segments
                         if seg.end_time > now + _GRID_TOLERANCE) + (segment,)
        return replace(old, next_measurement_time=next_measurement, segments=segments,
                       goals=goals, records=old.records + (new_record,), history=history,
                       compute_time=old.compute_time + elapsed, budget=next_budget,
                       recent_compute=recent, failures=failures, inflation=inflation,
                       obstacle_inflation=obstacle_inflation, progress=progress,
                       missed_arrivals=missed)

    def _failed(self, old, failed_record, now, first, budget, real, recent) -> _State:
        """A check whose plan is not flown (missed deadline): retry once, then abort."""
        failures = old.failures + 1
        if failures >= MAX_FAILED_CHECKS:
            return self._abort(old, failed_record, now, first, budget, (
                f"{failures} checks in a row could not be certified (last: "
                f"{failed_record.failure})"), real=real)
        # The goals stay those of the plan in force (this check's plan is dropped).
        retry = self._next_tick(now + real)
        return replace(old, next_measurement_time=retry,
                       records=old.records + (failed_record,), budget=self._budget(recent),
                       recent_compute=recent, failures=failures,
                       inflation=failed_record.inflation,
                       obstacle_inflation=failed_record.obstacle_inflation)

    def _abort(self, old, last_record, now, first, budget, reason, real=None,
               names_broken_bound: bool = False) -> _State:
        """Ends the mission: the plan in force is flown to the end of its certified
        interval (or until this check's computation is over, if later), then the
        simulation stops with outcome "aborted". Unless ``reason`` already
        ``names_broken_bound``, it is told when a moving obstacle broke its bound."""
        s = self._settings
        flown = self._last_flown(old)
        certified = flown.certified_until if flown is not None else None
        if first:
            end = now
        else:
            ready = now + (budget if real is None else max(real, budget))
            end = max(ready, certified if certified is not None else ready)
        last_record = replace(last_record, plan=None, tube=None, next_time=math.inf,
                              certified_until=None, aborted=True)
        broken = [(record.measurement_time, j) for record in old.records + (last_record,)
                  for j in record.obstacle_violations]
        if broken and not names_broken_bound:
            # A broken obstacle assumption is part of why (the sets the tubes were
            # checked against did not hold the obstacle).
            time, j = broken[0]
            reason += (f"; moving obstacle {j} had broken its velocity bound (its "
                       f"measurement at t = {time:.2f} s contradicted its forecast)")
        new = replace(old, records=old.records + (last_record,), outcome="aborted",
                      outcome_reason=reason)
        # An end within the witness margin is now (a witness must start positive).
        if s.mode == "periodic" or end <= now + 20 * WITNESS_LEAD:
            return replace(new, next_measurement_time=math.inf, done=True)
        return replace(new, next_measurement_time=self._snap(end), ending=True)

    def _closed_loop_check(self, context, old: _State) -> _State:
        # Table I, row 4: y is read at `rate` and u = a_tau + K_P (p_tau - y_p)
        # + K_D (v_tau - y_v) is held until the next sample.
        s = self._settings
        started = wall_clock.perf_counter()
        now = context.get_time()
        y = np.array(self._measurement.Eval(context), dtype=float)
        plan = old.records[0].plan
        # The one plan runs through all the goals.
        goals = remaining_goals(s.goals, plan, now, y[:2], s.goal_tolerance)
        if self._final_goal_confirmed(goals):
            record = CheckRecord(now, y, now, None, None, None, None, math.inf, False,
                                 wall_clock.perf_counter() - started, goal_reached=True)
            return replace(old, goals=goals, records=old.records + (record,), done=True,
                           outcome="goal", outcome_reason="the final goal was confirmed "
                           f"within lambda_g = {s.goal_tolerance:g} m")
        p_tau, v_tau, a_tau = (value[0] for value in plan.trajectory.evaluate([now]))
        k_p, k_d = plan.gains
        command = a_tau + k_p * (p_tau - y[:2]) + k_d * (v_tau - y[2:])
        segment = InputSegment(self._snap(now), s.dt, command[None, :], hold_last=True)
        elapsed = wall_clock.perf_counter() - started
        record = CheckRecord(now, y, now, None, None, None, None, now + 1.0 / s.rate,
                             False, elapsed)
        return replace(old, segments=(segment,), goals=goals,
                       records=old.records + (record,),
                       compute_time=old.compute_time + elapsed)

    # --- helpers ----------------------------------------------------------------

    def _snap(self, time: float) -> float:
        """``time``, moved onto the controller grid k dt if it is within 2 us of it.

        Drake times a periodic event at exactly ``k * period``; a witness zero a
        few ulps or a fraction of the isolation window away from such a tick
        makes witness isolation fail (simulator.cc: "t0 < ti && ti < tf"), and a
        zero exactly on it is handled. 2 us is twice the isolation window.
        """
        if not math.isfinite(time):
            return time
        dt = self._settings.dt
        steps = round(time / dt)
        return steps * dt if abs(time - steps * dt) < 2e-6 else time

    def _budget(self, recent) -> float:
        """t_r for the next check: the scenario's, or (measured) the largest of the
        last real compute times times COMPUTE_BUDGET_FACTOR, rounded up to steps."""
        s = self._settings
        if s.compute_time is not None:
            return s.compute_time
        largest = max(recent, default=0.0) * COMPUTE_BUDGET_FACTOR
        return math.ceil(largest / s.dt - 1e-9) * s.dt

    def _next_tick(self, time: float) -> float:
        """The first controller tick k dt after ``time`` by more than the witness
        isolation margin: a check there always fires (its witness is positive now)."""
        dt = self._settings.dt
        return self._snap((math.floor((time + 20 * WITNESS_LEAD) / dt) + 1) * dt)

    def _next_boundary(self, time: float) -> float:
        """The first hold boundary k dt strictly after ``time`` (however close)."""
        dt = self._settings.dt
        steps = math.floor(time / dt + 1e-9) + 1
        return self._snap(steps * dt)

    @staticmethod
    def _last_flown(old: _State) -> CheckRecord | None:
        """The last check whose plan was flown (or is about to be)."""
        for record in reversed(old.records):
            if record.plan is not None:
                return record
        return None

    @staticmethod
    def _record_in_force(old: _State, time: float) -> CheckRecord | None:
        """The check whose plan is flown at ``time``."""
        for record in reversed(old.records):
            if record.plan is not None and record.plan_start_time <= time + _GRID_TOLERANCE:
                return record
        return None

    def _wind_bound(self, inflation: float) -> Ellipsoid:
        bound = self._settings.wind_bound
        if inflation == 1.0:
            return bound
        return Ellipsoid(bound.center, inflation * bound.shape)

    def _obstacle_at(self, position) -> int | None:
        """The first obstacle whose disc (grown by the vehicle radius) holds
        ``position``, or None."""
        s = self._settings
        if len(s.obstacles) == 0:
            return None
        distance = np.linalg.norm(s.obstacles[:, :2] - position[:2], axis=1)
        inside = np.flatnonzero(distance < s.obstacles[:, 2] + s.vehicle_radius)
        return int(inside[0]) if len(inside) else None

    def _progress(self, old: _State, now: float, goals, y):
        """(progress mark, stalled): stalled when, for ``stall_time``, no goal was
        passed and the distance to the next one shrank by less than
        ``progress_distance`` (self-triggered modes only)."""
        s = self._settings
        distance = float(np.linalg.norm(y[:2] - goals[0]))
        mark = old.progress
        if mark is None or len(goals) < mark[1] or distance < mark[2] - s.progress_distance:
            return (now, len(goals), distance), False
        stalled = s.mode in ("safety", "safety-liveness") and now - mark[0] > s.stall_time
        return mark, stalled

    def _contradicts_tube(self, old: _State, now: float, measured: Ellipsoid) -> bool:
        """The assumption monitor: whether E(y, N_x) misses the reach set the tube in
        force predicted for ``now``. Lemma 1 puts the true state in both, so a
        proven gap means the wind, eta_u or the sensor left its bound."""
        record = self._record_in_force(old, now)
        if record is None or record.tube is None or record.certified_until is None:
            return False
        if now > record.certified_until + _GRID_TOLERANCE:
            return False        # outside certified time nothing was predicted
        tube = record.tube
        k = int(round((now - tube.times[0]) / tube.dt))
        if not 0 <= k < len(tube):
            return False
        predicted = tube[k]
        if predicted.contains(measured.center):
            return False
        # The check fires up to WITNESS_LEAD before the sample: widen by what the
        # state can move in that time (10 m/s, 10 m/s^2 are far above this vehicle's).
        gap = abs(now - tube.times[k])
        widened = Ellipsoid(predicted.center, predicted.shape + (10.0 * gap + 1e-9)**2
                            * np.eye(predicted.dim))
        return measured.separated_from(widened)

    def _propagate(self, measured: Ellipsoid, old: _State, now: float,
                   plan_start: float, inflation: float = 1.0) -> Ellipsoid:
        """eps(y, N_x) carried from the measurement to t_{s+1} through the inputs
        the player will hold meanwhile (those of every plan in force over
        [now, t_{s+1}]: with a long t_r the measurement may come before the last
        plan has even started), each with the noise bound of its own tube."""
        s = self._settings
        if plan_start <= now + _GRID_TOLERANCE:
            return measured
        sets, time = measured, now
        wind = self._wind_bound(inflation)
        while time < plan_start - _GRID_TOLERANCE:
            end = min(self._next_boundary(time), plan_start)
            segment = active_segment(old.segments, time)
            held = np.zeros(2) if segment is None else segment.input_at(time)
            record = self._record_in_force(old, time)
            if record is not None and record.input_shape is not None:
                # A violation found at this check widens the bound at once.
                input_shape = (inflation / record.inflation) * self._unpredicted_shape(
                    record)
            else:
                input_shape = inflation * np.asarray(s.input_shape, dtype=float)
            sets = propagate_set(s.model, sets, held, end - time, input_shape,
                                 disturbance=wind)
            time = end
        return sets

    def _command_history(self, old: _State, plan_start: float) -> np.ndarray:
        """The last second of commands held before ``plan_start`` (40 steps at 40 Hz).

        The cascade's lag at a seam depends on the steps it is still recovering
        from; g(1 s) < 1e-7, so older steps do not matter (and counting the first
        kept step from zero over-estimates, which is safe).
        """
        s = self._settings
        count = math.ceil(1.0 / s.dt)
        flown = self._last_flown(old)
        if not old.segments or flown is None:
            return np.zeros((0, 2))
        last = flown.plan_start_time
        steps = round((plan_start - last) / s.dt)
        played = np.array([active_segment(old.segments, last + k * s.dt).input_at(
            last + k * s.dt) for k in range(steps)]).reshape(-1, 2)
        return np.vstack([old.history, played])[-count:]

    def _lag_certificate(self, history: np.ndarray, inputs: np.ndarray,
                         predict: bool = True):
        """(certified lag, U for the tube, predicted lag or None) for a plan flown
        after ``history``.

        eta_u's radius splits into the cascade's lag and the injected actuator
        noise. The certified lag is ``lag_margin`` times the linear bound
        (``cascade.lag_error_bound``). "bounded": if it fits its allowance, the
        scenario's U is sound; otherwise the tube uses a ball whose radius covers
        it plus the noise. "predicted": the tube's centers follow the linear
        prediction (``attitude_lag.predict_lag``), and U is a ball covering the
        noise, ``(lag_margin - 1)`` times the linear bound and
        ``attitude_lag.RESIDUAL_FLOOR``. Radii are rounded up to
        ``INPUT_RADIUS_STEP`` so the tubes share a few cached configurations.
        ``predict=False`` gives the "bounded" answer whatever the lag model (for
        plans whose online simulation did not fly the lag).
        """
        s = self._settings
        if s.attitude_frequency is None:
            return None, s.input_shape, None
        if self._predicts_lag and predict:
            predicted = predict_lag(s.model, s.dt, history, inputs, s.attitude_frequency)
            linear = float(predicted.step_bounds.max())
            residual = (s.lag_margin - 1.0) * linear + RESIDUAL_FLOOR
            return (s.lag_margin * linear,
                    _input_ball(residual + s.injected_noise_radius), predicted)
        commands = np.vstack([history, inputs])
        lag = s.lag_margin * float(lag_error_bound(commands, s.dt, s.attitude_frequency)
                                   [len(history):].max())
        if lag <= s.lag_allowance:
            return lag, s.input_shape, None
        return lag, _input_ball(lag + s.injected_noise_radius), None

    @staticmethod
    def _unpredicted_shape(record: CheckRecord) -> np.ndarray:
        """The U that bounds eta_u under ``record``'s plan without the lag
        prediction (for propagations that do not follow it): the tube's ball
        grown by the whole certified lag."""
        if record.predicted_lag is None:
            return record.input_shape
        radius = math.sqrt(float(np.linalg.eigvalsh(record.input_shape)[-1]))
        return (radius + record.lag_bound)**2 * np.eye(len(record.input_shape))

    def _commanded(self, old: _State, plan_start: float) -> np.ndarray:
        """The acceleration commanded just before ``plan_start`` (zero at hover).

        The new plan starts from it, so the command has no step at the seam: the
        cascade's lag turns any step into tracking error that eta_u must cover.
        """
        if not old.segments:
            return np.zeros(2)
        return old.segments[-1].input_at(plan_start - self._settings.dt)

    def _covering_shape(self, initial: Ellipsoid) -> Ellipsoid:
        """``initial`` with its shape replaced by a fixed one that contains it.

        The propagated initial shape differs in its last digits from check to
        check (the measurement lands up to 1 us before t_m, see WITNESS_LEAD), and
        every new shape is a new tube configuration whose shapes cost an SDP per
        step. A larger initial set gives a larger, still sound tube (every
        Minkowski outer bound of a superset bounds the subset), so we reuse a shape
        inflated by 0.1% for as long as it contains the exact one.
        """
        shape = initial.shape
        cover = self._initial_shape
        if cover is not None:
            factor = np.linalg.cholesky(cover)
            relative = np.linalg.solve(factor, np.linalg.solve(factor, shape).T)
            if np.linalg.eigvalsh(0.5 * (relative + relative.T))[-1] <= 1.0:
                return Ellipsoid(initial.center, cover)
        # A new cover: 0.1% larger, and positive definite so that it can be factored.
        scale = max(float(np.max(np.abs(shape))), 1e-300)
        cover = 1.001 * shape + 1e-12 * scale * np.eye(len(shape))
        self._initial_shape = cover
        return Ellipsoid(initial.center, cover)

    def _replan(self, state, goals, start_time, whole_mission, previous,
                start_acceleration, forecast=None, lag_state=None) -> OpenLoopPlan:
        """Algorithm 1, lines 13-14: the plan from the first tier of
        ``planning.FALLBACK_LADDER`` that has one (full clearance margin at the
        jerk limit, then the jerk limit raised, then the margin halved and
        dropped; at each, the continued plan and a fresh one, the earlier arrival
        at the final goal flown). The margin and the jerk limit are the planner's;
        safety is the tube's to certify against radius + vehicle radius alone
        (with the plan's own certified lag), so a relaxed plan is only checked
        sooner. Its ``trajectory.attempt`` says which rung it came from."""
        if forecast is not None:
            return self._replan_moving(state, goals, start_time, whole_mission, previous,
                                       start_acceleration, forecast, lag_state)
        return self._plan(state, goals, start_time, whole_mission, previous,
                          start_acceleration, FALLBACK_LADDER, lag_state=lag_state)

    def _replan_moving(self, state, goals, start_time, whole_mission, previous,
                       start_acceleration, forecast, lag_state=None) -> OpenLoopPlan:
        """``_replan`` with moving obstacles: the same ladder, walked one clearance
        scale at a time (its rungs in ladder order): the plan around the static
        obstacles, then (on a conflict with a moving one) around its sweep
        (``_plan_around_moving``); when no clearance gives a plan around the
        sweep, the first plan around the static obstacles (the tube test keeps it
        safe; it is only checked sooner)."""
        fallback = None
        rungs = _rungs_by_clearance(FALLBACK_LADDER)
        for index, ladder in enumerate(rungs):
            try:
                plan = self._plan(state, goals, start_time, whole_mission, previous,
                                  start_acceleration, ladder, lag_state=lag_state)
            except NoFeasibleTrajectoryError:
                if index == len(rungs) - 1 and fallback is None:
                    raise
                continue
            fallback = plan if fallback is None else fallback
            moved = self._plan_around_moving(plan, forecast, state, goals, start_time,
                                             whole_mission, start_acceleration, ladder,
                                             lag_state=lag_state)
            if moved is not None:
                return moved
        return fallback

    def _plan(self, state, goals, start_time, whole_mission, previous,
              start_acceleration, ladder, obstacles=None, lag_state=None) -> OpenLoopPlan:
        """The plan from ``ladder``'s rungs (``planning.plan_trajectory``) and its
        online simulation: over the horizon, or for the whole mission (open loop,
        the closed-loop baseline: to the final goal's arrival, plus a second of
        hover)."""
        s = self._settings
        obstacles = s.obstacles if obstacles is None else obstacles
        gains = DEFAULT_GAINS if s.gains is None else s.gains
        drag = tuple(np.diag(s.model.G[2:, :]))
        limits = {} if s.jerk_limit is None else {"jerk_limit": s.jerk_limit}
        if not whole_mission:
            # The warm rungs continue the plan in force (its route, stretch-only
            # timing, which after several replans near a corner can stretch very
            # far); the fresh ones re-time from scratch. Both are certified plans
            # from the same state and seam acceleration: the ladder flies the one
            # that arrives first.
            return replan(state, goals, obstacles, start_time=start_time,
                          horizon_steps=s.horizon_steps, dt=s.dt, max_speed=s.max_speed,
                          clearance=s.clearance, vehicle_radius=s.vehicle_radius,
                          drag=drag, gains=gains, previous=previous,
                          start_acceleration=start_acceleration, ladder=ladder,
                          attitude_frequency=None if lag_state is None else s.attitude_frequency,
                          lag_state=lag_state, **limits)
        trajectory = plan_trajectory(
            state[:2], state[2:], goals, obstacles, max_speed=s.max_speed,
            clearance=s.clearance, vehicle_radius=s.vehicle_radius,
            start_time=start_time, start_acceleration=start_acceleration, ladder=ladder,
            **limits)
        steps = math.ceil((trajectory.end_time - start_time) / s.dt - 1e-9)
        return simulate_tracking(trajectory, state, start_time=start_time,
                                 horizon_steps=steps + round(1.0 / s.dt), dt=s.dt,
                                 model=s.model, gains=gains)

    def _forecast(self, context, now: float, old: _State):
        """``(forecast, violations, inflation)``: the moving obstacles' reach sets
        from their measurement at ``now`` (None without moving obstacles); the
        obstacle-side assumption monitor's verdict, the obstacles whose measurement
        contradicts the last forecast (``ObstacleForecast.contradicted_by``: each
        left the sets its velocity bound allows); and the factors on their velocity
        bounds, each violator's multiplied by ``violation_inflation`` (1 only
        counts), which the new forecast uses."""
        s = self._settings
        if self._obstacle_measurement is None:
            return None, (), None
        measured = np.array(self._obstacle_measurement.Eval(context),
                            dtype=float).reshape(-1, 2)
        inflation = (np.ones(len(measured)) if old.obstacle_inflation is None
                     else np.array(old.obstacle_inflation))
        violations = ()
        previous = next((r.obstacle_forecast for r in reversed(old.records)
                         if r.obstacle_forecast is not None), None)
        if previous is not None:
            violated = previous.contradicted_by(now, measured, s.obstacle_position_error)
            violations = tuple(int(j) for j in np.flatnonzero(violated))
            inflation = np.where(violated, inflation * s.violation_inflation, inflation)
        forecast = ObstacleForecast(
            measurement_time=now, positions=measured,
            radii=s.moving_obstacles[:, 2], velocities=s.obstacle_velocities,
            velocity_bounds=inflation * s.obstacle_velocity_bounds,
            position_error=s.obstacle_position_error)
        return forecast, violations, tuple(float(f) for f in inflation)

    def _moving_obstacle_at(self, position, forecast) -> int | None:
        """The first moving obstacle whose measured disc (grown by the vehicle
        radius) holds ``position``, or None."""
        if forecast is None:
            return None
        distance = np.linalg.norm(forecast.positions - position[:2], axis=1)
        inside = np.flatnonzero(distance < forecast.radii + self._settings.vehicle_radius)
        return int(inside[0]) if len(inside) else None

    def _plan_around_moving(self, plan, forecast, state, goals, start_time, whole_mission,
                            start_acceleration, ladder, lag_state=None) -> OpenLoopPlan:
        """The planner's answer to moving obstacles (docs/planning.md).

        A plan around the static obstacles is kept unless, within one horizon T
        of its start, it comes closer than ``radius + vehicle_radius +
        clearance`` to a moving obstacle's predicted set (its nominal position,
        grown by ``e + b (t - t_m)``). Then the plan is made again around the
        discs covering each such obstacle's nominal sweep over
        ``obstacle_sweep`` horizons (``swept_discs``; nominal positions, the
        radius grown only by the measurement error), from where it is predicted a
        little before the first plan comes closest to it (by the time it needs to
        cover the required distance, its set's growth included): a long sweep
        makes passing behind the obstacle the short way round. Sweep discs that hold the start or a goal are left out
        (the planner needs both outside). ``ladder``: the rungs of one clearance
        scale (``_replan_moving``); the sweep plan is made from their fresh rungs.
        Returns None if no such plan exists (``_replan_moving`` then relaxes the
        clearance, and in the end keeps the first plan: safety is the tube's to
        certify, t_c sees the obstacle's set).
        """
        s = self._settings
        clearance = s.clearance * ladder[0].clearance_scale
        horizon = s.horizon_steps * s.dt
        window = plan.times <= start_time + horizon + _GRID_TOLERANCE
        times = plan.times[window]
        offsets = plan.planned_positions[window][:, None, :] - forecast.centers(times)
        required = (forecast.radii + s.vehicle_radius + clearance)[None, :] + (
            forecast.set_radii(times))
        near = np.linalg.norm(offsets, axis=2) < required
        conflict = np.any(near, axis=0)
        if not conflict.any():
            return plan
        # The sweep starts where the obstacle is when the plan comes closest to its
        # nominal position, less the time it takes to cover the required distance
        # there (so the new route passes behind the obstacle's set, not through
        # it), but not before the plan's start.
        closest = np.argmin(np.linalg.norm(offsets, axis=2), axis=0)
        reach = required[closest, np.arange(len(forecast))][conflict]
        closest = closest[conflict]
        speed = np.linalg.norm(forecast.velocities[conflict], axis=1)
        sweep_start = np.maximum(start_time, times[closest] - reach / np.maximum(speed, 1e-9))
        centers = forecast.centers(sweep_start)[np.arange(len(sweep_start)),
                                                np.flatnonzero(conflict)]
        # The nominal motion only: the set's growth is the tube test's to account.
        discs = swept_discs(centers, (forecast.radii + forecast.position_error)[conflict],
                            forecast.velocities[conflict], s.obstacle_sweep * horizon)
        ends = np.vstack([state[None, :2], goals])
        distance = np.linalg.norm(ends[:, None, :] - discs[None, :, :2], axis=2)
        keep = np.all(distance > discs[None, :, 2] + s.vehicle_radius + clearance, axis=0)
        obstacles = np.vstack([np.asarray(s.obstacles, dtype=float).reshape(-1, 3),
                               discs[keep]])
        try:
            return self._plan(state, goals, start_time, whole_mission, None,
                              start_acceleration, ladder, obstacles=obstacles,
                              lag_state=lag_state)
        except NoFeasibleTrajectoryError:
            return None

    @staticmethod
    def _final_goal_confirmed(goals) -> bool:
        # remaining_goals retires the final goal only when the measurement is
        # within lambda_g of it: Algorithm 1's loop condition (line 6) fails.
        return len(goals) == 0

    def _cap_for_confirmation(self, next_time, tube, plan_start) -> float:
        """On a third approach to the final goal, the next check comes no later
        than the last sample whose position set still has a radius below lambda_g
        less the sensor's: the measurement there is within lambda_g of the goal if
        the plan is (only moves checks earlier, which Lemma 1 allows)."""
        s = self._settings
        sensor = math.sqrt(max(float(np.linalg.eigvalsh(s.sensor_shape[:2, :2])[-1]), 0.0))
        radii = np.sqrt(np.maximum(np.linalg.eigvalsh(tube.shapes[:, :2, :2])[:, -1], 0.0))
        too_wide = np.flatnonzero(radii >= s.goal_tolerance - sensor)
        if len(too_wide) == 0:
            return next_time
        steps = max(1, int(too_wide[0]) - 1)
        return min(next_time, plan_start + steps * s.dt)

    def _cap_at_goal_arrival(self, next_time, plan, goals, plan_start) -> float:
        """Moves the next check earlier (never later: Lemma 1 keeps) near a goal.

        With only the final goal left, the check is at the plan's arrival there,
        where the loop condition of Algorithm 1 can succeed. Before an intermediate
        goal, a check that would fall in the last ``goal_lead_time`` before the plan
        passes it is made ``goal_lead_time`` before: a replan that close to a goal
        it must pass cannot take up the drift within the jerk limit, and turns
        slowly or overshoots (docs/planning.md). It does not move a check to less
        than ``goal_lead_time / 2`` after the plan's start: then the plan made at
        the moved check would again arrive within the lead, and moving checks again
        and again kept a vehicle 0.11 m short of a corner for 10 s (t_r = 0.5 s on
        ``square``, each plan starting 0.5 s after its measurement).
        """
        s = self._settings
        arrival = plan.trajectory.goal_times[0]
        if len(goals) == 1:
            target = arrival
        elif (arrival - s.goal_lead_time < next_time < arrival
              and arrival - s.goal_lead_time >= plan_start + 0.5 * s.goal_lead_time):
            target = arrival - s.goal_lead_time
        else:
            return next_time
        steps = max(1, math.floor((target - plan_start) / s.dt + 1e-9)
                    if len(goals) > 1 else math.ceil((target - plan_start) / s.dt - 1e-9))
        return min(next_time, plan_start + steps * s.dt)
