"""Benchmark of the batch layer (issue 13): many `square` safety-liveness flights with
random disturbances, on the local process pool and on a Dask LocalCluster.

    python analysis/bench_batch.py [--flights 240] [--rounds 3] [--single 20]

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


def tree_cpu() -> float:
    """User + system CPU seconds of this process and of its finished children."""
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--flights", type=int, default=240,
                        help="flights per 2-worker executor (default 240)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--single", type=int, default=20,
                        help="flights per round of the one-worker measurements (default 20)")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    arguments = parser.parse_args(argv)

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
    arguments.out.parent.mkdir(parents=True, exist_ok=True)
    arguments.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
