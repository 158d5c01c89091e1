"""Measures the cascade's actuator-noise bound N_a (issue 3, Sec. 5).

The tube of eq. 3 assumes that the PID cascade delivers the commanded horizontal
acceleration up to eta_u in eps(0, N_a) at every instant:

    e(t) = a_xy_true(t) - u(t) - k o w(t)  in  eps(0, N_a),

with ``a_xy_true = dv_xy/dt`` of the eq. 2 plant and u the ZOH command (dt = 1/40 s).
This script flies the square manoeuvre (``square_manoeuvre_commands``: spline
through (0,0), (2,0), (2,2), (0,2), (0,0), peak speed 0.75 m/s, from hover) through
plant + cascade, with and without replan-like command jumps, and reports sup |e|
sampled every 1/1024 s and just after every command step (exact there, see
``CascadeFlight.step_errors``). It compares the measurement with the linear
prediction ``|e(t)| <= sum_k g(t - t_k) |u_k - u_{k-1}|``, ``g(t) = (1 + w t) e^{-w t}``
(the step-error response of the critically damped attitude loop, w its pole), and
gives the integrated (velocity and position) error over 5 s windows re-anchored at
the true state, for information.

Run: ``python analysis/cascade_error.py`` (about 10 s); writes
``analysis/results/cascade_error.md``.
"""

from __future__ import annotations

import pathlib

import numpy as np

from drake_reach.cascade import CascadeGains

# `python analysis/cascade_error.py` puts analysis/ on sys.path.
from drake_reach.cascade_flight import fly_commands, square_manoeuvre_commands
from drake_reach.linear_model import LinearModel

# analysis/_report.py: `python analysis/<script>.py` puts analysis/ on sys.path.
from _report import write_report

DT = 1.0 / 40.0
HORIZON = 5.0          # the tube horizon T of the square scenario
JUMP = 0.3             # replan command steps, m/s^2
JUMP_SEEDS = range(5)
MARGIN = 1.25          # on the radius of the recommended N_a
RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "cascade_error.md"


def predicted_error_bound(commands: np.ndarray, times: np.ndarray, frequency: float):
    """``sum_k g(t - k dt) |Delta u_k|`` at ``times`` (linear attitude-loop theory)."""
    steps = np.linalg.norm(np.diff(np.vstack([[0.0, 0.0], commands]), axis=0), axis=1)
    step_times = np.arange(len(commands)) * DT
    bound = np.zeros(len(times))
    for t_k, size in zip(step_times, steps):
        if size == 0.0:
            continue
        lag = times - t_k
        active = lag >= 0.0
        bound[active] += size * (1.0 + frequency * lag[active]) * np.exp(
            -frequency * lag[active])
    return bound


def integrated_errors(flight, drag=(0.0, 0.0), horizon=HORIZON, every=0.25):
    """sup over windows of the state error against eq. 3 re-anchored at the truth.

    For each window start t_s (every ``every`` s) the double integrator is
    propagated exactly (ZOH) from the true [x, y, v_x, v_y](t_s) with the same u_k
    and no eta_u; returns (sup |position error|, sup |velocity error|) over all
    windows and their steps.
    """
    Ad, Bd, Gd = LinearModel.double_integrator(drag).discretize(DT)
    truth = flight.step_states[:, [0, 1, 6, 7]]
    wind = np.zeros((len(truth), 2))  # these runs fly without wind
    u = flight.step_commands
    window = int(round(horizon / DT))
    stride = int(round(every / DT))
    worst_position = worst_velocity = 0.0
    for start in range(0, len(truth) - 1, stride):
        model = truth[start].copy()
        for k in range(start, min(start + window, len(truth) - 1)):
            model = Ad @ model + Bd @ u[k] + Gd @ wind[k]
            error = truth[k + 1] - model
            worst_position = max(worst_position, float(np.linalg.norm(error[:2])))
            worst_velocity = max(worst_velocity, float(np.linalg.norm(error[2:])))
    return worst_position, worst_velocity


def measure(commands, label, gains):
    """Flies ``commands`` and returns the table row's numbers."""
    flight = fly_commands(commands, DT, gains=gains)
    dense = np.linalg.norm(flight.acceleration_errors(), axis=1)
    after_steps = np.linalg.norm(flight.step_errors(), axis=1)
    prediction = predicted_error_bound(commands, flight.step_times, gains.attitude_frequency)
    steps = np.linalg.norm(np.diff(np.vstack([[0.0, 0.0], commands]), axis=0), axis=1)
    position, velocity = integrated_errors(flight)
    return {
        "label": label,
        "sup_e": max(dense.max(), after_steps.max()),
        "sup_e_dense": dense.max(),
        "sup_e_after_steps": after_steps.max(),
        "predicted": prediction.max(),
        "largest_step": steps.max(),
        "max_tilt": float(np.abs(flight.states[:, 3:5]).max()),
        "altitude_error": float(np.abs(flight.states[:, 2] - 1.0).max()),
        "max_yaw": float(np.abs(flight.states[:, 5]).max()),
        "saturated": int(np.count_nonzero(np.any(flight.rotor_saturation != 0, axis=1))),
        "position": position,
        "velocity": velocity,
        "duration": len(commands) * DT,
    }


def main():
    gains = CascadeGains()
    rows = [measure(square_manoeuvre_commands(DT), "square, smooth (steps: ZOH only)",
                    gains)]
    for seed in JUMP_SEEDS:
        rows.append(measure(square_manoeuvre_commands(DT, jump_size=JUMP, seed=seed),
                            f"square + replan jumps {JUMP} m/s^2, seed {seed}", gains))
    take_off = measure(square_manoeuvre_commands(DT, smooth_ends=False),
                       "clamped spline: take-off and stop steps (information)", gains)
    worst = max(row["sup_e"] for row in rows)
    smooth = rows[0]["sup_e"]
    recommended = (MARGIN * worst) ** 2
    prediction_gap = max(row["sup_e"] - row["predicted"] for row in rows + [take_off])

    lines = [
        "# Cascade tracking error and the actuator-noise bound N_a",
        "",
        "Generated by `analysis/cascade_error.py` (issue 3, Sec. 5). Plant: eq. 2 with",
        "the Hummingbird parameters; cascade: `PidCascade` with default `CascadeGains`",
        f"(roll/pitch double pole at -{gains.attitude_frequency:g} rad/s, yaw "
        f"-{gains.yaw_frequency:g}, altitude triple pole",
        f"-{gains.altitude_frequency:g}); commands ZOH at dt = 1/40 s from hover at (0, 0, 1); "
        "RK3 at accuracy 1e-4",
        "(bench_cascade.md checks it against a tight reference); no wind: the wind enters",
        "plant and model identically through G, so it cancels from e.",
        "",
        "e(t) = a_xy_true(t) - u(t) - k o w(t). `sup|e|` is the larger of the dense",
        "samples (every 1/1024 s) and the exact values just after each command step.",
        "`predicted` is the linear attitude-loop bound max_t sum_k g(t - t_k) |Delta u_k|,",
        "g(t) = (1 + w t) exp(-w t). Position and velocity errors: the eq. 3 double",
        f"integrator re-anchored at the true state every 0.25 s and run {HORIZON:g} s with the",
        "same u_k and no eta_u; the sup over all windows (information only).",
        "",
        "| run | duration s | sup abs(e) m/s^2 | predicted | largest command step m/s^2 | "
        "sup pos. err. m | sup vel. err. m/s | max tilt rad | "
        "max abs(z - 1) m | max abs(psi) rad | saturated samples |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows + [take_off]:
        lines.append(
            f"| {row['label']} | {row['duration']:.2f} | {row['sup_e']:.4f} | "
            f"{row['predicted']:.4f} | {row['largest_step']:.4f} | "
            f"{row['position']:.4f} | {row['velocity']:.4f} | {row['max_tilt']:.4f} | "
            f"{row['altitude_error']:.2e} | {row['max_yaw']:.2e} | {row['saturated']} |")
    lines += [
        "",
        "## Reading",
        "",
        f"- Smooth square: sup|e| = {smooth:.4f} m/s^2, the attitude loop's lag behind a",
        "  smoothly varying command, about (2 zeta / omega_n) max|jerk| plus one ZOH step.",
        f"- With replan jumps of up to {JUMP} m/s^2: sup|e| = {worst:.4f} m/s^2. Right after a",
        "  command step the attitude has not moved yet, so e equals the step; sup|e| is",
        "  the largest command step plus the smooth lag.",
        f"- A plan that starts with a nonzero acceleration from hover is such a step: the",
        f"  clamped spline's {take_off['largest_step']:.3f} m/s^2 take-off gives "
        f"sup|e| = {take_off['sup_e']:.4f} m/s^2.",
        f"- The linear prediction is never exceeded by more than {prediction_gap:.1e} m/s^2.",
        "",
        "## Recommended N_a",
        "",
        f"With a {MARGIN:g}x margin on the radius:",
        "",
        f"- command steps of up to {JUMP} m/s^2 (the smooth square plus replan jumps):",
        f"  **N_a = {recommended:.3f} I** (radius {np.sqrt(recommended):.3f} m/s^2);",
        "- commands without steps beyond the ZOH's (each new plan starting at the",
        f"  acceleration being commanded): **N_a = {(MARGIN * smooth) ** 2:.5f} I** (radius "
        f"{MARGIN * smooth:.4f} m/s^2).",
        "",
        "Pointwise, N_a is set by the largest command step: a tube with input radius r",
        "grows its position radius like r t^2 / 2 "
        f"({0.5 * MARGIN * worst * HORIZON**2:.1f} m after {HORIZON:g} s for "
        f"r = {MARGIN * worst:.3f}), while",
        "the true position error stayed below the sup pos. err. column. Missions whose",
        "commands step by more (a plan starting at a nonzero acceleration from rest,",
        "larger replan jumps) need N_a >= (largest step + smooth lag)^2 I, which the",
        "linear prediction gives before flying.",
        "",
    ]
    write_report(RESULTS, lines)


if __name__ == "__main__":
    main()
