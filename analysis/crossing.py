"""Moving obstacles (issue 14): a Monte Carlo of the built-in ``crossing`` scenario.

    python analysis/crossing.py [--runs N] [--workers W] [--out FILE] [--figure PNG]

N flights per self-triggered mode (safety, safety-liveness) with the obstacle's
velocity deviation random (uniform in its bound, switching inside steps) and
adversarial (``[faults] adversarial = true``: the obstacle steers toward the
vehicle as hard as its bound allows, and the wind and actuator noise are
worst-case too), plus the open-loop flights of the same seeds (the obstacle
matters): collisions with the true moving obstacle, tube escapes, obstacle-set
escapes (the true obstacle outside the set a check predicted for it, at logged
instants in certified time), uncertified seconds, outcomes, checks. Draws the top
view of one flight with the obstacle's predicted sets at every check
(analysis/results/crossing.png).

Writes analysis/results/crossing.md (docs/results.md and the README read it).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
MODES = ("safety", "safety-liveness")
OBSTACLES = (("random", False), ("adversarial", True))
FIRST_SEED = 3000
KEYS = ("collided", "min_clearance_m", "tube_escapes", "tube_samples_checked",
        "obstacle_set_escapes", "obstacle_bound_violations", "uncertified_time_s",
        "outcome", "checks",
        "forced_checks", "mission_time_s", "goal_reached")


def _fly(job):
    adversarial, mode, seed = job
    from drake_reach import load_scenario
    from drake_reach.mission import simulate

    scenario = load_scenario("crossing").replace(faults={"adversarial": adversarial})
    result = simulate(scenario, mode, seed)
    summary = result.summary()
    row = {key: summary.get(key) for key in KEYS}
    row["obstacle_samples_checked"] = result.obstacle_samples_checked
    # Per check with a next one: (distance from the measured vehicle to the
    # measured obstacle edge, time to the next check), for the bunching.
    spacing = []
    for record, later in zip(result.records, result.records[1:]):
        forecast = record.obstacle_forecast
        if forecast is None:
            continue
        gap = float(np.min(np.linalg.norm(forecast.positions - record.measurement[:2], axis=1)
                           - forecast.radii))
        spacing.append((gap, later.measurement_time - record.measurement_time,
                        record.reason == "collision"))
    row["spacing"] = spacing
    return row


def _fly_all(jobs, workers):
    started = time.perf_counter()
    if workers <= 1:
        # In this process (also what a test that loads the script by path can run).
        return [_fly(job) for job in jobs], time.perf_counter() - started
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_fly, jobs, chunksize=4))
    return rows, time.perf_counter() - started


def _row(labels, rows) -> str:
    def total(key):
        return sum(row[key] or 0 for row in rows)

    outcomes = {}
    for row in rows:
        outcomes[row["outcome"]] = outcomes.get(row["outcome"], 0) + 1
    checks = [row["checks"] for row in rows]
    return ("| " + " | ".join(labels) + f" | {len(rows)} | {total('collided')} | "
            f"{min(row['min_clearance_m'] for row in rows):.3f} | {total('tube_escapes')} / "
            f"{total('tube_samples_checked')} | {total('obstacle_set_escapes')} / "
            f"{total('obstacle_samples_checked')} | {total('obstacle_bound_violations')} | "
            f"{total('uncertified_time_s'):.3g} | "
            f"{total('forced_checks')} | {sum(bool(r['goal_reached']) for r in rows)} | "
            f"{np.median(checks):g} | {_interval(rows, True)} | {_interval(rows, False)} | "
            f"{_by_reason(rows, True)} | {_by_reason(rows, False)} | "
            + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())) + " |")


#: A check "near" the obstacle: its measured edge within this of the vehicle (m).
NEAR = 2.0


def _interval(rows, near: bool) -> str:
    values = [interval for row in rows for gap, interval, _ in row["spacing"]
              if (gap < NEAR) == near]
    return f"{np.median(values):.2f} ({len(values)})" if values else "-"


def _by_reason(rows, collision: bool) -> str:
    values = [interval for row in rows for _, interval, by_collision in row["spacing"]
              if by_collision == collision]
    return f"{np.median(values):.2f} ({len(values)})" if values else "-"


def draw_top_view(path: Path, seed: int = FIRST_SEED, adversarial: bool = False) -> None:
    """The flight of ``crossing`` in safety-liveness, seen from above: the path,
    the checks, and at every check the obstacle's predicted set at that check and
    one horizon later (the nominal sweep between, grown by the velocity bound)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    from drake_reach import load_scenario
    from drake_reach.mission import simulate

    scenario = load_scenario("crossing").replace(faults={"adversarial": adversarial})
    result = simulate(scenario, "safety-liveness", seed)
    figure, axes = plt.subplots(figsize=(7.5, 6.5))
    horizon = scenario.schedule.horizon
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(result.records)))
    for record, color in zip(result.records, colors):
        forecast = record.obstacle_forecast
        if forecast is None or record.plan is None:
            continue
        start = record.measurement_time
        end = record.next_time if np.isfinite(record.next_time) else start + horizon
        times = np.linspace(start, end, 12)
        centers = forecast.centers(times)[:, 0]
        radii = forecast.set_radii(times)[:, 0] + forecast.radii[0]
        # The swept set: the hull of the discs at the two ends (a tapered capsule
        # holds every disc between, the radius growing linearly along the sweep).
        for center, radius in ((centers[0], radii[0]), (centers[-1], radii[-1])):
            axes.add_patch(Circle(center, radius, fill=False, color=color, lw=0.8))
        direction = centers[-1] - centers[0]
        if np.linalg.norm(direction) > 0:
            normal = np.array([-direction[1], direction[0]]) / np.linalg.norm(direction)
            hull = [centers[0] + radii[0] * normal, centers[-1] + radii[-1] * normal,
                    centers[-1] - radii[-1] * normal, centers[0] - radii[0] * normal]
            axes.add_patch(Polygon(hull, closed=True, color=color, alpha=0.12, lw=0))
        axes.plot(*record.measurement[:2], "o", color=color, ms=5)
    axes.plot(result.states[:, 0], result.states[:, 1], "k-", lw=1.5, label="vehicle path")
    track = result.obstacle_positions[:, 0]
    axes.plot(track[:, 0], track[:, 1], "r--", lw=1.0, label="obstacle's true path")
    axes.plot(*scenario.mission.start, "ks")
    axes.plot(*scenario.mission.goals[-1], "k*", ms=12)
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(f"crossing, safety-liveness, seed {seed}"
                   f"{', adversarial' if adversarial else ''}: {result.checks} checks; "
                   "obstacle sets at each check to the next (colour = check)", fontsize=9)
    axes.legend(loc="lower right", fontsize=8)
    axes.grid(alpha=0.3)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="flights per mode and obstacle")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=RESULTS / "crossing.md")
    parser.add_argument("--figure", type=Path, default=RESULTS / "crossing.png")
    args = parser.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _report import write_report

    seeds = range(FIRST_SEED, FIRST_SEED + args.runs)
    modes = MODES + ("open-loop",)
    jobs = [(adversarial, mode, seed) for _, adversarial in OBSTACLES for mode in modes
            for seed in seeds]
    rows, seconds = _fly_all(jobs, args.workers)
    lines = [
        "# Moving obstacles: Monte Carlo of `crossing`",
        "",
        f"Written by `python analysis/crossing.py --runs {args.runs} --workers "
        f"{args.workers}` ({len(jobs)} flights, {seconds:.0f} s wall on {args.workers} "
        f"processes; seeds {seeds.start}-{seeds.stop - 1}).",
        "",
        "The built-in `crossing` scenario: (0, 0) -> (8, 0) across the path of a 0.3 m disc",
        "walking at 0.8 m/s with a velocity bound of 0.2 m/s. Random: the deviation from",
        "the nominal velocity is uniform in the bound and switches inside steps.",
        "Adversarial: the obstacle steers toward the vehicle with all of its bound, and",
        "the wind and actuator noise are worst-case (`[faults] adversarial = true`).",
        "Collisions count the vehicle against the true (logged) obstacle. Tube escapes:",
        "logged states outside their tube in certified time; obstacle-set escapes: logged",
        "(instant, obstacle) pairs in certified time with the true obstacle outside the set",
        "its check predicted; obstacle bound violations: checks at which the in-flight",
        "monitor found a measured obstacle outside the set the check before forecast",
        "(only possible when it broke its bound: none may appear here).",
        "",
        "| obstacle | mode | flights | collisions | min clearance (m) | tube escapes / checked "
        "| obstacle-set escapes / checked | obstacle bound violations | uncertified s "
        "| forced checks | goal reached "
        f"| median checks | median s to next check, obstacle < {NEAR:g} m (checks) "
        f"| same, obstacle >= {NEAR:g} m | median s to next check set by t_c (checks) "
        "| same, set otherwise | outcomes |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    index = 0
    for label, _ in OBSTACLES:
        for mode in modes:
            block = rows[index:index + len(seeds)]
            index += len(seeds)
            lines.append(_row([label, mode], block))
    figure = args.figure
    draw_top_view(figure)
    lines += ["", f"Top view of one flight: `{figure.name}` (seed {FIRST_SEED}).", ""]
    write_report(args.out, lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
