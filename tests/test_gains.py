"""diagrams/gains.py sets the cascade's and the tracking law's gains through
``add_mission`` alone, and a 12 rad/s cascade flies the square inside its bounds
(the scheduler's lag model follows the cascade flown)."""

import ast
import importlib.util
import pathlib

import pytest

import drake_reach

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "diagrams" / "gains.py"


def _load():
    spec = importlib.util.spec_from_file_location("gains", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_script_sets_gains_through_add_mission_alone():
    tree = ast.parse(SCRIPT.read_text(encoding="utf-8"))
    calls = [node for node in ast.walk(tree) if isinstance(node, ast.Call)
             and getattr(node.func, "attr", getattr(node.func, "id", None)) == "add_mission"]
    assert len(calls) == 1
    keywords = {keyword.arg for keyword in calls[0].keywords}
    assert {"cascade_gains", "tracking_gains"} <= keywords and "settings" not in keywords
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not {"drake_reach.settings", "drake_reach.scheduler", "dataclasses"} & imported
    names = {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
    attributes = {node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute)}
    assert "RemoveSystem" not in attributes and "replace" not in names | attributes


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_12_rad_s_cascade_flies_the_square_inside_its_bounds(seed):
    module = _load()
    slow = drake_reach.CascadeGains(attitude_frequency=12.0)
    result, parts = module.fly("square", "safety-liveness", seed, cascade_gains=slow,
                               tracking_gains=module.TRACKING_GAINS)
    # The Diagram flies the gains asked for, and the scheduler expects that lag.
    assert parts.cascade.gains is slow
    settings = parts.scheduler.settings
    assert settings.lag.model.frequency == 12.0 and settings.lag.model.damping == 1.0
    assert settings.planner.gains == module.TRACKING_GAINS
    assert result.outcome == "goal" and not result.collided
    assert result.input_bound_violations == 0
    assert result.tube_escapes == 0 and result.tube_samples_checked > 1000
    assert result.uncertified_time == 0.0 and result.liveness_violations == 0


@pytest.mark.slow
def test_the_audit_sees_tubes_that_expect_another_cascade():
    # The counters above can fail: tubes certified for the vehicle's 20 rad/s
    # (settings= chosen by hand) while a 12 rad/s cascade flies.
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    square = drake_reach.load_scenario("square")
    builder = DiagramBuilder()
    parts = drake_reach.add_mission(
        builder, square, "safety-liveness", seed=0,
        cascade_gains=drake_reach.CascadeGains(attitude_frequency=12.0),
        settings=drake_reach.policy_settings(square, "safety-liveness"))
    assert parts.scheduler.settings.lag.model.frequency == 20.0
    simulator = Simulator(builder.Build())
    drake_reach.configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    result = drake_reach.evaluate_mission(parts, simulator.get_context())
    assert result.input_bound_violations > 0


@pytest.mark.slow
def test_the_script_draws_both_flights(tmp_path, monkeypatch, capsys):
    module = _load()
    monkeypatch.setattr(module, "OUTPUT", tmp_path)
    result, parts = module.main()
    assert (tmp_path / "gains.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "cascade flown at 12 rad/s" in out and "LagModel(frequency=12.0" in out
    assert result.input_bound_violations == 0 and result.tube_escapes == 0
