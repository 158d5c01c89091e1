"""Tests of the minimum-acceleration, obstacle-free planner (planning.py)."""

import numpy as np
import pytest
from pydrake.solvers import MathematicalProgram, Solve
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from drake_reach.planning import (
    NoFeasibleTrajectoryError, PlannedTrajectory, as_obstacles, plan_trajectory,
    remaining_goals)

# The paper's square (Sec. VI) with the square scenario's vehicle radius and
# clearance, and the experiment (Sec. VII) with a 0.2 m disc on the straight line.
SQUARE = dict(start=(0.0, 0.0), goals=[[2, 0], [2, 2], [0, 2], [0, 0]],
              obstacles=[[0.50, 2.15], [2.10, 1.00]], max_speed=0.75,
              vehicle_radius=0.05, clearance=0.1)
EXPERIMENT = dict(start=(0.4, -1.75), goals=[[0.4, 1.75]], obstacles=[[0.4, 0.0, 0.2]],
                  max_speed=0.5, vehicle_radius=0.05, clearance=0.1)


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


@pytest.mark.parametrize("name", ["square", "experiment"])
def test_position_velocity_acceleration_continuous_at_knots(name, request):
    trajectory = request.getfixturevalue(name)
    drake = trajectory.trajectory
    velocity, acceleration = drake.derivative(1), drake.derivative(2)
    for t in trajectory.knot_times[1:]:
        before, after = t - 1e-9, t + 1e-9
        assert np.linalg.norm(drake.value(after) - drake.value(before)) < 1e-8
        assert np.linalg.norm(velocity.value(after) - velocity.value(before)) < 1e-8
    # Interior knots are C2 (the clamped spline); the last knot is where the hover's
    # zero acceleration begins.
    for t in trajectory.knot_times[1:-1]:
        jump = acceleration.value(t + 1e-9) - acceleration.value(t - 1e-9)
        assert np.linalg.norm(jump) < 1e-6


@pytest.mark.parametrize("name", ["square", "experiment"])
def test_speed_and_acceleration_bounds_on_a_fine_grid(name, request):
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


@pytest.mark.parametrize("name", ["square", "experiment"])
def test_goals_hit_in_order_then_hover(name, request):
    trajectory = request.getfixturevalue(name)
    case = SQUARE if name == "square" else EXPERIMENT
    assert np.all(np.diff(trajectory.goal_times) > 0)
    drake = trajectory.trajectory
    for goal, t in zip(case["goals"], trajectory.goal_times):
        np.testing.assert_allclose(drake.value(t).ravel(), goal, atol=1e-12)
    assert trajectory.end_time == trajectory.goal_times[-1]
    for t in (trajectory.end_time, trajectory.end_time + 0.3, trajectory.end_time + 100.0):
        np.testing.assert_allclose(drake.value(t).ravel(), case["goals"][-1], atol=1e-12)
        np.testing.assert_allclose(drake.EvalDerivative(t, 1).ravel(), 0.0, atol=1e-12)
        position, velocity, _ = trajectory.evaluate([t])
        np.testing.assert_allclose(position[0], case["goals"][-1], atol=1e-12)
        np.testing.assert_allclose(velocity[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", ["square", "experiment"])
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


def test_drake_trajectory_and_fast_evaluation_agree(square):
    times = np.linspace(square.start_time - 1.0, square.end_time + 2.0, 4001)
    position, velocity, acceleration = square.evaluate(times)
    drake = square.trajectory
    np.testing.assert_allclose(position, drake.vector_values(times).T, atol=1e-13)
    np.testing.assert_allclose(velocity, drake.derivative(1).vector_values(times).T,
                               atol=1e-13)
    inside = times < square.end_time
    np.testing.assert_allclose(acceleration[inside],
                               drake.derivative(2).vector_values(times[inside]).T,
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


def _integral_squared_acceleration(chord, v0, v1, duration):
    # int_0^T |p''|^2 for the cubic Hermite segment (closed form); the dot products
    # are written out because v0, v1 may hold symbolic variables.
    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1]
    return (4.0 / duration * (dot(v0, v0) + dot(v0, v1) + dot(v1, v1))
            - 12.0 / duration**2 * (dot(v0, chord) + dot(v1, chord))
            + 12.0 / duration**3 * dot(chord, chord))


@pytest.mark.parametrize("name", ["square", "experiment"])
def test_spline_is_the_minimum_acceleration_qp_solution(name, request):
    # For the planner's knots and times, minimize int |p''|^2 over the interior knot
    # velocities as a MathematicalProgram QP; its optimum is the planner's spline.
    trajectory = request.getfixturevalue(name)
    points, times = trajectory.knot_positions, trajectory.knot_times
    durations = np.diff(times)
    program = MathematicalProgram()
    interior = program.NewContinuousVariables(len(points) - 2, 2, "V")
    velocities = ([trajectory.knot_velocities[0]] + [interior[i] for i in range(len(interior))]
                  + [np.zeros(2)])
    cost = 0
    for k, duration in enumerate(durations):
        cost = cost + _integral_squared_acceleration(
            points[k + 1] - points[k], velocities[k], velocities[k + 1], duration)
    program.AddQuadraticCost(cost)
    result = Solve(program)
    assert result.is_success()
    np.testing.assert_allclose(result.GetSolution(interior), trajectory.knot_velocities[1:-1],
                               atol=1e-6)


def test_measured_speed_above_the_limit_bounds_the_plan():
    # A perturbed measurement faster than v_max: the bound is |v_0| (decelerating
    # start) or at most 2 % above it (turning start), and it holds.
    for velocity in ((0.0, 0.6), (0.6, 0.0), (-0.3, -0.55)):
        trajectory = plan(EXPERIMENT, velocity=velocity)
        measured = np.linalg.norm(velocity)
        assert measured <= trajectory.max_speed <= 1.02 * measured
        speed = np.linalg.norm(trajectory.evaluate(fine_grid(trajectory))[1], axis=1)
        assert speed.max() <= trajectory.max_speed
        assert speed[-1] == 0.0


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
])
def test_bad_input_names_the_argument(arguments, message):
    case = dict(EXPERIMENT)
    velocity = arguments.pop("velocity", (0.0, 0.0))
    overrides = {k: arguments.pop(k) for k in ("max_speed", "clearance") if k in arguments}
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


def test_warm_start_reproduces_the_remainder(square):
    t = 5.0
    position, velocity, _ = square.evaluate([t])
    continued = plan(dict(SQUARE, start=position[0], goals=SQUARE["goals"][1:]),
                     velocity=velocity[0], start_time=t, previous=square)
    times = np.linspace(t, square.end_time + 1.0, 2001)
    np.testing.assert_allclose(continued.evaluate(times)[0], square.evaluate(times)[0],
                               atol=1e-9)
    np.testing.assert_allclose(continued.goal_times, square.goal_times[1:], atol=1e-9)


class TestRemainingGoals:
    goals = np.array([[2.0, 0.0], [2.0, 2.0], [0.0, 0.0]])

    @pytest.fixture(scope="class")
    def trajectory(self):
        return plan_trajectory((0.0, 0.0), (0.0, 0.0), self.goals, None, max_speed=0.75,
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
