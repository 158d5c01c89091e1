"""The live Meshcat view (``drake_reach.meshcat_view.add_meshcat``): wired to ports
only, publishing on the controller grid, flying the same flight as without it, and
showing the vehicle, the obstacles, the plan in force and the set on the live page
(headless Chromium against the localhost Meshcat URL)."""

import json

import numpy as np
import pytest

from browser_support import pixels_of_each, require_browser, set_colour_pixels
from drake_reach import cli, mission
from drake_reach.flight_frames import tube_in_force
from drake_reach.meshcat_view import MissionMeshcatView, add_meshcat


@pytest.fixture(scope="module")
def meshcat():
    from drake_reach.replay import _local_meshcat

    with _local_meshcat() as server:
        yield server


def _build(scenario, mode, seed, meshcat):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    parts = mission.add_mission(builder, scenario, mode, seed=seed)
    view = add_meshcat(builder, parts, meshcat) if meshcat is not None else None
    diagram = builder.Build()
    simulator = Simulator(diagram)
    mission.configure_simulator(simulator, parts)
    simulator.Initialize()
    return simulator, parts, view


def _fly(scenario, mode, seed, meshcat):
    simulator, parts, _ = _build(scenario, mode, seed, meshcat)
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    return mission.evaluate_mission(parts, simulator.get_context())


def test_the_view_reads_ports_publishes_on_the_controller_grid_and_has_no_state(
        meshcat, monkeypatch):
    from drake_reach import meshcat_scene

    drawn = []
    original = meshcat_scene.MissionScene.draw

    def draw(self, frame, **kwargs):
        drawn.append(frame.time)
        original(self, frame, **kwargs)

    monkeypatch.setattr(meshcat_scene.MissionScene, "draw", draw)
    simulator, parts, view = _build("line", "safety", 0, meshcat)
    diagram = simulator.get_system()
    wired = {(input_port.get_system().get_name(), input_port.get_name()):
             (output_port.get_system().get_name(), output_port.get_name())
             for input_port, output_port in _connections(diagram)}
    assert wired[("meshcat_view", "state")] == ("quadrotor", "state")
    assert wired[("meshcat_view", "records")] == ("scheduler", "records")
    context = view.GetMyContextFromRoot(simulator.get_context())
    assert context.num_total_states() == 0
    simulator.AdvanceTo(0.1)
    # At the ticks k dt from t = 0, where the player latches its input: no new
    # step boundary.
    dt = parts.player.dt
    assert dt == parts.scenario.dt == 0.01
    np.testing.assert_allclose(drawn, np.arange(11) * dt, rtol=0, atol=1e-12)


def _connections(diagram):
    for (system, input_index), (source, output_index) in diagram.connection_map().items():
        yield system.get_input_port(input_index), source.get_output_port(output_index)


@pytest.mark.slow
@pytest.mark.parametrize("scenario, mode, seed", [
    ("square", "safety-liveness", 0), ("square", "safety-liveness", 1),
    ("square", "safety", 2), ("crossing", "safety-liveness", 0)])
def test_the_view_does_not_change_the_flight(meshcat, scenario, mode, seed):
    """Same check times, schedule and states, bit for bit, with and without it."""
    alone = _fly(scenario, mode, seed, None)
    watched = _fly(scenario, mode, seed, meshcat)
    assert [r.measurement_time for r in watched.records] == [
        r.measurement_time for r in alone.records]
    assert [r.next_time for r in watched.records] == [r.next_time for r in alone.records]
    np.testing.assert_array_equal(watched.times, alone.times)
    np.testing.assert_array_equal(watched.states, alone.states)
    def without_timing(result):
        # JSON's form: NaN (a check that decided nothing) compares equal as null.
        return json.dumps(cli._json_value({k: v for k, v in result.summary().items()
                                           if not k.startswith("compute_time")}),
                          sort_keys=True)

    assert without_timing(watched) == without_timing(alone)


@pytest.mark.slow
def test_the_live_page_shows_vehicle_obstacles_plan_and_set(meshcat, tmp_path):
    from drake_reach.browser import HeadlessChromium

    chromium = require_browser()
    simulator, parts, _ = _build("square", "safety-liveness", 0, meshcat)
    simulator.AdvanceTo(2.4)           # the set in force near its largest
    records = parts.scheduler.records(parts.scheduler.GetMyContextFromRoot(
        simulator.get_context()))
    index, k = tube_in_force(records, 2.4)
    assert k > 80
    with HeadlessChromium(chromium=chromium, offline=False) as browser:
        browser.open(meshcat.web_url())
        browser.wait_for("typeof viewer !== 'undefined' && viewer.scene_tree.find("
                         "['drake_reach', 'reach_set', 'shape', 'disc', '<object>'])"
                         ".object.isMesh === true", timeout=60)
        seen = pixels_of_each(browser, tmp_path, {
            "vehicle": "drake_reach/quadrotor", "obstacles": "drake_reach/obstacles",
            "plan": f"drake_reach/plans/{index}", "flown": "drake_reach/flown",
            "set": "drake_reach/reach_set"})
        from PIL import Image

        orange = set_colour_pixels(np.asarray(Image.open(tmp_path / "all.png").convert("RGB")))
    assert min(seen.values()) > 100, seen
    assert seen["set"] > 3000 and seen["obstacles"] > 3000, seen
    assert orange > 3000


def test_a_recording_of_the_live_view_is_a_replay_page(meshcat):
    """The view drawn while Meshcat records makes a replay page (what ``replay``
    writes from a finished flight): the vehicle and the set animated."""
    import base64
    import re

    meshcat.StartRecording(frames_per_second=100.0, set_visualizations_while_recording=False)
    try:
        simulator, parts, _ = _build("line", "safety", 0, meshcat)
        simulator.AdvanceTo(1.0)
    finally:
        meshcat.StopRecording()
    meshcat.PublishRecording()
    html = meshcat.StaticHtml()
    meshcat.DeleteRecording()
    commands = [base64.b64decode(chunk + "=" * (-len(chunk) % 4))
                for chunk in re.findall(r"base64,([A-Za-z0-9+/=]+)", html)]
    animation = [command for command in commands if b"set_animation" in command]
    assert len(animation) == 1
    for path in (b"drake_reach/quadrotor", b"drake_reach/reach_set",
                 b"drake_reach/quadrotor/model"):
        assert path in animation[0]


@pytest.mark.slow
def test_simulate_meshcat_prints_the_url_and_flies(monkeypatch, capsys):
    from drake_reach import meshcat_view

    flown = []
    original = meshcat_view.simulate_with_meshcat

    def as_fast_as_possible(scenario, mode, seed, meshcat, **kwargs):
        flown.append(meshcat.web_url())
        return original(scenario, mode, seed, meshcat, realtime_rate=0.0)

    monkeypatch.setattr(meshcat_view, "simulate_with_meshcat", as_fast_as_possible)
    assert cli.main(["simulate", "line", "--mode", "safety", "--meshcat"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith(f"meshcat: {flown[0]} ")
    assert "checks" in out


def test_view_names_its_ports():
    from drake_reach.scenario import load_scenario

    crossing = load_scenario("crossing")

    class Recorder:                    # the view only calls Meshcat when publishing
        pass

    view = MissionMeshcatView(meshcat=Recorder(), scenario=crossing, period=crossing.dt)
    assert [view.get_input_port(i).get_name() for i in range(view.num_input_ports())] == [
        "state", "records", "obstacle_positions"]
    assert view.GetInputPort("obstacle_positions").size() == 2 * int(crossing.moving.sum())
