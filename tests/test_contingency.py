"""The certified stop of every plan (drake_reach.contingency): what an aborted
mission flies, and the checks near a goal."""

import numpy as np
import pytest

import drake_reach
from drake_reach.contingency import certified_to_rest
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.goal_caps import cap_at_goal_arrival, cap_for_confirmation
from drake_reach.reach_tube import reach_tube
from drake_reach.settings import policy_settings

from helpers import boundary, lagged_flight

DISC = (2.2, 0.42, 0.25)


def disc_leg():
    """A 4 m leg past a disc beside the path, with every check after the first
    over its compute budget (t_r = 0.05 s, 0.03 s over): the second check misses
    its deadline, its retry too, and the mission is aborted at speed beside the disc."""
    return drake_reach.load_scenario("square").replace(
        mission={"start": [0.0, 0.0], "goals": [[4.0, 0.0]]}, obstacles=[list(DISC)],
        schedule={"compute_time": 0.05}, faults={"compute_overrun": 0.03})


@pytest.mark.slow
def test_an_abort_at_speed_beside_a_disc_stops_short_of_it():
    scenario = disc_leg()
    result = drake_reach.simulate(scenario, "safety-liveness", 0)
    assert result.outcome == "aborted" and "deadline" in result.outcome_reason
    assert "to a stop planned at" in result.outcome_reason
    assert "certified clear" in result.outcome_reason
    clearance = float(result.outcome_reason.split("with clearance ")[1].split(" m")[0])
    assert clearance > 0 and clearance >= result.min_clearance - 1e-3
    stops = [stop for record in result.records for stop in record.stops]
    assert stops and all(stop.contingency for stop in stops)
    last = stops[-1]
    speed = np.linalg.norm(result.states[:, 6:8], axis=1)
    branch = np.searchsorted(result.times, last.plan_start_time)
    assert speed[branch] > 0.4                       # it was flying, not hovering
    assert speed[-1] < 0.05                          # and it ends at rest
    assert result.mission_time == pytest.approx(last.tube.times[-1])
    # No collision along the stop, every second of it certified, the tube held.
    distance = (np.linalg.norm(result.states[branch:, :2] - DISC[:2], axis=1)
                - DISC[2] - scenario.vehicle.radius)
    assert distance.min() > 0.0 and not result.collided
    assert result.uncertified_time == 0.0 and result.tube_escapes == 0
    assert certified_to_rest(last)


def test_every_plan_carries_a_stop_in_the_players_segments():
    policy = drake_reach.SelfTriggeredPolicy("line", "safety-liveness")
    state = policy.advance(policy.initial_state(), 0.0, np.zeros(4))
    stop = state.contingency
    assert stop is not None and stop.contingency and not state.contingency_used
    assert stop.plan_start_time == state.next_plan_start          # branches at t_{s+1}
    assert stop.tube.times[0] == stop.plan_start_time
    segment = state.segments[-1]
    assert segment.start_time == stop.plan_start_time
    np.testing.assert_array_equal(segment.inputs, stop.plan.inputs)
    # Past the branch, with no new plan, the player flies the stop.
    np.testing.assert_array_equal(state.step.command(stop.plan_start_time + 1e-3),
                                  stop.plan.inputs[0])
    # The stop ends at rest: the nominal speed at its last sample is (near) zero.
    assert np.linalg.norm(stop.plan.states[-1, 2:]) < 1e-2


@pytest.mark.parametrize("seed", range(2))
def test_the_stops_tube_holds_the_flights_that_keep_the_bounds(seed):
    # The stop's tube is the plan's tube continued with the stop's inputs: flights
    # of the lagged model through the plan and then the stop, eta_u and the wind on
    # their boundaries (switching inside steps, or held along one direction), stay
    # in it from the branch to rest; without the lag's offsets they leave it.
    settings = policy_settings(drake_reach.load_scenario("square"), "safety-liveness")
    policy = drake_reach.SelfTriggeredPolicy(settings=settings)
    state = policy.advance(policy.initial_state(), 0.0, np.zeros(4))
    record, stop = state.records[-1], state.contingency
    k = policy.grid.tick_of(stop.plan_start_time)
    inputs = np.vstack([record.plan.inputs[:k], stop.plan.inputs])
    u_radius = np.sqrt(stop.input_shape[0, 0])
    wind_radius = np.sqrt(settings.tube.wind_bound.shape[0, 0])
    plain = reach_tube(settings.tube.model, record.initial_set, inputs, settings.dt,
                       stop.input_shape, disturbance=settings.tube.wind_bound).from_step(k)
    rng = np.random.default_rng(seed)
    escapes_without_lag, deepest = 0, 0.0
    for flight in range(8):
        if flight % 2:
            noise = boundary(rng, u_radius, (len(inputs), 4, 2))
            wind = boundary(rng, wind_radius, (len(inputs), 4, 2))
            x0 = record.initial_set.center + 0.01 * boundary(rng, 1.0, 4)
        else:
            aim = boundary(rng, 1.0, 2)
            noise = np.broadcast_to(u_radius * aim, (len(inputs), 4, 2))
            wind = np.broadcast_to(wind_radius * aim, (len(inputs), 4, 2))
            x0 = record.initial_set.center + 0.01 * np.concatenate([aim, aim]) / np.sqrt(2)
        samples, _ = lagged_flight(inputs, np.zeros((0, 2)), x0, noise, wind, 4,
                                   model=settings.tube.model, dt=settings.dt)
        for j, state_j in enumerate(samples[k:]):
            assert stop.tube[j].contains(state_j, tol=1e-9), (flight, j)
            escapes_without_lag += not plain[j].contains(state_j)
            offset = state_j[:2] - stop.tube.centers[j, :2]
            deepest = max(deepest, float(offset @ np.linalg.solve(stop.tube.shapes[j, :2, :2],
                                                                   offset)))
    assert deepest > 0.8 and escapes_without_lag > 0


def test_a_goal_check_comes_no_sooner_than_the_stated_spacing():
    # A plan whose arrival at the final goal is one tick away: the arrival rule
    # would check at the next tick, and at every tick after, while the goal cannot
    # be confirmed; the spacing keeps the checks apart (never later than eq. 6).
    class Trajectory:
        goal_times = [1.0 + 1.0 / 40.0]

    class Plan:
        trajectory = Trajectory()

    dt = 1.0 / 40.0
    assert cap_at_goal_arrival(200, Plan(), 1, 1.0, dt, 1.0) == 1
    assert cap_at_goal_arrival(200, Plan(), 1, 1.0, dt, 1.0, spacing=10) == 10
    assert cap_at_goal_arrival(4, Plan(), 1, 1.0, dt, 1.0, spacing=10) == 4   # eq. 6 first
    tube = reach_tube(drake_reach.LinearModel.double_integrator((0.0, 0.0)),
                      Ellipsoid(np.zeros(4), 0.04**2 * np.eye(4)), np.zeros((40, 2)), dt,
                      0.05**2 * np.eye(2))
    assert cap_for_confirmation(40, tube, 1e-4 * np.eye(4), 0.05) == 1
    assert cap_for_confirmation(40, tube, 1e-4 * np.eye(4), 0.05, spacing=10) == 10


@pytest.mark.slow
def test_a_corridor_in_a_cross_wind_has_no_storm_of_goal_checks():
    # Safety mode, a straight 8 m leg between two rows of posts, a 5 cm/s cross
    # wind: the final approach's checks stay at least the stated spacing apart.
    posts = [[x, y, 0.05] for x in np.arange(1.0, 8.0, 1.0) for y in (-1.0, 1.0)]
    scenario = drake_reach.load_scenario("square").replace(
        mission={"start": [0.0, 0.0], "goals": [[8.0, 0.0]]}, obstacles=posts,
        uncertainty={"wind": [0.0, 0.05], "gust": 0.0})
    spacing = policy_settings(scenario, "safety").timing.goal_check_spacing
    for seed in (0, 1):
        result = drake_reach.simulate(scenario, "safety", seed)
        assert result.outcome == "goal" and not result.collided
        assert result.checks <= 15
        goal_gaps = [gap for gap, why in zip(np.diff(result.check_times),
                                              result.check_reasons[1:]) if why == "goal"]
        assert all(gap >= spacing - 1e-9 for gap in goal_gaps)


def test_an_abort_at_the_first_check_ends_at_once_at_the_start():
    scenario = drake_reach.load_scenario("square")
    obstacle = scenario.obstacles[0]
    # Measured inside the obstacle's disc at t = 0: nothing flies.
    scenario = scenario.replace(mission={"start": obstacle[:2] - [0.0, 0.06],
                                         "goals": [[0.5, 0.5]]})
    policy = drake_reach.SelfTriggeredPolicy(scenario, "safety")
    step = policy.start([*(obstacle[:2] - [0.0, 0.04]), 0.0, 0.0])
    assert step.done and step.outcome == "aborted" and "measured" in step.outcome_reason
    assert step.record.stops == () and policy.state.contingency is None


def _braking(path, position, velocity, start, jerk=1.0, acceleration=2.0, dt=0.025,
             obstacles=np.zeros((0, 3))):
    from drake_reach.braking import braking_trajectory

    return braking_trajectory(path, np.asarray(position, float), np.asarray(velocity, float),
                              start, dt=dt, acceleration_limit=acceleration,
                              jerk_limit=jerk, speed_limit=1.0, obstacles=obstacles,
                              required=obstacles[:, 2])


def _bend():
    # A plan that turns 90 degrees around a post at speed.
    from drake_reach.planning import plan_trajectory

    return plan_trajectory([0.0, 0.0], [0.0, 0.0], [[2.0, 0.0], [2.0, 2.0]],
                           [[2.4, -0.4, 0.2]], max_speed=0.75, clearance=0.1)


@pytest.mark.parametrize("branch", [0.0, 1.0, 2.6, 3.4])
def test_a_stop_brakes_along_the_path_from_its_state_at_the_branch(branch):
    path = _bend()
    stop = _braking(path, [9.0, 9.0], [0.0, 0.0], branch)      # the state is unused
    p, v, a = path.evaluate(np.array([branch]))
    q, w, b = stop.evaluate(np.array([branch]))
    np.testing.assert_allclose(q, p, atol=1e-12)               # no jump in the reference
    np.testing.assert_allclose(w, v, atol=1e-12)
    np.testing.assert_allclose(b, a, atol=0.05)                # C1 Hermite at 25 ms knots
    # It comes to rest on the path's own route: every knot is a point of the path.
    samples = path.evaluate(np.linspace(branch, path.end_time, 4000))[0]
    gaps = np.linalg.norm(stop.knot_positions[:, None] - samples[None], axis=2).min(axis=1)
    assert gaps.max() < 2e-3
    assert not stop.knot_velocities[-1].any()
    ahead = np.linalg.norm(samples - p[0], axis=1).max()
    assert np.linalg.norm(stop.knot_positions[-1] - p[0]) <= ahead + 1e-9
    # Its clearance certificate: the path's route keeps it clear of the post.
    assert stop.clearance_margin == np.inf
    certified = _braking(path, [0, 0], [0, 0], branch,
                         obstacles=np.array([[2.4, -0.4, 0.2]])).clearance_margin
    dense = stop.evaluate(np.linspace(branch, stop.end_time, 5000))[0]
    assert 0.0 < certified <= np.linalg.norm(dense - [2.4, -0.4], axis=1).min() - 0.2


@pytest.mark.parametrize("speed", [0.1, 0.6, 1.5])
def test_a_straight_stop_is_the_jerk_and_acceleration_limited_braking(speed):
    # Without a path the braking is along the velocity, within both limits (the
    # Hermite cubics through the exact braking at the ticks: 1% of interpolation).
    jerk, acceleration = 1.0, 0.8
    stop = _braking(None, [1.0, 2.0], [0.0, speed], 5.0, jerk=jerk,
                    acceleration=acceleration)
    duration = stop.end_time - 5.0
    assert duration == pytest.approx(max(1.875 * speed / acceleration,
                                         np.sqrt(5.774 * speed / jerk)), abs=0.025)
    assert stop.max_acceleration <= 1.01 * acceleration and stop.max_jerk <= 1.01 * jerk
    np.testing.assert_allclose(stop.knot_positions[:, 0], 1.0, atol=1e-12)
    # sigma advances T / 2: the rest point is speed T / 2 ahead.
    assert stop.knot_positions[-1, 1] - 2.0 == pytest.approx(speed * duration / 2, rel=1e-9)
    assert np.all(np.diff(stop.knot_positions[:, 1]) >= 0.0)      # no overshoot


def test_a_stop_past_the_paths_end_rests_at_its_goal():
    path = _bend()
    # sigma advances at least dt (T >= 2 dt): past the end, where the path hovers.
    stop = _braking(path, [0, 0], [0, 0], path.end_time - 0.01)
    np.testing.assert_allclose(stop.knot_positions[-1], path.final_goal, atol=1e-12)
    hover = _braking(path, [0, 0], [0, 0], path.end_time + 1.0)
    assert not hover.knot_velocities.any()
    assert np.abs(hover.knot_positions - path.final_goal).max() <= 1e-12


def test_a_fresh_stop_at_an_early_check_replaces_the_stop_that_would_branch_later():
    # Checks before their t_{s+1} (a plain loop's), the last one aborting (its
    # measurements keep contradicting the tubes). When the stop planned from its
    # measurement is the better one, the vehicle flies it from now on: the stop in
    # force, branching later, is not flown after it.
    from dataclasses import replace

    from drake_reach.policy import SelfTriggeredPolicy

    scenario = drake_reach.load_scenario("line")
    policy = SelfTriggeredPolicy(scenario, "safety-liveness")
    dt = scenario.dt
    x = np.array([*scenario.mission.start, 0.0, 0.0])
    step, k = policy.start(x), 0
    state = policy.state
    for n in range(4):
        while k < 40 + 5 * n:
            u = step.command(k * dt)
            x = np.concatenate([x[:2] + dt * x[2:] + 0.5 * dt**2 * u, x[2:] + dt * u])
            k += 1
        if n == 3:
            # The stop in force, made uncertified, so that the fresh one is better.
            pending = state.contingency
            assert pending.plan_start_time > k * dt
            state = replace(state, contingency=replace(pending,
                                                       certified_until=pending.plan_start_time))
        state = policy.advance(state, k * dt, x + np.array([0.0, 0.15 * (n + 1), 0.0, 0.0]))
        step = state.step
    assert state.outcome == "aborted" and "certified clear" in state.outcome_reason
    fresh = state.records[-1].stops[-1]
    assert fresh.plan_start_time == pytest.approx(k * dt)
    assert all(segment.start_time <= fresh.plan_start_time + 1e-9
               for segment in state.segments)
    for j in range(len(fresh.plan.inputs)):
        np.testing.assert_array_equal(step.command(fresh.plan_start_time + j * dt),
                                      fresh.plan.inputs[j])


@pytest.mark.parametrize("scenario", ["square", "line"])
def test_a_stop_takes_over_from_its_plan_without_a_step_in_the_command(scenario):
    # The retimed path starts with the plan's position, velocity, acceleration and
    # jerk, from the plan's own nominal state at the branch: the stop's first
    # command is the one the plan would have given there (braking barely starts
    # within a tick: sigma' = 1 - 10 (dt / T)^3 at the first one).
    policy = drake_reach.SelfTriggeredPolicy(scenario, "safety-liveness")
    state = policy.advance(policy.initial_state(), 0.0, np.zeros(4))
    stop, record = state.contingency, state.records[-1]
    k = round((stop.plan_start_time - record.plan_start_time) / record.plan.dt)
    assert 0 < k < len(record.plan.inputs)
    np.testing.assert_allclose(stop.plan.states[0], record.plan.states[k], atol=1e-12)
    assert np.linalg.norm(stop.plan.inputs[0] - record.plan.inputs[k]) < 5e-3
    # ... and it then brakes: the reference comes to rest, the nominal vehicle
    # (lagging behind it) within the half second of hover after.
    speeds = np.linalg.norm(stop.plan.states[:, 2:], axis=1)
    assert speeds[0] > 0.1 and speeds[-1] < 0.02
    assert not stop.plan.planned_velocities[-1].any()
