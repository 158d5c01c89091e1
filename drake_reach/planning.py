"""Obstacle-free minimum-acceleration trajectories (Sec. IV-B, V-B; the paper's [15]).

At every check t_s the vehicle replans from its measured position ``y_p(t_s)`` and
velocity (and, at a seam, the acceleration it is commanding) to the remaining
goals, in order. ``plan_trajectory`` does it in three steps, each of which keeps a
guarantee that the tests check on a fine grid:

1. **Route.** The polyline start -> goal_1 -> ... -> goal_m. A leg that passes
   closer to a disc than ``R_j + detour_margin / 2``, with the required distance
   ``R_j = radius_j + vehicle_radius + clearance``, is replaced by the shortest
   path through a small visibility graph whose nodes are the leg's ends and the
   vertices of an octagon circumscribing each disc grown by ``detour_margin`` (the
   graph's edges keep at least ``R_j + detour_margin / 2`` from every disc, less
   only next to an end point that is itself closer). No path in that graph raises
   ``NoFeasibleTrajectoryError``.
2. **Minimum-acceleration spline.** A C2 cubic spline (continuous position,
   velocity and acceleration) through the route's points, with the measured
   velocity v_0 at the start and the final goal reached at rest *in acceleration*:
   p' = 0 and p'' = 0 there, so the hover starts without a step in the commanded
   acceleration. With ``start_acceleration`` a_0 it also has p''(t_s) = a_0, so a
   plan from hover (a_0 = 0) or a replan at a seam (a_0 = the input being
   commanded) starts without a step either. Each end acceleration condition gets
   one *free knot*: a break inside the first (last) route segment, at
   ``_RAMP_FRACTION`` (``1 - _RAMP_FRACTION``) of it, whose position is left free
   (the classical construction of a cubic spline with given end velocities and
   accelerations; a plan that places a new start ramp also tries it at
   ``_LONG_RAMP_FRACTION`` of a first segment that is not the last, and keeps the
   earlier arrival). For fixed knot times the spline is unique, and it is the
   minimum-acceleration curve in this sense: through the route points and the
   free knots' points it is the unique minimizer of ``int |p''|^2 dt`` over all
   curves with square-integrable p'' and those end velocities (Holladay's theorem:
   its optimality conditions are exactly C2 continuity at every knot), and the
   free knots' positions are the only ones that meet the end accelerations.
   Without a class restriction the problem with end accelerations has no
   minimizer (``p''(t_s)`` is not a continuous functional of ``int |p''|^2``:
   ever steeper acceleration ramps approach the clamped spline's cost, with
   unbounded jerk); and over C1 piecewise cubics the optimum has acceleration
   steps, which is what the end conditions are there to avoid.
   ``tests/test_planning.py`` checks both as ``MathematicalProgram`` QPs.
3. **Time scaling and clearance repair.** Route segment durations are stretched
   or shrunk until a certified speed bound (below) is at most ``v_max``, the
   acceleration at most ``acceleration_limit`` and the jerk at most ``jerk_limit``
   on every segment (the free knots keep their fractions); a segment whose
   certified distance to a disc is below ``R_j`` gets its route leg split at the
   midpoint, which pulls the spline toward the (clear) polyline, and steps 2-3
   repeat. With ``previous`` (the plan in force) the remaining route, knot times
   and free knots of that plan are the starting point, so a replan continues it.

Certificates (all hold at every instant, not only on the grid). Each cubic
segment is cut into ``_PIECES`` pieces of length ``h``:

- speed: on a piece the velocity is a quadratic Bezier curve with control points
  ``v_j, v_j + a_j h / 2, v_{j+1}``; by the convex-hull property ``|v|`` is at most
  the largest of their norms. ``max_speed`` is the largest over all pieces.
- clearance: linear interpolation of a C2 curve between two samples errs by at most
  ``h^2 / 8 max |p''|``; so the distance of ``p(t)`` to a disc center is at least the
  distance to the chord between samples minus that. ``clearance_margin`` is the
  smallest certified ``distance - R_j`` over all discs.
- acceleration: ``p''`` is linear on each cubic segment, so ``max_acceleration`` is
  the exact maximum of ``|p''|`` (at the knots).
- jerk: ``p'''`` is constant on each cubic segment; ``max_jerk`` is its exact
  maximum. The ZOH inputs of the online simulation are step averages of p'', so
  consecutive inputs differ by at most ``max_jerk * dt`` (plus the PD term's
  share of the discretization error).

After the final goal the trajectory holds the final goal at zero velocity and
acceleration (hover): the Drake ``PiecewisePolynomial`` ends with a constant
segment, so evaluating it at any time after ``end_time`` gives the final goal, and
p'' is continuous (zero) at ``end_time``.

Limits at the start. A start faster than ``v_max`` (a perturbed measurement)
cannot slow down at once, and one that turns at once, or whose start
acceleration pushes it on, briefly speeds up: the first route segment's speed
cap is then ``max(v_max, 1.02 |v_0|)`` (with no start acceleration, a start at or
below ``v_max`` keeps ``v_max``); likewise a start acceleration above
``acceleration_limit`` caps the first segment at ``1.02 |a_0|``. The jerk limit
is soft, and so is the clearance margin: see the fallback ladder below.

Fallback ladder. Every fallback of the planner is one rung of
``FALLBACK_LADDER``, an ordered tuple of ``PlanAttempt(clearance_scale,
jerk_scale, warm)``: the clearance margin and the jerk limit it plans with, and
whether it continues ``previous`` (its route and knot times, stretch-only timing)
or plans afresh. ``plan_trajectory`` walks the rungs in order; consecutive rungs
with the same clearance and jerk scales form a *tier*, whose feasible plans are
compared by arrival at the final goal (the earliest is kept; a tie keeps the
earlier rung); the first tier with a feasible plan gives the result, and the
trajectory's ``attempt`` and ``rung`` say which rung it was. Catch-up tiers
(``PlanAttempt.catch_up``: twice the jerk limit) are the exception: they are
tried only when the plan found arrives more than ``CATCH_UP_DELAY`` later than
``previous``, and replace it only if they arrive that much earlier (a replan
should not make the arrival later than the plan in force unless it must). The default
``ladder`` keeps the full clearance (``FULL_CLEARANCE_LADDER``); the scheduler
passes ``FALLBACK_LADDER``, which also halves the margin, then drops it. Why each
rung is sound: the margin and the jerk limit are the planner's, not Lemma 1's
(the reach tube certifies whatever plan is flown against radius + vehicle radius,
with the plan's own certified cascade lag); a relaxed rung is only checked sooner.
docs/planning.md has the ladder as a table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from drake_reach.validation import as_finite_array, as_positive

#: Pieces per cubic segment for the speed and clearance certificates.
_PIECES = 24
#: Duration of the constant (hover) segment appended after the final goal, in s; the
#: Drake trajectory extrapolates that constant past its own end as well.
HOVER_DURATION = 1.0
#: Default ``acceleration_limit``, m/s^2: about 12 degrees of tilt for a quadrotor.
DEFAULT_ACCELERATION_LIMIT = 2.0
#: Default ``jerk_limit``, m/s^3: the cascade's smooth lag error is about
#: (2 zeta / omega_n) |p'''| = 0.1 s * |p'''| (analysis/results/cascade_error.md).
DEFAULT_JERK_LIMIT = 2.0
#: Default ``detour_margin``: the octagon around a disc is grown by this much, m.
DEFAULT_DETOUR_MARGIN = 0.05
#: Route points closer than this (m) are merged: a spline knot needs a positive length.
_MERGE_DISTANCE = 1e-9
#: Shortest segment duration, s.
_MIN_DURATION = 1e-3
#: Longest segment duration, s (a timing that keeps stretching stops there).
_MAX_DURATION = 1e3
#: Time scaling aims for speed bounds in [_LOW, 1] * v_max on every segment.
_LOW, _AIM = 0.85, 0.97
#: Factors by which the start ramp is shortened when no timing works with it.
_RAMP_SHORTENING = (1.0, 0.4, 0.16, 0.064)
#: A continued plan is stretched just below its limits.
_STRETCH_AIM = 0.998
_MAX_TIMING_ITERATIONS = 60
_MAX_REPAIRS = 12
_MAX_KNOTS = 200
#: Where the free knots sit: at this fraction of the first route segment (the ramp
#: from the start acceleration) and 1 - this of the last (the ramp down to 0).
_RAMP_FRACTION = 0.25
#: A plan that places a new start ramp (from a start acceleration) also tries one
#: at this fraction of its first route segment (when that is not the last; a
#: continued plan only if it is late by more than CATCH_UP_DELAY or fails), and
#: the earlier arrival is kept: a ramp of 0.25 of a short first segment can be too
#: short to take the start's acceleration up within the jerk limit, and the
#: timing then lengthens the whole segment (a continued plan's 0.76 s segment to
#: 3.0 s, 2.3 s late, in a square mission; with 0.5, on time).
_LONG_RAMP_FRACTION = 0.5


class NoFeasibleTrajectoryError(RuntimeError):
    """No obstacle-free trajectory was found (the route graph has no path, or the
    spline could not be made to keep the clearance)."""


class PlanningError(ValueError):
    """The planner cannot plan from where it was asked to: the start or a goal lies
    inside an obstacle. Before flight this is bad input; in flight (a propagated
    start) it is an outcome the scheduler reports."""


@dataclass(frozen=True)
class PlanAttempt:
    """One rung of the planner's fallback ladder (``FALLBACK_LADDER``).

    Args:
        clearance_scale: the clearance margin planned with, as a fraction of the
            requested ``clearance`` (in [0, 1]).
        jerk_scale: the jerk limit planned with, as a multiple of the requested
            ``jerk_limit`` (>= 1; ``inf``: no limit).
        warm: True continues ``previous`` (its remaining route, knot times and
            free knots, stretch-only timing; skipped when there is no previous
            plan or its route does not fit); False plans afresh (a new route and
            timing that may also shrink).
        catch_up: a rung tried only to catch up: when the plan of the tier before
            arrives at the final goal more than ``CATCH_UP_DELAY`` later than
            ``previous`` (the plan in force), and flown only if it arrives more
            than ``CATCH_UP_DELAY`` earlier than that plan. Skipped otherwise,
            and when no earlier tier has a plan.
    """

    clearance_scale: float
    jerk_scale: float
    warm: bool
    catch_up: bool = False

    def __post_init__(self):
        if not 0.0 <= self.clearance_scale <= 1.0:
            raise ValueError(f"clearance_scale must be in [0, 1], got {self.clearance_scale!r}")
        if not (self.jerk_scale >= 1.0):
            raise ValueError(f"jerk_scale must be >= 1 (or inf), got {self.jerk_scale!r}")
        if not isinstance(self.warm, bool):
            raise ValueError(f"warm must be a bool, got {self.warm!r}")
        if not isinstance(self.catch_up, bool):
            raise ValueError(f"catch_up must be a bool, got {self.catch_up!r}")

    @property
    def tier(self) -> tuple[float, float, bool]:
        """(clearance_scale, jerk_scale, catch_up): the rungs of a tier are
        compared by arrival."""
        return (self.clearance_scale, self.jerk_scale, self.catch_up)


#: A replan that arrives at the final goal more than this (s) later than the plan
#: in force tries the catch-up rungs (``PlanAttempt.catch_up``), and flies one only
#: if it arrives more than this earlier.
CATCH_UP_DELAY = 0.2
#: The jerk scale of the catch-up rungs: a replan may spend up to twice the jerk
#: limit to keep the plan's timing (a perturbed start a second before a goal it
#: must pass cannot take up its deviation within the limit; docs/planning.md).
CATCH_UP_JERK_SCALE = 2.0
#: The planner's fallbacks, in the order they are tried: the full clearance margin
#: at the jerk limit (then, if that plan is late, catching up at twice the limit),
#: 4x, 16x, then none (the jerk limit is soft: a start close to an obstacle and
#: moving toward it must turn sharply; the clearance comes first), then the same
#: at half the margin and at none (a drifted vehicle close to an obstacle may have
#: no room for the margin); at each (a tier) the continued plan and a fresh one,
#: the earlier arrival flown. docs/planning.md, "Fallback ladder".
FALLBACK_LADDER = tuple(
    PlanAttempt(clearance_scale, jerk_scale, warm, catch_up=jerk_scale == CATCH_UP_JERK_SCALE)
    for clearance_scale in (1.0, 0.5, 0.0)
    for jerk_scale in (1.0, CATCH_UP_JERK_SCALE, 4.0, 16.0, math.inf)
    for warm in (True, False))
#: The rungs of ``FALLBACK_LADDER`` that keep the full clearance margin: the
#: default of ``plan_trajectory`` (a caller that asks for a clearance gets it).
FULL_CLEARANCE_LADDER = tuple(a for a in FALLBACK_LADDER if a.clearance_scale == 1.0)


def ladder_tiers(ladder) -> list[list[tuple[int, PlanAttempt]]]:
    """``ladder`` split into tiers: runs of consecutive rungs with the same
    ``PlanAttempt.tier``, each a list of (rung index, attempt).

    Raises:
        ValueError: ``ladder`` is empty or holds something that is not a
            ``PlanAttempt``.
    """
    ladder = tuple(ladder)
    if not ladder:
        raise ValueError("ladder must hold at least one PlanAttempt, got none")
    tiers = []
    for index, attempt in enumerate(ladder):
        if not isinstance(attempt, PlanAttempt):
            raise ValueError(f"ladder[{index}] must be a PlanAttempt, got {attempt!r}")
        if tiers and tiers[-1][-1][1].tier == attempt.tier:
            tiers[-1].append((index, attempt))
        else:
            tiers.append([(index, attempt)])
    return tiers


@dataclass(frozen=True, eq=False)
class PlannedTrajectory:
    """A minimum-acceleration trajectory p_tau(t) from the measured state through
    the goals, with certified speed, acceleration, jerk and clearance bounds.

    Args:
        trajectory: Drake ``PiecewisePolynomial`` of the 2-D position (cubic
            segments, then one constant hover segment); use it in a
            ``TrajectorySource``. Past its last break it stays at the final goal.
        goals: (m, 2) the goals, in order.
        goal_times: (m,) the time p_tau passes each goal.
        goal_knots: (m,) the knot index of each goal.
        knot_times: (K+1,) the cubic segments' breaks (start_time ... end_time):
            the route points' times and the free knots'.
        knot_positions: (K+1, 2) p_tau at the knots: the route points (start,
            detour points, goals) and, at the free knots, the spline's position.
        knot_velocities: (K+1, 2) p_tau' at the knots (v_0 first, 0 last).
        free_knots: (K+1,) True at the free knots (one inside the last route
            segment, and one inside the first with a start acceleration).
        coefficients: (K, 4, 2) ``p(t) = sum_i c_i (t - t_k)^i`` on segment k.
        max_speed: a bound on |p_tau'| over all time (>= the true maximum).
        max_acceleration: the maximum of |p_tau''| over all time.
        max_jerk: the maximum of |p_tau'''| over all time.
        speed_limit: the requested v_max.
        obstacles: (n, 3) discs [x, y, radius].
        required_distances: (n,) R_j = radius_j + vehicle_radius + clearance
            (less for a disc whose clearance margin the start was inside).
        clearance_margin: certified min over t and j of |p_tau(t) - c_j| - R_j
            (>= 0; ``inf`` without obstacles).
        attempt: the ``PlanAttempt`` (rung of the fallback ladder) that produced
            this trajectory.
        rung: its index in the ladder that was walked.
    """

    trajectory: PiecewisePolynomial
    goals: np.ndarray
    goal_times: np.ndarray
    goal_knots: np.ndarray
    knot_times: np.ndarray
    knot_positions: np.ndarray
    knot_velocities: np.ndarray
    free_knots: np.ndarray
    coefficients: np.ndarray
    max_speed: float
    max_acceleration: float
    max_jerk: float
    speed_limit: float
    obstacles: np.ndarray
    required_distances: np.ndarray
    clearance_margin: float
    attempt: PlanAttempt | None = None
    rung: int | None = None

    @property
    def start_time(self) -> float:
        return float(self.knot_times[0])

    @property
    def end_time(self) -> float:
        """Arrival time at the final goal; the hover starts here."""
        return float(self.knot_times[-1])

    @property
    def final_goal(self) -> np.ndarray:
        return self.goals[-1]

    @property
    def start_acceleration(self) -> np.ndarray:
        """p_tau''(t_s)."""
        return 2.0 * self.coefficients[0, 2]

    @property
    def route_points(self) -> np.ndarray:
        """(R, 2) the route points (the knots that are not free)."""
        return self.knot_positions[~self.free_knots]

    def evaluate(self, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at ``times``, each (len(times), 2).

        Equal to the Drake trajectory and its derivatives (to rounding) and much
        cheaper than per-sample ``value(t)`` calls. Times after ``end_time`` give the
        hover (final goal, zero velocity and acceleration); times before
        ``start_time`` are clamped to it.
        """
        times = np.atleast_1d(np.asarray(times, dtype=float))
        breaks = self.knot_times
        segment = np.searchsorted(breaks, times, side="right") - 1
        np.clip(segment, 0, len(breaks) - 2, out=segment)
        tau = np.maximum(times - breaks[segment], 0.0)
        values = _polynomial_values(self.coefficients[segment], tau[:, None])
        hover = times >= breaks[-1]
        if hover.any():
            values[0, hover] = self.goals[-1]
            values[1:, hover] = 0.0
        return values[0], values[1], values[2]


def _polynomial_values(c, tau):
    """(3, ..., 2) position, velocity, acceleration of cubics with coefficients
    ``c[..., i, :]`` at local times ``tau`` (broadcast against ``c[..., 0, :]``)."""
    c0, c1, c2, c3 = c[..., 0, :], c[..., 1, :], c[..., 2, :], c[..., 3, :]
    values = np.empty((3,) + np.broadcast_shapes(c0.shape, tau.shape))
    values[0] = c0 + tau * (c1 + tau * (c2 + tau * c3))
    values[1] = c1 + tau * (2.0 * c2 + 3.0 * tau * c3)
    values[2] = 2.0 * c2 + 6.0 * tau * c3
    return values


def as_obstacles(obstacles) -> np.ndarray:
    """Returns obstacles as (n, 3) discs ``[x, y, radius]``.

    Args:
        obstacles: None, an (n, 3) array of discs, or an (n, 2) array of points
            (discs of radius 0).
    """
    if obstacles is None:
        return np.zeros((0, 3))
    array = np.asarray(obstacles, dtype=float) if not isinstance(
        obstacles, np.ndarray) else obstacles
    if array.size == 0:
        return np.zeros((0, 3))
    array = as_finite_array("obstacles", array, ndim=2)
    if array.shape[1] == 2:
        array = np.hstack([array, np.zeros((len(array), 1))])
    elif array.shape[1] != 3:
        raise ValueError(
            f"obstacles must have shape (n, 3) discs [x, y, r] or (n, 2) points, "
            f"got shape {array.shape}")
    if np.any(array[:, 2] < 0):
        raise ValueError(f"obstacles radii must be >= 0, got {array[:, 2]}")
    return array


def swept_discs(positions, radii, velocities, duration: float, *, spacing=None) -> np.ndarray:
    """Discs covering each moving obstacle's nominal sweep, for the planner.

    The planner routes around discs only; a moving obstacle (moving obstacles,
    docs/planning.md) is planned around as the capsule its disc sweeps at its
    nominal velocity over ``[0, duration]`` from ``positions``, covered by a
    chain of discs: discs of radius ``sqrt(r^2 + (h/2)^2)`` every ``h`` along
    the segment cover the capsule of radius r (each point of the segment is
    within h/2 of a chain centre).

    Args:
        positions: (n, 2) where the obstacles are now.
        radii: (n,) their radii.
        velocities: (n, 2) nominal velocities.
        duration: how long a sweep to cover, s (>= 0).
        spacing: h, m (default ``max(r, 0.1)`` per obstacle: the chain's discs
            are then at most 12% larger than the obstacle).

    Returns:
        (m, 3) discs [x, y, radius].
    """
    positions = as_finite_array("positions", positions, shape=(-1, 2))
    radii = as_finite_array("radii", radii, shape=(len(positions),))
    velocities = as_finite_array("velocities", velocities, shape=(len(positions), 2))
    duration = as_positive("duration", duration, allow_zero=True)
    discs = []
    for start, radius, velocity in zip(positions, radii, velocities):
        step = max(radius, 0.1) if spacing is None else as_positive("spacing", spacing)
        length = float(np.linalg.norm(velocity)) * duration
        count = max(1, int(math.ceil(length / step)) + 1)
        gap = length / (count - 1) if count > 1 else 0.0
        grown = math.sqrt(radius**2 + (0.5 * gap)**2)
        for fraction in np.linspace(0.0, 1.0, count):
            center = start + fraction * duration * velocity
            discs.append([center[0], center[1], grown])
    return np.array(discs, dtype=float).reshape(-1, 3)


def plan_trajectory(start_position, start_velocity, goals, obstacles=None, *,
                    max_speed: float, clearance: float, vehicle_radius: float = 0.0,
                    start_time: float = 0.0,
                    detour_margin: float = DEFAULT_DETOUR_MARGIN,
                    acceleration_limit: float = DEFAULT_ACCELERATION_LIMIT,
                    jerk_limit: float = DEFAULT_JERK_LIMIT, previous=None,
                    start_acceleration=None, ladder=None) -> PlannedTrajectory:
    """Plans an obstacle-free minimum-acceleration trajectory (Sec. V-B).

    See the module docstring for the method and its guarantees.

    Args:
        start_position: (2,) measured position y_p(t_s).
        start_velocity: (2,) measured velocity.
        goals: (m, 2) goals in order (a single (2,) goal is allowed); m >= 1.
        obstacles: (n, 3) discs [x, y, r], (n, 2) points, or None.
        max_speed: v_max > 0, m/s.
        clearance: margin >= 0 beyond radius + vehicle_radius, m.
        vehicle_radius: >= 0, m.
        start_time: t_s, s.
        detour_margin: > 0, how far beyond R_j the detour octagons lie, m.
        acceleration_limit: > 0, m/s^2: the time scaling also stretches segments
            until ``max_acceleration`` is at most this. The paper states no limit;
            without one a short segment that starts at the measured velocity could
            be shrunk to an arbitrarily fast turn.
        jerk_limit: > 0, m/s^3, or None (no limit): the time scaling also
            stretches segments until ``max_jerk`` is at most this. Soft: see the
            module docstring. The cascade's smooth tracking lag is about
            (2 zeta / omega_n) |p'''| = 0.1 s * |p'''|, and consecutive ZOH inputs
            differ by about |p'''| dt.
        previous: the plan in force (a ``PlannedTrajectory`` or ``OpenLoopPlan``),
            or None. When its remaining route still fits (same obstacles, the goals
            are its last goals, every leg from the new start is clear), the new
            plan keeps that route, its knot times and its free knots as the
            starting point of the time scaling, which then only stretches. A
            replan from a state on the old plan (with ``start_acceleration`` its
            p'' there) then reproduces its remainder: the old spline restricted to
            [t_s, end] is the unique spline of the new problem with those knots.
            From a nearby state it continues it smoothly; a next route point that
            is not a goal and that the start would need more than half the jerk
            limit to reach at its old time is dropped when the leg past it is
            clear. The continued plan is the warm rung of each tier of
            ``ladder``; the fresh rung is also planned and the earlier arrival at
            the final goal is returned (a tie keeps the continued plan).
        start_acceleration: None (p''(t_s) is free, as in a clamped spline) or
            (2,) a_0, m/s^2: p''(t_s) = a_0. From hover pass (0, 0); at a replan
            seam pass the input being commanded just before t_s (see
            ``online_simulation.seam_acceleration``), so the command has no step.
        ladder: the ``PlanAttempt`` rungs to walk, in order (module docstring,
            "Fallback ladder"); None is ``FULL_CLEARANCE_LADDER``. The result's
            ``attempt`` and ``rung`` say which rung produced it.

    Raises:
        ValueError: a bad argument, the start inside an obstacle (closer than
            radius + vehicle_radius), or a goal closer than R_j. A start inside
            only the clearance margin is allowed: that disc's required distance
            becomes ``radius + vehicle_radius + (distance - radius -
            vehicle_radius) / 2`` (see ``required_distances``).
        NoFeasibleTrajectoryError: no rung of ``ladder`` gave an obstacle-free
            route and spline.
    """
    start = as_finite_array("start_position", start_position, shape=(2,))
    velocity = as_finite_array("start_velocity", start_velocity, shape=(2,))
    acceleration = None if start_acceleration is None else as_finite_array(
        "start_acceleration", start_acceleration, shape=(2,))
    goals = as_finite_array("goals", goals)
    if goals.ndim == 1 and goals.shape == (2,):
        goals = goals[None, :]
    if goals.ndim != 2 or goals.shape[1] != 2:
        raise ValueError(f"goals must have shape (m, 2), got shape {goals.shape}")
    if len(goals) == 0:
        raise ValueError("goals must hold at least one goal, got none (shape (0, 2))")
    speed_limit = as_positive("max_speed", max_speed)
    clearance = as_positive("clearance", clearance, allow_zero=True)
    vehicle_radius = as_positive("vehicle_radius", vehicle_radius, allow_zero=True)
    start_time = float(as_finite_array("start_time", start_time, shape=()))
    detour_margin = as_positive("detour_margin", detour_margin)
    acceleration_limit = as_positive("acceleration_limit", acceleration_limit)
    jerk_limit = np.inf if jerk_limit is None else as_positive("jerk_limit", jerk_limit)
    discs = as_obstacles(obstacles)
    tiers = ladder_tiers(FULL_CLEARANCE_LADDER if ladder is None else ladder)
    body = discs[:, 2] + vehicle_radius
    _check_outside("start_position", start[None, :], discs, body, "radius + vehicle_radius")

    # A start faster than v_max cannot slow down at once, and a start that turns or
    # whose acceleration pushes it on briefly speeds up: the first route segment's
    # speed cap gets 2 % of slack above |v_0| (it is v_max for a start at rest or,
    # without a start acceleration, at or below v_max). Likewise a start
    # acceleration above acceleration_limit caps the first segment at 1.02 |a_0|.
    measured_speed = float(np.linalg.norm(velocity))
    first_speed_cap = speed_limit
    if measured_speed > speed_limit or acceleration is not None:
        first_speed_cap = max(speed_limit, 1.02 * measured_speed)
    start_norm = 0.0 if acceleration is None else float(np.linalg.norm(acceleration))
    first_acceleration_cap = (acceleration_limit if start_norm <= acceleration_limit
                              else 1.02 * start_norm)

    # The fallback ladder (module docstring): tier by tier, the first with a
    # feasible plan gives the earliest arrival among its rungs. Tiers that come to
    # the same clearance and jerk limit (e.g. every jerk scale without a limit) are
    # tried once; routes are made once per clearance.
    required_by_clearance, routes = {}, {}
    tried = set()
    error, message = None, "the fallback ladder made no attempt"
    best = None
    for tier in tiers:
        clearance_scale, jerk_scale, catch_up = tier[0][1].tier
        if best is not None and not catch_up:
            break
        if catch_up and not _late(None if best is None else best[0], previous):
            continue
        margin = clearance * clearance_scale
        limit = jerk_limit * jerk_scale
        if (margin, limit) in tried:
            continue
        tried.add((margin, limit))
        if margin not in required_by_clearance:
            required_by_clearance[margin] = _required_distances(start, goals, discs, body,
                                                                margin)
        required = required_by_clearance[margin]
        caps = (speed_limit, first_speed_cap, acceleration_limit, first_acceleration_cap,
                limit)
        candidates = []
        for rung, attempt in tier:
            if attempt.warm:
                continued = _continued_route(previous, start, velocity, acceleration,
                                             start_time, goals, discs, required,
                                             detour_margin, limit)
                if continued is None:
                    continue    # nothing to continue: the tier's fresh rung plans
                points, goal_index, durations, kept = continued
                try:
                    candidates.append((_ramped(
                        lambda ramp, repairs: _plan_route(
                            points, goal_index, durations, ramp, velocity, acceleration,
                            caps, start_time, goals, discs, required, shrink=False,
                            repairs=repairs, **_second_try(repairs)),
                        kept, acceleration, points, previous, fresh=False), rung, attempt))
                except NoFeasibleTrajectoryError as failure:
                    error = failure
                    message = ("the continued plan's stretch-only timing or clearance "
                               "repair failed")
                continue
            try:
                if margin not in routes:
                    try:
                        routes[margin] = _route(start, velocity, goals, discs, required,
                                                detour_margin)
                    except NoFeasibleTrajectoryError as failure:
                        routes[margin] = failure
                if isinstance(routes[margin], NoFeasibleTrajectoryError):
                    raise routes[margin]
                points, goal_index = routes[margin]
                candidates.append((_ramped(
                    lambda ramp, repairs: _plan_route(
                        points, goal_index, None, ramp, velocity, acceleration, caps,
                        start_time, goals, discs, required, shrink=True, repairs=repairs,
                        **_second_try(repairs)),
                    (None, None), acceleration, points, previous, fresh=True), rung, attempt))
            except _ClearanceNotKept as failure:
                error = failure
                certified, repair, knots = failure.args
                message = (
                    f"could not keep the clearance R = radius + {vehicle_radius:g} + "
                    f"{margin:g} m from every obstacle (certified margin {certified:.3g} m "
                    f"after {repair} repairs, {knots} knots; a start close to an "
                    f"obstacle and moving toward it may have no room to turn at "
                    f"acceleration_limit {acceleration_limit:g} m/s^2); obstacles "
                    f"{discs.tolist()}")
            except NoFeasibleTrajectoryError as failure:
                error, message = failure, str(failure)
        if candidates:
            # The earliest arrival at the final goal; min keeps the first on a tie.
            earliest = min(candidates, key=lambda c: c[0].end_time)
            if not catch_up or (earliest[0].end_time
                                < best[0].end_time - CATCH_UP_DELAY):
                best = earliest
    if best is not None:
        trajectory, rung, attempt = best
        return replace(trajectory, attempt=attempt, rung=rung)
    raise NoFeasibleTrajectoryError(
        f"no rung of the fallback ladder gave a plan ({len(tried)} tiers tried); last: "
        f"{message}") from error


def _ramped(plan_route, kept, acceleration, points, previous, fresh) -> PlannedTrajectory:
    """``plan_route(kept, repairs)``; when that places a new start ramp (a start
    acceleration, no old ramp kept) in a first route segment that is not the last,
    also ``plan_route`` with the ramp at ``_LONG_RAMP_FRACTION``, and the earlier
    of the two. A fresh plan (``fresh``) always tries both (its timing is redone
    anyway); a continued one only when the first fails or arrives more than
    ``CATCH_UP_DELAY`` later than ``previous`` (on time, it keeps the timing)."""
    try:
        planned, error = plan_route(kept, _MAX_REPAIRS), None
    except NoFeasibleTrajectoryError as failure:
        planned, error = None, failure
    if (kept[0] is None and acceleration is not None and len(points) > 2
            and (fresh or planned is None or _late(planned, previous))):
        try:
            # Without clearance repairs or ramp shortening: the long ramp is a
            # cheap second try, not a fallback (a rung's failure is its default
            # ramp's).
            longer = plan_route((_LONG_RAMP_FRACTION, kept[1]), 0)
        except NoFeasibleTrajectoryError:
            longer = None
        if longer is not None and (planned is None or longer.end_time < planned.end_time):
            return longer
    if planned is None:
        raise error
    return planned


def _second_try(repairs) -> dict:
    # The long ramp's second try (no repairs) is not shortened either, and its
    # timing gets a third of the iterations: it bounds the cost of a check.
    if repairs:
        return {}
    return dict(shortening=(1.0,), iterations=_MAX_TIMING_ITERATIONS // 3)


def _late(trajectory, previous) -> bool:
    """Whether ``trajectory`` arrives more than ``CATCH_UP_DELAY`` later than the
    plan in force (False without either)."""
    if trajectory is None or previous is None:
        return False
    old = previous if isinstance(previous, PlannedTrajectory) else getattr(
        previous, "trajectory", None)
    if not isinstance(old, PlannedTrajectory):
        return False
    return trajectory.end_time > old.end_time + CATCH_UP_DELAY


def _required_distances(start, goals, discs, body, clearance):
    """R_j = radius_j + vehicle_radius + clearance, less for a disc whose margin the
    start has drifted into; ValueError for a goal closer than R_j."""
    required = body + clearance
    if len(discs):
        # A measured start that drifted into the clearance margin (but not into the
        # obstacle) is planned with that disc's margin halved to what the start has.
        start_distance = np.linalg.norm(discs[:, :2] - start, axis=1)
        required = np.where(start_distance < required,
                            body + 0.5 * (start_distance - body), required)
    _check_outside("goals", goals, discs, required,
                   "radius + vehicle_radius + clearance")
    return required


class _ClearanceNotKept(NoFeasibleTrajectoryError):
    """Raised by _plan_route with (certified margin, repairs, knots)."""


def _plan_route(points, goal_index, durations, kept, velocity, acceleration, caps,
                start_time, goals, discs, required, shrink, repairs=_MAX_REPAIRS,
                shortening=_RAMP_SHORTENING, iterations=_MAX_TIMING_ITERATIONS):
    """Time scaling and clearance repair (at most ``repairs`` rounds, the start
    ramp shortened by ``shortening`` when no timing works) of one route (steps 2-3
    of the module docstring); the assembled ``PlannedTrajectory``."""
    speed_limit, first_speed_cap, acceleration_limit, first_acceleration_cap, jerk_limit = caps
    free = _free_fractions(len(points) - 1, acceleration is not None, kept)
    for repair in range(repairs + 1):
        count = len(points) - 1
        speed_caps = np.full(count, speed_limit)
        speed_caps[0] = first_speed_cap
        acceleration_caps = np.full(count, acceleration_limit)
        acceleration_caps[0] = first_acceleration_cap
        for ramp in shortening if free[0] is not None else (1.0,):
            # A start acceleration against the way to go adds speed over the whole
            # ramp, however the segment is timed: shorten the ramp when that fails.
            attempt = (None if free[0] is None else ramp * free[0], free[1])
            try:
                timed = _time_scaled_spline(points, velocity, acceleration, attempt,
                                            speed_caps, acceleration_caps, jerk_limit,
                                            durations, shrink=shrink,
                                            iterations=iterations)
                break
            except NoFeasibleTrajectoryError:
                if ramp == shortening[-1] or free[0] is None:
                    raise
        (durations, spline), free = timed, attempt
        certified = _certified_distance(spline, discs, required)
        violating = np.logical_or.reduceat(np.any(certified < 0.0, axis=1),
                                           spline.route_index[:-1])
        if not np.any(violating):
            return _assemble(spline, certified, start_time, goals, goal_index,
                             speed_limit, discs, required)
        if repair == repairs or len(points) + np.count_nonzero(violating) > _MAX_KNOTS:
            break
        points, goal_index, durations, free = _split_legs(points, goal_index, durations,
                                                          free, violating)
    raise _ClearanceNotKept(float(certified.min()), repair, len(points))


def route_points(start_position, goals, obstacles=None, *, vehicle_radius: float = 0.0,
                 margin: float = 1e-3) -> np.ndarray:
    """The obstacle-free polyline the planner would route through (start, detour
    vertices and goals, (P, 2)), keeping ``radius + vehicle_radius + margin`` from
    every disc, for a start at rest.

    Raises:
        NoFeasibleTrajectoryError: some goal is reached by no such route (enclosed
            by overlapping obstacles).
    """
    start = as_finite_array("start_position", start_position, shape=(2,))
    goals = as_finite_array("goals", goals, shape=(-1, 2))
    discs = as_obstacles(obstacles)
    required = discs[:, 2] + as_positive("vehicle_radius", vehicle_radius, allow_zero=True)
    points, _ = _route(start, np.zeros(2), goals, discs, required,
                       as_positive("margin", margin))
    return points


def remaining_goals(goals, plan, time: float, measured_position,
                    goal_tolerance: float) -> np.ndarray:
    """The goals still to visit at a check (Sec. V-B and Algorithm 1, line 6).

    Goals are retired in order. An intermediate goal is retired once the plan's
    arrival time at it has passed (``goal_times[i] <= time``) or the measured
    position is within ``lambda_g`` of it. The final goal is retired, and the
    mission ends, only when it is the first remaining goal and the measurement is
    within ``lambda_g`` of it (the paper's ``||y_p(t_s) - p_g|| <= lambda_g``); an
    empty (0, 2) result means the mission is over.

    Args:
        goals: (m, 2) the goals ``plan`` was planned through.
        plan: the ``PlannedTrajectory`` (or an object with ``.trajectory`` that is
            one, such as an ``OpenLoopPlan``) planned through ``goals``.
        time: the check time t_s.
        measured_position: (2,) y_p(t_s).
        goal_tolerance: lambda_g >= 0, m.
    """
    trajectory = plan if isinstance(plan, PlannedTrajectory) else getattr(
        plan, "trajectory", None)
    if not isinstance(trajectory, PlannedTrajectory):
        raise ValueError(f"plan must be a PlannedTrajectory or OpenLoopPlan, got {plan!r}")
    goals = as_finite_array("goals", goals, shape=(-1, 2))
    if len(goals) != len(trajectory.goal_times):
        raise ValueError(
            f"goals has {len(goals)} goals but plan was planned through "
            f"{len(trajectory.goal_times)}")
    time = float(as_finite_array("time", time, shape=()))
    position = as_finite_array("measured_position", measured_position, shape=(2,))
    tolerance = as_positive("goal_tolerance", goal_tolerance, allow_zero=True)
    retired = 0
    last = len(goals) - 1
    while retired <= last:
        reached = np.linalg.norm(position - goals[retired]) <= tolerance
        passed = retired < last and trajectory.goal_times[retired] <= time
        if not (reached or passed):
            break
        retired += 1
    return goals[retired:].copy()


def _absorbing_jerk(previous, start, velocity, acceleration, start_time, duration):
    """A bound on the jerk a cubic needs to absorb the start's deviation from the
    ``previous`` plan (position dp, velocity dv, acceleration da) within
    ``duration``: ``6 (|dp| / T^3 + |dv| / T^2 + |da| / (2 T))``."""
    position, old_velocity, old_acceleration = (v[0] for v in previous.evaluate([start_time]))
    deviation = [np.linalg.norm(start - position), np.linalg.norm(velocity - old_velocity),
                 0.0 if acceleration is None else np.linalg.norm(
                     acceleration - old_acceleration)]
    return 6.0 * (deviation[0] / duration**3 + deviation[1] / duration**2
                  + 0.5 * deviation[2] / duration)


def _continued_route(previous, start, velocity, acceleration, start_time, goals, discs,
                     required, margin, jerk_limit):
    """(points, goal_index, durations, kept) continuing ``previous`` from the new
    start at ``start_time``, or None when it does not fit (see ``plan_trajectory``).

    ``kept`` holds the fractions of the previous plan's free knots after
    ``start_time`` in the new first and last route segments (None where there is
    none), so that the new spline can have the same knots as the old one.
    """
    if previous is not None and not isinstance(previous, PlannedTrajectory):
        previous = getattr(previous, "trajectory", None)
        if not isinstance(previous, PlannedTrajectory):
            raise ValueError("previous must be a PlannedTrajectory, an OpenLoopPlan or None")
    if previous is None:
        return None
    old_goals, count = previous.goals, len(goals)
    if (count > len(old_goals) or not np.array_equal(old_goals[len(old_goals) - count:], goals)
            or not np.array_equal(previous.obstacles, discs)
            or not np.array_equal(previous.required_distances, required)):
        return None
    route = np.flatnonzero(~previous.free_knots)
    times = previous.knot_times[route]
    first = int(np.searchsorted(times, start_time, side="right"))
    goal_knots = np.searchsorted(route, previous.goal_knots[len(old_goals) - count:])
    if first >= len(times) or goal_knots[0] < first:
        return None
    points = np.vstack([start, previous.knot_positions[route[first:]]])
    durations = np.diff(np.concatenate([[start_time], times[first:]]))
    goal_index = goal_knots - first + 1
    if durations[0] < _MIN_DURATION or np.linalg.norm(points[1] - start) <= _MERGE_DISTANCE:
        # The start is at the next knot: merge it into the start.
        if len(durations) == 1:
            return None
        points = np.delete(points, 1, axis=0)
        durations = np.concatenate([[durations[0] + durations[1]], durations[2:]])
        goal_index = np.maximum(goal_index - 1, 0)
    if len(points) > 2 and not np.any(goal_index == 1) and _absorbing_jerk(
            previous, start, velocity, acceleration, start_time, durations[0]) > (
            0.5 * jerk_limit):
        # Passing the next route point, which is not a goal (a detour or repair
        # point), at its old time would take more than half the jerk limit just to
        # absorb the start's deviation from the old plan: drop it if the leg past it
        # is clear.
        if _legs_clear(points[[0, 2]], discs, required, margin):
            points = np.delete(points, 1, axis=0)
            durations = np.concatenate([[durations[0] + durations[1]], durations[2:]])
            goal_index = goal_index - 1
    if not _legs_clear(points, discs, required, margin):
        return None
    durations = np.maximum(durations, _MIN_DURATION)
    route_times = start_time + np.concatenate([[0.0], np.cumsum(durations)])
    free_times = previous.knot_times[previous.free_knots]
    kept = [None, None]
    for which, time, segment in ((0, free_times[0], 0),
                                 (1, free_times[-1], len(durations) - 1)):
        inside = min(time - route_times[segment], route_times[segment + 1] - time)
        if inside >= _MIN_DURATION and (which == 1 or len(free_times) == 2):
            kept[which] = float((time - route_times[segment]) / durations[segment])
    if kept[0] is not None and _absorbing_jerk(
            previous, start, velocity, acceleration, start_time,
            free_times[0] - start_time) > jerk_limit:
        # The old start ramp ends too soon to absorb the start's deviation within the
        # jerk limit; its fraction would stay fixed while the timing stretches the
        # whole route segment to lengthen it (176 s of delay measured a step before
        # the knot): start a new ramp instead.
        kept[0] = None
    return points, goal_index, durations, tuple(kept)


def _legs_clear(points, discs, required, margin):
    """Whether every leg of the polyline keeps the route graph's edge distances."""
    if len(discs) == 0:
        return True
    spare = _spare(points, discs, required)
    return bool(np.all(_segment_distances(points[:-1], points[1:], discs[:, :2])
                       >= _edge_thresholds(spare[:-1], spare[1:], required, margin)))


def _check_outside(name, points, discs, required, meaning):
    if len(discs) == 0:
        return
    distance = np.linalg.norm(points[:, None, :] - discs[None, :, :2], axis=2)
    inside = np.argwhere(distance < required[None, :])
    if len(inside):
        i, j = inside[0]
        where = f"{name}[{i}] = {points[i].tolist()}" if name == "goals" else (
            f"{name} {points[i].tolist()}")
        raise PlanningError(
            f"{where} is inside obstacle {j} {discs[j].tolist()}: distance "
            f"{distance[i, j]:.4g} m < required {required[j]:.4g} m ({meaning})")


def _segment_distances(a, b, centers):
    """Distances (E, n) from each center to each segment a[e] -> b[e]."""
    direction = b - a
    length_squared = np.maximum(np.einsum("ij,ij->i", direction, direction), 1e-300)
    relative = centers[None, :, :] - a[:, None, :]
    s = np.einsum("enk,ek->en", relative, direction) / length_squared[:, None]
    np.clip(s, 0.0, 1.0, out=s)
    offset = relative - s[:, :, None] * direction[:, None, :]
    return np.sqrt(np.einsum("enk,enk->en", offset, offset))


def _spare(points, discs, required):
    """(P, n) distance of each point to each disc center minus R_j."""
    offset = points[:, None, :] - discs[None, :, :2]
    return np.sqrt(np.einsum("pnk,pnk->pn", offset, offset)) - required[None, :]


def _edge_thresholds(spare_a, spare_b, required, margin):
    # An edge keeps R_j + margin/2, or less next to an end point that is itself
    # closer than that (a measured start close to a disc), but always > R_j.
    slack = np.minimum(np.minimum(spare_a, spare_b), margin)
    return required[None, :] + 0.5 * np.maximum(slack, 0.0)


def _route(start, velocity, goals, discs, required, margin):
    """Route points (P, 2) and, per goal, the index of its route point."""
    ends = np.vstack([start, goals])
    lengths = np.linalg.norm(np.diff(ends, axis=0), axis=1)
    blocked = np.zeros(len(goals), dtype=bool)
    if len(discs):
        spare = _spare(ends, discs, required)
        clear = _segment_distances(ends[:-1], ends[1:], discs[:, :2]) >= _edge_thresholds(
            spare[:-1], spare[1:], required, margin)
        blocked = ~np.all(clear, axis=1)
    points = [start]
    goal_index = []
    for leg, goal in enumerate(goals):
        # A goal at the previous point is merged with it, except a first goal at a
        # moving start: the vehicle must loop back to it.
        moving = len(points) == 1 and np.any(velocity != 0.0)
        if lengths[leg] > _MERGE_DISTANCE or moving:
            if blocked[leg]:
                points.extend(_detour(points[-1], goal, discs, required, margin))
            points.append(goal)
        goal_index.append(len(points) - 1)
    if len(points) == 1:
        # At rest on the only goal: one constant segment, then the hover.
        points.append(start)
        goal_index = [1] * len(goals)
    return np.array(points), np.array(goal_index)


@lru_cache(maxsize=32)
def _octagon_graph(disc_bytes, required_bytes, margin):
    """The route graph's fixed part, cached (obstacles rarely change between checks).

    Returns the vertices (V, 2) of the octagons around the grown discs that keep
    margin/2 from every disc, their spare distances (V, n), the all-pairs shortest
    free-path lengths between vertices (V, V) (inf if none) and the next vertex on
    each such path (V, V) (Floyd-Warshall).
    """
    discs = np.frombuffer(disc_bytes).reshape(-1, 3)
    required = np.frombuffer(required_bytes)
    # Flat sides facing +-x and +-y, so axis-aligned legs get symmetric detours.
    angles = np.pi / 8 + np.arange(8) * np.pi / 4
    radii = (required + margin) / np.cos(np.pi / 8)
    vertices = (discs[:, None, :2] + radii[:, None, None]
                * np.stack([np.cos(angles), np.sin(angles)], axis=1)[None]).reshape(-1, 2)
    spare = _spare(vertices, discs, required)
    keep = np.all(spare > 0.5 * margin, axis=1)
    vertices, spare = vertices[keep], spare[keep]
    count = len(vertices)
    distance = np.full((count, count), np.inf)
    np.fill_diagonal(distance, 0.0)
    if count > 1:
        i, j = np.triu_indices(count, k=1)
        free = np.all(_segment_distances(vertices[i], vertices[j], discs[:, :2])
                      >= _edge_thresholds(spare[i], spare[j], required, margin), axis=1)
        lengths = np.linalg.norm(vertices[i] - vertices[j], axis=1)
        distance[i[free], j[free]] = lengths[free]
        distance[j[free], i[free]] = lengths[free]
    following = np.tile(np.arange(count), (count, 1))
    for k in range(count):
        through = distance[:, k:k + 1] + distance[k:k + 1, :]
        better = through < distance
        distance = np.where(better, through, distance)
        following = np.where(better, following[:, k:k + 1], following)
    for value in (vertices, spare, distance, following):
        value.setflags(write=False)
    return vertices, spare, distance, following


def _detour(p, q, discs, required, margin):
    """Intermediate route points of the shortest free path from p to q through
    the octagon vertices (the straight leg p -> q is known to be blocked)."""
    vertices, vertex_spare, distance, following = _octagon_graph(
        discs.tobytes(), required.tobytes(), float(margin))
    count = len(vertices)
    reach = []
    for end in (p, q):
        ends = np.broadcast_to(end, (count, 2))
        end_spare = np.broadcast_to(_spare(end[None, :], discs, required),
                                    (count, len(discs)))
        free = np.all(_segment_distances(ends, vertices, discs[:, :2])
                      >= _edge_thresholds(end_spare, vertex_spare, required, margin), axis=1)
        reach.append(np.where(free, np.linalg.norm(vertices - end, axis=1), np.inf))
    total = reach[0][:, None] + distance + reach[1][None, :]
    best = int(np.argmin(total)) if count else 0
    if count == 0 or not np.isfinite(total.flat[best]):
        raise NoFeasibleTrajectoryError(
            f"no obstacle-free route from {p.tolist()} to {q.tolist()} around "
            f"obstacles {discs.tolist()} (required distances {required.tolist()})")
    first, last = divmod(best, count)
    path = [first]
    while path[-1] != last:
        path.append(int(following[path[-1], last]))
    return [vertices[k] for k in path]


@dataclass(frozen=True)
class _Spline:
    points: np.ndarray        # (R, 2) route points
    durations: np.ndarray     # (R-1,) route segment durations
    free: tuple               # (start_fraction or None, end_fraction), see _knot_layout
    breaks: np.ndarray        # (K+1,) knot times from 0: route points and free knots
    free_knots: np.ndarray    # (K+1,) True at the free knots
    route_index: np.ndarray   # (R,) knot index of each route point
    positions: np.ndarray     # (K+1, 2)
    velocities: np.ndarray    # (K+1, 2)
    coefficients: np.ndarray  # (K, 4, 2)
    speed_bounds: np.ndarray  # (K,)
    acceleration_bounds: np.ndarray  # (K,)
    jerk_bounds: np.ndarray   # (K,) |p'''| (constant on each cubic)

    def per_route_segment(self, values):
        """The maximum of per-knot-segment ``values`` over each route segment."""
        return np.maximum.reduceat(values, self.route_index[:-1])


def _knot_layout(points, durations, free):
    """Knot times (from 0), positions (free ones 0), and the free-knot mask.

    ``free = (start_fraction, end_fraction)``: a free knot at that fraction of the
    first route segment (none if ``start_fraction`` is None) and of the last one.
    """
    # Filled in place: this runs at every iteration of the time scaling.
    start_fraction, end_fraction = free
    count = len(points)
    route_times = np.empty(count)
    route_times[0] = 0.0
    np.asarray(durations).cumsum(out=route_times[1:])
    if start_fraction is None:
        breaks = np.empty(count + 1)
        breaks[:-2] = route_times[:-1]
        positions = np.zeros((count + 1, 2))
        positions[:-2] = points[:-1]
    else:
        breaks = np.empty(count + 2)
        breaks[0], breaks[1] = 0.0, start_fraction * durations[0]
        breaks[2:-2] = route_times[1:-1]
        positions = np.zeros((count + 2, 2))
        positions[0] = points[0]
        positions[2:-2] = points[1:-1]
    breaks[-2], breaks[-1] = route_times[-2] + end_fraction * durations[-1], route_times[-1]
    positions[-1] = points[-1]
    return breaks, positions, _free_mask(len(breaks), start_fraction is not None)


@lru_cache(maxsize=256)
def _free_mask(knots, start_constrained):
    mask = np.zeros(knots, dtype=bool)
    mask[-2] = True
    if start_constrained:
        mask[1] = True
    mask.setflags(write=False)
    return mask


@lru_cache(maxsize=256)
def _route_index(knots, start_constrained):
    index = np.flatnonzero(~_free_mask(knots, start_constrained))
    index.setflags(write=False)
    return index


@lru_cache(maxsize=256)
def _spline_system(count, start_constrained):
    """Index arrays of the linear system of ``_spline_knots`` for ``count`` knot
    segments: (rows, columns) of the entries, in the order ``_spline_knots`` lists
    their values, and the unknown and known columns. Columns 0..count are V_0..V_K,
    count+1.. are P_0..P_K."""
    knot = np.arange(1, count)
    row = knot - 1
    p = count + 1
    rows = [row] * 6
    columns = [knot - 1, knot, knot + 1, p + knot - 1, p + knot, p + knot + 1]
    r = count - 1
    if start_constrained:
        rows.append(np.full(4, r))
        columns.append(np.array([0, 1, p, p + 1]))
        r += 1
    rows.append(np.full(4, r))
    columns.append(np.array([count - 1, count, p + count - 1, p + count]))
    free = np.flatnonzero(_free_mask(count + 1, start_constrained))
    unknown = np.concatenate([np.arange(1, count), p + free])
    known = np.setdiff1d(np.arange(2 * p), unknown)
    result = (np.concatenate(rows), np.concatenate(columns), unknown, known, r + 1)
    for value in result[:4]:
        value.setflags(write=False)
    return result


def _spline_knots(breaks, durations, positions, free_knots, start_velocity,
                  start_acceleration):
    """Knot velocities and free-knot positions of the C2 cubic spline (eqs. below).

    Unknowns: the velocities V_1 .. V_{K-1} and the positions of the free knots; the
    route points' positions, V_0 = v_0 and V_K = 0 are given. Equations: continuity
    of p'' at every interior knot i,
    ``V_{i-1}/T_{i-1} + 2 V_i (1/T_{i-1} + 1/T_i) + V_{i+1}/T_i
    = 3 (D_{i-1}/T_{i-1}^2 + D_i/T_i^2)`` with D the chord of each knot segment,
    plus p''(end) = 0 and, when given, p''(start) = a_0. One free knot per end
    acceleration condition makes the system square; it is nonsingular (the spline
    is the unique minimizer of a strictly convex problem, see the module docstring).
    ``durations`` are the knot segments' durations, ``np.diff(breaks)``.
    """
    count = len(durations)
    constrained = start_acceleration is not None
    rows, columns, unknown, known, equations = _spline_system(count, constrained)
    inverse = 1.0 / durations
    inverse2 = 3.0 * inverse**2
    values = [inverse[:-1], 2.0 * (inverse[:-1] + inverse[1:]), inverse[1:],
              inverse2[:-1], inverse2[1:] - inverse2[:-1], -inverse2[1:]]
    rhs = np.zeros((equations, 2))
    if constrained:
        # p''(0) = 6 D_0/T_0^2 - (4 V_0 + 2 V_1)/T_0 = a_0, halved and negated.
        values.append([2.0 * inverse[0], inverse[0], inverse2[0], -inverse2[0]])
        rhs[count - 1] = -0.5 * start_acceleration
    # p''(end) = -6 D/T^2 + (2 V_{K-1} + 4 V_K)/T = 0, halved.
    values.append([inverse[-1], 2.0 * inverse[-1], inverse2[-1], -inverse2[-1]])
    matrix = np.zeros((equations, 2 * count + 2))
    matrix[rows, columns] = np.concatenate(values)
    # Relative to the start (the equations are translation invariant), so that a
    # route that does not move gives exact zeros.
    origin = positions[0]
    given = np.zeros((2 * count + 2, 2))
    given[0] = start_velocity
    np.subtract(positions, origin, out=given[count + 1:])
    given = given[known]
    solution = np.linalg.solve(matrix[:, unknown], rhs - matrix[:, known] @ given)
    velocities = np.zeros((count + 1, 2))
    velocities[0] = start_velocity
    velocities[1:-1] = solution[:count - 1]
    positions = positions.copy()
    positions[free_knots] = origin + solution[count - 1:]
    return positions, velocities


def _hermite_coefficients(points, velocities, durations):
    chords = points[1:] - points[:-1]
    T = durations[:, None]
    v0, v1 = velocities[:-1], velocities[1:]
    coefficients = np.empty((len(durations), 4, 2))
    coefficients[:, 0] = points[:-1]
    coefficients[:, 1] = v0
    coefficients[:, 2] = (3.0 * chords / T - 2.0 * v0 - v1) / T
    coefficients[:, 3] = (-2.0 * chords / T + v0 + v1) / T**2
    return coefficients


_UNIT_GRID = np.linspace(0.0, 1.0, _PIECES + 1)


def _make_spline(points, durations, free, start_velocity, start_acceleration):
    breaks, positions, free_knots = _knot_layout(points, durations, free)
    knot_durations = breaks[1:] - breaks[:-1]
    positions, velocities = _spline_knots(breaks, knot_durations, positions, free_knots,
                                          start_velocity, start_acceleration)
    coefficients = _hermite_coefficients(positions, velocities, knot_durations)
    # Velocity and acceleration (K, S+1, 2) on the certificate grid.
    tau = (knot_durations[:, None] * _UNIT_GRID[None, :])[:, :, None]
    c1, c2, c3 = (coefficients[:, None, i] for i in (1, 2, 3))
    acceleration = 2.0 * c2 + 6.0 * tau * c3
    velocity = c1 + tau * (2.0 * c2 + 3.0 * tau * c3)
    h = (knot_durations / _PIECES)[:, None, None]
    # Quadratic Bezier control points of v on each piece (convex-hull bound).
    middle = velocity[:, :-1] + 0.5 * h * acceleration[:, :-1]
    speed_bounds = np.sqrt(np.maximum(
        np.einsum("ksc,ksc->ks", velocity, velocity).max(axis=1),
        np.einsum("ksc,ksc->ks", middle, middle).max(axis=1)))
    ends = acceleration[:, [0, -1]]
    acceleration_bounds = np.sqrt(np.einsum("kec,kec->ke", ends, ends).max(axis=1))
    # The jerk 6 c_3 is constant on each cubic.
    jerk_bounds = 6.0 * np.sqrt(np.einsum("kc,kc->k", coefficients[:, 3], coefficients[:, 3]))
    return _Spline(points, durations, free, breaks, free_knots,
                   _route_index(len(breaks), free[0] is not None), positions, velocities,
                   coefficients, speed_bounds, acceleration_bounds, jerk_bounds)


def _time_scaled_spline(points, start_velocity, start_acceleration, free, speed_cap,
                        acceleration_cap, jerk_cap, durations=None, shrink=True,
                        iterations=_MAX_TIMING_ITERATIONS):
    """Stretches (and, with ``shrink``, shrinks) each route segment until its
    certified speed is <= speed_cap, its acceleration <= acceleration_cap and its
    jerk <= jerk_cap, and, when shrinking, one of them is near its limit (>= _LOW of
    it, in time-scale terms: speed scales as 1/T, acceleration as 1/T^2 and jerk as
    1/T^3). The free knots keep their fractions of their route segments.
    """
    if durations is None:
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        durations = np.maximum(lengths / (0.8 * speed_cap), _MIN_DURATION)
    best = None
    for iteration in range(iterations):
        spline = _make_spline(points, durations, free, start_velocity, start_acceleration)
        ratio = np.maximum(np.maximum(
            spline.per_route_segment(spline.speed_bounds) / speed_cap,
            np.sqrt(spline.per_route_segment(spline.acceleration_bounds) / acceleration_cap)),
            np.cbrt(spline.per_route_segment(spline.jerk_bounds) / jerk_cap))
        over = ratio > 1.0
        feasible = not over.any()
        if feasible:
            best = spline
        adjust = over | ((ratio < _LOW) & shrink & (iteration < iterations // 2))
        if feasible and not adjust.any():
            break
        # Shrinking aims into [_LOW, 1]; stretch-only (a continued plan) stretches
        # just past the limit, so a small excess costs a small delay.
        factor = np.where(adjust, np.clip(ratio / (_AIM if shrink else _STRETCH_AIM),
                                          0.5, 3.0), 1.0)
        durations = np.clip(durations * factor, _MIN_DURATION, _MAX_DURATION)
    if best is None:
        raise NoFeasibleTrajectoryError(
            f"time scaling did not bring the speed bound under {speed_cap.max():g} m/s, "
            f"the acceleration under {acceleration_cap.max():g} m/s^2 and the jerk under "
            f"{jerk_cap:g} m/s^3 (last bounds {spline.speed_bounds.max():.4g} m/s, "
            f"{spline.acceleration_bounds.max():.4g} m/s^2, "
            f"{spline.jerk_bounds.max():.4g} m/s^3)")
    return best.durations, best


def _certified_distance(spline, discs, required):
    """(K, n) certified min over each knot segment of |p(t) - c_j| - R_j."""
    count = len(spline.coefficients)
    if len(discs) == 0:
        return np.zeros((count, 0))
    h = np.diff(spline.breaks) / _PIECES
    # Positions (K, S+1, 2) on the certificate grid.
    samples = _polynomial_values(
        spline.coefficients[:, None], (h[:, None] * np.arange(_PIECES + 1))[:, :, None])[0]
    a = samples[:, :-1].reshape(-1, 2)
    b = samples[:, 1:].reshape(-1, 2)
    distance = _segment_distances(a, b, discs[:, :2]).reshape(count, _PIECES, -1)
    interpolation_error = spline.acceleration_bounds * h**2 / 8.0
    return distance.min(axis=1) - interpolation_error[:, None] - required[None, :]


def _free_fractions(segments, start_constrained, kept=(None, None)):
    """(start_fraction, end_fraction) of the free knots (see ``_knot_layout``).

    ``kept`` are the fractions of the previous plan's free knots in the new first
    and last route segments (warm start, None where there is none): they stay, so
    that the old plan's remainder is a spline of the new problem, except an end one
    that leaves less than 2 _RAMP_FRACTION of a single remaining segment before it
    (the final cubic, at rest in acceleration, then has no room to take up the
    start's deviation). Otherwise the free knots go to _RAMP_FRACTION of the first
    and 1 - _RAMP_FRACTION of the last route segment.
    """
    end = kept[1]
    if end is None or (segments == 1 and start_constrained and kept[0] is None
                       and end < 2.0 * _RAMP_FRACTION):
        end = 1.0 - _RAMP_FRACTION
    start = None
    if start_constrained:
        if kept[0] is not None:
            start = kept[0]
        else:
            start = min(_RAMP_FRACTION, 0.5 * end) if segments == 1 else _RAMP_FRACTION
    return start, end


def _split_legs(points, goal_index, durations, free, violating):
    """Inserts the midpoint of every violating route segment's chord; a free knot in
    a split segment goes back to its default place in the new first or last one."""
    new_points = [points[0]]
    new_durations = []
    mapping = np.zeros(len(points), dtype=int)
    for k in range(len(durations)):
        if violating[k]:
            new_points.append(0.5 * (points[k] + points[k + 1]))
            new_durations.extend([0.5 * durations[k]] * 2)
        else:
            new_durations.append(durations[k])
        new_points.append(points[k + 1])
        mapping[k + 1] = len(new_points) - 1
    start, end = free
    if start is not None and violating[0]:
        start = _RAMP_FRACTION
    if violating[-1]:
        end = 1.0 - _RAMP_FRACTION
    return (np.array(new_points), mapping[goal_index], np.array(new_durations),
            (start, end))


def _assemble(spline, certified, start_time, goals, goal_index, speed_limit, discs,
              required):
    knot_times = start_time + spline.breaks
    breaks = np.append(knot_times, knot_times[-1] + HOVER_DURATION)
    samples = np.vstack([spline.positions, spline.positions[-1]]).T
    samples_dot = np.vstack([spline.velocities, np.zeros(2)]).T
    trajectory = PiecewisePolynomial.CubicHermite(breaks, samples, samples_dot)
    margin = float(certified.min()) if certified.size else float("inf")
    goal_knots = spline.route_index[goal_index]
    arrays = dict(goals=goals.copy(), goal_times=knot_times[goal_knots],
                  goal_knots=np.asarray(goal_knots, dtype=int),
                  knot_times=knot_times, knot_positions=spline.positions.copy(),
                  knot_velocities=spline.velocities.copy(),
                  free_knots=spline.free_knots.copy(),
                  coefficients=spline.coefficients.copy(),
                  obstacles=discs.copy(), required_distances=required.copy())
    for value in arrays.values():
        value.setflags(write=False)
    return PlannedTrajectory(
        trajectory=trajectory, max_speed=float(spline.speed_bounds.max()),
        max_acceleration=float(spline.acceleration_bounds.max()),
        max_jerk=float(spline.jerk_bounds.max()),
        speed_limit=speed_limit, clearance_margin=margin, **arrays)
