"""The PID cascade flown alone, for its characterization: plant + cascade under
zero-order-hold acceleration commands (+ wind), open loop in x-y.

``square_manoeuvre_commands`` (the reference manoeuvre on which the cascade's
tracking error is measured), ``build_cascade_diagram`` and ``fly_commands``
(returning a ``CascadeFlight`` whose ``acceleration_errors`` is e(t) = a_xy_true -
u - k o w): how a command sequence is flown by the vehicle alone, for its
characterization (``analysis/cascade_error.py``, the benchmarks,
``diagrams/cascade_step.py``, the cascade tests) and for excitation flights. The
mission flies the cascade inside ``drake_reach.mission``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_reach.cascade import CascadeGains, PidCascade
from drake_reach.quadrotor import QuadrotorParameters, QuadrotorPlant
from drake_reach.validation import as_finite_array, as_positive


def square_path(side: float = 2.0, *, smooth_ends: bool = True):
    """The square as a Drake cubic spline in unit time per side (0 <= s <= 4).

    ``PiecewisePolynomial.CubicWithContinuousSecondDerivatives`` through the corners
    (0,0), (side,0), (side,side), (0,side), (0,0) at s = 0, 1, 2, 3, 4, at rest at
    both ends, with knots at the middles of the sides too (s = 0.5, 1.5, ...). A
    clamped cubic spline starts and ends with a nonzero acceleration (a step from
    hover); with ``smooth_ends`` the knots at s = 0.5 and 3.5 are moved off the
    first and last sides, by solving the 4x4 linear system the end accelerations
    are in those knots, so that the acceleration is also zero at both ends.
    """
    from pydrake.trajectories import PiecewisePolynomial

    corners = side * np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float).T
    rest = np.zeros((2, 1))
    # Knots at the corners and at the middle of each side keep the path near the
    # sides; the midpoints of the first and last sides are the free knots.
    breaks = np.arange(0.0, 4.01, 0.5)
    middles = 0.5 * (corners[:, :4] + corners[:, 1:])

    def spline(extra):
        samples = np.column_stack([corners[:, 0], extra[:2], corners[:, 1], middles[:, 1],
                                   corners[:, 2], middles[:, 2], corners[:, 3], extra[2:],
                                   corners[:, 4]])
        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            breaks, samples, rest, rest)

    def end_accelerations(extra):
        acceleration = spline(extra).derivative(2)
        return np.concatenate([acceleration.value(0.0).ravel(),
                               acceleration.value(4.0).ravel()])

    guess = np.concatenate([middles[:, 0], middles[:, 3]])
    if not smooth_ends:
        return spline(guess)
    # The end accelerations are affine in the extra knots: solve for zero.
    base = end_accelerations(guess)
    jacobian = np.column_stack([end_accelerations(guess + unit) - base
                                for unit in np.eye(4)])
    return spline(guess - np.linalg.solve(jacobian, base))


def square_manoeuvre_commands(dt: float = 1.0 / 40.0, *, side: float = 2.0,
                              max_speed: float = 0.75, hold: float = 1.0,
                              smooth_ends: bool = True, jump_size: float = 0.0,
                              jump_interval=(0.5, 2.5), seed: int = 0) -> np.ndarray:
    """Acceleration commands u_k of the square manoeuvre, ZOH-sampled at ``dt``.

    The reference manoeuvre on which N_a is measured (``analysis/cascade_error.py``):
    ``square_path`` (from (0,0) round the square of side ``side`` back to (0,0),
    at rest at both ends) with equal side times scaled so that the peak speed is
    ``max_speed``; then ``hold`` seconds of zero command. ``u_k`` is the path's
    acceleration at ``k dt``.

    With ``jump_size > 0`` a piecewise-constant offset of magnitude
    ``jump_size / 2`` is added from a first random time on; its direction flips
    (rotated by a random angle in [-pi/4, pi/4]) at random steps
    ``jump_interval`` seconds apart: command steps between ``0.92 jump_size`` and
    ``jump_size``, like the difference between an old plan's acceleration and a
    new plan's first one at a replan.

    Args:
        dt: the controller step in s.
        side: the square's side in m.
        max_speed: the path's peak speed in m/s.
        hold: seconds of zero command after the path.
        smooth_ends: zero acceleration at both ends (else the clamped spline's
            take-off and stop steps).
        jump_size: the largest command step added, in m/s^2 (0: none).
        jump_interval: (shortest, longest) time between jumps in s.
        seed: for the jump times and directions.

    Returns:
        (N, 2) commands in m/s^2.
    """
    dt = as_positive("dt", dt)
    side = as_positive("side", side)
    max_speed = as_positive("max_speed", max_speed)
    hold = as_positive("hold", hold, allow_zero=True)
    jump_size = as_positive("jump_size", jump_size, allow_zero=True)
    unit = square_path(side, smooth_ends=smooth_ends)
    velocity = unit.derivative(1)
    peak = max(np.linalg.norm(velocity.value(t)) for t in np.linspace(0, 4, 4001))
    scale = peak / max_speed  # seconds per unit of the path parameter
    acceleration = unit.derivative(2)
    steps = int(np.ceil(4.0 * scale / dt))
    times = np.arange(steps) * dt
    commands = np.array([acceleration.value(min(t / scale, 4.0)).ravel() / scale**2
                         for t in times])
    commands = np.vstack([commands, np.zeros((int(round(hold / dt)), 2))])
    if jump_size > 0:
        shortest, longest = (as_positive("jump_interval", value) for value in jump_interval)
        rng = np.random.default_rng(seed)
        offset = np.zeros((len(commands), 2))
        angle = rng.uniform(0.0, 2.0 * np.pi)
        step = int(round(rng.uniform(shortest, longest) / dt))
        while step < len(commands):
            offset[step:] = 0.5 * jump_size * np.array([np.cos(angle), np.sin(angle)])
            angle += np.pi + rng.uniform(-np.pi / 4, np.pi / 4)
            step += max(1, int(round(rng.uniform(shortest, longest) / dt)))
        commands = commands + offset
    return commands


@dataclass(frozen=True, eq=False)
class CascadeFlight:
    """Logs of ``fly_commands``: plant + cascade under ZOH acceleration commands.

    Dense logs (every ``log_period``; at a command step time they hold the value
    just before the step):

    Args:
        times: (n,) s.
        states: (n, 12) q of eq. 2.
        commands: (n, 2) the held command u(t).
        rotor_speeds_squared: (n, 4) the cascade's (clipped) omega^2.
        rotor_saturation: (n, 4) the cascade's ``rotor_saturation`` port.
        wind: (n, 2).
        step_times: (N,) the command step times ``k dt``.
        step_states: (N, 12) q at ``k dt``.
        step_commands: (N, 2) u_k, applied on ``[k dt, (k+1) dt)``.
        step_accelerations: (N, 2) the true ``dv_xy/dt - k o w`` at ``k dt``.
        parameters, drag, dt: as flown.
        wall_time: seconds of ``AdvanceTo``; steps, derivative_evaluations: integrator
            statistics.
    """

    times: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    rotor_speeds_squared: np.ndarray
    rotor_saturation: np.ndarray
    wind: np.ndarray
    step_times: np.ndarray
    step_states: np.ndarray
    step_commands: np.ndarray
    step_accelerations: np.ndarray
    parameters: QuadrotorParameters
    drag: tuple
    dt: float
    wall_time: float
    steps: int
    derivative_evaluations: int

    def accelerations(self) -> np.ndarray:
        """(n, 2) the delivered horizontal acceleration ``dv_xy/dt - k o w``."""
        return thrust_acceleration(self.states, self.rotor_speeds_squared, self.parameters)

    def acceleration_errors(self) -> np.ndarray:
        """e(t) = a_xy_true - u - k o w at the dense log times, (n, 2)."""
        return self.accelerations() - self.commands

    def step_errors(self) -> np.ndarray:
        """e just after each command step, ``a_xy_true(k dt) - u_k``, (N, 2).

        Exact because the delivered horizontal acceleration ``F/m R e_3`` depends on
        the state and the collective thrust, and the cascade's F does not depend on
        a_des: it is continuous across a command step while u jumps.
        """
        return self.step_accelerations - self.step_commands


def thrust_acceleration(states, rotor_speeds_squared, parameters: QuadrotorParameters):
    """The horizontal acceleration ``(F/m) (R e_3)_xy`` of eq. 2 (without wind drag),
    for (n, 12) states and (n, 4) omega^2, as (n, 2)."""
    states = np.atleast_2d(states)
    thrust = np.atleast_2d(rotor_speeds_squared).sum(axis=1) * parameters.thrust_coefficient
    phi, theta, psi = states[:, 3], states[:, 4], states[:, 5]
    body_z = np.stack([np.cos(phi) * np.cos(psi) * np.sin(theta) + np.sin(phi) * np.sin(psi),
                       np.cos(phi) * np.sin(theta) * np.sin(psi) - np.cos(psi) * np.sin(phi)],
                      axis=1)
    return body_z * (thrust / parameters.mass)[:, None]


def build_cascade_diagram(commands, dt: float, *, parameters: QuadrotorParameters | None = None,
                          altitude: float = 1.0, gains: CascadeGains | None = None,
                          drag=(0.0, 0.0), wind_source=None, log_period: float | None = None):
    """Plant + cascade + ZOH acceleration commands (+ a wind source), as a Diagram.

    ``commands[k]`` is held on ``[k dt, (k+1) dt)`` by a ``ZeroOrderHold`` that
    samples a ``TrajectorySource``; the source's breaks sit half a step before the
    sample times so each sample reads u_k robustly. Zero after the last command.

    Args:
        commands: (N, 2) u_k in m/s^2.
        dt: the step in s.
        parameters, altitude, gains: of the plant and cascade.
        drag: (k_x, k_y) of the plant.
        wind_source: a system with a 2-vector output (e.g. ``WindSource``), or None
            for no wind; it is added to the Diagram, so pass a fresh one per call.
        log_period: the dense loggers' period, or None for no dense logs.

    Returns:
        (diagram, parts) with parts a dict of the subsystems and loggers by name.
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (ConstantVectorSource, LogVectorOutput,
                                            TrajectorySource, ZeroOrderHold)
    from pydrake.trajectories import PiecewisePolynomial

    commands = as_finite_array("commands", commands, shape=(-1, 2))
    dt = as_positive("dt", dt)
    parameters = QuadrotorParameters.hummingbird() if parameters is None else parameters
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant(parameters, drag))
    cascade = PidCascade.AddToBuilder(builder=builder, plant=plant, altitude=altitude,
                                      gains=gains)
    breaks = np.concatenate([[0.0], (np.arange(1, len(commands) + 1) - 0.5) * dt,
                             [(len(commands) + 1) * dt]])
    samples = np.vstack([commands, np.zeros((2, 2))]).T
    source = builder.AddNamedSystem("command_samples", TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold(breaks, samples)))
    hold = builder.AddNamedSystem("command_hold", ZeroOrderHold(dt, 2))
    builder.Connect(source.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), cascade.GetInputPort("acceleration_command"))
    if wind_source is None:
        wind_source = builder.AddNamedSystem("no_wind", ConstantVectorSource(np.zeros(2)))
    else:
        builder.AddSystem(wind_source)
    builder.Connect(wind_source.get_output_port(), plant.GetInputPort("wind"))
    parts = {"plant": plant, "cascade": cascade, "command_hold": hold,
             "wind": wind_source}
    ports = {"state": plant.GetOutputPort("state"), "command": hold.get_output_port(),
             "rotor_speeds_squared": cascade.GetOutputPort("rotor_speeds_squared"),
             "rotor_saturation": cascade.GetOutputPort("rotor_saturation"),
             "wind": wind_source.get_output_port()}
    if log_period is not None:
        for name, port in ports.items():
            parts[f"log_{name}"] = LogVectorOutput(port, builder, log_period)
    for name in ("state", "rotor_speeds_squared"):
        parts[f"step_log_{name}"] = LogVectorOutput(ports[name], builder, dt)
    diagram = builder.Build()
    diagram.set_name("cascade_flight")
    return diagram, parts


def fly_commands(commands, dt: float = 1.0 / 40.0, *,
                 parameters: QuadrotorParameters | None = None, altitude: float = 1.0,
                 gains: CascadeGains | None = None, drag=(0.0, 0.0), wind_source=None,
                 initial_state=None, integrator: str = "runge_kutta3",
                 accuracy: float = 1e-4, log_period: float | None = 1.0 / 1024.0
                 ) -> CascadeFlight:
    """Flies plant + cascade open loop in x-y under ZOH acceleration commands.

    Args:
        commands: (N, 2) u_k in m/s^2, held on ``[k dt, (k+1) dt)``; the flight
            lasts ``N dt``.
        dt: the step in s.
        parameters, altitude, gains, drag, wind_source: see
            ``build_cascade_diagram``.
        initial_state: q at t = 0 (default: hover at (0, 0, altitude)).
        integrator: a ``SimulatorConfig.integration_scheme``.
        accuracy: the integrator's target accuracy (error-controlled).
        log_period: the dense logs' period (None: only the step logs).
    """
    import time as _time

    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

    parameters = QuadrotorParameters.hummingbird() if parameters is None else parameters
    commands = as_finite_array("commands", commands, shape=(-1, 2))
    diagram, parts = build_cascade_diagram(
        commands, dt, parameters=parameters, altitude=altitude, gains=gains, drag=drag,
        wind_source=wind_source, log_period=log_period)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(
        integration_scheme=integrator, accuracy=as_positive("accuracy", accuracy),
        max_step_size=dt), simulator)
    context = simulator.get_mutable_context()
    plant = parts["plant"]
    state = (np.array([0.0, 0.0, altitude] + [0.0] * 9) if initial_state is None
             else initial_state)
    plant.SetState(plant.GetMyContextFromRoot(context), state)
    simulator.Initialize()
    start = _time.perf_counter()
    simulator.AdvanceTo(len(commands) * dt)
    wall_time = _time.perf_counter() - start
    integrator_object = simulator.get_integrator()

    def data(name):
        log = parts[name].FindLog(context)
        return log.sample_times(), log.data().T

    step_times, step_states = data("step_log_state")
    _, step_rotors = data("step_log_rotor_speeds_squared")
    count = min(len(commands), len(step_times))
    if not np.allclose(step_times[:count], np.arange(count) * dt, rtol=0, atol=1e-9):
        raise RuntimeError("the step logger did not sample at the command step times")
    if log_period is not None:
        times, states = data("log_state")
        dense = {name: data(f"log_{name}")[1] for name in
                 ("command", "rotor_speeds_squared", "rotor_saturation", "wind")}
    else:
        times, states = step_times, step_states
        dense = {"command": np.vstack([[0.0, 0.0], commands[:len(times) - 1]]),
                 "rotor_speeds_squared": step_rotors,
                 "rotor_saturation": np.full((len(times), 4), np.nan),
                 "wind": np.full((len(times), 2), np.nan)}
    return CascadeFlight(
        times=times, states=states, commands=dense["command"],
        rotor_speeds_squared=dense["rotor_speeds_squared"],
        rotor_saturation=dense["rotor_saturation"], wind=dense["wind"],
        step_times=step_times[:count], step_states=step_states[:count],
        step_commands=commands[:count],
        step_accelerations=thrust_acceleration(step_states[:count], step_rotors[:count],
                                               parameters),
        parameters=parameters, drag=tuple(drag), dt=dt, wall_time=wall_time,
        steps=integrator_object.get_num_steps_taken(),
        derivative_evaluations=integrator_object.get_num_derivative_evaluations())
