"""A flown mission sampled as frames: where the vehicle is and which reach set is in
force at each instant (for the GIF animation, the 3-D replay and the live Meshcat
view).

Between two checks the vehicle flies open loop, and the only thing that "knows"
where it may be is the reach tube computed at the last check. At time t the tube
in force is the one of the last check whose plan started at or before t, and the
set in force is its sample k = round((t - t_{s+1}) / dt) (the last sample if the
tube is shorter). At each check a new tube starts from the measured set
eps(y, N_x), so the set in force shrinks back to the sensor noise: the reset the
figures and the replay show.

Plain numpy; no matplotlib or systems-framework types.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_reach.ellipsoid import Ellipsoid


@dataclass(frozen=True, eq=False)
class FlightFrame:
    """One instant of a flown mission.

    Attributes:
        time: t, s.
        state: (12,) the quadrotor's true q at t (eq. 2 ordering).
        planned_position: (2,) p_tau(t) of the plan in force (NaN before any).
        record_index: index into ``result.records`` of the last check at or before
            t (its plan is the one in force), or -1.
        checks_so_far: how many checks were made up to t.
        tube_sample: k, the sample of the tube in force shown at t, or -1 when no
            tube is in force (open loop after its tube ends, periodic mode, or
            after the final check).
        position_set: R_p of that sample (an ``Ellipsoid`` on x-y), or None.
    """

    time: float
    state: np.ndarray
    planned_position: np.ndarray
    record_index: int
    checks_so_far: int
    tube_sample: int
    position_set: Ellipsoid | None

    @property
    def position(self) -> np.ndarray:
        return self.state[:2]


def tube_in_force(records, time: float):
    """``(record_index, k)`` of the reach set in force at ``time``.

    Args:
        records: the ``CheckRecord``s of a flight, in order.
        time: t, s.

    Returns:
        ``(i, k)`` with ``records[i]`` the last check whose plan started at or
        before ``time`` (the final check: whose measurement was) and ``k`` the sample of its tube at ``time``; ``k`` is -1
        when that record has no tube (and ``i`` is -1 before the first plan).
    """
    index = -1
    for i, record in enumerate(records):
        # The check that ends the mission starts no plan: it is in force (no tube)
        # from its measurement on.
        start = record.plan_start_time if record.plan is not None else record.measurement_time
        if start <= time + 1e-9:
            index = i
        else:
            break
    if index < 0:
        return -1, -1
    tube = records[index].tube
    if tube is None:
        return index, -1
    k = int(round((time - tube.times[0]) / tube.dt))
    return index, min(max(k, 0), len(tube) - 1)


def frame_times(result, frames_per_second: float) -> np.ndarray:
    """Frame instants k / frames_per_second, k = 0, 1, ..., up to the first at or
    after the flight's end: a fixed grid, so that a player showing one frame per
    1 / frames_per_second (a GIF, a Meshcat recording) moves through flight time
    evenly. A reset at a check between two grid instants shows on the next frame
    (the new tube's sample k at that instant, ``tube_in_force``)."""
    if not (isinstance(frames_per_second, (int, float)) and math.isfinite(frames_per_second)
            and frames_per_second > 0):
        raise ValueError(f"frames_per_second must be a positive number, got "
                         f"{frames_per_second!r}")
    end = float(result.times[-1])
    # k / fps, not k * (1 / fps): the grid instants are then exactly the ones a
    # recording at frames_per_second maps back to frame k.
    count = math.ceil(end * frames_per_second - 1e-9) + 1
    return np.arange(count) / float(frames_per_second)


def frame_at(records, time: float, state, planned_position=None) -> FlightFrame:
    """The ``FlightFrame`` at ``time`` of a flight whose checks so far are
    ``records`` and whose true state then is ``state`` (what a live view knows)."""
    index, k = tube_in_force(records, float(time))
    position_set = records[index].tube.position(k) if k >= 0 else None
    made = sum(1 for record in records if record.measurement_time <= time + 1e-9)
    if planned_position is None:
        planned_position = np.full(2, np.nan)
    return FlightFrame(time=float(time), state=np.asarray(state, dtype=float),
                       planned_position=np.asarray(planned_position, dtype=float),
                       record_index=index, checks_so_far=made, tube_sample=k,
                       position_set=position_set)


def flight_frames(result, frames_per_second: float = 10.0) -> list[FlightFrame]:
    """The frames of ``result`` (a ``MissionResult``) on the grid ``frame_times``.

    The state and the planned position are interpolated linearly in the log (and
    held after its end); ``position_set`` is the set of the tube in force
    (``tube_in_force``).
    """
    times = frame_times(result, frames_per_second)
    log_times = result.times
    states = np.column_stack([np.interp(times, log_times, result.states[:, j])
                              for j in range(result.states.shape[1])])
    planned = result.planned_positions
    valid = ~np.isnan(planned[:, 0])
    planned_at = np.full((len(times), 2), np.nan)
    if np.any(valid):
        for j in range(2):
            planned_at[:, j] = np.interp(times, log_times[valid], planned[valid, j],
                                         left=np.nan)
    # Checks are counted at the instants they were made (measurement_time; the
    # user-facing check_times are the scheduled ones, up to the witness lead later).
    return [frame_at(result.records, time, state, plan_point)
            for time, state, plan_point in zip(times, states, planned_at)]


def set_area(ellipsoid: Ellipsoid | None) -> float:
    """Area of a planar ellipse E(c, Q): pi sqrt(det Q) (0 for None)."""
    if ellipsoid is None:
        return 0.0
    return float(math.pi * math.sqrt(max(np.linalg.det(ellipsoid.shape), 0.0)))
