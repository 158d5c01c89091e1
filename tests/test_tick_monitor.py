"""The per-tick monitor's window test (drake_reach.tick_monitor) against exact flights
of the lagged linear model: no alarm while eta_u, the wind and the velocity sensor
keep their bounds (on the boundary, switching inside steps), and an alarm as soon as
eta_u leaves its bound by 2% along the worst direction."""

import numpy as np
import pytest

from drake_reach.attitude_lag import LagModel, lagged_discretization, predict_lag
from drake_reach.linear_model import LinearModel
from drake_reach.tick_monitor import LaggedVelocity, window_bounds, window_violated

from helpers import lagged_flight_matrices

DT = 1.0 / 40.0
LAG = LagModel(20.0)
INPUT_RADIUS = 0.09
WIND_RADIUS = 0.014
SENSOR_RADIUS = 0.01
SUBSTEPS = 4
STEPS = 160
WINDOW = 120
MODELS = {"drift": LinearModel.double_integrator((0.1, 0.2)),
          "damped": LinearModel.double_integrator((0.1, 0.2), damping=(0.4, 0.3))}


def _commands(seed):
    """A jerk-limited ramp plus a feedback-like part that jumps every tick."""
    rng = np.random.default_rng(seed)
    jerks = np.repeat(rng.uniform(-1.5, 1.5, size=(STEPS // 20, 2)), 20, axis=0)
    return np.cumsum(jerks * DT, axis=0) + rng.uniform(-0.05, 0.05, size=(STEPS, 2))


def _velocities(model, commands, noise, wind):
    """v(t_k) of the lagged model flown exactly, eta_u and the wind constant on
    each of SUBSTEPS pieces of a step; the lag from rest at t = 0."""
    size = 8
    Ad, Bd = lagged_flight_matrices(model, LAG.frequency, DT / SUBSTEPS)
    z, velocities = np.zeros(size), [np.zeros(2)]
    for k, command in enumerate(commands):
        for i in range(SUBSTEPS):
            z = Ad @ z + Bd @ np.concatenate([command, noise[k, i], wind[k, i]])
        velocities.append(z[2:4].copy())
    return np.array(velocities)


def _monitor(model, commands, measured, input_radius=INPUT_RADIUS, sensor=SENSOR_RADIUS):
    """(alarms, the largest |l . r| / h_w(l)) of the window test run tick by tick,
    as ``two_rate`` runs it: predictions advanced with the lagged response."""
    bounds = window_bounds(model, DT, input_radius**2 * np.eye(2),
                           WIND_RADIUS**2 * np.eye(2), sensor**2 * np.eye(2), WINDOW)
    lagged = LaggedVelocity(model, DT, LAG)
    lag_state, predictions = np.zeros(lagged.lag_size), np.zeros((0, 2))
    alarms, worst = [], 0.0
    from drake_reach.tick_monitor import _DIRECTIONS
    for j, command in enumerate(commands):
        if len(predictions):
            alarms += [j] if window_violated(bounds, measured[j], predictions) else []
            reach = np.abs((measured[j] - predictions) @ _DIRECTIONS.T)
            worst = max(worst, float(np.max(reach / bounds.bounds[:len(predictions)])))
        increment, lag_state = lagged.step(lag_state, command)
        fresh = lagged.transition @ measured[j] + increment
        predictions = np.vstack([fresh, predictions @ lagged.transition.T + increment])[:WINDOW]
    return alarms, worst


def _boundary(rng, radius, shape):
    directions = rng.normal(size=shape)
    return radius * directions / np.linalg.norm(directions, axis=-1, keepdims=True)


def _aligned(radius, aim):
    return np.broadcast_to(radius * aim, (STEPS, SUBSTEPS, 2))


def _alternating_sensor(aim):
    # +r_V at even ticks, -r_V at odd ones: every odd-length window sees 2 r_V.
    return SENSOR_RADIUS * aim * (-1.0) ** np.arange(STEPS + 1)[:, None]


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("seed", range(3))
def test_no_alarm_while_every_bound_holds(name, seed):
    model = MODELS[name]
    rng = np.random.default_rng(seed)
    commands = _commands(seed)
    # Switching on the boundary inside steps, the sensor on its boundary.
    velocities = _velocities(model, commands, _boundary(rng, INPUT_RADIUS, (STEPS, SUBSTEPS, 2)),
                             _boundary(rng, WIND_RADIUS, (STEPS, SUBSTEPS, 2)))
    measured = velocities + _boundary(rng, SENSOR_RADIUS, (STEPS + 1, 2))
    alarms, worst = _monitor(model, commands, measured)
    assert alarms == [] and worst < 1.0
    # Held along one direction, the sensor's error alternating: the windows reach
    # their bound (exactly, up to round-off, without velocity damping).
    aim = _boundary(rng, 1.0, 2)
    velocities = _velocities(model, commands, _aligned(INPUT_RADIUS, aim),
                             _aligned(WIND_RADIUS, aim))
    alarms, worst = _monitor(model, commands, velocities + _alternating_sensor(aim))
    assert alarms == []
    assert worst > (0.999 if name == "drift" else 0.97), worst


@pytest.mark.parametrize("name", sorted(MODELS))
def test_an_input_error_two_percent_beyond_its_bound_is_flagged(name):
    model = MODELS[name]
    rng = np.random.default_rng(7)
    aim = _boundary(rng, 1.0, 2)
    commands = _commands(7)
    velocities = _velocities(model, commands, _aligned(1.02 * INPUT_RADIUS, aim),
                             _aligned(WIND_RADIUS, aim))
    alarms, _ = _monitor(model, commands, velocities + _alternating_sensor(aim))
    assert alarms, "eta_u 2% beyond U for the whole flight went unseen"
    # The same flight is within a monitor that assumes a U 2% larger.
    assert _monitor(model, commands, velocities + _alternating_sensor(aim),
                    input_radius=1.02 * INPUT_RADIUS)[0] == []


def test_a_monitor_without_the_sensor_error_raises_false_alarms():
    model = MODELS["drift"]
    rng = np.random.default_rng(3)
    commands = _commands(3)
    velocities = _velocities(model, commands, _boundary(rng, INPUT_RADIUS, (STEPS, SUBSTEPS, 2)),
                             _boundary(rng, WIND_RADIUS, (STEPS, SUBSTEPS, 2)))
    measured = velocities + _boundary(rng, SENSOR_RADIUS, (STEPS + 1, 2))
    assert _monitor(model, commands, measured, sensor=0.0)[0]


def test_the_lagged_response_is_predict_lags():
    # p_m summed through Phi is the lagged model's velocity (eq. 3 plus the lag).
    model = MODELS["damped"]
    commands = _commands(1)
    lagged = LaggedVelocity(model, DT, LAG)
    lag_state, velocity = np.zeros(lagged.lag_size), np.zeros(2)
    for command in commands:
        increment, lag_state = lagged.step(lag_state, command)
        velocity = lagged.transition @ velocity + increment
    Ad, Bd, _ = model.discretize(DT)
    plain = np.zeros(4)
    for command in commands:
        plain = Ad @ plain + Bd @ command
    lag = predict_lag(model, DT, np.zeros((0, 2)), commands, LAG)
    np.testing.assert_allclose(velocity, plain[2:4] + lag.offsets[-1, 2:4], atol=1e-12)
    assert lagged_discretization(model, DT, LAG)[0].shape[0] == 4 + lagged.lag_size
