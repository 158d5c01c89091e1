"""One flown mission and its numbers: ``MissionResult``.

``drake_reach.evaluation.evaluate_flight`` makes it from a flight's logged arrays
and check records; ``mission.evaluate_mission`` reads those off a simulated
Diagram. Its ``summary()`` is the JSON of ``drake-reach simulate --json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drake_reach.scenario import Scenario


#: The keys of every ``MissionResult.summary()`` (``drake-reach simulate --json``), in order.
SUMMARY_KEYS = (
    "scenario", "mode", "seed", "checks", "check_times_s", "max_drift_m", "min_clearance_m",
    "collided", "liveness_violations", "tube_escapes", "forced_checks", "goal_reached",
    "mission_time_s", "compute_time_s", "tube_samples_checked", "saturated_samples",
    "real_time_factor", "wall_time_s", "liveness_violation_time_s", "check_reasons",
    "next_check_reasons", "check_collision_times_s", "check_deviation_times_s",
    "next_check_times_s", "outcome", "outcome_reason", "uncertified_time_s",
    "assumption_violations", "failed_checks", "input_bound_violations",
    "clearance_resolution_m")
#: Keys written when they apply (a scenario with moving obstacles).
CONDITIONAL_SUMMARY_KEYS = ("obstacle_set_escapes", "obstacle_bound_violations",
                            "input_violations", "velocity_violations")


@dataclass(frozen=True, eq=False)
class MissionResult:
    """One flown mission: the log, the checks and the numbers of Table I.

    Attributes:
        scenario: the ``Scenario`` flown.
        mode, seed: as given to ``simulate``.
        records: the scheduler's ``CheckRecord``s, in order (the last one ended the
            mission when ``goal_reached``).
        times: (T,) logged times (every integrator step; about one per
            controller tick). The audits below evaluate the flight at more
            points (``evaluation.evaluation_points``).
        states: (T, 12) the quadrotor's true q.
        planned_positions: (T, 2) p_tau(t) of the plan in force.
        commands: (T, 2) the acceleration command (player + actuator noise).
        player_times, player_commands: the player's output u(t), logged at every
            step (a logger at t records the value before that instant's events).
        checks: the number of state checks, the initial one included (open loop: 1).
        check_times, check_positions: when and where (measured) they were made;
            the times are the ones the checks were scheduled for, on the
            controller grid where they are on it (not the instants the witness
            fired, up to 1.5 us earlier).
        max_drift: max_t |p(t) - p_tau(t)| in m.
        min_clearance: min over t and obstacles of |p - p_o| - radius - vehicle
            radius, in m (inf without obstacles): static obstacles where they
            are, moving ones along their true paths; a lower bound over the
            whole path, evaluated at ``evaluation_points`` with the chord bound
            between them (``drake_reach.evaluation_points``).
        clearance_resolution: the true minimum clearance lies in
            [min_clearance, min_clearance + clearance_resolution] (m).
        collided: min_clearance <= 0: the one collision decision, which the
            outcome's "hit an obstacle" note also reads.
        liveness_violation_time: seconds spent with |p - p_tau| > lambda_d.
        tube_escapes: true states inside a certified interval [t_{s+1},
            next_time] outside their tube's set: at the tube's samples (the
            ticks) the state against the reach set, between them (the
            evaluation points) the position against the between-sample set.
        tube_samples_checked: how many such points were compared.
        forced_checks: checks at which Lemma 1 could not be kept up to the next one.
        goal_reached: the mission ended with a measurement within lambda_g of the
            final goal (open loop: the true final position is within lambda_g).
        mission_time: the simulated time at the end, s.
        compute_time: total wall time of the checks (replan + tube + decision), s.
        wall_time: wall time of ``Simulator.AdvanceTo``, s.
        saturated_samples: logged samples with a rotor at its limit.
        check_reasons: per check, why it was made: "start" for the first, then
            why the check before it scheduled it then (its ``next_check_reasons``).
        next_check_reasons: per check, why the next check is when it is: a name of
            ``drake_reach.records.REASON_NAMES`` ("collision", "deviation",
            "horizon", "goal", "forced", "rate", "deadline", "monitor",
            "aborted", "end", "none").
        check_collision_times, check_deviation_times: (checks,) per check, t_c
            (eq. 4) and t_d (eq. 5) of its tube as absolute times; inf when the
            tube has none, NaN when the check made no tube.
        next_check_times: (checks,) per check, when it scheduled the next one
            (inf: none).
        liveness_violations: the number of excursions beyond lambda_d (maximal
            runs of evaluation points with |p - p_tau| > lambda_d).
        outcome: ``"goal"`` (the final goal was confirmed), ``"aborted"`` (the
            scheduler ended the mission: no certifiable plan, no feasible
            trajectory, no progress, a measured collision, or assumptions that
            kept failing) or ``"time_limit"`` (the simulation ran out of time; in
            open loop, the plan ended away from the goal).
        outcome_reason: one sentence saying why.
        uncertified_time: seconds of flight covered by no certified interval
            [t_{s+1}, certified end] of any tube (None in the modes without
            tubes: open loop and the closed loop).
        assumption_violations: checks whose measurement E(y, N_x) missed the
            reach set the tube in force predicted (the wind or eta_u left its
            bound); the scheduler enlarged the bounds after each.
        failed_checks: checks that could not keep Lemma 1 up to the next one
            (``CheckRecord.failure``).
        input_bound_violations: controller steps in certified time whose
            realized eta_u (read off the log) left the U of the tube in force
            (``input_bound_violations``); None when the wind was not logged.
        obstacle_times, obstacle_positions: (T_o,) and (T_o, m, 2), the true
            positions of the moving obstacles as logged (None without them).
            With them ``min_clearance`` and ``collided`` count the moving
            obstacles at their true positions.
        obstacle_set_escapes: logged instants in certified time at which a
            moving obstacle was outside the set the check's ``ObstacleForecast``
            predicted for it (``obstacle_set_escapes``); None without moving
            obstacles.
        obstacle_samples_checked: how many (instant, obstacle) pairs were compared.
        obstacle_bound_violations: checks at which the obstacle-side assumption
            monitor found a moving obstacle's measurement outside the set the
            check before forecast for it (``CheckRecord.obstacle_violations``:
            it broke its velocity bound, seen in flight; ``obstacle_set_escapes``
            is the same assumption checked afterwards against the true track);
            the scheduler enlarged that obstacle's bound after each. None without
            moving obstacles.
        input_violations: with a velocity channel (``uncertainty.velocity_sensor``),
            the ticks at which the per-tick monitor found, in flight, a window whose
            realized input error left the U of the tube in force
            (``CheckRecord.input_violations``: ``input_bound_violations`` seen in
            flight, from the measured velocities); None without one.
        velocity_violations: likewise, the ticks whose velocity measurement
            contradicted the velocity set of the tube in force; None without one.
    """

    scenario: Scenario
    mode: str
    seed: int
    records: tuple
    times: np.ndarray
    states: np.ndarray
    planned_positions: np.ndarray
    commands: np.ndarray
    player_times: np.ndarray
    player_commands: np.ndarray
    checks: int
    check_times: np.ndarray
    check_positions: np.ndarray
    max_drift: float
    min_clearance: float
    collided: bool
    liveness_violation_time: float
    tube_escapes: int
    tube_samples_checked: int
    forced_checks: int
    goal_reached: bool
    mission_time: float
    compute_time: float
    wall_time: float
    saturated_samples: int
    check_reasons: tuple = ()
    next_check_reasons: tuple = ()
    check_collision_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    check_deviation_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    next_check_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    liveness_violations: int = 0
    outcome: str = "time_limit"
    outcome_reason: str = ""
    uncertified_time: float | None = None
    assumption_violations: int = 0
    failed_checks: int = 0
    input_bound_violations: int | None = None
    obstacle_times: np.ndarray | None = None
    obstacle_positions: np.ndarray | None = None
    obstacle_set_escapes: int | None = None
    obstacle_bound_violations: int | None = None
    obstacle_samples_checked: int = 0
    clearance_resolution: float = 0.0
    input_violations: int | None = None
    velocity_violations: int | None = None

    @property
    def tubes(self) -> list:
        """The reach tubes computed, one per check that made one."""
        return [r.tube for r in self.records if r.tube is not None]

    @property
    def real_time_factor(self) -> float:
        return self.mission_time / self.wall_time if self.wall_time > 0 else math.inf

    def summary(self) -> dict:
        """The JSON summary of ``drake-reach simulate --json``: ``SUMMARY_KEYS``,
        then those of ``CONDITIONAL_SUMMARY_KEYS`` that apply (not None)."""
        values = {
            "scenario": self.scenario.name, "mode": self.mode, "seed": self.seed,
            "checks": self.checks, "check_times_s": _seconds(self.check_times),
            "max_drift_m": self.max_drift, "min_clearance_m": self.min_clearance,
            "collided": self.collided, "liveness_violations": self.liveness_violations,
            "tube_escapes": self.tube_escapes, "forced_checks": self.forced_checks,
            "goal_reached": self.goal_reached, "mission_time_s": self.mission_time,
            "compute_time_s": self.compute_time,
            "tube_samples_checked": self.tube_samples_checked,
            "saturated_samples": self.saturated_samples,
            "real_time_factor": self.real_time_factor, "wall_time_s": self.wall_time,
            "liveness_violation_time_s": self.liveness_violation_time,
            "check_reasons": list(self.check_reasons),
            "next_check_reasons": list(self.next_check_reasons),
            "check_collision_times_s": _seconds(self.check_collision_times),
            "check_deviation_times_s": _seconds(self.check_deviation_times),
            "next_check_times_s": _seconds(self.next_check_times),
            "outcome": self.outcome, "outcome_reason": self.outcome_reason,
            "uncertified_time_s": self.uncertified_time,
            "assumption_violations": self.assumption_violations,
            "failed_checks": self.failed_checks,
            "input_bound_violations": self.input_bound_violations,
            "clearance_resolution_m": self.clearance_resolution,
            "obstacle_set_escapes": self.obstacle_set_escapes,
            "obstacle_bound_violations": self.obstacle_bound_violations,
            "input_violations": self.input_violations,
            "velocity_violations": self.velocity_violations,
        }
        return {key: values[key] for key in SUMMARY_KEYS} | {
            key: values[key] for key in CONDITIONAL_SUMMARY_KEYS if values[key] is not None}

    def plot(self, path) -> None:
        """Draws path, plan, obstacles, check marks and tubes to ``path``."""
        from drake_reach.plotting import plot_mission

        plot_mission(self, path)


def _seconds(times) -> list:
    """Times for the JSON summary: to the nanosecond, so that grid times k * dt
    read as written (3.3, not 3.3000000000000003)."""
    return [round(float(t), 9) if math.isfinite(t) else float(t) for t in times]
