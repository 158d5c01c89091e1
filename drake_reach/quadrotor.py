"""The quadrotor of the paper, eq. 2, as a Drake system.

The state is ``q = [x y z phi theta psi v_x v_y v_z omega_x omega_y omega_z]``:
world-frame position and velocity, ZYX (roll-pitch-yaw) Euler angles and
*body-frame* angular velocities, as in eq. 2. The input is the four squared rotor
speeds ``omega_i^2``, mapped to the collective thrust and body moments
``[F, M_x, M_y, M_z] = [u_1 .. u_4]`` by the mixing matrix of Sec. III-A:

    F   = kappa_f (w1 + w2 + w3 + w4)
    M_x = d kappa_f (w2 - w4)
    M_y = d kappa_f (w3 - w1)
    M_z = kappa_m (w1 - w2 + w3 - w4)        (w_i = omega_i^2)

which is also the mixer of Drake's ``pydrake.examples.QuadrotorPlant``.

Wind (docs/design.md, "Wind and drag") enters as the model's
``G = [I; diag(k_x, k_y)]`` of eq. 3: a world-frame wind velocity ``w`` drifts the
position, ``p_xy' = v_xy + w``, and adds a drag acceleration ``k o w`` to
``v_xy'``. This is the paper's disturbance model, kept on the plant so that the
plant and the tube's model treat the wind identically.

A vehicle may also feel an aerodynamic drag on its own velocity,
``v_xy' -= diag(c) v_xy`` (``QuadrotorParameters.velocity_drag``, the scenario's
``vehicle.velocity_drag``; rotor drag, about 0.3-0.5 /s on small quadrotors). In
the drift convention above v is the velocity relative to the air (``p' = v +
w``), so this is drag against the air. It is zero by default (eq. 2 as
printed) and the tubes do not model it unless the scenario's ``[model]`` says so:
a mismatch a scenario can declare.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pydrake import symbolic
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Multiplexer, SymbolicVectorSystem

from drake_reach.validation import as_finite_array, as_positive
from drake_reach.vehicle_config import PRESET_PARAMETERS

#: Gravitational acceleration in m/s^2 (the value of Drake's QuadrotorPlant).
GRAVITY = 9.81

#: Names of the 12 entries of the eq. 2 state q, in order.
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "v_x", "v_y", "v_z",
               "omega_x", "omega_y", "omega_z")


@dataclass(frozen=True)
class QuadrotorParameters:
    """Physical parameters of the quadrotor of eq. 2 and its mixer (Sec. III-A).

    Args:
        mass: m, in kg (> 0).
        inertia: (I_xx, I_yy, I_zz), the diagonal of the body inertia in kg m^2
            (each > 0).
        arm_length: d, the distance from the centre of mass to a rotor axis, in m
            (> 0).
        thrust_coefficient: kappa_f, rotor thrust per squared rotor speed, in
            N/(rad/s)^2 (> 0).
        moment_coefficient: kappa_m, rotor drag moment per squared rotor speed, in
            N m/(rad/s)^2 (>= 0).
        max_rotor_speed: the rotor speed limit in rad/s (> 0); the squared rotor
            speeds are saturated to ``[0, max_rotor_speed^2]``.
        velocity_drag: (c_x, c_y) in 1/s (>= 0): an aerodynamic drag ``- c v``
            on the world x-y acceleration (zero: eq. 2 as printed).

    Raises:
        ValueError: naming the field, when a value is not finite or out of range.
    """

    mass: float
    inertia: tuple
    arm_length: float
    thrust_coefficient: float
    moment_coefficient: float
    max_rotor_speed: float
    velocity_drag: tuple = (0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "mass", as_positive("mass", self.mass))
        inertia = as_finite_array("inertia", self.inertia, shape=(3,))
        if np.any(inertia <= 0):
            raise ValueError(f"inertia must be > 0 (I_xx, I_yy, I_zz), got {inertia.tolist()}")
        object.__setattr__(self, "inertia", tuple(float(value) for value in inertia))
        object.__setattr__(self, "arm_length", as_positive("arm_length", self.arm_length))
        object.__setattr__(self, "thrust_coefficient",
                           as_positive("thrust_coefficient", self.thrust_coefficient))
        object.__setattr__(self, "moment_coefficient", as_positive(
            "moment_coefficient", self.moment_coefficient, allow_zero=True))
        object.__setattr__(self, "max_rotor_speed",
                           as_positive("max_rotor_speed", self.max_rotor_speed))
        drag = as_finite_array("velocity_drag", self.velocity_drag, shape=(2,))
        if np.any(drag < 0):
            raise ValueError(f"velocity_drag must be >= 0 (c_x, c_y), got {drag.tolist()}")
        object.__setattr__(self, "velocity_drag", tuple(float(value) for value in drag))
        if self.hover_rotor_speed_squared() > self.max_rotor_speed**2:
            raise ValueError(
                f"max_rotor_speed {self.max_rotor_speed:g} rad/s cannot hold the vehicle: "
                f"hover needs {np.sqrt(self.hover_rotor_speed_squared()):g} rad/s")

    @staticmethod
    def hummingbird() -> "QuadrotorParameters":
        """The AscTec Hummingbird the paper flew (Sec. VII).

        The figures are those of RotorPy's Hummingbird model (S. Folk, J. Paulos,
        V. Kumar, "RotorPy: A Python-based multirotor simulator with aerodynamics
        for education and research", 2023; ``rotorpy/vehicles/hummingbird_params.py``
        in github.com/spencerfolk/rotorpy): mass 0.5 kg, inertia
        diag(3.65e-3, 3.68e-3, 7.03e-3) kg m^2, arm 0.17 m, kappa_f ("k_eta")
        5.57e-6 N/(rad/s)^2, kappa_m ("k_m") 1.36e-7 N m/(rad/s)^2, and the rotor
        speed limit ("rotor_speed_max") 1500 rad/s. That file cites an identification
        thesis (digitalrepository.unm.edu, ece_etds article 1189) and IEEE 7991501,
        and Forster's Crazyflie identification for the rotor coefficients. Its 5 ms
        motor time constant is not modelled: eq. 2 takes omega_i^2 directly. RotorPy
        mounts the rotors in an "x" layout; eq. 2 and Sec. III-A use a "+" layout
        (rotors on the body axes), which is what this project flies with the same
        arm length. Not re-identified here; see docs/vehicle.md.
        """
        return QuadrotorParameters(**PRESET_PARAMETERS["hummingbird"])

    @staticmethod
    def from_vehicle(config) -> "QuadrotorParameters":
        """The parameters of a scenario's ``[vehicle]`` (``VehicleConfig``) or
        ``[model]`` (a resolved ``ModelConfig``): its preset with ``mass``, the
        inertia times ``inertia_scale``, kappa_f and kappa_m times
        ``thrust_coefficient_scale`` (a rotor's thrust and drag moment scale
        together), and ``velocity_drag``. The cascade's ``attitude_frequency`` is
        not a plant parameter: pass ``CascadeGains(attitude_frequency=...)``.
        The defaults give exactly ``hummingbird()``.
        """
        preset = PRESET_PARAMETERS[config.preset]
        scale = float(config.thrust_coefficient_scale)
        return QuadrotorParameters(
            mass=float(config.mass),
            inertia=tuple(float(config.inertia_scale) * value for value in preset["inertia"]),
            arm_length=preset["arm_length"],
            thrust_coefficient=scale * preset["thrust_coefficient"],
            moment_coefficient=scale * preset["moment_coefficient"],
            max_rotor_speed=preset["max_rotor_speed"],
            velocity_drag=tuple(float(c) for c in np.asarray(config.velocity_drag)))

    def mixer(self) -> np.ndarray:
        """The 4x4 matrix of Sec. III-A mapping ``omega_i^2`` to ``[F, M_x, M_y, M_z]``."""
        kf, km, d = self.thrust_coefficient, self.moment_coefficient, self.arm_length
        return np.array([[kf, kf, kf, kf],
                         [0.0, d * kf, 0.0, -d * kf],
                         [-d * kf, 0.0, d * kf, 0.0],
                         [km, -km, km, -km]])

    def hover_rotor_speed_squared(self) -> float:
        """The trim ``omega_i^2`` (equal on all rotors) at which thrust balances weight."""
        return self.mass * GRAVITY / (4.0 * self.thrust_coefficient)

    def max_rotor_speed_squared(self) -> float:
        """The saturation limit ``max_rotor_speed^2`` on each ``omega_i^2``."""
        return self.max_rotor_speed**2


def quadrotor_dynamics(state, rotor_speeds_squared, wind, parameters: QuadrotorParameters,
                       drag=(0.0, 0.0), *, math=np):
    """The right-hand side of eq. 2 plus the wind of eq. 3's G and the
    vehicle's velocity drag ``- c v`` (``QuadrotorParameters.velocity_drag``).

    Written once for numpy floats and for ``pydrake.symbolic`` expressions (pass
    ``math=pydrake.symbolic``), so the Drake system and the tests share it.

    Args:
        state: q, 12 entries (see ``STATE_NAMES``).
        rotor_speeds_squared: omega_i^2, 4 entries; used as given (no saturation).
        wind: world-frame wind velocity w = [w_x, w_y].
        parameters: the vehicle.
        drag: (k_x, k_y) in 1/s.
        math: a module with sin, cos, tan (numpy or pydrake.symbolic).

    Returns:
        q' as a list of 12 entries.
    """
    x, y, z, phi, theta, psi, v_x, v_y, v_z, w_x, w_y, w_z = state
    # The mixer of Sec. III-A written out (a float @ object matmul warns in numpy).
    w1, w2, w3, w4 = rotor_speeds_squared
    kf, km, d = parameters.thrust_coefficient, parameters.moment_coefficient, \
        parameters.arm_length
    F = kf * (w1 + w2 + w3 + w4)
    M_x = d * kf * (w2 - w4)
    M_y = d * kf * (w3 - w1)
    M_z = km * (w1 - w2 + w3 - w4)
    m = parameters.mass
    I_xx, I_yy, I_zz = parameters.inertia
    sin, cos, tan = math.sin, math.cos, math.tan
    s_phi, c_phi, s_theta, c_theta = sin(phi), cos(phi), sin(theta), cos(theta)
    s_psi, c_psi = sin(psi), cos(psi)
    # Body z axis in the world frame for R = Rz(psi) Ry(theta) Rx(phi), eq. 2.
    thrust_x = c_phi * c_psi * s_theta + s_phi * s_psi
    thrust_y = c_phi * s_theta * s_psi - c_psi * s_phi
    thrust_z = c_theta * c_phi
    a_x = thrust_x * F / m + drag[0] * wind[0]
    a_y = thrust_y * F / m + drag[1] * wind[1]
    # Only when nonzero, so that the default plant's expression is eq. 2's exactly.
    c_x, c_y = parameters.velocity_drag
    if c_x:
        a_x = a_x - c_x * v_x
    if c_y:
        a_y = a_y - c_y * v_y
    return [
        v_x + wind[0],
        v_y + wind[1],
        v_z,
        w_x + s_phi * tan(theta) * w_y + c_phi * tan(theta) * w_z,
        c_phi * w_y - s_phi * w_z,
        (s_phi * w_y + c_phi * w_z) / c_theta,
        a_x,
        a_y,
        thrust_z * F / m - GRAVITY,
        (I_yy - I_zz) / I_xx * w_y * w_z + M_x / I_xx,
        (I_zz - I_xx) / I_yy * w_x * w_z + M_y / I_yy,
        (I_xx - I_yy) / I_zz * w_x * w_y + M_z / I_zz,
    ]


def resolve_parameters(parameters) -> "QuadrotorParameters":
    """``parameters``, or the Hummingbird for None; anything else is a ValueError."""
    if parameters is None:
        return QuadrotorParameters.hummingbird()
    if not isinstance(parameters, QuadrotorParameters):
        raise ValueError(f"parameters must be a QuadrotorParameters, got {parameters!r}")
    return parameters


class QuadrotorPlant(Diagram):
    """The quadrotor of eq. 2 with the wind of eq. 3's G.

    .. pydrake_system::

        name: QuadrotorPlant
        input_ports:
        - rotor_speeds_squared
        - wind
        output_ports:
        - state

    ``rotor_speeds_squared`` (4) are the omega_i^2; the plant saturates them to
    ``[0, max_rotor_speed^2]`` (rotors neither reverse nor exceed their limit;
    the cascade clips before this and reports it). ``wind`` (2) is the
    world-frame wind velocity w: ``p_xy' = v_xy + w`` and
    ``v_xy' += diag(k) w`` exactly as ``G = [I; diag(k)]`` of eq. 3; a nonzero
    ``parameters.velocity_drag`` c adds ``v_xy' -= diag(c) v_xy``.
    ``state`` (12) is q of eq. 2 with body-frame angular velocities; it does
    not depend directly on the inputs.

    The physics is one ``SymbolicVectorSystem`` (evaluated in C++, and
    convertible to AutoDiff so ``Linearize`` works at hover) behind a
    ``Multiplexer`` that joins the two input ports.

    Args:
        parameters: the vehicle (default: the Hummingbird).
        drag: the drag parameters (k_x, k_y) of eq. 3 in 1/s.
    """

    def __init__(self, parameters: QuadrotorParameters | None = None,
                 drag=(0.0, 0.0)):
        super().__init__()
        parameters = resolve_parameters(parameters)
        drag = as_finite_array("drag", drag, shape=(2,))
        self.parameters = parameters
        self.drag = tuple(float(k) for k in drag)

        state = symbolic.MakeVectorContinuousVariable(12, "q")
        rotor = symbolic.MakeVectorContinuousVariable(4, "w2")
        wind = symbolic.MakeVectorContinuousVariable(2, "wind")
        limit = parameters.max_rotor_speed_squared()
        saturated = [symbolic.min(symbolic.max(value, 0.0), limit) for value in rotor]
        dynamics = quadrotor_dynamics(state, saturated, wind, parameters, self.drag,
                                      math=symbolic)
        builder = DiagramBuilder()
        body = builder.AddNamedSystem("eq2_dynamics", SymbolicVectorSystem(
            state=state, input=np.concatenate([rotor, wind]),
            dynamics=dynamics, output=state))
        inputs = builder.AddNamedSystem("inputs", Multiplexer([4, 2]))
        builder.Connect(inputs.get_output_port(), body.get_input_port())
        builder.ExportInput(inputs.get_input_port(0), "rotor_speeds_squared")
        builder.ExportInput(inputs.get_input_port(1), "wind")
        builder.ExportOutput(body.get_output_port(), "state")
        builder.BuildInto(self)
        self.set_name("quadrotor")
        self._body = body

    def hover_state(self, position=(0.0, 0.0, 1.0)) -> np.ndarray:
        """The equilibrium q at ``position`` (level, at rest, psi = 0)."""
        state = np.zeros(12)
        state[:3] = as_finite_array("position", position, shape=(3,))
        return state

    def SetState(self, context, state):
        """Sets q (12) in the plant's own ``context`` (from ``GetMyContextFromRoot``)."""
        context.SetContinuousState(as_finite_array("state", state, shape=(12,)))
