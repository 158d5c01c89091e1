"""Many flights: parameter sweeps and Monte Carlo runs over local processes or Dask.

A ``Job`` is one flight: a scenario, overrides of its values in the TOML's dotted
form (``{"schedule.deviation": 0.1, "uncertainty.wind": [0.2, 0.0]}``), a mode,
a seed and the vehicle that flies it (``vehicle_model.VEHICLES``: the project's
quadrotor, or ``"rotorpy"`` with the rotorpy extra; the model it flies is the
scenario's ``[model]``, ``vehicle_model.with_model``). ``fly(jobs)`` flies them
and returns one *record* per job, in job order: a flat dict with the job
(``scenario``, ``mode``, ``seed``, ``vehicle``), the override values under their
dotted keys, every key of ``MissionResult.summary()`` and the
``drake_reach.diagnostics`` of the flight. A flight that raised has the job's keys
and ``error`` instead. ``write_csv`` writes records as one CSV row each.

Executors (``executor=``):

- ``"inprocess"``: one flight after the other in this process;
- ``"processes"`` (default): a local pool of ``workers`` fresh interpreters
  (``concurrent.futures`` with "spawn");
- ``"dask"``: ``dask.distributed`` (the optional extra ``pip install -e ".[dask]"``):
  a ``LocalCluster`` of ``workers`` single-threaded processes (without Dask's
  statistical profiler, which would sample the flights' stacks) when ``scheduler`` is
  None, else the running cluster at ``scheduler`` (``"tcp://HOST:PORT"``), whose
  workers must have drake_reach installed.

A flight depends only on its scenario, mode, seed and vehicle (the mission's noise
streams are keyed on the seed), so the records of a job list are the same whichever
executor flew it, up to the keys in ``sweep_records.TIMING_KEYS`` that measure the machine.
Overrides are applied and checked (by ``Scenario``'s own validation) for every job
before the first flight, so a bad key or value raises ``ValueError`` naming it
and nothing is flown.

Worker processes are long-lived: each one imports the systems framework once
(``_worker_setup``) and keeps the reach tubes' shape tables in memory for all its
later flights.

Scripts that use ``"processes"`` or a ``LocalCluster`` need the usual
``if __name__ == "__main__":`` guard (the workers are spawned interpreters).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time as wall_clock
from dataclasses import dataclass, field

import numpy as np

from drake_reach.scenario import Scenario, load_scenario

#: The executors ``fly`` knows.
EXECUTORS = ("inprocess", "processes", "dask")

# The stream that draws a random-wind run's mean wind, apart from the mission's
# own wind/actuator/sensor streams (mission._seeds).
_WIND_VARIANT_STREAM = 7919


@dataclass(frozen=True)
class Job:
    """One flight: ``scenario`` with ``overrides`` applied, flown in ``mode`` with
    ``seed``.

    Args:
        scenario: a built-in name, a TOML path or a ``Scenario``.
        mode: one of the scheduler's modes (``drake_reach.scheduler.MODES``).
        seed: integer >= 0; seeds the wind gusts, actuator and sensor noise.
        overrides: dotted key -> value, as in the TOML (``"schedule.horizon"``,
            ``"uncertainty.wind"``); see ``apply_overrides``.
        settings: dotted setting -> value (``"timing.goal_lead_time"``,
            ``"tube.method"``), replaced in the settings the scenario gives
            (``settings.policy_settings``, ``settings.replace_setting``): a
            scheduler variant that is not a scenario key (``analysis/ablation.py``).
            Their names appear in the record as ``settings.<path>``.
        vehicle: which vehicle flies (``vehicle_model.VEHICLES``, as
            ``mission.simulate``'s ``vehicle``): ``"quadrotor"`` or ``"rotorpy"``.
    """

    scenario: object
    mode: str
    seed: int
    overrides: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    vehicle: str = "quadrotor"


def _table_fields(scenario: Scenario) -> dict:
    """Table name -> field names, for every dataclass-valued field of a Scenario
    (``vehicle``, ``mission``, ``uncertainty``, ``schedule``, and any table a
    later Scenario adds)."""
    tables = {}
    for scenario_field in dataclasses.fields(scenario):
        value = getattr(scenario, scenario_field.name)
        if dataclasses.is_dataclass(value):
            tables[scenario_field.name] = tuple(f.name for f in dataclasses.fields(value))
    return tables


def apply_overrides(scenario, overrides) -> Scenario:
    """``scenario`` with some values replaced, checked like a scenario file.

    Args:
        scenario: a ``Scenario`` or a name/path.
        overrides: dotted key -> value: ``"table.field"`` for a field of a table
            (``"schedule.deviation"``), or a top-level field (``"obstacles"``,
            ``"name"``). Values are what the TOML would hold (numbers, booleans,
            strings, lists).

    Raises:
        ValueError: an unknown key (naming it and the known ones), or a value the
            scenario rejects (its message names the dotted key and the value).
    """
    scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if not overrides:
        return scenario
    if not isinstance(overrides, dict):
        raise ValueError(f"overrides must be a dict of dotted keys, got {overrides!r}")
    tables = _table_fields(scenario)
    top_level = tuple(f.name for f in dataclasses.fields(scenario) if f.name not in tables)
    changes: dict = {}
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise ValueError(f"override keys must be strings, got {key!r}")
        table, dot, name = key.partition(".")
        if dot:
            if table not in tables or name not in tables[table]:
                known = (", ".join(f"{table}.{n}" for n in tables[table]) if table in tables
                         else ", ".join(sorted(tables)))
                raise ValueError(f"unknown key {key} = {value!r} (known: {known})")
            changes.setdefault(table, {})[name] = value
        elif key in top_level:
            changes[key] = value
        else:
            raise ValueError(f"unknown key {key} = {value!r} (known: tables "
                             f"{', '.join(sorted(tables))}; top-level {', '.join(top_level)})")
    return scenario.replace(**changes)


def _check_job(job) -> tuple:
    """(scenario with overrides, mode, seed) of ``job``, or ValueError (an
    ImportError naming the extra for a RotorPy job without RotorPy)."""
    from drake_reach.settings import MODES

    if not isinstance(job, Job):
        raise ValueError(f"jobs must be Job objects, got {job!r}")
    if job.mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}; got {job.mode!r}")
    seed = job.seed
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    scenario = apply_overrides(job.scenario, job.overrides)
    _check_vehicle(job.vehicle, scenario)
    return scenario, job.mode, int(seed)


def _check_vehicle(vehicle, scenario: Scenario | None = None) -> str:
    """``vehicle`` if it is one of ``vehicle_model.VEHICLES`` (else a ValueError
    naming it) and, given a ``scenario``, can fly it: for ``"rotorpy"``,
    ``rotorpy_vehicle.import_rotorpy``'s ImportError without the extra and a
    ValueError for what RotorPy does not fly (``check_rotorpy_scenario``). Job
    lists check the name only: they may be flown where the extra is."""
    from drake_reach.vehicle_model import VEHICLES

    if not isinstance(vehicle, str) or vehicle not in VEHICLES:
        raise ValueError(f"vehicle must be one of {', '.join(VEHICLES)}; got {vehicle!r}")
    if vehicle == "rotorpy" and scenario is not None:
        from drake_reach.rotorpy_vehicle import check_rotorpy_scenario, import_rotorpy

        import_rotorpy()
        check_rotorpy_scenario(scenario)
    return vehicle


def _changed_settings(scenario: Scenario, mode: str, changes: dict):
    """The scenario's policy settings with ``changes`` (dotted path -> value)."""
    from drake_reach.settings import policy_settings, replace_setting

    settings = policy_settings(scenario, mode)
    for path, value in changes.items():
        settings = replace_setting(settings, path, value)
    return settings


def _check_settings(settings: dict) -> None:
    from drake_reach.settings import check_setting_path

    for key in settings:
        check_setting_path(key)


def _record_header(job: Job, scenario: Scenario) -> dict:
    header = {"scenario": scenario.name, "mode": job.mode, "seed": int(job.seed),
              "vehicle": job.vehicle}
    for key, value in job.overrides.items():
        header[key] = value.tolist() if hasattr(value, "tolist") else value
    for key, value in job.settings.items():
        header[f"settings.{key}"] = value.tolist() if hasattr(value, "tolist") else (
            value if isinstance(value, (int, float, str, bool)) or value is None
            else repr(value))
    return header


_blas_controls = None


def _openblas_thread_controls() -> list:
    """(get, set) of the thread count of every OpenBLAS loaded in this process.

    OpenBLAS splits large products over its threads, and the split changes the
    order of the floating-point sums: the same flight gives results a few ulps
    apart with 1 or 2 BLAS threads (Dask's workers start with 1). Flights are
    therefore always flown with one BLAS thread, which is also what K worker
    processes on K cores want. Found the way threadpoolctl finds them: the
    libraries mapped into the process (Linux; elsewhere none, and nothing changes).
    """
    global _blas_controls
    if _blas_controls is None:
        import ctypes

        _blas_controls = []
        try:
            with open("/proc/self/maps", encoding="utf-8") as maps:
                paths = sorted({line.split()[-1] for line in maps
                                if "openblas" in line.lower() and line.split()[-1].startswith("/")})
        except OSError:
            paths = []
        for path in paths:
            try:
                library = ctypes.CDLL(path)
            except OSError:
                continue
            for prefix in ("openblas_", "scipy_openblas_"):
                for suffix in ("", "64_"):
                    getter = getattr(library, f"{prefix}get_num_threads{suffix}", None)
                    setter = getattr(library, f"{prefix}set_num_threads{suffix}", None)
                    if getter is not None and setter is not None:
                        _blas_controls.append((getter, setter))
    return _blas_controls


class _OneBlasThread:
    """Runs its block with one OpenBLAS thread and restores the previous count."""

    def __enter__(self):
        self._previous = [(getter(), setter) for getter, setter in _openblas_thread_controls()]
        for _, setter in self._previous:
            setter(1)

    def __exit__(self, *exception):
        for count, setter in self._previous:
            setter(count)
        return False


def fly_one(scenario: Scenario, mode: str, seed: int, header: dict | None = None,
            settings: dict | None = None, vehicle: str = "quadrotor") -> dict:
    """Flies one mission on ``vehicle`` and returns its record (see the module
    docstring).

    Runs in the workers; returns plain values only (small and picklable), not the
    ``MissionResult`` with its tubes. A flight that raises is reported in the
    record's ``error``, not raised, so it does not stop the other flights. The
    flight runs with one BLAS thread (``_openblas_thread_controls``), so its
    numbers do not depend on the executor.
    """
    from drake_reach.diagnostics import flight_diagnostics
    from drake_reach.mission import simulate

    record = dict(header or {"scenario": scenario.name, "mode": mode, "seed": seed,
                             "vehicle": vehicle})
    try:
        with _OneBlasThread():
            changed = _changed_settings(scenario, mode, settings) if settings else None
            result = simulate(scenario, mode, seed, settings=changed, vehicle=vehicle)
            flight = dict(result.summary())
            flight.update(flight_diagnostics(result))
    except Exception as error:  # noqa: BLE001 - reported in the record
        return {**record, "error": f"{type(error).__name__}: {' '.join(str(error).split())}"}
    # The job's own keys stay first; the summary's scenario/mode/seed agree with them.
    for key, value in flight.items():
        if key not in record:
            record[key] = value
    return record


def _fly_task(task) -> dict:
    return fly_one(*task)


def _worker_setup() -> int:
    """Runs once in each worker before its first flight: loads the systems
    framework and the mission modules, so no flight pays for them. Returns the pid."""
    import drake_reach.mission  # noqa: F401 - imported for its side effect

    return os.getpid()


class ProgressBar:
    """A text progress bar with elapsed time and ETA on stderr:
    ``label [#####.....] 12/400 3 s, ETA 97 s``.

    On a terminal it redraws one line; otherwise (a log file) it prints a line
    every 10 % so the log stays short. The ETA is the mean time per finished step
    times the steps left.

    Args:
        total: the number of steps.
        label: the text before the bar.
        stream: where to write (default ``sys.stderr``).
        width: the bar's width in characters.
    """

    def __init__(self, total: int, label: str = "", *, stream=None, width: int = 30):
        self.total = max(int(total), 1)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self._started = wall_clock.perf_counter()
        self._interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_decile = -1

    def text(self, done: int, total: int, elapsed: float) -> str:
        """The bar's line after ``done`` of ``total`` steps in ``elapsed`` s."""
        fraction = min(done / total, 1.0)
        filled = int(round(fraction * self.width))
        line = (f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                f"{done}/{total} {elapsed:.0f} s")
        if 0 < done < total:
            line += f", ETA {elapsed / done * (total - done):.0f} s"
        return line

    def __call__(self, done: int, total: int | None = None) -> None:
        total = self.total if total is None else max(int(total), 1)
        text = self.text(done, total, wall_clock.perf_counter() - self._started)
        if self._interactive:
            self.stream.write("\r" + text + "\033[K" + ("\n" if done >= total else ""))
        else:
            decile = int(min(done / total, 1.0) * 10)
            if decile == self._last_decile and done < total:
                return
            self._last_decile = decile
            self.stream.write(text + "\n")
        self.stream.flush()


def default_workers() -> int:
    """The local cores this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not Linux
        return max(os.cpu_count() or 1, 1)


def fly(jobs, *, executor: str = "processes", workers: int | None = None,
        scheduler: str | None = None, progress=None) -> list[dict]:
    """Flies ``jobs`` and returns their records, in job order.

    Args:
        jobs: ``Job``s.
        executor: ``"inprocess"``, ``"processes"`` or ``"dask"`` (module docstring).
        workers: processes to fly in (default: the local cores); with
            ``"processes"``, 1 (or a single job) flies in this process, without a
            pool; for ``"dask"`` the size of the ``LocalCluster`` (ignored with
            ``scheduler``).
        scheduler: ``"tcp://HOST:PORT"`` of a running Dask scheduler (only with
            ``executor="dask"``).
        progress: None, or ``progress(done, total)`` called after each flight
            (e.g. a ``ProgressBar``).

    Raises:
        ValueError: a bad executor, worker count, job, override key or value, or
            vehicle, before any flight.
        ImportError: a RotorPy job without the rotorpy extra, before any flight.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if workers is not None and (isinstance(workers, bool)
                                or not isinstance(workers, (int, np.integer)) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if scheduler is not None and executor != "dask":
        raise ValueError(f"scheduler {scheduler!r} needs executor 'dask', got {executor!r}")
    jobs = list(jobs)
    tasks = []
    for job in jobs:
        scenario, mode, seed = _check_job(job)
        if job.settings:
            _check_settings(job.settings)
        # fly_one's arguments, in order: a plain tuple travels to any executor.
        tasks.append((scenario, mode, seed, _record_header(job, scenario),
                      dict(job.settings) or None, job.vehicle))
    workers = default_workers() if workers is None else int(workers)
    total = len(tasks)
    if progress is not None:
        progress(0, total)
    if executor == "dask":
        return _fly_dask(tasks, workers, scheduler, progress)
    if executor == "inprocess" or total <= 1 or workers == 1:
        records = []
        for task in tasks:
            records.append(_fly_task(task))
            if progress is not None:
                progress(len(records), total)
        return records
    return _fly_processes(tasks, workers, progress)


def _fly_processes(tasks, workers, progress) -> list[dict]:
    import concurrent.futures
    import multiprocessing

    total = len(tasks)
    records: list = [None] * total
    # "spawn": fresh interpreters, so no state of this process (pydrake's threads,
    # caches) is forked half-way.
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(
            max_workers=min(workers, total), mp_context=context,
            initializer=_worker_setup) as pool:
        futures = {pool.submit(_fly_task, task): index for index, task in enumerate(tasks)}
        for done, future in enumerate(concurrent.futures.as_completed(futures), start=1):
            records[futures[future]] = future.result()
            if progress is not None:
                progress(done, total)
    return records


def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A ``dask.distributed.Client``: connected to ``scheduler`` (``tcp://HOST:PORT``),
    or to a new ``LocalCluster`` of ``workers`` single-threaded processes (no
    dashboard). Close it (``client.close()``, and ``client.cluster.close()`` for
    the LocalCluster) when done, or use it as a context manager.

    Raises:
        ValueError: when dask.distributed is not installed (the ``dask`` extra).
    """
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ValueError("executor 'dask' needs dask.distributed: pip install -e \".[dask]\" "
                         "(or pip install \"dask[distributed]\")") from None
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise ValueError(f"scheduler must be an address like tcp://HOST:PORT, got "
                             f"{scheduler!r}")
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as error:
            raise ValueError(f"cannot reach the Dask scheduler {scheduler}: "
                             f"{' '.join(str(error).split())}") from None
    import dask

    # One thread per worker: a flight is single-threaded Python (the GIL), and
    # pydrake's systems are not meant to be shared across threads. No statistical
    # profiler in the workers: it samples the flying thread's Python stack every
    # 10 ms, taking the GIL from the flight each time, for a dashboard this
    # cluster does not have (the nannies pass the setting on to their workers).
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                               processes=True, dashboard_address=None)
    return Client(cluster)


def _fly_dask(tasks, workers, scheduler, progress) -> list[dict]:
    from dask.distributed import as_completed

    client = dask_client(scheduler, workers)
    try:
        # Every worker present now imports the systems framework once; workers
        # that join later do it with their first flight.
        client.run(_worker_setup)
        total = len(tasks)
        futures = client.map(_fly_task, tasks, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        records: list = [None] * total
        for done, future in enumerate(as_completed(futures), start=1):
            records[index[future.key]] = future.result()
            if progress is not None:
                progress(done, total)
        return records
    finally:
        cluster = client.cluster if scheduler is None else None
        client.close()
        if cluster is not None:
            cluster.close()


# --- job lists ----------------------------------------------------------------


def sweep_jobs(scenario, mode, values: dict, seeds, *,
               vehicle: str = "quadrotor") -> list[Job]:
    """The cartesian product of ``values`` times ``seeds``, as jobs flown on
    ``vehicle`` (``Job.vehicle``).

    Args:
        scenario: a ``Scenario`` or a name/path.
        mode: a mode, or a list of modes (then the product runs over them too).
        values: dotted key -> list of values, e.g. ``{"uncertainty.wind": [[0, 0],
            [0.1, 0]], "schedule.deviation": [0.1, 0.25]}``.
        seeds: a count S (seeds 0..S-1) or a list of seeds.

    Returns:
        Jobs ordered by mode, then by the values (the first key slowest), then seed.
    """
    import itertools

    modes = [mode] if isinstance(mode, str) else list(mode)
    seed_list = seed_list_of(seeds)
    keys = list(values)
    for key in keys:
        if not isinstance(values[key], (list, tuple)) or not values[key]:
            raise ValueError(f"{key} needs a non-empty list of values, got {values[key]!r}")
    vehicle = _check_vehicle(vehicle)
    return [Job(scenario, one_mode, seed, dict(zip(keys, combination)), vehicle=vehicle)
            for one_mode in modes
            for combination in itertools.product(*(values[key] for key in keys))
            for seed in seed_list]


def seed_list_of(seeds) -> list[int]:
    """A count S -> [0 .. S-1]; a list of integers >= 0 -> itself."""
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, (bool, np.bool_)):
        if seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {seeds}")
        return list(range(int(seeds)))
    values = list(seeds)
    if not values or any(isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                         or seed < 0 for seed in values):
        raise ValueError(f"seeds must be a count >= 1 or a non-empty list of integers "
                         f">= 0, got {seeds!r}")
    return [int(seed) for seed in values]


def random_wind_overrides(scenario, seed: int) -> dict:
    """The overrides of one random-wind run: a mean wind inside the declared bound.

    The tube assumes the wind stays in the zero-centred ball of radius
    ``r = |d| + sqrt(lambda_max(gust))`` of ``scenario`` (``wind_bound_shape``).
    The run draws a mean wind d' uniformly in that disc (direction and magnitude)
    and gives it the gust bound ``(r - |d'|)^2 I``, so its own ball
    ``|d'| + (r - |d'|)`` is the declared one: every wind the ``WindSource`` can
    blow stays inside the bound the tube covers, and the tube is the same. The
    gust samples themselves come from the mission's seeded wind stream.

    Args:
        scenario: a ``Scenario`` or a name/path (with any overrides applied).
        seed: draws d' (a stream apart from the mission's noise streams).

    Returns:
        ``{"uncertainty.wind": [d'_x, d'_y], "uncertainty.gust": [[..], [..]]}``.
    """
    scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    target = float(scenario.wind_bound_shape()[0, 0])
    radius = math.sqrt(target)
    rng = np.random.default_rng([_WIND_VARIANT_STREAM, int(seed)])
    angle = rng.uniform(0.0, 2.0 * math.pi)
    magnitude = radius * math.sqrt(rng.random())  # uniform in the disc
    mean = magnitude * np.array([math.cos(angle), math.sin(angle)])
    gust = max(radius - float(np.linalg.norm(mean)), 0.0)
    # Rounding in |d'| + sqrt(eig(gust^2 I)) may land an ulp or two off r. Above r
    # would leave the bound; below r would be a new tube configuration (a new
    # SDP). Search a few ulps of |d'| and of the gust radius for r exactly, else
    # keep the closest below.

    def ulps(value):
        values = [value]
        for direction in (0.0, math.inf):
            step = value
            for _ in range(4):
                step = float(np.nextafter(step, direction))
                values.append(step)
        return values

    def overrides(mean_value, gust_value):
        return {"uncertainty.wind": [float(v) for v in mean_value],
                "uncertainty.gust": (max(gust_value, 0.0)**2 * np.eye(2)).tolist()}

    best = None
    for scale in ulps(1.0):
        for gust_value in ulps(gust):
            trial = overrides(scale * mean, gust_value)
            achieved = float(apply_overrides(scenario, trial).wind_bound_shape()[0, 0])
            if achieved == target:
                return trial
            if achieved < target and (best is None or achieved > best[0]):
                best = (achieved, trial)
    return best[1]


def monte_carlo_jobs(scenario, modes, runs: int, *, first_seed: int = 0,
                     overrides: dict | None = None, vehicle: str = "quadrotor") -> list[Job]:
    """``runs`` random-wind runs (``random_wind_overrides``) in each of ``modes``,
    flown on ``vehicle`` (``Job.vehicle``).

    Run i uses seed ``first_seed + i`` for its wind and for the mission's noise;
    the modes fly the same variant with the same seed. ``overrides`` apply first
    (e.g. ``{"uncertainty.gust": 0.0004}``), so the random wind fills the bound of
    the overridden scenario.
    """
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise ValueError(f"runs must be an integer >= 1, got {runs!r}")
    vehicle = _check_vehicle(vehicle)
    overrides = dict(overrides or {})
    base = apply_overrides(scenario, overrides)
    modes = [modes] if isinstance(modes, str) else list(modes)
    seeds = range(int(first_seed), int(first_seed) + int(runs))
    variants = {seed: {**overrides, **random_wind_overrides(base, seed)} for seed in seeds}
    return [Job(scenario, mode, seed, variants[seed], vehicle=vehicle)
            for mode in modes for seed in seeds]


def parse_values(key: str, text: str) -> list:
    """The values of ``--set KEY=V1,V2,...``: ``text`` split at the commas outside
    brackets and quotes, each item read as a TOML value (``0.1``, ``200``,
    ``true``, ``"measured"``, ``[0.1, 0.0]``); a bare word is a string.

    Raises:
        ValueError: naming ``key`` and the item that is not a TOML value.
    """
    import re
    import tomllib

    items, depth, quote, current = [], 0, None, []
    for character in text.strip():
        if quote:
            quote = None if character == quote else quote
        elif character in "\"'":
            quote = character
        elif character == "[":
            depth += 1
        elif character == "]":
            depth -= 1
        elif character == "," and depth == 0:
            items.append("".join(current).strip())
            current = []
            continue
        current.append(character)
    items.append("".join(current).strip())
    values = []
    for item in items:
        if not item:
            raise ValueError(f"--set {key}: empty value in {text!r}")
        try:
            values.append(tomllib.loads(f"value = {item}")["value"])
        except tomllib.TOMLDecodeError:
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", item):
                raise ValueError(f"--set {key}: cannot read the value {item!r} (write it "
                                 "as in the TOML: 0.1, true, \"text\", [0.1, 0.0])") from None
            values.append(item)  # a bare word: `schedule.compute_time=measured`
    return values


# --- records --------------------------------------------------------------------


# --- the sweep's figure -----------------------------------------------------------
