"""The post-flight audits: a flight's logged arrays and check records -> its numbers.

``evaluate_flight`` works on any flight's arrays (times, true states, commands,
the records of the checks), whatever flew it: the Drake mission Diagram
(``mission.evaluate_mission`` reads its loggers), another simulator or a log. It
counts what Lemma 1 promises and the flight shows: tube escapes at and between
samples (``tube_escapes``), uncertified time, the realized eta_u against each
tube's U (``input_bound_violations``), the moving obstacles against their
forecasts, collisions and liveness excursions.
"""

from __future__ import annotations

import math

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.evaluation_points import (EVALUATION_GAP,  # noqa: F401
                                           FlightPoints, evaluation_points,
                                           flight_clearance, points_per_tick)
from drake_reach.records import (REASON_NAMES, SCHEDULE_REASON, check_reason_code,
                                 check_reasons, decision_times, flown_plans)
from drake_reach.results import MissionResult, _seconds  # noqa: F401
from drake_reach.scenario import Scenario
from drake_reach.segments import held_samples


def _plan_in_force(flown, times):
    """Index into ``flown`` (``records.flown_plans``) of the plan flown at each time
    (-1 before any)."""
    index = np.full(len(times), -1)
    for i, record in enumerate(flown):
        index[times >= record.plan_start_time - 1e-9] = i
    return index


def evaluate_flight(scenario: Scenario, mode: str, seed: int, records, times, states, *,
                    commands, player_times, player_commands, mission_time: float,
                    wall_time: float, saturated_samples: int = 0, schedule=None,
                    outcome: str | None = None, outcome_reason: str | None = None,
                    winds=None, obstacle_track=None) -> MissionResult:
    """Turns a logged flight and its check records into a ``MissionResult``.

    ``times``/``states`` are the logged true states (at least one sample); the
    flight is evaluated at ``evaluation_points`` (the logged steps and
    points at most ``EVALUATION_GAP`` apart between them). ``schedule`` is
    the scheduler's ``check_schedule`` (the user-facing check times); without it
    the times are derived from the records. ``outcome`` and ``outcome_reason``
    are the scheduler's (``outcome(context)``); None means the mission had not
    ended when the simulation stopped. ``winds`` is ``(times, values)`` of the
    true wind, for the realized eta_u and the positions between the logged steps
    (p_xy' = v_xy + w, eq. 2; None: not counted, and p_xy' = v_xy). ``obstacle_track`` is
    ``(times, positions (T_o, 2m))`` of the moving obstacles' true positions,
    piecewise linear between its times (None: a scenario without them).
    """
    times = np.asarray(times, dtype=float)
    states = np.asarray(states, dtype=float).reshape(len(times), -1)
    if len(times) == 0:
        raise ValueError("times must hold at least one logged sample, got none")
    positions = states[:, :2]
    points, (min_clearance, resolution), moving_fields, moving = _audited_points(
        scenario, records, times, states, obstacle_track, winds)
    drift = np.linalg.norm(points.planar[:, :2] - _planned_positions(records, points.times),
                           axis=1)
    drift = np.where(np.isnan(drift), 0.0, drift)
    over = drift > scenario.schedule.deviation
    intervals = np.diff(points.times, append=points.times[-1])
    liveness_violation_time = float(np.sum(intervals[over]))

    escapes, checked = tube_escapes(records, points.times, points.planar)
    schedule = check_schedule(records, mode, scenario.dt) if schedule is None else schedule
    check_times = schedule[:, 0]
    check_positions = (np.array([r.measurement[:2] for r in records]) if records
                       else np.zeros((0, 2)))
    if mode == "open-loop":
        goal_reached = bool(np.linalg.norm(positions[-1] - scenario.mission.goals[-1])
                            <= scenario.mission.goal_tolerance)
    else:
        goal_reached = bool(records and records[-1].goal_reached)
    if outcome is None:
        outcome, outcome_reason = _unfinished_outcome(scenario, mode, positions[-1],
                                                      goal_reached, mission_time)
    collided = bool(min_clearance <= 0.0)
    if outcome == "aborted":
        outcome_reason += _stop_note(scenario, records, points, moving)
    if collided:
        # Without a tube (open loop, the closed loop) nothing in flight sees it.
        outcome_reason = (f"{outcome_reason}; the vehicle hit an obstacle on the way "
                          f"(min clearance {min_clearance:.3f} m)")
    return MissionResult(
        scenario=scenario, mode=mode, seed=seed, records=tuple(records), times=times,
        states=states, planned_positions=_planned_positions(records, times),
        commands=commands,
        player_times=player_times, player_commands=player_commands,
        checks=len(records), check_times=check_times, check_positions=check_positions,
        max_drift=float(drift.max()), min_clearance=min_clearance,
        clearance_resolution=resolution, collided=collided,
        liveness_violation_time=liveness_violation_time, tube_escapes=escapes,
        tube_samples_checked=checked,
        forced_checks=sum(1 for r in records if r.forced), goal_reached=goal_reached,
        mission_time=float(mission_time),
        compute_time=float(sum(r.compute_time for r in records)),
        wall_time=float(wall_time), saturated_samples=saturated_samples,
        outcome=outcome, outcome_reason=outcome_reason or "",
        uncertified_time=uncertified_time(records, float(mission_time))
        if mode in ("safety", "safety-liveness") else None,
        assumption_violations=sum(1 for r in records if r.assumption_violation),
        failed_checks=sum(1 for r in records if r.failure is not None),
        input_bound_violations=(None if winds is None else input_bound_violations(
            scenario, records, times, states, player_times, player_commands, *winds)),
        **_velocity_channel_fields(scenario, mode, records), **moving_fields,
        **_schedule_fields(schedule, over))


def _velocity_channel_fields(scenario: Scenario, mode: str, records) -> dict:
    """MissionResult's counts of the per-tick monitor, with a velocity channel."""
    if scenario.uncertainty.velocity_sensor is None or mode not in ("safety",
                                                                    "safety-liveness"):
        return {}
    return dict(input_violations=sum(r.input_violations for r in records),
                velocity_violations=sum(r.velocity_violations for r in records))


def _audited_points(scenario, records, times, states, obstacle_track, winds):
    """(evaluation points, (min clearance, its resolution), the moving-obstacle
    fields): the points the audits read and the one collision decision."""
    track, moving, fields = None, None, {}
    if obstacle_track is not None:
        track = (np.asarray(obstacle_track[0], dtype=float), np.asarray(
            obstacle_track[1], dtype=float).reshape(len(obstacle_track[0]), -1, 2))
    points = evaluation_points(times, states, scenario.dt, winds=winds,
                               extra_times=() if track is None else track[0])
    if track is not None:
        fields = _moving_obstacle_fields(records, *track)
        moving = (_track_at(points.times, *track), scenario.obstacles[scenario.moving, 2])
    # Static obstacles where they are; moving ones only along their true paths.
    clearance = flight_clearance(points, scenario.static_obstacles,
                                 scenario.vehicle.radius, moving)
    return points, clearance, fields, moving


def _stop_note(scenario, records, points, moving) -> str:
    """What an aborted mission's reason adds from the true flight: where the
    vehicle was at the end (at rest in the air; the wind may carry it on) and its
    clearance along the stops flown (``contingency.py``), from the first one's
    branch on."""
    stops = [plan for plan in flown_plans(records) if plan.contingency]
    x, y = points.planar[-1, :2]
    note = f"; it stopped at ({x:.2f}, {y:.2f}) m"
    if not stops:
        return note
    first = max(int(np.searchsorted(points.times, stops[0].plan_start_time, "right")) - 1, 0)
    along = FlightPoints(points.times[first:], points.planar[first:],
                         points.curvature[first:], points.logged[first:])
    clearance, _ = flight_clearance(
        along, scenario.static_obstacles, scenario.vehicle.radius,
        None if moving is None else (moving[0][first:], moving[1]))
    return note + f" with clearance {clearance:.3f} m along the stop"


def _planned_positions(records, times) -> np.ndarray:
    """(T, 2) p_tau(t) of the plan in force at each time (NaN before any): the
    checks' plans and the stops they handed over to (``records.flown_plans``)."""
    flown = flown_plans(records)
    in_force = _plan_in_force(flown, times)
    planned = np.full((len(times), 2), np.nan)
    for i in np.unique(in_force[in_force >= 0]):
        mask = in_force == i
        planned[mask] = flown[i].plan.trajectory.evaluate(times[mask])[0]
    return planned


def _track_at(times, track_times, track) -> np.ndarray:
    """(T, m, 2) the obstacle track, piecewise linear between its samples, at
    ``times`` (its first or last sample outside them)."""
    flat = track.reshape(len(track_times), -1)
    return np.stack([np.interp(times, track_times, flat[:, i]) for i in
                     range(flat.shape[1])], axis=1).reshape(len(times), -1, 2)


def _moving_obstacle_fields(records, obstacle_times, obstacle_positions) -> dict:
    """MissionResult's moving-obstacle fields (the clearance to them is
    ``flight_clearance``'s)."""
    escapes, checked = obstacle_set_escapes(records, obstacle_times, obstacle_positions)
    return dict(obstacle_times=obstacle_times, obstacle_positions=obstacle_positions,
                obstacle_set_escapes=escapes, obstacle_samples_checked=checked,
                obstacle_bound_violations=sum(1 for r in records if r.obstacle_violations))


def obstacle_set_escapes(records, obstacle_times, obstacle_positions) -> tuple[int, int]:
    """(escapes, checked): logged (instant, obstacle) pairs inside a certified
    window (``certified_windows``) at which the true obstacle lay outside the set
    that window's check predicted for it (``CheckRecord.obstacle_forecast``)."""
    escapes = checked = 0
    for record, start, end in certified_windows(records):
        forecast = record.obstacle_forecast
        if forecast is None:
            continue
        mask = (obstacle_times >= start - 1e-9) & (obstacle_times <= end + 1e-9)
        if not np.any(mask):
            continue
        inside = forecast.contains(obstacle_times[mask], obstacle_positions[mask])
        checked += int(inside.size)
        escapes += int(np.sum(~inside))
    return escapes, checked


def step_input_noise(grid, dt: float, times, states, player_times, player_commands,
                     drag_acceleration) -> tuple[np.ndarray, np.ndarray]:
    """(step means of eta_u, held commands) over the steps [t_k, t_k + dt], t_k in
    ``grid``: ``(v(t_k + dt) - v(t_k)) / dt - u_k - k d`` from the logged velocity
    (states[:, 6:8]) and the player's command held on the step (``held_values``).
    ``drag_acceleration`` is k d per step (steps, 2) or (2,)."""
    begin = np.stack([np.interp(grid, times, states[:, 6 + i]) for i in range(2)], 1)
    finish = np.stack([np.interp(grid + dt, times, states[:, 6 + i]) for i in range(2)], 1)
    command = held_values(grid, dt, player_times, player_commands)
    return (finish - begin) / dt - command - drag_acceleration, command


def held_values(grid, dt: float, log_times, log_values) -> np.ndarray:
    """(len(grid), n) the value a zero-order hold latched at t_k holds over the step
    [t_k, t_k + dt), t_k in ``grid``, from its log: the last sample at or before
    t_k + dt (``segments.held_samples``: the one at t_k holds u_{k-1}, and
    interpolating between the two, as a mid-step read does when the integrator's
    steps are whole ticks, averages two commands)."""
    index = held_samples(log_times, grid, dt)
    return np.asarray(log_values, dtype=float)[np.clip(index, 0, len(log_times) - 1)]


def model_acceleration(scenario: Scenario, grid, dt: float, times, states,
                       wind) -> np.ndarray:
    """(len(grid), 2) the step means over [t_k, t_k + dt] of what the planning model
    (eq. 3 with ``[model]``'s terms) adds to u + eta_u on the velocity: the wind's
    ``k d`` ("drift") or ``c d`` ("force"), and the damping ``-c v``, whose step mean
    is exact from the logged positions (``vbar = (p(t_k + dt) - p(t_k)) / dt``, less
    the wind's drift under "drift"). ``wind``: (len(grid), 2) or (2,), the held d_k."""
    model = scenario.model
    damping = np.asarray(model.velocity_drag, dtype=float)
    wind = np.asarray(wind, dtype=float)
    if model.wind == "force":
        acceleration = damping * wind
    else:
        acceleration = np.asarray(scenario.uncertainty.drag) * wind
    if not np.any(damping):
        return acceleration
    begin, finish = (np.stack([np.interp(at, times, states[:, i]) for i in range(2)], 1)
                     for at in (grid, grid + dt))
    mean_velocity = (finish - begin) / dt - (wind if model.wind == "drift" else 0.0)
    return acceleration - damping * mean_velocity


def predicted_lag_means(records, grid, dt: float) -> np.ndarray:
    """(len(grid), 2) the step means of the cascade lag predicted by the plan in
    force on each step [t_k, t_k + dt] (``CheckRecord.predicted_lag``), zero where
    that plan predicted none (the "bounded" lag model, past its tube's horizon)."""
    grid = np.asarray(grid, dtype=float)
    means = np.zeros((len(grid), 2))
    flown = flown_plans(records)
    if not flown:
        return means
    starts = np.array([r.plan_start_time for r in flown])
    index = np.searchsorted(starts, grid + 0.5 * dt, side="right") - 1
    for i, record in enumerate(flown):
        lag = getattr(record, "predicted_lag", None)
        if lag is None:
            continue
        rows = np.flatnonzero(index == i)
        steps = np.rint((grid[rows] - record.plan_start_time) / dt).astype(int)
        keep = (steps >= 0) & (steps < len(lag))
        means[rows[keep]] = lag.step_means[steps[keep]]
    return means


def input_bound_violations(scenario: Scenario, records, times, states, player_times,
                           player_commands, wind_times, winds) -> int:
    """Controller steps whose realized eta_u left the U of the tube in force.

    Over a step [t_k, t_k + dt] the player holds u_k and the (held) wind d_k, so
    the model (3) gives ``v(t_k + dt) - v(t_k) = dt (u_k + k d_k) + int eta_u``:
    ``(v(t_k + dt) - v(t_k)) / dt - u_k - k d_k`` is the step mean of eta_u (with
    ``[model]``'s damping and wind reading: ``model_acceleration``), which
    lies in E(0, U) whenever eta_u does (a mean of a signal in a convex set). With
    the predicted cascade lag (``CheckRecord.predicted_lag``) the tube's input is
    ``u_k - e(t)``, so the step mean of the prediction is added back; with
    two-rate sensing (``CheckRecord.velocity_tube``) the commands flown are the
    plan's plus the velocity feedback (``player_commands`` logs them), and the
    lag added back is the one of those (``_flown_lag_means``). A mean outside U
    proves eta_u left it in that step. Only steps inside a certified window are
    counted (elsewhere nothing was assumed).
    """
    dt = scenario.dt
    flown_means = None
    count = 0
    for record, start, end in certified_windows(records):
        # Whole steps flown inside the window (the log ends with the mission).
        steps = int(math.floor((min(end, times[-1]) - start) / dt + 1e-6))
        if steps < 1 or record.input_shape is None:
            continue
        grid = start + dt * np.arange(steps)
        wind = held_values(grid, dt, wind_times, winds)
        noise, _ = step_input_noise(grid, dt, times, states, player_times, player_commands,
                                    model_acceleration(scenario, grid, dt, times, states,
                                                       wind))
        if record.velocity_tube is not None:
            if flown_means is None:
                flown_means = _flown_lag_means(scenario, times[-1], player_times,
                                               player_commands)
            ticks = np.rint(grid / dt).astype(int)
            noise = noise + flown_means[np.minimum(ticks, len(flown_means) - 1)]
        elif record.predicted_lag is not None:
            noise = noise + record.predicted_lag.step_means[:steps]
        inside = Ellipsoid(np.zeros(2), record.input_shape).contains(noise, tol=1e-6)
        count += int(np.sum(~np.atleast_1d(inside)))
    return count


def _flown_lag_means(scenario: Scenario, end: float, player_times, player_commands):
    """(K, 2) the step means of the lag the scheduler's model predicts behind
    the commands flown on every step k dt < ``end`` (from the hover at t = 0)."""
    from drake_reach.attitude_lag import predict_lag
    from drake_reach.settings import lag_model, planning_model

    dt = scenario.dt
    grid = dt * np.arange(max(1, int(math.floor(end / dt + 1e-6))))
    commands = held_values(grid, dt, player_times, player_commands)
    return predict_lag(planning_model(scenario), dt, np.zeros((0, 2)), commands,
                       lag_model(scenario)).step_means


def _unfinished_outcome(scenario: Scenario, mode: str, final_position, goal_reached: bool,
                        mission_time: float) -> tuple[str, str]:
    """The outcome of a flight the scheduler did not end: open loop, or the limit."""
    distance = float(np.linalg.norm(final_position - scenario.mission.goals[-1]))
    if mode == "open-loop":
        if goal_reached:
            return "goal", (f"the open-loop plan ended {distance:.3f} m from the final "
                            f"goal (lambda_g = {scenario.mission.goal_tolerance:g} m)")
        return "time_limit", (f"the open-loop plan ended {distance:.3f} m from the final "
                              f"goal, beyond lambda_g = {scenario.mission.goal_tolerance:g} m")
    return "time_limit", (f"the time limit of {mission_time:.1f} s was reached "
                          f"{distance:.2f} m from the final goal")


def uncertified_time(records, mission_time: float) -> float:
    """Seconds of [0, mission_time] at which the plan in force was not certified.

    Each flown plan is in force from its t_{s+1} until the next flown plan starts
    (or the mission ends), and its tube certifies Lemma 1 on [t_{s+1},
    ``certified_until``]; the time in force past that end is uncertified. (An
    older tube that would still cover the time does not count: its inputs are no
    longer the ones flown.)
    """
    flown = [(r.plan_start_time, r.certified_until) for r in flown_plans(records)]
    covered = 0.0
    for i, (start, certified) in enumerate(flown):
        in_force_until = flown[i + 1][0] if i + 1 < len(flown) else mission_time
        if certified is not None:
            covered += max(0.0, min(certified, in_force_until, mission_time) - start)
    # Sums of many intervals leave round-off of order 1e-14 s.
    uncovered = mission_time - covered
    return uncovered if uncovered > 1e-9 else 0.0


def certified_windows(records):
    """(record, start, end) for every flown tube: the interval on which its plan is
    in force and its tube certifies Lemma 1 (the checks' plans and the stops they
    handed over to, ``records.flown_plans``)."""
    flown = flown_plans(records)
    windows = []
    for i, record in enumerate(flown):
        tube = record.tube
        if tube is None:
            continue
        end = record.certified_until
        if end is None:
            end = record.next_time
        if i + 1 < len(flown):
            end = min(end, flown[i + 1].plan_start_time)
        windows.append((record, tube.times[0], min(end, tube.times[-1])))
    return windows


# Directions of the support-function test between samples (every 0.7 degrees).
SUPPORT_DIRECTIONS = np.stack([np.cos(np.linspace(0, 2 * np.pi, 512, endpoint=False)),
                        np.sin(np.linspace(0, 2 * np.pi, 512, endpoint=False))], axis=1)


def sample_escapes(tube, ks, states) -> int:
    """States outside their reach set ``tube[k]``: ``Ellipsoid.contains`` (default
    tolerance) for all samples at once, with one batched eigendecomposition."""
    from drake_reach.ellipsoid import RANK_TOLERANCE

    values, vectors = np.linalg.eigh(tube.shapes[ks])
    values = np.maximum(values, 0.0)
    values[values <= RANK_TOLERANCE * np.maximum(values[:, -1:], 0.0)] = 0.0
    offsets = np.einsum("ki,kij->kj", states - tube.centers[ks], vectors)
    zero = values == 0.0
    normalized = np.sum(np.where(zero, 0.0, offsets**2 / np.where(zero, 1.0, values)), axis=1)
    off_range = np.sqrt(np.sum(np.where(zero, offsets, 0.0)**2, axis=1))
    tol = 1e-9
    inside = (normalized <= 1.0 + tol) & (
        off_range <= tol * np.maximum(1.0, np.sqrt(values[:, -1])))
    return int(np.sum(~inside))


def _position_form(shapes, offsets) -> np.ndarray:
    """``d^T X^{-1} d`` for (N, 2, 2) shapes X and (N, 2) offsets d, by the 2x2
    inverse's closed form; inf where X is not safely positive definite (those
    points get the full test)."""
    a, b, c = shapes[:, 0, 0], 0.5 * (shapes[:, 0, 1] + shapes[:, 1, 0]), shapes[:, 1, 1]
    determinant = a * c - b * b
    safe = (a > 0.0) & (determinant > 1e-6 * a * c)
    x, y = offsets[:, 0], offsets[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        form = (c * x * x - 2.0 * b * x * y + a * y * y) / determinant
    return np.where(safe, form, np.inf)


def between_sample_escapes(tube, steps, positions) -> int:
    """Positions logged between tube samples (``steps`` = fractional sample
    indices) outside the set the tube promises there (reach_tube module doc):
    ``(1 - s) E_k^p (+) s E_{k+1}^p (+) B(0, delta_k)``. A point is outside when
    some direction l has ``l . p`` above the set's support function
    ``l . c_s + (1 - s) h_k(l) + s h_{k+1}(l) + delta_k``; 512 directions are
    tried, so a point found outside is outside."""
    k = np.minimum(np.floor(steps).astype(int), len(tube) - 2)
    fraction = (steps - k)[:, None]
    centers = (1 - fraction) * tube.centers[k, :2] + fraction * tube.centers[k + 1, :2]

    # Most points lie inside both E_k^p and E_{k+1}^p (about their centre c_s):
    # then p - c_s = (1 - s) a + s b with a = b = p - c_s, so p is in the set
    # and no direction can show otherwise; the margin dwarfs the round-off of
    # either test. Only the other points are tried along the 512 directions
    # below, which gives the count the test of every point gives.
    offsets = positions - centers
    inside = ((_position_form(tube.shapes[k, :2, :2], offsets) <= 1.0 - 1e-6)
              & (_position_form(tube.shapes[k + 1, :2, :2], offsets) <= 1.0 - 1e-6))
    if np.all(inside):
        return 0
    keep = ~inside
    k, fraction, centers, positions = k[keep], fraction[keep], centers[keep], positions[keep]

    # sqrt(l^T X l) for every tube sample used and direction, once per sample
    # (several points share each step).
    used, where = np.unique(np.concatenate([k, k + 1]), return_inverse=True)
    support = np.sqrt(np.maximum(np.einsum("di,kij,dj->kd", SUPPORT_DIRECTIONS,
                                           tube.shapes[used, :2, :2], SUPPORT_DIRECTIONS), 0.0))
    start, end = where[:len(k)], where[len(k):]
    bound = ((1 - fraction) * support[start] + fraction * support[end]
             + tube.interpolation_error[k][:, None])
    reach = (positions - centers) @ SUPPORT_DIRECTIONS.T
    return int(np.sum(np.any(reach > bound + 1e-9, axis=1)))


def tube_escapes(records, times, planar) -> tuple[int, int]:
    """Counts logged states outside the tube set promised for their time.

    Each tube is promised on its certified window (``certified_windows``: from
    t_{s+1} to the end of its certified interval, while its plan is in force).
    ``times``/``planar`` are the points to test (``evaluate_flight`` passes its
    ``evaluation_points``): those on the tube's time grid (the controller ticks)
    are tested for membership of the whole state in the matching reach set; those
    between ticks for the position against the between-sample bound that t_c
    relies on.
    """
    escapes = checked = 0
    for record, start, end in certified_windows(records):
        tube = record.tube
        mask = (times >= start - 1e-9) & (times <= end + 1e-9)
        if not np.any(mask):
            continue
        steps = (times[mask] - start) / tube.dt
        on_grid = np.abs(steps - np.round(steps)) < 1e-6
        if np.any(on_grid):
            checked += int(on_grid.sum())
            escapes += sample_escapes(tube, np.round(steps[on_grid]).astype(int),
                                       planar[mask][on_grid])
        between = ~on_grid & (steps < len(tube) - 1)
        if np.any(between):
            checked += int(between.sum())
            escapes += between_sample_escapes(tube, steps[between],
                                               planar[mask][between][:, :2])
    return escapes, checked


def excursions(over: np.ndarray) -> int:
    """The number of maximal runs of True in ``over``."""
    over = np.asarray(over, dtype=bool)
    if over.size == 0:
        return 0
    return int(over[0]) + int(np.count_nonzero(over[1:] & ~over[:-1]))


def check_schedule(records, mode: str, dt: float) -> np.ndarray:
    """``SelfTriggeredScheduler.check_schedule`` rebuilt from records alone (for
    callers of ``evaluate_flight`` without the scheduler's context): times within
    2 us of the controller grid are put on it."""
    def snap(time):
        if not math.isfinite(time):
            return time
        steps = round(time / dt)
        return steps * dt if abs(time - steps * dt) < 2e-6 else time

    rows, forced = [], 0
    for count, record in enumerate(records, start=1):
        forced += bool(record.forced)
        rows.append((snap(record.measurement_time), snap(record.next_time),
                     *decision_times(record), check_reason_code(record, mode), count,
                     forced))
    return np.array(rows, dtype=float).reshape(-1, 7)


def _schedule_fields(schedule: np.ndarray, over: np.ndarray) -> dict:
    """MissionResult's per-check schedule fields and the liveness excursion count."""
    # Columns: check time, then the SCHEDULE_* layout.
    next_reasons = tuple(REASON_NAMES.get(int(code), f"code {int(code)}")
                         for code in schedule[:, 1 + SCHEDULE_REASON])
    return dict(
        check_reasons=check_reasons(next_reasons), next_check_reasons=next_reasons,
        check_collision_times=schedule[:, 2].copy(),
        check_deviation_times=schedule[:, 3].copy(),
        next_check_times=schedule[:, 1].copy(),
        liveness_violations=excursions(over))
