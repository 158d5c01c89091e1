"""Gains through ``add_mission`` alone: the mission of Algorithm 1 flown by a slower
attitude loop and other tracking gains, with no other change to the Diagram.

``add_mission(builder, scenario, mode, cascade_gains=drake_reach.CascadeGains(
attitude_frequency=12.0), tracking_gains=(K_P, K_D))`` builds the cascade (Fig. 2)
with roll and pitch loops at omega_n = 12 rad/s instead of the vehicle's 20, and
gives the online simulation (Sec. IV-B) the tracking law's gains. The scheduler's
lag model follows the cascade flown (``settings.lag_model``): its tubes expect the
slower vehicle's lag, so the realized eta_u stays inside their U
(``input_bound_violations``) and the flight inside its tubes (``tube_escapes``).
Drawn: both flights from above, and their drift |p - p_tau| against lambda_d.
Run: ``python diagrams/gains.py [SCENARIO] [MODE]``; writes
``diagrams/output/gains.png``.
"""

import pathlib
import sys

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import drake_reach
from drake_reach import plotting

OUTPUT = pathlib.Path(__file__).resolve().parent / "output"

#: The slower attitude loop (rad/s) and the tracking law's (K_P, K_D) flown here.
ATTITUDE_FREQUENCY = 12.0
TRACKING_GAINS = (6.0, 5.0)


def fly(scenario="square", mode="safety-liveness", seed=0, *,
        cascade_gains=None, tracking_gains=None):
    """Builds the mission with ``add_mission(..., cascade_gains=, tracking_gains=)``,
    simulates and evaluates it; returns (result, parts)."""
    builder = DiagramBuilder()
    parts = drake_reach.add_mission(builder, scenario, mode, seed=seed,
                                    cascade_gains=cascade_gains,
                                    tracking_gains=tracking_gains)
    simulator = Simulator(builder.Build())
    drake_reach.configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    return drake_reach.evaluate_mission(parts, simulator.get_context()), parts


def drift(result) -> np.ndarray:
    """|p - p_tau| at each logged instant, m."""
    return np.linalg.norm(result.states[:, :2] - result.planned_positions, axis=1)


def draw(flights, path):
    """``flights``: {label: result}; each from above, then the drift over time."""
    plt = plotting.pyplot()
    figure, axes = plt.subplots(1, len(flights) + 1, figsize=(5.2 * (len(flights) + 1), 5))
    for axis, (label, result) in zip(axes, flights.items()):
        plotting.draw_mission(axis, result, title=f"{label}: {result.checks} checks, "
                              f"max drift {100 * result.max_drift:.1f} cm")
        axis.legend(fontsize=7, loc="center", framealpha=0.9)
    timeline = axes[-1]
    for label, result in flights.items():
        timeline.plot(result.times, 100 * drift(result), label=label)
    deviation = next(iter(flights.values())).scenario.schedule.deviation
    timeline.axhline(100 * deviation, color="tab:purple", linestyle="--", label="lambda_d")
    timeline.set(xlabel="time (s)", ylabel="|p - p_tau| (cm)",
                 title="drift from the plan in force")
    timeline.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def main(scenario="square", mode="safety-liveness", seed=0):
    OUTPUT.mkdir(exist_ok=True)
    slow = drake_reach.CascadeGains(attitude_frequency=ATTITUDE_FREQUENCY)
    default, _ = fly(scenario, mode, seed)
    result, parts = fly(scenario, mode, seed, cascade_gains=slow,
                        tracking_gains=TRACKING_GAINS)
    flights = {f"{default.scenario.name}, attitude loop "
               f"{parts.scenario.vehicle.attitude_frequency:g} rad/s": default,
               f"{ATTITUDE_FREQUENCY:g} rad/s, K_P, K_D = {TRACKING_GAINS}": result}
    draw(flights, OUTPUT / "gains.png")
    settings = parts.scheduler.settings
    print(f"cascade flown at {parts.cascade.gains.attitude_frequency:g} rad/s; the "
          f"scheduler's lag model: {settings.lag.model}; tracking gains "
          f"{settings.planner.gains}")
    for label, flown in flights.items():
        print(f"{label}: {flown.outcome}, {flown.checks} checks, max drift "
              f"{100 * flown.max_drift:.1f} cm, input-bound violations "
              f"{flown.input_bound_violations}, tube escapes {flown.tube_escapes} of "
              f"{flown.tube_samples_checked} samples")
    print(f"wrote {OUTPUT / 'gains.png'}")
    return result, parts


if __name__ == "__main__":
    main(*sys.argv[1:3])
