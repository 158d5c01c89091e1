"""The self-triggered mission Diagram (Algorithm 1) and its simulation.

``build_mission_diagram`` wires the quadrotor plant (eq. 2), the wind source, the PID
cascade (Fig. 2), the zero-order-hold open-loop input player and the event-driven
scheduler into one Drake Diagram::

    wind ─────────────────────────────────────────────┐
    scheduler ─plan→ player ─u→ (+ actuator noise) ─→ cascade ─ω²→ quadrotor ─state─┐
        ↑                                                 ↑ (on-board state)        │
        └──────────── sensor ←────────────────────────────┴─────────────────────────┘

``add_mission(..., vehicle="rotorpy")`` puts RotorPy's multirotor with its own
flight controller (``rotorpy_vehicle.RotorPyVehicle``) in the place of the
quadrotor and the cascade (``add_vehicle``); the rest of the Diagram is the same.

A scenario with moving obstacles adds their source and sensor
(``drake_reach.obstacles``), the sensor feeding the scheduler's
``obstacle_measurement``, and a logger of their true positions
(``add_moving_obstacles``); a static scenario's Diagram has none of them.

A velocity channel (``uncertainty.velocity_sensor``) adds the
``VelocitySensor`` (the plant's state in, its held sample to the scheduler's
``velocity_measurement``) and, with ``schedule.sensing = "two-rate"``, the
``VelocityFeedback`` between the player and the adder (``add_velocity_channel``);
without one the Diagram has neither.

``add_mission`` adds these blocks to a caller's ``DiagramBuilder`` (Drake's
``AddToBuilder`` convention) and returns them by name; ``configure_simulator``
sets a pydrake ``Simulator`` up for them and ``evaluate_mission`` turns the
finished simulation into a ``MissionResult``: the logged flight, every check the
scheduler made, and the numbers of Table I plus the project's live evidence for
Lemma 1 (tube escapes, collisions, liveness violations, forced checks).
``build_mission_diagram`` and ``simulate`` are those steps in one call each.
"""

from __future__ import annotations

import time as wall_clock
from dataclasses import dataclass

import numpy as np

from drake_reach.evaluation import evaluate_flight
from drake_reach.results import MissionResult
from drake_reach.scenario import Scenario, load_scenario
from drake_reach.settings import (MODES, PolicySettings, actuator_noise_shape, policy_settings,
                                  replace_setting)
from drake_reach.timing import ComputeClock
from drake_reach.vehicle_model import VEHICLES

#: The integrator: error-controlled RK5 (Dormand-Prince) at this accuracy, steps of
#: at most dt (docs/vehicle.md: it takes about one step per tick, and is within
#: 4e-8 m and 7e-6 m/s^2 in e(t) of an RK5 reference at 1e-10, as RK3 at 1e-4 was).
INTEGRATION_SCHEME = "runge_kutta5"
INTEGRATION_ACCURACY = 1e-4


def _seeds(seed: int) -> dict:
    # Independent streams for the wind, the actuator noise and the sensor.
    values = np.random.SeedSequence(seed).generate_state(3)
    return dict(zip(("wind", "actuator_noise", "sensor"), (int(v) for v in values)))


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
        # Their motion over each tick (evaluate_mission reads the positions at
        # any instant off it, the switches inside a tick included).
        log = LogVectorOutput(source.GetOutputPort("motion"), builder)
        log.set_name("obstacle_log")
    return source, sensor, log


def _velocity_sensor_seed(seed: int) -> int:
    # A stream of its own, so the wind, noise, sensor and obstacle streams stay.
    return int(np.random.SeedSequence([int(seed), 22]).generate_state(1)[0])


def add_velocity_channel(builder, scenario: Scenario, seed: int, state, scheduler,
                         player, two_rate: bool):
    """Adds the ``VelocitySensor`` (``uncertainty.velocity_sensor``, every tick)
    fed by the vehicle's ``state`` port (eq. 2's 12-state) and feeding the scheduler's ``velocity_measurement``,
    and with ``two_rate`` the ``VelocityFeedback`` after the player (its
    ``acceleration`` output then goes where the player's would). Returns ({name: the
    sensor, the feedback or None} by their ``MissionParts`` names, the port of the command
    before the actuator noise."""
    from drake_reach.velocity_feedback import VelocityFeedback
    from drake_reach.velocity_sensor import VelocitySensor

    sensor = builder.AddNamedSystem("velocity_sensor", VelocitySensor(
        shape=scenario.uncertainty.velocity_sensor, period=scenario.dt,
        seed=_velocity_sensor_seed(seed)))
    builder.Connect(state, sensor.GetInputPort("state"))
    builder.Connect(sensor.GetOutputPort("velocity_measurement"),
                    scheduler.GetInputPort("velocity_measurement"))
    feedback, planned = None, player.GetOutputPort("acceleration")
    if two_rate:
        feedback = builder.AddNamedSystem("velocity_feedback", VelocityFeedback(dt=scenario.dt))
        planned = feedback.GetOutputPort("acceleration")
        builder.Connect(player.GetOutputPort("acceleration"),
                        feedback.GetInputPort("acceleration"))
        builder.Connect(scheduler.GetOutputPort("plan"), feedback.GetInputPort("plan"))
        builder.Connect(sensor.GetOutputPort("velocity_measurement"),
                        feedback.GetInputPort("velocity_measurement"))
    return dict(velocity_sensor=sensor, velocity_feedback=feedback), planned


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
        quadrotor: the vehicle block whose ``state`` is the true eq. 2 state: the
            ``QuadrotorPlant`` (eq. 2), or the ``RotorPyVehicle`` (RotorPy's
            plant and flight controller in one); also ``plant``.
        wind: the wind System feeding the plant's ``wind`` port.
        actuator_noise: the ``BoundedNoiseSource`` added to the commands.
        acceleration_command: the ``Adder`` of player output and actuator noise.
        cascade: the ``PidCascade`` (Fig. 2); None for RotorPy, whose
            ``SE3Control`` is inside its block.
        player: the ``OpenLoopInputPlayer``.
        scheduler: the ``SelfTriggeredScheduler`` (Algorithm 1); its ``schedule``
            port is the schedule as a vector (``drake_reach.scheduler.SCHEDULE_*``).
        sensor: the ``EllipsoidalSensor``.
        state_log, player_log, command_log, saturation_log, wind_log:
            ``VectorLogSink``s of the plant state, the player's output (with
            two-rate sensing the command after the velocity feedback, before the
            actuator noise), the command, the rotor saturation and the wind (None
            when built with ``loggers=False``); ``evaluate_mission`` reads them.
        velocity_sensor, velocity_feedback: the ``VelocitySensor`` and (two-rate)
            the ``VelocityFeedback`` of a velocity channel, else None.
        obstacle_source, obstacle_sensor, obstacle_log: the
            ``MovingObstacleSource``, ``ObstacleSensor`` and the logger of the
            obstacles' true motion (its ``motion`` port, from which
            ``MovingObstacleSource.track`` gives the positions at any instant);
            None in a scenario without moving obstacles.
        vehicle: which vehicle flies (``VEHICLES``).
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
    vehicle: str = "quadrotor"
    velocity_sensor: object = None
    velocity_feedback: object = None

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
    """``wind``, a System with one 2-vector output and no inputs (else ValueError)."""
    from pydrake.systems.framework import System

    if not isinstance(wind, System):
        raise ValueError(f"wind must be a Drake System, got {type(wind).__name__}")
    if wind.num_output_ports() != 1 or wind.get_output_port(0).size() != 2:
        sizes = [wind.get_output_port(i).size() for i in range(wind.num_output_ports())]
        raise ValueError(f"wind must have one 2-vector output port, got output sizes {sizes}")
    if wind.num_input_ports() != 0:
        raise ValueError(f"wind must have no input ports, got {wind.num_input_ports()}")
    return wind


@dataclass(frozen=True, eq=False)
class VehicleBlocks:
    """What ``add_vehicle`` added: the blocks, and the ports the mission wires.

    Attributes:
        plant: the block whose ``state`` port is the true eq. 2 state.
        cascade: the ``PidCascade``, or None (RotorPy flies its own controller).
        wind: the wind System, wired to the plant.
        command: the input port of the commanded acceleration a_des (2).
        state: the output port of the true eq. 2 state (12).
        saturation: the output port of the rotor saturation (4).
    """

    plant: object
    cascade: object
    wind: object
    command: object
    state: object
    saturation: object


def _check_vehicle_name(vehicle):
    if vehicle not in VEHICLES:
        raise ValueError(f"vehicle must be one of {', '.join(VEHICLES)}; got {vehicle!r}")
    return vehicle


def add_vehicle(builder, scenario: Scenario, vehicle: str, wind, cascade_gains=None):
    """Adds the vehicle that flies the mission and its ``wind`` (a System not yet in
    ``builder``), wired to each other; returns their ``VehicleBlocks``.

    ``"quadrotor"``: the ``QuadrotorPlant`` of the scenario's ``[vehicle]`` and its
    ``PidCascade``, designed for the ``[model]``'s vehicle with ``cascade_gains``.
    ``"rotorpy"``: a ``RotorPyVehicle`` (RotorPy's Hummingbird, its SE3Control at
    ``rotorpy_vehicle.control_period_for(dt)``), holding the mission's altitude; the
    ``[vehicle]`` table then gives only the radius, and its other keys must be the
    preset's (RotorPy flies its own parameter file).
    """
    from drake_reach.cascade import PidCascade
    from drake_reach.quadrotor import QuadrotorParameters, QuadrotorPlant

    rotorpy = _check_vehicle_name(vehicle) == "rotorpy"
    if rotorpy:
        from drake_reach.rotorpy_vehicle import (RotorPyVehicle, check_rotorpy_scenario,
                                                 control_period_for)

        check_rotorpy_scenario(scenario)
        plant = builder.AddNamedSystem("quadrotor", RotorPyVehicle(
            altitude=scenario.mission.altitude, control_period=control_period_for(scenario.dt)))
    else:
        plant = builder.AddNamedSystem("quadrotor", QuadrotorPlant(
            QuadrotorParameters.from_vehicle(scenario.vehicle), drag=scenario.uncertainty.drag))
    # The wind between the plant and the cascade: the Diagram's blocks keep the
    # order they always had (quadrotor, wind, cascade, player, ...).
    wind = builder.AddSystem(wind)
    if not wind.get_name():
        wind.set_name("wind")
    builder.Connect(wind.get_output_port(0), plant.GetInputPort("wind"))
    if rotorpy:
        return VehicleBlocks(plant, None, wind, plant.GetInputPort("acceleration_command"),
                             plant.GetOutputPort("state"),
                             plant.GetOutputPort("rotor_saturation"))
    cascade = builder.AddNamedSystem("cascade", PidCascade(
        QuadrotorParameters.from_vehicle(scenario.model),
        altitude=scenario.mission.altitude, gains=cascade_gains))
    builder.Connect(cascade.GetOutputPort("rotor_speeds_squared"),
                    plant.GetInputPort("rotor_speeds_squared"))
    builder.Connect(plant.GetOutputPort("state"), cascade.GetInputPort("state"))
    return VehicleBlocks(plant, cascade, wind, cascade.GetInputPort("acceleration_command"),
                         plant.GetOutputPort("state"),
                         cascade.GetOutputPort("rotor_saturation"))


def _mission_settings(scenario, mode, settings, cascade_gains, tracking_gains):
    """The policy settings ``add_mission`` flies: ``settings`` or the scenario's for
    the cascade flown, with ``tracking_gains`` if given."""
    if settings is None:
        settings = policy_settings(scenario, mode, cascade_gains=cascade_gains)
    elif not isinstance(settings, PolicySettings) or settings.mode != mode:
        raise ValueError(f"settings must be PolicySettings for mode {mode!r}, got "
                         f"{settings!r}")
    if tracking_gains is not None:
        settings = replace_setting(settings, "planner.gains", tuple(tracking_gains))
    return settings


def add_mission(builder, scenario: Scenario | str, mode: str, *, seed: int = 0,
                wind=None, loggers: bool = True, settings: PolicySettings | None = None,
                cascade_gains=None, tracking_gains=None,
                vehicle: str = "quadrotor") -> MissionParts:
    """Adds the mission of Algorithm 1 to ``builder`` and wires it (Drake's
    ``AddToBuilder`` convention); returns the blocks by name.

    Adds the plant, the wind source, the cascade, the player, the scheduler, the
    sensor, the actuator noise and its adder, and (``loggers``) the loggers; all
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
        settings: the scheduler's ``settings.PolicySettings``, or None for
            ``settings.policy_settings(scenario, mode)``; pass a changed copy of
            those (``settings.replace_setting``) to fly the same mission with
            another scheduler (``analysis/ablation.py`` does). Its mode must be
            ``mode``.
        cascade_gains: the ``cascade.CascadeGains`` of the vehicle's cascade, or
            None for the scenario's (``vehicle.attitude_frequency``). The
            scheduler's lag model follows the cascade flown unless the scenario's
            ``[model]`` sets it (``settings.lag_model``).
        tracking_gains: (K_P, K_D) of the tracking law (the online simulation and
            the closed-loop baseline), or None for ``PlannerSettings``' default.
        vehicle: ``"quadrotor"`` (the project's plant and cascade) or
            ``"rotorpy"`` (RotorPy's Hummingbird, ``add_vehicle``; the extra
            ``pip install -e ".[rotorpy]"``). The scheduler flies the scenario's
            ``[model]`` either way: for RotorPy, give it the identified one
            (``vehicle_model.with_model``, docs/vehicle_rotorpy.md).

    The plant is the scenario's ``[vehicle]``, flown by a cascade designed for its
    ``[model]`` (``_cascade_gains_for``).
    """
    scenario = load_scenario(scenario)
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}; got {mode!r}")
    seeds = _mission_seeds(seed)
    built_in_wind, noise = disturbance_sources(scenario, seeds, scenario.dt)
    wind = built_in_wind if wind is None else _check_wind(wind)
    cascade_gains = _cascade_gains_for(scenario, _check_vehicle_name(vehicle), cascade_gains)
    settings = _mission_settings(scenario, mode, settings, cascade_gains, tracking_gains)

    blocks = add_vehicle(builder, scenario, vehicle, wind, cascade_gains)
    player, scheduler, sensor, actuator_noise, command = _add_scheduling(
        builder, scenario, settings, seeds, noise)
    _connect_loop(builder, blocks, (blocks.wind, actuator_noise), sensor, scheduler, player)
    channel, planned = {}, player.GetOutputPort("acceleration")
    if scheduler.policy.observes_velocity:
        channel, planned = add_velocity_channel(builder, scenario, seed, blocks.state, scheduler,
                                                player, settings.sensing.mode == "two-rate")
    builder.Connect(planned, command.get_input_port(0))
    builder.Connect(actuator_noise.get_output_port(), command.get_input_port(1))
    builder.Connect(command.get_output_port(), blocks.command)

    logs = _add_loggers(builder, blocks, planned, command) if loggers else {}
    if scenario.has_moving_obstacles:
        # Only then: a static mission's Diagram is the same as without this feature.
        (logs["obstacle_source"], logs["obstacle_sensor"],
         logs["obstacle_log"]) = add_moving_obstacles(builder, scenario, seed, blocks.plant,
                                                      scheduler, loggers)
    return MissionParts(
        scenario=scenario, mode=mode, seed=int(seed), quadrotor=blocks.plant,
        wind=blocks.wind, actuator_noise=actuator_noise, acceleration_command=command,
        cascade=blocks.cascade, player=player, scheduler=scheduler, sensor=sensor,
        vehicle=vehicle, **logs, **channel)


def _add_scheduling(builder, scenario: Scenario, settings, seeds: dict, noise):
    """Adds (player, scheduler, sensor, actuator noise, acceleration-command adder),
    not yet connected."""
    from pydrake.systems.primitives import Adder

    from drake_reach.player import OpenLoopInputPlayer
    from drake_reach.policy import make_policy
    from drake_reach.scheduler import SelfTriggeredScheduler
    from drake_reach.sensor import EllipsoidalSensor

    player = builder.AddNamedSystem("player", OpenLoopInputPlayer(dt=scenario.dt))
    # [faults] compute_overrun is the vehicle's computer running late, not
    # something the scheduler knows: it is injected into the clock it reads.
    policy = make_policy(settings, clock=ComputeClock(
        overrun=scenario.faults.compute_overrun))
    scheduler = builder.AddNamedSystem("scheduler", SelfTriggeredScheduler(policy=policy))
    sensor = builder.AddNamedSystem("sensor", EllipsoidalSensor(scenario.uncertainty.sensor,
                                                                seed=seeds["sensor"]))
    # Actuator noise is held for one controller step, like the commands.
    actuator_noise = builder.AddNamedSystem("actuator_noise", noise)
    command = builder.AddNamedSystem("acceleration_command", Adder(2, 2))
    return player, scheduler, sensor, actuator_noise, command


def _connect_loop(builder, blocks, sources, sensor, scheduler, player) -> None:
    """The vehicle's state to the sensor and to the sources that aim at it
    (worst-case disturbances aim at the nearest obstacle), the measurement to the
    scheduler, its plan to the player."""
    for source in sources:
        if source.num_input_ports():
            builder.Connect(blocks.state, source.get_input_port())
    builder.Connect(blocks.state, sensor.GetInputPort("state"))
    builder.Connect(sensor.GetOutputPort("measurement"),
                    scheduler.GetInputPort("measurement"))
    builder.Connect(scheduler.GetOutputPort("plan"), player.GetInputPort("plan"))


def _cascade_gains_for(scenario: Scenario, vehicle: str, cascade_gains):
    """The quadrotor cascade's ``CascadeGains`` (the scenario's by default); None
    for RotorPy, which flies its own controller.

    The cascade is designed for the vehicle the ``[model]`` describes (mass,
    inertia, thrust coefficient) at the ``[vehicle]``'s attitude frequency, as a
    flight controller is designed from nominal parameters: a ``[vehicle]``
    heavier or with more inertia than its ``[model]`` is flown by a cascade that
    does not know it."""
    from drake_reach.cascade import CascadeGains

    if vehicle == "rotorpy":
        if cascade_gains is not None:
            raise ValueError(f"cascade_gains is for the quadrotor's cascade; vehicle "
                             f"'rotorpy' flies RotorPy's SE3Control, got {cascade_gains!r}")
        return None
    if cascade_gains is None:
        return CascadeGains(attitude_frequency=scenario.vehicle.attitude_frequency)
    if not isinstance(cascade_gains, CascadeGains):
        raise ValueError(f"cascade_gains must be a CascadeGains, got {cascade_gains!r}")
    return cascade_gains


def _add_loggers(builder, blocks, planned, command) -> dict:
    """The loggers ``evaluate_mission`` reads, by their ``MissionParts`` names:
    logged at every integrator step (no extra periodic events; the steps include
    every controller tick, where the tube has its samples)."""
    from pydrake.systems.primitives import LogVectorOutput

    logs = {}
    for name, port in (("state_log", blocks.state), ("player_log", planned),
                       ("command_log", command.get_output_port()),
                       ("saturation_log", blocks.saturation),
                       # The true wind, for the realized eta_u (its drag term).
                       ("wind_log", blocks.wind.get_output_port(0))):
        logs[name] = LogVectorOutput(port, builder)
        logs[name].set_name(name)
    return logs


def build_mission_diagram(scenario: Scenario | str, mode: str, seed: int = 0, *,
                          wind=None, loggers: bool = True, settings=None,
                          vehicle: str = "quadrotor"):
    """Builds the mission Diagram of Algorithm 1 (``add_mission`` into a new builder).

    Args:
        scenario, mode, seed, wind, loggers, settings, vehicle: as for ``add_mission``.

    Returns:
        ``(diagram, parts)``: the Diagram (named ``mission_<scenario>_<mode>``)
        and its ``MissionParts``.
    """
    from pydrake.systems.framework import DiagramBuilder

    scenario = load_scenario(scenario)
    builder = DiagramBuilder()
    parts = add_mission(builder, scenario, mode, seed=seed, wind=wind, loggers=loggers,
                        settings=settings, vehicle=vehicle)
    diagram = builder.Build()
    diagram.set_name(f"mission_{scenario.name}_{mode}")
    return diagram, parts


def configure_simulator(simulator, parts: MissionParts) -> None:
    """Sets up ``simulator`` exactly as ``simulate`` does: ``INTEGRATION_SCHEME``
    (error-controlled RK5) at ``INTEGRATION_ACCURACY`` with steps of at most dt,
    and the plant at rest in hover at the scenario's start and altitude.

    Call it before ``simulator.Initialize()``; ``simulator`` must simulate the
    Diagram ``parts`` was added to (or one containing it).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig

    scenario = parts.scenario
    ApplySimulatorConfig(SimulatorConfig(
        integration_scheme=INTEGRATION_SCHEME, accuracy=INTEGRATION_ACCURACY,
        max_step_size=scenario.dt), simulator)
    context = simulator.get_mutable_context()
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
    times, states = _state_log(parts, context)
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
        obstacle_track = _obstacle_track(parts, context, times, states, winds)
    return evaluate_flight(
        parts.scenario, parts.mode, parts.seed, records, times, states,
        commands=command_log.data().T,
        player_times=player_log.sample_times(), player_commands=player_log.data().T,
        mission_time=context.get_time(), wall_time=wall_time,
        saturated_samples=int(np.sum(np.any(saturation != 0, axis=0))),
        schedule=parts.scheduler.check_schedule(scheduler_context),
        outcome=outcome, outcome_reason=reason, winds=winds,
        obstacle_track=obstacle_track)


def _state_log(parts: MissionParts, context) -> tuple[np.ndarray, np.ndarray]:
    """(times, states) of the state log, ending with the plant's state at the
    context's time (a mission that ends at its first check logs nothing)."""
    log = parts.state_log.FindLog(context)
    times, states = log.sample_times(), log.data().T
    now = context.get_time()
    if len(times) == 0 or times[-1] < now:
        state = parts.quadrotor.GetOutputPort("state").Eval(
            parts.quadrotor.GetMyContextFromRoot(context))
        times, states = np.append(times, now), np.vstack([states.reshape(-1, 12), state])
    return times, states


def _obstacle_track(parts: MissionParts, context, times, states, winds):
    """(times, positions (T, 2m)): the moving obstacles' true positions from the
    log of their motion, at the flight's evaluation points and the corners of
    their paths (``MovingObstacleSource.track``)."""
    from drake_reach.evaluation import evaluation_points

    log = parts.obstacle_log.FindLog(context)
    source = parts.obstacle_source
    _, corners = source.track(log.sample_times(), log.data().T, np.zeros(0))
    points = evaluation_points(times, states, parts.scenario.dt, extra_times=corners,
                               winds=winds)
    positions, _ = source.track(log.sample_times(), log.data().T, points.times)
    return points.times, positions.reshape(len(points.times), -1)


def _time_limit(records, scenario: Scenario, mode: str) -> float:
    first = records[0]
    if first.aborted:
        return 0.0      # the initial check aborted the mission before take-off
    if first.plan is not None and mode == "open-loop":
        return first.plan.times[-1]
    if first.plan is not None:
        arrival = first.plan.trajectory.end_time
    else:
        # Not one step of the first plan was certified: the check is retried
        # (the first plan's stop holds the vehicle); the route at full speed.
        mission = scenario.mission
        route = np.vstack([mission.start, mission.goals])
        arrival = float(np.sum(np.linalg.norm(np.diff(route, axis=0), axis=1))) / mission.max_speed
    # Replans can delay the arrival (a jerk-limited correction near a corner):
    # a generous limit, so that a mission that does not end is reported, not hung.
    return 5.0 * arrival + 4.0 * scenario.schedule.horizon


def simulate(scenario: Scenario | str, mode: str, seed: int = 0, *,
             settings: PolicySettings | None = None,
             vehicle: str = "quadrotor") -> MissionResult:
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
        vehicle: ``"quadrotor"`` or ``"rotorpy"`` (``add_mission``).
    """
    from pydrake.systems.analysis import Simulator

    diagram, parts = build_mission_diagram(scenario, mode, seed, settings=settings,
                                           vehicle=vehicle)
    simulator = Simulator(diagram)
    configure_simulator(simulator, parts)
    started = wall_clock.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    wall_time = wall_clock.perf_counter() - started
    return evaluate_mission(parts, simulator.get_context(), wall_time=wall_time)
