"""``drake-reach sweep`` and ``drake-reach montecarlo``: many flights
(``drake_reach.experiments``) from the command line, on the vehicle and model of
``--vehicle`` and ``--model`` (as ``simulate``'s: every flight of a batch on one);
the CSV's ``vehicle`` column and the line above the printed table say which."""

from __future__ import annotations

import argparse
import importlib
import json
import os
from pathlib import Path

from drake_reach import cli_support
from drake_reach.cli_support import MODES, PLOT_SUFFIXES, UsageError, positive_integer, seed_argument
from drake_reach.outputs import StagedOutputs, check_output


#: How ``--set`` values are written (also in the commands' help).
SET_SYNTAX = (
    "KEY is a scenario key in the TOML's dotted form (schedule.deviation, "
    "uncertainty.wind, mission.max_speed, ...); each value is written as in the TOML "
    "file: 0.1, 200, true, \"measured\" (a bare word is a string), and a vector or "
    "matrix in brackets: [0.1, 0.0].")


#: The sweep's lists of values (montecarlo takes one value per key).
SWEEP_VALUES = ("Values are separated by commas outside brackets: "
                "--set uncertainty.wind=[0,0],[0.02,0.02] sweeps two winds.")


def parse_sets(options, *, single: bool) -> dict:
    """``--set KEY=V1,V2`` options -> {key: [values]} (or {key: value} when
    ``single``); the values are read by ``experiments.parse_values``."""
    values: dict = {}
    for option in options or ():
        key, equals, text = option.partition("=")
        key = key.strip()
        if not equals or not key:
            raise UsageError(f"--set needs KEY=VALUE, got {option!r}")
        if key in values:
            raise UsageError(f"--set {key} is given twice")
        items = importlib.import_module("drake_reach.experiments").parse_values(key, text)
        if single:
            if len(items) != 1:
                raise UsageError(f"--set {key}: one value per key here, got {len(items)} "
                                 "(drake-reach sweep flies lists of values)")
            values[key] = items[0]
        else:
            values[key] = items
    return values


def _modes(text: str) -> list[str]:
    modes = [mode.strip() for mode in text.split(",")]
    for mode in modes:
        if mode not in MODES:
            raise UsageError(f"--mode must be among {', '.join(MODES)}, got {mode!r}")
    if len(set(modes)) != len(modes):
        raise UsageError(f"--mode lists a mode twice: {text!r}")
    return modes


def _batch_executor(arguments):
    """(executor, scheduler) from --executor / --scheduler."""
    executor = arguments.executor
    if arguments.scheduler is not None:
        if executor not in (None, "dask"):
            raise UsageError(f"--scheduler needs --executor dask, got {executor}")
        executor = "dask"
    return executor or "processes", arguments.scheduler


def _fly_batch(jobs, arguments, label: str) -> list:
    experiments = importlib.import_module("drake_reach.experiments")
    executor, scheduler = _batch_executor(arguments)
    return experiments.fly(jobs, executor=executor, workers=arguments.workers,
                           scheduler=scheduler,
                           progress=experiments.ProgressBar(len(jobs), label))


def _check_batch_outputs(arguments) -> list:
    outputs = [(option, Path(path), suffixes) for option, path, suffixes in (
        ("--out", arguments.out, (".csv",)), ("--plot", getattr(arguments, "plot", None),
                                              PLOT_SUFFIXES))
        if path is not None]
    for option, path, suffixes in outputs:
        check_output(option, path, suffixes)
    if len(outputs) == 2 and outputs[0][1].resolve() == outputs[1][1].resolve():
        raise UsageError("--out and --plot name the same file")
    return outputs


def _sweep(arguments) -> int:
    experiments = importlib.import_module("drake_reach.experiments")
    sweep_records = importlib.import_module("drake_reach.sweep_records")
    from drake_reach.scenario import load_scenario

    scenario, model = cli_support.vehicle_scenario(load_scenario(arguments.scenario), arguments)
    modes = _modes(arguments.mode)
    values = parse_sets(arguments.set, single=False)
    if not values:
        raise UsageError("sweep needs at least one --set KEY=V1,V2,...")
    cli_support.check_set_keys(scenario, values)
    _check_batch_outputs(arguments)
    # fly checks every job's overrides before the first flight (and before any
    # worker starts): a bad key or value is one ValueError line, exit 2.
    jobs = experiments.sweep_jobs(scenario, modes, values, arguments.seeds,
                                  vehicle=arguments.vehicle)
    records = _fly_batch(jobs, arguments, "sweep")
    with StagedOutputs() as staged:
        sweep_records.write_csv(records, staged.path_for(Path(arguments.out)))
        if arguments.plot is not None:
            os.environ.setdefault("MPLBACKEND", "Agg")
            sweep_records.plot_sweep(records, staged.path_for(Path(arguments.plot)),
                                     key=next(iter(values)))
    print(cli_support.vehicle_text(arguments.vehicle, model))
    print(_sweep_table(records, list(values)))
    print(f"wrote {arguments.out}" + (f" and {arguments.plot}" if arguments.plot else ""))
    return 0


def _sweep_table(records, keys) -> str:
    from drake_reach.sweep_records import group_statistics

    columns = ("checks", "max_drift_m", "mission_time_s", "goal_reached")
    rows = group_statistics(records, ("mode", *keys), columns)
    header = ["mode", *keys, "flights", "checks", "max drift (m)", "mission time (s)",
              "goal reached"]
    lines = [" | ".join(header)]
    for row in rows:
        cells = [str(row["mode"]), *(json.dumps(row[key]) for key in keys),
                 f"{row['flights']}" + (f" ({row['failed']} failed)" if row["failed"] else ""),
                 f"{row['checks_mean']:.1f}", f"{row['max_drift_m_mean']:.3f}",
                 f"{row['mission_time_s_mean']:.1f}",
                 f"{round(row['goal_reached_mean'] * row['flights'])}/{row['flights']}"]
        lines.append(" | ".join(cells))
    return "\n".join(lines)


def _montecarlo(arguments) -> int:
    experiments = importlib.import_module("drake_reach.experiments")
    sweep_records = importlib.import_module("drake_reach.sweep_records")
    from drake_reach.scenario import load_scenario

    scenario, model = cli_support.vehicle_scenario(load_scenario(arguments.scenario), arguments)
    modes = _modes(arguments.modes)
    overrides = parse_sets(arguments.set, single=True)
    cli_support.check_set_keys(scenario, overrides)
    _check_batch_outputs(arguments)
    jobs = experiments.monte_carlo_jobs(scenario, modes, arguments.runs,
                                        first_seed=arguments.first_seed, overrides=overrides,
                                        vehicle=arguments.vehicle)
    records = _fly_batch(jobs, arguments, "montecarlo")
    with StagedOutputs() as staged:
        if arguments.out is not None:
            sweep_records.write_csv(records, staged.path_for(Path(arguments.out)))
    print(cli_support.vehicle_text(arguments.vehicle, model))
    print(_montecarlo_table(records, modes))
    if arguments.out is not None:
        print(f"wrote {arguments.out}")
    return 0


def _montecarlo_table(records, modes) -> str:
    """Per mode, the counts Lemma 1 says must be zero (liveness: in safety-liveness)."""
    lines = ["mode | flights | collisions | liveness violations | tube escapes (flights) "
             "| forced checks | goal reached | failed"]
    for mode in modes:
        mine = [r for r in records if r["mode"] == mode]
        flown = [r for r in mine if "error" not in r]

        def flights_with(key):
            return sum(1 for r in flown if r.get(key))

        lines.append(
            f"{mode} | {len(flown)} | {flights_with('collided')} "
            f"| {sum(1 for r in flown if (r.get('liveness_violations') or 0) > 0)} "
            f"| {sum(int(r.get('tube_escapes') or 0) for r in flown)} "
            f"({flights_with('tube_escapes')}) | {flights_with('forced_checks')} "
            f"| {flights_with('goal_reached')} | {len(mine) - len(flown)}")
    return "\n".join(lines)


def _add_batch_arguments(command):
    command.add_argument("--workers", type=positive_integer, default=None, metavar="K",
                         help="processes to fly in (default: the local cores); with "
                              "--executor dask, the size of the LocalCluster")
    command.add_argument("--executor", choices=("inprocess", "processes", "dask"),
                         default=None, metavar="E",
                         help="inprocess, processes (default: a local pool) or dask "
                              "(pip install -e \".[dask]\")")
    command.add_argument("--scheduler", metavar="ADDRESS", default=None,
                         help="a running Dask scheduler, tcp://HOST:PORT (implies "
                              "--executor dask; default: a LocalCluster)")
    cli_support.add_vehicle_arguments(command)


def add_batch_commands(commands, scenario_help: str, modes_text: str):
    import textwrap

    def paragraph(text):
        # RawDescriptionHelpFormatter (for the modes list) does not wrap.
        return textwrap.fill(text, 79)

    sweep = commands.add_parser(
        "sweep", help="fly a scenario over a grid of its values and seeds",
        description=paragraph(
            "Fly SCENARIO for every combination of the --set values (the cartesian "
            "product) times seeds 0..N-1, and write one CSV row per flight (the job, the "
            "swept values, every key of the flight's JSON summary and its diagnostics). "
            + SET_SYNTAX + " " + SWEEP_VALUES),
        epilog=modes_text, formatter_class=argparse.RawDescriptionHelpFormatter)
    sweep.add_argument("scenario", metavar="SCENARIO", help=scenario_help)
    sweep.add_argument("--mode", required=True, metavar="MODE[,MODE]",
                       help="one or more of " + ", ".join(MODES) + ", comma-separated")
    sweep.add_argument("--set", action="append", metavar="KEY=V1,V2,...",
                       help="a scenario key and its values (repeat for more keys)")
    sweep.add_argument("--seeds", type=positive_integer, required=True, metavar="N",
                       help="seeds 0..N-1 per combination")
    sweep.add_argument("--out", required=True, metavar="FILE.csv", help="the CSV to write")
    sweep.add_argument("--plot", metavar="FILE",
                       help="plot checks, max drift and mission time against the first "
                            "swept key, with the seed spread (.png, .svg, .pdf)")
    _add_batch_arguments(sweep)
    sweep.set_defaults(run=_sweep)

    montecarlo = commands.add_parser(
        "montecarlo", help="fly random-wind runs and count what Lemma 1 forbids",
        description=paragraph(
            "Fly RUNS random-wind runs of SCENARIO (default: square) in each mode: run i "
            "(seed FIRST_SEED + i) draws a mean wind uniformly in the scenario's declared "
            "wind bound and fills the rest of the bound with gusts "
            "(drake_reach.experiments.random_wind_overrides), with fresh sensor and "
            "actuator noise. Prints per mode the collisions, liveness violations, tube "
            "escapes and forced checks, and writes one CSV row per flight. --set applies "
            "before the random wind. " + SET_SYNTAX + " One value per key: --set "
            "uncertainty.wind=[0.02,0.02]."),
        epilog=modes_text, formatter_class=argparse.RawDescriptionHelpFormatter)
    montecarlo.add_argument("scenario", metavar="SCENARIO", nargs="?", default="square",
                            help=scenario_help + " (default: square)")
    montecarlo.add_argument("--runs", type=positive_integer, required=True, metavar="N",
                            help="runs per mode")
    montecarlo.add_argument("--modes", default="safety,safety-liveness", metavar="MODE[,MODE]",
                            help="comma-separated (default: safety,safety-liveness)")
    montecarlo.add_argument("--first-seed", type=seed_argument, default=1000, metavar="S",
                            help="the seed of the first run (default: 1000)")
    montecarlo.add_argument("--set", action="append", metavar="KEY=VALUE",
                            help="override a scenario value for every run (repeatable), "
                                 "e.g. --set faults.adversarial=true")
    montecarlo.add_argument("--out", metavar="FILE.csv", help="write one CSV row per flight")
    _add_batch_arguments(montecarlo)
    montecarlo.set_defaults(run=_montecarlo)
