"""The end-to-end guarantee under worst-case disturbances and injected faults.

    python analysis/reliability.py [--runs N] [--fault-seeds S] [--workers W] [--out FILE]

1. Adversarial Monte Carlo: ``square`` with ``[faults] adversarial = true`` (wind
   on the boundary of the bound the tubes assume, actuator noise on the boundary
   of its share of U, aimed at the nearest obstacle or at random boundary points,
   switching at random times), N flights per self-triggered mode: collisions,
   liveness violations, tube escapes (at ticks and between them), uncertified
   seconds, assumption violations, realized eta_u outside U, outcomes.
2. Faults: ``square`` in safety-liveness over S seeds with the wind at 4, 10 and
   40 times its declared bound, ten times the actuator noise and a 0.1 s compute
   overrun, with the assumption monitor responding (the default) and only
   counting (``schedule.monitor = "count"``).
3. A moving obstacle beyond its bound: ``crossing`` in safety-liveness over S
   seeds with the walker deviating from its nominal velocity by up to three times
   its declared ``velocity_bound`` (``[faults] obstacle_speed_scale = 3``), at
   random and steering at the vehicle, with the obstacle-side monitor responding
   and only counting.

Writes analysis/results/reliability.md (docs/reliability.md reads it).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from drake_reach.experiments import Job, ProgressBar, fly

RESULTS = Path(__file__).resolve().parent / "results"
MODES = ("safety", "safety-liveness")
FIRST_SEED = 2000
FAULTS = (
    ("wind x4", {"faults.wind_scale": 4.0}),
    ("wind x10", {"faults.wind_scale": 10.0}),
    ("wind x40", {"faults.wind_scale": 40.0}),
    ("actuator noise x10", {"faults.input_noise_scale": 10.0}),
    ("compute overrun 0.1 s", {"faults.compute_overrun": 0.1}),
)
OBSTACLE_FAULTS = (
    ("walker x3, random", {"faults.obstacle_speed_scale": 3.0}),
    ("walker x3, steering at the vehicle", {"faults.obstacle_speed_scale": 3.0,
                                            "faults.adversarial": True}),
)


#: The extra columns of the moving-obstacle table, and their summary keys.
OBSTACLE_COLUMNS = ("obstacle bound violations (checks)", "obstacle-set escapes")
OBSTACLE_KEYS = ("obstacle_bound_violations", "obstacle_set_escapes")


def _row(labels, rows, extra=()) -> str:
    def total(key):
        return sum(int(row[key] or 0) for row in rows)

    flights = len(rows)
    uncertified = [row["uncertified_time_s"] or 0.0 for row in rows]
    outcomes = {}
    for row in rows:
        outcomes[row["outcome"]] = outcomes.get(row["outcome"], 0) + 1
    checks = np.array([row["checks"] for row in rows], dtype=float)
    drift = 100 * np.array([row["max_drift_m"] for row in rows])
    shown = ", ".join(f"{outcomes[k]} {k}" for k in sorted(outcomes))
    return ("| " + " | ".join(labels) + f" | {total('collided')} of {flights} | "
            f"{sum(1 for r in rows if (r['liveness_violations'] or 0) > 0)} | "
            f"{total('tube_escapes')} of {total('tube_samples_checked')} | "
            f"{max(uncertified):.3f} | {total('assumption_violations')} | "
            f"{total('input_bound_violations')} | {shown} | "
            f"{checks.mean():.1f} ± {checks.std():.1f} | {drift.mean():.1f} ± {drift.std():.1f} |"
            + "".join(f" {total(key)} |" for key in extra))


COLUMNS = ("collisions", "flights with a liveness violation", "tube escapes / samples",
           "worst uncertified s", "assumption violations", "steps with eta_u outside U",
           "outcomes", "checks", "max drift cm")


def _header(*labels, extra=()) -> list[str]:
    names = labels + COLUMNS + tuple(extra)
    return ["| " + " | ".join(names) + " |",
            "|" + "---|" * len(labels) + "---:|" * 6 + "---|---:|---:|" + "---:|" * len(extra)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=200,
                        help="adversarial flights per mode (default 200)")
    parser.add_argument("--fault-seeds", type=int, default=20,
                        help="seeds per fault and monitor setting (default 20)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(),
                        help="processes (default: the local cores)")
    parser.add_argument("--out", type=Path, default=RESULTS / "reliability.md")
    arguments = parser.parse_args(argv)
    if arguments.runs < 1 or arguments.fault_seeds < 1:
        parser.error("--runs and --fault-seeds must be >= 1")

    seeds = range(FIRST_SEED, FIRST_SEED + arguments.runs)
    adversarial = {"faults.adversarial": True}
    jobs = [Job("square", mode, seed, adversarial) for mode in MODES for seed in seeds]
    fault_seeds = range(arguments.fault_seeds)
    for _, overrides in FAULTS:
        for monitor in ("respond", "count"):
            jobs += [Job("square", "safety-liveness", seed,
                         dict(overrides, **{"schedule.monitor": monitor}))
                     for seed in fault_seeds]
    for _, overrides in OBSTACLE_FAULTS:
        for monitor in ("respond", "count"):
            jobs += [Job("crossing", "safety-liveness", seed,
                         dict(overrides, **{"schedule.monitor": monitor}))
                     for seed in fault_seeds]
    started = time.perf_counter()
    rows = fly(jobs, workers=arguments.workers,
               progress=ProgressBar(len(jobs), "reliability"))
    elapsed = time.perf_counter() - started

    runs = arguments.runs
    lines = [
        "# Reliability: worst-case disturbances and injected faults",
        "",
        f"Generated by `python analysis/reliability.py --runs {runs} --fault-seeds "
        f"{arguments.fault_seeds}` ({len(jobs)} flights in {elapsed:.0f} s on "
        f"{arguments.workers} processes). Tube escapes count logged true states outside "
        "their reach set in certified time, at the controller ticks (whole state) and "
        "between them (position, against the between-sample bound); uncertified "
        "seconds are flight time when the plan in force was certified by no tube.",
        "",
        f"## Adversarial Monte Carlo (`square`, seeds {FIRST_SEED}-{FIRST_SEED + runs - 1})",
        "",
        "Wind on the boundary of the bound the tubes assume, actuator noise on the "
        "boundary of its share of U, each aimed at the obstacle nearest the vehicle or "
        "at a random boundary point, switching about every 0.5 s (`[faults] "
        "adversarial = true`).",
        "",
        *_header("mode"),
    ]
    for i, mode in enumerate(MODES):
        lines.append(_row((mode,), rows[i * runs:(i + 1) * runs]))
    lines += ["", f"## Faults (`square`, safety-liveness, seeds 0-{arguments.fault_seeds - 1})",
              "", "Monitor `respond` enlarges U and the wind bound of later tubes after a "
              "measurement contradicts the tube in force; `count` only counts.", "",
              *_header("fault", "monitor")]
    offset = len(MODES) * runs
    count = arguments.fault_seeds
    for label, _ in FAULTS:
        for monitor in ("respond", "count"):
            lines.append(_row((label, monitor), rows[offset:offset + count]))
            offset += count
    lines += ["", f"## A moving obstacle beyond its bound (`crossing`, safety-liveness, "
              f"seeds 0-{arguments.fault_seeds - 1})", "",
              "The walker deviates from its nominal 0.8 m/s by up to three times its "
              "declared 0.2 m/s (`[faults] obstacle_speed_scale = 3`), at random or "
              "steering at the vehicle. Monitor `respond` multiplies the bound of an "
              "obstacle whose measurement contradicts the check before's forecast by 4 "
              "for later forecasts; `count` only counts. Obstacle-set escapes are the "
              "same assumption checked afterwards against the true track.", "",
              *_header("fault", "monitor", extra=OBSTACLE_COLUMNS)]
    for label, _ in OBSTACLE_FAULTS:
        for monitor in ("respond", "count"):
            lines.append(_row((label, monitor), rows[offset:offset + count],
                              extra=OBSTACLE_KEYS))
            offset += count
    arguments.out.parent.mkdir(parents=True, exist_ok=True)
    arguments.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    print(f"wrote {arguments.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
