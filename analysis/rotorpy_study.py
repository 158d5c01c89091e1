"""RotorPy under the scheduler (issue 21): a vehicle the project did not write.

    python analysis/rotorpy_study.py [--seeds N] [--workers W]   (needs the rotorpy extra)

Flies ``square``, ``experiment`` and ``crossing`` in safety-liveness, seeds 0 to
N - 1 (default 20), each with a random wind inside the declared bound
(``experiments.random_wind_overrides``: a mean wind drawn in the bound, gusts
filling the rest), three ways on the same scenario and seed:

- **RotorPy, identified model**: ``add_mission(vehicle="rotorpy")`` with the built-in
  model file ``rotorpy_hummingbird`` (``analysis/identify_rotorpy.py``: velocity drag,
  the lag's omega_n / zeta / tau, the residual radius, the wind as a force);
- **Drake plant**: the project's quadrotor and cascade with the scenario's own model
  (``mission.simulate``), the reference the checks are compared with;
- **RotorPy, drag removed**: the identified model with ``velocity_drag`` left out (so
  the wind is read as eq. 3's drift: the force reading needs a drag), written to
  ``analysis/results/rotorpy_model_no_drag.toml``: a mismatch in TOML.

Each RotorPy flight also logs the true RotorPy state at its controller period
(``rotorpy_vehicle.control_period_for(dt)``: 1/320 s on square, 0.1/32 s on the
others) and counts tube escapes on that log (``evaluation.tube_escapes``: the whole
state at the tube's samples, the position against the between-sample set at every
other controller tick), beside the mission's own count. The exit status is the one
``drake-reach simulate`` would give (``cli_support.mission_status``).

Writes ``analysis/results/rotorpy.md`` and ``rotorpy_flights.csv`` (one row per flight).
The flights run in a pool of spawned processes; run it under ``nice``. (Not named
``rotorpy.py``: with analysis/ on ``sys.path``, as scripts and tests/test_analysis.py
put it, that file would shadow the ``rotorpy`` package itself.)
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import multiprocessing
import pathlib
import time

import numpy as np

# analysis/_report.py: `python analysis/<script>.py` puts analysis/ on sys.path.
from _report import write_report

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
SCENARIOS = ("square", "experiment", "crossing")
MODE = "safety-liveness"
MODEL = "rotorpy_hummingbird"
NO_DRAG = RESULTS / "rotorpy_model_no_drag.toml"
KINDS = ("rotorpy", "drake", "no_drag")
SUMMARY = ("outcome", "goal_reached", "checks", "tube_escapes", "tube_samples_checked",
           "collided", "uncertified_time_s", "assumption_violations",
           "input_bound_violations", "max_drift_m", "liveness_violations", "mission_time_s",
           "min_clearance_m")


def write_no_drag_model(path: pathlib.Path = NO_DRAG) -> pathlib.Path:
    """The built-in identified model without its drag (a mismatch written in TOML)."""
    from drake_reach.vehicle_model import read_model_file

    model = dict(read_model_file(MODEL)[0]["model"])
    del model["velocity_drag"]
    model["wind"] = "drift"
    lines = ["# analysis/rotorpy_study.py: the identified rotorpy_hummingbird model with its",
             "# velocity_drag removed (a mismatch); wind \"drift\" (\"force\" needs a drag).",
             "[model]"] + [f"{key} = {value!r}".replace("'", '"') for key, value in model.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def flown_scenario(name: str, seed: int):
    """``name`` with the seed's random wind inside its declared bound."""
    from drake_reach.experiments import apply_overrides, random_wind_overrides

    return apply_overrides(name, random_wind_overrides(name, seed))


def fly_rotorpy(scenario, seed: int, model) -> dict:
    """One RotorPy flight with ``model``; its summary plus the escapes counted on the
    true state logged at RotorPy's controller period."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from drake_reach.diagnostics import realized_input_noise
    from drake_reach.evaluation import tube_escapes
    from drake_reach.mission import add_mission, configure_simulator, evaluate_mission
    from drake_reach.rotorpy_vehicle import control_period_for
    from drake_reach.vehicle_model import with_model

    builder = DiagramBuilder()
    parts = add_mission(builder, with_model(scenario, model), MODE, seed=seed,
                        vehicle="rotorpy")
    period = control_period_for(scenario.dt)
    dense = LogVectorOutput(parts.quadrotor.GetOutputPort("state"), builder, period)
    simulator = Simulator(builder.Build())
    configure_simulator(simulator, parts)
    started = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    wall = time.perf_counter() - started
    result = evaluate_mission(parts, simulator.get_context(), wall_time=wall)
    log = dense.FindLog(simulator.get_context())
    times, states = log.sample_times(), log.data().T
    escapes, checked = tube_escapes(result.records, times, states[:, [0, 1, 6, 7]])
    noise = realized_input_noise(result)
    return {**_summary(result), "dense_escapes": escapes, "dense_samples": checked,
            "dense_period": period, "dense_largest_gap": float(np.max(np.diff(times))),
            "input_noise_peak": noise["input_noise_peak"],
            "tube_input_radius": noise["largest_tube_input_radius"], "wall_s": wall}


def fly_drake(scenario, seed: int) -> dict:
    from drake_reach.mission import simulate

    result = simulate(scenario, MODE, seed)
    return {**_summary(result), "wall_s": result.wall_time}


def _summary(result) -> dict:
    from drake_reach.cli_support import mission_status

    summary = result.summary()
    row = {key: summary[key] for key in SUMMARY}
    row["check_times"] = " ".join(f"{t:g}" for t in summary["check_times_s"])
    row["exit_status"] = mission_status(summary)[0]
    return row


def fly_task(task) -> dict:
    kind, name, seed = task
    scenario = flown_scenario(name, seed)
    if kind == "drake":
        row = fly_drake(scenario, seed)
    else:
        row = fly_rotorpy(scenario, seed, MODEL if kind == "rotorpy" else str(NO_DRAG))
    return {"kind": kind, "scenario": name, "seed": seed, **row}


def fly_all(seeds: int, workers: int) -> list[dict]:
    write_no_drag_model()
    # The slow RotorPy flights first, so the pool ends on short ones.
    tasks = [(kind, name, seed) for kind in ("no_drag", "rotorpy", "drake")
             for name in SCENARIOS for seed in range(seeds)]
    context = multiprocessing.get_context("spawn")
    rows = []
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers,
                                                mp_context=context) as pool:
        for done, row in enumerate(pool.map(fly_task, tasks, chunksize=1), start=1):
            rows.append(row)
            if done % 10 == 0 or done == len(tasks):
                print(f"{done}/{len(tasks)} flights, load {_load():.1f}", flush=True)
    return rows


def _load() -> float:
    with open("/proc/loadavg") as stream:
        return float(stream.read().split()[0])


def _of(rows, kind, name=None):
    return [r for r in rows if r["kind"] == kind and (name is None or r["scenario"] == name)]


def _span(values, form="{:g}") -> str:
    values = list(values)
    if not values:
        return "-"
    low, high = min(values), max(values)
    return form.format(low) if low == high else f"{form.format(low)}-{form.format(high)}"


def _group_row(label, rows) -> str:
    flights = len(rows)
    dense = sum(r.get("dense_escapes", 0) for r in rows)
    dense_samples = sum(r.get("dense_samples", 0) for r in rows)
    at_rate = f"{dense} of {dense_samples}" if "dense_escapes" in rows[0] else "-"
    return (f"| {label} | {flights} | {sum(r['goal_reached'] for r in rows)} | "
            f"{sum(r['tube_escapes'] for r in rows)} of "
            f"{sum(r['tube_samples_checked'] for r in rows)} | {at_rate} | "
            f"{sum(r['collided'] for r in rows)} | "
            f"{sum(r['uncertified_time_s'] or 0.0 for r in rows):.3g} | "
            f"{_span(r['checks'] for r in rows)} | "
            f"{sum(r['assumption_violations'] for r in rows)} | "
            f"{sum(r['input_bound_violations'] or 0 for r in rows)} | "
            f"{_span((100 * r['max_drift_m'] for r in rows), '{:.1f}')} | "
            f"{sum(r['exit_status'] == 0 for r in rows)} |")


def report(rows, seeds: int, wall: float, loads) -> list[str]:
    header = ("| flights | n | goals | tube escapes (mission log) | escapes at RotorPy's "
              "rate | collisions | uncertified s | checks | assumption violations | "
              "input-bound violations | max drift, cm | exit 0 |")
    lines = [
        "# RotorPy under the scheduler (issue 21)",
        "",
        f"Generated by `analysis/rotorpy_study.py`: {', '.join(SCENARIOS)} in {MODE}, seeds "
        f"0-{seeds - 1}, each with a random wind inside the declared bound "
        "(`experiments.random_wind_overrides`). RotorPy flies RotorPy's Hummingbird "
        "(Multirotor + SE3Control, x-y feedback off) through `add_mission(vehicle="
        f"\"rotorpy\")` with the identified model file `{MODEL}` (drag as velocity "
        "damping, wind as a force, lag omega_n / zeta / tau, input_residual); the Drake "
        "plant is the project's quadrotor and cascade with the scenario's own model. "
        "Escapes at RotorPy's rate: the true RotorPy state logged at its controller "
        "period (1/320 s; 0.1/32 s at dt = 0.1 s) against the tube in force.",
        "",
        header, "|" + "---|" * 12,
    ]
    for name in SCENARIOS:
        for kind, label in (("rotorpy", "RotorPy"), ("drake", "Drake plant")):
            lines.append(_group_row(f"{name}, {label}", _of(rows, kind, name)))
    lines.append(_group_row("all, RotorPy", _of(rows, "rotorpy")))
    lines.append(_group_row("all, Drake plant", _of(rows, "drake")))
    lines += ["", "Checks, RotorPy minus the Drake plant on the same scenario and seed:", ""]
    for name in SCENARIOS:
        pairs = {(r["seed"]): r["checks"] for r in _of(rows, "drake", name)}
        differences = [r["checks"] - pairs[r["seed"]] for r in _of(rows, "rotorpy", name)]
        counts = {d: differences.count(d) for d in sorted(set(differences))}
        lines.append(f"- {name}: {', '.join(f'{d:+d}: {n}' for d, n in counts.items())} "
                     f"(max {max(differences):+d})")
    rotorpy = _of(rows, "rotorpy")
    lines += [
        "",
        "Realized eta_u on RotorPy (step means, with the predicted lag added back, "
        "`diagnostics.realized_input_noise`): peak "
        f"{_span((r['input_noise_peak'] for r in rotorpy), '{:.4f}')} m/s^2 against "
        f"the tubes' U radius {_span((r['tube_input_radius'] for r in rotorpy), '{:.3f}')}"
        " m/s^2.",
        "",
        "## The mismatch: the drag removed from the model",
        "",
        f"The same flights with `{NO_DRAG.name}` (the identified model without "
        "`velocity_drag`; the wind as eq. 3's drift).",
        "",
        header, "|" + "---|" * 12,
    ]
    for name in SCENARIOS:
        lines.append(_group_row(f"{name}, no drag", _of(rows, "no_drag", name)))
    mismatch = _of(rows, "no_drag")
    lines.append(_group_row("all, no drag", mismatch))
    broken = [r for r in mismatch if r["tube_escapes"] or r["dense_escapes"]]
    unflagged = [r for r in mismatch if not r["assumption_violations"]]
    lines += [
        "",
        f"- Flights with a broken promise (tube escapes): {len(broken)} of {len(mismatch)};"
        f" of those exiting 0: {sum(r['exit_status'] == 0 for r in broken)}.",
        f"- Flights flagged in flight (an assumption violation at a check): "
        f"{len(mismatch) - len(unflagged)} of {len(mismatch)}; not flagged in flight: "
        + (", ".join(f"{r['scenario']} seed {r['seed']} (escapes {r['tube_escapes']}, "
                     f"input-bound violations {r['input_bound_violations']})"
                     for r in unflagged) or "none") + ".",
        f"- Flights with input-bound violations in the log: "
        f"{sum(bool(r['input_bound_violations']) for r in mismatch)} of {len(mismatch)}.",
        "",
        "## Cost",
        "",
        f"{len(rows)} flights in {wall:.0f} s wall over the pool (load average "
        f"{loads[0]:.1f} at the start, {loads[1]:.1f} at the end, 2 cores, shared). Per "
        "flight, simulated seconds per wall second: RotorPy "
        f"{_span((r['mission_time_s'] / r['wall_s'] for r in rotorpy), '{:.2f}')}, "
        "Drake plant "
        f"{_span((r['mission_time_s'] / r['wall_s'] for r in _of(rows, 'drake')), '{:.1f}')}.",
    ]
    return lines


def write_csv(rows, path: pathlib.Path) -> None:
    keys = list(dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    arguments = parser.parse_args()
    loads = [_load()]
    started = time.perf_counter()
    rows = fly_all(arguments.seeds, arguments.workers)
    wall = time.perf_counter() - started
    loads.append(_load())
    write_csv(rows, RESULTS / "rotorpy_flights.csv")
    write_report(RESULTS / "rotorpy.md", report(rows, arguments.seeds, wall, loads))


if __name__ == "__main__":
    main()
