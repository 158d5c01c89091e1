"""The cascade's attitude lag as a known input of the planning model (eq. 3).

The PID cascade delivers the commanded horizontal acceleration through its roll and
pitch loops, critically damped at omega_n (``CascadeGains.attitude_frequency``): to
the linear order the delivered acceleration is the command filtered by

    H(s) = omega_n^2 / (s + omega_n)^2,

so the lag ``e(t) = u(t) - a(t)`` is ``sum_j g(t - t_j) (u_j - u_{j-1})`` with
``g(t) = (1 + omega_n t) e^{-omega_n t}``. Given the commands (the plan's inputs and
the last second of those held before it), this is a known signal, not noise.

Another vehicle's lag is given by its parameters (``LagModel``: natural frequency,
damping ratio zeta and a pure delay tau of the held commands),

    H(s) = omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2) e^{-s tau},

wherever a frequency is accepted (a float omega_n means ``LagModel(omega_n)``, this
project's cascade, with bit-identical results). Then ``g`` is 1 on ``[0, tau)`` and
the second-order filter's step error after it (docs/reachability.md, section 5b).

``cascade.lag_error_bound`` bounds its magnitude by the triangle inequality,
``L_k = sum_j G_{k-j} |u_j - u_{j-1}|`` with ``G_i`` the largest ``|g|`` on the
i-th step after a change (``LagModel.kernel_bounds``), and the scheduler's first
reading (``SchedulerSettings.lag_model = "bounded"``) put ``LAG_MARGIN * L`` into
eta_u's radius: the tube then grows by the whole lag in every direction. Here the
lag is *predicted* (``lag_model = "predicted"``, the default): the tube's centers
follow the lagged model exactly (``PredictedLag.offsets``), and eta_u only has
to cover what the prediction can miss, ``(LAG_MARGIN - 1) L_k`` plus
``RESIDUAL_FLOOR``, next to the injected actuator noise. The same margin as before
in absolute size; the vector prediction missed the nonlinear vehicle by at most
0.14% of ``L`` (``analysis/results/cascade_error.md``), so the 25% margin is
kept for what that measurement did not fly (wind, larger tilts).

Everything here is plain numpy: the lag filter, its delay line and the model are
one linear system, discretized exactly (ZOH; a delay that is not a multiple of dt
splits each step in two) once per (model, dt, lag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_reach.linear_model import LinearModel, expm, linear_response
from drake_reach.validation import as_finite_array, as_positive

#: eta_u's allowance for the prediction's own truncation (the filter state before the
#: last second of commands is taken at rest at its first command: g(1 s) < 1e-7 at
#: omega_n = 20 rad/s, times at most a few m/s^2 of command changes) and rounding,
#: m/s^2.
RESIDUAL_FLOOR = 1e-4

#: |g| below which a command change counts as forgotten (``LagModel.memory``).
MEMORY_TOLERANCE = 1e-7


@dataclass(frozen=True)
class LagModel:
    """The delivered acceleration's lag behind the commands, by its parameters:
    ``H(s) = omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2) e^{-s tau}``.

    Args:
        frequency: omega_n in rad/s (> 0).
        damping: zeta (> 0; 1 is critically damped, this project's cascade).
        delay: tau >= 0 in s, a pure delay of the held commands (motor or
            communication lag); any value, not only multiples of dt.
    """

    frequency: float
    damping: float = 1.0
    delay: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "frequency", as_positive("frequency", self.frequency))
        object.__setattr__(self, "damping", as_positive("damping", self.damping))
        object.__setattr__(self, "delay", as_positive("delay", self.delay, allow_zero=True))

    @property
    def is_cascade(self) -> bool:
        """Critically damped without delay: the formulas this project started with."""
        return self.damping == 1.0 and self.delay == 0.0

    def step_error(self, times) -> np.ndarray:
        """``g(t)``: the lag left at t >= 0 after a unit step of the command at 0
        (1 on [0, tau), then one minus the filter's step response)."""
        t = np.asarray(times, dtype=float) - self.delay
        return np.where(t < 0.0, 1.0, self._filter_step_error(np.maximum(t, 0.0)))

    def _filter_step_error(self, t):
        w, z = self.frequency, self.damping
        if z == 1.0:
            return (1.0 + w * t) * np.exp(-w * t)
        if z < 1.0:
            rate = w * math.sqrt(1.0 - z * z)
            # sin(x)/x by np.sinc keeps zeta -> 1 accurate.
            return np.exp(-z * w * t) * (np.cos(rate * t) + z * w * t * np.sinc(rate * t / np.pi))
        rate = w * math.sqrt(z * z - 1.0)
        x = rate * t
        # e^{-z w t} (cosh x + z w t sinh(x)/x), without overflow or cancellation.
        ratio = np.where(x > 0, -np.expm1(-2.0 * x) / np.where(x > 0, x, 1.0), 2.0)
        return 0.5 * np.exp(x - z * w * t) * (1.0 + np.exp(-2.0 * x) + z * w * t * ratio)

    def kernel_bounds(self, count: int, dt: float) -> np.ndarray:
        """(count,) ``G_i = max |g|`` over ``[i dt, (i + 1) dt]``: |g| is largest at
        an end or at an extremum of g (for zeta < 1 at ``n pi / omega_d`` after tau,
        where ``|g| = e^{-zeta omega_n t}``; for zeta >= 1 g decreases)."""
        if self.is_cascade:
            lags = np.arange(count) * dt
            return (1.0 + self.frequency * lags) * np.exp(-self.frequency * lags)
        starts = np.arange(count) * dt
        bounds = np.maximum(np.abs(self.step_error(starts)), np.abs(self.step_error(starts + dt)))
        if self.damping < 1.0:
            period = math.pi / (self.frequency * math.sqrt(1.0 - self.damping**2))
            # The first extremum after each step's start (after the delay).
            after = np.maximum(starts - self.delay, 0.0)
            first = (np.floor(after / period) + 1.0) * period
            inside = first + self.delay < starts + dt
            bounds = np.where(inside, np.maximum(
                bounds, np.exp(-self.damping * self.frequency * first)), bounds)
        return np.where(starts < self.delay, 1.0, bounds)

    def memory(self, tolerance: float = MEMORY_TOLERANCE) -> float:
        """Seconds after which ``|g| <= tolerance`` for good: tau plus the time the
        envelope (``e^{-zeta omega_n t} / sqrt(1 - zeta^2)`` for zeta < 1, g itself
        otherwise) takes to fall below ``tolerance``."""
        if self.damping < 1.0:
            envelope = 1.0 / math.sqrt(1.0 - self.damping**2)
            return self.delay + math.log(envelope / tolerance) / (self.damping * self.frequency)
        low, high = 0.0, 1.0 / self.frequency
        while self._filter_step_error(high) > tolerance:
            low, high = high, 2.0 * high
        for _ in range(60):
            middle = 0.5 * (low + high)
            low, high = (middle, high) if self._filter_step_error(middle) > tolerance else (
                low, middle)
        return self.delay + high

    def delay_line(self, dt: float) -> tuple[int, float]:
        """(Q, r): the commands the delay holds back (its state) and the part r of
        a step by which it is not a multiple of dt (``tau = (Q - 1) dt + r`` with
        ``0 < r < dt``, or ``tau = Q dt`` and r = 0)."""
        whole = math.floor(self.delay / dt + 1e-9)
        rest = self.delay - whole * dt
        if rest <= 1e-9 * dt:
            return whole, 0.0
        return whole + 1, rest


def as_lag_model(value, name: str = "attitude_frequency") -> LagModel:
    """``value`` as a ``LagModel``: a float omega_n is this project's cascade."""
    if isinstance(value, LagModel):
        return value
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a frequency (rad/s) or a LagModel, got {value!r}")
    try:
        return LagModel(as_positive(name, value))
    except ValueError as error:
        if isinstance(value, (int, float, np.floating, np.integer)):
            raise
        raise ValueError(
            f"{name} must be a frequency (rad/s) or a LagModel, got {value!r}") from error


def history_steps(dt: float, attitude_frequency) -> int:
    """How many held commands ``predict_lag`` needs before a plan: a second, or the
    lag's ``memory`` if longer (older changes are then below ``MEMORY_TOLERANCE``)."""
    memory = as_lag_model(attitude_frequency).memory()
    return max(_full_history(dt), int(math.ceil(memory / dt - 1e-9)))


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


def _zoh(A, B, duration):
    """(e^{A h}, int_0^h e^{A s} ds B) for h = duration, one augmented exponential."""
    size, m = B.shape
    augmented = np.zeros((size + m, size + m))
    augmented[:size, :size] = A * duration
    augmented[:size, size:] = B * duration
    exponential = expm(augmented)
    return exponential[:size, :size], exponential[:size, size:]


def _discretization(model: LinearModel, dt: float, lag: LagModel):
    """(Ad, Bd) of z = [delta; y; y'; delay line] with delta' = A delta + B (y - u),
    y'' = -2 zeta w y' - w^2 y + w^2 u(t - tau) (y: the delivered acceleration),
    exact ZOH; the delay line holds the Q commands u_{k-Q} .. u_{k-1}."""
    key = (model._key, dt, lag)
    cached = _discretizations.get(key)
    if cached is not None:
        return cached
    n, m = model.num_states, model.num_inputs
    frequency = lag.frequency
    size = n + 2 * m
    A = np.zeros((size, size))
    B = np.zeros((size, m))
    A[:n, :n] = model.A
    A[:n, n:n + m] = model.B
    B[:n] = -model.B
    A[n:n + m, n + m:] = np.eye(m)
    A[n + m:, n:n + m] = -frequency**2 * np.eye(m)
    A[n + m:, n + m:] = -2.0 * lag.damping * frequency * np.eye(m)
    held, rest = lag.delay_line(dt)
    if held == 0:
        B[n + m:] = frequency**2 * np.eye(m)
        cached = _zoh(A, B, dt)
    else:
        cached = _delayed_discretization(A, B, m, frequency, dt, held, rest)
    if len(_discretizations) > 16:
        _discretizations.clear()
    _discretizations[key] = cached
    return cached


def _delayed_discretization(A, command, m, frequency, dt, held, rest):
    """The delay line appended to (A, command): on a step the filter sees
    u_{k-Q} for the first r s and u_{k-Q+1} (u_k when Q = 1) after, or u_{k-Q}
    throughout when r = 0."""
    size = A.shape[0]
    delayed = np.zeros((size, m))
    delayed[size - m:] = frequency**2 * np.eye(m)
    total = size + held * m
    Ad = np.zeros((total, total))
    Bd = np.zeros((total, m))
    Ad[:size, :size], Bd[:size] = _zoh(A, command, dt)
    slot = [slice(size + i * m, size + (i + 1) * m) for i in range(held)]
    if rest == 0.0:
        Ad[:size, slot[0]] = _zoh(A, delayed, dt)[1]
    else:
        early_transition, early = _zoh(A, delayed, rest)
        late_transition, late = _zoh(A, delayed, dt - rest)
        Ad[:size, slot[0]] = late_transition @ early
        if held == 1:
            Bd[:size] += late
        else:
            Ad[:size, slot[1]] = late
    for i in range(held - 1):
        Ad[slot[i], slot[i + 1]] = np.eye(m)
    Bd[slot[-1]] = np.eye(m)
    return Ad, Bd


def _step_kernel(count: int, dt: float, frequency: float) -> np.ndarray:
    """(1/dt) int_0^dt g(j dt + s) ds for j = 0 .. count-1 (the step mean of g):
    an antiderivative of g is -(2/w + t) e^{-w t}."""
    edges = dt * np.arange(count + 1)
    antiderivative = -(2.0 / frequency + edges) * np.exp(-frequency * edges)
    return np.diff(antiderivative) / dt


def _full_history(dt: float) -> int:
    """Commands in a full second of history (a shorter one starts at a hover)."""
    return int(np.ceil(1.0 / dt - 1e-9))


_plain_model: list = []
# The last filter_state (key, value): a check asks for it twice (the online
# simulation's start and predict_lag's), with the same history.
_last_filter_state: list = [None, None]


def _double_integrator() -> LinearModel:
    if not _plain_model:
        _plain_model.append(LinearModel.double_integrator())
    return _plain_model[0]


def filter_state(dt: float, history, attitude_frequency, num_inputs: int = 2):
    """The lag's state after ``history``, as ``predict_lag`` starts it: at rest
    after a hover, or at steady state at the first command of a history of a
    second or more. For a float omega_n (or a ``LagModel`` without delay) it is
    (2m,) ``[y; y']`` (y: the delivered acceleration); a delay appends its delay
    line, the Q commands it still holds back (``LagModel.delay_line``). The
    result is read-only."""
    lag = as_lag_model(attitude_frequency)
    model = _double_integrator()
    if num_inputs != model.num_inputs:
        raise ValueError(f"num_inputs must be {model.num_inputs}, got {num_inputs}")
    history = np.asarray(history, dtype=float).reshape(-1, num_inputs)
    key = (float(dt), lag, history.shape, history.tobytes())
    if _last_filter_state[0] == key:
        return _last_filter_state[1]
    n, m = model.num_states, num_inputs
    Ad, Bd = _discretization(model, dt, lag)
    z = np.zeros(Ad.shape[0])
    if len(history) >= _full_history(dt):
        z[n:n + m] = history[0]
        z[n + 2 * m:] = np.tile(history[0], (Ad.shape[0] - n - 2 * m) // m)
    result = linear_response(Ad, Bd, z, history)[-1, n:]
    result.setflags(write=False)
    _last_filter_state[:] = [key, result]
    return result


def lagged_discretization(model: LinearModel, dt: float, attitude_frequency):
    """(Ad, Bd) of the model with the lag in front of its inputs, state
    ``[x; filter_state]`` (exact ZOH): x' = A x + B y,
    y'' = -2 zeta w y' - w^2 y + w^2 u(t - tau)."""
    n = model.num_states
    Ad, Bd = _discretization(model, dt, as_lag_model(attitude_frequency))
    # _discretization's first block is delta = x_lagged - x_plain (input -B u); the
    # lagged state itself adds the plain response back.
    plain_Bd = model.discretize(dt)[1]
    lagged_Bd = Bd.copy()
    lagged_Bd[:n] = Bd[:n] + plain_Bd
    return Ad, lagged_Bd


def lag_error_bound(commands, dt: float, attitude_frequency) -> np.ndarray:
    """The cascade's tracking error bound for ZOH acceleration commands.

    With critically damped roll/pitch loops at omega_n (``cascade.CascadeGains``), a step
    of size ``|Delta u|`` in a_des leaves an acceleration error that decays like
    ``g(t) = (1 + omega_n t) e^{-omega_n t}`` (analysis/cascade_error.md: the
    nonlinear vehicle never exceeds this linear prediction by more than 1.2e-6
    m/s^2). ``g`` decreases, so for commands held on ``[k dt, (k+1) dt)`` the bound
    ``sup_t |e(t)| <= max_k sum_{j <= k} g((k - j) dt) |u_j - u_{j-1}|`` is
    attained just after a tick. For another lag (``attitude_lag.LagModel``: any
    damping, a pure delay) ``g((k - j) dt)`` becomes the largest ``|g|`` over the
    step (``LagModel.kernel_bounds``), so the bound holds at every instant of the
    step. This is the part of eta_u (eq. 3) that the lag contributes; see
    docs/vehicle.md.

    Args:
        commands: (K, 2) the commands u_0 .. u_{K-1}, the first at rest from a
            hover (or long enough of the history that earlier steps have decayed:
            g(1 s) < 1e-7 at omega_n = 20 rad/s; ``attitude_lag.history_steps``).
        dt: the hold step in s.
        attitude_frequency: omega_n of the roll/pitch loops in rad/s, or an
            ``attitude_lag.LagModel``.

    Returns:
        (K,) the bound on |e| over each hold step.
    """
    commands = as_finite_array("commands", commands, shape=(-1, 2))
    dt = as_positive("dt", dt)
    lag = as_lag_model(attitude_frequency)
    steps = np.linalg.norm(np.diff(commands, axis=0, prepend=commands[:1] * 0.0), axis=1)
    return np.convolve(steps, lag.kernel_bounds(len(commands), dt))[:len(commands)]


def predict_lag(model: LinearModel, dt: float, history, inputs,
                attitude_frequency) -> PredictedLag:
    """The predicted lag of the cascade behind ``inputs`` flown after ``history``.

    Args:
        model: the planning model (3); its inputs are the commanded accelerations.
        dt: the hold step in s.
        history: (H, m) the commands held before the plan, oldest first: all of
            them since a hover, or (at least) the last ``history_steps(dt, lag)``
            (a second for this project's cascade), whose first is then taken as
            held forever before (its error is within ``RESIDUAL_FLOOR``).
        inputs: (N, m) the plan's commands u_0 .. u_{N-1}.
        attitude_frequency: omega_n of the roll/pitch loops, rad/s, or a
            ``LagModel``.
    """
    lag = as_lag_model(attitude_frequency)
    inputs = np.asarray(inputs, dtype=float)
    history = np.asarray(history, dtype=float).reshape(-1, inputs.shape[1])
    n, m = model.num_states, model.num_inputs
    Ad, Bd = _discretization(model, dt, lag)
    commands = np.vstack([history, inputs])
    # The lag's state at the plan's start, and the offsets from zero.
    start = filter_state(dt, history, lag, m)
    offsets = linear_response(Ad, Bd, np.concatenate([np.zeros(n), start]), inputs, rows=n)
    if lag.is_cascade:
        means = _cascade_step_means(dt, history, commands, lag.frequency)
    else:
        means = _step_means(dt, start, inputs, lag)
    bounds = lag_error_bound(commands, dt, lag)[len(history):]
    for array in (offsets, means, bounds):
        array.setflags(write=False)
    return PredictedLag(offsets=offsets, step_means=means, step_bounds=bounds)


def _cascade_step_means(dt, history, commands, frequency):
    """Step means of e(t) = sum_j g(t - t_j) Delta u_j for the critically damped
    lag without delay, by convolution with g's step means (same start as
    ``filter_state``)."""
    m = commands.shape[1]
    first = np.zeros(m) if len(history) < _full_history(dt) else history[0]
    steps = np.diff(np.vstack([first, commands]), axis=0)
    kernel = _step_kernel(len(commands), dt, frequency)
    return np.stack([np.convolve(steps[:, i], kernel)[:len(commands)] for i in range(m)],
                    axis=1)[len(history):]


def _step_means(dt, start, inputs, lag):
    """Step means of e = u - y for any ``LagModel``: the lag's state run through
    an integrator of y - u (``_discretization`` of the model x' = y - u) whose
    change over a step is -dt times the mean of e."""
    m = inputs.shape[1]
    integrator = _integrator(m)
    Ad, Bd = _discretization(integrator, dt, lag)
    # The integrator restarts at zero every step and never feeds the lag: its
    # change over step k is Ad[:m, m:] lag_k + Bd[:m] u_k, the lag's states run on
    # their own block.
    lags = linear_response(Ad[m:, m:], Bd[m:], start, inputs)[:-1]
    return -(lags @ Ad[:m, m:].T + inputs @ Bd[:m].T) / dt


def _integrator(m: int) -> LinearModel:
    return LinearModel(A=np.zeros((m, m)), B=np.eye(m), G=np.zeros((m, 1)), C=np.eye(m))
