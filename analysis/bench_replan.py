"""Benchmarks one replan (issue 4, Sec. 6) and reports the plans' certified numbers.

One replan is ``plan_trajectory`` (route, minimum-acceleration spline, time
scaling, clearance certificate, Drake ``PiecewisePolynomial``) plus the PD online
simulation over a 200-step horizon (``simulate_tracking``). The baseline is the
same planner followed by ``simulate_tracking_loop``: the plain per-step Python loop
with per-sample Drake ``value(t)`` calls. Both run in the same process, interleaved,
and the medians over RUNS runs are compared.

Cases: the square (Sec. VI) from hover and from a perturbed mid-flight state
(warm-started from the plan in force and fresh), and the experiment (Sec. VII),
all as the mission calls them: ``start_acceleration`` is zero from hover and the
input being commanded at a seam (``seam_acceleration``).

It also reports the command's continuity (the cascade turns any step in the
commanded acceleration into tracking error): the largest step between
consecutive inputs over a whole flight from hover to hover and across a perturbed
replan seam, next to the plans' max |jerk| (consecutive inputs differ by at most
max|jerk| dt plus the PD term's share of the discretization error), and the same
for plans with a free start acceleration (``start_acceleration=None``).

Run: ``python analysis/bench_replan.py`` (about 15 s); writes
``analysis/results/bench_replan.md``.
"""

from __future__ import annotations

import pathlib
import platform
import time

import numpy as np

from drake_reach import routes
from drake_reach.online_simulation import replan, seam_acceleration, simulate_tracking
from drake_reach.planning import PlanAttempt, plan_trajectory, remaining_goals

# analysis/_report.py: `python analysis/<script>.py` puts analysis/ on sys.path.
from _report import write_report
from drake_reach.online_simulation import simulate_tracking_loop

RUNS = 200
STEPS = 200
WARM = (PlanAttempt(1.0, 1.0, warm=True),)
RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "bench_replan.md"

SQUARE = dict(goals=np.array([[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]]),
              obstacles=np.array([[0.50, 2.15, 0.0], [2.10, 1.00, 0.0]]),
              options=dict(dt=1 / 40, max_speed=0.75, clearance=0.1, vehicle_radius=0.05,
                           drag=(0.1, 0.1)))
EXPERIMENT = dict(goals=np.array([[0.4, 1.75]]), obstacles=np.array([[0.4, 0.0, 0.2]]),
                  options=dict(dt=0.1, max_speed=0.5, clearance=0.1, vehicle_radius=0.05,
                               drag=(0.1, 0.1)))


def ladder_of(previous):
    """The warm-start rows time the continuation itself (the warm rung of the
    fallback ladder); the default ladder would also plan afresh."""
    return None if previous is None else WARM


def fast_replan(state, case, start_time, previous=None, steps=STEPS, acceleration=None):
    return replan(state, case["goals_now"], case["obstacles"], start_time=start_time,
                  horizon_steps=steps, previous=previous, start_acceleration=acceleration,
                  ladder=ladder_of(previous), **case["options"])


def baseline_replan(state, case, start_time, previous=None, steps=STEPS, acceleration=None):
    options = dict(case["options"])
    dt = options.pop("dt")
    options.pop("drag")
    trajectory = plan_trajectory(state[:2], state[2:], case["goals_now"], case["obstacles"],
                                 start_time=start_time, previous=previous,
                                 start_acceleration=acceleration, ladder=ladder_of(previous),
                                 **options)
    return simulate_tracking_loop(trajectory, state, start_time=start_time,
                                  horizon_steps=steps, dt=dt)


def median_times(functions, runs=RUNS):
    """Median wall time (s) of each function, calls interleaved to share the noise."""
    samples = [[] for _ in functions]
    for _ in range(runs):
        for index, function in enumerate(functions):
            start = time.perf_counter()
            function()
            samples[index].append(time.perf_counter() - start)
    return [(float(np.median(s)), float(np.percentile(s, 90))) for s in samples]


def cold_plan_time(state, case, start_time, acceleration, runs=RUNS):
    """Median of plan_trajectory with the route-graph cache cleared before each call."""
    options = {k: v for k, v in case["options"].items() if k not in ("dt", "drag")}
    samples = []
    for _ in range(runs):
        routes.octagon_graph.cache_clear()
        start = time.perf_counter()
        plan_trajectory(state[:2], state[2:], case["goals_now"], case["obstacles"],
                        start_time=start_time, start_acceleration=acceleration, **options)
        samples.append(time.perf_counter() - start)
    return float(np.median(samples))


SEAM_STEP = 120
PERTURBATION = np.array([0.01, -0.01, 0.01, 0.01])


def cases(from_hover=True):
    """(name, case, state, t_s, previous, start_acceleration) of the benchmark."""
    hover = np.zeros(2) if from_hover else None
    square_rest = dict(SQUARE, goals_now=SQUARE["goals"])
    first = fast_replan(np.zeros(4), square_rest, 0.0, acceleration=hover)
    t = float(first.times[SEAM_STEP])
    perturbed = first.states[SEAM_STEP] + PERTURBATION
    square_mid = dict(SQUARE, goals_now=remaining_goals(SQUARE["goals"], first, t,
                                                        perturbed[:2], 0.05))
    seam = seam_acceleration(first, t) if from_hover else None
    experiment = dict(EXPERIMENT, goals_now=EXPERIMENT["goals"])
    start = np.array([0.4, -1.75, 0.0, 0.0])
    return [
        ("square, from hover", square_rest, np.zeros(4), 0.0, None, hover),
        ("square, t = 3 s perturbed, warm start", square_mid, perturbed, t, first, seam),
        ("square, t = 3 s perturbed, fresh", square_mid, perturbed, t, None, seam),
        ("experiment, from hover", experiment, start, 0.0, None, hover),
    ], first


def largest_step(inputs):
    return float(np.linalg.norm(np.diff(inputs, axis=0), axis=1).max())


def continuity_rows():
    """Per planner variant: the square's and the experiment's command continuity."""
    rows = []
    for from_hover in (True, False):
        variant = "start_acceleration = 0 / seam input" if from_hover else (
            "start_acceleration = None")
        listed, first = cases(from_hover)
        for name, case, state, t, previous, acceleration in (listed[0], listed[3]):
            plan = fast_replan(state, case, t, acceleration=acceleration)
            trajectory, dt = plan.trajectory, plan.dt
            steps = int(np.ceil((trajectory.end_time + 1.0) / dt))
            flight = simulate_tracking(trajectory, state, start_time=t, horizon_steps=steps,
                                       dt=dt)
            commands = np.vstack([np.zeros(2), flight.inputs])  # hover before t_s
            arrival = int(np.floor((trajectory.end_time - t) / dt))
            rows.append((variant, name.replace(", from hover", ""), trajectory.max_jerk,
                         float(np.linalg.norm(flight.inputs[0])),
                         largest_step(commands[arrival - 2:]), largest_step(commands),
                         trajectory.max_jerk * dt, None))
        # The perturbed seam at t = 3 s, warm-started.
        name, case, state, t, previous, acceleration = listed[1]
        later = fast_replan(state, case, t, previous, acceleration=acceleration)
        spliced = np.vstack([first.inputs[:SEAM_STEP], later.inputs])
        jerk = max(first.trajectory.max_jerk, later.trajectory.max_jerk)
        rows.append((variant, "square seam at t = 3 s (1.4 cm, 1.4 cm/s off)", jerk,
                     float(np.linalg.norm(later.inputs[0] - first.inputs[SEAM_STEP - 1])),
                     None, largest_step(spliced), jerk * later.dt,
                     later.trajectory.end_time - first.trajectory.end_time))
    return rows


def main():
    rows, facts = [], []
    for name, case, state, t, previous, acceleration in cases()[0]:
        fast = fast_replan(state, case, t, previous, acceleration=acceleration)
        slow = baseline_replan(state, case, t, previous, acceleration=acceleration)
        assert np.abs(fast.inputs - slow.inputs).max() < 1e-10
        options = {k: v for k, v in case["options"].items() if k not in ("dt", "drag")}
        (fast_time, fast_p90), (slow_time, _), (plan_time, _) = median_times([
            lambda: fast_replan(state, case, t, previous, acceleration=acceleration),
            lambda: baseline_replan(state, case, t, previous, acceleration=acceleration),
            lambda: plan_trajectory(state[:2], state[2:], case["goals_now"],
                                    case["obstacles"], start_time=t, previous=previous,
                                    start_acceleration=acceleration,
                                    ladder=ladder_of(previous), **options),
        ])
        cold = cold_plan_time(state, case, t, acceleration) if previous is None else (
            float("nan"))
        rows.append((name, fast_time, fast_p90, slow_time, plan_time, cold))
        trajectory = fast.trajectory
        positions = trajectory.evaluate(np.arange(t, trajectory.end_time + 1.0, 1e-3))[0]
        sampled = (np.linalg.norm(positions[:, None] - trajectory.obstacles[None, :, :2], axis=2)
                   - trajectory.required_distances).min(axis=0)
        facts.append((name, trajectory, fast, sampled))

    # The online simulation alone (the part the vectorization speeds up).
    _, trajectory, plan, _ = facts[0]
    simulation = dict(start_time=0.0, horizon_steps=STEPS, dt=plan.dt)
    (vector_time, _), (loop_time, _) = median_times([
        lambda: simulate_tracking(trajectory, plan.states[0], **simulation),
        lambda: simulate_tracking_loop(trajectory, plan.states[0], **simulation),
    ])
    lines = [
        "# One replan: planner + 200-step PD online simulation (issue 4)",
        "",
        f"`python analysis/bench_replan.py`; {RUNS} runs per case, interleaved, medians; "
        f"Python {platform.python_version()}, {platform.machine()}. Other engineers' jobs "
        "share this 2-core machine, so expect noise of tens of percent.",
        "",
        "| case | replan median (ms) | replan p90 (ms) | baseline median (ms) | ratio "
        "| planner alone (ms) | planner, cold route cache (ms) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, fast_time, fast_p90, slow_time, plan_time, cold in rows:
        cold_text = "—" if np.isnan(cold) else f"{cold * 1e3:.3f}"
        lines.append(f"| {name} | {fast_time * 1e3:.3f} | {fast_p90 * 1e3:.3f} | "
                     f"{slow_time * 1e3:.3f} | {slow_time / fast_time:.1f} | "
                     f"{plan_time * 1e3:.3f} | {cold_text} |")
    lines += [
        "",
        "Baseline: the same planner, then `simulate_tracking_loop` (a per-step Python "
        "loop with per-sample `PiecewisePolynomial.value(t)` calls). The ratio is "
        "baseline / replan. \"Cold route cache\" clears the cached octagon graph "
        "before every call (the obstacles changed); the warm-start row does not build "
        "a route.",
        "",
        f"The {STEPS}-step online simulation alone (square plan): "
        f"`simulate_tracking` {vector_time * 1e3:.3f} ms, `simulate_tracking_loop` "
        f"{loop_time * 1e3:.3f} ms, ratio {loop_time / vector_time:.1f}.",
        "",
        "## Plans",
        "",
        "| case | knots (free) | arrival (s) | max speed bound (m/s) | max \\|p''\\| (m/s^2) | "
        "max \\|p'''\\| (m/s^3) | certified clearance margin (m) | "
        "sampled margin, per obstacle (m) | max \\|p_k - p_tau(t_k)\\| (m) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, trajectory, plan, sampled in facts:
        lines.append(
            f"| {name} | {len(trajectory.knot_times)} ({np.count_nonzero(trajectory.free_knots)}) "
            f"| {trajectory.end_time:.3f} | "
            f"{trajectory.max_speed:.4f} (limit {trajectory.speed_limit:g}) | "
            f"{trajectory.max_acceleration:.4f} | {trajectory.max_jerk:.4f} | "
            f"{trajectory.clearance_margin:.4f} | "
            f"{', '.join(f'{m:.4f}' for m in sampled)} | {plan.tracking_error:.2e} |")
    lines += [
        "",
        "Margins are `|p_tau(t) - c_j| - R_j` with `R_j = radius_j + vehicle_radius + "
        "clearance` (0.05 m vehicle, 0.1 m clearance: R = 0.15 m for the square's point "
        "obstacles, 0.35 m for the experiment's 0.2 m disc). The certified margin is the "
        "planner's proven lower bound over all t; the sampled one is the minimum on a "
        "1 ms grid. The tracking column is the nominal (PD with feedforward, no wind) "
        "against the plan at the controller samples.",
        "",
        "## Command continuity",
        "",
        "Whole flights from hover (command 0 before t_s) to the hover after the final "
        "goal, and the warm-started replan at t = 3 s from the perturbed state spliced "
        "after the plan in force's inputs up to the seam. \"First input\" is \\|u_0\\| "
        "from hover, or \\|u_0 - u_{-1}\\| across the seam (the step there).",
        "",
        "| planner | flight | max \\|p'''\\| (m/s^3) | first input / seam step (m/s^2) | "
        "step into the hover (m/s^2) | max \\|u_{k+1} - u_k\\| (m/s^2) | "
        "max \\|p'''\\| dt (m/s^2) | arrival change (s) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for variant, name, jerk, first, hover, step, bound, delay in continuity_rows():
        hover_text = "—" if hover is None else f"{hover:.4f}"
        delay_text = "—" if delay is None else f"{delay:+.3f}"
        lines.append(f"| {variant} | {name} | {jerk:.4f} | {first:.4f} | {hover_text} | "
                     f"{step:.4f} | {bound:.4f} | {delay_text} |")
    lines += [
        "",
        "The cascade's lag behind a smooth command is about (2 zeta / omega_n) max\\|p'''\\| "
        "= 0.1 s * max\\|p'''\\| (analysis/results/cascade_error.md); a step adds its "
        "full size. With `start_acceleration=None` only the start is free; both variants "
        "end at rest in acceleration. Before that end condition (commit 0a1b877, measured "
        "once, not by this script) the plans arrived with \\|p''\\| = 0.742 m/s^2 "
        "(square) and 0.283 m/s^2 (experiment), a step of 0.541 and 0.216 m/s^2 in the "
        "inputs into the hover, and arrived earlier: 14.668 s and 9.722 s.",
        "",
    ]
    write_report(RESULTS, lines)


if __name__ == "__main__":
    main()
