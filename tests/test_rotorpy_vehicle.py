"""RotorPyVehicle: RotorPy's multirotor and SE3Control as a Drake LeafSystem.

The tests marked ``rotorpy`` need the extra (``pip install -e ".[rotorpy]"``) and skip
without it; the others check what must work without RotorPy.
"""

import subprocess
import sys

import numpy as np
import pytest

from pydrake.math import RollPitchYaw

from drake_reach.rotorpy_vehicle import euler_to_quaternion, quaternion_to_euler

DT = 1.0 / 40.0
CONTROL_PERIOD = 1.0 / 320.0


def _rotorpy():
    return pytest.importorskip(
        "rotorpy", reason="RotorPy is not installed (pip install -e '.[rotorpy]')")


def test_euler_angles_match_drakes_roll_pitch_yaw():
    rng = np.random.default_rng(3)
    for _ in range(20):
        angles = rng.uniform([-1.2, -1.2, -3.0], [1.2, 1.2, 3.0])
        drake = RollPitchYaw(*angles).ToQuaternion()   # R = Rz(yaw) Ry(pitch) Rx(roll)
        quaternion = euler_to_quaternion(angles)
        expected = np.array([drake.x(), drake.y(), drake.z(), drake.w()])
        assert np.allclose(quaternion * np.sign(quaternion[3]),
                           expected * np.sign(expected[3]), atol=1e-14)
        assert np.allclose(quaternion_to_euler(quaternion), angles, atol=1e-12)


def test_the_library_imports_without_rotorpy_and_the_vehicle_names_the_extra():
    script = (
        "import sys; sys.modules['rotorpy'] = None\n"
        "import drake_reach.rotorpy_vehicle as m, drake_reach.identification\n"
        "try:\n"
        "    m.RotorPyVehicle(altitude=1.0)\n"
        "except ImportError as e:\n"
        "    print(e)\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            check=True)
    assert "pip install 'drake_reach[rotorpy]'" in result.stdout


@pytest.mark.rotorpy
def test_hover_is_an_equilibrium_and_the_wind_pushes_by_rotor_drag():
    _rotorpy()
    from rotorpy.vehicles.hummingbird_params import quad_params as p

    from drake_reach.rotorpy_vehicle import RotorPyVehicle

    vehicle = RotorPyVehicle(altitude=1.0)
    hover = vehicle.hover_rotor_speed()
    assert hover == pytest.approx(np.sqrt(p["mass"] * 9.81 / (4 * p["k_eta"])))
    context = vehicle.CreateDefaultContext()
    vehicle.SetState(context, vehicle.hover_state((0.5, -0.25, 1.0)))
    assert np.allclose(vehicle.GetOutputPort("state").Eval(context),
                       [0.5, -0.25, 1.0] + [0.0] * 9)
    commands = vehicle.motor_commands(0.0, vehicle.GetRotorPyState(context), (0.0, 0.0))
    assert np.allclose(commands, hover, rtol=1e-12)
    assert np.max(np.abs(vehicle.derivatives(vehicle.GetRotorPyState(context), commands,
                                             (0.0, 0.0))[3:])) < 1e-9
    # RotorPy's drag acts on the airspeed v - w: rotor drag 4 k_d omega_hover / m per
    # m/s and the quadratic body drag c_D |v - w| / m.
    wind = np.array([0.3, -0.2])
    drag = 4 * p["k_d"] * hover / p["mass"] + p["c_Dx"] * np.linalg.norm(wind) / p["mass"]
    rates = vehicle.derivatives(vehicle.GetRotorPyState(context), commands, wind)
    assert np.allclose(rates[3:5], drag * wind, rtol=1e-9)


@pytest.mark.rotorpy
def test_a_tilted_spinning_state_comes_out_in_eq2_layout():
    _rotorpy()
    from drake_reach.rotorpy_vehicle import RotorPyVehicle

    vehicle = RotorPyVehicle(altitude=1.0)
    q = np.array([1.0, 2.0, 3.0, 0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 0.7, -0.8, 0.9])
    context = vehicle.CreateDefaultContext()
    vehicle.SetState(context, q)
    assert np.allclose(vehicle.GetOutputPort("state").Eval(context), q, atol=1e-14)
    rotorpy_state = vehicle.GetRotorPyState(context)
    assert np.allclose(rotorpy_state[3:6], q[6:9])        # world velocity
    assert np.allclose(rotorpy_state[10:13], q[9:12])     # body rates, as eq. 2
    assert np.allclose(rotorpy_state[13:], vehicle.hover_rotor_speed())


def _fly_time_based(vehicle_kwargs, commands, wind, duration, accuracy):
    """The wrapper fed by a TrajectorySource (a function of time, so each controller
    tick reads the command in force at its own time); states at every tick."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from drake_reach.rotorpy_vehicle import RotorPyVehicle

    builder = DiagramBuilder()
    vehicle = builder.AddSystem(RotorPyVehicle(**vehicle_kwargs))
    breaks = np.arange(len(commands) + 1) * DT
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        breaks, np.vstack([commands, commands[-1:]]).T)))
    builder.Connect(source.get_output_port(), vehicle.GetInputPort("acceleration_command"))
    wind_source = builder.AddSystem(ConstantVectorSource(np.asarray(wind)))
    builder.Connect(wind_source.get_output_port(), vehicle.GetInputPort("wind"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta5",
                                         accuracy=accuracy, max_step_size=CONTROL_PERIOD),
                         simulator)
    context = vehicle.GetMyContextFromRoot(simulator.get_mutable_context())
    vehicle.SetState(context, vehicle.hover_state((0.0, 0.0, 1.0)))
    simulator.Initialize()
    states = [vehicle.GetRotorPyState(context)]
    for tick in range(1, int(round(duration / CONTROL_PERIOD)) + 1):
        simulator.AdvanceTo(tick * CONTROL_PERIOD)
        states.append(vehicle.GetRotorPyState(context))
    return np.array(states)


def _fly_rotorpy_loop(commands, wind, duration, initial, tolerance):
    """RotorPy's own loop (rotorpy.simulate's): SE3Control.update, then Multirotor.step
    over one controller period with solve_ivp, wind set before each step."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    multirotor = Multirotor(quad_params, integrator_kwargs={
        "method": "DOP853", "rtol": tolerance, "atol": tolerance})
    controller = SE3Control(quad_params)
    controller.kp_pos = np.array([0.0, 0.0, controller.kp_pos[2]])
    controller.kd_pos = np.array([0.0, 0.0, controller.kd_pos[2]])
    wind3 = np.array([wind[0], wind[1], 0.0])
    state = {"x": initial[0:3].copy(), "v": initial[3:6].copy(), "q": initial[6:10].copy(),
             "w": initial[10:13].copy(), "wind": wind3, "rotor_speeds": initial[13:].copy()}
    states = [initial.copy()]
    for tick in range(int(round(duration / CONTROL_PERIOD))):
        time = tick * CONTROL_PERIOD
        step = min(int(np.floor(time / DT + 1e-9)), len(commands) - 1)
        flat = {"x": np.array([0.0, 0.0, 1.0]), "x_dot": np.zeros(3),
                "x_ddot": np.array([*commands[step], 0.0]), "x_dddot": np.zeros(3),
                "x_ddddot": np.zeros(3), "yaw": 0.0, "yaw_dot": 0.0}
        control = controller.update(time, state, flat)
        state["wind"] = wind3
        state = multirotor.step(state, control, CONTROL_PERIOD)
        states.append(np.concatenate([state["x"], state["v"], state["q"], state["w"],
                                      state["rotor_speeds"]]))
    return np.array(states)


@pytest.mark.rotorpy
@pytest.mark.slow
def test_the_wrapper_matches_rotorpys_own_integration_over_5_s():
    _rotorpy()
    duration = 5.0
    times = np.arange(int(duration / DT)) * DT
    # Two sines per axis and a constant wind: tilts up to 0.12 rad, 4.5 m travelled.
    commands = np.stack([0.8 * np.sin(2 * np.pi * 0.5 * times)
                         + 0.3 * np.sin(2 * np.pi * 1.7 * times),
                         0.6 * np.cos(2 * np.pi * 0.8 * times) - 0.6], axis=1)
    wind = (0.3, -0.2)
    drake = _fly_time_based(dict(altitude=1.0, control_period=CONTROL_PERIOD), commands,
                            wind, duration, accuracy=1e-7)
    rotorpy = _fly_rotorpy_loop(commands, wind, duration, drake[0], tolerance=1e-9)
    assert np.max(np.linalg.norm(drake[-1, 0:2] - drake[0, 0:2])) > 4.0
    # Measured: 4.4e-9 m, 3.3e-9 m/s (RotorPy renormalizes its quaternion each step).
    assert np.max(np.abs(drake[:, 0:3] - rotorpy[:, 0:3])) < 1e-6
    assert np.max(np.abs(drake[:, 3:6] - rotorpy[:, 3:6])) < 1e-6


@pytest.mark.rotorpy
def test_a_constant_command_is_flown_after_the_lag_less_the_rotor_drag():
    _rotorpy()
    from rotorpy.vehicles.hummingbird_params import quad_params as p

    from drake_reach.rotorpy_vehicle import fly_commands

    command = np.array([0.5, -0.3])
    times, states = fly_commands(np.tile(command, (60, 1)), DT, accuracy=1e-5)
    velocity = states[:, 6:8]
    acceleration = np.diff(velocity, axis=0) / DT
    mean_velocity = 0.5 * (velocity[1:] + velocity[:-1])
    drag = 4 * p["k_d"] * np.sqrt(p["mass"] * 9.81 / (4 * p["k_eta"])) / p["mass"]
    # Right after the step the attitude loop has not tilted the vehicle yet.
    assert np.linalg.norm(acceleration[0]) < 0.1 * np.linalg.norm(command)
    # After the lag (its slowest pole is at -18 rad/s; 20 steps is 0.5 s) v' = u - c v,
    # c from RotorPy's file;
    # what is left is RotorPy's quadratic body drag and translational lift.
    settled = acceleration[20:] + drag * mean_velocity[20:]
    assert np.max(np.abs(settled - command)) < 0.01 * np.linalg.norm(command)
    assert np.max(np.abs(acceleration[10:] - command)) > 0.1   # drag is not negligible
    assert np.max(np.abs(states[:, 2] - 1.0)) < 1e-3            # altitude held
    # SE3Control holds its heading (b1 in the x-z plane), which for a tilt about both
    # axes is a ZYX psi of second order in the tilt, not 0.
    thrust = np.array([*command, 9.81]) / np.linalg.norm([*command, 9.81])
    side = np.cross(thrust, [1.0, 0.0, 0.0])
    heading = np.cross(side / np.linalg.norm(side), thrust)
    assert abs(states[-1, 5] - np.arctan2(heading[1], heading[0])) < 1e-5
