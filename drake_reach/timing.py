"""When checks happen: the controller grid, the compute budget t_r and its deadline.

Every plan starts on the controller grid ``k dt`` (the input player holds u_k on
``[t_s + k dt, t_s + (k+1) dt)``). Times are computed from integer tick counts the
way Drake times a periodic event (``offset + k * period``), so a check scheduled
for a tick is *exactly* the time a periodic event at ``dt`` fires; nothing is
snapped and no tolerance is needed. A measurement at ``t_{s+1} - t_r`` is on the
same grid when t_r is a whole number of steps, and otherwise on the grid shifted
by ``phase(t_r)`` (a second periodic event with that offset fires it).
"""

from __future__ import annotations

import math
import time as time_module
from dataclasses import dataclass

from drake_reach.validation import as_positive


@dataclass(frozen=True)
class ControllerGrid:
    """The ticks ``k dt`` (k = 0, 1, ...) of the controller.

    Args:
        dt: the controller step, s.
    """

    dt: float

    def __post_init__(self):
        object.__setattr__(self, "dt", as_positive("dt", self.dt))

    def time(self, tick: int) -> float:
        """``tick * dt``, bit for bit Drake's time of that periodic event."""
        return tick * self.dt

    def tick_of(self, time: float) -> int | None:
        """k if ``time`` is exactly the tick k dt, else None."""
        if not math.isfinite(time):
            return None
        tick = round(time / self.dt)
        return tick if tick * self.dt == time else None

    def first_tick_at_or_after(self, time: float) -> int:
        """The smallest k with ``k dt >= time``."""
        tick = math.ceil(time / self.dt)
        while (tick - 1) * self.dt >= time:
            tick -= 1
        while tick * self.dt < time:
            tick += 1
        return tick

    def first_tick_after(self, time: float) -> int:
        """The smallest k with ``k dt > time``."""
        tick = self.first_tick_at_or_after(time)
        return tick + 1 if tick * self.dt == time else tick

    def whole_steps(self, duration: float) -> int | None:
        """n if ``duration`` is n steps (to 1e-9 of a step: a t_r written in a
        scenario as 0.05 is two steps of 1/40 s), else None."""
        steps = round(duration / self.dt)
        return steps if abs(duration - steps * self.dt) <= 1e-9 * self.dt else None

    def phase(self, budget: float) -> float:
        """The offset in [0, dt) of the measurement grid ``t_{s+1} - t_r`` for a
        t_r of ``budget`` s: 0 when it is whole steps."""
        if self.whole_steps(budget) is not None:
            return 0.0
        return math.ceil(budget / self.dt) * self.dt - budget

    def measurement_time(self, plan_tick: int, budget: float) -> float:
        """When the sensor is read for a plan starting at tick ``plan_tick`` with a
        compute budget t_r = ``budget``: ``plan_tick dt - t_r``, computed as Drake
        times the periodic event that fires it (``phase + k dt``)."""
        steps = self.whole_steps(budget)
        if steps is not None:
            return self.time(plan_tick - steps)
        return self.phase(budget) + (plan_tick - math.ceil(budget / self.dt)) * self.dt


def measured_budget(recent, dt: float, factor: float) -> float:
    """A measured t_r: the largest of the ``recent`` real compute times, times
    ``factor``, rounded up to whole controller steps."""
    largest = max(recent, default=0.0) * factor
    return math.ceil(largest / dt - 1e-9) * dt


class ComputeClock:
    """How long a check takes on the vehicle's computer.

    ``start`` opens a ``Stopwatch`` for one check. Its ``real()`` is the compute
    time t_r the check is judged by: the scenario's fixed t_r, or (measured) the
    CPU time of the check without tube-shape computations (a per-configuration
    table, computed once); CPU, not wall, time: what the vehicle's own computer
    would spend, whatever else shares the simulating machine.

    Args:
        overrun: seconds added to every real compute time (fault injection,
            ``[faults] compute_overrun``): a check then misses the deadline it
            was scheduled with.
    """

    def __init__(self, overrun: float = 0.0):
        self.overrun = float(overrun)

    def start(self, fixed: float | None) -> "Stopwatch":
        return Stopwatch(fixed, self.overrun)


class Stopwatch:
    """One check's clock (see ``ComputeClock``)."""

    def __init__(self, fixed: float | None, overrun: float):
        from drake_reach.reach_tube import shape_computation_seconds

        self._shape_seconds = shape_computation_seconds
        self._fixed, self._overrun = fixed, overrun
        self._wall = time_module.perf_counter()
        self._cpu = time_module.thread_time()
        self._shapes = shape_computation_seconds()

    def wall(self) -> float:
        """Wall time since the check started, s."""
        return time_module.perf_counter() - self._wall

    def real(self) -> float:
        """The check's compute time t_r so far, s."""
        if self._fixed is not None:
            spent = self._fixed
        else:
            spent = (time_module.thread_time() - self._cpu
                     - (self._shape_seconds() - self._shapes))
        return spent + self._overrun
