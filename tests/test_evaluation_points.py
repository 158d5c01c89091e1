"""Where a flight is evaluated (``drake_reach.evaluation_points``): the points
between the logged steps, the one collision decision, moving obstacles along
their true paths, and flights that end at their first check."""

import json
import math

import numpy as np
import pytest

from drake_reach.evaluation_points import (evaluation_points, flight_clearance,
                                           points_per_tick)

DT = 1.0 / 40.0


def _states(times, positions, velocities):
    states = np.zeros((len(times), 12))
    states[:, [0, 1]] = positions
    states[:, [6, 7]] = velocities
    return states


def _cubic(t):
    # A cubic path and its derivatives: the interpolant reproduces it exactly.
    c = np.array([[0.1, -0.2], [0.7, 0.3], [-0.4, 0.9], [0.25, -0.5]])
    position = c[0] + np.outer(t, c[1]) + np.outer(t**2, c[2]) + np.outer(t**3, c[3])
    velocity = c[1] + np.outer(2 * t, c[2]) + np.outer(3 * t**2, c[3])
    return position, velocity


def test_points_between_logged_steps_reproduce_a_cubic_path():
    # Steps of uneven length, one per tick or less (as RK5 with max step dt takes).
    times = np.array([0.0, DT, 2 * DT, 2.5 * DT, 3 * DT, 7 * DT])
    points = evaluation_points(times, _states(times, *_cubic(times)), DT)
    # The ticks and the points between them (2.5 dt is one of those), nothing twice.
    assert points_per_tick(DT) == 8
    assert len(points.times) == 7 * points_per_tick(DT) + 1
    assert np.all(np.diff(points.times) > 0)
    assert points.logged.sum() == len(times)
    position, velocity = _cubic(points.times)
    np.testing.assert_allclose(points.planar[:, :2], position, atol=1e-12)
    np.testing.assert_allclose(points.planar[:, 2:], velocity, atol=1e-12)
    # The logged values are kept exactly at the logged steps.
    assert np.array_equal(points.planar[points.logged][:, :2], _cubic(times)[0])


def test_points_between_steps_follow_the_wind_the_position_moves_with():
    # p' = v + w (eq. 2): the logged velocities are the path's derivative less the
    # wind held over each step (logged at the step's end).
    times = np.array([0.0, DT, 2 * DT])
    position, derivative = _cubic(times)
    wind = np.array([[0.3, -0.2], [0.3, -0.2], [0.3, -0.2]])
    states = _states(times, position, derivative - wind)
    points = evaluation_points(times, states, DT, winds=(times, wind))
    np.testing.assert_allclose(points.planar[:, :2], _cubic(points.times)[0], atol=1e-12)
    np.testing.assert_allclose(points.planar[:, 2:], _cubic(points.times)[1] - wind[0],
                               atol=1e-12)
    # Without the wind the same log gives another path: the wind is read.
    still = evaluation_points(times, states, DT)
    assert np.abs(still.planar[:, :2] - points.planar[:, :2]).max() > 5e-4  # 0.096 h |w_x| = 7.2e-4


def test_points_keep_one_sample_per_time_and_a_single_sample():
    times = np.array([0.0, 0.0, DT])
    states = _states(times, [[5.0, 5.0], [0.0, 0.0], [1.0, 0.0]], [[0, 0], [0, 0], [0, 0]])
    points = evaluation_points(times, states, DT)
    assert points.planar[0, 0] == 0.0   # the last of repeated times
    single = evaluation_points([0.0], _states([0.0], [[1.0, 2.0]], [[0.0, 0.0]]), DT)
    assert len(single.times) == 1 and single.curvature.size == 0
    clearance, resolution = flight_clearance(single, np.array([[1.0, 2.5, 0.1]]), 0.05)
    assert clearance == pytest.approx(0.35) and resolution == 0.0


def _flight_through(center_offset):
    # A parabola that dips toward a disc between two logged samples a tick apart:
    # p(t) = (v t, a t^2 / 2 - a t T / 2), lowest at t = T / 2.
    speed, acceleration = 1.0, 8.0
    times = np.array([0.0, DT])
    positions = np.array([[speed * t, 0.5 * acceleration * t * (t - DT)] for t in times])
    velocities = np.array([[speed, acceleration * (t - 0.5 * DT)] for t in times])
    lowest = -acceleration * DT**2 / 8.0
    disc = np.array([[0.5 * speed * DT, lowest - center_offset, 0.02]])
    return times, _states(times, positions, velocities), disc, lowest


@pytest.mark.parametrize("offset", [0.019, 0.0205, 0.03])
def test_clearance_brackets_the_true_minimum_between_samples(offset):
    times, states, disc, _ = _flight_through(offset)
    points = evaluation_points(times, states, DT)
    clearance, resolution = flight_clearance(points, disc, 0.0)
    fine = np.linspace(0.0, DT, 20001)
    true_positions = np.stack([fine, 4.0 * fine * (fine - DT)], axis=1)
    true = float((np.linalg.norm(true_positions - disc[0, :2], axis=1) - 0.02).min())
    assert clearance <= true <= clearance + resolution + 1e-12
    assert resolution < 1e-5
    assert (clearance <= 0.0) == (true <= 0.0)


def test_a_dip_into_an_obstacle_between_logged_samples_is_a_collision():
    # Both logged samples are 1.7 mm clear; the path dips 0.5 mm into the disc
    # between them. Reading the logged steps alone (the old audit) says no.
    times, states, disc, lowest = _flight_through(0.0195)
    at_steps = np.linalg.norm(states[:, :2] - disc[0, :2], axis=1).min() - 0.02
    assert at_steps > 0.0015
    clearance, _ = flight_clearance(evaluation_points(times, states, DT), disc, 0.0)
    assert clearance < 0.0


def test_a_moving_obstacle_counts_where_it_is_not_where_it_started():
    points = evaluation_points([0.0, 1.0], _states([0.0, 1.0], [[0.0, 0.0], [1.0, 0.0]],
                                                   [[1.0, 0.0], [1.0, 0.0]]), 0.5)
    # The obstacle starts on the vehicle's path at x = 0.5 and leaves it at 10 m/s:
    # closest at t = 1/202 s, sqrt(0.495^2 + 0.0495^2) - 0.15 = 0.347 m apart.
    track = np.stack([np.full(len(points.times), 0.5), 10.0 * points.times],
                     axis=1)[:, None, :]
    clearance, _ = flight_clearance(points, np.zeros((0, 3)), 0.05, (track, np.array([0.1])))
    assert clearance == pytest.approx(math.hypot(0.495, 0.0495) - 0.15, abs=1e-3)
    still = np.broadcast_to([0.5, 0.0], track.shape)
    assert flight_clearance(points, np.zeros((0, 3)), 0.05, (still, np.array([0.1])))[0] < 0


WALKER = """
name = "walker_leaves"
[vehicle]
radius = 0.05
[mission]
start = [0.0, 0.0]
goals = [[6.0, 0.0]]
altitude = 1.0
max_speed = 1.0
goal_tolerance = 0.3
clearance = 0.15
[[obstacles]]
position = [3.0, -0.2]
radius = 0.3
velocity = [0.0, -1.5]
velocity_bound = 0.1
[uncertainty]
sensor = 1e-4
input = 0.0225
wind = [0.01, 0.01]
drag = [0.1, 0.1]
[schedule]
horizon = 4.0
reach_sets = 40
deviation = 0.5
compute_time = 0.0
"""


def test_a_flight_across_where_a_walker_was_at_t0_is_no_collision(tmp_path):
    from drake_reach.mission import simulate

    path = tmp_path / "walker.toml"
    path.write_text(WALKER)
    result = simulate(str(path), "open-loop", 0)
    # The vehicle crosses x = 3 (where the walker stood at t = 0) about 3 s later,
    # when the walker is more than 4 m away.
    crossing = np.argmin(np.abs(result.states[:, 0] - 3.0))
    assert abs(result.states[crossing, 1]) < 0.1 and result.times[crossing] > 2.0
    assert not result.collided and result.min_clearance > 1.0
    assert "hit an obstacle" not in result.outcome_reason


def _abort_at_first_check(scenario_obstacles):
    from drake_reach.mission import simulate
    from drake_reach.scenario import load_scenario
    from drake_reach.settings import policy_settings, replace_setting

    import dataclasses
    square = load_scenario("square")
    scenario = dataclasses.replace(square, obstacles=np.asarray(scenario_obstacles,
                                                                dtype=float).reshape(-1, 3))
    # The scheduler's obstacles hold the start: its first check is a measured
    # collision, the mission ends at t = 0 before anything is logged.
    settings = replace_setting(policy_settings(square, "safety-liveness"), "task.obstacles",
                               np.array([[0.0, 0.0, 0.2]]))
    return simulate(scenario, "safety-liveness", 0, settings=settings)


@pytest.mark.parametrize("obstacles", [[], [[2.1, 1.0, 0.0]]])
def test_a_flight_that_ends_at_its_first_check_is_evaluated(obstacles, tmp_path):
    from drake_reach.diagnostics import flight_diagnostics

    result = _abort_at_first_check(obstacles)
    assert result.outcome == "aborted" and result.checks == 1
    assert result.mission_time == 0.0 and len(result.times) == 1
    assert result.tube_samples_checked == 0 and result.tube_escapes == 0
    assert result.uncertified_time == 0.0 and result.max_drift == 0.0
    assert (result.min_clearance == math.inf) == (not obstacles)
    assert not result.collided
    json.dumps(result.summary(), allow_nan=True)
    flight_diagnostics(result)
    result.plot(tmp_path / "flight.png")
    assert (tmp_path / "flight.png").stat().st_size > 0


def test_a_square_flight_checks_more_points_between_samples_than_its_steps():
    from drake_reach.mission import simulate

    result = simulate("square", "safety-liveness", 0)
    assert result.tube_escapes == 0
    # About one logged step per tick; the audit reads 8 points per tick (the
    # RK3 flights' logs gave about 3,000 on this flight).
    assert len(result.times) < 1.5 * result.mission_time / DT
    assert result.tube_samples_checked > 4000


def test_held_values_read_each_steps_command_from_logs_at_the_ticks_or_between():
    # A zero-order hold logged as Drake's per-step loggers log it: a sample at a
    # tick holds the value from before that tick's update. With integrator steps
    # of one tick there is no sample inside a step, and a mid-step read would
    # average two commands.
    from drake_reach.evaluation import held_values

    dt = 0.025
    held = np.array([[0.0, 1.0], [2.0, -1.0], [5.0, 3.0], [-4.0, 0.5]])
    grid = dt * np.arange(len(held))
    for per_step in (1, 3):
        times = dt * np.arange(len(held) * per_step + 1) / per_step
        step = np.maximum(np.ceil(times / dt - 1e-9).astype(int) - 1, 0)
        np.testing.assert_array_equal(held_values(grid, dt, times, held[step]), held)
