"""Flying a vehicle the project did not write (issue 21, phase 2): model files,
the model's known residual in every tube, the realized eta_u under a damped model,
add_mission(vehicle="rotorpy") and the command line (--vehicle, --model, identify).

Tests marked ``rotorpy`` need the extra (``pip install -e ".[rotorpy]"``) and skip
without it; the missing-extra path is tested by making the import fail."""

import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from drake_reach import cli
from drake_reach.identification import excitation_commands, lag_step_means, write_flight_log
from drake_reach.lag_certificate import certify_lag
from drake_reach.linear_model import LinearModel
from drake_reach.scenario import load_scenario
from drake_reach.settings import policy_settings
from drake_reach.vehicle_model import read_model_file, with_model

ROOT = pathlib.Path(__file__).resolve().parents[1]
DT = 1.0 / 40.0


def _rotorpy():
    pytest.importorskip("rotorpy", reason="RotorPy is not installed "
                        "(pip install -e '.[rotorpy]')")


def _no_drag_model(path):
    """The built-in identified model with its drag removed (the study's mismatch)."""
    model = dict(read_model_file("rotorpy_hummingbird")[0]["model"])
    del model["velocity_drag"]
    model["wind"] = "drift"
    path.write_text("[model]\n" + "".join(f"{key} = {json.dumps(value)}\n"
                                           for key, value in model.items()))
    return path


# ----- model files ---------------------------------------------------------------------

def test_the_built_in_model_is_the_analysis_identification():
    # The packaged file is what analysis/identify_rotorpy.py wrote, not a hand edit.
    packaged = (ROOT / "drake_reach" / "models" / "rotorpy_hummingbird.toml").read_text()
    assert packaged == (ROOT / "analysis" / "results" / "rotorpy_model.toml").read_text()


def test_a_model_file_replaces_the_scenarios_model_and_the_scheduler_flies_it():
    scenario = with_model("square", "rotorpy_hummingbird")
    tables = read_model_file("rotorpy_hummingbird")[0]["model"]
    assert scenario.model.wind == "force" and np.all(scenario.uncertainty.drag == 0)
    square = load_scenario("square")
    assert scenario.mission is square.mission or np.array_equal(        # the mission stays
        scenario.mission.goals, square.mission.goals)
    assert np.array_equal(scenario.obstacles, square.obstacles)
    settings = policy_settings(scenario, "safety-liveness")
    assert np.allclose(-np.diag(settings.tube.model.A)[2:], tables["velocity_drag"])
    assert np.allclose(settings.tube.model.G[2:], np.diag(tables["velocity_drag"]))
    assert (settings.lag.model.frequency, settings.lag.model.damping,
            settings.lag.model.delay) == pytest.approx(
        (tables["attitude_frequency"], tables["lag_damping"], tables["lag_delay"]))
    assert settings.lag.model_residual == tables["input_residual"] > 0


def test_bad_model_files_are_named(tmp_path):
    with pytest.raises(ValueError, match="model file .*absent.toml does not exist"):
        with_model("square", tmp_path / "absent.toml")
    (tmp_path / "extra.toml").write_text("[model]\nlag_delay = 0.01\n[mission]\nstart = [0, 0]\n")
    with pytest.raises(ValueError, match="extra.toml: a model file holds only"):
        with_model("square", tmp_path / "extra.toml")
    (tmp_path / "bad.toml").write_text("[model]\nlag_dealy = 0.01\n")
    with pytest.raises(ValueError, match="bad.toml: .*lag_dealy.*did you mean"):
        with_model("square", tmp_path / "bad.toml")
    (tmp_path / "force.toml").write_text('[model]\nvelocity_drag = [0.4, 0.4]\nwind = "force"\n')
    with pytest.raises(ValueError, match="uncertainty.drag .* must be \\[0, 0\\]"):
        policy_settings(with_model("square", tmp_path / "force.toml"), "safety")
    with pytest.raises(ValueError, match="model.input_residual must be"):
        load_scenario("square").replace(model={"input_residual": -0.01})


# ----- the model's residual in every tube ------------------------------------------------

@pytest.mark.parametrize("treatment, residual", [("predicted", 0.02), ("bounded", 0.02),
                                                 ("bounded", 0.2)])
def test_every_tube_covers_the_models_known_residual(treatment, residual):
    base = load_scenario("square").replace(schedule={"cascade_lag": treatment})
    known = base.replace(model={"input_residual": residual})
    inputs = np.outer(np.minimum(np.arange(200) * DT * 0.3, 0.6), [1.0, 0.0])
    radii, bounds = [], []
    for scenario in (base, known):
        settings = policy_settings(scenario, "safety-liveness")
        bound, shape, _ = certify_lag(settings.lag, settings.tube, np.zeros((0, 2)), inputs)
        radii.append(math.sqrt(np.linalg.eigvalsh(shape)[-1]))
        bounds.append(bound)
    lag, step = settings.lag, settings.tube.input_radius_step
    if treatment == "predicted":
        expected = radii[0] + residual     # the noise, the prediction's margin and it
    elif bounds[1] + residual <= lag.allowance:
        expected = radii[0]                # the scenario's U: its allowance covers both
    else:
        expected = bounds[1] + residual + lag.injected_noise_radius
    # Up to the rounding of the radius to its step.
    assert expected - 1e-12 <= radii[1] <= expected + step + 1e-12
    assert radii[1] > radii[0] or bounds[1] + residual <= lag.allowance


# ----- the realized eta_u under a damped, force-read model ------------------------------

def test_the_realized_input_error_follows_the_models_damping_and_wind():
    from drake_reach.evaluation import model_acceleration, step_input_noise

    scenario = with_model("square", "rotorpy_hummingbird")
    c = scenario.model.velocity_drag
    model = LinearModel.double_integrator(damping=tuple(c), wind="force")
    rng = np.random.default_rng(3)
    steps, sub = 80, 8
    commands = rng.uniform(-0.8, 0.8, (steps, 2))
    eta = rng.uniform(-0.02, 0.02, (steps, 2))
    wind = rng.uniform(-0.1, 0.1, (steps, 2))
    Ad, Bd, Gd = model.discretize(DT / sub)
    x, states, times = np.array([0.0, 0.0, 0.4, -0.2]), [], []
    for k in range(steps):
        for j in range(sub):
            states.append(np.r_[x[:2], np.zeros(4), x[2:], np.zeros(4)])
            times.append((k * sub + j) * DT / sub)
            x = Ad @ x + Bd @ (commands[k] + eta[k]) + Gd @ wind[k]
    states.append(np.r_[x[:2], np.zeros(4), x[2:], np.zeros(4)])
    times.append(steps * DT)
    times, states = np.array(times), np.array(states)
    grid = np.arange(steps) * DT
    player_times = grid + 0.5 * DT
    recovered, _ = step_input_noise(grid, DT, times, states, player_times, commands,
                                    model_acceleration(scenario, grid, DT, times, states, wind))
    assert np.max(np.abs(recovered - eta)) < 1e-9
    # The drift model's k d alone (no damping term) would be wrong by about c |v|.
    undamped, _ = step_input_noise(grid, DT, times, states, player_times, commands, 0.0 * wind)
    assert np.max(np.abs(undamped - eta)) > 0.1


# ----- the command line ------------------------------------------------------------------

def test_without_the_extra_vehicle_rotorpy_exits_2_naming_it():
    code = ("import sys; sys.modules['rotorpy'] = None\n"
            "from drake_reach.cli import main\n"
            "sys.exit(main(['simulate', 'square', '--mode', 'safety-liveness', "
            "'--vehicle', 'rotorpy']))\n")
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               timeout=120)
    assert completed.returncode == 2, completed.stderr
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install -e ".[rotorpy]"' in lines[0], lines
    assert completed.stdout == ""


@pytest.mark.parametrize("argv, expected", [
    (["simulate", "square", "--mode", "safety", "--vehicle", "crazyflie"], "--vehicle"),
    (["simulate", "square", "--mode", "safety", "--model", "absent.toml"], "does not exist"),
    (["replay", "square", "--mode", "safety", "--out", "r.html", "--model", "absent.toml"],
     "does not exist"),
])
def test_bad_vehicle_arguments_exit_2_in_one_line(argv, expected, tmp_path, monkeypatch,
                                                  capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and expected in error[0]


def _synthetic_excitation_log(path, drag=(0.4, 0.55), lag=(25.0, 0.8, 0.013)):
    """A flight of the identification's own model (exact for its fit)."""
    commands = excitation_commands(12.0, DT, peak=1.0)
    means = lag_step_means(commands, DT, *lag)
    c = np.asarray(drag)
    velocities = np.zeros((len(commands) + 1, 2))
    for k, mean in enumerate(means):
        velocities[k + 1] = ((1 - 0.5 * c * DT) * velocities[k] + DT * mean) / (1 + 0.5 * c * DT)
    write_flight_log(path, np.arange(len(commands) + 1) * DT, commands, velocities)


def test_identify_through_the_command_line(tmp_path, capsys):
    log, out = tmp_path / "flight.csv", tmp_path / "vehicle.toml"
    _synthetic_excitation_log(log)
    assert cli.main(["identify", str(log), "--out", str(out), "--margin", "2"]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "velocity drag [0.4, 0.55]" in printed
    scenario = with_model("square", out)
    assert np.allclose(scenario.model.velocity_drag, [0.4, 0.55], rtol=1e-3)
    assert scenario.model.attitude_frequency == pytest.approx(25.0, rel=1e-3)
    assert scenario.model.lag_delay == pytest.approx(0.013, rel=1e-2)
    assert scenario.model.wind == "force" and 0 <= scenario.model.input_residual < 1e-3
    for argv, expected in (
            (["identify", str(log), "--out", str(out), "--margin", "0.5"], "margin must be >= 1"),
            (["identify", str(tmp_path / "absent.csv"), "--out", str(out)], "does not exist"),
            (["identify", str(log), "--out", str(tmp_path / "v.json")], ".toml"),
            (["identify", str(log), "--out", str(log)], "")):
        assert cli.main(argv) == 2, argv
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1 and expected in error[0], error
    assert log.read_text().startswith("t,u_x")       # the log was not replaced


# ----- RotorPy in the mission Diagram -----------------------------------------------------

def test_add_mission_names_a_bad_vehicle_and_refuses_what_rotorpy_does_not_fly():
    from pydrake.systems.framework import DiagramBuilder

    from drake_reach.cascade import CascadeGains
    from drake_reach.mission import add_mission

    with pytest.raises(ValueError, match="vehicle must be one of quadrotor, rotorpy"):
        add_mission(DiagramBuilder(), "square", "safety", vehicle="crazyflie")
    with pytest.raises(ValueError, match="cascade_gains is for the quadrotor"):
        add_mission(DiagramBuilder(), "square", "safety", vehicle="rotorpy",
                    cascade_gains=CascadeGains())
    heavy = load_scenario("square").replace(vehicle={"mass": 0.6})
    _rotorpy()
    with pytest.raises(ValueError, match="vehicle.mass .* RotorPy's Hummingbird"):
        add_mission(DiagramBuilder(), heavy, "safety", vehicle="rotorpy")


def _fly_rotorpy(scenario, seed=0):
    """(result, escapes and samples on the true state logged at RotorPy's controller
    period, that log's times) of one safety-liveness flight on RotorPy."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from drake_reach.evaluation import tube_escapes
    from drake_reach.mission import add_mission, configure_simulator, evaluate_mission
    from drake_reach.rotorpy_vehicle import control_period_for

    builder = DiagramBuilder()
    parts = add_mission(builder, scenario, "safety-liveness", seed=seed, vehicle="rotorpy")
    dense = LogVectorOutput(parts.quadrotor.GetOutputPort("state"), builder,
                            control_period_for(scenario.dt))
    simulator = Simulator(builder.Build())
    configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    result = evaluate_mission(parts, simulator.get_context())
    log = dense.FindLog(simulator.get_context())
    escapes = tube_escapes(result.records, log.sample_times(), log.data().T[:, [0, 1, 6, 7]])
    return result, escapes, log.sample_times()


@pytest.mark.rotorpy
@pytest.mark.slow
def test_a_rotorpy_mission_keeps_its_tubes_at_rotorpys_rate_and_the_mismatch_does_not(
        tmp_path):
    _rotorpy()
    short = load_scenario("square").replace(mission={"goals": [[1.5, 0.0], [1.5, 1.0]]})
    result, (escapes, checked), times = _fly_rotorpy(with_model(short, "rotorpy_hummingbird"))
    assert np.max(np.diff(times)) == pytest.approx(1.0 / 320.0)   # every controller tick
    assert checked > 0.9 * result.mission_time * 320
    assert result.goal_reached and result.outcome == "goal"
    assert (escapes, result.tube_escapes, result.collided) == (0, 0, False)
    assert result.uncertified_time == 0.0 and result.assumption_violations == 0
    assert result.input_bound_violations == 0
    # The same flight with the drag left out of the model escapes its tubes (so the
    # count above could fail) and the mission says so in flight.
    mismatch, (escapes, _), _ = _fly_rotorpy(with_model(short, _no_drag_model(
        tmp_path / "no_drag.toml")))
    assert escapes > 0 and mismatch.tube_escapes > 0
    assert mismatch.assumption_violations > 0 and mismatch.input_bound_violations > 0


@pytest.mark.rotorpy
@pytest.mark.slow
def test_simulate_vehicle_rotorpy_and_the_mismatch_through_the_command_line(tmp_path):
    # The command: the goal with no escape, no collision, no uncertified
    # second, exit 0; the drag removed in TOML: flagged, and not exit 0.
    _rotorpy()
    script = pathlib.Path(sys.executable).with_name("drake-reach")
    runs = {}
    for name, extra in (("identified", []),
                        ("no_drag", ["--model", str(_no_drag_model(tmp_path / "nd.toml"))])):
        out = tmp_path / f"{name}.json"
        completed = subprocess.run(
            [str(script), "simulate", "square", "--mode", "safety-liveness", "--vehicle",
             "rotorpy", "--json", str(out), *extra], capture_output=True, text=True,
            timeout=600)
        runs[name] = (completed, json.loads(out.read_text()))
    completed, summary = runs["identified"]
    assert completed.returncode == 0, completed.stderr
    assert "vehicle rotorpy, model rotorpy_hummingbird (built-in model)" in completed.stdout
    assert summary["outcome"] == "goal" and summary["tube_escapes"] == 0
    assert not summary["collided"] and summary["uncertified_time_s"] == 0.0
    completed, summary = runs["no_drag"]
    assert completed.returncode == 3
    (line,) = completed.stderr.strip().splitlines()
    assert "broke its promise" in line and f"{summary['tube_escapes']} tube escapes" in line
    # The flags the mission reports: in flight (the assumption monitor at a check;
    # issue 20's in-flight input-error monitor, when it lands, adds its own) and in
    # the log (steps whose realized eta_u left U).
    assert summary["assumption_violations"] > 0
    assert summary["input_bound_violations"] > 0


def test_the_studys_report_counts_what_its_flights_say(monkeypatch):
    # analysis/rotorpy_study.py's report on made-up rows: a mismatch flight that
    # escaped without an in-flight flag is named, and exits are counted.
    import importlib.util

    monkeypatch.syspath_prepend(str(ROOT / "analysis"))
    spec = importlib.util.spec_from_file_location("rotorpy_study",
                                                  ROOT / "analysis" / "rotorpy_study.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)

    def row(kind, name, seed, checks, escapes=0, flags=0):
        values = dict(kind=kind, scenario=name, seed=seed, checks=checks, goal_reached=True,
                      tube_escapes=escapes, tube_samples_checked=100, collided=False,
                      uncertified_time_s=0.0, assumption_violations=flags,
                      input_bound_violations=escapes, max_drift_m=0.05,
                      exit_status=3 if escapes else 0, mission_time_s=10.0, wall_s=5.0)
        if kind != "drake":
            values.update(dense_escapes=escapes, dense_samples=90, input_noise_peak=0.02,
                          tube_input_radius=0.08)
        return values

    rows = [row(kind, name, 0, checks, escapes, flags)
            for name in study.SCENARIOS
            for kind, checks, escapes, flags in (("rotorpy", 7, 0, 0), ("drake", 6, 0, 0),
                                                 ("no_drag", 12, 5, int(name != "crossing")))]
    text = "\n".join(study.report(rows, 1, 60.0, (1.0, 2.0)))
    assert "- square: +1: 1 (max +1)" in text
    assert "| all, RotorPy | 3 | 3 | 0 of 300 | 0 of 270 | 0 | 0 | 7 | 0 | 0 |" in text
    assert "Flights with a broken promise (tube escapes): 3 of 3; of those exiting 0: 0" in text
    assert "not flagged in flight: crossing seed 0 (escapes 5" in text
