"""Every setting of Algorithm 1 with one owner: the scenario -> the policy's settings.

``policy_settings(scenario, mode)`` is the one place where a ``Scenario`` becomes
the settings the scheduling core (``drake_reach.policy``) reads; each default lives
once, as a field default of the small frozen config that uses it (or, where the
scenario code needs it too, as the module constant that default names). Fault
injection is not here: ``[faults]`` changes the world the vehicle flies in (the
disturbance sources, the compute clock; ``drake_reach.mission``), not what the
scheduler knows.

    PolicySettings
    ├── mode                 "open-loop" | "safety" | "safety-liveness" | "periodic"
    ├── tube: TubeSettings   model (eq. 3), dt, N, N_x, U, the wind bound, the Minkowski bound
    ├── task: TaskSettings   goals, static obstacles, lambda_g, lambda_d, vehicle radius
    ├── planner              v_max, clearance, jerk limit, tracking gains, fallback ladder
    ├── lag: LagSettings     how the cascade's lag enters the tubes (attitude_lag)
    ├── timing               t_r, the compute budget, goal lead, stall detection, rate
    ├── monitor              the assumption monitor's inflation ladder
    ├── moving               the moving obstacles and their bounds, or None
    └── sensing              position or two-rate; the velocity channel, if any

Change one value of a copy with ``replace_setting(settings, "timing.goal_lead_time",
0.0)`` (``analysis/ablation.py`` does).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from drake_reach.attitude_lag import LagModel, as_lag_model
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel
from drake_reach.online_simulation import DEFAULT_GAINS, gain_vectors
from drake_reach.planning import FALLBACK_LADDER
from drake_reach.reach_tube import DEFAULT_METHOD, METHODS
from drake_reach.scenario import CASCADE_LAG_MODELS, MEASURED, Scenario
from drake_reach.sensing import DEFAULT_VELOCITY_GAIN

#: The scheduling modes of Table I.
MODES = ("open-loop", "safety", "safety-liveness", "periodic")

#: The part of eta_u's radius reserved for the cascade's lag behind the commands
#: (m/s^2); the simulation injects actuator noise with the rest of U's radius, so
#: the tube's U is exercised, not only the lag.
CASCADE_LAG_ALLOWANCE = 0.12

#: Factor on the linear lag prediction, for the cascade's nonlinearity (the
#: prediction was never exceeded by more than 1.2e-6 m/s^2 in
#: analysis/results/cascade_error.md; 25% leaves room for tilts and thrust coupling).
LAG_MARGIN = 1.25


@dataclass(frozen=True, eq=False)
class TubeSettings:
    """How the reach tubes are built (eq. 3, Sec. IV).

    Args:
        model: the planning model (eq. 3).
        dt: the controller step delta t (= T / N), s.
        horizon_steps: N, the reach sets per tube (T = N dt).
        sensor_shape: N_x (4, 4), the shape of the sensor noise eta_x.
        input_shape: U (2, 2), the shape of eta_u as the scenario declares it.
        wind_bound: the ellipsoid the wind d stays in, as the tube assumes it.
        method: the Minkowski bound (``reach_tube.METHODS``).
        input_radius_step: per-plan U radii are rounded up to this (m/s^2), so
            the tubes of different plans share a few cached shape configurations.
    """

    model: LinearModel
    dt: float
    horizon_steps: int
    sensor_shape: np.ndarray
    input_shape: np.ndarray
    wind_bound: Ellipsoid
    method: str = DEFAULT_METHOD
    input_radius_step: float = 0.005

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"tube.method must be one of {', '.join(METHODS)}; got "
                             f"{self.method!r}")

    @property
    def horizon(self) -> float:
        """T = N dt, s."""
        return self.horizon_steps * self.dt

    def input_ball(self, radius: float) -> np.ndarray:
        """The shape of the 2-D ball whose radius is ``radius`` rounded up to
        ``input_radius_step`` (never below it: a tube's U must cover eta_u)."""
        step = self.input_radius_step
        return (math.ceil(radius / step) * step)**2 * np.eye(2)


@dataclass(frozen=True, eq=False)
class TaskSettings:
    """What the mission asks for.

    Args:
        goals: (k, 2) goals in visiting order; the last is p_g.
        obstacles: (n, 3) static discs [x, y, radius].
        goal_tolerance: lambda_g, m.
        deviation_bound: lambda_d, m (eq. 5).
        vehicle_radius: added to every obstacle radius, m.
    """

    goals: np.ndarray
    obstacles: np.ndarray
    goal_tolerance: float
    deviation_bound: float
    vehicle_radius: float


@dataclass(frozen=True, eq=False)
class PlannerSettings:
    """The replanner (Algorithm 1, lines 13-14; docs/planning.md).

    Args:
        max_speed: v_max, m/s.
        clearance: the margin beyond obstacle radius + vehicle radius, m.
        jerk_limit: m/s^3, or None for the planner's default.
        gains: (K_P, K_D) of the tracking law of the online simulation and of
            the closed-loop baseline.
        ladder: the fallback rungs (``planning.PlanAttempt``) walked in order.
        obstacle_sweep: a moving obstacle whose predicted set meets the plan is
            routed around as its nominal sweep over this many horizons T.
    """

    max_speed: float
    clearance: float
    jerk_limit: float | None = None
    gains: tuple = DEFAULT_GAINS
    ladder: tuple = FALLBACK_LADDER
    obstacle_sweep: float = 4.0

    def __post_init__(self):
        gain_vectors(self.gains)   # raises ValueError naming the gains

    @property
    def jerk_limits(self) -> dict:
        """The jerk limit as the planner's keyword (empty for its default)."""
        return {} if self.jerk_limit is None else {"jerk_limit": self.jerk_limit}


@dataclass(frozen=True)
class LagSettings:
    """How the vehicle's lag behind the commands enters the tubes (attitude_lag.py).

    Args:
        treatment: "predicted" (the tube's centers follow the predicted lag; U's
            radius covers the injected noise plus ``(margin - 1)`` times the lag
            bound) or "bounded" (U's radius keeps ``allowance`` for the whole
            certified lag, as a noise).
        model: the lag the scheduler believes (``attitude_lag.LagModel``: natural
            frequency, damping, delay), or None to skip the certificate (U is
            then trusted as given).
        allowance: the part of U's radius reserved for the lag, m/s^2.
        margin: factor on the linear lag prediction.
        injected_noise_radius: the rest of U's radius (the actuator noise), m/s^2.
        model_residual: what the model's terms are known to miss (``[model]
            input_residual``), m/s^2: every tube's U covers it on top.
    """

    treatment: str = "predicted"
    model: LagModel | None = None
    allowance: float = 0.0
    margin: float = LAG_MARGIN
    injected_noise_radius: float = 0.0
    model_residual: float = 0.0

    def __post_init__(self):
        if self.treatment not in CASCADE_LAG_MODELS:
            raise ValueError(f"lag.treatment must be one of "
                             f"{', '.join(CASCADE_LAG_MODELS)}; got {self.treatment!r}")
        if self.model is not None:
            object.__setattr__(self, "model", as_lag_model(self.model, "lag.model"))

    @property
    def predicted(self) -> bool:
        """Whether the tubes follow the predicted lag."""
        return self.treatment == "predicted" and self.model is not None


@dataclass(frozen=True)
class TimingSettings:
    """When checks happen and how long they may take.

    Args:
        compute_time: t_r in s, or None for "measured": the CPU time of the
            last ``budget_history`` checks (without tube-shape computations),
            times ``budget_factor``, rounded up to whole controller steps.
        budget_factor: see ``compute_time``.
        budget_history: see ``compute_time``.
        max_failed_checks: consecutive checks that could not keep Lemma 1 up to
            the next one (nothing certified, t_r not fitting, a missed deadline)
            before the mission is aborted; the first is retried at the earliest tick.
        goal_lead_time: how long before the plan passes an intermediate goal the
            last check ahead of it may come (s); 0 disables the rule.
        goal_check_spacing: the checks a goal rule moves earlier come at least
            this long after their plan's start (s): a stated minimum between checks
            near a goal, so the final approach cannot check at every tick (eq. 6
            itself may still call for earlier ones).
        stop_reserve: whether t_{s+1} is moved earlier, when the plan's stop
            branching there is not certified to rest, to the latest tick whose
            stop is (``contingency.reserved_stop``): then every abort has a
            certified stop, at the price of more checks.
        stall_time: the mission is aborted when the vehicle has come no closer
            (by ``progress_distance``) to the goal it heads for, nor passed a goal,
            for this long (s).
        progress_distance: see ``stall_time`` (m).
        rate: the closed-loop baseline's check rate (Hz, mode "periodic").
    """

    compute_time: float | None = 0.0
    budget_factor: float = 1.25
    budget_history: int = 4
    max_failed_checks: int = 2
    goal_lead_time: float = 1.0
    goal_check_spacing: float = 0.25
    stop_reserve: bool = False
    stall_time: float = 10.0
    progress_distance: float = 0.1
    rate: float = 40.0


@dataclass(frozen=True)
class MonitorSettings:
    """The assumption monitor's response (``schedule.monitor``).

    Args:
        violation_inflation: when a measurement contradicts the tube in force,
            U and the wind bound of every later tube are multiplied by this
            (radii doubled); 1 only counts the violation.
        max_inflation: a violation beyond this total factor (radii x 8) aborts.
    """

    violation_inflation: float = 4.0
    max_inflation: float = 64.0


@dataclass(frozen=True, eq=False)
class MovingObstacleSettings:
    """The moving obstacles (Sec. VIII future work; docs/reachability.md section 9).

    Args:
        discs: (m, 3) [x, y, radius] at t = 0.
        velocities: (m, 2) nominal velocities, m/s.
        velocity_bounds: (m,) bounds on the deviation from them, m/s.
        position_error: the radius of a ball holding the obstacle measurement's
            error, m.
    """

    discs: np.ndarray
    velocities: np.ndarray
    velocity_bounds: np.ndarray
    position_error: float

    def __len__(self) -> int:
        return len(self.discs)


@dataclass(frozen=True, eq=False)
class SensingSettings:
    """What is measured every tick besides the checks (``drake_reach.sensing``).

    Args:
        mode: "position" (the paper's) or "two-rate" (the velocity loop closed at
            every tick, the tubes ``velocity_loop.velocity_loop_tube``'s).
        velocity_sensor: V (2, 2), the per-tick velocity measurement's error
            shape; None for no velocity channel (then no per-tick monitor).
        gain: K_v of the velocity loop, 1/s.
        window: the longest window of the per-tick input monitor, s
            (``tick_monitor``: its sensor term in the step mean is 2 r_V /
            window); None for the horizon T (every window inside one plan).
    """

    mode: str = "position"
    velocity_sensor: np.ndarray | None = None
    gain: float = DEFAULT_VELOCITY_GAIN
    window: float | None = None

    @property
    def channel(self) -> bool:
        """Whether the velocity is measured every tick."""
        return self.velocity_sensor is not None


@dataclass(frozen=True, eq=False)
class PolicySettings:
    """Everything Algorithm 1 needs to know, in SI units (see the module docstring)."""

    mode: str
    tube: TubeSettings
    task: TaskSettings
    planner: PlannerSettings
    lag: LagSettings = LagSettings()
    timing: TimingSettings = TimingSettings()
    monitor: MonitorSettings = MonitorSettings()
    moving: MovingObstacleSettings | None = None
    sensing: SensingSettings = SensingSettings()

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}; got {self.mode!r}")

    @property
    def dt(self) -> float:
        return self.tube.dt


def input_budget(scenario: Scenario) -> tuple[float, float]:
    """(lag allowance, injected noise radius): the two parts of eta_u's radius, m/s^2."""
    radius = math.sqrt(max(float(np.linalg.eigvalsh(scenario.uncertainty.input)[0]), 0.0))
    allowance = min(CASCADE_LAG_ALLOWANCE, radius)
    return allowance, radius - allowance


def actuator_noise_shape(scenario: Scenario) -> np.ndarray:
    """The shape of the acceleration noise the simulation adds to the commands.

    eta_u of eq. 3 must cover the cascade's lag (at most CASCADE_LAG_ALLOWANCE,
    certified per plan) and this injected noise together, so the injected ball has
    radius ``sqrt(lambda_min(U)) - CASCADE_LAG_ALLOWANCE`` (zero when U leaves no
    room). The cascade low-passes the noise with a positive, unit-gain impulse
    response, so what it adds to the acceleration stays in the same ball.
    """
    return input_budget(scenario)[1] ** 2 * np.eye(2)


def jerk_limit(scenario: Scenario, lag) -> float:
    """The planner's jerk limit that keeps the lag inside its allowance.

    A command ramp of jerk j lags by about j * dt * sum_k g(k dt) (0.11 j at
    omega_n = 20 rad/s and dt = 1/40 s); 80% of the allowance leaves room for the
    online simulation's PD corrections on top of the trajectory's jerk.

    Args:
        lag: the ``attitude_lag.LagModel`` the tubes assume (or omega_n, rad/s).
    """
    from drake_reach.attitude_lag import lag_error_bound

    allowance, _ = input_budget(scenario)
    ramp = np.outer(np.arange(400) * scenario.dt, [1.0, 0.0])
    lag_per_jerk = float(lag_error_bound(ramp, scenario.dt, lag).max())
    return 0.8 * allowance / (LAG_MARGIN * lag_per_jerk)


def lag_model(scenario: Scenario, cascade_gains=None) -> LagModel:
    """The lag the scheduler believes (``[model]``): its ``attitude_frequency``,
    ``lag_damping`` and ``lag_delay``. What the scenario's ``[model]`` leaves to
    the vehicle follows the cascade actually flown: with ``cascade_gains`` (a
    ``cascade.CascadeGains``, ``add_mission(cascade_gains=)``), an inherited
    ``attitude_frequency`` and the default ``lag_damping`` of 1 are the gains'
    ones. So a mismatch between the model and the vehicle is written down in the
    scenario, never an accident of the call."""
    model = scenario.model
    frequency, damping = model.attitude_frequency, model.lag_damping
    if cascade_gains is not None:
        if "attitude_frequency" in model.inherited:
            frequency = cascade_gains.attitude_frequency
        if damping == 1.0:
            damping = cascade_gains.attitude_damping
    return LagModel(frequency, damping, model.lag_delay)


def planning_model(scenario: Scenario) -> LinearModel:
    """The planning model of eq. 3 the scheduler believes: ``uncertainty.drag`` on
    the wind (drift) or the wind as a force, and ``[model] velocity_drag`` as
    velocity damping."""
    model = scenario.model
    if model.wind == "force" and (any(scenario.uncertainty.drag)
                                  or not any(model.velocity_drag)):
        raise ValueError(
            f"{scenario.source + ': ' if scenario.source else ''}"
            f"model.wind = 'force' lets the wind act through model.velocity_drag (now "
            f"{list(model.velocity_drag)}, must be > 0 on an axis); uncertainty.drag (the drift "
            f"reading's k, now {list(scenario.uncertainty.drag)}) must be [0, 0]")
    return LinearModel.double_integrator(drag=scenario.uncertainty.drag,
                                         damping=tuple(model.velocity_drag),
                                         wind=model.wind)


def planner_jerk_limit(scenario: Scenario, lag=None) -> float:
    """The jerk limit the planner flies with: ``mission.jerk_limit``, or the one
    ``jerk_limit`` derives for ``lag`` (default: the scenario's ``lag_model``)."""
    if scenario.mission.jerk_limit is not None:
        return scenario.mission.jerk_limit
    return jerk_limit(scenario, lag_model(scenario) if lag is None else lag)


def obstacle_position_error(scenario: Scenario) -> float:
    """The radius of the ball holding the obstacle measurement's error: the
    largest semi-axis of the sensor's position block of N_x (m)."""
    block = np.asarray(scenario.uncertainty.sensor)[:2, :2]
    return float(np.sqrt(max(np.linalg.eigvalsh(block)[-1], 0.0)))


def _moving_settings(scenario: Scenario) -> MovingObstacleSettings | None:
    if not scenario.has_moving_obstacles:
        return None
    moving = scenario.moving
    return MovingObstacleSettings(
        discs=scenario.obstacles[moving], velocities=scenario.obstacle_velocities[moving],
        velocity_bounds=scenario.obstacle_velocity_bounds[moving],
        position_error=obstacle_position_error(scenario))


def policy_settings(scenario: Scenario, mode: str, *, cascade_gains=None) -> PolicySettings:
    """The settings of Algorithm 1 for ``scenario`` flown in ``mode`` (checked
    first by ``preflight.check_mission``).

    Args:
        cascade_gains: the ``cascade.CascadeGains`` of the cascade flown, when it
            is not the vehicle's (``add_mission(cascade_gains=)``): the lag model
            follows it unless ``[model]`` says otherwise (``lag_model``).
    """
    from drake_reach.preflight import check_mission

    lag = lag_model(scenario, cascade_gains)
    # First the checks (their ranges keep the jerk limit's arithmetic finite).
    check_mission(scenario, mode, lag=lag)
    jerk = planner_jerk_limit(scenario, lag)
    u, schedule, mission = scenario.uncertainty, scenario.schedule, scenario.mission
    allowance, injected = input_budget(scenario)
    return PolicySettings(
        mode=mode,
        tube=TubeSettings(
            model=planning_model(scenario), dt=scenario.dt,
            horizon_steps=schedule.reach_sets, sensor_shape=u.sensor, input_shape=u.input,
            wind_bound=Ellipsoid(np.zeros(2), scenario.wind_bound_shape())),
        task=TaskSettings(
            goals=mission.goals, obstacles=scenario.static_obstacles,
            goal_tolerance=mission.goal_tolerance, deviation_bound=schedule.deviation,
            vehicle_radius=scenario.vehicle.radius),
        planner=PlannerSettings(max_speed=mission.max_speed, clearance=mission.clearance,
                                jerk_limit=jerk),
        lag=LagSettings(treatment=schedule.cascade_lag, model=lag, allowance=allowance,
                        injected_noise_radius=injected,
                        model_residual=scenario.model.input_residual),
        timing=TimingSettings(
            compute_time=(None if schedule.compute_time == MEASURED
                          else float(schedule.compute_time)),
            rate=schedule.rate, stop_reserve=schedule.stop_reserve,
            stall_time=max(TimingSettings.stall_time, 2.0 * schedule.horizon)),
        monitor=(MonitorSettings() if schedule.monitor == "respond"
                 else MonitorSettings(violation_inflation=1.0)),
        moving=_moving_settings(scenario),
        sensing=SensingSettings(mode=schedule.sensing, velocity_sensor=u.velocity_sensor,
                                gain=schedule.velocity_gain))


#: The tables of ``PolicySettings`` (its dataclass-valued fields) and their types.
SETTING_TABLES = {"tube": TubeSettings, "task": TaskSettings, "planner": PlannerSettings,
                  "lag": LagSettings, "timing": TimingSettings, "monitor": MonitorSettings,
                  "moving": MovingObstacleSettings, "sensing": SensingSettings}


def check_setting_path(path: str) -> None:
    """Raises ValueError unless ``path`` is ``"table.field"`` of ``PolicySettings``
    (one that may be changed: not the mode)."""
    table, _, name = path.partition(".") if isinstance(path, str) else ("", "", "")
    kind = SETTING_TABLES.get(table)
    fields = [] if kind is None else [f.name for f in dataclasses.fields(kind)]
    if name not in fields:
        known = ", ".join(f"{t}.{f.name}" for t, k in SETTING_TABLES.items()
                          for f in dataclasses.fields(k))
        raise ValueError(f"settings: {path!r} names no setting one may change (settings: "
                         f"{known})")


def replace_setting(settings: PolicySettings, path: str, value) -> PolicySettings:
    """A copy of ``settings`` with the setting at the dotted ``path``
    (``"timing.goal_lead_time"``, ``"tube.method"``) set to ``value``."""
    check_setting_path(path)
    table, _, name = path.partition(".")
    inner = getattr(settings, table)
    if inner is None:
        raise ValueError(f"settings: {path!r}: these settings have no {table!r} table")
    return dataclasses.replace(settings, **{table: dataclasses.replace(inner, **{name: value})})


def settings_for(scenario, mode, settings) -> PolicySettings:
    """A policy's settings: ``policy_settings(scenario, mode)``, or ``settings``
    (a ``PolicySettings``) as given; both at once is an error."""
    if settings is None:
        if scenario is None or mode is None:
            raise ValueError("give a scenario and a mode, or settings")
        from drake_reach.scenario import load_scenario

        return policy_settings(load_scenario(scenario), mode)
    if not isinstance(settings, PolicySettings):
        raise ValueError(f"settings must be a PolicySettings, got {settings!r}")
    if scenario is not None or (mode is not None and mode != settings.mode):
        raise ValueError(f"give settings alone (its mode is {settings.mode!r}), got "
                         f"scenario={scenario!r}, mode={mode!r} too")
    return settings
