"""Self-triggered scheduling, eqs. 4-6 of Sec. V-A, in continuous time.

``next_check`` finds the first step ``[t_k, t_{k+1}]`` of a reach tube on which the
position set could touch an obstacle (t_c, eq. 4) or leave the corridor of
half-width lambda_d around the plan (t_d, eq. 5), and returns the next check time
(eq. 6) as the **last safe sample**: Lemma 1 holds on the closed interval
``[t_s, next_time]`` for every instant, not only at samples.

Between samples (``reach_tube`` module doc) the position at ``t = t_k + lam dt``
lies in ``(1 - lam) E_k (+) lam E_{k+1} (+) B(delta_k)`` with ``E_k`` the position
set at t_k. Hence, on step k:

- Deviation. With the plan linearly interpolated between its samples (or within
  ``rho = plan_acceleration_bound dt^2 / 8`` of that when a bound on
  ``|p_tau''|`` is given), ``|p(t) - p_tau(t)| <= (1 - lam) |p_k - p_tau,k| +
  lam |p_{k+1} - p_tau,k+1| + delta_k + rho``, so the step is safe when
  ``max(F_k, F_{k+1}) + delta_k + rho <= lambda_d`` with ``F_k`` the exact farthest
  distance from ``p_tau(t_k)`` to E_k (``Ellipsoid.max_distance``).
- Collision. For any unit l, the distance from an obstacle center o to that set
  is at least ``(1 - lam)(l.o - h_k(l)) + lam (l.o - h_{k+1}(l)) - delta_k >=
  min(l.o - h_k(l), l.o - h_{k+1}(l)) - delta_k`` (h: support functions). The
  step is safe when this exceeds ``radius + vehicle_radius`` for one of the
  directions tried: the center direction and the exact closest-point directions
  of the two endpoint sets (which make the bound exact at the samples).

Cheap sound bounds prune first: the position set at t_k lies in the ball of radius
``r_k = sqrt(lam_max)`` around c_k, so ``|o - m_k| - |c_{k+1} - c_k|/2 -
max(r_k, r_{k+1}) - delta_k`` (m_k the midpoint of the centers) bounds the
collision distance from below and ``max(|p_tau - c| + r) + delta_k + rho`` the
deviation from above; only steps that fail these go to the exact tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_reach.ellipsoid import max_distance_in_eigenbasis, min_distance_in_eigenbasis
from drake_reach.reach_tube import ReachTube
from drake_reach.validation import as_finite_array, as_positive

REASONS = ("collision", "deviation", "horizon")

# Exact tests run on the first candidates in chunks of this many (then all the
# rest): only the first unsafe step matters.
_CHUNK = 16

# Relative slack added to exact bounds, for the rounding of the secular solves.
_ROUNDING = 1e-12


@dataclass(frozen=True)
class CheckDecision:
    """The scheduling decision of eq. 6.

    Attributes:
        collision_time: t_c (eq. 4): start of the first step ``[t_k, t_{k+1}]``
            whose position set may hit an obstacle; None if none in the tube.
        deviation_time: t_d (eq. 5): start of the first step on which the
            position may be farther than lambda_d from the plan; None if none or
            liveness is off.
        next_time: t_{s+1} (eq. 6), the last safe sample: ``min(t_c, t_d)`` or the
            tube's last time. ``next_time == tube.times[0]`` means even the first
            step is unsafe (a forced check).
        reason: "collision", "deviation" (ties go to collision) or "horizon".
        forced: True when even the first step is unsafe (``next_time`` is the
            tube's first time).
    """

    collision_time: float | None
    deviation_time: float | None
    next_time: float
    reason: str
    forced: bool = False


def _as_obstacles(obstacles):
    array = as_finite_array("obstacles", obstacles)
    if array.ndim == 1 and array.size == 0:
        return np.zeros((0, 2)), np.zeros(0)
    if array.ndim != 2 or array.shape[1] not in (2, 3):
        raise ValueError(
            f"obstacles must have shape (n, 2) (points) or (n, 3) (discs [x, y, radius]), "
            f"got {array.shape}")
    if array.shape[1] == 3:
        if np.any(array[:, 2] < 0):
            raise ValueError(f"obstacles radii must be >= 0, got {array[:, 2]}")
        return array[:, :2], array[:, 2]
    return array, np.zeros(array.shape[0])


def next_check(tube: ReachTube, plan, obstacles, deviation_bound, vehicle_radius=0.0,
               liveness: bool = True, plan_acceleration_bound=None) -> CheckDecision:
    """The next check time t_{s+1} of eq. 6 from t_c (eq. 4) and t_d (eq. 5).

    Args:
        tube: a ``ReachTube`` from ``reach_tube`` (times t_s = t_0 < ... < t_N).
        plan: (N+1, 2) planned positions p_tau(t_k) at the tube's times. Between
            samples the plan is taken as their linear interpolation unless
            ``plan_acceleration_bound`` is given.
        obstacles: (n, 2) points or (n, 3) discs [x, y, radius] (n may be 0).
        deviation_bound: lambda_d > 0.
        vehicle_radius: added to every obstacle radius (>= 0).
        liveness: test the deviation from the plan (eq. 5) too.
        plan_acceleration_bound: an upper bound on |p_tau''| between samples, or
            None for the linear interpolation.

    Returns:
        the ``CheckDecision``; Lemma 1 holds on ``[t_s, next_time]``.
    """
    if not isinstance(tube, ReachTube):
        raise ValueError(f"tube must be a ReachTube, got {tube!r}")
    count = tube.times.shape[0]
    plan = as_finite_array("plan", plan, shape=(count, 2))
    centers, radii = _as_obstacles(obstacles)
    deviation_bound = as_positive("deviation_bound", deviation_bound)
    vehicle_radius = as_positive("vehicle_radius", vehicle_radius, allow_zero=True)
    if not isinstance(liveness, (bool, np.bool_)):
        raise ValueError(f"liveness must be a bool, got {liveness!r}")
    plan_slack = 0.0
    if plan_acceleration_bound is not None:
        plan_slack = as_positive("plan_acceleration_bound", plan_acceleration_bound,
                                 allow_zero=True) * tube.dt**2 / 8.0
    steps = count - 1
    collision = _first_collision(tube, centers, radii + vehicle_radius) if steps else None
    deviation = None
    if liveness and steps:
        deviation = _first_deviation(tube, plan, deviation_bound, plan_slack)
    times = tube.times
    if collision is None and deviation is None:
        return CheckDecision(None, None, float(times[-1]), "horizon")
    if deviation is None or (collision is not None and collision <= deviation):
        first, reason = collision, "collision"
    else:
        first, reason = deviation, "deviation"
    return CheckDecision(
        None if collision is None else float(times[collision]),
        None if deviation is None else float(times[deviation]),
        float(times[first]), reason, first == 0)


def _first_deviation(tube, plan, deviation_bound, plan_slack):
    """Index of the first step that may leave the corridor, or None."""
    position = tube._position
    offset = plan - tube.centers[:, :2]
    distance = np.sqrt(np.einsum("ki,ki->k", offset, offset))
    farthest = distance + position.radius  # an upper bound of F_k
    slack = tube.interpolation_error + plan_slack
    cheap = np.maximum(farthest[:-1], farthest[1:]) + slack
    candidates = np.flatnonzero(cheap > deviation_bound)
    if candidates.size == 0:
        return None
    for chunk in _chunks(candidates):
        samples = np.union1d(chunk, chunk + 1)
        local = np.einsum("kij,ki->kj", position.eigenvectors[samples], offset[samples])
        exact, _ = max_distance_in_eigenbasis(position.eigenvalues[samples], local)
        exact = exact * (1.0 + _ROUNDING) + _ROUNDING * distance[samples]
        bound = np.empty(plan.shape[0])
        bound[samples] = exact
        unsafe = np.maximum(bound[chunk], bound[chunk + 1]) + slack[chunk] > deviation_bound
        if np.any(unsafe):
            return int(chunk[np.argmax(unsafe)])
    return None


def _first_collision(tube, obstacle_centers, clearances):
    """Index of the first step whose swept position set may hit an obstacle, or None."""
    if obstacle_centers.shape[0] == 0:
        return None
    position = tube._position
    centers = tube.centers[:, :2]
    delta = tube.interpolation_error
    midpoints = 0.5 * (centers[:-1] + centers[1:])
    half = centers[1:] - centers[:-1]
    half_length = 0.5 * np.sqrt(np.einsum("ki,ki->k", half, half))
    reach = half_length + np.maximum(position.radius[:-1], position.radius[1:]) + delta
    # |o - m_k|^2 for all (k, i) by one matrix product.
    squared = (np.einsum("ki,ki->k", midpoints, midpoints)[:, None]
               - 2.0 * midpoints @ obstacle_centers.T
               + np.einsum("ki,ki->k", obstacle_centers, obstacle_centers)[None, :])
    threshold = reach[:, None] + clearances[None, :]
    steps_index, obstacle_index = np.nonzero(squared <= threshold**2)
    if steps_index.size == 0:
        return None
    for chunk in _chunks(np.arange(steps_index.size)):
        k = steps_index[chunk]
        i = obstacle_index[chunk]
        unsafe = _collision_possible(position, centers, delta, obstacle_centers[i],
                                     clearances[i], k)
        if np.any(unsafe):
            return int(k[np.argmax(unsafe)])
    return None


def _collision_possible(position, centers, delta, points, clearances, k):
    """For candidate pairs (step k, obstacle point, clearance): True unless a
    supporting direction certifies the step safe (module doc)."""
    blocks = position.blocks
    c0, c1 = centers[k], centers[k + 1]
    q0, q1 = blocks[k], blocks[k + 1]

    def unit(vectors):
        norm = np.sqrt(np.einsum("mi,mi->m", vectors, vectors))
        return vectors / np.where(norm > 0, norm, 1.0)[:, None], norm > 0

    slack = delta[k] + clearances
    scale = _ROUNDING * (1.0 + np.abs(points).sum(axis=1) + np.abs(c0).sum(axis=1))
    # Tier 1: the direction from the midpoint of the centers to the obstacle.
    direction, valid = unit(points - 0.5 * (c0 + c1))
    best = np.where(valid, _margin_subset(direction, points, c0, c1, q0, q1), -np.inf)
    open_pairs = best - scale <= slack
    if not np.any(open_pairs):
        return open_pairs
    # Tier 2: the exact closest-point directions of both endpoint sets.
    index = np.flatnonzero(open_pairs)
    for sample in (k[index], k[index] + 1):
        vectors = position.eigenvectors[sample]
        local = np.einsum("mij,mi->mj", vectors, points[index] - centers[sample])
        _, closest = min_distance_in_eigenbasis(position.eigenvalues[sample], local)
        away = np.einsum("mij,mj->mi", vectors, local - closest)
        direction, valid = unit(away)
        value = np.full(index.size, -np.inf)
        if np.any(valid):
            sub = np.flatnonzero(valid)
            value[sub] = _margin_subset(direction[sub], points[index[sub]], c0[index[sub]],
                                        c1[index[sub]], q0[index[sub]], q1[index[sub]])
        best[index] = np.maximum(best[index], value)
    return best - scale <= slack


def _margin_subset(direction, points, c0, c1, q0, q1):
    """``min(l.o - h_0(l), l.o - h_1(l))`` row by row, for unit directions l."""
    quadratic0 = np.einsum("mi,mij,mj->m", direction, q0, direction)
    quadratic1 = np.einsum("mi,mij,mj->m", direction, q1, direction)
    along = np.einsum("mi,mi->m", direction, points)
    gap0 = along - np.einsum("mi,mi->m", direction, c0) - np.sqrt(np.maximum(quadratic0, 0))
    gap1 = along - np.einsum("mi,mi->m", direction, c1) - np.sqrt(np.maximum(quadratic1, 0))
    return np.minimum(gap0, gap1)


def _chunks(indices):
    if indices.size <= _CHUNK:
        yield indices
        return
    yield indices[:_CHUNK]
    yield indices[_CHUNK:]
