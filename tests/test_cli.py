"""The drake-reach command line: exit codes, one-line errors, no partial outputs,
the --json keys and the graph formats.

The success paths run against a fake ``drake_reach.mission`` (monkeypatched
``cli._load_mission``), so these tests check the CLI's plumbing only; the mission
engine's own end-to-end tests live with it.
"""

import json
import os
import shutil
import stat
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import numpy as np
import pytest

from drake_reach import cli, cli_batch

from helpers import MINIMAL

ALL_KEYS = set(cli.SUMMARY_KEYS)


class FakeResult:
    def __init__(self, scenario, mode, seed, fail_plot=False):
        self.scenario, self.mode, self.seed = scenario, mode, seed
        self.fail_plot = fail_plot
        self.plotted = []

    def summary(self):
        return dict.fromkeys(cli.SUMMARY_KEYS, 0) | {
            "scenario": self.scenario.name, "mode": self.mode, "seed": self.seed,
            "checks": 3, "check_times_s": np.array([0.0, 1.25, 2.5]),
            "max_drift_m": np.float64(0.0723), "min_clearance_m": float("inf"),
            "collided": np.bool_(False), "liveness_violations": 0,
            "tube_escapes": np.int64(0), "forced_checks": 0, "goal_reached": True,
            "mission_time_s": 12.5, "compute_time_s": 0.25, "extra_key": "kept",
            "outcome": "goal", "outcome_reason": "the final goal was confirmed",
            "uncertified_time_s": 0.0, "assumption_violations": 0, "failed_checks": 0,
            "liveness_violation_time_s": 0.0,
        }

    def plot(self, path):
        if self.fail_plot:
            raise ValueError("cannot plot this result")
        self.plotted.append(Path(path))
        Path(path).write_bytes(b"fake plot")


def small_diagram():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Gain

    builder = DiagramBuilder()
    source = builder.AddNamedSystem("wind_source", ConstantVectorSource([0.01, 0.01]))
    gain = builder.AddNamedSystem("drag_gain", Gain(0.1, 2))
    builder.Connect(source.get_output_port(), gain.get_input_port())
    return builder.Build()


@pytest.fixture
def fake_mission(monkeypatch):
    calls = types.SimpleNamespace(simulate=[], build=[], results=[], fail_plot=False)

    def simulate(scenario, mode, seed):
        calls.simulate.append((scenario.name, mode, seed))
        result = FakeResult(scenario, mode, seed, fail_plot=calls.fail_plot)
        calls.results.append(result)
        return result

    def build_mission_diagram(scenario, mode, seed, *, loggers=True):
        calls.build.append((scenario.name, mode, seed))
        calls.loggers = loggers
        return small_diagram(), {}

    module = types.SimpleNamespace(simulate=simulate, build_mission_diagram=build_mission_diagram)
    monkeypatch.setattr(cli, "_load_mission", lambda: module)
    return calls


def assert_one_line_error(capsys, *fragments):
    captured = capsys.readouterr()
    assert captured.err.startswith("drake-reach: error: "), captured.err
    assert captured.err.count("\n") == 1, captured.err
    assert "Traceback" not in captured.err
    for fragment in fragments:
        assert fragment in captured.err, captured.err
    return captured


def test_scenarios_lists_builtins_with_descriptions(capsys):
    assert cli.main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == ["crossing", "experiment", "line", "square"]
    assert "Sec. VI" in lines[3] and "Fig. 3" in lines[2] and "Sec. VII" in lines[1]
    assert "Beyond the paper" in lines[0]


@pytest.mark.parametrize("argv, usage", [
    (["--help"], "usage: drake-reach"),
    (["simulate", "--help"], "usage: drake-reach simulate"),
    (["graph", "--help"], "usage: drake-reach graph"),
    (["scenarios", "--help"], "usage: drake-reach scenarios"),
])
def test_help_of_each_command_exits_zero(capsys, argv, usage):
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith(usage)
    if argv[0] == "simulate":
        for mode in ("open-loop", "safety", "safety-liveness", "periodic"):
            assert mode in out


def test_simulate_prints_summary_and_writes_json(tmp_path, capsys, fake_mission):
    out = tmp_path / "square.json"
    assert cli.main(["simulate", "square", "--mode", "safety", "--seed", "7",
                     "--json", str(out)]) == 0
    assert fake_mission.simulate == [("square", "safety", 7)]
    summary = json.loads(out.read_text())
    assert ALL_KEYS <= set(summary)
    assert summary["extra_key"] == "kept"
    assert summary["check_times_s"] == [0.0, 1.25, 2.5]
    assert summary["min_clearance_m"] is None  # inf has no JSON spelling
    assert summary["collided"] is False and summary["tube_escapes"] == 0
    assert summary["max_drift_m"] == 0.0723
    text = capsys.readouterr().out
    assert text.splitlines()[0] == "square, mode safety, seed 7"
    assert "0.0723" in text and "goal reached" in text
    assert len(text.splitlines()) <= 24
    assert sorted(path.name for path in tmp_path.iterdir()) == ["square.json"]


def test_simulate_plot_goes_through_a_temporary_with_the_same_suffix(tmp_path, fake_mission):
    plot = tmp_path / "square.png"
    assert cli.main(["simulate", "square", "--mode", "periodic", "--plot", str(plot)]) == 0
    (temporary,) = fake_mission.results[0].plotted
    assert temporary.parent == tmp_path and temporary.suffix == ".png" and temporary != plot
    assert plot.read_bytes() == b"fake plot"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["square.png"]


def test_failed_plot_leaves_no_json_either(tmp_path, capsys, fake_mission):
    fake_mission.fail_plot = True
    assert cli.main(["simulate", "square", "--mode", "safety", "--json",
                     str(tmp_path / "s.json"), "--plot", str(tmp_path / "s.png")]) == 2
    assert_one_line_error(capsys, "cannot plot this result")
    assert list(tmp_path.iterdir()) == []


def test_library_value_error_exits_2(tmp_path, capsys, monkeypatch):
    def simulate(scenario, mode, seed):
        raise ValueError("seed must be\nsmall")  # collapsed to one line
    monkeypatch.setattr(cli, "_load_mission", lambda: types.SimpleNamespace(simulate=simulate))
    assert cli.main(["simulate", "line", "--mode", "safety",
                     "--json", str(tmp_path / "x.json")]) == 2
    assert_one_line_error(capsys, "seed must be small")
    assert list(tmp_path.iterdir()) == []


def test_unexpected_exception_keeps_its_traceback(monkeypatch):
    def simulate(scenario, mode, seed):
        raise ZeroDivisionError("a bug")
    monkeypatch.setattr(cli, "_load_mission", lambda: types.SimpleNamespace(simulate=simulate))
    with pytest.raises(ZeroDivisionError):
        cli.main(["simulate", "square", "--mode", "safety"])


def test_summary_missing_a_contract_key_is_a_bug(monkeypatch, fake_mission):
    monkeypatch.setattr(FakeResult, "summary", lambda self: {"scenario": "square"})
    with pytest.raises(RuntimeError, match="lacks mode, seed"):
        cli.main(["simulate", "square", "--mode", "safety"])


def test_graph_writes_dot_svg_and_png(tmp_path, capsys, fake_mission):
    for name in ("mission.dot", "mission.svg", "mission.png"):
        assert cli.main(["graph", "square", "--out", str(tmp_path / name),
                         "--mode", "open-loop", "--max-depth", "1"]) == 0
    assert fake_mission.build == [("square", "open-loop", 0)] * 3
    dot = (tmp_path / "mission.dot").read_text()
    assert dot.lstrip().startswith("digraph") and "wind_source" in dot and "drag_gain" in dot
    svg = (tmp_path / "mission.svg").read_text()
    assert "<svg" in svg and "wind_source" in svg
    assert (tmp_path / "mission.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(path.name for path in tmp_path.iterdir()) == [
        "mission.dot", "mission.png", "mission.svg"]
    assert capsys.readouterr().out.count("wrote ") == 3


def test_graph_default_mode_is_safety_liveness(tmp_path, fake_mission):
    assert cli.main(["graph", "line", "--out", str(tmp_path / "g.dot")]) == 0
    assert fake_mission.build == [("line", "safety-liveness", 0)]


# The minimal scenario with a sensor covariance that is neither 4x4 nor PSD.
BAD_TOML = MINIMAL.replace("sensor = 1e-4", "sensor = [[1.0, 0.0], [0.0, -1.0]]")


@pytest.mark.parametrize("make_argv, fragments", [
    (lambda d: ["simulate", "squares", "--mode", "safety", "--json", f"{d}/o.json"],
     ["unknown scenario 'squares'", "experiment, line, square"]),
    (lambda d: ["simulate", f"{d}/absent.toml", "--mode", "safety", "--json", f"{d}/o.json"],
     ["absent.toml does not exist"]),
    (lambda d: ["simulate", f"{d}/broken.toml", "--mode", "safety", "--json", f"{d}/o.json"],
     ["broken.toml: not valid TOML"]),
    (lambda d: ["simulate", f"{d}/bad.toml", "--mode", "safety", "--json", f"{d}/o.json"],
     ["bad.toml: uncertainty.sensor must be 4x4"]),
    (lambda d: ["simulate", "square", "--mode", "fast", "--json", f"{d}/o.json"],
     ["invalid choice: 'fast'"]),
    (lambda d: ["simulate", "square", "--json", f"{d}/o.json"], ["--mode"]),
    (lambda d: ["simulate", "square", "--mode", "safety", "--seed", "x"], ["--seed"]),
    (lambda d: ["simulate", "square", "--mode", "safety", "--seed", "-3"], [">= 0"]),
    (lambda d: ["simulate", "square", "--mode", "safety", "--json", f"{d}/no/o.json"],
     ["--json", "does not exist"]),
    (lambda d: ["simulate", "square", "--mode", "safety", "--json", f"{d}/file.txt/o.json"],
     ["--json", "does not exist"]),
    (lambda d: ["simulate", "square", "--mode", "safety", "--json", str(d)],
     ["is a directory"]),
    (lambda d: ["simulate", "square", "--mode", "safety", "--plot", f"{d}/p.jpg"],
     ["--plot must end in .png, .svg, .pdf"]),
    (lambda d: ["simulate", "square", "--mode", "safety", "--plot", f"{d}/p.png",
                "--json", f"{d}/p.png"], ["same file"]),
    (lambda d: ["graph", "square", "--out", f"{d}/g.pdf"], ["--out must end in .dot"]),
    (lambda d: ["graph", "square", "--out", f"{d}/no/g.svg"], ["--out", "does not exist"]),
    (lambda d: ["graph", "square"], ["--out"]),
    (lambda d: ["graph", "square", "--out", f"{d}/g.dot", "--max-depth", "-1"],
     ["--max-depth must be >= 1"]),
    (lambda d: ["graph", "square", "--out", f"{d}/g.dot", "--max-depth", "0"],
     ["--max-depth must be >= 1", "the mission's blocks"]),
    (lambda d: ["graph", "square", "--out", f"{d}/g.dot", "--mode", "closed"],
     ["invalid choice"]),
    (lambda d: ["fly", "square"], ["invalid choice: 'fly'"]),
    (lambda d: [], ["required"]),
])
def test_bad_input_exits_2_with_one_line_and_no_files(tmp_path, capsys, fake_mission,
                                                      make_argv, fragments):
    (tmp_path / "broken.toml").write_text("[mission\n")
    (tmp_path / "bad.toml").write_text(BAD_TOML)
    (tmp_path / "file.txt").write_text("")
    before = sorted(tmp_path.iterdir())
    assert cli.main(make_argv(tmp_path)) == 2
    captured = assert_one_line_error(capsys, *fragments)
    assert captured.out == ""
    assert sorted(tmp_path.iterdir()) == before
    # Bad input is caught before the (slow) mission is simulated or built.
    assert fake_mission.simulate == [] and fake_mission.build == []


def test_installed_console_script_reports_bad_scenario_path(tmp_path):
    script = shutil.which("drake-reach") or str(Path(sys.executable).parent / "drake-reach")
    completed = subprocess.run(
        [script, "simulate", str(tmp_path / "missing.toml"), "--mode", "safety",
         "--json", str(tmp_path / "out.json")],
        capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 2
    assert completed.stdout == ""
    assert completed.stderr == f"drake-reach: error: scenario file {tmp_path}/missing.toml does not exist\n"
    assert list(tmp_path.iterdir()) == []


# --- papercuts (issue 10) -----------------------------------------------------------


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_output_files_get_the_umask_permissions(tmp_path, fake_mission, umask, mode):
    old = os.umask(umask)
    try:
        assert cli.main(["simulate", "square", "--mode", "safety", "--json",
                         str(tmp_path / "s.json"), "--plot", str(tmp_path / "s.png")]) == 0
        assert cli.main(["graph", "square", "--out", str(tmp_path / "g.dot")]) == 0
    finally:
        os.umask(old)
    for name in ("s.json", "s.png", "g.dot"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode, name


@pytest.mark.slow
def test_a_closed_stdout_does_not_change_the_exit_status_or_stderr():
    # `drake-reach ... | head -3`: with the reader gone before the first byte
    # (the read end closed before the command starts) the command ends as it does
    # when everything is read: same status, same stderr, no "[Errno 32] Broken
    # pipe", no traceback. (Status 3: the open-loop line ends short of its goal.)
    for argv, expected in ((["scenarios"], 0), (["--help"], 0), (["--version"], 0),
                           (["simulate", "line", "--mode", "open-loop"], 3)):
        command = [sys.executable, "-m", "drake_reach.cli", *argv]
        read_end, write_end = os.pipe()
        os.close(read_end)
        closed = subprocess.run(command, stdout=write_end, stderr=subprocess.PIPE,
                                timeout=300)
        os.close(write_end)
        read = subprocess.run(command, capture_output=True, timeout=300)
        assert closed.returncode == read.returncode == expected, closed.stderr
        assert closed.stderr == read.stderr and b"Traceback" not in closed.stderr
        assert b"Broken pipe" not in closed.stderr


def test_summary_without_obstacles_prints_no_infinity():
    summary = FakeResult(types.SimpleNamespace(name="line"), "safety", 0).summary()
    for clearance in (float("inf"), None):
        summary["min_clearance_m"] = clearance
        text = cli.format_summary(summary)
        assert "inf" not in text and "none (no obstacles)" in text
    summary.update(liveness_violations=2, liveness_violation_time_s=0.35)
    assert "liveness violations    2 (0.35 s)" in cli.format_summary(summary)


def test_svg_without_a_renderer_is_one_line_naming_the_extra(tmp_path, capsys, monkeypatch,
                                                              fake_mission):
    from drake_reach import rendering

    monkeypatch.setattr(rendering.shutil, "which", lambda name: None)
    monkeypatch.setattr(rendering.sys, "executable", str(tmp_path / "bin" / "python"))
    assert cli.main(["graph", "square", "--out", str(tmp_path / "g.svg")]) == 2
    assert_one_line_error(capsys, "drake_reach[render]", "Graphviz's dot", ".dot")
    assert list(tmp_path.iterdir()) == [] and fake_mission.build == []
    # .dot needs no renderer.
    assert cli.main(["graph", "square", "--out", str(tmp_path / "g.dot")]) == 0
    assert (tmp_path / "g.dot").read_text().startswith("digraph")


def test_graph_draws_loggers_only_when_asked(tmp_path, fake_mission):
    assert cli.main(["graph", "square", "--out", str(tmp_path / "g.dot")]) == 0
    assert fake_mission.loggers is False
    assert cli.main(["graph", "square", "--out", str(tmp_path / "g.dot"), "--loggers"]) == 0
    assert fake_mission.loggers is True


def test_graphviz_pure_is_an_optional_extra_the_readme_installs():
    root = Path(__file__).resolve().parents[1]
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    assert not any(dep.startswith("graphviz") for dep in project["dependencies"])
    assert project["optional-dependencies"]["render"] == ["graphviz-pure"]
    readme = (root / "README.md").read_text()
    install = readme.split("<!-- ci:install -->")[1].split("```")[1]
    extras = install.split('".[')[1].split(']"')[0].split(",")
    assert "render" in extras and "test" in extras


# --- papercuts (issue 24) ------------------------------------------------------

def test_version_prints_the_package_version(capsys):
    import drake_reach

    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out == f"drake-reach {drake_reach.__version__}\n"


def test_graph_help_counts_the_loggers_the_diagram_has(capsys):
    from drake_reach.mission import build_mission_diagram

    def loggers(name):
        diagram, _ = build_mission_diagram(name, "safety-liveness", 0, loggers=True)
        return sum(type(system).__name__ == "VectorLogSink" for system in diagram.GetSystems())

    assert cli.main(["graph", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert (loggers("square"), loggers("crossing")) == (5, 6)
    assert "VectorLogSinks evaluate_mission reads (five; six with moving obstacles)" in text


def test_json_help_names_every_key_a_summary_writes(capsys):
    from drake_reach.mission import simulate

    from drake_reach.scenario import load_scenario

    always, sometimes = cli.cli_support.summary_keys()
    written = [set(simulate(name, "open-loop", 0).summary()) for name in ("line", "crossing")]
    # A velocity channel's counts (two_rate) come with the checks that use it.
    monitored = load_scenario("line").replace(uncertainty={"velocity_sensor": 1e-4})
    written.append(set(simulate(monitored, "safety", 0).summary()))
    moving = {"obstacle_set_escapes", "obstacle_bound_violations"}
    assert written[0] == set(always) and written[1] == set(always) | moving
    assert written[2] == set(always) | (set(sometimes) - moving)
    assert tuple(cli.SUMMARY_KEYS) == tuple(always)
    assert cli.main(["simulate", "--help"]) == 0
    text = "".join(capsys.readouterr().out.split())     # argparse wraps anywhere
    for key in (*always, *sometimes):
        assert key in text, key


def test_summary_prints_no_none_row():
    summary = FakeResult(types.SimpleNamespace(name="line"), "open-loop", 0).summary()
    summary["uncertified_time_s"] = None          # the open-loop mode has no tube
    text = cli.format_summary(summary)
    assert "None" not in text
    assert "uncertified time (s)   n/a (no tube)" in text


def test_simulate_says_what_it_wrote(tmp_path, capsys, fake_mission, monkeypatch):
    plotting = types.SimpleNamespace(
        animate_mission=lambda result, path: Path(path).write_bytes(b"GIF89a"))
    real_import = cli.importlib.import_module
    monkeypatch.setattr(cli.importlib, "import_module", lambda name: plotting
                        if name == "drake_reach.plotting" else real_import(name))
    paths = [tmp_path / name for name in ("s.json", "s.png", "s.gif")]
    assert cli.main(["simulate", "line", "--mode", "safety", "--json", str(paths[0]),
                     "--plot", str(paths[1]), "--animate", str(paths[2])]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-3:] == [f"wrote {path}" for path in paths]
    assert all(path.is_file() for path in paths)


def test_montecarlo_help_does_not_offer_lists_of_values(capsys):
    assert cli.main(["montecarlo", "--help"]) == 0
    montecarlo = " ".join(capsys.readouterr().out.split())
    assert cli.main(["sweep", "--help"]) == 0
    sweep = " ".join(capsys.readouterr().out.split())
    assert "sweeps two winds" in sweep and "sweeps two winds" not in montecarlo
    assert "One value per key" in montecarlo


@pytest.mark.parametrize("argv, hint", [
    (["simulate", "sqaure", "--mode", "safety"], "did you mean square?"),
    (["sweep", "square", "--mode", "safety-liveness", "--set", "schedule.deviaton=0.1,0.2",
      "--seeds", "1", "--out", "{d}/s.csv"], "did you mean schedule.deviation?"),
    (["montecarlo", "--runs", "1", "--set", "uncertainty.wnd=[0.02,0.02]"],
     "did you mean uncertainty.wind?"),
])
def test_misspelled_names_say_did_you_mean(tmp_path, capsys, fake_mission, argv, hint):
    assert cli.main([part.format(d=tmp_path) for part in argv]) == 2
    assert_one_line_error(capsys, hint)
    assert fake_mission.simulate == [] and list(tmp_path.iterdir()) == []


def test_readme_sweep_varies_lambda_d_only_in_a_mode_that_uses_it():
    import re
    import shlex

    from drake_reach.plotting import CORRIDOR_MODES

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = re.search(r"```sh\n(drake-reach sweep .*?)```", readme, flags=re.S)[1]
    arguments = cli.build_parser().parse_args(shlex.split(block.replace("\\\n", " "))[1:])
    keys = [option.partition("=")[0] for option in arguments.set]
    assert "schedule.deviation" in keys
    assert set(cli_batch._modes(arguments.mode)) <= set(CORRIDOR_MODES)
