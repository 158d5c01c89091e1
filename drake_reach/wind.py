"""Bounded random sources: the wind d of eq. 3 and the actuator noise eta_u.

Both are one mechanism, ``BoundedRandomSource``: at each multiple of a period it
draws a sample uniformly from an ellipsoid ``E(c, Q)`` and moves its value toward
the sample by an exact discrete first-order low-pass filter,

    x_k = a x_{k-1} + (1 - a) s_k,    a = exp(-period / time_constant),

holding ``x_k`` on ``[k period, (k+1) period)``. Every ``x_k`` is a convex
combination of ``c`` (the value before the first sample) and the samples
``s_0 .. s_k``, all of which lie in the convex set ``E(c, Q)``; so the output stays
in ``E(c, Q)`` at every instant. That is the declared bound the tube's N_d (or the
input shape for eta_u) must cover, returned by ``bound()``. The samples are drawn
in ``E(c, (1 - 1e-9)^2 Q)`` so that floating-point rounding of the convex
combination cannot carry the value out of ``E(c, Q)``.

Samples are keyed on ``(seed, k)`` (``numpy.random.default_rng([seed, k])``), not
drawn from a running generator: a run is reproducible from its seed alone, and a
context that is cloned, re-initialized or advanced twice gives the same signal.
Because a sample is a pure function of ``(seed, k)``, a source computes them
``SAMPLE_BLOCK`` ticks at a time (``keyed_uniform_samples``: one keyed generator per
tick, as before, and the map into the ellipsoid vectorized over the block) and its
tick only reads the next one: the per-tick Python work of the simulation is the
filter step, and the samples are bit for bit those of one ``uniform_in_ellipsoid``
call per key.

Wind (``WindSource``): the constant mean wind d plus gusts, a Dryden-like
low-pass-filtered random process. Actuator noise (``BoundedNoiseSource``): samples
uniform in ``eps(0, N)`` held piecewise constant (no filter), for the mission to add
to the commanded acceleration.
"""

from __future__ import annotations

import numpy as np

from pydrake.systems.framework import BasicVector, LeafSystem

from drake_reach.validation import as_finite_array, as_positive, as_shape_matrix

#: Samples are drawn in the ellipsoid shrunk by this factor in radius (see above).
_SAMPLE_RADIUS_FACTOR = 1.0 - 1e-9

#: Ticks whose samples a source computes at once (1.6 s at dt = 1/40 s; a block
#: computed past the end of a flight costs about 12 us per unused tick).
SAMPLE_BLOCK = 64


def _as_seed(seed) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def ellipsoid_factor(shape: np.ndarray) -> np.ndarray:
    """A matrix ``L`` with ``L L^T = Q``, from the eigendecomposition (so singular
    shapes are allowed); the ellipsoid ``E(0, Q)`` is the image of the unit ball."""
    eigenvalues, vectors = np.linalg.eigh(shape)
    return vectors * np.sqrt(np.maximum(eigenvalues, 0.0))


def uniform_in_ellipsoid(factor: np.ndarray, rng: np.random.Generator,
                         count: int | None = None) -> np.ndarray:
    """Samples uniformly distributed in ``E(0, L L^T)`` (the paper's noise model,
    Sec. III-D).

    A direction uniform on the sphere (a normalized Gaussian) times a radius
    ``U^(1/n)`` is uniform in the unit ball; the linear map ``L`` keeps uniformity.

    Args:
        factor: ``L`` (n, n) from ``ellipsoid_factor``.
        rng: the generator to draw from.
        count: None for one (n,) sample, else a (count, n) array.
    """
    n = factor.shape[0]
    rows = 1 if count is None else count
    direction = rng.standard_normal((rows, n))
    norms = np.linalg.norm(direction, axis=1, keepdims=True)
    # A zero Gaussian draw has probability zero; map it to the centre if it happens.
    direction = np.divide(direction, norms, out=np.zeros_like(direction), where=norms > 0)
    radius = rng.random((rows, 1)) ** (1.0 / n)
    samples = (radius * direction) @ factor.T
    return samples[0] if count is None else samples


# numpy's SeedSequence (pool size 4) and PCG64 seeding constants.
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_MULT_L, _MIX_MULT_R, _XSHIFT = 0xCA01F9DD, 0x4973F715, 16
_PCG_MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645
_MASK_128 = (1 << 128) - 1


def _pcg64_states(seed: int, keys: np.ndarray) -> list:
    """The PCG64 (state, inc) that ``numpy.random.default_rng([seed, k])`` starts
    from, for every k in ``keys`` (seed and k below 2**32: one 32-bit word each):
    numpy's SeedSequence hash (entropy [seed, k], pool of 4 words,
    ``generate_state(4, uint64)``) vectorized over the keys, then PCG64's seeding
    (``pcg64_set_seed``) in Python integers. ``tests/test_wind.py`` checks it
    against numpy's own on many keys."""
    u32 = np.uint32
    count = len(keys)
    hash_const = [_INIT_A]

    def hashmix(value):
        value = value ^ u32(hash_const[0])
        hash_const[0] = (hash_const[0] * _MULT_A) & 0xFFFFFFFF
        value = value * u32(hash_const[0])
        return value ^ (value >> u32(_XSHIFT))

    def mix(x, y):
        result = u32(_MIX_MULT_L) * x - u32(_MIX_MULT_R) * y
        return result ^ (result >> u32(_XSHIFT))

    with np.errstate(over="ignore"):
        entropy = [np.full(count, seed, dtype=u32), np.asarray(keys, dtype=u32)]
        pool = [hashmix(entropy[i] if i < 2 else np.zeros(count, u32)) for i in range(4)]
        for source in range(4):
            for target in range(4):
                if source != target:
                    pool[target] = mix(pool[target], hashmix(pool[source]))
        words = np.empty((count, 8), u32)
        constant = _INIT_B
        for i in range(8):
            value = pool[i % 4] ^ u32(constant)
            constant = (constant * _MULT_B) & 0xFFFFFFFF
            value = value * u32(constant)
            words[:, i] = value ^ (value >> u32(_XSHIFT))
    states = []
    for w0, w1, w2, w3 in words.view("<u8").tolist():
        increment = ((((w2 << 64) | w3) << 1) | 1) & _MASK_128
        state = (((increment + ((w0 << 64) | w1)) & _MASK_128) * _PCG_MULTIPLIER
                 + increment) & _MASK_128
        states.append((state, increment))
    return states


def _keyed_draws(seed: int, first: int, count: int, n: int):
    """(normals (count, n), uniforms (count, 1)): per key k, the first draws of
    ``default_rng([seed, k])``: ``standard_normal(n)``, then ``random()``."""
    direction = np.empty((count, n))
    uniform = np.empty((count, 1))
    if seed < 2**32 and first + count <= 2**32:
        # One generator whose state is set per key: the same draws as a new
        # default_rng per key, without making three objects and hashing per key.
        bits = np.random.PCG64(0)
        rng = np.random.Generator(bits)
        for i, (state, increment) in enumerate(
                _pcg64_states(seed, np.arange(first, first + count))):
            bits.state = {"bit_generator": "PCG64", "has_uint32": 0, "uinteger": 0,
                          "state": {"state": state, "inc": increment}}
            direction[i] = rng.standard_normal(n)
            uniform[i] = rng.random()
        return direction, uniform
    for i in range(count):
        rng = np.random.default_rng([seed, first + i])
        direction[i] = rng.standard_normal(n)
        uniform[i] = rng.random()
    return direction, uniform


def keyed_uniform_samples(factor: np.ndarray, seed: int, first: int,
                          count: int) -> np.ndarray:
    """Samples ``first .. first + count - 1`` of the keyed stream, (count, n).

    Row i is ``uniform_in_ellipsoid(factor, numpy.random.default_rng([seed,
    first + i]))`` bit for bit: each key's generator makes the same two draws in
    the same order (n normals, then one uniform; ``_keyed_draws`` starts one
    generator from each key's state), and the map into the ellipsoid is the same
    arithmetic applied to all rows at once (the stacked ``(1, n) @ (n, n)``
    products round like the single one; the 2-D product of a whole block would
    not).
    """
    n = factor.shape[0]
    direction, uniform = _keyed_draws(int(seed), int(first), int(count), n)
    norms = np.linalg.norm(direction, axis=1, keepdims=True)
    direction = np.divide(direction, norms, out=np.zeros_like(direction), where=norms > 0)
    radius = uniform ** (1.0 / n)
    return ((radius * direction)[:, None, :] @ factor.T)[:, 0, :]


class BoundedRandomSource(LeafSystem):
    """A seeded random signal that provably stays in the ellipsoid ``E(c, Q)``.

    .. pydrake_system::

        name: BoundedRandomSource
        output_ports:
        - value

    At ``t = k period`` (k = 0, 1, ...) draws ``s_k`` uniform in ``E(c, Q)`` and
    sets ``x_k = a x_{k-1} + (1 - a) s_k`` (``x_{-1} = c``,
    ``a = exp(-period / time_constant)``, ``a = 0`` without a time constant);
    the output holds ``x_k`` until the next sample. See the module docstring
    for why ``x`` never leaves ``E(c, Q)``.

    Args:
        shape: Q, the (n, n) shape matrix (a scalar s means s I, with
            ``size``).
        period: the sample period in s; prefer values exact in binary (1/32,
            1/64) so the events do not jitter against others (drake#15021).
        seed: integer >= 0; the signal is a function of (seed, k) only.
        center: c (default 0).
        time_constant: of the low-pass filter in s, or None for samples held
            piecewise constant.
        size: n, needed when ``shape`` is a scalar (default 2).
        output_name: the output port's name.
    """

    def __init__(self, *, shape, period: float, seed: int, center=None,
                 time_constant: float | None = None, size: int = 2,
                 output_name: str = "value"):
        super().__init__()
        self._shape = as_shape_matrix("shape", shape, size if np.ndim(shape) == 0 else None)
        n = self._shape.shape[0]
        self._center = (np.zeros(n) if center is None
                        else as_finite_array("center", center, shape=(n,)))
        self._period = as_positive("period", period)
        self._seed = _as_seed(seed)
        if time_constant is None:
            self._time_constant = None
            self._decay = 0.0
        else:
            self._time_constant = as_positive("time_constant", time_constant)
            self._decay = float(np.exp(-self._period / self._time_constant))
        self._factor = ellipsoid_factor(self._shape) * _SAMPLE_RADIUS_FACTOR
        self._spread = bool(np.any(self._factor != 0.0))
        # Block index -> the (SAMPLE_BLOCK, n) samples s_k of that block: a pure
        # function of (seed, k), so one cache serves every context.
        self._blocks = {}
        self._constant = self._constant_value()
        if self._constant is not None:
            # A point bound whose filter is at its fixed point from the first
            # sample on: every x_k is x_0, so the source declares no events (no
            # Python call and no event dispatch per tick) and holds x_0.
            self._state_index = self.DeclareDiscreteState(BasicVector(self._constant))
        else:
            self._state_index = self.DeclareDiscreteState(BasicVector(self._center))
            self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            # Offset 0, like every periodic event of the mission diagram: ticks
            # at exactly k * period, so sources and player sharing one period
            # tick at the same instants rather than one ulp apart (which makes
            # tiny steps, drake#15021).
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._period, offset_sec=0.0, update=self._update)
        # A state output port is evaluated in C++: no Python call per step.
        self._output = self.DeclareStateOutputPort(output_name, self._state_index)

    def _constant_value(self) -> np.ndarray | None:
        """x_0 when every x_k equals it bit for bit, else None: without spread
        every sample is c, so x_k = f(x_{k-1}) with one fixed map f, and
        f(x_0) = x_0 makes the sequence constant."""
        if self._spread:
            return None
        first = self._step(self._center, 0)
        if self._step(first, 1).tobytes() != first.tobytes():
            return None
        first.setflags(write=False)
        return first

    @property
    def period(self) -> float:
        return self._period

    @property
    def is_constant(self) -> bool:
        """Whether the output is one value at every instant (a point bound at
        the filter's fixed point): the source then has no events."""
        return self._constant is not None

    @property
    def seed(self) -> int:
        return self._seed

    def bound(self):
        """The set that contains the output at every instant: ``Ellipsoid(c, Q)``."""
        from drake_reach.ellipsoid import Ellipsoid
        return Ellipsoid(self._center, self._shape)

    def bound_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(center, shape)`` of ``bound()`` as numpy arrays."""
        return self._center.copy(), self._shape.copy()

    def sample(self, index: int) -> np.ndarray:
        """The k-th uniform sample s_k (a pure function of seed and k)."""
        return self._sample_row(index).copy()

    def _sample_row(self, index: int) -> np.ndarray:
        # s_k, read-only (a row of the cached block).
        if not self._spread:
            # A point set (e.g. a constant wind, gust 0): the sample is its center,
            # without drawing (the same value: c + 0).
            return self._center + 0.0
        block, offset = divmod(int(index), SAMPLE_BLOCK)
        samples = self._blocks.get(block)
        if samples is None:
            samples = self._center + keyed_uniform_samples(
                self._factor, self._seed, block * SAMPLE_BLOCK, SAMPLE_BLOCK)
            samples.setflags(write=False)
            self._blocks[block] = samples
        return samples[offset]

    def values(self, count: int) -> np.ndarray:
        """The held values x_0 .. x_{count-1} (count, n), without simulating."""
        result = np.empty((count, self._center.size))
        previous = self._center
        for k in range(count):
            previous = self._step(previous, k)
            result[k] = previous
        return result

    def _step(self, previous: np.ndarray, index: int) -> np.ndarray:
        return self._decay * previous + (1.0 - self._decay) * self._sample_row(index)

    def _initialize(self, context, discrete_state):
        discrete_state.set_value(self._state_index, self._step(self._center, 0))

    def _update(self, context, discrete_state):
        index = int(round(context.get_time() / self._period))
        if self._decay == 0.0:
            # Held samples: x_k = 0 x_{k-1} + 1 s_k is s_k (samples are never
            # -0.0: they are c + a sum, c + 0.0 for no spread), without reading
            # the state.
            discrete_state.set_value(self._state_index, self._sample_row(index))
            return
        # The tick at t = 0 repeats the initialization's sample 0.
        previous = (self._center if index == 0
                    else context.get_discrete_state(self._state_index).value())
        discrete_state.set_value(self._state_index, self._step(previous, index))

class WindSource(BoundedRandomSource):
    """The wind d of eq. 3: a constant mean plus bounded low-pass-filtered gusts.

    .. pydrake_system::

        name: WindSource
        output_ports:
        - wind

    ``wind`` (2) is the world-frame wind velocity in m/s, for the plant's
    ``wind`` port. Gusts are a Dryden-like first-order low-pass filter (time
    constant ``gust_time_constant``) of samples uniform in
    ``E(mean, gust_shape)`` drawn every ``period``; the output stays in
    ``bound() = E(mean, gust_shape)``. With ``gust_shape = 0`` the wind is the
    constant ``mean``.

    Args:
        mean: the constant wind d (2,) in m/s.
        gust_shape: the gust bound's shape matrix in (m/s)^2 (scalar s: s I).
        seed: integer >= 0.
        gust_time_constant: in s (default 0.5).
        period: the gust sample period in s (default 1/8, exact in binary). The
            filtered gusts use more of their bound when the period is not much
            shorter than the time constant: their stationary variance is
            (1 - a) / (1 + a) times that of the samples (0.12 at the defaults).
    """

    def __init__(self, *, mean=(0.0, 0.0), gust_shape=0.0, seed: int = 0,
                 gust_time_constant: float = 0.5, period: float = 1.0 / 8.0):
        super().__init__(shape=gust_shape, period=period, seed=seed,
                         center=as_finite_array("mean", mean, shape=(2,)),
                         time_constant=gust_time_constant, size=2,
                         output_name="wind")
        self.set_name("wind")

class BoundedNoiseSource(BoundedRandomSource):
    """Noise uniform in ``eps(0, N)``, held piecewise constant (e.g. eta_u on the
    acceleration command, Sec. III-D).

    .. pydrake_system::

        name: BoundedNoiseSource
        output_ports:
        - noise

    Args:
        shape: N, (size, size) or a scalar s for s I.
        seed: integer >= 0.
        period: the hold time in s (e.g. the controller step dt).
        size: the dimension when ``shape`` is a scalar (default 2).
    """

    def __init__(self, *, shape, seed: int = 0, period: float, size: int = 2):
        super().__init__(shape=shape, period=period, seed=seed, size=size,
                         output_name="noise")
        self.set_name("actuator_noise")
