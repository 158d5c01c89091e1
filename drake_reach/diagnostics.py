"""What a flown mission's log says beyond its summary: how deep inside its reach
sets the vehicle stayed, the eta_u it really had, and what the replans cost.

``flight_diagnostics(result)`` joins the dicts below; the batch layer
(``drake_reach.experiments``) adds them to every flight's record:

- ``distance_flown``: the true path's length and the checks per metre flown;
- ``tube_margins``: the normalized radius rho of the true state in its reach set
  at the tube samples of the certified intervals (rho <= 1 is inside);
- ``realized_input_noise``: the step mean of eta_u from the log against the U of
  the tube in force (eq. 3);
- ``replan_delays``: how much the replans moved the arrival at the final goal.

Pure numpy over a ``MissionResult`` (no systems framework).
"""

from __future__ import annotations

import math

import numpy as np

# Ellipsoid.contains's default relative tolerance.
_INSIDE_TOLERANCE = 1e-9

#: Tube samples at least this long after their tube's start are "late" in
#: ``tube_margins``: the first samples sit in E(y, N_x) widened by a few steps, so
#: their rho is the sensor noise's draw, near 1 by chance; later ones show how much
#: room the propagated tube left.
LATE_SAMPLE_TIME = 0.5

#: A replan that moves the arrival at the final goal later by more than this (s)
#: counts as late in ``replan_delays``.
LATE_REPLAN_DELAY = 1.0

#: A late replan measured within this distance (m) of the goal its plan must pass
#: next (a corner of the square, or the final goal) counts as "near a goal".
NEAR_GOAL_DISTANCE = 0.5


def flight_diagnostics(result) -> dict:
    """``distance_flown``, ``tube_margins``, ``realized_input_noise`` and
    ``replan_delays`` of one ``MissionResult``, in one dict."""
    return {**distance_flown(result), **tube_margins(result),
            **realized_input_noise(result), **replan_delays(result)}


def distance_flown(result) -> dict:
    """The length of the true horizontal path, and the checks per metre of it.

    Checks per metre is the energy reading of a schedule: each check costs a
    measurement, a replan and a tube, and a longer mission needs more of them.

    Returns:
        A dict with ``distance_flown_m`` (sum of |p(t_{i+1}) - p(t_i)| over the
        logged states) and ``checks_per_metre`` (``checks`` over it; NaN when the
        vehicle did not move).
    """
    positions = np.asarray(result.states)[:, :2]
    distance = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
    return {"distance_flown_m": distance,
            "checks_per_metre": result.checks / distance if distance > 0 else math.nan}


def tube_margins(result) -> dict:
    """How deep inside (or how far outside) its reach sets a flight stayed.

    For every tube sample on the tick grid of its certified window
    (``mission._certified_windows``: the samples ``MissionResult.tube_escapes``
    tests at the ticks; that count, of states outside
    their set, is the flight's own and is not recomputed here), the normalized radius
    ``rho = sqrt((x - c)^T Q^+ (x - c))`` of the true state x in its set E(c, Q):
    ``rho <= 1`` is inside. Also for the position alone in R_p, which is what
    t_c (eq. 4) relies on.

    Returns:
        A dict with ``worst_state_ratio`` and ``worst_position_ratio`` (max rho;
        0 without tubes), ``worst_late_state_ratio`` (max rho over the samples at
        least ``LATE_SAMPLE_TIME`` after their tube's start; 0 without any),
        ``position_escapes`` (samples whose position left R_p: rho_p > 1), and ``worst_state_time_after_plan`` /
        ``worst_state_check_time`` (when the worst rho happened, in s after its
        tube's start, and that tube's check).
    """
    planar = result.states[:, [0, 1, 6, 7]]
    times = result.times
    worst_state = worst_position = worst_late = 0.0
    position_escapes = 0
    worst_after = worst_check = None
    from drake_reach.evaluation import certified_windows as _certified_windows

    for record, start, end in _certified_windows(result.records):
        tube = record.tube
        mask = (times >= start - 1e-9) & (times <= end + 1e-9)
        steps = (times[mask] - start) / tube.dt
        on_grid = np.abs(steps - np.round(steps)) < 1e-6
        if not np.any(on_grid):
            continue
        k = np.round(steps[on_grid]).astype(int)
        k, first = np.unique(k, return_index=True)
        states = planar[mask][on_grid][first]
        offsets = states - tube.centers[k]
        inverse = np.linalg.pinv(tube.shapes[k], hermitian=True)
        state_ratio = np.sqrt(np.maximum(np.einsum("ki,kij,kj->k", offsets, inverse,
                                                   offsets), 0.0))
        position_inverse = np.linalg.pinv(tube.shapes[k][:, :2, :2], hermitian=True)
        position_ratio = np.sqrt(np.maximum(np.einsum(
            "ki,kij,kj->k", offsets[:, :2], position_inverse, offsets[:, :2]), 0.0))
        # Ellipsoid.contains's test (default tolerance) on the position set R_p.
        position_escapes += int(np.sum(position_ratio**2 > 1.0 + _INSIDE_TOLERANCE))
        worst_position = max(worst_position, float(position_ratio.max()))
        late = k * tube.dt >= LATE_SAMPLE_TIME - 1e-9
        if np.any(late):
            worst_late = max(worst_late, float(state_ratio[late].max()))
        i = int(np.argmax(state_ratio))
        if state_ratio[i] > worst_state:
            worst_state = float(state_ratio[i])
            worst_after = float(tube.times[k[i]] - start)
            worst_check = float(record.measurement_time)
    return {"worst_state_ratio": worst_state, "worst_position_ratio": worst_position,
            "worst_late_state_ratio": worst_late, "position_escapes": position_escapes,
            "worst_state_time_after_plan": worst_after,
            "worst_state_check_time": worst_check}


def _plan_input_diagnostics(records, scenario_shape) -> dict:
    """The per-plan part of ``realized_input_noise``: plans whose tube used a U
    larger than the scenario's, the largest U radii and the largest certified lag."""
    scenario_radius = float(np.sqrt(np.linalg.eigvalsh(scenario_shape)[-1]))
    # lambda_max of each tube's U (plans without one fly the scenario's).
    tube_largest = [float(np.linalg.eigvalsh(np.asarray(r.input_shape))[-1])
                    for r in records if r.input_shape is not None]
    scenario_largest = float(np.linalg.eigvalsh(scenario_shape)[-1])
    lags = [r.lag_bound for r in records if r.lag_bound is not None]
    return {
        "enlarged_input_plans": int(sum(value > scenario_largest * (1 + 1e-12)
                                        for value in tube_largest)),
        "largest_input_radius": float(max(
            [scenario_radius] + [np.sqrt(value) for value in tube_largest])),
        "largest_lag_bound": float(max(lags, default=0.0)),
        "largest_tube_input_radius": float(max(
            (np.sqrt(value) for value in tube_largest), default=math.nan)),
    }


def realized_input_noise(result) -> dict:
    """The eta_u the flight really had, against the tube's bound U (eq. 3).

    The tube assumes ``v' = u + eta_u + k d`` with the player's command u and
    ``eta_u`` in E(0, U). Over each controller step [t_k, t_k + dt] the logged
    velocity gives the mean acceleration, so ``(v(t_k + dt) - v(t_k)) / dt - u_k -
    k d_mean`` is the step mean of eta_u (plus ``k (d(t) - d_mean)``, at most
    drag x gust radius). A step mean outside U means eta_u left U in that step.

    U is the one the tube of the plan in force used (``CheckRecord.input_shape``):
    with the predicted cascade lag (the default) a ball for the injected noise and
    the prediction's margin, and the step mean of the predicted lag is added back
    (the tube's input is ``u - e``: ``evaluation.predicted_lag_means``); with the
    bounded lag the scenario's, or a larger ball when that plan's certified lag
    exceeded the allowance. Steps are also compared with the scenario's U (without
    the prediction: the scenario's U covers the whole lag).

    Returns:
        A dict with ``input_noise_peak`` (max step-mean |eta_u|, m/s^2, with the
        predicted lag added back), ``raw_input_noise_peak`` (the same without it),
        ``input_noise_bound`` (sqrt(lambda_max(U)) of the scenario),
        ``input_noise_over_steps`` (fraction of steps whose mean is outside the U
        of the plan in force: Lemma 1's premise failed there),
        ``input_noise_over_scenario_steps`` (fraction outside the scenario's U),
        ``command_peak`` (max |u|), ``enlarged_input_plans`` (plans whose tube
        used a U larger than the scenario's), ``largest_input_radius``
        (sqrt(lambda_max) of the largest U used; the scenario's without plans),
        ``largest_tube_input_radius`` (the same over the plans' tubes only; NaN
        without plans) and
        ``largest_lag_bound`` (the largest certified lag of a plan, m/s^2; 0 when
        none was certified).
    """
    scenario = result.scenario
    dt = scenario.dt
    times = result.times
    scenario_shape = np.asarray(scenario.uncertainty.input, dtype=float)
    scenario_radius = float(np.sqrt(np.linalg.eigvalsh(scenario_shape)[-1]))
    records = [r for r in getattr(result, "records", ()) if r.plan is not None]
    shapes = [scenario_shape if r.input_shape is None else np.asarray(r.input_shape)
              for r in records]
    plan_diagnostics = _plan_input_diagnostics(records, scenario_shape)
    grid = np.arange(0.0, times[-1] - dt + 1e-9, dt)
    if len(grid) == 0:
        return {"input_noise_peak": 0.0, "raw_input_noise_peak": 0.0,
                "input_noise_over_steps": 0.0,
                "input_noise_over_scenario_steps": 0.0,
                "input_noise_bound": scenario_radius, "command_peak": 0.0,
                **plan_diagnostics}
    drag_acceleration = np.asarray(scenario.uncertainty.drag) * np.asarray(
        scenario.uncertainty.wind)
    from drake_reach.evaluation import predicted_lag_means, step_input_noise

    raw_noise, command = step_input_noise(grid, dt, times, result.states,
                                          result.player_times, result.player_commands,
                                          drag_acceleration)
    noise = raw_noise + predicted_lag_means(records, grid, dt)

    def ratio(inverses):
        return np.sqrt(np.maximum(np.einsum("ki,kij,kj->k", noise, inverses, noise), 0.0))

    scenario_inverse = np.linalg.pinv(scenario_shape, hermitian=True)
    step_inverses = np.broadcast_to(scenario_inverse, (len(grid), 2, 2)).copy()
    if records:
        # The plan in force in step k: the last one started by mid-step.
        starts = np.array([r.plan_start_time for r in records])
        index = np.searchsorted(starts, grid + 0.5 * dt, side="right") - 1
        inverses = np.array([np.linalg.pinv(shape, hermitian=True) for shape in shapes])
        flown = index >= 0
        step_inverses[flown] = inverses[index[flown]]
    return {"input_noise_peak": float(np.linalg.norm(noise, axis=1).max()),
            "raw_input_noise_peak": float(np.linalg.norm(raw_noise, axis=1).max()),
            "input_noise_bound": scenario_radius,
            "input_noise_over_steps": float(np.mean(ratio(step_inverses) > 1.0)),
            "input_noise_over_scenario_steps": float(np.mean(np.sqrt(np.maximum(np.einsum(
                "ki,ij,kj->k", raw_noise, scenario_inverse, raw_noise), 0.0)) > 1.0)),
            "command_peak": float(np.linalg.norm(command, axis=1).max()),
            **plan_diagnostics}


def replan_delays(result) -> dict:
    """How much the replans postponed the arrival at the final goal.

    Each plan arrives at the final goal at ``plan.trajectory.end_time``. A replan
    that must take up a deviation with bounded jerk close to a goal it has to hit
    (within lambda_g) turns slowly or overshoots and comes back, which moves the
    arrival later (docs/planning.md, "Known cost").

    Returns:
        A dict with ``first_arrival_s`` (the first plan's arrival; NaN without
        plans), ``final_arrival_s`` (the last plan's), ``late_replans`` (replans
        that moved the arrival more than ``LATE_REPLAN_DELAY`` later),
        ``late_replans_near_goal`` (those measured within ``NEAR_GOAL_DISTANCE``
        of the goal their plan passes next), and ``late_replan_delay_s`` /
        ``late_replan_delay_near_goal_s`` (the arrival time they added).
    """
    plans = [r for r in getattr(result, "records", ()) if r.plan is not None]
    if not plans:
        return {"first_arrival_s": math.nan, "final_arrival_s": math.nan,
                "late_replans": 0, "late_replans_near_goal": 0,
                "late_replan_delay_s": 0.0, "late_replan_delay_near_goal_s": 0.0}
    arrivals = np.array([float(r.plan.trajectory.end_time) for r in plans])
    delays = np.diff(arrivals)
    distances = np.array([float(np.linalg.norm(np.asarray(r.plan.trajectory.goals)[0]
                                               - r.measurement[:2])) for r in plans[1:]])
    late = delays > LATE_REPLAN_DELAY
    near = late & (distances <= NEAR_GOAL_DISTANCE)
    return {"first_arrival_s": float(arrivals[0]), "final_arrival_s": float(arrivals[-1]),
            "late_replans": int(late.sum()), "late_replans_near_goal": int(near.sum()),
            "late_replan_delay_s": float(delays[late].sum()),
            "late_replan_delay_near_goal_s": float(delays[near].sum())}
