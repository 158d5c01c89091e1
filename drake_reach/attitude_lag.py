"""The cascade's attitude lag as a known input of the planning model (eq. 3).

The PID cascade delivers the commanded horizontal acceleration through its roll and
pitch loops, critically damped at omega_n (``CascadeGains.attitude_frequency``): to
the linear order the delivered acceleration is the command filtered by

    H(s) = omega_n^2 / (s + omega_n)^2,

so the lag ``e(t) = u(t) - a(t)`` is ``sum_j g(t - t_j) (u_j - u_{j-1})`` with
``g(t) = (1 + omega_n t) e^{-omega_n t}``. Given the commands (the plan's inputs and
the last second of those held before it), this is a known signal, not noise.

``cascade.lag_error_bound`` bounds its magnitude by the triangle inequality,
``L_k = sum_j g((k - j) dt) |u_j - u_{j-1}|``, and the scheduler's first reading
(``SchedulerSettings.lag_model = "bounded"``) put ``LAG_MARGIN * L`` into eta_u's
radius: the tube then grows by the whole lag in every direction. Here the lag is
*predicted* (``lag_model = "predicted"``, the default): the tube's centers follow
the lagged double integrator exactly (``PredictedLag.offsets``), and eta_u only has
to cover what the prediction can miss, ``(LAG_MARGIN - 1) L_k`` plus
``RESIDUAL_FLOOR``, next to the injected actuator noise. The same margin as before
in absolute size; the vector prediction missed the nonlinear vehicle by at most
0.14% of ``L`` (``analysis/results/cascade_error.md``), so the 25% margin is
kept for what that measurement did not fly (wind, larger tilts).

Everything here is plain numpy: the lag filter and the double integrator are one
linear system, discretized exactly (ZOH) once per (model, dt, omega_n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_reach.linear_model import LinearModel, expm

#: eta_u's allowance for the prediction's own truncation (the filter state before the
#: last second of commands is taken at rest at its first command: g(1 s) < 1e-7 at
#: omega_n = 20 rad/s, times at most a few m/s^2 of command changes) and rounding,
#: m/s^2.
RESIDUAL_FLOOR = 1e-4


@dataclass(frozen=True, eq=False)
class PredictedLag:
    """The cascade's predicted lag behind one plan's N inputs.

    Attributes:
        offsets: (N+1, n) the state of the lagged model minus the state of eq. 3
            with the same inputs, at t_0 .. t_N (zero at t_0): the tube's centers
            are shifted by these.
        step_means: (N, m) the mean of the predicted lag e(t) over each step
            [t_k, t_{k+1}] (for reading the realized eta_u off a flight log).
        step_bounds: (N,) L_k, a bound on |e(t)| over step k (the triangle
            inequality, ``cascade.lag_error_bound``); it bounds the lag's part of
            the acceleration between samples.
    """

    offsets: np.ndarray
    step_means: np.ndarray
    step_bounds: np.ndarray

    def __len__(self) -> int:
        return len(self.step_bounds)


_discretizations: dict = {}


def _discretization(model: LinearModel, dt: float, frequency: float):
    """(Ad, Bd) of z = [delta; y; y'] with delta' = A delta + B (y - u),
    y'' = -2 w y' - w^2 y + w^2 u (y: the delivered acceleration), exact ZOH."""
    key = (model._key, dt, frequency)
    cached = _discretizations.get(key)
    if cached is not None:
        return cached
    n, m = model.num_states, model.num_inputs
    size = n + 2 * m
    A = np.zeros((size, size))
    B = np.zeros((size, m))
    A[:n, :n] = model.A
    A[:n, n:n + m] = model.B
    B[:n] = -model.B
    A[n:n + m, n + m:] = np.eye(m)
    A[n + m:, n:n + m] = -frequency**2 * np.eye(m)
    A[n + m:, n + m:] = -2.0 * frequency * np.eye(m)
    B[n + m:] = frequency**2 * np.eye(m)
    augmented = np.zeros((size + m, size + m))
    augmented[:size, :size] = A * dt
    augmented[:size, size:] = B * dt
    exponential = expm(augmented)
    cached = (exponential[:size, :size], exponential[:size, size:])
    if len(_discretizations) > 16:
        _discretizations.clear()
    _discretizations[key] = cached
    return cached


def _step_kernel(count: int, dt: float, frequency: float) -> np.ndarray:
    """(1/dt) int_0^dt g(j dt + s) ds for j = 0 .. count-1 (the step mean of g):
    an antiderivative of g is -(2/w + t) e^{-w t}."""
    edges = dt * np.arange(count + 1)
    antiderivative = -(2.0 / frequency + edges) * np.exp(-frequency * edges)
    return np.diff(antiderivative) / dt


def _full_history(dt: float) -> int:
    """Commands in a full second of history (a shorter one starts at a hover)."""
    return int(np.ceil(1.0 / dt - 1e-9))


def filter_state(dt: float, history, attitude_frequency: float, num_inputs: int = 2):
    """(2m,) the lag filter's state [y; y'] after ``history`` (y: the delivered
    acceleration), as ``predict_lag`` starts it: at rest after a hover, or at steady
    state at the first command of a full second of history."""
    model = LinearModel.double_integrator()
    if num_inputs != model.num_inputs:
        raise ValueError(f"num_inputs must be {model.num_inputs}, got {num_inputs}")
    history = np.asarray(history, dtype=float).reshape(-1, num_inputs)
    n, m = model.num_states, num_inputs
    Ad, Bd = _discretization(model, dt, attitude_frequency)
    z = np.zeros(n + 2 * m)
    if len(history) >= _full_history(dt):
        z[n:n + m] = history[0]
    for command in history:
        z = Ad @ z + Bd @ command
    return z[n:]


def lagged_discretization(model: LinearModel, dt: float, attitude_frequency: float):
    """(Ad, Bd) of the model with the lag filter in front of its inputs, state
    [x; y; y'] (exact ZOH): x' = A x + B y, y'' = -2 w y' - w^2 y + w^2 u."""
    n, m = model.num_states, model.num_inputs
    Ad, Bd = _discretization(model, dt, attitude_frequency)
    # _discretization's first block is delta = x_lagged - x_plain (input -B u); the
    # lagged state itself adds the plain response back.
    plain_Bd = model.discretize(dt)[1]
    lagged_Bd = Bd.copy()
    lagged_Bd[:n] = Bd[:n] + plain_Bd
    return Ad, lagged_Bd


def predict_lag(model: LinearModel, dt: float, history, inputs,
                attitude_frequency: float) -> PredictedLag:
    """The predicted lag of the cascade behind ``inputs`` flown after ``history``.

    Args:
        model: the planning model (3); its inputs are the commanded accelerations.
        dt: the hold step in s.
        history: (H, m) the commands held before the plan, oldest first: all of
            them since a hover, or (at least) the last second, whose first is then
            taken as held forever before (its error is within ``RESIDUAL_FLOOR``).
        inputs: (N, m) the plan's commands u_0 .. u_{N-1}.
        attitude_frequency: omega_n of the roll/pitch loops, rad/s.
    """
    from drake_reach.cascade import lag_error_bound

    inputs = np.asarray(inputs, dtype=float)
    history = np.asarray(history, dtype=float).reshape(-1, inputs.shape[1])
    n, m = model.num_states, model.num_inputs
    Ad, Bd = _discretization(model, dt, attitude_frequency)
    commands = np.vstack([history, inputs])
    # The filter state (y, y') at the plan's start, and the offsets from zero.
    z = np.concatenate([np.zeros(n), filter_state(dt, history, attitude_frequency, m)])
    start_at_rest = len(history) < _full_history(dt)
    offsets = np.empty((len(inputs) + 1, n))
    offsets[0] = 0.0
    # The recursion is linear: one pass over the plan (N is at most a few hundred).
    for k, command in enumerate(inputs):
        z = Ad @ z + Bd @ command
        offsets[k + 1] = z[:n]
    # Step means of e(t) = sum_j g(t - t_j) Delta u_j, with the same start.
    first = np.zeros(m) if start_at_rest else history[0]
    steps = np.diff(np.vstack([first, commands]), axis=0)
    kernel = _step_kernel(len(commands), dt, attitude_frequency)
    means = np.stack([np.convolve(steps[:, i], kernel)[:len(commands)] for i in range(m)],
                     axis=1)[len(history):]
    bounds = lag_error_bound(commands, dt, attitude_frequency)[len(history):]
    for array in (offsets, means, bounds):
        array.setflags(write=False)
    return PredictedLag(offsets=offsets, step_means=means, step_bounds=bounds)
