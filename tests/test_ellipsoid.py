import math

import numpy as np
import pytest

from drake_reach.ellipsoid import (Ellipsoid, max_distance_in_eigenbasis,
                                   min_distance_in_eigenbasis)


def random_ellipsoid(rng, n, rank=None):
    factor = rng.standard_normal((n, n))
    if rank is not None:
        factor[:, rank:] = 0.0
    return Ellipsoid(rng.standard_normal(n), factor @ factor.T)


def boundary_2d(ellipsoid, count=200_000):
    """Dense points on the boundary of a 2-D ellipsoid (reference for the exact
    distances)."""
    angle = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    values, vectors = np.linalg.eigh(ellipsoid.shape)
    factor = vectors * np.sqrt(np.maximum(values, 0.0))
    return ellipsoid.center + np.stack([np.cos(angle), np.sin(angle)], axis=1) @ factor.T


# ----- construction and validation ----------------------------------------------------

def test_scalar_shape_means_scaled_identity_and_ball():
    e = Ellipsoid([1.0, 2.0, 3.0], 4.0)
    np.testing.assert_array_equal(e.shape, 4.0 * np.eye(3))
    b = Ellipsoid.ball([1.0, 2.0, 3.0], 2.0)
    np.testing.assert_array_equal(b.shape, e.shape)
    assert b.dim == 3


def test_immutable():
    e = Ellipsoid([0.0, 0.0], np.eye(2))
    with pytest.raises(ValueError):
        e.center[0] = 1.0
    with pytest.raises(ValueError):
        e.shape[0, 0] = 2.0
    with pytest.raises(AttributeError):
        e.center = np.zeros(2)
    # The constructor copies: changing the caller's array does not change the set.
    shape = np.eye(2)
    e2 = Ellipsoid([0.0, 0.0], shape)
    shape[0, 0] = 9.0
    assert e2.shape[0, 0] == 1.0


@pytest.mark.parametrize("center, shape, match", [
    ([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]], "symmetric"),
    ([0.0, 0.0], [[1.0, 0.0], [0.0, -1e-3]], "positive semidefinite"),
    ([0.0, np.nan], np.eye(2), "finite"),
    ([0.0, 0.0], [[1.0, np.inf], [np.inf, 1.0]], "finite"),
    ([0.0, 0.0], np.eye(3), "2x2"),
    ([0.0, 0.0], -1.0, ">= 0"),
    ([[0.0, 0.0]], np.eye(2), "dimension"),
    ("abc", np.eye(2), "numeric"),
])
def test_bad_arguments(center, shape, match):
    with pytest.raises(ValueError, match=match):
        Ellipsoid(center, shape)


def test_psd_tolerance_accepts_rounding_negative_eigenvalue():
    shape = np.diag([1.0, -1e-13])
    e = Ellipsoid([0.0, 0.0], shape)
    assert e.semi_axes()[1] == 0.0


# ----- membership, maps, support ------------------------------------------------------

def test_contains_vectorized_and_degenerate():
    e = Ellipsoid([1.0, 0.0], np.diag([4.0, 1.0]))
    assert e.contains([3.0, 0.0]) is True
    assert e.contains([3.0 + 1e-6, 0.0]) is False
    result = e.contains(np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 1.1], [-1.0, 0.0]]))
    np.testing.assert_array_equal(result, [True, True, False, True])
    flat = Ellipsoid([0.0, 0.0], np.diag([1.0, 0.0]))  # the segment [-1, 1] x {0}
    np.testing.assert_array_equal(
        flat.contains(np.array([[0.5, 0.0], [0.5, 1e-3], [1.5, 0.0]])), [True, False, False])
    point = Ellipsoid([2.0, 3.0], 0.0)
    assert point.contains([2.0, 3.0]) and not point.contains([2.0, 3.001])
    with pytest.raises(ValueError, match="points"):
        e.contains([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="tol"):
        e.contains([1.0, 0.0], tol=-1.0)


def test_affine_project_and_support():
    rng = np.random.default_rng(1)
    e = random_ellipsoid(rng, 4)
    M = rng.standard_normal((3, 4))
    b = rng.standard_normal(3)
    image = e.affine(M, b)
    np.testing.assert_allclose(image.center, M @ e.center + b, rtol=1e-14)
    np.testing.assert_allclose(image.shape, M @ e.shape @ M.T, rtol=1e-13, atol=1e-14)
    projection = e.project((2, 0))
    np.testing.assert_array_equal(projection.center, e.center[[2, 0]])
    np.testing.assert_array_equal(projection.shape, e.shape[np.ix_([2, 0], [2, 0])])
    # The support function bounds every point and is attained on the boundary.
    directions = rng.standard_normal((50, 4))
    support = e.support(directions)
    points = e.sample(5000, rng, boundary=True)
    assert np.all(points @ directions.T <= support[None, :] + 1e-12)
    for l, h in zip(directions[:5], support[:5]):
        maximizer = e.center + e.shape @ l / math.sqrt(l @ e.shape @ l)
        assert l @ maximizer == pytest.approx(h, rel=1e-13)
    assert isinstance(e.support(directions[0]), float)
    with pytest.raises(ValueError, match="dims"):
        e.project((0, 0))
    with pytest.raises(ValueError, match="dims"):
        e.project((4,))
    with pytest.raises(ValueError, match="columns"):
        e.affine(np.eye(3))


def test_semi_axes_and_volume():
    e = Ellipsoid([0.0, 0.0, 0.0], np.diag([9.0, 1.0, 4.0]))
    np.testing.assert_allclose(e.semi_axes(), [3.0, 2.0, 1.0])
    lengths, directions = e.principal_axes()
    np.testing.assert_allclose(np.abs(directions[:, 0]), [1.0, 0.0, 0.0])
    assert e.volume() == pytest.approx(4.0 / 3.0 * math.pi * 6.0, rel=1e-14)
    assert Ellipsoid.ball([0.0, 0.0], 2.0).volume() == pytest.approx(4.0 * math.pi)
    assert Ellipsoid([0.0, 0.0], np.diag([1.0, 0.0])).volume() == 0.0


# ----- exact distances ----------------------------------------------------------------

def test_max_distance_analytic_including_hard_case():
    e = Ellipsoid([0.0, 0.0], np.diag([4.0, 1.0]))
    assert e.max_distance([0.0, 0.0]) == pytest.approx(2.0, rel=1e-14)  # hard case
    # On the minor axis (hard case): F^2 = l2 + a^2 l2 / (l2 - l1) = 4 + 0.25 * 4 / 3.
    assert e.max_distance([0.0, 0.5]) == pytest.approx(math.sqrt(4.0 + 1.0 / 3.0), rel=1e-14)
    # On the major axis: the far vertex.
    assert e.max_distance([0.7, 0.0]) == pytest.approx(2.7, rel=1e-14)
    ball = Ellipsoid.ball([1.0, 1.0], 0.5)
    assert ball.max_distance([1.0, 1.0]) == pytest.approx(0.5, rel=1e-14)
    assert ball.max_distance([4.0, 5.0]) == pytest.approx(5.5, rel=1e-14)


def test_distance_analytic_and_degenerate():
    e = Ellipsoid([0.0, 0.0], np.diag([4.0, 1.0]))
    assert e.distance([3.0, 0.0]) == pytest.approx(1.0, rel=1e-14)
    assert e.distance([0.0, -3.0]) == pytest.approx(2.0, rel=1e-14)
    assert e.distance([0.5, 0.5]) == 0.0
    segment = Ellipsoid([0.0, 0.0], np.diag([1.0, 0.0]))
    np.testing.assert_allclose(segment.distance(np.array([[0.5, 2.0], [3.0, 4.0]])),
                               [2.0, math.hypot(2.0, 4.0)], rtol=1e-14)
    np.testing.assert_allclose(segment.max_distance(np.array([[0.5, 2.0]])),
                               [math.hypot(1.5, 2.0)], rtol=1e-14)
    point = Ellipsoid([1.0, 1.0], 0.0)
    assert point.distance([4.0, 5.0]) == pytest.approx(5.0)
    assert point.max_distance([4.0, 5.0]) == pytest.approx(5.0)


@pytest.mark.slow
def test_distances_match_dense_boundary_in_2d():
    rng = np.random.default_rng(2)
    worst = 0.0
    for trial in range(30):
        e = random_ellipsoid(rng, 2)
        if trial % 3 == 0:  # nearly round and very eccentric shapes
            e = Ellipsoid(e.center, np.diag([1.0, 1.0 + 1e-9]) if trial % 2 else
                          np.diag([1e-4, 3.0]))
        boundary = boundary_2d(e)
        points = e.center + 3.0 * rng.standard_normal((20, 2))
        points[:3] = e.center + 0.01 * rng.standard_normal((3, 2))  # near the center
        gaps = np.linalg.norm(boundary[None, :, :] - points[:, None, :], axis=2)
        reference_max = gaps.max(axis=1)
        reference_min = np.where(e.contains(points), 0.0, gaps.min(axis=1))
        exact_max, exact_min = e.max_distance(points), e.distance(points)
        # Exact values bound the sampled ones, within the sampling resolution.
        assert np.all(exact_max >= reference_max - 1e-12)
        assert np.all(exact_min <= reference_min + 1e-12)
        worst = max(worst, np.max(exact_max - reference_max), np.max(reference_min - exact_min))
    assert worst < 1e-6


def test_distances_in_higher_dimensions_are_attained():
    rng = np.random.default_rng(3)
    for n in (3, 4):
        for rank in (n, n - 1):
            e = random_ellipsoid(rng, n, rank)
            points = e.center + 2.0 * rng.standard_normal((40, n))
            closest = e.closest_point(points)
            assert np.all(e.contains(closest, tol=1e-9))
            np.testing.assert_allclose(np.linalg.norm(points - closest, axis=1),
                                       e.distance(points), rtol=1e-12, atol=1e-14)
            # No sampled point of the set is closer, or farther than max_distance.
            samples = e.sample(20000, rng)
            gaps = np.linalg.norm(samples[None] - points[:, None], axis=2)
            assert np.all(gaps.min(axis=1) >= e.distance(points) - 1e-12)
            assert np.all(gaps.max(axis=1) <= e.max_distance(points) + 1e-12)
            # The optimality condition: the farthest point is where the dual bound
            # meets the primal value (checked through the batched solver's output).
            values, vectors = np.linalg.eigh(e.shape)
            local = (points - e.center) @ vectors
            distance, farthest = max_distance_in_eigenbasis(
                np.broadcast_to(np.maximum(values, 0), local.shape), local)
            positive = values > 1e-12 * values[-1]
            normalized = np.sum(farthest[:, positive]**2 / values[positive], axis=1)
            np.testing.assert_allclose(normalized, 1.0, rtol=1e-9)


def test_batched_solvers_accept_many_rows():
    rng = np.random.default_rng(4)
    values = np.sort(rng.random((500, 2)), axis=1)
    offsets = 2.0 * rng.standard_normal((500, 2))
    distance, closest = min_distance_in_eigenbasis(values, offsets)
    outside = np.sum(offsets**2 / values, axis=1) > 1
    np.testing.assert_allclose(np.sum(closest[outside]**2 / values[outside], axis=1), 1.0,
                               rtol=1e-10)
    assert np.all(distance[~outside] == 0.0)


# ----- sampling and Drake conversion -------------------------------------------------

def test_uniform_sampling_in_solid_and_on_boundary():
    rng = np.random.default_rng(5)
    e = Ellipsoid([1.0, -1.0, 0.5], np.diag([4.0, 1.0, 0.25]))
    solid = e.sample(40000, rng)
    assert np.all(e.contains(solid))
    # Uniform: the fraction inside the concentric copy scaled by s is s^3.
    values = e.normalized_distance(solid)
    for s in (0.5, 0.8):
        assert np.mean(values <= s**2) == pytest.approx(s**3, abs=0.01)
    surface = e.sample(1000, rng, boundary=True)
    np.testing.assert_allclose(e.normalized_distance(surface), 1.0, rtol=1e-12)
    flat = Ellipsoid([0.0, 0.0], np.diag([1.0, 0.0]))
    points = flat.sample(2000, rng)
    assert np.all(points[:, 1] == 0.0) and np.mean(np.abs(points[:, 0]) <= 0.5) == pytest.approx(
        0.5, abs=0.05)
    assert e.sample(0, rng).shape == (0, 3)
    with pytest.raises(ValueError, match="count"):
        e.sample(-1, rng)
    with pytest.raises(ValueError, match="rng"):
        e.sample(3, 42)


def test_hyperellipsoid_round_trip():
    from pydrake.geometry.optimization import Hyperellipsoid
    rng = np.random.default_rng(6)
    e = random_ellipsoid(rng, 3)
    h = e.to_hyperellipsoid()
    assert isinstance(h, Hyperellipsoid)
    back = Ellipsoid.from_hyperellipsoid(h)
    np.testing.assert_allclose(back.shape, e.shape, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(back.center, e.center)
    inside = e.sample(20, rng)
    assert all(h.PointInSet(p, 1e-9) for p in inside)
    outside = e.center + 1.01 * (e.sample(20, rng, boundary=True) - e.center)
    assert not any(h.PointInSet(p, 1e-12) for p in outside)
    with pytest.raises(ValueError, match="full-rank"):
        Ellipsoid([0.0, 0.0], np.diag([1.0, 0.0])).to_hyperellipsoid()
    with pytest.raises(ValueError, match="unbounded"):
        Ellipsoid.from_hyperellipsoid(Hyperellipsoid(np.array([[1.0, 0.0]]), np.zeros(2)))
    with pytest.raises(ValueError, match="Hyperellipsoid"):
        Ellipsoid.from_hyperellipsoid("not a set")


def test_copies_pickles_and_drake_values_share_or_rebuild_the_value():
    import copy
    import pickle

    from pydrake.common.value import AbstractValue
    e = Ellipsoid([1.0, 2.0], [[2.0, 0.5], [0.5, 1.0]])
    assert copy.copy(e) is e and copy.deepcopy(e) is e
    restored = pickle.loads(pickle.dumps(e))
    np.testing.assert_array_equal(restored.shape, e.shape)
    np.testing.assert_array_equal(restored.center, e.center)
    # Drake's AbstractValue.Clone deep-copies Python values (an immutable value
    # that refused to be copied would break every port carrying it).
    assert AbstractValue.Make(e).Clone().get_value() is e
