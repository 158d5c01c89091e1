"""The reproduction scripts, their report code (analysis/paper.py) and the flight
diagnostics they read (drake_reach.diagnostics).

Each analysis script's ``main`` runs on a tiny setting (one or two seeds) into a
temporary directory, so the committed results stay regenerable; the statistics,
the shape claims and the diagnostics are checked on numbers.
"""

import importlib.util
import math
import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest

# The scripts under test run as ``python analysis/<script>.py``, with analysis/ on
# sys.path (they import their report code, paper.py and _report.py, as siblings);
# this module sets up the same, for itself.
ANALYSIS = Path(__file__).resolve().parent.parent / "analysis"
if str(ANALYSIS) not in sys.path:
    sys.path.insert(0, str(ANALYSIS))

import paper  # noqa: E402
from drake_reach.diagnostics import (  # noqa: E402
    distance_flown,
    realized_input_noise,
    replan_delays,
    tube_margins,
)
from drake_reach.mission import simulate  # noqa: E402
from drake_reach.scenario import load_scenario  # noqa: E402
from paper import (  # noqa: E402
    PAPER_TABLE1,
    ModeStatistics,
    MonteCarlo,
    Table1,
    monte_carlo_markdown,
    table1_markdown,
    table1_shape,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def load_script(name):
    spec = importlib.util.spec_from_file_location(f"analysis_{name}", ANALYSIS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def summary(mode, seed, *, checks=10, drift=0.1, clearance=0.1, escapes=0, live=0.0,
            mission_time=20.0, **extra):
    values = {
        "scenario": "square", "mode": mode, "seed": seed, "checks": checks,
        "max_drift_m": drift, "min_clearance_m": clearance,
        "collided": clearance is not None and clearance <= 0,
        "liveness_violations": int(live > 0), "liveness_violation_time_s": live,
        "tube_escapes": escapes, "tube_samples_checked": 100,
        "forced_checks": 0, "goal_reached": True, "mission_time_s": mission_time,
        "compute_time_s": 0.1, "worst_state_ratio": 0.9, "worst_position_ratio": 0.8,
        "position_escapes": 0, "worst_state_time_after_plan": 0.5,
        "worst_state_check_time": 4.0, "worst_late_state_ratio": 0.5,
        "input_noise_peak": 0.05, "input_noise_bound": 0.15, "input_noise_over_steps": 0.0,
        "input_noise_over_scenario_steps": 0.0, "command_peak": 0.5,
        "enlarged_input_plans": 0, "largest_input_radius": 0.15,
        "largest_tube_input_radius": 0.05, "largest_lag_bound": 0.09,
        "first_arrival_s": 16.5, "final_arrival_s": mission_time, "late_replans": 0,
        "late_replans_near_goal": 0, "late_replan_delay_s": 0.0,
        "late_replan_delay_near_goal_s": 0.0}
    values.update(extra)
    return values


def paper_shaped_summaries():
    # Two seeds per mode with the paper's shape (and one safety escape).
    rows = []
    for seed in (0, 1):
        rows.append(summary("open-loop", seed, checks=1, drift=0.40 + 0.1 * seed,
                            clearance=-0.01 + 0.03 * seed, live=3.0, mission_time=16.7))
        rows.append(summary("safety", seed, checks=8 + seed, drift=0.20, clearance=0.08,
                            escapes=3 * seed))
        rows.append(summary("safety-liveness", seed, checks=12, drift=0.12, clearance=0.09))
        rows.append(summary("periodic", seed, checks=595 + seed, drift=0.03,
                            mission_time=(595 + seed) / 40.0 - 0.025))
    return rows


def make_table(summaries, scenario=None):
    scenario = scenario or load_scenario("square")
    rows = {mode: ModeStatistics.from_summaries(mode, summaries)
            for mode in paper.TABLE1_MODES}
    return Table1(scenario, (0, 1), rows, wall_time=1.0, workers=1)


# --- statistics and Markdown, on made-up summaries ---------------------------------


def test_mode_statistics_collects_columns_and_failures():
    rows = paper_shaped_summaries() + [{"scenario": "square", "mode": "safety", "seed": 2,
                                        "error": "ValueError: boom"}]
    safety = ModeStatistics.from_summaries("safety", rows)
    assert safety.flights == 2
    np.testing.assert_array_equal(safety.seeds, [0, 1])
    np.testing.assert_array_equal(safety.checks, [8, 9])
    np.testing.assert_array_equal(safety.tube_escapes, [0, 3])
    assert safety.failures == ((2, "ValueError: boom"),)
    assert safety.seeds_where(safety.tube_escapes > 0) == [1]
    open_loop = ModeStatistics.from_summaries("open-loop", rows)
    assert open_loop.collisions == 1  # clearance -0.01 and +0.02
    # None (JSON for +inf: no obstacles) reads as inf, not a collision.
    no_obstacles = ModeStatistics.from_summaries(
        "safety", [summary("safety", 0, clearance=None)])
    assert no_obstacles.min_clearance[0] == math.inf and no_obstacles.collisions == 0


def test_table1_shape_claims_hold_for_the_paper_shape():
    claims = {claim.claim: claim for claim in table1_shape(make_table(paper_shaped_summaries()))}
    assert len(claims) == 8
    assert all(claim.holds for claim in claims.values()), [
        c.claim for c in claims.values() if not c.holds]
    ratio = claims["safety uses <= 3 % of the periodic checks"].detail
    assert "8.5 / 595.5 = 1.43 %" in ratio
    assert "1 of 2 flights" in claims[
        "open loop comes within collision distance of an obstacle (Fig. 5(a))"].detail
    periodic = claims["periodic makes about mission_time x 40 checks"].detail
    assert "[1.0017, 1.0017]" in periodic


def test_table1_shape_claims_fail_when_the_shape_is_broken():
    rows = paper_shaped_summaries()
    for row in rows:
        if row["mode"] == "safety-liveness":
            row.update(checks=5, max_drift_m=0.30, liveness_violations=0.2)
        if row["mode"] == "safety" and row["seed"] == 1:
            row["min_clearance_m"] = -0.001
    claims = {claim.claim: claim.holds for claim in table1_shape(make_table(rows))}
    assert claims["safety has no collision"] is False
    assert claims["safety-liveness needs more checks than safety"] is False
    assert claims["safety-liveness never exceeds lambda_d = 25 cm"] is False
    assert claims["open loop drifts the most"] is True


def test_table1_markdown_has_paper_numbers_ours_and_every_flight():
    text = table1_markdown(make_table(paper_shaped_summaries()), command="python x.py")
    assert "Regenerate: `python x.py`" in text
    for mode, (checks, drift) in PAPER_TABLE1.items():
        row = next(line for line in text.splitlines()
                   if line.startswith(f"| {paper.MODE_NAMES[mode]} |"))
        assert f"| {checks} |" in row and f"| {drift:.2f} |" in row
    safety = next(line for line in text.splitlines() if line.startswith("| Safety |"))
    assert "| 8.5 ± 0.5 (9.0) |" in safety        # checks mean ± std (worst)
    assert "| 20.00 ± 0.00 (20.00) |" in safety   # drift in cm
    assert "| 3 / 200 |" in safety                # escapes / samples
    assert text.count("reproduced: ") == 8 and "**not reproduced**" not in text
    assert "safety: seeds [1]" in text            # the escape is named by seed
    assert re.search(r"^\| 1 \| 1, 50\.0, 2\.0 \(goal", text, re.M) is None  # goal reached
    assert re.search(r"^\| 1 \| 1, 50\.0, 2\.0 \| 9, 20\.0, 8\.0 \(3 escapes\)", text, re.M)


def test_table1_notes_read_the_numbers_without_escapes():
    rows = paper_shaped_summaries()
    for row in rows:
        row["tube_escapes"] = 0
        if row["mode"] in ("open-loop", "periodic"):
            row["tube_samples_checked"] = 0  # no tube after the first plan
        if row["mode"] == "safety":
            row.update(mission_time_s=25.0, late_replans=4, late_replans_near_goal=3,
                       late_replan_delay_s=8.0, late_replan_delay_near_goal_s=6.0)
    text = table1_markdown(make_table(rows))
    assert "- Tube escapes: none. safety: 0 of 200 samples; safety-liveness: 0 of 200" in text
    assert "**Tube escapes" not in text
    assert "safety 25.0 ± 0.0 s (25.0-25.0)" in text
    assert ("safety: 4.0 replans per flight moved the arrival more than 1 s later, adding "
            "8.0 s per flight; 75 % of them") in text
    # 8.5 checks over 25 s against the paper's 8 over 836 / 40 s.
    assert "0.34 and 0.60 checks/s" in text and "0.38 and 0.62 checks/s" in text
    assert "Lemma 1's premise held" in text


def test_monte_carlo_markdown_counts_and_names_broken_promises():
    rows = [summary("safety", 1000, escapes=2, position_escapes=1, worst_state_ratio=1.2,
                    input_noise_peak=0.3, command_peak=1.5, input_noise_over_steps=0.02),
            summary("safety", 1001),
            summary("safety-liveness", 1000, live=0.1, drift=0.3),
            summary("safety-liveness", 1001, clearance=-0.02)]
    result = MonteCarlo(load_scenario("square"), (1000, 1001),
                        np.array([[0.01, 0.0, 0.004], [0.0, 0.005, 0.009]]),
                        {mode: ModeStatistics.from_summaries(mode, rows)
                         for mode in paper.SELF_TRIGGERED_MODES},
                        wall_time=2.0, workers=1)
    text = monte_carlo_markdown(result, command="python mc.py", histogram="h.png")
    safety = next(line for line in text.splitlines() if line.startswith("| safety |"))
    assert "| 0 of 2 |" in safety and "| 2 of 200 (1 of 2) |" in safety
    assert "| 1 (1 of 2) |" in safety and "| 1.200 |" in safety
    live = next(line for line in text.splitlines() if line.startswith("| safety-liveness |"))
    assert "| 1 of 2 | 1 of 2 |" in live  # one collision, one liveness violation
    assert "- safety, seed 1000: 2 tube escapes (1 in position), worst rho 1.200" in text
    assert "- safety-liveness, collisions: seeds [1001]" in text
    assert "- safety, eta_u outside the U of its tube: seeds [1000]" in text
    assert "**It left the U of the tube in force in 1 of 2 flights** (seeds [1000])" in text
    assert "- safety-liveness, liveness violations: seeds [1000]" in text
    assert "![checks, drift, clearance and rho](h.png)" in text


# --- diagnostics on real and synthetic flights --------------------------------------


@pytest.mark.slow
def test_tube_margins_measure_how_deep_inside_the_flight_stayed():
    result = simulate("square", "safety-liveness", 3)
    margins = tube_margins(result)
    # rho > 1 is outside: the worst rho crosses 1 exactly when the flight's own
    # escape count (mission._tube_escapes, the one place it is counted) is > 0.
    assert (margins["worst_state_ratio"] > 1.0) == (result.tube_escapes > 0)
    # A position outside R_p is a state outside its set.
    assert margins["position_escapes"] <= result.tube_escapes
    assert 0.0 < margins["worst_position_ratio"] <= margins["worst_state_ratio"] + 1e-12
    # Late samples are a subset of all samples.
    assert 0.0 < margins["worst_late_state_ratio"] <= margins["worst_state_ratio"]
    open_loop = tube_margins(simulate("square", "open-loop", 0))
    # Open loop computes no tube, so there is nothing to measure.
    assert open_loop["worst_state_ratio"] == 0.0 and open_loop["position_escapes"] == 0


def test_distance_flown_and_checks_per_metre():
    states = np.zeros((4, 12))
    states[:, :2] = [[0.0, 0.0], [3.0, 4.0], [3.0, 4.0], [3.0, 0.0]]
    reading = distance_flown(types.SimpleNamespace(states=states, checks=9))
    assert reading["distance_flown_m"] == pytest.approx(9.0)
    assert reading["checks_per_metre"] == pytest.approx(1.0)
    still = distance_flown(types.SimpleNamespace(states=np.zeros((3, 12)), checks=1))
    assert still["distance_flown_m"] == 0.0 and math.isnan(still["checks_per_metre"])


def test_realized_input_noise_recovers_a_known_acceleration_error():
    square = load_scenario("square")
    dt = square.dt
    times = np.arange(0.0, 2.0 + 1e-9, dt / 4)
    command = np.array([0.3, -0.2])
    radius = float(np.sqrt(square.uncertainty.input[0, 0]))
    eta = radius * np.array([0.6, 0.8])  # on the boundary of U = radius^2 I
    drag_wind = np.asarray(square.uncertainty.drag) * square.uncertainty.wind
    states = np.zeros((len(times), 12))
    states[:, 6:8] = np.outer(times, command + eta + drag_wind)
    fake = types.SimpleNamespace(scenario=square, times=times, states=states,
                                 player_times=times,
                                 player_commands=np.tile(command, (len(times), 1)))
    noise = realized_input_noise(fake)
    assert noise["input_noise_peak"] == pytest.approx(radius, rel=1e-9)
    assert noise["input_noise_bound"] == pytest.approx(radius)
    assert noise["command_peak"] == pytest.approx(np.linalg.norm(command))
    states[:, 6:8] = np.outer(times, command + 1.5 * eta + drag_wind)
    assert realized_input_noise(fake)["input_noise_over_steps"] == 1.0


def test_realized_input_noise_uses_the_u_of_the_plan_in_force():
    square = load_scenario("square")
    dt = square.dt
    times = np.arange(0.0, 2.0 + 1e-9, dt / 4)
    command = np.array([0.3, -0.2])
    radius = float(np.sqrt(square.uncertainty.input[0, 0]))
    drag_wind = np.asarray(square.uncertainty.drag) * square.uncertainty.wind
    states = np.zeros((len(times), 12))
    # 1.5 x the scenario's bound, all flight long.
    states[:, 6:8] = np.outer(times, command + 1.5 * radius * np.array([1.0, 0.0]) + drag_wind)

    def record(start, shape, lag):
        return types.SimpleNamespace(plan=object(), plan_start_time=start, input_shape=shape,
                                     lag_bound=lag, stops=(), contingency=False)

    larger = (2.0 * radius) ** 2 * np.eye(2)
    fake = types.SimpleNamespace(
        scenario=square, times=times, states=states, player_times=times,
        player_commands=np.tile(command, (len(times), 1)),
        # The scenario's U for the first second, then a plan flown with a larger U.
        records=[record(0.0, square.uncertainty.input, 0.1), record(1.0, larger, 0.25)])
    noise = realized_input_noise(fake)
    assert noise["input_noise_over_scenario_steps"] == 1.0
    steps = np.arange(0.0, times[-1] - dt + 1e-9, dt)
    # Outside the U in force only while the scenario's U was (the first second).
    assert noise["input_noise_over_steps"] == pytest.approx(
        np.mean(steps + 0.5 * dt < 1.0), abs=1e-12)
    assert 0.45 < noise["input_noise_over_steps"] < 0.55
    assert noise["enlarged_input_plans"] == 1
    assert noise["largest_input_radius"] == pytest.approx(2.0 * radius)
    assert noise["largest_lag_bound"] == 0.25


def test_realized_input_noise_adds_back_the_predicted_lag():
    # The tube's input is u - e_hat: a flight whose acceleration falls short of
    # the command by exactly the predicted lag has no eta_u left beyond the noise.
    from drake_reach.attitude_lag import PredictedLag

    square = load_scenario("square")
    dt = square.dt
    times = np.arange(0.0, 1.0 + 1e-9, dt / 4)
    command = np.array([0.3, -0.2])
    lag = np.array([0.12, 0.05])          # far outside U = (0.05)^2 I on its own
    drag_wind = np.asarray(square.uncertainty.drag) * square.uncertainty.wind
    states = np.zeros((len(times), 12))
    states[:, 6:8] = np.outer(times, command - lag + drag_wind)
    steps = int(round(1.0 / dt))
    predicted = PredictedLag(offsets=np.zeros((steps + 1, 4)),
                             step_means=np.tile(lag, (steps, 1)),
                             step_bounds=np.full(steps, 0.13))
    shape = 0.05**2 * np.eye(2)

    def fake(prediction):
        record = types.SimpleNamespace(plan=object(), plan_start_time=0.0, input_shape=shape,
                                       lag_bound=0.16, predicted_lag=prediction,
                                       stops=(), contingency=False)
        return types.SimpleNamespace(
            scenario=square, times=times, states=states, player_times=times,
            player_commands=np.tile(command, (len(times), 1)), records=[record])

    assert realized_input_noise(fake(predicted))["input_noise_over_steps"] == 0.0
    assert realized_input_noise(fake(predicted))["input_noise_peak"] < 1e-9
    assert realized_input_noise(fake(None))["input_noise_over_steps"] == 1.0


def test_replan_delays_counts_late_replans_near_the_next_goal():
    square = load_scenario("square")

    def record(arrival, position, next_goal):
        trajectory = types.SimpleNamespace(end_time=arrival, goals=np.array([next_goal]))
        return types.SimpleNamespace(plan=types.SimpleNamespace(trajectory=trajectory),
                                     measurement=np.array([*position, 0.0, 0.0]))

    records = [record(16.0, (0.0, 0.0), (2.0, 0.0)),
               record(18.5, (1.7, 0.0), (2.0, 0.0)),    # +2.5 s, 0.3 m from the goal
               record(18.2, (2.0, 0.5), (2.0, 2.0)),    # earlier: not late
               record(19.0, (2.0, 1.0), (2.0, 2.0)),    # +0.8 s: not late
               record(22.0, (1.0, 2.0), (0.0, 2.0)),    # +3.0 s, 1 m from the goal
               types.SimpleNamespace(plan=None, measurement=np.zeros(4))]  # the end
    delays = replan_delays(types.SimpleNamespace(scenario=square, records=records))
    assert delays["first_arrival_s"] == 16.0 and delays["final_arrival_s"] == 22.0
    assert delays["late_replans"] == 2 and delays["late_replans_near_goal"] == 1
    assert delays["late_replan_delay_s"] == pytest.approx(5.5)
    assert delays["late_replan_delay_near_goal_s"] == pytest.approx(2.5)
    empty = replan_delays(types.SimpleNamespace(scenario=square, records=()))
    assert empty["late_replans"] == 0 and math.isnan(empty["first_arrival_s"])


# --- the scripts, on tiny settings -----------------------------------------------------


@pytest.mark.slow
def test_table1_script_writes_the_table(tmp_path):
    out = tmp_path / "table1.md"
    assert load_script("table1").main(["--seeds", "1", "--workers", "1", "--out", str(out)]) == 0
    text = out.read_text()
    assert "Regenerate: `python analysis/table1.py --seeds 1`" in text
    for mode in PAPER_TABLE1:
        assert f"| {paper.MODE_NAMES[mode]} |" in text
    assert "## The shape of the paper's table" in text and "## Every flight" in text
    # The open-loop row is the flight simulate() gives for seed 0.
    flight = simulate("square", "open-loop", 0)
    row = next(line for line in text.splitlines() if line.startswith("| No checking |"))
    drift = f"{100 * flight.max_drift:.2f}"
    assert f"| {drift} ± 0.00 ({drift}) |" in row
    assert f"| {int(flight.collided)} / 1 |" in row


@pytest.mark.slow
def test_figures_script_draws_every_figure(tmp_path):
    figures = load_script("figures")
    assert figures.main(["all", "--out-dir", str(tmp_path)]) == 0
    names = ["fig3_line_tube.png", "fig5_square_modes.png", "fig6_safety_tubes.png",
             "fig9_experiment.png"]
    for name in names:
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 30_000, name
    with pytest.raises(SystemExit):
        figures.main(["fig4", "--out-dir", str(tmp_path)])


@pytest.mark.slow
def test_montecarlo_script_writes_report_and_histogram(tmp_path):
    script = load_script("montecarlo")
    assert script.main(["--runs", "1", "--workers", "1", "--out-dir", str(tmp_path)]) == 0
    text = (tmp_path / "montecarlo.md").read_text()
    assert "1 run (seeds 1000-1000) per mode" in text
    # Lemma 1: no collision in the self-triggered modes (a collision fails here).
    assert re.search(r"^\| safety \| 1 \| 0 of 1 \|", text, re.M)
    assert re.search(r"^\| safety-liveness \| 1 \| 0 of 1 \|", text, re.M)
    assert "## Flights that broke a promise or failed" in text
    assert (tmp_path / "montecarlo_hist.png").read_bytes().startswith(PNG_MAGIC)


@pytest.mark.slow
def test_reliability_script_writes_both_tables(tmp_path):
    script = load_script("reliability")
    out = tmp_path / "reliability.md"
    assert script.main(["--runs", "1", "--fault-seeds", "1", "--workers", "2",
                        "--out", str(out)]) == 0
    text = out.read_text()
    # The adversary stays inside the bounds: Lemma 1 keeps (a collision fails here).
    assert re.search(r"^\| safety \| 0 of 1 \|", text, re.M)
    assert re.search(r"^\| safety-liveness \| 0 of 1 \|", text, re.M)
    for label, _ in script.FAULTS:
        for monitor in ("respond", "count"):
            assert f"| {label} | {monitor} |" in text
    # A 0.1 s overrun with t_r = 0 misses every deadline: the mission is aborted.
    assert re.search(r"^\| compute overrun 0\.1 s \| respond \|.*\| 1 aborted \|", text, re.M)
    # The walker steering at the vehicle at 3x its bound: the monitor sees it (the
    # last two columns: checks with an obstacle bound violation, set escapes).
    for label, _ in script.OBSTACLE_FAULTS:
        for monitor in ("respond", "count"):
            assert f"| {label} | {monitor} |" in text
    row = re.search(r"^\| walker x3, steering at the vehicle \| respond \|.*\| (\d+) \| "
                    r"(\d+) \|$", text, re.M)
    assert int(row.group(1)) >= 1 and int(row.group(2)) > 0


@pytest.mark.slow
def test_ablation_script_writes_every_row_with_its_counters(tmp_path):
    script = load_script("ablation")
    out = tmp_path / "ablation.md"
    assert script.main(["--seeds", "1", "--workers", "2", "--out", str(out)]) == 0
    text = out.read_text()
    for scenario in script.SCENARIOS:
        for mode in script.MODES:
            assert f"## {scenario}, {mode}" in text
    for label in script.configurations("square"):
        # Every row: the sound ones keep Lemma 1 (0 escapes, 0 collisions, 0
        # uncertified seconds, the goal); the oracle rows are flown the same way.
        rows = re.findall(rf"^\| {re.escape(label)} \|(.*)$", text, re.M)
        assert len(rows) == 4, label
        for row in rows:
            cells = [c.strip() for c in row.split("|")]
            escapes, collisions, uncertified, goals = cells[4], cells[6], cells[7], cells[8]
            assert escapes.startswith("0 / ") and collisions == "0" and uncertified == "0"
            assert goals == "1 / 1"
    # The predicted lag needs fewer checks than the bounded one on square.
    def checks(label, mode):
        section = text.split(f"## square, {mode}")[1]
        return float(re.search(rf"^\| {re.escape(label)} \| ([0-9.]+)", section, re.M).group(1))
    assert checks("predicted lag", "safety-liveness") < checks("bounded lag", "safety-liveness")
    assert "## Before and after, `square`" in text
    assert "1.000000x" in text          # the exact-support ratio of the tightness table


@pytest.mark.slow
def test_bench_mission_decomposition_adds_cost_not_physics():
    # The decomposition's Diagrams must differ in what they cost, not in what they
    # fly: every block after the sources leaves the flight identical to the bit.
    bench = load_script("bench_mission")
    square = load_scenario("square")
    commands = np.random.default_rng(0).uniform(-0.3, 0.3, (80, 2))
    finals = []
    for level in range(len(bench.LADDER)):
        simulator, plant = bench.ladder_simulator(square, commands, 1, level)
        simulator.Initialize()
        simulator.AdvanceTo(len(commands) * square.dt)
        finals.append(plant.GetOutputPort("state").Eval(
            plant.GetMyContextFromRoot(simulator.get_context())).copy())
    simulator, plant = bench.ladder_simulator(square, commands, 1, len(bench.LADDER) - 1,
                                              cpp_sources=True)
    simulator.Initialize()
    simulator.AdvanceTo(len(commands) * square.dt)
    finals.append(plant.GetOutputPort("state").Eval(
        plant.GetMyContextFromRoot(simulator.get_context())).copy())
    assert not np.array_equal(finals[0], finals[1])     # the wind and noise act
    for final in finals[2:]:      # the C++ sources too: the same samples
        np.testing.assert_array_equal(final, finals[1])
    # The old baseline's integrator flies the same Diagram, not the same steps.
    rk3, _ = bench.ladder_simulator(square, commands, 1, 0, scheme="runge_kutta3",
                                    accuracy=1e-4)
    rk3.Initialize()
    rk3.AdvanceTo(len(commands) * square.dt)
    assert rk3.get_integrator().get_num_steps_taken() > 2 * len(commands)
    parts = bench.decomposition(seed=1, repeats=1)
    assert parts["checks"] > 1 and parts["mission_checks"] > 0
    assert parts["work"]["rk3"][0] > 2 * parts["work"][0][0]
    text = "\n".join(bench.decomposition_markdown(parts))
    for name, _ in bench.LADDER:
        assert f"| {name} |" in text
    assert "| the mission |" in text and "| plant + cascade at RK3 1e-4 |" in text
    assert "issue 23's goals" in text


def test_the_first_intervals_excess_beyond_U_is_zero_for_the_model_and_not_for_the_fault():
    # analysis/two_rate.py's first_interval_excess reads eta_u's step means from the
    # log: a vehicle that is the model keeps them inside U (0 steps out, 0 m/s), the
    # cascade at half its frequency leaves U in its first interval (issue 22).
    import two_rate

    nominal = two_rate.first_interval_excess("square", 2, {})
    assert nominal["steps"] == 0 and nominal["excess"] == 0.0 and nominal["ratio"] <= 1.0
    fault = two_rate.first_interval_excess(
        "square", 2, two_rate.mismatch_overrides("half_frequency"))
    assert fault["steps"] > 0 and 1e-4 < fault["excess"] < 2e-2 and fault["ratio"] > 1.0
    assert fault["end"] == pytest.approx(nominal["end"])
