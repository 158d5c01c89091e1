"""Benchmark of the mission Diagram (issue 5, section 8): the real-time factor of
each mode on ``square``.

For each mode, ``simulate`` flies the square over several seeds in one process.
The real-time factor is simulated mission time / wall time of ``Initialize`` +
``AdvanceTo`` (building the Diagram excluded). The first flight of a process also
computes the tube configuration's shapes (one MathematicalProgram SDP per step,
cached afterwards); it is reported separately, and the medians are over the warm
flights. The baseline in the same run is plant + cascade alone flying the same
duration of commands (``cascade.fly_commands``): what the vehicle costs without
the scheduler, the player's plans and the checks.

    python analysis/bench_mission.py [--seeds 5] [--repeats 7]

It then takes the wall time apart (``decomposition``): the mission Diagram built up
from plant + cascade one kind of block at a time, flying one flight's commands,
next to that flight with and without its checks' compute.

Writes analysis/results/bench_mission.md.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import platform
import statistics
import time

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from drake_reach.mission import simulate
from drake_reach.reach_tube import clear_cache
from drake_reach.scenario import load_scenario
from drake_reach.settings import MODES

# `python analysis/bench_mission.py` puts analysis/ on sys.path.
from drake_reach.cascade_flight import fly_commands

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "bench_mission.md"



def integration_work(result) -> tuple[int, int]:
    """(integrator steps, derivative evaluations) of ``result``'s flight, flown
    again (not timed) to read the integrator: ``simulate`` does not return it."""
    from pydrake.systems.analysis import Simulator

    from drake_reach.mission import build_mission_diagram, configure_simulator

    diagram, parts = build_mission_diagram(result.scenario, result.mode, result.seed)
    simulator = Simulator(diagram)
    configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(result.mission_time)
    integrator = simulator.get_integrator()
    return integrator.get_num_steps_taken(), integrator.get_num_derivative_evaluations()


def baseline_work(commands, dt, drag) -> tuple[int, int]:
    """(steps, derivative evaluations) of the baseline flight (``fly_commands``'s
    Diagram and integrator settings, not timed)."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

    from drake_reach.cascade_flight import build_cascade_diagram

    diagram, parts = build_cascade_diagram(commands, dt, drag=drag)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-4,
                                         max_step_size=dt), simulator)
    plant = parts["plant"]
    plant.SetState(plant.GetMyContextFromRoot(simulator.get_mutable_context()),
                   np.array([0.0, 0.0, 1.0] + [0.0] * 9))
    simulator.Initialize()
    simulator.AdvanceTo(len(commands) * dt)
    integrator = simulator.get_integrator()
    return integrator.get_num_steps_taken(), integrator.get_num_derivative_evaluations()


def flown_commands(result, until: float) -> np.ndarray:
    """(N, 2) the commands ``result``'s player held at its ticks k dt < ``until``."""
    dt = result.scenario.dt
    return np.array([result.player_commands[np.searchsorted(
        result.player_times, t, side="right") - 1] for t in np.arange(0.0, until, dt)])


def measure(seeds: int) -> list[dict]:
    square = load_scenario("square")
    rows = []
    clear_cache()
    for mode in MODES:
        flights = []
        for seed in range(seeds + 1):
            result = simulate(square, mode, seed)
            flights.append(result)
        first, warm = flights[0], flights[1:]
        # Baseline: plant + cascade only, flying the commands this mode really sent.
        commands = flown_commands(first, first.mission_time - square.dt)
        # The median of five runs: one run of 0.1-0.2 s is at the mercy of the
        # machine's load (single runs of the same Diagram varied by 1.5x).
        baseline_walls = []
        for _ in range(5):
            started = time.perf_counter()
            fly_commands(commands, square.dt, drag=square.uncertainty.drag,
                         log_period=None)
            baseline_walls.append(time.perf_counter() - started)
        baseline_wall = statistics.median(baseline_walls)
        rows.append({
            "mode": mode,
            "first_rtf": first.real_time_factor,
            "first_wall": first.wall_time,
            "rtf": statistics.median(r.real_time_factor for r in warm),
            "rtf_min": min(r.real_time_factor for r in warm),
            "mission_time": statistics.median(r.mission_time for r in warm),
            "wall": statistics.median(r.wall_time for r in warm),
            "checks": statistics.median(r.checks for r in warm),
            "compute": statistics.median(r.compute_time for r in warm),
            "baseline_rtf": len(commands) * square.dt / baseline_wall,
            # The wall time without the checks' own compute (replans, tubes,
            # decisions), against the baseline's: what the rest of the Diagram
            # (sources, player, witness, loggers, more integration) costs.
            "without_checks": statistics.median(
                (r.wall_time - r.compute_time) / r.mission_time for r in warm)
            * len(commands) * square.dt / baseline_wall,
            # The physics both integrate: the mission's derivative evaluations
            # (seed 0) per simulated second against the baseline's.
            "work": integration_work(first),
            "baseline_work": baseline_work(commands, square.dt, square.uncertainty.drag),
            "work_time": first.mission_time,
            "baseline_time": len(commands) * square.dt,
        })
    return rows


#: The steps of ``decomposition``: the mission Diagram built up from plant + cascade
#: one kind of block at a time (each row adds to the one before it).
LADDER = (
    ("plant + cascade, C++ ZOH commands", "the baseline's Diagram (build_cascade_diagram: "
     "no wind, two logs at dt)"),
    ("+ wind and actuator-noise sources", "the mission's two BoundedRandomSource "
     "LeafSystems (Python ticks at dt) and the Adder"),
    ("+ the player instead of the C++ ZOH", "OpenLoopInputPlayer (a Python tick at dt) "
     "playing the same commands as one InputSegment"),
    ("+ the check trigger and the sensor", "a LeafSystem with the scheduler's periodic "
     "tick at dt that never finds a check due, and EllipsoidalSensor"),
    ("+ the five loggers", "the mission's per-step VectorLogSinks: the mission Diagram "
     "with checks that cost nothing"),
)


class IdleTrigger(LeafSystem):
    """The scheduler's check trigger without its checks: a periodic unrestricted
    update at dt, as ``SelfTriggeredScheduler``'s, that never finds the tick equal
    to the next check time and does nothing."""

    def __init__(self, dt: float):
        super().__init__()
        self._next = self.DeclareAbstractState(AbstractValue.Make(math.inf))
        self.DeclarePeriodicUnrestrictedUpdateEvent(dt, 0.0, self._on_tick)

    def _on_tick(self, context, state):
        if context.get_abstract_state(self._next).get_value() != context.get_time():
            return EventStatus.DidNothing()
        raise AssertionError("the idle trigger never fires")


def ladder_simulator(scenario, commands, seed: int, level: int, cpp_sources: bool = False):
    """``(simulator, plant)``: a Simulator of ``LADDER[level]``'s Diagram flying
    ``commands`` (N, 2) with the mission's sources for ``seed``, configured like
    the mission's. ``cpp_sources``: the sources' held values computed beforehand
    (``BoundedRandomSource.values``) and played by C++ TrajectorySource +
    ZeroOrderHold pairs instead, the same signal without the Python ticks."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (Adder, ConstantValueSource,
                                            ConstantVectorSource, LogVectorOutput,
                                            TrajectorySource, ZeroOrderHold)
    from pydrake.trajectories import PiecewisePolynomial

    from drake_reach.cascade import PidCascade
    from drake_reach.mission import (INTEGRATION_ACCURACY, _mission_seeds,
                                     disturbance_sources)
    from drake_reach.player import InputSegment, OpenLoopInputPlayer
    from drake_reach.quadrotor import QuadrotorParameters, QuadrotorPlant
    from drake_reach.sensor import EllipsoidalSensor

    dt = scenario.dt
    builder = DiagramBuilder()

    def held_samples(values):
        """values[k] held on [k dt, (k+1) dt) by C++ systems (build_cascade_diagram's
        pair: the source's breaks half a step before the samples)."""
        breaks = np.concatenate([[0.0], (np.arange(1, len(values)) - 0.5) * dt,
                                 [len(values) * dt]])
        source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            breaks, np.vstack([values, values[-1:]]).T)))
        hold = builder.AddSystem(ZeroOrderHold(dt, values.shape[1]))
        builder.Connect(source.get_output_port(), hold.get_input_port())
        return hold

    plant = builder.AddSystem(QuadrotorPlant(QuadrotorParameters.hummingbird(),
                                             drag=scenario.uncertainty.drag))
    cascade = PidCascade.AddToBuilder(builder=builder, plant=plant,
                                      altitude=scenario.mission.altitude)
    if level >= 2:
        player = builder.AddSystem(OpenLoopInputPlayer(dt=dt))
        plan = builder.AddSystem(ConstantValueSource(AbstractValue.Make(
            (InputSegment(0.0, dt, commands),))))
        builder.Connect(plan.get_output_port(), player.GetInputPort("plan"))
        held = player.GetOutputPort("acceleration")
    else:
        held = held_samples(np.vstack([commands, np.zeros((1, 2))])).get_output_port()
    if level >= 1:
        wind, noise = disturbance_sources(scenario, _mission_seeds(seed), dt)
        if cpp_sources:
            # The same held values, computed before the flight and played by C++.
            count = len(commands) + 1
            wind, noise = held_samples(wind.values(count)), held_samples(noise.values(count))
        else:
            builder.AddSystem(wind)
            builder.AddSystem(noise)
        command = builder.AddSystem(Adder(2, 2))
        builder.Connect(held, command.get_input_port(0))
        builder.Connect(noise.get_output_port(), command.get_input_port(1))
        held = command.get_output_port()
    else:
        wind = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.Connect(wind.get_output_port(0), plant.GetInputPort("wind"))
    builder.Connect(held, cascade.GetInputPort("acceleration_command"))
    # The baseline's two step logs (build_cascade_diagram's), in every row, so that
    # the first row is the baseline's Diagram.
    for port in (plant.GetOutputPort("state"), cascade.GetOutputPort("rotor_speeds_squared")):
        LogVectorOutput(port, builder, dt)
    if level >= 3:
        builder.AddSystem(IdleTrigger(dt))
        sensor = builder.AddSystem(EllipsoidalSensor(scenario.uncertainty.sensor, seed=1))
        builder.Connect(plant.GetOutputPort("state"), sensor.GetInputPort("state"))
    if level >= 4:
        for port in (plant.GetOutputPort("state"),
                     player.GetOutputPort("acceleration"), held,
                     cascade.GetOutputPort("rotor_saturation"), wind.get_output_port(0)):
            LogVectorOutput(port, builder)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3",
                                         accuracy=INTEGRATION_ACCURACY,
                                         max_step_size=dt), simulator)
    context = simulator.get_mutable_context()
    context.SetAccuracy(INTEGRATION_ACCURACY)
    hover = np.zeros(12)
    hover[:2] = scenario.mission.start
    hover[2] = scenario.mission.altitude
    plant.SetState(plant.GetMyContextFromRoot(context), hover)
    return simulator, plant


def decomposition(seed: int = 1, repeats: int = 7) -> dict:
    """Where the mission's wall time goes: the safety-liveness flight of ``seed``
    and the ``LADDER`` Diagrams flying its commands with its seeds, for its
    mission time, interleaved ``repeats`` times (medians: the machine is shared).
    Each wall is ``Initialize`` + ``AdvanceTo``, as the mission's."""
    square = load_scenario("square")
    flight = simulate(square, "safety-liveness", seed)
    commands = flown_commands(flight, flight.mission_time - 0.5 * square.dt)
    duration = len(commands) * square.dt
    last = len(LADDER) - 1
    # The keys: the ladder's levels, and "cpp" for the last one with C++ sources.
    walls = {level: [] for level in (*range(len(LADDER)), "cpp")}
    work = {}
    missions = []
    for _ in range(repeats):
        for level in walls:
            simulator, _ = ladder_simulator(square, commands, seed,
                                            last if level == "cpp" else level,
                                            cpp_sources=level == "cpp")
            started = time.perf_counter()
            simulator.Initialize()
            simulator.AdvanceTo(duration)
            walls[level].append(time.perf_counter() - started)
            integrator = simulator.get_integrator()
            work[level] = (integrator.get_num_steps_taken(),
                           integrator.get_num_derivative_evaluations())
        result = simulate(square, "safety-liveness", seed)
        missions.append((result.wall_time * duration / result.mission_time,
                         result.compute_time * duration / result.mission_time))
    return {"seed": seed, "repeats": repeats, "duration": duration,
            "walls": {level: statistics.median(w) for level, w in walls.items()},
            "work": work,
            "mission": statistics.median(m[0] for m in missions),
            "mission_checks": statistics.median(m[1] for m in missions),
            "checks": flight.checks}


def replan_at_mission_settings(runs: int = 60) -> dict:
    """Median of one ``replan`` (trajectory + 200-step inputs) at the mission's
    jerk limit, from hover and from a perturbed state continuing that plan, next
    to the planner's default jerk limit (the case of analysis/bench_replan.py)."""
    from drake_reach.cascade import CascadeGains
    from drake_reach.settings import jerk_limit
    from drake_reach.online_simulation import replan

    square = load_scenario("square")
    m = square.mission
    common = dict(obstacles=square.obstacles, horizon_steps=square.schedule.reach_sets,
                  dt=square.dt, max_speed=m.max_speed, clearance=m.clearance,
                  vehicle_radius=square.vehicle.radius, drag=square.uncertainty.drag)
    limit = jerk_limit(square, CascadeGains().attitude_frequency)
    start = np.array([*m.start, 0.0, 0.0])
    result = {"jerk_limit": limit}
    for label, limits in (("mission", {"jerk_limit": limit}), ("default", {})):
        first = replan(start, m.goals, start_time=0.0, start_acceleration=np.zeros(2),
                       **common, **limits)
        perturbed = first.states[120] + np.array([0.014, -0.014, 0.01, 0.01])
        seam = first.input_at(first.times[120] - square.dt)
        for case, call in (
                ("from hover", lambda: replan(start, m.goals, start_time=0.0,
                                              start_acceleration=np.zeros(2),
                                              **common, **limits)),
                ("perturbed, warm", lambda: replan(
                    perturbed, m.goals, start_time=first.times[120], previous=first,
                    start_acceleration=seam, **common, **limits)),
                ("perturbed, fresh", lambda: replan(
                    perturbed, m.goals, start_time=first.times[120],
                    start_acceleration=seam, **common, **limits))):
            times = []
            for _ in range(runs):
                started = time.perf_counter()
                call()
                times.append(time.perf_counter() - started)
            result[(label, case)] = statistics.median(times)
    return result


def decomposition_markdown(parts) -> list[str]:
    """The ``decomposition`` table and what it implies for issue 12's goals."""
    base = parts["walls"][0]
    lines = [
        "## Where the wall time goes", "",
        f"The safety-liveness flight of seed {parts['seed']} ({parts['checks']} checks, "
        f"{parts['duration']:.2f} s), and the mission Diagram built up from plant + "
        "cascade one kind of block at a time, each flying that flight's commands with "
        "its seeds for the same time, configured like the mission (RK3, accuracy 1e-4, "
        f"steps <= dt). Medians of {parts['repeats']} interleaved runs of each; every "
        "row adds to the row above it.", "",
        "| Diagram | what it adds | wall s | x plant + cascade | added | steps | "
        "derivative evaluations |",
        "|---|---|---|---|---|---|---|"]
    previous = base
    for level, (name, what) in enumerate(LADDER):
        wall = parts["walls"][level]
        steps, evaluations = parts["work"][level]
        lines.append(f"| {name} | {what} | {wall:.3f} | {wall / base:.2f} | "
                     f"{(wall - previous) / base:+.2f} | {steps} | {evaluations} |")
        previous = wall
    mission, checks = parts["mission"], parts["mission_checks"]
    floor = parts["walls"][len(LADDER) - 1] / base
    cpp_floor = parts["walls"]["cpp"] / base
    steps, evaluations = parts["work"]["cpp"]
    lines += [
        f"| (the row above with C++ sources) | the same wind and noise samples, computed "
        f"before the flight and played by TrajectorySource + ZeroOrderHold pairs | "
        f"{parts['walls']['cpp']:.3f} | {cpp_floor:.2f} | {cpp_floor - floor:+.2f} | "
        f"{steps} | {evaluations} |",
        f"| the mission, without its checks' compute | the scheduler's plan port, "
        f"witness isolation at each check, plans that change | {mission - checks:.3f} | "
        f"{(mission - checks) / base:.2f} | {(mission - checks - previous) / base:+.2f} "
        "| | |",
        f"| the mission | the checks' compute (replans, tubes, decisions) | "
        f"{mission:.3f} | {mission / base:.2f} | {checks / base:+.2f} | | |", "",
        f"With checks that cost nothing the mission Diagram takes **{floor:.2f}x** the "
        "wall time of plant + cascade alone: the blocks the design card asks for (the "
        "wind source, the player, an event-driven scheduler, whose check at a computed "
        "time can only be a witness in pydrake, which Drake evaluates at both ends of "
        "every step) and the per-step logs `evaluate_mission` checks the tube against "
        "cost that much by their Python ticks, their witness calls and their dispatch "
        "alone, and by the physics the disturbances add (their steps take "
        f"{parts['work'][1][1] / parts['work'][0][1]:.2f}x the derivative evaluations); "
        "with the sources' samples played by C++ (which needs every sample "
        f"of a flight before it starts) {cpp_floor:.2f}x. " + (
            "Issue 12's goal of <= 1.6x lies below that floor, before any check "
            "computes anything" if min(floor, cpp_floor) > 1.6 else
            f"That leaves {1.6 - min(floor, cpp_floor):.2f}x for the checks under "
            "issue 12's goal "
            "of <= 1.6x") +
        "; and 100x real time would need plant + cascade alone "
        f"to run at >= {100 * min(floor, cpp_floor):.0f}x, where it runs at "
        f"{parts['duration'] / base:.0f}x here.", ""]
    return lines


def markdown(rows, seeds, replans, load=None, parts=None) -> str:
    lines = [
        "# Benchmark: the mission Diagram on `square`",
        "",
        f"Generated by `analysis/bench_mission.py --seeds {seeds}`. Machine: "
        f"{platform.machine()}, Python {platform.python_version()}. Real-time factor = "
        "mission time / wall time of `Simulator.Initialize` + `AdvanceTo` (RK3, "
        "accuracy 1e-4, max step dt = 1/40 s). Medians over seeds 1.."
        f"{seeds} of each mode (warm: the tube configuration cached). The modes run "
        "in the order of the table in one process, so the first safety flight (seed "
        "0) is the one that computes the configuration's SDP shapes, once; the other "
        "modes' first flights find them cached. Baseline: plant + cascade "
        "alone flying the same commands for the same time, measured in the same run "
        "(the median of 5 runs of its `AdvanceTo`). "
        "'Same without the checks' compute' subtracts each flight's check compute "
        "(replans, tubes, decisions) from its wall time before the ratio; the last "
        "column compares the physics both integrate: derivative evaluations per "
        "simulated second (the mission's seed-0 flight, flown again untimed, against "
        "the baseline's; the mission's actuator noise, wind and check-time witness "
        "isolation make its error-controlled steps shorter).",
        "",
        *([f"Load average (1 min) before -> after the run: {load[0]:.2f} -> {load[1]:.2f} "
           "on 2 cores shared with other engineers (2.0: both cores busy).", ""]
          if load is not None else []),
        "| mode | real-time factor (median) | worst | mission time s | wall s | checks | "
        "check compute s | seed 0 RTF | baseline RTF | "
        "mission / baseline wall | same without the checks' compute | "
        "derivative evaluations per s, mission / baseline |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        mission_rate = row["work"][1] / row["work_time"]
        baseline_rate = row["baseline_work"][1] / row["baseline_time"]
        lines.append(
            f"| {row['mode']} | {row['rtf']:.0f}x | {row['rtf_min']:.0f}x | "
            f"{row['mission_time']:.1f} | {row['wall']:.3f} | {row['checks']:.0f} | "
            f"{row['compute']:.3f} | {row['first_rtf']:.0f}x ({row['first_wall']:.2f} s) | "
            f"{row['baseline_rtf']:.0f}x | {row['baseline_rtf'] / row['rtf']:.2f} | "
            f"{row['without_checks']:.2f} | {mission_rate:.0f} / {baseline_rate:.0f} = "
            f"{mission_rate / baseline_rate:.2f} |")
    target = next(r for r in rows if r["mode"] == "safety-liveness")
    lines += ["", f"Target (issue 5): `square` in safety-liveness >= 20x real time: "
              f"**{target['rtf']:.0f}x** (warm median). Goals of issue 12: >= 100x "
              f"(**{target['rtf']:.0f}x**) and mission / baseline wall <= 1.6 "
              f"(**{target['baseline_rtf'] / target['rtf']:.2f}**; "
              f"{target['without_checks']:.2f} without the checks' compute; the "
              "baseline a median of 5 runs per mode)"
              + ("" if parts is None else
                 f"; the decomposition below (medians of {parts['repeats']} "
                 f"interleaved runs of one flight) measures "
                 f"**{parts['mission'] / parts['walls'][0]:.2f}**, and "
                 f"{parts['walls'][len(LADDER) - 1] / parts['walls'][0]:.2f} with "
                 "checks that cost nothing")
              + ". "
              "A process's first tube pays "
              f"{next(r for r in rows if r['mode'] == 'safety')['first_wall']:.2f} s "
              "(its tube shapes, cached for the rest of the process).", "",
              "## One replan at the mission's settings", "",
              f"The mission plans with jerk limit {replans['jerk_limit']:.3f} m/s^3 "
              "(`settings.jerk_limit`: the cascade's lag allowance's jerk), and at every "
              "check it walks the fallback ladder (planning.FALLBACK_LADDER: continuing "
              "the plan in force and afresh, and at twice the limit when those arrive "
              "late) and flies the earliest arrival. Median of 60 calls of `replan` "
              "(trajectory + 200-step inputs) on `square`, with the planner's default "
              "jerk limit beside it:", "",
              "| case | mission jerk limit (ms) | default jerk limit (ms) |",
              "|---|---|---|"]
    for case in ("from hover", "perturbed, warm", "perturbed, fresh"):
        lines.append(f"| {case} | {1e3 * replans[('mission', case)]:.2f} | "
                     f"{1e3 * replans[('default', case)]:.2f} |")
    lines.append("")
    if parts is not None:
        lines += decomposition_markdown(parts)
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=7,
                        help="interleaved runs of each Diagram of the decomposition")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args(argv)
    load_before = os.getloadavg()[0]
    rows = measure(args.seeds)
    replans = replan_at_mission_settings()
    parts = decomposition(repeats=args.repeats)
    text = markdown(rows, args.seeds, replans, (load_before, os.getloadavg()[0]), parts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
