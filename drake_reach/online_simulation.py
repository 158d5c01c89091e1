"""The online simulation of Sec. IV-B: the open-loop input sequence u(t_s : t_s + T).

At a check t_s the vehicle runs the PD tracking law on the nominal model, "as if
the quadrotor is tracking the trajectory perfectly", to turn the planned trajectory
p_tau into inputs it then applies open loop:

    u_k = abar_k + K_P (p_tau(t_k) - p_k) + K_D (v_tau(t_k) - v_k),
    x_{k+1} = Ad x_k + Bd u_k,          t_k = t_s + k dt,  k = 0 .. N-1,

on the nominal double integrator ``LinearModel.double_integrator(drag)``
discretized with a zero-order hold at the controller step dt (``model.discretize``)
and no wind: the planner does not know the wind (design.md, choice 2). Each u_k is
held on ``[t_k, t_{k+1})``.

The paper's law has no feedforward term; without it the nominal lags the plan by
about ``|a_tau| / K_P`` (up to 13 cm on the square), and the reach tube would be
centred on that lagging path. We add a feedforward by default so the nominal
follows the plan to within the discretization error: ``abar_k = (v_tau(t_{k+1}) -
v_tau(t_k)) / dt``, the mean of a_tau over the step, which a zero-order hold can
apply exactly (a_tau(t_k) itself would lag by half a step of jerk). The resulting
gap ``|p_k - p_tau(t_k)|`` is measured in ``tests/test_online_simulation.py``;
``feedforward=False`` gives the paper's law.

Because the law is linear, ``x_{k+1} = (Ad - Bd K) x_k + Bd (K r_k + a_k)`` with
``K = [K_P I, K_D I]`` and ``r_k = [p_tau; v_tau](t_k)``, the whole sequence is one
product with a stacked operator cached per (Ad, Bd, gains, N); the inputs are then
the PD law evaluated on those states, so ``states[k+1] = Ad states[k] + Bd
inputs[k]`` holds to rounding (about 1e-15 m), which is how the reach tube
computes its centres.

No steps in the command. The vehicle's cascade turns any step in the commanded
acceleration into tracking error (analysis/results/cascade_error.md), so the
sequence has none beyond the ZOH's: the plan is C2 and ends at rest in
acceleration, and it starts at the acceleration being commanded. The mission
passes ``start_acceleration=seam_acceleration(plan_in_force, t_{s+1})``, the input
the plan in force applies on ``[t_{s+1} - dt, t_{s+1})`` (zero for the first plan,
from hover). Then, with the nominal starting on the plan (the PD term is 0 at
k = 0), ``u_0 = (v_tau(t_1) - v_tau(t_0)) / dt`` is within ``max_jerk dt / 2`` of it,
and consecutive inputs differ by at most ``max_jerk dt`` plus the PD term's share
of the nominal's discretization error (tests/test_online_simulation.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from drake_reach.linear_model import LinearModel, linear_response
from drake_reach.planning import (
    DEFAULT_ACCELERATION_LIMIT, DEFAULT_DETOUR_MARGIN, DEFAULT_JERK_LIMIT, PlannedTrajectory,
    plan_trajectory)
from drake_reach.validation import as_finite_array, as_positive

#: Default PD gains (K_P in 1/s^2, K_D in 1/s): a critically damped error
#: (natural frequency 2 rad/s), well inside the discrete stability region for the
#: project's steps (dt <= 0.1 s).
DEFAULT_GAINS = (4.0, 4.0)


@dataclass(frozen=True, eq=False)
class OpenLoopPlan:
    """The result of one online simulation: u(t_s : t_s + T) and what it tracks.

    Args:
        times: (N+1,) t_k = t_s + k dt.
        inputs: (N, 2) u_k, the acceleration held on [t_k, t_{k+1}).
        states: (N+1, 4) nominal [x, y, v_x, v_y];
            ``states[k+1] = Ad states[k] + Bd inputs[k]``.
        planned_positions: (N+1, 2) p_tau(t_k).
        planned_velocities: (N+1, 2) p_tau'(t_k).
        planned_accelerations: (N+1, 2) p_tau''(t_k).
        trajectory: the ``PlannedTrajectory`` p_tau.
        plan_acceleration_bound: a bound on |p_tau''| over all time.
        dt: the controller step, s.
        gains: (K_P, K_D), each a (2,) array (per axis).
        feedforward: whether u_k includes the feedforward abar_k.
    """

    times: np.ndarray
    inputs: np.ndarray
    states: np.ndarray
    planned_positions: np.ndarray
    planned_velocities: np.ndarray
    planned_accelerations: np.ndarray
    trajectory: PlannedTrajectory
    plan_acceleration_bound: float
    dt: float
    gains: tuple
    feedforward: bool

    @property
    def start_time(self) -> float:
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def horizon_steps(self) -> int:
        return len(self.inputs)

    @property
    def tracking_error(self) -> float:
        """max_k |p_k - p_tau(t_k)| of the nominal states, m."""
        return float(np.linalg.norm(self.states[:, :2] - self.planned_positions,
                                    axis=1).max())

    def step_index(self, t: float) -> int:
        """The k with t in [t_k, t_{k+1}) (times within 1e-9 dt of t_{k+1} count as
        t_{k+1}); N-1 for t >= t_N, so the last input is held after the horizon."""
        t = float(as_finite_array("t", t, shape=()))
        position = (t - self.times[0]) / self.dt
        if position < -1e-9:
            raise ValueError(
                f"t = {t:g} is before the plan's start time {self.times[0]:g}")
        return min(int(np.floor(position + 1e-9)), len(self.inputs) - 1)

    def input_at(self, t: float) -> np.ndarray:
        """u(t): the input held at time t (see ``step_index``)."""
        return self.inputs[self.step_index(t)].copy()


def seam_acceleration(plan_in_force, start_time: float) -> np.ndarray:
    """The ``start_acceleration`` of a replan that takes over at ``start_time``.

    It is the input being commanded just before the seam, ``u(t_{s+1} - dt)`` of
    the plan in force (its last input is held past its horizon), so the new plan's
    first input continues it without a step; (0, 0) for the first plan (hover).

    Args:
        plan_in_force: the ``OpenLoopPlan`` whose inputs are applied until
            ``start_time``, or None (the vehicle hovers).
        start_time: t_{s+1}, when the new plan's first input starts, s.
    """
    if plan_in_force is None:
        return np.zeros(2)
    if not isinstance(plan_in_force, OpenLoopPlan):
        raise ValueError(f"plan_in_force must be an OpenLoopPlan or None, got "
                         f"{plan_in_force!r}")
    start_time = float(as_finite_array("start_time", start_time, shape=()))
    return plan_in_force.input_at(start_time - plan_in_force.dt)


def gain_vectors(gains):
    try:
        return _cached_gain_vectors(tuple(float(g) for g in gains))
    except (TypeError, ValueError):
        pass  # per-axis arrays (unhashable) or a bad value: check in full
    try:
        proportional, derivative = gains
    except (TypeError, ValueError):
        raise ValueError(f"gains must be a pair (K_P, K_D), got {gains!r}") from None
    result = []
    for name, value in (("gains K_P", proportional), ("gains K_D", derivative)):
        vector = np.broadcast_to(as_finite_array(name, value), (2,)).astype(float)
        if np.any(vector <= 0):
            raise ValueError(f"{name} must be > 0, got {vector}")
        result.append(vector)
    return tuple(result)


@lru_cache(maxsize=16)
def _cached_gain_vectors(gains):
    if len(gains) != 2 or not all(np.isfinite(gains)) or min(gains) <= 0:
        raise ValueError
    return tuple(np.full(2, g) for g in gains)


@lru_cache(maxsize=64)
def _operator(ad_bytes, bd_bytes, gain_bytes, steps):
    """Stacked closed-loop operator: X = Phi x_0 + Gamma w, with w_k = K r_k + a_k.

    When Ad, Bd and the gains act on x and y alike (the double integrator) the
    operator is built for one axis, state [p, v], and applied to both axes as two
    columns, which is four times cheaper. Returns (K (2, 4), axis_wise, Phi, Gamma)
    with Phi (2(N+1), 2) and Gamma (2(N+1), N) per axis, or Phi (4(N+1), 4) and
    Gamma (4(N+1), 2N) for the full state.
    """
    Ad = np.frombuffer(ad_bytes).reshape(4, 4)
    Bd = np.frombuffer(bd_bytes).reshape(4, 2)
    proportional, derivative = np.frombuffer(gain_bytes).reshape(2, 2)
    K = np.hstack([np.diag(proportional), np.diag(derivative)])
    closed = Ad - Bd @ K
    x_axis, y_axis = [0, 2], [1, 3]
    axis_wise = (np.array_equal(closed[np.ix_(x_axis, x_axis)], closed[np.ix_(y_axis, y_axis)])
                 and not closed[np.ix_(x_axis, y_axis)].any()
                 and not closed[np.ix_(y_axis, x_axis)].any()
                 and np.array_equal(Bd[x_axis, 0], Bd[y_axis, 1])
                 and not Bd[x_axis, 1].any() and not Bd[y_axis, 0].any())
    if axis_wise:
        closed, Bd = closed[np.ix_(x_axis, x_axis)], Bd[x_axis, :1]
    n, m = Bd.shape
    powers = np.empty((steps + 1, n, n))
    powers[0] = np.eye(n)
    for k in range(steps):
        powers[k + 1] = closed @ powers[k]
    driven = powers[:steps] @ Bd          # M^i Bd, (N, n, m)
    gamma = np.zeros((steps + 1, n, steps, m))
    for k in range(1, steps + 1):
        # Row block k: sum_{j<k} M^{k-1-j} Bd w_j.
        gamma[k, :, :k, :] = driven[k - 1::-1].transpose(1, 0, 2)
    phi = powers.reshape(n * (steps + 1), n)
    gamma = gamma.reshape(n * (steps + 1), m * steps)
    for value in (K, phi, gamma):
        value.setflags(write=False)
    return K, axis_wise, phi, gamma


def simulate_tracking(trajectory: PlannedTrajectory, initial_state, *, start_time: float,
                      horizon_steps: int, dt: float, model: LinearModel | None = None,
                      gains=DEFAULT_GAINS, feedforward: bool = True,
                      attitude_frequency=None, lag_state=None) -> OpenLoopPlan:
    """Runs the PD online simulation of Sec. IV-B on the nominal model.

    Args:
        trajectory: the planned p_tau (``plan_trajectory``).
        initial_state: (4,) measured [x, y, v_x, v_y] at t_s.
        start_time: t_s, s.
        horizon_steps: N >= 1 steps (T = N dt).
        dt: the controller step > 0, s.
        model: the nominal ``LinearModel`` (4 states, 2 inputs); default the
            drag-free double integrator. Its wind input is not used.
        gains: (K_P, K_D), scalars or per-axis (2,) arrays, > 0.
        feedforward: include a_tau in the law (see the module docstring).
        attitude_frequency: omega_n in rad/s or an ``attitude_lag.LagModel``: with
            ``lag_state``, the simulated vehicle delivers its commands through
            that lag filter (the cascade's ``omega_n^2 / (s + omega_n)^2`` for a
            float), so the PD law corrects the lag's drift as it would the
            vehicle's; ``states`` are then the lagged model's (the tube's centers
            with the predicted lag).
        lag_state: the filter's state at t_s (``attitude_lag.filter_state``).
    """
    if not isinstance(trajectory, PlannedTrajectory):
        raise ValueError(f"trajectory must be a PlannedTrajectory, got {trajectory!r}")
    state = as_finite_array("initial_state", initial_state, shape=(4,))
    start_time = float(as_finite_array("start_time", start_time, shape=()))
    if isinstance(horizon_steps, bool) or int(horizon_steps) != horizon_steps or (
            horizon_steps < 1):
        raise ValueError(f"horizon_steps must be an integer >= 1, got {horizon_steps!r}")
    steps = int(horizon_steps)
    dt = as_positive("dt", dt)
    model = _double_integrator((0.0, 0.0)) if model is None else model
    if model.num_states != 4 or model.num_inputs != 2:
        raise ValueError(f"model must have 4 states and 2 inputs, got {model.num_states} "
                         f"and {model.num_inputs}")
    proportional, derivative = gain_vectors(gains)
    if attitude_frequency is None:
        Ad, Bd, _ = model.discretize(dt)
        K, axis_wise, phi, gamma = _operator(np.ascontiguousarray(Ad).tobytes(),
                                             np.ascontiguousarray(Bd).tobytes(),
                                             np.concatenate([proportional, derivative]).tobytes(),
                                             steps)
    else:
        K = np.hstack([np.diag(proportional), np.diag(derivative)])
    times = start_time + dt * np.arange(steps + 1)
    positions, velocities, accelerations = trajectory.evaluate(times)
    reference = np.hstack([positions, velocities])          # r_k, (N+1, 4)
    drive = reference[:steps] @ K.T                          # K r_k
    if feedforward:
        # The step-average of a_tau, (v_tau(t_{k+1}) - v_tau(t_k)) / dt: held over
        # the step it reproduces v_tau at the next sample exactly, where a_tau(t_k)
        # would lag it by half a step of jerk.
        drive = drive + np.diff(velocities, axis=0) / dt
    if attitude_frequency is not None:
        inputs, states = _lagged_tracking(state, drive, K, model, dt, attitude_frequency,
                                          lag_state)
    else:
        if axis_wise:
            # Columns are the axes; rows alternate p, v per step.
            columns = phi @ state.reshape(2, 2) + gamma @ drive
            states = columns.reshape(steps + 1, 2, 2).reshape(steps + 1, 4)
        else:
            states = (phi @ state + gamma @ drive.ravel()).reshape(steps + 1, 4)
        inputs = drive - states[:steps] @ K.T
    for value in (times, inputs, states, positions, velocities, accelerations):
        value.setflags(write=False)
    return OpenLoopPlan(
        times=times, inputs=inputs, states=states, planned_positions=positions,
        planned_velocities=velocities, planned_accelerations=accelerations,
        trajectory=trajectory, plan_acceleration_bound=trajectory.max_acceleration,
        dt=dt, gains=(proportional, derivative), feedforward=bool(feedforward))


def simulate_tracking_loop(trajectory: PlannedTrajectory, initial_state, *,
                           start_time: float, horizon_steps: int, dt: float,
                           model: LinearModel | None = None, gains=DEFAULT_GAINS,
                           feedforward: bool = True) -> OpenLoopPlan:
    """The same online simulation as ``simulate_tracking``, written as the plain
    per-step loop of the paper (Sec. IV-B) with per-sample Drake ``value(t)`` calls.

    The readable reference ``simulate_tracking`` (one stacked product) is tested
    against, and the baseline of ``analysis/bench_replan.py``; the two agree to
    rounding. No lag, no ``attitude_frequency``.
    """
    state = as_finite_array("initial_state", initial_state, shape=(4,))
    steps, dt = int(horizon_steps), as_positive("dt", dt)
    model = _double_integrator((0.0, 0.0)) if model is None else model
    proportional, derivative = gain_vectors(gains)
    Ad, Bd, _ = model.discretize(dt)
    position_of = trajectory.trajectory
    velocity_of = position_of.derivative(1)
    acceleration_of = position_of.derivative(2)
    times = start_time + dt * np.arange(steps + 1)
    positions = np.array([position_of.value(t).ravel() for t in times])
    velocities = np.array([velocity_of.value(t).ravel() for t in times])
    accelerations = np.array([acceleration_of.value(t).ravel() for t in times])
    states = np.empty((steps + 1, 4))
    inputs = np.empty((steps, 2))
    states[0] = state
    for k in range(steps):
        x = states[k]
        u = (proportional * (positions[k] - x[:2])
             + derivative * (velocities[k] - x[2:]))
        if feedforward:
            u = u + (velocities[k + 1] - velocities[k]) / dt
        inputs[k] = u
        states[k + 1] = Ad @ x + Bd @ u
    return OpenLoopPlan(
        times=times, inputs=inputs, states=states, planned_positions=positions,
        planned_velocities=velocities, planned_accelerations=accelerations,
        trajectory=trajectory, plan_acceleration_bound=trajectory.max_acceleration,
        dt=dt, gains=(proportional, derivative), feedforward=bool(feedforward))


def _lagged_tracking(state, drive, K, model, dt, attitude_frequency, lag_state):
    """(inputs, states) of the PD law u_k = drive_k - K x_k on the model with the
    cascade's lag filter in front of it (``attitude_lag.lagged_discretization``),
    from ``state`` and the filter's ``lag_state``: the closed loop
    ``z_{k+1} = (Ad - Bd [K 0]) z_k + Bd drive_k`` (``linear_response``)."""
    from drake_reach.attitude_lag import lagged_discretization

    lag_state = as_finite_array("lag_state", lag_state, ndim=1)
    Ad, Bd = lagged_discretization(model, dt, attitude_frequency)
    feedback = np.zeros((K.shape[0], Ad.shape[0]))
    feedback[:, :4] = K
    states = linear_response(Ad - Bd @ feedback, Bd, np.concatenate([state, lag_state]),
                             drive, rows=4)
    return drive - states[:-1] @ K.T, states


@lru_cache(maxsize=32)
def _double_integrator(drag: tuple) -> LinearModel:
    return LinearModel.double_integrator(drag)


def replan(state, goals, obstacles=None, *, start_time: float, horizon_steps: int,
           dt: float, max_speed: float, clearance: float, vehicle_radius: float = 0.0,
           drag=(0.0, 0.0), gains=DEFAULT_GAINS, feedforward: bool = True,
           detour_margin: float = DEFAULT_DETOUR_MARGIN,
           acceleration_limit: float = DEFAULT_ACCELERATION_LIMIT,
           jerk_limit: float = DEFAULT_JERK_LIMIT, previous=None,
           start_acceleration=None, ladder=None, attitude_frequency=None,
           lag_state=None, model: LinearModel | None = None) -> OpenLoopPlan:
    """One replan (Algorithm 1, lines 13-14): plan_trajectory + simulate_tracking.

    Args:
        state: (4,) measured [x, y, v_x, v_y] at t_s.
        goals: (m, 2) remaining goals in order (see ``planning.remaining_goals``).
        obstacles: (n, 3) discs, (n, 2) points, or None.
        start_time: t_s, s.
        horizon_steps: N (T = N dt).
        dt: controller step, s.
        max_speed: v_max, m/s.
        clearance: margin beyond radius + vehicle_radius, m.
        vehicle_radius: m.
        drag: (k_x, k_y) of the nominal model (no effect on Ad, Bd: it enters only
            through the wind, which the planner does not know).
        gains: (K_P, K_D).
        feedforward: see ``simulate_tracking``.
        detour_margin, acceleration_limit, jerk_limit: see ``plan_trajectory``.
        previous: the plan in force (``OpenLoopPlan`` or ``PlannedTrajectory``) to
            continue, or None; see ``plan_trajectory``.
        start_acceleration: None or (2,) p_tau''(t_s), m/s^2; see
            ``plan_trajectory``. Pass ``seam_acceleration(previous, start_time)``
            (zeros from hover) so the input sequence has no step at the seam.
        ladder: the fallback rungs to walk (``planning.PlanAttempt``s), None for
            ``planning.FULL_CLEARANCE_LADDER``; see ``plan_trajectory``. The plan's
            ``trajectory.attempt`` says which rung produced it.
        attitude_frequency, lag_state: see ``simulate_tracking``.
        model: the planning model of the online simulation (eq. 3, e.g. with
            velocity damping), or None for the double integrator with ``drag``.
    """
    state = as_finite_array("state", state, shape=(4,))
    drag = tuple(float(k) for k in as_finite_array("drag", drag, shape=(2,)))
    trajectory = plan_trajectory(
        state[:2], state[2:], goals, obstacles, max_speed=max_speed,
        clearance=clearance, vehicle_radius=vehicle_radius, start_time=start_time,
        detour_margin=detour_margin, acceleration_limit=acceleration_limit,
        jerk_limit=jerk_limit, previous=previous, start_acceleration=start_acceleration,
        ladder=ladder)
    return simulate_tracking(trajectory, state, start_time=start_time,
                             horizon_steps=horizon_steps, dt=dt,
                             model=_double_integrator(drag) if model is None else model,
                             gains=gains,
                             feedforward=feedforward,
                             attitude_frequency=attitude_frequency, lag_state=lag_state)
