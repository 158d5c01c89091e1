"""The zero-order-hold open-loop input player (Sec. IV-B, Algorithm 1 line 7)."""

from __future__ import annotations

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from drake_reach.segments import InputSegment, active_segment  # noqa: F401
from drake_reach.validation import as_positive

_ZERO = np.zeros(2)
_ZERO.setflags(write=False)


class OpenLoopInputPlayer(LeafSystem):
    """Plays the scheduler's planned acceleration sequence with a zero-order hold.

    .. pydrake_system::

        name: OpenLoopInputPlayer
        input_ports:
        - plan
        output_ports:
        - acceleration

    The ``plan`` input is an abstract value: a tuple of ``InputSegment``s, normally
    the segment being flown and the one the last check computed, which starts at
    t_{s+1}. At every controller tick (period ``dt``) the player latches the input
    of the segment in force into its discrete state, and ``acceleration`` is that
    state. A new segment therefore takes over atomically at the tick equal to its
    start time, not at the (earlier, by t_r) time the check computed it. When a check
    and a tick fall at the same instant, Drake handles the scheduler's unrestricted
    update before this discrete update, so the tick already sees the new plan.

    Because the output is state, it does not depend on the input port, so the
    scheduler -> player -> cascade -> plant -> sensor -> scheduler loop has no
    algebraic loop, and the integrator is stopped exactly at every hold boundary.

    Args:
        dt: the controller step in seconds (the tube's step). With ``dt = 1/40``,
            not exact in binary, the only periodic events of the mission diagram
            share this one period, so no drifting near-coincident events arise
            (drake#15021 needs two periods).
    """

    def __init__(self, *, dt: float):
        super().__init__()
        self._dt = as_positive("dt", dt)
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(()))
        self._held = self.DeclareDiscreteState(2)
        self.DeclareStateOutputPort("acceleration", self._held)
        self.DeclareInitializationDiscreteUpdateEvent(self._latch)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._latch)

    @property
    def dt(self) -> float:
        return self._dt

    def _latch(self, context, discrete_state):
        # Runs at every tick: one get_time, and no HasValue (an unconnected plan
        # port is the rare case, caught).
        time = context.get_time()
        try:
            segments = self._plan.Eval(context)
        except RuntimeError:
            if self._plan.HasValue(context):
                raise
            segments = ()
        segment = active_segment(segments, time)
        discrete_state.set_value(self._held, _ZERO if segment is None
                                 else segment.input_at(time))
