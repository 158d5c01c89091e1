"""The real `drake-reach` commands on the real mission (test_cli.py checks the
plumbing against a fake)."""

import json
import subprocess
import sys

import pytest

from drake_reach.scenario import load_scenario

from drake_reach.cli import main

JSON_KEYS = ("scenario", "mode", "seed", "checks", "check_times_s", "max_drift_m",
             "min_clearance_m", "collided", "liveness_violations", "tube_escapes",
             "forced_checks", "goal_reached", "mission_time_s", "compute_time_s")


@pytest.mark.slow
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
    from drake_reach.settings import MODES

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


def _headers(dot: str) -> set:
    """(bold name, class) of every node and cluster header."""
    import re

    return set(re.findall(r"<B>([^<]*)</B><BR/>\s*([A-Za-z_]\w*)", dot))


MISSION_BLOCKS = {("quadrotor", "QuadrotorPlant"), ("wind", "WindSource"),
                  ("cascade", "PidCascade"), ("player", "OpenLoopInputPlayer"),
                  ("scheduler", "SelfTriggeredScheduler"), ("sensor", "EllipsoidalSensor"),
                  ("actuator_noise", "BoundedNoiseSource"), ("acceleration_command", "Adder")}
LOGGERS = {(name, "VectorLogSink") for name in
           ("state_log", "player_log", "command_log", "saturation_log", "wind_log")}
INNER = {("eq2_dynamics", "SymbolicVectorSystem"), ("attitude_pid", "PidController"),
         ("inverse_mixer", "MatrixGain")}


@pytest.mark.parametrize("depth", ["1", "2", None])
def test_graph_labels_blocks_by_name_and_short_class_at_each_depth(tmp_path, depth):
    out = tmp_path / "mission.dot"
    argv = ["graph", "square", "--out", str(out)] + (["--max-depth", depth] if depth else [])
    assert main(argv) == 0
    dot = out.read_text()
    headers = _headers(dot)
    assert MISSION_BLOCKS | {("mission_square_safety-liveness", "Diagram")} <= headers
    assert not headers & LOGGERS and "VectorLogSink" not in dot
    assert "drake_reach." not in dot and "name=" not in dot
    assert "mode=safety-liveness" in dot and "checks on ticks at 40 Hz" in dot
    if depth == "1":
        assert headers == MISSION_BLOCKS | {("mission_square_safety-liveness", "Diagram")}
    else:
        # The plant and the cascade opened: their insides, with their own names.
        assert INNER <= headers
    # --loggers adds exactly the five loggers.
    assert main(argv + ["--loggers"]) == 0
    assert _headers(out.read_text()) == headers | LOGGERS


def test_graph_shows_the_mode_and_renders_to_svg(tmp_path):
    out = tmp_path / "periodic.svg"
    assert main(["graph", "line", "--mode", "periodic", "--out", str(out), "--max-depth",
                 "1"]) == 0
    svg = out.read_text()
    for text in ("scheduler", "SelfTriggeredScheduler", "mode=periodic",
                 "checks on ticks at 40 Hz", "QuadrotorPlant"):
        assert text in svg


@pytest.mark.slow
def test_json_check_times_are_the_scheduled_grid_times(tmp_path):
    import math

    from drake_reach import simulate

    out = tmp_path / "square.json"
    assert main(["simulate", "square", "--mode", "safety-liveness", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    times = summary["check_times_s"]
    result = simulate("square", "safety-liveness", 0)
    assert times == [round(float(t), 9) for t in result.check_times]
    # Scheduled times on the 1/40 s grid, read as written (3.3, not 3.3000000000000003).
    for t in times:
        assert t == round(t * 40) / 40
    # Each check was made exactly at its tick k * dt (Drake's periodic event time).
    dt = load_scenario("square").dt
    for record in result.records:
        assert record.measurement_time == round(record.measurement_time / dt) * dt
    assert len(summary["check_reasons"]) == summary["checks"]
    assert summary["check_reasons"][0] == "start" and summary["next_check_reasons"][-1] == "end"
    assert isinstance(summary["liveness_violations"], int)
    assert summary["liveness_violation_time_s"] == 0.0
    assert all(t is None or math.isfinite(t) for t in summary["check_collision_times_s"])


def test_the_full_depth_graph_is_laid_out_top_to_bottom(tmp_path):
    # Left to right, the plant's and the cascade's insides side by side made the
    # full-depth picture 3,841 px wide (and 575 high); top to bottom it is about
    # 770 px wide. The one-level picture stays left to right.
    from PIL import Image

    widths = {}
    for depth in (None, 1):
        out = tmp_path / f"mission_{depth}.png"
        argv = ["graph", "square", "--out", str(out)]
        assert main(argv + ([] if depth is None else ["--max-depth", str(depth)])) == 0
        widths[depth] = Image.open(out).size
    (full_width, full_height), (one_width, one_height) = widths[None], widths[1]
    assert full_width < 1000 and full_height > full_width
    assert one_width > one_height
    dot = tmp_path / "mission.dot"
    assert main(["graph", "square", "--out", str(dot)]) == 0
    assert "rankdir=TB" in dot.read_text()
