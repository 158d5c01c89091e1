"""Fig. 2 in Drake: the eq. 2 quadrotor behind the PID cascade, flying open loop in
x-y under ZOH acceleration commands, in wind.

Builds plant + cascade + wind + a commanded acceleration profile (the smooth
square manoeuvre plus a command doublet at t = 5 s: +-0.3 m/s^2 for 0.25 s each,
command steps like those at replans), simulates 20 s, plots the path, x, y, z,
the attitudes and the acceleration error e(t) = a_xy_true - u - k o w, and renders
the Diagram's graph.
Run: ``python diagrams/cascade_step.py``; writes ``diagrams/output/cascade_step.svg``
(graph) and ``cascade_step.png`` (plot).
"""

import pathlib

import numpy as np

from drake_reach.rendering import render_diagram
from drake_reach.wind import WindSource

from drake_reach.cascade_flight import build_cascade_diagram, fly_commands, \
    square_manoeuvre_commands  # noqa: E402

OUTPUT = pathlib.Path(__file__).resolve().parent / "output"
DT = 1.0 / 40.0
DRAG = (0.1, 0.1)


def wind():
    return WindSource(mean=(0.05, -0.03), gust_shape=0.01, seed=1)


def commands():
    u = square_manoeuvre_commands(DT)[:800]
    u[200:210] += (0.0, 0.3)     # +0.3 m/s^2 for 0.25 s, then -0.3: no net velocity
    u[210:220] -= (0.0, 0.3)
    return u


def main():
    OUTPUT.mkdir(exist_ok=True)
    diagram, _ = build_cascade_diagram(commands(), DT, drag=DRAG, wind_source=wind())
    render_diagram(diagram, OUTPUT / "cascade_step.svg", max_depth=2)

    flight = fly_commands(commands(), DT, drag=DRAG, wind_source=wind(), log_period=1 / 256)
    error = flight.acceleration_errors()
    planned = np.cumsum(np.cumsum(commands(), axis=0) * DT, axis=0) * DT

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplot_mosaic([["path", "position"], ["path", "attitude"],
                                       ["path", "command"], ["path", "error"]],
                                      figsize=(13, 9), width_ratios=[1, 1.4])
    t, q = flight.times, flight.states
    axes["path"].plot(planned[:, 0], planned[:, 1], "--", label="commands, no wind (eq. 3)")
    axes["path"].plot(q[:, 0], q[:, 1], label="flown (eq. 2 + cascade, wind)")
    axes["path"].set_aspect("equal")
    axes["path"].set_xlabel("x (m)")
    axes["path"].set_ylabel("y (m)")
    for index, name in [(0, "x"), (1, "y"), (2, "z")]:
        axes["position"].plot(t, q[:, index], label=name)
    axes["position"].set_ylabel("position (m)")
    for index, name in [(3, "roll phi"), (4, "pitch theta"), (5, "yaw psi")]:
        axes["attitude"].plot(t, q[:, index], label=name)
    axes["attitude"].set_ylabel("attitude (rad)")
    axes["command"].plot(t, flight.commands[:, 0], label="u_x (m/s^2)")
    axes["command"].plot(t, flight.commands[:, 1], label="u_y (m/s^2)")
    axes["command"].plot(t, flight.wind[:, 0], ":", label="wind w_x (m/s)")
    axes["command"].plot(t, flight.wind[:, 1], ":", label="wind w_y (m/s)")
    axes["error"].plot(t, np.linalg.norm(error, axis=1), label="|e| = |a_xy - u - k w| (m/s^2)")
    axes["error"].set_xlabel("time (s)")
    for axis in axes.values():
        axis.legend(loc="upper right", fontsize=8)
        axis.grid(alpha=0.3)
    axes["position"].set_title("Quadrotor (eq. 2) + PID cascade, open loop in x-y, in wind")
    figure.tight_layout()
    figure.savefig(OUTPUT / "cascade_step.png", dpi=110)
    print(f"wrote {OUTPUT / 'cascade_step.svg'} and {OUTPUT / 'cascade_step.png'}; "
          f"sup|e| = {np.linalg.norm(error, axis=1).max():.4f} m/s^2, "
          f"max |z - 1| = {np.abs(q[:, 2] - 1).max():.1e} m")


if __name__ == "__main__":
    main()
