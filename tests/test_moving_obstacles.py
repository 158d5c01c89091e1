"""Moving obstacles (issue 14): their reach sets, t_c against them, the schema,
the obstacle source, and the built-in ``crossing`` flight."""

import math
import re
import tomllib

import numpy as np
import pytest

from drake_reach.scenario import load_scenario, parse_scenario
from drake_reach.scheduling import ObstacleForecast, next_check
from helpers import DT, random_workload, sampled_workload, translating_disc


def static_forecast(obstacles, time=0.0):
    obstacles = np.asarray(obstacles, dtype=float)
    return ObstacleForecast(measurement_time=time, positions=obstacles[:, :2],
                            radii=obstacles[:, 2], velocities=np.zeros((len(obstacles), 2)),
                            velocity_bounds=np.zeros(len(obstacles)))


# ----- the obstacle's reach set ---------------------------------------------------

def velocity_signal(rng, bound, steps, dt):
    """A deviation from the nominal velocity inside the disc of radius ``bound``:
    piecewise constant, switching at random instants inside steps (1-3 switches
    per step), some pieces on the boundary. Returns (switch times, deviations)."""
    times, values = [0.0], []
    for k in range(steps):
        inside = np.sort(rng.uniform(k * dt, (k + 1) * dt, rng.integers(1, 4)))
        times.extend(inside.tolist() + [(k + 1) * dt])
        for _ in range(len(inside) + 1):
            angle = rng.uniform(0, 2 * np.pi)
            radius = bound * (1.0 if rng.uniform() < 0.5 else np.sqrt(rng.uniform()))
            values.append(radius * np.array([np.cos(angle), np.sin(angle)]))
    return np.array(times), np.array(values)


def integrate(start, velocity, times, values, at):
    """Exact position at ``at`` of p' = velocity + deviation(t) from ``start``."""
    elapsed = np.clip(at[:, None] - times[None, :-1], 0.0, np.diff(times)[None, :])
    return start + velocity * at[:, None] + elapsed @ values


def test_obstacle_set_covers_true_obstacle_for_signals_inside_the_bound():
    rng = np.random.default_rng(14)
    dt, steps = 0.1, 40
    worst = -np.inf
    for trial in range(200):
        bound = rng.uniform(0.0, 0.5)
        velocity = rng.uniform(-1.5, 1.5, 2)
        start = rng.uniform(-5, 5, 2)
        times, values = velocity_signal(rng, bound, steps, dt)
        assert np.all(np.linalg.norm(values, axis=1) <= bound + 1e-15)
        measured_at = rng.uniform(0, 1.0)
        error = rng.uniform(0.0, 0.02)
        noise = rng.standard_normal(2)
        noise *= error * rng.uniform() / np.linalg.norm(noise)
        true_then = integrate(start, velocity, times, values, np.array([measured_at]))[0]
        forecast = ObstacleForecast(measurement_time=measured_at,
                                    positions=[true_then + noise], radii=[0.3],
                                    velocities=[velocity], velocity_bounds=[bound],
                                    position_error=error)
        # Logged instants: fine, off-grid, and at every switch.
        at = np.unique(np.r_[np.linspace(measured_at, steps * dt, 997),
                             times[times >= measured_at]])
        truth = integrate(start, velocity, times, values, at)
        assert forecast.contains(at, truth[:, None, :], tol=1e-12).all(), trial
        gap = (np.linalg.norm(truth - forecast.centers(at)[:, 0], axis=1)
               - forecast.set_radii(at)[:, 0])
        worst = max(worst, float(gap.max()))
    # The bound is tight: a boundary signal that never turns reaches the edge.
    assert worst > -1e-3


def test_obstacle_set_misses_a_signal_beyond_the_bound():
    # The test above can fail: 10% more than the bound, held in one direction.
    forecast = ObstacleForecast(measurement_time=0.0, positions=[[0.0, 0.0]], radii=[0.0],
                                velocities=[[1.0, 0.0]], velocity_bounds=[0.2])
    at = np.array([2.0])
    assert not forecast.contains(at, [[[2.0 + 2.0 * 0.22, 0.0]]])[0, 0]
    assert forecast.contains(at, [[[2.0 + 2.0 * 0.2, 0.0]]])[0, 0]


def test_moving_obstacle_source_stays_within_its_velocity_bound():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from drake_reach.obstacles import MovingObstacleSource

    builder = DiagramBuilder()
    velocities, bounds = np.array([[0.0, 0.8], [-0.5, 0.1]]), np.array([0.2, 0.05])
    source = builder.AddSystem(MovingObstacleSource(
        positions=[[4.0, -6.6], [0.0, 1.0]], velocities=velocities,
        velocity_bounds=bounds, period=0.1, seed=3))
    log = LogVectorOutput(source.GetOutputPort("positions"), builder, publish_period=0.01)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(6.0)
    data = log.FindLog(simulator.get_context())
    times, positions = data.sample_times(), data.data().T.reshape(-1, 2, 2)
    assert np.allclose(positions[0], [[4.0, -6.6], [0.0, 1.0]])
    speeds = np.diff(positions, axis=0) / np.diff(times)[:, None, None] - velocities
    deviation = np.linalg.norm(speeds, axis=2)
    assert np.all(deviation <= bounds + 1e-9)
    assert np.all(deviation.max(axis=0) > 0.5 * bounds)     # it does deviate
    # Measured at 1 s, the forecast holds the logged positions after it.
    index = int(np.argmin(np.abs(times - 1.0)))
    forecast = ObstacleForecast(measurement_time=times[index], positions=positions[index],
                                radii=[0.3, 0.1], velocities=velocities,
                                velocity_bounds=bounds)
    assert forecast.contains(times[index:], positions[index:]).all()


# ----- t_c against the obstacle's set (eq. 4) -------------------------------------

@pytest.mark.slow
def test_static_obstacle_as_moving_gives_exactly_the_static_decision():
    rng = np.random.default_rng(140)
    reasons = set()
    for trial in range(40):
        tube, plan, obstacles, bound, vehicle = random_workload(rng)
        obstacles = obstacles[rng.permutation(len(obstacles))[:rng.integers(1, 5)]]
        static = next_check(tube, plan, obstacles, bound, vehicle)
        moving = next_check(tube, plan, np.zeros((0, 3)), bound, vehicle,
                            moving_obstacles=static_forecast(obstacles))
        assert moving == static, trial
        both = next_check(tube, plan, obstacles[:1], bound, vehicle,
                          moving_obstacles=static_forecast(obstacles[1:]))
        assert both == static, trial
        reasons.add(static.reason)
    assert reasons >= {"collision", "deviation"}


def test_collision_course_with_zero_velocity_bound_is_predicted_at_the_crossing_time():
    # The vehicle's disc (radius 0.1) moves at 1 m/s along +x from the origin; the
    # obstacle comes head-on at 1.5 m/s: the gap 4 - 2.5 t - 0.1 - 0.3 - 0.05
    # closes at t = 1.422 s.
    tube = translating_disc(steps=120)
    forecast = ObstacleForecast(measurement_time=0.0, positions=[[4.0, 0.0]], radii=[0.3],
                                velocities=[[-1.5, 0.0]], velocity_bounds=[0.0])
    t_hit = (4.0 - 0.1 - 0.3 - 0.05) / 2.5
    decision = next_check(tube, tube.centers[:, :2], np.zeros((0, 3)), 10.0,
                          vehicle_radius=0.05, moving_obstacles=forecast)
    assert decision.reason == "collision"
    assert decision.collision_time == pytest.approx(math.floor(t_hit / DT) * DT, abs=1e-12)
    # A static obstacle where this one is at t = 0 is not hit in the 3 s tube.
    assert next_check(tube, tube.centers[:, :2], [[4.0, 0.0, 0.3]], 10.0,
                      vehicle_radius=0.05).collision_time is None
    # Crossing: from the side at 2 m/s, at the vehicle's position at t = 2 s. The
    # relative position (2 - t, 2t - 4) has length sqrt(5) |2 - t|, which is
    # 0.1 + 0.3 + 0.05 at t = 2 - 0.45 / sqrt(5).
    crossing = ObstacleForecast(measurement_time=0.0, positions=[[2.0, -4.0]], radii=[0.3],
                                velocities=[[0.0, 2.0]], velocity_bounds=[0.0])
    t_touch = 2.0 - 0.45 / math.sqrt(5.0)
    decision = next_check(tube, tube.centers[:, :2], np.zeros((0, 3)), 10.0,
                          vehicle_radius=0.05, moving_obstacles=crossing)
    assert decision.collision_time == pytest.approx(math.floor(t_touch / DT) * DT, abs=1e-12)


def test_velocity_bound_brings_the_collision_forward():
    tube = translating_disc(steps=120)
    decisions = [next_check(tube, tube.centers[:, :2], np.zeros((0, 3)), 10.0,
                            moving_obstacles=ObstacleForecast(
                                measurement_time=0.0, positions=[[2.0, 1.0]], radii=[0.2],
                                velocities=[[0.0, 0.0]], velocity_bounds=[bound]))
                 for bound in (0.0, 0.5)]
    assert decisions[0].collision_time is None
    # Static, it passes 1 m away; with 0.5 m/s the set's radius 0.5 t reaches the
    # vehicle's disc when sqrt((2 - t)^2 + 1) = 0.2 + 0.5 t + 0.1, i.e. at the
    # smaller root of 0.75 t^2 - 4.3 t + 4.91 = 0 (t = 1.574 s).
    touch = (4.3 - math.sqrt(4.3**2 - 4 * 0.75 * 4.91)) / (2 * 0.75)
    assert math.hypot(2 - touch, 1.0) == pytest.approx(0.3 + 0.5 * touch, abs=1e-12)
    assert decisions[1].collision_time == pytest.approx(math.floor(touch / DT) * DT, abs=1e-9)


# ----- the scenario schema ----------------------------------------------------------

CROSSING = load_scenario("crossing")


def crossing_data(**obstacle):
    import importlib.resources

    text = (importlib.resources.files("drake_reach") / "scenarios" / "crossing.toml").read_text()
    data = tomllib.loads(text)
    data["obstacles"][0].update(obstacle)
    return data


def test_crossing_declares_a_moving_obstacle_and_static_scenarios_have_none():
    assert CROSSING.has_moving_obstacles
    assert CROSSING.obstacle_velocities.tolist() == [[0.0, 0.8]]
    assert CROSSING.obstacle_velocity_bounds.tolist() == [0.2]
    assert CROSSING.static_obstacles.shape == (0, 3)
    for name in ("square", "experiment", "line"):
        scenario = load_scenario(name)
        assert not scenario.has_moving_obstacles
        assert scenario.static_obstacles is scenario.obstacles
        assert np.all(scenario.obstacle_velocities == 0.0)


@pytest.mark.parametrize("change, message", [
    ({"velocity": [1.0]}, r"obstacles\[0\]\.velocity must have shape \(2,\)"),
    ({"velocity": "fast"}, r"obstacles\[0\]\.velocity must be a number or a list"),
    ({"velocity": [1.0, float("nan")]}, r"obstacles\[0\]\.velocity"),
    ({"velocity_bound": -0.1}, r"obstacles\[0\]\.velocity_bound .*-0\.1"),
    ({"velocity_bound": True}, r"obstacles\[0\]\.velocity_bound must be a number"),
    ({"velocty": [0.0, 1.0]}, r"unknown key obstacles\[0\]\.velocty = \[0(\.0)?, 1(\.0)?\] "
                              r"\(did you mean obstacles\[0\]\.velocity\?"),
])
def test_schema_rejects_bad_motion(change, message):
    with pytest.raises(ValueError, match=message):
        parse_scenario(crossing_data(**change))


def test_schema_checks_motion_set_in_python():
    with pytest.raises(ValueError, match=r"obstacles\[0\]\.velocity_bound must be >= 0"):
        CROSSING.replace(obstacle_velocity_bounds=[-1.0])
    with pytest.raises(ValueError, match="obstacle_velocities must have shape"):
        CROSSING.replace(obstacle_velocities=[[1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="unknown key obstacle_velocity = "):
        CROSSING.replace(obstacle_velocity=[[1.0, 0.0]])


# ----- the mission --------------------------------------------------------------

def test_static_mission_diagram_has_no_obstacle_systems():
    from drake_reach.mission import build_mission_diagram
    from drake_reach.settings import policy_settings

    diagram, parts = build_mission_diagram("experiment", "safety", 0)
    names = {system.get_name() for system in diagram.GetSystems()}
    assert not names & {"obstacle_source", "obstacle_sensor", "obstacle_log"}
    assert parts.obstacle_source is None
    assert policy_settings(load_scenario("experiment"), "safety").moving is None
    _, moving = build_mission_diagram("crossing", "safety", 0)
    assert moving.obstacle_source is not None and moving.obstacle_log is not None


@pytest.mark.slow
def test_crossing_safety_liveness_reaches_the_goal_and_open_loop_collides():
    from drake_reach.mission import simulate

    result = simulate("crossing", "safety-liveness", 0)
    assert result.outcome == "goal" and result.goal_reached
    assert not result.collided and result.min_clearance > 0
    assert result.tube_escapes == 0 and result.obstacle_set_escapes == 0
    assert result.obstacle_samples_checked > 1000
    assert result.uncertified_time == 0.0
    # The tubes saw the moving obstacle's set (a finite t_c at some check).
    assert np.isfinite(result.check_collision_times).any()
    # The clearance counts the obstacle where it truly was: the track holds every
    # logged step, and the clearance at the evaluation points (min_clearance +
    # clearance_resolution), of which the steps are some, is at most the steps'.
    at_steps = np.searchsorted(result.obstacle_times, result.times)
    np.testing.assert_allclose(result.obstacle_times[at_steps], result.times, atol=1e-9)
    gaps = (np.linalg.norm(result.states[:, None, :2] - result.obstacle_positions[at_steps],
                           axis=2) - 0.3 - 0.05)
    assert result.min_clearance + result.clearance_resolution <= gaps.min() + 1e-12
    assert 0.0 <= result.clearance_resolution < 1e-4
    blind = simulate("crossing", "open-loop", 0)
    assert blind.collided and blind.min_clearance < 0


@pytest.mark.slow
def test_crossing_script_writes_report_and_figure(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "analysis" / "crossing.py"
    spec = importlib.util.spec_from_file_location("crossing_script", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out, figure = tmp_path / "crossing.md", tmp_path / "crossing.png"
    assert script.main(["--runs", "1", "--workers", "1", "--out", str(out),
                        "--figure", str(figure)]) == 0
    text = out.read_text()
    for obstacle in ("random", "adversarial"):
        for mode in ("safety", "safety-liveness"):
            # One flight: no collision, no escapes of either kind, no monitor alarm,
            # no uncertified time.
            assert re.search(rf"^\| {obstacle} \| {mode} \| 1 \| 0 \| [0-9.]+ \| 0 / \d+ \| "
                             rf"0 / \d+ \| 0 \| 0 \| 0 \| 1 \|", text, re.M), (obstacle, mode)
        assert re.search(rf"^\| {obstacle} \| open-loop \| 1 \| 1 \|", text, re.M)
    assert figure.read_bytes().startswith(b"\x89PNG")


def test_adversarial_obstacle_steers_toward_the_vehicle_with_all_its_bound():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_reach.obstacles import MovingObstacleSource

    builder = DiagramBuilder()
    vehicle = np.zeros(12)
    vehicle[:2] = [1.0, 1.0]
    state = builder.AddSystem(ConstantVectorSource(vehicle))
    source = builder.AddSystem(MovingObstacleSource(
        positions=[[4.0, -3.0]], velocities=[[0.0, 0.8]], velocity_bounds=[0.2],
        period=0.1, seed=0, adversarial=True))
    builder.Connect(state.get_output_port(), source.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.05)
    context = source.GetMyContextFromRoot(simulator.get_context())
    moved = source.GetOutputPort("positions").Eval(context) - [4.0, -3.0]
    toward = np.array([-3.0, 4.0]) / 5.0   # from the obstacle to the vehicle
    np.testing.assert_allclose(moved / 0.05, [0.0, 0.8] + 0.2 * toward, atol=1e-9)


@pytest.mark.slow
def test_lemma_one_with_a_moving_obstacle_on_sampled_trajectories():
    """No sampled vehicle trajectory meets a pursuing obstacle at any sub-sample
    time of [t_s, next_time]: the obstacle starts anywhere in its measured disc
    and steers toward each vehicle trajectory with all of its bound, switching
    direction every sub-step (exact piecewise-linear motion)."""
    from helpers import signal_classes, simulate

    steps, substeps = 80, 8
    model, inputs, initial, input_shape, disturbance, tube = sampled_workload(steps)
    forecast = ObstacleForecast(measurement_time=0.0, positions=[[1.2, -1.0]], radii=[0.1],
                                velocities=[[0.0, 0.9]], velocity_bounds=[0.3],
                                position_error=0.02)
    vehicle = 0.05
    decision = next_check(tube, tube.centers[:, :2], np.zeros((0, 3)), 10.0, vehicle,
                          liveness=False, moving_obstacles=forecast)
    assert decision.reason == "collision" and not decision.forced
    last = int(round(decision.next_time / DT))
    rng = np.random.default_rng(141)
    directions = list(np.stack([np.cos(a), np.sin(a)]) for a in np.linspace(0, 2 * np.pi, 12,
                                                                           endpoint=False))
    repeat = 20
    x0, eta, wind, _ = signal_classes(
        rng, model, initial, inputs, DT, substeps, input_shape, disturbance,
        per_class=len(directions) * repeat,
        adversarial_directions=np.repeat(directions, repeat, axis=0),
        adversarial_steps=np.repeat([last, last + 1], len(directions) * repeat // 2))
    states = simulate(model, x0, inputs, DT, substeps, eta, wind)
    positions = states[:, :last * substeps + 1, :2]
    h = DT / substeps
    # The obstacle starts on the edge of its measured disc nearest the vehicle.
    toward = positions[:, 0] - forecast.positions[0]
    obstacle = forecast.positions[0] + 0.02 * toward / np.linalg.norm(toward, axis=1)[:, None]
    clearance = np.inf
    for j in range(last * substeps + 1):
        gap = np.linalg.norm(positions[:, j] - obstacle, axis=1) - 0.1 - vehicle
        clearance = min(clearance, float(gap.min()))
        if j < last * substeps:
            # Pursuit over the next sub-step: nominal plus the bound toward the
            # vehicle's position at the sub-step's end (piecewise constant).
            chase = positions[:, j + 1] - obstacle
            chase /= np.maximum(np.linalg.norm(chase, axis=1), 1e-12)[:, None]
            obstacle = obstacle + h * (forecast.velocities[0] + 0.3 * chase)
            assert forecast.contains([(j + 1) * h], obstacle[:, None, :]).all()
    print(f"\nmoving obstacle, {x0.shape[0]} trajectories over [0, {decision.next_time:.3f}] s:"
          f" min clearance {clearance:.4f}")
    assert clearance > 0.0
    # Not vacuous: the pursuit comes close to what the decision guards.
    assert clearance < 0.1


# ----- the obstacle-side assumption monitor ---------------------------------------

def test_monitor_flags_a_measurement_just_beyond_what_the_bound_allows():
    # Measured at t = 0 within e = 0.01 m; 2 s later the obstacle may be
    # 0.01 + 0.2 * 2 m from its nominal centre, and the new measurement 0.01 m
    # beyond that: 0.42 m from (2, 0) is the edge, a hair beyond it a violation.
    forecast = ObstacleForecast(measurement_time=0.0, positions=[[0.0, 0.0], [5.0, 5.0]],
                                radii=[0.3, 0.1], velocities=[[1.0, 0.0], [0.0, 0.0]],
                                velocity_bounds=[0.2, 0.0], position_error=0.01)
    edge = 0.01 + 0.2 * 2.0 + 0.01
    direction = np.array([np.cos(1.0), np.sin(1.0)])
    inside = np.array([[2.0, 0.0], [5.0, 5.0]]) + [edge * direction, [0.0, 0.02]]
    np.testing.assert_array_equal(forecast.contradicted_by(2.0, inside, 0.01),
                                  [False, False])
    beyond = inside + [1e-6 * direction, [0.0, 1e-6]]
    np.testing.assert_array_equal(forecast.contradicted_by(2.0, beyond, 0.01),
                                  [True, True])
    np.testing.assert_array_equal(forecast.contradicted_by(2.0, beyond.ravel(), 0.02),
                                  [False, False])
    with pytest.raises(ValueError, match="measured must hold 2 positions"):
        forecast.contradicted_by(2.0, [[0.0, 0.0]], 0.01)


@pytest.mark.slow
def test_monitor_never_flags_an_obstacle_that_keeps_its_bound():
    # No false alarm: the source within its bound (random deviations and the
    # adversarial one, on the bound and aimed at the vehicle), measured with
    # noise on the sensor's bound, is never outside the sets the checks forecast.
    from drake_reach.experiments import apply_overrides
    from drake_reach.mission import simulate

    for adversarial in (False, True):
        scenario = apply_overrides(load_scenario("crossing"),
                                   {"faults.adversarial": adversarial})
        for seed in range(2):
            result = simulate(scenario, "safety-liveness", seed)
            assert result.obstacle_bound_violations == 0
            assert all(r.obstacle_violations == () for r in result.records)
            assert all(r.obstacle_inflation == (1.0,) for r in result.records)
            assert result.obstacle_set_escapes == 0 and result.outcome == "goal"


@pytest.mark.slow
def test_an_obstacle_beyond_its_bound_is_seen_answered_and_reported():
    # [faults] obstacle_speed_scale = 3: the obstacle steers at the vehicle at
    # three times its declared bound. The check that sees it enlarges that
    # obstacle's bound (VIOLATION_INFLATION), later forecasts use it, and the
    # mission ends with an outcome whose reason names the broken bound; with the
    # monitor only counting, the bound stays and the count is the same.
    from drake_reach.experiments import apply_overrides
    from drake_reach.mission import simulate
    from drake_reach.settings import MonitorSettings
    VIOLATION_INFLATION = MonitorSettings.violation_inflation

    faulty = {"faults.obstacle_speed_scale": 3.0, "faults.adversarial": True}
    result = simulate(apply_overrides(load_scenario("crossing"), faulty),
                      "safety-liveness", 0)
    flagged = [r for r in result.records if r.obstacle_violations]
    assert result.obstacle_bound_violations == len(flagged) >= 1
    first = result.records.index(flagged[0])
    assert flagged[0].obstacle_violations == (0,)
    assert flagged[0].obstacle_inflation == (VIOLATION_INFLATION,)
    bound = load_scenario("crossing").obstacle_velocity_bounds[0]
    for record in result.records[first:]:
        if record.obstacle_forecast is not None:
            assert record.obstacle_forecast.velocity_bounds[0] >= VIOLATION_INFLATION * bound
    assert result.obstacle_set_escapes > 0        # the true track left the sets
    assert result.outcome in ("goal", "aborted")
    if result.outcome == "aborted":
        assert "moving obstacle 0" in result.outcome_reason
        assert "velocity bound" in result.outcome_reason
    summary = result.summary()
    assert summary["obstacle_bound_violations"] == result.obstacle_bound_violations
    counting = simulate(apply_overrides(load_scenario("crossing"),
                                        dict(faulty, **{"schedule.monitor": "count"})),
                        "safety-liveness", 0)
    assert counting.obstacle_bound_violations >= 1
    assert all(r.obstacle_inflation == (1.0,) for r in counting.records)


def test_obstacle_speed_scale_is_a_checked_fault():
    from drake_reach.experiments import apply_overrides

    scenario = apply_overrides(load_scenario("crossing"),
                               {"faults.obstacle_speed_scale": 2.0})
    assert scenario.faults.obstacle_speed_scale == 2.0 and scenario.faults.injected
    text = load_scenario("crossing")
    with pytest.raises(ValueError, match=r"faults\.obstacle_speed_scale.*-1"):
        apply_overrides(text, {"faults.obstacle_speed_scale": -1.0})
