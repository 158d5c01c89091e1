"""`drake-reach replay`: one self-contained HTML file that a real browser (headless
Chromium, network removed) renders to a non-blank Meshcat canvas.

Chromium is a test requirement (.ci/run installs Debian's `chromium`): without it
these tests fail rather than skip, so a CI machine that lacks it cannot pass.
"""

import base64
import re
import shutil

import numpy as np
import pytest

from drake_reach import cli
from drake_reach.replay import empty_scene_html, screenshot


def _pixels(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _obstacle_red(pixels):
    # The obstacles' cylinders (rgb 0.8, 0.15, 0.15) and the plan line.
    return int(np.sum((pixels[..., 0] > 150) & (pixels[..., 1] < 110) & (pixels[..., 2] < 110)))


def _reach_set_orange(pixels):
    # The reach set's slab (rgb 1.0, 0.55, 0.0 at alpha 0.35 over the scene).
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    return int(np.sum((r > 150) & (r - b > 60) & (g > 90) & (g < r - 20)))


def _decoded(chunk):
    try:
        return base64.b64decode(chunk + "=" * (-len(chunk) % 4))
    except ValueError:
        return b""


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    directory = tmp_path_factory.mktemp("replay")
    out = directory / "flight.html"
    assert cli.main(["replay", "square", "--mode", "safety-liveness", "--out", str(out)]) == 0
    empty = directory / "empty.html"
    empty.write_text(empty_scene_html(), encoding="utf-8")
    return out, empty


def test_chromium_is_installed():
    assert shutil.which("chromium"), "chromium is required (apt-get install -y chromium)"
    assert shutil.which("unshare")


def test_page_is_one_self_contained_file(page):
    out, _ = page
    text = out.read_text(encoding="utf-8")
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:500]
    # Nothing is loaded from elsewhere: no external scripts, styles or images.
    assert not re.search(r"<(script|link|img)[^>]+(src|href)\s*=\s*[\"']?(https?:)?//", text,
                         flags=re.I)
    # The scene is embedded as base64 msgpack commands, whose strings are raw UTF-8.
    scene = b"".join(_decoded(chunk) for chunk in re.findall(r"[A-Za-z0-9+/]{40,}={0,2}", text))
    from drake_reach.mission import simulate

    checks = simulate("square", "safety-liveness", 0).checks     # the flight replayed
    last = f"drake_reach/checks/{checks - 1}".encode()
    for name in (b"rotor_front", b"arm_x", b"obstacles", b"drake_reach/reach_set",
                 b"drake_reach/plan", b"drake_reach/flown", last):
        assert name in scene
    assert f"drake_reach/checks/{checks}".encode() not in scene   # checks 0..checks-1


def test_offline_browser_draws_the_flight(page, tmp_path):
    out, empty = page
    shot, blank = tmp_path / "shot.png", tmp_path / "blank.png"
    # Early in the flight (3 s of page time): the reach set is around the vehicle.
    screenshot(out, shot, virtual_time_ms=3000)
    screenshot(empty, blank, virtual_time_ms=3000)
    flight, reference = _pixels(shot), _pixels(blank)
    assert flight.shape == reference.shape == (768, 1024, 3)
    changed = np.abs(flight - reference).max(axis=2) > 40
    assert changed.mean() > 0.02, f"only {changed.mean():.3%} of the pixels differ"
    assert _obstacle_red(flight) > 500 and _obstacle_red(reference) < 100
    # (The empty scene has a little orange too: its axes triad.)
    assert _reach_set_orange(flight) > max(1000, 5 * _reach_set_orange(reference))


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
