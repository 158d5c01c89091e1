import numpy as np
import pytest

from drake_reach.linear_model import LinearModel, expm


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
