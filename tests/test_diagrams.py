"""The diagram scripts build, simulate and draw their diagrams (they cannot rot)."""

import importlib.util
import pathlib

import numpy as np
import pytest

DIAGRAMS = pathlib.Path(__file__).resolve().parents[1] / "diagrams"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, DIAGRAMS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.parametrize("name, outputs", [
    ("mission", ("mission.svg", "mission.png")),
    ("cascade_step", ("cascade_step.svg", "cascade_step.png")),
])
def test_script_writes_graph_and_plot(tmp_path, monkeypatch, name, outputs):
    module = _load(name)
    monkeypatch.setattr(module, "OUTPUT", tmp_path)
    module.main()
    svg, png = (tmp_path / output for output in outputs)
    text = svg.read_text()
    assert text.lstrip().startswith("<") and "svg" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if name == "mission":
        for block in ("quadrotor", "wind", "cascade", "player", "scheduler"):
            assert block in text


@pytest.mark.slow
def test_other_scenarios_do_not_overwrite_the_tracked_pictures(tmp_path, monkeypatch, capsys):
    module = _load("mission")
    monkeypatch.setattr(module, "OUTPUT", tmp_path)
    module.main("line", "safety")
    assert sorted(path.name for path in tmp_path.iterdir()) == [
        "mission_line_safety.png", "mission_line_safety.svg"]
    out = capsys.readouterr().out
    assert "inf" not in out and "no obstacles" in out


@pytest.mark.slow
def test_custom_wind_flies_a_users_gust_and_logs_the_schedule(tmp_path, monkeypatch):
    from drake_reach.scheduler import SCHEDULE_NEXT_CHECK

    module = _load("custom_wind")
    monkeypatch.setattr(module, "OUTPUT", tmp_path)
    result, logs = module.main()
    assert (tmp_path / "custom_wind.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The user's gust varies, and stays inside the gust bound the scenario declares.
    wind = logs["wind"].data().T
    mean = result.scenario.uncertainty.wind
    assert np.ptp(wind, axis=0).min() > 0.05
    radius = np.sqrt(np.linalg.eigvalsh(result.scenario.uncertainty.gust)[-1])
    assert radius == module.GUST_RADIUS
    assert np.linalg.norm(wind - mean, axis=1).max() <= 0.9 * radius + 1e-12
    # Lemma 1 under the user's wind: the tubes held, the goal was reached.
    assert result.goal_reached and result.tube_escapes == 0 and not result.collided
    assert result.tube_samples_checked > 100
    # The logged schedule is the one the result reports.
    next_checks = np.unique(logs["schedule"].data()[SCHEDULE_NEXT_CHECK])
    np.testing.assert_array_equal(next_checks[np.isfinite(next_checks)],
                                  result.check_times[1:])
    # The user's own state log is the flight that was evaluated.
    np.testing.assert_array_equal(logs["state"].data().T, result.states)
