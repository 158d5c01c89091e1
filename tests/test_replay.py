"""`drake-reach replay`: one self-contained HTML file whose recording plays the
flight evenly in flight time, and that a real browser (headless Chromium, network
removed) renders with the reach set visible in its own colour.

The browser tests skip without Chromium (the reason says how to install it) and
fail without it when DRAKE_REACH_REQUIRE_BROWSER is set (.ci/run sets it).
"""

import base64
import re

import numpy as np
import pytest

from browser_support import chromium, require_browser, set_colour_pixels  # noqa: F401
from drake_reach import cli
from drake_reach.flight_frames import flight_frames, tube_in_force
from drake_reach.mission import simulate


def _pixels(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _decoded(chunk):
    try:
        return base64.b64decode(chunk + "=" * (-len(chunk) % 4))
    except ValueError:
        return b""


def _scene_bytes(text):
    # The scene is embedded as base64 msgpack commands, whose strings are raw UTF-8.
    return b"".join(_decoded(chunk) for chunk in re.findall(r"[A-Za-z0-9+/]{40,}={0,2}", text))


@pytest.fixture(scope="module")
def flight():
    return simulate("square", "safety-liveness", 0)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay") / "flight.html"
    assert cli.main(["replay", "square", "--mode", "safety-liveness", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_page_is_one_self_contained_file(page, flight):
    text = page.read_text(encoding="utf-8")
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:500]
    # Nothing is loaded from elsewhere: no external scripts, styles or images.
    assert not re.search(r"<(script|link|img)[^>]+(src|href)\s*=\s*[\"']?(https?:)?//", text,
                         flags=re.I)
    scene = _scene_bytes(text)
    last = f"drake_reach/checks/{flight.checks - 1}".encode()
    for name in (b"rotor_front", b"arm_x", b"obstacles", b"drake_reach/reach_set/shape/disc",
                 b"drake_reach/plans/0", b"drake_reach/flown", last):
        assert name in scene
    assert f"drake_reach/checks/{flight.checks}".encode() not in scene   # checks 0..checks-1


def test_recording_plays_flight_time_evenly(flight):
    """Frame k of the recording is the flight at k / fps: every frame instant maps
    to its own recording frame (none shares one, none is skipped), and at 1 / dt
    frames per second every check's reset of the set is on a frame."""
    from drake_reach.replay import _local_meshcat, build_replay, default_frames_per_second

    fps = default_frames_per_second(flight.scenario)
    assert fps == pytest.approx(1.0 / flight.scenario.dt)
    frames = flight_frames(flight, fps)
    times = np.array([frame.time for frame in frames])
    np.testing.assert_allclose(np.diff(times), 1.0 / fps, rtol=0, atol=1e-12)
    assert times[0] == 0.0 and times[-1] >= flight.times[-1] - 1e-9
    with _local_meshcat() as meshcat:
        assert build_replay(meshcat, flight) == len(frames)
        recording = meshcat.get_mutable_recording()
        assert recording.frames_per_second() == fps
        assert [recording.frame(t) for t in times] == list(range(len(frames)))
    starts = [r.plan_start_time for r in flight.records[1:] if r.tube is not None]
    for start in starts:
        k = int(np.argmin(np.abs(times - start)))
        assert times[k] == pytest.approx(start, abs=1e-9)
        assert frames[k].tube_sample == 0 and frames[k - 1].tube_sample > 0


def _set_radii(flight, times):
    radii = []
    for time in times:
        index, k = tube_in_force(flight.records, time)
        shape = flight.records[index].tube.position(k).shape if k >= 0 else None
        radii.append(0.0 if shape is None else float(np.sqrt(np.linalg.eigvalsh(shape)[0])))
    return radii


def _shot_times(flight):
    """Flight times that show the set small (just after a check, about 1 cm),
    middling and large, and one after the final check (no tube in force)."""
    second = flight.records[2].plan_start_time      # a reset away from the start goal
    return [second, second + 0.5, second + 1.0, flight.records[2].next_time - 0.05,
            float(flight.times[-1]) + 0.05]


def check_set_seen(page, flight, directory):
    """Screenshots of ``page`` at ``_shot_times``: the set's colour covers more of
    the picture the larger the set, shows even at 1 cm, and is absent when no set
    is in force. Returns the pixel counts."""
    from drake_reach.replay import screenshots

    times = _shot_times(flight)
    shots = screenshots(page, [(t, directory / f"at_{t:.3f}.png") for t in times],
                        chromium=require_browser())
    counts = [set_colour_pixels(_pixels(shot)) for shot in shots]
    radii = _set_radii(flight, times)
    assert radii[0] < 0.015 and radii[-2] > 0.1 and radii[-1] == 0.0, radii
    for radius, count in zip(radii, counts):
        if radius == 0.0:
            assert count <= 3, (radius, count)
        else:
            # Seen, a disc of radius r shows 4e4 to 3e5 r^2 px of its colour here
            # (farther from the camera or nearer, less of it under the vehicle),
            # and a 1 cm set about 15 (its outline and fill around the shrunk
            # vehicle); without the set there are none.
            assert count >= max(5.0, 2e4 * radius**2), (radius, count, counts)
    assert counts[1] < counts[2] < counts[3], counts
    return counts


@pytest.mark.slow
def test_the_reach_set_is_seen_at_several_flight_times(chromium, page, flight, tmp_path):
    check_set_seen(page, flight, tmp_path)


@pytest.mark.slow
def test_the_set_check_fails_on_a_replay_without_the_set(flight, tmp_path, monkeypatch):
    """The check above can fail: a replay that never shows the set fails it."""
    require_browser()
    from drake_reach import meshcat_scene
    from drake_reach.replay import write_replay

    def hidden(self, position_set, t):
        self.meshcat.SetProperty(f"{self.prefix}/reach_set", "visible", False,
                                 time_in_recording=t)

    monkeypatch.setattr(meshcat_scene.MissionScene, "_draw_set", hidden)
    without = tmp_path / "without_set.html"
    write_replay(flight, without)
    with pytest.raises(AssertionError):
        check_set_seen(without, flight, tmp_path)


@pytest.mark.slow
def test_offline_browser_draws_every_object(chromium, page, flight, tmp_path):
    """At 2.4 s (the set near its largest), hiding each object in the page changes
    the picture: the vehicle, the obstacles, the plan in force, the flown path and
    the set are all drawn and seen."""
    from browser_support import pixels_of_each
    from drake_reach.browser import HeadlessChromium
    from drake_reach.replay import RECORDING_LOADED, show_flight_time

    with HeadlessChromium(chromium=chromium) as browser:
        browser.open(page.resolve().as_uri())
        browser.wait_for(RECORDING_LOADED)
        show_flight_time(browser, 2.4)
        index, _ = tube_in_force(flight.records, 2.4)
        seen = pixels_of_each(browser, tmp_path, {
            "vehicle": "drake_reach/quadrotor", "obstacles": "drake_reach/obstacles",
            "plan": f"drake_reach/plans/{index}", "flown": "drake_reach/flown",
            "set": "drake_reach/reach_set"})
    assert min(seen.values()) > 100, seen
    assert seen["set"] > 3000 and seen["obstacles"] > 3000, seen


@pytest.mark.parametrize("argv, fragment", [
    (["replay", "square", "--mode", "safety", "--out", "{d}/flight.png"],
     "--out must end in .html"),
    (["replay", "square", "--mode", "safety", "--out", "{d}/no/flight.html"], "does not exist"),
    (["replay", "square", "--mode", "fast", "--out", "{d}/flight.html"], "invalid choice"),
    (["replay", "squares", "--mode", "safety", "--out", "{d}/flight.html"],
     "unknown scenario 'squares'"),
    (["replay", "square", "--mode", "safety"], "--out"),
    (["simulate", "square", "--mode", "safety", "--animate", "{d}/a.mp4"],
     "--animate must end in .gif"),
    (["simulate", "square", "--mode", "safety", "--animate", "{d}/a.gif",
      "--json", "{d}/a.gif"], "same file"),
])
def test_bad_input_exits_2_with_one_line_and_no_file(tmp_path, capsys, monkeypatch, argv,
                                                     fragment):
    def no_simulation(*args, **kwargs):
        raise AssertionError("bad input must be caught before the mission is flown")

    monkeypatch.setattr(cli, "_load_mission",
                        lambda: type("M", (), {"simulate": staticmethod(no_simulation)}))
    assert cli.main([part.format(d=tmp_path) for part in argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("drake-reach: error: ") and fragment in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_failed_replay_leaves_no_file(tmp_path, capsys, monkeypatch):
    import drake_reach.replay as replay

    def broken(result, path, **kwargs):
        path.write_text("partial")
        raise ValueError("cannot draw this flight")

    monkeypatch.setattr(replay, "write_replay", broken)
    out = tmp_path / "flight.html"
    assert cli.main(["replay", "line", "--mode", "safety", "--out", str(out)]) == 2
    assert "cannot draw this flight" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_moving_obstacles_are_replayed_at_their_logged_positions():
    from drake_reach.mission import simulate
    from drake_reach.replay import _moving_tracks, replay_html

    result = simulate("crossing", "safety-liveness", 0)
    tracks = _moving_tracks(result)
    assert set(tracks) == set(np.flatnonzero(result.scenario.moving).tolist())
    for j, (times, track) in enumerate(tracks.values()):
        np.testing.assert_array_equal(track, result.obstacle_positions[:, j, :])
        # The walker crosses the route: it moves by metres over the flight.
        assert np.linalg.norm(track[-1] - track[0]) > 1.0
    scene = b"".join(_decoded(chunk) for chunk in re.findall(
        r"[A-Za-z0-9+/]{40,}={0,2}", replay_html(result)))
    assert b"drake_reach/obstacles/0" in scene
    # A static scenario has nothing to move.
    assert _moving_tracks(simulate("square", "safety", 0)) == {}


def test_without_a_browser_the_tests_skip_saying_how_to_install_one(monkeypatch):
    import browser_support

    monkeypatch.setattr(browser_support, "find_chromium", lambda: None)
    browser_support._missing.cache_clear()
    try:
        monkeypatch.delenv(browser_support.REQUIRE, raising=False)
        with pytest.raises(pytest.skip.Exception, match="apt-get install chromium"):
            browser_support.require_browser()
        monkeypatch.setenv(browser_support.REQUIRE, "1")
        with pytest.raises(pytest.fail.Exception, match="DRAKE_REACH_REQUIRE_BROWSER is set"):
            browser_support.require_browser()
    finally:
        browser_support._missing.cache_clear()


def test_ci_requires_the_browser():
    import pathlib

    script = (pathlib.Path(__file__).resolve().parents[1] / ".ci" / "run").read_text()
    required = script.index("export DRAKE_REACH_REQUIRE_BROWSER=1")
    assert script.index("apt-get install -y -qq chromium") < required
    assert required < script.index('bash -c "$test_cmd"')
