"""The velocity loop of two-rate sensing in the Diagram: the feedback added to the
player's command on its way to the cascade (issue 22 item 3).

    scheduler ─plan→ player ─u_plan→ VelocityFeedback ─u→ (+ actuator noise) → cascade
        │                               ↑       ↑
        └──────────────plan─────────────┘   velocity sensor (held v_meas_k)

At every tick k the block latches the nominal velocity ``v_nom_k`` of the segment
in force (``velocity_loop.LoopSegment``; none for a plain ``InputSegment``), and its
output is ``u_plan_k + K_v (v_nom_k - v_meas_k)``: the player's held input, the
latched nominal and the sensor's sample of the same tick, all three state of their
blocks after that tick's updates, so the command of tick k uses the measurement of
tick k (docs/reachability.md section 10, reading (ii)) and is held until the next
tick. It is the same arithmetic as ``LoopSegment.command``, which the policy
(``two_rate``) uses to know the commands flown.
"""

from __future__ import annotations

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_reach.segments import active_segment
from drake_reach.velocity_loop import LoopSegment


class VelocityFeedback(LeafSystem):
    """Adds the velocity loop's feedback to the player's command.

    .. pydrake_system::

        name: VelocityFeedback
        input_ports:
        - acceleration
        - plan
        - velocity_measurement
        output_ports:
        - acceleration

    ``acceleration`` in (2) is the player's held ``u_plan``; ``plan`` the
    scheduler's segments; ``velocity_measurement`` (2) the ``VelocitySensor``'s held
    sample. The discrete state ``[K_v, v_nom]`` (3) is latched at t = 0 and every
    ``dt``: the gain and nominal velocity of the ``LoopSegment`` in force, or zero
    (no feedback) for a plain segment, past a segment's end or before any plan.
    The output depends on the two vector inputs (both state outputs upstream, so
    the loop through the plant has no algebraic loop) and on this state.

    Args:
        dt: the controller tick, s (the player's).
    """

    def __init__(self, *, dt: float):
        super().__init__()
        self._dt = float(dt)
        self._command = self.DeclareVectorInputPort("acceleration", 2)
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(()))
        self._velocity = self.DeclareVectorInputPort("velocity_measurement", 2)
        self._held = self.DeclareDiscreteState(BasicVector(np.zeros(3)))
        self.DeclareInitializationDiscreteUpdateEvent(self._latch)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._latch)
        self.DeclareVectorOutputPort(
            "acceleration", 2, self._calc_command,
            prerequisites_of_calc={self._command.ticket(), self._velocity.ticket(),
                                   self.discrete_state_ticket(self._held)})

    def _latch(self, context, discrete_state):
        segments = self._plan.Eval(context) if self._plan.HasValue(context) else ()
        time = context.get_time()
        segment = active_segment(segments, time)
        nominal = segment.nominal_at(time) if isinstance(segment, LoopSegment) else None
        held = np.zeros(3) if nominal is None else np.r_[segment.gain, nominal]
        discrete_state.get_mutable_vector(self._held).SetFromVector(held)

    def _calc_command(self, context, output):
        held = context.get_discrete_state(self._held).get_value()
        planned = self._command.Eval(context)
        if held[0] == 0.0:
            output.SetFromVector(planned)
            return
        measured = self._velocity.Eval(context)
        # LoopSegment.command's arithmetic, so the policy knows the command bit for bit.
        output.SetFromVector(planned + held[0] * (held[1:] - measured))
