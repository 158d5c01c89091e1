"""The velocity sensor block of two-rate sensing (drake_reach.velocity_sensor)."""

import numpy as np
import pytest

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator

from drake_reach.velocity_sensor import VelocitySensor

PERIOD = 1.0 / 40.0
SHAPE = np.array([[4e-4, 1e-4], [1e-4, 1e-4]])


def test_the_noise_stays_in_its_ellipsoid_and_fills_it():
    sensor = VelocitySensor(shape=SHAPE, period=PERIOD, seed=3)
    noise = np.array([sensor.noise(k) for k in range(4000)])
    gauge = np.einsum("ki,ij,kj->k", noise, np.linalg.inv(SHAPE), noise)
    assert gauge.max() <= 1.0
    assert gauge.max() > 0.99                  # up to the boundary, not a smaller set
    # Uniform in the ellipse: the gauge of a uniform point in a 2-D ball is U^(2/2).
    assert abs(np.mean(gauge) - 0.5) < 0.02
    assert np.allclose(noise.mean(axis=0), 0.0, atol=2e-3)


def test_the_noise_is_keyed_on_the_seed_and_the_tick():
    first = VelocitySensor(shape=SHAPE, period=PERIOD, seed=3)
    again = VelocitySensor(shape=SHAPE, period=0.1, seed=3)
    other = VelocitySensor(shape=SHAPE, period=PERIOD, seed=4)
    np.testing.assert_array_equal(first.noise(17), again.noise(17))
    assert not np.array_equal(first.noise(17), first.noise(18))
    assert not np.array_equal(first.noise(17), other.noise(17))
    zero = VelocitySensor(shape=0.0, period=PERIOD, seed=3)
    np.testing.assert_array_equal(zero.noise(5), np.zeros(2))


def _flight(max_step, seed=3):
    """The sensor on a state q that accelerates at a constant rate (v_x = 0.4 t,
    v_y = -0.2 t), integrated with steps of at most ``max_step``; returns the
    sensor, the output sampled off the ticks and the times."""
    builder = DiagramBuilder()
    rates = np.zeros(12)
    rates[6:8] = [0.4, -0.2]
    source = builder.AddSystem(ConstantVectorSource(rates))
    state = builder.AddSystem(Integrator(12))
    sensor = builder.AddSystem(VelocitySensor(shape=SHAPE, period=PERIOD, seed=seed))
    builder.Connect(source.get_output_port(), state.get_input_port())
    builder.Connect(state.get_output_port(), sensor.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_maximum_step_size(max_step)
    simulator.Initialize()
    times = (np.arange(40) + 0.6) * PERIOD
    outputs = []
    for time in times:
        simulator.AdvanceTo(time)
        context = sensor.GetMyContextFromRoot(simulator.get_context())
        outputs.append(sensor.get_output_port().Eval(context).copy())
    return sensor, np.array(outputs), times


def test_the_output_is_the_sampled_velocity_plus_the_keyed_noise_held_to_the_next_tick():
    sensor, outputs, times = _flight(PERIOD / 3)
    ticks = np.floor(times / PERIOD + 1e-9).astype(int)
    truth = np.stack([0.4 * ticks * PERIOD, -0.2 * ticks * PERIOD], axis=1)
    noise = np.array([sensor.noise(k) for k in ticks])
    np.testing.assert_allclose(outputs, truth + noise, atol=1e-12)


def test_a_flight_does_not_depend_on_the_integrator_steps():
    _, coarse, _ = _flight(PERIOD)
    _, fine, _ = _flight(PERIOD / 17)
    np.testing.assert_allclose(coarse, fine, atol=1e-12)
    _, other_seed, _ = _flight(PERIOD, seed=4)
    assert np.abs(coarse - other_seed).max() > 1e-4


@pytest.mark.parametrize("arguments, message", [
    (dict(shape=-1e-4, period=PERIOD), "shape must be >= 0"),
    (dict(shape=np.eye(3), period=PERIOD), "shape must be 2x2"),
    (dict(shape=1e-4, period=0.0), "period must be > 0"),
    (dict(shape=1e-4, period=PERIOD, seed=-1), "seed must be an integer >= 0"),
])
def test_bad_arguments_raise_naming_them(arguments, message):
    with pytest.raises(ValueError, match=message):
        VelocitySensor(**arguments)
