"""A numpy prototype of Algorithm 1 with two-rate sensing, to estimate position checks.

Not the mission Diagram: the vehicle is the lagged linear model (eq. 3 with the
cascade's filter omega_n^2 / (s + omega_n)^2 in front of its inputs, ticks of dt,
exact ZOH), the actuator noise uniform in its ball and held per tick, the wind the
scenario's constant d. The schedule is the scheduler's (``online_simulation.replan``
with the fallback ladder, the predicted lag, U per plan, ``next_check``, the caps at
goal arrivals) written out in a loop, so that the two sensing modes can be compared
on the same vehicle before the core flies them:

- "position": today's tube (``reach_tube``, the closed-form position-trace bound,
  equal to the default SDP bound to solver tolerance);
- "two-rate": the velocity measured every tick with error uniform in E(0, V), the
  loop closed with gain K_v, the tube ``velocity_loop.velocity_loop_tube``.

Every check is counted (the first and the one that confirms the final goal too);
an escape is a true state outside tube[k] at a tick of its certified interval.

    python analysis/two_rate_prototype.py --seeds 20
"""

from __future__ import annotations

import argparse
import math
import pathlib
import time

import numpy as np

from drake_reach.attitude_lag import RESIDUAL_FLOOR, filter_state, lagged_discretization
from drake_reach.attitude_lag import predict_lag
from drake_reach.ellipsoid import Ellipsoid
from drake_reach.settings import LAG_MARGIN, input_budget, policy_settings
from drake_reach.online_simulation import DEFAULT_GAINS, replan
from drake_reach.planning import FALLBACK_LADDER, remaining_goals
from drake_reach.reach_tube import reach_tube
from drake_reach.scenario import load_scenario
from drake_reach.scheduling import next_check
from drake_reach.velocity_loop import (DEFAULT_GAIN, VelocityLoop, feedback_lag,
                                       velocity_loop_tube)
from drake_reach.wind import ellipsoid_factor, uniform_in_ellipsoid

RESULTS = pathlib.Path(__file__).parent / "results" / "two_rate_prototype.md"
FREQUENCY = 20.0          # CascadeGains().attitude_frequency
INPUT_RADIUS_STEP = 0.005  # the scheduler's rounding of U's radius


class _Vehicle:
    """The lagged linear vehicle: z = [p; v; y; y'] with inputs [command, eta, d]."""

    def __init__(self, settings, seed):
        model, dt = settings.model, settings.dt
        Ad, Bd = lagged_discretization(model, dt, FREQUENCY)
        eta_wind = _plain_inputs(model, dt, FREQUENCY)
        self.Ad, self.Bd, self.noise_wind = Ad, Bd, eta_wind
        self.z = np.zeros(8)
        self.rng = np.random.default_rng(seed)

    def step(self, command, noise, wind):
        self.z = self.Ad @ self.z + self.Bd @ command + self.noise_wind @ np.concatenate(
            [noise, wind])


def _plain_inputs(model, dt, frequency):
    """The ZOH images of eta and d through the lagged model (they bypass the filter)."""
    from drake_reach.linear_model import expm
    n, m = 4, 2
    size = n + 2 * m
    A = np.zeros((size, size))
    A[:n, :n] = model.A
    A[:n, n:n + m] = model.B
    A[n:n + m, n + m:] = np.eye(m)
    A[n + m:, n:n + m] = -frequency**2 * np.eye(m)
    A[n + m:, n + m:] = -2 * frequency * np.eye(m)
    inputs = np.zeros((size, 4))
    inputs[:n, :2] = model.B
    inputs[:n, 2:] = model.G
    augmented = np.zeros((size + 4, size + 4))
    augmented[:size, :size] = A * dt
    augmented[:size, size:] = inputs * dt
    return expm(augmented)[:size, size:]


def _cap_at_goal_arrival(next_time, plan, goals, start, dt, lead=1.0):
    arrival = plan.trajectory.goal_times[0]
    if len(goals) == 1:
        target = arrival
    elif arrival - lead < next_time < arrival and arrival - lead >= start + 0.5 * lead:
        target = arrival - lead
    else:
        return next_time
    steps = max(1, math.floor((target - start) / dt + 1e-9) if len(goals) > 1
                else math.ceil((target - start) / dt - 1e-9))
    return min(next_time, start + steps * dt)


def _cap_for_confirmation(next_time, tube, start, dt, tolerance, sensor):
    radii = np.sqrt(np.maximum(np.linalg.eigvalsh(tube.shapes[:, :2, :2])[:, -1], 0.0))
    too_wide = np.flatnonzero(radii >= tolerance - sensor)
    if len(too_wide) == 0:
        return next_time
    return min(next_time, start + max(1, int(too_wide[0]) - 1) * dt)


def _tube(settings, scenario, sensing, loop, initial, plan, planned, flown, start):
    s = settings
    if sensing == "two-rate":
        lag = feedback_lag(s.model, s.dt, planned, flown, plan.inputs, FREQUENCY)
    else:
        lag = predict_lag(s.model, s.dt, flown, plan.inputs, FREQUENCY)
    injected = input_budget(scenario)[1]
    radius = (LAG_MARGIN - 1.0) * float(lag.step_bounds.max()) + RESIDUAL_FLOOR + injected
    radius = math.ceil(radius / INPUT_RADIUS_STEP) * INPUT_RADIUS_STEP
    if sensing == "two-rate":
        result = velocity_loop_tube(s.model, initial, plan.inputs, s.dt, radius**2 * np.eye(2),
                                    loop, disturbance=s.wind_bound, start_time=start, lag=lag)
        return result.tube, result.input_radius
    tube = reach_tube(s.model, initial, plan.inputs, s.dt, radius**2 * np.eye(2),
                      disturbance=s.wind_bound, method="position_trace", start_time=start,
                      lag=lag)
    return tube, radius


def scheduler_settings(scenario, mode):
    """The settings this prototype reads, flat (from ``settings.policy_settings``)."""
    from types import SimpleNamespace

    s = policy_settings(scenario, mode)
    return SimpleNamespace(
        model=s.tube.model, dt=s.tube.dt, horizon_steps=s.tube.horizon_steps,
        sensor_shape=s.tube.sensor_shape, wind_bound=s.tube.wind_bound, goals=s.task.goals,
        obstacles=s.task.obstacles, goal_tolerance=s.task.goal_tolerance,
        deviation_bound=s.task.deviation_bound, vehicle_radius=s.task.vehicle_radius,
        max_speed=s.planner.max_speed, clearance=s.planner.clearance,
        jerk_limit=s.planner.jerk_limit)


def fly(scenario_name="square", sensing="position", velocity_sensor=1e-4,
        gain=DEFAULT_GAIN, seed=0, residual_fraction=LAG_MARGIN - 1.0,
        mode="safety-liveness", max_checks=60) -> dict:
    """One prototype flight; returns its checks, reasons, escapes, drift and outcome."""
    scenario = load_scenario(scenario_name)
    s = scheduler_settings(scenario, mode)
    dt, steps_per_plan = s.dt, s.horizon_steps
    loop = VelocityLoop(gain=gain, sensor_shape=velocity_sensor,
                        attitude_frequency=FREQUENCY, residual_fraction=residual_fraction)
    vehicle = _Vehicle(s, seed)
    vehicle.z[:2] = scenario.mission.start
    rng = np.random.default_rng([seed, 7])
    sensor_factor = ellipsoid_factor(np.asarray(s.sensor_shape)) * (1 - 1e-9)
    noise_factor = ellipsoid_factor(input_budget(scenario)[1]**2 * np.eye(2)) * (1 - 1e-9)
    velocity_factor = ellipsoid_factor(loop.sensor_shape) * (1 - 1e-9)
    wind = np.asarray(scenario.uncertainty.wind, dtype=float)
    sensor_radius = math.sqrt(float(np.linalg.eigvalsh(np.asarray(s.sensor_shape)[:2, :2])[-1]))
    goals, previous, previous_reason = np.asarray(s.goals), None, None
    planned_history, flown_history = np.zeros((0, 2)), np.zeros((0, 2))
    tick, checks, reasons, escapes, samples, drift, missed = 0, 0, [], 0, 0, 0.0, 0
    radii = []
    while checks < max_checks:
        start = tick * dt
        state = vehicle.z[:4]
        y = state + uniform_in_ellipsoid(sensor_factor, rng)
        checks += 1
        if previous is not None:
            goals = remaining_goals(goals, previous, start, y[:2], s.goal_tolerance)
        if len(goals) == 0:
            return dict(checks=checks, reasons=reasons, escapes=escapes, samples=samples,
                        drift=drift, goal=True, time=start, radii=radii)
        near = float(np.linalg.norm(y[:2] - goals[0])) < 3.0 * s.goal_tolerance
        missed += int(previous is not None and len(goals) == 1
                      and (previous_reason == "goal" or near))
        initial = Ellipsoid(y, 1.001 * np.asarray(s.sensor_shape))
        planned, flown = planned_history[-40:], flown_history[-40:]
        seam = planned[-1] if len(planned) else np.zeros(2)
        plan = replan(y, goals, s.obstacles, start_time=start, horizon_steps=steps_per_plan,
                      dt=dt, max_speed=s.max_speed, clearance=s.clearance,
                      vehicle_radius=s.vehicle_radius, drag=tuple(np.diag(s.model.G[2:])),
                      gains=DEFAULT_GAINS, previous=previous, start_acceleration=seam,
                      ladder=FALLBACK_LADDER, attitude_frequency=FREQUENCY,
                      lag_state=filter_state(dt, flown, FREQUENCY), jerk_limit=s.jerk_limit)
        tube, radius = _tube(s, scenario, sensing, loop, initial, plan, planned, flown, start)
        radii.append(radius)
        decision = next_check(tube, plan.planned_positions, s.obstacles, s.deviation_bound,
                              vehicle_radius=s.vehicle_radius, liveness=mode == "safety-liveness",
                              plan_acceleration_bound=plan.plan_acceleration_bound)
        next_time = decision.next_time if decision.next_time > start + 1e-9 else start + dt
        capped = _cap_at_goal_arrival(next_time, plan, goals, start, dt)
        if missed >= 2:
            capped = _cap_for_confirmation(capped, tube, start, dt, s.goal_tolerance,
                                           sensor_radius)
        reason = "goal" if capped < next_time - 1e-9 else (
            "forced" if decision.next_time <= start + 1e-9 else decision.reason)
        reasons.append(reason)
        count = max(1, round((capped - start) / dt))
        for k in range(count):
            command = plan.inputs[k] if k < len(plan.inputs) else np.zeros(2)
            flown_command = command
            if sensing == "two-rate":
                measured = vehicle.z[2:4] + uniform_in_ellipsoid(velocity_factor, rng)
                flown_command = loop.command(command, tube.centers[k, 2:4], measured)
            vehicle.step(flown_command, uniform_in_ellipsoid(noise_factor, rng), wind)
            planned_history = np.vstack([planned_history[-39:], command])
            flown_history = np.vstack([flown_history[-39:], flown_command])
            samples += 1
            escapes += not tube[k + 1].contains(vehicle.z[:4], tol=1e-9)
            drift = max(drift, float(np.linalg.norm(vehicle.z[:2] - plan.planned_positions[k + 1])))
        tick += count
        previous, previous_reason = plan, reason
    return dict(checks=checks, reasons=reasons, escapes=escapes, samples=samples, drift=drift,
                goal=False, time=tick * dt, radii=radii)


def _summary(flights):
    checks = np.array([f["checks"] for f in flights])
    return (f"{checks.mean():.2f} ± {checks.std():.2f} ({checks.min()}-{checks.max()}) | "
            f"{sum(f['escapes'] for f in flights)} / {sum(f['samples'] for f in flights)} | "
            f"{max(f['drift'] for f in flights) * 100:.1f} | "
            f"{sum(f['goal'] for f in flights)} / {len(flights)} | "
            f"{np.mean([f['time'] for f in flights]):.1f} | "
            f"{max(max(f['radii']) for f in flights):.3f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--sensors", type=float, nargs="+", default=[0.005, 0.01, 0.02, 0.05],
                        help="velocity sensor error radii, m/s")
    parser.add_argument("--gains", type=float, nargs="+", default=[DEFAULT_GAIN])
    parser.add_argument("--fractions", type=float, nargs="+", default=[LAG_MARGIN - 1.0],
                        help="the cascade's residual fraction on the feedback's lag")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    seeds = range(args.seeds)
    header = ("| sensing | V radius (m/s) | K_v (1/s) | residual fraction | checks mean ± std "
              "(range) | escapes / samples | max drift (cm) | goal | mission time (s) | "
              "largest eta_u radius (m/s^2) |\n|---|---:|---:|---:|---|---|---:|---|---:|---:|")
    rows = ["| position | - | - | - | " + _summary(
        [fly(args.scenario, "position", seed=seed) for seed in seeds]) + " |"]
    print(rows[-1], flush=True)
    for fraction in args.fractions:
        for gain in args.gains:
            for radius in args.sensors:
                flights = [fly(args.scenario, "two-rate", radius**2, gain, seed, fraction)
                           for seed in seeds]
                rows.append(f"| two-rate | {radius:g} | {gain:g} | {fraction:g} | "
                            + _summary(flights) + " |")
                print(rows[-1], flush=True)
    text = (f"# Two-rate sensing, prototype estimate on `{args.scenario}` (safety-liveness)\n\n"
            f"Regenerate: `python analysis/two_rate_prototype.py --scenario {args.scenario} "
            f"--seeds {args.seeds} --gains {' '.join(f'{g:g}' for g in args.gains)} "
            f"--sensors {' '.join(f'{r:g}' for r in args.sensors)} "
            f"--fractions {' '.join(f'{f:g}' for f in args.fractions)}"
            + ("" if args.out == RESULTS else f" --out {args.out}") + "`\n\n"
            + (__doc__.split("\n\n", 1)[1].split("    python")[0]) + "\n"
            f"Seeds 0-{args.seeds - 1}; {time.perf_counter() - started:.0f} s wall time.\n\n"
            + header + "\n" + "\n".join(rows) + "\n")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
