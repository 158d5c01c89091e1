"""EllipsoidalSensor: y = C x + eta_x, eta_x uniform in eps(0, N_x)."""

import numpy as np
import pytest

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from drake_reach.sensor import MEASURED_STATE_INDICES, EllipsoidalSensor

N_X = np.diag([1e-4, 2.5e-5, 4e-4, 9e-4])


def standalone(sensor, state):
    context = sensor.CreateDefaultContext()
    sensor.GetInputPort("state").FixValue(context, state)
    return context


def radius(noise, shape=N_X):
    return np.sqrt(np.einsum("ni,ij,nj->n", noise, np.linalg.inv(shape), noise))


def test_on_demand_measurement_is_C_x_plus_bounded_noise():
    sensor = EllipsoidalSensor(N_X, seed=4)
    assert sensor.GetOutputPort("measurement").size() == 4
    assert sensor.GetInputPort("state").size() == 12
    state = np.arange(12.0) / 10
    context = standalone(sensor, state)
    noises = []
    for time in np.linspace(0.0, 10.0, 2001):
        context.SetTime(time)
        y = sensor.GetOutputPort("measurement").Eval(context)
        noises.append(y - state[list(MEASURED_STATE_INDICES)])
        np.testing.assert_allclose(noises[-1], sensor.noise(time), rtol=0, atol=1e-15)
    noises = np.array(noises)
    assert radius(noises).max() <= 1.0
    assert radius(noises).max() > 0.95
    # Uniform in the 4-D ellipsoid: P(radius <= 1/2) = (1/2)^4 = 1/16.
    assert np.mean(radius(noises) <= 0.5) == pytest.approx(1 / 16, abs=0.02)


def test_on_demand_noise_depends_only_on_seed_and_time():
    first = EllipsoidalSensor(N_X, seed=4)
    same = EllipsoidalSensor(N_X, seed=4)
    other = EllipsoidalSensor(N_X, seed=5)
    state = np.zeros(12)
    a, b, c = standalone(first, state), standalone(same, state), standalone(other, state)
    for context in (a, b, c):
        context.SetTime(1.25)
    ya = first.GetOutputPort("measurement").Eval(a).copy()
    # Evaluating again (a cache miss after a time change and back) repeats it.
    a.SetTime(2.0)
    first.GetOutputPort("measurement").Eval(a)
    a.SetTime(1.25)
    np.testing.assert_array_equal(first.GetOutputPort("measurement").Eval(a), ya)
    np.testing.assert_array_equal(same.GetOutputPort("measurement").Eval(b), ya)
    assert np.abs(other.GetOutputPort("measurement").Eval(c) - ya).max() > 1e-4


def test_periodic_sample_and_hold():
    builder = DiagramBuilder()
    # x moves (a sine on every state entry) so the hold is visible.
    source = builder.AddSystem(Sine(amplitudes=np.ones(12), frequencies=np.full(12, 2.0),
                                    phases=np.zeros(12)))
    sensor = builder.AddSystem(EllipsoidalSensor(N_X, seed=2, period=1.0 / 32))
    builder.Connect(source.get_output_port(0), sensor.GetInputPort("state"))
    log = LogVectorOutput(sensor.GetOutputPort("measurement"), builder, 1.0 / 128)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(2.0)
    found = log.FindLog(simulator.get_context())
    times, y = found.sample_times(), found.data().T
    # Each held value is sin(2 t_k) + eta_x(k) with t_k = k / 32 the last sample time.
    k = np.floor(times * 32 - 1e-9).clip(min=0).astype(int)
    k[0] = 0
    expected = np.array([np.sin(2.0 * j / 32) + sensor.periodic_noise(j) for j in k])
    np.testing.assert_allclose(y, expected, atol=1e-15)
    assert radius(np.array([sensor.periodic_noise(j) for j in range(64)])).max() <= 1.0


def test_noise_bound_and_scalar_shape():
    sensor = EllipsoidalSensor(0.01, seed=0)
    bound = sensor.noise_bound()
    np.testing.assert_array_equal(bound.shape, 0.01 * np.eye(4))
    assert bound.contains(sensor.noise(0.5))


@pytest.mark.parametrize("args, words", [
    ((np.eye(3), 0), "shape must be 4x4"),
    ((-0.1, 0), "shape must be >= 0"),
    ((0.1, -2), "seed must be an integer >= 0"),
    ((0.1, 0, 0.0), "period must be > 0"),
])
def test_bad_arguments(args, words):
    with pytest.raises(ValueError, match=words):
        EllipsoidalSensor(*args)
