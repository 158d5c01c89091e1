"""PidCascade (Fig. 2): gains from the linearization, closed-loop poles, tracking."""

import dataclasses

import numpy as np
import pytest

from pydrake.systems.framework import DiagramBuilder, OutputPortSelection
from pydrake.systems.primitives import ConstantVectorSource, Linearize

from drake_reach.cascade_flight import (fly_commands, square_manoeuvre_commands, square_path,
                            thrust_acceleration)
from drake_reach.cascade import (CascadeGains, PidCascade, cascade_pid_gains,
                                 count_saturated_samples, hover_input_gains)
from drake_reach.quadrotor import GRAVITY, QuadrotorParameters, QuadrotorPlant

HUMMINGBIRD = QuadrotorParameters.hummingbird()
DT = 1.0 / 40.0


def closed_loop(altitude=1.0, gains=None):
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant(HUMMINGBIRD))
    cascade = PidCascade.AddToBuilder(builder=builder, plant=plant, altitude=altitude,
                                      gains=gains)
    builder.ExportInput(cascade.GetInputPort("acceleration_command"), "a_des")
    wind = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.Connect(wind.get_output_port(), plant.GetInputPort("wind"))
    return builder.Build(), plant, cascade


def test_ports_and_wiring():
    diagram, plant, cascade = closed_loop()
    assert cascade.GetInputPort("acceleration_command").size() == 2
    assert cascade.GetInputPort("state").size() == 12
    assert cascade.GetOutputPort("rotor_speeds_squared").size() == 4
    assert cascade.GetOutputPort("rotor_saturation").size() == 4
    connections = {(source[0].get_name(), destination[0].get_name())
                   for destination, source in diagram.connection_map().items()}
    assert ("quadrotor", "pid_cascade") in connections
    assert ("pid_cascade", "quadrotor") in connections


def test_input_gains_come_from_the_hover_linearization():
    b = hover_input_gains(HUMMINGBIRD)
    I_xx, I_yy, I_zz = HUMMINGBIRD.inertia
    assert b["thrust"] == pytest.approx(1 / 0.5, rel=1e-12)
    assert b["roll"] == pytest.approx(1 / I_xx, rel=1e-12)
    assert b["pitch"] == pytest.approx(1 / I_yy, rel=1e-12)
    assert b["yaw"] == pytest.approx(1 / I_zz, rel=1e-12)
    assert b["tilt"] == pytest.approx((GRAVITY, -GRAVITY), rel=1e-12)
    kp, ki, kd = cascade_pid_gains(HUMMINGBIRD, CascadeGains())["attitude"]
    np.testing.assert_allclose(kp, [400 * I_xx, 400 * I_yy, 100 * I_zz], rtol=1e-12)
    np.testing.assert_allclose(kd, [40 * I_xx, 40 * I_yy, 20 * I_zz], rtol=1e-12)
    np.testing.assert_array_equal(ki, 0.0)
    kp, ki, kd = cascade_pid_gains(HUMMINGBIRD, CascadeGains())["altitude"]
    np.testing.assert_allclose([kp[0], ki[0], kd[0]], [0.5 * 48, 0.5 * 64, 0.5 * 12],
                               rtol=1e-12)


def test_closed_loop_poles_at_hover_are_the_placed_ones():
    gains = CascadeGains(attitude_frequency=18.0, yaw_frequency=7.0,
                         altitude_frequency=3.0, attitude_damping=0.8)
    diagram, plant, cascade = closed_loop(altitude=1.5, gains=gains)
    context = diagram.CreateDefaultContext()
    plant.SetState(plant.GetMyContextFromRoot(context), plant.hover_state((0.4, -0.3, 1.5)))
    diagram.GetInputPort("a_des").FixValue(context, [0.0, 0.0])
    linear = Linearize(diagram, context, output_port_index=OutputPortSelection.kNoOutput)
    poles = np.linalg.eigvals(linear.A())
    # Roll and pitch: s^2 + 2 (0.8)(18) s + 18^2; yaw: (s + 7)^2; altitude: (s + 3)^3.
    # x, y, v_x, v_y (open loop in x-y) and the attitude PID's unused integrals: 0.
    rp = np.roots([1.0, 2 * 0.8 * 18.0, 18.0**2])
    expected = np.concatenate([rp, rp, [-7.0, -7.0, -3.0, -3.0, -3.0], np.zeros(7)])
    assert np.sort_complex(poles).shape == (16,)
    # Repeated poles are ill-conditioned (a triple root moves by eps^(1/3)).
    for pole in expected:
        assert np.min(np.abs(poles - pole)) < 1e-4, (pole, np.sort_complex(poles))
    assert np.sum(np.abs(poles) < 1e-9) == 7


def test_constant_command_is_delivered_after_the_attitude_transient():
    command = np.array([0.3, -0.2])
    flight = fly_commands(np.tile(command, (120, 1)), DT, log_period=1.0 / 64)
    late = flight.times >= 1.0
    np.testing.assert_allclose(flight.accelerations()[late], np.tile(command, (late.sum(), 1)),
                               atol=1e-6)
    # The critically damped attitude loop lags by 2 zeta / omega_n = 0.1 s, so the
    # velocity at 3 s is u (3 - 0.1), to second order in the small tilt.
    np.testing.assert_allclose(flight.step_states[-1, 6:8] + flight.dt * command,
                               command * (3.0 - 0.1), rtol=2e-3)
    assert np.max(np.abs(flight.states[:, 2] - 1.0)) < 1e-9
    # Yaw moves a little while the vehicle tilts (psi' = (sin phi omega_y +
    # cos phi omega_z) / cos theta couples roll and pitch rates) and returns to 0.
    assert np.max(np.abs(flight.states[:, 5])) < 1e-3
    assert abs(flight.states[-1, 5]) < 1e-9


def test_square_manoeuvre_profile():
    path = square_path()
    for s, corner in zip(range(5), [(0, 0), (2, 0), (2, 2), (0, 2), (0, 0)]):
        np.testing.assert_allclose(path.value(s).ravel(), corner, atol=1e-12)
    np.testing.assert_allclose(path.derivative(2).value(0.0).ravel(), 0.0, atol=1e-9)
    np.testing.assert_allclose(path.derivative(2).value(4.0).ravel(), 0.0, atol=1e-9)
    commands = square_manoeuvre_commands(DT)
    # Double-integrating the commands exactly (ZOH) returns to (0, 0) at rest.
    velocity = np.cumsum(commands, axis=0) * DT
    assert np.abs(velocity[-1]).max() < 0.02
    assert np.linalg.norm(velocity, axis=1).max() == pytest.approx(0.75, abs=0.01)
    jumpy = square_manoeuvre_commands(DT, jump_size=0.3, seed=2)
    steps = np.linalg.norm(np.diff(jumpy - commands, axis=0), axis=1)
    big = steps[steps > 1e-12]
    assert big.max() <= 0.3 + 1e-12 and np.all(big[1:] >= 0.27)


def test_cascade_tracks_the_square_within_the_recommended_actuator_bound():
    """The measured e(t) = a_xy_true - u over the square manoeuvre (analysis/
    cascade_error.py): 0.0472 m/s^2 on the smooth square, inside the recommended
    N_a = 0.0035 I for step-free commands (radius 0.0592)."""
    flight = fly_commands(square_manoeuvre_commands(DT), DT, log_period=1.0 / 256)
    dense = np.linalg.norm(flight.acceleration_errors(), axis=1)
    after_steps = np.linalg.norm(flight.step_errors(), axis=1)
    sup = max(dense.max(), after_steps.max())
    assert 0.04 < sup < np.sqrt(0.0035)
    # And the vehicle flew the square: it passed near every corner at the set height.
    for corner in [(2, 0), (2, 2), (0, 2)]:
        assert np.min(np.linalg.norm(flight.states[:, :2] - corner, axis=1)) < 0.25
    assert np.max(np.abs(flight.states[:, 2] - 1.0)) < 1e-9
    assert count_saturated_samples(flight.rotor_saturation) == 0


def test_a_command_step_appears_whole_in_e_then_decays():
    commands = np.zeros((40, 2))
    commands[8:] = [0.0, 0.3]
    flight = fly_commands(commands, DT, log_period=1.0 / 256)
    errors = flight.step_errors()
    np.testing.assert_allclose(errors[8], [0.0, -0.3], atol=1e-9)
    # g(t) = (1 + w t) exp(-w t) with w = 20 at t = 0.2 s: 0.0916.
    np.testing.assert_allclose(errors[16], [0.0, -0.3 * 5.0 * np.exp(-4.0)], atol=2e-4)


def test_saturation_is_clipped_and_reported():
    flight = fly_commands(np.tile([25.0, 0.0], (8, 1)), DT, log_period=1.0 / 256)
    limit = HUMMINGBIRD.max_rotor_speed_squared()
    assert flight.rotor_speeds_squared.max() <= limit
    assert flight.rotor_speeds_squared.min() >= 0.0
    assert count_saturated_samples(flight.rotor_saturation) > 0
    # Wherever a clip is reported, some rotor sits exactly at a limit.
    rows = np.any(flight.rotor_saturation != 0, axis=1)
    at_limit = (flight.rotor_speeds_squared == limit) | (flight.rotor_speeds_squared == 0.0)
    assert np.all(np.any(at_limit[rows], axis=1))


def test_thrust_acceleration_matches_the_tilted_thrust():
    state = np.zeros(12)
    state[4] = 0.1  # pitch: thrust tilts toward +x
    hover = HUMMINGBIRD.hover_rotor_speed_squared()
    a = thrust_acceleration(state, [hover] * 4, HUMMINGBIRD)[0]
    np.testing.assert_allclose(a, [GRAVITY * np.sin(0.1), 0.0], atol=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError, match="altitude must be finite"):
        PidCascade(HUMMINGBIRD, altitude=float("nan"))
    with pytest.raises(ValueError, match="attitude_frequency must be > 0"):
        CascadeGains(attitude_frequency=-1.0)
    with pytest.raises(ValueError, match="moment_coefficient must be > 0"):
        PidCascade(dataclasses.replace(HUMMINGBIRD, moment_coefficient=0.0))
    with pytest.raises(ValueError, match="gains must be a CascadeGains"):
        PidCascade(HUMMINGBIRD, 1.0, gains={"attitude_frequency": 3})
    with pytest.raises(ValueError, match="commands must have shape"):
        fly_commands(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="rotor_saturation must have 4 rows"):
        count_saturated_samples(np.zeros((3, 5)))
