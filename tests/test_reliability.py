"""The end-to-end guarantee: no uncertified flight time, an outcome for every fault.

Each test reproduces one failure of issue 9 (they failed before the fix: no check
ever fired after a first interval shorter than t_r, a mid-flight collision came out
as bad input, NoFeasibleTrajectoryError escaped, impossible missions ran silently
to the time limit).
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from drake_reach import Ellipsoid, LinearModel, load_scenario, reach_tube
from drake_reach.evaluation import uncertified_time
from drake_reach.mission import simulate
from drake_reach.records import flown_plans
from drake_reach.reach_tube import propagate_set
from drake_reach.scenario import parse_scenario

import tomllib

# The reproducer of issue 9: the first certified interval (about 1.3 s, an
# obstacle 0.36 m from the start) is shorter than t_r = 1.5 s.
COMPUTE_TIME_REPRODUCER = """
[vehicle]
radius = 0.05
[mission]
start = [0.0, 0.0]
goals = [[3.0, 0.0]]
altitude = 1.0
max_speed = 0.75
goal_tolerance = 0.05
clearance = 0.1
[[obstacles]]
position = [0.3, 0.2]
radius = 0.0
[[obstacles]]
position = [2.3, 0.45]
radius = 0.1
[uncertainty]
sensor = 1e-4
input = 0.0225
wind = [0.0, 0.08]
gust = 0.0
drag = [0.1, 0.1]
[schedule]
horizon = 5.0
reach_sets = 200
deviation = 0.25
compute_time = 1.5
"""

TUBE_MODES = ("safety", "safety-liveness")


def scenario_from(text, **tables):
    data = tomllib.loads(text)
    for table, values in tables.items():
        data.setdefault(table, {}).update(values)
    return parse_scenario(data, default_name="reproducer")


def builtin_with(name, **tables):
    import importlib.resources
    text = (importlib.resources.files("drake_reach") / "scenarios" / f"{name}.toml").read_text()
    return scenario_from(text, **tables)


@pytest.mark.parametrize("mode", TUBE_MODES)
@pytest.mark.parametrize("seed", range(5))
def test_compute_time_longer_than_the_first_interval_ends_in_an_outcome(mode, seed):
    # No continuation can be certified: by the time a plan computed for 1.5 s can
    # start, the vehicle's set reaches the post. The mission ends at rest on the
    # first plan's stop, which branches where the first plan's certificate ends,
    # at the post's edge, so it is not certified: the reason says so, and the
    # stops are the uncertified time, all of it.
    result = simulate(scenario_from(COMPUTE_TIME_REPRODUCER), mode, seed)
    assert result.checks >= 2                      # the checks fire
    assert result.outcome == "aborted"
    assert "could not be certified" in result.outcome_reason
    assert "no certified stop existed" in result.outcome_reason
    flown = flown_plans(result.records)
    first_stop = next(i for i, plan in enumerate(flown) if plan.contingency)
    assert flown[first_stop].plan_start_time < 1.75
    for plan, after in zip(flown[:first_stop], flown[1:first_stop + 1]):
        assert plan.certified_until >= after.plan_start_time - 1e-9
    assert result.mission_time == pytest.approx(flown[-1].tube.times[-1])   # at rest
    assert 0 < result.uncertified_time <= (
        result.mission_time - flown[first_stop].plan_start_time + 1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_a_stop_reserve_certifies_the_stop_of_an_impossible_mission(seed):
    # With schedule.stop_reserve the first check comes early enough that its
    # plan's stop is certified to rest: the same mission ends stopped short of the
    # post, with no uncertified time and no collision.
    scenario = scenario_from(COMPUTE_TIME_REPRODUCER, schedule={"stop_reserve": True})
    result = simulate(scenario, "safety-liveness", seed)
    assert result.outcome == "aborted"
    assert "its stop certified clear of the obstacles all the way" in result.outcome_reason
    assert result.uncertified_time == 0.0
    assert not result.collided and result.min_clearance > 0.2
    assert result.tube_escapes == 0
    assert result.records[0].stop_reserved


@pytest.mark.slow
def test_every_check_is_scheduled_in_the_future():
    # With t_r = 0.5 s every later measurement comes before the plan it replaces
    # has started (pipelined), never before the check that scheduled it. A schedule
    # test: the tubes use the closed-form Minkowski bound, whose tubes the default
    # SDP table matches (docs/reachability.md), because each of this flight's many
    # propagated initial sets would otherwise cost a cold SDP table (26 s of 28).
    from drake_reach.settings import policy_settings, replace_setting

    scenario = builtin_with("square", schedule={"compute_time": 0.5})
    settings = replace_setting(policy_settings(scenario, "safety-liveness"), "tube.method",
                               "position_trace")
    result = simulate(scenario, "safety-liveness", 0, settings=settings)
    times = np.array([r.measurement_time for r in result.records])
    assert np.all(np.diff(times) > 0)
    assert result.outcome == "goal"
    assert result.uncertified_time == 0.0
    # t_r really was spent: each plan starts t_r after its measurement.
    for record in result.records[1:-1]:
        assert record.plan_start_time - record.measurement_time == pytest.approx(0.5, abs=1e-5)


@pytest.mark.parametrize("name", ("square", "experiment", "line", "crossing"))
@pytest.mark.parametrize("mode", TUBE_MODES)
def test_builtin_scenarios_are_certified_all_the_way(name, mode):
    # line in safety mode needs the re-approach rule: its 0.14 m/s wind drifts the
    # vehicle further than lambda_g = 0.2 m over each 2 s horizon.
    result = simulate(name, mode, 0)
    assert result.outcome == "goal", result.outcome_reason
    assert result.uncertified_time == 0.0
    assert result.tube_escapes == 0
    assert result.failed_checks == 0


def test_measured_compute_time_with_a_cold_shape_cache(monkeypatch, tmp_path):
    # The first check computes the tube shapes; that time is a per-configuration
    # table's, not t_r's, and must not make later checks late.
    import importlib
    tube_module = importlib.import_module("drake_reach.reach_tube")
    tube_module.clear_cache()
    scenario = builtin_with("square", schedule={"compute_time": "measured"})
    result = simulate(scenario, "safety-liveness", 0)
    assert result.outcome == "goal", result.outcome_reason
    assert result.forced_checks == 0
    assert result.checks < 30
    # Several checks computed new shape configurations (over a second each, cold);
    # none was late for it: every budget stayed a few steps, and a missed deadline
    # (a replan walking many rungs of the fallback ladder can take 10x its usual
    # time) is a planner's tenth of a second, not a shape table's second.
    assert max(r.budget for r in result.records) < 0.5
    late = [r for r in result.records if r.reason == "deadline"]
    assert all(float(r.failure.split("took ")[1].split(" s")[0]) < 0.5 for r in late)
    # Uncertified time comes from missed deadlines only: the retry, at most the
    # overrun plus one tick each (a late check whose plan in force is certified
    # past the retry leaves none).
    assert result.uncertified_time == 0 or late
    assert result.uncertified_time <= len(late) * (0.5 + scenario.dt) + 1e-9


def test_uncertified_time_counts_the_plan_in_force_only():
    class Record:
        def __init__(self, start, certified):
            self.plan_start_time, self.certified_until, self.plan = start, certified, object()
            self.stops, self.contingency = (), False

    # Plan A certified [0, 5] but replaced at 3 by B, certified only [3, 3.5];
    # C takes over at 4: [3.5, 4] is flown under B and uncertified, although A's
    # old interval would cover it.
    records = [Record(0.0, 5.0), Record(3.0, 3.5), Record(4.0, 6.0)]
    assert uncertified_time(records, 6.0) == pytest.approx(0.5)
    assert uncertified_time(records, 7.0) == pytest.approx(1.5)


@pytest.mark.slow
def test_wind_beyond_the_bound_is_reported_not_hidden():
    # Four times the declared wind: the flight must end in an outcome, and any
    # tube escape must come with a reported reason to distrust it.
    scenario = builtin_with("square", faults={"wind_scale": 4.0})
    result = simulate(scenario, "safety-liveness", 0)
    assert result.outcome in ("goal", "aborted", "time_limit")
    assert result.outcome_reason
    if result.collided:
        assert result.uncertified_time > 0 or result.assumption_violations > 0


def test_assumption_monitor_sees_a_wind_far_beyond_its_bound():
    # 40 times the declared wind (0.57 m/s against 0.014): the measurements
    # contradict the tubes; the scheduler enlarges the bounds and flies on or aborts.
    scenario = builtin_with("square", faults={"wind_scale": 40.0})
    result = simulate(scenario, "safety", 0)
    assert result.assumption_violations >= 1
    flagged = [r for r in result.records if r.assumption_violation]
    assert flagged[0].inflation > 1.0
    assert result.outcome in ("goal", "aborted", "time_limit")


def test_compute_overrun_misses_deadlines_and_aborts():
    scenario = builtin_with("square", faults={"compute_overrun": 0.1})
    result = simulate(scenario, "safety-liveness", 0)
    assert result.outcome == "aborted"
    assert "deadline" in result.outcome_reason
    assert result.failed_checks >= 2
    # The missed check and its retry each ran 0.1 s over; the stops take over
    # without a computation (the plan in force's, then one from the retry's
    # measurement, branching when its computation was over): certified to rest,
    # so no flight time is uncertified (before the stops, the retry tick was).
    flown = flown_plans(result.records)
    assert [plan.contingency for plan in flown[-2:]] == [True, True]
    assert "its stop certified clear of the obstacles all the way" in result.outcome_reason
    assert result.uncertified_time == 0.0
    assert result.mission_time == pytest.approx(flown[-1].tube.times[-1])


@pytest.mark.slow
def test_adversarial_disturbances_keep_the_guarantee():
    scenario = builtin_with("square", faults={"adversarial": True})
    for mode in TUBE_MODES:
        result = simulate(scenario, mode, 1)
        assert result.tube_escapes == 0
        assert not result.collided
        assert result.uncertified_time == 0.0
        assert result.liveness_violation_time == 0.0 or mode == "safety"


def test_boundary_source_stays_on_its_boundary_and_aims_at_the_obstacle():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from drake_reach.adversary import BoundaryDisturbanceSource

    shape = np.array([[0.04, 0.01], [0.01, 0.02]])
    builder = DiagramBuilder()
    source = builder.AddSystem(BoundaryDisturbanceSource(
        shape=shape, period=1 / 40, seed=3, obstacles=[[1.0, 0.0, 0.1]]))
    state = np.zeros(12)
    builder.Connect(builder.AddSystem(ConstantVectorSource(state)).get_output_port(),
                    source.get_input_port())
    log = LogVectorOutput(source.get_output_port(), builder, 1 / 40)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(10.0)
    values = log.FindLog(simulator.get_context()).data().T
    bound = Ellipsoid(np.zeros(2), shape)
    np.testing.assert_allclose(bound.normalized_distance(values), 1.0, atol=1e-9)
    # Pointed at the obstacle (the support point along +x) part of the time, and
    # switching: not one constant value.
    towards = shape @ [1.0, 0.0] / np.sqrt(shape[0, 0])
    aimed = np.all(np.abs(values - towards) < 1e-12, axis=1)
    assert 0.2 < aimed.mean() < 0.8
    assert len(np.unique(values.round(12), axis=0)) > 5


def test_propagate_set_is_one_trace_step_of_the_tube():
    model = LinearModel.double_integrator(drag=(0.1, 0.2))
    initial = Ellipsoid([0.1, 0.2, 0.3, -0.1], np.diag([1e-4, 2e-4, 1e-4, 3e-4]))
    wind = Ellipsoid([0.01, -0.02], 0.02**2)
    tube = reach_tube(model, initial, [[0.3, -0.2]], 0.0137, 0.01, disturbance=wind,
                      method="trace")
    step = propagate_set(model, initial, [0.3, -0.2], 0.0137, 0.01, disturbance=wind)
    np.testing.assert_allclose(step.center, tube.centers[1], atol=1e-14)
    np.testing.assert_allclose(step.shape, tube.shapes[1], rtol=1e-10, atol=1e-16)


@pytest.mark.slow
def test_separated_from_agrees_with_sampling():
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = Ellipsoid(rng.normal(size=2), np.diag(rng.uniform(0.05, 1.0, 2)))
        b = Ellipsoid(rng.normal(size=2) * 2, np.diag(rng.uniform(0.05, 1.0, 2)))
        separated = a.separated_from(b)
        # A common point found by sampling proves they meet.
        samples = a.center + rng.normal(size=(4000, 2)) * np.sqrt(np.diag(a.shape))
        meet = np.any(a.contains(samples) & b.contains(samples))
        if meet:
            assert not separated
    # Two unit discs 2.001 apart are separated; 1.999 apart they meet.
    assert Ellipsoid([0, 0], 1.0).separated_from(Ellipsoid([2.001, 0], 1.0))
    assert not Ellipsoid([0, 0], 1.0).separated_from(Ellipsoid([1.999, 0], 1.0))


@pytest.mark.parametrize("tables, key", [
    # 5 s / 3 sets: a 1.67 s step, where the PD tracking law diverges (found by
    # fuzzing: the closed loop flew 1700 km before its time limit).
    ({"schedule": {"reach_sets": 3}}, "schedule.reach_sets"),
    ({"uncertainty": {"input": 0.0}}, "uncertainty.input"),
    ({"uncertainty": {"wind": [-1.0, 0.0]}}, "uncertainty.wind"),
    ({"schedule": {"deviation": 0.005}}, "schedule.deviation"),
])
def test_impossible_missions_are_rejected_before_flight(tables, key):
    scenario = builtin_with("square", **tables)
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        simulate(scenario, "safety-liveness", 0)


def test_a_goal_no_route_reaches_is_rejected():
    ring = [[[1.0 + 0.3 * np.cos(a), 1.0 + 0.3 * np.sin(a)], 0.1]
            for a in np.linspace(0, 2 * np.pi, 13)[:-1]]
    data = tomllib.loads(COMPUTE_TIME_REPRODUCER)
    data["obstacles"] = [{"position": p, "radius": r} for p, r in ring]
    data["mission"]["goals"] = [[1.0, 1.0]]
    data["schedule"]["compute_time"] = 0.0
    with pytest.raises(ValueError, match=r"mission\.goals.*no route"):
        simulate(parse_scenario(data), "safety", 0)


@pytest.mark.slow
def test_no_progress_is_an_outcome_not_a_silent_time_limit():
    # A 0.08 m/s cross wind that the planner does not know pins the vehicle
    # next to the obstacle at (0.3, 0.2) (t_r = 0): the mission must say so.
    scenario = scenario_from(COMPUTE_TIME_REPRODUCER, schedule={"compute_time": 0.0})
    result = simulate(scenario, "safety", 0)
    assert result.outcome in ("goal", "aborted")
    if result.outcome == "aborted":
        assert "no progress" in result.outcome_reason
        assert result.mission_time < 30.0
    assert result.uncertified_time == 0.0


def test_cli_writes_json_and_exits_3_when_the_mission_is_aborted(tmp_path):
    path = tmp_path / "tr.toml"
    path.write_text(COMPUTE_TIME_REPRODUCER)
    out = tmp_path / "r.json"
    completed = subprocess.run(
        [sys.executable, "-m", "drake_reach.cli", "simulate", str(path), "--mode",
         "safety-liveness", "--json", str(out)], capture_output=True, text=True,
        timeout=300)
    assert completed.returncode == 3, completed.stderr
    assert "Traceback" not in completed.stderr
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "aborted" in lines[0]
    summary = json.loads(out.read_text())
    assert summary["outcome"] == "aborted"
    assert summary["uncertified_time_s"] > 0          # the stop that had no certificate
    assert "no certified stop existed" in summary["outcome_reason"]
    assert summary["checks"] >= 2


def test_faults_are_validated_like_every_other_key():
    with pytest.raises(ValueError, match=r"faults\.wind_scale"):
        builtin_with("square", faults={"wind_scale": -1.0})
    with pytest.raises(ValueError, match=r"faults\.adversarial"):
        builtin_with("square", faults={"adversarial": "yes"})
    with pytest.raises(ValueError, match=r"faults\.wind_sale"):
        builtin_with("square", faults={"wind_sale": 2.0})
    assert load_scenario("square").faults.injected is False


def test_escapes_between_controller_ticks_are_caught():
    # A point just outside the between-sample bound (reach_tube module doc) half a
    # step after a sample counts as an escape; just inside, it does not.
    from drake_reach.evaluation import between_sample_escapes as _between_sample_escapes

    model = LinearModel.double_integrator(drag=(0.1, 0.1))
    tube = reach_tube(model, Ellipsoid([0.0, 0.0, 0.5, 0.0], 1e-4), np.zeros((10, 2)),
                      0.025, 0.0225, disturbance=Ellipsoid(np.zeros(2), 0.01**2))
    k, s = 3, 0.5
    center = (1 - s) * tube.centers[k, :2] + s * tube.centers[k + 1, :2]
    # Along +y the support function of the between-sample set is:
    reach = ((1 - s) * np.sqrt(tube.shapes[k, 1, 1]) + s * np.sqrt(tube.shapes[k + 1, 1, 1])
             + tube.interpolation_error[k])
    steps = np.array([k + s, k + s])
    points = np.array([center + [0.0, reach * 1.001], center + [0.0, reach * 0.999]])
    assert _between_sample_escapes(tube, steps[:1], points[:1]) == 1
    assert _between_sample_escapes(tube, steps[1:], points[1:]) == 0


def test_between_sample_escapes_prefilter_changes_no_count():
    # _between_sample_escapes skips the 512-direction test for points inside both
    # neighbouring position sets; the count must be the one the direction test
    # of every point gives, for points well inside, near the edge and outside.
    from drake_reach.evaluation import SUPPORT_DIRECTIONS as _DIRECTIONS, between_sample_escapes as _between_sample_escapes

    model = LinearModel.double_integrator(drag=(0.1, 0.1))
    tube = reach_tube(model, Ellipsoid([0.0, 0.0, 0.5, 0.0], np.diag([1e-4, 4e-4, 1e-4, 1e-4])),
                      np.zeros((10, 2)), 0.025, 0.0225,
                      disturbance=Ellipsoid(np.zeros(2), 0.01**2))
    rng = np.random.default_rng(3)
    steps = rng.uniform(0.0, len(tube) - 1.0, 4000)
    k = np.minimum(np.floor(steps).astype(int), len(tube) - 2)
    s = (steps - k)[:, None]
    centers = (1 - s) * tube.centers[k, :2] + s * tube.centers[k + 1, :2]
    support = np.sqrt(np.einsum("di,kij,dj->kd", _DIRECTIONS, tube.shapes[:, :2, :2],
                                _DIRECTIONS))
    bound = (1 - s) * support[k] + s * support[k + 1] + tube.interpolation_error[k][:, None]
    # Points at 0.2 .. 1.3 times the bound along a random direction.
    direction = rng.integers(0, len(_DIRECTIONS), len(steps))
    scale = rng.uniform(0.2, 1.3, len(steps))
    points = centers + (scale * bound[np.arange(len(steps)), direction])[:, None] * \
        _DIRECTIONS[direction]
    reference = int(np.sum(np.any((points - centers) @ _DIRECTIONS.T > bound + 1e-9, axis=1)))
    assert 0 < reference < len(steps)
    assert _between_sample_escapes(tube, steps, points) == reference


@pytest.mark.slow
def test_realized_input_noise_beyond_U_is_counted():
    # Ten times the actuator noise share (0.3 m/s^2 against U's 0.15): steps whose
    # mean eta_u left U are counted from the log; with the declared noise, none.
    noisy = simulate(builtin_with("square", faults={"input_noise_scale": 10.0}),
                     "safety-liveness", 0)
    assert noisy.input_bound_violations > 0
    calm = simulate("square", "safety-liveness", 0)
    assert calm.input_bound_violations == 0


@pytest.mark.parametrize("name", ("square", "experiment", "line"))
def test_closed_loop_reaches_the_goal_as_an_outcome(name):
    result = simulate(name, "periodic", 0)
    assert result.outcome == "goal", result.outcome_reason
    assert result.uncertified_time is None      # no tube: nothing to certify


def test_a_goal_inside_the_clearance_margin_is_named():
    scenario = builtin_with("square", mission={"clearance": 1.0})
    with pytest.raises(ValueError, match=r"mission\.goals\[\d\].*mission\.clearance"):
        simulate(scenario, "safety", 0)


def test_a_long_closed_loop_flight_stays_linear_in_its_checks():
    # 5 s / 3 sets: a 1.67 s controller step makes slow plans and thousands of
    # 40 Hz checks; the scheduler's state (records, schedule rows) must not be
    # copied at every event.
    import copy

    from drake_reach.policy_state import PolicyState
    state = PolicyState(rows=((0.0,) * 7,) * 1000)
    assert copy.deepcopy(state) is state


def test_a_start_touching_an_obstacle_aborts_with_a_reason():
    # 1 mm outside obstacle + vehicle radius, with 1 cm of sensor noise: not even
    # the first step can be certified; the retry one tick later is forced too, or
    # measures the vehicle inside the obstacle's disc: either way the mission is
    # aborted, with the reason.
    scenario = builtin_with("square")
    obstacle = scenario.obstacles[0]
    start = obstacle[:2] - [0.0, obstacle[2] + scenario.vehicle.radius + 0.001]
    scenario = scenario.replace(mission={"start": start, "goals": [[0.5, 0.5]]})
    result = simulate(scenario, "safety", 0)
    assert result.outcome == "aborted"
    assert result.checks == 2 and result.records[0].forced
    assert "certified" in result.outcome_reason or "measured" in result.outcome_reason
    # Nothing was ever certified: the vehicle holds its start on the first plan's
    # stop (a hover held half a second past rest) while the check is retried; all
    # of that flight is uncertified, and said to be.
    assert "no certified stop existed" in result.outcome_reason
    assert result.uncertified_time == pytest.approx(result.mission_time)
    assert result.mission_time <= 1.0              # 0.625 s measured
    assert np.max(np.linalg.norm(result.states[:, :2] - start, axis=1)) < 0.05


@pytest.mark.slow
def test_a_collision_in_open_loop_is_said_and_exits_3(tmp_path):
    # Open loop has no tube: the collision is found in the log, named in the
    # outcome reason, and the command line does not report success.
    result = simulate("square", "open-loop", 0)
    assert result.collided and "hit an obstacle" in result.outcome_reason
    from drake_reach import cli
    assert cli.main(["simulate", "square", "--mode", "open-loop",
                     "--json", str(tmp_path / "r.json")]) == 3
    assert json.loads((tmp_path / "r.json").read_text())["collided"] is True
