"""Helpers the tests share (a plain module: pytest puts tests/ on sys.path): exact
flights of linear models under bounded signals, reach-tube workloads, and the
smallest valid scenario TOML. Tests import these, never each other."""

import math

import numpy as np

from drake_reach.cascade import CascadeGains
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel, expm
from drake_reach.reach_tube import reach_tube

DT = 1.0 / 40.0
#: omega_n of the cascade's roll/pitch loops and the model the lag tests fly.
OMEGA = CascadeGains().attitude_frequency
LAG_MODEL = LinearModel.double_integrator((0.0, 0.0))


# ----- the smallest valid scenario ----------------------------------------------------

MINIMAL = """
[mission]
start = [0.0, 0.0]
goals = [[2.0, 0.0]]
altitude = 1.0
max_speed = 1.0
goal_tolerance = 0.05

[[obstacles]]
position = [1.0, 1.0]
radius = 0.1

[uncertainty]
sensor = 1e-4
input = 0.0025
wind = [0.01, 0.01]

[schedule]
horizon = 2.0
reach_sets = 20
deviation = 0.25
"""


# ----- exact flights of the continuous model (test_reach_tube, test_scheduling) ---------

def transition(model, tau):
    return expm(model.A * tau)


def simulate(model, initial_states, inputs, dt, substeps, input_noise, wind):
    """Exact states on the sub-grid of ``substeps`` per step for signals that are
    constant on each sub-interval (exact ZOH of the sub-interval, so the states at
    every sub-grid time are those of the continuous system).

    input_noise, wind: (M, N * substeps, 2). Returns (M, N * substeps + 1, 4).
    """
    Ad, Bd, Gd = model.discretize(dt / substeps)
    count, total = input_noise.shape[0], inputs.shape[0] * substeps
    states = np.empty((count, total + 1, model.num_states))
    states[:, 0] = initial_states
    x = initial_states
    for j in range(total):
        x = x @ Ad.T + (inputs[j // substeps] + input_noise[:, j]) @ Bd.T + wind[:, j] @ Gd.T
        states[:, j + 1] = x
    return states


def signal_classes(rng, model, initial, inputs, dt, substeps, input_shape, disturbance,
                   per_class, adversarial_directions=None, adversarial_steps=None):
    """x0, eta(t) and d(t) for the Monte Carlo classes of issue 2, section 7.

    The adversarial class maximizes l^T p(t_K) for random (or the given) position
    directions l and steps K."""
    steps = inputs.shape[0]
    total = steps * substeps
    U = Ellipsoid(np.zeros(2), input_shape)
    x0s, etas, winds, labels = [], [], [], []

    def add(label, x0, eta, d):
        x0s.append(x0)
        etas.append(eta)
        winds.append(d)
        labels.extend([label] * x0.shape[0])

    m = per_class
    # 1. Uniform, constant per step.
    eta = np.repeat(U.sample(m * steps, rng).reshape(m, steps, 2), substeps, axis=1)
    d = np.repeat(disturbance.sample(m * steps, rng).reshape(m, steps, 2), substeps, axis=1)
    add("constant", initial.sample(m, rng), eta, d)
    # 2. Uniform, switching within steps (a fresh value on every sub-interval).
    add("switching", initial.sample(m, rng), U.sample(m * total, rng).reshape(m, total, 2),
        disturbance.sample(m * total, rng).reshape(m, total, 2))
    # 3. Bang-bang: boundary points, sign flips at random sub-intervals.
    signs = np.where(rng.random((m, total, 1)) < 0.5, -1.0, 1.0)
    eta = signs * U.sample(m, rng, boundary=True)[:, None, :]
    d = disturbance.center + signs[:, ::-1] * (
        disturbance.sample(m, rng, boundary=True) - disturbance.center)[:, None, :]
    add("bang-bang", initial.sample(m, rng, boundary=True), eta, d)
    # 4. Adversarial: x0, eta and d maximizing l^T x(t_K) for a random position
    # direction l and step K (support directions), evaluated at sub-interval
    # midpoints; after t_K, random boundary points.
    h = dt / substeps
    to_go = [transition(model, (i + 0.5) * h) for i in range(total)]  # Phi((i + 1/2) h)
    targets = rng.integers(1, steps + 1, size=m)
    angles = rng.uniform(0.0, 2.0 * np.pi, size=m)
    L = np.stack([np.cos(angles), np.sin(angles), 0 * angles, 0 * angles], axis=1)
    if adversarial_directions is not None:
        L[:, :2] = adversarial_directions
        targets = np.asarray(adversarial_steps)
    x0 = np.empty((m, 4))
    eta = np.repeat(U.sample(m, rng, boundary=True)[:, None, :], total, axis=1)
    d = disturbance.center + np.repeat(
        (disturbance.sample(m, rng, boundary=True) - disturbance.center)[:, None, :], total,
        axis=1)
    for row in range(m):
        target = int(targets[row]) * substeps  # sub-grid index of t_K
        pulled = transition(model, target * h).T @ L[row]
        x0[row] = initial.center + initial.shape @ pulled / math.sqrt(
            pulled @ initial.shape @ pulled)
        for j in range(target):
            costate = to_go[target - 1 - j].T @ L[row]  # Phi(t_K - s_j)^T l
            b, g = model.B.T @ costate, model.G.T @ costate
            eta[row, j] = input_shape @ b / math.sqrt(b @ input_shape @ b)
            d[row, j] = disturbance.center + disturbance.shape @ g / math.sqrt(
                g @ disturbance.shape @ g)
    add("adversarial", x0, eta, d)
    return (np.concatenate(x0s), np.concatenate(etas), np.concatenate(winds),
            np.array(labels))


# ----- reach-tube workloads (test_scheduling, test_moving_obstacles) --------------------

def translating_disc(speed=1.0, position_radius=0.1, velocity_spread=0.0, steps=200,
                     start_time=0.0):
    """A tube whose position set is a disc of radius sqrt(r0^2 + sigma^2 t^2) moving at
    ``speed`` along x (no input noise, no wind, zero input: delta_k = 0)."""
    model = LinearModel.double_integrator(drag=(0.0, 0.0))
    initial = Ellipsoid([0.0, 0.0, speed, 0.0], np.diag(
        [position_radius**2, position_radius**2, velocity_spread**2, velocity_spread**2]))
    tube = reach_tube(model, initial, np.zeros((steps, 2)), DT, 0.0, start_time=start_time)
    assert np.all(tube.interpolation_error == 0.0)
    return tube


def random_workload(rng, steps=120):
    model = LinearModel.double_integrator(drag=(0.1, 0.2))
    times = DT * np.arange(steps)
    inputs = np.stack([np.sin(rng.uniform(0.5, 2) * times), np.cos(rng.uniform(0.5, 2) * times)],
                      axis=1) * rng.uniform(0.2, 1.5)
    factor = rng.standard_normal((4, 4)) * 0.02
    initial = Ellipsoid([0.0, 0.0, 1.0, 0.2], factor @ factor.T + 1e-6 * np.eye(4))
    noise = rng.standard_normal((2, 2)) * 0.08
    disturbance = Ellipsoid([0.05, 0.0], np.diag([0.03, 0.06])**2)
    tube = reach_tube(model, initial, inputs, DT, noise @ noise.T, disturbance, method="trace")
    plan = tube.centers[:, :2] + 0.05 * rng.standard_normal(2) * np.sin(np.arange(steps + 1) / 9)[
        :, None]
    near = tube.centers[rng.integers(0, steps + 1, 12), :2] + rng.normal(0, 0.4, (12, 2))
    obstacles = np.column_stack([near, rng.uniform(0.0, 0.15, 12)])
    return tube, plan, obstacles, float(rng.uniform(0.08, 0.4)), 0.05


def sampled_workload(steps):
    """(model, inputs, initial set, U, wind set, tube) of the sampled-trajectory
    Lemma 1 tests: a curving plan of ``steps`` steps with eta_u and wind."""
    model = LinearModel.double_integrator(drag=(0.1, 0.1))
    times = DT * np.arange(steps)
    inputs = np.stack([0.3 * np.cos(times), 0.6 * np.sin(0.8 * times)], axis=1)
    initial = Ellipsoid([0.0, 0.0, 1.0, 0.0], 0.02**2)
    input_shape = 0.15**2 * np.eye(2)
    disturbance = Ellipsoid([0.0, 0.0], 0.08**2 * np.eye(2))
    tube = reach_tube(model, initial, inputs, DT, input_shape, disturbance)
    return model, inputs, initial, input_shape, disturbance, tube


# ----- the lagged model flown exactly (test_attitude_lag, test_measured_set) ------------

def jerky_commands(seed, count=400, jerk=1.5, step=(0.05, -0.03)):
    """A jerk-limited random ramp with one command step (what a replan seam can be)."""
    rng = np.random.default_rng(seed)
    jerks = np.repeat(rng.uniform(-jerk, jerk, size=(count // 20, 2)), 20, axis=0)
    commands = np.cumsum(jerks * DT, axis=0)
    commands[count // 3:] += step
    return commands


def lagged_flight_matrices(model, omega: float, h: float):
    """(Ad, Bd): the exact zero-order hold over ``h`` of z = [p; v; y; y'] (y: the
    delivered linear acceleration, behind the lag filter omega^2 / (s + omega)^2)
    with inputs [command (through the filter), eta_u, wind]."""
    n, m = 4, 2
    size = n + 2 * m
    A = np.zeros((size, size))
    A[:n, :n] = model.A
    A[:n, n:n + m] = model.B
    A[n:n + m, n + m:] = np.eye(m)
    A[n + m:, n:n + m] = -omega**2 * np.eye(m)
    A[n + m:, n + m:] = -2 * omega * np.eye(m)
    inputs = np.zeros((size, 3 * m))
    inputs[n + m:, :m] = omega**2 * np.eye(m)     # the command, through the filter
    inputs[:n, m:2 * m] = model.B                 # eta_u, on the delivered acceleration
    inputs[:n, 2 * m:] = model.G                  # the wind
    augmented = np.zeros((size + 3 * m,) * 2)
    augmented[:size, :size] = A * h
    augmented[:size, size:] = inputs * h
    exponential = expm(augmented)
    return exponential[:size, :size], exponential[:size, size:]


def lagged_flight(commands, history, x0, noise, wind, substeps, *, model=None,
                  omega=OMEGA, dt=DT):
    """The linear lagged model (``model``, default ``LAG_MODEL``, behind the lag
    filter omega_n^2 / (s + omega_n)^2) flown exactly with eta_u and d constant on
    each of ``substeps`` pieces of a step of ``dt`` (so they switch inside steps)."""
    model = LAG_MODEL if model is None else model
    n, m = 4, 2
    size = n + 2 * m
    Ad, Bd = lagged_flight_matrices(model, omega, dt / substeps)
    z = np.zeros(size)
    if len(history) >= 40:
        z[n:n + m] = history[0]
    for command in history:
        for _ in range(substeps):
            z = Ad @ z + Bd @ np.concatenate([command, np.zeros(2 * m)])
    z[:n] = x0
    samples, between = [z[:n].copy()], []
    for k, command in enumerate(commands):
        for i in range(substeps):
            z = Ad @ z + Bd @ np.concatenate([command, noise[k, i], wind[k, i]])
            if i < substeps - 1:
                between.append((k + (i + 1) / substeps, z[:2].copy()))
        samples.append(z[:n].copy())
    return np.array(samples), between


def boundary(rng, radius, shape):
    directions = rng.normal(size=shape)
    return radius * directions / np.linalg.norm(directions, axis=-1, keepdims=True)
