"""Figures that teach: the frames behind the animation and the replay (the reach set
in force, reset at each check), the GIF, the corridor, the check reasons and the
schedule over time, on real flights."""

import numpy as np
import pytest

from drake_reach import cli
from drake_reach.flight_frames import flight_frames, set_area, tube_in_force
from drake_reach.mission import simulate
from drake_reach import plotting


@pytest.fixture(scope="module")
def flight():
    return simulate("square", "safety-liveness", seed=0)


def _reset_frames(result, frames):
    """Indices of the first frame at or after the start of each tube after the first."""
    starts = [r.plan_start_time for r in result.records[1:] if r.tube is not None]
    times = np.array([frame.time for frame in frames])
    return [int(np.flatnonzero(times >= start - 1e-9)[0]) for start in starts]


def test_frames_are_on_a_fixed_grid_and_show_the_set_reset_at_each_check(flight):
    frames = flight_frames(flight, frames_per_second=4)
    times = np.array([frame.time for frame in frames])
    np.testing.assert_array_equal(times, np.arange(len(frames)) / 4.0)
    assert times[-2] < flight.times[-1] <= times[-1]
    resets = _reset_frames(flight, frames)
    tubes = [r for r in flight.records[1:] if r.tube is not None]
    assert len(resets) == len(tubes) == flight.checks - 2   # not the first, nor the goal's
    for n, record in zip(resets, tubes):
        before, after = frames[n - 1], frames[n]
        # The new tube's sample at the frame's instant, within a frame of its start.
        assert flight.records[after.record_index] is record
        k = round((after.time - record.plan_start_time) / record.tube.dt)
        assert after.tube_sample == k and 0 <= k <= 10
        assert np.allclose(after.position_set.center, record.tube.position(k).center)
        assert set_area(after.position_set) < 0.2 * set_area(before.position_set)
    # Between checks the set in force is the same tube's, sample by sample.
    for frame in frames:
        index, k = tube_in_force(flight.records, frame.time)
        assert (index, k) == (frame.record_index, frame.tube_sample)
        if k >= 0:
            assert flight.records[index].plan_start_time <= frame.time + 1e-9
    # After the final check there is no tube in force.
    assert frames[-1].position_set is None and frames[-1].checks_so_far == flight.checks


@pytest.mark.slow
def test_gif_frames_show_the_reset(flight, tmp_path):
    from PIL import Image

    path = tmp_path / "flight.gif"
    count = plotting.animate_mission(flight, path, frames_per_second=2)
    frames = flight_frames(flight, frames_per_second=2)
    assert count == len(frames)
    image = Image.open(path)
    assert image.n_frames == count

    def orange(n):
        image.seek(n)
        pixels = np.asarray(image.convert("RGB")).astype(int)
        top = pixels[: int(0.72 * pixels.shape[0])]      # the top view, not the strip
        r, g, b = top[..., 0], top[..., 1], top[..., 2]
        # The set's orange over white or the corridor's blue has g well above b
        # (the red plan line's anti-aliasing does not).
        return int(np.sum((r > 200) & (r - g > 20) & (g - b > 20)))

    # The legend's orange patch is in every frame; the last frame (after the final
    # check) has no set in force and shows only it.
    legend = orange(count - 1)
    resets = _reset_frames(flight, frames)
    large = 0
    for n in resets:
        # Just after a check the set in force is eps(y, N_x), about 1 cm: a few pixels.
        assert orange(n) - legend < 30, f"frame {n} (t = {frames[n].time:.2f} s)"
        if set_area(frames[n - 1].position_set) > 0.02:      # radius > 8 cm
            large += 1
            assert orange(n - 1) - legend > 150, f"frame {n - 1} (t = {frames[n - 1].time:.2f} s)"
    assert large >= 5


@pytest.mark.slow
def test_animate_option_writes_a_gif(tmp_path, capsys):
    out = tmp_path / "experiment.gif"
    assert cli.main(["simulate", "experiment", "--mode", "safety", "--animate", str(out)]) == 0
    assert out.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    assert "checks" in capsys.readouterr().out


def test_check_reasons_are_the_previous_decisions(flight):
    reasons = flight.check_reasons
    assert reasons[0] == "start"
    for before, reason in zip(flight.records, reasons[1:]):
        assert reason == before.reason
    assert set(reasons) <= set(plotting.REASON_COLORS)
    assert "deviation" in reasons          # safety-liveness checks before lambda_d
    periodic = simulate("line", "periodic", seed=0)
    assert set(periodic.check_reasons[1:]) == {"rate"}


def test_corridor_is_the_points_within_lambda_d_of_the_plan(flight):
    path = plotting.corridor_path(flight)
    half_width = flight.scenario.schedule.deviation
    planned = flight.planned_positions[~np.isnan(flight.planned_positions[:, 0])]
    rng = np.random.default_rng(0)
    samples = planned[rng.integers(len(planned), size=200)]
    directions = rng.normal(size=(200, 2))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    inside = samples + 0.9 * half_width * directions
    outside_candidates = samples + 1.1 * half_width * directions
    distance = np.min(np.linalg.norm(outside_candidates[:, None] - planned[None], axis=2), axis=1)
    outside = outside_candidates[distance > 1.05 * half_width]
    # A compound path of same-orientation discs: contains_points uses non-zero winding.
    assert path.contains_points(inside).all()
    assert len(outside) > 20 and not path.contains_points(outside).any()


def test_schedule_rows_are_eq_6(flight):
    rows = plotting.schedule_rows(flight)
    assert len(rows) == flight.checks - 1
    horizon = flight.scenario.schedule.horizon
    for row in rows:
        assert row["start"] < row["next_time"] <= row["start"] + horizon + 1e-9
        firsts = [t for t in (row["collision_time"], row["deviation_time"]) if t is not None]
        if row["reason"] in ("collision", "deviation"):
            assert row["next_time"] <= min(firsts) + 1e-9
        if row["reason"] == "horizon":
            assert row["next_time"] == pytest.approx(row["horizon_end"])


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["safety-liveness", "safety", "periodic", "open-loop"])
def test_flight_and_schedule_figures(tmp_path, mode):
    result = simulate("line", mode, seed=0)
    plotting.plot_mission(result, tmp_path / "flight.png")
    plotting.plot_schedule(result, tmp_path / "schedule.png")
    for name in ("flight.png", "schedule.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _teaching_figures(tmp_path, monkeypatch):
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "diagrams" / "teaching_figures.py"
    spec = importlib.util.spec_from_file_location("teaching_figures", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "FIGURES", tmp_path / "figures")
    monkeypatch.setattr(module, "REPLAY_SHOT", tmp_path / "replay.png")
    monkeypatch.setattr(module, "OUTPUT", tmp_path / "output")
    return module


@pytest.mark.slow
def test_teaching_figures_script_writes_the_readme_gallery(tmp_path, monkeypatch):
    module = _teaching_figures(tmp_path, monkeypatch)
    module.main(frames_per_second=1, replay=False)
    for name in ("square_safety-liveness.png", "square_safety.png", "square_schedule.png"):
        assert (tmp_path / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "figures" / "square_safety-liveness.gif").read_bytes()[:6] == b"GIF89a"
    # The README shows the kept copies.
    root = module.ROOT
    readme = (root / "README.md").read_text()
    for name in ("docs/replay.png", "docs/figures/square_safety-liveness.gif",
                 "docs/figures/square_safety-liveness.png", "docs/figures/square_schedule.png"):
        assert name in readme and (root / name).is_file()


@pytest.mark.slow
def test_teaching_figures_script_makes_the_replay_screenshot(flight, tmp_path, monkeypatch):
    """docs/replay.png is made by the script from today's flight, and shows the set
    in its own colour (the browser test: skipped, or failed, without Chromium)."""
    from browser_support import require_browser, set_colour_pixels

    require_browser()
    module = _teaching_figures(tmp_path, monkeypatch)
    written = module.replay_figure(flight)
    assert written == [tmp_path / "output" / "replay.html", tmp_path / "replay.png"]
    from PIL import Image

    pixels = np.asarray(Image.open(tmp_path / "replay.png").convert("RGB")).astype(int)
    assert pixels.shape == (768, 1024, 3)
    index, k = tube_in_force(flight.records, module.REPLAY_TIME)
    assert set_area(flight.records[index].tube.position(k)) > 0.1    # radius > 18 cm
    assert set_colour_pixels(pixels) > 3000


@pytest.mark.slow
def test_moving_obstacles_are_drawn_where_they_truly_went(tmp_path):
    # A moving obstacle is drawn on its logged true path and where it came closest
    # to the vehicle, not as a static dot at its start; the GIF moves it.
    result = simulate("crossing", "safety-liveness", seed=0)
    plt = plotting.pyplot()
    figure, axes = plt.subplots()
    plotting.draw_mission(axes, result)
    lines = axes.get_lines()
    paths = [line for line in lines if line.get_label() == "moving obstacle's true path"]
    assert len(paths) == 1
    np.testing.assert_array_equal(paths[0].get_xydata(), result.obstacle_positions[:, 0])
    assert not [line for line in lines if line.get_marker() == "o"
                and line.get_color() == "red"]          # no dot at (4, -6.6)
    (time, position, then), = plotting.closest_approach(result)
    vehicle = np.stack([np.interp(result.obstacle_times, result.times, result.states[:, i])
                        for i in range(2)], axis=1)
    gaps = np.linalg.norm(result.obstacle_positions[:, 0] - vehicle, axis=1)
    np.testing.assert_allclose(then, [np.interp(time, result.times, result.states[:, i])
                                      for i in range(2)])
    assert np.linalg.norm(position - then) == pytest.approx(gaps.min())
    disc = [line for line in lines if line.get_label().startswith("... at its closest")]
    radius = 0.3 + result.scenario.vehicle.radius
    np.testing.assert_allclose(np.linalg.norm(disc[0].get_xydata() - position, axis=1),
                               radius)
    plt.close(figure)
    np.testing.assert_allclose(plotting.moving_obstacle_positions(result, 0.0), [[4.0, -6.6]])
    assert plotting.moving_obstacle_positions(simulate("line", "safety", 0), 1.0).shape == (0, 2)
    assert plotting.animate_mission(result, tmp_path / "crossing.gif", frames_per_second=1) > 0
