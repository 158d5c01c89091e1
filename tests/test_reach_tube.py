import math

import numpy as np
import pytest

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel, expm
from drake_reach.reach_tube import (DEFAULT_METHOD, METHODS, ReachTube, clear_cache,
                                    noise_gramian, reach_tube, step_noise_shapes)

from helpers import DT, signal_classes, simulate, transition
GAUSS_NODES, GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)


def paper_case(steps, drag=(0.1, 0.2), wind_center=(0.1, 0.05)):
    model = LinearModel.double_integrator(drag=drag)
    times = DT * np.arange(steps)
    inputs = np.stack([0.8 * np.sin(1.3 * times), 0.5 * np.cos(0.7 * times)], axis=1)
    initial = Ellipsoid([0.2, -0.1, 1.0, 0.3], np.diag([0.02, 0.01, 0.03, 0.02])**2)
    disturbance = Ellipsoid(wind_center, 0.05**2 * np.eye(2))
    return model, initial, inputs, 0.054**2 * np.eye(2), disturbance


# ----- simulation of the exact continuous system ---------------------------------------


def between_sample_gauge(tube, k, fraction, positions, directions):
    """max over directions of (l.(p - center)) / (support of the between-sample set
    (1 - lam) E_k (+) lam E_{k+1} (+) B(delta_k) minus its center's part); <= 1
    for points in the set (a lower bound of the gauge for sampled directions)."""
    c = (1 - fraction) * tube.centers[k, :2] + fraction * tube.centers[k + 1, :2]
    q0, q1 = tube.shapes[k, :2, :2], tube.shapes[k + 1, :2, :2]
    reach = ((1 - fraction) * np.sqrt(np.einsum("li,ij,lj->l", directions, q0, directions))
             + fraction * np.sqrt(np.einsum("li,ij,lj->l", directions, q1, directions))
             + tube.interpolation_error[k])
    return np.max(((positions - c) @ directions.T) / reach[None, :], axis=1)


@pytest.mark.slow
def test_monte_carlo_soundness_at_and_between_samples():
    """>= 5,000 exact continuous-time trajectories stay in the default tube at every
    sample and every sub-sample time (report: worst normalized values)."""
    steps, substeps, per_class = 40, 8, 1300
    model, initial, inputs, input_shape, disturbance = paper_case(steps)
    tube = reach_tube(model, initial, inputs, DT, input_shape, disturbance)
    rng = np.random.default_rng(20)
    x0, eta, wind, labels = signal_classes(rng, model, initial, inputs, DT, substeps,
                                           input_shape, disturbance, per_class)
    assert x0.shape[0] >= 5000
    states = simulate(model, x0, inputs, DT, substeps, eta, wind)
    # At the samples: (x - c)^T X^-1 (x - c) <= 1.
    worst_sample = np.zeros(x0.shape[0])
    for k in range(steps + 1):
        offset = states[:, k * substeps] - tube.centers[k]
        worst_sample = np.maximum(worst_sample, np.einsum(
            "mi,ij,mj->m", offset, np.linalg.inv(tube.shapes[k]), offset))
    # Between samples: the position set of next_check, and the interpolation error.
    angles = np.linspace(0.0, 2.0 * np.pi, 256, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    worst_between = np.zeros(x0.shape[0])
    worst_remainder = 0.0
    for k in range(steps):
        p0, p1 = states[:, k * substeps, :2], states[:, (k + 1) * substeps, :2]
        for j in range(1, substeps):
            fraction = j / substeps
            p = states[:, k * substeps + j, :2]
            worst_between = np.maximum(worst_between, between_sample_gauge(
                tube, k, fraction, p, directions))
            remainder = np.linalg.norm(p - ((1 - fraction) * p0 + fraction * p1), axis=1)
            worst_remainder = max(worst_remainder,
                                  np.max(remainder) / tube.interpolation_error[k])
    report = {label: (float(np.max(worst_sample[labels == label])),
                      float(np.max(worst_between[labels == label]))) for label in set(labels)}
    print(f"\nMonte Carlo ({x0.shape[0]} trajectories, {steps} steps x {substeps}): worst "
          f"(x-c)^T X^-1 (x-c) at samples / between-sample gauge by class: {report}; worst "
          f"|p - interpolation| / delta_k = {worst_remainder:.3f}")
    assert np.max(worst_sample) <= 1.0 + 1e-9
    assert np.max(worst_between) <= 1.0 + 1e-9
    assert worst_remainder <= 1.0
    # The adversarial trajectories reach the boundary: the tube is not vacuous.
    assert report["adversarial"][0] > 0.9


def test_tightness_position_semi_axes_within_ten_percent():
    """Every position semi-axis of the default 200-set tube is within 10% of the exact
    support of the true reachable set in the same direction (quadrature of
    h(l) = h_X0(Phi^T l) + int sqrt(l^T M(tau) l) dtau)."""
    steps = 200
    model = LinearModel.double_integrator(drag=(0.1, 0.1))
    initial = Ellipsoid([0.0, 0.0, 1.0, 0.0], 0.001**2)  # the paper's eta_x
    input_shape = 0.054**2 * np.eye(2)  # the paper's eta_u
    disturbance = Ellipsoid([0.0, 0.0], 0.05**2 * np.eye(2))
    tube = reach_tube(model, initial, np.zeros((steps, 2)), DT, input_shape, disturbance)
    # Time-to-go nodes: 8 Gauss points on each step [m dt, (m+1) dt].
    tau = ((np.arange(steps)[:, None] + 0.5 * (GAUSS_NODES[None, :] + 1.0)) * DT).ravel()
    weights = np.tile(0.5 * DT * GAUSS_WEIGHTS, steps)
    phis = np.array([transition(model, t) for t in tau])
    noise_rows = np.einsum("tij,jk->tik", phis, model.B)  # Phi B
    wind_rows = np.einsum("tij,jk->tik", phis, model.G)
    worst, smallest = 0.0, np.inf
    for k in range(1, steps + 1):
        lengths, axes = tube.position(k).principal_axes()
        phi_k = transition(model, k * DT)
        nodes = slice(0, k * GAUSS_NODES.size)  # tau in [0, t_k]
        for length, axis in zip(lengths, axes.T):
            L = np.r_[axis, 0.0, 0.0]
            pulled = phi_k.T @ L
            exact = math.sqrt(pulled @ initial.shape @ pulled)
            b = np.einsum("tij,i->tj", noise_rows[nodes], L)
            g = np.einsum("tij,i->tj", wind_rows[nodes], L)
            exact += np.sum(weights[nodes] * (
                np.sqrt(np.einsum("ti,ij,tj->t", b, input_shape, b))
                + np.sqrt(np.einsum("ti,ij,tj->t", g, disturbance.shape, g))))
            ratio = length / exact
            worst, smallest = max(worst, ratio), min(smallest, ratio)
    print(f"\nTightness: position semi-axis / exact support, 200 sets: worst {worst:.5f}, "
          f"smallest {smallest:.7f}")
    assert smallest >= 1.0 - 1e-9  # sound along the axes too
    assert worst <= 1.10


def test_centers_match_recursion_with_exact_discretization():
    steps = 200
    model, initial, inputs, input_shape, _ = paper_case(steps)
    Ad, Bd, Gd = model.discretize(DT)
    zero_centred = Ellipsoid([0.0, 0.0], 0.05**2 * np.eye(2))
    tube = reach_tube(model, initial, inputs, DT, input_shape, zero_centred, method="trace")
    nominal = [initial.center]
    for u in inputs:
        nominal.append(Ad @ nominal[-1] + Bd @ u)
    np.testing.assert_allclose(tube.centers, nominal, rtol=0, atol=1e-12)
    drifting = Ellipsoid([0.1, 0.05], 0.05**2 * np.eye(2))
    tube = reach_tube(model, initial, inputs, DT, input_shape, drifting, method="trace")
    drifted = [initial.center]
    for u in inputs:
        drifted.append(Ad @ drifted[-1] + Bd @ u + Gd @ drifting.center)
    np.testing.assert_allclose(tube.centers, drifted, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tube.times, 0.0 + DT * np.arange(steps + 1), rtol=1e-15)


def test_gramian_and_one_step_bound():
    model = LinearModel.double_integrator(drag=(0.1, 0.2))
    U = np.array([[0.003, 0.001], [0.001, 0.002]])
    gramian = noise_gramian(model, DT, model.B, U)
    s = 0.5 * DT * (GAUSS_NODES + 1.0)
    reference = sum(w * transition(model, t) @ model.B @ U @ model.B.T @ transition(model, t).T
                    for t, w in zip(s, 0.5 * DT * GAUSS_WEIGHTS))
    np.testing.assert_allclose(gramian, reference, rtol=1e-12, atol=1e-20)
    # For the double integrator the Gramian is known in closed form.
    closed = np.block([[DT**3 / 3 * U, DT**2 / 2 * U], [DT**2 / 2 * U, DT * U]])
    np.testing.assert_allclose(gramian, closed, rtol=1e-12, atol=1e-20)
    # W = dt * Gramian bounds the exact support of the one-step Aumann integral.
    w_eta, w_d = step_noise_shapes(model, DT, U, 0.05**2 * np.eye(2))
    rng = np.random.default_rng(21)
    for shape, matrix, signal in ((w_eta, model.B, U), (w_d, model.G, 0.05**2 * np.eye(2))):
        for l in rng.standard_normal((200, 4)):
            exact = sum(w * math.sqrt(max(
                l @ transition(model, t) @ matrix @ signal @ matrix.T @ transition(model, t).T
                @ l, 0.0)) for t, w in zip(s, 0.5 * DT * GAUSS_WEIGHTS))
            assert math.sqrt(l @ shape @ l) >= exact * (1 - 1e-12)


def test_interpolation_error_formula():
    model = LinearModel.double_integrator(drag=(0.1, 0.2))
    inputs = np.array([[3.0, 4.0], [0.0, 0.0]])
    disturbance = Ellipsoid([0.3, 0.0], 0.04 * np.eye(2))  # |d - d_c| <= 0.2
    tube = reach_tube(model, Ellipsoid(np.zeros(4), 0.0), inputs, DT, 0.01 * np.eye(2),
                      disturbance, method="trace")
    # |p''| smooth part <= |u + K d_c| + |eta| + |K (d - d_c)|; p' jumps by |d - d_c|.
    smooth = np.linalg.norm(inputs + np.array([0.1 * 0.3, 0.0]), axis=1) + 0.1 + 0.2 * 0.2
    np.testing.assert_allclose(tube.interpolation_error, smooth * DT**2 / 8 + DT / 2 * 0.2,
                               rtol=1e-14)


@pytest.mark.slow
def test_all_methods_sound_and_sdp_matches_closed_form():
    steps = 60
    model, initial, inputs, input_shape, disturbance = paper_case(steps)
    tubes = {method: reach_tube(model, initial, inputs, DT, input_shape, disturbance,
                                method=method) for method in METHODS}
    # SDP and closed form solve the same problem (family (F), position trace / trace).
    for sdp, closed in (("sdp_position_trace", "position_trace"), ("sdp_trace", "trace")):
        a, b = tubes[sdp].shapes, tubes[closed].shapes
        block = slice(0, 2) if "position" in sdp else slice(0, 4)
        np.testing.assert_allclose(np.trace(a[:, block, block], axis1=1, axis2=2),
                                   np.trace(b[:, block, block], axis1=1, axis2=2), rtol=1e-4)
    # Every method's sets contain the exact reachable set: support >= exact support.
    rng = np.random.default_rng(22)
    tau = ((np.arange(steps)[:, None] + 0.5 * (GAUSS_NODES[None, :] + 1.0)) * DT).ravel()
    weights = np.tile(0.5 * DT * GAUSS_WEIGHTS, steps)
    phis = np.array([transition(model, t) for t in tau])
    for k in (1, 7, 30, 60):
        nodes = slice(0, k * GAUSS_NODES.size)
        for L in rng.standard_normal((20, 4)):
            pulled = transition(model, k * DT).T @ L
            b = np.einsum("tij,jk,i->tk", phis[nodes], model.B, L)
            g = np.einsum("tij,jk,i->tk", phis[nodes], model.G, L)
            exact = math.sqrt(pulled @ initial.shape @ pulled) + np.sum(weights[nodes] * (
                np.sqrt(np.einsum("ti,ij,tj->t", b, input_shape, b))
                + np.sqrt(np.einsum("ti,ij,tj->t", g, disturbance.shape, g))))
            for method, tube in tubes.items():
                assert math.sqrt(L @ tube.shapes[k] @ L) >= exact * (1 - 1e-9), method


def test_cache_reuses_shapes_and_prefixes():
    clear_cache()
    model, initial, inputs, input_shape, disturbance = paper_case(30)
    first = reach_tube(model, initial, inputs, DT, input_shape, disturbance, method="trace")
    again = reach_tube(model, initial, inputs * 2.0, DT, input_shape, disturbance,
                       method="trace")
    assert again.shapes is first.shapes  # the shapes do not depend on the inputs
    short = reach_tube(model, initial, inputs[:3], DT, input_shape, disturbance,
                       method="trace", start_time=1.5)
    assert len(short) == 4 and np.shares_memory(short.shapes, first.shapes)
    np.testing.assert_array_equal(short.shapes, first.shapes[:4])
    np.testing.assert_allclose(short.times, 1.5 + DT * np.arange(4))
    longer = reach_tube(model, initial, np.vstack([inputs, inputs]), DT, input_shape,
                        disturbance, method="trace")
    np.testing.assert_allclose(longer.shapes[:31], first.shapes, rtol=1e-15)
    other = reach_tube(model, Ellipsoid(initial.center, 2.0 * initial.shape), inputs, DT,
                       input_shape, disturbance, method="trace")
    assert not np.allclose(other.shapes[5], first.shapes[5])
    # A scalar input shape means s I and shares the configuration of the matrix.
    scalar = reach_tube(model, initial, inputs, DT, 0.054**2, disturbance, method="trace")
    np.testing.assert_array_equal(scalar.shapes, first.shapes)


def test_one_step_tube_and_accessors():
    model, initial, inputs, input_shape, disturbance = paper_case(1)
    tube = reach_tube(model, initial, inputs, DT, input_shape, disturbance)
    assert DEFAULT_METHOD == "position_trace"   # the SDP's optimum, in closed form
    assert len(tube) == 2 and tube.times.shape == (2,) and tube.centers.shape == (2, 4)
    assert tube.shapes.shape == (2, 4, 4) and tube.interpolation_error.shape == (1,)
    np.testing.assert_array_equal(tube[0].shape, initial.shape)
    np.testing.assert_array_equal(tube[-1].center, tube.centers[1])
    np.testing.assert_array_equal(tube.position(1).shape, tube.shapes[1, :2, :2])
    np.testing.assert_array_equal(tube.velocity(1).center, tube.centers[1, 2:])
    with pytest.raises(ValueError, match="out of range"):
        tube[2]
    with pytest.raises(ValueError, match="integer"):
        tube[0.5]
    with pytest.raises(AttributeError):
        tube.dt = 1.0
    with pytest.raises(ValueError):
        tube.centers[0, 0] = 1.0
    # The public constructor validates.
    rebuilt = ReachTube(tube.times, tube.centers, tube.shapes, tube.dt, tube.interpolation_error)
    np.testing.assert_array_equal(rebuilt.shapes, tube.shapes)
    with pytest.raises(ValueError, match="interpolation_error"):
        ReachTube(tube.times, tube.centers, tube.shapes, tube.dt, [-1.0])


@pytest.mark.parametrize("change, match", [
    (dict(model="double integrator"), "model"),
    (dict(initial=Ellipsoid(np.zeros(2), 1.0)), "initial"),
    (dict(inputs=np.zeros((5, 3))), "inputs"),
    (dict(inputs=np.zeros((0, 2))), "inputs"),
    (dict(inputs=np.full((5, 2), np.nan)), "inputs"),
    (dict(dt=0.0), "dt"),
    (dict(dt=-0.1), "dt"),
    (dict(input_shape=-np.eye(2)), "input_shape"),
    (dict(input_shape=np.eye(3)), "input_shape"),
    (dict(disturbance=Ellipsoid(np.zeros(3), 1.0)), "disturbance"),
    (dict(method="best"), "method"),
    (dict(start_time=np.inf), "start_time"),
])
def test_bad_arguments(change, match):
    model, initial, inputs, input_shape, disturbance = paper_case(5)
    arguments = dict(model=model, initial=initial, inputs=inputs, dt=DT,
                     input_shape=input_shape, disturbance=disturbance, method="trace")
    arguments.update(change)
    with pytest.raises(ValueError, match=match):
        reach_tube(**arguments)


def test_copies_and_pickles():
    import copy
    import pickle

    from pydrake.common.value import AbstractValue
    model, initial, inputs, input_shape, disturbance = paper_case(10)
    tube = reach_tube(model, initial, inputs, DT, input_shape, disturbance, method="trace")
    assert copy.deepcopy(tube) is tube and AbstractValue.Make(tube).Clone().get_value() is tube
    restored = pickle.loads(pickle.dumps(tube))
    for name in ("times", "centers", "shapes", "interpolation_error"):
        np.testing.assert_array_equal(getattr(restored, name), getattr(tube, name))
    np.testing.assert_array_equal(restored._position.eigenvalues, tube._position.eigenvalues)


# ----- models whose position is not a double integrator (P A A != 0) ---------------------

DAMPING = (0.45, 0.3)   # 1/s: RotorPy's rotor drag is about 0.45 (issue 21)


def damped_case(wind, steps=40):
    model = LinearModel.double_integrator(drag=(0.1, 0.2) if wind == "drift" else (0, 0),
                                          damping=DAMPING, wind=wind)
    times = DT * np.arange(steps)
    inputs = np.stack([0.8 * np.sin(1.3 * times), 0.5 * np.cos(0.7 * times)], axis=1)
    initial = Ellipsoid([0.2, -0.1, 1.0, 0.6], np.diag([0.02, 0.01, 0.03, 0.02])**2)
    return model, initial, inputs, 0.06**2 * np.eye(2), Ellipsoid([0.3, -0.2], 0.1**2 * np.eye(2))


def held_class(rng, initial, input_shape, disturbance, count, total):
    """eta_u and the wind on their boundaries, held along one random direction for the
    whole flight (with x0 on the initial set's boundary along it)."""
    aims = rng.normal(size=(count, 2))
    aims /= np.linalg.norm(aims, axis=1, keepdims=True)

    def boundary(shape, aim):
        return aim @ shape / np.sqrt(np.einsum("mi,ij,mj->m", aim, shape, aim))[:, None]
    x0 = initial.center + boundary(initial.shape, np.hstack([aims, aims]))
    eta = np.repeat(boundary(input_shape, aims)[:, None], total, axis=1)
    wind = disturbance.center + np.repeat(boundary(disturbance.shape, aims)[:, None], total,
                                          axis=1)
    return x0, eta, wind


def fly_against(tube, model, initial, inputs, input_shape, disturbance, substeps, seed):
    """Flies the Monte Carlo classes (and the held one) on ``model`` exactly and
    returns (worst sample gauge, its depth after t_0, worst between-sample gauge,
    worst |p - chord| / delta_k, the states)."""
    rng = np.random.default_rng(seed)
    x0, eta, wind, _ = signal_classes(rng, model, initial, inputs, DT, substeps, input_shape,
                                      disturbance, 150)
    held = held_class(rng, initial, input_shape, disturbance, 150, inputs.shape[0] * substeps)
    x0, eta, wind = (np.concatenate([a, b]) for a, b in zip((x0, eta, wind), held))
    states = simulate(model, x0, inputs, DT, substeps, eta, wind)
    gauges = np.array([np.einsum("mi,ij,mj->m", states[:, k * substeps] - tube.centers[k],
                                 np.linalg.inv(tube.shapes[k]),
                                 states[:, k * substeps] - tube.centers[k])
                       for k in range(len(tube))])
    angles = np.linspace(0.0, 2.0 * np.pi, 256, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    between = remainder = 0.0
    for k in range(len(tube) - 1):
        p0, p1 = states[:, k * substeps, :2], states[:, (k + 1) * substeps, :2]
        for j in range(1, substeps):
            fraction = j / substeps
            p = states[:, k * substeps + j, :2]
            between = max(between, float(np.max(between_sample_gauge(
                tube, k, fraction, p, directions))))
            chord = (1 - fraction) * p0 + fraction * p1
            remainder = max(remainder, float(np.max(np.linalg.norm(p - chord, axis=1)))
                            / tube.interpolation_error[k])
    return gauges.max(), gauges[1:].max(), between, remainder, states


@pytest.mark.parametrize("wind", ["drift", "force"])
def test_damped_tube_holds_adversarial_flights_and_the_undamped_one_does_not(wind):
    # Lemma 1 for velocity damping: x0 on the initial set's boundary, eta_u and the
    # wind on their balls' boundaries (switching inside steps, bang-bang, held along
    # one direction, and along the support directions), flown exactly on the damped
    # model (8 sub-steps per step): every sample in tube[k], every point between
    # samples in the between-sample set, the chord error within delta_k.
    model, initial, inputs, input_shape, disturbance = damped_case(wind)
    tube = reach_tube(model, initial, inputs, DT, input_shape, disturbance)
    worst, depth, between, remainder, states = fly_against(
        tube, model, initial, inputs, input_shape, disturbance, 8, seed=31)
    print(f"\ndamped ({wind}): worst sample gauge {worst:.6f} (after t_0 {depth:.4f}), "
          f"between {between:.4f}, |p - chord| / delta {remainder:.3f}")
    assert worst <= 1.0 + 1e-9 and between <= 1.0 + 1e-9 and remainder <= 1.0
    assert depth > 0.9          # the worst flights reach the boundary: not vacuous
    # The same tube without the damping term in A (same G) is escaped.
    undamped = LinearModel(A=LinearModel.double_integrator().A, B=model.B, G=model.G,
                           C=model.C)
    plain = reach_tube(undamped, initial, inputs, DT, input_shape, disturbance)
    offsets = states[:, ::8] - plain.centers[None]
    escapes = np.einsum("mki,kij,mkj->mk", offsets, np.linalg.inv(plain.shapes), offsets) > 1
    print(f"undamped tube: {escapes.mean():.0%} of the samples escape")
    assert escapes.mean() > 0.5


def test_the_between_sample_bound_counts_the_damping_of_a_coasting_vehicle():
    # Hovering commands at 1 m/s: the only curvature of p is the damping's -c v,
    # which a P A A = 0 bound would not see; the chord error leaves such a delta
    # and stays within the tube's.
    model = LinearModel.double_integrator(damping=DAMPING, wind="force")
    initial = Ellipsoid([0.0, 0.0, 1.0, -0.8], 1e-6 * np.eye(4))
    inputs = np.zeros((20, 2))
    input_shape, disturbance = 0.005**2 * np.eye(2), Ellipsoid(np.zeros(2), 0.01**2 * np.eye(2))
    tube = reach_tube(model, initial, inputs, DT, input_shape, disturbance)
    _, _, between, remainder, states = fly_against(
        tube, model, initial, inputs, input_shape, disturbance, 16, seed=32)
    assert between <= 1.0 + 1e-9 and remainder <= 1.0
    # Without the state's term: |P A B|_U + |P A G|_D only (the P A A = 0 formula).
    position = np.eye(4)[:2]
    blind = ((0.005 + max(DAMPING) * 0.01) * DT**2 / 8 + 0.0)
    chords = [np.linalg.norm(states[:, k * 16 + 8, :2]
                             - 0.5 * (states[:, k * 16, :2] + states[:, (k + 1) * 16, :2]),
                             axis=1).max() for k in range(20)]
    assert np.allclose(position @ model.G, 0.0) and max(chords) > 2 * blind


def test_a_general_lti_model_keeps_lemma_1_between_samples():
    # Coupled springs and dampers with a wind that also drifts the position: no
    # structure the bound could lean on (P A A, P B, P G all nonzero).
    stiffness, damping = np.array([[2.0, 0.5], [0.5, 1.0]]), np.array([[0.3, 0.1], [0.0, 0.2]])
    model = LinearModel(A=np.block([[np.zeros((2, 2)), np.eye(2)], [-stiffness, -damping]]),
                        B=np.vstack([0.1 * np.eye(2), np.eye(2)]),
                        G=np.array([[0.5, 0.0], [0.0, 0.5], [0.2, 0.1], [0.0, 0.3]]),
                        C=np.eye(4))
    _, initial, inputs, input_shape, disturbance = damped_case("drift", steps=30)
    tube = reach_tube(model, initial, inputs, DT, input_shape, disturbance)
    worst, depth, between, remainder, _ = fly_against(
        tube, model, initial, inputs, input_shape, disturbance, 8, seed=33)
    assert worst <= 1.0 + 1e-9 and between <= 1.0 + 1e-9 and remainder <= 1.0
    assert depth > 0.9


# ----- the SDP and its closed form (docs/reachability.md, section 3) -----------------------

def _assert_the_closed_form_is_the_sdp(configuration):
    from sdp_objectives import compare_methods

    axes, high, low, _, _ = compare_methods(*configuration)
    # The same optimum to solver tolerance (the objective is flat there, so the
    # semi-axes carry the square root of that tolerance), and the closed form is
    # the minimum: never above the SDP's member by more than the tolerance.
    assert high <= 1e-7 and low >= -1e-9 and axes <= 1e-4, (axes, high, low)


@pytest.mark.slow
def test_the_closed_form_is_the_sdp_on_every_built_in_configuration():
    from sdp_objectives import built_in_configurations

    for name, *configuration in built_in_configurations():
        _assert_the_closed_form_is_the_sdp(configuration)


@pytest.mark.slow
def test_the_closed_form_is_the_sdp_on_random_anisotropic_configurations():
    from sdp_objectives import random_configuration

    rng = np.random.default_rng(24)
    for _ in range(4):
        _assert_the_closed_form_is_the_sdp(random_configuration(rng, steps=25))
