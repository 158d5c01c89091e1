"""The cascade-lag certificate the scheduler puts on every plan
(attitude_lag.lag_error_bound), checked against the nonlinear vehicle."""

import numpy as np
import pytest

import drake_reach
from drake_reach.cascade_flight import fly_commands
from drake_reach.attitude_lag import lag_error_bound
from drake_reach.cascade import CascadeGains
from drake_reach.settings import LAG_MARGIN, input_budget, jerk_limit
from drake_reach.scenario import load_scenario

DT = 1.0 / 40.0


def test_a_step_leaves_its_size_then_decays_like_the_critically_damped_loop():
    commands = np.zeros((40, 2))
    commands[10:] = [0.3, -0.4]   # a 0.5 m/s^2 step at k = 10
    bound = lag_error_bound(commands, DT, 20.0)
    assert np.all(bound[:10] == 0.0)
    lags = np.arange(30) * DT
    np.testing.assert_allclose(bound[10:], 0.5 * (1 + 20 * lags) * np.exp(-20 * lags))


def test_a_ramp_lags_by_about_a_tenth_of_a_second_times_its_jerk():
    jerk = 0.4
    ramp = np.outer(np.arange(400) * DT * jerk, [0.6, 0.8])
    # dt * sum_k g(k dt) -> 2 / omega_n + dt / 2 for small dt.
    assert lag_error_bound(ramp, DT, 20.0).max() == pytest.approx(
        jerk * (0.1 + DT / 2), rel=0.02)


def test_the_bound_covers_the_nonlinear_cascade():
    # A jerk-limited ramp, a hold, a reversal and a small step: the flown error
    # e(t) = a_true - u never exceeds the linear certificate by more than 1e-4.
    rng = np.random.default_rng(4)
    jerks = np.repeat(rng.uniform(-0.8, 0.8, size=(12, 2)), 20, axis=0)
    commands = np.cumsum(jerks * DT, axis=0)
    commands[120:] += [0.05, -0.03]
    flight = fly_commands(commands, DT, log_period=1.0 / 1024.0)
    error = np.linalg.norm(flight.acceleration_errors(), axis=1)
    bound = lag_error_bound(commands, DT, CascadeGains().attitude_frequency)
    step = np.minimum((flight.times / DT).astype(int), len(commands) - 1)
    assert error.max() > 0.02                      # the test flies a real lag
    assert np.all(error <= bound[step] + 1e-4)
    # The scheduler's margin covers the rest with room to spare.
    assert np.all(error <= LAG_MARGIN * bound[step])


def test_the_square_budget_splits_eta_u_and_sets_the_jerk_limit():
    square = load_scenario("square")
    allowance, injected = input_budget(square)
    assert allowance + injected == pytest.approx(np.sqrt(square.uncertainty.input[0, 0]))
    limit = jerk_limit(square, CascadeGains().attitude_frequency)
    ramp = np.outer(np.arange(400) * DT * limit, [1.0, 0.0])
    assert LAG_MARGIN * lag_error_bound(ramp, DT, 20.0).max() <= allowance


def test_bad_arguments():
    with pytest.raises(ValueError, match="commands must have shape"):
        lag_error_bound(np.zeros((3, 3)), DT, 20.0)
    with pytest.raises(ValueError, match="attitude_frequency must be > 0"):
        lag_error_bound(np.zeros((3, 2)), DT, 0.0)


def test_every_public_name_resolves():
    for name in drake_reach.__all__:
        assert getattr(drake_reach, name) is not None


def test_reach_tube_is_the_function_even_after_its_module_is_imported():
    import drake_reach.mission  # noqa: F401  (imports drake_reach.reach_tube)
    import drake_reach.reach_tube as module_by_path  # noqa: F401
    from drake_reach import reach_tube

    assert callable(reach_tube) and reach_tube.__name__ == "reach_tube"
