import math

import numpy as np
import pytest

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.minkowski import (family_member, minkowski_outer, outer_sum_direction,
                                   outer_sum_sdp, outer_sum_trace)


def random_shapes(rng, n, count, scales=(1e-3, 0.1, 1.0)):
    shapes = []
    for index in range(count):
        factor = rng.standard_normal((n, n)) * scales[index % len(scales)]
        shapes.append(factor @ factor.T)
    return shapes


def support_of_sum(shapes, directions):
    return sum(np.sqrt(np.einsum("ki,ij,kj->k", directions, Q, directions)) for Q in shapes)


def support(shape, directions):
    return np.sqrt(np.einsum("ki,ij,kj->k", directions, shape, directions))


def assert_contains_sum(bound, shapes, rng, relative=1e-12):
    directions = rng.standard_normal((20000, bound.shape[0]))
    needed = support_of_sum(shapes, directions)
    assert np.all(support(bound, directions) >= needed * (1.0 - relative))


@pytest.fixture(scope="module")
def cases():
    rng = np.random.default_rng(10)
    result = [random_shapes(rng, 2, 2), random_shapes(rng, 4, 3), random_shapes(rng, 4, 2)]
    # A degenerate summand (rank 1) and a position/velocity-like scaled pair.
    flat = np.zeros((4, 4))
    flat[0, 0] = 1.0
    result.append([flat, random_shapes(rng, 4, 1)[0]])
    return result


def test_every_closed_form_bound_contains_the_sum(cases):
    rng = np.random.default_rng(11)
    for shapes in cases:
        n = shapes[0].shape[0]
        weight = np.diag(np.r_[np.ones(2), 1e-6 * np.ones(n - 2)])
        for bound in (outer_sum_trace(shapes), outer_sum_trace(shapes, weight),
                      outer_sum_direction(shapes, rng.standard_normal(n))):
            assert_contains_sum(bound, shapes, rng)
        # Any member of the family, with any weights.
        for _ in range(5):
            assert_contains_sum(family_member(shapes, rng.random(len(shapes)) + 0.01), shapes, rng)


@pytest.mark.slow
def test_every_sdp_bound_contains_the_sum(cases):
    rng = np.random.default_rng(12)
    for shapes in cases:
        n = shapes[0].shape[0]
        assert_contains_sum(outer_sum_sdp(shapes, "trace"), shapes, rng)
        assert_contains_sum(outer_sum_sdp(shapes, "trace", np.diag(np.arange(1.0, n + 1))),
                            shapes, rng)
        assert_contains_sum(outer_sum_sdp(shapes, "trace", solver="scs"), shapes, rng)
        if np.linalg.matrix_rank(sum(shapes)) == n:
            assert_contains_sum(outer_sum_sdp(shapes, "volume"), shapes, rng)


def test_direction_bound_is_tight_along_its_direction(cases):
    rng = np.random.default_rng(13)
    for shapes in cases:
        l = rng.standard_normal(shapes[0].shape[0])
        bound = outer_sum_direction(shapes, l)
        assert support(bound, l[None])[0] == pytest.approx(
            support_of_sum(shapes, l[None])[0], rel=1e-13)


def test_closed_form_trace_is_the_minimum_of_the_family(cases):
    rng = np.random.default_rng(14)
    for shapes in cases:
        best = np.trace(outer_sum_trace(shapes))
        assert best == pytest.approx(sum(math.sqrt(np.trace(Q)) for Q in shapes)**2, rel=1e-13)
        for _ in range(50):
            assert np.trace(family_member(shapes, rng.random(len(shapes)) + 1e-3)) >= best * (
                1 - 1e-14)


def test_sdp_minimum_trace_equals_closed_form(cases):
    for shapes in cases:
        n = shapes[0].shape[0]
        weight = np.diag(np.r_[np.ones(2), 0.01 * np.ones(n - 2)])
        for w in (None, weight):
            closed = outer_sum_trace(shapes, w)
            sdp, info = outer_sum_sdp(shapes, "trace", w, return_info=True)
            w_matrix = np.eye(n) if w is None else w
            assert np.sum(w_matrix * sdp) == pytest.approx(np.sum(w_matrix * closed), rel=1e-6)
            # The solver's own Q fell short of the certified member by at most its
            # tolerance (relative to the size of the answer).
            assert info["inflation"] <= 1e-6 * np.max(np.abs(closed))
            np.testing.assert_allclose(np.sum(info["tau"]), 1.0, rtol=1e-12)


def test_sdp_trace_is_the_closed_form_for_any_anisotropy():
    # The theorem of docs/reachability.md, section 3: with a positive definite
    # weight the SDP's unique minimizer is the closed-form member, whatever the
    # summands (random rotations, aspect ratios up to 1e3, ranks 1-4).
    rng = np.random.default_rng(17)
    for _ in range(6):
        shapes = []
        for rank in rng.integers(1, 5, size=rng.integers(2, 6)):
            factor = rng.standard_normal((4, rank)) * np.geomspace(1e-3, 1.0, 4)[
                rng.permutation(4)][:, None]
            shapes.append(factor @ factor.T)
        weight = np.diag(np.r_[1.0, 1.0, 1e-6, 1e-6])
        closed = outer_sum_trace(shapes, weight)
        sdp = outer_sum_sdp(shapes, "trace", weight)
        assert np.sum(weight * sdp) >= np.sum(weight * closed) * (1 - 1e-12)
        assert np.sum(weight * sdp) <= np.sum(weight * closed) * (1 + 1e-7)
        np.testing.assert_allclose(sdp[:2, :2], closed[:2, :2], rtol=1e-3,
                                   atol=1e-4 * np.max(np.abs(closed[:2, :2])))


def _largest_projected(shape):
    return np.linalg.eigvalsh(shape[:2, :2])[-1]


def test_sdp_radius_is_the_closed_form_exactly_when_the_condition_holds():
    # min lambda_max(P Q P^T): its optimum is the closed-form trace member when
    # every summand's position block is a multiple of I (isotropic) or of one
    # matrix (proportional); otherwise it is smaller, and the member it picks
    # still contains the sum.
    rng = np.random.default_rng(18)
    projection = np.diag([1.0, 1.0, 0.0, 0.0])
    weight = np.diag([1.0, 1.0, 1e-6, 1e-6])
    block = np.array([[2.0, 0.6], [0.6, 0.5]])
    for kind in ("isotropic", "proportional", "anisotropic"):
        shapes = []
        for scale in (1e-3, 0.1, 1.0):
            velocity = random_shapes(rng, 2, 1)[0]
            position = {"isotropic": np.eye(2), "proportional": block,
                        "anisotropic": random_shapes(rng, 2, 1)[0]}[kind]
            shapes.append(np.block([[scale * position, np.zeros((2, 2))],
                                    [np.zeros((2, 2)), velocity]]))
        radius = outer_sum_sdp(shapes, "radius", projection)
        closed = outer_sum_trace(shapes, weight)
        assert_contains_sum(radius, shapes, rng)
        ratio = _largest_projected(radius) / _largest_projected(closed)
        if kind == "anisotropic":
            assert ratio < 1 - 1e-3
        else:
            assert ratio == pytest.approx(1.0, abs=1e-7)


def test_sdp_minimum_volume_beats_every_closed_form_member(cases):
    rng = np.random.default_rng(15)
    for shapes in cases:
        n = shapes[0].shape[0]
        if np.linalg.matrix_rank(sum(shapes)) < n:
            with pytest.raises(ValueError, match="full-rank"):
                outer_sum_sdp(shapes, "volume")
            continue
        volume = np.linalg.det(outer_sum_sdp(shapes, "volume"))
        members = [outer_sum_trace(shapes), outer_sum_trace(shapes, np.diag(np.arange(1.0, n + 1)))]
        members += [outer_sum_direction(shapes, rng.standard_normal(n)) for _ in range(10)]
        members += [family_member(shapes, rng.random(len(shapes)) + 1e-3) for _ in range(200)]
        if len(shapes) == 2:  # the whole one-parameter family (1 + 1/p) Q1 + (1 + p) Q2
            for p in np.geomspace(1e-3, 1e3, 400):
                members.append((1 + 1 / p) * shapes[0] + (1 + p) * shapes[1])
        smallest = min(np.linalg.det(m) for m in members)
        assert volume <= smallest * (1 + 1e-9)


def test_two_summand_family_matches_p_parametrization():
    rng = np.random.default_rng(16)
    Q1, Q2 = random_shapes(rng, 3, 2)
    p = 0.7
    np.testing.assert_allclose(family_member([Q1, Q2], [p / (1 + p), 1 / (1 + p)]),
                               (1 + 1 / p) * Q1 + (1 + p) * Q2, rtol=1e-14)
    # Minimum trace: p = sqrt(tr Q1 / tr Q2).
    p_best = math.sqrt(np.trace(Q1) / np.trace(Q2))
    np.testing.assert_allclose(outer_sum_trace([Q1, Q2]), (1 + 1 / p_best) * Q1 + (1 + p_best) * Q2,
                               rtol=1e-13)


def test_minkowski_outer_on_ellipsoids():
    a = Ellipsoid.ball([1.0, 0.0], 1.0)
    b = Ellipsoid.ball([0.0, 2.0], 2.0)
    for method in ("trace", "sdp_trace", "sdp_volume"):
        result = minkowski_outer([a, b], method=method)
        np.testing.assert_allclose(result.center, [1.0, 2.0])
        # Two balls sum to a ball of radius 3: every bound here is that ball.
        np.testing.assert_allclose(result.shape, 9.0 * np.eye(2), rtol=1e-6)
    result = minkowski_outer([a, b], method="direction", direction=[1.0, 0.0])
    assert result.support([1.0, 0.0]) == pytest.approx(1.0 + 3.0, rel=1e-13)
    # Zero summands are skipped.
    np.testing.assert_allclose(outer_sum_trace([np.zeros((2, 2)), np.eye(2)]), np.eye(2))


@pytest.mark.parametrize("call, match", [
    (lambda: outer_sum_trace([]), "at least one"),
    (lambda: outer_sum_trace([np.eye(2), np.eye(3)]), "expected 2x2"),
    (lambda: outer_sum_trace([np.eye(2), [[1.0, 2.0], [0.0, 1.0]]]), "symmetric"),
    (lambda: outer_sum_trace([np.eye(2)], weight=-np.eye(2)), "positive semidefinite"),
    (lambda: outer_sum_direction([np.eye(2)], [0.0, 0.0]), "nonzero"),
    (lambda: outer_sum_sdp([np.eye(2)], "area"), "objective"),
    (lambda: outer_sum_sdp([np.eye(2)], solver="mosek"), "solver"),
    (lambda: outer_sum_sdp([np.eye(2)], "radius", 2.0 * np.eye(2)), "projection"),
    (lambda: family_member([np.eye(2), np.eye(2)], [1.0, 0.0]), "alphas"),
    (lambda: minkowski_outer([Ellipsoid.ball([0.0], 1.0)], method="best"), "method"),
    (lambda: minkowski_outer([Ellipsoid.ball([0.0], 1.0), Ellipsoid.ball([0.0, 0.0], 1.0)]),
     "dimension"),
    (lambda: minkowski_outer([np.eye(2)]), "Ellipsoid"),
])
def test_bad_arguments(call, match):
    with pytest.raises(ValueError, match=match):
        call()
