"""The PID cascade of Fig. 2 (Sec. III-C) that flies the eq. 2 quadrotor from the
acceleration commands of the eq. 3 model.

    a_des (x-y) --+                                    +--> [F; M] --> inverse mixer
                  |--> thrust vector --> phi_d, theta_d --> attitude PD --> M    |
    z, v_z --> altitude PID --> delta F -------------------> F                   v
                                                                     saturation --> omega^2

The cascade holds the scenario altitude z and psi = 0 with the on-board state; it
does *not* feed back horizontal position or velocity: between checks the vehicle
flies open loop in x-y (Sec. III-C), and whatever the cascade fails to deliver of
``a_des`` is the actuator noise eta_u in eps(0, N_a) of eq. 3 (measured in
``analysis/cascade_error.py``).

Gains come from the linearization of eq. 2 at hover (``cascade_pid_gains``): each
inner channel is the double integrator ``y'' = b u`` with ``b`` read off the
``Linearize`` input matrix (``b = 1/m`` for thrust to v_z', ``1/I_xx`` for M_x to
omega_x' and so on), and its PID gains place the closed-loop poles of that channel
at ``-omega_n`` (PD: ``s^2 + 2 zeta omega_n s + omega_n^2``; PID:
``(s + omega_n)^3``).

The module also flies the cascade for its characterization: ``square_manoeuvre_commands``
(the reference manoeuvre), ``build_cascade_diagram`` and ``fly_commands`` (plant +
cascade + ZOH commands + wind, returning a ``CascadeFlight`` whose
``acceleration_errors`` is e(t) = a_xy_true - u - k o w).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_reach._lazy import lazy_attributes
from drake_reach.quadrotor import GRAVITY, QuadrotorParameters, resolve_parameters
from drake_reach.validation import as_finite_array, as_positive

#: Smallest cos(phi) cos(theta) the thrust law divides by, and smallest vertical
#: component of the desired specific thrust (as a fraction of g): keeps the
#: nonlinear maps finite far from hover; never active at the square's tilts
#: (below 0.1 rad).
_MIN_TILT_COSINE = 0.5
_MIN_VERTICAL_FRACTION = 0.2


@dataclass(frozen=True)
class CascadeGains:
    """Closed-loop pole locations of the cascade's inner loops (linearized at hover).

    Args:
        attitude_frequency: omega_n of the roll and pitch PD loops in rad/s.
        attitude_damping: zeta of the roll and pitch loops (1: critically damped,
            so the delivered acceleration approaches a step of a_des without
            overshoot).
        yaw_frequency: omega_n of the yaw PD loop in rad/s.
        yaw_damping: zeta of the yaw loop.
        altitude_frequency: the altitude PID places a triple pole at
            -altitude_frequency (rad/s).
    """

    attitude_frequency: float = 20.0
    attitude_damping: float = 1.0
    yaw_frequency: float = 10.0
    yaw_damping: float = 1.0
    altitude_frequency: float = 4.0

    def __post_init__(self):
        for name in ("attitude_frequency", "attitude_damping", "yaw_frequency",
                     "yaw_damping", "altitude_frequency"):
            object.__setattr__(self, name, as_positive(name, getattr(self, name)))


def lag_error_bound(commands, dt: float, attitude_frequency: float) -> np.ndarray:
    """The cascade's tracking error bound for ZOH acceleration commands.

    With critically damped roll/pitch loops at omega_n (``CascadeGains``), a step
    of size ``|Delta u|`` in a_des leaves an acceleration error that decays like
    ``g(t) = (1 + omega_n t) e^{-omega_n t}`` (analysis/cascade_error.md: the
    nonlinear vehicle never exceeds this linear prediction by more than 1.2e-6
    m/s^2). ``g`` decreases, so for commands held on ``[k dt, (k+1) dt)`` the bound
    ``sup_t |e(t)| <= max_k sum_{j <= k} g((k - j) dt) |u_j - u_{j-1}|`` is
    attained just after a tick. This is the part of eta_u (eq. 3) that the
    cascade's lag contributes; see docs/vehicle.md.

    Args:
        commands: (K, 2) the commands u_0 .. u_{K-1}, the first at rest from a
            hover (or long enough of the history that earlier steps have decayed:
            g(1 s) < 1e-7 at omega_n = 20 rad/s).
        dt: the hold step in s.
        attitude_frequency: omega_n of the roll/pitch loops in rad/s.

    Returns:
        (K,) the bound on |e| over each hold step.
    """
    commands = as_finite_array("commands", commands, shape=(-1, 2))
    dt = as_positive("dt", dt)
    omega = as_positive("attitude_frequency", attitude_frequency)
    steps = np.linalg.norm(np.diff(commands, axis=0, prepend=commands[:1] * 0.0), axis=1)
    lags = np.arange(len(commands)) * dt
    kernel = (1.0 + omega * lags) * np.exp(-omega * lags)
    return np.convolve(steps, kernel)[:len(commands)]


def hover_input_gains(parameters: QuadrotorParameters) -> dict:
    """The channel gains ``b`` of eq. 2 linearized at hover, from Drake's ``Linearize``.

    The plant is linearized at the hover equilibrium with input ``omega^2``; the
    input matrix times the inverse mixer gives the linearized response to the
    wrench ``[F, M_x, M_y, M_z]``.

    Returns:
        ``{"thrust": dv_z'/dF, "roll": domega_x'/dM_x, "pitch": domega_y'/dM_y,
        "yaw": domega_z'/dM_z, "tilt": (dv_x'/dtheta, dv_y'/dphi)}``.
    """
    from pydrake.systems.primitives import Linearize

    from drake_reach.quadrotor import QuadrotorPlant

    plant = QuadrotorPlant(parameters)
    context = plant.CreateDefaultContext()
    plant.SetState(context, plant.hover_state())
    plant.GetInputPort("rotor_speeds_squared").FixValue(
        context, np.full(4, parameters.hover_rotor_speed_squared()))
    plant.GetInputPort("wind").FixValue(context, np.zeros(2))
    linear = Linearize(
        plant, context,
        input_port_index=plant.GetInputPort("rotor_speeds_squared").get_index(),
        output_port_index=plant.GetOutputPort("state").get_index())
    wrench_input = linear.B() @ np.linalg.inv(parameters.mixer())
    return {"thrust": wrench_input[8, 0], "roll": wrench_input[9, 1],
            "pitch": wrench_input[10, 2], "yaw": wrench_input[11, 3],
            "tilt": (linear.A()[6, 4], linear.A()[7, 3])}


def cascade_pid_gains(parameters: QuadrotorParameters, gains: CascadeGains) -> dict:
    """PID gains of the cascade by pole placement on the hover linearization.

    A channel ``y'' = b u`` under ``u = kp e + ki int(e) - kd y'`` has the
    characteristic polynomial ``s^3 + b kd s^2 + b kp s + b ki``. Roll, pitch and
    yaw are PD (``ki = 0``): ``kp = omega_n^2 / b``, ``kd = 2 zeta omega_n / b``.
    Altitude is PID with a triple pole: ``kp = 3 omega_n^2 / b``,
    ``kd = 3 omega_n / b``, ``ki = omega_n^3 / b``.

    Returns:
        ``{"attitude": (kp, ki, kd), "altitude": (kp, ki, kd)}`` with (3,) and (1,)
        arrays; attitude outputs are moments in N m, altitude the thrust change in N.
    """
    b = hover_input_gains(parameters)
    frequency = np.array([gains.attitude_frequency] * 2 + [gains.yaw_frequency])
    damping = np.array([gains.attitude_damping] * 2 + [gains.yaw_damping])
    channel = np.array([b["roll"], b["pitch"], b["yaw"]])
    attitude = (frequency**2 / channel, np.zeros(3), 2.0 * damping * frequency / channel)
    w = gains.altitude_frequency
    altitude = (np.array([3.0 * w**2]) / b["thrust"], np.array([w**3]) / b["thrust"],
                np.array([3.0 * w]) / b["thrust"])
    return {"attitude": attitude, "altitude": altitude}


def _make_pid_cascade_class():
    # Deferred so that importing CascadeGains loads no systems framework.
    from pydrake import symbolic
    from pydrake.systems.controllers import PidController
    from pydrake.systems.framework import Diagram, DiagramBuilder
    from pydrake.systems.primitives import (Demultiplexer,
                                            MatrixGain, Multiplexer, Saturation,
                                            SymbolicVectorSystem)

    class PidCascade(Diagram):
        """The PID cascade of Fig. 2 from a_des to omega^2 (Sec. III-C).

        .. pydrake_system::

            name: PidCascade
            input_ports:
            - acceleration_command
            - state
            output_ports:
            - rotor_speeds_squared
            - rotor_saturation

        ``acceleration_command`` (2) is the world-frame desired horizontal
        acceleration a_des = u + eta_u of eq. 3; ``state`` (12) is the on-board
        state q of eq. 2 (only z, the attitude, v_z and the body rates are used).
        ``rotor_speeds_squared`` (4) is the inverse mixer's omega^2 clipped to
        ``[0, max_rotor_speed^2]``; ``rotor_saturation`` (4) is what the clipping
        removed from each omega^2 (the inverse mixer's value minus the clipped one:
        > 0 above the limit, < 0 below zero, exactly 0 in normal flight; log it to
        report saturation with ``count_saturated_samples``).

        Inside, all in Drake primitives and so convertible to AutoDiff:

        - ``altitude_pid_and_thrust_vector`` (SymbolicVectorSystem, one state: the
          integral of altitude - z): the altitude PID's thrust change
          ``delta F = kp (altitude - z) + ki int(altitude - z) - kd v_z``; the
          desired specific thrust ``f = [a_des; g + delta F / m]`` rotated by -psi gives
          ``phi_d = atan2(-f_y, hypot(f_x, f_z))``, ``theta_d = atan2(f_x, f_z)``
          (so that R(phi_d, theta_d, psi) e_3 is along f) and the collective thrust
          ``F = (m g + delta F) / (cos(phi) cos(theta))``, which holds the
          vertical force on the actual attitude.
        - ``attitude_pid`` (PidController, ki = 0, on [phi, theta, psi] with the
          body rates as their derivatives, setpoint [phi_d, theta_d, 0, 0, 0, 0]):
          the moments [M_x, M_y, M_z].
        - ``inverse_mixer`` (MatrixGain, the inverse of Sec. III-A's mixer) and
          ``rotor_saturation`` (Saturation).

        Args:
            parameters: the vehicle (default: the Hummingbird); its
                moment_coefficient must be > 0 so the mixer is invertible.
            altitude: the scenario's z to hold, in m.
            gains: the pole locations (default ``CascadeGains()``); the PID gains
                follow from ``cascade_pid_gains``.
        """

        def __init__(self, parameters: QuadrotorParameters | None = None,
                     altitude: float = 1.0, gains: CascadeGains | None = None):
            super().__init__()
            parameters = resolve_parameters(parameters)
            if parameters.moment_coefficient == 0:
                raise ValueError("parameters.moment_coefficient must be > 0 for the "
                                 "cascade to control yaw (the mixer is singular), got 0")
            altitude = float(as_finite_array("altitude", altitude, shape=()))
            gains = CascadeGains() if gains is None else gains
            if not isinstance(gains, CascadeGains):
                raise ValueError(f"gains must be a CascadeGains, got {gains!r}")
            self.parameters = parameters
            self.altitude = altitude
            self.gains = gains
            self.pid_gains = cascade_pid_gains(parameters, gains)
            m = parameters.mass
            builder = DiagramBuilder()

            # The altitude PID and the nonlinear thrust-vector maps are one
            # SymbolicVectorSystem whose state is the altitude-error integral. (A
            # *stateless* SymbolicVectorSystem cannot sit in a continuous Diagram in
            # Drake 1.51: its DoCalcTimeDerivatives asserts it has dynamics.)
            kp_z, ki_z, kd_z = (float(k[0]) for k in self.pid_gains["altitude"])
            command = symbolic.MakeVectorContinuousVariable(2, "a_des")
            q = symbolic.MakeVectorContinuousVariable(12, "q")
            error_integral = symbolic.Variable("altitude_error_integral")
            z, phi, theta, psi, v_z = q[2], q[3], q[4], q[5], q[8]
            thrust_change = kp_z * (altitude - z) + ki_z * error_integral - kd_z * v_z
            c_psi, s_psi = symbolic.cos(psi), symbolic.sin(psi)
            # a_des rotated into the yaw frame, so the tilt is right for any psi.
            f_x = c_psi * command[0] + s_psi * command[1]
            f_y = -s_psi * command[0] + c_psi * command[1]
            f_z = symbolic.max(GRAVITY + thrust_change / m, _MIN_VERTICAL_FRACTION * GRAVITY)
            phi_desired = symbolic.atan2(-f_y, symbolic.sqrt(f_x**2 + f_z**2))
            theta_desired = symbolic.atan2(f_x, f_z)
            thrust = (m * GRAVITY + thrust_change) / symbolic.max(
                symbolic.cos(phi) * symbolic.cos(theta), _MIN_TILT_COSINE)
            thrust_inputs = builder.AddNamedSystem("thrust_inputs", Multiplexer([2, 12]))
            thrust_vector = builder.AddNamedSystem("altitude_pid_and_thrust_vector",
                                                   SymbolicVectorSystem(
                state=[error_integral], input=np.concatenate([command, q]),
                dynamics=[altitude - z],
                output=[thrust, phi_desired, theta_desired, 0.0, 0.0, 0.0, 0.0]))
            split = builder.AddNamedSystem("thrust_and_attitude_setpoint",
                                           Demultiplexer([1, 6]))
            builder.Connect(thrust_inputs.get_output_port(), thrust_vector.get_input_port())
            builder.Connect(thrust_vector.get_output_port(), split.get_input_port())

            attitude_pid = builder.AddNamedSystem("attitude_pid", PidController(
                _selector(12, [3, 4, 5, 9, 10, 11]), *self.pid_gains["attitude"]))
            builder.Connect(split.get_output_port(1),
                            attitude_pid.get_input_port_desired_state())

            wrench = builder.AddNamedSystem("wrench", Multiplexer([1, 3]))
            builder.Connect(split.get_output_port(0), wrench.get_input_port(0))
            builder.Connect(attitude_pid.get_output_port_control(), wrench.get_input_port(1))
            inverse_mixer = builder.AddNamedSystem(
                "inverse_mixer", MatrixGain(np.linalg.inv(parameters.mixer())))
            builder.Connect(wrench.get_output_port(), inverse_mixer.get_input_port())
            limit = parameters.max_rotor_speed_squared()
            saturation = builder.AddNamedSystem(
                "rotor_saturation", Saturation(np.zeros(4), np.full(4, limit)))
            builder.Connect(inverse_mixer.get_output_port(), saturation.get_input_port())

            # The clipped-away part of each omega^2, [I, -I] [raw; clipped]: zero
            # unless saturated (a count would not be differentiable, and the whole
            # cascade must convert to AutoDiff).
            both = builder.AddNamedSystem("raw_and_clipped", Multiplexer([4, 4]))
            builder.Connect(inverse_mixer.get_output_port(), both.get_input_port(0))
            builder.Connect(saturation.get_output_port(), both.get_input_port(1))
            monitor = builder.AddNamedSystem(
                "saturation_monitor", MatrixGain(np.hstack([np.eye(4), -np.eye(4)])))
            builder.Connect(both.get_output_port(), monitor.get_input_port())

            builder.ExportInput(thrust_inputs.get_input_port(0), "acceleration_command")
            state_input = builder.ExportInput(thrust_inputs.get_input_port(1), "state")
            builder.ConnectInput(state_input, attitude_pid.get_input_port_estimated_state())
            builder.ExportOutput(saturation.get_output_port(), "rotor_speeds_squared")
            builder.ExportOutput(monitor.get_output_port(), "rotor_saturation")
            builder.BuildInto(self)
            self.set_name("pid_cascade")

        @staticmethod
        def AddToBuilder(*, builder, plant, altitude: float,
                         gains: CascadeGains | None = None):
            """Adds a cascade for ``plant`` (a QuadrotorPlant) to ``builder`` and
            closes the loop: plant ``state`` -> cascade ``state``, cascade
            ``rotor_speeds_squared`` -> plant. The ``acceleration_command`` input is
            left for the caller to connect.

            Returns:
                The added PidCascade.
            """
            cascade = builder.AddSystem(PidCascade(plant.parameters, altitude, gains))
            builder.Connect(plant.GetOutputPort("state"), cascade.GetInputPort("state"))
            builder.Connect(cascade.GetOutputPort("rotor_speeds_squared"),
                            plant.GetInputPort("rotor_speeds_squared"))
            return cascade

    PidCascade.__qualname__ = "PidCascade"  # a clean name in GetGraphvizString
    return PidCascade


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

    from drake_reach.quadrotor import QuadrotorPlant

    commands = as_finite_array("commands", commands, shape=(-1, 2))
    dt = as_positive("dt", dt)
    parameters = QuadrotorParameters.hummingbird() if parameters is None else parameters
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant(parameters, drag))
    cascade = _pid_cascade_class().AddToBuilder(builder=builder, plant=plant,
                                                altitude=altitude, gains=gains)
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


def count_saturated_samples(rotor_saturation) -> int:
    """How many logged samples of the cascade's ``rotor_saturation`` port show a
    clipped rotor.

    Args:
        rotor_saturation: (4, n) as from ``VectorLog.data()`` (or (n, 4)).
    """
    data = as_finite_array("rotor_saturation", rotor_saturation, ndim=2)
    if data.shape[0] != 4:
        data = data.T
    if data.shape[0] != 4:
        raise ValueError(f"rotor_saturation must have 4 rows, got shape {data.shape}")
    return int(np.count_nonzero(np.any(data != 0.0, axis=0)))


def _selector(size: int, indices) -> np.ndarray:
    matrix = np.zeros((len(indices), size))
    matrix[np.arange(len(indices)), indices] = 1.0
    return matrix


__getattr__ = lazy_attributes(
    __name__, lambda: {"PidCascade": _make_pid_cascade_class()}, ("PidCascade",))


def _pid_cascade_class():
    return __getattr__("PidCascade")
