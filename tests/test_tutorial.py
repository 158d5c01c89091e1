"""diagrams/tutorial.py runs as a plain script, writes every figure that
docs/tutorial.md shows (to its own folder, not to tracked files), quotes only
numbers it prints, and uses only the package's public names; docs/tutorial.md is
its current rendering."""

import ast
import dataclasses
import importlib
import importlib.util
import inspect
import os
import pathlib
import re
import subprocess
import sys

import pytest

import drake_reach

ROOT = pathlib.Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "diagrams" / "tutorial.py"
MARKDOWN = ROOT / "docs" / "tutorial.md"


def _renderer():
    spec = importlib.util.spec_from_file_location("render_tutorial",
                                                  ROOT / "diagrams" / "render_tutorial.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _figures_named(markdown: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(tutorial/([^)]+)\)", markdown)


def _words(text: str) -> str:
    return " ".join(text.replace("\n# ", " ").split())


def _quotes(prose: str, *phrases: str) -> None:
    for phrase in phrases:
        assert " ".join(phrase.split()) in prose, f"the prose does not say {phrase!r}"


def _check_quotes(out: str, prose: str, readme: str) -> None:
    """Each number the prose (and README's "Learn it") quotes, against the run."""
    def found(pattern):
        match = re.search(pattern, out)
        assert match, f"the tutorial no longer prints {pattern!r}"
        return match.groups()

    periodic, periodic_time, checks, mission = found(
        r"periodic: (\d+) checks in ([\d.]+) s; self-triggered: (\d+) checks in ([\d.]+) s")
    _quotes(prose, f"need only about {checks} state checks",
            f"checking at 40 Hz makes {periodic}",
            f"acts on every one of its {periodic} measurements",
            f"The self-triggered flight checks {checks} times", f"A {mission} s mission",
            f"about {checks}, as flown", f"{periodic_time} s x 40 Hz = {periodic}",
            f"where the Diagram's flight took {checks}", f"the predicted one made {checks}",
            f"against {mission} s")
    plans, _, outcome, readings = found(
        r"event-triggered: (\d+) plans in ([\d.]+) s \((\w+)\), (\d+) sensor readings")
    assert outcome == "goal"
    _quotes(prose, f"makes only {plans} plans", f"all of its {readings} sensor readings")
    frequency, = found(r"the attitude loop's lag: LagModel\(frequency=([\d.]+),")
    _quotes(prose, f"omega_n = {float(frequency):g} rad/s")
    settle, _ = found(r"for about ([\d.]+) s; its peak is ([\d.]+)")
    _quotes(prose, f"within about {float(settle):.1f} s")
    position, speed, total, noise, kept = found(
        r"N_x: (\d+) cm, (\d+) cm/s; U's radius ([\d.]+) m/s\^2 = ([\d.]+) injected actuator "
        r"noise \+ ([\d.]+) kept")
    _quotes(prose, f"off by up to {position} cm and {speed} cm/s",
            f"radius {total} m/s^2, of which the simulation injects {noise}",
            f"{kept} is kept for the lag", f"the {kept} m/s^2 kept")
    rows = {name: found(r"(?m)^" + re.escape(name) + r": (\d+) checks, first at ([\d.]+) s, "
                        r"monitor: [\w ]+, alarms (\d+)(?: \(first at ([\d.]+) s\))?, tube "
                        r"escapes (\d+), excursions beyond lambda_d (\d+)")
            for name in ("position", "two-rate", "position, drag", "position + monitor, drag",
                         "two-rate, drag")}
    plain, two, blind, watched, closed = rows.values()
    _quotes(prose, f"two-rate sensing makes {two[0]} position checks where position sensing "
            f"makes {plain[0]}", f"(its first check is at {two[1]} s against {plain[1]} s)",
            f"before the first check at {blind[1]} s", f"({blind[4]} tube escapes",
            f"({blind[5]} excursion beyond", f"(the first alarm at {watched[3]} s)",
            f"({watched[4]} escapes, {watched[5]} excursions)", f"a price of {watched[0]} checks",
            f"{closed[4]} escapes and {closed[0]} checks, the first at {closed[1]} s")
    assert closed[3] == closed[1]          # the two-rate drag flight's first check is an alarm
    eta_u, = found(r"this plan's U: a ball of radius ([\d.]+) m/s\^2")
    _quotes(prose, f"eta_u = {eta_u} m/s^2 the vehicle", f"With eta_u = {eta_u} m/s^2 for",
            f"against {eta_u} m/s^2")
    found(r"rebuilt with reach_tube: centers within 0e\+00 m, shapes within 0e\+00")
    at_three, = found(r"radius of R_p at 1, 2, 3 s: \[[\d.]+, [\d.]+, ([\d.]+)\] m")
    _quotes(prose, f"could be {at_three} m from where", f"against {at_three} m after 3 s")
    t_d, t_d_flight = found(r"t_d = ([\d.]+) s, t_\(s\+1\).*the policy's own: t_d = ([\d.]+) s")
    assert t_d == t_d_flight
    by_hand, = found(r"by hand: r\(t\) = lambda_d at t = ([\d.]+) s")
    assert abs(float(by_hand) - float(t_d)) < 0.05    # the envelope agrees with the tube
    lasts, _, _, ratio = found(
        r"one check buys about ([\d.]+) s: ([\d.]+) s of mission / ([\d.]+) s = ([\d.]+)")
    _quotes(prose, f"after about {lasts} s (the tube agrees)",
            f"buys about {lasts} s of blind flight", f"{mission} / {lasts} = {ratio}",
            f"instead of {lasts} s", f"up to about {lasts} s after the check")
    longer, = found(r"with lambda_d = 0.5 m: t_d = [\d.]+ s, ([\d.]+) times as long")
    _quotes(prose, f"t_d grows {longer} times", f'"{longer} times as long"')
    found(r"event grids \(period, offset\): \[\(0.025, 0.0\)\]")
    drifts = dict(re.findall(r"^ *([\w-]+): +\d+ checks .*max drift ([\d.]+) cm", out, re.M))
    _quotes(prose, f"stays within {drifts['periodic']} cm",
            f"drifts further ({drifts['safety-liveness']} cm)",
            f"against {drifts['safety-liveness']}")
    longest, = found(r"median interval between checks: [\d.]+ s, longest ([\d.]+) s")
    assert f"{float(longest):.1f}" == lasts
    plain, diagram_escapes = found(r"plain vehicle: (\d+) checks in .*tube escapes (\d+) of")
    escapes, = found(r"audit: tube escapes (\d+) of \d+ samples, uncertified time 0 s")
    _quotes(prose, f"the square takes {plain} checks", f"{escapes} escapes:",
            f"(`flight.tube_escapes`: {diagram_escapes}, at and between")
    sweep = {(name, float(x)): (float(mean), ast.literal_eval(counts))
             for name, x, mean, counts in re.findall(
                 r"^(.*) = ([\d.]+): ([\d.]+) checks, why \(both seeds\): (\{.*\})$", out, re.M)}
    wind, corridor, horizon = "mean wind |d| (m/s)", "lambda_d (m)", "horizon T (s)"
    _quotes(prose, f"{sweep[wind, 0.0][0]} without wind, {sweep[wind, 0.014][0]} in the "
            f"square's 0.014 m/s. At twice that it is still {sweep[wind, 0.028][0]}",
            f"({sweep[wind, 0.028][1]['deviation']} against "
            f"{sweep[wind, 0.014][1]['deviation']}, both seeds together)",
            f"{sweep[corridor, 0.15][1]['deviation']} (both seeds together) at lambda_d = "
            f"0.15 m, {sweep[corridor, 0.25][1]['deviation']} at 0.25 m and "
            f"{sweep[corridor, 0.4][1]['deviation']} at 0.4 m",
            f"go from {sweep[corridor, 0.15][0]} to {sweep[corridor, 0.25][0]} and then to "
            f"{sweep[corridor, 0.4][0]}",
            f"collision checks rise from {sweep[corridor, 0.25][1]['collision']} to "
            f"{sweep[corridor, 0.4][1]['collision']}",
            f"({sweep[horizon, 1.0][0]} checks at T = 1 s)",
            f"({sweep[horizon, 2.5][0]} at 2.5 s, {sweep[horizon, 5.0][0]} at 5 s)")
    bounded_u, bounded_t_d = found(r"lag bounded: U radius ([\d.]+) m/s\^2 .*; t_d = ([\d.]+) s")
    bounded_three, = found(r"bounded: \[[\d.]+, [\d.]+, ([\d.]+)\] m")
    blind, bounded_checks, bounded_time, bounded_drift = found(
        r"about ([\d.]+) s per check.*flown: (\d+) checks in ([\d.]+) s \(max drift ([\d.]+) cm\)")
    assert f"{float(bounded_t_d):.2f}" == blind
    _quotes(prose, f"({bounded_three} m against", f"with U = {bounded_u} against",
            f"comes after about {blind} s instead", f"flight made {bounded_checks} checks",
            f"in {bounded_time} s against", f"drifted {bounded_drift} cm")
    assert found(r"input-bound violations: predicted (\d+), bounded (\d+)") == ("0", "0")
    _quotes(prose, "0 in both flights")
    _quotes(readme, f"the square needs about {checks} checks and not {periodic}",
            f"reaches lambda_d = 25 cm about {lasts} s after each check",
            f"t_d about {blind} s and {bounded_checks} checks")


@pytest.mark.slow
def test_tutorial_runs_and_quotes_what_it_prints(tmp_path):
    environment = dict(os.environ, MPLBACKEND="Agg",
                       DRAKE_REACH_TUTORIAL_FIGURES=str(tmp_path),
                       PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    completed = subprocess.run([sys.executable, str(TUTORIAL)], cwd=tmp_path, env=environment,
                               capture_output=True, text=True, timeout=600, check=False)
    assert completed.returncode == 0, completed.stderr[-2000:]
    prose = _words(TUTORIAL.read_text(encoding="utf-8"))
    readme = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    _check_quotes(completed.stdout, prose, readme)
    named = _figures_named(MARKDOWN.read_text(encoding="utf-8"))
    assert len(named) >= 10
    for name in named:
        written = tmp_path / name
        assert written.is_file() and written.stat().st_size > 1000, name
        head = written.read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n" if name.endswith(".png") else b"<" in head, name
        assert (ROOT / "docs" / "tutorial" / name).is_file(), f"docs/tutorial/{name} not kept"
    assert sorted(path.name for path in tmp_path.iterdir()) == sorted(named)


def _figure_folder(tmp_path, monkeypatch, argv, variable=None) -> pathlib.Path:
    """FIGURES as the tutorial's first code cell sets it, for a copy of the script
    placed in a scratch repository (so nothing tracked is written)."""
    first = next(body for kind, body in _renderer().cells(TUTORIAL.read_text(encoding="utf-8"))
                 if kind == "code")
    monkeypatch.setattr(sys, "argv", argv)
    if variable is None:
        monkeypatch.delenv("DRAKE_REACH_TUTORIAL_FIGURES", raising=False)
    else:
        monkeypatch.setenv("DRAKE_REACH_TUTORIAL_FIGURES", variable)
    namespace = {"__name__": "__main__",
                 "__file__": str(tmp_path / "repository" / "diagrams" / "tutorial.py")}
    exec(compile(first, "first cell", "exec"), namespace)
    return namespace["FIGURES"]


def test_figures_go_to_diagrams_output_unless_docs_are_refreshed(tmp_path, monkeypatch):
    repository = tmp_path / "repository"
    named = tmp_path / "elsewhere"
    assert _figure_folder(tmp_path, monkeypatch, ["tutorial.py"], str(named)) == named
    assert _figure_folder(tmp_path, monkeypatch, ["tutorial.py"]) == (
        repository / "diagrams" / "output" / "tutorial")
    assert not (repository / "docs").exists()
    assert _figure_folder(tmp_path, monkeypatch, ["tutorial.py", "--refresh-docs"]) == (
        repository / "docs" / "tutorial")


def _public_name_faults(source: str) -> list[str]:
    """Names the source takes from drake_reach that are not public: an underscore
    name anywhere, or a name of a drake_reach module that is neither exported
    (``drake_reach.__all__``) nor a public function of that module (a constant, a
    class the package does not export)."""
    tree = ast.parse(source)
    faults, modules = [], {"drake_reach": drake_reach}

    def allowed(module, name):
        if name.startswith("_"):
            return False
        if module is drake_reach:
            return name in drake_reach.__all__ or (
                importlib.util.find_spec(f"drake_reach.{name}") is not None)
        return name in drake_reach.__all__ or inspect.isfunction(getattr(module, name, None))

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("drake_reach"):
            module = importlib.import_module(node.module)
            for alias in node.names:
                if not allowed(module, alias.name):
                    faults.append(f"from {node.module} import {alias.name}")
                elif module is drake_reach and alias.name not in drake_reach.__all__:
                    modules[alias.asname or alias.name] = importlib.import_module(
                        f"drake_reach.{alias.name}")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("drake_reach"):
                    if any(part.startswith("_") for part in alias.name.split(".")):
                        faults.append(f"import {alias.name}")
                    if alias.asname or alias.name == "drake_reach":
                        modules[alias.asname or alias.name] = importlib.import_module(alias.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            if node.attr.startswith("_") and not node.attr.endswith("__"):
                faults.append(f".{node.attr}")
            owner = node.value.id if isinstance(node.value, ast.Name) else None
            if owner in modules and not allowed(modules[owner], node.attr):
                faults.append(f"{owner}.{node.attr}")
        elif isinstance(node, ast.Name) and node.id.startswith("_") and node.id != "_" and not (
                node.id.startswith("__") and node.id.endswith("__")):
            faults.append(node.id)
    return faults


def test_the_tutorial_uses_only_public_names():
    cells = _renderer().cells(TUTORIAL.read_text(encoding="utf-8"))
    code = "\n".join(body for kind, body in cells if kind == "code")
    assert _public_name_faults(code) == []


@pytest.mark.parametrize("source, fault", [
    ("from drake_reach.settings import LAG_MARGIN", "from drake_reach.settings import LAG_MARGIN"),
    ("from drake_reach.settings import TubeSettings", "TubeSettings"),
    ("from drake_reach.attitude_lag import filter_state, RESIDUAL_FLOOR", "RESIDUAL_FLOOR"),
    ("from drake_reach import settings\nsettings.CASCADE_LAG_ALLOWANCE",
     "settings.CASCADE_LAG_ALLOWANCE"),
    ("import drake_reach\ndrake_reach.mission._seeds(0)", "._seeds"),
    ("from drake_reach.policy import _Reading", "_Reading"),
])
def test_the_public_name_check_finds_what_is_not_public(source, fault):
    assert any(fault in each for each in _public_name_faults(source))


def test_the_exercises_name_what_exists():
    # The attributes the exercises and the appendix tell a student to read.
    policy = drake_reach.SelfTriggeredPolicy("square", "safety-liveness")
    step = policy.start([0.0, 0.0, 0.0, 0.0])
    record = step.record
    for name in ("decision", "plan_start_time", "input_shape", "lag_bound",
                 "assumption_violation"):
        assert hasattr(record, name), name
    # Decision times are absolute flight times: the exercise subtracts the start.
    assert record.decision.deviation_time > record.plan_start_time == 0.0
    assert hasattr(step, "outcome_reason")
    fields = {field.name for field in dataclasses.fields(drake_reach.MissionResult)}
    for name in ("tube_escapes", "assumption_violations", "max_drift", "mission_time",
                 "outcome_reason", "input_bound_violations", "checks"):
        assert name in fields or hasattr(drake_reach.MissionResult, name), name
    square = drake_reach.load_scenario("square")
    assert square.mission.goal_tolerance == 0.05 and square.wind_bound_shape().shape == (2, 2)
    custom_wind = (ROOT / "diagrams" / "custom_wind.py").read_text(encoding="utf-8")
    assert "class GustWind(LeafSystem)" in custom_wind and "add_mission(" in custom_wind
    assert (ROOT / "diagrams" / "gains.py").is_file()
    source = TUTORIAL.read_text(encoding="utf-8")
    assert "sys.path" not in source


def test_markdown_is_the_current_rendering_of_the_script():
    renderer = _renderer()
    cells = renderer.cells(TUTORIAL.read_text(encoding="utf-8"))
    markdown = MARKDOWN.read_text(encoding="utf-8")
    code = [body for kind, body in cells if kind == "code"]
    assert re.findall(r"```python\n(.*?)\n```", markdown, flags=re.S) == code
    for kind, body in cells:
        if kind == "markdown":
            assert renderer.markdown_text(body) in markdown


def test_steps_come_in_order_and_cite_the_paper():
    markdown = MARKDOWN.read_text(encoding="utf-8")
    headings = re.findall(r"^## (\d+)\. ", markdown, flags=re.M)
    assert headings == [str(n) for n in range(1, 12)]
    assert re.findall(r"^## (.*)$", markdown, flags=re.M)[-1].startswith("Appendix")
    text = " ".join(markdown.split())
    assert "E. Yel, T. X. Lin and N. Bezzo" in text
    assert "NASA/ESA Conference on Adaptive Hardware and Systems" in text
    for word in ("Periodic", "Event-triggered", "Self-triggered", "t_c", "t_d", "lambda_d",
                 "SelfTriggeredPolicy", "Exercises", "Hint", "two-rate"):
        assert word in markdown
    # The lag comparison is the appendix's, not the main line's.
    main_line = markdown.split("## Appendix")[0]
    assert "cascade_lag" not in main_line.split("## 11. Exercises")[0]
    source = TUTORIAL.read_text(encoding="utf-8")
    assert source.startswith("# %% [markdown]\n")
