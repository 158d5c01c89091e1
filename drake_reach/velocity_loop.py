"""The closed velocity loop of two-rate sensing and its reach tube (issue 22).

Two-rate sensing measures the velocity every controller tick, ``v_meas_k = v(t_k) +
eta_v,k`` with ``eta_v,k`` in ``E(0, V)`` (arbitrary from tick to tick), and the
position only at the self-triggered checks. The vehicle closes the velocity loop at
the tick and leaves the position open loop between checks, as in the paper:

    u_k = u_plan_k + K_v (v_nom_k - v_meas_k),      held on [t_k, t_{k+1}),

with ``v_nom_k`` the velocity of the tube's centre (the nominal, lagged
prediction: ``VelocityLoopTube.nominal_velocities``). On the nominal the feedback
is zero, so the centres are those of ``reach_tube`` with the same plan and lag.

What the tube covers (docs/reachability.md, section 10, has the proof). Let the
plant follow eq. 3, ``x' = A x + B (a(t) + eta(t)) + G d(t)``, where the
delivered acceleration ``a`` is the cascade's lag filter
``H(s) = omega_n^2 / (s + omega_n)^2`` applied to all commands (plan and
feedback), ``eta(t)`` in ``E(0, U)`` and ``d(t)`` in ``E(d_c, D)`` vary
arbitrarily within steps, ``x(t_0)`` in ``initial``, and ``eta_v,k`` in ``E(0, V)``
at every tick. Then for every k, ``x(t_k)`` lies in ``tube[k]``, ``v(t_k)`` in
``velocity_set(k)``, and between samples the position lies in the set of
``reach_tube``'s module doc with ``tube.interpolation_error``; so ``next_check``
consumes ``VelocityLoopTube.tube`` unchanged.

How, in four steps.

1. The error ``z = [x - c; y_f; y_f']`` (``y_f``: the lag filter's response to the
   feedback alone, zero at t_0 because the commands flown so far are known) obeys
   ``z_{k+1} = A_cl z_k + S_eta + S_d - Gamma K_v eta_v,k`` with ``A_cl = Phi -
   Gamma K_v C_v`` (``Phi``, ``Gamma``: exact ZOH of the state and filter input;
   ``C_v``: the velocity rows). The feedback is sampled, so within a step only
   ``eta`` and ``d`` vary, and their step images are the Gramian ellipsoids of
   ``reach_tube`` (Cauchy-Schwarz, exact Van Loan integrals).
2. Unrolled, ``z_k`` is in ``A_cl^k E(0, X_0) (+) (+)_{m<k} A_cl^m (E(W_eta) (+)
   E(W_d) (+) E(Gamma K V K Gamma^T))``; the shapes are the minimum weighted-trace
   members of family (F) for each k (``minkowski.outer_sum_trace``), with the
   position weighted for the decisions and the velocity for the monitor.
3. The cascade's nonlinear residual. ``eta`` must cover what the linear lag model
   misses, ``(lag_margin - 1)`` times a bound of the linear lag of *all* commands.
   The plan's part is the caller's (``feedback_lag``); the feedback's lag on step
   k is ``eps(t) = f_k - y_f(t)``, bounded from the tube itself by exact sums of
   support functions (sampled directions, divided by ``cos(pi / 2J)``) plus
   ``K_v`` times the sensor's radius. The residual enters eta's radius, which the
   tube's sets depend on: the least radius that covers itself is found in closed
   form (a maximum of affine maps with slopes below 1), and the argument is an
   induction over the steps, so it is not circular.
4. Between samples the position's acceleration also holds ``y_f(t)``, bounded by
   the largest feedback command so far (``H`` has a positive, unit-gain impulse
   response); ``delta_k`` grows by ``|P A B| Y_k dt^2 / 8``.

Everything here is plain numpy on ``reach_tube``'s public functions; the
configurations (model, dt, loop, X_0, D, eta's radius) are cached like
``reach_tube``'s, and ``configuration_seconds`` reports the time spent on them.
"""

from __future__ import annotations

import math
import time as _wall_clock
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from drake_reach.attitude_lag import PredictedLag, filter_state, predict_lag
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel, expm
from drake_reach.sensing import DEFAULT_VELOCITY_GAIN
from drake_reach.reach_tube import ReachTube, noise_gramian, reach_tube
from drake_reach.segments import _TIME_TOLERANCE, InputSegment
from drake_reach.validation import as_finite_array, as_positive, as_shape_matrix

#: K_v, 1/s: the velocity loop's bandwidth (``sensing.DEFAULT_VELOCITY_GAIN``).
DEFAULT_GAIN = DEFAULT_VELOCITY_GAIN

#: The cascade's nonlinear residual as a fraction of the linear lag, for the
#: feedback's part (``mission.LAG_MARGIN - 1``, the plan's fraction).
DEFAULT_RESIDUAL_FRACTION = 0.25

#: Directions on the half circle for the support-function bounds (sets are
#: symmetric); the radius of a convex set is at most the sampled maximum of its
#: support function over cos(pi / (2 DIRECTIONS)).
DIRECTIONS = 64

#: The feedback residual's radius is rounded up to this (m/s^2), so that tubes
#: share a few cached shape sequences.
RESIDUAL_STEP = 1e-3

#: Weight of the other states in the weighted-trace objectives.
WEIGHT_FLOOR = 1e-6

CACHE_SIZE = 16


@dataclass(frozen=True, eq=False)
class VelocityLoop:
    """The closed velocity loop: its gain, the velocity sensor and the cascade.

    Args:
        gain: K_v in 1/s (> 0).
        sensor_shape: V, the velocity sensor's error shape (2x2, or a scalar s for
            s I: 1e-4 is 0.01 m/s); positive definite, or zero for a perfect sensor.
        attitude_frequency: omega_n of the cascade's lag filter (rad/s), or None
            for a vehicle that delivers its commands at once.
        residual_fraction: the cascade's nonlinear residual as a fraction of the
            feedback's linear lag (>= 0; ``lag_margin - 1``).
    """

    gain: float
    sensor_shape: np.ndarray
    attitude_frequency: float | None = None
    residual_fraction: float = DEFAULT_RESIDUAL_FRACTION

    def __post_init__(self):
        object.__setattr__(self, "gain", as_positive("gain", self.gain))
        shape = as_shape_matrix("sensor_shape", self.sensor_shape, 2)
        if np.any(shape != 0) and np.linalg.eigvalsh(shape)[0] <= 0:
            raise ValueError("sensor_shape must be positive definite or zero, got "
                             f"{shape.tolist()}")
        shape.setflags(write=False)
        object.__setattr__(self, "sensor_shape", shape)
        if self.attitude_frequency is not None:
            object.__setattr__(self, "attitude_frequency",
                               as_positive("attitude_frequency", self.attitude_frequency))
        object.__setattr__(self, "residual_fraction", as_positive(
            "residual_fraction", self.residual_fraction, allow_zero=True))

    @property
    def sensor_radius(self) -> float:
        """The largest semi-axis of E(0, V), m/s."""
        return math.sqrt(max(float(np.linalg.eigvalsh(self.sensor_shape)[-1]), 0.0))

    def command(self, planned_input, nominal_velocity, measured_velocity) -> np.ndarray:
        """``u_k = u_plan_k + K_v (v_nom_k - v_meas_k)``, the command of tick k."""
        planned = as_finite_array("planned_input", planned_input, shape=(2,))
        nominal = as_finite_array("nominal_velocity", nominal_velocity, shape=(2,))
        measured = as_finite_array("measured_velocity", measured_velocity, shape=(2,))
        return planned + self.gain * (nominal - measured)

    def _key(self) -> bytes:
        return b"|".join((np.float64(self.gain).tobytes(), self.sensor_shape.tobytes(),
                          np.float64(-1.0 if self.attitude_frequency is None
                                     else self.attitude_frequency).tobytes(),
                          np.float64(self.residual_fraction).tobytes()))


@dataclass(frozen=True, eq=False)
class LoopSegment(InputSegment):
    """A plan's inputs with the velocity loop around them: at tick k the vehicle
    flies ``u_k = u_plan_k + K_v (v_nom_k - v_meas_k)`` (``command``), held on
    [t_k, t_{k+1}); past the last input, zero and no feedback (as ``InputSegment``).

    Args:
        start_time, dt, inputs, hold_last: as ``InputSegment`` (hold_last False).
        nominal_velocities: (N, 2) v_nom_k, the tube's centres' velocities at the
            ticks of the N inputs (``VelocityLoopTube.nominal_velocities[:N]``).
        gain: K_v, 1/s.
    """

    nominal_velocities: np.ndarray = None
    gain: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        if self.hold_last:
            raise ValueError("hold_last must be False for a LoopSegment (no nominal "
                             "velocity past the plan)")
        nominal = as_finite_array("nominal_velocities", self.nominal_velocities,
                                  shape=(len(self.inputs), 2))
        nominal.setflags(write=False)
        object.__setattr__(self, "nominal_velocities", nominal)
        object.__setattr__(self, "gain", as_positive("gain", self.gain))

    def nominal_at(self, time: float) -> np.ndarray | None:
        """v_nom of the step held at ``time`` (>= start_time), or None past the end."""
        step = math.floor((time - self.start_time) / self.dt + _TIME_TOLERANCE / self.dt)
        return self.nominal_velocities[max(step, 0)] if step < len(self.inputs) else None

    def command(self, time: float, measured_velocity) -> np.ndarray:
        """The command held from the tick ``time`` on, for the velocity measured then."""
        planned, nominal = self.input_at(time), self.nominal_at(time)
        if nominal is None:
            return planned
        return planned + self.gain * (nominal - np.asarray(measured_velocity, dtype=float))


def velocity_contradicts(velocity_set: Ellipsoid, measured_velocity, sensor_shape,
                         tol: float = 1e-9) -> bool:
    """Whether a velocity measurement proves the tube wrong: ``E(v_meas, V)`` (where
    the true velocity is, if the sensor keeps its bound) misses ``velocity_set``
    (where it is, if the tube's assumptions hold).

    Exact: in coordinates where ``E(0, V)`` is the unit ball the two are disjoint
    iff the distance from ``v_meas`` to the velocity set exceeds 1
    (``Ellipsoid.distance``); it is flagged when it exceeds ``1 + tol``.

    Args:
        velocity_set: the tube's velocity set at the tick (2-D).
        measured_velocity: (2,) v_meas_k.
        sensor_shape: V (2x2, or a scalar s for s I), positive definite or zero.
        tol: relative tolerance (>= 0).
    """
    if not isinstance(velocity_set, Ellipsoid) or velocity_set.dim != 2:
        raise ValueError(f"velocity_set must be a 2-D Ellipsoid, got {velocity_set!r}")
    measured = as_finite_array("measured_velocity", measured_velocity, shape=(2,))
    shape = as_shape_matrix("sensor_shape", sensor_shape, 2)
    tol = as_positive("tol", tol, allow_zero=True)
    if not np.any(shape):
        return not velocity_set.contains(measured, tol=tol)
    values, vectors = np.linalg.eigh(shape)
    if values[0] <= 0:
        raise ValueError(f"sensor_shape must be positive definite or zero, got "
                         f"{shape.tolist()}")
    whiten = vectors.T / np.sqrt(values)[:, None]          # whiten^T whiten = V^-1
    distance = velocity_set.affine(whiten).distance(whiten @ measured)
    return bool(distance > 1.0 + tol)


@dataclass(frozen=True, eq=False)
class VelocityLoopTube:
    """The closed velocity loop's reach tube over one plan.

    Attributes:
        tube: the ``ReachTube`` for ``next_check`` (state sets weighted on the
            position, the between-sample bound with the feedback's term).
        velocity_shapes: (N+1, 2, 2) the velocity sets' shapes at the ticks
            (weighted on the velocity), centred on ``nominal_velocities``.
        input_radius: the radius of eta_u the sets assume (m/s^2): the caller's
            U plus ``feedback_residual``.
        feedback_residual: the cascade's residual on the feedback, m/s^2.
        feedback_bounds: (N,) bounds on |K_v (v_nom_k - v_meas_k)|, m/s^2.
        lag_bounds: (N,) bounds on the feedback's linear lag |eps| on each step.
        sensor_shape: V.
    """

    tube: ReachTube
    velocity_shapes: np.ndarray
    input_radius: float
    feedback_residual: float
    feedback_bounds: np.ndarray
    lag_bounds: np.ndarray
    sensor_shape: np.ndarray

    @property
    def nominal_velocities(self) -> np.ndarray:
        """(N+1, 2) v_nom_k: the velocity the feedback regulates to at tick k."""
        return self.tube.centers[:, 2:4]

    def from_step(self, k: int) -> "VelocityLoopTube":
        """The tube from tick ``k`` on (the same sets at the same times), as
        ``ReachTube.from_step``: a stop's, from its branch."""
        k = _tick_index(k, len(self.tube))
        return VelocityLoopTube(
            tube=self.tube.from_step(k), velocity_shapes=self.velocity_shapes[k:],
            input_radius=self.input_radius, feedback_residual=self.feedback_residual,
            feedback_bounds=self.feedback_bounds[k:], lag_bounds=self.lag_bounds[k:],
            sensor_shape=self.sensor_shape)

    def velocity_set(self, k) -> Ellipsoid:
        """The set of v(t_k) (the velocity-weighted bound)."""
        k = _tick_index(k, len(self.tube))
        return Ellipsoid._trusted(self.tube.centers[k, 2:4], self.velocity_shapes[k])

    def tick(self, time: float) -> int:
        """The tick index k of ``time`` (which must be on the tube's grid)."""
        time = float(as_finite_array("time", time, shape=()))
        position = (time - self.tube.times[0]) / self.tube.dt
        k = int(round(position))
        if abs(position - k) > 1e-6 or not 0 <= k < len(self.tube):
            raise ValueError(f"time must be a tick of the tube ({self.tube!r}), got {time!r}")
        return k

    def contradicted_by(self, time: float, measured_velocity, tol: float = 1e-9) -> bool:
        """The per-tick monitor: ``velocity_contradicts`` at the tick of ``time``."""
        return velocity_contradicts(self.velocity_set(self.tick(time)), measured_velocity,
                                    self.sensor_shape, tol)


def _tick_index(k, count):
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not -count <= k < count:
        raise ValueError(f"tick index must be an integer in [{-count}, {count}), got {k!r}")
    return int(k) % count


# ----- per-configuration work -------------------------------------------------------

def _check_model(model):
    if not isinstance(model, LinearModel):
        raise ValueError(f"model must be a LinearModel, got {model!r}")
    velocity_rows = np.hstack([np.zeros((2, 2)), np.eye(2)])
    if (model.num_states, model.num_inputs) != (4, 2) or np.any(
            model.A[:2] != velocity_rows) or np.any(model.B[:2] != 0):
        raise ValueError("model must be eq. 3's double integrator (4 states [p; v], "
                         f"p' = v + G d, 2 inputs on v'), got A = {model.A.tolist()}, "
                         f"B = {model.B.tolist()}")


class _LoopMatrices:
    """The closed loop over one tick, for (model, dt, loop, D): the error state
    ``z = [x - c; y_f; y_f']`` (without the filter states when the loop has no
    attitude frequency), its transition ``A_cl`` and its one-step noise shapes."""

    def __init__(self, model, dt, loop, disturbance_shape):
        n, m = 4, 2
        omega, gain = loop.attitude_frequency, loop.gain
        size = n if omega is None else n + 2 * m
        A = np.zeros((size, size))
        A[:n, :n] = model.A
        noise_input = np.zeros((size, m))
        noise_input[:n] = model.B
        wind_input = np.zeros((size, model.num_disturbances))
        wind_input[:n] = model.G
        feedback_input = np.zeros((size, m))
        if omega is None:
            feedback_input[:n] = model.B
        else:
            A[:n, n:n + m] = model.B
            A[n:n + m, n + m:] = np.eye(m)
            A[n + m:, n:n + m] = -omega**2 * np.eye(m)
            A[n + m:, n + m:] = -2.0 * omega * np.eye(m)
            feedback_input[n + m:] = omega**2 * np.eye(m)
        augmented = np.zeros((size + m, size + m))
        augmented[:size, :size] = A * dt
        augmented[:size, size:] = feedback_input * dt
        exponential = expm(augmented)
        transition, feedback = exponential[:size, :size], exponential[:size, size:]
        rows = np.eye(size)
        self.size, self.dt = size, dt
        self.velocity = rows[2:4]
        self.closed = transition - gain * feedback @ self.velocity
        # The position stays open loop (two eigenvalues 1); the rest must be stable.
        if np.max(np.abs(np.linalg.eigvals(self.closed[2:, 2:]))) >= 1.0:
            raise ValueError(f"gain {gain:g} 1/s makes the sampled velocity loop unstable "
                             f"at dt = {dt:g} s")
        self.model = LinearModel(A=A, B=noise_input, G=wind_input, C=np.eye(size))
        self.noise_input = noise_input
        self.unit_noise = dt * noise_gramian(self.model, dt, noise_input, np.eye(m))
        self.wind = (dt * noise_gramian(self.model, dt, wind_input, disturbance_shape)
                     if np.any(disturbance_shape) else None)
        sensor = gain**2 * feedback @ loop.sensor_shape @ feedback.T
        self.sensor = _symmetric(sensor) if np.any(sensor) else None
        # Maps of z whose sizes bound the feedback command (K_v C_v z, plus the
        # sensor's error) and its lag eps = f_k - y_f (with y_f' for the step).
        self.feedback_map = gain * self.velocity
        if omega is None:
            self.lag_map = self.lag_rate_map = None
            self.lag_rate_factor = 0.0
        else:
            self.lag_map = -gain * self.velocity - rows[n:n + m]
            self.lag_rate_map = rows[n + m:]
            peak = min(dt, 1.0 / omega)
            self.lag_rate_factor = peak * math.exp(-omega * peak)

    def noise(self, input_shape):
        """W_eta for eta in E(0, U): the Gramian ellipsoid of one step."""
        return _symmetric(self.dt * noise_gramian(self.model, self.dt, self.noise_input,
                                                  input_shape))


def _symmetric(matrix):
    return 0.5 * (matrix + matrix.T)


class _Configuration:
    """What depends on (model, dt, loop, X_0, D) but not on the plan: the support
    sums that bound the feedback and its lag per unit of eta's radius (step 3 of
    the module doc), and the shape sequences per eta radius (step 2)."""

    def __init__(self, model, dt, loop, initial_shape, disturbance_shape):
        self.loop = loop
        self.matrices = _LoopMatrices(model, dt, loop, disturbance_shape)
        size = self.matrices.size
        self.initial = np.zeros((size, size))
        self.initial[:4, :4] = initial_shape
        angles = np.pi * np.arange(DIRECTIONS) / DIRECTIONS
        self.directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        self.sensor_support = loop.gain * _support(loop.sensor_shape[None], self.directions)[0]
        self.steps = 0
        self.bounds = None
        self.shapes = OrderedDict()

    def _powers(self, steps):
        powers = np.empty((steps + 1, self.matrices.size, self.matrices.size))
        powers[0] = np.eye(self.matrices.size)
        for k in range(steps):
            powers[k + 1] = self.matrices.closed @ powers[k]
        return powers

    def _support_sums(self, powers, output):
        """(per unit eta radius, the rest) (N+1, J): the support of ``output z_k``
        as the sum over the Minkowski decomposition's terms (exact for the sum)."""
        steps = powers.shape[0] - 1
        mapped = output @ powers                                   # (N+1, 2, size)

        def terms(shape):
            if shape is None:
                return np.zeros((steps + 1, DIRECTIONS))
            images = np.einsum("kai,ij,kbj->kab", mapped, shape, mapped)
            values = np.zeros((steps + 1, DIRECTIONS))
            values[1:] = np.cumsum(_support(images[:-1], self.directions), axis=0)
            return values

        rest = terms(self.matrices.wind) + terms(self.matrices.sensor)
        initial = np.einsum("kai,ij,kbj->kab", mapped, self.initial, mapped)
        return terms(self.matrices.unit_noise), rest + _support(initial, self.directions)

    def _compute_bounds(self, steps):
        powers = self._powers(steps)
        m = self.matrices
        feedback = self._support_sums(powers, m.feedback_map)
        feedback = (feedback[0], feedback[1] + self.sensor_support)
        if m.lag_map is None:
            lag = (np.zeros_like(feedback[0]), np.zeros_like(feedback[1]))
        else:
            lag_eta, lag_rest = self._support_sums(powers, m.lag_map)
            rate_eta, rate_rest = self._support_sums(powers, m.lag_rate_map)
            lag = (lag_eta + m.lag_rate_factor * rate_eta,
                   lag_rest + m.lag_rate_factor * rate_rest + self.sensor_support)
        scale = 1.0 / math.cos(math.pi / (2 * DIRECTIONS))
        self.bounds = {"feedback": tuple(scale * a[:steps] for a in feedback),
                       "lag": tuple(scale * a[:steps] for a in lag)}
        self.steps = steps

    def step_bounds(self, name, radius, steps):
        """(N,) the bound on step k's feedback command or its lag for eta's radius."""
        if steps > self.steps:
            self._compute_bounds(steps)
        per_radius, rest = self.bounds[name]
        return np.max(radius * per_radius[:steps] + rest[:steps], axis=1)

    def residual(self, base_radius, steps):
        """The least feedback residual rho (rounded up) with
        rho >= fraction * max_k lag_k(base_radius + rho)."""
        fraction = self.loop.residual_fraction
        if fraction == 0.0 or self.matrices.lag_map is None:
            return 0.0
        if steps > self.steps:
            self._compute_bounds(steps)
        per_radius, rest = (a[:steps] for a in self.bounds["lag"])
        slopes = fraction * per_radius
        if np.max(slopes) >= 1.0:
            raise ValueError(
                f"gain {self.loop.gain:g} 1/s: the feedback's lag grows faster than the "
                f"residual fraction {fraction:g} of it can be covered (slope "
                f"{np.max(slopes):.3g} >= 1); lower the gain")
        rho = float(np.max(fraction * (per_radius * base_radius + rest) / (1.0 - slopes)))
        return math.ceil(rho / RESIDUAL_STEP) * RESIDUAL_STEP

    def shape_sequences(self, input_shape, steps):
        """(position-weighted, velocity-weighted) (N+1, size, size) shapes."""
        key = input_shape.tobytes()
        cached = self.shapes.get(key)
        if cached is not None and cached[0].shape[0] > steps:
            self.shapes.move_to_end(key)
            return cached[0][:steps + 1], cached[1][:steps + 1]
        m = self.matrices
        step_noise = [s for s in (m.noise(input_shape), m.wind, m.sensor)
                      if s is not None and np.any(s)]
        result = tuple(_decomposed_shapes(m.closed, self.initial, step_noise, weight, steps)
                       for weight in (_weight(m.size, (0, 1)), _weight(m.size, (2, 3))))
        self.shapes[key] = result
        if len(self.shapes) > CACHE_SIZE:
            self.shapes.popitem(last=False)
        return result


def _support(shapes, directions):
    """sqrt(l^T Q l) for (K, 2, 2) shapes and (J, 2) directions: (K, J)."""
    values = np.einsum("ja,kab,jb->kj", directions, shapes, directions)
    return np.sqrt(np.maximum(values, 0.0))


def _weight(size, rows):
    weight = np.full(size, WEIGHT_FLOOR)
    weight[list(rows)] = 1.0
    return np.diag(weight)


def _decomposed_shapes(closed, initial, step_noise, weight, steps):
    """``X_k = outer(A^k X_0 A^kT, Z_k)``, ``Z_{k+1} = outer(Z_k, A^k W A^kT, ...)``:
    reach_tube's decomposition (each X_k the minimum-trace member of family (F)
    for its own sum) for the closed loop's transition A."""
    size = closed.shape[0]
    shapes = np.empty((steps + 1, size, size))
    shapes[0] = initial
    power = np.eye(size)
    accumulated = None
    for k in range(steps):
        terms = [_symmetric(power @ shape @ power.T) for shape in step_noise]
        accumulated = _outer(([] if accumulated is None else [accumulated]) + terms, weight)
        power = closed @ power
        propagated = _symmetric(power @ initial @ power.T)
        shape = _outer([propagated, accumulated], weight)
        shapes[k + 1] = np.zeros_like(propagated) if shape is None else shape
    return shapes


def _outer(shapes, weight):
    """``minkowski.outer_sum_trace(shapes, weight)`` without its validation (the
    shapes are built PSD here; the closed form is the same, tested equal)."""
    shapes = [s for s in shapes if s is not None and np.any(s)]
    if not shapes:
        return None
    if len(shapes) == 1:
        return shapes[0]
    scores = np.array([np.sum(weight * s) for s in shapes])
    traces = np.array([np.trace(s) for s in shapes])
    roots = np.sqrt(np.maximum(scores, 1e-12 * traces))
    return _symmetric(sum(s * (np.sum(roots) / r) for s, r in zip(shapes, roots)))


_configurations: OrderedDict = OrderedDict()
_configuration_seconds = [0.0]


def configuration_seconds() -> float:
    """CPU seconds this process has spent on new loop configurations and shape
    sequences (a per-configuration table a vehicle would carry, like
    ``reach_tube.shape_computation_seconds``)."""
    return _configuration_seconds[0]


def clear_cache():
    """Drops every cached loop configuration (for benchmarks of the cold path)."""
    _configurations.clear()


def _configuration(model, dt, loop, initial_shape, disturbance_shape):
    key = b"|".join((model.A.tobytes(), model.B.tobytes(), model.G.tobytes(),
                     np.float64(dt).tobytes(), loop._key(), initial_shape.tobytes(),
                     disturbance_shape.tobytes()))
    configuration = _configurations.get(key)
    if configuration is None:
        configuration = _Configuration(model, dt, loop, initial_shape, disturbance_shape)
        _configurations[key] = configuration
        if len(_configurations) > CACHE_SIZE:
            _configurations.popitem(last=False)
    else:
        _configurations.move_to_end(key)
    return configuration


def velocity_loop_tube(model: LinearModel, initial: Ellipsoid, inputs, dt: float,
                       input_shape, loop: VelocityLoop, disturbance: Ellipsoid | None = None,
                       start_time: float = 0.0, lag: PredictedLag | None = None
                       ) -> VelocityLoopTube:
    """The reach tube of the closed velocity loop over one plan (module doc).

    Args:
        model: eq. 3's double integrator (``LinearModel.double_integrator``).
        initial: the set of the state at t_0 from the last position check, E(x_0, X_0)
            (4-D); the filter's feedback state starts at zero (the commands flown
            so far are known: ``feedback_lag``).
        inputs: (N, 2) the plan's inputs u_plan_k.
        dt: the tick, s.
        input_shape: U covering eta_u without the feedback's residual (the
            injected noise and the plan's residual, as for ``reach_tube``).
        loop: the ``VelocityLoop``.
        disturbance: the wind set E(d_c, D), or None.
        start_time: t_0.
        lag: the plan's predicted lag (``feedback_lag``), or None; needs
            ``loop.attitude_frequency``.

    Returns:
        the ``VelocityLoopTube``; its ``tube`` goes to ``next_check``.
    """
    _check_model(model)
    if not isinstance(loop, VelocityLoop):
        raise ValueError(f"loop must be a VelocityLoop, got {loop!r}")
    if not isinstance(initial, Ellipsoid) or initial.dim != 4:
        raise ValueError(f"initial must be an Ellipsoid of dimension 4, got {initial!r}")
    if lag is not None and loop.attitude_frequency is None:
        raise ValueError("lag: a predicted cascade lag needs loop.attitude_frequency")
    inputs = as_finite_array("inputs", inputs, shape=(-1, 2))
    steps = inputs.shape[0]
    if steps < 1:
        raise ValueError(f"inputs must hold at least one step, got shape {inputs.shape}")
    dt = as_positive("dt", dt)
    input_shape = as_shape_matrix("input_shape", input_shape, 2)
    if disturbance is not None and (not isinstance(disturbance, Ellipsoid)
                                    or disturbance.dim != model.num_disturbances):
        raise ValueError(f"disturbance must be None or a 2-D Ellipsoid, got {disturbance!r}")
    wind_shape = (np.zeros((2, 2)) if disturbance is None
                  else np.ascontiguousarray(disturbance.shape))
    started = _wall_clock.thread_time()
    configuration = _configuration(model, dt, loop, np.ascontiguousarray(initial.shape),
                                   wind_shape)
    base_radius = math.sqrt(max(float(np.linalg.eigvalsh(input_shape)[-1]), 0.0))
    residual = configuration.residual(base_radius, steps)
    radius = base_radius + residual
    total_shape = input_shape if residual == 0.0 else radius**2 * np.eye(2)
    positions, velocities = configuration.shape_sequences(total_shape, steps)
    feedback = configuration.step_bounds("feedback", radius, steps)
    lag_bounds = configuration.step_bounds("lag", radius, steps)
    _configuration_seconds[0] += _wall_clock.thread_time() - started
    # Centres and the open loop's between-sample bound (plan, lag, eta, wind) from
    # reach_tube; the feedback adds y_f(t), at most the largest command so far.
    plain = reach_tube(model, initial, inputs, dt, total_shape, disturbance=disturbance,
                       method="trace", start_time=start_time, lag=lag)
    feedback_gain = float(np.linalg.norm(model.A[:2] @ model.B, 2))
    delta = plain.interpolation_error + feedback_gain * np.maximum.accumulate(
        feedback) * (dt * dt / 8.0)
    tube = ReachTube(plain.times, plain.centers, positions[:, :4, :4], dt, delta)
    velocity_shapes = np.ascontiguousarray(velocities[:, 2:4, 2:4])
    for array in (velocity_shapes, feedback, lag_bounds):
        array.setflags(write=False)
    return VelocityLoopTube(tube=tube, velocity_shapes=velocity_shapes, input_radius=radius,
                            feedback_residual=residual, feedback_bounds=feedback,
                            lag_bounds=lag_bounds, sensor_shape=loop.sensor_shape)


def feedback_lag(model: LinearModel, dt: float, planned_history, flown_history, inputs,
                 attitude_frequency: float) -> PredictedLag:
    """The cascade's predicted lag behind a plan flown after a closed velocity loop.

    The offsets (the tube's centres) are ``attitude_lag.predict_lag`` of the
    commands the vehicle flew (plan plus feedback), so the filter's feedback state
    at t_0 is known and the new tube starts it at zero. The step bounds bound the
    known lag's magnitude as the plan's triangle bound (``predict_lag`` of the
    planned history: the feedback's tick-to-tick jumps would inflate a triangle
    bound of the flown history several times) plus the exact decay of the past
    feedback's filter state ``(y_0, y_0')``: ``|y(s)| <= (1 + w s) e^{-w s} |y_0| +
    s e^{-w s} |y_0'|`` (the free critically damped response).

    Args:
        model: eq. 3's model.
        dt: the tick, s.
        planned_history: (H, 2) the plans' commands over the last ticks, oldest first.
        flown_history: (H, 2) the commands flown at the same ticks (plan + feedback).
        inputs: (N, 2) the new plan's inputs.
        attitude_frequency: omega_n, rad/s.
    """
    planned = as_finite_array("planned_history", planned_history, shape=(-1, 2))
    flown = as_finite_array("flown_history", flown_history, shape=(-1, 2))
    if planned.shape != flown.shape:
        raise ValueError(f"flown_history must have the shape of planned_history "
                         f"{planned.shape}, got {flown.shape}")
    omega = as_positive("attitude_frequency", attitude_frequency)
    inputs = as_finite_array("inputs", inputs, shape=(-1, 2))
    predicted = predict_lag(model, dt, flown, inputs, omega)
    plan_only = predict_lag(model, dt, planned, inputs, omega)
    state = filter_state(dt, flown, omega) - filter_state(dt, planned, omega)
    level, rate = float(np.linalg.norm(state[:2])), float(np.linalg.norm(state[2:]))
    starts = dt * np.arange(len(inputs))
    peaks = np.clip(1.0 / omega, starts, starts + dt)
    decay = (1.0 + omega * starts) * np.exp(-omega * starts) * level + (
        peaks * np.exp(-omega * peaks) * rate)
    bounds = plan_only.step_bounds + decay
    bounds.setflags(write=False)
    return PredictedLag(offsets=predicted.offsets, step_means=predicted.step_means,
                        step_bounds=bounds)
