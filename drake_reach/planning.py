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

Certificates: speed, clearance, acceleration and jerk hold at every instant, not
only on a grid (``splines``' module docstring says how).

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

import numpy as np

from drake_reach.routes import MERGE_DISTANCE, check_outside, legs_clear, route
from drake_reach.splines import (MAX_TIMING_ITERATIONS, MIN_DURATION, assemble,
                                 certified_distance, free_fractions, ramp_limited,
                                 split_legs, time_scaled_spline)
# The trajectory and the ladder are planning's public names too.
from drake_reach.trajectory import (CATCH_UP_DELAY, CATCH_UP_JERK_SCALE,  # noqa: F401
                                    FALLBACK_LADDER, FULL_CLEARANCE_LADDER, HOVER_DURATION,
                                    NoFeasibleTrajectoryError, PlanAttempt,
                                    PlannedTrajectory, PlanningError, ladder_tiers)
from drake_reach.validation import as_finite_array, as_positive


#: Default ``acceleration_limit``, m/s^2: about 12 degrees of tilt for a quadrotor.
DEFAULT_ACCELERATION_LIMIT = 2.0
#: Default ``jerk_limit``, m/s^3: the cascade's smooth lag error is about
#: (2 zeta / omega_n) |p'''| = 0.1 s * |p'''| (analysis/results/cascade_error.md).
DEFAULT_JERK_LIMIT = 2.0
#: Default ``detour_margin``: the octagon around a disc is grown by this much, m.
DEFAULT_DETOUR_MARGIN = 0.05
#: Factors by which the start ramp is shortened when no timing works with it.
_RAMP_SHORTENING = (1.0, 0.4, 0.16, 0.064)
_MAX_REPAIRS = 12
_MAX_KNOTS = 200
#: A plan that places a new start ramp (from a start acceleration) also tries one
#: at this fraction of its first route segment (when that is not the last; a
#: continued plan only if it is late by more than CATCH_UP_DELAY or fails), and
#: the earlier arrival is kept: a ramp of 0.25 of a short first segment can be too
#: short to take the start's acceleration up within the jerk limit, and the
#: timing then lengthens the whole segment (a continued plan's 0.76 s segment to
#: 3.0 s, 2.3 s late, in a square mission; with 0.5, on time).
_LONG_RAMP_FRACTION = 0.5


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
    request = _checked_request(
        start_position, start_velocity, goals, obstacles, start_acceleration,
        max_speed=max_speed, clearance=clearance, vehicle_radius=vehicle_radius,
        start_time=start_time, detour_margin=detour_margin,
        acceleration_limit=acceleration_limit, jerk_limit=jerk_limit)
    return _walk_ladder(request, ladder_tiers(FULL_CLEARANCE_LADDER if ladder is None
                                              else ladder), previous)


@dataclass(frozen=True)
class _Request:
    """``plan_trajectory``'s arguments, checked, and the first segment's caps."""

    start: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray | None
    goals: np.ndarray
    discs: np.ndarray
    body: np.ndarray
    speed_limit: float
    clearance: float
    vehicle_radius: float
    start_time: float
    detour_margin: float
    acceleration_limit: float
    jerk_limit: float
    first_speed_cap: float
    first_acceleration_cap: float

    def caps(self, jerk_limit: float) -> tuple:
        return (self.speed_limit, self.first_speed_cap, self.acceleration_limit,
                self.first_acceleration_cap, jerk_limit)


def _checked_request(start_position, start_velocity, goals, obstacles, start_acceleration,
                     *, max_speed, clearance, vehicle_radius, start_time, detour_margin,
                     acceleration_limit, jerk_limit) -> _Request:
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
    body = discs[:, 2] + vehicle_radius
    check_outside("start_position", start[None, :], discs, body, "radius + vehicle_radius")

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
    return _Request(start, velocity, acceleration, goals, discs, body, speed_limit,
                    clearance, vehicle_radius, start_time, detour_margin,
                    acceleration_limit, jerk_limit, first_speed_cap,
                    first_acceleration_cap)


def _walk_ladder(request: _Request, tiers, previous) -> PlannedTrajectory:
    """The fallback ladder (module docstring): tier by tier, the first with a
    feasible plan gives the earliest arrival among its rungs. Tiers that come to
    the same clearance and jerk limit (e.g. every jerk scale without a limit) are
    tried once; routes are made once per clearance."""
    r = request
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
        margin = r.clearance * clearance_scale
        limit = r.jerk_limit * jerk_scale
        if (margin, limit) in tried:
            continue
        tried.add((margin, limit))
        if margin not in required_by_clearance:
            required_by_clearance[margin] = _required_distances(r.start, r.goals, r.discs,
                                                                r.body, margin)
        candidates, failure = _tier_candidates(r, tier, margin, limit,
                                               required_by_clearance[margin], routes,
                                               previous)
        if failure is not None:
            error, message = failure
        if candidates:
            # The earliest arrival at the final goal; min keeps the first on a tie.
            earliest = min(candidates, key=lambda c: c[0].end_time)
            if not catch_up or (earliest[0].end_time
                                < best[0].end_time - CATCH_UP_DELAY):
                best = earliest
    if best is not None:
        candidate, rung, attempt = best
        return replace(candidate.assemble(), attempt=attempt, rung=rung)
    raise NoFeasibleTrajectoryError(
        f"no rung of the fallback ladder gave a plan ({len(tried)} tiers tried); last: "
        f"{message}") from error


def _tier_candidates(r: _Request, tier, margin, limit, required, routes, previous):
    """(candidates, last failure): the plans of one tier's rungs, as (trajectory,
    rung, attempt), and (error, message) of the last rung that failed, or None.
    ``routes`` caches the fresh route per clearance margin."""
    caps = r.caps(limit)
    candidates, failure = [], None
    for rung, attempt in tier:
        if attempt.warm:
            continued = _continued_route(previous, r.start, r.velocity, r.acceleration,
                                         r.start_time, r.goals, r.discs, required,
                                         r.detour_margin, limit)
            if continued is None:
                continue    # nothing to continue: the tier's fresh rung plans
            points, goal_index, durations, kept = continued
            try:
                candidates.append((_ramped(
                    lambda ramp, repairs: _plan_route(
                        points, goal_index, durations, ramp, r.velocity, r.acceleration,
                        caps, r.start_time, r.goals, r.discs, required, shrink=False,
                        repairs=repairs, **_second_try(repairs)),
                    kept, r.acceleration, points, previous, fresh=False), rung, attempt))
            except NoFeasibleTrajectoryError as error:
                failure = (error, "the continued plan's stretch-only timing or clearance "
                                  "repair failed")
            continue
        try:
            if margin not in routes:
                try:
                    routes[margin] = route(r.start, r.velocity, r.goals, r.discs, required,
                                           r.detour_margin)
                except NoFeasibleTrajectoryError as error:
                    routes[margin] = error
            if isinstance(routes[margin], NoFeasibleTrajectoryError):
                raise routes[margin]
            points, goal_index = routes[margin]
            candidates.append((_ramped(
                lambda ramp, repairs: _plan_route(
                    points, goal_index, None, ramp, r.velocity, r.acceleration, caps,
                    r.start_time, r.goals, r.discs, required, shrink=True, repairs=repairs,
                    **_second_try(repairs)),
                (None, None), r.acceleration, points, previous, fresh=True), rung, attempt))
        except _ClearanceNotKept as error:
            certified, repair, knots = error.args
            failure = (error, (
                f"could not keep the clearance R = radius + {r.vehicle_radius:g} + "
                f"{margin:g} m from every obstacle (certified margin {certified:.3g} m "
                f"after {repair} repairs, {knots} knots; a start close to an "
                f"obstacle and moving toward it may have no room to turn at "
                f"acceleration_limit {r.acceleration_limit:g} m/s^2); obstacles "
                f"{r.discs.tolist()}"))
        except NoFeasibleTrajectoryError as error:
            failure = (error, str(error))
    return candidates, failure


def _ramped(plan_route, kept, acceleration, points, previous, fresh) -> PlannedTrajectory:
    """``plan_route(kept, repairs)``; when that places a new start ramp (a start
    acceleration, no old ramp kept) in a first route segment that is not the last,
    and fails or is timed by that ramp (``splines.ramp_limited``: a first segment
    timed by its speed cap seldom gains from a longer ramp), also ``plan_route`` with the
    ramp at ``_LONG_RAMP_FRACTION``, and the earlier of the two. A fresh plan
    (``fresh``) then always tries both (its timing is redone anyway); a continued
    one only when the first fails or arrives more than ``CATCH_UP_DELAY`` later
    than ``previous`` (on time, it keeps the timing). Measured on square,
    experiment and crossing (seeds 0-2, both tube modes), trying both ramps: of 66
    first segments timed by their speed, the long ramp arrived later in 63 (by
    0.45 s on average) and earlier in 3 (by 1.8 s in all); of 51 timed by their
    ramp's jerk, it arrived earlier in 25. Trying it only for the second cuts the
    replans of square's safety-liveness flights (seeds 0-2) from 491 spline solves
    to 445."""
    try:
        planned, error = plan_route(kept, _MAX_REPAIRS), None
    except NoFeasibleTrajectoryError as failure:
        planned, error = None, failure
    if (kept[0] is None and acceleration is not None and len(points) > 2
            and (planned is None or planned.ramp_limited)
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
    return dict(shortening=(1.0,), iterations=MAX_TIMING_ITERATIONS // 3)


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
    check_outside("goals", goals, discs, required,
                   "radius + vehicle_radius + clearance")
    return required


class _Candidate:
    """A rung's plan before it is assembled: the ladder compares candidates by
    arrival (``end_time``, the float ``assemble`` gives the trajectory) and
    assembles only the one it flies."""

    def __init__(self, spline, ramp_limited, *args):
        self._spline, self._args = spline, args
        self.end_time = float((args[1] + spline.breaks)[-1])
        #: Whether the first route segment is timed by its start ramp (``_ramped``).
        self.ramp_limited = ramp_limited

    def assemble(self) -> PlannedTrajectory:
        return assemble(self._spline, *self._args)


class _ClearanceNotKept(NoFeasibleTrajectoryError):
    """Raised by _plan_route with (certified margin, repairs, knots)."""


def _plan_route(points, goal_index, durations, kept, velocity, acceleration, caps,
                start_time, goals, discs, required, shrink, repairs=_MAX_REPAIRS,
                shortening=_RAMP_SHORTENING, iterations=MAX_TIMING_ITERATIONS):
    """Time scaling and clearance repair (at most ``repairs`` rounds, the start
    ramp shortened by ``shortening`` when no timing works) of one route (steps 2-3
    of the module docstring); a ``_Candidate`` to assemble."""
    speed_limit, first_speed_cap, acceleration_limit, first_acceleration_cap, jerk_limit = caps
    free = free_fractions(len(points) - 1, acceleration is not None, kept)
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
                timed = time_scaled_spline(points, velocity, acceleration, attempt,
                                            speed_caps, acceleration_caps, jerk_limit,
                                            durations, shrink=shrink,
                                            iterations=iterations)
                break
            except NoFeasibleTrajectoryError:
                if ramp == shortening[-1] or free[0] is None:
                    raise
        (durations, spline), free = timed, attempt
        certified = certified_distance(spline, discs, required)
        violating = np.logical_or.reduceat(np.any(certified < 0.0, axis=1),
                                           spline.route_index[:-1])
        if not np.any(violating):
            return _Candidate(spline, ramp_limited(spline, first_speed_cap,
                                                   first_acceleration_cap, jerk_limit),
                              certified, start_time, goals, goal_index,
                              speed_limit, discs, required)
        if repair == repairs or len(points) + np.count_nonzero(violating) > _MAX_KNOTS:
            break
        points, goal_index, durations, free = split_legs(points, goal_index, durations,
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
    points, _ = route(start, np.zeros(2), goals, discs, required,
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
    if durations[0] < MIN_DURATION or np.linalg.norm(points[1] - start) <= MERGE_DISTANCE:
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
        if legs_clear(points[[0, 2]], discs, required, margin):
            points = np.delete(points, 1, axis=0)
            durations = np.concatenate([[durations[0] + durations[1]], durations[2:]])
            goal_index = goal_index - 1
    if not legs_clear(points, discs, required, margin):
        return None
    durations = np.maximum(durations, MIN_DURATION)
    route_times = start_time + np.concatenate([[0.0], np.cumsum(durations)])
    free_times = previous.knot_times[previous.free_knots]
    kept = [None, None]
    for which, time, segment in ((0, free_times[0], 0),
                                 (1, free_times[-1], len(durations) - 1)):
        inside = min(time - route_times[segment], route_times[segment + 1] - time)
        if inside >= MIN_DURATION and (which == 1 or len(free_times) == 2):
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
