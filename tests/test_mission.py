"""The mission Diagram (issue 5): events at computed times, the player's switch,
every mode to the goal, and Lemma 1 over seeds (no collision, no tube escape)."""

import math

import numpy as np
import pytest

from drake_reach.mission import build_mission_diagram, simulate
from drake_reach.planning import FALLBACK_LADDER, PlanAttempt
from drake_reach.scenario import load_scenario
from drake_reach.settings import MODES

SAFETY_SEEDS = range(20)


@pytest.fixture(scope="module")
def square():
    return load_scenario("square")


@pytest.fixture(scope="module")
def flights(square):
    cache = {}

    def fly(mode, seed=0, scenario=None):
        key = (mode, seed, id(scenario))
        if key not in cache:
            cache[key] = simulate(square if scenario is None else scenario, mode, seed)
        return cache[key]

    return fly


@pytest.mark.parametrize("mode", MODES)
def test_every_mode_flies_square_to_its_goal(flights, mode):
    result = flights(mode)
    final_goal = result.scenario.mission.goals[-1]
    if mode == "open-loop":
        # Open loop flies its one plan to the end, which is at the goal; where the
        # vehicle ends up is the drift of Table I row 1, not a guarantee.
        plan = result.records[0].plan
        np.testing.assert_allclose(plan.planned_positions[-1], final_goal, atol=1e-9)
        assert result.mission_time >= plan.trajectory.end_time
        return
    assert result.goal_reached
    # The last check measured within lambda_g of the final goal, and the vehicle is
    # there up to the sensor noise.
    assert np.linalg.norm(result.records[-1].measurement[:2] - final_goal) <= 0.05
    assert np.linalg.norm(result.states[-1, :2] - final_goal) <= 0.05 + 0.01 + 1e-6


def test_open_loop_checks_once_and_periodic_at_the_rate(flights):
    assert flights("open-loop").checks == 1
    periodic = flights("periodic")
    expected = periodic.mission_time * periodic.scenario.schedule.rate
    assert abs(periodic.checks - expected) <= 2
    np.testing.assert_allclose(np.diff(periodic.check_times), 1.0 / 40.0, atol=1e-6)


@pytest.mark.parametrize("mode", ["safety", "safety-liveness"])
def test_check_events_fire_at_the_decided_times(flights, mode):
    result = flights(mode)
    records = result.records
    assert len(records) >= 3
    t_r = result.scenario.schedule.compute_time
    for previous, record in zip(records, records[1:]):
        assert abs(record.measurement_time - (previous.next_time - t_r)) <= 1e-6
        # The new plan and tube start exactly at the decided t_{s+1}.
        assert record.plan_start_time == pytest.approx(previous.next_time, abs=1e-12)


def test_decided_check_times_come_from_eq6(flights):
    for record in flights("safety-liveness").records:
        if record.decision is None:
            continue
        decided = record.decision.next_time
        # The scheduler may only check earlier than eq. 6 (at the final goal's
        # arrival), never later.
        assert record.next_time <= decided + 1e-9
        assert record.decision.reason in ("collision", "deviation", "horizon")
        assert record.reason == ("goal" if record.next_time < decided - 1e-9
                                 else record.decision.reason)


def test_player_switches_exactly_when_the_new_plan_starts(flights):
    result = flights("safety-liveness", 3)
    # The player's output is logged at every integrator step, and the steps end on
    # every tick (about one step per tick). A log at time t records the value
    # before that instant's events, so the old plan's input is still logged at
    # t_{s+1} itself and the new plan's first input from the next step on, up to
    # the next tick t_{s+1} + dt included.
    records = [r for r in result.records if r.plan is not None]
    times, values = result.player_times, result.player_commands
    dt = result.scenario.dt
    switches = 0
    for previous, record in zip(records, records[1:]):
        start = record.plan_start_time
        first_step = np.flatnonzero((times > start + 1e-9) & (times < start + dt + 1e-9))
        at_start = np.flatnonzero(np.abs(times - start) < 1e-9)
        assert len(first_step) and len(at_start)
        np.testing.assert_allclose(values[first_step], np.repeat(
            record.plan.inputs[:1], len(first_step), axis=0), atol=1e-12)
        np.testing.assert_allclose(values[at_start[-1]],
                                   previous.plan.input_at(start - 0.5 * dt), atol=1e-12)
        switches += 1
    assert switches >= 2


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["safety", "safety-liveness"])
def test_lemma_1_holds_over_seeds(flights, mode):
    worst_drift = 0.0
    for seed in SAFETY_SEEDS:
        result = flights(mode, seed)
        assert not result.collided, f"seed {seed}: min clearance {result.min_clearance}"
        assert result.tube_escapes == 0, f"seed {seed}: {result.tube_escapes} escapes"
        assert result.tube_samples_checked > 100
        assert result.forced_checks == 0
        assert result.goal_reached
        worst_drift = max(worst_drift, result.max_drift)
        if mode == "safety-liveness":
            assert result.max_drift <= result.scenario.schedule.deviation
            assert result.liveness_violation_time == 0.0
    assert worst_drift > 0.0


def test_open_loop_drifts_most_and_periodic_least(flights):
    drifts = {mode: flights(mode).max_drift for mode in MODES}
    assert drifts["open-loop"] == max(drifts.values())
    assert drifts["periodic"] == min(drifts.values())


def test_compute_time_is_handled_soundly(square):
    t_r = 0.03  # not a multiple of dt: the propagation starts mid-step
    scenario = square.replace(schedule={"compute_time": t_r})
    result = simulate(scenario, "safety-liveness", seed=1)
    records = result.records
    assert len(records) >= 3
    for previous, record in zip(records, records[1:]):
        assert abs(record.measurement_time - (previous.next_time - t_r)) <= 1e-6
        assert record.plan_start_time == pytest.approx(previous.next_time, abs=1e-12)
        if record.initial_set is not None:
            # The tube starts from the measured set propagated over t_r: larger than
            # eps(y, N_x), and centred away from y (the vehicle moved meanwhile).
            assert np.trace(record.initial_set.shape) > np.trace(scenario.uncertainty.sensor)
    assert result.tube_escapes == 0 and not result.collided and result.goal_reached


@pytest.mark.slow
def test_measured_compute_time_rounds_up_to_steps(square):
    scenario = square.replace(schedule={"compute_time": "measured"})
    result = simulate(scenario, "safety", seed=2)
    dt = scenario.dt
    for previous, record in zip(result.records, result.records[1:]):
        gap = previous.next_time - record.measurement_time
        if previous.reason == "deadline":
            # A missed deadline (CPU time is what it is): the retry measures at
            # the tick it named, as soon as the computation is over.
            assert 0.0 <= gap <= 1e-6
            continue
        steps = gap / dt
        assert gap >= dt - 1e-6 and abs(steps - round(steps)) < 1e-3
    assert result.tube_escapes == 0 and result.goal_reached


def test_graph_holds_the_five_blocks_and_their_connections(square):
    diagram, parts = build_mission_diagram(square, "safety-liveness", seed=0)
    names = {system.get_name() for system in diagram.GetSystems()}
    assert {"quadrotor", "wind", "cascade", "player", "scheduler"} <= names
    edges = {(out_system.get_name(), out_system.get_output_port(out_index).get_name(),
              in_system.get_name(), in_system.get_input_port(in_index).get_name())
             for (in_system, in_index), (out_system, out_index)
             in diagram.connection_map().items()}
    expected = {
        ("wind", "wind", "quadrotor", "wind"),
        ("cascade", "rotor_speeds_squared", "quadrotor", "rotor_speeds_squared"),
        ("quadrotor", "state", "cascade", "state"),
        ("quadrotor", "state", "sensor", "state"),
        ("sensor", "measurement", "scheduler", "measurement"),
        ("scheduler", "plan", "player", "plan"),
    }
    assert expected <= edges
    # The player reaches the cascade through the actuator-noise adder.
    assert ("player", "acceleration", "acceleration_command", "u0") in edges
    assert ("acceleration_command", "sum", "cascade", "acceleration_command") in edges
    dot = diagram.GetGraphvizString(max_depth=1)
    for block in ("quadrotor", "wind", "cascade", "player", "scheduler"):
        assert block in dot


def test_bad_mode_and_seed(square):
    with pytest.raises(ValueError, match="mode must be one of"):
        simulate(square, "sometimes", 0)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        simulate(square, "safety", -1)


def test_summary_has_the_json_keys(flights):
    summary = flights("safety").summary()
    for key in ("scenario", "mode", "seed", "checks", "check_times_s", "max_drift_m",
                "min_clearance_m", "collided", "liveness_violations", "tube_escapes",
                "forced_checks", "goal_reached", "mission_time_s", "compute_time_s"):
        assert key in summary
    assert summary["checks"] == len(summary["check_times_s"])
    assert math.isfinite(summary["max_drift_m"])


def test_every_plan_reports_its_rung_of_the_fallback_ladder(flights):
    # The scheduler plans from planning.FALLBACK_LADDER for every mode; the first
    # plan has nothing to continue (fresh rung), later ones continue the plan in
    # force or re-time it, whichever arrives first.
    for mode in MODES:
        records = flights(mode).records
        attempts = [record.plan_attempt for record in records if record.plan is not None]
        assert attempts and all(attempt in FALLBACK_LADDER for attempt in attempts), mode
        assert records[0].plan_attempt == PlanAttempt(1.0, 1.0, warm=False), mode
        assert all(record.plan_attempt is None for record in records if record.plan is None)
    attempts = [record.plan_attempt for record in flights("safety-liveness").records[1:]
                if record.plan is not None]
    assert {attempt.warm for attempt in attempts} == {True, False}
