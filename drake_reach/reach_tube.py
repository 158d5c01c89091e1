"""External ellipsoidal reach tubes R+ of the model (3) for a ZOH input plan (Sec. IV).

What the tube covers. Let the plant follow ``x' = A x + B (u(t) + eta(t)) + G d(t)``
from any ``x(t_0)`` in ``initial``, with ``u(t) = u_k`` held on
``[t_k, t_{k+1})`` (the planned inputs), and *any* measurable signals
``eta(t) in eps(0, U)`` and ``d(t) in eps(d_c, D)`` that may vary arbitrarily within
a step. Then for every k, ``x(t_k)`` lies in ``tube[k] = E(c_k, X_k)``, and for every
``t = t_k + s`` in a step, the position ``p(t) = x_{0:2}(t)`` lies in

    (1 - s/dt) E_k^p (+) (s/dt) E_{k+1}^p (+) B(0, delta_k)          (between samples)

with ``E_k^p`` the position projection of ``tube[k]`` and
``delta_k = tube.interpolation_error[k]``. ``next_check`` uses both.

How (docs/reachability.md has the full argument).

1. Centers: ``c_{k+1} = Ad c_k + Bd u_k + Gd d_c`` with exactly
   ``model.discretize(dt)``, so for a zero-centred disturbance they are the nominal
   states of the planner's online simulation.
2. One step of noise: ``x(t_{k+1}) - c_{k+1} = Ad (x(t_k) - c_k) + S_eta + S_d`` with
   ``S_eta = int_0^dt Phi(dt - s) B eta(s) ds`` ranging over an Aumann integral whose
   support function is ``int_0^dt sqrt(l^T M(s) l) ds``,
   ``M(s) = Phi(s) B U B^T Phi(s)^T``. By Cauchy-Schwarz this is at most
   ``sqrt(dt int_0^dt l^T M(s) l ds) = sqrt(l^T W_eta l)``, with
   ``W_eta = dt * Gramian``; the Gramian is computed exactly by Van Loan's augmented
   exponential. Likewise ``W_d`` for the wind deviation ``d - d_c``.
3. Unrolled, ``x(t_k) - c_k`` lies in ``Phi_k E(0, X_0) (+) Z_k`` with
   ``Z_k = (+)_{m<k} Phi_m (E(0, W_eta) (+) E(0, W_d))`` (``Phi_m = Ad^m``; m counts
   steps back from t_k). ``Z_{k+1} = Z_k (+) Phi_k (...)`` needs no propagation of a
   bound, so the greedy minimum-trace choice at each step is the minimum-trace
   member of family (F) for the whole sum (the weights stay consistent), at every
   k at once. ``X_k`` is the outer bound of ``Phi_k X_0 Phi_k^T (+) Z_k`` chosen by
   ``method`` (``minkowski.py``); the bound is the MathematicalProgram
   S-procedure SDP with minimum trace of the position block
   (``sdp_position_trace``), whose optimum is the closed-form member
   ``alpha_i ~ sqrt(tr(W Q_i))`` in every configuration (docs/reachability.md,
   section 3), so the default ``position_trace`` computes it in closed form.
   (Propagating ``X_{k+1} = Ad X_k Ad^T (+) W`` instead loses up to 30% in the
   position semi-axes: one ellipsoid cannot be the best seed for every later time.)
4. Between samples: write ``p' = P A x + j(t)`` with ``j = P B (u + eta) + P G d``.
   The smooth part ``f = P A x`` has ``f' = P A A x + P A B (u + eta) + P A G d``,
   bounded on step k by ``M_k = |P A A c_k + P A B u_k + P A G d_c| + |P A B|_U +
   |P A G|_D + S_k``. ``S_k = 0`` when ``P A A = 0`` (the position is a double
   integrator of its inputs: eq. 3 with any drag); otherwise (velocity damping,
   any LTI model) ``S_k = |P A A|_{X_k} + dt ||P A A|| e^{||A|| dt} (|A c_k| +
   |A|_{X_k} + |B u_k + G d_c| + |B|_U + |G|_D)`` bounds ``|P A A (x(t) - c_k)|``
   over the step. The linear-interpolation error of a function with second
   derivative bounded by ``M_k`` is at most ``M_k dt^2 / 8``. The part of ``j``
   that varies within the step (``P B eta + P G (d - d_c)``) contributes at most
   ``2 lambda (1 - lambda) dt`` times its range, ``<= dt/2 (|P B|_U + |P G|_D)``.
   So ``delta_k = M_k dt^2/8 + dt/2 (|P B|_U + |P G|_D)``; ``|M|_S`` is the largest
   semi-axis of ``M eps(0, S)``.

The shapes do not depend on the input centers (the model is LTI), so they are
computed once per configuration (model, dt, initial shape, U, D, method) and cached
(an LRU dict keyed on bytes). A configuration keeps the longest sequence computed
so far, so a shorter tube (e.g. a few steps over t_r) is a slice of it.

The package binds ``drake_reach.reach_tube`` to the function; import this
module's other names with ``from drake_reach.reach_tube import ReachTube, ...``.
"""

from __future__ import annotations

import math
import struct
import time as _wall_clock
from collections import OrderedDict

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel, expm
from drake_reach.minkowski import _trace_member, outer_sum_sdp
from drake_reach.validation import as_finite_array, as_positive, as_shape_matrix

#: Minkowski bound used at each step. "sdp_*" use MathematicalProgram (Clarabel);
#: "position_trace" and "trace" are the optima of "sdp_position_trace" and
#: "sdp_trace" in closed form (the same bound, to solver tolerance).
METHODS = ("sdp_position_trace", "sdp_trace", "sdp_volume", "position_trace", "trace")
DEFAULT_METHOD = "position_trace"

#: Weight of the non-position states in the position-trace objectives.
POSITION_WEIGHT_FLOOR = 1e-6

#: Configurations kept in the shape cache (least recently used dropped first).
CACHE_SIZE = 32


class ReachTube:
    """A sequence of reach sets ``E(c_k, X_k)`` at ``times[k] = start + k dt``.

    Attributes:
        times: (N+1,) sample times t_k.
        centers: (N+1, n) centers c_k.
        shapes: (N+1, n, n) shapes X_k.
        dt: the step.
        interpolation_error: (N,) delta_k bounding, on step k, the distance of the
            position from the linear interpolation of its two samples (module doc).

    All arrays are read-only. ``tube[k]`` is the ``Ellipsoid`` at t_k; ``len(tube)``
    is N+1.
    """

    __slots__ = ("times", "centers", "shapes", "dt", "interpolation_error", "_position")

    def __init__(self, times, centers, shapes, dt, interpolation_error):
        times = as_finite_array("times", times, ndim=1)
        count = times.shape[0]
        if count < 1:
            raise ValueError("times must hold at least one sample")
        centers = as_finite_array("centers", centers, shape=(count, -1))
        n = centers.shape[1]
        if n < 2:
            raise ValueError(f"centers must have >= 2 coordinates (position), got {n}")
        shapes = as_finite_array("shapes", shapes, shape=(count, n, n))
        for k in range(count):
            as_shape_matrix(f"shapes[{k}]", shapes[k], n)
        dt = as_positive("dt", dt)
        interpolation_error = as_finite_array(
            "interpolation_error", interpolation_error, shape=(count - 1,))
        if np.any(interpolation_error < 0):
            raise ValueError(f"interpolation_error must be >= 0, got {interpolation_error}")
        self._assign(times, centers, shapes, dt, interpolation_error,
                     _position_data(shapes))

    def _assign(self, times, centers, shapes, dt, interpolation_error, position):
        for value in (times, centers, shapes, interpolation_error):
            if value.flags.writeable:
                value.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "shapes", shapes)
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "interpolation_error", interpolation_error)
        object.__setattr__(self, "_position", position)

    @classmethod
    def _trusted(cls, times, centers, shapes, dt, interpolation_error, position):
        tube = cls.__new__(cls)
        tube._assign(times, centers, shapes, dt, interpolation_error, position)
        return tube

    def __setattr__(self, name, value):
        raise AttributeError("ReachTube is immutable")

    # Immutable: copies share it (Drake's AbstractValue.Clone deep-copies Python
    # values); pickling rebuilds it through the validating constructor.
    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self

    def __reduce__(self):
        return (ReachTube, (self.times, self.centers, self.shapes, self.dt,
                            self.interpolation_error))

    def __len__(self):
        return self.times.shape[0]

    def __getitem__(self, k) -> Ellipsoid:
        k = self._index(k)
        return Ellipsoid._trusted(self.centers[k], self.shapes[k])

    def _index(self, k):
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise ValueError(f"tube index must be an integer, got {k!r}")
        count = len(self)
        if not -count <= k < count:
            raise ValueError(f"tube index {k} out of range for {count} sets")
        return int(k) % count

    def position(self, k) -> Ellipsoid:
        """The projection R_p of ``tube[k]`` onto the position (x, y)."""
        k = self._index(k)
        return Ellipsoid._trusted(self.centers[k, :2], self.shapes[k, :2, :2])

    def velocity(self, k) -> Ellipsoid:
        """The projection R_v of ``tube[k]`` onto the velocity (v_x, v_y)."""
        k = self._index(k)
        return Ellipsoid._trusted(self.centers[k, 2:4], self.shapes[k, 2:4, 2:4])

    def from_step(self, k: int) -> "ReachTube":
        """The tube from sample ``k`` on (the same sets at the same times)."""
        k = self._index(k)
        return ReachTube._trusted(self.times[k:], self.centers[k:], self.shapes[k:], self.dt,
                                  self.interpolation_error[k:], self._position.suffix(k))

    def __repr__(self):
        return (f"ReachTube({len(self)} sets, t=[{self.times[0]:g}, {self.times[-1]:g}], "
                f"dt={self.dt:g})")


class _PositionData:
    """Per-shape precomputation for next_check: eigendecompositions of the 2x2
    position blocks and the largest semi-axis (a cheap radius)."""

    __slots__ = ("eigenvalues", "eigenvectors", "radius", "blocks", "quadratic")

    def __init__(self, blocks):
        values, vectors = np.linalg.eigh(blocks)
        values = np.maximum(values, 0.0)
        self.blocks = blocks
        self.eigenvalues = values
        self.eigenvectors = vectors
        self.radius = np.sqrt(values[:, -1])
        # [q11, 2 q12, q22]: l^T Q l = quadratic . [l1^2, l1 l2, l2^2].
        self.quadratic = np.stack(
            [blocks[:, 0, 0], 2.0 * blocks[:, 0, 1], blocks[:, 1, 1]], axis=1)
        for array in (values, vectors, self.radius, self.quadratic):
            array.setflags(write=False)

    def prefix(self, count):
        result = _PositionData.__new__(_PositionData)
        for name in _PositionData.__slots__:
            setattr(result, name, getattr(self, name)[:count])
        return result

    def suffix(self, start):
        result = _PositionData.__new__(_PositionData)
        for name in _PositionData.__slots__:
            setattr(result, name, getattr(self, name)[start:])
        return result


def _position_data(shapes):
    return _PositionData(np.ascontiguousarray(shapes[:, :2, :2]))


# ----- per-configuration work -------------------------------------------------------

def noise_gramian(model: LinearModel, dt: float, input_matrix, shape) -> np.ndarray:
    """``int_0^dt Phi(s) M S M^T Phi(s)^T ds`` by Van Loan's augmented exponential.

    With ``C = [[-A, M S M^T], [0, A^T]] dt`` and ``e^C = [[F11, F12], [0, F22]]``,
    the integral is ``F22^T F12`` (exact up to the exponential's rounding).
    """
    A = model.A
    n = A.shape[0]
    forcing = input_matrix @ shape @ input_matrix.T
    augmented = np.zeros((2 * n, 2 * n))
    augmented[:n, :n] = -A
    augmented[:n, n:] = forcing
    augmented[n:, n:] = A.T
    exponential = expm(augmented * dt)
    gramian = exponential[n:, n:].T @ exponential[:n, n:]
    return 0.5 * (gramian + gramian.T)


def step_noise_shapes(model: LinearModel, dt: float, input_shape, disturbance_shape=None):
    """The one-step outer shapes ``W_eta = dt * Gramian(B U B^T)`` and ``W_d`` (step 2
    of the module doc); ``W_d`` is None without a disturbance."""
    w_eta = dt * noise_gramian(model, dt, model.B, input_shape)
    w_d = None
    if disturbance_shape is not None and np.any(disturbance_shape != 0):
        w_d = dt * noise_gramian(model, dt, model.G, disturbance_shape)
    return w_eta, w_d


def _largest_semi_axis(matrix, shape):
    image = matrix @ shape @ matrix.T
    return math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (image + image.T))[-1]), 0.0))


class _Configuration:
    """Everything that depends on (model, dt, X0, U, D, method) but not on the input
    or initial centers: the shape sequence (extended on demand), its position data,
    and the between-sample constants.

    The shapes come from the exact decomposition (module doc, step 3)
    ``X_k = Phi_k X_0 Phi_k^T (+) Z_k``, ``Z_{k+1} = Z_k (+) G_k^eta (+) G_k^d``,
    ``G_m = Phi_m W Phi_m^T`` (noise of the step that ends m steps before t_k), so
    no bound is ever propagated through Ad: each ``Z_k`` and ``X_k`` is the
    minimum (position-)trace member of family (F) for its own sum.
    """

    def __init__(self, model, dt, initial_shape, input_shape, disturbance_shape, method):
        self.model = model
        self.dt = dt
        self.method = method
        n = model.num_states
        position_rows = np.eye(n)[:2]
        self.w_eta, self.w_d = step_noise_shapes(model, dt, input_shape, disturbance_shape)
        self.Ad = model.discretize(dt)[0]
        PA = position_rows @ model.A
        self.PAB = PA @ model.B
        self.PAG = PA @ model.G
        self.PAB_norm = float(np.linalg.norm(self.PAB, 2))
        zero_d = np.zeros((model.num_disturbances,) * 2)
        D = disturbance_shape if disturbance_shape is not None else zero_d
        self.smooth_noise = (_largest_semi_axis(self.PAB, input_shape)
                             + _largest_semi_axis(self.PAG, D))
        self.jump_noise = (_largest_semi_axis(position_rows @ model.B, input_shape)
                           + _largest_semi_axis(position_rows @ model.G, D))
        # The state's own part of d/dt (P A x) (module doc, step 4): none when the
        # position is a double integrator of the inputs (P A A = 0, eq. 3).
        self.PAA = PA @ model.A
        self.curved = bool(np.any(self.PAA != 0))
        if self.curved:
            norm_A = float(np.linalg.norm(model.A, 2))
            # s sup_{r <= dt} ||P A A Phi(r)|| <= dt ||P A A|| e^{||A|| dt} on a step.
            self.growth = dt * float(np.linalg.norm(self.PAA, 2)) * math.exp(norm_A * dt)
            self.forcing_noise = (_largest_semi_axis(model.B, input_shape)
                                  + _largest_semi_axis(model.G, D))
            self.B_norm = float(np.linalg.norm(model.B, 2))
            self._state_semi_axes = None
        if method in ("position_trace", "sdp_position_trace"):
            # A tiny weight on the other states keeps the SDP's optimum bounded
            # (with none, the velocity block is free above) at no cost in position.
            self.weight = position_rows.T @ position_rows + POSITION_WEIGHT_FLOOR * (
                np.eye(n) - position_rows.T @ position_rows)
        else:
            self.weight = np.eye(n)
        self.initial_shape = np.array(initial_shape, dtype=float)
        shapes = np.empty((1, n, n))
        shapes[0] = initial_shape
        self._shapes = shapes
        self._position = None
        # State of the recursion after k steps: Phi_k and Z_k (None while empty).
        self._power = np.eye(n)
        self._noise = None

    def _outer(self, summands):
        summands = [s for s in summands if s is not None and np.any(s != 0.0)]
        if not summands:
            return None
        if len(summands) == 1:
            return summands[0]
        if self.method in ("trace", "position_trace"):
            return _trace_member(summands, self.weight)
        if self.method == "sdp_volume":
            return outer_sum_sdp(summands, "volume")
        return outer_sum_sdp(summands, "trace", self.weight)

    def _step(self):
        """Advances (Phi_k, Z_k) to k+1 and returns X_{k+1}."""
        power = self._power
        step_noise = [_symmetric(power @ self.w_eta @ power.T)]
        if self.w_d is not None:
            step_noise.append(_symmetric(power @ self.w_d @ power.T))
        self._noise = self._outer([self._noise] + step_noise)
        self._power = self.Ad @ power
        propagated = _symmetric(self._power @ self.initial_shape @ self._power.T)
        shape = self._outer([propagated, self._noise])
        return shape if shape is not None else np.zeros_like(propagated)

    @property
    def computed_steps(self) -> int:
        return self._shapes.shape[0] - 1

    def shapes(self, steps):
        """(steps+1, n, n) read-only shapes and their position data."""
        have = self._shapes.shape[0] - 1
        if steps > have:
            grown = np.empty((steps + 1,) + self._shapes.shape[1:])
            grown[:have + 1] = self._shapes
            for k in range(have, steps):
                grown[k + 1] = self._step()
            grown.setflags(write=False)
            self._shapes = grown
            self._position = _position_data(grown)
        elif self._position is None:
            self._shapes.setflags(write=False)
            self._position = _position_data(self._shapes)
        if steps == self._shapes.shape[0] - 1:
            return self._shapes, self._position
        return self._shapes[:steps + 1], self._position.prefix(steps + 1)

    def interpolation_error(self, centers, inputs, disturbance_center, lag_bounds):
        """(N,) delta_k of the module doc, step 4, for the tube's centers (the lag's
        offsets included) and inputs; ``lag_bounds`` are the lag's L_k or None."""
        dt = self.dt
        smooth = inputs @ self.PAB.T
        if disturbance_center is not None:
            smooth = smooth + self.PAG @ disturbance_center
        if self.curved:
            smooth = smooth + centers[:inputs.shape[0]] @ self.PAA.T
        acceleration = np.sqrt(np.einsum("ki,ki->k", smooth, smooth)) + self.smooth_noise
        if lag_bounds is not None:
            acceleration = acceleration + self.PAB_norm * lag_bounds
        if self.curved:
            acceleration = acceleration + self.curvature(centers, inputs, disturbance_center,
                                                         lag_bounds)
        return acceleration * (dt * dt / 8.0) + (0.5 * dt) * self.jump_noise

    def curvature(self, centers, inputs, disturbance_center, lag_bounds):
        """(N,) ``S_k >= sup |P A A (x(t) - c_k)|`` on each step (module doc, step 4),
        from the tube's set E(c_k, X_k) at t_k: the part of d/dt (P A x) that the
        state's deviation and its motion within the step add when P A A != 0."""
        steps = inputs.shape[0]
        if self._state_semi_axes is None or len(self._state_semi_axes[0]) < steps:
            images = (matrix @ self._shapes @ matrix.T for matrix in (self.PAA, self.model.A))
            self._state_semi_axes = tuple(np.sqrt(np.maximum(np.linalg.eigvalsh(
                0.5 * (image + image.transpose(0, 2, 1)))[:, -1], 0.0)) for image in images)
        along, through = (axes[:steps] for axes in self._state_semi_axes)
        start = centers[:steps]
        forcing = inputs @ self.model.B.T
        if disturbance_center is not None:
            forcing = forcing + self.model.G @ disturbance_center
        # |b(r)| for b = B (u_k - e_hat + eta) + G d, the state's forcing.
        forcing = np.linalg.norm(forcing, axis=1) + self.forcing_noise
        if lag_bounds is not None:
            forcing = forcing + self.B_norm * lag_bounds
        return along + self.growth * (
            np.linalg.norm(start @ self.model.A.T, axis=1) + through + forcing)


def _symmetric(matrix):
    return 0.5 * (matrix + matrix.T)


class _Propagation:
    """Center propagation ``c_{k+1} = Ad c_k + Bd u_k + Gd d_c`` for (model, dt, N)
    without a Python loop over steps: a two-level block scan.

    The steps are split into blocks of b (about sqrt(N)). Within a block the
    states reached from a zero start are one product with the block's lower
    triangular Toeplitz matrix (blocks ``Ad^(i-j) Bd``); the block start states
    are one product with a second Toeplitz matrix in ``Ad^b``; then
    ``c = Ad^(i+1) start + local``. This equals the recursion up to rounding
    (the terms are summed in a different order; about 1e-15 relative here).
    """

    def __init__(self, model, dt, steps):
        Ad, Bd, Gd = model.discretize(dt)
        n, m, w = model.num_states, model.num_inputs, model.num_disturbances
        self.n, self.m = n, m
        self.steps = steps
        b = max(1, int(math.ceil(math.sqrt(steps))))
        blocks = -(-steps // b)
        self.b, self.blocks = b, blocks
        powers = [np.eye(n)]
        for _ in range(max(b, 1)):
            powers.append(Ad @ powers[-1])
        # Local Toeplitz: row block i (state after i+1 steps) = sum_j<=i Ad^(i-j) Bd u_j.
        local = np.zeros((b * n, b * m))
        local_drift = np.zeros((b * n, w))
        for i in range(b):
            for j in range(i + 1):
                local[i * n:(i + 1) * n, j * m:(j + 1) * m] = powers[i - j] @ Bd
            local_drift[i * n:(i + 1) * n] = sum(powers[k] for k in range(i + 1)) @ Gd
        self.local_transposed = np.ascontiguousarray(local.T)
        self.local_drift = local_drift
        # State after i+1 steps of a block from its start: Ad^(i+1), stacked (b n, n).
        self.within = np.vstack(powers[1:b + 1])
        # Block starts: s_0 = c_0, s_{i+1} = Ad^b s_i + e_i (e_i: the local end state).
        jump = powers[b]
        jumps = [np.eye(n)]
        for _ in range(blocks):
            jumps.append(jump @ jumps[-1])
        self.start_from_initial = np.vstack(jumps[:blocks])  # (blocks n, n)
        carry = np.zeros((blocks * n, blocks * n))
        for i in range(blocks):
            for j in range(i):
                carry[i * n:(i + 1) * n, j * n:(j + 1) * n] = jumps[i - 1 - j]
        self.carry = carry

    def centers(self, initial_center, inputs, disturbance_center):
        n, m, b, blocks = self.n, self.m, self.b, self.blocks
        padded = np.zeros((blocks * b, m))
        padded[:self.steps] = inputs
        local = padded.reshape(blocks, b * m) @ self.local_transposed  # (blocks, b n)
        if disturbance_center is not None:
            local += self.local_drift @ disturbance_center
        ends = local[:, (b - 1) * n:]
        starts = self.start_from_initial @ initial_center + self.carry @ ends.ravel()
        states = starts.reshape(blocks, n) @ self.within.T + local  # (blocks, b n)
        centers = np.empty((self.steps + 1, n))
        centers[0] = initial_center
        centers[1:] = states.reshape(blocks * b, n)[:self.steps]
        return centers


class _LeastRecentlyUsed:
    def __init__(self, size):
        self.size = size
        self.items = OrderedDict()

    def get(self, key, make):
        try:
            value = self.items[key]
            self.items.move_to_end(key)
            return value
        except KeyError:
            value = make()
            self.items[key] = value
            if len(self.items) > self.size:
                self.items.popitem(last=False)
            return value

    def clear(self):
        self.items.clear()


_configurations = _LeastRecentlyUsed(CACHE_SIZE)
_shape_seconds = [0.0]
_propagations = _LeastRecentlyUsed(CACHE_SIZE)
# Validated input shapes by their bytes: as_shape_matrix's eigenvalue check would
# otherwise dominate a cached call.
_validated_input_shapes = _LeastRecentlyUsed(CACHE_SIZE)


def shape_computation_seconds() -> float:
    """CPU seconds this thread has spent computing new tube shapes (cache misses).

    The shapes depend only on the configuration (model, dt, X_0, U, D, method), not
    on the inputs, so a flight computes them once per configuration, and a vehicle
    would carry them as a table computed before take-off. The scheduler's measured
    compute time t_r leaves this time out (docs/reliability.md).
    """
    return _shape_seconds[0]


def propagate_set(model: LinearModel, initial: Ellipsoid, held_input, duration: float,
                  input_shape, disturbance: Ellipsoid | None = None) -> Ellipsoid:
    """The reach set of (3) after ``duration`` s of one held input, as one tube step.

    The same bound as ``reach_tube(..., method="trace")[1]`` (exact ZOH center,
    closed-form minimum-trace outer sum of ``Ad X_0 Ad^T``, ``W_eta`` and ``W_d``),
    without the shape cache: the propagations over t_r start from a new shape and
    last a different time at every check, so caching them would only evict the
    tubes' configurations.

    Args:
        model: the LTI model (3).
        initial: eps(x_0, X_0).
        held_input: (m,) u held over the interval.
        duration: its length (> 0), s.
        input_shape: U (m x m, or a scalar s for s I).
        disturbance: optional wind set eps(d_c, D).
    """
    duration = as_positive("duration", duration)
    input_shape = _input_shape(input_shape, model.num_inputs)
    held_input = as_finite_array("held_input", held_input, shape=(model.num_inputs,))
    Ad, Bd, Gd = model.discretize(duration)
    center = Ad @ initial.center + Bd @ held_input
    disturbance_shape = None
    if disturbance is not None:
        center = center + Gd @ disturbance.center
        disturbance_shape = disturbance.shape
    w_eta, w_d = step_noise_shapes(model, duration, input_shape, disturbance_shape)
    summands = [s for s in (_symmetric(Ad @ initial.shape @ Ad.T), w_eta, w_d)
                if s is not None and np.any(s != 0.0)]
    if not summands:
        return Ellipsoid(center, np.zeros_like(initial.shape))
    shape = summands[0] if len(summands) == 1 else _trace_member(
        summands, np.eye(model.num_states))
    return Ellipsoid(center, _symmetric(shape))


def clear_cache():
    """Drops every cached configuration (for benchmarks of the cold path)."""
    _configurations.clear()
    _propagations.clear()
    _validated_input_shapes.clear()


def _input_shape(value, size):
    if isinstance(value, np.ndarray) and value.dtype == float and value.shape == (size, size):
        key = value.tobytes()
    elif isinstance(value, (float, int)) and not isinstance(value, bool):
        key = struct.pack("<d", value)
    else:
        return as_shape_matrix("input_shape", value, size)
    return _validated_input_shapes.get(
        (key, size), lambda: _read_only(as_shape_matrix("input_shape", value, size)))


def _fast_array(value):
    """value as a float ndarray without copying, or None if that is not possible
    (the caller then runs the full check, which raises the right ValueError)."""
    if isinstance(value, np.ndarray) and value.dtype == float:
        return value
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _read_only(array):
    array.setflags(write=False)
    return array


def reach_tube(model: LinearModel, initial: Ellipsoid, inputs, dt: float, input_shape,
               disturbance: Ellipsoid | None = None, method: str = DEFAULT_METHOD,
               start_time: float = 0.0, lag=None) -> ReachTube:
    """The external reach tube R+ of Sec. IV for a ZOH input plan (see module doc for
    exactly what is covered and how).

    Args:
        model: the LTI model (3), its position the first two states (any A: with
            velocity damping, ``P A A != 0``, the between-sample bound adds S_k).
        initial: the initial set ``eps(x_0, X_0)`` (from eta_x), dimension n.
        inputs: (N, m) planned inputs u_k (N >= 1), held on ``[t_k, t_{k+1})``.
        dt: the step (> 0).
        input_shape: the input-noise shape U (m x m, or a scalar s for s I):
            eta_u(t) in eps(0, U) at every instant.
        disturbance: optional wind set ``eps(d_c, D)`` (dimension w) containing
            d(t) at every instant; its center drifts the tube centers through Gd.
        method: the Minkowski bound per step, one of ``METHODS``.
        start_time: t_0.
        lag: optional ``attitude_lag.PredictedLag`` of these inputs: a known
            signal e(t) subtracted from the inputs (the cascade's lag). The
            centers are shifted by its exact effect (``lag.offsets``) and the
            between-sample bound counts ``|P A B| lag.step_bounds`` as input;
            eta_u then covers only what the prediction misses.

    Returns:
        the ``ReachTube``.
    """
    if not isinstance(model, LinearModel):
        raise ValueError(f"model must be a LinearModel, got {model!r}")
    n, m, w = model.num_states, model.num_inputs, model.num_disturbances
    if not isinstance(initial, Ellipsoid) or initial.dim != n:
        raise ValueError(f"initial must be an Ellipsoid of dimension {n}, got {initial!r}")
    inputs = _fast_array(inputs)
    if inputs is None or inputs.ndim != 2 or inputs.shape[1] != m or not np.isfinite(
            inputs).all():
        inputs = as_finite_array("inputs", inputs, shape=(-1, m))
    steps = inputs.shape[0]
    if steps < 1:
        raise ValueError(f"inputs must hold at least one step, got shape {inputs.shape}")
    if not (isinstance(dt, float) and math.isfinite(dt) and dt > 0):
        dt = as_positive("dt", dt)
    if not (isinstance(start_time, (float, int)) and math.isfinite(start_time)):
        start_time = float(as_finite_array("start_time", start_time, shape=()))
    input_shape = _input_shape(input_shape, m)
    if disturbance is not None and (not isinstance(disturbance, Ellipsoid)
                                    or disturbance.dim != w):
        raise ValueError(
            f"disturbance must be None or an Ellipsoid of dimension {w}, got {disturbance!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    disturbance_shape = disturbance.shape if disturbance is not None else None
    disturbance_center = disturbance.center if disturbance is not None else None
    dt_bytes = struct.pack("<d", dt)
    key = b"|".join((model._key, dt_bytes, initial.shape.tobytes(), input_shape.tobytes(),
                     b"-" if disturbance_shape is None else disturbance_shape.tobytes(),
                     method.encode()))
    started = _wall_clock.thread_time()
    configuration = _configurations.get(key, lambda: _Configuration(
        model, dt, initial.shape, input_shape, disturbance_shape, method))
    computed = configuration.computed_steps
    shapes, position = configuration.shapes(steps)
    if configuration.computed_steps > computed:
        _shape_seconds[0] += _wall_clock.thread_time() - started
    propagation = _propagations.get(
        model._key + dt_bytes + steps.to_bytes(4, "little"),
        lambda: _Propagation(model, dt, steps))
    centers = propagation.centers(initial.center, inputs, disturbance_center)
    if lag is not None:
        if lag.offsets.shape != centers.shape:
            raise ValueError(f"lag must predict {steps} steps of a {n}-state model, got "
                             f"offsets of shape {lag.offsets.shape}")
        centers = centers + lag.offsets
        centers.setflags(write=False)
    interpolation_error = configuration.interpolation_error(
        centers, inputs, disturbance_center, None if lag is None else lag.step_bounds)
    times = start_time + dt * np.arange(steps + 1)
    return ReachTube._trusted(times, centers, shapes, dt, interpolation_error, position)
