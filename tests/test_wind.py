"""WindSource, BoundedNoiseSource: seeded, reproducible, provably inside their bound."""

import numpy as np
import pytest

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_reach.wind import SAMPLE_BLOCK, BoundedNoiseSource, BoundedRandomSource, \
    WindSource, ellipsoid_factor, keyed_uniform_samples, uniform_in_ellipsoid


def simulate(source, duration, log_period):
    builder = DiagramBuilder()
    builder.AddSystem(source)
    log = LogVectorOutput(source.get_output_port(), builder, log_period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    found = log.FindLog(simulator.get_context())
    return found.sample_times(), found.data().T


def normalized_radius(values, center, shape):
    offset = values - center
    return np.sqrt(np.einsum("ni,ij,nj->n", offset, np.linalg.inv(shape), offset))


def test_uniform_in_ellipsoid_fills_the_ellipsoid_uniformly():
    shape = np.array([[0.09, 0.03], [0.03, 0.04]])
    samples = uniform_in_ellipsoid(ellipsoid_factor(shape), np.random.default_rng(0), 20000)
    radius = normalized_radius(samples, np.zeros(2), shape)
    assert radius.max() <= 1.0
    # Uniform in 2-D: P(radius <= r) = r^2, and the covariance is Q / 4.
    assert np.mean(radius <= 0.5) == pytest.approx(0.25, abs=0.01)
    np.testing.assert_allclose(np.cov(samples.T), shape / 4, atol=2e-3)


def test_wind_stays_inside_its_declared_bound_and_moves():
    mean, gust = np.array([0.5, -0.2]), np.array([[0.09, 0.02], [0.02, 0.04]])
    source = WindSource(mean=mean, gust_shape=gust, seed=3, gust_time_constant=0.25,
                        period=1.0 / 16)
    assert source.get_output_port().get_name() == "wind"
    times, wind = simulate(source, 30.0, 1.0 / 64)
    center, shape = source.bound_arrays()
    np.testing.assert_array_equal(center, mean)
    np.testing.assert_array_equal(shape, gust)
    radius = normalized_radius(wind, mean, gust)
    assert radius.max() <= 1.0
    assert radius.max() > 0.3          # the gusts use a fair part of the bound
    assert np.all(np.std(wind, axis=0) > 0.02)
    # The held values are exactly the pure-function sequence x_k.
    expected = source.values(len(np.unique(np.floor(times * 16))))
    np.testing.assert_allclose(wind[times < 1 / 16][-1], expected[0], rtol=0, atol=0)
    np.testing.assert_allclose(wind[-1], expected[int(np.floor(times[-1] * 16 - 1e-9))],
                               rtol=0, atol=1e-15)


def test_bound_is_an_ellipsoid():
    source = WindSource(mean=(1.0, 0.0), gust_shape=0.04, seed=1)
    bound = source.bound()
    np.testing.assert_array_equal(bound.center, [1.0, 0.0])
    np.testing.assert_array_equal(bound.shape, 0.04 * np.eye(2))
    assert np.all(bound.contains(source.values(400)))


def test_same_seed_same_signal_other_seed_other_signal():
    def run(seed):
        return simulate(WindSource(mean=(0.0, 0.0), gust_shape=0.05, seed=seed), 5.0,
                        1.0 / 32)[1]
    first, again, other = run(7), run(7), run(8)
    np.testing.assert_array_equal(first, again)
    assert np.abs(first - other).max() > 1e-3


def test_constant_wind_without_gusts():
    _, wind = simulate(WindSource(mean=(0.4, -0.3)), 2.0, 1.0 / 16)
    np.testing.assert_array_equal(wind, np.tile([0.4, -0.3], (len(wind), 1)))


def test_noise_source_is_piecewise_constant_uniform_in_its_ellipsoid():
    shape = np.diag([0.01, 0.0025])
    # Periods exact in binary, so log and update times coincide exactly.
    source = BoundedNoiseSource(shape=shape, seed=5, period=1.0 / 32)
    assert source.get_output_port().get_name() == "noise"
    times, noise = simulate(source, 20.0, 1.0 / 128)
    radius = normalized_radius(noise, np.zeros(2), shape)
    assert radius.max() <= 1.0 and radius.max() > 0.99
    # Four log samples per hold period; a log at an update time records the value
    # before the update, so changes show one log sample after each k / 32. Each
    # held value is the k-th uniform sample.
    changes = np.flatnonzero(np.any(np.diff(noise, axis=0) != 0, axis=1)) + 1
    assert len(changes) == 20 * 32 - 1
    np.testing.assert_allclose(times[changes] * 32 % 1, 0.25, atol=1e-9)
    np.testing.assert_array_equal(noise[0], source.sample(0))
    np.testing.assert_array_equal(noise[5], source.sample(1))
    np.testing.assert_allclose(np.mean(radius**2 <= 0.25), 0.25, atol=0.03)


@pytest.mark.parametrize("shape", [
    np.array([[4e-4, 1e-4], [1e-4, 3e-4]]), np.diag([4e-4, 0.0]),
    np.array([[2.0, 0.3, 0.0, 0.1], [0.3, 1.0, 0.2, 0.0], [0.0, 0.2, 0.5, 0.0],
              [0.1, 0.0, 0.0, 0.7]]) * 1e-3])
def test_block_samples_are_the_keyed_samples_bit_for_bit(shape):
    # The sources draw SAMPLE_BLOCK ticks at once; each row must be what one
    # uniform_in_ellipsoid call with that tick's keyed generator gives, exactly
    # (so the flown signal did not change), and inside the ellipsoid.
    factor = ellipsoid_factor(shape) * (1.0 - 1e-9)
    seed, first, count = 2654435761, 3 * SAMPLE_BLOCK, 2 * SAMPLE_BLOCK + 5
    block = keyed_uniform_samples(factor, seed, first, count)
    one_by_one = np.array([uniform_in_ellipsoid(factor, np.random.default_rng([seed, k]))
                           for k in range(first, first + count)])
    assert block.shape == (count, len(shape))
    np.testing.assert_array_equal(block, one_by_one)
    values, vectors = np.linalg.eigh(shape)
    kept = values > 0
    coordinates = block @ vectors[:, kept]
    assert np.all(np.sum(coordinates**2 / values[kept], axis=1) <= 1.0)
    np.testing.assert_allclose(block @ vectors[:, ~kept], 0.0, atol=1e-18)


@pytest.mark.parametrize("seed, first", [(0, 0), (1, 63), (2**32 - 1, 2**20),
                                         (3141592653, 2**32 - 70), (2**32, 5), (2**40 + 3, 0)])
def test_keyed_draws_are_numpys_keyed_generators(seed, first):
    # The per-key generator states are numpy's SeedSequence + PCG64 seeding
    # recomputed (or, past 32-bit seeds and keys, numpy's own): the draws must
    # be those of default_rng([seed, k]) to the bit.
    from drake_reach.wind import _keyed_draws

    count = 70
    normals, uniforms = _keyed_draws(seed, first, count, 3)
    for i in range(count):
        rng = np.random.default_rng([seed, first + i])
        assert normals[i].tobytes() == rng.standard_normal(3).tobytes(), (seed, first + i)
        assert uniforms[i, 0] == rng.random()


def test_source_samples_across_block_edges_are_the_keyed_ones():
    source = BoundedNoiseSource(shape=np.diag([4e-4, 1e-4]), seed=11, period=1.0 / 40)
    factor = ellipsoid_factor(np.diag([4e-4, 1e-4])) * (1.0 - 1e-9)
    for k in (0, SAMPLE_BLOCK - 1, SAMPLE_BLOCK, 5 * SAMPLE_BLOCK + 3, 0):
        np.testing.assert_array_equal(
            source.sample(k), uniform_in_ellipsoid(factor, np.random.default_rng([11, k])))
    # A caller may modify what it was given without changing the source.
    first = source.sample(1)
    first += 1.0
    assert np.all(source.sample(1) != first)


@pytest.mark.parametrize("kwargs, words", [
    (dict(shape=-1.0, period=0.1, seed=0), "shape must be >= 0"),
    (dict(shape=[[1.0, 2.0], [2.0, 1.0]], period=0.1, seed=0), "positive semidefinite"),
    (dict(shape=0.1, period=0.0, seed=0), "period must be > 0"),
    (dict(shape=0.1, period=0.1, seed=-1), "seed must be an integer >= 0"),
    (dict(shape=0.1, period=0.1, seed=1.5), "seed must be an integer >= 0"),
    (dict(shape=0.1, period=0.1, seed=0, time_constant=-1.0), "time_constant must be > 0"),
    (dict(shape=0.1, period=0.1, seed=0, center=[1.0]), "center must have shape"),
])
def test_bad_arguments(kwargs, words):
    with pytest.raises(ValueError, match=words):
        BoundedRandomSource(**kwargs)
