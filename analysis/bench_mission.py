"""Benchmark of the mission Diagram (issues 5, 12, 23): each mode on ``square``
against plant + cascade alone, and where the wall time goes.

The mission integrates with ``mission.INTEGRATION_SCHEME`` (error-controlled RK5)
at ``INTEGRATION_ACCURACY`` (1e-4), steps of at most dt. Its baselines fly the
same commands through plant + cascade alone (``cascade_flight.fly_commands``:
C++ zero-order-hold commands, no wind, two logs at dt) with **two integrators**:
RK3 at accuracy 1e-4 (the mission's until issue 23, the baseline of the earlier
reports) and the mission's own. For each mode, ``repeats`` interleaved triples
(a warm mission flight of seed 1 + i % seeds, then both baselines flying that
flight's commands); every ratio is a median over the triples of the per-triple
ratio. The wall of a flight is ``Simulator.Initialize`` + ``AdvanceTo`` (building
the Diagram excluded); the checks' compute is the sum of its checks' wall times
(``CheckRecord.compute_time``: replans, tubes, decisions), reported on its own
line. A process's first flight (seed 0, cold caches: the tube configuration's
closed-form shapes, the planner's tables) is reported apart.

    python analysis/bench_mission.py [--seeds 5] [--repeats 9]

It then takes the wall time apart (``decomposition``): the mission Diagram built
up from plant + cascade one kind of block at a time, flying one flight's commands
with the mission's integrator, next to that flight with and without its checks'
compute.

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

from drake_reach.cascade_flight import fly_commands
from drake_reach.mission import INTEGRATION_ACCURACY, INTEGRATION_SCHEME, simulate
from drake_reach.scenario import load_scenario
from drake_reach.settings import MODES

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "bench_mission.md"

#: The baselines' integrators: (label, scheme, accuracy); every run has steps <= dt.
BASELINES = (("RK3 1e-4", "runge_kutta3", 1e-4),
             ("mission's", INTEGRATION_SCHEME, INTEGRATION_ACCURACY))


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


def flown_commands(result, until: float) -> np.ndarray:
    """(N, 2) the commands ``result``'s player held at its ticks k dt < ``until``."""
    dt = result.scenario.dt
    return np.array([result.player_commands[np.searchsorted(
        result.player_times, t, side="right") - 1] for t in np.arange(0.0, until, dt)])


def baseline_flight(commands, scenario, scheme: str, accuracy: float):
    """(wall s of ``AdvanceTo``, steps, derivative evaluations) of plant +
    cascade flying ``commands`` with ``scheme`` at ``accuracy`` (``fly_commands``)."""
    flight = fly_commands(commands, scenario.dt, drag=scenario.uncertainty.drag,
                          integrator=scheme, accuracy=accuracy, log_period=None)
    return flight.wall_time, flight.steps, flight.derivative_evaluations


def measure(seeds: int, repeats: int) -> list[dict]:
    """Per mode: the interleaved triples (module docstring) and their medians."""
    square = load_scenario("square")
    rows = []
    for mode in MODES:
        first = simulate(square, mode, 0)
        triples = []
        for i in range(repeats):
            result = simulate(square, mode, 1 + i % seeds)
            commands = flown_commands(result, result.mission_time - 0.5 * square.dt)
            # The baselines fly the flight's duration less the last partial tick.
            scale = result.mission_time / (len(commands) * square.dt)
            bases = [baseline_flight(commands, square, scheme, accuracy)
                     for _, scheme, accuracy in BASELINES]
            triples.append(dict(result=result, bases=[(wall * scale, steps, evaluations)
                                                      for wall, steps, evaluations in bases]))
        rows.append(summarize(mode, first, triples))
    return rows


def summarize(mode, first, triples) -> dict:
    """The medians of one mode's triples."""
    def median(values):
        return statistics.median(values)

    results = [t["result"] for t in triples]
    row = {"mode": mode, "first_rtf": first.real_time_factor, "first_wall": first.wall_time,
           "rtf": median(r.real_time_factor for r in results),
           "rtf_min": min(r.real_time_factor for r in results),
           "mission_time": median(r.mission_time for r in results),
           "wall": median(r.wall_time for r in results),
           "checks": median(r.checks for r in results),
           "compute": median(r.compute_time for r in results),
           "per_check": median(r.compute_time / r.checks for r in results),
           "work": integration_work(results[0]), "work_time": results[0].mission_time}
    for index, (label, _, _) in enumerate(BASELINES):
        walls = [t["bases"][index][0] for t in triples]
        row[label] = {
            "rtf": median(r.mission_time / w for r, w in zip(results, walls)),
            "mission": median(r.wall_time / w for r, w in zip(results, walls)),
            "without_checks": median((r.wall_time - r.compute_time) / w
                                     for r, w in zip(results, walls)),
            "checks": median(r.compute_time / w for r, w in zip(results, walls)),
            "work": triples[0]["bases"][index][1:],
            "work_time": results[0].mission_time}
    return row


#: The steps of ``decomposition``: the mission Diagram built up from plant + cascade
#: one kind of block at a time (each row adds to the one before it).
LADDER = (
    ("plant + cascade, C++ ZOH commands", "the baseline's Diagram (build_cascade_diagram: "
     "no wind, two logs at dt)"),
    ("+ wind and actuator-noise sources", "the mission's wind (constant on square: no "
     "events) and actuator-noise (a Python tick at dt) sources and the Adder"),
    ("+ the player instead of the C++ ZOH", "OpenLoopInputPlayer (a Python tick at dt) "
     "playing the same commands as one InputSegment"),
    ("+ the check trigger and the sensor", "a LeafSystem with the scheduler's periodic "
     "unrestricted update at dt that never finds a check due, and EllipsoidalSensor"),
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


def ladder_simulator(scenario, commands, seed: int, level: int, cpp_sources: bool = False,
                     scheme: str = INTEGRATION_SCHEME,
                     accuracy: float = INTEGRATION_ACCURACY):
    """``(simulator, plant)``: a Simulator of ``LADDER[level]``'s Diagram flying
    ``commands`` (N, 2) with the mission's sources for ``seed``, configured like
    the mission's (``scheme`` at ``accuracy``, steps <= dt). ``cpp_sources``: the
    sources' held values computed beforehand (``BoundedRandomSource.values``) and
    played by C++ TrajectorySource + ZeroOrderHold pairs instead, the same signal
    without the Python ticks."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (Adder, ConstantValueSource,
                                            ConstantVectorSource, LogVectorOutput,
                                            TrajectorySource, ZeroOrderHold)
    from pydrake.trajectories import PiecewisePolynomial

    from drake_reach.cascade import PidCascade
    from drake_reach.mission import _mission_seeds, disturbance_sources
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
    ApplySimulatorConfig(SimulatorConfig(integration_scheme=scheme, accuracy=accuracy,
                                         max_step_size=dt), simulator)
    context = simulator.get_mutable_context()
    hover = np.zeros(12)
    hover[:2] = scenario.mission.start
    hover[2] = scenario.mission.altitude
    plant.SetState(plant.GetMyContextFromRoot(context), hover)
    return simulator, plant


def decomposition(seed: int = 1, repeats: int = 9) -> dict:
    """Where the mission's wall time goes: the safety-liveness flight of ``seed``
    and the ``LADDER`` Diagrams (the mission's integrator; the first also with RK3
    at 1e-4, key "rk3") flying its commands with its seeds, for its mission time,
    interleaved ``repeats`` times (medians: the machine is shared). Each wall is
    ``Initialize`` + ``AdvanceTo``, as the mission's."""
    square = load_scenario("square")
    flight = simulate(square, "safety-liveness", seed)
    commands = flown_commands(flight, flight.mission_time - 0.5 * square.dt)
    duration = len(commands) * square.dt
    last = len(LADDER) - 1
    # The ladder's levels; "cpp": the last with C++ sources; "rk3": the first at RK3.
    walls = {level: [] for level in ("rk3", *range(len(LADDER)), "cpp")}
    work = {}
    missions = []
    for _ in range(repeats):
        for level in walls:
            extra = {"scheme": "runge_kutta3", "accuracy": 1e-4} if level == "rk3" else {}
            simulator, _ = ladder_simulator(
                square, commands, seed, {"cpp": last, "rk3": 0}.get(level, level),
                cpp_sources=level == "cpp", **extra)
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
    """The ``decomposition`` table and what it says of issue 23's goals."""
    base, rk3 = parts["walls"][0], parts["walls"]["rk3"]
    lines = [
        "## Where the wall time goes", "",
        f"The safety-liveness flight of seed {parts['seed']} ({parts['checks']} checks, "
        f"{parts['duration']:.2f} s), and the mission Diagram built up from plant + "
        "cascade one kind of block at a time, each flying that flight's commands with "
        f"its seeds for the same time, configured like the mission ({INTEGRATION_SCHEME}, "
        f"accuracy {INTEGRATION_ACCURACY:g}, steps <= dt). Medians of {parts['repeats']} "
        "interleaved runs of each; every row adds to the row above it; ratios to plant + "
        "cascade at the mission's integrator and (last column) at RK3 1e-4.", "",
        "| Diagram | what it adds | wall s | x plant + cascade | added | x plant + cascade "
        "at RK3 1e-4 | steps | derivative evaluations |",
        "|---|---|---|---|---|---|---|---|"]
    steps, evaluations = parts["work"]["rk3"]
    lines.append(f"| plant + cascade at RK3 1e-4 | the old baseline (the mission's "
                 f"integrator until issue 23) | {rk3:.3f} | {rk3 / base:.2f} | | 1.00 | "
                 f"{steps} | {evaluations} |")
    previous = base
    for level, (name, what) in enumerate(LADDER):
        wall = parts["walls"][level]
        steps, evaluations = parts["work"][level]
        lines.append(f"| {name} | {what} | {wall:.3f} | {wall / base:.2f} | "
                     f"{(wall - previous) / base:+.2f} | {wall / rk3:.2f} | {steps} | "
                     f"{evaluations} |")
        previous = wall
    mission, checks = parts["mission"], parts["mission_checks"]
    floor = parts["walls"][len(LADDER) - 1] / base
    cpp = parts["walls"]["cpp"]
    steps, evaluations = parts["work"]["cpp"]
    lines += [
        f"| (the row above with C++ sources) | the same wind and noise samples, computed "
        f"before the flight and played by TrajectorySource + ZeroOrderHold pairs | "
        f"{cpp:.3f} | {cpp / base:.2f} | {(cpp - previous) / base:+.2f} | {cpp / rk3:.2f} "
        f"| {steps} | {evaluations} |",
        f"| the mission, without its checks' compute | the scheduler's plan port and tick, "
        f"plans that change | {mission - checks:.3f} | {(mission - checks) / base:.2f} | "
        f"{(mission - checks - previous) / base:+.2f} | {(mission - checks) / rk3:.2f} | | |",
        f"| the mission | the checks' compute (replans, tubes, decisions) | "
        f"{mission:.3f} | {mission / base:.2f} | {checks / base:+.2f} | {mission / rk3:.2f} "
        "| | |", "",
        f"With checks that cost nothing the mission Diagram takes **{floor:.2f}x** the "
        "wall time of plant + cascade alone at its own integrator "
        f"(**{parts['walls'][len(LADDER) - 1] / rk3:.2f}x** plant + cascade at RK3 1e-4); "
        f"with its checks **{mission / base:.2f}x** and **{mission / rk3:.2f}x** "
        "(issue 23's goals: <= 2.0x and <= 1.3x)" + (
            ", so the checks' compute, not the Diagram, is above the goal"
            if mission / rk3 > 1.3 and (mission - checks) / rk3 <= 1.3 else "") + ".", ""]
    return lines


def markdown(rows, seeds, repeats, replans, load=None, parts=None) -> str:
    labels = [label for label, _, _ in BASELINES]
    lines = [
        "# Benchmark: the mission Diagram on `square`", "",
        f"Generated by `analysis/bench_mission.py --seeds {seeds} --repeats {repeats}`. "
        f"Machine: {platform.machine()}, Python {platform.python_version()}. The mission "
        f"integrates with {INTEGRATION_SCHEME} at accuracy {INTEGRATION_ACCURACY:g}, steps "
        "<= dt = 1/40 s. Baselines: plant + cascade alone flying each flight's commands "
        "(C++ zero-order hold, no wind) with **RK3 at accuracy 1e-4** (the mission's "
        "integrator until issue 23) and with **the mission's integrator**. Per mode, "
        f"{repeats} interleaved triples (a warm flight of seed 1 + i % {seeds}, then both "
        "baselines flying its commands); every value a median over the triples of the "
        "per-triple ratio. Real-time factor = mission time / wall time of "
        "`Simulator.Initialize` + `AdvanceTo`. The checks' compute is the sum of the "
        "flight's `CheckRecord.compute_time` (replans, tubes, decisions). The first "
        "flight of the process (seed 0 of the first mode, cold caches) is shown apart.", "",
        *([f"Load average (1 min) before -> after the run: {load[0]:.2f} -> {load[1]:.2f} "
           "on 2 cores shared with other engineers (2.0: both cores busy).", ""]
          if load is not None else []),
        "| mode | real-time factor | worst | mission time s | wall s | checks | check "
        "compute ms per check | first flight | "
        + " | ".join(f"x plant + cascade {label}: mission / without the checks' compute / "
                     "the checks' compute" for label in labels)
        + " | derivative evaluations per s, mission / baseline RK3 / baseline mission's |",
        "|---|---|---|---|---|---|---|---|" + "---|" * len(labels) + "---|"]
    for row in rows:
        mission_rate = row["work"][1] / row["work_time"]
        rates = [row[label]["work"][1] / row[label]["work_time"] for label in labels]
        ratios = " | ".join(
            f"**{row[label]['mission']:.2f}** / {row[label]['without_checks']:.2f} / "
            f"{row[label]['checks']:.2f}" for label in labels)
        lines.append(
            f"| {row['mode']} | {row['rtf']:.0f}x | {row['rtf_min']:.0f}x | "
            f"{row['mission_time']:.1f} | {row['wall']:.3f} | {row['checks']:.0f} | "
            f"{1e3 * row['per_check']:.2f} | {row['first_rtf']:.0f}x "
            f"({row['first_wall']:.2f} s) | {ratios} | {mission_rate:.0f} / "
            + " / ".join(f"{rate:.0f}" for rate in rates) + " |")
    target = next(r for r in rows if r["mode"] == "safety-liveness")
    rk3, own = target[labels[0]], target[labels[1]]
    lines += [
        "", f"Goals (issue 23), safety-liveness: the mission with its checks <= 1.3x plant "
        f"+ cascade at RK3 1e-4: **{rk3['mission']:.2f}x** ({rk3['without_checks']:.2f}x "
        f"without the checks' compute, which adds {rk3['checks']:.2f}x); <= 2.0x plant + "
        f"cascade at the mission's integrator: **{own['mission']:.2f}x** "
        f"({own['without_checks']:.2f}x without the checks). Real time: "
        f"**{target['rtf']:.0f}x** (issue 5's goal: >= 20x).", "",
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
    parser.add_argument("--repeats", type=int, default=9,
                        help="interleaved triples per mode, and runs of each Diagram "
                             "of the decomposition")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args(argv)
    load_before = os.getloadavg()[0]
    rows = measure(args.seeds, args.repeats)
    replans = replan_at_mission_settings()
    parts = decomposition(repeats=args.repeats)
    text = markdown(rows, args.seeds, args.repeats, replans,
                    (load_before, os.getloadavg()[0]), parts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
