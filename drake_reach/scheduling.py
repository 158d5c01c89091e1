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

Moving obstacles (``ObstacleForecast``, beyond the paper). An obstacle measured
at t_m at ``y_o`` (within the sensor's position error ``e``) with nominal velocity
v and a true velocity within ``b`` of v at all times lies at time t in the disc of
centre ``o(t) = y_o + v (t - t_m)`` and radius ``e + b |t - t_m|``. The centre is
affine in t, so on step k ``o(t_k + lam dt) = (1 - lam) o_k + lam o_{k+1}``
exactly, and the vehicle's position relative to it lies in ``(1 - lam)(E_k - o_k)
(+) lam (E_{k+1} - o_{k+1}) (+) B(delta_k)``: the collision test above, run on
the relative sets (``l.o_k - l.c_k - h_k(l)`` at both ends), with the clearance of
the step's end ``radius + vehicle_radius + e + b (t_{k+1} - t_m)`` (the largest
the obstacle's set gets on the step), is sound for every instant of the step,
however the obstacle's velocity switches inside it. With v = 0 and b = e = 0 the
relative test evaluates the same floating-point expressions as the static one.

Cheap sound bounds prune first: the position set at t_k lies in the ball of radius
``r_k = sqrt(lam_max)`` around c_k, so ``|o - m_k| - |c_{k+1} - c_k|/2 -
max(r_k, r_{k+1}) - delta_k`` (m_k the midpoint of the centers) bounds the
collision distance from below and ``max(|p_tau - c| + r) + delta_k + rho`` the
deviation from above; only steps that fail these go to the exact tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_reach.ellipsoid import max_distance_in_eigenbasis, min_distance_in_eigenbasis
from drake_reach.reach_tube import ReachTube
from drake_reach.validation import as_finite_array, as_positive

# The exact tiers handle this many candidates one at a time in Python floats (far
# cheaper than numpy for a few), in step order, before batching the rest.
_SCALAR_CANDIDATES = 6
_SCALAR_ITERATIONS = 60

# Relative slack added to the bounds, for the rounding of their evaluation.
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


def _as_plan(plan, count):
    if isinstance(plan, np.ndarray) and plan.dtype == float and plan.shape == (count, 2) and (
            np.isfinite(plan).all()):
        return plan
    return as_finite_array("plan", plan, shape=(count, 2))


def _as_obstacles(obstacles):
    array = obstacles
    if not (isinstance(array, np.ndarray) and array.dtype == float and array.ndim == 2
            and np.isfinite(array).all()):
        array = as_finite_array("obstacles", obstacles)
    if array.size == 0:
        return np.zeros((0, 2)), np.zeros(0)
    if array.ndim != 2 or array.shape[1] not in (2, 3):
        raise ValueError(
            f"obstacles must have shape (n, 2) (points) or (n, 3) (discs [x, y, radius]), "
            f"got {array.shape}")
    if array.shape[1] == 3:
        radii = array[:, 2]
        if (radii < 0).any():
            raise ValueError(f"obstacles radii must be >= 0, got {radii}")
        return array[:, :2], radii
    return array, np.zeros(array.shape[0])


def _as_nonnegative(name, value, allow_zero):
    if isinstance(value, (float, int)) and not isinstance(value, bool) and math.isfinite(
            value) and (value > 0 or (allow_zero and value == 0)):
        return float(value)
    return as_positive(name, value, allow_zero=allow_zero)


@dataclass(frozen=True, eq=False)
class ObstacleForecast:
    """Where measured moving obstacles can be (their reach sets), after a check.

    Obstacle j is at time t >= t_m inside the disc of centre ``positions[j] +
    velocities[j] (t - t_m)`` and radius ``position_error + velocity_bounds[j]
    (t - t_m)`` (``set_radii``); its body adds ``radii[j]``. Sound whenever the
    measurement is within ``position_error`` of the true position and the true
    velocity stays within ``velocity_bounds[j]`` of the nominal one.

    Attributes:
        measurement_time: t_m, when the obstacles were measured (s).
        positions: (n, 2) measured positions at t_m.
        radii: (n,) the obstacles' radii.
        velocities: (n, 2) nominal velocities (m/s).
        velocity_bounds: (n,) bounds on the deviation from them (m/s).
        position_error: the radius of a ball containing the measurement error (m).
    """

    measurement_time: float
    positions: np.ndarray
    radii: np.ndarray
    velocities: np.ndarray
    velocity_bounds: np.ndarray
    position_error: float = 0.0

    def __post_init__(self):
        positions = as_finite_array("positions", self.positions, shape=(-1, 2))
        count = len(positions)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "radii", as_finite_array("radii", self.radii,
                                                          shape=(count,)))
        object.__setattr__(self, "velocities", as_finite_array(
            "velocities", self.velocities, shape=(count, 2)))
        object.__setattr__(self, "velocity_bounds", as_finite_array(
            "velocity_bounds", self.velocity_bounds, shape=(count,)))
        for name in ("radii", "velocity_bounds"):
            if (getattr(self, name) < 0).any():
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        object.__setattr__(self, "measurement_time", float(as_finite_array(
            "measurement_time", self.measurement_time, shape=())))
        object.__setattr__(self, "position_error", _as_nonnegative(
            "position_error", self.position_error, True))

    def __len__(self) -> int:
        return len(self.positions)

    def centers(self, times) -> np.ndarray:
        """(T, n, 2) the nominal centres o(t) at ``times`` (T,)."""
        elapsed = np.asarray(times, dtype=float).reshape(-1) - self.measurement_time
        return self.positions[None] + elapsed[:, None, None] * self.velocities[None]

    def set_radii(self, times) -> np.ndarray:
        """(T, n) the radii ``e + b |t - t_m|`` of the position sets (bodies excluded)."""
        elapsed = np.abs(np.asarray(times, dtype=float).reshape(-1) - self.measurement_time)
        return self.position_error + elapsed[:, None] * self.velocity_bounds[None]

    def contains(self, times, positions, tol: float = 1e-9) -> np.ndarray:
        """(T, n) bool: whether ``positions`` (T, n, 2) lie in the position sets."""
        offset = np.asarray(positions, dtype=float) - self.centers(times)
        return np.hypot(offset[..., 0], offset[..., 1]) <= self.set_radii(times) + tol

    def contradicted_by(self, time: float, measured, position_error: float,
                        tol: float = 1e-9) -> np.ndarray:
        """(n,) bool: which obstacles a measurement at ``time`` proves to have left
        their position sets (the obstacle-side assumption monitor).

        Under the forecast's assumptions obstacle j is inside its set at ``time``,
        and the new measurement is within ``position_error`` of it; so a measured
        position outside the set grown by ``position_error`` (``contains`` with
        that much more tolerance) means its true velocity left
        ``velocity_bounds[j]`` of the nominal one (or the sensor its error bound).
        No false alarm is possible while both assumptions hold.

        Args:
            time: the new measurement's time (>= ``measurement_time``).
            measured: (n, 2) or (2n,) the measured positions then.
            position_error: the radius bounding the new measurement's error (m).
        """
        measured = as_finite_array("measured", measured).reshape(-1, 2)
        if len(measured) != len(self):
            raise ValueError(f"measured must hold {len(self)} positions, got "
                             f"{len(measured)}")
        grown = _as_nonnegative("position_error", position_error, True) + tol
        return ~self.contains([time], measured[None], tol=grown)[0]


def next_check(tube: ReachTube, plan, obstacles, deviation_bound, vehicle_radius=0.0,
               liveness: bool = True, plan_acceleration_bound=None,
               moving_obstacles: ObstacleForecast | None = None) -> CheckDecision:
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
        moving_obstacles: an ``ObstacleForecast``, or None: t_c is then also the
            first step on which the position set (between samples too) may meet
            a moving obstacle's set grown by its radius and ``vehicle_radius``.

    Returns:
        the ``CheckDecision``; Lemma 1 holds on ``[t_s, next_time]``.
    """
    if not isinstance(tube, ReachTube):
        raise ValueError(f"tube must be a ReachTube, got {tube!r}")
    times = tube.times
    count = times.shape[0]
    plan = _as_plan(plan, count)
    obstacle_centers, radii = _as_obstacles(obstacles)
    deviation_bound = _as_nonnegative("deviation_bound", deviation_bound, False)
    vehicle_radius = _as_nonnegative("vehicle_radius", vehicle_radius, True)
    if not isinstance(liveness, (bool, np.bool_)):
        raise ValueError(f"liveness must be a bool, got {liveness!r}")
    plan_slack = 0.0
    if plan_acceleration_bound is not None:
        plan_slack = _as_nonnegative("plan_acceleration_bound", plan_acceleration_bound,
                                     True) * tube.dt**2 / 8.0
    collision = deviation = None
    if count > 1:
        if obstacle_centers.shape[0]:
            collision = _first_collision(tube, obstacle_centers, radii + vehicle_radius)
        if moving_obstacles is not None and len(moving_obstacles):
            moving = _first_moving_collision(tube, moving_obstacles, vehicle_radius)
            if moving is not None and (collision is None or moving < collision):
                collision = moving
        if liveness:
            deviation = _first_deviation(tube, plan, deviation_bound, plan_slack)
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


# ----- deviation (eq. 5) ------------------------------------------------------------

def _first_deviation(tube, plan, deviation_bound, plan_slack):
    """Index of the first step that may leave the corridor, or None.

    The ball bound ``|p_tau - c_k| + r_k >= F_k`` settles most steps; the first
    steps it leaves open get the exact farthest distance (as the Lagrangian dual
    bound at the secular root, so still an upper bound), one by one in step
    order, then batched.
    """
    position = tube._position
    offset = plan - tube.centers[:, :2]
    ball = np.hypot(offset[:, 0], offset[:, 1]) + position.radius
    limit = (deviation_bound - plan_slack) - tube.interpolation_error
    candidates = np.flatnonzero(np.maximum(ball[:-1], ball[1:]) > limit)
    if candidates.size == 0:
        return None
    farthest = {}

    def bound(sample):
        value = farthest.get(sample)
        if value is None:
            (l1, l2) = position.eigenvalues[sample].tolist()
            (v11, v12), (v21, v22) = position.eigenvectors[sample].tolist()
            x1, x2 = offset[sample].tolist()
            value = farthest_distance_2d(l1, l2, v11 * x1 + v21 * x2, v12 * x1 + v22 * x2)
            value *= 1.0 + _ROUNDING
            farthest[sample] = value
        return value

    first = candidates[:_SCALAR_CANDIDATES].tolist()
    limits = limit[candidates[:_SCALAR_CANDIDATES]].tolist()
    for k, step_limit in zip(first, limits):
        if max(bound(k), bound(k + 1)) > step_limit:
            return k
    rest = candidates[_SCALAR_CANDIDATES:]
    if rest.size == 0:
        return None
    samples = np.union1d(rest, rest + 1)
    local = np.einsum("kij,ki->kj", position.eigenvectors[samples], offset[samples])
    exact, _ = max_distance_in_eigenbasis(position.eigenvalues[samples], local)
    values = np.zeros(plan.shape[0])
    values[samples] = exact * (1.0 + _ROUNDING)
    unsafe = np.maximum(values[rest], values[rest + 1]) > limit[rest]
    return int(rest[np.argmax(unsafe)]) if unsafe.any() else None


def farthest_distance_2d(l1, l2, a1, a2):
    """``max |y - a|`` over ``{y : y_1^2/l1 + y_2^2/l2 <= 1}`` (``0 <= l1 <= l2``,
    eigenbasis of a 2-D shape), in Python floats; an upper bound that is exact at
    the secular root.

    Returns ``sqrt(D(nu))`` with the Lagrangian dual ``D(nu) = nu + |a|^2 +
    sum_i l_i a_i^2 / (nu - l_i)``, an upper bound of the squared distance for
    every ``nu > l2`` and equal to it at the root of ``sum_i l_i a_i^2/(nu - l_i)^2
    = 1``; ``nu`` comes from Newton on ``1/sqrt(f) - 1`` (concave, increasing) from
    ``nu_0 = max(l_i + sqrt(l_i a_i^2))``, left of the root. Hard case (``a_2 = 0``
    and ``l1 + sqrt(l1) |a_1| <= l2``): ``nu = l2``, ``D = l2 + a_1^2 l2 / (l2 - l1)``.
    """
    if l2 <= 0.0:
        return math.hypot(a1, a2)
    w1, w2 = l1 * a1 * a1, l2 * a2 * a2
    norm_sq = a1 * a1 + a2 * a2
    if w1 == 0.0 and w2 == 0.0:
        return math.sqrt(l2 + norm_sq) if norm_sq else math.sqrt(l2)
    nu = max(l2 + math.sqrt(w2), l1 + math.sqrt(w1))
    if nu <= l2:
        # Hard case: a has no component on the major axis and the rest is small.
        return math.sqrt(l2 + norm_sq + (w1 / (l2 - l1) if w1 else 0.0))
    for _ in range(_SCALAR_ITERATIONS):
        s1, s2 = nu - l1, nu - l2
        t1 = w1 / (s1 * s1) if w1 else 0.0
        t2 = w2 / (s2 * s2) if w2 else 0.0
        f = t1 + t2
        slope = 2.0 * ((t1 / s1 if t1 else 0.0) + (t2 / s2 if t2 else 0.0))
        step = 2.0 * f * (math.sqrt(f) - 1.0) / slope
        if not step > 0.0:
            break
        nu += step
        if step <= 1e-15 * nu:
            break
    dual = nu + norm_sq + (w1 / (nu - l1) if w1 else 0.0) + (w2 / (nu - l2) if w2 else 0.0)
    return math.sqrt(dual)


# ----- collision (eq. 4) ------------------------------------------------------------

def _first_collision(tube, obstacle_centers, clearances):
    """Index of the first step whose swept position set may hit an obstacle, or None.

    Tiers, each sound: (1) the ball around the segment of centers, for all
    (step, obstacle) pairs at once; (2) the support bound in the direction from
    the midpoint of the centers, for the pairs (1) left open; (3) the support bound
    in the exact closest-point directions of both endpoint sets, pair by pair in
    step order until the first unsafe one (batched after the first few).
    """
    position = tube._position
    centers = tube.centers[:, :2]
    delta = tube.interpolation_error
    midpoints = 0.5 * (centers[:-1] + centers[1:])
    half = centers[1:] - centers[:-1]
    radius = position.radius
    reach = (0.5 * np.hypot(half[:, 0], half[:, 1]) + np.maximum(radius[:-1], radius[1:])
             + delta)
    dx = midpoints[:, 0:1] - obstacle_centers[:, 0]
    dy = midpoints[:, 1:2] - obstacle_centers[:, 1]
    threshold = reach[:, None] + clearances
    k, i = np.nonzero(dx * dx + dy * dy <= threshold * threshold)
    if k.size == 0:
        return None
    # Tier 2, on the open pairs: l = (o - m_k)/|o - m_k|.
    points = obstacle_centers[i]
    lx, ly = -dx[k, i], -dy[k, i]
    norm = np.hypot(lx, ly)
    safe_norm = np.where(norm > 0, norm, 1.0)
    lx, ly = lx / safe_norm, ly / safe_norm
    monomials = np.stack([lx * lx, lx * ly, ly * ly], axis=1)
    quadratic = position.quadratic
    along = lx * points[:, 0] + ly * points[:, 1]
    c0, c1 = centers[k], centers[k + 1]
    gap0 = along - (lx * c0[:, 0] + ly * c0[:, 1]) - np.sqrt(np.maximum(
        np.einsum("mi,mi->m", quadratic[k], monomials), 0.0))
    gap1 = along - (lx * c1[:, 0] + ly * c1[:, 1]) - np.sqrt(np.maximum(
        np.einsum("mi,mi->m", quadratic[k + 1], monomials), 0.0))
    best = np.where(norm > 0, np.minimum(gap0, gap1), -np.inf)
    # Rounding of the bounds themselves (exact formulas evaluated in floats).
    slack = delta[k] + clearances[i] + _ROUNDING * (
        1.0 + np.abs(points).sum(axis=1) + np.abs(c0).sum(axis=1))
    open_pairs = np.flatnonzero(best <= slack)
    if open_pairs.size == 0:
        return None
    for pair in open_pairs[:_SCALAR_CANDIDATES].tolist():
        step = int(k[pair])
        if _pair_unsafe(position, centers, step, points[pair].tolist(), float(slack[pair]),
                        float(best[pair])):
            return step
    rest = open_pairs[_SCALAR_CANDIDATES:]
    if rest.size == 0:
        return None
    unsafe = _pairs_unsafe(position, centers, k[rest], points[rest], slack[rest], best[rest])
    return int(k[rest][np.argmax(unsafe)]) if unsafe.any() else None


def _first_moving_collision(tube, forecast: ObstacleForecast, vehicle_radius):
    """Index of the first step whose swept position set may meet a moving
    obstacle's set (module doc), or None.

    The tiers of ``_first_collision`` with the obstacle point of sample k at
    o(t_k) and the clearance of step k at its end: ``points`` (N+1, n, 2),
    ``clearances`` (N, n). The arithmetic is that of the static tiers with the
    vehicle's centres and their differences taken relative to the obstacle's
    (which reduce to them exactly when the obstacle does not move).
    """
    position = tube._position
    times = tube.times
    centers = tube.centers[:, :2]
    delta = tube.interpolation_error
    points = forecast.centers(times)                                # (N+1, n, 2)
    clearances = ((forecast.radii + vehicle_radius)[None, :]
                  + forecast.set_radii(times[1:]))                  # (N, n)
    midpoints = 0.5 * (centers[:-1] + centers[1:])
    obstacle_midpoints = 0.5 * (points[:-1] + points[1:])           # (N, n, 2)
    half = (centers[1:] - centers[:-1])[:, None, :] - (points[1:] - points[:-1])
    radius = position.radius
    reach = (0.5 * np.hypot(half[..., 0], half[..., 1])
             + np.maximum(radius[:-1], radius[1:])[:, None] + delta[:, None])
    dx = midpoints[:, 0:1] - obstacle_midpoints[..., 0]
    dy = midpoints[:, 1:2] - obstacle_midpoints[..., 1]
    threshold = reach + clearances
    k, i = np.nonzero(dx * dx + dy * dy <= threshold * threshold)
    if k.size == 0:
        return None
    point0, point1 = points[k, i], points[k + 1, i]
    lx, ly = -dx[k, i], -dy[k, i]
    norm = np.hypot(lx, ly)
    safe_norm = np.where(norm > 0, norm, 1.0)
    lx, ly = lx / safe_norm, ly / safe_norm
    monomials = np.stack([lx * lx, lx * ly, ly * ly], axis=1)
    quadratic = position.quadratic
    c0, c1 = centers[k], centers[k + 1]
    gap0 = (lx * point0[:, 0] + ly * point0[:, 1]) - (lx * c0[:, 0] + ly * c0[:, 1]) - np.sqrt(
        np.maximum(np.einsum("mi,mi->m", quadratic[k], monomials), 0.0))
    gap1 = (lx * point1[:, 0] + ly * point1[:, 1]) - (lx * c1[:, 0] + ly * c1[:, 1]) - np.sqrt(
        np.maximum(np.einsum("mi,mi->m", quadratic[k + 1], monomials), 0.0))
    best = np.where(norm > 0, np.minimum(gap0, gap1), -np.inf)
    slack = delta[k] + clearances[k, i] + _ROUNDING * (
        1.0 + np.maximum(np.abs(point0).sum(axis=1), np.abs(point1).sum(axis=1))
        + np.abs(c0).sum(axis=1))
    open_pairs = np.flatnonzero(best <= slack)
    if open_pairs.size == 0:
        return None
    # In step order (the static tiers see one obstacle point per pair; here the
    # pairs of one step are adjacent too, as np.nonzero is row-major).
    for pair in open_pairs.tolist():
        step = int(k[pair])
        if _moving_pair_unsafe(position, centers, step, point0[pair].tolist(),
                               point1[pair].tolist(), float(slack[pair]),
                               float(best[pair])):
            return step
    return None


def _moving_pair_unsafe(position, centers, k, point0, point1, slack, best):
    """Tier (3) for one (step, moving obstacle) pair: the support bound in the
    exact closest-point directions of both relative endpoint sets."""
    (ca1, ca2), (cb1, cb2) = centers[k:k + 2].tolist()
    (qa11, qa12, qa22), (qb11, qb12, qb22) = position.quadratic[k:k + 2].tolist()
    (oa1, oa2), (ob1, ob2) = point0, point1
    for sample, (c1, c2), (o1, o2) in ((k, (ca1, ca2), (oa1, oa2)),
                                       (k + 1, (cb1, cb2), (ob1, ob2))):
        (l1, l2) = position.eigenvalues[sample].tolist()
        (v11, v12), (v21, v22) = position.eigenvectors[sample].tolist()
        x1, x2 = o1 - c1, o2 - c2
        a1, a2 = v11 * x1 + v21 * x2, v12 * x1 + v22 * x2
        y1, y2 = closest_point_2d(l1, l2, a1, a2)
        g1, g2 = a1 - y1, a2 - y2
        d1, d2 = v11 * g1 + v12 * g2, v21 * g1 + v22 * g2
        length = math.hypot(d1, d2)
        if length == 0.0:
            return True  # the obstacle's center is in the position set at a sample
        d1, d2 = d1 / length, d2 / length
        m11, m12, m22 = d1 * d1, d1 * d2, d2 * d2
        gap0 = (d1 * oa1 + d2 * oa2) - d1 * ca1 - d2 * ca2 - math.sqrt(max(
            qa11 * m11 + qa12 * m12 + qa22 * m22, 0.0))
        gap1 = (d1 * ob1 + d2 * ob2) - d1 * cb1 - d2 * cb2 - math.sqrt(max(
            qb11 * m11 + qb12 * m12 + qb22 * m22, 0.0))
        best = max(best, min(gap0, gap1))
        if best > slack:
            return False
    return True


def _pair_unsafe(position, centers, k, point, slack, best):
    """Tier (3) for one pair, in Python floats: a static obstacle is a moving one
    at the same point at both samples (the same arithmetic, term for term)."""
    return _moving_pair_unsafe(position, centers, k, point, point, slack, best)


def _pairs_unsafe(position, centers, k, points, slack, best):
    """Tier (3) for many pairs at once (numpy, general secular solver)."""
    best = best.copy()
    quadratic = position.quadratic
    c0, c1 = centers[k], centers[k + 1]
    inside = np.zeros(k.shape[0], dtype=bool)
    for sample in (k, k + 1):
        vectors = position.eigenvectors[sample]
        local = np.einsum("mij,mi->mj", vectors, points - centers[sample])
        _, closest = min_distance_in_eigenbasis(position.eigenvalues[sample], local)
        away = np.einsum("mij,mj->mi", vectors, local - closest)
        norm = np.hypot(away[:, 0], away[:, 1])
        inside |= norm == 0
        l = away / np.where(norm > 0, norm, 1.0)[:, None]
        monomials = np.stack([l[:, 0]**2, l[:, 0] * l[:, 1], l[:, 1]**2], axis=1)
        along = np.einsum("mi,mi->m", l, points)
        gap0 = along - np.einsum("mi,mi->m", l, c0) - np.sqrt(np.maximum(
            np.einsum("mi,mi->m", quadratic[k], monomials), 0.0))
        gap1 = along - np.einsum("mi,mi->m", l, c1) - np.sqrt(np.maximum(
            np.einsum("mi,mi->m", quadratic[k + 1], monomials), 0.0))
        best = np.maximum(best, np.where(norm > 0, np.minimum(gap0, gap1), -np.inf))
    return inside | (best <= slack)


def closest_point_2d(l1, l2, a1, a2):
    """The nearest point of ``{y : y_1^2/l1 + y_2^2/l2 <= 1}`` to ``a`` (eigenbasis of
    a 2-D shape, ``l1, l2 >= 0``), in Python floats.

    Newton on ``psi(mu) = 1/sqrt(f(mu)) - 1``, ``f(mu) = sum l_i a_i^2/(l_i + mu)^2``,
    from ``mu_0 = max(0, sqrt(l_i a_i^2) - l_i)``, which is left of the root (each
    term alone is <= 1 there); psi is concave and increasing (More and Sorensen),
    so the iterates increase monotonically to the root without safeguards.
    """
    if l1 <= 0.0 and l2 <= 0.0:
        return 0.0, 0.0
    w1, w2 = l1 * a1 * a1, l2 * a2 * a2
    # f(0): the normalized distance of the in-range part of a.
    f0 = (a1 * a1 / l1 if l1 > 0 else 0.0) + (a2 * a2 / l2 if l2 > 0 else 0.0)
    if f0 <= 1.0:
        # Inside (or projecting inside a flat shape): mu = 0.
        return (a1 if l1 > 0 else 0.0), (a2 if l2 > 0 else 0.0)
    mu = max(0.0, math.sqrt(w1) - l1, math.sqrt(w2) - l2)
    for _ in range(_SCALAR_ITERATIONS):
        d1, d2 = l1 + mu, l2 + mu
        t1 = w1 / (d1 * d1) if w1 else 0.0
        t2 = w2 / (d2 * d2) if w2 else 0.0
        f = t1 + t2
        slope = 2.0 * ((t1 / d1 if t1 else 0.0) + (t2 / d2 if t2 else 0.0))
        step = 2.0 * f * (math.sqrt(f) - 1.0) / slope
        if not step > 0.0:
            break
        mu += step
        if step <= 1e-15 * (mu + l2):
            break
    y1 = l1 * a1 / (l1 + mu) if l1 > 0 else 0.0
    y2 = l2 * a2 / (l2 + mu) if l2 > 0 else 0.0
    return y1, y2
