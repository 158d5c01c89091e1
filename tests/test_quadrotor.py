"""QuadrotorPlant (eq. 2 with the wind of eq. 3's G) and QuadrotorParameters."""

import dataclasses

import numpy as np
import pytest

from pydrake.examples import QuadrotorPlant as DrakeQuadrotorPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Linearize, LogVectorOutput, \
    Sine

from drake_reach.quadrotor import GRAVITY, QuadrotorParameters, QuadrotorPlant, \
    quadrotor_dynamics

HUMMINGBIRD = QuadrotorParameters.hummingbird()
# Drake's pydrake.examples.QuadrotorPlant defaults (m, L, I, kF, kM); a generous
# rotor limit keeps the cross-check manoeuvre clear of saturation.
DRAKE_DEFAULTS = QuadrotorParameters(
    mass=0.775, inertia=(0.0015, 0.0025, 0.0035), arm_length=0.15,
    thrust_coefficient=1.0, moment_coefficient=0.0245, max_rotor_speed=10.0)


def derivatives(plant, state, rotor_speeds_squared, wind=(0.0, 0.0)):
    context = plant.CreateDefaultContext()
    plant.SetState(context, state)
    plant.GetInputPort("rotor_speeds_squared").FixValue(context, rotor_speeds_squared)
    plant.GetInputPort("wind").FixValue(context, wind)
    return plant.EvalTimeDerivatives(context).CopyToVector()


def test_hummingbird_preset_has_the_published_figures():
    p = HUMMINGBIRD
    assert (p.mass, p.inertia, p.arm_length) == (0.5, (3.65e-3, 3.68e-3, 7.03e-3), 0.17)
    assert (p.thrust_coefficient, p.moment_coefficient, p.max_rotor_speed) == (
        5.57e-6, 1.36e-7, 1500.0)
    assert p.hover_rotor_speed_squared() == pytest.approx(0.5 * 9.81 / (4 * 5.57e-6))
    # About 469 rad/s at hover, under a third of the limit.
    assert np.sqrt(p.hover_rotor_speed_squared()) == pytest.approx(469.2, abs=0.1)


def test_ports_are_named_per_contract():
    plant = QuadrotorPlant()
    assert plant.GetInputPort("rotor_speeds_squared").size() == 4
    assert plant.GetInputPort("wind").size() == 2
    assert plant.GetOutputPort("state").size() == 12
    assert plant.num_continuous_states() == 12
    # The state output does not depend directly on the inputs (no algebraic loops).
    assert not plant.HasAnyDirectFeedthrough()


def test_hover_is_an_equilibrium_and_extra_thrust_climbs():
    plant = QuadrotorPlant()
    hover = HUMMINGBIRD.hover_rotor_speed_squared()
    state = plant.hover_state((0.3, -0.2, 1.0))
    np.testing.assert_allclose(derivatives(plant, state, [hover] * 4), 0.0, atol=1e-12)
    climbing = derivatives(plant, state, [1.01 * hover] * 4)
    assert climbing[8] == pytest.approx(0.01 * GRAVITY, rel=1e-12)
    np.testing.assert_allclose(np.delete(climbing, 8), 0.0, atol=1e-12)


def test_linearize_at_hover():
    plant = QuadrotorPlant()
    context = plant.CreateDefaultContext()
    plant.SetState(context, plant.hover_state())
    hover = HUMMINGBIRD.hover_rotor_speed_squared()
    plant.GetInputPort("rotor_speeds_squared").FixValue(context, [hover] * 4)
    plant.GetInputPort("wind").FixValue(context, [0.0, 0.0])
    linear = Linearize(plant, context,
                       input_port_index=plant.GetInputPort("rotor_speeds_squared").get_index(),
                       output_port_index=plant.GetOutputPort("state").get_index())
    A, B = linear.A(), linear.B()
    expected_A = np.zeros((12, 12))
    expected_A[0:3, 6:9] = np.eye(3)
    expected_A[3:6, 9:12] = np.eye(3)
    expected_A[6, 4] = GRAVITY     # d v_x' / d theta
    expected_A[7, 3] = -GRAVITY    # d v_y' / d phi
    np.testing.assert_allclose(A, expected_A, atol=1e-12)
    kf, km, d = 5.57e-6, 1.36e-7, 0.17
    I_xx, I_yy, I_zz = HUMMINGBIRD.inertia
    np.testing.assert_allclose(B[8], [kf / 0.5] * 4, rtol=1e-12)
    np.testing.assert_allclose(B[9], [0, d * kf / I_xx, 0, -d * kf / I_xx], rtol=1e-12)
    np.testing.assert_allclose(B[10], [-d * kf / I_yy, 0, d * kf / I_yy, 0], rtol=1e-12)
    np.testing.assert_allclose(B[11], [km / I_zz, -km / I_zz, km / I_zz, -km / I_zz],
                               rtol=1e-12)
    np.testing.assert_allclose(B[:8], 0.0, atol=1e-15)


def test_wind_enters_as_G():
    drag = (0.3, 0.45)
    plant = QuadrotorPlant(HUMMINGBIRD, drag=drag)
    hover = HUMMINGBIRD.hover_rotor_speed_squared()
    state = plant.hover_state()
    state[6:8] = [0.2, -0.1]
    rates = derivatives(plant, state, [hover] * 4, wind=(1.0, -2.0))
    np.testing.assert_allclose(rates[0:2], [0.2 + 1.0, -0.1 - 2.0], rtol=1e-14)
    np.testing.assert_allclose(rates[6:8], [0.3 * 1.0, 0.45 * -2.0], rtol=1e-14)
    np.testing.assert_allclose(rates[[2, 3, 4, 5, 8, 9, 10, 11]], 0.0, atol=1e-12)


def test_rotor_speeds_saturate_inside_the_plant():
    plant = QuadrotorPlant()
    state = np.random.default_rng(0).uniform(-0.3, 0.3, 12)
    limit = HUMMINGBIRD.max_rotor_speed_squared()
    clipped = derivatives(plant, state, [limit, 0.0, 2e5, 3e5])
    beyond = derivatives(plant, state, [1.5 * limit, -1e5, 2e5, 3e5])
    np.testing.assert_array_equal(clipped, beyond)
    assert not np.allclose(derivatives(plant, state, [0.9 * limit, 0.0, 2e5, 3e5]), clipped)


def test_plant_matches_the_numpy_dynamics_off_hover():
    rng = np.random.default_rng(1)
    plant = QuadrotorPlant(HUMMINGBIRD, drag=(0.2, 0.1))
    for _ in range(3):
        state = rng.uniform(-0.5, 0.5, 12)
        rotor = rng.uniform(1e5, 4e5, 4)
        wind = rng.uniform(-1, 1, 2)
        np.testing.assert_allclose(
            derivatives(plant, state, rotor, wind),
            quadrotor_dynamics(state, rotor, wind, HUMMINGBIRD, (0.2, 0.1)),
            rtol=1e-12, atol=1e-12)


def test_cross_check_against_drake_quadrotor_plant():
    """Same parameters, same time-varying rotor inputs, 2 s: positions and Euler
    angles agree to 1e-6. Drake's plant has roll/pitch/yaw rates as its last three
    states, so its initial rates are mapped from our body rates."""
    p = DRAKE_DEFAULTS
    builder = DiagramBuilder()
    ours = builder.AddSystem(QuadrotorPlant(p))
    drake = builder.AddSystem(DrakeQuadrotorPlant(
        p.mass, p.arm_length, np.diag(p.inertia), p.thrust_coefficient,
        p.moment_coefficient))
    hover = p.hover_rotor_speed_squared()
    # Each rotor +-2% around hover at its own frequency and phase: the vehicle
    # rolls, pitches, yaws and climbs (checked below).
    inputs = builder.AddSystem(Sine(amplitudes=0.02 * hover * np.ones(4),
                                    frequencies=[3.0, 4.1, 5.3, 2.2],
                                    phases=[0.0, 1.0, 2.0, 0.5]))
    offset = builder.AddSystem(ConstantVectorSource(np.array([1.0, 1.01, 0.99, 1.02]) * hover))
    adder = builder.AddSystem(Adder(2, 4))
    builder.Connect(inputs.get_output_port(0), adder.get_input_port(0))
    builder.Connect(offset.get_output_port(), adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), ours.GetInputPort("rotor_speeds_squared"))
    builder.Connect(adder.get_output_port(), drake.get_input_port(0))
    no_wind = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.Connect(no_wind.get_output_port(), ours.GetInputPort("wind"))
    our_log = LogVectorOutput(ours.GetOutputPort("state"), builder, 0.01)
    drake_log = LogVectorOutput(drake.get_output_port(0), builder, 0.01)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta5",
                                         accuracy=1e-12, max_step_size=0.01), simulator)
    context = simulator.get_mutable_context()
    phi, theta, psi = 0.1, -0.2, 0.3
    body_rates = np.array([0.5, -0.4, 0.3])
    ours_state = np.r_[0.1, -0.2, 1.0, phi, theta, psi, 0.3, -0.1, 0.2, body_rates]
    # Euler-angle rates from body rates (the matrix of eq. 2).
    euler = np.array([
        [1.0, np.sin(phi) * np.tan(theta), np.cos(phi) * np.tan(theta)],
        [0.0, np.cos(phi), -np.sin(phi)],
        [0.0, np.sin(phi) / np.cos(theta), np.cos(phi) / np.cos(theta)]])
    drake_state = np.r_[ours_state[:9], euler @ body_rates]
    ours.SetState(ours.GetMyContextFromRoot(context), ours_state)
    drake.GetMyContextFromRoot(context).SetContinuousState(drake_state)
    simulator.AdvanceTo(2.0)

    a = our_log.FindLog(context).data()
    b = drake_log.FindLog(context).data()
    # Non-trivial: every Euler angle moved by more than 0.1 rad, and z by > 0.1 m.
    assert np.all(np.ptp(a[3:6], axis=1) > 0.1), np.ptp(a[3:6], axis=1)
    assert np.ptp(a[2]) > 0.1
    print("cross-check max |difference| of positions and Euler angles:",
          np.max(np.abs(a[0:6] - b[0:6])))
    assert np.max(np.abs(a[0:6] - b[0:6])) < 1e-6
    np.testing.assert_allclose(a[6:9], b[6:9], atol=1e-6)


@pytest.mark.parametrize("field, value, words", [
    ("mass", -0.5, "mass must be > 0"),
    ("mass", 0.0, "mass must be > 0"),
    ("arm_length", 0.0, "arm_length must be > 0"),
    ("inertia", (3.65e-3, 0.0, 7.03e-3), "inertia must be > 0"),
    ("inertia", (3.65e-3, -1e-3, 7.03e-3), "inertia must be > 0"),
    ("inertia", (1e-3, 1e-3), "inertia must have shape (3,)"),
    ("thrust_coefficient", -1e-6, "thrust_coefficient must be > 0"),
    ("moment_coefficient", -1e-7, "moment_coefficient must be >= 0"),
    ("max_rotor_speed", 0.0, "max_rotor_speed must be > 0"),
    ("max_rotor_speed", 400.0, "max_rotor_speed 400 rad/s cannot hold"),
    ("mass", float("nan"), "mass must be finite"),
])
def test_bad_parameters_raise_naming_the_field(field, value, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        dataclasses.replace(HUMMINGBIRD, **{field: value})


def test_bad_plant_arguments():
    with pytest.raises(ValueError, match="drag must have shape"):
        QuadrotorPlant(HUMMINGBIRD, drag=(0.1,))
    with pytest.raises(ValueError, match="parameters must be a QuadrotorParameters"):
        QuadrotorPlant({"mass": 1.0})
