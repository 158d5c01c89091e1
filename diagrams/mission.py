"""Algorithm 1 as one Drake Diagram: the quadrotor (eq. 2) in wind, behind the PID
cascade, flown open loop by the zero-order-hold input player, with the
self-triggered scheduler checking the state only when its reach tube says so.

Builds the mission Diagram for the paper's square (Sec. VI) in safety-liveness
mode, renders its graph, simulates it and draws the flight (Fig. 5(c)-like).
Run: ``python diagrams/mission.py [SCENARIO] [MODE]``; writes
``diagrams/output/mission.svg`` (graph) and ``diagrams/output/mission.png`` (flight).
"""

import pathlib
import sys

from drake_reach.mission import build_mission_diagram, simulate
from drake_reach.rendering import render_diagram

OUTPUT = pathlib.Path(__file__).resolve().parent / "output"


def main(scenario="square", mode="safety-liveness", seed=0):
    OUTPUT.mkdir(exist_ok=True)
    diagram, _ = build_mission_diagram(scenario, mode, seed)
    render_diagram(diagram, OUTPUT / "mission.svg", max_depth=1)

    result = simulate(scenario, mode, seed)
    result.plot(OUTPUT / "mission.png")
    times = ", ".join(f"{t:.2f}" for t in result.check_times[:8])
    more = ", ..." if result.checks > 8 else ""
    print(f"{scenario} ({mode}, seed {seed}): {result.checks} checks at {times}{more} s; "
          f"max drift {100 * result.max_drift:.1f} cm, min clearance "
          f"{100 * result.min_clearance:.1f} cm, tube escapes {result.tube_escapes}; "
          f"{result.real_time_factor:.0f}x real time")
    print(f"wrote {OUTPUT / 'mission.svg'} and {OUTPUT / 'mission.png'}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
