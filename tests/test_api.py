"""Build your own diagram (issue 10): add_mission into a caller's builder, the
schedule port, configure_simulator + evaluate_mission giving what simulate gives."""

import math

import numpy as np
import pytest

SCHEDULE_CASES = [("square", "safety-liveness", 0), ("line", "periodic", 1)]


def test_public_names_are_exported():
    import drake_reach
    from drake_reach import (MissionConfig, MissionParts, PolicySettings, ScheduleConfig,  # noqa: F401
                             UncertaintyConfig, VehicleConfig, add_mission,
                             configure_simulator, evaluate_mission)

    for name in ("MissionConfig", "ScheduleConfig", "UncertaintyConfig", "VehicleConfig",
                 "MissionParts", "PolicySettings", "add_mission", "configure_simulator",
                 "evaluate_mission", "mission_wind"):
        assert name in drake_reach.__all__
    assert MissionConfig.__module__ == "drake_reach.scenario"


def _fly_own_diagram(scenario, mode, seed, *, own_wind):
    """The "Done when" script: only drake_reach and pydrake."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    import drake_reach

    builder = DiagramBuilder()
    wind = drake_reach.mission_wind(scenario, seed) if own_wind else None
    parts = drake_reach.add_mission(builder, scenario, mode, seed=seed, wind=wind)
    if own_wind:
        assert parts.wind is wind
    state_log = LogVectorOutput(parts.plant.GetOutputPort("state"), builder)
    schedule_log = LogVectorOutput(parts.scheduler.GetOutputPort("schedule"), builder)
    simulator = Simulator(builder.Build())
    drake_reach.configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    context = simulator.get_context()
    return (drake_reach.evaluate_mission(parts, context), state_log.FindLog(context),
            schedule_log.FindLog(context))


@pytest.mark.slow
@pytest.mark.parametrize("scenario, mode, seed", [
    ("square", "safety-liveness", 0), ("line", "open-loop", 2), ("line", "periodic", 1)])
def test_own_diagram_gives_what_simulate_gives(scenario, mode, seed):
    from drake_reach import simulate

    reference = simulate(scenario, mode, seed)
    for own_wind in (False, True):
        result, state_log, _ = _fly_own_diagram(scenario, mode, seed, own_wind=own_wind)
        assert result.checks == reference.checks
        np.testing.assert_array_equal(result.check_times, reference.check_times)
        assert result.max_drift == reference.max_drift
        assert result.check_reasons == reference.check_reasons
        assert result.mission_time == reference.mission_time
        assert result.goal_reached == reference.goal_reached
        assert result.tube_escapes == reference.tube_escapes
        np.testing.assert_array_equal([r.measurement_time for r in result.records],
                                      [r.measurement_time for r in reference.records])
        # The caller's own logger sees the flight the evaluation saw.
        np.testing.assert_array_equal(state_log.data().T, result.states)
    if mode != "open-loop":
        assert reference.goal_reached


@pytest.mark.slow
@pytest.mark.parametrize("scenario, mode, seed", SCHEDULE_CASES)
def test_logged_schedule_shows_exactly_the_check_times(scenario, mode, seed):
    from drake_reach.scheduler import (REASON_CODES, SCHEDULE_CHECKS, SCHEDULE_NEXT_CHECK,
                                       SCHEDULE_REASON)

    result, _, log = _fly_own_diagram(scenario, mode, seed, own_wind=False)
    times, values = log.sample_times(), log.data()
    assert result.checks >= 5
    # Each check writes the time of the next one: the logged next-check times are
    # the later checks' times, exactly, in order.
    next_checks = values[SCHEDULE_NEXT_CHECK]
    changes = np.flatnonzero(np.diff(next_checks) != 0) + 1
    logged = np.concatenate([next_checks[:1], next_checks[changes]])
    logged = logged[np.isfinite(logged)]
    np.testing.assert_array_equal(logged, result.check_times[1:])
    # The log at t = 0 already holds the initial check's schedule; the mission's
    # last check ends the simulation before a logger sees its update.
    assert times[0] == 0.0 and values[SCHEDULE_CHECKS, 0] == 1
    counts = values[SCHEDULE_CHECKS]
    assert counts[-1] == result.checks - 1
    dt = result.scenario.dt
    for k in range(2, result.checks):
        first = np.flatnonzero(counts == k)[0]
        # The first sample with k checks follows the k-th check within a step (the
        # integrator takes about one step per tick, so often exactly one tick); the
        # sample before it is at or before the check (a logger at t shows the value
        # before that instant's events).
        # (1e-12: a periodic tick k * period and its grid time k * dt differ by an ulp)
        assert 0 < times[first] - result.check_times[k - 1] <= dt + 1e-12
        assert times[first - 1] <= result.check_times[k - 1] + 1e-12
        assert values[SCHEDULE_REASON, first] == REASON_CODES[result.next_check_reasons[k - 1]]
    # Checks are exactly on the controller grid (the periodic baseline's on its
    # own, 1 / rate): Drake's periodic event times k * period.
    grid = 1.0 / result.scenario.schedule.rate if mode == "periodic" else dt
    np.testing.assert_array_equal(result.check_times, np.round(result.check_times / grid) * grid)


@pytest.mark.slow
def test_schedule_holds_t_c_and_t_d_of_each_check():
    from drake_reach import simulate
    from drake_reach.scheduler import REASON_NAMES

    seen = set()
    for mode in ("safety", "safety-liveness"):
        result = simulate("square", mode, 0)
        seen |= set(result.next_check_reasons)
        _check_schedule_of(result, REASON_NAMES)
    # Both of eq. 6's reasons occur (t_c in safety, t_d in safety-liveness).
    assert {"collision", "deviation"} <= seen


def _check_schedule_of(result, REASON_NAMES):
    assert len(result.next_check_reasons) == len(result.check_collision_times) == result.checks
    assert set(result.next_check_reasons) <= set(REASON_NAMES.values())
    assert result.next_check_reasons[-1] == "end" and math.isinf(result.next_check_times[-1])
    # Why each check was made is why the check before it scheduled it.
    assert result.check_reasons == ("start",) + result.next_check_reasons[:-1]
    for record, reason, t_c, t_d, next_time in zip(
            result.records, result.next_check_reasons, result.check_collision_times,
            result.check_deviation_times, result.next_check_times):
        if record.decision is None:
            assert math.isnan(t_c) and math.isnan(t_d)
            continue
        decision = record.decision
        assert t_c == (math.inf if decision.collision_time is None else decision.collision_time)
        assert t_d == (math.inf if decision.deviation_time is None else decision.deviation_time)
        # eq. 6: the check chose the earlier of t_c and t_d (or an earlier goal time).
        if reason == "collision":
            assert next_time == pytest.approx(t_c, abs=1e-9) and t_c <= t_d
        elif reason == "deviation":
            assert next_time == pytest.approx(t_d, abs=1e-9) and t_d <= t_c
        elif reason == "goal":
            assert next_time < min(t_c, t_d)
    summary = result.summary()
    assert summary["check_reasons"] == list(result.check_reasons)
    assert summary["next_check_reasons"] == list(result.next_check_reasons)
    assert len(summary["check_collision_times_s"]) == result.checks


def test_periodic_schedule_is_the_rate():
    from drake_reach import simulate

    result = simulate("line", "periodic", 0)
    assert set(result.next_check_reasons[:-1]) == {"rate"}
    assert result.next_check_reasons[-1] == "end"
    assert set(result.check_reasons[1:]) == {"rate"} and result.check_reasons[0] == "start"
    np.testing.assert_array_equal(result.next_check_times[:-1], result.check_times[1:])
    assert np.all(np.isnan(result.check_collision_times[1:]))


def test_add_mission_rejects_a_bad_wind_and_evaluate_needs_loggers():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_reach import add_mission, evaluate_mission

    with pytest.raises(ValueError, match="wind must have one 2-vector output port"):
        add_mission(DiagramBuilder(), "line", "safety", wind=ConstantVectorSource([0.0] * 3))
    with pytest.raises(ValueError, match="wind must be a Drake System"):
        add_mission(DiagramBuilder(), "line", "safety", wind=[0.1, 0.1])
    builder = DiagramBuilder()
    parts = add_mission(builder, "line", "safety", loggers=False)
    diagram = builder.Build()
    with pytest.raises(ValueError, match="needs the mission's loggers"):
        evaluate_mission(parts, diagram.CreateDefaultContext())


@pytest.mark.slow
def test_liveness_violations_count_excursions():
    from drake_reach import load_scenario, simulate
    from drake_reach.evaluation import excursions as _excursions

    assert _excursions(np.array([False, True, True, False, True, False])) == 2
    assert _excursions(np.array([True, False, True])) == 2
    assert _excursions(np.zeros(4, bool)) == 0 and _excursions(np.zeros(0, bool)) == 0
    # Safety mode does not keep lambda_d; with a 2 cm lambda_d the line leaves it.
    scenario = load_scenario("line").replace(schedule={"deviation": 0.02})
    result = simulate(scenario, "safety", 0)
    drift = np.linalg.norm(result.states[:, :2] - result.planned_positions, axis=1)
    over = np.nan_to_num(drift) > 0.02
    runs = int(over[0]) + int(np.sum(over[1:] & ~over[:-1]))
    assert result.liveness_violations == runs >= 1
    assert isinstance(result.summary()["liveness_violations"], int)
    assert 0 < result.liveness_violation_time < result.mission_time
    assert result.summary()["liveness_violation_time_s"] == result.liveness_violation_time
