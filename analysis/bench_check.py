"""Where one check's compute goes (issue 23, item 3): the checks of ``square``
replayed through the project's own code paths, timed whole and piece by piece.

Each flight (``square``, seeds 0..N-1, both tube modes) is flown once with the
policy's ``advance`` wrapped to keep its arguments (the ``PolicyState`` before
the check, the time, the measurement). Every check is then replayed ``repeats``
times (``advance`` is a pure function of them and the compute clock): the median
of each check's CPU time (``time.thread_time``, which the machine's other load
changes least) and of its wall time is its compute, decision included. A second pass
replays them with timers around the named pieces (module attributes swapped for
timing wrappers, so the code paths are the project's): the replan and its rungs,
the lag prediction and history, the online simulation, the reach tube's centres
and shapes, the tests of eq. 4-6 and the monitor. Times of a piece include the
pieces it calls (nested rows are indented).

    python analysis/bench_check.py [--seeds 10] [--repeats 9]

Writes analysis/results/bench_check.md.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import pathlib
import platform
import statistics
import time
from collections import defaultdict

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "bench_check.md"

#: (label, module, attribute, depth): the pieces timed, in the order of a check.
#: A module attribute is replaced for the pass; callers that look it up at call
#: time (every one listed) then run the timed wrapper.
PIECES = (
    ("read: monitor (measurement against the tube in force)", "drake_reach.monitor",
     "contradicts_tube", 0),
    ("read: the set carried over t_r", "drake_reach.policy", "carried_set", 0),
    ("read: remaining goals", "drake_reach.policy", "remaining_goals", 0),
    ("lag: command history", "drake_reach.policy", "command_history", 0),
    ("lag: filter state at the seam", "drake_reach.policy", "filter_state", 0),
    ("replan (ladder + online simulation)", "replanner", "plan", 0),
    ("plan_trajectory (the fallback ladder)", "drake_reach.online_simulation",
     "plan_trajectory", 1),
    ("continued route", "drake_reach.planning", "_continued_route", 2),
    ("fresh route", "drake_reach.planning", "route", 2),
    ("time scaling + clearance repair (one rung try)", "drake_reach.planning",
     "_plan_route", 2),
    ("spline solves (make_spline)", "drake_reach.splines", "make_spline", 3),
    ("clearance certificate", "drake_reach.planning", "certified_distance", 3),
    ("assemble (PiecewisePolynomial)", "drake_reach.planning", "assemble", 3),
    ("online simulation (simulate_tracking)", "drake_reach.online_simulation",
     "simulate_tracking", 1),
    ("lagged tracking loop", "drake_reach.online_simulation", "_lagged_tracking", 2),
    ("lag certificate (predict_lag)", "drake_reach.policy", "certify_lag", 0),
    ("reach tube", "drake_reach.policy", "reach_tube", 0),
    ("tests of eqs. 4-6 (next_check)", "drake_reach.policy", "next_check", 0),
    ("goal caps", "drake_reach.goal_caps", "cap_at_goal_arrival", 0),
    ("the plan's stop at t_(s+1) (contingency_stop)", "drake_reach.policy",
     "contingency_stop", 0),
    ("stop plans (Replanner.stop: the path retimed, per jerk scale)", "replanner",
     "stop", 1),
    ("stop tube and eq. 4 (its certificate)", "drake_reach.contingency", "_certified", 1),
)


def recorded_checks(scenario, mode: str, seed: int):
    """(policy, calls, result): the flight of ``seed`` and the arguments of every
    ``advance`` its scheduler made."""
    from pydrake.systems.analysis import Simulator

    from drake_reach.mission import build_mission_diagram, configure_simulator, \
        evaluate_mission

    diagram, parts = build_mission_diagram(scenario, mode, seed)
    policy = parts.scheduler.policy
    calls = []
    original = policy.advance

    def advance(state, time_, measurement, obstacles=None):
        calls.append((state, time_, measurement, obstacles))
        return original(state, time_, measurement, obstacles)

    policy.advance = advance
    simulator = Simulator(diagram)
    configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    result = evaluate_mission(parts, simulator.get_context())
    policy.advance = original
    return policy, calls, result


@contextlib.contextmanager
def timed_pieces(policy, totals, counts):
    """Swaps every ``PIECES`` attribute for a wrapper adding its wall time to
    ``totals[label]`` (and calls to ``counts``); restores them on exit."""
    swapped = []

    def wrap(label, function):
        def timed(*args, **kwargs):
            started = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                totals[label] += time.perf_counter() - started
                counts[label] += 1
        return timed

    try:
        for label, module_name, attribute, _ in PIECES:
            owner = (policy._replanner if module_name == "replanner"
                     else importlib.import_module(module_name))
            original = getattr(owner, attribute)
            swapped.append((owner, attribute, original, module_name == "replanner"))
            setattr(owner, attribute, wrap(label, original))
        yield
    finally:
        for owner, attribute, original, instance in reversed(swapped):
            if instance:
                delattr(owner, attribute)
            else:
                setattr(owner, attribute, original)


def replay(policy, calls, repeats: int) -> tuple[list[float], list[float]]:
    """Per check, the median wall time and the median CPU time of this thread
    (``time.thread_time``: what the load of other processes changes least) of
    ``advance`` over ``repeats`` replays."""
    walls, cpus = [], []
    for state, time_, measurement, obstacles in calls:
        wall, cpu = [], []
        for _ in range(repeats):
            started, cpu_started = time.perf_counter(), time.thread_time()
            policy.advance(state, time_, measurement, obstacles)
            cpu.append(time.thread_time() - cpu_started)
            wall.append(time.perf_counter() - started)
        walls.append(statistics.median(wall))
        cpus.append(statistics.median(cpu))
    return walls, cpus


def measure(seeds: int, repeats: int) -> dict:
    from drake_reach.scenario import load_scenario

    square = load_scenario("square")
    out = {}
    for mode in ("safety", "safety-liveness"):
        per_check, per_check_cpu, flights = [], [], []
        totals, counts = defaultdict(float), defaultdict(int)
        replays = 0
        for seed in range(seeds):
            policy, calls, result = recorded_checks(square, mode, seed)
            walls, cpus = replay(policy, calls, repeats)
            per_check += walls
            per_check_cpu += cpus
            with timed_pieces(policy, totals, counts):
                for _ in range(repeats):
                    for state, time_, measurement, obstacles in calls:
                        policy.advance(state, time_, measurement, obstacles)
            replays += repeats * len(calls)
            flights.append((result.checks, result.compute_time))
        out[mode] = dict(per_check=per_check, per_check_cpu=per_check_cpu,
                         totals=dict(totals), counts=dict(counts), replays=replays,
                         flights=flights)
    return out


def markdown(data, seeds, repeats, load) -> str:
    lines = [
        "# Benchmark: one check's compute on `square`", "",
        f"Generated by `analysis/bench_check.py --seeds {seeds} --repeats {repeats}`. "
        f"Machine: {platform.machine()}, Python {platform.python_version()}; load "
        f"average (1 min) {load[0]:.2f} -> {load[1]:.2f} on 2 cores. The checks of "
        f"seeds 0-{seeds - 1}, each replayed {repeats} times through "
        "`SelfTriggeredPolicy.advance` (decision included); a check's compute is the "
        "median of its replays.", ""]
    for mode, entry in data.items():
        per_check = sorted(entry["per_check"])
        cpu = sorted(entry["per_check_cpu"])
        n = len(per_check)
        flown = sum(c for c, _ in entry["flights"])
        in_flight = sum(t for _, t in entry["flights"])
        lines += [
            f"## {mode}", "",
            f"{n} checks: median **{1e3 * statistics.median(cpu):.2f} ms of CPU** "
            f"(quartiles {1e3 * cpu[n // 4]:.2f} / {1e3 * cpu[(3 * n) // 4]:.2f} ms, max "
            f"{1e3 * cpu[-1]:.2f} ms), **{1e3 * statistics.median(per_check):.2f} ms of "
            f"wall** (quartiles {1e3 * per_check[n // 4]:.2f} / "
            f"{1e3 * per_check[(3 * n) // 4]:.2f} ms, max {1e3 * per_check[-1]:.2f} ms; "
            f"in flight: {1e3 * in_flight / max(flown, 1):.2f} ms mean of "
            "`CheckRecord.compute_time`, the first check's cold caches included). Wall "
            "time of the pieces, per check (a stop brakes along its plan's path, "
            "`braking`: the route, rung and spline pieces are the replan's alone):",
            "",
            "| piece | calls per check | ms per check |", "|---|---|---|"]
        replays = entry["replays"]
        for label, _, _, depth in PIECES:
            if label not in entry["totals"]:
                continue
            indent = "&nbsp;&nbsp;" * depth + ("- " if depth else "")
            lines.append(f"| {indent}{label} | {entry['counts'][label] / replays:.2f} | "
                         f"{1e3 * entry['totals'][label] / replays:.3f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args(argv)
    before = os.getloadavg()[0]
    data = measure(args.seeds, args.repeats)
    text = markdown(data, args.seeds, args.repeats, (before, os.getloadavg()[0]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
