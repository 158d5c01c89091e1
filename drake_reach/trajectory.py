"""A planned trajectory p_tau and the rungs of the planner's fallback ladder.

``PlannedTrajectory`` is what ``planning.plan_trajectory`` returns (a Drake
``PiecewisePolynomial`` with its certificates); ``PlanAttempt`` and
``FALLBACK_LADDER`` say which fallback produced it (docs/planning.md, "Fallback
ladder"). ``drake_reach.planning`` re-exports every name here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.trajectories import PiecewisePolynomial


#: Duration of the constant (hover) segment appended after the final goal, in s; the
#: Drake trajectory extrapolates that constant past its own end as well.
HOVER_DURATION = 1.0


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
        values = polynomial_values(self.coefficients[segment], tau[:, None])
        hover = times >= breaks[-1]
        if hover.any():
            values[0, hover] = self.goals[-1]
            values[1:, hover] = 0.0
        return values[0], values[1], values[2]


def polynomial_values(c, tau):
    """(3, ..., 2) position, velocity, acceleration of cubics with coefficients
    ``c[..., i, :]`` at local times ``tau`` (broadcast against ``c[..., 0, :]``)."""
    c0, c1, c2, c3 = c[..., 0, :], c[..., 1, :], c[..., 2, :], c[..., 3, :]
    values = np.empty((3,) + np.broadcast_shapes(c0.shape, tau.shape))
    values[0] = c0 + tau * (c1 + tau * (c2 + tau * c3))
    values[1] = c1 + tau * (2.0 * c2 + 3.0 * tau * c3)
    values[2] = 2.0 * c2 + 6.0 * tau * c3
    return values
