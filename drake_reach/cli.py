"""The ``drake-reach`` command line: simulate a scenario, draw its mission Diagram,
list the built-in scenarios.

    drake-reach simulate SCENARIO --mode MODE [--seed N] [--json FILE] [--plot FILE]
                         [--animate FILE.gif] [--meshcat] [--vehicle V] [--model MODEL]
    drake-reach replay SCENARIO --mode MODE [--seed N] --out FILE.html [--vehicle V]
                       [--model MODEL]
    drake-reach identify LOG --out MODEL.toml [--margin M]
    drake-reach graph SCENARIO --out FILE [--mode MODE] [--max-depth D] [--loggers]
                      [--vehicle V] [--model MODEL]
    drake-reach scenarios
    drake-reach sweep SCENARIO --mode MODE[,MODE] --set KEY=V1,V2,... [--set ...] --seeds N
        --out FILE.csv [--plot FILE.png] [--workers K] [--executor E] [--scheduler ADDRESS]
        [--vehicle V] [--model MODEL]
    drake-reach montecarlo [SCENARIO] --runs N [--set KEY=VALUE ...] [--out FILE.csv] ...
        [--vehicle V] [--model MODEL]

The commands call the same public functions a script would (``load_scenario``,
``drake_reach.mission.simulate``, ``build_mission_diagram``, ``render_diagram``,
``drake_reach.experiments.fly``). The paper's Table I is a report, not a
command: ``python analysis/table1.py`` (the analysis/ scripts of the checkout).
Bad input (a bad scenario, mode or output path, or a ``ValueError`` from the
library) exits with status 2 and one ``drake-reach: error: ...`` line on stderr,
and leaves no output files: outputs are written to temporary files beside their
targets and moved into place only when all of them are complete (with the
permissions a plain ``open`` would give them, 0666 less the umask), and only over
regular files or new paths: an output that is a FIFO, a device, a directory or a
symbolic link (not followed: name its target), or the scenario file the command
reads, is refused with exit 2 and replaces nothing. Any other
exception is a bug and keeps its traceback. A reader that closes standard output
early (``drake-reach simulate ... | head -3``) does not change the outcome: the
rest of the output is discarded, the command finishes (its files are written)
and exits with the status it would have had, whenever the pipe closed.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
from pathlib import Path

from drake_reach import cli_support
from drake_reach.cli_batch import add_batch_commands
from drake_reach.cli_support import (MODES, PLOT_SUFFIXES, UsageError, positive_integer,  # noqa: F401
                                     seed_argument)
from drake_reach.outputs import INPUT_FILES, StagedOutputs, check_output
# The keys every ``MissionResult.summary()`` has (the ``--json`` contract).
from drake_reach.results import SUMMARY_KEYS


# Exit status of ``simulate`` when the mission did not complete as promised
# (``cli_support.mission_status``).
from drake_reach.cli_support import MISSION_NOT_COMPLETED  # noqa: E402,F401

_PROGRAM = "drake-reach"


class _Parser(argparse.ArgumentParser):
    # argparse prints the whole usage block before its error; the contract is one
    # stderr line, with a pointer to --help instead.
    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _load_mission():
    """Imports ``drake_reach.mission`` (the systems framework) only when a command
    needs it, so ``scenarios`` and ``--help`` stay fast."""
    return importlib.import_module("drake_reach.mission")


def _json_value(value):
    """JSON has no NaN or infinity (min_clearance_m is inf without obstacles):
    non-finite numbers are written as null; numpy values as plain numbers/lists."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, dict):
        return {str(key): _json_value(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _format(value) -> str:
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        shown = ", ".join(_format(item) for item in value[:6])
        return f"[{shown}{', ...' if len(value) > 6 else ''}] ({len(value)})"
    return str(value)


def format_summary(summary: dict) -> str:
    """The one-screen text of a ``MissionResult.summary()``."""
    lines = [f"{summary['scenario']}, mode {summary['mode']}, seed {summary['seed']}"]
    rows = [("outcome", "outcome"), ("goal reached", "goal_reached"),
            ("mission time (s)", "mission_time_s"),
            ("checks", "checks"), ("check times (s)", "check_times_s"),
            ("forced checks", "forced_checks"), ("max drift (m)", "max_drift_m"),
            ("liveness violations", "liveness_violations"),
            ("min clearance (m)", "min_clearance_m"), ("collided", "collided"),
            ("tube escapes", "tube_escapes"), ("uncertified time (s)", "uncertified_time_s"),
            ("assumption violations", "assumption_violations"),
            ("input bound violations", "input_bound_violations"),
            ("failed checks", "failed_checks"), ("compute time (s)", "compute_time_s")]
    if "input_violations" in summary:
        # The per-tick monitor's counts, in flight (a velocity channel).
        index = rows.index(("input bound violations", "input_bound_violations"))
        rows[index:index] = [("input violations", "input_violations"),
                             ("velocity violations", "velocity_violations")]
    if "obstacle_bound_violations" in summary:
        rows.insert(rows.index(("assumption violations", "assumption_violations")) + 1,
                    ("obstacle violations", "obstacle_bound_violations"))
    for label, key in rows:
        value = summary[key]
        if key == "min_clearance_m" and (value is None or not math.isfinite(value)):
            text = "none (no obstacles)"
        elif value is None:
            text = "n/a (no tube)" if key == "uncertified_time_s" else "n/a"
        elif key == "liveness_violations" and summary.get("liveness_violation_time_s"):
            text = f"{_format(value)} ({_format(summary['liveness_violation_time_s'])} s)"
        else:
            text = _format(value)
        lines.append(f"  {label:<23}{text}")
    return "\n".join(lines)


def _summary_of(result) -> dict:
    summary = dict(result.summary())
    missing = [key for key in SUMMARY_KEYS if key not in summary]
    if missing:
        # A broken contract in the library, not bad input: keep the traceback.
        raise RuntimeError(f"MissionResult.summary() lacks {', '.join(missing)}")
    return summary


def _plot(result, path: Path):
    os.environ.setdefault("MPLBACKEND", "Agg")
    if hasattr(result, "plot"):
        result.plot(path)
    else:
        importlib.import_module("drake_reach.plotting").plot_mission(result, path)


def _simulate(arguments) -> int:
    from drake_reach.scenario import load_scenario

    scenario, model = cli_support.vehicle_scenario(load_scenario(arguments.scenario),
                                                   arguments)
    outputs = [(option, Path(path), suffixes) for option, path, suffixes in (
        ("--json", arguments.json, None), ("--plot", arguments.plot, PLOT_SUFFIXES),
        ("--animate", arguments.animate, (".gif",)))
        if path is not None]
    for option, path, suffixes in outputs:
        check_output(option, path, suffixes)
    for i, (option, path, _) in enumerate(outputs):
        for other, other_path, _ in outputs[i + 1:]:
            if path.resolve() == other_path.resolve():
                raise UsageError(f"{option} and {other} name the same file")
    if arguments.meshcat:
        result = _simulate_in_meshcat(scenario, arguments)
    else:
        result = _load_mission().simulate(scenario, arguments.mode, arguments.seed,
                                          **_vehicle_keyword(arguments))
    summary = _summary_of(result)
    with StagedOutputs() as staged:
        if arguments.json is not None:
            staged.path_for(Path(arguments.json)).write_text(
                json.dumps(_json_value(summary), indent=2, allow_nan=False) + "\n",
                encoding="utf-8")
        if arguments.plot is not None:
            _plot(result, staged.path_for(Path(arguments.plot)))
        if arguments.animate is not None:
            os.environ.setdefault("MPLBACKEND", "Agg")
            importlib.import_module("drake_reach.plotting").animate_mission(
                result, staged.path_for(Path(arguments.animate)))
    if arguments.vehicle != "quadrotor" or model is not None:
        print(cli_support.vehicle_text(arguments.vehicle, model))
    print(format_summary(summary))
    for option, path, _ in outputs:
        print(f"wrote {path}")
    status, why = cli_support.mission_status(summary)
    if status:
        # A result, not an error: the outputs are written; say why in one line.
        print(f"{_PROGRAM}: {why}", file=sys.stderr)
    return status


def _vehicle_keyword(arguments) -> dict:
    # The default vehicle is left to the library's default.
    return {} if arguments.vehicle == "quadrotor" else {"vehicle": arguments.vehicle}


def _simulate_in_meshcat(scenario, arguments):
    """Flies with a live Meshcat view (``drake_reach.add_meshcat``) at real time."""
    from pydrake.geometry import Meshcat, MeshcatParams

    from drake_reach import meshcat_view

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    print(f"meshcat: {meshcat.web_url()} (open it to watch; the flight runs at real time, "
          "and the page is served until the command ends)", flush=True)
    return meshcat_view.simulate_with_meshcat(scenario, arguments.mode, arguments.seed,
                                              meshcat, **_vehicle_keyword(arguments))


def _replay(arguments) -> int:
    from drake_reach.scenario import load_scenario

    scenario, _ = cli_support.vehicle_scenario(load_scenario(arguments.scenario), arguments)
    out = Path(arguments.out)
    check_output("--out", out, (".html",))
    result = _load_mission().simulate(scenario, arguments.mode, arguments.seed,
                                      **_vehicle_keyword(arguments))
    from drake_reach.replay import write_replay

    with StagedOutputs() as staged:
        write_replay(result, staged.path_for(out))
    print(f"wrote {out} ({result.checks} checks; open it in a browser, no network needed)")
    return 0


def _graph(arguments) -> int:
    from drake_reach.rendering import FORMATS, render_diagram
    from drake_reach.scenario import load_scenario

    scenario, model = cli_support.vehicle_scenario(load_scenario(arguments.scenario), arguments)
    out = Path(arguments.out)
    check_output("--out", out, tuple(FORMATS))
    if arguments.max_depth is not None and arguments.max_depth < 1:
        # Drake's depth 0 draws the whole Diagram as one empty box.
        raise UsageError(f"--max-depth must be >= 1 (1: the mission's blocks, 2: also "
                         f"inside the plant and the cascade), got {arguments.max_depth}")
    if FORMATS[out.suffix.lower()] is not None:
        from drake_reach.rendering import find_renderer

        find_renderer()  # before building anything: a missing renderer is one line
    diagram, _ = _load_mission().build_mission_diagram(
        scenario, arguments.mode, 0, loggers=arguments.loggers, **_vehicle_keyword(arguments))
    with StagedOutputs() as staged:
        render_diagram(diagram, staged.path_for(out), max_depth=arguments.max_depth)
    if arguments.vehicle != "quadrotor" or model is not None:
        print(cli_support.vehicle_text(arguments.vehicle, model))
    print(f"wrote {out}")
    return 0


def _identify(arguments) -> int:
    from drake_reach.identification import identify_command

    out = Path(arguments.out)
    check_output("--out", out, (".toml",))
    with StagedOutputs() as staged:
        model = identify_command(arguments.log, staged.path_for(out), margin=arguments.margin,
                                 source=Path(arguments.log).name)
    drag = ", ".join(f"{value:.4g}" for value in model.velocity_drag)
    print(f"velocity drag [{drag}] 1/s; lag omega_n {model.attitude_frequency:.4g} rad/s, "
          f"zeta {model.lag_damping:.4g}, tau {1e3 * model.lag_delay:.3g} ms; residual max "
          f"{model.residual_max:.3g} m/s^2 (rms {model.residual_rms:.3g}), input_residual "
          f"{model.input_radius:.3g} m/s^2 (margin {model.margin:g})")
    print(f"wrote {out}")
    return 0


def _scenarios(arguments) -> int:
    from drake_reach.scenario import builtin_scenarios, load_scenario

    names = builtin_scenarios()
    width = max(len(name) for name in names)
    for name in names:
        print(f"{name:<{width}}  {load_scenario(name).description}")
    return 0


def _add_identify_command(commands) -> None:
    identify = commands.add_parser(
        "identify", help="fit a vehicle's model terms to a flight log",
        description=("Fit the velocity drag, the lag (omega_n, zeta, tau) and the residual "
                     "input error to an excitation flight's CSV log (columns t, u_x, u_y, "
                     "v_x, v_y; docs/identification.md) and write the model file a "
                     "scenario flies with (simulate --model MODEL.toml)."))
    identify.add_argument("log", metavar="LOG", help="the flight log (CSV)")
    identify.add_argument("--out", required=True, metavar="MODEL.toml",
                          help="the model file to write (.toml)")
    identify.add_argument("--margin", type=float, default=None, metavar="M",
                          help="factor >= 1 on the largest residual for input_residual "
                               "(default: 1.5)")
    identify.set_defaults(run=_identify)


def _add_graph_command(commands, scenario_help: str, modes_text: str) -> None:
    graph = commands.add_parser(
        "graph", help="draw the mission Diagram",
        description=("Write the mission Diagram of SCENARIO as DOT, or render it to SVG/PNG "
                     "(with --vehicle rotorpy, RotorPy's block in the place of the plant and "
                     "the cascade)."),
        epilog=modes_text, formatter_class=argparse.RawDescriptionHelpFormatter)
    graph.add_argument("scenario", metavar="SCENARIO", help=scenario_help)
    graph.add_argument("--out", required=True, metavar="FILE",
                       help="output file: .dot (always works), .svg or .png")
    graph.add_argument("--mode", default="safety-liveness", choices=tuple(MODES), metavar="MODE",
                       help="one of " + ", ".join(MODES) + " (default: safety-liveness)")
    graph.add_argument("--max-depth", type=int, default=None, metavar="D",
                       help="1: the mission's blocks, nested Diagrams (plant, cascade) "
                       "as one box each; 2: open those too (default: all)")
    graph.add_argument("--loggers", action="store_true",
                       help="also draw the VectorLogSinks evaluate_mission reads (five; "
                            "six with moving obstacles)")
    cli_support.add_vehicle_arguments(graph)
    graph.set_defaults(run=_graph)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``drake-reach`` (one subcommand per command)."""
    from drake_reach import __version__

    parser = _Parser(prog=_PROGRAM, description=(
        "Reachability-based self-triggered scheduling and replanning of UAV "
        "operations (a Drake Diagram)."))
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    scenario_help = "a built-in scenario name (see 'drake-reach scenarios') or a TOML file"
    modes_text = "modes:\n" + "\n".join(f"  {mode:<17}{text}" for mode, text in MODES.items())

    simulate = commands.add_parser(
        "simulate", help="fly a scenario and print a summary",
        description="Fly SCENARIO in one mode and print a one-screen summary.",
        epilog=modes_text, formatter_class=argparse.RawDescriptionHelpFormatter)
    simulate.add_argument("scenario", metavar="SCENARIO", help=scenario_help)
    simulate.add_argument("--mode", required=True, choices=tuple(MODES), metavar="MODE",
                          help=f"one of {', '.join(MODES)}")
    simulate.add_argument("--seed", type=seed_argument, default=0, metavar="N",
                          help="noise and wind seed (default: 0)")
    simulate.add_argument("--json", metavar="FILE",
                          help="write the summary as JSON (keys: " + cli_support.json_keys_text()
                          + "; non-finite numbers as null)")
    simulate.add_argument("--plot", metavar="FILE",
                          help="draw path, plan, obstacles, checks and tubes (.png, .svg, .pdf)")
    simulate.add_argument("--animate", metavar="FILE",
                          help="write a GIF: top view with the reach set in force and the "
                               "lambda_d corridor, and the schedule over time (.gif)")
    simulate.add_argument("--meshcat", action="store_true",
                          help="show the flight live in Drake's Meshcat (prints its "
                               "localhost URL; flies at real time)")
    cli_support.add_vehicle_arguments(simulate)
    simulate.set_defaults(run=_simulate)

    replay = commands.add_parser(
        "replay", help="write a 3-D replay of a flight (one HTML file)",
        description=("Fly SCENARIO in one mode and write a self-contained HTML page (Drake's "
                     "Meshcat) that replays it in 3-D: the vehicle, obstacles, plan, flown "
                     "path, checks and the reach set in force."),
        epilog=modes_text, formatter_class=argparse.RawDescriptionHelpFormatter)
    replay.add_argument("scenario", metavar="SCENARIO", help=scenario_help)
    replay.add_argument("--mode", required=True, choices=tuple(MODES), metavar="MODE",
                        help=f"one of {', '.join(MODES)}")
    replay.add_argument("--seed", type=seed_argument, default=0, metavar="N",
                        help="noise and wind seed (default: 0)")
    replay.add_argument("--out", required=True, metavar="FILE",
                        help="the HTML file to write (.html)")
    cli_support.add_vehicle_arguments(replay)
    replay.set_defaults(run=_replay)

    _add_graph_command(commands, scenario_help, modes_text)

    _add_identify_command(commands)

    scenarios = commands.add_parser(
        "scenarios", help="list the built-in scenarios",
        description="List the built-in scenarios with their descriptions.")
    scenarios.set_defaults(run=_scenarios)

    add_batch_commands(commands, scenario_help, modes_text)
    return parser


# --- many flights: sweep and montecarlo (drake_reach.experiments) -----------------


def main(argv: list[str] | None = None) -> int:
    """Runs ``drake-reach`` with ``argv`` (default: ``sys.argv[1:]``); returns the
    exit status: 0, 2 for bad input, 3 when ``simulate``'s mission ended without
    reaching its goal (its outputs are still written)."""
    parser = build_parser()
    inputs = None
    stdout = sys.stdout
    sys.stdout = cli_support.ClosedPipeTolerant(stdout)
    try:
        arguments = parser.parse_args(argv)
        inputs = INPUT_FILES.set(_input_files(arguments))
        status = arguments.run(arguments)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return status
    except SystemExit as exit_request:  # --help
        return exit_request.code if isinstance(exit_request.code, int) else 0
    except (ValueError, OSError) as error:
        # tomllib.TOMLDecodeError is a ValueError; load_scenario names the file.
        message = " ".join(str(error).split()) or type(error).__name__
        print(f"{_PROGRAM}: error: {message}", file=sys.stderr)
        return 2
    finally:
        sys.stdout = stdout
        if inputs is not None:
            INPUT_FILES.reset(inputs)


def _input_files(arguments) -> tuple:
    """The scenario file a command reads (none for a built-in name), as
    ``load_scenario`` tells them apart."""
    if isinstance(getattr(arguments, "log", None), str):
        return (Path(arguments.log),)
    value = getattr(arguments, "scenario", None)
    if not isinstance(value, str):
        return ()
    from drake_reach.scenario import builtin_scenarios

    if value in builtin_scenarios() or not os.path.exists(value):
        return ()
    return (Path(value),)


if __name__ == "__main__":
    sys.exit(main())
