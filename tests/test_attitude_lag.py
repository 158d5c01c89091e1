"""The predicted cascade lag (drake_reach.attitude_lag): against the nonlinear
vehicle, against its own definition, and the reach tube that follows it."""

import numpy as np
import pytest

from drake_reach.cascade_flight import fly_commands
from drake_reach.attitude_lag import RESIDUAL_FLOOR, predict_lag
from drake_reach.attitude_lag import lag_error_bound
from drake_reach.cascade import CascadeGains
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel, expm
from drake_reach.settings import LAG_MARGIN
from drake_reach.reach_tube import reach_tube

from helpers import DT, OMEGA, boundary, jerky_commands, lagged_flight  # noqa: E402
from helpers import LAG_MODEL as MODEL  # noqa: E402


def predicted_error(commands, times):
    """e_hat(t) = sum_j g(t - t_j) Delta u_j from hover, the definition."""
    steps = np.diff(np.vstack([np.zeros(2), commands]), axis=0)
    error = np.zeros((len(times), 2))
    for j, change in enumerate(steps):
        lag = times - j * DT
        active = lag >= 0
        error[active] += ((1 + OMEGA * lag[active]) * np.exp(-OMEGA * lag[active]))[:, None] * change
    return error


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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
        x0 = initial.center + 1e-2 * boundary(rng, 1.0, 4)
        if flight % 2:
            # Switching at random inside steps.
            noise = boundary(rng, noise_radius, (len(inputs), 4, 2))
            wind = boundary(rng, wind_radius, (len(inputs), 4, 2))
        else:
            # The worst case for a direction l: both held on l (the position's
            # support function in l is attained), which puts the flight on the
            # boundary of the tube.
            aim = boundary(rng, 1.0, 2)
            x0 = initial.center + 1e-2 * np.concatenate([aim, aim]) / np.sqrt(2)
            noise = np.broadcast_to(noise_radius * aim, (len(inputs), 4, 2))
            wind = np.broadcast_to(wind_radius * aim, (len(inputs), 4, 2))
        samples, between = lagged_flight(inputs, history, x0, noise, wind, 4)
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


@pytest.mark.slow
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


# ----- a lag given by its parameters (LagModel) ----------------------------------------

from drake_reach.attitude_lag import (LagModel, as_lag_model, filter_state,  # noqa: E402
                                      history_steps, lagged_discretization)

#: RotorPy-like (issue 21: omega_n 23.3 rad/s, a 5 ms motor lag), an underdamped lag
#: with a delay of two whole steps, and an overdamped one half a step late.
LAGS = (LagModel(23.3, 0.7, 0.005), LagModel(15.0, 0.4, 2 * DT), LagModel(15.0, 1.5, DT / 2))
SUBSTEPS = 40   # a multiple of tau / (dt / SUBSTEPS) for every lag above


def _fine_lagged_flight(model, lag, commands, start, x0, noise=None, wind=None, plan=0):
    """The vehicle behind ``lag`` flown exactly on SUBSTEPS pieces per step, the
    delayed command constant on each piece (tau is a whole number of pieces):
    state [x; y; y'; int y], from rest (``start`` 0) or at steady state at
    ``commands[0]`` held forever before (``start`` 1); x is set to ``x0`` at step
    ``plan``, and eta_u and the wind (one row per piece) act from there. Returns
    the states at the pieces' ends from step ``plan`` on."""
    n, m = model.num_states, 2
    size = n + 3 * m
    A = np.zeros((size, size))
    A[:n, :n] = model.A
    A[:n, n:n + m] = model.B
    A[n:n + m, n + m:2 * m + n] = np.eye(m)
    A[n + m:n + 2 * m, n:n + m] = -lag.frequency**2 * np.eye(m)
    A[n + m:n + 2 * m, n + m:n + 2 * m] = -2 * lag.damping * lag.frequency * np.eye(m)
    A[n + 2 * m:, n:n + m] = np.eye(m)
    inputs = np.zeros((size, 3 * m))
    inputs[n + m:n + 2 * m, :m] = lag.frequency**2 * np.eye(m)
    inputs[:n, m:2 * m] = model.B
    inputs[:n, 2 * m:] = model.G
    h = DT / SUBSTEPS
    augmented = np.zeros((size + 3 * m,) * 2)
    augmented[:size, :size] = A * h
    augmented[:size, size:] = inputs * h
    exponential = expm(augmented)
    Ad, Bd = exponential[:size, :size], exponential[:size, size:]
    late = int(round(lag.delay / h))
    z = np.zeros(size)
    if start:
        z[n:n + m] = commands[0]
    total, first = len(commands) * SUBSTEPS, plan * SUBSTEPS
    noise = np.zeros((total - first, m)) if noise is None else noise
    wind = np.zeros((total - first, m)) if wind is None else wind
    states = []
    for i in range(total):
        if i == first:
            z[:n] = x0
            states.append(z.copy())
        j = (i - late) // SUBSTEPS
        delayed = commands[j] if j >= 0 else (commands[0] if start else np.zeros(m))
        signals = (noise[i - first], wind[i - first]) if i >= first else (np.zeros(m),) * 2
        z = Ad @ z + Bd @ np.concatenate([delayed, *signals])
        if i >= first:
            states.append(z.copy())
    return np.array(states)


@pytest.mark.parametrize("lag", LAGS, ids=str)
@pytest.mark.parametrize("full", [False, True], ids=["from rest", "a full history"])
def test_the_prediction_is_exact_for_a_lag_given_by_its_parameters(lag, full):
    # Offsets, step means and step bounds against the definition: the continuous
    # lagged vehicle flown exactly (40 pieces per step).
    commands = jerky_commands(11, count=200 if full else 100)
    split = history_steps(DT, lag) if full else 25
    history, inputs = commands[:split], commands[split:]
    lag_prediction = predict_lag(MODEL, DT, history, inputs, lag)
    flown = _fine_lagged_flight(MODEL, lag, commands, int(full), np.zeros(4))
    Ad, Bd, _ = MODEL.discretize(DT)
    at_ticks = flown[::SUBSTEPS]
    plain = [at_ticks[split, :4]]
    for command in inputs:
        plain.append(Ad @ plain[-1] + Bd @ command)
    np.testing.assert_allclose(lag_prediction.offsets, at_ticks[split:, :4] - plain, atol=1e-9)
    integral = at_ticks[split:, -2:]
    np.testing.assert_allclose(lag_prediction.step_means,
                               inputs - np.diff(integral, axis=0) / DT, atol=1e-9)
    # |e(t)| on every piece's end stays within L_k and reaches it (a tight bound).
    error = np.linalg.norm(np.repeat(inputs, SUBSTEPS, axis=0)
                           - flown[split * SUBSTEPS + 1:, 4:6], axis=1).reshape(-1, SUBSTEPS)
    assert np.all(error.max(axis=1) <= lag_prediction.step_bounds + 1e-9)
    assert np.max(error.max(axis=1) / lag_prediction.step_bounds) > 0.8
    # The lagged discretization flies the same states from the filter state.
    Al, Bl = lagged_discretization(MODEL, DT, lag)
    z = np.concatenate([at_ticks[split, :4], filter_state(DT, history, lag)])
    for k, command in enumerate(inputs):
        z = Al @ z + Bl @ command
    np.testing.assert_allclose(z[:4], at_ticks[-1, :4], atol=1e-9)


def test_a_float_frequency_is_the_cascade_bit_for_bit():
    commands = jerky_commands(12, count=160)
    for history in (commands[:25], commands[:40]):
        inputs = commands[len(history):]
        as_float = predict_lag(MODEL, DT, history, inputs, OMEGA)
        as_model = predict_lag(MODEL, DT, history, inputs, LagModel(OMEGA))
        for name in ("offsets", "step_means", "step_bounds"):
            np.testing.assert_array_equal(getattr(as_float, name), getattr(as_model, name))
        np.testing.assert_array_equal(filter_state(DT, history, OMEGA),
                                      filter_state(DT, history, LagModel(OMEGA, 1.0, 0.0)))
    np.testing.assert_array_equal(lag_error_bound(commands, DT, OMEGA),
                                  lag_error_bound(commands, DT, LagModel(OMEGA)))
    for a, b in zip(lagged_discretization(MODEL, DT, OMEGA),
                    lagged_discretization(MODEL, DT, LagModel(OMEGA))):
        np.testing.assert_array_equal(a, b)
    # The general formulas (any damping, delays) agree with the cascade's own.
    from drake_reach.attitude_lag import _cascade_step_means, _step_means
    start = filter_state(DT, commands[:40], OMEGA)
    np.testing.assert_allclose(_step_means(DT, start, commands[40:], LagModel(OMEGA)),
                               _cascade_step_means(DT, commands[:40], commands, OMEGA),
                               atol=1e-13)
    near = LagModel(OMEGA, 1.0 - 1e-9).kernel_bounds(60, DT)
    np.testing.assert_allclose(near, LagModel(OMEGA).kernel_bounds(60, DT), atol=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("damping", [0.3, 0.7, 1.0, 1.0 + 1e-9, 1.5, 4.0])
def test_step_error_and_its_step_maxima_follow_the_filter(damping):
    lag = LagModel(15.0, damping, 0.013)
    times = np.linspace(0.0, 0.8, 8001)
    # 1 - the step response of the filter (expm of its companion matrix), delayed.
    A = np.array([[0.0, 1.0], [-lag.frequency**2, -2 * damping * lag.frequency]])
    response = [(np.linalg.solve(A, (expm(A * max(t - lag.delay, 0.0)) - np.eye(2))
                                 @ np.array([0.0, lag.frequency**2])))[0] for t in times]
    np.testing.assert_allclose(lag.step_error(times), 1.0 - np.array(response), atol=1e-9)
    bounds = lag.kernel_bounds(32, DT)
    values = np.abs(lag.step_error(times))
    dense = np.array([values[250 * i:250 * (i + 1) + 1].max() for i in range(32)])  # both ends
    assert np.all(bounds >= dense - 1e-12)
    np.testing.assert_allclose(bounds, dense, atol=2e-5)
    assert lag.memory() > 1.0 / lag.frequency
    assert np.abs(lag.step_error(lag.memory() + np.linspace(0, 2, 200))).max() <= 1e-7


def test_history_steps_and_bad_lags():
    assert history_steps(DT, OMEGA) == 40 and history_steps(DT, LagModel(OMEGA)) == 40
    assert history_steps(DT, LagModel(5.0, 0.5, 0.2)) > 100
    assert as_lag_model(20) == LagModel(20.0)
    for bad, match in ((0.0, "attitude_frequency must be > 0"), ("fast", "a LagModel"),
                       (True, "a LagModel")):
        with pytest.raises(ValueError, match=match):
            as_lag_model(bad)
    for arguments, match in ((dict(frequency=-1.0), "frequency must be > 0"),
                             (dict(frequency=20.0, damping=0.0), "damping must be > 0"),
                             (dict(frequency=20.0, delay=-0.01), "delay must be >= 0")):
        with pytest.raises(ValueError, match=match):
            LagModel(**arguments)
    with pytest.raises(ValueError, match="attitude_frequency"):
        lag_error_bound(np.zeros((3, 2)), DT, -20.0)


@pytest.mark.parametrize("wind_reading", ["drift", "force"])
def test_a_damped_tube_following_a_rotorpy_like_lag_holds_lemma_1(wind_reading):
    # The tube of a damped model whose centers follow LagModel(23.3, 0.7, 5 ms):
    # flights of that vehicle with eta_u and the wind on their balls' boundaries
    # (switching four times per step, or held along one direction) stay inside it
    # at and between samples and reach its boundary; the same U around the
    # prediction of the cascade's lag at the same omega_n (no damping ratio, no
    # delay) is escaped.
    lag = LAGS[0]
    model = LinearModel.double_integrator(drag=(0.1, 0.1) if wind_reading == "drift" else (0, 0),
                                          damping=(0.45, 0.3), wind=wind_reading)
    rng = np.random.default_rng(40)
    commands = jerky_commands(13, count=history_steps(DT, lag) + 120)
    history, inputs = commands[:-120], commands[-120:]
    prediction = predict_lag(model, DT, history, inputs, lag)
    noise_radius = 0.03 + (LAG_MARGIN - 1.0) * prediction.step_bounds.max() + RESIDUAL_FLOOR
    wind_radius = 0.014
    initial = Ellipsoid(np.array([0.3, -0.1, 0.2, 0.1]), 1e-4 * np.eye(4))
    arguments = (model, initial, inputs, DT, noise_radius**2 * np.eye(2))
    wind_set = Ellipsoid(np.zeros(2), wind_radius**2 * np.eye(2))
    tube = reach_tube(*arguments, disturbance=wind_set, lag=prediction)
    cascade = reach_tube(*arguments, disturbance=wind_set,
                         lag=predict_lag(model, DT, history, inputs, lag.frequency))
    angles = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    pieces = len(inputs) * SUBSTEPS
    deepest, escapes = 0.0, 0
    for flight in range(6):
        aim = boundary(rng, 1.0, 2)
        if flight % 2:
            noise = np.repeat(boundary(rng, noise_radius, (pieces // 10, 2)), 10, axis=0)
            wind = np.repeat(boundary(rng, wind_radius, (pieces // 10, 2)), 10, axis=0)
        else:
            noise = np.tile(noise_radius * aim, (pieces, 1))
            wind = np.tile(wind_radius * aim, (pieces, 1))
        x0 = initial.center + 1e-2 * np.concatenate([aim, aim]) / np.sqrt(2)
        # The flight starts at the plan with the lag's state the history left.
        flown = _fine_lagged_flight(model, lag, np.vstack([history, inputs]), 1, x0, noise,
                                    wind, plan=len(history))[:, :4]
        for k in range(len(inputs) + 1):
            state = flown[k * SUBSTEPS]
            assert tube[k].contains(state, tol=1e-9), (k, state)
            escapes += not cascade[k].contains(state)
            if k:
                offset = state[:2] - tube.centers[k, :2]
                deepest = max(deepest, float(offset @ np.linalg.solve(tube.shapes[k, :2, :2],
                                                                      offset)))
        for k in range(len(inputs)):
            h = [np.sqrt(np.einsum("di,ij,dj->d", directions, tube.shapes[j, :2, :2],
                                   directions)) for j in (k, k + 1)]
            for i in range(1, SUBSTEPS, 4):
                s = i / SUBSTEPS
                center = (1 - s) * tube.centers[k, :2] + s * tube.centers[k + 1, :2]
                bound = (1 - s) * h[0] + s * h[1] + tube.interpolation_error[k]
                offset = flown[k * SUBSTEPS + i, :2] - center
                assert np.all(offset @ directions.T <= bound + 1e-9)
    print(f"\n{wind_reading}: depth {deepest:.4f}; {escapes} of {6 * (len(inputs) + 1)} "
          f"samples outside the cascade-lag tube")
    assert deepest > 0.9
    assert escapes > 0
