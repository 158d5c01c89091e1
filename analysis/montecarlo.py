"""Monte Carlo evidence for Lemma 1: many random-wind, fresh-noise flights of the
self-triggered modes, counting what the lemma says cannot happen.

    python analysis/montecarlo.py [--runs N] [--workers W] [--scheduler ADDRESS]
        [--set KEY=VALUE ...] [--out-dir DIR]

The flights are ``drake-reach montecarlo``'s (``experiments.monte_carlo_jobs``):
each run draws a mean wind in the declared wind bound, gusts filling the rest of
it, and flies it in safety and in safety-liveness mode, over the local cores (or
a Dask cluster). This script adds the report: ``montecarlo.md`` (analysis/paper.py)
and ``montecarlo_hist.png`` (default: analysis/results).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from drake_reach.cli_batch import parse_sets
from drake_reach.cli_support import UsageError
from drake_reach.diagnostics import LATE_SAMPLE_TIME
from drake_reach.experiments import ProgressBar
from drake_reach.plotting import plot_histograms

# `python analysis/montecarlo.py` puts analysis/ on sys.path.
from paper import MONTE_CARLO_FIRST_SEED, SELF_TRIGGERED_MODES, monte_carlo, \
    monte_carlo_markdown

RESULTS = Path(__file__).resolve().parent / "results"


def plot(result, path: Path) -> None:
    """Histograms of checks, mission time, max drift, min clearance and worst rho
    (over all tube samples, and over samples late in their tube) per mode."""
    rows = result.rows
    deviation = 100 * result.scenario.schedule.deviation
    late = LATE_SAMPLE_TIME
    # One bin range for both rho panels, wide enough to show any escape (rho > 1).
    top = max([1.1] + [1.02 * float(row.worst_state_ratio.max())
                       for row in rows.values() if row.flights])
    rho_bins = np.linspace(0.0, top, 45)
    plot_histograms(path, [
        {"series": {mode: row.checks for mode, row in rows.items()}, "integer": True,
         "xlabel": "state checks per flight"},
        {"series": {mode: row.mission_time for mode, row in rows.items()},
         "xlabel": "mission time (s)"},
        {"series": {mode: 100 * row.max_drift for mode, row in rows.items()},
         "xlabel": "max drift |p - p_tau| (cm)",
         "lines": {f"lambda_d = {deviation:g} cm": deviation}},
        {"series": {mode: 100 * row.min_clearance for mode, row in rows.items()},
         "xlabel": "min clearance to an obstacle (cm)", "lines": {"collision": 0.0}},
        {"series": {mode: row.worst_state_ratio for mode, row in rows.items()},
         "xlabel": "worst rho of the true state in its reach set (all samples)",
         "bins": rho_bins, "lines": {"set boundary (rho = 1)": 1.0}},
        {"series": {mode: row.worst_late_state_ratio for mode, row in rows.items()},
         "xlabel": f"worst rho at samples >= {late:g} s into their tube",
         "bins": rho_bins, "lines": {"set boundary (rho = 1)": 1.0}},
    ], title=(f"Monte Carlo on {result.scenario.name}: {len(result.seeds)} random-wind "
              "runs per mode"))


def main(argv=None) -> int:
    """Flies the Monte Carlo runs and writes the report and histograms; returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=200, help="runs per mode (default 200)")
    parser.add_argument("--scenario", default="square",
                        help="scenario name or TOML file (default: square)")
    parser.add_argument("--first-seed", type=int, default=MONTE_CARLO_FIRST_SEED,
                        help=f"seed of the first run (default {MONTE_CARLO_FIRST_SEED})")
    parser.add_argument("--workers", type=int, default=None,
                        help="processes (default: the local cores)")
    parser.add_argument("--scheduler", default=None,
                        help="fly on the Dask cluster at tcp://HOST:PORT")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="a scenario override for every run (drake-reach montecarlo's)")
    parser.add_argument("--out-dir", type=Path, default=RESULTS,
                        help="output directory (default analysis/results)")
    arguments = parser.parse_args(argv)
    if arguments.runs < 1:
        parser.error(f"--runs must be >= 1, got {arguments.runs}")
    if arguments.first_seed < 0:
        parser.error(f"--first-seed must be >= 0, got {arguments.first_seed}")
    try:
        overrides = parse_sets(arguments.set, single=True)
    except UsageError as error:
        parser.error(str(error))
    total = arguments.runs * len(SELF_TRIGGERED_MODES)
    result = monte_carlo(arguments.runs, scenario=arguments.scenario,
                         first_seed=arguments.first_seed, workers=arguments.workers,
                         executor="dask" if arguments.scheduler else None,
                         scheduler=arguments.scheduler, overrides=overrides,
                         progress=ProgressBar(total, "montecarlo"))
    arguments.out_dir.mkdir(parents=True, exist_ok=True)
    histogram = arguments.out_dir / "montecarlo_hist.png"
    plot(result, histogram)
    command = f"python analysis/montecarlo.py --runs {arguments.runs}"
    if arguments.scenario != "square":
        command += f" --scenario {arguments.scenario}"
    if arguments.first_seed != MONTE_CARLO_FIRST_SEED:
        command += f" --first-seed {arguments.first_seed}"
    for option in arguments.set or ():
        command += f" --set {option}"
    report = arguments.out_dir / "montecarlo.md"
    report.write_text(monte_carlo_markdown(result, command=command,
                                           histogram=histogram.name), encoding="utf-8")
    print(f"wrote {report}\nwrote {histogram}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
