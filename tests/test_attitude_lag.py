"""The predicted cascade lag (drake_reach.attitude_lag): against the nonlinear
vehicle, against its own definition, and the reach tube that follows it."""

import numpy as np
import pytest

from drake_reach.cascade_flight import fly_commands
from drake_reach.attitude_lag import RESIDUAL_FLOOR, predict_lag
from drake_reach.cascade import CascadeGains, lag_error_bound
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel, expm
from drake_reach.settings import LAG_MARGIN
from drake_reach.reach_tube import reach_tube

DT = 1.0 / 40.0
OMEGA = CascadeGains().attitude_frequency
MODEL = LinearModel.double_integrator((0.0, 0.0))


def jerky_commands(seed, count=400, jerk=1.5, step=(0.05, -0.03)):
    """A jerk-limited random ramp with one command step (what a replan seam can be)."""
    rng = np.random.default_rng(seed)
    jerks = np.repeat(rng.uniform(-jerk, jerk, size=(count // 20, 2)), 20, axis=0)
    commands = np.cumsum(jerks * DT, axis=0)
    commands[count // 3:] += step
    return commands


def predicted_error(commands, times):
    """e_hat(t) = sum_j g(t - t_j) Delta u_j from hover, the definition."""
    steps = np.diff(np.vstack([np.zeros(2), commands]), axis=0)
    error = np.zeros((len(times), 2))
    for j, change in enumerate(steps):
        lag = times - j * DT
        active = lag >= 0
        error[active] += ((1 + OMEGA * lag[active]) * np.exp(-OMEGA * lag[active]))[:, None] * change
    return error


def test_the_prediction_follows_the_nonlinear_cascade_within_its_margin():
    commands = jerky_commands(3)
    flight = fly_commands(commands, DT, log_period=1.0 / 1024.0)
    # Off the ticks (a log sample on a tick may see either command).
    off_tick = np.abs(flight.times / DT - np.round(flight.times / DT)) > 1e-6
    times = flight.times[off_tick]
    flown = -flight.acceleration_errors()[off_tick]          # e = u - a
    bound = lag_error_bound(commands, DT, OMEGA)[np.minimum((times / DT).astype(int),
                                                            len(commands) - 1)]
    residual = np.linalg.norm(flown - predicted_error(commands, times), axis=1)
    assert np.linalg.norm(flown, axis=1).max() > 0.1         # a real lag is flown
    # Measured 0.14% of the bound (analysis/results/cascade_error.md); the tube
    # assumes (LAG_MARGIN - 1) of it.
    assert np.all(residual <= 0.01 * bound + 1e-5)
    assert np.all(residual <= (LAG_MARGIN - 1.0) * bound + RESIDUAL_FLOOR)


def test_offsets_are_the_flown_states_minus_the_double_integrator():
    commands = jerky_commands(5)
    flight = fly_commands(commands, DT)
    truth = flight.step_states[:, [0, 1, 6, 7]]
    Ad, Bd, _ = MODEL.discretize(DT)
    start, steps = 120, 200
    lag = predict_lag(MODEL, DT, commands[start - 40:start], commands[start:start + steps],
                      OMEGA)
    state = truth[start].copy()
    plain, predicted = [], []
    for k in range(steps):
        state = Ad @ state + Bd @ commands[start + k]
        plain.append(np.linalg.norm(truth[start + k + 1, :2] - state[:2]))
        predicted.append(np.linalg.norm(truth[start + k + 1, :2] - state[:2]
                                        - lag.offsets[k + 1, :2]))
    assert max(plain) > 0.05          # ignoring the lag is centimetres off
    # Predicting it removes 99% of that (the prediction misses the acceleration by
    # 0.14% of the lag bound; its double integral over 5 s is what is left).
    assert max(predicted) < 0.01 * max(plain)


def test_step_means_and_bounds_follow_the_definition():
    commands = jerky_commands(7, count=120)
    history, inputs = commands[:30], commands[30:]      # under a second: from rest
    lag = predict_lag(MODEL, DT, history, inputs, OMEGA)
    fine = (np.arange(len(inputs))[:, None] + (np.arange(2000) + 0.5)[None, :] / 2000) * DT
    values = predicted_error(commands, (fine + 30 * DT).ravel()).reshape(len(inputs), 2000, 2)
    np.testing.assert_allclose(lag.step_means, values.mean(axis=1), atol=1e-7)
    assert np.all(np.linalg.norm(values, axis=2).max(axis=1) <= lag.step_bounds + 1e-12)
    assert lag.offsets.shape == (len(inputs) + 1, 4) and np.all(lag.offsets[0] == 0)


def test_a_long_held_command_has_no_lag():
    held = np.tile([0.3, -0.2], (40, 1))
    lag = predict_lag(MODEL, DT, held, held[:20], OMEGA)
    np.testing.assert_allclose(lag.offsets, 0.0, atol=1e-12)
    np.testing.assert_allclose(lag.step_means, 0.0, atol=1e-12)


def _lagged_flight(commands, history, x0, noise, wind, substeps):
    """The linear lagged model flown exactly with eta_u and d constant on each
    of ``substeps`` pieces of a step (so they switch inside steps)."""
    n, m = 4, 2
    size = n + 2 * m
    A = np.zeros((size, size))
    A[:n, :n] = MODEL.A
    A[:n, n:n + m] = MODEL.B
    A[n:n + m, n + m:] = np.eye(m)
    A[n + m:, n:n + m] = -OMEGA**2 * np.eye(m)
    A[n + m:, n + m:] = -2 * OMEGA * np.eye(m)
    inputs = np.zeros((size, 3 * m))
    inputs[n + m:, :m] = OMEGA**2 * np.eye(m)     # the command, through the filter
    inputs[:n, m:2 * m] = MODEL.B                 # eta_u, on the delivered acceleration
    inputs[:n, 2 * m:] = MODEL.G                  # the wind
    h = DT / substeps
    augmented = np.zeros((size + 3 * m,) * 2)
    augmented[:size, :size] = A * h
    augmented[:size, size:] = inputs * h
    exponential = expm(augmented)
    Ad, Bd = exponential[:size, :size], exponential[:size, size:]
    z = np.zeros(size)
    if len(history) >= 40:
        z[n:n + m] = history[0]
    for command in history:
        for _ in range(substeps):
            z = Ad @ z + Bd @ np.concatenate([command, np.zeros(2 * m)])
    z[:n] = x0
    samples, between = [z[:n].copy()], []
    for k, command in enumerate(commands):
        for i in range(substeps):
            z = Ad @ z + Bd @ np.concatenate([command, noise[k, i], wind[k, i]])
            if i < substeps - 1:
                between.append((k + (i + 1) / substeps, z[:2].copy()))
        samples.append(z[:n].copy())
    return np.array(samples), between


def _boundary(rng, radius, shape):
    directions = rng.normal(size=shape)
    return radius * directions / np.linalg.norm(directions, axis=-1, keepdims=True)


@pytest.mark.parametrize("seed", range(6))
def test_the_tube_that_follows_the_prediction_contains_every_sampled_flight(seed):
    # Lemma 1 for the predicted-lag tube: initial states on the boundary of the
    # initial set, eta_u and the wind on the boundary of their balls, switching
    # four times per step; every sample inside tube[k], every point between
    # samples inside the between-sample set (support functions, 256 directions).
    rng = np.random.default_rng(seed)
    commands = jerky_commands(seed, count=240)
    history, inputs = commands[:40], commands[40:]
    lag = predict_lag(MODEL, DT, history, inputs, OMEGA)
    residual = (LAG_MARGIN - 1.0) * lag.step_bounds.max() + RESIDUAL_FLOOR
    noise_radius = 0.03 + residual
    wind_radius = 0.014
    initial = Ellipsoid(np.array([0.3, -0.1, 0.2, 0.1]), 1e-4 * np.eye(4))
    tube = reach_tube(MODEL, initial, inputs, DT, noise_radius**2 * np.eye(2),
                      disturbance=Ellipsoid(np.zeros(2), wind_radius**2 * np.eye(2)), lag=lag)
    plain = reach_tube(MODEL, initial, inputs, DT, noise_radius**2 * np.eye(2),
                       disturbance=Ellipsoid(np.zeros(2), wind_radius**2 * np.eye(2)))
    angles = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    escapes_without_lag = 0
    deepest = 0.0
    for flight in range(8):
        x0 = initial.center + 1e-2 * _boundary(rng, 1.0, 4)
        if flight % 2:
            # Switching at random inside steps.
            noise = _boundary(rng, noise_radius, (len(inputs), 4, 2))
            wind = _boundary(rng, wind_radius, (len(inputs), 4, 2))
        else:
            # The worst case for a direction l: both held on l (the position's
            # support function in l is attained), which puts the flight on the
            # boundary of the tube.
            aim = _boundary(rng, 1.0, 2)
            x0 = initial.center + 1e-2 * np.concatenate([aim, aim]) / np.sqrt(2)
            noise = np.broadcast_to(noise_radius * aim, (len(inputs), 4, 2))
            wind = np.broadcast_to(wind_radius * aim, (len(inputs), 4, 2))
        samples, between = _lagged_flight(inputs, history, x0, noise, wind, 4)
        assert np.all(tube.shapes is not None)
        for k, state in enumerate(samples):
            assert tube[k].contains(state, tol=1e-9), (k, state)
            escapes_without_lag += not plain[k].contains(state)
            if k > 0:
                offset = state[:2] - tube.centers[k, :2]
                deepest = max(deepest, float(offset @ np.linalg.solve(
                    tube.shapes[k, :2, :2], offset)))
        for step, position in between:
            k = int(step)
            s = step - k
            h = lambda j: np.sqrt(np.einsum("di,ij,dj->d", directions,
                                            tube.shapes[j, :2, :2], directions))
            center = (1 - s) * tube.centers[k, :2] + s * tube.centers[k + 1, :2]
            bound = (1 - s) * h(k) + s * h(k + 1) + tube.interpolation_error[k]
            assert np.all((position - center) @ directions.T <= bound + 1e-9)
    # The worst cases reach the tube's boundary (it is tight, not just large), and
    # without the prediction the same small U would not hold.
    assert deepest > 0.9
    assert escapes_without_lag > 0


def test_reach_tube_rejects_a_lag_of_the_wrong_length():
    commands = jerky_commands(1, count=60)
    lag = predict_lag(MODEL, DT, commands[:10], commands[10:40], OMEGA)
    with pytest.raises(ValueError, match="lag must predict 50 steps"):
        reach_tube(MODEL, Ellipsoid(np.zeros(4), 1e-4 * np.eye(4)), commands[10:], DT,
                   0.01, lag=lag)


def test_the_online_simulation_corrects_the_lag_it_predicts():
    # The lagged online simulation flies the PD law on the lagged model: its states
    # stay near the plan, where the same plan's plain commands, flown through the
    # lag, drift by centimetres (the overshoot at the corners).
    from drake_reach.attitude_lag import filter_state, lagged_discretization
    from drake_reach.online_simulation import replan

    start = np.zeros(4)
    goals = np.array([[2.0, 0.0], [2.0, 2.0]])
    common = dict(start_time=0.0, horizon_steps=200, dt=DT, max_speed=0.75, clearance=0.1)
    plain = replan(start, goals, **common)
    lagged = replan(start, goals, attitude_frequency=OMEGA,
                    lag_state=filter_state(DT, np.zeros((0, 2)), OMEGA), **common)
    assert np.abs(lagged.states[:, :2] - lagged.planned_positions).max() < 0.02
    Ad, Bd = lagged_discretization(MODEL, DT, OMEGA)
    z = np.zeros(8)
    drift = 0.0
    for k, command in enumerate(plain.inputs):
        z = Ad @ z + Bd @ command
        drift = max(drift, float(np.linalg.norm(z[:2] - plain.planned_positions[k + 1])))
    assert drift > 0.05


def test_mission_tubes_are_centred_on_the_lagged_nominal():
    # The scheduler's two uses of the prediction agree: the online simulation's
    # lagged states are the tube's centers (eq. 3 plus the predicted lag's
    # offsets), to rounding, for every plan of a flight.
    from drake_reach.mission import simulate

    result = simulate("square", "safety-liveness", 0)
    tubes = [r for r in result.records if r.tube is not None]
    assert len(tubes) >= 5
    for record in tubes:
        assert record.predicted_lag is not None
        np.testing.assert_allclose(record.tube.centers, record.plan.states, atol=1e-9)
