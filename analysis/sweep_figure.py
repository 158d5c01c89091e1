"""The sweep figure of README and docs/results.md: checks, max drift and checks per
metre flown on `square`, against the wind speed (safety and safety-liveness) and
against lambda_d (safety-liveness).

    python analysis/sweep_figure.py [--seeds 3] [--workers W] [--scheduler ADDRESS]

One job list on the batch layer (``drake_reach.experiments``), the same flights as

    drake-reach sweep square --mode safety,safety-liveness --seeds 3 --out wind.csv \\
        --set uncertainty.wind=[0,0],[0.00707,0.00707],...
    drake-reach sweep square --mode safety-liveness --seeds 3 --out deviation.csv \\
        --set schedule.deviation=0.1,0.15,0.25,0.35,0.5

The wind blows along the paper's direction [1, 1] / sqrt(2) (``square``'s own wind
is [0.01, 0.01], 1.4 cm/s); its speed goes from 0 past the largest at which every
flight still reached its goal. Writes ``sweep.csv`` (one row per flight) and
``sweep.png`` (default: analysis/results).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from drake_reach import experiments

from drake_reach import sweep_records

RESULTS = Path(__file__).resolve().parent / "results"

#: Wind speeds |d| in m/s (along [1, 1] / sqrt(2)).
WIND_SPEEDS = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)

#: lambda_d values in m (square's own is 0.25).
DEVIATIONS = (0.1, 0.15, 0.25, 0.35, 0.5)

PANELS = (("checks", "state checks per flight", 1.0),
          ("max_drift_m", "max drift |p - p_tau| (cm)", 100.0),
          ("checks_per_metre", "checks per metre flown", 1.0))


def wind(speed: float) -> list[float]:
    component = round(speed / math.sqrt(2.0), 6)
    return [component, component]


def jobs(seeds: int) -> list:
    return (experiments.sweep_jobs("square", ["safety", "safety-liveness"],
                                   {"uncertainty.wind": [wind(s) for s in WIND_SPEEDS]}, seeds)
            + experiments.sweep_jobs("square", "safety-liveness",
                                     {"schedule.deviation": list(DEVIATIONS)}, seeds))


def largest_flyable_wind(records) -> dict:
    """Per mode, the largest swept wind speed at which every flight reached its goal
    (and every lower speed too)."""
    largest = {}
    for mode in ("safety", "safety-liveness"):
        flyable = None
        for speed in WIND_SPEEDS:
            mine = [r for r in records if r["mode"] == mode
                    and r.get("uncertainty.wind") == wind(speed)]
            if mine and all(r.get("goal_reached") for r in mine):
                flyable = speed
            else:
                break
        largest[mode] = flyable
    return largest


def plot(records, path: Path, seeds: int) -> None:
    from drake_reach.plotting import pyplot

    pyplot = pyplot()
    wind_records = [r for r in records if "uncertainty.wind" in r]
    deviation_records = [r for r in records if "schedule.deviation" in r]
    figure, axes = pyplot.subplots(2, len(PANELS), figsize=(13.0, 7.0), layout="constrained")
    sweep_records.plot_sweep(wind_records, None, key="uncertainty.wind", panels=PANELS,
                           axes=axes[0])
    sweep_records.plot_sweep(deviation_records, None, key="schedule.deviation", panels=PANELS,
                           axes=axes[1])
    for axis in axes[0]:
        axis.set_xlabel("wind speed |d| (m/s), along [1, 1]/sqrt(2)")
    for axis in axes[1]:
        axis.set_xlabel("lambda_d (m)")
    axes[1][1].plot(DEVIATIONS, [100 * d for d in DEVIATIONS], ":", color="gray",
                    label="lambda_d")
    axes[1][1].legend(fontsize=7)
    figure.suptitle(f"square: sweeps of the wind and of lambda_d ({seeds} seeds each; line: "
                    "mean, band: min-max over the seeds, rings: goal not reached)",
                    fontsize=10)
    figure.savefig(path, dpi=110)
    pyplot.close(figure)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds per value (default 3)")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--scheduler", default=None, help="a Dask scheduler tcp://HOST:PORT")
    parser.add_argument("--out-dir", type=Path, default=RESULTS)
    parser.add_argument("--from-csv", type=Path, default=None,
                        help="redraw from the sweep.csv of an earlier run (no flights)")
    arguments = parser.parse_args(argv)
    if arguments.seeds < 1:
        parser.error(f"--seeds must be >= 1, got {arguments.seeds}")
    arguments.out_dir.mkdir(parents=True, exist_ok=True)
    if arguments.from_csv is not None:
        records = sweep_records.read_csv(arguments.from_csv)
    else:
        job_list = jobs(arguments.seeds)
        executor = "dask" if arguments.scheduler else (
            "inprocess" if arguments.workers == 1 else "processes")
        records = experiments.fly(job_list, executor=executor, workers=arguments.workers,
                                  scheduler=arguments.scheduler,
                                  progress=experiments.ProgressBar(len(job_list), "sweep"))
        sweep_records.write_csv(records, arguments.out_dir / "sweep.csv")
    plot(records, arguments.out_dir / "sweep.png", arguments.seeds)
    columns = ("checks", "max_drift_m", "checks_per_metre", "mission_time_s",
               "goal_reached")
    for key in ("uncertainty.wind", "schedule.deviation"):
        rows = sweep_records.group_statistics([r for r in records if key in r],
                                            ("mode", key), columns)
        print(f"\n{key}: mode | value | flights | checks | max drift cm | checks/m "
              "| mission time s | goal reached")
        for row in rows:
            value = (sweep_records.sweep_axis_value(row[key]))
            print(f"{row['mode']} | {value:g} | {row['flights']} | {row['checks_mean']:.1f} "
                  f"| {100 * row['max_drift_m_mean']:.1f} | {row['checks_per_metre_mean']:.2f} "
                  f"| {row['mission_time_s_mean']:.1f} "
                  f"| {round(row['goal_reached_mean'] * row['flights'])}/{row['flights']}")
    print(f"\nlargest wind speed with every flight at its goal: "
          f"{largest_flyable_wind(records)}")
    print(f"wrote {arguments.out_dir / 'sweep.csv'}\nwrote {arguments.out_dir / 'sweep.png'}")
    failed = [r for r in records if "error" in r]
    if failed:
        print(f"{len(failed)} flights raised: " + "; ".join(
            f"{r['mode']} seed {r['seed']}: {r['error'][:80]}" for r in failed[:5]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
