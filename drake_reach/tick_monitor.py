"""The per-tick monitor of a velocity channel: measurements that prove, between
checks, that the tube in force no longer holds (issue 22 item 2, issue 20 item 3).

With the velocity measured every tick, ``v_meas_k = v(t_k) + eta_v,k`` and
``eta_v,k`` in ``E(0, V)``, two tests run at every tick of a plan's certified time:

- **The velocity set.** If the tube's assumptions hold, ``v(t_k)`` lies in the
  tube's velocity set at t_k; if the sensor keeps its bound, in ``E(v_meas_k, V)``.
  Disjoint sets prove an assumption broken (``velocity_loop.velocity_contradicts``).
- **The realized input error over windows** (what
  ``evaluation.input_bound_violations`` reads from the true velocities afterwards,
  here from the measured ones). On a step the velocity of eq. 3 with the cascade's
  predicted lag obeys ``v_{m+1} = Phi v_m + p_m + int e^{A_v (dt - s)} (B_v eta(s)
  + G_v d(s)) ds``, where ``p_m`` is the lagged model's response to the flown
  command ``u_m`` from the lag's state at t_m (``attitude_lag.lagged_discretization``:
  exact ZOH, the lag of every command flown, plan and feedback). Over a window of
  w steps ending at tick j,

      r = v_meas_j - Phi^w v_meas_{j-w} - sum_m Phi^{j-1-m} p_m
        in  (+)_m Phi^{j-1-m} (E(W_eta) (+) E(W_d))  (+)  E(0, V)  (+)  Phi^w E(0, V),

  with ``W_eta``, ``W_d`` the velocity blocks of one step's Gramian ellipsoids
  (``reach_tube.noise_gramian``, which contain the step integrals by
  Cauchy-Schwarz; exact when the model has no velocity damping). So for every
  direction l, ``|l . r|`` is at most the sum of the terms' support functions
  ``h_w(l)`` (``window_bounds``); a window with ``|l . r| > h_w(l)`` for some
  sampled l proves that eta_u left U, the wind its bound or the sensor its V.
  Sampling directions can only miss a violation, never invent one, so the test
  has no false alarm while the bounds hold. The sensor's part is ``2 r_V`` in all,
  so long windows see small persistent errors (``2 r_V / (w dt)`` in the step
  mean) and short ones large transient ones: every window length from 1 to the
  longest is tested at every tick.

Plain numpy; the policy side (which tube is in force, what to do on an alarm) is
``drake_reach.two_rate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_reach.attitude_lag import lagged_discretization
from drake_reach.reach_tube import noise_gramian

#: Directions on the half circle of the window test (the sets are symmetric).
DIRECTIONS = 64

#: A window is flagged when ``|l . r|`` exceeds its bound by this (relative, with
#: ``ABSOLUTE_TOLERANCE``): round-off in the sums, never a modelling margin.
RELATIVE_TOLERANCE = 1e-9
ABSOLUTE_TOLERANCE = 1e-12

_ANGLES = np.pi * np.arange(DIRECTIONS) / DIRECTIONS
_DIRECTIONS = np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], axis=1)


def _support(shapes, directions=_DIRECTIONS):
    """sqrt(l^T Q l) for (K, 2, 2) shapes and (J, 2) directions: (K, J)."""
    values = np.einsum("ja,kab,jb->kj", directions, shapes, directions)
    return np.sqrt(np.maximum(values, 0.0))


@dataclass(frozen=True, eq=False)
class WindowBounds:
    """The window test's bounds for one tube's U and wind bound.

    Attributes:
        bounds: (W, J) ``h_w(l)`` for windows of w = 1 .. W steps and the
            ``DIRECTIONS`` sampled directions.
        transition: (2, 2) Phi, the velocity's one-step transition.
    """

    bounds: np.ndarray
    transition: np.ndarray

    @property
    def steps(self) -> int:
        """W, the longest window."""
        return len(self.bounds)


def window_bounds(model, dt: float, input_shape, wind_shape, sensor_shape,
                  steps: int) -> WindowBounds:
    """``WindowBounds`` for eta_u in E(0, ``input_shape``), the wind in E(0,
    ``wind_shape``) (None: no wind) and the velocity sensor's E(0, ``sensor_shape``),
    windows of up to ``steps`` steps of ``dt`` on ``model`` (eq. 3)."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    transition = np.asarray(model.discretize(dt)[0][2:4, 2:4])
    powers = np.empty((steps + 1, 2, 2))
    powers[0] = np.eye(2)
    for m in range(steps):
        powers[m + 1] = transition @ powers[m]
    step_shapes = [dt * noise_gramian(model, dt, model.B, input_shape)[2:4, 2:4]]
    if wind_shape is not None and np.any(wind_shape):
        step_shapes.append(dt * noise_gramian(model, dt, model.G, wind_shape)[2:4, 2:4])
    terms = sum(_support(np.einsum("mab,bc,mdc->mad", powers[:steps], shape, powers[:steps]))
                for shape in step_shapes)
    sensor = np.asarray(sensor_shape, dtype=float)
    ends = _support(sensor[None])[0] + _support(
        np.einsum("mab,bc,mdc->mad", powers[1:], sensor, powers[1:]))
    bounds = np.cumsum(terms, axis=0) + ends
    for array in (bounds, transition):
        array.setflags(write=False)
    return WindowBounds(bounds=bounds, transition=transition)


def window_violated(bounds: WindowBounds, measured, predictions) -> bool:
    """Whether a window proves the bounds broken.

    Args:
        bounds: the ``WindowBounds`` of the tube in force.
        measured: (2,) v_meas_j.
        predictions: (w, 2) for the windows of 1 .. w steps ending at tick j
            (shortest first), ``Phi^w v_meas_{j-w} + sum_m Phi^{j-1-m} p_m``.
    """
    predictions = np.asarray(predictions, dtype=float).reshape(-1, 2)
    if len(predictions) == 0:
        return False
    residuals = np.asarray(measured, dtype=float) - predictions
    reach = np.abs(residuals @ _DIRECTIONS.T)
    limit = bounds.bounds[:len(predictions)]
    return bool(np.any(reach > limit * (1.0 + RELATIVE_TOLERANCE) + ABSOLUTE_TOLERANCE))


class LaggedVelocity:
    """The model's velocity response to the flown commands, step by step: ``p_m``
    and the cascade lag's state (``attitude_lag.lagged_discretization``).

    Args:
        model: eq. 3's model (the scheduler's).
        dt: the tick, s.
        lag: the ``attitude_lag.LagModel`` the tubes predict, or None when they
            predict no lag (U then covers it; the plain model's response).
    """

    def __init__(self, model, dt: float, lag=None):
        if lag is None:
            Ad, Bd, _ = model.discretize(dt)
        else:
            Ad, Bd = lagged_discretization(model, dt, lag)
        self._Ad, self._Bd = np.asarray(Ad), np.asarray(Bd)
        self._states = model.num_states

    @property
    def lag_size(self) -> int:
        """The size of the lag's state (the filter, its rate and any delay line)."""
        return self._Ad.shape[0] - self._states

    @property
    def transition(self) -> np.ndarray:
        """(2, 2) Phi, the velocity's one-step transition."""
        return self._Ad[2:4, 2:4]

    def step(self, lag_state, command) -> tuple[np.ndarray, np.ndarray]:
        """(p_m, the lag's state after the step) for ``command`` held from
        ``lag_state``, with the model's state starting at zero."""
        z = np.concatenate([np.zeros(self._states), lag_state])
        z = self._Ad @ z + self._Bd @ np.asarray(command, dtype=float)
        return z[2:4], z[self._states:]
