"""What can be known impossible before take-off.

A scenario can be well formed (``drake_reach.scenario`` checks every value) and
still describe a mission no schedule can fly: a controller step outside what the
simulation resolves or at which the tracking law is unstable, a wind the vehicle
cannot make headway against, a leg longer than the planner can time, a jerk limit
the planner cannot honour, a corridor lambda_d narrower than the sensor's own
uncertainty after one step, a goal that no route reaches, an input-noise bound with
no room for the cascade's tracking lag, a periodic rate slower than one check per
horizon. ``check_mission`` rejects these before the simulation starts, with the
scenario's source, the key and the value in the message, so that they are bad
input (exit 2) rather than a mission that runs silently to its time limit. What
only the flight can reveal is the scheduler's to report as an outcome
(docs/reliability.md).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel
from drake_reach.planning import (FULL_CLEARANCE_LADDER, NoFeasibleTrajectoryError,
                                  plan_trajectory, route_points)
from drake_reach.reach_tube import propagate_set

#: The controller step dt = horizon / reach_sets, in s: at least 1 ms (the
#: cascade resolves nothing faster, and the square at 1 ms would fly 25 times its
#: ticks) and at most 1 s (the tracking law at its default gains is unstable from
#: 0.5 s on: ``largest_stable_step``).
DT_RANGE = (1e-3, 1.0)
#: Fewest reach sets per tube: a horizon spans at least this many steps.
MIN_REACH_SETS = 4
#: Shortest horizon T in s: a check comes at least once per horizon and each one
#: replans, so 0.1 s is ten checks a second (the periodic mode's ``MAX_RATE`` is
#: 100 Hz; a 4 ms horizon at 1 ms steps ran past 30 s of CPU on the experiment).
MIN_HORIZON = 0.1
#: Longest leg, in seconds at ``mission.max_speed``: the planner's spline segments
#: last at most 1000 s, and a leg from rest to rest fails to time beyond about
#: 570 s of straight flight at v_max (measured at 1 cm/s, 1 m/s and 20 m/s alike).
MAX_LEG_TIME = 500.0
#: The planner's ladder without its jerk fallbacks: a plan it finds honours the
#: jerk limit (the others relax it, planning.FALLBACK_LADDER).
STRICT_JERK_LADDER = tuple(a for a in FULL_CLEARANCE_LADDER if a.jerk_scale == 1.0)


def _show(values) -> str:
    return "[" + ", ".join(f"{v:g}" for v in np.ravel(values)) + "]"


def headway(max_speed: float, wind, direction) -> float:
    """Ground speed along the unit ``direction`` of a vehicle flying at airspeed
    ``max_speed`` in the constant ``wind`` (p' = v + d): ``d_par +
    sqrt(v^2 - d_perp^2)``, or -inf when the cross wind alone exceeds v."""
    wind = np.asarray(wind, dtype=float)
    along = float(wind @ direction)
    across = float(np.linalg.norm(wind - along * direction))
    if across >= max_speed:
        return -np.inf
    return along + float(np.sqrt(max_speed**2 - across**2))


def deviation_floor(scenario) -> float:
    """The smallest corridor a tube can be certified in for one step: the largest
    position semi-axis after one controller step from eps(y, N_x) (m)."""
    u = scenario.uncertainty
    model = LinearModel.double_integrator(drag=u.drag)
    start = np.r_[scenario.mission.start, 0.0, 0.0]
    one_step = propagate_set(model, Ellipsoid(start, u.sensor), np.zeros(2), scenario.dt,
                             u.input, disturbance=Ellipsoid(np.zeros(2),
                                                            scenario.wind_bound_shape()))
    position = one_step.shape[:2, :2]
    return float(np.sqrt(max(np.linalg.eigvalsh(position)[-1], 0.0)))


def tracking_spectral_radius(dt: float) -> float:
    """The spectral radius of the online simulation's PD tracking law (its
    ``DEFAULT_GAINS``) on the double integrator, discretized at ``dt``."""
    from drake_reach.online_simulation import DEFAULT_GAINS

    # The wind drag enters G only, so A and B (and the answer) do not depend on it.
    Ad, Bd, _ = LinearModel.double_integrator().discretize(dt)
    k_p, k_d = DEFAULT_GAINS
    closed = Ad - Bd @ np.hstack([k_p * np.eye(2), k_d * np.eye(2)])
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


@functools.lru_cache(maxsize=1)
def stability_bracket() -> tuple[float, float]:
    """(stable, unstable): the tracking law is stable at dt = ``stable`` and not
    at ``unstable``, 1e-6 s apart (bisection in ``DT_RANGE``); (1 s, inf) if it is
    stable over the whole range."""
    low, high = DT_RANGE
    if tracking_spectral_radius(high) < 1.0:
        return high, math.inf
    while high - low > 1e-6:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if tracking_spectral_radius(middle) < 1.0 else (low, middle)
    return low, high


def largest_stable_step() -> float:
    """The largest dt in ``DT_RANGE`` at which the tracking law is stable (to 1e-6 s)."""
    return stability_bracket()[0]


def check_schedule(scenario) -> None:
    """The controller step dt = horizon / reach_sets: within ``DT_RANGE``, where
    the tracking law is stable, and with at least ``MIN_REACH_SETS`` steps."""
    schedule = scenario.schedule
    horizon, sets, dt = schedule.horizon, schedule.reach_sets, scenario.dt
    given = (f"schedule.horizon = {horizon:g} s with schedule.reach_sets = {sets} gives a "
             f"controller step dt = {dt:.3g} s")
    if horizon < MIN_HORIZON:
        raise ValueError(
            f"schedule.horizon = {horizon:g} s is shorter than {MIN_HORIZON:g} s: a check "
            "comes at least once per horizon and each replans; use a longer horizon (with "
            f"{sets} reach sets, dt = {MIN_HORIZON / sets:.3g} s at {MIN_HORIZON:g} s)")
    if dt < DT_RANGE[0]:
        fewest = math.floor(horizon / DT_RANGE[0])
        advice = f"use at most {fewest} reach sets or a horizon of at least " \
            f"{sets * DT_RANGE[0]:g} s"
        raise ValueError(f"{given}, below the shortest step {DT_RANGE[0]:g} s: {advice}")
    stable, unstable = stability_bracket()
    if dt > stable:
        most = math.ceil(horizon / stable)
        from drake_reach.scenario import MAX_REACH_SETS

        advice = (f"use at least {most} reach sets or a shorter horizon"
                  if most <= MAX_REACH_SETS else
                  f"use a horizon of at most {MAX_REACH_SETS * stable:.4g} s")
        # The radius at dt itself only up to 1 s: beyond, expm of the step overflows.
        shown = min(dt, DT_RANGE[1])
        raise ValueError(
            f"{given}: the tracking law (K_P, K_D) of the online simulation is unstable "
            f"from dt = {unstable:.4g} s on (spectral radius "
            f"{tracking_spectral_radius(shown):.3g} at {shown:.3g} s): {advice}")
    if sets < MIN_REACH_SETS:
        raise ValueError(f"schedule.reach_sets = {sets}: a horizon must span at least "
                         f"{MIN_REACH_SETS} controller steps (use at least {MIN_REACH_SETS})")


def _check_legs(scenario) -> None:
    """Headway in the declared mean wind, and a length the planner can time."""
    u, mission = scenario.uncertainty, scenario.mission
    points = np.vstack([mission.start, mission.goals])
    for leg, (a, b) in enumerate(zip(points[:-1], points[1:])):
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            continue
        name = "mission.start" if leg == 0 else f"mission.goals[{leg - 1}]"
        if length / mission.max_speed > MAX_LEG_TIME:
            raise ValueError(
                f"the leg {name} -> mission.goals[{leg}] = {_show(b)} is {length:.4g} m, "
                f"{length / mission.max_speed:.4g} s at mission.max_speed = "
                f"{mission.max_speed:g} m/s: the planner times legs of at most "
                f"{MAX_LEG_TIME:g} s; add intermediate goals")
        speed = headway(mission.max_speed, u.wind, (b - a) / length)
        if speed <= 0.0:
            raise ValueError(
                f"uncertainty.wind = {_show(u.wind)} m/s is stronger than the vehicle can "
                f"fly against at mission.max_speed = {mission.max_speed:g} m/s on the leg "
                f"{_show(a)} -> {_show(b)} (ground speed {speed:.3g} m/s)")


def _check_route(scenario) -> None:
    mission, obstacles = scenario.mission, scenario.obstacles
    for index, goal in enumerate(mission.goals):
        for j, (x, y, radius) in enumerate(obstacles):
            distance = float(np.hypot(goal[0] - x, goal[1] - y))
            margin = radius + scenario.vehicle.radius + mission.clearance
            if distance < margin:
                raise ValueError(
                    f"mission.goals[{index}] = {_show(goal)} is within mission.clearance = "
                    f"{mission.clearance:g} m of obstacles[{j}] (distance {distance:.4g} m < "
                    f"radius + vehicle.radius + clearance = {margin:.4g} m): the planner "
                    "keeps that margin around every obstacle")
    try:
        route_points(mission.start, mission.goals, scenario.static_obstacles,
                     vehicle_radius=scenario.vehicle.radius)
    except NoFeasibleTrajectoryError as error:
        raise ValueError(f"mission.goals = {_show(mission.goals)}: no route reaches them: "
                         + " ".join(str(error).split())) from None


def planned_jerk_limit(scenario, lag=None) -> float:
    """The jerk limit the planner flies with: ``mission.jerk_limit``, or the one
    derived from eta_u's lag budget for the lag the scheduler believes (``lag``,
    default the scenario's; ``settings.planner_jerk_limit``)."""
    from drake_reach.settings import planner_jerk_limit

    return planner_jerk_limit(scenario, lag)


def _check_first_plan(scenario, jerk: float) -> None:
    """The first plan, from the start at rest, within the jerk limit: the planner
    relaxes the limit when it must (its fallback ladder), so a limit no timing can
    honour would otherwise be flown at another jerk without a word."""
    mission = scenario.mission
    common = dict(max_speed=mission.max_speed, clearance=mission.clearance,
                  vehicle_radius=scenario.vehicle.radius, start_acceleration=np.zeros(2))
    try:
        plan_trajectory(mission.start, np.zeros(2), mission.goals, scenario.static_obstacles,
                        jerk_limit=jerk, ladder=STRICT_JERK_LADDER, **common)
        return
    except NoFeasibleTrajectoryError as error:
        strict_error = " ".join(str(error).split())
    try:
        plan_trajectory(mission.start, np.zeros(2), mission.goals, scenario.static_obstacles,
                        jerk_limit=None, ladder=STRICT_JERK_LADDER, **common)
    except NoFeasibleTrajectoryError:
        raise ValueError(f"mission.goals = {_show(mission.goals)}: the planner finds no "
                         f"trajectory from mission.start at rest: {strict_error}") from None
    if mission.jerk_limit is not None:
        source = f"mission.jerk_limit = {jerk:g} m/s^3"
        advice = "raise it"
    else:
        source = (f"the jerk limit {jerk:.3g} m/s^3 derived from uncertainty.input and "
                  f"model.attitude_frequency = {scenario.model.attitude_frequency:g} rad/s")
        advice = "set mission.jerk_limit"
    raise ValueError(f"{source} cannot be honoured: no timing of the route (segments of at "
                     f"most 1000 s) keeps the jerk under it; {advice}")


def _check(scenario, mode: str, jerk_limit, lag) -> None:
    from drake_reach.sensing import check_flight
    from drake_reach.settings import lag_model

    u = scenario.uncertainty
    check_schedule(scenario)
    check_flight(scenario, mode, lag_model(scenario) if lag is None else lag)
    radius = float(np.sqrt(max(np.linalg.eigvalsh(u.input)[0], 0.0)))
    if radius <= 0.0:
        raise ValueError(
            f"uncertainty.input = {_show(u.input)} leaves no room for the cascade's "
            "tracking lag: eta_u covers it, so U must be positive definite (the square "
            "uses 0.0225, a 0.15 m/s^2 ball)")
    _check_legs(scenario)
    _check_route(scenario)
    _check_first_plan(scenario, planned_jerk_limit(scenario, lag) if jerk_limit is None
                      else jerk_limit)
    schedule = scenario.schedule
    if mode == "periodic" and schedule.rate * schedule.horizon < 1.0:
        raise ValueError(
            f"schedule.rate = {schedule.rate:g} Hz checks less than once per horizon "
            f"(schedule.horizon = {schedule.horizon:g} s): the vehicle would fly past its "
            f"plan between checks; use at least {1.0 / schedule.horizon:g} Hz")
    if mode == "safety-liveness":
        floor = deviation_floor(scenario)
        if schedule.deviation <= floor:
            raise ValueError(
                f"schedule.deviation = {schedule.deviation:g} m is not larger than "
                f"the position uncertainty one step after a check ({floor:.4g} m: sensor "
                "noise N_x plus one step of eta_u and wind): eq. 5 could never certify a "
                "step")


def check_mission(scenario, mode: str, *, jerk_limit: float | None = None,
                  lag=None) -> None:
    """Raises ``ValueError`` when ``scenario`` cannot be flown in ``mode`` whatever
    the schedule does. The message starts with ``scenario.source`` (the file) when
    it has one, then names the key and the value.

    Args:
        scenario: the ``Scenario``.
        mode: the mission mode.
        jerk_limit: the planner's jerk limit in m/s^3, or None for
            ``planned_jerk_limit(scenario, lag)``.
        lag: the ``attitude_lag.LagModel`` the scheduler believes (None: the
            scenario's ``settings.lag_model``).
    """
    try:
        _check(scenario, mode, jerk_limit, lag)
    except ValueError as error:
        if not scenario.source:
            raise
        raise ValueError(f"{scenario.source}: {' '.join(str(error).split())}") from None
