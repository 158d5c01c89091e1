"""Identification of drag, attitude lag and residual input error from a flight log."""

import pathlib
import tomllib

import numpy as np
import pytest

from drake_reach.identification import (FlightLog, excitation_commands, identify,
                                        identify_command, lag_step_means, read_flight_log,
                                        write_flight_log)

DT = 1.0 / 40.0


def _simulate(commands, frequency, damping, delay, drag, noise=None, substeps=8):
    """v_xy at k dt of ``v' = a - c v + eta``, ``a = H(s) u``, from rest, by RK4 between
    every switch of the delayed command (t_k + delay) and of the noise (t_k); the step
    means of a come from its integral carried as a state.

    Returns (velocities (K+1, 2), step means of a (K, 2))."""
    count = len(commands)
    noise = np.zeros((count, 2)) if noise is None else noise
    flow = np.zeros((8, 8))    # [a (2), a' (2), v (2), integral of a (2)]
    flow[0:2, 2:4] = np.eye(2)
    flow[2:4, 0:2], flow[2:4, 2:4] = -frequency**2 * np.eye(2), -2 * damping * frequency * np.eye(2)
    flow[4:6, 0:2], flow[4:6, 4:6] = np.eye(2), -np.diag(drag)
    flow[6:8, 0:2] = np.eye(2)

    def derivative(state, command, eta):
        forcing = np.zeros(8)
        forcing[2:4], forcing[4:6] = frequency**2 * command, eta
        return flow @ state + forcing

    offset = delay - np.floor(delay / DT) * DT
    state, velocities, means = np.zeros(8), [np.zeros(2)], []
    for k in range(count):
        start, end = k * DT, (k + 1) * DT
        cuts = [start] + ([start + offset] if 0 < offset < DT else []) + [end]
        state[6:8] = 0.0
        for left, right in zip(cuts[:-1], cuts[1:]):
            step = int(np.floor((0.5 * (left + right) - delay) / DT))
            command = commands[step] if step >= 0 else np.zeros(2)
            h = (right - left) / substeps
            for _ in range(substeps):
                k1 = derivative(state, command, noise[k])
                k2 = derivative(state + 0.5 * h * k1, command, noise[k])
                k3 = derivative(state + 0.5 * h * k2, command, noise[k])
                k4 = derivative(state + h * k3, command, noise[k])
                state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        velocities.append(state[4:6].copy())
        means.append(state[6:8] / DT)
    return np.array(velocities), np.array(means)


@pytest.mark.parametrize("damping, delay", [(0.6, 0.0), (1.0, 0.013), (1.8, 0.04)])
def test_lag_step_means_are_the_filters_exact_step_means(damping, delay):
    commands = excitation_commands(3.0, DT, ramp=0.2)
    _, means = _simulate(commands, 25.0, damping, delay, drag=(0.0, 0.0), substeps=64)
    exact = lag_step_means(commands, DT, 25.0, damping, delay)
    assert np.max(np.abs(exact - means)) < 1e-9
    # The delay splits each step: rounding it to whole steps is visibly wrong.
    rounded = lag_step_means(commands, DT, 25.0, damping, np.round(delay / DT) * DT)
    assert delay == 0.0 or np.max(np.abs(rounded - means)) > 1e-2
    # Unit DC gain: a held command is delivered in full.
    assert np.allclose(lag_step_means(np.ones((200, 1)), DT, 25.0, damping, delay)[-1], 1.0)


def _synthetic_log(seed, frequency=25.0, damping=0.8, delay=0.013, drag=(0.4, 0.55),
                   input_error=0.02, velocity_noise=2e-4):
    rng = np.random.default_rng(seed)
    # Equal amplitudes (falloff 0): the most content near the lag for a noisy log.
    commands = excitation_commands(15.0, DT, falloff=0.0)
    # Bounded input error (uniform in a disc of radius input_error), held per step.
    angle = rng.uniform(0, 2 * np.pi, len(commands))
    radius = input_error * np.sqrt(rng.uniform(0, 1, len(commands)))
    eta = radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    velocities, _ = _simulate(commands, frequency, damping, delay, drag, noise=eta)
    measured = velocities + rng.uniform(-velocity_noise, velocity_noise, velocities.shape)
    return FlightLog(dt=DT, commands=commands, velocities=measured), eta


@pytest.mark.parametrize("seed", [0, 1])
def test_identify_recovers_a_known_linear_model_under_noise(seed):
    log, eta = _synthetic_log(seed)
    model = identify(log)
    assert np.allclose(model.velocity_drag, (0.4, 0.55), rtol=0.02)
    assert model.attitude_frequency == pytest.approx(25.0, rel=0.03)
    assert model.lag_damping == pytest.approx(0.8, rel=0.03)
    assert model.lag_delay == pytest.approx(0.013, abs=1e-3)
    # The residual is the input error plus differentiated sensor noise (up to
    # 2 * 2e-4 / dt = 0.016 m/s^2 per axis): the radius covers the true input error.
    largest = np.max(np.linalg.norm(eta, axis=1))
    assert largest <= model.residual_max <= largest + 0.03
    assert model.input_radius == pytest.approx(1.5 * model.residual_max)


def test_identify_refuses_a_log_that_does_not_excite_the_lag():
    velocities = np.zeros((401, 2))
    with pytest.raises(ValueError, match="does not determine the lag"):
        identify(FlightLog(dt=DT, commands=np.zeros((400, 2)), velocities=velocities))


def test_csv_log_round_trip_and_the_written_toml(tmp_path):
    log, _ = _synthetic_log(0)
    times = np.arange(len(log.velocities)) * DT + 2.0
    path = tmp_path / "flight.csv"
    write_flight_log(path, times, log.commands, log.velocities,
                     positions=np.cumsum(log.velocities, axis=0) * DT)
    read = read_flight_log(path)
    assert read.dt == pytest.approx(DT, rel=1e-9)
    assert np.array_equal(read.commands, log.commands)
    assert np.array_equal(read.velocities, log.velocities)
    model = identify_command(path, tmp_path / "model.toml", margin=1.25)
    tables = tomllib.loads((tmp_path / "model.toml").read_text())
    assert tables["model"]["velocity_drag"] == pytest.approx(model.velocity_drag, rel=1e-5)
    assert tables["model"]["attitude_frequency"] == pytest.approx(
        model.attitude_frequency, rel=1e-5)
    assert tables["model"]["lag_damping"] == pytest.approx(model.lag_damping, rel=1e-5)
    assert tables["model"]["lag_delay"] == pytest.approx(model.lag_delay, rel=1e-5)
    # The residual radius is the model's own: every tube's U covers it on top.
    assert tables["model"]["input_residual"] == pytest.approx(
        1.25 * model.residual_max, rel=1e-5)
    # A drag was identified: the wind pushes through it, the drift k is zero.
    assert tables["model"]["wind"] == "force"
    assert tables["uncertainty"] == {"drag": [0.0, 0.0]}
    # The file is a model file a scenario flies with.
    from drake_reach.settings import policy_settings
    from drake_reach.vehicle_model import with_model

    scenario = with_model("square", tmp_path / "model.toml")
    assert scenario.model.input_residual == pytest.approx(1.25 * model.residual_max, rel=1e-5)
    settings = policy_settings(scenario, "safety-liveness")
    assert settings.lag.model.damping == pytest.approx(model.lag_damping, rel=1e-5)
    assert np.allclose(-np.diag(settings.tube.model.A)[2:], model.velocity_drag, rtol=1e-5)
    assert settings.lag.model_residual == scenario.model.input_residual


def test_bad_logs_and_arguments_are_named(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,u_x,u_y,v_x\n0,0,0,0\n")
    with pytest.raises(ValueError, match="lacks the column.*v_y"):
        read_flight_log(path)
    with pytest.raises(ValueError, match="equally spaced"):
        FlightLog.from_arrays([0.0, 0.025, 0.06] + [0.1 + 0.025 * i for i in range(10)],
                              np.zeros((13, 2)), np.zeros((13, 2)))
    log, _ = _synthetic_log(0)
    with pytest.raises(ValueError, match="margin must be >= 1"):
        identify(log, margin=0.9)
    with pytest.raises(ValueError, match="velocities must have one row more"):
        FlightLog(dt=DT, commands=np.zeros((20, 2)), velocities=np.zeros((20, 2)))
    with pytest.raises(ValueError, match="peak must be at most acceleration_limit"):
        excitation_commands(peak=2.5, acceleration_limit=2.0)


def test_the_excitation_is_a_bounded_uncorrelated_multisine_from_and_to_rest():
    commands = excitation_commands(15.0, DT, peak=1.2, acceleration_limit=2.0)
    assert commands.shape == (600, 2)
    assert np.max(np.linalg.norm(commands, axis=1)) == pytest.approx(1.2)
    assert np.all(np.abs(commands[0]) < 1e-12) and np.all(np.abs(commands[-1]) < 1e-3)
    assert abs(np.corrcoef(commands.T)[0, 1]) < 0.1
    # Content spans the band: low for the drag, high for the lag.
    spectrum = np.abs(np.fft.rfft(commands[:, 0]))
    frequencies = np.fft.rfftfreq(len(commands), DT)
    assert spectrum[frequencies < 0.5].max() > 0.2 * spectrum.max()
    assert spectrum[frequencies > 2.0].max() > 0.2 * spectrum.max()


@pytest.mark.rotorpy
@pytest.mark.slow
def test_a_rotorpy_excitation_flight_recovers_its_parameter_files_drag_and_lag(monkeypatch):
    pytest.importorskip("rotorpy", reason="RotorPy is not installed "
                        "(pip install -e '.[rotorpy]')")
    from rotorpy.vehicles.hummingbird_params import quad_params

    # The script imports its siblings, as `python analysis/identify_rotorpy.py` does.
    monkeypatch.syspath_prepend(str(pathlib.Path(__file__).resolve().parents[1] / "analysis"))

    from drake_reach.rotorpy_vehicle import DEFAULT_CONTROL_PERIOD, fly_commands
    from identify_rotorpy import parameter_file_values, true_lag

    commands = excitation_commands(12.0, DT)
    times, states = fly_commands(commands, DT, accuracy=1e-4)
    model = identify(FlightLog.from_arrays(times, commands, states[:, 6:8]))
    values = parameter_file_values(quad_params, DEFAULT_CONTROL_PERIOD)
    # Rotor drag n k_d omega_hover / m; RotorPy's quadratic body drag adds about 1%.
    assert np.allclose(model.velocity_drag, values["drag"], rtol=0.10)
    # The lag the parameter file implies (SE3Control's gains through tau_m, the
    # controller's hold and latency, rotor-drag rate damping), projected on the
    # model's family without RotorPy code (analysis/identify_rotorpy.py).
    truth = true_lag(commands, DT, values)
    assert model.attitude_frequency == pytest.approx(truth.attitude_frequency, rel=0.10)
    assert model.lag_damping == pytest.approx(truth.lag_damping, rel=0.10)
    assert model.lag_delay == pytest.approx(truth.lag_delay, rel=0.10)
    mean_delay = 2 * model.lag_damping / model.attitude_frequency + model.lag_delay
    assert mean_delay == pytest.approx(np.mean(values["mean_delay"]), rel=0.05)
    # The naive reading (sqrt(kp_att), no motor lag) is not what RotorPy flies.
    assert abs(model.attitude_frequency / values["naive_frequency"] - 1) > 0.1
    assert model.residual_max < 0.01


def test_a_flight_log_from_dense_logs_reads_the_commands_of_each_step():
    from drake_reach.identification import flight_log_from_samples

    # Dense logs as Drake's loggers keep them: samples at every tick and between;
    # a sample at a tick records the command from before that tick's update.
    commands = excitation_commands(3.0, DT, ramp=0.2)
    sub = np.arange(0, len(commands) * 4 + 1) * DT / 4
    step = np.minimum(np.ceil(sub / DT - 1e-9).astype(int) - 1, len(commands) - 1)
    logged = np.where(step[:, None] >= 0, commands[np.maximum(step, 0)], 0.0)
    states = np.zeros((len(sub), 12))
    states[:, 6], states[:, 7] = np.sin(sub), np.cos(sub)
    log = flight_log_from_samples(DT, sub, states, sub, logged)
    assert np.array_equal(log.commands, commands)
    ticks = np.arange(len(commands) + 1) * DT
    assert np.allclose(log.velocities, np.stack([np.sin(ticks), np.cos(ticks)], axis=1))
    # Samples at the ticks only (integrator steps of one tick): the one at t_{k+1}
    # still holds step k's command.
    ticks_only = flight_log_from_samples(DT, sub, states, sub[::4], logged[::4])
    assert np.array_equal(ticks_only.commands, commands)
    with pytest.raises(ValueError, match=r"a sample in every step \(t_k, t_k\+1\]"):
        flight_log_from_samples(DT, sub, states, sub[::8], logged[::8])
