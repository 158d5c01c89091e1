"""The measured set carried over t_r (drake_reach.measured_set): Lemma 1 for the
set a plan starts from when the sensor is read t_r before it."""

import numpy as np
import pytest

import drake_reach
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.measured_set import carried_set
from drake_reach.reach_tube import propagate_set
from drake_reach.settings import policy_settings

from helpers import boundary, lagged_flight

SUBSTEPS = 4


def first_interval(compute_time=0.5):
    """The square's first check with t_r = ``compute_time``: (settings, policy, the
    state after it, the record of its plan)."""
    scenario = drake_reach.load_scenario("square").replace(
        schedule={"compute_time": compute_time})
    settings = policy_settings(scenario, "safety-liveness")
    policy = drake_reach.SelfTriggeredPolicy(settings=settings)
    state = policy.advance(policy.initial_state(), 0.0, np.zeros(4))
    return settings, policy, state, state.records[-1]


def set_ignoring_the_lag(settings, record, measured, steps, inputs):
    """The same carrying with the plan's U but the lag left out of the centre."""
    sets = measured
    for k in range(steps):
        sets = propagate_set(settings.tube.model, sets, inputs[k], settings.dt,
                             record.input_shape, disturbance=settings.tube.wind_bound)
    return sets


@pytest.mark.parametrize("seed", range(3))
def test_the_carried_set_holds_every_flight_that_keeps_the_bounds(seed):
    # The lagged model flown exactly with eta_u on the boundary of the plan's U and
    # the wind on the boundary of its bound (switching inside steps, or held along
    # one direction), the sensor's error on the boundary of N_x: the true state at
    # t_{s+1} is in the set carried from the measurement at t_{s+1} - t_r.
    settings, policy, state, record = first_interval()
    dt, grid = settings.dt, policy.grid
    measure_tick = grid.tick_of(state.next_measurement_time)
    start_tick = state.next_plan_tick
    assert start_tick - measure_tick == 20 and record.predicted_lag is not None
    inputs = record.plan.inputs[:start_tick]
    u_radius = np.sqrt(record.input_shape[0, 0])
    wind_radius = np.sqrt(settings.tube.wind_bound.shape[0, 0])
    sensor_radius = np.sqrt(settings.tube.sensor_shape[0, 0])
    rng = np.random.default_rng(seed)
    deepest, escapes_without_lag = 0.0, 0
    for flight in range(16):
        if flight % 2:
            noise = boundary(rng, u_radius, (start_tick, SUBSTEPS, 2))
            wind = boundary(rng, wind_radius, (start_tick, SUBSTEPS, 2))
            error = boundary(rng, sensor_radius, 4)
        else:
            aim = boundary(rng, 1.0, 2)
            noise = np.broadcast_to(u_radius * aim, (start_tick, SUBSTEPS, 2))
            wind = np.broadcast_to(wind_radius * aim, (start_tick, SUBSTEPS, 2))
            # The sensor's error that moves the position most along aim over t_r:
            # position and velocity errors in the ratio 1 : t_r.
            error = -sensor_radius * np.concatenate([aim, 0.5 * aim]) / np.sqrt(1.25)
        samples, _ = lagged_flight(inputs, np.zeros((0, 2)), np.zeros(4), noise, wind,
                                   SUBSTEPS)
        measured = Ellipsoid(samples[measure_tick] + error, settings.tube.sensor_shape)
        carried = carried_set(settings, grid, state, measured, grid.time(measure_tick),
                              grid.time(start_tick))
        truth = samples[start_tick]
        assert carried.contains(truth, tol=1e-9), flight
        offset = truth[:2] - carried.center[:2]
        deepest = max(deepest, float(offset @ np.linalg.solve(carried.shape[:2, :2], offset)))
        plain = set_ignoring_the_lag(settings, record, measured, start_tick - measure_tick,
                                     inputs[measure_tick:])
        escapes_without_lag += not plain.contains(truth)
    # The worst cases reach the set's boundary, and the same U without the lag's
    # offsets does not hold the flights (so this test can fail).
    assert deepest > 0.8
    assert escapes_without_lag > 0


def test_the_carried_set_is_far_smaller_than_the_whole_lag_as_noise():
    # The reading before: the whole certified lag added to U over t_r.
    from drake_reach.lag_certificate import unpredicted_shape

    settings, policy, state, record = first_interval()
    grid = policy.grid
    measure = state.next_measurement_time
    start = grid.time(state.next_plan_tick)
    y = record.plan.states[grid.tick_of(measure)]
    measured = Ellipsoid(y, settings.tube.sensor_shape)
    carried = carried_set(settings, grid, state, measured, measure, start)
    whole = measured
    for k in range(state.next_plan_tick - grid.tick_of(measure)):
        whole = propagate_set(settings.tube.model, whole, record.plan.inputs[k], settings.dt,
                              unpredicted_shape(record), disturbance=settings.tube.wind_bound)
    radius = lambda e: float(np.sqrt(np.linalg.eigvalsh(e.shape[:2, :2])[-1]))
    assert radius(carried) < 0.7 * radius(whole)


@pytest.mark.slow
def test_a_long_compute_time_flies_the_square_certified():
    # t_r = 0.5 s: with the whole lag as noise over t_r the carried sets grew to
    # 8.5 cm and 0.21-0.39 m/s near the obstacle at (2.1, 1.0), no step of the next
    # tube was certifiable and 3 of 6 seeds aborted; following the lag they stay
    # near 3.5 cm.
    scenario = drake_reach.load_scenario("square").replace(schedule={"compute_time": 0.5})
    for seed in (0, 2, 4):
        result = drake_reach.simulate(scenario, "safety-liveness", seed)
        assert result.outcome == "goal", (seed, result.outcome_reason)
        assert result.uncertified_time == 0.0 and result.tube_escapes == 0
        assert result.forced_checks == 0
