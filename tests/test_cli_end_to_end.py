"""The real `drake-reach` commands on the real mission (test_cli.py checks the
plumbing against a fake)."""

import json
import subprocess
import sys

import pytest

from drake_reach.cli import main

JSON_KEYS = ("scenario", "mode", "seed", "checks", "check_times_s", "max_drift_m",
             "min_clearance_m", "collided", "liveness_violations", "tube_escapes",
             "forced_checks", "goal_reached", "mission_time_s", "compute_time_s")


def test_simulate_writes_summary_json_and_plot(tmp_path, capsys):
    summary_path, plot_path = tmp_path / "square.json", tmp_path / "square.png"
    status = main(["simulate", "square", "--mode", "safety-liveness", "--seed", "1",
                   "--json", str(summary_path), "--plot", str(plot_path)])
    assert status == 0
    summary = json.loads(summary_path.read_text())
    for key in JSON_KEYS:
        assert key in summary
    assert summary["scenario"] == "square" and summary["mode"] == "safety-liveness"
    assert summary["seed"] == 1 and summary["goal_reached"] is True
    assert summary["tube_escapes"] == 0 and summary["collided"] is False
    assert summary["checks"] == len(summary["check_times_s"]) >= 2
    assert plot_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "checks" in capsys.readouterr().out


@pytest.mark.parametrize("suffix, magic", [(".dot", b"digraph"), (".svg", b"<"),
                                           (".png", b"\x89PNG")])
def test_graph_renders_the_mission_diagram(tmp_path, suffix, magic):
    out = tmp_path / f"mission{suffix}"
    assert main(["graph", "square", "--out", str(out)]) == 0
    data = out.read_bytes()
    assert data.lstrip().startswith(magic)
    if suffix != ".png":
        text = data.decode()
        for block in ("quadrotor", "wind", "cascade", "player", "scheduler"):
            assert block in text


def test_cli_offers_exactly_the_scheduler_modes():
    # The CLI keeps its own list (with descriptions) so that --help loads no Drake.
    from drake_reach.cli import MODES as CLI_MODES
    from drake_reach.scheduler import MODES

    assert tuple(CLI_MODES) == MODES


def test_console_script_bad_mode_exits_2_with_one_line(tmp_path):
    out = tmp_path / "s.json"
    completed = subprocess.run(
        [sys.executable, "-m", "drake_reach.cli", "simulate", "square", "--mode", "never",
         "--json", str(out)], capture_output=True, text=True)
    assert completed.returncode == 2
    assert len(completed.stderr.strip().splitlines()) == 1
    assert "Traceback" not in completed.stderr
    assert not out.exists()
