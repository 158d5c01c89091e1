"""The self-triggered scheduler: Algorithm 1 of the paper as a Drake LeafSystem.

The algorithm is the scheduling core (``drake_reach.policy``); this block is its
plumbing: ports, the core's state in the Context, and the events that fire the
checks at the times the core computed.
"""

from __future__ import annotations

import math

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from drake_reach.policy import Policy
from drake_reach.records import (REASON_ABORTED, REASON_CODES, REASON_COLLISION,  # noqa: F401
                                 REASON_DEADLINE, REASON_DEVIATION, REASON_END,
                                 REASON_FORCED, REASON_GOAL, REASON_HORIZON, REASON_NAMES,
                                 REASON_NONE, REASON_RATE, SCHEDULE_CHECKS,
                                 SCHEDULE_COLLISION_TIME, SCHEDULE_DEVIATION_TIME,
                                 SCHEDULE_FORCED, SCHEDULE_NEXT_CHECK, SCHEDULE_REASON,
                                 SCHEDULE_SIZE, CheckRecord)
from drake_reach.settings import MODES  # noqa: F401


class SelfTriggeredScheduler(LeafSystem):
    """Algorithm 1: self-triggered scheduling and trajectory replanning.

    .. pydrake_system::

        name: SelfTriggeredScheduler
        input_ports:
        - measurement
        - obstacle_measurement (only with moving obstacles)
        - velocity_measurement (only with a velocity channel)
        output_ports:
        - plan
        - schedule
        - records

    At every check it hands ``measurement`` (y, 4) and, with moving obstacles,
    ``obstacle_measurement`` (their measured positions, 2m) to its policy
    (``policy.advance``: replan, reach tube, eq. 6) and offers the result to the
    player through ``plan``, a tuple of ``InputSegment``s (the one in force and
    the new one, which starts at t_{s+1}). The policy's ``PolicyState`` is this
    system's abstract state; nothing else is kept.

    With a velocity channel (``policy.observes_velocity``: two-rate sensing or
    the per-tick monitor, ``drake_reach.two_rate``) ``velocity_measurement`` (2)
    is the velocity sensor's held sample. Every tick k dt (k >= 1) hands the
    sample of tick k - 1 to ``policy.observe`` first (a simultaneous update reads
    the sensor's value from before this tick), then makes the check if one is
    due now; a contradiction at tick k - 1 can so be checked at tick k.

    Events. The first check is an initialization event at t = 0. The later ones
    fire from periodic unrestricted updates on the grids the policy's measurement
    times lie on (``policy.event_grids()``: the controller grid ``k dt``, plus
    ``phase + k dt`` for a fixed t_r that is not whole steps; the closed-loop
    baseline's ``k / rate``); each acts only at the tick that equals the next
    measurement time and otherwise does nothing. A check is therefore exactly at
    its computed time, whatever the integrator's steps or other blocks do. When a
    check and the player's tick fall at the same instant, Drake handles this
    unrestricted update before the player's discrete update, so a plan starting
    then is played from that tick. After the mission ends (goal or abort) the
    simulation is asked to terminate.

    ``schedule`` is the schedule as a vector (layout ``SCHEDULE_*``): [next check
    time, t_c, t_d, reason code, checks so far, forced so far], held in discrete
    state that every check rewrites, so ``LogVectorOutput`` records it over time
    (a logger at t shows the value before that instant's check). ``records`` is
    the tuple of ``CheckRecord``s so far, for systems that draw or monitor the
    checks (``meshcat_view.add_meshcat``).

    Args:
        policy: the ``Policy`` whose checks this block makes
            (``drake_reach.make_policy(settings)``).
    """

    def __init__(self, *, policy: Policy):
        super().__init__()
        if not isinstance(policy, Policy):
            raise ValueError(f"policy must be a drake_reach Policy, got {policy!r}")
        self._policy = policy
        self._measurement = self.DeclareVectorInputPort("measurement", 4)
        self._obstacle_measurement = None
        if policy.moving_obstacle_count:
            self._obstacle_measurement = self.DeclareVectorInputPort(
                "obstacle_measurement", 2 * policy.moving_obstacle_count)
        self._velocity_measurement = None
        if policy.observes_velocity:
            self._velocity_measurement = self.DeclareVectorInputPort("velocity_measurement", 2)
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(policy.initial_state()))
        self.DeclareAbstractOutputPort(
            "plan", lambda: AbstractValue.Make(()), self._calc_plan,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})
        # Before the first check: the initial check is due at t = 0.
        self._schedule_index = self.DeclareDiscreteState(BasicVector(
            [0.0, math.nan, math.nan, REASON_NONE, 0.0, 0.0]))
        self.DeclareStateOutputPort("schedule", self._schedule_index)
        self.DeclareAbstractOutputPort(
            "records", lambda: AbstractValue.Make(()),
            lambda context, output: output.set_value(self.records(context)),
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})
        self.DeclareInitializationUnrestrictedUpdateEvent(self._on_check)
        for period, offset in policy.event_grids():
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._on_tick)

    @property
    def policy(self) -> Policy:
        return self._policy

    @property
    def settings(self):
        """The policy's ``settings.PolicySettings``."""
        return self._policy.settings

    def policy_state(self, context):
        """The ``PolicyState`` in this system's ``context``."""
        return context.get_abstract_state(self._state_index).get_value()

    def records(self, context) -> tuple:
        """The ``CheckRecord``s so far, from this system's context."""
        return self.policy_state(context).records

    def outcome(self, context) -> tuple[str | None, str | None]:
        """(outcome, reason) once the mission is over: ``"goal"`` or ``"aborted"``
        with one sentence saying why; (None, None) while it goes on."""
        state = self.policy_state(context)
        return state.outcome, state.outcome_reason

    def check_schedule(self, context) -> np.ndarray:
        """One row per check so far: [check time, then the ``schedule`` vector
        that check wrote] (columns 1.. in the ``SCHEDULE_*`` layout, shifted by one)."""
        rows = self.policy_state(context).rows
        return np.array(rows, dtype=float).reshape(-1, 1 + SCHEDULE_SIZE)

    def check_times(self, context) -> np.ndarray:
        """The times of the checks so far (see ``check_schedule``)."""
        return self.check_schedule(context)[:, 0]

    def DoGetGraphvizFragment(self, params):
        # The mode and how checks are triggered: otherwise every mode draws alike.
        mode = self.settings.mode
        grids = ", ".join(f"{1.0 / period:g} Hz" + (f" + {offset:g} s" if offset else "")
                          for period, offset in self._policy.event_grids())
        trigger = f"checks on ticks at {grids}" if grids else "one check, at t = 0"
        params.header_lines = list(params.header_lines) + [f"mode={mode}", trigger]
        return super().DoGetGraphvizFragment(params)

    def _calc_plan(self, context, output):
        output.set_value(self.policy_state(context).segments)

    def _on_tick(self, context, state):
        current = self.policy_state(context)
        if current.done:
            return EventStatus.DidNothing()
        observed = self._observed(context, current)
        if observed.next_measurement_time == context.get_time():
            return self._on_check(context, state, observed)
        if observed is current:
            return EventStatus.DidNothing()
        self._store(state, current, observed)
        return EventStatus.Succeeded()

    def _observed(self, context, current):
        # The velocity sample of the tick before this one, if there is a channel.
        if self._velocity_measurement is None:
            return current
        grid = self._policy.grid
        tick = grid.tick_of(context.get_time())
        if tick is None or tick < 1:
            return current
        return self._policy.observe(current, grid.time(tick - 1),
                                    self._velocity_measurement.Eval(context))

    def _store(self, state, old, new):
        state.get_mutable_abstract_state(self._state_index).set_value(new)
        if new.rows and (not old.rows or new.rows[-1] is not old.rows[-1]):
            state.get_mutable_discrete_state(self._schedule_index).set_value(
                np.array(new.rows[-1][1:], dtype=float))

    def _on_check(self, context, state, current=None):
        # Lines 9-17 (the first check: lines 1-5), at t = t_{s+1} - t_r.
        before = self.policy_state(context)
        current = before if current is None else current
        obstacles = (None if self._obstacle_measurement is None
                     else self._obstacle_measurement.Eval(context))
        new = self._policy.advance(current, context.get_time(),
                                   self._measurement.Eval(context), obstacles)
        self._store(state, before, new)
        if new.done:
            return EventStatus.ReachedTermination(self, new.outcome_reason or "mission over")
        return EventStatus.Succeeded()
