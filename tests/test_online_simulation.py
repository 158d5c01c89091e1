"""Tests of the PD online simulation and replan() (online_simulation.py)."""

import numpy as np
import pytest

from drake_reach.linear_model import LinearModel
from drake_reach.online_simulation import (
    DEFAULT_GAINS, OpenLoopPlan, replan, seam_acceleration, simulate_tracking)
from drake_reach.online_simulation import simulate_tracking_loop
from drake_reach.planning import PlanAttempt, plan_trajectory, remaining_goals

SQUARE_GOALS = np.array([[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]])
SQUARE_OBSTACLES = [[0.50, 2.15], [2.10, 1.00]]
#: Only the warm rung of the fallback ladder: the continuation itself.
CONTINUE = (PlanAttempt(1.0, 1.0, warm=True),)
# The square scenario: dt = 5 s / 200, v_max 0.75, vehicle 0.05 m, clearance 0.1 m.
SQUARE = dict(horizon_steps=200, dt=1 / 40, max_speed=0.75, clearance=0.1,
              vehicle_radius=0.05, drag=(0.1, 0.1))
# The experiment scenario: dt = 2 s / 20.
EXPERIMENT = dict(horizon_steps=20, dt=0.1, max_speed=0.5, clearance=0.1,
                  vehicle_radius=0.05, drag=(0.1, 0.1))

def tracking_bounds(plan) -> tuple[float, float]:
    """(position, velocity) bounds on |x_k - r_k| of the nominal states, derived.

    With the feedforward u = step mean of a_tau, one step from the reference ends
    on v_tau exactly and off p_tau by at most ``J dt^3 / 2`` (|a_tau - u| <= J dt
    on the step, integrated twice; J = max_jerk). The error then obeys
    e_{k+1} = M e_k + [w_k; 0] with M = Ad - Bd K and |w_k| <= J dt^3 / 2, from
    e_0 = 0, so per axis |e_k| <= (J dt^3 / 2) sum_j |(M^j) column p|, and the norm
    over the two axes is at most sqrt(2) times that.
    """
    k_p, k_d = (float(np.max(g)) for g in plan.gains)
    dt = plan.dt
    closed = np.array([[1.0, dt], [0.0, 1.0]]) - np.array([[dt**2 / 2], [dt]]) @ [[k_p, k_d]]
    response = np.zeros(2)
    power = np.eye(2)
    for _ in range(len(plan.times) + 1):
        response += np.abs(power[:, 0])
        power = closed @ power
    injected = plan.trajectory.max_jerk * dt**3 / 2
    position, velocity = np.sqrt(2.0) * injected * response
    return position, velocity


def step_slack(plan) -> float:
    """|u_{k+1} - u_k| <= max_jerk dt + this: the feedforward step means differ by
    at most J dt, and the PD term changes by at most |K_P| 2 e_p + |K_D| 2 e_v with
    the derived error bounds (``tracking_bounds``)."""
    k_p, k_d = (float(np.max(g)) for g in plan.gains)
    position, velocity = tracking_bounds(plan)
    return 2.0 * (k_p * position + k_d * velocity)


@pytest.fixture(scope="module")
def square():
    return replan([0.0, 0.0, 0.0, 0.0], SQUARE_GOALS, SQUARE_OBSTACLES, start_time=0.0,
                  **SQUARE)


@pytest.fixture(scope="module")
def experiment():
    return replan([0.4, -1.75, 0.0, 0.0], [[0.4, 1.75]], [[0.4, 0.0, 0.2]], start_time=0.0,
                  **EXPERIMENT)


# How the mission starts: from hover, at the acceleration commanded there (zero).
@pytest.fixture(scope="module")
def square_from_hover():
    return replan([0.0, 0.0, 0.0, 0.0], SQUARE_GOALS, SQUARE_OBSTACLES, start_time=0.0,
                  start_acceleration=seam_acceleration(None, 0.0), **SQUARE)


@pytest.fixture(scope="module")
def experiment_from_hover():
    return replan([0.4, -1.75, 0.0, 0.0], [[0.4, 1.75]], [[0.4, 0.0, 0.2]], start_time=0.0,
                  start_acceleration=(0.0, 0.0), **EXPERIMENT)


def largest_step(inputs):
    return float(np.linalg.norm(np.diff(inputs, axis=0), axis=1).max())


def double_integrator_open_loop(initial_state, inputs, dt):
    """The noise-free continuous double integrator under ZOH inputs, in closed form
    (independent of LinearModel.discretize)."""
    position, velocity = initial_state[:2].copy(), initial_state[2:].copy()
    states = [np.concatenate([position, velocity])]
    for u in inputs:
        position = position + velocity * dt + 0.5 * u * dt**2
        velocity = velocity + u * dt
        states.append(np.concatenate([position, velocity]))
    return np.array(states)


@pytest.mark.parametrize("name", ["square", "experiment"])
def test_shapes_and_times(name, request):
    plan = request.getfixturevalue(name)
    steps = SQUARE["horizon_steps"] if name == "square" else EXPERIMENT["horizon_steps"]
    assert isinstance(plan, OpenLoopPlan)
    assert plan.times.shape == (steps + 1,) and plan.inputs.shape == (steps, 2)
    assert plan.states.shape == (steps + 1, 4)
    assert plan.planned_positions.shape == plan.planned_velocities.shape == (steps + 1, 2)
    np.testing.assert_allclose(plan.times, plan.dt * np.arange(steps + 1), atol=1e-15)
    assert plan.horizon_steps == steps
    assert plan.plan_acceleration_bound == plan.trajectory.max_acceleration


@pytest.mark.parametrize("name", ["square", "experiment"])
def test_states_follow_the_discrete_model_exactly(name, request):
    plan = request.getfixturevalue(name)
    Ad, Bd, _ = LinearModel.double_integrator((0.1, 0.1)).discretize(plan.dt)
    residual = plan.states[1:] - (plan.states[:-1] @ Ad.T + plan.inputs @ Bd.T)
    assert np.abs(residual).max() <= 1e-12
    # Sequential propagation (how the reach tube computes its centres).
    center = plan.states[0].copy()
    for k, u in enumerate(plan.inputs):
        center = Ad @ center + Bd @ u
        assert np.abs(center - plan.states[k + 1]).max() <= 1e-12


@pytest.mark.parametrize("name", ["square", "experiment"])
def test_open_loop_on_the_noise_free_double_integrator(name, request):
    plan = request.getfixturevalue(name)
    flown = double_integrator_open_loop(plan.states[0], plan.inputs, plan.dt)
    assert np.abs(flown - plan.states).max() <= 1e-9


@pytest.mark.parametrize("name", ["square", "experiment", "square_from_hover",
                                  "experiment_from_hover"])
def test_nominal_tracks_the_plan(name, request):
    plan = request.getfixturevalue(name)
    bound = tracking_bounds(plan)[0]
    np.testing.assert_array_equal(plan.states[0, :2], plan.planned_positions[0])
    position, velocity, _ = plan.trajectory.evaluate(plan.times)
    np.testing.assert_allclose(plan.planned_positions, position, atol=0)
    np.testing.assert_allclose(plan.planned_velocities, velocity, atol=0)
    assert plan.tracking_error <= bound
    # The paper's law without feedforward lags the plan by centimetres.
    lagging = simulate_tracking(plan.trajectory, plan.states[0], start_time=0.0,
                                horizon_steps=plan.horizon_steps, dt=plan.dt,
                                feedforward=False)
    assert lagging.tracking_error > 100 * plan.tracking_error
    assert lagging.tracking_error > 0.01


@pytest.mark.parametrize("name", ["experiment", "experiment_from_hover"])
def test_nominal_tracks_the_plan_over_a_whole_flight(name, request):
    experiment = request.getfixturevalue(name)
    plan = simulate_tracking(experiment.trajectory, experiment.states[0], start_time=0.0,
                             horizon_steps=125, dt=0.1)
    assert plan.times[-1] > experiment.trajectory.end_time + 1.0
    bound = tracking_bounds(plan)[0]
    assert plan.tracking_error <= bound
    np.testing.assert_allclose(plan.states[-1, :2], [0.4, 1.75], atol=bound)


@pytest.mark.parametrize("name", ["square_from_hover", "experiment_from_hover"])
def test_from_hover_the_first_input_is_about_zero(name, request):
    # u_0 = (v_tau(t_1) - v_tau(t_0)) / dt, the mean of p_tau'' over the first step,
    # which starts at 0: within max_jerk dt / 2 of the hover's zero command.
    plan = request.getfixturevalue(name)
    bound = plan.trajectory.max_jerk * plan.dt / 2
    assert np.linalg.norm(plan.inputs[0]) <= bound + 1e-12
    assert bound <= 0.015
    # Without the start acceleration the plan takes off with a step.
    legacy = request.getfixturevalue(name.replace("_from_hover", ""))
    assert np.linalg.norm(legacy.inputs[0]) > 0.25


@pytest.mark.parametrize("name", ["square_from_hover", "experiment_from_hover"])
def test_inputs_have_no_steps_from_hover_to_hover(name, request):
    # A whole flight from hover (command 0 before t_s) to the hover after the final
    # goal: every step, the take-off and the hover start included, is at most
    # max_jerk dt + the derived step slack, and the command ends at 0.
    plan = request.getfixturevalue(name)
    trajectory, dt = plan.trajectory, plan.dt
    steps = int(np.ceil((trajectory.end_time + 1.0) / dt))
    flight = simulate_tracking(trajectory, plan.states[0], start_time=0.0, horizon_steps=steps,
                               dt=dt)
    commands = np.vstack([np.zeros(2), flight.inputs])
    assert largest_step(commands) <= trajectory.max_jerk * dt + step_slack(flight)
    arrival = int(np.floor(trajectory.end_time / dt))
    assert largest_step(commands[arrival - 3:]) <= trajectory.max_jerk * dt + step_slack(flight)
    assert np.linalg.norm(flight.inputs[-1]) < 1e-3
    # The plan without the end condition stepped from its end acceleration to 0.
    legacy = request.getfixturevalue(name.replace("_from_hover", ""))
    assert trajectory.max_jerk <= 2.0 and largest_step(commands) < 0.03
    assert np.linalg.norm(legacy.inputs[0]) > 10 * largest_step(commands)


def test_inputs_are_the_pd_law_of_the_plain_loop(square):
    reference = simulate_tracking_loop(square.trajectory, square.states[0], start_time=0.0,
                                       horizon_steps=200, dt=1 / 40)
    np.testing.assert_allclose(square.inputs, reference.inputs, atol=1e-12)
    np.testing.assert_allclose(square.states, reference.states, atol=1e-12)
    # One step by hand: u_0 = abar_0 + K_P (p_tau - p) + K_D (v_tau - v) with p = p_tau.
    kp, kd = DEFAULT_GAINS
    abar = (square.planned_velocities[1] - square.planned_velocities[0]) / square.dt
    np.testing.assert_allclose(square.inputs[0], abar, atol=1e-14)
    k = 57
    expected = ((square.planned_velocities[k + 1] - square.planned_velocities[k]) / square.dt
                + kp * (square.planned_positions[k] - square.states[k, :2])
                + kd * (square.planned_velocities[k] - square.states[k, 2:]))
    np.testing.assert_allclose(square.inputs[k], expected, atol=1e-13)


def test_per_axis_gains_and_a_general_model():
    # Different gains per axis (and a model with an x-y coupling) use the full
    # 4-state operator; it must agree with the plain loop.
    trajectory = plan_trajectory((0.0, 0.0), (0.2, -0.1), SQUARE_GOALS, SQUARE_OBSTACLES,
                                 max_speed=0.75, clearance=0.1, vehicle_radius=0.05)
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 3] = 0.05
    model = LinearModel(A=A, B=np.vstack([np.zeros((2, 2)), np.eye(2)]),
                        G=np.vstack([np.eye(2), np.eye(2)]), C=np.eye(4))
    for gains, chosen in (((3.0, 2.5), None), (((4.0, 6.0), (4.0, 5.0)), None),
                          ((4.0, 4.0), model)):
        fast = simulate_tracking(trajectory, [0.0, 0.0, 0.2, -0.1], start_time=0.0,
                                 horizon_steps=120, dt=1 / 40, gains=gains, model=chosen)
        slow = simulate_tracking_loop(trajectory, [0.0, 0.0, 0.2, -0.1], start_time=0.0,
                                      horizon_steps=120, dt=1 / 40, gains=gains,
                                      model=chosen)
        np.testing.assert_allclose(fast.inputs, slow.inputs, atol=1e-11)
        np.testing.assert_allclose(fast.states, slow.states, atol=1e-12)


def test_start_off_the_plan_converges_to_it(square):
    # An initial state off the plan (not how replan calls it) converges under PD.
    offset = square.states[0] + np.array([0.05, -0.05, 0.0, 0.0])
    plan = simulate_tracking(square.trajectory, offset, start_time=0.0, horizon_steps=200,
                             dt=1 / 40)
    gap = np.linalg.norm(plan.states[:, :2] - plan.planned_positions, axis=1)
    assert gap[0] == pytest.approx(np.hypot(0.05, 0.05))
    assert gap[-1] < 0.01 * gap[0]


def test_input_at_holds_each_step(square):
    dt = square.dt
    np.testing.assert_array_equal(square.input_at(0.0), square.inputs[0])
    np.testing.assert_array_equal(square.input_at(3 * dt + 0.4 * dt), square.inputs[3])
    np.testing.assert_array_equal(square.input_at(4 * dt - 1e-13), square.inputs[4])
    np.testing.assert_array_equal(square.input_at(10.0), square.inputs[-1])
    with pytest.raises(ValueError, match="before the plan's start time"):
        square.input_at(-0.1)


def path_gap(later, earlier):
    """max over the later plan's path of the distance to the earlier plan's path."""
    ta = np.linspace(later.trajectory.start_time, later.trajectory.end_time, 400)
    tb = np.linspace(earlier.trajectory.start_time, earlier.trajectory.end_time, 8000)
    a, b = later.trajectory.evaluate(ta)[0], earlier.trajectory.evaluate(tb)[0]
    return np.sqrt(((a[:, None] - b[None]) ** 2).sum(axis=2)).min(axis=1).max()


@pytest.mark.parametrize("step", [40, 120, 199])
def test_replan_from_a_perturbed_state_continues_smoothly(square_from_hover, step):
    square = square_from_hover
    t = square.times[step]
    perturbation = np.array([0.01, -0.01, 0.01, 0.01])
    state = square.states[step] + perturbation
    goals = remaining_goals(SQUARE_GOALS, square, t, state[:2], 0.05)
    commanded = seam_acceleration(square, t)
    later = replan(state, goals, SQUARE_OBSTACLES, start_time=t, previous=square,
                   start_acceleration=commanded, **SQUARE, ladder=CONTINUE)
    # It starts at the measured state ...
    np.testing.assert_allclose(later.planned_positions[0], state[:2], atol=1e-14)
    np.testing.assert_allclose(later.planned_velocities[0], state[2:], atol=1e-14)
    # ... stays within about the perturbation (1.4 cm) of the old plan, in time ...
    times = np.linspace(t, square.trajectory.end_time + 1.0, 1000)
    gap = np.linalg.norm(later.trajectory.evaluate(times)[0]
                         - square.trajectory.evaluate(times)[0], axis=1)
    assert gap.max() < 0.02
    assert gap[-1] < 1e-12  # same final goal, same arrival time
    # ... the command continues without a step across the seam: the new first
    # input is within max_jerk dt / 2 of the old last one, and the old inputs
    # followed by the new ones step by at most max_jerk dt ...
    np.testing.assert_array_equal(commanded, square.inputs[step - 1])
    jerk = max(square.trajectory.max_jerk, later.trajectory.max_jerk)
    assert np.linalg.norm(later.inputs[0] - commanded) <= (
        later.trajectory.max_jerk * later.dt / 2 + step_slack(later))
    spliced = np.vstack([square.inputs[:step], later.inputs])
    assert largest_step(spliced) <= jerk * later.dt + max(step_slack(square), step_slack(later))
    # ... and it keeps its bounds.
    assert later.trajectory.max_speed <= 0.75
    assert later.trajectory.clearance_margin >= 0.0
    # From the exact nominal state it reproduces the old plan: to 1e-4 m (the
    # nominal's own tracking error) given p_tau''(t_s), to 3e-4 m given the held
    # input, which is the mean of p_tau'' over the step before (max_jerk dt / 2 off).
    for acceleration, bound in ((square.trajectory.evaluate([t])[2][0], 1e-4),
                                (commanded, 3e-4)):
        exact = replan(square.states[step], goals, SQUARE_OBSTACLES, start_time=t,
                       previous=square, start_acceleration=acceleration, **SQUARE, ladder=CONTINUE)
        assert np.linalg.norm(exact.trajectory.evaluate(times)[0]
                              - square.trajectory.evaluate(times)[0], axis=1).max() < bound
        assert exact.trajectory.end_time == pytest.approx(square.trajectory.end_time,
                                                          abs=1e-9)
    # Without the warm start the route is the same, but the timing is redone; the
    # seam is still continuous.
    fresh = replan(state, goals, SQUARE_OBSTACLES, start_time=t, start_acceleration=commanded,
                   **SQUARE)
    assert path_gap(fresh, square) < 0.1
    assert np.linalg.norm(fresh.inputs[0] - commanded) <= (
        fresh.trajectory.max_jerk * fresh.dt / 2 + step_slack(fresh))


def test_a_seam_without_start_acceleration_steps(square_from_hover):
    # The previous behaviour, for comparison: a fresh replan with a free start
    # acceleration steps at the seam.
    step = 120
    t = square_from_hover.times[step]
    state = square_from_hover.states[step] + np.array([0.01, -0.01, 0.01, 0.01])
    goals = remaining_goals(SQUARE_GOALS, square_from_hover, t, state[:2], 0.05)
    free = replan(state, goals, SQUARE_OBSTACLES, start_time=t, **SQUARE)
    seam = np.linalg.norm(free.inputs[0] - seam_acceleration(square_from_hover, t))
    assert seam > 0.1


def test_seam_acceleration_is_the_input_before_the_seam(square_from_hover):
    plan = square_from_hover
    np.testing.assert_array_equal(seam_acceleration(None, 3.0), np.zeros(2))
    np.testing.assert_array_equal(seam_acceleration(plan, plan.times[57]), plan.inputs[56])
    # Between samples and past the horizon it follows input_at.
    np.testing.assert_array_equal(seam_acceleration(plan, 1.01), plan.input_at(1.01 - plan.dt))
    np.testing.assert_array_equal(seam_acceleration(plan, 100.0), plan.inputs[-1])
    with pytest.raises(ValueError, match="plan_in_force must be an OpenLoopPlan"):
        seam_acceleration(plan.trajectory, 1.0)
    with pytest.raises(ValueError, match="before the plan's start time"):
        seam_acceleration(plan, 0.0)


@pytest.mark.parametrize("name", ["experiment", "experiment_from_hover"])
def test_experiment_replan_mid_detour(name, request):
    experiment = request.getfixturevalue(name)
    step = 12
    t = experiment.times[step]
    state = experiment.states[step] + np.array([0.02, 0.0, 0.0, 0.02])
    commanded = seam_acceleration(experiment, t) if name.endswith("hover") else None
    later = replan(state, [[0.4, 1.75]], [[0.4, 0.0, 0.2]], start_time=t,
                   previous=experiment, start_acceleration=commanded, **EXPERIMENT)
    assert later.trajectory.clearance_margin >= 0.0
    assert path_gap(later, experiment) < 0.03
    if commanded is not None:
        spliced = np.vstack([experiment.inputs[:step], later.inputs])
        jerk = max(experiment.trajectory.max_jerk, later.trajectory.max_jerk)
        assert largest_step(spliced) <= jerk * later.dt + max(step_slack(experiment), step_slack(later))


@pytest.mark.parametrize("arguments, message", [
    (dict(state=[0.0, np.nan, 0.0, 0.0]), "state must be finite"),
    (dict(state=[0.0, 0.0, 0.0]), r"state must have shape \(4,\)"),
    (dict(horizon_steps=0), "horizon_steps must be an integer >= 1"),
    (dict(horizon_steps=2.5), "horizon_steps must be an integer >= 1"),
    (dict(dt=0.0), "dt must be > 0"),
    (dict(gains=(4.0, -1.0)), "gains K_D must be > 0"),
    (dict(gains=(4.0,)), r"gains must be a pair \(K_P, K_D\)"),
    (dict(max_speed=0.0), "max_speed must be > 0"),
    (dict(goals=np.zeros((0, 2))), "goals must hold at least one goal"),
    (dict(goals=[[0.4, 0.05]]), r"goals\[0\] = \[0.4, 0.05\] is inside obstacle 0"),
    (dict(state=[0.4, -0.1, 0.0, 0.0]), "start_position .* is inside obstacle 0"),
    (dict(drag=(0.1, np.nan)), "drag must be finite"),
    (dict(start_acceleration=(np.nan, 0.0)), "start_acceleration must be finite"),
    (dict(jerk_limit=-1.0), "jerk_limit must be > 0"),
])
def test_replan_bad_input_names_it(arguments, message):
    call = dict(state=[0.4, -1.75, 0.0, 0.0], goals=[[0.4, 1.75]], start_time=0.0,
                **EXPERIMENT)
    call.update(arguments)
    state, goals = call.pop("state"), call.pop("goals")
    with pytest.raises(ValueError, match=message):
        replan(state, goals, [[0.4, 0.0, 0.2]], **call)


def test_simulate_tracking_rejects_a_non_plan():
    with pytest.raises(ValueError, match="trajectory must be a PlannedTrajectory"):
        simulate_tracking("p_tau", np.zeros(4), start_time=0.0, horizon_steps=10, dt=0.1)


def test_open_loop_plan_is_frozen(square):
    with pytest.raises(AttributeError):
        square.dt = 0.1
    with pytest.raises(ValueError):
        square.inputs[0, 0] = 1.0
