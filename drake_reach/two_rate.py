"""Algorithm 1 with a velocity channel: the per-tick monitor and two-rate sensing
(issue 22; issue 20 item 3; docs/reachability.md, section 10).

With ``uncertainty.velocity_sensor`` the vehicle measures its velocity at every
controller tick, and the policy ``observe``s each measurement (the tick k's at the
tick k + 1, before any check there). Two policies take it:

- ``VelocityMonitoredPolicy`` (``schedule.sensing = "position"``): the paper's
  tubes and checks, and the per-tick monitor (``tick_monitor``): the measurement
  against the velocity set of the tube in force, and the realized input error over
  windows against its U and wind bound. A tick that proves the tube wrong is
  counted on the record whose tube it contradicts (``CheckRecord.input_violations``,
  ``velocity_violations``) and, with ``schedule.monitor = "respond"``, moves the next
  check to the next tick (reason "monitor", ``CheckRecord.monitor_alarm``); that
  check counts as an assumption violation, so U and the wind bound are enlarged as
  for a contradicting position measurement (and the mission aborted past the limit).
- ``TwoRatePolicy`` (``"two-rate"``): also closes the velocity loop at the tick,
  ``u_k = u_plan_k + K_v (v_nom_k - v_meas_k)`` (``velocity_loop.LoopSegment``, flown
  by ``velocity_feedback.VelocityFeedback``), and certifies each plan with the
  closed loop's tube (``velocity_loop.velocity_loop_tube``); the position check
  stays self-triggered, and the monitor reads the loop's own velocity sets.

``make_policy`` picks them from ``settings.sensing``. The per-tick data live in
``ObservedState`` (a ``PolicyState`` with ``ticks``), so ``observe`` and
``advance`` stay pure functions of their arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from drake_reach.attitude_lag import RESIDUAL_FLOOR, filter_state, history_steps
from drake_reach.contingency import from_step, planned_stops, stop_decision, stop_record
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.lag_certificate import command_history
from drake_reach.monitor import inflated
from drake_reach.policy import SelfTriggeredPolicy
from drake_reach.policy_state import PolicyState
from drake_reach.records import schedule_row
from drake_reach.segments import active_segment
from drake_reach.tick_monitor import LaggedVelocity, WindowBounds, window_bounds, \
    window_violated
from drake_reach.validation import as_finite_array
from drake_reach.velocity_loop import (LoopSegment, VelocityLoop, feedback_lag,
                                       velocity_contradicts, velocity_loop_tube)

# Plan start times and tube samples lie on the controller grid (round-off only).
_GRID_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class TickState:
    """What the per-tick monitor keeps between ticks (immutable).

    Attributes:
        tick: the next tick to observe (ticks 0 .. tick - 1 have been).
        flown: (<= H, 2) the commands flown at the last ticks, oldest first
            (plan and feedback; H = ``attitude_lag.history_steps``).
        lag_state: the cascade lag's state after them (``LaggedVelocity``).
        window_record: the index in ``records`` of the plan the windows' steps
            were flown under (-1: none).
        predictions: (w, 2) for the windows of 1 .. w steps that end at ``tick``,
            the velocity predicted there from the measurement at their start.
        bounds: the window test's ``WindowBounds`` for that plan's tube.
        alarm: "input" or "velocity" while a tick's contradiction waits for the
            check it triggered, else None.
    """

    tick: int = 0
    flown: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    lag_state: np.ndarray | None = None
    window_record: int = -1
    predictions: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    bounds: WindowBounds | None = None
    alarm: str | None = None


@dataclass(frozen=True, eq=False)
class ObservedState(PolicyState):
    """A ``PolicyState`` with the per-tick monitor's ``TickState``."""

    ticks: TickState = field(default_factory=TickState)


def policy_kind(settings, default):
    """The policy class for ``settings`` (``make_policy``): ``default`` without a
    velocity channel, else ``VelocityMonitoredPolicy`` or ``TwoRatePolicy``."""
    sensing = getattr(settings, "sensing", None)
    if sensing is None or not sensing.channel:
        return default
    return TwoRatePolicy if sensing.mode == "two-rate" else VelocityMonitoredPolicy


class VelocityMonitoredPolicy(SelfTriggeredPolicy):
    """Algorithm 1 with the per-tick monitor of a velocity channel (module doc).

    Args: as ``SelfTriggeredPolicy``; ``settings.sensing.velocity_sensor`` must be given.
    """

    def __init__(self, scenario=None, mode=None, *, settings=None, clock=None):
        super().__init__(scenario, mode, settings=settings, clock=clock)
        s = self.settings
        if not s.sensing.channel:
            raise ValueError(f"a {type(self).__name__} needs a velocity channel: "
                             "settings.sensing.velocity_sensor is None")
        # The flown commands' lag is predicted as the tubes predict it ("predicted");
        # otherwise U covers the whole lag and the windows use the plain model.
        lag = s.lag.model if s.lag.predicted else None
        self._lagged = LaggedVelocity(s.tube.model, s.tube.dt, lag)
        self._history = history_steps(s.tube.dt, lag) if lag is not None else math.ceil(
            1.0 / s.tube.dt - 1e-9)
        window = s.sensing.window
        self._window_steps = (s.tube.horizon_steps if window is None
                              else max(1, round(window / s.tube.dt)))

    @property
    def observes_velocity(self) -> bool:
        return True

    def initial_state(self) -> ObservedState:
        base = super().initial_state()
        return ObservedState(goals=base.goals, ticks=TickState(
            lag_state=np.zeros(self._lagged.lag_size)))

    def advance(self, state, time, measurement, obstacles=None):
        new = super().advance(state, time, measurement, obstacles)
        if new.ticks.alarm is None:
            return new
        # The check the alarm triggered (or the one already due) has responded.
        return replace(new, ticks=replace(new.ticks, alarm=None))

    def _contradicted(self, state, time, measured) -> bool:
        return super()._contradicted(state, time, measured) or state.ticks.alarm is not None

    def observe(self, state: ObservedState, time: float, velocity) -> ObservedState:
        """The state after the velocity measured at the tick ``time`` (pure).

        Ticks must come in order from t = 0, each before the check at the tick
        after it (the Drake block reads the sensor's held sample one tick late).
        """
        if not isinstance(state, ObservedState):
            raise ValueError(f"state must be this policy's ObservedState "
                             f"(policy.initial_state()), got {type(state).__name__}")
        if state.done:
            raise ValueError(f"the mission is over ({state.outcome}); it takes no more "
                             "velocity measurements")
        ticks, grid = state.ticks, self.grid
        time = float(as_finite_array("time", time, shape=()))
        if grid.tick_of(time) != ticks.tick:
            raise ValueError(f"time must be the next tick, {grid.time(ticks.tick)!r} s "
                             f"(observe every tick in order), got {time!r}")
        measured = as_finite_array("velocity", velocity, shape=(2,))
        records = list(state.records)
        alarms = []
        # The monitor watches the checks' plans; while a stop is flown (after a
        # hand-over or an abort) nothing it could say would change what is flown.
        flying = state.record_in_force(time)
        index = None if flying is not None and flying.contingency else _in_force(records,
                                                                                 time)
        if index is not None and _certified(records[index], time) and (
                self._velocity_contradicted(records[index], time, measured)):
            alarms.append(("velocity", index))
        window = ticks.window_record
        if index is not None and ticks.bounds is not None and _certified(
                records[window], time) and window_violated(ticks.bounds, measured,
                                                           ticks.predictions):
            alarms.append(("input", window))
        for kind, where in alarms:
            name = f"{kind}_violations"
            records[where] = replace(records[where], **{name: getattr(records[where], name) + 1})
        ticks = self._next_ticks(state, ticks, records, index, time, measured)
        new = replace(state, records=tuple(records), ticks=ticks)
        respond = self.settings.monitor.violation_inflation > 1.0
        if alarms and respond and not state.ending and ticks.alarm is None:
            new = self._move_next_check(new, time, alarms[0][0])
        return new

    # --- the pieces of observe --------------------------------------------------------

    def _velocity_contradicted(self, record, time, measured) -> bool:
        k = int(round((time - record.tube.times[0]) / record.tube.dt))
        return velocity_contradicts(velocity_set(record, k), measured,
                                    self.settings.sensing.velocity_sensor)

    def _next_ticks(self, state, ticks, records, index, time, measured) -> TickState:
        """The command flown from this tick, the lag's state after it, and the
        windows that end at the next tick."""
        segment = active_segment(state.segments, time)
        if segment is None:
            command = np.zeros(2)
        elif isinstance(segment, LoopSegment):
            command = segment.command(time, measured)
        else:
            command = segment.input_at(time)
        increment, lag_state = self._lagged.step(ticks.lag_state, command)
        flown = np.vstack([ticks.flown, command])[-self._history:]
        if index is None or records[index].tube is None:
            return replace(ticks, tick=ticks.tick + 1, flown=flown, lag_state=lag_state,
                           window_record=-1, predictions=np.zeros((0, 2)), bounds=None)
        transition = self._lagged.transition
        fresh = transition @ measured + increment
        if index == ticks.window_record and ticks.bounds is not None:
            older = ticks.predictions @ transition.T + increment
            predictions = np.vstack([fresh, older])[:self._window_steps]
            bounds = ticks.bounds
        else:
            predictions, bounds = fresh[None], self._window_bounds(records[index])
        return replace(ticks, tick=ticks.tick + 1, flown=flown, lag_state=lag_state,
                       window_record=index, predictions=predictions, bounds=bounds)

    def _window_bounds(self, record) -> WindowBounds:
        s = self.settings
        wind = inflated(s.tube.wind_bound, record.inflation).shape
        return window_bounds(s.tube.model, s.tube.dt, record.input_shape, wind,
                             s.sensing.velocity_sensor, self._window_steps)

    def _move_next_check(self, state, time, kind) -> ObservedState:
        """The next check at the tick after ``time`` (reason "monitor"), unless one
        is due by then or the plan whose check scheduled it has not started."""
        grid = self.grid
        state = replace(state, ticks=replace(state.ticks, alarm=kind))
        tick = grid.tick_of(time) + 1
        when = grid.time(tick)
        last = state.records[-1]
        if state.next_measurement_time <= when or (
                last.plan_start_time > time + _GRID_TOLERANCE):
            return state
        plan_tick = self._plan_tick_after(tick, state.budget)
        moved = replace(last, monitor_alarm=kind, next_time=grid.time(plan_tick))
        row = state.rows[-1]
        rows = state.rows[:-1] + (schedule_row(moved, self.settings.mode, when, int(row[-2]),
                                               int(row[-1])),)
        return replace(state, next_measurement_time=when, next_plan_tick=plan_tick,
                       next_plan_start=grid.time(plan_tick),
                       records=state.records[:-1] + (moved,), rows=rows)


class TwoRatePolicy(VelocityMonitoredPolicy):
    """Algorithm 1 with two-rate sensing: the velocity loop closed at every tick,
    the position checked when the closed loop's tube says (module doc).

    Args: as ``SelfTriggeredPolicy``; ``settings.sensing`` must say "two-rate"
        and give the velocity sensor, ``settings.lag`` the predicted lag of a
        critically damped cascade without delay, and ``settings.timing`` a fixed
        t_r of 0 (``preflight.check_sensing`` says why).
    """

    def __init__(self, scenario=None, mode=None, *, settings=None, clock=None):
        super().__init__(scenario, mode, settings=settings, clock=clock)
        s = self.settings
        lag = s.lag.model
        if not s.lag.predicted or not lag.is_cascade:
            raise ValueError("two-rate sensing needs the predicted lag of a critically "
                             "damped cascade without delay (schedule.cascade_lag = "
                             f"'predicted', model.lag_damping = 1, model.lag_delay = 0), "
                             f"got {s.lag.treatment!r} with {lag!r}")
        if s.timing.compute_time != 0.0:
            raise ValueError(f"two-rate sensing needs schedule.compute_time = 0, got "
                             f"{s.timing.compute_time!r}")
        self._loop = VelocityLoop(gain=s.sensing.gain, sensor_shape=s.sensing.velocity_sensor,
                                  attitude_frequency=lag.frequency,
                                  residual_fraction=s.lag.margin - 1.0)

    @property
    def loop(self) -> VelocityLoop:
        """The ``velocity_loop.VelocityLoop`` the vehicle closes."""
        return self._loop

    def _plan_tube(self, state, reading, plan, history) -> dict:
        """The closed loop's tube: the lag of the commands flown (plan and
        feedback, ``feedback_lag``), U from it as ``certify_lag`` makes it, and
        ``velocity_loop_tube`` (its eta radius adds the feedback's residual)."""
        r = reading
        return self._loop_tube(self._flown(state, r.plan_tick, history), history,
                               r.initial_set, plan.inputs, r.plan_start, r.inflation)

    def _flown(self, state, plan_tick: int, history) -> np.ndarray:
        """The commands flown (plan and feedback) at the ticks of ``history``, which
        ends at ``plan_tick``."""
        ticks = state.ticks
        if ticks.tick != plan_tick:
            raise ValueError(f"observe every tick before a check: the velocity of tick "
                             f"{plan_tick - 1} was not observed (next: {ticks.tick})")
        return ticks.flown[len(ticks.flown) - len(history):]

    def _loop_tube(self, flown, history, initial, inputs, start_time, inflation) -> dict:
        """The closed loop's tube of ``inputs`` from ``initial`` at ``start_time``
        after the commands ``history`` (planned) and ``flown``, and what a record
        keeps of it (``_plan_tube``'s dict)."""
        s = self.settings
        lag = feedback_lag(s.tube.model, s.tube.dt, history, flown, inputs,
                           s.lag.model.frequency)
        linear = float(lag.step_bounds.max())
        residual = (s.lag.margin - 1.0) * linear + RESIDUAL_FLOOR
        input_shape = inflation * s.tube.input_ball(residual + s.lag.injected_noise_radius)
        loop_tube = velocity_loop_tube(
            s.tube.model, initial, inputs, s.tube.dt, input_shape, self._loop,
            disturbance=inflated(s.tube.wind_bound, inflation), start_time=start_time,
            lag=lag)
        return dict(tube=loop_tube.tube, lag_bound=s.lag.margin * linear,
                    input_shape=loop_tube.input_radius**2 * np.eye(2), predicted_lag=lag,
                    velocity_tube=loop_tube)

    def _goals_to_plan(self, state, reading) -> np.ndarray:
        """The final goal moved against the drift expected until the plan
        arrives there (``drift_rate`` times the time left), once that arrival is
        within one horizon: the velocity loop cannot see the wind's direct drift
        (p' = v + d), but the position checks measure it, and a plan aimed this
        much short of the goal arrives at it, where the arrival's check can confirm
        it. Only the aim moves: the tube certifies whatever plan is flown, and the
        goal to confirm stays the scenario's. Not moved farther than the declared
        wind can drift, nor to within an obstacle's clearance."""
        s, goals, previous = self.settings, reading.goals, reading.previous
        if previous is None or len(goals) == 0:
            return goals
        ahead = float(previous.plan.trajectory.goal_times[-1]) - reading.plan_start
        if not 0.0 < ahead <= s.tube.horizon:
            return goals
        shift = drift_rate(state.records, reading.time, reading.y) * ahead
        largest = math.sqrt(float(np.linalg.eigvalsh(s.tube.wind_bound.shape)[-1])) * ahead
        length = float(np.linalg.norm(shift))
        if length > largest:
            shift = shift * (largest / length)
        aim = goals[-1] - shift
        obstacles = s.task.obstacles
        if len(obstacles) and np.any(np.linalg.norm(obstacles[:, :2] - aim, axis=1) < (
                obstacles[:, 2] + s.task.vehicle_radius + s.planner.clearance)):
            return goals
        return np.vstack([goals[:-1], aim])

    def _contingency(self, state, record, history, branch_tick: int):
        """The stop of ``record``'s plan branching at ``branch_tick``, flown with the
        velocity loop closed (``_stop_segment``) and certified by the closed loop's
        tube of the plan's inputs up to the branch and the stop's after it (the
        plan's own tube continued, as ``contingency_stop`` continues the open-loop
        one); it starts from that tube's centre at the branch."""
        plan, grid = record.plan, self.grid
        k = branch_tick - grid.tick_of(record.plan_start_time)
        if not 0 <= k <= len(plan.inputs) or record.velocity_tube is None:
            return None
        return self._loop_stop(self._flown(state, grid.tick_of(record.plan_start_time),
                                           history), record, history, plan.inputs[:k],
                               record.velocity_tube.tube.centers[k],
                               grid.time(branch_tick), plan.trajectory)

    def _fresh_stop(self, state, reading, branch_tick: int):
        """A stop from this check's measured set, at its plan's start (with t_r = 0
        the measured set is the initial set there; a stop branching later would need
        that set carried under the closed loop, which is not implemented: None)."""
        r, dt = reading, self.settings.tube.dt
        if branch_tick != r.plan_tick:
            return None
        previous = state.last_flown()
        history = command_history(state.segments, state.history,
                                  None if previous is None else previous.plan_start_time,
                                  r.plan_start, dt, self.settings.lag.model)
        return self._loop_stop(self._flown(state, r.plan_tick, history), r.record(), history,
                               np.zeros((0, 2)), r.initial_set.center, r.plan_start,
                               None if previous is None else previous.plan.trajectory)

    def _loop_stop(self, flown, record, history, before, start, branch, path):
        """The best stop branching at ``branch`` after the inputs ``before`` since
        ``record``'s initial set (``contingency.planned_stops``), each certified by
        the closed loop's tube."""
        s = self.settings
        lag_state = filter_state(s.tube.dt, np.vstack([flown, before]), s.lag.model)
        k = len(before)

        def certify(stop):
            parts = self._loop_tube(flown, history, record.initial_set,
                                    np.vstack([before, stop.inputs]),
                                    record.plan_start_time, record.inflation)
            loop_tube = parts["velocity_tube"].from_step(k)
            tube = loop_tube.tube
            return stop_record(record, branch, stop, tube,
                               stop_decision(s, tube, stop, record.obstacle_forecast),
                               lag_bound=parts["lag_bound"], input_shape=parts["input_shape"],
                               predicted_lag=from_step(parts["predicted_lag"], k),
                               velocity_tube=loop_tube)

        return planned_stops(self._replanner, start, branch, lag_state, path, certify)

    def _stop_segment(self, stop) -> LoopSegment:
        """The stop flown with the velocity loop closed, to its tube's nominal
        (``stop.velocity_tube`` starts at the branch, as its ``tube``)."""
        dt = self.settings.tube.dt
        nominal = stop.velocity_tube.nominal_velocities[:len(stop.plan.inputs)]
        return LoopSegment(stop.plan_start_time, dt, stop.plan.inputs,
                           nominal_velocities=nominal, gain=self._loop.gain)

    def _segment(self, plan_start, plan, certificate) -> LoopSegment:
        nominal = certificate["velocity_tube"].nominal_velocities[:len(plan.inputs)]
        return LoopSegment(plan_start, self.settings.tube.dt, plan.inputs,
                           nominal_velocities=nominal, gain=self._loop.gain)


def velocity_set(record, k: int) -> Ellipsoid:
    """The set of v(t_k) the tube of ``record`` promises at its sample k: the
    closed loop's velocity set with two-rate sensing, else the velocity block of
    the tube's state set."""
    if record.velocity_tube is not None:
        return record.velocity_tube.velocity_set(k)
    tube = record.tube
    return Ellipsoid(tube.centers[k, 2:4], tube.shapes[k, 2:4, 2:4])


def drift_rate(records, time: float, measurement) -> np.ndarray:
    """(2,) the position's drift rate away from the closed loop's centres, m/s:
    at every check (and ``measurement`` at ``time``) the measured position minus
    the centre the tube in force predicted then, summed over the checks and
    divided by the time those tubes were flown. With the velocity held on its
    nominal by the loop this is the wind's direct drift (p' = v + d), plus the
    sensor's error over that time."""
    total, duration = np.zeros(2), 0.0
    checks = [(r.measurement_time, r.measurement) for r in records] + [(time, measurement)]
    for count, (check_time, y) in enumerate(checks):
        # The plan in force when this check measured: one of the checks before it.
        index = _in_force(records[:count], check_time)
        record = None if index is None else records[index]
        if record is None or record.velocity_tube is None:
            continue
        tube = record.tube
        k = int(round((check_time - tube.times[0]) / tube.dt))
        if not 0 < k < len(tube):
            continue
        total += np.asarray(y[:2]) - tube.centers[k, :2]
        duration += check_time - tube.times[0]
    return total / duration if duration > 0.0 else np.zeros(2)


def _in_force(records, time: float) -> int | None:
    """The index of the record whose plan is flown at ``time``."""
    for index in range(len(records) - 1, -1, -1):
        record = records[index]
        if record.plan is not None and record.plan_start_time <= time + _GRID_TOLERANCE:
            return index
    return None


def _certified(record, time: float) -> bool:
    """Whether ``time`` lies in ``record``'s certified interval."""
    return (record.tube is not None and record.certified_until is not None
            and record.plan_start_time - _GRID_TOLERANCE <= time
            <= record.certified_until + _GRID_TOLERANCE)
