import numpy as np
import pytest

from drake_reach.linear_model import LinearModel, expm, linear_response


def test_double_integrator_matrices():
    model = LinearModel.double_integrator(drag=(0.1, 0.2))
    np.testing.assert_array_equal(model.B, [[0, 0], [0, 0], [1, 0], [0, 1]])
    np.testing.assert_array_equal(model.G, [[1, 0], [0, 1], [0.1, 0], [0, 0.2]])
    np.testing.assert_array_equal(model.A[:2, 2:], np.eye(2))
    np.testing.assert_array_equal(model.C, np.eye(4))


def test_zoh_of_double_integrator_is_exact():
    dt = 0.025
    Ad, Bd, Gd = LinearModel.double_integrator(drag=(0.1, 0.2)).discretize(dt)
    np.testing.assert_allclose(Ad, np.eye(4) + np.eye(4, k=2) * dt, atol=1e-15)
    np.testing.assert_allclose(Bd, np.vstack([0.5 * dt**2 * np.eye(2), dt * np.eye(2)]), atol=1e-15)
    np.testing.assert_allclose(
        Gd, np.vstack([np.diag([dt + 0.05 * dt**2, dt + 0.1 * dt**2]), np.diag([0.1, 0.2]) * dt]),
        atol=1e-15)


@pytest.mark.slow
def test_zoh_for_non_nilpotent_a_matches_fine_integration():
    # A damped oscillator: A is not nilpotent, so a truncated series would be wrong.
    model = LinearModel(A=[[0.0, 1.0], [-4.0, -0.3]], B=[[0.0], [1.0]], G=[[0.0], [0.5]],
                        C=[[1.0, 0.0]])
    dt = 0.7
    Ad, Bd, Gd = model.discretize(dt)
    # Reference: fine RK4 of x' = A x + B with x(0) = 0 gives Bd; of x' = A x, x(0) = e_i gives Ad.
    def rk4(f, x, steps=20000):
        h = dt / steps
        for _ in range(steps):
            k1 = f(x); k2 = f(x + h / 2 * k1); k3 = f(x + h / 2 * k2); k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x
    A = model.A
    np.testing.assert_allclose(rk4(lambda x: A @ x, np.eye(2)), Ad, atol=1e-10)
    np.testing.assert_allclose(rk4(lambda x: A @ x + model.B, np.zeros((2, 1))), Bd, atol=1e-10)
    np.testing.assert_allclose(rk4(lambda x: A @ x + model.G, np.zeros((2, 1))), Gd, atol=1e-10)


def test_expm_of_rotation():
    angle = 40.0  # large norm: exercises scaling and squaring
    result = expm(np.array([[0.0, -angle], [angle, 0.0]]))
    np.testing.assert_allclose(result, [[np.cos(angle), -np.sin(angle)],
                                        [np.sin(angle), np.cos(angle)]], atol=1e-11)


def test_bad_model_and_step():
    with pytest.raises(ValueError, match="A must be square"):
        LinearModel(A=np.zeros((2, 3)), B=np.zeros((2, 1)), G=np.zeros((2, 1)), C=np.eye(2))
    with pytest.raises(ValueError, match="B must have shape"):
        LinearModel(A=np.zeros((2, 2)), B=np.zeros((3, 1)), G=np.zeros((2, 1)), C=np.eye(2))
    with pytest.raises(ValueError, match="drag must be finite"):
        LinearModel.double_integrator(drag=(np.nan, 0.0))
    with pytest.raises(ValueError, match="dt must be > 0"):
        LinearModel.double_integrator().discretize(0.0)


def test_models_hash_by_value():
    assert LinearModel.double_integrator((0.1, 0.1)) == LinearModel.double_integrator((0.1, 0.1))
    assert len({LinearModel.double_integrator((0.1, 0.1)),
                LinearModel.double_integrator((0.1, 0.1))}) == 1


def test_damping_and_the_two_wind_readings():
    drift = LinearModel.double_integrator(drag=(0.1, 0.2), damping=(0.45, 0.3))
    np.testing.assert_array_equal(drift.A[2:, 2:], np.diag([-0.45, -0.3]))
    np.testing.assert_array_equal(drift.G, [[1, 0], [0, 1], [0.1, 0], [0, 0.2]])
    force = LinearModel.double_integrator(damping=(0.45, 0.3), wind="force")
    np.testing.assert_array_equal(force.G, [[0, 0], [0, 0], [0.45, 0], [0, 0.3]])
    # Air-relative drag: a wind equal to the vehicle's velocity leaves no force.
    v = np.array([0.7, -0.2])
    np.testing.assert_allclose((force.A @ np.r_[0, 0, v] + force.G @ v)[2:], 0.0)
    # No damping is the paper's model, byte for byte (the same cache keys).
    paper = LinearModel(A=np.eye(4, k=2), B=np.vstack([np.zeros((2, 2)), np.eye(2)]),
                        G=np.vstack([np.eye(2), np.diag([0.1, 0.2])]), C=np.eye(4))
    assert LinearModel.double_integrator(drag=(0.1, 0.2), damping=(0.0, 0.0)) == paper


def test_zoh_of_the_damped_model_is_exact():
    c, dt = np.array([0.45, 0.3]), 0.1
    Ad, Bd, Gd = LinearModel.double_integrator(damping=c, wind="force").discretize(dt)
    decay = np.exp(-c * dt)
    np.testing.assert_allclose(Ad[2:, 2:], np.diag(decay), rtol=1e-14)
    np.testing.assert_allclose(Ad[:2, 2:], np.diag((1 - decay) / c), rtol=1e-14)
    # From rest under a held u: v(dt) = (1 - e^{-c dt}) / c u and
    # p(dt) = (dt - (1 - e^{-c dt}) / c) / c u.
    np.testing.assert_allclose(Bd[2:], np.diag((1 - decay) / c), rtol=1e-14)
    np.testing.assert_allclose(Bd[:2], np.diag((dt - (1 - decay) / c) / c), rtol=1e-12)
    np.testing.assert_allclose(Gd, Bd @ np.diag(c), rtol=1e-12)


@pytest.mark.parametrize("arguments, match", [
    (dict(damping=(-0.1, 0.0)), "damping must be >= 0"),
    (dict(damping=(0.1, np.inf)), "damping must be finite"),
    (dict(wind="gust"), "wind must be one of"),
    (dict(wind="force"), "damping must be > 0 on an axis"),
    (dict(wind="force", damping=(0.4, 0.4), drag=(0.1, 0.1)), "drag must be"),
])
def test_bad_damping_and_wind(arguments, match):
    with pytest.raises(ValueError, match=match):
        LinearModel.double_integrator(**arguments)


def _looped(transition, input_matrix, initial, inputs):
    z, states = np.asarray(initial, dtype=float), [np.asarray(initial, dtype=float)]
    for u in inputs:
        z = transition @ z + input_matrix @ u
        states.append(z)
    return np.array(states)


@pytest.mark.parametrize("size, steps", [(8, 0), (8, 1), (8, 300), (4, 600), (10, 257)])
def test_linear_response_is_the_step_recursion(size, steps):
    rng = np.random.default_rng(size + steps)
    transition = np.eye(size) + 0.05 * rng.normal(size=(size, size))
    input_matrix = rng.normal(size=(size, 2))
    initial, inputs = rng.normal(size=size), rng.normal(size=(steps, 2))
    expected = _looped(transition, input_matrix, initial, inputs)
    got = linear_response(transition, input_matrix, initial, inputs)
    assert got.shape == (steps + 1, size)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * max(1, abs(expected).max()))
    np.testing.assert_allclose(linear_response(transition, input_matrix, initial, inputs,
                                               rows=3), expected[:, :3], rtol=0,
                               atol=1e-12 * max(1, abs(expected).max()))


def test_linear_response_grows_its_cache_and_keeps_decoupled_axes_apart():
    # The lagged double integrator is axis-decoupled: x's input never moves y.
    from drake_reach.attitude_lag import as_lag_model, lagged_discretization
    Ad, Bd = lagged_discretization(LinearModel.double_integrator(), 0.025,
                                   as_lag_model(20.0))
    inputs = np.zeros((700, 2))
    inputs[:, 0] = np.sin(np.arange(700) / 30.0)
    short = linear_response(Ad, Bd, np.zeros(len(Ad)), inputs[:50])
    long = linear_response(Ad, Bd, np.zeros(len(Ad)), inputs)      # past the cached 256
    expected = _looped(Ad, Bd, np.zeros(len(Ad)), inputs)
    np.testing.assert_allclose(long, expected, rtol=0, atol=1e-12 * abs(expected).max())
    np.testing.assert_allclose(short, long[:51], rtol=0, atol=1e-15)
    assert not long[:, [1, 3]].any()
