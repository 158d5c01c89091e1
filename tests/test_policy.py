"""The plant-agnostic core: Algorithm 1 driven without Drake's systems framework."""

import math
import subprocess
import sys

import numpy as np
import pytest

import drake_reach
from drake_reach.evaluation import evaluate_flight
from drake_reach.timing import ControllerGrid


def quiet(name="square"):
    """``name`` with no wind, no sensor noise, no injected actuator noise, the lag
    bounded as noise (so a double integrator with no lag is inside the tubes)."""
    return drake_reach.load_scenario(name).replace(
        uncertainty={"sensor": 1e-10, "input": 0.12**2, "wind": [0.0, 0.0], "gust": 0.0},
        schedule={"cascade_lag": "bounded"})


def fly_double_integrator(scenario, mode="safety-liveness"):
    """The README's loop: the core drives a plain-numpy double integrator, exactly
    integrated over each controller step (u held). Returns (policy, step, times,
    states (T, 12) in eq. 2's layout, commands (T, 2))."""
    policy = drake_reach.SelfTriggeredPolicy(scenario, mode)
    dt = scenario.dt
    x = np.array([*scenario.mission.start, 0.0, 0.0])       # [x, y, v_x, v_y]
    times, states, commands = [0.0], [x.copy()], []
    step = policy.start(x)
    k = 0
    while not step.done:
        while k * dt < step.measure_at:
            u = step.command(k * dt)
            x = np.concatenate([x[:2] + dt * x[2:] + 0.5 * dt**2 * u, x[2:] + dt * u])
            k += 1
            times.append(k * dt), states.append(x.copy()), commands.append(u)
        step = policy.check(step.measure_at, x)
    planar = np.array(states)
    full = np.zeros((len(planar), 12))
    full[:, [0, 1, 6, 7]] = planar
    commands = np.array(commands + [np.zeros(2)])
    return policy, step, np.array(times), full, commands


def test_the_core_imports_no_systems_framework():
    code = ("import sys, drake_reach; from drake_reach.policy import SelfTriggeredPolicy; "
            "SelfTriggeredPolicy('line', 'safety'); "
            "bad = [m for m in sys.modules if m.startswith('pydrake.systems')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_numpy_double_integrator_reaches_the_goal_inside_its_tubes():
    scenario = quiet("square")
    policy, step, times, states, commands = fly_double_integrator(scenario)
    assert step.done and step.outcome == "goal", step.outcome_reason
    # The same audits as a Drake flight's, on this loop's arrays.
    result = evaluate_flight(scenario, "safety-liveness", 0, policy.records, times, states,
                             commands=commands, player_times=times,
                             player_commands=commands, mission_time=times[-1],
                             wall_time=0.0, schedule=np.array(policy.state.rows))
    assert result.tube_samples_checked > 500
    assert result.tube_escapes == 0 and result.uncertified_time == 0.0
    assert not result.collided and result.liveness_violations == 0


def test_the_numpy_loop_checks_as_often_as_the_drake_flight():
    scenario = quiet("square")
    policy, *_ = fly_double_integrator(scenario)
    flown = drake_reach.simulate(scenario, "safety-liveness", 0)
    assert flown.outcome == "goal"
    assert abs(len(policy.records) - flown.checks) <= 1


def test_a_step_says_what_to_fly_until_the_next_check():
    policy = drake_reach.SelfTriggeredPolicy("line", "safety")
    step = policy.start([0.0, 0.0, 0.0, 0.0])
    assert not step.done and step.reason in ("collision", "horizon", "goal")
    assert step.measure_at == step.next_check_time          # t_r = 0
    assert step.plan is not None and step.tube is not None and step.decision is not None
    np.testing.assert_array_equal(step.command(0.0), step.plan.inputs[0])
    # The command is held for a whole step (zero-order hold), then the next input.
    dt = policy.settings.dt
    np.testing.assert_array_equal(step.command(0.999 * dt), step.plan.inputs[0])
    np.testing.assert_array_equal(step.command(dt), step.plan.inputs[1])


@pytest.mark.parametrize("bad, field", [
    ((3.0, [0.0, 0.0, 0.0]), "measurement"),
    ((3.0, [0.0, np.nan, 0.0, 0.0]), "measurement"),
    ((np.inf, [0.0, 0.0, 0.0, 0.0]), "time"),
    ((0.0, [0.0, 0.0, 0.0, 0.0]), "time"),
    ((-1.0, [0.0, 0.0, 0.0, 0.0]), "time"),
])
def test_bad_input_to_a_check_is_a_value_error_that_changes_nothing(bad, field):
    policy = drake_reach.SelfTriggeredPolicy("line", "safety")
    step = policy.start([0.0, 0.0, 0.0, 0.0])
    before = policy.state
    with pytest.raises(ValueError, match=field):
        policy.check(*bad)
    assert policy.state is before
    # The mission goes on as if the bad call had not been made.
    again = drake_reach.SelfTriggeredPolicy("line", "safety")
    again.start([0.0, 0.0, 0.0, 0.0])
    y = [*step.plan.states[5][:2], *step.plan.states[5][2:]]
    a, b = policy.check(step.measure_at, y), again.check(step.measure_at, y)
    assert a.measure_at == b.measure_at and a.reason == b.reason


def test_moving_obstacles_must_be_measured_at_every_check():
    policy = drake_reach.SelfTriggeredPolicy("crossing", "safety")
    with pytest.raises(ValueError, match="obstacles"):
        policy.start([0.0, 0.0, 0.0, 0.0])
    scenario = drake_reach.load_scenario("crossing")
    walker = scenario.obstacles[scenario.moving][:, :2]
    with pytest.raises(ValueError, match="obstacles"):
        policy.start([0.0, 0.0, 0.0, 0.0], obstacles=[[0.0, 0.0, 0.0]])
    step = policy.start([0.0, 0.0, 0.0, 0.0], obstacles=walker)
    assert step.record.obstacle_forecast is not None
    with pytest.raises(ValueError, match="obstacles must be None"):
        drake_reach.SelfTriggeredPolicy("line", "safety").start([0, 0, 0, 0], obstacles=walker)


def test_a_finished_mission_takes_no_more_checks():
    scenario = quiet("line")
    policy, step, *_ = fly_double_integrator(scenario, "safety")
    assert step.done and step.outcome == "goal"
    with pytest.raises(ValueError, match="over"):
        policy.check(step.record.measurement_time + 1.0, [2.0, 0.0, 0.0, 0.0])


def test_make_policy_picks_the_policy_of_each_mode():
    from drake_reach.settings import policy_settings

    scenario = drake_reach.load_scenario("line")
    kinds = {mode: type(drake_reach.make_policy(policy_settings(scenario, mode))).__name__
             for mode in ("open-loop", "safety", "safety-liveness", "periodic")}
    assert kinds == {"open-loop": "OpenLoopPolicy", "safety": "SelfTriggeredPolicy",
                     "safety-liveness": "SelfTriggeredPolicy", "periodic": "PeriodicPolicy"}
    with pytest.raises(ValueError, match="mode"):
        drake_reach.SelfTriggeredPolicy("line", "periodic")


def test_the_periodic_baseline_as_a_core_policy_checks_at_its_rate():
    from drake_reach.baselines import PeriodicPolicy

    policy = PeriodicPolicy("line", "periodic")
    step = policy.start([0.0, 0.0, 0.0, 0.0])
    period = 1.0 / policy.settings.timing.rate
    assert step.measure_at == period
    step = policy.check(step.measure_at, [0.0, 0.0, 0.0, 0.0])
    assert step.measure_at == 2 * period
    np.testing.assert_array_equal(step.command(period), step.command(period + 10.0))


# ----- the controller grid ------------------------------------------------------------

def test_grid_ticks_are_drakes_event_times():
    grid = ControllerGrid(1 / 40)
    for k in (0, 1, 7, 101, 663, 10_000):
        time = k * (1 / 40)
        assert grid.tick_of(time) == k and grid.time(k) == time
        assert grid.tick_of(math.nextafter(time, math.inf)) is None
        assert grid.first_tick_at_or_after(time) == k
        assert grid.first_tick_after(time) == k + 1
        assert grid.first_tick_at_or_after(math.nextafter(time, math.inf)) == k + 1
    assert grid.whole_steps(0.05) == 2 and grid.whole_steps(0.03) is None
    assert grid.phase(0.03) == pytest.approx(0.02)
    assert grid.measurement_time(40, 0.03) == pytest.approx(1.0 - 0.03, abs=1e-15)
    assert grid.measurement_time(40, 0.05) == 38 * (1 / 40)


# ----- the Drake block: exact check times, whatever else is in the Diagram -------------

def _flown_with(scenario, mode, seed, *extra):
    """Check times and measurements of a mission flown with ``extra(builder, parts)``
    adding blocks that only read ports."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    parts = drake_reach.add_mission(builder, scenario, mode, seed=seed)
    for add in extra:
        add(builder, parts)
    simulator = Simulator(builder.Build())
    drake_reach.configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    records = parts.scheduler.records(parts.scheduler.GetMyContextFromRoot(
        simulator.get_context()))
    return (np.array([r.measurement_time for r in records]),
            np.array([r.measurement for r in records]))


def _logger(period):
    def add(builder, parts):
        from pydrake.systems.primitives import LogVectorOutput

        LogVectorOutput(parts.quadrotor.GetOutputPort("state"), builder, period)
    return add


def _reader(builder, parts):
    # A LeafSystem that only reads ports, on its own periodic publish.
    from pydrake.systems.framework import LeafSystem

    class Reader(LeafSystem):
        def __init__(self):
            super().__init__()
            self.port = self.DeclareVectorInputPort("state", 12)
            self.DeclarePeriodicPublishEvent(1.0 / 7.0, 0.0, self._publish)

        def _publish(self, context):
            self.port.Eval(context)

    reader = builder.AddSystem(Reader())
    builder.Connect(parts.quadrotor.GetOutputPort("state"), reader.get_input_port())


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_passive_blocks_do_not_move_a_check(seed):
    # Loggers at 1/30 s and 1/100 s (periods that are not the controller's) and a
    # reader at 1/7 s change the integrator's steps; the checks are still exactly
    # at their ticks, and the same ones.
    scenario = drake_reach.load_scenario("square")
    times, measurements = _flown_with(scenario, "safety-liveness", seed)
    for extra in ([_logger(1 / 30)], [_logger(1 / 100)], [_reader]):
        other_times, other_measurements = _flown_with(scenario, "safety-liveness", seed,
                                                      *extra)
        np.testing.assert_array_equal(other_times, times)
        # The states agree to the integrator's accuracy (its steps differ).
        np.testing.assert_allclose(other_measurements, measurements, atol=1e-6)
    grid = ControllerGrid(scenario.dt)
    assert all(grid.tick_of(t) is not None for t in times)


@pytest.mark.slow
def test_a_compute_time_off_the_grid_measures_on_its_own_grid():
    # t_r = 0.03 s with dt = 1/40 s: each measurement at t_{s+1} - 0.03, exactly the
    # time of the scheduler's second periodic event (offset 0.02 s, period dt);
    # every plan still starts on the controller grid.
    scenario = drake_reach.load_scenario("square").replace(schedule={"compute_time": 0.03})
    result = drake_reach.simulate(scenario, "safety-liveness", 0)
    assert result.outcome == "goal" and result.uncertified_time == 0.0
    assert result.tube_escapes == 0 and result.forced_checks == 0
    grid = ControllerGrid(scenario.dt)
    phase = grid.phase(0.03)
    assert phase == pytest.approx(0.02)
    for record in result.records[1:]:
        start = grid.tick_of(record.plan_start_time)
        assert start is not None
        assert record.measurement_time == grid.measurement_time(start, 0.03)
        assert record.measurement_time == pytest.approx(record.plan_start_time - 0.03,
                                                        abs=1e-12)
    from drake_reach.mission import build_mission_diagram

    _, parts = build_mission_diagram(scenario, "safety-liveness", 0)
    assert parts.scheduler.policy.event_grids() == [(scenario.dt, 0.0),
                                                    (scenario.dt, phase)]


def test_a_segment_takes_over_from_its_start_and_drops_what_would_start_later():
    from drake_reach.segments import InputSegment, active_segment, take_over

    dt = 0.025
    old = InputSegment(0.0, dt, np.ones((40, 2)), hold_last=False)
    old_stop = InputSegment(0.5, dt, 2 * np.ones((20, 2)), hold_last=False)
    new = InputSegment(0.25, dt, 3 * np.ones((40, 2)), hold_last=False)
    segments = take_over((old, old_stop), new)
    assert segments == (old, new)                    # the later stop is gone
    assert active_segment(segments, 0.6) is new
    tie = InputSegment(0.25, dt, 4 * np.ones((40, 2)), hold_last=False)
    assert active_segment(take_over(segments, tie), 0.25) is tie   # last wins a tie
