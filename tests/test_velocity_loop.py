"""The closed velocity loop of two-rate sensing (drake_reach.velocity_loop): its reach
tube against exact flights of the lagged linear model with the feedback closed at
every tick, and the per-tick monitor's boundary."""

import numpy as np
import pytest

from drake_reach.attitude_lag import predict_lag
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel
from drake_reach.reach_tube import reach_tube
from drake_reach.scheduling import next_check
from drake_reach.velocity_loop import (
    DEFAULT_GAIN, VelocityLoop, feedback_lag, velocity_contradicts, velocity_loop_tube)

from helpers import lagged_flight_matrices

DT = 1.0 / 40.0
OMEGA = 20.0
MODEL = LinearModel.double_integrator((0.1, 0.2))
NOISE_RADIUS = 0.06          # the caller's eta_u (injected noise + plan residual)
WIND_RADIUS = 0.014
SENSOR_RADIUS = 0.01
WIND = Ellipsoid(np.zeros(2), WIND_RADIUS**2 * np.eye(2))
SUBSTEPS = 4


def jerky_commands(seed, count, jerk=1.5):
    rng = np.random.default_rng(seed)
    jerks = np.repeat(rng.uniform(-jerk, jerk, size=(count // 20 + 1, 2)), 20, axis=0)[:count]
    return np.cumsum(jerks * DT, axis=0)


def _flight_matrices():
    """Exact ZOH over a sub-step of z = [p; v; y; y'] (y: the delivered linear
    acceleration) with inputs [command (through the filter), eta_u, wind]."""
    return lagged_flight_matrices(MODEL, OMEGA, DT / SUBSTEPS)


AD, BD = _flight_matrices()


def fly(loop_tube, inputs, flown_history, x0, noise, wind, sensor, gain):
    """The closed loop flown exactly: at tick k the vehicle measures v(t_k) +
    sensor[k] and holds u_k = u_plan_k + K_v (v_nom_k - v_meas_k); eta_u and the
    wind are constant on each of SUBSTEPS pieces of a step. Returns the samples,
    the points between samples, the feedback commands, the feedback's lag
    eps = f_k - y_f (y_f: the filter's response to the feedback alone) and the
    measurements."""
    z = np.zeros(8)
    if len(flown_history) >= 40:
        z[4:6] = flown_history[0]
    for command in flown_history:
        for _ in range(SUBSTEPS):
            z = AD @ z + BD @ np.concatenate([command, np.zeros(4)])
    z[:4] = x0
    feedback_only = np.zeros(8)
    samples, between, commands, lags, measured = [z[:4].copy()], [], [], [], []
    nominal = loop_tube.nominal_velocities
    for k, planned in enumerate(inputs):
        measurement = z[2:4] + sensor[k]
        feedback = gain * (nominal[k] - measurement)
        commands.append(feedback)
        measured.append(measurement)
        for i in range(SUBSTEPS):
            lags.append((k, feedback - feedback_only[4:6]))
            z = AD @ z + BD @ np.concatenate([planned + feedback, noise[k, i], wind[k, i]])
            feedback_only = AD @ feedback_only + BD @ np.concatenate(
                [feedback, np.zeros(4)])
            if i < SUBSTEPS - 1:
                between.append((k + (i + 1) / SUBSTEPS, z[:2].copy()))
        samples.append(z[:4].copy())
    return (np.array(samples), between, np.array(commands), lags, np.array(measured))


def _boundary(rng, radius, shape):
    directions = rng.normal(size=shape)
    return radius * directions / np.linalg.norm(directions, axis=-1, keepdims=True)


def _histories(seed):
    """A planned history and the flown one: plan plus a feedback that jumps every
    tick (the filter's feedback state at t_0 is not zero)."""
    rng = np.random.default_rng(seed + 100)
    commands = jerky_commands(seed, 280)
    planned = commands[:40]
    flown = planned + _boundary(rng, 0.05, (40, 2))
    return planned, flown, commands[40:]


def _tube(loop, seed, steps=240):
    planned, flown, inputs = _histories(seed)
    inputs = inputs[:steps]
    lag = feedback_lag(MODEL, DT, planned, flown, inputs, OMEGA)
    initial = Ellipsoid(np.array([0.3, -0.1, 0.2, 0.1]), 1e-4 * np.eye(4))
    result = velocity_loop_tube(MODEL, initial, inputs, DT, NOISE_RADIUS**2 * np.eye(2),
                                loop, disturbance=WIND, lag=lag)
    return result, inputs, flown, initial


def _between_ok(tube, between, directions):
    worst = -np.inf
    for step, position in between:
        k = int(step)
        s = step - k
        h = lambda j: np.sqrt(np.einsum("di,ij,dj->d", directions,
                                        tube.shapes[j, :2, :2], directions))
        center = (1 - s) * tube.centers[k, :2] + s * tube.centers[k + 1, :2]
        bound = (1 - s) * h(k) + s * h(k + 1) + tube.interpolation_error[k]
        worst = max(worst, float(np.max((position - center) @ directions.T - bound)))
    return worst


LOOP = VelocityLoop(gain=DEFAULT_GAIN, sensor_shape=SENSOR_RADIUS**2,
                    attitude_frequency=OMEGA)


def _flights(rng, result, inputs, initial, count):
    """Boundary signals: odd flights switch eta_u and the wind four times per step
    and draw the sensor's error on its boundary at every tick; even flights hold
    all three along one direction (the sensor's against it: the feedback then
    pushes the same way), which attains the position's support there."""
    radius = result.input_radius
    steps = len(inputs)
    for flight in range(count):
        if flight % 2:
            yield (initial.center + 1e-2 * _boundary(rng, 1.0, 4),
                   _boundary(rng, radius, (steps, SUBSTEPS, 2)),
                   _boundary(rng, WIND_RADIUS, (steps, SUBSTEPS, 2)),
                   _boundary(rng, SENSOR_RADIUS, (steps, 2)))
        else:
            aim = _boundary(rng, 1.0, 2)
            yield (initial.center + 1e-2 * np.concatenate([aim, aim]) / np.sqrt(2),
                   np.broadcast_to(radius * aim, (steps, SUBSTEPS, 2)),
                   np.broadcast_to(WIND_RADIUS * aim, (steps, SUBSTEPS, 2)),
                   np.broadcast_to(-SENSOR_RADIUS * aim, (steps, 2)))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_the_closed_loop_tube_contains_every_boundary_flight(seed):
    # Lemma 1's premise for two-rate sensing: every sample in tube[k] and its
    # velocity in velocity_set(k), every point between samples in the
    # between-sample set (256 directions), the feedback and its lag within the
    # bounds the residual was sized with, and the monitor silent on true data.
    rng = np.random.default_rng(seed)
    result, inputs, flown, initial = _tube(LOOP, seed)
    tube = result.tube
    angles = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    deepest = 0.0
    for x0, noise, wind, sensor in _flights(rng, result, inputs, initial, 6):
        samples, between, commands, lags, measured = fly(
            result, inputs, flown, x0, noise, wind, sensor, LOOP.gain)
        for k, state in enumerate(samples):
            assert tube[k].contains(state, tol=1e-9), (k, state)
            assert result.velocity_set(k).contains(state[2:], tol=1e-9), k
            if k > 0:
                offset = state[:2] - tube.centers[k, :2]
                deepest = max(deepest, float(offset @ np.linalg.solve(
                    tube.shapes[k, :2, :2], offset)))
        assert _between_ok(tube, between, directions) <= 1e-9
        assert np.all(np.linalg.norm(commands, axis=1) <= result.feedback_bounds + 1e-12)
        for k, lag in lags:
            assert np.linalg.norm(lag) <= result.lag_bounds[k] + 1e-12
        assert not any(result.contradicted_by(tube.times[k], v)
                       for k, v in enumerate(measured))
    assert deepest > 0.9


def test_ignoring_the_sensor_error_escapes():
    # The same flights against the tube of a perfect velocity sensor (V = 0): the
    # sensor term is what keeps the flights inside.
    rng = np.random.default_rng(11)
    blind = VelocityLoop(gain=DEFAULT_GAIN, sensor_shape=0.0, attitude_frequency=OMEGA)
    result, inputs, flown, initial = _tube(LOOP, 1)
    naive, _, _, _ = _tube(blind, 1)
    escapes = 0
    for x0, noise, wind, sensor in _flights(rng, result, inputs, initial, 4):
        samples, *_ = fly(result, inputs, flown, x0, noise, wind, sensor, LOOP.gain)
        escapes += sum(not naive.tube[k].contains(state) for k, state in enumerate(samples))
    assert escapes > 0


def test_ignoring_the_lag_of_the_feedback_escapes():
    # A tube whose loop delivers the feedback at once (no filter in the loop) is
    # escaped by the lagged vehicle's flights: the filter states in the closed
    # loop are needed. (Its centres keep the plan's predicted lag.)
    rng = np.random.default_rng(12)
    result, inputs, flown, initial = _tube(LOOP, 2)
    instant = VelocityLoop(gain=DEFAULT_GAIN, sensor_shape=SENSOR_RADIUS**2)
    planned, _, _ = _histories(2)
    lag = feedback_lag(MODEL, DT, planned, flown, inputs, OMEGA)
    plain = velocity_loop_tube(MODEL, initial, inputs, DT, result.input_radius**2,
                               instant, disturbance=WIND)
    shifted = plain.tube.centers + lag.offsets
    escapes = 0
    for x0, noise, wind, sensor in _flights(rng, result, inputs, initial, 4):
        samples, *_ = fly(result, inputs, flown, x0, noise, wind, sensor, LOOP.gain)
        escapes += sum(not Ellipsoid(shifted[k], plain.tube.shapes[k]).contains(state)
                       for k, state in enumerate(samples))
    assert escapes > 0


def test_the_position_uncertainty_grows_about_linearly():
    # Open loop the position radius grows like t^2; with the velocity loop closed
    # it grows about linearly, and 5 s in it is several times smaller.
    result, inputs, _, initial = _tube(LOOP, 0, steps=200)
    open_loop = reach_tube(MODEL, initial, inputs, DT, NOISE_RADIUS**2 * np.eye(2),
                           disturbance=WIND, method="trace")
    radius = lambda shapes, k: float(np.sqrt(np.linalg.eigvalsh(shapes[k, :2, :2])[-1]))
    closed = [radius(result.tube.shapes, k) for k in (0, 100, 200)]
    opened = [radius(open_loop.shapes, k) for k in (0, 100, 200)]
    assert (closed[2] - closed[1]) / (closed[1] - closed[0]) < 1.3
    assert (opened[2] - opened[1]) / (opened[1] - opened[0]) > 2.5
    assert closed[2] < 0.35 * opened[2]


def test_the_tube_plugs_into_next_check():
    result, inputs, _, _ = _tube(LOOP, 3, steps=200)
    decision = next_check(result.tube, result.tube.centers[:, :2], np.zeros((0, 2)), 0.25)
    assert decision.reason in ("deviation", "horizon")
    assert decision.next_time > result.tube.times[0]


def test_feedback_lag_offsets_follow_the_flown_commands_and_bound_the_lag():
    planned, flown, inputs = _histories(4)
    inputs = inputs[:120]
    lag = feedback_lag(MODEL, DT, planned, flown, inputs, OMEGA)
    exact = predict_lag(MODEL, DT, flown, inputs, OMEGA)
    np.testing.assert_array_equal(lag.offsets, exact.offsets)
    # The flown lag e(t) = u(t) - y(t) on a fine grid stays within the step bounds.
    z = np.zeros(8)
    z[4:6] = flown[0]
    for command in flown:
        for _ in range(SUBSTEPS):
            z = AD @ z + BD @ np.concatenate([command, np.zeros(4)])
    for k, command in enumerate(inputs):
        for _ in range(SUBSTEPS):
            z = AD @ z + BD @ np.concatenate([command, np.zeros(4)])
            assert np.linalg.norm(command - z[4:6]) <= lag.step_bounds[k] + 1e-9
    same = feedback_lag(MODEL, DT, planned, planned, inputs, OMEGA)
    np.testing.assert_allclose(same.step_bounds,
                               predict_lag(MODEL, DT, planned, inputs, OMEGA).step_bounds)


# ----- the per-tick monitor ---------------------------------------------------------

@pytest.mark.parametrize("sensor_shape", [1e-4, np.array([[4e-4, 1e-4], [1e-4, 1e-4]])])
def test_the_monitor_flags_exactly_beyond_the_edge(sensor_shape):
    velocity_set = Ellipsoid(np.array([0.5, -0.2]), np.array([[9e-4, 3e-4], [3e-4, 4e-4]]))
    V = sensor_shape * np.eye(2) if np.ndim(sensor_shape) == 0 else sensor_shape
    # A point where E(v_meas, V) touches the velocity set from outside: the
    # support point of the Minkowski sum in direction l.
    for angle in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        l = np.array([np.cos(angle), np.sin(angle)])
        touching = velocity_set.center + velocity_set.shape @ l / np.sqrt(
            l @ velocity_set.shape @ l) + V @ l / np.sqrt(l @ V @ l)
        assert not velocity_contradicts(velocity_set, touching, sensor_shape)
        assert velocity_contradicts(velocity_set, touching + 1e-6 * l, sensor_shape)
        assert not velocity_contradicts(velocity_set, velocity_set.center, sensor_shape)


def test_the_monitor_of_a_perfect_sensor_is_membership():
    velocity_set = Ellipsoid(np.zeros(2), 1e-4 * np.eye(2))
    assert not velocity_contradicts(velocity_set, [0.01, 0.0], 0.0)
    assert velocity_contradicts(velocity_set, [0.01 + 1e-6, 0.0], 0.0)


def test_the_monitor_reads_the_tick_of_the_time():
    result, _, _, _ = _tube(LOOP, 0, steps=20)
    k = 7
    time = result.tube.times[k]
    far = result.nominal_velocities[k] + np.array([1.0, 0.0])
    assert result.contradicted_by(time, far)
    assert not result.contradicted_by(time, result.nominal_velocities[k])
    with pytest.raises(ValueError, match="time must be a tick"):
        result.contradicted_by(time + 0.3 * DT, far)


# ----- bad input ------------------------------------------------------------------

@pytest.mark.parametrize("field, value, message", [
    ("gain", 0.0, "gain must be > 0"),
    ("gain", float("nan"), "gain must be finite"),
    ("sensor_shape", -1e-4, "sensor_shape must be >= 0"),
    ("sensor_shape", np.diag([1e-4, 0.0]), "sensor_shape must be positive definite or zero"),
    ("attitude_frequency", -1.0, "attitude_frequency must be > 0"),
    ("residual_fraction", -0.1, "residual_fraction must be >= 0"),
])
def test_bad_loops_raise_naming_the_field(field, value, message):
    arguments = dict(gain=5.0, sensor_shape=1e-4, attitude_frequency=20.0)
    arguments[field] = value
    with pytest.raises(ValueError, match=message):
        VelocityLoop(**arguments)


def test_an_unstable_gain_raises():
    with pytest.raises(ValueError, match="gain 200 1/s makes the sampled velocity loop"):
        velocity_loop_tube(MODEL, Ellipsoid(np.zeros(4), 1e-4 * np.eye(4)), np.zeros((10, 2)),
                           DT, 1e-3, VelocityLoop(gain=200.0, sensor_shape=1e-4,
                                                  attitude_frequency=OMEGA))


def test_a_lag_without_a_cascade_raises():
    inputs = np.zeros((10, 2))
    lag = predict_lag(MODEL, DT, np.zeros((0, 2)), inputs, OMEGA)
    with pytest.raises(ValueError, match="lag: a predicted cascade lag needs"):
        velocity_loop_tube(MODEL, Ellipsoid(np.zeros(4), 1e-4 * np.eye(4)), inputs, DT,
                           1e-3, VelocityLoop(gain=5.0, sensor_shape=1e-4), lag=lag)


def test_the_outer_sums_are_minkowskis_minimum_trace_members():
    from drake_reach.minkowski import outer_sum_trace
    from drake_reach.velocity_loop import _outer

    rng = np.random.default_rng(5)
    weight = np.diag([1.0, 1.0] + [1e-6] * 6)
    for _ in range(20):
        factors = rng.normal(size=(3, 8, 3))
        shapes = [f @ f.T for f in factors] + [np.zeros((8, 8))]
        np.testing.assert_allclose(_outer(shapes, weight), outer_sum_trace(shapes, weight),
                                   rtol=1e-12, atol=1e-15)
