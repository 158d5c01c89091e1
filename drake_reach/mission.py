"""The self-triggered mission Diagram (Algorithm 1) and its simulation.

``build_mission_diagram`` wires the quadrotor plant (eq. 2), the wind source, the PID
cascade (Fig. 2), the zero-order-hold open-loop input player and the event-driven
scheduler into one Drake Diagram::

    wind ─────────────────────────────────────────────┐
    scheduler ─plan→ player ─u→ (+ actuator noise) ─→ cascade ─ω²→ quadrotor ─state─┐
        ↑                                                 ↑ (on-board state)        │
        └──────────── sensor ←────────────────────────────┴─────────────────────────┘

A scenario with moving obstacles adds their source and sensor
(``drake_reach.obstacles``), the sensor feeding the scheduler's
``obstacle_measurement``, and a logger of their true positions
(``add_moving_obstacles``); a static scenario's Diagram has none of them.

``add_mission`` adds these blocks to a caller's ``DiagramBuilder`` (Drake's
``AddToBuilder`` convention) and returns them by name; ``configure_simulator``
sets a pydrake ``Simulator`` up for them and ``evaluate_mission`` turns the
finished simulation into a ``MissionResult``: the logged flight, every check the
scheduler made, and the numbers of Table I plus the project's live evidence for
Lemma 1 (tube escapes, collisions, liveness violations, forced checks).
``build_mission_diagram`` and ``simulate`` are those steps in one call each.
"""

from __future__ import annotations

import math
import time as wall_clock
from dataclasses import dataclass, field

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel
from drake_reach.scenario import MEASURED, Scenario, load_scenario
from drake_reach.scheduler import (MODES, VIOLATION_INFLATION, CheckRecord,
                                   SchedulerSettings)

#: Error-controlled RK3 at this accuracy (docs/vehicle.md: e(t) within 1e-5 m/s^2
#: of an RK5 reference at 1e-10). The same accuracy sets the witness isolation
#: window (0.01 * accuracy), so checks fire within 1 us of their computed time.
INTEGRATION_ACCURACY = 1e-4

#: The part of the eta_u radius reserved for the cascade's lag behind the commands
#: (m/s^2); the simulation injects actuator noise with the rest of the budget, so
#: the tube's U is exercised, not only the lag. Each plan's lag is certified by
#: ``cascade.lag_error_bound`` before its tube is computed (see scheduler.py).
CASCADE_LAG_ALLOWANCE = 0.12

#: Factor on the linear lag prediction, for the cascade's nonlinearity (the
#: prediction was never exceeded by more than 1.2e-6 m/s^2 in
#: analysis/cascade_error.md; 25% leaves room for tilts and thrust coupling).
LAG_MARGIN = 1.25


def input_budget(scenario: Scenario) -> tuple[float, float]:
    """(lag allowance, injected noise radius): the two parts of eta_u's radius, m/s^2."""
    radius = math.sqrt(max(float(np.linalg.eigvalsh(scenario.uncertainty.input)[0]), 0.0))
    allowance = min(CASCADE_LAG_ALLOWANCE, radius)
    return allowance, radius - allowance


def jerk_limit(scenario: Scenario, attitude_frequency: float) -> float:
    """The planner's jerk limit that keeps the cascade's lag inside its allowance.

    A command ramp of jerk j lags by about j * dt * sum_k g(k dt) (0.11 j at
    omega_n = 20 rad/s and dt = 1/40 s); 80% of the allowance leaves room for the
    online simulation's PD corrections on top of the trajectory's jerk.
    """
    from drake_reach.cascade import lag_error_bound

    allowance, _ = input_budget(scenario)
    ramp = np.outer(np.arange(400) * scenario.dt, [1.0, 0.0])
    lag_per_jerk = float(lag_error_bound(ramp, scenario.dt, attitude_frequency).max())
    return 0.8 * allowance / (LAG_MARGIN * lag_per_jerk)


def _seeds(seed: int) -> dict:
    # Independent streams for the wind, the actuator noise and the sensor.
    values = np.random.SeedSequence(seed).generate_state(3)
    return dict(zip(("wind", "actuator_noise", "sensor"), (int(v) for v in values)))


def actuator_noise_shape(scenario: Scenario) -> np.ndarray:
    """The shape of the acceleration noise the simulation adds to the commands.

    eta_u of eq. 3 must cover the cascade's lag (at most CASCADE_LAG_ALLOWANCE,
    certified per plan) and this injected noise together, so the injected ball has
    radius ``sqrt(lambda_min(U)) - CASCADE_LAG_ALLOWANCE`` (zero when U leaves no
    room). The cascade low-passes the noise with a positive, unit-gain impulse
    response, so what it adds to the acceleration stays in the same ball.
    """
    return input_budget(scenario)[1] ** 2 * np.eye(2)


def disturbance_sources(scenario: Scenario, seeds: dict, dt: float):
    """(wind, actuator noise) systems for ``scenario``, both held for one step.

    Random by default: the wind is the mean plus low-pass-filtered gusts inside
    E(wind, gust), the noise uniform in its share of U. ``[faults]`` scales them
    (``wind_scale``, ``input_noise_scale``: beyond 1 they leave their bounds) or
    makes them worst-case (``adversarial``: on the boundary of the wind bound the
    tubes assume and of the noise's share of U, aimed at the nearest obstacle or
    at random boundary points, switching at random times).
    """
    from drake_reach.wind import BoundedNoiseSource, WindSource

    faults, u = scenario.faults, scenario.uncertainty
    noise_shape = faults.input_noise_scale**2 * actuator_noise_shape(scenario)
    if faults.adversarial:
        from drake_reach.adversary import BoundaryDisturbanceSource

        wind = BoundaryDisturbanceSource(
            shape=faults.wind_scale**2 * scenario.wind_bound_shape(), period=dt,
            seed=seeds["wind"], obstacles=scenario.static_obstacles)
        noise = BoundaryDisturbanceSource(shape=noise_shape, period=dt,
                                          seed=seeds["actuator_noise"],
                                          obstacles=scenario.static_obstacles)
        return wind, noise
    wind = WindSource(mean=faults.wind_scale * u.wind,
                      gust_shape=faults.wind_scale**2 * u.gust, seed=seeds["wind"],
                      period=dt)
    return wind, BoundedNoiseSource(shape=noise_shape, seed=seeds["actuator_noise"],
                                    period=dt)


def scheduler_settings(scenario: Scenario, mode: str) -> SchedulerSettings:
    """The scheduler's settings for ``scenario`` flown in ``mode``."""
    from drake_reach.cascade import CascadeGains
    from drake_reach.preflight import check_mission

    check_mission(scenario, mode)
    u, sched, mission = scenario.uncertainty, scenario.schedule, scenario.mission
    frequency = CascadeGains().attitude_frequency
    allowance, injected = input_budget(scenario)
    return SchedulerSettings(
        mode=mode,
        model=LinearModel.double_integrator(drag=u.drag),
        dt=scenario.dt,
        horizon_steps=sched.reach_sets,
        sensor_shape=u.sensor,
        input_shape=u.input,
        wind_bound=Ellipsoid(np.zeros(2), scenario.wind_bound_shape()),
        goals=mission.goals,
        obstacles=scenario.static_obstacles,
        goal_tolerance=mission.goal_tolerance,
        deviation_bound=sched.deviation,
        vehicle_radius=scenario.vehicle.radius,
        max_speed=mission.max_speed,
        clearance=mission.clearance,
        compute_time=None if sched.compute_time == MEASURED else float(sched.compute_time),
        rate=sched.rate,
        attitude_frequency=frequency,
        lag_allowance=allowance,
        lag_margin=LAG_MARGIN,
        injected_noise_radius=injected,
        lag_model=sched.cascade_lag,
        jerk_limit=(jerk_limit(scenario, frequency) if mission.jerk_limit is None
                    else mission.jerk_limit),
        compute_overrun=scenario.faults.compute_overrun,
        stall_time=max(10.0, 2.0 * sched.horizon),
        violation_inflation=VIOLATION_INFLATION if sched.monitor == "respond" else 1.0,
        **_moving_settings(scenario),
    )


def obstacle_position_error(scenario: Scenario) -> float:
    """The radius of the ball holding the obstacle measurement's error: the
    largest semi-axis of the sensor's position block of N_x (m)."""
    block = np.asarray(scenario.uncertainty.sensor)[:2, :2]
    return float(np.sqrt(max(np.linalg.eigvalsh(block)[-1], 0.0)))


def _moving_settings(scenario: Scenario) -> dict:
    """The ``SchedulerSettings`` of moving obstacles (none for a static scenario,
    whose settings are then exactly those from before moving obstacles existed)."""
    if not scenario.has_moving_obstacles:
        return {}
    moving = scenario.moving
    return dict(moving_obstacles=scenario.obstacles[moving],
                obstacle_velocities=scenario.obstacle_velocities[moving],
                obstacle_velocity_bounds=scenario.obstacle_velocity_bounds[moving],
                obstacle_position_error=obstacle_position_error(scenario))


def _obstacle_seeds(seed: int) -> dict:
    # Streams of their own, so the wind, noise and sensor streams stay as they were.
    values = np.random.SeedSequence([int(seed), 14]).generate_state(2)
    return dict(zip(("obstacle_motion", "obstacle_sensor"), (int(v) for v in values)))


def add_moving_obstacles(builder, scenario: Scenario, seed: int, quadrotor, scheduler,
                         loggers: bool = True):
    """Adds the moving obstacles of ``scenario`` (``drake_reach.obstacles``): their
    source (adversarial with ``[faults] adversarial``), their sensor feeding the
    scheduler's ``obstacle_measurement`` and (``loggers``) a logger of the true
    positions. Returns (source, sensor, logger or None)."""
    from pydrake.systems.primitives import LogVectorOutput

    from drake_reach.obstacles import MovingObstacleSource, ObstacleSensor

    seeds = _obstacle_seeds(seed)
    moving = scenario.moving
    source = builder.AddNamedSystem("obstacle_source", MovingObstacleSource(
        positions=scenario.obstacles[moving, :2],
        velocities=scenario.obstacle_velocities[moving],
        # [faults] obstacle_speed_scale > 1: the true motion leaves the declared bound.
        velocity_bounds=scenario.faults.obstacle_speed_scale
        * scenario.obstacle_velocity_bounds[moving], period=scenario.dt,
        seed=seeds["obstacle_motion"], adversarial=scenario.faults.adversarial))
    sensor = builder.AddNamedSystem("obstacle_sensor", ObstacleSensor(
        count=int(moving.sum()), shape=np.asarray(scenario.uncertainty.sensor)[:2, :2],
        seed=seeds["obstacle_sensor"]))
    if source.num_input_ports():
        builder.Connect(quadrotor.GetOutputPort("state"), source.GetInputPort("state"))
    builder.Connect(source.GetOutputPort("positions"), sensor.GetInputPort("positions"))
    builder.Connect(sensor.GetOutputPort("measurement"),
                    scheduler.GetInputPort("obstacle_measurement"))
    log = None
    if loggers:
        log = LogVectorOutput(source.GetOutputPort("positions"), builder)
        log.set_name("obstacle_log")
    return source, sensor, log


def _mission_seeds(seed) -> dict:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return _seeds(int(seed))


def mission_wind(scenario: Scenario | str, seed: int = 0):
    """The built-in wind source ``add_mission`` uses for ``scenario`` and ``seed``.

    A ``WindSource``: the mean wind plus low-pass-filtered gusts inside
    E(uncertainty.wind, uncertainty.gust), sampled every controller step, its
    seed derived from ``seed`` as the mission derives it; scaled or worst-case as
    ``[faults]`` asks (``disturbance_sources``).
    """
    scenario = load_scenario(scenario)
    # Every periodic event in the mission has period dt and offset 0, so all of
    # them fall on the same instants k * dt (see OpenLoopInputPlayer).
    return disturbance_sources(scenario, _mission_seeds(seed), scenario.dt)[0]


@dataclass(frozen=True, eq=False)
class MissionParts:
    """The blocks ``add_mission`` added to a builder, by name.

    Attributes:
        scenario, mode, seed: what the mission was built for.
        quadrotor: the ``QuadrotorPlant`` (eq. 2); also ``plant``.
        wind: the wind System feeding the plant's ``wind`` port.
        actuator_noise: the ``BoundedNoiseSource`` added to the commands.
        acceleration_command: the ``Adder`` of player output and actuator noise.
        cascade: the ``PidCascade`` (Fig. 2).
        player: the ``OpenLoopInputPlayer``.
        scheduler: the ``SelfTriggeredScheduler`` (Algorithm 1); its ``schedule``
            port is the schedule as a vector (``drake_reach.scheduler.SCHEDULE_*``).
        sensor: the ``EllipsoidalSensor``.
        state_log, player_log, command_log, saturation_log, wind_log:
            ``VectorLogSink``s of the plant state, the player's output, the
            command, the rotor saturation and the wind (None when built with
            ``loggers=False``); ``evaluate_mission`` reads them.
        obstacle_source, obstacle_sensor, obstacle_log: the
            ``MovingObstacleSource``, ``ObstacleSensor`` and the logger of the
            true obstacle positions; None in a scenario without moving obstacles.
    """

    scenario: Scenario
    mode: str
    seed: int
    quadrotor: object
    wind: object
    actuator_noise: object
    acceleration_command: object
    cascade: object
    player: object
    scheduler: object
    sensor: object
    state_log: object = None
    player_log: object = None
    command_log: object = None
    saturation_log: object = None
    wind_log: object = None
    obstacle_source: object = None
    obstacle_sensor: object = None
    obstacle_log: object = None

    @property
    def plant(self):
        """The quadrotor plant (``quadrotor``)."""
        return self.quadrotor

    def time_limit(self, root_context) -> float:
        """Where ``simulate`` stops the simulation if the scheduler has not ended
        it: the plan's end in open loop, a generous bound otherwise. Call after
        ``Simulator.Initialize()`` (the initial check makes the first plan)."""
        records = self.scheduler.records(self.scheduler.GetMyContextFromRoot(root_context))
        if not records:
            raise ValueError("time_limit needs the initial check: call "
                             "simulator.Initialize() first")
        return _time_limit(records, self.scenario, self.mode)


def _check_wind(wind):
    from pydrake.systems.framework import System

    if not isinstance(wind, System):
        raise ValueError(f"wind must be a Drake System, got {type(wind).__name__}")
    if wind.num_output_ports() != 1 or wind.get_output_port(0).size() != 2:
        sizes = [wind.get_output_port(i).size() for i in range(wind.num_output_ports())]
        raise ValueError(f"wind must have one 2-vector output port, got output sizes {sizes}")
    if wind.num_input_ports() != 0:
        raise ValueError(f"wind must have no input ports, got {wind.num_input_ports()}")


def add_mission(builder, scenario: Scenario | str, mode: str, *, seed: int = 0,
                wind=None, loggers: bool = True,
                settings: SchedulerSettings | None = None) -> MissionParts:
    """Adds the mission of Algorithm 1 to ``builder`` and wires it (Drake's
    ``AddToBuilder`` convention); returns the blocks by name.

    Adds the plant, the wind source, the cascade, the player, the scheduler, the
    sensor, the actuator noise and its adder, and (``loggers``) four loggers; all
    are named after their ``MissionParts`` attribute. Anything else (more
    loggers, a visualizer) the caller connects to ``parts.<block>`` ports before
    ``builder.Build()``. Simulate with ``configure_simulator`` and read the
    result with ``evaluate_mission``.

    Args:
        builder: a ``DiagramBuilder``.
        scenario: a ``Scenario`` or the name/path of one.
        mode: one of ``"open-loop"``, ``"safety"``, ``"safety-liveness"``,
            ``"periodic"`` (Table I's rows).
        seed: seeds the wind gusts, the actuator noise and the sensor noise.
        wind: None for the built-in ``mission_wind(scenario, seed)``, or any
            System with one 2-vector output port and no inputs (not yet in
            ``builder``), used in its place. The tubes still assume the
            scenario's bound (``Scenario.wind_bound_shape``): keeping a custom
            wind inside it is the caller's assumption.
        loggers: add the loggers ``evaluate_mission`` needs.
        settings: the scheduler's settings, or None for
            ``scheduler_settings(scenario, mode)``; pass a changed copy of those
            (``dataclasses.replace``) to fly the same mission with another
            scheduler (``analysis/ablation.py`` does). Its mode must be ``mode``.
    """
    from pydrake.systems.primitives import Adder, LogVectorOutput

    from drake_reach.cascade import PidCascade
    from drake_reach.player import OpenLoopInputPlayer
    from drake_reach.quadrotor import QuadrotorParameters, QuadrotorPlant
    from drake_reach.scheduler import SelfTriggeredScheduler
    from drake_reach.sensor import EllipsoidalSensor

    scenario = load_scenario(scenario)
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}; got {mode!r}")
    seeds = _mission_seeds(seed)
    built_in_wind, noise = disturbance_sources(scenario, seeds, scenario.dt)
    if wind is None:
        wind = built_in_wind
    else:
        _check_wind(wind)
    parameters = QuadrotorParameters.hummingbird()
    u = scenario.uncertainty
    dt = scenario.dt

    quadrotor = builder.AddNamedSystem("quadrotor", QuadrotorPlant(parameters, drag=u.drag))
    wind = builder.AddSystem(wind)
    if not wind.get_name():
        wind.set_name("wind")
    cascade = builder.AddNamedSystem(
        "cascade", PidCascade(parameters, altitude=scenario.mission.altitude))
    player = builder.AddNamedSystem("player", OpenLoopInputPlayer(dt=dt))
    if settings is None:
        settings = scheduler_settings(scenario, mode)
    elif not isinstance(settings, SchedulerSettings) or settings.mode != mode:
        raise ValueError(f"settings must be SchedulerSettings for mode {mode!r}, got "
                         f"{settings!r}")
    scheduler = builder.AddNamedSystem("scheduler", SelfTriggeredScheduler(settings=settings))
    sensor = builder.AddNamedSystem("sensor",
                                    EllipsoidalSensor(u.sensor, seed=seeds["sensor"]))
    # Actuator noise is held for one controller step, like the commands.
    actuator_noise = builder.AddNamedSystem("actuator_noise", noise)
    command = builder.AddNamedSystem("acceleration_command", Adder(2, 2))

    builder.Connect(wind.get_output_port(0), quadrotor.GetInputPort("wind"))
    for source in (wind, actuator_noise):
        if source.num_input_ports():   # worst-case sources aim at the nearest obstacle
            builder.Connect(quadrotor.GetOutputPort("state"), source.get_input_port())
    builder.Connect(cascade.GetOutputPort("rotor_speeds_squared"),
                    quadrotor.GetInputPort("rotor_speeds_squared"))
    builder.Connect(quadrotor.GetOutputPort("state"), cascade.GetInputPort("state"))
    builder.Connect(quadrotor.GetOutputPort("state"), sensor.GetInputPort("state"))
    builder.Connect(sensor.GetOutputPort("measurement"),
                    scheduler.GetInputPort("measurement"))
    builder.Connect(scheduler.GetOutputPort("plan"), player.GetInputPort("plan"))
    builder.Connect(player.GetOutputPort("acceleration"), command.get_input_port(0))
    builder.Connect(actuator_noise.get_output_port(), command.get_input_port(1))
    builder.Connect(command.get_output_port(), cascade.GetInputPort("acceleration_command"))

    logs = {}
    if loggers:
        # Logged at every integrator step (no extra periodic events; the steps
        # include every controller tick, where the tube has its samples).
        for name, port in (("state_log", quadrotor.GetOutputPort("state")),
                           ("player_log", player.GetOutputPort("acceleration")),
                           ("command_log", command.get_output_port()),
                           ("saturation_log", cascade.GetOutputPort("rotor_saturation")),
                           # The true wind, for the realized eta_u (its drag term).
                           ("wind_log", wind.get_output_port(0))):
            logs[name] = LogVectorOutput(port, builder)
            logs[name].set_name(name)
    if scenario.has_moving_obstacles:
        # Only then: a static mission's Diagram is the same as without this feature.
        (logs["obstacle_source"], logs["obstacle_sensor"],
         logs["obstacle_log"]) = add_moving_obstacles(builder, scenario, seed, quadrotor,
                                                      scheduler, loggers)
    return MissionParts(
        scenario=scenario, mode=mode, seed=int(seed), quadrotor=quadrotor, wind=wind,
        actuator_noise=actuator_noise, acceleration_command=command, cascade=cascade,
        player=player, scheduler=scheduler, sensor=sensor, **logs)


def build_mission_diagram(scenario: Scenario | str, mode: str, seed: int = 0, *,
                          wind=None, loggers: bool = True, settings=None):
    """Builds the mission Diagram of Algorithm 1 (``add_mission`` into a new builder).

    Args:
        scenario, mode, seed, wind, loggers, settings: as for ``add_mission``.

    Returns:
        ``(diagram, parts)``: the Diagram (named ``mission_<scenario>_<mode>``)
        and its ``MissionParts``.
    """
    from pydrake.systems.framework import DiagramBuilder

    scenario = load_scenario(scenario)
    builder = DiagramBuilder()
    parts = add_mission(builder, scenario, mode, seed=seed, wind=wind, loggers=loggers,
                        settings=settings)
    diagram = builder.Build()
    diagram.set_name(f"mission_{scenario.name}_{mode}")
    return diagram, parts


def configure_simulator(simulator, parts: MissionParts) -> None:
    """Sets up ``simulator`` exactly as ``simulate`` does: error-controlled RK3 at
    ``INTEGRATION_ACCURACY`` with steps of at most dt, the context's accuracy
    (the scheduler's witness needs it), and the plant at rest in hover at the
    scenario's start and altitude.

    Call it before ``simulator.Initialize()``; ``simulator`` must simulate the
    Diagram ``parts`` was added to (or one containing it).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig

    scenario = parts.scenario
    ApplySimulatorConfig(SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=INTEGRATION_ACCURACY,
        max_step_size=scenario.dt), simulator)
    context = simulator.get_mutable_context()
    # ApplySimulatorConfig does not set the context's accuracy, which the witness
    # functions read (without it: "accuracy is not set in the context").
    context.SetAccuracy(INTEGRATION_ACCURACY)
    hover = np.zeros(12)
    hover[:2] = scenario.mission.start
    hover[2] = scenario.mission.altitude
    parts.quadrotor.SetState(parts.quadrotor.GetMyContextFromRoot(context), hover)


def evaluate_mission(parts: MissionParts, context, *, wall_time: float = 0.0) -> "MissionResult":
    """The ``MissionResult`` of a finished simulation of a Diagram holding ``parts``.

    Args:
        parts: from ``add_mission`` (with its loggers).
        context: the simulator's root context after ``AdvanceTo``.
        wall_time: the wall time the simulation took, if measured (s).
    """
    missing = [name for name in ("state_log", "player_log", "command_log", "saturation_log")
               if getattr(parts, name) is None]
    if missing:
        raise ValueError(f"evaluate_mission needs the mission's loggers; parts has no "
                         f"{', '.join(missing)} (add_mission(..., loggers=True))")
    scheduler_context = parts.scheduler.GetMyContextFromRoot(context)
    records = parts.scheduler.records(scheduler_context)
    if not records:
        raise ValueError("the mission has not been simulated (no checks yet)")
    state_log = parts.state_log.FindLog(context)
    command_log = parts.command_log.FindLog(context)
    player_log = parts.player_log.FindLog(context)
    saturation = parts.saturation_log.FindLog(context).data()
    outcome, reason = parts.scheduler.outcome(scheduler_context)
    winds = None
    if parts.wind_log is not None:
        wind_log = parts.wind_log.FindLog(context)
        winds = (wind_log.sample_times(), wind_log.data().T)
    obstacle_track = None
    if parts.obstacle_log is not None:
        obstacle_log = parts.obstacle_log.FindLog(context)
        obstacle_track = (obstacle_log.sample_times(), obstacle_log.data().T)
    return evaluate_flight(
        parts.scenario, parts.mode, parts.seed, records, state_log.sample_times(),
        state_log.data().T, commands=command_log.data().T,
        player_times=player_log.sample_times(), player_commands=player_log.data().T,
        mission_time=context.get_time(), wall_time=wall_time,
        saturated_samples=int(np.sum(np.any(saturation != 0, axis=0))),
        schedule=parts.scheduler.check_schedule(scheduler_context),
        outcome=outcome, outcome_reason=reason, winds=winds,
        obstacle_track=obstacle_track)


@dataclass(frozen=True, eq=False)
class MissionResult:
    """One flown mission: the log, the checks and the numbers of Table I.

    Attributes:
        scenario: the ``Scenario`` flown.
        mode, seed: as given to ``simulate``.
        records: the scheduler's ``CheckRecord``s, in order (the last one ended the
            mission when ``goal_reached``).
        times: (T,) logged times (every integrator step).
        states: (T, 12) the quadrotor's true q.
        planned_positions: (T, 2) p_tau(t) of the plan in force.
        commands: (T, 2) the acceleration command (player + actuator noise).
        player_times, player_commands: the player's output u(t), logged at every
            step (a logger at t records the value before that instant's events).
        checks: the number of state checks, the initial one included (open loop: 1).
        check_times, check_positions: when and where (measured) they were made;
            the times are the ones the checks were scheduled for, on the
            controller grid where they are on it (not the instants the witness
            fired, up to 1.5 us earlier).
        max_drift: max_t |p(t) - p_tau(t)| in m.
        min_clearance: min over t and obstacles of |p - p_o| - radius - vehicle
            radius, in m (inf without obstacles).
        collided: min_clearance <= 0.
        liveness_violation_time: seconds spent with |p - p_tau| > lambda_d.
        tube_escapes: logged true states at tube sample times inside a certified
            interval [t_{s+1}, next_time] that lie outside their tube's set.
        tube_samples_checked: how many such samples were compared.
        forced_checks: checks at which Lemma 1 could not be kept up to the next one.
        goal_reached: the mission ended with a measurement within lambda_g of the
            final goal (open loop: the true final position is within lambda_g).
        mission_time: the simulated time at the end, s.
        compute_time: total wall time of the checks (replan + tube + decision), s.
        wall_time: wall time of ``Simulator.AdvanceTo``, s.
        saturated_samples: logged samples with a rotor at its limit.
        check_reasons: per check, why the next check is when it is: a name of
            ``drake_reach.scheduler.REASON_NAMES`` ("collision", "deviation",
            "horizon", "goal", "forced", "rate", "end", "none").
        check_collision_times, check_deviation_times: (checks,) per check, t_c
            (eq. 4) and t_d (eq. 5) of its tube as absolute times; inf when the
            tube has none, NaN when the check made no tube.
        next_check_times: (checks,) per check, when it scheduled the next one
            (inf: none).
        liveness_violations: the number of excursions beyond lambda_d (maximal
            runs of logged samples with |p - p_tau| > lambda_d).
        outcome: ``"goal"`` (the final goal was confirmed), ``"aborted"`` (the
            scheduler ended the mission: no certifiable plan, no feasible
            trajectory, no progress, a measured collision, or assumptions that
            kept failing) or ``"time_limit"`` (the simulation ran out of time; in
            open loop, the plan ended away from the goal).
        outcome_reason: one sentence saying why.
        uncertified_time: seconds of flight covered by no certified interval
            [t_{s+1}, certified end] of any tube (None in the modes without
            tubes: open loop and the closed loop).
        assumption_violations: checks whose measurement E(y, N_x) missed the
            reach set the tube in force predicted (the wind or eta_u left its
            bound); the scheduler enlarged the bounds after each.
        failed_checks: checks that could not keep Lemma 1 up to the next one
            (``CheckRecord.failure``).
        input_bound_violations: controller steps in certified time whose
            realized eta_u (read off the log) left the U of the tube in force
            (``input_bound_violations``); None when the wind was not logged.
        obstacle_times, obstacle_positions: (T_o,) and (T_o, m, 2), the true
            positions of the moving obstacles as logged (None without them).
            With them ``min_clearance`` and ``collided`` count the moving
            obstacles at their true positions.
        obstacle_set_escapes: logged instants in certified time at which a
            moving obstacle was outside the set the check's ``ObstacleForecast``
            predicted for it (``obstacle_set_escapes``); None without moving
            obstacles.
        obstacle_samples_checked: how many (instant, obstacle) pairs were compared.
        obstacle_bound_violations: checks at which the obstacle-side assumption
            monitor found a moving obstacle's measurement outside the set the
            check before forecast for it (``CheckRecord.obstacle_violations``:
            it broke its velocity bound, seen in flight; ``obstacle_set_escapes``
            is the same assumption checked afterwards against the true track);
            the scheduler enlarged that obstacle's bound after each. None without
            moving obstacles.
    """

    scenario: Scenario
    mode: str
    seed: int
    records: tuple
    times: np.ndarray
    states: np.ndarray
    planned_positions: np.ndarray
    commands: np.ndarray
    player_times: np.ndarray
    player_commands: np.ndarray
    checks: int
    check_times: np.ndarray
    check_positions: np.ndarray
    max_drift: float
    min_clearance: float
    collided: bool
    liveness_violation_time: float
    tube_escapes: int
    tube_samples_checked: int
    forced_checks: int
    goal_reached: bool
    mission_time: float
    compute_time: float
    wall_time: float
    saturated_samples: int
    check_reasons: tuple = ()
    check_collision_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    check_deviation_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    next_check_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    liveness_violations: int = 0
    outcome: str = "time_limit"
    outcome_reason: str = ""
    uncertified_time: float | None = None
    assumption_violations: int = 0
    failed_checks: int = 0
    input_bound_violations: int | None = None
    obstacle_times: np.ndarray | None = None
    obstacle_positions: np.ndarray | None = None
    obstacle_set_escapes: int | None = None
    obstacle_bound_violations: int | None = None
    obstacle_samples_checked: int = 0

    @property
    def tubes(self) -> list:
        """The reach tubes computed, one per check that made one."""
        return [r.tube for r in self.records if r.tube is not None]

    @property
    def real_time_factor(self) -> float:
        return self.mission_time / self.wall_time if self.wall_time > 0 else math.inf

    def summary(self) -> dict:
        """The JSON summary of ``drake-reach simulate --json``."""
        return {
            "scenario": self.scenario.name,
            "mode": self.mode,
            "seed": self.seed,
            "checks": self.checks,
            "check_times_s": _seconds(self.check_times),
            "max_drift_m": self.max_drift,
            "min_clearance_m": self.min_clearance,
            "collided": self.collided,
            "liveness_violations": self.liveness_violations,
            "tube_escapes": self.tube_escapes,
            "forced_checks": self.forced_checks,
            "goal_reached": self.goal_reached,
            "mission_time_s": self.mission_time,
            "compute_time_s": self.compute_time,
            "tube_samples_checked": self.tube_samples_checked,
            "saturated_samples": self.saturated_samples,
            "real_time_factor": self.real_time_factor,
            "wall_time_s": self.wall_time,
            "liveness_violation_time_s": self.liveness_violation_time,
            "check_reasons": list(self.check_reasons),
            "check_collision_times_s": _seconds(self.check_collision_times),
            "check_deviation_times_s": _seconds(self.check_deviation_times),
            "next_check_times_s": _seconds(self.next_check_times),
            "outcome": self.outcome,
            "outcome_reason": self.outcome_reason,
            "uncertified_time_s": self.uncertified_time,
            "assumption_violations": self.assumption_violations,
            "failed_checks": self.failed_checks,
            "input_bound_violations": self.input_bound_violations,
            **({} if self.obstacle_set_escapes is None else
               {"obstacle_set_escapes": self.obstacle_set_escapes}),
            **({} if self.obstacle_bound_violations is None else
               {"obstacle_bound_violations": self.obstacle_bound_violations}),
        }

    def plot(self, path) -> None:
        """Draws path, plan, obstacles, check marks and tubes to ``path``."""
        from drake_reach.plotting import plot_mission

        plot_mission(self, path)


def _time_limit(records, scenario: Scenario, mode: str) -> float:
    plan = records[0].plan
    if plan is None:
        return 0.0      # the initial check aborted the mission before take-off
    if mode == "open-loop":
        return plan.times[-1]
    # Replans can delay the arrival (a jerk-limited correction near a corner):
    # a generous limit, so that a mission that does not end is reported, not hung.
    return 5.0 * plan.trajectory.end_time + 4.0 * scenario.schedule.horizon


def simulate(scenario: Scenario | str, mode: str, seed: int = 0, *,
             settings: SchedulerSettings | None = None) -> MissionResult:
    """Flies ``scenario`` in ``mode`` and evaluates the flight.

    The same as building with ``add_mission``, simulating with pydrake's
    ``Simulator`` after ``configure_simulator`` up to ``parts.time_limit`` (the
    scheduler ends the mission earlier at the final goal) and calling
    ``evaluate_mission``.

    Args:
        scenario: a ``Scenario`` or the name/path of one.
        mode: ``"open-loop"``, ``"safety"``, ``"safety-liveness"`` or ``"periodic"``.
        seed: seeds the wind gusts, the actuator noise and the sensor noise.
        settings: the scheduler's settings (``add_mission``); None for the
            scenario's.
    """
    from pydrake.systems.analysis import Simulator

    diagram, parts = build_mission_diagram(scenario, mode, seed, settings=settings)
    simulator = Simulator(diagram)
    configure_simulator(simulator, parts)
    started = wall_clock.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    wall_time = wall_clock.perf_counter() - started
    return evaluate_mission(parts, simulator.get_context(), wall_time=wall_time)


def _plan_in_force(records, times):
    """Index into ``records`` of the plan flown at each time (-1 before any)."""
    starts = np.array([r.plan_start_time if r.plan is not None else math.inf
                       for r in records])
    index = np.full(len(times), -1)
    for i, start in enumerate(starts):
        if math.isfinite(start):
            index[times >= start - 1e-9] = i
    return index


def evaluate_flight(scenario: Scenario, mode: str, seed: int, records, times, states, *,
                    commands, player_times, player_commands, mission_time: float,
                    wall_time: float, saturated_samples: int = 0, schedule=None,
                    outcome: str | None = None, outcome_reason: str | None = None,
                    winds=None, obstacle_track=None) -> MissionResult:
    """Turns a logged flight and its check records into a ``MissionResult``.

    ``schedule`` is the scheduler's ``check_schedule`` (the user-facing check
    times); without it the times are derived from the records. ``outcome`` and
    ``outcome_reason`` are the scheduler's (``outcome(context)``); None means the
    mission had not ended when the simulation stopped. ``winds`` is ``(times,
    values)`` of the true wind, for the realized eta_u (None: not counted).
    ``obstacle_track`` is ``(times, positions (T_o, 2m))`` of the moving obstacles'
    true positions (None: a scenario without them).
    """
    positions = states[:, :2]
    planar = states[:, [0, 1, 6, 7]]
    in_force = _plan_in_force(records, times)
    planned = np.full((len(times), 2), np.nan)
    for i in np.unique(in_force[in_force >= 0]):
        mask = in_force == i
        planned[mask] = records[i].plan.trajectory.evaluate(times[mask])[0]
    drift = np.linalg.norm(positions - planned, axis=1)
    drift = np.where(np.isnan(drift), 0.0, drift)

    obstacles = scenario.obstacles
    if len(obstacles):
        gaps = (np.linalg.norm(positions[:, None, :] - obstacles[None, :, :2], axis=2)
                - obstacles[None, :, 2] - scenario.vehicle.radius)
        min_clearance = float(gaps.min())
    else:
        min_clearance = math.inf
    moving_fields = {}
    if obstacle_track is not None:
        moving_fields = _moving_obstacle_fields(scenario, records, times, positions,
                                                *obstacle_track)
        min_clearance = min(min_clearance, moving_fields.pop("min_clearance"))

    over = drift > scenario.schedule.deviation
    intervals = np.diff(times, append=times[-1])
    liveness_violation_time = float(np.sum(intervals[over]))

    escapes, checked = _tube_escapes(records, times, planar)
    schedule = _check_schedule(records, mode, scenario.dt) if schedule is None else schedule
    check_times = schedule[:, 0]
    check_positions = (np.array([r.measurement[:2] for r in records]) if records
                       else np.zeros((0, 2)))
    if mode == "open-loop":
        goal_reached = bool(np.linalg.norm(positions[-1] - scenario.mission.goals[-1])
                            <= scenario.mission.goal_tolerance)
    else:
        goal_reached = bool(records and records[-1].goal_reached)
    if outcome is None:
        outcome, outcome_reason = _unfinished_outcome(scenario, mode, positions[-1],
                                                      goal_reached, mission_time)
    if min_clearance <= 0.0:
        # Without a tube (open loop, the closed loop) nothing in flight sees it.
        outcome_reason = (f"{outcome_reason}; the vehicle hit an obstacle on the way "
                          f"(min clearance {min_clearance:.3f} m)")
    return MissionResult(
        scenario=scenario, mode=mode, seed=seed, records=tuple(records), times=times,
        states=states, planned_positions=planned, commands=commands,
        player_times=player_times, player_commands=player_commands,
        checks=len(records), check_times=check_times, check_positions=check_positions,
        max_drift=float(drift.max()), min_clearance=min_clearance,
        collided=bool(min_clearance <= 0.0),
        liveness_violation_time=liveness_violation_time, tube_escapes=escapes,
        tube_samples_checked=checked,
        forced_checks=sum(1 for r in records if r.forced), goal_reached=goal_reached,
        mission_time=float(mission_time),
        compute_time=float(sum(r.compute_time for r in records)),
        wall_time=float(wall_time), saturated_samples=saturated_samples,
        outcome=outcome, outcome_reason=outcome_reason or "",
        uncertified_time=uncertified_time(records, float(mission_time))
        if mode in ("safety", "safety-liveness") else None,
        assumption_violations=sum(1 for r in records if r.assumption_violation),
        failed_checks=sum(1 for r in records if r.failure is not None),
        input_bound_violations=(None if winds is None else input_bound_violations(
            scenario, records, times, states, player_times, player_commands, *winds)),
        **moving_fields, **_schedule_fields(schedule, over))


def _moving_obstacle_fields(scenario: Scenario, records, times, positions, obstacle_times,
                            obstacle_values) -> dict:
    """MissionResult's moving-obstacle fields, and the clearance to them."""
    moving = scenario.moving
    track = np.asarray(obstacle_values, dtype=float).reshape(len(obstacle_times), -1, 2)
    # The obstacle log and the state log share the integrator steps; interpolate
    # anyway, so that a caller's logs at other times work too.
    at_states = np.stack([np.stack([np.interp(times, obstacle_times, track[:, j, i])
                                    for i in range(2)], axis=1)
                          for j in range(track.shape[1])], axis=1)
    gaps = (np.linalg.norm(positions[:, None, :] - at_states, axis=2)
            - scenario.obstacles[moving, 2][None, :] - scenario.vehicle.radius)
    escapes, checked = obstacle_set_escapes(records, obstacle_times, track)
    return dict(min_clearance=float(gaps.min()) if gaps.size else math.inf,
                obstacle_times=np.asarray(obstacle_times, dtype=float), obstacle_positions=track,
                obstacle_set_escapes=escapes, obstacle_samples_checked=checked,
                obstacle_bound_violations=sum(1 for r in records if r.obstacle_violations))


def obstacle_set_escapes(records, obstacle_times, obstacle_positions) -> tuple[int, int]:
    """(escapes, checked): logged (instant, obstacle) pairs inside a certified
    window (``_certified_windows``) at which the true obstacle lay outside the set
    that window's check predicted for it (``CheckRecord.obstacle_forecast``)."""
    escapes = checked = 0
    for record, start, end in _certified_windows(records):
        forecast = record.obstacle_forecast
        if forecast is None:
            continue
        mask = (obstacle_times >= start - 1e-9) & (obstacle_times <= end + 1e-9)
        if not np.any(mask):
            continue
        inside = forecast.contains(obstacle_times[mask], obstacle_positions[mask])
        checked += int(inside.size)
        escapes += int(np.sum(~inside))
    return escapes, checked


def step_input_noise(grid, dt: float, times, states, player_times, player_commands,
                     drag_acceleration) -> tuple[np.ndarray, np.ndarray]:
    """(step means of eta_u, held commands) over the steps [t_k, t_k + dt], t_k in
    ``grid``: ``(v(t_k + dt) - v(t_k)) / dt - u_k - k d`` from the logged velocity
    (states[:, 6:8]) and the player's command read mid-step (it holds u_k on
    [t_k, t_k + dt)). ``drag_acceleration`` is k d per step (steps, 2) or (2,)."""
    begin = np.stack([np.interp(grid, times, states[:, 6 + i]) for i in range(2)], 1)
    finish = np.stack([np.interp(grid + dt, times, states[:, 6 + i]) for i in range(2)], 1)
    command = np.stack([np.interp(grid + 0.5 * dt, player_times, player_commands[:, i])
                        for i in range(2)], 1)
    return (finish - begin) / dt - command - drag_acceleration, command


def predicted_lag_means(records, grid, dt: float) -> np.ndarray:
    """(len(grid), 2) the step means of the cascade lag predicted by the plan in
    force on each step [t_k, t_k + dt] (``CheckRecord.predicted_lag``), zero where
    that plan predicted none (the "bounded" lag model, past its tube's horizon)."""
    grid = np.asarray(grid, dtype=float)
    means = np.zeros((len(grid), 2))
    flown = [r for r in records if r.plan is not None]
    if not flown:
        return means
    starts = np.array([r.plan_start_time for r in flown])
    index = np.searchsorted(starts, grid + 0.5 * dt, side="right") - 1
    for i, record in enumerate(flown):
        lag = getattr(record, "predicted_lag", None)
        if lag is None:
            continue
        rows = np.flatnonzero(index == i)
        steps = np.rint((grid[rows] - record.plan_start_time) / dt).astype(int)
        keep = (steps >= 0) & (steps < len(lag))
        means[rows[keep]] = lag.step_means[steps[keep]]
    return means


def input_bound_violations(scenario: Scenario, records, times, states, player_times,
                           player_commands, wind_times, winds) -> int:
    """Controller steps whose realized eta_u left the U of the tube in force.

    Over a step [t_k, t_k + dt] the player holds u_k and the (held) wind d_k, so
    the model (3) gives ``v(t_k + dt) - v(t_k) = dt (u_k + k d_k) + int eta_u``:
    ``(v(t_k + dt) - v(t_k)) / dt - u_k - k d_k`` is the step mean of eta_u, which
    lies in E(0, U) whenever eta_u does (a mean of a signal in a convex set). With
    the predicted cascade lag (``CheckRecord.predicted_lag``) the tube's input is
    ``u_k - e(t)``, so the step mean of the prediction is added back. A mean
    outside U proves eta_u left it in that step. Only steps inside a certified
    window are counted (elsewhere nothing was assumed).
    """
    dt = scenario.dt
    drag = np.asarray(scenario.uncertainty.drag)
    count = 0
    for record, start, end in _certified_windows(records):
        # Whole steps flown inside the window (the log ends with the mission).
        steps = int(math.floor((min(end, times[-1]) - start) / dt + 1e-6))
        if steps < 1 or record.input_shape is None:
            continue
        grid = start + dt * np.arange(steps)
        wind = np.stack([np.interp(grid + 0.5 * dt, wind_times, winds[:, i])
                         for i in range(2)], 1)
        noise, _ = step_input_noise(grid, dt, times, states, player_times, player_commands,
                                    drag * wind)
        if record.predicted_lag is not None:
            noise = noise + record.predicted_lag.step_means[:steps]
        inside = Ellipsoid(np.zeros(2), record.input_shape).contains(noise, tol=1e-6)
        count += int(np.sum(~np.atleast_1d(inside)))
    return count


def _unfinished_outcome(scenario: Scenario, mode: str, final_position, goal_reached: bool,
                        mission_time: float) -> tuple[str, str]:
    """The outcome of a flight the scheduler did not end: open loop, or the limit."""
    distance = float(np.linalg.norm(final_position - scenario.mission.goals[-1]))
    if mode == "open-loop":
        if goal_reached:
            return "goal", (f"the open-loop plan ended {distance:.3f} m from the final "
                            f"goal (lambda_g = {scenario.mission.goal_tolerance:g} m)")
        return "time_limit", (f"the open-loop plan ended {distance:.3f} m from the final "
                              f"goal, beyond lambda_g = {scenario.mission.goal_tolerance:g} m")
    return "time_limit", (f"the time limit of {mission_time:.1f} s was reached "
                          f"{distance:.2f} m from the final goal")


def uncertified_time(records, mission_time: float) -> float:
    """Seconds of [0, mission_time] at which the plan in force was not certified.

    Each flown plan is in force from its t_{s+1} until the next flown plan starts
    (or the mission ends), and its tube certifies Lemma 1 on [t_{s+1},
    ``certified_until``]; the time in force past that end is uncertified. (An
    older tube that would still cover the time does not count: its inputs are no
    longer the ones flown.)
    """
    flown = sorted((r.plan_start_time, r.certified_until) for r in records
                   if r.plan is not None)
    covered = 0.0
    for i, (start, certified) in enumerate(flown):
        in_force_until = flown[i + 1][0] if i + 1 < len(flown) else mission_time
        if certified is not None:
            covered += max(0.0, min(certified, in_force_until, mission_time) - start)
    # Sums of many intervals leave round-off of order 1e-14 s.
    uncovered = mission_time - covered
    return uncovered if uncovered > 1e-9 else 0.0


def _certified_windows(records):
    """(record, start, end) for every flown tube: the interval on which its plan is
    in force and its tube certifies Lemma 1."""
    flown = [r for r in records if r.plan is not None]
    windows = []
    for i, record in enumerate(flown):
        tube = record.tube
        if tube is None:
            continue
        end = record.certified_until
        if end is None:
            end = record.next_time
        if i + 1 < len(flown):
            end = min(end, flown[i + 1].plan_start_time)
        windows.append((record, tube.times[0], min(end, tube.times[-1])))
    return windows


# Directions of the support-function test between samples (every 0.7 degrees).
_DIRECTIONS = np.stack([np.cos(np.linspace(0, 2 * np.pi, 512, endpoint=False)),
                        np.sin(np.linspace(0, 2 * np.pi, 512, endpoint=False))], axis=1)


def _sample_escapes(tube, ks, states) -> int:
    """States outside their reach set ``tube[k]``: ``Ellipsoid.contains`` (default
    tolerance) for all samples at once, with one batched eigendecomposition."""
    from drake_reach.ellipsoid import RANK_TOLERANCE

    values, vectors = np.linalg.eigh(tube.shapes[ks])
    values = np.maximum(values, 0.0)
    values[values <= RANK_TOLERANCE * np.maximum(values[:, -1:], 0.0)] = 0.0
    offsets = np.einsum("ki,kij->kj", states - tube.centers[ks], vectors)
    zero = values == 0.0
    normalized = np.sum(np.where(zero, 0.0, offsets**2 / np.where(zero, 1.0, values)), axis=1)
    off_range = np.sqrt(np.sum(np.where(zero, offsets, 0.0)**2, axis=1))
    tol = 1e-9
    inside = (normalized <= 1.0 + tol) & (
        off_range <= tol * np.maximum(1.0, np.sqrt(values[:, -1])))
    return int(np.sum(~inside))


def _position_form(shapes, offsets) -> np.ndarray:
    """``d^T X^{-1} d`` for (N, 2, 2) shapes X and (N, 2) offsets d, by the 2x2
    inverse's closed form; inf where X is not safely positive definite (those
    points get the full test)."""
    a, b, c = shapes[:, 0, 0], 0.5 * (shapes[:, 0, 1] + shapes[:, 1, 0]), shapes[:, 1, 1]
    determinant = a * c - b * b
    safe = (a > 0.0) & (determinant > 1e-6 * a * c)
    x, y = offsets[:, 0], offsets[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        form = (c * x * x - 2.0 * b * x * y + a * y * y) / determinant
    return np.where(safe, form, np.inf)


def _between_sample_escapes(tube, steps, positions) -> int:
    """Positions logged between tube samples (``steps`` = fractional sample
    indices) outside the set the tube promises there (reach_tube module doc):
    ``(1 - s) E_k^p (+) s E_{k+1}^p (+) B(0, delta_k)``. A point is outside when
    some direction l has ``l . p`` above the set's support function
    ``l . c_s + (1 - s) h_k(l) + s h_{k+1}(l) + delta_k``; 512 directions are
    tried, so a point found outside is outside."""
    k = np.minimum(np.floor(steps).astype(int), len(tube) - 2)
    fraction = (steps - k)[:, None]
    centers = (1 - fraction) * tube.centers[k, :2] + fraction * tube.centers[k + 1, :2]

    # Most points lie inside both E_k^p and E_{k+1}^p (about their centre c_s):
    # then p - c_s = (1 - s) a + s b with a = b = p - c_s, so p is in the set
    # and no direction can show otherwise; the margin dwarfs the round-off of
    # either test. Only the other points are tried along the 512 directions
    # below, which gives the count the test of every point gives.
    offsets = positions - centers
    inside = ((_position_form(tube.shapes[k, :2, :2], offsets) <= 1.0 - 1e-6)
              & (_position_form(tube.shapes[k + 1, :2, :2], offsets) <= 1.0 - 1e-6))
    if np.all(inside):
        return 0
    keep = ~inside
    k, fraction, centers, positions = k[keep], fraction[keep], centers[keep], positions[keep]

    # sqrt(l^T X l) for every tube sample used and direction, once per sample
    # (about three logged points share each step).
    used, where = np.unique(np.concatenate([k, k + 1]), return_inverse=True)
    support = np.sqrt(np.maximum(np.einsum("di,kij,dj->kd", _DIRECTIONS,
                                           tube.shapes[used, :2, :2], _DIRECTIONS), 0.0))
    start, end = where[:len(k)], where[len(k):]
    bound = ((1 - fraction) * support[start] + fraction * support[end]
             + tube.interpolation_error[k][:, None])
    reach = (positions - centers) @ _DIRECTIONS.T
    return int(np.sum(np.any(reach > bound + 1e-9, axis=1)))


def _tube_escapes(records, times, planar) -> tuple[int, int]:
    """Counts logged states outside the tube set promised for their time.

    Each tube is promised on its certified window (``_certified_windows``: from
    t_{s+1} to the end of its certified interval, while its plan is in force).
    Logged samples on its time grid (the controller ticks) are tested for
    membership of the whole state in the matching reach set; samples between
    ticks (the integrator's other steps, about three per tick) are tested for the
    position against the between-sample bound that t_c relies on.
    """
    escapes = checked = 0
    for record, start, end in _certified_windows(records):
        tube = record.tube
        mask = (times >= start - 1e-9) & (times <= end + 1e-9)
        if not np.any(mask):
            continue
        steps = (times[mask] - start) / tube.dt
        on_grid = np.abs(steps - np.round(steps)) < 1e-6
        if np.any(on_grid):
            checked += int(on_grid.sum())
            escapes += _sample_escapes(tube, np.round(steps[on_grid]).astype(int),
                                       planar[mask][on_grid])
        between = ~on_grid & (steps < len(tube) - 1)
        if np.any(between):
            checked += int(between.sum())
            escapes += _between_sample_escapes(tube, steps[between],
                                               planar[mask][between][:, :2])
    return escapes, checked


def _seconds(times) -> list:
    """Times for the JSON summary: to the nanosecond, so that grid times k * dt
    read as written (3.3, not 3.3000000000000003)."""
    return [round(float(t), 9) if math.isfinite(t) else float(t) for t in times]


def _excursions(over: np.ndarray) -> int:
    """The number of maximal runs of True in ``over``."""
    over = np.asarray(over, dtype=bool)
    if over.size == 0:
        return 0
    return int(over[0]) + int(np.count_nonzero(over[1:] & ~over[:-1]))


def _check_schedule(records, mode: str, dt: float) -> np.ndarray:
    """``SelfTriggeredScheduler.check_schedule`` rebuilt from records alone (for
    callers of ``evaluate_flight`` without the scheduler's context): times within
    2 us of the controller grid are put on it."""
    from drake_reach.scheduler import _decision_times, check_reason_code

    def snap(time):
        if not math.isfinite(time):
            return time
        steps = round(time / dt)
        return steps * dt if abs(time - steps * dt) < 2e-6 else time

    rows, forced = [], 0
    for count, record in enumerate(records, start=1):
        forced += bool(record.forced)
        rows.append((snap(record.measurement_time), snap(record.next_time),
                     *_decision_times(record), check_reason_code(record, mode), count,
                     forced))
    return np.array(rows, dtype=float).reshape(-1, 7)


def _schedule_fields(schedule: np.ndarray, over: np.ndarray) -> dict:
    """MissionResult's per-check schedule fields and the liveness excursion count."""
    from drake_reach.scheduler import REASON_NAMES, SCHEDULE_REASON

    # Columns: check time, then the SCHEDULE_* layout.
    return dict(
        check_reasons=tuple(REASON_NAMES.get(int(code), f"code {int(code)}")
                            for code in schedule[:, 1 + SCHEDULE_REASON]),
        check_collision_times=schedule[:, 2].copy(),
        check_deviation_times=schedule[:, 3].copy(),
        next_check_times=schedule[:, 1].copy(),
        liveness_violations=_excursions(over))
