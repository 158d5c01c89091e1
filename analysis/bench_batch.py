"""Benchmark of the batch layer (issues 13, 23): many `square` safety-liveness flights
with random disturbances, on the local process pool and on a Dask LocalCluster,
and the whole ``drake-reach sweep`` command's simulated flight-seconds per CPU-second.

    python analysis/bench_batch.py [--flights 240] [--rounds 3] [--single 20] [--sweep 200]

The sweep part (``--sweep N``; 0 skips it, ``--flights 0`` skips the rest) runs
``drake-reach sweep square --mode safety-liveness --set schedule.deviation=0.25
--seeds N`` as a subprocess on each executor (the local pool of 2 processes, a
2-worker Dask LocalCluster, in-process), and divides the simulated seconds of its
rows (the sum of ``mission_time_s``) by the CPU seconds of the whole process tree
(the command, its interpreter start-up and every worker: ``RUSAGE_CHILDREN``,
counted when they exit). The rows of every executor must be identical but for
their wall-time keys.

The job is ``experiments.monte_carlo_jobs("square", "safety-liveness", flights)``:
each flight draws a mean wind in the declared wind bound (gusts fill the rest)
and fresh sensor and actuator noise. The flights are split into ``--rounds``
chunks; every round flies its chunk on

- the local pool of 2 processes (``executor="processes"``) and a Dask
  ``LocalCluster`` of 2 single-threaded workers, in alternating order (local
  first in even rounds, Dask first in odd ones), and
- ``--single`` flights of the chunk in this process (``"inprocess"``, the
  one-worker baseline, no pool) and on a 1-worker ``LocalCluster``.

The machine is shared: the load changes within minutes, so the executors are
compared round by round (same round, same load, as far as possible) and the
report gives per-round rates, their medians and the median of the per-round
ratios. Wall times include starting the pool / cluster (fresh interpreters that
import pydrake and load the SDP shapes from the disk cache once). The disk cache
is a fresh directory warmed by one flight before the measurements, so no executor
computes the SDP. The rows of the pool and of Dask are compared: the same seeds
must give the same flights. The 1,000-flight goal is projected from the measured
rate (a full run: ``--flights 1000 --rounds 1``).

Writes analysis/results/bench_batch.md.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import time

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "bench_batch.md"
#: Where ``--flights 0`` (the sweep measurement alone) writes, so that it keeps the
#: executors' report.
SWEEP_RESULTS = RESULTS.with_name("bench_sweep.md")


def tree_cpu() -> float:
    """User + system CPU seconds of this process and of its finished children."""
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


def sweep_rate(executor: str, seeds: int, out: pathlib.Path) -> dict:
    """One ``drake-reach sweep`` run on ``executor`` (module docstring): its wall
    and tree CPU seconds, its rows and their simulated seconds."""
    import csv
    import resource
    import shutil
    import subprocess

    # The console script of this interpreter's environment (a venv need not be on PATH).
    script = pathlib.Path(sys.executable).with_name("drake-reach")
    command = [str(script) if script.exists() else shutil.which("drake-reach") or
               "drake-reach", "sweep", "square", "--mode",
               "safety-liveness", "--set", "schedule.deviation=0.25", "--seeds", str(seeds),
               "--executor", executor, "--out", str(out)]
    if executor != "inprocess":
        command += ["--workers", "2"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    started = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    with open(out, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    simulated = sum(float(row["mission_time_s"]) for row in rows)
    return dict(executor=executor, wall=wall, cpu=cpu, rows=rows, simulated=simulated,
                load=(load, os.getloadavg()[0]))


def sweep_lines(seeds: int, directory: pathlib.Path) -> list[str]:
    """The sweep section of the report (``sweep_rate`` on each executor)."""
    from drake_reach import sweep_records

    runs = [sweep_rate(executor, seeds, directory / f"sweep_{executor}.csv")
            for executor in ("processes", "dask", "inprocess")]
    lines = [
        "## The whole `drake-reach sweep`: simulated seconds per CPU-second", "",
        f"`drake-reach sweep square --mode safety-liveness --set schedule.deviation=0.25 "
        f"--seeds {seeds} --executor E` (2 workers but in-process), a subprocess per "
        "executor; CPU is that of the whole process tree (start-up and workers "
        "included), simulated seconds the sum of the rows' `mission_time_s` (issue 23's "
        "goal: >= 60 on square).", "",
        "| executor | flights | simulated s | wall s | CPU s | simulated s per CPU-s | "
        "CPU s per flight | load before -> after |", "|---|---:|---:|---:|---:|---:|---:|---|"]
    for run in runs:
        lines.append(f"| {run['executor']} | {len(run['rows'])} | {run['simulated']:.0f} | "
                     f"{run['wall']:.1f} | {run['cpu']:.1f} | "
                     f"**{run['simulated'] / run['cpu']:.1f}** | "
                     f"{run['cpu'] / len(run['rows']):.3f} | {run['load'][0]:.2f} -> "
                     f"{run['load'][1]:.2f} |")
    values = [[sweep_records.flight_values(row) for row in run["rows"]] for run in runs]
    same = all(rows == values[0] for rows in values[1:])
    lines += ["", f"The rows of the three executors are "
              f"{'identical' if same else '**not identical**'} (all keys but "
              f"{', '.join(sweep_records.TIMING_KEYS)}).", ""]
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--flights", type=int, default=240,
                        help="flights per 2-worker executor (default 240)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--single", type=int, default=20,
                        help="flights per round of the one-worker measurements (default 20)")
    parser.add_argument("--sweep", type=int, default=200,
                        help="seeds of the drake-reach sweep measurement (0: skip it)")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="the report (default analysis/results/bench_batch.md, or "
                             "bench_sweep.md with --flights 0)")
    arguments = parser.parse_args(argv)
    if arguments.out is None:
        arguments.out = RESULTS if arguments.flights else SWEEP_RESULTS
    sweep = []
    if arguments.sweep:
        import tempfile

        with tempfile.TemporaryDirectory() as directory:
            sweep = sweep_lines(arguments.sweep, pathlib.Path(directory))
    if not arguments.flights:
        lines = ["# Benchmark: the batch layer", "",
                 f"Generated by `python analysis/bench_batch.py --flights 0 --sweep "
                 f"{arguments.sweep}`. Machine: {platform.machine()}, {os.cpu_count()} "
                 f"cores, Python {platform.python_version()}; shared with other jobs.", "",
                 *sweep]
        arguments.out.parent.mkdir(parents=True, exist_ok=True)
        arguments.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
        print("\n".join(lines))
        return 0

    import statistics

    from drake_reach import experiments

    from drake_reach import sweep_records

    jobs = experiments.monte_carlo_jobs("square", "safety-liveness", arguments.flights,
                                        first_seed=1000)
    started = time.perf_counter()
    experiments.fly(jobs[:1], executor="inprocess")  # computes the SDP shapes once
    cold = time.perf_counter() - started
    chunk = -(-len(jobs) // arguments.rounds)
    executors = {"local pool, 2 processes": dict(executor="processes", workers=2),
                 "Dask LocalCluster, 2 workers": dict(executor="dask", workers=2),
                 "in-process, 1 worker": dict(executor="inprocess"),
                 "Dask LocalCluster, 1 worker": dict(executor="dask", workers=1)}
    rates = {label: [] for label in executors}
    cpu_per_flight = []  # CPU seconds of the in-process flights: independent of the load
    # CPU seconds of this process and every worker process it started (counted when
    # they exit, at the end of each fly call): the work an executor did, whatever
    # share of the cores the other users left it.
    tree_cpu_per_flight = {label: [] for label in executors}
    rows, records = [], {label: [] for label in executors}
    for round_index in range(arguments.rounds):
        subset = jobs[round_index * chunk:(round_index + 1) * chunk]
        pair = list(executors)[:2]
        if round_index % 2:
            pair.reverse()
        plan = [(label, subset) for label in pair] + [
            (label, subset[:arguments.single]) for label in list(executors)[2:]]
        for label, flights in plan:
            load_before = os.getloadavg()[0]
            cpu_started = time.process_time()
            tree_started = tree_cpu()
            started = time.perf_counter()
            flown = experiments.fly(flights, progress=experiments.ProgressBar(
                len(flights), f"round {round_index + 1}, {label}"), **executors[label])
            wall = time.perf_counter() - started
            tree = tree_cpu() - tree_started
            tree_cpu_per_flight[label].append(tree / len(flights))
            if executors[label]["executor"] == "inprocess":
                cpu_per_flight.append((time.process_time() - cpu_started) / len(flights))
            load_after = os.getloadavg()[0]
            rates[label].append(len(flights) / wall)
            records[label] += flown
            rows.append((round_index + 1, label, len(flights), wall, len(flights) / wall,
                         load_before, load_after, sum(1 for r in flown if "error" in r),
                         tree))
            print(f"round {round_index + 1}, {label}: {len(flights)} flights in {wall:.1f} s "
                  f"({len(flights) / wall:.2f}/s), load {load_before:.2f} -> "
                  f"{load_after:.2f}", file=sys.stderr)

    def ratios(numerator, denominator):
        return [a / b for a, b in zip(rates[numerator], rates[denominator])]

    local, dask = "local pool, 2 processes", "Dask LocalCluster, 2 workers"
    one_local, one_dask = "in-process, 1 worker", "Dask LocalCluster, 1 worker"
    same = ([sweep_records.flight_values(r) for r in records[local]]
            == [sweep_records.flight_values(r) for r in records[dask]])
    local_rate = statistics.median(rates[local])
    dask_over_local = statistics.median(ratios(local, dask))  # wall ratio = rate ratio^-1
    projected = 1000 / local_rate
    cpu = statistics.median(cpu_per_flight)
    flight_wall = sorted(r["wall_time_s"] for r in records[local] if "error" not in r)
    lines = [
        "# Benchmark: many flights on the batch layer (`drake_reach.experiments`)", "",
        f"Generated by `python analysis/bench_batch.py --flights {arguments.flights} "
        f"--rounds {arguments.rounds} --single {arguments.single}`. Machine: "
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        "**shared with three other engineers during the run**: the load average (1 min) "
        "is given before and after each measurement, 2.0 meaning both cores busy "
        "(above 2, this benchmark got less than the two cores).", "",
        "Job: `monte_carlo_jobs(\"square\", \"safety-liveness\", N, first_seed=1000)`: "
        "random mean wind in the declared bound, gusts filling the rest, fresh noise "
        "per flight. Wall times include starting the pool or cluster; the SDP disk "
        f"cache was warmed by one flight first ({cold:.1f} s, SDP included). Each round "
        "flies its chunk on the local pool and on Dask (alternating which goes first), "
        "then its first flights on one worker in this process and on a 1-worker "
        "LocalCluster.", "",
        "| round | executor | flights | wall (s) | flights/s | load before -> after "
        "| failed | CPU s, all processes | CPU s per flight |",
        "|---:|---|---:|---:|---:|---|---:|---:|---:|",
    ]
    for round_number, label, count, wall, rate, before, after, failed, tree in rows:
        lines.append(f"| {round_number} | {label} | {count} | {wall:.1f} | {rate:.2f} "
                     f"| {before:.2f} -> {after:.2f} | {failed} | {tree:.1f} "
                     f"| {tree / count:.3f} |")
    lines += ["", "| executor | median flights/s over the rounds |", "|---|---:|"]
    for label in executors:
        lines.append(f"| {label} | {statistics.median(rates[label]):.2f} |")
    lines += [
        "",
        f"- Goal: 1,000 flights in <= 240 s on the local executor (4.17 flights/s): at "
        f"the median rate {local_rate:.2f} flights/s, **{projected:.0f} s** "
        f"({'met' if projected <= 240 else 'not met'}) under this load.",
        f"- CPU time of one flight (in this process, median over the rounds): {cpu:.3f} s, "
        f"so 1,000 flights need {1000 * cpu:.0f} CPU-seconds: {1000 * cpu / 2:.0f} s on 2 "
        "cores if nothing else ran (a projection, not a measurement; pool start-up and "
        "result transfer not included).",
        f"- Goal: Dask LocalCluster within 15 % of the local executor: Dask wall / local "
        f"wall, median of the per-round ratios = **{dask_over_local:.3f}** "
        f"({'met' if dask_over_local <= 1.15 else 'not met'}); per round "
        + ", ".join(f"{value:.3f}" for value in ratios(local, dask)) + ".",
        f"- CPU-seconds per flight of all processes (this one, the pool's or the "
        f"cluster's; start-up included; median over the rounds): local pool "
        f"{statistics.median(tree_cpu_per_flight[local]):.3f}, Dask "
        f"{statistics.median(tree_cpu_per_flight[dask]):.3f} (Dask / local "
        f"{statistics.median(tree_cpu_per_flight[dask]) / statistics.median(tree_cpu_per_flight[local]):.3f}): "
        "the executors' own overhead, which the load does not change much.",
        f"- Throughput, 2 workers / 1 worker (median of the per-round ratios): local pool "
        f"/ in-process {statistics.median(ratios(local, one_local)):.2f}x; Dask 2 / Dask 1 "
        f"{statistics.median(ratios(dask, one_dask)):.2f}x (ideal 2.00x on 2 idle cores).",
        f"- Median wall time of one flight's `Simulator.AdvanceTo` in the local pool: "
        f"{flight_wall[len(flight_wall) // 2]:.3f} s.",
        f"- Same seeds, same rows: the {len(records[local])} records of the local pool and "
        f"of Dask are {'identical' if same else '**not identical**'} (all keys but the "
        f"wall-time ones, {', '.join(sweep_records.TIMING_KEYS)}).",
    ]
    lines += ["", *sweep]
    arguments.out.parent.mkdir(parents=True, exist_ok=True)
    arguments.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
