"""Which integrator the mission Diagram runs with (issue 23, item 2): accuracy
against a tight reference and cost, on the mission's own blocks.

A ``square`` safety-liveness flight (seed 1) gives the commands its player held;
plant + cascade + the mission's wind and actuator-noise sources (seed 1) + the
player playing those commands (``bench_mission.ladder_simulator``'s Diagram with
the sources and player, plus per-tick loggers of the state and the rotor speeds)
fly them with each candidate integrator, and with RK5 at accuracy 1e-10 (max step
dt) as the reference. Errors are the max over the ticks k dt of the position and
of e(t) = a_true - u - k d (the same u and d in every run, so e's error is the
delivered acceleration's, ``cascade_flight.thrust_acceleration``), and of the
evaluation points between the steps (``evaluation_points``) against the
reference logged at dt / 8. Walls are
medians of interleaved runs of ``Initialize`` + ``AdvanceTo``.

    python analysis/bench_integrator.py [--repeats 9]

Writes analysis/results/bench_integrator.md.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import statistics
import time

import numpy as np

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "bench_integrator.md"

#: (scheme, accuracy or None for fixed steps of dt); every run has max step dt.
CANDIDATES = (
    ("runge_kutta3", 1e-4), ("runge_kutta3", 1e-3), ("runge_kutta3", None),
    ("bogacki_shampine3", 1e-4), ("runge_kutta5", 1e-3), ("runge_kutta5", 1e-4),
    ("runge_kutta5", 1e-5), ("runge_kutta5", 1e-6), ("runge_kutta5", None),
    ("runge_kutta2", None))
REFERENCE = ("runge_kutta5", 1e-10)


def integrator_config(scheme: str, accuracy, dt: float):
    """The ``SimulatorConfig`` of a candidate: error-controlled at ``accuracy`` with
    steps of at most dt, or (``accuracy`` None) fixed steps of dt."""
    from pydrake.systems.analysis import SimulatorConfig

    if accuracy is None:
        return SimulatorConfig(integration_scheme=scheme, max_step_size=dt,
                               use_error_control=False)
    return SimulatorConfig(integration_scheme=scheme, accuracy=accuracy, max_step_size=dt)


def flight(scenario, commands, seed: int, config, dense: bool = False):
    """(simulator, loggers) of the mission's blocks flying ``commands``: per-tick
    logs of the state and the rotor speeds, a per-step log of the state (the
    mission's), and (``dense``, the reference) a log of the state at dt / 8."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, ConstantValueSource, LogVectorOutput

    from drake_reach.cascade import PidCascade
    from drake_reach.mission import _mission_seeds, disturbance_sources
    from drake_reach.player import InputSegment, OpenLoopInputPlayer
    from drake_reach.quadrotor import QuadrotorParameters, QuadrotorPlant

    dt = scenario.dt
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant(QuadrotorParameters.from_vehicle(
        scenario.vehicle), drag=scenario.uncertainty.drag))
    cascade = PidCascade.AddToBuilder(builder=builder, plant=plant,
                                      altitude=scenario.mission.altitude)
    player = builder.AddSystem(OpenLoopInputPlayer(dt=dt))
    plan = builder.AddSystem(ConstantValueSource(AbstractValue.Make(
        (InputSegment(0.0, dt, commands),))))
    builder.Connect(plan.get_output_port(), player.GetInputPort("plan"))
    wind, noise = disturbance_sources(scenario, _mission_seeds(seed), dt)
    builder.AddSystem(wind)
    builder.AddSystem(noise)
    command = builder.AddSystem(Adder(2, 2))
    builder.Connect(player.GetOutputPort("acceleration"), command.get_input_port(0))
    builder.Connect(noise.get_output_port(), command.get_input_port(1))
    builder.Connect(wind.get_output_port(0), plant.GetInputPort("wind"))
    builder.Connect(command.get_output_port(), cascade.GetInputPort("acceleration_command"))
    logs = [LogVectorOutput(port, builder, dt) for port in (
        plant.GetOutputPort("state"), cascade.GetOutputPort("rotor_speeds_squared"))]
    logs.append(LogVectorOutput(plant.GetOutputPort("state"), builder))
    logs.append(LogVectorOutput(wind.get_output_port(0), builder))
    if dense:
        logs.append(LogVectorOutput(plant.GetOutputPort("state"), builder, dt / 8.0))
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(config, simulator)
    hover = np.zeros(12)
    hover[:2] = scenario.mission.start
    hover[2] = scenario.mission.altitude
    plant.SetState(plant.GetMyContextFromRoot(simulator.get_mutable_context()), hover)
    return simulator, logs


def fly(scenario, commands, seed, config, duration, dense: bool = False):
    """(wall s, steps, derivative evaluations, tick states, tick accelerations,
    (step times, step states), (dense times, dense states) or None)."""
    from drake_reach.cascade_flight import thrust_acceleration
    from drake_reach.quadrotor import QuadrotorParameters

    simulator, logs = flight(scenario, commands, seed, config, dense)
    started = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - started
    integrator = simulator.get_integrator()
    context = simulator.get_context()
    found = [log.FindLog(context) for log in logs]
    states, rotors = (log.data().T for log in found[:2])
    accelerations = thrust_acceleration(states, rotors,
                                        QuadrotorParameters.from_vehicle(scenario.vehicle))
    steps = (found[2].sample_times(), found[2].data().T,
             (found[3].sample_times(), found[3].data().T))
    fine = (found[4].sample_times(), found[4].data().T) if dense else None
    return (wall, integrator.get_num_steps_taken(),
            integrator.get_num_derivative_evaluations(), states, accelerations, steps, fine)


def interpolation_error(steps, reference, dt: float) -> float:
    """Max position error of the evaluation points (``evaluation_points`` of the
    per-step log) against the reference's dense log, between the steps."""
    from drake_reach.evaluation_points import evaluation_points

    times, states, winds = steps
    points = evaluation_points(times, states, dt, winds=winds)
    inside = ~points.logged & (points.times <= reference[0][-1])
    truth = np.stack([np.interp(points.times[inside], reference[0], reference[1][:, i])
                      for i in range(2)], axis=1)
    return float(np.abs(points.planar[inside, :2] - truth).max())


def measure(repeats: int, seed: int = 1) -> dict:
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
    from bench_mission import flown_commands
    from drake_reach.mission import simulate
    from drake_reach.scenario import load_scenario

    square = load_scenario("square")
    mission = simulate(square, "safety-liveness", seed)
    commands = flown_commands(mission, mission.mission_time - 0.5 * square.dt)
    duration = len(commands) * square.dt
    reference = fly(square, commands, seed, integrator_config(*REFERENCE, square.dt),
                    duration, dense=True)
    walls = {candidate: [] for candidate in CANDIDATES}
    runs = {}
    for _ in range(repeats):
        for candidate in CANDIDATES:
            run = fly(square, commands, seed, integrator_config(*candidate, square.dt),
                      duration)
            walls[candidate].append(run[0])
            runs[candidate] = run
    rows = []
    for candidate in CANDIDATES:
        _, steps, evaluations, states, accelerations, logged, _ = runs[candidate]
        rows.append(dict(
            between=interpolation_error(logged, reference[6], square.dt),
            scheme=candidate[0], accuracy=candidate[1],
            wall=statistics.median(walls[candidate]), steps=steps,
            evaluations=evaluations,
            position=float(np.abs(states[:, :3] - reference[3][:, :3]).max()),
            velocity=float(np.abs(states[:, 6:9] - reference[3][:, 6:9]).max()),
            e=float(np.abs(accelerations - reference[4]).max())))
    return dict(rows=rows, seed=seed, duration=duration, ticks=len(commands),
                reference=reference[1:3], repeats=repeats)


def markdown(data, load) -> str:
    base = next(r for r in data["rows"]
                if (r["scheme"], r["accuracy"]) == ("runge_kutta3", 1e-4))
    lines = [
        "# Benchmark: the mission Diagram's integrator", "",
        f"Generated by `analysis/bench_integrator.py --repeats {data['repeats']}`. "
        f"Machine: {platform.machine()}, Python {platform.python_version()}; load "
        f"average (1 min) {load[0]:.2f} -> {load[1]:.2f} on 2 cores shared with other "
        f"jobs. The commands of `square` safety-liveness seed {data['seed']} "
        f"({data['ticks']} ticks, {data['duration']:.2f} s) flown by plant + cascade + "
        "the mission's wind and actuator-noise sources + the player (per-tick "
        "loggers); every run has steps of at most dt = 1/40 s. Reference: "
        f"{REFERENCE[0]} at accuracy {REFERENCE[1]:g} ({data['reference'][0]} steps, "
        f"{data['reference'][1]} derivative evaluations). Errors: max over the ticks. "
        f"Walls: medians of {data['repeats']} interleaved runs.", "",
        "| integrator | accuracy | wall s | x RK3 1e-4 | steps | derivative evaluations "
        "| position error m | velocity error m/s | e error m/s^2 | evaluation points' "
        "position error m |",
        "|---|---|---|---|---|---|---|---|---|---|"]
    for row in data["rows"]:
        accuracy = "fixed dt" if row["accuracy"] is None else f"{row['accuracy']:g}"
        lines.append(
            f"| {row['scheme']} | {accuracy} | {row['wall']:.3f} | "
            f"{row['wall'] / base['wall']:.2f} | {row['steps']} | {row['evaluations']} | "
            f"{row['position']:.1e} | {row['velocity']:.1e} | {row['e']:.1e} | "
            f"{row['between']:.1e} |")
    lines += [
        "", "The last column: the flight's evaluation points between the logged steps "
        "(`evaluation_points.evaluation_points`: cubic Hermite interpolation of the "
        "per-step log, 8 points per tick) against the reference logged at dt / 8 "
        "(linear interpolation of it where the times differ by round-off), the max "
        "over the flight.", ""]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args(argv)
    before = os.getloadavg()[0]
    data = measure(args.repeats)
    text = markdown(data, (before, os.getloadavg()[0]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
