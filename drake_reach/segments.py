"""Planned inputs held with a zero-order hold: ``InputSegment`` and the segment in
force at a time. Plain data, read by the scheduling core (which makes them) and by
the input player (``player.OpenLoopInputPlayer``, which plays them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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


def held_samples(log_times, step_starts, dt: float) -> np.ndarray:
    """For each step [t_k, t_k + dt) of a zero-order hold latched at ``step_starts``,
    the index into ``log_times`` of the last sample at or before the step's end
    (-1 where there is none). A logger samples at the end of every integrator step,
    before the updates at that instant, and the steps end at every tick, so that
    sample still holds the step's value; the one at t_k holds the step before's."""
    ends = np.asarray(step_starts, dtype=float) + dt
    return np.searchsorted(np.asarray(log_times, dtype=float), ends + _TIME_TOLERANCE * dt,
                           side="right") - 1


def take_over(segments, segment) -> tuple:
    """``segments`` with ``segment`` flown from its start on: the ones that would
    start after it are dropped (it replaces what was to be flown from then on, such
    as the stop of a plan a check before its t_{s+1} replaced), and it goes last, so
    that it wins a tie at its start (``active_segment``)."""
    start = segment.start_time + _TIME_TOLERANCE
    return tuple(each for each in segments if each.start_time <= start) + (segment,)


def active_segment(segments, time: float) -> InputSegment | None:
    """The segment in force at ``time``: the latest one that has started."""
    active = None
    for segment in segments:
        if segment.start_time <= time + _TIME_TOLERANCE and (
                active is None or segment.start_time >= active.start_time):
            active = segment
    return active
