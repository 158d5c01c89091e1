"""How far the nonlinear cascade misses the linear lag model under a closed velocity
loop's commands (issue 22): the residual the tubes' eta_u must cover.

The vehicle (quadrotor + PID cascade, ``cascade_flight.fly_commands``) flies a
jerk-limited plan plus a feedback that jumps every tick, as a velocity loop with
gain K_v and a sensor error of radius r_V commands (``K_v (v_nom - v_meas)``: a
slowly varying part and up to ``2 K_v r_V`` from tick to tick). The linear model's
lag ``e_lin = u - H[u]`` (``H = omega_n^2 / (s + omega_n)^2``) is integrated exactly
from hover; the residual is ``|e_flown - e_lin|``. The tubes assume it is at most
``(LAG_MARGIN - 1)`` times a bound of ``|e_lin|`` on the step (plus
``RESIDUAL_FLOOR``); the triangle bound ``attitude_lag.lag_error_bound`` of the same
commands, which counts every jump, is shown for comparison.

    python analysis/feedback_residual.py
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

# `python analysis/feedback_residual.py` puts analysis/ on sys.path.
from cascade_flight import fly_commands
from drake_reach.attitude_lag import RESIDUAL_FLOOR
from drake_reach.attitude_lag import lag_error_bound
from drake_reach.cascade import CascadeGains
from drake_reach.linear_model import expm
from drake_reach.mission import LAG_MARGIN

RESULTS = pathlib.Path(__file__).parent / "results" / "feedback_residual.md"
DT = 1.0 / 40.0


def commands_with_feedback(seed, count, gain, sensor_radius, jerk=0.7):
    rng = np.random.default_rng(seed)
    jerks = np.repeat(rng.uniform(-jerk, jerk, size=(count // 40 + 1, 2)), 40, axis=0)[:count]
    plan = np.cumsum(jerks * DT, axis=0)
    slow = np.cumsum(rng.normal(scale=0.004, size=(count, 2)), axis=0)
    slow = 0.05 * slow / max(1e-9, np.abs(slow).max())
    directions = rng.normal(size=(count, 2))
    jitter = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    jitter *= gain * sensor_radius * rng.uniform(0.5, 1.0, size=(count, 1))
    return plan, plan + slow + jitter


def linear_lag(commands, times, omega):
    """e_lin(t) = u(t) - y(t) of the filter from hover, at ``times`` (exact ZOH)."""
    A = np.array([[0.0, 1.0], [-omega**2, -2.0 * omega]])
    B = np.array([0.0, omega**2])
    state = np.zeros((2, 2))                    # per axis [y, y']
    result = np.empty((len(times), 2))
    done = 0.0
    order = np.argsort(times)

    def advance(state, command, duration):
        augmented = np.zeros((3, 3))
        augmented[:2, :2] = A * duration
        augmented[:2, 2] = B * duration
        exponential = expm(augmented)
        return state @ exponential[:2, :2].T + np.outer(command, exponential[:2, 2])

    k = 0
    for index in order:
        t = times[index]
        while (k + 1) * DT <= t + 1e-12:
            state = advance(state, commands[k], (k + 1) * DT - done)
            done = (k + 1) * DT
            k += 1
        local = advance(state, commands[min(k, len(commands) - 1)], t - done)
        result[index] = commands[min(k, len(commands) - 1)] - local[:, 0]
    return result


def measure(seed, gain, sensor_radius, count=320):
    omega = CascadeGains().attitude_frequency
    plan, commands = commands_with_feedback(seed, count, gain, sensor_radius)
    flight = fly_commands(commands, DT, log_period=1.0 / 1024.0)
    off_tick = np.abs(flight.times / DT - np.round(flight.times / DT)) > 1e-6
    times = flight.times[off_tick]
    flown = -flight.acceleration_errors()[off_tick]
    predicted = linear_lag(commands, times, omega)
    steps = np.minimum((times / DT).astype(int), count - 1)
    residual = np.linalg.norm(flown - predicted, axis=1)
    magnitude = np.zeros(count)
    np.maximum.at(magnitude, steps, np.linalg.norm(predicted, axis=1))
    triangle = lag_error_bound(commands, DT, omega)
    plan_triangle = lag_error_bound(plan, DT, omega)
    per_step = np.zeros(count)
    np.maximum.at(per_step, steps, residual)
    return dict(residual=per_step.max(), ratio=float(np.max(per_step / (magnitude + 1e-12))),
                magnitude=magnitude.max(), triangle=triangle.max(),
                plan_triangle=plan_triangle.max(),
                allowed=float(np.min((LAG_MARGIN - 1.0) * magnitude + RESIDUAL_FLOOR
                                     - per_step)))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args(argv)
    rows = []
    for gain, radius in ((5.0, 0.01), (5.0, 0.05), (8.0, 0.02)):
        for seed in range(args.seeds):
            m = measure(seed, gain, radius)
            rows.append(f"| {gain:g} | {radius:g} | {seed} | {m['residual']:.2e} | "
                        f"{m['magnitude']:.3f} | {m['ratio']:.2e} | {m['triangle']:.3f} | "
                        f"{m['plan_triangle']:.3f} | {m['allowed']:.2e} |")
            print(rows[-1], flush=True)
    text = ("# The cascade's residual under a closed velocity loop's commands\n\n"
            "Regenerate: `python analysis/feedback_residual.py`\n\n"
            + __doc__.split("\n\n", 1)[1].split("    python")[0]
            + "| K_v (1/s) | r_V (m/s) | seed | max residual (m/s^2) | max abs(e_lin) | "
            "max residual / abs(e_lin) on its step | triangle bound of the flown "
            "commands | triangle bound of the plan | least slack of the assumed bound |\n"
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n" + "\n".join(rows) + "\n")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
