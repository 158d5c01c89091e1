"""The README's teaching figures, from real flights of the paper's square (seed 0).

Writes, in ``docs/figures/``: the safety-liveness and safety flights from above
(lambda_d corridor where promised, checks labelled by reason, each tube only while
in force), the schedule over time (t_c, t_d, t_{s+1} per check) and the GIF
animation; and ``docs/replay.png``, headless Chromium's offline screenshot of the
3-D replay (``diagrams/output/replay.html``) stopped at ``REPLAY_TIME``, just
before the flight's second check, when the reach set in force is near its largest.
Run: ``python diagrams/teaching_figures.py`` (the screenshot needs a Chromium,
Debian: ``apt-get install chromium``; without one the other figures are still
written).
"""

import pathlib

from drake_reach.browser import find_chromium
from drake_reach.mission import simulate
from drake_reach.plotting import animate_mission, plot_mission, plot_schedule
from drake_reach.replay import screenshot, write_replay

ROOT = pathlib.Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
REPLAY_SHOT = ROOT / "docs" / "replay.png"
OUTPUT = ROOT / "diagrams" / "output"
#: The flight time docs/replay.png shows (s).
REPLAY_TIME = 2.4


def replay_figure(flight) -> list[pathlib.Path]:
    """Writes the replay page of ``flight`` and, with a Chromium, its screenshot at
    ``REPLAY_TIME``; returns the files written."""
    OUTPUT.mkdir(parents=True, exist_ok=True)
    page = OUTPUT / "replay.html"
    write_replay(flight, page)
    if find_chromium() is None:
        print("no Chromium found: docs/replay.png not refreshed")
        return [page]
    screenshot(page, REPLAY_SHOT, flight_time=REPLAY_TIME)
    return [page, REPLAY_SHOT]


def main(frames_per_second: float = 4.0, *, replay: bool = True):
    FIGURES.mkdir(parents=True, exist_ok=True)
    flights = {mode: simulate("square", mode, seed=0) for mode in ("safety-liveness", "safety")}
    for mode, result in flights.items():
        plot_mission(result, FIGURES / f"square_{mode}.png")
    main_flight = flights["safety-liveness"]
    plot_schedule(main_flight, FIGURES / "square_schedule.png")
    frames = animate_mission(main_flight, FIGURES / "square_safety-liveness.gif",
                             frames_per_second=frames_per_second)
    written = [*(FIGURES / f"square_{mode}.png" for mode in flights),
               FIGURES / "square_schedule.png", FIGURES / "square_safety-liveness.gif"]
    if replay:
        written += replay_figure(main_flight)
    print(f"{main_flight.checks} checks, {frames} GIF frames; wrote "
          + ", ".join(str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
                      for path in written))


if __name__ == "__main__":
    main()
