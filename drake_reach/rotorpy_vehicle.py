"""RotorPy's multirotor as a Drake system: a vehicle the project did not model (issue 21).

``RotorPyVehicle`` takes the place of the quadrotor plant (eq. 2) plus the PID
cascade (Fig. 2) in a mission Diagram: it reads the commanded x-y acceleration and
the wind and outputs the state in eq. 2's layout, so the sensor, the loggers and the
evaluation read it unchanged. Inside it flies RotorPy 3 (S. Folk et al., "RotorPy: A
Python-based multirotor simulator with aerodynamics for education and research",
github.com/spencerfolk/rotorpy, MIT licence):

- the dynamics are RotorPy's ``Multirotor`` (rigid body, rotor drag, parasitic
  drag, translational lift, first-order motors; ``aero=True``): the continuous
  state is RotorPy's own state vector without its wind slots (``ROTORPY_STATE_NAMES``,
  17 entries) and its derivative is ``Multirotor._s_dot_fn``, the function RotorPy's
  ``Multirotor.step`` integrates. RotorPy keeps the wind in its state only as a
  carrier (derivative 0, overwritten every step); here the ``wind`` port supplies it.
  The rotor speeds are stored in units of the hover speed (about 469 rad/s): Drake's
  error control bounds each entry's absolute error, and in rad/s the rotors would
  ask for about 12 RK3 steps per controller tick at accuracy 1e-4 instead of 1-2.
- the flight controller is RotorPy's ``SE3Control`` with the x-y position and
  velocity gains set to zero, so between checks it flies the commanded acceleration
  open loop (Sec. III-C); it holds the altitude and psi = 0 with RotorPy's own z
  gains. It is digital, as RotorPy's ``simulate`` runs it: a periodic update every
  ``control_period`` reads the state and the inputs and holds the motor-speed
  commands until the next one. So a command that changes at ``k dt`` reaches the
  motors at the first controller tick that sees it: at ``k dt`` if the source is a
  function of time, at ``k dt + control_period`` if the source is itself a periodic
  latch on the same tick (the mission's player; simultaneous discrete updates read
  the pre-update values). Choose ``control_period = dt / 2^n`` (the default 1/320 s
  is 1/40 / 8): the two grids then coincide exactly in floating point and no
  near-coincident events arise (drake#15021).

RotorPy is an optional extra (``pip install -e ".[rotorpy]"``, ``REQUIREMENT``); this
module imports it only when a vehicle is built, so the library imports without it.
The values a model of this vehicle needs (drag, attitude lag, motor constant) are
written out in docs/vehicle_rotorpy.md.
"""

from __future__ import annotations

import numpy as np

from pydrake.systems.framework import BasicVector, LeafSystem

from drake_reach.validation import as_finite_array, as_positive

#: The requirement line of the ``rotorpy`` extra (``_s_dot_fn`` and ``SE3Control``'s
#: gain attributes are read as in 3.0.0).
REQUIREMENT = "rotorpy>=3.0,<4"

#: Names of the 17 entries of a RotorPy state: its packed state vector
#: (``Multirotor._pack_state``) without its three wind slots; rotor speeds in rad/s.
ROTORPY_STATE_NAMES = ("x", "y", "z", "v_x", "v_y", "v_z", "q_i", "q_j", "q_k", "q_w",
                       "omega_x", "omega_y", "omega_z", "rotor_1", "rotor_2", "rotor_3",
                       "rotor_4")

# The rotor speeds' slots in a 17-entry RotorPy state.
_ROTORS = slice(13, 17)

#: Default controller period in s: 1/40 / 8, a power-of-two divisor of the scenarios' dt.
DEFAULT_CONTROL_PERIOD = 1.0 / 320.0

# Where RotorPy's 20-vector has its wind: s[13:16].
_WIND = slice(13, 16)


def control_period_for(dt: float) -> float:
    """The controller period for a mission step ``dt``: ``dt / 2^n`` nearest to
    ``DEFAULT_CONTROL_PERIOD`` (n >= 0), so that the controller's ticks fall on the
    mission's exactly (1/40 s -> 1/320 s, 0.1 s -> 0.1 / 32 s)."""
    dt = as_positive("dt", dt)
    halvings = max(0, int(round(np.log2(dt / DEFAULT_CONTROL_PERIOD))))
    return dt / 2.0**halvings


def check_rotorpy_scenario(scenario) -> None:
    """Raises ValueError when the scenario's ``[vehicle]`` asks for what RotorPy's
    Hummingbird is not: RotorPy flies its own parameter file, so only
    ``vehicle.radius`` (and the preset's defaults) may be given."""
    vehicle = scenario.vehicle
    from drake_reach.vehicle_config import VehicleConfig

    preset = VehicleConfig(preset=vehicle.preset, radius=vehicle.radius)
    for name in ("preset", "mass", "inertia_scale", "thrust_coefficient_scale",
                 "velocity_drag"):
        if not np.array_equal(np.asarray(getattr(vehicle, name)),
                              np.asarray(getattr(preset, name))):
            raise ValueError(
                f"vehicle.{name} = {getattr(vehicle, name)!r} describes the project's "
                f"plant; vehicle 'rotorpy' flies RotorPy's Hummingbird parameter file "
                f"(leave vehicle.{name} out)")


def import_rotorpy():
    """RotorPy's ``Multirotor``, ``SE3Control`` and Hummingbird parameters.

    Raises:
        ImportError: naming the extra, when RotorPy is not installed.
    """
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as error:
        raise ImportError(
            "RotorPy is not installed; install the extra: pip install -e \".[rotorpy]\" "
            f"in a checkout, or pip install 'drake_reach[rotorpy]' ({REQUIREMENT})") from error
    return Multirotor, SE3Control, quad_params


def quaternion_to_euler(quaternion) -> np.ndarray:
    """(phi, theta, psi) of eq. 2 (R = Rz(psi) Ry(theta) Rx(phi)) from RotorPy's
    quaternion ``[i, j, k, w]`` (normalized here)."""
    x, y, z, w = np.asarray(quaternion, dtype=float) / np.linalg.norm(quaternion)
    phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([phi, theta, psi])


def euler_to_quaternion(angles) -> np.ndarray:
    """RotorPy's quaternion ``[i, j, k, w]`` of the ZYX angles (phi, theta, psi)."""
    half = 0.5 * as_finite_array("angles", angles, shape=(3,))
    (c_r, c_p, c_y), (s_r, s_p, s_y) = np.cos(half), np.sin(half)
    return np.array([s_r * c_p * c_y - c_r * s_p * s_y,
                     c_r * s_p * c_y + s_r * c_p * s_y,
                     c_r * c_p * s_y - s_r * s_p * c_y,
                     c_r * c_p * c_y + s_r * s_p * s_y])


def eq2_state(rotorpy_state) -> np.ndarray:
    """The eq. 2 state q (12) of a 17-entry RotorPy state (``ROTORPY_STATE_NAMES``).

    RotorPy's ``w`` is the body-frame angular velocity, as eq. 2's last three entries.
    """
    s = np.asarray(rotorpy_state, dtype=float)
    return np.concatenate([s[0:3], quaternion_to_euler(s[6:10]), s[3:6], s[10:13]])


class RotorPyVehicle(LeafSystem):
    """RotorPy's ``Multirotor`` flown by its ``SE3Control`` from x-y acceleration commands.

    .. pydrake_system::

        name: RotorPyVehicle
        input_ports:
        - acceleration_command
        - wind
        output_ports:
        - state
        - rotor_saturation

    ``acceleration_command`` (2) is the world-frame a_des = u + eta_u of eq. 3,
    handed to ``SE3Control`` as the feed-forward ``x_ddot``; ``wind`` (2) is the
    world-frame wind velocity, which RotorPy applies as the airspeed of its drag
    terms (a force, not eq. 3's drift). Both are sampled at the controller ticks.
    ``state`` (12) is q of eq. 2 (``quadrotor.STATE_NAMES``; ZYX angles, body
    rates); ``rotor_saturation`` (4) is what clipping removed from each commanded
    omega^2 (as ``PidCascade``'s port: 0 unless a rotor is at 0 or its limit).
    Neither output depends directly on an input.

    Args:
        altitude: the z to hold, in m.
        control_period: the flight controller's period in s (see the module
            docstring; a power-of-two divisor of the mission's dt).
        parameters: a RotorPy ``quad_params`` dict (copied), or None for RotorPy's
            Hummingbird (``rotorpy.vehicles.hummingbird_params``).
        aero: RotorPy's ``aero`` flag (rotor and parasitic drag, translational lift).
    """

    def __init__(self, *, altitude: float, control_period: float = DEFAULT_CONTROL_PERIOD,
                 parameters: dict | None = None, aero: bool = True):
        super().__init__()
        Multirotor, SE3Control, hummingbird = import_rotorpy()
        self._altitude = float(as_finite_array("altitude", altitude, shape=()))
        self._period = as_positive("control_period", control_period)
        if parameters is not None and not isinstance(parameters, dict):
            raise ValueError(f"parameters must be a RotorPy quad_params dict, got "
                             f"{type(parameters).__name__}")
        self._parameters = dict(hummingbird if parameters is None else parameters)
        self._multirotor = Multirotor(self._parameters, aero=bool(aero))
        self._controller = SE3Control(self._parameters)
        # x-y position and velocity feedback off: open loop between checks.
        self._controller.kp_pos = np.array([0.0, 0.0, self._controller.kp_pos[2]])
        self._controller.kd_pos = np.array([0.0, 0.0, self._controller.kd_pos[2]])
        self._speed_limits = (self._parameters["rotor_speed_min"],
                              self._parameters["rotor_speed_max"])
        self._rotor_unit = self.hover_rotor_speed()

        self._command = self.DeclareVectorInputPort("acceleration_command", 2)
        self._wind = self.DeclareVectorInputPort("wind", 2)
        self.DeclareContinuousState(len(ROTORPY_STATE_NAMES))
        # The controller's unclipped motor-speed commands, held between its ticks.
        self._motor_commands = self.DeclareDiscreteState(4)
        self.DeclareVectorOutputPort("state", 12, self._calc_state,
                                     prerequisites_of_calc={self.xc_ticket()})
        self.DeclareVectorOutputPort("rotor_saturation", 4, self._calc_saturation,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareInitializationDiscreteUpdateEvent(self._control)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._control)

    @property
    def parameters(self) -> dict:
        """A copy of the RotorPy ``quad_params`` flown."""
        return dict(self._parameters)

    @property
    def control_period(self) -> float:
        return self._period

    @property
    def altitude(self) -> float:
        return self._altitude

    def hover_rotor_speed(self) -> float:
        """The rotor speed (rad/s, equal on all rotors) whose thrust balances weight."""
        p = self._parameters
        return float(np.sqrt(p["mass"] * self._multirotor.g / (p["num_rotors"] * p["k_eta"])))

    def hover_state(self, position=(0.0, 0.0, 1.0)) -> np.ndarray:
        """The level, resting eq. 2 state q at ``position`` (as ``QuadrotorPlant``)."""
        state = np.zeros(12)
        state[:3] = as_finite_array("position", position, shape=(3,))
        return state

    def rotorpy_state(self, state) -> np.ndarray:
        """The 17-entry RotorPy state of an eq. 2 state q, rotors at the hover speed."""
        q = as_finite_array("state", state, shape=(12,))
        return np.concatenate([q[0:3], q[6:9], euler_to_quaternion(q[3:6]), q[9:12],
                               np.full(4, self.hover_rotor_speed())])

    def SetState(self, context, state):
        """Sets the vehicle to the eq. 2 state q (12), rotors at the hover speed, in its
        own ``context`` (from ``GetMyContextFromRoot``)."""
        self.SetRotorPyState(context, self.rotorpy_state(state))

    def SetRotorPyState(self, context, rotorpy_state):
        """Sets the 17-entry RotorPy state (``ROTORPY_STATE_NAMES``, rad/s rotors)."""
        state = as_finite_array("rotorpy_state", rotorpy_state,
                                shape=(len(ROTORPY_STATE_NAMES),)).copy()
        state[_ROTORS] /= self._rotor_unit
        context.SetContinuousState(state)

    def GetRotorPyState(self, context) -> np.ndarray:
        """The 17-entry RotorPy state (rad/s rotors) in the vehicle's ``context``."""
        state = context.get_continuous_state_vector().CopyToVector()
        state[_ROTORS] *= self._rotor_unit
        return state

    def motor_commands(self, time: float, rotorpy_state, acceleration) -> np.ndarray:
        """SE3Control's unclipped motor-speed commands (rad/s) for the 17-entry state
        and the commanded x-y acceleration at ``time``."""
        s = np.asarray(rotorpy_state, dtype=float)
        state = {"x": s[0:3], "v": s[3:6], "q": s[6:10], "w": s[10:13]}
        flat = {"x": np.array([0.0, 0.0, self._altitude]), "x_dot": np.zeros(3),
                "x_ddot": np.array([acceleration[0], acceleration[1], 0.0]),
                "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3), "yaw": 0.0,
                "yaw_dot": 0.0}
        return np.asarray(self._controller.update(time, state, flat)["cmd_motor_speeds"])

    def derivatives(self, rotorpy_state, motor_commands, wind) -> np.ndarray:
        """RotorPy's state derivative (17) for held motor commands and x-y wind."""
        s = np.insert(np.asarray(rotorpy_state, dtype=float), _WIND.start,
                      [wind[0], wind[1], 0.0])
        commands = np.clip(motor_commands, *self._speed_limits)
        return np.delete(self._multirotor._s_dot_fn(0.0, s, commands), _WIND)

    def _control(self, context, discrete_state):
        state = self.GetRotorPyState(context)
        commands = self.motor_commands(context.get_time(), state,
                                       self._command.Eval(context))
        discrete_state.get_mutable_vector(self._motor_commands).SetFromVector(commands)

    def DoCalcTimeDerivatives(self, context, derivatives):
        commands = context.get_discrete_state(self._motor_commands).CopyToVector()
        rates = self.derivatives(self.GetRotorPyState(context), commands,
                                 self._wind.Eval(context))
        rates[_ROTORS] /= self._rotor_unit
        derivatives.get_mutable_vector().SetFromVector(rates)

    def _calc_state(self, context, output: BasicVector):
        output.SetFromVector(eq2_state(context.get_continuous_state_vector().CopyToVector()))

    def _calc_saturation(self, context, output: BasicVector):
        commands = context.get_discrete_state(self._motor_commands).CopyToVector()
        # RotorPy's signed sqrt of the allocated thrust, back in omega^2 units.
        squared = np.sign(commands) * commands**2
        output.SetFromVector(squared - np.clip(commands, *self._speed_limits)**2)


def fly_commands(commands, dt: float, *, wind=(0.0, 0.0), start=(0.0, 0.0),
                 altitude: float = 1.0, control_period: float = DEFAULT_CONTROL_PERIOD,
                 accuracy: float = 1e-6, parameters: dict | None = None):
    """Flies ZOH acceleration commands on a ``RotorPyVehicle`` from hover.

    The commands reach the vehicle as in the mission Diagram: through the project's
    ``OpenLoopInputPlayer`` (a latch at every dt), so the controller sees command k
    one controller tick after ``k dt`` (see the module docstring). Integrated with
    Drake's error-controlled RK3 at ``accuracy``, steps of at most ``control_period``.

    Args:
        commands: (K, 2) accelerations u_k in m/s^2, u_k held on [k dt, (k+1) dt).
        dt: the command step in s (``control_period`` must divide it by a power of 2).
        wind: the constant world-frame x-y wind in m/s.
        start: the x-y hover position at t = 0 (at ``altitude``).
        altitude, control_period, parameters: as for ``RotorPyVehicle``.
        accuracy: the integrator's accuracy.

    Returns:
        ``(times, states)``: (K+1,) the times k dt and (K+1, 12) the eq. 2 states there.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_reach.player import InputSegment, OpenLoopInputPlayer

    commands = as_finite_array("commands", commands, shape=(-1, 2))
    dt = as_positive("dt", dt)
    builder = DiagramBuilder()
    vehicle = builder.AddNamedSystem("vehicle", RotorPyVehicle(
        altitude=altitude, control_period=control_period, parameters=parameters))
    player = builder.AddNamedSystem("player", OpenLoopInputPlayer(dt=dt))
    wind_source = builder.AddNamedSystem("wind", ConstantVectorSource(
        as_finite_array("wind", wind, shape=(2,))))
    builder.Connect(player.GetOutputPort("acceleration"),
                    vehicle.GetInputPort("acceleration_command"))
    builder.Connect(wind_source.get_output_port(), vehicle.GetInputPort("wind"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=as_positive("accuracy", accuracy),
        max_step_size=control_period), simulator)
    context = simulator.get_mutable_context()
    player.GetInputPort("plan").FixValue(player.GetMyContextFromRoot(context),
                                         (InputSegment(0.0, dt, commands),))
    vehicle_context = vehicle.GetMyContextFromRoot(context)
    start = as_finite_array("start", start, shape=(2,))
    vehicle.SetState(vehicle_context, vehicle.hover_state((start[0], start[1], altitude)))
    simulator.Initialize()
    times = np.arange(len(commands) + 1) * dt
    states = [vehicle.GetOutputPort("state").Eval(vehicle_context).copy()]
    for time in times[1:]:
        simulator.AdvanceTo(time)
        states.append(vehicle.GetOutputPort("state").Eval(vehicle_context).copy())
    return times, np.array(states)
