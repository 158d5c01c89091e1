"""Mission scenarios: the vehicle, goals, obstacles, uncertainty and schedule of a
flight, read from TOML files (see ``docs/scenarios.md`` for the schema).

A ``Scenario`` is a tree of frozen dataclasses whose numpy arrays are read-only, so
a scenario handed to a Diagram cannot change under it. Every field is checked when
the dataclass is constructed (also by ``dataclasses.replace`` and
``Scenario.replace``); a bad value raises ``ValueError`` naming the dotted TOML key
(``uncertainty.sensor``) and the value.

Built-in scenarios live in ``drake_reach/scenarios/*.toml`` (package data):

- ``square``: the paper's simulation study (Sec. VI, Fig. 5, Table I);
- ``line``: the straight-line reach tube of Fig. 3;
- ``experiment``: the Hummingbird flight around one obstacle (Sec. VII);
- ``crossing``: beyond the paper, a straight flight across the path of a moving
  obstacle (``drake_reach.obstacles``).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib.resources
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_reach.validation import _show, as_finite_array, as_positive, as_shape_matrix

#: Vehicle presets a scenario may name in ``vehicle.preset``.
VEHICLE_PRESETS = ("hummingbird",)

#: The value of ``schedule.compute_time`` that asks for the measured replanning time.
MEASURED = "measured"

#: ``mission.clearance`` when a file leaves it out, in metres.
DEFAULT_CLEARANCE = 0.1


def _one_line(error: Exception) -> str:
    # numpy prints matrices over several lines; a CLI error is one line.
    return " ".join(str(error).split())


def _is_number(value) -> bool:
    # bool is an int subclass, but `radius = true` is a typo, not 1 m.
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def _is_numeric(value) -> bool:
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf"
    if isinstance(value, (list, tuple)):
        return all(_is_numeric(item) for item in value)
    return _is_number(value)


def _numeric(key: str, value):
    """Rejects anything but numbers and (nested) lists of numbers; np.array would
    otherwise turn ``"1.5"`` or ``true`` into a float silently."""
    if not _is_numeric(value):
        raise ValueError(f"{key} must be a number or a list of numbers, got {_show(value)}")
    return value


def _read_only(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def _scalar(key: str, value, *, allow_zero: bool = False) -> float:
    return as_positive(key, _numeric(key, value), allow_zero=allow_zero)


def _shape(key: str, value, size: int) -> np.ndarray:
    return _read_only(as_shape_matrix(key, _numeric(key, value), size))


def _text(key: str, value) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{key} must be a string, got {_show(value)}")
    return value


def did_you_mean(prefix: str, name, known) -> str:
    """``"did you mean <prefix><match>? "`` for a near miss of ``name`` among
    ``known``, or ``""``."""
    close = difflib.get_close_matches(str(name), tuple(known), n=1)
    return f"did you mean {prefix}{close[0]}? " if close else ""


def unknown_key_message(prefix: str, name, value, known) -> str:
    """``unknown key <prefix><name> = <value>``, with a "did you mean" for a near
    miss among ``known`` and the list of known keys."""
    known = tuple(known)
    hint = did_you_mean(prefix, name, known)
    return f"unknown key {prefix}{name} = {_show(value)} ({hint}known: {', '.join(known)})"


def _keyword_checked(prefix: str):
    """Makes a config dataclass reject unknown and missing keys with the
    ValueError a TOML file gets (not Python's TypeError), so a scenario built or
    changed in code (``Scenario.replace``, ``dataclasses.replace``) is checked
    exactly like a file."""
    def decorate(cls):
        fields = dataclasses.fields(cls)
        names = tuple(field.name for field in fields)
        required = tuple(field.name for field in fields
                         if field.default is dataclasses.MISSING
                         and field.default_factory is dataclasses.MISSING)
        generated = cls.__init__

        @functools.wraps(generated)
        def __init__(self, *args, **kwargs):
            if len(args) > len(names):
                raise ValueError(f"{cls.__name__} takes at most {len(names)} values "
                                 f"({', '.join(names)}), got {len(args)}")
            for name, value in kwargs.items():
                if name not in names:
                    raise ValueError(unknown_key_message(prefix, name, value, names))
            given = set(names[:len(args)]) | set(kwargs)
            for name in required:
                if name not in given:
                    raise ValueError(f"missing required key {prefix}{name}")
            generated(self, *args, **kwargs)

        cls.__init__ = __init__
        return cls
    return decorate


@_keyword_checked("vehicle.")
@dataclass(frozen=True)
class VehicleConfig:
    """The vehicle (TOML table ``[vehicle]``).

    Args:
        preset: the quadrotor parameter set, one of ``VEHICLE_PRESETS``.
        radius: the vehicle's radius in metres; an obstacle disc is hit when the
            position is within ``obstacle radius + radius`` of its centre.
    """

    preset: str = "hummingbird"
    radius: float = 0.0

    def __post_init__(self):
        preset = _text("vehicle.preset", self.preset)
        if preset not in VEHICLE_PRESETS:
            raise ValueError(
                f"vehicle.preset must be one of {', '.join(VEHICLE_PRESETS)}, got {preset!r}")
        object.__setattr__(self, "radius", _scalar("vehicle.radius", self.radius, allow_zero=True))


@_keyword_checked("mission.")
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
        start = as_finite_array("mission.start", _numeric("mission.start", self.start), shape=(2,))
        goals = np.asarray(_numeric("mission.goals", self.goals), dtype=float)
        if goals.size == 0:
            raise ValueError(f"mission.goals must list at least one goal, got {_show(self.goals)}")
        goals = as_finite_array("mission.goals", goals, shape=(-1, 2))
        object.__setattr__(self, "start", _read_only(start))
        object.__setattr__(self, "goals", _read_only(goals))
        object.__setattr__(self, "altitude", _scalar("mission.altitude", self.altitude))
        object.__setattr__(self, "max_speed", _scalar("mission.max_speed", self.max_speed))
        object.__setattr__(self, "goal_tolerance",
                           _scalar("mission.goal_tolerance", self.goal_tolerance))
        object.__setattr__(self, "clearance",
                           _scalar("mission.clearance", self.clearance, allow_zero=True))
        if self.jerk_limit is not None:
            object.__setattr__(self, "jerk_limit",
                               _scalar("mission.jerk_limit", self.jerk_limit))


@_keyword_checked("uncertainty.")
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
    """

    sensor: np.ndarray
    input: np.ndarray
    wind: np.ndarray
    gust: np.ndarray = 0.0
    drag: np.ndarray = (0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "sensor", _shape("uncertainty.sensor", self.sensor, 4))
        object.__setattr__(self, "input", _shape("uncertainty.input", self.input, 2))
        wind = as_finite_array("uncertainty.wind", _numeric("uncertainty.wind", self.wind),
                               shape=(2,))
        object.__setattr__(self, "wind", _read_only(wind))
        object.__setattr__(self, "gust", _shape("uncertainty.gust", self.gust, 2))
        drag = as_finite_array("uncertainty.drag", _numeric("uncertainty.drag", self.drag),
                               shape=(2,))
        if np.any(drag < 0):
            raise ValueError(f"uncertainty.drag must be >= 0, got {_show(drag)}")
        object.__setattr__(self, "drag", _read_only(drag))

    def wind_bound_shape(self) -> np.ndarray:
        """The (2, 2) shape of the smallest zero-centred ball containing
        E(wind, gust): ``(|d| + sqrt(lambda_max(gust)))^2 I``.

        The vehicle does not know the wind (design.md, modelling choice 2), so the
        tube treats d as an unknown signal in this ball.
        """
        radius = float(np.linalg.norm(self.wind)) + float(
            np.sqrt(max(0.0, np.linalg.eigvalsh(self.gust)[-1])))
        return _read_only(radius**2 * np.eye(2))


#: The assumption monitor's responses (``schedule.monitor``).
MONITOR_RESPONSES = ("respond", "count")

#: How the tubes treat the cascade's lag (``schedule.cascade_lag``; the
#: scheduler's ``LAG_MODELS``).
CASCADE_LAG_MODELS = ("predicted", "bounded")


@_keyword_checked("schedule.")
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
    """

    horizon: float
    reach_sets: int
    deviation: float
    compute_time: float | str = 0.0
    rate: float = 40.0
    monitor: str = "respond"
    cascade_lag: str = "predicted"

    def __post_init__(self):
        horizon = _scalar("schedule.horizon", self.horizon)
        object.__setattr__(self, "horizon", horizon)
        reach_sets = self.reach_sets
        if not isinstance(reach_sets, (int, np.integer)) or isinstance(reach_sets, (bool, np.bool_)):
            raise ValueError(f"schedule.reach_sets must be an integer, got {_show(reach_sets)}")
        if reach_sets < 1:
            raise ValueError(f"schedule.reach_sets must be >= 1, got {int(reach_sets)}")
        object.__setattr__(self, "reach_sets", int(reach_sets))
        object.__setattr__(self, "deviation", _scalar("schedule.deviation", self.deviation))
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
        object.__setattr__(self, "rate", _scalar("schedule.rate", self.rate))
        if self.monitor not in MONITOR_RESPONSES:
            raise ValueError(f"schedule.monitor must be one of "
                             f"{', '.join(map(repr, MONITOR_RESPONSES))}, got {_show(self.monitor)}")
        if self.cascade_lag not in CASCADE_LAG_MODELS:
            raise ValueError(f"schedule.cascade_lag must be one of "
                             f"{', '.join(map(repr, CASCADE_LAG_MODELS))}, got "
                             f"{_show(self.cascade_lag)}")

    @property
    def dt(self) -> float:
        """The controller step ``horizon / reach_sets`` in seconds."""
        return self.horizon / self.reach_sets


@_keyword_checked("faults.")
@dataclass(frozen=True)
class FaultsConfig:
    """Fault injection and worst-case disturbances (TOML table ``[faults]``), for
    testing what happens when the assumptions of Lemma 1 fail or are pushed to
    their edge. The defaults inject nothing.

    Args:
        wind_scale: the true wind blows at this multiple of the declared mean wind
            (and the gust bound's radius): above 1 the wind leaves the bound the
            tubes assume.
        input_noise_scale: the injected actuator noise at this multiple of its
            share of U (its radius).
        compute_overrun: seconds added to every real compute time t_r: a check
            then misses the deadline it was scheduled with.
        obstacle_speed_scale: the moving obstacles deviate from their nominal
            velocity by up to this multiple of their ``velocity_bound``: above 1
            they leave the bound the forecasts assume (the obstacle-side
            assumption monitor sees it).
        adversarial: worst-case disturbances instead of random ones (not a fault):
            the wind on the boundary of the bound the tubes assume and the
            actuator noise on the boundary of its share of U, pointed at the
            obstacle nearest the vehicle or in a random direction, switching at
            random times (``drake_reach.adversary``).
    """

    wind_scale: float = 1.0
    input_noise_scale: float = 1.0
    compute_overrun: float = 0.0
    adversarial: bool = False
    obstacle_speed_scale: float = 1.0

    def __post_init__(self):
        for key in ("wind_scale", "input_noise_scale", "compute_overrun",
                    "obstacle_speed_scale"):
            object.__setattr__(self, key, _scalar(f"faults.{key}", getattr(self, key),
                                                  allow_zero=True))
        if not isinstance(self.adversarial, (bool, np.bool_)):
            raise ValueError(f"faults.adversarial must be true or false, got "
                             f"{_show(self.adversarial)}")
        object.__setattr__(self, "adversarial", bool(self.adversarial))

    @property
    def injected(self) -> bool:
        """Whether any fault is injected (the assumptions of Lemma 1 may fail)."""
        return (self.wind_scale > 1.0 or self.input_noise_scale > 1.0
                or self.compute_overrun > 0.0 or self.obstacle_speed_scale > 1.0)


@_keyword_checked("")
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

    def __post_init__(self):
        if not _text("name", self.name).strip():
            raise ValueError("name must be a non-empty string, got ''")
        _text("description", self.description)
        for key, kind in (("vehicle", VehicleConfig), ("mission", MissionConfig),
                          ("uncertainty", UncertaintyConfig), ("schedule", ScheduleConfig),
                          ("faults", FaultsConfig)):
            if not isinstance(getattr(self, key), kind):
                raise ValueError(f"{key} must be a {kind.__name__}, got "
                                 f"{_show(getattr(self, key))}")
        obstacles = np.asarray(_numeric("obstacles", self.obstacles), dtype=float)
        if obstacles.size == 0:
            obstacles = np.zeros((0, 3))
        obstacles = as_finite_array("obstacles", obstacles, ndim=2)
        if obstacles.shape[1] == 2:
            obstacles = np.hstack([obstacles, np.zeros((len(obstacles), 1))])
        if obstacles.shape[1] != 3:
            raise ValueError(f"obstacles must have shape (n, 3) [x, y, radius], got "
                             f"{obstacles.shape}")
        for index, (x, y, radius) in enumerate(obstacles):
            if radius < 0:
                raise ValueError(f"obstacles[{index}].radius must be >= 0, got {radius:g}")
        object.__setattr__(self, "obstacles", _read_only(obstacles))
        self._set_motion(len(obstacles))
        self._check_free("mission.start", self.mission.start)
        for index, goal in enumerate(self.mission.goals):
            self._check_free(f"mission.goals[{index}]", goal)

    def _set_motion(self, count: int):
        velocities, bounds = self.obstacle_velocities, self.obstacle_velocity_bounds
        if (velocities is not None and bounds is not None and _is_numeric(velocities)
                and _is_numeric(bounds) and not np.any(np.asarray(velocities, dtype=float))
                and not np.any(np.asarray(bounds, dtype=float))):
            # All static: a replaced ``obstacles`` array of another length (for
            # example ``dataclasses.replace``) keeps every obstacle static.
            object.__setattr__(self, "obstacle_velocities", None)
            object.__setattr__(self, "obstacle_velocity_bounds", None)
        velocities = self.obstacle_velocities
        velocities = np.zeros((count, 2)) if velocities is None else np.asarray(
            _numeric("obstacle_velocities", velocities), dtype=float)
        if velocities.size == 0 and count == 0:
            velocities = np.zeros((0, 2))
        velocities = as_finite_array("obstacle_velocities", velocities, shape=(count, 2))
        bounds = self.obstacle_velocity_bounds
        bounds = np.zeros(count) if bounds is None else np.asarray(
            _numeric("obstacle_velocity_bounds", bounds), dtype=float)
        bounds = as_finite_array("obstacle_velocity_bounds", bounds.reshape(-1),
                                 shape=(count,))
        for index, bound in enumerate(bounds):
            if bound < 0:
                raise ValueError(f"obstacles[{index}].velocity_bound must be >= 0, got "
                                 f"{bound:g}")
        object.__setattr__(self, "obstacle_velocities", _read_only(velocities))
        object.__setattr__(self, "obstacle_velocity_bounds", _read_only(bounds))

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
        return _read_only(self.obstacles[~self.moving])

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
            if isinstance(value, dict) and dataclasses.is_dataclass(current):
                changes[key] = dataclasses.replace(current, **value)
        return dataclasses.replace(self, **changes)


# TOML layer: structure only (tables, known keys, required keys); the dataclasses
# check the values, so Python callers and files get the same errors.

#: Optional keys of an ``[[obstacles]]`` table.
_OBSTACLE_OPTIONAL = ("radius", "velocity", "velocity_bound")
_TABLES = {
    "vehicle": (VehicleConfig, (), ("preset", "radius")),
    "mission": (MissionConfig, ("start", "goals", "altitude", "max_speed", "goal_tolerance"),
                ("clearance", "jerk_limit")),
    "uncertainty": (UncertaintyConfig, ("sensor", "input", "wind"), ("gust", "drag")),
    "schedule": (ScheduleConfig, ("horizon", "reach_sets", "deviation"),
                 ("compute_time", "rate", "monitor", "cascade_lag")),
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


def parse_scenario(data: dict, *, default_name: str = "scenario") -> Scenario:
    """Builds a ``Scenario`` from a parsed TOML document (a dict).

    Args:
        data: the document, as ``tomllib.loads`` returns it.
        default_name: ``name`` when the document has none (the file's stem).

    Raises:
        ValueError: naming the dotted key and the value of the first problem.
    """
    _check_keys("", data, ("mission", "uncertainty", "schedule"),
                ("name", "description", "vehicle", "obstacles", "faults"))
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
                                   _numeric(f"{key}.position", obstacle["position"]), shape=(2,))
        radius = _scalar(f"{key}.radius", obstacle.get("radius", 0.0), allow_zero=True)
        discs.append([position[0], position[1], radius])
        velocities.append(as_finite_array(
            f"{key}.velocity", _numeric(f"{key}.velocity", obstacle.get("velocity", [0.0, 0.0])),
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
                    **motion)


def _builtin_directory():
    return importlib.resources.files("drake_reach") / "scenarios"


def builtin_scenarios() -> list[str]:
    """The names of the built-in scenarios, sorted."""
    return sorted(entry.name[:-len(".toml")] for entry in _builtin_directory().iterdir()
                  if entry.name.endswith(".toml"))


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
        try:
            content = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ValueError(f"scenario file {source} does not exist") from None
        except (OSError, UnicodeDecodeError) as error:
            raise ValueError(f"cannot read scenario file {source}: {error}") from None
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
        return parse_scenario(data, default_name=default_name)
    except ValueError as error:
        raise ValueError(f"{source}: {_one_line(error)}") from None
