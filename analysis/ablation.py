"""Where the checks go: the sources of conservatism in the tubes, one at a time.

    python analysis/ablation.py [--seeds S] [--workers W] [--out FILE]

Flies ``square`` and ``experiment`` in safety and safety-liveness over seeds
0..S-1 (default 20) in each configuration below and writes
``analysis/results/ablation.md``: checks, max drift and mission time beside the
guarantee counters (tube escapes over samples tested, liveness violations,
collisions, uncertified seconds, goals reached). Then it measures how tight each
bound is on its own (outer ellipsoid against the exact Minkowski sum, the Gramian
against the Aumann integral, the SDP against the closed form, the cascade-lag
prediction against the nonlinear vehicle, the realized eta_u against U).

Configurations (``BASE`` is the library's default; each other row changes one thing):

- ``bounded lag``: the cascade's lag as a noise inside eta_u
  (``schedule.cascade_lag = "bounded"``, U = 0.15 m/s^2 on square): the numbers
  before the predicted lag, the old Table I.
- ``predicted lag`` (BASE): the tubes follow the lag's prediction; eta_u covers
  the injected noise and the prediction's 25% margin.
- ``jerk limit x2``: the planner may turn twice as hard (``mission.jerk_limit``).
- ``no goal lead``: no check moved to a second before an intermediate goal.
- ``SDP bound``: the tubes' Minkowski bound by the MathematicalProgram SDP
  (``sdp_position_trace``, the definition) instead of its closed-form optimum,
  the default (the same answer, to solver tolerance: docs/reachability.md).
- ``known mean wind`` (oracle, not sound for an unknown wind): the tubes centred
  on the true wind with no wind uncertainty.
- ``no lag margin`` (oracle, not kept): eta_u without the prediction's margin,
  relying on the measured 0.14% prediction error.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
from pathlib import Path

import numpy as np

from drake_reach.experiments import Job, ProgressBar, fly
from drake_reach.scenario import load_scenario

# `python analysis/ablation.py` puts analysis/ on sys.path.
from _report import write_report

RESULTS = Path(__file__).resolve().parent / "results"
SCENARIOS = ("square", "experiment")
MODES = ("safety", "safety-liveness")
BASE = "predicted lag"

#: Table I on `square` (seeds 0-19) where this work started, as recorded in
#: analysis/results/table1.md at commit 9047b50 (`git show 9047b50:analysis/results/
#: table1.md`): mode -> (checks mean, checks std, mission time s, mean max drift cm).
#: The lag bounded as noise, the planner's earlier fallbacks. Quoted, not flown here.
RECORDED_BEFORE = {"safety": (11.7, 1.8, 25.23, 22.59),
                   "safety-liveness": (14.4, 0.9, 20.07, 7.96)}
RECORDED_COMMIT = "9047b50"


def configurations(scenario_name: str) -> dict:
    """Row label -> (scenario overrides, scheduler-settings overrides)."""
    from drake_reach.cascade import CascadeGains
    from drake_reach.ellipsoid import Ellipsoid
    from drake_reach.settings import jerk_limit

    scenario = load_scenario(scenario_name)
    derived = jerk_limit(scenario, CascadeGains().attitude_frequency)
    wind = np.asarray(scenario.uncertainty.wind, dtype=float)
    known_wind = Ellipsoid(wind, np.asarray(scenario.uncertainty.gust, dtype=float))
    return {
        "bounded lag": ({"schedule.cascade_lag": "bounded"}, {}),
        BASE: ({}, {}),
        "jerk limit x2": ({"mission.jerk_limit": 2.0 * derived}, {}),
        "no goal lead": ({}, {"timing.goal_lead_time": 0.0}),
        "SDP bound": ({}, {"tube.method": "sdp_position_trace"}),
        "known mean wind (oracle)": ({}, {"tube.wind_bound": known_wind}),
        "no lag margin (oracle)": ({}, {"lag.margin": 1.0}),
    }


def labelled_jobs(seeds: int) -> list[tuple[tuple, Job]]:
    """((scenario, mode, row label), Job) for every flight of the ablation."""
    out = []
    for name in SCENARIOS:
        for label, (overrides, settings) in configurations(name).items():
            for mode in MODES:
                for seed in range(seeds):
                    out.append(((name, mode, label),
                                Job(name, mode, seed, dict(overrides), dict(settings))))
    return out


def summarize(records) -> dict:
    """The row's numbers: means/spreads of the performance, sums of the counters."""
    def column(key):
        return np.array([float(r[key]) for r in records])

    errors = [r for r in records if "error" in r]
    if errors:
        raise RuntimeError(f"{len(errors)} flights failed, e.g. {errors[0]['error']}")
    return {
        "flights": len(records),
        "checks": column("checks"),
        "mission_time": column("mission_time_s"),
        "max_drift": column("max_drift_m"),
        "escapes": int(column("tube_escapes").sum()),
        "samples": int(column("tube_samples_checked").sum()),
        "liveness": int(column("liveness_violations").sum()),
        "collisions": int(sum(bool(r["collided"]) for r in records)),
        "uncertified": float(column("uncertified_time_s").sum()),
        "goals": int(sum(bool(r["goal_reached"]) for r in records)),
        "input_radius": float(np.nanmax([r.get("largest_tube_input_radius", math.nan)
                                          for r in records])),
    }


# --- how tight each bound is on its own -------------------------------------------


def tightness(seed: int = 0) -> list[tuple[str, str, str]]:
    """(bound, measured, what it means) rows for square's configuration."""
    from drake_reach.attitude_lag import RESIDUAL_FLOOR
    from drake_reach.attitude_lag import lag_error_bound
    from drake_reach.cascade import CascadeGains
    from drake_reach.ellipsoid import Ellipsoid
    from drake_reach.linear_model import LinearModel
    from drake_reach.mission import simulate
    from drake_reach.settings import LAG_MARGIN
    from drake_reach.reach_tube import reach_tube, step_noise_shapes

    scenario = load_scenario("square")
    dt, steps = scenario.dt, scenario.schedule.reach_sets
    model = LinearModel.double_integrator(drag=scenario.uncertainty.drag)
    result = simulate(scenario, "safety-liveness", seed)
    record = next(r for r in result.records if r.tube is not None)
    rows = []

    # 1. One outer ellipsoid against the exact support function of the Minkowski sum
    # Phi_k X_0 (+) sum_m Phi_m (E(W_eta) (+) E(W_d)), in 360 position directions.
    tube = record.tube
    Ad = model.discretize(dt)[0]
    w_eta, w_d = step_noise_shapes(model, dt, record.input_shape, scenario.wind_bound_shape())
    angles = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    directions = np.zeros((360, 4))
    directions[:, 0], directions[:, 1] = np.cos(angles), np.sin(angles)

    def support(shape):
        return np.sqrt(np.maximum(np.einsum("di,ij,dj->d", directions, shape, directions), 0))

    worst = 0.0
    power = np.eye(4)
    noise_support = np.zeros(360)
    for k in range(1, len(tube)):
        noise_support = noise_support + support(power @ w_eta @ power.T) + (
            support(power @ w_d @ power.T) if w_d is not None else 0.0)
        power = Ad @ power
        exact = support(power @ record.initial_set.shape @ power.T) + noise_support
        worst = max(worst, float(np.max(support(tube.shapes[k]) / exact)))
    rows.append(("one outer ellipsoid per sample vs the exact Minkowski sum",
                 f"{worst:.6f}x (largest support ratio, {len(tube) - 1} samples x 360 "
                 "directions)",
                 "exact-support tests would gain nothing here: every summand is a "
                 "disc in position (isotropic N_x, U, wind), and a sum of discs is a disc"))

    # 2. The per-step Gramian (Cauchy-Schwarz) against the Aumann integral: input
    # noise alone, from a point; the exact position radius is r t^2 / 2.
    radius = 0.05
    point = Ellipsoid(np.zeros(4), np.zeros((4, 4)))
    alone = reach_tube(LinearModel.double_integrator(), point, np.zeros((steps, 2)), dt,
                       radius**2 * np.eye(2), method="position_trace")
    times = dt * np.arange(1, steps + 1)
    radii = np.sqrt(np.linalg.eigvalsh(alone.shapes[1:, :2, :2])[:, -1])
    ratio = radii / (radius * times**2 / 2)
    rows.append(("Gramian bound of a step's noise vs the Aumann integral",
                 f"{ratio[0]:.3f}x after one step, {ratio[int(2.0 / dt) - 1]:.4f}x after 2 s, "
                 f"{ratio[-1]:.4f}x after {times[-1]:g} s",
                 "2/sqrt(3) on one step's position; propagated velocity noise dominates "
                 "after a few steps"))

    # 3. MathematicalProgram (the SDP per step, the definition) against its
    # closed-form optimum (the default).
    sdp = reach_tube(model, record.initial_set, record.plan.inputs, dt, record.input_shape,
                     disturbance=Ellipsoid(np.zeros(2), scenario.wind_bound_shape()),
                     method="sdp_position_trace")
    closed = reach_tube(model, record.initial_set, record.plan.inputs, dt,
                        record.input_shape,
                        disturbance=Ellipsoid(np.zeros(2), scenario.wind_bound_shape()),
                        method="position_trace")
    semi_sdp = np.sqrt(np.linalg.eigvalsh(sdp.shapes[1:, :2, :2]))
    semi_closed = np.sqrt(np.linalg.eigvalsh(closed.shapes[1:, :2, :2]))
    rows.append(("SDP (MathematicalProgram, Clarabel) vs closed-form minimum position trace",
                 f"{np.max(np.abs(semi_sdp / semi_closed - 1)):.1e} largest relative "
                 "difference of the position semi-axes",
                 "the LMI's feasible set is the closed form's family (docs/reachability.md)"))

    # 4. The lag prediction against the nonlinear vehicle, on this flight's commands.
    from drake_reach.cascade_flight import fly_commands

    grid = np.arange(0.0, result.player_times[-1] - 1e-9, dt)
    index = np.searchsorted(result.player_times, grid + 1e-9) - 1
    commands = result.player_commands[index]
    flight = fly_commands(commands, dt, log_period=1.0 / 1024.0)
    off_tick = np.abs(flight.times / dt - np.round(flight.times / dt)) > 1e-6
    frequency = CascadeGains().attitude_frequency
    flown = -flight.acceleration_errors()[off_tick]
    sample_times = flight.times[off_tick]
    changes = np.diff(np.vstack([np.zeros(2), commands]), axis=0)
    predicted = np.zeros_like(flown)
    for j, change in enumerate(changes):
        lag = sample_times - j * dt
        active = lag >= 0
        predicted[active] += ((1 + frequency * lag[active])
                              * np.exp(-frequency * lag[active]))[:, None] * change
    bound = lag_error_bound(commands, dt, frequency)[
        np.minimum((sample_times / dt).astype(int), len(commands) - 1)]
    miss = np.linalg.norm(flown - predicted, axis=1)
    busy = bound > 1e-2
    rows.append(("cascade-lag prediction vs the nonlinear vehicle",
                 f"missed by at most {miss.max():.1e} m/s^2, {np.max(miss[busy] / bound[busy]):.2%} "
                 f"of the lag bound L (lag up to {np.linalg.norm(flown, axis=1).max():.3f} m/s^2)",
                 f"the tubes assume {LAG_MARGIN - 1:.0%} of L + {RESIDUAL_FLOOR:g} m/s^2"))
    return rows


def _mean(values, digits=1) -> str:
    return f"{values.mean():.{digits}f} ± {values.std():.{digits}f}"


def markdown(rows: dict, seeds: int, tight, command: str) -> list[str]:
    lines = [
        "# Ablation: where the checks go",
        "",
        f"Generated by `{command}` ({platform.machine()}, Python "
        f"{platform.python_version()}). Seeds 0..{seeds - 1} of each scenario and mode; "
        "mean ± standard deviation over seeds for checks and mission time, the largest "
        "drift, and the guarantee counters summed over the flights: tube escapes over "
        "the samples tested (on every logged state, between samples included), "
        "liveness violations (safety-liveness), collisions, uncertified seconds, goals "
        "reached. Rows change one thing against `predicted lag`, the library's default; "
        "`bounded lag` is the previous default (the old Table I). Oracle rows use "
        "knowledge the vehicle does not have (or a margin we do not keep) and show "
        "what that source costs.",
        "",
    ]
    for scenario in SCENARIOS:
        for mode in MODES:
            lines += [f"## {scenario}, {mode}", "",
                      "| configuration | checks | mission time s | max drift m | largest U radius m/s^2 "
                      "| escapes / samples | liveness | collisions | uncertified s | goals |",
                      "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
            for label, row in rows[(scenario, mode)].items():
                lines.append(
                    f"| {label} | {_mean(row['checks'])} | {_mean(row['mission_time'])} "
                    f"| {row['max_drift'].max():.3f} | {row['input_radius']:.3f} "
                    f"| {row['escapes']} / {row['samples']:,} | {row['liveness']} "
                    f"| {row['collisions']} | {row['uncertified']:g} "
                    f"| {row['goals']} / {row['flights']} |")
            lines.append("")
    lines += ["## Before and after, `square`", "",
              f"Table I where this work started (recorded at commit {RECORDED_COMMIT}, "
              "quoted) beside this run's default row:", "",
              "| mode | checks before | checks now | mission time s before | now "
              "| mean max drift cm before | now |", "|---|---:|---:|---:|---:|---:|---:|"]
    for mode in MODES:
        checks, spread, time, drift = RECORDED_BEFORE[mode]
        row = rows[("square", mode)][BASE]
        lines.append(f"| {mode} | {checks:.1f} ± {spread:.1f} | {_mean(row['checks'])} "
                     f"| {time:.2f} | {row['mission_time'].mean():.2f} | {drift:.2f} "
                     f"| {100 * row['max_drift'].mean():.2f} |")
    lines.append("")
    lines += ["## How tight each bound is on its own (square, seed 0's first tube)", "",
              "| bound | measured | reading |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in tight]
    lines.append("")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds 0..S-1 (default 20)")
    parser.add_argument("--workers", type=int, default=None,
                        help="processes (default: the local cores)")
    parser.add_argument("--out", type=Path, default=RESULTS / "ablation.md",
                        help="Markdown output (default analysis/results/ablation.md)")
    arguments = parser.parse_args(argv)
    if arguments.seeds < 1:
        parser.error(f"--seeds must be >= 1, got {arguments.seeds}")
    labelled = labelled_jobs(arguments.seeds)
    records = fly([job for _, job in labelled], workers=arguments.workers,
                  progress=ProgressBar(len(labelled), "ablation"))
    grouped: dict = {}
    for ((scenario, mode, label), _), record in zip(labelled, records):
        grouped.setdefault((scenario, mode), {}).setdefault(label, []).append(record)
    rows = {key: {label: summarize(flights) for label, flights in labels.items()}
            for key, labels in grouped.items()}
    command = "python analysis/ablation.py" + (
        f" --seeds {arguments.seeds}" if arguments.seeds != 20 else "")
    write_report(arguments.out, markdown(rows, arguments.seeds, tightness(), command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
