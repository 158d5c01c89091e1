"""A flown mission replayed in 3-D in the browser, with Drake's Meshcat.

``replay_html`` draws a ``MissionResult`` with the scene the live view draws
(``meshcat_scene.MissionScene``: the vehicle, the obstacles, the plan in force,
the flown path, the checks and the reach set in force), records its motion
(``Meshcat.StartRecording`` / ``PublishRecording``) and returns the scene as one
self-contained HTML page (``Meshcat.StaticHtml``): it plays offline, nothing is
fetched when it is opened.

The recording's frames are the flight sampled on a fixed grid, frame k at flight
time k / frames_per_second (``flight_frames.frame_times``), so the page's
animation time is flight time: playing it, or dragging its time slider to t,
shows the flight at t. The default rate is 1 / dt, so every controller tick, and
with it every reset of the set at a check, is a frame.

``screenshot`` and ``screenshots`` render the page in headless Chromium with the
network removed (``drake_reach.browser``), with the recording stopped at chosen
flight times. The Meshcat server runs on localhost only while the page is built.
"""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

import numpy as np

from drake_reach.flight_frames import flight_frames
from drake_reach.meshcat_scene import MissionScene

#: JavaScript true once a replay page has loaded its recording.
RECORDING_LOADED = "typeof viewer !== 'undefined' && viewer.animator.duration > 0"


def default_frames_per_second(scenario) -> float:
    """1 / dt (every controller tick is a frame) when that is a whole number of at
    most 60, else 32."""
    rate = 1.0 / float(scenario.dt)
    return float(round(rate)) if abs(rate - round(rate)) < 1e-9 and rate <= 60 else 32.0


def build_replay(meshcat, result, *, frames_per_second: float | None = None) -> int:
    """Draws ``result`` into ``meshcat`` and records its motion.

    Args:
        meshcat: a ``pydrake.geometry.Meshcat``.
        result: a ``MissionResult`` (``drake_reach.mission.simulate``).
        frames_per_second: the recording's frame rate (default:
            ``default_frames_per_second``).

    Returns:
        The number of frames recorded.
    """
    scenario = result.scenario
    fps = frames_per_second or default_frames_per_second(scenario)
    scene = MissionScene(meshcat, scenario)
    for index, record in enumerate(result.records):
        if record.plan is not None:
            scene.add_plan(index, record.plan.planned_positions)
        scene.add_check(index, record.measurement[:2])
    scene.set_flown_path(np.asarray(result.states[:, :3], dtype=float))
    scene.look_at(np.vstack([result.states[:, :2], scenario.mission.goals]))
    moving = _moving_tracks(result)
    frames = flight_frames(result, fps)
    meshcat.StartRecording(frames_per_second=fps, set_visualizations_while_recording=False)
    for frame in frames:
        obstacles = {i: [np.interp(frame.time, times, track[:, k]) for k in range(2)]
                     for i, (times, track) in moving.items()}
        scene.draw(frame, obstacle_positions=obstacles, time_in_recording=frame.time)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return len(frames)


def _moving_tracks(result) -> dict:
    """Obstacle index -> (times, (T, 2) true positions) of the moving obstacles
    (``MissionResult.obstacle_positions`` holds them in the scenario's order)."""
    scenario = result.scenario
    positions = getattr(result, "obstacle_positions", None)
    if positions is None or not scenario.has_moving_obstacles:
        return {}
    indices = np.flatnonzero(scenario.moving)
    return {int(i): (np.asarray(result.obstacle_times), np.asarray(positions)[:, j, :])
            for j, i in enumerate(indices)}


@contextlib.contextmanager
def _local_meshcat():
    """A Meshcat server on localhost, without its "listening at" banner (Drake's
    log goes to Python's ``drake`` logger; the page is written, not served)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        yield Meshcat(MeshcatParams(host="localhost"))
    finally:
        logger.setLevel(level)


def replay_html(result, *, frames_per_second: float | None = None) -> str:
    """The self-contained HTML page (Meshcat ``StaticHtml``) replaying ``result``."""
    with _local_meshcat() as meshcat:
        build_replay(meshcat, result, frames_per_second=frames_per_second)
        return meshcat.StaticHtml()


def write_replay(result, path, *, frames_per_second: float | None = None) -> None:
    """Writes the replay page of ``result`` to ``path`` (one HTML file)."""
    Path(path).write_text(replay_html(result, frames_per_second=frames_per_second),
                          encoding="utf-8")


def show_flight_time(browser, time: float) -> None:
    """Stops the replay open in ``browser`` (a ``HeadlessChromium``) at flight time
    ``time`` (what dragging the page's time slider does)."""
    browser.evaluate(f"(viewer.animator.pause(), viewer.animator.seek({float(time)!r}), true)")


def screenshots(page, shots, *, window_size=(1024, 768), chromium: str | None = None) -> list:
    """Renders the replay ``page`` in one headless Chromium with no network, once
    per ``(flight_time, image)`` in ``shots``; returns the PNG paths written.

    Raises:
        drake_reach.browser.BrowserError: if there is no Chromium (its message
            says how to install one) or the page does not load.
    """
    from drake_reach.browser import HeadlessChromium

    written = []
    with HeadlessChromium(window_size=window_size, chromium=chromium) as browser:
        browser.open(Path(page).resolve().as_uri())
        browser.wait_for(RECORDING_LOADED)
        for time, image in shots:
            show_flight_time(browser, time)
            written.append(browser.screenshot(image))
    return written


def screenshot(page, image, *, flight_time: float = 3.0, window_size=(1024, 768),
               chromium: str | None = None) -> Path:
    """Renders the replay ``page`` at ``flight_time`` to the PNG ``image``
    (``screenshots`` with one shot)."""
    return screenshots(page, [(flight_time, image)], window_size=window_size,
                       chromium=chromium)[0]
