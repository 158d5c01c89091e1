"""--vehicle and --model beyond simulate (issue 21): drake-reach graph draws the
vehicle's block, sweep and montecarlo fly every job on it (through the local
pool and Dask as in process), and experiments' job lists carry it.

Tests marked ``rotorpy`` need the extra (``pip install -e ".[rotorpy]"``) and skip
without it; the missing extra is tested by making ``import_rotorpy`` fail."""

import csv

import pytest

from drake_reach import cli, experiments, sweep_records
from drake_reach.experiments import Job, fly, monte_carlo_jobs, sweep_jobs

# A one-goal square (about 3 s of RotorPy flight each): the batch flights stay short.
SHORT = "mission.goals=[[1.0, 0.0]]"


def _rotorpy():
    pytest.importorskip("rotorpy", reason="RotorPy is not installed "
                        "(pip install -e '.[rotorpy]')")


# ----- graph ------------------------------------------------------------------------------

@pytest.mark.rotorpy
def test_graph_vehicle_rotorpy_draws_rotorpys_block_where_plant_and_cascade_were(tmp_path,
                                                                              capsys):
    _rotorpy()
    drawn = {}
    for vehicle in ("quadrotor", "rotorpy"):
        out = tmp_path / f"{vehicle}.dot"
        assert cli.main(["graph", "square", "--out", str(out), "--max-depth", "1",
                         "--vehicle", vehicle]) == 0
        drawn[vehicle] = out.read_text()
    printed = capsys.readouterr().out
    assert "vehicle rotorpy, model rotorpy_hummingbird (built-in model)" in printed
    assert "RotorPyVehicle" in drawn["rotorpy"]
    assert "QuadrotorPlant" not in drawn["rotorpy"] and "PidCascade" not in drawn["rotorpy"]
    # The default draws the project's plant and cascade (so the check above can fail).
    assert "QuadrotorPlant" in drawn["quadrotor"]
    assert "PidCascade" in drawn["quadrotor"] and "RotorPyVehicle" not in drawn["quadrotor"]


# ----- bad vehicles, a missing extra ------------------------------------------------------

COMMANDS = {
    "graph": ["graph", "square", "--out", "g.dot"],
    "montecarlo": ["montecarlo", "--runs", "2", "--out", "mc.csv"],
    "sweep": ["sweep", "square", "--mode", "safety", "--set", "schedule.deviation=0.1,0.2",
              "--seeds", "1", "--out", "s.csv"],
}


def _refused(argv, tmp_path, monkeypatch, capsys) -> str:
    """The one stderr line of ``argv``, which must exit 2 before any flight, print
    nothing and leave no file."""
    monkeypatch.chdir(tmp_path)
    flown = []
    monkeypatch.setattr(experiments, "fly_one", lambda *task: flown.append(task))
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("drake-reach: error: "), captured.err
    assert captured.out == "" and flown == [] and list(tmp_path.iterdir()) == []
    return lines[0]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("option, value, message", [
    ("--vehicle", "bogus", "argument --vehicle: invalid choice: 'bogus'"),
    ("--model", "absent.toml", "model file absent.toml does not exist"),
])
def test_bad_vehicle_or_model_exits_2_in_one_line(command, option, value, message, tmp_path,
                                                  monkeypatch, capsys):
    assert message in _refused(COMMANDS[command] + [option, value], tmp_path, monkeypatch,
                               capsys)


@pytest.mark.parametrize("command", COMMANDS)
def test_without_the_extra_vehicle_rotorpy_exits_2_naming_it(command, tmp_path, monkeypatch,
                                                            capsys):
    import drake_reach.rotorpy_vehicle

    def missing():
        raise ImportError("No module named 'rotorpy'")

    monkeypatch.setattr(drake_reach.rotorpy_vehicle, "import_rotorpy", missing)
    line = _refused(COMMANDS[command] + ["--vehicle", "rotorpy"], tmp_path, monkeypatch,
                    capsys)
    assert line == ("drake-reach: error: --vehicle rotorpy needs RotorPy, an optional extra: "
                    "pip install -e \".[rotorpy]\"")
    # The library refuses the same job list before its first flight too.
    with pytest.raises(ImportError):
        fly(sweep_jobs("square", "safety", {"schedule.deviation": [0.1]}, 1,
                       vehicle="rotorpy"), executor="inprocess")


def test_job_lists_carry_their_vehicle_and_refuse_a_bad_one(monkeypatch):
    flown = []
    monkeypatch.setattr(experiments, "fly_one", lambda *task: flown.append(task))
    jobs = monte_carlo_jobs("square", "safety", 2, vehicle="rotorpy")
    assert [job.vehicle for job in jobs] == ["rotorpy", "rotorpy"]
    assert {job.vehicle for job in sweep_jobs("square", "safety",
                                              {"schedule.deviation": [0.1, 0.2]}, 1)} == {
        "quadrotor"}
    for bad in ("bogus", None):
        with pytest.raises(ValueError, match=f"vehicle must be one of quadrotor, rotorpy; "
                                             f"got {bad!r}"):
            sweep_jobs("square", "safety", {"schedule.deviation": [0.1]}, 1, vehicle=bad)
        with pytest.raises(ValueError, match="vehicle must be one of"):
            monte_carlo_jobs("square", "safety", 1, vehicle=bad)
        with pytest.raises(ValueError, match="vehicle must be one of"):
            fly([Job("square", "open-loop", 0), Job("square", "open-loop", 1, vehicle=bad)],
                executor="inprocess")
    assert flown == []


@pytest.mark.rotorpy
def test_a_scenario_rotorpy_does_not_fly_is_refused_before_any_flight(tmp_path, monkeypatch,
                                                                    capsys):
    _rotorpy()
    line = _refused(COMMANDS["montecarlo"] + ["--vehicle", "rotorpy", "--set",
                                              "vehicle.mass=0.6"], tmp_path, monkeypatch,
                    capsys)
    assert "vehicle.mass = 0.6 describes the project's plant" in line


# ----- flights: the batch's rows are the direct flights' ----------------------------------

def _direct_rows(rows, override_keys, path):
    """The CSV rows of ``simulate(..., vehicle="rotorpy")`` flown here on each row's
    scenario (the built-in model, the row's overrides), mode and seed, with the
    record's columns (``experiments.fly_one``'s order: job, overrides, summary,
    diagnostics)."""
    from drake_reach.diagnostics import flight_diagnostics
    from drake_reach.mission import simulate
    from drake_reach.vehicle_model import with_model

    records = []
    for row in sweep_records.read_csv(path):
        overrides = {key: row[key] for key in override_keys}
        scenario = experiments.apply_overrides(with_model("square", "rotorpy_hummingbird"),
                                               overrides)
        result = simulate(scenario, row["mode"], row["seed"], vehicle="rotorpy")
        record = {"scenario": "square", "mode": row["mode"], "seed": row["seed"],
                  "vehicle": "rotorpy", **overrides}
        for key, value in {**result.summary(), **flight_diagnostics(result)}.items():
            record.setdefault(key, value)
        records.append(record)
    direct = path.with_name("direct.csv")
    sweep_records.write_csv(records, direct)
    return list(csv.DictReader(direct.open()))


def _assert_rows_are_the_direct_flights(out, override_keys):
    rows = list(csv.DictReader(out.open()))
    direct = _direct_rows(rows, override_keys, out)
    assert len(rows) == len(direct) == 2
    for row, expected in zip(rows, direct):
        assert "error" not in row and row["vehicle"] == "rotorpy"
        assert row["checks"] == expected["checks"]
        assert row["check_times_s"] == expected["check_times_s"]
        assert list(row) == list(expected)
        assert ({key: value for key, value in row.items()
                 if key not in sweep_records.TIMING_KEYS}
                == {key: value for key, value in expected.items()
                    if key not in sweep_records.TIMING_KEYS})
    return rows


@pytest.mark.rotorpy
@pytest.mark.slow
def test_montecarlo_vehicle_rotorpy_rows_are_simulate_on_rotorpy(tmp_path, capsys):
    # Two runs in a local pool of two spawned workers: the vehicle travels with the task.
    _rotorpy()
    out = tmp_path / "mc.csv"
    assert cli.main(["montecarlo", "square", "--runs", "2", "--modes", "safety",
                     "--set", SHORT, "--vehicle", "rotorpy", "--executor", "processes",
                     "--workers", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == "vehicle rotorpy, model rotorpy_hummingbird (built-in model)"
    assert printed[2].startswith("safety | 2 | 0 | ")
    keys = ("mission.goals", "uncertainty.wind", "uncertainty.gust")
    rows = _assert_rows_are_the_direct_flights(out, keys)
    assert [row["seed"] for row in rows] == ["1000", "1001"]
    # The quadrotor flies the same run otherwise (so the comparison can fail).
    first = sweep_records.read_csv(out)[0]
    quadrotor = fly([Job("square", "safety", 1000, {key: first[key] for key in keys})],
                    executor="inprocess")[0]
    assert quadrotor["vehicle"] == "quadrotor"
    assert quadrotor["max_drift_m"] != first["max_drift_m"]


@pytest.mark.rotorpy
@pytest.mark.slow
def test_sweep_vehicle_rotorpy_on_dask_rows_are_simulate_on_rotorpy(tmp_path, capsys):
    _rotorpy()
    pytest.importorskip("dask.distributed", reason='needs pip install -e ".[dask]"')
    out = tmp_path / "s.csv"
    assert cli.main(["sweep", "square", "--mode", "safety-liveness", "--seeds", "1",
                     "--set", SHORT, "--set", "uncertainty.wind=[0,0],[0.02,0.02]",
                     "--vehicle", "rotorpy", "--executor", "dask", "--workers", "2",
                     "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == "vehicle rotorpy, model rotorpy_hummingbird (built-in model)"
    rows = _assert_rows_are_the_direct_flights(out, ("mission.goals", "uncertainty.wind"))
    assert [row["uncertainty.wind"] for row in rows] == ["[0, 0]", "[0.02, 0.02]"]
    assert rows[0]["max_drift_m"] != rows[1]["max_drift_m"]   # the swept wind reached it
