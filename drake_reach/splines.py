"""Minimum-acceleration C2 cubic splines through a route, and their time scaling
and clearance repair (``planning``, steps 2 and 3 of its docstring): the knot
layout with free knots, the banded linear system of the knot velocities, the
Hermite coefficients, and the certificates of speed, acceleration, jerk and
clearance on every piece.

Certificates (all hold at every instant, not only on the grid). Each cubic
segment is cut into ``PIECES`` pieces of length ``h``:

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
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.linalg import _umath_linalg
from pydrake.trajectories import PiecewisePolynomial

from drake_reach.routes import segment_distances
from drake_reach.trajectory import (HOVER_DURATION, NoFeasibleTrajectoryError,
                                    PlannedTrajectory, polynomial_values)


#: Pieces per cubic segment for the speed and clearance certificates.
PIECES = 24
#: Shortest segment duration, s.
MIN_DURATION = 1e-3
#: Longest segment duration, s (a timing that keeps stretching stops there).
MAX_DURATION = 1e3
#: Time scaling aims for speed bounds in [_LOW, 1] * v_max on every segment.
_LOW, _AIM = 0.85, 0.97
#: A continued plan is stretched just below its limits.
_STRETCH_AIM = 0.998
#: The least response of a segment's bound to its stretch that the timing
#: assumes (``_responses``): a start ramp's jerk, the slowest, falls as T^-1/3.
_MIN_RESPONSE = 1.0 / 3.0
MAX_TIMING_ITERATIONS = 60
#: Where the free knots sit: at this fraction of the first route segment (the ramp
#: from the start acceleration) and 1 - this of the last (the ramp down to 0).
RAMP_FRACTION = 0.25


@dataclass(frozen=True)
class _Spline:
    points: np.ndarray        # (R, 2) route points
    durations: np.ndarray     # (R-1,) route segment durations
    free: tuple               # (start_fraction or None, end_fraction), see knot_layout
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


def knot_layout(points, durations, free):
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
    """Index arrays of the linear system of ``spline_knots`` for ``count`` knot
    segments: (rows, columns) of the entries, in the order ``spline_knots`` lists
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


def spline_knots(breaks, durations, positions, free_knots, start_velocity,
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
    lhs, right = matrix[:, unknown], rhs - matrix[:, known] @ given
    # numpy.linalg.solve's own LAPACK call (the same gesv, so the same bits),
    # without its per-call wrapping: this runs at every timing iteration. A
    # singular system (never, see above) gives non-finite values; solve raises.
    solution = _umath_linalg.solve(lhs, right, signature="dd->d")
    if not np.isfinite(solution).all():
        solution = np.linalg.solve(lhs, right)
    velocities = np.zeros((count + 1, 2))
    velocities[0] = start_velocity
    velocities[1:-1] = solution[:count - 1]
    positions = positions.copy()
    positions[free_knots] = origin + solution[count - 1:]
    return positions, velocities


def hermite_coefficients(points, velocities, durations):
    chords = points[1:] - points[:-1]
    T = durations[:, None]
    v0, v1 = velocities[:-1], velocities[1:]
    coefficients = np.empty((len(durations), 4, 2))
    coefficients[:, 0] = points[:-1]
    coefficients[:, 1] = v0
    coefficients[:, 2] = (3.0 * chords / T - 2.0 * v0 - v1) / T
    coefficients[:, 3] = (-2.0 * chords / T + v0 + v1) / T**2
    return coefficients


@lru_cache(maxsize=8)
def _velocity_basis(pieces: int) -> np.ndarray:
    """v on the grid u = s / pieces of a cubic, v(u) = c_1 + 2 c_2 T u + 3 c_3 T^2
    u^2, then the middle Bezier control point of each piece, v(u) + v'(u) / (2
    pieces): (2 pieces + 1, 3) rows of coefficients of (c_1, 2 c_2 T, 3 c_3 T^2)."""
    grid = np.linspace(0.0, 1.0, pieces + 1)
    basis = np.vstack([np.stack([np.ones(pieces + 1), grid, grid**2], axis=1),
                       np.stack([np.ones(pieces), grid[:-1] + 0.5 / pieces,
                                 grid[:-1]**2 + grid[:-1] / pieces], axis=1)])
    basis.setflags(write=False)
    return basis


_clip = np._core.umath.clip


def make_spline(points, durations, free, start_velocity, start_acceleration):
    breaks, positions, free_knots = knot_layout(points, durations, free)
    knot_durations = breaks[1:] - breaks[:-1]
    positions, velocities = spline_knots(breaks, knot_durations, positions, free_knots,
                                          start_velocity, start_acceleration)
    return _certified_spline(points, durations, free, breaks, knot_durations, free_knots,
                             _route_index(len(breaks), free[0] is not None), positions,
                             velocities)


def hermite_spline(breaks, positions, velocities, pieces: int = PIECES):
    """The C1 cubic Hermite spline through ``positions`` and ``velocities`` (K+1, 2)
    at ``breaks`` (K+1,) from 0, every knot a route point, with the speed,
    acceleration and jerk certificates of ``make_spline`` (for
    ``certified_distance`` and ``assemble``), the speed's on ``pieces`` pieces per
    cubic (a spline knotted every tick, ``braking``'s, needs no finer one: 1)."""
    durations = breaks[1:] - breaks[:-1]
    return _certified_spline(positions, durations, (None, None), breaks, durations,
                             np.zeros(len(breaks), dtype=bool), np.arange(len(breaks)),
                             positions, velocities, pieces)


def _certified_spline(points, durations, free, breaks, knot_durations, free_knots,
                      route_index, positions, velocities, pieces=PIECES) -> _Spline:
    # The Hermite cubics through the knots and their certificates.
    coefficients = hermite_coefficients(positions, velocities, knot_durations)
    c2, c3 = coefficients[:, 2], coefficients[:, 3]
    T = knot_durations[:, None]
    # v at the certificate grid and the quadratic Bezier control points of v on
    # each piece (convex-hull bound), (K, 2 S + 1, 2).
    scaled = np.empty((len(knot_durations), 3, 2))
    scaled[:, 0] = coefficients[:, 1]
    np.multiply(2.0 * c2, T, out=scaled[:, 1])
    np.multiply(3.0 * c3, T * T, out=scaled[:, 2])
    velocity = _velocity_basis(pieces) @ scaled
    speed_bounds = np.sqrt(np.einsum("ksc,ksc->ks", velocity, velocity).max(axis=1))
    # |p''| is largest at a cubic's ends (it is linear there); the jerk 6 c_3 is
    # constant on each cubic.
    start = 2.0 * c2
    end = start + 6.0 * c3 * T
    acceleration_bounds = np.sqrt(np.maximum(np.einsum("kc,kc->k", start, start),
                                             np.einsum("kc,kc->k", end, end)))
    jerk_bounds = 6.0 * np.sqrt(np.einsum("kc,kc->k", c3, c3))
    return _Spline(points, durations, free, breaks, free_knots, route_index, positions,
                   velocities, coefficients, speed_bounds, acceleration_bounds, jerk_bounds)


def time_scaled_spline(points, start_velocity, start_acceleration, free, speed_cap,
                        acceleration_cap, jerk_cap, durations=None, shrink=True,
                        iterations=MAX_TIMING_ITERATIONS):
    """Stretches (and, with ``shrink``, shrinks) each route segment until its
    certified speed is <= speed_cap, its acceleration <= acceleration_cap and its
    jerk <= jerk_cap, and, when shrinking, one of them is near its limit (>= _LOW of
    it, in time-scale terms: speed scales as 1/T, acceleration as 1/T^2 and jerk as
    1/T^3). The free knots keep their fractions of their route segments.
    """
    if durations is None:
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        durations = np.maximum(lengths / (0.8 * speed_cap), MIN_DURATION)
    best, last = None, None
    for iteration in range(iterations):
        spline = make_spline(points, durations, free, start_velocity, start_acceleration)
        speed, acceleration, jerk = cap_shares(spline, speed_cap, acceleration_cap, jerk_cap)
        ratio = np.maximum(np.maximum(speed, acceleration), jerk)
        over = ratio > 1.0
        feasible = not over.any()
        if feasible:
            best = spline
        adjust = over | ((ratio < _LOW) & shrink & (iteration < iterations // 2))
        if feasible and not adjust.any():
            break
        # Shrinking aims into [_LOW, 1]; stretch-only (a continued plan) stretches
        # just past the limit, so a small excess costs a small delay. Each segment
        # moves by the response its ratio showed to its last move (``_responses``).
        # numpy.clip's ufunc, without its Python wrapper (the same values).
        wanted = _moves(durations, ratio, last, over, _AIM if shrink else _STRETCH_AIM)
        last = durations, ratio
        factor = np.where(adjust, _clip(wanted, 0.5, 3.0), 1.0)
        durations = _clip(durations * factor, MIN_DURATION, MAX_DURATION)
    if best is None:
        raise NoFeasibleTrajectoryError(
            f"time scaling did not bring the speed bound under {speed_cap.max():g} m/s, "
            f"the acceleration under {acceleration_cap.max():g} m/s^2 and the jerk under "
            f"{jerk_cap:g} m/s^3 (last bounds {spline.speed_bounds.max():.4g} m/s, "
            f"{spline.acceleration_bounds.max():.4g} m/s^2, "
            f"{spline.jerk_bounds.max():.4g} m/s^3)")
    return best.durations, best


def cap_shares(spline, speed_cap, acceleration_cap, jerk_cap) -> tuple:
    """Each route segment's certified speed, acceleration and jerk as shares of
    their caps, in time-scale terms (speed scales as 1/T, acceleration as 1/T^2,
    jerk as 1/T^3): ``(speed / cap, sqrt(acceleration / cap), cbrt(jerk / cap))``,
    each (R-1,); the timing's ratio is their maximum."""
    return (spline.per_route_segment(spline.speed_bounds) / speed_cap,
            np.sqrt(spline.per_route_segment(spline.acceleration_bounds) / acceleration_cap),
            np.cbrt(spline.per_route_segment(spline.jerk_bounds) / jerk_cap))


def ramp_limited(spline, speed_cap: float, acceleration_cap: float, jerk_cap: float) -> bool:
    """Whether the first route segment of ``spline`` is timed by its acceleration
    or jerk (the start ramp) rather than its speed: its speed is the smaller of its
    ``cap_shares``."""
    speed, acceleration, jerk = cap_shares(spline, speed_cap, acceleration_cap, jerk_cap)
    return bool(speed[0] < max(acceleration[0], jerk[0]))


def _moves(durations, ratio, last, over, aim):
    """The factor each route segment's duration is moved by: ``ratio / aim``, with
    the ratio raised to ``1 / e`` for a segment over its caps (``_responses``: a
    stretch by the ratio falls short where the bound responds slower)."""
    if last is None:
        return ratio / aim
    return ratio ** np.where(over, 1.0 / _responses(durations, ratio, last), 1.0) / aim


def _responses(durations, ratio, last):
    """Per route segment, the exponent e of its ratio to its caps under a change
    of its duration, ratio ~ T^-e, measured from the ``last`` iteration's
    (durations, ratio): 1 for a spline that scales freely (the ratios are in
    time-scale terms: a uniform stretch of a rest-to-rest spline by c divides
    every ratio by c), less where the start's velocity and acceleration are fixed
    (a start ramp's jerk falls only as T^-1/3, so a move by ratio / aim falls short
    and each shortfall costs a spline solve). Clipped to [_MIN_RESPONSE, 1]; 1 (the
    plain move) where the segment did not move or its ratio did not move the
    other way (a neighbour's move changed it).

    Measured: the replans of square's safety-liveness flights, seeds 0-2, solve
    491 splines with the measured responses against 736 with the plain move; the
    nominal flights of square, experiment and crossing (seeds 0-19, 0-9 and 0-5,
    both modes) make the same checks, and their mean mission times agree within
    0.02 s."""
    scale = np.log(durations / last[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        change = np.log(last[1] / ratio)
    # Measured where the segment moved and its ratio moved the other way.
    measured = np.isfinite(change) & (scale * change > 0.0)
    response = np.ones_like(ratio)
    response[measured] = change[measured] / scale[measured]
    return _clip(response, _MIN_RESPONSE, 1.0)


def certified_distance(spline, discs, required, pieces: int = PIECES):
    """(K, n) certified min over each knot segment of |p(t) - c_j| - R_j: the
    distance of the chords of ``pieces`` equal pieces of each cubic, less the
    chord's deviation bound max|p''| h^2 / 8 (a spline whose knots are a tick
    apart, ``braking``'s, needs no pieces finer than its knots: 1)."""
    count = len(spline.coefficients)
    if len(discs) == 0:
        return np.zeros((count, 0))
    h = np.diff(spline.breaks) / pieces
    # Positions (K, S+1, 2) on the certificate grid.
    samples = polynomial_values(
        spline.coefficients[:, None], (h[:, None] * np.arange(pieces + 1))[:, :, None])[0]
    a = samples[:, :-1].reshape(-1, 2)
    b = samples[:, 1:].reshape(-1, 2)
    distance = segment_distances(a, b, discs[:, :2]).reshape(count, pieces, -1)
    interpolation_error = spline.acceleration_bounds * h**2 / 8.0
    return distance.min(axis=1) - interpolation_error[:, None] - required[None, :]


def free_fractions(segments, start_constrained, kept=(None, None)):
    """(start_fraction, end_fraction) of the free knots (see ``knot_layout``).

    ``kept`` are the fractions of the previous plan's free knots in the new first
    and last route segments (warm start, None where there is none): they stay, so
    that the old plan's remainder is a spline of the new problem, except an end one
    that leaves less than 2 RAMP_FRACTION of a single remaining segment before it
    (the final cubic, at rest in acceleration, then has no room to take up the
    start's deviation). Otherwise the free knots go to RAMP_FRACTION of the first
    and 1 - RAMP_FRACTION of the last route segment.
    """
    end = kept[1]
    if end is None or (segments == 1 and start_constrained and kept[0] is None
                       and end < 2.0 * RAMP_FRACTION):
        end = 1.0 - RAMP_FRACTION
    start = None
    if start_constrained:
        if kept[0] is not None:
            start = kept[0]
        else:
            start = min(RAMP_FRACTION, 0.5 * end) if segments == 1 else RAMP_FRACTION
    return start, end


def split_legs(points, goal_index, durations, free, violating):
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
        start = RAMP_FRACTION
    if violating[-1]:
        end = 1.0 - RAMP_FRACTION
    return (np.array(new_points), mapping[goal_index], np.array(new_durations),
            (start, end))


def assemble(spline, certified, start_time, goals, goal_index, speed_limit, discs,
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
