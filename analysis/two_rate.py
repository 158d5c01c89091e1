"""Two-rate sensing and the per-tick monitor in the mission Diagram (issues 22 and 20).

Three studies, each flown with ``drake_reach.simulate`` (safety-liveness):

- ``checks``: position checks against the velocity sensor's error (0.005, 0.01,
  0.02, 0.05 m/s) on square, experiment and crossing, with every guarantee
  counter, against position-only sensing;
- ``latency``: fault detection on the square: wind x2/x4/x10, the cascade at half
  its modelled frequency, an unmodelled 0.3 /s drag; for position-only sensing,
  position sensing with the velocity channel's monitor, and two-rate sensing;
- ``mismatch``: issue 20's vehicles that are not the model (the TOML files in
  analysis/scenarios/: half frequency, drag, mass x1.3) on square, experiment and
  passby, with the velocity channel in both sensing modes;
- ``detectability``: the cascade at half its modelled frequency on the square
  against the velocity sensor's error (0.01 down to 0.00001 m/s): how accurate the
  velocity channel must be for the monitor to prove the fault inside the first
  interval.

Latency counts ticks from the first sample outside the tube (a tick sample of the
true state outside its reach set, or a point between ticks outside the
between-sample bound; ``evaluation.tube_escapes``'s test, one sample at a time)
to the first check that found an assumption broken (the monitor's check, or a
position measurement that contradicted the tube). The first tick whose velocity
measurement contradicts the tube is recomputed here from the logged state and the
sensor's noise stream (``VelocitySensor.noise``), independently of the policy.
A flight's promise (Lemma 1 as the user reads it) is broken when it collides, or
(safety-liveness) leaves lambda_d, inside certified time.

    python analysis/two_rate.py --study all --seeds 20
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import time
import tomllib

import numpy as np

import drake_reach
from drake_reach.cli_support import mission_status
from drake_reach.evaluation import between_sample_escapes, certified_windows, sample_escapes
from drake_reach.experiments import apply_overrides
from drake_reach.evaluation import held_values, model_acceleration, step_input_noise
from drake_reach.mission import (_state_log, _velocity_sensor_seed, build_mission_diagram,
                                 configure_simulator)
from drake_reach.two_rate import velocity_set
from drake_reach.velocity_loop import velocity_contradicts
from drake_reach.velocity_sensor import VelocitySensor

HERE = pathlib.Path(__file__).parent
RESULTS = HERE / "results" / "two_rate.md"
SCENARIOS = HERE / "scenarios"
MODE = "safety-liveness"
SENSOR_RADII = (0.005, 0.01, 0.02, 0.05)
FAULTS = {"wind x2": {"faults.wind_scale": 2.0}, "wind x4": {"faults.wind_scale": 4.0},
          "wind x10": {"faults.wind_scale": 10.0}}
MISMATCHES = ("half_frequency", "drag", "heavy")
SENSINGS = {"position": {}, "position + monitor": {"uncertainty.velocity_sensor": 1e-4},
            "two-rate": {"uncertainty.velocity_sensor": 1e-4, "schedule.sensing": "two-rate"}}


def mismatch_overrides(name: str) -> dict:
    """The [vehicle] and [model] keys of analysis/scenarios/square_<name>.toml."""
    data = tomllib.loads((SCENARIOS / f"square_{name}.toml").read_text())
    return {f"{table}.{key}": value for table in ("vehicle", "model")
            for key, value in data.get(table, {}).items() if key not in ("preset", "radius")}


def _scenario(name: str):
    path = SCENARIOS / f"{name}.toml"
    return drake_reach.load_scenario(path if path.exists() else name)


def first_escape(result) -> float:
    """The time of the first sample outside its tube in certified time (inf: none)."""
    planar = result.states[:, [0, 1, 6, 7]]
    first = math.inf
    for record, start, end in certified_windows(result.records):
        tube = record.tube
        mask = np.flatnonzero((result.times >= start - 1e-9) & (result.times <= end + 1e-9))
        for i in mask:
            if result.times[i] >= first:
                break
            step = (result.times[i] - start) / tube.dt
            k = int(round(step))
            if abs(step - k) < 1e-6:
                escaped = sample_escapes(tube, np.array([k]), planar[i:i + 1])
            elif step < len(tube) - 1:
                escaped = between_sample_escapes(tube, np.array([step]), planar[i:i + 1, :2])
            else:
                continue
            if escaped:
                first = float(result.times[i])
                break
    return first


def first_contradiction(result) -> float:
    """The first tick (time) whose velocity measurement contradicts the velocity set
    of the tube in force, recomputed from the true state and the sensor's noise."""
    scenario = result.scenario
    shape = scenario.uncertainty.velocity_sensor
    if shape is None:
        return math.inf
    dt = scenario.dt
    sensor = VelocitySensor(shape=shape, period=dt, seed=_velocity_sensor_seed(result.seed))
    for record, start, end in certified_windows(result.records):
        for k in range(int(round((end - start) / dt)) + 1):
            t = start + k * dt
            rows = np.flatnonzero(np.abs(result.times - t) < 1e-9)
            if len(rows) == 0:
                continue
            tick = int(round(t / dt))
            measured = result.states[rows[-1], 6:8] + sensor.noise(tick)
            if velocity_contradicts(velocity_set(record, k), measured, shape):
                return t
    return math.inf


def promise_broken(result) -> bool:
    """A collision, or (safety-liveness) |p - p_tau| > lambda_d, in certified time."""
    scenario = result.scenario
    certified = np.zeros(len(result.times), dtype=bool)
    for _, start, end in certified_windows(result.records):
        certified |= (result.times >= start - 1e-9) & (result.times <= end + 1e-9)
    obstacles = scenario.obstacles
    hit = np.zeros(len(result.times), dtype=bool)
    if len(obstacles):
        gaps = (np.linalg.norm(result.states[:, None, :2] - obstacles[None, :, :2], axis=2)
                - obstacles[None, :, 2] - scenario.vehicle.radius)
        hit = np.any(gaps <= 0.0, axis=1)
    drift = np.linalg.norm(result.states[:, :2] - result.planned_positions, axis=1)
    over = np.nan_to_num(drift) > scenario.schedule.deviation
    return bool(np.any(certified & (hit | (over if result.mode == MODE else False))))


def fly(name: str, seed: int, overrides: dict) -> dict:
    """One flight's row (every number the tables read)."""
    scenario = apply_overrides(_scenario(name), overrides)
    started = time.perf_counter()
    r = drake_reach.simulate(scenario, MODE, seed)
    wall = time.perf_counter() - started
    alarms = [rec.measurement_time for rec in r.records if rec.assumption_violation]
    first = r.records[0]
    return dict(
        scenario=name, seed=seed, overrides=overrides, checks=r.checks, outcome=r.outcome,
        goal=r.goal_reached, escapes=r.tube_escapes, samples=r.tube_samples_checked,
        collided=r.collided, liveness=r.liveness_violations, uncertified=r.uncertified_time,
        min_clearance=r.min_clearance, max_drift=r.max_drift,
        assumption=r.assumption_violations, input_bound=r.input_bound_violations,
        input=r.input_violations, velocity=r.velocity_violations,
        monitor_checks=sum(reason == "monitor" for reason in r.check_reasons),
        first_alarm=alarms[0] if alarms else math.inf,
        first_interval=first.certified_until if first.certified_until is not None else 0.0,
        first_escape=first_escape(r), first_contradiction=first_contradiction(r),
        promise_broken=promise_broken(r),
        exit_status=mission_status(r.summary())[0],
        dt=scenario.dt, wall=wall)


def _flights(jobs, cache: pathlib.Path) -> list[dict]:
    """Rows for (name, seed, overrides) jobs, read from ``cache`` when flown before."""
    known = {}
    if cache.exists():
        for line in cache.read_text().splitlines():
            row = json.loads(line)
            known[(row["scenario"], row["seed"], json.dumps(row["overrides"],
                                                              sort_keys=True))] = row
    rows = []
    with cache.open("a") as handle:
        for name, seed, overrides in jobs:
            key = (name, seed, json.dumps(overrides, sort_keys=True))
            if key not in known:
                known[key] = fly(name, seed, overrides)
                handle.write(json.dumps(known[key]) + "\n")
                handle.flush()
            rows.append(known[key])
    return rows


def _mean(values) -> str:
    values = [v for v in values if v is not None]
    return f"{np.mean(values):.2f}" if values else "-"


def _spread(values) -> str:
    values = np.asarray(values, dtype=float)
    return f"{values.mean():.2f} ± {values.std():.2f} ({values.min():g}-{values.max():g})"


def _guarantees(rows) -> str:
    return (f"{sum(r['escapes'] for r in rows)} / {sum(r['samples'] for r in rows)} | "
            f"{sum(r['collided'] for r in rows)} | {sum(r['liveness'] for r in rows)} | "
            f"{sum(r['uncertified'] or 0.0 for r in rows):.3g} | "
            f"{sum(r['goal'] for r in rows)} / {len(rows)}")


def checks_study(seeds, cache) -> list[str]:
    lines = ["## Position checks against the velocity sensor's error", "",
             f"Safety-liveness, seeds 0-{len(seeds) - 1}; two-rate at K_v = 5 /s "
             "(``schedule.velocity_gain``). Every check is counted (the first and the one "
             "that confirms the final goal too).", "",
             "| scenario | sensing | V radius (m/s) | checks mean ± std (range) | escapes / "
             "samples | collisions | liveness violations | uncertified (s) | goals | "
             "monitor checks | input / velocity violations in flight | input bound "
             "violations (post-flight) | wall per flight (s) |",
             "|---|---|---:|---|---|---:|---:|---:|---|---:|---|---:|---:|"]
    for name in ("square", "experiment", "crossing"):
        variants = [("position", "-", {})] + [
            ("two-rate", f"{r:g}", {"schedule.sensing": "two-rate",
                                    "uncertainty.velocity_sensor": r**2}) for r in SENSOR_RADII]
        for sensing, radius, overrides in variants:
            rows = _flights([(name, s, overrides) for s in seeds], cache)
            lines.append(
                f"| {name} | {sensing} | {radius} | {_spread([r['checks'] for r in rows])} | "
                f"{_guarantees(rows)} | {sum(r['monitor_checks'] for r in rows)} | "
                f"{sum(r['input'] or 0 for r in rows)} / {sum(r['velocity'] or 0 for r in rows)} "
                f"| {sum(r['input_bound'] or 0 for r in rows)} | "
                f"{np.mean([r['wall'] for r in rows]):.1f} |")
            print(lines[-1], flush=True)
    return lines


def _ticks(rows, start, end) -> str:
    gaps = [round((r[end] - r[start]) / r["dt"]) for r in rows
            if math.isfinite(r[start]) and math.isfinite(r[end])]
    never = sum(1 for r in rows if math.isfinite(r[start]) and not math.isfinite(r[end]))
    if not gaps:
        return "-" if not never else f"never ({never})"
    text = f"{int(np.median(gaps))} / {max(gaps)}"
    return text + (f", never in {never}" if never else "")


def latency_study(seeds, cache) -> list[str]:
    lines = ["## Fault detection on the square", "",
             f"Seeds 0-{len(seeds) - 1}. *escape to alarm*: ticks from the first sample "
             "outside the tube to the first check that found an assumption broken (median "
             "/ max over the flights with an escape; negative when the alarm came first, "
             "and the escapes only after the monitor's response). *contradiction to "
             "check*: ticks from "
             "the first tick whose velocity measurement contradicts the tube (recomputed "
             "from the log) to that check. *before the first check*: flights whose first "
             "alarm came inside the first plan's certified interval, before the check "
             "that ends it (position sensing finds a fault at a check or never).", "",
             "| fault | sensing | flights with an escape | escape to alarm (ticks) | "
             "flights with a velocity contradiction | contradiction to check (ticks) | "
             "flagged in flight | before the first check | collisions | promise broken | "
             "checks | "
             "outcomes |", "|---|---|---:|---|---:|---|---:|---:|---:|---:|---:|---|"]
    faults = dict(FAULTS)
    faults["cascade at half frequency"] = mismatch_overrides("half_frequency")
    faults["0.3 /s drag"] = mismatch_overrides("drag")
    for fault, overrides in faults.items():
        for sensing, extra in SENSINGS.items():
            rows = _flights([("square", s, {**overrides, **extra}) for s in seeds], cache)
            flagged = sum(1 for r in rows if math.isfinite(r["first_alarm"])
                          or (r["input"] or 0) + (r["velocity"] or 0) > 0)
            outcomes = ", ".join(f"{k} {v}" for k, v in sorted(
                {o: sum(r["outcome"] == o for r in rows) for o in
                 {r["outcome"] for r in rows}}.items()))
            lines.append(
                f"| {fault} | {sensing} | "
                f"{sum(math.isfinite(r['first_escape']) for r in rows)} | "
                f"{_ticks(rows, 'first_escape', 'first_alarm')} | "
                f"{sum(math.isfinite(r['first_contradiction']) for r in rows)} | "
                f"{_ticks(rows, 'first_contradiction', 'first_alarm')} | {flagged} | "
                f"{sum(r['first_alarm'] < r['first_interval'] - 1e-9 for r in rows)} | "
                f"{sum(r['collided'] for r in rows)} | "
                f"{sum(r['promise_broken'] for r in rows)} | "
                f"{_mean([r['checks'] for r in rows])} | {outcomes} |")
            print(lines[-1], flush=True)
    return lines


def mismatch_study(seeds, cache) -> list[str]:
    lines = ["## Vehicles that are not the model (issue 20 item 3)", "",
             f"Seeds 0-{len(seeds) - 1}; the [vehicle]/[model] tables of "
             "analysis/scenarios/square_*.toml on square, experiment and passby. *flagged*: "
             "an assumption, input or velocity violation seen in flight. *exit*: "
             "`drake-reach simulate`'s status (`cli_support.mission_status`: 0 only for "
             "the goal reached without a collision, a tube escape or an excursion beyond "
             "lambda_d).", "",
             "| vehicle | scenario | sensing | flagged in flight | first alarm (s, median) | "
             "collisions | min clearance (mm) | promise broken | broken with exit 0 | "
             "checks | input bound violations (post-flight, mean) | goals |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for case in MISMATCHES:
        overrides = mismatch_overrides(case)
        for name in ("square", "experiment", "passby"):
            for sensing, extra in SENSINGS.items():
                rows = _flights([(name, s, {**overrides, **extra}) for s in seeds], cache)
                flagged = sum(1 for r in rows if math.isfinite(r["first_alarm"])
                              or (r["input"] or 0) + (r["velocity"] or 0) > 0)
                alarms = [r["first_alarm"] for r in rows if math.isfinite(r["first_alarm"])]
                lines.append(
                    f"| {case} | {name} | {sensing} | {flagged} / {len(rows)} | "
                    f"{np.median(alarms) if alarms else '-':.4} | "
                    f"{sum(r['collided'] for r in rows)} | "
                    f"{1000 * min(r['min_clearance'] for r in rows):.1f} | "
                    f"{sum(r['promise_broken'] for r in rows)} | "
                    f"{sum(r['promise_broken'] and r['exit_status'] == 0 for r in rows)} | "
                    f"{_mean([r['checks'] for r in rows])} | "
                    f"{_mean([r['input_bound'] for r in rows])} | "
                    f"{sum(r['goal'] for r in rows)} |")
                print(lines[-1], flush=True)
    return lines


def first_interval_excess(name: str, seed: int, overrides: dict) -> dict:
    """What the true flight's eta_u leaves beyond U in the first plan's certified
    interval (``evaluation.input_bound_violations``'s step means, read from the
    logged state): the largest ``|eta|`` relative to U's boundary, the steps
    outside U, and the sum over the steps of ``dt`` times the radial distance of
    the step mean outside U, in m/s. With no velocity damping a window's velocity
    residual exceeds its bound without the sensor's part by at most that sum
    (triangle inequality), so a sensor whose errors may reach r_V hides it
    whenever it is under 2 r_V, and a window is sure to flag it only above 4 r_V."""
    from pydrake.systems.analysis import Simulator

    scenario = apply_overrides(_scenario(name), overrides)
    diagram, parts = build_mission_diagram(scenario, MODE, seed)
    simulator = Simulator(diagram)
    configure_simulator(simulator, parts)
    simulator.Initialize()
    simulator.AdvanceTo(parts.time_limit(simulator.get_context()))
    context = simulator.get_context()
    records = parts.scheduler.records(parts.scheduler.GetMyContextFromRoot(context))
    times, states = _state_log(parts, context)
    player, wind_log = parts.player_log.FindLog(context), parts.wind_log.FindLog(context)
    record, start, end = certified_windows(records)[0]
    dt = scenario.dt
    grid = start + dt * np.arange(int(math.floor((end - start) / dt + 1e-6)))
    wind = held_values(grid, dt, wind_log.sample_times(), wind_log.data().T)
    noise, _ = step_input_noise(grid, dt, times, states, player.sample_times(),
                                player.data().T,
                                model_acceleration(scenario, grid, dt, times, states, wind))
    if record.predicted_lag is not None:
        noise = noise + record.predicted_lag.step_means[:len(grid)]
    ratio = np.sqrt(np.einsum("ki,ij,kj->k", noise, np.linalg.inv(record.input_shape), noise))
    outside = ratio > 1.0
    radial = np.linalg.norm(noise[outside], axis=1) * (1.0 - 1.0 / ratio[outside])
    return dict(end=end, ratio=float(ratio.max()), steps=int(outside.sum()),
                excess=float(dt * radial.sum()))


#: Velocity sensor radii (m/s) of the detectability study, coarsest first.
DETECTABILITY_RADII = (0.01, 0.003, 0.001, 0.0003, 0.0001, 0.00001)


def detectability_study(seeds, cache) -> list[str]:
    lines = ["## How accurate a velocity channel must be to see the half-frequency cascade",
             "", f"Square, seeds 0-{len(seeds) - 1}, the cascade at half its modelled "
             "frequency (analysis/scenarios/square_half_frequency.toml). The monitor's "
             "window test (``tick_monitor``) flags a window only when the measured "
             "velocities prove eta_u, the wind or the sensor out of their bounds; the "
             "sensor's part of every window's bound is about 2 r_V, so a fault whose "
             "velocity effect over the window stays under it is consistent with the "
             "bounds and no sound test on these measurements can flag it. *in the first "
             "interval*: flights whose first alarm came before the first plan's "
             "certified interval ended. *input bound violations*: steps whose true "
             "eta_u (from the logged state, post-flight) left U.", "",
             "| sensing | V radius (m/s) | flagged in flight | in the first interval | "
             "first alarm (s, median / max) | first interval (s, median) | escapes / "
             "samples | collisions | promise broken | checks | input bound violations "
             "(post-flight, mean) |", "|---|---:|---:|---:|---|---:|---|---:|---:|---:|---:|"]
    overrides = mismatch_overrides("half_frequency")
    for sensing, extra in (("position + monitor", {}),
                           ("two-rate", {"schedule.sensing": "two-rate"})):
        for radius in DETECTABILITY_RADII:
            variant = {**overrides, **extra, "uncertainty.velocity_sensor": radius**2}
            rows = _flights([("square", s, variant) for s in seeds], cache)
            alarms = [r["first_alarm"] for r in rows if math.isfinite(r["first_alarm"])]
            early = sum(r["first_alarm"] < r["first_interval"] - 1e-9 for r in rows)
            lines.append(
                f"| {sensing} | {radius:g} | {len(alarms)} / {len(rows)} | "
                f"{early} / {len(rows)} | "
                + (f"{np.median(alarms):.3f} / {max(alarms):.3f}" if alarms else "-")
                + f" | {np.median([r['first_interval'] for r in rows]):.3f} | "
                f"{sum(r['escapes'] for r in rows)} / {sum(r['samples'] for r in rows)} | "
                f"{sum(r['collided'] for r in rows)} | "
                f"{sum(r['promise_broken'] for r in rows)} | "
                f"{_mean([r['checks'] for r in rows])} | "
                f"{_mean([r['input_bound'] for r in rows])} |")
            print(lines[-1], flush=True)
    excess = [first_interval_excess("square", s, overrides) for s in seeds]
    values = np.array([e["excess"] for e in excess]) * 1e3
    lines += ["", "What the fault leaves beyond U inside the first interval (the first "
              "plan as position sensing flies it: the velocity channel changes nothing "
              "before its first alarm; the interval ends at "
              f"{np.median([e['end'] for e in excess]):.3f} s; "
              "``first_interval_excess``): the largest step mean of eta_u is "
              f"{min(e['ratio'] for e in excess):.3f}-{max(e['ratio'] for e in excess):.3f} "
              f"times U's boundary, on {min(e['steps'] for e in excess)}-"
              f"{max(e['steps'] for e in excess)} steps, and the velocity it adds beyond U "
              f"over the interval is {values.min():.2f}-{values.max():.2f} mm/s (median "
              f"{np.median(values):.2f}). A sensor of radius r_V hides up to 2 r_V of it "
              "from every window and a window is sure to see it only above 4 r_V: at "
              "r_V = 0.01 m/s no velocity measurement can prove this fault inside the "
              "first interval, at 0.001 m/s it is proven in the flights whose excess "
              "beats the noise drawn."]
    print(lines[-1], flush=True)
    return lines


STUDIES = {"checks": checks_study, "latency": latency_study, "mismatch": mismatch_study,
           "detectability": detectability_study}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", choices=(*STUDIES, "all"), default="all")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--mismatch-seeds", type=int, default=10)
    parser.add_argument("--cache", type=pathlib.Path, default=pathlib.Path(
        "/tmp/drake_reach_two_rate_flights.jsonl"), help="rows of flights flown before")
    parser.add_argument("--out", type=pathlib.Path, default=RESULTS)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    names = list(STUDIES) if args.study == "all" else [args.study]
    lines = []
    for name in names:
        seeds = range(args.mismatch_seeds if name == "mismatch" else args.seeds)
        lines += STUDIES[name](seeds, args.cache) + [""]
    header = ["# Two-rate sensing and the per-tick monitor (issues 22 and 20)", "",
              f"Regenerate: `python analysis/two_rate.py --study {args.study} --seeds "
              f"{args.seeds} --mismatch-seeds {args.mismatch_seeds}`", "",
              __doc__.split("\n\n", 1)[1].split("    python")[0].strip(), "",
              f"{time.perf_counter() - started:.0f} s wall time for the studies not cached."]
    from _report import write_report
    write_report(args.out if args.study == "all" else args.out.with_name(
        f"two_rate_{args.study}.md"), header + [""] + lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
