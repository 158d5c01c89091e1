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

Flying the cascade alone for its characterization (the square manoeuvre, plant +
cascade + ZOH commands + wind) is analysis code: ``analysis/cascade_flight.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pydrake import symbolic
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (Demultiplexer, MatrixGain, Multiplexer, Saturation,
                                        SymbolicVectorSystem)

from drake_reach.quadrotor import GRAVITY, QuadrotorParameters, QuadrotorPlant, \
    resolve_parameters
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


def _thrust_vector(pid_gains: dict, mass: float, altitude: float):
    """[a_des; q] -> [thrust, phi_des, theta_des, 0, 0, 0, 0]: the altitude PID and
    the nonlinear thrust-vector maps as one SymbolicVectorSystem whose state is the
    altitude-error integral. (A *stateless* SymbolicVectorSystem cannot sit in a
    continuous Diagram in Drake 1.51: its DoCalcTimeDerivatives asserts it has
    dynamics.)"""
    kp_z, ki_z, kd_z = (float(k[0]) for k in pid_gains["altitude"])
    command = symbolic.MakeVectorContinuousVariable(2, "a_des")
    q = symbolic.MakeVectorContinuousVariable(12, "q")
    error_integral = symbolic.Variable("altitude_error_integral")
    z, phi, theta, psi, v_z = q[2], q[3], q[4], q[5], q[8]
    thrust_change = kp_z * (altitude - z) + ki_z * error_integral - kd_z * v_z
    c_psi, s_psi = symbolic.cos(psi), symbolic.sin(psi)
    # a_des rotated into the yaw frame, so the tilt is right for any psi.
    f_x = c_psi * command[0] + s_psi * command[1]
    f_y = -s_psi * command[0] + c_psi * command[1]
    f_z = symbolic.max(GRAVITY + thrust_change / mass, _MIN_VERTICAL_FRACTION * GRAVITY)
    phi_desired = symbolic.atan2(-f_y, symbolic.sqrt(f_x**2 + f_z**2))
    theta_desired = symbolic.atan2(f_x, f_z)
    thrust = (mass * GRAVITY + thrust_change) / symbolic.max(
        symbolic.cos(phi) * symbolic.cos(theta), _MIN_TILT_COSINE)
    return SymbolicVectorSystem(
        state=[error_integral], input=np.concatenate([command, q]),
        dynamics=[altitude - z],
        output=[thrust, phi_desired, theta_desired, 0.0, 0.0, 0.0, 0.0])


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

        thrust_inputs = builder.AddNamedSystem("thrust_inputs", Multiplexer([2, 12]))
        thrust_vector = builder.AddNamedSystem("altitude_pid_and_thrust_vector",
                                               _thrust_vector(self.pid_gains, m, altitude))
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
