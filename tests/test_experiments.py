"""The batch layer (drake_reach.experiments) and its commands (drake-reach sweep,
montecarlo): overrides checked like the file before any flight, the same records
from every executor (a real Dask LocalCluster included), CSV rows, the random
wind of the Monte Carlo, and the one-line errors of the CLI."""

import csv
import io
import json
import math

import numpy as np
import pytest

from drake_reach import cli, experiments, sweep_records
from drake_reach.experiments import (
    Job,
    ProgressBar,
    apply_overrides,
    fly,
    monte_carlo_jobs,
    parse_values,
    random_wind_overrides,
    sweep_jobs,
)
from drake_reach.scenario import load_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# --- overrides and values ------------------------------------------------------------


def test_overrides_replace_values_in_dotted_form():
    square = load_scenario("square")
    changed = apply_overrides(square, {"schedule.deviation": 0.1,
                                       "uncertainty.wind": [0.2, 0.0],
                                       "obstacles": [[1.0, 1.0, 0.1]]})
    assert changed.schedule.deviation == 0.1
    np.testing.assert_array_equal(changed.uncertainty.wind, [0.2, 0.0])
    np.testing.assert_array_equal(changed.obstacles, [[1.0, 1.0, 0.1]])
    # Untouched values and the original stay as they were.
    assert changed.schedule.horizon == square.schedule.horizon
    assert square.schedule.deviation == 0.25
    assert apply_overrides("square", {}).schedule.deviation == 0.25


@pytest.mark.parametrize("overrides, message", [
    ({"schedule.devation": 0.1}, "unknown key schedule.devation = 0.1 (known: schedule.horizon"),
    ({"wheather.wind": 1}, "unknown key wheather.wind = 1 (known: faults, mission, model, schedule"),
    ({"altitude": 1}, "unknown key altitude = 1"),
    ({"schedule.deviation": -0.1}, "schedule.deviation must be > 0, got -0.1"),
    ({"uncertainty.wind": [0.1]}, "uncertainty.wind must have shape (2,)"),
    ({"schedule.reach_sets": 2.5}, "schedule.reach_sets must be an integer"),
    ({"mission.start": [0.5, 2.15]}, "is inside obstacles[0] (position [0.5, 2.15]"),
])
def test_bad_overrides_are_value_errors_naming_the_key(overrides, message):
    with pytest.raises(ValueError) as error:
        apply_overrides("square", overrides)
    assert message in str(error.value)


def test_parse_values_reads_toml_values_split_outside_brackets():
    assert parse_values("k", "0.1,0.25, 1") == [0.1, 0.25, 1]
    assert parse_values("k", "[0,0],[0.02, 0.02]") == [[0, 0], [0.02, 0.02]]
    assert parse_values("k", "true,measured,\"a,b\"") == [True, "measured", "a,b"]
    assert parse_values("k", "[[1e-4, 0], [0, 1e-4]]") == [[[1e-4, 0], [0, 1e-4]]]
    for bad, message in (("0.1,", "--set k: empty value"),
                         ("[0.1", "--set k: cannot read the value '[0.1'"),
                         ("1 2", "cannot read the value '1 2'")):
        with pytest.raises(ValueError, match=message.replace("[", r"\[")):
            parse_values("k", bad)


def test_sweep_jobs_are_the_cartesian_product_times_seeds():
    jobs = sweep_jobs("square", ["safety", "open-loop"],
                      {"schedule.deviation": [0.1, 0.2], "mission.max_speed": [0.5, 0.75, 1.0]},
                      2)
    assert len(jobs) == 2 * 2 * 3 * 2
    assert jobs[0] == Job("square", "safety", 0, {"schedule.deviation": 0.1,
                                                  "mission.max_speed": 0.5})
    assert [j.seed for j in jobs[:4]] == [0, 1, 0, 1]
    assert jobs[2].overrides == {"schedule.deviation": 0.1, "mission.max_speed": 0.75}
    assert {j.mode for j in jobs[12:]} == {"open-loop"}
    with pytest.raises(ValueError, match="schedule.deviation needs a non-empty list"):
        sweep_jobs("square", "safety", {"schedule.deviation": []}, 1)
    with pytest.raises(ValueError, match="seeds must be >= 1"):
        sweep_jobs("square", "safety", {"schedule.deviation": [0.1]}, 0)


# --- the random wind of the Monte Carlo ----------------------------------------------


def test_random_wind_stays_inside_and_fills_the_declared_wind_bound():
    square = load_scenario("square")
    radius = math.sqrt(square.wind_bound_shape()[0, 0])
    means = []
    for seed in range(60):
        variant = apply_overrides(square, random_wind_overrides(square, seed))
        wind, gust = variant.uncertainty.wind, variant.uncertainty.gust
        gust_radius = math.sqrt(np.linalg.eigvalsh(gust)[-1])
        # The tube's wind ball is exactly the declared one (same tube, same SDP cache).
        np.testing.assert_array_equal(variant.wind_bound_shape(), square.wind_bound_shape())
        assert np.linalg.norm(wind) + gust_radius == pytest.approx(radius, rel=1e-12)
        assert np.linalg.norm(wind) <= radius
        np.testing.assert_array_equal(variant.obstacles, square.obstacles)
        np.testing.assert_array_equal(variant.uncertainty.input, square.uncertainty.input)
        means.append(wind)
    means = np.array(means)
    # Directions cover the circle; magnitudes spread over the disc.
    angles = np.arctan2(means[:, 1], means[:, 0])
    assert np.ptp(angles) > 5.0
    assert np.median(np.linalg.norm(means, axis=1)) == pytest.approx(
        radius / math.sqrt(2), rel=0.25)
    assert random_wind_overrides(square, 7) == random_wind_overrides("square", 7)


def test_monte_carlo_jobs_fly_one_wind_per_seed_in_every_mode():
    jobs = monte_carlo_jobs("square", ["safety", "safety-liveness"], 3, first_seed=1000,
                            overrides={"schedule.deviation": 0.2})
    assert [(j.mode, j.seed) for j in jobs] == [
        ("safety", 1000), ("safety", 1001), ("safety", 1002),
        ("safety-liveness", 1000), ("safety-liveness", 1001), ("safety-liveness", 1002)]
    assert jobs[0].overrides == jobs[3].overrides
    assert jobs[0].overrides != jobs[1].overrides
    assert jobs[0].overrides["schedule.deviation"] == 0.2
    # The user's overrides apply first: the wind fills the overridden bound.
    gusty = monte_carlo_jobs("square", "safety", 1, overrides={"uncertainty.gust": 1e-4})[0]
    variant = apply_overrides("square", gusty.overrides)
    assert variant.wind_bound_shape()[0, 0] == apply_overrides(
        "square", {"uncertainty.gust": 1e-4}).wind_bound_shape()[0, 0]


# --- flying ------------------------------------------------------------------------------


def tiny_jobs():
    # A swept value, a random wind, and a self-triggered mode with its tubes.
    square = load_scenario("square")
    return [Job(square, "open-loop", 0, {"schedule.deviation": 0.1}),
            Job("square", "safety-liveness", 1001, random_wind_overrides(square, 1001)),
            Job("square", "open-loop", 2, {"uncertainty.wind": [0.02, 0.0]})]


@pytest.fixture(scope="module")
def inprocess_records():
    return fly(tiny_jobs(), executor="inprocess")


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_records(inprocess_records):
    # The "dask" extra (CI installs it: README's ci:install line); a real
    # LocalCluster of two worker processes, no mocks.
    pytest.importorskip("dask.distributed", reason='needs pip install -e ".[dask]"')
    records = fly(tiny_jobs(), executor="dask", workers=2)
    assert ([sweep_records.flight_values(r) for r in records]
            == [sweep_records.flight_values(r) for r in inprocess_records])


def _profiling(dask_worker) -> bool:
    return "profile" in dask_worker.periodic_callbacks


def test_local_cluster_workers_do_not_sample_the_flights_stacks():
    # dask_client's LocalCluster turns the workers' statistical profiler off (it
    # takes the GIL from the flight every 10 ms); other Dask settings are left.
    pytest.importorskip("dask.distributed", reason='needs pip install -e ".[dask]"')
    import dask

    client = experiments.dask_client(workers=1)
    try:
        assert list(client.run(_profiling).values()) == [False]
        assert dask.config.get("distributed.worker.profile.enabled") is True
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()


@pytest.mark.slow
def test_every_executor_gives_the_same_records(inprocess_records):
    records = {"inprocess": inprocess_records,
               "processes": fly(tiny_jobs(), executor="processes", workers=2)}
    reference = [sweep_records.flight_values(r) for r in records["inprocess"]]
    assert all("error" not in r for r in reference)
    assert [sweep_records.flight_values(r) for r in records["processes"]] == reference
    # Timing keys are the only ones dropped, and they are there.
    assert set(sweep_records.TIMING_KEYS) <= set(records["inprocess"][1])
    first = records["inprocess"][0]
    square = load_scenario("square")
    assert list(first)[:5] == ["scenario", "mode", "seed", "vehicle", "schedule.deviation"]
    assert first["vehicle"] == "quadrotor"
    assert first["schedule.deviation"] == 0.1 and first["checks"] == 1
    assert records["inprocess"][2]["uncertainty.wind"] == [0.02, 0.0]
    assert reference[1]["checks"] > 1 and reference[1]["tube_samples_checked"] > 0
    # Every key of the flight's summary is in its record, plus the diagnostics.
    from drake_reach.mission import simulate

    summary = simulate(square.replace(schedule={"deviation": 0.1}), "open-loop", 0).summary()
    assert set(summary) <= set(first)
    assert {"distance_flown_m", "checks_per_metre", "worst_state_ratio"} <= set(first)


def test_a_bad_job_stops_the_batch_before_any_flight(monkeypatch):
    flown = []
    monkeypatch.setattr(experiments, "fly_one", lambda *task: flown.append(task))
    jobs = [Job("square", "open-loop", 0), Job("square", "open-loop", 1,
                                               {"schedule.horizon": 0.0})]
    with pytest.raises(ValueError, match="schedule.horizon must be > 0, got 0"):
        fly(jobs, executor="inprocess")
    for bad, message in ((Job("square", "sometimes", 0), "mode must be one of"),
                         (Job("square", "safety", -1), "seed must be an integer >= 0"),
                         (Job("nowhere", "safety", 0), "unknown scenario 'nowhere'")):
        with pytest.raises(ValueError, match=message):
            fly([Job("square", "open-loop", 0), bad], executor="inprocess")
    with pytest.raises(ValueError, match="executor must be one of"):
        fly([], executor="threads")
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        fly([], workers=0)
    with pytest.raises(ValueError, match="needs executor 'dask'"):
        fly([], scheduler="tcp://127.0.0.1:8786")
    assert flown == []


def test_a_failing_flight_is_reported_in_its_record(monkeypatch):
    import drake_reach.mission

    def failing(scenario, mode, seed, settings=None, vehicle="quadrotor"):
        raise RuntimeError(f"no trajectory\n  for seed {seed}")

    monkeypatch.setattr(drake_reach.mission, "simulate", failing)
    records = fly([Job("square", "safety", 3, {"schedule.deviation": 0.2})],
                  executor="inprocess")
    assert records == [{"scenario": "square", "mode": "safety", "seed": 3,
                        "vehicle": "quadrotor", "schedule.deviation": 0.2,
                        "error": "RuntimeError: no trajectory for seed 3"}]


def test_write_csv_has_one_row_per_record(tmp_path):
    records = [{"scenario": "square", "mode": "safety", "seed": 0,
                "uncertainty.wind": [0.1, 0.0], "checks": 9, "min_clearance_m": math.inf,
                "goal_reached": True},
               {"scenario": "square", "mode": "safety", "seed": 1,
                "uncertainty.wind": [0.2, 0.0], "error": "ValueError: x"}]
    path = tmp_path / "flights.csv"
    sweep_records.write_csv(records, path)
    # read_csv gives the records back (empty cells left out).
    assert sweep_records.read_csv(path) == [
        records[0], {key: value for key, value in records[1].items()}]
    rows = list(csv.DictReader(path.open()))
    assert len(rows) == 2
    assert list(rows[0]) == ["scenario", "mode", "seed", "uncertainty.wind", "checks",
                             "min_clearance_m", "goal_reached", "error"]
    assert json.loads(rows[0]["uncertainty.wind"]) == [0.1, 0.0]
    assert rows[0]["min_clearance_m"] == "inf" and rows[0]["goal_reached"] == "True"
    assert rows[1]["checks"] == "" and rows[1]["error"] == "ValueError: x"


def test_group_statistics_over_seeds():
    records = [{"mode": "safety", "k": [0, 1], "checks": c, "goal_reached": g}
               for c, g in ((8, True), (10, False))]
    records.append({"mode": "safety", "k": [0, 1], "error": "boom"})
    records.append({"mode": "safety", "k": [0, 2], "checks": 5, "goal_reached": True})
    rows = sweep_records.group_statistics(records, ("mode", "k"), ("checks", "goal_reached"))
    assert len(rows) == 2
    assert rows[0]["flights"] == 2 and rows[0]["failed"] == 1
    assert rows[0]["checks_mean"] == 9.0 and rows[0]["checks_std"] == 1.0
    assert rows[0]["checks_min"] == 8.0 and rows[0]["goal_reached_mean"] == 0.5
    assert rows[1]["k"] == [0, 2] and rows[1]["checks_max"] == 5.0


def test_progress_bar_shows_an_eta():
    stream = io.StringIO()
    bar = ProgressBar(4, "runs", stream=stream, width=8)
    for done in range(5):
        bar(done)
    lines = stream.getvalue().splitlines()
    # Not a terminal: one line per new tenth, the last one complete.
    assert lines[0].startswith("runs [........] 0/4")
    assert lines[-1].startswith("runs [########] 4/4") and "ETA" not in lines[-1]
    assert len(lines) == 5
    assert bar.text(1, 4, 10.0) == "runs [##......] 1/4 10 s, ETA 30 s"


def test_plot_sweep_draws_checks_drift_and_time(tmp_path):
    records = [{"scenario": "square", "mode": mode, "seed": seed,
                "uncertainty.wind": [w, 0.0], "checks": 10 + 40 * w + seed,
                "max_drift_m": 0.1 + w, "mission_time_s": 20.0 + seed,
                "goal_reached": w < 0.03}
               for mode in ("safety", "safety-liveness") for w in (0.0, 0.02, 0.04)
               for seed in (0, 1)]
    path = tmp_path / "sweep.png"
    sweep_records.plot_sweep(records, path, key="uncertainty.wind")
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 20_000
    assert sweep_records.sweep_axis_value([0.03, 0.04]) == pytest.approx(0.05)
    with pytest.raises(ValueError, match="no finished flight has the swept key"):
        sweep_records.plot_sweep(records, path, key="schedule.deviation")


# --- drake-reach sweep and montecarlo ----------------------------------------------------------


@pytest.mark.slow
def test_cli_sweep_writes_one_row_per_flight_and_a_plot(tmp_path, capsys):
    out, plot = tmp_path / "s.csv", tmp_path / "s.png"
    assert cli.main(["sweep", "square", "--mode", "open-loop",
                     "--set", "uncertainty.wind=[0,0],[0.02,0.02]", "--seeds", "2",
                     "--executor", "inprocess", "--out", str(out), "--plot", str(plot)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [(json.loads(r["uncertainty.wind"]), r["seed"]) for r in rows] == [
        ([0, 0], "0"), ([0, 0], "1"), ([0.02, 0.02], "0"), ([0.02, 0.02], "1")]
    assert all(r["mode"] == "open-loop" and r["checks"] == "1" for r in rows)
    # More wind, more drift: the swept value reached the flight.
    assert float(rows[2]["max_drift_m"]) > float(rows[0]["max_drift_m"])
    assert plot.read_bytes().startswith(PNG_MAGIC)
    printed = capsys.readouterr().out
    assert "open-loop | [0.02, 0.02] | 2 | 1.0 |" in printed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv", "s.png"]


@pytest.mark.parametrize("arguments, message", [
    (["--set", "schedule.devation=0.1"], "unknown key schedule.devation = 0.1"),
    (["--set", "schedule.deviation=0.1,-2"], "schedule.deviation must be > 0, got -2"),
    (["--set", "uncertainty.wind=[0.1]"], "uncertainty.wind must have shape (2,)"),
    (["--set", "schedule.deviation"], "--set needs KEY=VALUE"),
    (["--set", "schedule.deviation=[0.1"], "cannot read the value '[0.1'"),
    (["--set", "a.b=1", "--set", "a.b=2"], "--set a.b is given twice"),
    ([], "sweep needs at least one --set"),
    (["--set", "schedule.deviation=0.1", "--mode", "fast"], "--mode must be among"),
    (["--set", "schedule.deviation=0.1", "--out", "x.txt"], "--out must end in .csv"),
    (["--set", "schedule.deviation=0.1", "--scheduler", "tcp://h:1", "--executor",
      "processes"], "--scheduler needs --executor dask"),
])
def test_cli_sweep_bad_input_is_one_line_and_exit_2(arguments, message, tmp_path, capsys,
                                                   monkeypatch):
    monkeypatch.chdir(tmp_path)
    flown = []
    monkeypatch.setattr(experiments, "fly_one", lambda *task: flown.append(task))
    base = {"--mode": "safety", "--seeds": "1", "--out": "s.csv"}
    for option, value in base.items():
        if option not in arguments:
            arguments = arguments + [option, value]
    assert cli.main(["sweep", "square", *arguments]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith("drake-reach: error: ")
    assert message in error
    assert flown == []  # rejected before any flight
    assert list(tmp_path.iterdir()) == []


def test_cli_montecarlo_counts_and_writes_rows(tmp_path, capsys):
    out = tmp_path / "mc.csv"
    assert cli.main(["montecarlo", "--runs", "2", "--modes", "safety", "--executor",
                     "inprocess", "--set", "schedule.deviation=0.3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.splitlines()[0] == "vehicle quadrotor, model from the scenario"
    assert printed.splitlines()[2].startswith("safety | 2 | ")
    rows = list(csv.DictReader(out.open()))
    assert [r["seed"] for r in rows] == ["1000", "1001"]
    assert [r["vehicle"] for r in rows] == ["quadrotor", "quadrotor"]
    assert all(r["schedule.deviation"] == "0.3" for r in rows)
    winds = [json.loads(r["uncertainty.wind"]) for r in rows]
    assert winds[0] != winds[1]  # a random wind per run
    assert all(r["collided"] == "False" and int(r["tube_escapes"]) == 0 for r in rows)


def test_cli_montecarlo_takes_one_value_per_key(capsys):
    assert cli.main(["montecarlo", "--runs", "1", "--set",
                     "schedule.deviation=0.1,0.2"]) == 2
    assert "one value per key here, got 2" in capsys.readouterr().err
