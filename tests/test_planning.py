"""Tests of the minimum-acceleration, obstacle-free planner (planning.py)."""

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram, Solve
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from drake_reach.planning import (
    CATCH_UP_DELAY, CATCH_UP_JERK_SCALE, DEFAULT_ACCELERATION_LIMIT, DEFAULT_JERK_LIMIT,
    FALLBACK_LADDER, FULL_CLEARANCE_LADDER,
    NoFeasibleTrajectoryError, PlanAttempt, PlannedTrajectory, as_obstacles, ladder_tiers,
    plan_trajectory, remaining_goals)

# The paper's square (Sec. VI) with the square scenario's vehicle radius and
# clearance, and the experiment (Sec. VII) with a 0.2 m disc on the straight line.
SQUARE = dict(start=(0.0, 0.0), goals=[[2, 0], [2, 2], [0, 2], [0, 0]],
              obstacles=[[0.50, 2.15], [2.10, 1.00]], max_speed=0.75,
              vehicle_radius=0.05, clearance=0.1)
EXPERIMENT = dict(start=(0.4, -1.75), goals=[[0.4, 1.75]], obstacles=[[0.4, 0.0, 0.2]],
                  max_speed=0.5, vehicle_radius=0.05, clearance=0.1)
#: Only the warm rung: the continuation of ``previous`` itself (the default ladder
#: also plans afresh and returns the earlier arrival).
CONTINUE = (PlanAttempt(1.0, 1.0, warm=True),)


def plan(case, velocity=(0.0, 0.0), **overrides):
    arguments = dict(max_speed=case["max_speed"], clearance=case["clearance"],
                     vehicle_radius=case["vehicle_radius"])
    arguments.update(overrides)
    return plan_trajectory(case["start"], velocity, case["goals"], case["obstacles"],
                           **arguments)


def fine_grid(trajectory, step=1e-3, after=1.0):
    return np.arange(trajectory.start_time, trajectory.end_time + after, step)


def distances_minus_required(trajectory, positions):
    discs = trajectory.obstacles
    distance = np.linalg.norm(positions[:, None, :] - discs[None, :, :2], axis=2)
    return distance - trajectory.required_distances[None, :]


@pytest.fixture(scope="module")
def square():
    return plan(SQUARE)


@pytest.fixture(scope="module")
def experiment():
    return plan(EXPERIMENT)


# How the mission plans: from hover, at rest in acceleration (a_0 = 0).
@pytest.fixture(scope="module")
def square_from_hover():
    return plan(SQUARE, start_acceleration=(0.0, 0.0))


@pytest.fixture(scope="module")
def experiment_from_hover():
    return plan(EXPERIMENT, start_acceleration=(0.0, 0.0))


ALL_PLANS = ["square", "experiment", "square_from_hover", "experiment_from_hover"]


def case_of(name):
    return SQUARE if name.startswith("square") else EXPERIMENT


@pytest.mark.parametrize("name", ALL_PLANS)
def test_position_velocity_acceleration_continuous_at_knots(name, request):
    trajectory = request.getfixturevalue(name)
    drake = trajectory.trajectory
    velocity, acceleration = drake.derivative(1), drake.derivative(2)
    # Every knot is C2, the free knots and the last one (where the hover starts at
    # zero acceleration) included.
    for t in trajectory.knot_times[1:]:
        before, after = t - 1e-9, t + 1e-9
        assert np.linalg.norm(drake.value(after) - drake.value(before)) < 1e-8
        assert np.linalg.norm(velocity.value(after) - velocity.value(before)) < 1e-8
        jump = acceleration.value(after) - acceleration.value(before)
        assert np.linalg.norm(jump) < 1e-6
    # The end is at rest in acceleration too: the hover starts without a step.
    _, end_velocity, end_acceleration = trajectory.evaluate([trajectory.end_time - 1e-12])
    assert np.linalg.norm(end_velocity) < 1e-9 and np.linalg.norm(end_acceleration) < 1e-9
    end = trajectory.coefficients[-1]
    duration = trajectory.knot_times[-1] - trajectory.knot_times[-2]
    np.testing.assert_allclose(2.0 * end[2] + 6.0 * end[3] * duration, 0.0, atol=1e-9)
    assert np.count_nonzero(trajectory.free_knots) == (2 if name.endswith("hover") else 1)
    assert trajectory.free_knots[-2] and not trajectory.free_knots[-1]


@pytest.mark.parametrize("name", ["square_from_hover", "experiment_from_hover"])
def test_from_hover_starts_at_zero_acceleration(name, request):
    trajectory = request.getfixturevalue(name)
    np.testing.assert_allclose(trajectory.start_acceleration, 0.0, atol=1e-12)
    _, _, acceleration = trajectory.evaluate([trajectory.start_time])
    assert np.linalg.norm(acceleration) < 1e-12
    # The free-start-acceleration plan does not (the take-off step it replaces).
    legacy = request.getfixturevalue(name.replace("_from_hover", ""))
    assert np.linalg.norm(legacy.start_acceleration) > 0.2


@pytest.mark.parametrize("name", ALL_PLANS)
def test_speed_acceleration_and_jerk_bounds_on_a_fine_grid(name, request):
    trajectory = request.getfixturevalue(name)
    times = fine_grid(trajectory)
    _, velocity, acceleration = trajectory.evaluate(times)
    speed = np.linalg.norm(velocity, axis=1)
    assert trajectory.max_speed <= trajectory.speed_limit
    assert speed.max() <= trajectory.max_speed
    # The time scaling drives the bound close to v_max, not just under it.
    assert speed.max() >= 0.9 * trajectory.speed_limit
    # |p''| is linear per segment: the bound is the exact maximum.
    assert np.linalg.norm(acceleration, axis=1).max() <= trajectory.max_acceleration + 1e-12
    knot_acceleration = np.linalg.norm(trajectory.coefficients[:, 2] * 2.0, axis=1)
    assert knot_acceleration.max() <= trajectory.max_acceleration + 1e-12
    assert trajectory.max_acceleration <= DEFAULT_ACCELERATION_LIMIT
    # The jerk is constant per segment: max_jerk is exact (the 1 ms differences of
    # p'' reach it to rounding) and within the default limit.
    jerk = np.linalg.norm(np.diff(acceleration, axis=0), axis=1) / 1e-3
    assert jerk.max() <= trajectory.max_jerk * (1 + 1e-6)
    assert jerk.max() >= trajectory.max_jerk * (1 - 1e-6)
    assert trajectory.max_jerk <= DEFAULT_JERK_LIMIT


@pytest.mark.parametrize("name", ALL_PLANS)
def test_goals_hit_in_order_then_hover(name, request):
    trajectory = request.getfixturevalue(name)
    case = case_of(name)
    assert np.all(np.diff(trajectory.goal_times) > 0)
    drake = trajectory.trajectory
    for goal, t in zip(case["goals"], trajectory.goal_times):
        np.testing.assert_allclose(drake.value(t).ravel(), goal, atol=1e-12)
    np.testing.assert_array_equal(trajectory.knot_positions[trajectory.goal_knots],
                                  case["goals"])
    assert not np.any(trajectory.free_knots[trajectory.goal_knots])
    assert trajectory.end_time == trajectory.goal_times[-1]
    for t in (trajectory.end_time, trajectory.end_time + 0.3, trajectory.end_time + 100.0):
        np.testing.assert_allclose(drake.value(t).ravel(), case["goals"][-1], atol=1e-12)
        np.testing.assert_allclose(drake.EvalDerivative(t, 1).ravel(), 0.0, atol=1e-12)
        np.testing.assert_allclose(drake.EvalDerivative(t, 2).ravel(), 0.0, atol=1e-12)
        position, velocity, acceleration = trajectory.evaluate([t])
        np.testing.assert_allclose(position[0], case["goals"][-1], atol=1e-12)
        np.testing.assert_allclose(velocity[0], 0.0, atol=1e-12)
        np.testing.assert_allclose(acceleration[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ALL_PLANS)
def test_clearance_on_a_fine_grid(name, request):
    trajectory = request.getfixturevalue(name)
    positions = trajectory.trajectory.vector_values(fine_grid(trajectory)).T
    margins = distances_minus_required(trajectory, positions)
    # The certificate is a true lower bound of the sampled margin, and >= 0.
    assert trajectory.clearance_margin >= 0.0
    assert margins.min() >= trajectory.clearance_margin
    # ... and not a loose one.
    assert margins.min() - trajectory.clearance_margin < 1e-3


def test_experiment_needs_a_detour(experiment):
    # The straight line passes through the disc; the plan goes around it.
    straight = np.linspace([0.4, -1.75], [0.4, 1.75], 101)
    assert distances_minus_required(experiment, straight).min() < -0.3
    assert len(experiment.knot_positions) > 2
    positions = experiment.evaluate(fine_grid(experiment))[0]
    assert np.abs(positions[:, 0] - 0.4).max() > 0.35


def test_square_spline_without_obstacles_bulges_past_them(square):
    # Through the corners the min-acceleration spline bulges outward beyond both
    # obstacles (0.10 and 0.15 m off the edges), which would put them on the inside
    # of the path; with the obstacles the planner keeps them outside.
    free = plan(dict(SQUARE, obstacles=None))
    assert free.clearance_margin == np.inf
    positions = free.evaluate(fine_grid(free))[0]
    assert positions[:, 0].max() > 2.10 + 0.1 and positions[:, 1].max() > 2.15 + 0.1
    positions = square.evaluate(fine_grid(square))[0]
    assert positions[:, 0].max() < 2.10 and positions[:, 1].max() < 2.15


def test_starts_from_measured_position_and_velocity():
    velocity = (0.3, -0.2)
    trajectory = plan(SQUARE, velocity=velocity, start_time=2.5)
    assert trajectory.start_time == 2.5
    np.testing.assert_allclose(trajectory.trajectory.value(2.5).ravel(), SQUARE["start"],
                               atol=1e-15)
    np.testing.assert_allclose(trajectory.trajectory.EvalDerivative(2.5, 1).ravel(),
                               velocity, atol=1e-14)


def test_drake_trajectory_and_fast_evaluation_agree(square_from_hover):
    trajectory = square_from_hover
    times = np.linspace(trajectory.start_time - 1.0, trajectory.end_time + 2.0, 4001)
    position, velocity, acceleration = trajectory.evaluate(times)
    drake = trajectory.trajectory
    np.testing.assert_allclose(position, drake.vector_values(times).T, atol=1e-13)
    np.testing.assert_allclose(velocity, drake.derivative(1).vector_values(times).T,
                               atol=1e-13)
    # The hover's zero acceleration continues the spline's: they agree everywhere.
    np.testing.assert_allclose(acceleration, drake.derivative(2).vector_values(times).T,
                               atol=1e-12)


def test_plugs_into_trajectory_source(experiment):
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(experiment.trajectory,
                                                output_derivative_order=1))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    context.SetTime(3.0)
    output = source.get_output_port().Eval(source.GetMyContextFromRoot(context))
    position, velocity, _ = experiment.evaluate([3.0])
    np.testing.assert_allclose(output, np.concatenate([position[0], velocity[0]]),
                               atol=1e-13)


def _dot(a, b):
    # Written out because a, b may hold symbolic variables.
    return a[0] * b[0] + a[1] * b[1]


def _integral_squared_acceleration(chord, v0, v1, duration):
    # int_0^T |p''|^2 for the cubic Hermite segment (closed form).
    return (4.0 / duration * (_dot(v0, v0) + _dot(v0, v1) + _dot(v1, v1))
            - 12.0 / duration**2 * (_dot(v0, chord) + _dot(v1, chord))
            + 12.0 / duration**3 * _dot(chord, chord))


def _hermite_accelerations(chord, v0, v1, duration):
    # p'' at both ends of the cubic Hermite segment.
    start = [6.0 * chord[i] / duration**2 - (4.0 * v0[i] + 2.0 * v1[i]) / duration
             for i in range(2)]
    end = [-6.0 * chord[i] / duration**2 + (2.0 * v0[i] + 4.0 * v1[i]) / duration
           for i in range(2)]
    return start, end


def _acceleration_qp(trajectory, free_positions, continuous_at):
    """Minimizes int |p''|^2 over C1 piecewise cubics with the planner's knot times,
    v_0 and v = 0 at the end: the interior knot velocities are variables, and with
    ``free_positions`` so are the free knots' positions, under p''(start) =
    p_tau''(t_s) (hover plans), p''(end) = 0 and p'' continuous at the knot indices
    ``continuous_at``. Returns (cost, velocities, positions, largest p'' jump)."""
    points, durations = trajectory.knot_positions, np.diff(trajectory.knot_times)
    program = MathematicalProgram()
    interior = program.NewContinuousVariables(len(points) - 2, 2, "V")
    velocities = ([trajectory.knot_velocities[0]] + [interior[i] for i in range(len(interior))]
                  + [np.zeros(2)])
    positions = list(points)
    if free_positions:
        free = program.NewContinuousVariables(np.count_nonzero(trajectory.free_knots), 2, "Q")
        for variable, k in zip(free, np.flatnonzero(trajectory.free_knots)):
            positions[k] = variable
    cost = 0
    ends = []
    for k, duration in enumerate(durations):
        chord = [positions[k + 1][i] - positions[k][i] for i in range(2)]
        cost = cost + _integral_squared_acceleration(chord, velocities[k], velocities[k + 1],
                                                     duration)
        ends.append(_hermite_accelerations(chord, velocities[k], velocities[k + 1], duration))
    program.AddQuadraticCost(cost)
    if free_positions:
        for i in range(2):
            if trajectory.free_knots[1]:
                program.AddLinearEqualityConstraint(
                    ends[0][0][i], trajectory.start_acceleration[i])
            program.AddLinearEqualityConstraint(ends[-1][1][i], 0.0)
            for k in continuous_at:
                program.AddLinearEqualityConstraint(ends[k - 1][1][i] - ends[k][0][i], 0.0)
    result = Solve(program)
    assert result.is_success()
    solved_velocities = np.vstack([velocities[0], result.GetSolution(interior), np.zeros(2)])
    solved_positions = points.copy()
    if free_positions:
        solved_positions[trajectory.free_knots] = result.GetSolution(free)
    coefficients = np.stack([
        np.array(_hermite_accelerations(solved_positions[k + 1] - solved_positions[k],
                                        solved_velocities[k], solved_velocities[k + 1], d))
        for k, d in enumerate(durations)])  # (K, 2 ends, 2)
    jumps = np.linalg.norm(coefficients[1:, 0] - coefficients[:-1, 1], axis=1)
    return result.get_optimal_cost(), solved_velocities, solved_positions, jumps.max()


def _cost(trajectory):
    points, durations = trajectory.knot_positions, np.diff(trajectory.knot_times)
    velocities = trajectory.knot_velocities
    return sum(_integral_squared_acceleration(points[k + 1] - points[k], velocities[k],
                                              velocities[k + 1], d)
               for k, d in enumerate(durations))


@pytest.mark.parametrize("name", ALL_PLANS)
def test_spline_is_the_minimum_acceleration_qp_solution(name, request):
    # Through the planner's knots (route points and free knots' points alike) and
    # times, minimize int |p''|^2 over the interior knot velocities as a
    # MathematicalProgram QP: its optimum is the planner's spline (Holladay: the
    # optimality condition is C2 continuity, which the QP does not impose).
    trajectory = request.getfixturevalue(name)
    cost, velocities, _, jump = _acceleration_qp(trajectory, free_positions=False,
                                                 continuous_at=())
    np.testing.assert_allclose(velocities, trajectory.knot_velocities, atol=1e-6)
    assert cost == pytest.approx(_cost(trajectory), rel=1e-9)
    assert jump < 1e-6


@pytest.mark.parametrize("name", ["square_from_hover", "experiment_from_hover"])
def test_free_knots_are_the_only_ones_meeting_the_end_accelerations(name, request):
    # With the free knots' positions as variables too, the end accelerations
    # p''(t_s) = a_0 and p''(end) = 0 as constraints and p'' continuous at every
    # knot, the QP's feasible set is one curve: the planner's.
    trajectory = request.getfixturevalue(name)
    everywhere = range(1, len(trajectory.knot_times) - 1)
    cost, velocities, positions, jump = _acceleration_qp(
        trajectory, free_positions=True, continuous_at=everywhere)
    np.testing.assert_allclose(positions, trajectory.knot_positions, atol=1e-6)
    np.testing.assert_allclose(velocities, trajectory.knot_velocities, atol=1e-6)
    assert jump < 1e-6


@pytest.mark.parametrize("name", ["square_from_hover", "experiment_from_hover"])
def test_cheaper_curves_with_the_end_accelerations_have_steps(name, request):
    # Why C2 is imposed and not only optimal: over C1 cubics with the end
    # accelerations as constraints, the optimum is cheaper only by having p''
    # steps - at the free knots, or (with p'' continuous there) at the route
    # points next to them - which the end conditions are there to avoid.
    trajectory = request.getfixturevalue(name)
    planned = _cost(trajectory)
    free = np.flatnonzero(trajectory.free_knots)
    relaxed, _, _, relaxed_jump = _acceleration_qp(trajectory, free_positions=True,
                                                   continuous_at=())
    near, _, _, near_jump = _acceleration_qp(trajectory, free_positions=True,
                                             continuous_at=free)
    assert relaxed < near <= planned
    assert planned <= 1.005 * near  # the planner's spline is within 0.5 % of it
    assert relaxed_jump > 0.05 and near_jump > 0.005


def test_measured_speed_above_the_limit_bounds_the_plan():
    # A perturbed measurement faster than v_max: the bound is |v_0| (decelerating
    # start) or at most 2 % above it (turning start), and it holds; with a start
    # acceleration as well.
    for velocity in ((0.0, 0.6), (0.6, 0.0), (-0.3, -0.55)):
        for acceleration in (None, (0.0, 0.0), (0.1, -0.2)):
            trajectory = plan(EXPERIMENT, velocity=velocity, start_acceleration=acceleration)
            measured = np.linalg.norm(velocity)
            assert measured <= trajectory.max_speed <= 1.02 * measured
            speed = np.linalg.norm(trajectory.evaluate(fine_grid(trajectory))[1], axis=1)
            assert speed.max() <= trajectory.max_speed
            assert speed[-1] == 0.0


@pytest.mark.parametrize("case", [SQUARE, EXPERIMENT], ids=["square", "experiment"])
@pytest.mark.parametrize("velocity, acceleration", [
    ((0.0, 0.0), (0.4, 0.3)), ((0.3, -0.2), (0.0, 0.0)), ((0.3, 0.2), (-0.5, 0.6)),
    ((-0.2, 0.1), (1.5, 0.0))])
def test_start_acceleration_is_met_and_the_certificates_hold(case, velocity, acceleration):
    trajectory = plan(case, velocity=velocity, start_acceleration=acceleration, start_time=1.5)
    _, start_velocity, start_acceleration = trajectory.evaluate([1.5])
    np.testing.assert_allclose(start_velocity[0], velocity, atol=1e-12)
    np.testing.assert_allclose(start_acceleration[0], acceleration, atol=1e-9)
    np.testing.assert_allclose(trajectory.start_acceleration, acceleration, atol=1e-9)
    times = fine_grid(trajectory)
    position, speed_vector, acceleration_vector = trajectory.evaluate(times)
    speed = np.linalg.norm(speed_vector, axis=1)
    assert speed.max() <= trajectory.max_speed <= max(case["max_speed"],
                                                      1.02 * np.linalg.norm(velocity))
    assert np.linalg.norm(acceleration_vector, axis=1).max() <= (
        trajectory.max_acceleration + 1e-12)
    assert trajectory.max_acceleration <= DEFAULT_ACCELERATION_LIMIT
    assert trajectory.clearance_margin >= 0.0
    assert distances_minus_required(trajectory, position).min() >= trajectory.clearance_margin
    np.testing.assert_allclose(trajectory.evaluate([trajectory.end_time - 1e-12])[2][0], 0.0,
                               atol=1e-9)


def test_start_acceleration_above_the_limit_bounds_the_plan():
    # Like a start faster than v_max: the first segment gets 2 % above |a_0|.
    trajectory = plan(EXPERIMENT, start_acceleration=(0.0, 2.5))
    assert 2.5 <= trajectory.max_acceleration <= 1.02 * 2.5
    acceleration = trajectory.evaluate(fine_grid(trajectory))[2]
    assert np.linalg.norm(acceleration, axis=1).max() <= trajectory.max_acceleration + 1e-12


def test_jerk_limit_is_kept_and_costs_time(square_from_hover):
    # The default (2 m/s^3) does not bind on the square from hover: no limit gives
    # the same plan; a tight one is kept, and the flight takes longer.
    unlimited = plan(SQUARE, start_acceleration=(0.0, 0.0), jerk_limit=None)
    np.testing.assert_allclose(unlimited.knot_times, square_from_hover.knot_times, atol=1e-12)
    tight = plan(SQUARE, start_acceleration=(0.0, 0.0), jerk_limit=0.6)
    assert tight.max_jerk <= 0.6
    acceleration = tight.evaluate(fine_grid(tight))[2]
    assert np.linalg.norm(np.diff(acceleration, axis=0), axis=1).max() / 1e-3 <= 0.6 + 1e-9
    assert tight.end_time > square_from_hover.end_time + 0.5
    assert tight.clearance_margin >= 0.0 and tight.max_speed <= SQUARE["max_speed"]


def test_jerk_limit_gives_way_to_the_clearance():
    # A start inside the clearance margin moving toward the disc must turn sharply:
    # with the default jerk limit no timing keeps the clearance, so the limit is
    # raised (4x here) and the clearance is kept.
    trajectory = plan(dict(EXPERIMENT, start=(0.4, -0.29)), velocity=(0.0, 0.2))
    assert DEFAULT_JERK_LIMIT < trajectory.max_jerk <= 4.0 * DEFAULT_JERK_LIMIT
    positions = trajectory.evaluate(fine_grid(trajectory))[0]
    assert distances_minus_required(trajectory, positions).min() >= 0.0


def test_random_scenes_keep_their_certificates():
    rng = np.random.default_rng(4)
    planned = 0
    for _ in range(25):
        discs = np.column_stack([rng.uniform(-1.5, 1.5, (3, 2)), rng.uniform(0.0, 0.3, 3)])
        goals = rng.uniform(-2.0, 2.0, (2, 2))
        start = rng.uniform(-2.0, 2.0, 2)
        try:
            trajectory = plan_trajectory(start, rng.uniform(-0.3, 0.3, 2), goals, discs,
                                         max_speed=0.75, clearance=0.05, vehicle_radius=0.05)
        except ValueError:
            continue  # the start or a goal fell inside a disc
        planned += 1
        times = fine_grid(trajectory, step=2e-3)
        position, velocity, _ = trajectory.evaluate(times)
        assert np.linalg.norm(velocity, axis=1).max() <= trajectory.max_speed <= 0.75
        assert distances_minus_required(trajectory, position).min() >= 0.0
        np.testing.assert_allclose(trajectory.evaluate(trajectory.goal_times)[0], goals,
                                   atol=1e-12)
    assert planned >= 10


def test_no_route_raises():
    # The goal is walled in by a ring of discs.
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles), np.full(12, 0.3)])
    with pytest.raises(NoFeasibleTrajectoryError, match="no obstacle-free route"):
        plan_trajectory((3.0, 0.0), (0.0, 0.0), [[0.0, 0.0]], ring, max_speed=0.5,
                        clearance=0.05)


@pytest.mark.parametrize("arguments, message", [
    (dict(goals=[[0.4, 0.1]]), r"goals\[0\] = \[0.4, 0.1\] is inside obstacle 0"),
    (dict(start=(0.4, 0.24)), r"start_position \[0.4, 0.24\] is inside obstacle 0"),
    (dict(goals=np.zeros((0, 2))), "goals must hold at least one goal"),
    (dict(max_speed=0.0), "max_speed must be > 0, got 0"),
    (dict(max_speed=-1.0), "max_speed must be > 0, got -1"),
    (dict(start=(np.nan, 0.0)), "start_position must be finite"),
    (dict(velocity=(0.0, np.inf)), "start_velocity must be finite"),
    (dict(goals=[[np.nan, 1.0]]), "goals must be finite"),
    (dict(obstacles=[[0.4, np.nan, 0.2]]), "obstacles must be finite"),
    (dict(obstacles=[[0.4, 0.0, -0.2]]), "obstacles radii must be >= 0"),
    (dict(obstacles=[[0.4, 0.0, 0.2, 1.0]]), r"obstacles must have shape \(n, 3\)"),
    (dict(clearance=-0.1), "clearance must be >= 0"),
    (dict(goals=[[1, 2, 3]]), r"goals must have shape \(m, 2\)"),
    (dict(start_acceleration=(0.0, np.nan)), "start_acceleration must be finite"),
    (dict(start_acceleration=(0.0, 0.0, 0.0)), r"start_acceleration must have shape \(2,\)"),
    (dict(jerk_limit=0.0), "jerk_limit must be > 0, got 0"),
    (dict(acceleration_limit=-1.0), "acceleration_limit must be > 0"),
])
def test_bad_input_names_the_argument(arguments, message):
    case = dict(EXPERIMENT)
    velocity = arguments.pop("velocity", (0.0, 0.0))
    overrides = {k: arguments.pop(k) for k in ("max_speed", "clearance", "start_acceleration",
                                               "jerk_limit", "acceleration_limit")
                 if k in arguments}
    case.update(arguments)
    with pytest.raises(ValueError, match=message):
        plan(case, velocity=velocity, **overrides)


def test_goal_inside_only_the_clearance_margin_is_rejected():
    # 0.3 m from the center: outside radius + vehicle (0.25) but inside + clearance.
    with pytest.raises(ValueError, match="required 0.35"):
        plan(dict(EXPERIMENT, goals=[[0.7, 0.0]]))


def test_start_inside_the_clearance_margin_plans_with_half_of_it():
    # 0.29 m from the center: outside radius + vehicle (0.25), inside R (0.35), and
    # moving toward the disc.
    trajectory = plan(dict(EXPERIMENT, start=(0.4, -0.29)), velocity=(0.0, 0.2))
    assert trajectory.required_distances[0] == pytest.approx(0.27)
    positions = trajectory.evaluate(fine_grid(trajectory))[0]
    assert distances_minus_required(trajectory, positions).min() >= 0.0
    np.testing.assert_allclose(positions[-1], [0.4, 1.75], atol=1e-12)


def test_single_goal_as_a_pair_and_points_as_discs():
    a = plan_trajectory((0, 0), (0, 0), (1.0, 0.0), [[0.5, 0.5]], max_speed=0.5,
                        clearance=0.1)
    b = plan_trajectory((0, 0), (0, 0), [[1.0, 0.0]], [[0.5, 0.5, 0.0]], max_speed=0.5,
                        clearance=0.1)
    np.testing.assert_array_equal(a.knot_times, b.knot_times)
    assert a.obstacles.shape == (1, 3)


def test_start_at_the_goal_hovers():
    trajectory = plan_trajectory((1.0, 1.0), (0.0, 0.0), [[1.0, 1.0]], None, max_speed=0.5,
                                 clearance=0.0)
    assert trajectory.end_time - trajectory.start_time <= 2e-3
    assert trajectory.max_speed == 0.0
    np.testing.assert_allclose(trajectory.trajectory.value(5.0).ravel(), [1.0, 1.0])
    # Moving at the goal: the plan loops back to it and stops there.
    moving = plan_trajectory((1.0, 1.0), (0.3, 0.0), [[1.0, 1.0]], None, max_speed=0.5,
                             clearance=0.0)
    assert moving.end_time - moving.start_time > 0.5
    np.testing.assert_allclose(moving.trajectory.value(moving.end_time).ravel(), [1.0, 1.0],
                               atol=1e-12)
    # From hover on the goal (a_0 = 0): nothing moves.
    hover = plan_trajectory((1.0, 1.0), (0.0, 0.0), [[1.0, 1.0]], None, max_speed=0.5,
                            clearance=0.0, start_acceleration=(0.0, 0.0))
    assert hover.max_speed == 0.0 and hover.max_acceleration == 0.0


def test_warm_start_reproduces_the_remainder(square):
    t = 5.0
    position, velocity, _ = square.evaluate([t])
    continued = plan(dict(SQUARE, start=position[0], goals=SQUARE["goals"][1:]),
                     velocity=velocity[0], start_time=t, previous=square, ladder=CONTINUE)
    times = np.linspace(t, square.end_time + 1.0, 2001)
    np.testing.assert_allclose(continued.evaluate(times)[0], square.evaluate(times)[0],
                               atol=1e-9)
    np.testing.assert_allclose(continued.goal_times, square.goal_times[1:], atol=1e-9)


@pytest.mark.parametrize("t", [0.5, 5.0, 12.0, 15.0],
                         ids=["in the start ramp", "mid-flight", "last segment",
                              "in the end ramp"])
def test_warm_start_with_start_acceleration_reproduces_the_remainder(square_from_hover, t):
    # From a state on the plan with a_0 = p_tau''(t), the replan is the old plan's
    # remainder (it keeps the old knots, free ones included): in the start ramp
    # (before the first free knot), mid-flight, in the last route segment before
    # and after its free knot.
    old = square_from_hover
    free_times = old.knot_times[old.free_knots]
    assert free_times[0] > 0.5 and old.knot_times[-3] < 12.0 < free_times[1] < 15.0
    position, velocity, acceleration = (value[0] for value in old.evaluate([t]))
    goals = remaining_goals(SQUARE["goals"], old, t, position, 0.0)
    continued = plan(dict(SQUARE, start=position, goals=goals), velocity=velocity,
                     start_time=t, previous=old, start_acceleration=acceleration, ladder=CONTINUE)
    times = np.linspace(t, old.end_time + 1.0, 2001)
    for new, reference in zip(continued.evaluate(times), old.evaluate(times)):
        np.testing.assert_allclose(new, reference, atol=1e-9)
    np.testing.assert_allclose(continued.goal_times, old.goal_times[-len(goals):], atol=1e-9)


def test_warm_start_drops_a_detour_point_it_cannot_reach_smoothly(square_from_hover):
    # 0.1 s before the detour point (the route vertex that is neither the start nor
    # a goal: the octagon corner below the obstacle at (0.50, 2.15)) with a 1.4 cm,
    # 1.4 cm/s deviation: passing it at its old time would take far more than the
    # jerk limit, and the leg past it is clear, so the replan drops it, on time and
    # within its bounds.
    old = square_from_hover
    ends = np.vstack([SQUARE["start"], SQUARE["goals"]])
    fixed = np.flatnonzero(~old.free_knots)
    detours = [i for i in fixed if not np.any(np.all(np.isclose(
        old.knot_positions[i], ends, atol=1e-9), axis=1))
        and np.linalg.norm(old.knot_positions[i] - [0.50, 2.15]) < 0.3]
    detour = detours[0]
    t = old.knot_times[detour] - 0.1
    position, velocity, acceleration = (value[0] for value in old.evaluate([t]))
    goals = remaining_goals(SQUARE["goals"], old, t, position, 0.05)
    continued = plan(dict(SQUARE, start=position + [0.01, -0.01], goals=goals),
                     velocity=velocity + [0.01, 0.01], start_time=t, previous=old,
                     start_acceleration=acceleration, ladder=CONTINUE)
    assert not np.any(np.all(np.isclose(continued.route_points, old.knot_positions[detour]),
                             axis=1))
    after = old.knot_positions[detour + 1:][~old.free_knots[detour + 1:]]
    np.testing.assert_array_equal(continued.route_points[1:], after)
    assert abs(continued.end_time - old.end_time) < 0.05
    assert continued.max_jerk <= DEFAULT_JERK_LIMIT
    assert continued.clearance_margin >= 0.0
    # Kept (no jerk limit, so no reason to drop it), the point costs a jerk well
    # beyond the limit.
    kept = plan(dict(SQUARE, start=position + [0.01, -0.01], goals=goals),
                velocity=velocity + [0.01, 0.01], start_time=t, previous=old,
                start_acceleration=acceleration, jerk_limit=None, ladder=CONTINUE)
    assert np.any(np.all(np.isclose(kept.route_points, old.knot_positions[detour]), axis=1))
    assert kept.max_jerk > 2.0 * DEFAULT_JERK_LIMIT


class TestRemainingGoals:
    goals = np.array([[2.0, 0.0], [2.0, 2.0], [0.0, 0.0]])

    @pytest.fixture(scope="class")
    @classmethod
    def trajectory(cls):
        return plan_trajectory((0.0, 0.0), (0.0, 0.0), cls.goals, None, max_speed=0.75,
                               clearance=0.0)

    def test_nothing_retired_at_the_start(self, trajectory):
        # The vehicle starts on the final goal: that does not end the mission.
        left = remaining_goals(self.goals, trajectory, 0.0, (0.0, 0.0), 0.05)
        np.testing.assert_array_equal(left, self.goals)

    def test_passed_arrival_time_retires_intermediate_goals(self, trajectory):
        t = trajectory.goal_times[0] + 1e-6
        left = remaining_goals(self.goals, trajectory, t, (5.0, 5.0), 0.05)
        np.testing.assert_array_equal(left, self.goals[1:])
        late = trajectory.goal_times[-1] + 10.0
        left = remaining_goals(self.goals, trajectory, late, (5.0, 5.0), 0.05)
        np.testing.assert_array_equal(left, self.goals[2:])

    def test_measurement_within_tolerance_retires_in_order(self, trajectory):
        left = remaining_goals(self.goals, trajectory, 0.1, (2.03, 0.0), 0.05)
        np.testing.assert_array_equal(left, self.goals[1:])
        left = remaining_goals(self.goals, trajectory, 0.1, (2.06, 0.0), 0.05)
        np.testing.assert_array_equal(left, self.goals)
        # Near the second goal while the first is still pending: nothing retires.
        left = remaining_goals(self.goals, trajectory, 0.1, (2.0, 2.0), 0.05)
        np.testing.assert_array_equal(left, self.goals)

    def test_final_goal_ends_the_mission_only_by_measurement(self, trajectory):
        late = trajectory.goal_times[-1] + 10.0
        assert remaining_goals(self.goals, trajectory, late, (0.04, 0.0), 0.05).shape == (0, 2)
        assert remaining_goals(self.goals, trajectory, late, (0.06, 0.0), 0.05).shape == (1, 2)

    def test_bad_arguments(self, trajectory):
        with pytest.raises(ValueError, match="goals has 2 goals but plan"):
            remaining_goals(self.goals[:2], trajectory, 0.0, (0, 0), 0.05)
        with pytest.raises(ValueError, match="goal_tolerance must be >= 0"):
            remaining_goals(self.goals, trajectory, 0.0, (0, 0), -1.0)
        with pytest.raises(ValueError, match="measured_position must be finite"):
            remaining_goals(self.goals, trajectory, 0.0, (np.nan, 0), 0.05)
        with pytest.raises(ValueError, match="plan must be"):
            remaining_goals(self.goals, "plan", 0.0, (0, 0), 0.05)


def test_planned_trajectory_is_frozen(square):
    assert isinstance(square, PlannedTrajectory)
    with pytest.raises(AttributeError):
        square.max_speed = 1.0
    with pytest.raises(ValueError):
        square.goal_times[0] = 0.0


def test_perturbed_replan_just_before_the_start_free_knot_starts_a_new_ramp():
    # A warm replan one controller step before the old start free knot, from a
    # state 1.25 cm and 1.25 cm/s off: keeping that knot (at 0.7 % of its route
    # segment) made the stretch-only timing lengthen the whole segment 40-fold
    # (the corner arrived 176 s late at this jerk limit, the mission's 0.341).
    jerk_limit = 0.341
    old = plan(SQUARE, start_acceleration=(0.0, 0.0), jerk_limit=jerk_limit)
    free_time = old.knot_times[old.free_knots][0]
    t = free_time - 0.025
    position, velocity, acceleration = (value[0] for value in old.evaluate([t]))
    offset = 0.0125 * np.array([np.sqrt(0.5), -np.sqrt(0.5)])
    new = plan(dict(SQUARE, start=position + offset), velocity=velocity + offset,
               start_time=t, previous=old, start_acceleration=acceleration,
               jerk_limit=jerk_limit, ladder=CONTINUE)
    assert new.max_jerk <= jerk_limit * (1.0 + 1e-12)
    np.testing.assert_allclose(new.start_acceleration, acceleration, atol=1e-12)
    delay = new.goal_times[0] - old.goal_times[0]
    assert delay < 2.0, delay


class TestFallbackLadder:
    """The planner's one fallback ladder (docs/planning.md, "Fallback ladder")."""

    # A start 0.33-0.45 m before a point obstacle, flying at it at v_max: the
    # first keeps the full margin only above the jerk limit, the next ones need
    # half the margin or none (R = 0.15, 0.10, 0.05 m).
    OBSTACLE = [[1.0, 0.0, 0.0]]
    CASES = {"jerk 16x": 0.55, "half margin": 0.63, "no margin": 0.67, "no jerk limit": 0.73}

    @staticmethod
    def head_on(x, ladder=FALLBACK_LADDER, **overrides):
        arguments = dict(max_speed=0.75, clearance=0.1, vehicle_radius=0.05,
                         start_acceleration=(0.0, 0.0), jerk_limit=0.7, ladder=ladder)
        arguments.update(overrides)
        return plan_trajectory((x, 0.0), (0.75, 0.0), [[2.0, 0.0]],
                               TestFallbackLadder.OBSTACLE, **arguments)

    def test_the_order_is_margin_then_jerk_then_warm_before_fresh(self):
        tiers = ladder_tiers(FALLBACK_LADDER)
        assert [tier[0][1].tier for tier in tiers] == [
            (c, j, j == 2.0) for c in (1.0, 0.5, 0.0) for j in (1.0, 2.0, 4.0, 16.0, np.inf)]
        assert all([attempt.warm for _, attempt in tier] == [True, False] for tier in tiers)
        assert [index for tier in tiers for index, _ in tier] == list(range(30))
        assert FULL_CLEARANCE_LADDER == FALLBACK_LADDER[:10]

    @staticmethod
    def expected_rung(plan_one, ladder):
        """The rung the walk must report, found rung by rung: the earliest
        arrival in the first tier where some rung alone gives a plan."""
        for tier in ladder_tiers(ladder):
            if tier[0][1].catch_up:
                continue    # without a plan in force (or on time): skipped
            found = []
            for index, attempt in tier:
                try:
                    found.append((plan_one((attempt,)).end_time, index))
                except NoFeasibleTrajectoryError:
                    pass
            if found:
                return min(found)[1]
        return None

    @pytest.mark.slow
    @pytest.mark.parametrize("case", CASES)
    def test_the_walk_reports_the_first_tier_that_plans(self, case):
        x = self.CASES[case]
        rung = self.expected_rung(lambda ladder: self.head_on(x, ladder), FALLBACK_LADDER)
        planned = self.head_on(x)
        assert planned.rung == rung and planned.attempt == FALLBACK_LADDER[rung]
        alone = self.head_on(x, (planned.attempt,))
        np.testing.assert_array_equal(planned.knot_times - planned.start_time,
                                      alone.knot_times - alone.start_time)
        attempt = planned.attempt
        assert {"jerk 16x": (1.0, 16.0), "half margin": (0.5, 16.0),
                "no margin": (0.0, 16.0), "no jerk limit": (0.0, np.inf)}[case] == attempt.tier[:2]
        # What the rung relaxed, and nothing more: the margin it planned with
        # (certified), and a jerk above the limit only on a raised rung.
        np.testing.assert_allclose(planned.required_distances,
                                   0.05 + 0.1 * attempt.clearance_scale)
        assert planned.clearance_margin >= 0.0
        assert planned.max_jerk <= 0.7 * attempt.jerk_scale * (1 + 1e-12)
        assert planned.max_jerk > 0.7
        if attempt.clearance_scale < 1.0:
            with pytest.raises(NoFeasibleTrajectoryError, match="fallback ladder"):
                self.head_on(x, FULL_CLEARANCE_LADDER)

    @pytest.mark.parametrize("t", [1.0, 3.3, 5.0, 12.0, 15.0])
    def test_warm_and_fresh_rungs_fly_the_earlier_arrival(self, square_from_hover, t):
        old = square_from_hover
        position, velocity, acceleration = (value[0] for value in old.evaluate([t]))
        goals = remaining_goals(SQUARE["goals"], old, t, position, 0.0)
        offset = np.array([0.02, -0.015])

        def replan(ladder):
            return plan(dict(SQUARE, start=position + offset, goals=goals),
                        velocity=velocity - offset, start_time=t, previous=old,
                        start_acceleration=acceleration, ladder=ladder)

        planned = replan(FULL_CLEARANCE_LADDER)
        assert planned.rung == self.expected_rung(replan, FULL_CLEARANCE_LADDER)
        warm, fresh = (replan((PlanAttempt(1.0, 1.0, w),)) for w in (True, False))
        assert planned.end_time == min(warm.end_time, fresh.end_time)
        assert planned.attempt.warm == (warm.end_time <= fresh.end_time)

    def test_from_hover_the_fresh_rung_plans(self, square_from_hover):
        # No previous plan: the warm rungs are skipped, not failed.
        assert square_from_hover.attempt == PlanAttempt(1.0, 1.0, warm=False)
        assert square_from_hover.rung == 1

    def test_without_a_jerk_limit_tiers_that_coincide_are_tried_once(self):
        with pytest.raises(NoFeasibleTrajectoryError, match=r"\(3 tiers tried\)"):
            self.head_on(0.8, jerk_limit=None)
        with pytest.raises(NoFeasibleTrajectoryError, match=r"\(12 tiers tried\)"):
            self.head_on(0.8)

    def test_bad_rungs(self):
        with pytest.raises(ValueError, match="clearance_scale must be in"):
            PlanAttempt(1.5, 1.0, True)
        with pytest.raises(ValueError, match="jerk_scale must be >= 1"):
            PlanAttempt(1.0, 0.5, True)
        with pytest.raises(ValueError, match="warm must be a bool"):
            PlanAttempt(1.0, 1.0, 1)
        with pytest.raises(ValueError, match="at least one PlanAttempt"):
            self.head_on(0.5, ())
        with pytest.raises(ValueError, match=r"ladder\[0\] must be a PlanAttempt"):
            self.head_on(0.5, ((1.0, 1.0, True),))


#: The mission's jerk limit on the square (mission.jerk_limit: 80 % of the
#: cascade-lag allowance), at which the catch-up rungs matter.
MISSION_JERK = 0.6826


@pytest.fixture(scope="module")
def square_at_mission_jerk():
    return plan(SQUARE, start_acceleration=(0.0, 0.0), jerk_limit=MISSION_JERK)


def test_a_replan_from_a_state_on_the_plan_keeps_the_arrival(square_at_mission_jerk):
    # Every 0.1 s along the plan from hover, from the exact state with a_0 =
    # p_tau''(t): the ladder's plan arrives at the final goal no later than the
    # plan in force (the warm rung reproduces it; a fresh one only flies if it is
    # earlier), and never needs the catch-up rungs.
    old = square_at_mission_jerk
    for t in np.arange(0.1, old.end_time, 0.1):
        position, velocity, acceleration = (value[0] for value in old.evaluate([t]))
        goals = remaining_goals(SQUARE["goals"], old, t, position, 0.0)
        new = plan(dict(SQUARE, start=position, goals=goals), velocity=velocity,
                   start_time=t, previous=old, start_acceleration=acceleration,
                   jerk_limit=MISSION_JERK)
        assert new.end_time <= old.end_time + 1e-9, t
        assert not new.attempt.catch_up and new.max_jerk <= MISSION_JERK * (1 + 1e-12), t


@pytest.mark.parametrize("corner", range(4))
@pytest.mark.parametrize("lead", [1.0, 1.5])
def test_a_perturbed_replan_before_a_goal_catches_up(square_at_mission_jerk, corner, lead):
    # 1 s or 1.5 s before a corner, 6.3 cm ahead of the plan and 5 cm/s faster
    # (the drift of a square mission's checks): at the jerk limit the replan
    # overshoots the corner and arrives 0.34-2.0 s late; the catch-up rungs (twice
    # the limit) keep the arrival within 0.51 s (measured; most arrive earlier).
    old = square_at_mission_jerk
    t = old.goal_times[corner] - lead
    position, velocity, acceleration = (value[0] for value in old.evaluate([t]))
    goals = remaining_goals(SQUARE["goals"], old, t, position, 0.0)
    ahead = velocity / np.linalg.norm(velocity)
    case = dict(SQUARE, start=position + 0.063 * ahead, goals=goals)

    def replan(ladder):
        return plan(case, velocity=velocity + 0.05 * ahead, start_time=t, previous=old,
                    start_acceleration=acceleration, jerk_limit=MISSION_JERK, ladder=ladder)

    at_limit = replan(FULL_CLEARANCE_LADDER[:2])
    new = replan(FULL_CLEARANCE_LADDER)
    late = at_limit.end_time - old.end_time
    assert late > 0.3
    assert new.attempt.catch_up and new.attempt.jerk_scale == CATCH_UP_JERK_SCALE
    assert new.end_time < at_limit.end_time - CATCH_UP_DELAY
    assert new.end_time - old.end_time < min(0.55, 0.5 * late)
    assert new.max_jerk <= CATCH_UP_JERK_SCALE * MISSION_JERK * (1 + 1e-12)
    assert new.clearance_margin >= 0.0
    assert new.max_speed <= max(SQUARE["max_speed"],
                                1.02 * np.linalg.norm(velocity + 0.05 * ahead))


def test_a_new_start_ramp_may_be_long_enough_to_keep_the_arrival(square_at_mission_jerk):
    # 0.13 s past the first corner, 1.2 cm, 1.3 cm/s and 0.046 m/s^2 off the plan:
    # the continuation needs a new start ramp (the old one is behind), and at 0.25
    # of its 2 s first route segment the ramp is too short to take the start's
    # acceleration up within the jerk limit: the stretch-only timing then arrived
    # 4.0 s late (measured). The ramp at 0.5 keeps the arrival, within the limit.
    old = square_at_mission_jerk
    t = 4.5
    position, velocity, acceleration = (value[0] for value in old.evaluate([t]))
    goals = remaining_goals(SQUARE["goals"], old, t, position, 0.0)
    new = plan(dict(SQUARE, start=position + [-0.01, 0.006], goals=goals),
               velocity=velocity + [-0.009, 0.009], start_time=t, previous=old,
               start_acceleration=acceleration + [-0.038, 0.025], jerk_limit=MISSION_JERK,
               ladder=CONTINUE)
    assert abs(new.end_time - old.end_time) < 1e-6
    np.testing.assert_allclose(new.goal_times, old.goal_times[1:], atol=1e-6)
    assert new.max_jerk <= MISSION_JERK * (1 + 1e-12)
    first_route_segment = new.knot_times[2] - new.knot_times[0]
    assert new.free_knots[1]
    assert new.knot_times[1] - t == pytest.approx(0.5 * first_route_segment)


# ----- time scaling: how many spline solves, and which start ramps are tried -----

def _timing(monkeypatch, points, velocity, acceleration, durations, shrink, plain=False):
    """``time_scaled_spline`` at the square's caps: (durations, spline or None,
    spline solves); ``plain`` moves every segment by ratio / aim (no measured
    responses)."""
    from drake_reach import splines
    solves = []
    make = splines.make_spline
    monkeypatch.setattr(splines, "make_spline", lambda *a: solves.append(1) or make(*a))
    if plain:
        monkeypatch.setattr(splines, "_responses", lambda *a: 1.0)
    n = len(points) - 1
    try:
        durations, spline = splines.time_scaled_spline(
            np.asarray(points, dtype=float), np.asarray(velocity, dtype=float),
            np.asarray(acceleration, dtype=float), splines.free_fractions(n, True),
            np.full(n, 0.75), np.full(n, DEFAULT_ACCELERATION_LIMIT), MISSION_JERK,
            np.asarray(durations, dtype=float), shrink=shrink)
    except NoFeasibleTrajectoryError:
        durations, spline = None, None
    finally:
        monkeypatch.undo()
    return durations, spline, len(solves)


def _ratios(spline):
    # Each route segment's largest share of its caps, in time-scale terms.
    n = len(spline.durations)
    return np.maximum.reduce([
        spline.per_route_segment(spline.speed_bounds) / np.full(n, 0.75),
        np.sqrt(spline.per_route_segment(spline.acceleration_bounds)
                / DEFAULT_ACCELERATION_LIMIT),
        np.cbrt(spline.per_route_segment(spline.jerk_bounds) / MISSION_JERK)])


def test_a_stretch_whose_start_ramp_responds_slowly_takes_few_solves(monkeypatch):
    # A short first segment whose start ramp must take up a sideways start
    # acceleration: its jerk falls only as T^-1/3 when it is stretched, so the
    # plain move (by the ratio) creeps up on the limit in 15 solves. The measured
    # response gets there in 6, to the same timing (4 ms later at most).
    points = [[0.0, 0.0], [0.6, 0.0], [2.0, 0.0], [2.0, 2.0]]
    start = dict(points=points, velocity=[0.3, 0.0], acceleration=[0.0, 0.4],
                 durations=np.linalg.norm(np.diff(points, axis=0), axis=1) / 0.75,
                 shrink=False)
    plain, plain_spline, plain_solves = _timing(monkeypatch, plain=True, **start)
    durations, spline, solves = _timing(monkeypatch, **start)
    assert plain_solves >= 15 and solves <= 6
    assert np.all(_ratios(spline) <= 1.0)
    assert np.all(durations >= plain - 1e-12)
    assert durations.sum() - plain.sum() < 0.005
    # Stretched just past the limit: the binding ratio ends within 0.5 % of it.
    assert _ratios(spline)[0] > 0.995


def test_measured_responses_keep_the_caps_and_the_arrival_on_random_starts(monkeypatch):
    # 100 random routes, starts and initial timings, stretch-only and shrinking:
    # every timing that succeeds keeps its caps; against the plain move it
    # arrives at the median within 0.5 % and at worst 8 % later (an overshoot
    # where the response changes fast: 7.0 % at worst over 1,000 such starts,
    # 1.4 % at the 99th percentile), and it takes fewer spline solves.
    rng = np.random.default_rng(7)
    solves = {False: [0, 0], True: [0, 0]}
    later = []
    for _ in range(100):
        n = int(rng.integers(1, 6))
        points = np.cumsum(np.vstack([[0.0, 0.0], rng.uniform(-1.5, 1.5, (n, 2))]), axis=0)
        start = dict(points=points, velocity=rng.uniform(-0.5, 0.5, 2),
                     acceleration=rng.uniform(-0.8, 0.8, 2),
                     durations=np.maximum(np.linalg.norm(np.diff(points, axis=0), axis=1)
                                          / 0.75 * rng.uniform(0.5, 1.2, n), 1e-3))
        for shrink in (False, True):
            plain, _, plain_solves = _timing(monkeypatch, shrink=shrink, plain=True, **start)
            durations, spline, measured_solves = _timing(monkeypatch, shrink=shrink, **start)
            solves[shrink][0] += plain_solves
            solves[shrink][1] += measured_solves
            if spline is None:
                continue
            assert np.all(_ratios(spline) <= 1.0)
            if plain is not None:
                later.append(durations.sum() / plain.sum() - 1.0)
    assert len(later) > 150
    assert np.median(later) < 0.005 and max(later) < 0.08
    assert solves[False][1] < 0.85 * solves[False][0]
    assert solves[True][1] < solves[True][0]


def test_only_a_first_segment_timed_by_its_ramp_tries_the_long_ramp(monkeypatch):
    # From hover the square's first segment is timed by its speed: one timing. A
    # start accelerating sideways is timed by its ramp's jerk: the default ramp,
    # then the long one (``_LONG_RAMP_FRACTION``).
    from drake_reach import planning
    ramps = []
    plan_route = planning._plan_route
    monkeypatch.setattr(planning, "_plan_route",
                        lambda *a, **k: ramps.append(a[3]) or plan_route(*a, **k))
    plan(SQUARE, start_acceleration=(0.0, 0.0), jerk_limit=MISSION_JERK)
    assert ramps == [(None, None)]
    ramps.clear()
    sideways = plan(dict(SQUARE, start=(0.5, 0.0)), velocity=(0.3, 0.0),
                    start_acceleration=(0.0, 0.6), jerk_limit=MISSION_JERK)
    assert ramps == [(None, None), (0.5, None)]
    assert sideways.clearance_margin >= 0.0


def test_ramp_limited_names_what_times_the_first_segment(square_at_mission_jerk):
    from drake_reach import splines
    points = np.array([[0.0, 0.0], [0.6, 0.0], [2.0, 0.0], [2.0, 2.0]])
    durations = np.array([4.0, 3.0, 4.0])
    free = splines.free_fractions(3, True)
    at_rest = splines.make_spline(points, durations, free, np.zeros(2), np.zeros(2))
    sideways = splines.make_spline(points, durations, free, np.array([0.3, 0.0]),
                                   np.array([0.0, 0.8]))
    # Slow enough for any speed cap above its bound, jerk-bound below its jerk.
    assert not splines.ramp_limited(at_rest, 1.1 * at_rest.speed_bounds[:2].max(),
                                    DEFAULT_ACCELERATION_LIMIT, np.inf)
    assert splines.ramp_limited(sideways, 10.0, DEFAULT_ACCELERATION_LIMIT,
                                0.5 * sideways.jerk_bounds[:2].max())
