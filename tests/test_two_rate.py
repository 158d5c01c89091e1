"""Two-rate sensing and the per-tick monitor (drake_reach.two_rate): the policies'
ticks in a plain loop, and flights of the mission Diagram (tube escapes at and
between samples, the commands the policy knows against the ones flown, the
monitor's check one tick after the measurement that proves a fault)."""

import math

import numpy as np
import pytest

import drake_reach
from drake_reach import make_policy
from drake_reach.evaluation import held_values
from drake_reach.experiments import apply_overrides
from drake_reach.policy import SelfTriggeredPolicy
from drake_reach.records import REASON_MONITOR
from drake_reach.scenario import load_scenario
from drake_reach.settings import policy_settings
from drake_reach.tick_monitor import LaggedVelocity, window_bounds, window_violated
from drake_reach.two_rate import TwoRatePolicy, VelocityMonitoredPolicy, velocity_set

TWO_RATE = {"schedule.sensing": "two-rate", "uncertainty.velocity_sensor": 1e-4}
MONITORED = {"uncertainty.velocity_sensor": 1e-4}


def _settings(overrides, mode="safety-liveness", name="square"):
    return policy_settings(apply_overrides(load_scenario(name), overrides), mode)


def _started(overrides, **changes):
    policy = make_policy(_settings({**overrides, **changes}))
    y0 = np.r_[load_scenario("square").mission.start, 0.0, 0.0]
    return policy, policy.advance(policy.initial_state(), 0.0, y0)


def _observe_nominal(policy, state, ticks):
    """Ticks 0 .. ticks - 1 measured on the tube's nominal velocities."""
    for k in range(ticks):
        state = policy.observe(state, policy.grid.time(k), state.records[-1].tube.centers[k, 2:4])
    return state


@pytest.mark.parametrize("overrides, kind", [({}, SelfTriggeredPolicy),
                                             (MONITORED, VelocityMonitoredPolicy),
                                             (TWO_RATE, TwoRatePolicy)])
def test_make_policy_picks_the_sensing(overrides, kind):
    policy = make_policy(_settings(overrides))
    assert type(policy) is kind
    assert policy.observes_velocity == (kind is not SelfTriggeredPolicy)
    # The baselines measure no velocity per tick.
    assert not make_policy(_settings(overrides, mode="periodic")).observes_velocity


def test_the_two_rate_core_imports_no_systems_framework():
    import subprocess
    import sys

    code = ("import sys, numpy as np; from drake_reach.experiments import apply_overrides; "
            "from drake_reach.scenario import load_scenario; "
            "from drake_reach.settings import policy_settings; "
            "from drake_reach.policy import make_policy; "
            "s = apply_overrides(load_scenario('line'), {'schedule.sensing': 'two-rate', "
            "'uncertainty.velocity_sensor': 1e-4}); p = make_policy(policy_settings(s, "
            "'safety')); state = p.advance(p.initial_state(), 0.0, np.zeros(4)); "
            "state = p.observe(state, 0.0, np.zeros(2)); "
            "bad = [m for m in sys.modules if m.startswith('pydrake.systems')]; "
            "print(type(p).__name__, bad); sys.exit(1 if bad or type(p).__name__ != "
            "'TwoRatePolicy' else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_policy_without_a_channel_observes_nothing():
    policy = make_policy(_settings({}))
    with pytest.raises(ValueError, match="has no velocity channel"):
        policy.observe(policy.initial_state(), 0.0, np.zeros(2))


def test_ticks_are_observed_in_order():
    policy, state = _started(TWO_RATE)
    with pytest.raises(ValueError, match="time must be the next tick, 0.0 s"):
        policy.observe(state, policy.grid.time(1), np.zeros(2))
    with pytest.raises(ValueError, match="velocity must have shape"):
        policy.observe(state, 0.0, np.zeros(3))
    # A check before its tick's velocity was observed is refused.
    with pytest.raises(ValueError, match="observe every tick before a check"):
        policy.advance(state, policy.grid.time(1), state.records[-1].measurement)


@pytest.mark.parametrize("overrides", [MONITORED, TWO_RATE])
def test_a_contradicting_velocity_moves_the_check_to_the_next_tick(overrides):
    policy, state = _started(overrides)
    state = _observe_nominal(policy, state, 20)
    assert state.next_measurement_time > policy.grid.time(21)
    assert sum(r.velocity_violations + r.input_violations for r in state.records) == 0
    nominal = state.records[-1].tube.centers[20, 2:4]
    state = policy.observe(state, policy.grid.time(20), nominal + [0.5, 0.0])
    record = state.records[-1]
    assert state.next_measurement_time == policy.grid.time(21)
    # Both tests see it (a 0.5 m/s jump in one tick); the velocity set names it.
    assert record.monitor_alarm == "velocity" and record.velocity_violations == 1
    assert record.input_violations == 1
    assert record.reason == "monitor" and state.rows[-1][4] == REASON_MONITOR
    # The monitor's check (at the next tick, before that tick's velocity is read)
    # responds as for wind: U and the wind bound inflated.
    y = np.r_[record.tube.centers[21, :2], nominal + [0.5, 0.0]]
    checked = policy.advance(state, policy.grid.time(21), y)
    assert checked.records[-1].assumption_violation and checked.records[-1].inflation == 4.0
    assert checked.ticks.alarm is None


def test_counting_only_leaves_the_schedule():
    policy, state = _started(TWO_RATE, **{"schedule.monitor": "count"})
    state = _observe_nominal(policy, state, 20)
    scheduled = state.next_measurement_time
    nominal = state.records[-1].tube.centers[20, 2:4]
    state = policy.observe(state, policy.grid.time(20), nominal + [0.5, 0.0])
    assert state.next_measurement_time == scheduled
    assert state.records[-1].velocity_violations == 1 and state.records[-1].monitor_alarm is None


def test_an_input_error_beyond_u_is_seen_within_the_windows():
    # Velocities that gain 0.5 m/s^2 on the nominal: far beyond U, and seen once
    # the velocity's excess passes the sensor's 2 r_V = 0.02 m/s.
    policy, state = _started(MONITORED)
    state = _observe_nominal(policy, state, 10)
    centers = state.records[-1].tube.centers
    for k in range(10, 20):
        excess = 0.5 * (k - 9) * policy.grid.dt
        state = policy.observe(state, policy.grid.time(k), centers[k, 2:4] + [excess, 0.0])
        if state.ticks.alarm is not None:
            break
    assert state.ticks.alarm == "input" and state.records[-1].input_violations == 1
    assert 0.5 * (k - 9) * policy.grid.dt > 0.02 - 1e-12


# --- flights of the mission Diagram ---------------------------------------------------


@pytest.mark.parametrize("uncertainty, schedule, fragment", [
    ("", 'sensing = "two-rate"', "uncertainty.velocity_sensor is required with "
                                 'schedule.sensing = "two-rate"'),
    ("velocity_sensor = -1e-4", 'sensing = "two-rate"', "uncertainty.velocity_sensor must be "
                                                        ">= 0"),
    ("velocity_sensor = [[1e-4, 0.0], [0.0, -1e-4]]", "", "uncertainty.velocity_sensor must "
                                                          "be positive semidefinite"),
    ("velocity_sensor = 1e-2", 'sensing = "two-rate"', "uncertainty.velocity_sensor has a "
                                                       "semi-axis of 0.1 m/s"),
    ("velocity_sensor = 1e6", "", "uncertainty.velocity_sensor must have semi-axes of at most"),
    ("velocity_sensor = 1e-4", 'sensing = "two-rate"\nvelocity_gain = 45',
     "schedule.velocity_gain = 45 /s"),
    ("velocity_sensor = 1e-4", 'sensing = "both"', "schedule.sensing must be one of"),
])
def test_bad_velocity_sensing_exits_2_with_one_line_naming_the_key(tmp_path, capsys,
                                                                     uncertainty, schedule,
                                                                     fragment):
    from drake_reach import cli
    from helpers import MINIMAL

    text = MINIMAL.replace("wind = [0.01, 0.01]", f"wind = [0.01, 0.01]\n{uncertainty}")
    text = text.replace("deviation = 0.25", f"deviation = 0.25\n{schedule}")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert cli.main(["simulate", str(path), "--mode", "safety-liveness"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith(f"drake-reach: error: {path}: ")
    assert fragment in captured.err and "Traceback" not in captured.err


@pytest.fixture(scope="module")
def two_rate_flight():
    from pydrake.systems.analysis import Simulator

    from drake_reach.mission import build_mission_diagram, configure_simulator, \
        evaluate_mission

    scenario = apply_overrides(load_scenario("square"), TWO_RATE)
    diagram, parts = build_mission_diagram(scenario, "safety-liveness", 0)
    simulator = Simulator(diagram)
    configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    context = simulator.get_context()
    state = parts.scheduler.policy_state(parts.scheduler.GetMyContextFromRoot(context))
    return evaluate_mission(parts, context), state


@pytest.mark.slow
def test_a_two_rate_flight_keeps_its_tubes(two_rate_flight):
    result, _ = two_rate_flight
    assert result.outcome == "goal" and result.checks == 5
    assert result.tube_samples_checked > 2000 and result.tube_escapes == 0
    assert result.uncertified_time == 0.0 and result.liveness_violations == 0
    assert not result.collided
    # No false alarm in flight, and none afterwards from the true velocities.
    assert result.input_violations == result.velocity_violations == 0
    assert result.input_bound_violations == 0
    assert all(r.velocity_tube is not None for r in result.records if r.plan is not None)


@pytest.mark.slow
def test_the_policy_knows_the_commands_flown_bit_for_bit(two_rate_flight):
    result, state = two_rate_flight
    dt = result.scenario.dt
    flown = state.ticks.flown
    first = state.ticks.tick - len(flown)
    held = held_values(dt * np.arange(first, first + len(flown)), dt, result.player_times,
                       result.player_commands)
    np.testing.assert_array_equal(held, flown)
    # The feedback moved them off the plan: they are not the player's inputs.
    assert np.max(np.abs(np.diff(flown, axis=0))) > 0.0


def _replayed_alarm(result, record_index, tick):
    """The window test at ``tick`` for the plan of ``records[record_index]``,
    rebuilt from the log: the true velocity plus the sensor's noise stream, and
    the commands flown (the feedback's output) read inside their steps."""
    from drake_reach.mission import _velocity_sensor_seed
    from drake_reach.settings import lag_model, planning_model
    from drake_reach.velocity_sensor import VelocitySensor

    scenario = result.scenario
    dt = scenario.dt
    sensor = VelocitySensor(shape=1e-4, period=dt, seed=_velocity_sensor_seed(result.seed))
    measured = [result.states[np.flatnonzero(np.abs(result.times - k * dt) < 1e-9)[-1], 6:8]
                + sensor.noise(k) for k in range(tick + 1)]
    commands = held_values(dt * np.arange(tick), dt, result.player_times,
                           result.player_commands)
    record = result.records[record_index]
    model = planning_model(scenario)
    lagged = LaggedVelocity(model, dt, lag_model(scenario))
    start = int(round(record.plan_start_time / dt))
    lag_state, predictions = np.zeros(lagged.lag_size), np.zeros((0, 2))
    for k in range(tick):
        increment, lag_state = lagged.step(lag_state, commands[k])
        if k >= start:
            predictions = np.vstack([lagged.transition @ measured[k] + increment,
                                     predictions @ lagged.transition.T + increment])
    bounds = window_bounds(model, dt, record.input_shape,
                           record.inflation * scenario.wind_bound_shape(), 1e-4 * np.eye(2),
                           scenario.schedule.reach_sets)
    return window_violated(bounds, measured[tick], predictions[:bounds.steps])


@pytest.mark.slow
def test_the_monitor_checks_one_tick_after_the_measurement_that_proves_a_fault():
    # A 2 m/s wind from t = 1 s (the bound is 0.014 m/s), flown with the monitor
    # in position sensing: the input windows see it, the check comes at the next
    # tick, and no tick before the alarm's would have raised it.
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from drake_reach.mission import add_mission, configure_simulator, evaluate_mission

    scenario = apply_overrides(load_scenario("square"), MONITORED)
    wind = TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        [0.0, 1.0, 100.0], np.array([[0.01, 2.0, 2.0], [0.01, -2.0, -2.0]])))
    builder = DiagramBuilder()
    parts = add_mission(builder, scenario, "safety-liveness", seed=0, wind=wind)
    simulator = Simulator(builder.Build())
    configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(2.0)
    result = evaluate_mission(parts, simulator.get_context())
    dt = scenario.dt
    index = next(i for i, r in enumerate(result.records) if r.monitor_alarm is not None)
    check = result.records[index + 1]
    assert result.records[index].monitor_alarm == "input" and check.assumption_violation
    tick = int(round(check.measurement_time / dt)) - 1
    assert 1.0 < tick * dt <= 1.25
    assert _replayed_alarm(result, index, tick)
    start = int(round(result.records[index].plan_start_time / dt))
    assert not any(_replayed_alarm(result, index, k) for k in range(start + 1, tick))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3))
def test_two_rate_flights_under_worst_case_disturbances_keep_their_tubes(seed):
    from drake_reach.mission import simulate

    scenario = apply_overrides(load_scenario("square"), {**TWO_RATE, "faults.adversarial": True})
    result = simulate(scenario, "safety-liveness", seed)
    assert result.tube_samples_checked > 2000 and result.tube_escapes == 0
    assert result.uncertified_time == 0.0 and not result.collided
    assert result.input_violations == 0 and result.velocity_violations == 0
    assert result.outcome == "goal" and math.isfinite(result.mission_time)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(2))
def test_a_two_rate_abort_ends_at_rest_on_a_stop_flown_with_the_loop_closed(seed):
    # A 0.1 s compute overrun at t_r = 0 makes the second check and its retry miss
    # their deadlines; with the stop reserve the stop of the plan in force is
    # certified to rest. Under worst-case disturbances it is flown with the
    # velocity loop closed, its closed-loop tube (the plan's own, continued)
    # holds, and the vehicle ends at rest short of the obstacles.
    from drake_reach.evaluation import held_values
    from drake_reach.records import flown_plans

    scenario = apply_overrides(load_scenario("square"), {
        **TWO_RATE, "faults.compute_overrun": 0.1, "schedule.stop_reserve": True,
        "faults.adversarial": True})
    result = drake_reach.simulate(scenario, "safety-liveness", seed)
    assert result.outcome == "aborted" and "certified clear" in result.outcome_reason
    flown = flown_plans(result.records)
    stop = flown[-1]
    assert stop.contingency and stop.velocity_tube is not None
    # The stop's tube is its plan's continued: from the plan's initial set through
    # the plan's inputs to the branch (its U covers the lag of the whole sequence).
    plan = next(p for p in reversed(flown) if not p.contingency)
    k = int(round((stop.plan_start_time - plan.plan_start_time) / scenario.dt))
    assert stop.initial_set is plan.initial_set and k > 0
    np.testing.assert_allclose(stop.tube.centers[0], plan.tube.centers[k], atol=1e-9)
    # Its velocity sets are indexed as its tube is, from the branch; the true
    # velocities plus the sensor's noise stream never contradict them.
    assert stop.velocity_tube.tube.times[0] == stop.plan_start_time
    from drake_reach.mission import _velocity_sensor_seed
    from drake_reach.velocity_loop import velocity_contradicts
    from drake_reach.velocity_sensor import VelocitySensor

    sensor = VelocitySensor(shape=1e-4, period=scenario.dt, seed=_velocity_sensor_seed(seed))
    branch = int(round(stop.plan_start_time / scenario.dt))
    for j in range(int(round((stop.certified_until - stop.plan_start_time) / scenario.dt))):
        row = np.flatnonzero(np.abs(result.times - (branch + j) * scenario.dt) < 1e-9)[-1]
        measured = result.states[row, 6:8] + sensor.noise(branch + j)
        assert not velocity_contradicts(velocity_set(stop, j), measured, 1e-4 * np.eye(2)), j
    # The feedback flies with the stop: the commands are not the stop's inputs.
    dt = scenario.dt
    ticks = stop.plan_start_time + dt * np.arange(len(stop.plan.inputs))
    commands = held_values(ticks, dt, result.player_times, result.player_commands)
    assert np.max(np.abs(commands - stop.plan.inputs)) > 1e-4
    assert result.tube_escapes == 0 and result.uncertified_time == 0.0
    assert not result.collided and result.min_clearance > 0.2
    assert np.linalg.norm(result.states[-1, 6:8]) < 0.05
    assert result.input_violations == result.velocity_violations == 0


@pytest.mark.slow
def test_a_check_the_monitor_moved_earlier_drops_the_old_plans_stop():
    # A 0.3 /s drag the model lacks, watched by the monitor: its alarms move checks
    # before the t_{s+1} their plan was scheduled with. The new plan replaces the
    # old one and the stop that would have branched at that t_{s+1}: at every tick
    # the command flown is the recorded plan's in force (records.flown_plans).
    from drake_reach.evaluation import held_values
    from drake_reach.records import flown_plans

    scenario = apply_overrides(load_scenario("square"), {
        **MONITORED, "vehicle.velocity_drag": [0.3, 0.3], "model.velocity_drag": [0.0, 0.0]})
    result = drake_reach.simulate(scenario, "safety-liveness", 0)
    assert result.check_reasons.count("monitor") >= 2
    dt = scenario.dt
    plans = flown_plans(result.records)
    ticks = np.arange(round(result.mission_time / dt))
    held = held_values(ticks * dt, dt, result.player_times, result.player_commands)
    for tick in ticks:
        plan = [p for p in plans if p.plan_start_time <= tick * dt + 1e-9][-1]
        k = tick - round(plan.plan_start_time / dt)
        expected = plan.plan.inputs[k] if k < len(plan.plan.inputs) else np.zeros(2)
        np.testing.assert_array_equal(held[tick], expected, err_msg=f"tick {tick}")
    assert result.tube_escapes == 0
