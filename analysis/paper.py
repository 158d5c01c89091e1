"""The paper's Table I and the Monte Carlo evidence for Lemma 1, as Markdown.

Report code, not library: the paper's numbers (``PAPER_TABLE1``), its row names,
the prose that reads our numbers beside the paper's, and the layout of
``analysis/results/table1.md`` and ``montecarlo.md``. The flights come from the
library's batch layer (``drake_reach.experiments.fly``: one record per flight,
``MissionResult.summary()`` plus ``drake_reach.diagnostics``):

- ``table1(scenario, seeds)`` flies the four modes of Table I and returns a
  ``Table1``; ``table1_markdown`` writes it beside the paper's numbers and tests
  the shape of the paper's table (``table1_shape``);
- ``monte_carlo(runs)`` flies random-wind runs
  (``experiments.monte_carlo_jobs``) and ``monte_carlo_markdown`` reports the
  counts Lemma 1 says must be zero and the distributions of checks and drift.

Used by ``analysis/table1.py``, ``analysis/montecarlo.py``, ``analysis/figures.py``
and ``drake-reach table1`` (which loads this file from the source checkout).
Nothing here tunes a scenario: the numbers are those of the scenario files
(``docs/scenarios.md``) and the mission Diagram (``docs/design.md``).
"""

from __future__ import annotations

import math
import time as wall_clock
from dataclasses import dataclass

import numpy as np

from drake_reach.diagnostics import LATE_REPLAN_DELAY, LATE_SAMPLE_TIME, NEAR_GOAL_DISTANCE
from drake_reach.experiments import (
    Job,
    default_workers,
    fly,
    monte_carlo_jobs,
    seed_list_of,
)
from drake_reach.scenario import Scenario, load_scenario

#: Table I's rows, in the paper's order, with the paper's names.
TABLE1_MODES = ("open-loop", "safety", "safety-liveness", "periodic")
MODE_NAMES = {
    "open-loop": "No checking",
    "safety": "Safety",
    "safety-liveness": "Safety and liveness",
    "periodic": "Closed loop (40 Hz)",
}

#: The paper's Table I: (number of state checks, max drift in cm), one run each.
PAPER_TABLE1 = {
    "open-loop": (1, 32.94),
    "safety": (8, 7.85),
    "safety-liveness": (13, 7.23),
    "periodic": (836, 4.87),
}

#: The modes whose tubes carry Lemma 1 (the Monte Carlo flies these).
SELF_TRIGGERED_MODES = ("safety", "safety-liveness")

#: Monte Carlo seeds start here, so that they do not repeat Table I's seeds 0..S-1.
MONTE_CARLO_FIRST_SEED = 1000



def _as_scenario(scenario) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def _executor(workers):
    # One worker flies in this process (no pool to start); more use the local pool.
    return "inprocess" if workers == 1 else "processes"


# --- statistics -----------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ModeStatistics:
    """The flights of one mode over many seeds.

    Attributes:
        mode: the mission mode.
        seeds: (S,) the seeds of the flights that finished.
        checks: (S,) state checks per flight (the initial one included).
        max_drift: (S,) max_t |p - p_tau| in m.
        min_clearance: (S,) closest approach to an obstacle disc in m (<= 0: hit).
        tube_escapes, tube_samples_checked: (S,) per flight.
        liveness_violation_time: (S,) seconds with |p - p_tau| > lambda_d.
        forced_checks: (S,) checks at which Lemma 1 could not be kept.
        goal_reached: (S,) bool.
        mission_time: (S,) simulated seconds.
        compute_time: (S,) wall seconds spent in checks.
        worst_state_ratio, worst_position_ratio: (S,) max normalized radius of the
            true state in its reach set, and of the position in R_p (``tube_margins``;
            > 1 is outside).
        worst_late_state_ratio: (S,) the same over samples at least
            ``LATE_SAMPLE_TIME`` into their tube.
        position_escapes: (S,) tube samples whose position left R_p.
        input_noise_peak, input_noise_over_steps, input_noise_over_scenario_steps,
            command_peak, enlarged_input_plans, largest_input_radius,
            largest_tube_input_radius, largest_lag_bound: (S,) from
            ``realized_input_noise``.
        first_arrival, final_arrival, late_replans, late_replans_near_goal,
            late_replan_delay, late_replan_delay_near_goal: (S,) from
            ``replan_delays`` (times in s).
        worst_state_check_time, worst_state_time_after_plan: (S,) where the worst
            normalized radius was (NaN without tubes).
        failures: ((seed, message), ...) flights that raised.
    """

    mode: str
    seeds: np.ndarray
    checks: np.ndarray
    max_drift: np.ndarray
    min_clearance: np.ndarray
    tube_escapes: np.ndarray
    tube_samples_checked: np.ndarray
    liveness_violation_time: np.ndarray
    forced_checks: np.ndarray
    goal_reached: np.ndarray
    mission_time: np.ndarray
    compute_time: np.ndarray
    worst_state_ratio: np.ndarray
    worst_position_ratio: np.ndarray
    worst_late_state_ratio: np.ndarray
    position_escapes: np.ndarray
    input_noise_peak: np.ndarray
    input_noise_over_steps: np.ndarray
    input_noise_over_scenario_steps: np.ndarray
    command_peak: np.ndarray
    enlarged_input_plans: np.ndarray
    largest_input_radius: np.ndarray
    largest_tube_input_radius: np.ndarray
    largest_lag_bound: np.ndarray
    first_arrival: np.ndarray
    final_arrival: np.ndarray
    late_replans: np.ndarray
    late_replans_near_goal: np.ndarray
    late_replan_delay: np.ndarray
    late_replan_delay_near_goal: np.ndarray
    worst_state_check_time: np.ndarray
    worst_state_time_after_plan: np.ndarray
    uncertified_time: np.ndarray = None
    assumption_violations: np.ndarray = None
    failures: tuple = ()

    @staticmethod
    def from_summaries(mode: str, summaries) -> "ModeStatistics":
        """Collects the summaries of ``mode`` (others are ignored)."""
        mine = [s for s in summaries if s["mode"] == mode]
        flown = [s for s in mine if "error" not in s]

        def column(key, dtype=float):
            return np.array([s[key] for s in flown], dtype=dtype)

        def clearance(value):
            # JSON-style None stands for +inf (no obstacles).
            return math.inf if value is None else float(value)

        return ModeStatistics(
            mode=mode, seeds=column("seed", int), checks=column("checks", int),
            max_drift=column("max_drift_m"),
            min_clearance=np.array([clearance(s["min_clearance_m"]) for s in flown]),
            tube_escapes=column("tube_escapes", int),
            tube_samples_checked=column("tube_samples_checked", int),
            liveness_violation_time=column("liveness_violation_time_s"),
            forced_checks=column("forced_checks", int),
            goal_reached=column("goal_reached", bool),
            mission_time=column("mission_time_s"),
            compute_time=column("compute_time_s"),
            worst_state_ratio=column("worst_state_ratio"),
            worst_position_ratio=column("worst_position_ratio"),
            worst_late_state_ratio=column("worst_late_state_ratio"),
            position_escapes=column("position_escapes", int),
            input_noise_peak=column("input_noise_peak"),
            input_noise_over_steps=column("input_noise_over_steps"),
            input_noise_over_scenario_steps=column("input_noise_over_scenario_steps"),
            command_peak=column("command_peak"),
            enlarged_input_plans=column("enlarged_input_plans", int),
            largest_input_radius=column("largest_input_radius"),
            largest_tube_input_radius=column("largest_tube_input_radius"),
            largest_lag_bound=column("largest_lag_bound"),
            first_arrival=column("first_arrival_s"),
            final_arrival=column("final_arrival_s"),
            late_replans=column("late_replans", int),
            late_replans_near_goal=column("late_replans_near_goal", int),
            late_replan_delay=column("late_replan_delay_s"),
            late_replan_delay_near_goal=column("late_replan_delay_near_goal_s"),
            worst_state_check_time=np.array([
                np.nan if s["worst_state_check_time"] is None else s["worst_state_check_time"]
                for s in flown], dtype=float),
            uncertified_time=np.array([s.get("uncertified_time_s") or 0.0 for s in flown],
                                      dtype=float),
            assumption_violations=np.array([s.get("assumption_violations") or 0
                                            for s in flown], dtype=int),
            worst_state_time_after_plan=np.array([
                np.nan if s["worst_state_time_after_plan"] is None
                else s["worst_state_time_after_plan"] for s in flown], dtype=float),
            failures=tuple((s["seed"], s["error"]) for s in mine if "error" in s))

    @property
    def flights(self) -> int:
        return len(self.seeds)

    @property
    def collisions(self) -> int:
        """Flights that came within collision distance (min clearance <= 0)."""
        return int(np.sum(self.min_clearance <= 0.0))

    def seeds_where(self, mask) -> list[int]:
        return [int(seed) for seed in self.seeds[np.asarray(mask, dtype=bool)]]


@dataclass(frozen=True, eq=False)
class Table1:
    """Table I flown over many seeds.

    Attributes:
        scenario: the ``Scenario`` flown.
        seeds: the seeds (the same for every mode).
        rows: mode -> ``ModeStatistics``, in ``TABLE1_MODES`` order.
        wall_time: wall seconds for all the flights.
        workers: processes used.
    """

    scenario: Scenario
    seeds: tuple
    rows: dict
    wall_time: float
    workers: int


def table1(scenario="square", seeds=20, *, modes=TABLE1_MODES, workers: int | None = None,
           executor: str | None = None, scheduler: str | None = None,
           progress=None) -> Table1:
    """Flies Table I: every mode of ``modes`` on ``scenario`` for every seed.

    Args:
        scenario: a ``Scenario`` or a name/path (default: the paper's ``square``).
        seeds: a count S (seeds 0..S-1) or a list of seeds.
        modes: the modes (rows) to fly.
        workers: processes (default: the local cores; 1: in this process).
        executor, scheduler: as in ``experiments.fly`` (default: by ``workers``).
        progress: None or ``progress(done, total)``.
    """
    scenario = _as_scenario(scenario)
    seed_list = seed_list_of(seeds)
    for mode in modes:
        if mode not in TABLE1_MODES:
            raise ValueError(f"modes must be among {', '.join(TABLE1_MODES)}; got {mode!r}")
    jobs = [Job(scenario, mode, seed) for mode in modes for seed in seed_list]
    started = wall_clock.perf_counter()
    summaries = fly(jobs, executor=executor or _executor(workers), workers=workers,
                    scheduler=scheduler, progress=progress)
    wall_time = wall_clock.perf_counter() - started
    rows = {mode: ModeStatistics.from_summaries(mode, summaries) for mode in modes}
    return Table1(scenario, tuple(seed_list), rows, wall_time,
                  default_workers() if workers is None else workers)


def _mean_std_worst(values, scale: float = 1.0, digits: int = 2) -> str:
    if len(values) == 0:
        return "n/a"
    values = np.asarray(values, dtype=float) * scale
    return (f"{values.mean():.{digits}f} ± {values.std():.{digits}f} "
            f"({values.max():.{digits}f})")


@dataclass(frozen=True)
class ShapeClaim:
    """One property of the paper's Table I and whether our table has it."""

    claim: str
    holds: bool
    detail: str


def table1_shape(table: Table1) -> list[ShapeClaim]:
    """Tests our table for the shape of the paper's (Sec. VI):

    open loop drifts most and comes within collision distance (Fig. 5(a)); safety
    has no collision and uses <= 3 % of the periodic checks; safety-liveness
    needs more checks than safety and never exceeds lambda_d; periodic makes about
    mission_time x rate checks and drifts least. Claims about a missing row are
    left out.
    """
    rows = table.rows
    claims = []
    deviation = table.scenario.schedule.deviation
    rate = table.scenario.schedule.rate
    flown = {mode: row for mode, row in rows.items() if row.flights}

    def mean_drift_cm(mode):
        return 100.0 * float(flown[mode].max_drift.mean())

    if "open-loop" in flown and len(flown) > 1:
        others = {mode: mean_drift_cm(mode) for mode in flown if mode != "open-loop"}
        most = mean_drift_cm("open-loop") > max(others.values())
        worst_others = max(float(row.max_drift.max()) for mode, row in flown.items()
                           if mode != "open-loop")
        per_seed = bool(np.all(flown["open-loop"].max_drift > worst_others))
        claims.append(ShapeClaim(
            "open loop drifts the most", most,
            f"mean max drift {mean_drift_cm('open-loop'):.1f} cm vs "
            + ", ".join(f"{mode} {value:.1f} cm" for mode, value in others.items())
            + f"; every open-loop flight drifts more than the worst other flight "
            f"({100 * worst_others:.1f} cm): {'yes' if per_seed else 'no'}"))
    if "open-loop" in flown:
        row = flown["open-loop"]
        claims.append(ShapeClaim(
            "open loop comes within collision distance of an obstacle (Fig. 5(a))",
            row.collisions > 0,
            f"{row.collisions} of {row.flights} flights; min clearance "
            f"{100 * row.min_clearance.min():.1f} cm (median "
            f"{100 * np.median(row.min_clearance):.1f} cm)"))
    if "safety" in flown:
        row = flown["safety"]
        claims.append(ShapeClaim(
            "safety has no collision", row.collisions == 0,
            f"{row.collisions} of {row.flights} flights; min clearance "
            f"{100 * row.min_clearance.min():.1f} cm"))
    if "safety" in flown and "periodic" in flown:
        ratio = float(flown["safety"].checks.mean() / flown["periodic"].checks.mean())
        claims.append(ShapeClaim(
            "safety uses <= 3 % of the periodic checks", ratio <= 0.03,
            f"{flown['safety'].checks.mean():.1f} / {flown['periodic'].checks.mean():.1f}"
            f" = {100 * ratio:.2f} % (paper: 8 / 836 = 0.96 %)"))
    if "safety" in flown and "safety-liveness" in flown:
        liveness, safety = flown["safety-liveness"], flown["safety"]
        more = liveness.checks.mean() > safety.checks.mean()
        claims.append(ShapeClaim(
            "safety-liveness needs more checks than safety", bool(more),
            f"mean {liveness.checks.mean():.1f} vs {safety.checks.mean():.1f}; per seed, "
            f"more in {int(np.sum(liveness.checks > safety.checks))}, equal in "
            f"{int(np.sum(liveness.checks == safety.checks))}, fewer in "
            f"{int(np.sum(liveness.checks < safety.checks))} of {liveness.flights}"
            if len(liveness.seeds) == len(safety.seeds)
            and np.array_equal(liveness.seeds, safety.seeds)
            else f"mean {liveness.checks.mean():.1f} vs {safety.checks.mean():.1f}"))
    if "safety-liveness" in flown:
        row = flown["safety-liveness"]
        worst = float(row.max_drift.max())
        claims.append(ShapeClaim(
            f"safety-liveness never exceeds lambda_d = {100 * deviation:.0f} cm",
            worst <= deviation and float(row.liveness_violation_time.max()) == 0.0,
            f"worst max drift {100 * worst:.2f} cm; time over lambda_d "
            f"{row.liveness_violation_time.sum():.3f} s in total"))
    if "periodic" in flown:
        row = flown["periodic"]
        expected = row.mission_time * rate
        ratio = row.checks / expected
        claims.append(ShapeClaim(
            f"periodic makes about mission_time x {rate:g} checks",
            bool(np.all(np.abs(ratio - 1.0) <= 0.02)),
            f"checks / (mission_time x {rate:g}) in [{ratio.min():.4f}, {ratio.max():.4f}];"
            f" mission time {row.mission_time.mean():.2f} s (paper: 836 checks, about "
            f"{836 / rate:.1f} s)"))
        if len(flown) > 1:
            least = mean_drift_cm("periodic") < min(
                mean_drift_cm(mode) for mode in flown if mode != "periodic")
            claims.append(ShapeClaim(
                "periodic drifts the least", bool(least),
                f"mean max drift {mean_drift_cm('periodic'):.2f} cm vs "
                + ", ".join(f"{mode} {mean_drift_cm(mode):.2f} cm"
                            for mode in flown if mode != "periodic")))
    return claims


def _scenario_values(scenario: Scenario) -> str:
    from drake_reach.cascade import CascadeGains
    from drake_reach.settings import LAG_MARGIN, input_budget, jerk_limit
    from drake_reach.online_simulation import DEFAULT_GAINS

    u, s, m = scenario.uncertainty, scenario.schedule, scenario.mission
    sensor = float(np.sqrt(np.linalg.eigvalsh(u.sensor)[-1]))
    input_radius = float(np.sqrt(np.linalg.eigvalsh(u.input)[-1]))
    lag_allowance, injected = input_budget(scenario)
    jerk = jerk_limit(scenario, CascadeGains().attitude_frequency)
    if s.cascade_lag == "predicted":
        lag_text = (f"input noise budget U = {input_radius**2:g} I (radius "
                    f"{input_radius:.3f} m/s^2): {injected:.3f} m/s^2 injected actuator noise, "
                    "while the PID cascade's lag behind the commands is predicted "
                    "(attitude_lag: the tubes' centers follow it and the online simulation "
                    "corrects it), so each tube's U covers only the injected noise plus "
                    f"{LAG_MARGIN - 1:.0%} of the plan's lag bound (docs/vehicle.md)")
    else:
        lag_text = (f"input noise eta_u in a ball of {input_radius:.3f} m/s^2 (U = "
                    f"{input_radius**2:g} I), of which {lag_allowance:.3f} m/s^2 is allowed "
                    "for the PID cascade's lag behind the commands (certified per plan by "
                    f"attitude_lag.lag_error_bound) and {injected:.3f} m/s^2 is injected actuator "
                    "noise")
    return (f"sensor noise eta_x in a ball of radius {100 * sensor:.1f} cm, cm/s "
            f"(N_x); {lag_text}; "
            f"planner jerk limit {jerk:.3f} m/s^3 (settings.jerk_limit: the lag allowance's "
            f"jerk); wind d = {list(map(float, u.wind))} m/s with gust shape "
            f"{float(np.linalg.eigvalsh(u.gust)[-1]):g} I; drag k = "
            f"{list(map(float, u.drag))} 1/s; horizon T = {s.horizon:g} s with N = "
            f"{s.reach_sets} reach sets (dt = {scenario.dt:g} s); lambda_d = "
            f"{s.deviation:g} m; lambda_g = {m.goal_tolerance:g} m; t_r = {s.compute_time}; "
            f"v_max = {m.max_speed:g} m/s; vehicle radius {scenario.vehicle.radius:g} m; "
            f"planner clearance {m.clearance:g} m; PD gains (K_P, K_D) = {DEFAULT_GAINS}")


def table1_markdown(table: Table1, *, command: str | None = None) -> str:
    """Table I as Markdown: ours (mean ± std (worst) over the seeds) beside the
    paper's, the shape claims, why the numbers differ, and every flight."""
    scenario = table.scenario
    seeds = table.seeds
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[-1] + 1)):
        seed_text = f"{seeds[0]}-{seeds[-1]}"
    else:
        seed_text = ", ".join(map(str, seeds))
    lines = [f"# Table I: state checks and maximum drift on `{scenario.name}`", ""]
    if command:
        lines += [f"Regenerate: `{command}`", ""]
    flights = sum(row.flights for row in table.rows.values())
    plural = "s" if len(seeds) != 1 else ""
    lines += [
        f"{len(seeds)} seed{plural} ({seed_text}) per mode; each seed draws fresh sensor "
        f"and actuator noise (the `{scenario.name}` wind is the constant d). Ours: mean ± "
        "std (worst) over the seeds; the paper flew one run per mode. "
        f"{flights} flights in {table.wall_time:.0f} s wall time on {table.workers} "
        "process(es).", "",
        "| mode | checks (paper) | checks, ours | max drift cm (paper) | max drift cm, ours "
        "| collisions | tube escapes / samples | time over lambda_d (s) | forced checks "
        "| goal reached | mission time (s) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for mode, row in table.rows.items():
        paper_checks, paper_drift = PAPER_TABLE1[mode]
        if not row.flights:
            lines.append(f"| {MODE_NAMES[mode]} | {paper_checks} | failed | {paper_drift:.2f} "
                         f"| failed | | | | | | |")
            continue
        lines.append(
            f"| {MODE_NAMES[mode]} | {paper_checks} | {_mean_std_worst(row.checks, digits=1)} "
            f"| {paper_drift:.2f} | {_mean_std_worst(row.max_drift, 100.0)} "
            f"| {row.collisions} / {row.flights} "
            f"| {int(row.tube_escapes.sum())} / {int(row.tube_samples_checked.sum())} "
            f"| {row.liveness_violation_time.sum():.2f} | {int(row.forced_checks.sum())} "
            f"| {int(row.goal_reached.sum())} / {row.flights} "
            f"| {_mean_std_worst(row.mission_time)} |")
    lines += [
        "",
        "Columns: *checks* counts every state check, the initial one included; *max drift* "
        "is max_t |p(t) - p_tau(t)| against the plan in force; a *collision* is a flight "
        "whose position came within obstacle radius + vehicle radius of an obstacle "
        f"(min clearance <= 0; the vehicle radius is {scenario.vehicle.radius:g} m); *tube "
        "escapes* count true states outside their reach set at the tube's samples inside "
        "the certified interval [t_{s+1}, next check] (open loop and closed loop compute "
        "no tube after the first plan, so they have none to escape).", "",
        "## The shape of the paper's table", "",
    ]
    for claim in table1_shape(table):
        lines.append(f"- {'reproduced' if claim.holds else '**not reproduced**'}: "
                     f"{claim.claim}: {claim.detail}.")
    lines += ["", *_table1_notes(table), ""]
    failures = [(mode, seed, message) for mode, row in table.rows.items()
                for seed, message in row.failures]
    lines += ["## Every flight", "",
              "| seed | " + " | ".join(f"{MODE_NAMES[m]}: checks, drift cm, clearance cm"
                                       for m in table.rows) + " |",
              "|---:|" + "---:|" * len(table.rows)]
    for seed in seeds:
        cells = []
        for row in table.rows.values():
            where = np.nonzero(row.seeds == seed)[0]
            if not len(where):
                cells.append("failed")
                continue
            i = int(where[0])
            flags = []
            if row.min_clearance[i] <= 0:
                flags.append("collision")
            if row.tube_escapes[i]:
                flags.append(f"{row.tube_escapes[i]} escapes")
            if row.forced_checks[i]:
                flags.append(f"{row.forced_checks[i]} forced")
            if not row.goal_reached[i]:
                flags.append("goal not reached")
            cells.append(f"{row.checks[i]}, {100 * row.max_drift[i]:.1f}, "
                         f"{100 * row.min_clearance[i]:.1f}"
                         + (f" ({'; '.join(flags)})" if flags else ""))
        lines.append(f"| {seed} | " + " | ".join(cells) + " |")
    if failures:
        lines += ["", "## Flights that raised", ""]
        lines += [f"- {mode}, seed {seed}: {message}" for mode, seed, message in failures]
    return "\n".join(lines) + "\n"


def _range(values, digits: int = 1) -> str:
    values = np.asarray(values, dtype=float)
    return (f"{values.mean():.{digits}f} ± {values.std():.{digits}f} s "
            f"({values.min():.{digits}f}-{values.max():.{digits}f})")


def _replan_reading(row) -> str:
    """One sentence on the late replans of a mode (``replan_delays``)."""
    late = int(row.late_replans.sum())
    near = int(row.late_replans_near_goal.sum())
    share = f"{100 * near / late:.0f} %" if late else "none"
    return (f"{late / row.flights:.1f} replans per flight moved the arrival "
            f"more than {LATE_REPLAN_DELAY:g} s later, adding "
            f"{row.late_replan_delay.mean():.1f} s per flight; {share} of them were made "
            f"within {NEAR_GOAL_DISTANCE:g} m of the goal their plan passes next "
            f"({row.late_replan_delay_near_goal.mean():.1f} s per flight)")


def _input_noise_sentences(row, scenario) -> str:
    """Measured eta_u against U and the tube margins of one mode's flights."""
    bound = float(np.sqrt(np.linalg.eigvalsh(scenario.uncertainty.input)[-1]))
    over_scenario = row.input_noise_over_scenario_steps > 0
    enlarged = row.enlarged_input_plans > 0
    over_own = row.input_noise_over_steps > 0
    at_start = int(np.sum(row.worst_state_time_after_plan == 0.0))
    text = (f"the step mean of eta_u peaked at {np.median(row.input_noise_peak):.3f} m/s^2 "
            f"(median over flights; max {row.input_noise_peak.max():.3f}) against the "
            f"scenario's bound {bound:.3f} m/s^2. ")
    predicted = scenario.schedule.cascade_lag == "predicted"
    if predicted:
        text = ("with the predicted cascade lag added back (the tube's input is u - e_hat), "
                + text)
        text += (f"Each tube's U had radius up to {np.nanmax(row.largest_tube_input_radius):.3f} "
                 "m/s^2. ")
    if np.any(over_scenario):
        text += (f"{'Without the prediction (the whole lag, as the bounded reading counts it) its' if predicted else 'Its'} "
                 f"step mean left the scenario's U in {int(over_scenario.sum())} of "
                 f"{row.flights} "
                 f"flights (at most {100 * row.input_noise_over_scenario_steps.max():.1f} % of "
                 "a flight's steps). ")
    else:
        text += "Its step mean never left the scenario's U. "
    if np.any(enlarged) and not predicted:
        text += (f"{int(enlarged.sum())} of {row.flights} flights had plans whose certified "
                 f"lag exceeded the allowance (up to {row.largest_lag_bound.max():.3f} m/s^2), "
                 f"and their tubes used a larger U (radius up to "
                 f"{row.largest_input_radius.max():.3f} m/s^2). ")
    if np.any(over_own):
        text += (f"**It left the U of the tube in force in {int(over_own.sum())} of "
                 f"{row.flights} flights** "
                 f"(seeds {row.seeds_where(over_own)}): Lemma 1's premise failed there. ")
    else:
        text += ("Its step mean stayed inside the U of the tube in force in every step of "
                 "every flight: Lemma 1's premise held. ")
    text += (f"Worst rho of a true state in its reach set {row.worst_state_ratio.max():.3f} "
             f"(> 1 is outside), in {at_start} of {row.flights} flights at a tube's first "
             "sample, where the set is the measurement's E(y, N_x) and rho is the sensor "
             f"noise's draw; at least {LATE_SAMPLE_TIME:g} s into a tube the worst rho was "
             f"{row.worst_late_state_ratio.max():.3f}")
    return text


def _table1_notes(table: Table1) -> list[str]:
    scenario = table.scenario
    rows = {mode: row for mode, row in table.rows.items() if row.flights}
    rate = scenario.schedule.rate
    paper_time = PAPER_TABLE1["periodic"][0] / rate
    notes = ["## Why our numbers differ from the paper's", "",
             "The paper prints d, v_max, lambda_g, lambda_d and the obstacles, but no noise "
             "bounds, no controller gains, no horizon T, no drag and no trajectory timing. "
             "Ours are the scenario's (docs/scenarios.md) and the Diagram's "
             f"(docs/design.md): {_scenario_values(scenario)}. With other noise bounds every "
             "drift and check count changes; the noise was not tuned to approach the "
             "paper's numbers.", ""]
    planned = [row for row in rows.values() if np.any(np.isfinite(row.first_arrival))]
    if planned:
        first = np.concatenate([row.first_arrival for row in planned])
        first = first[np.isfinite(first)]
        text = (f"- Mission time. The paper's {PAPER_TABLE1['periodic'][0]} periodic checks at "
                f"{rate:g} Hz mean about {paper_time:.1f} s of flight; it gives no trajectory "
                f"timing. Our plan from hover arrives at the final goal at "
                f"{first.mean():.2f} s (v_max, a minimum-acceleration time scaling, rest-to-rest "
                "ends and the jerk limit above)")
        if "periodic" in rows:
            row = rows["periodic"]
            text += (f". The closed loop flies that plan with the PD law acting on every "
                     f"measurement and ends when a measurement is within lambda_g of the final "
                     f"goal, at {_range(row.mission_time, 2)}, so it makes "
                     f"{row.checks.mean():.0f} checks instead of {PAPER_TABLE1['periodic'][0]}")
        text += "."
        checked = [mode for mode in ("safety", "safety-liveness") if mode in rows]
        if checked:
            text += (" The self-triggered missions take longer: "
                     + "; ".join(f"{mode} {_range(rows[mode].mission_time)}" for mode in checked)
                     + ". Each of their replans starts from a measured state that drifted "
                     "during the open-loop stretch and must take the deviation up with "
                     "bounded jerk; close to a goal (a corner, or the final goal), which the "
                     f"plan must pass within lambda_g = {scenario.mission.goal_tolerance:g} m, "
                     "it turns slowly or "
                     "overshoots and comes back, and the arrival moves later (docs/planning.md, "
                     "'Known cost'). The scheduler walks the planner's fallback ladder "
                     "(planning.FALLBACK_LADDER: the continued and the fresh plan, and a "
                     "catch-up plan at twice the jerk limit when those arrive late) and flies "
                     "the earliest arrival, which bounds this but does not remove it. "
                     "Measured: " + "; ".join(f"{mode}: {_replan_reading(rows[mode])}"
                                                for mode in checked)
                     + ".")
        notes.append(text)
    if "safety" in rows and "safety-liveness" in rows:
        safety, liveness = rows["safety"], rows["safety-liveness"]
        ours = [row.checks.mean() / row.mission_time.mean() for row in (safety, liveness)]
        theirs = [PAPER_TABLE1[mode][0] / paper_time for mode in ("safety", "safety-liveness")]
        notes.append(
            f"- Checks. Ours: safety {safety.checks.mean():.1f}, safety-liveness "
            f"{liveness.checks.mean():.1f}, against the paper's {PAPER_TABLE1['safety'][0]} and "
            f"{PAPER_TABLE1['safety-liveness'][0]}. Per second of mission that is "
            f"{ours[0]:.2f} and {ours[1]:.2f} checks/s; the paper's, if its self-triggered "
            f"missions took as long as its periodic one ({paper_time:.1f} s), "
            f"{theirs[0]:.2f} and {theirs[1]:.2f} checks/s. "
            + ("Most of our extra checks come with the longer missions."
               if ours[0] > theirs[0] or ours[1] > theirs[1] else
               "Both rates are below the paper's: the tubes grow with the injected noise "
               "and the prediction's margin only, because the cascade's lag is predicted "
               "and corrected rather than bounded (analysis/results/ablation.md)."))
    if "periodic" in rows:
        row = rows["periodic"]
        notes.append(
            f"- Closed loop: checks are the mission time times {rate:g} Hz, and its drift "
            f"(ours {100 * row.max_drift.mean():.2f} cm, the paper's "
            f"{PAPER_TABLE1['periodic'][1]:.2f} cm) is the PD loop's tracking error at "
            f"{rate:g} Hz under noise whose bounds the paper does not print.")
    if "open-loop" in rows:
        row = rows["open-loop"]
        notes.append(
            f"- No checking: the drift is the integral of the unknown wind and of eta_u "
            f"(the injected noise; the cascade's lag is corrected only by checks) over the whole "
            f"{row.mission_time.mean():.1f} s "
            f"plan, so it scales with the noise bounds the paper does not print "
            f"(ours {100 * row.max_drift.mean():.1f} cm, the paper's "
            f"{PAPER_TABLE1['open-loop'][1]:.2f} cm). The paper's point vehicle 'collides' with "
            "point obstacles; we count a collision when the vehicle's "
            f"{scenario.vehicle.radius:g} m disc touches an obstacle, which {row.collisions} of "
            f"{row.flights} open-loop flights did.")
    if "safety" in rows:
        row = rows["safety"]
        over = row.liveness_violation_time > 0
        notes.append(
            f"- Safety: t_(s+1) = min(t_c, T) bounds only the collision risk, so between "
            f"checks the vehicle drifts as in open loop for up to T = "
            f"{scenario.schedule.horizon:g} s. Its drift is set by T and the noise "
            f"(ours {100 * row.max_drift.mean():.1f} cm vs the paper's "
            f"{PAPER_TABLE1['safety'][1]:.2f} cm): a shorter horizon or smaller noise gives "
            f"less. It does not promise liveness: {int(over.sum())} of {row.flights} flights "
            f"spent time beyond lambda_d ({row.liveness_violation_time.sum():.2f} s in all). "
            "Its mission time includes the check that confirms the final goal "
            "(Algorithm 1, line 6).")
    if "safety-liveness" in rows:
        row = rows["safety-liveness"]
        worst = float(row.max_drift.max())
        kept = worst <= scenario.schedule.deviation
        notes.append(
            f"- Safety and liveness: eq. 6 checks before the worst case of the tube leaves "
            f"lambda_d = {scenario.schedule.deviation:g} m, so the actual drift "
            + (f"stays below lambda_d (worst {100 * worst:.1f} cm)" if kept else
               f"should stay below lambda_d but reached {100 * worst:.1f} cm")
            + "; the number of checks is set by how fast the tube grows, i.e. by the "
            "noise bounds and T, and by the mission's length.")
    for mode, row in rows.items():
        if np.any(row.tube_samples_checked > 0):
            notes.append(f"- Realized input noise, {mode}: "
                         f"{_input_noise_sentences(row, scenario)}. See "
                         "analysis/results/montecarlo.md.")
    tubed = {mode: row for mode, row in rows.items() if np.any(row.tube_samples_checked > 0)}
    escapes = {mode: row.seeds_where(row.tube_escapes > 0) for mode, row in tubed.items()}
    if any(escapes.values()):
        notes.append(
            "- **Tube escapes (Lemma 1 violated at the samples):** "
            + "; ".join(f"{mode}: seeds {seeds}" for mode, seeds in escapes.items() if seeds)
            + ". A true state left the reach set that the schedule relied on; the "
            "realized eta_u above shows whether its premise (eta_u in E(0, U)) failed.")
    elif tubed:
        notes.append(
            "- Tube escapes: none. "
            + "; ".join(f"{mode}: 0 of {int(row.tube_samples_checked.sum())} samples"
                        for mode, row in tubed.items())
            + " inside the certified intervals lay outside their reach set.")
    collided = {mode: row.seeds_where(row.min_clearance <= 0) for mode, row in rows.items()
                if mode != "open-loop"}
    if any(collided.values()):
        notes.append("- **Collisions in a checked mode:** "
                     + "; ".join(f"{mode}: seeds {seeds}"
                                 for mode, seeds in collided.items() if seeds) + ".")
    return notes


# --- Monte Carlo ----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MonteCarlo:
    """Monte Carlo flights of the self-triggered modes.

    Attributes:
        scenario: the base scenario (each run flies it with its
            ``experiments.random_wind_overrides``).
        seeds: the run seeds.
        winds: (runs, 3) per run [d'_x, d'_y, gust radius] in m/s.
        rows: mode -> ``ModeStatistics``.
        wall_time, workers: as in ``Table1``.
    """

    scenario: Scenario
    seeds: tuple
    winds: np.ndarray
    rows: dict
    wall_time: float
    workers: int


def monte_carlo(runs: int = 200, *, scenario="square", modes=SELF_TRIGGERED_MODES,
                first_seed: int = MONTE_CARLO_FIRST_SEED, workers: int | None = None,
                executor: str | None = None, scheduler: str | None = None,
                overrides: dict | None = None, progress=None) -> MonteCarlo:
    """Flies ``runs`` random-wind, fresh-noise missions in each of ``modes``
    (``experiments.monte_carlo_jobs``; ``overrides`` apply first).

    Run ``i`` uses seed ``first_seed + i`` for both its wind and the mission's
    gust, actuator and sensor noise; the modes fly the same wind with the same seed.
    """
    scenario = _as_scenario(scenario)
    jobs = monte_carlo_jobs(scenario, modes, runs, first_seed=first_seed,
                            overrides=overrides)
    seeds = tuple(range(int(first_seed), int(first_seed) + int(runs)))
    first = {job.seed: job.overrides for job in jobs}
    winds = np.array([[*first[seed]["uncertainty.wind"],
                       math.sqrt(float(first[seed]["uncertainty.gust"][0][0]))]
                      for seed in seeds])
    started = wall_clock.perf_counter()
    summaries = fly(jobs, executor=executor or _executor(workers), workers=workers,
                    scheduler=scheduler, progress=progress)
    wall_time = wall_clock.perf_counter() - started
    rows = {mode: ModeStatistics.from_summaries(mode, summaries) for mode in modes}
    return MonteCarlo(scenario, seeds, winds, rows, wall_time,
                      default_workers() if workers is None else workers)


def _wind_radius(uncertainty) -> float:
    return math.sqrt(float(uncertainty.wind_bound_shape()[0, 0]))


def _distribution(values, scale: float = 1.0, digits: int = 1) -> str:
    if len(values) == 0:
        return "n/a"
    values = np.asarray(values, dtype=float) * scale
    quantiles = np.percentile(values, [0, 50, 95, 100])
    return (f"{values.mean():.{digits}f} ± {values.std():.{digits}f}; min "
            f"{quantiles[0]:.{digits}f}, median {quantiles[1]:.{digits}f}, 95 % "
            f"{quantiles[2]:.{digits}f}, max {quantiles[3]:.{digits}f}")


def _input_noise_reading(rows, scenario) -> list[str]:
    """Measured paragraphs on eta_u against U, the tube margins and the replans."""
    bound = float(np.sqrt(np.linalg.eigvalsh(scenario.uncertainty.input)[-1]))
    from drake_reach.settings import input_budget

    lag_allowance, injected = input_budget(scenario)
    flown = {mode: row for mode, row in rows.items() if row.flights}
    if scenario.schedule.cascade_lag == "predicted":
        assumption = ("The tube assumes v' = u - e_hat + eta_u + k d, where e_hat is the PID "
                      "cascade's predicted lag behind the commands (attitude_lag, "
                      "docs/vehicle.md) and eta_u in E(0, U) covers the "
                      f"{injected:.3f} m/s^2 of injected actuator noise plus 25% of the plan's "
                      "lag bound (a U per plan; the scenario's U, radius "
                      f"{bound:.3f} m/s^2, is the budget). The realized step mean of eta_u "
                      "((v(t_k + dt) - v(t_k)) / dt - u_k - k d + mean(e_hat), from the log) "
                      "is compared with the U of the tube in force, and without e_hat with "
                      "the scenario's U:")
    else:
        assumption = ("The tube assumes v' = u + eta_u + k d with eta_u in E(0, U), |eta_u| "
                      f"<= {bound:.3f} m/s^2 here: {lag_allowance:.3f} m/s^2 allowed for the "
                      "PID cascade's lag behind the commands, certified per plan by "
                      f"attitude_lag.lag_error_bound (docs/vehicle.md), and {injected:.3f} m/s^2 of "
                      "injected actuator noise. A plan whose certified lag exceeds the "
                      "allowance gets a tube with a larger U. The realized step mean of eta_u "
                      "((v(t_k + dt) - v(t_k)) / dt - u_k - k d, from the log) is compared with "
                      "the scenario's U and with the U of the tube in force:")
    lines = ["## Realized input noise against the tube's bound", "", assumption, ""]
    for mode, row in flown.items():
        lines.append(f"- {mode}: {_input_noise_sentences(row, scenario)}.")
    premise_failed = any(np.any(row.input_noise_over_steps > 0) for row in flown.values())
    escaped = any(np.any(row.tube_escapes > 0) for row in flown.values())
    lines.append("")
    if premise_failed:
        lines.append(
            "Where eta_u leaves the U of its tube, Lemma 1's premise fails: the tube bounds "
            "the flight only for inputs within their bound.")
    elif escaped:
        lines.append(
            "**eta_u stayed inside the U of its tube, yet states escaped**: this would be "
            "a fault in the tube, not in its premise; see the flights below.")
    else:
        lines.append(
            "The step mean of eta_u (the log resolves it no finer) stayed inside the U of "
            "its tube at every step, and every "
            "true state at the tubes' samples stayed inside its reach set: Lemma 1's premise "
            "and its conclusion held in every flight. The worst rho near 1 comes from the "
            "first samples of a tube, where the set is the measurement's sensor-noise ball; "
            "later in a tube the true state stays well inside (the tube covers the worst "
            "case of eta_u and the wind, which the flights' noise does not reach).")
    lines += ["", "## Mission time and replans", "",
              "A replan starts from a state that drifted during the open-loop stretch and "
              "must take the deviation up with bounded jerk; close to a goal (a corner, or the "
              f"final goal), which it must pass within lambda_g = "
              f"{scenario.mission.goal_tolerance:g} m, it turns slowly or "
              "overshoots and comes back, and its arrival at the final goal moves later "
              "(docs/planning.md, 'Known cost'). The scheduler walks the planner's fallback "
              "ladder (planning.FALLBACK_LADDER: the continued and the fresh plan, and a "
              "catch-up plan at twice the jerk limit when those arrive late) and flies the "
              "earliest arrival.", ""]
    for mode, row in flown.items():
        first = row.first_arrival[np.isfinite(row.first_arrival)]
        lines.append(
            f"- {mode}: mission time {_range(row.mission_time)} against the first plan's "
            f"arrival {first.mean():.2f} s; {_replan_reading(row)}.")
    lines.append("")
    return lines


def monte_carlo_markdown(result: MonteCarlo, *, command: str | None = None,
                         histogram: str | None = None) -> str:
    """The Monte Carlo report: Lemma 1's counts (expected 0 of N) and the
    distributions of checks and drift."""
    scenario = result.scenario
    runs = len(result.seeds)
    radius = _wind_radius(scenario.uncertainty)
    magnitudes = np.linalg.norm(result.winds[:, :2], axis=1)
    lines = [f"# Monte Carlo evidence for Lemma 1 on `{scenario.name}`", ""]
    if command:
        lines += [f"Regenerate: `{command}`", ""]
    lines += [
        f"{runs} run{'s' if runs != 1 else ''} (seeds {result.seeds[0]}-{result.seeds[-1]}) "
        "per mode, "
        f"{sum(r.flights for r in result.rows.values())} flights in "
        f"{result.wall_time:.0f} s wall time on {result.workers} process(es).", "",
        "What each run randomizes, and nothing else:", "",
        f"- the mean wind d': uniform in the disc of radius r = |d| + sqrt(lambda_max(gust)) "
        f"= {radius:.5f} m/s of `{scenario.name}` (direction uniform; drawn |d'| from "
        f"{magnitudes.min():.5f} to {magnitudes.max():.5f} m/s);",
        "- the gust bound: E(d', (r - |d'|)^2 I), so that the wind ball the tube assumes "
        f"(radius |d'| + (r - |d'|) = r) is exactly `{scenario.name}`'s declared one and "
        "every wind the source can blow lies in it;",
        "- the gusts (low-pass-filtered samples uniform in the gust bound, time constant "
        "0.5 s), the actuator noise and the sensor noise: fresh seeded streams per run.", "",
        "The tube, the planner and the schedule are those of the scenario, unchanged. "
        "Lemma 1 promises no collision and, with liveness, no deviation beyond lambda_d "
        "until the next check; the tube escapes test the tube itself at its samples.", "",
        "| mode | flights | collisions | liveness violations | tube escapes: samples "
        "(flights) | of which position left R_p | worst rho | forced checks | goal reached "
        "| uncertified s (worst) | assumption violations |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for mode, row in result.rows.items():
        live = (f"{int(np.sum(row.liveness_violation_time > 0))} of {row.flights}"
                if mode == "safety-liveness" else
                f"({int(np.sum(row.liveness_violation_time > 0))} of {row.flights}; "
                "not promised)")
        lines.append(
            f"| {mode} | {row.flights} | {row.collisions} of {row.flights} | {live} "
            f"| {int(row.tube_escapes.sum())} of {int(row.tube_samples_checked.sum())} "
            f"({int(np.sum(row.tube_escapes > 0))} of {row.flights}) "
            f"| {int(row.position_escapes.sum())} ({int(np.sum(row.position_escapes > 0))} of "
            f"{row.flights}) | {row.worst_state_ratio.max():.3f} "
            f"| {int(row.forced_checks.sum())} ({int(np.sum(row.forced_checks > 0))} of "
            f"{row.flights}) | {int(row.goal_reached.sum())} of {row.flights} "
            f"| {float(np.max(row.uncertified_time, initial=0.0)):.3f} "
            f"| {int(np.sum(row.assumption_violations))} |")
    lines += [
        "", "*rho* is the normalized radius sqrt((x - c)^T Q^+ (x - c)) of the true state x in "
        "its reach set E(c, Q) at the tube's samples inside the certified interval "
        "[t_(s+1), next check]; rho <= 1 is inside, and Lemma 1 needs it. A liveness "
        "violation is a flight with any time at |p - p_tau| > lambda_d = "
        f"{scenario.schedule.deviation:g} m (safety mode does not promise liveness).", "",
        "## Distributions", "",
        "Mean ± std; min, median, 95th percentile and max over the runs. Checks count the "
        "initial one.", "",
        "| mode | checks | mission time (s) | max drift (cm) | min clearance (cm) | worst rho "
        f"| worst rho >= {LATE_SAMPLE_TIME:g} s into a tube | realized eta_u peak (m/s^2) "
        "| command peak (m/s^2) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for mode, row in result.rows.items():
        lines.append(
            f"| {mode} | {_distribution(row.checks)} | {_distribution(row.mission_time)} "
            f"| {_distribution(row.max_drift, 100.0)} "
            f"| {_distribution(row.min_clearance, 100.0)} "
            f"| {_distribution(row.worst_state_ratio, digits=3)} "
            f"| {_distribution(row.worst_late_state_ratio, digits=3)} "
            f"| {_distribution(row.input_noise_peak, digits=3)} "
            f"| {_distribution(row.command_peak, digits=2)} |")
    lines.append("")
    if histogram:
        lines += [f"![checks, drift, clearance and rho]({histogram})", ""]
    lines += _input_noise_reading(result.rows, scenario)
    findings = []
    for mode, row in result.rows.items():
        for label, mask in (("collisions", row.min_clearance <= 0),
                            ("forced checks", row.forced_checks > 0),
                            ("goal not reached", ~row.goal_reached),
                            ("eta_u outside the U of its tube",
                             row.input_noise_over_steps > 0)):
            seeds = row.seeds_where(mask)
            if seeds:
                findings.append(f"- {mode}, {label}: seeds {seeds}")
        if mode == "safety-liveness":
            seeds = row.seeds_where(row.liveness_violation_time > 0)
            if seeds:
                findings.append(f"- {mode}, liveness violations: seeds {seeds}")
        for i in np.nonzero(row.tube_escapes > 0)[0]:
            findings.append(
                f"- {mode}, seed {row.seeds[i]}: {row.tube_escapes[i]} tube escapes "
                f"({row.position_escapes[i]} in position), worst rho "
                f"{row.worst_state_ratio[i]:.3f} at {row.worst_state_time_after_plan[i]:.3f} s "
                f"into the tube of the check at t = {row.worst_state_check_time[i]:.2f} s; "
                f"realized eta_u peak {row.input_noise_peak[i]:.3f} m/s^2, command peak "
                f"{row.command_peak[i]:.2f} m/s^2")
        for seed, message in row.failures:
            findings.append(f"- {mode}, seed {seed} raised: {message}")
    lines += ["## Flights that broke a promise or failed", ""]
    lines += findings or ["None."]
    return "\n".join(lines) + "\n"
