"""The zero-order-hold open-loop input player (Sec. IV-B, Algorithm 1 line 7)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from drake_reach.validation import as_finite_array, as_positive

# Two times closer than this are the same controller tick: plan start times are
# sums of multiples of dt and differ from Drake's periodic tick times by round-off.
_TIME_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class InputSegment:
    """A planned acceleration sequence u(t_s : t_s + T) held with a zero-order hold.

    ``inputs[k]`` is applied on ``[start_time + k dt, start_time + (k+1) dt)``. Past
    the last step the segment holds its last input (``hold_last=True``, used by the
    closed-loop baseline whose segments are one step long) or commands zero
    acceleration.

    Args:
        start_time: t_s, the time the first input is applied.
        dt: the controller step in seconds.
        inputs: (N, 2) commanded accelerations in m/s^2.
        hold_last: what to command after the last step.
    """

    start_time: float
    dt: float
    inputs: np.ndarray
    hold_last: bool = False

    def __post_init__(self):
        inputs = as_finite_array("inputs", self.inputs, shape=(-1, 2))
        if len(inputs) == 0:
            raise ValueError("inputs must hold at least one step, got shape (0, 2)")
        inputs.setflags(write=False)
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(self, "start_time",
                           float(as_finite_array("start_time", self.start_time, shape=())))
        object.__setattr__(self, "dt", as_positive("dt", self.dt))

    def __deepcopy__(self, memo):
        # Immutable: Drake's copies of the abstract port value can share it.
        return self

    @property
    def end_time(self) -> float:
        return self.start_time + len(self.inputs) * self.dt

    def input_at(self, time: float) -> np.ndarray:
        """The held input at ``time`` (>= start_time)."""
        # math.floor of the same float expression as np.floor, without numpy's
        # scalar overhead (this runs at every controller tick).
        step = math.floor((time - self.start_time) / self.dt + _TIME_TOLERANCE / self.dt)
        if step < len(self.inputs):
            return self.inputs[max(step, 0)]
        return self.inputs[-1] if self.hold_last else np.zeros(2)


def active_segment(segments, time: float) -> InputSegment | None:
    """The segment in force at ``time``: the latest one that has started."""
    active = None
    for segment in segments:
        if segment.start_time <= time + _TIME_TOLERANCE and (
                active is None or segment.start_time >= active.start_time):
            active = segment
    return active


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
        segments = self._plan.Eval(context) if self._plan.HasValue(context) else ()
        segment = active_segment(segments, context.get_time())
        value = np.zeros(2) if segment is None else segment.input_at(context.get_time())
        discrete_state.get_mutable_vector(self._held).SetFromVector(value)
