"""The ``drake-reach`` command line: simulate a scenario, draw its mission Diagram,
list the built-in scenarios.

    drake-reach simulate SCENARIO --mode MODE [--seed N] [--json FILE] [--plot FILE]
                         [--animate FILE.gif] [--meshcat]
    drake-reach replay SCENARIO --mode MODE [--seed N] --out FILE.html
    drake-reach graph SCENARIO --out FILE [--mode MODE] [--max-depth D] [--loggers]
    drake-reach scenarios
    drake-reach sweep SCENARIO --mode MODE[,MODE] --set KEY=V1,V2,... [--set ...] --seeds N
        --out FILE.csv [--plot FILE.png] [--workers K] [--executor E] [--scheduler ADDRESS]
    drake-reach montecarlo [SCENARIO] --runs N [--set KEY=VALUE ...] [--out FILE.csv] ...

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
import contextvars
import importlib
import json
import math
import os
import stat
import sys
import tempfile
from pathlib import Path

from drake_reach import cli_support

#: The mission modes (issue 5, section 3) and what each one does.
MODES = {
    "open-loop": "one initial check, no replanning (Table I, row 1)",
    "safety": "self-triggered, t_{s+1} = t_c or T (Fig. 5(b))",
    "safety-liveness": "self-triggered by eq. 6: min(t_c, t_d, T) (Fig. 5(c))",
    "periodic": "closed loop, checks at schedule.rate (Fig. 5(d))",
}

#: Keys every ``MissionResult.summary()`` has (the ``--json`` contract).
SUMMARY_KEYS = ("scenario", "mode", "seed", "checks", "check_times_s", "max_drift_m",
                "min_clearance_m", "collided", "liveness_violations", "tube_escapes",
                "forced_checks", "goal_reached", "mission_time_s", "compute_time_s",
                "liveness_violation_time_s", "outcome", "outcome_reason",
                "uncertified_time_s", "assumption_violations", "failed_checks")


PLOT_SUFFIXES = (".png", ".svg", ".pdf")

#: Exit status of ``simulate`` when the mission ended without reaching its goal
#: (outcome "aborted" or "time_limit") or hit an obstacle on the way; 2 is bad
#: input, 0 the goal reached without a collision.
MISSION_NOT_COMPLETED = 3

_PROGRAM = "drake-reach"


class UsageError(ValueError):
    """Bad command-line input: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    # argparse prints the whole usage block before its error; the contract is one
    # stderr line, with a pointer to --help instead.
    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _load_mission():
    """Imports ``drake_reach.mission`` (the systems framework) only when a command
    needs it, so ``scenarios`` and ``--help`` stay fast."""
    return importlib.import_module("drake_reach.mission")


#: The input files of the running command (``main`` sets them from SCENARIO): no
#: output may name one.
_INPUTS: contextvars.ContextVar[tuple] = contextvars.ContextVar("inputs", default=())

_KINDS = ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _not_regular(path: Path) -> str | None:
    """What ``path`` is when it exists and is not a regular file (its last
    component not followed), else None."""
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None     # a new path (its directory is checked on its own)
    if stat.S_ISREG(mode):
        return None
    return next((kind for test, kind in _KINDS if test(mode)), "not a regular file")


def _refuse_special(option: str, path: Path):
    """Outputs are new files moved into place (``os.replace``), which would put a
    regular file where a FIFO, a device or a directory was, or replace a symbolic
    link itself: refused. A link is not followed either (docs/scenarios.md)."""
    kind = _not_regular(path)
    if kind is None:
        return
    if kind == "a symbolic link":
        raise UsageError(f"{option} {str(path)!r} is a symbolic link (to {os.readlink(path)!r}): "
                         "outputs replace regular files only; name the target itself")
    raise UsageError(f"{option} {str(path)!r} is {kind}, not a regular file: outputs are "
                     "written to a new file and moved into place, which would replace it")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def _check_output(option: str, path: Path, suffixes=None):
    """Fails before any work if ``path`` cannot be written, so a long simulation
    does not end in an error, or if writing it would replace something other than
    a regular file, or an input of the command."""
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise UsageError(f"{option} must end in {', '.join(suffixes)}, got {str(path)!r}")
    _refuse_special(option, path)
    directory = path.parent
    if not directory.is_dir():
        raise UsageError(f"{option}: directory {str(directory)!r} does not exist")
    if not os.access(directory, os.W_OK):
        raise UsageError(f"{option}: directory {str(directory)!r} is not writable")
    for source in _INPUTS.get():
        if _same_file(path, source):
            raise UsageError(f"{option} {str(path)!r} is the scenario file the command reads")


class _StagedOutputs:
    """Output files written to temporaries beside their targets (same suffix, so
    writers that go by extension still work) and moved into place with
    ``os.replace`` only if the whole command succeeds, and only over regular
    files or new paths (checked again just before, for every target, so that
    nothing is replaced if one has become a FIFO or a link meanwhile)."""

    def __init__(self):
        self._pending: list[tuple[Path, Path]] = []

    def path_for(self, target: Path) -> Path:
        descriptor, temporary = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.name}.", suffix=target.suffix)
        # mkstemp creates 0600 whatever the umask; the target should get what
        # open() would give it (0644 under the usual umask 022).
        os.fchmod(descriptor, 0o666 & ~_umask())
        os.close(descriptor)
        self._pending.append((Path(temporary), target))
        return Path(temporary)

    def __enter__(self):
        return self

    def __exit__(self, kind, error, trace):
        try:
            if kind is None:
                for _, target in self._pending:
                    _refuse_special("output", target)
                for temporary, target in self._pending:
                    os.replace(temporary, target)
        finally:
            for temporary, _ in self._pending:
                temporary.unlink(missing_ok=True)
        return False


def _umask() -> int:
    # The only portable way to read the umask is to set it.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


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
            ("failed checks", "failed_checks"), ("compute time (s)", "compute_time_s")]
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

    scenario = load_scenario(arguments.scenario)
    outputs = [(option, Path(path), suffixes) for option, path, suffixes in (
        ("--json", arguments.json, None), ("--plot", arguments.plot, PLOT_SUFFIXES),
        ("--animate", arguments.animate, (".gif",)))
        if path is not None]
    for option, path, suffixes in outputs:
        _check_output(option, path, suffixes)
    for i, (option, path, _) in enumerate(outputs):
        for other, other_path, _ in outputs[i + 1:]:
            if path.resolve() == other_path.resolve():
                raise UsageError(f"{option} and {other} name the same file")
    if arguments.meshcat:
        result = _simulate_in_meshcat(scenario, arguments)
    else:
        result = _load_mission().simulate(scenario, arguments.mode, arguments.seed)
    summary = _summary_of(result)
    with _StagedOutputs() as staged:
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
    print(format_summary(summary))
    for option, path, _ in outputs:
        print(f"wrote {path}")
    if summary.get("outcome", "goal") != "goal" or summary.get("collided"):
        # A result, not an error: the outputs are written; say why in one line.
        reason = " ".join(str(summary.get("outcome_reason", "")).split())
        print(f"{_PROGRAM}: mission {summary.get('outcome')}: {reason}", file=sys.stderr)
        return MISSION_NOT_COMPLETED
    return 0


def _simulate_in_meshcat(scenario, arguments):
    """Flies with a live Meshcat view (``drake_reach.add_meshcat``) at real time."""
    from pydrake.geometry import Meshcat, MeshcatParams

    from drake_reach import meshcat_view

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    print(f"meshcat: {meshcat.web_url()} (open it to watch; the flight runs at real time, "
          "and the page is served until the command ends)", flush=True)
    return meshcat_view.simulate_with_meshcat(scenario, arguments.mode, arguments.seed,
                                              meshcat)


def _replay(arguments) -> int:
    from drake_reach.scenario import load_scenario

    scenario = load_scenario(arguments.scenario)
    out = Path(arguments.out)
    _check_output("--out", out, (".html",))
    result = _load_mission().simulate(scenario, arguments.mode, arguments.seed)
    from drake_reach.replay import write_replay

    with _StagedOutputs() as staged:
        write_replay(result, staged.path_for(out))
    print(f"wrote {out} ({result.checks} checks; open it in a browser, no network needed)")
    return 0


def _graph(arguments) -> int:
    from drake_reach.rendering import FORMATS, render_diagram
    from drake_reach.scenario import load_scenario

    scenario = load_scenario(arguments.scenario)
    out = Path(arguments.out)
    _check_output("--out", out, tuple(FORMATS))
    if arguments.max_depth is not None and arguments.max_depth < 1:
        # Drake's depth 0 draws the whole Diagram as one empty box.
        raise UsageError(f"--max-depth must be >= 1 (1: the mission's blocks, 2: also "
                         f"inside the plant and the cascade), got {arguments.max_depth}")
    if FORMATS[out.suffix.lower()] is not None:
        from drake_reach.rendering import find_renderer

        find_renderer()  # before building anything: a missing renderer is one line
    diagram, _ = _load_mission().build_mission_diagram(
        scenario, arguments.mode, 0, loggers=arguments.loggers)
    with _StagedOutputs() as staged:
        render_diagram(diagram, staged.path_for(out), max_depth=arguments.max_depth)
    print(f"wrote {out}")
    return 0


def _scenarios(arguments) -> int:
    from drake_reach.scenario import builtin_scenarios, load_scenario

    names = builtin_scenarios()
    width = max(len(name) for name in names)
    for name in names:
        print(f"{name:<{width}}  {load_scenario(name).description}")
    return 0


def _integer_at_least(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
    return value


def _positive_integer(text: str) -> int:
    return _integer_at_least(text, 1)


def _seed(text: str) -> int:
    return _integer_at_least(text, 0)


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
    simulate.add_argument("--seed", type=_seed, default=0, metavar="N",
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
    replay.add_argument("--seed", type=_seed, default=0, metavar="N",
                        help="noise and wind seed (default: 0)")
    replay.add_argument("--out", required=True, metavar="FILE",
                        help="the HTML file to write (.html)")
    replay.set_defaults(run=_replay)

    graph = commands.add_parser(
        "graph", help="draw the mission Diagram",
        description="Write the mission Diagram of SCENARIO as DOT, or render it to SVG/PNG.",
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
    graph.set_defaults(run=_graph)

    scenarios = commands.add_parser(
        "scenarios", help="list the built-in scenarios",
        description="List the built-in scenarios with their descriptions.")
    scenarios.set_defaults(run=_scenarios)

    _add_batch_commands(commands, scenario_help, modes_text)
    return parser


# --- many flights: sweep and montecarlo (drake_reach.experiments) -----------------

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
        _check_output(option, path, suffixes)
    if len(outputs) == 2 and outputs[0][1].resolve() == outputs[1][1].resolve():
        raise UsageError("--out and --plot name the same file")
    return outputs


def _sweep(arguments) -> int:
    experiments = importlib.import_module("drake_reach.experiments")
    sweep_records = importlib.import_module("drake_reach.sweep_records")
    from drake_reach.scenario import load_scenario

    scenario = load_scenario(arguments.scenario)
    modes = _modes(arguments.mode)
    values = parse_sets(arguments.set, single=False)
    if not values:
        raise UsageError("sweep needs at least one --set KEY=V1,V2,...")
    cli_support.check_set_keys(scenario, values)
    _check_batch_outputs(arguments)
    # fly checks every job's overrides before the first flight (and before any
    # worker starts): a bad key or value is one ValueError line, exit 2.
    jobs = experiments.sweep_jobs(scenario, modes, values, arguments.seeds)
    records = _fly_batch(jobs, arguments, "sweep")
    with _StagedOutputs() as staged:
        sweep_records.write_csv(records, staged.path_for(Path(arguments.out)))
        if arguments.plot is not None:
            os.environ.setdefault("MPLBACKEND", "Agg")
            sweep_records.plot_sweep(records, staged.path_for(Path(arguments.plot)),
                                     key=next(iter(values)))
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

    scenario = load_scenario(arguments.scenario)
    modes = _modes(arguments.modes)
    overrides = parse_sets(arguments.set, single=True)
    cli_support.check_set_keys(scenario, overrides)
    _check_batch_outputs(arguments)
    jobs = experiments.monte_carlo_jobs(scenario, modes, arguments.runs,
                                        first_seed=arguments.first_seed, overrides=overrides)
    records = _fly_batch(jobs, arguments, "montecarlo")
    with _StagedOutputs() as staged:
        if arguments.out is not None:
            sweep_records.write_csv(records, staged.path_for(Path(arguments.out)))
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
    command.add_argument("--workers", type=_positive_integer, default=None, metavar="K",
                         help="processes to fly in (default: the local cores); with "
                              "--executor dask, the size of the LocalCluster")
    command.add_argument("--executor", choices=("inprocess", "processes", "dask"),
                         default=None, metavar="E",
                         help="inprocess, processes (default: a local pool) or dask "
                              "(pip install -e \".[dask]\")")
    command.add_argument("--scheduler", metavar="ADDRESS", default=None,
                         help="a running Dask scheduler, tcp://HOST:PORT (implies "
                              "--executor dask; default: a LocalCluster)")


def _add_batch_commands(commands, scenario_help: str, modes_text: str):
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
    sweep.add_argument("--seeds", type=_positive_integer, required=True, metavar="N",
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
    montecarlo.add_argument("--runs", type=_positive_integer, required=True, metavar="N",
                            help="runs per mode")
    montecarlo.add_argument("--modes", default="safety,safety-liveness", metavar="MODE[,MODE]",
                            help="comma-separated (default: safety,safety-liveness)")
    montecarlo.add_argument("--first-seed", type=_seed, default=1000, metavar="S",
                            help="the seed of the first run (default: 1000)")
    montecarlo.add_argument("--set", action="append", metavar="KEY=VALUE",
                            help="override a scenario value for every run (repeatable), "
                                 "e.g. --set faults.adversarial=true")
    montecarlo.add_argument("--out", metavar="FILE.csv", help="write one CSV row per flight")
    _add_batch_arguments(montecarlo)
    montecarlo.set_defaults(run=_montecarlo)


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
        inputs = _INPUTS.set(_input_files(arguments))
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
            _INPUTS.reset(inputs)


def _input_files(arguments) -> tuple:
    """The scenario file a command reads (none for a built-in name), as
    ``load_scenario`` tells them apart."""
    value = getattr(arguments, "scenario", None)
    if not isinstance(value, str):
        return ()
    from drake_reach.scenario import builtin_scenarios

    if value in builtin_scenarios() or not os.path.exists(value):
        return ()
    return (Path(value),)


if __name__ == "__main__":
    sys.exit(main())
