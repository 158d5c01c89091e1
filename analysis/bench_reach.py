"""Benchmark of the reachability core (issue 2, section 8).

Workload: a 200-set, 4-state tube of the paper's double integrator (dt = 1/40 s,
T = 5 s) along a curved plan, 10 disc obstacles, liveness on. Measured:

(a) a naive per-step loop: each step recomputes its shape (closed-form Minkowski
    bounds, no cache), propagates the center, and tests every obstacle and the
    corridor with the exact Ellipsoid methods (secular-equation distances);
(b) the cached vectorized path: ``reach_tube`` (shapes from the cache, centers by
    one block scan) plus ``next_check``;
(c) the per-configuration shape computation (what (b) pays once) with the
    MathematicalProgram SDP ``sdp_position_trace`` (the bound's definition) and
    with its closed-form optimum, the default.

Medians over >= 50 runs; (a)/(b) measured in the same run. Writes
analysis/results/bench_reach.md.

    python analysis/bench_reach.py
"""

from __future__ import annotations

import pathlib
import platform
import statistics
import time

import numpy as np

from drake_reach.ellipsoid import Ellipsoid
from drake_reach.linear_model import LinearModel
from drake_reach.minkowski import outer_sum_trace
from drake_reach.reach_tube import (DEFAULT_METHOD, POSITION_WEIGHT_FLOOR, clear_cache,
                                    reach_tube, step_noise_shapes)
from drake_reach.scheduling import next_check

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "bench_reach.md"


DT = 1.0 / 40.0
STEPS = 200
RUNS = 60
SDP_RUNS = 3


def workload():
    """The model, sets, inputs, plan and obstacles of the benchmark."""
    model = LinearModel.double_integrator(drag=(0.1, 0.1))
    times = DT * np.arange(STEPS + 1)
    # A curved plan: an arc at 1.2 m/s with a slowly turning heading.
    heading = 0.3 * times
    inputs = 1.2 * 0.3 * np.stack([-np.sin(heading[:-1]), np.cos(heading[:-1])], axis=1)
    initial = Ellipsoid([0.0, 0.0, 1.2, 0.0], 0.01**2)
    disturbance = Ellipsoid([0.0, 0.0], 0.05**2)
    input_shape = 0.054**2 * np.eye(2)
    tube = reach_tube(model, initial, inputs, DT, input_shape, disturbance, method="trace")
    plan = tube.centers[:, :2].copy()
    # Ten discs: most well clear, a few near the plan so the exact tiers run; the
    # one at 3.6 s is close enough to be hit by the grown tube.
    rng = np.random.default_rng(7)
    obstacles = []
    for index, t in enumerate(np.linspace(0.5, 4.8, 10)):
        k = int(round(t / DT))
        normal = np.array([-np.sin(heading[k]), np.cos(heading[k])])
        side = 1.0 if index % 2 else -1.0
        clearance = 0.45 if index == 7 else 0.9 + 0.5 * rng.random()
        obstacles.append([*(plan[k] + side * clearance * normal), 0.15])
    return dict(model=model, initial=initial, inputs=inputs, input_shape=input_shape,
                disturbance=disturbance, plan=plan, obstacles=np.array(obstacles),
                deviation_bound=0.35, vehicle_radius=0.1)


def cached_path(w, method=DEFAULT_METHOD):
    """(b): centers from the cached configuration, then the decision."""
    tube = reach_tube(w["model"], w["initial"], w["inputs"], DT, w["input_shape"],
                      w["disturbance"], method=method)
    return next_check(tube, w["plan"], w["obstacles"], w["deviation_bound"],
                      w["vehicle_radius"], liveness=True)


def naive_path(w):
    """(a): one step at a time, recomputing the shape and testing with Ellipsoid
    methods; the same bounds as next_check, so the same decision."""
    model = w["model"]
    Ad, Bd, Gd = model.discretize(DT)
    w_eta, w_d = step_noise_shapes(model, DT, w["input_shape"], w["disturbance"].shape)
    weight = np.diag([1.0, 1.0, POSITION_WEIGHT_FLOOR, POSITION_WEIGHT_FLOOR])
    x0 = w["initial"].shape
    power = np.eye(4)
    noise = None
    center = w["initial"].center.copy()
    sets = [Ellipsoid(center, x0).project((0, 1))]
    obstacles = w["obstacles"]
    clearance = obstacles[:, 2] + w["vehicle_radius"]
    plan = w["plan"]
    collision = deviation = None
    farthest = [sets[0].max_distance(plan[0])]
    for k in range(STEPS):
        step = [power @ w_eta @ power.T, power @ w_d @ power.T]
        noise = outer_sum_trace(step if noise is None else [noise] + step, weight)
        power = Ad @ power
        shape = outer_sum_trace([power @ x0 @ power.T, noise], weight)
        center = Ad @ center + Bd @ w["inputs"][k]
        current = Ellipsoid(center, shape).project((0, 1))
        sets.append(current)
        previous = sets[k]
        # delta_k of reach_tube for this model: |u_k| + |eta| + |k d| bounds the
        # smooth part of p'', and the wind d (|d| <= 0.05) jumps in p'.
        acceleration = np.linalg.norm(w["inputs"][k]) + 0.054 + 0.1 * 0.05
        delta = acceleration * DT**2 / 8 + DT / 2 * 0.05
        farthest.append(current.max_distance(plan[k + 1]))
        if deviation is None and max(farthest[k], farthest[k + 1]) + delta > w["deviation_bound"]:
            deviation = k
        if collision is None:
            for o, r in zip(obstacles[:, :2], clearance):
                # The directions next_check tries: midpoint of the centers, then the
                # exact closest-point directions of both endpoint sets.
                best = -np.inf
                direction = o - 0.5 * (previous.center + current.center)
                direction /= np.linalg.norm(direction)
                best = min(direction @ o - previous.support(direction),
                           direction @ o - current.support(direction))
                for e in (previous, current):
                    if e.distance(o) == 0.0:
                        continue
                    direction = o - e.closest_point(o)
                    direction /= np.linalg.norm(direction)
                    best = max(best, min(direction @ o - previous.support(direction),
                                         direction @ o - current.support(direction)))
                if best - delta <= r:
                    collision = k
                    break
        if collision is not None and deviation is not None:
            break
    return collision, deviation


def median_time(function, runs):
    samples = []
    for _ in range(runs):
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples), samples


def main():
    w = workload()
    clear_cache()
    start = time.perf_counter()
    decision = cached_path(w)  # pays the per-configuration SDP once
    first_call = time.perf_counter() - start
    naive = naive_path(w)
    expected = (None if decision.collision_time is None else round(decision.collision_time / DT),
                None if decision.deviation_time is None else round(decision.deviation_time / DT))
    if naive != expected:
        raise RuntimeError(f"naive loop {naive} and cached path {expected} disagree")
    # Interleave (a) and (b) so that machine noise hits both alike.
    a_samples, b_samples = [], []
    for _ in range(RUNS):
        a_samples.append(median_time(lambda: naive_path(w), 1)[0])
        b_samples.append(median_time(lambda: cached_path(w), 5)[0])
    a, b = statistics.median(a_samples), statistics.median(b_samples)
    # The two halves of (b), and the mission's few-step call (propagating a measured
    # set over t_r) on a cached configuration.
    tube = reach_tube(w["model"], w["initial"], w["inputs"], DT, w["input_shape"],
                      w["disturbance"])
    tube_only = median_time(lambda: reach_tube(
        w["model"], w["initial"], w["inputs"], DT, w["input_shape"], w["disturbance"]), RUNS)[0]
    check_only = median_time(lambda: next_check(
        tube, w["plan"], w["obstacles"], w["deviation_bound"], w["vehicle_radius"]), RUNS)[0]
    few_steps = median_time(lambda: reach_tube(
        w["model"], w["initial"], w["inputs"][:4], DT, w["input_shape"], w["disturbance"]),
        RUNS)[0]
    sdp = []
    for _ in range(SDP_RUNS):
        clear_cache()
        start = time.perf_counter()
        cached_path(w, method="sdp_position_trace")
        sdp.append(time.perf_counter() - start)
    closed = []
    for _ in range(RUNS):
        clear_cache()
        start = time.perf_counter()
        cached_path(w, method="position_trace")
        closed.append(time.perf_counter() - start)
    clear_cache()
    rows = [
        ("(a) naive per-step loop (closed-form shapes, exact Ellipsoid tests)",
         f"{a * 1e3:.2f} ms", len(a_samples)),
        ("(b) cached vectorized path: reach_tube + next_check", f"{b * 1e3:.3f} ms",
         len(b_samples)),
        ("(a)/(b)", f"{a / b:.0f}x", len(a_samples)),
        ("(b1) of which reach_tube (centers, cached shapes)", f"{tube_only * 1e3:.3f} ms", RUNS),
        ("(b2) of which next_check", f"{check_only * 1e3:.3f} ms", RUNS),
        ("4-step reach_tube on the cached configuration (t_r window)",
         f"{few_steps * 1e3:.3f} ms", RUNS),
        (f"(c) per-configuration shapes, `sdp_position_trace` (2N = {2 * STEPS} SDPs)",
         f"{statistics.median(sdp) * 1e3:.0f} ms", SDP_RUNS),
        (f"(c') per-configuration shapes, default `{DEFAULT_METHOD}` (closed form)",
         f"{statistics.median(closed) * 1e3:.1f} ms", len(closed)),
    ]
    lines = [
        "# bench_reach: reach tube and scheduling decision",
        "",
        f"Workload: {STEPS}-set 4-state tube, dt = 1/40 s, 10 disc obstacles, liveness on; "
        f"decision: t_c = {decision.collision_time}, t_d = {decision.deviation_time}, "
        f"t_s+1 = {decision.next_time} ({decision.reason}). "
        f"Machine: {platform.processor() or platform.machine()}, Python "
        f"{platform.python_version()}, numpy {np.__version__}.",
        "",
        "| measurement | median | runs |",
        "|---|---|---|",
    ] + [f"| {name} | {value} | {runs} |" for name, value, runs in rows] + [
        "",
        "Targets (issue 2, section 8): (b) <= 0.3 ms and (a)/(b) >= 15. "
        f"First call with an empty cache (SDP shapes + decision): {first_call * 1e3:.0f} ms.",
        "(b) is timed in batches of 5 calls, (a) one call at a time, interleaved.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(text)


if __name__ == "__main__":
    main()
