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

    python analysis/bench_mission.py [--seeds 5]

Writes analysis/results/bench_mission.md.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import statistics
import time

import numpy as np

from drake_reach.mission import simulate
from drake_reach.reach_tube import clear_cache
from drake_reach.scenario import load_scenario
from drake_reach.scheduler import MODES

# `python analysis/bench_mission.py` puts analysis/ on sys.path.
from cascade_flight import fly_commands

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "bench_mission.md"

# The cold path is measured cold: no SDP shapes from an earlier process's disk cache.
os.environ["DRAKE_REACH_CACHE"] = ""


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

    from cascade_flight import build_cascade_diagram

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
        commands = np.array([first.player_commands[np.searchsorted(
            first.player_times, t, side="right") - 1] for t in
            np.arange(0.0, first.mission_time - square.dt, square.dt)])
        started = time.perf_counter()
        baseline = fly_commands(commands, square.dt, drag=square.uncertainty.drag,
                                log_period=None)
        baseline_wall = time.perf_counter() - started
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


def replan_at_mission_settings(runs: int = 60) -> dict:
    """Median of one ``replan`` (trajectory + 200-step inputs) at the mission's
    jerk limit, from hover and from a perturbed state continuing that plan, next
    to the planner's default jerk limit (the case of analysis/bench_replan.py)."""
    from drake_reach.cascade import CascadeGains
    from drake_reach.mission import jerk_limit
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


def markdown(rows, seeds, replans, load=None) -> str:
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
        "alone flying the same commands for the same time, measured in the same run. "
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
              f"{target['without_checks']:.2f} without the checks' compute). "
              "A process's first tube pays "
              f"{next(r for r in rows if r['mode'] == 'safety')['first_wall']:.2f} s "
              "(the SDP shapes, cached for the rest of the process; with the disk cache, "
              "`reach_tube.disk_cache_directory`, which this benchmark turns off, later "
              "processes load them instead).", "",
              "## One replan at the mission's settings", "",
              f"The mission plans with jerk limit {replans['jerk_limit']:.3f} m/s^3 "
              "(`mission.jerk_limit`: the cascade's lag allowance's jerk), and at every "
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
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args(argv)
    load_before = os.getloadavg()[0]
    rows = measure(args.seeds)
    replans = replan_at_mission_settings()
    text = markdown(rows, args.seeds, replans, (load_before, os.getloadavg()[0]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
