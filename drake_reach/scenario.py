"""Mission scenarios: the vehicle, goals, obstacles, uncertainty and schedule of a
flight, read from TOML files (see ``docs/scenarios.md`` for the schema).

A ``Scenario`` is a tree of frozen dataclasses whose numpy arrays are read-only, so
a scenario handed to a Diagram cannot change under it. Every field is checked when
the dataclass is constructed (also by ``dataclasses.replace`` and
``Scenario.replace``) against a range a user can read off docs/scenarios.md
("Ranges"); a bad value raises ``ValueError`` naming the dotted TOML key
(``uncertainty.sensor``) and the value. The vehicle that is flown and the model
the scheduler believes (``[vehicle]``, ``[model]``) are ``drake_reach.vehicle_config``.

Built-in scenarios live in ``drake_reach/scenarios/*.toml`` (package data):

- ``square``: the paper's simulation study (Sec. VI, Fig. 5, Table I);
- ``line``: the straight-line reach tube of Fig. 3;
- ``experiment``: the Hummingbird flight around one obstacle (Sec. VII);
- ``crossing``: beyond the paper, a straight flight across the path of a moving
  obstacle (``drake_reach.obstacles``).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import os
import stat
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_reach.validation import (_show, as_finite_array, as_in_range, as_positive,
                                    as_shape_matrix, choice, did_you_mean, is_numeric,
                                    keyword_checked, largest_radius, number, numeric,
                                    read_only, text, unknown_key_message)
from drake_reach import sensing as _sensing
from drake_reach.faults import FaultsConfig
from drake_reach.vehicle_config import VEHICLE_PRESETS, ModelConfig, VehicleConfig

__all__ = ["VEHICLE_PRESETS", "MEASURED", "DEFAULT_CLEARANCE", "VehicleConfig", "ModelConfig",
           "MissionConfig", "UncertaintyConfig", "ScheduleConfig", "FaultsConfig", "Scenario",
           "parse_scenario", "load_scenario", "builtin_scenarios", "unknown_key_message"]

#: The value of ``schedule.compute_time`` that asks for the measured replanning time.
MEASURED = "measured"

#: ``mission.clearance`` when a file leaves it out, in metres.
DEFAULT_CLEARANCE = 0.1



_text = text    # load_scenario's local ``text`` is a path


# Ranges of the scenario values (docs/scenarios.md lists each with its reason).
#: Positions (start, goals, obstacle centres) and lengths (radii, clearance,
#: lambda_g, lambda_d) in metres stay within this of the origin: float64 resolves
#: them to 2e-12 m, and no product or square of them comes near overflow.
WORKSPACE = 10_000.0
#: Every speed a scenario declares (v_max, |wind| + gust radius, an obstacle's
#: velocity and its bound), m/s: above a storm's 33 m/s and any small multirotor's
#: top speed.
MAX_SPEED = 50.0
#: ``mission.altitude`` in m: below 0.1 m the rotors would be in ground effect,
#: which the plant does not model; 1 km is above any regulated small-drone ceiling.
ALTITUDE_RANGE = (0.1, 1000.0)
#: Largest ``mission.jerk_limit``, m/s^3 (1000 m/s^3 takes the acceleration to
#: 2 m/s^2 in 2 ms: no limit in effect).
MAX_JERK = 1000.0
#: Largest semi-axis of the sensor shape N_x (m and m/s) and of U (m/s^2, about 1 g).
MAX_NOISE_RADIUS = 10.0
#: Largest wind drag coefficient ``uncertainty.drag``, 1/s.
MAX_DRAG = 10.0
#: Most reach sets per tube, from memory: a shape configuration keeps about 0.5 kB
#: per set and the cache up to 32 of them, each check's tube 50 B per set more,
#: so 20,000 sets stay under about 0.4 GB (docs/scenarios.md, "Ranges").
MAX_REACH_SETS = 20_000
#: Largest ``schedule.rate`` in Hz: every periodic check replans (about 3 ms of
#: CPU), so 100 Hz already flies slower than real time; the paper's baseline is 40.
MAX_RATE = 100.0


def _one_line(error: Exception) -> str:
    # numpy prints matrices over several lines; a CLI error is one line.
    return " ".join(str(error).split())


def _scalar(key: str, value, *, allow_zero: bool = False) -> float:
    return as_positive(key, number(key, value), allow_zero=allow_zero)


def _length(key: str, value, *, allow_zero: bool = False) -> float:
    """A length in metres, > 0 (>= 0 with ``allow_zero``), at most ``WORKSPACE``."""
    length = _scalar(key, value, allow_zero=allow_zero)
    return as_in_range(key, length, 0.0, WORKSPACE, unit=" m", why="the workspace bound")


def _shape(key: str, value, size: int, *, radius: float, unit: str) -> np.ndarray:
    shape = read_only(as_shape_matrix(key, numeric(key, value), size))
    largest = largest_radius(shape)
    if largest > radius:
        raise ValueError(f"{key} must have semi-axes of at most {radius:g} {unit}, got a "
                         f"largest semi-axis of {largest:.3g} {unit}: {_show(shape)}")
    return shape


def _position(key: str, value, shape=(2,)) -> np.ndarray:
    array = as_finite_array(key, numeric(key, value), shape=shape)
    if array.size and np.max(np.abs(array)) > WORKSPACE:
        raise ValueError(f"{key} must lie within {WORKSPACE:g} m of the origin in x and y "
                         f"(the workspace bound), got {_show(array)}")
    return array


def _speed_vector(key: str, value) -> np.ndarray:
    array = as_finite_array(key, numeric(key, value), shape=(2,))
    # Component first, so that hypot never sees a number it would overflow on.
    speed = float(np.max(np.abs(array)))
    speed = float(np.hypot(*array)) if speed <= MAX_SPEED else speed
    if speed > MAX_SPEED:
        raise ValueError(f"{key} must be at most {MAX_SPEED:g} m/s long, got {_show(array)} "
                         f"({speed:.3g} m/s)")
    return array


@keyword_checked("mission.")
@dataclass(frozen=True, eq=False)
class MissionConfig:
    """Where to fly (TOML table ``[mission]``).

    Args:
        start: (2,) start position [x, y] in metres; the vehicle starts at rest.
        goals: (k, 2) goal positions visited in order; the mission ends within
            ``goal_tolerance`` (the paper's lambda_g) of the last one.
        altitude: the constant flight altitude z in metres.
        max_speed: the planner's speed limit v_max in m/s.
        goal_tolerance: lambda_g in metres.
        clearance: the planner's margin in metres beyond ``obstacle radius +
            vehicle radius``, so the sensor set and tube have room to fit.
        jerk_limit: the planner's jerk limit in m/s^3, or None (left out of the
            file) for the one ``mission.jerk_limit`` derives from eta_u's budget.
    """

    start: np.ndarray
    goals: np.ndarray
    altitude: float
    max_speed: float
    goal_tolerance: float
    clearance: float = DEFAULT_CLEARANCE
    jerk_limit: float | None = None

    def __post_init__(self):
        start = _position("mission.start", self.start)
        goals = np.asarray(numeric("mission.goals", self.goals), dtype=float)
        if goals.size == 0:
            raise ValueError(f"mission.goals must list at least one goal, got {_show(self.goals)}")
        goals = _position("mission.goals", goals, shape=(-1, 2))
        object.__setattr__(self, "start", read_only(start))
        object.__setattr__(self, "goals", read_only(goals))
        object.__setattr__(self, "altitude", as_in_range(
            "mission.altitude", _scalar("mission.altitude", self.altitude), *ALTITUDE_RANGE,
            unit=" m", why="no ground effect below, no regulated flight above"))
        object.__setattr__(self, "max_speed", as_in_range(
            "mission.max_speed", _scalar("mission.max_speed", self.max_speed), 0.0,
            MAX_SPEED, unit=" m/s", why="beyond any small multirotor's top speed"))
        object.__setattr__(self, "goal_tolerance",
                           _length("mission.goal_tolerance", self.goal_tolerance))
        object.__setattr__(self, "clearance",
                           _length("mission.clearance", self.clearance, allow_zero=True))
        if self.jerk_limit is not None:
            object.__setattr__(self, "jerk_limit", as_in_range(
                "mission.jerk_limit", _scalar("mission.jerk_limit", self.jerk_limit), 0.0,
                MAX_JERK, unit=" m/s^3", why="no limit in effect beyond it"))


@keyword_checked("uncertainty.")
@dataclass(frozen=True, eq=False)
class UncertaintyConfig:
    """Noise and wind bounds (TOML table ``[uncertainty]``); shapes in the
    ellipsoid convention ``E(c, Q) = {x : (x - c)^T Q^+ (x - c) <= 1}``.

    Args:
        sensor: (4, 4) N_x, the sensor noise eta_x in E(0, N_x) on [x, y, v_x, v_y].
        input: (2, 2) U, the input noise eta_u in E(0, U) on the commanded
            acceleration (m/s^2)^2.
        wind: (2,) the mean wind velocity d in m/s.
        gust: (2, 2) shape of the gust bound: the wind stays in E(wind, gust).
        drag: (2,) the drag parameters (k_x, k_y) in 1/s of G = [I; diag(k)].
        velocity_sensor: (2, 2) V per tick, or None (``drake_reach.sensing``).
    """

    sensor: np.ndarray
    input: np.ndarray
    wind: np.ndarray
    gust: np.ndarray = 0.0
    drag: np.ndarray = (0.0, 0.0)
    velocity_sensor: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "sensor", _shape("uncertainty.sensor", self.sensor, 4,
                                                  radius=MAX_NOISE_RADIUS, unit="m (m/s)"))
        object.__setattr__(self, "input", _shape("uncertainty.input", self.input, 2,
                                                 radius=MAX_NOISE_RADIUS, unit="m/s^2"))
        object.__setattr__(self, "wind", read_only(_speed_vector("uncertainty.wind",
                                                                  self.wind)))
        object.__setattr__(self, "gust", _shape("uncertainty.gust", self.gust, 2,
                                                radius=MAX_SPEED, unit="m/s"))
        drag = as_finite_array("uncertainty.drag", numeric("uncertainty.drag", self.drag),
                               shape=(2,))
        for index, coefficient in enumerate(drag):
            as_in_range(f"uncertainty.drag[{index}]", coefficient, 0.0, MAX_DRAG, unit=" /s",
                        why="a velocity time constant of 0.1 s")
        object.__setattr__(self, "drag", read_only(drag))
        object.__setattr__(self, "velocity_sensor", _sensing.sensor_shape(self.velocity_sensor))
        speed = float(np.linalg.norm(self.wind)) + largest_radius(self.gust)
        if speed > MAX_SPEED:
            raise ValueError(f"uncertainty.wind and uncertainty.gust together reach "
                             f"{speed:.3g} m/s, more than {MAX_SPEED:g} m/s")

    def wind_bound_shape(self) -> np.ndarray:
        """The (2, 2) shape of the smallest zero-centred ball containing
        E(wind, gust): ``(|d| + sqrt(lambda_max(gust)))^2 I``.

        The vehicle does not know the wind (design.md, modelling choice 2), so the
        tube treats d as an unknown signal in this ball.
        """
        radius = float(np.linalg.norm(self.wind)) + float(
            np.sqrt(max(0.0, np.linalg.eigvalsh(self.gust)[-1])))
        return read_only(radius**2 * np.eye(2))


#: The assumption monitor's responses (``schedule.monitor``).
MONITOR_RESPONSES = ("respond", "count")

#: How the tubes treat the cascade's lag (``schedule.cascade_lag``; the
#: scheduler's ``LAG_MODELS``).
CASCADE_LAG_MODELS = ("predicted", "bounded")


@keyword_checked("schedule.")
@dataclass(frozen=True)
class ScheduleConfig:
    """Reach tubes and checks (TOML table ``[schedule]``).

    Args:
        horizon: T, the planning and tube horizon in seconds.
        reach_sets: N, the reach sets per tube; the controller step is
            ``dt = T / N``.
        deviation: lambda_d, the liveness bound on |p - p_tau| in metres (eq. 5).
        compute_time: t_r in seconds (>= 0, < T), or ``"measured"`` for the CPU
            time the checks really take (with a 25% margin, in whole steps).
        rate: the check rate in Hz of the ``periodic`` mode.
        monitor: what the scheduler does when a measurement contradicts the
            reach set the tube in force predicted (the wind or eta_u left its
            bound): ``"respond"`` enlarges U and the wind bound of every later
            tube (radii doubled each time, up to 8 times, then the mission is
            aborted); ``"count"`` only counts it.
        cascade_lag: ``"predicted"`` (the tubes' centers follow the cascade's
            predicted lag behind the commands, and eta_u covers the injected noise
            and the prediction's margin) or ``"bounded"`` (eta_u covers the whole
            lag, as a noise; docs/vehicle.md).
        stop_reserve: ``true`` moves a check earlier when the stop of the plan
            branching at it would not be certified to rest (docs/reliability.md):
            every abort then has a certified stop, at the price of more checks.
        sensing, velocity_gain: see ``drake_reach.sensing``.
    """

    horizon: float
    reach_sets: int
    deviation: float
    compute_time: float | str = 0.0
    rate: float = 40.0
    monitor: str = "respond"
    cascade_lag: str = "predicted"
    stop_reserve: bool = False
    sensing: str = "position"
    velocity_gain: float = _sensing.DEFAULT_VELOCITY_GAIN

    def __post_init__(self):
        reach_sets = self.reach_sets
        if not isinstance(reach_sets, (int, np.integer)) or isinstance(reach_sets, (bool, np.bool_)):
            raise ValueError(f"schedule.reach_sets must be an integer, got {_show(reach_sets)}")
        if not 1 <= reach_sets <= MAX_REACH_SETS:
            raise ValueError(f"schedule.reach_sets must be between 1 and {MAX_REACH_SETS} (the "
                             f"memory of a flight's tubes, docs/scenarios.md), got "
                             f"{int(reach_sets)}")
        object.__setattr__(self, "reach_sets", int(reach_sets))
        # The step dt = horizon / reach_sets is checked before flight
        # (preflight.check_schedule), with the mode's other limits.
        object.__setattr__(self, "horizon", _scalar("schedule.horizon", self.horizon))
        horizon = self.horizon
        object.__setattr__(self, "deviation", _length("schedule.deviation", self.deviation))
        compute_time = self.compute_time
        if isinstance(compute_time, str):
            if compute_time != MEASURED:
                raise ValueError(f"schedule.compute_time must be a number of seconds or "
                                 f"{MEASURED!r}, got {compute_time!r}")
        else:
            compute_time = _scalar("schedule.compute_time", compute_time, allow_zero=True)
            if compute_time >= horizon:
                raise ValueError(f"schedule.compute_time must be < schedule.horizon "
                                 f"({horizon:g} s), got {compute_time:g}")
        object.__setattr__(self, "compute_time", compute_time)
        object.__setattr__(self, "rate", as_in_range(
            "schedule.rate", _scalar("schedule.rate", self.rate), 0.0, MAX_RATE, unit=" Hz",
            why="every periodic check replans"))
        choice("schedule.monitor", self.monitor, MONITOR_RESPONSES)
        choice("schedule.cascade_lag", self.cascade_lag, CASCADE_LAG_MODELS)
        if not isinstance(self.stop_reserve, (bool, np.bool_)):
            raise ValueError(f"schedule.stop_reserve must be true or false, got "
                             f"{_show(self.stop_reserve)}")
        object.__setattr__(self, "stop_reserve", bool(self.stop_reserve))
        _sensing.check_schedule(self)

    @property
    def dt(self) -> float:
        """The controller step ``horizon / reach_sets`` in seconds."""
        return self.horizon / self.reach_sets


@keyword_checked("")
@dataclass(frozen=True, eq=False)
class Scenario:
    """One mission: vehicle, goals, obstacles, uncertainty and schedule.

    Compare scenarios by their fields, not with ``==`` (numpy arrays inside).

    Args:
        name: short identifier (a built-in's name, or the file's stem).
        description: one line for listings.
        vehicle: the ``VehicleConfig``.
        mission: the ``MissionConfig``.
        obstacles: (n, 3) discs [x, y, radius] (``(n, 2)`` points get radius 0);
            for a moving obstacle, its position at t = 0.
        uncertainty: the ``UncertaintyConfig``.
        schedule: the ``ScheduleConfig``.
        faults: the ``FaultsConfig`` (default: none injected).
        obstacle_velocities: (n, 2) nominal velocities [v_x, v_y] in m/s (TOML
            ``[[obstacles]] velocity``); None for all zero.
        obstacle_velocity_bounds: (n,) in m/s, how far each obstacle's true
            velocity may deviate from its nominal one at any time (TOML
            ``[[obstacles]] velocity_bound``); None for all zero. An obstacle with
            zero velocity and zero bound is static (``static_obstacles``).
        model: the ``ModelConfig`` the scheduler believes; None (or keys left
            out) for the vehicle's values. Always complete after construction
            (``ModelConfig.resolved``).
        source: where the scenario was read from (a path, or ``"square
            (built-in)"``), or "" when built in code; pre-flight messages start
            with it.
    """

    name: str
    description: str
    vehicle: VehicleConfig
    mission: MissionConfig
    obstacles: np.ndarray
    uncertainty: UncertaintyConfig
    schedule: ScheduleConfig
    faults: FaultsConfig = FaultsConfig()
    obstacle_velocities: np.ndarray | None = None
    obstacle_velocity_bounds: np.ndarray | None = None
    model: ModelConfig | None = None
    source: str = ""

    def __post_init__(self):
        if not _text("name", self.name).strip():
            raise ValueError("name must be a non-empty string, got ''")
        _text("description", self.description)
        _text("source", self.source)
        if self.model is None:
            object.__setattr__(self, "model", ModelConfig())
        for key, kind in (("vehicle", VehicleConfig), ("mission", MissionConfig),
                          ("uncertainty", UncertaintyConfig), ("schedule", ScheduleConfig),
                          ("faults", FaultsConfig), ("model", ModelConfig)):
            if not isinstance(getattr(self, key), kind):
                raise ValueError(f"{key} must be a {kind.__name__}, got "
                                 f"{_show(getattr(self, key))}")
        object.__setattr__(self, "model", self.model.resolved(self.vehicle))
        obstacles = np.asarray(numeric("obstacles", self.obstacles), dtype=float)
        if obstacles.size == 0:
            obstacles = np.zeros((0, 3))
        obstacles = as_finite_array("obstacles", obstacles, ndim=2)
        if obstacles.shape[1] == 2:
            obstacles = np.hstack([obstacles, np.zeros((len(obstacles), 1))])
        if obstacles.shape[1] != 3:
            raise ValueError(f"obstacles must have shape (n, 3) [x, y, radius], got "
                             f"{obstacles.shape}")
        for index, (x, y, radius) in enumerate(obstacles):
            _position(f"obstacles[{index}].position", [x, y])
            _length(f"obstacles[{index}].radius", radius, allow_zero=True)
        object.__setattr__(self, "obstacles", read_only(obstacles))
        self._set_motion(len(obstacles))
        self._check_free("mission.start", self.mission.start)
        for index, goal in enumerate(self.mission.goals):
            self._check_free(f"mission.goals[{index}]", goal)
        self._check_goal_tolerance()
        _sensing.check_scenario(self.schedule, self.uncertainty)
        overrun, horizon = self.faults.compute_overrun, self.schedule.horizon
        if overrun > horizon:
            raise ValueError(f"faults.compute_overrun must be at most schedule.horizon = "
                             f"{horizon:g} s (a later check finds its plan's tube long "
                             f"ended), got {overrun:g}")

    def _check_goal_tolerance(self):
        mission = self.mission
        tolerance = mission.goal_tolerance
        points = np.vstack([mission.start, mission.goals])
        legs = np.hypot(*np.diff(points, axis=0).T)
        for index, leg in enumerate(legs):
            if 0.0 < leg <= tolerance:
                raise ValueError(
                    f"mission.goal_tolerance = {tolerance:g} m must be below the length of "
                    f"every leg, but the leg to mission.goals[{index}] is {leg:.4g} m: that "
                    "goal would count as reached where the leg starts")
        noise = largest_radius(self.uncertainty.sensor[:2, :2])
        if tolerance < noise:
            raise ValueError(
                f"mission.goal_tolerance = {tolerance:g} m is below the sensor's position "
                f"noise (semi-axis {noise:.3g} m of uncertainty.sensor): no check could "
                "tell that the goal was reached")

    def _set_motion(self, count: int):
        velocities, bounds = self.obstacle_velocities, self.obstacle_velocity_bounds
        if (velocities is not None and bounds is not None and is_numeric(velocities)
                and is_numeric(bounds) and not np.any(np.asarray(velocities, dtype=float))
                and not np.any(np.asarray(bounds, dtype=float))):
            # All static: a replaced ``obstacles`` array of another length (for
            # example ``dataclasses.replace``) keeps every obstacle static.
            object.__setattr__(self, "obstacle_velocities", None)
            object.__setattr__(self, "obstacle_velocity_bounds", None)
        velocities = self.obstacle_velocities
        velocities = np.zeros((count, 2)) if velocities is None else np.asarray(
            numeric("obstacle_velocities", velocities), dtype=float)
        if velocities.size == 0 and count == 0:
            velocities = np.zeros((0, 2))
        velocities = as_finite_array("obstacle_velocities", velocities, shape=(count, 2))
        bounds = self.obstacle_velocity_bounds
        bounds = np.zeros(count) if bounds is None else np.asarray(
            numeric("obstacle_velocity_bounds", bounds), dtype=float)
        bounds = as_finite_array("obstacle_velocity_bounds", bounds.reshape(-1),
                                 shape=(count,))
        for index, bound in enumerate(bounds):
            as_in_range(f"obstacles[{index}].velocity_bound", bound, 0.0, MAX_SPEED,
                        unit=" m/s", why="the speed bound")
            _speed_vector(f"obstacles[{index}].velocity", velocities[index])
        object.__setattr__(self, "obstacle_velocities", read_only(velocities))
        object.__setattr__(self, "obstacle_velocity_bounds", read_only(bounds))

    @property
    def moving(self) -> np.ndarray:
        """(n,) bool: which obstacles move (a nonzero velocity or velocity bound)."""
        return (np.any(self.obstacle_velocities != 0.0, axis=1)
                | (self.obstacle_velocity_bounds > 0.0))

    @property
    def has_moving_obstacles(self) -> bool:
        """Whether any obstacle moves (``drake_reach.obstacles``)."""
        return bool(np.any(self.moving))

    @property
    def static_obstacles(self) -> np.ndarray:
        """(m, 3) the discs that do not move (all of ``obstacles`` in a static scenario)."""
        if not self.has_moving_obstacles:
            return self.obstacles
        return read_only(self.obstacles[~self.moving])

    def _check_free(self, key: str, position: np.ndarray):
        for index, (x, y, radius) in enumerate(self.obstacles):
            distance = float(np.hypot(position[0] - x, position[1] - y))
            if distance <= radius + self.vehicle.radius:
                raise ValueError(
                    f"{key} = {_show(position)} is inside obstacles[{index}] (position "
                    f"[{x:g}, {y:g}], radius {radius:g}; distance {distance:.4g} <= obstacle "
                    f"radius + vehicle.radius = {radius + self.vehicle.radius:g})")

    @property
    def dt(self) -> float:
        """The controller step ``schedule.horizon / schedule.reach_sets`` in seconds."""
        return self.schedule.dt

    def wind_bound_shape(self) -> np.ndarray:
        """See ``UncertaintyConfig.wind_bound_shape``."""
        return self.uncertainty.wind_bound_shape()

    def replace(self, **changes) -> "Scenario":
        """Returns a checked copy with some fields changed.

        A table field takes a dict of its own field changes, so scripts can vary one
        value: ``scenario.replace(schedule={"reach_sets": 20})``. Other values
        (``name``, ``obstacles``, or a whole config object) replace the field.
        Every change is checked as a TOML file is: an unknown key raises a
        ValueError naming it (``schedule.deviaton``, with a "did you mean").
        """
        names = tuple(field.name for field in dataclasses.fields(self))
        for key, value in changes.items():
            if key not in names:
                raise ValueError(unknown_key_message("", key, value, names))
            current = getattr(self, key, None)
            if isinstance(value, dict) and key == "model":
                # Keys the model took from the vehicle keep following it.
                changes[key] = ModelConfig(**{**current.given(), **value})
            elif isinstance(value, dict) and dataclasses.is_dataclass(current):
                changes[key] = dataclasses.replace(current, **value)
        return dataclasses.replace(self, **changes)


# TOML layer: structure only (tables, known keys, required keys); the dataclasses
# check the values, so Python callers and files get the same errors.

#: Optional keys of an ``[[obstacles]]`` table.
_OBSTACLE_OPTIONAL = ("radius", "velocity", "velocity_bound")
_TABLES = {
    "vehicle": (VehicleConfig, (), ("preset", "radius", "mass", "inertia_scale",
                                    "thrust_coefficient_scale", "attitude_frequency",
                                    "velocity_drag")),
    "model": (ModelConfig, (), ("preset", "mass", "inertia_scale", "thrust_coefficient_scale",
                                "attitude_frequency", "velocity_drag", "wind", "lag_damping",
                                "lag_delay", "input_residual")),
    "mission": (MissionConfig, ("start", "goals", "altitude", "max_speed", "goal_tolerance"),
                ("clearance", "jerk_limit")),
    "uncertainty": (UncertaintyConfig, ("sensor", "input", "wind"),
                    ("gust", "drag", "velocity_sensor")),
    "schedule": (ScheduleConfig, ("horizon", "reach_sets", "deviation"), (
        "compute_time", "rate", "monitor", "cascade_lag", "stop_reserve", "sensing",
        "velocity_gain")),
    "faults": (FaultsConfig, (), ("wind_scale", "input_noise_scale", "compute_overrun",
                                  "adversarial", "obstacle_speed_scale")),
}


def _check_keys(key: str, table, required, optional):
    if not isinstance(table, dict):
        raise ValueError(f"{key} must be a table, got {_show(table)}")
    prefix = f"{key}." if key else ""
    for name in table:
        if name not in required and name not in optional:
            raise ValueError(unknown_key_message(prefix, name, table[name],
                                                 tuple(required) + tuple(optional)))
    for name in required:
        if name not in table:
            raise ValueError(f"missing required key {prefix}{name}")


def parse_scenario(data: dict, *, default_name: str = "scenario", source: str = "") -> Scenario:
    """Builds a ``Scenario`` from a parsed TOML document (a dict).

    Args:
        data: the document, as ``tomllib.loads`` returns it.
        default_name: ``name`` when the document has none (the file's stem).
        source: ``Scenario.source`` (where the document was read from).

    Raises:
        ValueError: naming the dotted key and the value of the first problem.
    """
    _check_keys("", data, ("mission", "uncertainty", "schedule"),
                ("name", "description", "vehicle", "model", "obstacles", "faults"))
    configs = {}
    for key, (kind, required, optional) in _TABLES.items():
        table = data.get(key, {})
        _check_keys(key, table, required, optional)
        configs[key] = kind(**table)
    obstacles = data.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise ValueError(f"obstacles must be an array of tables [[obstacles]], got "
                         f"{_show(obstacles)}")
    discs, velocities, bounds = [], [], []
    for index, obstacle in enumerate(obstacles):
        key = f"obstacles[{index}]"
        _check_keys(key, obstacle, ("position",), _OBSTACLE_OPTIONAL)
        position = as_finite_array(f"{key}.position",
                                   numeric(f"{key}.position", obstacle["position"]), shape=(2,))
        radius = _scalar(f"{key}.radius", obstacle.get("radius", 0.0), allow_zero=True)
        discs.append([position[0], position[1], radius])
        velocities.append(as_finite_array(
            f"{key}.velocity", numeric(f"{key}.velocity", obstacle.get("velocity", [0.0, 0.0])),
            shape=(2,)))
        bounds.append(_scalar(f"{key}.velocity_bound", obstacle.get("velocity_bound", 0.0),
                              allow_zero=True))
    motion = {}
    if any(np.any(v != 0.0) for v in velocities) or any(b > 0.0 for b in bounds):
        # Only a scenario with a moving obstacle carries the motion fields, so a
        # static one is the same object as before they existed.
        motion = dict(obstacle_velocities=np.array(velocities, dtype=float).reshape(-1, 2),
                      obstacle_velocity_bounds=np.array(bounds, dtype=float))
    return Scenario(name=data.get("name", default_name),
                    description=data.get("description", ""),
                    obstacles=np.array(discs, dtype=float).reshape(-1, 3), **configs,
                    **motion, source=source)


def _builtin_directory():
    return importlib.resources.files("drake_reach") / "scenarios"


def builtin_scenarios() -> list[str]:
    """The names of the built-in scenarios, sorted."""
    return sorted(entry.name[:-len(".toml")] for entry in _builtin_directory().iterdir()
                  if entry.name.endswith(".toml"))


#: Largest scenario file read, in bytes (the built-ins are about 1.5 kB).
MAX_FILE_SIZE = 1_000_000


def _read_scenario_file(path: Path) -> str:
    """The text of a regular scenario file; a FIFO or a device (``/dev/zero``)
    would block or never end, so only regular files are read."""
    source = str(path)
    try:
        # O_NONBLOCK: opening a FIFO without a writer would otherwise wait forever.
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(descriptor, "rb") as handle:
            status = os.fstat(descriptor)
            if not stat.S_ISREG(status.st_mode):
                raise ValueError(f"scenario file {source} is not a regular file")
            if status.st_size > MAX_FILE_SIZE:
                raise ValueError(f"scenario file {source} is {status.st_size} bytes, more "
                                 f"than {MAX_FILE_SIZE} (a scenario is a few kB)")
            return handle.read(MAX_FILE_SIZE + 1).decode("utf-8")
    except FileNotFoundError:
        raise ValueError(f"scenario file {source} does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"cannot read scenario file {source}: {error}") from None


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """Loads a built-in scenario by name (``"square"``) or a TOML file by path.

    A string is a built-in name unless it ends in ``.toml``, contains a path
    separator, or names an existing file.

    Raises:
        ValueError: for an unknown built-in name (listing the known ones), a
            missing or unreadable file, invalid TOML, or a bad value (naming its key).
    """
    if isinstance(name_or_path, Scenario):
        return name_or_path
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise ValueError(f"scenario must be a built-in name or a path, got {_show(name_or_path)}")
    text = os.fspath(name_or_path)
    builtins = builtin_scenarios()
    if isinstance(name_or_path, str) and text in builtins:
        source = f"{text} (built-in)"
        resource = _builtin_directory() / f"{text}.toml"
        content, default_name = resource.read_text(encoding="utf-8"), text
    elif (not isinstance(name_or_path, str) or text.endswith(".toml") or os.sep in text
          or "/" in text or os.path.isfile(text)):
        path = Path(text)
        source = str(path)
        content = _read_scenario_file(path)
        default_name = path.stem
    else:
        hint = did_you_mean("", text, builtins)
        raise ValueError(f"unknown scenario {text!r}: not a file ({hint}built-ins: "
                         f"{', '.join(builtins)})")
    try:
        data = tomllib.loads(content)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{source}: not valid TOML: {_one_line(error)}") from None
    try:
        return parse_scenario(data, default_name=default_name, source=source)
    except ValueError as error:
        raise ValueError(f"{source}: {_one_line(error)}") from None
